"""A simulated clock for online planners: the robot executes the latest motion while spheres move.

:func:`simulate` runs one episode. The robot executes the motion it was last given (linear joint
interpolation, :meth:`~lfdpso_pin.reactive.Motion.at`); the spheres move on their true tracks
(:class:`MovingSphere`: constant velocity, or a seeded random walk); the controller is called at a
fixed rate with the arm's configuration and the spheres' current positions and velocities, and its
new motion takes over only after the controller's measured latency (wall or CPU time, or the time of
the controller's own ``clock``: a deterministic clock makes the whole episode deterministic). A
controller is anything with the :class:`~lfdpso_pin.reactive.ReactivePlanner` methods
``start(goal, start, obstacles, velocities)`` and ``update(t, q_now, obstacles, velocities,
budget_s)``, returning objects with ``at(t)`` and ``status``.

What an episode records (:class:`Episode`) is measured independently of every planner: the
executed motion, sampled every ``dt``, against the spheres' *true* positions at the same instants,
with exact Coal distances between every link and every sphere (a Pinocchio geometry model of its
own); goal reached and when; latency per call (median, 95th percentile); stops; the largest jump
of the commanded configuration at a switch to a new motion; and, for a collision, whether it was
unavoidable by a checkable rule (:func:`classify_hit`: the sphere closed in on the contact point
faster than the joints could move it away within their velocity limits, over the last reaction
time), so that such hits are reported apart, not hidden.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.collision import CollisionScene
from ..world.obstacles import Sphere
from .tracks import MAX_SPEED, check_speeds

__all__ = ["MovingSphere", "Episode", "simulate", "crossing_spheres", "ArmChecker", "classify_hit"]


@dataclass(frozen=True)
class MovingSphere:
    """A sphere's true motion: ``center(t) = center + velocity t``, plus a random walk of the velocity.

    Parameters
    ----------
    center : (3,) position at t = 0, m
    radius : float, m
    velocity : (3,) m/s
    walk : float, default 0
        Random walk of the velocity, m/s per sqrt(s) (each ``dt`` adds N(0, walk^2 dt) per axis),
        with the speed kept within ``speed_range``.
    speed_range : (float, float)
        Bounds of the speed under a random walk, m/s.
    turn : (float, (3,)), optional
        ``(time, velocity)``: at that time (s) the velocity becomes the given one (a sphere that turns).
    accel_walk : float, default 0
        A random walk of bounded acceleration instead: every 0.1 s a new acceleration of this norm
        (m/s^2) in a random direction, the speed kept within ``speed_range`` (its acceleration
        never exceeds ``accel_walk``: what :class:`~lfdpso_pin.reactive.ObstacleTrack` bounds).
    """

    center: tuple
    radius: float
    velocity: tuple
    walk: float = 0.0
    speed_range: tuple = (0.05, 0.3)
    turn: tuple | None = None
    accel_walk: float = 0.0

    #: How long each acceleration of a bounded-acceleration walk is held, s.
    ACCEL_HOLD = 0.1

    def __post_init__(self):
        # Bad tracks are refused here, before an episode does any work (#33): finite, bounded, in SI units.
        as_array(self.center, "MovingSphere.center (m)", (3,))
        check_speeds(as_array(self.velocity, "MovingSphere.velocity (m/s)", (3,)), "MovingSphere.velocity")
        check_positive(self.radius, "MovingSphere.radius (m)")
        check_positive(self.walk, "MovingSphere.walk (m/s per sqrt(s))", minimum=0.0, maximum=MAX_SPEED)
        lo, hi = (check_positive(x, "MovingSphere.speed_range (m/s)", minimum=0.0) for x in self.speed_range)
        if not lo <= hi <= MAX_SPEED:
            raise LfdPsoError(f"MovingSphere.speed_range must be (low, high) with low <= high <= {MAX_SPEED:g} m/s")
        if self.turn is not None:
            if len(self.turn) != 2:
                raise LfdPsoError("MovingSphere.turn must be (time, velocity)")
            check_positive(self.turn[0], "MovingSphere.turn time (s)", minimum=0.0)
            check_speeds(as_array(self.turn[1], "MovingSphere.turn velocity (m/s)", (3,)), "MovingSphere.turn")
        check_positive(self.accel_walk, "MovingSphere.accel_walk (m/s^2)", minimum=0.0, maximum=1e4)

    def track(self, times, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (T, 3) at ``times`` (increasing, from 0), seeded by ``rng``."""
        times = np.asarray(times, dtype=float)
        c, v = np.array(self.center, dtype=float), np.array(self.velocity, dtype=float)
        if self.turn is not None:
            t_turn, v2 = float(self.turn[0]), np.array(self.turn[1], dtype=float)
            after = times > t_turn
            P = c + np.minimum(times, t_turn)[:, None] * v + np.maximum(times - t_turn, 0.0)[:, None] * v2
            return P, np.where(after[:, None], v2, v)
        if self.accel_walk > 0:
            return self._accel_track(times, rng, c, v)
        if self.walk == 0:
            return c + times[:, None] * v, np.repeat(v[None], len(times), axis=0)
        P, Vs = np.empty((len(times), 3)), np.empty((len(times), 3))
        prev = 0.0
        lo, hi = self.speed_range
        for k, tk in enumerate(times):
            h = tk - prev
            if self.walk > 0 and h > 0:
                v = v + rng.normal(0.0, self.walk * np.sqrt(h), 3)
                s = np.linalg.norm(v)
                if s > 0:
                    v *= np.clip(s, lo, hi) / s
            c = c + v * h
            P[k], Vs[k], prev = c, v, tk
        return P, Vs

    def _accel_track(self, times, rng, c, v):
        """The bounded-acceleration walk: exact integration of piecewise-constant accelerations."""
        lo, hi = self.speed_range
        P, Vs = np.empty((len(times), 3)), np.empty((len(times), 3))
        a, next_change, prev = np.zeros(3), 0.0, 0.0
        for k, tk in enumerate(times):
            h = tk - prev
            if h > 0:
                v_new = v + a * h
                s = np.linalg.norm(v_new)
                if not lo <= s <= hi:  # the speed kept in range: the acceleration's component along v dropped
                    a_perp = a - (a @ v) / max(v @ v, 1e-300) * v
                    v_new = v + a_perp * h
                    v_new *= np.clip(np.linalg.norm(v_new), lo, hi) / max(np.linalg.norm(v_new), 1e-300)
                c = c + 0.5 * (v + v_new) * h
                v = v_new
            if tk >= next_change - 1e-12:
                u = rng.standard_normal(3)
                a = self.accel_walk * u / np.linalg.norm(u)
                next_change = tk + self.ACCEL_HOLD
            P[k], Vs[k], prev = c, v, tk
        return P, Vs


