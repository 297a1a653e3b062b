"""Tests of lfdpso_pin.collision against closed forms and brute-force Pinocchio loops."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin.collision import Box, Capsule, CollisionScene, Cylinder, Sphere, as_obstacles, interpolate_path
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.robot import load_robot

R_CYL = 0.003  # every paper-arm collision cylinder (urdf/paper_arm.urdf)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


# ------------------------------------------------------------------ independent references
def _arm_segments(robot, q):
    """Axis segments (4, 2, 3) of the paper arm's collision cylinders, from Pinocchio's joint
    placements and the URDF by hand: link1 along +y from the origin to joint 1, links 2-4 along
    each joint's +z, of lengths 0.017, 0.067 and 0.10."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    o1, o2, o3 = (data.oMi[j].translation.copy() for j in (1, 2, 3))
    tip = data.oMi[3].act(np.array([0.0, 0.0, 0.10]))
    return np.array([[np.zeros(3), o1], [o1, o2], [o2, o3], [o3, tip]])


def _point_segment(c, a, b):
    u = b - a
    s = np.clip(np.dot(c - a, u) / np.dot(u, u), 0.0, 1.0)
    return float(np.linalg.norm(c - (a + s * u))), float(s)


def _segment_segment(p0, p1, q0, q1):
    """Exact distance between segments: a convex quadratic over the unit square is minimal either
    at its interior stationary point or on an edge, where the 1-D minimum is a clamped projection."""
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    cands = []
    A = np.array([[u @ u, -(u @ v)], [-(u @ v), v @ v]])
    if abs(np.linalg.det(A)) > 1e-18:
        s, t = np.linalg.solve(A, [-(u @ w), v @ w])
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append((s, t))
    for s in (0.0, 1.0):
        cands.append((s, float(np.clip(((p0 + s * u - q0) @ v) / (v @ v), 0, 1))))
    for t in (0.0, 1.0):
        cands.append((float(np.clip(((q0 + t * v - p0) @ u) / (u @ u), 0, 1)), t))
    best = min(cands, key=lambda st: np.linalg.norm(p0 + st[0] * u - q0 - st[1] * v))
    return float(np.linalg.norm(p0 + best[0] * u - q0 - best[1] * v)), best


def _perpendicular(rng, axis):
    n = rng.standard_normal(3)
    n -= (n @ axis) / (axis @ axis) * axis
    return n / np.linalg.norm(n)


def _brute_distances(scene, Q, warm_start=False):
    """Loop pin.computeDistances on every configuration with a fresh GeometryData, read every
    pair, and take the minimum per obstacle geometry (grouped by the pairs' own ids).

    Pinocchio warm-starts GJK from the previous call by default, which moves results by up to
    the solver tolerance (~1e-6 m) depending on evaluation order; the scene turns that off, and so
    does this reference unless ``warm_start``, so that the two can be compared bit for bit.
    """
    gm = scene.geom_model
    gd = gm.createData()
    if not warm_start:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for req in gd.distanceRequests:
                req.enable_cached_gjk_guess = False
    data = scene.model.createData()
    obs = scene.obstacle_geometry_ids
    out = np.full((len(Q), len(obs)), np.inf)
    for b, q in enumerate(Q):
        pin.forwardKinematics(scene.model, data, q)
        pin.updateGeometryPlacements(scene.model, data, gm, gd)
        pin.computeDistances(gm, gd)
        for k, cp in enumerate(gm.collisionPairs):
            o = obs.index(cp.second)
            out[b, o] = min(out[b, o], gd.distanceResults[k].min_distance)
    return out


def _uniform_q(robot, rng, n):
    return rng.uniform(robot.lower, robot.upper, (n, robot.nq))


