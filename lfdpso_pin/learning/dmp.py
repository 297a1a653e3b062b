"""Discrete Dynamic Movement Primitives after Ude et al. (paper ref. [5]), one per joint.

Each joint ``j`` follows the transformation system

.. math::

    \\tau \\dot z = \\alpha_z(\\beta_z(g - y) - z) + f(x), \\qquad
    \\tau \\dot y = z, \\qquad \\tau \\dot x = -\\alpha_x x,

    f(x) = \\frac{\\sum_i w_i \\psi_i(x)}{\\sum_i \\psi_i(x)}\\, x, \\qquad
    \\psi_i(x) = \\exp(-h_i (x - c_i)^2),

whose parameters ``(w, tau, g)`` are what the generalization of Sec. 2.1 maps query points to
(:mod:`lfdpso_pin.generalization`).

Why the rollout is a matrix product
-----------------------------------
In the normalized time ``s = t / tau`` the system reads ``y' = z``,
``z' = alpha_z (beta_z (g - y) - z) + f(x(s))`` with ``x(s) = exp(-alpha_x s)``: it no longer
depends on ``tau``, and it is linear in ``(y0, g, w)``. Sampled on ``s = linspace(0, 1, n)`` the
rollout is therefore exactly

.. math::

    y(s_k) = g + (y_0 - g)\\, a(s_k) + \\sum_i M_{k i} w_i ,

with ``a(s) = [e^{A s}]_{00}`` the homogeneous response (computed exactly with the matrix
exponential) and ``M`` the response to each basis function, a convolution of the impulse
response ``[e^{A s}]_{01}`` with ``psi_i x / sum psi``. ``M`` is integrated once per sample count
``n`` with ``substeps`` Gauss-Legendre nodes per sample interval and cached. The integrand is
smooth, so the quadrature converges fast: on the min-jerk test demo the rollout differs from a
40-node reference by 3e-4, 2e-7, 2.5e-12 and 1e-15 rad with 1, 2, 4 and 6+ nodes (default 10;
a midpoint zero-order hold is the 1-node case). Every rollout after that is a
matrix product, for one query or a batch of them (~50 us for one 3-joint, 50-sample rollout, most
of it input validation). ``tau`` only stretches the time axis ``t = tau * s``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.linalg import expm

from .._base.blas import one_blas_thread, single_blas_thread
from .._base.memory import check_memory
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError

__all__ = ["DMP"]

#: Fewest samples a demonstration may have: second-order one-sided differences need 3.
MIN_SAMPLES = 3

#: Bounds of the DMP settings. Beyond them nothing is learned that matters, and the work or the
#: arithmetic breaks down: ``n_basis = 1e9`` asked for a 7.45 GiB array, ``substeps = 5000`` took
#: 25 s and 3.4 GB (6 nodes already integrate to 1e-15 rad), ``alpha_z = 1e300`` overflows the
#: matrix exponential. A gain of 1e4 makes the spring settle in 1e-3 of the motion.
MAX_BASIS = 1000
MAX_SUBSTEPS = 100
MAX_GAIN = 1e4


class DMP:
    """Ude's discrete DMP, one per joint, vectorized over joints and over a batch of parameter sets.

    Parameters
    ----------
    n_basis : int, default 20
        Number ``K`` of Gaussian basis functions ``psi_i`` (paper: ``N_dmp = 20``, Sec. 3.1).
    alpha_z, beta_z : float, default 4.0, 1.0
        Spring gains (paper: ``beta_z = 1``, ``alpha_z = 4 beta_z``, which makes the spring
        critically damped: ``alpha_z**2 == 4 alpha_z beta_z``).
    alpha_x : float, default 0.1
        Decay rate of the phase ``x`` (paper: 0.1, so ``x`` only falls from 1 to ``exp(-0.1)``
        over the movement; the centres are placed in time, so this does not starve the fit).
    substeps : int, default 10
        Gauss-Legendre nodes per sample interval used to integrate the forcing response once per
        sample count (see the module docstring); 4 already gives ~1e-12 rad.

    Attributes
    ----------
    centers_ : ndarray, shape (K,)
        ``c_i = exp(-alpha_x * i / (K - 1))``: evenly spaced in time over the movement.
    widths_ : ndarray, shape (K,)
        ``h_i = 1 / (c_{i+1} - c_i)**2`` (the last one repeats its neighbour): neighbouring
        Gaussians cross at ``exp(-1/4)``, enough overlap for a smooth forcing term. (Halving ``h``
        fits the min-jerk test demo 3x better, 1e-4 rad, but departs from this spacing rule.)
    weights_ : ndarray, shape (nq, K)
        Fitted ``w`` per joint (after :meth:`fit`).
    tau_ : float
        Fitted time constant, the demonstration's duration ``t[-1] - t[0]``.
    goal_, y0_ : ndarray, shape (nq,)
        Last and first sample of the demonstration.
    n_samples_ : int
        Number of samples of the demonstration (default ``n`` of :meth:`rollout`).
    """

    def __init__(self, n_basis=20, alpha_z=4.0, beta_z=1.0, alpha_x=0.1, substeps=10):
        self.n_basis = check_positive(n_basis, "n_basis", integer=True, minimum=1, maximum=MAX_BASIS)
        self.alpha_z = check_positive(alpha_z, "alpha_z", maximum=MAX_GAIN)
        self.beta_z = check_positive(beta_z, "beta_z", maximum=MAX_GAIN)
        self.alpha_x = check_positive(alpha_x, "alpha_x", maximum=MAX_GAIN)
        self.substeps = check_positive(substeps, "substeps", integer=True, minimum=1, maximum=MAX_SUBSTEPS)
        k = self.n_basis
        self.centers_ = np.exp(-self.alpha_x * np.arange(k) / max(k - 1, 1))
        if k > 1:
            h = 1.0 / np.diff(self.centers_) ** 2
            self.widths_ = np.append(h, h[-1])
        else:
            self.widths_ = np.ones(1)

    # ------------------------------------------------------------------ basis
    def phase(self, s) -> np.ndarray:
        """Canonical system ``tau xdot = -alpha_x x`` solved in normalized time: ``x = exp(-alpha_x s)``."""
        return np.exp(-self.alpha_x * np.asarray(s, dtype=float))

    def features(self, x) -> np.ndarray:
        """Normalized basis ``psi_i(x) x / sum_k psi_k(x)``, shape ``x.shape + (K,)``.

        ``f(x) = features(x) @ w``. The Gaussians are normalized in log space so that a phase far
        from every centre cannot produce 0/0.
        """
        x = np.asarray(x, dtype=float)[..., None]
        logpsi = -self.widths_ * (x - self.centers_) ** 2
        logpsi -= logpsi.max(axis=-1, keepdims=True)
        psi = np.exp(logpsi)
        return psi * x / psi.sum(axis=-1, keepdims=True)

    def forcing(self, s, weights) -> np.ndarray:
        """Forcing term ``f(x(s))`` for weights ``(..., nq, K)``; returns ``(..., len(s), nq)``."""
        phi = self.features(self.phase(s))
        return np.einsum("nk,...jk->...nj", phi, np.asarray(weights, dtype=float))

    # -------------------------------------------------------------------- fit
    def _check_demo(self, t, y, yd, ydd):
        t = as_array(t, "t", (None,))
        if t.shape[0] < MIN_SAMPLES:
            raise LfdPsoError(f"a demonstration needs at least {MIN_SAMPLES} samples, got {t.shape[0]}")
        if np.any(np.diff(t) <= 0):
            raise LfdPsoError("t must be strictly increasing")
        n = t.shape[0]
        y = as_array(y, "y", (n, None) if np.ndim(y) == 2 else (None, n, None))
        if y.shape[-1] == 0:
            raise LfdPsoError("y must have at least one joint column")
        out = [t, y]
        for name, d in (("yd", yd), ("ydd", ydd)):
            out.append(None if d is None else as_array(d, name, y.shape))
        return out

    def _forcing_target(self, t, y, yd, ydd):
        """``f_target = tau^2 ydd - alpha_z (beta_z (g - y) - tau yd)`` per sample (y: (..., N, nq))."""
        tau = t[-1] - t[0]
        if yd is None or ydd is None:
            yd_est, ydd_est = _derivatives(t, y)
            yd = yd_est if yd is None else yd
            ydd = ydd_est if ydd is None else ydd
        goal = y[..., -1:, :]
        f = tau**2 * ydd - self.alpha_z * (self.beta_z * (goal - y) - tau * yd)
        return tau, f

    @single_blas_thread
    def fit(self, t, y, yd=None, ydd=None) -> DMP:
        """Learn ``(w, tau, g)`` of one demonstration (one sample of the data set Z, eq. (1)).

        Parameters
        ----------
        t : array_like, shape (N,)
            Strictly increasing sample times; ``tau = t[-1] - t[0]``.
        y : array_like, shape (N, nq)
            Joint positions.
        yd, ydd : array_like, shape (N, nq), optional
            Velocities and accelerations, e.g. the analytic ones of a min-jerk demonstration.
            If omitted they are taken from a quintic interpolating spline of ``y``
            (``np.gradient`` below 6 samples), see :func:`_derivatives`.

        Returns
        -------
        DMP
            ``self``, with ``weights_``, ``tau_``, ``goal_``, ``y0_``, ``n_samples_`` set.

        Raises
        ------
        LfdPsoError
            Fewer than 3 samples, non-increasing ``t``, shape mismatch, NaN/inf.

        Notes
        -----
        The weights solve the linear least-squares problem ``features(x(s_n)) w = f_target(s_n)``
        with ``f_target = tau^2 ydd - alpha_z (beta_z (g - y) - tau yd)`` (the transformation
        system solved for ``f``), all joints at once.
        """
        y = as_array(y, "y", (None, None))
        yd, ydd = (None if d is None else as_array(d, name, y.shape)[None] for name, d in (("yd", yd), ("ydd", ydd)))
        params = self.fit_batch(t, y[None], yd, ydd)
        self.weights_ = params["weights"][0]
        self.tau_ = float(params["tau"][0])
        self.goal_ = params["goal"][0]
        self.y0_ = params["y0"][0]
        self.n_samples_ = int(np.shape(y)[0])
        return self

    @single_blas_thread
    def fit_batch(self, t, y, yd=None, ydd=None) -> dict:
        """Fit many demonstrations sampled at the same times, without changing ``self``.

        Parameters
        ----------
        t : array_like, shape (N,)
            Common sample times.
        y : array_like, shape (M, N, nq)
            ``M`` demonstrations. ``yd``, ``ydd`` as in :meth:`fit`, shape (M, N, nq).

        Returns
        -------
        dict
            ``weights`` (M, nq, K), ``tau`` (M,), ``goal`` (M, nq), ``y0`` (M, nq).
        """
        if np.ndim(y) != 3:
            raise LfdPsoError(f"y must have shape (M, N, nq), got {np.shape(y)}")
        t, y, yd, ydd = self._check_demo(t, y, yd, ydd)
        tau, f = self._forcing_target(t, y, yd, ydd)
        phi = self.features(self.phase((t - t[0]) / tau))  # (N, K)
        m, n, nq = y.shape
        # One least-squares solve for every demo and joint: they share the design matrix.
        rhs = f.transpose(1, 0, 2).reshape(n, m * nq)
        w, *_ = np.linalg.lstsq(phi, rhs, rcond=None)
        weights = w.reshape(self.n_basis, m, nq).transpose(1, 2, 0)
        return dict(weights=weights, tau=np.full(m, tau), goal=y[:, -1].copy(), y0=y[:, 0].copy())

    @single_blas_thread
    def fit_positions(self, t, y) -> dict:
        """Fit ``(w, tau, y0)`` of one recorded demonstration to its positions, without derivatives.

        Parameters
        ----------
        t : array_like, shape (N,)
            Strictly increasing sample times, any start, rate or spacing; ``tau = t[-1] - t[0]``.
        y : array_like, shape (N, nq)
            Joint positions, e.g. recorded with sensor noise.

        Returns
        -------
        dict
            ``weights`` (nq, K), ``tau`` float, ``goal`` (nq,) (the last sample), ``y0`` (nq,),
            ``residual`` (N, nq): rollout minus samples at the sample times.

        Notes
        -----
        The rollout is linear in ``(y0, g, w)`` (module docstring): at the normalized sample times
        ``s_n = (t_n - t_0) / tau`` it is ``y(s_n) = y0 a(s_n) + g (1 - a(s_n)) + M(s_n) w``. The
        weights and the start are the linear least-squares fit of that rollout to the samples, for
        all joints at once; ``g`` is the last sample (``1 - a`` is nearly a combination of the
        columns of ``M``, so ``g`` and ``w`` are not separately identifiable, and the weights
        absorb the noise of ``g``). The design is badly conditioned (1e5: weights in directions the
        rollout hardly sees carry the noise), which is harmless for the rollout and handled in the
        generalization (:meth:`lfdpso_pin.generalization.MPG._to_positions`). ``a`` and ``M`` are
        interpolated (cubic splines) from a 201-point grid (1e-9 off the exact response), so any sample times work.

        Why not Ude's forcing target: it needs accelerations. With 0.5 mrad noise on min-jerk demos
        of 1-2.5 s at 50-200 Hz, accelerations from a GCV smoothing spline, a least-squares quintic
        spline or a Savitzky-Golay filter left rollouts 4-40 mrad off the noise-free motion (max,
        7 joints); this fit left 1.5 mrad, and 1e-5 rad on noise-free demos (the forcing target
        with exact derivatives: 2e-4 rad).
        """
        t = as_array(t, "t", (None,))
        if t.shape[0] < MIN_SAMPLES or np.any(np.diff(t) <= 0):
            raise LfdPsoError(f"t must hold at least {MIN_SAMPLES} strictly increasing times")
        y = as_array(y, "y", (t.shape[0], None))
        tau = float(t[-1] - t[0])
        a_spline, m_spline = _response_splines(self.n_basis, self.alpha_z, self.beta_z, self.alpha_x, self.substeps)
        s = np.clip((t - t[0]) / tau, 0.0, 1.0)
        a, m = a_spline(s), m_spline(s)
        goal = y[-1].copy()
        design = np.column_stack([a, m])  # (N, 1 + K)
        with one_blas_thread():
            sol, *_ = np.linalg.lstsq(design, y - np.outer(1.0 - a, goal), rcond=None)
        fitted = design @ sol + np.outer(1.0 - a, goal)
        return dict(weights=sol[1:].T.copy(), tau=tau, goal=goal, y0=sol[0].copy(), residual=fitted - y)

    # ---------------------------------------------------------------- rollout
    def check_samples(self, n: int, what: str = "a DMP rollout") -> None:
        """Refuse, before any work, a sample count whose rollout integration cannot fit in memory.

        The responses of ``n`` samples are integrated once (module docstring) through a
        (n, n - 1, substeps) kernel: 6000 samples need about 8 GiB.
        """
        n = check_positive(n, "n", integer=True, minimum=2)
        check_memory(
            rollout_bytes(n, self.substeps),
            f"{what} of {n} samples",
            hint="use fewer samples (n_samples, fit --samples)",
        )

    def _response(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s`` (n,), ``a`` (n,) and ``M`` (n, K) of the module docstring, cached per setting."""
        return _response(self.n_basis, self.alpha_z, self.beta_z, self.alpha_x, self.substeps, n)

    @single_blas_thread
    def rollout(self, n=None, *, weights=None, tau=None, goal=None, y0=None):
        """Integrate the DMP on ``t = linspace(0, tau, n)``, for one parameter set or a batch.

        Parameters
        ----------
        n : int, optional
            Number of samples, at least 2; default the fitted demonstration's.
        weights : array_like, shape (nq, K) or (B, nq, K), optional
        tau : float or array_like (B,), optional
        goal : array_like, shape (nq,) or (B, nq), optional
        y0 : array_like, shape (nq,) or (B, nq), optional
            Default: the fitted values. Any argument with a leading batch axis makes the call a
            batch rollout; unbatched arguments are shared by every item.

        Returns
        -------
        t : ndarray, shape (n,) or (B, n)
        y : ndarray, shape (n, nq) or (B, n, nq)
            ``y[..., 0, :] == y0`` exactly.

        Raises
        ------
        LfdPsoError
            Missing parameters on an unfitted DMP, inconsistent shapes, NaN, ``tau <= 0``, ``n < 2``.
        """
        fitted = hasattr(self, "weights_")
        if not fitted and any(v is None for v in (weights, tau, goal, y0)):
            raise LfdPsoError("DMP is not fitted: call fit() or pass weights, tau, goal and y0")
        if n is None:
            n = self.n_samples_ if fitted else None
            if n is None:
                raise LfdPsoError("n is required when the DMP is not fitted")
        n = check_positive(n, "n", integer=True, minimum=2)
        k = self.n_basis
        w = as_array(self.weights_ if weights is None else weights, "weights")
        if w.ndim not in (2, 3) or w.shape[-1] != k:
            raise LfdPsoError(f"weights must have shape (nq, {k}) or (B, nq, {k}), got {w.shape}")
        nq = w.shape[-2]
        g = as_array(self.goal_ if goal is None else goal, "goal")
        start = as_array(self.y0_ if y0 is None else y0, "y0")
        tt = as_array(self.tau_ if tau is None else tau, "tau")
        for name, v in (("goal", g), ("y0", start)):
            if v.ndim not in (1, 2) or v.shape[-1] != nq:
                raise LfdPsoError(f"{name} must have shape ({nq},) or (B, {nq}), got {v.shape}")
        if tt.ndim > 1:
            raise LfdPsoError(f"tau must be a scalar or shape (B,), got {tt.shape}")
        if np.any(tt <= 0):
            raise LfdPsoError("tau must be > 0")
        sizes = {v.shape[0] for v, d in ((w, 3), (g, 2), (start, 2), (tt, 1)) if v.ndim == d}
        if len(sizes) > 1:
            raise LfdPsoError(f"inconsistent batch sizes {sorted(sizes)} in weights/tau/goal/y0")
        s, a, resp = self._response(n)
        if not sizes:
            y = np.outer(a, start) + np.outer(1.0 - a, g) + resp @ w.T
            return tt * s, y
        b = sizes.pop()
        w = np.broadcast_to(w, (b, nq, k))
        g = np.broadcast_to(g, (b, nq))
        start = np.broadcast_to(start, (b, nq))
        tt = np.broadcast_to(tt, (b,))
        # y0 a + g (1 - a) rather than g + (y0 - g) a: the first sample is then y0 bit for bit.
        a = a[None, :, None]
        y = a * start[:, None, :] + (1.0 - a) * g[:, None, :] + np.matmul(resp, w.transpose(0, 2, 1))
        return tt[:, None] * s[None, :], y

    # ------------------------------------------------------ parameter vectors
    def params_vector(self) -> np.ndarray:
        """Fitted parameters as one vector ``[w (nq*K, joint-major), tau, g (nq)]``, the output of G."""
        if not hasattr(self, "weights_"):
            raise LfdPsoError("DMP is not fitted")
        return np.concatenate([self.weights_.ravel(), [self.tau_], self.goal_])

    def split_params(self, vector, nq: int) -> dict:
        """Inverse of :meth:`params_vector`, also for a batch ``(..., nq*K + 1 + nq)``.

        Returns
        -------
        dict
            ``weights`` (..., nq, K), ``tau`` (...), ``goal`` (..., nq).
        """
        nq = check_positive(nq, "nq", integer=True)
        k = self.n_basis
        v = as_array(vector, "vector")
        if v.ndim < 1 or v.shape[-1] != nq * k + 1 + nq:
            raise LfdPsoError(f"vector must end with length {nq * k + 1 + nq}, got shape {v.shape}")
        lead = v.shape[:-1]
        return dict(weights=v[..., : nq * k].reshape(lead + (nq, k)), tau=v[..., nq * k], goal=v[..., nq * k + 1 :])


