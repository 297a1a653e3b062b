"""Batch planning on Dask: determinism against the serial plan, failure isolation, resume, clusters.

Clusters are small (2 single-threaded workers) and problems tiny (few particles and iterations):
what is checked is bit-for-bit equality and bookkeeping, not plan quality.
"""

import inspect
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from lfdpso_pin.app.settings import Builds, PlanSettings, plan_from_settings
from lfdpso_pin.batch import RESULTS_FILE, plan_batch, read_problems, run_batch
from lfdpso_pin.cli import build_parser, main
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.planner import LfdPsoPlanner, Plan

distributed = pytest.importorskip("distributed")

CLI = [sys.executable, "-m", "lfdpso_pin"]
ARRAYS = ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "spheres", "query")  # obstacles: compared as objects
OBST = [[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]]
SMALL = {"particles": 10, "iterations": 5}
# Goals inside the paper arm's demonstration box; the third is outside the workspace.
GOOD = [
    {"id": "j0", "query": [0.12, -0.04, 0.04], "space": "joint", "seed": 3},
    {"id": "j1", "query": [0.14, 0.0, 0.0], "space": "joint", "seed": 4, "polish": False},
    {"id": "c0", "query": [0.13, -0.02, 0.02], "seed": 5},
    {"id": "c1", "query": [0.15, 0.02, -0.02], "seed": 6, "penalty": "binary"},
]
UNREACHABLE = {"id": "far", "query": [0.5, 0.5, 0.5]}
# The goal itself inside an obstacle: refused as infeasible on the worker.
INFEASIBLE = {"id": "inside", "query": [0.12, -0.04, 0.04], "obstacles": [[0.12, -0.04, 0.04, 0.01]]}


def problem(d):
    return {"obstacles": OBST, **SMALL, **d}


_BUILDS = Builds(keep=8)


def serial(d, builds=_BUILDS):
    """The plan of a problem planned here, in this process (reusing robots and models: see
    test_builds_are_reused_per_robot_and_model)."""
    return plan_from_settings(PlanSettings.from_dict(problem(d), ignore=("id",)), builds=builds)


def assert_same_plan(a, b):
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), k
    assert a.obstacles == b.obstacles
    assert a.collision_free == b.collision_free
    assert a.report.settings == b.report.settings


def write_jsonl(path, rows):
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))
    return path


def records(out):
    return [json.loads(line) for line in (out / RESULTS_FILE).read_text().splitlines()]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc):
    """Stop a process started by a test, and its children, by their PIDs."""
    try:
        procs = [*psutil.Process(proc.pid).children(recursive=True), psutil.Process(proc.pid)]
    except psutil.NoSuchProcess:
        return
    for p in procs:
        try:
            p.terminate()
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(procs, timeout=20)
    for p in alive:
        p.kill()
    proc.wait(timeout=20)


# ---------------------------------------------------------------------- settings, no cluster
def test_plan_command_and_settings_share_defaults():
    args = build_parser().parse_args(["plan", "--query", "0.12", "-0.04", "0.04", "--obstacle", *map(str, OBST[0])])
    assert PlanSettings.from_args(args) == PlanSettings(query=(0.12, -0.04, 0.04), obstacles=(tuple(OBST[0]),))
    # and the JSONL form of the same request
    jsonl = PlanSettings.from_dict({"query": [0.12, -0.04, 0.04], "obstacles": [OBST[0]]})
    assert jsonl == PlanSettings.from_args(args)
    # the default planner is LfdPsoPlanner's
    signature = inspect.signature(LfdPsoPlanner).parameters
    planner = jsonl.group("planner")
    assert planner and all(v == signature[k].default for k, v in planner.items())
    # and what a plan report records reads back as the same settings
    full = PlanSettings.from_dict(problem({**GOOD[1], "method": "rtg"}), ignore=("id",))
    assert PlanSettings.from_dict(json.loads(json.dumps(full.to_dict()))) == full


