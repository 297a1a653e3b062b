"""The self-collision term of the fitness: the arm's penetration into itself, with its analytic gradient.

It is :class:`~lfdpso_pin.fitness.ArmObstacles` (eq. 13, graded: count + depth; its surrogate, hinge and
Gauss-Newton model) on the robot's body pairs instead of the obstacles: ``max(0, margin - d)`` per checked
configuration and body pair of :class:`~lfdpso_pin.world.self_collision.SelfCollision`, whose gradient comes
from Coal's witness points and normal and the two bodies' joint Jacobians.

What keeps it cheap: the distances change no faster than the joints between two bodies move them, so a
configuration of a trajectory ``P`` is clear of a body pair without a Coal call when the pair's distance at
the same waypoint of a reference trajectory (the LfD), minus that bound on the way from it, is beyond the
margin; where measured, the configuration becomes the row's new reference (a Verlet list per batch shape,
kept per thread). Every value is that of an exact distance, whatever was computed before.
"""

from __future__ import annotations

import threading

import numpy as np

from .._base.validation import as_array
from .curvature import Curvature
from .obstacle_terms import ArmObstacles
from .term import _checked_points

__all__ = ["SelfCollisionTerm"]


class SelfCollisionTerm(ArmObstacles):
    """Self-collision avoidance in joint space: eq. (13)'s graded penalty on the robot's own body pairs.

    Parameters
    ----------
    model : SelfCollision
        The pairs and distances; its ``r_safe`` is the margin unless ``margin`` is given.
    reference : array_like, (N, nv), optional
        The trajectory being modified (the LfD): its waypoints and segment midpoints are where the
        distance bounds start from. Without it, a batched yes/no test picks what to measure.
    penalty, weight, length_unit, name, margin
        As :class:`ArmObstacles` (``name`` ``"selfcol"``).
    """

    def __init__(
        self,
        model,
        reference=None,
        *,
        penalty: str = "graded",
        weight: float = 1000.0,
        length_unit: float = 1.0,
        name: str = "selfcol",
        margin: float | None = None,
    ):
        scene = model if isinstance(model, _Bounded) else _Bounded(model, reference)
        super().__init__(scene, penalty=penalty, weight=weight, length_unit=length_unit, name=name, margin=margin)
        self.self_collision = scene.model

    def _depth(self, P, H=None):
        """:meth:`ArmObstacles._depth`, at once where no pair is within the margin (the usual case: an arm seldom
        comes near itself), with the same values: zero, no gradient, and no curvature (None: a term that is zero
        then leaves the polish's Gauss-Newton steps as they were without it, to the last bit)."""
        pen, grad = self.scene.penetration_gradient(_checked_points(P, self.midpoints), self.margin)
        if pen.any():
            return self._from_penetration(pen, grad, P.shape, H)
        return self._zero(P.shape[0], pen, grad)

    def _zero(self, S: int, pen, grad):
        """:meth:`_depth` where no pair is within the margin."""
        self.last_max_depth = np.zeros(S)
        return np.zeros(S), None, None, pen, None, grad

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """:meth:`ArmObstacles.quadratic_model`, its curvature allocated only where some pair is within the margin
        (otherwise a polish's every Gauss-Newton evaluation allocates one and drops it)."""
        if not self.compiled_hinge or self.penalty == "binary":
            return super().quadratic_model(P, P_mod, smooth)
        pen, grad = self.scene.penetration_gradient(_checked_points(P, self.midpoints), self.margin)
        if not pen.any():
            return *self._zero(P.shape[0], pen, grad)[:3], None
        H = Curvature(*P.shape[1:])
        v, gP, gM = self._from_penetration(pen, grad, P.shape, H)[:3]
        return v, gP, gM, (None if gP is None else H)


class _Bounded:
    """A :class:`SelfCollision` seen through distance bounds from a reference trajectory (what ArmObstacles asks
    of its scene: ``r_safe``, ``penetration`` and ``penetration_gradient``)."""

    def __init__(self, model, reference=None):
        self.model = model
        self.r_safe = model.r_safe
        self.n_obstacles = model.n_groups
        self.reference = None if reference is None else as_array(reference, "reference", (None, model.nv)).copy()
        self._ref_points: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._local = threading.local()

    def _points(self, n: int):
        """Reference angles and group distances of ``n`` checked points: the interior waypoints (n = N - 2), or
        those and the segment midpoints (n = 2N - 3, a polish's surrogate); None for other shapes."""
        P = self.reference
        if P is None or n not in (len(P) - 2, 2 * len(P) - 3):
            return None
        if n not in self._ref_points:
            pts = P[1:-1] if n == len(P) - 2 else np.concatenate([P[1:-1], 0.5 * (P[:-1] + P[1:])])
            self._ref_points[n] = (pts, self.model.fitness_distances(pts))
        return self._ref_points[n]

    def _bounds(self, Q: np.ndarray) -> dict:
        """This thread's bounds for batches of Q's shape: the moving reference (A0, D0), started from the
        reference points, and the reference points themselves (fixed)."""
        if Q.ndim != 3:
            return {}
        cache = self._local.__dict__.setdefault("bounds", {})
        if Q.shape not in cache:
            ref = self._points(Q.shape[1])
            if ref is None:
                return {}
            pts, D = ref
            S = Q.shape[0]
            A1, D1 = np.tile(pts, (S, 1)), np.tile(D, (S, 1))
            cache[Q.shape] = dict(bounds=(A1.copy(), D1.copy()), fixed=(A1, D1))
        return cache[Q.shape]

    def penetration_gradient(self, Q, margin=None):
        Q = np.asarray(Q, dtype=float)
        return self.model.penetration_gradient(Q, margin, **self._bounds(Q))

    def penetration(self, Q):
        Q = np.asarray(Q, dtype=float)
        return self.model.penetration(Q, **self._bounds(Q))
