"""The broad phase of :class:`~lfdpso_pin.collision.CollisionScene`: Coal's batched yes/no tests.

Pinocchio's ``computeCollisionsInParallel`` runs the kinematics and a yes/no Coal test per
(geometry, obstacle) pair in C++ for a whole batch of configurations. The scene asks it which
(configuration, obstacle) pairs come within a margin, and computes exact distances only for those
(:meth:`CollisionScene.penetration`); ``in_collision`` and ``state_checker`` are the same test as
a verdict. Distance bounds carried from earlier calls (Verlet-style: a distance changes no faster
than the arm's points move) skip the test for pairs that cannot have come near.

The low-level helpers of the scene's ``GeometryData`` (no GJK warm start, one data per pair set,
the scene's lock) live here too, below every part of the scene that uses them.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive

__all__ = ["BROAD_PHASE_PAD"]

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
    """Mixin of :class:`~lfdpso_pin.collision.CollisionScene`: the batched yes/no queries."""

    # ------------------------------------------------------------------ reduced (broad + exact)
    @_locked
    def near(self, Q, margin: float | None = None) -> np.ndarray:
        """Which (configuration, obstacle) pairs have some link within ``margin`` of the obstacle.

        One batched Pinocchio call per obstacle (kinematics and Coal yes/no tests in C++), with
        the pool's collision requests at ``security_margin = margin``: Coal then reports
        ``distance < margin`` instead of contact.

        Parameters
        ----------
        Q : array_like, (..., nq)
        margin : float, optional
            Defaults to ``r_safe + BROAD_PHASE_PAD``.

        Returns
        -------
        ndarray of bool, (..., O)
        """
        Qb, lead = self._as_batch(Q)
        margin = self.margin if margin is None else float(as_array(margin, "margin", ()))
        return self._near(Qb, margin).reshape(*lead, self.n_obstacles)

    def _set_obstacle_pool_margin(self, margin: float) -> None:
        if margin != self._obstacle_pool_margin:
            for pool in self._obstacle_pools:
                for gd in pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = margin
            self._obstacle_pool_margin = margin

    def _near(self, Qb: np.ndarray, margin: float | None = None) -> np.ndarray:
        margin = self.margin if margin is None else margin
        self._set_obstacle_pool_margin(margin)
        # A static link (on the universe joint) within the margin flags every configuration.
        flags = np.repeat((self._static_d < margin)[None], Qb.shape[0], axis=0)
        if Qb.shape[0] == 0:
            return flags
        todo = [o for o in range(self.n_obstacles) if self._has_moving[o] and not flags[0, o]]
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
            elif margin != self.margin:  # near(margin=...) on a scene with bounding-box proxies (arms engineer)
                for gd in self._broad_all_pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = margin
            hit = np.asarray(
                pin.computeCollisionsInParallel(self.nthreads, self._broad_all_pool, Qb.T, True), dtype=bool
            )
            if self._broad_all_pool is not self._all_pool and margin != self.margin:
                for gd in self._broad_all_pool.getGeometryDatas():
                    for req in gd.collisionRequests:
                        req.security_margin = self.margin
            rows = np.flatnonzero(hit)
            if rows.size == 0:
                self._near_hit_fraction = 0.0
                return flags
        QT = Qb.T if rows.size == Qb.shape[0] else np.asfortranarray(Qb[rows].T)  # (nq, B) for Eigen
        for o in todo:
            flags[rows, o] = pin.computeCollisionsInParallel(self.nthreads, self._obstacle_pools[o], QT, True)
        self._near_hit_fraction = float(flags.any(axis=1).mean())
        return flags

    def _bounded_pairs(self, Qb: np.ndarray, margin: float):
        """Which (configuration, obstacle) pairs :meth:`penetration_gradient` must measure exactly.

        A Verlet list on distances: the scene keeps, for the last batch of the same shape, every
        row's reference configuration q0 and a lower bound ``D0`` on each obstacle's distance there
        (an exact distance, or less). Along the straight joint path from q0 to q no link point moves
        more than ``t = sum_j |q_j - q0_j| reach_j`` (:meth:`swept_bound`), so the distance at q is at
        least ``D0 - t``: a pair with ``D0 - t >= margin`` has no penetration and needs no Coal call.
        A polish moves its configurations by small steps, so most pairs far from the obstacles stay
        bounded for many evaluations, and no broad phase runs at all.

        Returns ``(need (B, O) bool, travel (B,))``, or ``(None, None)`` when there is no reference
        (another shape). Not used without a :attr:`reach` (continuous or multi-dof joints) or for
        batches of more than ``CHECK_CHUNK`` configurations.
        """
        ref = self._dist_ref
        if ref is None or ref[0].shape != Qb.shape:
            return None, None
        Q0, D0 = ref
        travel = np.abs(Qb - Q0) @ self.reach
        return D0 - travel[:, None] < margin, travel

    def _update_bounds(self, Qb, need, travel, dist) -> None:
        """Store the new lower bounds (see :meth:`_bounded_pairs`): measured pairs get their distance,
        the other pairs of a measured row keep ``D0 - travel`` with q as the row's new reference."""
        if need is None:
            self._dist_ref = (Qb.copy(), dist)
            return
        Q0, D0 = self._dist_ref
        rows = need.any(axis=1)
        D0[rows] -= travel[rows, None]
        Q0[rows] = Qb[rows]
        D0[need] = dist[need]

    @_locked
    def in_collision(self, Q, margin: float | None = None) -> np.ndarray:
        """Whether some link is closer than ``margin`` to some obstacle.

        Parameters
        ----------
        Q : array_like, (..., nq)
        margin : float, optional
            0 by default: true contact (``d < 0``). Pass ``scene.r_safe`` to test the safety zone.

        Returns
        -------
        ndarray of bool, (...,)
        """
        Qb, lead = self._as_batch(Q)
        margin = 0.0 if margin is None else float(as_array(margin, "margin", ()))
        if Qb.shape[0] == 0 or self.n_obstacles == 0:
            return np.zeros(lead, dtype=bool)
        if np.any(self._static_d < margin):
            return np.ones(lead, dtype=bool)
        if any(t is not None for t in self._inside_test):
            # arms engineer: Coal's yes/no test does not see a link wholly inside a closed surface mesh;
            # the distances (signed by a point-in-mesh test) do.
            return self.clearance(Qb).reshape(lead) < margin
        if not self._any_moving:
            return np.zeros(lead, dtype=bool)
        self._set_all_pool_margin(margin)
        hit = pin.computeCollisionsInParallel(self.nthreads, self._all_pool, Qb.T, True)
        return np.asarray(hit, dtype=bool).reshape(lead)

    def state_checker(self, margin: float):
        """A one-configuration test ``valid(q (nv,)) -> bool`` for a sampling planner's callback.

        Same verdict as ``not in_collision(q, margin)`` on the moving links, at a third of its
        cost per call (measured on a MotionBenchMaker table scene, Panda hulls: 130 us instead of
        290 us): one ``pin.computeCollisions`` that stops at the first pair within ``margin``, on
        Data of its own (one checker per thread). The fixed base's distances do not change along
        a motion, so they are left out. Scenes whose obstacles need more than Coal's yes/no test
        (closed surface meshes, capped point clouds) get :meth:`in_collision` itself.
        """
        margin = float(check_positive(margin, "margin", minimum=0.0))
        if any(t is not None for t in self._inside_test) or any(c is not None for c in self._capped):
            return lambda q: not bool(self.in_collision(np.asarray(q)[None], margin=margin)[0])
        data, gd = self.model.createData(), self.geom_model.createData()
        _no_warm_start(gd)
        moving = set()
        for gdo in self._gdatas:
            moving.update(k for k, a in enumerate(gdo.activeCollisionPairs) if a)
        for k, req in enumerate(gd.collisionRequests):
            req.security_margin = margin
            if k not in moving:
                gd.deactivateCollisionPair(k)
        model, gm, same = self.model, self.geom_model, self.nq == self.nv
        conf = self.robot.configuration

        def valid(q) -> bool:
            return not pin.computeCollisions(model, data, gm, gd, q if same else conf(q), True)

        return valid
