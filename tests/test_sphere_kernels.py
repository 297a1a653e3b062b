"""The compiled point terms of the Cartesian fitness (lfdpso_pin.kernels.spheres) against analytic geometry,
central differences and the terms' numpy code.

Tolerances: the kernel and numpy compute the same distances, hinge and gradient formulas and only sum in another
order, so they agree to a few ulps of the largest summand (1e-13 relative is ~500 ulps). The analytic cases are
exact up to the rounding of one square root (1e-15 relative at these magnitudes, tested at 1e-12). Central
differences of the Huber-smoothed depth (C1, piecewise quadratic: f''' = 0 away from the kinks) with h = 1e-7 m
on values ~1-100 carry rounding ~1e-16 * 100 / 1e-7 = 1e-7, tested at 1e-5 absolute.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfdpso_pin.fitness import HINGE_BUFFERS, Reach, SphereObstacles


def _scene(rng, S=4, N=12):
    """Trajectories (S, N, 3) and two spheres centred near waypoint 3 and the midpoint of segment 7-8, so that
    points are deep inside (the hinge's linear part), barely inside (its quadratic start) and outside."""
    P = np.cumsum(rng.normal(0.0, 0.02, (S, N, 3)), axis=1)
    centers = np.array([P[0, 3] + [0.004, 0.0, 0.0], 0.5 * (P[-1, 7] + P[-1, 8]) + [0.0, 0.003, 0.0]])
    return P, centers, np.array([0.025, 0.018])


def _both(term, P):
    out = {}
    for flag in (True, False):
        term.compiled = flag
        v, g, gm = term.value_and_grad(P, P - P[0])
        assert gm is None
        out[flag] = v, g, getattr(term, "last_max_depth", None)
    return out[True], out[False]


@pytest.mark.parametrize("penalty", ["graded", "depth"])
@pytest.mark.parametrize("midpoints", [False, True])
def test_compiled_sphere_term_equals_its_numpy_code(penalty, midpoints):
    """Value and gradient to rounding, the deepest penetration to the bit, for the term and its polish's
    surrogate (wider margin, Huber hinge, midpoints), in both of the hinge's regimes."""
    rng = np.random.default_rng(7)
    P, centers, radii = _scene(rng)
    base = SphereObstacles(centers, radii, 0.001, penalty=penalty, length_unit=0.01)
    sur = base.surrogate(0.002, midpoints=midpoints)
    assert sur.hinge_width == HINGE_BUFFERS * 0.002 and sur.compiled == base.compiled
    for term in (base, sur):
        (v1, g1, m1), (v0, g0, m0) = _both(term, P)
        assert (v0 > 0).sum() >= 2 and (m0 > term.hinge_width).any()
        if term.hinge_width > 0:
            assert ((m0 > 0) & (m0 < term.hinge_width)).any() or (v0 == 0).any()
        np.testing.assert_allclose(v1, v0, rtol=1e-13, atol=0)
        np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-13 * np.abs(g0).max())
        np.testing.assert_array_equal(m1, m0)
        assert not g1[:, 0].any() or midpoints  # a fixed endpoint moves only through a midpoint


def test_compiled_sphere_term_analytic_point():
    """One interior waypoint at distance d from a sphere's centre along a known direction: the graded value is
    ``1 + (R + R_safe - d) / lu`` and its gradient ``-u / lu``; outside, zero; an endpoint inside counts nothing."""
    c = np.array([0.1, -0.2, 0.3])
    u = np.array([2.0, -1.0, 2.0]) / 3.0
    R, rs, lu, d = 0.05, 0.001, 0.01, 0.03
    P = np.stack([c, c + d * u, c + 0.2 * u])[None]  # the start is inside: endpoints are not counted
    term = SphereObstacles([c], [R], rs, penalty="graded", length_unit=lu)
    assert term.compiled
    v, g, _ = term.value_and_grad(P, P * 0)
    np.testing.assert_allclose(v, [1.0 + (R + rs - d) / lu], rtol=1e-12)
    np.testing.assert_allclose(g[0, 1], -u / lu, rtol=1e-12)
    assert not g[0, [0, 2]].any()
    np.testing.assert_allclose(term.last_max_depth, [R + rs - d], rtol=1e-12)
    far = np.stack([c + 0.2 * u, c + (R + rs) * u * 1.0000001, c + 0.3 * u])[None]
    v, g, _ = term.value_and_grad(far, far * 0)
    assert v[0] == 0.0 and not g.any() and term.last_max_depth[0] == 0.0


