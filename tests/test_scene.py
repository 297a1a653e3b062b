"""Scenes from files: meshes and point clouds as Coal geometry, scene JSON files, bad inputs."""

import json

import coal
import numpy as np
import pytest

from lfdpso_pin import LfdPsoPlanner, Plan, load_scene, save_scene
from lfdpso_pin.cli import main
from lfdpso_pin.collision import Box, Capsule, CollisionScene, Cylinder, Mesh, PointCloud, Sphere, read_points
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.paper import PAPER_QUERY

# A cube [-1, 1]^3 as 12 outward triangles.
CUBE_V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
CUBE_F = [
    (0, 1, 3),
    (0, 3, 2),
    (4, 6, 7),
    (4, 7, 5),
    (0, 4, 5),
    (0, 5, 1),
    (2, 3, 7),
    (2, 7, 6),
    (0, 2, 6),
    (0, 6, 4),
    (1, 5, 7),
    (1, 7, 3),
]


def write_obj(path, V, F):
    with open(path, "w") as f:
        f.writelines(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    return path


def write_stl(path, V, F):
    with open(path, "w") as f:
        f.write("solid cube\n")
        for tri in F:
            a, b, c = V[list(tri)]
            n = np.cross(b - a, c - a)
            f.write(f"facet normal {n[0]} {n[1]} {n[2]}\nouter loop\n")
            f.writelines(f"vertex {p[0]} {p[1]} {p[2]}\n" for p in (a, b, c))
            f.write("endloop\nendfacet\n")
        f.write("endsolid cube\n")
    return path


def write_ply(path, P, binary=False):
    head = (
        f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\ncomment test\n"
        f"element vertex {len(P)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(head.encode())
        if binary:
            rec = np.zeros(len(P), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1")])
            rec["x"], rec["y"], rec["z"] = P.T
            f.write(rec.tobytes())
        else:
            f.writelines(f"{x} {y} {z} 7\n".encode() for x, y, z in P.astype(np.float32))
    return path


def box_distance(p, c, h):
    """Analytic distance from a point outside an axis-aligned box (centre c, half extents h)."""
    return float(np.linalg.norm(np.maximum(np.abs(p - c) - h, 0.0)))


def coal_distance(geom, placement, shape, p):
    res = coal.DistanceResult()
    return coal.distance(
        geom,
        coal.Transform3s(placement.rotation, placement.translation),
        shape,
        coal.Transform3s(np.eye(3), p),
        coal.DistanceRequest(),
        res,
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    write_obj(d / "cube.obj", CUBE_V, CUBE_F)
    write_stl(d / "cube.stl", CUBE_V, CUBE_F)
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-0.02, 0.02, (300, 3))
    np.save(d / "cloud.npy", cloud)
    write_ply(d / "cloud.ply", cloud)
    write_ply(d / "cloud_bin.ply", cloud, binary=True)
    return d, cloud


# ---------------------------------------------------------------- meshes
@pytest.mark.parametrize("fname", ["cube.obj", "cube.stl"])
def test_mesh_distance_matches_analytic_box(files, fname):
    d, _ = files
    center, h = np.array([0.3, -0.1, 0.2]), np.array([0.05, 0.08, 0.02])
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    mesh = Mesh(d / fname, scale=h, center=center, rotation=R)
    geom, placement = mesh.to_coal()
    rng = np.random.default_rng(1)
    r = 0.01
    for _ in range(30):
        p = center + rng.uniform(-0.3, 0.3, 3)
        local = R.T @ (p - center)
        ref = box_distance(local, 0.0, h) - r
        if ref <= 0.002:
            continue
        np.testing.assert_allclose(coal_distance(geom, placement, coal.Sphere(r), p), ref, atol=1e-6)


def test_mesh_surface_vs_convex_inside(files):
    """Coal's BVH distance is signed only across the surface; the convex hull is signed inside too."""
    d, _ = files
    surface, solid = Mesh(d / "cube.obj", 0.1), Mesh(d / "cube.obj", 0.1, convex=True)
    assert not surface.signed and solid.signed
    sphere = coal.Sphere(0.02)
    inside = np.zeros(3)
    assert coal_distance(*solid.to_coal(), sphere, inside) == pytest.approx(-0.12, abs=1e-6)
    assert coal_distance(*surface.to_coal(), sphere, inside) == pytest.approx(0.08, abs=1e-6)  # documented
    crossing = np.array([0.0, 0.0, 0.11])  # through the top face: negative on both
    assert coal_distance(*surface.to_coal(), sphere, crossing) == pytest.approx(-0.01, abs=1e-6)


def test_mesh_triangles_in_world(files):
    d, _ = files
    V, T = Mesh(d / "cube.obj", 0.5, center=(1.0, 2.0, 3.0)).triangles()
    assert T.shape == (12, 3) and V.shape == (8, 3)
    np.testing.assert_allclose(V.min(axis=0), [0.5, 1.5, 2.5])


# ---------------------------------------------------------------- point clouds
def test_octree_distance_bounded_by_brute_force(files):
    """Occupied voxels contain their points: brute-force nearest point minus a voxel diagonal <= d <= it."""
    _, cloud = files
    res = 0.004
    pc = PointCloud(cloud, res, center=(0.1, 0.0, 0.0))
    geom, placement = pc.to_coal()
    P = pc.world_points()
    rng = np.random.default_rng(2)
    r = 0.01
    for _ in range(20):
        p = np.array([0.1, 0.0, 0.0]) + rng.normal(0, 1, 3) / 10 * rng.uniform(0.5, 1.5)
        bf = np.linalg.norm(P - p, axis=1).min() - r
        if bf < 0.01:
            continue
        d = coal_distance(geom, placement, coal.Sphere(r), p)
        assert bf - np.sqrt(3) * res - 1e-9 <= d <= bf + 1e-9


def test_point_cloud_files(files):
    d, cloud = files
    for name in ("cloud.npy", "cloud.ply", "cloud_bin.ply"):
        P = read_points(d / name)
        np.testing.assert_allclose(P, cloud, atol=1e-6)  # float32 in the PLY files
    pc = PointCloud.from_file(d / "cloud.npy", 0.01)
    assert pc.path == str(d / "cloud.npy") and pc.points.shape == (300, 3)


def test_scene_distance_to_cloud_counts_contact(arm):
    """A cloud through an arm link: contact (d < 0) in the scene, and penetration > 0."""
    q = arm.q_ref
    link = arm.frame_positions(q)[2]
    pts = link + np.random.default_rng(3).normal(0, 0.002, (200, 3))
    scene = CollisionScene(arm, [PointCloud(pts, 0.002)], r_safe=0.001)
    assert scene.distances(q)[0] < 0
    assert scene.in_collision(q) and scene.penetration(q)[0] > 0
    far = CollisionScene(arm, [PointCloud(pts + [1.0, 0.0, 0.0], 0.002)])
    d = far.distances(q)[0]
    assert 0 < d <= PointCloud.distance_cap  # capped beyond 5 cm (documented)


# ---------------------------------------------------------------- scene files
def test_scene_file_all_types_and_relative_paths(files, tmp_path):
    d, _ = files
    scene = {
        "obstacles": [
            {"type": "sphere", "center": [0.5, 0, 0.4], "radius": 0.05, "name": "ball"},
            {"type": "box", "center": [0.5, 0, 0.1], "half_extents": [0.3, 0.4, 0.02], "rpy": [0, 0, 0.3]},
            {"type": "capsule", "a": [0.4, -0.2, 0.3], "b": [0.4, 0.2, 0.3], "radius": 0.03},
            {"type": "capsule", "center": [0.4, 0, 0.3], "length": 0.4, "radius": 0.03, "rpy": [-np.pi / 2, 0, 0]},
            {"type": "mesh", "path": "cube.obj", "scale": 0.1, "center": [0.6, 0, 0], "convex": True},
            {"type": "point_cloud", "path": "cloud.ply", "resolution": 0.01},
            {"type": "PointCloud", "points": [[0, 0, 0], [0.01, 0, 0]], "resolution": 0.005},
            {"type": "cylinder", "center": [0.6, 0.2, 0.1], "radius": 0.03, "length": 0.14, "rpy": [np.pi / 2, 0, 0]},
        ]
    }
    (d / "scene.json").write_text(json.dumps(scene))
    obs = load_scene(d / "scene.json")
    kinds = [type(o) for o in obs]
    assert kinds == [Sphere, Box, Capsule, Capsule, Mesh, PointCloud, PointCloud, Cylinder]
    np.testing.assert_allclose(obs[7].axis, [0, -1, 0], atol=1e-15)  # roll pi/2 takes z to -y
    assert obs[0].name == "ball"
    np.testing.assert_allclose(
        np.array(obs[1].rotation)[:2, :2], [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]]
    )
    np.testing.assert_allclose([obs[3].a, obs[3].b], [obs[2].a, obs[2].b], atol=1e-12)
    assert obs[4].path == str(d / "cube.obj")  # relative to the scene file, not the working directory
    # round trip through save_scene (absolute paths) from another folder
    out = save_scene(obs, tmp_path / "again.json")
    back = load_scene(out)
    assert [type(o) for o in back] == kinds
    assert back[4].path == obs[4].path and back[2] == obs[2]
    np.testing.assert_array_equal(back[6].points, obs[6].points)
    assert back[7] == obs[7]


BAD = [
    ({"obstacles": [{"type": "torus", "radius": 1}]}, "unknown obstacle type 'torus'"),
    ({"obstacles": [{"center": [0, 0, 0]}]}, 'has no "type"'),
    ({"obstacles": [{"type": "box", "center": [0, 0, 0], "size": [1, 1, 1]}]}, "unknown field(s) size"),
    ({"obstacles": [{"type": "sphere", "center": [0, 0, 0]}]}, "missing field 'radius'"),
    ({"obstacles": [{"type": "sphere", "center": [0, 0], "radius": 1}]}, "center"),
    ({"obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": -1}]}, "radius"),
    ({"obstacles": [{"type": "mesh", "path": "missing.stl"}]}, "mesh file not found"),
    ({"obstacles": [{"type": "mesh", "path": "garbage.stl"}]}, "cannot read mesh"),
    ({"obstacles": [{"type": "mesh", "path": "cube.obj", "scale": [1, 0]}]}, "scale"),
    ({"obstacles": [{"type": "point_cloud", "path": "garbage.ply"}]}, "cannot read point cloud"),
    ({"obstacles": [{"type": "point_cloud", "path": "flat.npy"}]}, "shape (K, 3)"),
    ({"obstacles": [{"type": "point_cloud", "path": "nan.npy"}]}, "NaN"),
    ({"obstacles": [{"type": "point_cloud", "path": "cloud.xyz"}]}, "unknown point cloud format"),
    ({"obstacles": [{"type": "point_cloud"}]}, "give path"),
    ({"obstacles": [{"type": "box", "center": [0, 0, 0], "half_extents": [1, 1, 1], "rpy": [0, 0]}]}, "rpy"),
    ({"things": []}, "unknown key(s)"),
    ({"obstacles": {"type": "sphere"}}, "must be a list"),
]


