"""Adversarial use (issue #11): nothing lost, no runaway memory, thread safety, checked outputs.

Every test reproduces a defect found by trying to break the library as a careless or unlucky user
would (a full disk, Ctrl-C, absurd settings, many threads, files of the wrong kind) and fails on
the code before its fix. ``PLAN`` below is the issue's paper-arm planning command.
"""

from __future__ import annotations

import copy
import os
import pickle
import re
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
import tracemalloc
import warnings

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import cli, collision
from lfdpso_pin._base.io import atomic_path, check_output, read_npz, save_npz, write_text
from lfdpso_pin._base.memory import planner_bytes
from lfdpso_pin.cli import build_parser, main
from lfdpso_pin.collision import CollisionScene, interpolate_path
from lfdpso_pin.errors import InfeasibleError, LfdPsoError, UnreachableError
from lfdpso_pin.generalization import MPG
from lfdpso_pin.planner import LfdPsoPlanner, Plan
from lfdpso_pin.robot import PAPER_ARM_URDF, Robot, load_robot
from lfdpso_pin.swarm import PSO
from lfdpso_pin.world import path_check as _path_check

CLI = [sys.executable, "-m", "lfdpso_pin"]
QUERY = np.array([0.12, -0.04, 0.04])
OBST = np.array([[0.15, -0.01, -0.05, 0.04]])
PLAN = [
    "plan",
    "--particles",
    "20",
    "--iterations",
    "20",
    "--no-progress",
    "--query",
    "0.12",
    "-0.04",
    "0.04",
    "--obstacle",
    "0.15",
    "-0.01",
    "-0.05",
    "0.04",
]
# A reachable query far outside the paper's goal grid: its LfD leaves the joint limits at 29 of
# 50 samples and ends 249 mm from it (found by sampling reachable points; FK-checked below).
BAD_LFD_QUERY = ["-0.092", "-0.02", "-0.028"]


def run(*args, **kwargs):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600, env=env, check=False, **kwargs)


def error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.strip().splitlines() if not ln.startswith("warning:")]


def assert_one_line_error(code, stderr, message, expected_code=2):
    assert code == expected_code, (code, stderr)
    lines = error_lines(stderr)
    assert "Traceback" not in stderr and len(lines) == 1, stderr
    assert message.lower() in lines[0].lower(), lines[0]


@pytest.fixture
def no_learning(monkeypatch):
    """main() in process, with learning replaced by a tripwire: a check that fires first wins."""
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)  # main() replaces it

    def learn(*args, **kwargs):
        raise AssertionError("learned the demonstrations before checking the request")

    monkeypatch.setattr(cli, "learn", learn)


def main_code(capsys, *args):
    code = main(list(args))
    return code, capsys.readouterr().err


def small_planner(robot, mpg, obstacles=OBST, **kwargs):
    kwargs.setdefault("optimizer", PSO(6, 2))
    return LfdPsoPlanner(robot, mpg, obstacles, **kwargs)


# =========================================================================== 1. atomic writes
def _limit_file_size(nbytes):
    def preexec():
        # ``ulimit -f``: a write past nbytes fails with EFBIG instead of killing the process.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return preexec


@pytest.fixture(scope="module")
def good_files(tmp_path_factory):
    """A valid plan (~14 kB), its MeshCat page (~1 MB) and a valid lfd file (~5 kB)."""
    d = tmp_path_factory.mktemp("good")
    r = run(*PLAN, "--out", str(d / "plan.npz"), "--html", str(d / "plan.html"))
    assert r.returncode == 0, r.stderr
    r = run("lfd", "--query", "0.12", "-0.04", "0.04", "--out", str(d / "lfd.npz"))
    assert r.returncode == 0, r.stderr
    return d


