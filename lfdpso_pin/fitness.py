"""Fitness of a modified trajectory (eq. 9-14).

A trajectory is ``P = P_lfd + P_mod`` (eq. 7-8): the LfD trajectory plus a modification that is
zero at the first and last waypoint. The swarm searches a parameter vector per particle that a
*modification parameterization* (:mod:`lfdpso_pin.modification`: :class:`RawModification`,
:class:`RBFModification`, also importable from here) decodes into ``P_mod``.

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

from ._curvature import Curvature
from ._validation import as_array, check_positive
from .errors import LfdPsoError
from .modification import RawModification, RBFModification, trajectory  # re-exported: the fitness's parameterizations

__all__ = [
    "R_SAFE_PAPER",
    "Term",
    "MinModification",
    "MinAcceleration",
    "SphereObstacles",
    "ArmObstacles",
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

R_SAFE_PAPER = 0.001
"""The paper's safety margin R_safe = 0.1 cm, in metres (eq. 13)."""

#: "binary": the paper's count (eq. 13); "graded": count + penetration depth (the planner's default);
#: "depth": the penetration depth alone.
_PENALTIES = ("binary", "graded", "depth")


# --------------------------------------------------------------------------- validation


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


# --------------------------------------------------------------------------- terms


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
        :class:`~lfdpso_pin._curvature.Curvature`, or None for H = 0). The Gauss-Newton polish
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


