"""The options of the ``lfdpso-pin`` commands: the parser, the argument types and the option groups.

Every length is in metres, every angle in radians. The ``plan`` command's defaults are
:class:`~lfdpso_pin.app.settings.PlanSettings`' (:func:`_settings_defaults`), so that ``plan`` and
``batch`` agree.

Private module: the public face is :func:`lfdpso_pin.cli.build_parser`.
"""

from __future__ import annotations

import argparse
import re


def _settings_defaults(plan_parser) -> None:
    """The `plan` defaults are PlanSettings' (one source, so that `plan` and `batch` agree)."""
    from .settings import PlanSettings

    dests = {a.dest for a in plan_parser._actions}
    plan_parser.set_defaults(**{k: v for k, v in PlanSettings.defaults().items() if k in dests})


def _lock_arg(text: str) -> tuple[str, float]:
    """``JOINT=VALUE`` of ``--lock``."""
    joint, sep, value = text.partition("=")
    try:
        if not sep or not joint.strip():
            raise ValueError
        return joint.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected JOINT=VALUE (a joint name and a number), got {text!r}") from None


def _samples_arg(text: str) -> int | str:
    """``--samples N`` or ``--samples auto``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number or 'auto', got {text!r}") from None


_NEGATIVE_NUMBER = re.compile(r"^-(?:(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """One-line usage errors (exit code 2), like every other bad input.

    Any float is accepted as an option's value: argparse takes a token starting with ``-`` for an
    option unless it matches its negative-number pattern, which has no exponent (``-1.2e-05``)
    and no ``-inf``. The pattern is widened here, for every parser and subparser.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def robot_options(sp, required: bool = False) -> None:
    """The robot of a command: a preset or a URDF, its end effector, meshes, collision model, locks and home."""
    sp.add_argument(
        "--robot",
        required=required,
        default=None if required else "paper-arm",
        help="a preset (paper-arm, ur5, panda: each with its demonstration grid and home) or a "
        "URDF path" + ("" if required else " (default paper-arm)"),
    )
    sp.add_argument("--ee-frame", metavar="FRAME", help="end-effector frame of a URDF robot (presets have theirs)")
    sp.add_argument(
        "--package-dir",
        action="append",
        metavar="DIR",
        help="folder where the URDF's package:// mesh paths resolve (repeatable); for example-robot-"
        "data: python -c 'import lfdpso_pin; print(lfdpso_pin.example_robot_data_dir())'",
    )
    sp.add_argument(
        "--srdf",
        metavar="FILE",
        help="the SRDF of a URDF robot: its disabled pairs are not checked for self-collision (presets have "
        "theirs; without one, pairs in contact at the home posture are not checked)",
    )
    sp.add_argument(
        "--collision",
        choices=("primitive", "mesh"),
        help="a preset's collision model: primitive (panda: capsules, cylinders, spheres; the default) or "
        "mesh (panda: its collision meshes as convex hulls, as MoveIt checks it; ur5 has only mesh)",
    )
    sp.add_argument(
        "--lock",
        action="append",
        type=_lock_arg,
        metavar="JOINT=VALUE",
        help="lock a joint at a value, rad or m (repeatable), e.g. the Panda's fingers open: "
        "--lock panda_finger_joint1=0.04 --lock panda_finger_joint2=0.04",
    )
    sp.add_argument(
        "--joint-limits",
        metavar="FILE",
        help="a MoveIt joint_limits.yaml: its accelerations (and velocities, jerks) override the robot's "
        "(the URDF's velocities; presets carry their MoveIt configuration's accelerations)",
    )
    sp.add_argument(
        "--home",
        nargs="+",
        type=float,
        metavar="Q",
        help="home posture of a URDF robot: one angle per joint, rad (the start of its synthetic "
        "demonstrations and LfD; default the neutral configuration clipped into the joint limits)",
    )


def query_options(sp, goals: bool = False) -> None:
    """The robot and the goal of ``lfd`` and ``plan`` (``goals``: also a pose or configuration goal, and a start),
    and where the generalizer comes from."""
    robot_options(sp)
    sp.add_argument(
        "--query",
        nargs=3,
        type=float,
        required=not goals,
        metavar=("X", "Y", "Z"),
        help="goal point of the end effector in the robot's base frame, metres (the paper's: 0.12 -0.04 0.04)"
        + ("; or give --goal-pose or --goal-config instead" if goals else ""),
    )
    if goals:
        sp.add_argument(
            "--goal-pose",
            nargs=7,
            type=float,
            metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
            help="goal pose of the end-effector frame in the base frame: position in metres, then the "
            "orientation as a unit quaternion in the order x y z w (as ROS writes it); planned in joint space",
        )
        sp.add_argument(
            "--goal-config",
            nargs="+",
            type=float,
            metavar="Q",
            help="goal configuration: one joint angle per degree of freedom, rad (or a Pinocchio "
            "configuration, nq values), reached exactly; planned in joint space",
        )
        sp.add_argument(
            "--start",
            nargs="+",
            type=float,
            metavar="Q",
            help="start configuration: one joint angle per degree of freedom, rad (or nq values); "
            "inside the joint limits and clear of the obstacles (default: the robot's home)",
        )
    sp.add_argument(
        "--method",
        choices=("mpg", "rtg"),
        default="mpg",
        help="generalization: mpg (GPR for w, tau, g) or rtg (GPR for tau, g; LWR for w); default mpg",
    )
    sp.add_argument(
        "--grid-half-width",
        type=float,
        default=0.04,
        metavar="M",
        help="for a robot without a preset grid: half-width of the 3 x 5 x 5 grid of synthetic "
        "demonstrations around the query, metres (default 0.04)",
    )
    sp.add_argument(
        "--model",
        metavar="MODEL.npz",
        help="a model written by 'lfdpso-pin fit' (your recorded demonstrations), instead of "
        "learning from synthetic demonstrations",
    )


