"""ReactivePlanner when the world is not as predicted (#33): holds checked over their horizon, relative margins,
tracking errors, bounded inputs, pose goals from any planner. Every verdict is checked independently
(sim.ArmChecker: a Pinocchio geometry model of its own, exact Coal distances)."""

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import Box, LfdPsoPlanner, Sphere
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.paper import PAPER_QUERY
from lfdpso_pin.planning.online_timing import timed_lfd
from lfdpso_pin.reactive import ReactivePlanner
from lfdpso_pin.sim import ArmChecker, MovingSphere, simulate


class TickClock:
    """A deterministic clock: every reading advances it by ``step`` seconds."""

    def __init__(self, step=2e-4):
        self.now, self.step = 0.0, step

    def __call__(self):
        self.now += self.step
        return self.now


@pytest.fixture(scope="module")
def planner(arm, mpg):
    return LfdPsoPlanner(arm, mpg, space="joint")


@pytest.fixture(scope="module")
def at_goal(arm, planner):
    """A planner whose arm has arrived and rests at the goal (no obstacles), and the time it rests there."""
    rp = ReactivePlanner(planner, clock=TickClock())
    m = rp.start(PAPER_QUERY, budget_s=5.0)
    return rp, m.arrival + 0.5


def _resting_distance(arm, q, sphere, v, t_now, times):
    centers = (np.asarray(sphere.center) + np.outer(times - t_now, v))[:, None]
    return ArmChecker(arm, [sphere.radius]).distances(np.repeat(q[None], len(times), 0), centers)


def test_a_hold_on_a_sphere_is_not_called_clear(arm, at_goal):
    rp, t = at_goal
    q = rp.motion.q[-1]
    tcp = arm.fk_batch(q[None])[0]
    sphere = Sphere(tcp, 0.05)
    assert _resting_distance(arm, q, sphere, np.zeros(3), t, np.array([t]))[0] < 0  # independent: inside it
    m = rp.update(t, q, [sphere], budget_s=0.05)
    assert m.status != "clear" and m.report["checked_clear"] is False


def test_a_hold_that_a_sphere_is_predicted_to_reach_is_not_called_clear(arm, at_goal):
    rp, t = at_goal
    q = rp.motion.q[-1]
    v = np.array([0.0, 0.0, 0.2])
    sphere = Sphere(arm.fk_batch(q[None])[0] - 0.04 * v / np.linalg.norm(v), 0.01)  # 4 cm below the TCP
    # Independent: clear now, hit within 0.3 s by the prediction (center + v tau).
    d = _resting_distance(arm, q, sphere, v, t, t + np.linspace(0.0, 0.3, 61))
    assert d[0] > 0.02 and d.min() < 0
    m = rp.update(t, q, [sphere], [v], budget_s=0.05)
    assert m.status != "clear" and m.report["checked_clear"] is False
    # Moving away, the same sphere leaves the rest clear: the hold is clear, and checked.
    m2 = rp.update(t, q, [sphere], [-v], budget_s=0.05)
    assert m2.status == "clear" and m2.report["checked_clear"] is True


def test_a_static_contact_between_r_safe_and_the_polish_margin_does_not_stop_the_arm(arm, mpg):
    """The base 12 mm from a wall, r_safe 10 mm, the polish's margin 15 mm: the base never moves, so the
    warm start's margin for that obstacle is its current clearance; the updates keep going to the goal."""
    pl = LfdPsoPlanner(arm, mpg, space="joint", r_safe=0.01)
    wall = Box((-0.025, 0.0085, 0.0), (0.01, 0.03, 0.03))
    rp = ReactivePlanner(pl, clock=TickClock())
    m = rp.start(PAPER_QUERY, obstacles=[wall], budget_s=5.0)
    assert m.status == "clear"
    T = m.arrival
    statuses = []
    for t in np.linspace(0.1, 0.8, 5) * T:
        m = rp.update(t, rp.motion.at(t), [wall], budget_s=0.05)
        statuses.append((m.status, m.report["stage"]))
    assert all(s == "clear" for s, _ in statuses), statuses
    assert sum(st == "warm" for _, st in statuses) >= 3, statuses  # warm: one exact check, no search


