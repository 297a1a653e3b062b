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

import warnings
from pathlib import Path

import pinocchio as pin

from ..errors import LfdPsoError
from .goals import QUATERNION_TOLERANCE
from .moveit_request import MotionRequest, load_request
from .obstacles import Mesh
from .ros_messages import (
    _IDENTITY,
    _STATE_KEYS,
    _YAML_PRIMITIVES,
    MAX_SHAPES,
    _list,
    _mapping,
    _names,
    _number,
    _primitive,
    _read_text,
    _safe_yaml,
    _shown,
    _transform,
    _virtual_joint,
    _yaml_pose,
)
from .rviz_scene import _scene_text

__all__ = [
    "load_planning_scene",
    "load_allowed_collisions",
    "load_attached_objects",
    "attach_scene_objects",
    "load_request",
    "MotionRequest",
    "QUATERNION_TOLERANCE",
    "MAX_SHAPES",
]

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


# ---------------------------------------------------------------------------- YAML
def _collision_objects(content, what: str, robot=None, start=None) -> tuple[list, dict, pin.SE3]:
    """The collision objects of a PlanningScene / PlanningSceneWorld / list, the known frames (their
    placements in the planning frame) and the planning frame's placement in the robot's base frame."""
    frames = {"": _IDENTITY, "world": _IDENTITY}
    if isinstance(content, list):
        return content, _with_links(frames, robot, start, _IDENTITY), _IDENTITY
    if not isinstance(content, dict):
        raise LfdPsoError(f"{what}: not a MoveIt planning scene (a YAML mapping with world.collision_objects)")
    if "world" in content:
        scene = _mapping(content, what, _SCENE_KEYS)
        world = _mapping(scene["world"], f"{what}: world", _WORLD_KEYS)
    elif "collision_objects" in content:  # a PlanningSceneWorld
        scene, world = {}, _mapping(content, what, _WORLD_KEYS)
    else:
        raise LfdPsoError(f"{what}: not a MoveIt planning scene: no world.collision_objects")
    base, planning = _virtual_joint(
        _mapping(scene.get("robot_state"), f"{what}: robot_state", _STATE_KEYS), f"{what}: robot_state"
    )
    frames[planning] = _IDENTITY  # the header names the planning frame
    if robot is None and not base.isIdentity(1e-12):
        raise LfdPsoError(
            f"{what}: robot_state.multi_dof_joint_state places the robot in the world; load the scene with the "
            "robot (load_scene(path, robot=robot)) to express the objects in its base frame"
        )
    for k, t in enumerate(_list(scene.get("fixed_frame_transforms"), f"{what}: fixed_frame_transforms")):
        where = f"{what}: fixed_frame_transforms[{k}]"
        t = _mapping(t, where, _TRANSFORM_KEYS)
        frames[str(_mapping(t.get("header"), f"{where}.header", _HEADER_KEYS).get("frame_id", "")).lstrip("/")] = (
            _IDENTITY  # the planning frame, which the transforms start from
        )
        frames[str(t.get("child_frame_id", "")).lstrip("/")] = _transform(t.get("transform"), where)
    octomap = _mapping(_mapping(world.get("octomap"), f"{what}: world.octomap").get("octomap"), f"{what}: octomap")
    if octomap.get("data"):
        raise LfdPsoError(f"{what}: the scene holds an octomap, which is not read; give the cloud as a point_cloud")
    objects = _list(world.get("collision_objects"), f"{what}: world.collision_objects")
    return objects, _with_links(frames, robot, start, base), base.inverse()


_LINKS = object()  # the key telling that the frames hold the robot's links


def _with_links(frames: dict, robot, start, base: pin.SE3) -> dict:
    """``frames`` and the robot's links at ``start`` (angles; ``robot.q_ref`` when None), placed in
    the planning frame by the virtual joint's transform ``base`` (MoveIt resolves link names first)."""
    if robot is None:
        return frames
    q = robot.configuration(robot.q_ref if start is None else robot.check_q(start, "start"))
    data = robot.model.createData()  # a Data of its own: never shared between threads
    pin.framesForwardKinematics(robot.model, data, q)
    links = {f.name: base * data.oMf[i] for i, f in enumerate(robot.model.frames) if f.type == pin.FrameType.BODY}
    return {**frames, **links, _LINKS: None}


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


