"""Compiled lower bounds on a scene's distances where its robot is convex hulls: bounding capsules.

A robot whose links are convex hulls (a Panda's collision meshes) has no kernel (:mod:`lfdpso_pin.kernels`
measures primitives), so Coal measures every (link, obstacle) pair of its fitness and of its sampling seed's
state tests: GJK on 100-150 vertices per pair. Most of those pairs are far apart. Each hull lies inside a
capsule (:func:`bounding_capsule`: convex, so holding the hull's vertices it holds the hull), and a set's
distance to an obstacle is at least its superset's: the compiled capsule distance (exact where analytic,
within ``pairs.LINE_TOL`` = 1e-10 m of the 1-D search against a box, a cylinder or a cone, GJK's 1e-10 m
among boxes and cylinders) is a lower bound on Coal's hull distance. :class:`HullBounds` gives those lower
bounds, one compiled call for a whole batch, and a pair whose bound clears the margin needs no Coal call:
its penetration is zero. Whatever the bound does not clear, Coal measures exactly as before, so every value
(penetration, gradient, verdict) is the same as without the bounds, bit for bit; only their cost differs.

Used by :class:`~lfdpso_pin.collision.CollisionScene` when it has no :attr:`compiled` path, the robot has a
hull and every obstacle is a primitive (``kernels`` on; ``LFDPSO_PIN_KERNELS=0`` keeps Coal alone).
"""

from __future__ import annotations

import coal
import numpy as np

from ..kernels.geometry import CompiledGeometry
from ..kernels.kinematics import joint_table
from ..kernels.shapes import CAPSULE, Shape, placement_row, shape_of, world_shape

__all__ = ["HullBounds", "bounding_capsule"]

#: Slack (m) taken off every bound: the kernels' own tolerance (1e-10) with room for rounding.
BOUND_SLACK = 1e-9
#: Beyond the margin a bound must clear (m): Coal's own distances and yes/no tests are GJK's to ~1e-6, so a
#: pair within that of the margin is left to Coal's verdict.
COAL_TOL = 1e-5


