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

import copy
import functools
import hashlib
import inspect
import os
import tempfile
from collections import OrderedDict
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

import numpy as np

from .._base.validation import as_array
from ..errors import LfdPsoError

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
        x y z w, as ROS writes it). Needs ``space="joint"``.
    goal_config : tuple of floats or None
        A configuration goal: joint angles (nv, rad) or a Pinocchio configuration (nq). Needs
        ``space="joint"``. Exactly one of ``query``, ``goal_pose`` and ``goal_config`` is given.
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
    space, optimizer, penalty, parameterization, polish, particles, iterations, r_safe, position_tol, orientation_tol,
    time_limit
        :class:`~lfdpso_pin.planner.LfdPsoPlanner` arguments (``time_limit`` in seconds); their
        defaults are the planner's (``particles``/``iterations`` None: the planner's swarm size for
        the ``polish`` setting).
    seed : int
        Seed of the swarm.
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
    collision: str | None = _setting(None, "robot", "str?")
    lock: tuple | None = _setting(None, "robot", "locks?")
    home: tuple | None = _setting(None, "robot", "vec?")
    method: str = _setting("mpg", "learn", "str")
    grid_half_width: float = _setting(0.04, "learn", "float")
    model: str | None = _setting(None, "learn", "file?")
    space: str = _setting(PLANNER_DEFAULT, "planner", "str")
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

    def __post_init__(self):
        for f in fields(self):
            value = _resolved(f.name, getattr(self, f.name))
            object.__setattr__(self, f.name, _check(f.name, f.metadata["kind"], value))
        given = [k for k in ("query", "goal_pose", "goal_config") if getattr(self, k) is not None]
        if len(given) != 1:
            raise LfdPsoError(
                "give exactly one goal: query (x y z, m), goal_pose (x y z qx qy qz qw: m, quaternion x y z w) "
                f"or goal_config (q1 ... qn, rad); got {' and '.join(given) if given else 'none'}"
            )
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


def _jsonable(v):
    return [_jsonable(x) for x in v] if isinstance(v, tuple) else v


def _check(name, kind, v):
    """Type check of one setting; vectors become tuples of floats (the dataclass is frozen and hashable)."""
    if kind == "vec3":
        return None if v is None else tuple(float(x) for x in as_array(v, name, (3,)))
    if kind in ("vec7?", "vec?"):
        if v is None:
            return None
        if isinstance(v, (str, bytes, dict)) or isinstance(v, (int, float)):
            raise LfdPsoError(f"{name} must be a list of numbers, got {v!r}")
        arr = as_array(v, name, (7,) if kind == "vec7?" else (None,))
        if arr.size == 0:
            raise LfdPsoError(f"{name} must not be empty")
        return tuple(float(x) for x in arr)
    if kind == "rows4":
        if isinstance(v, (list, tuple)) and not v:
            return ()
        rows = as_array(v, name, (None, 4))
        return tuple(tuple(float(x) for x in r) for r in rows)
    if kind.endswith("?") and v is None:
        return None
    if kind == "locks?":
        return _locks(name, v)
    if kind in ("strs?", "files?"):  # one string or a list of them
        items = (v,) if isinstance(v, str) else v
        if not isinstance(items, (list, tuple)) or not items or not all(isinstance(x, str) and x for x in items):
            raise LfdPsoError(f"{name} must be a non-empty string or list of strings, got {v!r}")
        return tuple(items)
    if kind == "bool|str":
        if isinstance(v, (bool, np.bool_)):
            return bool(v)
        if not isinstance(v, str) or not v:
            raise LfdPsoError(f"{name} must be true, false or a name, got {v!r}")
        return v
    if kind.startswith(("str", "file")):
        if not isinstance(v, str) or not v:
            raise LfdPsoError(f"{name} must be a non-empty string, got {v!r}")
        return v
    integer = kind.startswith("int")
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise LfdPsoError(f"{name} must be {'an integer' if integer else 'a number'}, got {v!r}")
    if integer:
        if v != int(v):
            raise LfdPsoError(f"{name} must be an integer, got {v!r}")
        return int(v)
    return float(v)


