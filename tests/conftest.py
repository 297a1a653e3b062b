"""Shared, read-only fixtures: the paper arm, its 75 demonstrations and the MPG learned from them.

Session-scoped because learning takes about a second; tests must not modify them.
"""

import os
import signal

import pytest

# Two cores, shared: one BLAS thread per process, so parallel test workers do not oversubscribe them.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from lfdpso_pin import MPG, load_robot, make_demonstrations  # noqa: E402


@pytest.fixture(scope="session")
def arm():
    return load_robot("paper-arm")


@pytest.fixture(scope="session")
def robot(arm):
    return arm


@pytest.fixture(scope="session")
def demos(arm):
    return make_demonstrations(arm)


@pytest.fixture(scope="session")
def mpg(demos):
    return MPG().fit(demos.queries, demos)


def _coal_clearance(robot, q, spheres, substeps: int = 30) -> float:
    """Smallest Coal distance of any link to any sphere ``[x, y, z, r]``, at the waypoints of q and at
    ``substeps`` linear sub-steps between them: brute force, independent of the library's checks."""
    import coal

    gm = pin.GeometryModel()
    for go in robot.collision_model.geometryObjects:
        gm.addGeometryObject(go.copy())
    n_links = len(gm.geometryObjects)
    for k, (x, y, z, r) in enumerate(spheres):
        gm.addGeometryObject(pin.GeometryObject(f"obs{k}", 0, pin.SE3(np.eye(3), np.array([x, y, z])), coal.Sphere(r)))
        for i in range(n_links):
            gm.addCollisionPair(pin.CollisionPair(i, n_links + k))
    gd = gm.createData()
    q = np.asarray(q, dtype=float)
    s = np.linspace(0, 1, substeps + 1)[:-1]
    Q = np.vstack([(q[:-1, None] + s[None, :, None] * (q[1:] - q[:-1])[:, None]).reshape(-1, q.shape[1]), q[-1:]])
    dmin = np.inf
    for x in Q:
        pin.computeDistances(robot.model, robot.data, gm, gd, x)
        dmin = min(dmin, min(r.min_distance for r in gd.distanceResults))
    return dmin


@pytest.fixture(scope="session")
def coal_clearance():
    """:func:`_coal_clearance`: ``coal_clearance(robot, q, spheres, substeps=30)``."""
    return _coal_clearance


def _grid_mpg(robot):
    """An MPG learned on a 3 x 3 x 3 grid of goals in front of the Panda (30 x 50 x 40 cm box)."""
    axes = (np.linspace(0.35, 0.65, 3), np.linspace(-0.25, 0.25, 3), np.linspace(0.25, 0.65, 3))
    goals = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    demos = make_demonstrations(robot, goals)
    return MPG().fit(demos.queries, demos)


@pytest.fixture(scope="session")
def grid_mpg():
    """:func:`_grid_mpg`: ``grid_mpg(robot)``, the Panda's goal-grid MPG for any of its variants."""
    return _grid_mpg


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="session")
def ctrl_c_reaches():
    """``subprocess.Popen`` keywords that give the child Ctrl-C as a terminal does: SIGINT at its default.

    A suite started in the background by a non-interactive shell (``pytest ... &``, ``nohup``, a CI step
    that backgrounds it) runs with SIGINT ignored, and its children inherit that: Python then installs no
    KeyboardInterrupt handler and the Ctrl-C tests' interrupt is lost (the command runs to its end).
    """
    return {"preexec_fn": _sigint_default}
