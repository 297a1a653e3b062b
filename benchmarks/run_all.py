"""Run every benchmark in turn (``make bench``): every ``benchmarks/bench_*.py``, in name order.

Usage::

    python benchmarks/run_all.py [--quick] [--out results/bench]

Runs them one after the other (never in parallel: the timings would disturb each other) in
separate processes, so that each starts from a clean interpreter. Exit code 1 if one crashed;
missed targets are reported in the tables, not as failures.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = tuple(sorted(p.name for p in HERE.glob("bench_*.py")))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/bench")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--only", nargs="+", metavar="SCRIPT", help=f"a subset of {', '.join(SCRIPTS)}")
    args = p.parse_args(argv)
    scripts = SCRIPTS if not args.only else [s if s.endswith(".py") else f"{s}.py" for s in args.only]
    unknown = sorted(set(scripts) - set(SCRIPTS))
    if unknown:
        p.error(f"unknown benchmark(s) {unknown}; known: {', '.join(SCRIPTS)}")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    failed = []
    for script in scripts:
        cmd = [sys.executable, str(HERE / script), "--out", args.out] + (["--quick"] if args.quick else [])
        print(f"== {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call(cmd, env=env)
        print(f"== {script}: exit {rc}, {time.perf_counter() - t0:.0f} s", flush=True)
        if rc:
            failed.append(script)
    if failed:
        print(f"crashed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
