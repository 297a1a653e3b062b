"""Self-collision (#30, item 1), checked against Pinocchio + Coal on the SRDF-filtered pairs of the robot's own
collision model (the user's shapes as they are, no capsule fusion, no bounds): pairs, distances, gradients,
path checks, and every place the arm is checked (refusals, the goal IK, the fitness, the verdict, the search's
validity test, the reactive planner)."""

import pickle
import subprocess
import sys
import threading
import warnings

import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import (
    ConfigurationGoal,
    ExtrapolationWarning,
    InfeasibleError,
    LfdPsoPlanner,
    Robot,
    RobotLoadError,
    SelfCollision,
    Sphere,
    example_robot_data_dir,
    load_robot,
)
from lfdpso_pin.fitness import SelfCollisionTerm
from lfdpso_pin.paper import PAPER_QUERY
from lfdpso_pin.reactive import ReactivePlanner

FINGERS_OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
PANDA = example_robot_data_dir() / "example-robot-data" / "robots" / "panda_description"
SRDF = PANDA / "srdf" / "panda.srdf"
# Starts and goals clear of self-collision whose minimum-jerk LfD crosses it (found among 3000 random pairs of
# configurations, 0.2 % of them): panda_link1 against panda_link6 at 4.8 mm and 10.9 mm deep.
THROUGH_ITSELF = [
    ([-0.51, 1.283, -2.853, -0.707, -2.346, 2.397, -0.718], [-0.413, 1.288, 0.728, -2.501, -1.907, 1.476, -0.415]),
    ([-0.762, 1.609, -1.742, -2.598, -1.639, 0.775, 0.861], [-1.478, -0.093, 2.196, -2.717, -1.814, 0.688, 0.249]),
]


class Independent:
    """Pinocchio + Coal on the robot's own collision model: every pair minus the SRDF's (pin.removeCollisionPairs)."""

    def __init__(self, robot, srdf=SRDF):
        self.robot, self.model = robot, robot.model
        self.gm = robot.collision_model.copy()
        self.gm.removeAllCollisionPairs()
        self.gm.addAllCollisionPairs()
        if srdf is not None:
            pin.removeCollisionPairs(self.model, self.gm, str(srdf), False)
        self.data, self.gd = self.model.createData(), self.gm.createData()

    def links(self, k):
        cp, frames, go = self.gm.collisionPairs[k], self.model.frames, self.gm.geometryObjects
        return tuple(sorted((frames[go[cp.first].parentFrame].name, frames[go[cp.second].parentFrame].name)))

    def link_pairs(self):
        return {self.links(k) for k in range(len(self.gm.collisionPairs))}

    def colliding(self, q):
        """The link pairs in contact at q."""
        pin.computeCollisions(self.model, self.data, self.gm, self.gd, np.asarray(q, float), False)
        return {self.links(k) for k, r in enumerate(self.gd.collisionResults) if r.isCollision()}

    def distance(self, q):
        pin.computeDistances(self.model, self.data, self.gm, self.gd, np.asarray(q, float))
        return min(r.min_distance for r in self.gd.distanceResults)

    def path_hits(self, Q, substeps=20):
        """Configurations in contact at the waypoints and ``substeps`` linear sub-steps per segment."""
        Q = np.asarray(Q, float)
        s = np.arange(substeps) / substeps
        dense = np.vstack(
            [(Q[:-1, None] + s[None, :, None] * (Q[1:] - Q[:-1])[:, None]).reshape(-1, Q.shape[1]), Q[-1:]]
        )
        return int(sum(bool(self.colliding(q)) for q in dense))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda", locked_joints=FINGERS_OPEN)


@pytest.fixture(scope="module")
def own(panda):
    return SelfCollision(panda)


@pytest.fixture(scope="module")
def indep(panda):
    return Independent(panda)


@pytest.fixture(scope="module")
def panda_mpg(panda, grid_mpg):
    return grid_mpg(panda)


