"""Online adaptation around moving spheres: ReactivePlanner vs the coupling term and re-planning from scratch.

Episodes (``lfdpso_pin.sim``): the Panda, a query uniform in its demonstration box, its LfD motion
(0.5 s), and 1-2 spheres of 3-6 cm that cross the LfD end-effector path at constant velocity
(``sim.crossing_spheres``: each passes through a random waypoint's end-effector point, 20-80 % of
the path, at that waypoint's time, moving perpendicular to the path); 0.1, 0.2 and 0.3 m/s. The
episode lasts 4 durations of the LfD as ReactivePlanner times it within the Panda's limits
(``online_timing.timed_lfd``: TOPP-RA, 0.6-2.2 s; the spheres cross it then too); the controller
is called at 20 Hz with the spheres' true positions and velocities, and each new motion takes over
after the call's measured latency. On this shared 2-core machine the latency applied is the call's
**CPU time** (what an idle machine takes; wall time is reported too), and ReactivePlanner's budget
runs on the same clock.

Methods, all driven by the same simulator and judged by the same independent check:

* **ours**: ``ReactivePlanner`` built from ``LfdPsoPlanner(space="joint", r_safe=1 cm)``, budget
  50 ms per update (the period); ``start`` plans the whole motion (its time is reported apart: the
  arm waits at rest meanwhile);
* **coupling term**: ``movement_primitives``' 3-D DMP fitted to the LfD end-effector path (20 weights
  per dimension), stepped online (``step(last_y, last_yd, coupling_term)``, dt 10 ms) with one
  ``CouplingTermObstacleAvoidance3D`` per sphere centre (its defaults), the centres updated at every
  call; joint angles by IK of each stepped point (warm-started). It sees points and the end
  effector only;
* **re-plan from scratch**: at every call ``LfdPsoPlanner(space="joint")`` at its defaults, around
  the spheres where they are now (no prediction), with the LfD rolled out from the current
  configuration (a generalizer whose ``predict`` passes ``y0 = q_now``); a plan that is not
  collision-free is not executed (the arm holds);
* **OMPL RRT-Connect from scratch**: ``harness.OmplBaseline`` (bench_planners' OMPL: RRT-Connect, simplify,
  minimum-jerk time law over the LfD's duration) from the current configuration to the LfD's goal
  configuration, validity = ``CollisionScene.in_collision(margin=R_safe)`` (Pinocchio's C++ checks),
  around the spheres where they are now; a failed plan holds the arm.

Episode i is the same query and tracks for every method (seeded by (seed, i)); the first episodes
of a speed are shared by all the methods that run them.

The check (``sim.ArmChecker``): the executed motion every 2 ms against the spheres' true positions,
exact Coal distances between every link and every sphere; an episode collides when any sample is
inside a sphere. Goal reached: end effector within 1 cm of the query. Latency: per update call,
while the arm has not reached the goal.

Usage::

    python benchmarks/bench_reactive.py [--quick] [--out results/bench] [--episodes 100] [--peer-episodes 30]
        [--scratch-episodes 10] [--paper-episodes 30]
    python benchmarks/bench_reactive.py --scenarios constant turn accel-walk at-rest [--episodes 10]
        [--speeds 0.1 0.2 0.3] [--a-max 0 1]

Writes ``bench_reactive.md`` (``bench_reactive_scenarios.md`` with ``--scenarios``: ours when the prediction
is wrong, #33: spheres that turn once by 60-120 deg, that walk with |a| <= 1 m/s^2, that are aimed at the arm
resting at its goal).
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.collision import CollisionScene
from lfdpso_pin.errors import ExtrapolationWarning, LfdPsoError
from lfdpso_pin.planning.online_timing import timed_lfd
from lfdpso_pin.reactive import Motion, ReactivePlanner
from lfdpso_pin.sim import crossing_spheres, simulate

R_SAFE = 0.01
SPEEDS = (0.1, 0.2, 0.3)
RATE = 20.0
OURS, COUPLING, SCRATCH, OMPL = (
    "ours: ReactivePlanner (warm start, 50 ms budget)",
    "coupling term (movement_primitives, EE points)",
    "re-plan from scratch: LfdPsoPlanner",
    "re-plan from scratch: OMPL RRT-Connect",
)


def _motion(t, q, status="clear"):
    t = np.asarray(t, dtype=float)
    return Motion(
        t=t, q=np.asarray(q, dtype=float), phase=t - t[0], status=status, t_commit=float(t[0]), duration=np.inf
    )


def _hold(t, q):
    return _motion([t], np.asarray(q)[None], "stop")


class CouplingController:
    """movement_primitives' DMP with the obstacle coupling term, stepped online on the end-effector path."""

    def __init__(self, robot, mpg, dt=0.01):
        self.robot, self.mpg, self.dt = robot, mpg, dt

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
        n_period = int(round(1 / RATE / self.dt))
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

    def __init__(self, robot, mpg):
        self.robot, self.mpg = robot, mpg

    def start(self, goal, start, obstacles, velocities):
        self.goal = goal
        t, q, _ = C.lfd(self.robot, self.mpg, goal)
        self.t_lfd_, self.q_lfd_ = t, self.robot.configuration(q)
        return self._plan(0.0, None, obstacles)

    def _plan(self, t, q_now, obstacles):
        y0 = None if q_now is None else self.robot.angles(q_now)
        try:
            plan = LfdPsoPlanner(self.robot, _FromHere(self.mpg, y0), obstacles, space="joint", r_safe=R_SAFE).plan(
                self.goal
            )
        except LfdPsoError:  # e.g. the arm already within R_safe of a sphere
            return _hold(t, q_now if q_now is not None else self.q_lfd_[0])
        if not plan.collision_free:
            return _hold(t, plan.q[0])
        return _motion(t + plan.t, plan.q)

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._plan(t, q_now, obstacles)


