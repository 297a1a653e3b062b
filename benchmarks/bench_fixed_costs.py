"""What a plan pays once: its problem (GPR, goal IK, DMP rollout), its LfD checks, verdict, report and timing.

On ``bench_planners``' scenes (``harness.make_scenes``, seed 0; the Panda in joint space, the paper arm in joint
and Cartesian space), ``LfdPsoPlanner`` at its defaults, one plan per scene (``plan(query, seed=0)``, a planner
per scene built beforehand): the CPU time (``time.process_time``) of each once-per-plan part, by wrapping the
library's methods of that name (a part's time includes what it calls), the plan's total, its final fitness, its
verdict and a digest of its waypoints and motion (two checkouts that plan alike print the same digests).

``--against PYTHON`` times another installation of the library too (e.g. the main branch's venv), in separate
processes that alternate run by run (``--repeat`` each), and prints both side by side: per scene the median
over the runs, then the median over the scenes.

Usage::

    python benchmarks/bench_fixed_costs.py [--quick] [--out results/bench] [--against /path/to/python] [--repeat 3]
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import harness as C  # noqa: E402  (first: it pins the BLAS threads)
import numpy as np

#: (label, module, qualified name): the once-per-plan parts, wrapped by name (absent ones are skipped).
PARTS = [
    ("problem", "lfdpso_pin.planning.problem", "ProblemBuilder.build"),
    ("  goal IK (search, clear tests)", "lfdpso_pin.planning.problem", "goal_configuration"),
    ("  GPR predict + DMP rollout", "lfdpso_pin.planning.problem", "predict"),
    ("  LfD trajectory", "lfdpso_pin.planning.problem", "lfd_trajectory"),
    ("LfD's test (lfd_clear)", "lfdpso_pin.planning.plan_report", "PlanReporter.lfd_clear"),
    ("verdict", "lfdpso_pin.planning.plan_report", "PlanReporter.path_clear"),
    ("verdict", "lfdpso_pin.planning.plan_report", "PlanReporter.verdict"),  # this branch's verdict
    ("report (finish)", "lfdpso_pin.planning.plan_report", "PlanReporter.finish"),
    ("  its arm check (check_path)", "lfdpso_pin.planning.plan_report", "PlanReporter._arm"),
    ("  its fitness terms", "lfdpso_pin.planning.plan_report", "PlanReporter._fitness"),
    ("timing (_within_limits)", "lfdpso_pin.planning.plans", "Plan._within_limits"),
    ("  its preparation", "lfdpso_pin.planning.timing", "prepare"),
    ("swarm", "lfdpso_pin.optimize.swarm", "_Swarm.minimize"),
    ("polish", "lfdpso_pin.planning.stages", "PolishStage.run"),
]
CONFIGS = [("panda", "joint"), ("paper-arm", "joint"), ("paper-arm", "cartesian")]


def _wrap(acc: dict, label: str, module: str, qual: str) -> None:
    owner = importlib.import_module(module)
    *path, name = qual.split(".")
    for p in path:
        owner = getattr(owner, p)
    f = getattr(owner, name)

    @functools.wraps(f)
    def timed(*args, **kwargs):
        c0 = time.process_time()
        try:
            return f(*args, **kwargs)
        finally:
            acc[label] = acc.get(label, 0.0) + time.process_time() - c0

    setattr(owner, name, timed)


def worker(name: str, space: str, n: int) -> list[dict]:
    """One row per scene: CPU seconds per part and in all, fitness, verdict, digests."""
    from lfdpso_pin import LfdPsoPlanner
    from lfdpso_pin.errors import ExtrapolationWarning, TimingWarning

    warnings.simplefilter("ignore", ExtrapolationWarning)
    warnings.simplefilter("ignore", TimingWarning)
    acc: dict = {}
    for label, module, qual in PARTS:
        try:
            _wrap(acc, label, module, qual)
        except (ImportError, AttributeError):
            pass
    robot, _, mpg = C.learned(name)
    scenes = C.make_scenes(robot, mpg, n, 0)
    planners = [LfdPsoPlanner(robot, mpg, sc.obstacles, space=space, r_safe=sc.r_safe) for sc in scenes]
    LfdPsoPlanner(robot, mpg, scenes[0].obstacles, space=space, r_safe=scenes[0].r_safe).plan(scenes[0].query)
    rows = []
    for planner, sc in zip(planners, scenes):
        acc.clear()
        c0 = time.process_time()
        plan = planner.plan(sc.query, seed=0)
        total = time.process_time() - c0
        rep = plan.report
        motion = json.dumps(rep.motion, sort_keys=True, default=str).encode()
        rows.append(
            dict(
                parts=dict(acc),
                total=total,
                fitness=rep.fitness.final,
                clear=bool(plan.collision_free if space == "joint" else rep.ee.collision_free),
                q=hashlib.sha256(np.ascontiguousarray(plan.q).tobytes()).hexdigest()[:12],
                motion=hashlib.sha256(motion).hexdigest()[:12],
            )
        )
    return rows


def _run(python: str, name: str, space: str, n: int) -> list[dict]:
    out = subprocess.run(
        [python, str(Path(__file__).resolve()), "--worker", name, space, str(n)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def _medians(runs: list[list[dict]]) -> dict:
    """Per part: the median over scenes of each scene's median over the runs (ms); and the plans' figures."""
    n = len(runs[0])
    labels = list(dict.fromkeys(label for label, _, _ in PARTS)) + ["plan (total)"]

    def per_scene(i, label):
        vals = [r[i]["total"] if label == "plan (total)" else r[i]["parts"].get(label) for r in runs]
        vals = [v for v in vals if v is not None]
        return float(np.median(vals)) if vals else None

    out = {}
    for label in labels:
        v = [x for x in (per_scene(i, label) for i in range(n)) if x is not None]
        out[label] = 1000 * float(np.median(v)) if v else None
    first = runs[0]
    out["fitness"] = float(np.median([r["fitness"] for r in first]))
    out["clear"] = f"{sum(r['clear'] for r in first)}/{n}"
    out["digests"] = [(r["q"], r["motion"]) for r in first]
    return out


def _cell(x) -> str:
    return x if isinstance(x, str) else C.fmt(x, ".4g" if x is not None and x > 100 else ".3g")


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        print(json.dumps(worker(sys.argv[2], sys.argv[3], int(sys.argv[4]))))
        return 0
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--against", default=None, help="another Python with lfdpso_pin installed: timed alongside")
    p.add_argument("--repeat", type=int, default=3, help="runs of each installation, alternating")
    args = p.parse_args()
    t0 = time.time()
    n = 3 if args.quick else 20
    pythons = ([("before", args.against)] if args.against else []) + [("this", sys.executable)]
    parts = [C.header("Fixed costs of a plan", args.quick)]
    for name, space in CONFIGS:
        runs = {label: [] for label, _ in pythons}
        for _ in range(max(args.repeat, 1)):
            for label, python in pythons:
                runs[label].append(_run(python, name, space, n))
        med = {label: _medians(r) for label, r in runs.items()}
        head = ["part (CPU ms per plan, median)", *(label for label, _ in pythons)]
        keys = [k for k in med["this"] if k != "digests"]
        rows = [[k, *(_cell(med[label][k]) for label, _ in pythons)] for k in keys]
        if args.against:
            same = sum(a == b for a, b in zip(med["before"]["digests"], med["this"]["digests"]))
            rows.append(["plans identical (waypoints and motion, bit for bit)", "", f"{same}/{n}"])
        parts.append(f"## {name}, {space} space ({n} scenes, {args.repeat} runs each)\n\n" + C.table(head, rows) + "\n")
    text = "\n".join(parts) + f"\nTotal {time.time() - t0:.0f} s\n"
    print(text)
    C.write(args.out, "bench_fixed_costs", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
