"""What the estimators of :mod:`lfdpso_pin.generalization` take, checked, and the GPR prior they fit.

* The data set Z of eq. (1): queries and demonstrations, on one common time base (the paper's grids) or
  each on its own (recordings), validated before any fit.
* The GPR prior (kernel) on standardized queries, and the marginal-likelihood maximizer with its warning
  policy (the module docstring of :mod:`lfdpso_pin.generalization` says why these kernels).

Private module.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, RationalQuadratic, WhiteKernel

from .._base.validation import as_array
from ..errors import LfdPsoError
from ..world.goals import mean_rotation, pose_query
from .dmp import MIN_SAMPLES

#: Names accepted by the ``kernel`` setting.
KERNELS = ("rq", "rbf", "matern")


def make_kernel(name: str, dim: int, noise_level: float = 1e-6):
    """GPR prior for standardized inputs of dimension ``dim`` and unit-variance outputs.

    ``noise_level`` is where the search of the noise variance starts (it stays within 1e-12-0.1).
    """
    amplitude = ConstantKernel(1.0, (1e-3, 1e5))
    noise = WhiteKernel(noise_level, (1e-12, 1e-1))
    if name == "rq":
        core = RationalQuadratic(length_scale=1.0, alpha=1.0, length_scale_bounds=(1e-2, 1e4), alpha_bounds=(1e-3, 1e3))
    elif name == "rbf":
        core = RBF(np.ones(dim), (1e-2, 1e4))
    elif name == "matern":
        core = Matern(np.ones(dim), (1e-2, 1e4), nu=2.5)
    else:
        raise LfdPsoError(f"kernel must be one of {KERNELS}, got {name!r}")
    return amplitude * core + noise


def lbfgs(obj_func, initial_theta, bounds):
    """Marginal-likelihood maximizer for ``GaussianProcessRegressor(optimizer=...)``.

    The same L-BFGS-B call as scikit-learn's default, except for its warning policy. These fits
    are nearly noise-free, the log-likelihood is large (~2e4) and its gradient noisy at the
    optimum, so the line search often stops there with status 2 ("ABNORMAL") and scikit-learn
    warns on every fit. Measured: a Nelder-Mead polish from that point raised the
    log-likelihood by 5e-6 relative and moved theta by < 0.1 %. That case is accepted silently;
    running out of iterations still warns.
    """
    res = minimize(obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds)
    if res.status == 1:
        warnings.warn(
            f"GPR hyperparameter search stopped after {res.nit} iterations without "
            "converging; try n_restarts_optimizer > 0",
            ConvergenceWarning,
            stacklevel=2,
        )
    return res.x, res.fun


def unpack_demos(queries, demos, t):
    """Validate the data set Z (eq. (1)); return queries (M, d), t (N,), y, yd, ydd (M, N, nq).

    With a time base per demonstration (``t`` a list of arrays) ``t`` and ``y`` are lists of M
    arrays (N_k,) and (N_k, nq), and ``yd = ydd = None``.
    """
    yd = ydd = None
    if hasattr(demos, "q") and hasattr(demos, "t"):  # a demonstrations.Demonstrations
        if t is not None:
            raise LfdPsoError("t is taken from the Demonstrations; do not pass it as well")
        if queries is None:
            queries = getattr(demos, "queries", None)
        t, y = demos.t, demos.q
        yd, ydd = getattr(demos, "qd", None), getattr(demos, "qdd", None)
    else:
        y = demos
    if y is None or len(y) == 0:
        raise LfdPsoError("demos is empty: at least 2 demonstrations are needed")
    if isinstance(t, (list, tuple)) and len(t) > 0 and np.ndim(t[0]) == 1:
        return unpack_per_demo(queries, y, t)
    if isinstance(y, (list, tuple)):
        shapes = [np.shape(d) for d in y]
        if len(set(shapes)) > 1:
            raise LfdPsoError(
                f"demonstrations have unequal shapes (N, nq): {sorted(set(shapes))}; "
                "resample them to a common time grid"
            )
    y = as_array(y, "demos", (None, None, None))
    m, n, _ = y.shape
    if m < 2:
        raise LfdPsoError(f"at least 2 demonstrations are needed, got {m}")
    if t is None:
        raise LfdPsoError("t (N,) is required when demos is an array")
    t = as_array(t, "t", (n,))
    if queries is None:
        raise LfdPsoError("queries (M, d) are required")
    queries = as_array(queries, "queries", (m, None))
    if queries.shape[1] == 0:
        raise LfdPsoError("queries must have at least one column")
    yd = None if yd is None else as_array(yd, "demos.qd", y.shape)
    ydd = None if ydd is None else as_array(ydd, "demos.qdd", y.shape)
    return queries, t, y, yd, ydd


def unpack_per_demo(queries, y, t):
    """:func:`unpack_demos` for demonstrations that each have their own sample times."""
    m = len(y)
    if m < 2:
        raise LfdPsoError(f"at least 2 demonstrations are needed, got {m}")
    if len(t) != m:
        raise LfdPsoError(f"{len(t)} time arrays for {m} demonstrations")
    ts, ys = [], []
    for k in range(m):
        tk = as_array(t[k], f"t[{k}]", (None,))
        if tk.shape[0] < MIN_SAMPLES or np.any(np.diff(tk) <= 0):
            raise LfdPsoError(f"t[{k}] must hold at least {MIN_SAMPLES} strictly increasing times")
        ys.append(as_array(y[k], f"demos[{k}]", (tk.shape[0], ys[0].shape[1] if ys else None)))
        ts.append(tk)
    if ys[0].shape[1] == 0:
        raise LfdPsoError("demos must have at least one joint column")
    if queries is None:
        raise LfdPsoError("queries (M, d) are required")
    queries = as_array(queries, "queries", (m, None))
    if queries.shape[1] == 0:
        raise LfdPsoError("queries must have at least one column")
    return queries, ts, ys, None, None


def pose_queries(queries, demos):
    """The 6-D pose queries (M, 6) of ``demos.goal_poses`` and their reference (mean) orientation."""
    if queries is not None:
        raise LfdPsoError("query_kind='pose' builds the queries from demos.goal_poses: pass queries=None")
    poses = getattr(demos, "goal_poses", None)
    if poses is None:
        raise LfdPsoError(
            "query_kind='pose' needs demonstrations with goal_poses (make_demonstrations and "
            "load_demonstrations record them)"
        )
    R = demos.goal_rotations
    reference = mean_rotation(R)
    return pose_query(np.asarray(poses)[:, :3], R, reference), reference
