"""Goals of a planning request: an end-effector position, an end-effector pose, or a configuration.

:meth:`lfdpso_pin.LfdPsoPlanner.plan` takes any of

* a position ``(3,)`` of the end-effector frame, metres (the paper's query);
* a :class:`pinocchio.SE3` placement of the end-effector frame in the world (base) frame, as
  ``robot.model`` defines it (``data.oMf[robot.ee_frame_id]`` after FK);
* a :class:`ConfigurationGoal`: joint angles (nv,) or a Pinocchio configuration (nq,), used as
  given. A bare ``(3,)`` array is always a position, even on a 3-joint arm.

:func:`as_goal` turns any of them into a :class:`Goal`, checked before any work; :meth:`Goal.errors`
measures how far a configuration is from it (position: Euclidean distance, metres; orientation:
the geodesic angle ``|log3(R^T R_goal)|``, radians). Quaternions are written ``x y z w``, as ROS
and Pinocchio's ``SE3ToXYZQUAT`` write them.

Query embedding of a pose
-------------------------
A model fitted on goal poses (``MPG(query_kind="pose")``) takes 6-D queries (:func:`pose_query`):
the position (m), then the rotation vector (rad) of the goal orientation relative to the
demonstrations' mean orientation ``R_ref`` (:func:`mean_rotation`): ``[p, log3(R_ref^T R)]``. Why
this embedding: it is a chart of SO(3) centred on the data, in which distances are geodesic angles
to first order, with no quaternion sign ambiguity and no singularity within pi rad of the mean
(demonstrated grasps span far less). No length scale between metres and radians is needed: the
GPR standardizes every query dimension, so only the spread of the demonstrations sets the weight
of each. A position goal on such a model asks for the mean orientation (rotation vector 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._base.validation import as_array
from ..errors import LfdPsoError

__all__ = ["ConfigurationGoal", "Goal", "as_goal", "pose_query", "mean_rotation", "GOAL_KINDS"]

#: The goal kinds, as ``Goal.kind`` and ``report.goal.target["type"]`` name them.
GOAL_KINDS = ("position", "pose", "configuration")

_GOAL_TYPES = (
    "a position (3,) in metres, a pinocchio.SE3 pose of the end-effector frame, or lfdpso_pin.ConfigurationGoal(q)"
)


@dataclass(frozen=True, eq=False)
class ConfigurationGoal:
    """A goal configuration, reached exactly (the last waypoint of the plan is this configuration).

    Parameters
    ----------
    q : array_like, (nv,) joint angles or (nq,) Pinocchio configuration
        Checked against the robot (shape, finite, joint limits) when planned for.
    """

    q: np.ndarray

    def __post_init__(self):
        q = as_array(self.q, "goal configuration", (None,)).copy()
        q.flags.writeable = False  # a goal does not change under the planner's feet
        object.__setattr__(self, "q", q)

    def __repr__(self) -> str:
        return f"ConfigurationGoal({np.array2string(self.q, precision=4, separator=', ')})"


@dataclass(frozen=True, eq=False)
class Goal:
    """A checked goal (see :func:`as_goal`).

    Attributes
    ----------
    kind : {"position", "pose", "configuration"}
    position : ndarray (3,)
        The end-effector position, metres (a configuration goal: its FK).
    rotation : ndarray (3, 3) or None
        The end-effector orientation of a pose goal (a configuration goal: its FK); None for a
        position goal.
    q : ndarray (nv,) or None
        The joint angles of a configuration goal.
    """

    kind: str
    position: np.ndarray
    rotation: np.ndarray | None = None
    q: np.ndarray | None = None

    @property
    def constrains_orientation(self) -> bool:
        """True for pose and configuration goals: their orientation error is checked."""
        return self.rotation is not None

    @property
    def placement(self) -> pin.SE3:
        """The goal as a ``pinocchio.SE3`` (identity rotation for a position goal)."""
        return pin.SE3(np.eye(3) if self.rotation is None else self.rotation, self.position)

    def errors(self, robot, q) -> tuple[float, float | None]:
        """Position error (m) and orientation error (rad; None for a position goal) of posture ``q``.

        Measured by Pinocchio's FK of ``robot.ee_frame`` (:meth:`Robot.fk_pose`).
        """
        M = robot.fk_pose(q)
        dp = float(np.linalg.norm(M.translation - self.position))
        if self.rotation is None:
            return dp, None
        return dp, float(np.linalg.norm(pin.log3(M.rotation.T @ self.rotation)))

    def to_dict(self) -> dict:
        """JSON-native: ``type``, ``position`` [x, y, z] m, and ``quaternion`` [x, y, z, w] (pose and
        configuration goals) and ``configuration`` (rad, configuration goals)."""
        d = {"type": self.kind, "position": [float(x) for x in self.position]}
        if self.rotation is not None:
            d["quaternion"] = [float(x) for x in pin.SE3ToXYZQUAT(pin.SE3(self.rotation, self.position))[3:]]
        if self.q is not None:
            d["configuration"] = [float(x) for x in self.q]
        return d

    def describe(self) -> str:
        """One line for messages: the kind and the numbers (m; quaternion x y z w; rad)."""
        p = np.array2string(self.position, precision=4, separator=", ")
        if self.kind == "position":
            return f"position {p} m"
        if self.kind == "pose":
            quat = pin.SE3ToXYZQUAT(pin.SE3(self.rotation, self.position))[3:]
            return f"pose {p} m, quaternion (x y z w) {np.array2string(quat, precision=4, separator=', ')}"
        return f"configuration {np.array2string(self.q, precision=4, separator=', ')} rad"


def as_goal(goal, robot) -> Goal:
    """Check a goal and return it as a :class:`Goal` (one line for anything wrong, before any work).

    Parameters
    ----------
    goal : array_like (3,), pinocchio.SE3, ConfigurationGoal or Goal
    robot : Robot
        For a configuration goal: its shape and joint limits, and its FK.

    Raises
    ------
    LfdPsoError
        Not one of the three kinds, NaN or inf, a rotation that is not one (not orthonormal with
        determinant 1, to 1e-6), a configuration of the wrong size or outside the joint limits.
    """
    if isinstance(goal, Goal):
        return goal
    if isinstance(goal, pin.SE3):
        p = as_array(goal.translation, "goal pose translation", (3,)).copy()
        R = as_array(goal.rotation, "goal pose rotation", (3, 3)).copy()
        if not (np.abs(R.T @ R - np.eye(3)).max() <= 1e-6 and np.linalg.det(R) > 0):
            raise LfdPsoError(
                "goal pose rotation is not a rotation matrix (orthonormal, determinant 1, to 1e-6): "
                "build it with pinocchio.SE3(pinocchio.Quaternion(w, x, y, z).normalized().matrix(), p)"
            )
        return Goal("pose", _frozen(p), _frozen(R))
    if isinstance(goal, ConfigurationGoal):
        q = robot.check_q(goal.q, "goal configuration")  # shape (nv or nq), finite, inside the limits
        pose = robot.fk_pose(q)
        return Goal("configuration", _frozen(pose.translation.copy()), _frozen(pose.rotation.copy()), _frozen(q))
    # Anything else is a position: as_array's own message (shape, numeric, NaN), and what else a goal can be.
    try:
        p = as_array(goal, "goal (a position)", (3,))
    except LfdPsoError as exc:
        raise LfdPsoError(f"{exc}; a goal is {_GOAL_TYPES}") from None
    return Goal("position", _frozen(p.copy()))


def goal_from_dict(d: dict, robot) -> Goal:
    """The :class:`Goal` of :meth:`Goal.to_dict` (a loaded plan's ``report.goal.target``)."""
    kind = d.get("type")
    if kind == "configuration":
        return as_goal(ConfigurationGoal(d["configuration"]), robot)
    if kind == "pose":
        return as_goal(pose_from_xyzquat([*d["position"], *d["quaternion"]]), robot)
    if kind == "position":
        return as_goal(d["position"], robot)
    raise LfdPsoError(f"unknown goal type {kind!r}; known: {', '.join(GOAL_KINDS)}")


#: Largest accepted deviation of a quaternion's norm from 1, in every reader (``--goal-pose``,
#: MoveIt scenes and requests). C++ streams print 6 significant digits by default (RViz's
#: ``.scene`` export), which leaves up to ~1e-6 of error in the norm; accepted quaternions are
#: then normalized, as MoveIt does. A larger error is more likely a wrong order or a typo.
QUATERNION_TOLERANCE = 1e-5


def unit_quaternion(xyzw, name: str) -> pin.Quaternion:
    """The quaternion ``x y z w`` (ROS order), normalized; refused unless its norm is within
    :data:`QUATERNION_TOLERANCE` of 1."""
    x, y, z, w = (float(c) for c in xyzw)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        raise LfdPsoError(
            f"{name}: the quaternion (x y z w) [{x:g}, {y:g}, {z:g}, {w:g}] has norm {norm:.6g}, not 1: not a unit "
            f"quaternion (at most {QUATERNION_TOLERANCE:g} from 1)"
        )
    return pin.Quaternion(w / norm, x / norm, y / norm, z / norm)  # pinocchio takes w first


def pose_from_xyzquat(values, name: str = "goal pose") -> pin.SE3:
    """``X Y Z QX QY QZ QW`` (metres; a quaternion x y z w, as ROS writes it) -> ``pinocchio.SE3``.

    The quaternion is normalized; one whose norm is not within :data:`QUATERNION_TOLERANCE` of 1
    is refused (the rule of every reader of the library).
    """
    v = as_array(values, name, (7,))
    return pin.SE3(unit_quaternion(v[3:], name).matrix(), v[:3].copy())


def mean_rotation(rotations) -> np.ndarray:
    """The chordal L2 mean of rotations (M, 3, 3): the rotation closest to their average (SVD)."""
    R = as_array(rotations, "rotations", (None, 3, 3))
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def pose_query(position, rotation, reference: np.ndarray) -> np.ndarray:
    """The 6-D query of a pose: ``[p, log3(reference^T R)]`` (see the module docstring).

    ``rotation`` None (a position goal) gives the reference orientation: rotation vector 0.
    Works on one pose ((3,), (3, 3)) or a batch ((B, 3), (B, 3, 3)).
    """
    p = np.asarray(position, dtype=float)
    if rotation is None:
        return np.concatenate([p, np.zeros(p.shape)], axis=-1)
    R = np.asarray(rotation, dtype=float)
    if R.ndim == 2:
        return np.r_[p, pin.log3(reference.T @ R)]
    return np.hstack([p, np.array([pin.log3(reference.T @ r) for r in R])])


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a