def test_an_arm_off_the_last_command_is_reported_and_planned_from_without_a_jump(arm, planner):
    rp = ReactivePlanner(planner, clock=TickClock())
    m0 = rp.start(PAPER_QUERY, budget_s=5.0)
    t = 0.3 * m0.arrival
    q_now = m0.at(t) + np.array([0.6, 0.0, 0.0])
    m = rp.update(t, q_now, [], budget_s=0.05)
    assert m.report["tracking_error_rad"] == pytest.approx(0.6)
    np.testing.assert_array_equal(m.at(t), q_now)
    assert m.t_commit == t  # nothing of it is the last command: all of it is checked
    assert m.status == "clear" and m.report["checked_clear"] and m.reaches_goal
    # No jump: every sample step within the velocity limits (finite differences of the samples).
    v = np.abs(np.diff(m.q, axis=0)) / np.diff(m.t)[:, None]
    assert (v <= np.asarray(arm.limits.velocity) * (1 + 1e-9)).all(), v.max()
    # On track: a zero error, reported the same way.
    m2 = rp.update(t + 0.01, m.at(t + 0.01), [], budget_s=0.05)
    assert m2.report["tracking_error_rad"] < 1e-9


def test_the_way_back_to_the_path_is_checked(arm, planner):
    rp = ReactivePlanner(planner, clock=TickClock())
    m0 = rp.start(PAPER_QUERY, budget_s=5.0)
    t = 0.3 * m0.arrival
    q_cmd = m0.at(t)
    q_now = q_cmd + np.array([0.6, 0.0, 0.0])
    # A sphere on the TCP at the middle of the straight way back from q_now to the command.
    mid = arm.fk_batch((0.5 * (q_now + q_cmd))[None])[0]
    sphere = Sphere(mid, 0.004)
    assert ArmChecker(arm, [0.004]).distances(np.array([q_now, q_cmd]), np.repeat(mid[None, None], 2, 0)).min() > 0.005
    m = rp.update(t, q_now, [sphere], budget_s=0.05)
    times = np.linspace(t, m.t[-1] + 0.3, 400)
    d = ArmChecker(arm, [0.004]).distances(m.at(times), np.repeat(np.asarray(mid)[None, None], len(times), 0))
    if m.report["checked_clear"]:
        assert d.min() > planner.r_safe / 2


def test_simulate_refuses_bad_inputs_before_any_work(arm, planner):
    rp = ReactivePlanner(planner, clock=TickClock())
    s = MovingSphere((1.0, 1.0, 1.0), 0.02, (0.0, 0.0, 0.0))
    for kw, msg in ((dict(t_max=-1.0), "t_max"), (dict(t_max=float("nan")), "t_max"), (dict(t_max=1e300), "t_max")):
        with pytest.raises(LfdPsoError, match=msg):
            simulate(rp, arm, PAPER_QUERY, [s], **kw)
    with pytest.raises(LfdPsoError, match="walk"):
        MovingSphere((0.0, 0.0, 0.0), 0.02, (0.1, 0.0, 0.0), walk=-0.1)
    with pytest.raises(LfdPsoError, match="velocity"):
        MovingSphere((0.0, 0.0, 0.0), 0.02, (1e300, 0.0, 0.0))
    with pytest.raises(LfdPsoError, match="velocities"):
        rp.start(PAPER_QUERY, obstacles=[Sphere((1.0, 1.0, 1.0), 0.02)], velocities=[[1e300, 0.0, 0.0]])
    with pytest.raises(LfdPsoError, match="spheres"):
        simulate(rp, arm, PAPER_QUERY, [Sphere((1.0, 1.0, 1.0), 0.02)])


def test_simulate_without_spheres_is_the_obstacle_free_baseline(arm, planner):
    prob = planner.problem(PAPER_QUERY)
    T = timed_lfd(prob.t, prob.q_lfd, arm.limits)[0][-1]  # the LfD within the arm's limits
    ep = simulate(ReactivePlanner(planner, clock=TickClock()), arm, PAPER_QUERY, [], t_max=T + 0.5, latency="clock")
    assert ep.reached and not ep.collided and np.isinf(ep.distance).all() and ep.centers.shape[1] == 0


