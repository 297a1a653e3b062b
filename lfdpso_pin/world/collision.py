"""Whole-arm obstacle distances with Pinocchio and Coal.

The paper checks only the end-effector point against spheres (eq. 13). A joint-space planner
moves the whole arm, so here every collision geometry of the robot is checked against every
obstacle, with Coal's signed distances (negative = penetration).

The obstacle types live in :mod:`lfdpso_pin.obstacles` (re-exported here). A
:class:`CollisionScene` copies the robot's collision objects into a new
:class:`pinocchio.GeometryModel`, adds one object per obstacle on the universe joint, and pairs
every robot geometry with every obstacle (no self pairs).

Cost model (measured on a 2-core machine): an exact distance needs forward kinematics, geometry
placements and one Coal call per (geometry, obstacle) pair, driven from Python for every
configuration. Pinocchio's batched ``computeCollisionsInParallel`` runs the same kinematics and a
yes/no Coal test per pair in C++ for a whole batch. The penalty ``max(0, R_safe - d)`` is zero
whenever ``d >= R_safe``, so :meth:`CollisionScene.penetration` first asks the batched test which
(configuration, obstacle) pairs come within ``R_safe`` and computes exact distances only for
those.

The scene is split by concern: its construction, exact distances and penetration gradients are
here; the batched yes/no queries (``near``, ``in_collision``, ``state_checker``) in the private
``_broad_phase``; the path checks (``reach``, ``swept_bound``, ``path_clear``, ``check_path``) in the
private ``_path_check``. Every method is :class:`CollisionScene`'s.
"""

from __future__ import annotations

import copy
import threading
import warnings

import coal
import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from .broad_phase import BROAD_PHASE_PAD, BroadPhase, _locked, _no_warm_start, _pair_data
from .compiled_path import CompiledPath, kernels_by_default
from .obstacles import (
    Box,
    Capsule,
    Cone,
    Cylinder,
    Mesh,
    Obstacle,
    PointCloud,
    Sphere,
    as_obstacles,
    describe_obstacle,
    obstacle_to_dict,
    read_points,
)
from .path_check import CHECK_CHUNK, MAX_PATH_CHECKS, PathChecks, interpolate_path  # noqa: F401 (re-exported)

__all__ = [
    "Sphere",
    "Box",
    "Capsule",
    "Cylinder",
    "Cone",
    "Mesh",
    "PointCloud",
    "Obstacle",
    "as_obstacles",
    "obstacle_to_dict",
    "read_points",
    "CollisionScene",
    "interpolate_path",
    "BROAD_PHASE_PAD",
]


# Coal reports an EPA failure as -DBL_MAX; no real penetration is anywhere near this deep.
_EPA_FAILURE = -1e100


# ---------------------------------------------------------------------------- paths


# ---------------------------------------------------------------------------- scene


