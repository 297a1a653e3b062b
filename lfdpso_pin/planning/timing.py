"""Time parameterization of a plan under the robot's limits: its motion in time, retimed two ways.

A plan is waypoints ``q`` at the DMP's times ``t``. Its motion (:class:`Trajectory`) runs along the
:class:`~lfdpso_pin.planning.blend.BlendedPath` through those waypoints (the checked polyline, its
corners cut by arcs that the path check covers), with a time law ``s(t)``: a C1 piecewise cubic in
time (a cubic Hermite spline through knots ``(t_k, s_k, sdot_k)``), at rest at both ends and at every
sharp corner. ``qd = q'(s) sdot`` and ``qdd = q''(s) sdot^2 + q'(s) sddot`` are exact.

Time laws (:func:`time_path`):

``"lfd"``
    The DMP's own timing: the waypoints' path positions at the DMP's times, joined by a monotone
    (PCHIP) time law. Nothing is scaled: the motion may break the limits (then it is reported so).
``"dmp"``
    The same time law scaled uniformly, ``t -> k t``: the demonstration's timing shape is kept, and ``k``
    is the smallest factor that fits the whole motion within the scaled limits (velocities scale by
    ``1/k``, accelerations by ``1/k^2``; ``k < 1`` speeds up a demonstration slower than the limits).
``"toppra"``
    Time-optimal along the same path with TOPP-RA (``toppra``), within the scaled velocity and
    acceleration limits, rest to rest between stops; a uniform stretch then absorbs what TOPP-RA's
    discretization leaves between its grid points.

Every law is verified on its own samples (:func:`peaks`, with both sides of every knot) and
stretched if needed so that the peaks stay within :data:`FILL` of the scaled limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from ..errors import LfdPsoError
from ..world.self_collision import EXACT_BELOW
from .blend import BlendedPath, blend_lengths, distinct_rows

__all__ = ["Trajectory", "time_path", "peaks", "METHODS", "FILL"]

METHODS = ("dmp", "toppra", "lfd")
#: Fraction of a scaled limit the retimed peaks aim at: the rest covers the sampling of the check.
FILL = 0.995
#: Samples per time-law interval when the peaks are searched (plus both sides of every knot).
_SAMPLES = 24
#: TOPP-RA's grid: at least this many intervals over the path, plus every piece boundary of the path.
_TOPPRA_GRID = 200


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A path and its time law: ``q(t) = path(s(t))`` (joint angles).

    Attributes
    ----------
    path : BlendedPath
    t, s, sd : ndarray
        The time law's knots: times (s), path positions and path speeds (read-only).
    method : str
        The law that made it (:data:`METHODS`).
    """

    path: BlendedPath
    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    method: str = "dmp"
    _law: object = field(default=None, repr=False)

    def __post_init__(self):
        for k in ("t", "s", "sd"):
            a = np.array(getattr(self, k), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, k, a)
        if self.t.ndim != 1 or len(self.t) < 2 or not (np.diff(self.t) > 0).all():
            raise LfdPsoError("a motion's knot times must increase")
        object.__setattr__(self, "_law", CubicHermiteSpline(self.t, self.s, self.sd))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def law(self, t, order: int = 0) -> np.ndarray:
        """``s``, ``sdot`` or ``sddot`` at times ``t`` (clipped to the motion's span)."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        return self._law(t, order)

    def at(self, t, side: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` at times ``t`` (M,), joint angles and their derivatives, (M, n) each.

        ``side`` (+-1) evaluates the path's curvature just after or before each point: at a piece
        boundary of the path the acceleration jumps.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, sd, sdd = self.law(t), self.law(t, 1), self.law(t, 2)
        if side:
            # Just inside the neighbouring piece; the position and the tangent are continuous there.
            s_c = np.clip(s + side * 1e-9 * max(self.path.length, 1e-12), 0.0, self.path.length)
            (q, d1), d2 = self.path.orders(s, (0, 1)), self.path(s_c, 2)
        else:
            q, d1, d2 = self.path.orders(s)
        return q, d1 * sd[:, None], d2 * (sd * sd)[:, None] + d1 * sdd[:, None]

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t, q, qd, qdd)`` every ``dt`` seconds from 0, the last sample exactly at the end."""
        n = int(np.floor(self.duration / dt + 1e-9))
        t = np.r_[self.t[0] + dt * np.arange(n + 1), self.t[-1]]
        if t[-2] >= self.t[-1] - 1e-12:
            t = t[:-1]
            t[-1] = self.t[-1]
        q, qd, qdd = self.at(t)
        return t - self.t[0], q, qd, qdd

    def stretched(self, k: float) -> Trajectory:
        """The same path, ``k`` times slower (``t -> k t``): velocities ``/ k``, accelerations ``/ k^2``."""
        return Trajectory(self.path, self.t * k, self.s, self.sd / k, self.method)

    def waypoint_times(self, index) -> np.ndarray:
        """When the motion passes the path positions of the waypoints ``index`` (the path's rows)."""
        return _times_of(self, self.path.waypoint_s[index], self.t, np.maximum.accumulate(self.s))

    def to_dict(self) -> dict:
        """The time law's knots (the path is rebuilt from the plan's waypoints and ``ell``)."""
        return {"method": self.method, "t": self.t.tolist(), "s": self.s.tolist(), "sd": self.sd.tolist()}


