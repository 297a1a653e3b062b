"""Planning requests: position, pose and configuration goals, any start, and a verdict that cannot lie (#19)."""

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import (
    MPG,
    ConfigurationGoal,
    InfeasibleError,
    LfdPsoError,
    LfdPsoPlanner,
    Plan,
    Sphere,
    UnreachableError,
    load_robot,
    make_demonstrations,
)
from lfdpso_pin._base.io import read_npz, save_npz
from lfdpso_pin.batch import BatchResult, PlanSettings
from lfdpso_pin.cli import main
from lfdpso_pin.goals import as_goal, pose_from_xyzquat

PAPER_QUERY = np.array([0.12, -0.04, 0.04])
PAPER_OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.04]])


def fresh_fk(robot, q) -> pin.SE3:
    """The end-effector placement by Pinocchio on a fresh Data: independent of the planner's own FK."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(robot.angles(np.asarray(q))))
    pin.updateFramePlacements(robot.model, data)
    return data.oMf[robot.ee_frame_id]


def gap(robot, q, pose: pin.SE3):
    M = fresh_fk(robot, q)
    return np.linalg.norm(M.translation - pose.translation), np.linalg.norm(pin.log3(M.rotation.T @ pose.rotation))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def panda_mpg(panda, grid_mpg):
    return grid_mpg(panda)


@pytest.fixture(scope="module")
def far_sphere():
    return [Sphere((0.5, 0.45, 0.9), 0.05)]  # away from every motion below: the LfD is the plan


def home_pose(robot):
    return fresh_fk(robot, robot.q_ref)


# ---------------------------------------------------------------------------- IK on poses
def test_pose_ik_reaches_random_poses_by_independent_fk(panda):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q_true = rng.uniform(panda.lower, panda.upper)
        target = fresh_fk(panda, q_true)
        q0 = np.clip(q_true + rng.normal(0, 0.3, panda.nv), panda.lower, panda.upper)
        q = panda.ik(target, q0, tol=1e-7)
        dp, dr = gap(panda, q, target)
        # tol bounds |[dp, 0.1 m/rad * dr]|
        assert dp <= 1e-7 and dr <= 1e-6
        assert np.all(q >= panda.lower) and np.all(q <= panda.upper)


def test_unreachable_pose_names_both_gaps(panda):
    target = pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5]))  # 2 m away: beyond the Panda's reach
    with pytest.raises(UnreachableError, match=r"target pose .* unreachable .* mm and .* rad away"):
        panda.ik(target, restarts=1)


# ---------------------------------------------------------------------------- goal parsing
def test_goal_kinds_and_their_checks(panda):
    assert as_goal([0.4, 0.0, 0.4], panda).kind == "position"
    assert as_goal(home_pose(panda), panda).kind == "pose"
    g = as_goal(ConfigurationGoal(panda.q_ref), panda)
    assert g.kind == "configuration" and np.allclose(g.position, fresh_fk(panda, panda.q_ref).translation)
    with pytest.raises(LfdPsoError, match=r"must have shape \(3\), got \(7,\); a goal is .*ConfigurationGoal\(q\)"):
        as_goal(panda.q_ref, panda)
    with pytest.raises(LfdPsoError, match="outside the joint limits"):
        as_goal(ConfigurationGoal(panda.upper + 0.1), panda)
    with pytest.raises(LfdPsoError, match="not a rotation matrix"):
        as_goal(pin.SE3(2 * np.eye(3), np.zeros(3)), panda)
    with pytest.raises(LfdPsoError, match=r"has norm 2, not 1: not a unit quaternion \(at most 1e-05 from 1\)"):
        pose_from_xyzquat([0, 0, 0, 0, 0, 0, 2])
    # One rule in every reader (#31): 1e-5 of slack, as the MoveIt scene readers have (a 1.05 norm was accepted).
    with pytest.raises(LfdPsoError, match="not a unit quaternion"):
        pose_from_xyzquat([0, 0, 0, 0, 0, 0, 1.05])
    np.testing.assert_allclose(pose_from_xyzquat([0, 0, 0, 0, 0, 0, 1 + 5e-6]).rotation, np.eye(3), atol=1e-15)


def test_quaternion_order_is_x_y_z_w(panda):
    # A half turn about z: quaternion (x, y, z, w) = (0, 0, 1, 0).
    M = pose_from_xyzquat([0.1, 0.2, 0.3, 0.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(M.rotation, np.diag([-1.0, -1.0, 1.0]), atol=1e-15)
    d = as_goal(M, panda).to_dict()
    assert d["type"] == "pose" and np.allclose(np.abs(d["quaternion"]), [0, 0, 1, 0])


# ---------------------------------------------------------------------------- goals reached
def test_pose_goal_is_reached_by_independent_fk(panda, panda_mpg, far_sphere, tmp_path):
    home = home_pose(panda)
    R = pin.utils.rpyToMatrix(0.3, -0.2, 0.5) @ home.rotation  # 0.6 rad from the demonstrations' hand
    goal = pin.SE3(R, np.array([0.45, -0.1, 0.5]))
    plan = LfdPsoPlanner(panda, panda_mpg, far_sphere, space="joint").plan(goal)
    dp, dr = gap(panda, plan.q[-1], goal)
    assert plan.success and dp <= 1e-3 and dr <= 0.01
    r = plan.report
    assert r.goal.target["type"] == "pose" and r.goal.position_error_m == pytest.approx(dp, abs=1e-12)
    assert r.goal.orientation_error_rad == pytest.approx(dr, abs=1e-9)
    # the generalizer alone (no orientation in its queries) was far off; the refinement closed the gap
    assert r.goal.ik["generalized_goal_orientation_error_rad"] > 0.1
    np.testing.assert_array_equal(plan.q[0], panda.q_ref)
    np.testing.assert_allclose(plan.query, goal.translation)
    loaded = Plan.load(plan.save(tmp_path / "p.npz"))
    assert loaded.success and loaded.report.goal.target == r.goal.target
    assert "SUCCESS" in repr(loaded)


def test_position_goal_is_reached(panda, panda_mpg, far_sphere):
    plan = LfdPsoPlanner(panda, panda_mpg, far_sphere, space="joint").plan([0.55, 0.15, 0.35])
    dp = np.linalg.norm(fresh_fk(panda, plan.q[-1]).translation - [0.55, 0.15, 0.35])
    assert plan.success and dp <= 1e-3 and plan.report.goal.orientation_error_rad is None


@pytest.mark.filterwarnings("ignore::lfdpso_pin.ExtrapolationWarning")  # the Panda's home is outside its grid
def test_configuration_goal_is_used_as_given(panda, panda_mpg, far_sphere):
    q_goal = panda.q_ref + np.array([0.3, 0.2, -0.1, 0.3, 0.0, -0.2, 0.1]) * 0.5
    plan = LfdPsoPlanner(panda, panda_mpg, far_sphere, space="joint").plan(ConfigurationGoal(q_goal))
    np.testing.assert_array_equal(plan.q[-1], q_goal)
    assert plan.success and plan.report.goal.ik["method"] == "given"
    assert plan.report.goal.joint_error_rad == 0.0


def test_cartesian_space_refuses_pose_and_configuration_goals(arm, mpg):
    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES)
    for goal in (home_pose(arm), ConfigurationGoal(arm.q_ref)):
        with pytest.raises(LfdPsoError, match=r"Cartesian space .* needs space='joint'"):
            planner.problem(goal)


def test_goal_whose_every_ik_solution_collides_is_infeasible(panda, panda_mpg):
    goal = np.array([0.5, 0.0, 0.45])
    # Six 7 cm spheres 8 cm from the goal point along the axes: the point is clear of them, but the
    # hand of every configuration that reaches it touches one.
    cage = [Sphere(goal + 0.08 * s * np.eye(3)[i], 0.07) for i in range(3) for s in (-1, 1)]
    planner = LfdPsoPlanner(panda, panda_mpg, cage, space="joint")
    with pytest.raises(InfeasibleError, match=r"all \d+ IK solutions found for the goal position .* put the arm"):
        planner.plan(goal)


# ---------------------------------------------------------------------------- starts
def test_start_is_exact_and_the_shape_is_kept(arm, mpg):
    """A start d away from the home adds d (a(s) - a(1) b(s)) to the motion to the same goal.

    a(s) = (1 + 2 s) exp(-2 s) is the critically damped spring's response to y0 (alpha_z = 4,
    beta_z = 1: double root -2), b the minimum-jerk blend: both written here from their formulas.
    """
    planner = LfdPsoPlanner(arm, mpg)  # no obstacles: the plan is the LfD trajectory
    base = planner.plan(PAPER_QUERY)
    d = np.array([0.1, -0.15, 0.1])
    start = arm.q_ref + d
    assert 0.01 < np.linalg.norm(arm.fk(start) - arm.fk(arm.q_ref)) < 0.05  # a few cm (a 20 cm arm)
    plan = planner.plan(PAPER_QUERY, start=start)
    np.testing.assert_array_equal(plan.q[0], start)
    assert plan.success and np.linalg.norm(fresh_fk(arm, plan.q[-1]).translation - PAPER_QUERY) <= 1e-3
    np.testing.assert_array_equal(plan.q[-1], base.q[-1])  # the same goal configuration
    s = np.linspace(0, 1, len(plan.t))[:, None]
    a = (1 + 2 * s) * np.exp(-2 * s)
    b = s**3 * (10 - 15 * s + 6 * s**2)
    expected = d * (a - a[-1] * b)
    # The DMP's quadrature and the GPR's y0-independence hold to ~1e-12 rad.
    np.testing.assert_allclose(plan.q - base.q, expected, atol=1e-9)
    assert np.sqrt(np.mean((plan.q - base.q) ** 2)) <= np.abs(d).max()


def test_bad_start_is_one_line(arm, mpg):
    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES)
    with pytest.raises(LfdPsoError, match=r"start\[0\] = .* outside the joint limits"):
        planner.plan(PAPER_QUERY, start=arm.upper + 1.0)
    with pytest.raises(LfdPsoError, match="start must have shape"):
        planner.plan(PAPER_QUERY, start=[0.0, 0.0])


# ---------------------------------------------------------------------------- the verdict
def test_a_plan_in_contact_is_not_a_success_and_says_why(arm, mpg, tmp_path):
    plan = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, polish=False, particles=2, iterations=1).plan(PAPER_QUERY)
    assert not plan.report.ee.collision_free  # the paper scene's LfD runs through a sphere
    assert not plan.success and plan.failures == ["end effector in contact"]
    assert "FAILED: end effector in contact" in repr(plan)
    assert not Plan.load(plan.save(tmp_path / "p")).success


def test_a_plan_file_without_success_is_judged_by_its_goal_error(arm, mpg, tmp_path):
    plan = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES).plan(PAPER_QUERY)
    assert plan.success
    z = dict(read_npz(plan.save(tmp_path / "new.npz"), "plan"))
    del z["success"]
    rep = json.loads(str(z["report"]))
    new_keys = ("success", "goal_position_error_m", "goal_orientation_error_rad", "position_tol", "orientation_tol")
    rep = {k: v for k, v in rep.items() if k not in new_keys}
    for miss, verdict in ((0.02, False), (1e-4, True)):  # an old plan that missed by 2 cm, one that did not
        rep["goal_error_m"] = miss
        z["report"] = np.array(json.dumps(rep))
        save_npz(tmp_path / "old.npz", **z)
        old = Plan.load(tmp_path / "old.npz")
        assert old.success is verdict
        assert old.failures == ([] if verdict else ["goal missed by 20 mm (tolerance 1 mm)"])


# ---------------------------------------------------------------------------- obstacles in messages (#23)
def test_messages_name_an_obstacle_by_name_else_type_and_centre(arm, mpg):
    start_ee = arm.fk(arm.q_ref)
    named = [Sphere([1.0, 1.0, 1.0], 0.01), Sphere(start_ee, 0.02, name="cup")]
    with pytest.raises(InfeasibleError, match=r"the start .* lies inside obstacle 'cup'"):
        LfdPsoPlanner(arm, mpg, named).plan(PAPER_QUERY)
    unnamed = [Sphere([1.0, 1.0, 1.0], 0.01), Sphere(start_ee, 0.02)]
    with pytest.raises(InfeasibleError, match=r"inside obstacle 1 \(Sphere, centre \[ 0.0659,  0.0088, -0.1596\] m\)"):
        LfdPsoPlanner(arm, mpg, unnamed).plan(PAPER_QUERY)


# ---------------------------------------------------------------------------- CLI and batch settings
CLI_OBST = ["--obstacle", "0.15", "-0.01", "-0.05", "0.04", "--obstacle", "0.10", "-0.02", "-0.14", "0.02"]


def cli(capsys, *args):
    code = main(["plan", "--robot", "paper-arm", *CLI_OBST, "--no-progress", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "give exactly one goal: query .* got none"),
        (["--query", "0.12", "-0.04", "0.04", "--goal-config", "1", "2", "3"], "got query and goal_config"),
        (
            ["--goal-pose", "0.12", "-0.04", "0.04", "0", "0", "0", "1", "--space", "cartesian"],
            r"pose goal needs space='joint'",
        ),
        (
            ["--goal-pose", "0.12", "-0.04", "0.04", "0", "0", "0", "3", "--space", "joint"],
            r"quaternion \(x y z w\) .* has norm 3",
        ),
        (["--query", "0.12", "-0.04", "0.04", "--start", "9", "0", "0"], r"start\[0\] = 9 is outside the joint limits"),
        (
            ["--goal-config", "2.75", "-1.2e-05", "0.75", "0.1", "--space", "joint"],
            "goal configuration must have shape",
        ),
    ],
)
def test_cli_goal_options_are_checked_in_one_line(capsys, tmp_path, args, message):
    code, out, err = cli(capsys, *args, "--out", str(tmp_path / "p.npz"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert not (tmp_path / "p.npz").exists()


def test_a_pose_or_configuration_goal_without_space_is_planned_in_joint_space(capsys, tmp_path, arm):
    """No --space: joint space, the only one that plans to a pose or configuration goal, and the output says so
    (it was an error, #34.3); the paper's Cartesian space stays the default of a position goal."""
    pose = pin.SE3ToXYZQUAT(arm.fk_pose(np.array([2.0, 0.0, 1.2])))  # where the configuration goal ends
    for goal, kind in (
        (["--goal-config", "2.0", "-1.2e-05", "1.2"], "configuration"),
        (["--goal-pose", *(repr(float(v)) for v in pose)], "pose"),
    ):
        code, out, err = cli(capsys, *goal, "--start", "2.75", "-0.4", "0.75", "--out", str(tmp_path / "p.npz"))
        assert code == 0, err
        assert out.splitlines()[-1].startswith(f"joint space: chosen for the {kind} goal (no --space given"), out
        plan = Plan.load(tmp_path / "p.npz")
        assert plan.report.planner.space == "joint" and plan.report.settings["space"] == "joint"
    code, out, err = cli(capsys, "--query", "0.12", "-0.04", "0.04", "--out", str(tmp_path / "q.npz"))
    assert code == 0 and "joint space" not in out, err
    assert Plan.load(tmp_path / "q.npz").report.planner.space == "cartesian"
    # The settings hold the space chosen; an explicit Cartesian space is still refused.
    rows = {"obstacles": [[1, 1, 1, 0.1]]}
    assert PlanSettings.from_dict({**rows, "goal_config": [2.0, 0.0, 1.2]}).space == "joint"
    assert PlanSettings.from_dict({**rows, "goal_pose": [0.1, 0, 0, 0, 0, 0, 1]}).space == "joint"
    assert PlanSettings.from_dict({**rows, "query": [0.1, 0, 0]}).space == "cartesian"
    with pytest.raises(LfdPsoError, match="configuration goal needs space='joint'"):
        PlanSettings.from_dict({**rows, "goal_config": [2.0, 0.0, 1.2], "space": "cartesian"})


def test_cli_exit_code_follows_success(capsys, tmp_path, arm):
    # A start and a configuration goal (with a value argparse would take for an option without the
    # project's parser), in joint space: reached exactly, exit 0.
    goal = ["2.0", "-1.2e-05", "1.2"]
    code, out, _ = cli(
        capsys,
        "--goal-config",
        *goal,
        "--start",
        "2.75",
        "-0.4",
        "0.75",
        "--space",
        "joint",
        "--out",
        str(tmp_path / "ok.npz"),
    )
    plan = Plan.load(tmp_path / "ok.npz")
    assert code == 0 and out.splitlines()[1].startswith("SUCCESS: reached the configuration goal")
    np.testing.assert_array_equal(plan.q[-1], [2.0, -1.2e-05, 1.2])
    # The paper's swarm cut to 2 particles x 1 iteration leaves the end effector in the sphere: exit 1.
    code, out, _ = cli(
        capsys,
        "--query",
        "0.12",
        "-0.04",
        "0.04",
        "--no-polish",
        "--particles",
        "2",
        "--iterations",
        "1",
        "--out",
        str(tmp_path / "bad.npz"),
    )
    assert code == 1 and out.splitlines()[1] == "FAILED: end effector in contact"
    assert not Plan.load(tmp_path / "bad.npz").success


def test_batch_settings_take_the_same_goal_keys(arm, mpg):
    s = PlanSettings.from_dict(
        {
            "goal_pose": [0.1, 0, 0, 0, 0, 0, 1],
            "start": [2.75, -0.4, 0.75],
            "obstacles": [[1, 1, 1, 0.1]],
            "space": "joint",
        }
    )
    assert s.goal_pose == (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0) and s.start == (2.75, -0.4, 0.75)
    with pytest.raises(LfdPsoError, match="give exactly one goal"):
        PlanSettings.from_dict(
            {"query": [0.1, 0, 0], "goal_pose": [0.1, 0, 0, 0, 0, 0, 1], "obstacles": [[1, 1, 1, 0.1]]}
        )
    with pytest.raises(LfdPsoError, match="goal_pose must have shape"):
        PlanSettings.from_dict({"goal_pose": [0.1, 0, 0], "obstacles": [[1, 1, 1, 0.1]], "space": "joint"})
    rec = BatchResult("p", "ok", plan=LfdPsoPlanner(arm, mpg).plan(PAPER_QUERY)).record()
    assert rec["success"] is True and rec["goal_position_error_m"] <= 1e-3


# ---------------------------------------------------------------------------- demonstrations with poses
@pytest.fixture(scope="module")
def panda_demos(panda):
    axes = (np.linspace(0.35, 0.65, 3), np.linspace(-0.25, 0.25, 3), np.linspace(0.25, 0.65, 3))
    return make_demonstrations(panda, np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3))


