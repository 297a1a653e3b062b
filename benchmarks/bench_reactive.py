"""Online adaptation around moving spheres (#33): ReactivePlanner and its peers, in one run of one harness.

Rows: robot x scenario x sphere speed x method. The robots (``reactive_episodes.ARMS``): the Panda at 20 Hz
(spheres of 3-6 cm, r_safe 1 cm) and the paper's 3-joint arm at 50 Hz (spheres of 1-2 cm, its planner's r_safe).
An episode: a query uniform in the robot's demonstration box, its LfD motion as ReactivePlanner follows it (timed
within the robot's limits by ``online_timing.timed_lfd``: TOPP-RA), 1-2 spheres that cross that end-effector path
when the arm does (``sim.crossing_spheres``), 4 timed LfD durations long; the scenarios
(``reactive_episodes.make_scenario``):

* ``constant``: the spheres keep their velocity (the prediction is right);
* ``turn``: each turns once by 60-120 deg at a random time during the LfD;
* ``accel-walk``: a random walk of bounded acceleration, |a| = 1 m/s^2 (speeds kept within 0.05-0.3 m/s);
* ``at-rest``: one sphere sent at the TCP of the arm resting at its goal (tracks that pass within 2 cm of the
  base or of the first link, where no escape exists, are drawn again); "evaded": not collided, of the episodes
  whose arm had arrived at its goal when the sphere set off.

The controller is called at the robot's rate with the spheres' true positions and velocities (never their
turns or walks), and each new motion takes over after the call's measured **CPU time** (``latency="cpu"``: on
this shared 2-core machine, what an idle machine takes). Episode i is the same query and tracks for every method
and every speed's draw is seeded by (seed, i).

Methods, all driven by the same simulator and judged by the same independent check (``reactive_peers``):

* **ours**: ``ReactivePlanner(LfdPsoPlanner(space="joint", r_safe), max_acceleration=1 m/s^2)``, budget one
  period, whatever the planner's own defaults are (its limits included);
* **coupling term**: ``movement_primitives``' DMP with ``CouplingTermObstacleAvoidance3D`` on the EE path;
* **LfdPsoPlanner from scratch** at every call, around the spheres where they are now;
* **OMPL RRT-Connect from scratch** at every call (``harness.OmplBaseline``).

The check (``sim.ArmChecker``): the executed motion every 2 ms against the spheres' true positions, exact Coal
distances between every link and every sphere; collided when any sample is inside a sphere. Goal reached: the
end effector within 1 cm of the query. Latency: per update call while the arm is on its way (at rest: every
call). Over a limit: samples of the executed motion whose finite differences exceed the robot's own velocity or
acceleration limits (``robot.limits``; ``reactive_episodes.executed_over_limits`` derives the tolerance).

Usage::

    python benchmarks/bench_reactive.py [--quick] [--out results/bench] [--episodes 100] [--peer-episodes 5]
        [--scratch-episodes 2] [--robots panda paper-arm] [--scenarios constant turn accel-walk at-rest]
        [--speeds 0.1 0.2 0.3] [--methods ours coupling scratch ompl] [--peer-robots panda]
        [--peer-scenarios constant turn accel-walk] [--page-only]

Writes ``bench_reactive.md`` (the table and the targets of #33) and, unless ``--no-png``, the page of one Panda
episode (``bench_reactive_episode.html``).
"""

from __future__ import annotations

import time
import warnings

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
import reactive_episodes as E
import reactive_peers as P

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.errors import ExtrapolationWarning, TimingWarning
from lfdpso_pin.reactive import ReactivePlanner
from lfdpso_pin.sim import simulate

SPEEDS = (0.1, 0.2, 0.3)
A_MAX = 1.0  # m/s^2: the default bound for a sphere moved by hand
METHODS = {
    "ours": "ours: ReactivePlanner",
    "coupling": "coupling term (movement_primitives)",
    "scratch": "LfdPsoPlanner from scratch",
    "ompl": "OMPL RRT-Connect from scratch",
}
PEERS = {"coupling": P.CouplingController, "scratch": P.ScratchController, "ompl": P.OmplController}


def controller(method, robot, mpg, arm):
    if method == "ours":
        kw = {} if arm.r_safe is None else {"r_safe": arm.r_safe}
        pl = LfdPsoPlanner(robot, mpg, space="joint", **kw)
        return ReactivePlanner(pl, clock=time.process_time, max_acceleration=A_MAX)
    r_safe = arm.r_safe if arm.r_safe is not None else LfdPsoPlanner(robot, mpg, space="joint").r_safe
    return PEERS[method](robot, mpg, r_safe, arm.rate)


