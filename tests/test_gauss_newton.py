"""The Gauss-Newton polish: the terms' quadratic models, their banded layout, the solver, the planner.

References are independent of the code under test: dense matrices built entry by entry, finite
differences of the true values, ``numpy.linalg.solve`` on the exact normal equations, Coal distances.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.collision import CollisionScene, Sphere
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.fitness import (
    ArmObstacles,
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    SphereObstacles,
    Term,
)
from lfdpso_pin.optimize.curvature import Curvature
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY
from lfdpso_pin.polish import polish


def _dense(H: Curvature) -> np.ndarray:
    """The matrix, entry by entry from its blocks (the layout's definition, not its code)."""
    N, d = H.n_waypoints, H.dim
    D = np.zeros((N * d, N * d))
    for n in range(N):
        D[n * d : (n + 1) * d, n * d : (n + 1) * d] += H.diag[n]
    for n in range(N - 1):
        D[n * d : (n + 1) * d, (n + 1) * d : (n + 2) * d] += H.off[n]
        D[(n + 1) * d : (n + 2) * d, n * d : (n + 1) * d] += H.off[n].T
    for n in range(N - 2):
        for a in range(d):
            D[n * d + a, (n + 2) * d + a] += H.off2[n, a]
            D[(n + 2) * d + a, n * d + a] += H.off2[n, a]
    return D


def _random_curvature(rng, N=9, d=3, midpoints=True) -> Curvature:
    H = Curvature(N, d)
    H.add_diagonal(rng.random((N, d)))
    H.add_second_difference(rng.random((N - 2, d)))
    n_points = 2 * N - 3 if midpoints else N - 2
    H.add_points(rng.random((n_points, 2)), rng.standard_normal((n_points, 2, d)), midpoints)
    return H


def test_curvature_layout_matches_the_dense_matrix():
    rng = np.random.default_rng(0)
    N, d, K = 9, 3, 4
    H = _random_curvature(rng, N, d)
    D = _dense(H)
    np.testing.assert_allclose(D, D.T, atol=0)
    # second differences, independently: D2 (N-2, N) per dimension
    w = rng.random((N - 2, d))
    H2 = Curvature(N, d)
    H2.add_second_difference(w)
    D2 = np.zeros((N - 2, N))
    for m in range(N - 2):
        D2[m, m : m + 3] = (1.0, -2.0, 1.0)
    want = np.zeros((N * d, N * d))
    for j in range(d):
        want[j::d, j::d] = D2.T @ np.diag(w[:, j]) @ D2
    np.testing.assert_allclose(_dense(H2), want, atol=1e-12)
    x = rng.standard_normal((N, d))
    np.testing.assert_allclose(H.matvec(x).ravel(), D @ x.ravel(), atol=1e-12)
    # banded storage of the interior waypoints, ab[u + i - j, j] = A[i, j]
    ab, u = H.banded(1, N - 1), 2 * d
    A = D[d:-d, d:-d]
    assert np.all(np.triu(A, u + 1) == 0)  # the bandwidth is 2 d
    for j in range(A.shape[0]):
        for i in range(max(0, j - u), j + 1):
            assert ab[u + i - j, j] == A[i, j]
    # projection onto a basis: P = B W, W flattened basis-major; with and without midpoints (full or
    # per-dimension (n, n+1) blocks)
    B = rng.random((N, K))
    M = np.kron(B, np.eye(d))
    for Hm in (H, _random_curvature(rng, N, d, midpoints=False)):
        np.testing.assert_allclose(Hm.project(Curvature.projector(B)), M.T @ _dense(Hm) @ M, atol=1e-12)


def _trajectory(rng, N=10, d=3, scale=0.02):
    P_lfd = np.cumsum(rng.normal(0, scale, (N, d)), axis=0)
    P_mod = np.zeros((N, d))
    P_mod[1:-1] = rng.normal(0, scale, (N - 2, d))
    # a few components near 0, where the smoothed L1 curves most
    P_mod[2, 0] = 1e-4
    return (P_lfd + P_mod)[None], P_mod[None]


@pytest.mark.parametrize("term", [MinModification(10.0, length_unit=0.01), MinAcceleration(10.0, length_unit=0.01)])
def test_l1_models_majorize_the_smoothed_terms(term):
    """The IRLS model v + g.s + s.H s / 2 is >= the smoothed value at P + s, with equality at s = 0."""
    rng = np.random.default_rng(1)
    eps = 1e-3
    P, P_mod = _trajectory(rng)
    v, gP, gM, H = term.quadratic_model(P, P_mod, eps)
    v0, gP0, gM0 = term.value_and_grad(P, P_mod, eps)
    assert v[0] == v0[0]
    g = sum(x for x in (gP, gM) if x is not None)[0]
    # the gradient against central differences of the smoothed value
    h = 1e-7
    for n, j in [(2, 0), (4, 1), (7, 2)]:
        e = np.zeros_like(P)
        e[0, n, j] = h
        fd = (term.value_and_grad(P + e, P_mod + e, eps)[0] - term.value_and_grad(P - e, P_mod - e, eps)[0]) / (2 * h)
        np.testing.assert_allclose(g[n, j], fd[0], rtol=1e-5, atol=1e-6)
    D = _dense(H)

    def gap(s):  # model - true at P + s
        model = v[0] + g.ravel() @ s.ravel() + 0.5 * s.ravel() @ D @ s.ravel()
        return model - term.value_and_grad(P + s, P_mod + s, eps)[0][0]

    for scale in (1e-5, 1e-3, 1e-2, 0.1):
        for _ in range(20):
            s = np.zeros_like(P[0])
            s[1:-1] = rng.normal(0, scale, s[1:-1].shape)
            assert gap(s) >= -1e-9 * max(1.0, v[0])
    # tangent at s = 0: same value and slope, so the gap shrinks with the square of the step
    s = np.zeros_like(P[0])
    s[1:-1] = rng.normal(0, 1e-7, s[1:-1].shape)  # well below eps (1e-3 of the term's unit)
    assert gap(s / 10) == pytest.approx(gap(s) / 100, rel=0.05)


def test_sphere_model_is_the_second_derivative_along_the_normal():
    """Inside the Huber hinge's quadratic start the penetration is linear along the sphere's normal, so
    the Gauss-Newton curvature is the exact second derivative there (finite differences)."""
    c, r = np.array([0.0, 0.0, 0.0]), 0.05
    term = SphereObstacles([c], [r], 0.001, penalty="depth", length_unit=0.01).surrogate(0.005, midpoints=False)
    N = 5
    P = np.zeros((1, N, 3))
    P[0, :, 0] = np.linspace(-0.2, 0.2, N)
    P[0, :, 1] = 0.2
    u = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    P[0, 2] = c + (r + 0.001 + 0.005 - 0.01) * u  # 1 cm inside the surrogate's margin, within its 4 cm start
    v, gP, _, H = term.quadratic_model(P, np.zeros_like(P), 0.0)
    s = np.zeros((N, 3))
    s[2] = u
    h = 1e-4

    def f(t):
        return term.value_and_grad(P + t * s, np.zeros_like(P), 0.0)[0][0]

    second = (f(h) - 2 * f(0.0) + f(-h)) / h**2
    np.testing.assert_allclose(s.ravel() @ _dense(H) @ s.ravel(), second, rtol=1e-5)
    np.testing.assert_allclose(gP[0, 2] @ u, (f(h) - f(-h)) / (2 * h), rtol=1e-6)
    # one Gauss-Newton step of this pair alone lands on the linearized margin: pen - h'/c = 0
    depth = r + 0.006 - np.linalg.norm(P[0, 2] - c)
    assert (gP[0, 2] @ u) / (s.ravel() @ _dense(H) @ s.ravel()) == pytest.approx(-depth, rel=1e-9)


def test_arm_model_is_gauss_newton_on_the_coal_distances(arm):
    """s.H s = sum over penetrating pairs of c (g.s)^2, with g the gradient of Coal's distance by central
    differences and c = h'(pen) / pen from the exact distance."""
    rng = np.random.default_rng(2)
    N = 6
    P = arm.q_ref + np.linspace(0.0, 1.0, N)[None, :, None] * rng.normal(0, 0.3, arm.nq)
    # spheres near the end effector of two waypoints (not concentric with a link: no derivative there),
    # penetrating by less and by more than the hinge's quadratic start (its two regimes)
    ee = arm.fk(P[0, 2]), arm.fk(P[0, 4])
    scene = CollisionScene(arm, [Sphere(ee[0] + [0.02, 0.0, 0.0], 0.06), Sphere(ee[1] + [0.0, 0.0, 0.045], 0.03)])
    buffer = 0.003
    term = ArmObstacles(scene, penalty="depth").surrogate(buffer, midpoints=False)
    width, margin = term.hinge_width, scene.r_safe + buffer
    _, _, _, H = term.quadratic_model(P, np.zeros_like(P), 0.0)
    D = _dense(H)
    hq = 1e-5
    tested, regimes = 0, set()
    for _ in range(5):
        s = np.zeros((N, arm.nq))
        s[1:-1] = rng.normal(0, 1.0, (N - 2, arm.nq))
        want = 0.0
        for n in range(1, N - 1):
            d = scene.distances(P[0, n])
            for o in np.flatnonzero(d < margin):
                pen = margin - d[o]
                slope = min(pen / width, 1.0)
                g = np.array(
                    [
                        (scene.distances(P[0, n] + hq * e)[o] - scene.distances(P[0, n] - hq * e)[o]) / (2 * hq)
                        for e in np.eye(arm.nq)
                    ]
                )
                want += slope / pen * (g @ s[n]) ** 2
                tested += 1
                regimes.add(slope < 1.0)
        np.testing.assert_allclose(s.ravel() @ D @ s.ravel(), want, rtol=2e-3)
    assert tested >= 5 and regimes == {True, False}


class _Quadratic(Term):
    """``(P - T)^T A (P - T) / 2`` with A from a Curvature: its model is exact."""

    def __init__(self, A: Curvature, target):
        super().__init__(1.0, "quadratic")
        self.A, self.target = A, np.asarray(target, dtype=float)

    def value(self, P, P_mod):
        return np.array([0.5 * ((p - self.target) * self.A.matvec(p - self.target)).sum() for p in P])

    def value_and_grad(self, P, P_mod, smooth=0.0):
        return self.value(P, P_mod), np.stack([self.A.matvec(p - self.target) for p in P]), None

    def quadratic_model(self, P, P_mod, smooth=0.0):
        return (*self.value_and_grad(P, P_mod, smooth), self.A)


def _quadratic_problem(rng, N=12, d=3):
    A = _random_curvature(rng, N, d)
    A.add_diagonal(np.full((N, d), 0.1))  # positive definite
    P_lfd = rng.normal(0, 1.0, (N, d))
    target = rng.normal(0, 1.0, (N, d))
    return Fitness([_Quadratic(A, target)]), P_lfd, target, _dense(A)


@pytest.mark.parametrize("param", ["raw", "rbf"])
def test_solver_finds_the_exact_minimizer_of_a_quadratic(param):
    rng = np.random.default_rng(4)
    N, d = 12, 3
    fit, P_lfd, target, D = _quadratic_problem(rng, N, d)
    mod = RawModification(N, d) if param == "raw" else RBFModification(N, d, n_basis=5)
    # x -> P_mod is linear: P_mod = M x; the minimizer solves M^T D M x = M^T D (T - P_lfd)
    M = np.stack([mod.decode(e).ravel() for e in np.eye(mod.n_params)], axis=1)
    r = (target - P_lfd).ravel()
    x_star = np.linalg.solve(M.T @ D @ M, M.T @ D @ r)
    res = polish(fit, P_lfd, mod, np.zeros(mod.n_params), method="gauss-newton", tol=0.0, max_iter=50)
    assert res.stop == "optimizer" and res.accepted
    # A step is accepted only if the value decreases, so the answer is as exact as a value comparison:
    # f - f* = e^T A e / 2 below f's rounding (eps |f|) leaves |e| up to sqrt(2 eps |f| / lambda_min).
    lam_min = np.linalg.eigvalsh(M.T @ D @ M)[0]
    tol = 10.0 * np.sqrt(2.0 * np.finfo(float).eps * max(1.0, res.fun) / lam_min)
    np.testing.assert_allclose(res.x, x_star, rtol=0, atol=tol)
    if param == "raw":  # well conditioned: the damping floor (1e-3 of the diagonal) leaves ~3 digits a step
        assert res.n_iterations <= 8


def test_solver_respects_bounds_at_the_projected_minimizer():
    """A diagonal quadratic in a box: the minimizer is the clipped unconstrained one."""
    rng = np.random.default_rng(5)
    N, d = 10, 2
    A = Curvature(N, d)
    A.add_diagonal(rng.uniform(0.5, 2.0, (N, d)))
    target = rng.normal(0, 1.0, (N, d))
    fit = Fitness([_Quadratic(A, target)])
    mod = RawModification(N, d)
    lo, hi = np.full(mod.n_params, -0.3), np.full(mod.n_params, 0.4)
    res = polish(fit, np.zeros((N, d)), mod, np.zeros(mod.n_params), method="gauss-newton", bounds=(lo, hi), tol=0.0)
    want = np.clip(target[1:-1].ravel(), lo, hi)
    assert np.any(want == lo) and np.any(want == hi)  # both bounds active
    np.testing.assert_allclose(res.x, want, atol=1e-10)


def test_joint_limits_model_lands_on_the_limit():
    term = JointLimits([-1.0, -1.0], [1.0, 1.0])
    P = np.array([[[0.0, 0.0], [1.2, -1.5], [0.0, 0.0]]])
    v, gP, _, H = term.quadratic_model(P, np.zeros_like(P))
    step = -gP[0].ravel() / np.where(np.diag(_dense(H)) > 0, np.diag(_dense(H)), np.inf)
    np.testing.assert_allclose((P[0].ravel() + step)[2:4], [1.0, -1.0])
    assert v[0] == pytest.approx(0.7)


@pytest.fixture(scope="module")
def gn_and_lbfgsb(arm, mpg):
    return {
        m: LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space=space, polish=m).plan(PAPER_QUERY, seed=0)
        for m in ("gauss-newton", "lbfgsb")
        for space in ("joint",)
    }