def _times_of(m: Trajectory, s_targets: np.ndarray, t_fine: np.ndarray, s_fine: np.ndarray) -> np.ndarray:
    """When the law reaches the path positions ``s_targets``: interpolation, then Newton steps on the cubic."""
    t = np.interp(s_targets, s_fine, t_fine)
    for _ in range(4):
        sd = m.law(t, 1)
        ok = sd > 1e-12
        t = np.where(ok, t - (m.law(t) - s_targets) / np.where(ok, sd, 1.0), t)
        t = np.clip(t, m.t[0], m.t[-1])
    return t


def _knot_times(m: Trajectory) -> np.ndarray:
    """Times where the acceleration may peak or jump: dense samples of every law interval and the left limit
    at its knots, the instants the law passes the path's piece boundaries (where the curvature jumps), and
    points inside every piece."""
    f = np.linspace(0.0, 1.0, _SAMPLES, endpoint=False)
    t = np.r_[(m.t[:-1, None] + f[None] * np.diff(m.t)[:, None]).ravel(), m.t[-1]]
    s = np.maximum.accumulate(m.law(t))
    kn = m.path.knots
    inner = (kn[:-1, None] + np.linspace(0.0, 1.0, 5)[None, 1:-1] * np.diff(kn)[:, None]).ravel()
    # The law is C1: its acceleration jumps at its knots, so their left limits are taken too.
    left = m.t[1:] - 1e-9 * max(m.duration, 1e-12)
    return np.unique(np.r_[t, left, _times_of(m, np.r_[kn, inner], t, s)])