class OmplController:
    """OMPL RRT-Connect from scratch at every call (harness.OmplBaseline), to the LfD's goal configuration."""

    def __init__(self, robot, mpg, timeout=1.0):
        self.robot, self.mpg, self.timeout = robot, mpg, timeout

    def start(self, goal, start, obstacles, velocities):
        t, q, _ = C.lfd(self.robot, self.mpg, goal)
        self.t_lfd, self.q_goal = t, q[-1]
        self.t_lfd_, self.q_lfd_ = t, self.robot.configuration(q)
        return self._plan(0.0, q[0], obstacles)

    def _plan(self, t, q_now, obstacles):
        scene = CollisionScene(self.robot, obstacles, r_safe=R_SAFE)
        if scene.in_collision(q_now, margin=R_SAFE):
            return _hold(t, q_now)
        from bench_planners import resample_min_jerk

        # harness.OmplBaseline: bench_planners' OMPL as its users run it (RRT-Connect, simplify, validity by one
        # C++ call with security_margin R_safe), its path timed by a minimum-jerk law over the LfD's duration.
        V, _, _ = C.OmplBaseline(self.robot, obstacles, R_SAFE).plan(q_now, self.q_goal, timeout=self.timeout)
        if V is None:
            return _hold(t, q_now)
        return _motion(t + self.t_lfd, self.robot.configuration(resample_min_jerk(V, self.t_lfd)))

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self._plan(t, self.robot.angles(q_now), obstacles)


def make_episode(robot, mpg, speed, i, seed, walk=0.0):
    """Query and crossing spheres of episode i at a speed; depends only on (seed, i) (the same for every speed)."""
    rng = np.random.default_rng([seed, i])
    for _ in range(50):  # a query whose goal pose no track passes after the LfD's end is drawn again
        query = rng.uniform(*C.query_box(robot))
        t, q, _ = C.lfd(robot, mpg, query)
        t, q, _ = timed_lfd(t, q, robot.limits)  # as ReactivePlanner follows it: spheres cross it when the arm does
        n = int(rng.integers(1, 3))
        try:
            spheres = crossing_spheres(robot, t, q, rng, n=n, speed=speed, radius=(0.03, 0.06), t_max=4 * float(t[-1]))
        except LfdPsoError:
            continue
        if walk:
            spheres = [dataclasses.replace(s, walk=walk) for s in spheres]
        return query, spheres, float(t[-1])
    raise RuntimeError(f"no episode {i} at {speed} m/s")


