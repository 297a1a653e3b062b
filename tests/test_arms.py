"""Any fixed-base Pinocchio arm: continuous joints, example-robot-data arms without a preset, IK
convergence vs unreachable targets, presets carried by load_robot (not by name), RobotWrapper."""

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import MPG, LfdPsoPlanner, Robot, example_robot_data_dir, load_robot, make_demonstrations
from lfdpso_pin.cli import main
from lfdpso_pin.collision import CollisionScene, Sphere
from lfdpso_pin.demonstrations import goal_grid
from lfdpso_pin.errors import IKNotConvergedError, LfdPsoError, RobotLoadError, UnreachableError

SHARE = example_robot_data_dir()
ROBOTS = SHARE / "example-robot-data" / "robots"

#: example-robot-data arms that have no preset: (URDF, end-effector frame).
ARMS = {
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link7"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperMover"),
}


def arm(name) -> Robot:
    urdf, ee = ARMS[name]
    return Robot.from_urdf(ROBOTS / urdf, ee, package_dirs=[SHARE])


def grid_around(p, h=0.04):
    s = np.linspace(-h, h, 3)
    return np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3) + p


@pytest.fixture(scope="module")
def kinova():
    return arm("kinova")


# ---------------------------------------------------------------- continuous joints
def test_kinova_has_continuous_joints(kinova):
    assert (kinova.nq, kinova.nv) == (9, 6)
    cont = [j for j in range(1, kinova.model.njoints) if kinova.model.nqs[j] == 2]
    assert len(cont) == 3
    for j in cont:  # no limits on a continuous joint's angle
        v = kinova.model.idx_vs[j]
        assert kinova.lower[v] == -np.inf and kinova.upper[v] == np.inf


def test_configuration_and_angles_match_pinocchio(kinova):
    rng = np.random.default_rng(0)
    model = kinova.model
    A = rng.uniform(-3, 3, (20, kinova.nv))
    Q = kinova.configuration(A)
    neutral = pin.neutral(model)
    for a, q in zip(A, Q):
        np.testing.assert_allclose(q, pin.integrate(model, neutral, a), atol=1e-12)
        np.testing.assert_allclose(kinova.angles(q), pin.difference(model, neutral, q), atol=1e-12)
    # angles are recovered up to 2 pi on continuous joints, exactly on the others
    back = kinova.angles(Q)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back - A))), 0.0, atol=1e-12)


def test_fk_on_angles_equals_pinocchio_fk_on_configuration(kinova):
    rng = np.random.default_rng(1)
    A = rng.uniform(-2, 2, (10, kinova.nv))
    data = kinova.model.createData()
    for a in A:
        q = pin.integrate(kinova.model, pin.neutral(kinova.model), a)
        pin.framesForwardKinematics(kinova.model, data, q)
        ref = data.oMf[kinova.ee_frame_id].translation
        np.testing.assert_allclose(kinova.fk(a), ref, atol=1e-12)
        np.testing.assert_allclose(kinova.fk(q), ref, atol=1e-12)  # a configuration is accepted too
    np.testing.assert_allclose(kinova.fk_batch(A), kinova.fk_batch(kinova.configuration(A)), atol=1e-12)
    assert kinova.frame_positions(A).shape[0] == len(A)


def test_identity_for_revolute_arms():
    robot = load_robot("panda")
    a = np.linspace(-0.5, 0.5, robot.nv)
    assert robot.nq == robot.nv
    np.testing.assert_array_equal(robot.configuration(a), a)
    np.testing.assert_array_equal(robot.angles(a), a)


def test_scene_accepts_angles_on_continuous_joints(kinova):
    scene = CollisionScene(kinova, [Sphere(kinova.fk(kinova.q_ref) + [0.0, 0.0, 0.1], 0.03)])
    rng = np.random.default_rng(2)
    A = kinova.q_ref + rng.normal(0, 0.3, (8, kinova.nv))
    np.testing.assert_array_equal(scene.distances(A), scene.distances(kinova.configuration(A)))
    # sub-step bound: continuous joints are revolute joints (a lever arm, per angle)
    assert scene.reach.shape == (kinova.nv,) and np.all(scene.reach > 0)
    report = scene.check_path(A)
    assert report["k"] >= 0


