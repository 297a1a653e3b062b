"""Allowed collisions (issue #31, item 1): a MoveIt scene's allowed_collision_matrix, the planner's and the
scene's ``allowed_collisions`` and the CLI's ``--allow``; a start in contact blamed on the start.

References: the full scene's per-pair Coal distances (brute force over every link-object pair), from
which the allowed pairs are dropped by hand; the ACM's entries read by hand from the file written here.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfdpso_pin import Box, LfdPsoError, Sphere, load_scene
from lfdpso_pin.collision import CollisionScene
from lfdpso_pin.moveit import load_allowed_collisions

MOUNT = (
    "    - id: mount\n      primitives: [{type: box, dimensions: [0.012, 0.012, 0.012]}]\n"
    "      primitive_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]\n"
    "    - id: far\n      primitives: [{type: sphere, dimensions: [0.01]}]\n"
    "      primitive_poses: [{position: [1, 1, 1], orientation: [0, 0, 0, 1]}]\n"
)


def _link_of_pairs(scene, o):
    gm = scene.geom_model
    return [
        scene.robot.model.frames[gm.geometryObjects[gm.collisionPairs[k].first].parentFrame].name
        for k in scene.pairs_by_obstacle[o]
    ]


def test_allowed_pairs_leave_every_check(arm):
    mount, far = Box.from_size([0, 0, 0], [0.012] * 3, name="mount"), Sphere([1, 1, 1], 0.01, name="far")
    full = CollisionScene(arm, [mount, far])
    Q = np.vstack([arm.q_ref, arm.q_ref + 0.3])
    per_pair = np.array([full.pair_distances(q)[0] for q in Q])  # mount's pairs, every link
    links = _link_of_pairs(full, 0)
    assert per_pair[0, links.index("link1")] < 0  # link1 sits in its mount
    allowed = CollisionScene(arm, [mount, far], allowed_collisions=[("link1", "mount")])
    keep = [k for k, name in enumerate(links) if name != "link1"]
    np.testing.assert_allclose(allowed.distances(Q)[:, 0], per_pair[:, keep].min(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(allowed.distances(Q)[:, 1], full.distances(Q)[:, 1], rtol=0, atol=0)
    assert full.in_collision(Q[:1]).all() and not allowed.in_collision(Q[:1]).any()
    assert allowed.check_path(Q)["collision_free"] == bool(per_pair[:, keep].min() >= allowed.r_safe)
    assert allowed.with_settings(r_safe=0.002).allowed_collisions == (("link1", "mount"),)
    with pytest.raises(LfdPsoError, match="'link9' is not a link of"):
        CollisionScene(arm, [mount], allowed_collisions=[("link9", "mount")])
    with pytest.raises(LfdPsoError, match="no obstacle named 'table'"):
        CollisionScene(arm, [mount], allowed_collisions=[("link1", "table")])


def _acm_scene(tmp_path, acm):
    path = tmp_path / "acm.yaml"
    path.write_text(acm + "world:\n  collision_objects:\n" + MOUNT)
    return path


def test_the_scene_matrix_is_read_entries_and_defaults(tmp_path, arm):
    acm = (
        "allowed_collision_matrix:\n  entry_names: [link1, link2, mount, far]\n  entry_values:\n"
        "    - [false, true, true, false]\n    - [true, false, false, false]\n"
        "    - [true, false, false, false]\n    - [false, false, false, false]\n"
        "  default_entry_names: [far]\n  default_entry_values: [true]\n"
    )
    path = _acm_scene(tmp_path, acm)
    obs = load_scene(path)
    pairs = load_allowed_collisions(path, arm, obs)
    # link1-mount from the entries (link1-link2 is self-collision: left out); far with every link by default.
    assert pairs == sorted(
        [("link1", "mount")] + [(n, "far") for n in ("link1", "link2", "link3", "link4", "end_effector")]
    )
    bad = _acm_scene(tmp_path, acm.replace("    - [false, false, false, false]\n", "    - [false, 1, false, false]\n"))
    with pytest.raises(LfdPsoError, match=r"entry_values\[3\]\[1\] must be true or false"):
        load_allowed_collisions(bad, arm, obs)


def test_a_start_in_contact_is_blamed_on_the_start_and_allowed_by_the_matrix(tmp_path, capsys):
    from lfdpso_pin.cli import main

    plain = _acm_scene(tmp_path, "")
    args = ["plan", "--space", "joint", "--query", "0.12", "-0.04", "0.04", "--no-progress"]
    args += ["--particles", "4", "--iterations", "2"]
    assert main([*args, "--scene", str(plain)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "the start configuration puts link 'link1' within R_safe of obstacle 'mount'" in err
    assert "--allow link1:mount" in err and "IK solutions" not in err  # it blamed the goal's IK solutions
    assert main([*args, "--scene", str(plain), "--allow", "link1:mount"]) == 0
    acm = "allowed_collision_matrix:\n  entry_names: [link1, mount]\n  entry_values: [[false, true], [true, false]]\n"
    assert main([*args, "--scene", str(_acm_scene(tmp_path, acm))]) == 0
    capsys.readouterr()
    assert main([*args, "--scene", str(plain), "--allow", "link1"]) == 2
    assert "give LINK:OBJECT" in capsys.readouterr().err


def test_the_planner_takes_allowed_collisions(arm, mpg):
    from lfdpso_pin import LfdPsoPlanner

    mount = Box.from_size([0, 0, 0], [0.012] * 3, name="mount")
    with pytest.raises(LfdPsoError, match="start configuration puts link 'link1'"):
        LfdPsoPlanner(arm, mpg, [mount], space="joint", particles=4, iterations=2).plan([0.12, -0.04, 0.04])
    planner = LfdPsoPlanner(
        arm, mpg, [mount], space="joint", particles=4, iterations=2, allowed_collisions=[("link1", "mount")]
    )
    plan = planner.plan([0.12, -0.04, 0.04])
    assert plan.success
    with pytest.raises(LfdPsoError, match="no obstacle named 'table'"):
        LfdPsoPlanner(arm, mpg, [mount], space="joint", allowed_collisions=[("link1", "table")])


def test_a_start_in_contact_beside_an_allowed_pair_names_its_link(arm, mpg):
    """The allowed pair leaves the obstacle's pairs: the start check used to fail on their count (a ValueError
    from pair_distances' reshape) instead of naming the link in contact."""
    from lfdpso_pin import LfdPsoPlanner

    full = CollisionScene(arm, [Box.from_size([0, 0, 0], [0.2, 0.2, 0.2], name="block")])
    d = full.pair_distances(arm.q_ref)[0]
    names = [arm.model.frames[full.geom_model.geometryObjects[g].parentFrame].name for g in full.robot_geometry_ids]
    inside = [n for n, x in zip(names, d) if x < 0]
    assert "link1" in inside and len(inside) >= 2
    other = next(n for n in inside if n != "link1")
    allowed = CollisionScene(arm, full.obstacles, allowed_collisions=[("link1", "block")])
    got = allowed.pair_distances(arm.q_ref)[0]
    assert np.isinf(got[names.index("link1")]) and got[names.index(other)] == d[names.index(other)]
    with pytest.raises(LfdPsoError, match=f"start configuration puts link '{other}' within R_safe of obstacle 'block'"):
        LfdPsoPlanner(arm, mpg, full.obstacles, space="joint", allowed_collisions=[("link1", "block")]).plan(
            [0.12, -0.04, 0.04]
        )
