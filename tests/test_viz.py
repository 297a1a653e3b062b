"""Tests of lfdpso_pin.viz: the exported MeshCat scene, decoded independently, and the server's lifetime.

The static page replays the scene as base64 msgpack commands; the tests decode them with umsgpack
and check node paths, colours, geometry and animation keys against the plan (computed by the robot's
own forward kinematics), the camera against a frustum test, and the server by its PID and sockets.
"""

from __future__ import annotations

import base64
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import zlib
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import psutil
import pytest
import umsgpack

from lfdpso_pin import PlanReport, plot, viz
from lfdpso_pin.demonstrations import min_jerk, paper_time
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.planner import Plan
from lfdpso_pin.robot import load_robot
from lfdpso_pin.viz import plan_viewer as viewer_module  # where PlanViewer starts its _Server
from lfdpso_pin.viz.collada import compact_collada

#: The paper's obstacles (section 3.1), metres: (x, y, z, r).
PAPER_OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
QUERY = np.array([0.12, -0.04, 0.04])


def make_plan(robot, obstacles=PAPER_OBSTACLES) -> Plan:
    """A min-jerk LfD motion to the paper's query and an 'adapted' one with a smooth joint bump."""
    t = paper_time()
    q_goal = robot.ik(QUERY)
    q_lfd = min_jerk(robot.q_ref, q_goal, t)[0]
    s = (t - t[0]) / (t[-1] - t[0])
    q = np.clip(q_lfd + 0.4 * np.sin(np.pi * s)[:, None] ** 2, robot.lower, robot.upper)
    return Plan(
        t=t,
        q=q,
        ee=robot.fk_batch(q),
        q_lfd=q_lfd,
        ee_lfd=robot.fk_batch(q_lfd),
        fitness=np.array([3.0, 2.0, 1.0]),
        obstacles=np.asarray(obstacles, float),
        query=QUERY,
        collision_free=True,
        report={},
        robot=robot,
    )


def page_stream(html: str) -> tuple[bytes, list[list[int]]]:
    """The page's one command stream (inflated) and each command's (offset, length) slices of it."""
    (stream,) = re.findall(r'atob\("([A-Za-z0-9+/=]*)"\)', html)
    (commands,) = re.findall(r"const commands = (\[.*?\]);\n", html)
    return zlib.decompress(base64.b64decode(stream)), json.loads(commands)


def decode_commands(html: str) -> list[dict]:
    """The MeshCat commands embedded in a static page, in replay order (rebuilt from their slices)."""
    data, commands = page_stream(html)
    assert "octet-binary;base64" not in html  # no command is left outside the stream
    return [umsgpack.unpackb(b"".join(data[o : o + n] for o, n in zip(c[::2], c[1::2], strict=True))) for c in commands]


def server_alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def wait_gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not server_alive(pid):
            return True
        time.sleep(0.1)
    return False


def recording_server(started: list):
    """A viewer's _Server that records itself and the addresses its process listens on."""

    class Recorded(viewer_module._Server):
        def __init__(self):
            super().__init__()
            conns = psutil.Process(self.pid).net_connections(kind="inet")
            self.listening = sorted({c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN})
            started.append(self)

    return Recorded


@pytest.fixture
def servers(monkeypatch):
    """Every server started during the test."""
    started = []
    monkeypatch.setattr(viewer_module, "_Server", recording_server(started))
    return started


@pytest.fixture(scope="module")
def paper():
    return load_robot("paper-arm")


@pytest.fixture(scope="module")
def paper_plan(paper):
    return make_plan(paper)


@pytest.fixture(scope="module")
def exported(paper, paper_plan, tmp_path_factory):
    """One export of the paper-arm plan, with the server it used."""
    started = []
    mp = pytest.MonkeyPatch()
    mp.setattr(viewer_module, "_Server", recording_server(started))
    try:
        path = viz.plan_to_html(paper_plan, paper, tmp_path_factory.mktemp("html") / "sub" / "plan.html")
    finally:
        mp.undo()
    html = path.read_text(encoding="utf-8")
    return path, html, decode_commands(html), started


def objects(cmds) -> dict:
    return {c["path"]: c for c in cmds if c["type"] == "set_object"}


def transforms(cmds) -> dict:
    return {
        c["path"]: np.array(c["matrix"], dtype=float).reshape(4, 4, order="F")
        for c in cmds
        if c["type"] == "set_transform"
    }


def properties(cmds) -> dict:
    return {(c["path"], c["property"]): c["value"] for c in cmds if c["type"] == "set_property"}


def material_of(obj_cmd) -> dict:
    o = obj_cmd["object"]
    uuid = o["object"]["material"]
    return next(m for m in o["materials"] if m["uuid"] == uuid)


def geometry_of(obj_cmd) -> dict:
    o = obj_cmd["object"]
    uuid = o["object"]["geometry"]
    return next(g for g in o["geometries"] if g["uuid"] == uuid)


ROOT = "/meshcat/" + viz.SCENE_ROOT


# --------------------------------------------------------------------------------- the export
def test_export_writes_a_self_contained_page(exported):
    path, html, cmds, _ = exported
    assert path.is_file() and path.parent.name == "sub"  # parent folders are created
    assert html.lstrip().startswith("<!DOCTYPE html>")
    assert "new MeshCat.Viewer" in html
    assert "http://" not in html.split("<script>")[0]  # no external assets before the viewer code
    assert len(cmds) > 100


def test_export_obstacles(exported, paper_plan):
    _, html, cmds, _ = exported
    objs, tfs = objects(cmds), transforms(cmds)
    for k, (x, y, z, r) in enumerate(paper_plan.spheres):
        node = f"{ROOT}/obstacles/obstacle_{k}"
        mat = material_of(objs[node])
        assert mat["color"] == viz.OBSTACLE_COLORS[k] and viz.OBSTACLE_COLORS[0] == 0xD81BE0 == viz.OBSTACLE_COLOR
        assert mat["transparent"] is True and 0.2 <= mat["opacity"] <= 0.6
        geom = geometry_of(objs[node])
        assert geom["type"] == "SphereGeometry" and geom["radius"] == pytest.approx(r)
        np.testing.assert_allclose(tfs[node][:3, 3], [x, y, z])
    assert f"{ROOT}/obstacles/obstacle_2" not in objs


