"""The compiled kernels against their references: Coal's distances, Pinocchio's FK and Jacobians, finite differences.

Tolerances: Coal's specialized pairs (sphere-sphere, sphere-capsule, sphere-box, sphere-cylinder outside
it, capsule-capsule) are closed forms like the kernels', so they agree to rounding (1e-9 m here, 1e-6
m asked). Coal runs GJK/EPA on the others (sphere-cone, capsule-box, capsule-cylinder, capsule-cone)
with a 1e-6 tolerance of its own, relative to the shapes (decimetres here): 2e-6 m. The kernels' line
search stops at a 1e-10 m bracket.
"""

from __future__ import annotations

import subprocess
import sys

import coal
import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.kernels import CompiledGeometry, geometry, pair_supported, shape_of
from lfdpso_pin.kernels.shapes import BOX, CAPSULE, CONE, CYLINDER, SPHERE, placement_row
from lfdpso_pin.robot import load_robot
from lfdpso_pin.world.collision import Box, Capsule, CollisionScene, Cone, Cylinder, Sphere

EXACT = 1e-9  # closed form against closed form
GJK = 2e-6  # against Coal's GJK/EPA (tolerance 1e-6 relative to decimetre shapes)
_RY = pin.exp3(np.array([0.0, np.pi / 2, 0.0]))  # a cylinder's axis along world x


@pytest.fixture(scope="module")
def compiled():
    return geometry._compiled()


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _random_shape(rng, kind):
    if kind == SPHERE:
        return coal.Sphere(rng.uniform(0.01, 0.1))
    if kind == CAPSULE:
        return coal.Capsule(rng.uniform(0.01, 0.06), rng.uniform(0.02, 0.3))
    if kind == CYLINDER:
        return coal.Cylinder(rng.uniform(0.01, 0.1), rng.uniform(0.02, 0.3))
    if kind == BOX:
        return coal.Box(*rng.uniform(0.02, 0.3, 3))
    return coal.Cone(rng.uniform(0.02, 0.1), rng.uniform(0.04, 0.3))


def _random_placement(rng, spread):
    return pin.SE3(pin.exp3(rng.normal(size=3) * 2.0), rng.uniform(-spread, spread, 3))


def _coal(g1, M1, g2, M2):
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    coal.distance(
        g1, coal.Transform3s(M1.rotation, M1.translation), g2, coal.Transform3s(M2.rotation, M2.translation), req, res
    )
    return res.min_distance, np.array(res.normal)


def _pairs(compiled, rng, ka, kb, n, spread=0.2):
    """n random poses of a (ka, kb) pair: the kernel's output (n, 10), Coal's distances and normals, and
    the shapes and placements."""
    kinds, prms, poses, cases = [], [], [], []
    for _ in range(n):
        g1, g2 = _random_shape(rng, ka), _random_shape(rng, kb)
        M1, M2 = _random_placement(rng, 0.02), _random_placement(rng, spread)
        kinds.append([shape_of(g1)[0], shape_of(g2)[0]])
        prms.append([shape_of(g1)[1], shape_of(g2)[1]])
        poses.append([placement_row(M1), placement_row(M2)])
        cases.append((g1, M1, g2, M2))
    # One call per case: the kernel reads shapes 0 and 1 of each pose table.
    out = np.array(
        [
            compiled.pair_batch(np.array(k), np.array(p, dtype=float), np.array([x]), np.array([0]), np.array([1]))[0]
            for k, p, x in zip(kinds, prms, poses)
        ]
    )
    ref = [_coal(*c) for c in cases]
    return out, np.array([r[0] for r in ref]), np.array([r[1] for r in ref]), cases


def _witness_consistent(out):
    """p_b - p_a = d n, with n a unit vector (apart; in penetration a capsule's normal on a ridge is the
    mixture of two faces', shorter: then along it)."""
    d, pa, pb, n = out[:, 0], out[:, 1:4], out[:, 4:7], out[:, 7:10]
    length = np.linalg.norm(n, axis=1)
    assert np.allclose(length[d >= 0], 1.0, atol=1e-12) and np.all(length <= 1 + 1e-12)
    apart = d >= 0
    assert np.allclose((pb - pa)[apart], d[apart, None] * n[apart], atol=1e-9)
    assert np.allclose(np.linalg.norm(pb - pa, axis=1), np.abs(d), atol=1e-9)


