"""Settings -> robot -> generalizer -> planner -> plan: :func:`plan_from_settings`, the one path of
``lfdpso-pin plan`` and ``lfdpso-pin batch``.

The robot (:func:`build_robot`), the generalizer (learned from the robot's demonstrations, or a model
file) and the obstacles of a request are built here, shared by the CLI and the batch workers (which
cannot import the CLI); :class:`Builds` keeps them for reuse across the problems of a worker.

Private module: the public face is :mod:`lfdpso_pin.batch` (and :mod:`lfdpso_pin.app.settings`).
"""

from __future__ import annotations

import copy
import hashlib
import os
import tempfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

from ..errors import LfdPsoError
from .checks import _locks
from .inputs import SCENE_FILES, input_digests, read_inputs, robot_file_digests, scene_file_digests


# Moved from cli.py (issue #12): the batch workers build robots and generalizers as the CLI does. `args` is the
# parsed command line or a PlanSettings (same attribute names).
def build_robot(args):
    """The robot of ``--robot`` / ``--ee-frame`` / ``--package-dir`` / ``--srdf`` / ``--collision`` / ``--lock``
    (shared by every command that loads one), with the limits of ``--joint-limits FILE`` when given."""
    robot = _build_robot(args)
    limits = getattr(args, "joint_limits", None)
    if limits:
        robot.limits = robot.limits.with_yaml(limits)
    return robot


def _build_robot(args):
    """The robot of ``--robot`` / ``--ee-frame`` / ``--package-dir`` / ``--srdf`` / ``--collision`` / ``--lock``."""
    from ..world.robot import ROBOT_NAMES, Robot, load_robot

    spec, ee_frame = args.robot, getattr(args, "ee_frame", None)
    package_dirs = getattr(args, "package_dir", None) or []
    collision = getattr(args, "collision", None)
    lock = getattr(args, "lock", None)
    locked = dict(_locks("--lock", lock)) if lock else None
    for d in package_dirs:
        if not Path(d).is_dir():
            raise LfdPsoError(f"--package-dir {d}: not a folder")
    home, srdf = getattr(args, "home", None), getattr(args, "srdf", None)
    if spec in ROBOT_NAMES:
        if srdf is not None:  # refused, not silently ignored
            raise LfdPsoError(f"--robot {spec} is a preset with its own SRDF: --srdf is for a URDF path")
        robot = load_robot(spec, collision=collision, locked_joints=locked)
        if package_dirs:
            raise LfdPsoError(f"--robot {spec} is a preset: --package-dir is for a URDF path")
        if home is not None:  # a preset's home goes with its demonstration grid
            raise LfdPsoError(f"--robot {spec} is a preset with its own home: --home is for a URDF path")
        if ee_frame and ee_frame != robot.ee_frame:  # refused, not silently ignored
            raise LfdPsoError(f"--ee-frame is for URDF robots; {spec}'s end effector is {robot.ee_frame!r}")
        return robot
    if Path(spec).is_dir():
        raise LfdPsoError(f"--robot {spec} is a folder, not a URDF file")
    if spec.endswith(".urdf") or Path(spec).exists():
        if not ee_frame:
            raise LfdPsoError("a URDF robot needs --ee-frame NAME")
        if collision is not None:
            raise LfdPsoError("--collision chooses a preset's collision model; a URDF robot has its own")
        try:
            return Robot.from_urdf(
                spec, ee_frame, package_dirs=package_dirs or None, locked_joints=locked, q_ref=home, srdf=srdf
            )
        except LfdPsoError as exc:
            # The robot checks its home under its own name, q_ref: the user gave --home (#34.6).
            if home is None or not str(exc).startswith("q_ref"):
                raise
            raise type(exc)(str(exc).replace("q_ref", "--home")) from None
    return load_robot(spec)  # raises the unknown-name error


def _goals(robot, query, half_width: float):
    """The preset's goal grid, or for any other robot a 3 x 5 x 5 grid around the query.

    Returns ``(goals, auto)``: ``auto`` tells that the grid was generated around the query.
    """
    from ..learning.demonstrations import goal_grid

    try:
        return goal_grid(robot), False
    except LfdPsoError:
        pass
    q = np.asarray(query, dtype=float)
    h = half_width
    g = np.stack(
        np.meshgrid(
            q[0] + np.linspace(-h, h, 3), q[1] + np.linspace(-h, h, 5), q[2] + np.linspace(-h, h, 5), indexing="ij"
        ),
        -1,
    )
    return g.reshape(-1, 3), True


def learn(robot, method: str = "mpg", goals=None):
    """Demonstrations on the robot's grid, then the fitted generalizer (MPG or RTG)."""
    from ..learning.demonstrations import make_demonstrations
    from ..learning.generalization import MPG, RTG

    demos = make_demonstrations(robot, goals)
    cls = {"mpg": MPG, "rtg": RTG}[method]
    return cls().fit(demos.queries, demos), demos


