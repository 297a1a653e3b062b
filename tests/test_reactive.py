"""ReactivePlanner's guarantees, checked independently: continuity with the last command, clearance of the
predicted obstacles at fine times (sim.ArmChecker, its own Pinocchio geometry model), stops, budgets on a
deterministic clock, and the simulated episode."""

import numpy as np
import pytest

from lfdpso_pin import Box, LfdPsoPlanner, Sphere
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.paper import PAPER_QUERY
from lfdpso_pin.planning.online_timing import timed_lfd
from lfdpso_pin.reactive import ReactivePlanner
from lfdpso_pin.sim import ArmChecker, MovingSphere, crossing_spheres, simulate


class TickClock:
    """A deterministic clock: every reading advances it by ``step`` seconds (no timed tests)."""

    def __init__(self, step=2e-4):
        self.now, self.step, self.reads = 0.0, step, 0

    def __call__(self):
        self.now += self.step
        self.reads += 1
        return self.now


@pytest.fixture(scope="module")
def planner(arm, mpg):
    return LfdPsoPlanner(arm, mpg, space="joint")


@pytest.fixture(scope="module")
def lfd(arm, planner):
    # The planner's LfD of the request (the generalized goal refined by IK, the DMP rolled out to it), on the time
    # law ReactivePlanner follows: within the arm's limits (TOPP-RA), which the DMP's own timing breaks.
    prob = planner.problem(PAPER_QUERY)
    t, q, info = timed_lfd(prob.t, prob.q_lfd, arm.limits)
    assert info["method"] == "toppra" and t[-1] > prob.t[-1]
    return t, q, arm.fk_batch(q)


def crossing(lfd, k=None, speed=0.05, radius=0.015, direction=(0.0, 0.0, 1.0)):
    """A sphere that passes the LfD end-effector point of waypoint k (default the middle one) at that waypoint's
    time."""
    t, _, ee = lfd
    k = len(t) // 2 if k is None else k
    v = speed * np.asarray(direction, dtype=float)
    return Sphere(ee[k] - v * t[k], radius), v


def blocker(lfd, t_commit):
    """A sphere on the path just after the commit time that contains the arm's end effector at that time:
    no motion from the commit point is clear."""
    t, _, ee = lfd
    k = int(np.searchsorted(t, t_commit))
    return Sphere(ee[k + 2], np.linalg.norm(ee[k + 2] - ee[k]) + 0.003)


def predicted_distance(arm, motion, sphere, v, t_now, t_from, dt=2e-4):
    """Exact distance of the commanded arm to the predicted sphere, every dt from t_from to the motion's end."""
    times = np.arange(t_from, motion.t[-1] + dt, dt)
    centers = (np.asarray(sphere.center) + v * (times - t_now)[:, None])[:, None]
    return ArmChecker(arm, [sphere.radius]).distances(motion.at(times), centers)


def test_start_is_clear_of_the_moving_sphere_and_reaches_the_goal(arm, planner, lfd):
    sphere, v = crossing(lfd)
    rp = ReactivePlanner(planner, clock=TickClock())
    # The LfD itself runs through the sphere where it is predicted (it passes waypoint 25 at its time).
    lfd_d = predicted_distance(arm, type("M", (), {"t": lfd[0], "at": lambda s, x: _interp(lfd, x)})(), sphere, v, 0, 0)
    assert lfd_d.min() < 0
    m = rp.start(PAPER_QUERY, obstacles=[sphere], velocities=[v], budget_s=5.0)
    assert m.status == "clear" and m.reaches_goal
    np.testing.assert_array_equal(m.q[0], lfd[1][0])
    np.testing.assert_allclose(m.q[-1], lfd[1][-1], atol=1e-12)  # the LfD's goal configuration
    # The promise: r_safe at the checks, hence > r_safe / 2 in continuous time (here every 0.2 ms).
    assert predicted_distance(arm, m, sphere, v, 0.0, m.t_commit).min() > planner.r_safe / 2
    # The timed LfD's time parameterization: arrives at its duration (no stop).
    assert m.arrival == pytest.approx(lfd[0][-1])


def _interp(lfd, times):
    t, q, _ = lfd
    return np.stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])], axis=1)


