"""Analytic gradients of the fitness against central finite differences.

Tolerance of a central difference with step h on a function f: truncation ``h^2 |f'''| / 6`` plus
rounding/solver noise ``delta / h``. For the closed-form terms (numpy only) ``delta ~ 1e-16 |f|``,
so with h = 1e-6 the error is below ~1e-9 relative and we test at 1e-6 relative. For the
whole-arm distance the noise is that of Coal's GJK/EPA, whose default tolerance is 1e-6 relative to
the shapes (about 1e-7 m for our 0.1 m scale), and ``|d'''|`` is bounded by the arm's lever arms
(< 1.5 m/rad^3 for these arms): with h = 1e-4 the error is below 1e-7 / 1e-4 + 1e-8 * 1.5 / 6 ~
1e-3 m/rad, the absolute tolerance used below (gradients are O(0.1-1) m/rad).
The distance is the minimum over links, non-differentiable where the closest link switches:
samples where the one-sided differences disagree are skipped, and most samples must be kept.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import LfdPsoPlanner, load_robot
from lfdpso_pin.collision import Box, CollisionScene, Cylinder, Sphere
from lfdpso_pin.fitness import (
    HINGE_BUFFERS,
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    Reach,
    SphereObstacles,
    VelocityLimit,
)
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY

GJK_NOISE = 1e-7  # m: Coal's 1e-6 relative tolerance at a 0.1 m shape scale
H_ARM = 1e-4


def _fd(f, x, h):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        g.flat[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def _obstacles_near_the_arm(robot, q, rng, kind="sphere+box"):
    """A sphere centred on a joint origin (penetrating) and a box near another one; or two
    cylinders of random orientation there (their flat ends and rims have their own gradients)."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    origins = [data.oMi[j].translation.copy() for j in range(2, robot.model.njoints)]
    a, b = rng.choice(len(origins), 2)
    if kind == "cylinder":
        return [
            Cylinder(origins[k] + rng.normal(0, s, 3), 0.03, 0.06, pin.exp3(rng.normal(0, 1.0, 3)))
            for k, s in ((a, 0.01), (b, 0.03))
        ]
    return [
        Sphere(origins[a] + rng.normal(0, 0.01, 3), 0.04),
        Box(origins[b] + rng.normal(0, 0.03, 3), [0.03, 0.02, 0.04]),
    ]


@pytest.mark.parametrize("kernels", [False, True], ids=["coal", "compiled"])
@pytest.mark.parametrize(
    "name, kind",
    [("paper-arm", "sphere+box"), ("ur5", "sphere+box"), ("panda", "sphere+box"), ("panda", "cylinder")],
)
def test_penetration_gradient_matches_finite_differences(name, kind, kernels):
    """Coal's path against differences of Coal's distances; the compiled path (where the scene has one)
    against differences of its own penetration, which is Coal's distance wherever the arm is clear."""
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    margin = 0.05
    tested = penetrating = 0
    for _ in range(12):
        q = rng.uniform(robot.lower, robot.upper)
        scene = CollisionScene(robot, _obstacles_near_the_arm(robot, q, rng, kind), r_safe=0.01, kernels=kernels)
        assert (scene.compiled is not None) == (kernels and name != "ur5")  # the UR5's links are hulls
        pen, grad = scene.penetration_gradient(q, margin)
        assert pen.shape == (2,) and grad.shape == (2, robot.model.nv)
        # the penetration itself is max(0, margin - exact distance)
        ref = np.maximum(margin - scene.distances(q), 0.0)
        if scene.compiled is None:
            np.testing.assert_allclose(pen, ref, rtol=0, atol=1e-12)
            d = scene.distances
        else:  # Coal's where the arm is clear, a penalty wherever Coal has one
            clear = scene.distances(q) >= 0
            np.testing.assert_allclose(pen[clear], ref[clear], rtol=0, atol=2e-6)
            assert np.all((pen > 0) == (ref > 0))

            def d(x, scene=scene):
                return margin - scene.penetration_gradient(x, margin)[0]

        for o in np.flatnonzero(pen > 0):

            def f(x, o=o, d=d):
                return d(x)[o]

            fd = _fd(f, q, H_ARM)
            fwd = np.array([(f(q + H_ARM * e) - f(q)) / H_ARM for e in np.eye(robot.nq)])
            bwd = np.array([(f(q) - f(q - H_ARM * e)) / H_ARM for e in np.eye(robot.nq)])
            tol = GJK_NOISE / H_ARM + H_ARM**2 * 1.5 / 6 + 1e-3
            if np.abs(fwd - bwd).max() > 10 * tol:
                continue  # the closest link switches here: no derivative
            np.testing.assert_allclose(-grad[o], fd, rtol=1e-2, atol=tol)
            tested += 1
            penetrating += d(q)[o] < 0
    assert tested >= 8 and penetrating >= 3


