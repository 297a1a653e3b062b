"""Tests of lfdpso_pin.fitness against hand-computed values and brute-force references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.fitness import (
    R_SAFE_PAPER,
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    SphereObstacles,
    Term,
    VelocityLimit,
    paper_fitness,
    paper_weights,
    trajectory,
)

ORIGIN = [[0.0, 0.0, 0.0]]


def _zeros_like(P):
    return np.zeros_like(np.asarray(P, dtype=float))


# --------------------------------------------------------------------------- MinModification


def test_min_modification_hand_values():
    P_mod = np.array(
        [
            [[0, 0], [0.5, -1.0], [-0.25, 2.0], [0, 0]],  # 0.5 + 1 + 0.25 + 2 = 3.75
            [[0, 0], [1.0, 1.0], [0.0, -3.0], [0, 0]],  # 1 + 1 + 0 + 3 = 5
        ]
    )
    P = P_mod + 7.0  # the term must look at P_mod only
    np.testing.assert_array_equal(MinModification()(P, P_mod), [3.75, 5.0])
    # in cm: 3.75 m / 0.01 = 375, 5 m / 0.01 = 500
    np.testing.assert_allclose(MinModification(length_unit=0.01)(P, P_mod), [375.0, 500.0], rtol=1e-12)


def test_length_unit_cm_scales_min_modification_by_100():
    rng = np.random.default_rng(1)
    P_mod = rng.normal(size=(5, 6, 3))
    m = MinModification()(P_mod, P_mod)
    cm = MinModification(length_unit=0.01)(P_mod, P_mod)
    np.testing.assert_allclose(cm, 100.0 * m, rtol=1e-12)


# --------------------------------------------------------------------------- MinAcceleration


def test_min_acceleration_hand_values():
    P = np.array([[[0, 0], [1, 0], [3, 1], [4, 4]]], dtype=float)
    # n=1: P2 - 2 P1 + P0 = (3-2+0, 1-0+0) = (1, 1)   -> 2
    # n=2: P3 - 2 P2 + P1 = (4-6+1, 4-2+0) = (-1, 2)  -> 3
    Z = _zeros_like(P)
    np.testing.assert_array_equal(MinAcceleration()(P, Z), [5.0])  # dt = 1
    np.testing.assert_array_equal(MinAcceleration(dt=0.5)(P, Z), [20.0])  # 5 / 0.25
    np.testing.assert_array_equal(MinAcceleration(length_unit=0.5)(P, Z), [10.0])  # 5 / 0.5


def test_min_acceleration_of_straight_line_is_zero_and_short_paths_give_zero():
    P = np.linspace(0, 1, 7)[None, :, None] * np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(MinAcceleration()(P, _zeros_like(P)), [0.0], atol=1e-15)
    P2 = np.array([[[0.0, 0.0], [1.0, 1.0]]])
    np.testing.assert_array_equal(MinAcceleration()(P2, _zeros_like(P2)), [0.0])


# --------------------------------------------------------------------------- SphereObstacles


def _one_waypoint_batch(points):
    """One particle per point: the point at n=1, endpoints far from the origin."""
    far = [50.0, 50.0, 50.0]
    return np.array([[far, p, far] for p in points], dtype=float)


def test_binary_delta_is_strict_at_r_plus_r_safe():
    # R + R_safe = 1.0 + 0.25 = 1.25, exactly representable
    obs = SphereObstacles(ORIGIN, [1.0], r_safe=0.25, penalty="binary")
    P = _one_waypoint_batch(
        [
            [1.25 - 1e-9, 0.0, 0.0],  # just inside            -> 1
            [1.25, 0.0, 0.0],  # exactly on R + R_safe  -> 0
            [0.75, 1.0, 0.0],  # 0.5625 + 1 = 1.5625 = 1.25^2, on the boundary -> 0
            [1.25 + 1e-9, 0.0, 0.0],  # just outside           -> 0
            [0.0, 3.0, 4.0],  # distance 5             -> 0
            [0.0, 0.0, 0.0],  # at the centre          -> 1
        ]
    )
    np.testing.assert_array_equal(obs(P, _zeros_like(P)), [1.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def test_binary_delta_without_margin_counts_only_inside_radius():
    obs = SphereObstacles(ORIGIN, [0.5], r_safe=0.0, penalty="binary")
    P = _one_waypoint_batch([[0.5, 0.0, 0.0], [0.5 - 1e-9, 0.0, 0.0]])
    np.testing.assert_array_equal(obs(P, _zeros_like(P)), [0.0, 1.0])


def test_binary_counts_per_obstacle_and_per_interior_waypoint():
    # two overlapping unit spheres at x=0 and x=0.5, no margin
    obs = SphereObstacles([[0, 0, 0], [0.5, 0, 0]], [1.0, 1.0], r_safe=0.0, penalty="binary")
    P = np.array(
        [
            [
                [0.25, 0, 0],  # endpoint inside both: not counted
                [0.25, 0, 0],  # inside both      -> 2
                [-0.75, 0, 0],  # d = 0.75 and 1.25 -> 1
                [5.0, 0, 0],  # outside          -> 0
                [0.25, 0, 0],
            ]
        ]
    )  # endpoint: not counted
    np.testing.assert_array_equal(obs(P, _zeros_like(P)), [3.0])


def _report_path():
    return np.array(
        [
            [
                [0.0, 0.0, 0.0],  # n0 endpoint, at centre of obstacle 0
                [0.5, 0.0, 0.0],  # n1
                [0.0, 1.25, 0.0],  # n2
                [3.0, 0.0, 0.0],  # n3 at centre of obstacle 1
                [0.0, 4.0, 0.0],
            ]
        ]
    )  # n4 endpoint


def test_graded_penalty_hand_value_and_endpoints_excluded():
    # obstacle 0 at origin, R = 1, R_safe = 0.5 -> a = 1.5
    obs = SphereObstacles(ORIGIN, [1.0], r_safe=0.5, penalty="depth")
    P = _report_path()
    # n1: 1.5 - 0.5 = 1.0; n2: 1.5 - 1.25 = 0.25; n3: d = 3 -> 0; n0 (1.5 deep) is an endpoint
    np.testing.assert_array_equal(obs(P, _zeros_like(P)), [1.25])
    cm = SphereObstacles(ORIGIN, [1.0], r_safe=0.5, penalty="depth", length_unit=0.5)
    np.testing.assert_array_equal(cm(P, _zeros_like(P)), [2.5])  # 1.25 / 0.5
    # "graded" (the planner's default) adds the count: n1 and n2 inside -> 2
    graded = SphereObstacles(ORIGIN, [1.0], r_safe=0.5, penalty="graded")
    np.testing.assert_array_equal(graded(P, _zeros_like(P)), [2 + 1.25])


def test_two_obstacles_graded_binary_clearance_and_colliding_waypoints():
    obs_kw = dict(centers=[[0, 0, 0], [3, 0, 0]], radii=[1.0, 0.5], r_safe=0.5)
    depth = SphereObstacles(**obs_kw, penalty="depth")
    binary = SphereObstacles(**obs_kw, penalty="binary")
    P = _report_path()
    Z = _zeros_like(P)
    # obstacle 1: a = 0.5 + 0.5 = 1.0; n1 d = 2.5, n2 d = sqrt(9 + 1.5625) = 3.25, n3 d = 0 -> 1.0
    np.testing.assert_array_equal(depth(P, Z), [1.25 + 1.0])
    # obstacle 0: n1, n2 inside 1.5 -> 2; obstacle 1: n3 inside 1.0 -> 1
    np.testing.assert_array_equal(binary(P, Z), [3.0])
    # clearance d - R (no margin), all waypoints
    expected = np.array(
        [
            [
                [0.0 - 1.0, 3.0 - 0.5],
                [0.5 - 1.0, 2.5 - 0.5],
                [1.25 - 1.0, 3.25 - 0.5],
                [3.0 - 1.0, 0.0 - 0.5],
                [4.0 - 1.0, 5.0 - 0.5],
            ]
        ]
    )  # n4: 3-4-5 triangle to obstacle 1
    np.testing.assert_allclose(binary.clearance(P), expected, rtol=0, atol=1e-15)
    assert binary.clearance(P).shape == (1, 5, 2)
    # within R + R_safe, endpoints included: n0 inside obstacle 0; n4 is clear
    np.testing.assert_array_equal(binary.colliding_waypoints(P), [[True, True, True, True, False]])


def test_collision_only_at_start_counts_zero():
    P = np.array([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]])
    for penalty in ("binary", "graded"):
        obs = SphereObstacles(ORIGIN, [1.0], r_safe=0.001, penalty=penalty)
        np.testing.assert_array_equal(obs(P, _zeros_like(P)), [0.0])
        np.testing.assert_array_equal(obs.colliding_waypoints(P), [[True, False, False]])


def test_sphere_terms_match_brute_force_loop():
    rng = np.random.default_rng(7)
    centers = rng.uniform(-1, 1, (4, 3))
    radii = rng.uniform(0.2, 0.6, 4)
    r_safe = 0.05
    P = rng.uniform(-1.5, 1.5, (6, 9, 3))
    ref_bin = np.zeros(6)
    ref_gr = np.zeros(6)
    for s in range(6):
        for n in range(1, 8):
            for o in range(4):
                d = math.dist(P[s, n], centers[o])
                a = radii[o] + r_safe
                ref_bin[s] += d < a
                ref_gr[s] += max(0.0, a - d)
    Z = _zeros_like(P)
    np.testing.assert_array_equal(SphereObstacles(centers, radii, r_safe, penalty="binary")(P, Z), ref_bin)
    np.testing.assert_allclose(
        SphereObstacles(centers, radii, r_safe, penalty="depth", length_unit=0.01)(P, Z), ref_gr / 0.01, rtol=1e-12
    )
    np.testing.assert_allclose(
        SphereObstacles(centers, radii, r_safe, penalty="graded", length_unit=0.01)(P, Z),
        ref_bin + ref_gr / 0.01,
        rtol=1e-12,
    )
    assert ref_bin.sum() > 0  # the random scene really collides


def test_from_array_and_obstacles_roundtrip():
    arr = np.array([[0.1, 0.2, 0.3, 0.05], [0.0, -0.1, 0.2, 0.02]])
    obs = SphereObstacles.from_array(arr, penalty="binary")
    np.testing.assert_array_equal(obs.obstacles, arr)
    assert obs.n_obstacles == 2 and obs.penalty == "binary"


# --------------------------------------------------------------------------- joint / velocity limits


def test_joint_limits_hand_value():
    jl = JointLimits(lower=[-1.0, 0.0], upper=[1.0, 2.0])
    P = np.array(
        [
            [
                [0.0, 1.0],  # inside            -> 0
                [1.5, -0.5],  # 0.5 above, 0.5 below -> 1
                [-2.0, 3.0],
            ]
        ]
    )  # 1 below, 1 above  -> 2
    np.testing.assert_array_equal(jl(P, _zeros_like(P)), [3.0])
    inf = JointLimits(lower=[-np.inf, 0.0], upper=[np.inf, 2.0])  # joint 0 unlimited
    np.testing.assert_array_equal(inf(P, _zeros_like(P)), [0.5 + 1.0])


def test_velocity_limit_hand_value():
    v = VelocityLimit(vmax=1.0)
    P = np.array([[[0.0], [2.0], [2.5]]])  # steps 2, 0.5 -> (2-1) + 0 = 1
    np.testing.assert_array_equal(v(P, _zeros_like(P)), [1.0])
    # dt = 0.5: speeds 4, 1 -> 3 + 0
    np.testing.assert_array_equal(VelocityLimit(vmax=1.0, dt=0.5)(P, _zeros_like(P)), [3.0])
    vv = VelocityLimit(vmax=[1.0, 10.0])
    P2 = np.array([[[0.0, 0.0], [2.0, 5.0], [2.5, 20.0]]])
    # axis 0: steps 2, 0.5 -> 1; axis 1: steps 5, 15 -> 0 + 5
    np.testing.assert_array_equal(vv(P2, _zeros_like(P2)), [6.0])


# --------------------------------------------------------------------------- Fitness


def _paper_lfd():
    # metres; sphere of R = 5 mm at waypoint 1
    P_lfd = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.03, 0.01, 0.0], [0.04, 0.04, 0.0]])
    return P_lfd, np.array([[0.01, 0.0, 0.0]]), np.array([0.005])


def test_zero_modification_fitness_equals_hand_value():
    P_lfd, centers, radii = _paper_lfd()
    # minmod 0
    # minacc: n1 (0.03-0.02+0, 0.01-0+0, 0) -> 0.02 m; n2 (0.04-0.06+0.01, 0.04-0.02+0, 0) -> 0.03 m
    #         0.05 m = 5 cm, times 10 -> 50
    # obsavo binary: n1 at the centre (d = 0 < 0.006) -> 1; n2 d = sqrt(5e-4) > 0.006 -> 0; x1000
    f = paper_fitness(centers, radii)
    P = P_lfd[None]
    Z = np.zeros_like(P)
    np.testing.assert_allclose(f(P, Z), [1050.0], rtol=1e-12)
    bd = f.breakdown(P, Z)
    assert set(bd) == {"minmod", "minacc", "obsavo"}
    np.testing.assert_allclose([bd["minmod"][0], bd["minacc"][0], bd["obsavo"][0]], [0.0, 50.0, 1000.0], rtol=1e-12)
    # depth: penetration 0.006 m = 0.6 cm, times 1000 -> 600; total 650; graded adds the count
    g = paper_fitness(centers, radii, penalty="depth")
    np.testing.assert_allclose(g(P, Z), [650.0], rtol=1e-12)
    np.testing.assert_allclose(paper_fitness(centers, radii, penalty="graded")(P, Z), [1650.0], rtol=1e-12)
    # through the swarm objective, both parameterizations, zero parameters
    for mod in (RawModification(4, 3), RBFModification(4, 3, n_basis=2)):
        obj = f.objective(P_lfd, mod)
        np.testing.assert_allclose(obj(mod.encode_zero()[None]), [1050.0], rtol=1e-12)


def test_breakdown_sums_to_total_and_objective_matches_composition():
    rng = np.random.default_rng(3)
    N, d, S = 12, 3, 8
    P_lfd = np.cumsum(rng.normal(0, 0.01, (N, d)), axis=0)
    f = paper_fitness(P_lfd[[4, 8]] + 0.002, [0.01, 0.008], penalty="graded")
    mod = RBFModification(N, d, n_basis=5)
    X = rng.normal(0, 0.01, (S, mod.n_params))
    P_mod = mod.decode(X)
    P = trajectory(P_lfd, P_mod)
    total = f(P, P_mod)
    assert total.shape == (S,)
    np.testing.assert_allclose(sum(f.breakdown(P, P_mod).values()), total, rtol=1e-12)
    raw = f.breakdown(P, P_mod, weighted=False)
    np.testing.assert_allclose(sum(f.weights[k] * v for k, v in raw.items()), total, rtol=1e-12)
    np.testing.assert_allclose(f.objective(P_lfd, mod)(X), total, rtol=1e-12)
    # batch equals one particle at a time
    np.testing.assert_allclose([f(P[s : s + 1], P_mod[s : s + 1])[0] for s in range(S)], total, rtol=1e-12)


def test_user_terms_value_or_call_override():
    class FirstCoordinate(Term):
        def value(self, P, P_mod):
            return P[:, :, 0].sum(axis=1)

    class CallOnly(Term):
        def __call__(self, P, P_mod):
            return np.full(P.shape[0], 2.0)

    f = Fitness([FirstCoordinate(3.0, "first"), CallOnly(0.5, "const")])
    P = np.array([[[1.0, 9.0], [2.0, 9.0]], [[0.0, 9.0], [-1.0, 9.0]]])
    # particle 0: 3*(1+2) + 0.5*2 = 10; particle 1: 3*(0-1) + 1 = -2
    np.testing.assert_array_equal(f(P, _zeros_like(P)), [10.0, -2.0])
    assert f.names == ["first", "const"] and f["first"].weight == 3.0


def test_zero_weight_term_is_skipped_but_reported():
    f = Fitness([MinModification(0.0), MinAcceleration(1.0)])
    P = np.array([[[0.0], [1.0], [0.0]]])  # n=1: 0 - 2*1 + 0 = -2 -> |acc| = 2
    P_mod = np.array([[[0.0], [1.0], [0.0]]])
    np.testing.assert_array_equal(f(P, P_mod), [2.0])
    np.testing.assert_array_equal(f.breakdown(P, P_mod)["minmod"], [0.0])
    np.testing.assert_array_equal(f.breakdown(P, P_mod, weighted=False)["minmod"], [1.0])


def test_set_weights():
    f = paper_fitness(ORIGIN, [0.1])
    f.set_weights({"obsavo": 5.0})
    assert f.weights == {"minmod": 10.0, "minacc": 10.0, "obsavo": 5.0}
    with pytest.raises(LfdPsoError, match="unknown"):
        f.set_weights({"nope": 1.0})
    with pytest.raises(LfdPsoError):
        f.set_weights({"minmod": 1.0, "minacc": -1.0})
    assert f.weights["minmod"] == 10.0  # nothing changed by the refused call


def test_paper_preset():
    assert paper_weights() == {"minmod": 10.0, "minacc": 10.0, "obsavo": 1000.0}
    assert R_SAFE_PAPER == 0.001
    f = paper_fitness(ORIGIN, [0.1])
    obs = f["obsavo"]
    assert obs.r_safe == 0.001 and obs.penalty == "binary" and obs.weight == 1000.0
    assert f["minacc"].dt == 1.0 and f["minmod"].length_unit == 0.01
    assert paper_fitness(ORIGIN, [0.1], weights={"minacc": 1.0}).weights["minacc"] == 1.0


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "make",
    [
        lambda: MinModification(-1.0),
        lambda: MinAcceleration(-0.5),
        lambda: SphereObstacles(ORIGIN, [0.1], weight=-1000.0),
        lambda: Term(float("nan")),
        lambda: VelocityLimit(1.0, weight=-1.0),
    ],
)
def test_negative_or_nan_weight_raises(make):
    with pytest.raises(LfdPsoError, match="weight"):
        make()


def test_assigning_negative_weight_raises():
    t = MinModification()
    with pytest.raises(LfdPsoError):
        t.weight = -2.0
    assert t.weight == 10.0


def test_zero_and_negative_radius_raise_naming_the_index():
    with pytest.raises(LfdPsoError, match=r"radii\[1\]"):
        SphereObstacles([[0, 0, 0], [1, 0, 0]], [0.1, 0.0])
    with pytest.raises(LfdPsoError, match=r"radii\[0\]"):
        SphereObstacles(ORIGIN, [-0.1])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(centers=[[0, 0, np.nan]], radii=[0.1]),
        dict(centers=[[0, 0, np.inf]], radii=[0.1]),
        dict(centers=[[0, 0, 0]], radii=[0.1, 0.2]),
        dict(centers=[0, 0, 0], radii=[0.1]),
        dict(centers=ORIGIN, radii=[0.1], r_safe=-0.001),
        dict(centers=ORIGIN, radii=[0.1], penalty="soft"),
        dict(centers=ORIGIN, radii=[0.1], length_unit=0.0),
    ],
)
def test_bad_obstacles_raise(kwargs):
    with pytest.raises(LfdPsoError):
        SphereObstacles(**kwargs)


def test_shape_mismatch_and_bad_values_raise():
    f = paper_fitness(ORIGIN, [0.1])
    P = np.zeros((2, 4, 3))
    with pytest.raises(LfdPsoError, match="same shape"):
        f(P, np.zeros((2, 5, 3)))
    with pytest.raises(LfdPsoError, match=r"\(S, N, d\)"):
        f(P[0], P[0])
    bad = P.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(LfdPsoError, match="NaN"):
        f(bad, P)
    with pytest.raises(LfdPsoError, match="dimension 3"):
        f(np.zeros((2, 4, 2)), np.zeros((2, 4, 2)))  # spheres are 3-D
    with pytest.raises(LfdPsoError, match="dimension 2"):
        JointLimits([0, 0], [1, 1])(P, P)
    with pytest.raises(LfdPsoError):
        MinModification()(P, np.zeros((3, 4, 3)))
    with pytest.raises(LfdPsoError, match="same shape"):
        f.breakdown(P, np.zeros((2, 4, 2)))


def test_bad_fitness_construction_raises():
    with pytest.raises(LfdPsoError):
        Fitness([])
    with pytest.raises(LfdPsoError, match="Term"):
        Fitness([lambda P, Pm: P.sum(axis=(1, 2))])
    with pytest.raises(LfdPsoError, match="unique"):
        Fitness([MinModification(), MinModification()])

    class Scalar(Term):
        def value(self, P, P_mod):
            return 1.0

    with pytest.raises(LfdPsoError, match="shape"):
        Fitness([Scalar(1.0, "scalar")])(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)))


def test_bad_limits_raise():
    with pytest.raises(LfdPsoError):
        JointLimits([0.0, 1.0], [1.0, 0.5])
    with pytest.raises(LfdPsoError):
        JointLimits([0.0], [1.0, 2.0])
    with pytest.raises(LfdPsoError):
        VelocityLimit(0.0)
    with pytest.raises(LfdPsoError):
        MinAcceleration(dt=0.0)


# --------------------------------------------------------------------------- parameterizations


@pytest.mark.parametrize(
    "mod",
    [
        RawModification(9, 3),
        RBFModification(9, 3, n_basis=4),
        RBFModification(50, 3),
        RBFModification(20, 2, n_basis=1),
    ],
)
def test_decode_is_exactly_zero_at_both_ends(mod):
    X = np.random.default_rng(0).normal(0, 1.0, (7, mod.n_params))
    P_mod = mod.decode(X)
    assert P_mod.shape == (7, mod.n_waypoints, mod.dim)
    np.testing.assert_array_equal(P_mod[:, 0], 0.0)
    np.testing.assert_array_equal(P_mod[:, -1], 0.0)
    assert np.all(np.abs(P_mod[:, 1:-1]).sum(axis=(1, 2)) > 0)
    np.testing.assert_array_equal(mod.decode(mod.encode_zero()[None]), 0.0)
    assert mod.encode_zero().shape == (mod.n_params,)
    np.testing.assert_array_equal(mod.decode(X[2]), P_mod[2])  # a single vector -> (N, d)


def test_raw_layout_and_fit_inverse():
    mod = RawModification(5, 2)
    assert mod.n_params == 6  # (5 - 2) * 2
    X = np.arange(12.0).reshape(2, 6)
    P_mod = mod.decode(X)
    np.testing.assert_array_equal(P_mod[0], [[0, 0], [0, 1], [2, 3], [4, 5], [0, 0]])
    np.testing.assert_array_equal(P_mod[1], [[0, 0], [6, 7], [8, 9], [10, 11], [0, 0]])
    np.testing.assert_array_equal(mod.fit(P_mod), X)
    np.testing.assert_array_equal(mod.fit(P_mod[1]), X[1])


def _rbf_reference(N, K, width, X, dim):
    """Basis written element by element from the docstring's formula."""
    B = np.zeros((N, K))
    for n in range(1, N - 1):
        s = n / (N - 1)
        for k in range(K):
            c = k / (K - 1)
            B[n, k] = math.exp(-0.5 * ((s - c) / width) ** 2) * math.sin(math.pi * s)
    return np.stack([B @ x.reshape(K, dim) for x in X])


