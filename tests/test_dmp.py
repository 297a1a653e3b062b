"""Tests of lfdpso_pin.dmp against closed forms and an independent ODE solver."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lfdpso_pin.dmp import DMP
from lfdpso_pin.errors import LfdPsoError

Q0 = np.array([0.3, -0.2, 0.5])
Q1 = np.array([1.5, 0.4, -0.7])
T = np.linspace(0.0, 0.5, 50)


def min_jerk(q0, q1, t):
    """Reference min-jerk trajectory, written out here independently of the library."""
    dur = t[-1] - t[0]
    u = ((t - t[0]) / dur)[:, None]
    d = (q1 - q0)[None, :]
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / dur
    sdd = (60 * u - 180 * u**2 + 120 * u**3) / dur**2
    return q0 + d * s, d * sd, d * sdd


def spring_closed_form(y0, g, t, tau, alpha_z):
    """Solution of tau zdot = alpha_z(beta_z(g - y) - z), tau ydot = z, y(0) = y0, z(0) = 0.

    Eliminating z: tau^2 ydd + alpha_z tau yd + alpha_z beta_z (y - g) = 0, characteristic roots
    (-alpha_z +- sqrt(alpha_z^2 - 4 alpha_z beta_z)) / (2 tau): a double root -w, w = alpha_z/(2 tau),
    when alpha_z = 4 beta_z. Then y = g + (A + B t) e^{-wt}; y(0) = y0 gives A = y0 - g and
    yd(0) = 0 gives B = w A.
    """
    w = alpha_z / (2 * tau)
    return g + (y0 - g) * (1 + w * t[:, None]) * np.exp(-w * t[:, None])


def test_preset_is_critically_damped():
    d = DMP()
    assert (d.n_basis, d.alpha_z, d.beta_z, d.alpha_x) == (20, 4.0, 1.0, 0.1)
    # Discriminant of tau^2 l^2 + alpha_z tau l + alpha_z beta_z = 0 is zero.
    assert d.alpha_z**2 - 4 * d.alpha_z * d.beta_z == 0.0


@pytest.mark.parametrize("tau", [0.5, 1.3])
def test_zero_forcing_is_critically_damped_spring(tau):
    d = DMP()
    y0 = np.array([0.3, -0.2, 0.5])
    g = np.array([1.5, 0.4, -0.7])
    t, y = d.rollout(60, weights=np.zeros((3, 20)), tau=tau, goal=g, y0=y0)
    np.testing.assert_allclose(t, np.linspace(0, tau, 60), rtol=0, atol=1e-15)
    np.testing.assert_allclose(y, spring_closed_form(y0, g, t, tau, 4.0), rtol=0, atol=1e-12)


def test_centers_evenly_spaced_in_time():
    d = DMP(n_basis=7, alpha_x=0.3)
    times = -np.log(d.centers_) / 0.3  # phase x = exp(-alpha_x s) inverted
    np.testing.assert_allclose(times, np.linspace(0, 1, 7), atol=1e-14)
    np.testing.assert_allclose(d.widths_[:-1], 1.0 / np.diff(d.centers_) ** 2)


def test_rollout_matches_ode_solver_with_forcing():
    """Random weights and a non-critical spring, against solve_ivp on the original ODE."""
    rng = np.random.default_rng(3)
    d = DMP(n_basis=8, alpha_z=10.0, beta_z=1.5, alpha_x=1.0)
    w = rng.normal(0, 5, (2, 8))
    y0, g, tau = np.array([0.1, -0.4]), np.array([0.9, 0.2]), 0.8
    c = np.exp(-1.0 * np.arange(8) / 7)
    h = np.append(1 / np.diff(c) ** 2, 1 / (c[-1] - c[-2]) ** 2)

    def rhs(_, s):
        y, z, x = s[:2], s[2:4], s[4]
        psi = np.exp(-h * (x - c) ** 2)
        f = w @ psi / psi.sum() * x
        return np.concatenate([z / tau, (10.0 * (1.5 * (g - y) - z) + f) / tau, [-1.0 * x / tau]])

    t_eval = np.linspace(0, tau, 40)
    ref = solve_ivp(
        rhs, (0, tau), np.concatenate([y0, [0, 0], [1.0]]), t_eval=t_eval, method="DOP853", rtol=1e-12, atol=1e-13
    )
    _, y = d.rollout(40, weights=w, tau=tau, goal=g, y0=y0)
    np.testing.assert_allclose(y, ref.y[:2].T, rtol=0, atol=1e-9)


@pytest.mark.parametrize("derivatives", [True, False])
def test_min_jerk_reproduction(derivatives):
    y, yd, ydd = min_jerk(Q0, Q1, T)
    d = DMP()
    d.fit(T, y, yd, ydd) if derivatives else d.fit(T, y)
    t, yr = d.rollout()
    assert d.tau_ == pytest.approx(0.5) and d.n_samples_ == 50
    np.testing.assert_array_equal(d.goal_, y[-1])
    np.testing.assert_allclose(t, T, atol=1e-15)
    assert np.array_equal(yr[0], Q0)
    assert np.abs(yr - y).max() <= 1e-3  # measured: 3.1e-4 rad


def test_min_jerk_reproduction_with_offset_time():
    t = T + 2.0  # a recording that does not start at 0
    y, yd, ydd = min_jerk(Q0, Q1, t)
    d = DMP().fit(t, y, yd, ydd)
    tr, yr = d.rollout()
    np.testing.assert_allclose(tr, T, atol=1e-12)
    assert np.abs(yr - y).max() <= 1e-3


def test_tau_only_stretches_time():
    y, yd, ydd = min_jerk(Q0, Q1, T)
    d = DMP().fit(T, y, yd, ydd)
    t1, y1 = d.rollout()
    t2, y2 = d.rollout(tau=2.0)
    np.testing.assert_allclose(t2, np.linspace(0, 2.0, 50))
    np.testing.assert_allclose(y2, y1, atol=1e-14)


def test_fit_batch_equals_fit():
    rng = np.random.default_rng(0)
    goals = rng.uniform(-1, 1, (4, 3))
    ys = np.stack([min_jerk(Q0, g, T)[0] for g in goals])
    d = DMP()
    p = d.fit_batch(T, ys)
    for k in range(4):
        single = DMP().fit(T, ys[k])
        np.testing.assert_allclose(p["weights"][k], single.weights_, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(p["goal"][k], ys[k, -1])
    assert not hasattr(d, "weights_")


def test_batch_rollout_equals_per_item():
    rng = np.random.default_rng(1)
    b = 5
    w = rng.normal(0, 3, (b, 3, 20))
    tau = rng.uniform(0.3, 1.0, b)
    g = rng.normal(size=(b, 3))
    y0 = rng.normal(size=(b, 3))
    t, y = DMP().rollout(30, weights=w, tau=tau, goal=g, y0=y0)
    assert t.shape == (b, 30) and y.shape == (b, 30, 3)
    for k in range(b):
        tk, yk = DMP().rollout(30, weights=w[k], tau=tau[k], goal=g[k], y0=y0[k])
        np.testing.assert_allclose(t[k], tk, rtol=0, atol=1e-15)
        np.testing.assert_allclose(y[k], yk, rtol=0, atol=1e-12)
    # a shared (unbatched) start and scalar tau broadcast over the batch
    _, ys = DMP().rollout(30, weights=w, tau=0.5, goal=g, y0=y0[0])
    _, y2 = DMP().rollout(30, weights=w[2], tau=0.5, goal=g[2], y0=y0[0])
    np.testing.assert_allclose(ys[2], y2, atol=1e-12)


def test_params_vector_roundtrip():
    y, yd, ydd = min_jerk(Q0, Q1, T)
    d = DMP().fit(T, y, yd, ydd)
    v = d.params_vector()
    assert v.shape == (3 * 20 + 1 + 3,)
    p = d.split_params(v, 3)
    np.testing.assert_array_equal(p["weights"], d.weights_)
    assert p["tau"] == d.tau_
    np.testing.assert_array_equal(p["goal"], d.goal_)
    pb = d.split_params(np.stack([v, v]), 3)
    assert pb["weights"].shape == (2, 3, 20) and pb["tau"].shape == (2,)


@pytest.mark.parametrize(
    "kwargs",
    [dict(n_basis=0), dict(n_basis=2.5), dict(alpha_z=-1), dict(alpha_x=0), dict(substeps=0), dict(beta_z=np.nan)],
)
def test_bad_settings(kwargs):
    with pytest.raises(LfdPsoError):
        DMP(**kwargs)


def test_bad_fit_inputs():
    y, yd, _ = min_jerk(Q0, Q1, T)
    d = DMP()
    with pytest.raises(LfdPsoError, match="at least 3"):
        d.fit(T[:2], y[:2])
    with pytest.raises(LfdPsoError, match="increasing"):
        d.fit(T[::-1], y)
    t_rep = T.copy()
    t_rep[5] = t_rep[4]
    with pytest.raises(LfdPsoError, match="increasing"):
        d.fit(t_rep, y)
    bad = y.copy()
    bad[3, 1] = np.nan
    with pytest.raises(LfdPsoError, match="NaN"):
        d.fit(T, bad)
    with pytest.raises(LfdPsoError, match="shape"):
        d.fit(T[:-1], y)
    with pytest.raises(LfdPsoError, match="shape"):
        d.fit(T, y[:, 0])
    with pytest.raises(LfdPsoError, match="shape"):
        d.fit(T, y, yd[:, :2])
    with pytest.raises(LfdPsoError):
        d.fit(T, np.zeros((50, 0)))
    assert not hasattr(d, "weights_")


def test_bad_rollout_inputs():
    d = DMP()
    with pytest.raises(LfdPsoError, match="not fitted"):
        d.rollout(10)
    w, g = np.zeros((3, 20)), np.zeros(3)
    with pytest.raises(LfdPsoError, match="n is required"):
        d.rollout(weights=w, tau=1.0, goal=g, y0=g)
    with pytest.raises(LfdPsoError):
        d.rollout(1, weights=w, tau=1.0, goal=g, y0=g)
    with pytest.raises(LfdPsoError, match="tau"):
        d.rollout(10, weights=w, tau=0.0, goal=g, y0=g)
    with pytest.raises(LfdPsoError, match="weights"):
        d.rollout(10, weights=np.zeros((3, 19)), tau=1.0, goal=g, y0=g)
    with pytest.raises(LfdPsoError, match="goal"):
        d.rollout(10, weights=w, tau=1.0, goal=np.zeros(2), y0=g)
    with pytest.raises(LfdPsoError, match="batch"):
        d.rollout(10, weights=np.zeros((4, 3, 20)), tau=np.ones(5), goal=g, y0=g)
    with pytest.raises(LfdPsoError, match="NaN"):
        d.rollout(10, weights=w, tau=1.0, goal=np.array([0, np.nan, 0]), y0=g)
