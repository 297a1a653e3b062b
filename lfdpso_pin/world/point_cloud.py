"""Point-cloud obstacles (e.g. from a depth camera), as Coal OcTrees, and the point files they come from.

:class:`PointCloud` and :func:`read_points` (``.npy`` arrays and ``.ply`` files). Importable from
:mod:`lfdpso_pin.obstacles`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from .._base.io import read_npy
from .._base.validation import MAX_LENGTH, as_array, check_positive, check_vector
from ..errors import LfdPsoError
from .primitives import _label, _rot_array, _rotation

__all__ = ["PointCloud", "read_points"]


def read_points(path, what: str = "point cloud") -> np.ndarray:
    """Points (K, 3) of a ``.npy`` array or a ``.ply`` file (its vertex x, y, z; ASCII or binary).

    Raises
    ------
    LfdPsoError
        One line naming the file: missing, unreadable, not (K, 3), empty, or non-finite.
    """
    path = Path(path)
    if not path.is_file():
        raise LfdPsoError(f"{what}: point cloud file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            P = read_npy(path, what)
        elif suffix == ".ply":
            P = _read_ply_vertices(path)
        else:
            raise LfdPsoError(f"{what}: {path}: unknown point cloud format {suffix!r}; use .npy (K, 3) or .ply")
        P = np.asarray(P, dtype=float)
    except LfdPsoError:
        raise
    except (OSError, ValueError, TypeError, EOFError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LfdPsoError(f"{what}: cannot read point cloud {path}: {detail}") from None
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise LfdPsoError(f"{what}: {path} must hold points of shape (K, 3), K >= 1; got {P.shape}")
    if not np.all(np.isfinite(P)):
        row = int(np.argwhere(~np.isfinite(P))[0, 0])
        raise LfdPsoError(f"{what}: {path} holds NaN or inf coordinates (row {row})")
    return P


_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _read_ply_vertices(path: Path) -> np.ndarray:
    """The x, y, z columns of a PLY file's vertex element (no library here reads PLY point clouds:
    Coal's mesh loader refuses a PLY without faces)."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError("not a PLY file (no 'ply' magic line)")
        fmt, count, props, in_vertex, before = None, 0, [], False, 0
        for raw in f:
            line = raw.decode("ascii", "replace").split()
            if not line:
                continue
            if line[0] == "format":
                fmt = line[1]
            elif line[0] == "element":
                in_vertex = line[1] == "vertex"
                if in_vertex:
                    count = int(line[2])
                elif not props and count == 0:
                    before += 1  # an element before the vertices (unusual): not supported below
            elif line[0] == "property" and in_vertex:
                if line[1] == "list":
                    raise ValueError("list property in the vertex element")
                if line[1] not in _PLY_TYPES:
                    raise ValueError(f"unknown PLY property type {line[1]!r}")
                props.append((line[2], _PLY_TYPES[line[1]]))
            elif line[0] == "end_header":
                break
        else:
            raise ValueError("no end_header")
        names = [n for n, _ in props]
        if before or not all(c in names for c in "xyz"):
            raise ValueError("the vertex element must come first and have x, y, z properties")
        cols = [names.index(c) for c in "xyz"]
        # The declared count, checked against what the file can hold before anything is read (a
        # 150-byte header claiming 10^12 vertices took 68 s and 5.3 GB): a binary vertex takes
        # the sum of its property sizes, an ASCII one at least one character and a separator per
        # property.
        left = path.stat().st_size - f.tell()
        per_vertex = 2 * len(props) if fmt == "ascii" else sum(np.dtype(t).itemsize for _, t in props)
        if count < 0 or count * per_vertex > left:
            raise ValueError(
                f"the header declares {count} vertices, but the {left} bytes after it hold at most {left // per_vertex}"
            )
        if fmt == "ascii":
            rows = [f.readline().split() for _ in range(count)]
            if any(len(r) < len(props) for r in rows):
                raise ValueError(f"fewer than {count} complete vertex lines")
            return np.array([[float(r[c]) for c in cols] for r in rows])
        if fmt not in ("binary_little_endian", "binary_big_endian"):
            raise ValueError(f"unknown PLY format {fmt!r}")
        end = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(n, end + t) for n, t in props])
        data = np.frombuffer(f.read(dtype.itemsize * count), dtype=dtype, count=count)
        return np.stack([data[c].astype(float) for c in "xyz"], axis=1)


