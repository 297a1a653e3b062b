"""How many waypoints a motion needs: the sample count of predictions, chosen from the demonstrations.

The planner checks its trajectory at the waypoints (and the final check at sub-steps between them). A link
that moves far between two waypoints can cut into an obstacle that both waypoints clear: a UR10 plan from
20 demonstrations with the paper's 50 waypoints touched a sphere between waypoints (min distance −3.2 mm),
and 150 waypoints cleared it. :func:`sample_count` picks the count from the motion instead.

The rule. A point that moves a straight step ``s`` past a sphere of radius ``R`` and clears it by ``R_safe``
at both ends dips, midway, to ``sqrt((R + R_safe)^2 - s^2 / 4) - R`` from it: it stays clear while

    s <= 2 sqrt(2 R R_safe)                                         (R_safe << R)

which is 2 cm for ``R = 5 cm`` and ``R_safe = 1 mm``. The step of every point of every link is bounded by the
Pinocchio placements of its collision geometry's bounding spheres (centre ``c``, radius ``rho``): between two
configurations a point of the sphere moves at most ``|dc| + rho |dtheta|`` (``dtheta``: the rotation angle of
the link between them). :func:`sample_count` takes the largest such step along each demonstration (resampled
uniformly in time, as predictions are) and chooses the smallest N that brings it under the limit.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .._base.validation import check_positive
from ..errors import LfdPsoError
from ..world.robot import Robot
from .demonstrations import PAPER_N, Demonstrations

__all__ = ["MAX_AUTO_SAMPLES", "max_waypoint_step", "sample_count", "link_step_bound"]

#: The most waypoints :func:`sample_count` picks: plan time and memory grow with N (the rollout as N²).
MAX_AUTO_SAMPLES = 400
#: Samples per demonstration at which its motion is measured (uniform in time, like a prediction's).
_MEASURE = 100


def max_waypoint_step(r_safe: float = 0.001, obstacle_radius: float = 0.05) -> float:
    """The largest step (m) of a link point between waypoints that keeps it clear of a sphere of radius
    ``obstacle_radius`` that it clears by ``r_safe`` at both waypoints: ``2 sqrt(2 R R_safe)`` (module docstring)."""
    r_safe = check_positive(r_safe, "r_safe")
    radius = check_positive(obstacle_radius, "obstacle_radius")
    return 2.0 * math.sqrt(2.0 * radius * r_safe)


def _bounding_spheres(robot: Robot):
    """Geometry indices, local centres (G, 3) and radii (G,) of the robot's enabled collision geometry."""
    gm = robot.collision_model
    if gm is None:
        raise LfdPsoError(f"robot {robot.name!r} has no collision geometry: its link motion cannot be measured")
    ids, centres, radii = [], [], []
    for k, go in enumerate(gm.geometryObjects):
        if go.disableCollision:
            continue
        geom = go.geometry
        geom.computeLocalAABB()
        ids.append(k)
        centres.append(np.asarray(geom.aabb_center, dtype=float))
        radii.append(float(geom.aabb_radius))
    if not ids:
        raise LfdPsoError(f"robot {robot.name!r} has no enabled collision geometry: its link motion cannot be measured")
    return ids, np.array(centres), np.array(radii)


def link_step_bound(robot: Robot, angles) -> np.ndarray:
    """Upper bound of the distance any point of any link moves between consecutive configurations.

    Parameters
    ----------
    robot : Robot
        With collision geometry (its bounding spheres are what is measured).
    angles : array_like (N, nv)
        Joint angles (``robot.configuration`` converts them).

    Returns
    -------
    ndarray (N - 1,)
        Metres: for each step, the largest ``|dc| + rho |dtheta|`` over the geometry's bounding spheres.
    """
    angles = np.asarray(angles, dtype=float)
    ids, centres, radii = _bounding_spheres(robot)
    model, gm = robot.model, robot.collision_model
    data, gdata = model.createData(), pin.GeometryData(gm)  # our own: robot.data is the user's
    C, R = np.empty((len(angles), len(ids), 3)), np.empty((len(angles), len(ids), 3, 3))
    for n, a in enumerate(angles):
        pin.updateGeometryPlacements(model, data, gm, gdata, robot.configuration(a))
        for j, k in enumerate(ids):
            M = gdata.oMg[k]
            C[n, j], R[n, j] = M.act(centres[j]), M.rotation
    dc = np.linalg.norm(np.diff(C, axis=0), axis=-1)
    # Rotation angle between consecutive orientations: trace(R_a^T R_b) = 1 + 2 cos(theta).
    tr = np.einsum("nkij,nkij->nk", R[:-1], R[1:])
    dtheta = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    return np.max(dc + radii * dtheta, axis=1)


def sample_count(
    robot: Robot,
    demos: Demonstrations,
    *,
    r_safe: float = 0.001,
    obstacle_radius: float = 0.05,
    minimum: int = PAPER_N,
    maximum: int = MAX_AUTO_SAMPLES,
) -> int:
    """The waypoint count N of predictions such that no link point moves more than
    :func:`max_waypoint_step` between waypoints along the demonstrations.

    Each demonstration is resampled at 100 times uniform over its duration (predictions are uniform in time);
    its largest link step there, scaled to N samples, must be at most ``2 sqrt(2 obstacle_radius r_safe)``.

    Parameters
    ----------
    robot : Robot
        The demonstrations' robot, with collision geometry.
    demos : Demonstrations
    r_safe : float
        The planner's safety margin R_safe, m (default 1 mm, the planner's).
    obstacle_radius : float
        Radius of the smallest sphere to keep clear between waypoints, m (default 5 cm).
    minimum, maximum : int
        Bounds of N: the paper's 50 and :data:`MAX_AUTO_SAMPLES`.

    Returns
    -------
    int
        For ``MPG(n_samples=...)`` / ``RTG(n_samples=...)`` (``lfdpso-pin fit --samples auto``).
    """
    if not isinstance(demos, Demonstrations):
        raise LfdPsoError(f"demos must be Demonstrations, got {type(demos).__name__}")
    minimum = check_positive(minimum, "minimum", integer=True, minimum=2)
    maximum = check_positive(maximum, "maximum", integer=True, minimum=minimum)
    if demos.n_joints != robot.nv:
        raise LfdPsoError(f"the demonstrations have {demos.n_joints} joints, robot {robot.name!r} {robot.nv}")
    limit = max_waypoint_step(r_safe, obstacle_radius)
    ts = demos.t if demos.per_demo else [demos.t] * len(demos)
    worst = 0.0
    for t, q in zip(ts, demos.q):
        u = np.linspace(t[0], t[-1], _MEASURE)
        resampled = np.column_stack([np.interp(u, t, q[:, j]) for j in range(q.shape[1])])
        # The largest step at _MEASURE samples; at N samples the steps are (_MEASURE - 1) / (N - 1) as long.
        worst = max(worst, float(link_step_bound(robot, resampled).max()) * (_MEASURE - 1))
    return int(min(maximum, max(minimum, math.ceil(worst / limit) + 1)))
