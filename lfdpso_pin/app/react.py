"""``lfdpso-pin react``: one simulated episode of the online planner around moving spheres (#33).

The robot executes the :class:`~lfdpso_pin.reactive.ReactivePlanner`'s motion in the simulator
(:func:`lfdpso_pin.sim.simulate`) while the spheres of ``--moving-obstacle`` move on their true tracks;
the planner is called at ``--rate`` with their current positions and velocities, and sees each sphere as
an :class:`~lfdpso_pin.reactive.ObstacleTrack` with its own acceleration bound. The episode is judged by
the simulator's own check (exact Coal distances, every link, every 2 ms, against the true positions).
Exit 0 when the executed motion stayed clear and reached the goal, 1 when it collided or did not reach,
2 for bad input (one line, before any learning).
"""

from __future__ import annotations

import time

import numpy as np

from .._base.io import check_output
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from .options import robot_options

__all__ = ["add_react", "run_react", "episode_summary", "TrackedController"]

#: ``--moving-obstacle`` takes X Y Z R VX VY VZ, then optionally A_MAX.
_MOVING_FIELDS = ("X", "Y", "Z", "R", "VX", "VY", "VZ", "A_MAX")


class TrackedController:
    """A :class:`~lfdpso_pin.reactive.ReactivePlanner` that sees the simulator's spheres as tracks: each with
    its own acceleration bound ``a_max`` (m/s^2), whatever the simulator passes (plain spheres, velocities)."""

    def __init__(self, planner, a_max):
        self.planner, self.a_max = planner, [float(a) for a in a_max]

    def _tracks(self, obstacles, velocities):
        from ..planning.tracks import ObstacleTrack

        V = np.zeros((len(obstacles), 3)) if velocities is None else np.asarray(velocities, dtype=float)
        return [ObstacleTrack(o.center, o.radius, v, a) for o, v, a in zip(obstacles, V, self.a_max)]

    def start(self, goal, start, obstacles, velocities):
        return self.planner.start(goal, start, self._tracks(obstacles, velocities))

    def update(self, t, q_now, obstacles, velocities, budget_s):
        return self.planner.update(t, q_now, self._tracks(obstacles, velocities), budget_s=budget_s)

    @property
    def q_lfd_(self):
        return self.planner.q_lfd_

    @property
    def t_lfd_(self):
        return self.planner.t_lfd_


def _spheres(args):
    """The true tracks (sim.MovingSphere) and the prediction's bounds, checked: one line for a bad row."""
    from ..planning.sim import MovingSphere
    from ..planning.tracks import DEFAULT_MAX_ACCELERATION, check_speeds

    spheres, a_max = [], []
    for k, row in enumerate(args.moving_obstacle or ()):
        if len(row) not in (7, 8):
            raise LfdPsoError(
                f"--moving-obstacle takes {' '.join(_MOVING_FIELDS[:7])} [A_MAX] (7 or 8 numbers), "
                f"got {len(row)} in the {k + 1}. one"
            )
        a = DEFAULT_MAX_ACCELERATION if len(row) == 7 else row[7]
        a = check_positive(a, "--moving-obstacle A_MAX (m/s^2)", minimum=0.0, maximum=1e4)
        walk = a if args.accel_walk else 0.0
        # Under a walk the speed stays within twice the given one (at least 0.3 m/s): a hand, not a thrown ball.
        v = check_speeds(as_array(row[4:7], "--moving-obstacle VX VY VZ (m/s)", (3,)), "--moving-obstacle")[0]
        top = max(2.0 * float(np.linalg.norm(v)), 0.3)
        spheres.append(MovingSphere(tuple(row[:3]), row[3], tuple(row[4:7]), accel_walk=walk, speed_range=(0.0, top)))
        a_max.append(a)
    for row in args.obstacle or ():  # static spheres: known exactly
        spheres.append(MovingSphere(tuple(row[:3]), row[3], (0.0, 0.0, 0.0)))
        a_max.append(0.0)
    if not spheres:
        raise LfdPsoError("give at least one --moving-obstacle X Y Z R VX VY VZ [A_MAX] (or --obstacle X Y Z R)")
    return spheres, a_max


def run_react(args):
    """The episode of the command line ``args``, checked first: ``(episode, robot, goal)`` (the CLI prints)."""
    from ..planning.online_timing import timed_lfd
    from ..planning.planner import LfdPsoPlanner
    from ..planning.reactive import ReactivePlanner
    from ..planning.sim import simulate
    from .build import _learn_cli, build_robot, learn, load_model

    # Everything checked before any learning (#33.5): outputs, numbers, the tracks, the robot, the goal.
    if args.html is not None:
        check_output(args.html, "--html")
    rate = check_positive(args.rate, "--rate (Hz)", maximum=1e4)
    duration = None if args.duration is None else check_positive(args.duration, "--duration (s)", maximum=600.0)
    r_safe = check_positive(args.r_safe, "--r-safe (m)")
    check_positive(args.grid_half_width, "--grid-half-width")
    spheres, a_max = _spheres(args)
    robot = build_robot(args)
    goal = as_array(args.goal, "--goal (m)", (3,))
    robot.ik_solutions(goal).raise_if_empty(robot.name)
    start = None if args.start is None else robot.configuration(robot.check_q(args.start, "--start")[None])[0]
    if args.model:
        gen = load_model(args.model, robot)
    else:
        gen, _ = _learn_cli(robot, args, goal, learn)
    clock = time.process_time if args.latency == "cpu" else time.perf_counter
    lfd_planner = LfdPsoPlanner(robot, gen, space="joint", r_safe=r_safe)
    if duration is None:  # the LfD as the planner follows it (within the robot's limits), then 2 s at the goal
        prob = lfd_planner.problem(goal, start=start)
        duration = float(timed_lfd(prob.t, prob.q_lfd, robot.limits)[0][-1]) + 2.0
    planner = ReactivePlanner(lfd_planner, clock=clock)
    controller = TrackedController(planner, a_max)
    ep = simulate(
        controller, robot, goal, spheres, start=start, rate_hz=rate, t_max=duration, latency=args.latency,
        seed=args.seed,
    )  # fmt: skip
    return ep, robot, goal


