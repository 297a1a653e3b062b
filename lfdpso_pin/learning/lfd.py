"""The LfD trajectory of a request: from its start, exactly, to a goal configuration that reaches its goal.

:func:`lfd_trajectory` is what :meth:`lfdpso_pin.LfdPsoPlanner.problem` adapts: the generalizer's
prediction for the goal query (:func:`generalizer_query`), its goal configuration refined by IK
on the goal's position or pose (:func:`goal_configuration`), and the DMP rolled out from the start
to that configuration.

What a new start does to the learned motion
-------------------------------------------
The DMP's ``y0`` is the start, while ``w`` and ``tau`` stay the generalizer's prediction for the
goal query. In Ude's form the forcing term ``f(x) = x sum_i w_i psi_i(x) / sum_i psi_i(x)`` does not
scale with ``g - y0``, and the rollout is linear (:mod:`lfdpso_pin.dmp`):
``y(s) = y0 a(s) + g (1 - a(s)) + M(s) w``. A start ``y0 + d`` instead of the demonstrations' ``y0``
adds ``d (a(s) - a(1) b(s))`` to the motion to the same goal: the spring's response to the offset,
fading from ``d`` at the start to 0 at the goal (``b`` is the end blend below), and the learned
shape ``M w`` is kept as it is. A start a few cm (end effector) from the demonstrations' start
therefore keeps the demonstrated shape up to that fading offset; a start far from it keeps the
shape's details but not their purpose (an approach direction learned from the home pose, say).

Why an end blend: Ude's DMP with the paper's gains has not settled at ``t = tau`` (the response to
``y0`` is still ``a(1) = 0.41`` there), so a rollout to another goal than the generalized one, or
from another start than the demonstrations', ends off it. The residual ``e = g - y(tau)`` is added
along the minimum-jerk blend ``b(s) = 10 s^3 - 15 s^4 + 6 s^5`` (zero velocity and acceleration at
both ends), and the endpoints are then set exactly.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InfeasibleError, LfdPsoError
from ..world.goals import Goal, pose_query
from ..world.ik_solutions import IKSolution, count_branches, nearest_turns, revolute_mask
from .demonstrations import min_jerk

__all__ = ["demonstrated_goals", "generalizer_query", "goal_configuration", "lfd_trajectory", "GOAL_IK_RESTARTS"]

#: The numerical IK's restarts for a goal (:class:`lfdpso_pin.world.ik_numeric.LevenbergMarquardtIK`, used where
#: no closed form fits the arm or the goal kind), after its starts at the start configuration and the seeds, and
#: its CPU budget (s).
GOAL_IK_RESTARTS, GOAL_IK_BUDGET = 64, 0.5
#: Distinct solutions the numerical goal IK looks for (a choice of clear ones), unless it saturates first.
GOAL_IK_SOLUTIONS = 8
#: Seeds of the goal IK besides the generalized goal: the demonstrations' own goal configurations, nearest to the
#: generalized goal first, at most this many (the numerical solver starts from them; the Panda family's q7 sweep
#: includes their q7). Measured on MotionBenchMaker's table_pick problem 10 (pose goal beside a table object):
#: with the former DLS restarts, all 5 solutions of the 9 first attempts touched the scene.
GOAL_IK_EXTRA = 8
#: A numerical search whose solutions are all in contact runs again with this many more restarts (another seed).
#: Measured on table_pick problem 62 (pose goal between two objects), with the former DLS restarts: the first 25
#: attempts gave 12 solutions, all in contact (several pressed against joint limits); 40 more gave 4 clear ones.
GOAL_IK_RANDOM_EXTRA = 32


#: The goal refinement's last resort when every IK solution found puts the arm within R_safe of an
#: obstacle: each of them (nearest to the generalized goal first, at most GOAL_REPEL_SOLUTIONS) is moved
#: along its self-motion manifold (the null space of the IK task, :meth:`lfdpso_pin.Robot.ik_null_space`)
#: down the gradient of the arm's penetration, re-converged on the goal after each step of at most
#: GOAL_REPEL_STEP rad, for up to GOAL_REPEL_STEPS steps. Measured on MotionBenchMaker's table_pick
#: (Panda meshes, pose goals beside the table's objects): 5 of its 100 problems had every IK solution in
#: contact (random DLS restarts converge on that pose in 2-3 of 30); from the first in-contact solution
#: the null-space descent cleared 3 of the 5 in 6-10 steps (0.04-0.25 s). On bookshelf_small problem 89
#: (14 solutions, all in contact) the 6th solution descended was the first to clear.
GOAL_REPEL_SOLUTIONS = 16
GOAL_REPEL_STEPS = 40
GOAL_REPEL_STEP = 0.05


def _repel(robot, target, a, repel, tol: float) -> np.ndarray:
    """Move angles ``a`` (a solution of ``target``) along its self-motion manifold down ``repel``'s gradient.

    ``repel(a) -> (depth, gradient)``: the arm's summed penetration and its gradient in the angles. Each
    step is the gradient's component in the task's null space, scaled to at most GOAL_REPEL_STEP rad,
    clipped to the joint limits and re-converged on the target by one IK descent (so the pose error
    of a step stays at the IK tolerance). Stops when the depth is zero or the step vanishes.
    """
    for _ in range(GOAL_REPEL_STEPS):
        depth, grad = repel(a)
        if not depth > 0.0:
            break
        V = robot.ik_null_space(target, a)
        d = -(V.T @ (V @ grad))
        big = float(np.abs(d).max(initial=0.0))
        if not big > 1e-12:
            break
        a, _, _ = robot.ik_attempt(target, np.clip(a + d * (GOAL_REPEL_STEP / big), robot.lower, robot.upper), tol=tol)
    return a


def generalizer_query(generalizer, goal: Goal) -> np.ndarray:
    """What the generalizer is asked for ``goal``: its position, or the 6-D pose query
    (:func:`lfdpso_pin.goals.pose_query`) of a model fitted on goal poses, where a position goal
    asks for the demonstrations' mean orientation."""
    ref = getattr(generalizer, "orientation_reference_", None)
    if ref is None:
        return np.array(goal.position)
    return pose_query(goal.position, goal.rotation, ref)


