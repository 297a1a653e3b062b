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

from ..errors import InfeasibleError, LfdPsoError, UnreachableError
from ..world.goals import Goal, pose_query
from .demonstrations import min_jerk

__all__ = ["demonstrated_goals", "generalizer_query", "goal_configuration", "lfd_trajectory", "GOAL_IK_RESTARTS"]

#: Seeded random restarts of the goal refinement's IK after the attempt seeded with the generalized goal.
GOAL_IK_RESTARTS = 8
#: Seeds of the goal refinement's IK from the demonstrations' own goal configurations (nearest to the
#: generalized goal first), tried after the random restarts when no solution so far is clear, and
#: then GOAL_IK_RANDOM_EXTRA more random restarts, until one is clear. Measured on MotionBenchMaker's
#: table_pick problem 10 (pose goal beside a table object): all 5 solutions of the 9 first attempts
#: touched the scene.
GOAL_IK_EXTRA = 8
#: The random restarts after the demonstrations' goal configurations, while no solution is clear.
#: Measured on table_pick problem 62 (pose goal between two objects): the first 25 attempts gave 12
#: solutions, all in contact (several pressed against joint limits); 40 random restarts gave 4 clear ones.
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
) -> tuple[np.ndarray, dict]:
    """The goal configuration (angles) of a request, and what was done to find it.

    A configuration goal is used as given. Otherwise the generalized goal configuration ``g`` is
    refined by IK on the goal's position or pose (:meth:`lfdpso_pin.Robot.ik`, converged to 1e-3 of
    ``position_tol``, one radian of orientation error weighed as ``position_tol / orientation_tol``
    metres), seeded with ``g``. That solution is taken when ``clear(angles)`` holds; otherwise
    :data:`GOAL_IK_RESTARTS` seeded random restarts are tried, and among all solutions within the
    tolerances the clear one closest to ``g`` (joint distance) is taken. The restarts' generator is
    seeded with 0: the goal configuration of a request does not depend on the swarm's seed. When
    every solution is in contact and ``repel`` is given (``repel(angles) -> (depth, gradient)``: the
    arm's penetration beyond a margin and its gradient), the solutions are moved along their
    self-motion manifolds away from the obstacles (:data:`GOAL_REPEL_SOLUTIONS`).

    Returns
    -------
    angles : ndarray (nv,)
    info : dict
        ``method`` ("given" or "ik"), ``attempts``, ``solutions`` (within tolerance), ``repelled``
        (in-contact solutions moved along their self-motion manifolds, 0 unless all were), ``time_s``
        (wall) and ``cpu_time_s`` (this process's CPU time),
        ``generalized_goal_position_error_m`` / ``_orientation_error_rad`` (of ``g``: how far the
        generalizer alone was), ``joint_change_rad`` (from ``g`` to the solution).

    Raises
    ------
    UnreachableError
        No solution within the tolerances (:meth:`Robot.ik`'s message: the closest gap).
    InfeasibleError
        Every solution found puts the arm within R_safe of an obstacle or of itself.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    if goal.kind == "configuration":
        return np.array(goal.q), {"method": "given", "time_s": 0.0, "cpu_time_s": 0.0}
    target = robot.ik_target(goal.placement if goal.kind == "pose" else goal.position, position_tol / orientation_tol)
    tol = 1e-3 * position_tol
    g = np.clip(np.asarray(g, dtype=float), robot.lower, robot.upper)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    solutions, best, attempts = [], None, 0

    def nearest_turn(a):  # a continuous joint: the turn closest to the generalized goal
        return np.where(np.isfinite(robot.lower), a, g + np.angle(np.exp(1j * (a - g))))

    seeds = np.zeros((0, len(g))) if seeds is None else np.asarray(seeds, dtype=float)
    if seeds.ndim != 2 or seeds.shape[1] != len(g):  # none, or another robot's: no extra seeds
        seeds = np.zeros((0, len(g)))
    seeds = np.clip(seeds[np.argsort(np.linalg.norm(seeds - g, axis=1), kind="stable")][:GOAL_IK_EXTRA], lo, hi)
    first = 1 + GOAL_IK_RESTARTS
    for k in range(first + len(seeds) + GOAL_IK_RANDOM_EXTRA):
        if k >= first and any(ok for _, ok, _ in solutions):
            break  # the extra seeds only while nothing is clear
        if k == 0:
            q0 = g
        elif first <= k < first + len(seeds):
            q0 = seeds[k - first]
        else:
            q0 = rng.uniform(lo, hi)
        a, err, _ = robot.ik_attempt(target, q0, tol=tol)
        attempts += 1
        a = nearest_turn(a)
        if best is None or err < best[1]:
            best = (a, err)
        dp, dr = robot.ik_errors(target, a)
        if not (dp <= position_tol and (dr is None or dr <= orientation_tol)):
            continue
        ok = True if clear is None else bool(clear(a))
        solutions.append((float(np.linalg.norm(a - g)), ok, a))
        if k == 0 and ok:
            break
    repelled = 0
    if repel is not None and clear is not None and solutions and not any(ok for _, ok, _ in solutions):
        for _, _, a in sorted(solutions, key=lambda x: x[0])[:GOAL_REPEL_SOLUTIONS]:
            a = nearest_turn(_repel(robot, target, a, repel, tol))
            repelled += 1
            dp, dr = robot.ik_errors(target, a)
            if dp <= position_tol and (dr is None or dr <= orientation_tol) and bool(clear(a)):
                solutions.append((float(np.linalg.norm(a - g)), True, a))
                break
    g_dp, g_dr = robot.ik_errors(target, g)
    info = {
        "method": "ik",
        "attempts": attempts,
        "solutions": len(solutions),
        "repelled": repelled,
        "time_s": time.perf_counter() - t0,
        "cpu_time_s": time.process_time() - c0,
        "generalized_goal_position_error_m": g_dp,
        "generalized_goal_orientation_error_rad": g_dr,
    }
    if not solutions:  # the IK's own message: the closest gap, and whether it was still converging
        robot.ik(target, best[0], tol=tol, restarts=0)
        raise UnreachableError(f"no IK solution within the goal tolerances for the goal {goal.describe()}")
    free = [x for x in solutions if x[1]]
    if not free:
        raise InfeasibleError(
            f"infeasible request: all {len(solutions)} IK solutions found for the goal {goal.describe()} put the "
            f"arm within R_safe ({r_safe:.4g} m) of an obstacle or of itself (self-collision)"
        )
    dist, _, a = min(free, key=lambda x: x[0])
    info["joint_change_rad"] = dist
    return a, info
