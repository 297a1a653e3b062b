"""CLI: outputs in metres, one-line errors with exit code 2, bit-identical plans across processes."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from lfdpso_pin import Plan
from lfdpso_pin.cli import main
from lfdpso_pin.robot import PAPER_ARM_URDF, load_robot

# The paper arm's end effector at its home pose, by Pinocchio's FK.
START = [f"{v:.6f}" for v in load_robot("paper-arm").fk(load_robot("paper-arm").q_ref)]
CLI = [sys.executable, "-m", "lfdpso_pin"]
QUERY = ["0.12", "-0.04", "0.04"]
OBST = ["--obstacle", "0.15", "-0.01", "-0.05", "0.04", "--obstacle", "0.10", "-0.02", "-0.14", "0.02"]


def run(*args, cwd=None, env=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def blas_env(threads: str | None) -> dict:
    """This environment with ``OPENBLAS_NUM_THREADS`` unset (OpenBLAS then uses every core) or set."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    return env if threads is None else {**env, "OPENBLAS_NUM_THREADS": threads}


def untimed(v):
    """A report without its wall and CPU times (at any depth)."""
    if isinstance(v, dict):
        return {k: untimed(x) for k, x in v.items() if not k.endswith("time_s")}
    return [untimed(x) for x in v] if isinstance(v, list) else v


def assert_same_npz(a, b):
    """Every array of two files bit for bit (a plan's report: every entry but its times)."""
    with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
        assert set(x.files) == set(y.files)
        for k in x.files:
            if k == "report":
                assert untimed(json.loads(str(x[k]))) == untimed(json.loads(str(y[k])))
                continue
            same = x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k])
            assert same, f"{k} differs" + (f" by {np.abs(x[k] - y[k]).max():.3g}" if x[k].dtype.kind == "f" else "")


def test_lfd_writes_metres(tmp_path):
    out = tmp_path / "lfd.npz"
    r = run("lfd", "--robot", "paper-arm", "--query", *QUERY, "--out", str(out))
    assert r.returncode == 0, r.stderr
    with np.load(out, allow_pickle=False) as z:
        t, q, ee = z["t"], z["q"], z["ee"]
    assert t.shape == (50,) and q.shape == (50, 3) and ee.shape == (50, 3)
    # ee is Pinocchio's FK of q, in metres, and ends at the query
    np.testing.assert_allclose(load_robot("paper-arm").fk_batch(q), ee, atol=1e-12)
    np.testing.assert_allclose(ee[-1], [0.12, -0.04, 0.04], atol=1e-3)