def run_row(method, robot, mpg, arm, kind, speed, episodes, seed) -> list[dict]:
    rows = []
    for i in range(episodes):
        query, spheres, T, t_max = E.make_scenario(robot, mpg, arm, kind, speed, i, seed)
        ctrl = E.Recorder(controller(method, robot, mpg, arm))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            warnings.simplefilter("ignore", TimingWarning)  # LfdPsoPlanner from scratch retimes its plans: said so
            ep = simulate(ctrl, robot, query, spheres, rate_hz=arm.rate, t_max=t_max, latency="cpu", seed=i)
        over, n = E.executed_over_limits(robot, ep, ctrl.spacing)
        row = E.episode_row(ep, T, over, n, t_go=T + 0.5 if kind == "at-rest" else None, errors=len(ctrl.errors))
        if kind == "at-rest":  # every update: the arm rests, and that is when it matters
            row["cpu"] = list(ep.cpu[1:])
        rows.append(row)
    return rows


HEAD = [
    "robot",
    "scenario",
    "speed [m/s]",
    "method",
    "episodes",
    "collided",
    "goal reached",
    "evaded (at rest), of the arrived",
    "episodes with stops / evasions / an update that raised",
    "update CPU p50 [ms]",
    "update CPU p95 [ms]",
    "executed samples over a limit",
    "max jump at a switch [rad]",
]


def _share(k, n) -> str:
    return f"{k}/{n} ({100 * k / n:.0f} %)" if n else "-"


def _evaded(rows) -> str:
    """Not collided, of the at-rest episodes whose arm had arrived when the sphere set off."""
    came = [r for r in rows if r["arrived"]]
    return f"{sum(not r['collided'] for r in came)}/{len(came)} arrived" + (
        f" ({100 * np.mean([not r['collided'] for r in came]):.0f} %)" if came else ""
    )


def summarize(robot, kind, speed, method, rows) -> list:
    n = len(rows)
    cpu = np.concatenate([r["cpu"] for r in rows]) if rows else np.zeros(0)
    pct = lambda p: C.fmt(float(np.percentile(cpu, p)) * 1e3, ".1f") if len(cpu) else "-"  # noqa: E731
    collided = sum(r["collided"] for r in rows)
    return [
        robot,
        kind,
        f"{speed:g}",
        METHODS[method],
        n,
        _share(collided, n),
        _share(sum(r["reached"] for r in rows), n),
        _evaded(rows) if kind == "at-rest" else "",
        " / ".join(str(sum(r[key] > 0 for r in rows)) for key in ("stops", "evasions", "errors")),
        pct(50),
        pct(95),
        f"{sum(r['over'] for r in rows)}/{sum(r['samples'] for r in rows)}",
        C.fmt(max((r["jump"] for r in rows), default=np.nan), ".2g"),
    ]


def targets_of(results) -> list:
    """The targets of #33, on ours' rows."""

    def ours(robot=None, kinds=None):
        return [
            r
            for (rb, k, _, m), rs in results.items()
            if m == "ours" and (robot is None or rb == robot) and (kinds is None or k in kinds)
            for r in rs
        ]

    def pct(rows, key, neg=False):
        return 100 * np.mean([(not r[key]) if neg else r[key] for r in rows]) if rows else np.nan

    t = []
    if ours(kinds=("constant",)):
        t.append(C.Target("constant velocity: episodes collided", sum(r["collided"] for r in ours(kinds=("constant",))),
                          0, "<=", spec="d"))  # fmt: skip
    wrong = ours(kinds=("turn", "accel-walk"))
    if wrong:
        t.append(C.Target("turning/walking spheres: episodes collided", pct(wrong, "collided"), 2, "<=", "%", ".1f"))
        t.append(C.Target("turning/walking spheres: goal reached", pct(wrong, "reached"), 90, ">=", "%", ".1f"))
    rest = [r for r in ours(kinds=("at-rest",)) if r["arrived"]]
    if rest:
        t.append(C.Target("at rest: sphere evaded", pct(rest, "collided", neg=True), 95, ">=", "%", ".1f"))
    for robot, bound, unit in (("panda", 50, "ms"), ("paper-arm", 50, "Hz")):
        rows = ours(robot)
        if not rows:
            continue
        p95 = float(np.percentile(np.concatenate([r["cpu"] for r in rows]), 95))
        if unit == "ms":
            t.append(C.Target(f"{robot}: update latency p95 (CPU)", p95 * 1e3, bound, "<=", "ms"))
        else:
            t.append(C.Target(f"{robot}: update rate at p95 (CPU)", 1 / max(p95, 1e-9), bound, ">=", "Hz"))
    every = ours()
    if every:
        t.append(C.Target("executed samples over a joint velocity/acceleration limit", sum(r["over"] for r in every),
                          0, "<=", spec="d"))  # fmt: skip
    return t


