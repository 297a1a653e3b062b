"""The online planner's inputs: obstacles (spheres, tracks, static primitives) and their velocities, as a scene.

Private to :mod:`lfdpso_pin.reactive` (an object :class:`~lfdpso_pin.reactive.ReactivePlanner` owns):
it reads what :meth:`~lfdpso_pin.reactive.ReactivePlanner.start` and ``update`` are given, refuses what
the planner cannot take in one line, and keeps one :class:`~lfdpso_pin.planning.spacetime.MovingScene`
per set of obstacle shapes (the spheres' positions are part of its configurations: nothing is rebuilt
per update).
"""

from __future__ import annotations

import numpy as np

from .._base.validation import as_array
from ..errors import LfdPsoError
from ..world.collision import _allowed_set
from ..world.obstacles import Mesh, PointCloud, Sphere, as_obstacles
from .spacetime import MovingScene
from .tracks import ObstacleTrack, check_speeds

__all__ = ["OnlineInputs"]


class OnlineInputs:
    """Obstacles and velocities read into a cached moving scene.

    Parameters
    ----------
    planner : LfdPsoPlanner
        Its robot, and the collisions it allows among the obstacles.
    nthreads : int
        Threads of the scenes' batched collision calls.
    """

    def __init__(self, planner, nthreads: int):
        self.planner, self.robot, self.nthreads = planner, planner.robot, nthreads
        self._scenes: dict = {}

    def read(self, obstacles, velocities, max_acceleration: float):
        """``(scene, sphere centres (S, 3), their velocities (S, 3), acceleration bounds (O,))``.

        Tracks carry their own velocity and bound (default :data:`DEFAULT_MAX_ACCELERATION`); plain
        spheres given with ``velocities`` get ``max_acceleration`` (the online planner's, default 0:
        the point prediction of earlier releases), without (static) none."""
        items = list(obstacles) if not isinstance(obstacles, np.ndarray) else obstacles
        tracks = [isinstance(o, ObstacleTrack) for o in items] if not isinstance(items, np.ndarray) else []
        amax = None
        if any(tracks):
            if velocities is not None:
                raise LfdPsoError("give the velocities in the ObstacleTracks or in velocities=, not both")
            velocities = [o.velocity if tr else (0.0, 0.0, 0.0) for o, tr in zip(items, tracks)]
            amax = np.array([o.max_acceleration if tr else 0.0 for o, tr in zip(items, tracks)])
            items = [Sphere(o.center, o.radius) if tr else o for o, tr in zip(items, tracks)]
        obs = as_obstacles(items)
        if amax is None:
            amax = np.full(len(obs), max_acceleration if velocities is not None else 0.0)
        amax = np.where([isinstance(o, Sphere) for o in obs], amax, 0.0) if len(obs) else np.zeros(0)
        for k, o in enumerate(obs):
            if isinstance(o, (Mesh, PointCloud)):
                raise LfdPsoError(
                    f"obstacles[{k}] is a {type(o).__name__}: the reactive planner takes spheres (moving or not) "
                    "and static primitives (boxes, capsules, cylinders, cones)"
                )
        V = np.zeros((len(obs), 3))
        if velocities is not None:
            V = check_speeds(as_array(velocities, "velocities (m/s per obstacle)", (len(obs), 3)), "velocities")
            moving = np.flatnonzero(np.any(V != 0, axis=1))
            bad = [k for k in moving if not isinstance(obs[k], Sphere)]
            if bad:
                raise LfdPsoError(f"obstacles[{bad[0]}] has a velocity but is not a Sphere: only spheres may move")
        # Names in the key: the planner's allowed_collisions name obstacles (obstacles compare without them).
        key = tuple(((type(o).__name__, o.radius) if isinstance(o, Sphere) else o, o.name) for o in obs)
        if key not in self._scenes:
            if len(self._scenes) > 16:
                self._scenes.clear()
            allowed = _allowed_set(self.robot, obs, self.planner._allowed_among(obs))
            self._scenes[key] = MovingScene(self.robot, obs, self.nthreads, allowed)
        mscene = self._scenes[key]
        centres = np.array([obs[k].center for k in mscene.spheres]).reshape(-1, 3)
        return mscene, centres, V[mscene.spheres], amax