def _derivatives(t, y):
    """Velocity and acceleration of samples ``y`` (..., N, nq) taken at times ``t`` (N,).

    A quintic interpolating spline (scipy) when there are at least 6 samples: on smooth demos its
    accelerations are 3-4 orders of magnitude more accurate than ``np.gradient`` applied twice,
    whose error alone costs ~1.5e-3 rad of reproduction error on a 50-sample min-jerk demo
    (the spline: ~3e-4 rad, the same as exact derivatives). Fewer samples: ``np.gradient``.
    Both amplify measurement noise; pass filtered derivatives for noisy recordings.
    """
    if t.shape[0] >= 6:
        spline = make_interp_spline(t, y, k=5, axis=-2)
        return spline(t, 1), spline(t, 2)
    yd = np.gradient(y, t, axis=-2, edge_order=2)
    return yd, np.gradient(yd, t, axis=-2, edge_order=2)


#: Grid of the responses that :meth:`DMP.fit_positions` interpolates.
_SPLINE_GRID = 201


@lru_cache(maxsize=8)
def _response_splines(n_basis, alpha_z, beta_z, alpha_x, substeps):
    """Cubic interpolating splines of ``a(s)`` and ``M(s)`` over ``s`` in [0, 1] (fit at any sample times)."""
    s, a, resp = _response(n_basis, alpha_z, beta_z, alpha_x, substeps, _SPLINE_GRID)
    return make_interp_spline(s, a, k=3), make_interp_spline(s, resp, k=3, axis=0)


