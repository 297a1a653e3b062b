"""The benchmarks' harness: CLI, timing, markdown tables, output files, robots, random scenes, verdicts.

Not part of the library (benchmarks use its public API, from the installed package). Import it
first: it pins BLAS threads before numpy is imported. What is here:

* the command line every script shares (``--out``, ``--quick``, ``--seed``), timing, markdown
  tables and output files (:func:`table`, :func:`fmt`, :func:`write`, :func:`header`, :func:`finish`);
* robots and fitted generalizers (:func:`learned`), the LfD trajectory of a query exactly as the
  planner computes it (:func:`lfd`);
* reproducible random scenes (:func:`make_scene`, :func:`make_scenes`): a query uniform in the
  robot's demonstration box and 1-2 spheres centred on the LfD end-effector path, rejected when
  they touch the start or the goal (end-effector point *and* whole arm) or the fixed base;
* collision verdicts shared by all methods (:func:`ee_verdict`, :func:`arm_verdict`).

Every benchmark prints markdown tables plus a one-line pass/miss summary per target and writes
them to ``--out`` (default ``results/bench``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import sys
import time
from pathlib import Path

# BLAS threads would fight over the 2 shared cores; must be set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent  # the checkout; lfdpso_pin itself is the installed package

import warnings  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

matplotlib.use("Agg")

from lfdpso_pin import MPG, load_robot, make_demonstrations  # noqa: E402
from lfdpso_pin.collision import CollisionScene, Sphere  # noqa: E402
from lfdpso_pin.demonstrations import goal_grid  # noqa: E402
from lfdpso_pin.errors import ExtrapolationWarning  # noqa: E402
from lfdpso_pin.fitness import SphereObstacles  # noqa: E402
from lfdpso_pin.planner import CARTESIAN_SUBSTEPS  # noqa: E402


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", default="results/bench", help="output folder for .md and .png files")
    p.add_argument("--quick", action="store_true", help="small smoke run (< 60 s)")
    p.add_argument("--seed", type=int, default=0, help="base seed of every random draw")
    p.add_argument("--no-png", action="store_true", help="skip the figures")
    return p


def clock(fn) -> tuple[float, float, object]:
    """Wall time and CPU time (this process) of one call of ``fn()``, and its result.

    On the shared 2-core machine wall time includes waiting for a core; CPU time does not and is
    what an idle machine would show (the code is single-threaded).
    """
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w0, time.process_time() - c0, out


def clock_median(fn, repeat: int) -> tuple[float, float, list]:
    """Median wall and median CPU time of ``repeat`` calls, and all results."""
    walls, cpus, outs = [], [], []
    for _ in range(repeat):
        w, c, o = clock(fn)
        walls.append(w), cpus.append(c), outs.append(o)
    return float(np.median(walls)), float(np.median(cpus)), outs


def table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        lines.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(lines)


def fmt(x, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and np.isnan(x)):
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return format(float(x), spec)


class Target:
    """One target: a measured value, the bound, and whether it passes."""

    def __init__(self, name: str, value: float, bound: float, op: str = "<=", unit: str = "", spec: str = ".3g"):
        self.name, self.value, self.bound, self.op, self.unit, self.spec = name, value, bound, op, unit, spec

    @property
    def passed(self) -> bool:
        return bool(self.value <= self.bound) if self.op == "<=" else bool(self.value >= self.bound)

    def line(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        return (
            f"{'PASS' if self.passed else 'MISS'} {self.name}: {format(self.value, self.spec)}{u} "
            f"(target {self.op} {format(self.bound, self.spec)}{u})"
        )


def summary(targets: list[Target]) -> str:
    """One line: how many targets passed, and which missed (with value and bound)."""
    n_pass = sum(t.passed for t in targets)
    miss = [
        f"{t.name} {format(t.value, t.spec)} {t.op} {format(t.bound, t.spec)}{(' ' + t.unit) if t.unit else ''}"
        for t in targets
        if not t.passed
    ]
    return f"**Summary: {n_pass}/{len(targets)} targets met**" + (f"; missed: {'; '.join(miss)}." if miss else ".")


def header(title: str, quick: bool) -> str:
    import pinocchio as pin

    return (
        f"# {title}\n\n"
        f"{'QUICK smoke run (reduced sizes; not the benchmark numbers)' if quick else 'Full run'}; "
        f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}, {os.cpu_count()} cores (shared, "
        f"timings are noisy), Python {platform.python_version()}, numpy {np.__version__}, "
        f"pinocchio {pin.__version__}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}.\n"
    )


def write(out: Path, name: str, text: str) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.md"
    path.write_text(text + "\n")
    return path


@contextlib.contextmanager
def report_to(out, name: str):
    """Print as usual and, with ``out``, also write everything printed to ``out/name.md``."""
    if out is None:
        yield
        return
    buf = io.StringIO()

    class _Tee:
        def write(self, text):
            buf.write(text)
            return sys.__stdout__.write(text)

        def flush(self):
            sys.__stdout__.flush()

    with contextlib.redirect_stdout(_Tee()):
        yield
    write(out, name, buf.getvalue().rstrip())


def finish(parts: list[str], targets: list[Target], t0: float, out, name: str) -> int:
    """Append the targets, the summary line and the total time; print, write ``name.md``; exit code 0."""
    parts = [
        *parts,
        "### Targets\n",
        *(f"- {t.line()}" for t in targets),
        "\n" + summary(targets),
        f"\nTotal wall time {time.perf_counter() - t0:.1f} s.",
    ]
    text = "\n".join(parts)
    print(text)
    print(f"\nwrote {write(out, name, text)}")
    return 0


def save_figure(fig, out, filename: str) -> Path:
    """Save a Matplotlib figure into the output folder and close it."""
    import matplotlib.pyplot as plt

    path = Path(out) / filename
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: Sub-steps per segment of the end-effector clearance check: the planner's own.
EE_SUBSTEPS = CARTESIAN_SUBSTEPS

#: Scene parameters per robot: sphere radii (m), safety margin R_safe (m), spheres per scene.
#: The paper arm uses the issue's 2-4 cm and the paper's 0.1 cm; the Panda and UR5 are about
#: 4x larger arms, so their spheres and margin are scaled up (as in ``scene.random_scene``).
SCENE_PRESETS = {
    "paper-arm": dict(radius=(0.02, 0.04), r_safe=0.001, n_spheres=(1, 2)),
    "panda": dict(radius=(0.03, 0.06), r_safe=0.01, n_spheres=(1, 2)),
    "ur5": dict(radius=(0.03, 0.06), r_safe=0.01, n_spheres=(1, 2)),
}


# ----------------------------------------------------------------------------- robots
_LEARNED: dict = {}


def learned(name: str, n: int = 50):
    """``(robot, demos, mpg)`` for a known robot, demonstrations with ``n`` samples; cached."""
    key = (name, n)
    if key not in _LEARNED:
        robot = load_robot(name)
        demos = make_demonstrations(robot, n=n)
        mpg = MPG().fit(demos.queries, demos)
        _LEARNED[key] = (robot, demos, mpg)
    return _LEARNED[key]


def lfd(robot, mpg, query):
    """``(t, q_lfd, ee_lfd)`` as :meth:`LfdPsoPlanner.plan` computes them (clipped to the limits)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        t, q = mpg.predict(query)
    q = np.clip(np.asarray(q, dtype=float), robot.lower, robot.upper)
    return np.asarray(t, dtype=float), q, robot.fk_batch(q)


