"""Hull bounds (world/hull_bounds.py): bounding capsules of convex hulls, lower bounds on Coal's distances, and
scene queries that equal Coal's alone bit for bit (the bounds only spare Coal calls)."""

import numpy as np
import pytest

from lfdpso_pin import load_robot
from lfdpso_pin.collision import Box, CollisionScene, Cylinder, Sphere
from lfdpso_pin.world.hull_bounds import bounding_capsule

FINGERS = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


@pytest.fixture(scope="module")
def panda_hulls():
    return load_robot("panda", collision="mesh", locked_joints=FINGERS)


def _segment_distance(P, r, hl, c, R):
    """Brute force: each point's distance to the capsule's axis segment."""
    u = R[:, 2]
    s = np.clip((P - c) @ u, -hl, hl)
    return np.linalg.norm(P - c - s[:, None] * u, axis=1)


def _obstacles():
    """A shelf-like clutter of boxes and cylinders around the Panda (MotionBenchMaker's kinds)."""
    return [
        Box([0.55, 0.0, 0.25], [0.3, 0.6, 0.02]),
        Box([0.45, 0.25, 0.5], [0.2, 0.02, 0.5]),
        Box([0.0, 0.0, -0.02], [1.0, 1.0, 0.01]),
        Cylinder([0.4, -0.2, 0.4], 0.04, 0.2),
        Sphere([0.3, 0.3, 0.7], 0.05),
    ]


def _configurations(robot, rng, n):
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    return lo + (hi - lo) * rng.random((n, robot.model.nq))


@pytest.mark.parametrize("shape", ["blob", "rod", "flat"])
def test_bounding_capsule_holds_every_point(shape):
    """Every point is within the radius of the axis segment; the capsule is no bigger than the points' ball
    (volumes), and a rod gets a long thin one."""
    rng = np.random.default_rng(1)
    scale = {"blob": [1.0, 1.0, 1.0], "rod": [0.05, 0.05, 1.0], "flat": [1.0, 0.5, 0.001]}[shape]
    P = rng.standard_normal((300, 3)) * scale + [0.3, -0.2, 0.1]
    r, hl, c, R = bounding_capsule(P)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert (_segment_distance(P, r, hl, c, R) <= r).all()
    ball = np.linalg.norm(P - P.mean(axis=0), axis=1).max()
    assert r * r * (r + 1.5 * hl) <= ball**3 * (1 + 1e-8)  # volumes: no bigger than the points' ball
    if shape == "rod":
        assert r < 0.3 * hl


def test_the_bounds_are_below_coal_distances(panda_hulls):
    """On random configurations (many penetrating), the bound of every obstacle is at most Coal's distance of its
    nearest moving link, and clears a good share of the pairs."""
    scene = CollisionScene(panda_hulls, _obstacles())
    hb = scene.hull_bounds
    assert hb is not None and scene.compiled is None
    rng = np.random.default_rng(2)
    Q = _configurations(panda_hulls, rng, 150)
    low = hb.lower(Q, np.inf)
    moving = [j for j, g in enumerate(scene.robot_geometry_ids) if scene.geom_model.geometryObjects[g].parentJoint]
    exact = np.array([scene.pair_distances(q)[:, moving].min(axis=1) for q in Q])  # (B, O)
    assert (exact < 0).any()  # penetrating cases too
    finite = np.isfinite(low)
    assert (low[finite] <= exact[finite] + 1e-6).all()  # Coal's GJK tolerance
    assert (exact[finite] - low[finite] < 0.2).all()  # and not absurdly loose
    assert 0.2 < hb.clear(Q, 0.011).mean() < 1.0


def test_scene_queries_equal_coal_alone(panda_hulls):
    """penetration, penetration_gradient (a polish's repeated calls on one batch shape) and the sampling seed's
    state test are the same with the bounds as with Coal alone, bit for bit."""
    obstacles = _obstacles()
    scene = CollisionScene(panda_hulls, obstacles)
    coal_scene = scene.with_settings(kernels=False)
    assert coal_scene.hull_bounds is None
    rng = np.random.default_rng(3)
    Q = _configurations(panda_hulls, rng, 40)
    np.testing.assert_array_equal(scene.penetration(Q), coal_scene.penetration(Q))
    for step in range(4):
        Qs = Q + 0.02 * step * rng.standard_normal(Q.shape)
        for margin in (None, 0.02):
            p1, g1 = scene.penetration_gradient(Qs, margin)
            p0, g0 = coal_scene.penetration_gradient(Qs, margin)
            np.testing.assert_array_equal(p1, p0)
            np.testing.assert_array_equal(g1, g0)
    assert (p0 > 0).any()
    for margin in (0.001, 0.011):
        v1, v0 = scene.state_checker(margin), coal_scene.state_checker(margin)
        assert [v1(q) for q in Q] == [v0(q) for q in Q]


def test_self_state_checker_equals_coal_alone(panda_hulls):
    """The arm against itself: the capsules bound Coal's closest self pair from below, and the sampling seed's
    state test is Coal's, state for state."""
    from lfdpso_pin.world.hull_bounds import HullBounds
    from lfdpso_pin.world.self_collision import SelfCollision

    sc, coal_sc = SelfCollision(panda_hulls), SelfCollision(panda_hulls, kernels=False)
    assert sc.compiled is None
    bounds = HullBounds.for_pairs(sc.model, sc.geom_model)
    assert bounds is not None
    Q = _configurations(panda_hulls, np.random.default_rng(4), 300)
    exact = coal_sc.distances(Q).min(axis=1)
    low = bounds.lower(Q, np.inf)[:, 0]
    assert (exact < 0).any() and np.isfinite(low).any()
    finite = np.isfinite(low)
    assert (low[finite] <= exact[finite] + 1e-6).all()
    for margin in (0.0, 0.001, 0.02):
        v1, v0 = sc.state_checker(margin), coal_sc.state_checker(margin)
        assert [v1(q) for q in Q] == [v0(q) for q in Q]
