"""MoveIt planning scenes (YAML, RViz .scene) and motion-plan requests, against hand-derived geometry.

The hand-written files follow the formats as documented: ``moveit_msgs/CollisionObject``
(``shape_msgs/SolidPrimitive``: box = full sizes x y z, cylinder and cone = [height, radius];
``geometry_msgs/Pose``: quaternion x y z w; the object ``pose`` composes on the left of the
primitive poses) and MoveIt's scene-geometry text (``* id``, object pose, shape count, per shape
type / dimensions (cylinder: radius length) / pose / colour, subframes, ``.``).
"""

from __future__ import annotations

import collections
import re
import tarfile
from pathlib import Path

import numpy as np
import pytest

from lfdpso_pin import Box, Cone, Cylinder, Sphere, load_scene
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.moveit import load_planning_scene

MBM = Path(__file__).resolve().parents[1] / "benchmarks" / "data" / "mbm" / "panda_problems.tar.bz2"
S = float(np.sqrt(0.5))  # sin 45 deg = cos 45 deg

# Object "shelf": pose = 1 m along x, turned 90 deg about z. Its box (0.2 x 0.4 x 0.6) sits 0.5 m
# along the object's x, i.e. at world (1, 0.5, 0), its x axis along world y: corners at
# x = 1 +- 0.2, y = 0.5 +- 0.1, z = +-0.3. Its cylinder (height 0.3, radius 0.05) is turned 90 deg
# about x (local z -> -y), then by the object's 90 deg about z (-y -> +x): its axis is world x,
# from (0.85, 0, 0.2) to (1.15, 0, 0.2).
YAML_SCENE = f"""
name: hand-written
robot_model_name: panda
world:
  collision_objects:
    - id: shelf
      header: {{frame_id: world}}
      pose:
        position: {{x: 1.0, y: 0.0, z: 0.0}}
        orientation: {{x: 0.0, y: 0.0, z: {S!r}, w: {S!r}}}
      primitives:
        - type: box
          dimensions: [0.2, 0.4, 0.6]
        - type: cylinder
          dimensions: [0.3, 0.05]
      primitive_poses:
        - position: [0.5, 0.0, 0.0]
          orientation: [0, 0, 0, 1]
        - position: [0.0, 0.0, 0.2]
          orientation: [{S!r}, 0, 0, {S!r}]
    - id: ball
      primitives:
        - {{type: sphere, dimensions: [0.05]}}
      primitive_poses:
        - {{position: [0.3, -0.2, 0.5], orientation: [0, 0, 0, 1]}}
    - id: cone
      primitives:
        - {{type: cone, dimensions: [0.2, 0.1]}}
      primitive_poses:
        - {{position: [0, 0, 1], orientation: [1, 0, 0, 0]}}
"""

# The same scene as RViz exports it (new format: object pose and subframes), the cylinder written
# "radius length".
SCENE_TEXT = f"""hand-written
* shelf
1 0 0
0 0 {S!r} {S!r}
2
box
0.2 0.4 0.6
0.5 0 0
0 0 0 1
0 0 0 0
cylinder
0.05 0.3
0 0 0.2
{S!r} 0 0 {S!r}
0.5 0.5 0.5 1
0
* ball
0 0 0
0 0 0 1
1
sphere
0.05
0.3 -0.2 0.5
0 0 0 1
0 0 0 0
1
grasp
0 0 0.05
0 0 0 1
* cone
0 0 0
0 0 0 1
1
cone
0.1 0.2
0 0 1
1 0 0 0
0 0 0 0
0
.
"""


def _corners(box: Box) -> np.ndarray:
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    return np.array(box.center) + (signs * box.half_extents) @ np.array(box.rotation).T


