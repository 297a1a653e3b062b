"""What the estimators of :mod:`lfdpso_pin.generalization` take, checked, and the GPR prior they fit.

* The data set Z of eq. (1): :class:`Demonstrations`, queries and demonstrations on one common time base
  (the paper's grids) or each on its own (recordings), validated before any fit (and the queries and
  demonstrations given to ``fit`` as arrays, unpacked and checked the same way).
* The GPR prior (kernel) on standardized queries, and the marginal-likelihood maximizer with its warning
  policy (the module docstring of :mod:`lfdpso_pin.generalization` says why these kernels).

Private module: :class:`Demonstrations` is public through :mod:`lfdpso_pin.demonstrations`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, RationalQuadratic, WhiteKernel

from .._base.blas import one_blas_thread
from .._base.validation import as_array
from ..errors import LfdPsoError
from ..world.goals import mean_rotation, pose_query
from ..world.robot import Robot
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


def demo_parameters(dmp, t, y, yd, ydd) -> tuple[dict, np.ndarray, np.ndarray]:
    """The DMP parameters of every demonstration (the outputs of Z), and how far each DMP's rollout is from it.

    ``t``, ``y``, ``yd``, ``ydd`` as :func:`unpack_demos` returns them. Returns ``params`` (``weights``
    (M, nq, K), ``tau`` (M,), ``goal`` and ``y0`` (M, nq)), the largest and the RMS joint deviation of
    each rollout from its samples (M,).
    """
    if isinstance(t, list):
        # Recordings: each demonstration its own tau, DMPs fitted to positions (no derivatives).
        fits = [dmp.fit_positions(tk, yk) for tk, yk in zip(t, y)]
        params = {k: np.array([f[k] for f in fits]) for k in ("weights", "tau", "goal", "y0")}
        fit_error = np.array([np.abs(f["residual"]).max() for f in fits])
        fit_rms = np.array([np.sqrt(np.mean(f["residual"] ** 2)) for f in fits])
    else:
        with one_blas_thread():
            params = dmp.fit_batch(t, y, yd, ydd)
        _, rolled = dmp.rollout(
            len(t), weights=params["weights"], tau=params["tau"], goal=params["goal"], y0=params["y0"]
        )
        fit_error = np.abs(rolled - y).max(axis=(1, 2))
        fit_rms = np.sqrt(np.mean((rolled - y) ** 2, axis=(1, 2)))
    return params, fit_error, fit_rms


# ---------------------------------------------------------------------------- the data set Z
#: Fewest samples a recorded demonstration may have (a DMP has 20 weights per joint: below ~10
#: samples the least-squares fit is mostly the minimum-norm guess).
MIN_RECORDED_SAMPLES = 10
#: Shortest and longest duration of a demonstration, s. A DMP's accelerations scale as 1/tau^2: a
#: 1e-308 s demonstration gives infinite ones; 1e9 s (30 years) is a unit mistake (ms, ns).
MIN_DURATION, MAX_DURATION = 1e-3, 1e5


def check_duration(duration: float, what: str) -> None:
    """Refuse a demonstration duration outside [:data:`MIN_DURATION`, :data:`MAX_DURATION`] s."""
    if not MIN_DURATION <= duration <= MAX_DURATION:
        raise LfdPsoError(
            f"{what}: lasts {duration:.6g} s; a demonstration lasts {MIN_DURATION:g} to {MAX_DURATION:g} s "
            "(are the times in seconds?)"
        )


@dataclass
class Demonstrations:
    """A set of demonstrations, the paper's data set Z (eq. 1).

    Two layouts share this class:

    * one common time base (the paper's synthetic grids): ``t`` (N,) and arrays ``q``, ``qd``,
      ``qdd`` of shape (M, N, nv);
    * a time base per demonstration (recordings, :func:`load_demonstrations`): ``t`` is a list of
      M arrays (N_k,) and ``q`` a list of M arrays (N_k, nv), each with its own duration, sample
      rate and sample count; ``qd`` and ``qdd`` are then None.

    Attributes
    ----------
    queries : ndarray, (M, 3)
        Task parameters of each demonstration: its goal point, metres.
    t : ndarray (N,), or list of M ndarrays (N_k,)
        Sample times, seconds.
    q : ndarray (M, N, nv), or list of M ndarrays (N_k, nv)
        Joint angles (rad or m), in the robot's order of degrees of freedom. For arms without
        continuous joints these are Pinocchio configurations too (nq == nv).
    qd, qdd : ndarray (M, N, nv), or None
        Velocities and accelerations; None when they are not known (recordings: the DMPs are
        then fitted on positions only, see :meth:`lfdpso_pin.dmp.DMP.fit_positions`).
    joint_names : tuple of str, optional
        Name of the joint of every column of ``q`` (Pinocchio's ``model.names``).
    ee_frame : str, optional
        The frame whose position the queries are.
    sources : tuple of str, optional
        The file each demonstration was read from.
    locked_joints : dict of str to float, optional
        The robot's locked joints and their values (:attr:`Robot.locked_joints`), when known:
        the demonstrations hold for those values only.
    goal_poses : ndarray (M, 7), optional
        The end-effector pose at the last sample of every demonstration, ``x y z qx qy qz qw``
        (metres; quaternion x y z w): from its file, else Pinocchio's FK. A model fitted with
        ``MPG(query_kind="pose")`` learns from them.
    """

    queries: np.ndarray
    t: np.ndarray | list
    q: np.ndarray | list
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    joint_names: tuple | None = None
    ee_frame: str | None = None
    sources: tuple | None = None
    locked_joints: dict | None = None
    goal_poses: np.ndarray | None = None

    def __post_init__(self):
        self.queries = as_array(self.queries, "demonstrations.queries", (None, None))
        M = len(self.queries)
        if M == 0:
            raise LfdPsoError("demonstrations are empty")
        if isinstance(self.t, (list, tuple)) and len(self.t) > 0 and np.ndim(self.t[0]) == 1:
            self._check_per_demo(M)
        else:
            self._check_common(M)
        if self.joint_names is not None:
            self.joint_names = tuple(str(n) for n in self.joint_names)
            if len(self.joint_names) != self.n_joints:
                raise LfdPsoError(
                    f"demonstrations.joint_names has {len(self.joint_names)} names for {self.n_joints} joint columns"
                )
        if self.sources is not None:
            self.sources = tuple(str(s) for s in self.sources)
        if self.locked_joints is not None:
            self.locked_joints = {str(k): float(v) for k, v in dict(self.locked_joints).items()}
        if self.goal_poses is not None:
            self.goal_poses = as_array(self.goal_poses, "demonstrations.goal_poses", (M, 7)).copy()
            norms = np.linalg.norm(self.goal_poses[:, 3:], axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-6):
                k = int(np.argmax(np.abs(norms - 1.0)))
                raise LfdPsoError(
                    f"demonstrations.goal_poses[{k}]: the quaternion (x y z w) has norm {norms[k]:.6g}, not 1"
                )

    @property
    def goal_rotations(self) -> np.ndarray | None:
        """The orientations of :attr:`goal_poses` as rotation matrices (M, 3, 3), or None."""
        if self.goal_poses is None:
            return None
        return np.array([pin.XYZQUATToSE3(p).rotation for p in self.goal_poses])

    def _check_common(self, M):
        self.t = as_array(self.t, "demonstrations.t", (None,))
        N = len(self.t)
        if N >= 2:
            check_duration(float(self.t[-1] - self.t[0]), "demonstrations.t")
        for name in ("q", "qd", "qdd"):
            arr = getattr(self, name)
            if arr is None and name != "q":
                continue
            if isinstance(arr, (list, tuple)) and len({np.shape(d) for d in arr}) > 1:
                raise LfdPsoError(
                    f"demonstrations.{name} have unequal lengths (shapes "
                    f"{sorted({np.shape(d) for d in arr})}) but share one time base t; "
                    "give t as a list of one time array per demonstration"
                )
            arr = as_array(arr, f"demonstrations.{name}")
            if arr.ndim != 3 or arr.shape[:2] != (M, N) or (name != "q" and arr.shape != self.q.shape):
                raise LfdPsoError(f"demonstrations.{name} must have shape (M={M}, N={N}, nq), got {arr.shape}")
            setattr(self, name, arr)

    def _check_per_demo(self, M):
        if len(self.t) != M or len(self.q) != M:
            raise LfdPsoError(
                f"demonstrations: {M} queries but {len(self.t)} time arrays and {len(self.q)} trajectories"
            )
        if self.qd is not None or self.qdd is not None:
            raise LfdPsoError(
                "demonstrations with a time base per demonstration take positions only (qd and qdd must be None)"
            )
        ts, qs = [], []
        for k, (t, q) in enumerate(zip(self.t, self.q)):
            t = as_array(t, f"demonstrations.t[{k}]", (None,))
            if len(t) < MIN_RECORDED_SAMPLES or np.any(np.diff(t) <= 0):
                raise LfdPsoError(
                    f"demonstrations.t[{k}] must hold at least {MIN_RECORDED_SAMPLES} strictly increasing times"
                )
            check_duration(float(t[-1] - t[0]), f"demonstrations.t[{k}]")
            q = as_array(q, f"demonstrations.q[{k}]", (len(t), None if not qs else qs[0].shape[1]))
            ts.append(t), qs.append(q)
        self.t, self.q = ts, qs

    @property
    def per_demo(self) -> bool:
        """True when every demonstration has its own time base (``t`` is a list)."""
        return isinstance(self.t, list)

    @property
    def n_joints(self) -> int:
        """Number of joint columns (nv)."""
        return int(self.q[0].shape[-1])

    @property
    def durations(self) -> np.ndarray:
        """Duration ``t[-1] - t[0]`` of every demonstration (M,), seconds: the DMPs' tau."""
        if self.per_demo:
            return np.array([t[-1] - t[0] for t in self.t])
        return np.full(len(self), self.t[-1] - self.t[0])

    @property
    def n_samples(self) -> np.ndarray:
        """Sample count of every demonstration (M,)."""
        if self.per_demo:
            return np.array([len(t) for t in self.t])
        return np.full(len(self), len(self.t))

    def __len__(self) -> int:
        return len(self.queries)


def _goal_poses(robot: Robot, q_end) -> np.ndarray:
    """End-effector poses ``x y z qx qy qz qw`` (M, 7) of the last samples, by Pinocchio's FK."""
    return np.array([pin.SE3ToXYZQUAT(robot.fk_pose(q)) for q in q_end]).reshape(-1, 7)


def _locked(robot) -> dict | None:
    """The robot's locked joints (a Robot built by this package records them; others: unknown)."""
    return getattr(robot, "locked_joints", None)
