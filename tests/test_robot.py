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


def test_ik_path_from_guesses_reaches_every_target_and_keeps_the_guess_branch(arm):
    # A smooth joint path and its tip path moved by up to 3 mm (a Cartesian modification): started from the
    # path's own configurations, each waypoint's IK lands within the tolerance (checked by the hand-written
    # FK, not by the IK's residual) near its guess; a guess on the other elbow branch still reaches the target
    # (the solve from the previous waypoint is the fallback only when the guess misses).
    t = np.linspace(0.0, 1.0, 20)[:, None]
    Q = np.array([0.1, -0.6, 1.0]) + t * np.array([0.5, 0.3, -0.4])
    rng = np.random.default_rng(4)
    targets = np.array([paper_arm_fk(q) for q in Q]) + rng.uniform(-0.003, 0.003, (20, 3))
    out, err = arm.ik_path(targets, Q[0], strict=False, guesses=Q)
    assert err.max() <= 1e-6
    np.testing.assert_allclose([paper_arm_fk(q) for q in out], targets, atol=2e-6)
    # The same branch as the guess: to first order a tip move dp moves the joints by at most
    # |dp| / sigma_min(J) (J the position Jacobian at the guess); 2x for the second-order rest.
    for q, q_out, dp in zip(Q, out, targets - [paper_arm_fk(q) for q in Q], strict=True):
        J = pin.computeFrameJacobian(arm.model, arm.model.createData(), q, arm.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        sigma = np.linalg.svd(J[:3], compute_uv=False).min()
        assert np.linalg.norm(q_out - q) <= 2.0 * np.linalg.norm(dp) / sigma
    strict = arm.ik_path(targets, Q[0], guesses=Q)
    np.testing.assert_array_equal(strict, out)
    with pytest.raises(RobotLoadError, match="one configuration per target"):
        arm.ik_path(targets, Q[0], guesses=Q[:-1])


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


# ---------------------------------------------------------------------------- locked joints, collision models
OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


def _full_panda(urdf="panda_collision.urdf"):
    from lfdpso_pin import example_robot_data_dir

    share = example_robot_data_dir()
    path = share / "example-robot-data/robots/panda_description/urdf" / urdf
    return pin.buildModelsFromUrdf(str(path), package_dirs=[str(share)])


@pytest.mark.parametrize("collision", ["primitive", "mesh"])
def test_locked_fingers_sit_where_the_full_model_puts_them(collision):
    """The reduced model at q places every link as the full model at (q, fingers) does (Pinocchio's FK
    of the full model is the reference), for the fingers' default and open values."""
    model, cmodel, _ = _full_panda("panda.urdf" if collision == "mesh" else "panda_collision.urdf")
    rng = np.random.default_rng(0)
    for locks in ({}, OPEN, {"panda_finger_joint1": 0.02, "panda_joint7": 0.3}):
        robot = load_robot("panda", collision=collision, locked_joints=locks)
        full = {"panda_finger_joint1": 0.001, "panda_finger_joint2": 0.0} | locks
        assert robot.locked_joints == full and robot.collision == collision
        data, rdata = model.createData(), robot.model.createData()
        for _ in range(3):
            q = rng.uniform(robot.lower, robot.upper)
            qf = np.empty(model.nq)
            for j in range(1, model.njoints):
                n = model.names[j]
                qf[model.idx_qs[j]] = full[n] if n in full else q[robot.model.idx_qs[robot.model.getJointId(n)]]
            pin.framesForwardKinematics(model, data, qf)
            pin.framesForwardKinematics(robot.model, rdata, q)
            for name in ("panda_leftfinger", "panda_rightfinger", "panda_hand_tcp"):
                a = data.oMf[model.getFrameId(name)]
                b = rdata.oMf[robot.model.getFrameId(name)]
                np.testing.assert_allclose(b.homogeneous, a.homogeneous, atol=1e-12)
        # the fingers' collision geometry goes with them: 2 x 0.04 m apart when open
        gm = robot.collision_model
        gd = gm.createData()
        pin.updateGeometryPlacements(robot.model, rdata, gm, gd, robot.q_ref)
        ids = [i for i, g in enumerate(gm.geometryObjects) if "finger" in g.name]
        assert ids and all(gm.geometryObjects[i].parentJoint != 0 for i in ids)


def test_the_mesh_panda_has_the_primitive_pandas_pairs_and_home():
    import coal

    prim, mesh = load_robot("panda"), load_robot("panda", collision="mesh")
    assert all(not isinstance(g.geometry, coal.BVHModelBase) for g in mesh.collision_model.geometryObjects)
    assert any(isinstance(g.geometry, coal.ConvexBase) for g in mesh.collision_model.geometryObjects)
    np.testing.assert_array_equal(mesh.q_ref, prim.q_ref)

    def link_pairs(r):
        cm, m = r.collision_model, r.model
        name = lambda k: m.frames[cm.geometryObjects[k].parentFrame].name  # noqa: E731
        return {frozenset((name(p.first), name(p.second))) for p in cm.collisionPairs}

    assert link_pairs(mesh) == link_pairs(prim) and len(link_pairs(mesh)) > 10
    raw = load_robot("panda", collision="mesh", convex_hulls=False)
    assert any(isinstance(g.geometry, coal.BVHModelBase) for g in raw.collision_model.geometryObjects)


def test_from_urdf_locks_a_joint_and_drops_it_from_a_full_home():
    robot = Robot.from_urdf(PAPER_ARM_URDF, "end_effector", locked_joints={"joint2": 0.3}, q_ref=[2.75, 0.3, 0.75])
    assert robot.nv == 2 and robot.locked_joints == {"joint2": 0.3}
    np.testing.assert_allclose(robot.q_ref, [2.75, 0.75])
    np.testing.assert_allclose(robot.fk([0.1, 0.5]), paper_arm_fk([0.1, 0.3, 0.5]), atol=1e-12)
    d = robot.locked_joints
    d["joint2"] = 9.0  # a copy: the record cannot be changed from outside
    assert robot.locked_joints == {"joint2": 0.3}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"locked_joints": {"panda_finger_joint3": 0.01}}, "'panda_finger_joint3' is not a joint of panda"),
        ({"locked_joints": {"panda_finger_joint1": 0.065}}, r"0\.065 is outside its limits \[0, 0\.04\]"),
        ({"locked_joints": {"panda_joint1": float("nan")}}, "not a finite number"),
        ({"locked_joints": {"panda_joint1": "open"}}, "not a number"),
        ({"locked_joints": ["panda_joint1"]}, "must map joint names to values"),
        ({"collision": "voxels"}, "no 'voxels' collision model; its collision models: primitive, mesh"),
    ],
)
def test_bad_locks_and_collision_models_say_so(kwargs, message):
    with pytest.raises(RobotLoadError, match=message) as info:
        load_robot("panda", **kwargs)
    assert "\n" not in str(info.value)
    with pytest.raises(RobotLoadError, match="no 'primitive' collision model"):
        load_robot("ur5", collision="primitive")