def _check_hand_scene(obs):
    assert [type(o) for o in obs] == [Box, Cylinder, Sphere, Cone]
    assert [o.name for o in obs] == ["shelf/0", "shelf/1", "ball", "cone"]
    box, cyl, ball, cone = obs
    lo, hi = _corners(box).min(axis=0), _corners(box).max(axis=0)
    np.testing.assert_allclose(lo, [0.8, 0.4, -0.3], atol=1e-12)
    np.testing.assert_allclose(hi, [1.2, 0.6, 0.3], atol=1e-12)
    np.testing.assert_allclose(np.array(box.rotation)[:, 0], [0, 1, 0], atol=1e-12)  # box x along world y
    assert cyl.radius == pytest.approx(0.05) and cyl.length == pytest.approx(0.3)
    ends = np.array(cyl.center) + np.outer([-0.5, 0.5], cyl.length * cyl.axis)
    np.testing.assert_allclose(sorted(ends.tolist()), [[0.85, 0, 0.2], [1.15, 0, 0.2]], atol=1e-12)
    assert ball.center == pytest.approx((0.3, -0.2, 0.5)) and ball.radius == pytest.approx(0.05)
    # quaternion (1, 0, 0, 0) x y z w: half a turn about x, the tip now points down
    assert cone.radius == pytest.approx(0.1) and cone.length == pytest.approx(0.2)
    np.testing.assert_allclose(cone.axis, [0, 0, -1], atol=1e-12)


def test_planning_scene_yaml_by_hand(tmp_path):
    (tmp_path / "scene.yaml").write_text(YAML_SCENE)
    _check_hand_scene(load_scene(tmp_path / "scene.yaml"))


def test_rviz_scene_text_by_hand(tmp_path):
    (tmp_path / "shelf.scene").write_text(SCENE_TEXT)
    obs = load_scene(tmp_path / "shelf.scene")
    _check_hand_scene(obs)
    (tmp_path / "scene.yml").write_text(YAML_SCENE)
    assert obs == load_scene(tmp_path / "scene.yml")


def test_rviz_scene_old_format(tmp_path):
    """Older MoveIt wrote no object pose and no subframes: the line after '* id' is the shape count."""
    text = (
        "old\n* box1\n1\nbox\n0.1 0.2 0.3\n0.5 0 0.25\n0 0 0 1\n0 0 0 0\n"
        "* can\n1\ncylinder\n0.03 0.14\n0 0.4 0.07\n0 0 0 1\n0 0 0 0\n.\n"
    )
    (tmp_path / "old.scene").write_text(text)
    box, can = load_scene(tmp_path / "old.scene")
    assert box.name == "box1" and box.size == pytest.approx((0.1, 0.2, 0.3)) and box.center == (0.5, 0.0, 0.25)
    assert can.name == "can" and (can.radius, can.length) == pytest.approx((0.03, 0.14))


def test_a_mesh_resource_is_read_relative_to_the_scene(tmp_path):
    V = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]  # the cube [-1, 1]^3
    F = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    F += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    obj = "".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    (tmp_path / "cube.obj").write_text(obj)
    (tmp_path / "m.yaml").write_text(
        "world:\n  collision_objects:\n    - id: crate\n"
        "      meshes: [{resource: cube.obj, dimensions: [0.05, 0.1, 0.15]}]\n"
        "      mesh_poses: [{position: [1, 2, 3], orientation: [0, 0, 0, 1]}]\n"
    )
    (mesh,) = load_scene(tmp_path / "m.yaml")
    V, _ = mesh.triangles()
    assert mesh.name == "crate" and mesh.path == str(tmp_path / "cube.obj")
    np.testing.assert_allclose(np.ptp(V, axis=0), [0.1, 0.2, 0.3], atol=1e-12)


def _yaml_with(primitive="{type: box, dimensions: [0.1, 0.1, 0.1]}", pose="[0, 0, 0, 1]", extra=""):
    return (
        f"world:\n  collision_objects:\n    - id: widget\n{extra}      primitives: [{primitive}]\n"
        f"      primitive_poses: [{{position: [0, 0, 0], orientation: {pose}}}]\n"
    )