class _Stepper:
    """A controller whose every update costs ``cost`` seconds of its own clock and commands the call's index."""

    def __init__(self, arm, cost):
        self.arm, self.cost, self.now, self.calls = arm, cost, 0.0, 0

    def clock(self):
        return self.now

    def start(self, *a):
        return _Constant(self.arm.q_ref)

    def update(self, *a):
        self.now += self.cost
        self.calls += 1
        return _Constant(self.arm.q_ref + 1e-3 * self.calls)


class _Constant:
    status = "clear"

    def __init__(self, q):
        self.q = q

    def at(self, t):
        return self.q.copy()


def test_simulate_can_apply_the_latency_of_the_controllers_own_clock(arm):
    """latency="clock": a call that costs 0.12 s of the controller's clock at 20 Hz takes over 0.12 s after it is
    made, and the next call is 3 periods later (the episode then follows that clock only, not the machine)."""
    ep = simulate(_Stepper(arm, 0.12), arm, PAPER_QUERY, [], t_max=1.0, latency="clock")
    np.testing.assert_allclose(np.diff(ep.call_times[1:]), 0.15, atol=1e-9)
    t_call = ep.call_times[1]  # 0.05: the first update; its motion commands q_ref + 1e-3 from t_call + 0.12 on
    first = ep.t[np.flatnonzero(np.abs(ep.q[:, 0] - arm.q_ref[0] - 1e-3) < 1e-12)[0]]
    assert abs(first - (t_call + 0.12)) <= 0.002 + 1e-9
    with pytest.raises(LfdPsoError, match="clock"):
        simulate(_Constant(arm.q_ref), arm, PAPER_QUERY, [], t_max=1.0, latency="clock")


def test_pose_goals_with_a_cartesian_planner(arm, mpg, planner):
    q_goal = planner.problem(PAPER_QUERY).q_lfd[-1]
    pose = arm.fk_pose(q_goal)
    rp = ReactivePlanner(LfdPsoPlanner(arm, mpg), clock=TickClock())  # Cartesian: refuses poses itself
    m = rp.start(pose, budget_s=5.0)
    assert m.status == "clear" and m.reaches_goal
    reached = arm.fk_pose(m.q[-1])
    assert np.linalg.norm(reached.translation - pose.translation) < 1e-3
    assert np.linalg.norm(pin.log3(reached.rotation.T @ pose.rotation)) < 1e-2


def test_a_track_with_an_acceleration_bound_grows_its_sphere(arm, at_goal):
    """A sphere that passes the resting TCP 15 mm off at tau = 0.2 s: clear as a point prediction, not as a set
    (0.5 * 1 m/s^2 * 0.2^2 = 20 mm of growth). The grown distance checked independently (ArmChecker, grown radii)."""
    from lfdpso_pin.reactive import ObstacleTrack

    _, t = at_goal
    rp = ReactivePlanner(at_goal[0].planner, clock=TickClock(), horizon_s=0.3)  # rest checked 0.3 s ahead
    q = rp.start(PAPER_QUERY, budget_s=5.0).q[-1]
    tcp = arm.fk_batch(q[None])[0]
    v = np.array([0.2, 0.0, 0.0])
    r = 0.005
    lateral = np.array([0.0, 0.0, 1.0])
    c0 = tcp + lateral * (0.015 + r + 0.003) - 0.2 * v  # closest to the TCP at tau = 0.2 s
    taus = np.linspace(0.0, 0.3, 151)
    centers = (c0 + np.outer(taus, v))[:, None]
    d_point = ArmChecker(arm, [r]).distances(np.repeat(q[None], len(taus), 0), centers)
    assert d_point.min() > 2 * rp.r_safe  # the point prediction: clear with room
    d_set = [ArmChecker(arm, [r + 0.5 * 1.0 * x * x]).distances(q[None], c[None])[0] for x, c in zip(taus, centers)]
    assert min(d_set) < 0  # the set: reaches the arm
    exact = rp.update(t, q, [ObstacleTrack(c0, r, v, max_acceleration=0.0)], budget_s=0.05)
    assert exact.status == "clear" and exact.report["checked_clear"]
    grown = rp.update(t, q, [ObstacleTrack(c0, r, v)], budget_s=0.05)  # the default bound, 1 m/s^2
    assert grown.status in ("evade", "stop")  # the rest is not clear of the set
    if grown.status == "evade":  # then its move keeps out of the grown sphere, checked independently
        times = np.arange(grown.t_commit, t + 0.3, 0.002)
        tau = np.minimum(times - t, 0.3)
        cs = c0 + np.outer(times - t, v)
        d = [ArmChecker(arm, [r + 0.5 * x * x]).distances(qq[None], c[None, None])[0]
             for x, qq, c in zip(tau, grown.at(times), cs)]  # fmt: skip
        assert min(d) > rp.r_safe / 2
    # Plain spheres with velocities keep the point prediction, unless the planner is given a bound for them.
    assert rp.update(t, q, [Sphere(c0, r)], [v], budget_s=0.05).status == "clear"
    bounded = ReactivePlanner(rp.planner, clock=TickClock(), max_acceleration=1.0, horizon_s=0.3)
    bounded.start(PAPER_QUERY, budget_s=5.0)
    assert bounded.update(t, q, [Sphere(c0, r)], [v], budget_s=0.05).status != "clear"
    with pytest.raises(LfdPsoError, match="not both"):
        rp.update(t, q, [ObstacleTrack(c0, r, v)], [v], budget_s=0.05)
    with pytest.raises(LfdPsoError, match="max_acceleration"):
        ObstacleTrack(c0, r, v, max_acceleration=-1.0)