def _learn_cli(robot, args, query, learn=learn):
    """:func:`learn` on the robot's goals; an unreachable point of an auto-generated grid says so."""
    from ..errors import UnreachableError

    goals, auto = _goals(robot, query, args.grid_half_width)
    try:
        return learn(robot, args.method, goals)
    except UnreachableError as exc:
        if not auto:
            raise
        raise type(exc)(
            f"{exc}. It is a point of the demonstration grid generated around --query (3 x 5 x 5 goals, "
            f"+-{args.grid_half_width:g} m), since {robot.name!r} is not a preset with its own grid: use a smaller "
            "--grid-half-width, or learn from your own demonstrations (--model)"
        ) from None


def load_model(path, robot):
    """A model written by ``lfdpso-pin fit`` (or ``MPG.save``), refused if fitted on another robot."""
    from ..learning.demonstrations import dof_names
    from ..learning.generalization import MPG

    model = MPG.load(path)
    try:
        model.check_joint_names(dof_names(robot), robot.ee_frame)
        model.check_locked_joints(robot.locked_joints)
    except LfdPsoError as exc:
        raise LfdPsoError(f"{path}: {exc} ({robot.name})") from None
    return model


def scene_obstacles(settings, scene: list | None = None, robot=None) -> list:
    """The sphere rows and every scene file's obstacles of the settings, read and checked.

    ``scene``: the obstacles of the scene files, read already (:func:`scene_file_obstacles`).
    """
    from ..world.obstacles import as_obstacles

    obstacles = as_obstacles(np.array(settings.obstacles).reshape(-1, 4))
    return obstacles + (scene_file_obstacles(settings, robot) if scene is None else list(scene))


def allowed_collisions(settings, robot, obstacles) -> list:
    """The (link, object) pairs allowed to touch: ``settings.allow`` and the scene files' matrices."""
    from ..world.moveit import load_allowed_collisions

    pairs = []
    for entry in settings.allow or ():
        link, sep, obj = str(entry).partition(":")
        if not sep or not link or not obj:
            raise LfdPsoError(f"--allow {entry!r}: give LINK:OBJECT, e.g. --allow panda_link0:table")
        pairs.append((link, obj))
    for path in settings.scene or ():
        pairs += load_allowed_collisions(path, robot, obstacles)
    return pairs


def attached_objects(settings, robot):
    """``robot`` with the scene files' attached objects (MoveIt's ``attached_collision_objects``) attached."""
    from ..world.moveit import attach_scene_objects

    for path in settings.scene or ():
        robot = attach_scene_objects(path, robot, settings.start)
    return robot


def scene_file_obstacles(settings, robot=None) -> list:
    """The obstacles of the settings' scene files, read and checked (the sphere rows left out)."""
    from ..world.scene import load_scene

    return [o for path in settings.scene or () for o in load_scene(path, robot=robot, start=settings.start)]


