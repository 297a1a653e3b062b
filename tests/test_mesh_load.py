"""Loading triangle meshes (issue #34 item 9): the triangles and closedness of a large mesh, fast.

References: the triangles as written to the file (coordinates, not Coal's vertex numbering), the
per-triangle ``tri_indices`` read-out on Coal's own geometry, and closedness known by construction
(an icosphere is closed; without one triangle, it is open along that triangle's three edges).
"""

from __future__ import annotations

import struct
import sys
import time
from pathlib import Path

import coal
import numpy as np
import pytest

from lfdpso_pin import Mesh
from lfdpso_pin.world import mesh as mesh_module

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_inside import icosphere  # noqa: E402


def write_stl(path: Path, V, F) -> Path:
    """A binary STL: per triangle, a zero normal, three float32 vertices and a zero attribute."""
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[F]
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(F)) + rec.tobytes())
    return path


def _rows(corners: np.ndarray) -> np.ndarray:
    """Triangles (T, 3, 3) as rows of 9 coordinates, sorted: the same set in any order compares equal."""
    flat = corners.reshape(len(corners), 9)
    return flat[np.lexsort(flat.T[::-1])]


@pytest.mark.parametrize("level", [1, 3])
def test_mesh_triangles_equal_the_file_and_the_per_triangle_read_out(tmp_path, level):
    V, F = icosphere(level)
    V = 0.1 * V
    mesh = Mesh(write_stl(tmp_path / "ball.stl", V, F))
    Vm, T = mesh.triangles()
    assert T.shape == F.shape and T.dtype.kind == "i"
    # Coal numbers vertices and orders triangles its own way; the triangles, corners in order, are the file's.
    assert np.array_equal(_rows(Vm[T]), _rows(V[F].astype(np.float32).astype(float)))
    geom = coal.MeshLoader().load(str(tmp_path / "ball.stl"), np.ones(3))
    slow = np.array([[geom.tri_indices(i)[k] for k in range(3)] for i in range(geom.num_tris)])
    assert np.array_equal(mesh_module._triangle_indices(geom), slow)


def test_closed_and_open_meshes(tmp_path):
    V, F = icosphere(3)
    assert Mesh(write_stl(tmp_path / "closed.stl", V, F)).closed
    assert not Mesh(write_stl(tmp_path / "open.stl", V, F[1:])).closed  # a hole of one triangle
    # Two spheres sharing no edge: still closed; a triangle doubled: three faces on its edges, not closed.
    both = np.concatenate([F, F + len(V)])
    assert Mesh(write_stl(tmp_path / "two.stl", np.vstack([V, V + 3.0]), both)).closed
    assert not Mesh(write_stl(tmp_path / "doubled.stl", V, np.vstack([F, F[:1]]))).closed


def test_large_mesh_loads_in_under_a_second_beyond_coal(tmp_path, monkeypatch):
    # 327680 triangles: what this library adds to Coal's loader (reading the triangles out, the
    # closedness test) takes <= 1 s of CPU time (it was 3.3 s: a Python list of lists, np.unique on rows).
    V, F = icosphere(7)
    path = write_stl(tmp_path / "ball7.stl", 0.1 * V, F)
    spent = []
    load = mesh_module._load_mesh

    def timed(*args):
        c0 = time.process_time()
        out = load(*args)
        spent.append(time.process_time() - c0)
        return out

    monkeypatch.setattr(mesh_module, "_load_mesh", timed)
    c0 = time.process_time()
    mesh = Mesh(path)
    closed = mesh.closed
    ours = time.process_time() - c0 - spent[0]
    assert closed and len(mesh.triangles()[1]) == 327680
    assert ours <= 1.0, f"{ours:.2f} s beyond Coal's loader"
