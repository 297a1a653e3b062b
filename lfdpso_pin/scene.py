"""Scenes: sets of obstacles for a planning request.

:func:`random_scene` draws spheres on the path an arm sweeps along its LfD motion (the benchmarks'
and demos' random scenes).
"""

from __future__ import annotations

import numpy as np

from .collision import CollisionScene, Sphere

__all__ = ["random_scene"]


def random_scene(robot, mpg, query, n_spheres: int, rng, radius=(0.04, 0.08), r_safe=0.01, attempts: int = 300):
    """Spheres of random radius on the path the arm sweeps along its LfD motion, clear of start and goal.

    Each candidate is centred on the trajectory of one of the robot's link frames (chosen at
    random), at 30-70 % of that frame's arc length, plus 1 cm noise. Only spheres farther than
    ``2 r_safe`` from the whole arm at the start and at the goal are kept. (Spheres on the
    end-effector path alone are rare on the Panda: its forearm and hand at the goal lie along the
    path its end effector has just travelled.) May return fewer than ``n_spheres`` rows.
    """
    _, q_lfd = mpg.predict(query)
    paths = robot.frame_positions(q_lfd)  # (N, F, 3)
    arcs = np.concatenate([np.zeros((1, paths.shape[1])),
                           np.cumsum(np.linalg.norm(np.diff(paths, axis=0), axis=2), axis=0)])
    moving = np.flatnonzero(arcs[-1] > 0.05)
    spheres = []
    for _ in range(attempts):
        if len(spheres) == n_spheres or len(moving) == 0:
            break
        f = rng.choice(moving)
        s = rng.uniform(0.3, 0.7) * arcs[-1, f]
        centre = np.array([np.interp(s, arcs[:, f], paths[:, f, k]) for k in range(3)]) + rng.normal(0, 0.01, 3)
        sphere = Sphere(centre, rng.uniform(*radius))
        if CollisionScene(robot, [sphere], r_safe=r_safe).distances(q_lfd[[0, -1]]).min() > 2 * r_safe:
            spheres.append(sphere)
    return np.array([[*s.center, s.radius] for s in spheres]).reshape(-1, 4)
