"""Bad inputs, in one place: every case raises a specific exception type with a message naming the
problem, and it is raised before any work (checked with spies on the expensive steps).

The CLI side of the same cases (exit code 2, one line) is in ``test_cli.py``.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from lfdpso_pin import collision, dmp
from lfdpso_pin._base.validation import as_array, check_positive
from lfdpso_pin.collision import Box, Capsule, CollisionScene, Sphere, as_obstacles, interpolate_path
from lfdpso_pin.demonstrations import Demonstrations, make_demonstrations
from lfdpso_pin.dmp import DMP
from lfdpso_pin.errors import ExtrapolationWarning, InfeasibleError, LfdPsoError, RobotLoadError, UnreachableError
from lfdpso_pin.fitness import (
    Fitness,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    SphereObstacles,
    Term,
    paper_fitness,
)
from lfdpso_pin.generalization import MPG, RTG
from lfdpso_pin.planner import LfdPsoPlanner
from lfdpso_pin.robot import PAPER_ARM_URDF, Robot, load_robot
from lfdpso_pin.swarm import PSO, GaussianSwarm

QUERY = np.array([0.12, -0.04, 0.04])
OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
R_SAFE = 0.001


# ----------------------------------------------------------------------------------- fixtures
class SpyPSO(PSO):
    """A PSO that records every minimize call (the planner copies it: the list is shared)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls = []

    def minimize(self, fun, x0, sigma, **kwargs):
        self.calls.append(np.array(x0))
        return super().minimize(fun, x0, sigma, **kwargs)