def test_planner_gauss_newton_plan_is_clear_and_as_good(arm, mpg, gn_and_lbfgsb, coal_clearance):
    gn, lb = gn_and_lbfgsb["gauss-newton"], gn_and_lbfgsb["lbfgsb"]
    assert gn.success and gn.report.planner.polish == "gauss-newton"
    assert coal_clearance(arm, gn.q, PAPER_OBSTACLES, 20) > 0.0
    polish_stage = [s for s in gn.report.stages if s.stage == "polish"][0]
    assert polish_stage.method == "gauss-newton" and polish_stage.accepted
    assert set(polish_stage.stop_phases.values()) <= {"converged", "optimizer", "line_search", "max_iter"}
    # The two methods stop at different points of one basin; on bench_planners' 20 + 20 scenes the
    # ratio of final fitnesses (Gauss-Newton / L-BFGS-B) had median <= 1 and its worst scenes within
    # 30 %, so 10 % on the paper scene says "not worse" without betting on which is better.
    assert gn.report.fitness.final <= 1.1 * lb.report.fitness.final
    # fewer evaluations: the point of the method
    n = {k: sum(s.n_evaluations for s in p.report.stages if s.stage == "polish") for k, p in gn_and_lbfgsb.items()}
    assert n["gauss-newton"] < n["lbfgsb"]
    assert polish_stage.method_phases == {"swarm": "gauss-newton", "raw": "lbfgsb"}