def test_a_model_refuses_other_locked_values(tmp_path):
    from lfdpso_pin import MPG, make_demonstrations
    from lfdpso_pin.app.settings import load_model
    from lfdpso_pin.planner import LfdPsoPlanner

    closed, opened = load_robot("panda"), load_robot("panda", locked_joints=OPEN)
    goals = closed.fk(closed.q_ref) + np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, -0.05]])
    model = MPG().fit(goals, make_demonstrations(opened, goals))
    assert model.locked_joints_ == OPEN
    with pytest.raises(LfdPsoError, match=r"'panda_finger_joint1' locked at 0\.04, the robot has it locked at 0\.001"):
        LfdPsoPlanner(closed, model, [])
    LfdPsoPlanner(opened, model, [])  # the same values: accepted
    path = model.save(tmp_path / "m.npz")
    assert MPG.load(path).locked_joints_ == OPEN
    with pytest.raises(LfdPsoError, match="locked at 0.001"):
        load_model(path, closed)
    load_model(path, opened)
    # a file saved before the record: loads, and checks what it can (the joints), not the values
    with np.load(path, allow_pickle=False) as f:
        old = {k: f[k] for k in f.files if not k.startswith("locked_")}
    np.savez(tmp_path / "old.npz", **old)
    assert load_model(tmp_path / "old.npz", closed).locked_joints_ is None


def test_lock_in_settings_cli_and_jsonl(tmp_path, capsys):
    from lfdpso_pin.app.settings import PlanSettings, build_robot
    from lfdpso_pin.cli import main

    s = PlanSettings.from_dict(
        {"query": [0.5, 0, 0.5], "obstacles": [[0, 0, 0, 0.1]], "robot": "panda", "collision": "mesh", "lock": OPEN}
    )
    assert s.lock == tuple(sorted(OPEN.items())) and PlanSettings.from_dict(s.to_dict()) == s
    assert s.to_dict()["lock"] == OPEN
    robot = build_robot(s)
    assert robot.locked_joints == OPEN and robot.collision == "mesh"
    with pytest.raises(LfdPsoError, match="given twice"):
        PlanSettings(query=(0, 0, 1), obstacles=((0, 0, 0, 1),), lock=(("a", 1.0), ("a", 2.0)))
    with pytest.raises(LfdPsoError, match="must map joint names"):
        PlanSettings(query=(0, 0, 1), obstacles=((0, 0, 0, 1),), lock=[1, 2])
    base = ["plan", "--robot", "panda", "--query", "0.5", "0", "0.5", "--obstacle", "0", "0", "0", "0.1"]
    for extra, message in (
        (["--lock", "panda_finger_joint1=0.065"], "outside its limits"),
        (["--lock", "panda_finger_joint1"], "expected JOINT=VALUE"),
        (["--lock", "panda_fingers=0.04"], "is not a joint of panda"),
        (["--robot", str(PAPER_ARM_URDF), "--ee-frame", "end_effector", "--collision", "mesh"], "a URDF robot"),
    ):
        try:
            code = main(base + extra + ["--out", str(tmp_path / "p.npz")])
        except SystemExit as exc:  # argparse's own usage errors
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and message in err and err.count("\n") == 1, err