class ArmChecker:
    """Exact whole-arm distances to spheres anywhere: the robot's links and one sphere per obstacle.

    Independent of the planners: a Pinocchio geometry model of its own, whose spheres are moved
    by setting their placements before each query (Coal's ``computeDistances``, every pair).
    """

    def __init__(self, robot, radii):
        gm = pin.GeometryModel()
        for go in robot.collision_model.geometryObjects:
            if not go.disableCollision:
                gm.addGeometryObject(go.copy())
        n = len(gm.geometryObjects)
        self.ids = [
            gm.addGeometryObject(pin.GeometryObject(f"sphere_{k}", 0, 0, pin.SE3.Identity(), coal.Sphere(float(r))))
            for k, r in enumerate(radii)
        ]
        for oid in self.ids:
            for g in range(n):
                gm.addCollisionPair(pin.CollisionPair(g, oid))
        self.gm, self.gd = gm, gm.createData()
        self.robot = robot
        self.radii = np.array(radii, dtype=float)
        self.model, self.data = robot.model, robot.model.createData()

    def set_radii(self, radii) -> None:
        """Give the spheres new radii (m)."""
        for oid, r in zip(self.ids, radii):
            self.gm.geometryObjects[oid].geometry = coal.Sphere(float(r))
        self.radii = np.array(radii, dtype=float)

    def contact(self, q, centers, o: int):
        """The arm's point nearest sphere ``o`` at ``q`` (centres (O, 3)): ``(link name, point (3,), joint id)``."""
        gos = self.gm.geometryObjects
        for k, oid in enumerate(self.ids):
            gos[oid].placement = pin.SE3(np.eye(3), np.asarray(centers[k], dtype=float))
        pin.computeDistances(self.model, self.data, self.gm, self.gd, q)
        best = None
        for i, pair in enumerate(self.gm.collisionPairs):
            if pair.second == self.ids[o]:
                r = self.gd.distanceResults[i]
                if best is None or r.min_distance < best[0]:
                    best = (r.min_distance, pair.first, np.array(r.getNearestPoint1()))
        go = gos[best[1]]
        return go.name, best[2], int(go.parentJoint)

    def escape_speed(self, q, point, joint: int, direction, v_max) -> float:
        """The fastest the arm can move ``point`` (on the body of ``joint``) along the unit ``direction``
        with every joint within ``v_max`` (rad/s): ``sum_j |direction . J_j(point)| v_max_j``, m/s."""
        if joint == 0:  # a body fixed to the world: no joint moves it
            return 0.0
        pin.computeJointJacobians(self.model, self.data, q)
        J = pin.getJointJacobian(self.model, self.data, joint, pin.LOCAL_WORLD_ALIGNED)
        arm = np.asarray(point, dtype=float) - self.data.oMi[joint].translation
        Jp = J[:3] - np.cross(arm, J[3:].T).T  # v_point = v_joint + w x arm
        return float(np.abs(np.asarray(direction, dtype=float) @ Jp) @ np.asarray(v_max, dtype=float))

    def distances(self, Q, centers) -> np.ndarray:
        """Smallest signed distance from the arm to any sphere, per configuration: Q (K, nq), centers (K, O, 3).

        Infinite where there are no spheres (the obstacle-free baseline)."""
        out = np.full(len(Q), np.inf)
        if not self.ids:
            return out
        gos = self.gm.geometryObjects
        for k, q in enumerate(Q):
            for o, oid in enumerate(self.ids):
                gos[oid].placement = pin.SE3(np.eye(3), centers[k, o])
            # computeDistances returns the index of the closest pair: one read instead of one per pair.
            i = pin.computeDistances(self.model, self.data, self.gm, self.gd, q)
            out[k] = self.gd.distanceResults[i].min_distance
        return out


