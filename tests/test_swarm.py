"""Tests of lfdpso_pin.swarm: PSO (eq. 4-5, Algorithm 1) and the Gaussian swarm (eq. 6).

References are independent of the optimizer: closed-form optima (sphere, Rosenbrock, a
sphere clipped by a box), and the update rule re-checked by brute force from the positions
and fitness values the optimizer passed to ``fun``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.swarm import PSO, GaussianSwarm, OptimizeResult, _ring_best, _ring_indices

CENTER = 0.5


def sphere(X):
    return np.sum((X - CENTER) ** 2, axis=1)


def rosenbrock(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


class Recorder:
    """Wraps a fitness and keeps copies of every batch it saw and the values it returned."""

    def __init__(self, fun):
        self.fun = fun
        self.X = []
        self.f = []

    def __call__(self, X):
        self.X.append(np.array(X))
        f = self.fun(X)
        self.f.append(np.array(f, dtype=float))
        return f


# --- convergence on closed-form optima -----------------------------------------------


@pytest.mark.parametrize(
    "opt",
    [
        PSO(40, 300, seed=1),
        PSO(40, 300, topology="ring", seed=1),
        GaussianSwarm(50, 300, topology="ring", seed=1),
        GaussianSwarm(100, 300, seed=1),
    ],
    ids=["constriction", "ring", "gauss-ring", "gauss-gbest"],
)
def test_sphere_10d(opt):
    x0 = np.full(10, 3.0)  # optimum at 0.5: 7.9 away, ~2.5 sigma outside the swarm
    sigma = 3.0 if isinstance(opt, GaussianSwarm) else 1.0
    res = opt.minimize(sphere, x0, sigma)
    assert res.fun < 1e-6
    np.testing.assert_allclose(res.x, CENTER, atol=1e-3)
    assert res.history[0] > 1.0


@pytest.mark.parametrize(
    "opt, sigma, tol",
    [
        (PSO(30, 300, seed=2), 0.5, 1e-3),
        (PSO(30, 300, topology="ring", seed=2), 0.5, 1e-2),
        (GaussianSwarm(50, 300, seed=2), 2.0, 1e-2),
    ],
    ids=["constriction", "ring", "gauss"],
)
def test_rosenbrock_2d(opt, sigma, tol):
    res = opt.minimize(rosenbrock, np.array([-1.5, -1.5]), sigma)
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=tol)
    assert res.fun < 1e-3


def test_rosenbrock_5d_constriction():
    res = PSO(100, 1000, seed=0).minimize(rosenbrock, np.full(5, -1.0), 0.5)
    np.testing.assert_allclose(res.x, 1.0, atol=0.2)
    assert res.fun < 0.1


def test_paper_variant_with_clamp_makes_progress():
    # Algorithm 1 (w = 1, c1 = c2 = 2) is only marginally stable; with a clamp it
    # approaches the optimum without the precision of the constricted form.
    res = PSO(40, 300, variant="paper", v_max=0.5, seed=3).minimize(sphere, np.full(10, 3.0), 1.0)
    assert res.history[0] > 30.0
    assert res.fun < 0.5
    np.testing.assert_allclose(res.x, CENTER, atol=0.5)


def test_inertia_variant_sphere():
    res = PSO(40, 300, variant="inertia", seed=4).minimize(sphere, np.full(10, 3.0), 1.0)
    assert res.fun < 1e-4


# --- result bookkeeping --------------------------------------------------------------


@pytest.mark.parametrize(
    "opt",
    [PSO(12, 25, seed=5), PSO(12, 25, topology="ring", seed=5), GaussianSwarm(12, 25, seed=5)],
)
def test_history_and_counts(opt):
    rec = Recorder(rosenbrock)
    res = opt.minimize(rec, np.zeros(3), 0.3)
    assert isinstance(res, OptimizeResult)
    assert res.history.shape == (26,)
    assert res.n_iterations == 25
    assert np.all(np.diff(res.history) <= 0)
    assert res.history[0] >= res.history[-1]
    # fun(x) reproduces the reported value exactly
    assert res.fun == res.history[-1] == rosenbrock(res.x[None])[0]
    # counted independently of the optimizer
    assert len(rec.X) == 26 and all(b.shape == (12, 3) for b in rec.X)
    assert res.n_evaluations == sum(len(b) for b in rec.X) == 12 * 26
    # history[0] is the best of the initial swarm, history[k] the best of batches 0..k
    running = np.minimum.accumulate([f.min() for f in rec.f])
    np.testing.assert_array_equal(res.history, running)
    # and x is a position that was actually evaluated with that value
    all_X = np.concatenate(rec.X)
    all_f = np.concatenate(rec.f)
    k = int(np.argmin(all_f))
    assert all_f[k] == res.fun
    np.testing.assert_array_equal(all_X[k], res.x)


def test_initial_swarm_is_normal_around_x0():
    x0 = np.array([1.0, -2.0, 30.0])
    sigma = np.array([0.1, 1.0, 10.0])
    rec = Recorder(sphere)
    PSO(4000, 1, seed=6).minimize(rec, x0, sigma)
    X0 = rec.X[0]
    se = sigma / np.sqrt(len(X0))
    assert np.all(np.abs(X0.mean(axis=0) - x0) < 5 * se)
    np.testing.assert_allclose(X0.std(axis=0), sigma, rtol=0.05)
    # scalar sigma
    rec = Recorder(sphere)
    GaussianSwarm(4000, 1, seed=6).minimize(rec, x0, 0.5)
    np.testing.assert_allclose(rec.X[0].std(axis=0), 0.5, rtol=0.05)


@pytest.mark.parametrize("cls", [PSO, GaussianSwarm])
def test_seed_reproducible(cls):
    a = cls(15, 30, seed=7).minimize(rosenbrock, np.zeros(4), 0.5)
    opt = cls(15, 30, seed=7)
    b = opt.minimize(rosenbrock, np.zeros(4), 0.5)
    c = opt.minimize(rosenbrock, np.zeros(4), 0.5)  # the same instance again
    d = cls(15, 30, seed=8).minimize(rosenbrock, np.zeros(4), 0.5)
    for r in (b, c):
        np.testing.assert_array_equal(a.x, r.x)
        np.testing.assert_array_equal(a.history, r.history)
        assert a.fun == r.fun
    assert not np.array_equal(a.history, d.history)


def test_topology_changes_the_run():
    g = PSO(15, 30, seed=9).minimize(rosenbrock, np.zeros(4), 0.5)
    r = PSO(15, 30, topology="ring", seed=9).minimize(rosenbrock, np.zeros(4), 0.5)
    assert not np.array_equal(g.history, r.history)
    np.testing.assert_array_equal(g.history[:1], r.history[:1])  # same initial draw


# --- the update rule, re-derived from what fun saw -------------------------------------


def _brute_bests(rec, topology, neighbors):
    """pbest (after each batch) and the neighbourhood best each particle follows, by loops."""
    S = rec.X[0].shape[0]
    P = rec.X[0].copy()
    pf = rec.f[0].copy()
    pbests, lbests = [], []
    for k in range(len(rec.X)):
        if k > 0:
            for s in range(S):
                if rec.f[k][s] < pf[s]:
                    pf[s] = rec.f[k][s]
                    P[s] = rec.X[k][s]
        L = np.empty_like(P)
        for s in range(S):
            if topology == "gbest":
                hood = range(S)
            else:
                hood = [(s + j) % S for j in range(-neighbors, neighbors + 1)]
            j = min(hood, key=lambda q: pf[q])  # first of the row wins ties
            L[s] = P[j]
        pbests.append(P.copy())
        lbests.append(L)
    return pbests, lbests


@pytest.mark.parametrize(
    "kwargs, w_of, c",
    [
        (dict(), lambda k: 0.7298, (1.49618, 1.49618)),
        (dict(variant="paper"), lambda k: 1.0, (2.0, 2.0)),
        (dict(variant="paper", c1=0.5, c2=1.5), lambda k: 1.0, (0.5, 1.5)),
        (dict(variant="inertia", inertia=(0.9, 0.4)), lambda k: 0.9 - 0.5 * (k - 1) / 29, (2.0, 2.0)),
        (dict(variant="inertia", inertia=0.5, c1=1.0, c2=1.0), lambda k: 0.5, (1.0, 1.0)),
        (dict(topology="ring", neighbors=1), lambda k: 0.7298, (1.49618, 1.49618)),
    ],
    ids=["constriction", "paper", "paper-c", "inertia-linear", "inertia-const", "ring"],
)
def test_pso_update_rule(kwargs, w_of, c):
    S, n = 16, 30
    opt = PSO(S, n, seed=10, **kwargs)
    rec = Recorder(rosenbrock)
    opt.minimize(rec, np.zeros(3), 0.5)
    pbests, lbests = _brute_bests(rec, opt.topology, opt.neighbors)
    c1, c2 = c
    V_prev = np.zeros_like(rec.X[0])  # V_0 = 0
    ratios = []
    for k in range(1, n + 1):
        X = rec.X[k - 1]
        V = rec.X[k] - X
        a = V - w_of(k) * V_prev  # = phi1 (pbest - X) + phi2 (lbest - X)
        d1, d2 = pbests[k - 1] - X, lbests[k - 1] - X
        lo = np.minimum(0, c1 * d1) + np.minimum(0, c2 * d2)
        hi = np.maximum(0, c1 * d1) + np.maximum(0, c2 * d2)
        tol = 1e-9 * (1 + np.abs(X) + np.abs(rec.X[k]))
        assert np.all(a >= lo - tol) and np.all(a <= hi + tol), f"iteration {k}"
        # a particle that is its own neighbourhood best but sits elsewhere:
        # a = (phi1 + phi2) d1 componentwise, with phi drawn per dimension
        same = np.all(pbests[k - 1] == lbests[k - 1], axis=1) & np.all(np.abs(d1) > 1e-6, axis=1)
        for s in np.flatnonzero(same):
            ratios.append(a[s] / d1[s])
        V_prev = V
    assert ratios, "no particle was away from its own (neighbourhood-best) personal best"
    r = np.array(ratios)
    assert np.all(r >= -1e-6) and np.all(r <= c1 + c2 + 1e-6)
    assert np.all(np.ptp(r, axis=1) > 0)  # independent draws per dimension


def test_pso_update_rule_with_bounds_zeroes_clipped_velocity():
    S, n, w, c = 16, 30, 0.7298, 1.49618
    lo, hi = np.full(3, -0.3), np.full(3, 0.4)
    rec = Recorder(rosenbrock)  # optimum (1, 1, 1) outside the box: particles hit the walls
    PSO(S, n, seed=19).minimize(rec, np.zeros(3), 0.5, bounds=(lo, hi))
    pbests, lbests = _brute_bests(rec, "gbest", 1)
    V_prev = np.zeros_like(rec.X[0])
    n_clipped = 0
    for k in range(1, n + 1):
        X = rec.X[k - 1]
        V = rec.X[k] - X
        a = V - w * V_prev
        d1, d2 = pbests[k - 1] - X, lbests[k - 1] - X
        lo_a = c * (np.minimum(0, d1) + np.minimum(0, d2))
        hi_a = c * (np.maximum(0, d1) + np.maximum(0, d2))
        tol = 1e-9 * (1 + np.abs(X) + np.abs(rec.X[k]))
        clipped = (rec.X[k] == lo) | (rec.X[k] == hi)
        ok = (a >= lo_a - tol) & (a <= hi_a + tol)
        assert np.all(ok | clipped), f"iteration {k}"  # clipped moves are truncated
        n_clipped += clipped.sum()
        V_prev = np.where(clipped, 0.0, V)  # the velocity of a clipped coordinate is zeroed
    assert n_clipped > 10


class _ConstantUniform(np.random.Generator):
    """A generator whose uniforms are all ``u``: phi1 = c1 u, phi2 = c2 u, deterministic."""

    u = 0.5

    def random(self, size=None, dtype=np.float64, out=None):
        return np.full(size, self.u)


def _reference_pso(X0, f0, fun, n, w, c1, c2, u, lo, hi, v_max, ring_k):
    """Plain-loop PSO, one coordinate at a time, with the documented rules."""
    S, D = X0.shape
    X, V = X0.copy(), np.zeros((S, D))
    P, pf = X0.copy(), np.where(np.isnan(f0), np.inf, f0)
    traj, n_clipped = [X.copy()], 0
    for _ in range(n):
        Xn, Vn = X.copy(), V.copy()
        for s in range(S):
            hood = range(S) if ring_k is None else [(s + j) % S for j in range(-ring_k, ring_k + 1)]
            b = min(hood, key=lambda q: pf[q])
            for d in range(D):
                v = w * V[s, d] + c1 * u * (P[s, d] - X[s, d]) + c2 * u * (P[b, d] - X[s, d])
                if v_max is not None:
                    v = min(max(v, -v_max), v_max)
                x = X[s, d] + v
                if lo is not None and not lo[d] <= x <= hi[d]:
                    x, v = min(max(x, lo[d]), hi[d]), 0.0
                    n_clipped += 1
                Xn[s, d], Vn[s, d] = x, v
        X, V = Xn, Vn
        f = fun(X)
        for s in range(S):
            if f[s] < pf[s]:
                P[s], pf[s] = X[s], f[s]
        traj.append(X.copy())
    return traj, n_clipped


@pytest.mark.parametrize(
    "kwargs, w, c, bounded",
    [
        (dict(), 0.7298, 1.49618, True),
        (dict(topology="ring", neighbors=1, v_max=0.05), 0.7298, 1.49618, True),
        (dict(variant="paper", v_max=0.2), 1.0, 2.0, False),
        (dict(variant="inertia", inertia=0.6, c1=1.2, c2=1.2, topology="ring"), 0.6, 1.2, True),
    ],
    ids=["constriction-bounds", "ring-clamp-bounds", "paper-clamp", "inertia-ring-bounds"],
)
def test_pso_matches_loop_reference_with_fixed_phi(kwargs, w, c, bounded):
    S, D, n = 6, 2, 25
    lo, hi = (np.array([-0.3, -0.2]), np.array([0.4, 0.5])) if bounded else (None, None)
    opt = PSO(S, n, seed=_ConstantUniform(np.random.PCG64(20)), **kwargs)
    rec = Recorder(rosenbrock)  # optimum (1, 1) outside the box
    opt.minimize(rec, np.zeros(D), 0.3, bounds=None if lo is None else (lo, hi))
    ring_k = kwargs.get("neighbors", 2) if kwargs.get("topology") == "ring" else None
    traj, n_clipped = _reference_pso(
        rec.X[0],
        rec.f[0],
        rosenbrock,
        n,
        w,
        c,
        c,
        _ConstantUniform.u,
        lo,
        hi,
        kwargs.get("v_max"),
        ring_k,
    )
    assert len(traj) == len(rec.X)
    for k in range(n + 1):
        np.testing.assert_allclose(rec.X[k], traj[k], rtol=0, atol=1e-12, err_msg=f"batch {k}")
    if bounded:
        assert n_clipped > 5  # the clip-and-zero branch was exercised


@pytest.mark.parametrize("topology", ["gbest", "ring"])
def test_gaussian_update_rule(topology):
    S, n = 10, 30
    opt = GaussianSwarm(S, n, topology=topology, neighbors=2, seed=11)
    rec = Recorder(rosenbrock)
    opt.minimize(rec, np.zeros(3), 0.5)
    pbests, lbests = _brute_bests(rec, topology, 2)
    for k in range(1, n + 1):
        X = rec.X[k - 1]
        V = rec.X[k] - X  # eq. (6): no velocity memory
        d1, d2 = pbests[k - 1] - X, lbests[k - 1] - X
        tol = 1e-9 * (1 + np.abs(X) + np.abs(rec.X[k]))
        pos = (d1 >= 0) & (d2 >= 0)
        neg = (d1 <= 0) & (d2 <= 0)
        assert np.all(V[pos] >= -tol[pos]) and np.all(V[neg] <= tol[neg])
        still = (d1 == 0) & (d2 == 0)
        assert np.all(np.abs(V[still]) <= tol[still])


def test_gaussian_factor_distribution():
    # Two particles: the loser is its own personal best (d1 = 0), so it moves by
    # |n| (gbest - X) with n ~ N(0, 1) drawn per dimension: E|n| = sqrt(2/pi),
    # sd sqrt(1 - 2/pi). The winner has d1 = d2 = 0 and stays put.
    rec = Recorder(lambda X: np.where(X[:, 0] == X[:, 0].min(), 0.0, 1.0))
    GaussianSwarm(2, 1, seed=12).minimize(rec, np.zeros(4000), 1.0)
    X0, X1 = rec.X
    best = int(np.argmin(rec.f[0]))
    other = 1 - best
    factor = (X1[other] - X0[other]) / (X0[best] - X0[other])
    assert np.all(factor >= 0)
    assert abs(factor.mean() - np.sqrt(2 / np.pi)) < 0.04
    assert abs(factor.std() - np.sqrt(1 - 2 / np.pi)) < 0.04
    np.testing.assert_array_equal(X1[best], X0[best])


def test_ring_best_matches_brute_force():
    rng = np.random.default_rng(0)
    for S, k in [(7, 1), (7, 2), (5, 4), (20, 3)]:
        ring = _ring_indices(S, k)
        f = rng.integers(0, 5, S).astype(float)  # many ties
        got = _ring_best(f, ring)
        for s in range(S):
            hood = [(s + j) % S for j in range(-k, k + 1)]
            assert f[got[s]] == min(f[q] for q in hood)
            assert got[s] in hood


# --- constraints ---------------------------------------------------------------------


@pytest.mark.parametrize("opt", [PSO(20, 60, seed=13), GaussianSwarm(20, 60, seed=13)])
def test_bounds_respected_and_constrained_optimum(opt):
    rec = Recorder(lambda X: np.sum((X - 2.0) ** 2, axis=1))  # centre outside the box
    lo, hi = np.array([-1.0, -1.0, -0.5]), np.array([1.0, 1.0, 3.0])
    res = opt.minimize(rec, np.zeros(3), 1.0, bounds=(lo, hi))
    allX = np.concatenate(rec.X)
    assert np.all(allX >= lo) and np.all(allX <= hi)
    # the box-constrained minimizer of a sphere is the clipped centre
    np.testing.assert_allclose(res.x, np.clip(2.0, lo, hi), atol=1e-3)


def test_scalar_and_one_sided_bounds():
    rec = Recorder(sphere)
    PSO(20, 20, seed=14).minimize(rec, np.zeros(4), 2.0, bounds=(-0.25, np.inf))
    allX = np.concatenate(rec.X)
    assert allX.min() >= -0.25


@pytest.mark.parametrize("v_max", [0.05, np.array([0.01, 0.02, 0.5])])
@pytest.mark.parametrize("variant", ["constriction", "paper"])
def test_velocity_clamp(v_max, variant):
    rec = Recorder(sphere)
    PSO(10, 20, variant=variant, v_max=v_max, seed=15).minimize(rec, np.full(3, 4.0), 1.0)
    steps = np.abs(np.diff(np.stack(rec.X), axis=0))
    assert np.all(steps <= np.broadcast_to(v_max, (3,)) * (1 + 1e-9) + 1e-12)
    assert steps.max() > 0.5 * np.min(v_max)  # the clamp is active, not the particles idle


# --- fitness handling ----------------------------------------------------------------


def test_nan_fitness_is_infinite():
    def fun(X):
        f = sphere(X)
        f[X[:, 0] > 0.2] = np.nan  # the unconstrained optimum (0.5) is in the NaN region
        return f

    res = PSO(30, 100, seed=16).minimize(fun, np.zeros(3), 0.1)
    assert np.all(np.isfinite(res.history))
    assert res.x[0] <= 0.2
    np.testing.assert_allclose(res.x, [0.2, 0.5, 0.5], atol=1e-2)


def test_all_nan_fitness():
    res = GaussianSwarm(5, 3, seed=0).minimize(lambda X: np.full(len(X), np.nan), np.zeros(2), 1.0)
    assert res.fun == np.inf and np.all(res.history == np.inf)
    assert res.x.shape == (2,)


@pytest.mark.parametrize(
    "bad",
    [
        lambda X: sphere(X)[:, None],
        lambda X: sphere(X)[:-1],
        lambda X: float(sphere(X).sum()),
        lambda X: X,
        lambda X: "cost",
        lambda X: [None] * len(X),
    ],
    ids=["column", "short", "scalar", "matrix", "string", "objects"],
)
@pytest.mark.parametrize("cls", [PSO, GaussianSwarm])
def test_wrong_fitness_output_raises(cls, bad):
    with pytest.raises(LfdPsoError, match="fun must"):
        cls(6, 3, seed=0).minimize(bad, np.zeros(2), 1.0)


def test_fun_cannot_modify_positions():
    def fun(X):
        X[:] = 0.0
        return sphere(X)

    with pytest.raises(ValueError, match="read-only"):
        PSO(5, 2, seed=0).minimize(fun, np.zeros(2), 1.0)


def test_errors_from_fun_propagate_unchanged():
    class Boom(RuntimeError):
        pass

    def fun(X):
        raise Boom("inside fun")

    with pytest.raises(Boom):
        PSO(5, 2, seed=0).minimize(fun, np.zeros(2), 1.0)


# --- callback and progress -----------------------------------------------------------


def test_callback_sees_every_iteration_and_can_stop():
    seen = []

    def cb(it, x, f):
        seen.append((it, x.copy(), f))
        x[:] = 99.0  # a copy: must not affect the run

    res = PSO(10, 15, seed=17).minimize(rosenbrock, np.zeros(2), 0.5, callback=cb)
    assert [s[0] for s in seen] == list(range(1, 16))
    np.testing.assert_array_equal([s[2] for s in seen], res.history[1:])
    np.testing.assert_array_equal(seen[-1][1], res.x)
    ref = PSO(10, 15, seed=17).minimize(rosenbrock, np.zeros(2), 0.5)
    np.testing.assert_array_equal(ref.history, res.history)

    stop = PSO(10, 15, seed=17).minimize(rosenbrock, np.zeros(2), 0.5, callback=lambda it, x, f: it == 4)
    assert stop.n_iterations == 4
    assert stop.n_evaluations == 10 * 5
    np.testing.assert_array_equal(stop.history, ref.history[:5])


def test_progress_bar(capsys):
    a = GaussianSwarm(8, 5, seed=18).minimize(sphere, np.zeros(2), 1.0, progress=True)
    err = capsys.readouterr().err
    assert "GaussianSwarm" in err and "5/5" in err
    b = GaussianSwarm(8, 5, seed=18).minimize(sphere, np.zeros(2), 1.0)
    np.testing.assert_array_equal(a.history, b.history)
    assert capsys.readouterr().err == ""


# --- validation before work ----------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_particles=1),
        dict(n_particles=0),
        dict(n_particles=2.5),
        dict(n_particles=True),
        dict(iterations=0),
        dict(iterations=-3),
        dict(iterations=np.nan),
        dict(variant="canonical"),
        dict(topology="star"),
        dict(c1=-0.1),
        dict(c2=np.nan),
        dict(c1="a"),
        dict(variant="inertia", inertia=-0.5),
        dict(variant="inertia", inertia=(0.9, -0.4)),
        dict(variant="inertia", inertia=(0.9, 0.5, 0.4)),
        dict(inertia=0.5),  # constriction fixes w
        dict(variant="paper", inertia=0.5),
        dict(topology="ring", neighbors=0),
        dict(v_max=0.0),
        dict(v_max=-1.0),
        dict(v_max=[[1.0]]),
        dict(v_max=np.inf),
        dict(seed="abc"),
    ],
)
def test_pso_bad_settings(kwargs):
    with pytest.raises(LfdPsoError):
        PSO(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [dict(n_particles=1), dict(iterations=0), dict(topology="ring", neighbors=-1), dict(v_max=-1)],
)
def test_gaussian_bad_settings(kwargs):
    with pytest.raises(LfdPsoError):
        GaussianSwarm(**kwargs)


@pytest.mark.parametrize(
    "args, kwargs",
    [
        ((np.array([0.0, np.nan]), 1.0), {}),
        ((np.array([0.0, np.inf]), 1.0), {}),
        ((np.zeros((2, 2)), 1.0), {}),
        ((np.zeros(0), 1.0), {}),
        ((0.0, 1.0), {}),  # x0 must be (D,)
        ((np.zeros(2), 0.0), {}),
        ((np.zeros(2), -1.0), {}),
        ((np.zeros(2), np.nan), {}),
        ((np.zeros(2), np.array([1.0, 0.0])), {}),
        ((np.zeros(2), np.ones(3)), {}),
        ((np.zeros(2), 1.0), dict(bounds=(1.0, -1.0))),
        ((np.zeros(2), 1.0), dict(bounds=(np.zeros(3), np.ones(3)))),
        ((np.zeros(2), 1.0), dict(bounds=(np.nan, 1.0))),
        ((np.zeros(2), 1.0), dict(bounds=(0.5, 1.0))),  # x0 outside
        ((np.zeros(2), 1.0), dict(bounds=1.0)),
        ((np.zeros(2), 1.0), dict(callback="no")),
    ],
)
@pytest.mark.parametrize("cls", [PSO, GaussianSwarm])
def test_bad_problem_raises_before_evaluating(cls, args, kwargs):
    rec = Recorder(sphere)
    with pytest.raises(LfdPsoError):
        cls(5, 3, seed=0).minimize(rec, *args, **kwargs)
    assert rec.X == []


def test_fun_not_callable_and_vmax_dims():
    with pytest.raises(LfdPsoError, match="callable"):
        PSO(5, 3).minimize(np.zeros(3), np.zeros(2), 1.0)
    rec = Recorder(sphere)
    with pytest.raises(LfdPsoError, match="v_max"):
        PSO(5, 3, v_max=np.ones(3)).minimize(rec, np.zeros(2), 1.0)
    assert rec.X == []


def test_repr_and_defaults():
    p = PSO()
    assert (p.n_particles, p.iterations, p.variant, p.topology, p.neighbors) == (100, 200, "constriction", "gbest", 2)
    assert (p.inertia, p.c1, p.c2, p.v_max) == (0.7298, 1.49618, 1.49618, None)
    q = PSO(variant="paper")
    assert (q.inertia, q.c1, q.c2, q.v_max) == (1.0, 2.0, 2.0, None)
    r = PSO(variant="inertia")
    assert r.inertia == (0.9, 0.4)
    assert "PSO(" in repr(p) and "GaussianSwarm(" in repr(GaussianSwarm())
