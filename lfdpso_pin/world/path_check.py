"""Path checks of a :class:`~lfdpso_pin.collision.CollisionScene`: reach, swept bounds, sub-steps.

A plan is checked at its waypoints and at linear sub-steps between them, dense enough that no
point of the arm moves more than ``r_safe`` between two checks (:meth:`PathChecker.swept_bound`
from the per-joint reach), with exact distances only where the bounds cannot prove a sub-step clear.
:meth:`PathChecker.path_clear` gives the verdict alone, by conservative advancement from the
distances already computed, and stops at the first contact (a candidate path's quick rejection);
:meth:`PathChecker.check_path` the whole report (contacts, minimum distance, certification).
The scene owns a :class:`PathChecker` (``scene.path_checker``) and delegates its path methods to
it; the checker asks the scene only for distances (:class:`DistanceQueries`).
``interpolate_path`` is importable from :mod:`lfdpso_pin.collision`.
"""

from __future__ import annotations

import weakref
from typing import Protocol

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from .broad_phase import BROAD_PHASE_PAD

__all__ = ["interpolate_path", "MAX_PATH_CHECKS", "CHECK_CHUNK", "PathChecker"]

#: Cap on the checks (waypoints + sub-steps) of :meth:`CollisionScene.check_path` with its default
#: ``k``: ``r_safe = 1e-9`` would otherwise ask for ~10^9 configurations (15 GiB, hours). 100,000
#: checks take ~0.3 s on the paper arm; the default ``r_safe = 1 mm`` plans need ~700.
MAX_PATH_CHECKS = 100_000
#: Configurations generated and checked at once by :meth:`CollisionScene.check_path` (under 1 MB).
CHECK_CHUNK = 4096
#: Entries the checker keeps (:meth:`PathChecker.waypoint_distances` of a path, :meth:`PathChecker.clear_with_report`'s
#: report): a plan's verdict, its report's check and its timing's blends ask for the same path, its LfD for another.
WAYPOINT_MEMO = 6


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


class DistanceQueries(Protocol):
    """What a :class:`PathChecker` asks of its scene: signed distances of configurations (..., nq)
    (or joint angles) to the obstacles, exact (:meth:`CollisionScene.distances`)."""

    n_obstacles: int

    def distances(self, Q) -> np.ndarray:
        """(..., O): every obstacle."""

    def obstacle_distances(self, Q, o: int) -> np.ndarray:
        """(B,): obstacle ``o`` only, for a batch (B, nq)."""

    def clearance(self, Q) -> np.ndarray:
        """(...,): the minimum over obstacles."""

    def in_collision(self, Q, margin: float | None = None) -> np.ndarray:
        """(...,): some link closer than ``margin`` to some obstacle."""


