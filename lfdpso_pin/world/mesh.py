"""Triangle-mesh obstacles read from a file (STL, OBJ, DAE, ... through Coal's loader).

A :class:`Mesh` is a surface (a table top, the boards of a shelf) or, with ``convex=True``, its convex
hull; a closed surface has an inside, tested by ray parity (:mod:`lfdpso_pin.world.inside`). Importable
from :mod:`lfdpso_pin.obstacles`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from .._base.io import native_stderr
from .._base.validation import MAX_LENGTH, as_array, as_flag, check_positive, check_vector
from ..errors import LfdPsoError
from .inside import RayParity
from .primitives import _label, _rot_array, _rotation

__all__ = ["Mesh"]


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


def _triangle_indices(geom) -> np.ndarray:
    """The triangles (T, 3) of a Coal BVH as vertex indices.

    Coal's Python bindings give the vertices in bulk but the triangles one at a time
    (``tri_indices(i)``): one call per triangle, its three indices streamed into one array
    (0.3 s for 327k triangles, against 1 s for a list of lists).
    """
    n = geom.num_tris
    flat = itertools.chain.from_iterable((t[0], t[1], t[2]) for t in map(geom.tri_indices, range(n)))
    return np.fromiter(flat, dtype=np.int64, count=3 * n).reshape(n, 3)


def _is_closed(V: np.ndarray, T: np.ndarray) -> bool:
    """Whether every edge is shared by exactly two triangles, vertices merged to 1e-9 of the mesh size.

    Sorting instead of ``np.unique(axis=0)`` (which compares rows as opaque bytes, ten times
    slower): coincident vertices by a lexicographic sort of their rounded coordinates, and the
    undirected edges by one integer key each.
    """
    if not len(T):
        return False
    size = float(np.ptp(V, axis=0).max()) or 1.0
    grid = np.round(V / (1e-9 * size)).astype(np.int64)
    order = np.lexsort(grid.T[::-1])
    new = np.ones(len(V), dtype=bool)
    new[1:] = np.any(np.diff(grid[order], axis=0) != 0, axis=1)
    ids = np.empty(len(V), dtype=np.int64)
    ids[order] = np.cumsum(new) - 1
    T = ids[T]
    a = T.reshape(-1)
    b = T[:, [1, 2, 0]].reshape(-1)
    key = np.sort(np.minimum(a, b) * len(V) + np.maximum(a, b))
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1], True])
    return bool(np.all(np.diff(starts) == 2))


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
        object.__setattr__(self, "_tris", (V, _triangle_indices(geom)))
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
            object.__setattr__(self, "_closed", _is_closed(*self._tris))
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
