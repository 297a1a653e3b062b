"""IK solutions (#35): closed forms read from the model, a bounded numerical solver, honest refusals, the 2π rule.

Every check is against an independent reference: Pinocchio's FK on a fresh Data, the configuration a
target was made from, brute-force enumeration of whole turns.
"""

import pickle
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import (
    MPG,
    Box,
    Cylinder,
    IKNotFoundError,
    LfdPsoError,
    LfdPsoPlanner,
    UnreachableError,
    load_robot,
    make_demonstrations,
)
from lfdpso_pin.cli import main, summary
from lfdpso_pin.goals import as_goal, pose_from_xyzquat
from lfdpso_pin.lfd import goal_configuration
from lfdpso_pin.world.ik_analytic import PandaFamilyIK, ThreeJointPositionIK, URFamilyIK, analytic_solver
from lfdpso_pin.world.ik_numeric import LevenbergMarquardtIK
from lfdpso_pin.world.ik_solutions import SEARCHED
from lfdpso_pin.world.robot import Robot, example_robot_data_dir

FINGERS = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
#: The MotionBenchMaker case of #35: a goal configuration of the request, 0.1 mrad from joint 5's limit,
#: and the pose it puts panda_hand_tcp at (position, quaternion x y z w).
MBM_Q = np.array([-0.184492, 0.977559, -1.173717, -1.289201, -2.897191, 2.952628, 1.417874])
MBM_POSE = [0.45902, -0.696121, 0.404986, 0.394941, 0.586991, -0.393971, 0.586728]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def fresh_pose(robot, a) -> pin.SE3:
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(np.asarray(a)))
    return pin.SE3(pin.updateFramePlacement(robot.model, data, robot.ee_frame_id))


def reaches(robot, a, target, tol_p=1e-6, tol_r=1e-5) -> bool:
    """Independent check: within the limits, and FK on a fresh Data within the tolerances of the target."""
    if np.any(a < robot.lower) or np.any(a > robot.upper):
        return False
    M = fresh_pose(robot, a)
    if isinstance(target, pin.SE3):
        return bool(
            np.linalg.norm(M.translation - target.translation) <= tol_p
            and np.linalg.norm(pin.log3(M.rotation.T @ target.rotation)) <= tol_r
        )
    return bool(np.linalg.norm(M.translation - np.asarray(target)) <= tol_p)


def same_up_to_turns(a, b, tol=1e-7) -> bool:
    d = np.asarray(a) - np.asarray(b)
    return bool(np.max(np.abs(d - 2 * np.pi * np.round(d / (2 * np.pi)))) < tol)


def random_configurations(robot, n, near, rng):
    """``n`` uniform within the limits, the first ``near`` with one joint within 1 mrad of a limit."""
    Q = rng.uniform(robot.lower, robot.upper, (n, robot.nv))
    for k in range(near):
        j = k % robot.nv
        gap = rng.uniform(0.0, 1e-3)
        Q[k, j] = robot.lower[j] + gap if k % 2 else robot.upper[j] - gap
    return Q


