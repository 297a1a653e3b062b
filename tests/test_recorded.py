"""Recorded demonstrations: file loaders, per-demonstration time bases, noise, bad files, fit/--model CLI.

The recordings are written here as a user's script would: minimum-jerk motions of known duration
(written out below, independently of the library's min_jerk) from the home pose to the IK of a
goal, sampled at 50-200 Hz from an arbitrary clock start, optionally with 0.5 mrad Gaussian noise.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin.cli import main
from lfdpso_pin.demonstrations import Demonstrations, dof_names, fit_report, load_demonstrations, read_demonstration
from lfdpso_pin.dmp import DMP
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.generalization import MPG, RTG
from lfdpso_pin.robot import load_robot

ARM = load_robot("paper-arm")
NAMES = dof_names(ARM)
HOME = ARM.q_ref
NOISE = 5e-4  # rad


def duration_law(goal):
    """The durations the demonstrator follows: 1 s near the home, up to 2.5 s farther away."""
    return 1.0 + 1.5 * np.clip((np.linalg.norm(np.asarray(goal) - ARM.fk(HOME), axis=-1) - 0.12) / 0.1, 0, 1)


def reference(q0, q1, T, t):
    """Minimum jerk from q0 at t = 0 to q1 at t = T: q0 + (q1 - q0)(10u^3 - 15u^4 + 6u^5)."""
    u = np.clip(np.asarray(t) / T, 0, 1)[:, None]
    return q0 + (q1 - q0) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def recording(goal, rng, noise=NOISE, rate=None, t0=None):
    """One recording: (t, angles (N, 3)), goal configuration, duration."""
    q1 = ARM.ik(goal, HOME)
    T = float(duration_law(goal))
    rate = rng.uniform(50, 200) if rate is None else rate
    t0 = rng.uniform(0, 1000) if t0 is None else t0
    n = int(np.floor(T * rate)) + 1
    t = np.arange(n) / rate
    t = np.append(t, T) if T - t[-1] > 1e-9 else t  # the recording stops at rest, at T
    q = reference(HOME, q1, T, t) + rng.normal(0, noise, (len(t), 3))
    return t0 + t, q, q1, T


def write_csv(path, t, q, order=(0, 1, 2)):
    header = "t," + ",".join(NAMES[j] for j in order)
    np.savetxt(path, np.column_stack([t, q[:, order]]), delimiter=",", header=header, comments="", fmt="%.9f")
    return path


GOALS = np.random.default_rng(0).uniform([0.12, -0.04, -0.04], [0.16, 0.04, 0.04], (30, 3))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """30 noisy CSV recordings, their goal configurations and durations."""
    folder = tmp_path_factory.mktemp("demos")
    rng = np.random.default_rng(1)
    paths, q_goal, T = [], [], []
    for k, g in enumerate(GOALS):
        t, q, q1, dur = recording(g, rng)
        order = tuple(rng.permutation(3))
        paths.append(write_csv(folder / f"demo_{k:02d}.csv", t, q, order))
        q_goal.append(q1), T.append(dur)
    return paths, np.array(q_goal), np.array(T)


@pytest.fixture(scope="module")
def model(recorded):
    return MPG().fit(None, load_demonstrations(recorded[0], ARM))


# ------------------------------------------------------------------------------- loaders
def test_csv_and_npz_in_any_column_order(tmp_path):
    rng = np.random.default_rng(2)
    t, q, _, _ = recording(GOALS[0], rng, noise=0.0, t0=12.5)
    a = write_csv(tmp_path / "a.csv", t, q, order=(2, 0, 1))
    b = tmp_path / "b.npz"
    np.savez(b, t=t, q=q[:, [1, 2, 0]], joint_names=np.array([NAMES[1], NAMES[2], NAMES[0]]))
    demos = load_demonstrations([a, b], ARM)
    assert demos.per_demo and demos.joint_names == NAMES and demos.ee_frame == ARM.ee_frame
    for tk, qk in zip(demos.t, demos.q):
        np.testing.assert_allclose(tk, t - 12.5, atol=1e-8)  # each time base starts at 0
        np.testing.assert_allclose(qk, q, atol=1e-9)  # CSV written with 9 decimals
    # default query: Pinocchio FK of the end-effector frame at the last sample
    data = ARM.model.createData()
    pin.framesForwardKinematics(ARM.model, data, q[-1])
    np.testing.assert_allclose(demos.queries, [data.oMf[ARM.ee_frame_id].translation] * 2, atol=1e-8)
    np.testing.assert_allclose(demos.durations, [t[-1] - t[0]] * 2, atol=1e-8)


def test_explicit_queries_from_api_and_files(tmp_path):
    rng = np.random.default_rng(3)
    paths = [write_csv(tmp_path / f"{k}.csv", *recording(g, rng)[:2]) for k, g in enumerate(GOALS[:3])]
    np.testing.assert_array_equal(load_demonstrations(paths, ARM, queries=GOALS[:3]).queries, GOALS[:3])
    np.save(tmp_path / "q.npy", GOALS[:3])
    np.testing.assert_array_equal(load_demonstrations(paths, ARM, queries=tmp_path / "q.npy").queries, GOALS[:3])
    np.savetxt(tmp_path / "q.csv", GOALS[:3], delimiter=",", header="x,y,z", comments="", fmt="%.17g")
    np.testing.assert_array_equal(load_demonstrations(paths, ARM, queries=str(tmp_path / "q.csv")).queries, GOALS[:3])
    with pytest.raises(LfdPsoError, match="2 queries for 3 demonstrations"):
        load_demonstrations(paths, ARM, queries=GOALS[:2])


# ------------------------------------------------------------------------ DMPs and tau
def test_dmp_fit_on_positions_any_sample_times():
    """Noise-free min-jerk at irregular times: the rollout follows the reference of known duration."""
    rng = np.random.default_rng(4)
    T = 1.7
    t = np.sort(np.r_[0.0, rng.uniform(0, T, 120), T]) + 3.0
    q1 = np.array([1.0, -0.5, 0.3])
    fit = DMP().fit_positions(t, reference(HOME, HOME + q1, T, t - 3.0))
    assert fit["tau"] == pytest.approx(T, abs=1e-12)
    tt, y = DMP().rollout(400, weights=fit["weights"], tau=fit["tau"], goal=fit["goal"], y0=fit["y0"])
    # 20 Gaussian bases fit min jerk to ~1e-5 of its amplitude (the forcing fit with exact
    # derivatives: ~2e-4); 1e-4 of the 1 rad amplitude leaves room for the basis, not for a bug.
    np.testing.assert_allclose(y, reference(HOME, HOME + q1, T, tt), atol=1e-4)


def test_noise_robustness():
    """0.5 mrad noise: the DMP follows the noise-free motion to well below the noise, and its
    residual is the noise itself (RMS sigma sqrt(1 - p/N) for a least-squares fit of p = 21 per joint)."""
    rng = np.random.default_rng(5)
    for rate, goal in ((50, GOALS[1]), (200, GOALS[2])):
        t, q, q1, T = recording(goal, rng, rate=rate)
        fit = DMP().fit_positions(t, q)
        tt, y = DMP().rollout(300, weights=fit["weights"], tau=fit["tau"], goal=fit["goal"], y0=fit["y0"])
        truth = reference(HOME, q1, T, tt)
        n = len(t)
        rms = np.sqrt(np.mean(fit["residual"] ** 2))
        assert rms == pytest.approx(NOISE * np.sqrt(1 - 21 / n), rel=0.25)
        # The fitted curve averages ~N/21 samples per basis function; 4 sigma of that leaves slack.
        assert np.abs(y - truth).max() < 4 * NOISE * np.sqrt(21 / n) + 1e-4


def test_per_demo_tau_is_learned_and_generalized(recorded, model):
    paths, q_goal, T = recorded
    tau = model.Y_train_[:, model.n_joints_ * model.dmp_.n_basis]
    np.testing.assert_allclose(tau, T, atol=1e-9)  # each recording's own duration, exactly
    assert model.t_ is None and model.n_samples_ == 50 and len(model.fit_error_) == len(paths)
    held_out = np.random.default_rng(6).uniform([0.125, -0.035, -0.035], [0.155, 0.035, 0.035], (20, 3))
    for g in held_out:
        t, q = model.predict(g)
        assert len(t) == 50 and t[0] == 0 and t[-1] == pytest.approx(float(duration_law(g)), rel=0.10)
        ref = reference(HOME, ARM.ik(g, HOME), float(duration_law(g)), t)
        # the whole trajectory against min jerk of the known duration: the noise leaves ~1 mrad in each DMP and
        # the GPR interpolates between demonstrations ~1 cm apart; 20 mrad is an order above both
        assert np.abs(q - ref).max() < 0.02
        assert np.linalg.norm(ARM.fk(q[-1]) - g) < 0.002


def test_leave_one_out_report(recorded, model):
    demos = load_demonstrations(recorded[0], ARM)
    report = fit_report(model, demos, ARM)
    assert report["n_demos"] == 30
    assert np.median(report["loo_goal_error_m"]) < 0.002 and np.median(report["loo_duration_error"]) < 0.10
    # the fit error is mostly the noise: a few sigma, not more; its RMS is the noise (21 parameters per joint
    # fitted to 80-450 samples take 5-25 % of it: sigma sqrt(1 - 21/N))
    assert np.all(report["fit_error_rad"] < 6 * NOISE)
    np.testing.assert_allclose(report["fit_rms_rad"], NOISE * np.sqrt(1 - 21 / report["n_samples"]), rtol=0.2)
    # leave-one-out is the prediction of a model fitted without that demonstration (same kernel)
    k = 7
    keep = np.arange(30) != k
    sub = Demonstrations(
        demos.queries[keep], [demos.t[i] for i in np.flatnonzero(keep)], [demos.q[i] for i in np.flatnonzero(keep)]
    )
    other = MPG().fit(None, sub)
    other._fit_regressors(model._thetas())
    _, q = other.predict(demos.queries[k])
    np.testing.assert_allclose(model.leave_one_out()["y_end"][k], q[-1], atol=1e-12)


@pytest.mark.parametrize("cls", [MPG, RTG])
def test_per_demo_model_save_load_identical(cls, recorded, tmp_path):
    demos = load_demonstrations(recorded[0][:12], ARM)
    m = cls(n_samples=40).fit(None, demos)
    loaded = cls.load(m.save(tmp_path / "m.npz"))
    assert loaded.joint_names_ == NAMES and loaded.ee_frame_ == ARM.ee_frame and loaded.n_samples_ == 40
    for a, b in zip(m.predict_batch(demos.queries[:4]), loaded.predict_batch(demos.queries[:4])):
        assert np.array_equal(a, b)


# ---------------------------------------------------------------------------- bad files
def _csv(tmp_path, text, name="bad.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(n=12, t=None):
    t = np.linspace(0, 1, n) if t is None else t
    return "\n".join(f"{tk},{HOME[0]},{HOME[1]},{HOME[2]}" for tk in t)


BAD = [
    ("t,joint1,joint2\n" + "\n".join(f"{k / 10},0,0" for k in range(12)), r"bad.csv: missing joint column 'joint3'"),
    (
        "t,joint1,joint2,joint3,joint9\n" + "\n".join(f"{k / 10},2.7,-0.4,0.7,0" for k in range(12)),
        r"bad.csv: column 'joint9' \(column 5\) is not a joint of paper-arm",
    ),
    (
        "t,joint1,joint2,joint3\n" + _rows(t=[0, 0.1, 0.2, 0.3, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 1.1]),
        r"bad.csv: line 6: t = 0.3 s does not increase",
    ),
    (
        "t,joint1,joint2,joint3\n" + _rows().replace(",0.75\n", ",nan\n", 1),
        r"bad.csv: line 2, column 'joint3': nan \(NaN or inf\)",
    ),
    ("t,joint1,joint2,joint3\n" + _rows(5), r"bad.csv: 5 samples; a demonstration needs at least 10"),
    (
        "t,joint1,joint2,joint3\n" + _rows() + "\n1.5,2.75,-0.4,3.5",
        r"bad.csv: line 14, column 'joint3': 3.5 is outside "
        r"the joint limits \[0.05, 2.8\]",
    ),
    ("t,joint1,joint2,joint3\n" + _rows() + "\n1.5,2.75,abc,0.7", r"bad.csv: line 14, column 'joint2': 'abc' is not"),
    ("time,joint1,joint2,joint3\n" + _rows(), r"bad.csv: line 1: the header must start with 't'"),
    ("t,joint1,joint2,joint3\n" + _rows() + "\n1.5,2.75,-0.4", r"bad.csv: line 14: 3 values, but the header has 4"),
    ("", r"bad.csv: empty demonstration file"),
]


@pytest.mark.parametrize("text, match", BAD)
def test_bad_csv_one_line_naming_file_and_line(tmp_path, text, match):
    good = write_csv(tmp_path / "good.csv", *recording(GOALS[0], np.random.default_rng(7))[:2])
    with pytest.raises(LfdPsoError, match=match) as exc:
        load_demonstrations([good, _csv(tmp_path, text)], ARM)
    assert "\n" not in str(exc.value)


def test_bad_npz(tmp_path):
    t = np.linspace(0, 1, 12)
    q = np.tile(HOME, (12, 1))
    np.savez(tmp_path / "a.npz", t=t, q=q)
    with pytest.raises(LfdPsoError, match=r"a.npz: missing array\(s\) joint_names"):
        read_demonstration(tmp_path / "a.npz", ARM)
    np.savez(tmp_path / "b.npz", t=t, q=q, joint_names=np.array(NAMES, dtype=object))
    with pytest.raises(LfdPsoError, match="object arrays"):
        read_demonstration(tmp_path / "b.npz", ARM)
    q[4, 1] = -2.5
    np.savez(tmp_path / "c.npz", t=t, q=q, joint_names=np.array(NAMES))
    with pytest.raises(LfdPsoError, match=r"c.npz: sample 4, column 'joint2': -2.5 is outside the joint limits"):
        read_demonstration(tmp_path / "c.npz", ARM)
    with pytest.raises(LfdPsoError, match="unknown demonstration format '.txt'"):
        read_demonstration(_csv(tmp_path, "x", "d.txt"), ARM)
    with pytest.raises(LfdPsoError, match="no such demonstration file"):
        load_demonstrations([tmp_path / "missing.csv"], ARM)


# ---------------------------------------------------------------------------- the CLI
def test_fit_lfd_plan_round_trip(recorded, tmp_path, capsys):
    paths = [str(p) for p in recorded[0]]
    out = tmp_path / "model.npz"
    assert main(["fit", "--robot", "paper-arm", "--demos", *paths, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "30 demonstrations on paper-arm (3 joints)" in text and "leave-one-out goal error: median" in text
    assert "DMP fit error" in text and f"wrote {out}" in text
    query = GOALS[3]
    args = ["--query", *(f"{v:.6f}" for v in query), "--model", str(out)]
    assert main(["lfd", *args, "--out", str(tmp_path / "lfd.npz")]) == 0
    with np.load(tmp_path / "lfd.npz") as f:
        t_ref, q_ref = MPG.load(out).predict(np.round(query, 6))
        assert np.array_equal(f["q"], q_ref) and np.array_equal(f["t"], t_ref)
    assert t_ref[-1] == pytest.approx(float(duration_law(query)), rel=0.1)
    far = ["--obstacle", "0.5", "0.5", "0.5", "0.01"]
    assert (
        main(
            [
                "plan",
                *args,
                *far,
                "--space",
                "joint",
                "--particles",
                "10",
                "--iterations",
                "5",
                "--no-progress",
                "--out",
                str(tmp_path / "plan.npz"),
            ]
        )
        == 0
    )
    lines = capsys.readouterr().out.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith(("SUCCESS", "FAILED")))
    assert lines[head + 1].startswith("collision-free: ")  # the verdict line follows the head line


@pytest.mark.filterwarnings("ignore:The optimal value found")  # 5 demonstrations only
def test_model_refuses_another_robot(recorded, tmp_path, capsys):
    out = tmp_path / "model.npz"
    MPG().fit(None, load_demonstrations(recorded[0][:5], ARM)).save(out)
    code = main(["lfd", "--robot", "panda", "--query", "0.4", "0.0", "0.4", "--model", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "model.npz: the model has 3 joints, the robot 7" in err
    m = MPG.load(out)
    with pytest.raises(LfdPsoError, match="model joint 'joint1' is not on the robot"):
        m.check_joint_names(["a", "joint2", "joint3"])
    with pytest.raises(LfdPsoError, match="joint 0 is 'joint1' in the model but 'joint2' on the robot"):
        m.check_joint_names(["joint2", "joint1", "joint3"])
    with pytest.raises(LfdPsoError, match="positions of frame 'end_effector'"):
        m.check_joint_names(NAMES, "tool0")


def test_fit_bad_file_exits_2_before_fitting(tmp_path, capsys, monkeypatch):
    good = write_csv(tmp_path / "good.csv", *recording(GOALS[0], np.random.default_rng(8))[:2])
    bad = _csv(tmp_path, BAD[0][0])

    def boom(*args, **kwargs):
        raise AssertionError("fitted before the files were checked")

    monkeypatch.setattr(MPG, "fit", boom)
    code = main(["fit", "--robot", "paper-arm", "--demos", str(good), str(bad), "--out", str(tmp_path / "m.npz")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "bad.csv: missing joint column 'joint3'" in err
    assert main(["fit", "--robot", "paper-arm", "--demos", str(good), "--samples", "1"]) == 2
    assert "n_samples must be >= 2" in capsys.readouterr().err


# ------------------------------------------------------------------- continuous joints
def test_continuous_joints_csv_unwrapped_and_npz_cos_sin_agree(tmp_path):
    """The Kinova's continuous joints: a CSV of angles a whole turn away and an npz of (cos, sin)
    configurations read as the same angles, within half a turn of the home."""
    from lfdpso_pin.robot import Robot, example_robot_data_dir

    if not hasattr(Robot, "angles"):
        pytest.skip("this Robot has no continuous-joint support (robot.angles / robot.configuration)")
    share = example_robot_data_dir()
    kinova = Robot.from_urdf(
        share / "example-robot-data/robots/kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        package_dirs=[share],
    )
    names = dof_names(kinova)
    assert kinova.model.nq > kinova.model.nv
    t = np.linspace(0, 1.2, 60)
    home = np.asarray(kinova.q_ref, dtype=float)
    a = home + np.outer(np.sin(t), 0.3 * np.ones(len(names)))
    a[:, 4] = np.maximum(a[:, 4], kinova.lower[4])
    shifted = a + 2 * np.pi * np.isinf(kinova.lower)  # continuous joints one turn up
    order = np.arange(len(names))[::-1]
    np.savetxt(
        tmp_path / "a.csv",
        np.column_stack([t, shifted[:, order]]),
        delimiter=",",
        comments="",
        header="t," + ",".join(names[j] for j in order),
        fmt="%.12f",
    )
    np.savez(tmp_path / "b.npz", t=t, q=kinova.configuration(a), joint_names=np.array(names))
    demos = load_demonstrations([tmp_path / "a.csv", tmp_path / "b.npz"], kinova)
    for q in demos.q:
        np.testing.assert_allclose(q, a, atol=1e-9)
    # the default query is Pinocchio FK of the configuration at the last sample
    data = kinova.model.createData()
    pin.framesForwardKinematics(kinova.model, data, kinova.configuration(a[-1]))
    np.testing.assert_allclose(demos.queries[0], data.oMf[kinova.ee_frame_id].translation, atol=1e-9)


@pytest.mark.filterwarnings("ignore:The optimal value found")  # 6 demonstrations only
def test_fit_cli_with_a_queries_file(recorded, tmp_path, capsys):
    paths = [str(p) for p in recorded[0][:6]]
    queries = np.round(load_demonstrations(paths, ARM).queries, 4)  # explicit queries, here rounded to 0.1 mm
    np.savetxt(tmp_path / "queries.csv", queries, delimiter=",", header="x,y,z", comments="", fmt="%.4f")
    out = tmp_path / "m.npz"
    code = main(
        [
            "fit",
            "--robot",
            "paper-arm",
            "--demos",
            *paths,
            "--queries",
            str(tmp_path / "queries.csv"),
            "--method",
            "rtg",
            "--samples",
            "30",
            "--out",
            str(out),
        ]
    )
    assert code == 0 and "predictions of 30 samples" in capsys.readouterr().out
    model = MPG.load(out)
    assert type(model) is RTG and model.n_samples_ == 30
    np.testing.assert_array_equal(model.X_train_, queries)


def test_fit_positions_and_per_demo_fit_refuse_bad_input():
    dmp = DMP()
    with pytest.raises(LfdPsoError, match="at least 3 strictly increasing"):
        dmp.fit_positions([0.0, 1.0], np.zeros((2, 3)))
    with pytest.raises(LfdPsoError, match="at least 3 strictly increasing"):
        dmp.fit_positions([0.0, 1.0, 1.0], np.zeros((3, 3)))
    with pytest.raises(LfdPsoError, match=r"y must have shape \(4, any\)"):
        dmp.fit_positions(np.arange(4.0), np.zeros((5, 3)))
    t = [np.linspace(0, 1, 20), np.linspace(0, 2, 30)]
    q = [np.zeros((20, 3)), np.zeros((30, 3))]
    with pytest.raises(LfdPsoError, match=r"demos\[1\] must have shape \(30, 3\)"):
        MPG().fit(np.zeros((2, 3)), [q[0], np.zeros((30, 2))], t)
    with pytest.raises(LfdPsoError, match="2 time arrays for 3 demonstrations"):
        MPG().fit(np.zeros((3, 3)), [*q, q[0]], t)
    with pytest.raises(LfdPsoError, match=r"t\[1\] must hold at least 3 strictly increasing"):
        MPG().fit(np.zeros((2, 3)), q, [t[0], t[1][::-1]])
    with pytest.raises(LfdPsoError, match="qd and qdd must be None"):
        Demonstrations(np.zeros((2, 3)), t, q, q, q)
    with pytest.raises(LfdPsoError, match="2 queries but 1 time arrays"):
        Demonstrations(np.zeros((2, 3)), t[:1], q[:1])


def test_csv_from_a_spreadsheet_bom_and_quotes(tmp_path):
    t, q, _, _ = recording(GOALS[0], np.random.default_rng(9), noise=0.0)
    rows = "\n".join(",".join(f"{v:.9f}" for v in row) for row in np.column_stack([t, q]))
    path = tmp_path / "sheet.csv"
    path.write_text('\ufeff"t","joint1","joint2","joint3"\n' + rows + "\n", encoding="utf-8")
    _, angles = read_demonstration(path, ARM)
    np.testing.assert_allclose(angles, q, atol=1e-9)
