"""The episodes of ``bench_reactive.py``: robots, scenarios, a recording wrapper and the limits' count.

* :data:`ARMS`: per robot, the controller rate, the margin and the spheres' radii;
* :func:`make_episode`: a query uniform in the robot's demonstration box and 1-2 spheres crossing the LfD
  end-effector path (``sim.crossing_spheres``), seeded by (seed, i) only;
* :func:`make_scenario`: the same episode, then the wrong predictions of #33 (``turn``, ``accel-walk``) or a sphere
  sent at the arm resting at its goal (``at-rest``);
* :class:`Recorder`: any controller, keeping the spacing of the commands it returned;
* :func:`executed_over_limits`: samples of the executed motion over the robot's own velocity or acceleration limits,
  by finite differences of the executed 2 ms samples (the tolerance is derived there).
"""

from __future__ import annotations

import dataclasses

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.planning.online_timing import timed_lfd
from lfdpso_pin.reactive import Motion
from lfdpso_pin.sim import ArmChecker, MovingSphere, crossing_spheres

SCENARIOS = ("constant", "turn", "accel-walk", "at-rest")


@dataclasses.dataclass(frozen=True)
class Arm:
    """A robot of the benchmark: name, controller rate (Hz), r_safe (m, None: the planner's default), radii (m)."""

    name: str
    rate: float
    r_safe: float | None
    radius: tuple


ARMS = {
    "panda": Arm("panda", 20.0, 0.01, (0.03, 0.06)),
    # The paper's 3-joint arm is about 4x smaller than the Panda: its spheres and margin are scaled down.
    "paper-arm": Arm("paper-arm", 50.0, None, (0.01, 0.02)),
}


def make_episode(robot, mpg, arm: Arm, speed, i, seed):
    """Query and crossing spheres of episode i at a speed; depends only on (seed, i) (the same for every speed)."""
    rng = np.random.default_rng([seed, i])
    for _ in range(50):  # a query whose goal pose some track passes after the LfD's end is drawn again
        query = rng.uniform(*C.query_box(robot))
        t, q, _ = C.lfd(robot, mpg, query)
        t, q, _ = timed_lfd(t, q, robot.limits)  # as ReactivePlanner follows it: spheres cross it when the arm does
        n = int(rng.integers(1, 3))
        try:
            spheres = crossing_spheres(robot, t, q, rng, n=n, speed=speed, radius=arm.radius, t_max=4 * float(t[-1]))
        except LfdPsoError:
            continue
        return query, spheres, float(t[-1])
    raise RuntimeError(f"no episode {i} at {speed} m/s")


def _rotate(v, rng, lo_deg=60.0, hi_deg=120.0):
    """``v`` turned by a random angle in [lo, hi] degrees about a random axis perpendicular to it."""
    u = v / np.linalg.norm(v)
    w = rng.standard_normal(3)
    w -= (w @ u) * u
    w /= np.linalg.norm(w)
    ang = np.deg2rad(rng.uniform(lo_deg, hi_deg))
    return np.linalg.norm(v) * (np.cos(ang) * u + np.sin(ang) * w)


def _fixed_links(robot, radius) -> ArmChecker:
    """A checker of the links no joint but the first moves (the base, the first link), for at-rest tracks."""
    keep = [g for g in robot.collision_model.geometryObjects if g.parentJoint <= 1]
    chk = ArmChecker(robot, [radius])
    drop = {g.name for g in robot.collision_model.geometryObjects} - {g.name for g in keep}
    for p in list(chk.gm.collisionPairs):
        if chk.gm.geometryObjects[p.first].name in drop:
            chk.gm.removeCollisionPair(p)
    chk.gd = chk.gm.createData()
    return chk


def make_scenario(robot, mpg, arm: Arm, kind, speed, i, seed):
    """Episode i of a scenario: the crossing spheres of :func:`make_episode`, then

    ``constant``: as they are (the prediction is right);
    ``turn``: each turns once by 60-120 deg at a time uniform over the LfD;
    ``accel-walk``: a random walk of |a| = 1 m/s^2 (held 0.1 s, speeds within 0.05-0.3 m/s);
    ``at-rest``: one sphere of the arm's radii, static 12-20 cm from the TCP point of the arm's goal pose (and 6 cm
    or more off the arm there) until 0.5 s after the LfD's end, then sent at that point from a random direction;
    the episode ends 1 s after it reaches the point. A track that passes within 2 cm of the base or of the first
    link (which no joint, or only the first, moves: a hit there has no escape) is drawn again.

    Returns (query, spheres, T, t_max); at rest, the sphere sets off at ``T + 0.5``."""
    query, spheres, T = make_episode(robot, mpg, arm, speed, i, seed)
    rng = np.random.default_rng([seed, i, 33])
    if kind == "turn":
        spheres = [
            dataclasses.replace(s, turn=(float(rng.uniform(0.0, T)), tuple(_rotate(np.array(s.velocity), rng))))
            for s in spheres
        ]
    elif kind == "accel-walk":
        spheres = [dataclasses.replace(s, accel_walk=1.0, speed_range=(0.05, 0.3)) for s in spheres]
    elif kind == "at-rest":
        t, q, _ = C.lfd(robot, mpg, query)
        q_goal = robot.configuration(q[-1:])
        tcp = robot.fk_batch(q[-1:])[0]
        r = float(rng.uniform(*arm.radius))
        t_go = T + 0.5  # the arm has arrived and rests; then the sphere sets off at its TCP
        chk, fixed = ArmChecker(robot, [r]), _fixed_links(robot, r)
        for _ in range(200):
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            d0 = float(rng.uniform(0.12, 0.2))  # m from the TCP point while it waits: the arm may arrive
            p0 = tcp - u * (r + d0)
            # At rest, the sphere is more than its growth (45 mm at 1 m/s^2) off the arm.
            if chk.distances(q_goal, p0[None, None])[0] <= 0.06:
                continue
            P = p0 + np.linspace(0.0, 2 * (r + d0), 60)[:, None] * u  # its way to the TCP and as far again
            if fixed.distances(np.repeat(q_goal, len(P), 0), P[:, None]).min() > 0.02:
                break
        spheres = [MovingSphere(tuple(p0), r, (0.0, 0.0, 0.0), turn=(t_go, tuple(speed * u)))]
        return query, spheres, T, t_go + (r + d0) / speed + 1.0
    return query, spheres, T, 4 * T