def episode_summary(ep, latency: str = "cpu") -> list[str]:
    """The result lines of an episode, in words: collided or not, reached, evasions and stops, latency."""
    d = ep.min_distance
    n_updates = len(ep.statuses) - 1
    stats = ep.latency_stats()
    p95 = stats["cpu_p95"] if latency == "cpu" else stats["p95"]
    collided = (
        f"COLLIDED: the executed motion entered a sphere (deepest {-d * 1e3:.1f} mm)"
        if ep.collided
        else f"clear: the executed motion kept {d * 1e3:.1f} mm from every sphere (true positions, every link, "
        f"every {1e3 * (ep.t[1] - ep.t[0]):g} ms)"
    )
    reached = f"goal reached at {ep.t_reached:.2f} s" if ep.reached else f"goal NOT reached in {ep.t[-1]:.2f} s"
    return [
        collided,
        reached,
        f"{n_updates} updates: {ep.evasions} evasions, {ep.stops} stops; update latency p95 "
        f"{p95 * 1e3:.1f} ms {latency.upper() if latency == 'cpu' else 'wall'} (start {ep.cpu[0]:.2f} s CPU); "
        f"largest jump at a switch {ep.max_jump:.2g} rad",
    ]


def add_react(sub, func) -> None:
    """The ``react`` subcommand's parser; ``func(args)`` runs it."""
    r = sub.add_parser(
        "react",
        help="simulate the online planner (ReactivePlanner) around moving spheres: one episode",
        description="One simulated episode: the arm executes the online planner's motion to --goal while the "
        "spheres of --moving-obstacle move; it is judged against their true positions (exact distances, every "
        "link, every 2 ms). Exit 0 when the motion stayed clear and reached the goal, 1 when it collided or did "
        "not reach, 2 for bad input.",
    )
    robot_options(r)
    r.add_argument("--goal", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"),
                   help="goal point of the end effector in the robot's base frame, metres")  # fmt: skip
    r.add_argument(
        "--moving-obstacle",
        nargs="+",
        type=float,
        action="append",
        metavar="X Y Z R VX VY VZ [A_MAX]",
        help="a moving sphere (repeatable): centre at t = 0 and radius (m), velocity (m/s), and the bound on its "
        "acceleration the planner assumes, m/s^2 (default 1: its predicted sphere grows by 0.5 A_MAX tau^2)",
    )
    r.add_argument("--obstacle", nargs=4, type=float, action="append", metavar=("X", "Y", "Z", "R"),
                   help="a static sphere: centre and radius, metres (repeatable)")  # fmt: skip
    r.add_argument(
        "--accel-walk",
        action="store_true",
        help="the moving spheres' true motion is a random walk of bounded acceleration |a| = A_MAX (seeded by "
        "--seed), not a constant velocity: the prediction is wrong, within its bound",
    )
    r.add_argument("--start", nargs="+", type=float, metavar="Q",
                   help="start configuration, rad (default the robot's home)")  # fmt: skip
    r.add_argument("--duration", type=float, default=None, metavar="S",
                   help="length of the episode, s (default: the learned motion as the planner times it within the "
                   "robot's limits, plus 2 s)")  # fmt: skip
    r.add_argument("--rate", type=float, default=20.0, metavar="HZ",
                   help="update rate, Hz; the budget of an update is one period (default 20)")  # fmt: skip
    r.add_argument(
        "--latency",
        choices=("cpu", "wall"),
        default="cpu",
        help="the measured time that delays each new motion and that the budget runs on: the CPU time of the "
        "call (what an idle machine takes; default) or its wall time",
    )
    r.add_argument("--r-safe", type=float, default=0.01, metavar="M",
                   help="clearance the planner keeps, metres (default 0.01)")  # fmt: skip
    r.add_argument("--method", choices=("mpg", "rtg"), default="mpg", help="generalization (default mpg)")
    r.add_argument(
        "--grid-half-width",
        type=float,
        default=0.04,
        metavar="M",
        help="for a robot without a preset grid: half-width of the grid of synthetic demonstrations around the "
        "goal, metres (default 0.04)",
    )
    r.add_argument("--model", metavar="MODEL.npz", help="a model written by 'lfdpso-pin fit'")
    r.add_argument("--seed", type=int, default=0, help="seed of the spheres' random walks (default 0)")
    r.add_argument("--html", metavar="FILE.html", help="also write the episode as a MeshCat page")
    r.add_argument("--loop", action="store_true", help="loop the animation of --html")
    r.set_defaults(func=func)
