"""Memory bounds: estimate what a planning request will allocate, refuse what cannot fit.

Private module. A swarm of S particles over N waypoints of dimension d holds a handful of (S, D)
arrays (positions, velocities, personal bests, random draws) and, in every fitness evaluation, a
handful of (S, N, d) trajectories (modification, trajectory, accelerations, temporaries) and
(S, N, O) distances. Asking for ``--particles 10000000`` used to run for 17 s and then die with
an 11 GiB ``MemoryError`` traceback; now it is refused, with one line, before any work.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

from ..errors import LfdPsoError

__all__ = ["available_bytes", "check_memory", "planner_bytes"]

# Upper bounds on how many arrays of each shape are alive at once (counted on the swarm step and
# the fitness terms, with margin; tests/test_reliability.py checks the total against tracemalloc).
_SWARM_ARRAYS = 8  # (S, D): X, V, pbest, tmp, two random draws, clip masks, copies
_TRAJ_ARRAYS = 10  # (S, N, d): P_mod, P, accelerations and their squares, RBF products, slices
_OBST_ARRAYS = 6  # (S, N, O + 1): distances, penetration, counts, broad-phase flags, reach term


def planner_bytes(
    particles: int, n_params: int, n_waypoints: int, dim: int, n_obstacles: int, iterations: int = 0
) -> int:
    """Bytes a swarm of ``particles`` needs at once for one fitness evaluation and one step (float64).

    Plus the fitness history, one value per iteration (``--iterations 1e9`` would be 8 GB).
    """
    per_particle = (
        _SWARM_ARRAYS * n_params + _TRAJ_ARRAYS * n_waypoints * dim + _OBST_ARRAYS * n_waypoints * (n_obstacles + 1)
    )
    return 8 * (int(particles) * int(per_particle) + int(iterations) + 1)


def _cgroup_free() -> float:
    """Room left under a cgroup memory limit (v2, then v1); inf when there is none."""
    v1 = "/sys/fs/cgroup/memory/memory."
    for limit, usage in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        (v1 + "limit_in_bytes", v1 + "usage_in_bytes"),
    ):
        try:
            text = Path(limit).read_text().strip()
            if text == "max":
                return float("inf")
            return float(int(text) - int(Path(usage).read_text().strip()))
        except (OSError, ValueError):
            continue
    return float("inf")


def available_bytes() -> float:
    """Memory this process may still allocate: the least of MemAvailable, a cgroup limit, RLIMIT_AS."""
    free = float("inf")
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                free = float(line.split()[1]) * 1024
                break
    except (OSError, ValueError, IndexError):
        pass
    free = min(free, _cgroup_free())
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open(f"/proc/{os.getpid()}/statm") as f:
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            free = min(free, float(soft - used))
    except (OSError, ValueError, AttributeError):
        pass
    return free


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_memory(need: int, what: str, hint: str = "use fewer particles, iterations or waypoints") -> None:
    """Refuse, with one line, a request whose estimate ``need`` exceeds :func:`available_bytes`."""
    free = available_bytes()
    if need > free:
        raise LfdPsoError(f"{what} needs about {_gib(need)} of memory, but only {_gib(free)} is available; {hint}")