# ``ulimit -f 4`` (4096 bytes) as in the issue, and cuts before, inside and near the end of a plan.
@pytest.mark.parametrize("command, limit", [("plan", 1024), ("plan", 4096), ("plan", 12000), ("lfd", 2048)])
@pytest.mark.parametrize("existing", [True, False])
def test_full_disk_never_damages_a_file(tmp_path, good_files, command, limit, existing):
    # cp good.npz x.npz; (ulimit -f 4; PLAN --out x.npz): the old x.npz must survive intact, and a
    # new file must not be left half-written; the error is one line, exit code 2.
    target = tmp_path / "x.npz"
    good = good_files / f"{command}.npz"
    assert good.stat().st_size > limit
    if existing:
        shutil.copy(good, target)
    args = PLAN if command == "plan" else ["lfd", "--query", "0.12", "-0.04", "0.04"]
    r = run(*args, "--out", str(target), preexec_fn=_limit_file_size(limit))
    assert_one_line_error(r.returncode, r.stderr, "File too large")
    if existing:
        assert target.read_bytes() == good.read_bytes()
        if command == "plan":
            Plan.load(target)
    else:
        assert not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["x.npz"] if existing else [])  # no temporary left


def test_full_disk_keeps_the_old_html_page(tmp_path, good_files):
    # The plan (14 kB) fits under the limit, its page (1 MB) does not: the old page survives.
    shutil.copy(good_files / "plan.html", tmp_path / "x.html")
    r = run(
        *PLAN,
        "--out",
        str(tmp_path / "x.npz"),
        "--html",
        str(tmp_path / "x.html"),
        preexec_fn=_limit_file_size(100_000),
    )
    assert_one_line_error(r.returncode, r.stderr, "File too large")
    assert (tmp_path / "x.html").read_bytes() == (good_files / "plan.html").read_bytes()
    Plan.load(tmp_path / "x.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.html", "x.npz"]


def test_atomic_path_keeps_the_old_file_when_the_writer_fails(tmp_path):
    path = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_saving_onto_a_folder_is_one_clear_error(tmp_path, robot, mpg):
    (tmp_path / "d.npz").mkdir()
    (tmp_path / "page").mkdir()
    plan = small_planner(robot, mpg).plan(QUERY)
    with pytest.raises(LfdPsoError, match="is a folder"):
        plan.save(tmp_path / "d.npz")
    with pytest.raises(LfdPsoError, match="is a folder"):
        mpg.save(tmp_path / "d")
    with pytest.raises(LfdPsoError, match="is a folder"):
        write_text(tmp_path / "page", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "page"]


def test_atomic_writes_keep_plain_file_permissions(tmp_path):
    # tempfile.mkstemp makes 0o600 files: a plan written atomically must be as readable as one
    # written by np.savez (0o666 minus the umask), and an existing file keeps its mode.
    umask = os.umask(0o022)
    os.umask(umask)
    p = save_npz(tmp_path / "a.npz", x=np.zeros(3))
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask
    os.chmod(p, 0o640)
    save_npz(p, x=np.ones(3))
    assert p.stat().st_mode & 0o777 == 0o640 and read_npz(p)["x"].tolist() == [1, 1, 1]