def peaks(m: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's peak ``|qd|`` and ``|qdd|`` over the motion (both sides of the path's junctions)."""
    t = _knot_times(m)
    s, sd, sdd = m.law(t), m.law(t, 1), m.law(t, 2)
    eps = 1e-9 * max(m.path.length, 1e-12)
    # The curvature on both sides of a junction (the tangent is continuous): the path at s, s + eps and s - eps
    # in one lookup (each sample's value is the one a call of its own gives).
    n = len(s)
    shifted = np.r_[s, np.clip(s + eps, 0.0, m.path.length), np.clip(s - eps, 0.0, m.path.length)]
    d1, d2 = m.path.orders(shifted, (1, 2))
    d1 = d1[:n]
    pa = np.zeros(m.path.dof)
    for k in range(3):
        pa = np.maximum(pa, np.abs(d2[k * n : (k + 1) * n] * (sd * sd)[:, None] + d1 * sdd[:, None]).max(axis=0))
    return np.abs(d1 * sd[:, None]).max(axis=0), pa


def _lfd_law(path: BlendedPath, t) -> Trajectory:
    """The DMP's timing on the path: a monotone (PCHIP) law through the waypoints' path positions, at rest at stops."""
    t = np.asarray(t, dtype=float)
    s = path.waypoint_s
    sd = PchipInterpolator(t, s)(t, 1) if len(t) > 2 else np.zeros(len(t))
    sd = np.maximum(sd, 0.0)
    sd[np.isin(s, path.stops)] = 0.0
    return Trajectory(path, t, s, sd, "lfd")


class _ToppraPath:
    """A span ``[a, b]`` of a :class:`BlendedPath` as toppra's geometric path (position ``s - a``)."""

    def __init__(self, path: BlendedPath, a: float, b: float):
        self.path, self.a, self.b = path, a, b
        self.dof = path.dof
        self.path_interval = np.array([0.0, b - a])

    def __call__(self, ss, order: int = 0):
        scalar = np.ndim(ss) == 0
        s = np.atleast_1d(np.asarray(ss, dtype=float)) + self.a
        out = self.path(s, order)
        if order == 2:
            # At a junction the curvature jumps, and TOPP-RA sees the path at its grid points only: there it
            # gets the larger side's (the arc's), so that the constraint holds on both sides.
            left = self.path(s - 1e-9 * max(self.path.length, 1e-12), 2)
            at_knot = np.isin(s, self.path.knots)
            bigger = np.linalg.norm(left, axis=1) > np.linalg.norm(out, axis=1)
            out = np.where((at_knot & bigger)[:, None], left, out)
        return out[0] if scalar else out

    # toppra's geometric-path interface names its methods eval/evald/evaldd: a method of this class that
    # evaluates the path at ``ss``, not the builtin eval; nothing here reads or executes text.
    def eval(self, ss):
        return self(ss, 0)

    def evald(self, ss):
        return self(ss, 1)

    def evaldd(self, ss):
        return self(ss, 2)

    @property
    def waypoints(self):
        return None


def _toppra_law(path: BlendedPath, v_lim, a_lim) -> Trajectory | None:
    """TOPP-RA between consecutive stops, concatenated; None when TOPP-RA finds no parameterization."""
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    toppra.setup_logging("CRITICAL")  # its warnings are not ours to print: a failure returns None here
    vc = constraint.JointVelocityConstraint(np.c_[-v_lim, v_lim])
    ac = constraint.JointAccelerationConstraint(
        np.c_[-a_lim, a_lim], discretization_scheme=constraint.DiscretizationType.Interpolation
    )
    ts, ss, sds = [0.0], [0.0], [0.0]
    step = path.length / _TOPPRA_GRID
    for a, b in zip(path.stops[:-1], path.stops[1:]):
        inner = path.knots[(path.knots > a) & (path.knots < b)]
        edges = np.unique(np.r_[a, inner, b])
        pieces = [
            np.linspace(lo, hi, max(int(np.ceil((hi - lo) / step)), 1) + 1) for lo, hi in zip(edges[:-1], edges[1:])
        ]
        grid = np.unique(np.concatenate(pieces))
        inst = algo.TOPPRA([vc, ac], _ToppraPath(path, a, b), gridpoints=grid - a, solver_wrapper="seidel")
        sdd, sd, _ = inst.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            return None
        sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
        sd[0] = sd[-1] = 0.0
        ds = np.diff(grid)
        vs = sd[:-1] + sd[1:]
        if (vs <= 0).any():
            return None
        dt = 2.0 * ds / vs  # constant path acceleration on each interval (TOPP-RA's model)
        ts.extend(ts[-1] + np.cumsum(dt))
        ss.extend(grid[1:])
        sds.extend(sd[1:])
    return Trajectory(path, np.array(ts), np.array(ss), np.array(sds), "toppra")


def time_path(path: BlendedPath, t_lfd, v_lim, a_lim, method: str = "dmp") -> tuple[Trajectory, dict]:
    """The motion along ``path`` by ``method`` (:data:`METHODS`) within ``v_lim``, ``a_lim`` (already scaled).

    Returns
    -------
    motion : Trajectory
    info : dict
        ``stretch`` (the uniform factor applied to the law; for ``"dmp"`` the DMP's slow-down) and, for
        ``"toppra"``, ``toppra_failed`` when TOPP-RA found nothing and the ``"dmp"`` law was used;
        ``peaks``: each joint's peak ``|qd|`` and ``|qdd|`` (:func:`peaks`) of the motion.
    """
    if method not in METHODS:
        raise LfdPsoError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    base = _lfd_law(path, t_lfd)
    if method == "lfd" or path.length == 0:
        return base, {"stretch": 1.0, "peaks": peaks(base)}
    return stretch_to_limits(base, peaks(base), v_lim, a_lim, method)


