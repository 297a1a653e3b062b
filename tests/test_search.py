"""The global search (lfdpso_pin.search): where no local move around the LfD is clear.

The hard scene: the Panda swings its first joint by 1.4 rad at the ready pose, and a wall 70 cm
high and 60 cm long stands radially in the way at 0.7 rad. The LfD crosses it 7 cm deep; the
hybrid (swarm around the LfD, polish) is pushed along the wall's faces and stays in contact. The
way out is global: lift the arm over the wall.

The goal is the middle swing's goal configuration (a :class:`ConfigurationGoal`), not its end-effector
position: a position leaves the goal IK a 4-D set of solutions for the 7-joint arm, and the solution it
picks decides the scene (one at joint 1 = 0.28 rad, nearer the start, let the hybrid alone clear the
wall, and these tests lost their premise). The ``swing`` fixture asserts the premise itself, by
independent checks: the LfD runs between SEARCH_FIRST_DEPTH and 10 cm into the wall, and the hybrid alone
ends in contact. That the position goal's IK lands on the same configuration is a test of the goal IK's
choice (``tests/test_ik_solvers.py``).
"""

import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
import pytest

import lfdpso_pin.search as search
from lfdpso_pin import (
    MPG,
    Box,
    ConfigurationGoal,
    Demonstrations,
    LfdPsoError,
    LfdPsoPlanner,
    load_robot,
    min_jerk,
)
from lfdpso_pin.search import retargeted_demonstrations

ANGLE, HEIGHT = 0.7, 0.7


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _wall():
    R = np.array([[np.cos(ANGLE), -np.sin(ANGLE), 0], [np.sin(ANGLE), np.cos(ANGLE), 0], [0, 0, 1]])
    c = 0.55 * np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0]) + [0.0, 0.0, HEIGHT / 2]
    return Box.from_size(c, (0.6, 0.02, HEIGHT), rotation=R)


def _independent_model(robot, wall):
    gm = pin.GeometryModel()
    for go in robot.collision_model.geometryObjects:
        gm.addGeometryObject(go.copy())
    n_links = len(gm.geometryObjects)
    shape, placement = coal.Box(*wall.size), pin.SE3(np.array(wall.rotation), np.array(wall.center))
    gm.addGeometryObject(pin.GeometryObject("wall", 0, 0, placement, shape))
    for i in range(n_links):
        gm.addCollisionPair(pin.CollisionPair(i, n_links))
    return gm, gm.createData(), robot.model.createData()


def _independent_depth(robot, wall, Q) -> float:
    """The deepest penetration (m) of the waypoints into the wall: Coal's signed distances, computed by
    Pinocchio on a GeometryModel built here."""
    gm, gd, data = _independent_model(robot, wall)
    d = []
    for q in Q:
        pin.computeDistances(robot.model, data, gm, gd, q)
        d.append(min(r.min_distance for r in gd.distanceResults))
    return -min(d)


def _independent_contacts(robot, wall, Q, substeps=30) -> int:
    """Configurations in contact at the waypoints and ``substeps`` per segment: Pinocchio's
    computeCollisions on a GeometryModel built here (the robot's links and a coal.Box)."""
    gm, gd, data = _independent_model(robot, wall)
    s = np.linspace(0, 1, substeps + 1)[:-1]
    dense = np.vstack([(Q[:-1, None] + s[None, :, None] * (Q[1:] - Q[:-1])[:, None]).reshape(-1, Q.shape[1]), Q[-1:]])
    return sum(bool(pin.computeCollisions(robot.model, data, gm, gd, q, False)) for q in dense)


@dataclass(frozen=True)
class Swing:
    """The wall scene's request: the MPG, the goal, the demonstrations' angles (3, 30, 7), the hybrid's plan."""

    mpg: MPG
    query: ConfigurationGoal
    Q: np.ndarray
    hybrid: object  # the hybrid alone's plan (search=False, seed 0): in contact, the premise