def test_lfd_reports_the_file_it_really_wrote(tmp_path):
    r = run("lfd", "--query", "0.12", "-0.04", "0.04", "--out", str(tmp_path / "lfd.txt"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "lfd.txt.npz").is_file() and not (tmp_path / "lfd.txt").exists()
    assert r.stdout.startswith(f"wrote {tmp_path / 'lfd.txt.npz'}:"), r.stdout


# =========================================================================== 2. memory
@pytest.fixture(scope="module")
def lfd_path(mpg):
    return mpg.predict(QUERY)[1]


@pytest.mark.parametrize("r_safe", [1e-9, 0.0])
def test_check_path_is_bounded_for_tiny_or_zero_r_safe(robot, lfd_path, r_safe):
    # r_safe = 1e-9 asked for 15 GiB (path length / r_safe sub-steps); r_safe = 0 raised
    # "step (r_safe when not given) must be > 0" after the optimization.
    scene = CollisionScene(robot, OBST, r_safe=r_safe)
    tracemalloc.start()
    try:
        res = scene.check_path(lfd_path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    n = len(lfd_path)
    assert res["k_capped"] and (n - 1) * (res["k"] + 1) + 1 <= collision.MAX_PATH_CHECKS
    assert peak < 20e6, peak
    # The cap is honest: swept_step grows with it, and certified is judged with it.
    assert res["swept_step"] == pytest.approx(scene.swept_bound(lfd_path).max() / (res["k"] + 1), rel=1e-12)
    assert res["certified"] == (res["min_distance"] > res["swept_step"] / 2)


def test_check_path_default_k_is_not_capped_at_the_default_r_safe(robot, lfd_path):
    res = CollisionScene(robot, OBST, r_safe=0.001).check_path(lfd_path)
    assert not res["k_capped"] and res["swept_step"] <= 0.001


def _brute_force_check(scene, Q, k):
    dense = interpolate_path(Q, k)
    clr = scene.clearance(dense)
    hit = clr < 0
    way = np.arange(len(Q)) * (k + 1)
    sub = np.ones(len(dense), dtype=bool)
    sub[way] = False
    seg = np.array([hit[n * (k + 1) : (n + 1) * (k + 1) + 1].any() for n in range(len(Q) - 1)], dtype=bool)
    return {
        "collision_free": not hit.any(),
        "colliding_waypoints": hit[way],
        "colliding_substeps": int((hit & sub).sum()),
        "colliding_segments": seg,
        "min_distance": clr.min(),
        "waypoint_clearance": clr[way],
    }


@pytest.mark.parametrize("chunk", [1, 3, 7, 4096])
def test_chunked_check_path_equals_the_dense_check(robot, monkeypatch, chunk):
    monkeypatch.setattr(_path_check, "CHECK_CHUNK", chunk)
    scene = CollisionScene(robot, [[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(40):
        Q = rng.uniform(robot.lower, robot.upper, (int(rng.integers(1, 7)), robot.nq))
        for k in (0, 1, 4, 9):
            got, want = scene.check_path(Q, k), _brute_force_check(scene, Q, k)
            hits += got["colliding_substeps"]
            for key, v in want.items():
                if key == "min_distance" and want["colliding_waypoints"].any():
                    # A waypoint in contact: the sub-steps proven in contact carry no depth, so the
                    # minimum is a negative upper bound of the deepest (check_path's docstring).
                    assert v <= got[key] <= want["waypoint_clearance"].min() and got[key] < 0, key
                    continue
                assert np.array_equal(np.asarray(got[key]), np.asarray(v)), key
    assert hits > 0  # the comparison covered contacts


def test_path_clear_is_the_dense_check_verdict(robot):
    # path_clear proves most sub-steps clear from distances (conservative advancement) and stops at
    # the first contact: its verdict must be the dense exact check's, in both directions, and also
    # where the only contact lies between clear waypoints.
    scene = CollisionScene(robot, [[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
    rng = np.random.default_rng(1)
    seen = {"clear": 0, "waypoint": 0, "between": 0}
    for _ in range(60):
        Q = rng.uniform(robot.lower, robot.upper, (int(rng.integers(1, 7)), robot.nq))
        for k in (0, 1, 4, 9, 40):
            want = _brute_force_check(scene, Q, k)
            assert scene.path_clear(Q, k) == want["collision_free"], (Q, k)
            if want["collision_free"]:
                seen["clear"] += 1
            else:
                seen["waypoint" if want["colliding_waypoints"].any() else "between"] += 1
        assert scene.path_clear(Q) == scene.check_path(Q)["collision_free"]  # the default k too
    assert min(seen.values()) > 0, seen


def test_check_path_and_path_clear_on_a_cluttered_panda_scene_equal_the_dense_check():
    """Seven obstacles, most of them far from most segments (which the advancement then leaves out):
    check_path's counts, segments and minimum, and path_clear's verdict, equal the dense exact check."""
    from lfdpso_pin import Box, Sphere

    panda = load_robot("panda")
    obstacles = [
        Box.from_size([0.65, 0.0, 0.25], (0.3, 0.6, 0.02)),  # a shelf board
        Box.from_size([0.65, 0.0, 0.75], (0.3, 0.6, 0.02)),
        Box.from_size([0.65, 0.31, 0.5], (0.3, 0.02, 0.5)),  # its side walls
        Box.from_size([0.65, -0.31, 0.5], (0.3, 0.02, 0.5)),
        Box.from_size([0.0, 0.0, -0.15], (1.5, 1.5, 0.02)),  # a floor below the base
        Sphere(panda.fk(panda.q_ref), 0.03),  # at the hand of the ready pose: a sweep of joint 1 crosses it
        Sphere([-0.4, -0.4, 0.6], 0.05),
    ]
    scene = CollisionScene(panda, obstacles, r_safe=0.001)
    rng = np.random.default_rng(2)
    seen = {"clear": 0, "waypoint": 0, "between": 0}
    sweep = np.repeat(panda.q_ref[None], 3, axis=0)
    sweep[:, 0] = [-0.9, -0.5, 0.6]  # in contact between its last two waypoints only
    paths = [sweep]
    for _ in range(24):
        q0 = panda.q_ref + rng.uniform(-0.6, 0.6, 7)
        steps = rng.uniform(-0.4, 0.4, (int(rng.integers(2, 5)), 7))
        paths.append(np.clip(q0 + np.cumsum(steps, axis=0), panda.lower, panda.upper))
    for Q in paths:
        for k in (3, 25):
            got, want = scene.check_path(Q, k), _brute_force_check(scene, Q, k)
            assert scene.path_clear(Q, k) == want["collision_free"]
            for key, v in want.items():
                if key == "min_distance" and want["colliding_waypoints"].any():
                    assert v <= got[key] <= want["waypoint_clearance"].min() and got[key] < 0, key
                    continue
                assert np.array_equal(np.asarray(got[key]), np.asarray(v)), key
            if want["collision_free"]:
                seen["clear"] += 1
            else:
                seen["waypoint" if want["colliding_waypoints"].any() else "between"] += 1
    assert min(seen.values()) > 0, seen


def test_check_path_memory_does_not_grow_with_k(robot, monkeypatch):
    # The dense path of k = 20,000 would be 480 kB plus its distances; chunks of 256 stay far below.
    monkeypatch.setattr(_path_check, "CHECK_CHUNK", 256)
    scene = CollisionScene(robot, OBST)
    Q = np.array([robot.q_ref, robot.q_ref + 0.3])
    tracemalloc.start()
    try:
        res = scene.check_path(Q, 20_000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res["k"] == 20_000 and peak < 200e3, peak


@pytest.mark.parametrize("r_safe", ["1e-9", "0"])
def test_plan_with_tiny_or_zero_r_safe_finishes(tmp_path, r_safe):
    r = run(*PLAN, "--r-safe", r_safe, "--out", str(tmp_path / "p.npz"))
    assert r.returncode == 0, r.stderr
    rep = Plan.load(tmp_path / "p.npz").report
    assert rep.arm.substeps_capped is True


def test_too_many_particles_refused_before_any_work(spies_planner):
    make, calls = spies_planner
    with pytest.raises(LfdPsoError, match=r"10000000 particles .* needs about \d+(\.\d+)? GiB of memory"):
        make(optimizer=PSO(10_000_000, 2))
    assert calls() == 0


@pytest.mark.parametrize("option", ["--particles", "--iterations"])
def test_cli_too_many_particles_or_iterations_one_line_before_learning(capsys, no_learning, option):
    code, err = main_code(capsys, *PLAN, option, "100000000000")
    assert_one_line_error(code, err, "GiB of memory")


@pytest.fixture
def spies_planner(robot, mpg):
    """A planner factory and the number of generalizer predictions made so far."""
    seen = []

    class Spy:
        n_joints_ = mpg.n_joints_
        t_ = mpg.t_

        def predict(self, query):
            seen.append(query)
            return mpg.predict(query)

    def make(**kwargs):
        return small_planner(robot, Spy(), **kwargs)

    return make, lambda: len(seen)


@pytest.mark.parametrize(
    "kwargs", [{"space": "cartesian"}, {"space": "cartesian", "parameterization": "raw"}, {"space": "joint"}]
)
def test_memory_estimate_bounds_what_a_larger_swarm_allocates(robot, mpg, kwargs):
    # What the estimate must bound is the part that grows with the swarm: the increase of the
    # traced peak from 100 to 1600 particles against the increase of the estimate.
    def peak(S):
        planner = small_planner(robot, mpg, optimizer=PSO(S, 2), **kwargs)
        planner.plan(QUERY, seed=0)  # warm caches (reach sphere, imports)
        tracemalloc.start()
        try:
            planner.plan(QUERY, seed=0)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    planner = small_planner(robot, mpg, **kwargs)
    n, dim = mpg.t_.size, 3
    n_params = (n - 2) * dim if kwargs.get("parameterization") == "raw" else planner.n_basis * dim
    est = planner_bytes(1600, n_params, n, dim, 1) - planner_bytes(100, n_params, n, dim, 1)
    grew = peak(1600) - peak(100)
    assert 0 < grew <= est, (grew, est)
    assert est < 10 * grew, (grew, est)  # an upper bound, but not a useless one (measured: 2.6-2.9x)


# =========================================================================== 5. threads
def _run_threads(fn, n):
    out, errors = [None] * n, []

    def work(i):
        try:
            out[i] = fn(i)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the main thread below
            errors.append(exc)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as Python can
    try:
        threads = [threading.Thread(target=work, args=(i,)) for i in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    if errors:
        raise errors[0]
    return out


def test_fk_batch_is_thread_safe(robot):
    # Two threads sharing robot.data got 16 of 200,000 rows wrong (0.30 m). Reference: one thread.
    rng = np.random.default_rng(0)
    Qs = [rng.uniform(robot.lower, robot.upper, (4000, robot.nq)) for _ in range(8)]
    want = [robot.fk_batch(Q) for Q in Qs]
    got = _run_threads(lambda i: robot.fk_batch(Qs[i]), 8)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)


def test_fk_ik_and_frames_are_thread_safe(robot):
    rng = np.random.default_rng(1)
    Qs = [rng.uniform(robot.lower, robot.upper, (300, robot.nq)) for _ in range(6)]
    targets = [robot.fk_batch(Q[:4]) for Q in Qs]

    def work(i):
        return (
            np.array([robot.fk(q) for q in Qs[i]]),
            robot.frame_positions(Qs[i]),
            np.array([robot.ik(p) for p in targets[i]]),
        )

    want = [work(i) for i in range(6)]
    for g, w in zip(_run_threads(work, 6), want):
        for a, b in zip(g, w):
            assert np.array_equal(a, b)


def test_our_methods_leave_the_users_data_alone(robot):
    q = robot.q_ref + 0.1
    pin.framesForwardKinematics(robot.model, robot.data, q)
    before = robot.data.oMf[robot.ee_frame_id].translation.copy()
    robot.fk_batch(np.zeros((5, robot.nq)))
    robot.ik(QUERY)
    robot.frame_positions(robot.q_ref)
    assert np.array_equal(robot.data.oMf[robot.ee_frame_id].translation, before)


def test_robot_copies_and_pickles_still_work(robot):
    for other in (copy.deepcopy(robot), pickle.loads(pickle.dumps(robot)), copy.copy(robot)):
        assert np.array_equal(other.fk(robot.q_ref), robot.fk(robot.q_ref))


def _four_threads_plan(planner, keys, rounds=5):
    plans = [p for _ in range(rounds) for p in _run_threads(lambda i: planner.plan(QUERY, seed=3), 4)]
    ref = planner.plan(QUERY, seed=3)
    for p in plans:
        assert np.array_equal(p.q, ref.q) and np.array_equal(p.fitness, ref.fitness)
        for key in keys:
            assert p.report.to_dict()[key] == ref.report.to_dict()[key], key


def test_one_planner_four_threads_cartesian(robot, mpg):
    # The swarm, the fitness, IK and FK: everything but the whole-arm report, which is the scene's.
    _four_threads_plan(
        small_planner(robot, mpg, optimizer=PSO(10, 5)),
        ("ee_min_clearance_m", "fitness_final", "fitness_executed", "goal_error_m"),
    )


def test_one_planner_four_threads_cartesian_arm_report(robot, mpg):
    _four_threads_plan(
        small_planner(robot, mpg, optimizer=PSO(10, 5)),
        ("arm_min_distance_m", "arm_colliding_waypoints", "arm_colliding_substeps"),
    )


def test_one_planner_four_threads_joint(robot, mpg):
    _four_threads_plan(
        small_planner(robot, mpg, optimizer=PSO(10, 5), space="joint"),
        ("arm_min_distance_m", "arm_colliding_waypoints", "fitness_final"),
    )


# =========================================================================== 6. lfd checks its output
@pytest.mark.parametrize(
    "query, message",
    [(["5", "5", "5"], "unreachable"), (["0", "0", "0"], "unreachable"), (["1e308", "0", "0"], "unreachable")],
)
def test_lfd_refuses_unreachable_queries_before_learning(capsys, no_learning, tmp_path, query, message):
    code, err = main_code(capsys, "lfd", "--query", *query, "--out", str(tmp_path / "x.npz"))
    assert_one_line_error(code, err, message)
    assert not list(tmp_path.iterdir())


def test_lfd_warns_and_records_a_bad_prediction(tmp_path, robot):
    out = tmp_path / "x.npz"
    r = run("lfd", "--query", *BAD_LFD_QUERY, "--out", str(out))
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert any("leaves the joint limits" in ln for ln in warn) and any("from the query" in ln for ln in warn), warn
    z = read_npz(out)
    outside = ((z["q"] < robot.lower - 1e-9) | (z["q"] > robot.upper + 1e-9)).any(axis=1).sum()
    assert z["samples_outside_joint_limits"] == outside > 0
    assert z["goal_error_m"] == pytest.approx(np.linalg.norm(robot.fk(z["q"][-1]) - z["query"]), rel=1e-12)
    assert z["goal_error_m"] > z["goal_tolerance_m"] == cli.LFD_GOAL_TOLERANCE and not z["ok"]


def test_lfd_good_prediction_is_ok_and_quiet(good_files):
    z = read_npz(good_files / "lfd.npz")
    assert z["ok"] and z["samples_outside_joint_limits"] == 0 and z["goal_error_m"] < z["goal_tolerance_m"]


def test_lfd_goal_tolerance_is_a_setting(tmp_path):
    r = run("lfd", "--query", "0.12", "-0.04", "0.04", "--goal-tolerance", "1e-9", "--out", str(tmp_path / "x"))
    assert r.returncode == 0 and "more than the --goal-tolerance" in r.stderr, r.stderr
    assert not read_npz(tmp_path / "x.npz")["ok"]


# =========================================================================== 7. output paths, Ctrl-C
@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "/proc/p.npz"], "cannot write in /proc"),
        (["--out", ""], "empty"),
        (["--out", "{dir}"], "is a folder"),
        (["--out", "{dir}/sub/p.npz", "--html", "/proc/x.html"], "--html /proc/x.html"),
        (["--html", "{dir}"], "is a folder"),
    ],
)
def test_plan_output_paths_checked_before_any_work(capsys, no_learning, tmp_path, args, message):
    args = [a.format(dir=tmp_path) for a in args]
    code, err = main_code(capsys, *PLAN, *args)
    assert_one_line_error(code, err, message)
    assert not list(tmp_path.iterdir())  # nothing created, not even sub/


@pytest.mark.parametrize("out, message", [("/proc/p.npz", "cannot write"), ("", "empty"), ("{dir}", "is a folder")])
def test_lfd_output_paths_checked_before_any_work(capsys, no_learning, tmp_path, out, message):
    code, err = main_code(capsys, "lfd", "--query", "0.12", "-0.04", "0.04", "--out", out.format(dir=tmp_path))
    assert_one_line_error(code, err, message)


@pytest.fixture
def no_demo_run(monkeypatch):
    import runpy

    def run_path(*args, **kwargs):
        raise AssertionError("ran the demo before checking its arguments")

    monkeypatch.setattr(runpy, "run_path", run_path)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "{file}"], "exists and is not a folder"),
        (["--out", "/proc/demo"], "cannot write in /proc"),
        (["--out", "{dir}/new", "--particles", "0"], "n_particles"),
        (["--out", "{dir}/new", "--iterations", "0"], "iterations"),
    ],
)
def test_demo_checked_before_learning_and_leaves_no_folder(capsys, no_demo_run, tmp_path, args, message):
    (tmp_path / "f.txt").write_text("x")
    code, err = main_code(capsys, "demo", "paper", *[a.format(file=tmp_path / "f.txt", dir=tmp_path) for a in args])
    assert_one_line_error(code, err, message)
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_ctrl_c_exits_130_without_traceback_and_keeps_the_old_file(tmp_path, good_files, ctrl_c_reaches):
    target = tmp_path / "x.npz"
    shutil.copy(good_files / "plan.npz", target)
    args = [a for a in PLAN if a != "--no-progress"]
    args[args.index("--iterations") + 1] = "100000"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen(
        [*CLI, *args, "--out", str(target)], stderr=subprocess.PIPE, text=True, env=env, **ctrl_c_reaches
    )
    try:
        assert proc.stderr.read(1)  # the progress bar started: the optimization is running
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        err = proc.stderr.read()
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:  # pragma: no cover
            proc.kill()
    assert code == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "lfdpso-pin: interrupted", err
    assert target.read_bytes() == (good_files / "plan.npz").read_bytes()


def test_check_output_probes_for_real(tmp_path):
    assert check_output(tmp_path / "a" / "b.npz") == tmp_path / "a" / "b.npz"
    assert not (tmp_path / "a").exists() and not list(tmp_path.iterdir())  # the probe is removed
    assert check_output(tmp_path / "x", npz=True) == tmp_path / "x.npz"


# =========================================================================== 8. the smaller ones
def test_urdf_without_collision_geometry_plans_in_cartesian_space(tmp_path, mpg):
    text = re.sub(r"<collision>.*?</collision>", "", PAPER_ARM_URDF.read_text(), flags=re.DOTALL)
    assert "<collision" not in text
    urdf = tmp_path / "bare.urdf"
    urdf.write_text(text)
    bare = Robot.from_urdf(urdf, "end_effector", q_ref=load_robot("paper-arm").q_ref)
    plan = small_planner(bare, mpg).plan(QUERY)
    assert plan.q.shape == (50, 3) and plan.report.arm is None
    # speed (#13.8): joint space without obstacles returns the LfD plan; with obstacles it needs geometry.
    with pytest.raises(LfdPsoError, match="joint space needs a robot with collision geometry"):
        small_planner(bare, mpg, space="joint")


@pytest.mark.parametrize("target", [[1e305, 0, 0], [1e308, 0, 0], [-1e308, 1e308, 1e308]])
def test_ik_of_an_absurd_target_is_unreachable_not_nan(robot, target):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and silently: no overflow RuntimeWarning escapes
        with pytest.raises(UnreachableError, match="unreachable"):
            robot.ik(target)
        Q, err = robot.ik_path([target], strict=False)
    assert np.all(np.isfinite(Q)) and not err[0] <= 1e-6


def test_cli_query_1e308_one_line(capsys, no_learning):
    code, err = main_code(capsys, *PLAN, "--query", "1e308", "0", "0")  # the last --query wins
    assert_one_line_error(code, err, "unreachable")


def test_generalizer_of_another_robot_named(mpg):
    panda = load_robot("panda")
    with pytest.raises(LfdPsoError, match=r"trained on 3-joint trajectories, but robot 'panda' has 7 joints"):
        LfdPsoPlanner(panda, mpg, [[0.5, 0.0, 0.3, 0.05]])

    class Bare:  # a generalizer that does not say how many joints it knows
        def predict(self, query):
            return mpg.predict(QUERY)

    planner = LfdPsoPlanner(panda, Bare(), [[0.5, 0.0, 0.3, 0.05]], optimizer=PSO(4, 1))
    with pytest.raises(LfdPsoError, match=r"shape \(50, 3\), but robot 'panda' has 7 joints"):
        planner.plan([0.5, -0.25, 0.45])


def test_plain_text_file_is_not_called_a_pickle(tmp_path):
    txt = tmp_path / "notes.npz"
    txt.write_text("hello\nworld\n")
    for load in (read_npz, Plan.load, MPG.load):
        with pytest.raises(LfdPsoError) as exc:
            load(txt)
        assert "plain text" in str(exc.value) and "pickle" not in str(exc.value)
    real = tmp_path / "real.npz"
    real.write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(LfdPsoError, match="pickle"):
        read_npz(real)


def test_binary_garbage_is_not_called_a_pickle(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(LfdPsoError, match="unknown format"):
        read_npz(bad)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--robot", "{dir}"], "is a folder, not a URDF file"),
        (["--ee-frame", "link2"], "--ee-frame is for URDF robots; paper-arm's end effector is 'end_effector'"),
        (["--grid-half-width", "0"], "--grid-half-width must be > 0"),
        (["--grid-half-width", "-0.1"], "--grid-half-width must be > 0"),
        (["--seed", "-1"], "seed -1"),
        (["--query", "nan", "0", "0"], "NaN"),
        (["--query", "5", "5", "5"], "unreachable"),
    ],
)
def test_request_checked_before_learning(capsys, no_learning, tmp_path, args, message):
    code, err = main_code(capsys, *PLAN, *[a.format(dir=tmp_path) for a in args])
    assert_one_line_error(code, err, message)


