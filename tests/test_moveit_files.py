"""MoveIt scene and request files read strictly (issue #31, item 4): each case is a row of the issue's
table, tried as a new user would, and gave a wrong answer with exit 0 or a traceback before.

References are independent of the loader: the geometry is written by hand, the refusals name the key,
object or joint the file got wrong, and the CLI is run as a user runs it (exit 2, one line on stderr).
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from lfdpso_pin import Box, Cone, Cylinder, Sphere, load_robot, load_scene
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.moveit import MAX_SHAPES, load_planning_scene, load_request

ARM = [f"panda_joint{k}" for k in range(1, 8)]
HOME = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
GOAL = [0.3, -0.5, 0.2, -2.0, 0.1, 1.8, -0.190]
OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


def _object(
    oid="widget",
    body="      primitives: [{type: sphere, dimensions: [0.05]}]\n"
    "      primitive_poses: [{position: [0.5, 0, 0.5], orientation: [0, 0, 0, 1]}]\n",
    extra="",
):
    return f"    - id: {oid}\n{extra}{body}"


def _scene(*objects, top=""):
    return top + "world:\n  collision_objects:\n" + "".join(objects)


def _write(tmp_path, text, name="s.yaml"):
    (tmp_path / name).write_text(text)
    return tmp_path / name


def _refused(path, match):
    with pytest.raises(LfdPsoError, match=match) as info:
        load_scene(path)
    assert "\n" not in str(info.value)
    return str(info.value)


# ---------------------------------------------------------------------------- misspelt keys, no shapes
@pytest.mark.parametrize("key", ["primitive", "primitive_pose"])
def test_a_misspelt_key_is_refused_naming_the_key_and_the_object(tmp_path, key):
    body = f"      {key}: [{{type: sphere, dimensions: [0.05]}}]\n"
    _refused(_write(tmp_path, _scene(_object(body=body))), rf"object 'widget': unknown key '{key}'; known: header")


def test_a_misspelt_key_of_a_primitive_or_the_scene_is_refused(tmp_path):
    body = "      primitives: [{type: sphere, dimension: [0.05]}]\n      primitive_poses: [{}]\n"
    _refused(_write(tmp_path, _scene(_object(body=body))), r"'widget' primitives\[0\]: unknown key 'dimension'")
    _refused(_write(tmp_path, _scene(_object(), top="wrold: {}\n")), r"unknown key 'wrold'")


def test_an_object_with_no_shapes_is_refused(tmp_path):
    _refused(_write(tmp_path, _scene(_object(body=""))), r"object 'widget': no shapes specified")
    _refused(_write(tmp_path, "s\n* a\n0 0 0\n0 0 0 1\n0\n0\n.\n", "s.scene"), r"'a': no shapes specified")


@pytest.mark.parametrize(
    "text, name",
    [
        ("world:\n  collision_objects: []\n", "e.yaml"),
        ("robot_model_name: panda\nworld: {}\n", "e.yaml"),
        ("empty scene\n.\n", "e.scene"),
    ],
)
def test_a_scene_with_no_objects_loads_with_a_warning(tmp_path, text, name):
    with pytest.warns(UserWarning, match="no (collision )?objects"):
        assert load_scene(_write(tmp_path, text, name)) == []


# ---------------------------------------------------------------------------- the alias bomb
def test_aliases_expanding_past_the_cap_are_refused_before_any_shape_is_built(tmp_path):
    prims = "[" + ", ".join(["{type: sphere, dimensions: [0.01]}"] * 400) + "]"
    poses = "[" + ", ".join(f"{{position: [{k}, 0, 0]}}" for k in range(400)) + "]"
    first = f"    - {{id: o0, primitives: &p {prims}, primitive_poses: &q {poses}}}\n"
    rest = "".join(f"    - {{id: o{k}, primitives: *p, primitive_poses: *q}}\n" for k in range(1, 400))
    path = _write(tmp_path, "world:\n  collision_objects:\n" + first + rest)
    assert len(path.read_bytes()) < 50_000
    # In a subprocess under a memory limit and a timeout: 160,000 obstacles took 13 s and 226 MB.
    code = (
        "import resource, time\n"
        "resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
        "from lfdpso_pin import load_scene, LfdPsoError\n"
        "t = time.process_time()\n"
        f"try:\n    load_scene({str(path)!r})\nexcept LfdPsoError as e:\n"
        "    print('REFUSED', e, round(time.process_time() - t, 3))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.strip()
    assert out.startswith("REFUSED") and "160000 shapes" in out and f"at most {MAX_SHAPES}" in out, out
    assert float(out.split()[-1]) < 2.0  # CPU s: parsing the file; no shape is built


def test_a_scene_file_shape_count_past_the_cap_is_refused(tmp_path):
    _refused(_write(tmp_path, f"s\n* a\n0 0 0\n0 0 0 1\n{MAX_SHAPES + 1}\n", "s.scene"), f"at most {MAX_SHAPES}")


# ---------------------------------------------------------------------------- malformed: one line, exit 2
MALFORMED = [
    (_scene(_object(extra="      header: [1, 2]\n")), r"'widget' header must be a mapping, got list"),
    (_scene(_object(), top="fixed_frame_transforms: 5\n"), "fixed_frame_transforms must be a list, got int"),
    ("world:\n  octomap: 'x'\n  collision_objects: []\n", "world.octomap must be a mapping, got str"),
    (
        _scene(
            _object(
                body="      primitives: [{type: sphere, dimensions: [" + "9" * 400 + "]}]\n"
                "      primitive_poses: [{}]\n"
            )
        ),
        r"'widget' sphere dimensions is too large",
    ),
    (_scene(_object(body="      primitives: [{type: sphere, dimensions: [" + "9" * 5000 + "]}]\n")), "not a readable"),
]


@pytest.mark.parametrize("text, match", MALFORMED)
def test_malformed_scenes_give_one_line(tmp_path, text, match):
    _refused(_write(tmp_path, text), match)


def test_a_scene_file_count_in_other_digits_gives_one_line(tmp_path):
    _refused(_write(tmp_path, "s\n* a\n0 0 0\n0 0 0 1\n\u00b2\n", "s.scene"), r"'²' is not a count")


def _request(start_names=ARM, start=HOME, goal=None, extra=""):
    goal = list(zip(ARM, GOAL)) if goal is None else goal
    cons = "".join(f"      - joint_name: {n}\n        position: {v}\n" for n, v in goal)
    return (
        f"start_state:\n  joint_state:\n    name: [{', '.join(start_names)}]\n    position: {list(start)}\n"
        f"goal_constraints:\n  - joint_constraints:\n{cons}{extra}"
    )


def test_malformed_inputs_exit_2_with_one_line_on_the_cli(tmp_path):
    scene = _write(tmp_path, MALFORMED[0][0])
    request = _write(
        tmp_path,
        f"start_state:\n  joint_state:\n    name: [{', '.join(ARM)}]\n    position: {HOME}\n"
        "goal_constraints: {joint_constraints: []}\n",
        "r.yaml",
    )
    bad_count = _write(tmp_path, "s\n* a\n0 0 0\n0 0 0 1\n\u00b2\n", "s.scene")
    for args, match in [
        (["--scene", str(scene), "--query", "0.12", "-0.04", "0.04"], "header must be a mapping"),
        (["--scene", str(bad_count), "--query", "0.12", "-0.04", "0.04"], "is not a count"),
        (
            ["--robot", "panda", "--request", str(request), "--obstacle", "1", "1", "1", "0.1"],
            "goal_constraints must be a list, got dict",
        ),
    ]:
        proc = subprocess.run(
            [sys.executable, "-m", "lfdpso_pin", "plan", *args, "--no-progress"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        err = proc.stderr.strip()
        assert proc.returncode == 2 and len(err.splitlines()) == 1 and match in err, err
        assert "Traceback" not in err


# ---------------------------------------------------------------------------- numbers, duplicates, bounds
def test_yaml_1_1_exponents_read_as_numbers(tmp_path):
    body = (
        "      primitives: [{type: box, dimensions: [1e-02, 2E-2, 3e-2]}]\n"
        "      primitive_poses: [{position: [1e-05, -2e+1, 0], orientation: [0, 0, 0, 1]}]\n"
    )
    (box,) = load_scene(_write(tmp_path, _scene(_object(body=body))))
    np.testing.assert_allclose(box.center, [1e-5, -20, 0], rtol=0, atol=0)
    np.testing.assert_allclose(box.half_extents, [0.005, 0.01, 0.015], rtol=1e-15)
    # Text stays text: an id is not turned into a number.
    (s,) = load_scene(_write(tmp_path, _scene(_object(oid="'1e5'"))))
    assert s.name == "1e5"


def test_a_later_object_of_the_same_id_replaces_the_earlier_with_a_warning(tmp_path):
    later = (
        "      primitives: [{type: box, dimensions: [0.1, 0.1, 0.1]}]\n"
        "      primitive_poses: [{position: [0, 1, 0], orientation: [0, 0, 0, 1]}]\n"
    )
    path = _write(tmp_path, _scene(_object(), _object(oid="other"), _object(body=later)))
    with pytest.warns(UserWarning, match="'widget' is given twice; the later replaces the earlier"):
        obs = load_scene(path)
    assert [(type(o), o.name) for o in obs] == [(Sphere, "other"), (Box, "widget")]
    np.testing.assert_allclose(obs[1].center, [0, 1, 0])
    text = "s\n* a\n0 0 0\n0 0 0 1\n1\nsphere\n0.1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n"
    scene = _write(tmp_path, text + text.replace("sphere\n0.1", "box\n1 1 1").split("\n", 1)[1] + ".\n", "s.scene")
    with pytest.warns(UserWarning, match="given twice"):
        (only,) = load_planning_scene(scene)
    assert isinstance(only, Box)


@pytest.mark.parametrize("cls", [Cylinder, Cone])
def test_cylinders_and_cones_take_the_bound_of_the_other_shapes(cls):
    with pytest.raises(LfdPsoError, match="radius"):
        cls([0, 0, 0], 2e6, 1.0)
    with pytest.raises(LfdPsoError, match="length"):
        cls([0, 0, 0], 0.1, 2e6)
    assert cls([0, 0, 0], 1e6, 1e6).radius == 1e6  # the bound itself, as for spheres and boxes


def test_quaternions_follow_one_rule_in_every_reader(tmp_path):
    off = 1 + 2e-5  # outside 1e-5 of unit: refused by the scene, the .scene and --goal-pose readers alike
    body = (
        "      primitives: [{type: sphere, dimensions: [0.05]}]\n"
        f"      primitive_poses: [{{position: [0, 0, 0], orientation: [0, 0, 0, {off!r}]}}]\n"
    )
    _refused(_write(tmp_path, _scene(_object(body=body))), "not a unit quaternion")
    from lfdpso_pin.goals import pose_from_xyzquat

    with pytest.raises(LfdPsoError, match="not a unit quaternion"):
        pose_from_xyzquat([0, 0, 0, 0, 0, 0, off])
    ok = 1 + 5e-6
    body = body.replace(repr(off), repr(ok))
    assert len(load_scene(_write(tmp_path, _scene(_object(body=body))))) == 1
    pose_from_xyzquat([0, 0, 0, 0, 0, 0, ok])


# ---------------------------------------------------------------------------- requests
@pytest.fixture(scope="module")
def panda7():
    """The Panda with joint 7 locked at 0 (``--lock panda_joint7=0.0``) and its fingers open."""
    return load_robot("panda", locked_joints={"panda_joint7": 0.0, **OPEN})


def test_a_request_value_for_a_locked_joint_that_differs_from_the_lock_is_refused(tmp_path, panda7):
    path = _write(tmp_path, _request(goal=list(zip(ARM, GOAL))), "r.yaml")
    with pytest.raises(LfdPsoError, match=r"joint 'panda_joint7' is 0\.785 in the file but locked at 0 ") as info:
        load_request(path, panda7)
    assert "--lock panda_joint7=0.785" in str(info.value)
    start = HOME[:6] + [0.0]
    path = _write(tmp_path, _request(start=start, goal=list(zip(ARM, GOAL))), "r.yaml")
    with pytest.raises(LfdPsoError, match=r"goal: joint 'panda_joint7' is -0\.19 in the file but locked at 0"):
        load_request(path, panda7)
    goal = GOAL[:6] + [0.0]
    req = load_request(_write(tmp_path, _request(start=start, goal=list(zip(ARM, goal))), "r.yaml"), panda7)
    np.testing.assert_array_equal(req.goal, goal[:6])  # at the lock: read, as before


def test_a_gripper_a_preset_locks_keeps_its_lock(tmp_path):
    panda = load_robot("panda", locked_joints=OPEN)
    names = ARM + ["panda_finger_joint1", "panda_finger_joint2"]
    req = load_request(_write(tmp_path, _request(names, HOME + [0.065, 0.065]), "r.yaml"), panda)
    np.testing.assert_array_equal(req.start, HOME)


def test_duplicate_joints_in_a_request_are_refused(tmp_path):
    panda = load_robot("panda", locked_joints=OPEN)
    path = _write(tmp_path, _request(ARM + ["panda_joint3"], HOME + [0.4]), "r.yaml")
    with pytest.raises(LfdPsoError, match="start_state.joint_state names joint 'panda_joint3' twice"):
        load_request(path, panda)
    path = _write(tmp_path, _request(goal=list(zip(ARM, GOAL)) + [("panda_joint2", 0.1)]), "r.yaml")
    with pytest.raises(LfdPsoError, match="constrain joint 'panda_joint2' twice"):
        load_request(path, panda)


def test_a_misspelt_request_key_is_refused(tmp_path):
    panda = load_robot("panda", locked_joints=OPEN)
    path = _write(tmp_path, _request(extra="        tolerance_abov: 0.1\n"), "r.yaml")
    with pytest.raises(LfdPsoError, match="unknown key 'tolerance_abov'"):
        load_request(path, panda)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_request(_write(tmp_path, _request(extra="        tolerance_above: 0.1\n"), "r.yaml"), panda)


# ---------------------------------------------------------------------------- frames and placement (item 2)
S = float(np.sqrt(0.5))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda", locked_joints=OPEN)


def _sphere_at(frame, position, oid="ball"):
    return _object(
        oid=oid,
        extra=f"      header: {{frame_id: {frame}}}\n",
        body="      primitives: [{type: sphere, dimensions: [0.05]}]\n"
        f"      primitive_poses: [{{position: {list(position)}, orientation: [0, 0, 0, 1]}}]\n",
    )


def test_the_virtual_joint_places_the_robot_and_objects_are_in_its_base_frame(tmp_path, panda):
    # The robot's base at world (1, 0, 0), turned 90 deg about z. A world point p is at R^T (p - t)
    # in the base frame: (1, 0.2, 0.5) -> (0.2, 0, 0.5); a box aligned with the world has its x
    # axis along the base's -y.
    top = (
        "robot_state:\n  multi_dof_joint_state:\n    header: {frame_id: world}\n    joint_names: [virtual_joint]\n"
        f"    transforms: [{{translation: [1, 0, 0], rotation: [0, 0, {S!r}, {S!r}]}}]\n"
    )
    box = _object(
        oid="box",
        body="      primitives: [{type: box, dimensions: [0.1, 0.2, 0.3]}]\n"
        "      primitive_poses: [{position: [2, 0, 0], orientation: [0, 0, 0, 1]}]\n",
    )
    path = _write(tmp_path, _scene(_sphere_at("world", [1.0, 0.2, 0.5]), box, top=top))
    ball, box = load_scene(path, robot=panda)
    np.testing.assert_allclose(ball.center, [0.2, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(box.center, [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.asarray(box.rotation)[:, 0], [0, -1, 0], atol=1e-12)
    # Without the robot the placement cannot be applied: refused, not ignored (it used to be).
    _refused(path, r"multi_dof_joint_state places the robot in the world; load the scene with the robot")
    # At world x = 1 and unturned: a sphere at world x = 1.2 is 0.2 m from the base (it was put 1.2 m away).
    top = top.replace(f"rotation: [0, 0, {S!r}, {S!r}]", "rotation: [0, 0, 0, 1]")
    (ball,) = load_scene(_write(tmp_path, _scene(_sphere_at("world", [1.2, 0, 0]), top=top)), robot=panda)
    np.testing.assert_allclose(ball.center, [0.2, 0, 0], atol=1e-12)


def test_robot_link_names_resolve_as_frames_at_the_start(tmp_path, panda):
    # ROS 2 scenes name the base link; an object in the hand frame rides on the hand at the start.
    (ball,) = load_scene(_write(tmp_path, _scene(_sphere_at("panda_link0", [0.5, 0, 0.5]))), robot=panda)
    np.testing.assert_allclose(ball.center, [0.5, 0, 0.5], atol=1e-12)
    path = _write(tmp_path, _scene(_sphere_at("/panda_hand_tcp", [0, 0, 0.1])))
    start = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.4])
    for q in (None, start):
        (ball,) = load_scene(path, robot=panda, start=q)
        tcp = panda.fk_pose(panda.q_ref if q is None else q)  # Robot.fk_pose: the reference
        np.testing.assert_allclose(ball.center, tcp.translation + 0.1 * tcp.rotation[:, 2], atol=1e-12)
    # Without the robot, the message says how to resolve it (it used to say the frame was unknown, full stop).
    _refused(path, "unknown frame 'panda_hand_tcp'.*resolves when the scene is loaded with the robot")


def test_the_header_frame_of_the_transforms_names_the_planning_frame(tmp_path):
    top = (
        "fixed_frame_transforms:\n  - {header: {frame_id: odom_combined}, child_frame_id: table, "
        "transform: {translation: [0, 0, 0.5], rotation: [0, 0, 0, 1]}}\n"
    )
    path = _write(
        tmp_path, _scene(_sphere_at("odom_combined", [0.3, 0, 0]), _sphere_at("table", [0, 0, 0], "b"), top=top)
    )
    a, b = load_scene(path)
    np.testing.assert_allclose(a.center, [0.3, 0, 0], atol=1e-12)
    np.testing.assert_allclose(b.center, [0, 0, 0.5], atol=1e-12)


def test_a_request_that_moves_the_base_is_refused(tmp_path, panda):
    extra = (
        "  multi_dof_joint_state:\n    joint_names: [virtual_joint]\n"
        "    transforms: [{translation: [1, 0, 0], rotation: [0, 0, 0, 1]}]\n"
    )
    text = _request().replace("goal_constraints:", extra + "goal_constraints:")
    with pytest.raises(LfdPsoError, match="multi_dof_joint_state moves the robot's base"):
        load_request(_write(tmp_path, text, "r.yaml"), panda)
    load_request(_write(tmp_path, text.replace("[1, 0, 0]", "[0, 0, 0]"), "r.yaml"), panda)  # MBM's: identity


def test_cli_resolves_the_robots_link_frames(tmp_path, capsys):
    from lfdpso_pin.cli import main

    scene = _write(tmp_path, _scene(_sphere_at("link1", [1, 1, 1])))
    args = ["plan", "--scene", str(scene), "--space", "joint", "--query", "0.12", "-0.04", "0.04"]
    assert main([*args, "--no-progress", "--particles", "4", "--iterations", "2"]) == 0
    capsys.readouterr()