def _locks(name, v) -> tuple:
    """Locked joints as sorted (joint, value) pairs: from a mapping (JSON) or pairs (the CLI's --lock)."""
    pairs = list(v.items()) if isinstance(v, dict) else v
    if not isinstance(pairs, (list, tuple)) or not all(isinstance(p, (list, tuple)) and len(p) == 2 for p in pairs):
        raise LfdPsoError(f'{name} must map joint names to values, e.g. {{"panda_finger_joint1": 0.04}}, got {v!r}')
    out = {}
    for joint, value in pairs:
        if not isinstance(joint, str) or not joint:
            raise LfdPsoError(f"{name}: a joint name must be a non-empty string, got {joint!r}")
        if joint in out:
            raise LfdPsoError(f"{name}: joint {joint!r} is given twice")
        out[joint] = _check(f"{name} {joint}", "float", value)
    return tuple(sorted(out.items())) or None


# ---------------------------------------------------------------------- input files
def read_inputs(settings: PlanSettings) -> dict[str, bytes]:
    """The content of every input file of the settings (``model``, ``scene``), read here.

    The batch client reads them and ships the bytes, so that workers need no shared file system.
    """
    out = {}
    for name, paths in settings.files().items():
        contents = []
        for path in (paths,) if isinstance(paths, str) else paths:
            try:
                contents.append(Path(path).read_bytes())
            except OSError as exc:
                raise LfdPsoError(f"cannot read {name} file {path}: {exc.strerror or exc}") from None
        out[name] = contents[0] if isinstance(paths, str) else tuple(contents)
    return out


def input_digests(inputs: dict[str, bytes]) -> dict[str, str]:
    """SHA-256 of every input file's content: the plan report records them, and resume compares them.

    The digests of the files those name (``inputs[SCENE_FILES]``, see :func:`scene_file_digests`) are not
    among them: the report keeps them with the robot's, under ``"files"`` (:func:`plan_from_settings`).
    """

    def digest(v):
        return hashlib.sha256(v).hexdigest() if isinstance(v, bytes) else [digest(x) for x in v]

    return {k: digest(v) for k, v in sorted(inputs.items()) if k != SCENE_FILES}


# ---------------------------------------------------------------------- files the inputs name
#: Key of ``inputs`` holding the digests of the files that scene files name (meshes, point clouds), which the
#: batch client reads with the scenes.
SCENE_FILES = "scene_files"
_FILE_DIGESTS: dict = {}  # (path, inode, size, mtime) -> SHA-256: a file is hashed again only when it changed


def file_digests(paths) -> dict[str, str]:
    """SHA-256 of each file (``"missing"`` for one that cannot be read), by absolute path."""
    out = {}
    for path in paths:
        p = str(Path(path).resolve())
        try:
            st = os.stat(p)
            key = (p, st.st_ino, st.st_size, st.st_mtime_ns)
            if key not in _FILE_DIGESTS:
                if len(_FILE_DIGESTS) > 4096:  # bounded: a long-lived worker sees many files
                    _FILE_DIGESTS.clear()
                h = hashlib.sha256()
                with open(p, "rb") as f:
                    for chunk in iter(lambda: f.read(1 << 20), b""):
                        h.update(chunk)
                _FILE_DIGESTS[key] = h.hexdigest()
            out[p] = _FILE_DIGESTS[key]
        except OSError:
            out[p] = "missing"
    return out


def scene_file_digests(obstacles) -> dict[str, str]:
    """Digests of the files the obstacles were read from (a mesh's file, a point cloud's ``.npy``/``.ply``)."""
    return file_digests(sorted({o.path for o in obstacles if getattr(o, "path", None)}))


def robot_file_digests(robot, settings) -> dict[str, str]:
    """Digests of a URDF robot's files: the URDF and every mesh its geometry was built from.

    A preset's files are data of the installed packages, whose versions the batch checks.
    """
    from ..world.robot import ROBOT_NAMES

    if settings.robot in ROBOT_NAMES:
        return {}
    paths = [settings.robot]
    for gmodel in (robot.collision_model, robot.visual_model):
        for go in gmodel.geometryObjects if gmodel is not None else ():
            if go.meshPath and Path(go.meshPath).is_file():
                paths.append(go.meshPath)
    return file_digests(sorted(set(paths)))