# ------------------------------------------------------------------ pairs against Coal
@pytest.mark.parametrize(
    "ka, kb, tol",
    [
        (SPHERE, SPHERE, EXACT),
        (SPHERE, CAPSULE, EXACT),
        (SPHERE, BOX, EXACT),
        (CAPSULE, CAPSULE, EXACT),
        (SPHERE, CONE, GJK),
    ],
)
def test_closed_form_pairs_equal_coal_apart_and_in_penetration(compiled, ka, kb, tol):
    rng = np.random.default_rng(ka * 10 + kb)
    out, d_coal, n_coal, _ = _pairs(compiled, rng, ka, kb, 400)
    assert (d_coal < 0).sum() > 40 and (d_coal > 0).sum() > 40  # both regimes are tested
    np.testing.assert_allclose(out[:, 0], d_coal, rtol=0, atol=tol)
    _witness_consistent(out)
    apart = d_coal > 1e-3  # the normal is unique when apart (GJK's normal is good to ~its tolerance / distance)
    cos = np.einsum("ij,ij->i", out[apart, 7:10], n_coal[apart])
    assert np.all(cos > 1 - (1e-9 if tol == EXACT else 1e-4)), cos.min()
    # The reverse order is the same pair: the normal flipped, the witness points swapped.
    g1, M1, g2, M2 = _pairs(compiled, np.random.default_rng(1), ka, kb, 1)[3][0]
    kinds = np.array([ka, kb])
    prm = np.array([shape_of(g1)[1], shape_of(g2)[1]])
    poses = np.array([[placement_row(M1), placement_row(M2)]])
    fwd = compiled.pair_batch(kinds, prm, poses, np.array([0]), np.array([1]))[0]
    rev = compiled.pair_batch(kinds, prm, poses, np.array([1]), np.array([0]))[0]
    np.testing.assert_allclose(rev, np.r_[fwd[0], fwd[4:7], fwd[1:4], -fwd[7:]], rtol=0, atol=1e-12)


def test_sphere_cylinder_equals_coal_except_coal_radial_rule_inside(compiled):
    """Coal's specialized sphere-cylinder distance reports the radial depth whenever the sphere's centre is
    between the caps (jumping at the caps); the kernel the true depth, the nearer of the side and the caps.
    They agree everywhere else to rounding, and on the sign everywhere."""
    rng = np.random.default_rng(3)
    out, d_coal, _, cases = _pairs(compiled, rng, SPHERE, CYLINDER, 600)
    inside = []
    for _, M1, g2, M2 in cases:
        c = M2.actInv(M1.translation)
        inside.append(np.hypot(c[0], c[1]) < g2.radius and abs(c[2]) < g2.halfLength)
    inside = np.array(inside)
    assert inside.sum() > 10 and (~inside).sum() > 100
    np.testing.assert_allclose(out[~inside, 0], d_coal[~inside], rtol=0, atol=EXACT)
    assert np.all(out[inside, 0] < 0) and np.all(d_coal[inside] < 0)
    # Inside: the depth to the nearer boundary, by hand.
    for (g1, M1, g2, M2), d in zip(np.array(cases, dtype=object)[inside], out[inside, 0]):
        c = M2.actInv(M1.translation)
        ref = -min(g2.radius - np.hypot(c[0], c[1]), g2.halfLength - abs(c[2])) - g1.radius
        assert d == pytest.approx(ref, abs=EXACT)
    _witness_consistent(out)


def _line_reference(compiled, g1, M1, g2, M2, n=20001):
    """min over dense points of a capsule's axis of the kernel's (Coal-checked) point distance, minus the radius."""
    t = np.linspace(-g1.halfLength, g1.halfLength, n)
    pts = M1.translation + t[:, None] * M1.rotation[:, 2]
    kinds = np.array([SPHERE, shape_of(g2)[0]])
    prm = np.array([[1e-300, 0, 0], shape_of(g2)[1]])
    rows = np.array([[placement_row(pin.SE3(np.eye(3), p)), placement_row(M2)] for p in pts])
    d = compiled.pair_batch(kinds, prm, rows, np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64))[:, 0]
    return d.min() - g1.radius


