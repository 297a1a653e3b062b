"""The online planner's exact check of a motion in time against predicted, possibly grown, spheres.

Private to :mod:`lfdpso_pin.reactive` (an object :class:`~lfdpso_pin.reactive.ReactivePlanner` owns):
every waypoint and sub-step of a piecewise-linear motion, then the arm holding its last sample up to
the horizon, against the spheres where they are predicted at each instant, by exact Coal distances
(:class:`~lfdpso_pin.planning.spacetime.MovingScene`), and against itself. It also keeps the measured
cost of a check, from which the planner reserves the time of its last one.
"""

from __future__ import annotations

import numpy as np

from ..world.collision import CollisionScene
from .tracks import growth

__all__ = ["MotionCheck", "RunningCost", "GROWTH_BINS"]

#: Buckets of prediction time in the exact check of grown spheres (each checked at its end's growth).
GROWTH_BINS = 8


class RunningCost:
    """A running estimate of a cost (s), from which the planner decides whether an evaluation fits its budget.

    ``measured`` moves it toward each measured cost (an exponential average); ``skipped``, called when the
    estimate kept an evaluation from running, moves it halfway toward the median of the last
    ``RECENT`` measurements: one slow evaluation (a page fault, a busy core) that raised it past the whole
    budget would otherwise stop every later evaluation from running, and so from ever lowering it.
    """

    RECENT = 5

    def __init__(self, initial: float, weight: float):
        self.value, self.weight, self.recent = float(initial), float(weight), [float(initial)]

    def measured(self, cost: float) -> None:
        self.value += self.weight * (float(cost) - self.value)
        self.recent = (self.recent + [float(cost)])[-self.RECENT :]

    def skipped(self) -> None:
        self.value = 0.5 * (self.value + float(np.median(self.recent)))


