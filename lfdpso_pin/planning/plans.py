"""A plan: the trajectory a planner returns, its verdict (:attr:`Plan.success`), and its ``.npz`` file."""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._base.io import check_output, npz_path, parse_json, read_npz, save_npz
from .._base.validation import as_array, as_flag, check_positive
from ..errors import LfdPsoError, TimingWarning
from ..world import attached
from ..world.limits import check_scale
from ..world.obstacles import Sphere, as_obstacles
from ..world.scene import obstacles_from_dicts
from ..world.self_collision import self_collision_of
from . import timing
from .export import SUFFIXES, write_trajectory
from .report import PlanReport

__all__ = ["Plan", "PlanReport", "failures", "DEFAULT_POSITION_TOL", "DEFAULT_ORIENTATION_TOL"]

_PLAN_ARRAYS = ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query")
#: The members :meth:`Plan.load` reads; nothing else in the archive is, so a member that
#: :meth:`Plan.save` writes must be listed here (tests/test_file_defects.py checks it).
_PLAN_KEYS = (*_PLAN_ARRAYS, "collision_free", "success", "report")


@dataclass
class Plan:
    """The result of :meth:`LfdPsoPlanner.plan`.

    Attributes
    ----------
    t : ndarray, (N,)
        Sample times of the waypoints as the DMP timed them (the demonstrations' timing), seconds. The
        motion in time, within the robot's limits, is :attr:`motion` (:meth:`sample`, :meth:`export`);
        it passes the waypoints at ``report.motion["waypoint_times_s"]``.
    q : ndarray, (N, nq)
        The adapted joint trajectory.
    ee : ndarray, (N, 3)
        Its end-effector positions (FK of ``q``), metres.
    q_lfd, ee_lfd : ndarray
        The LfD trajectory before adaptation, same shapes.
    fitness : ndarray, (iterations + 1,)
        Best fitness after initialization and after every iteration (Fig. 7).
    obstacles : list of obstacles
        Every obstacle of the request as typed objects (``collision.Sphere``, ``Box``, ``Capsule``,
        ``Mesh``, ``PointCloud``); an (O, 4) array of sphere rows is accepted and converted.
        :attr:`spheres` gives the spheres as (x, y, z, radius) rows.
    query : ndarray, (3,)
        The goal position (of a pose or configuration goal too); the goal itself is
        ``report.goal.target`` (:meth:`lfdpso_pin.goals.Goal.to_dict`).
    collision_free : bool
        True only if every waypoint and every checked sub-step is clear.
    report : PlanReport
        What was checked and found (:class:`~lfdpso_pin.planning.report.PlanReport`): ``success``, the
        goal and its errors (``report.goal.position_error_m``, ``.orientation_error_rad``), the fitness
        before and after by term, the end effector's and the whole arm's checks, the stages, the time,
        the settings. A flat dict (the JSON form, :meth:`PlanReport.to_dict`) is converted.
    robot : Robot or None
        The robot the plan is for (not saved; pass it to :meth:`load` to attach it again).
    scene : CollisionScene or None
        The scene the plan was checked in (not saved): :meth:`retime` sizes its blends from it, and
        builds it again from ``robot``, ``obstacles`` and ``report.planner.r_safe`` when it is None.
    motion : lfdpso_pin.planning.timing.Trajectory or None
        The motion in time (:meth:`retime`), which :meth:`sample` and :meth:`export` read; saved in
        ``report.motion`` and rebuilt by :meth:`load`.
    """

    t: np.ndarray
    q: np.ndarray
    ee: np.ndarray
    q_lfd: np.ndarray
    ee_lfd: np.ndarray
    fitness: np.ndarray
    obstacles: list
    query: np.ndarray
    collision_free: bool
    report: PlanReport = field(default_factory=PlanReport)
    robot: object = field(default=None, repr=False, compare=False)
    scene: object = field(default=None, repr=False, compare=False)
    motion: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        self.obstacles = as_obstacles(self.obstacles)
        if not isinstance(self.report, PlanReport):
            self.report = PlanReport.from_dict(self.report)
        entry = self.report.motion
        if self.motion is None and isinstance(entry, dict) and "motion" in entry:
            try:
                self.motion = timing.motion_from_entry(entry)
            except (KeyError, TypeError, ValueError, IndexError) as exc:  # a plan file's report, as read
                raise LfdPsoError(f"malformed report.motion: its motion cannot be rebuilt ({exc})") from None
            Q, q = self.motion.path.Q, np.asarray(self.q, dtype=float)
            # A stale record (its waypoints are not the plan's) is refused, not replayed.
            if Q.shape[1] == q.shape[1] and not np.array_equal(Q, q[timing.distinct_rows(q)]):
                raise LfdPsoError("report.motion is for other waypoints than the plan's q: retime the plan again")

    def __getstate__(self) -> dict:
        # A pickled plan (a batch worker's result) leaves its scene behind: a CollisionScene holds locks and
        # Coal data that do not pickle; retime() builds it again from the robot and the obstacles.
        return {**self.__dict__, "scene": None, "_prepared": None}

    @property
    def success(self) -> bool:
        """The plan is clear (the whole arm in joint space, the end effector in Cartesian space, and the arm of
        itself in both) and ends at its goal within the planner's ``position_tol`` and ``orientation_tol``.

        :attr:`failures` says what failed otherwise."""
        return bool(self.report.success)

    @property
    def failures(self) -> list[str]:
        """What keeps the plan from :attr:`success`, in words (empty on success)."""
        return failures(self.report, self.collision_free)

    # ------------------------------------------------------------------ in time
    def retime(self, velocity_scale=1.0, acceleration_scale=1.0, method: str = "dmp", *, scene=None) -> Plan:
        """A new plan on the same path, timed within the robot's limits times MoveIt's scaling factors.

        The path is the one that was checked: the plan's waypoints joined by straight joint-space
        segments, each corner cut by a circular arc sized so that the check covers it (the arc is proven
        to keep at least half the clearance it starts from; see :mod:`lfdpso_pin.planning.blend`). The
        motion starts and ends at rest, and stops at a waypoint where no arc is proven clear. The path, its
        proof and the DMP's law on it do not depend on the scales or the method: a plan re-timed in the scene
        it was timed in (``plan()`` then ``retime(...)``) reuses them when its waypoints, times and checks are
        those they were made from (:class:`~lfdpso_pin.planning.timing.Prepared`).

        Parameters
        ----------
        velocity_scale, acceleration_scale : float in (0, 1]
            Fractions of the limits (:attr:`lfdpso_pin.Robot.limits`), as MoveIt's scaling factors.
        method : {"dmp", "toppra", "lfd"}
            ``"dmp"``: the DMP's time scaled uniformly, keeping the demonstration's timing shape: the
            smallest factor that fits the whole motion (a demonstration slower than the limits is sped
            up). ``"toppra"``: time-optimal on the path (TOPP-RA), the fastest motion on it. ``"lfd"``: the
            DMP's own timing unchanged (the plan fails if it breaks a limit).
        scene : CollisionScene, optional
            The scene the plan was checked in; default :attr:`scene`, else one built from the plan.

        Returns
        -------
        Plan
            The same waypoints ``q`` and DMP times ``t``; ``motion`` the motion in time, and
            ``report.motion`` the method, scales, ``duration_s``, each joint's peak velocity and
            acceleration and their fractions of its limit, ``within_limits``, the limits used and which
            accelerations were defaulted. :attr:`success` needs the motion within the scaled limits.
        """
        check_scale(velocity_scale, "velocity_scale")
        check_scale(acceleration_scale, "acceleration_scale")
        if method not in timing.METHODS:
            raise LfdPsoError(f"method must be one of {', '.join(map(repr, timing.METHODS))}, got {method!r}")
        return self._timed((method,), velocity_scale, acceleration_scale, scene)[0]

    def _timed(self, methods, velocity_scale, acceleration_scale, scene) -> list:
        """:meth:`retime` by each of ``methods`` (:func:`~lfdpso_pin.planning.timing.time_plan_methods`: the
        path and its proof built once; None for a method after ``"lfd"`` when the LfD's timing is within)."""
        scene, timed, prep = self._timings(methods, velocity_scale, acceleration_scale, scene)
        return [None if m is None else self._with_motion(*m, scene, prep) for m in timed]

    def _timings(self, methods, velocity_scale, acceleration_scale, scene) -> tuple:
        """``(scene, timed, prepared)``: the scene, :func:`~lfdpso_pin.planning.timing.time_plan_methods`' motions
        by ``methods`` and what they were prepared from, before any plan is made of them (:meth:`_timed`)."""
        robot = self.robot
        if robot is None:
            raise LfdPsoError("this plan has no robot attached: load it with Plan.load(path, robot=...) to retime it")
        _check_robot(self.report, robot, "this plan")  # a robot swapped after load: its blends would be unchecked
        scene = scene if scene is not None else self.scene if self.scene is not None else self._rebuild_scene()
        allowed = self.report.planner.allowed_collisions
        if scene is not None and allowed is not None and _pairs(scene.allowed_collisions) != _pairs(allowed):
            raise LfdPsoError(
                f"this plan was checked allowing the contacts {_pairs(allowed) or 'none'}; the scene given allows "
                f"{_pairs(scene.allowed_collisions) or 'none'}: retime it in the scene it was checked in"
            )
        Q, own = self._angles(), self_collision_of(robot)  # the blends keep the arm's clearance of itself too
        # The path, its proof and the DMP's law do not depend on the scales or the method: a plan re-timed in the
        # same scene (plan() then retime()) reuses them, when they were made from the same inputs (fits).
        prep = getattr(self, "_prepared", None)
        if prep is None or not prep.fits(Q, self.t, scene, self.report, own):
            prep = timing.prepare(Q, self.t, scene, self.report, own)
        timed = timing.time_plan_methods(
            Q, self.t, robot.limits, scene, self.report, methods, velocity_scale=velocity_scale,
            acceleration_scale=acceleration_scale, self_collision=own, prepared=prep,
        )  # fmt: skip
        self._prepared = prep
        return scene, timed, prep

    def _with_motion(self, motion, rows, entry, scene, prepared=None) -> Plan:
        """This plan with ``motion`` (its path's rows of the waypoints, ``entry`` its ``report.motion``); ``prepared``:
        what its timing was prepared from, which a re-timing of the plan reuses."""
        # When the motion passes each waypoint (a repeated waypoint: with the one it repeats).
        at = motion.waypoint_times(np.arange(len(rows)))[np.searchsorted(rows, np.arange(len(self.t)), "right") - 1]
        entry["waypoint_times_s"] = [float(x) for x in at]
        old = self.report
        path_success = old.success if old.path_success is None else old.path_success
        report = dataclasses.replace(
            old, path_success=bool(path_success), motion=entry, success=bool(path_success and entry["within_limits"])
        )
        plan = dataclasses.replace(self, report=report, scene=scene, motion=motion)
        if prepared is not None:
            plan._prepared = prepared
        return plan

    def _angles(self) -> np.ndarray:
        """The waypoints as joint angles (nv), unwrapped for continuous joints: the path that is timed."""
        Q = self.robot.angles(self.q)
        return np.unwrap(Q, axis=0) if self.robot.nq != self.robot.nv else Q

    def _within_limits(self, scene=None, velocity_scale=1.0, acceleration_scale=1.0) -> Plan:
        """The plan in time as :meth:`lfdpso_pin.LfdPsoPlanner.plan` returns it: the DMP's own timing when
        it keeps within the scaled limits, else retimed by ``"dmp"`` (uniform slow-down), with a
        :class:`~lfdpso_pin.errors.TimingWarning` that says so. ``scene`` is the one the plan was checked in:
        its check's minimum distance then serves the blends (recorded as ``report.arm.check_digest``)."""
        arm = self.report.arm
        if scene is not None and arm is not None and arm.min_distance_m is not None:
            digest = timing.check_digest(self._angles())
            self.report = dataclasses.replace(self.report, arm=dataclasses.replace(arm, check_digest=digest))
        check_scale(velocity_scale, "velocity_scale")
        check_scale(acceleration_scale, "acceleration_scale")
        scene, (lfd, dmp), prep = self._timings(("lfd", "dmp"), velocity_scale, acceleration_scale, scene)
        if dmp is None:  # the LfD's timing is within the limits
            return self._with_motion(*lfd, scene, prep)
        plan = self._with_motion(*dmp, scene, prep)  # the plan in the LfD's timing is not made: not returned
        tm = plan.report.motion
        worst = max(max(tm["peak_velocity_fraction"].values()), max(tm["peak_acceleration_fraction"].values()))
        over = "; ".join(timing.timing_failures(lfd[2])[:2])
        warnings.warn(
            f"the demonstrations' timing breaks the robot's limits ({over}): the plan was retimed, "
            f"{tm['lfd_duration_s']:.3g} s -> {tm['duration_s']:.3g} s (uniform slow-down, peak {100 * worst:.0f} % "
            "of a limit; Plan.retime(method='toppra') is faster)",
            TimingWarning,
            stacklevel=3,
        )
        return plan

    def _rebuild_scene(self):
        """The scene of the plan's check, from its robot, obstacles and ``r_safe``; None without obstacles or
        without enabled collision geometry (then the plan had no whole-arm check either: ``report.arm`` is None)."""
        cm = getattr(self.robot, "collision_model", None)
        if not self.obstacles or cm is None or all(go.disableCollision for go in cm.geometryObjects):
            return None
        from ..world.collision import CollisionScene

        setup = self.report.planner
        return CollisionScene(
            self.robot,
            self.obstacles,
            r_safe=float(setup.r_safe or 0.001),
            allowed_collisions=[tuple(p) for p in setup.allowed_collisions or ()],
        )

    def sample(self, dt: float = 0.01):
        """The motion sampled every ``dt`` seconds: ``(t, q, qd, qdd)``, the last sample at the end.

        ``q`` are joint angles (nv; as Pinocchio configurations for arms without continuous joints,
        where they are the same), ``qd`` and ``qdd`` their derivatives (rad/s, rad/s^2).

        Raises
        ------
        LfdPsoError
            A plan with no motion (call :meth:`retime`), a ``dt`` that is not > 0 or that would make
            more than 10^7 samples.
        """
        m = self._motion()
        dt = check_positive(dt, "dt")
        if m.duration / dt > 1e7:
            raise LfdPsoError(
                f"dt {dt:g} s makes {m.duration / dt:.3g} samples of a {m.duration:.3g} s motion (max 1e7)"
            )
        return m.sample(dt)

    def export(self, path, dt: float = 0.01) -> Path:
        """Write the motion sampled every ``dt`` s, by suffix: ``.csv``, ``.json`` or ``.yaml`` (a
        ``trajectory_msgs/JointTrajectory``; see :func:`lfdpso_pin.planning.export.write_trajectory`).

        Returns the path written (atomically)."""
        path = Path(path)
        if path.suffix.lower() not in SUFFIXES:
            raise LfdPsoError(f"cannot export to {path}: the suffix must be one of {', '.join(SUFFIXES)}")
        check_output(path, "export")
        t, q, qd, qdd = self.sample(dt)
        names = list(((self.report.motion or {}).get("limits") or {}).get("joints", {}))
        names = names if len(names) == q.shape[1] else [f"joint{i + 1}" for i in range(q.shape[1])]
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_trajectory(path, list(names), t, q, qd, qdd)

    def _motion(self):
        if self.motion is None:
            raise LfdPsoError("this plan has no motion in time: call plan.retime() first (plans from plan() have one)")
        return self.motion

    @property
    def spheres(self) -> np.ndarray:
        """The sphere obstacles as rows (x, y, z, radius), metres, shape (O, 4)."""
        rows = [[*o.center, o.radius] for o in as_obstacles(self.obstacles) if isinstance(o, Sphere)]
        return np.array(rows, dtype=float).reshape(-1, 4)

    def save(self, path) -> Path:
        """Write the plan as ``.npz`` (no pickles): the arrays, ``collision_free`` and the report as JSON.

        ``obstacles`` is saved as the (O, 4) array of the spheres (the format of earlier versions);
        every obstacle, typed, is in ``report.obstacles`` (scene-file entries), from which
        :meth:`load` rebuilds :attr:`obstacles`. Returns the path written (``.npz`` is appended when
        missing, as numpy does).
        """
        path = npz_path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {
            k: np.asarray(self.spheres if k == "obstacles" else getattr(self, k), dtype=float) for k in _PLAN_ARRAYS
        }
        return save_npz(
            path,
            **arrays,
            collision_free=np.array(bool(self.collision_free)),
            success=np.array(self.success),
            report=np.array(json.dumps(self.report.to_dict(), default=_json_default)),
        )

    @classmethod
    def load(cls, path, robot=None) -> Plan:
        """Read a plan written by :meth:`save`, every field checked.

        Raises
        ------
        LfdPsoError
            One line for any bad file: pickled objects, missing, non-numeric, inconsistent or
            non-finite arrays, a ``collision_free`` that is not a stored bool (``"no"`` and NaN
            are refused, not read as True), a report that is not a JSON object of bounded depth.
            A scene that cannot be rebuilt only warns (see :attr:`obstacles`).
        """
        z = read_npz(path, "plan file", keys=_PLAN_KEYS)
        missing = [k for k in (*_PLAN_ARRAYS, "collision_free") if k not in z]
        if missing:
            raise LfdPsoError(f"{path} is not a plan file: missing {', '.join(missing)}")
        # The fitness history may hold +inf (a swarm with no finite particle yet), never NaN.
        a = {k: as_array(z[k], f"{path}: {k}", finite=False) for k in _PLAN_ARRAYS}
        N = a["t"].shape[0] if a["t"].ndim == 1 else -1
        shapes_ok = (
            N >= 2
            and a["q"].ndim == 2
            and a["q"].shape[0] == N
            and a["q_lfd"].shape == a["q"].shape
            and a["ee"].shape == (N, 3)
            and a["ee_lfd"].shape == (N, 3)
            and a["fitness"].ndim == 1
            and a["obstacles"].ndim == 2
            and a["obstacles"].shape[1] == 4
            and a["query"].shape == (3,)
        )
        if not shapes_ok:
            got = ", ".join(f"{k} {v.shape}" for k, v in a.items())
            raise LfdPsoError(f"{path} is not a consistent plan file: {got}")
        for k, v in a.items():
            if np.isnan(v).any() or (k != "fitness" and not np.isfinite(v).all()):
                raise LfdPsoError(f"{path} is not a valid plan file: {k} contains NaN or inf")
        flat = _load_report(z, path)  # the JSON object, of any release
        collision_free = as_flag(z["collision_free"], f"{path}: collision_free")
        if "success" in z:
            flat["success"] = as_flag(z["success"], f"{path}: success")
        elif "success" not in flat:
            # A file written before goals were checked: its goal error (m) against the default 1 mm.
            err = flat.get("goal_error_m")
            if isinstance(err, (int, float)) and "goal_position_error_m" not in flat:
                flat.update(goal_position_error_m=float(err), position_tol=DEFAULT_POSITION_TOL)
            clear = collision_free if flat.get("space") == "joint" else flat.get("ee_collision_free")
            flat["success"] = bool(clear is True and isinstance(err, (int, float)) and err <= DEFAULT_POSITION_TOL)
        try:
            report = PlanReport.from_dict(flat)
        except LfdPsoError as exc:
            raise LfdPsoError(f"{path}: malformed report: {exc}") from None
        a["obstacles"] = _load_obstacles(path, a["obstacles"], report.obstacles)
        if robot is not None:
            _check_robot(report, robot, str(path))
        return cls(**a, collision_free=collision_free, report=report, robot=robot)

    def __repr__(self) -> str:
        r = self.report
        fi, ff = r.fitness.initial, r.fitness.final
        fit = f"{fi:.6g} -> {ff:.6g}" if fi is not None and ff is not None else "n/a"
        wall = r.timing.wall_time_s
        verdict = "SUCCESS" if self.success else "FAILED: " + "; ".join(self.failures)
        if self.success and not self.collision_free:
            verdict += " (Cartesian space: the end-effector path is clear, the arm is not)"
        return (
            f"Plan({r.planner.space or '?'} space, N={len(self.t)} waypoints, nq={self.q.shape[1]}, "
            f"{'collision-free' if self.collision_free else 'IN COLLISION'}\n"
            f"     {verdict}\n"
            f"     fitness {fit}, result from stage {r.result_stage or '?'!r}, "
            f"{len(self.obstacles)} obstacle(s)\n"
            f"     wall time {wall if wall is None else f'{wall:.4g} s'})"
        )

    __str__ = __repr__

    def to_html(self, path, robot=None, **kwargs) -> Path:
        """Export a self-contained MeshCat scene (robot, obstacles, trails, animation) as HTML.

        ``kwargs`` go to :func:`lfdpso_pin.viz.plan_to_html` (``loop=True``, ``view_direction``, ...).
        """
        from ..viz.viewer import plan_to_html

        robot = robot or self.robot
        if robot is None:
            raise LfdPsoError("this plan has no robot attached: pass robot=... to to_html")
        return plan_to_html(self, robot, path, **kwargs)