@dataclass
class Episode:
    """The record of one simulated episode (see the module notes).

    Attributes
    ----------
    t, q : ndarray
        Sample times (K,) and executed configurations (K, nq).
    centers : ndarray, (K, O, 3)
        The spheres' true centres; ``radii`` (O,).
    distance : ndarray, (K,)
        Exact smallest distance from the arm to the spheres, m.
    collided : bool
        Some sample has ``distance < 0``.
    certified : bool
        ``distance.min() > swept / 2``: no point of the arm and no sphere moves more than ``swept``
        between two samples, so the continuous motion is clear too (only meaningful when clear).
    reached, t_reached
        The end effector within ``goal_tol`` of the goal, and the first time it is.
    latency, cpu : list of float
        Per controller call (``start`` first): wall and CPU seconds.
    call_times : list of float
        Simulated time of every call (``start`` at 0).
    stops : int
        Calls whose motion had ``status == "stop"``.
    max_jump : float
        Largest joint-space jump (rad, max over joints) of the command at a switch to a new motion.
    q_lfd, t_lfd : ndarray or None
        The controller's LfD motion (its ``q_lfd_``, ``t_lfd_``), for the viewer's ghost.
    statuses : list of str
        Status of every call's motion.
    evasions : int
        Calls whose motion had ``status == "evade"``.
    hit : dict or None
        The collision's classification (:func:`classify_hit`, the reaction time two control periods:
        one to see the change, one for the call's latency); None when it did not collide.
    """

    t: np.ndarray
    q: np.ndarray
    centers: np.ndarray
    radii: np.ndarray
    distance: np.ndarray
    collided: bool
    certified: bool
    swept: float
    reached: bool
    t_reached: float | None
    latency: list
    cpu: list
    call_times: list
    stops: int
    max_jump: float
    q_lfd: np.ndarray | None = None
    t_lfd: np.ndarray | None = None
    statuses: list = field(default_factory=list)
    evasions: int = 0
    hit: dict | None = None

    @property
    def unavoidable(self) -> bool:
        """It collided, and the hit was unavoidable by :func:`classify_hit`'s rule (reported apart)."""
        return bool(self.hit and self.hit["unavoidable"])

    @property
    def min_distance(self) -> float:
        return float(self.distance.min())

    def latency_stats(self) -> dict:
        """Median and 95th percentile of the wall and CPU latency per call, s."""
        lat, cpu = np.asarray(self.latency[1:] or [np.nan]), np.asarray(self.cpu[1:] or [np.nan])
        return dict(
            median=float(np.median(lat)),
            p95=float(np.percentile(lat, 95)),
            cpu_median=float(np.median(cpu)),
            cpu_p95=float(np.percentile(cpu, 95)),
        )