def query_box(robot) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the robot's demonstration goals (the paper arm: x 12-16 cm, y, z +-4 cm)."""
    g = goal_grid(robot)
    return g.min(axis=0), g.max(axis=0)


# ----------------------------------------------------------------------------- scenes
@dataclass
class Scene:
    """One planning problem: a query and spheres (rows x, y, z, r in metres)."""

    index: int
    query: np.ndarray
    obstacles: np.ndarray
    r_safe: float
    t: np.ndarray
    q_lfd: np.ndarray
    ee_lfd: np.ndarray

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)


def _sphere_ok(robot, sphere_row, q_lfd, ee_lfd, query, r_safe) -> bool:
    """A sphere is accepted when the start and the goal stay clear of it, point and whole arm."""
    c, r = sphere_row[:3], sphere_row[3]
    for p in (ee_lfd[0], ee_lfd[-1], query):
        if np.linalg.norm(p - c) < r + 2 * r_safe:
            return False
    if robot.collision_model is not None:
        scene = CollisionScene(robot, [Sphere(c, r)], r_safe=r_safe)
        # distances() includes the fixed base, so a sphere touching the base is refused too.
        if scene.distances(q_lfd[[0, -1]]).min() < 2 * r_safe:
            return False
    return True


def make_scene(
    robot,
    mpg,
    rng: np.random.Generator,
    *,
    index: int = 0,
    n_spheres=None,
    radius=None,
    r_safe=None,
    max_tries: int = 400,
    jitter: float = 0.25,
) -> Scene:
    """A random scene: query uniform in the demonstration box, spheres on the LfD path.

    Every sphere is centred at the end-effector point of a random waypoint of the middle 60 % of
    the LfD path, moved by at most ``jitter * r`` in a random direction, so that the LfD path runs
    through it. Spheres that come within ``R + 2 R_safe`` of the start, goal or query point, or
    within ``2 R_safe`` of the arm at the start or goal configuration (or of the fixed base) are
    redrawn; if the query does not admit the requested number of spheres, a new query is drawn.

    Parameters
    ----------
    n_spheres : int or (int, int), optional
        Exact number, or an inclusive range drawn uniformly; default from :data:`SCENE_PRESETS`.
    radius : (float, float), optional
        Uniform radius range in metres.
    r_safe : float, optional
    """
    preset = SCENE_PRESETS.get(robot.name, SCENE_PRESETS["paper-arm"])
    n_spheres = preset["n_spheres"] if n_spheres is None else n_spheres
    radius = preset["radius"] if radius is None else radius
    r_safe = preset["r_safe"] if r_safe is None else r_safe
    lo, hi = query_box(robot)
    for _ in range(50):
        k = int(rng.integers(n_spheres[0], n_spheres[1] + 1)) if np.ndim(n_spheres) else int(n_spheres)
        query = rng.uniform(lo, hi)
        t, q_lfd, ee_lfd = lfd(robot, mpg, query)
        N = len(ee_lfd)
        rows = []
        for _ in range(max_tries):
            if len(rows) == k:
                break
            n = int(rng.integers(int(0.2 * N), int(0.8 * N)))
            r = float(rng.uniform(*radius))
            u = rng.standard_normal(3)
            c = ee_lfd[n] + jitter * r * rng.uniform() * u / np.linalg.norm(u)
            row = np.array([*c, r])
            if _sphere_ok(robot, row, q_lfd, ee_lfd, query, r_safe):
                rows.append(row)
        if len(rows) == k:
            return Scene(index, query, np.array(rows).reshape(-1, 4), r_safe, t, q_lfd, ee_lfd)
    raise RuntimeError(f"could not build a scene with {n_spheres} spheres for {robot.name}")


