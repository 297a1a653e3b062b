"""Waypoint count chosen from the motion (``fit --samples auto``) against the paper's 50, on a UR10.

Issue #23: "A UR10 plan from a 20-demonstration model is not clear with the default 50 samples". Here: the
UR10 of example-robot-data at a folded home, 20 minimum-jerk demonstrations to random goals within +-10 cm of a
point 40 cm in front of its end effector, an MPG with 50 samples and one with ``sample_count`` samples, and
per scene one 3-5 cm sphere on the path the arm sweeps (``random_scene``), planned in joint space with the
defaults (R_safe 1 mm). Per scene: clear or not, the minimum distance over waypoints and sub-steps, plan time.

Usage::

    python benchmarks/bench_samples.py [--scenes 8]
"""

from __future__ import annotations

import argparse
import os
import time
from collections import Counter

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lfdpso_pin import MPG, LfdPsoPlanner, Robot, example_robot_data_dir, make_demonstrations  # noqa: E402
from lfdpso_pin.sampling import sample_count  # noqa: E402
from lfdpso_pin.scene import random_scene  # noqa: E402

HOME = np.array([0.0, -1.7, 1.7, -1.57, -1.57, 0.0])  # rad


def ur10(neutral: bool = False) -> Robot:
    share = example_robot_data_dir()
    urdf = share / "example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"
    return Robot.from_urdf(urdf, "tool0", package_dirs=[share], q_ref=None if neutral else HOME)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument(
        "--offset", type=float, nargs=3, default=(0.3, -0.7, -0.3), help="goal centre from the home end effector, m"
    )
    ap.add_argument("--spread", type=float, default=0.15, help="goals within +-SPREAD of the centre, m")
    ap.add_argument("--no-search", action="store_true", help="the hybrid without the global search")
    ap.add_argument("--neutral", action="store_true", help="start at the neutral pose (the UR10 stretched out)")
    args = ap.parse_args()
    robot = ur10(neutral=args.neutral)
    rng = np.random.default_rng(0)
    center = robot.fk(robot.q_ref) + np.array(args.offset)
    goals = center + rng.uniform(-args.spread, args.spread, (20, 3))
    demos = make_demonstrations(robot, goals)
    t0 = time.perf_counter()
    n_auto = sample_count(robot, demos)
    t_count = time.perf_counter() - t0
    print(f"sample_count: {n_auto} samples ({t_count:.2f} s to measure 20 demonstrations)")
    models = {n: MPG(n_samples=n).fit(demos.queries, demos) for n in (50, n_auto)}
    rows, stages = [], {}
    for k in range(args.scenes):
        query = center + rng.uniform(-0.7 * args.spread, 0.7 * args.spread, 3)
        obstacles = random_scene(
            robot, models[50], query, 1, np.random.default_rng(k), radius=(0.03, 0.05), r_safe=0.001
        )
        if len(obstacles) == 0:
            continue
        row = [k]
        for model in models.values():
            t1 = time.perf_counter()
            plan = LfdPsoPlanner(robot, model, obstacles, space="joint", search=not args.no_search).plan(query, seed=0)
            dt = time.perf_counter() - t1
            r = plan.report
            row += [plan.success, plan.collision_free, 1000 * r.arm.min_distance_m, dt]
            stages.setdefault(model.n_samples_, []).append(r.result_stage)
        rows.append(row)
    print(
        f"| scene | 50: success | 50: clear | 50: min distance (mm) | 50: plan (s) | {n_auto}: success | "
        f"{n_auto}: clear | {n_auto}: min distance (mm) | {n_auto}: plan (s) |"
    )
    print("|---" * 9 + "|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2f} | {r[4]:.1f} | {r[5]} | {r[6]} | {r[7]:.2f} | {r[8]:.1f} |")
    for j, n in ((1, 50), (5, n_auto)):
        ok = sum(r[j] for r in rows)
        print(
            f"N = {n}: {ok}/{len(rows)} succeeded, {sum(r[j + 1] for r in rows)}/{len(rows)} clear, median plan "
            f"{np.median([r[j + 3] for r in rows]):.1f} s, min distance {min(r[j + 2] for r in rows):.2f} mm"
        )
    for n, st in stages.items():
        print(f"N = {n}: result stages {dict(sorted(Counter(st).items()))}")


if __name__ == "__main__":
    main()