class PathChecker:
    """Reach, swept bounds and the exact path checks of a scene (``scene.path_checker``).

    Parameters
    ----------
    queries : DistanceQueries
        The distances it checks with: the scene that owns it (held by a weak reference).
    robot : lfdpso_pin.robot.Robot
        Its model and the conversion of configurations to joint angles.
    geom_model : pinocchio.GeometryModel
        The scene's geometry (read for the links' bounding boxes).
    geometry_ids : sequence of int
        The robot's collision geometries in ``geom_model``.
    r_safe : float
        The scene's safety distance: the default sub-step spacing. Read-only.
    """

    def __init__(self, queries: DistanceQueries, robot, geom_model, geometry_ids, r_safe: float):
        # A weak reference: the scene owns this checker, and a cycle would keep both (and the scene's
        # Coal pools) alive until the garbage collector runs.
        self._queries, self._robot = weakref.proxy(queries), robot
        self.model, self.nq, self.nv = robot.model, robot.model.nq, robot.model.nv
        self._geom_model, self._geometry_ids = geom_model, tuple(geometry_ids)
        self._r_safe = r_safe
        self._reach = None
        self._reach_error: LfdPsoError | None = None
        self._memo: dict = {}  # (shape, bytes) of angles -> their read-only distances (waypoint_distances)

    @property
    def r_safe(self) -> float:
        """The default sub-step spacing (m): the scene's ``r_safe``, fixed at construction."""
        return self._r_safe

    def _angles(self, Q) -> np.ndarray:
        """A path (N, nv) of joint angles, or (N, nq) configurations unwrapped to angles (arms engineer)."""
        Q = as_array(Q, "Q", (None, None))
        if Q.shape[1] == self.nq != self.nv:
            return np.unwrap(self._robot.angles(Q), axis=0)
        return as_array(Q, "Q", (None, self.nv))

    def waypoint_distances(self, Q) -> np.ndarray:
        """The exact distances (N, O) of the path ``Q`` (N, nq) at its waypoints, read-only; the
        :meth:`DistanceQueries.distances` of its joint angles.

        A plan asks for them three times (its verdict :meth:`path_clear`, its report's :meth:`check_path`
        and its timing's blends): the last :data:`WAYPOINT_MEMO` paths' are kept, keyed by the angles' bytes
        (the same waypoints bit for bit). The scene is fixed at construction, so they cannot go stale.
        """
        Q = self._angles(Q)
        key = (Q.shape, np.ascontiguousarray(Q).tobytes())
        W = self._memo.get(key)
        if W is None:
            W = np.asarray(self._queries.distances(Q), dtype=float)
            W.flags.writeable = False
            self._remember(key, W)
        return W

    def _remember(self, key, value) -> None:
        if len(self._memo) >= WAYPOINT_MEMO:
            self._memo.pop(next(iter(self._memo)))  # the oldest (dicts keep insertion order)
        self._memo[key] = value

    def waypoint_clearance(self, Q) -> np.ndarray:
        """:meth:`waypoint_distances`' minimum over the obstacles, (N,); ``+inf`` without obstacles."""
        W = self.waypoint_distances(Q)
        return W.min(axis=1) if W.shape[1] else np.full(len(W), np.inf)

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

    def has_reach(self) -> bool:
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
        # The geometries' bounding spheres read once, their extents computed together (a Python loop of numpy
        # calls per geometry cost 1 ms on the Panda's 39, once per scene, i.e. per plan of a benchmark).
        objects = self._geom_model.geometryObjects
        gos = [objects[gid] for gid in self._geometry_ids]
        centers, radii, trans, rots = [], [], [], []
        for go in gos:
            geom = go.geometry
            geom.computeLocalAABB()
            centers.append(np.asarray(geom.aabb_center, dtype=float))
            radii.append(float(geom.aabb_radius))
            pl = go.placement
            trans.append(pl.translation)
            rots.append(pl.rotation)
        C, r_g = np.array(centers).reshape(-1, 3), np.array(radii)
        bad = ~(np.isfinite(C).all(axis=1) & np.isfinite(r_g) & (r_g >= 0))
        if bad.any():
            raise LfdPsoError(f"geometry {gos[int(np.argmax(bad))].name!r} has no finite bounding box")
        offset = np.array(trans).reshape(-1, 3) + np.einsum("gij,gj->gi", np.array(rots).reshape(-1, 3, 3), C)
        extents = (np.sqrt((offset * offset).sum(axis=1)) + r_g).tolist()
        parents, hops = list(model.parents), hop.tolist()
        reach_joint = [0.0] * model.njoints
        for go, extent in zip(gos, extents):
            # Walk to the root, accumulating the chain length from each ancestor to the geometry.
            j, chain = go.parentJoint, extent
            while j > 0:
                reach_joint[j] = max(reach_joint[j], chain)
                chain += hops[j]
                j = parents[j]
        reach = np.empty(model.nv)  # per joint angle
        for j in range(1, model.njoints):
            reach[model.idx_vs[j]] = 1.0 if kinds[j - 1] == "P" else reach_joint[j]
        reach.flags.writeable = False  # every bound derives from it: not to be edited in place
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
        W = self.waypoint_distances(Q)
        n_obstacles = self._queries.n_obstacles
        way_clr = W.min(axis=1) if n_obstacles else np.full(len(Q), np.inf)
        if (way_clr < 0.0).any():
            return False
        if Q.shape[0] < 2 or k == 0 or not n_obstacles:
            return True
        return not self._advance(Q, W, k + 1, exact_min=False)[1].any()

    def _advance(
        self, Q: np.ndarray, W: np.ndarray, m: int, exact_min: bool, stop: bool = False
    ) -> tuple[float, np.ndarray]:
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

        ``stop`` (with ``exact_min``): the first contact ends it too (:meth:`clear_with_report`); without a
        contact nothing changes.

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
            rows = a + (j / m)[:, None] * (b - a)  # the same arithmetic as check_path
            d = np.full(n_open.size, np.inf)
            for o in np.flatnonzero(near[n_open].any(axis=0)):
                r = np.flatnonzero(near[n_open, o])
                d[r] = np.minimum(d[r], self._queries.obstacle_distances(rows[r], o))
            best = min(best, float(d.min()))
            hit = d < 0.0
            if hit.any():
                contact[n_open[hit]] = True
                if stop or not exact_min:
                    break
                n_open, j, d = n_open[~hit], j[~hit], d[~hit]
        return best, contact

    def clear_with_report(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> bool:
        """``check_path(Q, k, max_checks=max_checks)["collision_free"]``; when clear, :meth:`check_path`'s whole
        report of ``Q`` is made on the way and kept, so that the report of a plan that is kept costs nothing more.

        The same check as :meth:`check_path` (exact minimum by conservative advancement), except that the first
        contact ends it (False, nothing kept). A plan's verdict: the verdict and then the report of its path
        cost one check instead of :meth:`path_clear`'s and :meth:`check_path`'s. To reject many candidates,
        most in contact, :meth:`path_clear` is cheaper.
        """
        return bool(self._check(Q, k, max_checks, stop=True)["collision_free"])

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
        return self._check(Q, k, max_checks)

    def _check(self, Q, k, max_checks, stop: bool = False) -> dict:
        """:meth:`check_path` (a copy of the report :meth:`clear_with_report` kept for the same path, if any); with
        ``stop``, ``{"collision_free": False}`` alone at the first contact found."""
        Q = self._angles(Q)
        key = ("check", Q.shape, np.ascontiguousarray(Q).tobytes(), k, max_checks)
        kept = self._memo.get(key)
        if kept is not None:
            return {name: v.copy() if isinstance(v, np.ndarray) else v for name, v in kept.items()}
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
        queries = self._queries
        W = self.waypoint_distances(Q)
        way_clr = W.min(axis=1) if queries.n_obstacles else np.full(N, np.inf)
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
        if stop and seg_hit.any():
            return {"collision_free": False}
        if N > 1 and k > 0 and queries.n_obstacles:
            min_d, contact = self._advance(Q, W, m, exact_min=True, stop=stop)
            if stop and contact.any():
                return {"collision_free": False}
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
                deep = queries.in_collision(dense, margin=-BROAD_PHASE_PAD)
                near = deep.copy()
                near[~deep] = queries.in_collision(dense[~deep], margin=margin)
            else:
                near = queries.in_collision(dense, margin=margin)
                deep = near.copy()
                deep[near] = queries.in_collision(dense[near], margin=-BROAD_PHASE_PAD)
            if not near.any():
                continue
            n_sub_hit += int(deep.sum())
            seg_hit[n[deep]] = True
            if deep.any() and not way_contact:  # the few deep sub-steps get their depths
                min_d = min(min_d, float(queries.clearance(dense[deep]).min()))
            doubt = near & ~deep
            if doubt.any():
                clr = queries.clearance(dense[doubt])
                min_d = min(min_d, float(clr.min()))
                hit = clr < 0.0
                n_sub_hit += int(hit.sum())
                seg_hit[n[doubt][hit]] = True
        way_hit = way_clr < 0.0
        swept = float(self.swept_bound(Q).max()) / m if N > 1 else 0.0
        report = dict(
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
        if stop:  # kept for the check_path that follows a verdict (only clear reports get here)
            self._remember(key, report)
            return {name: v.copy() if isinstance(v, np.ndarray) else v for name, v in report.items()}
        return report