def make_scenes(robot, mpg, n: int, seed: int = 0, **kwargs) -> list[Scene]:
    """``n`` scenes; scene ``i`` depends only on ``(seed, i)``, so a subset is reproducible on its own."""
    return [make_scene(robot, mpg, np.random.default_rng([seed, i]), index=i, **kwargs) for i in range(n)]


# ----------------------------------------------------------------------------- verdicts
def ee_verdict(P, obstacles, r_safe, substeps: int = EE_SUBSTEPS) -> dict:
    """The paper's end-effector criterion, as in the planner's report.

    Clear when no waypoint is within ``R + R_safe`` of a sphere (delta of eq. 13) and no point of
    the linear interpolation at ``substeps`` sub-steps per segment is inside a sphere.
    """
    P = np.asarray(P, dtype=float)
    sph = SphereObstacles(obstacles[:, :3], obstacles[:, 3], r_safe)
    way = int(sph.colliding_waypoints(P[None])[0].sum())
    s = np.linspace(0, 1, substeps + 1)[:-1]
    fine = (P[:-1, None] + s[None, :, None] * (P[1:] - P[:-1])[:, None]).reshape(-1, 3)
    fine = np.vstack([fine, P[-1:]])
    clear = sph.clearance(fine[None])[0]
    return dict(
        free=bool(way == 0 and not (clear < 0).any()), colliding_waypoints=way, min_clearance=float(clear.min())
    )


