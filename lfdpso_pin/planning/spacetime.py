"""Whole-arm checks against spheres that move: the spheres' positions are part of the configuration.

Private to :mod:`lfdpso_pin.reactive`: a copy of the robot's model gets one translation joint per
sphere, so that Pinocchio's batched collision call checks a whole motion with every sphere where it
will be (no scene rebuilt per update), and the depth-only obstacle term of the polish on it.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..optimize.fitness import Term
from ..world.broad_phase import _no_warm_start, _pair_data  # GJK from the default guess, as every scene
from ..world.obstacles import Sphere

__all__ = ["MovingScene", "MovingObstacles"]


class MovingScene:
    """The robot's links against obstacles whose positions are part of the configuration.

    A copy of the robot's model gets one translation joint per sphere (after the robot's own
    joints, so the link geometries keep their parent joints): the configuration
    ``[q, c_1, ..., c_O]`` places the arm and every sphere centre at once. One batched Pinocchio
    call (kinematics and Coal's tests in C++) then checks a whole motion against spheres that move.
    Other primitives (boxes, capsules, cylinders, cones) are static, on the universe joint.
    """

    def __init__(self, robot, obstacles, nthreads: int = 1, allowed=frozenset()):
        from ..world.attached import geometry_owners

        model = pin.Model(robot.model)
        gm = pin.GeometryModel()
        links, owners = [], []
        all_owners = geometry_owners(robot, robot.collision_model)
        for i, go in enumerate(robot.collision_model.geometryObjects):
            if not go.disableCollision:
                links.append(gm.addGeometryObject(go.copy()))
                owners.append(all_owners[i])
        self.spheres = [k for k, o in enumerate(obstacles) if isinstance(o, Sphere)]
        obs_ids = []
        for k, o in enumerate(obstacles):
            if isinstance(o, Sphere):
                jid = model.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), f"lfdpso_obstacle_{k}")
                geom, placement, parent = coal.Sphere(o.radius), pin.SE3.Identity(), jid
            else:
                (geom, placement), parent = o.to_coal(), 0
            obs_ids.append(gm.addGeometryObject(pin.GeometryObject(f"lfdpso_obstacle_{k}", parent, 0, placement, geom)))
        # The planner's allowed (link, obstacle name) pairs are left out, as CollisionScene leaves them (a base
        # bolted to its table is no contact); an obstacle every link may touch has no pair and no distance.
        names = [o.name or f"obstacle_{k}" for k, o in enumerate(obstacles)]
        self.pairs = [[] for _ in obstacles]
        for o, oid in enumerate(obs_ids):
            for g, owner in zip(links, owners):
                if (owner, names[o]) in allowed:
                    continue
                self.pairs[o].append(len(gm.collisionPairs))
                gm.addCollisionPair(pin.CollisionPair(g, oid))
        self.pair_joint = [gm.geometryObjects[cp.first].parentJoint for cp in gm.collisionPairs]
        self.model, self.gm, self.robot = model, gm, robot
        self.data = model.createData()
        self.nq_robot, self.nv_robot = robot.model.nq, robot.model.nv
        # One per obstacle: computeDistances gives its closest pair (None: no pair, every link allowed).
        self.gdatas = [_pair_data(gm, p) if p else None for p in self.pairs]
        self._pools: dict = {}  # batched yes/no tests, one pool per security margin
        self.nthreads = nthreads

    def configurations(self, A, C) -> np.ndarray:
        """Joint angles (B, nv) and sphere centres (B, O_spheres, 3) -> configurations (B, nq_aug)."""
        Q = self.robot.configuration(A) if self.nq_robot != self.nv_robot else A
        return np.ascontiguousarray(np.concatenate([Q, C.reshape(len(A), -1)], axis=1))

    def hits(self, Qa, margin, stop_at_first: bool = False) -> np.ndarray:
        """Whether some link comes within ``margin`` of some obstacle, per configuration (B,).

        ``margin``: a float, or one per obstacle (O,) (a predicted sphere grown by its uncertainty).
        ``stop_at_first``: stop at the first configuration that hits (the others are then False).
        """
        key = float(margin) if np.ndim(margin) == 0 else tuple(float(m) for m in margin)
        pool = self._pools.get(key)
        if pool is None:
            if len(self._pools) > 64:  # margins vary with the tracks' bounds: keep the cache bounded
                self._pools.clear()
            margins = np.broadcast_to(np.asarray(key, dtype=float), (len(self.pairs),))
            pool = pin.GeometryPool(self.model, self.gm, self.nthreads)
            for gd in pool.getGeometryDatas():
                _no_warm_start(gd)
                for o, pairs in enumerate(self.pairs):
                    for k in pairs:
                        gd.collisionRequests[k].security_margin = float(margins[o])
            self._pools[key] = pool
        if len(Qa) == 0:
            return np.zeros(0, dtype=bool)
        if stop_at_first:
            return self._first_hit(pool, Qa)
        return np.asarray(pin.computeCollisionsInParallel(self.nthreads, pool, Qa.T, True), dtype=bool)

    def _first_hit(self, pool, Qa, chunk: int = 128) -> np.ndarray:
        out = np.zeros(len(Qa), dtype=bool)
        for i in range(0, len(Qa), chunk):
            out[i : i + chunk] = pin.computeCollisionsInParallel(self.nthreads, pool, Qa[i : i + chunk].T, True)
            if out[i : i + chunk].any():
                break
        return out

    def min_distance(self, Qa) -> float:
        """Smallest signed distance over the configurations, links and obstacles (exact, slow path)."""
        d = np.inf
        for q in Qa:
            for gd in filter(None, self.gdatas):
                k = pin.computeDistances(self.model, self.data, self.gm, gd, q)
                d = min(d, gd.distanceResults[k].min_distance)
        return float(d)

    def obstacle_distances(self, qa) -> np.ndarray:
        """Exact signed distance of the arm to each obstacle (O,) at one configuration."""
        out = np.full(len(self.gdatas), np.inf)
        for o, gd in enumerate(self.gdatas):
            if gd is None:
                continue
            k = pin.computeDistances(self.model, self.data, self.gm, gd, qa)
            out[o] = gd.distanceResults[k].min_distance
        return out

    def penetration_gradient(self, Qa, margin):
        """``max(0, margin - d)`` per configuration and obstacle (B, O), and its gradient in the robot's
        joint angles (B, O, nv): Coal's witness points and normals with the joint Jacobians, as in
        :meth:`lfdpso_pin.collision.CollisionScene.penetration_gradient`. ``margin``: a float, or one
        per obstacle (O,), or per configuration and obstacle (B, O)."""
        n_obs = len(self.gdatas)
        margins = np.broadcast_to(np.asarray(margin, dtype=float), (len(Qa), n_obs))
        pen, grad = np.zeros((len(Qa), n_obs)), np.zeros((len(Qa), n_obs, self.nv_robot))
        # The prefilter's margins rounded up to 5 mm: a bounded set of pools however the margins vary.
        coarse = np.ceil(margins.max(axis=0, initial=0.0) / 0.005) * 0.005
        near = np.flatnonzero(self.hits(Qa, tuple(coarse)))
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        model, data = self.model, self.data
        for b in near:
            q = Qa[b]
            have_jac = False
            for o, gd in enumerate(self.gdatas):
                if gd is None:
                    continue
                k = pin.computeDistances(model, data, self.gm, gd, q)
                r = gd.distanceResults[k]
                d = r.min_distance
                margin = margins[b, o]
                if d >= margin:
                    continue
                if not have_jac:
                    pin.computeJointJacobians(model, data, q)
                    have_jac = True
                j = self.pair_joint[k]
                J = pin.getJointJacobian(model, data, j, lwa)[:, : self.nv_robot]
                n = np.array(r.normal)
                lever = np.array(r.getNearestPoint1()) - data.oMi[j].translation
                pen[b, o] = margin - d
                grad[b, o] = J[:3].T @ n + J[3:].T @ np.cross(lever, n)  # = -dd/dq
        return pen, grad


class MovingObstacles(Term):
    """Penetration depth of the arm into the predicted obstacles at the waypoints and segment midpoints.

    The depth-only obstacle term of eq. (13) (graded, without the count), with each checked
    configuration against the spheres where they are predicted at its time. ``centres`` holds the
    sphere centres at the interior waypoints, then at the N - 1 segment midpoints; ``margin`` is a
    float, one per obstacle (O,), or one per checked point and obstacle (M, O) (grown predictions).
    """

    def __init__(self, mscene: MovingScene, centres, margin, weight, length_unit, hinge):
        super().__init__(weight, "obsavo")
        self.mscene, self.centres, self.margin = mscene, centres, margin
        self.length_unit, self.hinge = length_unit, hinge
        self.last_max_depth = None

    def _depth(self, P, grad: bool):
        S, N, d = P.shape
        pts = np.concatenate([P[:, 1:-1], 0.5 * (P[:, :-1] + P[:, 1:])], axis=1)  # (S, M, d)
        M = pts.shape[1]
        C = np.broadcast_to(self.centres, (S, *self.centres.shape)).reshape(S * M, -1)
        Qa = self.mscene.configurations(pts.reshape(S * M, d), C)
        margin = np.asarray(self.margin, dtype=float)
        if margin.ndim == 2:  # per point: the same for every particle
            margin = np.tile(margin, (S, 1))
        pen, g = self.mscene.penetration_gradient(Qa, margin)
        w = self.hinge
        h = np.where(pen < w, pen * pen / (2 * w), pen - 0.5 * w) if w > 0 else pen
        dh = np.minimum(pen / w, 1.0) if w > 0 else (pen > 0).astype(float)
        value = h.reshape(S, -1).sum(axis=1) / self.length_unit
        self.last_max_depth = pen.reshape(S, -1).max(axis=1, initial=0.0)
        if not grad:
            return value, None
        G = np.einsum("bo,bov->bv", dh, g).reshape(S, M, d) / self.length_unit
        out = np.zeros_like(P)
        n = N - 2
        out[:, 1:-1] = G[:, :n]
        out[:, :-1] += 0.5 * G[:, n:]
        out[:, 1:] += 0.5 * G[:, n:]
        return value, out

    def value(self, P, P_mod):
        return self._depth(P, False)[0]

    def value_and_grad(self, P, P_mod, smooth: float = 0.0):
        v, g = self._depth(P, True)
        return v, g, None
