"""Generalization of DMPs from demonstrations to new queries (paper Sec. 2.1, after Ude et al. [5], [8]).

The data set Z of eq. (1) pairs every demonstration ``k`` with its query ``q_k`` (here: the goal
point). Each demonstration is turned into DMP parameters (:class:`lfdpso_pin.dmp.DMP`) and a
regressor learns

.. math:: G(Z): \\mathbf q \\mapsto [\\mathbf w^T, \\tau, g]^T .

:class:`MPG` (Movement Primitives Generalization, used by the paper) estimates all of
``(w, tau, g)`` with Gaussian process regression; :class:`RTG` estimates ``tau`` and ``g`` with GPR
and ``w`` with locally weighted (linear) regression.

The design decisions of the regression, and what they were measured on, are in
:mod:`lfdpso_pin.learning.regression`.

Persistence is ``.npz`` without pickle: training inputs and outputs plus the fitted kernel
hyperparameters ``kernel_.theta``; loading refits the GPR with ``optimizer=None`` (no search), and
predictions are bit-identical because :meth:`MPG.fit` builds its final GPR the same way.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator

from .._base.blas import single_blas_thread
from .._base.io import npz_path, save_npz
from .._base.validation import as_array, check_positive
from ..errors import ExtrapolationWarning, LfdPsoError  # noqa: F401 (ExtrapolationWarning: importable here)
from .dataset import KERNELS, demo_parameters, lbfgs, make_kernel, pose_queries, unpack_demos  # noqa: F401 (lbfgs)
from .dmp import DMP, _response_splines  # noqa: F401 (importable here before the split)
from .model_file import MODEL_KEYS as _MODEL_KEYS  # noqa: F401 (the list tests and readers check)
from .model_file import (
    check_locked_record,
    check_names_record,
    check_thetas,
    model_arrays,
    read_fit,
    read_header,
    setting,
)
from .regression import check_queries, fit_gpr, lwr, output_groups, pooled_scaling, split_outputs, to_positions

__all__ = ["MPG", "RTG", "KERNELS", "DEFAULT_SAMPLES"]

#: Samples of a prediction from demonstrations with their own time bases (the paper's N = 50).
DEFAULT_SAMPLES = 50

# Output columns whose spread over the demos is below this (relative) are treated as constant.
_CONST_RTOL = 1e-12


class MPG(BaseEstimator):
    """Movement Primitives Generalization: GPR from a query to all DMP parameters (Sec. 2.1, 3.1).

    Parameters
    ----------
    n_basis, alpha_z, beta_z, alpha_x : DMP settings
        The paper preset by default (``N_dmp = 20``, ``beta_z = 1``, ``alpha_z = 4 beta_z``,
        ``alpha_x = 0.1``), see :class:`lfdpso_pin.dmp.DMP`.
    n_restarts_optimizer : int, default 0
        Extra random restarts of the marginal-likelihood maximization.
    random_state : int or None, default 0
        Seed of those restarts.
    kernel : {"rq", "rbf", "matern"}, default "rq"
        GPR prior on standardized queries: ``C * RationalQuadratic + White`` (see the module
        docstring for why), ``C * RBF + White`` or ``C * Matern(5/2) + White`` (the last two with
        one length scale per query dimension).
    substeps : int, default 10
        Quadrature nodes of the DMP rollout.
    n_samples : int or None, default None
        Samples N of every predicted trajectory, spread evenly over its predicted duration tau.
        None: the demonstrations' count when they share one time base (the paper: 50), else
        :data:`DEFAULT_SAMPLES` (50, the paper's count). For recordings the count is a planning
        choice, not a property of the sensor: the swarm's cost grows with N, and a 2.5 s motion
        at 200 Hz (500 samples) holds no more shape than a DMP with 20 basis functions can carry;
        collisions between samples are caught by the sub-steps of the collision check.
    query_kind : {"position", "pose"}, default "position"
        What :meth:`fit` takes as queries when none are given: ``demos.queries`` (goal positions),
        or ``"pose"``: 6-D queries built from ``demos.goal_poses``, the position and the rotation
        vector relative to the demonstrations' mean orientation (:func:`lfdpso_pin.goals.pose_query`,
        whose docstring says why). A pose model predicts from
        ``orientation_reference_``-relative queries; the planner builds them from its goals.

    Attributes
    ----------
    dmp_ : DMP
        The DMP used to fit and roll out (settings above).
    t_ : ndarray (N,) or None
        The demonstrations' common sample times; None when each had its own.
    n_samples_ : int
        Samples of every prediction.
    fit_error_ : ndarray (M,)
        Largest joint deviation of each demonstration's own DMP rollout from its samples (rad):
        the DMP fit error (with recorded noise it includes about 3 sigma of that noise).
    fit_rms_ : ndarray (M,)
        RMS of the same deviations: about the sensor noise when the DMP follows the motion.
    joint_names_ : tuple of str or None
        Joint of every output column, when the demonstrations named them.
    ee_frame_ : str or None
        The frame whose positions the queries are, when the demonstrations said so.
    locked_joints_ : dict of str to float, or None
        The robot's locked joints and their values, when the demonstrations said so (models
        saved before this record have None).
    n_joints_ : int
    X_train_ : ndarray (M, d)
        Training queries.
    Y_train_ : ndarray (M, nq*K + 1 + 2 nq)
        DMP parameters of each demo: ``[w (joint-major), tau, g, y0]``.
    gpr_ : GaussianProcessRegressor or None
        Fitted on the non-constant ``w`` and ``g`` columns (None when all are constant).
    gprs_ : dict of GaussianProcessRegressor
        ``gpr_`` under ``"shape"``, and the GPRs of ``tau`` and ``y0`` when those vary.
    box_ : ndarray (2, d)
        Lower and upper corner of the training queries (extrapolation check).
    orientation_reference_ : ndarray (3, 3) or None
        The demonstrations' mean goal orientation of a pose model (``query_kind="pose"``).
    """

    def __init__(
        self,
        n_basis=20,
        alpha_z=4.0,
        beta_z=1.0,
        alpha_x=0.1,
        n_restarts_optimizer=0,
        random_state=0,
        kernel="rq",
        substeps=10,
        n_samples=None,
        query_kind="position",
    ):
        self.query_kind = query_kind
        self.n_samples = n_samples
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state
        self.kernel = kernel
        self.substeps = substeps

    # ------------------------------------------------------------ fitting
    def _check_settings(self):
        check_positive(self.n_restarts_optimizer, "n_restarts_optimizer", integer=True, minimum=0)
        if self.kernel not in KERNELS:
            raise LfdPsoError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        if self.random_state is not None:
            check_positive(self.random_state, "random_state", integer=True, minimum=0)
        if self.n_samples is not None:
            check_positive(self.n_samples, "n_samples", integer=True, minimum=2)
        if self.query_kind not in ("position", "pose"):
            raise LfdPsoError(f"query_kind must be 'position' or 'pose', got {self.query_kind!r}")
        return DMP(self.n_basis, self.alpha_z, self.beta_z, self.alpha_x, self.substeps)

    @single_blas_thread
    def fit(self, queries, demos, t=None) -> MPG:
        """Learn ``G(Z): q -> [w, tau, g]`` from the data set Z (eq. (1)).

        Parameters
        ----------
        queries : array_like (M, d) or None
            Query of every demonstration (the paper: its goal point, metres). ``None`` takes
            ``demos.queries``.
        demos : Demonstrations or array_like (M, N, nq) or list of M arrays (N_k, nq)
            A :class:`lfdpso_pin.demonstrations.Demonstrations` (its ``t``, ``qd``, ``qdd`` are
            used) or joint trajectories sampled at the common times ``t``, or each at its own
            times (recordings, e.g. :func:`lfdpso_pin.demonstrations.load_demonstrations`).
        t : array_like (N,) or list of M arrays (N_k,), optional
            Sample times; required with an array, forbidden with a Demonstrations. A list gives
            every demonstration its own time base: its tau is its duration and its DMP is fitted
            to its positions (:meth:`lfdpso_pin.dmp.DMP.fit_positions`), without derivatives.

        Returns
        -------
        MPG
            ``self``.

        Raises
        ------
        LfdPsoError
            Empty or single demo, unequal lengths, NaN/inf, shape mismatches, bad settings;
            raised before any fitting.
        """
        dmp = self._check_settings()
        reference = None
        if self.query_kind == "pose":
            queries, reference = pose_queries(queries, demos)
        queries, t, y, yd, ydd = unpack_demos(queries, demos, t)
        m = len(y)
        # Refused up front: the rollouts of n samples integrate an (n, n - 1, substeps) kernel
        # (fit --samples 6000 used to end in a MemoryError after the fitting).
        if isinstance(t, list):
            dmp.check_samples(DEFAULT_SAMPLES if self.n_samples is None else int(self.n_samples), "predictions")
        else:
            dmp.check_samples(len(t), "the demonstrations' rollout")
            dmp.check_samples(len(t) if self.n_samples is None else int(self.n_samples), "predictions")
        params, fit_error, fit_rms = demo_parameters(dmp, t, y, yd, ydd)
        if isinstance(t, list):
            n_out = DEFAULT_SAMPLES if self.n_samples is None else int(self.n_samples)
            t_common, nq = None, y[0].shape[1]
        else:
            n_out = len(t) if self.n_samples is None else int(self.n_samples)
            t_common, nq = t, y.shape[2]
        outputs = np.hstack([params["weights"].reshape(m, -1), params["tau"][:, None], params["goal"], params["y0"]])
        self._set_data(dmp, queries, outputs, t_common, nq, n_out)
        self.fit_error_, self.fit_rms_ = fit_error, fit_rms
        names = getattr(demos, "joint_names", None)
        self.joint_names_ = None if names is None else tuple(names)
        self.ee_frame_ = getattr(demos, "ee_frame", None)
        locked = getattr(demos, "locked_joints", None)
        self.locked_joints_ = None if locked is None else dict(locked)
        self.orientation_reference_ = reference
        self._fit_regressors(theta=None)
        return self

    def check_locked_joints(self, locked_joints) -> None:
        """Refuse a robot that locks other joints, or at other values, than the demonstrations' robot.

        Parameters
        ----------
        locked_joints : mapping of str to float
            The robot's :attr:`~lfdpso_pin.robot.Robot.locked_joints`.

        Raises
        ------
        LfdPsoError
            One line naming the first difference. A model without the record (saved before it, or
            fitted on demonstrations that did not say) checks nothing.
        """
        self._check_fitted()
        check_locked_record(getattr(self, "locked_joints_", None), locked_joints)

    def check_joint_names(self, names, ee_frame: str | None = None) -> None:
        """Refuse a robot whose joints (or end-effector frame) differ from the demonstrations'.

        Parameters
        ----------
        names : sequence of str
            The robot's joint of every degree of freedom, e.g.
            :func:`lfdpso_pin.demonstrations.dof_names`.
        ee_frame : str, optional
            The robot's end-effector frame.

        Raises
        ------
        LfdPsoError
            One line naming the first difference. A model without recorded names only checks the
            joint count.
        """
        self._check_fitted()
        check_names_record(self.n_joints_, self.joint_names_, self.ee_frame_, names, ee_frame)

    @single_blas_thread
    def leave_one_out(self) -> dict:
        """Predict every demonstration from all the others (its query held out).

        The kernel hyperparameters of the full fit are kept (no search per fold): this measures
        how well the demonstrations cover their query region, at M GPR solves of M - 1 points.

        Returns
        -------
        dict
            ``tau`` (M,): predicted durations; ``y`` (M, N, nq): predicted trajectories
            (``n_samples_`` samples); ``y_end`` (M, nq): their last samples.
        """
        self._check_fitted()
        m = len(self.X_train_)
        theta = self._thetas()
        taus, trajectories = np.empty(m), []
        for k in range(m):
            keep = np.arange(m) != k
            fold = copy.copy(self)
            fold._set_data(
                self.dmp_, self.X_train_[keep], self.Y_train_[keep], self.t_, self.n_joints_, self.n_samples_
            )
            fold._fit_regressors(theta=theta)
            w, tau, goal, start = fold._split(fold._predict_outputs(self.X_train_[k : k + 1]), None)
            _, y = self.dmp_.rollout(self.n_samples_, weights=w, tau=tau, goal=goal, y0=start)
            taus[k] = tau[0]
            trajectories.append(y[0])
        y = np.array(trajectories)
        return dict(tau=taus, y=y, y_end=y[:, -1])

    def _set_data(self, dmp, queries, outputs, t, nq, n_out):
        self.dmp_ = dmp
        self.t_ = t
        self.n_samples_ = int(n_out)
        self.n_joints_ = int(nq)
        self.X_train_ = queries
        self.Y_train_ = outputs
        self.box_ = np.stack([queries.min(axis=0), queries.max(axis=0)])
        self._x_mean = queries.mean(axis=0)
        std = queries.std(axis=0)
        self._x_scale = np.where(std > 0, std, 1.0)  # a query dimension that never varies
        spread = np.ptp(outputs, axis=0)
        self.constant_ = spread <= _CONST_RTOL * np.maximum(1.0, np.abs(outputs).max(axis=0))
        # Exactly repeated values are returned bit for bit (tau, the home pose), not their mean.
        self._constant_value = np.where(spread == 0, outputs[0], outputs.mean(axis=0))

    def _standardize(self, x):
        return (x - self._x_mean) / self._x_scale

    def _groups(self) -> dict[str, np.ndarray]:
        """Output columns of each GPR, constant columns left out (:func:`.regression.output_groups`)."""
        return output_groups(
            self.n_joints_, self.dmp_.n_basis, self.Y_train_.shape[1], self.t_ is not None, self.constant_
        )

    def _fit_regressors(self, theta):
        """Fit one GPR per output group; ``theta`` maps a group to fixed hyperparameters (None: search)."""
        theta = theta or {}
        self.gprs_, self._out_scaling = {}, {}
        xs = self._standardize(self.X_train_)
        for name, cols in self._groups().items():
            ys = self.Y_train_[:, cols]
            if self.t_ is None and name == "shape":
                ys = self._to_positions(cols, ys)
                self._out_scaling[name] = (cols, *self._pooled_scaling(cols, ys))
                _, shift, scale = self._out_scaling[name]
                ys = (ys - shift) / scale
            self.gprs_[name] = self._fit_gpr(
                xs, ys, theta.get(name), normalize=name not in self._out_scaling, quiet=name != "shape"
            )
        self.gpr_ = self.gprs_.get("shape")

    def _to_positions(self, cols, ys, inverse=False):
        """Weights of each joint -> the positions they add to the rollout, or back: :func:`.regression.to_positions`."""
        return to_positions(self.dmp_, self.n_joints_, cols, ys, inverse)

    def _pooled_scaling(self, cols, ys):
        """Shift and scale of the output columns of recordings (:func:`.regression.pooled_scaling`)."""
        return pooled_scaling(self.n_joints_ * self.dmp_.n_basis, cols, ys)

    def _fit_gpr(self, xs, ys, theta, normalize=True, quiet=False):
        """One GPR of this estimator's kernel (:func:`~lfdpso_pin.learning.regression.fit_gpr`)."""
        return fit_gpr(
            self.kernel,
            xs,
            ys,
            theta,
            normalize=normalize,
            quiet=quiet,
            n_restarts_optimizer=self.n_restarts_optimizer,
            random_state=self.random_state,
        )

    def _thetas(self) -> dict[str, np.ndarray]:
        return {name: gpr.kernel_.theta for name, gpr in self.gprs_.items()}

    # ---------------------------------------------------------- prediction
    def _check_fitted(self):
        if not hasattr(self, "Y_train_"):
            raise LfdPsoError(f"{type(self).__name__} is not fitted: call fit() first")

    def _check_queries(self, queries, batch: bool) -> np.ndarray:
        """Validate queries, warn once if any lies outside the training box; return (B, d)."""
        self._check_fitted()
        return check_queries(queries, self.box_, batch)

    def _check_start(self, y0, batch_size: int):
        """Validate a user start (nq,) or (B, nq) before any prediction work; None passes."""
        if y0 is None:
            return None
        nq = self.n_joints_
        return as_array(y0, "y0", (nq,) if np.ndim(y0) <= 1 else (batch_size, nq))

    def _predict_outputs(self, q) -> np.ndarray:
        """All output columns ``[w, tau, g, y0]`` for raw queries (B, d)."""
        out = np.broadcast_to(self._constant_value, (len(q), self._constant_value.size)).copy()
        xs = self._standardize(q)
        for name, cols in self._groups().items():
            pred = self.gprs_[name].predict(xs).reshape(len(q), -1)
            if name in self._out_scaling:
                _, shift, scale = self._out_scaling[name]
                pred = self._to_positions(cols, pred * scale + shift, inverse=True)
            out[:, cols] = pred
        return out

    def _split(self, out, y0):
        """``(w, tau, g, y0)`` of output rows (:func:`~lfdpso_pin.learning.regression.split_outputs`)."""
        return split_outputs(out, self.n_joints_, self.dmp_.n_basis, y0)

    @single_blas_thread
    def predict_params(self, query, y0=None) -> dict:
        """DMP parameters ``G(q) = [w, tau, g]`` for one query.

        Parameters
        ----------
        query : array_like (d,)
        y0 : array_like (nq,), optional
            Start to report instead of the demonstrations' (common) start.

        Returns
        -------
        dict
            ``weights`` (nq, K), ``tau`` float, ``goal`` (nq,), ``y0`` (nq,).

        Warns
        -----
        ExtrapolationWarning
            If the query lies outside the box of the training queries, with its distance.
        """
        q = self._check_queries(query, batch=False)
        y0 = self._check_start(y0, 1)
        w, tau, goal, start = self._split(self._predict_outputs(q), y0)
        return dict(weights=w[0], tau=float(tau[0]), goal=goal[0], y0=np.array(start[0]))

    @single_blas_thread
    def predict(self, query, y0=None) -> tuple[np.ndarray, np.ndarray]:
        """The LfD joint trajectory for one query: DMP rollout of :meth:`predict_params`.

        Parameters
        ----------
        query : array_like (d,)
        y0 : array_like (nq,), optional
            Start configuration; default the demonstrations' start (the home). The forcing
            weights are not rescaled, so a start far from the demonstrated one distorts the shape.

        Returns
        -------
        t : ndarray (N,)
            ``linspace(0, tau, N)``: the predicted duration tau, ``N = n_samples_`` samples.
        q : ndarray (N, nq)
            Joint trajectory; ``q[0] == y0``.
        """
        q = self._check_queries(query, batch=False)
        y0 = self._check_start(y0, 1)
        w, tau, goal, start = self._split(self._predict_outputs(q), y0)
        t, y = self.dmp_.rollout(self.n_samples_, weights=w, tau=tau, goal=goal, y0=start)
        return t[0], y[0]

    @single_blas_thread
    def predict_batch(self, queries, y0=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` for B queries at once (one GPR call, one batch rollout).

        Parameters
        ----------
        queries : array_like (B, d)
        y0 : array_like (nq,) or (B, nq), optional
            Start(s); default the demonstrations' start.

        Returns
        -------
        t : ndarray (B, N)
        q : ndarray (B, N, nq)

        Warns
        -----
        ExtrapolationWarning
            Once, if any query lies outside the training box (count and largest distance).
        """
        q = self._check_queries(queries, batch=True)
        y0 = self._check_start(y0, len(q))
        w, tau, goal, start = self._split(self._predict_outputs(q), y0)
        return self.dmp_.rollout(self.n_samples_, weights=w, tau=tau, goal=goal, y0=start)

    # --------------------------------------------------------- persistence
    def _extra_settings(self) -> dict:
        return {}

    def save(self, path) -> Path:
        """Write the fitted model to ``path`` (``.npz``, no pickle); return the file written.

        Stores the training queries and DMP parameters, the sample times, the fitted kernel
        hyperparameters ``gpr_.kernel_.theta`` and every setting. As with :func:`numpy.savez`,
        ``.npz`` is appended to a name without it; :meth:`load` accepts either name.
        """
        self._check_fitted()
        path = npz_path(path)
        return save_npz(path, **model_arrays(self, self._thetas()))

    @classmethod
    @single_blas_thread
    def load(cls, path) -> MPG:
        """Read a model written by :meth:`save`; predictions are identical to the saved model's.

        Raises
        ------
        LfdPsoError
            Missing file, a file holding object (pickled) arrays, a file that is not an ``.npz``
            written by :meth:`save` (or is damaged), or a model of another class.
        """
        path = Path(path)
        data, kind, settings = read_header(path, cls.__name__)
        target = {"MPG": MPG, "RTG": RTG}.get(kind)
        if target is None or not issubclass(target, cls):
            raise LfdPsoError(f"{path} holds a {kind} model, not a {cls.__name__}")
        settings.update(target._load_extra(data, path))
        model = target(**settings)
        try:
            dmp = model._check_settings()
        except LfdPsoError as exc:
            raise LfdPsoError(f"{path}: {exc}") from None
        fit = read_fit(data, path, dmp, model.query_kind)
        model._set_data(dmp, fit["X"], fit["Y"], fit["t"], fit["nq"], fit["n_out"])
        model.fit_error_, model.fit_rms_ = fit["fit_error"], fit["fit_rms"]
        model.joint_names_, model.ee_frame_ = fit["joint_names"], fit["ee_frame"]
        model.locked_joints_, model.orientation_reference_ = fit["locked_joints"], fit["orientation_reference"]
        dim = fit["X"].shape[1]
        prior = make_kernel(model.kernel, dim)
        model._fit_regressors(theta=check_thetas(fit["thetas"], model._groups(), prior, model.kernel, dim, path))
        return model

    @classmethod
    def _load_extra(cls, data, path) -> dict:
        return {}


class RTG(MPG):
    """Raw Trajectories Generalization as the paper describes it: GPR for ``tau`` and ``g``, LWR for ``w``.

    The locally weighted regression is ours: for a query ``q`` it fits, by weighted linear least
    squares over all training demos, an affine model of the weights around ``q`` and returns its
    value at ``q``. The weights of the least squares are a Gaussian kernel
    ``exp(-|q_k - q|^2 / (2 bandwidth^2))`` on standardized queries.

    Parameters
    ----------
    bandwidth : float, default 0.25
        Kernel width in standardized query units (per-dimension standard deviations of the
        training queries). Small values follow the nearest demos, large values tend to one global
        linear fit. On the paper's 3 x 5 x 5 grid (neighbours 0.35 apart in y and z, 1.22 in x,
        standardized) the max end-effector error at held-out goals was flat for 0.2-0.3
        (0.5 mm on an analytic IK map, 0.87 mm on the paper arm) and grew quickly outside
        (0.15: 1.1-1.3 mm; 1.0: 1.9-2.2 mm). For scattered queries pick it relative to the
        typical distance between neighbouring demos.
    n_basis, alpha_z, beta_z, alpha_x, n_restarts_optimizer, random_state, kernel, substeps, n_samples
        As in :class:`MPG`; the GPR only regresses ``tau``, ``g`` (and ``y0`` if it varies).

    Notes
    -----
    ``w`` and ``g`` come from different regressors, so unlike MPG the rollout need not end
    exactly at the predicted goal; expect a larger final error than MPG's.
    """

    def __init__(
        self,
        n_basis=20,
        alpha_z=4.0,
        beta_z=1.0,
        alpha_x=0.1,
        n_restarts_optimizer=0,
        random_state=0,
        kernel="rq",
        substeps=10,
        bandwidth=0.25,
        n_samples=None,
        query_kind="position",
    ):
        super().__init__(
            n_basis,
            alpha_z,
            beta_z,
            alpha_x,
            n_restarts_optimizer,
            random_state,
            kernel,
            substeps,
            n_samples,
            query_kind,
        )
        self.bandwidth = bandwidth

    def _check_settings(self):
        check_positive(self.bandwidth, "bandwidth")
        return super()._check_settings()

    def _n_weights(self) -> int:
        return self.n_joints_ * self.dmp_.n_basis

    def _groups(self) -> dict[str, np.ndarray]:
        groups = super()._groups()
        if "shape" in groups:
            groups["shape"] = groups["shape"][groups["shape"] >= self._n_weights()]  # w comes from LWR
        return {name: cols for name, cols in groups.items() if cols.size}

    def _predict_outputs(self, q) -> np.ndarray:
        out = super()._predict_outputs(q)
        nw = self._n_weights()
        out[:, :nw] = self._lwr(
            self._standardize(q), self._standardize(self.X_train_), self.Y_train_[:, :nw], float(self.bandwidth)
        )
        return out

    @staticmethod
    def _lwr(xq, x, y, bandwidth) -> np.ndarray:
        """Locally weighted linear regression at queries ``xq`` (B, d) from ``x`` (M, d), ``y`` (M, P)
        (:func:`~lfdpso_pin.learning.regression.lwr`)."""
        return lwr(xq, x, y, bandwidth)

    def _extra_settings(self) -> dict:
        return {"bandwidth": float(self.bandwidth)}

    @classmethod
    def _load_extra(cls, data, path) -> dict:
        return {"bandwidth": setting(data, "bandwidth", path)} if "bandwidth" in data else {}
