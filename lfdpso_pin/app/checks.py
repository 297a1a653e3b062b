"""How one setting of :class:`~lfdpso_pin.app.settings.PlanSettings` is checked, by its kind.

A JSONL line gives any JSON value; the CLI's argparse types already match. Vectors become tuples of
floats (the settings are frozen and hashable), locked joints sorted ``(joint, value)`` pairs.

Private module: the public face is :class:`lfdpso_pin.batch.PlanSettings`.
"""

from __future__ import annotations

import numpy as np

from .._base.validation import as_array
from ..errors import LfdPsoError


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
