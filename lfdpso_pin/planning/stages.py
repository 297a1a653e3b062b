"""The hybrid planner's later stages: the gradient polish of a modification and the global search.

Private: a mixin of :class:`~lfdpso_pin.planner.LfdPsoPlanner` (its methods are the planner's), split
from ``planner.py`` by concern; the constants are importable from :mod:`lfdpso_pin.planner`.
"""

from __future__ import annotations

import time

import numpy as np

from ..optimize.fitness import ArmObstacles, Fitness, RawModification
from ..optimize.polish import polish as _polish
from ..optimize.search import SearchProblem, global_search
from ..optimize.swarm import OptimizeResult

#: The global search's sampling seed (RRT-Connect) keeps every link SAMPLING_MARGIN (m) beyond R_safe.
#: It first checks its motions at MoveIt's resolution, and, if that plan fails the exact check, every
#: 2 * SAMPLING_MARGIN of link travel (swept bound): every point of a motion is then within
#: SAMPLING_MARGIN of a checked state, so its path is clear by R_safe between the checks too. On the
#: MotionBenchMaker table_pick problem 2 (Panda hulls, loaded machine) RRT-Connect took 11.2 s at R_safe
#: every 5 mm, 3.8-6.5 s at this margin every 2 cm, 0.3-1.3 s at MoveIt's resolution.
#: A start or goal nearer than that to an obstacle (a grasp) shrinks the margin to half its gap,
#: down to SAMPLING_MARGIN_MIN.
SAMPLING_MARGIN = 0.01
SAMPLING_MARGIN_MIN = 0.0005
#: The share of ``time_limit`` that the global search gets even when the hybrid alone used the limit up.
#: Measured with ``bench_mbm.py --problems 10`` on the shared 2-core machine (load 8-14, wall about 6x
#: CPU time): 30 s limits, and the hybrid alone took 30-40 s on 5 of 30 problems, which then came
#: back in contact without having searched.
SEARCH_RESERVE = 0.25
#: Extra obstacle margin (m) of the global search's polish (the hybrid's: ``polish_buffer``): the
#: polish sees waypoints and midpoints only, and a seed from the search crosses far more of the
#: scene between them than the LfD's neighbourhood does.
SEARCH_BUFFER = 0.005
#: L-BFGS-B iterations of the Coal repair polish (see PlannerStages._coal_repair).
REPAIR_ITERATIONS = 20


