"""Obstacles: small frozen dataclasses that become Coal geometries.

:class:`Sphere`, :class:`Box` (half extents), :class:`Capsule`, :class:`Cylinder`, :class:`Cone`, :class:`Mesh` (a
triangle mesh or its convex hull, read by Coal's loader) and :class:`PointCloud` (a Coal OcTree). Each is
immutable and validated on construction; ``to_coal()`` gives the Coal geometry and its
placement, and :func:`obstacle_to_dict` the JSON scene-file entry. :mod:`lfdpso_pin.collision`
pairs them with a robot's links.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from .._base.io import native_stderr, read_npy
from .._base.validation import MAX_LENGTH, as_array, as_flag, check_positive, check_vector
from ..errors import LfdPsoError
from .inside import RayParity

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


# ---------------------------------------------------------------------------- obstacles
def _label(kind: str, name: str | None) -> str:
    return f"{kind} {name!r}" if name else kind


def _rotation(value, what: str) -> tuple[tuple[float, ...], ...] | None:
    if value is None:
        return None
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{what} must be a 3x3 rotation matrix, got {type(value).__name__}") from None
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise LfdPsoError(f"{what} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    # (max abs instead of np.allclose: this runs for every object of a scene file, ~10x cheaper)
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise LfdPsoError(f"{what} is not a rotation matrix (R^T R != I or det < 0)")
    return tuple(tuple(float(v) for v in row) for row in R)


def _rot_array(R) -> np.ndarray:
    return np.eye(3) if R is None else np.array(R, dtype=float)


@dataclass(frozen=True)
class Sphere:
    """A sphere obstacle.

    Parameters
    ----------
    center : array_like, (3,)
        Centre in the world frame, metres.
    radius : float
        Radius > 0, metres.
    name : str, optional
        Label used in error messages and as the name of the GeometryObject.

    Raises
    ------
    LfdPsoError
        If the radius is not finite and positive or the centre is not 3 finite numbers.
    """

    center: tuple[float, float, float]
    radius: float
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Sphere", self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Coal geometry and its world placement."""
        return coal.Sphere(self.radius), pin.SE3(np.eye(3), np.array(self.center))

    def as_row(self) -> np.ndarray:
        """``[x, y, z, radius]``, the (O, 4) layout of plans and :class:`~lfdpso_pin.fitness.SphereObstacles`."""
        return np.array([*self.center, self.radius])