def rollout_bytes(n: int, substeps: int) -> int:
    """Peak bytes of :func:`_response` for ``n`` samples: three (n, n - 1, substeps) float arrays
    alive at once (the gathered impulse responses, the masked kernel, its weighted copy) and two
    (n, n - 1) index grids. tests/test_file_defects.py checks it against tracemalloc."""
    return 8 * n * (n - 1) * (3 * substeps + 2)


@lru_cache(maxsize=32)
def _response(n_basis, alpha_z, beta_z, alpha_x, substeps, n):
    """Sampled responses of the DMP to ``y0`` and to each basis function (see module docstring).

    Returns ``s`` (n,), ``a`` (n,) and ``M`` (n, K). Module-level and cached on the settings, so
    every DMP with the same settings shares one integration; the arrays are read-only for that
    reason.
    """
    dmp = DMP(n_basis, alpha_z, beta_z, alpha_x, substeps)
    dmp.check_samples(n)
    a_mat = np.array([[0.0, 1.0], [-alpha_z * beta_z, -alpha_z]])
    ds = 1.0 / (n - 1)
    s = np.linspace(0.0, 1.0, n)
    # Gauss-Legendre nodes on every interval [s_k, s_k + ds]. For sample m, interval k < m needs
    # the impulse response at lag (m - k - 1) ds + (ds - offset): Toeplitz in m - k, and
    # e^{A(p ds + r)} = E^p e^{A r} with E = e^{A ds}, so Q + 1 small exponentials suffice
    # (scipy's expm costs 25 us to 8 ms per 2x2 call depending on BLAS threading contention).
    nodes, qw = np.polynomial.legendre.leggauss(substeps)
    offset = 0.5 * ds * (nodes + 1.0)
    qw = 0.5 * ds * qw
    with one_blas_thread():
        exps = expm(np.concatenate([[ds], ds - offset])[:, None, None] * a_mat)
    step, partial = exps[0], exps[1:]
    powers = np.empty((n, 2, 2))
    powers[0] = np.eye(2)
    for p in range(1, n):
        powers[p] = powers[p - 1] @ step
    a = powers[:, 0, 0].copy()  # response to y0 = 1, z0 = 0, g = 0
    impulse = np.einsum("pij,qjk->pqik", powers[: n - 1], partial)[..., 0, 1]  # (n-1, Q)
    phi = dmp.features(dmp.phase(s[:-1, None] + offset[None, :]))  # (n-1, Q, K)
    mm, kk = np.meshgrid(np.arange(n), np.arange(n - 1), indexing="ij")
    kernel = np.where((kk < mm)[..., None], impulse[np.clip(mm - kk - 1, 0, None)], 0.0)
    resp = (kernel * qw).reshape(n, -1) @ phi.reshape(-1, n_basis)
    for arr in (s, a, resp):
        arr.flags.writeable = False
    return s, a, resp
