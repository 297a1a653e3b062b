"""The waypoint count chosen from the motion (#23): the link step bound against brute force, and the count."""

import coal
import numpy as np
import pinocchio as pin
import pytest

from lfdpso_pin import MPG, load_robot, make_demonstrations
from lfdpso_pin.errors import LfdPsoError
from lfdpso_pin.sampling import MAX_AUTO_SAMPLES, link_step_bound, max_waypoint_step, sample_count


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def _vertex_steps(robot, angles):
    """The largest displacement of any vertex of the robot's convex collision meshes per step (brute force)."""
    gm = robot.collision_model
    data, gdata = robot.model.createData(), pin.GeometryData(gm)
    verts = {
        k: np.asarray(go.geometry.points(), dtype=float).reshape(-1, 3)
        for k, go in enumerate(gm.geometryObjects)
        if isinstance(go.geometry, coal.ConvexBase) and not go.disableCollision
    }
    assert len(verts) >= 6
    world = []
    for a in angles:
        pin.updateGeometryPlacements(robot.model, data, gm, gdata, robot.configuration(a))
        world.append(np.concatenate([V @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation for k, V in verts.items()]))
    world = np.array(world)
    return np.linalg.norm(np.diff(world, axis=0), axis=-1).max(axis=1)


def test_link_step_bound_holds_every_vertex_and_is_not_vacuous(ur5):
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(ur5.lower, -np.pi), np.minimum(ur5.upper, np.pi)
    for scale in (0.3, 0.05, 0.005):  # large, medium and small steps
        start = rng.uniform(lo, hi, (1, ur5.nv))
        angles = np.clip(start + np.cumsum(rng.normal(0, scale, (20, ur5.nv)), axis=0), lo, hi)
        bound, brute = link_step_bound(ur5, angles), _vertex_steps(ur5, angles)
        assert np.all(bound >= brute * (1 - 1e-9)), (bound - brute).min()
        # A bounding sphere is larger than its link: the bound is loose, not vacuous.
        assert np.median(bound / brute) < 3.0


def test_sample_count_brings_every_predicted_link_step_under_the_limit(ur5):
    home = ur5.q_ref
    centre = ur5.fk(home)
    goals = centre + np.array([0.2, -0.4, -0.2]) + np.random.default_rng(1).uniform(-0.15, 0.15, (12, 3))
    demos = make_demonstrations(ur5, goals)
    n = sample_count(ur5, demos)
    assert 50 < n < MAX_AUTO_SAMPLES
    limit = max_waypoint_step()
    assert limit == pytest.approx(0.02)  # 2 sqrt(2 * 5 cm * 1 mm)
    model = MPG(n_samples=n).fit(demos.queries, demos)
    steps = [link_step_bound(ur5, ur5.angles(model.predict(g)[1])).max() for g in goals[:4]]
    # Measured on the demonstrations resampled at 100 points; the predictions of their own goals follow them.
    assert max(steps) <= 1.1 * limit, (max(steps), limit)
    coarse = MPG(n_samples=50).fit(demos.queries, demos)
    assert max(link_step_bound(ur5, ur5.angles(coarse.predict(g)[1])).max() for g in goals[:4]) > limit
    # A tighter margin needs more waypoints; bounds hold.
    assert sample_count(ur5, demos, r_safe=0.0002) > n
    assert sample_count(ur5, demos, r_safe=1e-7) == MAX_AUTO_SAMPLES
    assert sample_count(ur5, demos, r_safe=0.1) == 50


def test_sample_count_refuses_what_it_cannot_measure(ur5, arm, demos):
    with pytest.raises(LfdPsoError, match="joints"):
        sample_count(ur5, demos)  # the paper arm's demonstrations
    with pytest.raises(LfdPsoError, match="Demonstrations"):
        sample_count(ur5, np.zeros((3, 50, 6)))
    with pytest.raises(LfdPsoError, match="r_safe"):
        max_waypoint_step(r_safe=-1.0)
