"""What the viewer draws, and how: colours, the ghost robot's materials, obstacles and their boxes.

Private to :mod:`lfdpso_pin.viz`, which re-exports the colours.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import LfdPsoError
from .server import _import_meshcat

#: Obstacle spheres: magenta, a hue (298 deg) far from the paper arm's blue (220) and orange (35)
#: links and from both trails, so a screenshot can be classified by hue.
OBSTACLE_COLOR = 0xD81BE0
#: Obstacles take these colours in turn (the first is :data:`OBSTACLE_COLOR`), so that the legend's
#: names tell them apart: magenta, violet, pink, teal, olive yellow, hues away from the arm's and the trails'.
OBSTACLE_COLORS = (OBSTACLE_COLOR, 0x7B3FE4, 0xE0409A, 0x00A8A8, 0xB8A800)
#: The goal marker (a dark sphere; with the goal frame's axes for a pose goal) and the axes' length
#: of the goal and tool frames, in trail-marker radii.
GOAL_COLOR = 0x202020
FRAME_AXES = 8.0
OBSTACLE_OPACITY = 0.4
#: The LfD end-effector trail (before adaptation): red.
LFD_COLOR = 0xE01010
#: The adapted end-effector trail: green.
ADAPTED_COLOR = 0x10B020
#: Opacity of the obstacles' "x-ray" copy, drawn without depth test: what the robot hides of an
#: obstacle still shows faintly through it (on the Panda, the arm stands in front of the obstacles).
OBSTACLE_XRAY_OPACITY = 0.15
#: The ghost robot that replays the LfD motion: translucent neutral grey (no hue of its own). It
#: writes no depth, so the obstacles and trails behind it are never culled by it.
GHOST_RGBA = (0.55, 0.55, 0.6, 0.15)
#: A light grey gradient replaces MeshCat's sky-blue default, which would drown blue-ish colours.
BACKGROUND_TOP = (0.96, 0.96, 0.96)
BACKGROUND_BOTTOM = (0.80, 0.80, 0.82)
#: Every object of the scene lives under this node of ``/meshcat``.
SCENE_ROOT = "lfdpso"


def _robot_visualizer_class():
    from pinocchio.visualize import MeshcatVisualizer

    from . import collada

    class _RobotVisualizer(MeshcatVisualizer):
        """Pinocchio's MeshcatVisualizer, sending Collada meshes with their numbers compacted
        (:mod:`lfdpso_pin.viz.collada`): a robot's page two thirds the size, no visible change."""

        def loadMeshFromFile(self, geometry_object):
            return collada.compact_mesh_object(super().loadMeshFromFile(geometry_object))

    return _RobotVisualizer


def _ghost_visualizer_class():
    import meshcat.geometry as mg

    from . import collada

    class _GhostVisualizer(_robot_visualizer_class()):
        """A robot visualizer whose meshes take the material it is given.

        Pinocchio sends Collada files as whole objects with their own materials, which MeshCat
        0.3.2 keeps; loading them as plain geometry instead lets the translucent colour apply.
        """

        def loadMeshFromFile(self, geometry_object):
            path = geometry_object.meshPath
            if path and Path(path).suffix.lower() == ".dae":
                return collada.compact_mesh_object(mg.DaeMeshGeometry.from_file(path))
            return super().loadMeshFromFile(geometry_object)

        def loadViewerModel(self, *args, **kwargs):
            # The ghost writes no depth: it never hides what lies behind it (obstacles, trails).
            live = self.viewer
            self.viewer = _MaterialOverride(live, depthWrite=False)
            try:
                return super().loadViewerModel(*args, **kwargs)
            finally:
                self.viewer = live

    return _GhostVisualizer


class _MaterialOverride:
    """A MeshCat node (or visualizer) whose ``set_object`` adds three.js material properties.

    Pinocchio's visualizer builds its materials itself; loading the ghost through this wrapper
    gives them ``depthWrite=False`` without copying Pinocchio's loader.
    """

    def __init__(self, node, **properties):
        self._node, self._properties = node, properties

    def __getitem__(self, path):
        return _MaterialOverride(self._node[path], **self._properties)

    def __getattr__(self, name):
        return getattr(self._node, name)

    def set_object(self, obj, material=None):
        if material is not None:
            material.properties.update(self._properties)
        return self._node.set_object(obj, material)