def test_planner_gauss_newton_same_seed_same_plan(arm, mpg, gn_and_lbfgsb):
    again = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint", polish="gauss-newton").plan(PAPER_QUERY, seed=0)
    np.testing.assert_array_equal(again.q, gn_and_lbfgsb["gauss-newton"].q)
    np.testing.assert_array_equal(again.fitness, gn_and_lbfgsb["gauss-newton"].fitness)


def test_gauss_newton_in_cartesian_space_is_clear(arm, mpg):
    plan = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="cartesian", polish="gauss-newton").plan(PAPER_QUERY, seed=0)
    assert plan.report.ee.collision_free and plan.report.result_stage == "polish"


def test_default_polish_is_gauss_newton_in_joint_space_only(arm, mpg):
    assert LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint").polish == "gauss-newton"
    assert LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="cartesian").polish == "lbfgsb"


def test_unknown_polish_method_names_gauss_newton(arm, mpg):
    with pytest.raises(LfdPsoError, match="gauss-newton"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, polish="newton")


@pytest.mark.parametrize("smooth", [0.0, 1e-2])
def test_compiled_smooth_terms_equal_the_numpy_terms(monkeypatch, smooth):
    """The polish's compiled minmod + minacc + joint limits (value, gradient, curvature) against the terms' own
    numpy code (LFDPSO_PIN_KERNELS=0), on a trajectory that breaks limits at some waypoints, raw and RBF."""
    from lfdpso_pin.polish import _Problem

    rng = np.random.default_rng(3)
    N, d = 12, 4
    lower, upper = -np.ones(d), np.ones(d)
    terms = [
        MinModification(10.0, length_unit=0.01),
        MinAcceleration(7.0, length_unit=0.01),
        JointLimits(lower, upper, weight=300.0),
        SphereObstacles(rng.uniform(-1, 1, (3, d)), np.full(3, 0.4), weight=1000.0),
    ]
    P_lfd = rng.uniform(-1.1, 1.1, (N, d))
    for mod in (RawModification(N, d), RBFModification(N, d, n_basis=5)):
        x = rng.normal(scale=0.2, size=mod.n_params)
        out = {}
        for flag in ("1", "0"):
            monkeypatch.setenv("LFDPSO_PIN_KERNELS", flag)
            prob = _Problem(Fitness(terms), P_lfd, mod, smooth, 0.01, 1e-3, 3, True)
            assert (prob.smooth_terms is None) == (flag == "0")
            out[flag] = (prob(x), prob.model(x))
        (f1, g1), (m1, mg1, H1) = out["1"]
        (f0, g0), (m0, mg0, H0) = out["0"]
        assert np.isclose(f1, f0, rtol=1e-13) and np.isclose(m1, m0, rtol=1e-13) and np.isclose(f1, m1, rtol=1e-13)
        scale = np.abs(g0).max()
        np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(mg1, mg0, rtol=0, atol=1e-13 * scale)
        D1, D0 = _dense(H1), _dense(H0)
        np.testing.assert_allclose(D1, D0, rtol=0, atol=1e-13 * np.abs(D0).max())
        assert (np.abs(D0) > 0).sum() > (N * d if smooth > 0 else 0)  # the curvature is not trivially empty


