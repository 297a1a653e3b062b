"""Point-in-closed-mesh test: the parity of a ray's crossings, with a grid so that a point meets
only the triangles its ray can cross.

Private module (the public face is :meth:`lfdpso_pin.obstacles.Mesh.contains`). Coal has no ray
query, and its BVH distance does not tell inside from outside.

Every ray has the same fixed oblique direction ``d``. Seen along ``d``, a ray is a single point
of the plane perpendicular to ``d``, and a triangle can only be crossed by the rays whose point
lies in the triangle's shadow on that plane. So the shadows' bounding boxes are binned once on a
2-D grid over that plane, and a point is tested (Moeller-Trumbore) against the triangles binned
in its cell only. The brute-force test, every point against every triangle, cost 339 s per plan
on a 179k-triangle mesh; the answer is the same, since a skipped triangle cannot be crossed.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RayParity"]

#: The ray direction: oblique, so that it misses the edges and vertices of meshes laid out on
#: axis-aligned grids.
_DIRECTION = np.array([0.9284, 0.3103, 0.2047])
#: Point-triangle pairs tested at once (each pair holds ~15 floats of temporaries).
_PAIRS_PER_CHUNK = 1 << 20


class RayParity:
    """Inside test for the closed triangle mesh ``V`` (n, 3), ``T`` (m, 3), in the mesh's frame."""

    def __init__(self, V: np.ndarray, T: np.ndarray):
        d = _DIRECTION
        u = np.cross(d, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        w = np.cross(d / np.linalg.norm(d), u)
        self._plane = np.stack([u, w], axis=1)  # (3, 2): coordinates on the plane perpendicular to d
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        self._a, self._e1, self._e2 = a, b - a, c - a
        self._h = np.cross(d, self._e2)
        det = np.einsum("ij,ij->i", self._e1, self._h)
        ok = np.abs(det) > 1e-15  # triangles parallel to the ray are never crossed
        self._inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        shadow = np.stack([a, b, c], axis=1) @ self._plane  # (m, 3, 2)
        lo, hi = shadow.min(axis=1), shadow.max(axis=1)
        pad = 1e-9 * max(float(np.ptp(V, axis=0).max()), 1e-300)  # rounding at a shadow's edge
        lo, hi = lo - pad, hi + pad
        self._origin = lo.min(axis=0)
        span = np.maximum(hi.max(axis=0) - self._origin, 1e-300)
        # About one triangle per cell; halved while big triangles would fill too many cells.
        n = max(1, min(2048, int(np.sqrt(len(T)))))
        while True:
            cell = span / n
            i0 = np.floor((lo - self._origin) / cell).astype(np.int64).clip(0, n - 1)
            i1 = np.floor((hi - self._origin) / cell).astype(np.int64).clip(0, n - 1)
            counts = (i1[:, 0] - i0[:, 0] + 1) * (i1[:, 1] - i0[:, 1] + 1)
            if n == 1 or counts.sum() <= 16 * len(T) + 1024:
                break
            n //= 2
        self._n, self._cell = n, cell
        counts = counts[ok]
        tri = np.repeat(np.flatnonzero(ok), counts)  # one entry per (triangle, cell it covers)
        k = np.arange(len(tri)) - np.repeat(np.cumsum(counts) - counts, counts)  # rank within its box
        width = np.repeat(i1[ok, 0] - i0[ok, 0] + 1, counts)
        cells = (i0[tri, 0] + k % width) * n + (i0[tri, 1] + k // width)
        order = np.argsort(cells, kind="stable")
        self._tris = tri[order]
        self._start = np.searchsorted(cells[order], np.arange(n * n + 1))

    def __call__(self, P: np.ndarray) -> np.ndarray:
        """Whether each point of ``P`` (K, 3), in the mesh's frame, is inside (odd crossings)."""
        K = len(P)
        uv = P @ self._plane
        idx = np.floor((uv - self._origin) / self._cell)
        on_grid = np.all((idx >= 0) & (idx < self._n), axis=1)  # off the grid, the ray crosses nothing
        idx = np.where(on_grid[:, None], idx, 0).astype(np.int64)
        cell = idx[:, 0] * self._n + idx[:, 1]
        start = self._start[cell]
        count = np.where(on_grid, self._start[cell + 1] - start, 0)
        crossings = np.zeros(K, dtype=np.int64)
        ends = np.cumsum(count)
        lo = 0
        while lo < K:  # chunks of points with a bounded number of pairs
            hi = max(lo + 1, int(np.searchsorted(ends, (ends[lo - 1] if lo else 0) + _PAIRS_PER_CHUNK, "right")))
            hi = min(hi, K)
            crossings[lo:hi] = self._crossings(P[lo:hi], start[lo:hi], count[lo:hi])
            lo = hi
        return crossings % 2 == 1

    def _crossings(self, P, start, count) -> np.ndarray:
        """Crossings of the ray from each point with the triangles of its cell (Moeller-Trumbore)."""
        point = np.repeat(np.arange(len(P)), count)
        if point.size == 0:
            return np.zeros(len(P), dtype=np.int64)
        first = np.cumsum(count) - count
        slot = np.arange(point.size) - np.repeat(first, count) + np.repeat(start, count)
        t = self._tris[slot]
        s_ = P[point] - self._a[t]
        inv = self._inv[t]
        u = np.einsum("ij,ij->i", s_, self._h[t]) * inv
        qv = np.cross(s_, self._e1[t])
        v = (qv @ _DIRECTION) * inv
        dist = np.einsum("ij,ij->i", qv, self._e2[t]) * inv
        hit = (inv != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (dist > 0)
        return np.bincount(point[hit], minlength=len(P))