def ur5_variant(tmp_path: Path, old: str, new: str) -> Robot:
    """The UR5's URDF with one string replaced, loaded as a plain URDF robot (no preset)."""
    share = example_robot_data_dir()
    text = (share / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf").read_text()
    assert text.count(old) == 1
    path = tmp_path / "ur5_variant.urdf"
    path.write_text(text.replace(old, new))
    return Robot.from_urdf(path, "tool0", package_dirs=[share])


# ---------------------------------------------------------------------------- which solver
def test_closed_forms_are_recognized_by_geometry_not_by_name(panda, ur5, arm, tmp_path):
    assert isinstance(ur5.ik_solvers()[0], URFamilyIK)
    assert isinstance(panda.ik_solvers()[0], PandaFamilyIK)
    assert isinstance(arm.ik_solvers()[0], ThreeJointPositionIK)
    share = example_robot_data_dir() / "example-robot-data/robots/ur_description/urdf"
    for name in ("ur3_robot.urdf", "ur10_robot.urdf"):
        robot = Robot.from_urdf(share / name, "tool0", package_dirs=[example_robot_data_dir()], convex_hulls=False)
        assert isinstance(analytic_solver(robot), URFamilyIK)
    # A forearm 7.5 cm longer than any UR's: the closed form follows the model, and FK confirms it.
    longer = ur5_variant(tmp_path, 'xyz="0.0 0.0 0.39225"', 'xyz="0.0 0.0 0.46725"')
    assert isinstance(analytic_solver(longer), URFamilyIK)
    q = np.array([0.3, -1.1, 1.4, -0.9, 1.2, 0.4])
    M = fresh_pose(longer, q)
    sols = longer.ik_solutions(M)
    assert len(sols) == 8 and all(reaches(longer, s.angles, M) for s in sols)
    assert any(same_up_to_turns(s.angles, q) for s in sols)
    # The 6th axis moved 1 cm off the 5th: no longer the family; the numerical solver takes over.
    skew = ur5_variant(tmp_path, 'xyz="0.0 0.0 0.09465"', 'xyz="0.01 0.0 0.09465"')
    assert analytic_solver(skew) is None
    sols = skew.ik_solutions(fresh_pose(skew, q))
    assert (
        sols.solver == LevenbergMarquardtIK.label
        and len(sols)
        and all(reaches(skew, s.angles, fresh_pose(skew, q)) for s in sols)
    )


def test_a_closed_form_plugs_in_as_the_robots_solver(ur5):
    robot = Robot(ur5.model, ur5.collision_model, ee_frame="tool0", q_ref=ur5.q_ref, ik_solver=URFamilyIK)
    assert isinstance(robot.ik_solver, URFamilyIK)
    q = np.array([0.3, -1.1, 1.4, -0.9, 1.2, 0.4])
    M = fresh_pose(robot, q)
    a = robot.ik(M, q + 0.05)  # the branch nearest the warm start
    assert same_up_to_turns(a, q) and reaches(robot, a, M)
    with pytest.raises(UnreachableError, match="unreachable for"):
        robot.ik(pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5])))
    with pytest.raises(LfdPsoError, match="not a UR-family"):
        Robot(ur5.model, ee_frame="wrist_2_link", ik_solver=URFamilyIK)


def test_the_lm_jacobian_is_the_task_error_s_derivative(ur5, arm):
    """Pose (the orientation rows through Jlog3) and position, against central finite differences."""
    rng = np.random.default_rng(4)
    for robot in (ur5, arm):
        lm = LevenbergMarquardtIK.for_robot(robot)
        for _ in range(5):
            a, b = rng.uniform(np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5), (2, robot.nv))
            M = fresh_pose(robot, b)
            target = robot.ik_target(M if robot.nv == 6 else M.translation)
            q, e = lm._ee_error(target, a)
            h = 1e-6
            fd = [
                (lm._ee_error(target, a - h * d)[1] - lm._ee_error(target, a + h * d)[1]) / (2 * h)
                for d in np.eye(robot.nv)
            ]
            np.testing.assert_allclose(lm.jacobian(target, q, e), np.array(fd).T, atol=1e-6)


# ---------------------------------------------------------------------------- FK round trips
@pytest.mark.parametrize("name", ["ur5", "paper-arm"])
def test_a_complete_closed_form_returns_the_configuration_a_target_came_from(name, arm, ur5):
    robot = ur5 if name == "ur5" else arm
    rng = np.random.default_rng(11)
    for q in random_configurations(robot, 40, 12, rng):
        M = fresh_pose(robot, q)
        target = M if name == "ur5" else M.translation
        sols = robot.ik_solutions(target, q)
        assert sols.complete and len(sols) >= 1
        assert all(reaches(robot, s.angles, target) for s in sols)
        assert any(same_up_to_turns(s.angles, q) for s in sols), (q, sols.angles)
        assert len({s.branch for s in sols}) == len(sols)  # one solution per branch


