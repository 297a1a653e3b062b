"""Exact signed distances of a :class:`~lfdpso_pin.collision.CollisionScene`, and their gradients.

Coal's signed distance (negative = penetration) of every moving link geometry to each obstacle,
the minimum over links read from one ``GeometryData`` per obstacle (``computeDistances`` returns
the index of its closest active pair). Obstacles whose Coal tests are costly (OcTree point
clouds, BVH meshes) are measured exactly only up to a cap, with a closed mesh's inside signed by a
point-in-mesh test. The gradient of a penetration is ``-dd/dq`` of the closest pair, from Coal's
witness point, its normal and Pinocchio's joint Jacobians.

The scene owns an :class:`ExactDistances` (``scene.exact``) and calls it under its lock: every
query overwrites the Pinocchio ``Data`` and ``GeometryData`` it computes in.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin

from .broad_phase import BROAD_PHASE_PAD, _pair_data
from .obstacles import Mesh, describe_obstacle

__all__ = ["ExactDistances"]

# Coal reports an EPA failure as -DBL_MAX; no real penetration is anywhere near this deep.
_EPA_FAILURE = -1e100


class ExactDistances:
    """Signed distances of a scene's links to each of its obstacles, exact, and their gradients in q.

    Parameters
    ----------
    model : pinocchio.Model
    data : pinocchio.Data
        The scene's own Data of ``model`` (computed in; never the user's).
    geom_model : pinocchio.GeometryModel
        The scene's: robot geometries, obstacles and their collision pairs.
    broad_model : pinocchio.GeometryModel
        ``geom_model``, or its copy with the capped obstacles as their bounding boxes.
    obstacles : sequence of obstacle objects
    obstacle_geometry_ids : sequence of int
        Each obstacle's geometry in ``geom_model``.
    pairs_by_obstacle, moving_pairs, static_pairs : list of list of int
        Per obstacle, its collision pairs: all of them, those with moving links, those with the
        fixed links (on the universe joint, measured once here).
    margin : float
        The scene's ``r_safe + BROAD_PHASE_PAD``: a capped obstacle is exact at least up to it.
    """

    def __init__(
        self, model, data, geom_model, broad_model, obstacles, obstacle_geometry_ids, pairs_by_obstacle,
        moving_pairs, static_pairs, margin: float,
    ):  # fmt: skip
        self.model, self.data, self.geom_model = model, data, geom_model
        self._broad_model = broad_model
        self.obstacles, self.n_obstacles = tuple(obstacles), len(obstacles)
        self._obstacle_geometry_ids, self._pairs_by_obstacle = obstacle_geometry_ids, pairs_by_obstacle
        self._margin = margin
        # One GeometryData per obstacle with only that obstacle's pairs active: computeDistances
        # then returns the index of that obstacle's closest pair, so one Python read per
        # (configuration, obstacle) gives the minimum over links (reading every pair's result
        # costs ~0.3 us each: 78 reads for a Panda with 2 obstacles).
        self._gdatas = [_pair_data(geom_model, idx) for idx in moving_pairs]
        self._results = [gd.distanceResults for gd in self._gdatas]
        # Live element proxies: indexing a Python list costs ~0.1 us, the eigenpy vector ~2-4 us.
        self._result_lists = [list(res) for res in self._results]
        self._has_moving = np.array([bool(m) for m in moving_pairs], dtype=bool)
        self.static_d = self._static_distances(static_pairs)
        self.static_d.flags.writeable = False
        # arms engineer: obstacles whose Coal tests are costly (OcTree point clouds: ~10 us per link pair
        # for a yes/no test, ~0.5 ms per far distance; BVH meshes) enter the broad phase as their
        # bounding box (a superset: d(link, box) <= d(link, obstacle)), and get exact distances only
        # for link pairs within a cap (see _exact_capped).
        self.capped = tuple(getattr(ob, "distance_cap", None) for ob in obstacles)
        # A closed surface mesh has an inside that Coal's BVH distance does not see: such links get
        # the sign from a point-in-mesh test (see _exact_capped).
        self._inside_test = [
            ob.contains if isinstance(ob, Mesh) and not ob.convex and ob.closed else None for ob in obstacles
        ]
        self.has_inside_test = any(t is not None for t in self._inside_test)
        self._proxy_datas = [
            _pair_data(broad_model, idx) if c is not None else None for idx, c in zip(moving_pairs, self.capped)
        ]
        # Parent joint of the robot geometry of every collision pair (for the distance gradient).
        self._pair_joint = [geom_model.geometryObjects[cp.first].parentJoint for cp in geom_model.collisionPairs]
        # Per joint, the velocity columns that move it (its support): a joint Jacobian from data.J.
        self._support_columns = np.zeros((model.njoints, model.nv))
        for j in range(1, model.njoints):
            for i in model.supports[j]:
                if i > 0:
                    iv, nv = model.joints[i].idx_v, model.joints[i].nv
                    self._support_columns[j, iv : iv + nv] = 1.0

    @property
    def margin(self) -> float:
        """The least distance up to which a capped obstacle is exact (m), fixed at construction."""
        return self._margin

    def _static_distances(self, static_pairs) -> np.ndarray:
        """Distance of every obstacle to the robot's fixed (universe-joint) geometry, +inf if none."""
        static_d = np.full(self.n_obstacles, np.inf)
        gd0 = _pair_data(self.geom_model, [k for sta in static_pairs for k in sta])
        pin.computeDistances(self.model, self.data, self.geom_model, gd0, pin.neutral(self.model))
        for o, sta in enumerate(static_pairs):
            if sta:
                static_d[o] = min(gd0.distanceResults[k].min_distance for k in sta)
        return static_d

    def to_obstacle(self, Q: np.ndarray, rows: np.ndarray, o: int, cap: float | None = None) -> np.ndarray:
        """Minimum over links of the signed distance to obstacle ``o`` for the given rows of Q (B, nq).

        ``cap``: for a capped obstacle (a mesh, a point cloud), the distance up to which it is exact
        (at least :attr:`margin`); ignored for the others.
        """
        if not self._has_moving[o]:
            return np.full(len(rows), self.static_d[o])
        if self.capped[o] is not None:
            return np.minimum(self._exact_capped(Q[rows], o, max(cap, self._margin)), self.static_d[o])
        model, data, gm = self.model, self.data, self.geom_model
        gd, res, cd = self._gdatas[o], self._results[o], pin.computeDistances
        # The 5-argument computeDistances does FK + placements + distances in one Python call.
        d = np.fromiter((res[cd(model, data, gm, gd, q)].min_distance for q in Q[rows]), dtype=float, count=len(rows))
        failed = ~(d > _EPA_FAILURE)
        if failed.any():
            d[failed] = self._retry(Q[rows[failed]], o)
        return np.minimum(d, self.static_d[o], out=d)

    def _exact_capped(self, Q: np.ndarray, o: int, cap: float) -> np.ndarray:
        """Distances to obstacle ``o`` that are exact below ``cap`` and ``cap`` above it (arms engineer).

        Per configuration: one ``computeCollisions`` against the obstacle's bounding box at
        ``security_margin = cap`` (cheap) picks the link pairs that may come within ``cap``; Coal's
        test on the real geometry (``d < cap``) confirms them, and only those get an exact
        distance. A distance <= 0 is contact: Coal's OcTree distance deep in occupied voxels can
        read ~0 of either sign, so contact is reported as at most -1e-12, never as clear.
        """
        self._set_capped_margin(o, cap)
        return np.array([self._capped_closest(q, o, cap)[0] for q in Q]).reshape(len(Q))

    def _set_capped_margin(self, o: int, cap: float) -> None:
        gd, pd = self._gdatas[o], self._proxy_datas[o]
        for k in self._pairs_by_obstacle[o]:
            gd.collisionRequests[k].security_margin = cap
            pd.collisionRequests[k].security_margin = cap

    def _capped_closest(self, q, o: int, cap: float):
        """``(d, k, normal, witness on the link, sign)`` of the closest link pair of capped obstacle ``o``
        (``k`` None when none is within ``cap``: then ``d = cap``). ``sign`` is -1 where the distance
        was negated because the link is inside a closed mesh. Margins set by _set_capped_margin."""
        model, data, gm, gd = self.model, self.data, self.geom_model, self._gdatas[o]
        pin.computeCollisions(model, data, self._broad_model, self._proxy_datas[o], q, False)  # bounding boxes
        proxy = self._proxy_datas[o].collisionResults
        near = [k for k in self._pairs_by_obstacle[o] if self._pair_joint[k] and proxy[k].isCollision()]
        best = (cap, None, None, None, 1.0)
        if not near:
            return best
        contains = self._inside_test[o]
        pin.updateGeometryPlacements(model, data, gm, gd)
        found, probes = [], []  # (d, k, normal, witness); points to test for the mesh's inside
        for k in near:
            if pin.computeCollision(gm, gd, k):
                res = pin.computeDistance(gm, gd, k)
                d = res.min_distance
                p1 = np.array(res.getNearestPoint1())
                found.append([d if d > 1e-12 else min(d, -1e-12), k, np.array(res.normal), p1])
                probes.append(p1 if d > 1e-12 else None)  # a positive distance may be from the inside
            elif contains is not None:
                # Farther than cap from the surface, inside the bounding box: inside the mesh? (its origin)
                found.append([None, k, None, None])
                probes.append(np.array(gd.oMg[gm.collisionPairs[k].first].translation))
        if not found:
            return best
        signs = np.ones(len(found))
        if contains is not None:
            test = [i for i, p_ in enumerate(probes) if p_ is not None]
            if test:  # one point-in-mesh call for all the candidates of this configuration
                inside = contains(np.array([probes[i] for i in test]))
                signs[[i for i, hit in zip(test, inside) if hit]] = -1.0
        for (d, k, normal, p1), sign in zip(found, signs):
            if d is None:
                if sign > 0:
                    continue
                res = pin.computeDistance(gm, gd, k)
                d, normal, p1 = res.min_distance, np.array(res.normal), np.array(res.getNearestPoint1())
            d = sign * d  # a link clear of the surface but on its inside: wholly inside the mesh
            if d < best[0]:
                best = (d, k, normal, p1, sign)
        return best

    def _retry(self, Q: np.ndarray, o: int) -> np.ndarray:
        """Recompute distances where EPA failed (Coal then returns -DBL_MAX) with looser tolerances.

        Not seen in 60,000 random Panda/UR5/paper-arm configurations at Coal's default
        tolerances, but a -1e308 penalty would wreck a swarm, so it is handled. If EPA still
        fails, the penetration is reported as the obstacle's bounding radius (its deepest possible
        value for a point inside it) with a RuntimeWarning.
        """
        gd, res = self._gdatas[o], self._results[o]
        saved = [(r.epa_tolerance, r.gjk_tolerance, r.epa_max_iterations) for r in gd.distanceRequests]
        for r in gd.distanceRequests:
            r.epa_tolerance, r.gjk_tolerance, r.epa_max_iterations = 1e-4, 1e-6, 1000
        try:
            d = np.array(
                [res[pin.computeDistances(self.model, self.data, self.geom_model, gd, q)].min_distance for q in Q]
            )
        finally:
            for r, (e, g, it) in zip(gd.distanceRequests, saved):
                r.epa_tolerance, r.gjk_tolerance, r.epa_max_iterations = e, g, it
        bad = ~(d > _EPA_FAILURE)
        if bad.any():
            geom = self.geom_model.geometryObjects[self._obstacle_geometry_ids[o]].geometry
            geom.computeLocalAABB()
            warnings.warn(
                f"Coal's EPA failed for {int(bad.sum())} configuration(s) against "
                f"{describe_obstacle(self.obstacles[o], o)}; "
                "their distance is set to minus the obstacle's bounding radius",
                RuntimeWarning,
                stacklevel=3,
            )
            d[bad] = -float(geom.aabb_radius)
        return d

    def penetration_gradient(self, Qb: np.ndarray, flags: np.ndarray, margin: float, bounded: bool):
        """Penetration ``max(0, margin - d)`` and its gradient for the (configuration, obstacle) pairs ``flags``.

        The computation of :meth:`CollisionScene.penetration_gradient` once the scene has chosen the
        pairs to measure (the others are zero). Returns ``pen (B, O)``, ``grad (B, O, nv)`` and, when
        ``bounded``, the distance lower bounds of the measured pairs ``(B, O)`` (``+inf`` elsewhere;
        else None) for the broad phase's Verlet list.
        """
        B, n_obs = Qb.shape[0], self.n_obstacles
        pen = np.zeros((B, n_obs))
        grad = np.zeros((B, n_obs, self.model.nv))
        dist = np.full((B, n_obs), np.inf) if bounded else None  # lower bounds of the measured pairs
        model, data, gm, cd = self.model, self.data, self.geom_model, pin.computeDistances
        # Gathered, then one vectorized product: per active pair its row's Jacobians (one copy of
        # data.J per configuration), the joint, the unit normal and the world witness point.
        where, jrow, joints, normals, points, row_jacs = [], [], [], [], [], []
        # Python scalars and lists in the loop: numpy indexing costs ~0.1-5 us per call, a read of
        # data.oMi or of a DistanceResult vector element ~2-5 us, and this loop runs once per measured
        # pair of every polish evaluation.
        static_d, has_moving, capped = self.static_d.tolist(), self._has_moving.tolist(), self.capped
        results = self._result_lists
        bs, os_ = np.nonzero(flags)
        d_all, d_lows = [], []
        last_b, q, jac_at = -1, None, -1

        def row_jacobian():  # index of this configuration's joint Jacobians (world frame) in row_jacs
            pin.computeJointJacobians(model, data, q)
            row_jacs.append(np.array(data.J))
            return len(row_jacs) - 1

        for b, o in zip(bs.tolist(), os_.tolist()):
            if b != last_b:
                last_b, q, jac_at = b, Qb[b], -1
            d = static_d[o]
            if has_moving[o] and capped[o] is not None:
                # arms engineer: meshes and point clouds measure only the link pairs near them (and
                # a closed mesh's inside flips the sign, hence the normal).
                cap = max(margin, BROAD_PHASE_PAD)
                self._set_capped_margin(o, cap)
                dm, k, normal, p1, sign = self._capped_closest(q, o, cap)
                if k is not None and dm < d:
                    d = dm
                    if dm < margin:
                        if jac_at < 0:
                            jac_at = row_jacobian()
                        where.append((b, o))
                        jrow.append(jac_at)
                        joints.append(self._pair_joint[k])
                        normals.append(sign * normal)
                        points.append(np.array(p1))
                d_low = min(d, cap) if k is None else d  # k None: no link within the cap
            elif has_moving[o]:
                k = cd(model, data, gm, self._gdatas[o], q)
                r = results[o][k]
                dm = r.min_distance
                if not dm > _EPA_FAILURE:
                    d = min(d, float(self._retry(q[None], o)[0]))  # no gradient from a failed EPA
                elif dm < d:
                    d = dm
                    if dm < margin:
                        if jac_at < 0:
                            jac_at = row_jacobian()
                        where.append((b, o))
                        jrow.append(jac_at)
                        joints.append(self._pair_joint[k])
                        # Copies: eigenpy returns views into the DistanceResult that the next query
                        # overwrites.
                        normals.append(np.array(r.normal))
                        points.append(np.array(r.getNearestPoint1()))
                d_low = d
            else:
                d_low = d
            d_all.append(d)
            d_lows.append(d_low)
        if bs.size:
            d_arr = np.array(d_all)
            pen[bs, os_] = np.where(d_arr < margin, margin - d_arr, 0.0)
            if dist is not None:
                dist[bs, os_] = d_lows
        if where:
            # data.J holds every joint's column in the world frame; a pair's joint moves with the
            # columns of its support only (getJointJacobian's zeros). The witness point p moves
            # with J_p = J_v - [p]_x J_w (world-frame twist), so -dd/dq = J_v^T n + J_w^T (p x n).
            J = np.array(row_jacs)[jrow] * self._support_columns[joints][:, None, :]  # (K, 6, nv)
            n = np.array(normals)
            p = np.array(points)
            pxn = np.cross(p, n)
            g = np.einsum("kiv,ki->kv", J[:, :3], n) + np.einsum("kiv,ki->kv", J[:, 3:], pxn)  # = -dd/dq
            bi, oi = np.array(where).T
            grad[bi, oi] = g
        return pen, grad, dist
