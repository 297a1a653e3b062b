"""MeshCat viewer of a plan: the robot, its LfD ghost, the obstacles and both end-effector trails.

The scene, under ``/meshcat/lfdpso``::

    robot/visuals/...      the robot (Pinocchio's MeshcatVisualizer), animated along ``plan.q``
    ghost/visuals/...      a translucent copy animated along ``plan.q_lfd`` (the motion before adaptation)
    obstacles/obstacle_k   translucent spheres, each in the next of :data:`OBSTACLE_COLORS` (``.../xray``: a faint copy
                           drawn over the robot, so that an arm in front never hides an obstacle);
                           boxes, capsules, cylinders, cones (``other_k``), meshes and point clouds
                           likewise. A named obstacle's node is its name (a MoveIt object id), so
                           that MeshCat's scene tree lists the objects by name.
    trails/lfd             the LfD end-effector path, :data:`LFD_COLOR` (a line and a sphere per waypoint)
    trails/adapted         the adapted end-effector path, :data:`ADAPTED_COLOR`
    goal/point, goal/frame the goal: a :data:`GOAL_COLOR` sphere, and its frame's axes for a pose goal
    tool                   the tool (end-effector) frame's axes, animated with the robot

Static pages (:meth:`PlanViewer.static_html`, :func:`plan_to_html`) also carry a title and a
legend of these colours, with the names of the obstacles and the plan's clearance verdict, in an
HTML box in the upper left corner. The camera frames the whole scene: the robot at both ends of
both motions, the trails, and every obstacle (meshes and point clouds included). A static page holds
MeshCat's commands in one compressed stream that stores each mesh file once, however many nodes draw
it (:mod:`lfdpso_pin.viz.page`); ``window.lfdpso_ready`` turns true in the page once its scene is built.

WebGL draws lines 1 px wide whatever ``linewidth`` says, so every trail waypoint also gets a small
sphere: that is what one sees in a screenshot.

Two MeshCat 0.3.2 facts shape this module:

* ``meshcat-server`` listens on every interface; the server is started by a launcher that binds it to
  127.0.0.1, and stopped by terminating its process (:mod:`lfdpso_pin.viz.server`).
* The orbit controls always look at, and orbit about, the world origin. The whole scene is therefore
  shifted so that the centre of its bounding box is at the origin (``center=True``), and the camera
  is placed on a chosen direction at the distance that makes the box fill the view.

:class:`PlanViewer` lives in :mod:`lfdpso_pin.viz.plan_viewer`; this module holds the functions that export
or serve a plan or an episode with it, and re-exports the viewer's names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._base.validation import check_positive
from ..errors import LfdPsoError
from .plan_viewer import (  # noqa: F401 (re-exported: the viewer and its helpers lived here)
    _DEFAULT_VIEW,
    _ELEVATION,
    PlanViewer,
    _camera_direction,
    _check_plan,
    _check_transform,
    default_root_transform,
)
from .plot import avoidance_view  # noqa: F401
from .scene import (  # noqa: F401 (the scene's colours and root, part of this module's API)
    ADAPTED_COLOR,
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    GHOST_RGBA,
    GOAL_COLOR,
    LFD_COLOR,
    OBSTACLE_COLOR,
    OBSTACLE_COLORS,
    SCENE_ROOT,
)
from .server import LOCALHOST  # noqa: F401

__all__ = [
    "PlanViewer",
    "plan_to_html",
    "episode_to_html",
    "show_plan",
    "default_root_transform",
    "OBSTACLE_COLOR",
    "OBSTACLE_COLORS",
    "GOAL_COLOR",
    "LFD_COLOR",
    "ADAPTED_COLOR",
    "GHOST_RGBA",
    "BACKGROUND_TOP",
    "BACKGROUND_BOTTOM",
    "SCENE_ROOT",
    "LOCALHOST",
]


# ---------------------------------------------------------------------------------------- functions
def plan_to_html(plan, robot, path, *, loop: bool = False, **kwargs) -> Path:
    """Export a plan as a self-contained, animated MeshCat page.

    A meshcat server is started on 127.0.0.1 for the export and always terminated afterwards,
    even on error.

    Parameters
    ----------
    plan : Plan
    robot : Robot or None
        The plan's robot; ``None`` takes ``plan.robot``.
    path : str or Path
        The HTML file to write.
    loop : bool, default False
        Repeat the animation forever; otherwise it plays once.
    **kwargs
        Scene options of :class:`PlanViewer` (``root_transform``, ``view_direction``, ``speed``,
        ``title``, ...).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    if path.is_dir():
        raise LfdPsoError(f"{path} is a directory; give an .html file path")
    with PlanViewer(plan, robot, start=False, loop=loop, **kwargs) as viewer:
        return viewer.save_html(path)


