"""The online planner's search for a clear rest of the motion: a warm start, a polish, a small swarm.

Private to :mod:`lfdpso_pin.reactive` (an object :class:`~lfdpso_pin.reactive.ReactivePlanner` owns).
The path from the commit point to the goal, as the LfD plus a modification on its nodes, is polished
on the predicted (grown) spheres by L-BFGS-B on the analytic gradient (smooth RBF bumps, then every
free waypoint), then, if it still fails the exact check, a small swarm; every evaluation checks the
clock, and the time of the final exact check is reserved from its measured cost.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from ..optimize.fitness import (
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RBFModification,
    SelfCollisionTerm,
)
from ..optimize.swarm import PSO
from .online_check import RunningCost
from .spacetime import MovingObstacles
from .tracks import growth

__all__ = ["OnlineSearch", "RELATIVE_SLACK"]

#: How far below its current clearance the polish's margin of an obstacle is set when that clearance is
#: already below r_safe + buffer, m (the same configuration's distance, recomputed, must not count as depth).
RELATIVE_SLACK = 1e-4


class _Deadline(Exception):
    pass


class OnlineSearch:
    """The search of one update (see the module notes).

    Parameters
    ----------
    planner : LfdPsoPlanner
        Its robot, weights, ``r_safe``, ``length_unit``, polish buffer and self-collision check.
    check : MotionCheck
        The exact check, and its measured cost.
    clock : callable
    max_iter : int
        L-BFGS-B iterations per phase.
    swarm : (int, int)
        Particles and iterations of the swarm.
    horizon_s : float
        Where the spheres' growth stops, s.
    """

    def __init__(self, planner, check, clock, max_iter: int, swarm, horizon_s: float):
        self.planner, self.robot, self.check, self.clock = planner, planner.robot, check, clock
        self.max_iter, self.swarm, self.horizon_s = max_iter, swarm, horizon_s
        self.r_safe, self.self_collision = planner.r_safe, planner.self_collision
        self._cost = RunningCost(2e-3, 0.2)  # s per polish evaluation, from every evaluation that ran

    @property
    def _eval_cost(self) -> float:
        return self._cost.value

    def optimize(self, ref, warm, times, prev, mscene, centres, V, t, deadline, amax):
        """Polish the warm start on the predicted obstacles; a small swarm if it fails the exact check.

        ``ref`` (n, nv): the LfD at the nodes (row 0: the commit point, the last: the goal);
        ``warm`` (n, nv): the warm-start modification; ``times`` (n,): the nodes' times; ``prev``:
        ``(time, angles)`` of the command's sample before the commit point, or None. Returns
        (stage or None, evaluations, the path's angles at the nodes (n, nv), or None).
        """
        pl, robot = self.planner, self.robot
        w = pl.weights
        nv = ref.shape[1]
        # The path: [prev,] commit point, free waypoints, goal. The previous sample takes part in
        # the acceleration term, so that the path bends as little as it can at t_c; it and the
        # commit point are fixed (not variables of either phase), as is the goal. P_mod is the
        # modification of the LfD (MinModification, eq. 10), zero on the fixed rows.
        base = ref.copy()
        base[0] += warm[0]
        mod0 = warm.copy()
        mod0[0] = 0.0
        all_times = times
        if prev is not None:
            base = np.vstack([prev[1][None], base])
            mod0 = np.vstack([np.zeros((1, nv)), mod0])
            all_times = np.concatenate([[prev[0]], times])
        lead = 1 if prev is not None else 0
        N = len(base)
        pt_times = np.concatenate([all_times[1:-1], 0.5 * (all_times[:-1] + all_times[1:])])
        C = centres[None] + V[None] * (pt_times - t)[:, None, None]  # (M, O, 3): predicted centres
        C_commit = centres[None] + V[None] * (times[0] - t)
        buffer = pl.polish_buffer
        # The margin is relative (#33): an obstacle already closer than r_safe + buffer at the commit point
        # (a base 12 mm from its table, r_safe 10 mm) asks for its current clearance, not for a margin the arm
        # cannot reach; the exact check still asks for r_safe.
        d_now = mscene.obstacle_distances(mscene.configurations(base[lead : lead + 1], C_commit)[0])
        margin = np.clip(d_now - RELATIVE_SLACK, self.r_safe, self.r_safe + buffer)
        margin = margin + growth(pt_times - t, amax, self.horizon_s)  # (M, O): the grown predictions
        term = MovingObstacles(mscene, C, margin, w["obsavo"], pl.length_unit, 0.5 * buffer)
        terms = [
            MinModification(w["minmod"]),
            MinAcceleration(w["minacc"]),
            JointLimits(robot.lower, robot.upper, weight=w["joint_limits"]),
            term,
        ]
        own = None
        if self.self_collision is not None:  # depth only, waypoints and midpoints, as the moving obstacles
            c_now = float(self.self_collision.clearance(base[lead : lead + 1])[0])
            own = SelfCollisionTerm(
                self.self_collision, base, penalty="depth", weight=w["selfcol"], length_unit=pl.length_unit,
                margin=float(np.clip(c_now - RELATIVE_SLACK, self.r_safe, self.r_safe + buffer)),
            )  # fmt: skip
            own.hinge_width, own.midpoints = 0.5 * buffer, True
            terms.append(own)
        fit = Fitness(terms)
        n_eval = [0]
        first = lead  # the commit point's row: fixed, as the goal (the last row)
        # "depth": the deepest point inside a buffered margin, obstacles and the arm itself; "obs": obstacles only.
        best = {"P_mod": mod0, "f": np.inf, "depth": np.inf, "obs": np.inf}

        last = {}

        def evaluate(P_mod):
            """Value and gradient (N, nv) of a modification; keeps the best clear one seen."""
            if "P_mod" in last and np.array_equal(P_mod, last["P_mod"]):  # each phase starts where the last ended
                return last["out"]
            e0 = self.clock()
            if e0 + self._eval_cost > deadline - self.check.reserve(N):
                self._cost.skipped()  # the estimate may be stale (one slow evaluation): it decays
                raise _Deadline
            f, g = fit.value_and_grad((base + P_mod)[None], P_mod[None], 1e-3)
            n_eval[0] += 1
            self._cost.measured(self.clock() - e0)
            depth = obs = float(term.last_max_depth[0])
            if own is not None:
                depth = max(depth, float(own.last_max_depth[0]))
            # The best clear point so far (no waypoint or midpoint inside the buffered margin), else the lowest.
            if (depth == 0.0, -f[0]) > (best["depth"] == 0.0, -best["f"]):
                best.update(P_mod=P_mod.copy(), f=float(f[0]), depth=depth, obs=obs)
            last.update(P_mod=P_mod.copy(), out=(float(f[0]), g[0], depth))
            return last["out"]

        def lbfgsb(decode, pullback, n_params, bounds=None):
            """L-BFGS-B from the best modification so far over ``decode(x)`` offsets of it; stops when
            clear and improving by less than 0.1 % for three iterations in a row (the polish's rule)."""
            start = best["P_mod"].copy()
            state = {"quiet": 0, "f": np.inf, "depth": np.inf}

            def fun(x):
                f, g, state["depth"] = evaluate(start + decode(x))
                return f, pullback(g)

            def callback(intermediate_result):
                # The iterate is the last point evaluated (the line search's accepted one).
                f = float(intermediate_result.fun)
                small = state["f"] - f <= 1e-3 * max(1.0, abs(f))
                state["f"] = f
                state["quiet"] = state["quiet"] + 1 if (state["depth"] == 0.0 and small) else 0
                if state["quiet"] >= 3:
                    raise StopIteration

            if bounds is not None:
                lo, hi = bounds
                bounds = list(zip(lo, hi))
            minimize(
                fun,
                np.zeros(n_params),
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                callback=callback,
                options=dict(maxiter=self.max_iter, maxcor=100, ftol=1e-12, gtol=1e-10),
            )

        # Smooth phase: RBF bumps over the free rows (a trajectory of 5 smooth bumps per joint cannot
        # jump across an obstacle), scaled so that L-BFGS-B's first unit step moves them by 0.1 rad.
        n_rows = N - first
        rbf = RBFModification(n_rows, nv, n_basis=min(5, n_rows - 2)) if n_rows >= 3 else None

        def rbf_decode(x):
            P_mod = np.zeros((N, nv))
            P_mod[first:] = rbf.decode(0.1 * x)
            return P_mod

        def rbf_pullback(G):
            return 0.1 * rbf.pullback(G[first:][None])[0]

        # Raw phase: every free waypoint, within the joint limits.
        n_free = N - first - 2

        def raw_decode(x):
            P_mod = np.zeros((N, nv))
            P_mod[first + 1 : -1] = np.reshape(x, (n_free, nv))
            return P_mod

        def raw_pullback(G):
            return G[first + 1 : -1].ravel()

        def path(P_mod):
            return (base + P_mod)[lead:]

        def clear(P_mod):
            return self.check.clear(path(P_mod), times, mscene, centres, V, t, amax)

        try:
            evaluate(mod0)
            # The arm against itself is judged by the exact check (contact), not by the term's r_safe margin: a
            # learned motion whose links pass within r_safe of each other is no reason to search.
            if best["obs"] == 0.0 and clear(mod0):
                return "warm", n_eval[0], path(mod0)
            if rbf is not None:
                lbfgsb(rbf_decode, rbf_pullback, rbf.n_params)
            if n_free > 0:
                start = best["P_mod"][first + 1 : -1].ravel()
                inner = base[first + 1 : -1].ravel()
                lo = np.tile(robot.lower, n_free) - inner - start
                hi = np.tile(robot.upper, n_free) - inner - start
                lbfgsb(raw_decode, raw_pullback, n_free * nv, (np.minimum(lo, 0.0), np.maximum(hi, 0.0)))
        except _Deadline:
            pass
        if best["obs"] == 0.0 and clear(best["P_mod"]):
            return "polish", n_eval[0], path(best["P_mod"])
        P_mod = self._swarm(fit, base, best["P_mod"], rbf, first, deadline, n_eval)
        if P_mod is not None and clear(P_mod):
            return "swarm", n_eval[0], path(P_mod)
        return None, n_eval[0], None

    def _swarm(self, fit, base, start, rbf, first, deadline, n_eval):
        """A small swarm over a smooth (RBF) offset of the polish's best; None when there is no time for it."""
        S, iters = self.swarm
        N, nv = base.shape
        if rbf is None or self.clock() + S * self._eval_cost > deadline - self.check.reserve(N):
            return None

        def mods(X):
            Pm = np.repeat(start[None], len(X), axis=0)
            Pm[:, first:] += rbf.decode(X)
            return Pm

        def obj(X):
            if self.clock() + len(X) * self._eval_cost > deadline - self.check.reserve(N):
                raise _Deadline
            Pm = mods(X)
            n_eval[0] += len(X)
            return fit(base[None] + Pm, Pm)

        try:
            res = PSO(S, iters, seed=0).minimize(obj, np.zeros(rbf.n_params), 0.05, initial=np.zeros((1, rbf.n_params)))
        except _Deadline:
            return None
        Pm = mods(res.x[None])[0]
        return np.clip(base + Pm, self.robot.lower, self.robot.upper) - base