def files_unchanged(recorded) -> bool:
    """Whether every file a plan recorded (``report.inputs_sha256["files"]``) still has its digest."""
    if not isinstance(recorded, dict) or not all(isinstance(k, str) for k in recorded):
        return False
    return file_digests(recorded) == recorded


# ---------------------------------------------------------------------- robot and generalizer
# Moved from cli.py (issue #12): the batch workers build robots and generalizers as the CLI does. `args` is the
# parsed command line or a PlanSettings (same attribute names).
def build_robot(args):
    """The robot of ``--robot`` / ``--ee-frame`` / ``--package-dir`` / ``--collision`` / ``--lock`` (shared by
    every command that loads one)."""
    from ..world.robot import ROBOT_NAMES, Robot, load_robot

    spec, ee_frame = args.robot, getattr(args, "ee_frame", None)
    package_dirs = getattr(args, "package_dir", None) or []
    collision = getattr(args, "collision", None)
    lock = getattr(args, "lock", None)
    locked = dict(_locks("--lock", lock)) if lock else None
    for d in package_dirs:
        if not Path(d).is_dir():
            raise LfdPsoError(f"--package-dir {d}: not a folder")
    home = getattr(args, "home", None)
    if spec in ROBOT_NAMES:
        robot = load_robot(spec, collision=collision, locked_joints=locked)
        if package_dirs:
            raise LfdPsoError(f"--robot {spec} is a preset: --package-dir is for a URDF path")
        if home is not None:  # a preset's home goes with its demonstration grid
            raise LfdPsoError(f"--robot {spec} is a preset with its own home: --home is for a URDF path")
        if ee_frame and ee_frame != robot.ee_frame:  # refused, not silently ignored
            raise LfdPsoError(f"--ee-frame is for URDF robots; {spec}'s end effector is {robot.ee_frame!r}")
        return robot
    if Path(spec).is_dir():
        raise LfdPsoError(f"--robot {spec} is a folder, not a URDF file")
    if spec.endswith(".urdf") or Path(spec).exists():
        if not ee_frame:
            raise LfdPsoError("a URDF robot needs --ee-frame NAME")
        if collision is not None:
            raise LfdPsoError("--collision chooses a preset's collision model; a URDF robot has its own")
        return Robot.from_urdf(spec, ee_frame, package_dirs=package_dirs or None, locked_joints=locked, q_ref=home)
    return load_robot(spec)  # raises the unknown-name error


def _goals(robot, query, half_width: float):
    """The preset's goal grid, or for any other robot a 3 x 5 x 5 grid around the query.

    Returns ``(goals, auto)``: ``auto`` tells that the grid was generated around the query.
    """
    from ..learning.demonstrations import goal_grid

    try:
        return goal_grid(robot), False
    except LfdPsoError:
        pass
    q = np.asarray(query, dtype=float)
    h = half_width
    g = np.stack(
        np.meshgrid(
            q[0] + np.linspace(-h, h, 3), q[1] + np.linspace(-h, h, 5), q[2] + np.linspace(-h, h, 5), indexing="ij"
        ),
        -1,
    )
    return g.reshape(-1, 3), True


def learn(robot, method: str = "mpg", goals=None):
    """Demonstrations on the robot's grid, then the fitted generalizer (MPG or RTG)."""
    from ..learning.demonstrations import make_demonstrations
    from ..learning.generalization import MPG, RTG

    demos = make_demonstrations(robot, goals)
    cls = {"mpg": MPG, "rtg": RTG}[method]
    return cls().fit(demos.queries, demos), demos


def _learn_cli(robot, args, query, learn=learn):
    """:func:`learn` on the robot's goals; an unreachable point of an auto-generated grid says so."""
    from ..errors import UnreachableError

    goals, auto = _goals(robot, query, args.grid_half_width)
    try:
        return learn(robot, args.method, goals)
    except UnreachableError as exc:
        if not auto:
            raise
        raise type(exc)(
            f"{exc}. It is a point of the demonstration grid generated around --query (3 x 5 x 5 goals, "
            f"+-{args.grid_half_width:g} m), since {robot.name!r} is not a preset with its own grid: use a smaller "
            "--grid-half-width, or learn from your own demonstrations (--model)"
        ) from None