@pytest.mark.parametrize("kb", [BOX, CYLINDER, CONE])
def test_capsule_line_search_equals_coal_apart_and_bounds_its_depth(compiled, kb):
    """Apart: Coal's distance (GJK). In penetration: the deepest point of the axis, which a translation
    that separates the capsule must at least move out, so the kernel's depth is at most Coal's (EPA's);
    the sign agrees. Both regimes: within the dense-sampling reference's resolution of the search."""
    rng = np.random.default_rng(kb)
    out, d_coal, n_coal, cases = _pairs(compiled, rng, CAPSULE, kb, 300)
    apart, pen = d_coal > 1e-6, d_coal < -1e-6
    assert apart.sum() > 40 and pen.sum() > 40
    np.testing.assert_allclose(out[apart, 0], d_coal[apart], rtol=0, atol=GJK)
    assert np.all(out[pen, 0] < 0)
    assert np.all(out[pen, 0] >= d_coal[pen] - GJK)
    _witness_consistent(out)
    for i in range(0, 300, 15):  # the search finds the minimum on the axis
        ref = _line_reference(compiled, *cases[i])
        step = 2 * cases[i][0].halfLength / 20000
        assert ref - step <= out[i, 0] <= ref + 1e-12


def test_point_distances_equal_coal_for_small_spheres(compiled):
    """The point signed distances the line search uses, against Coal outside every shape (its specialized
    box and cylinder pairs; GJK for the cone)."""
    rng = np.random.default_rng(7)
    for kb, tol in ((BOX, EXACT), (CYLINDER, EXACT), (CONE, GJK), (CAPSULE, EXACT)):
        g = _random_shape(rng, kb)
        M = _random_placement(rng, 0.0)
        for p in rng.uniform(-0.4, 0.4, (60, 3)):
            tiny = coal.Sphere(1e-4)
            d_coal = _coal(tiny, pin.SE3(np.eye(3), p), g, M)[0]
            if d_coal < 0:
                continue
            k = compiled.pair_batch(
                np.array([SPHERE, kb]),
                np.array([[1e-4, 0, 0], shape_of(g)[1]]),
                np.array([[placement_row(pin.SE3(np.eye(3), p)), placement_row(M)]]),
                np.array([0]),
                np.array([1]),
            )[0, 0]
            assert k == pytest.approx(d_coal, abs=tol)


@pytest.mark.parametrize("ka, kb", [(CYLINDER, CYLINDER), (CYLINDER, BOX), (BOX, BOX), (CYLINDER, CONE), (BOX, CONE)])
def test_gjk_pairs_equal_coal_apart_and_leave_penetration_to_coal(compiled, ka, kb):
    """Cylinders, boxes and cones among themselves: GJK, to 1e-10 m against Coal's 1e-6; an overlap is NaN
    (no depth: Coal's EPA gives it), and only an overlap is."""
    rng = np.random.default_rng(20 + ka * 5 + kb)
    out, d_coal, n_coal, _ = _pairs(compiled, rng, ka, kb, 300)
    apart = ~np.isnan(out[:, 0])
    assert apart.sum() > 40 and (~apart).sum() > 40
    np.testing.assert_allclose(out[apart, 0], d_coal[apart], rtol=0, atol=GJK)
    assert np.all(d_coal[~apart] < GJK)
    _witness_consistent(out[apart])
    far = apart & (d_coal > 1e-3)
    assert np.all(np.einsum("ij,ij->i", out[far, 7:10], n_coal[far]) > 1 - 1e-4)


def test_unsupported_geometries():
    assert all(pair_supported(a, b) for a in range(5) for b in range(5))
    assert shape_of(coal.Sphere(0.1))[0] == SPHERE
    assert shape_of(coal.Halfspace(np.array([0, 0, 1.0]), 0.0)) is None
    assert shape_of(coal.Ellipsoid(0.1, 0.2, 0.3)) is None