def arm_verdict(scene: CollisionScene, Q) -> dict:
    """Whole arm at waypoints and sub-steps (``CollisionScene.check_path``, contact = d < 0)."""
    res = scene.check_path(Q)
    return dict(
        free=bool(res["collision_free"]),
        colliding_waypoints=int(np.sum(res["colliding_waypoints"])),
        min_clearance=float(res["min_distance"]),
        k=int(res["k"]),
    )


# ----------------------------------------------------------------------------- output
class Stopwatch:
    """``with Stopwatch() as sw: ...`` then ``sw.s`` (wall seconds, perf_counter)."""

    def __enter__(self):
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.s = time.perf_counter() - self._t0
        return False


# ----------------------------------------------------------------------------- independent exact check
def robot_obstacle_model(robot, obstacles):
    """A new GeometryModel: the robot's collision objects as they are, one object per obstacle on the
    universe joint (``obstacle.to_coal()``), and a collision pair for every (enabled link, obstacle)."""
    import pinocchio as pin

    gm = pin.GeometryModel()
    for go in robot.collision_model.geometryObjects:
        gm.addGeometryObject(go.copy())
    links = [i for i, go in enumerate(robot.collision_model.geometryObjects) if not go.disableCollision]
    for i, obst in enumerate(obstacles):
        geom, placement = obst.to_coal()
        oid = gm.addGeometryObject(pin.GeometryObject(f"bench_obstacle_{i}", 0, 0, placement, geom))
        for g in links:
            gm.addCollisionPair(pin.CollisionPair(g, oid))
    return gm