@pytest.mark.parametrize(
    "text, message",
    [
        (_yaml_with(primitive="{type: prism, dimensions: [0.1, 0.1]}"), r"'widget'.*unknown primitive type 'prism'"),
        (_yaml_with(primitive="{type: box, dimensions: [0.1, .nan, 0.1]}"), r"'widget'.*not finite"),
        (_yaml_with(primitive="{type: box, dimensions: [0.1, 0.1]}"), r"'widget'.*box needs 3 dimensions"),
        (_yaml_with(primitive="{type: sphere, dimensions: [-1]}"), r"'widget'.*must be > 0"),
        (_yaml_with(pose="[0, 0, 0, 2]"), r"'widget'.*not a unit quaternion"),
        (_yaml_with(pose="[0, 0, 0, 0]"), r"'widget'.*not a unit quaternion"),
        (_yaml_with(pose="[0, 0, 1]"), r"'widget'.*orientation must be 4 numbers"),
        (_yaml_with(extra="      header: {frame_id: camera}\n"), r"'widget'.*unknown frame 'camera'"),
        (_yaml_with(extra="      operation: 1\n"), r"'widget'.*ADD"),
        (_yaml_with(extra="      meshes: [{vertices: [], triangles: []}]\n      mesh_poses: [{}]\n"), "vertices"),
        (
            "world:\n  collision_objects:\n    - id: w\n      primitives: [{type: box, dimensions: [1, 1, 1]}]\n",
            "0 primitive_poses",
        ),
        ("just: text\n", "no world.collision_objects"),
        ("world: [unclosed\n", "not valid YAML.*line"),
    ],
)
def test_bad_planning_scenes_say_what_and_where(tmp_path, text, message):
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(LfdPsoError, match=message) as info:
        load_scene(tmp_path / "bad.yaml")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("s\n* a\n0 0 0\n0 0 0 1\n1\nprism\n1 1\n", r"'a'.*unknown shape type 'prism'"),
        ("s\n* a\n0 0 0\n0 0 0 1\n1\nbox\n1 nan 1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n.\n", r"'a'.*not finite"),
        ("s\n* a\n0 0 0\n0 0 0 1.5\n1\nbox\n1 1 1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n.\n", r"'a'.*not a unit quaternion"),
        ("s\n* a\n0 0 0\n0 0 0 1\n1\nbox\n1 1 1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n", "no final '.'"),
        ("s\n# a\n.\n", "unknown marker '#'"),
        ("s\n* a\n0 0 0\n0 0 0 1\n1\nmesh\n3 1\n", r"'a'.*mesh shapes"),
    ],
)
def test_bad_rviz_scenes_say_what_and_where(tmp_path, text, message):
    (tmp_path / "bad.scene").write_text(text)
    with pytest.raises(LfdPsoError, match=message):
        load_planning_scene(tmp_path / "bad.scene")


# ---------------------------------------------------------------------------- MotionBenchMaker
@pytest.fixture(scope="module")
def mbm(tmp_path_factory):
    """The vendored MotionBenchMaker problems, unpacked into a temporary folder."""
    out = tmp_path_factory.mktemp("mbm")
    with tarfile.open(MBM, "r:bz2") as tar:
        tar.extractall(out, filter="data")
    return sorted(out.glob("problems/*_panda"))


def test_every_motionbenchmaker_scene_loads_with_its_objects(mbm):
    scenes = [f for d in mbm for f in sorted(d.glob("scene*.yaml"))]
    assert len(mbm) == 3 and len(scenes) == 300
    for f in scenes:
        text = f.read_text()
        # An independent count: the file's own lines, read as text (every object here has one primitive).
        ids = re.findall(r"^\s*-?\s*id: (\S+)$", text, re.M)
        types = collections.Counter(re.findall(r"type: (box|cylinder|sphere|cone)\b", text))
        obs = load_scene(f)
        assert [o.name for o in obs] == ids
        assert collections.Counter(type(o).__name__.lower() for o in obs) == types