def _aimed_at_the_goal(arm, planner, speed, direction, arrive):
    """A sphere that reaches the TCP of the arm resting at the goal ``arrive`` seconds after the LfD's end."""
    prob = planner.problem(PAPER_QUERY)
    tcp = arm.fk_batch(prob.q_lfd[-1:])[0]
    t_timed, _, _ = timed_lfd(prob.t, prob.q_lfd, arm.limits)  # the arm arrives at the end of the timed LfD
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    r = 0.01
    v = speed * u
    T = t_timed[-1]
    return MovingSphere(tuple(tcp - v * (T + arrive)), r, tuple(v)), T


class _Recorder(ReactivePlanner):
    """The planner, keeping every motion it returned (the commanded samples, for the limits' check)."""

    def start(self, *a, **k):
        self.history = [super().start(*a, **k)]
        return self.history[-1]

    def update(self, *a, **k):
        self.history.append(super().update(*a, **k))
        return self.history[-1]


def _own_moves_within_limits(arm, history, t_from):
    """The commanded samples of the moves off the phase clock (evasions, ways back: the phase constant while the
    arm moves), each motion from its commit time to the next one's, after ``t_from``: their finite differences
    within the robot's velocity and acceleration limits. Returns how many samples were checked."""
    n = 0
    for m, nxt in zip(history, history[1:] + [None]):
        end = nxt.t_commit if nxt is not None else m.t[-1]
        sel = (m.t >= max(m.t_commit, t_from) - 1e-12) & (m.t <= end + 1e-12)
        tt, Q, ph = m.t[sel], m.q[sel], m.phase[sel]
        if len(tt) < 3:
            continue
        v = np.diff(Q, axis=0) / np.diff(tt)[:, None]
        a = np.diff(v, axis=0) / (0.5 * (tt[2:] - tt[:-2]))[:, None]
        off_clock = np.diff(ph) == 0
        va, aa = off_clock, off_clock[1:] & off_clock[:-1]
        aa[-1:] = False  # the last sample of a move may be its short final step (the profile's end)
        assert (np.abs(v[va]) <= np.asarray(arm.limits.velocity) * (1 + 1e-6)).all()
        assert (np.abs(a[aa]) <= np.asarray(arm.limits.acceleration) * (1 + 1e-3)).all(), np.abs(a[aa]).max(axis=0)
        n += int(aa.sum())
    return n