def load_model(path, robot):
    """A model written by ``lfdpso-pin fit`` (or ``MPG.save``), refused if fitted on another robot."""
    from ..learning.demonstrations import dof_names
    from ..learning.generalization import MPG

    model = MPG.load(path)
    try:
        model.check_joint_names(dof_names(robot), robot.ee_frame)
        model.check_locked_joints(robot.locked_joints)
    except LfdPsoError as exc:
        raise LfdPsoError(f"{path}: {exc} ({robot.name})") from None
    return model


def scene_obstacles(settings, scene: list | None = None, robot=None) -> list:
    """The sphere rows and every scene file's obstacles of the settings, read and checked.

    ``scene``: the obstacles of the scene files, read already (:func:`scene_file_obstacles`).
    ``robot``: MoveIt scenes resolve its link frames and are placed in its base frame.
    """
    from ..world.obstacles import as_obstacles

    obstacles = as_obstacles(np.array(settings.obstacles).reshape(-1, 4))
    return obstacles + (scene_file_obstacles(settings, robot) if scene is None else list(scene))


def allowed_collisions(settings, robot, obstacles) -> list:
    """The (link, object) pairs allowed to touch: ``settings.allow`` and the scene files' matrices."""
    from ..world.moveit import load_allowed_collisions

    pairs = []
    for entry in settings.allow or ():
        link, sep, obj = str(entry).partition(":")
        if not sep or not link or not obj:
            raise LfdPsoError(f"--allow {entry!r}: give LINK:OBJECT, e.g. --allow panda_link0:table")
        pairs.append((link, obj))
    for path in settings.scene or ():
        pairs += load_allowed_collisions(path, robot, obstacles)
    return pairs


def scene_file_obstacles(settings, robot=None) -> list:
    """The obstacles of the settings' scene files, read and checked (the sphere rows left out)."""
    from ..world.scene import load_scene

    return [o for path in settings.scene or () for o in load_scene(path, robot=robot, start=settings.start)]


