"""The hybrid planner's later stages: the gradient polish of a modification, and the global search.

:class:`PolishStage` and :class:`SearchStage` are built by :class:`~lfdpso_pin.planner.LfdPsoPlanner` for
each plan, from its settings; the constants are importable from :mod:`lfdpso_pin.planner`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..optimize.fitness import ArmObstacles, Fitness, RawModification
from ..optimize.polish import polish as _polish
from ..optimize.search import SearchProblem, global_search
from ..optimize.swarm import OptimizeResult
from ..world.collision import CollisionScene
from .plan_report import PlanReporter
from .plans import Plan
from .report import SearchReport, StageReport, TimingReport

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
#: L-BFGS-B iterations of the Coal repair's polish (:class:`CoalRepair`).
REPAIR_ITERATIONS = 20


@dataclass(frozen=True, eq=False)
class PolishStage:
    """The gradient polish of a modification (:func:`lfdpso_pin.polish.polish`), in the planner's phases.

    Attributes
    ----------
    method : {"gauss-newton", "lbfgsb", "chomp"}
        The planner's ``polish``.
    buffer : float
        Extra obstacle margin of the polish's surrogate (m; the planner's ``polish_buffer``).
    space : {"cartesian", "joint"}
    lower, upper : ndarray (nv,)
        The joint limits: the raw phase's bounds in joint space.
    polish_space : {"both", "swarm", "raw"}
        The phases (see :meth:`run`).
    options : dict
        Keywords of :func:`lfdpso_pin.polish.polish` that override both phases' (the planner's ``polish_options``).
    """

    method: str
    buffer: float
    space: str
    lower: np.ndarray
    upper: np.ndarray
    polish_space: str = "both"
    options: dict = field(default_factory=dict)

    def run(self, prob, P_mod, raw: bool = False, buffer: float | None = None):
        """Polish ``P_mod`` of ``prob`` (a :class:`~lfdpso_pin.planning.problem.SwarmProblem`); returns (result, the
        modification it is in, seconds, each phase's stop reason, each phase's method).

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
        :func:`polish.polish` and the midpoints. ``options`` (the planner's ``polish_options``, keywords of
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
            smooth_method = "gauss-newton" if self.method == "gauss-newton" else "lbfgsb"  # CHOMP: raw only
            opts = dict(dict(smooth=1e-2, midpoints=False, maxcor=100) if both else {}, **self.options)
            pol = _polish(
                prob.fitness, prob.P_lfd, mod, mod.fit(P_mod), method=smooth_method, buffer=self.buffer, **opts
            )
            P_mod = mod.decode(pol.x)
            if self.polish_space == "swarm":
                return pol, mod, time.perf_counter() - t0, {"swarm": pol.stop}, {"swarm": smooth_method}
        mod = RawModification(*prob.P_lfd.shape)
        buffer = self.buffer if buffer is None else buffer
        bounds = None
        if self.space == "joint":
            inner = prob.P_lfd[1:-1]
            bounds = ((self.lower - inner).ravel(), (self.upper - inner).ravel())
        # After the smooth phase, whose trajectories cannot jump across an obstacle, the waypoints
        # alone are checked (half the configurations); the exact check below guards the result.
        raw_defaults = dict(smooth=1e-3, maxcor=100) if both else {}
        raw_method = self.method
        if raw_method == "gauss-newton" and self.space == "joint":
            raw_method = "lbfgsb"  # see the docstring: Gauss-Newton's model misses the closest link's switch
        opts = dict(dict(midpoints=pol is None, **raw_defaults), **self.options)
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


@dataclass(frozen=True, eq=False)
class SearchStage:
    """The global search (:func:`lfdpso_pin.search.global_search`) on a plan's fitness, polish and exact check.

    Attributes
    ----------
    scene : CollisionScene
        The whole-arm scene of the obstacles.
    lower, upper : ndarray (nv,)
        The joint limits.
    generalizer : MPG or RTG
        The re-targeted demonstrations' source.
    r_safe : float
        R_safe (m).
    time_limit : float
        The planner's ``time_limit`` (s), from the plan's start.
    polish : PolishStage
        The polish of the search's seeds (raw phase, buffer at least ``SEARCH_BUFFER``).
    reporter : PlanReporter
        The plans of the candidates and their exact verdict (its ``self_collision``: the sampling seed's states
        keep R_safe from the arm itself too).
    """

    scene: CollisionScene
    lower: np.ndarray
    upper: np.ndarray
    generalizer: object
    r_safe: float
    time_limit: float
    polish: PolishStage
    reporter: PlanReporter

    def run(self, prob, history, n_evals, opt, seed, t_start, only=None, skip=()):
        """The global search (its ``only`` and ``skip`` stages) from the plan's fitness ``history`` and
        evaluations ``n_evals`` so far; ``t_start``: the plan's start (``time.perf_counter``)."""

        def polish(P_mod):
            pol, mod, _, _, _ = self.polish.run(prob, P_mod, raw=True, buffer=max(self.polish.buffer, SEARCH_BUFFER))
            return mod.decode(pol.x), int(pol.n_evaluations)

        def finish(P_mod, fun, n):
            hist = np.append(history, fun)
            res = OptimizeResult(
                x=np.zeros(0), fun=fun, history=hist, n_evaluations=n_evals + n, n_iterations=len(hist) - 1
            )
            return self.reporter.finish(prob, P_mod, res, opt)

        # The arm against itself: its sampled states keep R_safe from itself too (less where an end is nearer).
        sc = self.reporter.self_collision
        m_self = 0.0 if sc is None else min(self.r_safe, 0.5 * max(float(sc.clearance(prob.P_lfd[[0, -1]]).min()), 0))
        self_valid = sc.state_checker(m_self) if sc is not None else None

        def self_hit(Q):
            return sc.in_collision(Q, margin=m_self) if sc is not None else False

        # The sampling seed's margin beyond R_safe: its start and goal must be valid with it.
        ends = self.scene.distances(prob.P_lfd[[0, -1]]).min()
        margin = max(min(SAMPLING_MARGIN, 0.5 * (float(ends) - self.r_safe)), SAMPLING_MARGIN_MIN)
        sp = SearchProblem(
            P_lfd=prob.P_lfd,
            objective=prob.fitness,
            polish=polish,
            finish=finish,
            clear=self.reporter.clear,
            in_collision=lambda Q: self.scene.in_collision(Q, margin=self.r_safe + margin) | self_hit(Q),
            state_valid=_both(self.scene.state_checker(self.r_safe + margin), self_valid),
            state_valid_tight=_both(self.scene.state_checker(self.r_safe), self_valid),
            lower=self.lower,
            upper=self.upper,
            # Every 2 * margin of link travel (see SAMPLING_MARGIN); the plan it seeds then gets the
            # exact check, like every plan.
            step=2.0 * margin / float(np.linalg.norm(self.scene.reach)),
            modification=prob.modification,
            generalizer=self.generalizer,
            path_clear=lambda P_mod: self.reporter.path_clear(prob, P_mod),
        )
        left = self.time_limit - (time.perf_counter() - t_start)
        return global_search(
            sp, seed=seed, time_limit=max(left, SEARCH_RESERVE * self.time_limit), only=only, skip=skip
        )


@dataclass(frozen=True, eq=False)
class CoalRepair:
    """A short polish on Coal's own distances of a plan that the compiled fitness passed and Coal does not.

    The compiled kernels (``scene.compiled``, :mod:`lfdpso_pin.kernels`) run the fitness; Coal judges the
    plan. The two agree to 1e-6 m and on the sign, so they can disagree only within that of the margin.
    When Coal sees a penetration within R_safe at a waypoint or a segment midpoint of the plan (what the
    polish sees) where the kernels see none, the raw waypoints are polished again, at most
    :data:`REPAIR_ITERATIONS` L-BFGS-B iterations, on the same fitness with Coal's distances.

    Attributes
    ----------
    scene : CollisionScene
        The plan's scene, with its compiled path.
    lower, upper : ndarray (nv,)
        The joint limits (the polish's bounds).
    buffer : float
        The polish's extra margin (m; the planner's ``polish_buffer``).
    iterations : int
    """

    scene: CollisionScene
    lower: np.ndarray
    upper: np.ndarray
    buffer: float
    iterations: int = REPAIR_ITERATIONS

    def run(self, prob, P_mod):
        """``None`` when the kernels and Coal agree on ``P_mod``'s waypoints and midpoints (nothing to repair),
        else ``(result, modification, seconds)`` of the Coal polish (:func:`lfdpso_pin.polish.polish`)."""
        t0 = time.perf_counter()
        scene = self.scene
        P = np.clip(prob.P_lfd + P_mod, self.lower, self.upper)
        pts = np.concatenate([P[1:-1], 0.5 * (P[:-1] + P[1:])])
        coal_scene = scene.with_settings(kernels=False)
        if (scene.penetration(pts) > 0.0).any() or not (coal_scene.penetration(pts) > 0.0).any():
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
        pol = _polish(
            Fitness(terms),
            prob.P_lfd,
            mod,
            mod.fit(P_mod),
            method="lbfgsb",
            bounds=((self.lower - inner).ravel(), (self.upper - inner).ravel()),
            buffer=self.buffer,
            max_iter=self.iterations,
            smooth=1e-3,
        )
        return pol, mod, time.perf_counter() - t0


@dataclass(frozen=True, eq=False)
class Pipeline:
    """The stages of one plan, in order, and the choice of its result (:meth:`LfdPsoPlanner.plan
    <lfdpso_pin.planner.LfdPsoPlanner.plan>` describes them): the LfD, the swarm, the polish, the exact
    check (the swarm's result when the polish's fails it), the global search.

    Attributes
    ----------
    reporter : PlanReporter
        The plans, their exact verdicts and reports.
    polish : PolishStage or None
        The polish; None: the swarm alone (the paper's algorithm).
    search : SearchStage or None
        The global search; None: not for this planner (Cartesian space, ``search=False``, no polish, no scene).
    repair : CoalRepair or None
        The Coal repair of a polished plan the compiled fitness passed; None: the fitness's distances are Coal's.
    first_depth : float
        An LfD deeper than this (m) inside an obstacle gets the search's sampling seed first (the
        planner's ``SEARCH_FIRST_DEPTH``).
    """

    reporter: PlanReporter
    polish: PolishStage | None = None
    search: SearchStage | None = None
    repair: CoalRepair | None = None
    first_depth: float = np.inf

    def run(self, prob, opt, seed, t_start, progress: bool = False) -> Plan:
        """The plan of ``prob`` (a :class:`~lfdpso_pin.planning.problem.SwarmProblem`) with the swarm ``opt``
        (its seed set); ``t_start``: the plan's start (``time.perf_counter``), for its time limit and report."""
        reporter, polisher, searcher = self.reporter, self.polish, self.search
        stages = [StageReport(stage="lfd", n_evaluations=1, time_s=time.perf_counter() - t_start)]
        f_lfd = float(prob.objective(prob.x0[None])[0])
        P_mod, f_best, history, n_evals = np.zeros_like(prob.P_lfd), f_lfd, np.array([f_lfd]), 1
        result_stage = "lfd"
        lfd_clear = reporter.lfd_clear(prob)
        hybrid = polisher is not None and prob.fitness.has_gradient
        searching = hybrid and searcher is not None
        first, depth = None, None
        if searching and not lfd_clear:
            # An LfD deep inside an obstacle is far from feasible: the sampling seed runs first, and
            # the hybrid only if it finds nothing (see SEARCH_FIRST_DEPTH).
            depth = -float(searcher.scene.clearance(prob.q_lfd).min())
            if depth > self.first_depth:
                first = searcher.run(prob, history, n_evals, opt, seed, t_start, only=("sampling-seed",))
                stages.extend(StageReport.from_dict(r) for r in first.stages)
        if first is not None and first.plan is not None:
            pass  # the hybrid is not needed
        elif not (lfd_clear and (polisher is not None or not reporter.obstacles)):
            t0 = time.perf_counter()
            res = opt.minimize(prob.objective, prob.x0, prob.sigma, progress=progress, initial=prob.x0[None])
            stages.append(
                StageReport(
                    stage="swarm",
                    n_evaluations=int(res.n_evaluations),
                    time_s=time.perf_counter() - t0,
                    fitness=float(res.fun),
                )
            )
            n_evals += res.n_evaluations
            history = res.history
            if res.fun < f_best:
                P_mod, f_best, result_stage = prob.modification.decode(res.x), float(res.fun), "swarm"
            if hybrid:
                pol, pmod, dt, stops, methods = polisher.run(prob, P_mod)
                stages.append(
                    StageReport(
                        stage="polish",
                        method=polisher.method,
                        n_evaluations=int(pol.n_evaluations),
                        n_iterations=int(pol.n_iterations),
                        converged=bool(pol.converged),
                        stop=pol.stop,
                        stop_phases=stops,
                        method_phases=methods,
                        accepted=bool(pol.accepted),
                        time_s=dt,
                        fitness=float(pol.fun),
                    )
                )
                n_evals += pol.n_evaluations
                if pol.accepted:
                    swarm_choice = (P_mod, f_best, result_stage, history)
                    P_mod, f_best, result_stage = pmod.decode(pol.x), pol.fun, "polish"
                    history = np.append(history, pol.fun)

        def finish(P_mod, f_best, history):
            res = OptimizeResult(
                x=np.zeros(0), fun=f_best, history=history, n_evaluations=n_evals, n_iterations=len(history) - 1
            )
            return reporter.finish(prob, P_mod, res, opt)

        def verdict(P_mod, f_best, history):
            """``(clear, plan)``: the plan's collision verdict; in joint space without building the plan
            (``plan`` None; PlanReporter.verdict, the same verdict, whose check the report then reuses)."""
            if reporter.space == "joint" and reporter.scene is not None:
                if not np.any(P_mod):  # the LfD itself: its checks are made once per plan
                    own = reporter.lfd_self_check(prob)
                    clear = reporter.lfd_check(prob)["collision_free"] and (own is None or own["collision_free"])
                    return bool(clear), None
                return reporter.verdict(prob, P_mod), None
            plan = finish(P_mod, f_best, history)
            return reporter.clear(plan), plan

        found = first
        if first is not None and first.plan is not None:
            plan, result_stage, clear = first.plan, first.stage, True
        else:
            clear, plan = verdict(P_mod, f_best, history)
            fixed = (
                self.repair.run(prob, P_mod)
                if self.repair is not None and result_stage == "polish" and not clear
                else None
            )
            if fixed is not None:
                # Coal judges what the compiled fitness optimized: where they disagree, Coal's polish repairs it.
                pol, pmod, dt = fixed
                ok = bool(pol.accepted and verdict(pmod.decode(pol.x), pol.fun, history)[0])
                stages.append(
                    StageReport(
                        stage="coal-repair",
                        n_evaluations=int(pol.n_evaluations),
                        time_s=dt,
                        fitness=float(pol.fun),
                        accepted=ok,
                    )
                )
                n_evals += pol.n_evaluations
                if ok:
                    P_mod, f_best, clear, plan = pmod.decode(pol.x), pol.fun, True, None
                    history = np.append(history, pol.fun)
            if result_stage == "polish" and not clear:
                clear, fallback = verdict(*swarm_choice[:2], swarm_choice[3])
                if clear:
                    # The polish only sees waypoints and midpoints; if the exact check (sub-steps) fails
                    # where the swarm's result passes, the swarm's result is the plan.
                    P_mod, f_best, result_stage, history = swarm_choice
                    plan = fallback
                    stages[-1] = replace(stages[-1], rejected_by_exact_check=True)
            if searching and not clear:
                # Hard scenes: no local move around the LfD is clear. Easy ones never get here.
                skip = ("sampling-seed",) if first is not None else ()
                found = searcher.run(prob, history, n_evals, opt, seed, t_start, skip=skip)
                stages.extend(StageReport.from_dict(r) for r in found.stages)
                if first is not None:  # one report for both calls
                    found.stages[:0] = first.stages
                    found.timed_out = found.timed_out or first.timed_out
                if found.plan is not None:
                    plan, result_stage = found.plan, found.stage
        if plan is None:
            plan = finish(P_mod, f_best, history)
        search = None
        if found is not None:
            search = SearchReport.from_dict(found.report())
            if depth is not None:
                search = replace(search, lfd_depth_m=depth, first=first is not None)
        optimizer_time_s = sum(s_.time_s for s_ in stages if s_.stage != "lfd")
        plan.report = replace(
            plan.report,
            search=search,
            result_seed=search.seed if search is not None and search.seed else "lfd",
            stages=tuple(stages),
            result_stage=result_stage,
            fitness=replace(
                plan.report.fitness,
                coal_repairs=None if self.repair is None else sum(s_.stage == "coal-repair" for s_ in stages),
            ),
            lfd_clear=bool(lfd_clear),
            timing=TimingReport(wall_time_s=time.perf_counter() - t_start, optimizer_time_s=optimizer_time_s),
        )
        return plan


def _both(valid, also):
    """``valid`` and, when given, ``also``: one state validity test from two."""
    if also is None:
        return valid
    return lambda q: valid(q) and also(q)