@pytest.mark.parametrize(
    "line, message",
    [
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "particle": 5}',
            "unknown key 'particle'",
        ),
        ('{"id": "a", "query": [0.1, 0], "obstacles": [[0.2, 0, 0, 0.01]]}', "query must have shape (3)"),
        ('{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, -0.01]]}', "radius must be > 0"),
        ('{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0]]}', "obstacles must have shape (any, 4)"),
        ('{"id": "a", "query": [0.1, 0, 0], "obstacles": []}', "at least one obstacle"),
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "particles": 2.5}',
            "particles must be an integer",
        ),
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "seed": true}',
            "seed must be an integer",
        ),
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "r_safe": "1mm"}',
            "r_safe must be a number",
        ),
        ('{"id": "a", "query": [NaN, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]]}', "NaN"),
        # A bad tolerance, refused as one (it made the goal "unreachable" before, #34.6).
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "position_tol": -1}',
            "position_tol must",
        ),
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "position_tol": NaN}',
            "position_tol must",
        ),
        (
            '{"id": "a", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]], "orientation_tol": 0}',
            "orientation_tol",
        ),
        ('{"id": "a", "obstacles": [[0.2, 0, 0, 0.01]]}', "give exactly one goal"),
        ('{"id": "a/b", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]]}', "id must be"),
        ('{"id": "..", "query": [0.1, 0, 0], "obstacles": [[0.2, 0, 0, 0.01]]}', "id must be"),
        ("[1, 2, 3]", "must be a JSON object"),
        ('{"id": "a", "query": [0.1, 0, 0]', "not valid JSON"),
    ],
)
def test_a_malformed_line_is_an_error_entry_naming_the_problem(tmp_path, line, message):
    good = '{"id": "ok", "query": [0.12, -0.04, 0.04], "obstacles": [[0.15, -0.01, -0.05, 0.04]]}'
    entries = read_problems(write_jsonl(tmp_path / "p.jsonl", [good, "", line]))
    assert [e.line for e in entries] == [1, 3]
    assert entries[0].error is None and entries[0].settings.query == (0.12, -0.04, 0.04)
    assert entries[1].settings is None and message in entries[1].error and "\n" not in entries[1].error


def test_duplicate_ids_and_default_ids(tmp_path):
    rows = [
        problem({"id": "a", "query": [0.12, -0.04, 0.04]}),
        problem({"query": [0.12, -0.04, 0.04]}),
        problem({"id": "a", "query": [0.13, -0.04, 0.04]}),
    ]
    e = read_problems(write_jsonl(tmp_path / "p.jsonl", rows))
    assert [x.id for x in e] == ["a", "line-2", "a"]
    assert e[0].error is None and e[1].error is None and "duplicate id 'a' (first on line 1)" in e[2].error


@pytest.mark.parametrize("text", [None, "", "\n\n"])
def test_unreadable_or_empty_problems_file(tmp_path, text):
    path = tmp_path / "p.jsonl"
    if text is not None:
        path.write_text(text)
    with pytest.raises(LfdPsoError, match="no such problems file" if text is None else "holds no problems"):
        read_problems(path)


def test_a_byte_order_mark_is_not_part_of_line_1(tmp_path):
    path = tmp_path / "p.jsonl"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(problem(GOOD[0])).encode() + b"\n")
    (entry,) = read_problems(path)
    assert entry.error is None and entry.id == "j0"


def test_a_bad_output_slot_is_refused_before_any_planning(tmp_path):
    src = write_jsonl(tmp_path / "p.jsonl", [problem(d) for d in GOOD[:3]])
    out = tmp_path / "out"
    (out / "c0.npz").mkdir(parents=True)  # a folder where a plan goes
    with pytest.raises(LfdPsoError) as info:
        run_batch(src, out, workers=1)
    assert sorted(p.name for p in out.iterdir()) == ["c0.npz"]  # nothing planned, nothing written
    assert re.search(r"cannot write the plan .*c0\.npz: it exists and is not a file", str(info.value))


def test_plan_batch_refuses_bad_input_before_any_work():
    with pytest.raises(LfdPsoError, match=r"problem 1 \(x\): unknown key 'speed'"):
        plan_batch([problem(GOOD[0]), {"id": "x", "speed": 2}], workers=1)
    with pytest.raises(LfdPsoError, match="duplicate id 'j0'"):
        plan_batch([problem(GOOD[0]), problem(GOOD[0])], workers=1)
    with pytest.raises(LfdPsoError, match="one of client, workers and scheduler"):
        plan_batch([problem(GOOD[0])], workers=1, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(LfdPsoError, match="workers must be > 0"):
        plan_batch([problem(GOOD[0])], workers=0)
    with pytest.raises(LfdPsoError, match="cannot read model file"):
        plan_batch([problem({**GOOD[0], "model": "/nonexistent/model.npz"})], workers=1)


def test_builds_are_reused_per_robot_and_model():
    builds = Builds(keep=8)
    a = serial(GOOD[0], builds=builds)
    b = serial(GOOD[2], builds=builds)
    assert builds.counts == {"robot": 1, "model": 1}
    serial({**GOOD[0], "method": "rtg"}, builds=builds)
    assert builds.counts == {"robot": 1, "model": 2}
    # Reused builds give the very plans of fresh ones.
    assert_same_plan(a, serial(GOOD[0], builds=Builds()))
    assert_same_plan(b, serial(GOOD[2], builds=Builds()))


def test_the_library_imports_without_distributed():
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "import lfdpso_pin, lfdpso_pin.batch, lfdpso_pin.cli\n"
        "try:\n    lfdpso_pin.batch.plan_batch([{'query': [0.12, 0, 0], 'obstacles': [[0.2, 0, 0, 0.01]]}])\n"
        "except lfdpso_pin.LfdPsoError as e:\n    print(e)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "pip install 'lfdpso_pin[dask]'" in r.stdout


# ---------------------------------------------------------------------- a LocalCluster of 2 workers
@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as c,
    ):
        addresses = [cluster.scheduler_address, *c.scheduler_info()["workers"]]
        assert all(a.startswith("tcp://127.0.0.1:") for a in addresses)
        yield c