@pytest.fixture(scope="module")
def swing(panda):
    """An MPG on three min-jerk swings of joint 1 (1.3, 1.4, 1.5 rad), the middle one's goal configuration,
    and the premise of this file checked here: the LfD runs into the wall beyond SEARCH_FIRST_DEPTH, and the
    hybrid alone does not clear it (independent Pinocchio + Coal checks)."""
    from lfdpso_pin.planner import SEARCH_FIRST_DEPTH

    t = np.linspace(0.0, 2.0, 30)
    goals = []
    for j1 in (1.3, 1.4, 1.5):
        g = panda.q_ref.copy()
        g[0] = j1
        goals.append(g)
    Q, QD, QDD = zip(*(min_jerk(panda.q_ref, g, t) for g in goals))
    queries = panda.fk_batch(np.array(goals))
    mpg = MPG().fit(queries, Demonstrations(queries, t, np.array(Q), np.array(QD), np.array(QDD)))
    goal, wall = ConfigurationGoal(goals[1]), _wall()
    local = LfdPsoPlanner(panda, mpg, [wall], space="joint", search=False)
    q_lfd = local.problem(goal).q_lfd
    assert q_lfd[-1][0] == pytest.approx(1.4, abs=1e-12)  # the swing of 1.4 rad, whatever the goal IK
    assert SEARCH_FIRST_DEPTH < _independent_depth(panda, wall, q_lfd) < 0.1, "the LfD no longer crosses the wall"
    hybrid = local.plan(goal, seed=0)
    assert not hybrid.collision_free and hybrid.report.search is None
    assert _independent_contacts(panda, wall, hybrid.q) > 0, "the hybrid alone clears the wall: no premise"
    return Swing(mpg, goal, np.array(Q), hybrid)


@pytest.mark.parametrize("first_depth", [None, 1.0])
def test_the_hybrid_alone_fails_and_the_search_clears_the_wall(panda, swing, monkeypatch, first_depth):
    """The LfD runs ~7 cm deep into the wall: beyond SEARCH_FIRST_DEPTH (5 cm) the sampling seed runs
    before the hybrid (with OMPL); with the threshold raised to 1 m, the hybrid first, the search after it."""
    from lfdpso_pin import planner as planner_module

    if first_depth is not None:
        monkeypatch.setattr(planner_module, "SEARCH_FIRST_DEPTH", first_depth)
    mpg, query = swing.mpg, swing.query
    wall = _wall()
    assert not swing.hybrid.collision_free  # the hybrid alone: in contact (the fixture checks it independently)
    plan = LfdPsoPlanner(panda, mpg, [wall], space="joint", time_limit=60).plan(query, seed=0)
    assert plan.collision_free
    assert _independent_contacts(panda, wall, plan.q) == 0
    rep = plan.report
    assert rep.result_stage in search.SEARCH_STAGES
    assert rep.search.stage == rep.result_stage
    assert rep.result_seed == rep.search.seed and rep.result_seed != "lfd"
    depth = _independent_depth(panda, wall, panda.angles(plan.q_lfd))
    assert 0.05 < depth < 0.1
    assert rep.search.lfd_depth_m == pytest.approx(depth, abs=1e-6)
    names = [s.stage for s in rep.stages]
    try:
        import ompl  # noqa: F401
    except ImportError:
        first_depth = 1.0  # no sampling seed: the hybrid runs first anyway
    if first_depth is None:  # far from feasible: the sampling seed alone, no hybrid
        assert rep.search.first and names == ["lfd", "sampling-seed"]
    else:  # the stages before the search are recorded as before, the search's after them
        assert names[:3] == ["lfd", "swarm", "polish"] and names[3] in search.SEARCH_STAGES


