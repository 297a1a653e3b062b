"""Batch planning on Dask: determinism against the serial plan, failure isolation, resume, clusters.

Clusters are small (2 single-threaded workers) and problems tiny (few particles and iterations):
what is checked is bit-for-bit equality and bookkeeping, not plan quality.
"""

import inspect
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from lfdpso_pin._settings import Builds, PlanSettings, plan_from_settings
from lfdpso_pin.batch import RESULTS_FILE, plan_batch, read_problems, run_batch
from lfdpso_pin.cli import build_parser, main
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.planner import LfdPsoPlanner, Plan

distributed = pytest.importorskip("distributed")

CLI = [sys.executable, "-m", "lfdpso_pin.cli"]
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
    assert a.report["settings"] == b.report["settings"]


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


def test_a_model_file_is_shipped_to_the_workers(client, tmp_path, mpg):
    path = mpg.save(tmp_path / "model.npz")
    problems = [problem({**d, "model": str(path)}) for d in GOOD[:3]]
    results = {r.id: r for r in plan_batch(problems, client=client)}
    for p in problems:
        assert results[p["id"]].ok, results[p["id"]].error
        assert_same_plan(results[p["id"]].plan, serial(p))
        assert results[p["id"]].plan.report["inputs_sha256"]["model"]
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
    assert [o["type"] for o in r.plan.report["obstacles"]] == ["Sphere", "Box"]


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


def test_unreachable_scheduler_is_a_one_line_error(monkeypatch):
    from lfdpso_pin import batch

    monkeypatch.setattr(batch, "CONNECT_TIMEOUT_S", 1)
    with pytest.raises(LfdPsoError, match=f"cannot connect to the scheduler tcp://127.0.0.1:{(p := free_port())}"):
        next(plan_batch([problem(GOOD[0])], scheduler=f"tcp://127.0.0.1:{p}"))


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


def test_cli_ctrl_c_then_resume_on_an_existing_cluster_matches_the_plan_command(tmp_path, existing_cluster):
    # Enough work that the batch is still running when it is interrupted (~0.3 s a problem).
    rows = [
        problem(
            {
                "id": f"p{k}",
                "query": [0.12 + 0.005 * k, -0.04, 0.04],
                "space": "joint",
                "seed": k,
                "particles": 50,
                "iterations": 100,
            }
        )
        for k in range(6)
    ]
    rows.append(problem(UNREACHABLE))
    src = write_jsonl(tmp_path / "p.jsonl", rows)
    out = tmp_path / "out"
    cmd = [*CLI, "batch", str(src), "--out", str(out), "--no-progress"]

    # 1. A local cluster, interrupted by Ctrl-C: exit 130, the cluster is shut down, the finished plans kept.
    # Its own process group, so that the Ctrl-C below reaches the whole group, as from a terminal.
    proc = subprocess.Popen(
        [*cmd, "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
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