def test_demonstrations_record_their_goal_poses_by_fk(panda, panda_demos):
    for q, pose in zip(panda_demos.q, panda_demos.goal_poses):
        M = fresh_fk(panda, q[-1])
        np.testing.assert_allclose(pose[:3], M.translation, atol=1e-12)
        assert np.linalg.norm(pin.log3(M.rotation.T @ pin.XYZQUATToSE3(pose).rotation)) <= 1e-9


@pytest.fixture(scope="module")
def twisted_demos(panda, panda_demos):
    """The grid's demonstrations with the hand turned about its own axis by a random angle per goal.

    The Panda's last joint turns the hand about the axis through its TCP: the goal positions stay,
    their orientations now vary independently of them, so only a pose model can tell them apart.
    """
    from lfdpso_pin.demonstrations import Demonstrations, min_jerk

    twist = np.random.default_rng(7).uniform(-0.6, 0.6, len(panda_demos))
    Q, QD, QDD = [], [], []
    for q, th in zip(panda_demos.q, twist):
        goal = q[-1] + np.r_[np.zeros(6), th]
        q, qd, qdd = min_jerk(q[0], np.clip(goal, panda.lower, panda.upper), panda_demos.t)
        Q.append(q), QD.append(qd), QDD.append(qdd)
    poses = np.array([pin.SE3ToXYZQUAT(fresh_fk(panda, q[-1])) for q in Q])
    return Demonstrations(
        panda_demos.queries, panda_demos.t, np.array(Q), np.array(QD), np.array(QDD), goal_poses=poses
    )


