"""Whole-arm, joint-space planning on the Franka Panda around spheres placed on its LfD path.

Run ``python demos/panda.py --out results/panda`` (or ``lfdpso-pin demo panda``). Writes
``plan.npz``, Fig. 4-6 style figures and ``scene.html`` (MeshCat).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations
from lfdpso_pin.plot import save_paper_figures
from lfdpso_pin.scene import random_scene

QUERY = np.array([0.5, -0.25, 0.45])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="demos/panda.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/panda", help="output folder (default results/panda)")
    p.add_argument("--particles", type=int, default=100, help="swarm size (default 100)")
    p.add_argument("--iterations", type=int, default=200, help="swarm iterations (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene and the plan (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-html", action="store_true", help="skip the MeshCat page")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    robot = load_robot("panda")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    obstacles = random_scene(robot, mpg, QUERY, 2, np.random.default_rng(args.seed))
    if len(obstacles) == 0:
        print("no sphere fits on this LfD path clear of the start and goal", file=sys.stderr)
        return 1
    planner = LfdPsoPlanner(
        robot, mpg, obstacles, space="joint", particles=args.particles, iterations=args.iterations, r_safe=0.01
    )
    plan = planner.plan(QUERY, seed=args.seed, progress=not args.no_progress)
    plan.save(out / "plan.npz")
    save_paper_figures(plan, out, unit="cm")
    r = plan.report
    print(
        f"Panda, joint space, {len(obstacles)} spheres: fitness {r.fitness.initial:.4g} -> "
        f"{r.fitness.final:.4g}, arm waypoints in collision {r.arm.colliding_waypoints_lfd} -> "
        f"{r.arm.colliding_waypoints}, collision_free={plan.collision_free}, {r.timing.wall_time_s:.2f} s"
    )
    if not args.no_html:
        print(f"wrote {plan.to_html(out / 'scene.html')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