def stretch_to_limits(base: Trajectory, base_peaks, v_lim, a_lim, method: str) -> tuple[Trajectory, dict]:
    """:func:`time_path` for ``"dmp"`` or ``"toppra"`` from the DMP's law ``base`` on the path and its
    :func:`peaks` (``"dmp"`` stretches that law itself: its peaks need not be measured again)."""
    path = base.path
    info = {}
    m = base
    if method == "toppra":
        tm = _toppra_law(path, np.asarray(v_lim, dtype=float), np.asarray(a_lim, dtype=float))
        if tm is None:
            info["toppra_failed"] = True
        else:
            m = tm
    pv, pa = base_peaks if m is base else peaks(m)
    # The uniform stretch k that brings the peaks to FILL of the limits (the binding one exactly).
    k = float(max((pv / v_lim).max() / FILL, np.sqrt((pa / a_lim).max() / FILL)))
    if m.method == "toppra":
        k = max(k, 1.0)  # TOPP-RA is the fastest: only a residual over the limits is stretched away
    motion = m.stretched(k)
    # Under t -> k t the peaks scale exactly: velocities by 1 / k, accelerations by 1 / k^2.
    info.update(stretch=k, peaks=(pv / k, pa / (k * k)))
    return Trajectory(motion.path, motion.t, motion.s, motion.sd, method), info


# ---------------------------------------------------------------------- a plan's timing
def check_digest(Q) -> str:
    """A fingerprint of the waypoints a path check was made on (the blends reuse its minimum only for them)."""
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(np.asarray(Q, dtype=float)).tobytes()).hexdigest()[:16]


def _coverage(Q, scene, report, digest: str, self_collision=None) -> tuple[np.ndarray, dict]:
    """The blends' tangent lengths for waypoints ``Q`` (angles) and how they were proven (report entry).

    The arm's clearance of itself (``self_collision``) is kept like its clearance of the obstacles: a body
    pair's distance changes no faster than the joints between the two bodies move them, a bound within the
    scene's swept bound (and, without obstacles, its own per-pair bound)."""
    own = None if self_collision is None else self_collision.clearance(Q)
    if scene is None and own is None:
        return blend_lengths(Q), {"covered_by": "no obstacles: half-segment rule only"}
    if scene is None:
        lever = self_collision.reach
        D = (np.abs(np.diff(Q, axis=0)) @ lever.T).max(axis=1, initial=0.0)
        return blend_lengths(Q, own, D, float(np.linalg.norm(lever, axis=1).max())), {
            "covered_by": "the arm's clearance of itself at the waypoints",
            "min_waypoint_clearance_m": float(own.min()),
        }
    # The waypoints' distances of the plan's own checks (the same waypoints bit for bit), or computed here.
    w = scene.path_checker.waypoint_clearance(Q)
    w = w if own is None else np.minimum(w, own)
    D = scene.swept_bound(Q)
    try:
        reach = float(np.linalg.norm(scene.reach))
    except LfdPsoError as exc:  # no swept bound for this arm: no proof, so no arc (stops at every corner)
        return np.zeros(max(len(Q) - 2, 0)), {"covered_by": f"none ({exc}): the motion stops at every waypoint"}
    floor = 0.0
    arm = report.arm
    k = None if arm is None else arm.substeps_per_segment
    if arm is not None and arm.check_digest == digest and arm.collision_free and isinstance(k, int):
        floor = float(arm.min_distance_m) - 0.5 * float(D.max(initial=0.0)) / (k + 1)
        if own is not None:  # and the arm's check of itself, on the same waypoints (exact below EXACT_BELOW)
            floor = min(floor, _self_floor(Q, self_collision, report.self_collision))
    return blend_lengths(Q, w, D, reach, max(floor, 0.0)), {
        "covered_by": "the arm's clearance at the waypoints" + (" and the path check's minimum" if floor > 0 else ""),
        "min_waypoint_clearance_m": float(w.min()),
        "check_floor_m": floor,
    }


