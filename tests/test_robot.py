"""Robots: FK against hand-computed geometry, IK round trips, loading and bad inputs."""

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin.errors import LfdPsoError, RobotLoadError, UnreachableError
from lfdpso_pin.robot import PAPER_ARM_URDF, Robot, load_robot

L1, L2, L3, L4 = 0.017, 0.017, 0.067, 0.10


def paper_arm_fk(q):
    """The paper arm's tip from its geometry (see urdf/paper_arm.urdf), written out by hand."""
    q1, q2, q3 = q
    rho = L2 + L3 * np.cos(q2) + L4 * np.cos(q2 + q3)
    return np.array([rho * np.sin(q1), L1 - L3 * np.sin(q2) - L4 * np.sin(q2 + q3), rho * np.cos(q1)])


def test_paper_arm_structure(arm):
    assert arm.nq == 3
    names = list(arm.model.names)[1:]
    axes = [arm.model.joints[i].shortname() for i in range(1, 4)]
    assert names == ["joint1", "joint2", "joint3"]
    assert axes == ["JointModelRY", "JointModelRX", "JointModelRX"]
    assert arm.model.existFrame("end_effector")
    # at zero the arm is stretched along +z: the tip is L2 + L3 + L4 ahead, L1 up
    np.testing.assert_allclose(arm.fk(np.zeros(3)), [0, L1, L2 + L3 + L4], atol=1e-12)


def test_paper_arm_fk_matches_hand_geometry(arm):
    rng = np.random.default_rng(1)
    Q = rng.uniform(arm.lower, arm.upper, size=(50, 3))
    expected = np.array([paper_arm_fk(q) for q in Q])
    np.testing.assert_allclose(arm.fk_batch(Q), expected, atol=1e-12)
    np.testing.assert_allclose(arm.fk(Q[0]), expected[0], atol=1e-12)


def test_frame_positions_batch_and_single(arm):
    rng = np.random.default_rng(2)
    Q = rng.uniform(arm.lower, arm.upper, size=(5, 3))
    P = arm.frame_positions(Q, frames=["link3", "end_effector"])
    assert P.shape == (5, 2, 3)
    np.testing.assert_allclose(P[:, 1], arm.fk_batch(Q), atol=1e-12)
    # the shoulder (joint 2, origin of link3) sits L2 ahead of the column top
    q1 = Q[:, 0]
    np.testing.assert_allclose(P[:, 0], np.c_[L2 * np.sin(q1), np.full(5, L1), L2 * np.cos(q1)], atol=1e-12)
    np.testing.assert_allclose(arm.frame_positions(Q[0], frames=["end_effector"])[0], arm.fk(Q[0]))


@pytest.mark.parametrize("name", ["paper-arm", "panda", "ur5"])
def test_ik_round_trip(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    # random reachable points: FK of random configurations near the reference posture
    span = np.minimum(robot.upper - robot.lower, 1.2)
    for _ in range(10):
        q_true = np.clip(robot.q_ref + rng.uniform(-0.5, 0.5, robot.nq) * span, robot.lower, robot.upper)
        target = robot.fk(q_true)
        q = robot.ik(target, robot.q_ref)
        assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)
        # checked by Pinocchio's own FK, not by the IK's own residual
        pin.framesForwardKinematics(robot.model, robot.data, q)
        np.testing.assert_allclose(robot.data.oMf[robot.ee_frame_id].translation, target, atol=2e-6)


def test_ik_unreachable_raises(arm):
    with pytest.raises(UnreachableError, match="unreachable"):
        arm.ik([0.5, 0.0, 0.0])


def test_panda_fingers_locked_and_pairs():
    panda = load_robot("panda")
    assert panda.nq == 7
    assert all("finger" not in n for n in panda.model.names)
    # SRDF-disabled pairs are removed: fewer pairs than all pairs
    n = len(panda.collision_model.geometryObjects)
    assert 0 < len(panda.collision_model.collisionPairs) < n * (n - 1) // 2


def test_ur5_meshes_become_convex():
    import coal

    ur5 = load_robot("ur5")
    assert all(not isinstance(g.geometry, coal.BVHModelBase) for g in ur5.collision_model.geometryObjects)


def test_user_model_is_used_as_given():
    model, cmodel, vmodel = pin.buildModelsFromUrdf(str(PAPER_ARM_URDF))
    robot = Robot(model, cmodel, vmodel, ee_frame="end_effector")
    assert robot.model is model and robot.collision_model is cmodel and robot.visual_model is vmodel
    np.testing.assert_allclose(robot.fk([0.1, 0.2, 0.3]), paper_arm_fk([0.1, 0.2, 0.3]), atol=1e-12)


def test_bad_inputs(arm, tmp_path):
    with pytest.raises(RobotLoadError, match="unknown robot"):
        load_robot("r2d2")
    with pytest.raises(RobotLoadError, match="not found"):
        Robot.from_urdf(tmp_path / "missing.urdf", "tip")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotLoadError, match="cannot parse"):
        Robot.from_urdf(bad, "a")
    with pytest.raises(RobotLoadError, match="frame 'nope' not found"):
        Robot.from_urdf(PAPER_ARM_URDF, "nope")
    with pytest.raises(LfdPsoError, match="NaN"):
        arm.fk([np.nan, 0, 0])
    with pytest.raises(LfdPsoError, match="shape"):
        arm.fk([0.0, 0.0])
    with pytest.raises(LfdPsoError, match="NaN"):
        arm.ik([0.1, np.inf, 0.0])
    with pytest.raises(LfdPsoError, match="joint limits"):
        arm.check_q([0.0, 0.0, -1.0])
