"""Sizes of the viewer's static pages (issue #34 item 8): a UR10 plan and a Panda online episode.

Pages:

* a UR10 plan (example-robot-data's ``ur10_robot``, Collada visual meshes; the planner's default 50
  waypoints), with the default ghost;
* a Panda online episode (the reactive planner of ``bench_reactive.py``, episode 0 at 0.2 m/s,
  ``episode_to_html`` with its defaults: a frame every 10 ms, the default ghost).

Reported per page: its size, MeshCat's script in it, the compressed command stream, the command
table, the number of animation frames; the target is <= 5 MB each.

Usage::

    python benchmarks/bench_pages.py [--quick] [--out results/bench] [--keep DIR]
"""

from __future__ import annotations

import re
import sys
import tempfile
import time
import warnings
from pathlib import Path

import harness as C
import numpy as np
from bench_samples import ur10

from lfdpso_pin import LfdPsoPlanner, viz
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.reactive import ReactivePlanner
from lfdpso_pin.sim import crossing_spheres, simulate

MB = 1e6
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the tests' swing plan
R_SAFE = 0.01  # m, as bench_reactive.py


def ur10_plan() -> tuple:
    """The viewer tests' swing (every joint 0.3 rad, bent on the way, one sphere on it), UR10 at its folded home."""
    from test_viz import swing_plan

    robot = ur10()
    return swing_plan(robot), robot


def panda_episode(seed: int):
    """Episode 0 of bench_reactive.py at 0.2 m/s: one or two spheres crossing the LfD motion, ours reacting."""
    robot, _, mpg = C.learned("panda")
    rng = np.random.default_rng([seed, 0])
    for _ in range(50):
        query = rng.uniform(*C.query_box(robot))
        t, q, _ = C.lfd(robot, mpg, query)
        try:
            n = int(rng.integers(1, 3))
            spheres = crossing_spheres(robot, t, q, rng, n=n, speed=0.2, radius=(0.03, 0.06), t_max=4 * float(t[-1]))
            break
        except LfdPsoError:
            continue
    T = float(t[-1])
    ctrl = ReactivePlanner(LfdPsoPlanner(robot, mpg, space="joint", r_safe=R_SAFE), clock=time.process_time)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ep = simulate(ctrl, robot, query, spheres, t_max=4 * T, latency="cpu")
    return ep, robot, query


def parts(html: str) -> dict:
    """Sizes of a page's parts, bytes: the whole, MeshCat's script, the stream (base64), the command table."""
    import meshcat

    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").stat().st_size
    stream = re.search(r'atob\("([A-Za-z0-9+/=]*)"\)', html)
    table = re.search(r"const commands = (\[.*?\]);\n", html, re.S)
    return {
        "page": len(html.encode()),
        "script": script,
        "stream": len(stream.group(1)) if stream else 0,
        "table": len(table.group(1)) if table else 0,
    }


def main() -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--keep", type=Path, help="also keep the pages in this folder")
    args = p.parse_args()
    t0 = time.perf_counter()
    rows, sizes = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        plan, robot = ur10_plan()
        wall, cpu, path = C.clock(lambda: viz.plan_to_html(plan, robot, folder / "ur10_plan.html"))
        cases = [("UR10 plan", path, len(plan.t), cpu)]
        ep, panda, goal = panda_episode(args.seed)
        wall, cpu, path = C.clock(lambda: viz.episode_to_html(ep, panda, goal, folder / "panda_episode.html"))
        frames = len(np.unique(np.append(np.arange(0, len(ep.t), max(int(round(0.01 / (ep.t[1] - ep.t[0]))), 1)), 0)))
        cases.append(("Panda online episode", path, frames, cpu))
        for name, path, n, cpu in cases:
            s = parts(path.read_text("utf-8"))
            sizes[name] = s["page"]
            rows.append(
                [name, C.fmt(s["page"] / MB), C.fmt(s["script"] / MB), C.fmt(s["stream"] / MB)]
                + [C.fmt(s["table"] / MB), n, C.fmt(cpu)]
            )
    head = ["page", "size [MB]", "MeshCat script [MB]", "stream [MB]", "command table [MB]", "frames", "export CPU [s]"]
    text = "### Static pages\n\n" + C.table(head, rows)
    targets = [C.Target(f"{name} page", size / MB, 5.0, unit="MB") for name, size in sizes.items()]
    return C.finish([C.header("Viewer pages", args.quick), text], targets, t0, args.out, "bench_pages")


if __name__ == "__main__":
    raise SystemExit(main())