def test_local_cluster_plans_match_serial_plans_bit_for_bit(client):
    problems = [problem(d) for d in GOOD * 2]
    for k, p in enumerate(problems):
        p["id"] = f"{p['id']}-{k}"
    results = list(plan_batch(problems, client=client))
    assert sorted(r.id for r in results) == sorted(p["id"] for p in problems)
    assert all(r.ok for r in results), [r.error for r in results]
    by_id = {r.id: r for r in results}
    for p in problems:
        assert_same_plan(by_id[p["id"]].plan, serial(p))
    # One robot and one model, built at most once on each worker, however many problems it ran.
    per_worker = {}
    for r in results:
        per_worker.setdefault(r.worker, []).append(r)
    assert 1 <= len(per_worker) <= 2
    for rs in per_worker.values():
        assert sum("model" in r.built for r in rs) <= 1 and sum("robot" in r.built for r in rs) <= 1


def test_failures_are_isolated(client, tmp_path):
    bad_scene = tmp_path / "bad.json"
    bad_scene.write_text("{}")
    problems = [
        problem(GOOD[0]),
        problem(UNREACHABLE),
        problem(INFEASIBLE),
        problem(GOOD[2]),
        problem({"id": "scene", "query": [0.12, -0.04, 0.04], "scene": str(bad_scene)}),
    ]
    # A bad scene file is refused on the client, before any work.
    with pytest.raises(LfdPsoError, match="a scene is"):
        plan_batch(problems, client=client)
    results = {r.id: r for r in plan_batch(problems[:4], client=client)}
    assert results["j0"].ok and results["c0"].ok
    assert results["far"].status == "error" and "unreachable" in results["far"].error
    assert results["inside"].status == "error" and "infeasible" in results["inside"].error
    assert results["far"].plan is None and results["far"].worker.startswith("tcp://127.0.0.1:")


@pytest.mark.filterwarnings("ignore::lfdpso_pin.ExtrapolationWarning")  # the goal lies outside the grid
def test_a_configuration_goal_without_a_space_is_planned_in_joint_space(client, tmp_path):
    """It was refused ("a configuration goal needs space='joint'"); joint space is the only one that plans to it,
    and the summary says it was chosen (#34.3). A position goal keeps the paper's Cartesian default."""
    rows = [
        problem({"id": "cfg", "goal_config": [2.0, -1.2e-05, 1.2], "start": [2.75, -0.4, 0.75]}),
        problem({"id": "pos", "query": [0.12, -0.04, 0.04], "seed": 5}),
    ]
    s = run_batch(write_jsonl(tmp_path / "p.jsonl", rows), tmp_path / "out", client=client)
    assert (s.n_ok, s.n_error) == (2, 0), s.errors
    assert s.notes == [
        "1 problem with a pose or configuration goal and no space planned in joint space (Cartesian space plans "
        "to end-effector positions only): cfg"
    ]
    for pid, space in (("cfg", "joint"), ("pos", "cartesian")):
        plan = Plan.load(tmp_path / "out" / f"{pid}.npz")
        assert plan.report.planner.space == space and plan.report.settings["space"] == space
    assert_same_plan(Plan.load(tmp_path / "out" / "cfg.npz"), serial({**rows[0], "space": "joint"}))


def test_a_model_file_is_shipped_to_the_workers(client, tmp_path, mpg):
    path = mpg.save(tmp_path / "model.npz")
    problems = [problem({**d, "model": str(path)}) for d in GOOD[:3]]
    results = {r.id: r for r in plan_batch(problems, client=client)}
    for p in problems:
        assert results[p["id"]].ok, results[p["id"]].error
        assert_same_plan(results[p["id"]].plan, serial(p))
        assert results[p["id"]].plan.report.inputs_sha256["model"]
    # A damaged model file fails its problems only, with the file named (not the worker's temp file).
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip archive")
    res = {r.id: r for r in plan_batch([problem({**GOOD[0], "model": str(bad)}), problem(GOOD[2])], client=client)}
    assert res["c0"].ok and res["j0"].status == "error" and str(bad) in res["j0"].error