def classify_hit(robot, radii, times, Q, centers, vels, distance, reaction_s: float) -> dict | None:
    """Whether a collision of an episode was unavoidable, by a checkable rule; None when it did not collide.

    The first sample inside a sphere, its sphere ``o`` and the arm's point ``p`` nearest it (its link).
    At every sample of the ``reaction_s`` before that one, and at it, every ``10 ms``: the sphere's
    approach speed to that point, ``u = -n . v_o`` (``n`` the unit vector from ``p`` to the sphere's
    centre, ``v_o`` its true velocity), and the fastest the joints can move ``p`` away along ``n``
    within their velocity limits (:meth:`ArmChecker.escape_speed`; 0 for a link no joint moves). The hit
    is **unavoidable** when ``u`` exceeds it at every one of those samples: over the last reaction time
    the sphere closed in on the contact point faster than any motion within the limits could move it
    away. (Velocity limits only: the acceleration limits make escapes slower still, so the rule counts
    fewer hits unavoidable than there are.)

    Returns
    -------
    dict
        ``unavoidable``, ``link``, ``t_hit``, ``sphere``, and the worst margin ``escape - approach``
        (m/s) over the samples (negative when unavoidable).
    """
    inside = np.flatnonzero(distance < 0)
    if inside.size == 0:
        return None
    k_hit = int(inside[0])
    ones = [ArmChecker(robot, [r]) for r in radii]
    gaps = [one.distances(Q[k_hit : k_hit + 1], centers[k_hit : k_hit + 1, [o]])[0] for o, one in enumerate(ones)]
    o = int(np.argmin(gaps))
    one = ones[o]
    t_hit = float(times[k_hit])
    ks = np.flatnonzero((times >= t_hit - reaction_s - 1e-12) & (times <= t_hit + 1e-12))
    step = max(int(round(0.01 / max(times[1] - times[0], 1e-12))), 1) if len(times) > 1 else 1
    ks = np.unique(np.r_[ks[::-1][::step], k_hit])
    link, margin = None, np.inf
    for k in ks:
        name, p, joint = one.contact(Q[k], centers[k, [o]], 0)
        n = centers[k, o] - p
        n /= max(np.linalg.norm(n), 1e-12)
        approach = -float(n @ vels[k, o])
        escape = one.escape_speed(Q[k], p, joint, n, robot.limits.velocity)
        margin = min(margin, escape - approach)
        link = name if k == k_hit else link
    return dict(unavoidable=bool(margin < 0), link=link, t_hit=t_hit, sphere=o, margin_m_s=float(margin))