def test_pose_model_plans_pose_and_position_goals(panda, twisted_demos, far_sphere, tmp_path):
    from lfdpso_pin.demonstrations import fit_report

    demos = twisted_demos
    model = MPG(query_kind="pose").fit(None, demos)
    position_model = MPG().fit(demos.queries, demos)
    assert model.X_train_.shape == (len(demos), 6)
    # the reference is the mean orientation: the rotation vectors of the demonstrations average ~0
    assert np.linalg.norm(model.X_train_[:, 3:].mean(axis=0)) < 0.05 * np.abs(model.X_train_[:, 3:]).max()
    # held out, a pose model predicts the hand's turn; a position model cannot know it
    pose_err = np.median(fit_report(model, demos, panda)["loo_orientation_error_rad"])
    position_err = np.median(fit_report(position_model, demos, panda)["loo_orientation_error_rad"])
    assert pose_err < 0.5 * position_err
    planner = LfdPsoPlanner(panda, model, far_sphere, space="joint")
    k = 13  # the centre of the grid: a demonstrated goal pose
    goal = pin.SE3(demos.goal_rotations[k], demos.goal_poses[k, :3])
    plan = planner.plan(goal)
    dp, dr = gap(panda, plan.q[-1], goal)
    assert plan.success and dp <= 1e-3 and dr <= 0.01 and len(plan.report.goal.generalizer_query) == 6
    assert planner.plan(demos.goal_poses[k, :3] + [0.02, 0.0, 0.0]).success  # a position goal
    # saved and loaded: the same predictions, bit for bit; the file keeps the kind and the reference
    loaded = MPG.load(model.save(tmp_path / "m.npz"))
    assert loaded.query_kind == "pose"
    np.testing.assert_array_equal(loaded.orientation_reference_, model.orientation_reference_)
    q6 = model.X_train_[k] + 0.01
    np.testing.assert_array_equal(loaded.predict(q6)[1], model.predict(q6)[1])