def _cartesian_fitness(rng):
    centers = rng.uniform(-0.05, 0.05, (2, 3))
    return Fitness(
        [
            MinModification(10.0, length_unit=0.01),
            MinAcceleration(10.0, length_unit=0.01),
            SphereObstacles(centers, [0.04, 0.03], 0.001, penalty="graded", length_unit=0.01),
            Reach([0, 0, 0], 0.06, length_unit=0.01),
            VelocityLimit(0.01),
        ]
    )


@pytest.mark.parametrize("smooth", [0.0, 1e-2])
@pytest.mark.parametrize("param", ["raw", "rbf"])
def test_closed_form_terms_and_chain_rule(smooth, param):
    rng = np.random.default_rng(5)
    N = 12
    P_lfd = np.cumsum(rng.normal(0, 0.01, (N, 3)), axis=0)
    mod = RawModification(N, 3) if param == "raw" else RBFModification(N, 3, n_basis=4)
    fitness = _cartesian_fitness(rng)
    fitness.terms.append(JointLimits(-0.03 * np.ones(3), 0.03 * np.ones(3), weight=100.0, name="limits"))
    fitness = Fitness(fitness.terms)
    fg = fitness.objective_and_grad(P_lfd, mod, smooth)
    f_true = fitness.objective(P_lfd, mod)
    x = rng.normal(0, 0.01, mod.n_params)
    f, g = fg(x)
    if smooth == 0.0:
        np.testing.assert_allclose(f, f_true(x[None]), rtol=1e-12)  # the true value
    fd = _fd(lambda y: fg(y)[0][0], x, 1e-7)
    np.testing.assert_allclose(g[0], fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


@pytest.mark.parametrize("space", ["cartesian", "joint"])
def test_planner_fitness_gradient_paper_arm(arm, mpg, space):
    """The planner's own fitness (whole arm in joint space), RBF chain rule, at a colliding path."""
    prob = LfdPsoPlanner(arm, mpg, PAPER_OBSTACLES, space=space).problem(PAPER_QUERY)
    fg = prob.fitness.objective_and_grad(prob.P_lfd, prob.modification)
    rng = np.random.default_rng(0)
    x = rng.normal(0, 0.003, prob.modification.n_params)
    f, g = fg(x)
    h = 1e-6
    f0 = f[0]
    fd = _fd(lambda y: fg(y)[0][0], x, h)
    # Kinks: the count of eq. (13) jumps where a waypoint crosses the margin, and the L1 terms and
    # the closest link switch slope; skip coordinates whose one-sided differences disagree.
    fwd = np.array([(fg(x + h * e)[0][0] - f0) / h for e in np.eye(x.size)])
    bwd = np.array([(f0 - fg(x - h * e)[0][0]) / h for e in np.eye(x.size)])
    jumps = np.abs(fwd - bwd) > 1e-4 * np.abs(fd).max()
    assert (~jumps).sum() >= 0.6 * x.size
    scale = np.abs(fd[~jumps]).max()
    atol = GJK_NOISE / h * 1000 / 0.01 if space == "joint" else 1e-6 * scale  # W_obsavo / length_unit
    np.testing.assert_allclose(g[0][~jumps], fd[~jumps], rtol=1e-3, atol=max(atol, 1e-6 * scale))


def test_surrogate_drops_the_count_and_widens_the_margin():
    rng = np.random.default_rng(1)
    term = SphereObstacles([[0.0, 0.0, 0.0]], [0.05], 0.001, penalty="graded")
    sur = term.surrogate(0.002, midpoints=False)
    assert sur.penalty == "depth" and sur.r_safe == pytest.approx(0.003)
    assert sur.hinge_width == pytest.approx(HINGE_BUFFERS * 0.002)
    P = rng.normal(0, 0.05, (3, 6, 3))
    v, g, _ = sur.value_and_grad(P, P)
    fd = _fd(lambda y: sur.value_and_grad(y[None], y[None])[0][0], P[0], 1e-7)
    np.testing.assert_allclose(g[0], fd, rtol=1e-5, atol=1e-6)