def test_the_panda_sweep_finds_every_random_pose_and_the_configuration_at_its_q7(panda):
    rng = np.random.default_rng(12)
    closed, _ = panda.ik_solvers()
    for q in random_configurations(panda, 40, 14, rng):
        M = fresh_pose(panda, q)
        sols = panda.ik_solutions(M)  # from q_ref: the sweep alone
        assert len(sols) >= 1 and all(reaches(panda, s.angles, M) for s in sols)
        # With q's q7 in the sweep (a seed), the closed form at that q7 lists q itself.
        seeded = closed.solutions(panda.ik_target(M), panda.q_ref, seeds=q[None])
        assert any(np.max(np.abs(s.angles - q)) < 1e-7 for s in seeded)


def test_the_numerical_solver_respects_the_limits_and_reaches_random_targets(panda, ur5, arm):
    rng = np.random.default_rng(13)
    for robot in (panda, ur5, arm):
        solver = LevenbergMarquardtIK.for_robot(robot, restarts=64, time_budget=1.0)
        for q in random_configurations(robot, 8, 4, rng):
            M = fresh_pose(robot, q)
            target = M if robot.nv > 3 else M.translation
            sols = robot.ik_solutions(target, solver=solver)
            assert not sols.complete and len(sols) >= 1
            assert all(reaches(robot, s.angles, target) for s in sols)


