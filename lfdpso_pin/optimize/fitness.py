"""Fitness of a modified trajectory (eq. 9-14).

A trajectory is ``P = P_lfd + P_mod`` (eq. 7-8): the LfD trajectory plus a modification that is
zero at the first and last waypoint. The swarm searches a parameter vector per particle that a
*modification parameterization* (:mod:`lfdpso_pin.modification`: :class:`RawModification`,
:class:`RBFModification`, also importable from here) decodes into ``P_mod``.

The terms' base class :class:`Term` lives in the private ``_term`` module and the obstacle terms
(:class:`SphereObstacles`, :class:`ArmObstacles`) in ``_obstacle_terms``; all are importable from here.

The fitness (eq. 9, 14) is a weighted sum of *terms*. Every term sees the whole batch: the
trajectories ``P`` of shape ``(S, N, d)`` and the modifications ``P_mod`` of the same shape
(``S`` particles, ``N`` waypoints, ``d`` = 3 Cartesian or ``nq`` joints) and returns the
*unweighted* value per particle, shape ``(S,)``. :class:`Fitness` multiplies by each term's
weight and sums.

Lengths are in metres. ``length_unit`` divides the length-valued terms, so ``length_unit=0.01``
reports them in centimetres as the paper does (:func:`paper_fitness`). ``dt`` defaults to 1.0
as in the paper ("dt is set as 1"), i.e. accelerations are per sample step squared.

Writing your own term: subclass :class:`Term`, call ``super().__init__(weight, name)`` and
implement ``value(P, P_mod)`` returning ``(S,)`` without Python loops over particles.
:class:`VelocityLimit` is a short example. Implement ``value_and_grad`` too if the gradient
polish of the planner should run with your term (it is skipped otherwise).

Gradients: every built-in term has ``value_and_grad(P, P_mod, smooth=0.0)`` returning the value
(S,) and the gradients with respect to ``P`` and ``P_mod`` (each (S, N, d) or ``None`` for zero),
in closed form. The L1 terms (eq. 10-12) have kinks wherever a component is zero; with
``smooth = eps > 0`` they return the smooth surrogate ``sum sqrt(v^2 + eps^2) - eps`` (in the
term's units) and its gradient instead, for a smooth local optimizer. The binary count of eq. (13)
is piecewise constant: its gradient is zero, and :meth:`Term.surrogate` gives the depth-only term a
local optimizer descends. :meth:`Fitness.value_and_grad` sums the weighted gradients, and
:meth:`Fitness.objective_and_grad` applies the chain rule through a parameterization.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.compiled_path import kernels_by_default
from .curvature import Curvature
from .modification import RawModification, RBFModification, trajectory  # re-exported: the fitness's parameterizations
from .obstacle_terms import ArmObstacles, SphereObstacles  # re-exported: the obstacle terms, eq. (13)
from .self_collision_term import SelfCollisionTerm  # re-exported: the arm against itself
from .term import (  # re-exported: the base class of the terms and the paper's R_safe
    HINGE_BUFFERS,  # noqa: F401 (read from here by users and tests)
    R_SAFE_PAPER,
    Term,
    _check_dim,
    _check_pair,
    _hinge_curvature,
    _l1,
    _l1_curvature,
)

__all__ = [
    "R_SAFE_PAPER",
    "Term",
    "MinModification",
    "MinAcceleration",
    "SphereObstacles",
    "ArmObstacles",
    "SelfCollisionTerm",
    "JointLimits",
    "Reach",
    "VelocityLimit",
    "Fitness",
    "RawModification",
    "RBFModification",
    "trajectory",
    "paper_weights",
    "paper_fitness",
]


# --------------------------------------------------------------------------- validation


# --------------------------------------------------------------------------- terms


class MinModification(Term):
    """Minimum modification, eq. (10): ``sum_n sum_d |P_mod[n, d]| / length_unit``.

    The sum runs over all waypoints n = 0..N-1 (eq. 14); the endpoints contribute nothing
    because ``P_mod`` is zero there.

    Parameters
    ----------
    weight : float, default 10.0
        The paper's W_minmod.
    length_unit : float, default 1.0
        Values are reported in this unit (0.01: centimetres, as in the paper).
    name : str, default "minmod"
    """

    def __init__(self, weight: float = 10.0, *, length_unit: float = 1.0, name: str = "minmod"):
        super().__init__(weight, name)
        self.length_unit = check_positive(length_unit, "length_unit")

    def value(self, P, P_mod):
        return np.abs(P_mod).sum(axis=(1, 2)) / self.length_unit

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        v, g = _l1(P_mod / self.length_unit, smooth)
        return v, None, g / self.length_unit

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """The majorizer of the smoothed L1 term (:func:`_l1_curvature`): ``H = diag(1 / (r lu^2))``."""
        v, gP, gM = self.value_and_grad(P, P_mod, smooth)
        if smooth <= 0.0:
            return v, gP, gM, None
        H = Curvature(*P.shape[1:])
        H.add_diagonal(_l1_curvature(P_mod[0] / self.length_unit, smooth) / self.length_unit**2)
        return v, gP, gM, H


class MinAcceleration(Term):
    """Minimum acceleration, eq. (11)-(12), of the full trajectory ``P``.

    ``sum_{n=1}^{N-2} sum_d |P[n+1, d] - 2 P[n, d] + P[n-1, d]| / dt^2 / length_unit``.

    Parameters
    ----------
    weight : float, default 10.0
        The paper's W_minacc.
    dt : float, default 1.0
        Sample time of the finite difference; the paper sets it to 1 (per-step acceleration),
        not to the trajectory's 0.01 s.
    length_unit : float, default 1.0
        Values are reported in this unit (0.01: centimetres).
    name : str, default "minacc"

    Notes
    -----
    The acceleration of ``P_lfd`` itself contributes, so this term is not zero at
    ``P_mod = 0``. Trajectories with N < 3 have no interior waypoint and give 0.
    """

    def __init__(self, weight: float = 10.0, *, dt: float = 1.0, length_unit: float = 1.0, name: str = "minacc"):
        super().__init__(weight, name)
        self.dt = check_positive(dt, "dt")
        self.length_unit = check_positive(length_unit, "length_unit")
        self._scale = 1.0 / (self.dt**2 * self.length_unit)

    def value(self, P, P_mod):
        acc = P[:, 2:] - 2.0 * P[:, 1:-1]
        acc += P[:, :-2]
        return np.abs(acc).sum(axis=(1, 2)) * self._scale

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        acc = P[:, 2:] - 2.0 * P[:, 1:-1]
        acc += P[:, :-2]
        v, ga = _l1(acc * self._scale, smooth)
        ga *= self._scale
        g = np.zeros_like(P)  # the transpose of the second difference
        g[:, 2:] += ga
        g[:, 1:-1] -= 2.0 * ga
        g[:, :-2] += ga
        return v, g, None

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """The majorizer of the smoothed L1 term (:func:`_l1_curvature`) on the accelerations a = s D2 P
        (eq. 12, s = 1 / (dt^2 lu)): ``H = s^2 D2^T diag(1 / r) D2``, per dimension."""
        v, gP, gM = self.value_and_grad(P, P_mod, smooth)
        if smooth <= 0.0:
            return v, gP, gM, None
        acc = P[0, 2:] - 2.0 * P[0, 1:-1]
        acc += P[0, :-2]
        H = Curvature(*P.shape[1:])
        H.add_second_difference(_l1_curvature(acc * self._scale, smooth) * self._scale**2)
        return v, gP, gM, H


class JointLimits(Term):
    """Joint-limit violation over all waypoints: ``sum_{n,j} max(0, lower_j - q) + max(0, q - upper_j)``.

    For joint-space trajectories (d = nq). Not in the paper.

    Parameters
    ----------
    lower, upper : array_like, shape (nq,)
        Limits in radians (or metres for prismatic joints); infinite entries mean no limit.
    weight : float, default 1000.0
    name : str, default "joint_limits"
    """

    def __init__(self, lower, upper, weight: float = 1000.0, *, name: str = "joint_limits"):
        super().__init__(weight, name)
        lower = as_array(lower, "lower", (None,), finite=False)
        upper = as_array(upper, "upper", (lower.shape[0],), finite=False)
        if np.isnan(lower).any() or np.isnan(upper).any():
            raise LfdPsoError("joint limits contain NaN")
        bad = np.flatnonzero(lower > upper)
        if bad.size:
            j = bad[0]
            raise LfdPsoError(f"lower[{j}] = {lower[j]!r} exceeds upper[{j}] = {upper[j]!r}")
        self.lower = lower
        self.upper = upper

    def value(self, P, P_mod):
        _check_dim(P, self.lower.shape[0], f"term {self.name!r}")
        below = np.maximum(self.lower - P, 0.0)
        above = np.maximum(P - self.upper, 0.0)
        return below.sum(axis=(1, 2)) + above.sum(axis=(1, 2))

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        g = (P > self.upper).astype(float)
        g -= P < self.lower
        return self.value(P, P_mod), g, None

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """Gauss-Newton on the hinge of every violated limit (:func:`_hinge_curvature`): a step of the term
        alone lands on the limit."""
        v, gP, gM = self.value_and_grad(P, P_mod, smooth)
        viol = np.maximum(np.maximum(self.lower - P[0], P[0] - self.upper), 0.0)
        if not viol.any():  # the polish's raw phase keeps the limits as bounds: no violation
            return v, gP, gM, None
        H = Curvature(*P.shape[1:])
        H.add_diagonal(_hinge_curvature(viol, np.ones_like(viol)))
        return v, gP, gM, H


class Reach(Term):
    """Cartesian waypoints beyond the arm's reach: ``sum_n max(0, ||P[n] - c|| - R) / length_unit``.

    A Cartesian modification is free to leave the workspace, where IK then cannot follow it. This
    term keeps the interior waypoints inside a sphere of radius ``R`` around ``c`` (e.g. the first
    joint and the largest distance of the end effector from it, see
    :meth:`lfdpso_pin.robot.Robot.reach`). It is a necessary condition only: points inside the
    sphere may still be out of reach.

    Parameters
    ----------
    center : array_like, shape (3,)
    radius : float
        > 0, metres.
    weight : float, default 1000.0
    length_unit : float, default 1.0
    name : str, default "reach"
    """

    def __init__(self, center, radius: float, weight: float = 1000.0, *, length_unit: float = 1.0, name: str = "reach"):
        super().__init__(weight, name)
        self.center = as_array(center, "center", (3,))
        self.radius = check_positive(radius, "radius")
        self.length_unit = check_positive(length_unit, "length_unit")
        #: :meth:`value_and_grad` in one compiled pass (:func:`lfdpso_pin.kernels.spheres.reach_excess`) unless
        #: ``LFDPSO_PIN_KERNELS=0``: on a polish's one trajectory numpy's passes cost more than the arithmetic.
        self.compiled = kernels_by_default()

    def value(self, P, P_mod):
        _check_dim(P, 3, f"term {self.name!r}")
        if self.compiled:
            # The distances and gaps compiled, numpy's sum of them: numpy's value to the bit, 276 -> ~20 us on
            # a 100-particle swarm of the paper arm (numpy's norm over the last axis is slow).
            from ..kernels.geometry import compiled_spheres

            gap = np.empty((P.shape[0], max(P.shape[1] - 2, 0)))
            compiled_spheres().reach_gaps(
                np.ascontiguousarray(P, dtype=float),
                np.ascontiguousarray(self.center, dtype=float),
                float(self.radius),
                gap,
            )
            return gap.sum(axis=1) / self.length_unit
        d = np.linalg.norm(P[:, 1:-1] - self.center, axis=2)
        return np.maximum(d - self.radius, 0.0).sum(axis=1) / self.length_unit

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        _check_dim(P, 3, f"term {self.name!r}")
        if self.compiled:
            from ..kernels.geometry import compiled_spheres

            P = np.ascontiguousarray(P, dtype=float)
            value, g = np.zeros(P.shape[0]), np.zeros(P.shape)
            compiled_spheres().reach_excess(
                P, np.ascontiguousarray(self.center, dtype=float), float(self.radius), float(self.length_unit), value, g
            )
            return value, g, None
        diff = P[:, 1:-1] - self.center
        d = np.linalg.norm(diff, axis=2)
        out = d > self.radius
        g = np.zeros_like(P)
        g[:, 1:-1] = diff * np.where(out, 1.0 / (np.maximum(d, 1e-300) * self.length_unit), 0.0)[..., None]
        return np.where(out, d - self.radius, 0.0).sum(axis=1) / self.length_unit, g, None


class VelocityLimit(Term):
    """Example user term: per-axis speed above a limit.

    ``sum_{n=0}^{N-2} sum_d max(0, |P[n+1, d] - P[n, d]| / dt - vmax_d)``.

    Parameters
    ----------
    vmax : float or array_like, shape (d,)
        Speed limit per axis, > 0.
    dt : float, default 1.0
        Sample time; with 1.0 the speed is per sample step, as the acceleration in eq. (12).
    weight : float, default 1000.0
    name : str, default "velocity_limit"
    """

    def __init__(self, vmax, dt: float = 1.0, weight: float = 1000.0, *, name: str = "velocity_limit"):
        super().__init__(weight, name)
        vmax = as_array(vmax, "vmax")
        if vmax.ndim > 1 or np.any(vmax <= 0):
            raise LfdPsoError(f"vmax must be a positive scalar or (d,) vector, got {vmax!r}")
        self.vmax = vmax
        self.dt = check_positive(dt, "dt")

    def value(self, P, P_mod):
        if self.vmax.ndim == 1:
            _check_dim(P, self.vmax.shape[0], f"term {self.name!r}")
        speed = np.abs(np.diff(P, axis=1)) / self.dt
        return np.maximum(speed - self.vmax, 0.0).sum(axis=(1, 2))

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        step = np.diff(P, axis=1)
        gs = np.where(np.abs(step) / self.dt > self.vmax, np.sign(step) / self.dt, 0.0)
        g = np.zeros_like(P)
        g[:, 1:] += gs
        g[:, :-1] -= gs
        return self.value(P, P_mod), g, None


# --------------------------------------------------------------------------- fitness


class Fitness:
    """Weighted sum of constraint terms, eq. (9) and (14): ``f = sum_i W_i Const_i``.

    Parameters
    ----------
    terms : iterable of Term
        At least one; names must be unique.

    Examples
    --------
    >>> f = Fitness([MinModification(10.0), MinAcceleration(10.0)])
    >>> f(P, P_mod)            # (S,)                                  # doctest: +SKIP
    """

    def __init__(self, terms: Iterable[Term]):
        terms = list(terms)
        if not terms:
            raise LfdPsoError("Fitness needs at least one term")
        for t in terms:
            if not isinstance(t, Term):
                raise LfdPsoError(f"every term must be a lfdpso_pin.fitness.Term, got {type(t).__name__}")
            check_positive(t.weight, f"weight of term {t.name!r}", minimum=0.0)
        names = [t.name for t in terms]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise LfdPsoError(f"term names must be unique, repeated: {dup}")
        self.terms = terms
        # A subclass may override __call__ instead of value; use whichever it provides.
        self._evals = [(t, t.value if type(t).value is not Term.value else t.__call__) for t in terms]

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.terms]

    @property
    def weights(self) -> dict[str, float]:
        """Current weight of every term, by name."""
        return {t.name: t.weight for t in self.terms}

    def set_weights(self, weights: Mapping[str, float]) -> None:
        """Change the weights of the named terms (validated before any is changed)."""
        by_name = {t.name: t for t in self.terms}
        unknown = sorted(set(weights) - set(by_name))
        if unknown:
            raise LfdPsoError(f"unknown term names {unknown}; terms are {self.names}")
        checked = {k: check_positive(v, f"weight of term {k!r}", minimum=0.0) for k, v in weights.items()}
        for k, v in checked.items():
            by_name[k].weight = v

    def __getitem__(self, name: str) -> Term:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"no term {name!r}; terms are {self.names}")

    def _term_value(self, term, fn, P, P_mod) -> np.ndarray:
        v = fn(P, P_mod)
        if getattr(v, "shape", None) != (P.shape[0],):
            raise LfdPsoError(f"term {term.name!r} returned shape {np.shape(v)}, expected ({P.shape[0]},)")
        return v

    def _evaluate(self, P: np.ndarray, P_mod: np.ndarray) -> np.ndarray:
        total = np.zeros(P.shape[0])
        for term, fn in self._evals:
            w = term.weight
            if w != 0.0:
                total += w * self._term_value(term, fn, P, P_mod)
        return total

    def __call__(self, P, P_mod) -> np.ndarray:
        """Fitness of every particle, eq. (14).

        Parameters
        ----------
        P : array_like, shape (S, N, d)
            Trajectories ``P_lfd + P_mod``.
        P_mod : array_like, shape (S, N, d)
            Modifications.

        Returns
        -------
        ndarray, shape (S,)

        Raises
        ------
        LfdPsoError
            Shapes differ or are not 3-D, NaN/inf entries, a term of the wrong dimension.
        """
        P, P_mod = _check_pair(P, P_mod)
        return self._evaluate(P, P_mod)

    def breakdown(self, P, P_mod, *, weighted: bool = True) -> dict[str, np.ndarray]:
        """Value of every term per particle, by name; weighted (``W_i Const_i``) by default.

        The weighted values sum to :meth:`__call__`.
        """
        P, P_mod = _check_pair(P, P_mod)
        out = {}
        for term, fn in self._evals:
            v = self._term_value(term, fn, P, P_mod)
            out[term.name] = term.weight * v if weighted else np.array(v, dtype=float)
        return out

    @property
    def has_gradient(self) -> bool:
        """True when every weighted term implements ``value_and_grad``."""
        return all(type(t).value_and_grad is not Term.value_and_grad for t in self.terms if t.weight != 0.0)

    def value_and_grad(self, P, P_mod, smooth: float = 0.0, *, breakdown: bool = False):
        """Fitness (S,) and its gradient with respect to the modification, ``df/dP_mod`` (S, N, d).

        With ``P = P_lfd + P_mod`` (eq. 8), ``df/dP_mod = sum_i W_i (dConst_i/dP + dConst_i/dP_mod)``.
        ``smooth`` is passed to the terms (see the module notes); 0 gives the true value and its
        (sub)gradient. ``breakdown=True`` also returns the weighted value of every term, by name.
        """
        P, P_mod = _check_pair(P, P_mod)
        total = np.zeros(P.shape[0])
        grad = np.zeros_like(P)
        parts = {}
        for term in self.terms:
            w = term.weight
            if w == 0.0:
                parts[term.name] = np.zeros(P.shape[0])
                continue
            v, gP, gM = term.value_and_grad(P, P_mod, smooth)
            parts[term.name] = w * v
            total += parts[term.name]
            for g in (gP, gM):
                if g is not None:
                    grad += w * g
        return (total, grad, parts) if breakdown else (total, grad)

    def surrogate(self, buffer: float, midpoints: bool = True) -> Fitness:
        """The fitness a local optimizer descends: every term's :meth:`Term.surrogate` (obstacle
        counts dropped, margins ``buffer`` larger, segment midpoints checked too)."""
        return Fitness([t.surrogate(buffer, midpoints) for t in self.terms])

    def objective_and_grad(self, P_lfd, modification, smooth: float = 0.0):
        """``X (S, D) -> (f (S,), df/dX (S, D))``: :meth:`objective` with the chain rule through
        the parameterization (``modification.pullback``)."""
        P_lfd = self._check_lfd(P_lfd, modification)

        def fun(X):
            P_mod = modification.decode(np.atleast_2d(X))
            f, g = self.value_and_grad(P_lfd + P_mod, P_mod, smooth)
            return f, modification.pullback(g)

        return fun

    @staticmethod
    def _check_lfd(P_lfd, modification) -> np.ndarray:
        P_lfd = as_array(P_lfd, "P_lfd", (None, None))
        if P_lfd.shape != (modification.n_waypoints, modification.dim):
            raise LfdPsoError(
                f"P_lfd has shape {P_lfd.shape} but the modification decodes to "
                f"({modification.n_waypoints}, {modification.dim})"
            )
        return P_lfd.copy()  # the caller may reuse their array

    def objective(self, P_lfd, modification) -> Callable[[np.ndarray], np.ndarray]:
        """The swarm's objective ``X (S, D) -> (S,)``: decode, add to ``P_lfd`` (eq. 8), evaluate.

        Parameters
        ----------
        P_lfd : array_like, shape (N, d)
            LfD trajectory, validated once here.
        modification : RawModification or RBFModification
            Decodes a parameter vector into ``P_mod``; its (N, d) must match ``P_lfd``.
        """
        P_lfd = self._check_lfd(P_lfd, modification)

        def fun(X):
            P_mod = modification.decode(X)
            if P_mod.ndim == 2:
                raise LfdPsoError(
                    f"the objective takes a batch X of shape (S, {modification.n_params}), got {np.shape(X)}"
                )
            return self._evaluate(P_lfd + P_mod, P_mod)

        return fun

    def __repr__(self) -> str:
        return f"Fitness({self.terms!r})"


# --------------------------------------------------------------------------- paper preset


def paper_weights() -> dict[str, float]:
    """The paper's weights: W_minmod = W_minacc = 10, W_obsavo = 1000 (Sec. 3.1)."""
    return {"minmod": 10.0, "minacc": 10.0, "obsavo": 1000.0}