def crossing_spheres(robot, t_lfd, q_lfd, rng, *, n=1, speed=0.1, radius=(0.03, 0.06), t_max=None, clearance=0.02):
    """Spheres that cross the LfD end-effector path, on constant-velocity tracks.

    Each sphere passes through the end-effector point of a random waypoint (20-80 % of the path)
    at that waypoint's time, moving across the path (perpendicular to its tangent) at ``speed``.
    Tracks that come within ``clearance`` of the arm at the start configuration at t = 0, or of
    the arm at the goal configuration after the LfD's end (up to ``t_max``), are drawn again: the
    start is feasible, and an arm that has arrived in time is never hit.

    Returns
    -------
    list of MovingSphere
    """
    t_max = 3 * float(t_lfd[-1]) if t_max is None else t_max
    ee = robot.fk_batch(q_lfd)
    N = len(ee)
    out = []
    ts = np.linspace(0.0, t_max, 80)
    chk = ArmChecker(robot, [1.0])
    for _ in range(500):
        if len(out) == n:
            break
        k = int(rng.integers(int(0.2 * N), int(0.8 * N)))
        tangent = ee[min(k + 1, N - 1)] - ee[max(k - 1, 0)]
        tangent /= np.linalg.norm(tangent)
        u = rng.standard_normal(3)
        u -= (u @ tangent) * tangent
        u /= np.linalg.norm(u)
        r = float(rng.uniform(*radius))
        v = speed * u
        s = MovingSphere(tuple(ee[k] - v * t_lfd[k]), r, tuple(v))
        P, _ = s.track(ts, rng)
        chk.set_radii([r])
        after = ts >= t_lfd[-1]
        d_start = chk.distances(robot.configuration(q_lfd[:1]), P[:1, None])
        d_goal = chk.distances(np.repeat(robot.configuration(q_lfd[-1:]), after.sum(), 0), P[after, None])
        if min(d_start.min(), d_goal.min(initial=np.inf)) > clearance:
            out.append(s)
    if len(out) < n:
        raise LfdPsoError(f"could not place {n} crossing sphere(s) clear of the start and goal poses")
    return out