def test_export_trails(exported, paper_plan):
    _, _, cmds, _ = exported
    objs, tfs = objects(cmds), transforms(cmds)
    n = len(paper_plan.t)
    for name, pts, color in (("lfd", paper_plan.ee_lfd, 0xE01010), ("adapted", paper_plan.ee, 0x10B020)):
        line = objs[f"{ROOT}/trails/{name}/line"]
        assert line["object"]["object"]["type"] == "Line"
        assert material_of(line)["color"] == color
        pos = geometry_of(line)["data"]["attributes"]["position"]
        arr = np.frombuffer(pos["array"].data, dtype=np.float32).reshape(-1, pos["itemSize"])
        np.testing.assert_allclose(arr, pts, atol=1e-6)
        markers = [p for p in objs if p.startswith(f"{ROOT}/trails/{name}/points/")]
        assert len(markers) == n
        for k in (0, n // 2, n - 1):
            node = f"{ROOT}/trails/{name}/points/p{k:03d}"
            assert material_of(objs[node])["color"] == color
            np.testing.assert_allclose(tfs[node][:3, 3], pts[k])
    assert viz.LFD_COLOR == 0xE01010 and viz.ADAPTED_COLOR == 0x10B020


def test_export_robot_ghost_and_animation(exported, paper, paper_plan):
    _, _, cmds, _ = exported
    objs = objects(cmds)
    names = [go.name for go in paper.visual_model.geometryObjects]
    for name in names:
        assert f"{ROOT}/robot/visuals/{name}" in objs
        ghost = objs[f"{ROOT}/ghost/visuals/{name}"]  # primitives only: the ghost takes the visuals
        mat = material_of(ghost)
        assert mat["transparent"] is True and mat["opacity"] < 0.5
    # The robot keeps the URDF's orange forearm.
    orange = [material_of(objs[f"{ROOT}/robot/visuals/{n}"])["color"] for n in names]
    assert (int(0.95 * 255) << 16 | int(0.55 * 255) << 8 | int(0.10 * 255)) in orange

    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    n = len(paper_plan.t)
    for who in ("robot", "ghost"):
        for name in names:
            clip = clips[f"{ROOT}/{who}/visuals/{name}"]
            tracks = {t["name"]: t for t in clip["tracks"]}
            assert set(tracks) == {".position", ".quaternion"}
            assert len(tracks[".position"]["keys"]) == n

    # The animated end-effector sphere follows the plan's FK: adapted for the robot, LfD for the ghost.
    ee_geom = next(go.name for go in paper.visual_model.geometryObjects if go.name.startswith("end_effector"))
    fps = clips[f"{ROOT}/robot/visuals/{ee_geom}"]["fps"]
    for who, ee in (("robot", paper_plan.ee), ("ghost", paper_plan.ee_lfd)):
        keys = {t["name"]: t for t in clips[f"{ROOT}/{who}/visuals/{ee_geom}"]["tracks"]}[".position"]["keys"]
        got = np.array([k["value"] for k in keys])
        np.testing.assert_allclose(got, ee, atol=1e-9)
        times = np.array([k["time"] for k in keys]) / fps
        # Played at speed 0.25: the 0.5 s motion lasts 2 s.
        np.testing.assert_allclose(times, (paper_plan.t - paper_plan.t[0]) / 0.25)


def test_static_page_shows_robot_and_ghost_where_they_differ_most(exported, paper, paper_plan):
    """Before and after the animation the page shows one frame: the one where the adapted end effector is
    farthest from the LfD's, so that the ghost is seen apart from the robot (at frame 0 they coincide)."""
    _, _, cmds, _ = exported
    ee_geom = next(go.name for go in paper.visual_model.geometryObjects if go.name.startswith("end_effector"))
    still = transforms(cmds)
    robot_ee = still[f"{ROOT}/robot/visuals/{ee_geom}"][:3, 3]
    ghost_ee = still[f"{ROOT}/ghost/visuals/{ee_geom}"][:3, 3]
    deviation = np.linalg.norm(paper_plan.ee - paper_plan.ee_lfd, axis=1)
    n = int(np.argmax(deviation))
    np.testing.assert_allclose(robot_ee, paper_plan.ee[n], atol=1e-9)
    np.testing.assert_allclose(ghost_ee, paper_plan.ee_lfd[n], atol=1e-9)
    assert np.linalg.norm(robot_ee - ghost_ee) == pytest.approx(deviation.max(), rel=1e-9) and deviation.max() > 0.01


def test_export_scene_frame_and_camera(exported, paper_plan):
    _, _, cmds, _ = exported
    tfs, props = transforms(cmds), properties(cmds)
    T = tfs[ROOT]
    # The paper arm's y-up frame turned +90 deg about x: y -> z, z -> -y.
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    world = np.concatenate([paper_plan.ee, paper_plan.ee_lfd, paper_plan.spheres[:, :3]]) @ T[:3, :3].T + T[:3, 3]
    assert np.all(np.abs(world).max(axis=0) < 0.2)  # centred: the orbit controls look at the origin

    assert props[("/Background", "top_color")] == list(viz.BACKGROUND_TOP)
    assert props[("/Axes", "visible")] is False
    fov = props[("/Cameras/default/rotated/<object>", "fov")]
    x, y, z = props[("/Cameras/default/rotated/<object>", "position")]
    eye = np.array([x, -z, y])  # the camera node is y-up: world = (x, -z, y)
    np.testing.assert_allclose(tfs["/Cameras/default"], np.eye(4))
    # It looks from above, and across the avoidance: the deviations of the adapted path from the LfD
    # path (in MeshCat's world) stay visible on screen.
    back = eye / np.linalg.norm(eye)
    assert back[2] > np.sin(np.radians(10))
    D = (paper_plan.ee - paper_plan.ee_lfd) @ T[:3, :3].T
    u_overlap, f_best = overlap_direction(D)
    assert abs(back @ u_overlap) < 0.5  # not along the direction in which both paths overlap
    assert visible_fraction(D, back) >= f_best - 0.15  # the elevation bounds cost at most a little
    assert visible_fraction(D, back) > visible_fraction(D, u_overlap) + 0.3
    # Every trail point and obstacle surface is inside the view (looking at the origin, z up), and
    # the scene fills it: some point is near the border.
    back = eye / np.linalg.norm(eye)
    right = np.cross([0, 0, 1], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    obs = paper_plan.spheres
    surf = np.concatenate([obs[:, :3] + s * obs[:, 3:] * e for e in np.eye(3) for s in (1, -1)])
    pts = np.concatenate([world, surf @ T[:3, :3].T + T[:3, 3]])
    depth = np.linalg.norm(eye) - pts @ back
    tan_v = np.tan(np.radians(fov) / 2)
    u = np.abs(pts @ right) / depth / (tan_v * 4 / 3)
    v = np.abs(pts @ up) / depth / tan_v
    assert np.all(u < 1) and np.all(v < 1)
    assert max(u.max(), v.max()) > 0.6


def fibonacci_sphere(n: int = 4000) -> np.ndarray:
    """Nearly uniform unit vectors: a brute-force search independent of the SVD in viz."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def visible_fraction(D, v) -> float:
    """Share of the deviations' squared length left on screen when looking along ``v``."""
    v = np.asarray(v, float) / np.linalg.norm(v)
    return 1.0 - float(np.sum((D @ v) ** 2) / np.sum(D**2))


def overlap_direction(D):
    """The direction along which the deviations are largest (looking along it, the paths overlap),
    and the best visible fraction over all view directions, by brute force."""
    U = fibonacci_sphere()
    energy = np.sum((D @ U.T) ** 2, axis=0)
    return U[int(np.argmax(energy))], 1.0 - float(energy.min() / np.sum(D**2))


def test_avoidance_view_of_a_sideways_detour():
    """The paper's case: the LfD path lies in the x-z plane, the detour shifts it 3 cm in y."""
    s = np.linspace(0.0, 1.0, 50)
    ee_lfd = np.stack([0.06 + 0.06 * s, np.zeros_like(s), -0.16 + 0.2 * s + 0.05 * np.sin(np.pi * s)], axis=1)
    ee = ee_lfd + np.outer(0.03 * np.sin(np.pi * s) ** 2, [0.0, 1.0, 0.0])
    v = plot.avoidance_view(ee_lfd, ee)
    assert np.linalg.norm(v) == pytest.approx(1.0)
    assert abs(v[1]) < 1e-9  # normal to the detour: all 3 cm of it on screen
    assert visible_fraction(ee - ee_lfd, v) == pytest.approx(1.0)
    # ... and normal to the path's long axis (x-z chord), so that the path is seen side-on.
    chord = ee_lfd[-1] - ee_lfd[0]
    assert abs(v @ chord) / np.linalg.norm(chord) < 0.2
    # Without deviation: the normal of the path's plane (here y).
    np.testing.assert_allclose(np.abs(plot.avoidance_view(ee_lfd, ee_lfd)), [0, 1, 0], atol=1e-9)
    with pytest.raises(LfdPsoError, match="ee"):
        plot.avoidance_view(ee_lfd, ee[:-1])
    with pytest.raises(LfdPsoError, match="2 waypoints"):
        plot.avoidance_view(ee_lfd[:1], ee[:1])


def test_camera_sees_the_avoidance_from_any_detour_direction(paper, paper_plan, servers, tmp_path):
    """Whatever the direction of the detour, the default camera does not look along it."""
    world_R = viz.default_root_transform(paper)[:3, :3]
    s = np.linspace(0.0, 1.0, len(paper_plan.t))
    for d in ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, -1.0, 0.5]):
        d = np.asarray(d) / np.linalg.norm(d)
        D = np.outer(0.03 * np.sin(np.pi * s) ** 2, d)
        plan = make_plan(paper)
        plan.ee = plan.ee_lfd + D  # the trails are what the camera is chosen from
        v = viz.PlanViewer(plan, paper, start=False).view_direction
        Dw = D @ world_R.T
        u_overlap, f_best = overlap_direction(Dw)
        assert abs(v @ u_overlap) < 0.5, (d, v)
        assert visible_fraction(Dw, v) >= f_best - 0.15, (d, v)
    assert servers == []  # chosen before any server starts


