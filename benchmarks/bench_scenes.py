"""Scenes from files: a joint-space Panda plan around a triangle mesh and a 10^4-point cloud.

The scene (written to a temporary folder as a scene file, then read back with ``load_scene``):

* a mesh: a 12 x 12 x 1.6 cm board (a shelf), an OBJ file with 12 triangles, kept as its exact
  surface (Coal BVH), across the middle of the LfD motion's forearm path;
* a point cloud: 10^4 points on the visible half of a 3 cm sphere (what a depth camera sees of
  an object) plus 1 mm noise, a Coal OcTree at 1 cm resolution, near the end effector's path.

Both are placed on the LfD motion, clear of the arm at its start and its goal. Reported: whether
the plan is whole-arm clear at every waypoint and sub-step (``plan.collision_free``,
``arm_colliding_substeps``), the minimum distance, and the wall time (median over ``--repeats``
seeds), with the time per configuration of the scene's exact distance and broad phase for each
obstacle type against spheres of the same size.

Usage::

    python benchmarks/bench_scenes.py [--no-polish] [--particles N] [--iterations N] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from harness import report_to  # noqa: E402

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, load_scene, make_demonstrations  # noqa: E402
from lfdpso_pin.collision import CollisionScene, Sphere  # noqa: E402

QUERY = np.array([0.6, 0.25, 0.3])
R_SAFE = 0.01


def write_board_obj(path: Path) -> None:
    """A box [-1, 1]^3 as 12 triangles; the scene file scales it into a board."""
    V = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    F = [
        (0, 1, 3),
        (0, 3, 2),
        (4, 6, 7),
        (4, 7, 5),
        (0, 4, 5),
        (0, 5, 1),
        (2, 3, 7),
        (2, 7, 6),
        (0, 2, 6),
        (0, 6, 4),
        (1, 5, 7),
        (1, 7, 3),
    ]
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    path.write_text(text)


def camera_cloud(center, radius, n, rng, toward) -> np.ndarray:
    """``n`` points on the half of a sphere that faces ``toward``, with 1 mm noise."""
    u = rng.normal(size=(4 * n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = u[u @ toward > 0][:n]
    return center + radius * u + rng.normal(0, 0.001, u.shape)


def build_scene(robot, q_lfd, folder: Path, rng):
    """Each obstacle on the path a link sweeps (30-70 % of its arc length, as ``scene.random_scene``),
    touching the LfD motion somewhere and farther than 2 R_safe from the arm at its start and goal."""
    paths = robot.frame_positions(q_lfd)  # (N, F, 3)
    arcs = np.concatenate(
        [np.zeros((1, paths.shape[1])), np.cumsum(np.linalg.norm(np.diff(paths, axis=0), axis=2), axis=0)]
    )
    moving = np.flatnonzero(arcs[-1] > 0.05)
    write_board_obj(folder / "board.obj")

    def on_path():
        f = rng.choice(moving)
        s_ = rng.uniform(0.3, 0.7) * arcs[-1, f]
        return np.array([np.interp(s_, arcs[:, f], paths[:, f, k]) for k in range(3)]) + rng.normal(0, 0.01, 3)

    entries, draws = [], 0
    makers = [
        lambda c: {
            "type": "mesh",
            "path": "board.obj",
            "scale": [0.06, 0.06, 0.008],
            "center": c.tolist(),
            "rpy": rng.uniform(-0.5, 0.5, 3).tolist(),
            "name": "board",
        },
        lambda c: {"type": "point_cloud", "path": "cloud.npy", "resolution": 0.01, "name": "cloud"},
    ]
    for kind, make in enumerate(makers):
        for _ in range(300):
            draws += 1
            c = on_path()
            if kind == 1:
                np.save(folder / "cloud.npy", camera_cloud(c, 0.03, 10_000, rng, toward=np.array([1.0, 0.0, 0.0])))
            (folder / "scene.json").write_text(json.dumps({"obstacles": [make(c)]}))
            (ob,) = load_scene(folder / "scene.json")
            cs = CollisionScene(robot, [ob], r_safe=R_SAFE)
            if cs.distances(q_lfd[[0, -1]]).min() > 2 * R_SAFE and cs.distances(q_lfd).min() < 0:
                entries.append(make(c))
                break
        else:
            raise RuntimeError(f"no place found for obstacle {kind}")
    (folder / "scene.json").write_text(json.dumps({"obstacles": entries}, indent=1))
    obstacles = load_scene(folder / "scene.json")
    cs = CollisionScene(robot, obstacles, r_safe=R_SAFE)
    return obstacles, cs.check_path(q_lfd), draws


def per_config_cost(robot, obstacles, q_lfd, rng) -> list[tuple[str, float, float]]:
    Q = q_lfd[rng.integers(0, len(q_lfd), 300)] + rng.normal(0, 0.05, (300, robot.nv))
    rows = []
    for ob in obstacles:
        cs = CollisionScene(robot, [ob], r_safe=R_SAFE)
        t0 = time.perf_counter()
        cs.distances(Q)
        t1 = time.perf_counter()
        cs.penetration(Q)
        t2 = time.perf_counter()
        rows.append((type(ob).__name__, (t1 - t0) / len(Q) * 1e6, (t2 - t1) / len(Q) * 1e6))
    cs = CollisionScene(robot, [Sphere(q, 0.07) for q in robot.fk_batch(Q[:1])], r_safe=R_SAFE)
    t0 = time.perf_counter()
    cs.distances(Q)
    t1 = time.perf_counter()
    cs.penetration(Q)
    t2 = time.perf_counter()
    rows.append(("Sphere (reference)", (t1 - t0) / len(Q) * 1e6, (t2 - t1) / len(Q) * 1e6))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--particles", type=int, default=None, help="default: the planner's (20 with the polish, 100 without)"
    )
    p.add_argument(
        "--iterations", type=int, default=None, help="default: the planner's (10 with the polish, 200 without)"
    )
    p.add_argument(
        "--polish",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the hybrid planner (swarm + L-BFGS-B polish, default) or the paper's swarm alone",
    )
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the report to OUT/bench_scenes.md")
    args = p.parse_args()
    with report_to(args.out, "bench_scenes"):
        _report(args)


def _report(args) -> None:

    rng = np.random.default_rng(args.seed)
    robot = load_robot("panda")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    _, q_lfd = mpg.predict(QUERY)
    with tempfile.TemporaryDirectory() as tmp:
        obstacles, lfd, attempts = build_scene(robot, q_lfd, Path(tmp), rng)
        print(
            f"scene ({attempts} draws): {', '.join(type(o).__name__ for o in obstacles)}; LfD: "
            f"{int(np.sum(lfd['colliding_waypoints']))} colliding waypoints, "
            f"min distance {lfd['min_distance']:.4f} m"
        )
        print("\n| obstacle | exact distance (us / configuration) | penalty with broad phase (us / configuration) |")
        print("|---|---|---|")
        for name, d_us, p_us in per_config_cost(robot, obstacles, q_lfd, rng):
            print(f"| {name} | {d_us:.0f} | {p_us:.0f} |")
        print(
            "\n| seed | collision_free | arm colliding waypoints / sub-steps | sub-steps per segment | "
            "min distance (m) | wall time (s) |"
        )
        print("|---|---|---|---|---|---|")
        times, clear = [], []
        planner = LfdPsoPlanner(
            robot,
            mpg,
            obstacles,
            space="joint",
            particles=args.particles,
            iterations=args.iterations,
            r_safe=R_SAFE,
            polish=args.polish,
        )
        for seed in range(args.repeats):
            plan = planner.plan(QUERY, seed=seed)
            r = plan.report
            times.append(r.timing.wall_time_s)
            clear.append(plan.collision_free)
            print(
                f"| {seed} | {plan.collision_free} | "
                f"{r.arm.colliding_waypoints} / {r.arm.colliding_substeps} | "
                f"{r.arm.substeps_per_segment} | {r.arm.min_distance_m:.4f} | {r.timing.wall_time_s:.1f} |"
            )
    setting = f"{planner.optimizer.n_particles} particles x {planner.optimizer.iterations} iterations"
    print(
        f"\nPanda, mesh + 10^4-point cloud, {setting}, polish={args.polish}: {sum(clear)}/{len(clear)} "
        f"whole-arm clear at the sub-steps, median wall time {np.median(times):.1f} s"
    )


if __name__ == "__main__":
    main()
