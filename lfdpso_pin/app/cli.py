"""Command line: ``lfdpso-pin lfd | plan | react | batch | fit | demo``.

All lengths are metres, angles radians. Bad input exits with code 2 and a one-line message, no
traceback; ``plan`` exits 0 only when its plan succeeded, 1 when it wrote a plan that did not.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from .._base.io import check_output, save_npz
from .._base.validation import as_array, check_positive
from ..errors import ExtrapolationWarning, LfdPsoError, PredictionWarning
from .options import (  # noqa: F401 (re-exported: the parser's pieces lived here)
    _NEGATIVE_NUMBER,
    _lock_arg,
    _Parser,
    _samples_arg,
    _settings_defaults,
    plan_options,
    query_options,
    robot_options,
)
from .settings import _learn_cli, build_robot, learn, load_model
from .summary import summary

#: ``lfd`` warns (and records in its file) when the LfD trajectory ends farther than this from the
#: query, in metres. Inside the demonstration grid the paper arm's LfD ends within ~1 mm.
LFD_GOAL_TOLERANCE = 0.005
#: ``fit`` warns when the median leave-one-out goal error of the model exceeds this, in metres: the same 5 mm.
#: Recordings that cover their goals give ~1 mm (40 Panda or xArm7 recordings: 0.86 and 0.95 mm).
LOO_GOAL_TOLERANCE = LFD_GOAL_TOLERANCE


# The robot, the generalizer and the obstacles of a request are built in app.build (issue #12), shared with the
# batch workers, which cannot import the CLI: build_robot, _goals, learn, _learn_cli and load_model live there.


def _checked_request(args):
    """The robot and the query, checked before any learning: output paths, grid, query, reach."""
    out = check_output(args.out, "--out", npz=True)
    if getattr(args, "html", None) is not None:
        check_output(args.html, "--html")
    check_positive(args.grid_half_width, "--grid-half-width")
    robot = build_robot(args)
    query = as_array(args.query, "query", (3,))
    robot.ik_solutions(query).raise_if_empty(robot.name)  # UnreachableError now, not after learning
    return robot, query, out


def _cmd_lfd(args) -> int:
    """Write the LfD trajectory (``t``, ``q``, ``ee``) and what was checked about it.

    Besides the arrays, the file records ``query``, ``goal_error_m`` (FK of the last sample to the
    query), ``goal_tolerance_m``, ``samples_outside_joint_limits`` and ``ok`` (both checks pass);
    a failed check is also a one-line warning. The LfD is written as predicted, never clipped.
    """
    robot, query, out = _checked_request(args)
    tol = check_positive(args.goal_tolerance, "--goal-tolerance")
    gen = _generalizer(robot, args)
    t, q = gen.predict(query)
    ee = robot.fk_batch(q)
    # The LfD is not clipped here (plan clips it): say what is wrong with it, and record it.
    outside = (q < robot.lower - 1e-9) | (q > robot.upper + 1e-9)
    n_out = int(outside.any(axis=1).sum())
    err = float(np.linalg.norm(ee[-1] - query))
    if n_out:
        j = int(np.flatnonzero(outside.any(axis=0))[0])
        warnings.warn(
            f"the LfD trajectory leaves the joint limits at {n_out} of {len(t)} samples "
            f"(first joint {robot.model.names[j + 1]!r})",
            PredictionWarning,
            stacklevel=2,
        )
    if err > tol:
        warnings.warn(
            f"the LfD trajectory ends {err * 1000:.3g} mm from the query, more than the "
            f"--goal-tolerance {tol * 1000:.3g} mm",
            PredictionWarning,
            stacklevel=2,
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    # Saved arrays named q are Pinocchio configurations (nq; (cos, sin) pairs for continuous joints).
    path = save_npz(
        out,
        t=t,
        q=robot.configuration(q),
        ee=ee,
        query=query,
        goal_error_m=np.array(err),
        goal_tolerance_m=np.array(tol),
        samples_outside_joint_limits=np.array(n_out),
        ok=np.array(n_out == 0 and err <= tol),
    )
    print(f"wrote {path}: {len(t)} samples, goal error {err * 1000:.3f} mm")
    return 0


def _cmd_plan(args) -> int:
    # One path settings -> robot -> planner -> plan, shared with `batch` (#12): same settings, same plan.
    from .settings import PlanSettings, plan_from_settings

    out = check_output(args.out, "--out", npz=True)
    if args.html is not None:
        check_output(args.html, "--html")
    if args.export is not None:
        from ..planning.export import SUFFIXES

        if Path(args.export).suffix.lower() not in SUFFIXES:
            raise LfdPsoError(f"--export {args.export}: the suffix must be one of {', '.join(SUFFIXES)}")
        check_output(args.export, "--export")
    check_positive(args.grid_half_width, "--grid-half-width")
    # Named as the user gave them (PlanSettings checks them too, under their JSONL names) (#34.6).
    check_positive(args.position_tol, "--position-tol")
    check_positive(args.orientation_tol, "--orientation-tol")
    if not args.obstacle and not args.scene:
        raise LfdPsoError("give at least one --obstacle X Y Z R or --scene FILE")
    if args.request is not None:
        _request_to_args(args)
    settings = PlanSettings.from_args(args)
    # `learn` is passed as this module's (tests replace cli.learn by a tripwire).
    plan = plan_from_settings(settings, learn=learn, progress=not args.no_progress)
    robot = plan.robot
    path = plan.save(out)
    print(f"wrote {path}")
    print(summary(plan))
    if args.space is None and settings.space == "joint":  # the default space of this goal (#34.3): say so
        kind = "pose" if settings.goal_pose is not None else "configuration"
        print(
            f"joint space: chosen for the {kind} goal (no --space given; Cartesian space, the paper's method, "
            "plans to end-effector positions only)"
        )
    status = 0 if plan.success else 1
    if args.export:
        print(f"wrote {plan.export(args.export)}")
    if args.html:
        print(f"wrote {plan.to_html(args.html, loop=args.loop)}")
    if args.viewer:
        from ..viz.viewer import show_plan

        viewer = show_plan(plan, robot, loop=args.loop)
        print(f"MeshCat viewer: {viewer.url} (Ctrl-C to stop the viewer)", flush=True)
        viewer.block()
    return status


def _cmd_react(args) -> int:
    """One simulated episode of the online planner (#33): its verdict in words; 0 only when clear and reached."""
    from .react import episode_summary, run_react

    ep, robot, goal = run_react(args)
    for line in episode_summary(ep, args.latency):
        print(line)
    if args.html:
        from ..viz.viewer import episode_to_html

        print(f"wrote {episode_to_html(ep, robot, goal, args.html, loop=args.loop)}")
    return 0 if ep.reached and not ep.collided else 1


def _request_to_args(args) -> None:
    """``--request FILE``: the request's start and goal as ``--start`` and ``--goal-config`` (the settings, and so
    the saved plan, record the configurations themselves)."""
    from ..world.moveit import load_request

    given = [o for o, k in (("--query", "query"), ("--goal-pose", "goal_pose"), ("--goal-config", "goal_config"),
                            ("--start", "start")) if getattr(args, k, None) is not None]  # fmt: skip
    if given:
        raise LfdPsoError(f"--request gives the start and the goal: leave out {', '.join(given)}")
    request = load_request(args.request, build_robot(args))
    args.start, args.goal_config = tuple(request.start.tolist()), tuple(request.goal.tolist())


# ---------------------------------------------------------------- fit and --model (recorded demonstrations)
def _generalizer(robot, args):
    """The model of ``--model`` (checked against the robot), else one learned from synthetic demonstrations."""
    if getattr(args, "model", None):
        return load_model(args.model, robot)
    gen, _ = _learn_cli(robot, args, np.asarray(args.query, dtype=float), learn)
    return gen


def _cmd_fit(args) -> int:
    from ..learning.demonstrations import fit_report, load_demonstrations
    from ..learning.generalization import MPG, RTG

    out = check_output(args.out, "--out", npz=True)
    robot = build_robot(args)
    methods = ("mpg", "rtg") if args.method == "auto" else (args.method,)
    kind = "pose" if args.pose else "position"
    n_samples = None if args.samples == "auto" else args.samples
    for m in methods:
        {"mpg": MPG, "rtg": RTG}[m](n_samples=n_samples, query_kind=kind)._check_settings()  # before any file
    demos = load_demonstrations(args.demos, robot, queries=args.queries)  # every file checked first
    if args.pose and args.queries:
        raise LfdPsoError("--pose learns from the demonstrations' goal poses: leave out --queries")
    if args.samples == "auto":
        from ..learning.sampling import max_waypoint_step, sample_count

        n_samples = sample_count(robot, demos)
        print(
            f"--samples auto: {n_samples} samples, so that no link point moves more than "
            f"{1000 * max_waypoint_step():.3g} mm between waypoints along the demonstrations"
        )
    fitted = {}
    for m in methods:
        model = {"mpg": MPG, "rtg": RTG}[m](n_samples=n_samples, query_kind=kind).fit(None, demos)
        fitted[m] = (model, fit_report(model, demos, robot))
    # auto: the generalizer whose leave-one-out goal error (median) is the smaller.
    method = min(fitted, key=lambda m: np.median(fitted[m][1]["loo_goal_error_m"]))
    model, report = fitted[method]
    if len(fitted) > 1:
        errs = ", ".join(f"{m.upper()} {np.median(r['loo_goal_error_m']) * 1e3:.3g} mm" for m, (_, r) in fitted.items())
        print(f"--method auto: leave-one-out goal error (median) {errs}: {method.upper()}")
    loo = float(np.median(report["loo_goal_error_m"]))
    if loo > LOO_GOAL_TOLERANCE:
        other = {"mpg": "rtg", "rtg": "mpg"}[method]
        warnings.warn(
            f"the leave-one-out goal error (median {loo * 1e3:.3g} mm) exceeds {LOO_GOAL_TOLERANCE * 1e3:g} mm: "
            "queries between the demonstrations will be reached this far off. Try "
            + (f"--method {other} or --method auto, " if args.method != "auto" else "")
            + "more demonstrations spread over the goals you will ask for, or demonstrations of one shape",
            PredictionWarning,
            stacklevel=2,
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    path = model.save(out)
    d, n = report["durations_s"], report["n_samples"]
    fe, ge, te = report["fit_error_rad"] * 1e3, report["loo_goal_error_m"] * 1e3, report["loo_duration_error"] * 100
    print(
        f"{report['n_demos']} demonstrations on {robot.name} ({len(demos.joint_names)} joints): durations "
        f"{d.min():.3g}-{d.max():.3g} s (median {np.median(d):.3g} s), {n.min()}-{n.max()} samples"
    )
    rms = report["fit_rms_rad"] * 1e3
    print(
        f"DMP fit error (rollout vs samples, sensor noise included): median {np.median(fe):.3g} mrad, "
        f"max {fe.max():.3g} mrad; RMS median {np.median(rms):.3g} mrad (about the sensor noise if the DMP "
        "follows the motion)"
    )
    worst = Path(demos.sources[int(np.argmax(ge))]).name
    oe = report["loo_orientation_error_rad"]
    print(
        f"leave-one-out goal error: median {np.median(ge):.3g} mm, max {ge.max():.3g} mm ({worst}); "
        f"orientation error: median {np.median(oe):.3g} rad, max {oe.max():.3g} rad; "
        f"duration error: median {np.median(te):.2g} %, max {te.max():.2g} %"
    )
    print(f"wrote {path}: {type(model).__name__}, predictions of {model.n_samples_} samples")
    return 0


def _cmd_demo(args) -> int:
    """Run a script of the top-level ``demos/`` folder, which the wheel ships as ``lfdpso_pin.demos``."""
    import importlib.resources
    import runpy

    from ..optimize.swarm import PSO

    # Checked before the script learns anything or creates its folder.
    check_output(args.out, "--out", folder=True)
    PSO(args.particles, args.iterations)  # the swarm's own checks of --particles and --iterations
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
        scales = {k: getattr(args, k) for k in ("velocity_scale", "acceleration_scale") if getattr(args, k) is not None}
        summary = run_batch(
            args.problems,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            defaults=scales,
        )
    except KeyboardInterrupt:
        # run_batch has shut its cluster down; results.jsonl holds every problem completed so far.
        print("lfdpso-pin batch: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    for note in summary.notes:
        print(f"lfdpso-pin batch: {note}", file=sys.stderr)
    for line, pid, message in summary.errors[:5]:
        print(f"lfdpso-pin batch: line {line}{f' ({pid})' if pid else ''}: {message}", file=sys.stderr)
    if len(summary.errors) > 5:
        print(f"lfdpso-pin batch: ... {len(summary.errors) - 5} more errors in results.jsonl", file=sys.stderr)
    print(summary.line())
    return 1 if summary.n_error or summary.n_unsuccessful else 0


def _add_batch(sub) -> None:
    b = sub.add_parser(
        "batch",
        help="plan every problem of a JSONL file on a Dask cluster (local or remote)",
        description="Plan every problem of a JSONL file on a Dask cluster. Writes OUT/<id>.npz and "
        "OUT/results.jsonl as problems complete; run again to resume. Exit 0 when every "
        "problem was planned and every plan succeeded, 1 when some failed or a plan did not "
        "succeed, 2 for bad arguments, 130 on Ctrl-C.",
    )
    b.add_argument(
        "problems",
        help="JSONL file: one object per line with an id and the plan settings in snake "
        "case (query, goal_pose, goal_config, start, obstacles, robot, space, seed, particles, polish, model, "
        "position_tol, ...); goal_pose is [x, y, z, qx, qy, qz, qw] (m; quaternion x y z w)",
    )
    b.add_argument("--out", required=True, help="output folder: <id>.npz plans and results.jsonl")
    where = b.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="start a local cluster of N single-threaded worker processes on 127.0.0.1",
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="connect to a running Dask scheduler, e.g. tcp://127.0.0.1:8786"
    )
    b.add_argument("--no-progress", action="store_true", help="no progress bar over the completed problems")
    for name, what in (("velocity", "velocity"), ("acceleration", "acceleration")):
        b.add_argument(
            f"--{name}-scale",
            type=float,
            metavar="F",
            help=f"fraction of the robot's {what} limits, in (0, 1], for every problem whose line has no "
            f"{name}_scale key (default 1)",
        )
    b.set_defaults(func=_cmd_batch)


def build_parser() -> argparse.ArgumentParser:
    import lfdpso_pin  # the package itself sits on top of every module (as in batch._versions)

    # The module docstring is reStructuredText: its ``literals`` read as plain text in a terminal.
    description = __doc__.splitlines()[0].replace("``", "") + " Units: metres, radians, seconds."
    p = _Parser(prog="lfdpso-pin", description=description)
    p.add_argument(
        "--version", action="version", version=f"%(prog)s {lfdpso_pin.__version__}", help="print the version and exit"
    )
    sub = p.add_subparsers(dest="command", required=True)

    lfd = sub.add_parser("lfd", help="the LfD trajectory of a query (demonstrations -> DMP -> MPG/RTG)")
    query_options(lfd)
    lfd.add_argument(
        "--out",
        default="lfd.npz",
        metavar="FILE.npz",
        help="output: t (N,) s, q (N, nq) configurations, ee (N, 3) m (default lfd.npz)",
    )
    lfd.add_argument(
        "--goal-tolerance",
        type=float,
        default=LFD_GOAL_TOLERANCE,
        metavar="M",
        help=f"warn when the LfD ends farther than this from the query, metres (default {LFD_GOAL_TOLERANCE})",
    )
    lfd.set_defaults(func=_cmd_lfd)

    plan = sub.add_parser(
        "plan",
        help="adapt the LfD trajectory around obstacles (swarm + gradient polish)",
        description="Plan from a start to a goal (exactly one of --query, --goal-pose, --goal-config) around "
        "obstacles. Exit 0 when the plan succeeded (clear, and its goal within --position-tol and "
        "--orientation-tol), 1 when it wrote a plan that did not, 2 for bad input.",
    )
    query_options(plan, goals=True)
    plan_options(plan)
    plan.set_defaults(func=_cmd_plan)

    from .react import add_react

    add_react(sub, _cmd_react)
    _add_batch(sub)

    fit = sub.add_parser("fit", help="learn a model from recorded demonstration files (CSV or npz), once")
    robot_options(fit, required=True)
    fit.add_argument(
        "--demos",
        nargs="+",
        required=True,
        metavar="FILE",
        help="one demonstration per file: CSV 't,<joint names>' (s, rad) or npz (t, q, joint_names)",
    )
    fit.add_argument(
        "--queries",
        metavar="FILE",
        help="query of every demonstration (.csv with a header row, or .npy (M, 3)), metres; "
        "default: the end-effector position at its last sample",
    )
    fit.add_argument(
        "--method",
        choices=("auto", "mpg", "rtg"),
        default="auto",
        help="generalization: mpg, rtg, or auto: both, keeping the one with the smaller leave-one-out goal "
        "error (default auto)",
    )
    fit.add_argument(
        "--pose",
        action="store_true",
        help="learn from goal poses: 6-D queries, the end-effector position at the last sample (m) and its "
        "rotation vector relative to the demonstrations' mean orientation (rad), for planning to --goal-pose",
    )
    fit.add_argument(
        "--samples",
        type=_samples_arg,
        default=None,
        metavar="N|auto",
        help="samples of every predicted trajectory (default 50, the paper's); auto: chosen from the motion, so "
        "that no link point moves more than 2 sqrt(2 R R_safe) between waypoints along the demonstrations "
        "(20 mm: clear of a 5 cm sphere with R_safe = 1 mm; 50 to 400 samples)",
    )
    fit.add_argument("--out", default="model.npz", metavar="FILE.npz", help="output model (default model.npz)")
    fit.set_defaults(func=_cmd_fit)

    demo = sub.add_parser("demo", help="the paper's experiment (paper) or the whole-arm Panda demo (panda)")
    demo.add_argument("name", choices=("paper", "panda"), help="which demo (the scripts of demos/)")
    demo.add_argument("--out", default=None, help="output folder (default results/NAME)")
    demo.add_argument("--particles", type=int, default=100, help="swarm size (default 100, the paper's)")
    demo.add_argument("--iterations", type=int, default=200, help="swarm iterations (default 200, the paper's)")
    demo.add_argument("--no-progress", action="store_true", help="no progress bars")
    demo.add_argument("--no-html", action="store_true", help="skip the MeshCat pages")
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
    warnings.simplefilter("always", PredictionWarning)
    try:
        return args.func(args)
    except LfdPsoError as exc:
        print(f"lfdpso-pin: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (OSError, MemoryError) as exc:  # disk full, file-size limit, no memory: one line too
        print(f"lfdpso-pin: error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lfdpso-pin: interrupted", file=sys.stderr)
        return 130  # 128 + SIGINT, as shells report it


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