def test_scene_files_are_read_on_the_client(client, tmp_path):
    from lfdpso_pin.collision import Box
    from lfdpso_pin.scene import save_scene

    scene = save_scene([Box(center=(0.15, -0.01, -0.05), half_extents=(0.02, 0.02, 0.02))], tmp_path / "s.json")
    d = {
        "id": "box",
        "query": [0.12, -0.04, 0.04],
        "space": "joint",
        "seed": 2,
        "obstacles": [OBST[1]],
        "scene": str(scene),
    }
    (r,) = plan_batch([problem(d)], client=client)
    assert r.ok, r.error
    assert_same_plan(r.plan, serial(d))
    assert [o["type"] for o in r.plan.report.obstacles] == ["Sphere", "Box"]


def test_run_batch_resumes_and_replans_what_changed(client, tmp_path):
    rows = [problem(d) for d in GOOD] + ["{oops", problem(UNREACHABLE)]
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_error, s.n_skipped) == (4, 2, 0)
    first = {r["id"]: r for r in records(out) if r["status"] == "ok"}
    assert set(first) == {"j0", "j1", "c0", "c1"}
    assert {r["line"] for r in records(out)} == set(range(1, 7))
    for d in GOOD:
        assert_same_plan(Plan.load(out / f"{d['id']}.npz"), serial(d))

    # A deleted plan, a damaged plan and a changed problem are planned again; the rest are kept.
    (out / "j1.npz").unlink()
    (out / "c0.npz").write_bytes(b"\0" * 10)
    rows[3] = problem({**GOOD[3], "seed": 7})
    write_jsonl(src, rows)
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_error, s.n_skipped) == (3, 2, 1)
    recs = records(out)
    assert sorted(r["line"] for r in recs) == list(range(1, 7))  # one line per problem
    now = {r["id"]: r for r in recs if r["status"] == "ok"}
    assert now["j0"] == first["j0"]  # kept as it was
    assert now["c1"]["wall_time_s"] != first["c1"]["wall_time_s"]
    assert_same_plan(Plan.load(out / "c1.npz"), serial(rows[3]))
    assert_same_plan(Plan.load(out / "c0.npz"), serial(GOOD[2]))

    # Nothing left: nothing runs, the kept lines survive.
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_error, s.n_skipped) == (0, 2, 4) and len(records(out)) == 6


def write_box_stl(path, center, half):
    """An ASCII STL of an axis-aligned box (12 triangles, outward normals)."""
    c, h = np.asarray(center, dtype=float), np.asarray(half, dtype=float)
    V = c + h * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    F = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4)]
    F += [(1, 5, 7), (1, 7, 3)]
    lines = ["solid box"]
    for tri in F:
        a, b, c_ = V[list(tri)]
        n = np.cross(b - a, c_ - a)
        lines += [
            f"facet normal {n[0]} {n[1]} {n[2]}",
            "outer loop",
            *(f"vertex {p[0]} {p[1]} {p[2]}" for p in (a, b, c_)),
        ]
        lines += ["endloop", "endfacet"]
    path.write_text("\n".join([*lines, "endsolid box", ""]))
    return path


def test_resume_replans_when_a_file_that_a_scene_or_a_urdf_names_changed(client, tmp_path):
    """Resume compares every file a plan depends on: a scene's mesh, a URDF and the mesh the URDF names."""
    from lfdpso_pin.robot import PAPER_ARM_URDF

    # A scene file naming a mesh (a box away from the arm), and a URDF whose base column is a mesh.
    mesh = write_box_stl(tmp_path / "block.stl", (0.3, 0.3, 0.3), (0.02, 0.02, 0.02))
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"obstacles": [{"type": "mesh", "path": "block.stl"}]}))
    base = write_box_stl(tmp_path / "base.stl", (0.0, 0.0085, 0.0), (0.003, 0.0085, 0.003))
    cylinder = '<geometry><cylinder radius="0.003" length="0.017"/></geometry>'
    urdf_text = PAPER_ARM_URDF.read_text()
    assert urdf_text.count(cylinder) == 2  # link1's visual and collision shapes
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(urdf_text.replace(cylinder, '<geometry><mesh filename="base.stl"/></geometry>'))
    rows = [
        problem({"id": "scene", "query": [0.12, -0.04, 0.04], "space": "joint", "scene": str(scene)}),
        problem(
            {
                "id": "urdf",
                "query": [0.13, -0.02, 0.02],
                "robot": str(urdf),
                "ee_frame": "end_effector",
                "grid_half_width": 0.015,
            }
        ),
    ]
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_error, s.n_skipped) == (2, 0, 0), s.errors
    files = Plan.load(out / "urdf.npz").report.inputs_sha256["files"]
    assert set(files) == {str(urdf.resolve()), str(base.resolve())}
    assert set(Plan.load(out / "scene.npz").report.inputs_sha256["files"]) == {str(mesh.resolve())}
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_skipped) == (0, 2)

    write_box_stl(mesh, (0.3, 0.3, 0.3), (0.03, 0.03, 0.03))  # the scene's mesh grew
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_skipped) == (1, 1) and records(out)[-1]["id"] == "scene"
    write_box_stl(base, (0.0, 0.0085, 0.0), (0.004, 0.0085, 0.004))  # the URDF's mesh grew
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_skipped) == (1, 1) and records(out)[-1]["id"] == "urdf"
    plan = Plan.load(out / "urdf.npz")
    assert plan.report.inputs_sha256["files"][str(base.resolve())] != files[str(base.resolve())]
    urdf.write_text(urdf.read_text() + "<!-- edited -->\n")  # the URDF itself
    s = run_batch(src, out, client=client)
    assert (s.n_ok, s.n_skipped) == (1, 1) and records(out)[-1]["id"] == "urdf"


