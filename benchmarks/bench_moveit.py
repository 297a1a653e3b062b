"""MotionBenchMaker scenes and problems: loading, clearance of their start and goal, distance cost.

The vendored MotionBenchMaker problems (``benchmarks/data/mbm/panda_problems.tar.bz2``: 3 Panda
classes x 100 problems, see its README for the source and licence) are unpacked into a temporary
folder. Reported:

* every scene loads (``lfdpso_pin.load_scene``), with as many objects of each type as its file
  names (counted on the file's text, not by the loader), and the load time per scene;
* with the fingers locked open (0.04 m, as the problems were made), the share of problems whose
  start and goal configurations (``lfdpso_pin.moveit.load_request``) are both clear of their own
  scene by R_safe = 1 mm, for the Panda's collision meshes (convex hulls) and for its primitive
  model; the rest are counted;
* the distance cost per configuration (every link against every object of the scene, exact Coal
  distances, ``CollisionScene.distances``) of both collision models, at random configurations;
* a Panda on a table with its allowed-collision matrix, holding a box (``attached_collision_objects``):
  plans checked by Pinocchio FK and Coal built in the benchmark (``grasped_table.py``).

Usage::

    python benchmarks/bench_moveit.py [--quick] [--out results/bench]
"""

from __future__ import annotations

import collections
import re
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np  # noqa: E402
from harness import ROOT, Target, clock, finish, fmt, header, parser, table  # noqa: I001 (sets BLAS threads first)

from lfdpso_pin import load_robot, load_scene  # noqa: E402
from lfdpso_pin.collision import CollisionScene  # noqa: E402
from lfdpso_pin.errors import LfdPsoError  # noqa: E402
from lfdpso_pin.moveit import load_request  # noqa: E402

ARCHIVE = ROOT / "benchmarks" / "data" / "mbm" / "panda_problems.tar.bz2"
R_SAFE = 0.001
OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
MODELS = ("mesh", "primitive")


def _file_counts(text: str) -> tuple[int, collections.Counter]:
    """Objects and primitive types as the file's own lines name them (independent of the loader)."""
    ids = re.findall(r"^\s*-?\s*id: \S+$", text, re.M)
    return len(ids), collections.Counter(re.findall(r"type: (box|cylinder|sphere|cone)\b", text))