def _load_model(content: bytes, name: str, robot):
    """:func:`load_model` of a file's bytes (the batch ships the content, not the path)."""
    # The loader reads a path: the bytes go through a private temporary file (never unpickled).
    fd, tmp = tempfile.mkstemp(suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(content)
        try:
            return load_model(tmp, robot)
        except LfdPsoError as exc:
            raise LfdPsoError(str(exc).replace(tmp, name)) from None
    finally:
        os.unlink(tmp)


class _Deferred:
    """Placeholder generalizer while the planner's settings are validated."""

    def predict(self, query):  # pragma: no cover - replaced before use
        raise RuntimeError("generalizer not fitted")


# ---------------------------------------------------------------------- builds
class Builds:
    """Robots and generalizers built by :func:`plan_from_settings`, reused when ``keep > 0``.

    Keys are the settings they depend on (for a generalizer: the robot's settings and the
    demonstration goals, or the model file's digest). ``counts`` holds how many of each kind were
    built. A cache serves one thread: Pinocchio ``Data`` must not be shared between threads.
    """

    def __init__(self, keep: int = 0):
        self.keep = keep
        self.items: OrderedDict = OrderedDict()
        self.counts = {"robot": 0, "model": 0}

    def get(self, kind: str, key, build):
        """The cached object of ``(kind, key)``, or a new one from ``build()`` (counted)."""
        k = (kind, key)
        if k in self.items:
            self.items.move_to_end(k)
            return self.items[k]
        obj = build()
        self.counts[kind] += 1
        if self.keep:
            self.items[k] = obj
            while len(self.items) > self.keep:  # bounded: many URDF queries each have their own grid
                self.items.popitem(last=False)
        return obj


def settings_goal(settings, robot):
    """The checked :class:`lfdpso_pin.goals.Goal` of the settings; a position or pose goal that IK
    cannot reach from the robot's home (with restarts) raises UnreachableError here, before learning."""
    from ..world.goals import ConfigurationGoal, as_goal, pose_from_xyzquat

    if settings.goal_config is not None:
        goal = as_goal(ConfigurationGoal(settings.goal_config), robot)
    elif settings.goal_pose is not None:
        goal = as_goal(pose_from_xyzquat(settings.goal_pose, "goal_pose"), robot)
    else:
        goal = as_goal(settings.query, robot)
    if settings.start is not None:
        robot.check_q(settings.start, "start")
    if goal.kind != "configuration":
        target = goal.placement if goal.kind == "pose" else goal.position
        tol_p, tol_r = settings.position_tol, settings.orientation_tol
        robot.ik(target, robot.q_ref, tol=1e-3 * tol_p, orientation_weight=tol_p / tol_r)
    return goal


def _generalizer(settings, robot, robot_key, inputs, builds, learn, position):
    if "model" in inputs:
        digest = hashlib.sha256(inputs["model"]).hexdigest()
        build = lambda: _load_model(inputs["model"], settings.model, robot)  # checked against the robot
        return builds.get("model", (robot_key, digest), build)
    goals, _ = _goals(robot, position, settings.grid_half_width)
    key = (robot_key, settings.method, hashlib.sha256(goals.tobytes()).hexdigest())
    return builds.get("model", key, lambda: _learn_cli(robot, settings, np.array(position), learn)[0])


def plan_from_settings(
    settings: PlanSettings,
    *,
    inputs: dict[str, bytes] | None = None,
    obstacles: list | None = None,
    builds: Builds | None = None,
    progress: bool = False,
    learn=learn,
):
    """Settings -> robot -> planner -> plan: the one path of ``lfdpso-pin plan`` and ``lfdpso-pin batch``.

    Parameters
    ----------
    settings : PlanSettings
    inputs : dict of bytes, optional
        Contents of the input files (see :func:`read_inputs`); read from disk when omitted.
    obstacles : list, optional
        :func:`scene_obstacles` of the settings, when read already (the batch client reads scenes).
    builds : Builds, optional
        Reuse robots and generalizers across calls (one per worker in a batch); ``builds.counts``
        tells how many were built.
    progress : bool
        A tqdm bar over the swarm's iterations.
    learn : callable
        ``learn(robot, method, goals) -> (generalizer, demos)`` when no model file is given.

    Returns
    -------
    Plan
        ``plan.report.settings`` holds ``settings.to_dict()`` and ``plan.report.inputs_sha256``
        the input files' digests. ``plan.robot`` is the robot.
    """
    from dataclasses import replace

    from ..planning.planner import LfdPsoPlanner

    inputs = read_inputs(settings) if inputs is None else inputs
    builds = builds or Builds()
    r = settings.group("robot")
    robot, robot_files = _robot(settings, tuple(sorted(r.items())), builds)
    # The generalizer learned from a robot's demonstrations depends on its files too.
    robot_key = (tuple(sorted(r.items())), tuple(sorted(robot_files.items())))
    goal = settings_goal(settings, robot)  # checked, and its position or pose reachable, before learning
    if obstacles is None:
        obstacles = scene_obstacles(settings, robot=robot)
        scene_files = scene_file_digests(obstacles)
    else:
        scene_files = inputs.get(SCENE_FILES) or scene_file_digests(obstacles)
    allowed = allowed_collisions(settings, robot, obstacles)
    planner = LfdPsoPlanner(
        robot,
        _Deferred(),
        obstacles,
        **settings.group("planner"),
        **({"allowed_collisions": allowed} if allowed else {}),
    )
    copy.copy(planner.optimizer).seed = settings.seed  # the seed is validated on assignment
    # Settings are checked (above) before the demonstrations are learned (below).
    planner = planner._with_generalizer(_generalizer(settings, robot, robot_key, inputs, builds, learn, goal.position))
    plan = planner.plan(goal, start=settings.start, seed=settings.seed, progress=progress)
    # Every file the plan depends on, with its digest: a resumed batch plans again when one changed.
    digests = {**input_digests(inputs), "files": {**scene_files, **robot_files}}
    plan.report = replace(plan.report, settings=settings.to_dict(), inputs_sha256=digests)
    return plan


def _robot(settings, key, builds):
    """The robot of the settings and its files' digests; built again when a file changed since it was built."""

    def build():
        robot = build_robot(settings)
        return robot, robot_file_digests(robot, settings)

    robot, files = builds.get("robot", key, build)
    if files and robot_file_digests(robot, settings) != files:  # stale: the URDF or a mesh changed on disk
        builds.items.pop(("robot", key), None)
        robot, files = builds.get("robot", key, build)
    return robot, files