@pytest.mark.parametrize(
    "report",
    ["[]", "null", '"a string"', "[" * 100_000 + "]" * 100_000, '{"settings": 1' + "0" * 5000 + "}"],
    ids=["list", "null", "string", "deep", "huge"],
)
def test_resume_replans_a_plan_file_it_cannot_read_with_one_line(client, tmp_path, capsys, report):
    src = write_jsonl(tmp_path / "p.jsonl", [problem(GOOD[0]), problem(GOOD[2])])
    out = tmp_path / "out"
    assert run_batch(src, out, client=client).n_ok == 2
    bad = out / "c0.npz"
    with np.load(bad, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(bad, **{**arrays, "report": np.array(report)})
    assert main(["batch", str(src), "--out", str(out), "--scheduler", client.scheduler.address, "--no-progress"]) == 0
    out_, err = capsys.readouterr()
    assert "1 ok, 0 failed, 1 already done" in out_
    lines = err.strip().splitlines()
    if report.startswith('{"settings": 1'):
        # A 5000-digit integer is read as a float (Plan.load's bounded JSON): the file loads, its
        # settings differ from the problem's, so it is planned again without a note.
        assert lines == [], err
        return
    assert len(lines) == 1 and f"{bad}: cannot read it" in lines[0] and "planning it again" in lines[0], err
    assert_same_plan(Plan.load(bad), serial(GOOD[2]))


def test_a_scene_shared_by_problems_is_read_and_shipped_once(client, tmp_path, monkeypatch):
    import lfdpso_pin.scene
    from lfdpso_pin.collision import Box
    from lfdpso_pin.scene import save_scene

    scene = save_scene([Box(center=(0.15, -0.01, -0.05), half_extents=(0.02, 0.02, 0.02))], tmp_path / "s.json")
    loads, scattered = [], []
    load_scene, scatter = lfdpso_pin.scene.load_scene, client.scatter
    monkeypatch.setattr(lfdpso_pin.scene, "load_scene", lambda *a, **k: loads.append(a) or load_scene(*a, **k))
    monkeypatch.setattr(client, "scatter", lambda data, **k: scattered.append(data) or scatter(data, **k))
    rows = [
        problem({"id": f"p{k}", "query": [0.12, -0.04, 0.04], "space": "joint", "seed": k, "scene": str(scene)})
        for k in range(6)
    ]
    results = list(plan_batch(rows, client=client))
    assert all(r.ok for r in results), [r.error for r in results]
    assert len(loads) == 1
    # The scene's obstacles once, its file's content once, the digests of the files it names once.
    assert len(scattered) <= 3, [type(d).__name__ for d in scattered]


def test_a_local_cluster_that_fails_to_start_is_one_line(tmp_path, capsys, monkeypatch):
    def killed(*args, **kwargs):  # what a worker killed during the start raises from deep in distributed
        raise RuntimeError("Nanny failed to start.\nTraceback (most recent call last):\n  ...")

    monkeypatch.setattr(distributed, "LocalCluster", killed)
    src = write_jsonl(tmp_path / "p.jsonl", [problem(GOOD[0])])
    assert main(["batch", str(src), "--out", str(tmp_path / "out"), "--workers", "2", "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "the local cluster of 2 workers did not start: RuntimeError: Nanny failed" in lines[0]


def test_a_local_cluster_says_nothing_when_port_8787_is_taken(tmp_path, recwarn):
    """The scheduler's HTTP server took port 8787 whatever the dashboard setting, and warned "Port 8787 is already
    in use" (a line on the CLI's stderr) when another cluster held it: it binds a free port on 127.0.0.1 now."""
    import contextlib

    with contextlib.ExitStack() as stack:
        holder = stack.enter_context(socket.socket())
        with contextlib.suppress(OSError):  # already taken by another cluster: the same situation
            holder.bind(("127.0.0.1", 8787))
            holder.listen()
        results = list(plan_batch([problem(GOOD[1])], workers=1))
    assert results[0].ok, results[0].error
    assert not [w for w in recwarn if "already in use" in str(w.message)], [str(w.message) for w in recwarn]


def test_unreachable_scheduler_is_a_one_line_error(monkeypatch):
    from lfdpso_pin.app import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1)
    with pytest.raises(LfdPsoError, match=f"cannot connect to the scheduler tcp://127.0.0.1:{(p := free_port())}"):
        next(plan_batch([problem(GOOD[0])], scheduler=f"tcp://127.0.0.1:{p}"))


def test_a_scheduler_that_cannot_be_reached_is_one_line_without_a_progress_bar(tmp_path, capsys, monkeypatch):
    """The bar was drawn before the connection: a bad --scheduler showed "batch: 0%|" lines before the error (#34.6)."""
    from lfdpso_pin.app import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1)
    src = write_jsonl(tmp_path / "p.jsonl", [problem(GOOD[0])])
    address = f"tcp://127.0.0.1:{free_port()}"
    assert main(["batch", str(src), "--out", str(tmp_path / "out"), "--scheduler", address]) == 2  # progress on
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"lfdpso-pin: error: cannot connect to the scheduler {address}"), (
        lines
    )