def _self_floor(Q, self_collision, rep) -> float:
    """A lower bound on the arm's distance to itself anywhere on the polyline, from its path check (0: none)."""
    k = None if rep is None else rep.substeps_per_segment
    if rep is None or not rep.collision_free or not isinstance(k, int) or rep.min_distance_m is None:
        return 0.0
    D = (np.abs(np.diff(Q, axis=0)) @ self_collision.reach.T).max(initial=0.0)
    return min(float(rep.min_distance_m), EXACT_BELOW) - 0.5 * float(D) / (k + 1)


def time_plan(
    Q, t, limits, scene, report, *, velocity_scale=1.0, acceleration_scale=1.0, method="dmp", self_collision=None
):
    """The motion of a plan's waypoints ``Q`` (angles, (N, nv)) at the DMP's times ``t``, and its report.

    Returns ``(motion, rows, entry)``: the :class:`Trajectory`, the rows of ``Q`` on its path (repeated
    waypoints merged) and ``report.motion`` (see :meth:`lfdpso_pin.Plan.retime`); ``report`` is the plan's
    :class:`~lfdpso_pin.planning.report.PlanReport`, whose arm check the blends may use.
    """
    if method not in METHODS:
        raise LfdPsoError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    return time_plan_methods(
        Q, t, limits, scene, report, (method,), velocity_scale=velocity_scale,
        acceleration_scale=acceleration_scale, self_collision=self_collision,
    )[0]  # fmt: skip


def time_plan_methods(
    Q,
    t,
    limits,
    scene,
    report,
    methods,
    *,
    velocity_scale=1.0,
    acceleration_scale=1.0,
    self_collision=None,
    prepared=None,
) -> list:
    """:func:`time_plan` by each of ``methods`` on one path: the path, its blends' proof and the DMP's law are
    built once (or taken from ``prepared``, a :class:`Prepared` of :func:`prepare` whose inputs are these).
    ``methods`` after ``"lfd"`` are timed only when the LfD's own timing breaks a limit (``None`` in their
    place otherwise): :meth:`lfdpso_pin.LfdPsoPlanner.plan`'s default, ``("lfd", "dmp")``."""
    v_lim, a_lim = limits.scaled(velocity_scale, acceleration_scale)
    t = np.asarray(t, dtype=float)
    if prepared is None or not prepared.fits(Q, t, scene, report, self_collision):
        prepared = prepare(Q, t, scene, report, self_collision)
    rows, cover, base, base_peaks = prepared.rows, prepared.cover, prepared.base, prepared.base_peaks
    if base.path.length == 0:
        methods = ("lfd",) * len(methods)  # nothing to time: at rest (time_path's rule)
    out, within = [], False
    for method in methods:
        if within:
            out.append(None)
            continue
        if method == "lfd":
            motion, info = base, {"stretch": 1.0, "peaks": base_peaks}
        else:
            motion, info = stretch_to_limits(base, base_peaks, v_lim, a_lim, method)
        entry = timing_entry(motion, limits, v_lim, a_lim, velocity_scale, acceleration_scale, t, dict(cover), info)
        within = method == "lfd" and entry["within_limits"]
        out.append((motion, rows, entry))
    return out


@dataclass(frozen=True, eq=False)
class Prepared:
    """What a plan's timing builds before any method, for its waypoints, DMP times, scene and checks: the rows
    of the path, the blends' proof (``cover``), the DMP's law on the path (``base``) and its :func:`peaks`.

    None of it depends on the scales or the method, so a plan re-timed (``plan()`` then ``retime(...)``) reuses
    it, and only when :meth:`fits`: the same waypoints and times (bit for bit), the same scene and self-collision
    objects (immutable), and the same records of the checks the proof reads.
    """

    key: tuple
    scene: object
    self_collision: object
    rows: np.ndarray
    cover: dict
    base: Trajectory
    base_peaks: tuple

    def fits(self, Q, t, scene, report, self_collision) -> bool:
        return scene is self.scene and self_collision is self.self_collision and _key(Q, t, report) == self.key