def test_when_the_first_sampling_seed_finds_nothing_the_hybrid_then_the_other_stages_run(panda, swing, monkeypatch):
    pytest.importorskip("ompl")
    mpg, query = swing.mpg, swing.query
    calls = []

    def no_path(sp, *a, **k):
        calls.append(1)
        return None, 0.01, dict(checks=0, time_cap=False)

    monkeypatch.setattr(search, "_rrt_connect", no_path)
    wall = _wall()
    plan = LfdPsoPlanner(panda, mpg, [wall], space="joint", time_limit=60).plan(query, seed=0)
    names = [s.stage for s in plan.report.stages]
    assert names[:4] == ["lfd", "sampling-seed", "swarm", "polish"]
    assert "sampling-seed" not in names[4:] and names[4] == "via-point"
    assert [s.stage for s in plan.report.search.stages] == names[1:2] + names[4:]
    assert plan.report.search.first is True
    assert plan.collision_free == (_independent_contacts(panda, wall, plan.q) == 0)
    # Endpoints fixed: start and goal configuration of the LfD.
    np.testing.assert_array_equal(plan.q[[0, -1]], plan.q_lfd[[0, -1]])


def test_same_seed_same_search_plan(panda, swing):
    mpg, query = swing.mpg, swing.query
    planner = LfdPsoPlanner(panda, mpg, [_wall()], space="joint", time_limit=60)
    a, b = planner.plan(query, seed=3), planner.plan(query, seed=3)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.report.result_seed == b.report.result_seed


def test_easy_scenes_never_enter_the_search(panda, swing, monkeypatch):
    mpg, query = swing.mpg, swing.query

    def boom(*a, **k):  # pragma: no cover - must not be reached
        raise AssertionError("the search ran on an easy scene")

    monkeypatch.setattr("lfdpso_pin.planning.stages.global_search", boom)  # the planner's global search stage
    far = Box.from_size([-0.6, -0.6, 0.2], (0.1, 0.1, 0.1))  # behind the robot, far from the swing
    plan = LfdPsoPlanner(panda, mpg, [far], space="joint").plan(query, seed=0)
    assert plan.collision_free and plan.report.result_stage == "lfd" and plan.report.result_seed == "lfd"


def test_a_spent_time_limit_stops_the_search_and_says_so(panda, swing):
    mpg, query = swing.mpg, swing.query
    plan = LfdPsoPlanner(panda, mpg, [_wall()], space="joint", time_limit=1e-6).plan(query, seed=0)
    assert not plan.collision_free  # no silent success: the hybrid's plan, reported as in contact
    assert plan.report.search.timed_out and plan.report.search.seed is None
    assert plan.report.result_seed == "lfd"


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_time_limit_is_checked(panda, swing, bad):
    with pytest.raises(LfdPsoError, match="time_limit"):
        LfdPsoPlanner(panda, swing.mpg, [_wall()], space="joint", time_limit=bad)


def test_retargeted_demonstrations_start_and_end_exactly(panda, swing):
    mpg, Q_demo = swing.mpg, swing.Q
    q0 = panda.q_ref + 0.05
    goal = Q_demo[2, -1] + 0.1
    idx, Q = retargeted_demonstrations(mpg, q0, goal, 30, k=2)
    # Nearest goal configuration first: demo 2 (its goal is 0.1 rad per joint away), then demo 1.
    assert idx.tolist() == [2, 1]
    np.testing.assert_array_equal(Q[:, 0], np.broadcast_to(q0, (2, 7)))
    np.testing.assert_array_equal(Q[:, -1], np.broadcast_to(goal, (2, 7)))
    # Re-targeted to its own start and goal, a demonstration is its own DMP rollout: the
    # demonstration within the DMP's fit error (plus the end correction, bounded by that error).
    _, Q_own = retargeted_demonstrations(mpg, Q_demo[1, 0], Q_demo[1, -1], 30, k=3)
    err = np.abs(Q_own[0] - Q_demo[1]).max()
    assert err <= 2 * mpg.fit_error_[1] + 1e-9


def test_sampling_seed_alone_clears_the_wall(panda, swing, monkeypatch):
    pytest.importorskip("ompl")
    mpg, query = swing.mpg, swing.query
    monkeypatch.setattr(search, "SEARCH_STAGES", ("sampling-seed",))
    wall = _wall()
    plan = LfdPsoPlanner(panda, mpg, [wall], space="joint", time_limit=60).plan(query, seed=0)
    assert plan.collision_free and plan.report.result_stage == "sampling-seed"
    assert plan.report.result_seed == "rrt-connect"
    assert _independent_contacts(panda, wall, plan.q) == 0