@pytest.mark.parametrize("midpoints", [False, True])
def test_compiled_hinge_equals_the_numpy_hinge(arm, midpoints):
    """ArmObstacles' compiled hinge (value, gradient, Gauss-Newton curvature) against its numpy code: the value
    to the bit (numpy sums the same hinge values), the rest to rounding; penetrations in both of the hinge's
    regimes, a batch for the gradient and one trajectory for the curvature."""
    rng = np.random.default_rng(4)
    N = 7
    P = arm.q_ref + np.linspace(0.0, 1.0, N)[None, :, None] * rng.normal(0, 0.3, (3, 1, arm.nq))
    P[:, 0], P[:, -1] = P[0, 0], P[0, -1]
    ee = arm.fk(P[0, 2]), arm.fk(P[0, 4])
    scene = CollisionScene(arm, [Sphere(ee[0] + [0.02, 0.0, 0.0], 0.06), Sphere(ee[1] + [0.0, 0.0, 0.045], 0.03)])
    for graded in (False, True):
        base = ArmObstacles(scene, penalty="graded" if graded else "depth")
        sur = base.surrogate(0.003, midpoints=midpoints)
        for term in (base, sur):
            out = {}
            for flag in (True, False):
                term.compiled_hinge = flag
                v, g, _ = term.value_and_grad(P, P - P[0])
                qv, qg, _, H = term.quadratic_model(P[:1], P[:1] - P[0], 0.0)
                out[flag] = v, g, qv, qg, _dense(H), term.last_max_depth
            (v1, g1, qv1, qg1, D1, m1), (v0, g0, qv0, qg0, D0, m0) = out[True], out[False]
            assert v0.max() > 0 and np.abs(D0).max() > 0
            np.testing.assert_array_equal(v1, v0)
            np.testing.assert_array_equal(qv1, qv0)
            np.testing.assert_array_equal(m1, m0)
            np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-12 * np.abs(g0).max())
            np.testing.assert_allclose(qg1, qg0, rtol=0, atol=1e-12 * np.abs(qg0).max())
            np.testing.assert_allclose(D1, D0, rtol=0, atol=1e-12 * np.abs(D0).max())