def plan_options(plan) -> None:
    """The ``plan`` command's options after its goal: obstacles, scenes, the planner's settings, the outputs;
    their defaults are PlanSettings'."""
    plan.add_argument(
        "--obstacle",
        nargs=4,
        type=float,
        action="append",
        metavar=("X", "Y", "Z", "R"),
        help="a sphere: centre and radius, metres (repeatable)",
    )
    plan.add_argument(
        "--scene",
        action="append",
        metavar="FILE",
        help="scene file: JSON (spheres, boxes, capsules, cylinders, cones, meshes, point clouds; see "
        "lfdpso_pin.scene), a MoveIt planning scene (.yaml) or an RViz .scene file; repeatable, combinable "
        "with --obstacle; all but spheres need --space joint",
    )
    plan.add_argument(
        "--allow",
        action="append",
        metavar="LINK:OBJECT",
        help="a robot link allowed to touch a scene object (repeatable), e.g. a base bolted to its table: "
        "--allow panda_link0:table; added to a MoveIt scene's allowed_collision_matrix",
    )
    plan.add_argument(
        "--request",
        metavar="FILE.yaml",
        help="a MoveIt motion-plan request (MotionBenchMaker's request*.yaml): its start state and goal joint "
        "constraints become --start and --goal-config (joints the robot locks, e.g. --lock'ed fingers, are "
        "ignored); planned in joint space",
    )
    plan.add_argument(
        "--space",
        choices=("cartesian", "joint"),
        default=None,
        help="cartesian: the paper's method, the end-effector point against spheres; joint: the "
        "joint trajectory, every link against every obstacle with exact Coal distances "
        "(default cartesian for --query; joint for --goal-pose, --goal-config and --request, the only "
        "space that plans to them)",
    )
    plan.add_argument(
        "--optimizer",
        choices=("pso", "gaussian"),
        default="pso",
        help="the swarm: pso (canonical, constriction coefficients) or gaussian (Krohling's "
        "Gaussian swarm, eq. 6); default pso",
    )
    plan.add_argument(
        "--penalty",
        choices=("graded", "binary"),
        default="graded",
        help="obstacle term: binary (the paper's count, eq. 13) or graded (the count plus the "
        "penetration depth); default graded",
    )
    plan.add_argument(
        "--parameterization",
        choices=("rbf", "raw"),
        default="rbf",
        help="modification: rbf (10 smooth bumps per dimension) or raw (one offset per waypoint, "
        "the paper's); default rbf",
    )
    # speed (#15): the hybrid planner is the default; --no-polish is the paper's swarm alone.
    plan.add_argument(
        "--polish",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="after a short swarm, polish the best trajectory on the analytic gradient of the fitness "
        "(joint space: Gauss-Newton, then L-BFGS-B on the raw waypoints; Cartesian: L-BFGS-B; default); "
        "--no-polish runs the paper's swarm alone",
    )
    plan.add_argument(
        "--particles", type=int, default=None, help="swarm size (default 20 with --polish, 100 with --no-polish)"
    )
    plan.add_argument(
        "--iterations", type=int, default=None, help="swarm iterations (default 10 with --polish, 200 with --no-polish)"
    )
    plan.add_argument(
        "--r-safe",
        type=float,
        default=0.001,
        metavar="M",
        help="safety margin R_safe, metres (default 0.001, the paper's 0.1 cm)",
    )
    plan.add_argument(
        "--position-tol",
        type=float,
        metavar="M",
        help="goal position tolerance, metres (default 0.001): a plan ending farther is not a success",
    )
    plan.add_argument(
        "--orientation-tol",
        type=float,
        metavar="RAD",
        help="goal orientation tolerance of a pose or configuration goal, rad (default 0.01)",
    )
    plan.add_argument(
        "--time-limit",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds after which the global search (run only when the plan around the LfD is not clear, "
        "joint space) starts no new stage and RRT-Connect stops: a cap, the stages have budgets of their own "
        "(default 10)",
    )
    plan.add_argument("--seed", type=int, default=0, help="seed of the swarm: the same seed, the same plan (default 0)")
    plan.add_argument("--out", default="plan.npz", metavar="FILE.npz", help="output plan (default plan.npz)")
    plan.add_argument(
        "--export",
        metavar="FILE",
        help="also write the motion in time, sampled every 10 ms: .csv (time, positions, velocities, accelerations), "
        ".json or .yaml (a trajectory_msgs/JointTrajectory)",
    )
    plan.add_argument(
        "--velocity-scale",
        type=float,
        default=1.0,
        metavar="F",
        help="fraction of the robot's velocity limits the motion may use, in (0, 1] (MoveIt's scaling factor; "
        "default 1)",
    )
    plan.add_argument(
        "--acceleration-scale",
        type=float,
        default=1.0,
        metavar="F",
        help="fraction of the robot's acceleration limits, in (0, 1] (default 1)",
    )
    plan.add_argument("--html", metavar="FILE.html", help="also write a MeshCat scene as a static HTML page")
    plan.add_argument("--viewer", action="store_true", help="serve a live MeshCat viewer on 127.0.0.1 until Ctrl-C")
    plan.add_argument("--loop", action="store_true", help="loop the animation of --html / --viewer")
    plan.add_argument("--no-progress", action="store_true", help="no progress bar")
    _settings_defaults(plan)