# ---------------------------------------------------------------------------- the 2π rule
def test_equivalent_turns_the_nearest_start_first(ur5):
    q = np.array([0.4, -1.256, 1.9, -2.2, -1.57, 0.3])
    M = fresh_pose(ur5, q)
    for start in (ur5.q_ref, ur5.q_ref + np.array([0, 2 * np.pi, 0, 0, 0, 0])):
        sols = ur5.ik_solutions(M, start)
        k = next(k for k, s in enumerate(sols) if same_up_to_turns(s.angles, q))
        a = sols[k].angles
        # brute force: of every whole-turn shift within the limits, this one is nearest the start
        every = sols.equivalents(k)
        assert len(every) == sols[k].equivalents == 2**5  # the elbow's limits span 2π only
        assert all(reaches(ur5, b, M) for b in every[:: len(every) // 4])
        assert np.all(np.abs(a - start) <= np.abs(every - start).min(axis=0) + 1e-12)
    near = ur5.ik_solutions(M, ur5.q_ref)
    assert any(abs(s.angles[1] - (-1.256)) < 1e-9 for s in near)


def test_the_ur5_side_grasp_takes_the_shoulder_turn_nearest_the_start(ur5):
    """#30: the goal IK chose shoulder_lift = 5.027 rad where -1.256 rad is as clear and nearer the start. A
    generalized goal on the far turn (as a generalizer that saw it would predict) no longer decides."""
    q_near = np.array([0.35, -1.256, 1.95, -2.265, -1.571, 0.35])  # a horizontal side grasp
    goal = as_goal(fresh_pose(ur5, q_near), ur5)
    g_far = q_near + np.array([0.0, 2 * np.pi, 0.0, 0.0, 0.0, 0.0])  # shoulder_lift 5.027
    a, info = goal_configuration(ur5, goal, g_far, position_tol=1e-3, orientation_tol=1e-2, start=ur5.q_ref)
    assert a[1] == pytest.approx(-1.256, abs=1e-6) and same_up_to_turns(a, q_near, 1e-6)
    assert info["solutions"] == 8 and info["solver"] == URFamilyIK.label
    assert info["start_distance_rad"] < np.linalg.norm(g_far - ur5.q_ref) - 2.9
    assert sum(info["solutions_by_branch"].values()) == 8


@pytest.mark.filterwarnings("ignore::lfdpso_pin.ExtrapolationWarning")
def test_the_ur5_side_grasp_plan_stays_on_the_near_shoulder_turn(ur5):
    """#30's new-user case, rebuilt: a UR5, a table, a bottle, a side grasp (tool0's z horizontal, 12 cm from
    the bottle's axis). Before, the goal IK took shoulder_lift = 5.027 rad (the generalized goal's turn) for
    this pose; the plan must end at -1.256 rad, the turn nearest the start, and succeed."""
    q_side = np.array([0.35, -1.256, 1.95, -0.694, 1.571, 0.35])
    M = fresh_pose(ur5, q_side)
    assert abs(M.rotation[2, 2]) < 1e-9  # a side grasp: the approach axis is horizontal
    axes = (np.linspace(0.35, 0.55, 3), np.linspace(0.0, 0.3, 3), np.linspace(0.15, 0.4, 3))
    demos = make_demonstrations(ur5, np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3))
    c = M.translation + 0.12 * M.rotation[:, 2]
    scene = [Box((0.55, 0.25, -0.03), (0.3, 0.4, 0.03), name="table"), Cylinder((c[0], c[1], 0.125), 0.03, 0.25)]
    plan = LfdPsoPlanner(ur5, MPG().fit(demos.queries, demos), scene, space="joint").plan(M)
    assert plan.success, plan.failures
    assert plan.q[-1][1] == pytest.approx(-1.256, abs=1e-6) and same_up_to_turns(plan.q[-1], q_side, 1e-6)
    assert reaches(ur5, plan.q[-1], M, tol_p=1e-3, tol_r=1e-2)
    assert np.abs(np.diff(plan.q, axis=0)).sum(axis=0)[1] < np.pi  # no near-full turn of the shoulder
    ik = plan.report.goal.ik  # the report: the solutions by branch and the IK's time
    assert ik["solver"] == URFamilyIK.label and sum(ik["solutions_by_branch"].values()) == ik["solutions"] >= 8
    assert ik["branch"] in ik["solutions_by_branch"] and 0.0 < ik["ik_cpu_time_s"] <= ik["cpu_time_s"]
    assert f"goal IK: {URFamilyIK.label}, {ik['solutions']} solutions on " in summary(plan)


# ---------------------------------------------------------------------------- the choice among solutions
def _preferred(sols, clear, start, g) -> int:
    """#35 item 3 by brute force over a solution list: among the clear solutions, the branch of the one nearest
    the start; in that branch, the one nearest the generalized goal ``g``."""
    A, branches = sols.angles, [s.branch for s in sols]
    ok = np.flatnonzero(clear)
    near = ok[np.argmin(np.linalg.norm(A[ok] - start, axis=1))]
    members = [k for k in ok if branches[k] == branches[near]]
    return members[int(np.argmin(np.linalg.norm(A[members] - g, axis=1)))]


def test_the_goal_ik_takes_the_clear_branch_nearest_the_start_then_the_solution_nearest_the_goal(panda):
    """#35 item 3 on every closed-form solution of a Panda pose: the solutions nearest the start touch the arm
    itself or a sphere, and the generalized goal is a clear solution of another branch; the choice is the brute
    force's (clear; the branch nearest the start; nearest the goal), and the report counts solutions by branch."""
    from lfdpso_pin import Sphere
    from lfdpso_pin.collision import CollisionScene
    from lfdpso_pin.world.self_collision import self_collision_of

    r_safe, start = 1e-3, panda.q_ref
    M = fresh_pose(panda, np.random.default_rng(49).uniform(panda.lower, panda.upper))
    own = self_collision_of(panda, r_safe)
    every = panda.ik_solutions(M, start)
    self_clear = own.clearance(every.angles) >= r_safe
    by_start = np.argsort(np.linalg.norm(every.angles - start, axis=1))
    assert not self_clear[by_start[0]]  # the nearest the start touches the arm itself
    # A sphere on the elbow of the nearest the start that clears itself: that one is not clear either.
    elbow = panda.frame_positions(every.angles[next(k for k in by_start if self_clear[k])], ["panda_link4"])[0]
    scene = CollisionScene(panda, [Sphere(elbow, 0.05)])

    def clear(a) -> bool:
        a = np.asarray(a)[None]
        return bool(own.clearance(a)[0] >= r_safe and scene.distances(a).min() >= r_safe)

    ok = np.array([clear(a) for a in every.angles])
    k = _preferred(every, ok, start, start)
    g = every.angles[[j for j in np.flatnonzero(ok) if every[j].branch != every[k].branch][-1]]  # another branch
    sols = panda.ik_solutions(M, start, seeds=g[None])  # what the goal IK lists (g among its seeds)
    ok = np.array([clear(a) for a in sols.angles])
    expected = _preferred(sols, ok, start, g)
    d_start = np.linalg.norm(sols.angles - start, axis=1)
    nearer = d_start < d_start[expected]
    assert np.any(nearer & ~ok & (own.clearance(sols.angles) < r_safe))  # nearer, in self-collision
    assert np.any(nearer & ~ok & (own.clearance(sols.angles) >= r_safe))  # nearer, on the sphere
    nearest_g = np.flatnonzero(ok)[np.argmin(np.linalg.norm(sols.angles[ok] - g, axis=1))]
    assert sols[nearest_g].branch != sols[expected].branch  # nearest the goal alone would choose otherwise
    a, info = goal_configuration(
        panda, as_goal(M, panda), g, position_tol=1e-3, orientation_tol=1e-2, clear=clear, start=start
    )
    np.testing.assert_allclose(a, sols.angles[expected], atol=1e-12)
    assert reaches(panda, a, M) and clear(a)
    assert info["branch"] == sols[expected].branch and info["solutions_by_branch"] == sols.by_branch()
    assert sum(info["solutions_by_branch"].values()) == info["solutions"] == len(sols)
    assert 0.0 < info["ik_cpu_time_s"] <= info["cpu_time_s"]


def test_a_searchs_solutions_are_one_branch_so_the_generalized_goal_decides_among_them(panda):
    """A numerical search cannot tell branches apart: among its solutions the one nearest the generalized goal
    is taken, not the one nearest the start (which made test_search's wall swing 0.28 rad instead of 1.4)."""
    g = panda.q_ref.copy()
    g[0] = 1.4
    position = panda.fk(g)  # a position goal: no closed form for the Panda, bounded LM
    a, info = goal_configuration(
        panda, as_goal(position, panda), g, position_tol=1e-3, orientation_tol=1e-2, start=panda.q_ref
    )
    assert info["solver"] == LevenbergMarquardtIK.label and list(info["solutions_by_branch"]) == [SEARCHED]
    assert info["solutions"] >= 2 and np.linalg.norm(a - g) < 1e-6 and reaches(panda, a, position)
    others = panda.ik_solutions(position, panda.q_ref)  # from the start (and restarts): a nearer solution
    assert min(np.linalg.norm(others.angles - panda.q_ref, axis=1)) < np.linalg.norm(a - panda.q_ref) - 0.1


def test_a_search_given_the_descent_from_the_start_finds_what_it_finds_without_it(panda):
    """The planner's reachability check and its goal search begin with the same descent from the start: the goal
    search takes the check's (``prior``) and ends with the same solutions, bit for bit, one descent fewer."""
    from lfdpso_pin.world import ik_numeric

    g = panda.q_ref + 0.2
    position = panda.fk(panda.q_ref + np.array([0.3, -0.2, 0.1, 0.2, 0.0, 0.1, 0.0]))
    start = panda.q_ref.copy()
    calls = []
    descend = ik_numeric.LevenbergMarquardtIK.descend

    def counted(self, *args):
        calls.append(1)
        return descend(self, *args)

    kwargs = dict(position_tol=1e-3, orientation_tol=1e-2, start=start)
    check = panda.ik_solutions(position, start, tol=1e-6)
    assert check.start_descent is not None and reaches(panda, check.start_descent[0], position, tol_p=1e-6)
    other = panda.ik_solutions(panda.fk(panda.q_ref + 0.1), start, tol=1e-6)  # another target's: not taken
    ik_numeric.LevenbergMarquardtIK.descend = counted
    try:
        a, info = goal_configuration(panda, as_goal(position, panda), g, **kwargs)
        n_alone = len(calls)
        b, info_b = goal_configuration(panda, as_goal(position, panda), g, prior=check, **kwargs)
        n_prior = len(calls) - n_alone
        c, _ = goal_configuration(panda, as_goal(position, panda), g, prior=other, **kwargs)
        n_other = len(calls) - n_alone - n_prior
    finally:
        ik_numeric.LevenbergMarquardtIK.descend = descend
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert info["solutions"] == info_b["solutions"] and reaches(panda, b, position)
    assert n_prior == n_alone - 1 and n_other == n_alone


def test_a_closed_form_that_ignores_seeds_is_not_solved_again_for_the_goal_but_the_panda_sweep_is(arm):
    """The 3-joint closed form lists the same solutions whatever the seeds: the goal IK takes the reachability
    check's (the same choice, bit for bit, by an independent FK check); the Panda's q7 sweep takes the seeds,
    so a pose goal's check would not stand for it (and the planner checks position goals only)."""
    assert not ThreeJointPositionIK.uses_seeds and PandaFamilyIK.uses_seeds
    g = arm.q_ref + np.array([0.3, -0.2, 0.4])
    position = arm.fk(g + 0.05)
    start = arm.q_ref.copy()
    check = arm.ik_solutions(position, start, tol=1e-6)
    assert check.complete and len(check)
    calls = []
    solve = ThreeJointPositionIK._solve

    def counted(self, *args):
        calls.append(1)
        return solve(self, *args)

    kwargs = dict(position_tol=1e-3, orientation_tol=1e-2, start=start)
    ThreeJointPositionIK._solve = counted
    try:
        a, info = goal_configuration(arm, as_goal(position, arm), g, **kwargs)
        b, info_b = goal_configuration(arm, as_goal(position, arm), g, prior=check, **kwargs)
    finally:
        ThreeJointPositionIK._solve = solve
    assert len(calls) == 1  # the first alone solved
    np.testing.assert_array_equal(a, b)
    assert info["solutions"] == info_b["solutions"] and info["branch"] == info_b["branch"]
    assert reaches(arm, b, position)


# ---------------------------------------------------------------------------- refusals
def test_closed_form_refusals_are_exact_and_numerical_ones_say_what_was_searched(panda, arm):
    far = pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5]))
    with pytest.raises(
        UnreachableError, match=r"unreachable for panda: closest end-effector pose .* mm and .* rad away"
    ):
        panda.ik_solutions(far).raise_if_empty(panda.name)
    with pytest.raises(UnreachableError, match=r"unreachable for paper-arm: .*out of the arm's reach"):
        arm.ik_solutions([0.0, 1.0, 0.0]).raise_if_empty(arm.name)
    numeric = LevenbergMarquardtIK.for_robot(panda, restarts=3, time_budget=1.0)
    res = panda.ik_solutions(far, solver=numeric)
    with pytest.raises(IKNotFoundError) as exc:
        res.raise_if_empty(panda.name)
    msg = str(exc.value)
    assert "unreachable" not in msg and "not exhaustive" in msg
    assert "bounded Levenberg-Marquardt from 4 of 4 starts (the start, 0 seeds, 3 Latin-hypercube restarts" in msg
    assert re.search(r"closest end-effector pose found within the joint limits is [0-9.e+]+ mm", msg)
    # The closest pose is at least as far as the reach allows: 2 m from the base, the arm is ~1.2 m long.
    assert res.closest.position_error > 0.5
    # A budget spent says so.
    cut = LevenbergMarquardtIK.for_robot(panda, restarts=1000, time_budget=1e-4)
    res = panda.ik_solutions(far, solver=cut)
    assert res.timed_out and "(budget spent)" in res.searched