# ------------------------------------------------------------------ robots: FK, fusion, scenes
def _scene_kernel(scene):
    return CompiledGeometry.build(scene.model, scene.geom_model, scene.robot_geometry_ids, scene.obstacle_geometry_ids)


def test_which_robots_have_a_kernel(panda, arm):
    sphere = [Sphere([0.4, 0.0, 0.5], 0.05)]
    assert _scene_kernel(CollisionScene(arm, sphere)) is not None
    k = _scene_kernel(CollisionScene(panda, sphere + [Box([0.5, 0.3, 0.3], [0.1, 0.2, 0.3])]))
    assert k is not None
    # The Panda's capsule triples fuse (the hand's does not: its cylinder's URDF rotation is rounded, so its
    # end spheres sit 6e-5 m off its caps).
    assert "11 capsule" in k.describe() and "2 cylinder" in k.describe()
    assert _scene_kernel(CollisionScene(arm, [Box([0.1, 0.0, 0.0], [0.02, 0.02, 0.02])])) is not None
    # Meshes (hulls): none.
    assert _scene_kernel(CollisionScene(load_robot("panda", collision="mesh"), sphere)) is None
    assert _scene_kernel(CollisionScene(load_robot("ur5"), sphere)) is None


def _rubu():
    """A continuous joint about an unaligned axis (the binding takes no axis: its default (1, 0, 0))."""
    return pin.JointModelRevoluteUnboundedUnaligned()


def test_the_scene_setting(panda):
    """``kernels`` is a read-only setting of the scene; point clouds and mesh robots keep Coal."""
    from lfdpso_pin.world.collision import PointCloud

    scene = CollisionScene(panda, [Sphere([0.4, 0.0, 0.5], 0.05)])
    assert scene.kernels and scene.compiled is not None
    with pytest.raises(AttributeError, match="read-only"):
        scene.kernels = False
    coal_scene = scene.with_settings(kernels=False)
    assert not coal_scene.kernels and coal_scene.compiled is None
    assert scene.with_obstacles([Sphere([0.3, 0.0, 0.5], 0.05)]).compiled is not None
    cloud = PointCloud(np.array([[0.5, 0.0, 0.5], [0.5, 0.02, 0.5]]), resolution=0.01)
    assert CollisionScene(panda, [Sphere([0.4, 0.0, 0.5], 0.05), cloud]).compiled is None
    assert CollisionScene(load_robot("panda", collision="mesh"), [Sphere([0.4, 0.0, 0.5], 0.05)]).compiled is None


def _random_model(rng):
    """A chain of every supported joint kind, with random placements and unaligned axes."""
    model = pin.Model()
    axis = lambda: (lambda a: a / np.linalg.norm(a))(rng.normal(size=3))
    joints = [
        pin.JointModelRX(),
        pin.JointModelRY(),
        pin.JointModelRZ(),
        pin.JointModelRevoluteUnaligned(axis()),
        pin.JointModelRUBZ(),
        _rubu(),
        pin.JointModelPX(),
        pin.JointModelPrismaticUnaligned(axis()),
        pin.JointModelRUBX(),
        pin.JointModelPZ(),
    ]
    parent = 0
    for i, jm in enumerate(joints):
        parent = model.addJoint(parent if i != 5 else 2, jm, _random_placement(rng, 0.2), f"j{i}")  # a branch at 5
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    gm = pin.GeometryModel()
    for j in range(1, model.njoints):
        for k in range(2):
            g = [coal.Sphere(0.02), coal.Capsule(0.02, 0.05), coal.Box(0.02, 0.03, 0.04)][(j + k) % 3]
            gm.addGeometryObject(pin.GeometryObject(f"g{j}_{k}", j, _random_placement(rng, 0.1), g))
    return model, gm