class SpyGeneralizer:
    """Wraps a fitted generalizer and records the queries it is asked for."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    def predict(self, query):
        self.calls.append(np.array(query))
        return self.inner.predict(query)


@pytest.fixture
def spies(robot, mpg, monkeypatch):
    """A planner factory whose IK (``ik`` and ``ik_solutions``), generalizer and optimizer all record their calls."""
    ik_calls = []

    def spy(real):
        def call(*args, **kwargs):
            ik_calls.append(args)
            return real(*args, **kwargs)

        return call

    monkeypatch.setattr(robot, "ik", spy(robot.ik))
    monkeypatch.setattr(robot, "ik_solutions", spy(robot.ik_solutions))
    made = {}

    def make(obstacles=OBSTACLES, **kwargs):
        made["gen"] = SpyGeneralizer(mpg)
        made["opt"] = SpyPSO(6, 2)
        kwargs.setdefault("polish", False)  # the swarm alone: its calls are what these tests count
        planner = LfdPsoPlanner(robot, made["gen"], obstacles, optimizer=made["opt"], **kwargs)
        return planner

    def calls():
        return len(ik_calls), len(made["gen"].calls), len(made["opt"].calls)

    return make, calls


def one_line(exc_info) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg, msg  # the CLI prints messages as single lines
    return msg


# ------------------------------------------------------------------------------ error classes
def test_error_hierarchy():
    for cls in (UnreachableError, InfeasibleError, RobotLoadError):
        assert issubclass(cls, LfdPsoError)
    assert issubclass(LfdPsoError, ValueError)
    assert issubclass(ExtrapolationWarning, UserWarning) and not issubclass(ExtrapolationWarning, LfdPsoError)


@pytest.mark.parametrize(
    "x, shape, match",
    [
        ([1.0, np.nan], (2,), r"x contains NaN or inf: x\[1\] = nan"),
        ([[0.0, 0.0], [0.0, -np.inf]], (2, 2), r"x\[1, 1\] = -inf"),
        ([1.0, 2.0], (3,), r"shape \(3\), got \(2,\)"),
        ([[1.0, 2.0, 3.0]], (3,), r"shape \(3\), got \(1, 3\)"),
        ([[1.0, 2.0]], (None, 3), r"shape \(any, 3\)"),
        ("abc", None, "numeric"),
        ({"a": 1}, None, "numeric"),
    ],
)
def test_as_array_messages(x, shape, match):
    with pytest.raises(LfdPsoError, match=match) as exc:
        as_array(x, "x", shape)
    one_line(exc)


@pytest.mark.parametrize(
    "value, kwargs, match",
    [
        (0, {}, "> 0, got 0.0"),
        (-1, {}, "> 0"),
        (np.nan, {}, "finite"),
        (np.inf, {}, "finite"),
        ("a", {}, "number"),
        (2.5, dict(integer=True), "integer, got 2.5"),
        (1, dict(minimum=2), ">= 2, got 1"),
        (np.float64(-0.5), dict(minimum=0.0), "got -0.5$"),  # not "np.float64(-0.5)"
    ],
)
def test_check_positive_messages(value, kwargs, match):
    with pytest.raises(LfdPsoError, match=match):
        check_positive(value, "v", **kwargs)


# ---------------------------------------------------------------------------- bad queries
@pytest.mark.parametrize(
    "query, match",
    [
        ([np.nan, 0.0, 0.0], "NaN or inf"),
        ([0.12, np.inf, 0.0], "NaN or inf"),
        ([0.12, 0.0, -np.inf], "NaN or inf"),
        ([0.12, 0.0], r"shape \(3\)"),
        ([0.12, 0.0, 0.0, 0.0], r"shape \(3\)"),
        ([[0.12, -0.04, 0.04]], r"shape \(3\)"),
        (None, r"shape \(3\)"),
        ("goal", "numeric"),
    ],
)
def test_planner_bad_query_before_any_work(spies, query, match):
    make, calls = spies
    planner = make()
    with pytest.raises(LfdPsoError, match=match) as exc:
        planner.plan(query)
    one_line(exc)
    assert calls() == (0, 0, 0)  # no IK, no generalization, no optimization


def test_spies_see_a_valid_plan(spies):
    # The spies must be able to fail the tests above: a valid request goes through all three.
    make, calls = spies
    plan = make().plan(QUERY)
    n_ik, n_gen, n_opt = calls()
    assert n_ik >= 1 and n_gen == 1 and n_opt == 1
    assert plan.fitness.shape == (3,)


@pytest.fixture(scope="module")
def rtg(demos):
    return RTG().fit(demos.queries, demos)


@pytest.mark.parametrize("gen", ["mpg", "rtg"])
@pytest.mark.parametrize(
    "query, match",
    [
        ([0.14, np.nan, 0.0], r"query contains NaN or inf: query\[1\] = nan"),
        ([np.inf, 0.0, 0.0], "NaN or inf"),
        ([0.14, 0.0], r"query must have shape \(3\)"),
        ([[0.14, 0.0, 0.0]], r"query must have shape \(3\)"),
    ],
)
def test_generalizer_bad_query(request, gen, query, match):
    model = request.getfixturevalue(gen)
    for method in (model.predict, model.predict_params):
        with pytest.raises(LfdPsoError, match=match) as exc:
            method(query)
        one_line(exc)
    with pytest.raises(LfdPsoError, match="shape"):
        model.predict_batch(np.zeros(3))
    with pytest.raises(LfdPsoError, match="not fitted"):
        type(model)().predict(query)


def test_robot_bad_configuration_and_target(robot):
    with pytest.raises(LfdPsoError, match="NaN or inf"):
        robot.ik([0.1, np.nan, 0.0])
    with pytest.raises(LfdPsoError, match=r"target must have shape \(3\)"):
        robot.ik([0.1, 0.0])
    with pytest.raises(LfdPsoError, match=r"q must have shape \(3\)"):
        robot.fk([0.0, 0.0])
    with pytest.raises(LfdPsoError, match=r"Q must have shape \(any, 3\)"):
        robot.fk_batch(np.zeros((4, 2)))
    with pytest.raises(RobotLoadError, match=r"q_home\[2\] = -1 is outside the joint limits"):
        make_demonstrations(robot, goals=[QUERY], q_home=[0.0, 0.0, -1.0])


# ------------------------------------------------------------------------------ unreachable
def test_unreachable_query_before_generalizing(spies):
    make, calls = spies
    with pytest.raises(UnreachableError, match=r"unreachable for paper-arm: closest .* mm away") as exc:
        make().plan([0.5, 0.5, 0.5])
    one_line(exc)
    n_ik, n_gen, n_opt = calls()
    assert n_ik == 1 and n_gen == 0 and n_opt == 0


def test_unreachable_distance_in_message(robot):
    # Straight above the base at 1 m: the arm (total length 0.201 m from the base, all joints in
    # a chain from the origin) cannot come closer than 1 - 0.201 m = 799 mm.
    with pytest.raises(UnreachableError) as exc:
        robot.ik([0.0, 1.0, 0.0])
    mm = float(re.search(r"is ([0-9.e+]+) mm away", str(exc.value)).group(1))
    assert mm >= 1000 * (1.0 - (0.017 + 0.017 + 0.067 + 0.100)) - 1.0
    with pytest.raises(UnreachableError, match="waypoint 1"):
        robot.ik_path([QUERY, [0.0, 1.0, 0.0]])
    with pytest.raises(UnreachableError, match="unreachable"):
        make_demonstrations(robot, goals=[QUERY, [0.5, 0.5, 0.5]])


# ------------------------------------------------------------------------- extrapolation
def _warned_distance(record) -> float:
    msgs = [str(w.message) for w in record if issubclass(w.category, ExtrapolationWarning)]
    assert len(msgs) == 1, msgs
    return float(re.search(r"is ([0-9.e+-]+) m from it", msgs[0]).group(1))


@pytest.mark.parametrize(
    "query, distance",
    [
        ([0.17, 0.0, 0.0], 0.01),  # 1 cm beyond x_max = 0.16
        ([0.17, 0.05, 0.0], np.hypot(0.01, 0.01)),  # beyond an edge of the box: Euclidean gap
        ([0.11, -0.05, 0.05], np.sqrt(3) * 0.01),  # beyond a corner
    ],
)
def test_query_outside_training_box_warns_with_distance(spies, query, distance):
    make, calls = spies
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        plan = make().plan(query)
    assert _warned_distance(record) == pytest.approx(distance, rel=1e-3)
    assert calls()[2] == 1  # a warning, not an error: the plan is made
    assert plan.q.shape == (50, 3)


def test_query_inside_training_box_does_not_warn(mpg):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtrapolationWarning)
        mpg.predict([0.16, 0.04, -0.04])  # a corner, on the box
        mpg.predict([0.13, 0.01, 0.0])


# ------------------------------------------------------------------------------ infeasible
def test_obstacle_containing_goal_is_infeasible_before_optimizing(spies):
    make, calls = spies
    obstacles = np.vstack([OBSTACLES, [*QUERY, 0.01]])
    with pytest.raises(InfeasibleError, match=r"infeasible request: the goal .* inside obstacle 2") as exc:
        make(obstacles).plan(QUERY)
    one_line(exc)
    assert calls()[2] == 0


def test_obstacle_containing_start_is_infeasible_before_optimizing(spies, robot):
    make, calls = spies
    start = robot.fk(robot.q_ref)
    with pytest.raises(InfeasibleError, match=r"the start .* inside obstacle 0"):
        make([[*start, 0.005], *OBSTACLES]).plan(QUERY)
    assert calls()[2] == 0


@pytest.mark.parametrize("gap, infeasible", [(0.0005, True), (0.0015, False)])
def test_infeasible_uses_r_safe_margin(spies, gap, infeasible):
    # A sphere whose surface is `gap` from the goal: within R_safe = 1 mm it is refused.
    make, calls = spies
    r = 0.01
    center = QUERY + np.array([0.0, 0.0, r + gap])
    planner = make([[*center, r]], r_safe=R_SAFE)
    if infeasible:
        with pytest.raises(InfeasibleError, match="within R \\+ R_safe"):
            planner.plan(QUERY)
        assert calls()[2] == 0
    else:
        planner.plan(QUERY)
        assert calls()[2] == 1


def test_joint_space_arm_at_start_inside_obstacle(spies, robot):
    # A sphere on the forearm, halfway between joint 3 and the tip, at the home pose: the end
    # effector is 5 cm away, so only the whole-arm check of joint space finds it.
    make, calls = spies
    F = robot.frame_positions(robot.q_ref, ["link4", "end_effector"])
    center = F.mean(axis=0)
    assert np.linalg.norm(center - robot.fk(robot.q_ref)) > 0.04
    # Blamed on the start, naming the link and the obstacle (#31).
    with pytest.raises(InfeasibleError, match=r"start configuration puts link 'link\d' within R_safe of obstacle 0"):
        make([[*center, 0.005]], space="joint").plan(QUERY)
    assert calls()[2] == 0


# ------------------------------------------------------------------------------ obstacles
@pytest.mark.parametrize("radius", [0.0, -0.01, np.nan, np.inf])
def test_planner_bad_radius_before_building_the_scene(robot, mpg, monkeypatch, radius):
    def no_scene(*args, **kwargs):
        raise AssertionError("a collision scene was built before the obstacles were checked")

    monkeypatch.setattr(collision, "CollisionScene", no_scene)
    bad = np.vstack([OBSTACLES, [0.1, 0.0, 0.0, radius]])
    with pytest.raises(LfdPsoError, match=r"obstacles\[2\]: Sphere radius must be") as exc:
        LfdPsoPlanner(robot, mpg, bad)
    one_line(exc)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Sphere([0, 0, 0], 0.0), "Sphere radius must be > 0, got 0.0"),
        (lambda: Sphere([0, 0, 0], -1e-3, name="ball"), "Sphere 'ball' radius"),
        (lambda: Sphere([0, np.nan, 0], 0.1), "center contains NaN"),
        (lambda: Capsule([0, 0, 0], [0, 0, 1], 0.0), "Capsule radius"),
        (lambda: Box([0, 0, 0], [0.1, 0.0, 0.1]), r"Box half_extents\[y\]"),
        (lambda: Box([0, 0, 0], [0.1, 0.1, -0.1]), r"half_extents\[z\]"),
        (lambda: SphereObstacles([[0, 0, 0], [1, 1, 1]], [0.1, -0.1]), r"radii\[1\] = -0.1 \(obstacle index 1\)"),
        (lambda: SphereObstacles([[0, 0, 0]], [0.0]), r"radii\[0\] = 0.0"),
        (lambda: SphereObstacles([[0, 0, 0]], [0.1, 0.2]), "same number of obstacles"),
        (lambda: paper_fitness([[0, 0, 0]], [-0.02]), "radii must be > 0"),
        (lambda: as_obstacles([[0.1, 0.0, 0.0]]), r"shape \(any, 4\)"),
        (lambda: as_obstacles([Sphere([0, 0, 0], 0.1), [0, 0, 0, 0.1]]), r"obstacles\[1\] is a list"),
        (lambda: as_obstacles(None), "got None"),
    ],
)
def test_bad_obstacles(make, match):
    with pytest.raises(LfdPsoError, match=match) as exc:
        make()
    one_line(exc)


def test_cartesian_space_refuses_boxes(robot, mpg):
    with pytest.raises(LfdPsoError, match="spheres only"):
        LfdPsoPlanner(robot, mpg, [Box([0.1, 0, 0], [0.01, 0.01, 0.01])])


# ------------------------------------------------------------------------- demonstrations
T50 = np.linspace(0.0, 0.5, 50)


@pytest.fixture
def no_dmp_fit(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("DMPs were fitted before the demonstrations were checked")

    monkeypatch.setattr(dmp.DMP, "fit_batch", boom)


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.zeros((0, 3)), np.zeros((0, 50, 3)), T50), "empty"),
        ((np.zeros((0, 3)), [], T50), "empty"),
        ((np.zeros((2, 3)), [np.zeros((50, 3)), np.zeros((40, 3))], T50), "unequal shapes"),
        ((np.zeros((2, 3)), [np.zeros((50, 3)), np.zeros((50, 2))], T50), "unequal shapes"),
        ((np.zeros((1, 3)), np.zeros((1, 50, 3)), T50), "at least 2 demonstrations"),
        ((np.zeros((3, 3)), np.zeros((2, 50, 3)), T50), r"queries must have shape \(2, any\)"),
        ((np.zeros((2, 3)), np.zeros((2, 50, 3)), T50[:40]), r"t must have shape \(50\)"),
        ((np.zeros((2, 3)), np.full((2, 50, 3), np.nan), T50), "NaN or inf"),
    ],
)
def test_mpg_bad_demonstrations_before_fitting(no_dmp_fit, args, match):
    model = MPG()
    with pytest.raises(LfdPsoError, match=match) as exc:
        model.fit(*args)
    one_line(exc)
    assert not hasattr(model, "Y_train_")


def test_demonstrations_container_checks():
    q = np.zeros((2, 50, 3))
    with pytest.raises(LfdPsoError, match="demonstrations are empty"):
        Demonstrations(np.zeros((0, 3)), T50, q[:0], q[:0], q[:0])
    with pytest.raises(LfdPsoError, match="unequal lengths"):
        Demonstrations(np.zeros((2, 3)), T50, [q[0], q[1, :40]], q, q)
    with pytest.raises(LfdPsoError, match=r"demonstrations.qd must have shape \(M=2, N=50, nq\)"):
        Demonstrations(np.zeros((2, 3)), T50, q, q[:, :40], q)
    with pytest.raises(LfdPsoError, match=r"demonstrations.qdd must have shape"):
        Demonstrations(np.zeros((2, 3)), T50, q, q, q[..., :2])
    bad = q.copy()
    bad[1, 7, 2] = np.inf
    with pytest.raises(LfdPsoError, match=r"demonstrations.q contains NaN or inf: demonstrations.q\[1, 7, 2\]"):
        Demonstrations(np.zeros((2, 3)), T50, bad, q, q)
    # Lists are accepted and stored as float arrays.
    d = Demonstrations([[0.1, 0, 0], [0.2, 0, 0]], list(T50), q.tolist(), q, q)
    assert d.q.dtype == float and d.queries.shape == (2, 3) and len(d) == 2


def test_make_demonstrations_empty_goals_before_ik(robot, monkeypatch):
    monkeypatch.setattr(robot, "ik", lambda *a, **k: pytest.fail("IK ran before the goals were checked"))
    with pytest.raises(LfdPsoError, match="goals are empty"):
        make_demonstrations(robot, goals=np.zeros((0, 3)))
    with pytest.raises(LfdPsoError, match="NaN or inf"):
        make_demonstrations(robot, goals=[[0.1, np.nan, 0.0]])


def test_dmp_bad_demonstration():
    with pytest.raises(LfdPsoError, match="at least 3 samples"):
        DMP().fit(np.zeros(0), np.zeros((0, 3)))
    with pytest.raises(LfdPsoError, match="strictly increasing"):
        DMP().fit(np.zeros(5), np.zeros((5, 3)))


# ---------------------------------------------------------------------------- robot loading
URDF_HEAD = "<robot name='x'><link name='a'/><link name='b'/>"
LIMITED = "<limit lower='-1' upper='1' effort='1' velocity='1'/>"


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "cannot parse URDF"),
        ("this is not xml", "cannot parse URDF"),
        ("<robot name='x'><link name='a'>", "cannot parse URDF .*XML_ERROR"),
        ("<foo/>", "cannot parse URDF .*'robot' element"),
        (
            URDF_HEAD + "<joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>",
            "cannot parse URDF .*does not specify limits",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'><collision><geometry><mesh filename='package://nope/m.stl'/>"
            "</geometry></collision></link><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
            "<axis xyz='0 0 1'/>" + LIMITED + "</joint></robot>",
            "Mesh package://nope/m.stl could not be found",
        ),
        # Continuous joints are supported now (tests/test_arms.py); a floating joint is not (arms engineer).
        (
            URDF_HEAD + "<joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
            "not supported: only 1-dof revolute, prismatic and continuous joints",
        ),
        ("<robot name='x'><link name='a'/></robot>", "no degrees of freedom"),
    ],
)
def test_malformed_urdf(tmp_path, capfd, text, match):
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    capfd.readouterr()
    with pytest.raises(RobotLoadError, match=match) as exc:
        Robot.from_urdf(path, "b")
    one_line(exc)
    # urdfdom's own report is in the message, not printed to the process's stderr.
    assert "Error" not in capfd.readouterr().err


def test_binary_urdf(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(RobotLoadError, match="cannot parse URDF"):
        Robot.from_urdf(path, "b")


def test_missing_urdf(tmp_path):
    with pytest.raises(RobotLoadError, match="URDF not found"):
        Robot.from_urdf(tmp_path / "missing.urdf", "tip")
    with pytest.raises(RobotLoadError, match="URDF not found"):
        Robot.from_urdf(tmp_path, "tip")  # a folder


def test_valid_urdf_still_prints_nothing_and_loads(tmp_path, capfd):
    path = tmp_path / "robot.urdf"
    path.write_text(
        URDF_HEAD + "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<axis xyz='0 0 1'/>" + LIMITED + "</joint></robot>"
    )
    r = Robot.from_urdf(path, "b")
    assert r.nq == 1 and capfd.readouterr().err == ""


@pytest.mark.parametrize(
    "frame, match",
    [
        ("nope", r"end-effector frame 'nope' not found in the model; frames: .*end_effector"),
        ("", "ee_frame must be a frame name"),
        (None, "ee_frame must be a frame name"),
        (3, "ee_frame must be a frame name"),
    ],
)
def test_end_effector_frame_not_found(frame, match):
    with pytest.raises(RobotLoadError, match=match) as exc:
        Robot.from_urdf(PAPER_ARM_URDF, frame)
    one_line(exc)


def test_frame_positions_unknown_frame(robot):
    with pytest.raises(RobotLoadError, match="frame 'hand' not found"):
        robot.frame_positions(robot.q_ref, ["link2", "hand"])


@pytest.mark.parametrize("name", ["r2d2", "", "Paper-Arm", None, ["ur5"], 5])
def test_unknown_robot_name(name):
    with pytest.raises(RobotLoadError, match=r"unknown robot .*known robots: paper-arm, panda, ur5") as exc:
        load_robot(name)
    one_line(exc)


# --------------------------------------------------------------------------- swarm settings
@pytest.mark.parametrize("cls", [PSO, GaussianSwarm])
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_particles=1), "n_particles must be >= 2, got 1"),
        (dict(n_particles=0), "n_particles must be >= 2"),
        (dict(n_particles=-5), "n_particles must be >= 2"),
        (dict(n_particles=2.5), "n_particles must be an integer"),
        (dict(n_particles=True), "n_particles must be an integer"),
        (dict(n_particles=np.nan), "n_particles must be finite"),
        (dict(iterations=0), "iterations must be >= 1, got 0"),
        (dict(iterations=-1), "iterations must be >= 1"),
        (dict(iterations=1.5), "iterations must be an integer"),
        (dict(seed=-1), "seed -1 is not accepted"),
        (dict(seed="abc"), "seed 'abc' is not accepted"),
    ],
)
def test_swarm_bad_settings(cls, kwargs, match):
    with pytest.raises(LfdPsoError, match=match) as exc:
        cls(**kwargs)
    one_line(exc)


@pytest.mark.parametrize("cls", [PSO, GaussianSwarm])
def test_smallest_valid_swarm_runs(cls):
    res = cls(2, 1, seed=0).minimize(lambda X: (X**2).sum(axis=1), np.ones(3), 0.1)
    assert res.history.shape == (2,) and res.n_evaluations == 4


def test_reseeding_a_swarm_is_validated():
    opt = PSO(5, 2, seed=0)
    with pytest.raises(LfdPsoError, match="seed"):
        opt.seed = 1.5
    assert opt.seed == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(c1=-0.1), "c1 must be >= 0"),
        (dict(c2=-1), "c2 must be >= 0"),
        (dict(variant="inertia", inertia=-0.5), "inertia must be >= 0"),
        (dict(variant="inertia", inertia=(0.9, -0.4)), "inertia w_end must be >= 0"),
        (dict(v_max=-1.0), "v_max must be > 0"),
        (dict(v_max=0.0), "v_max must be > 0"),
        (dict(variant="adam"), "variant must be one of"),
        (dict(topology="star"), "topology must be one of"),
    ],
)
def test_pso_negative_coefficients(kwargs, match):
    with pytest.raises(LfdPsoError, match=match):
        PSO(**kwargs)


def test_swarm_bad_problem_before_evaluating():
    calls = []

    def fun(X):
        calls.append(len(X))
        return (X**2).sum(axis=1)

    opt = PSO(4, 2, seed=0)
    for args, match in [
        ((np.array([0.0, np.nan]), 0.1), "x0 contains NaN"),
        ((np.zeros(2), 0.0), "sigma must be > 0"),
        ((np.zeros(2), -1.0), "sigma must be > 0"),
        ((np.zeros(2), [0.1, 0.1, 0.1]), "sigma must be"),
        ((np.zeros((2, 2)), 0.1), "x0 must have shape"),
    ]:
        with pytest.raises(LfdPsoError, match=match):
            opt.minimize(fun, *args)
    assert calls == []


# ---------------------------------------------------------------------------- planner settings


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(init_sigma=0.0), "init_sigma must be > 0"),
        (dict(init_sigma=np.nan), "init_sigma must be finite"),
        (dict(v_max=-1.0), "v_max must be > 0"),
        (dict(v_max=0.0), "v_max must be > 0"),
    ],
)
def test_planner_bad_sigma_or_v_max(robot, mpg, kwargs, match):
    with pytest.raises(LfdPsoError, match=match) as exc:
        LfdPsoPlanner(robot, mpg, OBSTACLES, **kwargs)
    one_line(exc)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(particles=1), "n_particles must be >= 2"),
        (dict(particles=0, optimizer="gaussian"), "n_particles must be >= 2"),
        (dict(iterations=0), "iterations must be >= 1"),
        (dict(iterations=-3, optimizer="gaussian"), "iterations must be >= 1"),
        (dict(weights={"minmod": -1.0}), "weight 'minmod' must be >= 0.0, got -1.0"),
        (dict(weights={"obsavo": -1e-9}), "weight 'obsavo' must be >= 0"),
        (dict(weights={"minacc": np.nan}), "weight 'minacc' must be finite"),
        (dict(weights={"joint_limits": -np.inf}), "weight 'joint_limits' must be finite"),
        (dict(weights={"speed": 1.0}), "unknown weight 'speed'"),
        (dict(r_safe=-0.001), "r_safe must be >= 0"),
        (dict(length_unit=0.0), "length_unit must be > 0"),
        (dict(init_sigma=0.0), "init_sigma must be > 0"),
        (dict(v_max=-1.0), "v_max must be > 0"),
        (dict(n_basis=0), "n_basis must be > 0"),
        (dict(space="polar"), "space must be 'cartesian' or 'joint'"),
        (dict(penalty="soft"), "penalty must be 'graded' or 'binary'"),
        (dict(parameterization="spline"), "parameterization must be 'rbf' or 'raw'"),
        (dict(optimizer="adam"), "optimizer must be 'pso', 'gaussian' or a swarm object"),
        (dict(extra_terms=[lambda P, M: 0]), "extra_terms must be fitness.Term"),
    ],
)
def test_planner_bad_settings_before_building_the_scene(robot, mpg, monkeypatch, kwargs, match):
    monkeypatch.setattr(
        collision, "CollisionScene", lambda *a, **k: pytest.fail("scene built before the settings were checked")
    )
    with pytest.raises(LfdPsoError, match=match) as exc:
        LfdPsoPlanner(robot, mpg, OBSTACLES, **kwargs)
    one_line(exc)


def test_planner_zero_weight_is_allowed(robot, mpg):
    planner = LfdPsoPlanner(robot, mpg, OBSTACLES, weights={"minmod": 0.0}, particles=4, iterations=1)
    assert planner.plan(QUERY).report.fitness.terms_final["minmod"] == 0.0


def test_planner_bad_robot_or_generalizer(robot, mpg):
    with pytest.raises(LfdPsoError, match="robot must be a lfdpso_pin.Robot"):
        LfdPsoPlanner("paper-arm", mpg, OBSTACLES)
    with pytest.raises(LfdPsoError, match="generalizer must have predict"):
        LfdPsoPlanner(robot, object(), OBSTACLES)


@pytest.mark.parametrize("seed", [-1, 1.5, "x"])
def test_planner_bad_seed_before_optimizing(spies, seed):
    make, calls = spies
    with pytest.raises(LfdPsoError, match="seed"):
        make().plan(QUERY, seed=seed)
    assert calls()[2] == 0


# ----------------------------------------------------------------------- fitness and terms
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: MinModification(-1.0), "weight of term 'minmod' must be >= 0.0, got -1.0"),
        (lambda: MinAcceleration(np.nan), "weight of term 'minacc' must be finite"),
        (lambda: SphereObstacles([[0, 0, 0]], [0.1], weight=-1000.0), "weight of term 'obsavo'"),
        (lambda: paper_fitness([[0, 0, 0]], [0.1], weights={"obsavo": -1.0}), "weight of term 'obsavo'"),
        (lambda: paper_fitness([[0, 0, 0]], [0.1], weights={"speed": 1.0}), "unknown weight names"),
        (lambda: MinModification(length_unit=0.0), "length_unit must be > 0"),
        (lambda: MinAcceleration(dt=-1.0), "dt must be > 0"),
        (lambda: SphereObstacles([[0, 0, 0]], [0.1], r_safe=-1e-3), "r_safe must be >= 0"),
        (lambda: Fitness([]), "at least one term"),
        (lambda: Fitness([MinModification(), MinModification()]), "unique"),
        (lambda: RawModification(2, 3), "n_waypoints must be >= 3"),
        (lambda: RBFModification(10, 3, n_basis=9), "must not exceed the 8 interior waypoints"),
    ],
)
def test_fitness_bad_settings(make, match):
    with pytest.raises(LfdPsoError, match=match) as exc:
        make()
    one_line(exc)


def test_negative_weight_assignment_changes_nothing():
    f = paper_fitness([[0, 0, 0]], [0.1])
    with pytest.raises(LfdPsoError, match="'minacc'"):
        f.set_weights({"minmod": 1.0, "minacc": -1.0})
    assert f.weights == {"minmod": 10.0, "minacc": 10.0, "obsavo": 1000.0}
    with pytest.raises(LfdPsoError, match="'obsavo'"):
        f["obsavo"].weight = -5
    assert f["obsavo"].weight == 1000.0


def test_fitness_bad_trajectories_before_any_term():
    calls = []

    class Spy(Term):
        def value(self, P, P_mod):
            calls.append(P.shape)
            return np.zeros(P.shape[0])

    f = Fitness([Spy(1.0, "spy")])
    P = np.zeros((2, 5, 3))
    bad = P.copy()
    bad[1, 2, 0] = np.nan
    for args, match in [
        ((bad, P), r"P contains NaN or inf: P\[1, 2, 0\] = nan"),
        ((P, bad), "P_mod contains NaN"),
        ((P, P[:, :4]), "same shape"),
        ((P[0], P[0]), r"use P\[None\]"),
        (("abc", P), "P must be numeric"),
    ]:
        with pytest.raises(LfdPsoError, match=match):
            f(*args)
        with pytest.raises(LfdPsoError, match=match):
            f.breakdown(*args)
    assert calls == []
    f(P, P)
    assert calls == [P.shape]  # the spy does see valid input
    with pytest.raises(LfdPsoError, match="expects trajectories of dimension 3"):
        paper_fitness([[0, 0, 0]], [0.1])(P[..., :2], P[..., :2])


def test_modification_bad_parameters():
    mod = RBFModification(10, 3, n_basis=4)
    with pytest.raises(LfdPsoError, match="X contains NaN or inf"):
        mod.decode(np.full((2, 12), np.inf))
    with pytest.raises(LfdPsoError, match=r"X must have shape \(S, 12\)"):
        mod.decode(np.zeros((2, 11)))
    with pytest.raises(LfdPsoError, match="P_lfd has shape"):
        paper_fitness([[0, 0, 0]], [0.1]).objective(np.zeros((9, 3)), mod)


# ------------------------------------------------------------------------------- collision
def test_collision_bad_inputs(robot):
    scene = CollisionScene(robot, [Sphere([0.15, -0.01, -0.05], 0.04)])
    with pytest.raises(LfdPsoError, match="NaN or inf"):
        scene.check_path([[0.0, 0.0, 0.3], [np.nan, 0.0, 0.3]])
    with pytest.raises(LfdPsoError, match=r"Q must have shape \(any, 3\)"):
        scene.check_path(np.zeros((4, 2)))
    with pytest.raises(LfdPsoError, match="at least one waypoint"):
        scene.check_path(np.zeros((0, 3)))
    with pytest.raises(LfdPsoError, match="k must be >= 0"):
        scene.check_path(np.zeros((3, 3)), k=-1)
    with pytest.raises(LfdPsoError, match=r"last axis = the robot's nq"):
        scene.distances(np.zeros((5, 4)))
    with pytest.raises(LfdPsoError, match="k must be an integer"):
        interpolate_path(np.zeros((3, 3)), 1.5)
    with pytest.raises(LfdPsoError, match="r_safe must be >= 0"):
        CollisionScene(robot, [], r_safe=-1.0)


def test_collision_scene_needs_geometry(robot):
    bare = Robot(robot.model, None, None, ee_frame="end_effector", q_ref=robot.q_ref)
    with pytest.raises(LfdPsoError, match="has no collision model"):
        CollisionScene(bare, [Sphere([0.1, 0, 0], 0.01)])
