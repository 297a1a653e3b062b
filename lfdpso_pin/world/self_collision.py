"""Self-collision: the arm's links against each other, with Pinocchio's SRDF pairs and Coal's exact distances.

Which pairs are checked: :mod:`lfdpso_pin.world.self_pairs` (the SRDF's through ``pin.removeCollisionPairs``,
minus adjacent links; without an SRDF, minus the pairs in contact at ``q_ref``).

How it is computed: as the obstacle scene (:mod:`lfdpso_pin.world.collision`), on a copy of the robot's
geometry, with Coal's signed distances (negative = penetration) without GJK warm start, so that a
configuration's distance does not depend on the batch it is in, and Pinocchio's batched yes/no test in C++
where only a verdict is needed. The pairs are grouped by body pair (their two joints): one ``GeometryData``
per group, whose ``computeDistances`` returns the group's closest pair, as the scene has one per obstacle. A
body pair's distance changes no faster than the joints between its two bodies move their points (the
per-joint lever bounds of ``CollisionScene.reach``, summed over the joints on the tree path between the two
joints): this bound proves most sub-steps of a path, and most configurations of an optimizer's batch, clear
without a Coal call.

Every query takes joint angles (nv) or configurations (nq), like the scene. Each thread computes in
``pinocchio.Data``/``GeometryData`` of its own.
"""

from __future__ import annotations

import math
import threading
import warnings
import weakref

import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import InfeasibleError, LfdPsoError
from ..kernels.geometry import bound_need
from .broad_phase import BROAD_PHASE_PAD, _no_warm_start, _pair_data
from .collision import MAX_PATH_CHECKS, CollisionScene
from .compiled_path import kernels_by_default
from .hull_bounds import HullBounds
from .self_pairs import PAIR_SOURCES, _ordered, self_pairs

__all__ = ["SelfCollision", "PAIR_SOURCES", "self_collision_of"]

#: :meth:`SelfCollision.check_path` finds the exact minimum self-distance over every sub-step when it is below
#: this (m); above, it reports the minimum over the waypoints and the sub-steps it measured, all >= this. On a
#: Panda plan to a random configuration goal (277 sub-steps per segment, minimum 16 cm) the exact minimum took
#: 22 ms, the verdict 1.3 ms: a self-distance of centimetres needs no more digits.
EXACT_BELOW = 0.01
# Coal reports an EPA failure as -DBL_MAX.
_EPA_FAILURE = -1e100