def test_export_legend_and_title(exported, paper_plan):
    """The page says what the colours mean, in an HTML box outside the msgpack scene."""
    _, html, _, _ = exported
    box = re.search(r'<div id="lfdpso-legend".*?</div></div>', html, re.S)
    assert box and html.index(box.group(0)) < html.rindex("</body>")
    text = box.group(0)
    assert "lfdpso_pin plan: paper-arm" in text and "(0.120, -0.040, 0.040) m" in text
    for color, words in (
        (viz.LFD_COLOR, "LfD end-effector path"),
        (viz.ADAPTED_COLOR, "adapted end-effector path"),
        (viz.OBSTACLE_COLORS[0], "obstacle: obstacle_0"),
        (viz.OBSTACLE_COLORS[1], "obstacle: obstacle_1"),
        (viz.GOAL_COLOR, "goal \\(position\\)"),
    ):
        # each swatch in its colour, followed by its words
        assert re.search(f"background:#{color:06x};[^>]*></span>{words}", text), words
    assert "ghost robot: the LfD motion" in text
    assert "plays once" in text  # this export does not loop
    assert "end effector" not in text  # make_plan's report is empty: no verdict is invented


def test_legend_verdict_title_and_loop_from_the_plan(paper, servers, tmp_path):
    plan = make_plan(paper)
    plan.report = PlanReport.from_dict(
        {
            "space": "cartesian",
            "ee_collision_free": True,
            "ee_min_clearance_m": 7.3e-4,
            "arm_collision_free": False,
            "arm_colliding_waypoints": 3,
        }
    )
    html = viz.plan_to_html(plan, paper, tmp_path / "v.html", title="A <b> & c", loop=True).read_text("utf-8")
    assert "A &lt;b&gt; &amp; c" in html  # escaped
    assert "end effector: clear, min clearance 0.73 mm" in html
    assert "whole arm: NOT clear (3 waypoints in contact); plan in joint space" in html
    assert "animation loops" in html
    anim = next(c for c in decode_commands(html) if c["type"] == "set_animation")
    assert anim["options"]["repetitions"] == float("inf") and anim["options"]["play"] is True
    bare = viz.plan_to_html(plan, paper, tmp_path / "w.html", title="").read_text("utf-8")
    assert "lfdpso-legend" not in bare
    anim = next(c for c in decode_commands(bare) if c["type"] == "set_animation")
    assert anim["options"]["repetitions"] == 1


