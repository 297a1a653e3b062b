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
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import LfdPsoError
from .obstacles import Box, Cone, Cylinder, Mesh, Sphere

__all__ = ["load_planning_scene", "load_request", "MotionRequest", "QUATERNION_TOLERANCE"]

#: Largest accepted deviation of a quaternion's norm from 1. C++ streams print 6 significant
#: digits by default (RViz's ``.scene`` export), which leaves up to ~1e-6 of error in the norm;
#: accepted quaternions are then normalized, as MoveIt does.
QUATERNION_TOLERANCE = 1e-5

_IDENTITY = pin.SE3.Identity()
#: SolidPrimitive types -> the count of their dimensions.
_YAML_PRIMITIVES = {
    "box": 3,
    "sphere": 1,
    "cylinder": 2,
    "cone": 2,
}


# ---------------------------------------------------------------------------- poses
def _number(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise LfdPsoError(f"{what} must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise LfdPsoError(f"{what} is not finite ({x})")
    return x


def _numbers(v, keys: str, what: str) -> list[float]:
    """A list ``[a, b, ...]`` or a mapping ``{x: a, y: b, ...}`` of ``len(keys)`` finite numbers."""
    if isinstance(v, dict):
        missing = [k for k in keys if k not in v]
        if missing or set(v) - set(keys):
            raise LfdPsoError(f"{what} must have the keys {', '.join(keys)}, got {sorted(v)}")
        v = [v[k] for k in keys]
    if not isinstance(v, (list, tuple)) or len(v) != len(keys):
        raise LfdPsoError(f"{what} must be {len(keys)} numbers ({' '.join(keys)}), got {v!r}")
    return [_number(x, f"{what} {k}") for k, x in zip(keys, v)]


def _pose(position, orientation, what: str) -> pin.SE3:
    """An SE3 from a position (x y z) and a quaternion (x y z w), checked to be unit."""
    p = _numbers(position, "xyz", f"{what} position")
    x, y, z, w = _numbers(orientation, "xyzw", f"{what} orientation")
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise LfdPsoError(
            f"{what} orientation [{x:g}, {y:g}, {z:g}, {w:g}] (x y z w) is not a unit quaternion (norm {norm:.6g})"
        )
    q = pin.Quaternion(w / norm, x / norm, y / norm, z / norm)  # pinocchio takes w first
    return pin.SE3(q.matrix(), np.array(p))


def _yaml_pose(d, what: str) -> pin.SE3:
    if d is None:
        return _IDENTITY
    if not isinstance(d, dict) or set(d) - {"position", "orientation"}:
        raise LfdPsoError(f"{what} must be a mapping with position and orientation, got {d!r}")
    return _pose(d.get("position", [0.0, 0.0, 0.0]), d.get("orientation", [0.0, 0.0, 0.0, 1.0]), what)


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
    for k, t in enumerate(content.get("fixed_frame_transforms") or []):
        tf = t.get("transform", {}) if isinstance(t, dict) else {}
        child = str(t.get("child_frame_id", "")).lstrip("/") if isinstance(t, dict) else ""
        frames[child] = _pose(
            tf.get("translation", [0, 0, 0]), tf.get("rotation", [0, 0, 0, 1]), f"fixed_frame_transforms[{k}]"
        )
    world = content.get("world", content)
    if not isinstance(world, dict) or "collision_objects" not in world:
        raise LfdPsoError(f"{what}: not a MoveIt planning scene: no world.collision_objects")
    octomap = (world.get("octomap") or {}).get("octomap") or {}
    if octomap.get("data"):
        raise LfdPsoError(f"{what}: the scene holds an octomap, which is not read; give the cloud as a point_cloud")
    objects = world.get("collision_objects") or []
    if not isinstance(objects, list):
        raise LfdPsoError(f"{what}: world.collision_objects must be a list")
    return objects, frames


def _yaml_object(obj, k: int, frames: dict, base: Path, what: str) -> list:
    if not isinstance(obj, dict):
        raise LfdPsoError(f"{what}: collision_objects[{k}] must be a mapping, got {type(obj).__name__}")
    oid = str(obj.get("id", "")) or f"object_{k}"
    where = f"{what}: object {oid!r}"
    op = obj.get("operation", 0)
    if op not in (0, "0", "ADD", b"\x00", "\x00"):
        raise LfdPsoError(f"{where}: operation {op!r}: a scene file holds objects to ADD (0) only")
    frame = str((obj.get("header") or {}).get("frame_id", "")).lstrip("/")
    if frame not in frames:
        raise LfdPsoError(
            f"{where}: unknown frame {frame!r}; known: {', '.join(repr(f) for f in sorted(frames))} "
            "(the scene's frame is the robot's base frame)"
        )
    if obj.get("planes"):
        raise LfdPsoError(f"{where}: planes are not supported (an infinite plane); use a thin box")
    top = frames[frame] * _yaml_pose(obj.get("pose"), f"{where} pose")
    shapes = []  # (kind, dims or mesh entry, local pose)
    prims, poses = obj.get("primitives") or [], obj.get("primitive_poses") or []
    if len(prims) != len(poses):
        raise LfdPsoError(f"{where}: {len(prims)} primitives but {len(poses)} primitive_poses")
    for j, (pr, po) in enumerate(zip(prims, poses)):
        kind = str(pr.get("type", "")).lower() if isinstance(pr, dict) else ""
        kind = {"1": "box", "2": "sphere", "3": "cylinder", "4": "cone"}.get(kind, kind)  # numeric type codes
        if kind not in _YAML_PRIMITIVES:
            raise LfdPsoError(
                f"{where}: unknown primitive type {pr.get('type') if isinstance(pr, dict) else pr!r}; "
                f"known: {', '.join(_YAML_PRIMITIVES)}"
            )
        dims = pr.get("dimensions")
        n = _YAML_PRIMITIVES[kind]
        if not isinstance(dims, (list, tuple)) or len(dims) != n:
            raise LfdPsoError(f"{where}: a {kind} needs {n} dimensions, got {dims!r}")
        dims = [_number(x, f"{where} {kind} dimensions") for x in dims]
        shapes.append((kind, dims, _yaml_pose(po, f"{where} primitive_poses[{j}]")))
    meshes, mposes = obj.get("meshes") or [], obj.get("mesh_poses") or []
    if len(meshes) != len(mposes):
        raise LfdPsoError(f"{where}: {len(meshes)} meshes but {len(mposes)} mesh_poses")
    for j, (me, po) in enumerate(zip(meshes, mposes)):
        shapes.append(("mesh", me, _yaml_pose(po, f"{where} mesh_poses[{j}]")))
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
    resource = entry.get("resource") if isinstance(entry, dict) else None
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
    out = []
    while True:
        marker = tokens.word("'*' (an object) or '.' (the end)")
        if marker == ".":
            return out
        if marker != "*":
            raise LfdPsoError(f"{what}: unknown marker {marker!r} (line {tokens.line}); expected '*' or '.'")
        oid = tokens.rest_of_line() or f"object_{len(out)}"
        where = f"{what}: object {oid!r}"
        top = tokens.pose(where) if new_format else _IDENTITY
        count = tokens.integer(f"{where} shape count")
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
        for name, (kind, dims, local) in zip(_names(oid, len(shapes)), shapes):
            out.append(_primitive(kind, dims, top * local, name, where))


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
        if not w.isdigit():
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
    return [o for k, obj in enumerate(objects) for o in _yaml_object(obj, k, frames, base, what)]


def _read_text(path: Path, kind: str) -> tuple[str, str]:
    """The text of a ``kind`` file and how messages name it, or a one-line error."""
    if not path.is_file():
        raise LfdPsoError(f"{kind} file not found: {path}")
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"cannot read {kind} file {path}: {exc}") from None


def _safe_yaml(text: str, what: str):
    import yaml

    # The safe loader (plain data only, never Python objects; yaml.safe_load's), libyaml's C build
    # when present: a MotionBenchMaker scene parses in ~10 ms with it, ~80 ms without.
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise LfdPsoError(f"{what}: not valid YAML: {problem}{at}") from None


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
    state = (content.get("start_state") or {}).get("joint_state") or {}
    names, values = state.get("name") or [], state.get("position") or []
    if not names or len(names) != len(values):
        raise LfdPsoError(f"{what}: start_state.joint_state needs as many positions as names, got {names!r}")
    start = _angles(robot, dict(zip(map(str, names), values)), f"{what}: start_state")
    goals = content.get("goal_constraints") or []
    if len(goals) != 1:
        raise LfdPsoError(f"{what}: {len(goals)} goal_constraints; one (joint constraints) is read")
    goal = goals[0] or {}
    other = [k for k in ("position_constraints", "orientation_constraints", "visibility_constraints") if goal.get(k)]
    if other:
        raise LfdPsoError(f"{what}: the goal has {other[0]}; only joint_constraints are read")
    joints = {}
    for k, c in enumerate(goal.get("joint_constraints") or []):
        if not isinstance(c, dict) or "joint_name" not in c or "position" not in c:
            raise LfdPsoError(f"{what}: goal joint_constraints[{k}] needs joint_name and position")
        joints[str(c["joint_name"])] = c["position"]
    return MotionRequest(start, _angles(robot, joints, f"{what}: goal"))


def _angles(robot, values: dict, what: str) -> np.ndarray:
    """Joint angles (nv,) of the robot from a name -> value mapping (locked joints ignored)."""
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
    return robot.check_q(out, what)