# ------------------------------------------------------------------ distances vs closed forms
def test_sphere_vs_link_side_matches_point_segment_distance(arm):
    rng = np.random.default_rng(0)
    r_s = 0.005
    qs, centers, expected = [], [], []
    while len(qs) < 40:
        q = _uniform_q(arm, rng, 1)[0]
        segs = _arm_segments(arm, q)
        link = rng.integers(1, 4)
        a, b = segs[link]
        foot = a + rng.uniform(0.2, 0.8) * (b - a)
        h = rng.uniform(0.0015, 0.02)  # centre off the axis; the sphere may overlap the side
        c = foot + h * _perpendicular(rng, b - a)
        d_link, s = _point_segment(c, a, b)
        assert 0.0 < s < 1.0 and abs(d_link - h) < 1e-12
        others = [_point_segment(c, *segs[i])[0] for i in range(4) if i != link]
        # Capsule distances bound the other cylinders from below: they must stay farther.
        if min(others) - R_CYL - r_s <= h - R_CYL - r_s + 1e-4:
            continue
        qs.append(q)
        centers.append(c)
        expected.append(h - R_CYL - r_s)
    scene = CollisionScene(arm, [Sphere(c, r_s) for c in centers])
    d = np.diag(scene.distances(np.array(qs)))
    expected = np.array(expected)
    assert (expected < 0).any() and (expected > 0).any()
    np.testing.assert_allclose(d, expected, atol=1e-6, rtol=0)


def test_capsule_vs_link_side_matches_segment_segment_distance(arm):
    rng = np.random.default_rng(1)
    r_c = 0.004
    qs, caps, expected = [], [], []
    while len(qs) < 30:
        q = _uniform_q(arm, rng, 1)[0]
        segs = _arm_segments(arm, q)
        link = rng.integers(2, 4)
        a, b = segs[link]
        foot = a + rng.uniform(0.3, 0.7) * (b - a)
        centre = foot + rng.uniform(0.01, 0.03) * _perpendicular(rng, b - a)
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        half = rng.uniform(0.005, 0.02)
        cap = Capsule(centre - half * axis, centre + half * axis, r_c)
        d_seg, (s, _) = _segment_segment(a, b, np.array(cap.a), np.array(cap.b))
        if not 0.02 < s < 0.98 or d_seg <= R_CYL:
            continue  # closest point not on the cylinder's side, or axis crossing the cylinder
        others = [_segment_segment(*segs[i], np.array(cap.a), np.array(cap.b))[0] for i in range(4) if i != link]
        if min(others) <= d_seg + 1e-4:
            continue
        qs.append(q)
        caps.append(cap)
        expected.append(d_seg - R_CYL - r_c)
    scene = CollisionScene(arm, caps)
    d = np.diag(scene.distances(np.array(qs)))
    np.testing.assert_allclose(d, expected, atol=1e-6, rtol=0)


def _point_cylinder(p, c, R, radius, length):
    """Signed distance of point p to a solid cylinder (centre c, axis R[:, 2]), by its radial and
    axial coordinates: the side, the flat end, the rim, or minus the depth inside."""
    local = R.T @ (np.asarray(p) - c)
    rho, z = np.hypot(local[0], local[1]), abs(local[2])
    dr, dz = rho - radius, z - 0.5 * length
    if dr <= 0 and dz <= 0:
        return max(dr, dz)
    return float(np.hypot(max(dr, 0.0), max(dz, 0.0)))