def write_page(out, seed, speed=0.2, i=0):
    """The MeshCat page of ours on episode i at ``speed``: ``bench_reactive_episode.html``."""
    from lfdpso_pin.viz import episode_to_html

    robot, _, mpg = C.learned("panda")
    query, spheres, T = E.make_episode(robot, mpg, E.ARMS["panda"], speed, i, seed)
    ctrl = controller("ours", robot, mpg, E.ARMS["panda"])
    ep = simulate(ctrl, robot, query, spheres, t_max=4 * T, latency="cpu")
    # The ghost drawn with the collision geometry (primitives): half the page (the visual meshes are 8 MB).
    path = C.Path(out) / "bench_reactive_episode.html"
    return episode_to_html(ep, robot, query, path, speed=0.25, ghost="collision")


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100, help="episodes per row for ours")
    p.add_argument("--peer-episodes", type=int, default=5, help="episodes per row for the coupling term")
    p.add_argument("--scratch-episodes", type=int, default=2, help="episodes per row for the from-scratch peers")
    p.add_argument("--robots", nargs="+", choices=tuple(E.ARMS), default=list(E.ARMS))
    p.add_argument("--scenarios", nargs="+", choices=E.SCENARIOS, default=list(E.SCENARIOS))
    p.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS), help="sphere speeds, m/s")
    p.add_argument("--methods", nargs="+", choices=tuple(METHODS), default=list(METHODS), help="run only these")
    p.add_argument("--peer-robots", nargs="+", choices=tuple(E.ARMS), default=["panda"], help="robots of the peers")
    p.add_argument(
        "--peer-scenarios", nargs="+", choices=E.SCENARIOS, default=["constant", "turn", "accel-walk"],
        help="scenarios of the peers",
    )  # fmt: skip
    p.add_argument("--page-only", action="store_true", help="only write the page of one episode (ours, 0.2 m/s)")
    args = p.parse_args(argv)
    T0 = time.perf_counter()
    if args.page_only:
        print(f"wrote {write_page(args.out, args.seed)}")
        return 0
    if set(args.methods) & {"coupling", "scratch", "ompl"}:
        import movement_primitives  # noqa: F401  (the bench extra)
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_NONE)  # an invalid goal (a sphere over the goal pose) is a failed plan, counted as such
        ou.RNG.setSeed(args.seed + 1)  # OMPL takes 0 as "no seed"
    sizes = {"ours": args.episodes, "coupling": args.peer_episodes}
    sizes["scratch"] = sizes["ompl"] = args.scratch_episodes
    if args.quick:  # one episode per row, one speed: every code path in well under a minute of CPU
        sizes, args.speeds = {m: 1 for m in sizes}, [0.2]
    results, rows = {}, []
    for name in args.robots:
        robot, _, mpg = C.learned(name)
        arm = E.ARMS[name]
        for kind in args.scenarios:
            for speed in args.speeds:
                for method in args.methods:
                    peer = method != "ours"
                    if peer and (name not in args.peer_robots or kind not in args.peer_scenarios):
                        continue
                    t0, c0 = time.perf_counter(), time.process_time()
                    rs = run_row(method, robot, mpg, arm, kind, speed, sizes[method], args.seed)
                    results[name, kind, speed, method] = rs
                    rows.append(summarize(name, kind, speed, method, rs))
                    C.write(args.out, "bench_reactive_partial", C.table(HEAD, rows))  # what a cut-short run had
                    print(
                        f"  {name} {kind} {speed:g} m/s {method}: {len(rs)} episodes, "
                        f"{time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s CPU",
                        flush=True,
                    )
    out = [C.header("bench_reactive: online adaptation around moving spheres (#33)", args.quick)]
    out.append(
        f"\nEpisodes per row: ours {sizes['ours']}, coupling term {sizes['coupling']}, from scratch "
        f"{sizes['scratch']} (LfdPsoPlanner and OMPL; the slow peers, on {', '.join(args.peer_robots)}, scenarios "
        f"{', '.join(args.peer_scenarios)}); the first episodes of a row are shared by every method that runs "
        "them. Ours: ReactivePlanner(max_acceleration=1 m/s^2), budget one period (Panda 20 Hz, paper arm 50 Hz). "
        "Executed samples over a limit: samples (2 ms) of the executed motion whose first difference is over the "
        "robot's velocity limit or whose second difference (over twice the commands' sample spacing) is over its "
        "acceleration limit, with the tolerance of reactive_episodes.executed_over_limits. The LfD is followed "
        "as ReactivePlanner times it within the robot's limits (online_timing.timed_lfd).\n"
    )
    out.append(C.table(HEAD, rows))
    if not args.no_png:
        out.append(f"\nThe page of episode 0 at 0.2 m/s (ours, Panda): {write_page(args.out, args.seed).name}\n")
    return C.finish(out, targets_of(results), T0, args.out, "bench_reactive")


if __name__ == "__main__":
    raise SystemExit(main())
