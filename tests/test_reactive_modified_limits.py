"""ReactivePlanner's motions keep the robot's limits when the search bends the path (#33): measured, the excess of the
executed motion is in the search's modified path, not at an evasion's join. Judged independently: the commanded
samples' finite differences against ``robot.limits``."""

import numpy as np
import pytest

from lfdpso_pin import LfdPsoPlanner, load_robot
from lfdpso_pin.reactive import ReactivePlanner

QUERY = np.array([0.5, 0.1, 0.45])


class _Ticks:
    """A deterministic clock: every call advances 10 us (the same search every run, whatever the machine's load)."""

    def __init__(self):
        self.n = 0

    def __call__(self):
        self.n += 1
        return self.n * 1e-5


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _fd_ratio(robot, m):
    """Peak |velocity| / limit and |acceleration| / limit of the commanded samples (finite differences).

    The samples are the nodes of a motion the arm runs linearly between: their first differences are
    velocities at some instant of each step, their second differences over uneven steps the acceleration of the
    parabola through three nodes; a motion within the limits has both within them (mean value theorem), up to
    the rounding of the positions, far below the 1e-6 allowed."""
    A, t = robot.angles(m.q), np.asarray(m.t)
    keep = np.append(True, np.diff(t) > 1e-9)
    A, t = A[keep], t[keep]
    v = np.diff(A, axis=0) / np.diff(t)[:, None]
    a = np.diff(v, axis=0) / (0.5 * (t[2:] - t[:-2]))[:, None]
    return (np.abs(v) / robot.limits.velocity).max(), (np.abs(a) / robot.limits.acceleration).max()


@pytest.mark.xfail(strict=True, reason="#33: the search's modification is not bounded by the acceleration limits")
def test_a_modified_path_keeps_the_acceleration_limits(panda, grid_mpg):
    """A sphere on the learned path at mid-motion: the search bends the path around it (stage "polish" or "swarm");
    the bent motion's samples keep the velocity and acceleration limits, as the unbent timed LfD does."""
    planner = LfdPsoPlanner(panda, grid_mpg(panda), space="joint", r_safe=0.01)
    rp = ReactivePlanner(planner, clock=_Ticks(), max_acceleration=1.0)
    plain = rp.start(QUERY, budget_s=0.05)
    assert max(_fd_ratio(panda, plain)) <= 1.0 + 1e-6  # the timed learned motion: within the limits
    mid = panda.fk_batch(plain.q[len(plain.q) // 2][None])[0]
    obs = np.array([[*(mid + [0.0, 0.0, -0.03]), 0.04]])  # 3 cm below the TCP at mid-motion: the polish bends
    bent = rp.start(QUERY, obstacles=obs)  # measured: 2.09x the acceleration limit
    assert bent.report["stage"] in ("polish", "swarm"), bent.report["stage"]
    v, a = _fd_ratio(panda, bent)
    assert v <= 1.0 + 1e-6 and a <= 1.0 + 1e-6, (v, a)