def test_compiled_sphere_gradient_matches_central_differences():
    rng = np.random.default_rng(11)
    P, centers, radii = _scene(rng, S=1, N=10)
    term = SphereObstacles(centers, radii, 0.001, penalty="depth", length_unit=0.01).surrogate(0.002)
    assert term.compiled
    v, g, _ = term.value_and_grad(P, P * 0)
    assert v[0] > 0
    h = 1e-7
    fd = np.zeros_like(P)
    for idx in np.ndindex(P.shape):
        e = np.zeros_like(P)
        e[idx] = h
        fd[idx] = (term.value_and_grad(P + e, P * 0)[0][0] - term.value_and_grad(P - e, P * 0)[0][0]) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-5)


def test_compiled_reach_term_analytic_and_numpy():
    c = np.array([0.0, 0.1, 0.2])
    u = np.array([0.0, 0.6, 0.8])
    R, lu = 0.5, 0.01
    P = np.stack([c, c + 0.7 * u, c + 0.2 * u, c + 0.9 * u])[None]  # two interior waypoints, one outside
    term = Reach(c, R, length_unit=lu)
    assert term.compiled
    v, g, _ = term.value_and_grad(P, P * 0)
    np.testing.assert_allclose(v, [(0.7 - R) / lu], rtol=1e-12)
    np.testing.assert_allclose(g[0, 1], u / lu, rtol=1e-12)
    assert not g[0, [0, 2, 3]].any()
    rng = np.random.default_rng(2)
    Q = rng.normal(0.0, 0.4, (5, 9, 3))
    (v1, g1, _), (v0, g0, _) = _both(term, Q)
    assert (v0 > 0).all() and (v0 < v0.max()).any()
    np.testing.assert_allclose(v1, v0, rtol=1e-13, atol=0)
    np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-13 * np.abs(g0).max())


def test_kernels_off_keeps_numpy(monkeypatch):
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "0")
    term = SphereObstacles(np.zeros((1, 3)), [0.1])
    assert not term.compiled and not term.surrogate(0.001).compiled and not Reach(np.zeros(3), 1.0).compiled


@pytest.mark.parametrize("penalty", ["graded", "binary", "depth"])
def test_compiled_swarm_values_are_numpys_to_the_bit(penalty):
    """The swarm's values (``value``): the kernels compute the distances and gaps, numpy sums them as before, so
    the swarm's choices and plans do not change. Many particles, points deep in, barely in, on and outside."""
    rng = np.random.default_rng(5)
    P, centers, radii = _scene(rng, S=60, N=30)
    P[7, 5] = centers[0] + [radii[0] + 0.001, 0.0, 0.0]  # exactly on R + R_safe (a rounded sum: nearly)
    term = SphereObstacles(centers, radii, 0.001, penalty=penalty, length_unit=0.01)
    far = np.linalg.norm(P[:, 1:-1] - P[0, 0], axis=2).max(axis=1)
    reach = Reach(P[0, 0], float(np.median(far)), length_unit=0.01)  # half the particles reach beyond it
    for t in (term, reach):
        out = {}
        for flag in (True, False):
            t.compiled = flag
            out[flag] = t.value(P, P - P[0])
        assert (out[False] > 0).any() and (out[False] == 0).any()
        np.testing.assert_array_equal(out[True], out[False])
    term.compiled = True
    assert term.value(P[:, :2], P[:, :2]).tolist() == [0.0] * 60  # no interior waypoint
