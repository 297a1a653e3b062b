"""Motions in time (#30): limits, the blended checked path, retiming, sampling, export.

References are independent of the code under test: finite differences of the exported positions (1 ms),
the analytic geometry of a circular blend, Coal distances at the executed configurations, PyYAML's safe
loader on the exported file, the MoveIt configurations' published values.
"""

import dataclasses
import json
import warnings

import numpy as np
import pytest
import yaml

import lfdpso_pin as L
from lfdpso_pin.errors import LfdPsoError, TimingWarning
from lfdpso_pin.planning.blend import KEEP, BlendedPath, blend_lengths
from lfdpso_pin.planning.timing import FILL
from lfdpso_pin.world.limits import DEFAULT_ACCELERATION, KinematicLimits
from lfdpso_pin.world.robot import PAPER_ARM_URDF

DT = 1e-3  # the finite-difference step of the exported positions
TOL = 0.01  # 1 % over a limit is a violation


def fd_over(t, q, v_lim, a_lim):
    """Samples over a velocity or acceleration limit by finite differences of the positions at DT."""
    assert np.allclose(np.diff(t)[:-1], DT)
    v = np.diff(q, axis=0) / DT
    a = np.diff(q, 2, axis=0) / DT**2
    return int((np.abs(v) > (1 + TOL) * v_lim).any(axis=1).sum()), int(
        (np.abs(a) > (1 + TOL) * a_lim).any(axis=1).sum()
    )


# ---------------------------------------------------------------------- limits
def test_preset_limits_are_their_moveit_configurations():
    ur5, panda, arm = L.load_robot("ur5"), L.load_robot("panda"), L.load_robot("paper-arm")
    # ur_moveit_config: 5 rad/s^2 on every joint; URDF velocities 3.15 / 3.2 rad/s.
    assert np.allclose(ur5.limits.acceleration, 5.0) and not any(ur5.limits.defaulted)
    assert np.allclose(ur5.limits.velocity, np.asarray(ur5.model.velocityLimit))
    # panda_moveit_config (moveit_resources): 3.75, 1.875, 2.5, 3.125, 3.75, 5, 5 rad/s^2, jerk 500.
    assert np.allclose(panda.limits.acceleration, [3.75, 1.875, 2.5, 3.125, 3.75, 5.0, 5.0])
    assert np.allclose(panda.limits.jerk, 500.0)
    assert np.allclose(panda.limits.velocity, [2.175] * 4 + [2.61] * 3)
    # No MoveIt configuration: MoveIt's default acceleration, and it says so.
    assert np.allclose(arm.limits.acceleration, DEFAULT_ACCELERATION) and all(arm.limits.defaulted)
    assert "default" in arm.limits.source


