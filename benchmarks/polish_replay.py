"""The polish's per-evaluation cost: record the evaluations of real plans' polishes, replay them, CPU per call.

Not a ``bench_*.py`` (``run_all.py`` does not run it). For the first ``--scenes`` of bench_planners' Panda scenes,
``LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe).plan(sc.query, seed=0)`` runs with
``_Problem.__call__`` and ``_Problem.model`` recorded (the x, the smoothing, the problem); then every recorded
evaluation is replayed ``--repeat`` times on its problem: median CPU (``time.process_time``) per evaluation of
each kind, and a SHA-1 of every replayed value, gradient and curvature (equal across checkouts: the same values to
the bit). Run it with each checkout's own python::

    python benchmarks/polish_replay.py [--robot panda] [--scenes 5] [--repeat 5]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness as C  # noqa: E402

from lfdpso_pin import LfdPsoPlanner  # noqa: E402

polish_mod = importlib.import_module("lfdpso_pin.optimize.polish")


def _record(robot, mpg, sc):
    calls = []
    Problem = polish_mod._Problem
    call, model = Problem.__call__, Problem.model

    def rec_call(self, x):
        calls.append((self, "call", np.array(x, dtype=float), self.smooth))
        return call(self, x)

    def rec_model(self, x):
        calls.append((self, "model", np.array(x, dtype=float), self.smooth))
        return model(self, x)

    Problem.__call__, Problem.model = rec_call, rec_model
    try:
        c0 = time.process_time()
        LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe).plan(sc.query, seed=0)
        cpu = time.process_time() - c0
    finally:
        Problem.__call__, Problem.model = call, model
    return calls, cpu


def _digest(h, out) -> None:
    for a in out:
        if a is None:
            continue
        if hasattr(a, "diag"):  # a Curvature
            h.update(np.ascontiguousarray(a.diag).tobytes())
            h.update(np.ascontiguousarray(a.off).tobytes())
            continue
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="panda")
    p.add_argument("--scenes", type=int, default=5)
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    robot, _, mpg = C.learned(args.robot)
    scenes = C.make_scenes(robot, mpg, 20, 0)
    _record(robot, mpg, scenes[0])  # warm-up (the kernels' compile)
    per = {"call": [], "model": []}
    plans, h = [], hashlib.sha1()
    for sc in scenes[: args.scenes]:
        calls, cpu = _record(robot, mpg, sc)
        plans.append(cpu)
        for prob, kind, x, smooth in calls:
            prob.smooth = smooth
            fn = prob if kind == "call" else prob.model
            t = []
            for _ in range(args.repeat):
                c0 = time.process_time()
                out = fn(x)
                t.append(time.process_time() - c0)
            per[kind].append(min(t))
            _digest(h, out)
    n = sum(len(v) for v in per.values())
    print(f"{args.robot}, {args.scenes} scenes, {n} evaluations, best of {args.repeat}")
    for kind, t in per.items():
        if t:
            med, mean = 1e6 * np.median(t), 1e6 * np.mean(t)
            print(f"  {kind:5s}: {len(t):4d} evaluations, median {med:.1f} us, mean {mean:.1f} us")
    print(f"  median plan {1e3 * np.median(plans):.1f} ms CPU (recording on); replay sha1 {h.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