class CollisionScene(BroadPhase, PathChecks):
    """Whole-arm signed distances between a robot and static obstacles.

    Parameters
    ----------
    robot : lfdpso_pin.robot.Robot
        Needs ``robot.collision_model``. Its model is used read-only; its geometry model is copied,
        never modified.
    obstacles : see :func:`as_obstacles`
    r_safe : float, default 0.001
        Safety distance ``R_safe`` >= 0 (m) of the penalty ``max(0, R_safe - d)`` (eq. 13, graded).
    nthreads : int, optional
        Threads of Pinocchio's batched collision call; 1 by default (on the shared 2-core machines
        2 threads measured slower than 1).
    keep_meshes : bool, default False
        Robot geometries that are still meshes (``coal.BVHModelBase``) are replaced by their convex
        hulls (~100x faster distances than against the meshes); ``True`` keeps the meshes (exact surfaces,
        about 2 ms per configuration on a UR5).
    kernels : bool, optional
        Run :meth:`penetration` and :meth:`penetration_gradient` (the fitness's queries) in the compiled
        kernels of :mod:`lfdpso_pin.kernels` when the robot and every obstacle are primitives (see
        :mod:`lfdpso_pin.world.compiled_path`); the verdicts (``distances``, ``in_collision``,
        ``path_clear``, ``check_path``) are Coal's either way. Default: on, unless the environment has
        ``LFDPSO_PIN_KERNELS=0``.

    Attributes
    ----------
    geom_model : pinocchio.GeometryModel
        Robot collision objects first (``robot_geometry_ids``), then one object per obstacle on
        joint 0 (``obstacle_geometry_ids``). Treat as read-only: the batched pools hold copies.
    geom_data : pinocchio.GeometryData
        Data of ``geom_model`` with every pair active (used by :meth:`pair_distances`).
    obstacles : list of obstacle objects
    pairs_by_obstacle : list of list of int
        Collision-pair indices of every obstacle.
    compiled : CompiledPath or None
        The compiled path of the fitness's queries, None when the scene keeps Coal for them.

    Notes
    -----
    Configurations are not checked against the joint limits (the swarm may explore beyond them;
    limits are a separate fitness concern). One scene may be used from several threads: its public
    queries run under a re-entrant lock, one at a time.
    """

    def __init__(
        self,
        robot,
        obstacles,
        *,
        r_safe: float = 0.001,
        nthreads: int | None = None,
        keep_meshes: bool = False,
        kernels: bool | None = None,
    ):
        if getattr(robot, "collision_model", None) is None:
            raise LfdPsoError(f"robot {getattr(robot, 'name', robot)!r} has no collision model")
        obstacles = as_obstacles(obstacles)
        self.r_safe = float(check_positive(r_safe, "r_safe", minimum=0.0))
        self.nthreads = 1 if nthreads is None else int(check_positive(nthreads, "nthreads", integer=True))
        self._lock = threading.RLock()
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()  # our own, so the user's robot.data is left alone
        self.nq = robot.model.nq
        # Inputs are joint angles (nv) or configurations (nq); continuous joints make them differ
        # (arms engineer): angles are converted to configurations at the Pinocchio calls.
        self.nv = robot.model.nv
        self.obstacles = obstacles
        self.n_obstacles = len(obstacles)
        self.margin = self.r_safe + BROAD_PHASE_PAD
        gm, self.robot_geometry_ids = self._robot_geometry(robot, keep_meshes)
        self.obstacle_geometry_ids = self._add_obstacles(gm, obstacles)
        moving_pairs, static_pairs = self._pair_up(gm)
        self.geom_model = gm
        self.geom_data = gm.createData()
        _no_warm_start(self.geom_data)

        # One GeometryData per obstacle with only that obstacle's pairs active: computeDistances
        # then returns the index of that obstacle's closest pair, so one Python read per
        # (configuration, obstacle) gives the minimum over links (reading every pair's result
        # costs ~0.3 us each: 78 reads for a Panda with 2 obstacles).
        self._gdatas = [self._data_for(idx) for idx in moving_pairs]
        self._results = [gd.distanceResults for gd in self._gdatas]
        # Live element proxies: indexing a Python list costs ~0.1 us, the eigenpy vector ~2-4 us.
        self._result_lists = [list(res) for res in self._results]
        self._has_moving = np.array([bool(m) for m in moving_pairs], dtype=bool)
        self._static_d = self._static_distances(static_pairs)
        # arms engineer: obstacles whose Coal tests are costly (OcTree point clouds: ~10 us per link pair
        # for a yes/no test, ~0.5 ms per far distance; BVH meshes) enter the broad phase as their
        # bounding box (a superset: d(link, box) <= d(link, obstacle)), and get exact distances only
        # for link pairs within a cap (see _exact_capped).
        self._capped = [getattr(ob, "distance_cap", None) for ob in obstacles]
        # A closed surface mesh has an inside that Coal's BVH distance does not see: such links get
        # the sign from a point-in-mesh test (see _exact_capped).
        self._inside_test = [
            ob.contains if isinstance(ob, Mesh) and not ob.convex and ob.closed else None for ob in obstacles
        ]
        self._broad_model = (
            self._proxy_model(self.obstacle_geometry_ids) if any(c is not None for c in self._capped) else gm
        )
        self._proxy_datas = [
            self._data_for(idx, self._broad_model) if c is not None else None
            for idx, c in zip(moving_pairs, self._capped)
        ]
        # Batched yes/no tests on the moving pairs: one pool per obstacle at the broad-phase
        # margin, and one with all of them for in_collision (its margin is set on demand).
        self._obstacle_pools = [self._pool(idx, self.margin, self._broad_model) for idx in moving_pairs]
        self._obstacle_pool_margin = self.margin
        self._all_pool = self._pool([k for mov in moving_pairs for k in mov], 0.0)
        self._all_pool_margin = 0.0
        self._broad_all_pool = (
            self._all_pool
            if self._broad_model is gm
            else self._pool([k for mov in moving_pairs for k in mov], self.margin, self._broad_model)
        )
        self._any_moving = bool(self._has_moving.any())
        self._near_hit_fraction = 0.0  # of the last broad phase: decides its pre-pass (see _near)
        # Reference configurations and distance lower bounds of penetration_gradient (_bounded_pairs).
        self._dist_ref: tuple | None = None
        # Parent joint of the robot geometry of every collision pair (for the distance gradient).
        self._pair_joint = [gm.geometryObjects[cp.first].parentJoint for cp in gm.collisionPairs]
        # Per joint, the velocity columns that move it (its support): a joint Jacobian from data.J.
        self._support_columns = np.zeros((self.model.njoints, self.model.nv))
        for j in range(1, self.model.njoints):
            for i in self.model.supports[j]:
                if i > 0:
                    iv, nv = self.model.joints[i].idx_v, self.model.joints[i].nv
                    self._support_columns[j, iv : iv + nv] = 1.0
        self._reach = None
        self._reach_error: LfdPsoError | None = None
        kernels = kernels_by_default() if kernels is None else bool(kernels)
        self.compiled = CompiledPath.build(self) if kernels else None

    def coal_only(self) -> CollisionScene:
        """This scene with Coal for every query (no compiled path): it shares this scene's Coal objects
        and lock (a repair polish checks a plan the kernels passed with Coal's own distances)."""
        if self.compiled is None:
            return self
        other = copy.copy(self)
        other.compiled = None
        other._dist_ref = None  # the distance bounds of penetration_gradient are per scene object
        return other

    # ------------------------------------------------------------------ setup helpers
    @staticmethod
    def _robot_geometry(robot, keep_meshes: bool) -> tuple[pin.GeometryModel, list[int]]:
        """A new GeometryModel with copies of the robot's collision objects (meshes as convex hulls)."""
        gm = pin.GeometryModel()
        robot_ids = []
        for go in robot.collision_model.geometryObjects:
            g = go.copy()
            geom = go.geometry.clone()
            if isinstance(geom, coal.BVHModelBase) and not keep_meshes:
                geom.buildConvexHull(True, "Qt")
                geom = geom.convex
            g.geometry = geom
            gid = gm.addGeometryObject(g)
            if not go.disableCollision:
                robot_ids.append(gid)
        if not robot_ids:
            raise LfdPsoError(f"robot {robot.name!r} has no enabled collision geometry")
        return gm, robot_ids

    @staticmethod
    def _add_obstacles(gm: pin.GeometryModel, obstacles) -> list[int]:
        """One GeometryObject per obstacle on the universe joint, with a unique name."""
        taken = {go.name for go in gm.geometryObjects}
        obs_ids = []
        for i, ob in enumerate(obstacles):
            geom, placement = ob.to_coal()
            name = ob.name or f"obstacle_{i}"
            if name in taken:
                name = f"obstacle_{i}_{name}"
            taken.add(name)
            obs_ids.append(gm.addGeometryObject(pin.GeometryObject(name, 0, 0, placement, geom)))
        return obs_ids

    def _pair_up(self, gm: pin.GeometryModel) -> tuple[list[list[int]], list[list[int]]]:
        """Pair every robot geometry (first) with every obstacle (second); pair indices by obstacle."""
        self.pairs_by_obstacle: list[list[int]] = []
        moving_pairs: list[list[int]] = []
        static_pairs: list[list[int]] = []
        for oid in self.obstacle_geometry_ids:
            idx, mov, sta = [], [], []
            for gid in self.robot_geometry_ids:
                k = len(gm.collisionPairs)
                gm.addCollisionPair(pin.CollisionPair(gid, oid))
                idx.append(k)
                # Geometry on the universe joint (a base link) never moves: its distances are
                # constant, computed once here instead of in every configuration.
                (sta if gm.geometryObjects[gid].parentJoint == 0 else mov).append(k)
            self.pairs_by_obstacle.append(idx)
            moving_pairs.append(mov)
            static_pairs.append(sta)
        return moving_pairs, static_pairs

    def _static_distances(self, static_pairs) -> np.ndarray:
        """Distance of every obstacle to the robot's fixed (universe-joint) geometry, +inf if none."""
        static_d = np.full(self.n_obstacles, np.inf)
        gd0 = self._data_for([k for sta in static_pairs for k in sta])
        pin.computeDistances(self.model, self.data, self.geom_model, gd0, pin.neutral(self.model))
        for o, sta in enumerate(static_pairs):
            if sta:
                static_d[o] = min(gd0.distanceResults[k].min_distance for k in sta)
        return static_d

    def _proxy_model(self, obs_ids) -> pin.GeometryModel:
        """``geom_model`` with every capped obstacle replaced by its bounding box (arms engineer)."""
        gm = pin.GeometryModel()
        for gid, go in enumerate(self.geom_model.geometryObjects):
            g = go.copy()
            o = obs_ids.index(gid) if gid in obs_ids else None
            if o is not None and self._capped[o] is not None:
                geom = go.geometry
                geom.computeLocalAABB()
                lo, hi = np.asarray(geom.aabb_local.min_), np.asarray(geom.aabb_local.max_)
                pad = geom.getResolution() if isinstance(geom, coal.OcTree) else 1e-6  # voxels overhang points
                g.geometry = coal.Box(*(hi - lo + 2 * pad))
                g.placement = go.placement * pin.SE3(np.eye(3), 0.5 * (lo + hi))
            gm.addGeometryObject(g)
        for cp in self.geom_model.collisionPairs:
            gm.addCollisionPair(pin.CollisionPair(cp.first, cp.second))
        return gm

    def _data_for(self, active, gmodel=None) -> pin.GeometryData:
        """A GeometryData with only the pairs ``active`` switched on, without GJK warm start."""
        return _pair_data(gmodel or self.geom_model, active)

    def _pool(self, active, margin: float, gmodel=None):
        """A GeometryPool with only the pairs ``active`` switched on, at ``security_margin``."""
        pool = pin.GeometryPool(self.model, gmodel or self.geom_model, self.nthreads)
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

    def _as_batch(self, Q, name: str = "Q") -> tuple[np.ndarray, tuple[int, ...]]:
        """(..., nq) -> C-contiguous (B, nq) and the leading shape."""
        Q = as_array(Q, name)
        if Q.ndim and Q.shape[-1] == self.nv != self.nq:
            Q = self.robot.configuration(Q)
        if Q.ndim == 0 or Q.shape[-1] != self.nq:
            what = (
                "(last axis = the robot's nq)"
                if self.nq == self.nv
                else f"(joint angles) or (..., {self.nq}) (configurations)"
            )
            raise LfdPsoError(f"{name} must have shape (..., {self.nv}) {what}, got {Q.shape}")
        lead = Q.shape[:-1]
        return np.ascontiguousarray(Q.reshape(-1, self.nq)), lead

    def _angles(self, Q) -> np.ndarray:
        """A path (N, nv) of joint angles, or (N, nq) configurations unwrapped to angles (arms engineer)."""
        Q = as_array(Q, "Q", (None, None))
        if Q.shape[1] == self.nq != self.nv:
            return np.unwrap(self.robot.angles(Q), axis=0)
        return as_array(Q, "Q", (None, self.nv))

    # ------------------------------------------------------------------ exact distances
    def _exact(self, Q: np.ndarray, rows: np.ndarray, o: int, cap: float | None = None) -> np.ndarray:
        """Minimum over links of the signed distance to obstacle ``o`` for the given rows of Q."""
        if not self._has_moving[o]:
            return np.full(len(rows), self._static_d[o])
        if self._capped[o] is not None:
            return np.minimum(self._exact_capped(Q[rows], o, max(cap, self.margin)), self._static_d[o])
        model, data, gm = self.model, self.data, self.geom_model
        gd, res, cd = self._gdatas[o], self._results[o], pin.computeDistances
        # The 5-argument computeDistances does FK + placements + distances in one Python call.
        d = np.fromiter((res[cd(model, data, gm, gd, q)].min_distance for q in Q[rows]), dtype=float, count=len(rows))
        failed = ~(d > _EPA_FAILURE)
        if failed.any():
            d[failed] = self._retry(Q[rows[failed]], o)
        return np.minimum(d, self._static_d[o], out=d)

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
        for k in self.pairs_by_obstacle[o]:
            gd.collisionRequests[k].security_margin = cap
            pd.collisionRequests[k].security_margin = cap

    def _capped_closest(self, q, o: int, cap: float):
        """``(d, k, normal, witness on the link, sign)`` of the closest link pair of capped obstacle ``o``
        (``k`` None when none is within ``cap``: then ``d = cap``). ``sign`` is -1 where the distance
        was negated because the link is inside a closed mesh. Margins set by _set_capped_margin."""
        model, data, gm, gd = self.model, self.data, self.geom_model, self._gdatas[o]
        pin.computeCollisions(model, data, self._broad_model, self._proxy_datas[o], q, False)  # bounding boxes
        proxy = self._proxy_datas[o].collisionResults
        near = [k for k in self.pairs_by_obstacle[o] if self._pair_joint[k] and proxy[k].isCollision()]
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
            geom = self.geom_model.geometryObjects[self.obstacle_geometry_ids[o]].geometry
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

    @_locked
    def distances(self, Q) -> np.ndarray:
        """Signed distance from the arm to every obstacle: the minimum over link geometries.

        Parameters
        ----------
        Q : array_like, (..., nq)
            Configurations (one, a batch (B, nq), or trajectories (S, N, nq)).

        Returns
        -------
        ndarray, (..., O)
            Metres; negative means penetration (Coal's signed distance for primitives and convex
            hulls). Triangle meshes and point clouds (arms engineer): exact up to their
            ``distance_cap`` (5 cm) and reported as the cap beyond it; see :class:`Mesh` for what
            is signed.
        """
        Qb, lead = self._as_batch(Q)
        out = np.empty((Qb.shape[0], self.n_obstacles))
        rows = np.arange(Qb.shape[0])
        for o in range(self.n_obstacles):
            out[:, o] = self._exact(Qb, rows, o, self._capped[o])
        return out.reshape(*lead, self.n_obstacles)

    def clearance(self, Q) -> np.ndarray:
        """Minimum signed distance over obstacles, (...,); ``+inf`` when there are no obstacles."""
        d = self.distances(Q)
        return d.min(axis=-1) if self.n_obstacles else np.full(d.shape[:-1], np.inf)

    @_locked
    def pair_distances(self, q) -> np.ndarray:
        """Signed distance of every (robot geometry, obstacle) pair for one configuration, (O, G).

        For diagnostics (which link is closest); slow path.
        """
        q = self._as_batch(as_array(q, "q", (None,)), "q")[0][0]
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        res = self.geom_data.distanceResults
        return np.array([[res[k].min_distance for k in idx] for idx in self.pairs_by_obstacle]).reshape(
            self.n_obstacles, len(self.robot_geometry_ids)
        )

    @_locked
    def penetration(self, Q) -> np.ndarray:
        """Penetration into the safety zone, ``max(0, r_safe - d)``, per configuration and obstacle.

        Computed in two phases: a batched broad phase (:meth:`near`) flags the (configuration,
        obstacle) pairs where some link is closer than ``r_safe + BROAD_PHASE_PAD``, and exact
        distances are computed only for those; all other entries are 0.

        Why this is exact: an unflagged pair has every link at distance ``d >= r_safe + pad``
        (the broad phase is Coal's own test of ``d < margin``, applied per geometry pair, never
        an approximation by bounding volumes), hence ``max(0, r_safe - d) = 0`` for it, which is
        what is returned. The pad only absorbs the GJK/EPA tolerance (~1e-6) between Coal's
        yes/no test and its distance. Links on the universe joint (a fixed base) are measured
        once, exactly, at construction; one within the margin flags every configuration for
        that obstacle. The result equals the brute-force loop over every configuration
        (checked in ``tests/test_collision.py``). With a :attr:`compiled` path the whole batch runs in
        the compiled kernels instead (same values where they are analytic; see
        :mod:`lfdpso_pin.world.compiled_path`).

        Parameters
        ----------
        Q : array_like, (..., nq)

        Returns
        -------
        ndarray, (..., O)
            Metres, >= 0. For a graded obstacle term over trajectories P (S, N, nq):
            ``scene.penetration(P[:, 1:-1]).sum(axis=(1, 2))``.
        """
        Qb, lead = self._as_batch(Q)
        if self.compiled is not None:
            return self.compiled.penetration(Qb).reshape(*lead, self.n_obstacles)
        out = np.zeros((Qb.shape[0], self.n_obstacles))
        flags = self._near(Qb)
        for o in range(self.n_obstacles):
            rows = np.flatnonzero(flags[:, o])
            if rows.size:
                # Only distances below the margin matter here: capped obstacles measure just those pairs.
                out[rows, o] = np.maximum(self.r_safe - self._exact(Qb, rows, o, self.margin), 0.0)
        return out.reshape(*lead, self.n_obstacles)

    @_locked
    def penetration_gradient(self, Q, margin: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Penetration ``max(0, margin - d)`` per configuration and obstacle, and its gradient in q.

        ``d`` is the arm's signed distance to the obstacle (the minimum over links, as in
        :meth:`distances`). Where the penetration is positive its gradient is ``-dd/dq`` of the
        closest (link, obstacle) pair: with Coal's witness point ``p`` on the link, the unit
        normal ``n`` from the link towards the obstacle and the world-aligned Jacobian
        ``J = [J_v; J_w]`` of the link's joint at its origin ``o``, the point moves with
        ``J_p = J_v - [p - o]_x J_w``, so ``dd/dq = -n^T J_p = -(J_v^T n + J_w^T ((p - o) x n))``.
        It is the gradient of ``d`` wherever the closest pair is unique and the witness points
        are unique (convex shapes apart or penetrating); at a switch of the closest link it is
        one of the one-sided gradients. The fixed base contributes a constant (zero gradient).
        Only the pairs that may come within ``margin`` are computed exactly: those whose distance
        lower bound from the previous calls on a batch of the same shape does not clear them
        (a Verlet list, see :meth:`_bounded_pairs`; a polish's line search moves little), or,
        without a :attr:`reach`, those the broad phase flags, as in :meth:`penetration`. Either
        way the result is that of an exact distance for every pair: the same, bit for bit,
        whatever was computed before. With a :attr:`compiled` path the whole batch runs in the
        compiled kernels (the witness point and normal of the closest pair, the Jacobian from the
        kernels' own FK), and Coal answers only the entries they give no value for.

        Parameters
        ----------
        Q : array_like, (..., nq)
        margin : float, optional
            ``r_safe`` by default; a larger value makes a local optimizer keep a buffer.

        Returns
        -------
        penetration : ndarray, (..., O)
            Metres, >= 0.
        gradient : ndarray, (..., O, nq)
            Of the penetration with respect to the joint angles (tangent space, nv).
        """
        Qb, lead = self._as_batch(Q)
        margin = self.r_safe if margin is None else float(check_positive(margin, "margin", minimum=0.0))
        if self.compiled is not None:
            pen, grad = self.compiled.penetration_gradient(Qb, margin)
        else:
            pen, grad = self._coal_penetration_gradient(Qb, margin)
        return pen.reshape(*lead, self.n_obstacles), grad.reshape(*lead, self.n_obstacles, self.model.nv)

    def _coal_penetration_gradient(self, Qb: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`penetration_gradient` by Coal, on configurations (B, nq): (B, O) and (B, O, nv)."""
        B, n_obs = Qb.shape[0], self.n_obstacles
        pen = np.zeros((B, n_obs))
        grad = np.zeros((B, n_obs, self.model.nv))
        # Pairs to measure: those a Verlet bound cannot clear, or without one those the broad phase flags.
        # The bounds are kept for batches of a polish's size only (memory stays bounded: at most
        # CHECK_CHUNK rows of references).
        bounded = self.nq == self.nv and B <= CHECK_CHUNK and self._has_reach()
        need, travel = self._bounded_pairs(Qb, margin + BROAD_PHASE_PAD) if bounded else (None, None)
        if need is not None:
            flags = need
        elif bounded:
            flags = np.ones((B, n_obs), dtype=bool)  # a new reference: every pair measured once
        else:
            flags = self._near(Qb, margin + BROAD_PHASE_PAD)
        dist = np.full((B, n_obs), np.inf) if bounded else None  # lower bounds of the measured pairs
        model, data, gm, cd = self.model, self.data, self.geom_model, pin.computeDistances
        # Gathered, then one vectorized product: per active pair its row's Jacobians (one copy of
        # data.J per configuration), the joint, the unit normal and the world witness point.
        where, jrow, joints, normals, points, row_jacs = [], [], [], [], [], []
        # Python scalars and lists in the loop: numpy indexing costs ~0.1-5 us per call, a read of
        # data.oMi or of a DistanceResult vector element ~2-5 us, and this loop runs once per measured
        # pair of every polish evaluation.
        static_d, has_moving, capped = self._static_d.tolist(), self._has_moving.tolist(), self._capped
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
        if dist is not None:
            self._update_bounds(Qb, need, travel, dist)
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
        return pen, grad

    def __repr__(self) -> str:
        kinds = ", ".join(type(o).__name__ for o in self.obstacles) or "none"
        return (
            f"CollisionScene({self.robot.name!r}, {len(self.robot_geometry_ids)} link geometries, "
            f"obstacles: {kinds}, r_safe={self.r_safe:g} m)"
        )