def test_update_continues_the_last_command_and_stays_clear(arm, planner, lfd):
    sphere, v = crossing(lfd, speed=0.08)
    rp = ReactivePlanner(planner, clock=TickClock())
    m0 = rp.start(PAPER_QUERY, obstacles=[sphere], velocities=[v], budget_s=5.0)
    assert m0.status == "clear"
    t, budget = 0.2 * lfd[0][-1], 0.01
    q_now = m0.at(t)
    # The sphere turned: a new velocity the start did not predict.
    v2 = np.array([0.0, 0.05, 0.05])
    now = Sphere(np.asarray(sphere.center) + v * t, sphere.radius)
    m1 = rp.update(t, q_now, [now], [v2], budget_s=budget)
    np.testing.assert_array_equal(m1.q[0], q_now)
    assert m1.t[0] == t and m1.t_commit >= t + budget
    # Up to the commit time the new motion is the last command: positions and velocities.
    probe = np.linspace(t, m1.t_commit, 23)
    np.testing.assert_allclose(m1.at(probe), m0.at(probe), atol=1e-12)
    for tp in probe[:-1]:
        np.testing.assert_allclose(m1.velocity(tp), m0.velocity(tp), atol=1e-9)
    if m1.status == "clear":
        assert m1.reaches_goal
        assert predicted_distance(arm, m1, now, v2, t, m1.t_commit).min() > planner.r_safe / 2


def test_a_blocked_path_gives_a_stop_on_the_same_path(arm, planner, lfd):
    sphere, v = crossing(lfd, speed=0.0)
    rp = ReactivePlanner(planner, clock=TickClock())
    m0 = rp.start(PAPER_QUERY, obstacles=[], budget_s=5.0)  # the LfD: no obstacles at the start
    t = 0.1 * lfd[0][-1]
    # A sphere appears on the path, around the commit point: nothing clear exists, the update must stop.
    big = blocker(lfd, t + 0.01)
    m1 = rp.update(t, m0.at(t), [big], budget_s=0.01)
    assert m1.status == "stop" and not m1.reaches_goal and m1.arrival is None
    assert "budget" in m1.report["reason"]
    # It decelerates on the last command's path: every sample is a point of that path (at its phase).
    on_path = np.stack([np.interp(m1.phase, m0.phase, m0.q[:, j]) for j in range(m0.q.shape[1])], axis=1)
    np.testing.assert_allclose(m1.q[1:], on_path[1:], atol=1e-12)
    # The phase rate falls monotonically to zero after the commit time, and the arm then holds.
    after = m1.t >= m1.t_commit
    rate = np.diff(m1.phase[after]) / np.diff(m1.t[after])
    assert np.all(np.diff(rate) <= 1e-9) and rate[-1] < 0.2
    np.testing.assert_array_equal(m1.at(m1.t[-1] + 1.0), m1.q[-1])
    # The next update from the stopped arm, once the sphere is gone, resumes and reaches the goal later.
    t2 = m1.t[-1] + 0.05
    m2 = rp.update(t2, m1.at(t2), [], budget_s=0.01)
    assert m2.status == "clear" and m2.arrival > lfd[0][-1]


def test_update_keeps_to_its_budget_on_a_deterministic_clock(arm, planner, lfd):
    sphere, v = crossing(lfd, speed=0.05)
    clock = TickClock(step=1e-3)
    rp = ReactivePlanner(planner, clock=clock)
    rp.start(PAPER_QUERY, obstacles=[sphere], velocities=[v], budget_s=50.0)
    t = 0.3 * lfd[0][-1]
    big = blocker(lfd, t + 0.05)  # blocks the path: the update works until its deadline
    for budget in (0.01, 0.05):
        m = rp.update(t, rp.motion.at(t), [big], budget_s=budget)
        # Every clock reading costs 1 ms here: the call ends within its budget plus the last check's readings.
        assert m.report["latency_s"] <= budget + 0.01


def test_same_inputs_same_motion(arm, planner, lfd):
    sphere, v = crossing(lfd)
    a = ReactivePlanner(planner, clock=TickClock()).start(PAPER_QUERY, obstacles=[sphere], velocities=[v])
    b = ReactivePlanner(planner, clock=TickClock()).start(PAPER_QUERY, obstacles=[sphere], velocities=[v])
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.t, b.t)


