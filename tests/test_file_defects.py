"""File and data defects found by adversarial use (issue #23): every bad file gives one line.

Plans, models, scenes, meshes, point clouds and demonstrations are read by one reader or
validator each, which checks what it reads before it allocates or builds anything. Reproducers
that crashed (a segfault) or asked for huge allocations run in a subprocess with a memory limit
and a timeout, so that a regression fails the test instead of taking the test run down.
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lfdpso_pin import (
    MPG,
    Capsule,
    LfdPsoError,
    LfdPsoPlanner,
    Mesh,
    Plan,
    PointCloud,
    Sphere,
    dmp,
    load_demonstrations,
    load_scene,
)
from lfdpso_pin._base.io import read_npz
from lfdpso_pin.demonstrations import dof_names

ROOT = Path(__file__).resolve().parents[1]
QUERY = [0.12, -0.04, 0.04]


def one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text, text
    return text


def run_limited(code: str, *, memory_gb: float = 3.0, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter under RLIMIT_AS and a timeout (a crash cannot spread)."""

    def limit():
        import resource

        n = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (n, n))

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit,
        env=env,
        cwd=str(ROOT),
    )


def assert_refused(proc: subprocess.CompletedProcess, match: str):
    """The subprocess printed ``REFUSED <message>`` (an LfdPsoError) and exited normally."""
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-2000:]}"
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("REFUSED ")]
    assert lines, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert match in lines[0], lines[0]


# ------------------------------------------------------------------------- plan files
@pytest.fixture(scope="module")
def plan_file(robot, mpg, tmp_path_factory):
    plan = LfdPsoPlanner(robot, mpg, [[0.15, -0.01, -0.05, 0.04]], particles=6, iterations=2).plan(QUERY)
    return plan.save(tmp_path_factory.mktemp("plan") / "plan.npz")


def _rewrite(src: Path, dst: Path, **changes) -> Path:
    """A copy of an npz with some members replaced (None: removed)."""
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    np.savez(dst, **{k: v for k, v in arrays.items() if v is not None})
    return dst


@pytest.mark.parametrize(
    "verdict", [np.array("no"), np.array("False"), np.array(np.nan), np.array(1.0), np.array([True, False])]
)
def test_plan_load_parses_the_verdict_strictly(plan_file, tmp_path, verdict):
    # Item 4: bool("no") and bool(nan) are True: the damaged plan loaded as collision-free.
    path = _rewrite(plan_file, tmp_path / "p.npz", collision_free=verdict)
    with pytest.raises(LfdPsoError, match="collision_free must be true or false") as exc:
        Plan.load(path)
    one_line(exc)


@pytest.mark.parametrize("verdict", [True, False])
def test_plan_load_keeps_a_stored_verdict(plan_file, tmp_path, verdict):
    path = _rewrite(plan_file, tmp_path / "p.npz", collision_free=np.array(verdict))
    assert Plan.load(path).collision_free is verdict


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(report=np.array("[1, 2]")), "expected a JSON object, got list"),
        (dict(report=np.array('"clear"')), "expected a JSON object, got str"),
        (dict(report=np.array("null")), "expected a JSON object, got NoneType"),
        (dict(report=np.array("[" * 100_000 + "]" * 100_000)), "nested deeper"),
        (dict(report=np.array('{"wall_time_s": ' + "9" * 5000 + "}")), None),  # past Python's int-digit limit
        (dict(report=np.array(5.0)), "expected JSON text"),
        (dict(report=np.array('{"stages": 5}')), "report key 'stages': expected a JSON array, got int"),
        (dict(report=np.array('{"stages": [1]}')), "report key 'stages': expected a JSON object, got int"),
        (dict(report=np.array('{"search": "rrt"}')), "report key 'search': expected a JSON object, got str"),
        (dict(q=np.array([["a", "b"], ["c", "d"]])), "must be numeric"),
        (dict(q=np.zeros((2, 3), dtype=complex)), "must be numeric"),
        (dict(t=None), "missing t"),
        (dict(fitness=np.array([np.nan])), "NaN"),
    ],
    ids=[
        "list",
        "string",
        "null",
        "deep",
        "huge-int",
        "number",
        "stages-number",
        "stage-number",
        "search-string",
        "text-q",
        "complex-q",
        "no-t",
        "nan",
    ],
)
def test_plan_load_raises_only_lfdpso_errors(plan_file, tmp_path, changes, match):
    # Item 9: each of these raised a TypeError, RecursionError or ValueError with a traceback.
    path = _rewrite(plan_file, tmp_path / "p.npz", **changes)
    try:
        plan = Plan.load(path)
    except LfdPsoError as exc:
        assert "\n" not in str(exc) and (match is None or match in str(exc)), str(exc)
    else:  # the huge integer reads as a (finite or infinite) float: the plan loads
        assert match is None and isinstance(plan.report.timing.wall_time_s, float)


