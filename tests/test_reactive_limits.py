"""ReactivePlanner keeps the robot's limits (#33): a learned motion beyond them is followed on a time law within them;
and the simulator's rule that tells an unavoidable hit from an avoidable one. Judged independently: finite
differences of the executed samples against the robot's limits, Pinocchio FK by finite differences."""

import time

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import LfdPsoPlanner, load_robot
from lfdpso_pin.reactive import Motion, ReactivePlanner
from lfdpso_pin.sim import ArmChecker, MovingSphere, simulate

QUERY = np.array([0.5, 0.1, 0.45])


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def planner(panda, grid_mpg):
    return LfdPsoPlanner(panda, grid_mpg(panda), space="joint", r_safe=0.01)


def _fd(t, Q, h=0.01):
    """Velocities and accelerations of the executed samples resampled every ``h`` (finite differences)."""
    ts = np.arange(t[0], t[-1], h)
    R = np.stack([np.interp(ts, t, Q[:, j]) for j in range(Q.shape[1])], axis=1)
    v = np.diff(R, axis=0) / h
    return v, np.diff(v, axis=0) / h


def test_a_learned_motion_beyond_the_limits_is_executed_within_them(panda, planner):
    """The Panda's learned reach breaks its acceleration limits several times over at its own timing; the executed
    motion, resampled every 10 ms, keeps every joint's velocity and acceleration limit, and reaches the goal."""
    prob = planner.problem(QUERY)
    _, a_lfd = _fd(prob.t, prob.q_lfd, h=float(prob.t[1] - prob.t[0]))
    assert (np.abs(a_lfd) / panda.limits.acceleration).max() > 2  # the DMP's own timing: far beyond
    rp = ReactivePlanner(planner, clock=time.process_time)
    ep = simulate(rp, panda, QUERY, [], t_max=4 * 0.5 + 3.0)
    assert rp.timing_["method"] == "toppra" and ep.reached
    v, a = _fd(ep.t, ep.q)
    assert (np.abs(v) <= panda.limits.velocity * (1 + 1e-6)).all(), (np.abs(v) / panda.limits.velocity).max()
    assert (np.abs(a) <= panda.limits.acceleration * (1 + 1e-3)).all(), (np.abs(a) / panda.limits.acceleration).max()


def test_escape_speed_is_the_point_jacobian_by_finite_differences(panda):
    """``sum_j |n . J_j(p)| v_j``, with the point's Jacobian by central differences of Pinocchio's FK."""
    rng = np.random.default_rng(3)
    chk = ArmChecker(panda, [0.05])
    model, data = panda.model, panda.model.createData()
    for joint in (2, 4, 7):
        q = pin.randomConfiguration(model, panda.lower, panda.upper)
        pin.forwardKinematics(model, data, q)
        local = rng.normal(size=3) * 0.1
        p = data.oMi[joint].act(local)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        J = np.zeros((3, model.nv))
        h = 1e-6
        for j in range(model.nv):
            dq = np.zeros(model.nv)
            dq[j] = h
            pts = []
            for s in (1, -1):
                pin.forwardKinematics(model, data, pin.integrate(model, q, s * dq))
                pts.append(data.oMi[joint].act(local))
            J[:, j] = (pts[0] - pts[1]) / (2 * h)
        expected = float(np.abs(n @ J) @ panda.limits.velocity)
        got = chk.escape_speed(q, p, joint, n, panda.limits.velocity)
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert chk.escape_speed(panda.q_ref, np.zeros(3), 0, [1.0, 0.0, 0.0], panda.limits.velocity) == 0.0


class _Still:
    """A controller that holds the arm where it starts (every hit is the sphere's doing)."""

    def __init__(self, q):
        self.q = np.asarray(q, dtype=float)

    def _hold(self, t):
        return Motion(t=np.array([t]), q=self.q[None], phase=np.zeros(1), status="stop", t_commit=t, duration=np.inf)

    def start(self, goal, start, obstacles, velocities):
        return self._hold(0.0)

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._hold(t)


def _aimed(panda, point, speed, arrive=0.6, radius=0.04, direction=(0.0, 1.0, 0.0)):
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return MovingSphere(tuple(np.asarray(point) - u * (radius + 0.02 + speed * arrive)), radius, tuple(speed * u))