def _load_report(z: dict, path) -> dict:
    """The report of a plan file: a JSON object in a one-element text array (absent: empty)."""
    if "report" not in z:
        return {}
    raw = z["report"]
    if raw.dtype.kind != "U" or raw.size != 1:
        raise LfdPsoError(f"{path}: malformed report: expected JSON text, got {raw.dtype} of shape {raw.shape}")
    report = parse_json(str(raw.reshape(())), f"{path}: report")
    if not isinstance(report, dict):
        raise LfdPsoError(f"{path}: malformed report: expected a JSON object, got {type(report).__name__}")
    return report


#: Default goal tolerances of the planner: position (m) and orientation (rad).
DEFAULT_POSITION_TOL = 1e-3
DEFAULT_ORIENTATION_TOL = 0.01


def failures(report: PlanReport, collision_free: bool | None = None) -> list[str]:
    """What keeps a plan (its report; a flat dict is converted) from success, in words: the goal gap, the contact."""
    report = report if isinstance(report, PlanReport) else PlanReport.from_dict(report)
    out = []
    goal, arm, ee = report.goal, report.arm, report.ee
    dp, dr = goal.position_error_m, goal.orientation_error_rad
    tp, tr = goal.position_tol, goal.orientation_tol
    if dp is not None and tp is not None and not dp <= tp:
        out.append(f"goal missed by {dp * 1000:.3g} mm (tolerance {tp * 1000:.3g} mm)")
    if dr is not None and tr is not None and not dr <= tr:
        out.append(f"goal orientation off by {dr:.3g} rad (tolerance {tr:.3g} rad)")
    space = report.planner.space
    if space == "joint" and arm is not None and arm.collision_free is False:
        d = np.nan if arm.min_distance_m is None else arm.min_distance_m
        out.append(f"whole arm in contact (min distance {1000 * d:.3g} mm)")
    elif space == "cartesian" and ee is not None and ee.collision_free is False:
        out.append("end effector in contact")
    own = report.self_collision
    if own is not None and own.collision_free is False:
        a, b = own.closest_pair or ("?", "?")
        d = np.nan if own.min_distance_m is None else own.min_distance_m
        out.append(f"self-collision between {a} and {b} (min self-distance {1000 * d:.3g} mm)")
    out.extend(timing.timing_failures(report.motion))
    if not out and not report.success:
        out.append("not collision-free" if collision_free is False else "goal not checked (a plan file without it)")
    return out