def test_numerical_search_is_one_seed_one_result(panda):
    M = fresh_pose(panda, panda.q_ref + 0.3)
    a = panda.ik_solutions(M.translation, solver=LevenbergMarquardtIK.for_robot(panda, seed=5)).angles
    b = panda.ik_solutions(M.translation, solver=LevenbergMarquardtIK.for_robot(panda, seed=5)).angles
    np.testing.assert_array_equal(a, b)


def test_solvers_survive_pickling(arm):
    """Batch workers get robots by pickle: the solvers (thread-local Data inside) are rebuilt, not copied."""
    target = fresh_pose(arm, arm.q_ref).translation
    before = arm.ik_solutions(target).angles
    copy = pickle.loads(pickle.dumps(arm))
    np.testing.assert_array_equal(copy.ik_solutions(target).angles, before)
    solver = pickle.loads(pickle.dumps(LevenbergMarquardtIK.for_robot(arm)))
    assert len(solver.solutions(target, arm.q_ref))


# ---------------------------------------------------------------------------- MotionBenchMaker's case (#35)
def test_the_motionbenchmaker_goal_at_a_joint_limit_is_solved_and_planned(capsys, tmp_path):
    robot = load_robot("panda", collision="mesh", locked_joints=FINGERS)
    M = pose_from_xyzquat(MBM_POSE)
    assert reaches(robot, MBM_Q, M, tol_p=1e-6, tol_r=3e-6)  # the request's own configuration (6 digits)
    assert robot.upper[4] - abs(MBM_Q[4]) < 2e-4  # joint 5 is 0.1 mrad from its limit
    sols = robot.ik_solutions(M, tol=1e-6)
    assert len(sols) and all(reaches(robot, s.angles, M) for s in sols)
    closed, _ = robot.ik_solvers()
    seeded = closed.solutions(robot.ik_target(M), robot.q_ref, tol=1e-5, seeds=MBM_Q[None])
    assert any(np.max(np.abs(s.angles - MBM_Q)) < 1e-5 for s in seeded)
    out = tmp_path / "p.npz"
    code = main(
        ["plan", "--robot", "panda", "--collision", "mesh", "--lock", "panda_finger_joint1=0.04"]
        + ["--lock", "panda_finger_joint2=0.04", "--goal-pose", *map(str, MBM_POSE), "--space", "joint"]
        + ["--obstacle", "0", "0", "2", "0.05", "--no-progress", "--out", str(out)]
    )
    printed = capsys.readouterr().out
    assert code == 0 and "SUCCESS: reached the pose goal" in printed, printed
    # The summary gives the solutions by branch and the IK's time (#35 item 3).
    line = next(x for x in printed.splitlines() if x.startswith("goal IK: "))
    assert PandaFamilyIK.label in line, line
    assert re.search(r" \d+ solutions on \d+ branches, \d+ of \d+ tested clear; took .+; [0-9.e+-]+ ms CPU of IK", line)