@pytest.mark.parametrize("direction", [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0)])
def test_an_arm_at_rest_evades_a_sphere_sent_at_it_and_comes_back(arm, planner, direction):
    """In the simulator, judged by its own checker: the arm arrives, rests, evades the sphere sent at its TCP,
    and returns to the goal once it has passed, its evasions and ways back within the joints' velocity and
    acceleration limits (finite differences of the commanded samples); an arm that stays is hit."""
    sphere, T = _aimed_at_the_goal(arm, planner, 0.05, direction, arrive=1.2)
    rp = _Recorder(planner, clock=TickClock(), limits=arm.limits)  # the robot's limits, strictly
    # The latency on the planner's own clock: deterministic, run alone or after the other direction. With the CPU
    # latency and a fake clock the episode was not: a call the TickClock counts as its 50 ms took up to 0.1 s of
    # CPU, its motion took over later than the planner had planned for, and the outcome followed the machine (#33).
    ep = simulate(rp, arm, PAPER_QUERY, [sphere], t_max=T + 8.0, latency="clock")
    assert ep.reached and ep.evasions > 0 and not ep.collided, (ep.min_distance, ep.statuses)
    q_goal = planner.problem(PAPER_QUERY).q_lfd[-1]
    # The arm held still at the goal is hit (the sphere is aimed at it): the evasion is what saved it.
    still = ArmChecker(arm, ep.radii).distances(np.repeat(q_goal[None], len(ep.t), 0), ep.centers)
    assert still.min() < 0
    # It came back: at the goal at the end, the last motion clear.
    np.testing.assert_allclose(ep.q[-1], q_goal, atol=1e-9)
    assert ep.statuses[-1] == "clear"
    assert _own_moves_within_limits(arm, rp.history, 0.0) > 20


def test_an_evasion_is_checked_and_within_the_limits(arm, planner):
    """One update: the arm rests at the goal, a sphere comes; the evasion motion's samples after the commit time,
    by finite differences, keep the limits, and an independent check finds it clear of the prediction."""
    sphere, T = _aimed_at_the_goal(arm, planner, 0.05, (0.0, 1.0, 0.0), arrive=1.2)
    rp = ReactivePlanner(planner, clock=TickClock(), limits=arm.limits)
    rp.start(PAPER_QUERY, budget_s=5.0)
    t = T + 0.3
    c = np.asarray(sphere.center) + t * np.asarray(sphere.velocity)
    m = rp.update(t, rp.motion.at(t), [Sphere(c, sphere.radius)], [sphere.velocity], budget_s=0.05)
    assert m.status == "evade" and m.report["evade"]["kind"] in ("away", "back") and m.report["checked_clear"]
    after = m.t >= m.t_commit - 1e-12
    tt, Q = m.t[after], m.q[after]
    v = np.diff(Q, axis=0) / np.diff(tt)[:, None]
    a = np.diff(v, axis=0) / (0.5 * (tt[2:] - tt[:-2]))[:, None]
    assert (np.abs(v) <= np.asarray(arm.limits.velocity) * (1 + 1e-6)).all()
    assert (np.abs(a[:-1]) <= np.asarray(arm.limits.acceleration) * (1 + 1e-3)).all(), np.abs(a).max(axis=0)
    # The promise: clear from the commit time on, the arm at rest checked up to t + horizon_s (an evasion within the
    # arm's own limits takes ~1 s: the sphere may reach the pose it rests at later, and a later update moves again).
    times = np.arange(m.t_commit, max(m.t[-1], t + rp.horizon_s), 0.002)
    d = ArmChecker(arm, [sphere.radius]).distances(m.at(times), (c + np.outer(times - t, sphere.velocity))[:, None])
    assert d.min() > planner.r_safe / 2


def test_turning_and_bounded_acceleration_tracks():
    times = np.arange(0.0, 2.0, 0.002)
    s = MovingSphere((0.0, 0.0, 0.0), 0.02, (0.2, 0.0, 0.0), turn=(0.5, (0.0, 0.2, 0.0)))
    P, V = s.track(times, np.random.default_rng(0))
    np.testing.assert_allclose(P[times <= 0.5], np.outer(times[times <= 0.5], [0.2, 0.0, 0.0]), atol=1e-15)
    np.testing.assert_allclose(P[-1], [0.1, 0.2 * (times[-1] - 0.5), 0.0], atol=1e-12)
    assert (V[times > 0.5] == [0.0, 0.2, 0.0]).all()
    w = MovingSphere((0.0, 0.0, 0.0), 0.02, (0.2, 0.0, 0.0), accel_walk=1.0, speed_range=(0.05, 0.3))
    P1, V1 = w.track(times, np.random.default_rng(3))
    P2, _ = w.track(times, np.random.default_rng(3))
    np.testing.assert_array_equal(P1, P2)
    acc = np.linalg.norm(np.diff(V1, axis=0), axis=1) / 0.002
    speed = np.linalg.norm(V1, axis=1)
    assert acc.max() <= 1.0 + 1e-9 and acc.max() > 0.5  # bounded, and it does turn
    assert speed.min() >= 0.05 - 1e-12 and speed.max() <= 0.3 + 1e-12
    np.testing.assert_allclose(np.diff(P1, axis=0), 0.5 * (V1[1:] + V1[:-1]) * 0.002, atol=1e-15)