def simulate(
    controller,
    robot,
    goal,
    spheres,
    *,
    start=None,
    rate_hz: float = 20.0,
    budget_s: float | None = None,
    dt: float = 0.002,
    t_max: float = 2.0,
    goal_tol: float = 0.01,
    latency: str = "cpu",
    seed: int = 0,
) -> Episode:
    """Run one episode (see the module notes).

    Parameters
    ----------
    controller : object with ``start`` and ``update``
    robot : Robot
    goal : (3,) goal point, m
    spheres : list of MovingSphere
    start : (nq,), optional
        Start configuration (the controller's default when None).
    rate_hz : float, default 20
        Calls per second; the budget of each call is one period unless ``budget_s`` is given.
    dt : float, default 0.002
        Sampling of the executed motion and of its independent check, s.
    t_max : float, default 2.0
        Length of the episode, s.
    goal_tol : float, default 0.01
        Goal reached when the end effector is within this distance of ``goal``, m.
    latency : {"cpu", "wall", "clock"}
        Which measured latency delays each new motion: the CPU time of the call (what an idle
        machine takes; the default on a shared machine), its wall time, or the time of the
        controller's own ``clock`` attribute (the clock its budget is kept on: with a deterministic
        clock, the episode is deterministic; with a fake clock and a real latency, it is not: a call the
        controller counts as 50 ms may take 100 ms of CPU, and its motion takes over later than planned).
    seed : int
        Seeds the spheres' random walks.
    """
    if latency not in ("cpu", "wall", "clock"):
        raise LfdPsoError(f"latency must be 'cpu', 'wall' or 'clock', got {latency!r}")
    if latency == "clock" and not callable(getattr(controller, "clock", None)):
        raise LfdPsoError("latency='clock' needs a controller with a callable clock attribute")
    period = 1.0 / float(check_positive(rate_hz, "rate_hz"))
    budget_s = period if budget_s is None else float(check_positive(budget_s, "budget_s"))
    dt = float(check_positive(dt, "dt"))
    t_max = float(check_positive(t_max, "t_max (s)"))
    if t_max / dt > 1e7:
        raise LfdPsoError(f"t_max / dt = {t_max / dt:.3g} samples: at most 1e7 (raise dt or lower t_max)")
    goal = as_array(goal, "goal", (3,))
    spheres = list(spheres)
    for k, s in enumerate(spheres):
        if not isinstance(s, MovingSphere):
            raise LfdPsoError(f"spheres[{k}] must be a sim.MovingSphere, got {type(s).__name__}")
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, t_max + 0.5 * dt, dt)
    tracks = [s.track(times, rng) for s in spheres]
    centers = np.zeros((len(times), len(spheres), 3))  # no spheres: the obstacle-free baseline
    vels = np.zeros_like(centers)
    for o, (p, v) in enumerate(tracks):
        centers[:, o], vels[:, o] = p, v
    radii = np.array([s.radius for s in spheres], dtype=float)

    def world(k):
        return [Sphere(centers[k, o], radii[o]) for o in range(len(spheres))], vels[k]

    lat, cpu, statuses, calls = [], [], [], [0.0]
    obs, vel = world(0)
    w0, c0 = time.perf_counter(), time.process_time()
    motion = controller.start(goal, start, obs, vel)
    lat.append(time.perf_counter() - w0), cpu.append(time.process_time() - c0)
    statuses.append(motion.status)
    pending = []  # (time it takes over, motion)
    active = motion
    q_exec = np.empty((len(times), robot.nq))
    next_call, max_jump = period, 0.0
    q_lfd = getattr(controller, "q_lfd_", None)  # the LfD motion, for the viewer's ghost
    t_lfd = getattr(controller, "t_lfd_", None)
    for k, tk in enumerate(times):
        while pending and pending[0][0] <= tk + 1e-12:
            ts, new = pending.pop(0)
            max_jump = max(max_jump, float(np.abs(new.at(ts) - active.at(ts)).max()))
            active = new
        q_exec[k] = active.at(tk)
        if tk >= next_call - 1e-12:
            obs, vel = world(k)
            w0, c0 = time.perf_counter(), time.process_time()
            k0 = controller.clock() if latency == "clock" else 0.0
            new = controller.update(tk, q_exec[k], obs, vel, budget_s)
            calls.append(float(tk))
            took = controller.clock() - k0 if latency == "clock" else None
            w, c = time.perf_counter() - w0, time.process_time() - c0
            lat.append(w), cpu.append(c)
            statuses.append(new.status)
            took = {"cpu": c, "wall": w}.get(latency, took)
            pending.append((tk + took, new))
            next_call = tk + max(period, period * np.ceil(took / period - 1e-9))
    checker = ArmChecker(robot, radii)
    dist = checker.distances(q_exec, centers)
    ee = robot.fk_batch(q_exec)
    err = np.linalg.norm(ee - goal, axis=1)
    near = np.flatnonzero(err <= goal_tol)
    reach = CollisionScene(robot, [], r_safe=1.0).swept_bound(robot.angles(q_exec)) if len(times) > 1 else np.zeros(1)
    hit = classify_hit(robot, radii, times, q_exec, centers, vels, dist, 2 * period)
    v_max = float(np.linalg.norm(vels, axis=2).max(initial=0.0))
    swept = float(reach.max(initial=0.0) + v_max * dt)
    return Episode(
        t=times,
        q=q_exec,
        centers=centers,
        radii=radii,
        distance=dist,
        collided=bool(dist.min(initial=np.inf) < 0),
        certified=bool(dist.min(initial=np.inf) > swept / 2),
        swept=swept,
        reached=bool(near.size),
        t_reached=float(times[near[0]]) if near.size else None,
        latency=lat,
        cpu=cpu,
        call_times=calls,
        stops=sum(s == "stop" for s in statuses[1:]),
        max_jump=max_jump,
        q_lfd=q_lfd,
        t_lfd=t_lfd,
        statuses=statuses,
        evasions=sum(s == "evade" for s in statuses[1:]),
        hit=hit,
    )