def episode_row(ep, T) -> dict:
    """The figures of one episode; latency of the updates while the arm is on its way (after arrival they hold)."""
    moving = np.asarray(ep.call_times[1:]) < (ep.t_reached if ep.reached else np.inf)
    return dict(
        collided=ep.collided,
        reached=ep.reached,
        t_reached=ep.t_reached,
        min_d=ep.min_distance,
        stops=ep.stops,
        jump=ep.max_jump,
        cpu=np.asarray(ep.cpu[1:])[moving].tolist(),
        wall=np.asarray(ep.latency[1:])[moving].tolist(),
        start_cpu=ep.cpu[0],
        T=T,
    )


def run(method, robot, mpg, speed, episodes, seed, rate=RATE, budget=None, walk=0.0):
    rows = []
    for i in range(episodes):
        query, spheres, T = make_episode(robot, mpg, speed, i, seed, walk)
        if method == OURS:
            ctrl = ReactivePlanner(LfdPsoPlanner(robot, mpg, space="joint", r_safe=R_SAFE), clock=time.process_time)
        elif method == COUPLING:
            ctrl = CouplingController(robot, mpg)
        elif method == SCRATCH:
            ctrl = ScratchController(robot, mpg)
        else:
            ctrl = OmplController(robot, mpg)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            ep = simulate(
                ctrl, robot, query, spheres, rate_hz=rate, budget_s=budget, t_max=4 * T, latency="cpu", seed=i
            )
        rows.append(dict(episode_row(ep, T), episode=ep))
    return rows


# ---------------------------------------------------------------------------- wrong predictions (#33)
SCENARIOS = ("constant", "turn", "accel-walk", "at-rest")


def _rotate(v, rng, lo_deg=60.0, hi_deg=120.0):
    """``v`` turned by a random angle in [lo, hi] degrees about a random axis perpendicular to it."""
    u = v / np.linalg.norm(v)
    w = rng.standard_normal(3)
    w -= (w @ u) * u
    w /= np.linalg.norm(w)
    ang = np.deg2rad(rng.uniform(lo_deg, hi_deg))
    return np.linalg.norm(v) * (np.cos(ang) * u + np.sin(ang) * w)


def make_scenario(robot, mpg, kind, speed, i, seed):
    """Episode i of a scenario: the crossing spheres of ``make_episode``, then
    ``turn``: each turns once by 60-120 deg at a time uniform over the LfD;
    ``accel-walk``: a random walk of |a| = 1 m/s^2 (held 0.1 s, speeds within 0.05-0.3 m/s);
    ``at-rest``: one sphere of 3-6 cm, static near the goal until 0.5 s after the LfD's end, then sent at the TCP
    of the arm resting there from a random direction, 6 cm or more off the arm, reaching the TCP point 0.5-1.5 s
    later.
    Returns (query, spheres, T, t_max)."""
    query, spheres, T = make_episode(robot, mpg, speed, i, seed)
    rng = np.random.default_rng([seed, i, 33])
    if kind == "turn":
        spheres = [
            dataclasses.replace(s, turn=(float(rng.uniform(0.0, T)), tuple(_rotate(np.array(s.velocity), rng))))
            for s in spheres
        ]
    elif kind == "accel-walk":
        spheres = [dataclasses.replace(s, accel_walk=1.0, speed_range=(0.05, 0.3)) for s in spheres]
    elif kind == "at-rest":
        from lfdpso_pin.sim import ArmChecker, MovingSphere

        t, q, _ = C.lfd(robot, mpg, query)
        tcp = robot.fk_batch(q[-1:])[0]
        r = float(rng.uniform(0.03, 0.06))
        t_go = T + 0.5  # the arm has arrived and rests; then the sphere sets off at its TCP
        chk = ArmChecker(robot, [r])
        for _ in range(100):
            u = rng.standard_normal(3)
            u /= np.linalg.norm(u)
            lead = float(rng.uniform(0.5, 1.5))  # s from setting off to reaching the TCP point
            p0 = tcp - u * (r + speed * lead)
            # At rest, the sphere is more than its growth (45 mm at 1 m/s^2) off the arm: the arm may arrive.
            if chk.distances(robot.configuration(q[-1:]), p0[None, None])[0] > 0.06:
                break
        spheres = [MovingSphere(tuple(p0), r, (0.0, 0.0, 0.0), turn=(t_go, tuple(speed * u)))]
        return query, spheres, T, t_go + 2.5
    return query, spheres, T, 4 * T