def _key(Q, t, report) -> tuple:
    """The inputs of the proof besides the scene: the waypoints and times, and what it reads of the checks."""
    arm, own = report.arm, report.self_collision
    return (
        check_digest(Q),
        check_digest(t),
        None if arm is None else (arm.check_digest, arm.collision_free, arm.substeps_per_segment, arm.min_distance_m),
        None if own is None else (own.collision_free, own.substeps_per_segment, own.min_distance_m),
    )


def prepare(Q, t, scene, report, self_collision=None) -> Prepared:
    """The :class:`Prepared` timing of waypoints ``Q`` (angles) at the DMP's times ``t``."""
    Q = np.asarray(Q, dtype=float)
    t = np.asarray(t, dtype=float)
    rows = distinct_rows(Q)
    ell, cover = _coverage(Q[rows], scene, report, check_digest(Q), self_collision)
    base = _lfd_law(BlendedPath(Q[rows], ell), t[rows])
    pv, pa = peaks(base)
    for a in (rows, pv, pa):
        a.setflags(write=False)
    return Prepared(_key(Q, t, report), scene, self_collision, rows, cover, base, (pv, pa))


def timing_entry(motion, limits, v_lim, a_lim, vs, a_s, t_lfd, cover, info) -> dict:
    """``report.motion``: the law, the scales, the duration, each joint's peaks as fractions of its limit."""
    pv, pa = info["peaks"]
    fv, fa = pv / limits.velocity, pa / limits.acceleration
    over = (pv > v_lim * (1 + 1e-6)) | (pa > a_lim * (1 + 1e-6))
    return {
        "method": motion.method,
        "velocity_scale": vs,
        "acceleration_scale": a_s,
        "duration_s": motion.duration,
        "lfd_duration_s": float(t_lfd[-1] - t_lfd[0]),
        "stretch": info["stretch"],
        **({"toppra_failed": True} if info.get("toppra_failed") else {}),
        "within_limits": bool(not over.any()),
        "peak_velocity": dict(zip(limits.names, pv.tolist())),
        "peak_acceleration": dict(zip(limits.names, pa.tolist())),
        "peak_velocity_fraction": dict(zip(limits.names, fv.tolist())),
        "peak_acceleration_fraction": dict(zip(limits.names, fa.tolist())),
        "scaled_velocity_limit": dict(zip(limits.names, np.asarray(v_lim).tolist())),
        "scaled_acceleration_limit": dict(zip(limits.names, np.asarray(a_lim).tolist())),
        "limits": limits.to_dict(),
        "acceleration_defaulted": [n for n, d in zip(limits.names, limits.defaulted) if d],
        "blends": {
            "max_deviation_rad": motion.path.max_deviation,
            "stops": len(motion.path.stops),
            **cover,
        },
        "motion": {**motion.to_dict(), "Q": motion.path.Q.tolist(), "ell": _ells(motion.path)},
    }


def _ells(path) -> list:
    return [float(x) for x in path.ell]


def motion_from_entry(entry: dict) -> Trajectory:
    """The :class:`Trajectory` that :func:`timing_entry` recorded (``report.motion["motion"]``)."""
    d = entry["motion"]
    path = BlendedPath(np.asarray(d["Q"], dtype=float), np.asarray(d["ell"], dtype=float))
    return Trajectory(path, d["t"], d["s"], d["sd"], d["method"])


def timing_failures(entry: dict | None) -> list[str]:
    """Each joint over a scaled limit, in words (empty when within them or never timed)."""
    if not entry or entry.get("within_limits", True):
        return []
    out = []
    for kind, unit in (("velocity", "rad/s"), ("acceleration", "rad/s^2")):
        peak, lim = entry[f"peak_{kind}"], entry[f"scaled_{kind}_limit"]
        for name, p in peak.items():
            if p > lim[name] * (1 + 1e-6):
                out.append(
                    f"joint {name} over its {kind} limit by {100 * (p / lim[name] - 1):.3g} % "
                    f"(peak {p:.3g} {unit}, limit {lim[name]:.3g})"
                )
    return out