def test_a_base_in_its_table_allowed_by_the_planner_is_not_a_stop(arm, mpg):
    """The planner's allowed_collisions hold in the reactive planner's scene too: the base link 10 mm inside its
    table, allowed, is no contact; the moving links (4 mm off it) are still checked against the table."""
    from lfdpso_pin.collision import CollisionScene
    from lfdpso_pin.errors import InfeasibleError

    table = Box((0.0, -0.01, 0.0), (0.01, 0.02, 0.01), name="table")  # its top at y = 0, through the base
    allowed = [("link1", "table")]
    # Independent: the base is inside the table (Coal, the planner's own scene class, no allowance).
    assert CollisionScene(arm, [table], r_safe=0.002).distances(arm.q_ref[None]).min() < -0.009
    pl = LfdPsoPlanner(arm, mpg, [table], space="joint", r_safe=0.002, allowed_collisions=allowed)
    rp = ReactivePlanner(pl, clock=TickClock())
    sphere, v = Sphere((0.3, 0.3, 0.3), 0.02), (-0.05, 0.0, 0.0)
    m = rp.start(PAPER_QUERY, obstacles=[table, sphere], velocities=[(0, 0, 0), v], budget_s=5.0)
    assert m.status == "clear" and m.report["checked_clear"], m.report
    T = m.arrival
    statuses = []
    for t in np.linspace(0.1, 1.2, 6) * T:
        m = rp.update(t, rp.motion.at(t), [table, Sphere(np.add(sphere.center, np.multiply(v, t)), 0.02)],
                      [(0, 0, 0), v], budget_s=0.05)  # fmt: skip
        statuses.append(m.status)
    assert statuses == ["clear"] * 6, statuses
    # The moving links keep r_safe from the table along the executed command (Coal, allowed pair left out).
    scene = CollisionScene(arm, [table], r_safe=0.002, allowed_collisions=allowed)
    assert scene.distances(rp.motion.q).min() >= 0.002 - 1e-9
    # Not allowed, the same start is refused: the base is within r_safe of the table.
    with pytest.raises(InfeasibleError):
        ReactivePlanner(LfdPsoPlanner(arm, mpg, space="joint", r_safe=0.002), clock=TickClock()).start(
            PAPER_QUERY, obstacles=[table], budget_s=5.0
        )


def test_the_cost_estimate_recovers_from_one_slow_evaluation(arm, planner):
    """One polish evaluation measured at 1 s (a busy core) puts the estimate past a 50 ms budget: no evaluation
    fits, so none would run and lower it again (every update a stop). It decays toward the recent ones."""
    from lfdpso_pin.planning.online_check import RunningCost

    rp = ReactivePlanner(planner, clock=TickClock())
    m = rp.start(PAPER_QUERY, budget_s=5.0)
    T = m.arrival
    rp._search._cost.measured(1.0)
    assert rp._search._eval_cost > 0.05
    statuses = []
    for t in np.linspace(0.05, 0.6, 8) * T:
        statuses.append(rp.update(t, rp.motion.at(t), [], budget_s=0.05).status)
    assert statuses[-4:] == ["clear"] * 4, statuses
    assert rp._search._eval_cost < 0.01
    # The estimate itself: measurements move it, a skip halves its distance to the recent median.
    c = RunningCost(1e-3, 0.2)
    for _ in range(4):
        c.measured(1e-3)
    c.measured(1.0)
    v = c.value
    c.skipped()
    assert c.value == pytest.approx(0.5 * (v + 1e-3))
