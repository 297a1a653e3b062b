"""The :class:`PlanViewer` class: a MeshCat scene of a plan, served on 127.0.0.1 (the scene's layout is in
:mod:`lfdpso_pin.viz.viewer`), and the checks and camera helpers it uses.

Private module: the public face is :mod:`lfdpso_pin.viz`.
"""

from __future__ import annotations

import atexit
import contextlib
import time
import webbrowser
from pathlib import Path

import numpy as np

from .._base.io import write_text
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from .page import _compact_page, _overlay_html
from .plot import avoidance_view
from .scene import (
    _Y_TO_Z,
    ADAPTED_COLOR,
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    FRAME_AXES,
    GHOST_RGBA,
    GOAL_COLOR,
    LFD_COLOR,
    SCENE_ROOT,
    _draw_scene_files,
    _geometry_corners,
    _ghost_model,
    _ghost_visualizer_class,
    _goal_pose,
    _goal_target,
    _NodeNames,
    _obstacle_corners,
    _other_obstacles,
    _Palette,
    _read_scene_files,
    _record,
    _robot_visualizer_class,
    _rotation_y_to,
    _set_obstacle_object,
    _sphere_names,
    _sphere_points,
    _translation,
)
from .server import _Server

#: Direction from the scene centre to the camera (MeshCat world, z up) whose heading is taken when
#: the direction chosen from the geometry is vertical: front right, above.
_DEFAULT_VIEW = (0.6, -1.0, 0.8)
#: Elevation bounds of the automatic camera, degrees: a little above the horizon for depth, never
#: near the vertical (MeshCat keeps z up on screen, and a top view would hide the heights).
_ELEVATION = (15.0, 60.0)


def default_root_transform(robot) -> np.ndarray:
    """The transform from the plan's frame to MeshCat's z-up world.

    The paper arm's URDF is y-up (its base yaw axis is y), so it is turned +90 deg about x (y -> z);
    every other robot is already z-up (identity).
    """
    T = np.eye(4)
    if getattr(robot, "name", None) == "paper-arm":
        T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    return T


def _camera_direction(v_world) -> np.ndarray:
    """``v_world`` (either sign) turned to point upwards, its elevation clamped to :data:`_ELEVATION`."""
    v = np.asarray(v_world, dtype=float)
    v = v / np.linalg.norm(v)
    if v[2] < 0:
        v = -v
    h = np.array([v[0], v[1], 0.0])
    if np.linalg.norm(h) < 1e-9:  # straight down: any horizontal heading
        h = np.array(_DEFAULT_VIEW[:2] + (0.0,))
    h /= np.linalg.norm(h)
    lo, hi = np.radians(_ELEVATION)
    elev = float(np.clip(np.arcsin(np.clip(v[2], -1.0, 1.0)), lo, hi))
    return np.cos(elev) * h + np.sin(elev) * np.array([0.0, 0.0, 1.0])


def _check_transform(T, name: str) -> np.ndarray:
    T = as_array(T, name, (4, 4))
    R = T[:3, :3]
    if (
        not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0])
        or not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        or np.linalg.det(R) < 0
    ):
        raise LfdPsoError(f"{name} must be a rigid transform (rotation + translation), got\n{T}")
    return T


