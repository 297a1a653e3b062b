"""The broad phase of a :class:`~lfdpso_pin.collision.CollisionScene`: Coal's batched yes/no tests.

Pinocchio's ``computeCollisionsInParallel`` runs the kinematics and a yes/no Coal test per
(geometry, obstacle) pair in C++ for a whole batch of configurations. The scene asks its
:class:`BroadPhase` which (configuration, obstacle) pairs come within a margin, and computes exact
distances only for those (:meth:`CollisionScene.penetration`); ``in_collision`` and
``state_checker`` are the same test as a verdict. Distance bounds carried from earlier calls
(Verlet-style: a distance changes no faster than the arm's points move) skip the test for pairs
that cannot have come near.

The low-level helpers of the scene's ``GeometryData`` (no GJK warm start, one data per pair set,
the scene's lock) live here too, below every part of the scene that uses them.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pinocchio as pin

__all__ = ["BROAD_PHASE_PAD", "BroadPhase"]

#: Extra margin (m) of the batched broad phase over ``r_safe``. Coal's yes/no test and its distance
#: run GJK/EPA with tolerances of about 1e-6 (relative to shape size), so a pair whose exact
#: distance is just below ``r_safe`` could be called "clear" by a test at exactly ``r_safe``; 10 um
#: of padding covers that with a negligible number of extra exact evaluations.
BROAD_PHASE_PAD = 1e-5


def _no_warm_start(gd: pin.GeometryData) -> None:
    """Start every GJK from the default guess, not from the previous query's solution.

    Pinocchio's GeometryData warm-starts GJK from the last call on the same pair; with Coal's
    relative tolerance (1e-6) that makes a distance depend on which configuration was evaluated
    before it (up to ~1e-6 m measured on a Panda). Without the warm start a configuration gets
    the same value whatever batch it is in, so a particle's fitness does not depend on the
    others, and the reduced path reproduces the brute-force loop to the last bit. Measured cost:
    none.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        for req in gd.distanceRequests:
            req.enable_cached_gjk_guess = False
        for req in gd.collisionRequests:
            req.enable_cached_gjk_guess = False


def _pair_data(gmodel: pin.GeometryModel, active) -> pin.GeometryData:
    """A GeometryData of ``gmodel`` with only the collision pairs ``active`` switched on, without GJK warm start.

    ``computeDistances`` then returns the closest of those pairs: one such data per obstacle gives each
    obstacle's distance (the scenes here, and the moving spheres of :mod:`lfdpso_pin.planning.spacetime`).
    """
    gd = gmodel.createData()
    _no_warm_start(gd)
    keep = set(active)
    for k in range(len(gmodel.collisionPairs)):
        if k not in keep:
            gd.deactivateCollisionPair(k)
    return gd


def _locked(method):
    """Run a CollisionScene method under the scene's re-entrant lock.

    The scene owns one Pinocchio ``Data`` and several ``GeometryData``/``GeometryPool`` objects whose
    contents every query overwrites; two threads using one scene at once would read each other's
    results. The lock serializes them (Pinocchio holds the GIL anyway, so nothing is lost).
    """

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)

    return wrapper