def _set_obstacle_object(node, geometry, color: int = OBSTACLE_COLOR) -> None:
    """An obstacle shape: translucent ``color``, plus a fainter copy drawn over everything ("x-ray")."""
    import meshcat.geometry as mg

    node.set_object(
        geometry,
        mg.MeshLambertMaterial(color=color, opacity=OBSTACLE_OPACITY, transparent=True, depthWrite=False),
    )
    node["xray"].set_object(
        geometry,
        mg.MeshBasicMaterial(
            color=color, opacity=OBSTACLE_XRAY_OPACITY, transparent=True, depthWrite=False, depthTest=False
        ),
    )


class _Palette:
    """The obstacles' colours in turn (:data:`OBSTACLE_COLORS`), and what was drawn in each: the legend's rows."""

    def __init__(self):
        self.drawn: list[tuple[str, int]] = []

    def next(self, name: str) -> int:
        color = OBSTACLE_COLORS[len(self.drawn) % len(OBSTACLE_COLORS)]
        self.drawn.append((name, color))
        return color


def _sphere_points(center, radius, n=26) -> np.ndarray:
    d = np.array(
        [[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)], dtype=float
    )
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return center + radius * d[:n]


def _geometry_corners(model, gmodel, Q) -> np.ndarray:
    """Corners (K, 3) of the local bounding boxes of every geometry, placed at each configuration."""
    import pinocchio as pin

    data, gdata = model.createData(), gmodel.createData()
    signs = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    boxes = []
    for go in gmodel.geometryObjects:
        try:
            go.geometry.computeLocalAABB()
            lo, hi = np.asarray(go.geometry.aabb_local.min_), np.asarray(go.geometry.aabb_local.max_)
        except Exception:  # a shape without a box still counts by its origin
            lo = hi = np.zeros(3)
        scale = np.asarray(go.meshScale, dtype=float)
        boxes.append((lo + signs * (hi - lo)) * scale)
    out = []
    for q in Q:
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, gmodel, gdata)
        for k, box in enumerate(boxes):
            M = gdata.oMg[k]
            out.append(box @ M.rotation.T + M.translation)
    return np.concatenate(out) if out else np.zeros((0, 3))


def _has_mesh_files(gmodel) -> bool:
    return any(Path(go.meshPath).suffix.lower() in (".dae", ".stl", ".obj") for go in gmodel.geometryObjects)


def _ghost_model(robot, ghost):
    """The geometry model the ghost is drawn with, or None for no ghost."""
    if ghost in (False, None):
        return None
    visual, collision = robot.visual_model, robot.collision_model
    if ghost == "visual":
        chosen = visual
    elif ghost == "collision":
        chosen = collision
    else:
        chosen = visual if visual is not None and (collision is None or not _has_mesh_files(visual)) else collision
    if chosen is None:
        raise LfdPsoError(f"robot {robot.name!r} has no {ghost} geometry for the ghost")
    return chosen


#: Turns three.js's cylinder axis (y) onto an obstacle's z axis: a quarter turn about x.
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_SOLIDS = ("Box", "Capsule", "Cylinder", "Cone")


def _other_obstacles(plan) -> list:
    """Boxes, capsules, cylinders and cones of a plan, as scene entries (its report)."""
    from ..planning.report import as_report

    return [o for o in as_report(plan.report).obstacles if o.get("type") in _SOLIDS]


def _sphere_names(plan, n: int) -> list:
    """The names of the plan's sphere obstacles (None where unnamed), in ``plan.spheres`` order."""
    from ..world.obstacles import Sphere

    names = [o.name for o in getattr(plan, "obstacles", []) if isinstance(o, Sphere)]
    return names if len(names) == n else [None] * n


def _obstacle_names(plan) -> list[str]:
    """Every named obstacle of the plan (its report's entries, else its typed obstacles)."""
    from ..planning.report import as_report

    entries = as_report(getattr(plan, "report", None)).obstacles
    if entries:
        return [str(e["name"]) for e in entries if isinstance(e, dict) and e.get("name")]
    return [str(o.name) for o in getattr(plan, "obstacles", []) if getattr(o, "name", None)]


class _NodeNames:
    """MeshCat node names of obstacles: the obstacle's name when it has one (unique), else a default."""

    def __init__(self):
        self.taken = set()

    def get(self, name, default: str) -> str:
        out = default
        if name:
            out = str(name).strip("/") or default
            if out in self.taken:
                out = f"{out}_{len(self.taken)}"
        self.taken.add(out)
        return out


