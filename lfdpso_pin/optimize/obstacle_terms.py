"""The obstacle terms of the fitness, eq. (13): end-effector points against spheres, the whole arm by Coal.

Private: :class:`SphereObstacles` and :class:`ArmObstacles` are importable from :mod:`lfdpso_pin.fitness`.
"""

from __future__ import annotations

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.compiled_path import kernels_by_default
from .curvature import Curvature
from .term import (
    _PENALTIES,
    HINGE_BUFFERS,
    R_SAFE_PAPER,
    Term,
    _as_batch,
    _check_dim,
    _checked_points,
    _hinge_curvature,
    _huber_hinge,
    _scatter_points,
)

#: The curvature's blocks when none is asked for (the kernel never writes them then).
_NO_BLOCKS = np.zeros((0, 0, 0))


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
        #: :meth:`value_and_grad` in one compiled pass (:func:`lfdpso_pin.kernels.spheres.sphere_depth`) unless
        #: ``LFDPSO_PIN_KERNELS=0``: numpy's passes over (particle, obstacle, point, axis) temporaries cost more
        #: than the arithmetic on a polish's one trajectory (65 us against 5 us a call on the paper arm's).
        self.compiled = kernels_by_default()
        self._centers_c = np.ascontiguousarray(centers, dtype=float)
        self._threshold_c = np.ascontiguousarray(self._threshold, dtype=float)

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
        if self.compiled:
            return self._compiled_value(P)
        d = self._distances(P[:, 1:-1])
        count = (d < self._threshold_b).sum(axis=(0, 2), dtype=float) if self.penalty != "depth" else 0.0
        if self.penalty == "binary":
            return count
        gap = np.subtract(self._threshold_b, d, out=d)
        np.maximum(gap, 0.0, out=gap)
        return count + gap.sum(axis=(0, 2)) / self.length_unit

    def _compiled_value(self, P):
        """:meth:`value` with the distances, count and gaps in one compiled pass and numpy's sum of the same gaps
        in the same layout: numpy's value to the bit (the swarm's choices, and so its plans, do not change)."""
        from ..kernels.geometry import compiled_spheres

        S, N = P.shape[:2]
        count, gap = np.zeros(S), np.empty((self.n_obstacles, S, max(N - 2, 0)))
        compiled_spheres().sphere_gaps(
            np.ascontiguousarray(P, dtype=float), self._centers_c, self._threshold_c, count, gap
        )
        if self.penalty == "binary":
            return count
        return (count if self.penalty != "depth" else 0.0) + gap.sum(axis=(0, 2)) / self.length_unit

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        """Value and ``dP``: ``-(P - c) / |P - c| / length_unit`` summed over the spheres a waypoint is
        inside (the count has zero gradient)."""
        _check_dim(P, self.centers.shape[1], f"term {self.name!r}")
        if self.penalty == "binary":
            return self.value(P, P_mod), None, None
        if self.compiled:
            return self._compiled_depth(P)
        return self._depth(P)[:3]

    def _compiled_depth(self, P):
        """:meth:`value_and_grad` of the depth in the compiled kernel: numpy's to rounding (the order of the sums
        differs), :attr:`last_max_depth` numpy's to the bit."""
        from ..kernels.geometry import compiled_spheres

        P = np.ascontiguousarray(P, dtype=float)
        value, G, deepest = np.zeros(P.shape[0]), np.zeros(P.shape), np.zeros(P.shape[0])
        compiled_spheres().sphere_depth(
            P,
            self._centers_c,
            self._threshold_c,
            float(self.hinge_width),
            float(self.length_unit),
            bool(self.midpoints),
            self.penalty == "graded",
            value,
            G,
            deepest,
        )
        self.last_max_depth = deepest
        return value, G, None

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
        sur.compiled = self.compiled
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
        #: The hinge, its gradient and curvature in one compiled pass (:func:`lfdpso_pin.kernels.terms.hinge_points`)
        #: unless ``LFDPSO_PIN_KERNELS=0``: numpy's passes cost more than the arithmetic on a polish's one trajectory.
        self.compiled_hinge = kernels_by_default()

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

    def _depth(self, P, H=None):
        """value_and_grad, and per (particle, point, obstacle) the penetration, the hinge's slope and the
        gradient of the penetration in the configuration; with ``H`` (one trajectory) the curvature of
        :meth:`quadratic_model` is added to it (the slope is then None)."""
        pen, grad = self.scene.penetration_gradient(_checked_points(P, self.midpoints), self.margin)
        return self._from_penetration(pen, grad, P.shape, H)

    def _from_penetration(self, pen, grad, shape, H=None):
        if self.penalty == "binary":
            return self._combine(pen), None, None, pen, None, grad
        if self.compiled_hinge:
            return self._compiled(pen, grad, shape, H)
        self.last_max_depth = pen.max(axis=(1, 2), initial=0.0)
        h, dh = _huber_hinge(pen, self.hinge_width)
        value = self._combine(h)  # h > 0 exactly where pen > 0, so the count is unchanged
        G = np.einsum("sno,snoq->snq", dh, grad) / self.length_unit
        return value, _scatter_points(G, shape, self.midpoints), None, pen, dh, grad

    def _compiled(self, pen, grad, shape, H):
        """:meth:`_from_penetration` in the compiled kernel: the value numpy's, the gradient and curvature equal to
        rounding (the order of the sums differs)."""
        from ..kernels.geometry import compiled_terms

        G = np.zeros(shape)
        h = np.zeros(pen.shape)
        want = H is not None
        compiled_terms().hinge_points(
            np.ascontiguousarray(pen),
            np.ascontiguousarray(grad),
            float(self.hinge_width),
            float(self.length_unit),
            bool(self.midpoints),
            want,
            h,
            G,
            H.diag if want else _NO_BLOCKS,
            H.off if want else _NO_BLOCKS,
        )
        if want and self.midpoints:
            H.off_full = True
        self.last_max_depth = pen.max(axis=(1, 2), initial=0.0)
        value = self._combine(h)  # numpy's sums of the same h: the value is numpy's to the bit
        return value, G, None, pen, None, grad

    def quadratic_model(self, P, P_mod, smooth: float = 0.0):
        """Gauss-Newton on the hinge of every (configuration, obstacle) pair: ``H = sum c g g^T / lu``,
        g the pair's ``CollisionScene.penetration_gradient`` and ``c = h'/pen`` (:func:`_hinge_curvature`)."""
        if self.compiled_hinge and self.penalty != "binary":
            H = Curvature(*P.shape[1:])
            v, gP, gM, pen, dh, grad = self._depth(P, H)
            return v, gP, gM, (None if gP is None else H)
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
        sur = type(self)(  # a subclass's surrogate is of its class
            self.scene, penalty="depth", weight=self.weight, length_unit=self.length_unit, name=self.name, margin=margin
        )
        sur.hinge_width = HINGE_BUFFERS * buffer  # C1, and soft for the quasi-Newton line search
        sur.midpoints = midpoints
        return sur