def test_fk_and_jacobians_equal_pinocchio_on_every_joint_kind(compiled):
    rng = np.random.default_rng(11)
    model, gm = _random_model(rng)
    obs = gm.addGeometryObject(
        pin.GeometryObject("obs", 0, pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3])), coal.Sphere(0.05))
    )
    k = CompiledGeometry.build(model, gm, list(range(obs)), [obs], fuse=False)
    assert k is not None
    Q = np.array([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)) for _ in range(20)])
    P = k.placements(Q)
    data, gd = model.createData(), gm.createData()
    for q, rows in zip(Q, P):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        for s, sh in enumerate(k.shapes[: k.n_robot]):
            M = gd.oMg[sh.sources[0]]
            np.testing.assert_allclose(rows[s], placement_row(M), atol=1e-12)
    # Jacobians: the gradient of every (shape, obstacle) distance equals n^T J from Pinocchio's Jacobian
    # of the shape's joint shifted to the witness point.
    pairs = [(s, k.n_robot) for s in range(k.n_robot)]
    for q in Q[:5]:
        d, g = k.pair_distances(q[None], pairs, gradient=True)
        pin.computeJointJacobians(model, data, q)
        out = compiled.pair_batch(
            k._kind,
            k._prm,
            np.repeat(k.placements(q[None]), len(pairs), 0),
            np.array([a for a, _ in pairs]),
            np.array([b for _, b in pairs]),
        )
        for (s, _), row, grad in zip(pairs, out, g[0]):
            j = k.shapes[s].joint
            J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)
            p, n = row[1:4], row[7:10]
            Jp = J[:3] - pin.skew(p) @ J[3:]  # the world-aligned point velocity at p
            np.testing.assert_allclose(grad, n @ Jp, atol=1e-12)


def _fd_gradient(fun, Q, nv, integrate, h=1e-7):
    """Central differences of fun (B, G) along every tangent direction: (B, G, nv)."""
    out = np.empty((*fun(Q).shape, nv))
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = h
        out[..., i] = (fun(integrate(Q, e)) - fun(integrate(Q, -e))) / (2 * h)
    return out


def test_penetration_gradient_equals_finite_differences_and_coal(panda, arm):
    for robot, obstacles, margin in (
        (
            panda,
            [
                Sphere([0.45, 0.1, 0.45], 0.08),
                Box([0.3, -0.3, 0.4], [0.1, 0.15, 0.2]),
                Capsule([0.2, 0.2, 0.6], [0.2, 0.4, 0.6], 0.04),
                Cylinder([-0.3, 0.2, 0.5], 0.05, 0.4, rotation=_RY),
            ],
            0.05,
        ),
        (arm, [Sphere([0.15, -0.01, -0.05], 0.04), Sphere([0.10, -0.02, -0.14], 0.03)], 0.01),
    ):
        scene = CollisionScene(robot, obstacles, r_safe=0.001)
        k = _scene_kernel(scene)
        rng = np.random.default_rng(0)
        Q = rng.uniform(np.maximum(robot.lower, -3), np.minimum(robot.upper, 3), (3000, robot.nv))
        pen, g = k.penetration_gradient(Q, margin)
        keep = np.flatnonzero((pen > 1e-4).any(axis=1))[:150]
        assert keep.size > 30
        Qk = Q[keep]
        fd = _fd_gradient(lambda X, k=k, m=margin: k.penetration(X, m), Qk, robot.nv, lambda X, e: X + e)
        smooth = np.abs(fd - g[keep]).max(axis=2) < 1e-5  # away from switches of the closest pair
        assert smooth.mean() > 0.9
        active = pen[keep] > 1e-4
        assert (smooth | ~active).mean() > 0.9
        # Coal's witness-point gradient (CollisionScene.penetration_gradient), where Coal's distance is the
        # kernel's (apart; not the fused capsules' penetration, which is deeper than the parts').
        pc, gc = scene.penetration_gradient(Qk, margin)
        d_coal = scene.distances(Qk)
        same = (pc > 0) & (np.abs(pc - pen[keep]) < GJK) & (d_coal > 1e-4)
        assert same.sum() > 20
        # Spheres: unique witness points, closed forms on both sides. The other obstacles: Coal's witness
        # points come from GJK at its 1e-6 tolerance, or are not unique (a capsule parallel to a face).
        sph = same & np.array([isinstance(o, Sphere) for o in obstacles])[None, :]
        assert sph.sum() > 10
        np.testing.assert_allclose(g[keep][sph], gc[sph], atol=1e-9)
        err = np.abs(g[keep][same & ~sph] - gc[same & ~sph]).max(axis=-1, initial=0.0)
        assert err.size == 0 or (np.median(err) < 1e-6 and err.max() < 2e-3)