def test_model_files_without_a_query_kind_load_as_position_models(mpg, tmp_path):
    z = dict(read_npz(mpg.save(tmp_path / "m.npz"), "model"))
    del z["query_kind"]
    save_npz(tmp_path / "old.npz", **z)
    old = MPG.load(tmp_path / "old.npz")
    assert old.query_kind == "position" and old.orientation_reference_ is None
    np.testing.assert_array_equal(old.predict(PAPER_QUERY)[1], mpg.predict(PAPER_QUERY)[1])


def test_fit_report_has_the_leave_one_out_orientation_error(panda, panda_demos):
    from lfdpso_pin.demonstrations import fit_report

    for kind in ("position", "pose"):
        rep = fit_report(
            MPG(query_kind=kind).fit(None if kind == "pose" else panda_demos.queries, panda_demos), panda_demos, panda
        )
        assert rep["loo_orientation_error_rad"].shape == (len(panda_demos),)
        assert np.all(np.isfinite(rep["loo_orientation_error_rad"]))


def test_when_no_ik_solution_is_clear_the_demonstrated_goals_seed_it(panda):
    """Only configurations within 0.05 rad of q_star count as clear (a stand-in for a tight grasp): the
    Panda family's q7 sweep samples the self-motion manifold too coarsely to land there, a seed next to
    q_star (one of the demonstrations' goals) puts its q7 into the sweep."""
    from lfdpso_pin import InfeasibleError
    from lfdpso_pin.goals import as_goal
    from lfdpso_pin.lfd import goal_configuration

    closed, _ = panda.ik_solvers()
    grid = np.linspace(panda.lower[6], panda.upper[6], closed.samples)
    k = int(np.searchsorted(grid, panda.q_ref[6] - 0.3))
    q_star = panda.q_ref + np.array([0.4, 0.3, -0.2, 0.3, 0.2, 0.1, 0.0])
    q_star[6] = 0.5 * (grid[k - 1] + grid[k])  # half a spacing from the sweep's q7 values
    goal = as_goal(fresh_fk(panda, q_star), panda)
    g = panda.q_ref - np.array([0.3, 0.3, 0.3, 0.3, 0.3, 0.3, -0.25])  # its q7 is not q_star's
    clear = lambda a: bool(np.linalg.norm(a - q_star) < 0.05)  # noqa: E731
    kw = dict(position_tol=1e-3, orientation_tol=1e-2, clear=clear, r_safe=0.001)
    with pytest.raises(InfeasibleError, match="IK solutions"):
        goal_configuration(panda, goal, g, **kw)
    far = panda.q_ref + 1.0  # a decoy
    a, info = goal_configuration(panda, goal, g, seeds=np.array([far, q_star + 0.01]), **kw)
    assert clear(a) and info["clear_solutions"] >= 1
    assert a[6] == pytest.approx(q_star[6] + 0.01, abs=1e-12) and f"q7 = {a[6]:.4g}" in info["found"]
    dp, dr = gap(panda, a, goal.placement)
    assert dp <= 1e-3 and dr <= 1e-2