def test_a_hit_on_the_fixed_base_is_unavoidable_and_a_slow_one_on_the_hand_is_not(panda):
    """A sphere sent at the base (links no joint moves away) is an unavoidable hit; one that creeps at 2 cm/s at the
    hand, which the joints can move away far faster, is avoidable: the arm that stayed is to blame."""
    q = panda.q_ref
    model, data = panda.model, panda.model.createData()
    pin.forwardKinematics(model, data, q)
    base = data.oMi[1].translation * [1.0, 1.0, 0.5]  # below the first joint: the base link
    ep = simulate(_Still(q), panda, panda.fk(q), [_aimed(panda, base, 0.2)], t_max=1.2)
    assert ep.collided and ep.unavoidable and ep.hit["margin_m_s"] < 0, ep.hit
    # The base, or the first link's column: joint 1 turns it about its own axis, never away from a radial approach.
    assert ep.hit["link"].startswith(("panda_link0", "panda_link1")), ep.hit
    hand = panda.fk(q)
    ep = simulate(_Still(q), panda, hand, [_aimed(panda, hand, 0.02, arrive=0.5)], t_max=1.5)
    assert ep.collided and not ep.unavoidable and ep.hit["margin_m_s"] > 0, ep.hit
    clear = simulate(_Still(q), panda, hand, [], t_max=0.2)
    assert clear.hit is None and not clear.unavoidable


# A bench_reactive episode (--scenarios turn, 0.2 m/s, episode 3): two spheres that turn by 60-120 deg while the arm
# leaves its start; the planner's stops at the start are not clear of the turned spheres.
TURN_QUERY = [0.6184918222369516, 0.18020721838746878, 0.3785499289350054]
TURN_SPHERES = [
    ((0.46775824099191565, -0.10216080072068873, 0.4656166286126365), 0.035090327570157724,
     (-0.07818044282977932, 0.18297452610018802, 0.020202503739666432),
     (1.133934238075606, (0.1427017870738697, 0.028473563732978605, -0.13720588957573204))),
    ((0.33010471055473445, 0.07151947794881472, 0.4029517072677663), 0.03220648997510976,
     (0.0468445307891745, -0.10839430870634761, 0.16141952724257094),
     (0.7288191966776333, (0.168746219115021, 0.07895211720746999, -0.07274116250681754))),
]  # fmt: skip


class _Tick:
    """A deterministic clock for the planner's budget (the simulator applies the CPU latency)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        self.now += 2e-4
        return self.now


def test_a_turned_spheres_episode_of_the_bench_is_evaded_and_reached(panda):
    """Bench episode turn 0.2 m/s #3, which collided in the bench before the evasion farthest from the predictions
    was preferred to a stop (``BETTER_GAP``): it keeps 2 cm from the true spheres, evades and reaches its goal.

    The latency is the planner's own clock (``latency="clock"``), so the episode is the same on every machine. The
    contrast with the stops alone (within r_safe in the bench) needs calls as slow as the bench's real ones, which a
    deterministic clock does not reproduce: with it, both keep ~4 cm. It was measured in the bench, not here."""
    from lfdpso_pin import MPG, make_demonstrations

    demos = make_demonstrations(panda, n=50)  # bench_reactive's Panda (harness.learned)
    mpg = MPG().fit(demos.queries, demos)
    spheres = [MovingSphere(c, r, v, turn=turn) for c, r, v, turn in TURN_SPHERES]
    rp = ReactivePlanner(LfdPsoPlanner(panda, mpg, space="joint", r_safe=0.01), clock=_Tick(), max_acceleration=1)
    ep = simulate(rp, panda, TURN_QUERY, spheres, t_max=7.9, seed=3, latency="clock")
    assert not ep.collided and ep.reached and ep.evasions > 0 and ep.min_distance > 0.02, ep.min_distance


class _SlowFirst(_Tick):
    """A clock whose second reading is 0.85 s after the first: a first call that spent most of its budget loading."""

    reads = 0

    def __call__(self):
        self.reads += 1
        self.now += 0.85 if self.reads == 2 else 2e-4
        return self.now


def test_a_start_that_spent_most_of_its_budget_loading_still_plans(panda, planner):
    """The share of the budget kept for a stop is of what is left, not of the whole: a start left 0.15 s of its 1 s
    (the first call of a process loads its kernels) finds the clear LfD, where it returned a stop (and the bench's
    first episode never left it)."""
    rp = ReactivePlanner(planner, clock=_SlowFirst())
    m = rp.start(QUERY, budget_s=1.0)
    assert m.status == "clear" and m.reaches_goal, m.report