def test_plan_load_reads_a_huge_report_integer_as_a_float(plan_file, tmp_path):
    path = _rewrite(plan_file, tmp_path / "p.npz", report=np.array('{"n": ' + "1" * 400 + "}"))
    assert Plan.load(path).report.extra["n"] == float("1" * 400)


# ------------------------------------------------------------------------------ npz
def test_read_npz_decompresses_only_the_members_asked_for(tmp_path):
    # Item 10: an extra, highly compressible member cost its full size although nothing read it.
    path = tmp_path / "demo.npz"
    np.savez_compressed(path, t=np.linspace(0, 1, 20), junk=np.zeros(10_000_000))  # 80 MB, 80 kB on disk
    assert path.stat().st_size < 2_000_000
    tracemalloc.start()
    try:
        data = read_npz(path, "demonstration file", keys=("t", "q"))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert set(data) == {"t"} and peak < 20_000_000, peak


def _npz_with_forged_header(path: Path, shape) -> Path:
    """An npz whose member q.npy claims ``shape`` in its header but holds 24 bytes of data."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("q.npy", header.getvalue() + np.zeros(3).tobytes())
        z.writestr("t.npy", _npy_bytes(np.linspace(0, 1, 3)))
    return path


def _npy_bytes(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _ply(path: Path, fmt: str) -> Path:
    """A PLY file whose 150-byte header claims 10^12 vertices, followed by one."""
    head = f"ply\nformat {fmt} 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\n"
    head += "property float z\nend_header\n"
    body = struct.pack("<3f", 0.1, 0.2, 0.3) if fmt != "ascii" else b"0.1 0.2 0.3\n"
    path.write_bytes(head.encode() + body)
    return path


#: Tampered model files (item 8): the change to a saved model, and what the refusal must say.
TAMPERED = {
    "theta-longer": (dict(theta="append"), "theta has 5 values; a 'rq' kernel on 3-D queries has 4"),
    "rbf-with-rq-theta": (dict(kernel=np.array("rbf")), "theta has 4 values; a 'rbf' kernel on 3-D queries has 5"),
    "theta-1e300": (dict(theta="huge"), "outside the kernel's bounds"),
    "alpha_z-1e300": (dict(alpha_z=np.array(1e300)), "alpha_z must be <= 10000"),
    "substeps-5000": (dict(substeps=np.array(5000)), "substeps must be <= 100"),
    "n_basis-1e9": (dict(n_basis=np.array(1e9)), "n_basis must be <= 1000"),
    "n_basis-20.5": (dict(n_basis=np.array(20.5)), "n_basis must be an integer"),
    "n_basis-pair": (dict(n_basis=np.array([20, 20])), "n_basis must be a single number"),
    "beta_z-text": (dict(beta_z=np.array("1")), "beta_z must be a single number"),
    "kernel-unknown": (dict(kernel=np.array("linear")), "kernel must be one of"),
    "n_joints-0": (dict(n_joints=np.array(0)), "n_joints must be >= 1"),
    "no-theta": (dict(theta=None), "missing ['theta']"),
    "fit_error-length": (dict(fit_error=np.zeros(3)), "fit_error has 3 values"),
    "joint_names-twice": (dict(joint_names=np.array(["a", "a", "b"])), "joint_names"),
    "t-decreasing": (dict(t=np.array([0.0, 0.2, 0.1])), "strictly increasing"),
    "random_state-0.5": (dict(random_state=np.array(0.5)), "random_state must be an integer"),
    "n_out-6000": (dict(n_out=np.array(6000)), "a prediction of 6000 samples needs about"),  # item 7
}


@pytest.fixture(scope="module")
def limited(mpg, tmp_path_factory):
    """Every bounded-resource case, run in ONE subprocess under a 3 GiB RLIMIT_AS and a timeout.

    Returns case -> ``"REFUSED <message>"`` (an LfdPsoError), ``"RAW <exception>"`` or ``"OK"``.
    Before the fixes these cases asked for 8 TB (a forged npz header), 12 TB (a PLY count),
    8.6 GiB (6000 samples), 7.45 GiB (n_basis = 1e9) or 25 s and 3.4 GB (substeps = 5000).
    """
    folder = tmp_path_factory.mktemp("limited")
    model = mpg.save(folder / "model.npz")
    with np.load(model, allow_pickle=False) as z:
        theta = z["theta"]
    cases = {
        "npz-forged-header": f"read_npz({str(_npz_with_forged_header(folder / 'bomb.npz', (10**12,)))!r})",
        "ply-binary": f"PointCloud.from_file({str(_ply(folder / 'b.ply', 'binary_little_endian'))!r})",
        "ply-ascii": f"PointCloud.from_file({str(_ply(folder / 'a.ply', 'ascii'))!r})",
        "fit-6000": "MPG(n_samples=6000).fit(demos.queries, demos).predict(QUERY)",
    }
    npy = folder / "cloud.npy"
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**11, 3)})
    npy.write_bytes(header.getvalue() + np.zeros(3).tobytes())
    cases["npy-forged-header"] = f"PointCloud.from_file({str(npy)!r})"
    for name, (changes, _) in TAMPERED.items():
        changes = dict(changes)
        if isinstance(changes.get("theta"), str):
            changes["theta"] = np.append(theta, 0.0) if changes["theta"] == "append" else np.full_like(theta, 1e300)
        path = _rewrite(model, folder / f"{name}.npz", **changes)
        cases[name] = f"MPG.load({str(path)!r}).predict(QUERY)"
    lines = [
        "import numpy as np",
        "from lfdpso_pin import MPG, LfdPsoError, PointCloud, load_robot, make_demonstrations",
        "from lfdpso_pin._base.io import read_npz",
        f"QUERY = {QUERY!r}",
        "demos = make_demonstrations(load_robot('paper-arm'))",
    ]
    for name, call in cases.items():
        lines += [
            "try:",
            f"    {call}",
            f"    print({name!r}, 'OK', sep='\\t', flush=True)",
            "except LfdPsoError as e:",
            f"    print({name!r}, 'REFUSED ' + str(e).replace(chr(10), ' | '), sep='\\t', flush=True)",
            "except BaseException as e:",
            f"    print({name!r}, 'RAW ' + type(e).__name__ + ': ' + str(e)[:200], sep='\\t', flush=True)",
        ]
    proc = run_limited("\n".join(lines), memory_gb=3.0, timeout=600)
    out = dict(line.split("\t", 1) for line in proc.stdout.splitlines() if "\t" in line)
    return {name: out.get(name, f"RAW exit {proc.returncode}: {proc.stderr[-300:]}") for name in cases}


def assert_case_refused(limited, case: str, match: str):
    result = limited[case]
    assert result.startswith("REFUSED ") and " | " not in result, result
    assert match in result, result


def test_npz_member_is_bounded_by_its_declared_size(limited):
    # A 300-byte file whose member header claims 10^12 floats: numpy allocates what the header says.
    assert_case_refused(limited, "npz-forged-header", "claims shape (1000000000000,)")


def test_npy_point_cloud_header_is_checked_against_the_file_size(limited):
    assert_case_refused(limited, "npy-forged-header", "header claims shape")


# ------------------------------------------------------------------------- PLY files
@pytest.mark.parametrize("case", ["ply-binary", "ply-ascii"])
def test_ply_vertex_count_is_checked_against_the_file_size(limited, case):
    # Item 6: a 150-byte header claiming 10^12 vertices took 68 s and 5.3 GB, then a MemoryError.
    assert_case_refused(limited, case, "declares 1000000000000 vertices")


def test_ply_with_the_right_count_still_reads(tmp_path):
    P = np.array([[0.1, 0.2, 0.3], [-0.1, 0.0, 0.5]])
    path = tmp_path / "cloud.ply"
    head = "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
    path.write_bytes((head + "property double z\nend_header\n").encode() + P.astype("<f8").tobytes())
    assert np.array_equal(PointCloud.from_file(path).points, P)


# ------------------------------------------------------------------ OcTree extent
def test_point_cloud_beyond_the_octree_extent_is_refused_before_coal():
    # Item 5: one point at 0.5 m with resolution 1e-5 (50000 voxels out; Coal keeps 2^15) was
    # silently dropped, and the empty tree crashed the distance query with exit 139.
    proc = run_limited(
        """
        import numpy as np, coal
        from lfdpso_pin import PointCloud, LfdPsoError
        try:
            cloud = PointCloud(np.array([[0.5, 0.0, 0.0]]), resolution=1e-5)
        except LfdPsoError as e:
            print("REFUSED", e)
        else:
            tree, _ = cloud.to_coal()
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            coal.distance(tree, coal.Transform3s(), coal.Sphere(0.01), coal.Transform3s(), req, res)
            print("NOT REFUSED", res.min_distance)
        """,
        timeout=120,
    )
    assert_refused(proc, "reaches only 0.32767 m")


def test_point_cloud_just_inside_the_octree_extent_is_kept_by_coal():
    # The other side of the limit: every point within it is a voxel of Coal's tree, at its place.
    res = 1e-5
    P = np.array([[0.0, 0.0, 0.0], [0.3276, 0.0, 0.0], [0.0, -0.3276, 0.0]])
    tree, _ = PointCloud(P, resolution=res).to_coal()
    boxes = np.asarray(tree.toBoxes())
    assert len(boxes) == 3
    centres = np.sort(boxes[:, :3], axis=0)
    assert np.allclose(centres, np.sort(P, axis=0), atol=res)


# ------------------------------------------------------------------ memory estimate
@pytest.mark.parametrize("n, substeps", [(300, 10), (200, 3), (400, 1)])
def test_rollout_estimate_bounds_what_the_integration_allocates(n, substeps):
    # Item 7: the responses of n samples go through an (n, n - 1, substeps) kernel.
    tracemalloc.start()
    try:
        dmp._response.__wrapped__(20, 4.0, 1.0, 0.1, substeps, n)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= dmp.rollout_bytes(n, substeps) <= 2 * peak


def test_fit_with_too_many_samples_is_refused_up_front(limited):
    # fit --samples 6000 ended in a raw MemoryError; 6000 samples need about 8.6 GiB.
    assert_case_refused(limited, "fit-6000", "predictions of 6000 samples needs about")


# ------------------------------------------------------------------- tampered models
@pytest.fixture(scope="module")
def model_file(mpg, tmp_path_factory):
    return mpg.save(tmp_path_factory.mktemp("model") / "model.npz")


@pytest.mark.parametrize("case", list(TAMPERED))
def test_tampered_model_is_refused_with_one_line(limited, case):
    # Item 8: tracebacks (exit 1), or 25 s and 3.4 GB (substeps=5000), or a 7.45 GiB allocation
    # (n_basis=1e9); and a model with n_out = 6000 (item 7) ended in a MemoryError.
    assert_case_refused(limited, case, TAMPERED[case][1])


def test_every_member_a_model_saves_is_read_back(tmp_path, robot, mpg):
    # read_npz reads only the members asked for: a field MPG.save writes but MPG.load does not ask
    # for would be lost silently (the locked joints were, after a merge).
    import dataclasses

    from lfdpso_pin import make_demonstrations
    from lfdpso_pin.generalization import _MODEL_KEYS

    demos = dataclasses.replace(make_demonstrations(robot), locked_joints={"joint3": 0.1})
    model = MPG().fit(demos.queries, demos)
    with np.load(model.save(tmp_path / "m.npz"), allow_pickle=False) as z:
        assert set(z.files) <= set(_MODEL_KEYS), set(z.files) - set(_MODEL_KEYS)
    assert MPG.load(tmp_path / "m.npz").locked_joints_ == {"joint3": 0.1}
    # A pose model's own members: its query kind and the orientation its queries are relative to.
    pose = MPG(query_kind="pose").fit(None, demos)
    with np.load(pose.save(tmp_path / "p.npz"), allow_pickle=False) as z:
        assert set(z.files) <= set(_MODEL_KEYS), set(z.files) - set(_MODEL_KEYS)
    loaded = MPG.load(tmp_path / "p.npz")
    assert loaded.query_kind == "pose"
    assert np.array_equal(loaded.orientation_reference_, pose.orientation_reference_)


def test_every_member_a_plan_saves_is_read_back(plan_file):
    from lfdpso_pin.plans import _PLAN_KEYS

    with np.load(plan_file, allow_pickle=False) as z:
        assert set(z.files) <= set(_PLAN_KEYS), set(z.files) - set(_PLAN_KEYS)


def test_untampered_model_loads_and_predicts_identically(model_file, mpg):
    assert np.array_equal(MPG.load(model_file).predict(QUERY)[1], mpg.predict(QUERY)[1])


# ----------------------------------------------------------------------- scene JSON
def _scene(tmp_path, content) -> Path:
    path = tmp_path / "scene.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


@pytest.mark.parametrize(
    "content, match",
    [
        ("[" * 100_000 + "]" * 100_000, "nested deeper than"),
        ('{"obstacles": [{"type": "sphere", "center": [%s, 0, 0], "radius": 0.1}]}' % ("1" * 400), "NaN or inf"),
        ('{"obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": %s}]}' % ("1" * 400), "finite"),
        ({"obstacles": [{"type": "sphere", "center": [1e160, 0, 0], "radius": 0.1}]}, "beyond +-1e+06 m"),
        (
            {"obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": "0.04"}]},
            'radius must be a number, got "0.04"',
        ),
        ({"obstacles": [{"type": "sphere", "center": [True, 0, 0], "radius": 0.1}]}, "center must be a number"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": 0.1, "name": 5}]}, "name must be a string"),
        ({"obstacles": [{"type": "box", "center": [0, 0, 0], "half_extents": [1, 1, 1e300]}]}, "beyond +-1e+06 m"),
        ({"obstacles": [{"type": "capsule", "center": [0, 0, 0], "length": "x", "radius": 0.1}]}, "length must be"),
        ({"obstacles": [{"type": "capsule", "center": [0, 0, 0], "a": [0, 0, 1], "radius": 0.1}]}, "not a, center"),
        ({"obstacles": [{"type": "capsule", "length": 1, "radius": 0.1}]}, "missing field center"),
        ({"obstacles": [{"type": "capsule", "a": [0, 0, 0], "radius": 0.1}]}, "missing field b"),
        ({"obstacles": [{"type": "capsule", "a": [0, 0, 0], "b": [0, 0, 1]}]}, "missing field radius"),
        ({"obstacles": [{"type": "capsule", "a": [0, 0, 0], "b": [0, 0, 1], "rpy": [0, 0, 1], "radius": 1}]}, "rpy"),
    ],
    ids=[
        "deep",
        "400-digit-centre",
        "400-digit-radius",
        "centre-1e160",
        "radius-string",
        "centre-bool",
        "name-number",
        "box-1e300",
        "capsule-length-text",
        "capsule-mixed",
        "capsule-no-centre",
        "capsule-no-b",
        "capsule-no-radius",
        "capsule-ends-rpy",
    ],
)
def test_scene_json_errors_are_one_line_and_name_the_field(tmp_path, content, match):
    with pytest.raises(LfdPsoError, match=None) as exc:
        load_scene(_scene(tmp_path, content))
    assert match in one_line(exc), str(exc.value)


def test_scene_convex_must_be_a_json_boolean(tmp_path):
    # "convex": "false" meant True (bool("false")): the shelf became its convex hull.
    stl = _box_stl(tmp_path / "box.stl", 0.1)
    entry = {"type": "mesh", "path": str(stl), "convex": "false"}
    with pytest.raises(LfdPsoError, match='convex must be true or false, got "false"') as exc:
        load_scene(_scene(tmp_path, {"obstacles": [entry]}))
    one_line(exc)
    entry["convex"] = False
    assert load_scene(_scene(tmp_path, {"obstacles": [entry]}))[0].convex is False
    with pytest.raises(LfdPsoError, match="convex must be true or false"):
        Mesh(stl, convex="false")


def test_far_but_bounded_sphere_distance_is_exact(robot):
    # The other side of the bound: a sphere 1e5 m away is planned against, at its true distance.
    from lfdpso_pin.collision import CollisionScene

    scene = CollisionScene(robot, [Sphere([1e5, 0, 0], 1.0)])
    d = scene.distances(np.array([robot.q_ref]))
    assert np.all(np.isfinite(d)) and abs(d.min() - 1e5) < 2.0


def test_capsule_text_length_is_refused_in_the_api():
    with pytest.raises(LfdPsoError, match="length must be a number"):
        Capsule.from_axis([0, 0, 0], 0.1, "0.2")


# ----------------------------------------------------------------------------- STL
def _box_stl(path: Path, half: float, bad=None) -> Path:
    """An ASCII STL of a closed cube; ``bad`` replaces one vertex coordinate (e.g. "nan")."""
    c = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T * half
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    lines = ["solid box"]
    for k, f in enumerate(faces):
        lines += ["facet normal 0 0 0", "outer loop"]
        for i, v in enumerate(f):
            xyz = [f"{x:.9g}" for x in c[v]]
            if bad is not None and k == 0 and i == 0:
                xyz[1] = bad
            lines.append("vertex " + " ".join(xyz))
        lines += ["endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid box"]) + "\n")
    return path


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_stl_with_non_finite_vertices_is_refused(tmp_path, capfd, bad):
    path = _box_stl(tmp_path / "bad.stl", 0.1, bad)
    with pytest.raises(LfdPsoError, match="NaN or infinite vertex") as exc:
        Mesh(path)
    one_line(exc)
    assert capfd.readouterr().err == ""  # Coal's Eigen warnings are not printed


def test_stl_scaled_beyond_the_bound_is_refused_silently(tmp_path, capfd):
    # scale 1e300 printed 24 lines of Eigen warnings from Coal before anything else.
    path = _box_stl(tmp_path / "box.stl", 0.1)
    with pytest.raises(LfdPsoError, match="check the scale") as exc:
        Mesh(path, scale=1e300)
    one_line(exc)
    assert capfd.readouterr().err == ""
    mesh = Mesh(path, scale=2.0)
    assert np.allclose(np.ptp(mesh.triangles()[0], axis=0), 0.4)


# ---------------------------------------------------------------------- closed meshes
def _torus(n_major: int, n_minor: int, R: float = 0.08, r: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """A closed, non-convex torus (axis z): vertices on an n_major x n_minor grid, two triangles per cell."""
    u = 2 * np.pi * np.arange(n_major) / n_major
    v = 2 * np.pi * np.arange(n_minor) / n_minor
    uu, vv = np.meshgrid(u, v, indexing="ij")
    V = np.stack([(R + r * np.cos(vv)) * np.cos(uu), (R + r * np.cos(vv)) * np.sin(uu), r * np.sin(vv)], -1)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    a, b = i * n_minor + j, ((i + 1) % n_major) * n_minor + j
    c, d = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor, i * n_minor + (j + 1) % n_minor
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V.reshape(-1, 3), F


def _write_stl(path: Path, V, F) -> Path:
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[F]
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(F)) + rec.tobytes())
    return path


def _winding_number(V, F, P) -> np.ndarray:
    """Generalized winding number (solid angles, van Oosterom-Strackee): 1 inside, 0 outside.

    Independent of the ray-parity test it checks: no ray, no grid."""
    out = []
    for chunk in np.array_split(P, max(1, len(P) // 100)):
        a, b, c = (V[F[:, k]][None] - chunk[:, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        num = np.einsum("ktj,ktj->kt", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ktj,ktj->kt", a, b) * lc
        den += np.einsum("ktj,ktj->kt", b, c) * la + np.einsum("ktj,ktj->kt", c, a) * lb
        out.append(2 * np.arctan2(num, den).sum(axis=1) / (4 * np.pi))
    return np.concatenate(out)


@pytest.mark.parametrize("n_major, n_minor", [(12, 6), (96, 32)])
def test_closed_mesh_inside_test_matches_the_winding_number(tmp_path, n_major, n_minor):
    # Closed meshes: the inside test, accelerated by a grid over the ray's plane, must give the
    # brute-force answer; the winding number is the independent reference. A torus: its hole is
    # outside, although every ray through it crosses the surface.
    V, F = _torus(n_major, n_minor)
    V = V.astype(np.float32).astype(float)  # as the STL stores it
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    centre = np.array([0.4, -0.1, 0.3])
    mesh = Mesh(_write_stl(tmp_path / "torus.stl", V, F), center=centre, rotation=R)
    assert mesh.closed
    rng = np.random.default_rng(n_major)
    local = rng.uniform([-0.12, -0.12, -0.04], [0.12, 0.12, 0.04], (2000, 3))
    w = _winding_number(V, F, local)
    sure = np.abs(w - np.round(w)) < 1e-6  # points not on the surface (all of them, in practice)
    assert sure.mean() > 0.99
    inside = mesh.contains(centre + local @ R.T)
    assert np.array_equal(inside[sure], np.round(w[sure]) == 1)
    assert 0.1 < inside.mean() < 0.6
    assert not mesh.contains(centre[None])[0]  # the hole


def test_closed_box_inside_test_on_axis_aligned_points(tmp_path):
    # A box mesh on an axis-aligned grid of points: rays that graze edges would count twice.
    mesh = Mesh(_box_stl(tmp_path / "box.stl", 0.1), center=[0.5, 0.0, 0.2])
    g = np.linspace(-0.15, 0.15, 13)
    P = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    expected = np.all(np.abs(P) < 0.1 - 1e-9, axis=1)
    on_face = np.any(np.isclose(np.abs(P), 0.1), axis=1)
    got = mesh.contains(P + [0.5, 0.0, 0.2])
    assert np.array_equal(got[~on_face], expected[~on_face])


# ------------------------------------------------------------------ demonstration files
@pytest.fixture(scope="module")
def demo_rows(robot):
    names = dof_names(robot)
    t = np.linspace(0.0, 1.0, 30)
    q = np.outer(np.sin(np.pi * t / 2), np.full(len(names), 0.3)) + np.asarray(robot.q_ref)
    return names, t, q


def _write_csv(path: Path, names, t, q) -> Path:
    rows = np.column_stack([t, q])
    np.savetxt(path, rows, delimiter=",", header=",".join(["t", *names]), comments="", fmt="%.17g")
    return path


def test_npz_demonstration_with_duplicate_joint_names_is_refused(tmp_path, robot, demo_rows):
    names, t, q = demo_rows
    path = tmp_path / "d.npz"
    np.savez(path, t=t, q=np.column_stack([q, q[:, :1]]), joint_names=np.array([*names, names[0]]))
    with pytest.raises(LfdPsoError, match="appears twice in joint_names") as exc:
        load_demonstrations(path, robot)
    one_line(exc)


def test_npz_demonstration_with_complex_q_is_refused(tmp_path, robot, demo_rows):
    names, t, q = demo_rows
    path = tmp_path / "d.npz"
    np.savez(path, t=t, q=q + 1e-3j, joint_names=np.array(names))
    with pytest.raises(LfdPsoError, match="must be real numbers") as exc:
        load_demonstrations(path, robot)
    one_line(exc)


@pytest.mark.parametrize("duration", [1e-308, 1e-6, 1e9])
def test_demonstration_durations_are_bounded(tmp_path, robot, demo_rows, duration):
    names, t, q = demo_rows
    path = _write_csv(tmp_path / "d.csv", names, t * duration, q)
    with pytest.raises(LfdPsoError, match="a demonstration lasts 0.001 to 100000 s") as exc:
        load_demonstrations(path, robot)
    one_line(exc)
    with pytest.raises(LfdPsoError, match="lasts"):
        from lfdpso_pin import Demonstrations

        Demonstrations(np.zeros((1, 3)), [t * duration], [q])


def test_csv_reader_memory_is_a_small_multiple_of_the_file(tmp_path, robot):
    # A 1e6-row CSV peaked at 16x the file size (lists of Python floats); 2e5 rows show the ratio.
    names = dof_names(robot)
    n = 200_000
    t = np.linspace(0.0, 2.0, n)
    q = np.asarray(robot.q_ref) + 0.1 * np.sin(np.outer(t, np.arange(1, len(names) + 1)))
    path = _write_csv(tmp_path / "long.csv", names, t, q)
    size = path.stat().st_size
    tracemalloc.start()
    try:
        demos = load_demonstrations(path, robot)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.allclose(demos.q[0], q, rtol=0, atol=1e-15) and np.array_equal(demos.t[0], t - t[0])
    assert peak < 3 * size, peak / size


def test_csv_errors_still_name_the_line_and_column(tmp_path, robot, demo_rows):
    names, t, q = demo_rows
    path = _write_csv(tmp_path / "d.csv", names, t, q)
    lines = path.read_text().splitlines()
    lines.insert(3, "# a comment")
    cells = lines[6].split(",")
    cells[2] = "oops"
    lines[6] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LfdPsoError, match=rf"line 7, column {names[1]!r}: 'oops' is not a number"):
        load_demonstrations(path, robot)
    lines[6] = ",".join(cells[:2])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LfdPsoError, match="line 7: 2 values, but the header has"):
        load_demonstrations(path, robot)


def test_csv_non_increasing_time_names_the_file_line(tmp_path, robot, demo_rows):
    names, t, q = demo_rows
    t = t.copy()
    t[5] = t[4]
    path = _write_csv(tmp_path / "d.csv", names, t, q)
    text = path.read_text().splitlines()
    path.write_text("\n".join([text[0], "", "# recorded today", *text[1:]]) + "\n")
    with pytest.raises(LfdPsoError, match="line 9: t = "):  # header, blank, comment, then rows 0, 1, ...
        load_demonstrations(path, robot)


# -------------------------------------------------------------------------- file modes
def test_paper_results_are_written_with_plain_file_modes(tmp_path):
    # table.md and summary.json were 0600: the demo's own mkstemp writer leaked its mode.
    from lfdpso_pin.paper import save_results

    umask = os.umask(0o022)
    os.umask(umask)
    table, summary = save_results(tmp_path, "| a |\n", {"x": 1})
    for p in (table, summary):
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask
    os.chmod(table, 0o640)
    save_results(tmp_path, "| b |\n", {"x": 2})
    assert table.stat().st_mode & 0o777 == 0o640 and table.read_text() == "| b |\n"
    assert json.loads(summary.read_text()) == {"x": 2}


@pytest.mark.parametrize("folder", ["demos", "benchmarks"])
def test_scripts_write_files_through_the_library(folder):
    # A script's own mkstemp + os.replace gives 0600 files; the library's writers do not.
    for path in sorted((ROOT / folder).glob("*.py")):
        text = path.read_text()
        assert "mkstemp" not in text and "os.replace" not in text, path.name


def test_closed_mesh_inside_test_meets_few_triangles_per_point(tmp_path, monkeypatch):
    # Closed meshes (#23): the brute-force inside test met every triangle for every point (339 s per plan at
    # 179k triangles). The grid over the ray's plane must hand each point a small share of them; counted
    # point-triangle pairs, not time.
    from lfdpso_pin.world import inside as _inside

    V, F = _torus(192, 64)  # 24576 triangles
    mesh = Mesh(_write_stl(tmp_path / "torus.stl", V.astype(np.float32).astype(float), F))
    pairs = []
    real = _inside.RayParity._crossings

    def counted(self, P, start, count):
        pairs.append(int(np.sum(count)))
        return real(self, P, start, count)

    monkeypatch.setattr(_inside.RayParity, "_crossings", counted)
    P = np.random.default_rng(0).uniform([-0.12, -0.12, -0.04], [0.12, 0.12, 0.04], (2000, 3))
    inside = mesh.contains(P)
    assert 0.1 < inside.mean() < 0.6
    assert sum(pairs) <= 0.01 * len(F) * len(P), f"{sum(pairs) / len(P):.0f} of {len(F)} triangles per point"