class _Recorder(ReactivePlanner):
    """ReactivePlanner keeping the motions it returned (the commanded samples, for the limits' count)."""

    def start(self, *a, **k):
        self.history = [super().start(*a, **k)]
        return self.history[-1]

    def update(self, *a, **k):
        self.history.append(super().update(*a, **k))
        return self.history[-1]


def own_moves_over_limits(robot, limits, history) -> tuple[int, int]:
    """(samples over a limit, samples) of the commanded moves off the phase clock (evasions, ways back, rejoins):
    finite differences of the commanded samples, each motion from its commit time to the next one's."""
    over = n = 0
    for m, nxt in zip(history, history[1:] + [None]):
        end = nxt.t_commit if nxt is not None else m.t[-1]
        sel = (m.t >= m.t_commit - 1e-12) & (m.t <= end + 1e-12)
        tt, Q, ph = m.t[sel], robot.angles(m.q[sel]), m.phase[sel]
        if len(tt) < 3:
            continue
        v = np.diff(Q, axis=0) / np.diff(tt)[:, None]
        a = np.diff(v, axis=0) / (0.5 * (tt[2:] - tt[:-2]))[:, None]
        off = np.diff(ph) == 0
        both = off[1:] & off[:-1]
        both[-1:] = False  # a profile's short final step
        bad_v = (np.abs(v[off]) > np.asarray(limits.velocity) * (1 + 1e-6)).any(axis=1)
        bad_a = (np.abs(a[both]) > np.asarray(limits.acceleration) * (1 + 1e-3)).any(axis=1)
        over += int(bad_v.sum() + bad_a.sum())
        n += int(off.sum() + both.sum())
    return over, n


def executed_over_limits(robot, ep, h=0.01) -> float:
    """Share of the executed motion's samples (resampled every ``h``) whose finite-difference velocity or
    acceleration is over the robot's limits (the LfD's own timing included)."""
    t = np.arange(ep.t[0], ep.t[-1], h)
    Q = np.stack([np.interp(t, ep.t, ep.q[:, j]) for j in range(ep.q.shape[1])], axis=1)
    v = np.diff(Q, axis=0) / h
    a = np.diff(v, axis=0) / h
    bad = (np.abs(v[1:]) > robot.limits.velocity * (1 + 1e-6)).any(axis=1)
    bad |= (np.abs(a) > robot.limits.acceleration * (1 + 1e-3)).any(axis=1)
    return float(bad.mean()) if len(bad) else 0.0


def run_scenario(robot, mpg, kind, speed, episodes, seed, a_max, strict=False):
    rows = []
    for i in range(episodes):
        query, spheres, T, t_max = make_scenario(robot, mpg, kind, speed, i, seed)
        pl = LfdPsoPlanner(robot, mpg, space="joint", r_safe=R_SAFE)
        limits = robot.limits if strict else None  # None: the robot's raised to the LfD's own peaks
        ctrl = _Recorder(pl, clock=time.process_time, max_acceleration=a_max, limits=limits)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            ep = simulate(ctrl, robot, query, spheres, rate_hz=RATE, t_max=t_max, latency="cpu", seed=i)
        over, n = own_moves_over_limits(robot, robot.limits, ctrl.history)
        over_own, _ = own_moves_over_limits(robot, ctrl.limits_, ctrl.history)
        row = dict(episode_row(ep, T), evasions=ep.evasions, own_over=over, own_n=n, own_over_eff=over_own)
        row["exec_over"] = executed_over_limits(robot, ep)
        if kind == "at-rest":  # the latency of every update (the arm rests: that is when it matters)
            row["cpu"] = list(ep.cpu[1:])
        rows.append(row)
    return rows


SCENARIO_HEAD = [
    "scenario",
    "speed [m/s]",
    "prediction",
    "episodes",
    "collided",
    "goal reached",
    "episodes with evasions",
    "episodes with stops",
    "update CPU p50 [ms]",
    "update CPU p95 [ms]",
    "own moves: samples over the robot's limits",
    "own moves: over limits_ (raised to the LfD's peaks)",
    "executed samples over a limit (10 ms FD)",
]


