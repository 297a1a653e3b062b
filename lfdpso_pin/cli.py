"""Command line: ``lfdpso-pin lfd | plan | batch | demo``.

All lengths are metres. Bad input exits with code 2 and a one-line message, no traceback.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from .errors import ExtrapolationWarning, LfdPsoError


def _robot(spec: str, ee_frame: str | None):
    from .robot import ROBOT_NAMES, Robot, load_robot

    if spec in ROBOT_NAMES:
        return load_robot(spec)
    if spec.endswith(".urdf") or Path(spec).exists():
        if not ee_frame:
            raise LfdPsoError("a URDF robot needs --ee-frame NAME")
        return Robot.from_urdf(spec, ee_frame)
    return load_robot(spec)  # raises the unknown-name error


def _goals(robot, query, half_width: float):
    """The robot's goal grid, or for a user URDF a 3 x 5 x 5 grid around the query."""
    from .demonstrations import goal_grid

    try:
        return goal_grid(robot)
    except LfdPsoError:
        pass
    q = np.asarray(query, dtype=float)
    h = half_width
    g = np.stack(np.meshgrid(q[0] + np.linspace(-h, h, 3), q[1] + np.linspace(-h, h, 5),
                             q[2] + np.linspace(-h, h, 5), indexing="ij"), -1)
    return g.reshape(-1, 3)


def learn(robot, method: str = "mpg", goals=None):
    """Demonstrations on the robot's grid, then the fitted generalizer (MPG or RTG)."""
    from .demonstrations import make_demonstrations
    from .generalization import MPG, RTG

    demos = make_demonstrations(robot, goals)
    cls = {"mpg": MPG, "rtg": RTG}[method]
    return cls().fit(demos.queries, demos), demos


def _cmd_lfd(args) -> int:
    robot = _robot(args.robot, args.ee_frame)
    gen, _ = learn(robot, args.method, _goals(robot, args.query, args.grid_half_width))
    t, q = gen.predict(np.array(args.query))
    ee = robot.fk_batch(q)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, t=t, q=q, ee=ee)
    print(f"wrote {out}: {len(t)} samples, goal error {np.linalg.norm(ee[-1] - args.query) * 1000:.3f} mm")
    return 0


def _cmd_plan(args) -> int:
    # One path settings -> planner -> plan, shared with `batch` (issue #12): same settings, same plan.
    from ._settings import PlanSettings, plan_from_settings

    if not args.obstacle and getattr(args, "scene", None) is None:
        raise LfdPsoError("give at least one --obstacle X Y Z R")
    plan = plan_from_settings(PlanSettings.from_args(args), progress=not args.no_progress)
    robot = plan.robot
    path = plan.save(args.out)
    r = plan.report
    print(f"wrote {path}: fitness {r['fitness_initial']:.4g} -> {r['fitness_final']:.4g}, "
          f"collision_free={plan.collision_free}, goal error {r['goal_error_m'] * 1000:.3f} mm, "
          f"{r['wall_time_s']:.2f} s")
    if args.html:
        print(f"wrote {plan.to_html(args.html)}")
    if args.viewer:
        from .viz import show_plan

        show_plan(plan, robot).block()  # prints the 127.0.0.1 URL; Ctrl-C stops the server
    return 0


class _Deferred:
    """Placeholder generalizer while the planner's settings are validated."""

    def predict(self, query):  # pragma: no cover - replaced before use
        raise RuntimeError("generalizer not fitted")


def _cmd_demo(args) -> int:
    """Run a script of the top-level ``demos/`` folder, which the wheel ships as ``lfdpso_pin.demos``."""
    import importlib.resources
    import runpy

    script = importlib.resources.files("lfdpso_pin.demos") / f"{args.name}.py"
    argv = ["--out", args.out, "--particles", str(args.particles), "--iterations", str(args.iterations)]
    argv += ["--no-progress"] * args.no_progress + ["--no-html"] * args.no_html
    saved = sys.argv
    sys.argv = [str(script), *argv]
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as exc:
        return int(exc.code or 0)
    finally:
        sys.argv = saved
    return 0


