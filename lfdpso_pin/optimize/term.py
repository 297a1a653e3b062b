"""The base class of the fitness terms and the helpers they share (checks, L1 and hinge shapes, their curvatures).

Private: the terms and :class:`~lfdpso_pin.fitness.Term` are importable from :mod:`lfdpso_pin.fitness`
(where writing your own term is explained).
"""

from __future__ import annotations

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError

R_SAFE_PAPER = 0.001
"""The paper's safety margin R_safe = 0.1 cm, in metres (eq. 13)."""


#: "binary": the paper's count (eq. 13); "graded": count + penetration depth (the planner's default);
#: "depth": the penetration depth alone.
_PENALTIES = ("binary", "graded", "depth")


def _check_pair(P, P_mod) -> tuple[np.ndarray, np.ndarray]:
    """Validate a batch of trajectories and modifications, both (S, N, d)."""
    P = _as_batch(P, "P")
    P_mod = _as_batch(P_mod, "P_mod")
    if P.shape != P_mod.shape:
        raise LfdPsoError(f"P and P_mod must have the same shape (S, N, d), got {P.shape} and {P_mod.shape}")
    return P, P_mod


def _as_batch(x, name: str) -> np.ndarray:
    # No copy for float64 input; this sits on the hot path.
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LfdPsoError(f"{name} must be numeric, got {type(x).__name__}: {exc}") from None
    if arr.ndim != 3:
        hint = f" (use {name}[None] for a single trajectory)" if arr.ndim == 2 else ""
        raise LfdPsoError(f"{name} must have shape (S, N, d), got {arr.shape}{hint}")
    # A sum is cheaper than an isfinite mask and is non-finite whenever an entry is NaN/inf;
    # the mask only runs to rule out overflow of a finite sum.
    if not np.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):
        as_array(arr, name)  # raises, naming the first non-finite entry
    return arr


def _check_dim(P: np.ndarray, d: int, who: str) -> None:
    if P.shape[2] != d:
        raise LfdPsoError(f"{who} expects trajectories of dimension {d}, got P of shape {P.shape}")


def _l1(v: np.ndarray, smooth: float) -> tuple[np.ndarray, np.ndarray]:
    """``sum |v|`` per particle and its (sub)gradient ``sign(v)``; with ``smooth = eps > 0`` the
    surrogate ``sum sqrt(v^2 + eps^2) - eps`` and its gradient ``v / sqrt(v^2 + eps^2)``."""
    if smooth > 0.0:
        r = np.sqrt(v * v + smooth * smooth)
        return (r - smooth).sum(axis=(1, 2)), v / r
    return np.abs(v).sum(axis=(1, 2)), np.sign(v)


def _checked_points(P: np.ndarray, midpoints: bool) -> np.ndarray:
    """The points an obstacle term checks: interior waypoints (S, N-2, d), and with ``midpoints``
    also the N-1 segment midpoints after them (a polish must not jump across an obstacle
    between two waypoints)."""
    inner = P[:, 1:-1]
    if not midpoints:
        return inner
    return np.concatenate([inner, 0.5 * (P[:, :-1] + P[:, 1:])], axis=1)


def _scatter_points(G: np.ndarray, shape, midpoints: bool) -> np.ndarray:
    """Gradient on the points of :func:`_checked_points` -> gradient on P (S, N, d)."""
    g = np.zeros(shape)
    n = shape[1] - 2
    g[:, 1:-1] = G[:, :n]
    if midpoints:
        half = 0.5 * G[:, n:]
        g[:, :-1] += half
        g[:, 1:] += half
    return g


#: Width of the quadratic start of a surrogate's obstacle hinge, in buffers (``hinge_width = HINGE_BUFFERS *
#: buffer``). Wider is softer: L-BFGS-B's curvature estimate then holds across the switch of a waypoint into
#: the margin, where a kink (or a narrow quadratic) rejects its unit steps and costs line-search evaluations.
#: Measured on 20 random scenes per row (``bench_planners``' generator, seed 0), hybrid plan, median polish
#: evaluations / median final true fitness, 0.5 buffer (the width before) -> 8 buffers:
#: Panda joint space 299 / 20.04 -> 153 / 18.70; paper arm joint space 240 / 45.6 -> 178 / 38.0; paper arm
#: Cartesian 250 / 387.4 -> 172 / 378.3; every plan clear, no executed waypoint within R_safe. The price: the
#: surrogate's optimum may end up to ``width * F / W`` inside the buffered margin (F the other terms' pull,
#: W the obstacle weight); below the buffer it is still outside R_safe, and the polish keeps its result only
#: if the true fitness improves and the exact check passes.
HINGE_BUFFERS = 8.0