def test_bad_requests(arm, planner, lfd):
    rp = ReactivePlanner(planner)
    with pytest.raises(LfdPsoError, match="start"):
        rp.update(0.0, arm.q_ref, [])
    box = Box(lfd[2][10], [0.01, 0.01, 0.01])
    with pytest.raises(LfdPsoError, match="only spheres may move"):
        rp.start(PAPER_QUERY, obstacles=[box], velocities=[[0.1, 0, 0]])
    with pytest.raises(LfdPsoError, match="velocities"):
        rp.start(PAPER_QUERY, obstacles=[Sphere(lfd[2][10], 0.01)], velocities=[[0.1, 0]])
    with pytest.raises(LfdPsoError, match="LfdPsoPlanner"):
        ReactivePlanner(object())


def test_simulated_episode_checks_the_executed_motion(arm, planner, lfd):
    """The episode's verdict is the independent checker's, on the executed motion and the true spheres."""
    rng = np.random.default_rng(3)
    spheres = crossing_spheres(arm, lfd[0], lfd[1], rng, n=1, speed=0.05, radius=(0.01, 0.015))
    ep = simulate(
        ReactivePlanner(planner, clock=TickClock()), arm, PAPER_QUERY, spheres, t_max=1.5 * lfd[0][-1], latency="clock"
    )
    assert not ep.collided and ep.reached and ep.max_jump < 1e-9
    # The record is the truth: recompute the distances by hand at a few samples.
    chk = ArmChecker(arm, ep.radii)
    k = np.linspace(0, len(ep.t) - 1, 7).astype(int)
    np.testing.assert_allclose(chk.distances(ep.q[k], ep.centers[k]), ep.distance[k], atol=1e-12)
    # An arm that does not move (a controller that never plans) is hit by a sphere sent at it.
    c = arm.fk_batch(arm.q_ref[None])[0]
    hit = MovingSphere(tuple(c - np.array([0.0, 0.2, 0.0])), 0.01, (0.0, 0.2, 0.0))

    class Still:
        status = "clear"

        def start(self, *a):
            return self

        def update(self, *a):
            return self

        def at(self, t):
            return arm.q_ref.copy()

    ep2 = simulate(Still(), arm, PAPER_QUERY, [hit], t_max=1.5)
    assert ep2.collided and not ep2.reached


def test_update_on_the_last_segment_keeps_going_to_the_goal(arm, planner, lfd):
    """Near the end only the segment to the goal is left: it is checked and kept, not turned into a stop."""
    rp = ReactivePlanner(planner, clock=TickClock())
    m0 = rp.start(PAPER_QUERY, obstacles=[], budget_s=5.0)
    T = lfd[0][-1]
    t = T - (lfd[0][1] - lfd[0][0]) - 0.003  # the commit point: the last waypoint before the goal
    m1 = rp.update(t, m0.at(t), [], budget_s=0.002)
    assert m1.status == "clear" and m1.reaches_goal and m1.arrival == pytest.approx(T)
    np.testing.assert_allclose(m1.at(T + 1.0), m0.q[-1], atol=1e-12)


def test_random_walk_tracks_are_seeded_and_keep_their_speed_range():
    s = MovingSphere((0.0, 0.0, 0.0), 0.02, (0.1, 0.0, 0.0), walk=0.5, speed_range=(0.05, 0.3))
    times = np.linspace(0.0, 2.0, 1001)
    P1, V1 = s.track(times, np.random.default_rng(7))
    P2, V2 = s.track(times, np.random.default_rng(7))
    P3, _ = s.track(times, np.random.default_rng(8))
    np.testing.assert_array_equal(P1, P2)
    assert not np.array_equal(P1, P3)
    speed = np.linalg.norm(V1, axis=1)
    assert speed.min() >= 0.05 - 1e-12 and speed.max() <= 0.3 + 1e-12
    # Positions integrate the velocities (explicit Euler on the sample times).
    np.testing.assert_allclose(np.diff(P1, axis=0), V1[1:] * np.diff(times)[:, None], atol=1e-15)
    # Without a walk: exactly center + velocity * t.
    c = MovingSphere((0.1, 0.2, 0.3), 0.02, (0.0, -0.2, 0.1))
    P, _ = c.track(times, np.random.default_rng(0))
    np.testing.assert_allclose(P, np.array([0.1, 0.2, 0.3]) + times[:, None] * np.array([0.0, -0.2, 0.1]), atol=1e-15)