def test_a_motionbenchmaker_can_stands_on_its_table(mbm):
    """table_pick scene 1: every can is upright (axis = world z) and stands on the table top, at most
    3 cm above it (the generator leaves a gap of 2 cm), never in it."""
    obs = load_scene(mbm[2] / "scene0001.yaml")
    assert mbm[2].name == "table_pick_panda"
    cans = [o for o in obs if isinstance(o, Cylinder) and o.name.startswith("Can")]
    (table,) = [o for o in obs if o.name == "table_top"]
    top = max(_corners(table)[:, 2])
    assert cans
    for can in cans:
        np.testing.assert_allclose(abs(can.axis[2]), 1.0, atol=1e-9)
        assert 0.0 <= can.center[2] - can.length / 2 - top <= 0.03


def test_yaml_files_are_never_unsafe_loaded(tmp_path):
    (tmp_path / "evil.yaml").write_text("world: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(LfdPsoError, match="not valid YAML"):
        load_scene(tmp_path / "evil.yaml")


# ---------------------------------------------------------------------------- requests
OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


@pytest.fixture(scope="module")
def open_panda():
    from lfdpso_pin import load_robot

    return load_robot("panda", collision="mesh", locked_joints=OPEN)


def test_motionbenchmaker_requests_give_start_and_goal(mbm, open_panda):
    import yaml

    from lfdpso_pin.moveit import load_request

    names = [f"panda_joint{k}" for k in range(1, 8)]
    for d in mbm:
        for f in sorted(d.glob("request*.yaml"))[:5]:
            req = load_request(f, open_panda)
            raw = yaml.safe_load(f.read_text())
            state = dict(zip(raw["start_state"]["joint_state"]["name"], raw["start_state"]["joint_state"]["position"]))
            goal = {c["joint_name"]: c["position"] for c in raw["goal_constraints"][0]["joint_constraints"]}
            np.testing.assert_array_equal(req.start, [state[n] for n in names])
            np.testing.assert_array_equal(req.goal, [goal[n] for n in names])
            assert state["panda_finger_joint1"] == 0.065  # past the 0.04 limit: ignored, the fingers are locked


def test_bad_requests_say_what(tmp_path, open_panda):
    from lfdpso_pin.moveit import load_request

    arm = [f"panda_joint{k}" for k in range(1, 8)]
    home = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]

    def request(start_names, start, goal):
        cons = "".join(f"      - {{joint_name: {n}, position: {v}}}\n" for n, v in goal.items())
        return (
            f"start_state:\n  joint_state:\n    name: {start_names}\n    position: {start}\n"
            f"goal_constraints:\n  - joint_constraints:\n{cons}"
        )

    good_goal = dict(zip(arm, home))
    cases = [
        (request(arm, home, dict(good_goal, panda_joint4=0.5)), r"goal\[3\] = 0\.5 is outside the joint limits"),
        (request(arm[:6], home[:6], good_goal), "start_state has no value for joint 'panda_joint7'"),
        (request(arm + ["gripper"], home + [0], good_goal), "'gripper' is not a joint of 'panda'"),
        (request(arm, home[:6], good_goal), "as many positions as names"),
        ("start_state: {}\n", "not a MoveIt motion-plan request"),
    ]
    for k, (text, message) in enumerate(cases):
        (tmp_path / f"r{k}.yaml").write_text(text)
        with pytest.raises(LfdPsoError, match=message):
            load_request(tmp_path / f"r{k}.yaml", open_panda)