def _yaml_object(obj: dict, oid: str, frames: dict, to_base: pin.SE3, base: Path, what: str) -> list:
    where = f"{what}: object {oid!r}"
    _mapping(obj, where, _OBJECT_KEYS)
    op = obj.get("operation", 0)
    if op not in (0, "0", "ADD", b"\x00", "\x00"):
        raise LfdPsoError(f"{where}: operation {_shown(op)}: a scene file holds objects to ADD (0) only")
    frame = str(_mapping(obj.get("header"), f"{where} header", _HEADER_KEYS).get("frame_id", "")).lstrip("/")
    if frame not in frames:
        known = ", ".join(repr(f) for f in sorted(k for k in frames if k is not _LINKS))
        hint = "" if _LINKS in frames else "; a robot link's frame resolves when the scene is loaded with the robot"
        raise LfdPsoError(f"{where}: unknown frame {frame!r}; known: {known}{hint}")
    if obj.get("planes"):
        raise LfdPsoError(f"{where}: planes are not supported (an infinite plane); use a thin box")
    top = to_base * frames[frame] * _yaml_pose(obj.get("pose"), f"{where} pose")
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


# ---------------------------------------------------------------------------- public
def load_planning_scene(path, robot=None, start=None) -> list:
    """The collision objects of a MoveIt planning scene file as obstacles, in the robot's base frame.

    Parameters
    ----------
    path : str or Path
        A ``.yaml``/``.yml`` file (``moveit_msgs/PlanningScene``, ``PlanningSceneWorld`` or a list
        of ``CollisionObject``) or an RViz ``.scene`` file. See the module docstring.
    robot : Robot, optional
        The robot the scene is for: its link names resolve as frames (at ``start``), and the
        scene's ``robot_state.multi_dof_joint_state`` (the virtual joint) places it in the world.
        Without it, only the planning frame and ``fixed_frame_transforms`` resolve, and a scene
        that moves the robot's base is refused.
    start : array_like, optional
        The robot's joint angles (nv,) the link frames are taken at; ``robot.q_ref`` by default.

    Returns
    -------
    list of Box, Sphere, Cylinder, Cone, Mesh
        In file order (a later object of an id replaces the earlier, as in MoveIt), named by
        object id (``id/k`` for the k-th shape of a composite object), placed in the robot's base
        frame (the frame of its model's root).

    Raises
    ------
    LfdPsoError
        One line naming the file and the object: unreadable file or YAML, an unknown key, an
        object with no shapes, an unknown primitive or shape type, wrong dimensions, NaN, a
        non-unit quaternion, an unknown frame, a mesh given by its vertices, over
        :data:`MAX_SHAPES` shapes.
    """
    path = Path(path)
    text, what = _read_text(path, "scene")
    if path.suffix.lower() == ".scene":
        return _scene_text(text, what)
    content = _safe_yaml(text, what)
    objects, frames, to_base = _collision_objects(content, what, robot, start)
    base = path.resolve().parent
    held = {oid for oid, _ in _attached_entries(content, what)}
    chosen = _by_id(objects, what)
    for oid in held & set(chosen):  # MoveIt attaches an object of the world by taking it out of the world
        warnings.warn(f"{what}: object {oid!r} is attached to the robot; it leaves the world", stacklevel=2)
        del chosen[oid]
    return [o for oid, obj in chosen.items() for o in _yaml_object(obj, oid, frames, to_base, base, what)]


_ATTACHED_KEYS = ("link_name", "object", "touch_links", "detach_posture", "weight")


def _attached_entries(content, what: str) -> list[tuple[str, dict]]:
    """The ``robot_state.attached_collision_objects`` of a PlanningScene, by object id, checked."""
    if not isinstance(content, dict) or not isinstance(content.get("robot_state"), dict):
        return []
    state = content["robot_state"]
    out = {}
    for k, entry in enumerate(_list(state.get("attached_collision_objects"), f"{what}: attached_collision_objects")):
        where = f"{what}: attached_collision_objects[{k}]"
        entry = _mapping(entry, where, _ATTACHED_KEYS)
        obj = _mapping(entry.get("object"), f"{where}.object")
        oid = str(obj.get("id", "")) or f"attached_{k}"
        if oid in out:
            warnings.warn(f"{what}: attached object {oid!r} is given twice; the later one is kept", stacklevel=3)
        out[oid] = entry
    return list(out.items())


def load_attached_objects(path, robot, start=None) -> list[tuple[str, list, tuple[str, ...]]]:
    """The attached objects of a MoveIt planning scene (``robot_state.attached_collision_objects``).

    Each is ``(link, obstacles, touch_links)``: the link it is attached to (``link_name``), its shapes as
    obstacles in the robot's base frame with the robot at ``start`` (``robot.q_ref`` by default; named as
    world objects are, ``id`` or ``id/k``), and the links it may touch. The object's pose is in its
    ``header.frame_id``: the link's frame when the frame is empty or the link, else any frame the scene
    resolves (MoveIt expresses it in the link's frame at the scene's state). :func:`attach_scene_objects`
    attaches them. Other scene files (``.scene``, lists of objects) hold none: an empty list.

    Raises
    ------
    LfdPsoError
        One line, as :func:`load_planning_scene`: an unknown key, an unknown link, an object with no shapes.
    """
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        return []
    text, what = _read_text(path, "scene")
    content = _safe_yaml(text, what)
    entries = _attached_entries(content, what)
    if not entries:
        return []
    _, frames, to_base = _collision_objects(content, what, robot, start)
    links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
    out = []
    for oid, entry in entries:
        where = f"{what}: attached object {oid!r}"
        link = str(entry.get("link_name", ""))
        if link not in links:
            raise LfdPsoError(f"{where}: link_name {link!r} is not a link of {robot.name!r}")
        touch = tuple(str(t) for t in _list(entry.get("touch_links"), f"{where}.touch_links"))
        obj = dict(entry["object"])
        header = dict(_mapping(obj.get("header"), f"{where} header", _HEADER_KEYS))
        header["frame_id"] = str(header.get("frame_id", "")).lstrip("/") or link
        obj["header"] = header
        shapes = _yaml_object(obj, oid, frames, to_base, path.resolve().parent, what)
        out.append((link, shapes, touch))
    return out


