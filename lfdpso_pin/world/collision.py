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

The scene is built here and delegates to three objects it owns, each given what it needs: its
exact distances and their gradients (``scene.exact``, :class:`~lfdpso_pin.world.distances.ExactDistances`),
the batched yes/no queries (``scene.broad_phase``, :class:`~lfdpso_pin.world.broad_phase.BroadPhase`)
and the path checks (``scene.path_checker``, :class:`~lfdpso_pin.world.path_check.PathChecker`). Its
settings are read-only: :meth:`CollisionScene.with_settings` gives a scene with others.
"""

from __future__ import annotations

import math
import threading

import coal
import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from . import attached
from .broad_phase import BROAD_PHASE_PAD, BroadPhase, _locked, _no_warm_start
from .compiled_path import CompiledPath, kernels_by_default
from .distances import ExactDistances
from .hull_bounds import HullBounds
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
    obstacle_to_dict,
    read_points,
)
from .path_check import CHECK_CHUNK, MAX_PATH_CHECKS, PathChecker, interpolate_path  # noqa: F401 (re-exported)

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


# ---------------------------------------------------------------------------- building the geometry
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


def _allowed_set(robot, obstacles, allowed) -> set[tuple[str, str]]:
    """The (link, obstacle name) pairs allowed to touch, checked: ``allowed`` names links of the
    robot (or objects attached to it) and obstacles by name or by MoveIt object id (the shapes ``id/k``
    of a composite)."""
    links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
    links |= {a.name for a in getattr(robot, "attached", ())}
    names = [ob.name or f"obstacle_{i}" for i, ob in enumerate(obstacles)]
    out = set()
    for entry in allowed or ():
        if isinstance(entry, str) or len(entry) != 2:
            raise LfdPsoError(f"allowed_collisions: each entry is a (link, object) pair, got {entry!r}")
        link, obj = (str(x) for x in entry)
        if link not in links:
            raise LfdPsoError(
                f"allowed_collisions: {link!r} is not a link of {robot.name!r}; its links: {', '.join(sorted(links))}"
            )
        hit = [n for n in names if n == obj or n.startswith(obj + "/")]
        if not hit:
            raise LfdPsoError(f"allowed_collisions: no obstacle named {obj!r}; obstacles: {', '.join(names[:20])}")
        out.update((link, n) for n in hit)
    return out


def _pair_up(gm: pin.GeometryModel, robot_ids, obstacle_ids, owners=(), allowed=frozenset()) -> tuple:
    """Pair every robot geometry (first) with every obstacle (second), but those of a link (``owners``: per
    robot geometry, its link's or attached object's name) allowed to touch the obstacle: the pair indices of
    every obstacle, all of them, those of moving links and those of fixed links."""
    pairs_by_obstacle: list[list[int]] = []
    moving_pairs: list[list[int]] = []
    static_pairs: list[list[int]] = []
    for oid in obstacle_ids:
        idx, mov, sta = [], [], []
        for gid in robot_ids:
            if allowed and (owners[gid], gm.geometryObjects[oid].name) in allowed:
                continue
            k = len(gm.collisionPairs)
            gm.addCollisionPair(pin.CollisionPair(gid, oid))
            idx.append(k)
            # Geometry on the universe joint (a base link) never moves: its distances are
            # constant, computed once instead of in every configuration.
            (sta if gm.geometryObjects[gid].parentJoint == 0 else mov).append(k)
        pairs_by_obstacle.append(idx)
        moving_pairs.append(mov)
        static_pairs.append(sta)
    return pairs_by_obstacle, moving_pairs, static_pairs


def _proxy_model(geom_model: pin.GeometryModel, obs_ids, capped) -> pin.GeometryModel:
    """``geom_model`` with every capped obstacle replaced by its bounding box (arms engineer)."""
    gm = pin.GeometryModel()
    for gid, go in enumerate(geom_model.geometryObjects):
        g = go.copy()
        o = obs_ids.index(gid) if gid in obs_ids else None
        if o is not None and capped[o] is not None:
            geom = go.geometry
            geom.computeLocalAABB()
            lo, hi = np.asarray(geom.aabb_local.min_), np.asarray(geom.aabb_local.max_)
            pad = geom.getResolution() if isinstance(geom, coal.OcTree) else 1e-6  # voxels overhang points
            g.geometry = coal.Box(*(hi - lo + 2 * pad))
            g.placement = go.placement * pin.SE3(np.eye(3), 0.5 * (lo + hi))
        gm.addGeometryObject(g)
    for cp in geom_model.collisionPairs:
        gm.addCollisionPair(pin.CollisionPair(cp.first, cp.second))
    return gm


# ---------------------------------------------------------------------------- scene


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
    kernels : bool, optional
        Run :meth:`penetration` and :meth:`penetration_gradient` (the fitness's queries) in the compiled
        kernels of :mod:`lfdpso_pin.kernels` when the robot and every obstacle are primitives (see
        :mod:`lfdpso_pin.world.compiled_path`); the verdicts (``distances``, ``in_collision``,
        ``path_clear``, ``check_path``) are Coal's either way. Default: on, unless the environment has
        ``LFDPSO_PIN_KERNELS=0``.
    allowed_collisions : iterable of (str, str), optional
        ``(link, object)`` pairs allowed to touch, as a MoveIt allowed-collision matrix allows them
        (a base bolted into its table): those pairs are left out of every check (distances,
        broad phase, path checks). ``object`` is an obstacle's name or a MoveIt object id (all its
        shapes ``id/k``); unknown links and objects are refused.

    Attributes
    ----------
    r_safe, nthreads, keep_meshes, kernels : the settings, read-only (see :meth:`with_settings`)
    allowed_collisions : tuple of (str, str)
        The ``(link, obstacle name)`` pairs left out, each composite id expanded to its shapes.
    margin : float
        The broad phase's margin, ``r_safe + BROAD_PHASE_PAD``.
    geom_model : pinocchio.GeometryModel
        Robot collision objects first (``robot_geometry_ids``), then one object per obstacle on
        joint 0 (``obstacle_geometry_ids``). Treat as read-only: the batched pools hold copies.
    geom_data : pinocchio.GeometryData
        Data of ``geom_model`` with every pair active (used by :meth:`pair_distances`).
    obstacles : tuple of obstacle objects
    pairs_by_obstacle : tuple of tuple of int
        Collision-pair indices of every obstacle.
    exact, broad_phase, path_checker
        The objects the scene delegates to: exact distances and gradients, batched yes/no tests,
        path checks.
    compiled : CompiledPath or None
        The compiled path of the fitness's queries; None when the scene keeps Coal for them.

    Notes
    -----
    Configurations are not checked against the joint limits (the swarm may explore beyond them;
    limits are a separate fitness concern). One scene may be used from several threads: its public
    queries run under a re-entrant lock, one at a time. Every attribute above is read-only: the
    broad-phase margin, the sub-step spacing and the pools were all built from the settings, so a
    changed value would check with stale ones (issue #34.5: a new ``r_safe`` once spaced the
    sub-steps of :meth:`check_path` while the broad phase kept the old margin).
    """

    #: Attributes fixed at construction (assigning one raises AttributeError).
    _READ_ONLY = frozenset(
        {
            "r_safe", "nthreads", "keep_meshes", "margin", "robot", "model", "data", "nq", "nv", "obstacles",
            "n_obstacles", "geom_model", "geom_data", "robot_geometry_ids", "obstacle_geometry_ids",
            "pairs_by_obstacle", "exact", "broad_phase", "path_checker", "kernels", "compiled", "allowed_collisions",
            "geometry_owners", "hull_bounds",
        }
    )  # fmt: skip

    def __init__(
        self,
        robot,
        obstacles,
        *,
        r_safe: float = 0.001,
        nthreads: int | None = None,
        keep_meshes: bool = False,
        kernels: bool | None = None,
        allowed_collisions=(),
    ):
        if getattr(robot, "collision_model", None) is None:
            raise LfdPsoError(f"robot {getattr(robot, 'name', robot)!r} has no collision model")
        obstacles = tuple(as_obstacles(obstacles))
        self.r_safe = float(check_positive(r_safe, "r_safe", minimum=0.0))
        self.nthreads = 1 if nthreads is None else int(check_positive(nthreads, "nthreads", integer=True))
        self.keep_meshes = bool(keep_meshes)
        self.kernels = kernels_by_default() if kernels is None else bool(kernels)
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
        allowed = _allowed_set(robot, obstacles, allowed_collisions)
        self.allowed_collisions = tuple(sorted(allowed))
        gm, robot_ids = _robot_geometry(robot, keep_meshes)
        # What owns each robot geometry: its link, or an attached object (which allowed_collisions name apart).
        self.geometry_owners = tuple(attached.geometry_owners(robot, robot.collision_model))
        obstacle_ids = _add_obstacles(gm, obstacles)
        pairs, moving_pairs, static_pairs = _pair_up(gm, robot_ids, obstacle_ids, self.geometry_owners, allowed)
        self.robot_geometry_ids, self.obstacle_geometry_ids = tuple(robot_ids), tuple(obstacle_ids)
        self.pairs_by_obstacle = tuple(tuple(p) for p in pairs)
        self.geom_model = gm
        self.geom_data = gm.createData()
        _no_warm_start(self.geom_data)
        # Obstacles with costly Coal tests (meshes, point clouds) enter the broad phase as their bounding boxes.
        capped = [getattr(ob, "distance_cap", None) for ob in obstacles]
        broad_model = _proxy_model(gm, obstacle_ids, capped) if any(c is not None for c in capped) else gm
        self.exact = ExactDistances(
            self.model, self.data, gm, broad_model, obstacles, obstacle_ids, pairs, moving_pairs, static_pairs,
            self.margin,
        )  # fmt: skip
        self.broad_phase = BroadPhase(
            self.model, gm, broad_model, moving_pairs, self.exact.static_d, self.margin, self.nthreads
        )
        self.path_checker = PathChecker(self, robot, gm, robot_ids, self.r_safe)
        # The kernels take every (link, obstacle) pair; with allowed collisions the Coal path, which leaves
        # those pairs out, answers the fitness too (so an allowed contact is never penalized). They stand
        # aside for attached objects too: Coal checks them, as it checks every verdict.
        plain = not self.allowed_collisions and not getattr(robot, "attached", ())
        self.compiled = CompiledPath.build(self) if self.kernels and plain else None
        # A robot of convex hulls has no kernel; compiled bounding capsules spare Coal the far pairs.
        self.hull_bounds = (
            HullBounds.build(self.model, gm, robot_ids, obstacle_ids)
            if self.kernels and plain and self.compiled is None and not self.exact.has_inside_test
            else None
        )

    def __setattr__(self, name, value) -> None:
        if name in self._READ_ONLY and name in self.__dict__:
            raise AttributeError(
                f"a CollisionScene's {name} is read-only (its broad phase, exact distances and path checks were "
                f"built from it): use scene.with_settings(r_safe=...) or scene.with_obstacles(...) for a new scene"
            )
        super().__setattr__(name, value)

    def __delattr__(self, name) -> None:
        if name in self._READ_ONLY:
            raise AttributeError(f"a CollisionScene's {name} is read-only: it cannot be deleted")
        super().__delattr__(name)

    def with_settings(
        self,
        *,
        r_safe: float | None = None,
        nthreads: int | None = None,
        keep_meshes: bool | None = None,
        kernels: bool | None = None,
    ) -> CollisionScene:
        """A new scene of the same robot and obstacles with the settings given (the others kept);
        ``with_settings(kernels=False)``: the same scene with Coal for every query."""
        return CollisionScene(
            self.robot,
            self.obstacles,
            r_safe=self.r_safe if r_safe is None else r_safe,
            nthreads=self.nthreads if nthreads is None else nthreads,
            keep_meshes=self.keep_meshes if keep_meshes is None else keep_meshes,
            kernels=self.kernels if kernels is None else kernels,
            allowed_collisions=self.allowed_collisions,
        )

    def with_obstacles(self, obstacles) -> CollisionScene:
        """A new scene of the same robot and settings with these obstacles."""
        names = {ob.name for ob in as_obstacles(obstacles)}
        return CollisionScene(
            self.robot,
            obstacles,
            r_safe=self.r_safe,
            nthreads=self.nthreads,
            keep_meshes=self.keep_meshes,
            kernels=self.kernels,
            allowed_collisions=[p for p in self.allowed_collisions if p[1] in names],
        )

    def _as_batch(self, Q, name: str = "Q") -> tuple[np.ndarray, tuple[int, ...]]:
        """(..., nq) -> C-contiguous (B, nq) and the leading shape."""
        # The fitness's hot path (a polish's every evaluation): float64 configurations whose sum is finite (so is
        # every entry) need none of as_array's checks; anything else takes them (and their one-line errors).
        if type(Q) is np.ndarray and Q.dtype == np.float64 and Q.ndim and Q.shape[-1] == self.nq:
            if math.isfinite(Q.sum()):
                return np.ascontiguousarray(Q.reshape(-1, self.nq)), Q.shape[:-1]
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

    # ------------------------------------------------------------------ exact distances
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
        exact, capped = self.exact, self.exact.capped
        for o in range(self.n_obstacles):
            out[:, o] = exact.to_obstacle(Qb, rows, o, capped[o])
        return out.reshape(*lead, self.n_obstacles)

    @_locked
    def obstacle_distances(self, Q, o: int) -> np.ndarray:
        """Signed distance from the arm to obstacle ``o`` alone, (B,), for a batch Q (B, nq): a column of
        :meth:`distances`, computed alone."""
        Qb = self._as_batch(Q)[0]
        return self.exact.to_obstacle(Qb, np.arange(Qb.shape[0]), o, self.exact.capped[o])

    def clearance(self, Q) -> np.ndarray:
        """Minimum signed distance over obstacles, (...,); ``+inf`` when there are no obstacles."""
        d = self.distances(Q)
        return d.min(axis=-1) if self.n_obstacles else np.full(d.shape[:-1], np.inf)

    @_locked
    def pair_distances(self, q) -> np.ndarray:
        """Signed distance of every (robot geometry, obstacle) pair for one configuration, (O, G).

        Column ``j`` is the geometry ``robot_geometry_ids[j]``; a pair allowed to touch (left out) reads ``+inf``.
        For diagnostics (which link is closest); slow path.
        """
        q = self._as_batch(as_array(q, "q", (None,)), "q")[0][0]
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        res, pairs = self.geom_data.distanceResults, self.geom_model.collisionPairs
        column = {gid: j for j, gid in enumerate(self.robot_geometry_ids)}
        # Column j is robot geometry robot_geometry_ids[j]; a pair left out (allowed to touch) reads +inf.
        out = np.full((self.n_obstacles, len(self.robot_geometry_ids)), np.inf)
        for o, idx in enumerate(self.pairs_by_obstacle):
            for k in idx:
                out[o, column[pairs[k].first]] = res[k].min_distance
        return out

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
        the compiled kernels instead (the same values where they are analytic; see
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
        flags = self._near(Qb, self.margin)
        for o in range(self.n_obstacles):
            rows = np.flatnonzero(flags[:, o])
            if rows.size:
                # Only distances below the margin matter here: capped obstacles measure just those pairs.
                out[rows, o] = np.maximum(self.r_safe - self.exact.to_obstacle(Qb, rows, o, self.margin), 0.0)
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
        if margin is None:
            margin = self.r_safe
        elif not (type(margin) is float and 0.0 <= margin < np.inf):  # a float margin needs no further check
            margin = float(check_positive(margin, "margin", minimum=0.0))
        if self.compiled is not None:
            pen, grad = self.compiled.penetration_gradient(Qb, margin)
        else:
            pen, grad = self._coal_penetration_gradient(Qb, margin)
        return pen.reshape(*lead, self.n_obstacles), grad.reshape(*lead, self.n_obstacles, self.model.nv)

    def _coal_penetration_gradient(self, Qb: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`penetration_gradient` by Coal, on configurations (B, nq): (B, O) and (B, O, nv)."""
        B, n_obs = Qb.shape[0], self.n_obstacles
        # Pairs to measure: those a Verlet bound cannot clear, or without one those the broad phase flags.
        # The bounds are kept for batches of a polish's size only (memory stays bounded: at most
        # CHECK_CHUNK rows of references).
        bounded = self.nq == self.nv and B <= CHECK_CHUNK and self.path_checker.has_reach()
        need, travel = (
            self.broad_phase.bounded_pairs(Qb, margin + BROAD_PHASE_PAD, self.reach) if bounded else (None, None)
        )
        if need is not None:
            flags = need
        elif bounded:
            flags = np.ones((B, n_obs), dtype=bool)  # a new reference: every pair measured once
        else:
            flags = self._near(Qb, margin + BROAD_PHASE_PAD)
        # (No hull bounds here: on a polish's small steps the Verlet list clears as many pairs at no cost, and the
        # capsules' kernel measured ~20 % slower than the Coal calls it saved.)
        pen, grad, dist = self.exact.penetration_gradient(Qb, flags, margin, bounded)
        if dist is not None:
            self.broad_phase.update_bounds(Qb, need, travel, dist)
        return pen, grad

    def _near(self, Qb: np.ndarray, margin: float) -> np.ndarray:
        """:meth:`BroadPhase.near` of ``Qb`` (B, nq); with hull bounds Coal tests only the pairs they leave open."""
        if self.hull_bounds is None:
            return self.broad_phase.near(Qb, margin)
        return self.hull_bounds.near(self.broad_phase, self.exact.static_d, Qb, margin)

    # ------------------------------------------------------------------ broad phase (batched yes/no)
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
        return self.broad_phase.near(Qb, margin).reshape(*lead, self.n_obstacles)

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
        if np.any(self.exact.static_d < margin):
            return np.ones(lead, dtype=bool)
        if self.exact.has_inside_test:
            # arms engineer: Coal's yes/no test does not see a link wholly inside a closed surface mesh;
            # the distances (signed by a point-in-mesh test) do.
            return self.clearance(Qb).reshape(lead) < margin
        return self.broad_phase.within(Qb, margin).reshape(lead)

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
        if self.exact.has_inside_test or any(c is not None for c in self.exact.capped):
            return lambda q: not bool(self.in_collision(np.asarray(q)[None], margin=margin)[0])
        valid = self.broad_phase.state_checker(margin, None if self.nq == self.nv else self.robot.configuration)
        if self.hull_bounds is None:
            return valid
        return self.hull_bounds.state_checker(valid, margin, None if self.nq == self.nv else self.robot.configuration)

    # ------------------------------------------------------------------ path checks
    @property
    def reach(self) -> np.ndarray:
        return self.path_checker.reach

    def swept_bound(self, Q) -> np.ndarray:
        return self.path_checker.swept_bound(Q)

    def substeps_for(self, Q, step: float | None = None) -> int:
        return self.path_checker.substeps_for(Q, step)

    def path_clear(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> bool:
        return self.path_checker.path_clear(Q, k, max_checks=max_checks)

    def check_path(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> dict:
        return self.path_checker.check_path(Q, k, max_checks=max_checks)

    # The path checks' documentation is the checker's (one text, two names).
    reach.__doc__ = PathChecker.reach.__doc__
    for _m in (swept_bound, substeps_for, path_clear, check_path):
        _m.__doc__ = getattr(PathChecker, _m.__name__).__doc__
    del _m

    def __repr__(self) -> str:
        kinds = ", ".join(type(o).__name__ for o in self.obstacles) or "none"
        return (
            f"CollisionScene({self.robot.name!r}, {len(self.robot_geometry_ids)} link geometries, "
            f"obstacles: {kinds}, r_safe={self.r_safe:g} m)"
        )
