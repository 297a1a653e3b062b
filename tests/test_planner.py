"""The planner end to end, checked against independent computations (numpy geometry, Coal by hand)."""

import numpy as np
import pytest

from lfdpso_pin import Box, LfdPsoPlanner
from lfdpso_pin.errors import InfeasibleError, LfdPsoError
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY
from lfdpso_pin.swarm import PSO

R_SAFE = 0.001


@pytest.fixture(scope="module")
def paper_plan(arm, mpg):
    return LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES).plan(PAPER_QUERY, seed=0)


def ee_clearance(points, obstacles=PAPER_OBSTACLES):
    """Distance of points (..., 3) to each sphere surface (..., O), by plain numpy."""
    return np.linalg.norm(points[..., None, :] - obstacles[:, :3], axis=-1) - obstacles[:, 3]


def test_paper_scenario_targets(arm, paper_plan):
    plan = paper_plan
    # Fig. 4: the LfD trajectory collides (interior waypoints within R + R_safe)
    assert (ee_clearance(plan.ee_lfd[1:-1]) < R_SAFE).any(axis=1).sum() >= 3
    # the adapted end-effector path: no waypoint within R + R_safe, clear at 10 sub-steps
    assert not (ee_clearance(plan.ee) < R_SAFE).any()
    s = np.linspace(0, 1, 11)
    fine = plan.ee[:-1, None] + s[None, :, None] * (plan.ee[1:] - plan.ee[:-1])[:, None]
    assert ee_clearance(fine).min() > 0
    # ee is the true FK of the executed joint trajectory
    np.testing.assert_allclose(arm.fk_batch(plan.q), plan.ee, atol=1e-12)
    # the goal is unchanged, and the fitness falls at least 20x (the paper: 26.5x)
    np.testing.assert_array_equal(plan.q[-1], plan.q_lfd[-1])
    assert np.linalg.norm(plan.ee[-1] - PAPER_QUERY) < 1e-3
    assert plan.fitness[0] / plan.fitness[-1] >= 20
    # the paper's own measure (eq. 14, binary) on the executed end-effector path
    assert plan.report.fitness.paper_initial / plan.report.fitness.paper_final >= 20


def test_fitness_initial_matches_hand_computation(paper_plan):
    """eq. (14) on the LfD trajectory, cm, dt = 1: 10 sum|acc| + 1000 x (waypoint, obstacle) pairs inside;
    the graded default adds 1000 x the penetration depth."""
    P = paper_plan.ee_lfd / 0.01
    acc = np.abs(P[2:] - 2 * P[1:-1] + P[:-2]).sum()
    clear = ee_clearance(paper_plan.ee_lfd[1:-1])
    count = (clear < R_SAFE).sum()
    depth = np.maximum(0, R_SAFE - clear).sum() / 0.01
    np.testing.assert_allclose(paper_plan.report.fitness.paper_initial, 10 * acc + 1000 * count, rtol=1e-9)
    np.testing.assert_allclose(paper_plan.report.fitness.initial, 10 * acc + 1000 * count + 1000 * depth, rtol=1e-9)


def test_binary_penalty_counts_waypoints(arm, mpg):
    plan = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, penalty="binary", particles=10, iterations=2).plan(PAPER_QUERY)
    P = plan.ee_lfd / 0.01
    count = (ee_clearance(plan.ee_lfd[1:-1]) < R_SAFE).sum()
    expected = 10 * np.abs(P[2:] - 2 * P[1:-1] + P[:-2]).sum() + 1000 * count
    np.testing.assert_allclose(plan.report.fitness.initial, expected, rtol=1e-9)


def test_history_and_endpoints(arm, mpg, paper_plan):
    h = paper_plan.fitness
    # the hybrid's history: the swarm's best after init and each of its 10 iterations, then the polish
    assert h.shape in ((11,), (12,)) and np.all(np.diff(h) <= 0)
    assert h[-1] == paper_plan.report.fitness.final
    np.testing.assert_array_equal(paper_plan.ee[0], paper_plan.ee_lfd[0])
    np.testing.assert_array_equal(paper_plan.q[0], paper_plan.q_lfd[0])
    t, q = mpg.predict(PAPER_QUERY)
    np.testing.assert_array_equal(paper_plan.t, t)
    # The LfD is the prediction rolled out to the IK-refined goal: it starts at the home exactly,
    # ends on the query, and differs from the prediction by no more than the change of its end.
    np.testing.assert_array_equal(paper_plan.q_lfd[0], arm.q_ref)
    assert np.linalg.norm(arm.fk(paper_plan.q_lfd[-1]) - PAPER_QUERY) <= 1e-6
    change = np.abs(paper_plan.q_lfd[-1] - q[-1])
    assert np.abs(paper_plan.q_lfd - q).max() <= 1.5 * change.max() + 1e-12