class PlannerStages:
    """Mixin of :class:`~lfdpso_pin.planner.LfdPsoPlanner`: the polish stage and the global search."""

    def _coal_repair(self, prob, P_mod):
        """A short polish on Coal's own distances of a plan the compiled fitness passed and Coal does not.

        The compiled kernels (``scene.compiled``) run the fitness; Coal judges the plan. The two agree to
        1e-6 m and on the sign, so they can only disagree within that of the margin. When Coal sees a
        penetration within R_safe at a waypoint or a segment midpoint of the plan (what the polish sees)
        where the kernels see none, the raw waypoints are polished again for at most
        ``REPAIR_ITERATIONS`` L-BFGS-B iterations on the same fitness with Coal's distances.

        Returns
        -------
        None when the kernels and Coal agree there (nothing to repair), else ``(result, modification,
        seconds)`` of the polish (:func:`polish.polish`).
        """
        scene = self.scene
        if scene is None or scene.compiled is None or self.space != "joint":
            return None
        t0 = time.perf_counter()
        P = np.clip(prob.P_lfd + P_mod, self.robot.lower, self.robot.upper)
        pts = np.concatenate([P[1:-1], 0.5 * (P[:-1] + P[1:])])
        coal_scene = scene.coal_only()
        if not (coal_scene.penetration(pts) > 0.0).any() or (scene.penetration(pts) > 0.0).any():
            return None
        terms = [
            ArmObstacles(
                coal_scene, penalty=t.penalty, weight=t.weight, length_unit=t.length_unit, name=t.name, margin=t.margin
            )
            if isinstance(t, ArmObstacles) and t.scene is scene
            else t
            for t in prob.fitness.terms
        ]
        mod = RawModification(*prob.P_lfd.shape)
        inner = prob.P_lfd[1:-1]
        bounds = ((self.robot.lower - inner).ravel(), (self.robot.upper - inner).ravel())
        pol = _polish(
            Fitness(terms),
            prob.P_lfd,
            mod,
            mod.fit(P_mod),
            method="lbfgsb",
            bounds=bounds,
            buffer=self.polish_buffer,
            max_iter=REPAIR_ITERATIONS,
            smooth=1e-3,
        )
        return pol, mod, time.perf_counter() - t0

    def _global_search(self, prob, history, n_evals, opt, seed, t_start, only=None, skip=()):
        """The global search (:func:`search.global_search`, its ``only`` and ``skip`` stages) on this plan's
        fitness, polish and exact check."""

        def polish(P_mod):
            pol, mod, _, _, _ = self._polish_stage(prob, P_mod, raw=True, buffer=max(self.polish_buffer, SEARCH_BUFFER))
            return mod.decode(pol.x), int(pol.n_evaluations)

        def finish(P_mod, fun, n):
            hist = np.append(history, fun)
            res = OptimizeResult(
                x=np.zeros(0), fun=fun, history=hist, n_evaluations=n_evals + n, n_iterations=len(hist) - 1
            )
            return self._finish(prob, P_mod, res, opt, t_start)

        # The sampling seed's margin beyond R_safe: its start and goal must be valid with it.
        ends = self.scene.distances(prob.P_lfd[[0, -1]]).min()
        margin = max(min(SAMPLING_MARGIN, 0.5 * (float(ends) - self.r_safe)), SAMPLING_MARGIN_MIN)
        sp = SearchProblem(
            P_lfd=prob.P_lfd,
            objective=prob.fitness,
            polish=polish,
            finish=finish,
            clear=self._clear,
            in_collision=lambda Q: self.scene.in_collision(Q, margin=self.r_safe + margin),
            state_valid=self.scene.state_checker(self.r_safe + margin),
            state_valid_tight=self.scene.state_checker(self.r_safe),
            lower=self.robot.lower,
            upper=self.robot.upper,
            # Every 2 * margin of link travel (see SAMPLING_MARGIN); the plan it seeds then gets the
            # exact check, like every plan.
            step=2.0 * margin / float(np.linalg.norm(self.scene.reach)),
            modification=prob.modification,
            generalizer=self.generalizer,
            path_clear=lambda P_mod: self.scene.path_clear(
                np.clip(prob.P_lfd + P_mod, self.robot.lower, self.robot.upper)
            ),
        )
        left = self.time_limit - (time.perf_counter() - t_start)
        return global_search(
            sp, seed=seed, time_limit=max(left, SEARCH_RESERVE * self.time_limit), only=only, skip=skip
        )

    def _polish_stage(self, prob, P_mod, raw: bool = False, buffer: float | None = None):
        """Polish ``P_mod``; returns (result, the modification it is in, seconds, each phase's stop reason).

        ``polish_space``: "raw" polishes the raw waypoints (joint limits as bounds in joint
        space); "swarm" the swarm's own parameterization; "both" the swarm's first, then raw.

        In joint space with "both", each phase runs one L-BFGS-B (no continuation): the smooth phase at
        ``smooth = 1e-2`` on the waypoints alone, the raw phase at ``1e-3``. Measured on 8 Panda
        scenes (``bench_planners``' generator) against the continuation 1e-2 -> 1e-3 in both phases
        with midpoints in the smooth one: 342 instead of 464 polish evaluations, median CPU time
        0.34 s instead of 0.41 s, median final fitness 23.8 both, every plan clear. Each restart of
        L-BFGS-B costs its own wasted first line search, and an RBF trajectory (10 smooth bumps
        per joint over 50 waypoints) cannot jump across an obstacle between two waypoints, so its
        midpoints doubled the configurations for nothing; the exact check of the plan guards it.
        Both phases keep 100 L-BFGS-B correction pairs (``maxcor``; SciPy's default 10), about a
        full BFGS memory over the <= 100 iterations of a phase: on the same 8 scenes median final
        fitness 20.9 instead of 23.8 (better in 8/8) with 307 instead of 342 evaluations; on the
        paper arm (paper scene, 5 seeds) 29.8 instead of 32.1 with 242 instead of 314.
        In Cartesian space (fitness in cm) the same change measured worse on the paper scene (205
        instead of 191 evaluations, fitness 291 instead of 286), so it keeps the continuation of
        :func:`polish.polish` and the midpoints. ``polish_options`` (keywords of
        :func:`polish.polish`) override both phases. ``raw=True`` runs the raw phase alone (the
        global search's seeds: an RBF fit would smooth away their detours); ``buffer`` overrides
        ``polish_buffer``.

        ``polish="gauss-newton"`` runs Gauss-Newton (:func:`polish.polish`) in the smooth phase and
        on Cartesian waypoints, and keeps L-BFGS-B on the raw joint waypoints: a configuration's
        obstacle term is its closest link's, and where that link switches between steps the model of
        the one link's distance is optimistic, so the damping holds the steps to ~1 % of their
        improvement (1 of 20 Panda scenes ended 1.7x worse with Gauss-Newton there). Measured in one
        run on ``bench_planners``' 20 scenes per robot (seed 0), median polish evaluations / median
        final fitness, L-BFGS-B in both phases -> Gauss-Newton then L-BFGS-B: Panda 152 / 18.74 ->
        116 / 18.67, paper arm 172 / 38.40 -> 124 / 37.29, every plan clear (Gauss-Newton in both
        phases: 111 / 18.12 and 170 / 35.91).
        """
        t0 = time.perf_counter()
        pol = None
        both = self.polish_space == "both" and self.space == "joint" and not raw
        if self.polish_space in ("swarm", "both") and not raw:
            mod = prob.modification
            smooth_method = "gauss-newton" if self.polish == "gauss-newton" else "lbfgsb"  # CHOMP: raw only
            opts = dict(dict(smooth=1e-2, midpoints=False, maxcor=100) if both else {}, **self.polish_options)
            pol = _polish(
                prob.fitness, prob.P_lfd, mod, mod.fit(P_mod), method=smooth_method, buffer=self.polish_buffer, **opts
            )
            P_mod = mod.decode(pol.x)
            if self.polish_space == "swarm":
                return pol, mod, time.perf_counter() - t0, {"swarm": pol.stop}, {"swarm": smooth_method}
        mod = RawModification(*prob.P_lfd.shape)
        buffer = self.polish_buffer if buffer is None else buffer
        bounds = None
        if self.space == "joint":
            inner = prob.P_lfd[1:-1]
            bounds = ((self.robot.lower - inner).ravel(), (self.robot.upper - inner).ravel())
        # After the smooth phase, whose trajectories cannot jump across an obstacle, the waypoints
        # alone are checked (half the configurations); the exact check below guards the result.
        raw_defaults = dict(smooth=1e-3, maxcor=100) if both else {}
        raw_method = self.polish
        if raw_method == "gauss-newton" and self.space == "joint":
            raw_method = "lbfgsb"  # see the docstring: Gauss-Newton's model misses the closest link's switch
        opts = dict(dict(midpoints=pol is None, **raw_defaults), **self.polish_options)
        pol2 = _polish(
            prob.fitness,
            prob.P_lfd,
            mod,
            mod.fit(P_mod),
            method=raw_method,
            bounds=bounds,
            buffer=buffer,
            **opts,
        )
        if pol is not None:  # one result for both phases
            pol2.n_evaluations += pol.n_evaluations
            pol2.n_iterations += pol.n_iterations
            pol2.fun_start = pol.fun_start
            pol2.accepted = pol2.fun < pol.fun_start
        stops = {"raw": pol2.stop} if pol is None else {"swarm": pol.stop, "raw": pol2.stop}
        methods = {"raw": raw_method} if pol is None else {"swarm": smooth_method, "raw": raw_method}
        return pol2, mod, time.perf_counter() - t0, stops, methods
