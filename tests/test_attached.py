"""Attached objects (issue #31, item 3): ``Robot.attach`` and MoveIt's ``attached_collision_objects``.

References, built here and never through the library's checks: Pinocchio's FK of the link (a fresh Data)
times the object's offset, and Coal's distances between the box placed there and the world's shapes or the
robot's own link geometries (placed by ``pin.updateGeometryPlacements`` on the user's collision model).
"""

from __future__ import annotations

import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import Box, LfdPsoError, Sphere, load_robot
from lfdpso_pin.collision import CollisionScene
from lfdpso_pin.moveit import attach_scene_objects, load_allowed_collisions, load_planning_scene
from lfdpso_pin.world.self_collision import SelfCollision

FINGERS = ("panda_leftfinger", "panda_rightfinger")
HALF = np.array([0.02, 0.02, 0.04])
OFFSET = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), np.array([0.0, 0.0, 0.12]))  # the box in panda_hand


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def held(panda):
    return panda.attach("panda_hand", _box(), touch_links=FINGERS)


def _box(name="box", M=OFFSET):
    return Box(M.translation, HALF, M.rotation, name=name)


def _link_pose(robot, q, link="panda_hand") -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q))
    return pin.SE3(data.oMf[robot.model.getFrameId(link, pin.FrameType.BODY)])


def _tf(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(M.rotation, M.translation)


def _coal_d(g1, M1, g2, M2) -> float:
    return coal.distance(g1, _tf(M1), g2, _tf(M2), coal.DistanceRequest(), coal.DistanceResult())


def _samples(robot, n, seed=0):
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, (n, robot.nv))


def test_attach_returns_a_new_robot_and_leaves_the_old_one(panda, held):
    assert panda.attached == () and held.attached[0].name == "box" and held.attached[0].link == "panda_hand"
    n = len(panda.collision_model.geometryObjects)
    assert len(held.collision_model.geometryObjects) == n + 1
    assert len(held.visual_model.geometryObjects) == len(panda.visual_model.geometryObjects) + 1
    assert held.model is panda.model and held.ik_solver is panda.ik_solver and held.limits is panda.limits
    np.testing.assert_allclose(held.attached[0].placement, OFFSET.homogeneous, atol=1e-15)
    with pytest.raises(ValueError):
        held.attached[0].placement[0, 0] = 2.0  # the record is read-only
    import pickle

    again = pickle.loads(pickle.dumps(held))  # a batch worker's copy: the same record, still read-only
    assert again.attached == held.attached and not again.attached[0].placement.flags.writeable
    assert CollisionScene(again, []).geometry_owners[-1] == "box"


def test_the_object_moves_with_its_link(panda, held):
    Q = _samples(panda, 6)
    for q in Q:
        ref = _link_pose(panda, q) * OFFSET  # FK of the link times the offset
        for model in (held.collision_model, held.visual_model):  # what the checks copy, and what the viewer draws
            k = [g.name for g in model.geometryObjects].index("box")
            gd = pin.GeometryData(model)
            pin.updateGeometryPlacements(panda.model, panda.model.createData(), model, gd, held.configuration(q))
            np.testing.assert_allclose(gd.oMg[k].homogeneous, ref.homogeneous, atol=1e-12)


def test_the_object_is_checked_against_the_world(panda, held):
    """A sphere beside the box, 2 cm from its face: the arm with the box is 2 cm away (Coal's box-sphere distance
    at FK x offset), the arm without it farther; with the box pushed into the sphere, a collision."""
    Q = _samples(panda, 5, seed=1)
    for q in Q:
        M = _link_pose(panda, q) * OFFSET
        ball = Sphere(M.act(np.array([HALF[0] + 0.02 + 0.01, 0.0, 0.0])), 0.01, name="ball")
        d_box = _coal_d(coal.Box(*(2 * HALF)), M, coal.Sphere(0.01), pin.SE3(np.eye(3), np.asarray(ball.center)))
        assert d_box == pytest.approx(0.02, abs=1e-9)
        d_arm = CollisionScene(panda, [ball]).distances(q[None])[0, 0]
        got = CollisionScene(held, [ball]).distances(q[None])[0, 0]
        assert got == pytest.approx(min(d_arm, d_box), abs=1e-9)
        inside = Sphere(M.translation, 0.01, name="ball")
        scene = CollisionScene(held, [inside])
        assert scene.in_collision(q[None])[0] and not scene.state_checker(0.0)(q)  # the verdict, the search's test
        assert scene.penetration(q[None])[0, 0] > 0.0  # the fitness
        assert CollisionScene(held, [inside]).check_path(np.stack([q, q]))["collision_free"] is False