# A server on 127.0.0.1 that accepts connections and never says a word, or one that answers HTTP.
SILENT_SERVER = """
import socket
s = socket.socket()
s.bind(("127.0.0.1", 0))
s.listen(16)
print(s.getsockname()[1], flush=True)
held = []
while True:
    held.append(s.accept())
"""
HTTP_SERVER = """
import http.server
server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
print(server.server_address[1], flush=True)
server.serve_forever()
"""


@pytest.mark.parametrize("server", [SILENT_SERVER, HTTP_SERVER], ids=["silent", "http"])
def test_a_scheduler_address_that_is_no_dask_scheduler_is_one_line_in_bounded_time(tmp_path, server):
    proc = subprocess.Popen(
        [sys.executable, "-c", server], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=tmp_path
    )
    try:
        port = int(proc.stdout.readline())
        src = write_jsonl(tmp_path / "p.jsonl", [problem(GOOD[0])])
        cmd = [*CLI, "batch", str(src), "--out", str(tmp_path / "out"), "--scheduler", f"tcp://127.0.0.1:{port}"]
        cmd.append("--no-progress")
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)  # hung past 150 s before
    finally:
        stop(proc)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr[-3000:]
    assert f"cannot connect to the scheduler tcp://127.0.0.1:{port}" in lines[0]


# ---------------------------------------------------------------------- the command line
@pytest.mark.parametrize(
    "args, message",
    [
        (["batch", "{src}", "--out", "{out}"], "one of the arguments --workers --scheduler is required"),
        (["batch", "{src}", "--out", "{out}", "--workers", "1", "--scheduler", "tcp://127.0.0.1:1"], "not allowed"),
        (["batch", "{tmp}/missing.jsonl", "--out", "{out}", "--workers", "1"], "no such problems file"),
        (["batch", "{src}", "--out", "{src}", "--workers", "1"], "is a file, not a folder"),
        (["batch", "{src}", "--out", "{out}", "--workers", "0"], "workers must be > 0"),
    ],
)
def test_cli_batch_bad_arguments_exit_2(tmp_path, capsys, args, message):
    src = write_jsonl(tmp_path / "p.jsonl", [problem(GOOD[0])])
    args = [a.format(src=src, out=tmp_path / "out", tmp=tmp_path) for a in args]
    try:
        code = main(args)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------- Ctrl-C, then an existing cluster
def slow_problems(prefix, step, *, particles, iterations, n=6):
    """``n`` joint-space problems of ``particles`` x ``iterations`` (long enough to be caught running)."""
    return [
        problem(
            {
                "id": f"{prefix}{k}",
                "query": [0.12 + step * k, -0.04, 0.04],
                "space": "joint",
                "seed": k,
                "particles": particles,
                "iterations": iterations,
            }
        )
        for k in range(n)
    ]