def test_ik_null_space_is_the_task_jacobians_kernel(panda, arm):
    # Against Pinocchio's own frame Jacobian on a fresh Data: J V^T = 0, V orthonormal, k = nv - task rank.
    rng = np.random.default_rng(5)
    for robot, kind, k in ((panda, "pose", 1), (panda, "position", 4), (arm, "position", 0)):
        for _ in range(5):
            a = rng.uniform(np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0))
            M = fresh_fk(robot, a)
            target = robot.ik_target(M if kind == "pose" else M.translation)
            V = robot.ik_null_space(target, a)
            J = pin.computeFrameJacobian(
                robot.model,
                robot.model.createData(),
                robot.configuration(a),
                robot.ee_frame_id,
                pin.LOCAL_WORLD_ALIGNED,
            )
            assert V.shape == (k, robot.nv)
            np.testing.assert_allclose(V @ V.T, np.eye(k), atol=1e-12)
            np.testing.assert_allclose((J if kind == "pose" else J[:3]) @ V.T, 0.0, atol=1e-10)


def test_when_every_ik_solution_collides_the_null_space_descent_clears_one(panda, monkeypatch):
    """A stand-in obstacle on the self-motion manifold: "clear" means joint 1 at least 0.15 rad above the
    first solution's, and ``repel`` is that hinge's depth and gradient. The numerical solver without
    restarts finds one solution, in contact (infeasible); the descent moves it along the manifold until it
    is clear, and the pose stays within the tolerances (checked by Pinocchio's FK on a fresh Data)."""
    from lfdpso_pin import InfeasibleError, lfd
    from lfdpso_pin.goals import as_goal
    from lfdpso_pin.world.ik_numeric import LevenbergMarquardtIK

    monkeypatch.setattr(lfd, "GOAL_IK_RESTARTS", 0)
    monkeypatch.setattr(lfd, "GOAL_IK_RANDOM_EXTRA", 0)
    monkeypatch.setattr(panda, "ik_solvers", lambda: (None, LevenbergMarquardtIK.for_robot(panda)))
    q_star = panda.q_ref + np.array([0.3, 0.2, -0.2, 0.3, 0.2, 0.1, -0.3])
    goal = as_goal(fresh_fk(panda, q_star), panda)
    kw = dict(position_tol=1e-3, orientation_tol=1e-2, r_safe=0.001)
    first, info = lfd.goal_configuration(panda, goal, q_star, **kw)
    assert info["solver"] == LevenbergMarquardtIK.label and info["solutions"] == 1
    bar = first[0] + 0.15
    clear = lambda a: bool(a[0] >= bar)  # noqa: E731
    e0 = np.eye(panda.nv)[0]
    repel = lambda a: (max(bar + 1e-3 - a[0], 0.0), -e0)  # noqa: E731
    with pytest.raises(InfeasibleError, match=r"all 1 IK solutions"):
        lfd.goal_configuration(panda, goal, q_star, clear=clear, **kw)
    a, info = lfd.goal_configuration(panda, goal, q_star, clear=clear, repel=repel, **kw)
    assert clear(a) and info["repelled"] == 1 and info["solutions"] == 2
    assert "null-space descent" in info["found"]
    dp, dr = gap(panda, a, goal.placement)
    assert dp <= 1e-3 and dr <= 1e-2