def test_allowed_collisions_name_the_object_apart_from_its_link(panda, held):
    q = panda.q_ref
    M = _link_pose(panda, q) * OFFSET
    ball = Sphere(M.act(np.array([0.0, 0.0, 0.03])), 0.008, name="ball")  # inside the box, beyond the fingers
    assert CollisionScene(held, [ball], allowed_collisions=[("panda_hand", "ball")]).in_collision(q[None])[0]
    free = CollisionScene(held, [ball], allowed_collisions=[("box", "ball")])
    assert not free.in_collision(q[None])[0]
    assert free.distances(q[None])[0, 0] == pytest.approx(CollisionScene(panda, [ball]).distances(q[None])[0, 0])
    assert CollisionScene(held, [ball]).compiled is None  # the kernels stand aside: Coal checks the object


def _box_to_links(panda, q, exempt) -> float:
    """Coal's distance from the box (FK x offset) to every link geometry not exempt and not on its joint."""
    cm = panda.collision_model
    gd = pin.GeometryData(cm)
    pin.updateGeometryPlacements(panda.model, panda.model.createData(), cm, gd, panda.configuration(q))
    M = _link_pose(panda, q) * OFFSET
    hand_joint = panda.model.frames[panda.model.getFrameId("panda_hand")].parentJoint
    out = np.inf
    for i, go in enumerate(cm.geometryObjects):
        link = panda.model.frames[go.parentFrame].name
        if go.disableCollision or link in exempt or go.parentJoint == hand_joint:
            continue
        out = min(out, _coal_d(coal.Box(*(2 * HALF)), M, go.geometry, gd.oMg[i]))
    return out


def test_the_object_is_checked_against_the_other_links_not_its_touch_links(panda, held):
    sc, plain = SelfCollision(held), SelfCollision(panda)
    with_box = {a if b == "box" else b for a, b in sc.pair_links if "box" in (a, b)}
    assert with_box == {f"panda_link{i}" for i in range(7)}  # link7 is on the hand's joint: constant, refused below
    # The box overlaps both fingers at every configuration: exempt, so q_ref is clear.
    assert not sc.in_collision(held.q_ref[None])[0]
    Q = _samples(panda, 400, seed=2)
    ref = np.array([_box_to_links(panda, q, {"panda_hand", *FINGERS}) for q in Q])
    hit = ref < 0
    assert hit.any() and (~hit).any()  # both kinds of configuration are tested
    expected = plain.in_collision(Q) | hit
    assert np.array_equal(sc.in_collision(Q), expected)
    # The box's pairs share body pairs with the hand's: the smallest self-distance is the arm's or the box's.
    np.testing.assert_allclose(sc.clearance(Q), np.minimum(plain.clearance(Q), ref), atol=1e-6)


def test_refusals(panda, held):
    with pytest.raises(LfdPsoError, match="touches link 'panda_leftfinger'.*add 'panda_leftfinger' to touch_links"):
        panda.attach("panda_hand", _box())
    with pytest.raises(LfdPsoError, match="'panda_palm' is not a link of"):
        panda.attach("panda_palm", _box())
    with pytest.raises(LfdPsoError, match="touch_links 'finger' is not a link"):
        panda.attach("panda_hand", _box(), touch_links=["finger"])
    with pytest.raises(LfdPsoError, match="already has a geometry named 'box'"):
        held.attach("panda_hand", _box(), touch_links=FINGERS)
    import copy

    stale = copy.copy(held)
    stale.collision_model = panda.collision_model  # replaced after the attach: never checked without its object
    with pytest.raises(LfdPsoError, match="no longer holds the attached object 'box'"):
        CollisionScene(stale, [])


