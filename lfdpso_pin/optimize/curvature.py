"""The curvature of a quadratic model of the fitness on one trajectory, in its banded layout.

A trajectory's coordinates are ``P[n, j]`` (N waypoints, d dimensions), flattened waypoint-major
(index ``n d + j``, as :class:`~lfdpso_pin.fitness.RawModification` lays out its parameters). Every
term's model couples little: a waypoint's own dimensions (minimum modification, an obstacle at a
waypoint), two neighbours (an obstacle at a segment midpoint) and the same dimension two waypoints
apart (the second difference of the acceleration, eq. 11-12). So the matrix is stored as its
blocks: ``diag[n]`` = (n, n), ``off[n]`` = (n, n+1), and the diagonal ``off2[n]`` of (n, n+2). Its
bandwidth is ``2 d``, and :meth:`Curvature.banded` hands it to a banded Cholesky solve
(``scipy.linalg.solveh_banded``: ~0.08 ms for 336 variables, against ~0.7 ms dense).

Private module: the Gauss-Newton polish (:mod:`lfdpso_pin.polish`) and the terms' models
(:meth:`lfdpso_pin.fitness.Term.quadratic_model`) use it.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["Curvature"]


@functools.lru_cache(maxsize=8)
def _upper(d: int) -> tuple[np.ndarray, np.ndarray]:
    """The (a, b), a <= b, of a d x d block."""
    return np.triu_indices(d)


@functools.lru_cache(maxsize=8)
def _band_positions(m: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat positions in the (2 d + 1, m d) upper banded storage of the (n, n) blocks' upper triangles
    and of the (n, n+1) blocks, in the order of ``diag[:, a, b]`` and ``off.ravel()``."""
    u, width = 2 * d, m * d
    a, b = _upper(d)
    diag_at = ((u + a - b) * width + np.arange(m)[:, None] * d + b).ravel()
    a, b = np.indices((d, d)).reshape(2, -1)
    off_at = ((u - d + a - b) * width + np.arange(1, m)[:, None] * d + b).ravel()
    for arr in (diag_at, off_at):
        arr.setflags(write=False)
    return diag_at, off_at


