"""The hybrid planner (short swarm + gradient polish): stages, early return, never worse than the LfD."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.collision import CollisionScene, Sphere
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY


@pytest.fixture(scope="module")
def hybrid_joint(arm, mpg):
    return LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint").plan(PAPER_QUERY)


def test_stages_are_reported_and_sum_up(hybrid_joint):
    r = hybrid_joint.report
    assert [s.stage for s in r.stages] == ["lfd", "swarm", "polish"]
    assert r.result_stage in ("swarm", "polish") and r.lfd_clear is False
    assert r.fitness.n_evaluations == sum(s.n_evaluations for s in r.stages)
    assert r.stages[1].n_evaluations == 20 * 11  # the short swarm, 20 x (10 + 1)
    assert sum(s.time_s for s in r.stages) <= r.timing.wall_time_s
    assert hybrid_joint.collision_free
    assert r.fitness.final <= r.stages[1].fitness  # the polish never makes it worse
    polish = r.stages[2]
    reasons = {"converged", "optimizer", "line_search", "max_iter"}
    assert set(polish.stop_phases) == {"swarm", "raw"} and set(polish.stop_phases.values()) <= reasons
    assert polish.stop == polish.stop_phases["raw"]
    assert polish.converged == (polish.stop != "max_iter")


def test_polish_beats_the_short_swarm_on_the_paper_scene(hybrid_joint, arm, mpg):
    """The polish of the paper scene ends below the swarm it started from (an honest win, not a tie)."""
    r = hybrid_joint.report
    assert r.result_stage == "polish" and r.stages[2].accepted
    assert r.fitness.final < 0.5 * r.stages[1].fitness


def test_lfd_already_clear_returns_at_once(arm, mpg):
    far = [[0.5, 0.5, 0.5, 0.01]]
    for space in ("cartesian", "joint"):
        plan = LfdPsoPlanner(arm, mpg, far, space=space).plan(PAPER_QUERY)
        r = plan.report
        assert r.result_stage == "lfd" and r.lfd_clear and [s.stage for s in r.stages] == ["lfd"]
        np.testing.assert_array_equal(plan.q, plan.q_lfd)
        assert plan.collision_free and r.fitness.final == r.fitness.initial


def test_joint_space_without_obstacles_returns_the_lfd(arm, mpg):
    plan = LfdPsoPlanner(arm, mpg, [], space="joint").plan(PAPER_QUERY)
    assert plan.report.result_stage == "lfd" and plan.collision_free
    np.testing.assert_array_equal(plan.q, plan.q_lfd)


def test_repr_is_a_short_summary(hybrid_joint):
    text = repr(hybrid_joint)
    assert len(text.splitlines()) <= 4 and "joint space" in text and "->" in text and "array" not in text
    assert str(hybrid_joint) == text


@pytest.mark.parametrize("space", ["cartesian", "joint"])
def test_never_worse_than_the_lfd(arm, mpg, space):
    """The swarm holds the zero modification (x0) and the polish is kept only if it improves: for many
    seeds and tiny swarms, fitness_final <= fitness_initial, with the swarm alone and the hybrid."""
    for polish in (False, True):
        planner = LfdPsoPlanner(
            arm, mpg, PAPER_OBSTACLES, space=space, particles=3, iterations=1, polish=polish, init_sigma=0.5
        )  # a wild initial swarm: random particles are worse than x0
        for seed in range(8):
            r = planner.plan(PAPER_QUERY, seed=seed).report
            assert r.fitness.final <= r.fitness.initial, (polish, seed)


def test_far_tiny_obstacle_does_not_change_the_plan(arm, mpg):
    """#11.4: the Cartesian velocity clamp comes from the obstacles near the LfD path only."""
    base = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, polish=False, particles=20, iterations=20)
    more = LfdPsoPlanner(
        arm, mpg, np.vstack([PAPER_OBSTACLES, [1, 1, 1, 0.0001]]), polish=False, particles=20, iterations=20
    )
    a, b = base.plan(PAPER_QUERY), more.plan(PAPER_QUERY)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.report.fitness.final == b.report.fitness.final


def test_polish_setting_is_checked(arm, mpg):
    with pytest.raises(LfdPsoError, match="polish must be"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, polish="newton")
    swarm_only = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, polish=False)
    assert (swarm_only.optimizer.n_particles, swarm_only.optimizer.iterations) == (100, 200)  # the paper's


def test_scene_is_safe_from_several_threads(arm):
    """One CollisionScene used by 4 threads at once gives the serial answers (its queries are locked)."""
    scene = CollisionScene(arm, [Sphere(o[:3], o[3]) for o in PAPER_OBSTACLES], r_safe=0.001)
    rng = np.random.default_rng(0)
    Q = rng.uniform(arm.lower, arm.upper, (4, 60, arm.nq))
    serial = [(scene.distances(q), scene.penetration_gradient(q, 0.02)) for q in Q]
    out = [None] * 4

    def work(i):
        for _ in range(5):
            out[i] = (scene.distances(Q[i]), scene.penetration_gradient(Q[i], 0.02))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for (d0, (p0, g0)), (d1, (p1, g1)) in zip(serial, out):
        np.testing.assert_array_equal(d0, d1)
        np.testing.assert_array_equal(p0, p1)
        np.testing.assert_array_equal(g0, g1)


def test_joint_hybrid_same_seed_same_plan(arm, mpg, hybrid_joint):
    """Bit-identical plans from a fresh planner and from one whose scene already ran a plan (the broad
    phase picks its pre-pass from the previous call: a cost choice that must not change a value)."""
    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    a, b = planner.plan(PAPER_QUERY), planner.plan(PAPER_QUERY)
    for p in (a, b):
        np.testing.assert_array_equal(p.q, hybrid_joint.q)
        np.testing.assert_array_equal(p.fitness, hybrid_joint.fitness)
    assert a.report.stages[2].n_evaluations == hybrid_joint.report.stages[2].n_evaluations


def test_polish_options_are_checked(arm, mpg):
    from lfdpso_pin.polish import polish

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    prob = planner.problem(PAPER_QUERY)
    for bad in (dict(maxcor=0), dict(maxls=0), dict(maxcor=1.5)):
        with pytest.raises(LfdPsoError, match="maxcor|maxls"):
            polish(prob.fitness, prob.P_lfd, prob.modification, prob.x0, **bad)


def test_polish_says_why_it_stopped(arm, mpg):
    from lfdpso_pin.polish import polish

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    prob = planner.problem(PAPER_QUERY)
    one = polish(prob.fitness, prob.P_lfd, prob.modification, prob.x0, smooth=1e-2, max_iter=1)
    assert one.stop == "max_iter" and not one.converged and one.n_iterations == 1
    full = polish(prob.fitness, prob.P_lfd, prob.modification, prob.x0, smooth=1e-2, max_iter=500)
    assert full.stop in ("converged", "optimizer", "line_search") and full.converged
    assert full.n_iterations < 500 and full.fun <= one.fun
