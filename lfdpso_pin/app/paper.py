"""The paper's experiment (section 3): its query, obstacles and reported fitness, and the runs compared.

Shared by ``demos/paper.py``, the notebooks and the benchmarks. No side effects.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._base.io import write_text
from ..optimize.swarm import PSO, GaussianSwarm

__all__ = [
    "paper_runs",
    "save_results",
    "PAPER_QUERY",
    "PAPER_OBSTACLES",
    "PAPER_FITNESS",
    "SWARM_RUN",
    "JOINT_RUN",
    "HYBRID_RUN",
]

PAPER_QUERY = np.array([0.12, -0.04, 0.04])
#: Section 3.1: spheres at (15, -1, -5) cm, r 4 cm, and (10, -2, -14) cm, r 2 cm.
PAPER_OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
#: The paper's fitness before and after adaptation (section 3.2), in its cm units.
PAPER_FITNESS = (7935.99, 299.92)
#: Labels of :func:`paper_runs`: the paper's method with our swarm (Fig. 4-7 are drawn from it),
#: the whole-arm joint-space run, and the planner's default (the hybrid).
SWARM_RUN = "PSO, rbf, graded"
JOINT_RUN = "joint space, whole arm, PSO, rbf, graded"
HYBRID_RUN = "hybrid: PSO 20 x 10 + L-BFGS-B polish (the planner's default)"


def paper_runs(particles: int = 100, iterations: int = 200) -> dict:
    """The configurations compared by the paper experiment: label -> planner keyword arguments.

    All use the paper's weights, R_safe = 0.1 cm and fitness in cm. ``paper`` is Algorithm 1
    literally (no inertia, raw waypoints, binary penalty, initial particles N(0, 0.01^2) cm);
    the others add the stabilizers, the graded penalty and the smooth basis one at a time, and the
    last plans in joint space against every link.
    """
    base = dict(space="cartesian", length_unit=0.01, r_safe=0.001, polish=False)  # the swarm alone
    pso = lambda **kw: PSO(particles, iterations, **kw)  # noqa: E731
    gauss = GaussianSwarm(particles, iterations)
    return {
        "paper: Algorithm 1, raw, binary": dict(
            base, optimizer=pso(variant="paper"), penalty="binary", parameterization="raw", init_sigma=1e-4
        ),
        "PSO, raw, binary": dict(base, optimizer=pso(), penalty="binary", parameterization="raw"),
        "Gaussian, raw, binary": dict(base, optimizer=gauss, penalty="binary", parameterization="raw"),
        "PSO, raw, graded": dict(base, optimizer=pso(), penalty="graded", parameterization="raw"),
        "Gaussian, raw, graded": dict(base, optimizer=gauss, penalty="graded", parameterization="raw"),
        "PSO, rbf, binary": dict(base, optimizer=pso(), penalty="binary", parameterization="rbf"),
        SWARM_RUN: dict(base, optimizer=pso(), penalty="graded", parameterization="rbf"),
        "Gaussian, rbf, graded": dict(base, optimizer=gauss, penalty="graded", parameterization="rbf"),
        # Beyond the paper: the modification in joint space, and every link checked with Coal.
        # Its fitness mixes rad (modification, acceleration) and cm (penetration).
        "joint space, whole arm, PSO, rbf, graded": dict(
            base, space="joint", optimizer=pso(), penalty="graded", parameterization="rbf"
        ),
        # The hybrid planner (the library's default): a short swarm, then the gradient polish.
        HYBRID_RUN: dict(base, polish=True),
        "joint space, hybrid": dict(base, space="joint", polish=True),
    }


def save_results(out, table: str, summary: dict) -> tuple[Path, Path]:
    """Write the experiment's ``table.md`` and ``summary.json`` into the folder ``out``.

    Each file is written atomically, with a plain file's permissions (a new file: 0o666 minus
    the umask; a replaced file keeps its mode). Returns the two paths.
    """
    out = Path(out)
    table_path = write_text(out / "table.md", table)
    summary_path = write_text(out / "summary.json", json.dumps(summary, indent=2))
    return table_path, summary_path
