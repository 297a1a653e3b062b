"""Tests of lfdpso_pin.generalization (MPG, RTG) on a synthetic, analytic reaching task.

The demonstrations are min-jerk joint trajectories from a home pose to the inverse kinematics
of goal points on the paper's 3 x 5 x 5 grid, for an analytic arm (base yaw + 2-link planar arm,
links 0.1 m) whose IK and FK are written out here: the references are independent of the code.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor

from lfdpso_pin.demonstrations import Demonstrations
from lfdpso_pin.errors import ExtrapolationWarning, LfdPsoError
from lfdpso_pin.generalization import MPG, RTG

L1 = L2 = 0.10
HOME = np.array([0.0, 1.2, -1.6])
T = np.linspace(0.0, 0.5, 50)
GRID = np.stack(
    np.meshgrid([0.12, 0.14, 0.16], np.linspace(-0.04, 0.04, 5), np.linspace(-0.04, 0.04, 5), indexing="ij"), axis=-1
).reshape(-1, 3)
# Held out: the centre of every grid cell, and random points in the box.
CENTRES = np.stack(
    np.meshgrid([0.13, 0.15], [-0.03, -0.01, 0.01, 0.03], [-0.03, -0.01, 0.01, 0.03], indexing="ij"), axis=-1
).reshape(-1, 3)
RANDOM = np.random.default_rng(0).uniform([0.12, -0.04, -0.04], [0.16, 0.04, 0.04], (50, 3))
HELD_OUT = np.vstack([CENTRES, RANDOM])


def ik(p):
    p = np.atleast_2d(p)
    x, y, z = p.T
    r = np.hypot(x, y)
    q3 = -np.arccos((r**2 + z**2 - L1**2 - L2**2) / (2 * L1 * L2))
    q2 = np.arctan2(z, r) - np.arctan2(L2 * np.sin(q3), L1 + L2 * np.cos(q3))
    return np.stack([np.arctan2(y, x), q2, q3], axis=-1)


def fk(q):
    q = np.atleast_2d(q)
    r = L1 * np.cos(q[:, 1]) + L2 * np.cos(q[:, 1] + q[:, 2])
    z = L1 * np.sin(q[:, 1]) + L2 * np.sin(q[:, 1] + q[:, 2])
    return np.stack([r * np.cos(q[:, 0]), r * np.sin(q[:, 0]), z], axis=-1)


def min_jerk(q0, q1, t=T):
    """(M, N, nq) positions, velocities, accelerations from q0 (M, nq) to q1 (M, nq)."""
    dur = t[-1] - t[0]
    u = ((t - t[0]) / dur)[:, None]
    d = (q1 - q0)[:, None, :]
    q0 = q0[:, None, :]
    return (
        q0 + d * (10 * u**3 - 15 * u**4 + 6 * u**5),
        d * (30 * u**2 - 60 * u**3 + 30 * u**4) / dur,
        d * (60 * u - 180 * u**2 + 120 * u**3) / dur**2,
    )


def demos_for(goals, home=HOME):
    q1 = ik(goals)
    return min_jerk(np.broadcast_to(home, q1.shape), q1)


@pytest.fixture(scope="module")
def data():
    q, qd, qdd = demos_for(GRID)
    return q, qd, qdd


@pytest.fixture(scope="module")
def mpg(data):
    q, qd, qdd = data
    return MPG().fit(None, Demonstrations(GRID.copy(), T, q, qd, qdd))


@pytest.fixture(scope="module")
def rtg(data):
    return RTG().fit(GRID, data[0], T)  # positions only: derivatives by the DMP


def test_self_consistency_check_of_the_synthetic_arm():
    np.testing.assert_allclose(fk(ik(HELD_OUT)), HELD_OUT, atol=1e-15)


def test_constant_outputs_are_exact(mpg):
    assert mpg.constant_[mpg.n_joints_ * 20]  # tau
    assert np.all(mpg.constant_[-3:])  # the common start
    t, q = mpg.predict(CENTRES[5])
    assert t[-1] == 0.5 and t.shape == (50,)
    assert np.array_equal(q[0], HOME)
    p = mpg.predict_params(CENTRES[5])
    assert p["tau"] == 0.5 and p["weights"].shape == (3, 20) and p["goal"].shape == (3,)


def test_reproduces_training_demos(mpg, data):
    q = data[0]
    _, pred = mpg.predict_batch(GRID)
    # The rollout of each demo's own DMP parameters: what the GPR should return at its query.
    p = mpg.dmp_.fit_batch(T, q, data[1], data[2])
    _, own = mpg.dmp_.rollout(50, weights=p["weights"], tau=p["tau"], goal=p["goal"], y0=p["y0"])
    assert np.abs(pred - own).max() < 1e-4  # measured 2.3e-5 rad
    assert np.abs(pred - q).max() < 1e-3  # DMP fit error included; measured 2.3e-4 rad
    np.testing.assert_allclose(mpg.predict_params(GRID[10])["goal"], q[10, -1], atol=1e-4)


def test_mpg_interpolates_between_grid_points(mpg):
    _, pred = mpg.predict_batch(HELD_OUT)
    truth = ik(HELD_OUT)
    ref, _, _ = min_jerk(np.broadcast_to(HOME, truth.shape), truth)
    assert np.abs(pred - ref).max() < 3e-3  # whole trajectory; measured 1.3e-3 rad
    ee = np.linalg.norm(fk(pred[:, -1]) - HELD_OUT, axis=1)
    assert ee.max() < 0.3e-3  # measured 0.14 mm
    assert np.all(pred[:, 0] == HOME)


def test_predict_batch_equals_predict(mpg):
    t, q = mpg.predict_batch(HELD_OUT[:5])
    assert t.shape == (5, 50) and q.shape == (5, 50, 3)
    for k in range(5):
        tk, qk = mpg.predict(HELD_OUT[k])
        np.testing.assert_allclose(tk, t[k], rtol=0, atol=1e-15)
        # Not bit-equal: the nearly noise-free GPR weights (alpha_) are large and cancel, so a
        # (1, M) and a (5, M) matrix product round differently, by ~1e-8 rad.
        np.testing.assert_allclose(qk, q[k], rtol=0, atol=1e-7)


def test_other_start(mpg):
    start = HOME + 0.05
    _, q = mpg.predict(CENTRES[0], y0=start)
    assert np.array_equal(q[0], start)
    assert mpg.predict_params(CENTRES[0], y0=start)["y0"].tolist() == start.tolist()


def test_rtg_uses_gpr_for_tau_and_goal_only(rtg):
    assert rtg.gpr_.y_train_.shape[1] == 3  # the goal; tau and y0 are constant
    _, pred = rtg.predict_batch(HELD_OUT)
    ee = np.linalg.norm(fk(pred[:, -1]) - HELD_OUT, axis=1)
    assert ee.max() < 1e-3  # measured 0.5 mm
    truth = ik(HELD_OUT)
    g = np.array([rtg.predict_params(h)["goal"] for h in HELD_OUT[:8]])
    assert np.abs(g - truth[:8]).max() < 3e-3


def test_lwr_against_brute_force():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(30, 3))
    y = np.sin(x @ rng.normal(size=(3, 4)))
    xq = rng.normal(size=(6, 3))
    got = RTG._lwr(xq, x, y, 0.8)
    for b in range(6):
        sw = np.sqrt(np.exp(-0.5 * np.sum((x - xq[b]) ** 2, axis=1) / 0.8**2))
        design = np.column_stack([np.ones(30), x - xq[b]])
        beta, *_ = np.linalg.lstsq(design * sw[:, None], y * sw[:, None], rcond=None)
        np.testing.assert_allclose(got[b], beta[0], rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("bandwidth", [0.7, 3.0, 100.0])
def test_lwr_reproduces_affine_maps(bandwidth):
    rng = np.random.default_rng(6)
    x = rng.normal(size=(20, 3))
    a, c = rng.normal(size=(3, 2)), rng.normal(size=2)
    xq = rng.normal(size=(4, 3))
    if bandwidth > 10:
        xq = np.vstack([xq, [[8.0, -8.0, 8.0]]])  # far outside: fine once many demos carry weight
    np.testing.assert_allclose(RTG._lwr(xq, x, x @ a + c, bandwidth), xq @ a + c, atol=1e-8)


def test_lwr_tiny_bandwidth_tends_to_nearest_demo():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(20, 3))
    y = rng.normal(size=(20, 2))
    xq = np.vstack([x[3] + 0.01, [[9.0, 9.0, 9.0]]])
    got = RTG._lwr(xq, x, y, 1e-3)
    nearest = np.argmin(np.linalg.norm(x[None] - xq[:, None], axis=2), axis=1)
    assert np.all(np.isfinite(got))
    # Only the nearest demo keeps a weight, so the weighted Gram matrix is rank 1 plus the ridge
    # (1e-10 of its trace) on the slopes: the solve is as ill-conditioned as that ratio, and its
    # rounding (BLAS-dependent) is bounded by cond * eps * |y|. The query [9, 9, 9] lies ~15 away,
    # so cond reaches ~1e10 and a 1e-6 absolute tolerance would test one machine's rounding.
    for b, i in enumerate(nearest):
        diff = x[i] - xq[b]
        design = np.concatenate([[1.0], diff])
        gram = np.outer(design, design)
        ridge = 1e-10 * np.trace(gram) * np.eye(4)
        ridge[0, 0] = 0.0
        tol = 10 * np.linalg.cond(gram + ridge) * np.finfo(float).eps * np.abs(y).max()
        np.testing.assert_allclose(got[b], y[i], rtol=0, atol=tol)


def test_extrapolation_warning(mpg):
    with pytest.warns(ExtrapolationWarning, match=r"0\.01 m"):
        mpg.predict(np.array([0.17, 0.0, 0.0]))
    with pytest.warns(ExtrapolationWarning, match="2 of 3 queries"):
        mpg.predict_batch(np.array([[0.14, 0.0, 0.0], [0.10, 0.0, 0.0], [0.14, 0.05, 0.0]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtrapolationWarning)
        mpg.predict(np.array([0.13, 0.01, -0.01]))
        mpg.predict(np.array([0.16, 0.04, -0.04]))  # a corner of the box
        mpg.predict_batch(HELD_OUT)


@pytest.mark.parametrize("cls", [MPG, RTG])
def test_save_load_identical(cls, mpg, rtg, tmp_path):
    model = mpg if cls is MPG else rtg
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = cls.load(path)
    assert type(loaded) is cls and loaded.get_params() == model.get_params()
    assert loaded.gpr_.optimizer is None
    assert np.array_equal(loaded.gpr_.kernel_.theta, model.gpr_.kernel_.theta)
    for query in HELD_OUT[:4]:
        for a, b in zip(model.predict(query), loaded.predict(query)):
            assert np.array_equal(a, b)
    for a, b in zip(model.predict_batch(HELD_OUT), loaded.predict_batch(HELD_OUT)):
        assert np.array_equal(a, b)
    with np.load(path, allow_pickle=False) as f:  # the file itself is pickle-free
        assert "theta" in f.files and "X_train" in f.files


def test_load_dispatches_and_refuses(mpg, rtg, tmp_path):
    rtg.save(tmp_path / "rtg.npz")
    assert type(MPG.load(tmp_path / "rtg.npz")) is RTG
    mpg.save(tmp_path / "mpg.npz")
    with pytest.raises(LfdPsoError, match="not a RTG"):
        RTG.load(tmp_path / "mpg.npz")
    np.savez(tmp_path / "obj.npz", x=np.array([{"a": 1}], dtype=object))
    with pytest.raises(LfdPsoError, match="object arrays"):
        MPG.load(tmp_path / "obj.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(LfdPsoError, match="not written by"):
        MPG.load(tmp_path / "other.npz")
    with pytest.raises(LfdPsoError, match="no such"):
        MPG.load(tmp_path / "missing.npz")


def test_demos_with_different_starts():
    goals = GRID[::3]
    starts = HOME + 0.2 * np.column_stack([goals[:, 1], goals[:, 2], goals[:, 0] - 0.14])
    q, qd, qdd = min_jerk(starts, ik(goals))
    model = MPG().fit(goals, q, T)
    assert not np.any(model.constant_[-3:])
    _, pred = model.predict(goals[4])
    np.testing.assert_allclose(pred[0], starts[4], atol=1e-4)
    np.testing.assert_allclose(pred, q[4], atol=1e-3)


def test_sklearn_params(mpg):
    assert clone(RTG(bandwidth=0.4, kernel="rbf")).get_params()["bandwidth"] == 0.4
    assert mpg.get_params()["n_basis"] == 20


@pytest.fixture
def no_gpr_fit(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a GPR was fitted before the inputs were checked")

    monkeypatch.setattr(GaussianProcessRegressor, "fit", boom)  # the class every GPR of the estimators is


def test_bad_fit_inputs(data, no_gpr_fit):
    q = data[0]
    cases = [
        (GRID[:0], q[:0], T, "empty"),
        (GRID[:0], [], T, "empty"),
        (GRID[:2], [q[0], q[1, :40]], T, "unequal"),
        (GRID[:1], q[:1], T, "at least 2"),
        (GRID[:-1], q, T, "shape"),
        (GRID, q, None, "t .* required"),
        (GRID, q, T[:-1], "shape"),
        (GRID, q[..., None], T, "shape"),
        (None, q, T, "queries"),
    ]
    nan_q = q.copy()
    nan_q[3, 4, 1] = np.nan
    nan_x = GRID.copy()
    nan_x[2, 0] = np.nan
    cases += [(GRID, nan_q, T, "NaN"), (nan_x, q, T, "NaN"), (GRID, q, T[::-1], "increasing")]
    for queries, demos, t, match in cases:
        model = MPG()
        with pytest.raises(LfdPsoError, match=match):
            model.fit(queries, demos, t)
        assert not hasattr(model, "Y_train_")
    with pytest.raises(LfdPsoError, match="taken from"):
        MPG().fit(None, Demonstrations(GRID.copy(), T, *data), T)
    with pytest.raises(LfdPsoError, match="kernel"):
        MPG(kernel="linear").fit(GRID, q, T)
    with pytest.raises(LfdPsoError, match="bandwidth"):
        RTG(bandwidth=0).fit(GRID, q, T)
    with pytest.raises(LfdPsoError, match="n_basis"):
        MPG(n_basis=0).fit(GRID, q, T)


def test_bad_queries(mpg):
    with pytest.raises(LfdPsoError, match="NaN"):
        mpg.predict(np.array([0.14, np.nan, 0.0]))
    with pytest.raises(LfdPsoError, match="shape"):
        mpg.predict(np.array([[0.14, 0.0, 0.0]]))
    with pytest.raises(LfdPsoError, match="shape"):
        mpg.predict(np.array([0.14, 0.0]))
    with pytest.raises(LfdPsoError, match="shape"):
        mpg.predict_batch(np.array([0.14, 0.0, 0.0]))
    with pytest.raises(LfdPsoError, match="shape"):
        mpg.predict(CENTRES[0], y0=np.zeros(2))
    with pytest.raises(LfdPsoError, match="not fitted"):
        MPG().predict(np.zeros(3))