def test_attach_at_a_configuration_places_it_in_the_base_frame(panda):
    q = _samples(panda, 1, seed=3)[0]
    world = _link_pose(panda, q) * OFFSET
    robot = panda.attach("panda_hand", _box(M=world), touch_links=FINGERS, q=q)
    np.testing.assert_allclose(robot.attached[0].placement, OFFSET.homogeneous, atol=1e-12)


SCENE = """
robot_state:
  attached_collision_objects:
    - link_name: panda_hand
      touch_links: [panda_leftfinger, panda_rightfinger]
      object:
        id: box
        header: {{frame_id: {frame}}}
        primitives: [{{type: box, dimensions: [0.04, 0.04, 0.08]}}]
        primitive_poses: [{{position: {p}, orientation: {o}}}]
allowed_collision_matrix:
  entry_names: [panda_link0, table, box]
  entry_values: [[false, true, false], [true, false, {box_table}], [false, {box_table}, false]]
world:
  collision_objects:
    - id: table
      primitives: [{{type: box, dimensions: [1.5, 1.6, 0.1]}}]
      primitive_poses: [{{position: [0.25, 0, -0.047], orientation: [0, 0, 0, 1]}}]
    - id: box
      primitives: [{{type: sphere, dimensions: [0.05]}}]
      primitive_poses: [{{position: [0.6, 0, 0.6], orientation: [0, 0, 0, 1]}}]
"""


def _scene(tmp_path, frame="panda_hand", M=OFFSET, box_table="false", name="scene.yaml"):
    quat = pin.Quaternion(M.rotation)
    o = [float(quat.x), float(quat.y), float(quat.z), float(quat.w)]
    text = SCENE.format(frame=frame, p=[float(x) for x in M.translation], o=o, box_table=box_table)
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_scene_files_attached_objects_are_read(tmp_path, panda):
    path = _scene(tmp_path)
    with pytest.warns(UserWarning, match="'box' is attached to the robot; it leaves the world"):
        obstacles = load_planning_scene(path, robot=panda)
    assert [o.name for o in obstacles] == ["table"]  # the world's object of the attached id is taken out
    robot = attach_scene_objects(path, panda)
    (obj,) = robot.attached
    assert (obj.name, obj.link, obj.touch_links) == ("box", "panda_hand", FINGERS)
    np.testing.assert_allclose(obj.placement, OFFSET.homogeneous, atol=1e-9)
    np.testing.assert_allclose(obj.obstacle.half_extents, HALF, atol=1e-15)
    # In the world frame at the start: the same offset in the link.
    start = _samples(panda, 1, seed=4)[0]
    world = _scene(tmp_path, frame="world", M=_link_pose(panda, start) * OFFSET, name="world.yaml")
    robot = attach_scene_objects(world, panda, start)
    np.testing.assert_allclose(robot.attached[0].placement, OFFSET.homogeneous, atol=1e-9)
    # The matrix: base-table allowed; box-table only when the matrix says so.
    assert load_allowed_collisions(path, robot, obstacles) == [("panda_link0", "table")]
    allowing = _scene(tmp_path, box_table="true", name="allow.yaml")
    assert load_allowed_collisions(allowing, robot, obstacles) == [("box", "table"), ("panda_link0", "table")]