def paper_fitness(
    centers, radii, penalty: str = "binary", length_unit: float = 0.01, *, weights: Mapping[str, float] | None = None
) -> Fitness:
    """The paper's fitness, eq. (14): MinModification + MinAcceleration + SphereObstacles.

    Weights from :func:`paper_weights`, R_safe = 0.1 cm = 0.001 m, dt = 1, lengths reported
    in centimetres (``length_unit=0.01``) while the inputs stay in metres.

    Parameters
    ----------
    centers : array_like, shape (O, 3)
        Obstacle centres in metres.
    radii : array_like, shape (O,)
        Obstacle radii in metres, > 0.
    penalty : {"binary", "graded", "depth"}, default "binary"
        "binary" is the paper's eq. (13); "graded" adds the penetration depth to the count (the
        planner's default), which the swarm can descend; "depth" is the depth alone.
    length_unit : float, default 0.01
    weights : mapping, optional
        Overrides of some of "minmod", "minacc", "obsavo".
    """
    w = paper_weights()
    if weights is not None:
        unknown = sorted(set(weights) - set(w))
        if unknown:
            raise LfdPsoError(f"unknown weight names {unknown}; expected some of {sorted(w)}")
        w.update(weights)
    return Fitness(
        [
            MinModification(w["minmod"], length_unit=length_unit),
            MinAcceleration(w["minacc"], dt=1.0, length_unit=length_unit),
            SphereObstacles(
                centers, radii, r_safe=R_SAFE_PAPER, penalty=penalty, weight=w["obsavo"], length_unit=length_unit
            ),
        ]
    )
