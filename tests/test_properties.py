"""Property tests (hypothesis) of the invariants the planner relies on.

* the endpoints of a trajectory stay fixed for any modification (eq. 8);
* the fitness is >= 0 (eq. 9-14: weights >= 0, every term a sum of absolute values or counts);
* the swarm's best fitness never increases from one iteration to the next;
* a zero modification gives the LfD trajectory's own fitness (checked against loops written here);
* sub-step checking never reports a path collision-free when one of its waypoints collides.

Examples are derandomized and not stored (``database=None``), so every run checks the same cases
and writes nothing; small problems keep the file well under 30 s.
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lfdpso_pin.collision import CollisionScene, Sphere, interpolate_path
from lfdpso_pin.fitness import (
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    SphereObstacles,
    VelocityLimit,
    trajectory,
)
from lfdpso_pin.planner import LfdPsoPlanner
from lfdpso_pin.swarm import PSO, GaussianSwarm

SETTINGS = dict(deadline=None, database=None, derandomize=True)
finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
positive = st.floats(1e-3, 5.0, allow_nan=False, allow_infinity=False)
weights = st.floats(0.0, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def modification_problem(draw, raw=None):
    """(parameterization, P_lfd (N, d), X (S, n_params))."""
    n = draw(st.integers(3, 12))
    d = draw(st.integers(1, 4))
    if raw is None:
        raw = draw(st.booleans())
    if raw:
        mod = RawModification(n, d)
    else:
        mod = RBFModification(n, d, n_basis=draw(st.integers(1, n - 2)))
    s = draw(st.integers(1, 5))
    P_lfd = draw(arrays(float, (n, d), elements=finite))
    X = draw(arrays(float, (s, mod.n_params), elements=st.floats(-1e3, 1e3, allow_nan=False)))
    return mod, P_lfd, X


# ---------------------------------------------------------------------------------- endpoints
@settings(max_examples=60, **SETTINGS)
@given(modification_problem())
def test_endpoints_stay_fixed_for_any_modification(problem):
    mod, P_lfd, X = problem
    P_mod = mod.decode(X)
    assert P_mod.shape == (len(X), mod.n_waypoints, mod.dim)
    assert np.all(P_mod[:, 0] == 0.0) and np.all(P_mod[:, -1] == 0.0)
    P = trajectory(P_lfd, P_mod)
    assert np.array_equal(P[:, 0], np.broadcast_to(P_lfd[0], P[:, 0].shape))
    assert np.array_equal(P[:, -1], np.broadcast_to(P_lfd[-1], P[:, -1].shape))


@settings(max_examples=8, **SETTINGS)
@given(
    seed=st.integers(0, 2**32 - 1),
    space=st.sampled_from(["cartesian", "joint"]),
    parameterization=st.sampled_from(["rbf", "raw"]),
)
def test_planned_trajectory_keeps_start_and_goal(robot, mpg, seed, space, parameterization):
    obstacles = [[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]]
    planner = LfdPsoPlanner(
        robot, mpg, obstacles, space=space, parameterization=parameterization, particles=6, iterations=3
    )
    plan = planner.plan([0.12, -0.04, 0.04], seed=seed)
    for a, b in ((plan.q, plan.q_lfd), (plan.ee, plan.ee_lfd)):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[-1], b[-1])


# ----------------------------------------------------------------------------- fitness >= 0
@st.composite
def fitness_problem(draw):
    mod, P_lfd, X = draw(modification_problem())
    d = mod.dim
    n_obs = draw(st.integers(1, 3))
    centers = draw(arrays(float, (n_obs, d), elements=finite))
    radii = draw(arrays(float, (n_obs,), elements=positive))
    terms = [
        MinModification(draw(weights), length_unit=draw(st.sampled_from([1.0, 0.01]))),
        MinAcceleration(draw(weights), dt=draw(positive)),
        SphereObstacles(
            centers,
            radii,
            r_safe=draw(st.floats(0.0, 0.01)),
            penalty=draw(st.sampled_from(["graded", "binary"])),
            weight=draw(weights),
        ),
        JointLimits(np.full(d, -1.0), np.full(d, 1.0), weight=draw(weights)),
        VelocityLimit(draw(positive), weight=draw(weights)),
    ]
    return Fitness(terms), mod, P_lfd, X


@settings(max_examples=60, **SETTINGS)
@given(fitness_problem())
def test_fitness_is_non_negative(problem):
    fitness, mod, P_lfd, X = problem
    P_mod = mod.decode(X)
    P = P_lfd + P_mod
    f = fitness(P, P_mod)
    assert f.shape == (len(X),) and np.all(f >= 0.0)
    for name, v in fitness.breakdown(P, P_mod).items():
        assert np.all(v >= 0.0), name
    assert np.all(fitness.objective(P_lfd, mod)(X) >= 0.0)


# ------------------------------------------------------------------------ zero modification
def _reference_fitness(P, w_mod, w_acc, w_obs, centers, radii, r_safe, penalty, unit):
    """Eq. (10)-(14) for one trajectory P (N, d) with P_mod = 0, as explicit loops."""
    N, d = P.shape
    acc = 0.0
    for n in range(1, N - 1):
        for j in range(d):
            acc += abs(P[n + 1, j] - 2.0 * P[n, j] + P[n - 1, j])
    obs = 0.0
    for n in range(1, N - 1):
        for c, r in zip(centers, radii):
            dist = float(np.sqrt(sum((P[n, j] - c[j]) ** 2 for j in range(d))))
            if penalty in ("binary", "graded"):  # graded = the count + the depth
                obs += 1.0 if dist < r + r_safe else 0.0
            if penalty in ("graded", "depth"):
                obs += max(0.0, r + r_safe - dist) / unit
    return w_mod * 0.0 + w_acc * acc / unit + w_obs * obs


@settings(max_examples=50, **SETTINGS)
@given(problem=modification_problem(), data=st.data())
def test_zero_modification_gives_the_lfd_fitness(problem, data):
    mod, P_lfd, _ = problem
    d = mod.dim
    n_obs = data.draw(st.integers(1, 3))
    # Obstacles near the path, so that some waypoints are inside and the obstacle term counts.
    idx = data.draw(st.lists(st.integers(0, mod.n_waypoints - 1), min_size=n_obs, max_size=n_obs))
    centers = P_lfd[idx] + data.draw(arrays(float, (n_obs, d), elements=st.floats(-1.0, 1.0)))
    radii = data.draw(arrays(float, (n_obs,), elements=positive))
    penalty = data.draw(st.sampled_from(["graded", "binary", "depth"]))
    unit = data.draw(st.sampled_from([1.0, 0.01]))
    r_safe = data.draw(st.sampled_from([0.0, 0.001]))
    w = [data.draw(weights) for _ in range(3)]
    fitness = Fitness(
        [
            MinModification(w[0], length_unit=unit),
            MinAcceleration(w[1], length_unit=unit),
            SphereObstacles(centers, radii, r_safe, penalty=penalty, weight=w[2], length_unit=unit),
        ]
    )
    S = data.draw(st.integers(1, 4))
    got = fitness.objective(P_lfd, mod)(np.zeros((S, mod.n_params)))
    ref = _reference_fitness(P_lfd, *w, centers, radii, r_safe, penalty, unit)
    np.testing.assert_allclose(got, np.full(S, ref), rtol=1e-12, atol=1e-9)
    # ... and it is exactly the fitness of P_lfd itself with P_mod = 0.
    assert np.array_equal(got, fitness(np.repeat(P_lfd[None], S, 0), np.zeros((S, *P_lfd.shape))))
    assert fitness.breakdown(P_lfd[None], np.zeros((1, *P_lfd.shape)))["minmod"][0] == 0.0


# ---------------------------------------------------------------------------- swarm monotone
def _sphere(X):
    return (X**2).sum(axis=1)


def _rastrigin(X):
    return 10.0 * X.shape[1] + (X**2 - 10.0 * np.cos(2 * np.pi * X)).sum(axis=1)


def _abs_with_nan(X):
    f = np.abs(X).sum(axis=1)
    return np.where(X[:, 0] > 2.0, np.nan, f)  # NaN counts as +inf; must not break monotonicity


@st.composite
def swarms(draw):
    n = draw(st.integers(2, 12))
    it = draw(st.integers(1, 15))
    seed = draw(st.integers(0, 2**32 - 1))
    topology = draw(st.sampled_from(["gbest", "ring"]))
    v_max = draw(st.one_of(st.none(), positive))
    if draw(st.booleans()):
        return GaussianSwarm(n, it, topology=topology, neighbors=1, v_max=v_max, seed=seed)
    variant = draw(st.sampled_from(["constriction", "inertia", "paper"]))
    return PSO(n, it, variant=variant, topology=topology, neighbors=1, v_max=v_max, seed=seed)


@settings(max_examples=60, **SETTINGS)
@given(
    opt=swarms(),
    fun=st.sampled_from([_sphere, _rastrigin, _abs_with_nan]),
    dim=st.integers(1, 6),
    x0=st.floats(-3.0, 3.0),
    sigma=positive,
    bounded=st.booleans(),
)
def test_swarm_best_fitness_never_increases(opt, fun, dim, x0, sigma, bounded):
    seen = []

    def callback(it, best_x, best_f):
        # Evaluated independently: the reported best is the fitness of the reported position.
        f = float(fun(best_x[None])[0])
        assert best_f == (np.inf if np.isnan(f) else f)
        seen.append(best_f)

    bounds = (-4.0, 4.0) if bounded else None
    res = opt.minimize(fun, np.full(dim, x0), sigma, bounds=bounds, callback=callback)
    h = res.history
    assert h.shape == (opt.iterations + 1,)
    assert np.all(h[1:] <= h[:-1]), h  # not np.diff: inf - inf is NaN
    assert list(h[1:]) == seen and h[-1] == res.fun
    f = float(fun(res.x[None])[0])
    assert res.fun == (np.inf if np.isnan(f) else f)


# ------------------------------------------------------------------------ sub-step checking
@settings(max_examples=25, **SETTINGS)
@given(data=st.data())
def test_substep_check_never_clears_a_colliding_waypoint(robot, data):
    n = data.draw(st.integers(2, 6))
    lo, hi = robot.lower, robot.upper
    Q = np.column_stack(
        [data.draw(arrays(float, (n,), elements=st.floats(float(lo[j]), float(hi[j])))) for j in range(robot.nq)]
    )
    hit = data.draw(st.integers(0, n - 1))
    # A sphere around a point of a link at waypoint `hit`: the link's frame origin or a point
    # between two consecutive frames (the cylinders run along them).
    frames = robot.frame_positions(Q[hit], ["link2", "link3", "link4", "end_effector"])
    k = data.draw(st.integers(0, len(frames) - 2))
    s = data.draw(st.floats(0.0, 1.0))
    center = frames[k] + s * (frames[k + 1] - frames[k])
    radius = data.draw(st.floats(0.002, 0.03))
    scene = CollisionScene(robot, [Sphere(center, radius)])
    assume(scene.distances(Q[hit])[0] < 0.0)  # the waypoint really is in contact
    substeps = data.draw(st.one_of(st.just(None), st.integers(0, 5)))
    if substeps is None:
        assume(scene.substeps_for(Q) <= 200)  # keep the automatic count small
    report = scene.check_path(Q, substeps)
    assert report["collision_free"] is False
    assert report["colliding_waypoints"][hit]
    assert report["min_distance"] < 0.0 and report["waypoint_clearance"][hit] < 0.0
    segs = report["colliding_segments"]
    if n > 1:
        assert segs[max(hit - 1, 0)] and segs[min(hit, n - 2)]  # both segments touching it


@settings(max_examples=40, **SETTINGS)
@given(Q=arrays(float, st.tuples(st.integers(2, 6), st.integers(1, 4)), elements=finite), k=st.integers(0, 6))
def test_interpolated_path_keeps_every_waypoint(Q, k):
    dense = interpolate_path(Q, k)
    assert dense.shape == ((len(Q) - 1) * (k + 1) + 1, Q.shape[1])
    assert np.array_equal(dense[:: k + 1], Q)


@settings(max_examples=8, **SETTINGS)
@given(seed=st.integers(0, 2**32 - 1), radius=st.floats(0.02, 0.05))
def test_cartesian_plan_never_collision_free_with_a_waypoint_inside(robot, mpg, seed, radius):
    # A short swarm leaves some waypoints inside the sphere on the LfD path (or not); whatever
    # happens, the plan's flags must agree with a direct check of its end-effector waypoints.
    obstacles = np.array([[0.15, -0.01, -0.05, radius]])
    plan = LfdPsoPlanner(robot, mpg, obstacles, particles=5, iterations=2).plan([0.12, -0.04, 0.04], seed=seed)
    d = np.linalg.norm(plan.ee[:, None, :] - obstacles[None, :, :3], axis=2) - obstacles[None, :, 3]
    if np.any(d < 0.0):
        assert not plan.collision_free and not plan.report.ee.collision_free
    if plan.collision_free:
        assert np.all(d >= 0.0)