@pytest.fixture
def existing_cluster():
    """`dask scheduler` and `dask worker --nworkers 2` on 127.0.0.1, started here and stopped by their PIDs."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    address,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        yield address
    finally:
        for p in reversed(procs):
            stop(p)


def test_cli_ctrl_c_then_resume_on_an_existing_cluster_matches_the_plan_command(
    tmp_path, existing_cluster, ctrl_c_reaches
):
    # Enough work that the batch is still running when it is interrupted (~0.3 s a problem).
    rows = slow_problems("p", 0.005, particles=50, iterations=100)
    rows.append(problem(UNREACHABLE))
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    cmd = [*CLI, "batch", str(src), "--out", str(out), "--no-progress"]

    # 1. A local cluster, interrupted by Ctrl-C: exit 130, the cluster is shut down, the finished plans kept.
    # Its own process group, so that the Ctrl-C below reaches the whole group, as from a terminal.
    proc = subprocess.Popen(
        [*cmd, "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **ctrl_c_reaches,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / RESULTS_FILE).is_file() and any(r["status"] == "ok" for r in records(out)):
                break
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children, "the local cluster's processes"
        os.killpg(proc.pid, signal.SIGINT)  # the group of the process started above
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            stop(proc)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err  # the workers leave Ctrl-C to the client
    _, alive = psutil.wait_procs(children, timeout=20)
    assert not alive, "the cluster is shut down on Ctrl-C"
    done = {r["id"] for r in records(out) if r["status"] == "ok"}
    assert 1 <= len(done) < 6

    # 2. The same batch on `dask scheduler` + `dask worker`: only the rest runs; exit 1 for the unreachable query.
    with distributed.Client(existing_cluster, timeout=60) as c:
        c.wait_for_workers(2, timeout=120)
        workers = set(c.scheduler_info()["workers"])
    assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers)
    r = subprocess.run(
        [*cmd, "--scheduler", existing_cluster], check=False, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 1, r.stderr
    assert f"{6 - len(done)} ok, 1 failed, {len(done)} already done" in r.stdout
    assert "line 7 (far)" in r.stderr and "unreachable" in r.stderr
    recs = records(out)
    assert sorted(x["line"] for x in recs) == list(range(1, 8))  # one line per problem
    assert sum(x["status"] == "ok" for x in recs) == 6
    resumed = [x for x in recs if x["worker"] in workers]
    assert len(resumed) == 7 - len(done)
    builds = [x["worker"] for x in resumed if "model" in x["built"]]
    assert 1 <= len(builds) == len(set(builds))  # at most one model build per worker
    # A plan of each run (both ran on fresh workers), against this process's.
    for d in (next(x for x in rows if x["id"] in done), next(x for x in rows[:6] if x["id"] not in done)):
        assert_same_plan(Plan.load(out / f"{d['id']}.npz"), serial(d))

    # 3. The plan command with the same settings gives the same plan, bit for bit.
    p = rows[4]
    plan_out = tmp_path / "plan.npz"
    r = subprocess.run(
        [
            *CLI,
            "plan",
            "--query",
            *map(str, p["query"]),
            "--obstacle",
            *map(str, OBST[0]),
            "--obstacle",
            *map(str, OBST[1]),
            "--space",
            "joint",
            "--seed",
            "4",
            "--particles",
            "50",
            "--iterations",
            "100",
            "--no-progress",
            "--out",
            str(plan_out),
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert_same_plan(Plan.load(out / "p4.npz"), Plan.load(plan_out))


# ---------------------------------------------------------------------- a worker killed mid-run
def _worker_processes(proc):
    """The local cluster's worker processes of a `batch --workers` run: spawned children, not the resource tracker."""
    out = []
    for p in psutil.Process(proc.pid).children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.NoSuchProcess:
            continue
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(p)
    return out