def test_cylinder_distances_match_its_closed_form():
    """Coal's cylinder as Cylinder places it: full length along the rotation's z, flat ends."""
    import coal

    rng = np.random.default_rng(7)
    r_s = 0.005
    inside = touching = 0
    for _ in range(200):
        R = pin.exp3(rng.normal(0, 2.0, 3))
        cyl = Cylinder(rng.uniform(-0.5, 0.5, 3), 0.03, 0.14, R)
        geom, M = cyl.to_coal()
        p = np.array(cyl.center) + R @ (rng.uniform(-1, 1, 3) * [0.06, 0.06, 0.12])
        res = coal.DistanceResult()
        d = coal.distance(
            geom,
            coal.Transform3s(M.rotation, M.translation),
            coal.Sphere(r_s),
            coal.Transform3s(np.eye(3), p),
            coal.DistanceRequest(),
            res,
        )
        expected = _point_cylinder(p, np.array(cyl.center), R, 0.03, 0.14) - r_s
        if _point_cylinder(p, np.array(cyl.center), R, 0.03, 0.14) < 0:
            # A centre inside: Coal's sphere-cylinder test reports the radial depth, never less
            # deep than the true one (the nearest face may be an end): contact all the same.
            local = R.T @ (p - np.array(cyl.center))
            radial = np.hypot(local[0], local[1]) - 0.03 - r_s
            assert d == pytest.approx(radial, abs=1e-9) and d <= expected + 1e-9
            inside += 1
        else:
            # GJK/EPA tolerance 1e-6 relative to the shapes (~0.1 m)
            assert d == pytest.approx(expected, abs=1e-6), (p, expected)
            touching += expected < 0
    assert inside > 20 and touching >= 5
    np.testing.assert_allclose(cyl.axis, R[:, 2])


def test_box_rotation_and_extents(arm):
    # At q = 0 the arm stands along +z at y = 0.017: link 4 spans z in [0.084, 0.184] at x = 0.
    q = np.array([0.0, 0.0, 0.05])  # q3 at its lower limit tilts link 4 in the y-z plane only
    seg = _arm_segments(arm, q)[3]
    c = np.array([0.05, seg[0][1], 0.13])
    rot_z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    boxes = [Box(c, [0.01, 0.01, 0.01]), Box(c, [0.02, 0.01, 0.01]), Box(c, [0.02, 0.01, 0.01], rotation=rot_z)]
    scene = CollisionScene(arm, boxes)
    d = scene.distances(q)
    # The nearest box face is the plane x = 0.05 - hx (world x-extent), the link's side is x = 0.003.
    np.testing.assert_allclose(d, [0.05 - 0.01 - R_CYL, 0.05 - 0.02 - R_CYL, 0.05 - 0.01 - R_CYL], atol=1e-6)