def main() -> int:
    args = parser(__doc__.splitlines()[0]).parse_args()
    t0 = time.perf_counter()
    per_class = 10 if args.quick else 100
    parts = [header("MotionBenchMaker scenes and problems (Panda)", args.quick)]
    with tempfile.TemporaryDirectory() as tmp:
        with tarfile.open(ARCHIVE, "r:bz2") as tar:
            tar.extractall(tmp, filter="data")
        classes = sorted(Path(tmp).glob("problems/*_panda"))
        problems = {c.name: sorted(c.glob("scene*.yaml"))[:per_class] for c in classes}

        # -------------------------------------------------------------- loading
        rows, times, walls, mismatches, scenes = [], [], [], 0, {}
        for name, files in problems.items():
            ts, ws, kinds = [], [], collections.Counter()
            for f in files:
                wall, cpu, obs = clock(lambda f=f: load_scene(f))
                n_ids, types = _file_counts(f.read_text())
                loaded = collections.Counter(type(o).__name__.lower() for o in obs)
                mismatches += len(obs) != n_ids or loaded != types
                ts.append(cpu)
                ws.append(wall)
                kinds.update(loaded)
                scenes[f] = obs
            times += ts
            walls += ws
            objects = ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))
            rows.append(
                [name, len(files), objects, fmt(1e3 * np.median(ts)), fmt(1e3 * max(ts)), fmt(1e3 * np.median(ws))]
            )
        parts += [
            "### Loading\n",
            table(["class", "scenes", "objects loaded", "median CPU [ms]", "max CPU [ms]", "median wall [ms]"], rows),
            "\nCPU time is what an idle machine shows (the loader is single-threaded); wall time here includes "
            "waiting for one of the 2 shared cores.",
            f"\nObject counts or types differing from the file's text: {mismatches} of {len(times)} scenes.\n",
        ]

        # -------------------------------------------------------------- start and goal clearance
        robots = {m: load_robot("panda", collision=m, locked_joints=OPEN) for m in MODELS}
        clear = {m: collections.Counter() for m in MODELS}
        rest = {m: collections.Counter() for m in MODELS}
        cost = {m: [] for m in MODELS}
        rng = np.random.default_rng(args.seed)
        rows, refused = [], []
        for name, files in problems.items():
            row = [name, len(files)]
            for m in MODELS:
                robot = robots[m]
                for f in files:
                    try:
                        req = load_request(f.with_name(f.name.replace("scene", "request")), robot)
                    except LfdPsoError as exc:  # a goal outside example-robot-data's joint limits
                        rest[m]["outside the joint limits"] += 1
                        if m == MODELS[0]:
                            refused.append(str(exc).split("problems/")[-1])
                        continue
                    scene = CollisionScene(robot, scenes[f], r_safe=R_SAFE)
                    d = scene.distances(np.stack([req.start, req.goal])).min(axis=1)
                    ok = d >= R_SAFE
                    clear[m][name] += bool(ok.all())
                    rest[m]["start"] += not ok[0]
                    rest[m]["goal"] += not ok[1]
                    if len(cost[m]) < (5 if args.quick else 20):  # distance cost, on the first scenes of a class
                        Q = rng.uniform(robot.lower, robot.upper, (50, robot.nv))
                        wall, cpu, _ = clock(lambda scene=scene, Q=Q: scene.distances(Q))
                        cost[m].append((cpu / len(Q), len(scenes[f])))
                row.append(f"{clear[m][name]}/{len(files)}")
            rows.append(row)
        n = sum(len(f) for f in problems.values())
        total = {m: sum(clear[m].values()) for m in MODELS}
        rows.append(["all", n, *(f"{total[m]}/{n} ({100 * total[m] / n:.0f} %)" for m in MODELS)])
        parts += [
            f"### Start and goal clear of their scene by R_safe = {R_SAFE * 1e3:g} mm (fingers open, 0.04 m)\n",
            table(["class", "problems", "meshes (convex hulls)", "primitive model"], rows),
            "\nNot clear: "
            + "; ".join(
                f"{m}: start {rest[m]['start']}, goal {rest[m]['goal']}, request refused "
                f"{rest[m]['outside the joint limits']}"
                for m in MODELS
            )
            + " (a problem can fail at both ends). Refused requests (counted as not clear): "
            + ("; ".join(refused) or "none")
            + ".\n",
            "### Distance cost per configuration (every link against every object, exact Coal distances)\n",
            table(
                ["collision model", "robot geometries", "objects per scene (median)", "CPU per configuration [us]"],
                [
                    [
                        m,
                        len(robots[m].collision_model.geometryObjects),
                        fmt(np.median([o for _, o in cost[m]])),
                        fmt(1e6 * np.median([c for c, _ in cost[m]])),
                    ]
                    for m in MODELS
                ],
            ),
            f"\nRatio meshes / primitive: "
            f"{np.median([c for c, _ in cost['mesh']]) / np.median([c for c, _ in cost['primitive']]):.2f} "
            "(medians over scenes, 50 uniform configurations each).\n",
        ]
    import grasped_table

    grasped_parts, grasped_targets = grasped_table.run()
    parts += grasped_parts
    targets = [
        Target("scenes whose objects differ from their file", mismatches, 0, "<=", spec="d"),
        Target("median load time per scene (CPU)", 1e3 * float(np.median(times)), 20.0, "<=", "ms"),
        Target("problems clear at start and goal (meshes, fingers open)", 100 * total["mesh"] / n, 95.0, ">=", "%"),
        *grasped_targets,
    ]

    return finish(parts, targets, t0, args.out, "bench_moveit")


if __name__ == "__main__":
    raise SystemExit(main())