def test_limits_are_immutable_and_checked():
    lim = L.load_robot("paper-arm").limits
    with pytest.raises(ValueError):
        lim.velocity[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        lim.velocity = np.ones(3)
    with pytest.raises(LfdPsoError, match="velocity limit of joint 'b'"):
        KinematicLimits(["a", "b"], [1.0, -1.0], [1.0, 1.0])
    robot = L.load_robot("paper-arm")
    with pytest.raises(L.RobotLoadError, match="joints"):
        robot.limits = KinematicLimits(["x"], [1.0], [1.0])


def test_joint_limits_yaml(tmp_path):
    f = tmp_path / "joint_limits.yaml"
    f.write_text(
        "robot_description_planning:\n  joint_limits:\n"
        "    joint1: {has_velocity_limits: true, max_velocity: 2.0,\n"
        "             has_acceleration_limits: true, max_acceleration: 4}\n"
        "    joint2: {has_acceleration_limits: false, max_acceleration: 0}\n"
        "    joint3: {has_acceleration_limits: true, max_acceleration: 7.5, has_jerk_limits: true, max_jerk: 100}\n"
        "    gripper: {has_acceleration_limits: true, max_acceleration: 1}\n"
    )
    robot = L.Robot.from_urdf(PAPER_ARM_URDF, "end_effector", joint_limits=f)
    lim = robot.limits
    assert lim.velocity.tolist() == [2.0, 6.0, 6.0]  # joint1 from the file, the others the URDF's
    assert lim.acceleration.tolist() == [4.0, DEFAULT_ACCELERATION, 7.5]
    assert lim.defaulted == (False, True, False)
    assert lim.jerk[2] == 100 and np.isnan(lim.jerk[0])


@pytest.mark.parametrize(
    "text, match",
    [
        ("joint_limits: [1, 2]", "not a MoveIt joint_limits.yaml"),
        ("joint_limits:\n  joint1: {has_acceleration_limits: true, max_acceleration: -3}", "finite number > 0"),
        ("joint_limits:\n  joint1: {has_acceleration_limits: yes please}", "true or false"),
        ("joint_limits:\n  joint1: {has_acceleration_limits: true}", "finite number > 0"),
        ("joint_limits: {joint1: [", "not valid YAML"),
        ("foo: 1", "not a MoveIt joint_limits.yaml"),
    ],
)
def test_bad_joint_limits_files_are_refused_in_one_line(tmp_path, text, match):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(LfdPsoError, match=match) as e:
        L.Robot.from_urdf(PAPER_ARM_URDF, "end_effector", joint_limits=f)
    assert "\n" not in str(e.value)
    with pytest.raises(LfdPsoError, match="not found"):
        L.Robot.from_urdf(PAPER_ARM_URDF, "end_effector", joint_limits=tmp_path / "missing.yaml")


# ---------------------------------------------------------------------- the blended path
def test_blend_geometry_is_the_analytic_arc():
    # An L-shaped corner of 90 degrees in 2-D, tangent length 0.25: radius 0.25, deviation r (1 - cos 45).
    Q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    path = BlendedPath(Q, [0.25])
    r = 0.25 / np.tan(np.pi / 4)
    assert path.length == pytest.approx(2 * 0.75 + r * np.pi / 2)
    assert path.max_deviation == pytest.approx(r * (1 - np.cos(np.pi / 4)))
    mid = path(path.waypoint_s[1])[0]
    center = np.array([0.75, 0.25])
    assert np.linalg.norm(mid - center) == pytest.approx(r)
    s = np.linspace(0, path.length, 2001)
    P, d1, d2 = path(s), path(s, 1), path(s, 2)
    assert np.allclose(np.linalg.norm(d1, axis=1), 1.0)  # unit speed
    fd = np.gradient(P, s, axis=0)
    assert np.abs(fd - d1).max() < 1e-3  # the tangent is the derivative, and continuous
    on_arc = np.linalg.norm(d2, axis=1) > 0
    assert np.allclose(np.linalg.norm(d2[on_arc], axis=1), 1 / r)
    # Within the deviation of the polyline everywhere, and on it outside the arc.
    dist = path.distance_to_polyline(P)
    assert dist.max() <= path.max_deviation + 1e-12
    assert np.abs(dist[~on_arc]).max() < 1e-12


def test_blends_are_sized_from_the_clearance():
    Q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    free = blend_lengths(Q)
    assert free[0] == pytest.approx(0.5)  # half the shorter segment
    tight = blend_lengths(Q, clearance=[0.1, 0.01, 0.1], swept=[1.0, 1.0], reach_norm=1.0)
    # ell (|reach| tan(theta/4) cos(theta/2) + D/L) = KEEP w
    theta = np.pi / 2
    assert tight[0] == pytest.approx(KEEP * 0.01 / (np.tan(theta / 4) * np.cos(theta / 2) + 1.0))
    assert blend_lengths(Q, clearance=[0.1, -0.001, 0.1], swept=[1.0, 1.0], reach_norm=1.0)[0] == 0.0
    stop = BlendedPath(Q, [0.0])  # no arc: the motion must stop at the corner
    assert len(stop.stops) == 3


# ---------------------------------------------------------------------- the new user's case (#30)
@pytest.fixture(scope="module")
def ur5_case():
    """UR5 preset, the paper's 0.5 s demonstrations, a configuration goal ~3 rad away, a sphere off the path."""
    robot = L.load_robot("ur5")
    demos = L.make_demonstrations(robot)
    mpg = L.MPG().fit(demos.queries, demos)
    goal = np.clip(robot.q_ref + np.array([3.0, 0.6, -1.0, 1.2, 1.5, 2.5]), robot.lower, robot.upper)
    planner = L.LfdPsoPlanner(robot, mpg, [L.Sphere([0.0, 0.6, 1.2], 0.05)], space="joint", r_safe=0.01)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = planner.plan(L.ConfigurationGoal(goal))
    return robot, planner, plan, [w for w in caught if issubclass(w.category, TimingWarning)]


def test_new_user_ur5_plan_is_within_the_limits(ur5_case, tmp_path):
    robot, _, plan, timing_warnings = ur5_case
    lim = robot.limits
    # Before: the demonstrations' own timing is far over the UR5's limits.
    raw = plan.retime(method="lfd")
    tm = raw.report.motion
    assert max(tm["peak_velocity_fraction"].values()) > 2.0
    assert max(tm["peak_acceleration"].values()) > 100.0
    assert not raw.success and any("over its velocity limit" in f for f in raw.failures)
    # After: plan() retimed it, said so, and the exported motion keeps within the limits.
    assert plan.success, plan.failures
    assert len(timing_warnings) == 1 and "retimed" in str(timing_warnings[0].message)
    assert plan.report.motion["method"] == "dmp" and plan.report.motion["within_limits"]
    path = plan.export(tmp_path / "ur5.csv", dt=DT)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    t, q = table[:, 0], table[:, 1 : 1 + robot.nv]
    assert fd_over(t[:-1], q[:-1], lim.velocity, lim.acceleration) == (0, 0)
    # At rest at both ends: the exported velocities, and the positions' first differences.
    qd = table[:, 1 + robot.nv : 1 + 2 * robot.nv]
    assert np.abs(qd[[0, -1]]).max() < 1e-9
    assert np.abs(np.diff(q[:2], axis=0)).max() / DT < 0.01 * lim.velocity.min()
    assert np.abs(np.diff(q[-2:], axis=0)).max() / DT < 0.01 * lim.velocity.min()
    # The report's fractions are the exported motion's, to the finite differences' accuracy.
    fv = np.abs(np.diff(q, axis=0) / DT).max(axis=0) / lim.velocity
    assert np.allclose(fv, list(plan.report.motion["peak_velocity_fraction"].values()), atol=0.01)


def test_the_default_timing_is_the_uniform_slowdown_of_retime(ur5_case):
    # plan() times the path once for both laws (the LfD's, then its slow-down): the same motion as retime().
    _, _, plan, _ = ur5_case
    again = plan.retime()
    assert all(np.array_equal(a, b) for a, b in zip(plan.sample(0.01), again.sample(0.01)))
    assert plan.report.motion["duration_s"] == again.report.motion["duration_s"]


def test_a_retimed_plan_reuses_its_path_and_proof_only_for_the_same_inputs(ur5_case):
    """plan() then retime(): the path, its blends' proof, the DMP's law and its peaks are reused, and the motion
    is the one built from scratch, bit for bit; other waypoints or another scene are timed anew."""
    import dataclasses

    _, _, plan, _ = ur5_case
    warm = plan.retime(velocity_scale=0.5)
    assert warm._prepared is plan._prepared is not None
    cold = dataclasses.replace(plan)  # a new plan: nothing to reuse
    assert getattr(cold, "_prepared", None) is None
    fresh = cold.retime(velocity_scale=0.5)
    assert fresh._prepared is not plan._prepared
    assert all(np.array_equal(a, b) for a, b in zip(warm.sample(0.01), fresh.sample(0.01)))
    assert warm.report.motion == fresh.report.motion
    # Waypoints edited in place after the timing: the proof is made again for them.
    edited = dataclasses.replace(plan)
    edited._prepared = plan._prepared
    edited.q = plan.q.copy()
    edited.q[len(plan.q) // 2] += 1e-3
    assert edited.retime()._prepared is not plan._prepared
    # Another scene (the same obstacles, built again): the proof is not taken on trust.
    before = plan._prepared
    assert plan.retime(scene=plan._rebuild_scene())._prepared is not before


def test_toppra_is_faster_than_the_uniform_slowdown_and_within_the_limits(ur5_case):
    robot, _, plan, _ = ur5_case
    lim = robot.limits
    fast = plan.retime(method="toppra")
    assert fast.success and fast.report.motion["duration_s"] <= plan.report.motion["duration_s"]
    t, q, qd, _ = fast.sample(DT)
    assert fd_over(t[:-1], q[:-1], lim.velocity, lim.acceleration) == (0, 0)
    assert np.abs(qd[[0, -1]]).max() < 1e-9
    # MoveIt's scaling factors: half the limits, and the motion keeps within them.
    slow = plan.retime(0.5, 0.25, method="toppra")
    t, q, _, _ = slow.sample(DT)
    assert fd_over(t[:-1], q[:-1], 0.5 * lim.velocity, 0.25 * lim.acceleration) == (0, 0)
    assert slow.report.motion["duration_s"] > fast.report.motion["duration_s"]


def test_the_motion_follows_the_checked_path(ur5_case):
    robot, planner, plan, _ = ur5_case
    t, q, _, _ = plan.sample(0.005)
    path = plan.motion.path
    # Every executed configuration lies on the polyline that was checked, but for the blends' arcs,
    # which stay within their deviation (tiny: the motion is on the path to < 1e-3 rad).
    dist = path.distance_to_polyline(q)
    assert dist.max() <= path.max_deviation + 1e-12 and path.max_deviation < 1e-3
    # The waypoints of the plan are passed (to the arcs' deviation) at the plan's times.
    at = plan.motion.at(plan.report.motion["waypoint_times_s"])[0]
    assert np.abs(at - robot.angles(plan.q)).max() <= path.max_deviation + 1e-9
    # Coal, at the executed configurations: clear, by at least (1 - KEEP) of what the check proved.
    floor = plan.report.motion["blends"]["check_floor_m"]
    assert floor > 0
    assert planner.scene.clearance(q).min() >= (1 - KEEP) * floor - 1e-6


def test_a_plan_over_a_limit_is_not_a_success(ur5_case):
    _, _, plan, _ = ur5_case
    raw = plan.retime(method="lfd")
    assert not raw.success
    joints = [f.split()[1] for f in raw.failures]
    tm = raw.report.motion
    worst = max(tm["peak_velocity_fraction"], key=tm["peak_velocity_fraction"].get)
    assert worst in joints
    # Retiming it again gives the success back: the path itself succeeded.
    assert raw.retime().success


def test_retimed_peaks_fill_the_binding_limit(ur5_case):
    _, _, plan, _ = ur5_case
    tm = plan.report.motion
    top = max(max(tm["peak_velocity_fraction"].values()), max(tm["peak_acceleration_fraction"].values()))
    assert top == pytest.approx(FILL, rel=1e-6)


# ---------------------------------------------------------------------- export and files
def test_yaml_and_json_are_joint_trajectories(ur5_case, tmp_path):
    robot, _, plan, _ = ur5_case
    t, q, qd, qdd = plan.sample(0.05)
    y = yaml.safe_load(plan.export(tmp_path / "m.yaml", dt=0.05).read_text())
    j = json.loads(plan.export(tmp_path / "m.json", dt=0.05).read_text())
    for msg in (y, j):
        assert msg["joint_names"] == list(robot.limits.names)
        assert len(msg["points"]) == len(t)
        for k in (0, len(t) // 2, -1):
            p = msg["points"][k]
            assert set(p) >= {"positions", "velocities", "accelerations", "time_from_start"}
            assert p["positions"] == q[k].tolist() and p["velocities"] == qd[k].tolist()
            assert p["accelerations"] == qdd[k].tolist()
            tf = p["time_from_start"]
            assert set(tf) == {"sec", "nanosec"} and 0 <= tf["nanosec"] < 10**9
            assert tf["sec"] + tf["nanosec"] * 1e-9 == pytest.approx(t[k], abs=1e-9)
    assert all(isinstance(x, float) for p in y["points"] for x in p["accelerations"])


def test_csv_reads_back_bit_for_bit(ur5_case, tmp_path):
    robot, _, plan, _ = ur5_case
    t, q, qd, qdd = plan.sample(0.05)
    path = plan.export(tmp_path / "m.csv", dt=0.05)
    lines = path.read_text().splitlines()
    names = list(robot.limits.names)
    kinds = ("position", "velocity", "acceleration")
    assert lines[0].split(",") == ["time"] + [f"{k}/{n}" for k in kinds for n in names]
    back = np.array([[float(x) for x in row.split(",")] for row in lines[1:]])
    assert np.array_equal(back, np.column_stack([t, q, qd, qdd]))  # 17 significant digits: exact


def test_retimed_plan_saves_and_loads(ur5_case, tmp_path):
    robot, _, plan, _ = ur5_case
    f = plan.retime(method="toppra").save(tmp_path / "p.npz")
    back = L.Plan.load(f, robot=robot)
    assert back.success and back.report.motion["method"] == "toppra"
    a, b = plan.retime(method="toppra").sample(0.01), back.sample(0.01)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_bad_requests_are_refused_in_one_line(ur5_case, tmp_path):
    _, planner, plan, _ = ur5_case
    for kw, match in [
        (dict(velocity_scale=0.0), "velocity_scale must be in"),
        (dict(velocity_scale=1.5), "velocity_scale must be in"),
        (dict(acceleration_scale=float("nan")), "acceleration_scale must be in"),
        (dict(acceleration_scale="fast"), "acceleration_scale must be a number"),
        (dict(method="ruckig"), "method must be one of"),
    ]:
        with pytest.raises(LfdPsoError, match=match) as e:
            plan.retime(**kw)
        assert "\n" not in str(e.value)
    with pytest.raises(LfdPsoError, match="velocity_scale"):
        planner.plan(L.ConfigurationGoal(plan.q[-1]), velocity_scale=2)
    with pytest.raises(LfdPsoError, match="suffix"):
        plan.export(tmp_path / "m.txt")
    with pytest.raises(LfdPsoError, match="dt"):
        plan.sample(0.0)
    bare = dataclasses.replace(plan, motion=None, report={})
    with pytest.raises(LfdPsoError, match="retime"):
        bare.sample(0.01)


def test_cli_plan_exports_within_the_scaled_limits(tmp_path):
    from lfdpso_pin.app.cli import main

    out = tmp_path / "traj.yaml"
    args = ["plan", "--robot", "paper-arm", "--query", "0.12", "-0.04", "0.04", "--obstacle", "0.15", "-0.01", "-0.05",
            "0.04", "--space", "joint", "--out", str(tmp_path / "p.npz"), "--export", str(out),
            "--velocity-scale", "0.5", "--acceleration-scale", "0.5", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    msg = yaml.safe_load(out.read_text())
    plan = L.Plan.load(tmp_path / "p.npz")
    tm = plan.report.motion
    assert tm["velocity_scale"] == 0.5 and msg["joint_names"] == ["joint1", "joint2", "joint3"]
    assert max(tm["peak_acceleration_fraction"].values()) <= 0.5 + 1e-9
    assert main([*args[:-7], "--export", str(tmp_path / "x.txt"), "--no-progress"]) == 2
    assert main([*args[:-5], "--velocity-scale", "0", "--no-progress"]) == 2


def test_batch_lines_take_the_scales(tmp_path):
    from lfdpso_pin.app.batch import read_problems
    from lfdpso_pin.app.settings import PlanSettings

    base = {"query": [0.12, -0.04, 0.04], "obstacles": [[0.15, -0.01, -0.05, 0.04]]}
    assert PlanSettings.from_dict({**base, "velocity_scale": 0.5}).velocity_scale == 0.5
    with pytest.raises(LfdPsoError, match="acceleration_scale must be in"):
        PlanSettings.from_dict({**base, "acceleration_scale": 0})
    f = tmp_path / "problems.jsonl"
    f.write_text(json.dumps({**base, "id": "a"}) + "\n" + json.dumps({**base, "id": "b", "velocity_scale": 0.2}) + "\n")
    a, b = read_problems(f, {"velocity_scale": 0.5})
    assert a.settings.velocity_scale == 0.5 and b.settings.velocity_scale == 0.2  # the line's key wins


def test_a_plan_pickles_without_its_scene(ur5_case):
    import pickle

    _, _, plan, _ = ur5_case
    assert plan.scene is not None
    back = pickle.loads(pickle.dumps(plan))
    assert back.scene is None and back.motion.duration == plan.motion.duration
    assert back.report.motion == plan.report.motion