def self_colliding_goals(panda, indep, n=3, seed=0):
    """Random configurations in self-collision by the independent check (panda.srdf pairs, fingers open)."""
    rng, out = np.random.default_rng(seed), []
    while len(out) < n:
        q = rng.uniform(panda.lower, panda.upper)
        if indep.colliding(q):
            out.append(q)
    return out


# ---------------------------------------------------------------------------- pairs
@pytest.mark.parametrize("locked", [True, False])
def test_pairs_are_the_srdf_pairs_fingers_locked_or_not(panda, locked):
    if locked:
        robot = panda
    else:  # the URDF with its finger joints free (nq 9), and the SRDF given as a user would
        robot = Robot.from_urdf(
            PANDA / "urdf" / "panda_collision.urdf",
            "panda_hand_tcp",
            package_dirs=[example_robot_data_dir()],
            srdf=SRDF,
        )
        assert robot.nq == 9 and robot.srdf == str(SRDF)
    sc = SelfCollision(robot)
    assert sc.source == "srdf" and sc.disabled_at_reference == []
    # The SRDF lists every adjacent pair of the Panda, so the pairs are Pinocchio's SRDF-filtered pairs, exactly.
    assert set(sc.link_pairs) == Independent(robot).link_pairs()
    assert len(sc.link_pairs) == 20 and ("panda_leftfinger", "panda_rightfinger") not in sc.link_pairs


def test_adjacent_links_and_one_body_are_never_paired(panda):
    robot = Robot.from_urdf(
        PANDA / "urdf" / "panda_collision.urdf", "panda_hand_tcp", package_dirs=[example_robot_data_dir()]
    )
    sc = SelfCollision(robot)
    parents = robot.model.parents
    for ja, jb in sc._pair_joints:
        assert ja != jb and parents[ja] != jb and parents[jb] != ja


def test_no_srdf_disables_the_pairs_in_contact_at_the_reference_and_says_so():
    robot = Robot.from_urdf(
        PANDA / "urdf" / "panda_collision.urdf", "panda_hand_tcp", package_dirs=[example_robot_data_dir()]
    )
    assert robot.srdf is None
    sc = SelfCollision(robot)
    assert sc.source == "reference configuration"
    # Independently: every pair (Pinocchio's), those in contact at q_ref are the disabled ones ...
    touching = Independent(robot, srdf=None).colliding(robot.configuration(robot.q_ref))
    joint = {f.name: f.parentJoint for f in robot.model.frames}
    parent = robot.model.parents
    adjacent = {(a, b) for a, b in touching if parent[joint[a]] == joint[b] or parent[joint[b]] == joint[a]}
    assert set(sc.disabled_at_reference) == touching - adjacent and sc.disabled_at_reference
    # ... and the rest are clear there.
    assert sc.clearance(robot.q_ref) >= 0


def test_a_plan_report_says_where_the_pairs_came_from(arm, mpg):
    """The paper arm has no SRDF: its report says so (and would name the pairs disabled at its home)."""
    plan = LfdPsoPlanner(arm, mpg, space="joint").plan(PAPER_QUERY)
    own, sc = plan.report.self_collision, SelfCollision(arm)
    assert own.pairs_source == "reference configuration" and own.srdf is None
    assert own.disabled_at_reference == tuple(sc.disabled_at_reference) and own.link_pairs == len(sc.link_pairs)
    assert own.min_distance_m == sc.check_path(arm.angles(plan.q))["min_distance"]


def test_bad_srdf_is_one_line():
    urdf = PANDA / "urdf" / "panda_collision.urdf"
    with pytest.raises(RobotLoadError, match="SRDF not found"):
        Robot.from_urdf(urdf, "panda_hand_tcp", package_dirs=[example_robot_data_dir()], srdf="/nonexistent.srdf")