def test_without_ompl_the_sampling_seed_is_skipped_with_a_reason(panda, swing, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ompl(name, *a, **k):
        if name == "ompl" or name.startswith("ompl."):
            raise ImportError("no ompl")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ompl)
    monkeypatch.setattr(search, "SEARCH_STAGES", ("sampling-seed",))
    mpg, query = swing.mpg, swing.query
    plan = LfdPsoPlanner(panda, mpg, [_wall()], space="joint", time_limit=60).plan(query, seed=0)
    assert not plan.collision_free
    (rec,) = plan.report.search.stages
    assert "OMPL" in rec.skipped and "lfdpso_pin[ompl]" in rec.skipped


def test_time_limit_reaches_the_planner_from_the_cli_and_a_batch_line():
    from lfdpso_pin.app.settings import PlanSettings
    from lfdpso_pin.cli import build_parser

    base = ["plan", "--query", "0.12", "-0.04", "0.04", "--obstacle", "0.2", "0", "0", "0.01"]
    assert PlanSettings.from_args(build_parser().parse_args(base)).time_limit == 10.0  # the planner's default
    args = build_parser().parse_args([*base, "--time-limit", "2.5"])
    line = PlanSettings.from_dict({"query": [0.12, -0.04, 0.04], "obstacles": [[0.2, 0, 0, 0.01]], "time_limit": 2.5})
    assert PlanSettings.from_args(args) == line and line.group("planner")["time_limit"] == 2.5


def test_state_checker_agrees_with_an_independent_pinocchio_check(panda):
    """``CollisionScene.state_checker(m)``: valid exactly when no moving link comes within ``m`` of the
    wall, judged on the robot's own collision model (an independent GeometryModel, Coal's margin)."""
    from lfdpso_pin.collision import CollisionScene

    wall = _wall()
    margin = 0.01
    valid = CollisionScene(panda, [wall]).state_checker(margin)
    gm = pin.GeometryModel()
    for go in panda.collision_model.geometryObjects:
        gm.addGeometryObject(go.copy())
    geom, placement = wall.to_coal()
    wid = gm.addGeometryObject(pin.GeometryObject("wall", 0, 0, placement, geom))
    for gid, go in enumerate(panda.collision_model.geometryObjects):
        if not go.disableCollision and go.parentJoint != 0:
            gm.addCollisionPair(pin.CollisionPair(gid, wid))
    gd = gm.createData()
    for req in gd.collisionRequests:
        req.security_margin = margin
    data = panda.model.createData()
    rng = np.random.default_rng(0)
    # Around the swing through the wall: both verdicts occur often.
    Q = panda.q_ref + rng.uniform(-1.0, 1.0, size=(300, 7)) * [1.2, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6]
    Q[:, 0] += ANGLE
    Q = np.clip(Q, panda.lower, panda.upper)
    got = np.array([valid(q) for q in Q])
    ref = np.array([not pin.computeCollisions(panda.model, data, gm, gd, q, False) for q in Q])
    assert 0.1 < got.mean() < 0.9  # the sample tests both verdicts
    np.testing.assert_array_equal(got, ref)


def _toy_problem(clear_below: float, polished: float):
    """A one-joint SearchProblem whose plan is 'clear' when its largest modification is below
    ``clear_below``; the polish moves the modification to ``polished`` everywhere inside."""
    P_lfd = np.zeros((5, 1))

    def polish(P_mod):
        P = np.full_like(P_mod, polished)
        P[[0, -1]] = 0.0
        return P, 3

    return search.SearchProblem(
        P_lfd=P_lfd,
        objective=lambda P, P_mod: np.abs(P_mod).sum(axis=(1, 2)),
        polish=polish,
        finish=lambda P_mod, fun, n: dict(P_mod=P_mod, fun=fun),
        clear=lambda plan: bool(np.abs(plan["P_mod"]).max() < clear_below),
        in_collision=lambda Q: np.zeros(len(Q), dtype=bool),
        lower=np.array([-10.0]),
        upper=np.array([10.0]),
        step=0.01,
        modification=None,
    )