@pytest.mark.parametrize("param", ["raw", "rbf"])
def test_damped_system_solve_equals_the_dense_reference(param):
    """``_System.solve`` against ``numpy.linalg.solve`` of ``(A + lam diag(A)) s = rhs`` with the fixed parameters'
    rows and columns replaced by the identity (s = 0 there); no mask (None) is the all-False mask, to the bit."""
    from lfdpso_pin.optimize.polish import _System

    rng = np.random.default_rng(7)
    N, d, K = 9, 3, 4
    H = _random_curvature(rng, N, d)
    H.add_diagonal(np.full((N, d), 0.1))  # positive definite
    if param == "raw":
        projector, A = None, _dense(H)[d:-d, d:-d]
    else:
        B = rng.random((N, K))
        projector, A = Curvature.projector(B), np.kron(B, np.eye(d)).T @ _dense(H) @ np.kron(B, np.eye(d))
    system = _System(H, projector)
    rhs, lam = rng.standard_normal(len(A)), 1e-2
    fixed = np.zeros(len(A), dtype=bool)
    fixed[[1, len(A) // 2]] = True
    for mask in (None, fixed):
        M = A + lam * np.diag(np.diag(A))
        b = rhs.copy()
        if mask is not None:
            F = np.flatnonzero(mask)
            M[F, :] = M[:, F] = 0.0
            M[F, F] = 1.0
            b[F] = 0.0
        want = np.linalg.solve(M, b)
        # Both are backward stable: the error is ~ cond(M) eps |s|.
        tol = 100.0 * np.linalg.cond(M) * np.finfo(float).eps * np.abs(want).max()
        got = system.solve(rhs, lam, mask)
        np.testing.assert_allclose(got, want, rtol=0, atol=tol)
        if mask is not None:
            assert np.all(got[mask] == 0.0)
    np.testing.assert_array_equal(system.solve(rhs, lam, None), system.solve(rhs, lam, np.zeros(len(A), dtype=bool)))
