"""Jerk-limited profiles of the online planner, by Ruckig: rest-to-rest moves in joint space.

The online planner's own moves (the way back to the path after a tracking error, an evasion out of
the predicted spheres, the way back after it) are straight lines in joint space from rest to rest,
timed by Ruckig (phase-synchronized: every joint starts and ends together, so the path is the
straight segment) within the robot's :class:`~lfdpso_pin.world.limits.KinematicLimits`: velocity,
acceleration, and jerk where known. Sampled every ``dt``: the samples' finite differences are
averages of the exact profile's velocities and accelerations, hence within the limits too.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from ..errors import LfdPsoError

__all__ = ["rest_to_rest", "phase_acceleration"]

#: Jerk of a joint whose limits give none, as a multiple of its acceleration limit, 1/s (the
#: acceleration is then reached in 10 ms: an acceleration-limited profile, rounded).
JERK_PER_ACCELERATION = 100.0


def _jerk(limits) -> np.ndarray:
    a = np.asarray(limits.acceleration, dtype=float)
    j = np.full_like(a, np.nan) if limits.jerk is None else np.asarray(limits.jerk, dtype=float)
    return np.where(np.isfinite(j), j, JERK_PER_ACCELERATION * a)


def rest_to_rest(
    a0, a1, limits, dt: float = 0.01, scale: float = 1.0, v0=None, bounds=None
) -> tuple[np.ndarray, np.ndarray]:
    """The straight joint-space move from angles ``a0`` to ``a1`` (nv,), at rest at both ends.

    Parameters
    ----------
    limits : KinematicLimits
    dt : float
        Sampling, s.
    scale : float
        Fraction of the limits used (velocity, acceleration and jerk), in (0, 1].
    v0 : (nv,), optional
        Start velocity instead of rest (rad/s): the move is then time-synchronized (every joint ends
        together), no longer straight, and kept within ``bounds``.
    bounds : (lower, upper), optional
        Joint position limits the move keeps (Ruckig's position limits), rad: a move whose samples
        leave them is refused (:class:`LfdPsoError`).

    Returns
    -------
    taus : ndarray (K,)
        Times from the start, ``taus[0] == 0``, the last one the profile's duration.
    A : ndarray (K, nv)
        Angles at ``taus``.
    """
    a0, a1 = np.asarray(a0, dtype=float), np.asarray(a1, dtype=float)
    n = len(a0)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    if np.abs(a1 - a0).max(initial=0.0) < 1e-12 and not v0.any():
        return np.zeros(1), a0[None].copy()
    otg, inp, traj = Ruckig(n), InputParameter(n), Trajectory(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = a0, v0, np.zeros(n)
    inp.target_position, inp.target_velocity, inp.target_acceleration = a1, np.zeros(n), np.zeros(n)
    inp.max_velocity = scale * np.asarray(limits.velocity, dtype=float)
    inp.max_acceleration = scale * np.asarray(limits.acceleration, dtype=float)
    inp.max_jerk = scale * _jerk(limits)
    # From rest, all joints in proportion: the straight segment. From a velocity, all end together.
    inp.synchronization = Synchronization.Phase if not v0.any() else Synchronization.Time
    if bounds is not None:
        inp.min_position, inp.max_position = np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float)
    try:
        result = otg.calculate(inp, traj)
    except RuntimeError as e:  # ruckig raises on inputs it refuses (a start beyond its limits)
        raise LfdPsoError(f"ruckig could not time the move: {e}") from None
    if result not in (Result.Working, Result.Finished):
        raise LfdPsoError(f"ruckig could not time the move: {result}")
    T = float(traj.duration)
    taus = np.append(np.arange(0.0, T, dt), T)
    A = np.array([traj.at_time(float(x))[0] for x in taus])
    A[0], A[-1] = a0, a1
    if bounds is not None and ((A < bounds[0] - 1e-9) | (A > bounds[1] + 1e-9)).any():
        # From a velocity the move overshoots; ruckig's position limits are not kept by every release of it.
        raise LfdPsoError("ruckig's move leaves the joint bounds")
    return taus, A


def phase_acceleration(phases, A, phi_c: float, rate: float, limits, cap: float) -> float:
    """The largest phase-rate change (1/s^2, at most ``cap``) a ramp from ``phi_c`` at rates up to ``rate`` may
    have on the path ``(phases, A)`` so that its share of the joints' accelerations, ``q' dr/dt``, keeps
    within their limits.

    On a path ``q(phi)`` run at phase rate ``r`` a joint's acceleration is ``q'' r^2 + q' dr/dt``; the
    first term is the path's own at a rate at most 1 (the learned motion's timing, not bounded here).
    ``q'`` by finite differences of the path's samples over the ramp's reach (the stop distance at
    ``cap``, then at the bound found).
    """
    phases, A = np.asarray(phases, dtype=float), np.asarray(A, dtype=float)
    a_lim = np.asarray(limits.acceleration, dtype=float)
    accel = cap
    for _ in range(2):
        reach = phi_c + 0.5 * rate * rate / accel + 1e-9
        sel = np.flatnonzero((phases >= phi_c - 1e-9) & (phases <= reach))
        if sel.size == 0:
            return accel
        lo, hi = max(int(sel[0]) - 1, 0), min(int(sel[-1]) + 2, len(phases))
        dphi = np.diff(phases[lo:hi])
        keep = dphi > 1e-12
        if not keep.any():
            return accel
        s = np.abs(np.diff(A[lo:hi], axis=0)[keep] / dphi[keep, None]).max(axis=0)
        moving = s > 1e-12
        accel = min(cap, float((a_lim[moving] / s[moving]).min())) if moving.any() else cap
    return accel