def test_rbf_decode_matches_formula():
    N, K, dim = 11, 4, 3
    mod = RBFModification(N, dim, n_basis=K)
    assert mod.n_params == 12 and mod.basis.shape == (N, K)
    X = np.random.default_rng(5).normal(size=(3, mod.n_params))
    # default width = centre spacing 1/(K-1)
    np.testing.assert_allclose(mod.decode(X), _rbf_reference(N, K, 1 / 3, X, dim), rtol=1e-12, atol=1e-15)
    mod_w = RBFModification(N, dim, n_basis=K, width=0.2)
    np.testing.assert_allclose(mod_w.decode(X), _rbf_reference(N, K, 0.2, X, dim), rtol=1e-12, atol=1e-15)


def test_rbf_fit_is_least_squares_projection():
    N, K, dim = 15, 5, 3
    mod = RBFModification(N, dim, n_basis=K)
    rng = np.random.default_rng(11)
    X = rng.normal(size=(4, mod.n_params))
    # a modification in the span is recovered exactly
    np.testing.assert_allclose(mod.fit(mod.decode(X)), X, rtol=1e-9, atol=1e-9)
    # an arbitrary one: compare with numpy's least squares on the interior waypoints
    target = rng.normal(size=(N, dim))
    ref, *_ = np.linalg.lstsq(mod.basis[1:-1], target[1:-1], rcond=None)
    np.testing.assert_allclose(mod.fit(target), ref.reshape(-1), rtol=1e-9, atol=1e-12)
    assert mod.fit(target[None]).shape == (1, mod.n_params)