class MotionCheck:
    """Exact whole-arm checks of motions in time (see the module notes).

    Parameters
    ----------
    robot : Robot
    r_safe : float
        Clearance every checked configuration keeps, m.
    horizon_s : float
        A motion that ends before ``t + horizon_s`` is checked holding its last sample up to it, s.
    growth_horizon_s : float
        Prediction time where the spheres' growth stops, s.
    self_collision : SelfCollision or None
    clock : callable
    """

    #: A path whose sub-step count would exceed this moves a point of the arm by more than
    #: ``MAX_SUBSTEPS * r_safe`` between two waypoints: refused without checking (a wild trial point).
    MAX_SUBSTEPS = 60

    def __init__(self, robot, r_safe: float, horizon_s: float, growth_horizon_s: float, self_collision, clock):
        # The per-joint lever bounds of the robot's geometry (CollisionScene.reach), for the sub-step count.
        self.reach = CollisionScene(robot, [], r_safe=r_safe).reach
        self.r_safe, self.horizon_s, self.growth_horizon_s = r_safe, horizon_s, growth_horizon_s
        self.self_collision, self.clock = self_collision, clock
        # A check costs a fixed part (the self-collision check's set-up, the Python around the batched call: ~1 ms
        # on the Panda) plus a part per configuration (~15 us): measured apart, from the checks that pass, since
        # a per-configuration cost learned from 2-configuration holds (~0.5 ms each) forbade every long check.
        self._fixed = RunningCost(5e-4, 0.3)  # s per check, from checks of at most SMALL configurations
        self._cost = RunningCost(2e-6, 0.3)  # s per checked configuration beyond the fixed part
        self.substeps = 8  # sub-steps per segment of the last exact check that passed

    #: Checks of at most this many configurations measure the fixed part of a check's cost.
    SMALL = 10

    @property
    def cost(self) -> float:
        """The estimated cost of checking one more configuration, s."""
        return self._cost.value

    def time_of(self, n_configurations) -> float:
        """The estimated time of a check of ``n_configurations`` (waypoints, sub-steps, held samples), s."""
        return self._fixed.value + self._cost.value * n_configurations

    def reserve(self, n_nodes) -> float:
        """Time kept for an exact check of ``n_nodes`` waypoints, from the measured costs (and 2 ms), s."""
        return 1.5 * self.time_of(n_nodes * (self.substeps + 1)) + 2e-3

    def dense(self, A, times, V):
        """Waypoints and sub-steps of a path in time, with their times: no point of the arm moves more
        than ``r_safe`` relative to any obstacle between two checks; None past ``MAX_SUBSTEPS``."""
        # Bound on any point's motion over a segment (CollisionScene.swept_bound), plus the obstacles'.
        D = np.abs(np.diff(A, axis=0)) @ self.reach
        D = D + float(np.linalg.norm(V, axis=1).max(initial=0.0)) * np.diff(times)
        k = max(int(np.ceil(D.max(initial=0.0) / self.r_safe - 1e-12)) - 1, 0)
        if k > self.MAX_SUBSTEPS:
            return None, None, k
        s = (np.arange(k + 1) / (k + 1))[:, None]
        seg = (A[:-1, None] + s[None] * (A[1:] - A[:-1])[:, None]).reshape(-1, A.shape[1])
        ts = (times[:-1, None] + s.T * np.diff(times)[:, None]).reshape(-1)
        return np.vstack([seg, A[-1:]]), np.append(ts, times[-1]), k

    def with_hold(self, A, times, V, t):
        """The path, then its last sample held up to ``t + horizon_s``, sampled as densely as the spheres move."""
        if times[-1] >= t + self.horizon_s - 1e-9:
            return A, times
        v_max = float(np.linalg.norm(V, axis=1).max(initial=0.0))
        span = t + self.horizon_s - times[-1]
        n = int(min(np.ceil(span * v_max / (4 * self.r_safe)), 500)) + 1
        hold = times[-1] + span * np.arange(1, n + 1) / n
        return np.vstack([A, np.repeat(A[-1:], n, axis=0)]), np.append(times, hold)

    #: Instants a :meth:`gap` samples (the path and its hold to the horizon, evenly in time).
    GAP_SAMPLES = 16

    def gap(self, A, times, mscene, centres, V, t) -> float:
        """The smallest exact distance (m) of the motion (and its hold to the horizon) to the obstacles at
        their point predictions, at :data:`GAP_SAMPLES` instants: how bad a motion that is not clear is (the
        planner's choice between uncleared stops and evasions), not a check."""
        A, times = self.with_hold(np.asarray(A, dtype=float), np.asarray(times, dtype=float), V, t)
        ts = np.linspace(times[0], times[-1], self.GAP_SAMPLES) if times[-1] > times[0] else times[:1]
        S = np.stack([np.interp(ts, times, A[:, j]) for j in range(A.shape[1])], axis=1)
        return mscene.min_distance(mscene.configurations(S, centres[None] + V[None] * (ts - t)[:, None, None]))

    def clear(self, A, times, mscene, centres, V, t, amax, deadline=None) -> bool | None:
        """Every waypoint, sub-step and held sample at least ``r_safe`` from the spheres predicted at ``t``
        (``centres + V (time - t)``, radii grown by ``amax`` (O,)) and from the other obstacles.

        ``deadline``: None (falsy: unchecked) when the check's measured cost would take it past that clock time."""
        e0 = self.clock()
        A, times = self.with_hold(np.asarray(A, dtype=float), np.asarray(times, dtype=float), V, t)
        dense, ts, k = self.dense(A, times, V)
        if dense is None:
            return False
        if deadline is not None and e0 + 1.5 * self.time_of(len(dense)) > deadline:
            self._cost.skipped()  # the estimates may be stale: the next check may run
            self._fixed.skipped()
            return None
        C = centres[None] + V[None] * (ts - t)[:, None, None]
        Qa = mscene.configurations(dense, C)
        if not np.any(amax):
            hit = bool(mscene.hits(Qa, self.r_safe, stop_at_first=True).any())
        else:
            # Grown spheres: samples bucketed by prediction time, each bucket at the growth of its end
            # (rounded up: conservative), so that the batched call keeps one margin per obstacle.
            H = self.growth_horizon_s
            bins = np.ceil(np.clip(ts - t, 0.0, H) / (H / GROWTH_BINS) - 1e-12).astype(int)
            hit = any(
                mscene.hits(Qa[bins == b], tuple(self.r_safe + growth(b * H / GROWTH_BINS, amax, H)), True).any()
                for b in np.unique(bins)
            )
        clear = not hit and (self.self_collision is None or self.self_collision.path_clear(A))
        if clear:
            took = self.clock() - e0
            if len(dense) <= self.SMALL:
                self._fixed.measured(took)
            else:
                self._cost.measured(max(took - self._fixed.value, 0.0) / len(dense))
            self.substeps = k
        return clear