def _obstacle_corners(o) -> np.ndarray:
    """Corners (8, 3) of the world box of an obstacle (a typed one or a scene entry)."""
    from ..world.obstacles import PointCloud
    from ..world.scene import load_scene

    if isinstance(o, dict):
        (o,) = load_scene([o])
    if isinstance(o, PointCloud):  # its points' box (no OcTree built for this)
        P = o.world_points()
        lo, hi = P.min(axis=0) - o.resolution, P.max(axis=0) + o.resolution
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    geom, M = o.to_coal()
    geom.computeLocalAABB()
    lo, hi = np.asarray(geom.aabb_local.min_), np.asarray(geom.aabb_local.max_)
    local = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return local @ M.rotation.T + M.translation


def _read_scene_files(plan) -> list:
    """``(k, obstacle)`` of a plan's meshes and point clouds (k: index among them), rebuilt from its report
    (the scene entries, with their files): a file that cannot be read any more is skipped with a warning,
    so the rest of the scene still shows."""
    import warnings

    from ..planning.report import as_report
    from ..world.scene import load_scene

    entries = [o for o in as_report(plan.report).obstacles if o.get("type") in ("Mesh", "PointCloud")]
    out = []
    for k, entry in enumerate(entries):
        try:
            (ob,) = load_scene([entry])
        except LfdPsoError as exc:
            warnings.warn(f"viewer: obstacle not drawn: {exc}", RuntimeWarning, stacklevel=4)
            continue
        out.append((k, ob))
    return out


def _draw_scene_files(node, obstacles, nodes: _NodeNames, palette: _Palette) -> None:
    """Draw meshes (triangle meshes) and point clouds (meshcat points, one voxel wide)."""
    from ..world.obstacles import Mesh

    mg = _import_meshcat().geometry
    for k, ob in obstacles:
        if isinstance(ob, Mesh):
            V, T = ob.triangles()
            name = nodes.get(ob.name, f"mesh_{k}")
            _set_obstacle_object(node[name], mg.TriangularMeshGeometry(V, T), palette.next(name))
        else:
            name = nodes.get(ob.name, f"cloud_{k}")
            color = palette.next(name)
            P = ob.world_points().T.astype(np.float32)
            rgb = np.array([(color >> s_) & 255 for s_ in (16, 8, 0)], dtype=np.float32) / 255
            node[name].set_object(
                mg.PointCloud(P, np.repeat(rgb[:, None], P.shape[1], axis=1), size=float(ob.resolution))
            )


def _goal_target(plan) -> dict:
    """The plan's goal as its report records it (``type``, ``position``, ``quaternion``), else its query point."""
    from ..planning.report import as_report

    goal = getattr(as_report(getattr(plan, "report", None)), "goal", None)
    target = getattr(goal, "target", None)
    if isinstance(target, dict) and "position" in target:
        return target
    return {"type": "position", "position": np.asarray(plan.query, dtype=float).ravel()[:3].tolist()}


def _goal_pose(plan) -> np.ndarray:
    """The goal as a 4x4 transform: its position, and its orientation for a pose goal (identity otherwise)."""
    import pinocchio as pin

    target = _goal_target(plan)
    quat = target.get("quaternion") if target.get("type") == "pose" else None
    xyzquat = list(target["position"]) + (list(quat) if quat is not None else [0.0, 0.0, 0.0, 1.0])
    return np.asarray(pin.XYZQUATToSE3(np.asarray(xyzquat, dtype=float)).homogeneous)


def _rotation_y_to(v) -> np.ndarray:
    """A rotation taking the y axis (meshcat's cylinder axis) to the direction of ``v``."""
    y = np.array([0.0, 1.0, 0.0])
    u = np.asarray(v, dtype=float) / np.linalg.norm(v)
    c, axis = float(y @ u), np.cross(y, u)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / s
    return np.eye(3) + s * K + (1 - c) * K @ K


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _record(viz, anim, frame, q) -> None:
    """Record ``viz.display(q)`` into ``anim`` at ``frame`` instead of sending it."""
    live = viz.viewer
    viz.viewer = anim.at_frame(live, frame)
    try:
        viz.display(q)
    finally:
        viz.viewer = live