# ---------------------------------------------------------------- four arms without a preset
@pytest.mark.parametrize("name", sorted(ARMS))
def test_arm_27_goals_demonstrate_and_plan(name):
    robot = arm(name)
    assert robot.preset is None
    home = robot.fk(robot.q_ref)
    goals = grid_around(home)
    demos = make_demonstrations(robot, goals)  # every goal reachable: IK converges for all 27
    assert len(demos) == 27
    reached = robot.fk_batch(demos.q[:, -1])
    assert np.abs(reached - goals).max() < 1e-5
    mpg = MPG().fit(demos.queries, demos)
    query = home + [0.03, 0.03, -0.03]
    _, q_lfd = mpg.predict(query)
    mid = robot.fk(q_lfd[len(q_lfd) // 2])
    # a sphere beside the end-effector path, clear of the arm at the start and the goal
    obstacle = None
    for dist in (0.04, 0.08):
        for d in np.vstack([np.eye(3), -np.eye(3)]):
            o = Sphere(mid + dist * d, 0.015)
            if CollisionScene(robot, [o]).distances(q_lfd[[0, -1]]).min() > 0.005:
                obstacle = o
                break
        if obstacle is not None:
            break
    assert obstacle is not None
    plan = LfdPsoPlanner(robot, mpg, [obstacle], space="joint", particles=10, iterations=10).plan(query)
    assert plan.q.shape == (len(plan.t), robot.nq)  # Plan.q holds Pinocchio configurations
    assert plan.collision_free
    # The goal error is MPG's generalization from 27 demonstrations: 4 mm median on the xarm7, 11 mm on
    # the Kinova, whose default home (neutral clipped into the limits) sits on three joint limits, so
    # that the goal-to-angles map switches joints on and off the limits (not smooth).
    assert plan.report.goal.error_m < 0.03


# ---------------------------------------------------------------- IK: not converged vs unreachable
def test_ik_not_converged_is_told_apart_from_unreachable():
    robot = arm("xarm7")
    target = robot.fk(robot.q_ref) + [-0.04, 0.0, 0.04]
    with pytest.raises(IKNotConvergedError, match="did not converge"):
        robot.ik(target, max_iter=2, restarts=0)
    a = robot.ik(target)  # the default budget converges
    assert np.linalg.norm(robot.fk(a) - target) <= 1e-6
    _, radius = robot.reach()
    far = np.array([radius + 0.5, 0.0, 0.3])
    with pytest.raises(UnreachableError, match="unreachable") as info:
        robot.ik(far)
    assert not isinstance(info.value, IKNotConvergedError)
    # the reported miss is the real distance: at least the gap beyond the reach sphere
    center, _ = robot.reach()
    miss_mm = float(str(info.value).split("is ")[-1].split(" mm")[0])
    assert miss_mm >= (np.linalg.norm(far - center) - radius) * 1000 * 0.999


def test_ik_reaches_target_on_joint_limit_boundary():
    """A target whose solution has a joint at its limit converges (joints are held at the limit)."""
    robot = arm("xarm7")
    a_star = robot.q_ref.copy()
    a_star[3] = robot.lower[3]  # joint 4 at its lower limit
    a_star[1] = -0.4
    target = robot.fk(a_star)
    a = robot.ik(target)
    assert np.linalg.norm(robot.fk(a) - target) <= 1e-6
    assert np.all(a >= robot.lower - 1e-12) and np.all(a <= robot.upper + 1e-12)


# ---------------------------------------------------------------- presets follow load_robot, not names
def test_preset_grid_not_chosen_by_name():
    ur5 = load_robot("ur5")
    assert ur5.preset == "ur5" and len(goal_grid(ur5)) == 75
    urdf = ROBOTS / "ur_description/urdf/ur5_robot.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    assert model.name == "ur5"  # the same name as the preset ...
    user = Robot(model, ee_frame="tool0")
    assert user.name == "ur5" and user.preset is None
    with pytest.raises(LfdPsoError, match="not a load_robot preset"):  # ... but no silent preset grid
        make_demonstrations(user)


def test_cli_auto_grid_unreachable_says_so(capsys, tmp_path):
    urdf, ee = ARMS["so101"]
    code = main(
        [
            "lfd",
            "--robot",
            str(ROBOTS / urdf),
            "--ee-frame",
            ee,
            "--package-dir",
            str(SHARE),
            "--query",
            "0.39",
            "0",
            "0.2",
            "--grid-half-width",
            "0.6",
            "--out",
            str(tmp_path / "x.npz"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "demonstration grid generated around --query" in err and "--grid-half-width" in err


def test_cli_package_dir(capsys, tmp_path):
    urdf, ee = ARMS["xarm7"]
    args = [
        "lfd",
        "--robot",
        str(ROBOTS / urdf),
        "--ee-frame",
        ee,
        "--query",
        "0.2",
        "0",
        "0.15",
        "--out",
        str(tmp_path / "x.npz"),
    ]
    assert main(args) == 2
    assert "--package-dir" in capsys.readouterr().err
    assert main([*args, "--package-dir", str(SHARE)]) == 0
    assert main([*args, "--package-dir", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_cli_lfd_kinova_saves_configurations(tmp_path):
    urdf, ee = ARMS["kinova"]
    out = tmp_path / "k.npz"
    robot = arm("kinova")
    home = robot.fk(robot.q_ref)
    assert (
        main(
            [
                "lfd",
                "--robot",
                str(ROBOTS / urdf),
                "--ee-frame",
                ee,
                "--package-dir",
                str(SHARE),
                "--query",
                *map(str, home + 0.02),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    z = np.load(out)
    assert z["q"].shape[1] == robot.nq
    cos_sin = z["q"][:, robot._joints.cont_q], z["q"][:, robot._joints.cont_q + 1]
    np.testing.assert_allclose(cos_sin[0] ** 2 + cos_sin[1] ** 2, 1.0, atol=1e-12)


# ---------------------------------------------------------------- RobotWrapper and model checks
def test_robot_wrapper_accepted():
    urdf, ee = ARMS["so101"]
    w = pin.RobotWrapper.BuildFromURDF(str(ROBOTS / urdf), package_dirs=[str(SHARE)])
    robot = Robot(w, ee_frame=ee)
    assert robot.model is w.model and robot.collision_model is w.collision_model
    assert robot.visual_model is w.visual_model
    with pytest.raises(RobotLoadError, match="RobotWrapper carries its own geometry"):
        Robot(w, w.collision_model, ee_frame=ee)


def test_floating_base_refused_with_joint_named():
    model = pin.buildModelFromUrdf(str(ROBOTS / ARMS["so101"][0]), pin.JointModelFreeFlyer())
    with pytest.raises(RobotLoadError, match="not supported: only 1-dof"):
        Robot(model, ee_frame=ARMS["so101"][1])


def test_ambiguous_frame_name_prefers_the_body():
    robot = Robot.from_urdf(ROBOTS / ARMS["z1"][0], "gripperStator", package_dirs=[SHARE])
    assert robot.model.frames[robot.ee_frame_id].type == pin.FrameType.BODY
