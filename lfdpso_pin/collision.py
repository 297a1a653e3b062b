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
"""

from __future__ import annotations

import functools
import threading
import warnings

import coal
import numpy as np
import pinocchio as pin

from ._validation import as_array, check_positive
from .errors import LfdPsoError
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

#: Extra margin (m) of the batched broad phase over ``r_safe``. Coal's yes/no test and its distance
#: run GJK/EPA with tolerances of about 1e-6 (relative to shape size), so a pair whose exact
#: distance is just below ``r_safe`` could be called "clear" by a test at exactly ``r_safe``; 10 um
#: of padding covers that with a negligible number of extra exact evaluations.
BROAD_PHASE_PAD = 1e-5

# Coal reports an EPA failure as -DBL_MAX; no real penetration is anywhere near this deep.
_EPA_FAILURE = -1e100

#: Cap on the checks (waypoints + sub-steps) of :meth:`CollisionScene.check_path` with its default
#: ``k``: ``r_safe = 1e-9`` would otherwise ask for ~10^9 configurations (15 GiB, hours). 100,000
#: checks take ~0.3 s on the paper arm; the default ``r_safe = 1 mm`` plans need ~700.
MAX_PATH_CHECKS = 100_000
#: Configurations generated and checked at once by :meth:`CollisionScene.check_path` (under 1 MB).
CHECK_CHUNK = 4096


# ---------------------------------------------------------------------------- paths
def interpolate_path(Q, k: int) -> np.ndarray:
    """Insert ``k`` evenly spaced configurations between consecutive waypoints (linear in joints).

    Parameters
    ----------
    Q : array_like, (..., N, nq)
        One path (N, nq) or a batch of them, e.g. a swarm's trajectories (S, N, nq).
    k : int >= 0

    Returns
    -------
    ndarray, (..., (N - 1) * (k + 1) + 1, nq)
        Waypoint ``n`` is row ``n * (k + 1)``.
    """
    Q = as_array(Q, "Q")
    if Q.ndim < 2:
        raise LfdPsoError(f"Q must have shape (..., N, nq), got {Q.shape}")
    k = int(check_positive(k, "k", integer=True, minimum=0))
    N, nq = Q.shape[-2:]
    if N < 2 or k == 0:
        return Q.copy()
    s = (np.arange(k + 1) / (k + 1))[:, None]
    a, b = Q[..., :-1, None, :], Q[..., 1:, None, :]
    seg = a + s * (b - a)  # (..., N-1, k+1, nq)
    seg = seg.reshape(*Q.shape[:-2], (N - 1) * (k + 1), nq)
    return np.concatenate([seg, Q[..., -1:, :]], axis=-2)


# ---------------------------------------------------------------------------- scene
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
    obstacle's distance (the scenes here, and the moving spheres of :mod:`lfdpso_pin._spacetime`).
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


class CollisionScene:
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

    Notes
    -----
    Configurations are not checked against the joint limits (the swarm may explore beyond them;
    limits are a separate fitness concern). One scene may be used from several threads: its public
    queries run under a re-entrant lock, one at a time.
    """

    def __init__(
        self, robot, obstacles, *, r_safe: float = 0.001, nthreads: int | None = None, keep_meshes: bool = False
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
        (checked in ``tests/test_collision.py``).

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
        whatever was computed before.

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
        return pen.reshape(*lead, n_obs), grad.reshape(*lead, n_obs, self.model.nv)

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

    # ------------------------------------------------------------------ swept motion
    @property
    def reach(self) -> np.ndarray:
        """Per-joint lever arm bound ``reach_j`` (m/rad for revolute joints, 1 for prismatic), (nq,).

        ``reach_j`` bounds the distance from joint j's axis to any point of the collision
        geometry moved by joint j, for every configuration: the distance to the axis is at most
        the distance to the joint origin, and by the triangle inequality along the kinematic
        chain that is at most the sum of the joint-placement offsets from j to the geometry's
        joint (plus the full stroke of any prismatic joint in between), plus
        ``|placement translation + R * aabb_center| + aabb_radius`` of the geometry (the sphere
        around its local bounding box). Configuration independent, hence conservative.
        """
        if self._reach is None:
            self._reach = self._compute_reach()
        return self._reach

    def _has_reach(self) -> bool:
        """Whether :attr:`reach` exists (1-dof revolute and prismatic joints with finite strokes)."""
        if self._reach is None and self._reach_error is None:
            try:
                self._reach = self._compute_reach()
            except LfdPsoError as e:
                self._reach_error = e
        return self._reach is not None

    def _compute_reach(self) -> np.ndarray:
        model = self.model
        kinds = []
        for j in range(1, model.njoints):
            s = model.joints[j].shortname()
            if model.nvs[j] != 1:
                kinds.append(None)
            elif s.startswith("JointModelRUB"):  # continuous: a revolute joint without limits
                kinds.append("R")
            elif s.startswith("JointModelR") and not s.startswith("JointModelRUB"):
                kinds.append("R")
            elif s.startswith("JointModelP") and not s.startswith("JointModelPlanar"):
                kinds.append("P")
            else:
                kinds.append(None)
        for j, kind in enumerate(kinds, start=1):
            if kind is None:
                raise LfdPsoError(
                    f"joint {model.names[j]!r} ({model.joints[j].shortname()}) is not a "
                    "1-dof revolute or prismatic joint: no sub-step bound"
                )
        # Offset from a joint's parent frame to its own origin, including a prismatic stroke.
        hop = np.zeros(model.njoints)
        for j in range(1, model.njoints):
            hop[j] = np.linalg.norm(model.jointPlacements[j].translation)
            if kinds[j - 1] == "P":
                i = model.idx_qs[j]
                stroke = max(abs(model.lowerPositionLimit[i]), abs(model.upperPositionLimit[i]))
                if not np.isfinite(stroke):
                    raise LfdPsoError(f"prismatic joint {model.names[j]!r} has infinite limits: no sub-step bound")
                hop[j] += stroke
        reach_joint = np.zeros(model.njoints)
        for gid in self.robot_geometry_ids:
            go = self.geom_model.geometryObjects[gid]
            geom = go.geometry
            geom.computeLocalAABB()
            c = np.asarray(geom.aabb_center, dtype=float)
            r_g = float(geom.aabb_radius)
            if not (np.all(np.isfinite(c)) and np.isfinite(r_g) and r_g >= 0):
                raise LfdPsoError(f"geometry {go.name!r} has no finite bounding box")
            pl = go.placement
            extent = float(np.linalg.norm(pl.translation + pl.rotation @ c)) + r_g
            # Walk to the root, accumulating the chain length from each ancestor to the geometry.
            j, chain = go.parentJoint, extent
            while j > 0:
                reach_joint[j] = max(reach_joint[j], chain)
                chain += hop[j]
                j = model.parents[j]
        reach = np.empty(model.nv)  # per joint angle
        for j in range(1, model.njoints):
            reach[model.idx_vs[j]] = 1.0 if kinds[j - 1] == "P" else reach_joint[j]
        return reach

    def swept_bound(self, Q) -> np.ndarray:
        """Bound on how far any geometry point moves along each straight joint-space segment, (N-1,).

        ``sum_j |q[n+1]_j - q[n]_j| * reach_j``: a point's velocity is
        ``sum_j qdot_j (axis_j x (p - o_j))`` (revolute) or ``qdot_j axis_j`` (prismatic), so its
        speed is at most ``sum_j |qdot_j| reach_j`` and the path length over the segment at most
        the sum above.
        """
        return np.abs(np.diff(self._angles(Q), axis=0)) @ self.reach

    def substeps_for(self, Q, step: float | None = None) -> int:
        """Sub-steps per segment so that no geometry point moves more than ``step`` between checks.

        Parameters
        ----------
        Q : array_like, (N, nq)
            Waypoints.
        step : float, optional
            Maximum displacement between consecutive checks; ``r_safe`` by default.

        Returns
        -------
        int
            ``k = max_n ceil(D_n / step) - 1`` (>= 0), with ``D_n`` from :meth:`swept_bound`:
            ``k`` interior checks split each segment into ``k + 1`` equal parts of at most ``step``.
            Not capped: :meth:`check_path` caps it (``max_checks``).

        Raises
        ------
        LfdPsoError
            If ``step`` is not > 0 (``r_safe = 0`` needs an explicit ``step``).
        """
        step = self.r_safe if step is None else step
        step = check_positive(step, "step (r_safe when not given)")
        D = self.swept_bound(Q)
        if D.size == 0:
            return 0
        ratio = D.max() / step
        if not np.isfinite(ratio):  # a denormal step
            raise LfdPsoError(f"step {step!r} is too small: the sub-step count overflows")
        return max(int(np.ceil(ratio - 1e-12)) - 1, 0)

    def _path_substeps(self, Q: np.ndarray, k, max_checks) -> tuple[int, bool]:
        """``(k, capped)`` of :meth:`check_path` for angles ``Q`` (its ``k`` and ``max_checks`` rules)."""
        if Q.shape[0] == 0:
            raise LfdPsoError("Q must hold at least one waypoint")
        max_checks = int(check_positive(max_checks, "max_checks", integer=True))
        N = Q.shape[0]
        if k is not None:
            return int(check_positive(k, "k", integer=True, minimum=0)), False
        k_max = max((max_checks - 1) // max(N - 1, 1) - 1, 0)
        k = k_max if self.r_safe == 0 else self.substeps_for(Q)
        return min(k, k_max), bool(k > k_max or self.r_safe == 0)

    def path_clear(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> bool:
        """``check_path(Q, k, max_checks=max_checks)["collision_free"]``, the verdict alone, sooner.

        The same configurations are judged (waypoints, and ``k`` sub-steps per segment chosen by
        the same rule) by the same exact distances, but only the verdict is sought, so most
        sub-steps are proven clear without being tested, and the test stops at the first contact.
        Conservative advancement: the exact distance ``d`` of a sub-step proves the next
        ``floor((d - BROAD_PHASE_PAD) / delta)`` sub-steps clear, where ``delta`` (the segment's
        :meth:`swept_bound` over ``k + 1``) bounds how far any point moves between two sub-steps;
        the sub-step after them gets its exact distance, one batched call per round over every
        segment still open. :meth:`check_path` must also find the minimum distance and count the
        contacts, so it tests every sub-step that could lower the minimum. Measured on a
        MotionBenchMaker table scene (Panda hulls, 12 objects, k = 271): a clear plan that ends
        1 mm from the object it grasps 0.135 s -> 0.05 s (174 distances instead of 1654 yes/no
        tests); perturbed copies in contact 1.1 s -> 0.02 s. Use it to reject candidates; the plan
        that is kept gets :meth:`check_path`.

        Parameters
        ----------
        Q, k, max_checks
            As :meth:`check_path`.

        Returns
        -------
        bool
        """
        Q = self._angles(Q)
        k, _ = self._path_substeps(Q, k, max_checks)
        W = self.distances(Q)
        way_clr = W.min(axis=1) if self.n_obstacles else np.full(len(Q), np.inf)
        if (way_clr < 0.0).any():
            return False
        if Q.shape[0] < 2 or k == 0 or not self.n_obstacles:
            return True
        return not self._advance(Q, W, k + 1, exact_min=False)[1].any()

    @_locked
    def _advance(self, Q: np.ndarray, W: np.ndarray, m: int, exact_min: bool) -> tuple[float, np.ndarray]:
        """Conservative advancement along the sub-steps of every segment at once.

        A sub-step's exact distance ``d`` proves the next ``floor((d - thr) / delta)`` sub-steps
        at least ``thr`` away (no point moves more than ``delta = D_n / m`` between two sub-steps,
        ``D_n`` the segment's :meth:`swept_bound`, and a distance changes no faster than the points
        move); the sub-step after them gets its exact distance. The end waypoint's distance proves
        the last sub-steps the same way. Each round is one batched distance call over the segments
        still open; a segment stops at its first sub-step in contact. ``thr`` is ``BROAD_PHASE_PAD``
        for the verdict, and ``max(minimum so far, 0) + BROAD_PHASE_PAD`` with ``exact_min``: then
        no skipped sub-step can be in contact or lower the minimum. ``W`` (N, O) are the waypoints'
        distances to each obstacle: an obstacle whose two bounds cannot come below the first
        ``thr`` anywhere on a segment (``(W[n, o] + W[n + 1, o] - D_n) / 2 >= thr``) is not
        computed there at all (most of a scene is far from most segments).

        Returns
        -------
        minimum : float
            Over the waypoints and the sub-steps whose distance was computed (with ``exact_min`` and
            no contact: the exact minimum over every sub-step).
        contact : ndarray of bool, (N - 1,)
            Segments with a waypoint in contact, or a sub-step found in contact (the verdict alone:
            the first found stops the advancement).
        """
        pad, way_clr = BROAD_PHASE_PAD, W.min(axis=1)
        best = float(way_clr.min())
        contact = (way_clr[:-1] < 0.0) | (way_clr[1:] < 0.0)
        D = self.swept_bound(Q)
        delta = D / m
        # Per segment and obstacle: may it come below thr (its lowest bound on the segment)?
        near = 0.5 * (W[:-1] + W[1:] - D[:, None]) < (max(best, 0.0) if exact_min else 0.0) + pad

        def steps(dist, dlt, thr):  # sub-steps that dist proves at least thr away
            with np.errstate(divide="ignore", invalid="ignore"):
                n = np.where(dlt > 0, np.floor((dist - thr) / dlt), m)
            return np.clip(np.nan_to_num(n, nan=0.0, posinf=m, neginf=0.0), 0, m).astype(np.int64)

        n_open = np.flatnonzero(~contact)
        j, d = np.zeros(n_open.size, dtype=np.int64), way_clr[n_open]
        while n_open.size:
            thr = (max(best, 0.0) if exact_min else 0.0) + pad
            j = j + steps(d, delta[n_open], thr) + 1
            keep = j < m - steps(way_clr[n_open + 1], delta[n_open], thr)
            n_open, j = n_open[keep], j[keep]
            if not n_open.size:
                break
            a, b = Q[n_open], Q[n_open + 1]
            rows = self._as_batch(a + (j / m)[:, None] * (b - a))[0]  # the same arithmetic as check_path
            d = np.full(n_open.size, np.inf)
            for o in np.flatnonzero(near[n_open].any(axis=0)):
                r = np.flatnonzero(near[n_open, o])
                d[r] = np.minimum(d[r], self._exact(rows, r, o, self._capped[o]))
            best = min(best, float(d.min()))
            hit = d < 0.0
            if hit.any():
                contact[n_open[hit]] = True
                if not exact_min:
                    break
                n_open, j, d = n_open[~hit], j[~hit], d[~hit]
        return best, contact

    def check_path(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> dict:
        """Check a joint path at its waypoints and at ``k`` linear sub-steps per segment.

        A plan is collision-free only when every waypoint and every sub-step is clear of true
        contact (``d >= 0``; no safety margin).

        Memory stays bounded whatever ``k`` is: the dense path is generated and checked in
        chunks of ``CHECK_CHUNK`` configurations, never materialized whole.

        Parameters
        ----------
        Q : array_like, (N, nq)
        k : int, optional
            Sub-steps per segment; by default :meth:`substeps_for` (``step = r_safe``), capped so
            that the path has at most ``max_checks`` checks (``k_capped`` then says so). With
            ``r_safe = 0`` no finite ``k`` bounds the motion between checks: the cap is used.
            An explicit ``k`` is honoured as given (its cost is the caller's choice).
        max_checks : int, default MAX_PATH_CHECKS
            Cap on waypoints + sub-steps for the default ``k``. A capped check stays exact at
            every configuration it checks, and ``certified`` still tells whether it proves the
            continuous motion clear (with the larger ``swept_step``).

        Returns
        -------
        dict
            ``collision_free`` (bool), ``colliding_waypoints`` ((N,) bool), ``colliding_substeps``
            (int, sub-steps in contact, waypoints excluded), ``colliding_segments`` ((N-1,) bool,
            a waypoint or sub-step of the segment in contact, its end points included),
            ``min_distance`` (float, over all checks and obstacles; exact unless a waypoint is in
            contact, then the deepest waypoint or sub-step near the contact boundary: negative,
            but not always the deepest), ``waypoint_clearance``
            ((N,)), ``k`` (int), ``k_capped`` (bool: the default ``k`` was reduced to fit
            ``max_checks``), ``swept_step`` (float, bound on any point's motion between
            consecutive checks) and ``certified`` (bool: ``min_distance > swept_step / 2``, which
            proves the continuous motion clear, since a point that moves at most ``swept_step``
            between two checks stays within ``swept_step / 2`` of where it was at one of them).
        """
        Q = self._angles(Q)
        k, capped = self._path_substeps(Q, k, max_checks)
        N = Q.shape[0]
        m = k + 1
        total = (N - 1) * m + 1  # row i: segment i // m at fraction (i % m) / m; the last row is Q[-1]
        # The waypoints get exact distances. A sub-step can only lower the minimum or be in contact
        # where its distance is below max(min waypoint clearance, 0) (the margin). No point of the
        # arm moves more than f * D_n from waypoint n to the sub-step at fraction f of segment n
        # (D_n: swept_bound), and a distance changes no faster than the points move, so a sub-step
        # with max(d_n - f D_n, d_n+1 - (1 - f) D_n) >= margin is skipped; Coal's batched yes/no
        # test at the margin (padded by BROAD_PHASE_PAD for GJK's tolerance) picks the rest, and
        # only those it flags get exact distances. The result equals the dense exact check
        # (tests/test_reliability.py) at a fraction of its cost: on a MotionBenchMaker box scene
        # (Panda meshes as convex hulls, 6 boxes and a can) one plan check took 11.7 s with exact
        # distances everywhere, 2.8 s with the yes/no test. A path deep in contact (an LfD through
        # a shelf) has thousands of sub-steps in contact: a second yes/no test at minus the pad
        # proves those in contact without their distances (their depths, 5.7k exact distances on
        # the box LfD, would cost 5 s more) once a waypoint is in contact; min_distance is then the
        # deepest of the waypoints and of the sub-steps near the contact boundary (negative, and
        # not always the deepest). Without a waypoint in contact it stays exact.
        W = self.distances(Q)
        way_clr = W.min(axis=1) if self.n_obstacles else np.full(N, np.inf)
        D = self.swept_bound(Q) if N > 1 else np.zeros(0)
        # A waypoint in contact belongs to both segments it ends and starts.
        seg_hit = (way_clr[:-1] < 0.0) | (way_clr[1:] < 0.0)
        n_sub_hit, min_d = 0, float(way_clr.min())
        way_contact = min_d < 0.0
        # The segments clear at both ends: conservative advancement (_advance) finds their exact
        # minimum from far fewer distances (a clear MotionBenchMaker plan ending 1 mm from the
        # object it grasps: 174 distances instead of 1654 yes/no tests, 0.135 s -> 0.05 s). Only the
        # segments in contact go on to the dense test below, which counts their sub-steps in
        # contact; the minimum is then negative, so the margin is the pad.
        contact = seg_hit.copy()
        if N > 1 and k > 0 and self.n_obstacles:
            min_d, contact = self._advance(Q, W, m, exact_min=True)
        margin = max(min_d, 0.0) + BROAD_PHASE_PAD
        for i0 in range(0, total, CHECK_CHUNK):
            if not contact.any():
                break
            i = np.arange(i0, min(i0 + CHECK_CHUNK, total))
            i = i[i % m != 0]  # sub-steps only; the waypoints are done
            if N < 2 or i.size == 0:
                continue
            n = np.minimum(i // m, N - 2)
            frac = (i - n * m) / m
            bound = np.maximum(way_clr[n] - frac * D[n], way_clr[n + 1] - (1.0 - frac) * D[n])
            keep = (bound < margin) & contact[n]
            i, n, frac = i[keep], n[keep], frac[keep]
            if i.size == 0:
                continue
            a, b = Q[n], Q[n + 1]
            # The same arithmetic as interpolate_path, a + (j / m) (b - a).
            dense = a + frac[:, None] * (b - a)
            # Deeper than the pad is contact without a distance; a distance is computed where the
            # sign is in doubt. Each yes/no test runs on the rows the other left (the deep test
            # first when a waypoint is in contact: most sub-steps then are).
            if way_contact:
                deep = self.in_collision(dense, margin=-BROAD_PHASE_PAD)
                near = deep.copy()
                near[~deep] = self.in_collision(dense[~deep], margin=margin)
            else:
                near = self.in_collision(dense, margin=margin)
                deep = near.copy()
                deep[near] = self.in_collision(dense[near], margin=-BROAD_PHASE_PAD)
            if not near.any():
                continue
            n_sub_hit += int(deep.sum())
            seg_hit[n[deep]] = True
            if deep.any() and not way_contact:  # the few deep sub-steps get their depths
                min_d = min(min_d, float(self.clearance(dense[deep]).min()))
            doubt = near & ~deep
            if doubt.any():
                clr = self.clearance(dense[doubt])
                min_d = min(min_d, float(clr.min()))
                hit = clr < 0.0
                n_sub_hit += int(hit.sum())
                seg_hit[n[doubt][hit]] = True
        way_hit = way_clr < 0.0
        swept = float(self.swept_bound(Q).max()) / m if N > 1 else 0.0
        return dict(
            collision_free=bool(not way_hit.any() and n_sub_hit == 0),
            colliding_waypoints=way_hit,
            colliding_substeps=n_sub_hit,
            colliding_segments=seg_hit,
            min_distance=min_d,
            waypoint_clearance=way_clr,
            k=k,
            k_capped=capped,
            swept_step=swept,
            certified=bool(min_d > swept / 2.0),
        )

    def __repr__(self) -> str:
        kinds = ", ".join(type(o).__name__ for o in self.obstacles) or "none"
        return (
            f"CollisionScene({self.robot.name!r}, {len(self.robot_geometry_ids)} link geometries, "
            f"obstacles: {kinds}, r_safe={self.r_safe:g} m)"
        )