# ------------------------------------------------------------------ the IK solver the robot owns (#29)
class ElbowFormula:
    """Closed-form IK of the paper arm's tip: ``paper_arm_fk`` inverted by hand (the elbow branch q3 > 0)."""

    @staticmethod
    def angles(target):
        x, y, z = target
        a, b = np.hypot(x, z) - L2, L1 - y  # a = L3 c2 + L4 c23, b = L3 s2 + L4 s23
        q3 = np.arccos(np.clip((a * a + b * b - L3**2 - L4**2) / (2 * L3 * L4), -1.0, 1.0))
        q2 = np.arctan2(b, a) - np.arctan2(L4 * np.sin(q3), L3 + L4 * np.cos(q3))
        return np.array([np.arctan2(x, z), q2, q3])


def test_ik_is_the_robots_solver_and_another_solver_plugs_in(arm):
    """Issue #29: the IK is an object the robot owns (``robot.ik_solver``, built from the model, the frame and the
    limits); another solver plugs in through ``Robot(..., ik_solver=...)`` and serves ik, ik_path and
    ik_attempt, with the shared miss reports. Checked against the hand-written FK and its hand inverse."""
    from lfdpso_pin import DampedLeastSquaresIK, IKSolver, UnreachableError

    solver = arm.ik_solver
    assert isinstance(solver, DampedLeastSquaresIK) and solver.model is arm.model
    assert solver.frame_id == arm.ee_frame_id and solver.limits[0] is arm.lower and solver.limits[1] is arm.upper
    calls = []

    class Formula(IKSolver):
        def closest(self, target, q0, *, tol, restarts=8, seed=0, **options):
            calls.append(np.array(q0))
            lo, hi = self.limits
            q = np.clip(ElbowFormula.angles(target), lo, hi)
            return q, self.errors(target, q)[0], True  # a closed form: any miss is real

    robot = Robot(arm.model, arm.collision_model, ee_frame=arm.ee_frame, q_ref=arm.q_ref, ik_solver=Formula)
    assert type(robot.ik_solver) is Formula
    rng = np.random.default_rng(8)
    Q = rng.uniform([-2.0, -1.0, 0.3], [2.0, 0.5, 2.5], (20, 3))  # the tip stays ahead of the column (a > 0)
    T = np.array([paper_arm_fk(q) for q in Q])
    for q_true, target in zip(Q, T):
        np.testing.assert_allclose(robot.ik(target), q_true, atol=1e-9)
    np.testing.assert_allclose(robot.ik_path(T), Q, atol=1e-9)
    a, err, stationary = robot.ik_attempt(T[0], robot.q_ref)
    np.testing.assert_allclose(a, Q[0], atol=1e-9)
    assert err < 1e-12 and stationary and len(calls) == 2 * len(Q) + 1
    np.testing.assert_array_equal(calls[0], robot.q_ref)  # the robot's default warm start
    # A target out of reach: the closest the solver found, its gap from the hand FK, in the shared message.
    far = np.array([0.0, L1, 0.5])
    gap = np.linalg.norm(paper_arm_fk(np.clip(ElbowFormula.angles(far), arm.lower, arm.upper)) - far)
    with pytest.raises(UnreachableError, match=f"unreachable for {robot.name}: .* is {gap * 1000:.3g} mm away"):
        robot.ik(far)
    with pytest.raises(RobotLoadError, match="must build an IKSolver"):
        Robot(arm.model, ee_frame=arm.ee_frame, ik_solver=lambda *a, **k: object())


def test_what_the_solver_was_built_from_is_read_only(arm):
    for name in ("model", "ee_frame", "ee_frame_id", "lower", "upper", "q_ref", "name", "ik_solver"):
        before = getattr(arm, name)
        with pytest.raises(AttributeError, match=f"Robot's {name} is read-only"):
            setattr(arm, name, before)
        assert getattr(arm, name) is before


def test_ik_threads_compute_in_data_of_their_own(arm):
    """Never one pin.Data shared by threads: the robot's FK and its solver each get one per thread, and a
    batch of IK solved by 4 threads at once equals the same batch solved alone, bit for bit."""
    import threading

    rng = np.random.default_rng(9)
    T = arm.fk_batch(rng.uniform(arm.lower, arm.upper, (12, 3)))
    alone = [arm.ik(t) for t in T]
    out, datas, barrier = {}, [], threading.Barrier(4)

    def run(i):
        barrier.wait()
        datas.append((arm._kin_data(), arm.ik_solver._data.get()))
        out[i] = [arm.ik(t) for t in T]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    ids = {id(d) for pair in datas for d in pair}
    assert len(ids) == 8 and id(arm.data) not in ids
    for i in range(4):
        for a, b in zip(out[i], alone):
            np.testing.assert_array_equal(a, b)