class ExactChecker:
    """An exact whole-arm check that shares no code with :class:`lfdpso_pin.collision.CollisionScene`.

    Its own :class:`pinocchio.GeometryModel` (the robot's collision objects as they are, plus one
    object per obstacle on the universe joint, robot-obstacle pairs only) and Pinocchio's
    ``computeDistances`` (Coal's signed distances) at every check. A path (waypoints, linear in
    joint space between them) is checked at its waypoints and at sub-steps chosen so that no point
    of any link moves more than ``step`` between two consecutive checks, by a lever bound of its
    own (:meth:`lever`): the same sub-steps for every planner, whatever its own resolution was.

    Parameters
    ----------
    robot : lfdpso_pin.Robot
    obstacles : list of lfdpso_pin obstacles (``to_coal()``)
    step : float, default 0.001
        Largest link-point travel between two checks (m).
    """

    def __init__(self, robot, obstacles, step: float = 0.001):

        self.robot, self.step = robot, float(step)
        self.model = robot.model
        self.data = self.model.createData()
        self.gmodel = robot_obstacle_model(robot, obstacles)
        self.gdata = self.gmodel.createData()
        self._lever = self.lever()

    def lever(self) -> np.ndarray:
        """Per joint angle, a bound (m/rad) on the speed of any link point per unit joint speed.

        For joint j: the largest distance from joint j's origin to a point of a geometry it moves,
        bounded along the chain by the joint offsets plus the geometry's placement and bounding
        sphere (1-dof revolute joints only).
        """
        model, gm = self.model, self.gmodel
        out = np.zeros(model.njoints)
        for go in gm.geometryObjects:
            if go.parentJoint == 0:
                continue
            geom = go.geometry
            geom.computeLocalAABB()
            far = np.linalg.norm(go.placement.translation) + np.linalg.norm(geom.aabb_center) + geom.aabb_radius
            j = go.parentJoint
            while j > 0:
                out[j] = max(out[j], far)
                far += np.linalg.norm(model.jointPlacements[j].translation)
                j = model.parents[j]
        lev = np.empty(model.nv)
        for j in range(1, model.njoints):
            if model.nvs[j] != 1 or not model.joints[j].shortname().startswith("JointModelR"):
                raise ValueError(f"joint {model.names[j]!r}: the checker's lever bound takes revolute joints only")
            lev[model.idx_vs[j]] = out[j]
        return lev

    def dense(self, Q) -> np.ndarray:
        """The path at its waypoints and at the sub-steps (link travel <= ``step`` between checks)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if len(Q) < 2:
            return Q
        travel = np.abs(np.diff(Q, axis=0)) @ self._lever  # bound per segment
        parts = []
        for a, b, L in zip(Q[:-1], Q[1:], travel):
            m = max(int(np.ceil(L / self.step)), 1)
            parts.append(a + (np.arange(m) / m)[:, None] * (b - a))
        parts.append(Q[-1:])
        return np.concatenate(parts)

    def check(self, Q) -> dict:
        """``clear`` (no check with a signed distance < 0), ``min_distance`` (m), ``n_checks``.

        ``Q`` (V, nv): joint angles, linear between rows."""
        import pinocchio as pin

        dense = self.dense(Q)
        conf = self.robot.configuration(dense)
        res = self.gdata.distanceResults
        model, data, gm, gd = self.model, self.data, self.gmodel, self.gdata
        d = np.array([res[pin.computeDistances(model, data, gm, gd, q)].min_distance for q in conf])
        return dict(clear=bool(np.all(d >= 0.0)), min_distance=float(d.min()), n_checks=len(d))


# ----------------------------------------------------------------------------- OMPL as its users run it
#: MoveIt's default ``longest_valid_segment_fraction``: motions are checked every 0.5 % of the state
#: space's maximum extent.
MOVEIT_SEGMENT_FRACTION = 0.005


class OmplBaseline:
    """OMPL RRT-Connect + ``PathSimplifier.simplify`` with a validity checker of one C++ call per state.

    Built once per scene (not timed, as a user's collision model exists before they plan): a
    GeometryModel holding the robot's collision objects as they are and the obstacles, robot-obstacle
    pairs, ``security_margin = r_safe`` on every pair. The validity checker is
    ``pin.computeCollisions(model, data, gmodel, gdata, q, True)``: a state is valid when no link comes
    within ``r_safe``.
    """

    def __init__(self, robot, obstacles, r_safe):
        self.robot, self.r_safe = robot, float(r_safe)
        self.model = robot.model
        self.data = self.model.createData()
        self.gmodel = robot_obstacle_model(robot, obstacles)
        self.gdata = self.gmodel.createData()
        for req in self.gdata.collisionRequests:
            req.security_margin = self.r_safe

    def plan(self, q_start, q_goal, *, resolution=None, timeout=10.0, simplify_s=1.0):
        """Plan from ``q_start`` to ``q_goal`` (joint angles).

        Parameters
        ----------
        resolution : float, optional
            Motion-check step in rad (OMPL checks a motion every ``resolution`` of joint-space
            distance); default: MoveIt's, :data:`MOVEIT_SEGMENT_FRACTION` of the space's maximum extent.
        timeout : float
            Solve time limit (s).
        simplify_s : float
            Time limit of ``simplify`` (s); 0 skips it.

        Returns
        -------
        path : ndarray (V, nv) or None
            The simplified path's states (linear in joint space between them), None if unsolved.
        seconds : float
            Setup + solve + simplify (wall).
        info : dict
        """
        import pinocchio as pin
        from ompl import base as ob
        from ompl import geometric as og

        t0 = time.perf_counter()
        robot, model, data, gm, gd = self.robot, self.model, self.data, self.gmodel, self.gdata
        nv = model.nv
        space = ob.RealVectorStateSpace(nv)
        bounds = ob.RealVectorBounds(nv)
        for i in range(nv):
            bounds.setLow(i, float(robot.lower[i]))
            bounds.setHigh(i, float(robot.upper[i]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        buf = np.empty(nv)
        same = model.nq == nv

        def valid(state):
            for i in range(nv):
                buf[i] = state[i]
            return not pin.computeCollisions(model, data, gm, gd, buf if same else robot.configuration(buf), True)

        si.setStateValidityChecker(valid)
        extent = space.getMaximumExtent()
        fraction = MOVEIT_SEGMENT_FRACTION if resolution is None else float(resolution) / extent
        si.setStateValidityCheckingResolution(fraction)
        si.setup()
        start, goal = space.allocState(), space.allocState()
        for i in range(nv):
            start[i], goal[i] = float(q_start[i]), float(q_goal[i])
        pdef = ob.ProblemDefinition(si)
        pdef.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        solved = planner.solve(timeout)
        t_solve = time.perf_counter() - t0
        info = dict(status=str(solved), solve_s=t_solve, resolution_rad=fraction * extent)
        if not (solved and pdef.hasExactSolution()):
            return None, time.perf_counter() - t0, info
        path = pdef.getSolutionPath()
        info["raw_states"] = path.getStateCount()
        if simplify_s > 0:
            og.PathSimplifier(si).simplify(path, float(simplify_s))
        V = np.array([[path.getState(k)[i] for i in range(nv)] for k in range(path.getStateCount())])
        info["simplified_states"] = len(V)
        return V, time.perf_counter() - t0, info


class SelfChecker:
    """An independent self-collision check that shares no code with :mod:`lfdpso_pin.world.self_collision`.

    Pinocchio + Coal on the robot's own collision model (its shapes as they are): every pair
    (``addAllCollisionPairs``) minus the SRDF's disabled pairs (``pin.removeCollisionPairs``); without an SRDF,
    minus adjacent links (a parent and a child joint) and the pairs in contact at ``q_ref``. A path is checked
    with ``pin.computeCollisions`` at its waypoints and ``substeps`` linear sub-steps per segment (the issue asks
    for >= 10).
    """

    def __init__(self, robot, srdf=None, substeps: int = 20):
        import pinocchio as pin

        self.pin, self.robot, self.model, self.substeps = pin, robot, robot.model, int(substeps)
        self.gm = robot.collision_model.copy()
        self.gm.removeAllCollisionPairs()
        self.gm.addAllCollisionPairs()
        srdf = srdf or robot.srdf
        self.data = self.model.createData()
        if srdf:
            pin.removeCollisionPairs(self.model, self.gm, str(srdf), False)
        else:
            go, parents = self.gm.geometryObjects, self.model.parents
            gd = self.gm.createData()
            pin.computeCollisions(self.model, self.data, self.gm, gd, robot.configuration(robot.q_ref), False)
            drop = [
                (cp.first, cp.second)
                for cp, r in zip(self.gm.collisionPairs, gd.collisionResults)
                if r.isCollision()
                or parents[go[cp.first].parentJoint] == go[cp.second].parentJoint
                or parents[go[cp.second].parentJoint] == go[cp.first].parentJoint
            ]
            for a, b in drop:
                self.gm.removeCollisionPair(pin.CollisionPair(a, b))
        self.gd = self.gm.createData()

    def hits(self, Q) -> int:
        """How many of the path's checked configurations (waypoints and sub-steps) are in self-collision."""
        Q = np.asarray(self.robot.angles(np.asarray(Q, dtype=float)), dtype=float)
        s = np.arange(self.substeps) / self.substeps
        dense = (Q[:-1, None] + s[None, :, None] * (Q[1:] - Q[:-1])[:, None]).reshape(-1, Q.shape[1])
        conf = self.robot.configuration(np.vstack([dense, Q[-1:]]))
        cc, m, d, gm, gd = self.pin.computeCollisions, self.model, self.data, self.gm, self.gd
        return int(sum(bool(cc(m, d, gm, gd, q, True)) for q in conf))
