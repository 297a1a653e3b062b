"""Scenes and requests as MoveIt writes them: planning-scene YAML, RViz ``.scene`` files, motion-plan requests.

:func:`load_planning_scene` reads the collision objects of

- a ``moveit_msgs/PlanningScene`` as YAML (what MotionBenchMaker ships, what ``rostopic echo``
  or ``ros2 topic echo`` prints): ``world.collision_objects[*]``, each with ``primitives`` and
  ``primitive_poses``, an optional object ``pose`` that composes on the left of them, and
  ``meshes`` / ``mesh_poses`` given as files (``resource:`` and an optional ``dimensions`` scale,
  as MotionBenchMaker's robowflex writes them). A ``moveit_msgs/PlanningSceneWorld`` (the
  ``world`` part alone) and a bare list of collision objects are read too.
- the text format of RViz's *Scene Geometry* Export (``PlanningScene::saveGeometryToStream``):
  the scene name, then per object ``* id``, its pose (newer files), the shape count, per shape
  its type and dimensions, pose and colour, the subframes (newer files), and a final ``.``.

Conventions are MoveIt's: quaternions in x y z w order; a box gives its FULL side lengths; a
YAML cylinder or cone gives ``[height, radius]`` (``shape_msgs/SolidPrimitive``) while a
``.scene`` file writes ``radius length``; a cone points its tip along +z. Every object id becomes
the obstacle's name; the k-th shape of an object with several is named ``id/k``. The scene's
frame is the robot's base frame (MotionBenchMaker's Panda stands at the world origin).

:func:`load_request` reads a ``moveit_msgs/MotionPlanRequest`` (MotionBenchMaker's
``request*.yaml``): its start state and goal joint constraints as joint angles of a robot.

Private to the library's scene loading: :func:`lfdpso_pin.scene.load_scene` dispatches here on the
file's suffix (``.yaml``/``.yml``, ``.scene``).
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import LfdPsoError
from .goals import QUATERNION_TOLERANCE, unit_quaternion
from .obstacles import Box, Cone, Cylinder, Mesh, Sphere
from .robot import _PRESETS

__all__ = ["load_planning_scene", "load_request", "MotionRequest", "QUATERNION_TOLERANCE", "MAX_SHAPES"]

#: Most shapes (primitives and meshes) a scene file may hold, counted after YAML aliases are
#: expanded and before any is built: 400 objects aliasing one 400-primitive list (43 KB of YAML)
#: used to build 160,000 obstacles (13 s, 226 MB) and a plan that never ended. MotionBenchMaker's
#: scenes hold at most a few dozen.
MAX_SHAPES = 100_000

_IDENTITY = pin.SE3.Identity()
#: SolidPrimitive types -> the count of their dimensions.
_YAML_PRIMITIVES = {
    "box": 3,
    "sphere": 1,
    "cylinder": 2,
    "cone": 2,
}

# The fields of the messages read (moveit_msgs, shape_msgs, geometry_msgs, std_msgs; ROS 1 and 2).
# Any other key is refused: a misspelt "primitive:" used to drop the object without a word.
_SCENE_KEYS = (
    "name",
    "robot_state",
    "robot_model_name",
    "fixed_frame_transforms",
    "allowed_collision_matrix",
    "link_padding",
    "link_scale",
    "object_colors",
    "world",
    "is_diff",
)
_WORLD_KEYS = ("collision_objects", "octomap")
_OBJECT_KEYS = (
    "header",
    "pose",
    "id",
    "type",
    "primitives",
    "primitive_poses",
    "meshes",
    "mesh_poses",
    "planes",
    "plane_poses",
    "subframe_names",
    "subframe_poses",
    "operation",
)
_HEADER_KEYS = ("seq", "stamp", "frame_id")
_PRIMITIVE_KEYS = ("type", "dimensions")
_MESH_KEYS = ("resource", "dimensions", "triangles", "vertices")
_TRANSFORM_KEYS = ("header", "child_frame_id", "transform")
_REQUEST_KEYS = (
    "workspace_parameters",
    "start_state",
    "goal_constraints",
    "path_constraints",
    "trajectory_constraints",
    "reference_trajectories",
    "pipeline_id",
    "planner_id",
    "group_name",
    "num_planning_attempts",
    "allowed_planning_time",
    "max_velocity_scaling_factor",
    "max_acceleration_scaling_factor",
    "cartesian_speed_end_effector_link",
    "cartesian_speed_limited_link",
    "max_cartesian_speed",
)
_STATE_KEYS = ("joint_state", "multi_dof_joint_state", "attached_collision_objects", "is_diff")
_JOINT_STATE_KEYS = ("header", "name", "position", "velocity", "effort")
_CONSTRAINTS_KEYS = (
    "name",
    "joint_constraints",
    "position_constraints",
    "orientation_constraints",
    "visibility_constraints",
)
_JOINT_CONSTRAINT_KEYS = ("joint_name", "position", "tolerance_above", "tolerance_below", "weight")
#: A joint value in a request differing from the robot's lock by more than this is a conflict.
_LOCK_TOLERANCE = 1e-9


# ---------------------------------------------------------------------------- values
def _mapping(v, what: str, keys=None) -> dict:
    """``v`` as a mapping (None: empty), refusing other types and keys not in ``keys``."""
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise LfdPsoError(f"{what} must be a mapping, got {type(v).__name__} {_shown(v)}")
    if keys is not None:
        unknown = [k for k in v if k not in keys]
        if unknown:
            raise LfdPsoError(f"{what}: unknown key {str(unknown[0])!r}; known: {', '.join(keys)}")
    return v


def _list(v, what: str) -> list:
    """``v`` as a list (None: empty), refusing other types."""
    if v is None:
        return []
    if not isinstance(v, list):
        raise LfdPsoError(f"{what} must be a list, got {type(v).__name__} {_shown(v)}")
    return v


def _shown(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _number(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise LfdPsoError(f"{what} must be a number, got {_shown(v)}")
    try:
        x = float(v)
    except OverflowError:  # an integer of hundreds of digits
        raise LfdPsoError(f"{what} is too large (an integer of {abs(v).bit_length()} bits)") from None
    if not math.isfinite(x):
        raise LfdPsoError(f"{what} is not finite ({x})")
    return x


# ---------------------------------------------------------------------------- poses
def _numbers(v, keys: str, what: str) -> list[float]:
    """A list ``[a, b, ...]`` or a mapping ``{x: a, y: b, ...}`` of ``len(keys)`` finite numbers."""
    if isinstance(v, dict):
        missing = [k for k in keys if k not in v]
        if missing or set(v) - set(keys):
            raise LfdPsoError(f"{what} must have the keys {', '.join(keys)}, got {sorted(map(str, v))}")
        v = [v[k] for k in keys]
    if not isinstance(v, (list, tuple)) or len(v) != len(keys):
        raise LfdPsoError(f"{what} must be {len(keys)} numbers ({' '.join(keys)}), got {_shown(v)}")
    return [_number(x, f"{what} {k}") for k, x in zip(keys, v)]


def _pose(position, orientation, what: str) -> pin.SE3:
    """An SE3 from a position (x y z) and a quaternion (x y z w), checked to be unit."""
    p = _numbers(position, "xyz", f"{what} position")
    q = unit_quaternion(_numbers(orientation, "xyzw", f"{what} orientation"), f"{what} orientation")
    return pin.SE3(q.matrix(), np.array(p))


def _yaml_pose(d, what: str) -> pin.SE3:
    if d is None:
        return _IDENTITY
    d = _mapping(d, what, ("position", "orientation"))
    return _pose(d.get("position", [0.0, 0.0, 0.0]), d.get("orientation", [0.0, 0.0, 0.0, 1.0]), what)


def _transform(t, what: str) -> pin.SE3:
    """A ``geometry_msgs/Transform`` (translation, rotation) as an SE3."""
    t = _mapping(t, what, ("translation", "rotation"))
    return _pose(t.get("translation", [0, 0, 0]), t.get("rotation", [0, 0, 0, 1]), what)


# ---------------------------------------------------------------------------- shapes
def _primitive(kind: str, dims: list[float], M: pin.SE3, name: str, what: str):
    """The obstacle of a shape of ``kind`` with MoveIt's dimensions at world placement ``M``.

    ``dims`` are the SolidPrimitive's (box: x y z full sizes; sphere: radius; cylinder and cone:
    height, radius); the ``.scene`` reader reorders its ``radius length`` before calling this.
    """
    for v in dims:
        if not v > 0:
            raise LfdPsoError(f"{what}: {kind} dimensions must be > 0, got {dims}")
    c, R = M.translation.copy(), M.rotation.copy()
    if kind == "box":
        return Box.from_size(c, dims, R, name=name)
    if kind == "sphere":
        return Sphere(c, dims[0], name=name)
    height, radius = dims
    return (Cylinder if kind == "cylinder" else Cone)(c, radius, height, R, name=name)


def _names(oid: str, n: int) -> list[str]:
    return [oid] if n == 1 else [f"{oid}/{k}" for k in range(n)]


# ---------------------------------------------------------------------------- YAML
def _collision_objects(content, what: str) -> tuple[list, dict]:
    """The collision objects of a PlanningScene / PlanningSceneWorld / list, and the known frames."""
    frames = {"": _IDENTITY, "world": _IDENTITY}
    if isinstance(content, list):
        return content, frames
    if not isinstance(content, dict):
        raise LfdPsoError(f"{what}: not a MoveIt planning scene (a YAML mapping with world.collision_objects)")
    if "world" in content:
        scene = _mapping(content, what, _SCENE_KEYS)
        world = _mapping(scene["world"], f"{what}: world", _WORLD_KEYS)
    elif "collision_objects" in content:  # a PlanningSceneWorld
        scene, world = {}, _mapping(content, what, _WORLD_KEYS)
    else:
        raise LfdPsoError(f"{what}: not a MoveIt planning scene: no world.collision_objects")
    for k, t in enumerate(_list(scene.get("fixed_frame_transforms"), f"{what}: fixed_frame_transforms")):
        where = f"{what}: fixed_frame_transforms[{k}]"
        t = _mapping(t, where, _TRANSFORM_KEYS)
        frames[str(t.get("child_frame_id", "")).lstrip("/")] = _transform(t.get("transform"), where)
    octomap = _mapping(_mapping(world.get("octomap"), f"{what}: world.octomap").get("octomap"), f"{what}: octomap")
    if octomap.get("data"):
        raise LfdPsoError(f"{what}: the scene holds an octomap, which is not read; give the cloud as a point_cloud")
    return _list(world.get("collision_objects"), f"{what}: world.collision_objects"), frames


def _by_id(objects: list, what: str) -> dict:
    """The objects by id, as MoveIt adds them: a later object of the same id replaces the earlier
    (with a warning); then the count of their shapes, refused above :data:`MAX_SHAPES` before any
    is built (YAML aliases let a small file name millions)."""
    chosen = {}
    for k, obj in enumerate(objects):
        if not isinstance(obj, dict):
            raise LfdPsoError(f"{what}: collision_objects[{k}] must be a mapping, got {type(obj).__name__}")
        oid = str(obj.get("id", "")) or f"object_{k}"
        if oid in chosen:
            warnings.warn(
                f"{what}: object {oid!r} is given twice; the later replaces the earlier, as in MoveIt", stacklevel=3
            )
            del chosen[oid]
        chosen[oid] = obj
    total = 0
    for oid, obj in chosen.items():
        for key in ("primitives", "meshes"):
            total += len(_list(obj.get(key), f"{what}: object {oid!r} {key}"))
    if total > MAX_SHAPES:
        raise LfdPsoError(
            f"{what}: {total} shapes (after YAML aliases are expanded); a scene holds at most {MAX_SHAPES}"
        )
    if not chosen:
        warnings.warn(f"{what}: the scene has no collision objects", stacklevel=3)
    return chosen


def _yaml_object(obj: dict, oid: str, frames: dict, base: Path, what: str) -> list:
    where = f"{what}: object {oid!r}"
    _mapping(obj, where, _OBJECT_KEYS)
    op = obj.get("operation", 0)
    if op not in (0, "0", "ADD", b"\x00", "\x00"):
        raise LfdPsoError(f"{where}: operation {_shown(op)}: a scene file holds objects to ADD (0) only")
    frame = str(_mapping(obj.get("header"), f"{where} header", _HEADER_KEYS).get("frame_id", "")).lstrip("/")
    if frame not in frames:
        raise LfdPsoError(
            f"{where}: unknown frame {frame!r}; known: {', '.join(repr(f) for f in sorted(frames))} "
            "(the scene's frame is the robot's base frame)"
        )
    if obj.get("planes"):
        raise LfdPsoError(f"{where}: planes are not supported (an infinite plane); use a thin box")
    top = frames[frame] * _yaml_pose(obj.get("pose"), f"{where} pose")
    shapes = []  # (kind, dims or mesh entry, local pose)
    prims, poses = _list(obj.get("primitives"), f"{where} primitives"), _list(obj.get("primitive_poses"), where)
    if len(prims) != len(poses):
        raise LfdPsoError(f"{where}: {len(prims)} primitives but {len(poses)} primitive_poses")
    for j, (pr, po) in enumerate(zip(prims, poses)):
        pr = _mapping(pr, f"{where} primitives[{j}]", _PRIMITIVE_KEYS)
        kind = str(pr.get("type", "")).lower()
        kind = {"1": "box", "2": "sphere", "3": "cylinder", "4": "cone"}.get(kind, kind)  # numeric type codes
        if kind not in _YAML_PRIMITIVES:
            raise LfdPsoError(
                f"{where}: unknown primitive type {_shown(pr.get('type'))}; known: {', '.join(_YAML_PRIMITIVES)}"
            )
        dims = pr.get("dimensions")
        n = _YAML_PRIMITIVES[kind]
        if not isinstance(dims, (list, tuple)) or len(dims) != n:
            raise LfdPsoError(f"{where}: a {kind} needs {n} dimensions, got {_shown(dims)}")
        dims = [_number(x, f"{where} {kind} dimensions") for x in dims]
        shapes.append((kind, dims, _yaml_pose(po, f"{where} primitive_poses[{j}]")))
    meshes, mposes = _list(obj.get("meshes"), f"{where} meshes"), _list(obj.get("mesh_poses"), f"{where} mesh_poses")
    if len(meshes) != len(mposes):
        raise LfdPsoError(f"{where}: {len(meshes)} meshes but {len(mposes)} mesh_poses")
    for j, (me, po) in enumerate(zip(meshes, mposes)):
        shapes.append(("mesh", me, _yaml_pose(po, f"{where} mesh_poses[{j}]")))
    if not shapes:  # MoveIt refuses it too ("There are no shapes specified in the collision object message")
        raise LfdPsoError(f"{where}: no shapes specified (give primitives with primitive_poses, or meshes)")
    out = []
    for name, (kind, dims, local) in zip(_names(oid, len(shapes)), shapes):
        M = top * local
        if kind == "mesh":
            out.append(_yaml_mesh(dims, M, name, base, where))
        else:
            out.append(_primitive(kind, dims, M, name, where))
    return out


def _yaml_mesh(entry, M: pin.SE3, name: str, base: Path, where: str):
    """A mesh given as a file (``resource``, robowflex's form), placed at ``M``."""
    resource = _mapping(entry, f"{where} mesh", _MESH_KEYS).get("resource")
    if not resource:
        raise LfdPsoError(
            f"{where}: a mesh given by its vertices is not read; give it as a file (resource: path/to/mesh.stl)"
        )
    resource = str(resource)
    for prefix in ("file://",):
        if resource.startswith(prefix):
            resource = resource[len(prefix) :]
    if resource.startswith("package://"):
        raise LfdPsoError(f"{where}: mesh {resource}: package:// paths are not resolved; give a file path")
    path = Path(resource).expanduser()
    path = path if path.is_absolute() else base / path
    scale = entry.get("dimensions") or [1.0, 1.0, 1.0]
    return Mesh(path, scale, M.translation.copy(), M.rotation.copy(), name=name)


# ---------------------------------------------------------------------------- .scene text
def _scene_text(text: str, what: str) -> list:
    """The obstacles of RViz's scene-geometry text (old and new formats, as MoveIt tells them)."""
    lines = text.splitlines()
    if not lines:
        raise LfdPsoError(f"{what}: empty .scene file")
    rest = "\n".join(lines[1:])  # line 1 is the scene's name
    # MoveIt's rule: the line after the first "* id" holds spaces in the new format (the object's
    # pose, "x y z") and a single number (the shape count) in the old one.
    after = rest.split("\n")
    star = next((i for i, ln in enumerate(after) if ln.startswith("*")), None)
    new_format = star is not None and star + 1 < len(after) and " " in after[star + 1].strip()
    tokens = _Tokens(rest, what)
    objects, total = {}, 0  # id -> its obstacles; a later object of an id replaces the earlier, as in MoveIt
    while True:
        marker = tokens.word("'*' (an object) or '.' (the end)")
        if marker == ".":
            if not objects:
                warnings.warn(f"{what}: the scene has no objects", stacklevel=3)
            return [o for obs in objects.values() for o in obs]
        if marker != "*":
            raise LfdPsoError(f"{what}: unknown marker {marker!r} (line {tokens.line}); expected '*' or '.'")
        oid = tokens.rest_of_line() or f"object_{len(objects)}"
        where = f"{what}: object {oid!r}"
        top = tokens.pose(where) if new_format else _IDENTITY
        count = tokens.integer(f"{where} shape count")
        total += count
        if total > MAX_SHAPES:
            raise LfdPsoError(f"{where}: over {MAX_SHAPES} shapes in the scene; a scene holds at most {MAX_SHAPES}")
        if count == 0:
            raise LfdPsoError(f"{where}: no shapes specified (a shape count of 0)")
        shapes = []
        for j in range(count):
            kind = tokens.word(f"{where} shape {j} type").lower()
            if kind == "box":
                dims = [tokens.number(f"{where} box size") for _ in range(3)]
            elif kind == "sphere":
                dims = [tokens.number(f"{where} sphere radius")]
            elif kind in ("cylinder", "cone"):
                radius, length = (tokens.number(f"{where} {kind} {f}") for f in ("radius", "length"))
                dims = [length, radius]  # the SolidPrimitive's order
            elif kind in ("mesh", "plane"):
                raise LfdPsoError(
                    f"{where}: {kind} shapes of .scene files are not read; give a mesh as a file in a JSON or "
                    "YAML scene"
                )
            else:
                raise LfdPsoError(f"{where}: unknown shape type {kind!r}; known: box, sphere, cylinder, cone")
            local = tokens.pose(f"{where} shape {j}")
            for c in "rgba":
                tokens.number(f"{where} shape {j} colour {c}")
            shapes.append((kind, dims, local))
        if new_format:
            for j in range(tokens.integer(f"{where} subframe count")):
                tokens.word(f"{where} subframe {j} name")
                tokens.pose(f"{where} subframe {j}")
        if oid in objects:
            warnings.warn(f"{where} is given twice; the later one replaces the earlier, as in MoveIt", stacklevel=3)
            del objects[oid]
        objects[oid] = [
            _primitive(kind, dims, top * local, name, where)
            for name, (kind, dims, local) in zip(_names(oid, len(shapes)), shapes)
        ]


class _Tokens:
    """Whitespace-separated tokens of a text, with line numbers for the messages."""

    def __init__(self, text: str, what: str):
        self.what = what
        self._lines = text.split("\n")
        self._i, self._words = -1, []
        self.line = 1

    def _fill(self, what: str):
        while not self._words:
            self._i += 1
            if self._i >= len(self._lines):
                raise LfdPsoError(f"{self.what}: ends before {what} (no final '.')")
            self._words = self._lines[self._i].split()
            self.line = self._i + 2  # +1 for 1-based, +1 for the name line

    def word(self, what: str) -> str:
        self._fill(what)
        return self._words.pop(0)

    def rest_of_line(self) -> str:
        words, self._words = self._words, []
        return " ".join(words).strip()

    def number(self, what: str) -> float:
        w = self.word(what)
        try:
            x = float(w)
        except ValueError:
            raise LfdPsoError(f"{what}: {w!r} is not a number (line {self.line})") from None
        if not math.isfinite(x):
            raise LfdPsoError(f"{what} is not finite ({w}, line {self.line})")
        return x

    def integer(self, what: str) -> int:
        w = self.word(what)
        if not re.fullmatch(r"[0-9]{1,9}", w):  # ASCII digits: str.isdigit() takes "²", which int() refuses
            raise LfdPsoError(f"{what}: {w!r} is not a count (line {self.line})")
        return int(w)

    def pose(self, what: str) -> pin.SE3:
        p = [self.number(f"{what} position") for _ in range(3)]
        q = [self.number(f"{what} orientation") for _ in range(4)]
        return _pose(p, q, what)


# ---------------------------------------------------------------------------- public
def load_planning_scene(path) -> list:
    """The collision objects of a MoveIt planning scene file as obstacles.

    Parameters
    ----------
    path : str or Path
        A ``.yaml``/``.yml`` file (``moveit_msgs/PlanningScene``, ``PlanningSceneWorld`` or a list
        of ``CollisionObject``) or an RViz ``.scene`` file. See the module docstring.

    Returns
    -------
    list of Box, Sphere, Cylinder, Cone, Mesh
        In file order, named by object id (``id/k`` for the k-th shape of a composite object).

    Raises
    ------
    LfdPsoError
        One line naming the file and the object: unreadable file or YAML, an unknown primitive or
        shape type, wrong dimensions, NaN, a non-unit quaternion, an unknown frame, a mesh given
        by its vertices.
    """
    path = Path(path)
    text, what = _read_text(path, "scene")
    if path.suffix.lower() == ".scene":
        return _scene_text(text, what)
    content = _safe_yaml(text, what)
    objects, frames = _collision_objects(content, what)
    base = path.resolve().parent
    return [o for oid, obj in _by_id(objects, what).items() for o in _yaml_object(obj, oid, frames, base, what)]


def _read_text(path: Path, kind: str) -> tuple[str, str]:
    """The text of a ``kind`` file and how messages name it, or a one-line error."""
    if not path.is_file():
        raise LfdPsoError(f"{kind} file not found: {path}")
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"cannot read {kind} file {path}: {exc}") from None