@pytest.mark.parametrize("content, message", BAD, ids=[m for _, m in BAD])
def test_bad_scene_files_name_file_and_entry(tmp_path, content, message):
    (tmp_path / "garbage.stl").write_text("not a mesh")
    (tmp_path / "garbage.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n"
    )
    np.save(tmp_path / "flat.npy", np.zeros((4, 2)))
    np.save(tmp_path / "nan.npy", np.array([[0, 0, np.nan]]))
    (tmp_path / "cloud.xyz").write_text("0 0 0\n")
    write_obj(tmp_path / "cube.obj", CUBE_V, CUBE_F)
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(content))
    with pytest.raises(LfdPsoError) as info:
        load_scene(path)
    msg = str(info.value)
    assert message in msg and str(path) in msg and "\n" not in msg


def test_bad_json_names_line(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text('{"obstacles": [\n  {"type": "sphere",}\n]}')
    with pytest.raises(LfdPsoError, match=r"not valid JSON.*line 2"):
        load_scene(path)


def test_cli_scene_bad_file_one_line(tmp_path, capsys):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({"obstacles": [{"type": "mesh", "path": "nope.obj"}]}))
    code = main(
        [
            "plan",
            "--query",
            *map(str, PAPER_QUERY),
            "--space",
            "joint",
            "--scene",
            str(path),
            "--out",
            str(tmp_path / "p.npz"),
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "nope.obj" in err


# ---------------------------------------------------------------- planning
def test_cartesian_refuses_meshes_clearly(arm, mpg, files):
    d, _ = files
    with pytest.raises(LfdPsoError, match=r"spheres only.*got Mesh.*space='joint'"):
        LfdPsoPlanner(arm, mpg, [Mesh(d / "cube.obj", 0.01)], space="cartesian")


def test_joint_plan_around_mesh_and_cloud_reloads(arm, mpg, files, tmp_path):
    d, _ = files
    _, q_lfd = mpg.predict(PAPER_QUERY)
    mid = arm.fk(q_lfd[len(q_lfd) // 2])
    # a 2 cm cube mesh on the end effector's LfD path and a cloud beside it
    rng = np.random.default_rng(4)
    cloud = mid + [0.0, 0.0, -0.03] + rng.normal(0, 0.004, (1000, 3))
    np.save(tmp_path / "cloud.npy", cloud)
    obstacles = [Mesh(d / "cube.obj", 0.01, center=mid), PointCloud.from_file(tmp_path / "cloud.npy", 0.003)]
    planner = LfdPsoPlanner(arm, mpg, obstacles, space="joint", particles=50, iterations=60)
    assert planner.scene.check_path(q_lfd)["collision_free"] is False  # the LfD runs through them
    plan = planner.plan(PAPER_QUERY, seed=0)
    assert plan.collision_free and plan.report.arm.colliding_substeps == 0
    # the saved plan records the scene: it reloads, and checks the same
    path = plan.save(tmp_path / "plan.npz")
    back = load_scene(Plan.load(path).report.obstacles)
    assert [type(o) for o in back] == [Mesh, PointCloud]
    again = CollisionScene(arm, back, r_safe=planner.r_safe).check_path(arm.angles(plan.q))
    assert again["collision_free"]


def test_viewer_draws_mesh_and_cloud(arm, mpg, files, tmp_path):
    pytest.importorskip("meshcat")
    from lfdpso_pin import viz

    d, cloud = files
    _, q = mpg.predict(PAPER_QUERY)
    obstacles = [Mesh(d / "cube.obj", 0.01, center=(0.3, 0, 0)), PointCloud(cloud, 0.005, center=(0.3, 0.1, 0))]
    from lfdpso_pin.collision import obstacle_to_dict

    plan = Plan(
        t=np.linspace(0, 0.5, len(q)),
        q=q,
        ee=arm.fk_batch(q),
        q_lfd=q,
        ee_lfd=arm.fk_batch(q),
        fitness=np.ones(2),
        obstacles=np.zeros((0, 4)),
        query=PAPER_QUERY,
        collision_free=True,
        report={"obstacles": [obstacle_to_dict(o) for o in obstacles]},
        robot=arm,
    )
    html = viz.plan_to_html(plan, arm, tmp_path / "p.html").read_text(encoding="utf-8")
    from test_viz import decode_commands

    paths = [c.get("path", "") for c in decode_commands(html)]
    assert any(p.endswith("obstacles/mesh_0") for p in paths)
    assert any(p.endswith("obstacles/cloud_1") for p in paths)


def test_cli_plan_with_scene_and_obstacle(tmp_path, capsys, files):
    d, _ = files
    scene = tmp_path / "scene.json"
    scene.write_text(
        json.dumps(
            {
                "obstacles": [
                    {"type": "mesh", "path": str(d / "cube.obj"), "scale": 0.01, "center": [0.15, -0.01, -0.05]}
                ]
            }
        )
    )
    args = [
        "plan",
        "--query",
        *map(str, PAPER_QUERY),
        "--scene",
        str(scene),
        "--obstacle",
        "0.10",
        "-0.02",
        "-0.14",
        "0.02",
        "--particles",
        "10",
        "--iterations",
        "5",
        "--no-progress",
        "--out",
        str(tmp_path / "p.npz"),
    ]
    assert main(args) == 2  # Cartesian space: spheres only, and the message says what to do
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--space joint" in err and "Mesh" in err
    assert main([*args, "--space", "joint"]) == 0
    plan = Plan.load(tmp_path / "p.npz")
    assert [o["type"] for o in plan.report.obstacles] == ["Sphere", "Mesh"]


@pytest.mark.parametrize("fname", ["cube.obj", "cube.stl"])
def test_link_wholly_inside_a_closed_mesh_is_in_collision(arm, files, fname):
    d, _ = files
    q = arm.q_ref
    c = arm.frame_positions(q)[2]
    big = Mesh(d / fname, 0.5, center=c)  # a 1 m cube around the whole arm: no link touches its surface
    assert big.closed and big.contains(c[None])[0] and not big.contains((c + 2.0)[None])[0]
    geom, placement = big.to_coal()
    assert coal_distance(geom, placement, coal.Sphere(0.01), c) > 0  # what Coal alone says
    scene = CollisionScene(arm, [big], r_safe=0.001)
    assert scene.distances(q)[0] < 0
    assert scene.in_collision(q) and scene.penetration(q)[0] > 0
    assert not scene.check_path(np.stack([q, q]))["collision_free"]
    # an open surface (the cube without its top face) has no inside
    write_obj(d / "open.obj", CUBE_V, [f for f in CUBE_F if f not in [(1, 5, 7), (1, 7, 3)]])
    opened = Mesh(d / "open.obj", 0.5, center=c)
    assert not opened.closed
    assert CollisionScene(arm, [opened]).distances(q)[0] > 0


@pytest.mark.parametrize("scale", [0.05, 0.3])  # a 10 cm cube the links cross, a 60 cm cube they sit inside
def test_mesh_penetration_gradient_matches_finite_differences(files, scale):
    """The polish's gradient for a surface mesh, crossing and wholly inside (the sign flip)."""
    from lfdpso_pin import load_robot

    d, _ = files
    robot = load_robot("panda")
    ee = robot.fk(robot.q_ref)
    scene = CollisionScene(
        robot, [Mesh(d / "cube.obj", scale, center=ee + [0.0, 0.0, -0.08 if scale < 0.1 else 0.0])], r_safe=0.02
    )
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(15):
        q = robot.q_ref + rng.normal(0, 0.1, robot.nv)
        pen, g = scene.penetration_gradient(q)
        if pen[0] <= 0:
            continue
        h = 1e-4
        plus = np.array([scene.penetration_gradient(q + h * e)[0][0] for e in np.eye(robot.nv)])
        minus = np.array([scene.penetration_gradient(q - h * e)[0][0] for e in np.eye(robot.nv)])
        fwd, bwd = (plus - pen[0]) / h, (pen[0] - minus) / h
        if np.abs(fwd - bwd).max() > 0.05:
            continue  # a switch of the closest link or triangle within h: no derivative to compare
        fd = (plus - minus) / (2 * h)
        # Central differences: truncation O(h^2 |d'''|) ~ 1e-8, and the noise of Coal's GJK distance
        # (relative tolerance ~1e-6 of ~0.1 m shapes, 1e-7 m) over 2h: ~1e-3 rad^-1 m.
        np.testing.assert_allclose(g[0], fd, atol=2e-3)
        checked += 1
    assert checked >= 5