def test_same_seed_same_plan(arm, mpg):
    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, particles=20, iterations=20)
    a, b, c = planner.plan(PAPER_QUERY, seed=5), planner.plan(PAPER_QUERY, seed=5), planner.plan(PAPER_QUERY, seed=6)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.fitness, b.fitness)
    assert not np.array_equal(a.q, c.q)


def test_joint_space_is_whole_arm_collision_free(arm, mpg, coal_clearance):
    plan = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint", particles=60, iterations=120).plan(PAPER_QUERY)
    assert plan.report.arm.colliding_waypoints_lfd > 0
    np.testing.assert_array_equal(plan.q[[0, -1]], plan.q_lfd[[0, -1]])
    assert np.all(plan.q >= arm.lower) and np.all(plan.q <= arm.upper)
    # brute force, independent of the library: Coal distances of every link to every sphere,
    # at every waypoint and at 30 sub-steps between waypoints
    assert coal_clearance(arm, plan.q, PAPER_OBSTACLES, 30) > 0
    assert plan.collision_free


def test_infeasible_start_or_goal_raises_before_optimizing(arm, mpg):
    class Spy(PSO):
        def minimize(self, *a, **k):  # pragma: no cover - must not be reached
            raise AssertionError("optimizer ran")

    start = arm.fk(arm.q_ref)
    for centre in (start, PAPER_QUERY):
        planner = LfdPsoPlanner(arm, mpg, [[*centre, 0.01]], optimizer=Spy(10, 2))
        with pytest.raises(InfeasibleError, match="infeasible"):
            planner.plan(PAPER_QUERY)


def test_bad_settings(arm, mpg):
    with pytest.raises(LfdPsoError, match="space"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="task")
    with pytest.raises(LfdPsoError, match="weight"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, weights={"minmod": -1})
    with pytest.raises(LfdPsoError, match="unknown weight"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, weights={"speed": 1})
    with pytest.raises(LfdPsoError, match="n_particles"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, particles=1)
    with pytest.raises(LfdPsoError, match="radius"):
        LfdPsoPlanner(arm, mpg, [[0.1, 0.0, 0.0, 0.0]])