# ------------------------------------------------------------------ reduced path == brute force
def _near_threshold_scene(robot, rng, n, r_safe):
    """Configurations plus one sphere per configuration sized so that its distance to the arm is
    within +-1.5 r_safe of r_safe (diagonal), around the broad phase's margin."""
    Q = _uniform_q(robot, rng, n)
    ee = robot.fk_batch(Q)
    centers = ee + rng.normal(0.0, 0.03, ee.shape)
    probe = CollisionScene(robot, [Sphere(c, 1e-4) for c in centers], r_safe=r_safe)
    d0 = np.diag(probe.distances(Q)) + 1e-4  # centre-to-arm distance
    target = r_safe + rng.uniform(-1.5, 1.5, n) * r_safe
    target[: n // 8] = r_safe + rng.choice([-1, 1], n // 8) * 2e-6  # right at the threshold
    keep = d0 - target > 1e-4
    return Q[keep], [Sphere(c, r) for c, r in zip(centers[keep], (d0 - target)[keep])]


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_penetration_equals_brute_force(name, arm, panda):
    robot = arm if name == "paper-arm" else panda
    rng = np.random.default_rng(2)
    r_safe = 0.001
    Q, spheres = _near_threshold_scene(robot, rng, 40, r_safe)
    Q = np.vstack([Q, _uniform_q(robot, rng, 60)])  # random ones: some deep in contact
    obstacles = spheres + [
        Box([0.1, -0.02, 0.0], [0.02, 0.03, 0.04]),
        Capsule([0.1, 0.0, -0.1], [0.1, 0.0, 0.1], 0.02),
        Sphere([0.0045, 0.0085, 0.0], 0.001),
    ]  # at the base (a static link)
    # Coal's path (the broad phase, then exact distances) reproduces the brute-force loop to the bit.
    scene = CollisionScene(robot, obstacles, r_safe=r_safe, kernels=False)
    ref_d = _brute_distances(scene, Q)
    ref = np.maximum(r_safe - ref_d, 0.0)
    pen = scene.penetration(Q)
    np.testing.assert_allclose(pen, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(scene.distances(Q), ref_d, rtol=0, atol=1e-12)
    # The compiled path: Coal's value to its GJK tolerance where the arm is clear (the box and the
    # capsule are GJK pairs in Coal), a penalty wherever Coal sees one (the depths differ where a
    # fused capsule or a line search measures them; tests/test_kernels.py).
    compiled = CollisionScene(robot, obstacles, r_safe=r_safe)
    assert compiled.compiled is not None
    pen_k = compiled.penetration(Q)
    clear = ref_d >= 0.0
    np.testing.assert_allclose(pen_k[clear], ref[clear], rtol=0, atol=2e-6)
    assert np.all(pen_k[ref > 2e-6] > 0) and np.all(ref[pen_k > 2e-6] > 0)
    # Pinocchio's default (warm-started) loop agrees to Coal's tolerance.
    np.testing.assert_allclose(
        pen, np.maximum(r_safe - _brute_distances(scene, Q, warm_start=True), 0.0), rtol=0, atol=2e-6
    )
    near_diag = np.abs(np.diag(ref_d[: len(spheres)]) - r_safe) < 1e-5
    assert near_diag.sum() >= 2  # the threshold itself was exercised
    assert (ref > 0).mean() > 0.01 and (ref_d < 0).any() and (ref == 0).any()
    # (S, N, nq) batches keep their leading shape.
    np.testing.assert_array_equal(scene.penetration(Q[:60].reshape(3, 20, -1)), pen[:60].reshape(3, 20, -1))


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_in_collision_and_near_agree_with_brute_force(name, arm, panda):
    robot = arm if name == "paper-arm" else panda
    rng = np.random.default_rng(3)
    Q = _uniform_q(robot, rng, 150)
    if name == "paper-arm":
        obstacles = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02], [0.0, 0.1, 0.05, 0.05]])
    else:
        obstacles = np.array([[0.4, 0.0, 0.5, 0.1], [0.3, 0.3, 0.3, 0.08]])
    scene = CollisionScene(robot, obstacles)
    ref_d = _brute_distances(scene, Q)
    for margin in (None, 0.0, scene.r_safe, 0.02):
        m = 0.0 if margin is None else margin
        got = scene.in_collision(Q, margin=margin)
        ref = (ref_d < m).any(axis=1)
        assert 0 < ref.sum() < len(Q)
        np.testing.assert_array_equal(got, ref)
        # With and without the all-pairs pre-pass (the scene picks it from the last call's hit fraction).
        for last_hits in (0.0, 1.0):
            scene.broad_phase._near_hit_fraction = last_hits
            np.testing.assert_array_equal(scene.near(Q, margin=m), ref_d < m)
    np.testing.assert_array_equal(scene.near(Q), ref_d < scene.margin)
    np.testing.assert_allclose(scene.clearance(Q), ref_d.min(axis=1), atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_penetration_gradient_distance_bounds_never_drop_a_pair(name, arm, panda):
    """The Verlet bounds of penetration_gradient (reused across calls on batches of one shape) give
    the brute-force penetration at every call of a random walk, and the gradient of a scene that
    has never seen the batch, bit for bit; and they do skip pairs."""
    robot = arm if name == "paper-arm" else panda
    rng = np.random.default_rng(4)
    Q, spheres = _near_threshold_scene(robot, rng, 30, 0.001)
    scale = 0.1 if name == "paper-arm" else 0.5  # obstacle sizes and offsets, m
    obstacles = spheres + [
        Box([0.7 * scale, -0.1 * scale, 0.4 * scale], [0.1 * scale, 0.15 * scale, 0.2 * scale]),
        Capsule([0.5 * scale, 0.3 * scale, 0.0], [0.5 * scale, 0.3 * scale, scale], 0.1 * scale),
        Cylinder([0.3 * scale, -0.4 * scale, 0.6 * scale], 0.1 * scale, 0.4 * scale),
    ]
    margin = 0.004
    scene = CollisionScene(robot, obstacles, r_safe=0.001, kernels=False)  # the bounds are Coal's path's
    skipped = 0
    # Steps from far below to far above the bounds' slack, some rows moved alone.
    for step in (0.0, 1e-5, 1e-4, 1e-3, 1e-4, 3e-2, 0.0, 1e-5, 0.3, 1e-4):
        Q = Q + rng.normal(0.0, step, Q.shape) * (rng.uniform(size=(len(Q), 1)) < 0.7)
        need = scene.broad_phase.bounded_pairs(scene._as_batch(Q)[0], margin + 1e-5, scene.reach)[0]
        skipped += 0 if need is None else int((~need).sum())
        pen, grad = scene.penetration_gradient(Q, margin)
        np.testing.assert_allclose(pen, np.maximum(margin - _brute_distances(scene, Q), 0.0), rtol=0, atol=1e-12)
        fresh = CollisionScene(robot, obstacles, r_safe=0.001, kernels=False).penetration_gradient(Q, margin)
        np.testing.assert_array_equal(pen, fresh[0])
        np.testing.assert_array_equal(grad, fresh[1])
        assert (pen > 0).any() and (pen == 0).any()
    assert skipped > len(Q)


def test_static_base_link_counts(arm):
    # 0.5 mm from the side of the base column (link 1, fixed to the universe): inside r_safe.
    scene = CollisionScene(arm, [Sphere([0.0045, 0.0085, 0.0], 0.001)], r_safe=0.001)
    Q = _uniform_q(arm, np.random.default_rng(6), 30)
    ref = _brute_distances(scene, Q)
    assert np.allclose(ref, 0.0005, atol=1e-7)  # hand value: 0.0045 - 0.003 - 0.001
    np.testing.assert_allclose(scene.penetration(Q), np.maximum(0.001 - ref, 0.0), atol=1e-12, rtol=0)
    assert scene.in_collision(Q, margin=0.001).all() and not scene.in_collision(Q).any()
    assert scene.near(Q).all()


# ------------------------------------------------------------------ sub-steps
def test_reach_hand_computed(arm):
    scene = CollisionScene(arm, [Sphere([1.0, 1.0, 1.0], 0.01)])
    link4 = 0.05 + np.sqrt(2 * R_CYL**2 + 0.05**2)  # |centre| + bounding-box radius of link 4
    np.testing.assert_allclose(scene.reach, [0.017 + 0.067 + link4, 0.067 + link4, link4], rtol=1e-12)


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_substeps_bound_link_point_motion(name, arm, panda):
    robot = arm if name == "paper-arm" else panda
    rng = np.random.default_rng(4)
    scene = CollisionScene(robot, [Sphere([2.0, 2.0, 2.0], 0.1)], r_safe=0.002)
    lo, hi = 0.75 * robot.lower + 0.25 * robot.upper, 0.25 * robot.lower + 0.75 * robot.upper
    Q = rng.uniform(lo, hi, (3, robot.nq))
    k = scene.substeps_for(Q)
    dense = interpolate_path(Q, k)
    assert dense.shape[0] == 2 * (k + 1) + 1
    np.testing.assert_array_equal(dense[:: k + 1], Q)
    np.testing.assert_allclose(dense[1], Q[0] + (Q[1] - Q[0]) / (k + 1), rtol=1e-12)
    batch = interpolate_path(np.stack([Q, Q[::-1]]), k)  # (S, N, nq) batches interpolate per path
    np.testing.assert_allclose(batch[0], dense, rtol=0, atol=1e-15)
    np.testing.assert_allclose(batch[1], dense[::-1], rtol=0, atol=1e-12)
    pts = robot.frame_positions(dense, [f.name for f in robot.model.frames])
    step = np.linalg.norm(np.diff(pts, axis=0), axis=2).max()
    assert step <= scene.r_safe
    assert step > 0.1 * scene.r_safe  # and the bound is not absurdly loose


def test_check_path_catches_collision_between_waypoints(arm):
    q3 = 1.0
    qa, qb = np.array([0.4, 0.3, q3]), np.array([2.0, 0.3, q3])
    mid = _arm_segments(arm, 0.5 * (qa + qb))[3]
    # A thin sphere on the forearm at the middle of the swing, 1 cm from the tip.
    centre = mid[1] + 0.01 * (mid[0] - mid[1]) / np.linalg.norm(mid[0] - mid[1])
    scene = CollisionScene(arm, [Sphere(centre, 0.002)])
    Q = np.array([qa, qb])
    assert not scene.in_collision(Q).any()
    assert (scene.clearance(Q) > 0.05).all()
    loose = scene.check_path(Q, k=0)
    assert loose["collision_free"] and loose["k"] == 0
    rep = scene.check_path(Q)
    assert rep["k"] == scene.substeps_for(Q) > 0
    assert not rep["collision_free"]
    np.testing.assert_array_equal(rep["colliding_waypoints"], [False, False])
    assert rep["colliding_substeps"] > 0 and rep["colliding_segments"].tolist() == [True]
    assert rep["min_distance"] < 0 and not rep["certified"]
    # Moved well away from the arc, the same path is clear and certified.
    far = CollisionScene(arm, [Sphere(centre + [0.0, 0.1, 0.0], 0.002)])
    rep = far.check_path(Q)
    assert rep["collision_free"] and rep["certified"] and rep["colliding_substeps"] == 0


@pytest.mark.parametrize("name", ["paper-arm", "panda"])
def test_waypoint_distances_are_kept_per_path_and_equal_fresh_ones(name, arm, panda):
    """The checker's kept waypoint distances (a plan's verdict, report and blends share them) are those of
    Pinocchio/Coal from scratch (the brute-force loop), for the very path asked, never another's."""
    robot = arm if name == "paper-arm" else panda
    rng = np.random.default_rng(7)
    scale = 0.25 if name == "paper-arm" else 1.0
    scene = CollisionScene(robot, [Sphere([0.3 * scale, 0.1 * scale, 0.3 * scale], 0.05 * scale)])
    checker = scene.path_checker
    paths = [_uniform_q(robot, rng, 5) for _ in range(6)]  # more paths than the memo keeps
    for _ in range(2):  # twice: the kept ones, then again after the oldest were dropped
        for Q in paths:
            W = checker.waypoint_distances(Q)
            assert not W.flags.writeable
            np.testing.assert_array_equal(W, _brute_distances(scene, Q))
            np.testing.assert_array_equal(checker.waypoint_clearance(Q), scene.clearance(Q))
    Q = paths[0].copy()
    W0 = checker.waypoint_distances(Q).copy()
    Q[2, 0] += 1e-9  # one waypoint moved by a nanoradian: another path, new distances
    W1 = checker.waypoint_distances(Q)
    np.testing.assert_array_equal(W1, _brute_distances(scene, Q))
    np.testing.assert_array_equal(np.delete(W1, 2, axis=0), np.delete(W0, 2, axis=0))
    # The checks that read them judge as before: a path's verdict and its report agree with the dense check.
    rep = scene.check_path(paths[1])
    assert rep["collision_free"] == scene.path_clear(paths[1])
    np.testing.assert_array_equal(rep["waypoint_clearance"], _brute_distances(scene, paths[1]).min(axis=1))


def test_a_verdict_with_its_report_judges_as_check_path_and_keeps_check_path_s_report(arm):
    """clear_with_report is check_path's verdict; on a clear path the report it keeps is the one a fresh scene's
    check_path makes (every field), and a path in contact keeps nothing."""
    q3 = 1.0
    qa, qb = np.array([0.4, 0.3, q3]), np.array([2.0, 0.3, q3])
    mid = _arm_segments(arm, 0.5 * (qa + qb))[3]
    centre = mid[1] + 0.01 * (mid[0] - mid[1]) / np.linalg.norm(mid[0] - mid[1])
    Q = np.array([qa, qb])
    for c, clear in ((centre, False), (centre + [0.0, 0.1, 0.0], True), (centre + [0.0, 0.03, 0.0], None)):
        fresh = CollisionScene(arm, [Sphere(c, 0.002)]).check_path(Q)
        scene = CollisionScene(arm, [Sphere(c, 0.002)])
        assert clear is None or fresh["collision_free"] == clear
        assert scene.path_checker.clear_with_report(Q) == fresh["collision_free"] == scene.path_clear(Q)
        kept = [v for key, v in scene.path_checker._memo.items() if key[0] == "check"]
        assert len(kept) == int(fresh["collision_free"])
        rep = scene.check_path(Q)
        assert rep.keys() == fresh.keys()
        for name, v in fresh.items():
            np.testing.assert_array_equal(rep[name], v, err_msg=name)
        rep["waypoint_clearance"][:] = -1.0  # the caller's copy: what is kept stays
        np.testing.assert_array_equal(scene.check_path(Q)["waypoint_clearance"], fresh["waypoint_clearance"])


# ------------------------------------------------------------------ construction and inputs
def test_scene_copies_geometry_and_pairs(arm):
    n_geom = len(arm.collision_model.geometryObjects)
    n_pairs = len(arm.collision_model.collisionPairs)
    scene = CollisionScene(arm, [Sphere([0.1, 0, 0], 0.01), Sphere([0, 0.1, 0], 0.02)])
    assert len(arm.collision_model.geometryObjects) == n_geom
    assert len(arm.collision_model.collisionPairs) == n_pairs
    gm = scene.geom_model
    assert len(gm.geometryObjects) == n_geom + 2 and len(gm.collisionPairs) == 2 * n_geom
    for cp in gm.collisionPairs:  # robot-obstacle pairs only
        assert cp.first in scene.robot_geometry_ids and cp.second in scene.obstacle_geometry_ids
    for oid in scene.obstacle_geometry_ids:
        assert gm.geometryObjects[oid].parentJoint == 0


def test_meshes_become_convex_hulls_unless_kept():
    import coal

    ur5 = load_robot("ur5", convex_hulls=False)
    assert any(isinstance(g.geometry, coal.BVHModelBase) for g in ur5.collision_model.geometryObjects)
    scene = CollisionScene(ur5, [Sphere([0.4, 0.0, 0.4], 0.05)])
    robot_geoms = [scene.geom_model.geometryObjects[i].geometry for i in scene.robot_geometry_ids]
    assert not any(isinstance(g, coal.BVHModelBase) for g in robot_geoms)
    kept = CollisionScene(ur5, [Sphere([0.4, 0.0, 0.4], 0.05)], keep_meshes=True)
    assert any(
        isinstance(kept.geom_model.geometryObjects[i].geometry, coal.BVHModelBase) for i in kept.robot_geometry_ids
    )
    assert any(isinstance(g.geometry, coal.BVHModelBase) for g in ur5.collision_model.geometryObjects)


def test_as_obstacles_forms():
    arr = np.array([[0.1, 0.2, 0.3, 0.04], [0.0, 0.0, 0.5, 0.1]])
    obs = as_obstacles(arr)
    assert obs == [Sphere([0.1, 0.2, 0.3], 0.04), Sphere([0.0, 0.0, 0.5], 0.1)]
    np.testing.assert_array_equal(obs[0].as_row(), arr[0])
    b = Box([0, 0, 0], [0.1, 0.1, 0.1])
    assert as_obstacles([b, obs[0]]) == [b, obs[0]] and as_obstacles(b) == [b]
    cap = Capsule.from_axis([0, 0, 1.0], 0.05, 0.2)
    np.testing.assert_allclose([cap.a, cap.b], [[0, 0, 0.9], [0, 0, 1.1]])
    assert cap.length == pytest.approx(0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        obs[0].radius = 2.0  # frozen


@pytest.mark.parametrize(
    "make",
    [
        lambda: Sphere([0, 0, 0], 0.0),
        lambda: Sphere([0, 0, 0], -0.1),
        lambda: Sphere([0, np.nan, 0], 0.1),
        lambda: Sphere([0, 0], 0.1),
        lambda: Sphere([0, 0, 0], np.inf),
        lambda: Box([0, 0, 0], [0.1, -0.1, 0.1]),
        lambda: Box([0, 0, 0], [0.1, 0.1, 0.1], rotation=np.diag([1.0, 1.0, -1.0])),
        lambda: Capsule([0, 0, 0], [0, 0, 1], 0.0),
        lambda: Capsule.from_axis([0, 0, 0], 0.1, -1.0),
        lambda: Cylinder([0, 0, 0], 0.1, 0.0),
        lambda: Cylinder([0, 0, 0], -0.1, 0.2),
        lambda: Cylinder([0, 0, 0], 0.1, np.nan),
        lambda: Cylinder([0, 0, 0], 0.1, 0.2, rotation=2 * np.eye(3)),
        lambda: as_obstacles(np.array([[0, 0, 0, 0.1], [0, 0, 0, -0.2]])),
        lambda: as_obstacles(np.zeros((2, 3))),
        lambda: as_obstacles([Sphere([0, 0, 0], 0.1), "box"]),
    ],
)
def test_bad_obstacles_raise(make):
    with pytest.raises(LfdPsoError):
        make()


def test_bad_obstacle_message_names_it():
    with pytest.raises(LfdPsoError, match=r"obstacles\[1\].*radius"):
        as_obstacles(np.array([[0, 0, 0, 0.1], [0, 0, 0, -0.2]]))
    with pytest.raises(LfdPsoError, match="Sphere 'ball' radius"):
        Sphere([0, 0, 0], 0.0, name="ball")


def test_bad_queries_raise(arm):
    scene = CollisionScene(arm, [Sphere([0.1, 0.0, 0.0], 0.01)])
    for method in (scene.distances, scene.penetration, scene.in_collision, scene.clearance):
        with pytest.raises(LfdPsoError):
            method(np.zeros((5, 4)))
        with pytest.raises(LfdPsoError):
            method(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(LfdPsoError):
        scene.check_path(np.zeros((4, 2)))
    with pytest.raises(LfdPsoError):
        scene.check_path(np.zeros((4, 3)), k=-1)
    with pytest.raises(LfdPsoError):
        CollisionScene(arm, [Sphere([0.1, 0.0, 0.0], 0.01)], r_safe=-0.001)
    with pytest.raises(LfdPsoError):
        CollisionScene(arm, [Sphere([0.1, 0.0, 0.0], 0.01)], r_safe=0.0).substeps_for(np.zeros((2, 3)))
    bare = load_robot("paper-arm")
    bare.collision_model = None
    with pytest.raises(LfdPsoError):
        CollisionScene(bare, [])


def test_no_obstacles(arm):
    scene = CollisionScene(arm, [])
    Q = np.zeros((4, 3)) + [0.0, 0.0, 0.5]
    assert scene.distances(Q).shape == (4, 0) and scene.penetration(Q).shape == (4, 0)
    assert not scene.in_collision(Q).any() and np.isinf(scene.clearance(Q)).all()
    assert scene.check_path(Q, k=2)["collision_free"]


def test_box_half_extents_and_full_size_cannot_be_confused():
    # coal.Box takes full side lengths; Box takes half extents, and from_size the full lengths.
    a = Box([0, 0, 0], [0.1, 0.05, 0.02])
    b = Box.from_size([0, 0, 0], [0.2, 0.1, 0.04])
    assert a == b and a.size == pytest.approx((0.2, 0.1, 0.04))
    geom, _ = a.to_coal()
    np.testing.assert_allclose(geom.halfSide, [0.1, 0.05, 0.02])
    with pytest.raises(LfdPsoError, match="Box size"):
        Box.from_size([0, 0, 0], [0.2, 0.1])
