"""ReactivePlanner after an evasion (#33): the way on from an arm at rest off the path. Judged against the learned
motion's own duration and the robot's limits (finite differences of the samples)."""

import numpy as np
import pytest

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.paper import PAPER_QUERY
from lfdpso_pin.reactive import Motion, ReactivePlanner


@pytest.fixture(scope="module")
def started(arm, mpg):
    rp = ReactivePlanner(LfdPsoPlanner(arm, mpg, space="joint"))
    rp.start(PAPER_QUERY, budget_s=5.0)
    return rp


def test_the_way_on_from_rest_off_the_path_joins_it_within_the_limits_not_at_a_crawl(arm, started):
    """An evasion rests 0.3 rad off the path (its ways back blocked): the way on from there is planned with the
    offset faded over the rest of the path. Before, the whole offset sat in the first segment (a phase step of a
    few ms), whose slope bounded the resume's ramp to a crawl: a 2 s motion took over a minute, hundreds of nodes,
    and no search fitted a budget."""
    rp = started
    T = rp.duration
    phi = 0.1 * T
    a_path = rp._path_at(phi)
    a_off = a_path + 0.3 * np.sign(np.arange(arm.nv) % 2 - 0.5)
    a_off = np.clip(a_off, arm.lower + 0.05, arm.upper - 0.05)
    t_r = 1.0
    rest = Motion(t=np.array([t_r]), q=arm.configuration(a_off[None]), phase=np.array([phi]), status="evade",
                  t_commit=t_r, duration=T)  # fmt: skip
    mscene, centres, V = rp._obstacles((), None)
    t0 = rp.clock()
    m = rp._replan(rest, t_r, t_r, a_off, 0.0, mscene, centres, V, t0 + 5.0, t0, prefix=rest)
    assert m.status == "clear" and m.report["checked_clear"]
    np.testing.assert_allclose(arm.angles(m.q[-1:])[0], rp._q_lfd[-1], atol=1e-9)  # at the goal
    # The rest of the learned motion takes 0.9 T at rate 1; the ramp from rest at most stop-time-like seconds more
    # at the limits: well under 2 T (it took over 5 T before).
    assert m.t[-1] - t_r < 0.9 * T + 2.0 and len(m.t) < 400
    # Within the robot's limits, by finite differences of the samples (the ramp's share is bounded; the path's
    # own accelerations at rate 1 are the timed LfD's, within the limits by TOPP-RA).
    A = arm.angles(m.q)
    dt = np.diff(m.t)
    v = np.diff(A, axis=0) / dt[:, None]
    assert (np.abs(v) <= np.asarray(arm.limits.velocity) * (1 + 1e-6)).all()


def test_an_arm_resting_after_a_clear_stop_tries_the_way_on_with_its_whole_budget(arm, mpg):
    """The never-ending stop (bench_reactive --scenarios turn, 0.1 m/s, episode 4, Panda): at rest after a clear
    stop, each update's search kept 30 % of the budget for a stop; the whole path's first evaluation (~20 ms) and
    its check's reserve no longer fitted the rest, so no evaluation ran, for the whole episode, the sphere gone.
    Here on a deterministic clock, the evaluation's estimated cost set to 67 % of the budget (with the check's
    reserve, over the 70 % the search had): the way on is tried and, the sphere gone, is clear."""
    from test_reactive import TickClock

    rp = ReactivePlanner(LfdPsoPlanner(arm, mpg, space="joint"), clock=TickClock())
    m = rp.start(PAPER_QUERY, budget_s=5.0)
    t_lfd, ee = rp.t_lfd_, arm.fk_batch(rp.q_lfd_)
    k = int(np.searchsorted(t_lfd, 0.3 * rp.duration))
    sphere = (*ee[-1], 0.3 * float(np.linalg.norm(ee[-1] - ee[k])))  # on the goal: no way on is clear
    t = float(t_lfd[k - 3])
    for _ in range(40):  # until the arm rests after a clear stop
        m = rp.update(t, m.at(t), [sphere], budget_s=0.05)
        t += 0.05
        if m.status == "stop" and m.t[-1] <= t:
            break
    assert m.status == "stop" and m.report["stop_clear"] and m.t[-1] <= t
    budget = 0.05
    rp._search._cost.value, rp._search._cost.recent = 0.67 * budget, [0.67 * budget] * 5
    m = rp.update(t, m.at(t), [], budget_s=budget)
    assert m.status == "clear" and m.report["checked_clear"] and m.report["n_evaluations"] >= 1