def test_obstacles_are_read_only_and_with_obstacles_replans_against_the_new_scene(arm, mpg):
    """Issue #23.1: ``planner.obstacles = moved`` once left the old scene in use (a plan inside the moved
    sphere was called collision-free). Assignment is refused; ``with_obstacles`` checks the new ones."""
    planner = LfdPsoPlanner(arm, mpg, [], space="joint", particles=10, iterations=5)
    t, q = mpg.predict(PAPER_QUERY)
    ee = arm.fk_batch(q)
    moved = np.array([[*ee[len(ee) // 2], 0.02]])  # on the LfD path
    with pytest.raises(AttributeError, match="with_obstacles"):
        planner.obstacles = moved
    with pytest.raises(AttributeError, match="with_obstacles"):
        planner.scene = None
    assert planner.obstacles == () and planner.scene is None
    assert planner.plan(PAPER_QUERY).collision_free  # no obstacles: the LfD
    new = planner.with_obstacles(moved)
    assert new.generalizer is planner.generalizer and new.optimizer is planner.optimizer
    assert planner.obstacles == () and len(new.obstacles) == 1
    plan = new.plan(PAPER_QUERY)
    # The verdict is the new scene's: the LfD runs through the sphere (the end effector is at its centre).
    assert plan.report.arm.colliding_waypoints_lfd > 0
    # Independent check of the result: the end effector's distance to the sphere centre, at every waypoint.
    d_ee = np.linalg.norm(plan.ee - moved[0, :3], axis=1).min() - moved[0, 3]
    assert plan.collision_free == (plan.report.arm.min_distance_m >= 0)
    assert not plan.collision_free or d_ee > 0
    with pytest.raises(LfdPsoError, match="Cartesian space"):
        LfdPsoPlanner(arm, mpg, []).with_obstacles([Box([0, 0, 0], [0.01, 0.01, 0.01])])


def test_planner_settings_are_read_only(arm, mpg):
    """Issue #23: ``planner.r_safe = 0.05`` was accepted while the scene kept checking R_safe = 1 mm (a plan within
    the new margin was called clear); weights and swarm sizes bypassed their validation. Every setting the
    constructor takes is now read-only; a new planner (or with_obstacles) is the way to change one."""
    import inspect

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES[:1], space="joint", particles=10, iterations=5)
    params = set(inspect.signature(LfdPsoPlanner).parameters) - {"obstacles", "particles", "iterations"}
    for name in sorted(params | {"optimizer"}):
        before = getattr(planner, name)
        with pytest.raises(AttributeError, match=f"planner's {name} is read-only"):
            setattr(planner, name, before)
        assert getattr(planner, name) is before
    with pytest.raises(TypeError):
        planner.weights["obsavo"] = 0.0  # a read-only mapping
    assert planner.weights["obsavo"] == 1000.0 and isinstance(planner.extra_terms, tuple)
    assert planner.scene.r_safe == planner.r_safe == R_SAFE
    # The copy made by with_obstacles is read-only too, and shares the settings.
    new = planner.with_obstacles(PAPER_OBSTACLES)
    with pytest.raises(AttributeError, match="read-only"):
        new.r_safe = 0.05
    assert new.weights == planner.weights and new.scene.r_safe == R_SAFE


def test_scene_and_polish_settings_are_read_only_all_the_way_down(arm, mpg):
    """Issue #34.5: ``planner.scene.r_safe = 0.05`` was accepted; check_path's sub-steps then followed the new
    value (4 instead of 206) while the broad phase kept the old margin, and a path through a 1 cm wall was
    reported collision-free. ``polish_space`` and ``polish_options`` could be assigned too."""
    import pinocchio as pin

    wall = Box([0.0, 0.0088, 0.175], [0.005, 0.03, 0.01])  # 1 cm thick, across the arc of the arm's tip
    Q = np.array([[-0.5, -0.4, 0.75], [0.62, -0.4, 0.75]])  # joint 1 swings the tip through the wall
    planner = LfdPsoPlanner(arm, mpg, [wall], space="joint")
    scene = planner.scene
    # Independent reference: Coal on a fresh GeometryData, every 1/400 of the segment: both ends are clear
    # by 7 cm, the middle is in contact.
    gd, data = scene.geom_model.createData(), arm.model.createData()
    dense = Q[0] + np.linspace(0.0, 1.0, 401)[:, None] * (Q[1] - Q[0])
    d = []
    for q in dense:
        pin.computeDistances(arm.model, data, scene.geom_model, gd, q)
        d.append(min(r.min_distance for r in gd.distanceResults))
    assert d[0] > 0.07 and d[-1] > 0.07 and min(d) < -0.004
    for name, value in (("r_safe", 0.05), ("margin", 0.05), ("nthreads", 2), ("obstacles", ()), ("broad_phase", None)):
        with pytest.raises(AttributeError, match=f"CollisionScene's {name} is read-only"):
            setattr(scene, name, value)
    with pytest.raises(AttributeError):
        scene.path_checker.r_safe = 0.05  # the scene's parts hold it read-only too
    with pytest.raises(AttributeError):
        scene.broad_phase.margin = 0.05
    with pytest.raises(ValueError, match="read-only"):
        scene.reach[0] = 0.0  # the sub-step bounds derive from it
    assert scene.r_safe == scene.path_checker.r_safe == planner.r_safe == R_SAFE
    report = scene.check_path(Q)
    assert not report["collision_free"] and report["k"] > 200 and report["min_distance"] < -0.004
    assert not scene.path_clear(Q)
    # Another r_safe is another scene, consistent throughout; the planner's is unchanged.
    wide = scene.with_settings(r_safe=0.03)
    assert wide.r_safe == wide.path_checker.r_safe == 0.03 and wide.broad_phase.margin == wide.margin > 0.03
    assert not wide.check_path(Q)["collision_free"] and wide.check_path(Q)["k"] == wide.substeps_for(Q) < 10
    assert planner.scene is scene and scene.r_safe == R_SAFE and scene.with_obstacles([]).n_obstacles == 0
    # The polish settings.
    for name, value in (("polish_space", "raw"), ("polish_options", {"tol": 1.0})):
        with pytest.raises(AttributeError, match=f"planner's {name} is read-only"):
            setattr(planner, name, value)
    with pytest.raises(TypeError):
        planner.polish_options["tol"] = 1.0  # a read-only mapping
    assert planner.polish_space == "both" and planner.with_obstacles([]).polish_options == {}


def test_polish_settings_are_constructor_arguments_checked_up_front(arm, mpg):
    """They are read-only once built, so the constructor takes them; bad ones are one line before any work."""
    from lfdpso_pin.paper import PAPER_OBSTACLES

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint", polish_space="raw", polish_options={"tol": 0.1})
    assert planner.polish_space == "raw" and planner.polish_options == {"tol": 0.1}
    assert planner.with_obstacles([]).polish_options == {"tol": 0.1}
    for kwargs, match in (
        ({"polish_space": "all"}, "polish_space must be"),
        ({"polish_options": {"tolerance": 1}}, "unknown keyword 'tolerance'"),
        ({"polish_options": {"bounds": None}}, "unknown keyword 'bounds'"),
        ({"polish_options": [("tol", 1)]}, "must be a dict"),
    ):
        with pytest.raises(LfdPsoError, match=match):
            LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint", **kwargs)


def test_memory_check_counts_the_generalizers_waypoints(arm, demos, monkeypatch):
    """A model predicting 150 waypoints on the paper's 50-sample grid was checked as 50 waypoints (``t_``)."""
    from lfdpso_pin import MPG
    from lfdpso_pin import planner as planner_module

    checked = []
    monkeypatch.setattr(planner_module, "check_memory", lambda need, what, *a, **k: checked.append(what))
    LfdPsoPlanner(arm, MPG(n_samples=150).fit(demos.queries, demos), PAPER_OBSTACLES)
    assert checked and "over 150 waypoints" in checked[-1], checked