def test_an_object_in_a_fixed_frame_is_placed_by_its_transform(tmp_path):
    """``header.frame_id`` names a frame of ``fixed_frame_transforms`` (pose of the frame in the scene's)."""
    (tmp_path / "f.yaml").write_text(
        "fixed_frame_transforms:\n"
        "  - {header: {frame_id: world}, child_frame_id: table, transform: {translation: [0, 0, 0.5], "
        f"rotation: [0, 0, {S!r}, {S!r}]}}}}\n"
        "world:\n  collision_objects:\n    - id: cup\n      header: {frame_id: /table}\n"
        "      primitives: [{type: cylinder, dimensions: [0.1, 0.04]}]\n"
        "      primitive_poses: [{position: [0.2, 0, 0.05], orientation: [0, 0, 0, 1]}]\n"
    )
    (cup,) = load_scene(tmp_path / "f.yaml")
    np.testing.assert_allclose(cup.center, [0.0, 0.2, 0.55], atol=1e-12)  # x of the table is world y
    np.testing.assert_allclose(cup.axis, [0, 0, 1], atol=1e-12)


def test_cli_plans_with_a_moveit_scene_and_keeps_the_names(tmp_path, capsys):
    from lfdpso_pin import Plan
    from lfdpso_pin.cli import main

    (tmp_path / "far.yaml").write_text(
        "world:\n  collision_objects:\n    - id: can\n"
        "      primitives: [{type: cylinder, dimensions: [0.1, 0.02]}, {type: box, dimensions: [0.1, 0.1, 0.1]}]\n"
        "      primitive_poses: [{position: [1, 0, 0], orientation: [0, 0, 0, 1]},"
        " {position: [0, 1, 0], orientation: [0, 0, 0, 1]}]\n"
    )
    out = tmp_path / "p.npz"
    args = ["plan", "--scene", str(tmp_path / "far.yaml"), "--space", "joint", "--query", "0.12", "-0.04", "0.04"]
    assert main([*args, "--out", str(out), "--no-progress", "--particles", "4", "--iterations", "2"]) == 0
    plan = Plan.load(out)
    assert [(o["type"], o["name"]) for o in plan.report.obstacles] == [("Cylinder", "can/0"), ("Box", "can/1")]
    assert [o.name for o in plan.obstacles] == ["can/0", "can/1"]
    capsys.readouterr()


def test_cli_request_gives_start_and_goal(tmp_path, capsys):
    from lfdpso_pin import Plan, load_robot
    from lfdpso_pin.cli import main

    arm = load_robot("paper-arm")
    goal = arm.ik([0.12, -0.04, 0.04])
    start = arm.q_ref
    (tmp_path / "request.yaml").write_text(
        f"start_state:\n  joint_state:\n    name: [joint1, joint2, joint3]\n    position: {start.tolist()}\n"
        "goal_constraints:\n  - joint_constraints:\n"
        + "".join(f"      - {{joint_name: joint{k + 1}, position: {v!r}}}\n" for k, v in enumerate(goal.tolist()))
    )
    (tmp_path / "far.yaml").write_text(
        "world:\n  collision_objects:\n    - id: far\n      primitives: [{type: sphere, dimensions: [0.01]}]\n"
        "      primitive_poses: [{position: [1, 1, 1], orientation: [0, 0, 0, 1]}]\n"
    )
    out = tmp_path / "p.npz"
    args = ["plan", "--scene", str(tmp_path / "far.yaml"), "--request", str(tmp_path / "request.yaml")]
    args += ["--space", "joint", "--out", str(out), "--no-progress", "--particles", "4", "--iterations", "2"]
    assert main(args) == 0
    plan = Plan.load(out)
    np.testing.assert_allclose(plan.report.settings["goal_config"], goal)
    np.testing.assert_allclose(plan.report.settings["start"], start)
    np.testing.assert_allclose(plan.q[0], start)
    np.testing.assert_allclose(plan.q[-1], goal, atol=1e-9)
    capsys.readouterr()
    assert main([*args, "--query", "0.12", "-0.04", "0.04"]) == 2
    err = capsys.readouterr().err
    assert "--request gives the start and the goal: leave out --query" in err and err.count("\n") == 1