#: Voxels from a cloud's origin to the farthest point its OcTree keeps, per axis. Coal's OcTree
#: (octomap, 16-bit keys) keeps points within 2^15 voxels of the origin. Measured (coal 3.0.3):
#: at resolution 1e-5 m a point at 0.32768 m is kept and one at 0.3277 m is silently dropped, at
#: 0.01 m 327.6 m is kept and 327.7 m dropped, and a tree left empty crashes the distance query
#: (exit 139). One voxel of margin.
_OCTREE_KEYS = 2**15 - 1


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A point-cloud obstacle (e.g. from a depth camera), as a Coal OcTree of occupied voxels.

    Parameters
    ----------
    points : array_like, (K, 3)
        Points in the cloud's frame, metres.
    resolution : float, default 0.01
        Voxel edge (m) of the OcTree (``coal.makeOctree(points, resolution)``): every voxel
        holding a point is an occupied box; the obstacle is their union.
    center, rotation : optional
        Pose of the cloud's frame in the world (e.g. the camera's), identity by default.
    path : str, optional
        The file the points came from (see :meth:`from_file`), recorded in saved plans
        instead of the points.
    name : str, optional

    Notes
    -----
    Coal's OcTree distance is signed per voxel box: a link overlapping the edge of the cloud
    reads the negative overlap, but a link deep in the occupied voxels can read about 0. Any
    distance <= 0 is contact, and the scene counts it as such.
    """

    points: np.ndarray = field(repr=False)
    resolution: float = 0.01
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple | None = None
    path: str | None = None
    name: str | None = None

    def __post_init__(self):
        label = _label("PointCloud", self.name)
        P = as_array(self.points, f"{label} points", (None, 3))
        if len(P) == 0:
            raise LfdPsoError(f"{label} points are empty")
        P.setflags(write=False)
        object.__setattr__(self, "points", P)
        res = check_positive(self.resolution, f"{label} resolution", maximum=MAX_LENGTH)
        object.__setattr__(self, "resolution", res)
        reach = float(np.abs(P).max())
        if reach >= _OCTREE_KEYS * res:
            raise LfdPsoError(
                f"{label}: a point lies {reach:.6g} m from the cloud's origin, but an OcTree of resolution "
                f"{res:g} m reaches only {_OCTREE_KEYS * res:.6g} m ({_OCTREE_KEYS} voxels); "
                "use a coarser resolution or put the cloud's origin (center) nearer its points"
            )
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))
        if self.path is not None:
            object.__setattr__(self, "path", str(self.path))

    @classmethod
    def from_file(
        cls, path, resolution: float = 0.01, center=(0.0, 0.0, 0.0), rotation=None, name: str | None = None
    ) -> PointCloud:
        """Read the points of a ``.npy`` (K, 3) array or a ``.ply`` file (see :func:`read_points`)."""
        return cls(
            read_points(path, _label("PointCloud", name)), resolution, center, rotation, path=str(path), name=name
        )

    signed = False

    #: Distances beyond this (m) are reported as this value: Coal's OcTree distance costs ~0.5 ms per
    #: far link; within the cap (and in every safety-zone test) they are exact.
    distance_cap = 0.05

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """``coal.makeOctree(points, resolution)`` and the cloud's world placement."""
        return coal.makeOctree(np.ascontiguousarray(self.points), self.resolution), pin.SE3(
            _rot_array(self.rotation), np.array(self.center)
        )

    def world_points(self) -> np.ndarray:
        """The points in the world frame, (K, 3)."""
        return self.points @ _rot_array(self.rotation).T + np.array(self.center)
