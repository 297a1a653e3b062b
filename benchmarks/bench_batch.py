"""Batch planning on Dask: throughput with 1 and 2 workers, overhead per problem, model builds per worker.

Problems: ``--problems`` (20) paper-arm joint-space problems, each a seeded query uniform in the
arm's demonstration box and 1-2 spheres of radius 1.5-3 cm on the path its links sweep along the
LfD motion, clear of start and goal (``scene.random_scene``, R_safe 1 mm). Every other setting is
the ``lfdpso-pin plan`` default (``PlanSettings()``), so the benchmark follows the default planner.

For N = 1 and 2 workers, a ``distributed.LocalCluster`` of N single-threaded processes is started
(not timed; both clusters stay up), then the problems run through ``plan_batch``:

* **cold**: the first pass, as a user's batch runs: each worker imports the library and builds
  the robot and the learned model on its first problem;
* **warm**: the same problems again (median of ``--repeats`` passes, alternating between the two
  clusters so that both see the same machine load): the per-problem cost alone.

Throughput = problems / elapsed (submission to last result). Overhead per problem =
(N x elapsed - sum of the plans' own ``wall_time_s``) / sum of ``wall_time_s``: the worker time
not spent inside ``LfdPsoPlanner.plan`` (scheduling, shipping settings and plans, planner
construction, builds, idle workers at the end). Targets: warm throughput ratio 2 / 1 workers
>= 1.6, warm overhead with 1 worker <= 10 %, and one model build per worker.

Usage::

    python benchmarks/bench_batch.py [--quick] [--out results/bench] [--problems 20] [--repeats 1]

Writes ``bench_batch.md``.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections import Counter

import harness as C  # first of the third-party imports: it pins BLAS threads before numpy loads
import numpy as np

from lfdpso_pin import MPG, load_robot, make_demonstrations
from lfdpso_pin.batch import PlanSettings, plan_batch
from lfdpso_pin.errors import ExtrapolationWarning
from lfdpso_pin.scene import random_scene


def make_problems(n: int, seed: int) -> list[PlanSettings]:
    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    lo, hi = demos.queries.min(axis=0), demos.queries.max(axis=0)
    rng = np.random.default_rng(seed)
    problems = []
    while len(problems) < n:
        query = rng.uniform(lo, hi)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            spheres = random_scene(robot, mpg, query, int(rng.integers(1, 3)), rng, radius=(0.015, 0.03), r_safe=0.001)
        if len(spheres):
            problems.append(
                PlanSettings(query=query, obstacles=spheres, space="joint", r_safe=0.001, seed=len(problems))
            )
    return problems


def one_pass(problems, client) -> dict:
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    results = list(plan_batch({f"p{k:02d}": p for k, p in enumerate(problems)}, client=client))
    elapsed = time.perf_counter() - t0
    failed = [r for r in results if not r.ok]
    if failed:
        raise SystemExit(f"{len(failed)} problems failed, e.g. {failed[0].id}: {failed[0].error}")
    return {
        "elapsed": elapsed,
        "sum_wall": sum(r.plan.report.timing.wall_time_s for r in results),
        "sum_task": sum(r.task_time_s for r in results),
        "sum_cpu": sum(r.task_cpu_s for r in results),
        "builds": Counter(r.worker for r in results if "model" in r.built),
        "per_worker": Counter(r.worker for r in results),
        "load": (load0 + os.getloadavg()[0]) / 2,
        "collision_free": sum(r.plan.collision_free for r in results),
        "optimizer": results[0].plan.report.planner.optimizer,
    }


def median_pass(passes: list[dict]) -> dict:
    return sorted(passes, key=lambda r: r["elapsed"])[len(passes) // 2]


def main() -> int:
    import distributed  # after harness: distributed imports numpy

    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--problems", type=int, default=20)
    p.add_argument("--repeats", type=int, default=1, help="warm passes per cluster (median)")
    args = p.parse_args()
    t_start = time.perf_counter()
    n = 4 if args.quick else args.problems
    problems = make_problems(n, args.seed)
    if args.quick:
        problems = [PlanSettings(**{**p.to_dict(), "particles": 20, "iterations": 20}) for p in problems]
    s0 = problems[0]
    runs = {1: {"warm": []}, 2: {"warm": []}}
    with contextlib.ExitStack() as stack:
        clients = {}
        for workers in (1, 2):  # both clusters up at once, so that their passes can alternate
            t0 = time.perf_counter()
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
                )
            )
            clients[workers] = stack.enter_context(distributed.Client(cluster, set_as_default=False))
            clients[workers].wait_for_workers(workers)
            runs[workers]["start"] = time.perf_counter() - t0
        for workers in (1, 2):
            runs[workers]["cold"] = one_pass(problems, clients[workers])
        # Alternating passes share the machine's load between the two clusters' measurements.
        for _ in range(max(1, args.repeats)):
            for workers in (1, 2):
                runs[workers]["warm"].append(one_pass(problems, clients[workers]))
    rows = []
    for workers in (1, 2):
        runs[workers]["warm"] = median_pass(runs[workers]["warm"])
        for label in ("cold", "warm"):
            r = runs[workers][label]
            builds = ", ".join(str(r["builds"].get(w, 0)) for w in sorted(r["per_worker"]))
            rows.append(
                [
                    workers,
                    label,
                    C.fmt(runs[workers]["start"] if label == "cold" else None, ".2f"),
                    C.fmt(r["elapsed"], ".2f"),
                    C.fmt(n / r["elapsed"], ".3f"),
                    C.fmt(r["sum_wall"] / n, ".3f"),
                    C.fmt(100 * overhead(r, workers), ".1f"),
                    C.fmt(100 * (r["sum_task"] - r["sum_wall"]) / r["sum_wall"], ".1f"),
                    C.fmt(r["sum_cpu"] / r["elapsed"], ".2f"),
                    C.fmt(r["load"], ".1f"),
                    ", ".join(str(c) for _, c in sorted(r["per_worker"].items())),
                    builds,
                    f"{r['collision_free']}/{n}",
                ]
            )

    swarm = runs[1]["cold"]["optimizer"]
    ratio = {label: runs[1][label]["elapsed"] / runs[2][label]["elapsed"] for label in ("cold", "warm")}
    builds = [b for w in (1, 2) for b in (runs[w]["cold"]["builds"] + runs[w]["warm"]["builds"]).values()]
    targets = [
        C.Target("warm throughput 2 / 1 workers", ratio["warm"], 1.6, ">=", "x", ".2f"),
        C.Target("warm overhead per problem, 1 worker", 100 * overhead(runs[1]["warm"], 1), 10.0, "<=", "%", ".1f"),
        C.Target("model builds per worker", max(builds), 1, "<=", "", ".0f"),
    ]
    md = [
        C.header("Batch planning on Dask (bench_batch)", args.quick),
        (
            f"{n} paper-arm joint-space problems, settings = `lfdpso-pin plan` defaults: polish {s0.polish!r}, "
            f"particles {s0.particles or 'default'}, iterations {s0.iterations or 'default'}, optimizer "
            f"{s0.optimizer!r}, {s0.parameterization}, {s0.penalty} (planner {swarm}); "
            "1-2 spheres of 1.5-3 cm on the swept path, R_safe 1 mm. Warm: median of "
            f"{max(1, args.repeats)} pass(es), alternating between the clusters.\n\n"
            "Overhead = (workers x elapsed - sum of the plans' wall_time_s) / sum of wall_time_s. Task overhead = "
            "worker task time (builds, planner construction, plan) over wall_time_s. CPU parallelism = sum of the "
            "tasks' CPU time / elapsed: at most the worker count, less when other processes take the cores "
            "(load = 1-min load average during the pass).\n"
        ),
        C.table(
            [
                "workers",
                "pass",
                "cluster start s",
                "elapsed s",
                "problems/s",
                "plan wall_time_s (mean)",
                "overhead %",
                "task overhead %",
                "CPU parallelism",
                "load",
                "problems per worker",
                "model builds per worker",
                "collision-free",
            ],
            rows,
        ),
        f"\nThroughput ratio 2 / 1 workers: warm {ratio['warm']:.2f}x, cold {ratio['cold']:.2f}x.\n",
    ]
    return C.finish(md, targets, t_start, args.out, "bench_batch")


def overhead(r: dict, workers: int) -> float:
    return (workers * r["elapsed"] - r["sum_wall"]) / r["sum_wall"]


if __name__ == "__main__":
    raise SystemExit(main())