@pytest.mark.parametrize(("clear_below", "fraction"), [(5.0, 1.0), (1.6, 0.5), (1.1, 0.0), (0.5, None)])
def test_a_polish_into_contact_falls_back_to_part_of_its_move(clear_below, fraction):
    # The seed's modification is 1 inside; the polish moves it to 2 (0.5 of that move: 1.5).
    sp = _toy_problem(clear_below, polished=2.0)
    seed = np.array([[0.0], [1.0], [1.0], [1.0], [0.0]])
    record, best = dict(n_evaluations=0, candidates=[]), []
    search._try(sp, seed, "toy", record, best)
    (cand,) = record["candidates"]
    if fraction is None:  # nothing clear: reported so, nothing kept
        assert not cand["clear"] and not best
        return
    assert cand["clear"] and cand["polish_fraction"] == fraction
    np.testing.assert_allclose(best[0][0]["P_mod"], seed + fraction * (np.array([[0], [2], [2], [2], [0]]) - seed))


def test_the_sampling_seed_keeps_its_margin_at_its_vertices(panda, swing, monkeypatch):
    """RRT-Connect's vertices keep every link SAMPLING_MARGIN beyond R_safe from the wall (Coal
    distances on the scene), and the plan reports the stage, seed and motion step."""
    pytest.importorskip("ompl")
    from lfdpso_pin.planner import SAMPLING_MARGIN

    mpg, query = swing.mpg, swing.query
    wall = _wall()
    seen = []
    real = search._rrt_connect

    def spy(sp, *a, **k):
        V, step, info = real(sp, *a, **k)
        seen.append(V)
        return V, step, info

    monkeypatch.setattr(search, "SEARCH_STAGES", ("sampling-seed",))
    monkeypatch.setattr(search, "_rrt_connect", spy)
    planner = LfdPsoPlanner(panda, mpg, [wall], space="joint", time_limit=60)
    plan = planner.plan(query, seed=0)
    assert plan.collision_free and plan.report.result_stage == "sampling-seed"
    V = seen[0]
    assert V is not None and len(V) >= 2
    d = planner.scene.distances(V[1:-1]).min() if len(V) > 2 else np.inf
    assert d >= planner.r_safe + SAMPLING_MARGIN - 1e-9
    (rec,) = plan.report.search.stages
    assert rec.motion_step_rad > 0 and rec.candidates[-1]["polish_fraction"] in (1.0, *search.POLISH_FRACTIONS)


def test_a_hybrid_that_used_the_time_limit_up_still_gets_the_search_reserve(panda, swing, monkeypatch):
    """time_limit 0.05 s: the hybrid alone takes longer, yet the search's first stage starts (its
    reserve), and the plan says whether it is clear, truthfully (independent check). The hybrid runs
    first here (SEARCH_FIRST_DEPTH raised above the LfD's 7 cm)."""
    from lfdpso_pin import planner as planner_module
    from lfdpso_pin.planner import SEARCH_RESERVE

    monkeypatch.setattr(planner_module, "SEARCH_FIRST_DEPTH", 1.0)

    assert 0.0 < SEARCH_RESERVE < 1.0
    mpg, query = swing.mpg, swing.query
    wall = _wall()
    plan = LfdPsoPlanner(panda, mpg, [wall], space="joint", time_limit=0.05).plan(query, seed=0)
    hybrid_s = sum(s.time_s for s in plan.report.stages if s.stage in ("lfd", "swarm", "polish"))
    assert hybrid_s > 0.05
    stages = plan.report.search.stages
    assert stages and stages[0].stage == search.SEARCH_STAGES[0]
    assert plan.collision_free == (_independent_contacts(panda, wall, plan.q) == 0)