# ---------------------------------------------------------------------------- distances and gradients
def test_distances_agree_with_coal_on_the_users_shapes(panda, own, indep):
    rng = np.random.default_rng(0)
    Q = rng.uniform(panda.lower, panda.upper, (300, panda.nv))
    ours = own.clearance(Q)
    ref = np.array([indep.distance(q) for q in Q])
    # Contact: the same verdict everywhere (a capsule is its cylinder and two end spheres).
    assert np.array_equal(ours < 0, ref < 0) and (ref < 0).sum() >= 10
    # Apart: the same distance, to GJK's tolerance (1e-6 relative to the shapes' size, ~0.1 m).
    apart = ref > 0
    assert np.abs(ours[apart] - ref[apart]).max() < 2e-6
    # The batched verdict is the same.
    assert np.array_equal(own.in_collision(Q), ref < 0)
    assert np.array_equal(own.in_collision(Q, margin=0.02), ref < 0.02)


@pytest.mark.parametrize("collision", ["primitive", "mesh"])
def test_gradient_matches_finite_differences(collision):
    robot = load_robot("panda", collision=collision, locked_joints=FINGERS_OPEN)
    sc = SelfCollision(robot)
    rng = np.random.default_rng(1)
    Q = rng.uniform(robot.lower, robot.upper, (1500, robot.nv))
    d = sc.distances(Q)
    rows = np.flatnonzero(((d < 0.03) & (d > -0.02)).any(axis=1))[:25]
    h, checked = 1e-6, 0
    for q in Q[rows]:
        pen, grad = sc.penetration_gradient(q[None], 0.03)
        for g in np.flatnonzero(pen[0] > 0):
            E = h * np.eye(robot.nv)
            fwd = (sc.distances(q + E)[:, g] - sc.distances(q[None])[0, g]) / h
            bwd = (sc.distances(q[None])[0, g] - sc.distances(q - E)[:, g]) / h
            if np.abs(fwd - bwd).max() > 1e-3 * max(1.0, np.abs(fwd).max()):
                continue  # a switch of the closest pair or witness point: d is not differentiable here
            fd = -(fwd + bwd) / 2  # of the penetration margin - d
            # Central differences: error ~ h^2 d''' + eps |d| / h, ~1e-9 here; Coal's own tolerance dominates.
            np.testing.assert_allclose(grad[0, g], fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
            checked += 1
    assert checked >= 15


def test_fitness_term_gradient_and_bounds_are_exact(panda, own):
    rng = np.random.default_rng(2)
    ref = np.linspace(panda.q_ref, rng.uniform(panda.lower, panda.upper), 12)
    P = ref[None] + rng.normal(0, 0.6, (4, 12, panda.nv)) * np.hanning(12)[None, :, None]
    term = SelfCollisionTerm(own, ref, penalty="depth", margin=0.02)
    plain = SelfCollisionTerm(own, None, penalty="depth", margin=0.02)  # no bounds: a yes/no test picks the pairs
    v0 = plain.value(P, P - ref)
    assert v0.max() > 0  # some particle penetrates
    for _ in range(3):  # the bounds carried between calls never change a value
        np.testing.assert_array_equal(term.value(P, P - ref), v0)
        P = P + rng.normal(0, 0.01, P.shape) * np.hanning(12)[None, :, None]
        v0 = plain.value(P, P - ref)
    v, G, _ = term.value_and_grad(P, P - ref)
    np.testing.assert_array_equal(v, v0)
    s = int(np.argmax(v))
    p, h, checked = P[s : s + 1], 1e-6, 0
    for n in range(1, 11):
        for j in range(panda.nv):
            E = np.zeros_like(p)
            E[0, n, j] = h
            f0, fp, fm = (term.value(x, x - ref)[0] for x in (p, p + E, p - E))
            fwd, bwd = (fp - f0) / h, (f0 - fm) / h
            if abs(fwd - bwd) > 1e-3 * max(1.0, abs(fwd)):
                continue  # a kink: a pair entering the margin, or the closest pair switching
            assert abs(G[s, n, j] - (fwd + bwd) / 2) <= 1e-5 * max(1.0, abs(fwd))
            checked += 1
    assert checked >= 20 and np.abs(G[s]).max() > 0


# ---------------------------------------------------------------------------- paths
def test_path_check_agrees_with_the_independent_check(panda, own, indep):
    rng = np.random.default_rng(3)
    for _ in range(6):
        Q = np.linspace(rng.uniform(panda.lower, panda.upper), rng.uniform(panda.lower, panda.upper), 6)
        c = own.check_path(Q, k=19)  # 20 equal parts per segment, as the independent check
        hits = indep.path_hits(Q, 20)
        assert c["colliding_substeps"] + int(c["colliding_waypoints"].sum()) == hits
        assert c["collision_free"] == (hits == 0) == own.path_clear(Q, k=19)
        default = own.check_path(Q)  # its own sub-steps: no pair's distance moves more than r_safe between checks
        if default["certified"]:  # the continuous motion is clear, hence every configuration of it
            assert hits == 0
        if hits:
            assert not default["collision_free"]


def test_path_minimum_is_exact(panda, own, indep, monkeypatch):
    from lfdpso_pin.world import self_collision

    def brute(Q, m):
        s = np.arange(m) / m
        dense = (Q[:-1, None] + s[None, :, None] * (Q[1:] - Q[:-1])[:, None]).reshape(-1, 7)
        return own.clearance(np.vstack([dense, Q[-1:]]))

    rng = np.random.default_rng(6)
    # Into itself: every sub-step below contact is measured, so the deepest one is found.
    Q = np.linspace(panda.q_ref, self_colliding_goals(panda, indep, n=1, seed=8)[0], 6)
    c = own.check_path(Q, k=39)
    assert c["min_distance"] < 0 and c["min_distance"] == brute(Q, 40).min()
    # Clear, with the exactness threshold raised to 1 m: the minimum over every sub-step, from a few of them.
    monkeypatch.setattr(self_collision, "EXACT_BELOW", 1.0)
    for _ in range(3):
        Q = np.linspace(panda.q_ref, np.clip(panda.q_ref + rng.uniform(-0.3, 0.3, 7), panda.lower, panda.upper), 6)
        c = own.check_path(Q, k=39)
        assert c["min_distance"] == brute(Q, 40).min() > 0
        assert tuple(sorted(c["pair"])) in own.link_pairs


# ---------------------------------------------------------------------------- the planner
def test_the_measured_cases_are_refused_naming_the_pair(panda, panda_mpg, indep):
    """#30: configuration goals in self-collision (panda.srdf, fingers open) were planned and reported SUCCESS."""
    planner = LfdPsoPlanner(panda, panda_mpg, space="joint")
    before = LfdPsoPlanner(panda, panda_mpg, space="joint")
    before.__dict__["_self_collision"] = None  # the planner as it was: no self-collision anywhere
    before._compose()  # its problem and report builders without it
    for q in self_colliding_goals(panda, indep):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            old = before.plan(ConfigurationGoal(q))
        assert old.success and indep.path_hits(old.q) > 0  # the defect: SUCCESS, in self-collision
        with pytest.raises(
            InfeasibleError, match=r"goal configuration is in self-collision between (\w+) and (\w+)"
        ) as e:
            planner.plan(ConfigurationGoal(q))
        a, b = e.value.args[0].split("between ")[1].split(" (")[0].split(" and ")
        assert tuple(sorted((a, b))) in indep.colliding(q)


def test_a_start_in_self_collision_is_refused(panda, panda_mpg, indep):
    q = self_colliding_goals(panda, indep, n=1, seed=5)[0]
    with pytest.raises(InfeasibleError, match="the start is in self-collision between"):
        LfdPsoPlanner(panda, panda_mpg, space="joint").plan(panda.fk(panda.q_ref), start=q)


@pytest.mark.parametrize("case", range(len(THROUGH_ITSELF)))
def test_a_motion_through_itself_is_fixed_or_fails_naming_the_pair(panda, panda_mpg, indep, case):
    start, goal = (np.array(x) for x in THROUGH_ITSELF[case])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        # Without the fitness term (weight 0) the LfD comes back: the verdict still sees it.
        blind = LfdPsoPlanner(panda, panda_mpg, space="joint", weights={"selfcol": 0.0}).plan(
            ConfigurationGoal(goal), start=start
        )
        plan = LfdPsoPlanner(panda, panda_mpg, space="joint").plan(ConfigurationGoal(goal), start=start)
    assert indep.path_hits(blind.q) > 0
    assert not blind.success and not blind.collision_free
    assert any(f.startswith("self-collision between panda_link1 and panda_link6") for f in blind.failures)
    assert blind.report.self_collision.min_distance_m < 0 and blind.report.self_collision.colliding_waypoints > 0
    # With it, the swarm and the polish move the arm out of itself, and the independent check agrees.
    assert plan.success and indep.path_hits(plan.q) == 0
    own = plan.report.self_collision
    assert own.collision_free and own.min_distance_m >= 0 and own.pairs_source == "srdf"
    # The typed report's flat form round-trips (plan files).
    assert type(plan.report).from_dict(plan.report.to_dict()).self_collision == own


def test_the_retimed_motion_keeps_clear_of_itself(panda, panda_mpg, indep):
    """A plan that ends within R_safe of itself, retimed: its blends keep the arm's clearance of itself, checked on
    the motion sampled every millisecond."""
    start, goal = (np.array(x) for x in THROUGH_ITSELF[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = LfdPsoPlanner(panda, panda_mpg, space="joint").plan(ConfigurationGoal(goal), start=start)
        assert plan.success and plan.report.self_collision.min_distance_m < 0.01
        for method in ("dmp", "toppra"):
            moving = plan.retime(method=method)
            assert "itself" in moving.report.motion["blends"]["covered_by"]
            _, q, _, _ = moving.sample(0.001)
            assert not any(indep.colliding(x) for x in q)


def test_the_goal_ik_takes_no_self_colliding_solution(panda, panda_mpg, indep):
    q_bad = self_colliding_goals(panda, indep, n=1, seed=7)[0]
    pose = panda.fk_pose(q_bad)
    planner = LfdPsoPlanner(panda, panda_mpg, space="joint")
    from lfdpso_pin.lfd import goal_configuration
    from lfdpso_pin.world.goals import as_goal

    goal = as_goal(pose, panda)
    try:  # seeded with the self-colliding solution itself: the IK's first answer is that one
        q, info = goal_configuration(
            panda, goal, q_bad, position_tol=1e-3, orientation_tol=1e-2, clear=planner._problems.configuration_clear
        )
    except InfeasibleError as e:  # every solution found touches itself
        assert "of itself (self-collision)" in str(e)
    else:
        assert info["solutions"] >= 2 and not indep.colliding(q)
        assert planner.self_collision.clearance(q) >= planner.r_safe


def test_the_sampling_seed_rejects_self_colliding_states(panda, panda_mpg, indep, monkeypatch):
    from lfdpso_pin.planning import stages

    seen = {}

    def capture(sp, **kwargs):
        seen["sp"] = sp
        raise RuntimeError("captured")

    monkeypatch.setattr(stages, "global_search", capture)
    planner = LfdPsoPlanner(panda, panda_mpg, [Sphere((0.5, 0.45, 0.9), 0.05)], space="joint")
    prob = planner.problem(panda.fk(panda.q_ref) + np.array([0.05, 0.0, 0.0]))
    with pytest.raises(RuntimeError, match="captured"):
        planner._pipeline().search.run(prob, np.zeros(1), 1, planner.optimizer, 0, 0.0)
    sp = seen["sp"]
    q = self_colliding_goals(panda, indep, n=1, seed=3)[0]
    assert not sp.state_valid(q) and not sp.state_valid_tight(q) and sp.in_collision(q[None])[0]
    assert sp.state_valid(panda.q_ref)


def test_reactive_checks_see_self_collision(panda, panda_mpg, indep):
    rp = ReactivePlanner(LfdPsoPlanner(panda, panda_mpg, space="joint"))
    line = np.linspace(panda.q_ref, self_colliding_goals(panda, indep, n=1, seed=9)[0], 2000)
    i = int(np.flatnonzero(rp._self_collision.clearance(line) < 0)[0])
    A = np.linspace(line[i - 3], line[i + 3], 30)  # a short stretch into itself: few sub-steps for the check
    times = np.linspace(0, 1, 30)
    mscene, centres, V = rp._obstacles([Sphere((2.0, 2.0, 2.0), 0.05)], None)
    assert rp._dense(A, times, V)[0] is not None  # checked, not refused for its length
    assert not rp._clear(A, times, mscene, centres, V, 0.0)
    assert rp._clear(np.linspace(panda.q_ref, panda.q_ref + 0.1, 30), times, mscene, centres, V, 0.0)


# ---------------------------------------------------------------------------- threads, pickles, CLI
def test_threads_and_pickles_give_the_same_distances(panda, own):
    Q = np.random.default_rng(4).uniform(panda.lower, panda.upper, (200, panda.nv))
    ref = own.distances(Q)
    out = [None] * 4

    def work(i):
        out[i] = own.distances(Q)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for o in out:
        np.testing.assert_array_equal(o, ref)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(own)).distances(Q), ref)


def test_cli_srdf(tmp_path):
    share = example_robot_data_dir()
    base = [
        sys.executable, "-m", "lfdpso_pin", "plan", "--robot", str(PANDA / "urdf" / "panda_collision.urdf"),
        "--package-dir", str(share), "--ee-frame", "panda_hand_tcp", "--space", "joint",
        "--obstacle", "0.5", "0.5", "1.0", "0.05", "--no-progress",
    ]  # fmt: skip
    bad = subprocess.run(
        [*base, "--srdf", str(tmp_path / "none.srdf"), "--query", "0.4", "0", "0.4"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "SRDF not found" in bad.stderr and "Traceback" not in bad.stderr
    preset = subprocess.run(
        [
            sys.executable,
            "-m",
            "lfdpso_pin",
            "plan",
            "--robot",
            "panda",
            "--srdf",
            str(SRDF),
            "--query",
            "0.4",
            "0",
            "0.4",
            "--obstacle",
            "0.5",
            "0.5",
            "1.0",
            "0.05",
        ],
        capture_output=True,
        text=True,
    )
    assert preset.returncode == 2 and "--srdf is for a URDF path" in preset.stderr
    # The URDF's neutral home folds the hand onto link 5: with the SRDF the start is refused, naming the pair.
    home = subprocess.run([*base, "--srdf", str(SRDF), "--query", "0.4", "0", "0.4"], capture_output=True, text=True)
    assert home.returncode == 2 and "self-collision between panda_link5 and panda_rightfinger" in home.stderr


# ------------------------------------------------------------------ the compiled kernels
@pytest.mark.parametrize("name", ["panda", "paper-arm"])
def test_kernel_self_distances_and_gradients_equal_coal_and_finite_differences(name, panda):
    """The fitness's self-collision queries in the kernels (the Panda: fused capsules, spheres, cylinders; the
    paper arm: cylinders by GJK) against Coal's on the same pairs, and their gradient against finite differences;
    the verdicts stay Coal's."""
    robot = panda if name == "panda" else load_robot(name)
    kern, coal_ = SelfCollision(robot, kernels=True), SelfCollision(robot, kernels=False)
    assert kern.compiled is not None and coal_.compiled is None
    Q = np.random.default_rng(3).uniform(robot.lower, robot.upper, (400, robot.nv))
    dk, dc = kern.fitness_distances(Q), coal_.distances(Q)
    np.testing.assert_array_equal(kern.distances(Q), dc)  # a verdict query: Coal's
    assert (dc < 0).any() and (dc > 0).any()
    np.testing.assert_array_equal(dk < 0, dc < 0)  # the sign is Coal's, in penetration too
    apart = dc > 0
    np.testing.assert_allclose(dk[apart], dc[apart], atol=2e-6)  # Coal's GJK tolerance is 1e-6
    m = 0.05
    pk, gk = kern.penetration_gradient(Q, m)
    pc, gc = coal_.penetration_gradient(Q, m)
    np.testing.assert_array_equal(pk > 0, pc > 0)
    both = (pc > 0) & (pc < m)  # within the margin, apart: the same distance, the same gradient
    np.testing.assert_allclose(pk[both], pc[both], atol=2e-6)
    assert np.median(np.abs(gk[both] - gc[both]).max(axis=1)) < 1e-4
    # Finite differences of the kernels' own penetration (central, h = 1e-6 rad).
    h, fd = 1e-6, np.zeros_like(gk)
    for i in range(robot.nv):
        e = np.zeros(robot.nv)
        e[i] = h
        fd[..., i] = (kern.penetration(Q + e, m) - kern.penetration(Q - e, m)) / (2 * h)
    inside = pk > 1e-4
    err = np.abs(fd - gk).max(axis=2)[inside]
    assert inside.sum() > 50 and (err < 1e-5).mean() > 0.95  # a switch of the closest pair breaks a few
    # Bounds from a reference save measurements, never change a value.
    ref = Q[:50]
    bounds = (np.tile(ref, (2, 1)).copy(), np.tile(kern.fitness_distances(ref), (2, 1)).copy())
    Qb = np.tile(ref, (2, 1)) + np.random.default_rng(4).normal(0, 0.01, (100, robot.nv))
    np.testing.assert_array_equal(kern.penetration(Qb, m, bounds=bounds), kern.penetration(Qb, m))


def test_kernels_off_keeps_coal(panda, monkeypatch):
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "0")
    assert SelfCollision(panda).compiled is None
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "1")
    sc = SelfCollision(panda)
    assert sc.compiled is not None
    assert pickle.loads(pickle.dumps(sc)).compiled is not None  # built again after a round trip


def test_a_plan_through_itself_on_the_kernels_is_deterministic_and_matches_coals(panda, panda_mpg, indep, monkeypatch):
    """The motion through itself planned with the self pairs in the kernels: one seed, one plan, bit for bit (also
    after other plans in the process), clear by the independent check; Coal's fitness (LFDPSO_PIN_KERNELS=0)
    plans it as well, to a fitness within 5 %."""
    start, goal = (np.array(x) for x in THROUGH_ITSELF[0])
    monkeypatch.setenv("LFDPSO_PIN_KERNELS", "1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        planner = LfdPsoPlanner(panda, panda_mpg, space="joint")
        assert planner._self_collision.compiled is not None
        a = planner.plan(ConfigurationGoal(goal), start=start)
        planner.plan(ConfigurationGoal(start), start=goal)
        b = planner.plan(ConfigurationGoal(goal), start=start)
        monkeypatch.setenv("LFDPSO_PIN_KERNELS", "0")
        coal_planner = LfdPsoPlanner(panda, panda_mpg, space="joint")
        assert coal_planner._self_collision.compiled is None
        c = coal_planner.plan(ConfigurationGoal(goal), start=start)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.success and indep.path_hits(a.q) == 0 and c.success
    assert a.report.fitness.final == pytest.approx(c.report.fitness.final, rel=0.05)


def test_compiled_bound_filter_equals_the_numpy_bounds():
    """kernels.geometry.bound_need against the bounds written out in numpy (margins chosen off the rounding)."""
    from lfdpso_pin.kernels.geometry import bound_need

    rng = np.random.default_rng(5)
    B, G, nv = 40, 9, 7
    A, A0, A1 = (rng.uniform(-1, 1, (B, nv)) for _ in range(3))
    D0, D1 = rng.uniform(0, 3, (B, G)), rng.uniform(0, 3, (B, G))
    reach = rng.uniform(0, 0.5, (G, nv))
    thr = 0.7
    need0 = D0 - np.abs(A - A0) @ reach.T < thr
    need1 = need0 & (D1 - np.abs(A - A1) @ reach.T < thr)
    np.testing.assert_array_equal(bound_need(A, A0, D0, None, reach, thr), np.flatnonzero(need0))
    np.testing.assert_array_equal(bound_need(A, A0, D0, (A1, D1), reach, thr), np.flatnonzero(need1))
    assert 0 < need1.sum() < need0.sum() < B * G