class BroadPhase:
    """Coal's batched yes/no tests of a scene's moving (link, obstacle) pairs, and its distance bounds.

    Owned by a :class:`~lfdpso_pin.collision.CollisionScene`, which gives it its geometry and margin
    and calls it under its lock: every call overwrites the pools' results.

    Parameters
    ----------
    model : pinocchio.Model
    geom_model : pinocchio.GeometryModel
        The scene's: robot geometries, obstacles and their collision pairs.
    broad_model : pinocchio.GeometryModel
        ``geom_model``, or its copy with the costly obstacles as their bounding boxes (a superset:
        a link within a margin of the obstacle is within it of the box).
    moving_pairs : list of list of int
        Per obstacle, its pairs with the links that move (not on the universe joint).
    static_d : ndarray, (O,)
        Per obstacle, its distance to the fixed links (``+inf`` if none): one within a margin flags
        every configuration.
    margin : float
        The default margin of :meth:`near`, the scene's ``r_safe + BROAD_PHASE_PAD``.
    nthreads : int
        Threads of the batched calls.
    """

    def __init__(self, model, geom_model, broad_model, moving_pairs, static_d, margin: float, nthreads: int):
        self._model, self._geom_model, self._nthreads = model, geom_model, nthreads
        self._margin = margin
        self._moving_pairs = moving_pairs
        self._static_d = static_d
        self._has_moving = np.array([bool(m) for m in moving_pairs], dtype=bool)
        self._any_moving = bool(self._has_moving.any())
        # One pool per obstacle at the broad-phase margin, and one with all of them for within()
        # (its margin is set on demand).
        every = [k for mov in moving_pairs for k in mov]
        self._obstacle_pools = [self._pool(idx, margin, broad_model) for idx in moving_pairs]
        self._obstacle_pool_margin = margin
        self._all_pool = self._pool(every, 0.0, geom_model)
        self._all_pool_margin = 0.0
        self._broad_all_pool = self._all_pool if broad_model is geom_model else self._pool(every, margin, broad_model)
        self._near_hit_fraction = 0.0  # of the last near(): decides its pre-pass
        # Reference configurations and distance lower bounds (bounded_pairs).
        self._dist_ref: tuple | None = None

    @property
    def margin(self) -> float:
        """The default margin of :meth:`near` (m), fixed at construction."""
        return self._margin

    def _pool(self, active, margin: float, gmodel: pin.GeometryModel):
        """A GeometryPool with only the pairs ``active`` switched on, at ``security_margin``."""
        pool = pin.GeometryPool(self._model, gmodel, self._nthreads)
        keep = set(active)
        for gd in pool.getGeometryDatas():
            _no_warm_start(gd)
            for k, req in enumerate(gd.collisionRequests):
                req.security_margin = margin
                if k not in keep:
                    gd.deactivateCollisionPair(k)
        return pool

    def _set_all_pool_margin(self, margin: float) -> None:
        if margin != self._all_pool_margin:
            for gd in self._all_pool.getGeometryDatas():
                for req in gd.collisionRequests:
                    req.security_margin = margin
            self._all_pool_margin = margin

    def _set_obstacle_pool_margin(self, margin: float) -> None:
        if margin != self._obstacle_pool_margin:
            for pool in self._obstacle_pools:
                for gd in pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = margin
            self._obstacle_pool_margin = margin

    def near(self, Qb: np.ndarray, margin: float | None = None) -> np.ndarray:
        """Which (configuration, obstacle) pairs of configurations ``Qb`` (B, nq) have some link
        within ``margin`` (default :attr:`margin`) of the obstacle, (B, O) bool."""
        margin = self._margin if margin is None else margin
        self._set_obstacle_pool_margin(margin)
        # A static link (on the universe joint) within the margin flags every configuration.
        flags = np.repeat((self._static_d < margin)[None], Qb.shape[0], axis=0)
        if Qb.shape[0] == 0:
            return flags
        todo = [o for o in range(len(self._moving_pairs)) if self._has_moving[o] and not flags[0, o]]
        if not todo:
            return flags
        rows = np.arange(Qb.shape[0])
        if len(todo) > 1 and self._near_hit_fraction < 0.5:
            # One pass over every pair first: most configurations are far from every obstacle,
            # and each per-obstacle pass repeats the kinematics of all the links. When most
            # configurations were near some obstacle in the previous call (a polish hugging an
            # obstacle), the pre-pass filters little and is skipped: the flags are the same either
            # way (the per-obstacle passes decide them), only the cost differs.
            if self._broad_all_pool is self._all_pool:
                self._set_all_pool_margin(margin)
            elif margin != self._margin:  # near(margin=...) on a scene with bounding-box proxies (arms engineer)
                for gd in self._broad_all_pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = margin
            hit = np.asarray(
                pin.computeCollisionsInParallel(self._nthreads, self._broad_all_pool, Qb.T, True), dtype=bool
            )
            if self._broad_all_pool is not self._all_pool and margin != self._margin:
                for gd in self._broad_all_pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = self._margin
            rows = np.flatnonzero(hit)
            if rows.size == 0:
                self._near_hit_fraction = 0.0
                return flags
        QT = Qb.T if rows.size == Qb.shape[0] else np.asfortranarray(Qb[rows].T)  # (nq, B) for Eigen
        for o in todo:
            flags[rows, o] = pin.computeCollisionsInParallel(self._nthreads, self._obstacle_pools[o], QT, True)
        self._near_hit_fraction = float(flags.any(axis=1).mean())
        return flags

    def within(self, Qb: np.ndarray, margin: float) -> np.ndarray:
        """Whether some moving link of configurations ``Qb`` (B, nq) is closer than ``margin`` to some
        obstacle, (B,) bool: one batched call over every pair (the fixed links are the scene's concern)."""
        if not self._any_moving:
            return np.zeros(Qb.shape[0], dtype=bool)
        self._set_all_pool_margin(margin)
        hit = pin.computeCollisionsInParallel(self._nthreads, self._all_pool, Qb.T, True)
        return np.asarray(hit, dtype=bool)

    def state_checker(self, margin: float, configuration=None):
        """``valid(q) -> bool``: no moving link within ``margin`` of an obstacle, on Data of its own.

        One ``pin.computeCollisions`` that stops at the first pair within ``margin``; ``configuration``
        maps the caller's ``q`` to Pinocchio's (None: ``q`` is one already).
        """
        data, gd = self._model.createData(), self._geom_model.createData()
        _no_warm_start(gd)
        moving = {k for mov in self._moving_pairs for k in mov}
        for k, req in enumerate(gd.collisionRequests):
            req.security_margin = margin
            if k not in moving:
                gd.deactivateCollisionPair(k)
        model, gm, conf = self._model, self._geom_model, configuration

        def valid(q) -> bool:
            return not pin.computeCollisions(model, data, gm, gd, q if conf is None else conf(q), True)

        return valid

    def bounded_pairs(self, Qb: np.ndarray, margin: float, reach: np.ndarray):
        """Which (configuration, obstacle) pairs :meth:`CollisionScene.penetration_gradient` must measure exactly.

        A Verlet list on distances: the broad phase keeps, for the last batch of the same shape, every
        row's reference configuration q0 and a lower bound ``D0`` on each obstacle's distance there
        (an exact distance, or less). Along the straight joint path from q0 to q no link point moves
        more than ``t = sum_j |q_j - q0_j| reach_j`` (:meth:`CollisionScene.swept_bound`), so the
        distance at q is at least ``D0 - t``: a pair with ``D0 - t >= margin`` has no penetration and
        needs no Coal call. A polish moves its configurations by small steps, so most pairs far from the
        obstacles stay bounded for many evaluations, and no broad phase runs at all.

        Returns ``(need (B, O) bool, travel (B,))``, or ``(None, None)`` when there is no reference
        (another shape). Not used without a :attr:`CollisionScene.reach` (continuous or multi-dof
        joints) or for batches of more than ``CHECK_CHUNK`` configurations.
        """
        ref = self._dist_ref
        if ref is None or ref[0].shape != Qb.shape:
            return None, None
        Q0, D0 = ref
        travel = np.abs(Qb - Q0) @ reach
        return D0 - travel[:, None] < margin, travel

    def update_bounds(self, Qb, need, travel, dist) -> None:
        """Store the new lower bounds (see :meth:`bounded_pairs`): measured pairs get their distance,
        the other pairs of a measured row keep ``D0 - travel`` with q as the row's new reference."""
        if need is None:
            self._dist_ref = (Qb.copy(), dist)
            return
        Q0, D0 = self._dist_ref
        rows = need.any(axis=1)
        D0[rows] -= travel[rows, None]
        Q0[rows] = Qb[rows]
        D0[need] = dist[need]
