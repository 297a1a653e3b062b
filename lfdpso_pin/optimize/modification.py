"""Modification parameterizations: a parameter vector per particle -> ``P_mod`` (eq. 7-8).

A trajectory is ``P = P_lfd + P_mod``: the LfD trajectory plus a modification that is zero at the
first and last waypoint. The swarm searches a parameter vector per particle that a parameterization
decodes into ``P_mod``:

* :class:`RawModification`: one free offset per interior waypoint and dimension, the paper's
  literal choice;
* :class:`RBFModification`: a few Gaussian radial basis functions over normalized time, times a
  window that vanishes at both ends (smoother, far fewer parameters: with the graded penalty,
  PSO reached 0.58-0.64 on the basis against 2.4-5.2 with raw waypoints, on a 50 x 3 toy path).

Each has ``decode`` (X -> P_mod), ``fit`` (P_mod -> the X whose decoding is closest) and the
``pullback`` (the transpose of ``decode``) for the chain rule of :meth:`fitness.Fitness.objective_and_grad`. The
names are importable from :mod:`lfdpso_pin.fitness` too.
"""

from __future__ import annotations

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError

__all__ = ["RawModification", "RBFModification", "trajectory"]


class _Modification:
    """Shared checks of the parameterizations: X (S, n_params) or (n_params,) -> P_mod."""

    n_waypoints: int
    dim: int
    n_params: int

    def _check_x(self, X) -> np.ndarray:
        try:
            X = np.asarray(X, dtype=float)
        except (TypeError, ValueError) as exc:
            raise LfdPsoError(f"X must be numeric, got {type(X).__name__}: {exc}") from None
        if X.ndim not in (1, 2) or X.shape[-1] != self.n_params:
            raise LfdPsoError(f"X must have shape (S, {self.n_params}) or ({self.n_params},), got {X.shape}")
        if not np.isfinite(X.sum()) and not np.all(np.isfinite(X)):
            raise LfdPsoError("X contains NaN or inf")
        return X

    def _check_pmod(self, P_mod) -> np.ndarray:
        P_mod = as_array(P_mod, "P_mod")
        if P_mod.ndim not in (2, 3) or P_mod.shape[-2:] != (self.n_waypoints, self.dim):
            raise LfdPsoError(
                f"P_mod must have shape (S, {self.n_waypoints}, {self.dim}) or "
                f"({self.n_waypoints}, {self.dim}), got {P_mod.shape}"
            )
        return P_mod

    def encode_zero(self) -> np.ndarray:
        """Parameters of the zero modification (P = P_lfd), shape (n_params,)."""
        return np.zeros(self.n_params)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_waypoints={self.n_waypoints}, dim={self.dim}, n_params={self.n_params})"


class RawModification(_Modification):
    """The paper's parameterization (eq. 8): a free offset per interior waypoint and dimension.

    ``X[s]`` holds ``P_mod[s, 1:N-1]`` row by row (waypoint-major), so
    ``n_params = (N - 2) * dim``; rows 0 and N-1 of ``P_mod`` are zero.

    Parameters
    ----------
    n_waypoints : int
        N >= 3.
    dim : int
        d >= 1.
    """

    def __init__(self, n_waypoints: int, dim: int):
        self.n_waypoints = check_positive(n_waypoints, "n_waypoints", integer=True, minimum=3)
        self.dim = check_positive(dim, "dim", integer=True, minimum=1)
        self.n_params = (self.n_waypoints - 2) * self.dim

    def decode(self, X) -> np.ndarray:
        """``X`` (S, n_params) -> ``P_mod`` (S, N, dim); a single (n_params,) gives (N, dim)."""
        X = self._check_x(X)
        lead = X.shape[:-1]
        P_mod = np.zeros(lead + (self.n_waypoints, self.dim))
        P_mod[..., 1:-1, :] = X.reshape(lead + (self.n_waypoints - 2, self.dim))
        return P_mod

    def pullback(self, G) -> np.ndarray:
        """Chain rule: a gradient ``G = df/dP_mod`` (S, N, dim) -> ``df/dX`` (S, n_params) (endpoint rows
        do not depend on X)."""
        G = np.asarray(G, dtype=float)
        return G[..., 1:-1, :].reshape(G.shape[:-2] + (self.n_params,))

    def fit(self, P_mod) -> np.ndarray:
        """Exact inverse of :meth:`decode`: ``P_mod`` (S, N, dim) or (N, dim) -> X; endpoint rows are ignored."""
        P_mod = self._check_pmod(P_mod)
        lead = P_mod.shape[:-2]
        return P_mod[..., 1:-1, :].reshape(lead + (self.n_params,)).copy()


