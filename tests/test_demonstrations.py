"""Demonstrations: minimum-jerk boundary conditions, the paper's grid and the Fig. 4 situation."""

import numpy as np
import pytest

from lfdpso_pin.demonstrations import PAPER_GOALS, goal_grid, make_demonstrations, min_jerk, paper_time
from lfdpso_pin.errors import LfdPsoError, UnreachableError
from lfdpso_pin.robot import load_robot


def test_min_jerk_boundary_conditions():
    t = paper_time()
    q0, q1 = np.array([0.3, -0.2, 0.5]), np.array([1.5, 0.4, -0.7])
    q, qd, qdd = min_jerk(q0, q1, t)
    np.testing.assert_allclose(q[0], q0, atol=0)
    np.testing.assert_allclose(q[-1], q1, atol=1e-15)
    for v in (qd[0], qd[-1], qdd[0], qdd[-1]):
        np.testing.assert_allclose(v, 0, atol=1e-12)
    # velocity and acceleration are the derivatives of position (independent finite differences)
    tf = np.linspace(0, 0.5, 20001)
    qf, qdf, qddf = min_jerk(q0, q1, tf)
    np.testing.assert_allclose(np.gradient(qf, tf, axis=0)[1:-1], qdf[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(qdf, tf, axis=0)[1:-1], qddf[1:-1], atol=1e-4)
    # the known peak velocity of min-jerk: 1.875 * distance / T at the middle
    np.testing.assert_allclose(np.abs(qdf).max(axis=0), 1.875 * np.abs(q1 - q0) / 0.5, rtol=1e-6)


def test_paper_time_and_grid():
    t = paper_time()
    assert len(t) == 50 and t[0] == 0 and t[-1] == 0.5
    assert PAPER_GOALS.shape == (75, 3)
    np.testing.assert_allclose(np.unique(PAPER_GOALS[:, 0]), [0.12, 0.14, 0.16])
    np.testing.assert_allclose(np.unique(PAPER_GOALS[:, 1]), [-0.04, -0.02, 0, 0.02, 0.04], atol=1e-15)
    np.testing.assert_allclose(np.unique(PAPER_GOALS[:, 2]), [-0.04, -0.02, 0, 0.02, 0.04], atol=1e-15)


@pytest.mark.parametrize("name", ["paper-arm", "panda", "ur5"])
def test_demonstrations_reach_their_goals(name):
    robot = load_robot(name)
    demos = make_demonstrations(robot)
    M = len(goal_grid(name))
    assert M >= 75 and demos.q.shape == (M, 50, robot.nq)
    np.testing.assert_allclose(demos.q[:, 0], np.broadcast_to(robot.q_ref, (M, robot.nq)))
    np.testing.assert_allclose(robot.fk_batch(demos.q[:, -1]), demos.queries, atol=2e-6)
    assert np.all(demos.q >= robot.lower - 1e-12) and np.all(demos.q <= robot.upper + 1e-12)


def test_panda_grid_covers_box():
    g = goal_grid("panda")
    assert g[:, 0].min() <= 0.35 and g[:, 0].max() >= 0.65
    assert g[:, 1].min() <= -0.25 and g[:, 1].max() >= 0.25
    assert g[:, 2].min() <= 0.25 and g[:, 2].max() >= 0.65


def test_fig4_situation_holds():
    """The demonstration to (12, -4, 4) cm runs through the obstacle at (15, -1, -5) cm, r 4 cm."""
    arm = load_robot("paper-arm")
    demos = make_demonstrations(arm, goals=[[0.12, -0.04, 0.04]])
    ee = arm.fk_batch(demos.q[0])
    d = np.linalg.norm(ee - [0.15, -0.01, -0.05], axis=1)
    assert d[0] > 0.04 + 0.001 and d[-1] > 0.04 + 0.001  # start and goal are clear
    assert np.sum(d[1:-1] < 0.04 + 0.001) >= 3  # several interior waypoints collide


def test_bad_inputs():
    arm = load_robot("paper-arm")
    with pytest.raises(UnreachableError):
        make_demonstrations(arm, goals=[[0.3, 0.3, 0.3]])
    with pytest.raises(LfdPsoError, match="empty"):
        make_demonstrations(arm, goals=np.zeros((0, 3)))
    with pytest.raises(LfdPsoError, match="shape"):
        make_demonstrations(arm, goals=[[0.1, 0.2]])
    with pytest.raises(LfdPsoError, match="increasing"):
        min_jerk([0.0], [1.0], [0.0, 0.0])
    with pytest.raises(LfdPsoError, match="no goal grid"):
        goal_grid("kuka")