def test_ghost_and_obstacles_stay_visible(exported, paper, paper_plan):
    """The ghost writes no depth (it culls nothing behind it); each obstacle has an x-ray copy
    drawn without depth test, so a robot in front of it does not hide it."""
    _, _, cmds, _ = exported
    objs = objects(cmds)
    for go in paper.visual_model.geometryObjects:
        mat = material_of(objs[f"{ROOT}/ghost/visuals/{go.name}"])
        assert mat["depthWrite"] is False and mat["opacity"] <= 0.25
        assert "depthWrite" not in material_of(objs[f"{ROOT}/robot/visuals/{go.name}"])  # the robot is solid
    for k in range(len(paper_plan.spheres)):
        xray = objs[f"{ROOT}/obstacles/obstacle_{k}/xray"]
        mat = material_of(xray)
        assert mat["depthTest"] is False and mat["color"] == viz.OBSTACLE_COLORS[k] and mat["opacity"] < 0.3
        assert geometry_of(xray)["radius"] == pytest.approx(paper_plan.spheres[k, 3])
        assert f"{ROOT}/obstacles/obstacle_{k}/xray" not in transforms(cmds)  # it inherits the sphere's place


def test_block_stops_on_ctrl_c_and_prints_nothing(paper, paper_plan, servers, capsys, monkeypatch):
    viewer = viz.show_plan(paper_plan, paper, loop=True)
    pid = viewer.server_pid
    assert viewer.loop is True

    sleep = time.sleep

    def interrupt(_):  # the user's Ctrl-C, once (closing the server sleeps too)
        monkeypatch.setattr(time, "sleep", sleep)
        raise KeyboardInterrupt

    monkeypatch.setattr(time, "sleep", interrupt)
    viewer.block()
    assert capsys.readouterr().out == ""  # the library prints nothing; the CLI says "Ctrl-C to stop"
    assert not server_alive(pid)


def test_export_server_is_localhost_and_stopped(exported):
    *_, started = exported
    assert len(started) == 1
    server = started[0]
    assert urlparse(server.web_url).hostname == "127.0.0.1"
    assert urlparse(server.zmq_url).hostname == "127.0.0.1"
    assert server.listening == ["127.0.0.1"]  # meshcat 0.3.2 alone would listen on 0.0.0.0 and ::
    assert not server_alive(server.pid)


def test_plan_to_html_stops_the_server_on_error(paper, paper_plan, servers, tmp_path, monkeypatch):
    def broken(self):
        raise RuntimeError("scene failed")

    monkeypatch.setattr(viz.PlanViewer, "_build", broken)
    with pytest.raises(RuntimeError, match="scene failed"):
        viz.plan_to_html(paper_plan, paper, tmp_path / "x.html")
    assert len(servers) == 1 and not server_alive(servers[0].pid)
    assert not (tmp_path / "x.html").exists()


def test_plan_to_html_via_plan_and_options(paper, paper_plan, servers, tmp_path):
    out = paper_plan.to_html(tmp_path / "p.html", loop=True)  # Plan.to_html -> viz.plan_to_html
    assert out == tmp_path / "p.html" and out.is_file()
    anim = next(c for c in decode_commands(out.read_text(encoding="utf-8")) if c["type"] == "set_animation")
    assert anim["options"]["repetitions"] == float("inf")
    out2 = viz.plan_to_html(
        paper_plan, None, tmp_path / "q.html", root_transform=np.eye(4), center=False, ghost=False, loop=True
    )
    cmds = decode_commands(out2.read_text(encoding="utf-8"))
    np.testing.assert_allclose(transforms(cmds)[ROOT], np.eye(4))
    assert not any(p.startswith(f"{ROOT}/ghost/") for p in objects(cmds))
    anim = next(c for c in cmds if c["type"] == "set_animation")
    assert anim["options"]["repetitions"] == float("inf")
    assert len(servers) == 2 and not any(server_alive(s.pid) for s in servers)


