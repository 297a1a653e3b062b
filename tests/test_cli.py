"""CLI: outputs in metres, one-line errors with exit code 2, bit-identical plans across processes."""

import subprocess
import sys

import numpy as np
import pytest

from lfdpso_pin import Plan
from lfdpso_pin.cli import main
from lfdpso_pin.robot import PAPER_ARM_URDF, load_robot

# The paper arm's end effector at its home pose, by Pinocchio's FK.
START = [f"{v:.6f}" for v in load_robot("paper-arm").fk(load_robot("paper-arm").q_ref)]
CLI = [sys.executable, "-m", "lfdpso_pin.cli"]
QUERY = ["0.12", "-0.04", "0.04"]
OBST = ["--obstacle", "0.15", "-0.01", "-0.05", "0.04", "--obstacle", "0.10", "-0.02", "-0.14", "0.02"]


def run(*args, cwd=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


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
    assert len(warn) == 1 and "0.01414 m from it" in warn[0], r.stderr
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
    assert plan.report["ee_collision_free"] and not plan.report["arm_collision_free"]
    assert verdict.startswith("NOT collision-free: end effector clear; whole arm NOT clear")
    assert f"{plan.report['arm_colliding_waypoints']} of 50 waypoints" in verdict
    assert "--space joint" in verdict
    # The LfD's eq. (14) fitness; the goal configuration's IK refinement (to ~1e-8 m) moves it by ~0.01.
    eq14 = float(r.stdout.split("eq. (14) fitness (the paper's, cm) ")[1].split(" ->")[0])
    assert eq14 == pytest.approx(11035.65, abs=0.1)


def test_summary_of_a_joint_plan_says_the_whole_arm_is_clear(tmp_path):
    r = run("plan", "--query", *QUERY, *OBST, "--space", "joint", "--no-progress", "--out", str(tmp_path / "p.npz"))
    assert r.returncode == 0, r.stderr
    assert (
        r.stdout.splitlines()[2]
        == "collision-free: end effector clear; whole arm clear at every waypoint and sub-step."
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