def _pairs(pairs) -> list[tuple[str, str]]:
    """Allowed (link, obstacle) pairs, as a sorted list of tuples (a record read from JSON holds lists)."""
    if not isinstance(pairs, list | tuple) or not all(isinstance(p, list | tuple) and len(p) == 2 for p in pairs):
        raise LfdPsoError(f"malformed allowed_collisions record: expected (link, obstacle) pairs, got {pairs!r}")
    return sorted((str(a), str(b)) for a, b in pairs)


def _check_robot(report: PlanReport, robot, what: str) -> None:
    """Refuse a robot other than the one the plan was checked with, as far as its report records it: the same
    attached objects (:func:`~lfdpso_pin.world.attached.check_attached`), and a link (or attached object) for
    every allowed contact."""
    setup = report.planner
    attached.check_attached(None if setup.attached is None else list(setup.attached), robot, what)
    links = {f.name for f in robot.model.frames} | {o.name for o in robot.attached}
    for link, obj in _pairs(setup.allowed_collisions or ()):
        if link not in links:
            raise LfdPsoError(
                f"{what} was checked allowing {link!r} to touch {obj!r}, and robot {robot.name!r} has no link or "
                f"attached object {link!r}: use the robot it was checked with"
            )


def _load_obstacles(path, spheres: np.ndarray, entries) -> list:
    """The typed obstacles of a saved plan: its scene entries (``report.obstacles``), else (older files) its
    sphere rows.

    A mesh or point-cloud file that cannot be read any more leaves the spheres, with a warning: the
    plan itself (trajectories and report) still loads.
    """
    if not entries:
        return as_obstacles(spheres)
    try:
        return obstacles_from_dicts(entries, Path(path).parent, what=f"{path} scene")
    except LfdPsoError as exc:
        warnings.warn(
            f"{path}: the scene cannot be rebuilt ({exc}); Plan.obstacles holds its spheres only",
            RuntimeWarning,
            stacklevel=3,
        )
        return as_obstacles(spheres)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