# ---------------------------------------------------------------------------- batch (issue #12)
def _cmd_batch(args) -> int:
    from .batch import run_batch

    try:
        summary = run_batch(args.problems, args.out, workers=args.workers, scheduler=args.scheduler,
                            progress=not args.no_progress)
    except KeyboardInterrupt:
        # run_batch has shut its cluster down; results.jsonl holds every problem completed so far.
        print("lfdpso-pin batch: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    for line, pid, message in summary.errors[:5]:
        print(f"lfdpso-pin batch: line {line}{f' ({pid})' if pid else ''}: {message}", file=sys.stderr)
    if len(summary.errors) > 5:
        print(f"lfdpso-pin batch: ... {len(summary.errors) - 5} more errors in results.jsonl", file=sys.stderr)
    print(summary.line())
    return 1 if summary.n_error else 0


def _add_batch(sub) -> None:
    b = sub.add_parser("batch", help="plan every problem of a JSONL file on a Dask cluster (local or remote)",
                       description="Plan every problem of a JSONL file on a Dask cluster. Writes OUT/<id>.npz and "
                                   "OUT/results.jsonl as problems complete; run again to resume. Exit 0 when every "
                                   "problem succeeded, 1 when some failed, 2 for bad arguments, 130 on Ctrl-C.")
    b.add_argument("problems", help="JSONL file: one object per line with an id and the plan settings in snake "
                                    "case (query, obstacles, robot, space, seed, particles, ...)")
    b.add_argument("--out", required=True, help="output folder: <id>.npz plans and results.jsonl")
    where = b.add_mutually_exclusive_group(required=True)
    where.add_argument("--workers", type=int, metavar="N",
                       help="start a local cluster of N single-threaded worker processes on 127.0.0.1")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="connect to a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    b.add_argument("--no-progress", action="store_true")
    b.set_defaults(func=_cmd_batch)


def _settings_defaults(plan_parser) -> None:
    """The `plan` defaults are PlanSettings' (one source, so that `plan` and `batch` agree)."""
    from ._settings import PlanSettings

    dests = {a.dest for a in plan_parser._actions}
    plan_parser.set_defaults(**{k: v for k, v in PlanSettings.defaults().items() if k in dests})


class _Parser(argparse.ArgumentParser):
    """One-line usage errors (exit code 2), like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="lfdpso-pin", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        sp.add_argument("--robot", default="paper-arm", help="paper-arm, ur5, panda, or a URDF path")
        sp.add_argument("--ee-frame", help="end-effector frame (for a URDF)")
        sp.add_argument("--query", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"))
        sp.add_argument("--method", choices=("mpg", "rtg"), default="mpg")
        sp.add_argument("--grid-half-width", type=float, default=0.04,
                        help="for a URDF robot: half-width (m) of the demonstration grid around the query")

    lfd = sub.add_parser("lfd", help="the LfD trajectory of a query (demos -> DMP -> MPG/RTG)")
    common(lfd)
    lfd.add_argument("--out", default="lfd.npz")
    lfd.set_defaults(func=_cmd_lfd)

    plan = sub.add_parser("plan", help="adapt the LfD trajectory around obstacles with a swarm")
    common(plan)
    plan.add_argument("--obstacle", nargs=4, type=float, action="append", metavar=("X", "Y", "Z", "R"))
    plan.add_argument("--space", choices=("cartesian", "joint"), default="cartesian")
    plan.add_argument("--optimizer", choices=("pso", "gaussian"), default="pso")
    plan.add_argument("--penalty", choices=("graded", "binary"), default="graded")
    plan.add_argument("--parameterization", choices=("rbf", "raw"), default="rbf")
    plan.add_argument("--particles", type=int, default=100)
    plan.add_argument("--iterations", type=int, default=200)
    plan.add_argument("--r-safe", type=float, default=0.001)
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--out", default="plan.npz")
    plan.add_argument("--html", help="also write a MeshCat scene as a static HTML page")
    plan.add_argument("--viewer", action="store_true", help="serve a live MeshCat viewer on 127.0.0.1")
    plan.add_argument("--no-progress", action="store_true")
    plan.set_defaults(func=_cmd_plan)
    _settings_defaults(plan)

    _add_batch(sub)

    demo = sub.add_parser("demo", help="the paper's experiment (paper) or the whole-arm Panda demo (panda)")
    demo.add_argument("name", choices=("paper", "panda"))
    demo.add_argument("--out", default=None, help="output folder (default results/NAME)")
    demo.add_argument("--particles", type=int, default=100)
    demo.add_argument("--iterations", type=int, default=200)
    demo.add_argument("--no-progress", action="store_true")
    demo.add_argument("--no-html", action="store_true")
    demo.set_defaults(func=_cmd_demo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "out", "") is None:
        args.out = f"results/{args.name}"

    def one_line_warning(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = one_line_warning
    warnings.simplefilter("always", ExtrapolationWarning)
    try:
        return args.func(args)
    except LfdPsoError as exc:
        print(f"lfdpso-pin: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
