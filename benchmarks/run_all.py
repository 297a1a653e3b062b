"""Run every benchmark in turn (``make bench``) and collect their tables in ``README-tables.md``.

Usage::

    python benchmarks/run_all.py [--quick] [--out results/bench] [--only bench_planners ...] [--skip ...]
    python benchmarks/run_all.py --collect-only     # only rebuild README-tables.md from existing .md files

The expected scripts (bench_lfd, bench_cartesian, bench_joint, bench_optimizers, bench_planners,
bench_scaling) run in that order, then any other ``benchmarks/bench_*.py``. They run one after the
other (never in parallel: the timings would disturb each other), each in its own process (a clean
interpreter, ``OPENBLAS/OMP/MKL_NUM_THREADS=1``), with ``--out`` (and ``--quick``) forwarded; the
console output is echoed and saved as ``<out>/logs/<script>.log``. A script that is not there is
skipped with a note. Afterwards every ``.md`` file a script wrote into ``--out`` during its run is
appended, in order, to ``<out>/README-tables.md``, after a status table.

Exit code 1 if a script crashed; missed targets are reported in the tables, not as failures.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: The order of the report; any other ``bench_*.py`` found is run after these.
ORDER = [
    "bench_lfd",
    "bench_cartesian",
    "bench_joint",
    "bench_optimizers",
    "bench_planners",
    "bench_scaling",
    "bench_coupling",
    "bench_moveit",
    "bench_requests",
    "bench_reactive",
]
README = "README-tables.md"


def _stem(name: str) -> str:
    return name[:-3] if name.endswith(".py") else name


def _scripts(only, skip) -> list[tuple[str, Path | None]]:
    found = {p.stem: p for p in sorted(HERE.glob("bench_*.py"))}
    names = ORDER + sorted(set(found) - set(ORDER))
    if only:
        only = [_stem(n) for n in only]
        names = [n for n in names if n in only] + [n for n in only if n not in names]
    skip = {_stem(n) for n in (skip or [])}
    return [(n, found.get(n)) for n in names if n not in skip]


def _demote(md: str) -> str:
    """Headings two levels down, so that a script's '# title' nests under its '## script' section."""
    return "\n".join("##" + line if line.startswith("#") else line for line in md.splitlines())


def _run(path: Path, out: Path, quick: bool, log: Path) -> tuple[int, float]:
    cmd = [sys.executable, str(path), "--out", str(out)] + (["--quick"] if quick else [])
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        fh.write("$ " + " ".join(cmd) + "\n")
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=HERE.parent
        )
        for line in proc.stdout:
            sys.stdout.write(line)
            fh.write(line)
        rc = proc.wait()
    return rc, time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument("--out", default="results/bench", help="output folder, forwarded to every script")
    p.add_argument("--quick", action="store_true", help="forward --quick (smoke runs)")
    p.add_argument("--only", nargs="+", metavar="SCRIPT", help="run only these (e.g. bench_planners)")
    p.add_argument("--skip", nargs="+", metavar="SCRIPT", help="scripts to leave out")
    p.add_argument(
        "--collect-only",
        action="store_true",
        help="run nothing: rebuild README-tables.md from the <script>*.md files already in --out",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    if not out.is_absolute():
        out = (HERE.parent / out).resolve()  # the scripts run from the repository root
    (out / "logs").mkdir(parents=True, exist_ok=True)

    sections, status, failed = [], [], []
    for name, path in _scripts(args.only, args.skip):
        if path is None:
            note = f"{name}.py: not found in {HERE}, skipped."
            print(f"== {note}", flush=True)
            status.append(f"| {name} | skipped (script missing) | - |")
            sections.append(f"## {name}\n\n_{note}_\n")
            continue
        if args.collect_only:
            rc = 0
            mds = [m for m in sorted(out.glob(f"{name}*.md")) if m.stem == name or m.stem.startswith(name + "_")]
            status.append(f"| {name} | collected ({len(mds)} file(s), not run) | - |")
        else:
            print(f"== {name}{' --quick' if args.quick else ''}", flush=True)
            t_start = time.time()
            rc, dt = _run(path, out, args.quick, out / "logs" / f"{name}.log")
            print(f"== {name}: exit {rc}, {dt:.0f} s", flush=True)
            if rc:
                failed.append(name)
            status.append(f"| {name} | {'ok' if rc == 0 else f'CRASHED (exit {rc})'} | {dt:.0f} |")
            # Every table file the script (re)wrote during its run.
            mds = [m for m in sorted(out.glob("*.md")) if m.name != README and m.stat().st_mtime >= t_start - 1]
        mds.sort(key=lambda m: (m.stem != name, m.name))
        body = "\n\n".join(_demote(m.read_text().rstrip()) for m in mds) if mds else "_no table written_"
        fail = "" if rc == 0 else f"_{name} exited with status {rc}; see logs/{name}.log._\n\n"
        sections.append(f"## {name}\n\n{fail}{body}\n")
    flags = (" --quick" if args.quick else "") + (" --collect-only" if args.collect_only else "")
    head = (
        f"# Benchmark tables\n\nGenerated by `benchmarks/run_all.py{flags}` on "
        f"{time.strftime('%Y-%m-%d %H:%M')}. Each section is the .md output of one script; the PNG "
        f"figures are next to this file, console logs in `logs/`.\n\n"
        "| script | status | wall [s] |\n|---|---|---|\n" + "\n".join(status) + "\n"
    )
    (out / README).write_text(head + "\n" + "\n".join(sections))
    print(f"wrote {out / README}")
    if failed:
        print(f"crashed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
