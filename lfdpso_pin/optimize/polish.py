"""Gradient polish of a trajectory: a local optimizer on the analytic gradient of the fitness.

The swarm (paper section 2.2) is a global search; near an optimum it converges slowly (with 20,100
evaluations the swarm's final fitness was 1.39-1.44x the SLSQP reference on the paper arm). A local
optimizer on the gradient finishes the job in a few dozen evaluations. What it descends is a
*surrogate* of the fitness (:meth:`lfdpso_pin.fitness.Fitness.surrogate`):

* the L1 terms of eq. (10)-(12) as ``sum sqrt(v^2 + eps^2) - eps`` (``smooth = eps``), since a
  quasi-Newton method needs a smooth function;
* the obstacle terms as their penetration depth with a margin ``buffer`` larger than R_safe: a
  linear (exact) penalty ends *on* its margin, from either side, so the buffer puts the end point
  strictly outside the true margin, where the paper's count (eq. 13) is zero; the count itself is
  piecewise constant and has no gradient.

The result is accepted only if the TRUE fitness (counts, kinks and all) improves on the start, so a
polish never makes a plan worse.

Three methods, measured on the same starts (``benchmarks/bench_optimizers.py``, ``bench_planners.py``):

* ``"lbfgsb"``: SciPy's L-BFGS-B with the joint limits as bounds (the default: it measured better,
  after the same 20 x 10 swarm on the paper arm, median fitness / SLSQP 1.09 against CHOMP's 1.37
  in Cartesian space over 100 runs, and 1.48 against 1.87 in joint space over 10 runs);
* ``"gauss-newton"``: Levenberg-Marquardt on a convex quadratic model of every term
  (:meth:`lfdpso_pin.fitness.Term.quadratic_model`): the smoothed L1 terms by their IRLS majorizer,
  the obstacle, joint-limit hinges by Gauss-Newton on their linearized violation; one banded
  (raw waypoints: bandwidth 2 d) or small dense (RBF) Cholesky solve per trial, no line search.
  Measured against L-BFGS-B on the same starts: 0.7-0.8x the evaluations of a joint-space plan's
  polish when it runs the smooth phase, 0.33x on the paper scene's Cartesian waypoints, at the same
  median fitness or lower (``lfdpso_pin.planning.stages.PolishStage.run`` has the numbers); an
  evaluation costs ~1.2x (the model and its solve). TrajOpt's sequential convex steps are the idea,
  without its QP solver;
* ``"chomp"``: CHOMP's covariant gradient step ``x <- x - eta A^-1 g`` with the smoothness metric
  ``A = K^T K`` (K: first differences of the interior waypoints, fixed ends), projected onto the
  bounds, with a backtracking step size. Raw (waypoint) parameterization only.

All stop on convergence: once the surrogate's obstacle terms are zero and the relative decrease
stays below ``tol`` for ``patience`` iterations in a row. L-BFGS-B also stops at its first failed
line search (``maxls`` evaluations without a Wolfe step), at the last iterate; Gauss-Newton when
``_GN_TRIALS`` damped trials in a row did not decrease the surrogate, or a step is below
``_GN_XTOL``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbsv, dposv
from scipy.optimize import minimize

from .._base.validation import check_positive
from ..errors import LfdPsoError
from .curvature import Curvature
from .fitness import ArmObstacles, Fitness, RawModification, SphereObstacles
from .smooth_terms import SmoothTerms
from .term import _check_pair

__all__ = ["PolishResult", "polish", "POLISH_METHODS"]

POLISH_METHODS = ("lbfgsb", "chomp", "gauss-newton")


@dataclass
class PolishResult:
    """Outcome of :func:`polish`.

    Attributes
    ----------
    x : ndarray, (D,)
        The polished parameters if accepted, else the start.
    fun : float
        True fitness at ``x``.
    fun_start : float
        True fitness at the start.
    accepted : bool
        The polished point improved the true fitness.
    n_evaluations : int
        Trajectory evaluations (value and gradient) of the local optimizer, plus the two true ones.
    n_iterations : int
    converged : bool
        Stopped by the convergence rule (clear, small improvement for ``patience`` iterations) or
        by the optimizer's own tolerance, not by the iteration limit.
    history : ndarray
        Surrogate value after every iteration.
    stop : str
        Why the (last) phase stopped: ``"converged"`` (the convergence rule: clear, small
        improvement for ``patience`` iterations), ``"optimizer"`` (the optimizer's own tolerance),
        ``"line_search"`` (L-BFGS-B's line search failed; CHOMP's step could not decrease the
        surrogate) or ``"max_iter"`` (the iteration limit).
    """

    x: np.ndarray
    fun: float
    fun_start: float
    accepted: bool
    n_evaluations: int
    n_iterations: int
    converged: bool
    history: np.ndarray
    stop: str = "converged"


class _Converged(Exception):
    pass


class _Stalled(Exception):
    pass


class _Problem:
    """The surrogate objective of one polish, with the bookkeeping of the convergence rule."""

    def __init__(self, fitness: Fitness, P_lfd, modification, smooth, buffer, tol, patience, midpoints):
        self.sur = fitness.surrogate(buffer, midpoints)
        # A term of weight 0 is never evaluated (it has no depth to read).
        self.obstacle_terms = [
            t for t in self.sur.terms if isinstance(t, (SphereObstacles, ArmObstacles)) and t.weight != 0.0
        ]
        self.buffer = buffer
        self.P_lfd = np.asarray(P_lfd, dtype=float)
        # The smooth terms in one compiled call (None: the kernels are off, or there are none), the rest by term.
        self.smooth_terms, self.rest = SmoothTerms.split(self.sur.terms, self.P_lfd.shape[-1])
        self.mod = modification
        self.smooth = smooth
        self.tol, self.patience = tol, patience
        self.n_eval = 0
        self.last_clear = False
        self.history: list[float] = []
        self.quiet = 0
        self.stage_start = 0

    def __call__(self, x):
        P_mod = self.mod.decode(x[None])
        if self.smooth_terms is None:
            f, g = self.sur.value_and_grad(self.P_lfd + P_mod, P_mod, self.smooth)
            self._evaluated()
            return float(f[0]), self.mod.pullback(g)[0]
        P = self._checked(P_mod)
        total, g0 = self.smooth_terms.evaluate(P[0], P_mod[0], self.smooth)
        grad = g0[None]
        for term in self.rest:
            w = term.weight
            if w == 0.0:
                continue
            v, gP, gM = term.value_and_grad(P, P_mod, self.smooth)
            total += w * float(v[0])
            for g in (gP, gM):
                if g is not None:
                    grad += w * g
        self._evaluated()
        return total, self.mod.pullback(grad)[0]

    def _checked(self, P_mod):
        """``P_lfd + P_mod`` (1, N, d) for the compiled terms, which check nothing: float64 of the right shape by
        construction, finite when its sum is (P_mod is then too: P_lfd is); else :func:`_check_pair` raises."""
        P = self.P_lfd + P_mod
        if not math.isfinite(P.sum()):
            _check_pair(P, P_mod)
        return P

    def model(self, x):
        """Surrogate value, gradient in x and the curvature of its quadratic model in P's coordinates
        (the sum of the weighted :meth:`Term.quadratic_model` curvatures)."""
        P_mod = self.mod.decode(x[None])
        P = self.P_lfd + P_mod
        H = Curvature(*P.shape[1:])
        if self.smooth_terms is None:
            total, grad = 0.0, np.zeros_like(P)
        else:
            total, g0 = self.smooth_terms.evaluate(P[0], P_mod[0], self.smooth, H)
            grad = g0[None]
        for term in self.rest:
            w = term.weight
            if w == 0.0:
                continue
            v, gP, gM, Ht = term.quadratic_model(P, P_mod, self.smooth)
            total += w * float(v[0])
            for g in (gP, gM):
                if g is not None:
                    grad += w * g
            if Ht is not None:
                H.add(Ht, w)
        self._evaluated()
        return total, self.mod.pullback(grad)[0], H

    def _evaluated(self) -> None:
        self.n_eval += 1
        # Clear: every waypoint outside the TRUE margin (the surrogate's is `buffer` larger).
        self.last_clear = all(
            t.last_max_depth[0] < self.buffer or t.last_max_depth[0] == 0.0 for t in self.obstacle_terms
        )

    def step_done(self, f: float, damped: bool = False) -> None:
        """Record an iteration; raise :class:`_Converged` when the rule is met. A ``damped`` step (held
        back by the damping, not by the model) never counts as no progress."""
        prev = self.history[-1] if len(self.history) > self.stage_start else np.inf
        self.history.append(f)
        small = not damped and prev - f <= self.tol * max(1.0, abs(f))
        self.quiet = self.quiet + 1 if (small and self.last_clear) else 0
        if self.quiet >= self.patience:
            raise _Converged


def polish(
    fitness: Fitness,
    P_lfd,
    modification,
    x0,
    *,
    method: str = "lbfgsb",
    bounds=None,
    smooth=(1e-2, 1e-3),
    buffer: float = 0.0,
    max_iter: int = 100,
    tol: float = 1e-3,
    patience: int = 3,
    midpoints: bool = True,
    maxls: int = 20,
    maxcor: int = 10,
) -> PolishResult:
    """Minimize the fitness locally from ``x0`` on its analytic gradient.

    Parameters
    ----------
    fitness : Fitness
        The true fitness; every weighted term must have ``value_and_grad``.
    P_lfd : array_like, (N, d)
    modification : RawModification or RBFModification
    x0 : array_like, (D,)
        Start parameters (e.g. the swarm's best particle).
    method : {"lbfgsb", "gauss-newton", "chomp"}
    bounds : (lo, hi), optional
        Box on the parameters, each (D,) (e.g. joint limits minus ``P_lfd`` for raw joint waypoints).
    smooth : float or sequence of float, default (1e-2, 1e-3)
        eps of the smoothed L1 terms, in the terms' units (rad in joint space, cm in the paper's
        Cartesian units); a decreasing sequence is a continuation (each stage warm-starts the
        next). Measured on the paper scene in joint space: 1e-2 alone stops at fitness 49.1,
        1e-2 then 1e-3 reaches 34.8 (the swarm alone, 100 x 200: 35.7); a third stage at 1e-4
        gained 0.2 % for 17 % more evaluations.
    buffer : float, default 0
        Extra obstacle margin of the surrogate (m).
    max_iter : int, default 100
        Per continuation stage.
    tol : float, default 1e-3
        Relative decrease below which an iteration counts as "no progress".
    patience : int, default 3
        Iterations without progress (and clear) before stopping.
    midpoints : bool, default True
        The obstacle terms also check the segment midpoints, so that the optimizer cannot move
        two waypoints to either side of an obstacle (the fitness of eq. 13 sees waypoints only).
    maxls : int, default 20
        Most function evaluations of one L-BFGS-B line search (SciPy's default 20); CHOMP and Gauss-Newton ignore it.
    maxcor : int, default 10
        Correction pairs of L-BFGS-B's limited-memory Hessian (SciPy's default 10); CHOMP and Gauss-Newton ignore it.

    Returns
    -------
    PolishResult
    """
    if method not in POLISH_METHODS:
        raise LfdPsoError(f"polish method must be one of {POLISH_METHODS}, got {method!r}")
    if not fitness.has_gradient:
        raise LfdPsoError("the fitness has a term without value_and_grad: it cannot be polished")
    x0 = np.asarray(x0, dtype=float)
    check_positive(max_iter, "max_iter", integer=True)
    prob_maxls = int(check_positive(maxls, "maxls", integer=True))
    prob_maxcor = int(check_positive(maxcor, "maxcor", integer=True))
    smooths = [check_positive(e, "smooth", minimum=0.0) for e in np.atleast_1d(smooth)]
    if method == "chomp" and not isinstance(modification, RawModification):
        raise LfdPsoError("polish method 'chomp' needs the raw (waypoint) parameterization")
    prob = _Problem(
        fitness,
        P_lfd,
        modification,
        smooths[0],
        check_positive(buffer, "buffer", minimum=0.0),
        tol,
        patience,
        bool(midpoints),
    )
    lo = hi = None
    if bounds is not None:
        lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), x0.shape) for b in bounds)
        x0 = np.clip(x0, lo, hi)
    x, n_it, stop = x0, 0, "max_iter"
    for eps in smooths:  # continuation: each (smaller) eps warm-starts from the last answer
        prob.smooth, prob.quiet, prob.stage_start = eps, 0, len(prob.history)
        if method == "lbfgsb":
            x, k, stop = _lbfgsb(prob, x, lo, hi, max_iter, prob_maxls, prob_maxcor)
        elif method == "gauss-newton":
            x, k, stop = _gauss_newton(prob, x, lo, hi, max_iter)
        else:
            x, k, stop = _chomp(prob, x, lo, hi, max_iter)
        n_it += k
    P_lfd = prob.P_lfd
    true = fitness.objective(P_lfd, modification)
    f_start, f_new = true(np.stack([x0, x]))
    accepted = bool(f_new < f_start)
    return PolishResult(
        x=x if accepted else x0,
        fun=float(f_new if accepted else f_start),
        fun_start=float(f_start),
        accepted=accepted,
        n_evaluations=prob.n_eval + 2,
        n_iterations=n_it,
        converged=stop != "max_iter",
        history=np.array(prob.history),
        stop=stop,
    )


def _lbfgsb(prob: _Problem, x0, lo, hi, max_iter, maxls=20, maxcor=10):
    best = {"x": x0, "nit": 0, "since": 0}

    def callback(intermediate_result):
        best["x"] = intermediate_result.x.copy()
        best["nit"] += 1
        best["since"] = 0
        try:
            prob.step_done(float(intermediate_result.fun))
        except _Converged:
            best["converged"] = True
            raise StopIteration from None

    def fun(x):
        # A line search that used all its `maxls` evaluations failed; L-BFGS-B would then reset its
        # memory and search again from the same point (another `maxls` evaluations), which measured
        # futile on the kinked obstacle terms (the closest link switches): 40 of the ~60 evaluations
        # of the smooth phase on Panda plans. Stop at the first failure instead, at the last iterate.
        best["since"] += 1
        if best["since"] > maxls + (1 if best["nit"] == 0 else 0):
            raise _Stalled
        return prob(x)

    b = None if lo is None else list(zip(lo, hi))
    try:
        res = minimize(
            fun,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=b,
            callback=callback,
            options=dict(maxiter=max_iter, ftol=1e-12, gtol=1e-10, maxls=maxls, maxcor=maxcor),
        )
    except _Stalled:
        return np.asarray(best["x"], dtype=float), best["nit"], "line_search"
    if best.get("converged", False):
        stop = "converged"
    elif res.status == 0:
        stop = "optimizer"
    elif res.status == 1:
        stop = "max_iter"
    else:  # ABNORMAL: L-BFGS-B's own line search failure
        stop = "line_search"
    return np.asarray(res.x, dtype=float), int(res.nit), stop


def _smoothness_metric(n: int) -> np.ndarray:
    """``A = K^T K`` for the first differences K of n interior waypoints with both ends fixed at 0."""
    A = 2.0 * np.eye(n)
    A -= np.eye(n, k=1) + np.eye(n, k=-1)
    return A


def _chomp(prob: _Problem, x0, lo, hi, max_iter):
    n, d = prob.mod.n_waypoints - 2, prob.mod.dim
    A_inv = np.linalg.inv(_smoothness_metric(n))
    x = x0.copy()
    f, g = prob(x)
    eta = None
    for it in range(1, max_iter + 1):
        step = (A_inv @ g.reshape(n, d)).ravel()
        norm = np.abs(step).max()
        if norm == 0.0:
            return x, it, "optimizer"
        if eta is None:
            eta = 0.01 / norm  # first trial moves no coordinate more than 0.01
        for _ in range(30):  # backtracking: halve until the surrogate decreases
            x_new = x - eta * step
            if lo is not None:
                np.clip(x_new, lo, hi, out=x_new)
            f_new, g_new = prob(x_new)
            if f_new < f:
                break
            eta *= 0.5
        else:
            return x, it, "line_search"
        x, f, g = x_new, f_new, g_new
        eta *= 1.5
        try:
            prob.step_done(f)
        except _Converged:
            return x, it, "converged"
    return x, max_iter, "max_iter"


#: Most damped trials of one Gauss-Newton iteration before it gives up ("line_search"): the damping grows 10x
#: per trial, so the last trial's step is ~1e-8 of the first.
_GN_TRIALS = 8
#: Smallest damping, relative to the model's diagonal (Marquardt's scaling), and the first. Measured with
#: Gauss-Newton in both phases on 8 Panda / 8 paper-arm scenes of ``bench_planners`` (median polish
#: evaluations): 1e-3: 87 / 110; 1e-4: 94 / 138; 1e-5: 100 / 160. Without a floor (undamped after a good
#: step) the undamped step ran ~0.4 rad into an obstacle pair the model does not yet see, and every other
#: evaluation was wasted.
_GN_DAMPING = 1e-3
#: A step that moves no parameter by more than this is no step: converged ("optimizer").
_GN_XTOL = 1e-10


class _System:
    """The model's curvature in the polish's parameters x; solves the damped Newton system on the free ones.

    Raw waypoints keep the banded layout (:meth:`Curvature.banded`, bandwidth 2 d); an RBF
    parameterization (P = B W) projects it onto its K d parameters, a small dense matrix.
    """

    def __init__(self, H: Curvature, projector):
        self.banded = projector is None
        if self.banded:
            self.A = H.banded(1, H.n_waypoints - 1)
            self.u = 2 * H.dim
            self.diag = self.A[self.u].copy()
        else:
            self.A = H.project(projector)
            self.diag = self.A.reshape(-1)[:: self.A.shape[0] + 1].copy()
        # Marquardt's damping scale; a parameter that no term curves (diag 0) gets the mean's.
        positive = self.diag[self.diag > 0.0]
        self.scale = np.where(self.diag > 0.0, self.diag, positive.mean() if positive.size else 1.0)

    def solve(self, rhs, lam: float, fixed) -> np.ndarray:
        """``(A + lam diag) s = rhs`` with ``s = 0`` on the fixed parameters (a bool mask: at a bound the gradient
        pushes against, a projected Newton step; None: none is)."""
        # None: no parameter is fixed (no bounds: the RBF phase), which skips the masking.
        F = None if fixed is None else np.flatnonzero(fixed)
        if F is not None and F.size:
            rhs = np.where(fixed, 0.0, rhs)
        if self.banded:
            ab = self.A.copy()
            ab[self.u] += lam * self.scale
            if F is not None and F.size:  # an identity row and column for every fixed parameter
                ab[:, F] = 0.0
                for k in range(1, self.u + 1):
                    cols = F + k
                    ab[self.u - k, cols[cols < ab.shape[1]]] = 0.0
                ab[self.u, F] = 1.0
            # LAPACK's Cholesky solves directly: solveh_banded's and cho_solve's checks and array-API
            # wrappers cost ~20-100 us a call here.
            _, s, info = dpbsv(ab, rhs, overwrite_ab=True)
        else:
            A = self.A.copy()
            A.reshape(-1)[:: A.shape[0] + 1] += lam * self.scale  # the diagonal, as a view
            if F is not None and F.size:
                A[F, :] = 0.0
                A[:, F] = 0.0
                A[F, F] = 1.0
            _, s, info = dposv(A, rhs, overwrite_a=True, overwrite_b=False)
        if info != 0:
            raise LinAlgError(f"Cholesky solve: LAPACK info {info} (not positive definite)")
        return s


def _gauss_newton(prob: _Problem, x0, lo, hi, max_iter):
    """Levenberg-Marquardt on the terms' quadratic models (:meth:`Term.quadratic_model`).

    Each iteration solves ``(H + lam D) s = -g`` (D = diag(H)) on the parameters that no bound stops,
    clips ``x + s`` to the bounds, and accepts it if the surrogate decreases, one evaluation per trial;
    otherwise it multiplies ``lam`` by 10 and tries again (at most ``_GN_TRIALS`` times: "line_search").
    After an accepted step ``lam`` shrinks 3x when the decrease was > 3/4 of the model's prediction
    (down to ``_GN_DAMPING``) and doubles when it was < 1/4 (measured against 10x shrinking and
    Nielsen's rule on the scenes of ``_GN_DAMPING``: 100 / 154 evaluations against 110 / 162 and
    116 / 173). The L1 terms' model is a majorizer, so their step always descends; the damping is for
    the obstacles' Gauss-Newton model (linearized distances; pairs that switch on, or a closest link
    that switches). A step held back by the damping never counts towards the convergence rule.
    """
    x = x0.copy()
    f, g, H = prob.model(x)
    lam = _GN_DAMPING
    projector = None if isinstance(prob.mod, RawModification) else Curvature.projector(prob.mod.basis)
    for it in range(1, max_iter + 1):
        system = _System(H, projector)
        fixed = None if lo is None else ((x <= lo) & (g > 0.0)) | ((x >= hi) & (g < 0.0))
        for _ in range(_GN_TRIALS):
            try:
                s = system.solve(-g, lam, fixed)
            except (LinAlgError, ValueError):  # not positive definite (no curvature somewhere): damp
                lam *= 10.0
                continue
            x_new = x + s
            if lo is not None:
                np.clip(x_new, lo, hi, out=x_new)
            step = x_new - x
            if np.abs(step).max(initial=0.0) <= _GN_XTOL:
                return x, it, "optimizer"
            f_new, g_new, H_new = prob.model(x_new)
            if f_new < f:
                damped = lam > _GN_DAMPING
                predicted = -(g @ step + 0.5 * step @ _apply(system, H, step))
                ratio = (f - f_new) / predicted if predicted > 0.0 else 0.0
                if ratio > 0.75:  # the model predicted well: trust it more
                    lam = max(lam / 3.0, _GN_DAMPING)
                elif ratio < 0.25:
                    lam *= 2.0
                break
            lam *= 10.0
        else:
            return x, it, "line_search"
        x, f, g, H = x_new, f_new, g_new, H_new
        try:
            prob.step_done(f, damped)
        except _Converged:
            return x, it, "converged"
    return x, max_iter, "max_iter"


def _apply(system: _System, H: Curvature, s) -> np.ndarray:
    """``H s`` in the parameters (for the model's predicted decrease)."""
    if not system.banded:
        return system.A @ s
    N, d = H.n_waypoints, H.dim
    full = np.zeros((N, d))
    full[1:-1] = s.reshape(N - 2, d)
    return H.matvec(full)[1:-1].ravel()
