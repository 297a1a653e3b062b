"""Values of ROS messages as YAML gives them: mappings, lists, numbers, poses, solid primitives.

Private to the MoveIt readers (:mod:`lfdpso_pin.world.moveit`, its ``.scene`` and request
readers): every check raises a one-line :class:`~lfdpso_pin.errors.LfdPsoError` naming ``what``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import LfdPsoError
from .goals import unit_quaternion
from .obstacles import Box, Cone, Cylinder, Sphere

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


_STATE_KEYS = ("joint_state", "multi_dof_joint_state", "attached_collision_objects", "is_diff")
_MULTI_DOF_KEYS = ("header", "joint_names", "transforms", "twist", "wrench")


def _virtual_joint(state: dict, what: str) -> tuple[pin.SE3, str]:
    """The transform of a ``moveit_msgs/RobotState``'s virtual joint (its one multi-dof joint: the
    robot's root link in the planning frame; identity when none) and the frame its header names."""
    where = f"{what}.multi_dof_joint_state"
    mdof = _mapping(state.get("multi_dof_joint_state"), where, _MULTI_DOF_KEYS)
    names = _list(mdof.get("joint_names"), f"{where}.joint_names")
    transforms = _list(mdof.get("transforms"), f"{where}.transforms")
    if len(names) != len(transforms):
        raise LfdPsoError(f"{where}: {len(names)} joint_names but {len(transforms)} transforms")
    if len(names) > 1:
        raise LfdPsoError(
            f"{where}: {len(names)} multi-dof joints ({', '.join(map(str, names))}); a fixed-base arm has one, "
            "its virtual joint"
        )
    frame = str(_mapping(mdof.get("header"), f"{where}.header", ("seq", "stamp", "frame_id")).get("frame_id", ""))
    if not names:
        return _IDENTITY, frame.lstrip("/")
    return _transform(transforms[0], f"{where}.transforms[0]"), frame.lstrip("/")