def bounding_capsule(points) -> tuple[float, float, np.ndarray, np.ndarray]:
    """A capsule that holds every point: ``(radius, half_length, centre (3,), R (3, 3))``, axis ``R[:, 2]``.

    The axis is the points' principal direction; the radius their largest distance to that line; the
    segment the shortest one along it that keeps every point within the radius; or the ball about the points'
    mean where it is smaller (a round blob). Slightly inflated (1e-9 relative, 1e-12 m) against rounding.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    c = P.mean(axis=0)
    X = P - c
    _, vecs = np.linalg.eigh(X.T @ X)
    u = vecs[:, -1]
    t = X @ u
    rho = np.linalg.norm(X - t[:, None] * u, axis=1)
    r = float(rho.max())
    reach = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    a, b = float((t + reach).min()), float((t - reach).max())
    if a > b:  # no segment needed: a sphere about the mid-point
        a = b = 0.5 * (a + b)
        r = float(np.linalg.norm(X - a * u, axis=1).max())
    centre = c + 0.5 * (a + b) * u
    hl = 0.5 * (b - a)
    # Every point's distance to the segment, then the radius that holds them all.
    s = np.clip((P - centre) @ u, -hl, hl)
    r = max(r, float(np.linalg.norm(P - centre - s[:, None] * u, axis=1).max()))
    ball = float(np.linalg.norm(X, axis=1).max())
    if ball**3 <= r * r * (r + 1.5 * hl):  # the ball about the mean is smaller (volumes): a round blob
        r, hl, centre = ball, 0.0, c
    r = r * (1.0 + 1e-9) + 1e-12
    e = np.eye(3)[int(np.argmin(np.abs(u)))]
    x = np.cross(e, u)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(u, x), u])
    return r, hl, centre, R


def _shapes(geom_model, ids) -> tuple[list[Shape], int] | None:
    """The kernel shapes of the geometry objects ``ids`` (a convex hull as its bounding capsule, primitives as
    they are) and how many are hulls; None when one is neither."""
    shapes, hulls = [], 0
    for gid in ids:
        go = geom_model.geometryObjects[gid]
        g = go.geometry
        sp = shape_of(g)
        if sp is None:
            if not isinstance(g, coal.ConvexBase):
                return None
            r, hl, centre, R = bounding_capsule(g.points())
            M = go.placement.homogeneous @ np.block([[R, centre[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
            sp = (CAPSULE, (r + float(g.getSweptSphereRadius()), hl, 0.0))
            placement = np.concatenate([M[:3, :3].ravel(), M[:3, 3]])
            hulls += 1
        else:
            placement = placement_row(go.placement)
        shapes.append(Shape(sp[0], sp[1], int(go.parentJoint), placement, (gid,)))
    return shapes, hulls


class HullBounds:
    """Lower bounds (B, G) on the distance of groups of shape pairs (per obstacle: every moving link against it),
    from bounding capsules.

    Build it with :meth:`build` (a scene's links against its obstacles; the fixed links are left out: the scene
    measures them once, exactly) or :meth:`for_pairs` (a robot's own pairs, one group).
    """

    def __init__(self, geometry: CompiledGeometry, groups=None):
        self.geometry = geometry
        if groups is None:
            moving = [i for i in range(geometry.n_robot) if geometry.shapes[i].joint != 0]
            groups = [[(i, o) for i in moving] for o in range(geometry.n_robot, len(geometry.shapes))]
        self._groups = geometry.pair_groups(groups)

    @classmethod
    def build(cls, model, geom_model, robot_ids, obstacle_ids) -> HullBounds | None:
        """The bounds of a scene, or None when it has no hull (the kernels then measure it, or Coal does) or
        something the kernels do not take (an obstacle that is not a primitive, a joint they do not move)."""
        joints = joint_table(model)
        found = None if joints is None else _shapes(geom_model, robot_ids)
        if found is None or not found[1]:
            return None
        obstacles = []
        for oid in obstacle_ids:
            go = geom_model.geometryObjects[oid]
            sh = world_shape(go.geometry, go.placement, oid) if go.parentJoint == 0 else None
            if sh is None:
                return None
            obstacles.append(sh)
        return cls(CompiledGeometry(joints, found[0], obstacles))

    @classmethod
    def for_pairs(cls, model, geom_model) -> HullBounds | None:
        """One group of every collision pair of ``geom_model`` (a robot's self pairs), or None as :meth:`build`."""
        pairs = [(int(cp.first), int(cp.second)) for cp in geom_model.collisionPairs]
        ids = sorted({i for p in pairs for i in p})
        joints = joint_table(model)
        found = None if joints is None or not pairs else _shapes(geom_model, ids)
        if found is None or not found[1]:
            return None
        at = {gid: k for k, gid in enumerate(ids)}
        return cls(CompiledGeometry(joints, found[0], []), [[(at[a], at[b]) for a, b in pairs]])

    def lower(self, Qb: np.ndarray, cap: float) -> np.ndarray:
        """Lower bounds (B, G) on each group's distance (a scene's: each obstacle's to the moving links) of
        configurations ``Qb`` (B, nq): exact capsule distances less :data:`BOUND_SLACK` below ``cap``, at most
        ``cap`` above it; ``-inf`` where a capsule touches (the kernels' depth of a capsule in a box is its
        axis's, no bound on the hull's; overlapping boxes or cylinders have none): Coal decides those."""
        d = self.geometry.group_distances(Qb, self._groups, cap=cap)[0] - BOUND_SLACK
        d[~(d >= 0.0)] = -np.inf
        return d

    def clear(self, Qb: np.ndarray, margin: float) -> np.ndarray:
        """Which (configuration, group) of ``Qb`` (B, nq) the bounds prove to be more than ``margin`` apart (every
        pair of the group) by more than Coal's tolerance, (B, G) bool."""
        return self.lower(Qb, margin + 2.0 * COAL_TOL) >= margin + COAL_TOL

    def near(self, broad_phase, static_d: np.ndarray, Qb: np.ndarray, margin: float) -> np.ndarray:
        """``broad_phase.near(Qb, margin)`` (B, O), its Coal tests run only on the rows the bounds leave open
        (``static_d``: each obstacle's distance to the fixed links, which the bounds leave out)."""
        open_ = ~self.clear(Qb, margin) | (static_d < margin)
        rows = np.flatnonzero(open_.any(axis=1))
        flags = np.zeros(open_.shape, dtype=bool)
        if rows.size:
            flags[rows] = broad_phase.near(Qb[rows], margin) & open_[rows]
        return flags

    def state_checker(self, valid, margin: float, configuration=None):
        """A sampling planner's ``valid(q) -> bool`` (Coal's, on the moving links at ``margin``) that asks Coal only
        where the bounds do not prove every moving link ``margin`` clear (``configuration``: angles -> q)."""

        def checked(q) -> bool:
            Q = np.asarray(q if configuration is None else configuration(q), dtype=float)[None]
            return bool(self.clear(Q, margin).all()) or valid(q)

        return checked