def test_where_the_margin_closes_the_way_the_sampling_seed_plans_at_r_safe():
    """A margin test that rejects everything (the way closed) and one at R_safe that accepts
    everything: no path with the margin, its finer step is skipped, the R_safe try gives the plan."""
    pytest.importorskip("ompl")
    sp = _toy_problem(clear_below=0.5, polished=0.0)
    sp.P_lfd = np.linspace(0.0, 1.0, 5)[:, None]
    sp.lower, sp.upper = np.array([-1.0]), np.array([2.0])
    sp.state_valid = lambda q: False
    sp.state_valid_tight = lambda q: True
    record, best = dict(n_evaluations=0, candidates=[]), []
    search._stage_sampling(sp, 1, search._Clock(time.perf_counter() + 60.0), record, best)
    assert [(c["seed"], c["clear"]) for c in record["candidates"]] == [
        ("rrt-connect", False),
        ("rrt-connect tight", True),
    ]
    assert best and best[0][2] == "rrt-connect tight"


def test_the_rounded_sampling_path_keeps_its_ends_and_loses_its_kink():
    """An L-shaped path (two 1 rad legs): the rounded samples start and end exactly on it, stay
    within 2 % of its length of the polyline (distance to the two legs, analytic), and have less
    than half the squared jerk (third differences) of the path resampled as it is."""
    V = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    Q, R = search._resample(V, 50), search._rounded(V, 50)
    np.testing.assert_allclose(R[[0, -1]], V[[0, -1]], atol=1e-12)
    x, y = R[:, 0], R[:, 1]
    leg1 = np.hypot(np.clip(x, 0, 1) - x, y)  # distance to the segment y = 0, 0 <= x <= 1
    leg2 = np.hypot(x - 1.0, np.clip(y, 0, 1) - y)
    assert np.minimum(leg1, leg2).max() <= 0.02 * 2.0
    jerk = lambda P: float((np.diff(P, 3, axis=0) ** 2).sum())  # noqa: E731
    assert jerk(R) < 0.5 * jerk(Q)


def _toy_plane(valid):
    """A 2-joint SearchProblem from (0, 0) to (1, 1) in [-1, 2]^2 with the validity test ``valid``."""
    sp = _toy_problem(clear_below=1.0, polished=0.0)
    sp.P_lfd = np.linspace([0.0, 0.0], [1.0, 1.0], 5)
    sp.lower, sp.upper = np.array([-1.0, -1.0]), np.array([2.0, 2.0])
    sp.state_valid = valid
    return sp


def _outside_the_block(q) -> bool:
    return not (0.2 < q[0] < 0.8 and -0.5 < q[1] < 1.5)  # a block across the straight line


def test_rrt_connect_is_bounded_by_its_checks_so_a_slow_machine_gives_the_same_path():
    pytest.importorskip("ompl")

    def slow(q):
        time.sleep(2e-4)  # a loaded machine: every test 0.2 ms slower
        return _outside_the_block(q)

    V, _, info = search._rrt_connect(_toy_plane(_outside_the_block), 60.0, 7, 0.01)
    V_slow, _, info_slow = search._rrt_connect(_toy_plane(slow), 60.0, 7, 0.01)
    assert V is not None and not info["time_cap"] and not info_slow["time_cap"]
    np.testing.assert_array_equal(V, V_slow)
    assert info["checks"] == info_slow["checks"] < search.RRT_CHECKS
    # The path goes around the block: its vertices are valid, and no point between them (checked
    # every 0.01) enters the block shrunk by that step.
    assert all(_outside_the_block(q) for q in V)
    dense = np.vstack([np.linspace(a, b, 200) for a, b in zip(V[:-1], V[1:])])
    assert not any(0.21 < x < 0.79 and -0.49 < y < 1.49 for x, y in dense)


def test_rrt_connect_stops_at_its_budget_or_at_the_time_cap():
    pytest.importorskip("ompl")
    # Start (0, 0) and goal (1, 1) valid, in two squares 0.2 apart: no path.
    closed = _toy_plane(lambda q: bool((q[0] < 0.4 and q[1] < 0.4) or (q[0] > 0.6 and q[1] > 0.6)))
    V, _, info = search._rrt_connect(closed, 60.0, 1, 0.01, checks=500)
    assert V is None and not info["time_cap"] and 500 <= info["checks"] < 500 + 200
    t0 = time.perf_counter()
    V, _, info = search._rrt_connect(closed, 0.2, 1, 0.01, checks=10**9)
    assert V is None and info["time_cap"] and time.perf_counter() - t0 < 5.0