def scenario_summary(kind, speed, a_max, rows) -> list:
    n = len(rows)
    cpu = np.concatenate([r["cpu"] for r in rows]) if rows else np.zeros(0)
    pct = lambda p: C.fmt(float(np.percentile(cpu, p)) * 1e3, ".1f") if len(cpu) else "-"  # noqa: E731
    pred = f"set, a_max {a_max:g} m/s^2" if a_max else "point (a_max 0)"
    return [
        kind,
        f"{speed:g}",
        pred,
        n,
        f"{sum(r['collided'] for r in rows)}/{n} ({100 * np.mean([r['collided'] for r in rows]):.0f} %)",
        f"{sum(r['reached'] for r in rows)}/{n} ({100 * np.mean([r['reached'] for r in rows]):.0f} %)",
        sum(r["evasions"] > 0 for r in rows),
        sum(r["stops"] > 0 for r in rows),
        pct(50),
        pct(95),
        f"{sum(r['own_over'] for r in rows)}/{sum(r['own_n'] for r in rows)}",
        f"{sum(r['own_over_eff'] for r in rows)}/{sum(r['own_n'] for r in rows)}",
        C.fmt(100 * np.mean([r["exec_over"] for r in rows]), ".1f") + " %",
    ]


def main_scenarios(args, T0) -> int:
    """The rows of #33: constant, turning and bounded-acceleration walks, and spheres aimed at the arm at rest."""
    robot, _, mpg = C.learned("panda")
    n = 2 if args.quick else args.episodes
    title = "bench_reactive --scenarios: when the prediction is wrong (Panda, 20 Hz)"
    out = [C.header(title + (", the robot's limits strictly" if args.strict_limits else ""), args.quick)]
    out.append(
        f"\n{n} episodes per row (the same episodes in every row of a speed); ours only. Prediction 'set': "
        "plain spheres with ReactivePlanner(max_acceleration=1), their radii grown by 0.5 a tau^2 (tau capped at "
        "0.3 s); 'point': the prediction of earlier releases. Own moves: evasions, ways back and rejoins, by "
        "finite differences of their commanded samples. Executed: the whole executed motion, resampled at 10 ms, "
        "the LfD's own timing (beyond the Panda's limits by itself) included.\n"
    )
    rows, all_rows = [], {}
    for kind in args.scenarios:
        speeds = (0.2,) if kind == "at-rest" else tuple(args.speeds)
        for speed in speeds:
            for a_max in args.a_max:
                t0 = time.perf_counter()
                r = run_scenario(robot, mpg, kind, speed, n, args.seed, a_max, args.strict_limits)
                all_rows[kind, speed, a_max] = r
                rows.append(scenario_summary(kind, speed, a_max, r))
                print(f"  {kind} {speed} m/s a_max {a_max}: {time.perf_counter() - t0:.1f} s", flush=True)
    out.append(C.table(SCENARIO_HEAD, rows))
    best = max(args.a_max)
    wrong = [r for (k, _, a), rs in all_rows.items() if k in ("turn", "accel-walk") and a == best for r in rs]
    rest = [r for (k, _, a), rs in all_rows.items() if k == "at-rest" and a == best for r in rs]
    cpu = np.concatenate([r["cpu"] for rs in all_rows.values() for r in rs])
    targets = [C.Target("ours: update latency p95 (CPU), Panda", float(np.percentile(cpu, 95)) * 1e3, 50, "<=", "ms")]
    if wrong:
        targets += [
            C.Target("turning/walking spheres: episodes collided", 100 * np.mean([r["collided"] for r in wrong]), 2,
                     "<=", "%", ".1f"),
            C.Target("turning/walking spheres: goal reached", 100 * np.mean([r["reached"] for r in wrong]), 90, ">=",
                     "%", ".1f"),
        ]  # fmt: skip
    if rest:
        targets.append(
            C.Target("at rest: sphere evaded", 100 * np.mean([not r["collided"] for r in rest]), 95, ">=", "%", ".1f")
        )
    own = [r for rs in all_rows.values() for r in rs]
    targets.append(
        C.Target("own moves: samples over the robot's limits", sum(r["own_over"] for r in own), 0, "<=", spec="d")
    )
    name = "bench_reactive_scenarios" + ("_strict" if args.strict_limits else "")
    return C.finish(out, targets, T0, args.out, name)