def test_scene_distances_equal_coal_apart_and_penetration_is_never_missed(panda):
    obstacles = [
        Sphere([0.45, 0.1, 0.45], 0.08),
        Box([0.3, -0.3, 0.4], [0.1, 0.15, 0.2]),
        Cylinder([-0.3, 0.2, 0.5], 0.05, 0.4, rotation=_RY),
        Cone([0.0, 0.5, 0.3], 0.1, 0.3),
    ]
    scene = CollisionScene(panda, obstacles, r_safe=0.001)
    k = _scene_kernel(scene)
    Q = np.random.default_rng(5).uniform(panda.lower, panda.upper, (1500, panda.nv))
    dk, dc = k.distances(Q), scene.distances(Q)
    # NaN: the hand's cylinder (GJK) overlaps the box, cylinder or cone; Coal gives the depth.
    nan = np.isnan(dk)
    assert nan.any() and np.all(dc[nan] < GJK)
    apart = (dc > 1e-6) & ~nan
    assert (dc < 0).sum() > 100
    np.testing.assert_allclose(dk[apart], dc[apart], rtol=0, atol=GJK)
    assert np.all(dk[(dc < -GJK) & ~nan] < 0) and np.all(dc[dk < -GJK] < 0)
    # Capped: exact below the cap, the cap above it.
    capped = k.distances(Q, 0.02)
    np.testing.assert_array_equal(capped[~nan], np.minimum(dk, 0.02)[~nan])
    # Each row on its own: the same bits as in the batch.
    np.testing.assert_array_equal(k.distances(Q[7:8]), dk[7:8])


def test_static_links_and_self_collision_pairs(panda):
    scene = CollisionScene(panda, [Sphere([0.0, 0.0, 0.05], 0.05), Sphere([0.5, 0.0, 0.5], 0.05)])
    k = _scene_kernel(scene)
    # The base link (universe joint) is measured once and is the minimum near the base.
    assert np.isfinite(k.static_distance).all()
    Q = np.random.default_rng(2).uniform(panda.lower, panda.upper, (200, panda.nv))
    dc = scene.distances(Q)
    np.testing.assert_allclose(k.distances(Q)[dc[:, 0] > 0, 0], dc[dc[:, 0] > 0, 0], atol=EXACT)
    # Self pairs: link capsules against each other, against Coal on the placed shapes, and the gradient
    # (both shapes move) against finite differences.
    caps = [i for i, s in enumerate(k.shapes[: k.n_robot]) if s.kind == CAPSULE and s.joint > 0]
    pairs = [(a, b) for a in caps for b in caps if k.shapes[b].joint >= k.shapes[a].joint + 2]
    d, g = k.pair_distances(Q, pairs, gradient=True, margin=np.inf)
    P = k.placements(Q[:20])
    for q_rows, drow in zip(P, d[:20]):
        for (a, b), dab in zip(pairs, drow):
            Ma = pin.SE3(q_rows[a, :9].reshape(3, 3), q_rows[a, 9:])
            Mb = pin.SE3(q_rows[b, :9].reshape(3, 3), q_rows[b, 9:])
            ga = coal.Capsule(k.shapes[a].prm[0], 2 * k.shapes[a].prm[1])
            gb = coal.Capsule(k.shapes[b].prm[0], 2 * k.shapes[b].prm[1])
            assert dab == pytest.approx(_coal(ga, Ma, gb, Mb)[0], abs=EXACT)
    fd = _fd_gradient(lambda X: k.pair_distances(X, pairs), Q[:30], panda.nv, lambda X, e: X + e)
    assert (np.abs(-fd - g[:30]).max(axis=2) < 1e-5).mean() > 0.95  # the gradient of max(0, inf - d) is -dd/dq
    with pytest.raises(ValueError, match="out of range"):
        k.pair_distances(Q[:1], [(0, len(k.shapes))])