#: YAML 1.2's floats that YAML 1.1 (PyYAML) reads as text: an exponent without a dot, ``1e-05``,
#: as ``rostopic echo`` and ``ros2 topic echo`` print small numbers.
_FLOAT_112 = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
_LOADER = None


def _yaml_loader():
    global _LOADER
    if _LOADER is None:
        import yaml

        # The safe loader (plain data only, never Python objects; yaml.safe_load's), libyaml's C build
        # when present: a MotionBenchMaker scene parses in ~10 ms with it, ~80 ms without.
        class Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
            pass

        Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_112, list("-+0123456789"))
        _LOADER = Loader
    return _LOADER


def _safe_yaml(text: str, what: str):
    import yaml

    try:
        return yaml.load(text, Loader=_yaml_loader())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise LfdPsoError(f"{what}: not valid YAML: {problem}{at}") from None
    except ValueError as exc:  # an integer of over 4300 digits (Python's int-from-text limit)
        raise LfdPsoError(f"{what}: not a readable YAML value: {str(exc).splitlines()[0]}") from None


class MotionRequest(NamedTuple):
    """Start and goal of a MoveIt motion-plan request, as joint angles (nv,) of a robot."""

    start: np.ndarray
    goal: np.ndarray


def load_request(path, robot) -> MotionRequest:
    """The start state and the goal joint constraints of a ``moveit_msgs/MotionPlanRequest`` YAML file.

    Parameters
    ----------
    path : str or Path
        A request file (MotionBenchMaker's ``request*.yaml``).
    robot : Robot
        The robot the angles are for. Joints of the file that the robot does not move are ignored
        when the robot locks them (:attr:`Robot.locked_joints`: MotionBenchMaker's requests
        give the Panda's fingers 0.065, past example-robot-data's 0.04 limit); any other joint the
        robot lacks is an error.

    Returns
    -------
    MotionRequest
        ``start`` and ``goal`` joint angles (nv,), each checked against the joint limits.

    Raises
    ------
    LfdPsoError
        One line: no start state or goal, a goal with other than joint constraints or with several
        alternatives, a joint missing or unknown, a value outside the limits.
    """
    text, what = _read_text(Path(path), "request")
    content = _safe_yaml(text, what)
    if not isinstance(content, dict) or "goal_constraints" not in content:
        raise LfdPsoError(f"{what}: not a MoveIt motion-plan request (no goal_constraints)")
    _mapping(content, what, _REQUEST_KEYS)
    state = _mapping(content.get("start_state"), f"{what}: start_state", _STATE_KEYS)
    state = _mapping(state.get("joint_state"), f"{what}: start_state.joint_state", _JOINT_STATE_KEYS)
    names = _list(state.get("name"), f"{what}: start_state.joint_state.name")
    values = _list(state.get("position"), f"{what}: start_state.joint_state.position")
    if not names or len(names) != len(values):
        raise LfdPsoError(
            f"{what}: start_state.joint_state needs as many positions as names, got {len(names)} names "
            f"and {len(values)} positions"
        )
    start = {}
    for name, v in zip(map(str, names), values):
        if name in start:
            raise LfdPsoError(f"{what}: start_state.joint_state names joint {name!r} twice")
        start[name] = v
    start = _angles(robot, start, f"{what}: start_state")
    goals = _list(content.get("goal_constraints"), f"{what}: goal_constraints")
    if len(goals) != 1:
        raise LfdPsoError(f"{what}: {len(goals)} goal_constraints; one (joint constraints) is read")
    goal = _mapping(goals[0], f"{what}: goal_constraints[0]", _CONSTRAINTS_KEYS)
    other = [k for k in ("position_constraints", "orientation_constraints", "visibility_constraints") if goal.get(k)]
    if other:
        raise LfdPsoError(f"{what}: the goal has {other[0]}; only joint_constraints are read")
    joints = {}
    for k, c in enumerate(_list(goal.get("joint_constraints"), f"{what}: goal joint_constraints")):
        c = _mapping(c, f"{what}: goal joint_constraints[{k}]", _JOINT_CONSTRAINT_KEYS)
        if "joint_name" not in c or "position" not in c:
            raise LfdPsoError(f"{what}: goal joint_constraints[{k}] needs joint_name and position")
        name = str(c["joint_name"])
        if name in joints:
            raise LfdPsoError(f"{what}: goal joint_constraints constrain joint {name!r} twice")
        joints[name] = c["position"]
    return MotionRequest(start, _angles(robot, joints, f"{what}: goal"))