@dataclass(frozen=True)
class Box:
    """A box obstacle, axis-aligned unless a rotation is given.

    **Half** side lengths, unlike ``coal.Box``, which takes full side lengths: ``Box(c, [0.1, 0.1, 0.1])``
    is a 20 cm cube. :meth:`from_size` takes full side lengths, as Coal does.

    Parameters
    ----------
    center : array_like, (3,)
        Centre in the world frame, metres.
    half_extents : array_like, (3,)
        HALF side lengths along the box's own x, y, z axes, each > 0, metres.
    rotation : array_like, (3, 3), optional
        Orientation of the box axes in the world frame (columns = box axes); identity by default.
    name : str, optional
    """

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rotation: tuple | None = None
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Box", self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        he = check_vector(self.half_extents, f"{label} half_extents")
        for axis, h in zip("xyz", he):
            check_positive(h, f"{label} half_extents[{axis}]", maximum=MAX_LENGTH)
        object.__setattr__(self, "half_extents", he)
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))

    @classmethod
    def from_size(cls, center, size, rotation=None, name: str | None = None) -> Box:
        """A box of FULL side lengths ``size`` (x, y, z), metres, as ``coal.Box`` takes them."""
        return cls(center, 0.5 * np.asarray(check_vector(size, _label("Box", name) + " size")), rotation, name)

    @property
    def size(self) -> tuple[float, float, float]:
        """Full side lengths (x, y, z), metres: twice :attr:`half_extents`."""
        return tuple(2.0 * h for h in self.half_extents)

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Coal geometry (``coal.Box`` takes full side lengths) and its world placement."""
        sides = 2.0 * np.array(self.half_extents)
        return coal.Box(*sides), pin.SE3(_rot_array(self.rotation), np.array(self.center))


@dataclass(frozen=True)
class Capsule:
    """A capsule obstacle: all points within ``radius`` of the segment ``a``-``b``.

    Parameters
    ----------
    a, b : array_like, (3,)
        End points of the axis segment, metres (``a == b`` gives a sphere).
    radius : float
        Radius > 0.
    name : str, optional

    See Also
    --------
    Capsule.from_axis : the (centre, radius, length, rotation) form, Coal's own.
    """

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Capsule", self.name)
        object.__setattr__(self, "a", check_vector(self.a, f"{label} a"))
        object.__setattr__(self, "b", check_vector(self.b, f"{label} b"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))

    @classmethod
    def from_axis(cls, center, radius: float, length: float, rotation=None, name: str | None = None) -> Capsule:
        """Capsule centred at ``center`` whose segment of ``length`` runs along the z column of ``rotation``."""
        label = _label("Capsule", name)
        c = np.array(check_vector(center, f"{label} center"))
        length = check_positive(length, f"{label} length", minimum=0.0, maximum=MAX_LENGTH)
        axis = _rot_array(_rotation(rotation, f"{label} rotation"))[:, 2]
        return cls(c - 0.5 * length * axis, c + 0.5 * length * axis, radius, name=name)

    @property
    def length(self) -> float:
        """Length of the axis segment (cylinder part)."""
        return float(np.linalg.norm(np.subtract(self.b, self.a)))

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """``coal.Capsule(radius, length)`` (axis = local z, centred) and its world placement."""
        a, b = np.array(self.a), np.array(self.b)
        u = b - a
        L = float(np.linalg.norm(u))
        if L > 0.0:
            # Any rotation taking z to u will do; the capsule is symmetric about its axis.
            R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), u / L).matrix()
        else:
            R = np.eye(3)
        return coal.Capsule(self.radius, L), pin.SE3(R, 0.5 * (a + b))


@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder obstacle: ``coal.Cylinder(radius, length)``, its axis the local z, centred.

    Flat ends, unlike :class:`Capsule` (a capsule of the same radius and length holds it, and more:
    a can modelled as a capsule reaches ``radius`` past each end).

    Parameters
    ----------
    center : array_like, (3,)
        Centre (the middle of the axis) in the world frame, metres.
    radius : float
        Radius > 0, metres.
    length : float
        Full length of the axis > 0, metres (MoveIt's cylinder ``height``).
    rotation : array_like, (3, 3), optional
        Orientation in the world; its z column is the axis. Identity (axis = world z) by default.
    name : str, optional

    Notes
    -----
    Distances are Coal's, signed. Measured with Coal 3: for a sphere whose centre is inside,
    Coal's sphere-cylinder test reads the radial depth, even where an end is nearer (a sphere at
    the end face reads as deep as at the middle); still negative, so contact all the same.
    """

    center: tuple[float, float, float]
    radius: float
    length: float
    rotation: tuple | None = None
    name: str | None = field(default=None, compare=False)

    _coal = coal.Cylinder

    def __post_init__(self):
        label = _label(type(self).__name__, self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))
        object.__setattr__(self, "length", check_positive(self.length, f"{label} length", maximum=MAX_LENGTH))
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))

    @property
    def axis(self) -> np.ndarray:
        """Unit direction of the axis in the world (the z column of :attr:`rotation`)."""
        return _rot_array(self.rotation)[:, 2].copy()

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """``coal.Cylinder(radius, length)`` (``coal.Cone`` for a cone) and its world placement."""
        return type(self)._coal(self.radius, self.length), pin.SE3(_rot_array(self.rotation), np.array(self.center))


@dataclass(frozen=True)
class Cone(Cylinder):
    """A solid cone obstacle: ``coal.Cone(radius, length)``, centred on its axis (the local z), its
    base (of ``radius``) at ``-length / 2`` and its tip at ``+length / 2``, as MoveIt's cone.

    The parameters are :class:`Cylinder`'s (``isinstance(cone, Cylinder)`` is true: same fields,
    another Coal shape).
    """

    _coal = coal.Cone


def _load_mesh(path, scale, what: str):
    """Coal's mesh loader (assimp: STL, OBJ, DAE, ...), with a one-line error naming the file.

    The vertices, as scaled, must be finite and within :data:`MAX_LENGTH` of the mesh frame: a
    NaN vertex would shift every distance, and a scale of 1e300 overflows Coal's bounding volumes.
    """
    path = Path(path)
    if not path.is_file():
        raise LfdPsoError(f"{what}: mesh file not found: {path}")
    try:
        # Eigen's warnings for a mesh scaled by 1e300: quiet, replayed below once the vertices are known good.
        with native_stderr(replay=False) as printed:
            geom = coal.MeshLoader().load(str(path), np.asarray(scale, dtype=float))
    except (ValueError, RuntimeError) as exc:
        detail = next((ln.strip() for ln in str(exc).splitlines()[4:] if ln.strip()), "")
        raise LfdPsoError(f"{what}: cannot read mesh {path}" + (f": {detail}" if detail else "")) from None
    if geom.num_tris == 0:
        raise LfdPsoError(f"{what}: mesh {path} has no triangles")
    V = np.asarray(geom.vertices(), dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(V)):
        row = int(np.argwhere(~np.isfinite(V))[0, 0])
        raise LfdPsoError(f"{what}: mesh {path} has a NaN or infinite vertex (vertex {row}: {V[row].tolist()})")
    if np.abs(V).max() > MAX_LENGTH:
        raise LfdPsoError(
            f"{what}: mesh {path}, scaled by {list(scale)}, reaches {np.abs(V).max():.3g} m from its frame "
            f"(at most {MAX_LENGTH:g} m); check the scale"
        )
    printed.replay()
    return geom, V