def _huber_hinge(pen: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Penetration ``pen >= 0`` -> (smoothed value, d value / d pen): ``pen^2 / (2 width)`` below
    ``width``, ``pen - width / 2`` above (C1, zero where ``pen = 0``); identity for width 0."""
    if width <= 0.0:
        return pen, (pen > 0.0).astype(float)
    return np.where(pen < width, pen * pen / (2.0 * width), pen - 0.5 * width), np.minimum(pen / width, 1.0)


#: Smallest violation (m or rad) a hinge's Gauss-Newton curvature ``h'(v) / v`` divides by: it bounds the
#: curvature at 1e6 times the slope where a violation is tiny (the surrogate's Huber hinge never gets there).
_MODEL_FLOOR = 1e-6


def _hinge_curvature(v: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """Curvature ``slope / v`` of a hinge's quadratic model at violations ``v >= 0``: the model's minimum
    along the violation's gradient is where its linearization reaches zero (the margin), so the Gauss-Newton
    step of the term alone lands on the margin. It is ``1 / width`` in the Huber hinge's quadratic start (the
    exact second derivative there) and 0 where ``v = 0``."""
    return np.where(v > 0.0, slope / np.maximum(v, _MODEL_FLOOR), 0.0)


def _l1_curvature(v: np.ndarray, smooth: float) -> np.ndarray:
    """Curvature ``1 / r``, ``r = sqrt(v^2 + eps^2)``, of the majorizer of the smoothed L1 term at v
    (iteratively reweighted least squares): ``sqrt(u^2 + eps^2) <= (u^2 + eps^2) / (2 r) + r / 2`` for
    every u (the AM-GM inequality), with equality and the same slope at u = v."""
    return 1.0 / np.sqrt(v * v + smooth * smooth)


class Term:
    """One constraint of the fitness, ``Const_i`` in eq. (9).

    Parameters
    ----------
    weight : float
        ``W_i`` in eq. (9); finite and >= 0. May be changed later (validated on assignment).
    name : str
        Key of the term in :meth:`Fitness.breakdown`; unique within a :class:`Fitness`.

    Notes
    -----
    Subclasses implement :meth:`value` (no validation, vectorized over particles). Calling the
    term validates the inputs first, then returns ``value(P, P_mod)``; :class:`Fitness` validates
    once and calls :meth:`value` of every term directly.
    """

    def __init__(self, weight: float = 1.0, name: str | None = None):
        if name is None:
            name = type(self).__name__
        if not isinstance(name, str) or not name:
            raise LfdPsoError(f"term name must be a non-empty string, got {name!r}")
        self.name = name
        self.weight = weight

    @property
    def weight(self) -> float:
        """``W_i`` of eq. (9), finite and >= 0."""
        return self._weight

    @weight.setter
    def weight(self, value) -> None:
        self._weight = check_positive(value, f"weight of term {self.name!r}", minimum=0.0)

    def value(self, P: np.ndarray, P_mod: np.ndarray) -> np.ndarray:
        """Unweighted value per particle, shape (S,), from validated P and P_mod (S, N, d)."""
        raise NotImplementedError(f"{type(self).__name__} must implement value(P, P_mod)")

    def value_and_grad(self, P: np.ndarray, P_mod: np.ndarray, smooth: float = 0.0):
        """Unweighted value (S,) and its gradients ``(dP, dP_mod)`` (each (S, N, d) or None for zero).

        ``smooth > 0`` asks for the smooth surrogate of an L1 term (see the module notes); terms
        without kinks ignore it. Not implemented by default: a fitness with such a term has no
        gradient (:attr:`Fitness.has_gradient` is False).
        """
        raise NotImplementedError(f"{type(self).__name__} has no value_and_grad")

    def quadratic_model(self, P: np.ndarray, P_mod: np.ndarray, smooth: float = 0.0):
        """:meth:`value_and_grad` of one trajectory (S = 1) and the curvature of a convex quadratic model
        of the unweighted value there, ``v + g^T s + s^T H s / 2`` in the coordinates of ``P`` (a
        :class:`~lfdpso_pin.optimize.curvature.Curvature`, or None for H = 0). The Gauss-Newton polish
        (:func:`lfdpso_pin.polish.polish`) steps on it. By default H = 0: a term without a model still
        gets its gradient followed, within the polish's damping.
        """
        return (*self.value_and_grad(P, P_mod, smooth), None)

    def surrogate(self, buffer: float, midpoints: bool = True) -> Term:
        """The term a local optimizer should descend; ``self`` unless the term is an obstacle count.

        Obstacle terms return a depth-only copy whose margin is ``buffer`` (m) larger, so that a
        penalty optimum that ends on the margin lies strictly outside the true one, and that also
        checks the segment midpoints when ``midpoints`` is true.
        """
        return self

    def __call__(self, P, P_mod) -> np.ndarray:
        """Validate ``P`` and ``P_mod`` (both (S, N, d)) and return the unweighted (S,) values."""
        P, P_mod = _check_pair(P, P_mod)
        return self.value(P, P_mod)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, weight={self.weight!r})"