def test_plan_is_deterministic_across_processes(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"plan{k}.npz"
        r = run(
            "plan",
            "--query",
            *QUERY,
            *OBST,
            "--particles",
            "20",
            "--iterations",
            "15",
            "--seed",
            "3",
            "--no-progress",
            "--out",
            str(out),
        )
        assert r.returncode == 0, r.stderr
        outs.append(out)
    with np.load(outs[0], allow_pickle=False) as a, np.load(outs[1], allow_pickle=False) as b:
        assert set(a.files) >= {"t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query", "collision_free"}
        for k in ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query", "collision_free"):
            assert np.array_equal(a[k], b[k]), k
        assert a["q"].shape == (50, 3) and a["obstacles"].shape == (2, 4)


def write_recordings(folder, bulge: float = 0.0) -> list[str]:
    """20 noisy CSV recordings of the paper arm: minimum-jerk motions of 1-2 s to goals around the query,
    each joint bulging mid-motion by a random amount of up to ``bulge`` rad (shapes that vary)."""
    arm = load_robot("paper-arm")
    rng = np.random.default_rng(0)
    paths = []
    for k, goal in enumerate(rng.uniform([0.11, -0.05, 0.02], [0.14, -0.02, 0.06], (20, 3))):
        T = rng.uniform(1.0, 2.0)
        t = np.linspace(0.0, T, int(T * 100) + 1)
        u = (t / T)[:, None]
        q = arm.q_ref + (arm.ik(goal, arm.q_ref) - arm.q_ref) * (10 * u**3 - 15 * u**4 + 6 * u**5)
        if bulge:
            q += rng.uniform(-bulge, bulge, 3) * np.sin(np.pi * u) ** 2
        q += rng.normal(0.0, 5e-4, q.shape)
        header = "t," + ",".join(arm.model.names[j] for j in range(1, arm.model.njoints))
        np.savetxt(folder / f"d{k:02d}.csv", np.column_stack([t, q]), delimiter=",", header=header, comments="")
        paths.append(str(folder / f"d{k:02d}.csv"))
    return paths


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    return write_recordings(tmp_path_factory.mktemp("recordings"))


def test_fit_and_plan_with_a_model_do_not_depend_on_blas_threads(tmp_path, recordings):
    """Learning, loading and prediction run on one BLAS thread, as planning does: the same files and plans
    with OPENBLAS_NUM_THREADS unset (every core) or 1, as `batch` workers run (issue #23, item 3)."""
    models = []
    for k, threads in enumerate((None, "1")):
        out = tmp_path / f"model{k}.npz"
        r = run("fit", "--robot", "paper-arm", "--demos", *recordings, "--out", str(out), env=blas_env(threads))
        assert r.returncode == 0, r.stderr
        models.append(out)
    assert_same_npz(*models)
    plans = []
    for k, threads in enumerate((None, "1")):
        out = tmp_path / f"plan{k}.npz"
        args = ("--model", str(models[0]), "--query", *QUERY, "--space", "joint", "--no-progress", "--out", str(out))
        r = run("plan", *args, "--obstacle", "0.15", "-0.01", "-0.05", "0.04", env=blas_env(threads))
        assert r.returncode == 0, r.stderr
        plans.append(out)
    assert_same_npz(*plans)


@pytest.mark.parametrize(
    "args, message",
    [
        (["plan", "--query", "nan", "0", "0", *OBST], "NaN"),
        (["plan", "--query", "0.5", "0.5", "0.5", *OBST], "unreachable"),
        (["plan", "--query", *QUERY, "--obstacle", "0.12", "-0.04", "0.04", "0.01"], "infeasible"),
        (["plan", "--query", *QUERY, "--obstacle", "0.15", "0", "0", "-0.01"], "radius"),
        (["plan", "--query", *QUERY, "--obstacle", "0.15", "0", "0", "0"], "radius"),
        (["plan", "--robot", "r2d2", "--query", *QUERY, *OBST], "unknown robot"),
        (["plan", "--robot", "missing.urdf", "--ee-frame", "tip", "--query", *QUERY, *OBST], "not found"),
        (["plan", "--query", *QUERY, *OBST, "--particles", "1"], "n_particles"),
        (["plan", "--query", *QUERY, *OBST, "--iterations", "0"], "iterations"),
        (["plan", "--query", "0.12", "inf", "0.04", *OBST], "NaN or inf"),
        (["plan", "--query", *QUERY, "--obstacle", *START, "0.01"], "infeasible request: the start"),
        (
            ["plan", "--robot", str(PAPER_ARM_URDF), "--ee-frame", "nope", "--query", *QUERY, *OBST],
            "frame 'nope' not found",
        ),
        (["plan", "--robot", str(PAPER_ARM_URDF), "--query", *QUERY, *OBST], "needs --ee-frame"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, message):
    r = run(*args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("warning:")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert message.lower() in lines[0].lower(), lines[0]


def _main_in_process(capsys, *args):
    """Exit code and stderr lines of ``main(args)`` for errors argparse reports (no import cost)."""
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    return exc.value.code, capsys.readouterr().err.strip().splitlines()


def test_wrong_query_shape_exits_2_without_traceback(capsys):
    code, lines = _main_in_process(capsys, "plan", "--query", "0.12", "-0.04", *OBST)
    assert code == 2 and "Traceback" not in "\n".join(lines)
    assert "--query: expected 3 arguments" in lines[-1], lines


def test_wrong_query_shape_is_one_line(capsys):
    code, lines = _main_in_process(capsys, "plan", "--query", "0.12", "-0.04", *OBST)
    assert code == 2 and len(lines) == 1, lines


def test_malformed_urdf_exits_2_with_one_line(tmp_path):
    # urdfdom prints its parse errors to fd 2 from C++; they must end up in the one message.
    urdf = tmp_path / "bad.urdf"
    urdf.write_text("<robot name='x'><link name='a'>")
    r = run("plan", "--robot", str(urdf), "--ee-frame", "a", "--query", *QUERY, *OBST)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfdpso-pin: error: cannot parse URDF"), r.stderr
    assert "XML_ERROR" in lines[0]


def test_plan_outside_training_box_warns_in_one_line(tmp_path):
    out = tmp_path / "plan.npz"
    r = run(
        "plan",
        "--query",
        "0.17",
        "0.05",
        "0.0",
        *OBST,
        "--particles",
        "4",
        "--iterations",
        "1",
        "--no-progress",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    # One line each: the extrapolation, and the demonstrations' 0.5 s timing retimed to the paper arm's limits.
    retimed = [ln for ln in warn if "the plan was retimed" in ln]
    assert len(warn) == 2 and len(retimed) == 1 and "0.01414 m from it" in (set(warn) - set(retimed)).pop(), r.stderr
    assert out.is_file()


def test_extrapolation_warns_in_one_line(tmp_path):
    r = run("lfd", "--query", "0.17", "0.0", "0.0", "--out", str(tmp_path / "x.npz"))
    assert r.returncode == 0, r.stderr
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1 and "0.01" in warn[0], r.stderr


# ------------------------------------------------------------------ the result line says what is clear
def test_summary_of_a_cartesian_plan_says_the_arm_is_not_clear_and_suggests_joint_space(tmp_path):
    out = tmp_path / "p.npz"
    r = run("plan", "--query", *QUERY, *OBST, "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[1].startswith("SUCCESS: reached the position goal within 1 mm")
    verdict = r.stdout.splitlines()[2]
    plan = Plan.load(out)
    # The verdict follows the report, which follows the exact checks (tested elsewhere).
    assert plan.report.ee.collision_free and not plan.report.arm.collision_free
    assert verdict.startswith("NOT collision-free: end effector clear; whole arm NOT clear")
    assert f"{plan.report.arm.colliding_waypoints} of 50 waypoints" in verdict
    assert "--space joint" in verdict
    # The LfD's eq. (14) fitness; the goal configuration's IK refinement (to ~1e-8 m) moves it by ~0.01.
    eq14 = float(r.stdout.split("eq. (14) fitness (the paper's, cm) ")[1].split(" ->")[0])
    assert eq14 == pytest.approx(11035.65, abs=0.1)


def test_summary_of_a_joint_plan_says_the_whole_arm_is_clear(tmp_path):
    r = run("plan", "--query", *QUERY, *OBST, "--space", "joint", "--no-progress", "--out", str(tmp_path / "p.npz"))
    assert r.returncode == 0, r.stderr
    assert (
        r.stdout.splitlines()[2]
        == "collision-free: end effector clear; whole arm clear at every waypoint and sub-step; "
        "no self-collision (min self-distance 12.9 mm, link1-link3)."
    )
    assert "--space joint" not in r.stdout


def test_summary_when_the_lfd_is_already_clear(tmp_path):
    r = run(
        "plan",
        "--query",
        *QUERY,
        "--obstacle",
        "1",
        "1",
        "1",
        "0.04",
        "--no-progress",
        "--out",
        str(tmp_path / "p.npz"),
    )
    assert r.returncode == 0, r.stderr
    assert "(unchanged)" in r.stdout and "the LfD trajectory itself (already clear)" in r.stdout


def test_help_gives_units_and_defaults():
    r = run("plan", "--help")
    text = " ".join(r.stdout.split())
    for option in ("--query", "--obstacle", "--r-safe", "--space", "--polish", "--particles", "--seed", "--out"):
        assert option in text
    assert "metres (the paper's: 0.12 -0.04 0.04)" in text and "centre and radius, metres" in text
    assert "safety margin R_safe, metres (default 0.001" in text
    # Every option of every command has a help text.
    from lfdpso_pin.cli import build_parser

    parser = build_parser()
    for name, sub in parser._subparsers._group_actions[0].choices.items():
        for action in sub._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help text"


def test_summary_says_higher_when_the_papers_fitness_rose():
    from types import SimpleNamespace

    from lfdpso_pin import PlanReport
    from lfdpso_pin.cli import summary

    report = {
        "space": "joint",
        "paper_fitness_initial": 5041.36,
        "paper_fitness_final": 13189.18,
        "fitness_initial": 30.0,
        "fitness_final": 20.0,
        "result_stage": "polish",
        "goal_error_m": 1e-4,
        "position_tol": 1e-3,
        "wall_time_s": 0.1,
    }
    plan = SimpleNamespace(
        report=PlanReport.from_dict(report), collision_free=True, success=True, failures=[], t=np.zeros(50)
    )
    assert "5041.36 -> 13189.18 (2.6x higher)" in summary(plan)
    plan.report = PlanReport.from_dict({**report, "paper_fitness_final": 504.136})
    assert "(10.0x lower)" in summary(plan)


def test_help_is_plain_text_and_version_is_given():
    from lfdpso_pin import __version__

    r = run("--help")
    assert r.returncode == 0 and "``" not in r.stdout
    assert "lfdpso-pin lfd | plan | react | batch | fit | demo" in r.stdout
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"lfdpso-pin {__version__}"


def test_home_of_a_urdf_robot_on_the_command_line_and_in_batch_lines(tmp_path, capsys):
    """--home (and the JSONL key home) sets where a URDF robot's synthetic demonstrations and LfD start."""
    from lfdpso_pin.app.settings import PlanSettings, plan_from_settings
    from lfdpso_pin.robot import PAPER_HOME

    urdf = ["--robot", str(PAPER_ARM_URDF), "--ee-frame", "end_effector", "--grid-half-width", "0.02"]
    out = tmp_path / "lfd.npz"
    assert main(["lfd", *urdf, "--home", *map(str, PAPER_HOME), "--query", *QUERY, "--out", str(out)]) == 0
    with np.load(out) as z:
        np.testing.assert_array_equal(z["q"][0], PAPER_HOME)
    assert main(["lfd", *urdf, "--query", *QUERY, "--out", str(out)]) == 0
    with np.load(out) as z:
        assert np.abs(z["q"][0] - np.asarray(PAPER_HOME)).max() > 0.1  # the default home: neutral
    settings = PlanSettings.from_dict(
        {
            "robot": str(PAPER_ARM_URDF),
            "ee_frame": "end_effector",
            "grid_half_width": 0.02,
            "home": list(PAPER_HOME),
            "query": [0.12, -0.04, 0.04],
            "obstacles": [[0.15, -0.01, -0.05, 0.04]],
            "particles": 4,
            "iterations": 2,
        }
    )
    np.testing.assert_array_equal(plan_from_settings(settings).q_lfd[0], PAPER_HOME)
    capsys.readouterr()
    assert main(["lfd", "--robot", "paper-arm", "--home", "0", "0", "0", "--query", *QUERY]) == 2
    assert "--home is for a URDF path" in capsys.readouterr().err


def test_the_api_and_the_command_line_plan_one_problem_alike(tmp_path):
    """The same robot, generalizer, obstacles, start, goal and seed: the same plan through the API and through
    ``lfdpso-pin plan`` in another process, bit for bit (#34.4). Without --model the command learns MPG from
    make_demonstrations on the preset's goal grid, so the script does that (docs/cli.md: what else to match)."""
    from lfdpso_pin import MPG, LfdPsoPlanner, make_demonstrations
    from lfdpso_pin.demonstrations import goal_grid
    from lfdpso_pin.robot import PAPER_HOME

    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot, goal_grid(robot))
    obstacles = np.array([OBST[1:5], OBST[6:10]], dtype=float)
    start = np.asarray(PAPER_HOME) + [0.05, -0.05, 0.05]
    api = LfdPsoPlanner(robot, MPG().fit(demos.queries, demos), obstacles, space="joint").plan(
        np.array(QUERY, dtype=float), start=start, seed=3
    )
    out = tmp_path / "cli.npz"
    starts = [repr(float(v)) for v in start]
    r = run("plan", "--query", *QUERY, *OBST, "--start", *starts, "--space", "joint", "--seed", "3", "--out", str(out))
    assert r.returncode == 0, r.stderr
    cli = Plan.load(out, robot)
    assert api.report.result_stage == "polish" and api.report.fitness.final < api.report.fitness.initial  # not the LfD
    for k in ("t", "q", "ee", "q_lfd", "ee_lfd"):
        a, b = getattr(api, k), getattr(cli, k)
        assert a.dtype == b.dtype and np.array_equal(a, b), f"{k} differs by {np.abs(a - b).max():.3g}"
    assert cli.report.fitness == api.report.fitness and cli.success and api.success


@pytest.mark.parametrize(
    "args, message",
    [
        # A bad tolerance is refused as one: it made the goal "unreachable ... 0 mm away" (#34.6).
        (["--position-tol", "-1"], "--position-tol must be > 0, got -1.0"),
        (["--position-tol", "nan"], "--position-tol must be finite, got nan"),
        # Named as the user gave it, not as the internal orientation_weight = position_tol / orientation_tol.
        (["--orientation-tol", "-1"], "--orientation-tol must be > 0, got -1.0"),
        (["--orientation-tol", "0"], "--orientation-tol must be > 0, got 0.0"),
        # --home of a URDF robot, not the robot's q_ref (#34.6).
        (
            ["--robot", str(PAPER_ARM_URDF), "--ee-frame", "end_effector", "--home", "9", "0", "0"],
            r"--home\[0\] = 9 is",
        ),
        (["--robot", str(PAPER_ARM_URDF), "--ee-frame", "end_effector", "--home", "0", "0"], "--home must have shape"),
        (
            ["--robot", str(PAPER_ARM_URDF), "--ee-frame", "end_effector", "--home", "nan", "0", "0"],
            r"home\[0\] = nan",  # PlanSettings' check, under the JSONL key, as for every setting
        ),
    ],
)
def test_plan_options_are_named_in_their_errors(tmp_path, capsys, args, message):
    code = main(["plan", "--query", *QUERY, *OBST, "--no-progress", "--out", str(tmp_path / "p.npz"), *args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and re.search(message, err), err
    assert "unreachable" not in err and "orientation_weight" not in err and "q_ref" not in err, err
    assert not (tmp_path / "p.npz").exists()


@pytest.fixture(scope="module")
def varied_recordings(tmp_path_factory):
    """Recordings whose shapes vary: each joint bulges by up to 0.15 rad mid-motion, at random."""
    return write_recordings(tmp_path_factory.mktemp("varied"), bulge=0.15)


def test_fit_auto_keeps_the_generalizer_with_the_smaller_leave_one_out_error(tmp_path, varied_recordings):
    from lfdpso_pin.generalization import MPG

    loo = {}
    for method in ("mpg", "rtg", "auto"):
        out = tmp_path / f"{method}.npz"
        r = run("fit", "--robot", "paper-arm", "--demos", *varied_recordings, "--method", method, "--out", str(out))
        assert r.returncode == 0, r.stderr
        loo[method] = float(re.search(r"leave-one-out goal error: median ([\d.e+-]+) mm", r.stdout)[1])
        if method == "mpg":  # MPG generalizes the bulges badly: the warning says so and what to try
            warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
            assert len(warn) == 1 and "exceeds 5 mm" in warn[0] and "--method rtg" in warn[0], r.stderr
    assert loo["rtg"] < loo["mpg"] / 3 and loo["mpg"] > 5
    assert loo["auto"] == loo["rtg"] and "RTG" in r.stdout.splitlines()[0]
    assert type(MPG.load(tmp_path / "auto.npz")).__name__ == "RTG"
    assert not [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]  # auto's choice is good


def test_summary_says_more_waypoints_would_help_when_only_sub_steps_touch():
    from types import SimpleNamespace

    from lfdpso_pin import PlanReport
    from lfdpso_pin.cli import summary

    report = {
        "space": "joint",
        "arm_collision_free": False,
        "arm_colliding_waypoints": 0,
        "arm_colliding_substeps": 7,
        "arm_min_distance_m": -0.0032,
        "fitness_initial": 30.0,
        "fitness_final": 20.0,
        "result_stage": "polish",
        "goal_error_m": 1e-4,
        "wall_time_s": 0.1,
    }
    plan = SimpleNamespace(
        report=PlanReport.from_dict(report),
        collision_free=False,
        success=False,
        failures=["whole arm in contact"],
        t=np.zeros(50),
    )
    verdict = summary(plan).splitlines()[1]  # the line after the verdict of success
    assert "0 of 50 waypoints and 7 sub-steps in contact (min distance -3.2 mm)" in verdict
    assert "more waypoints would help" in verdict and "--samples 150" in verdict
    # a waypoint touches: more of them would not be the remedy
    plan.report = PlanReport.from_dict({**report, "arm_colliding_waypoints": 2})
    assert "more waypoints" not in summary(plan)


def test_fit_samples_auto_chooses_the_count_from_the_motion(tmp_path, varied_recordings):
    from lfdpso_pin import load_robot
    from lfdpso_pin.demonstrations import load_demonstrations
    from lfdpso_pin.generalization import MPG
    from lfdpso_pin.sampling import sample_count

    out = tmp_path / "auto.npz"
    r = run(
        "fit",
        "--robot",
        "paper-arm",
        "--demos",
        *varied_recordings,
        "--samples",
        "auto",
        "--method",
        "mpg",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    n = int(re.search(r"--samples auto: (\d+) samples, so that no link point moves more than 20 mm", r.stdout)[1])
    robot = load_robot("paper-arm")
    assert n == sample_count(robot, load_demonstrations(varied_recordings, robot)) == MPG.load(out).n_samples_
    bad = run("fit", "--robot", "paper-arm", "--demos", *varied_recordings, "--samples", "many", "--out", str(out))
    assert bad.returncode == 2 and "expected a whole number or 'auto'" in bad.stderr


# ---------------------------------------------------------------- react (#33.5)
REACT = ["react", "--robot", "paper-arm", "--goal", *QUERY, "--duration", "4.5"]  # the timed LfD takes 3.5 s


@pytest.mark.parametrize(
    "args, message",
    [
        (["--moving-obstacle", "0.3", "0.3", "0.3", "0.02", "0", "0"], "7 or 8 numbers"),
        (["--moving-obstacle", *"0.3 0.3 0.3 0.02 0 0 0 1 2".split()], "7 or 8 numbers"),
        (["--moving-obstacle", *"0.3 0.3 0.3 -0.02 0 0 0".split()], "radius"),
        (["--moving-obstacle", *"0.3 0.3 0.3 0.02 0 0 0 -1".split()], "A_MAX"),
        (["--moving-obstacle", *"0.3 0.3 0.3 0.02 1e300 0 0".split()], "speed"),
        (["--moving-obstacle", *"0.3 0.3 0.3 0.02 0 0 0".split(), "--rate", "0"], "--rate"),
        (["--moving-obstacle", *"0.3 0.3 0.3 0.02 0 0 0".split(), "--duration", "nan"], "--duration"),
        ([], "give at least one --moving-obstacle"),
    ],
)
def test_react_bad_input_exits_2_with_one_line_before_learning(capsys, monkeypatch, args, message):
    import lfdpso_pin.app.build as build

    monkeypatch.setattr(build, "learn", lambda *a, **k: pytest.fail("learned before checking the input"))
    code = main([*REACT, *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert message.lower() in err[0].lower(), err[0]


def test_react_runs_an_episode_and_exits_by_its_independent_verdict(tmp_path, capsys):
    # A sphere far off the motion: the arm reaches its goal clear (exit 0), and the page is written.
    page = tmp_path / "episode.html"
    code = main([*REACT, "--moving-obstacle", *"0.3 0.3 0.3 0.02 -0.05 0 0 0.5".split(), "--html", str(page)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "clear:" in out and "goal reached at" in out and "update latency p95" in out, out
    assert page.stat().st_size > 1000
    # A static sphere centred on the goal point: reaching it would mean entering it, so the episode either
    # collides or does not reach, whatever the planner does: exit 1, said in words.
    code = main([*REACT, "--moving-obstacle", *"0.3 0.3 0.3 0.02 0 0 0".split(), "--obstacle", *QUERY, "0.03"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "COLLIDED" in out or "goal NOT reached" in out, out