def _angles(robot, values: dict, what: str) -> np.ndarray:
    """Joint angles (nv,) of the robot from a name -> value mapping.

    A joint the robot locks may be given only at its lock's value: another value would be dropped,
    and the arm planned in another posture than asked. The exception is a gripper a preset locks
    by default (the Panda's fingers: MotionBenchMaker's requests give them 0.065, past
    example-robot-data's 0.04 limit): it keeps its lock, as MoveIt plans the arm's group alone.
    """
    model = robot.model
    locked = getattr(robot, "locked_joints", {}) or {}
    out = np.empty(robot.nv)
    for j in range(1, model.njoints):
        name = model.names[j]
        if name not in values:
            raise LfdPsoError(f"{what} has no value for joint {name!r}")
        out[model.idx_vs[j]] = _number(values[name], f"{what} joint {name!r}")
    known = set(model.names)
    extra = [n for n in values if n not in known and n not in locked]
    if extra:
        raise LfdPsoError(
            f"{what}: joint {extra[0]!r} is not a joint of {robot.name!r} (nor locked in it); "
            f"its joints: {', '.join(model.names[1:])}"
        )
    grippers = _gripper_joints(robot)
    for name in values:
        if name in locked and name not in grippers:
            v = _number(values[name], f"{what} joint {name!r}")
            if abs(v - locked[name]) > _LOCK_TOLERANCE:
                raise LfdPsoError(
                    f"{what}: joint {name!r} is {v:.6g} in the file but locked at {locked[name]:.6g} in "
                    f"{robot.name!r}; lock it at the file's value (--lock {name}={v:.6g}) or give the lock's"
                )
    return robot.check_q(out, what)


def _gripper_joints(robot) -> set[str]:
    """The joints a :func:`~lfdpso_pin.load_robot` preset locks by default: its gripper's."""
    preset = _PRESETS.get(getattr(robot, "preset", None) or "")
    return set(preset.locked_joints) if preset else set()