@pytest.mark.parametrize("allowed_failures", [None, 0], ids=["retried", "failed"])
def test_a_worker_killed_mid_run_is_reported(tmp_path, allowed_failures):
    # Long enough problems (a few seconds each here) that both workers hold one when the kill comes.
    rows = slow_problems("k", 0.004, particles=60, iterations=150)
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    env = dict(os.environ)
    if allowed_failures is not None:  # the scheduler fails a task at the first death of its worker
        env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = str(allowed_failures)
    proc = subprocess.Popen(
        [*CLI, "batch", str(src), "--out", str(out), "--workers", "2", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    killed = None
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / RESULTS_FILE).is_file() and any(r["status"] == "ok" for r in records(out)):
                break
            time.sleep(0.05)
        workers = _worker_processes(proc)
        assert len(workers) == 2, workers
        killed = workers[0]
        killed.kill()  # SIGKILL, by its PID: the task it held dies with it
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            stop(proc)
    recs = {r["id"]: r for r in records(out)}
    assert sorted(recs) == [r["id"] for r in rows], "no problem vanished"
    hit = [r for r in recs.values() if r["lost_workers"]]
    assert hit, f"the killed worker (PID {killed.pid}) held a problem: {recs}"
    # One line per thing the user should know, all of them ours (no Dask log lines, no traceback).
    assert all(line.startswith("lfdpso-pin batch: ") for line in stderr.splitlines()), stderr
    if allowed_failures is None:
        # Dask ran the killed worker's problems again elsewhere: every plan is there, and the summary says so.
        assert proc.returncode == 0, stderr
        assert all(r["status"] == "ok" for r in recs.values())
        assert re.search(
            r"1 worker died during the batch \(tcp://127\.0\.0\.1:\d+\); \d problems? it held ran "
            r"again on other workers: k\d",
            stderr,
        ), stderr
        # The plan run again is the plan (it depends on the settings only).
        again = next(d for d in rows if d["id"] == hit[0]["id"])
        assert_same_plan(Plan.load(out / f"{again['id']}.npz"), serial(again))
    else:
        # The problem it was running failed, with its one-line reason; plans it had made and still held (not
        # fetched yet) were made again elsewhere, since only a death while running counts against a task (#34.7);
        # the other problems planned; the CLI exits non-zero.
        assert proc.returncode == 1, stderr
        failed = [r for r in hit if r["status"] == "error"]
        assert failed, hit
        for r in failed:
            assert r["error"].startswith(f"not planned: worker {r['lost_workers'][0]} died")
            assert "allowed-failures" in r["error"] and f"({r['id']})" in stderr
        assert all(Plan.load(out / f"{r['id']}.npz").success is not None for r in hit if r["status"] == "ok")
        assert all(r["status"] == "ok" for r in recs.values() if not r["lost_workers"])


def test_a_worker_killed_while_it_holds_finished_plans_is_reported(tmp_path, monkeypatch):
    """A worker keeps a plan it made until the client fetches it; killed then, the plan is lost and Dask makes it
    again on another worker. That death went unreported: the event names it among the worker's
    ``lost-computed-tasks``, not its ``processing-tasks`` (#34.7).

    Deterministic: the client writes its first plan only once every other problem is planned and held by a
    worker, and the worker holding most of them is killed by its PID first (a LocalCluster on 127.0.0.1)."""
    rows = [problem({"id": f"h{k}", "query": [0.12 + 0.004 * k, -0.04, 0.04], "seed": k}) for k in range(6)]
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    saves, killed = [], {}
    save = Plan.save

    def planned_elsewhere(dask_scheduler):
        """Who holds each finished plan (the scheduler's view)."""
        return {
            str(k): [w.address for w in ts.who_has or ()]
            for k, ts in dask_scheduler.tasks.items()
            if str(k).startswith("lfdpso-plan-") and ts.state == "memory"
        }

    def first_save_kills_a_holder(plan, path, *args, **kwargs):
        saves.append(Path(path).name)
        if not killed:
            deadline = time.monotonic() + 240
            while time.monotonic() < deadline:
                held = client.run_on_scheduler(planned_elsewhere)
                if len(held) == len(rows) - 1:  # every other plan made, none fetched (this one is, and released)
                    break
                time.sleep(0.05)
            assert len(held) == len(rows) - 1, held
            holders = [w for ws in held.values() for w in ws]
            victim = max(sorted(set(holders)), key=holders.count)
            pid = client.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            killed.update(address=victim, pid=pid, plans=sorted(k for k, ws in held.items() if victim in ws))
            while victim in client.scheduler_info()["workers"]:  # the scheduler has seen it die
                time.sleep(0.05)
        return save(plan, path, *args, **kwargs)

    monkeypatch.setattr(Plan, "save", first_save_kills_a_holder)
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},  # no 8787 (see app.cluster)
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        summary = run_batch(src, out, client=client)
    assert killed["plans"], killed
    recs = {r["id"]: r for r in records(out)}
    lost = {r["id"] for r in recs.values() if r["lost_workers"]}
    # The problems the dead worker held are those that name it; every plan is there, written once.
    assert lost == {k.split("-")[2] for k in killed["plans"]}, (killed, recs)
    assert all(recs[i]["lost_workers"] == [killed["address"]] for i in lost)
    assert summary.n_ok == len(rows) and all(r["status"] == "ok" for r in recs.values())
    assert sorted(saves) == sorted(f"{r['id']}.npz" for r in rows), "each plan is written once"
    assert [n for n in summary.notes if "died" in n] == [
        f"1 worker died during the batch ({killed['address']}); {len(lost)} problem{'s' * (len(lost) > 1)} it held "
        f"ran again on other workers: " + ", ".join(r["id"] for r in recs.values() if r["id"] in lost)
    ]
    # Made again elsewhere, the plan is the plan (it depends on the settings only).
    again = next(d for d in rows if d["id"] in lost)
    assert_same_plan(Plan.load(out / f"{again['id']}.npz"), serial(again))