class SelfCollision:
    """Signed distances between the robot's own links: pairs, exact distances, gradients and path checks.

    Parameters
    ----------
    robot : lfdpso_pin.Robot
        Needs ``robot.collision_model`` (used read-only: its objects are copied). ``robot.srdf``, when set,
        is the SRDF whose disabled pairs are removed.
    srdf : str or Path, optional
        An SRDF file instead of ``robot.srdf``.
    r_safe : float, default 0.001
        The default margin (m) of :meth:`penetration_gradient`, and the largest change of a pair's distance
        between two checks of :meth:`check_path`.
    kernels : bool, optional
        Run :meth:`penetration_gradient` and :meth:`penetration` (the fitness's queries) in the compiled
        kernels when every checked geometry is a primitive (:mod:`lfdpso_pin.world.self_compiled`); the
        verdicts stay Coal's. Default: ``LFDPSO_PIN_KERNELS`` (1 unless set to 0).

    Attributes
    ----------
    source : str
        One of :data:`PAIR_SOURCES`.
    srdf : str or None
    pair_links : list of (str, str)
        Per checked geometry pair, its two links (frame names).
    groups : list of list of int
        The pairs of every body pair (one group per pair of joints).
    disabled_at_reference : list of (str, str)
        Link pairs in contact at ``robot.q_ref``, disabled by the no-SRDF rule (empty otherwise).
    reach : ndarray, (G, nv)
        Per group, per joint angle: the lever bound of the joint if it lies on the tree path between the
        group's two bodies, else 0. ``|dq| @ reach[g]`` bounds the change of the group's distance.

    Raises
    ------
    LfdPsoError
        No collision model, or an SRDF that is missing or that Pinocchio cannot read.
    """

    def __init__(self, robot, *, srdf=None, r_safe: float = 0.001, kernels: bool | None = None):
        if getattr(robot, "collision_model", None) is None:
            raise LfdPsoError(f"robot {getattr(robot, 'name', robot)!r} has no collision model")
        self.robot, self.model = robot, robot.model
        self.nq, self.nv = robot.model.nq, robot.model.nv
        self.r_safe = float(check_positive(r_safe, "r_safe", minimum=0.0))
        self.kernels = kernels_by_default() if kernels is None else bool(kernels)
        pairs = self_pairs(robot, srdf)
        self.geom_model, self.source, self.srdf = pairs.geom_model, pairs.source, pairs.srdf
        self.pair_links, self._pair_joints = pairs.links, pairs.joints
        self.disabled_at_reference = pairs.disabled_at_reference
        by_joints: dict[tuple[int, int], list[int]] = {}
        for k, jj in enumerate(self._pair_joints):
            by_joints.setdefault(jj, []).append(k)
        self.groups = list(by_joints.values())
        self.n_groups = len(self.groups)
        lever = CollisionScene(robot, [], r_safe=max(self.r_safe, 1e-3)).reach if self.groups else np.zeros(self.nv)
        self.reach = np.zeros((self.n_groups, self.nv))
        supports = [set(s) for s in self.model.supports]
        for g, jj in enumerate(by_joints):
            for j in (supports[jj[0]] ^ supports[jj[1]]) - {0}:  # the joints between the two bodies
                self.reach[g, self.model.idx_vs[j]] = lever[self.model.idx_vs[j]]
        # Per joint, the velocity columns that move it: a joint's world Jacobian out of data.J.
        self._support = np.zeros((self.model.njoints, self.nv))
        for j in range(1, self.model.njoints):
            for i in self.model.supports[j]:
                if i > 0:
                    self._support[j, self.model.idx_vs[i]] = 1.0
        self._local = threading.local()
        self.compiled  # noqa: B018  (built now: the first evaluation is then as fast as the next)

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_local", None)  # per-thread Pinocchio data: not picklable, never shared
        state.pop("_compiled", None)  # built again on first use (it holds a lock)
        state.pop("_hull_bounds", None)  # likewise
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._local = threading.local()

    def _state(self):
        """This thread's Data, one GeometryData per group, and a batched pool over every pair."""
        st = self._local
        if getattr(st, "data", None) is None:
            gm = self.geom_model
            st.data = self.model.createData()
            base = _pair_data(gm, range(len(gm.collisionPairs)))
            st.gdatas = [_group_data(base, grp) for grp in self.groups]
            st.results = [list(gd.distanceResults) for gd in st.gdatas]  # live proxies: cheap element reads
            st.pool = pin.GeometryPool(self.model, gm, 1)
            for gd in st.pool.getGeometryDatas():
                _no_warm_start(gd)
            st.pool_margin = None
            st.checker = {}
        return st

    def _set_pool_margin(self, st, margin: float) -> None:
        if st.pool_margin != margin:
            for gd in st.pool.getGeometryDatas():
                for req in gd.collisionRequests:
                    req.security_margin = margin
            st.pool_margin = margin

    def _as_batch(self, Q, name: str = "Q") -> tuple[np.ndarray, tuple, np.ndarray]:
        """(..., nv) angles or (..., nq) configurations -> (B, nv) angles, the leading shape, (B, nq) configurations."""
        # On the fitness's hot path: no copy of float input, and the full check only when the sum is not finite.
        try:
            Q = np.asarray(Q, dtype=float)
        except (TypeError, ValueError):
            Q = as_array(Q, name)  # raises, in one line
        if not math.isfinite(Q.sum()):
            Q = as_array(Q, name)  # raises, naming the entry
        if Q.ndim == 0 or Q.shape[-1] not in (self.nq, self.nv):
            raise LfdPsoError(f"{name} must have shape (..., {self.nv}), got {Q.shape}")
        lead = Q.shape[:-1]
        if Q.shape[-1] == self.nv:
            A = Q.reshape(-1, self.nv)
            C = A if self.nq == self.nv else self.robot.configuration(A)
        else:
            C = Q.reshape(-1, self.nq)
            A = self.robot.angles(C)
        return np.ascontiguousarray(A), lead, np.ascontiguousarray(C)

    @property
    def compiled(self):
        """The compiled path of the fitness's queries (:class:`~lfdpso_pin.world.self_compiled.CompiledSelf`),
        built on first use; None when :attr:`kernels` is off or a checked geometry has no kernel."""
        if "_compiled" not in self.__dict__:
            from .self_compiled import CompiledSelf

            ok = self.kernels and self.n_groups
            self._compiled = CompiledSelf.build(self.model, self.geom_model, self.groups) if ok else None
        return self._compiled

    # ------------------------------------------------------------------ description
    @property
    def n_pairs(self) -> int:
        """Geometry pairs checked."""
        return len(self.pair_links)

    @property
    def link_pairs(self) -> list[tuple[str, str]]:
        """The link pairs checked, sorted."""
        return sorted({_ordered(*p) for p in self.pair_links})

    def describe(self, pair: int) -> str:
        """``"LINK_A and LINK_B"`` of geometry pair ``pair``."""
        a, b = self.pair_links[pair]
        return f"{a} and {b}"

    # ------------------------------------------------------------------ exact distances
    def _measure(self, st, C, rows, grps, margin=None):
        """Exact distance of group ``grps[i]`` at configuration ``C[rows[i]]``; with ``margin`` also the gradient
        of ``margin - d`` (in the angles) where ``d < margin``. Returns ``(d (K,), pair (K,), gradient rows)``:
        the gradient as ``(indices into K, (k, nv))``."""
        model, data, gm = self.model, st.data, self.geom_model
        gdatas, results, cd = st.gdatas, st.results, pin.computeDistances
        d_out, k_out = np.empty(len(rows)), np.empty(len(rows), dtype=np.int64)
        where, jac_of, jacs, a_j, b_j, normals, p1s, p2s = [], [], [], [], [], [], [], []
        last, jac_at = -1, -1
        for i, (r, g) in enumerate(zip(rows.tolist(), grps.tolist())):
            if r != last:
                last, jac_at, q = r, -1, C[r]
            k = cd(model, data, gm, gdatas[g], q)
            res = results[g][k]
            d = res.min_distance
            if not d > _EPA_FAILURE:
                d = self._epa_failed(k)
            elif margin is not None and d < margin:
                if jac_at < 0:
                    pin.computeJointJacobians(model, data, q)
                    jacs.append(np.array(data.J))
                    jac_at = len(jacs) - 1
                where.append(i)
                jac_of.append(jac_at)
                ja, jb = self._pair_joints[k]
                a_j.append(ja)
                b_j.append(jb)
                # Copies: eigenpy returns views into the result that the next query overwrites.
                normals.append(np.array(res.normal))
                p1s.append(np.array(res.getNearestPoint1()))
                p2s.append(np.array(res.getNearestPoint2()))
            d_out[i], k_out[i] = d, k
        if not where:
            return d_out, k_out, (np.zeros(0, dtype=np.int64), np.zeros((0, self.nv)))
        # d = n . (p2 - p1) with p1 on the first body and p2 on the second, n from the first to the second; a
        # point p of a body moves with J_v qdot + (J_w qdot) x p (world-frame Jacobian, columns of its support),
        # so dd/dq = J_b,v^T n + J_b,w^T (p2 x n) - J_a,v^T n - J_a,w^T (p1 x n).
        J = np.array(jacs)[jac_of]  # (K, 6, nv)
        n, p1, p2 = np.array(normals), np.array(p1s), np.array(p2s)
        Ja = J * self._support[a_j][:, None, :]
        Jb = J * self._support[b_j][:, None, :]
        dd = (
            np.einsum("kiv,ki->kv", Jb[:, :3] - Ja[:, :3], n)
            + np.einsum("kiv,ki->kv", Jb[:, 3:], np.cross(p2, n))
            - np.einsum("kiv,ki->kv", Ja[:, 3:], np.cross(p1, n))
        )
        return d_out, k_out, (np.array(where), -dd)

    def _epa_failed(self, k: int) -> float:
        """Coal's EPA failed on pair k (not seen on the presets): the deepest penetration the pair allows."""
        cp = self.geom_model.collisionPairs[k]
        radii = []
        for gid in (cp.first, cp.second):
            geom = self.geom_model.geometryObjects[gid].geometry
            geom.computeLocalAABB()
            radii.append(float(geom.aabb_radius))
        warnings.warn(
            f"Coal's EPA failed for the self-collision pair {self.describe(k)}: its depth is set to the smaller "
            "bounding radius",
            RuntimeWarning,
            stacklevel=4,
        )
        return -min(radii)

    def distances(self, Q) -> np.ndarray:
        """Signed distance of every body pair (group): the minimum over its geometry pairs, (..., G), metres."""
        A, lead, C = self._as_batch(Q)
        rows, grps = np.divmod(np.arange(len(C) * self.n_groups), max(self.n_groups, 1))
        d = self._measure(self._state(), C, rows, grps)[0] if self.n_groups else np.zeros(0)
        return d.reshape(*lead, self.n_groups)

    def fitness_distances(self, Q) -> np.ndarray:
        """:meth:`distances` as the fitness measures them: in the kernels when :attr:`compiled` (to their
        tolerance; Coal where they give no depth), else Coal's. Not a verdict."""
        if self.compiled is None:
            return self.distances(Q)
        A, lead, C = self._as_batch(Q)
        return self._kernel_measure(C)[0].reshape(*lead, self.n_groups)

    def closest(self, Q) -> tuple[np.ndarray, np.ndarray]:
        """The smallest self-distance ``(...,)`` (+inf without pairs) and its geometry pair ``(...,)`` (-1 without)."""
        A, lead, C = self._as_batch(Q)
        if not self.n_groups:
            return np.full(lead, np.inf), np.full(lead, -1)
        if len(lead) == 1:  # a path: the same distances as its check's waypoints, kept from it (Plan.retime's)
            d, k = self._waypoints(self._state(), A)
        else:
            rows, grps = np.divmod(np.arange(len(C) * self.n_groups), self.n_groups)
            d, k, _ = self._measure(self._state(), C, rows, grps)
            d, k = d.reshape(len(C), -1), k.reshape(len(C), -1)
        i = d.argmin(axis=1)
        r = np.arange(len(C))
        return d[r, i].reshape(lead), k[r, i].reshape(lead)

    def clearance(self, Q) -> np.ndarray:
        """The smallest self-distance, (...,); ``+inf`` without pairs."""
        return self.closest(Q)[0]

    # ------------------------------------------------------------------ verdicts
    def refuse(self, q, label: str) -> None:
        """Raise :class:`InfeasibleError` when the arm at ``q`` (one posture) is in self-collision, naming the pair."""
        d, k = self.closest(np.asarray(q, dtype=float)[None])
        if d[0] < 0.0:
            raise InfeasibleError(
                f"infeasible request: the {label} is in self-collision between {self.describe(int(k[0]))} "
                f"(signed distance {d[0]:.4g} m)"
            )

    def in_collision(self, Q, margin: float = 0.0) -> np.ndarray:
        """Whether some pair is closer than ``margin`` (0: contact), (...,): one batched C++ call."""
        A, lead, C = self._as_batch(Q)
        if not self.n_pairs or not len(C):
            return np.zeros(lead, dtype=bool)
        st = self._state()
        self._set_pool_margin(st, float(margin))
        return np.asarray(pin.computeCollisionsInParallel(1, st.pool, np.asfortranarray(C.T), True), bool).reshape(lead)

    def state_checker(self, margin: float = 0.0):
        """``valid(q (nv,)) -> bool``: no pair within ``margin``, one ``pin.computeCollisions`` that stops at the
        first pair (a sampling planner's callback; Data of its own per thread that calls it)."""
        margin = float(check_positive(margin, "margin", minimum=0.0))
        model, gm, conf, same = self.model, self.geom_model, self.robot.configuration, self.nq == self.nv
        if not self.n_pairs:
            return lambda q: True

        def valid(q) -> bool:
            st = self._state()
            if margin not in st.checker:
                gd = gm.createData()
                _no_warm_start(gd)
                for req in gd.collisionRequests:
                    req.security_margin = margin
                st.checker[margin] = gd
            return not pin.computeCollisions(model, st.data, gm, st.checker[margin], q if same else conf(q), True)

        if self.compiled is not None or not self.kernels:
            return valid
        if "_hull_bounds" not in self.__dict__:
            self._hull_bounds = HullBounds.for_pairs(self.model, gm)
        bounds = self._hull_bounds
        # A robot of convex hulls: its bounding capsules prove most states clear at a fraction of Coal's cost.
        return valid if bounds is None else bounds.state_checker(valid, margin, None if same else conf)

    # ------------------------------------------------------------------ penetration (fitness)
    def penetration_gradient(self, Q, margin: float | None = None, *, bounds=None, fixed=None, grad: bool = True):
        """Penetration ``max(0, margin - d)`` of every body pair and its gradient in the joint angles.

        ``d`` is the group's signed distance (its closest geometry pair); the gradient is that pair's, from
        Coal's witness points and normal and Pinocchio's joint Jacobians (see :meth:`_measure`). Exact for
        every (configuration, group): the pairs a bound cannot clear are measured; without ``bounds`` a
        batched yes/no test at ``margin + BROAD_PHASE_PAD`` picks the configurations to measure.

        Parameters
        ----------
        Q : array_like, (..., nv)
        margin : float, optional
            ``r_safe`` by default.
        bounds : (A0, D0), optional
            Reference angles (B, nv) of the flattened batch and lower bounds (B, G) of their group distances:
            a pair with ``D0 - |q - A0| @ reach[g] >= margin + pad`` is clear without a Coal call. Updated in
            place (measured rows become their new references), so a caller may keep it between calls.
        fixed : (A1, D1), optional
            Another reference of the same shapes, never updated (a trajectory's LfD): a pair either bound
            clears is not measured.
        grad : bool
            False: the penetration alone (no Jacobians).

        Returns
        -------
        penetration : ndarray, (..., G)
        gradient : ndarray, (..., G, nv) or None
        """
        A, lead, C = self._as_batch(Q)
        margin = self.r_safe if margin is None else float(margin)
        if not margin >= 0.0:
            check_positive(margin, "margin", minimum=0.0)  # raises
        B, G = len(A), self.n_groups
        pen = np.zeros((B, G))
        gout = np.zeros((B, G, self.nv)) if grad else None
        if B and G:
            thr = margin + BROAD_PHASE_PAD
            if bounds is not None and self.compiled is not None:
                A0, D0 = bounds
                idx = bound_need(A, A0, D0, fixed, self.reach, thr)
            elif bounds is not None:
                A0, D0 = bounds
                travel = np.abs(A - A0) @ self.reach.T  # (B, G)
                need = D0 - travel < thr
                if fixed is not None:
                    need &= fixed[1] - np.abs(A - fixed[0]) @ self.reach.T < thr
                idx = np.flatnonzero(need)
            elif self.compiled is not None:
                idx = np.arange(B * G)  # the kernels measure a configuration's pairs faster than a yes/no test
            else:
                near = np.flatnonzero(self.in_collision(C, margin=thr).reshape(-1))
                idx = (near[:, None] * G + np.arange(G)).ravel()
            if idx.size and self.compiled is not None:
                # Every pair of each configuration that needs one: its exact distances are its new bounds.
                rows, grps = np.divmod(idx, G)
                moved = np.unique(rows)
                dm, gm = self._kernel_measure(C[moved], margin if grad else None)
                at = np.searchsorted(moved, rows)
                pen.flat[idx] = np.maximum(margin - dm[at, grps], 0.0)
                if grad:
                    gout[rows, grps] = gm[at, grps]
                if bounds is not None:
                    A0[moved], D0[moved] = A[moved], dm
            elif idx.size:
                rows, grps = np.divmod(idx, G)
                d, _, (at, g) = self._measure(self._state(), C, rows, grps, margin if grad else None)
                pen.flat[idx] = np.maximum(margin - d, 0.0)
                if grad and at.size:
                    gout[rows[at], grps[at]] = g
                if bounds is not None:  # measured rows: their new reference; the others keep theirs
                    moved = np.unique(rows)
                    D0[moved] -= travel[moved]
                    A0[moved] = A[moved]
                    D0.flat[idx] = d
        pen = pen.reshape(*lead, G)
        return pen, (gout.reshape(*lead, G, self.nv) if grad else None)

    def _kernel_measure(self, C, margin=None) -> tuple[np.ndarray, np.ndarray | None]:
        """Exact distances (B, G) of every body pair of configurations ``C`` in the kernels, and with ``margin``
        the gradient of ``margin - d`` (B, G, nv) where ``d < margin``; Coal measures what they give no depth."""
        d, g = self.compiled.distances(C, margin)
        idx = np.flatnonzero(np.isnan(d))
        if idx.size:
            rows, grps = np.divmod(idx, self.n_groups)
            d.flat[idx], _, (at, gr) = self._measure(self._state(), C, rows, grps, margin)
            if margin is not None and at.size:
                g[rows[at], grps[at]] = gr
        return d, g

    def penetration(self, Q, margin: float | None = None, *, bounds=None, fixed=None) -> np.ndarray:
        """:meth:`penetration_gradient` without the gradient, (..., G)."""
        return self.penetration_gradient(Q, margin, bounds=bounds, fixed=fixed, grad=False)[0]

    # ------------------------------------------------------------------ paths
    def substeps_for(self, A: np.ndarray, step: float | None = None) -> int:
        """Sub-steps per segment so that no pair's distance changes by more than ``step`` (default ``r_safe``)
        between two checks."""
        step = check_positive(self.r_safe if step is None else step, "step (r_safe when not given)")
        if len(A) < 2 or not self.n_groups:
            return 0
        ratio = float((np.abs(np.diff(A, axis=0)) @ self.reach.T).max()) / step
        if not np.isfinite(ratio):
            raise LfdPsoError(f"step {step!r} is too small: the sub-step count overflows")
        return max(int(np.ceil(ratio - 1e-12)) - 1, 0)

    def check_path(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS, verdict: bool = False) -> dict:
        """Check a joint path for self-collision at its waypoints and ``k`` linear sub-steps per segment.

        The waypoints get exact distances. A sub-step at fraction f of segment n is at least
        ``max(W_n - f D_n, W_n+1 - (1 - f) D_n)`` from contact in each body pair (``D_n`` = the pair's bound on
        its distance change along the segment); only those that may come below the threshold are tested,
        first by one batched yes/no call, then exactly: the threshold is the waypoints' minimum, at most
        :data:`EXACT_BELOW` (then ``min_distance`` is the exact minimum over every sub-step when it is below
        that), or contact alone with ``verdict``.

        Parameters
        ----------
        Q : array_like, (N, nv)
        k : int, optional
            Default: :meth:`substeps_for` (no pair's distance changes by more than ``r_safe`` between two
            checks), capped so that the path has at most ``max_checks`` checks (``k_capped``).
        verdict : bool
            Only the verdict: contact is the threshold, and the first sub-step in contact ends the check.

        Returns
        -------
        dict
            ``collision_free``, ``min_distance`` (m; over waypoints and sub-steps, exact below
            :data:`EXACT_BELOW`), ``pair`` (the two links of the minimum, or None), ``colliding_waypoints``
            ((N,) bool), ``colliding_substeps`` (int), ``k``, ``k_capped``, ``swept_step`` (the largest change
            of a pair's distance between two checks) and ``certified`` (``min_distance > swept_step / 2``: the
            continuous motion is clear).
        """
        A = self._as_batch(as_array(Q, "Q", (None, None)))[0]
        N = len(A)
        if N == 0:
            raise LfdPsoError("Q must hold at least one waypoint")
        if not self.n_groups:
            return _clear_report(N)
        k_max = max((int(check_positive(max_checks, "max_checks", integer=True)) - 1) // max(N - 1, 1) - 1, 0)
        if k is None:
            k_want = k_max if self.r_safe == 0 else self.substeps_for(A)
            k, capped = min(k_want, k_max), bool(k_want > k_max or self.r_safe == 0)
        else:
            k, capped = int(check_positive(k, "k", integer=True, minimum=0)), False
        m = k + 1
        st = self._state()
        W, pairs = self._waypoints(st, A)
        way = W.min(axis=1)
        i_min = int(way.argmin())
        best, best_pair = float(way[i_min]), int(pairs[i_min, W[i_min].argmin()])
        n_sub = 0
        if N > 1 and k > 0 and not (verdict and best < 0.0):
            D = np.abs(np.diff(A, axis=0)) @ self.reach.T  # (N-1, G)
            thr = (0.0 if verdict else min(max(best, 0.0), EXACT_BELOW)) + BROAD_PHASE_PAD
            near_seg = 0.5 * (W[:-1] + W[1:] - D) < thr
            segs = np.flatnonzero(near_seg.any(axis=1))
            f = np.arange(1, m) / m
            for n in segs.tolist():
                lo = np.maximum(W[n][None] - f[:, None] * D[n][None], W[n + 1][None] - (1.0 - f[:, None]) * D[n][None])
                cand = lo < thr  # (k, G)
                js = np.flatnonzero(cand.any(axis=1))
                if not js.size:
                    continue
                sub = A[n] + f[js, None] * (A[n + 1] - A[n])  # the same arithmetic as interpolate_path
                Cs = self._as_batch(sub)[2]
                hit = self.in_collision(Cs, margin=thr)
                js, Cs = js[hit], Cs[hit]
                if not js.size:
                    continue
                r, g = np.nonzero(cand[js])
                d, kk, _ = self._measure(st, Cs, r, g)
                i = int(d.argmin())
                if d[i] < best:
                    best, best_pair = float(d[i]), int(kk[i])
                per_row = np.full(len(js), np.inf)
                np.minimum.at(per_row, r, d)
                n_sub += int((per_row < 0.0).sum())
                if verdict and n_sub:
                    break
        swept = float((np.abs(np.diff(A, axis=0)) @ self.reach.T).max()) / m if N > 1 else 0.0
        way_hit = way < 0.0
        return dict(
            collision_free=bool(not way_hit.any() and n_sub == 0),
            min_distance=best,
            pair=list(self.pair_links[best_pair]),
            colliding_waypoints=way_hit,
            colliding_substeps=n_sub,
            k=k,
            k_capped=capped,
            swept_step=swept,
            certified=bool(best > swept / 2.0),
        )

    def _waypoints(self, st, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact group distances (N, G) and closest pairs of the waypoints ``A``; the last path's are kept (keyed by
        its bytes: a planner's verdict and then its report check the same path)."""
        key = (A.shape, A.tobytes())
        last = getattr(st, "last_path", None)
        if last is None or last[0] != key:
            rows, grps = np.divmod(np.arange(len(A) * self.n_groups), self.n_groups)
            W, pairs, _ = self._measure(st, self._as_batch(A)[2], rows, grps)
            st.last_path = last = (key, W.reshape(len(A), -1), pairs.reshape(len(A), -1))
        return last[1], last[2]

    def path_clear(self, Q, k: int | None = None, *, max_checks: int = MAX_PATH_CHECKS) -> bool:
        """``check_path(Q, k)["collision_free"]``, sooner: contact is the only threshold, the first contact ends it."""
        return bool(self.check_path(Q, k, max_checks=max_checks, verdict=True)["collision_free"])

    def __repr__(self) -> str:
        return (
            f"SelfCollision({self.robot.name!r}, {len(self.link_pairs)} link pairs, {self.n_pairs} geometry pairs, "
            f"from the {self.source})"
        )


def _group_data(base: pin.GeometryData, pairs) -> pin.GeometryData:
    """A copy of ``base`` (its requests: no warm start) with only ``pairs`` active: 6x cheaper than a new one."""
    gd = base.copy()
    gd.deactivateAllCollisionPairs()
    for k in pairs:
        gd.activateCollisionPair(k)
    return gd


def _clear_report(N: int) -> dict:
    return dict(
        collision_free=True, min_distance=np.inf, pair=None, colliding_waypoints=np.zeros(N, dtype=bool),
        colliding_substeps=0, k=0, k_capped=False, swept_step=0.0, certified=True,
    )  # fmt: skip


#: The robots' self-collision models, per robot and what they were built from (see :func:`self_collision_of`).
_OF_ROBOT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def self_collision_of(robot, r_safe: float = 0.001, kernels: bool | None = None) -> SelfCollision | None:
    """The robot's :class:`SelfCollision`, or None when it has no enabled collision geometry or no pair to check.

    One per robot, ``r_safe`` and ``kernels`` (default ``LFDPSO_PIN_KERNELS``), shared by the planners built on it
    (its per-thread Pinocchio data is made once, ~2 ms); built again when the robot's model, collision model, SRDF
    or ``q_ref`` was replaced.
    """
    cm = getattr(robot, "collision_model", None)
    if cm is None or not any(not go.disableCollision for go in cm.geometryObjects):
        return None
    source = (robot.model, cm, getattr(robot, "srdf", None), np.asarray(robot.q_ref).tobytes())
    built = _OF_ROBOT.get(robot)
    if built is None or not _same(built[0], source):  # the robot's older models are stale
        built = _OF_ROBOT[robot] = (source, {})
    models = built[1]
    key = (float(r_safe), kernels_by_default() if kernels is None else bool(kernels))
    if key not in models:
        sc = SelfCollision(robot, r_safe=key[0], kernels=key[1])
        models[key] = sc if sc.n_pairs else None
    return models[key]


def _same(a: tuple, b: tuple) -> bool:
    """The same model and collision model objects (identity), SRDF and reference configuration."""
    return a[0] is b[0] and a[1] is b[1] and a[2:] == b[2:]