def predict(generalizer, robot, query, start):
    """The generalizer's trajectory for ``query`` from ``start`` (angles), and its generalized goal
    configuration ``g`` (the predicted DMP goal; the last sample for a generalizer without DMP
    parameters). Returns ``(t, q (N, nv), g (nv,), params or None)``."""
    gen, params = generalizer, None
    if hasattr(gen, "predict_params") and hasattr(gen, "dmp_"):
        params = gen.predict_params(query, y0=start)
        t, q = gen.dmp_.rollout(
            gen.n_samples_, weights=params["weights"], tau=params["tau"], goal=params["goal"], y0=start
        )
    else:
        t, q = gen.predict(query)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.nv:  # joint angles (arms engineer)
        raise LfdPsoError(
            f"the generalizer returned trajectories of shape {q.shape}, but robot "
            f"{robot.name!r} has {robot.nv} joints: was it trained on another robot?"
        )
    g = q[-1].copy() if params is None else np.asarray(params["goal"], dtype=float)
    return np.asarray(t, dtype=float), q, g, params


def lfd_trajectory(generalizer, robot, q_pred, params, start, q_goal) -> np.ndarray:
    """The LfD trajectory from ``start`` exactly to ``q_goal`` exactly (angles, (N, nv)).

    A DMP generalizer is rolled out with ``y0 = start``, ``g = q_goal`` and its predicted ``w`` and
    ``tau`` (``params``); any other generalizer's prediction ``q_pred`` is used as it is. Both get
    the end blend of the module docstring; samples between the ends are clipped into the limits.
    """
    if params is not None:
        gen = generalizer
        _, q = gen.dmp_.rollout(gen.n_samples_, weights=params["weights"], tau=params["tau"], goal=q_goal, y0=start)
    else:
        q = np.array(q_pred, dtype=float)
    blend = min_jerk(np.zeros(1), np.ones(1), np.linspace(0.0, 1.0, len(q)))[0]  # (N, 1): b(s)
    q = q + (q_goal - q[-1]) * blend + (start - q[0]) * (1.0 - blend)
    q = np.clip(q, robot.lower, robot.upper)
    q[0], q[-1] = start, q_goal
    return q


def demonstrated_goals(generalizer) -> np.ndarray:
    """The goal configurations of a DMP generalizer's demonstrations, (M, nv); (0, 0) without them."""
    Y, dmp = getattr(generalizer, "Y_train_", None), getattr(generalizer, "dmp_", None)
    if Y is None or dmp is None or not hasattr(generalizer, "n_joints_"):
        return np.zeros((0, 0))
    nq, K = int(generalizer.n_joints_), dmp.n_basis
    return np.asarray(Y, dtype=float)[:, nq * K + 1 : nq * K + 1 + nq]


def _preference(solutions, start, g) -> list[int]:
    """The solutions' indices, preferred first: the branch nearest ``start``, then nearest ``g`` within it.

    A branch's distance is its nearest member's (joint-space norm, rad; the solutions are on the turns
    nearest the start already): the branch decides where the arm goes (which elbow, which wrist, which
    turn), and the start is where it comes from. Within a branch (the Panda family's run of q7, a
    self-motion manifold; all of a numerical search's solutions, which it does not tell apart) the
    member nearest the generalized goal keeps the learned posture.
    """
    d_start = [float(np.linalg.norm(s.angles - start)) for s in solutions]
    d_g = [float(np.linalg.norm(s.angles - g)) for s in solutions]
    near: dict[str, float] = {}
    for k, s in enumerate(solutions):
        near[s.branch] = min(near.get(s.branch, np.inf), d_start[k])
    return sorted(range(len(solutions)), key=lambda k: (near[solutions[k].branch], d_g[k], k))