def test_parameterization_validation():
    with pytest.raises(LfdPsoError):
        RawModification(2, 3)
    with pytest.raises(LfdPsoError, match="n_basis"):
        RBFModification(6, 3, n_basis=5)  # only 4 interior waypoints
    with pytest.raises(LfdPsoError):
        RBFModification(10, 0)
    mod = RBFModification(10, 3, n_basis=4)
    with pytest.raises(LfdPsoError, match=r"\(S, 12\)"):
        mod.decode(np.zeros((2, 11)))
    with pytest.raises(LfdPsoError):
        mod.decode(np.zeros((2, 3, 12)))
    with pytest.raises(LfdPsoError, match="NaN"):
        mod.decode(np.full((2, 12), np.nan))
    with pytest.raises(LfdPsoError):
        mod.fit(np.zeros((9, 3)))
    with pytest.raises(LfdPsoError):
        RawModification(10, 3).decode(np.zeros(12))
    f = paper_fitness(ORIGIN, [0.1])
    with pytest.raises(LfdPsoError, match="P_lfd"):
        f.objective(np.zeros((9, 3)), mod)
    with pytest.raises(LfdPsoError, match="batch"):
        f.objective(np.zeros((10, 3)), mod)(np.zeros(12))


# --------------------------------------------------------------------------- trajectory