class SphereObstacles(Term):
    """Obstacle avoidance for points against spheres, eq. (13), over interior waypoints.

    With ``a_o = R[o] + R_safe`` and ``d_{n,o} = ||Obs[o] - P[n]||``, for n = 1..N-2 (the fixed
    endpoints are not counted):

    * ``penalty="binary"`` (the paper): ``sum_{n,o} delta(a_o, d_{n,o})``, where delta is 1
      when ``d < a`` (strictly) and 0 otherwise: the number of (waypoint, obstacle) collisions.
    * ``penalty="graded"`` (default, as in the planner): the count plus the total penetration
      depth ``sum_{n,o} max(0, a_o - d_{n,o}) / length_unit``, from one distance computation.
      The count is flat inside a sphere, so a swarm gets no direction out of a deep collision
      from it; the depth gives one (with the count alone, PSO found no collision-free path in
      5 runs on a 50-waypoint toy path through a sphere; with the depth, 5 of 5). The count makes
      a residual micrometre inside ``R + R_safe`` cost a whole weight, so results end strictly
      outside.
    * ``penalty="depth"``: the penetration depth alone (continuous; what a gradient descends).

    Parameters
    ----------
    centers : array_like, shape (O, k)
        Sphere centres ``Obs[o]`` (k = 3 for Cartesian trajectories), finite.
    radii : array_like, shape (O,)
        Radii ``R[o]``, each > 0.
    r_safe : float, default 0.001
        Safety margin ``R_safe`` >= 0 in metres (the paper: 0.1 cm).
    penalty : {"graded", "binary", "depth"}, default "graded"
    weight : float, default 1000.0
        The paper's W_obsavo.
    length_unit : float, default 1.0
        Unit of the penetration depth (the binary count has none).
    name : str, default "obsavo"

    Notes
    -----
    Only the trajectory points are checked (the paper checks the end-effector point), not the
    robot's links.
    """

    def __init__(
        self,
        centers,
        radii,
        r_safe: float = R_SAFE_PAPER,
        *,
        penalty: str = "graded",
        weight: float = 1000.0,
        length_unit: float = 1.0,
        name: str = "obsavo",
    ):
        super().__init__(weight, name)
        centers = as_array(centers, "centers", (None, None))
        radii = as_array(radii, "radii", (None,))
        if centers.shape[0] != radii.shape[0]:
            raise LfdPsoError(
                f"centers and radii must describe the same number of obstacles, "
                f"got {centers.shape[0]} centers and {radii.shape[0]} radii"
            )
        bad = np.flatnonzero(radii <= 0)
        if bad.size:
            raise LfdPsoError(
                f"obstacle radii must be > 0, got radii[{bad[0]}] = {float(radii[bad[0]])!r} (obstacle index {bad[0]})"
            )
        self.r_safe = check_positive(r_safe, "r_safe", minimum=0.0)
        if penalty not in _PENALTIES:
            raise LfdPsoError(f"penalty must be one of {_PENALTIES}, got {penalty!r}")
        self.penalty = penalty
        self.length_unit = check_positive(length_unit, "length_unit")
        self.centers = centers
        self.radii = radii
        self._threshold = radii + self.r_safe
        # Broadcast shapes for the (O, S, n) layout of _distances.
        self._threshold_b = self._threshold[:, None, None]
        self._centers_by_axis = [centers[:, i, None, None].copy() for i in range(centers.shape[1])]

    @classmethod
    def from_array(cls, obstacles, **kwargs) -> SphereObstacles:
        """Build from an (O, 4) array of rows ``[x, y, z, radius]`` (the Plan's layout)."""
        obstacles = as_array(obstacles, "obstacles", (None, 4))
        return cls(obstacles[:, :3], obstacles[:, 3], **kwargs)

    @property
    def obstacles(self) -> np.ndarray:
        """(O, k+1) array of rows ``[center..., radius]``."""
        return np.column_stack([self.centers, self.radii])

    @property
    def n_obstacles(self) -> int:
        return self.radii.shape[0]

    def _distances(self, points: np.ndarray) -> np.ndarray:
        """Distances (O, S, n) of points (S, n, k) to the centres.

        Explicit differences, not |p|^2 - 2 p.c + |c|^2: the expansion cancels badly near the
        surface, and delta must decide d < R + R_safe exactly. Obstacles go first and one
        coordinate is handled at a time so every operation runs over long contiguous rows
        (about 5x faster than broadcasting over a trailing axis of length 3).
        """
        coords = np.ascontiguousarray(np.moveaxis(points, 2, 0))
        sq = None
        for i in range(coords.shape[0]):
            di = coords[i][None] - self._centers_by_axis[i]
            di *= di
            sq = di if sq is None else np.add(sq, di, out=sq)
        return np.sqrt(sq, out=sq)

    def value(self, P, P_mod):
        _check_dim(P, self.centers.shape[1], f"term {self.name!r}")
        d = self._distances(P[:, 1:-1])
        count = (d < self._threshold_b).sum(axis=(0, 2), dtype=float) if self.penalty != "depth" else 0.0
        if self.penalty == "binary":
            return count
        gap = np.subtract(self._threshold_b, d, out=d)
        np.maximum(gap, 0.0, out=gap)
        return count + gap.sum(axis=(0, 2)) / self.length_unit

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        """Value and ``dP``: ``-(P - c) / |P - c| / length_unit`` summed over the spheres a waypoint is
        inside (the count has zero gradient)."""
        _check_dim(P, self.centers.shape[1], f"term {self.name!r}")
        if self.penalty == "binary":
            return self.value(P, P_mod), None, None
        return self._depth(P)[:3]

    def _depth(self, P):
        """value_and_grad of the depth, and per (particle, obstacle, point) the penetration, the hinge's
        slope and the unit gradient of the penetration in the point."""
        pts = _checked_points(P, self.midpoints)
        diff = pts[:, None, :, :] - self.centers[None, :, None, :]  # (S, O, n, k)
        d = np.linalg.norm(diff, axis=3)
        pen = np.maximum(self._threshold[None, :, None] - d, 0.0)
        self.last_max_depth = pen.max(axis=(1, 2), initial=0.0)
        h, dh = _huber_hinge(pen, self.hinge_width)
        value = h.sum(axis=(1, 2)) / self.length_unit
        if self.penalty == "graded":
            value += (pen > 0).sum(axis=(1, 2))
        w = -dh / (np.maximum(d, 1e-300) * self.length_unit)
        G = _scatter_points(np.einsum("son,sonk->snk", w, diff), P.shape, self.midpoints)
        return value, G, None, pen, dh, -diff / np.maximum(d, 1e-300)[..., None]

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """Gauss-Newton on the hinge of every (point, sphere) pair: ``H = sum c u u^T / lu``, u the unit
        gradient of the penetration, c as in :meth:`ArmObstacles.quadratic_model` (the count has no curvature)."""
        if self.penalty == "binary":
            return (*self.value_and_grad(P, P_mod, smooth), None)
        v, gP, gM, pen, dh, unit = self._depth(P)
        H = Curvature(*P.shape[1:])
        c = _hinge_curvature(pen[0], dh[0]) / self.length_unit  # (O, n)
        H.add_points(c.T, unit[0].transpose(1, 0, 2), self.midpoints)
        return v, gP, gM, H

    #: Width (m) of the quadratic start of the depth in :meth:`value_and_grad` (0: the exact hinge).
    hinge_width = 0.0
    #: :meth:`value_and_grad` also checks the segment midpoints (the polish's surrogate does).
    midpoints = False
    #: Deepest penetration (m) per particle seen by the last :meth:`value_and_grad` (for a polish's stop rule).
    last_max_depth = None

    def surrogate(self, buffer: float, midpoints: bool = True) -> SphereObstacles:
        sur = SphereObstacles(
            self.centers,
            self.radii,
            self.r_safe + buffer,
            penalty="depth",
            weight=self.weight,
            length_unit=self.length_unit,
            name=self.name,
        )
        sur.hinge_width = HINGE_BUFFERS * buffer  # C1, and soft for the quasi-Newton line search
        sur.midpoints = midpoints
        return sur

    def clearance(self, P) -> np.ndarray:
        """Signed distance ``d - R`` (no safety margin) of every waypoint to every sphere.

        Parameters
        ----------
        P : array_like, shape (S, N, k)

        Returns
        -------
        ndarray, shape (S, N, O)
            Negative inside a sphere. All waypoints, endpoints included.
        """
        P = _as_batch(P, "P")
        _check_dim(P, self.centers.shape[1], f"term {self.name!r}")
        return np.moveaxis(self._distances(P), 0, 2) - self.radii

    def colliding_waypoints(self, P) -> np.ndarray:
        """Waypoints strictly within ``R + R_safe`` of some sphere (delta of eq. 13 is 1).

        Parameters
        ----------
        P : array_like, shape (S, N, k)

        Returns
        -------
        ndarray of bool, shape (S, N)
            All waypoints, endpoints included (the fitness does not count those).
        """
        P = _as_batch(P, "P")
        _check_dim(P, self.centers.shape[1], f"term {self.name!r}")
        return np.any(self._distances(P) < self._threshold_b, axis=0)


