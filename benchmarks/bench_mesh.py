"""Mesh obstacles: how long a large triangle mesh takes to load (issue #34 item 9).

Reported, for icospheres of 20480 to 327680 triangles written to binary STL files, median CPU
time (``time.process_time``) of:

* Coal's loader (assimp reads the file, Coal builds its BVH), which ``Mesh`` calls once;
* the triangle read-out (``tri_indices`` per triangle, streamed into one array) and the
  closedness test (:attr:`lfdpso_pin.Mesh.closed`), both done by this library on top of it;
* the former read-out (a list of lists) and closedness test (``np.unique(axis=0)``), written
  here, and whether they give the same triangles and the same answer;
* ``Mesh(path)`` then ``.closed`` end to end.

Usage::

    python benchmarks/bench_mesh.py [--quick] [--repeats 3] [--out results/bench]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import coal
import harness as C
import numpy as np
from bench_inside import icosphere, write_stl

from lfdpso_pin import Mesh
from lfdpso_pin.world import mesh as mesh_module

LEVELS = (5, 6, 7)  # 20480, 81920, 327680 triangles


def former_triangles(geom) -> np.ndarray:
    """The former read-out: three ``tri_indices`` calls per triangle, a list of lists."""
    return np.array([[geom.tri_indices(i)[k] for k in range(3)] for i in range(geom.num_tris)], dtype=np.int64)


def former_closed(V, T) -> bool:
    """The former closedness test: ``np.unique`` on rows (vertices, then sorted edges)."""
    size = float(np.ptp(V, axis=0).max()) or 1.0
    _, ids = np.unique(np.round(V / (1e-9 * size)), axis=0, return_inverse=True)
    T = ids.reshape(-1)[T]
    E = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    _, counts = np.unique(E, axis=0, return_counts=True)
    return bool(len(T)) and bool(np.all(counts == 2))


def rows_for(folder: Path, levels, repeats: int):
    rows, totals, same = [], [], []
    for level in levels:
        V, F = icosphere(level)
        path = write_stl(folder / f"ball{level}.stl", 0.1 * V, F)
        _, t_load, (geom, *_) = C.clock_median(lambda p=path: coal.MeshLoader().load(str(p), np.ones(3)), repeats)
        Vg = np.asarray(geom.vertices(), dtype=float)
        _, t_tris, (T, *_) = C.clock_median(lambda g=geom: mesh_module._triangle_indices(g), repeats)
        _, t_closed, (closed, *_) = C.clock_median(lambda v=Vg, t=T: mesh_module._is_closed(v, t), repeats)
        _, t_old_tris, (T_old, *_) = C.clock_median(lambda g=geom: former_triangles(g), 1)
        _, t_old_closed, (old_closed, *_) = C.clock_median(lambda v=Vg, t=T: former_closed(v, t), 1)
        _, t_total, (ok, *_) = C.clock_median(lambda p=path: Mesh(p).closed, repeats)
        same.append(bool(np.array_equal(T, T_old)) and bool(closed and old_closed and ok))
        totals.append((len(F), t_total, t_tris + t_closed))
        rows.append(
            [len(F), C.fmt(t_load), C.fmt(t_tris), C.fmt(t_closed), C.fmt(t_old_tris), C.fmt(t_old_closed)]
            + [C.fmt(t_total), C.fmt(same[-1])]
        )
    head = ["triangles", "Coal loader [s]", "read-out [s]", "closed [s]", "former read-out [s]", "former closed [s]"]
    head += ["Mesh(path).closed [s]", "same as former"]
    return "### Loading a closed icosphere mesh (binary STL), median CPU time\n\n" + C.table(head, rows), totals, same


def main() -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    t0 = time.perf_counter()
    levels = LEVELS[:2] if args.quick else LEVELS
    with tempfile.TemporaryDirectory() as tmp:
        text, totals, same = rows_for(Path(tmp), levels, args.repeats)
    n, _, ours = totals[-1]
    targets = [
        C.Target("read-outs and closedness equal to the former code (meshes)", sum(same), len(same), op=">="),
        C.Target(f"this library's share of a load (read-out + closed), {n} triangles", ours, 1.0, unit="s"),
    ]
    return C.finish([C.header("Mesh loading", args.quick), text], targets, t0, args.out, "bench_mesh")


if __name__ == "__main__":
    raise SystemExit(main())