class Recorder:
    """A controller (ours or a peer) whose returned motions' sample spacing is kept (for the limits' check)."""

    def __init__(self, controller):
        self.controller, self.spacing, self.errors = controller, 0.0, []

    def __getattr__(self, name):  # q_lfd_, t_lfd_: what the simulator reads for the page's ghost
        return getattr(self.controller, name)

    def _keep(self, m):
        moving = np.any(np.diff(np.asarray(m.q), axis=0) != 0, axis=1)  # a hold's spacing does not matter
        dts = np.diff(np.asarray(m.t))[moving]
        self.spacing = max(self.spacing, float(dts.max(initial=0.0)))
        return m

    def start(self, *a, **k):
        return self._keep(self.controller.start(*a, **k))

    def update(self, t, q_now, *a, **k):
        """The controller's update; one that raises (a bad input of its own making) holds the arm where it is."""
        try:
            return self._keep(self.controller.update(t, q_now, *a, **k))
        except LfdPsoError as e:  # counted (``errors``) and said in the table; the episode goes on, held
            self.errors.append(f"{t:.3f} s: {e}")
            q = np.asarray(q_now, dtype=float)[None]
            return Motion(t=np.array([t]), q=q, phase=np.zeros(1), status="stop", t_commit=float(t), duration=np.inf)


def executed_over_limits(robot, ep, spacing) -> tuple[int, int]:
    """(samples over a limit, samples) of the executed motion, against the robot's own limits (``robot.limits``).

    By finite differences of the executed samples (every ``dt`` = 2 ms), sample k is over when

    * its first difference ``(q[k+1] - q[k]) / dt`` is over the velocity limit: the first difference of a motion
      whose velocity stays within the limit is the velocity at some instant of the step (mean value theorem), so
      the only tolerance is the rounding of the positions, ``4 eps (|q| + 1) / dt``;
    * or its second difference over ``H`` (``(q[k+m] - 2 q[k] + q[k-m]) / H^2``, ``H = m dt``, the smallest ``m``
      with ``H >= 2 h``) is over the acceleration limit ``a`` times ``1 + h^2 / (2 H^2)`` (<= 1.125), where ``h`` is
      the largest sample spacing of the commands the controller returned (the arm moves linearly between them,
      ``Motion.at``): the second difference of a motion whose acceleration stays within ``a`` is within it (the
      mean value theorem again), and the linear interpolation of such a motion at spacing ``h`` is off it by at
      most ``a h^2 / 8``, which moves a second difference over ``H`` by at most ``a h^2 / (2 H^2)``. A second
      difference over 2 ms would flag every corner of a linear interpolation at 10 ms (by ``h / dt`` = 5x).
    """
    Q = robot.angles(ep.q)
    dt = float(ep.t[1] - ep.t[0])
    v_lim, a_lim = np.asarray(robot.limits.velocity), np.asarray(robot.limits.acceleration)
    rnd = 4 * np.finfo(float).eps * (np.abs(Q).max() + 1.0)
    bad = np.zeros(len(Q), bool)
    bad[:-1] |= (np.abs(np.diff(Q, axis=0)) > v_lim * dt + rnd).any(axis=1)
    m = max(int(np.ceil(2 * max(spacing, dt) / dt - 1e-9)), 1)
    H = m * dt
    h = max(spacing, dt)
    if len(Q) > 2 * m:
        d2 = Q[2 * m :] - 2 * Q[m:-m] + Q[: -2 * m]
        bad[m:-m] |= (np.abs(d2) > a_lim * (1 + h * h / (2 * H * H)) * H * H + 4 * rnd).any(axis=1)
    return int(bad.sum()), len(Q)


def episode_row(ep, T, over, n, t_go=None, errors=0) -> dict:
    """The figures of one episode; latency of the updates while the arm is on its way (after arrival they hold).

    ``t_go``: when an at-rest sphere sets off; ``arrived``: the arm had reached its goal by then."""
    moving = np.asarray(ep.call_times[1:]) < (ep.t_reached if ep.reached else np.inf)
    return dict(
        arrived=bool(ep.reached and t_go is not None and ep.t_reached <= t_go),
        errors=errors,
        collided=ep.collided,
        reached=ep.reached,
        stops=ep.stops,
        evasions=ep.evasions,
        jump=ep.max_jump,
        cpu=np.asarray(ep.cpu[1:])[moving].tolist(),
        start_cpu=ep.cpu[0],
        over=over,
        samples=n,
        T=T,
    )