def write_page(out, seed, speed=0.2, i=0):
    """The MeshCat page of ours on episode i at ``speed``: ``bench_reactive_episode.html``."""
    from lfdpso_pin.viz import episode_to_html

    robot, _, mpg = C.learned("panda")
    query, spheres, T = make_episode(robot, mpg, speed, i, seed)
    ctrl = ReactivePlanner(LfdPsoPlanner(robot, mpg, space="joint", r_safe=R_SAFE), clock=time.process_time)
    ep = simulate(ctrl, robot, query, spheres, t_max=4 * T, latency="cpu")
    # The ghost drawn with the collision geometry (primitives): half the page (the visual meshes are 8 MB).
    path = C.Path(out) / "bench_reactive_episode.html"
    return episode_to_html(ep, robot, query, path, speed=0.25, ghost="collision")


def summarize(rows) -> list:
    n = len(rows)
    cpu = np.concatenate([r["cpu"] for r in rows]) if rows else np.zeros(0)
    wall = np.concatenate([r["wall"] for r in rows]) if rows else np.zeros(0)
    reached = [r for r in rows if r["reached"]]
    pct = lambda a, p: C.fmt(float(np.percentile(a, p)) * 1e3, ".1f") if len(a) else "-"  # noqa: E731
    return [
        n,
        f"{sum(r['collided'] for r in rows)}/{n}",
        f"{len(reached)}/{n} ({100 * len(reached) / max(n, 1):.0f} %)",
        C.fmt(np.median([r["t_reached"] / r["T"] for r in reached]) if reached else np.nan, ".2f"),
        C.fmt(np.median([r["min_d"] for r in rows]) * 1e3, ".1f"),
        f"{sum(r['stops'] > 0 for r in rows)} ({sum(r['stops'] for r in rows)})",
        pct(cpu, 50),
        pct(cpu, 95),
        pct(wall, 95),
        C.fmt(np.median([r["start_cpu"] for r in rows]), ".2f"),
        C.fmt(max(r["jump"] for r in rows), ".2g"),
    ]