def test_the_null_space_descent_works_on_closed_form_solutions(panda):
    """The closed form's q7 sweep returns samples of the self-motion manifold; a stand-in "clear" region
    (within 0.02 rad of q_star, whose q7 is half a spacing from the nearest sample) is missed by all of them. The
    descent (``repel``: the distance to q_star) moves a sampled solution along the manifold into it."""
    from lfdpso_pin import InfeasibleError, lfd
    from lfdpso_pin.goals import as_goal

    closed, _ = panda.ik_solvers()
    grid = np.linspace(panda.lower[6], panda.upper[6], closed.samples)
    k = int(np.searchsorted(grid, panda.q_ref[6] - 0.3))
    q_star = panda.q_ref + np.array([0.3, 0.2, -0.2, 0.3, 0.2, 0.1, 0.0])
    q_star[6] = 0.5 * (grid[k - 1] + grid[k])  # half a spacing (0.06 rad) from the sweep's q7 values
    goal = as_goal(fresh_fk(panda, q_star), panda)
    kw = dict(position_tol=1e-3, orientation_tol=1e-2, r_safe=0.001)
    g = q_star + np.array([0.0] * 6 + [0.05])  # the sweep samples g's q7, not q_star's
    assert np.abs(grid - q_star[6]).min() > 0.05
    s_star = q_star
    clear = lambda a: bool(np.linalg.norm(a - s_star) < 0.02)  # noqa: E731
    repel = lambda a: (max(float(np.linalg.norm(a - s_star)) - 0.01, 0.0), a - s_star)  # noqa: E731
    with pytest.raises(InfeasibleError, match=r"IK solutions"):
        lfd.goal_configuration(panda, goal, g, clear=clear, **kw)
    a, info = lfd.goal_configuration(panda, goal, g, clear=clear, repel=repel, **kw)
    assert info["solver"] == closed.label and clear(a) and info["repelled"] >= 1
    assert "closed form" in info["found"] and "null-space descent" in info["found"]
    dp, dr = gap(panda, a, goal.placement)
    assert dp <= 1e-3 and dr <= 1e-2