@dataclass(frozen=True)
class Mesh:
    """A triangle-mesh obstacle read from a file (STL, OBJ, DAE, ... through Coal's loader).

    Parameters
    ----------
    path : str or Path
        The mesh file; read (and checked) when the obstacle is made.
    scale : float or array_like (3,), default 1
        Scale applied to the file's vertices (e.g. 0.001 for a CAD file in mm).
    center : array_like (3,), default origin
        Position of the mesh frame in the world, metres.
    rotation : array_like (3, 3), optional
        Orientation of the mesh frame in the world; identity by default.
    convex : bool, default False
        ``True`` replaces the mesh by its convex hull: a solid, with signed distances everywhere
        (inside included). ``False`` keeps the exact triangles: a surface (a table top, the
        boards of a shelf, a non-convex object).
    name : str, optional

    Notes
    -----
    Coal's distance to a triangle mesh (BVH) is signed only where a link crosses the surface
    (negative, the depth past the crossed triangle). A link *entirely* inside a closed mesh
    touches no triangle and Coal reads it as clear, at its distance to the surface (measured: a
    sphere at the centre of a 20 cm box mesh reads +5 cm). So for a closed surface
    (:attr:`closed`) the scene signs such a distance by a point-in-mesh test (:meth:`contains`,
    on the link's witness point, or its origin when it is beyond the distance cap): a link
    wholly inside reads minus its distance to the surface, a penetration that grows towards
    the middle (smaller than the true depth, which would be the distance to push the whole
    link out). An open surface (a single board face, a terrain) has no inside. ``convex=True``
    gives the true signed distance of the hull.
    """

    path: str
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple | None = None
    convex: bool = False
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Mesh", self.name)
        sc = np.asarray(self.scale, dtype=float) if not isinstance(self.scale, str) else None
        if sc is None or sc.ndim > 1 or sc.size not in (1, 3):
            raise LfdPsoError(f"{label} scale must be a number or 3 numbers, got {self.scale!r}")
        sc = check_vector(np.broadcast_to(sc, (3,)), f"{label} scale", bound=None)
        for axis, v in zip("xyz", sc):
            check_positive(v, f"{label} scale[{axis}]")
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "scale", sc)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))
        object.__setattr__(self, "convex", as_flag(self.convex, f"{label} convex"))
        geom, V = _load_mesh(self.path, sc, label)
        T = np.array([[geom.tri_indices(i)[k] for k in range(3)] for i in range(geom.num_tris)], dtype=np.int64)
        object.__setattr__(self, "_tris", (V, T))
        if self.convex:
            geom.buildConvexHull(True, "Qt")
            geom = geom.convex
        object.__setattr__(self, "_geometry", geom)

    @property
    def signed(self) -> bool:
        """Whether Coal's distances to it are signed everywhere (convex hull) or only across the surface."""
        return self.convex

    @property
    def distance_cap(self) -> float | None:
        """Triangle meshes: distances beyond 5 cm are reported as 5 cm (exact below it; see PointCloud)."""
        return None if self.convex else 0.05

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """The Coal geometry (a BVH mesh, or its convex hull) and its world placement."""
        return self._geometry.clone(), pin.SE3(_rot_array(self.rotation), np.array(self.center))

    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame vertices (V, 3) and triangles (T, 3) of the mesh as loaded (scaled), for drawing."""
        V, T = self._tris
        return V @ _rot_array(self.rotation).T + np.array(self.center), T.copy()

    @property
    def closed(self) -> bool:
        """Whether the surface is closed (every edge shared by exactly two triangles, after merging
        vertices that coincide to 1e-9 of the mesh size): then it has an inside (:meth:`contains`)."""
        if not hasattr(self, "_closed"):
            V, T = self._tris
            size = float(np.ptp(V, axis=0).max()) or 1.0
            _, ids = np.unique(np.round(V / (1e-9 * size)), axis=0, return_inverse=True)
            T = ids.reshape(-1)[T]
            E = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
            _, counts = np.unique(E, axis=0, return_counts=True)
            object.__setattr__(self, "_closed", bool(len(T)) and bool(np.all(counts == 2)))
        return self._closed

    def contains(self, points) -> np.ndarray:
        """Whether world points (K, 3) lie inside the closed surface: parity of a ray's crossings.

        The ray has a fixed oblique direction, so that it misses edges and vertices of meshes laid
        out on axis-aligned grids; each point is tested only against the triangles whose shadow
        along that direction covers it (a grid built on the first call, see
        :mod:`lfdpso_pin.world.inside`), so a call costs about the same for 12 or 200k triangles.
        Meaningless for an open surface (:attr:`closed` False).
        """
        P = as_array(points, "points", (None, 3))
        if not hasattr(self, "_ray_parity"):
            object.__setattr__(self, "_ray_parity", RayParity(*self._tris))
        local = (P - np.array(self.center)) @ _rot_array(self.rotation)  # R^T (p - c), row-wise
        return self._ray_parity(local)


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