def test_named_robot_accepts_its_own_ee_frame(capsys, no_learning):
    with pytest.raises(AssertionError, match="learned the demonstrations"):  # every check passed
        main([*PLAN, "--ee-frame", "end_effector"])


def test_r_safe_margin_is_called_within_r_safe(robot, mpg):
    # --r-safe 10 cm: the start clears the sphere by 9.9 cm, which is not "inside" it.
    with pytest.raises(InfeasibleError) as exc:
        small_planner(robot, mpg, r_safe=0.1).plan(QUERY)
    assert re.search(
        r"within R \+ R_safe of obstacle 0 \(Sphere, centre .*\), outside the sphere itself", str(exc.value)
    )
    assert "inside" not in str(exc.value) and "R_safe 0.1 m" in str(exc.value)
    with pytest.raises(InfeasibleError, match="lies inside obstacle 0"):
        small_planner(robot, mpg, [[*QUERY, 0.01]]).plan(QUERY)


def test_plan_load_refuses_nan_trajectories(tmp_path, robot, mpg):
    path = small_planner(robot, mpg).plan(QUERY).save(tmp_path / "p.npz")
    z = read_npz(path)
    for key in ("q", "ee", "t", "query"):
        bad = dict(z)
        bad[key] = z[key].copy()
        bad[key].flat[1 if z[key].size > 1 else 0] = np.nan
        np.savez(tmp_path / "bad.npz", **bad)
        with pytest.raises(LfdPsoError, match=f"{key} contains NaN"):
            Plan.load(tmp_path / "bad.npz")