class ArmObstacles(Term):
    """Whole-arm obstacle avoidance in joint space: eq. (13) with exact Coal distances.

    For every interior waypoint n = 1..N-2 (a configuration) and obstacle o, ``d_{n,o}`` is the
    signed distance between the obstacle and the closest robot link (negative inside), computed
    by :class:`~lfdpso_pin.collision.CollisionScene`:

    * ``penalty="binary"``: ``sum_{n,o} delta`` with delta = 1 when ``d_{n,o} < R_safe``, the
      paper's count, now for any link instead of the end-effector point;
    * ``penalty="graded"`` (default): the count plus ``sum_{n,o} max(0, R_safe - d_{n,o}) / length_unit``,
      from one distance computation;
    * ``penalty="depth"``: the penetration depth alone.

    All come from ``scene.penetration``, which computes exact distances only where Coal's
    broad phase finds a link within R_safe, so the value is exact and cheap. The gradient of
    the depth comes from Coal's witness points and normals and Pinocchio's joint Jacobians
    (:meth:`~lfdpso_pin.collision.CollisionScene.penetration_gradient`).

    Parameters
    ----------
    scene : CollisionScene
        Robot links and obstacles; its ``r_safe`` is the margin unless ``margin`` is given.
    penalty : {"graded", "binary", "depth"}
    weight : float, default 1000.0
    length_unit : float, default 1.0
        Unit of the penetration depth (0.01: cm).
    margin : float, optional
        Safety distance of this term (m); ``scene.r_safe`` by default.
    """

    def __init__(
        self,
        scene,
        *,
        penalty: str = "graded",
        weight: float = 1000.0,
        length_unit: float = 1.0,
        name: str = "obsavo",
        margin: float | None = None,
    ):
        super().__init__(weight, name)
        if penalty not in _PENALTIES:
            raise LfdPsoError(f"penalty must be one of {_PENALTIES}, got {penalty!r}")
        self.scene = scene
        self.penalty = penalty
        self.length_unit = check_positive(length_unit, "length_unit")
        self.margin = None if margin is None else check_positive(margin, "margin", minimum=0.0)

    def _penetration(self, Q):
        if self.margin is None or self.margin == self.scene.r_safe:
            return self.scene.penetration(Q)
        return self.scene.penetration_gradient(Q, self.margin)[0]

    def _combine(self, pen):
        count = np.count_nonzero(pen > 0.0, axis=(1, 2)).astype(float) if self.penalty != "depth" else 0.0
        if self.penalty == "binary":
            return count
        return count + pen.sum(axis=(1, 2)) / self.length_unit

    def value(self, P, P_mod):
        return self._combine(self._penetration(P[:, 1:-1]))

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        return self._depth(P)[:3]

    def _depth(self, P):
        """value_and_grad, and per (particle, point, obstacle) the penetration, the hinge's slope and the
        gradient of the penetration in the configuration."""
        pen, grad = self.scene.penetration_gradient(_checked_points(P, self.midpoints), self.margin)
        if self.penalty == "binary":
            return self._combine(pen), None, None, pen, None, grad
        self.last_max_depth = pen.max(axis=(1, 2), initial=0.0)
        h, dh = _huber_hinge(pen, self.hinge_width)
        value = self._combine(h)  # h > 0 exactly where pen > 0, so the count is unchanged
        G = np.einsum("sno,snoq->snq", dh, grad) / self.length_unit
        return value, _scatter_points(G, P.shape, self.midpoints), None, pen, dh, grad

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """Gauss-Newton on the hinge of every (configuration, obstacle) pair: ``H = sum c g g^T / lu``,
        g the pair's ``CollisionScene.penetration_gradient`` and ``c = h'/pen`` (:func:`_hinge_curvature`)."""
        v, gP, gM, pen, dh, grad = self._depth(P)
        if dh is None:
            return v, gP, gM, None
        H = Curvature(*P.shape[1:])
        H.add_points(_hinge_curvature(pen[0], dh[0]) / self.length_unit, grad[0], self.midpoints)
        return v, gP, gM, H

    #: Width (m) of the quadratic start of the depth in :meth:`value_and_grad` (0: the exact hinge).
    hinge_width = 0.0
    #: :meth:`value_and_grad` also checks the segment midpoints (the polish's surrogate does).
    midpoints = False
    #: Deepest penetration (m) per particle seen by the last :meth:`value_and_grad` (for a polish's stop rule).
    last_max_depth = None

    def surrogate(self, buffer: float, midpoints: bool = True) -> ArmObstacles:
        margin = (self.scene.r_safe if self.margin is None else self.margin) + buffer
        sur = ArmObstacles(
            self.scene, penalty="depth", weight=self.weight, length_unit=self.length_unit, name=self.name, margin=margin
        )
        sur.hinge_width = HINGE_BUFFERS * buffer  # C1, and soft for the quasi-Newton line search
        sur.midpoints = midpoints
        return sur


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

    def value(self, P, P_mod):
        _check_dim(P, 3, f"term {self.name!r}")
        d = np.linalg.norm(P[:, 1:-1] - self.center, axis=2)
        return np.maximum(d - self.radius, 0.0).sum(axis=1) / self.length_unit

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        _check_dim(P, 3, f"term {self.name!r}")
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
