"""Shared helpers of the benchmark scripts: CLI, timing, markdown tables, output files.

Not part of the library. Every benchmark prints markdown tables plus a one-line pass/miss summary
per target and writes them to ``--out`` (default ``results/bench``).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

# BLAS threads would fight over the 2 shared cores; must be set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent
# The scripts run from a checkout; importing the working tree makes them independent of how (or
# whether) the package was installed.
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", default="results/bench", help="output folder for .md and .png files")
    p.add_argument("--quick", action="store_true", help="small smoke run (< 60 s)")
    p.add_argument("--seed", type=int, default=0, help="base seed of every random draw")
    p.add_argument("--no-png", action="store_true", help="skip the figures")
    return p


def clock(fn) -> tuple[float, float, object]:
    """Wall time and CPU time (this process) of one call of ``fn()``, and its result.

    On the shared 2-core machine wall time includes waiting for a core; CPU time does not and is
    what an idle machine would show (the code is single-threaded).
    """
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w0, time.process_time() - c0, out


def clock_median(fn, repeat: int) -> tuple[float, float, list]:
    """Median wall and median CPU time of ``repeat`` calls, and all results."""
    walls, cpus, outs = [], [], []
    for _ in range(repeat):
        w, c, o = clock(fn)
        walls.append(w), cpus.append(c), outs.append(o)
    return float(np.median(walls)), float(np.median(cpus)), outs


def table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        lines.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(lines)


def fmt(x, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and np.isnan(x)):
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return format(float(x), spec)


class Target:
    """One target: a measured value, the bound, and whether it passes."""

    def __init__(self, name: str, value: float, bound: float, op: str = "<=", unit: str = "",
                 spec: str = ".3g"):
        self.name, self.value, self.bound, self.op, self.unit, self.spec = name, value, bound, op, unit, spec

    @property
    def passed(self) -> bool:
        return bool(self.value <= self.bound) if self.op == "<=" else bool(self.value >= self.bound)

    def line(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        return (f"{'PASS' if self.passed else 'MISS'} {self.name}: {format(self.value, self.spec)}{u} "
                f"(target {self.op} {format(self.bound, self.spec)}{u})")


def summary(targets: list[Target]) -> str:
    """One line: how many targets passed, and which missed (with value and bound)."""
    n_pass = sum(t.passed for t in targets)
    miss = [f"{t.name} {format(t.value, t.spec)} {t.op} {format(t.bound, t.spec)}{(' ' + t.unit) if t.unit else ''}"
            for t in targets if not t.passed]
    return (f"**Summary: {n_pass}/{len(targets)} targets met**"
            + (f"; missed: {'; '.join(miss)}." if miss else "."))


def header(title: str, quick: bool) -> str:
    import pinocchio as pin

    return (f"# {title}\n\n"
            f"{'QUICK smoke run (reduced sizes; not the benchmark numbers)' if quick else 'Full run'}; "
            f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}, {os.cpu_count()} cores (shared, "
            f"timings are noisy), Python {platform.python_version()}, numpy {np.__version__}, "
            f"pinocchio {pin.__version__}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}.\n")


def write(out: Path, name: str, text: str) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.md"
    path.write_text(text + "\n")
    return path


def finish(parts: list[str], targets: list[Target], t0: float, out, name: str) -> int:
    """Append the targets, the summary line and the total time; print, write ``name.md``; exit code 0."""
    parts = [*parts, "### Targets\n", *(f"- {t.line()}" for t in targets), "\n" + summary(targets),
             f"\nTotal wall time {time.perf_counter() - t0:.1f} s."]
    text = "\n".join(parts)
    print(text)
    print(f"\nwrote {write(out, name, text)}")
    return 0


def save_figure(fig, out, filename: str) -> Path:
    """Save a Matplotlib figure into the output folder and close it."""
    import matplotlib.pyplot as plt

    path = Path(out) / filename
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