class RBFModification(_Modification):
    """Smooth parameterization: K Gaussian RBFs over normalized time, windowed to vanish at the ends.

    ``P_mod[n, j] = sum_k B[n, k] W[k, j]`` with ``s_n = n / (N-1)``, centres ``c_k`` evenly
    spaced on [0, 1] and ``B[n, k] = exp(-(s_n - c_k)^2 / (2 width^2)) * sin(pi s_n)``.
    ``B`` is set exactly to zero at n = 0 and n = N-1 (``sin(pi)`` is 1.2e-16 in floating point),
    so the endpoints are fixed exactly as eq. (8) requires. ``X[s]`` holds ``W`` row by row
    (basis-major): ``n_params = n_basis * dim``. Each basis function peaks at <= 1, so ``X`` is
    on the scale of the displacement in metres (overlapping bumps add up to about 2.5x).

    Parameters
    ----------
    n_waypoints : int
        N >= 3.
    dim : int
        d >= 1.
    n_basis : int, default 10
        K, 1 <= K <= N - 2 (more would leave the least-squares fit underdetermined).
    width : float, optional
        Gaussian standard deviation in normalized time; default the centre spacing 1/(K-1)
        (0.5 for K = 1).
    """

    def __init__(self, n_waypoints: int, dim: int, n_basis: int = 10, width: float | None = None):
        self.n_waypoints = check_positive(n_waypoints, "n_waypoints", integer=True, minimum=3)
        self.dim = check_positive(dim, "dim", integer=True, minimum=1)
        self.n_basis = check_positive(n_basis, "n_basis", integer=True, minimum=1)
        if self.n_basis > self.n_waypoints - 2:
            raise LfdPsoError(f"n_basis ({self.n_basis}) must not exceed the {self.n_waypoints - 2} interior waypoints")
        K = self.n_basis
        self.centers = np.linspace(0.0, 1.0, K) if K > 1 else np.array([0.5])
        if width is None:
            width = 1.0 / (K - 1) if K > 1 else 0.5
        self.width = check_positive(width, "width")
        self.n_params = K * self.dim
        s = np.linspace(0.0, 1.0, self.n_waypoints)
        basis = np.exp(-0.5 * ((s[:, None] - self.centers[None, :]) / self.width) ** 2)
        basis *= np.sin(np.pi * s)[:, None]
        basis[0] = 0.0
        basis[-1] = 0.0
        if np.linalg.matrix_rank(basis[1:-1]) < K:
            raise LfdPsoError(
                f"the {K} RBFs of width {self.width} are linearly dependent on "
                f"{self.n_waypoints} waypoints; use fewer or narrower basis functions"
            )
        basis.setflags(write=False)
        self.basis = basis
        self._pinv = np.linalg.pinv(basis)

    def decode(self, X) -> np.ndarray:
        """``X`` (S, n_params) -> ``P_mod`` (S, N, dim) by one matmul; (n_params,) gives (N, dim)."""
        X = self._check_x(X)
        W = X.reshape(X.shape[:-1] + (self.n_basis, self.dim))
        return np.matmul(self.basis, W)

    def pullback(self, G) -> np.ndarray:
        """Chain rule: ``G = df/dP_mod`` (S, N, dim) -> ``df/dX = B^T G`` (S, n_params)."""
        G = np.asarray(G, dtype=float)
        return np.matmul(self.basis.T, G).reshape(G.shape[:-2] + (self.n_params,))

    def fit(self, P_mod) -> np.ndarray:
        """Least-squares parameters of a modification (to warm-start a swarm).

        Parameters
        ----------
        P_mod : array_like, shape (S, N, dim) or (N, dim)
            Endpoint rows are ignored (the basis is zero there).

        Returns
        -------
        ndarray, shape (S, n_params) or (n_params,)
            ``argmin_X ||decode(X) - P_mod||`` over the interior waypoints.
        """
        P_mod = self._check_pmod(P_mod)
        W = np.matmul(self._pinv[:, 1:-1], P_mod[..., 1:-1, :])
        return W.reshape(P_mod.shape[:-2] + (self.n_params,))


def trajectory(P_lfd, P_mod) -> np.ndarray:
    """Executed trajectory ``P = P_lfd + P_mod`` (eq. 7-8), broadcast over particles.

    Parameters
    ----------
    P_lfd : array_like, shape (N, d)
    P_mod : array_like, shape (S, N, d) or (N, d)
        Must be zero at n = 0 and n = N-1, so the endpoints stay those of ``P_lfd``.

    Returns
    -------
    ndarray, shape of ``P_mod``
    """
    P_lfd = as_array(P_lfd, "P_lfd", (None, None))
    P_mod = as_array(P_mod, "P_mod")
    if P_mod.ndim not in (2, 3) or P_mod.shape[-2:] != P_lfd.shape:
        raise LfdPsoError(
            f"P_mod must have shape (S, {P_lfd.shape[0]}, {P_lfd.shape[1]}) or {P_lfd.shape}, got {P_mod.shape}"
        )
    if np.any(P_mod[..., 0, :]) or np.any(P_mod[..., -1, :]):
        raise LfdPsoError("P_mod must be zero at the first and last waypoint (eq. 8)")
    return P_lfd + P_mod