class Curvature:
    """A symmetric matrix on the coordinates of one (N, d) trajectory, block-banded (see the module notes).

    Parameters
    ----------
    n_waypoints, dim : int
        N and d.
    """

    def __init__(self, n_waypoints: int, dim: int):
        N, d = n_waypoints, dim
        self.n_waypoints, self.dim = N, d
        self.diag = np.zeros((N, d, d))
        self.off = np.zeros((max(N - 1, 0), d, d))
        self.off2 = np.zeros((max(N - 2, 0), d))
        #: Some (n, n+1) block has entries off its diagonal (obstacles at segment midpoints); else ``off``
        #: couples each dimension with itself only, and :meth:`project` handles it as ``off2``.
        self.off_full = False

    @staticmethod
    def _diagonals(blocks: np.ndarray) -> np.ndarray:
        """The diagonals of (n, d, d) blocks as a writable (n, d) view (fancy indexing copies, ~5x slower)."""
        d = blocks.shape[-1]
        return blocks.reshape(len(blocks), d * d)[:, :: d + 1]

    def add_diagonal(self, c) -> None:
        """Add ``diag(c)``, c of shape (N, d)."""
        self._diagonals(self.diag)[...] += c

    def add_second_difference(self, w) -> None:
        """Add ``D2^T diag(w) D2`` per dimension: D2 the second difference ``P[m] - 2 P[m+1] + P[m+2]``,
        w of shape (N-2, d)."""
        diag, off = self._diagonals(self.diag), self._diagonals(self.off)
        diag[:-2] += w
        diag[1:-1] += 4.0 * w
        diag[2:] += w
        off[:-1] -= 2.0 * w  # (m, m+1)
        off[1:] -= 2.0 * w  # (m+1, m+2)
        self.off2 += w

    def add_points(self, c, g, midpoints: bool) -> None:
        """Add ``sum c g g^T`` over the points a term checks (:func:`fitness._checked_points`).

        Parameters
        ----------
        c : ndarray, (n_points, O)
            Curvature of every (point, obstacle) pair.
        g : ndarray, (n_points, O, d)
            Gradient of every pair with respect to its point.
        midpoints : bool
            The points are the N-2 interior waypoints, then (if true) the N-1 segment midpoints, each
            ``(P[n] + P[n+1]) / 2``.
        """
        M = np.matmul((g * c[..., None]).transpose(0, 2, 1), g)  # a batched product: einsum is ~10x slower
        n = self.n_waypoints - 2
        self.diag[1:-1] += M[:n]
        if midpoints:
            quarter = 0.25 * M[n:]  # d(midpoint)/dP[n] = d/dP[n+1] = 1/2
            self.diag[:-1] += quarter
            self.diag[1:] += quarter
            self.off += quarter
            self.off_full = True

    def add(self, other: Curvature, weight: float) -> None:
        """``self += weight * other``."""
        self.diag += weight * other.diag
        self.off += weight * other.off
        self.off2 += weight * other.off2
        self.off_full |= other.off_full

    def matvec(self, x) -> np.ndarray:
        """The product with x of shape (N, d) (the model's change ``x^T H x / 2`` needs it)."""
        y = np.einsum("nab,nb->na", self.diag, x)
        y[:-1] += np.einsum("nab,nb->na", self.off, x[1:])
        y[1:] += np.einsum("nba,nb->na", self.off, x[:-1])
        y[:-2] += self.off2 * x[2:]
        y[2:] += self.off2 * x[:-2]
        return y

    def banded(self, first: int, last: int) -> np.ndarray:
        """Upper banded storage (``scipy.linalg.solveh_banded``, bandwidth u = 2 d) of the waypoints
        ``first..last-1``: ``ab[u + i - j, j] = H[i, j]`` for ``j - u <= i <= j``."""
        d, m = self.dim, last - first
        ab = np.zeros((2 * d + 1, m * d))
        diag_at, off_at = _band_positions(m, d)
        flat = ab.reshape(-1)
        flat[diag_at] = self.diag[first:last][:, _upper(d)[0], _upper(d)[1]].ravel()
        if m > 1:
            flat[off_at] = self.off[first : last - 1].ravel()
        if m > 2:
            ab[0, 2 * d :] = self.off2[first : last - 2].ravel()
        return ab

    @staticmethod
    def projector(basis) -> list[np.ndarray]:
        """What :meth:`project` needs of a basis B (N, K), computed once per basis: for the (n, n),
        (n, n+1) and (n, n+2) blocks, ``B[n, k] B[n + i, l]`` as a (K K, N - i) matrix."""
        B = np.asarray(basis, dtype=float)
        N, K = B.shape
        return [np.ascontiguousarray((B[: N - i, :, None] * B[i:, None, :]).reshape(N - i, K * K).T) for i in range(3)]

    def project(self, projector) -> np.ndarray:
        """``(B (x) I)^T H (B (x) I)`` for ``P = B W`` (B (N, K), W (K, d) flattened basis-major, as
        :class:`~lfdpso_pin.fitness.RBFModification` lays out its parameters): dense (K d, K d).
        ``projector`` is :meth:`projector` of B."""
        d = self.dim
        K = int(round(np.sqrt(projector[0].shape[0])))
        H = (projector[0] @ self.diag.reshape(-1, d * d)).reshape(K, K, d, d)
        # Blocks that couple each dimension with itself only take d columns instead of d^2 (the RBF phase
        # checks no midpoints, so all but the (n, n) blocks are such).
        F = projector[2] @ self.off2
        if self.off_full:
            E = (projector[1] @ self.off.reshape(-1, d * d)).reshape(K, K, d, d)
            H += E + E.transpose(1, 0, 3, 2)  # the upper blocks and their transposes
        else:
            F += projector[1] @ self._diagonals(self.off)
        F = F.reshape(K, K, d)
        i = np.arange(d)
        H[:, :, i, i] += F + F.transpose(1, 0, 2)
        return H.transpose(0, 2, 1, 3).reshape(K * d, K * d)