def _load_model(content: bytes, name: str, robot):
    """:func:`load_model` of a file's bytes (the batch ships the content, not the path)."""
    # The loader reads a path: the bytes go through a private temporary file (never unpickled).
    fd, tmp = tempfile.mkstemp(suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(content)
        try:
            return load_model(tmp, robot)
        except LfdPsoError as exc:
            raise LfdPsoError(str(exc).replace(tmp, name)) from None
    finally:
        os.unlink(tmp)


class _Deferred:
    """Placeholder generalizer while the planner's settings are validated."""

    def predict(self, query):  # pragma: no cover - replaced before use
        raise RuntimeError("generalizer not fitted")


# ---------------------------------------------------------------------- builds
class Builds:
    """Robots and generalizers built by :func:`plan_from_settings`, reused when ``keep > 0``.

    Keys are the settings they depend on (for a generalizer: the robot's settings and the
    demonstration goals, or the model file's digest). ``counts`` holds how many of each kind were
    built. A cache serves one thread: Pinocchio ``Data`` must not be shared between threads.
    """

    def __init__(self, keep: int = 0):
        self.keep = keep
        self.items: OrderedDict = OrderedDict()
        self.counts = {"robot": 0, "model": 0}

    def get(self, kind: str, key, build):
        """The cached object of ``(kind, key)``, or a new one from ``build()`` (counted)."""
        k = (kind, key)
        if k in self.items:
            self.items.move_to_end(k)
            return self.items[k]
        obj = build()
        self.counts[kind] += 1
        if self.keep:
            self.items[k] = obj
            while len(self.items) > self.keep:  # bounded: many URDF queries each have their own grid
                self.items.popitem(last=False)
        return obj


def settings_goal(settings, robot):
    """The checked :class:`lfdpso_pin.goals.Goal` of the settings; a position or pose goal without an IK
    solution within the limits (:meth:`lfdpso_pin.Robot.ik_solutions`) raises UnreachableError here, before
    learning (exact from a closed form; from the numerical search, IKNotFoundError says what was searched)."""
    from ..world.goals import ConfigurationGoal, as_goal, pose_from_xyzquat

    if settings.goal_config is not None:
        goal = as_goal(ConfigurationGoal(settings.goal_config), robot)
    elif settings.goal_pose is not None:
        goal = as_goal(pose_from_xyzquat(settings.goal_pose, "goal_pose"), robot)
    else:
        goal = as_goal(settings.query, robot)
    start = robot.q_ref if settings.start is None else robot.check_q(settings.start, "start")
    if goal.kind != "configuration":
        target = goal.placement if goal.kind == "pose" else goal.position
        tol_p, tol_r = settings.position_tol, settings.orientation_tol
        robot.ik_solutions(target, start, tol=1e-3 * tol_p, orientation_weight=tol_p / tol_r).raise_if_empty(
            robot.name, f"the goal {goal.describe()}"
        )
    return goal


def _generalizer(settings, robot, robot_key, inputs, builds, learn, position):
    if "model" in inputs:
        digest = hashlib.sha256(inputs["model"]).hexdigest()
        build = lambda: _load_model(inputs["model"], settings.model, robot)  # checked against the robot
        return builds.get("model", (robot_key, digest), build)
    goals, _ = _goals(robot, position, settings.grid_half_width)
    key = (robot_key, settings.method, hashlib.sha256(goals.tobytes()).hexdigest())
    return builds.get("model", key, lambda: _learn_cli(robot, settings, np.array(position), learn)[0])


def plan_from_settings(
    settings,
    *,
    inputs: dict[str, bytes] | None = None,
    obstacles: list | None = None,
    builds: Builds | None = None,
    progress: bool = False,
    learn=learn,
):
    """Settings -> robot -> planner -> plan: the one path of ``lfdpso-pin plan`` and ``lfdpso-pin batch``.

    Parameters
    ----------
    settings : PlanSettings
    inputs : dict of bytes, optional
        Contents of the input files (see :func:`read_inputs`); read from disk when omitted.
    obstacles : list, optional
        :func:`scene_obstacles` of the settings, when read already (the batch client reads scenes).
    builds : Builds, optional
        Reuse robots and generalizers across calls (one per worker in a batch); ``builds.counts``
        tells how many were built.
    progress : bool
        A tqdm bar over the swarm's iterations.
    learn : callable
        ``learn(robot, method, goals) -> (generalizer, demos)`` when no model file is given.

    Returns
    -------
    Plan
        ``plan.report.settings`` holds ``settings.to_dict()`` and ``plan.report.inputs_sha256``
        the input files' digests. ``plan.robot`` is the robot.
    """
    from dataclasses import replace

    from ..planning.planner import LfdPsoPlanner

    inputs = read_inputs(settings) if inputs is None else inputs
    builds = builds or Builds()
    r = settings.group("robot")
    robot, robot_files = _robot(settings, tuple(sorted(r.items())), builds)
    # The generalizer learned from a robot's demonstrations depends on its files too.
    robot_key = (tuple(sorted(r.items())), tuple(sorted(robot_files.items())))
    goal = settings_goal(settings, robot)  # checked, and its position or pose reachable, before learning
    if obstacles is None:
        obstacles = scene_obstacles(settings, robot=robot)
        scene_files = scene_file_digests(obstacles)
    else:
        scene_files = inputs.get(SCENE_FILES) or scene_file_digests(obstacles)
    robot = attached_objects(settings, robot)  # a new robot when a scene file holds a grasped object
    allowed = allowed_collisions(settings, robot, obstacles)
    planner = LfdPsoPlanner(
        robot,
        _Deferred(),
        obstacles,
        **settings.group("planner"),
        **({"allowed_collisions": allowed} if allowed else {}),
    )
    # A start or configuration goal in self-collision is refused before the demonstrations are learned.
    planner._problems.check_self(goal, robot.q_ref if settings.start is None else robot.check_q(settings.start))
    copy.copy(planner.optimizer).seed = settings.seed  # the seed is validated on assignment
    # Settings are checked (above) before the demonstrations are learned (below).
    planner = planner._with_generalizer(_generalizer(settings, robot, robot_key, inputs, builds, learn, goal.position))
    plan = planner.plan(
        goal,
        start=settings.start,
        seed=settings.seed,
        progress=progress,
        velocity_scale=settings.velocity_scale,
        acceleration_scale=settings.acceleration_scale,
    )
    # Every file the plan depends on, with its digest: a resumed batch plans again when one changed.
    digests = {**input_digests(inputs), "files": {**scene_files, **robot_files}}
    plan.report = replace(plan.report, settings=settings.to_dict(), inputs_sha256=digests)
    return plan


def _robot(settings, key, builds):
    """The robot of the settings and its files' digests; built again when a file changed since it was built."""

    def build():
        robot = build_robot(settings)
        return robot, robot_file_digests(robot, settings)

    robot, files = builds.get("robot", key, build)
    if files and robot_file_digests(robot, settings) != files:  # stale: the URDF or a mesh changed on disk
        builds.items.pop(("robot", key), None)
        robot, files = builds.get("robot", key, build)
    return robot, files