class PlanViewer:
    """A MeshCat scene of a plan, served on 127.0.0.1.

    Parameters
    ----------
    plan : Plan
        The plan (``t``, ``q``, ``ee``, ``q_lfd``, ``ee_lfd``, ``obstacles`` are used).
    robot : Robot, optional
        The robot of the plan; ``plan.robot`` by default.
    root_transform : array_like, (4, 4), optional
        Rigid transform from the plan's frame to MeshCat's z-up world, applied to the whole scene;
        :func:`default_root_transform` by default (paper arm: +90 deg about x).
    center : bool, default True
        Shift the scene so the centre of its bounding box is at the world origin, the point MeshCat
        0.3.2's camera looks at and orbits about. ``False`` keeps plan coordinates in the viewer.
    view_direction : array_like, (3,), optional
        Direction from the scene centre to the camera, in MeshCat's world (z up); it must not be
        vertical. By default it is chosen from the geometry so that the avoidance is visible:
        :func:`~lfdpso_pin.plot.avoidance_view` (normal to the main deviation of the adapted path from the LfD
        path), seen from above at an elevation of 15-60 degrees.
    aspect : float, default 4/3
        Width / height of the view the camera distance is fitted for.
    fov : float, default 35
        Vertical field of view of the camera, degrees (MeshCat's default 75 distorts a close scene).
    speed : float, default 0.25
        Playback speed of the animation relative to the plan's time (the paper's 0.5 s motion
        then lasts 2 s).
    loop : bool, default False
        Repeat the animation; otherwise it plays once and returns to :attr:`still_frame`.
    obstacle_tracks : array_like, (N, O, 3), optional
        Centres of the plan's spheres at every sample time: the spheres move in the animation
        (an episode of :mod:`lfdpso_pin.sim`, :func:`episode_to_html`).
    labels : dict, optional
        Legend texts instead of the plan's: keys ``"lfd"``, ``"adapted"``, ``"obstacles"``, ``"ghost"``.
    ghost : {"auto", "visual", "collision"} or bool, default "auto"
        The translucent LfD ghost robot, drawn with the visual or the collision geometry. "auto"
        (or True) takes the visual geometry unless it is made of mesh files, which the browser would
        then parse and draw twice (the page stores each file once either way), and then the collision
        geometry. False: no ghost.
    collisions : bool, default False
        Also load the robot's collision geometry (hidden; a checkbox in MeshCat's controls shows
        it). Always on for a robot without visual geometry.
    marker_radius : float, optional
        Radius of the trail spheres, metres; 0.7 % of the scene's diagonal by default.
    grid : bool, default False
        Show MeshCat's grid (0.5 m cells) at the height of the robot base. Off by default: seen
        from the low cameras that show an avoidance best, its 20 m of lines crowd the view.
    title : str, optional
        The title of static pages; by default the robot's name and the plan's goal. ``""``: no
        title and no legend box.
    start : bool, default True
        Start the server and build the scene now; otherwise call :meth:`start`.

    Notes
    -----
    The server runs until :meth:`close` (also called at interpreter exit and by ``with``).
    """

    def __init__(
        self,
        plan,
        robot=None,
        *,
        root_transform=None,
        center: bool = True,
        view_direction=None,
        aspect: float = 4 / 3,
        fov: float = 35.0,
        speed: float = 0.25,
        loop: bool = False,
        ghost: bool | str = "auto",
        collisions: bool = False,
        marker_radius: float | None = None,
        grid: bool = False,
        title: str | None = None,
        start: bool = True,
        obstacle_tracks=None,
        labels: dict | None = None,
    ):
        robot = robot if robot is not None else getattr(plan, "robot", None)
        if robot is None:
            raise LfdPsoError("no robot: pass robot=... or attach one to the plan")
        self.plan = plan
        self.robot = robot
        self._arrays = _check_plan(plan, robot)
        self.root_transform = _check_transform(
            default_root_transform(robot) if root_transform is None else root_transform, "root_transform"
        )
        self.center = bool(center)
        if view_direction is None:
            # From the geometry: normal to the direction in which the two paths would overlap.
            R = self.root_transform[:3, :3]
            vd = _camera_direction(R @ avoidance_view(self._arrays["ee_lfd"], self._arrays["ee"]))
        else:
            vd = as_array(view_direction, "view_direction", (3,))
        if np.linalg.norm(vd) < 1e-9:
            raise LfdPsoError("view_direction must be a nonzero vector")
        if np.linalg.norm(np.cross(vd, [0.0, 0.0, 1.0])) < 1e-6 * np.linalg.norm(vd):
            raise LfdPsoError("view_direction must not be vertical (MeshCat keeps z up on screen)")
        self.view_direction = vd / np.linalg.norm(vd)
        self.aspect = check_positive(aspect, "aspect")
        self.fov = check_positive(fov, "fov")
        if self.fov >= 170:
            raise LfdPsoError(f"fov must be below 170 degrees, got {fov}")
        self.speed = check_positive(speed, "speed")
        self.loop = bool(loop)
        if ghost not in (True, False, None, "auto", "visual", "collision"):
            raise LfdPsoError(f"ghost must be 'auto', 'visual', 'collision', True or False, got {ghost!r}")
        self.ghost = _ghost_model(robot, ghost)
        self.collisions = bool(collisions) or robot.visual_model is None
        if robot.visual_model is None and robot.collision_model is None:
            raise LfdPsoError(f"robot {robot.name!r} has neither visual nor collision geometry to show")
        self.marker_radius = None if marker_radius is None else check_positive(marker_radius, "marker_radius")
        self.grid = grid
        if title is not None and not isinstance(title, str):
            raise LfdPsoError(f"title must be a string, got {type(title).__name__}")
        self.title = title
        n, n_obs = len(self._arrays["t"]), len(self._arrays["obstacles"])
        self.obstacle_tracks = (
            None if obstacle_tracks is None else as_array(obstacle_tracks, "obstacle_tracks", (n, n_obs, 3))
        )
        unknown = sorted(set(labels or {}) - {"lfd", "adapted", "obstacles", "ghost"})
        if unknown:
            raise LfdPsoError(f"unknown legend labels {unknown}; known: lfd, adapted, obstacles, ghost")
        self.labels = dict(labels or {})
        self._server: _Server | None = None
        self._url: str | None = None
        self._pid: int | None = None
        self.viz = None
        self.ghost_viz = None
        self.animation = None
        self.scene_transform = None
        self.camera_position = None
        self._world_points = None
        self._files_cache = None
        self._palette = None
        self._goal_is_pose = _goal_target(plan).get("type") == "pose"
        if start:
            self.start()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> PlanViewer:
        """Start the server and send the scene and its animation; a no-op if already running."""
        if self._server is not None:
            return self
        self._server = _Server()
        self._url, self._pid = self._server.web_url, self._server.pid
        atexit.register(self.close)
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Stop the server by terminating its process. Safe to call more than once."""
        server, self._server = self._server, None
        if server is not None:
            server.stop()
        atexit.unregister(self.close)

    def __enter__(self) -> PlanViewer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()

    @property
    def running(self) -> bool:
        return self._server is not None and self._server.proc.poll() is None

    def _require(self) -> _Server:
        if self._server is None:
            raise LfdPsoError("the viewer is not running: call start() first")
        return self._server

    @property
    def vis(self):
        """The ``meshcat.Visualizer`` (root path ``/meshcat``)."""
        return self._require().vis

    @property
    def url(self) -> str:
        """The viewer's web address (always on 127.0.0.1); still readable after :meth:`close`."""
        if self._url is None:
            raise LfdPsoError("the viewer was never started: call start() first")
        return self._url

    @property
    def still_frame(self) -> int:
        """The waypoint shown before and after the animation: where the adapted end effector is farthest from the
        LfD's (robot and ghost apart; they coincide at the start). 0 when the plan is the LfD."""
        a = self._arrays
        return int(np.argmax(np.linalg.norm(a["ee"] - a["ee_lfd"], axis=1)))

    def _moment(self) -> dict:
        """What the page's moment line needs: the plan's time span, the playback speed, the still frame's text."""
        t, n = self._arrays["t"], self.still_frame
        still = (
            f"shown: t = {t[n] - t[0]:.2f} s of {t[-1] - t[0]:.2f} s (waypoint {n + 1} of {len(t)}, "
            "where the adapted path is farthest from the LfD's)"
        )
        return {"t0": 0.0, "t1": float(t[-1] - t[0]), "speed": self.speed, "still": still}

    @property
    def server_pid(self) -> int:
        """Process id of the meshcat-server subprocess (the last one, after :meth:`close`)."""
        if self._pid is None:
            raise LfdPsoError("the viewer was never started: call start() first")
        return self._pid

    # ------------------------------------------------------------------ output
    def static_html(self) -> str:
        """A self-contained HTML page of the scene, animation included (works offline).

        A box in its lower left corner holds the title, the legend of the colours and the plan's
        end-effector (and whole-arm) verdict; ``title=""`` leaves it out.
        """
        html = _compact_page(self.vis.static_html())
        if self.title == "":
            return html
        overlay = _overlay_html(
            self.plan,
            self.robot,
            self.title,
            self.ghost is not None,
            self.loop,
            self.labels,
            drawn=self._palette.drawn if self._palette is not None else None,
            goal_kind="pose" if self._goal_is_pose else "position",
            moment=self._moment(),
        )
        k = html.rfind("</body>")
        return html + overlay if k < 0 else html[:k] + overlay + html[k:]

    def save_html(self, path) -> Path:
        """Write :meth:`static_html` to ``path`` (parent folders are created)."""
        path = Path(path)
        html = self.static_html()
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_text(path, html)

    def notebook_html(self, height: int = 500):
        """An ``IPython.display.HTML`` iframe holding :meth:`static_html`: inline in Jupyter, offline."""
        from IPython.display import HTML

        height = check_positive(height, "height", integer=True)
        srcdoc = self.static_html().replace("&", "&amp;").replace('"', "&quot;")
        return HTML(
            f'<div style="height: {height}px; width: 100%; overflow: hidden; resize: both">'
            f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none"></iframe></div>'
        )

    def jupyter_cell(self, height: int = 500):
        """An iframe on the live server (``meshcat.Visualizer.jupyter_cell``); needs the server running."""
        return self.vis.jupyter_cell(height=check_positive(height, "height", integer=True))

    def open(self) -> PlanViewer:
        """Open the live viewer in the default web browser."""
        webbrowser.open(self.url, new=2)
        return self

    def replay(self) -> None:
        """Play the animation again in connected browsers."""
        self.vis.set_animation(self.animation, play=True, repetitions=self._repetitions)

    def block(self, poll: float = 0.5) -> None:
        """Keep the server alive until Ctrl-C (or until the server exits), then close it.

        The library prints nothing: tell your user "Ctrl-C to stop" (the CLI's ``--viewer`` does).
        """
        try:
            while self.running:
                time.sleep(poll)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    # ------------------------------------------------------------------ scene
    @property
    def _repetitions(self):
        return float("inf") if self.loop else 1

    def _build(self) -> None:
        vis = self._server.vis
        r_marker = self._setup_world(vis)
        self._load_robots(vis)
        root = vis[SCENE_ROOT]
        self._draw_obstacles(root)
        self._draw_trails(root, r_marker)
        self._draw_goal_and_tool(root, r_marker)
        self._set_camera(vis)
        self._animate(vis)

    def _setup_world(self, vis) -> float:
        """Centre the scene, set background, axes and grid; return the trail marker radius."""
        box_lo, box_hi, shift = self._frame_scene()
        T = np.eye(4)
        T[:3, 3] = shift
        self.scene_transform = T @ self.root_transform
        vis[SCENE_ROOT].set_transform(self.scene_transform)
        diag = float(np.linalg.norm(box_hi - box_lo))
        vis["/Background"].set_property("top_color", list(BACKGROUND_TOP))
        vis["/Background"].set_property("bottom_color", list(BACKGROUND_BOTTOM))
        # The 0.5 m axes would cross a small scene, in the trails' red and green.
        vis["/Axes"].set_property("visible", False)
        show_grid = bool(self.grid)
        vis["/Grid"].set_property("visible", show_grid)
        if show_grid:
            base = self.scene_transform @ np.array([0.0, 0.0, 0.0, 1.0])
            G = np.eye(4)  # MeshCat's turn of the three.js grid lives on /Grid/<object>: translate only
            G[:3, 3] = base[:3]
            vis["/Grid"].set_transform(G)
        return self.marker_radius or 0.007 * diag

    def _load_robots(self, vis) -> None:
        """The robot at the start of the plan, and its translucent LfD ghost."""
        robot, a = self.robot, self._arrays
        collision = robot.collision_model if self.collisions else None
        # Pinocchio's visualizer always draws a visual model: without one, the collision shapes are it.
        visual = robot.visual_model if robot.visual_model is not None else robot.collision_model
        self.viz = _robot_visualizer_class()(robot.model, collision, visual)
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName=f"{SCENE_ROOT}/robot")
        # The page shows this frame before and after the animation: at frame 0 robot and ghost coincide.
        n = self.still_frame
        self.viz.display(a["q"][n])
        if self.ghost is not None:
            self.ghost_viz = _ghost_visualizer_class()(robot.model, None, self.ghost)
            self.ghost_viz.initViewer(viewer=vis)
            self.ghost_viz.loadViewerModel(rootNodeName=f"{SCENE_ROOT}/ghost", visual_color=list(GHOST_RGBA))
            self.ghost_viz.display(a["q_lfd"][n])

    def _draw_obstacles(self, root) -> None:
        """Spheres (``plan.spheres``), then boxes, capsules, cylinders and cones, meshes and point
        clouds (the plan's report), in :data:`OBSTACLE_COLOR`; a named obstacle's node is its name."""
        import meshcat.geometry as mg

        nodes = _NodeNames()
        self._palette = palette = _Palette()
        names = _sphere_names(self.plan, len(self._arrays["obstacles"]))
        self._sphere_nodes = []  # their node names, for the animation of moving spheres
        for k, (x, y, z, r) in enumerate(self._arrays["obstacles"]):
            name = nodes.get(names[k], f"obstacle_{k}")
            self._sphere_nodes.append(f"obstacles/{name}")
            node = root[self._sphere_nodes[-1]]
            _set_obstacle_object(node, mg.Sphere(float(r)), palette.next(name))
            node.set_transform(_translation([x, y, z]))
        for k, o in enumerate(_other_obstacles(self.plan)):
            name = nodes.get(o.get("name"), f"other_{k}")
            color = palette.next(name)
            node = root[f"obstacles/{name}"]
            if o["type"] == "Box":
                T = _translation(o["center"])
                if o.get("rotation") is not None:
                    T[:3, :3] = np.asarray(o["rotation"], dtype=float)
                _set_obstacle_object(node, mg.Box(list(2 * np.asarray(o["half_extents"], dtype=float))), color)
                node.set_transform(T)
            elif o["type"] in ("Cylinder", "Cone"):
                # three.js cylinders run along their y axis: turn y onto the obstacle's z (its axis);
                # a cone's tip (three.js radiusTop) is then at +z, as Coal's and MoveIt's.
                T = _translation(o["center"])
                R = np.eye(3) if o.get("rotation") is None else np.asarray(o["rotation"], dtype=float)
                T[:3, :3] = R @ _Y_TO_Z
                r, L = float(o["radius"]), float(o["length"])
                shape = mg.Cylinder(L, r) if o["type"] == "Cylinder" else mg.Cylinder(L, radiusTop=0.0, radiusBottom=r)
                _set_obstacle_object(node, shape, color)
                node.set_transform(T)
            else:  # Capsule: a cylinder (three.js: along y) and two end spheres
                a_, b_ = np.asarray(o["a"], dtype=float), np.asarray(o["b"], dtype=float)
                axis = b_ - a_
                T = _translation((a_ + b_) / 2)
                T[:3, :3] = _rotation_y_to(axis)
                _set_obstacle_object(node["body"], mg.Cylinder(float(np.linalg.norm(axis)), float(o["radius"])), color)
                node["body"].set_transform(T)
                for end, p_ in (("a", a_), ("b", b_)):
                    _set_obstacle_object(node[end], mg.Sphere(float(o["radius"])), color)
                    node[end].set_transform(_translation(p_))

        _draw_scene_files(root["obstacles"], self._file_obstacles(), nodes, palette)  # meshes, point clouds

    def _draw_goal_and_tool(self, root, r_marker: float) -> None:
        """The goal: a dark sphere at its position, with its frame's axes for a pose goal; the tool frame's
        axes on the end effector (animated with the robot)."""
        import meshcat.geometry as mg

        length = FRAME_AXES * r_marker
        goal = _goal_pose(self.plan)
        root["goal/point"].set_object(mg.Sphere(1.6 * r_marker), mg.MeshLambertMaterial(color=GOAL_COLOR))
        root["goal/point"].set_transform(_translation(goal[:3, 3]))
        if self._goal_is_pose:
            root["goal/frame"].set_object(mg.triad(length))
            root["goal/frame"].set_transform(goal)
        root["tool"].set_object(mg.triad(length))
        root["tool"].set_transform(self._tool_pose(self._arrays["q"][self.still_frame]))

    def _tool_pose(self, q) -> np.ndarray:
        return np.asarray(self.robot.fk_pose(q).homogeneous)

    def _file_obstacles(self) -> list:
        """The plan's meshes and point clouds, read once (for the camera and the drawing)."""
        if self._files_cache is None:
            self._files_cache = _read_scene_files(self.plan)
        return self._files_cache

    def _draw_trails(self, root, r_marker: float) -> None:
        """Both end-effector paths: a line and a small sphere per waypoint (WebGL lines are 1 px)."""
        import meshcat.geometry as mg

        a = self._arrays
        for name, pts, color in (("lfd", a["ee_lfd"], LFD_COLOR), ("adapted", a["ee"], ADAPTED_COLOR)):
            trail = root[f"trails/{name}"]
            trail["line"].set_object(
                mg.Line(mg.PointsGeometry(pts.T.astype(np.float32)), mg.LineBasicMaterial(color=color))
            )
            material = mg.MeshLambertMaterial(color=color)
            sphere = mg.Sphere(r_marker)
            for n, p in enumerate(pts):
                node = trail[f"points/p{n:03d}"]
                node.set_object(sphere, material)
                node.set_transform(_translation(p))

    def _animate(self, vis) -> None:
        """Record both motions into one clip, played at ``speed`` (and looped if ``loop``)."""
        import meshcat.animation as ma

        # Frame numbers are animation time x fps, so the clip plays at `speed` x real time.
        fps = 30.0
        a = self._arrays
        t = a["t"]
        anim = ma.Animation(default_framerate=fps)
        for n in range(len(t)):
            frame = float((t[n] - t[0]) / self.speed * fps)
            _record(self.viz, anim, frame, a["q"][n])
            with anim.at_frame(vis, frame) as f:
                f[SCENE_ROOT]["tool"].set_transform(self._tool_pose(a["q"][n]))
            if self.ghost_viz is not None:
                _record(self.ghost_viz, anim, frame, a["q_lfd"][n])
            if self.obstacle_tracks is not None:
                with anim.at_frame(vis, frame) as f:
                    for k, c in enumerate(self.obstacle_tracks[n]):
                        f[SCENE_ROOT][self._sphere_nodes[k]].set_transform(_translation(c))
        self.animation = anim
        vis.set_animation(anim, play=True, repetitions=self._repetitions)

    def _frame_scene(self):
        """Bounding box of the scene in MeshCat's world, and the shift that centres it."""
        a = self._arrays
        robot = self.robot
        pts = [a["ee"], a["ee_lfd"], np.zeros((1, 3))]  # the trails and the robot base
        for o in a["obstacles"]:
            pts.append(_sphere_points(o[:3], o[3]))
        if self.obstacle_tracks is not None:  # the moving spheres' whole tracks
            for k, o in enumerate(a["obstacles"]):
                pts.append(self.obstacle_tracks[[0, -1], k] + o[3])
                pts.append(self.obstacle_tracks[[0, -1], k] - o[3])
        # Every other obstacle by the corners of its box: solids, meshes and clouds alike.
        pts += [_obstacle_corners(o) for o in _other_obstacles(self.plan)]
        pts += [_obstacle_corners(ob) for _, ob in self._file_obstacles()]
        # The robot's geometry at both ends of both motions, as the corners of its boxes.
        n = self.still_frame
        Q = np.stack(
            [a["q"][0], a["q"][-1], a["q_lfd"][len(a["q_lfd"]) // 2], a["q_lfd"][-1], a["q"][n], a["q_lfd"][n]]
        )
        gmodel = robot.visual_model if robot.visual_model is not None else robot.collision_model
        if gmodel is not None:
            pts.append(_geometry_corners(robot.model, gmodel, Q))
        P = np.concatenate(pts)
        R, p = self.root_transform[:3, :3], self.root_transform[:3, 3]
        W = P @ R.T + p
        lo, hi = W.min(axis=0), W.max(axis=0)
        # A degenerate box (a still robot at the origin) still needs a size for the camera.
        pad = np.maximum(0.05 * np.max(hi - lo), 0.02)
        lo, hi = lo - pad, hi + pad
        shift = -(lo + hi) / 2 if self.center else np.zeros(3)
        self._world_points = W + shift
        return lo + shift, hi + shift, shift

    def _set_camera(self, vis) -> None:
        """Put the camera on ``view_direction`` at the distance where the scene fills the view.

        MeshCat 0.3.2's orbit controls make the camera look at the world origin, whatever the
        transform of ``/Cameras/default``: the camera is placed on a ray from the origin.
        """
        back = self.view_direction
        right = np.cross([0.0, 0.0, 1.0], back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        # Fit the scene's points (not the padded box) with a 15 % margin.
        rel = self._world_points
        tan_v = np.tan(np.radians(self.fov) / 2) / 1.15
        tan_h = tan_v * self.aspect
        depth = rel @ back
        dist = float(np.max(depth + np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v)))
        dist = max(dist, 0.05)
        eye = dist * back
        self.camera_position = eye
        vis["/Cameras/default"].set_transform(np.eye(4))
        # The camera sits in a y-up child of /Cameras/default (three.js convention): world (x, y, z)
        # is (x, z, -y) there.
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("fov", self.fov)
        camera.set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])


