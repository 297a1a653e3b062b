"""Global search where the LfD trajectory is far from feasible: restarts, via points, a sampling seed.

The hybrid planner (swarm around the LfD, then the gradient polish) moves the path locally. When
the straight demonstrated motion crosses a shelf board or a box wall, no local move finds the way
around it, and its plan fails the exact check. Then, and only then, :meth:`LfdPsoPlanner.plan`
calls :func:`global_search`, which tries these stages in order until one gives a plan that passes
the exact whole-arm check (waypoints and sub-steps), within the planner's ``time_limit``:

1. ``"sampling-seed"`` (needs the optional ``ompl`` package, ``pip install lfdpso_pin[ompl]``;
   skipped, and says so, without it): OMPL's RRT-Connect path from start to goal configuration,
   shortened (``simplifyMax``), resampled on the plan's waypoints; the polish then pulls it toward
   the demonstration's shape (the fitness's modification term is measured from the LfD). Its
   validity test keeps every link a margin beyond R_safe (the planner's ``SAMPLING_MARGIN``),
   first at MoveIt's motion resolution, then, only if that plan fails the exact check, at the
   step that the margin proves clear. When the polished path fails the exact check (the polish
   sees waypoints and midpoints only), half of the polish's move, then the resampled path itself
   (:data:`POLISH_FRACTIONS`).
2. ``"via-point"``: the swarm searches 1, then 2 joint-space via points: a clamped cubic spline of
   offsets from the LfD through them (a global move of the whole arm), then the polish refines
   the whole trajectory. The budget escalates, swarm spread and size growing, only while the
   exact check fails.
3. ``"retarget"`` (multi-start): the ``k`` demonstrations whose goal configurations are nearest to
   this goal, re-targeted: a DMP rollout with their weights from this start to this goal (Ude's
   DMP, the forcing term is not scaled with ``g - y0``, so a re-targeted motion keeps its
   demonstrated bends), and perturbed copies of the best of them. The swarm searches around the
   most promising (smooth RBF modification on top of the seed), then the polish refines it; the
   best clear plan (lowest true fitness) wins. This is TrajOpt's and cuRobo's multi-start.

Where the LfD is far from feasible (deeper than the planner's ``SEARCH_FIRST_DEPTH`` inside an
obstacle), the planner runs the sampling seed alone before the hybrid, and the other stages after
the hybrid only if it finds nothing (``only`` and ``skip`` of :func:`global_search`).

Every candidate is judged by the same exact check as the hybrid's plan (a candidate that the
quick verdict, :meth:`CollisionScene.path_clear`, rejects never becomes a plan); the report
(``report.search``) records every candidate tried, which seed produced the plan and in which
stage. Everything random draws from a ``numpy.random.Generator`` seeded from the plan's seed
(OMPL's own generator is seeded from it too), and every stage is bounded by a budget
(:data:`RRT_CHECKS` validity tests per RRT-Connect try, :data:`VIA_BUDGETS`, :data:`SEED_SWARM`),
the time limit being only the cap: the same seed gives the same plan unless the cap cut the search
(``timed_out``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import LfdPsoError
from .swarm import PSO

__all__ = ["SEARCH_STAGES", "SearchProblem", "SearchResult", "global_search", "retargeted_demonstrations"]

#: The stages of the global search, in the order they run. Measured with ``bench_mbm.py --quick``
#: (pose goals; 9 MotionBenchMaker problems, 7 of which the hybrid leaves in contact), two orders in
#: one run: via points first cleared 7/9 (its first budget, with its polish and exact checks, takes
#: 5-35 s on the shared machine, and twice the time limit ran out), the sampling seed first 8/9 (its
#: RRT-Connect takes 0.1-1.3 s; the miss: the hybrid alone used the 30 s limit up); alone, later,
#: 9/9. Via points keep the demonstration's shape better (0.55x against 0.83x OMPL's deviation
#: from the LfD, medians), but the first clear plan within the time limit is what the user waits
#: for. Re-targeted seeds never cleared one first (straight min-jerk demonstrations cross the same
#: walls), hence last.
SEARCH_STAGES = ("sampling-seed", "via-point", "retarget")

#: Demonstrations re-targeted by the multi-start stage (nearest goal configurations first),
#: perturbed copies of the best of them, and how many of these seeds (lowest fitness first) get
#: the swarm and the polish.
N_RETARGET = 3
N_PERTURBED = 2
N_TRIED = 2
#: Spread (rad) of the perturbed copies: smooth RBF bumps, zero at both ends.
PERTURB_SIGMA = 0.3
#: The swarm around each multi-start seed (particles, iterations, spread in rad).
SEED_SWARM = (10, 5, 0.05)
#: The escalating via-point budget: (via points, particles, iterations, spread in rad), in order.
VIA_BUDGETS = ((1, 20, 10, 0.4), (1, 30, 15, 0.8), (2, 30, 15, 0.8), (2, 40, 20, 1.2))
#: Validity tests of one RRT-Connect try (the sampling seed makes up to three): its budget, so that
#: the same seed gives the same path on a loaded machine too (the time limit is only the cap). At
#: 45-130 us a test (Panda hulls, MotionBenchMaker scenes) that is 1.5-4 s. On the first 10
#: problems per class the tries that found a path needed 265-25,000 tests (median ~1,700); the
#: narrow bookshelves where none was found within 30,000 (3 of 10) were then cleared by via points.
RRT_CHECKS = 30_000
#: The sampling seed's first motion resolution: MoveIt's default ``longest_valid_segment_fraction``
#: (0.5 % of the joint space's maximum extent).
COARSE_FRACTION = 0.005


@dataclass
class SearchProblem:
    """What the global search needs from the planner, as plain data and callables.

    Attributes
    ----------
    P_lfd : ndarray, (N, nv)
        The LfD joint trajectory; every candidate keeps its first and last row (start, goal).
    objective : callable
        ``objective(P, P_mod) -> (S,)``: the planner's true fitness of trajectories (S, N, nv).
    polish : callable
        ``polish(P_mod) -> (P_mod, n_evaluations)``: the planner's gradient polish from a
        modification (N, nv) of ``P_lfd`` (raw waypoints, joint limits as bounds).
    finish : callable
        ``finish(P_mod, fun, n_evaluations) -> Plan``: the plan of a modification, with its exact check.
    clear : callable
        ``clear(plan) -> bool``: the planner's verdict.
    in_collision : callable
        ``in_collision(Q (B, nv)) -> (B,) bool``: a link within R_safe of an obstacle (the sampling
        seed's validity test when ``state_valid`` is not given).
    lower, upper : ndarray, (nv,)
        Joint limits.
    step : float
        Joint-space resolution (rad) at which the sampling seed checks its motions.
    state_valid : callable, optional
        ``state_valid(q (nv,)) -> bool``: the sampling seed's validity test of one configuration
        (default: ``not in_collision(q[None])[0]``), with a margin beyond R_safe.
    state_valid_tight : callable, optional
        The same test at R_safe alone: the sampling seed's last try, where the margin closes the way.
    path_clear : callable, optional
        ``path_clear(P_mod) -> bool``: the verdict of ``clear(finish(P_mod, ...))`` without building
        the plan (:meth:`CollisionScene.path_clear`); a candidate it rejects costs no plan.
    modification : RBFModification
        The smooth parameterization of the swarm around a seed (zero at both ends).
    generalizer : MPG or RTG, optional
        Its training DMPs (``Y_train_``, ``dmp_``) give the multi-start seeds; without them that
        stage is skipped.
    """

    P_lfd: np.ndarray
    objective: Callable
    polish: Callable
    finish: Callable
    clear: Callable
    in_collision: Callable
    lower: np.ndarray
    upper: np.ndarray
    step: float
    modification: object
    generalizer: object = None
    state_valid: Callable | None = None
    state_valid_tight: Callable | None = None
    path_clear: Callable | None = None


@dataclass
class SearchResult:
    """Outcome of :func:`global_search`.

    Attributes
    ----------
    plan : Plan or None
        The best clear plan of the first stage that found one; None when none was clear.
    stage : str or None
        The stage that produced it (one of :data:`SEARCH_STAGES`).
    seed : str or None
        Which seed produced it (``"demo 4"``, ``"demo 4 perturbed 1"``, ``"via 2x30"``, ``"rrt-connect"``).
    stages : list of dict
        One record per stage run (evaluations, seconds, candidates, clear ones).
    timed_out : bool
        The time limit stopped the search before every stage ran.
    """

    plan: object = None
    stage: str | None = None
    seed: str | None = None
    stages: list = field(default_factory=list)
    timed_out: bool = False

    def report(self) -> dict:
        """JSON-serializable summary for ``Plan.report.search`` (:class:`lfdpso_pin.planning.report.SearchReport`)."""
        return dict(stage=self.stage, seed=self.seed, timed_out=self.timed_out, stages=self.stages)


def _ramp(n: int) -> np.ndarray:
    """The minimum-jerk profile ``10 s^3 - 15 s^4 + 6 s^5`` on n samples: 0 -> 1, flat at both ends."""
    s = np.linspace(0.0, 1.0, n)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def retargeted_demonstrations(generalizer, q_start, q_goal, n_samples: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` training demonstrations nearest to a goal, re-targeted from ``q_start`` to ``q_goal``.

    Each is the DMP rollout of a demonstration's own weights ``w`` with this start and goal (its
    shape, not the generalizer's blend). Ude's DMP does not scale the forcing term with
    ``g - y0``, so the rollout does not end exactly on ``q_goal``; the residual is removed with a
    minimum-jerk ramp (zero at the start, flat at both ends), so that row 0 is ``q_start`` and
    the last row ``q_goal``, exactly.

    Parameters
    ----------
    generalizer : MPG or RTG
        Fitted; its ``Y_train_`` rows are ``[w (joint-major), tau, g, y0]`` per demonstration.
    q_start, q_goal : array_like, (nv,)
        Joint angles.
    n_samples : int
        Samples of each trajectory.
    k : int
        How many (fewer when the generalizer has fewer demonstrations).

    Returns
    -------
    index : ndarray, (k,)
        Which demonstrations, nearest goal configuration (joint space, Euclidean) first.
    Q : ndarray, (k, n_samples, nv)
    """
    Y = np.asarray(generalizer.Y_train_, dtype=float)
    dmp = generalizer.dmp_
    nq, K = int(generalizer.n_joints_), dmp.n_basis
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    goals = Y[:, nq * K + 1 : nq * K + 1 + nq]
    order = np.argsort(np.linalg.norm(goals - q_goal, axis=1), kind="stable")[: max(int(k), 0)]
    if not len(order):
        return order, np.zeros((0, n_samples, nq))
    w = Y[order, : nq * K].reshape(-1, nq, K)
    tau = Y[order, nq * K]
    _, Q = dmp.rollout(n_samples, weights=w, tau=tau, goal=np.broadcast_to(q_goal, (len(order), nq)), y0=q_start)
    Q = Q + (q_goal - Q[:, -1])[:, None, :] * _ramp(n_samples)[None, :, None]
    Q[:, 0], Q[:, -1] = q_start, q_goal
    return order, Q


class _Offset:
    """A parameterization shifted by a fixed modification: ``decode(X) = D + base.decode(X)``.

    The swarm then searches around a seed trajectory ``P_lfd + D`` while the fitness still
    measures the modification from the LfD.
    """

    def __init__(self, base, D):
        self.base, self.D = base, np.asarray(D, dtype=float)
        self.n_waypoints, self.dim, self.n_params = base.n_waypoints, base.dim, base.n_params

    def decode(self, X):
        return self.D + self.base.decode(X)

    def encode_zero(self):
        return np.zeros(self.n_params)


class _ViaPoints:
    """Offsets from the LfD at ``m`` evenly spaced via points, joined by a clamped cubic spline.

    ``P_mod[n] = sum_i B[n, i] X_i``: zero with zero slope at both ends, ``X_i`` (nv,) at via point
    ``i`` (time ``i / (m + 1)``). The basis is the spline's response to each knot value.
    """

    def __init__(self, n_waypoints: int, dim: int, n_via: int):
        self.n_waypoints, self.dim, self.n_via = n_waypoints, dim, n_via
        self.n_params = n_via * dim
        knots = np.linspace(0.0, 1.0, n_via + 2)
        spline = CubicSpline(knots, np.eye(n_via + 2), bc_type="clamped")
        B = spline(np.linspace(0.0, 1.0, n_waypoints))[:, 1:-1]
        B[0] = B[-1] = 0.0
        self.basis = B

    def decode(self, X):
        X = np.asarray(X, dtype=float)
        return np.matmul(self.basis, X.reshape(X.shape[:-1] + (self.n_via, self.dim)))

    def encode_zero(self):
        return np.zeros(self.n_params)


class _Clock:
    def __init__(self, deadline: float):
        self.deadline = deadline

    def left(self) -> float:
        return self.deadline - time.perf_counter()


def _swarm(sp: SearchProblem, mod, particles, iterations, sigma, rng, extra=None):
    """One swarm run over ``mod`` (x0 = its zero), returning the best modification (N, nv) and evaluations."""

    def fun(X):
        P_mod = mod.decode(X)
        return sp.objective(sp.P_lfd + P_mod, P_mod)

    # The velocity clamp scales with the spread: the joint-space default (0.05 rad) would pin a
    # via-point swarm of 1 rad spread to its initial draw.
    opt = PSO(particles, iterations, v_max=0.5 * sigma, seed=rng)
    x0 = mod.encode_zero()
    initial = x0[None] if extra is None else np.vstack([x0[None], extra])
    res = opt.minimize(fun, x0, sigma, initial=initial)
    return mod.decode(res.x), float(res.fun), int(res.n_evaluations)


#: When the polished candidate fails the exact check, these fractions of the polish's move are
#: tried in turn (0: the candidate as it was). The polish sees waypoints and midpoints only, so it
#: may pull a clear seed (RRT-Connect's path) into contact between them; half its move keeps most
#: of the smoothing.
POLISH_FRACTIONS = (0.5, 0.0)
#: Corner rounding of RRT-Connect's path (:func:`_rounded`): samples along it and smoothing passes
#: (a Gaussian of ~10 samples: 5 % of the path's length). On an L of two 1 rad legs resampled on 50
#: samples: 2.4x less squared jerk, the corner cut by 0.02 rad (1 % of the length); 50 passes
#: gained 8 %, 800 passes 11x but cut 0.06 rad.
ROUND_SAMPLES = 200
ROUND_PASSES = 200


def _try(sp: SearchProblem, P_mod, name: str, record: dict, best: list, fallback=None) -> None:
    """Polish a candidate, build its plan and keep it in ``best`` if it is clear and better.

    When no fraction of the polish's move is clear, ``fallback`` (a modification) is tried last
    (reported as ``fallback``, ``polish_fraction`` None)."""
    P_pol, n = sp.polish(P_mod)
    record["n_evaluations"] += n
    tries = [(f, P_mod + f * (P_pol - P_mod)) for f in (1.0, *POLISH_FRACTIONS)]
    if fallback is not None:
        tries.append((None, fallback))
    kept = dict(polish_fraction=None)
    for f, P in tries:
        fun = float(sp.objective((sp.P_lfd + P)[None], P[None])[0])
        record["n_evaluations"] += 1
        if sp.path_clear is not None and not sp.path_clear(P):
            ok = False  # the same verdict as the plan's, without building it
            continue
        plan = sp.finish(P, fun, record["n_evaluations"])
        ok = sp.clear(plan)
        if ok:
            kept = dict(polish_fraction=f, fallback=f is None)
            break
    record["candidates"].append(dict(seed=name, clear=bool(ok), fitness=fun, **kept))
    if ok and (not best or fun < best[0][1]):
        best[:] = [(plan, fun, name)]


def _stage_retarget(sp: SearchProblem, rng, clock: _Clock, record: dict, best: list) -> None:
    gen = sp.generalizer
    if gen is None or not hasattr(gen, "Y_train_") or not hasattr(gen, "dmp_"):
        record["skipped"] = "the generalizer has no training DMPs"
        return
    N, nv = sp.P_lfd.shape
    idx, Q = retargeted_demonstrations(gen, sp.P_lfd[0], sp.P_lfd[-1], N, N_RETARGET)
    Q = np.clip(Q, sp.lower, sp.upper)
    seeds = [(f"demo {int(i)}", q - sp.P_lfd) for i, q in zip(idx, Q)]
    f = sp.objective(Q, Q - sp.P_lfd[None])
    if len(seeds):
        # Perturbed copies of the best re-targeted demonstration: smooth bumps, zero at both ends.
        j = int(np.argmin(f))
        X = rng.normal(0.0, PERTURB_SIGMA, size=(N_PERTURBED, sp.modification.n_params))
        for m, P in enumerate(sp.modification.decode(X)):
            D = np.clip(sp.P_lfd + seeds[j][1] + P, sp.lower, sp.upper) - sp.P_lfd
            seeds.append((f"{seeds[j][0]} perturbed {m + 1}", D))
    f_all = [float(sp.objective((sp.P_lfd + D)[None], D[None])[0]) for _, D in seeds]
    particles, iterations, sigma = SEED_SWARM
    for j in np.argsort(f_all, kind="stable")[:N_TRIED]:
        name, D = seeds[j]
        if clock.left() <= 0:
            record["timed_out"] = True
            return
        P_mod, _, n = _swarm(sp, _Offset(sp.modification, D), particles, iterations, sigma, rng)
        record["n_evaluations"] += n
        _try(sp, P_mod, name, record, best)


def _stage_via(sp: SearchProblem, rng, clock: _Clock, record: dict, best: list) -> None:
    N, nv = sp.P_lfd.shape
    for n_via, particles, iterations, sigma in VIA_BUDGETS:
        if clock.left() <= 0:
            record["timed_out"] = True
            return
        mod = _ViaPoints(N, nv, n_via)
        P_mod, _, n = _swarm(sp, mod, particles, iterations, sigma, rng)
        P_mod = np.clip(sp.P_lfd + P_mod, sp.lower, sp.upper) - sp.P_lfd
        record["n_evaluations"] += n
        _try(sp, P_mod, f"via {n_via}x{particles}x{iterations} sigma {sigma:g}", record, best)
        if best:  # the budget escalates only while the exact check fails
            return


def _resample(V: np.ndarray, n: int) -> np.ndarray:
    """A piecewise-linear joint path (V, nv) -> n samples evenly spaced along its length."""
    seg = np.linalg.norm(np.diff(V, axis=0), axis=1)
    s_v = np.concatenate([[0.0], np.cumsum(seg)])
    if s_v[-1] == 0.0:
        return np.repeat(V[:1], n, axis=0)
    s = _ramp(n) * s_v[-1]  # slow at both ends, like the demonstrations (minimum jerk)
    return np.column_stack([np.interp(s, s_v, V[:, j]) for j in range(V.shape[1])])


def _rounded(V: np.ndarray, n: int) -> np.ndarray:
    """``_resample(V, n)`` with its corners rounded: the path, resampled evenly along its length
    (:data:`ROUND_SAMPLES`), smoothed by :data:`ROUND_PASSES` passes of the (1/4, 1/2, 1/4) kernel
    with both ends fixed (a Gaussian of ~``sqrt(passes / 2)`` samples), then resampled as ``_resample``.
    RRT-Connect's vertices are kinks: their jerk, not the demonstration's."""
    if len(V) < 3:
        return _resample(V, n)
    seg = np.linalg.norm(np.diff(V, axis=0), axis=1)
    s_v = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, s_v[-1], ROUND_SAMPLES)
    D = np.column_stack([np.interp(s, s_v, V[:, j]) for j in range(V.shape[1])])
    for _ in range(ROUND_PASSES):
        D[1:-1] = 0.25 * D[:-2] + 0.5 * D[1:-1] + 0.25 * D[2:]
    return _resample(D, n)


