"""Two checkouts' planners on the same scenes, alternating scene by scene (the same load for both): CPU per plan.

Not a ``bench_*.py``: ``run_all.py`` does not run it (it needs a second checkout).

Each checkout runs in its own worker process (its own ``.venv/bin/python``, its own package), warmed up on one
plan per robot (the kernels' compile), then both plan bench_planners' scenes in turn, ``LfdPsoPlanner(robot, mpg,
sc.obstacles, space="joint", r_safe=sc.r_safe).plan(sc.query, seed=0)``. Per robot: median CPU per plan
(``time.process_time`` around ``plan()``), median polish evaluations, median final fitness, plans clear by the
harness's independent exact check (``ExactChecker``: Coal, 1 mm link travel), the per-scene fitness ratio and how
many plans are the same to the bit::

    python benchmarks/ab_compare.py --before /work/main --after . [--robots panda paper-arm] [--scenes 20]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path


def _worker(tree: str) -> None:
    sys.path.insert(0, str(Path(tree) / "benchmarks"))
    import harness as C
    import numpy as np

    from lfdpso_pin import LfdPsoPlanner

    warnings.simplefilter("ignore")
    cache = {}

    def scenes(name):
        if name not in cache:
            robot, _, mpg = C.learned(name)
            cache[name] = (robot, mpg, C.make_scenes(robot, mpg, 20, 0))
        return cache[name]

    def plan(name, i):
        robot, mpg, scs = scenes(name)
        sc = scs[i]
        planner = LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe)
        c0 = time.process_time()
        p = planner.plan(sc.query, seed=0)
        return robot, sc, p, time.process_time() - c0

    for line in sys.stdin:
        name, i = line.split()
        if i == "warm":
            plan(name, 0)
            print("{}", flush=True)
            continue
        robot, sc, p, cpu = plan(name, int(i))
        st = {s.stage: s for s in p.report.stages}
        chk = C.ExactChecker(robot, [C.Sphere(o[:3], o[3]) for o in sc.obstacles], 0.001).check(p.q)
        out = dict(
            cpu=cpu,
            fitness=float(p.report.fitness.final),
            clear=bool(chk["clear"]),
            evals=int(st["polish"].n_evaluations) if "polish" in st else 0,
            sha=hashlib.sha1(np.asarray(p.q).tobytes()).hexdigest(),
        )
        print(json.dumps(out), flush=True)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", required=True, help="checkout with a .venv (e.g. /work/main)")
    p.add_argument("--after", default=".", help="checkout with a .venv")
    p.add_argument("--robots", nargs="+", default=["panda", "paper-arm"])
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return _worker(args.worker)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    trees = {"before": Path(args.before).resolve(), "after": Path(args.after).resolve()}
    procs = {
        k: subprocess.Popen(
            [str(t / ".venv/bin/python"), __file__, "--before", "-", "--worker", str(t)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=t,
        )
        for k, t in trees.items()
    }

    def ask(k, name, i):
        procs[k].stdin.write(f"{name} {i}\n")
        procs[k].stdin.flush()
        return json.loads(procs[k].stdout.readline())

    import numpy as np

    for name in args.robots:
        for k in procs:
            ask(k, name, "warm")
        res = {k: [] for k in procs}
        for i in range(args.scenes):
            for k in list(procs) if i % 2 == 0 else list(procs)[::-1]:
                res[k].append(ask(k, name, i))
        print(f"## {name}, {args.scenes} scenes")
        print("| code | median CPU per plan [ms] | median polish evaluations | median fitness | clear (exact) |")
        print("|---|---|---|---|---|")
        for k, R in res.items():
            cpu, ev, fit = (np.median([r[f] for r in R]) for f in ("cpu", "evals", "fitness"))
            print(f"| {k} | {1e3 * cpu:.1f} | {ev:.0f} | {fit:.3f} | {sum(r['clear'] for r in R)}/{len(R)} |")
        ratio = [a["fitness"] / b["fitness"] for a, b in zip(res["after"], res["before"])]
        same = sum(a["sha"] == b["sha"] for a, b in zip(res["after"], res["before"]))
        print(
            f"\nfitness after/before per scene: median {np.median(ratio):.4f}, {min(ratio):.4f}-{max(ratio):.4f}; "
            f"plans the same to the bit: {same}/{len(ratio)}\n"
        )
    for pr in procs.values():
        pr.stdin.close()
        pr.wait()


if __name__ == "__main__":
    main()