# =========================================================================== CLI floats
@pytest.mark.parametrize(
    "token, value",
    [
        ("-1.2e-05", -1.2e-05),
        ("-1E3", -1000.0),
        ("-.5", -0.5),
        ("-5.", -5.0),
        ("1e-3", 1e-3),
        ("-0", 0.0),
        ("-2.5e+2", -250.0),
    ],
)
def test_every_float_parses_as_an_option_value(token, value):
    p = build_parser()
    a = p.parse_args(
        [
            "plan",
            "--query",
            "0.12",
            token,
            "0.04",
            "--obstacle",
            token,
            "-0.01",
            "-0.05",
            "0.04",
            "--r-safe",
            token,
            "--grid-half-width",
            token,
        ]
    )
    assert a.query[1] == value and a.obstacle[0][0] == value and a.r_safe == value and a.grid_half_width == value
    a = p.parse_args(["lfd", "--query", token, token, token, "--goal-tolerance", token])
    assert a.query == [value] * 3 and a.goal_tolerance == value


def test_negative_infinity_reaches_the_finiteness_check(capsys, no_learning):
    code, err = main_code(capsys, *PLAN, "--query", "-inf", "0", "0")
    assert_one_line_error(code, err, "NaN or inf")


def test_an_unknown_option_is_still_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--query", "0", "0", "0", "-x"])
    assert exc.value.code == 2 and "unrecognized arguments: -x" in capsys.readouterr().err