def _choose(solutions, start, g, is_clear) -> int | None:
    """The preferred clear solution (:func:`_preference` among the clear ones), testing as few as it can.

    The branch nearest the start among clear members is the branch of the clear solution nearest the
    start: the solutions are tested nearest the start first until one is clear, then that branch's
    members nearest ``g`` first. ``is_clear(k)`` tests (and remembers) solution ``k``.
    """
    by_start = sorted(range(len(solutions)), key=lambda k: (float(np.linalg.norm(solutions[k].angles - start)), k))
    first = next((k for k in by_start if is_clear(k)), None)
    if first is None:
        return None
    members = [k for k in range(len(solutions)) if solutions[k].branch == solutions[first].branch]
    members.sort(key=lambda k: (float(np.linalg.norm(solutions[k].angles - g)), k))
    return next(k for k in members if is_clear(k))


def goal_configuration(
    robot,
    goal: Goal,
    g,
    *,
    position_tol: float,
    orientation_tol: float,
    clear=None,
    r_safe: float = 0.0,
    seeds=None,
    repel=None,
    start=None,
    prior=None,
) -> tuple[np.ndarray, dict]:
    """The goal configuration (angles) of a request, and what was done to find it.

    A configuration goal is used as given (a continuous joint on its turn nearest ``start``). For a
    position or pose goal, :meth:`lfdpso_pin.Robot.ik_solutions` lists the solutions within the joint
    limits (converged to 1e-3 of ``position_tol``, one radian of orientation error weighed as
    ``position_tol / orientation_tol`` metres): every branch from a closed form (the UR and Panda
    families, 3-joint arms), or bounded Levenberg–Marquardt from the start, ``g``, the ``seeds`` and
    :data:`GOAL_IK_RESTARTS` restarts. Then the choice:

    1. clear: ``clear(angles)`` holds (the caller's whole test: obstacles, and self-collision where
       the caller checks it);
    2. nearest the start: the 2π rule (a joint whose limits span more than 2π, or a continuous one, on
       its turn nearest the start) and the branch whose nearest clear member is nearest the start;
    3. nearest the generalized goal ``g`` within that branch (:func:`_preference`), testing ``clear``
       on as few solutions as that takes (:func:`_choose`).

    A numerical search with nothing clear runs again (:data:`GOAL_IK_RANDOM_EXTRA` restarts). When
    every solution is in contact and ``repel`` is given (``repel(angles) -> (depth, gradient)``: the
    arm's penetration beyond a margin and its gradient), the solutions are moved along their
    self-motion manifolds away from the obstacles, in the order of the choice above
    (:data:`GOAL_REPEL_SOLUTIONS`), whatever solver found them.

    ``prior``: an earlier :meth:`~lfdpso_pin.Robot.ik_solutions` of a position goal from ``start`` at this
    tolerance (``1e-3 * position_tol``; the planner's reachability check): its search's descent from the start
    is the one the searches here begin with, so they take it instead of running it again (the same angles); a
    closed form that ignores the seeds (``uses_seeds`` False: the 3-joint arms') is not solved again.

    Returns
    -------
    angles : ndarray (nv,)
    info : dict
        ``method`` ("given" or "ik"); ``solver`` and ``searched`` (what the IK searched, in words);
        ``solutions`` (within tolerance) and ``solutions_by_branch``; ``clear_tests`` (solutions tested)
        and ``clear_solutions`` (of those, clear); ``branch``
        and ``found`` (the chosen solution's branch and how it was found); ``attempts`` (solver calls);
        ``repelled`` (in-contact solutions moved along their self-motion manifolds, 0 unless all
        were); ``ik_cpu_time_s`` (the solvers'), ``time_s`` (wall) and ``cpu_time_s`` (the whole
        choice, clear tests included); ``generalized_goal_position_error_m`` / ``_orientation_error_rad``
        (of ``g``: how far the generalizer alone was); ``joint_change_rad`` (from ``g`` to the
        solution) and ``start_distance_rad`` (from ``start``).

    Raises
    ------
    UnreachableError
        No solution within the tolerances: from a closed form, the target is out of reach within
        the limits; from the numerical search, :class:`~lfdpso_pin.errors.IKNotFoundError` says what
        was searched and the closest pose found.
    InfeasibleError
        Every solution found puts the arm within R_safe of an obstacle or of itself.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    g = np.clip(np.asarray(g, dtype=float), robot.lower, robot.upper)
    start = g if start is None else np.asarray(start, dtype=float)
    revolute = revolute_mask(robot.model)
    continuous = revolute & ~(np.isfinite(robot.lower) & np.isfinite(robot.upper))
    if goal.kind == "configuration":
        a = np.array(goal.q, dtype=float)
        a[continuous] = nearest_turns(a, start, robot.lower, robot.upper, continuous)[0][continuous]
        return a, {"method": "given", "time_s": 0.0, "cpu_time_s": 0.0}
    target = robot.ik_target(goal.placement if goal.kind == "pose" else goal.position, position_tol / orientation_tol)
    tol = 1e-3 * position_tol
    extra = np.zeros((0, len(g))) if seeds is None else np.asarray(seeds, dtype=float)
    if extra.ndim != 2 or extra.shape[1] != len(g):  # none, or another robot's: no extra seeds
        extra = np.zeros((0, len(g)))
    extra = extra[np.argsort(np.linalg.norm(extra - g, axis=1), kind="stable")][:GOAL_IK_EXTRA]
    seeds = np.clip(np.vstack([g, extra]), robot.lower, robot.upper)
    search = {"max_solutions": GOAL_IK_SOLUTIONS, "time_budget": GOAL_IK_BUDGET}
    same = prior is not None and goal.kind == "position" and np.array_equal(np.asarray(prior.target), target)
    if same and prior.start_descent is not None:
        search["first"] = prior.start_descent
    closed = robot.ik_solvers()[0]
    if same and prior.complete and closed is not None and not closed.uses_seeds and prior.solver == closed.label:
        result = prior  # a closed form that ignores the seeds lists what it listed for the check
    else:
        result = robot.ik_solutions(target, start, tol=tol, seeds=seeds, restarts=GOAL_IK_RESTARTS, **search)
    results = [result]
    solutions = list(result)
    tested: dict[int, bool] = {}

    def is_clear(k: int) -> bool:
        if k not in tested:
            tested[k] = True if clear is None else bool(clear(solutions[k].angles))
        return tested[k]

    chosen = _choose(solutions, start, g, is_clear)
    if chosen is None and not result.complete:  # a search, with nothing clear: search on, with other restarts
        results.append(robot.ik_solutions(target, start, tol=tol, restarts=GOAL_IK_RANDOM_EXTRA, seed=1, **search))
        solutions += [s for s in results[-1] if all(np.max(np.abs(s.angles - t.angles)) > 1e-3 for t in solutions)]
        chosen = _choose(solutions, start, g, is_clear)
    info = {
        "method": "ik",
        "solver": result.solver,
        "searched": "; ".join(r.searched for r in results),
        "attempts": len(results),
        "solutions": len(solutions),
        "solutions_by_branch": count_branches(solutions),
        "ik_cpu_time_s": sum(r.cpu_time_s for r in results),
    }
    if not solutions:
        raise result.refusal(robot.name, f"the goal {goal.describe()}")
    repelled = 0
    if chosen is None and repel is not None and clear is not None:
        # Every solution in contact: down the penetration along the self-motion manifold, preferred first.
        for k in _preference(solutions, start, g)[:GOAL_REPEL_SOLUTIONS]:
            s = solutions[k]
            a = _repel(robot, target, s.angles.copy(), repel, tol)
            a, margin = nearest_turns(a, start, robot.lower, robot.upper, revolute)
            repelled += 1
            dp, dr = robot.ik_errors(target, a)
            if margin >= 0.0 and dp <= position_tol and (dr is None or dr <= orientation_tol) and bool(clear(a)):
                method = f"{s.method}, then the null-space descent out of contact"
                solutions.append(IKSolution(a, s.branch, method, dp, dr))
                chosen = len(solutions) - 1
                tested[chosen] = True
                break
    g_dp, g_dr = robot.ik_errors(target, g)
    info.update(
        solutions=len(solutions),
        clear_tests=len(tested),
        clear_solutions=int(sum(tested.values())),
        repelled=repelled,
        time_s=time.perf_counter() - t0,
        cpu_time_s=time.process_time() - c0,
        generalized_goal_position_error_m=g_dp,
        generalized_goal_orientation_error_rad=g_dr,
    )
    if chosen is None:
        raise InfeasibleError(
            f"infeasible request: all {len(solutions)} IK solutions found for the goal {goal.describe()} put the "
            f"arm within R_safe ({r_safe:.4g} m) of an obstacle or of itself (self-collision) ({result.searched})"
        )
    a = np.array(solutions[chosen].angles)
    info.update(
        branch=solutions[chosen].branch,
        found=solutions[chosen].method,
        joint_change_rad=float(np.linalg.norm(a - g)),
        start_distance_rad=float(np.linalg.norm(a - start)),
    )
    return a, info