def test_boxes_and_capsules_from_the_report(paper, tmp_path):
    """Plan.obstacles holds spheres; boxes and capsules come from report.obstacles."""
    plan = make_plan(paper)
    plan.report = PlanReport.from_dict(
        {
            "obstacles": [
                {"type": "Box", "center": [0.10, -0.02, -0.14], "half_extents": [0.01, 0.02, 0.03]},
                {"type": "Capsule", "a": [0.12, 0.02, 0.0], "b": [0.14, 0.02, 0.0], "radius": 0.005},
            ]
        }
    )
    cmds = decode_commands(
        viz.plan_to_html(plan, paper, tmp_path / "b.html", center=False, root_transform=np.eye(4)).read_text(
            encoding="utf-8"
        )
    )
    objs, tfs = objects(cmds), transforms(cmds)
    box = geometry_of(objs[f"{ROOT}/obstacles/other_0"])
    assert box["type"] == "BoxGeometry"
    np.testing.assert_allclose([box["width"], box["height"], box["depth"]], [0.02, 0.04, 0.06])
    np.testing.assert_allclose(tfs[f"{ROOT}/obstacles/other_0"][:3, 3], [0.10, -0.02, -0.14])
    body = f"{ROOT}/obstacles/other_1/body"
    assert geometry_of(objs[body])["type"] == "CylinderGeometry"
    # the cylinder's y axis is carried onto the capsule's axis a -> b, centred between them
    np.testing.assert_allclose(tfs[body][:3, :3] @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(tfs[body][:3, 3], [0.13, 0.02, 0.0])
    assert geometry_of(objs[body])["height"] == pytest.approx(0.02)


# --------------------------------------------------------------------------------- page size
def swing_plan(robot) -> Plan:
    """A 0.3 rad swing of every joint from the reference posture and a bent copy of it (any robot)."""
    t = paper_time()
    q_lfd = min_jerk(robot.q_ref, np.clip(robot.q_ref + 0.3, robot.lower, robot.upper), t)[0]
    s = (t - t[0]) / (t[-1] - t[0])
    q = np.clip(q_lfd + 0.3 * np.sin(np.pi * s)[:, None] ** 2, robot.lower, robot.upper)
    ee = robot.fk_batch(q)
    return Plan(
        t=t,
        q=q,
        ee=ee,
        q_lfd=q_lfd,
        ee_lfd=robot.fk_batch(q_lfd),
        fitness=np.ones(2),
        obstacles=np.array([[*(ee[len(t) // 2] + [0.1, 0.0, 0.0]), 0.05]]),
        query=ee[-1],
        collision_free=True,
        report={},
        robot=robot,
    )


def test_collada_text_is_the_file_to_a_tenth_of_a_millimetre_and_compresses_to_two_thirds():
    """#34 item 8: the Collada meshes of a page are their files with the numbers rounded, nothing else changed:
    the text outside ``<float_array>`` is the file's, each array has its count of numbers, positions within
    1e-4 of the array's extent (30 um on a 30 cm link), normals within 5e-4; compressed, two thirds or less."""
    robot = load_robot("panda")
    arrays = re.compile(r"(<float_array\b[^>]*>)([^<]*)(</float_array>)")
    before = after = 0
    for path in sorted({go.meshPath for go in robot.visual_model.geometryObjects}):
        text = Path(path).read_text()
        small = compact_collada(text)
        assert arrays.sub("", small) == arrays.sub("", text), path
        old, new = arrays.findall(text), arrays.findall(small)
        assert [h for h, _, _ in old] == [h for h, _, _ in new] and old
        for (head, a, _), (_, b, _) in zip(old, new):
            x, y = np.array(a.split(), dtype=float), np.array(b.split(), dtype=float)
            assert x.shape == y.shape, head
            tol = 5e-4 if "normal" in head.lower() else 1e-4 * max(float(np.ptp(x)), 1e-12)
            assert np.abs(x - y).max() <= tol * (1 + 1e-9), head
        before += len(zlib.compress(text.encode()))
        after += len(zlib.compress(small.encode()))
    assert after <= 0.7 * before, (before, after)


def test_each_mesh_file_is_stored_once_and_the_page_is_bounded(tmp_path):
    """The Panda with a ghost of its visual meshes: 22 nodes draw 10 distinct Collada files (robot and ghost
    alike, and both fingers are ``finger.dae``). Every node's command carries its file's bytes exactly, read
    from disk here, and the page stores each file once: its size is MeshCat's script, the distinct files
    compressed, and a part that grows with frames x nodes (the animation's transforms), not with meshes."""
    import meshcat

    robot = load_robot("panda")
    plan = swing_plan(robot)
    html = viz.plan_to_html(plan, robot, tmp_path / "p.html", ghost="visual").read_text("utf-8")
    cmds = objects(decode_commands(html))
    files = {}
    for go in robot.visual_model.geometryObjects:
        text = compact_collada(Path(go.meshPath).read_text())  # its numbers rounded (test_collada_text_...)
        files[go.meshPath] = text
        robot_obj = cmds[f"{ROOT}/robot/visuals/{go.name}"]["object"]["object"]
        assert robot_obj["format"] == "dae" and robot_obj["data"] == text, go.name
        assert geometry_of(cmds[f"{ROOT}/ghost/visuals/{go.name}"])["data"] == text, go.name
    assert len(robot.visual_model.geometryObjects) == 11 and len(files) == 10
    data, _ = page_stream(html)
    for path, text in files.items():
        assert data.count(text.encode()) == 1, path
    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").stat().st_size
    meshes = 4 / 3 * len(zlib.compress("".join(files.values()).encode()))
    frames, nodes = len(plan.t), 2 * len(robot.visual_model.geometryObjects)  # the links of robot and ghost
    rest = len(html) - script - meshes
    # ~150 bytes per animated node and frame (position and quaternion keys, msgpack, compressed, base64)
    # and ~60 kB of trails, obstacles and page text: far below one more copy of the meshes (~2 MB).
    assert rest < 150 * frames * nodes + 100_000, (len(html), script, meshes, rest)


# --------------------------------------------------------------------------------- live viewer
def test_show_plan_serves_on_localhost_until_closed(paper, paper_plan, servers, capsys):
    viewer = viz.show_plan(paper_plan, paper)
    try:
        assert urlparse(viewer.url).hostname == "127.0.0.1"
        assert capsys.readouterr().out == ""  # the library prints nothing
        assert viewer.running and server_alive(viewer.server_pid)
        assert servers[0].listening == ["127.0.0.1"]
        html = viewer.notebook_html(height=300)
        assert "<iframe srcdoc=" in html.data and "&quot;" in html.data and "height: 300px" in html.data
        assert viewer.url in viewer.jupyter_cell().data
        viewer.replay()
        pid = viewer.server_pid
    finally:
        viewer.close()
    assert not server_alive(pid)
    assert not viewer.running
    viewer.close()  # idempotent
    assert viewer.url.startswith("http://127.0.0.1:")  # still says where it was
    with pytest.raises(LfdPsoError, match="not running"):
        viewer.static_html()
    with pytest.raises(LfdPsoError, match="never started"):
        _ = viz.PlanViewer(paper_plan, paper, start=False).url


def test_server_dies_with_its_owner(tmp_path):
    """A viewer whose Python process is killed (no atexit) does not leave its server behind."""
    script = textwrap.dedent("""
        import sys, time
        sys.path.insert(0, sys.argv[1])
        from test_viz import make_plan
        from lfdpso_pin import viz
        from lfdpso_pin.robot import load_robot
        robot = load_robot("paper-arm")
        v = viz.show_plan(make_plan(robot), robot)
        print("PID", v.server_pid, flush=True)
        time.sleep(60)
    """)
    owner = subprocess.Popen(
        [sys.executable, "-c", script, os.path.dirname(__file__)], stdout=subprocess.PIPE, text=True
    )
    try:
        pid = None
        for line in owner.stdout:
            if line.startswith("PID"):
                pid = int(line.split()[1])
                break
        assert pid is not None and server_alive(pid)
    finally:
        owner.send_signal(signal.SIGKILL)
        owner.wait()
    gone = wait_gone(pid)
    if not gone:  # don't leave it running for the rest of the session
        os.kill(pid, signal.SIGKILL)
    assert gone, "the server outlived the process that started it"


# --------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "change, match",
    [
        (dict(q=np.zeros((50, 4))), "plan.q"),
        (dict(ee=np.zeros((49, 3))), "plan.ee"),
        (dict(q_lfd=np.full((50, 3), np.nan)), "NaN"),
        (dict(t=np.zeros(50)), "increasing"),
        (dict(obstacles=np.array([[0.1, 0.0, 0.0, -0.01]])), "radi"),
        (dict(obstacles=np.zeros((2, 3))), "obstacles"),
    ],
)
def test_bad_plans_are_refused_before_any_server(paper, paper_plan, servers, tmp_path, change, match):
    fields = {
        k: getattr(paper_plan, k)
        for k in ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query", "collision_free")
    }
    fields.update(change)
    with pytest.raises(LfdPsoError, match=match):  # bad obstacles are refused by Plan itself
        bad = Plan(**fields, robot=paper)
        viz.plan_to_html(bad, paper, tmp_path / "bad.html")
    assert servers == []


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(root_transform=np.diag([2.0, 1, 1, 1])), "rigid"),
        (dict(root_transform=np.eye(3)), "root_transform"),
        (dict(view_direction=[0, 0, 1]), "vertical"),
        (dict(speed=0), "speed"),
        (dict(ghost="wire"), "ghost"),
        (dict(fov=180), "fov"),
    ],
)
def test_bad_options_are_refused(paper, paper_plan, servers, tmp_path, kwargs, match):
    with pytest.raises(LfdPsoError, match=match):
        viz.plan_to_html(paper_plan, paper, tmp_path / "bad.html", **kwargs)
    assert servers == []


def test_missing_robot_and_empty_obstacles(paper, paper_plan, servers, tmp_path):
    fields = {
        k: getattr(paper_plan, k) for k in ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "query", "collision_free")
    }
    with pytest.raises(LfdPsoError, match="robot"):
        viz.plan_to_html(Plan(**fields, obstacles=np.zeros((0, 4))), None, tmp_path / "a.html")
    assert servers == []
    out = viz.plan_to_html(Plan(**fields, obstacles=np.zeros((0, 4))), paper, tmp_path / "b.html")
    assert not any("/obstacles/" in p for p in objects(decode_commands(out.read_text(encoding="utf-8"))))


def test_default_root_transform():
    class Named:
        def __init__(self, name):
            self.name = name

    R = viz.default_root_transform(Named("paper-arm"))
    np.testing.assert_allclose(R[:3, :3] @ [0, 1, 0], [0, 0, 1])  # the paper's up (y) is MeshCat's z
    np.testing.assert_allclose(viz.default_root_transform(Named("ur5")), np.eye(4))


# --------------------------------------------------------------------------------- figures (plot.py)
@pytest.fixture
def detour_plan(paper):
    """The paper's case: a 3 cm sideways detour (in y) around a sphere on the LfD path."""
    plan = make_plan(paper)
    s = np.linspace(0.0, 1.0, len(plan.t))
    plan.ee = plan.ee_lfd + np.outer(0.03 * np.sin(np.pi * s) ** 2, [0.0, -1.0, 0.0])
    mid = plan.ee_lfd[len(s) // 2]
    plan.obstacles = np.array([[*mid, 0.02]])
    plan.report = PlanReport.from_dict(
        {"r_safe": 0.001, "arm_colliding_waypoints_lfd": 12, "arm_colliding_waypoints": 3}
    )
    return plan


def test_fig5_looks_across_the_detour(detour_plan):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lfdpso_pin import plot

    ax = plot.plot_trajectory_3d(detour_plan)
    try:
        e, a = np.radians(ax.elev), np.radians(ax.azim)
        eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # Matplotlib's view direction
        D = detour_plan.ee - detour_plan.ee_lfd
        assert visible_fraction(D, eye) > 0.99  # the whole 3 cm is on screen
        texts = " ".join(t.get_text() for t in ax.texts)
        # Clearances printed: the LfD path runs through the sphere's centre (-20 mm), the detour clears it.
        lfd_clr = plot.min_clearance(detour_plan, detour_plan.ee_lfd)
        assert lfd_clr == pytest.approx(-0.02, abs=1e-12)
        assert f"LfD (MPG): {lfd_clr * 1e3:.2f} mm" in texts
        assert "whole arm (all links), waypoints in contact: LfD 12 -> plan 3" in texts
        assert "end-effector waypoints in R + R_safe" in " ".join(t.get_text() for t in ax.get_legend().get_texts())
    finally:
        plt.close(ax.figure)


def test_projection_shows_the_detour_true_to_scale(detour_plan):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lfdpso_pin import plot

    ax = plot.plot_projection(detour_plan, unit="cm")
    try:
        lfd, adapted = (np.asarray(line.get_xydata()) for line in ax.get_lines()[:2])
        # The projected gap between the paths is the whole detour (up to 3 cm), waypoint by waypoint.
        D = detour_plan.ee - detour_plan.ee_lfd
        np.testing.assert_allclose(
            np.linalg.norm(adapted - lfd, axis=1), 100 * np.linalg.norm(D, axis=1), rtol=1e-9, atol=1e-12
        )
        assert "[cm]" in ax.get_xlabel() and "[cm]" in ax.get_ylabel()
    finally:
        plt.close(ax.figure)


def test_saved_figures_labels_and_legend_outside(detour_plan, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lfdpso_pin import plot

    paths = plot.save_paper_figures(detour_plan, tmp_path, others={"another run": detour_plan})
    assert [p.name for p in paths] == [
        "fig4_lfd_collision.png",
        "fig5_adapted.png",
        "fig6_axes.png",
        "fig7_fitness.png",
    ]
    assert all(p.stat().st_size > 10_000 for p in paths)
    axes = plot.plot_axes(detour_plan, unit="mm")
    assert [a.get_ylabel() for a in axes[:, 1]] == ["modification x [mm]", "modification y [mm]", "modification z [mm]"]
    plt.close(axes[0][0].figure)
    ax = plot.plot_fitness([detour_plan, detour_plan], labels=["a", "b"])
    fig = ax.figure
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.y1 < ax.get_window_extent().y0  # below the axes: it covers no curve
    plt.close(fig)


def test_grid_only_when_asked_at_the_base(paper, paper_plan, servers, tmp_path):
    def export(name, **kw):
        return decode_commands(viz.plan_to_html(paper_plan, paper, tmp_path / name, **kw).read_text(encoding="utf-8"))

    assert properties(export("a.html"))[("/Grid", "visible")] is False
    cmds = export("g.html", grid=True)
    assert properties(cmds)[("/Grid", "visible")] is True
    tfs = transforms(cmds)
    # A translation to the robot base (the scene root's origin); MeshCat's own turn of the grid
    # (three.js grids lie in x-z) sits on /Grid/<object> and is left alone.
    np.testing.assert_allclose(tfs["/Grid"][:3, :3], np.eye(3))
    np.testing.assert_allclose(tfs["/Grid"][:3, 3], tfs[ROOT][:3, 3], atol=1e-12)


def test_cylinders_cones_names_and_a_camera_on_the_whole_scene(paper, tmp_path):
    """MoveIt objects: cylinders and cones drawn along their axis, nodes and legend by name, and the
    camera framing a far obstacle too (the view holds every corner of its box)."""
    import pinocchio as pin

    from lfdpso_pin import Box, Cone, Cylinder
    from lfdpso_pin.obstacles import obstacle_to_dict

    R = pin.rpy.rpyToMatrix(0.4, -0.3, 0.2)
    solids = [
        Cylinder([0.12, 0.02, 0.0], 0.005, 0.03, R, name="Can1"),
        Cone([0.10, -0.05, 0.02], 0.01, 0.02, name="shelf/0"),
        Box([0.6, 0.5, 0.4], [0.05, 0.05, 0.05], name="far"),
    ]
    plan = make_plan(paper)
    plan.report = PlanReport.from_dict({"obstacles": [obstacle_to_dict(o) for o in solids]})
    path = viz.plan_to_html(plan, paper, tmp_path / "c.html", center=False, root_transform=np.eye(4))
    html = path.read_text(encoding="utf-8")
    cmds = decode_commands(html)
    objs, tfs, props = objects(cmds), transforms(cmds), properties(cmds)
    can = geometry_of(objs[f"{ROOT}/obstacles/Can1"])
    assert can["type"] == "CylinderGeometry" and can["height"] == pytest.approx(0.03)
    assert can["radiusTop"] == can["radiusBottom"] == pytest.approx(0.005)
    T = tfs[f"{ROOT}/obstacles/Can1"]
    np.testing.assert_allclose(T[:3, :3] @ [0, 1, 0], R[:, 2], atol=1e-12)  # three.js y -> the axis
    np.testing.assert_allclose(T[:3, 3], [0.12, 0.02, 0.0])
    cone = geometry_of(objs[f"{ROOT}/obstacles/shelf/0"])
    assert cone["radiusTop"] == 0 and cone["radiusBottom"] == pytest.approx(0.01)  # the tip at +z
    np.testing.assert_allclose(tfs[f"{ROOT}/obstacles/shelf/0"][:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    legend = re.search(r'<div id="lfdpso-legend".*?</div></div>', html, re.S).group(0)
    # Each obstacle in a colour of its own, and the legend names it by its swatch (#34 item 8).
    colors = {}
    for name in ("obstacle_0", "obstacle_1", "Can1", "shelf/0", "far"):
        colors[name] = material_of(objs[f"{ROOT}/obstacles/{name}"])["color"]
        assert re.search(f"background:#{colors[name]:06x};[^>]*></span>obstacle: {re.escape(name)}<", legend), name
    assert len(set(colors.values())) == 5, colors
    # the camera: every corner of the far box inside the view
    fov = props[("/Cameras/default/rotated/<object>", "fov")]
    x, y, z = props[("/Cameras/default/rotated/<object>", "position")]
    eye = np.array([x, -z, y])
    back = eye / np.linalg.norm(eye)
    right = np.cross([0, 0, 1], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    corners = np.array([[x, y, z] for x in (0.55, 0.65) for y in (0.45, 0.55) for z in (0.35, 0.45)])
    depth = np.linalg.norm(eye) - corners @ back
    tan_v = np.tan(np.radians(fov) / 2)
    assert np.all(np.abs(corners @ right) / depth < tan_v * 4 / 3) and np.all(np.abs(corners @ up) / depth < tan_v)


def test_episode_page_animates_the_moving_spheres(paper, tmp_path):
    """A simulated episode's page (#24): the executed arm, the LfD ghost, the spheres on their true tracks."""
    from lfdpso_pin import MPG, LfdPsoPlanner, make_demonstrations
    from lfdpso_pin.paper import PAPER_QUERY
    from lfdpso_pin.reactive import ReactivePlanner
    from lfdpso_pin.sim import MovingSphere, simulate

    demos = make_demonstrations(paper)
    mpg = MPG().fit(demos.queries, demos)
    t, q = mpg.predict(PAPER_QUERY)
    ee = paper.fk_batch(q)
    sphere = MovingSphere(tuple(ee[25] - np.array([0.0, 0.0, 0.05]) * t[25]), 0.012, (0.0, 0.0, 0.05))
    rp = ReactivePlanner(LfdPsoPlanner(paper, mpg, space="joint"), clock=lambda: 0.0)  # a frozen clock: no deadline
    ep = simulate(rp, paper, PAPER_QUERY, [sphere], t_max=0.8, dt=0.005)
    html = viz.episode_to_html(ep, paper, PAPER_QUERY, tmp_path / "ep.html", every=0.02).read_text("utf-8")
    assert "moving spheres (true positions)" in html and "executed end-effector path" in html
    assert ("executed motion: clear" in html) == (not ep.collided)
    cmds = decode_commands(html)
    clips = {a["path"]: a["clip"] for c in cmds if c["type"] == "set_animation" for a in c["animations"]}
    keys = {tr["name"]: tr for tr in clips[f"{ROOT}/obstacles/obstacle_0"]["tracks"]}[".position"]["keys"]
    got = np.array([k["value"] for k in keys])
    k = np.unique(np.append(np.arange(0, len(ep.t), 4), len(ep.t) - 1))
    np.testing.assert_allclose(got, ep.centers[k, 0], atol=1e-12)  # the true track, frame by frame


def test_a_mesh_robot_page_grows_with_frames_not_with_meshes(tmp_path):
    # Issue #23: "a UR10 page is 13 MB (meshes repeated per frame?)". The meshes are stored once
    # (test_each_mesh_file_is_stored_once_and_the_page_is_bounded); frames add transforms only.
    robot = load_robot("ur5")
    sizes = {}
    for n in (50, 150):
        t = paper_time(n=n)
        q_lfd = min_jerk(robot.q_ref, robot.q_ref + 0.3, t)[0]
        q = q_lfd + 0.1 * np.sin(np.pi * t / t[-1])[:, None]
        plan = Plan(
            t=t,
            q=q,
            ee=robot.fk_batch(q),
            q_lfd=q_lfd,
            ee_lfd=robot.fk_batch(q_lfd),
            fitness=np.array([2.0, 1.0]),
            obstacles=np.zeros((0, 4)),
            query=robot.fk(q[-1]),
            collision_free=True,
            report={},
            robot=robot,
        )
        html = plan.to_html(tmp_path / f"ur5_{n}.html").read_text()
        sizes[n] = len(html)
    # Three times the frames: a few per cent more page, not three times the meshes.
    assert sizes[150] < 1.1 * sizes[50], sizes


# ------------------------------------------------------------------ goal, tool frame, moment (#34 item 8)
def _clips(cmds) -> dict:
    return {a["path"]: a["clip"] for c in cmds if c["type"] == "set_animation" for a in c["animations"]}


def _pin_tool_pose(robot, q) -> np.ndarray:
    """The end-effector frame's placement by Pinocchio's FK, independently of Robot.fk_pose."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return data.oMf[robot.model.getFrameId(robot.ee_frame)].homogeneous


def test_goal_marker_tool_frame_and_the_moment_shown(exported, paper, paper_plan):
    _, html, cmds, _ = exported
    objs, tfs = objects(cmds), transforms(cmds)
    goal = f"{ROOT}/goal/point"
    assert material_of(objs[goal])["color"] == viz.GOAL_COLOR
    np.testing.assert_allclose(tfs[goal][:3, 3], paper_plan.query, atol=1e-12)
    assert f"{ROOT}/goal/frame" not in objs  # a position goal has no frame
    # The tool frame's axes: at the still frame, then along the whole motion (FK of every waypoint).
    assert objs[f"{ROOT}/tool"]["object"]["object"]["type"] == "LineSegments"
    k = int(np.argmax(np.linalg.norm(paper_plan.ee - paper_plan.ee_lfd, axis=1)))
    np.testing.assert_allclose(tfs[f"{ROOT}/tool"], _pin_tool_pose(paper, paper_plan.q[k]), atol=1e-9)
    tracks = {tr["name"]: tr for tr in _clips(cmds)[f"{ROOT}/tool"]["tracks"]}
    got = np.array([key["value"] for key in tracks[".position"]["keys"]])
    want = np.array([_pin_tool_pose(paper, q)[:3, 3] for q in paper_plan.q])
    np.testing.assert_allclose(got, want, atol=1e-9)
    legend = re.search(r'<div id="lfdpso-legend".*?</div></div>', html, re.S).group(0)
    n = len(paper_plan.t)
    t = paper_plan.t - paper_plan.t[0]
    still = f"shown: t = {t[k]:.2f} s of {t[-1]:.2f} s (waypoint {k + 1} of {n}"
    assert f'<div id="lfdpso-moment" style="font-weight:bold">{still}' in legend
    assert 'getElementById("lfdpso-moment")' in html  # the line follows the animation while it plays
    assert "tool frame" in legend


def test_a_pose_goal_shows_its_frame(paper, tmp_path):
    import pinocchio as pin

    plan = make_plan(paper)
    M = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), np.array(QUERY, dtype=float))
    quat = pin.SE3ToXYZQUAT(M)[3:].tolist()
    plan.report = PlanReport.from_dict({"goal": {"type": "pose", "position": list(QUERY), "quaternion": quat}})
    html = viz.plan_to_html(plan, paper, tmp_path / "pose.html").read_text("utf-8")
    cmds = decode_commands(html)
    objs, tfs = objects(cmds), transforms(cmds)
    assert objs[f"{ROOT}/goal/frame"]["object"]["object"]["type"] == "LineSegments"
    np.testing.assert_allclose(tfs[f"{ROOT}/goal/frame"], M.homogeneous, atol=1e-12)
    assert "goal (pose, its frame&#x27;s axes)" in html


def test_legend_rows_name_each_colour_after_a_given_label(paper_plan):
    from lfdpso_pin.viz.page import _obstacle_rows

    a, b = viz.OBSTACLE_COLORS[:2]
    rows = _obstacle_rows(paper_plan, [("s0", a), ("s1", b)], "moving spheres")
    assert rows == [(f"#{a:06x}", "disc", "moving spheres: s0"), (f"#{b:06x}", "disc", "moving spheres: s1")]
    assert _obstacle_rows(paper_plan, [("s0", a)], "moving spheres") == [(f"#{a:06x}", "disc", "moving spheres")]
    assert _obstacle_rows(paper_plan, [("s0", a), ("s1", b)], None)[1][2] == "obstacle: s1"


def test_an_attached_object_is_drawn_moving_with_its_link(paper, servers, tmp_path):
    """A box attached to the paper arm's link3 is a node of the robot, whose animation puts it where
    Pinocchio's FK of the link times the box's offset puts it, in every frame."""
    import pinocchio as pin

    from lfdpso_pin import Box

    offset = pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.0, 0.0), np.array([0.01, 0.0, 0.02]))
    held = paper.attach("link3", Box(offset.translation, [0.01, 0.01, 0.005], offset.rotation, name="box"))
    plan = make_plan(held)
    cmds = decode_commands(viz.plan_to_html(plan, held, tmp_path / "p.html").read_text("utf-8"))
    assert f"{ROOT}/robot/visuals/box" in objects(cmds)
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    clip = {a["path"]: a["clip"] for a in anim["animations"]}[f"{ROOT}/robot/visuals/box"]
    keys = {t["name"]: t for t in clip["tracks"]}[".position"]["keys"]
    got = np.array([k["value"] for k in keys])
    data = paper.model.createData()
    fid = paper.model.getFrameId("link3", pin.FrameType.BODY)
    ref = []
    for q in plan.q:
        pin.framesForwardKinematics(paper.model, data, paper.configuration(q))
        ref.append((data.oMf[fid] * offset).translation)
    np.testing.assert_allclose(got, np.array(ref), atol=1e-9)