def _rrt_connect(
    sp: SearchProblem, time_limit: float, seed: int, step: float | None = None, valid=None, checks: int = RRT_CHECKS
):
    """OMPL RRT-Connect + ``simplifyMax`` from the LfD's start to its goal: vertices (V, nv) or None, the
    motion step used (rad), and ``dict(checks=..., time_cap=...)``.

    Validity: ``valid`` (default ``sp.state_valid``, or ``sp.in_collision``), with motions checked every ``step``
    rad of joint-space length (default ``sp.step``); ``step = 0`` means MoveIt's resolution
    (:data:`COARSE_FRACTION` of the space's extent). The search stops after ``checks`` validity tests
    (the same seed then gives the same path on any machine), or, as a safety cap, after
    ``time_limit`` seconds (``time_cap`` True: the path then depends on the machine's speed).
    Raises :class:`LfdPsoError` without OMPL.
    """
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        raise LfdPsoError(
            "the sampling seed needs OMPL: pip install 'lfdpso_pin[ompl]' (or plan with search stages without it)"
        ) from None
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL takes 0 as "no seed"
    nv = sp.P_lfd.shape[1]
    space = ob.RealVectorStateSpace(nv)
    bounds = ob.RealVectorBounds(nv)
    for i in range(nv):
        bounds.setLow(i, float(sp.lower[i]))
        bounds.setHigh(i, float(sp.upper[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    buf = np.empty((1, nv))
    test = valid or sp.state_valid or (lambda q: not bool(sp.in_collision(q[None])[0]))
    count = [0]

    def valid(state):
        count[0] += 1
        for i in range(nv):
            buf[0, i] = state[i]
        return bool(test(buf[0]))  # OMPL takes a Python bool only

    si.setStateValidityChecker(valid)
    extent = space.getMaximumExtent()
    step = sp.step if step is None else step
    fraction = step / extent if step > 0 else COARSE_FRACTION
    si.setStateValidityCheckingResolution(fraction)
    si.setup()
    start, goal = space.allocState(), space.allocState()
    for i in range(nv):
        start[i], goal[i] = float(sp.P_lfd[0, i]), float(sp.P_lfd[-1, i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    deadline = time.perf_counter() + float(max(time_limit, 1e-3))
    # RRT-Connect asks the condition once per iteration, after that iteration's validity tests: a
    # budget of tests ends it at the same iteration on every machine; the deadline is the cap.
    cap = [False]

    def done() -> bool:
        if count[0] >= checks:
            return True
        cap[0] = time.perf_counter() > deadline
        return cap[0]

    solved = planner.solve(ob.PlannerTerminationCondition(done))
    info = dict(checks=count[0], time_cap=bool(cap[0]))
    if not (solved and pdef.hasExactSolution()):
        return None, fraction * extent, info
    path = pdef.getSolutionPath()
    og.PathSimplifier(si).simplifyMax(path)  # deterministic (simplify() is time-bounded)
    V = np.array([[path.getState(k)[i] for i in range(nv)] for k in range(path.getStateCount())])
    return V, fraction * extent, info


def _stage_sampling(sp: SearchProblem, seed: int, clock: _Clock, record: dict, best: list) -> None:
    # With the margin beyond R_safe, MoveIt's motion resolution first (~6 cm of link travel on a
    # Panda: fast, and the margin covers most of what it skips), then, only if its plan fails the
    # exact check, the step at which the margin proves the motions clear (sp.step). Where the
    # margin closes the way (a narrow shelf), no margin: RRT-Connect at R_safe, MoveIt's resolution.
    # Each try stops after RRT_CHECKS validity tests (or at the time limit, the cap).
    tries = [("rrt-connect", sp.state_valid, 0.0), ("rrt-connect fine", sp.state_valid, sp.step)]
    if sp.state_valid_tight is not None:
        tries.append(("rrt-connect tight", sp.state_valid_tight, 0.0))
    record["rrt_connect_s"] = 0.0
    unsolved = set()
    for name, valid, step in tries:
        if valid in unsolved:  # a finer step of a test that found no path finds none either
            continue
        if clock.left() <= 0:
            record["timed_out"] = True
            return
        t0 = time.perf_counter()
        try:
            V, record["motion_step_rad"], info = _rrt_connect(sp, clock.left(), seed, step, valid)
        except LfdPsoError as exc:
            record["skipped"] = str(exc)
            return
        record["rrt_connect_s"] += time.perf_counter() - t0
        record["rrt_connect_checks"] = record.get("rrt_connect_checks", 0) + info["checks"]
        if info["time_cap"]:
            record["timed_out"] = True
        if V is None:
            record["candidates"].append(dict(seed=name, clear=False, fitness=None, found=False))
            unsolved.add(valid)
            continue
        Q, R = _resample(V, sp.P_lfd.shape[0]), _rounded(V, sp.P_lfd.shape[0])
        Q[[0, -1]] = R[[0, -1]] = sp.P_lfd[[0, -1]]
        # The polish starts from the rounded path; the path as planned is the last resort.
        _try(sp, R - sp.P_lfd, name, record, best, fallback=Q - sp.P_lfd)
        if best:
            return


def global_search(
    sp: SearchProblem, *, seed: int | None, time_limit: float, sampling: bool = True, only=None, skip=()
) -> SearchResult:
    """Run the stages of the module docstring until one gives a clear plan, within ``time_limit``.

    Parameters
    ----------
    sp : SearchProblem
    seed : int or None
        Seeds the search's ``numpy.random.Generator`` (and OMPL's generator).
    time_limit : float
        Seconds from now. A stage starts only while time is left, and the sampling seed gets
        what is left as its limit; a swarm or polish that has started finishes.
    sampling : bool, default True
        Allow the ``"sampling-seed"`` stage (it is skipped, and says so, when OMPL is missing).
    only, skip : collection of str, optional
        Run only the stages in ``only`` (default: all), and none in ``skip`` (the planner runs the
        sampling seed before the hybrid on a far LfD, then the others after it). Each stage draws
        from its own generator, spawned by its place in :data:`SEARCH_STAGES`, so a stage gives
        the same candidates whichever others run.

    Returns
    -------
    SearchResult
    """
    clock = _Clock(time.perf_counter() + float(time_limit))
    ss = np.random.SeedSequence(seed)
    result = SearchResult()
    for stage, child in zip(SEARCH_STAGES, ss.spawn(len(SEARCH_STAGES))):
        if (only is not None and stage not in only) or stage in skip or (stage == "sampling-seed" and not sampling):
            continue
        if clock.left() <= 0:
            result.timed_out = True
            break
        t0 = time.perf_counter()
        record = dict(stage=stage, n_evaluations=0, candidates=[])
        best: list = []
        rng = np.random.default_rng(child)
        if stage == "retarget":
            _stage_retarget(sp, rng, clock, record, best)
        elif stage == "via-point":
            _stage_via(sp, rng, clock, record, best)
        else:
            _stage_sampling(sp, int(child.generate_state(1)[0] % (2**31 - 2)), clock, record, best)
        record["time_s"] = time.perf_counter() - t0
        result.stages.append(record)
        if record.get("timed_out"):
            result.timed_out = True
        if best:
            result.plan, _, result.seed = best[0]
            result.stage = stage
            break
    return result
