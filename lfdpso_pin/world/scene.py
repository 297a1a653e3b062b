"""Scenes: sets of obstacles for a planning request.

:func:`load_scene` reads a scene file (JSON, or MoveIt's planning-scene YAML and RViz ``.scene``
files through :mod:`lfdpso_pin.moveit`); :func:`save_scene` writes one (JSON); :func:`random_scene`
draws spheres on the path an arm sweeps along its LfD motion (the benchmarks' and demos' random
scenes).

Scene files
-----------
A JSON object ``{"obstacles": [...]}`` (or just the list). Every entry has a ``type`` and the
fields of the matching class of :mod:`lfdpso_pin.collision`, lengths in metres::

    {"obstacles": [
      {"type": "sphere", "center": [0.5, 0.0, 0.4], "radius": 0.05},
      {"type": "box", "center": [0.5, 0.0, 0.1], "half_extents": [0.3, 0.4, 0.02], "rpy": [0, 0, 0.3]},
      {"type": "capsule", "a": [0.4, -0.2, 0.3], "b": [0.4, 0.2, 0.3], "radius": 0.03},
      {"type": "cylinder", "center": [0.6, 0.2, 0.1], "radius": 0.03, "length": 0.14},
      {"type": "mesh", "path": "shelf.stl", "scale": 0.001, "center": [0.6, 0, 0], "convex": false},
      {"type": "point_cloud", "path": "cloud.npy", "resolution": 0.01, "center": [0, 0, 0]}
    ]}

- Types (case-insensitive): ``sphere``, ``box`` (``half_extents``: HALF side lengths),
  ``capsule`` (``a``/``b`` end points, or ``center``/``length``/``rotation``), ``cylinder``
  (``center``, ``radius``, full ``length`` along the local z axis, flat ends), ``cone`` (the
  same fields; base at ``-length/2``, tip at ``+length/2``), ``mesh``
  (STL/OBJ/DAE, any format Coal's loader reads), ``point_cloud`` (``path`` to a ``.npy``
  (K, 3) or ``.ply`` file, or inline ``points``). The class names ``Sphere``, ``Box``,
  ``Capsule``, ``Cylinder``, ``Cone``, ``Mesh``, ``PointCloud`` are accepted too, so a saved plan's
  ``report.obstacles`` reloads with :func:`load_scene`.
- Orientation: ``rotation`` (a 3x3 matrix, columns = the object's axes in the world) or
  ``rpy`` (roll, pitch, yaw in rad, as ``pinocchio.rpy.rpyToMatrix``); identity by default.
- File paths: relative paths are relative to the folder of the scene file (not to the
  working directory), so a scene folder can be moved as a whole. Saved plans record
  absolute paths, so that a plan reloads from any working directory on the same machine.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._base.io import parse_json, write_text
from ..errors import LfdPsoError
from .collision import CollisionScene
from .moveit import load_planning_scene
from .obstacles import Box, Capsule, Cone, Cylinder, Mesh, PointCloud, Sphere, as_obstacles, obstacle_to_dict

__all__ = ["load_scene", "save_scene", "obstacles_from_dicts", "random_scene"]

#: Scene-file type names -> (class, fields the entry may have).
_TYPES = {
    "sphere": (Sphere, ("center", "radius", "name")),
    "box": (Box, ("center", "half_extents", "rotation", "rpy", "name")),
    "capsule": (Capsule, ("a", "b", "center", "length", "radius", "rotation", "rpy", "name")),
    "cylinder": (Cylinder, ("center", "radius", "length", "rotation", "rpy", "name")),
    "cone": (Cone, ("center", "radius", "length", "rotation", "rpy", "name")),
    "mesh": (Mesh, ("path", "scale", "center", "rotation", "rpy", "convex", "name")),
    "point_cloud": (PointCloud, ("path", "points", "resolution", "center", "rotation", "rpy", "name")),
}
_ALIASES = {"pointcloud": "point_cloud", "point-cloud": "point_cloud", "cloud": "point_cloud"}

#: What a field's JSON value must be, whatever the obstacle type: JSON has numbers, booleans and
#: text, and a scene must use the right one ("convex": "false" used to mean True, "radius": "0.04"
#: was read as a number). Values are checked further (shape, range) by the obstacle classes.
_FIELD_KINDS = {
    "center": "numbers",
    "a": "numbers",
    "b": "numbers",
    "half_extents": "numbers",
    "size": "numbers",
    "rotation": "numbers",
    "rpy": "numbers",
    "points": "numbers",
    "scale": "numbers",
    "radius": "number",
    "length": "number",
    "resolution": "number",
    "convex": "bool",
    "name": "text",
    "path": "text",
}
_KIND_WORDS = {
    "number": "a number",
    "numbers": "a number or a list of numbers",
    "bool": "true or false",
    "text": "a string",
}


def _json_kind(v, kind: str) -> bool:
    """Whether a parsed JSON value ``v`` is of ``kind`` (bool is not a number in a scene file)."""
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "text":
        return isinstance(v, str)
    if kind == "number":
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    if isinstance(v, list):
        return all(_json_kind(x, "numbers") for x in v)
    return _json_kind(v, "number") or isinstance(v, np.ndarray)


def _check_kinds(fields: dict, where: str) -> None:
    for key, v in fields.items():
        kind = _FIELD_KINDS.get(key)
        if kind and not _json_kind(v, kind):
            shown = json.dumps(v) if isinstance(v, (str, bool, int, float)) or v is None else type(v).__name__
            raise LfdPsoError(f"{where}: {key} must be {_KIND_WORDS[kind]}, got {shown[:40]}")


def load_scene(source, robot=None, start=None) -> list:
    """Obstacles of a scene file, or of its already parsed content.

    Parameters
    ----------
    source : str, Path, dict or list
        A scene file, read by its suffix: ``.yaml``/``.yml`` a MoveIt planning scene and
        ``.scene`` an RViz scene-geometry file (:func:`lfdpso_pin.moveit.load_planning_scene`),
        anything else this module's JSON (see the module docstring). Or a dict
        ``{"obstacles": [...]}``, or the list of entries itself (for instance a saved plan's
        ``report.obstacles``).
    robot : Robot, optional
        For MoveIt scenes: the robot whose link names resolve as frames (at ``start``, its angles;
        ``robot.q_ref`` by default) and whose base the scene's virtual joint places
        (:func:`lfdpso_pin.moveit.load_planning_scene`). JSON scenes are in the base frame already.
    start : array_like, optional

    Returns
    -------
    list of Sphere, Box, Capsule, Cylinder, Cone, Mesh, PointCloud
        Meshes and point clouds are read, and checked, here. MoveIt objects are named by their id.

    Raises
    ------
    LfdPsoError
        One line naming the file and the entry: unreadable JSON, an unknown obstacle type, an
        unknown or missing field, a bad value, an unreadable mesh or point cloud.
    """
    if isinstance(source, (dict, list)):
        return obstacles_from_dicts(source, base=Path.cwd(), what="scene")
    path = Path(source)
    if not path.is_file():
        raise LfdPsoError(f"scene file not found: {path}")
    if path.suffix.lower() in (".yaml", ".yml", ".scene"):
        return load_planning_scene(path, robot=robot, start=start)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"cannot read scene file {path}: {exc}") from None
    content = parse_json(text, str(path))
    return obstacles_from_dicts(content, base=path.resolve().parent, what=str(path))


def obstacles_from_dicts(content, base, what: str = "scene") -> list:
    """Obstacles from scene entries; relative file paths are taken relative to ``base``."""
    entries = content.get("obstacles") if isinstance(content, dict) else content
    if isinstance(content, dict) and (set(content) - {"obstacles"} or entries is None):
        extra = sorted(set(content) - {"obstacles"})
        raise LfdPsoError(f'{what}: a scene is {{"obstacles": [...]}}' + (f"; unknown key(s) {extra}" if extra else ""))
    if not isinstance(entries, list):
        raise LfdPsoError(f"{what}: obstacles must be a list of objects, got {type(entries).__name__}")
    return [_obstacle(e, i, Path(base), what) for i, e in enumerate(entries)]


def _obstacle(entry, i: int, base: Path, what: str):
    where = f"{what}: obstacles[{i}]"
    if not isinstance(entry, dict):
        raise LfdPsoError(f'{where} must be an object with a "type", got {type(entry).__name__}')
    if "type" not in entry:
        raise LfdPsoError(f'{where} has no "type"; known types: {", ".join(_TYPES)}')
    kind = str(entry["type"]).lower()
    kind = _ALIASES.get(kind, kind)
    if kind not in _TYPES:
        raise LfdPsoError(f"{where}: unknown obstacle type {entry['type']!r}; known types: {', '.join(_TYPES)}")
    cls, allowed = _TYPES[kind]
    where = f"{where} ({kind})"
    fields = {k: v for k, v in entry.items() if k != "type"}
    unknown = sorted(set(fields) - set(allowed))
    if unknown:
        raise LfdPsoError(f"{where}: unknown field(s) {', '.join(unknown)}; known: {', '.join(allowed)}")
    _check_kinds(fields, where)
    if "rpy" in fields:
        if "rotation" in fields:
            raise LfdPsoError(f"{where}: give rotation or rpy, not both")
        try:
            rpy = np.asarray(fields.pop("rpy"), dtype=float)
            assert rpy.shape == (3,) and np.all(np.isfinite(rpy))
        except (TypeError, ValueError, AssertionError):
            raise LfdPsoError(f"{where}: rpy must be 3 finite numbers (roll, pitch, yaw in rad)") from None
        fields["rotation"] = pin.rpy.rpyToMatrix(*rpy)
    for key in ("path",):
        if key in fields:
            if not isinstance(fields[key], str) or not fields[key]:
                raise LfdPsoError(f"{where}: {key} must be a file name (a non-empty string)")
            p = Path(fields[key]).expanduser()
            fields[key] = str(p if p.is_absolute() else base / p)
    if cls is Capsule:
        _check_capsule_form(fields, where)
    try:
        if cls is Capsule and "center" in fields:
            return Capsule.from_axis(**fields)
        if cls is PointCloud:
            if ("path" in fields) == ("points" in fields):
                raise LfdPsoError("give path (a .npy or .ply file) or points, not both or neither")
            if "path" in fields:
                return PointCloud.from_file(**fields)
        return cls(**fields)
    except TypeError as exc:  # a missing required field, or one that does not go with the others
        text = str(exc)
        named = text.split("argument")[-1].strip(": ")
        if "unexpected keyword" in text:
            raise LfdPsoError(f"{where}: field {named} does not go with {', '.join(sorted(fields))}") from None
        raise LfdPsoError(f"{where}: missing field {named}") from None
    except LfdPsoError as exc:
        raise LfdPsoError(f"{where}: {exc}") from None


def _check_capsule_form(fields: dict, where: str) -> None:
    """A capsule is given by its end points (a, b) or by its axis (center, length, rotation):
    name the field that is missing or that mixes the two forms."""
    axis = [k for k in ("center", "length") if k in fields]
    ends = [k for k in ("a", "b") if k in fields]
    if axis and ends:
        raise LfdPsoError(f"{where}: give a and b, or center and length (and rotation), not {', '.join(ends + axis)}")
    need = ("center", "length") if axis else ("a", "b")
    lacking = [k for k in need if k not in fields]
    if lacking:
        raise LfdPsoError(
            f"{where}: missing field {' and '.join(lacking)}"
            + ("" if axis else " (or center and length: the axis form)")
        )
    if not axis and ("rotation" in fields):
        raise LfdPsoError(f"{where}: rotation/rpy goes with center and length, not with a and b")
    if "radius" not in fields:
        raise LfdPsoError(f"{where}: missing field radius")


def save_scene(obstacles, path) -> Path:
    """Write obstacles as a scene file (JSON) that :func:`load_scene` reads back; file paths are absolute."""
    entries = [obstacle_to_dict(o) for o in as_obstacles(obstacles)]
    path = Path(path)
    body = ",\n".join("  " + json.dumps(e) for e in entries)  # one obstacle per line
    write_text(path, '{"obstacles": [\n' + body + "\n]}\n")
    return path


def random_scene(robot, mpg, query, n_spheres: int, rng, radius=(0.04, 0.08), r_safe=0.01, attempts: int = 300):
    """Spheres of random radius on the path the arm sweeps along its LfD motion, clear of start and goal.

    Each candidate is centred on the trajectory of one of the robot's link frames (chosen at
    random), at 30-70 % of that frame's arc length, plus 1 cm noise. Only spheres farther than
    ``2 r_safe`` from the whole arm at the start and at the goal are kept. (Spheres on the
    end-effector path alone are rare on the Panda: its forearm and hand at the goal lie along the
    path its end effector has just travelled.) May return fewer than ``n_spheres`` rows.
    """
    _, q_lfd = mpg.predict(query)
    paths = robot.frame_positions(q_lfd)  # (N, F, 3)
    arcs = np.concatenate(
        [np.zeros((1, paths.shape[1])), np.cumsum(np.linalg.norm(np.diff(paths, axis=0), axis=2), axis=0)]
    )
    moving = np.flatnonzero(arcs[-1] > 0.05)
    spheres = []
    for _ in range(attempts):
        if len(spheres) == n_spheres or len(moving) == 0:
            break
        f = rng.choice(moving)
        s = rng.uniform(0.3, 0.7) * arcs[-1, f]
        centre = np.array([np.interp(s, arcs[:, f], paths[:, f, k]) for k in range(3)]) + rng.normal(0, 0.01, 3)
        sphere = Sphere(centre, rng.uniform(*radius))
        if CollisionScene(robot, [sphere], r_safe=r_safe).distances(q_lfd[[0, -1]]).min() > 2 * r_safe:
            spheres.append(sphere)
    return np.array([[*s.center, s.radius] for s in spheres]).reshape(-1, 4)
