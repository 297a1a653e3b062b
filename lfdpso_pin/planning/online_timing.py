"""The online planner's timing of the learned motion: within the robot's limits, with room left for its ramps.

The DMP's own timing may be far beyond a robot's limits (the Panda's 0.5 s learned reaches need up to
14 times its acceleration limits). :class:`~lfdpso_pin.reactive.ReactivePlanner` follows the learned
path on a time law that keeps the limits instead (:func:`timed_lfd`): TOPP-RA on the path
(:func:`lfdpso_pin.planning.timing.time_path`, method ``"toppra"``), within the full velocity limits
and :data:`PATH_ACCELERATION_SHARE` of the acceleration limits. The rest of each acceleration limit is
what the phase-rate ramps (stops and resumes) may add: on a path ``q(phi)`` run at rate ``r <= 1`` a
joint's acceleration is ``q'' r^2 + q' dr/dt``, where ``|q''| r^2`` stays within the share and the
ramp's ``|q' dr/dt|`` is bounded by the rest (:func:`ramp_limits`). A learned motion already within
the share keeps its own timing.

The timed motion is sampled evenly, about every :data:`GRID_S` seconds: the online planner's nodes (its "phase" is
the time of this timed motion). Its nodes' finite differences are averages of the exact profile's
velocities and accelerations, so they keep the same limits.
"""

from __future__ import annotations

import numpy as np

from ..world.limits import KinematicLimits
from . import timing
from .blend import BlendedPath, blend_lengths, distinct_rows

__all__ = ["timed_lfd", "ramp_limits", "PATH_ACCELERATION_SHARE", "GRID_S"]

#: Share of each joint's acceleration limit the timed learned motion may use; the rest is the ramps'.
PATH_ACCELERATION_SHARE = 0.5
#: Node spacing of the timed learned motion, s: at 20 ms a 2 s motion has 100 nodes (the DMP's 50 at 0.5 s
#: are 10 ms apart); the online search's cost grows with the nodes.
GRID_S = 0.02


def _fd_peaks(t, A) -> tuple[np.ndarray, np.ndarray]:
    """Peak |velocity| and |acceleration| per joint of the samples ``(t, A)`` by finite differences."""
    if len(t) < 2:
        return np.zeros(A.shape[1]), np.zeros(A.shape[1])
    v = np.diff(A, axis=0) / np.diff(t)[:, None]
    if len(t) < 3:
        return np.abs(v).max(axis=0), np.zeros(A.shape[1])
    a = np.diff(v, axis=0) / (0.5 * (t[2:] - t[:-2]))[:, None]
    return np.abs(v).max(axis=0), np.abs(a).max(axis=0)


def timed_lfd(t, A, limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray, dict]:
    """The learned motion ``(t, A)`` (DMP times, joint angles (N, nv)) on a time law within ``limits``.

    Returns
    -------
    t, A : ndarray
        The same motion when its finite-difference peaks are within the velocity limits and
        :data:`PATH_ACCELERATION_SHARE` of the acceleration limits; else TOPP-RA's motion on its path,
        sampled evenly in time, about every :data:`GRID_S` s, from its start to its end.
    info : dict
        ``method`` ("lfd" or "toppra"), ``duration_s``, ``lfd_duration_s``.
    """
    t, A = np.asarray(t, dtype=float), np.asarray(A, dtype=float)
    v_lim = np.asarray(limits.velocity, dtype=float)
    a_lim = PATH_ACCELERATION_SHARE * np.asarray(limits.acceleration, dtype=float)
    pv, pa = _fd_peaks(t, A)
    info = dict(method="lfd", duration_s=float(t[-1] - t[0]), lfd_duration_s=float(t[-1] - t[0]))
    rows = distinct_rows(A)
    if len(rows) < 2 or ((pv <= v_lim).all() and (pa <= a_lim).all()):
        return t, A, info
    path = BlendedPath(A[rows], blend_lengths(A[rows]))
    motion, _ = timing.time_path(path, t[rows], v_lim, a_lim, "toppra")
    # Evenly spaced nodes, the last one at the end: a short last step would make the last segment's
    # velocity (from a modified node to the goal) jump.
    ts = np.linspace(0.0, motion.duration, max(int(np.ceil(motion.duration / GRID_S - 1e-9)), 1) + 1)
    Q = motion.at(motion.t[0] + ts)[0]
    Q[0], Q[-1] = A[rows[0]], A[rows[-1]]
    ts = ts + t[0]
    info.update(method=motion.method, duration_s=float(ts[-1] - ts[0]))
    return ts, Q, info


def ramp_limits(limits: KinematicLimits) -> KinematicLimits:
    """``limits`` with the acceleration share the phase-rate ramps may use (see the module notes)."""
    acc = (1.0 - PATH_ACCELERATION_SHARE) * np.asarray(limits.acceleration, dtype=float)
    return KinematicLimits(limits.names, limits.velocity, acc, limits.jerk, limits.defaulted, limits.source)