# ---------------------------------------------------------------------------- continuous joints
def test_continuous_joints_take_the_turn_nearest_the_start_for_ik_and_configuration_goals():
    """The Kinova's 3 continuous joints (no limits): an IK solution, and a configuration goal given as a
    Pinocchio configuration (cos, sin), come on the turn nearest the start, the same placement of every link."""
    from lfdpso_pin import ConfigurationGoal

    share = example_robot_data_dir()
    kinova = Robot.from_urdf(
        share / "example-robot-data/robots/kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        package_dirs=[share],
    )
    cont = ~np.isfinite(kinova.lower)
    assert cont.sum() == 3 and kinova.ik_solvers()[0] is None  # no closed form: bounded LM
    q = np.clip(np.array([0.4, 2.9, 1.2, -2.5, 1.0, 2.8]), kinova.lower, kinova.upper)
    M = fresh_pose(kinova, q)
    start = q + np.where(cont, 2 * np.pi, 0.0)  # the same placement, one turn up on the continuous joints
    sols = kinova.ik_solutions(M, start, seeds=q[None])
    assert len(sols) and all(reaches(kinova, s.angles, M) for s in sols)
    assert all(np.all(np.abs(s.angles - start)[cont] <= np.pi) for s in sols)
    assert any(np.max(np.abs(s.angles - start)) < 1e-5 for s in sols)  # the seed's solution, on start's turn
    # A configuration goal, as a configuration: its continuous angles come back nearest the start's.
    goal = as_goal(ConfigurationGoal(kinova.configuration(q)), kinova)
    a, info = goal_configuration(kinova, goal, q, position_tol=1e-3, orientation_tol=1e-2, start=start)
    assert info["method"] == "given"
    np.testing.assert_allclose(a, start, atol=1e-9)