def test_trajectory_keeps_endpoints_and_adds_interior():
    rng = np.random.default_rng(2)
    P_lfd = rng.normal(size=(6, 3))
    mod = RawModification(6, 3)
    X = rng.normal(size=(4, mod.n_params))
    P = trajectory(P_lfd, mod.decode(X))
    assert P.shape == (4, 6, 3)
    np.testing.assert_array_equal(P[:, 0], np.broadcast_to(P_lfd[0], (4, 3)))
    np.testing.assert_array_equal(P[:, -1], np.broadcast_to(P_lfd[-1], (4, 3)))
    np.testing.assert_array_equal(P[:, 1:-1], P_lfd[1:-1] + X.reshape(4, 4, 3))
    np.testing.assert_array_equal(trajectory(P_lfd, np.zeros((6, 3))), P_lfd)


def test_trajectory_validation():
    P_lfd = np.zeros((5, 3))
    with pytest.raises(LfdPsoError, match="zero at the first and last"):
        trajectory(P_lfd, np.ones((2, 5, 3)))
    with pytest.raises(LfdPsoError):
        trajectory(P_lfd, np.zeros((2, 4, 3)))
    with pytest.raises(LfdPsoError):
        trajectory(np.zeros(5), np.zeros((2, 5, 3)))


def test_graded_penalty_is_count_plus_depth():
    """penalty='graded' (the planner's default) adds the binary count and the depth."""
    rng = np.random.default_rng(4)
    P = rng.uniform(-0.1, 0.1, (7, 12, 3))
    centers, radii = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.02]]), np.array([0.05, 0.03])
    terms = {
        p: SphereObstacles(centers, radii, 0.001, penalty=p, length_unit=0.01) for p in ("binary", "graded", "depth")
    }
    Z = np.zeros_like(P)
    graded = terms["graded"](P, Z)
    np.testing.assert_allclose(graded, terms["binary"](P, Z) + terms["depth"](P, Z), rtol=1e-12)
    # one interior waypoint 4.1 cm from the first centre (R + R_safe = 5.1 cm): 1 count + 1.0 cm deep
    Q = np.zeros((1, 3, 3))
    Q[0, 0], Q[0, 2] = [0.2, 0.2, 0.2], [-0.2, 0.2, 0.2]  # endpoints far away (and never counted)
    Q[0, 1] = [0.0, 0.041, 0.0]
    np.testing.assert_allclose(terms["graded"](Q, np.zeros_like(Q)), [1 + 1.0], rtol=1e-9)