def show_plan(plan, robot=None, open_browser: bool = False, *, loop: bool = False, **kwargs) -> PlanViewer:
    """Serve a plan in a live MeshCat viewer on 127.0.0.1 and return the viewer.

    Parameters
    ----------
    plan : Plan
    robot : Robot, optional
        ``plan.robot`` by default.
    open_browser : bool, default False
        Also open the URL in the default web browser.
    loop : bool, default False
        Repeat the animation forever; otherwise it plays once (:meth:`PlanViewer.replay` replays).
    **kwargs
        Scene options of :class:`PlanViewer`.

    Returns
    -------
    PlanViewer
        Running, at ``viewer.url`` (always on 127.0.0.1; nothing is printed). The server stays up
        until ``viewer.close()`` or interpreter exit; ``viewer.block()`` waits for Ctrl-C, then
        closes it.
    """
    viewer = PlanViewer(plan, robot, loop=loop, **kwargs)
    if open_browser:
        viewer.open()
    return viewer


def episode_to_html(episode, robot, goal, path, *, every: float = 0.01, loop: bool = True, **kwargs) -> Path:
    """Export a simulated episode (:func:`lfdpso_pin.sim.simulate`) as a self-contained MeshCat page.

    The arm executes its motion, the spheres move on their true tracks, and the ghost robot plays
    the original LfD motion; the legend says what happened (collisions, goal reached, stops).

    Parameters
    ----------
    episode : lfdpso_pin.sim.Episode
        With its LfD (``q_lfd``, ``t_lfd``: recorded from the controller).
    robot : Robot
    goal : array_like, (3,)
        The goal point, m.
    path : str or Path
        The HTML file to write.
    every : float, default 0.01
        Time between animation frames, s.
    **kwargs
        Scene options of :class:`PlanViewer`.
    """
    from types import SimpleNamespace

    from ..world.obstacles import Sphere

    if episode.q_lfd is None or episode.t_lfd is None:
        raise LfdPsoError("the episode has no LfD motion (its controller records none): no ghost to show")
    step = max(int(round(check_positive(every, "every") / (episode.t[1] - episode.t[0]))), 1)
    k = np.unique(np.append(np.arange(0, len(episode.t), step), len(episode.t) - 1))
    t = episode.t[k]
    q = episode.q[k]
    q_lfd = np.stack([np.interp(t, episode.t_lfd, episode.q_lfd[:, j]) for j in range(episode.q_lfd.shape[1])], axis=1)
    spheres = [Sphere(c, r) for c, r in zip(episode.centers[k[0]], episode.radii)]
    verdict = (
        f"executed motion: {'IN COLLISION' if episode.collided else 'clear'} "
        f"(min distance {1e3 * episode.min_distance:.1f} mm to the true spheres, every "
        f"{1e3 * (episode.t[1] - episode.t[0]):.0f} ms); goal "
        + (f"reached at {episode.t_reached:.2f} s" if episode.reached else "NOT reached")
        + f"; {episode.stops} stop(s), {episode.evasions} evasion(s)"
    )
    plan = SimpleNamespace(
        t=t,
        q=q,
        ee=robot.fk_batch(q),
        q_lfd=q_lfd,
        ee_lfd=robot.fk_batch(q_lfd),
        obstacles=spheres,
        spheres=np.array([[*o.center, o.radius] for o in spheres]).reshape(-1, 4),
        query=np.asarray(goal, dtype=float),
        report={},
    )
    labels = dict(
        adapted="executed end-effector path",
        lfd="LfD end-effector path",
        obstacles="moving spheres (true positions)",
        ghost="ghost robot: the LfD motion",
    )
    kwargs.setdefault("title", f"lfdpso_pin episode: {getattr(robot, 'name', 'robot')}, {verdict}")
    kwargs.setdefault("speed", 0.5)
    path = Path(path)
    if path.is_dir():
        raise LfdPsoError(f"{path} is a directory; give an .html file path")
    with PlanViewer(
        plan, robot, start=False, loop=loop, obstacle_tracks=episode.centers[k], labels=labels, **kwargs
    ) as viewer:
        return viewer.save_html(path)
