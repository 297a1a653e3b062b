"""The peers of ``bench_reactive.py``: controllers with ReactivePlanner's ``start``/``update`` interface.

* :class:`CouplingController`: ``movement_primitives``' 3-D DMP fitted to the LfD end-effector path (20 weights
  per dimension), stepped online (dt 10 ms) with one ``CouplingTermObstacleAvoidance3D`` per sphere centre (its
  defaults), the centres updated at every call; joint angles by IK of each stepped point (warm-started). It sees
  points and the end effector only.
* :class:`ScratchController`: ``LfdPsoPlanner(space="joint")`` from scratch at every call, around the spheres where
  they are now (no prediction), the LfD rolled out from the current configuration; a plan that is not
  collision-free is not executed (the arm holds).
* :class:`OmplController`: ``harness.OmplBaseline`` (RRT-Connect, simplify, a minimum-jerk time law over the LfD's
  duration) from the current configuration to the LfD's goal configuration, validity
  ``CollisionScene.in_collision(margin=r_safe)``, around the spheres where they are now; a failed plan holds.
"""

from __future__ import annotations

import warnings

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.collision import CollisionScene
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.reactive import Motion


def _motion(t, q, status="clear"):
    t = np.asarray(t, dtype=float)
    return Motion(
        t=t, q=np.asarray(q, dtype=float), phase=t - t[0], status=status, t_commit=float(t[0]), duration=np.inf
    )


def _hold(t, q):
    return _motion([t], np.asarray(q)[None], "stop")


class CouplingController:
    """movement_primitives' DMP with the obstacle coupling term, stepped online on the end-effector path."""

    def __init__(self, robot, mpg, r_safe, rate, dt=0.01):
        self.robot, self.mpg, self.dt, self.rate = robot, mpg, dt, rate  # it sees points: no r_safe

    def start(self, goal, start, obstacles, velocities):
        from movement_primitives.dmp import DMP

        t, q, ee = C.lfd(self.robot, self.mpg, goal)
        self.t_lfd_, self.q_lfd_ = t, self.robot.configuration(q)
        self.dmp = DMP(n_dims=3, execution_time=float(t[-1]), dt=self.dt, n_weights_per_dim=20)
        self.dmp.imitate(t, ee)
        self.dmp.configure(start_y=ee[0], goal_y=ee[-1])
        self.y, self.yd = ee[0].copy(), np.zeros(3)
        self.q, self.t_dmp = q[0].copy(), 0.0
        return self._advance(0.0, obstacles)

    def _advance(self, t, obstacles):
        """Step the DMP two periods ahead from its state; keep the state at one period for the next call."""
        from bench_coupling import SummedCoupling
        from movement_primitives.dmp import CouplingTermObstacleAvoidance3D

        term = SummedCoupling(CouplingTermObstacleAvoidance3D(np.asarray(o.center)) for o in obstacles)
        n_period = int(round(1 / self.rate / self.dt))
        ts, ys = [t], []
        y, yd = self.y, self.yd
        saved = None
        for k in range(2 * n_period):
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                y, yd = self.dmp.step(y, yd, coupling_term=term)
            ys.append(y.copy())
            ts.append(t + (k + 1) * self.dt)
            if k == n_period - 1:
                saved = (y.copy(), yd.copy(), self.dmp.t, self.dmp.current_y.copy(), self.dmp.current_yd.copy())
        # Rewind the DMP to one period ahead: the next call continues from there.
        self.y, self.yd = saved[0], saved[1]
        self.dmp.t, self.dmp.current_y, self.dmp.current_yd = saved[2], saved[3], saved[4]
        q0 = self.robot.configuration(self.q[None])[0]
        if not np.all(np.isfinite(ys)):
            return _hold(t, q0)
        Q, _ = self.robot.ik_path(np.array(ys), q0, strict=False)
        self.q = Q[n_period - 1]
        return _motion(ts, self.robot.configuration(np.vstack([self.robot.angles(q0[None]), Q])))

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._advance(t, obstacles)


class _FromHere:
    """The generalizer, rolled out from a given start (the planner takes anything with ``predict``)."""

    def __init__(self, mpg, y0):
        self.mpg, self.y0 = mpg, y0
        self.n_joints_ = mpg.n_joints_

    def predict(self, query):
        return self.mpg.predict(query, y0=self.y0)


class ScratchController:
    """LfdPsoPlanner from scratch at every call, around the spheres where they are now."""

    def __init__(self, robot, mpg, r_safe, rate):
        self.robot, self.mpg, self.r_safe = robot, mpg, r_safe

    def start(self, goal, start, obstacles, velocities):
        self.goal = goal
        t, q, _ = C.lfd(self.robot, self.mpg, goal)
        self.t_lfd_, self.q_lfd_ = t, self.robot.configuration(q)
        return self._plan(0.0, None, obstacles)

    def _plan(self, t, q_now, obstacles):
        y0 = None if q_now is None else self.robot.angles(q_now)
        try:
            pl = LfdPsoPlanner(self.robot, _FromHere(self.mpg, y0), obstacles, space="joint", r_safe=self.r_safe)
            plan = pl.plan(self.goal)
        except LfdPsoError:  # e.g. the arm already within R_safe of a sphere
            return _hold(t, q_now if q_now is not None else self.q_lfd_[0])
        if not plan.collision_free:
            return _hold(t, plan.q[0])
        return _motion(t + plan.t, plan.q)

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._plan(t, q_now, obstacles)


class OmplController:
    """OMPL RRT-Connect from scratch at every call (harness.OmplBaseline), to the LfD's goal configuration."""

    def __init__(self, robot, mpg, r_safe, rate, timeout=1.0):
        self.robot, self.mpg, self.r_safe, self.timeout = robot, mpg, r_safe, timeout

    def start(self, goal, start, obstacles, velocities):
        t, q, _ = C.lfd(self.robot, self.mpg, goal)
        self.t_lfd, self.q_goal = t, q[-1]
        self.t_lfd_, self.q_lfd_ = t, self.robot.configuration(q)
        return self._plan(0.0, q[0], obstacles)

    def _plan(self, t, q_now, obstacles):
        scene = CollisionScene(self.robot, obstacles, r_safe=self.r_safe)
        if scene.in_collision(q_now, margin=self.r_safe):
            return _hold(t, q_now)
        from bench_planners import resample_min_jerk

        # harness.OmplBaseline: bench_planners' OMPL as its users run it (RRT-Connect, simplify, validity by one
        # C++ call with security_margin R_safe), its path timed by a minimum-jerk law over the LfD's duration.
        V, _, _ = C.OmplBaseline(self.robot, obstacles, self.r_safe).plan(q_now, self.q_goal, timeout=self.timeout)
        if V is None:
            return _hold(t, q_now)
        return _motion(t + self.t_lfd, self.robot.configuration(resample_min_jerk(V, self.t_lfd)))

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._plan(t, self.robot.angles(q_now), obstacles)