def test_import_does_not_load_numba():
    code = "import sys, lfdpso_pin; from lfdpso_pin import kernels; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------ the planner on the kernels
def test_plans_on_the_kernels_are_deterministic_and_match_coals(arm, mpg, monkeypatch):
    from lfdpso_pin import LfdPsoPlanner
    from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    assert planner.scene.compiled is not None
    a, b = planner.plan(PAPER_QUERY, seed=0), planner.plan(PAPER_QUERY, seed=0)
    assert a.success and a.report.planner.fitness_distances == "compiled" and a.report.fitness.coal_repairs == 0
    np.testing.assert_array_equal(a.q, b.q)
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "0")
    coal_planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    assert coal_planner.scene.compiled is None
    c = coal_planner.plan(PAPER_QUERY, seed=0)
    assert c.success and c.report.planner.fitness_distances == "coal" and c.report.fitness.coal_repairs is None
    assert a.report.fitness.final == pytest.approx(c.report.fitness.final, rel=0.05)
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "yes")
    with pytest.raises(LfdPsoError, match="LFDPSO_PIN_KERNELS must be 0 or 1"):
        LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")


def test_coal_repairs_a_plan_the_kernels_pass(arm, mpg, monkeypatch):
    """Kernels that see the obstacles 3 mm thinner than Coal does (a stand-in for any disagreement): the
    polished plan is in contact by Coal's verdict, Coal sees the penetration the kernels miss, and the
    Coal polish makes it clear; the report counts the repair."""
    from lfdpso_pin import LfdPsoPlanner
    from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY

    planner = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space="joint")
    g = planner.scene.compiled.geometry
    pen, pen_grad = g.penetration, g.penetration_gradient
    monkeypatch.setattr(g, "penetration", lambda Q, m: pen(Q, m - 0.003))
    monkeypatch.setattr(g, "penetration_gradient", lambda Q, m: pen_grad(Q, m - 0.003))
    plan = planner.plan(PAPER_QUERY, seed=0)
    repair = [s for s in plan.report.stages if s.stage == "coal-repair"]
    assert plan.report.fitness.coal_repairs == 1 and repair[0].accepted
    assert plan.success and plan.collision_free


def test_lazy_rotations_give_the_bits_of_fully_placed_shapes(panda, compiled):
    """The batch evaluation places a configuration's shape rotations only once a pair passes the bounding-sphere
    test: every distance must be, to the bit, the minimum of the pairs measured on fully placed shapes
    (:meth:`CompiledGeometry.placements`, compared with Pinocchio above). Spheres near and far from the arm, so
    that configurations that skip the rotations are followed by ones that need them (stale rotations would
    show); the pairs are closed forms, so their value does not depend on where a search stops."""
    obstacles = [Sphere([0.45, 0.1, 0.45], 0.08), Sphere([0.0, 0.3, 0.9], 0.05), Sphere([2.0, 2.0, 2.0], 0.1)]
    k = _scene_kernel(CollisionScene(panda, obstacles, r_safe=0.001))
    Q = np.random.default_rng(8).uniform(panda.lower, panda.upper, (300, panda.nv))
    moving = [s for s in range(k.n_robot) if k.shapes[s].joint > 0]
    pairs = [(s, o) for o in range(k.n_robot, len(k.shapes)) for s in moving]
    P = np.repeat(k.placements(Q), len(pairs), axis=0)
    pa, pb = np.tile([a for a, _ in pairs], len(Q)), np.tile([b for _, b in pairs], len(Q))
    ref = compiled.pair_batch(k._kind, k._prm, P, pa, pb)[:, 0].reshape(len(Q), len(obstacles), len(moving))
    ref = np.minimum(ref.min(axis=2), k.static_distance)
    for cap in (np.inf, 0.05):
        d = k.distances(Q, cap)
        near = ref < cap
        assert near.any() and (np.isinf(cap) or (~near).any())
        np.testing.assert_array_equal(d[near], ref[near])
        np.testing.assert_array_equal(d[~near], cap)