def attach_scene_objects(path, robot, start=None):
    """``robot`` with the attached objects of a MoveIt scene file attached (:meth:`Robot.attach`, every shape of
    an object with its touch links), placed where the scene puts them with the robot at ``start``; ``robot``
    itself when the file has none."""
    q = robot.q_ref if start is None else robot.check_q(start, "start")
    for link, shapes, touch in load_attached_objects(path, robot, start):
        for ob in shapes:
            robot = robot.attach(link, ob, touch_links=touch, q=q)
    return robot


_ACM_KEYS = ("entry_names", "entry_values", "default_entry_names", "default_entry_values")


def load_allowed_collisions(path, robot, obstacles) -> list[tuple[str, str]]:
    """The (link, object) pairs a MoveIt scene's ``allowed_collision_matrix`` allows to touch.

    Parameters
    ----------
    path : str or Path
        A PlanningScene YAML file (other scene files have no matrix: an empty list).
    robot : Robot
        Its link names are the links of the pairs.
    obstacles : list
        The scene's obstacles (their names: MoveIt object ids, ``id/k`` for composite shapes).

    Returns
    -------
    list of (str, str)
        ``(link, object id)`` for every true entry between a robot link and an object of the scene,
        and for every link or object whose default entry is true (then with every object, or every
        link). Link-link entries (self-collision) and object-object entries (obstacles never move)
        are left out.
    """
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        return []
    text, what = _read_text(path, "scene")
    content = _safe_yaml(text, what)
    if not isinstance(content, dict):
        return []
    acm = _mapping(content.get("allowed_collision_matrix"), f"{what}: allowed_collision_matrix", _ACM_KEYS)
    where = f"{what}: allowed_collision_matrix"
    names = [str(n) for n in _list(acm.get("entry_names"), f"{where}.entry_names")]
    rows = _list(acm.get("entry_values"), f"{where}.entry_values")
    if len(rows) != len(names):
        raise LfdPsoError(f"{where}: {len(names)} entry_names but {len(rows)} rows of entry_values")
    links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
    # An attached object's entries are its own (MoveIt names the attached body by its id), one per shape.
    held: dict[str, list[str]] = {}
    for a in robot.attached:
        held.setdefault(a.name.split("/")[0], []).append(a.name)
    ids = {(o.name or "").split("/")[0] for o in obstacles} - {""}
    pairs = set()
    for i, row in enumerate(rows):
        if isinstance(row, dict):  # ROS 2 prints each row as {enabled: [...]}
            row = _mapping(row, f"{where}.entry_values[{i}]", ("enabled",)).get("enabled")
        row = _list(row, f"{where}.entry_values[{i}]")
        if len(row) != len(names):
            raise LfdPsoError(f"{where}.entry_values[{i}]: {len(row)} values for {len(names)} entry_names")
        for j, v in enumerate(row):
            if not isinstance(v, bool):
                raise LfdPsoError(f"{where}.entry_values[{i}][{j}] must be true or false, got {_shown(v)}")
            a, b = names[i], names[j]
            for x, y in ((a, b), (b, a)):
                if v and y in ids and (x in links or x in held):
                    pairs.update((n, y) for n in held.get(x, [x]))
    defaults = [str(n) for n in _list(acm.get("default_entry_names"), f"{where}.default_entry_names")]
    values = _list(acm.get("default_entry_values"), f"{where}.default_entry_values")
    if len(values) != len(defaults):
        raise LfdPsoError(f"{where}: {len(defaults)} default_entry_names but {len(values)} default_entry_values")
    for name, v in zip(defaults, values):
        if not isinstance(v, bool):
            raise LfdPsoError(f"{where}.default_entry_values must be true or false, got {_shown(v)}")
        if v and (name in links or name in held):
            pairs.update((n, o) for n in held.get(name, [name]) for o in ids)
        elif v and name in ids:
            pairs.update((link, name) for link in links | {n for ns in held.values() for n in ns})
    return sorted(pairs)
