"""Planning settings shared by ``lfdpso-pin plan`` and ``lfdpso-pin batch``: settings -> planner -> plan.

Both commands build the planner through :func:`plan_from_settings`, so that a batch problem gives bit
for bit the plan that ``lfdpso-pin plan`` gives with the same settings and seed, whichever process
or worker runs it.

Adding a setting is one line: a :class:`PlanSettings` field, declared with :func:`_setting`, whose
name is the JSONL key and the ``plan`` command's option dest, and whose ``group`` says where it goes
(``"planner"`` settings are passed to :class:`~lfdpso_pin.planner.LfdPsoPlanner` as keyword
arguments of the same name, ``"robot"`` settings are read by :func:`build_robot`; ``kind="file?"`` settings are
paths whose content the batch client reads and ships). A planner setting declared with the default
``PLANNER_DEFAULT`` takes the default of the ``LfdPsoPlanner`` argument, and the ``plan`` command
takes its defaults from the fields: the default planner is defined once, in ``planner.py``.

Private module: the public face is :class:`lfdpso_pin.batch.PlanSettings`.
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import MISSING, dataclass, field, fields

import numpy as np

from .._base.validation import check_positive
from ..errors import LfdPsoError
from .build import (  # noqa: F401 (re-exported: the robot, generalizer and plan of a request)
    Builds,
    _Deferred,
    _generalizer,
    _goals,
    _learn_cli,
    _load_model,
    _robot,
    build_robot,
    learn,
    load_model,
    plan_from_settings,
    scene_file_obstacles,
    scene_obstacles,
    settings_goal,
)
from .checks import _check, _jsonable, _locks  # noqa: F401
from .inputs import (  # noqa: F401 (re-exported: the input files and their digests)
    _FILE_DIGESTS,
    SCENE_FILES,
    file_digests,
    files_unchanged,
    input_digests,
    read_inputs,
    robot_file_digests,
    scene_file_digests,
)

__all__ = ["Builds", "PlanSettings", "file_digests", "input_digests", "plan_from_settings", "read_inputs"]

# Where a setting goes: the robot's construction, the generalizer's, the planner's keyword
# arguments, the plan() call, the obstacles.
_GROUPS = ("robot", "learn", "planner", "plan", "scene")
# How a setting is checked when it comes from JSON (the CLI's argparse types already match).
_KINDS = (
    "str",
    "str?",
    "strs?",
    "int",
    "int?",
    "float",
    "bool|str",
    "vec3",
    "vec7?",
    "vec?",
    "rows4",
    "file?",
    "files?",
    "locks?",
)


class _PlannerDefault:
    """Default of a ``"planner"`` setting: the default of the LfdPsoPlanner argument of that name."""

    def __repr__(self):
        return "<LfdPsoPlanner's default>"


#: The planner's own defaults are the ``plan`` command's and the batch's: one source for "the default planner".
PLANNER_DEFAULT = _PlannerDefault()


@functools.cache
def _planner_defaults() -> dict:
    from ..planning.planner import LfdPsoPlanner

    params = inspect.signature(LfdPsoPlanner).parameters.values()
    return {p.name: p.default for p in params if p.default is not p.empty}


def _setting(default, group: str, kind: str):
    assert group in _GROUPS and kind in _KINDS
    return field(default=default, metadata={"group": group, "kind": kind})


def _resolved(name: str, value):
    return _planner_defaults()[name] if value is PLANNER_DEFAULT else value


@dataclass(frozen=True, kw_only=True)
class PlanSettings:
    """Every setting of one planning request, as ``lfdpso-pin plan`` takes them.

    Field names are the JSONL keys of ``lfdpso-pin batch`` and the ``plan`` command's options in
    snake case (``r_safe`` is ``--r-safe``; ``obstacles`` holds the ``--obstacle`` rows). Lengths in
    metres.

    Attributes
    ----------
    query : tuple of 3 floats or None
        A position goal of the end effector, metres.
    goal_pose : tuple of 7 floats or None
        A pose goal of the end-effector frame: ``x y z qx qy qz qw`` (metres; the quaternion
        x y z w, as ROS writes it). Planned in joint space (Cartesian space plans to positions only).
    goal_config : tuple of floats or None
        A configuration goal: joint angles (nv, rad) or a Pinocchio configuration (nq). Planned in
        joint space. Exactly one of ``query``, ``goal_pose`` and ``goal_config`` is given.
    start : tuple of floats or None
        The start configuration (angles nv, rad, or nq); default the robot's home ``q_ref``.
    obstacles : tuple of (x, y, z, r) rows
        Sphere obstacles.
    scene : tuple of str or None
        Scene files of obstacles (``lfdpso_pin.scene``); a batch reads them on the client.
    allow : tuple of str or None
        ``LINK:OBJECT`` pairs allowed to touch (CLI ``--allow``, repeatable), added to the
        allowed-collision matrices of MoveIt scene files (the planner's ``allowed_collisions``).
    robot, ee_frame : str
        A preset name (``paper-arm``, ``ur5``, ``panda``) or a URDF path with its end-effector frame.
    package_dir : tuple of str or None
        Folders where a URDF's ``package://`` meshes resolve.
    srdf : str or None
        A URDF robot's SRDF: its disabled pairs are not checked for self-collision (presets have theirs).
    collision : str or None
        A preset's collision model (``"primitive"``, ``"mesh"``; :data:`lfdpso_pin.robot.COLLISION_MODELS`),
        the preset's default when None.
    lock : tuple of (joint, value) pairs or None
        Joints locked at values (rad or m), e.g. the Panda's fingers open. JSONL: an object
        ``{"panda_finger_joint1": 0.04, ...}``; CLI: ``--lock JOINT=VALUE``, repeatable.
    home : tuple of floats or None
        For a URDF robot: the home posture (joint angles, rad), where the synthetic demonstrations and
        the LfD start; default Pinocchio's neutral configuration clipped into the joint limits.
    method : {"mpg", "rtg"}
        The generalizer learned from the robot's demonstrations (ignored with ``model``, whose file
        names its class).
    grid_half_width : float
        For a URDF robot: half-width of the demonstration grid around the query.
    model : str or None
        A fitted model file (``MPG.save``), used instead of learning.
    space : {"cartesian", "joint"}
        Not given (None): ``"joint"`` for a pose or configuration goal, the only space that plans to one
        (#34.3), else the planner's default (``"cartesian"``, the paper's). The settings hold the space
        chosen; ``"cartesian"`` with a pose or configuration goal is refused.
    optimizer, penalty, parameterization, polish, particles, iterations, r_safe, position_tol, orientation_tol,
    time_limit
        :class:`~lfdpso_pin.planner.LfdPsoPlanner` arguments (``time_limit`` in seconds); their
        defaults are the planner's (``particles``/``iterations`` None: the planner's swarm size for
        the ``polish`` setting). The tolerances are checked here (> 0), before they reach the goal's
        reachability check.
    seed : int
        Seed of the swarm.
    joint_limits : str or None
        A MoveIt ``joint_limits.yaml`` whose accelerations (and velocities, jerks) override the robot's
        (:attr:`lfdpso_pin.Robot.limits`); CLI ``--joint-limits FILE``.
    velocity_scale, acceleration_scale : float in (0, 1]
        MoveIt's scaling factors of the robot's limits for the motion in time (:meth:`LfdPsoPlanner.plan`).
    """

    query: tuple | None = _setting(None, "plan", "vec3")
    goal_pose: tuple | None = _setting(None, "plan", "vec7?")
    goal_config: tuple | None = _setting(None, "plan", "vec?")
    start: tuple | None = _setting(None, "plan", "vec?")
    obstacles: tuple = _setting((), "scene", "rows4")
    scene: tuple | None = _setting(None, "scene", "files?")
    allow: tuple | None = _setting(None, "scene", "strs?")
    robot: str = _setting("paper-arm", "robot", "str")
    ee_frame: str | None = _setting(None, "robot", "str?")
    package_dir: tuple | None = _setting(None, "robot", "strs?")
    srdf: str | None = _setting(None, "robot", "str?")
    collision: str | None = _setting(None, "robot", "str?")
    lock: tuple | None = _setting(None, "robot", "locks?")
    home: tuple | None = _setting(None, "robot", "vec?")
    method: str = _setting("mpg", "learn", "str")
    grid_half_width: float = _setting(0.04, "learn", "float")
    model: str | None = _setting(None, "learn", "file?")
    space: str | None = _setting(None, "planner", "str?")
    optimizer: str = _setting(PLANNER_DEFAULT, "planner", "str")
    penalty: str = _setting(PLANNER_DEFAULT, "planner", "str")
    parameterization: str = _setting(PLANNER_DEFAULT, "planner", "str")
    polish: bool | str = _setting(PLANNER_DEFAULT, "planner", "bool|str")
    particles: int | None = _setting(PLANNER_DEFAULT, "planner", "int?")
    iterations: int | None = _setting(PLANNER_DEFAULT, "planner", "int?")
    r_safe: float = _setting(PLANNER_DEFAULT, "planner", "float")
    position_tol: float = _setting(PLANNER_DEFAULT, "planner", "float")
    orientation_tol: float = _setting(PLANNER_DEFAULT, "planner", "float")
    time_limit: float = _setting(PLANNER_DEFAULT, "planner", "float")
    seed: int = _setting(0, "plan", "int")
    joint_limits: str | None = _setting(None, "robot", "str?")
    velocity_scale: float = _setting(1.0, "plan", "float")
    acceleration_scale: float = _setting(1.0, "plan", "float")

    def __post_init__(self):
        for f in fields(self):
            value = _resolved(f.name, getattr(self, f.name))
            object.__setattr__(self, f.name, _check(f.name, f.metadata["kind"], value))
        from ..world.limits import check_scale

        check_scale(self.velocity_scale, "velocity_scale")
        check_scale(self.acceleration_scale, "acceleration_scale")
        given = [k for k in ("query", "goal_pose", "goal_config") if getattr(self, k) is not None]
        if len(given) != 1:
            raise LfdPsoError(
                "give exactly one goal: query (x y z, m), goal_pose (x y z qx qy qz qw: m, quaternion x y z w) "
                f"or goal_config (q1 ... qn, rad); got {' and '.join(given) if given else 'none'}"
            )
        if self.space is None:  # the one space that plans to the goal (#34.3); the planner's default for positions
            object.__setattr__(self, "space", _planner_defaults()["space"] if given[0] == "query" else "joint")
        if given[0] != "query" and self.space == "cartesian":  # the planner's message, before any robot is loaded
            kind = "pose" if given[0] == "goal_pose" else "configuration"
            raise LfdPsoError(
                f"Cartesian space (the paper's) plans to end-effector positions; a {kind} goal needs "
                "space='joint' (--space joint)"
            )
        if self.goal_pose is not None:
            from ..world.goals import pose_from_xyzquat

            pose_from_xyzquat(self.goal_pose, "goal_pose")
        if not self.obstacles and self.scene is None:
            raise LfdPsoError("give at least one obstacle (x, y, z, r rows) or a scene")
        if self.method not in ("mpg", "rtg"):
            raise LfdPsoError(f"method must be 'mpg' or 'rtg', got {self.method!r}")
        # The reachability check of the goal (settings_goal) runs before the planner checks its settings: a
        # negative or NaN tolerance made it "unreachable", or named an internal orientation_weight (#34.6).
        for name in ("position_tol", "orientation_tol"):
            check_positive(getattr(self, name), name)
        # The same check (and message) as the planner's, made before any robot is loaded.
        from ..world.obstacles import as_obstacles

        as_obstacles(np.array(self.obstacles).reshape(-1, 4))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: dict, *, ignore=()) -> PlanSettings:
        """From a JSON object (a JSONL line): unknown keys are refused, missing ones take the defaults."""
        if not isinstance(d, dict):
            raise LfdPsoError(f"a problem must be a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known - set(ignore))
        if unknown:
            raise LfdPsoError(
                f"unknown key{'s' * (len(unknown) > 1)} {', '.join(map(repr, unknown))}; "
                f"known: {', '.join(sorted(known | set(ignore)))}"
            )
        return cls(**{k: v for k, v in d.items() if k in known})

    @classmethod
    def from_args(cls, args) -> PlanSettings:
        """From the ``plan`` command's parsed arguments (option dests are the field names)."""
        kw = {f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)}
        kw["obstacles"] = tuple(map(tuple, args.obstacle or ()))
        return cls(**kw)

    @classmethod
    def defaults(cls) -> dict:
        """The default of every setting that has one (the ``plan`` command uses them as its defaults)."""
        return {
            f.name: _resolved(f.name, f.default)
            for f in fields(cls)
            if f.default is not MISSING and f.default is not None
        }

    def to_dict(self) -> dict:
        """JSON-native dict of every setting (lists for vectors); ``from_dict`` reads it back."""
        return {
            f.name: (dict(v) if f.metadata["kind"] == "locks?" and v is not None else _jsonable(v))
            for f in fields(self)
            for v in (getattr(self, f.name),)
        }

    def group(self, name: str) -> dict:
        """The settings of a group (``"robot"``, ``"learn"``, ``"planner"``, ``"plan"``, ``"scene"``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.metadata["group"] == name}

    def files(self) -> dict:
        """The input files given: setting name -> path."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.metadata["kind"] in ("file?", "files?") and getattr(self, f.name) is not None
        }