def test_the_scene_files_attached_objects_are_checked(tmp_path, panda):
    path = _scene(tmp_path)
    text = path.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("touch_links:", "touch_link:"))
    with pytest.raises(LfdPsoError, match="attached_collision_objects\\[0\\]: unknown key 'touch_link'"):
        attach_scene_objects(bad, panda)
    bad.write_text(text.replace("link_name: panda_hand", "link_name: gripper"))
    with pytest.raises(LfdPsoError, match="link_name 'gripper' is not a link of"):
        attach_scene_objects(bad, panda)
    bad.write_text(text.replace("primitives: [{type: box, dimensions: [0.04, 0.04, 0.08]}]", "primitives: []"))
    with pytest.raises(LfdPsoError, match="object 'box': 0 primitives but 1 primitive_poses"):
        attach_scene_objects(bad, panda)


# ---------------------------------------------------------------------------- the grasped box over a table
BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def grasped():
    """benchmarks/grasped_table.py: its scene file and its check by Pinocchio FK and Coal (never the library's)."""
    sys.path.insert(0, str(BENCH))
    try:
        import grasped_table
    finally:
        sys.path.remove(str(BENCH))
    return grasped_table


@pytest.fixture(scope="module")
def grasped_plans(grasped, grid_mpg):
    """The grasped box's plan (the box attached, the scene file's allowed contacts) and the same without the box."""
    from lfdpso_pin import LfdPsoPlanner, load_scene

    path = grasped.SCENE
    panda = load_robot("panda", collision="mesh")
    mpg = grid_mpg(panda)
    world = load_scene(path, robot=panda)
    robot = attach_scene_objects(path, panda)
    allowed = load_allowed_collisions(path, robot, world)
    goal = [0.5, 0.15, 0.05]
    plan = LfdPsoPlanner(robot, mpg, world, space="joint", allowed_collisions=allowed).plan(goal, seed=0)
    blind = LfdPsoPlanner(panda, mpg, world, space="joint", allowed_collisions=allowed).plan(goal, seed=0)
    return dict(panda=panda, robot=robot, world=world, allowed=allowed, plan=plan, blind=blind)


def test_a_grasped_box_over_a_table_is_planned_clear(grasped, grasped_plans):
    """The goal puts the hand 5 cm over the table: with the hand pointing down the box would be 1.4 cm in the
    table, and the learned motion sweeps it through the cup. The plan with the box attached keeps it out of
    both (independent check); the same plan without the box is called clear by the library and is not."""
    g = grasped_plans
    panda, robot, world, allowed, plan, blind = (g[k] for k in ("panda", "robot", "world", "allowed", "plan", "blind"))
    assert allowed == [("panda_link0", "table")] and [o.name for o in world] == ["table", "cup"]
    (box,) = robot.attached
    offset = pin.SE3(box.placement)
    np.testing.assert_allclose(box.placement[:3, 3], [0.0, 0.0, 0.12], atol=1e-15)

    def check(plan):
        return grasped.independent_check(panda, plan.q, world, HALF, offset, {"panda_hand", *FINGERS})

    assert plan.success, plan.failures
    got = check(plan)
    assert min(got.values()) > 0.0, got  # the arm and the box clear of the world, the box of the arm
    missed = check(blind)
    assert blind.success and missed["box_table"] < 0.0 and missed["box_world"] < missed["box_table"]


