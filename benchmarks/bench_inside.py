"""Closed meshes: the inside test (ray parity on a grid) against brute force, and plans around a ball.

A link wholly inside a closed surface mesh touches no triangle, so Coal reads it as clear; the
scene signs its distance by :meth:`lfdpso_pin.Mesh.contains`. That test was brute force (every
point against every triangle): 339 s per plan on a 179k-triangle mesh. Now each point meets only
the triangles whose shadow along the ray covers it (a grid built on the first call).

Reported:

* per call, for icospheres of 1280 to 327680 triangles: the brute-force parity test (written
  here, the former implementation) and ``Mesh.contains`` on the same 400 points, their median
  times, and whether they agree (they must, point for point);
* a Panda joint-space plan around a ball mesh of 1280 and of 20480 (``--quick``: 5120) triangles
  centred on the LfD motion's end-effector path (the whole arm checked): wall time,
  ``collision_free`` and the minimum distance of the plan (skipped with ``--no-plans``). What
  remains of a plan's time grows with the mesh: it is Coal's BVH distance between the links'
  meshes and the ball (a profile of the 20480-triangle plan: 85 % in those calls, 8 % in the
  inside test).

Usage::

    python benchmarks/bench_inside.py [--quick] [--repeats 3] [--no-plans] [--out results/bench]
"""

from __future__ import annotations

import struct
import tempfile
import time
from pathlib import Path

import harness as C
import numpy as np

from lfdpso_pin import LfdPsoPlanner, Mesh
from lfdpso_pin.collision import CollisionScene

LEVELS = (3, 5, 6, 7)  # 1280, 20480, 81920, 327680 triangles


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: vertices (n, 3) and triangles (20 * 4^level, 3), outward-wound."""
    t = (1 + 5**0.5) / 2
    V = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t]]
    V += [[0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6]]
    F += [[7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10]]
    F += [[8, 6, 7], [9, 8, 1]]
    V = np.array(V, dtype=float) / np.linalg.norm(V[0])
    F = np.array(F)
    for _ in range(level):
        edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = V[uniq[:, 0]] + V[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1)[:, None]
        m = len(V) + inv.reshape(3, -1).T  # midpoints of edges (0-1, 1-2, 2-0) of every triangle
        V = np.vstack([V, mid])
        a, b, c = F.T
        F = np.concatenate([np.c_[a, m[:, 0], m[:, 2]], np.c_[b, m[:, 1], m[:, 0]], np.c_[c, m[:, 2], m[:, 1]], m])
    return V, F


def write_stl(path: Path, V, F) -> Path:
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[F]
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(F)) + rec.tobytes())
    return path


def brute_force_contains(mesh: Mesh, P: np.ndarray, chunk: int = 4_000_000) -> np.ndarray:
    """The former test: every point against every triangle (Moeller-Trumbore), same ray."""
    V, T = mesh.triangles()
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    d = np.array([0.9284, 0.3103, 0.2047])
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    out = np.zeros(len(P), dtype=bool)
    step = max(1, chunk // len(T))
    for i in range(0, len(P), step):
        s_ = P[i : i + step, None, :] - a[None]
        u = np.einsum("ktj,tj->kt", s_, h) * inv
        qv = np.cross(s_, e1[None])
        v = (qv @ d) * inv
        t = np.einsum("ktj,tj->kt", qv, e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        out[i : i + step] = hit.sum(axis=1) % 2 == 1
    return out


def per_call(folder: Path, levels, rng, repeats: int) -> tuple[str, list]:
    rows, agree, grid = [], [], []
    for level in levels:
        V, F = icosphere(level)
        mesh = Mesh(write_stl(folder / f"ball{level}.stl", V * 0.1, F), center=[0.5, 0.0, 0.4])
        P = np.array([0.5, 0.0, 0.4]) + rng.uniform(-0.12, 0.12, (400, 3))
        build, _, _ = C.clock(lambda m=mesh, p=P: m.contains(p[:1]))
        t_brute, _, (ref, *_) = C.clock_median(lambda m=mesh, p=P: brute_force_contains(m, p), repeats)
        t_grid, _, (got, *_) = C.clock_median(lambda m=mesh, p=P: m.contains(p), repeats)
        same = bool(np.array_equal(ref, got))
        agree.append(same)
        grid.append(t_grid)
        rows.append(
            [len(F), C.fmt(build, ".3g"), C.fmt(1e3 * t_brute), C.fmt(1e3 * t_grid), C.fmt(t_brute / t_grid), same]
        )
    head = ["triangles", "grid build [s]", "brute force [ms]", "grid [ms]", "speed-up", "same answers"]
    return "### Inside test, 400 points per call (median)\n\n" + C.table(head, rows), agree, grid


def plans(folder: Path, levels, repeats: int, seed: int) -> str:
    robot, _, mpg = C.learned("panda")
    scene0 = C.make_scene(robot, mpg, np.random.default_rng(seed), n_spheres=1, radius=(0.06, 0.06))
    centre, radius = scene0.obstacles[0, :3], scene0.obstacles[0, 3]
    rows = []
    for level in levels:
        V, F = icosphere(level)
        mesh = Mesh(write_stl(folder / f"plan{level}.stl", V, F), scale=radius, center=centre)
        planner = LfdPsoPlanner(robot, mpg, [mesh], space="joint", r_safe=scene0.r_safe)
        wall, _, out = C.clock_median(lambda p=planner: p.plan(scene0.query, seed=seed), repeats)
        plan = out[0]
        d = CollisionScene(robot, [mesh]).distances(plan.q).min()
        rows.append([len(F), C.fmt(wall), C.fmt(plan.collision_free), C.fmt(1e3 * d)])
    head = ["ball triangles", "plan wall [s]", "collision_free", "min distance [mm]"]
    text = (
        f"### Panda joint-space plans around a closed ball mesh (r = {100 * radius:.0f} cm, on the LfD path)\n\n"
        + C.table(head, rows)
    )
    return text


def main() -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-plans", action="store_true", help="only the per-call inside test")
    args = p.parse_args()
    t0 = time.perf_counter()
    levels = LEVELS[:2] if args.quick else LEVELS
    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        calls, agree, grid = per_call(Path(tmp), levels, rng, args.repeats)
        parts = [C.header("Closed meshes: inside test", args.quick), calls]
        if not args.no_plans:
            parts.append(plans(Path(tmp), (3, 4 if args.quick else 5), 1, args.seed))
    big, small = 20 * 4 ** levels[-1], 20 * 4 ** levels[0]
    targets = [
        C.Target("inside test answers equal to brute force (meshes)", sum(agree), len(agree), op=">="),
        C.Target(f"inside test time per call, {big} vs {small} triangles", grid[-1] / grid[0], 3.0, unit="x"),
    ]
    return C.finish(parts, targets, t0, args.out, "bench_inside")


if __name__ == "__main__":
    raise SystemExit(main())