HEAD = [
    "method",
    "episodes",
    "executed motion collided",
    "goal reached",
    "median arrival / LfD duration",
    "median min distance [mm]",
    "episodes with stops (stops)",
    "update CPU p50 [ms]",
    "update CPU p95 [ms]",
    "update wall p95 [ms]",
    "start CPU [s]",
    "max jump at a switch [rad]",
]


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100, help="episodes per speed for ours")
    p.add_argument("--peer-episodes", type=int, default=30, help="episodes per speed for the coupling term")
    p.add_argument("--scratch-episodes", type=int, default=10, help="episodes per speed for the from-scratch peers")
    p.add_argument("--paper-episodes", type=int, default=30, help="paper-arm episodes at 50 Hz")
    p.add_argument("--page-only", action="store_true", help="only write the page of one episode (ours, 0.2 m/s)")
    p.add_argument(
        "--walk",
        type=float,
        default=0.0,
        help="random walk of the spheres' velocities, m/s per sqrt(s) (speeds kept in 0.05-0.3 m/s); 0: constant",
    )
    p.add_argument("--methods", nargs="+", choices=("ours", "coupling", "scratch", "ompl"), help="run only these")
    p.add_argument(
        "--scenarios", nargs="+", choices=SCENARIOS, help="the rows of #33 instead (ours only): wrong predictions"
    )
    p.add_argument(
        "--strict-limits", action="store_true", help="--scenarios: ReactivePlanner(limits=robot.limits), not limits_"
    )
    p.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS), help="sphere speeds of --scenarios, m/s")
    p.add_argument(
        "--a-max", nargs="+", type=float, default=[1.0], help="--scenarios: ReactivePlanner(max_acceleration=...) rows"
    )
    args = p.parse_args(argv)
    T0 = time.perf_counter()
    if args.scenarios:
        return main_scenarios(args, T0)
    if args.page_only:
        print(f"wrote {write_page(args.out, args.seed)}")
        return 0
    import movement_primitives  # noqa: F401  (the bench extra)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)  # an invalid goal (a sphere over the goal pose) is a failed plan, counted as such
    ou.RNG.setSeed(args.seed + 1)  # OMPL takes 0 as "no seed"

    n_ep = 3 if args.quick else args.episodes
    n_peer = 3 if args.quick else args.peer_episodes
    n_scr = 1 if args.quick else args.scratch_episodes
    robot, _, mpg = C.learned("panda")
    out = [C.header("bench_reactive: online adaptation around moving spheres (Panda, 20 Hz)", args.quick)]
    keys = {"ours": OURS, "coupling": COUPLING, "scratch": SCRATCH, "ompl": OMPL}
    chosen = [keys[m] for m in args.methods] if args.methods else list(keys.values())
    sizes = {OURS: n_ep, COUPLING: n_peer, SCRATCH: n_scr, OMPL: n_scr}
    if args.walk:
        out.append(
            f"\nThe spheres' velocities follow a random walk of {args.walk:g} m/s per sqrt(s) (speeds kept "
            "within 0.05-0.3 m/s; the speed column is the initial speed): the controllers are given the current "
            "velocity, and the prediction is wrong.\n"
        )
    results = {}
    for speed in SPEEDS:
        for method in chosen:
            t0 = time.perf_counter()
            results[speed, method] = run(method, robot, mpg, speed, sizes[method], args.seed, walk=args.walk)
            print(f"  {speed} m/s {method}: {time.perf_counter() - t0:.1f} s", flush=True)
    for speed in SPEEDS:
        out.append(f"\n## Spheres at {speed:g} m/s\n")
        out.append(C.table(HEAD, [[m, *summarize(results[speed, m])] for m in chosen]))
    # The paper arm at 50 Hz: 1-2 spheres of 1-2 cm at 0.1 m/s, budget 20 ms.
    arm, _, mpg_a = C.learned("paper-arm")
    n_pa = 3 if args.quick else args.paper_episodes
    pa = []
    for i in range(n_pa):
        rng = np.random.default_rng([args.seed, 10_000 + i])
        query = rng.uniform(*C.query_box(arm))
        t, q, _ = C.lfd(arm, mpg_a, query)
        spheres = crossing_spheres(arm, t, q, rng, n=int(rng.integers(1, 3)), speed=0.1, radius=(0.01, 0.02))
        ctrl = ReactivePlanner(LfdPsoPlanner(arm, mpg_a, space="joint"), clock=time.process_time)
        ep = simulate(ctrl, arm, query, spheres, rate_hz=50.0, t_max=4 * float(t[-1]), latency="cpu")
        pa.append(episode_row(ep, float(t[-1])))
    if pa:
        out.append("\n## Paper arm at 50 Hz (budget 20 ms), spheres of 1-2 cm at 0.1 m/s\n")
        out.append(C.table(HEAD, [["ours: ReactivePlanner", *summarize(pa)]]))
    ours = [r for s in SPEEDS for r in results[s, OURS]]
    cpu_all = np.concatenate([r["cpu"] for r in ours])
    pa_cpu = np.concatenate([r["cpu"] for r in pa]) if pa else np.zeros(1)
    low = [r for s in SPEEDS[:2] for r in results[s, OURS]]
    targets = [
        C.Target("ours: update latency p95 (CPU), Panda", float(np.percentile(cpu_all, 95)) * 1e3, 50, "<=", "ms"),
        C.Target("ours: executed motions that collided", sum(r["collided"] for r in ours), 0, "<=", spec="d"),
        C.Target("ours: goal reached at 0.1-0.2 m/s", 100 * np.mean([r["reached"] for r in low]), 95, ">=", "%", ".1f"),
    ]
    if pa:
        targets.append(
            C.Target(
                "ours: paper arm update rate at p95 (CPU)", 1 / max(np.percentile(pa_cpu, 95), 1e-9), 50, ">=", "Hz"
            )
        )
    if not args.no_png:
        out.append(f"\nThe page of episode 0 at 0.2 m/s (ours): {write_page(args.out, args.seed).name}\n")
    return C.finish(out, targets, T0, args.out, "bench_reactive")


if __name__ == "__main__":
    raise SystemExit(main())