def _check_plan(plan, robot) -> dict:
    """The plan's arrays, checked against each other and the robot before any server starts."""
    missing = [k for k in ("t", "q", "ee", "q_lfd", "ee_lfd", "obstacles") if not hasattr(plan, k)]
    if missing:
        raise LfdPsoError(f"plan has no {', '.join(missing)}")
    nq = robot.nq
    q = as_array(plan.q, "plan.q", (None, nq))
    n = len(q)
    if n < 2:
        raise LfdPsoError(f"plan.q must hold at least 2 waypoints, got {n}")
    t = as_array(plan.t, "plan.t", (n,))
    if np.any(np.diff(t) <= 0):
        raise LfdPsoError("plan.t must be strictly increasing")
    out = {
        "t": t,
        "q": q,
        "ee": as_array(plan.ee, "plan.ee", (n, 3)),
        "q_lfd": as_array(plan.q_lfd, "plan.q_lfd", (n, nq)),
        "ee_lfd": as_array(plan.ee_lfd, "plan.ee_lfd", (n, 3)),
    }
    obs = np.asarray(plan.spheres, dtype=float)
    obs = as_array(obs.reshape(0, 4) if obs.size == 0 else obs, "plan.spheres", (None, 4))
    if np.any(obs[:, 3] <= 0):
        raise LfdPsoError(f"obstacle radii must be > 0, got {obs[:, 3]}")
    out["obstacles"] = obs
    return out
