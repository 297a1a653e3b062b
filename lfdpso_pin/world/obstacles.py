"""Obstacles: small frozen dataclasses that become Coal geometries.

:class:`Sphere`, :class:`Box` (half extents), :class:`Capsule`, :class:`Cylinder`, :class:`Cone`, :class:`Mesh` (a
triangle mesh or its convex hull, read by Coal's loader) and :class:`PointCloud` (a Coal OcTree). Each is
immutable and validated on construction; ``to_coal()`` gives the Coal geometry and its
placement, and :func:`obstacle_to_dict` the JSON scene-file entry. :mod:`lfdpso_pin.collision`
pairs them with a robot's links. The types live by kind in :mod:`~lfdpso_pin.world.primitives`,
:mod:`~lfdpso_pin.world.mesh` and :mod:`~lfdpso_pin.world.point_cloud`; this module is their union.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np

from .._base.validation import as_array
from ..errors import LfdPsoError
from .mesh import Mesh
from .point_cloud import PointCloud, read_points
from .primitives import Box, Capsule, Cone, Cylinder, Sphere

__all__ = [
    "Sphere",
    "Box",
    "Capsule",
    "Cylinder",
    "Cone",
    "Mesh",
    "PointCloud",
    "Obstacle",
    "as_obstacles",
    "obstacle_to_dict",
    "read_points",
]


Obstacle = Sphere | Box | Capsule | Cylinder | Cone | Mesh | PointCloud
_OBSTACLE_TYPES = (Sphere, Box, Capsule, Cylinder, Cone, Mesh, PointCloud)


def obstacle_to_dict(o) -> dict:
    """An obstacle as a JSON-native dict, ``{"type": "Sphere", ...fields}``, the scene-file entry
    :func:`lfdpso_pin.scene.load_scene` reads back. Mesh and point-cloud files are recorded by
    absolute path (a point cloud made from an array records its points)."""
    if not isinstance(o, _OBSTACLE_TYPES):
        raise LfdPsoError(f"not an obstacle: {type(o).__name__}")
    out = {"type": type(o).__name__}
    for f in fields(o):
        v = getattr(o, f.name)
        if v is None or (f.name == "points" and o.path is not None):
            continue
        if f.name == "path":
            v = str(Path(v).resolve())
        out[f.name] = np.asarray(v).tolist() if isinstance(v, (tuple, np.ndarray)) else v
    return out


def as_obstacles(x) -> list[Obstacle]:
    """Normalize obstacles: a list of obstacle objects, one object, or an (O, 4) array of spheres.

    Parameters
    ----------
    x : Sphere, Box, Capsule, Cylinder, Cone, Mesh, PointCloud, a sequence of them, or array_like (O, 4)
        Array rows are ``[x, y, z, radius]`` (metres).

    Returns
    -------
    list
        Obstacle objects (possibly empty).

    Raises
    ------
    LfdPsoError
        Naming the offending entry (``obstacles[i]``).
    """
    if isinstance(x, _OBSTACLE_TYPES):
        return [x]
    if x is None:
        raise LfdPsoError(
            "obstacles must be a list of Sphere/Box/Capsule/Cylinder/Mesh/PointCloud or an (O, 4) array, got None"
        )
    if isinstance(x, (list, tuple)) and all(isinstance(o, _OBSTACLE_TYPES) for o in x):
        return list(x)
    if isinstance(x, (list, tuple)) and any(isinstance(o, _OBSTACLE_TYPES) for o in x):
        bad = next(i for i, o in enumerate(x) if not isinstance(o, _OBSTACLE_TYPES))
        raise LfdPsoError(
            f"obstacles[{bad}] is a {type(x[bad]).__name__}, not a Sphere, Box, Capsule, Cylinder, Mesh or PointCloud"
        )
    arr = as_array(x, "obstacles", None, finite=False)
    if arr.size == 0:
        return []
    arr = as_array(arr, "obstacles (rows of spheres [x, y, z, radius])", (None, 4), finite=False)
    out = []
    for i, row in enumerate(arr):
        try:
            out.append(Sphere(row[:3], row[3]))
        except LfdPsoError as exc:
            raise LfdPsoError(f"obstacles[{i}]: {exc}") from None
    return out


def describe_obstacle(obstacle, index: int) -> str:
    """How messages name an obstacle: ``obstacle 'table'`` when it has a name, else its index, type
    and centre, ``obstacle 1 (Sphere, centre [0.15, -0.01, -0.05] m)``."""
    name = getattr(obstacle, "name", None)
    if name:
        return f"obstacle {name!r}"
    if isinstance(obstacle, Capsule):
        center = 0.5 * (np.asarray(obstacle.a) + np.asarray(obstacle.b))
    else:
        center = np.asarray(getattr(obstacle, "center", np.zeros(3)), dtype=float)
    where = np.array2string(center, precision=4, separator=", ")
    return f"obstacle {index} ({type(obstacle).__name__}, centre {where} m)"
