"""How the generalizers regress G(Z): the output groups, their scaling, the GPRs, and RTG's LWR.

:class:`~lfdpso_pin.generalization.MPG` and ``RTG`` own the data and call these functions on it.

Design decisions, measured on the paper's 3 x 5 x 5 goal grid (75 min-jerk demos, 50 samples),
joint-space errors at 332 held-out goals (grid-cell centres and uniform random points in the box):

* **One GPR for all outputs** (shared kernel hyperparameters, ``normalize_y`` scales each output
  column separately). For min-jerk demos with a common start and duration the weights of joint
  ``j`` are exactly ``(g_j - y0_j)`` times a fixed vector, and a GPR prediction is linear in the
  training outputs: with one kernel, the predicted ``w`` stays consistent with the predicted
  ``g``, so the rollout ends at the predicted goal. Separate GPRs for ``w`` and ``g`` found the
  same hyperparameters (same errors); one GPR per goal joint was 10-20 % worse.
* **Rational-quadratic kernel by default** (``kernel="rq"``): ``C * RQ + White`` on standardized
  inputs. Max joint error of the final sample (and max end-effector error), held-out goals:

  ==================  =====================  =====================  =====================
  map                 ``rq``                 ``matern`` (ARD)       ``rbf`` (ARD)
  ==================  =====================  =====================  =====================
  yaw + 2-link IK     1.3e-3 rad, 0.14 mm    2.5e-3 rad, 0.28 mm    6.1e-3 rad, 0.40 mm
  paper arm (URDF)    6.7e-3 rad, 0.34 mm    1.3e-2 rad, 0.61 mm    2.9e-2 rad, 1.19 mm
  ==================  =====================  =====================  =====================

  The rational quadratic is a scale mixture of RBFs: it copes with goal-to-joint maps that bend
  more near the reach limit than one length scale allows.
* **Constant outputs are not regressed**: ``tau`` (all demos share ``t``) and the common start
  ``y0`` are returned as their exact value, bit for bit. (Leaving these zero-variance columns in
  the shared GPR moved the goal error by < 1 %: it is about exactness, not accuracy.)
* The start ``y0`` is an output like the others, so demos with different starts also work; in
  the paper's setting it is constant and returned exactly.

Recorded demonstrations (each with its own duration, rate and sensor noise) take a different
path where the measurements above do not hold: their DMPs are fitted to positions
(:meth:`lfdpso_pin.dmp.DMP.fit_positions`), ``tau`` and ``y0`` get GPRs of their own, the
weights and goals are scaled jointly, and the kernel is chosen on the positions the weights
produce (:meth:`MPG._groups`). Predictions have ``n_samples`` samples (default 50) over the
predicted ``tau``. On 40 noisy recordings of a Panda or an xArm 7 (0.5 mrad, 1-2.5 s, 50-200 Hz,
goals in a 30 cm cube) the leave-one-out goal error was about 1 mm (median), see
``benchmarks/bench_demos.py``.

Private module: the estimators :class:`~lfdpso_pin.generalization.MPG` and ``RTG`` are the public face.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor

from .._base.blas import one_blas_thread
from .._base.validation import as_array
from ..errors import ExtrapolationWarning, LfdPsoError
from .dataset import lbfgs, make_kernel
from .dmp import _response_splines

__all__ = ["check_queries", "fit_gpr", "lwr", "output_groups", "pooled_scaling", "split_outputs", "to_positions"]


def output_groups(n_joints: int, n_basis: int, n_columns: int, common_time: bool, constant) -> dict[str, np.ndarray]:
    """Output columns of each GPR, constant columns left out.

    Demonstrations on one common time base: one GPR (``shape``) for all of them. Recordings
    (each its own time base): ``shape`` (w and g), and GPRs of their own for ``tau`` and
    ``y0``: there the start varies by sensor noise only, and the duration follows a law of
    its own. On 40 Panda recordings (0.5 mrad noise, 1.4-2.4 s, 50-200 Hz) the leave-one-out
    goal error was 119 mm (median) with one GPR over scikit-learn-normalized columns, and
    0.87 mm with these groups, the pooled scaling (:func:`pooled_scaling`) and the
    hyperparameters chosen on positions (:func:`to_positions`).
    """
    nw = n_joints * n_basis
    ncol = n_columns
    if common_time:  # one common time base: one GPR for every column, as measured above
        groups = {"shape": np.arange(ncol)}
    else:
        groups = {
            "shape": np.r_[0:nw, nw + 1 : nw + 1 + n_joints],
            "tau": np.array([nw]),
            "y0": np.arange(nw + 1 + n_joints, ncol),
        }
    groups = {name: cols[~constant[cols]] for name, cols in groups.items()}
    return {name: cols for name, cols in groups.items() if cols.size}


def to_positions(dmp, n_joints: int, cols, ys, inverse=False):
    """Weights of each joint -> the positions they add to the rollout at K phases (or back).

    The forcing response ``M`` (module :mod:`lfdpso_pin.dmp`) is an invertible K x K map
    from the weights to the rollout at ``s = 1/K, 2/K, ..., 1``, but badly conditioned
    (1e5): weights fitted to noisy positions carry large noise in directions the rollout hardly
    sees. A GPR prediction is the same linear combination of the training outputs for every
    column, so regressing ``w`` or ``M w`` gives the same prediction for the same kernel; the
    hyperparameters, though, are chosen from the marginal likelihood of the positions, where
    the sensor noise is as small as it is.
    """
    k = dmp.n_basis
    _, m_spline = _response_splines(dmp.n_basis, dmp.alpha_z, dmp.beta_z, dmp.alpha_x, dmp.substeps)
    r = m_spline(np.arange(1, k + 1) / k)  # (K phases, K weights)
    out = np.array(ys, dtype=float, copy=True)
    for j in range(n_joints):
        where = np.flatnonzero((cols >= j * k) & (cols < (j + 1) * k))
        if where.size != k:  # some weights of this joint are constant: leave them as they are
            continue
        block = ys[:, where]
        out[:, where] = np.linalg.solve(r, block.T).T if inverse else block @ r.T
    return out


def pooled_scaling(n_weights: int, cols, ys):
    """Centre every column; scale all weight columns (as positions) by one number, all goals by another.

    For recorded demonstrations (each its own time base). scikit-learn's ``normalize_y``
    gives every column unit variance, so a joint that barely moves (the Panda's last joint
    under position IK) has weight columns of pure noise at the same weight in the marginal
    likelihood as the moving joints: the shared length scale fell to 0.16 (standardized
    queries) and the leave-one-out goal error of 40 Panda recordings was 14 mm even without
    noise. Pooled scales keep the columns in proportion: a column of noise stays small.
    """
    nw = n_weights
    shift = ys.mean(axis=0)
    scale = np.empty(len(cols))
    for part in (cols < nw, cols >= nw):
        if np.any(part):
            pooled = float(np.sqrt(np.mean((ys[:, part] - shift[part]) ** 2)))
            scale[part] = pooled if pooled > 0 else 1.0
    return shift, scale


def fit_gpr(kernel: str, xs, ys, theta, *, normalize=True, quiet=False, n_restarts_optimizer=0, random_state=0):
    # The duration and the start of recordings vary by human jitter and sensor noise: started
    # at 1e-6, the noise search stayed there and the GPR interpolated a 3 % duration jitter
    # (held-out duration error up to 18 %); started at 1e-2, it finds the noise.
    prior = make_kernel(kernel, xs.shape[1], 1e-2 if quiet else 1e-6)
    if theta is None:
        search = GaussianProcessRegressor(
            prior,
            normalize_y=normalize,
            optimizer=lbfgs,
            n_restarts_optimizer=int(n_restarts_optimizer),
            random_state=random_state,
        )
        with one_blas_thread(), warnings.catch_warnings():
            # A noise level at its 1e-12 floor only says the data are noise-free: the GPR
            # adds alpha = 1e-10 to the diagonal anyway. Other bound warnings still show.
            warnings.filterwarnings(
                "ignore",
                category=ConvergenceWarning,
                message=r".*noise_level is close to the specified lower bound",
            )
            if quiet:
                # tau and the start of recordings: mostly noise, or a law the RQ kernel meets
                # with alpha -> infinity (an RBF); a bound reached there is expected.
                warnings.filterwarnings("ignore", category=ConvergenceWarning, message=r".*close to the specified")
            search.fit(xs, ys)
        theta = search.kernel_.theta
    # The final model is always built from theta without optimizer, exactly as load() does,
    # so that a saved and reloaded model predicts bit-identically.
    gpr = GaussianProcessRegressor(
        prior.clone_with_theta(np.asarray(theta, dtype=float)), normalize_y=normalize, optimizer=None
    )
    with one_blas_thread():
        return gpr.fit(xs, ys)


def lwr(xq, x, y, bandwidth) -> np.ndarray:
    """Locally weighted linear regression at queries ``xq`` (B, d) from ``x`` (M, d), ``y`` (M, P)."""
    diff = x[None, :, :] - xq[:, None, :]  # (B, M, d)
    d2 = np.einsum("bmd,bmd->bm", diff, diff)
    # Shift by the nearest demo before exponentiating: far queries keep usable weights.
    k = np.exp(-0.5 * (d2 - d2.min(axis=1, keepdims=True)) / bandwidth**2)
    design = np.concatenate([np.ones(diff.shape[:2] + (1,)), diff], axis=2)  # (B, M, d+1)
    kd = design * k[..., None]
    kdt = kd.transpose(0, 2, 1)
    gram = kdt @ design
    # A tiny ridge on the slopes only keeps the solve defined when the weighted demos are
    # (nearly) coplanar; the intercept, which is the prediction, is never shrunk.
    ridge = 1e-10 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(gram.shape[1])[None]
    ridge[:, 0, 0] = 0.0
    rhs = kdt @ y
    beta = np.linalg.solve(gram + ridge, rhs)
    return beta[:, 0, :]


def split_outputs(out, n_joints: int, n_basis: int, y0):
    """The weights (B, nq, K), durations (B,), goals and starts (B, nq) of output rows ``[w, tau, g, y0]``; a
    given start ``y0`` replaces the predicted one."""
    nq, k = n_joints, n_basis
    w = out[:, : nq * k].reshape(-1, nq, k)
    tau = out[:, nq * k]
    goal = out[:, nq * k + 1 : nq * k + 1 + nq]
    start = out[:, nq * k + 1 + nq :]
    if y0 is not None:
        start = np.broadcast_to(y0, start.shape)
    if np.any(tau <= 0):
        raise LfdPsoError(f"predicted tau {tau.min():.4g} <= 0: the query is too far outside the demonstrations")
    return w, tau, goal, start


def check_queries(queries, box, batch: bool) -> np.ndarray:
    """Validate queries against the training box ``box`` (2, d) of an estimator, warn once if any lies outside
    it; return (B, d)."""
    d = box.shape[1]
    q = as_array(queries, "queries" if batch else "query", (None, d) if batch else (d,))
    q = np.atleast_2d(q)
    lo, hi = box
    gap = np.maximum(np.maximum(lo - q, q - hi), 0.0)
    dist = np.linalg.norm(gap, axis=1)
    tol = 1e-9 * max(1.0, float(np.abs(box).max()))
    outside = dist > tol
    if np.any(outside):
        worst = int(np.argmax(dist))
        where = f"{outside.sum()} of {len(q)} queries are" if batch else "the query is"
        warnings.warn(
            f"{where} outside the training box [{lo}, {hi}]: query {q[worst]} is "
            f"{dist[worst]:.4g} m from it (in query units, metres for goal points); "
            "GPR extrapolation reverts towards the mean of the demonstrations",
            ExtrapolationWarning,
            stacklevel=3,
        )
    return q