def test_a_saved_plan_keeps_its_attached_objects_and_allowed_contacts(tmp_path, grasped_plans):
    """A plan file records the objects attached to the robot it was checked with and the contacts it allowed:
    Plan.load refuses, in one line naming the object, a robot without the box, with the box elsewhere, or with
    a box the plan was not checked with; with the same robot it loads, and its retime rebuilds a scene that
    allows the same contacts (no silent re-check of another robot)."""
    from lfdpso_pin import Plan

    g = grasped_plans
    panda, robot, plan, blind = g["panda"], g["robot"], g["plan"], g["blind"]
    path = plan.save(tmp_path / "held.npz")
    with pytest.raises(LfdPsoError, match=r"'box' attached to 'panda_hand'.*does not carry") as err:
        Plan.load(path, robot=panda)
    assert "\n" not in str(err.value)
    (box,) = robot.attached
    moved = panda.attach(
        "panda_hand", _box(M=OFFSET * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.01]))), touch_links=FINGERS
    )
    with pytest.raises(LfdPsoError, match=r"attached object 'box' differs.*placement"):
        Plan.load(path, robot=moved)
    back = Plan.load(path, robot=robot)
    assert [tuple(p) for p in back.report.planner.allowed_collisions] == [("panda_link0", "table")]
    assert back.report.planner.attached[0]["touch_links"] == list(box.touch_links)
    timed = back.retime()
    assert sorted(map(tuple, timed.scene.allowed_collisions)) == [("panda_link0", "table")]
    np.testing.assert_array_equal(timed.sample(0.01)[1], plan.retime().sample(0.01)[1])
    # The bare robot's plan, loaded with the box: refused, the box named.
    bare = blind.save(tmp_path / "bare.npz")
    with pytest.raises(LfdPsoError, match=r"without the object 'box'"):
        Plan.load(bare, robot=robot)
    # A robot swapped in after the load is refused at retime, as at load.
    import dataclasses

    with pytest.raises(LfdPsoError, match=r"'box'"):
        dataclasses.replace(back, robot=panda, scene=None).retime()
    # A scene given to retime must allow what the plan's check allowed.
    from lfdpso_pin.collision import CollisionScene

    other = CollisionScene(robot, back.obstacles, r_safe=float(back.report.planner.r_safe))
    with pytest.raises(LfdPsoError, match=r"allowing the contacts"):
        back.retime(scene=other)


def test_the_reactive_checks_see_the_object(panda, held):
    """The reactive planner's moving-sphere scene (spheres on translation joints) checks the box too: a sphere
    where the box is (FK x offset) hits the held robot and not the bare one."""
    from lfdpso_pin.planning.spacetime import MovingScene

    q = panda.q_ref
    M = _link_pose(panda, q) * OFFSET
    ball = Sphere(M.act(np.array([0.0, 0.0, 0.03])), 0.008)
    C = np.asarray(ball.center)[None, None]
    for robot, hit in ((held, True), (panda, False)):
        scene = MovingScene(robot, [ball])
        assert scene.hits(scene.configurations(q[None], C), 0.0)[0] == hit


def test_the_cli_attaches_the_scene_files_objects(tmp_path, capsys):
    """``plan --scene`` with an attached box: the box, where FK of its link times its offset puts it at the start,
    is inside a probe; the start is refused naming the box, and ``--allow box:probe`` lets it touch."""
    from lfdpso_pin.cli import main

    arm = load_robot("paper-arm")
    probe = (_link_pose(arm, arm.q_ref, "end_effector") * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.03]))).translation
    scene = tmp_path / "held.yaml"
    attached = (
        "robot_state:\n  attached_collision_objects:\n    - link_name: end_effector\n      object:\n        id: box\n"
        "        primitives: [{type: box, dimensions: [0.01, 0.01, 0.01]}]\n"
        "        primitive_poses: [{position: [0, 0, 0.03], orientation: [0, 0, 0, 1]}]\n"
    )
    world = (
        "world:\n  collision_objects:\n    - id: probe\n      primitives: [{type: sphere, dimensions: [0.004]}]\n"
        f"      primitive_poses: [{{position: {[float(x) for x in probe]}, orientation: [0, 0, 0, 1]}}]\n"
    )
    args = ["plan", "--space", "joint", "--query", "0.12", "-0.04", "0.04", "--no-progress"]
    args += ["--out", str(tmp_path / "p.npz"), "--particles", "4", "--iterations", "2", "--scene", str(scene)]
    scene.write_text(attached + world)
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "the start configuration puts attached object 'box' within R_safe of obstacle 'probe'" in err
    assert "--allow box:probe" in err
    assert main([*args, "--allow", "box:probe"]) != 2
    capsys.readouterr()
    scene.write_text(world)  # the bare arm is clear of the probe
    assert main(args) != 2
