"""MoveIt motion-plan requests (``moveit_msgs/MotionPlanRequest`` YAML) as joint angles of a robot.

Private: :func:`lfdpso_pin.world.moveit.load_request` is its public face.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import LfdPsoError
from .presets import _PRESETS
from .ros_messages import _STATE_KEYS, _list, _mapping, _number, _read_text, _safe_yaml, _virtual_joint

_REQUEST_KEYS = (
    "workspace_parameters",
    "start_state",
    "goal_constraints",
    "path_constraints",
    "trajectory_constraints",
    "reference_trajectories",
    "pipeline_id",
    "planner_id",
    "group_name",
    "num_planning_attempts",
    "allowed_planning_time",
    "max_velocity_scaling_factor",
    "max_acceleration_scaling_factor",
    "cartesian_speed_end_effector_link",
    "cartesian_speed_limited_link",
    "max_cartesian_speed",
)
_JOINT_STATE_KEYS = ("header", "name", "position", "velocity", "effort")
_CONSTRAINTS_KEYS = (
    "name",
    "joint_constraints",
    "position_constraints",
    "orientation_constraints",
    "visibility_constraints",
)
_JOINT_CONSTRAINT_KEYS = ("joint_name", "position", "tolerance_above", "tolerance_below", "weight")
#: A joint value in a request differing from the robot's lock by more than this is a conflict.
_LOCK_TOLERANCE = 1e-9


class MotionRequest(NamedTuple):
    """Start and goal of a MoveIt motion-plan request, as joint angles (nv,) of a robot."""

    start: np.ndarray
    goal: np.ndarray


def load_request(path, robot) -> MotionRequest:
    """The start state and the goal joint constraints of a ``moveit_msgs/MotionPlanRequest`` YAML file.

    Parameters
    ----------
    path : str or Path
        A request file (MotionBenchMaker's ``request*.yaml``).
    robot : Robot
        The robot the angles are for. Joints of the file that the robot does not move are ignored
        when the robot locks them (:attr:`Robot.locked_joints`: MotionBenchMaker's requests
        give the Panda's fingers 0.065, past example-robot-data's 0.04 limit); any other joint the
        robot lacks is an error.

    Returns
    -------
    MotionRequest
        ``start`` and ``goal`` joint angles (nv,), each checked against the joint limits.

    Raises
    ------
    LfdPsoError
        One line: no start state or goal, a goal with other than joint constraints or with several
        alternatives, a joint missing or unknown, a value outside the limits.
    """
    text, what = _read_text(Path(path), "request")
    content = _safe_yaml(text, what)
    if not isinstance(content, dict) or "goal_constraints" not in content:
        raise LfdPsoError(f"{what}: not a MoveIt motion-plan request (no goal_constraints)")
    _mapping(content, what, _REQUEST_KEYS)
    state = _mapping(content.get("start_state"), f"{what}: start_state", _STATE_KEYS)
    placement, _ = _virtual_joint(state, f"{what}: start_state")
    if not placement.isIdentity(1e-12):
        raise LfdPsoError(
            f"{what}: start_state.multi_dof_joint_state moves the robot's base; it is not read from a request: "
            "place the robot in the scene file's robot_state"
        )
    state = _mapping(state.get("joint_state"), f"{what}: start_state.joint_state", _JOINT_STATE_KEYS)
    names = _list(state.get("name"), f"{what}: start_state.joint_state.name")
    values = _list(state.get("position"), f"{what}: start_state.joint_state.position")
    if not names or len(names) != len(values):
        raise LfdPsoError(
            f"{what}: start_state.joint_state needs as many positions as names, got {len(names)} names "
            f"and {len(values)} positions"
        )
    start = {}
    for name, v in zip(map(str, names), values):
        if name in start:
            raise LfdPsoError(f"{what}: start_state.joint_state names joint {name!r} twice")
        start[name] = v
    start = _angles(robot, start, f"{what}: start_state")
    goals = _list(content.get("goal_constraints"), f"{what}: goal_constraints")
    if len(goals) != 1:
        raise LfdPsoError(f"{what}: {len(goals)} goal_constraints; one (joint constraints) is read")
    goal = _mapping(goals[0], f"{what}: goal_constraints[0]", _CONSTRAINTS_KEYS)
    other = [k for k in ("position_constraints", "orientation_constraints", "visibility_constraints") if goal.get(k)]
    if other:
        raise LfdPsoError(f"{what}: the goal has {other[0]}; only joint_constraints are read")
    joints = {}
    for k, c in enumerate(_list(goal.get("joint_constraints"), f"{what}: goal joint_constraints")):
        c = _mapping(c, f"{what}: goal joint_constraints[{k}]", _JOINT_CONSTRAINT_KEYS)
        if "joint_name" not in c or "position" not in c:
            raise LfdPsoError(f"{what}: goal joint_constraints[{k}] needs joint_name and position")
        name = str(c["joint_name"])
        if name in joints:
            raise LfdPsoError(f"{what}: goal joint_constraints constrain joint {name!r} twice")
        joints[name] = c["position"]
    return MotionRequest(start, _angles(robot, joints, f"{what}: goal"))


def _angles(robot, values: dict, what: str) -> np.ndarray:
    """Joint angles (nv,) of the robot from a name -> value mapping.

    A joint the robot locks may be given only at its lock's value: another value would be dropped,
    and the arm planned in another posture than asked. The exception is a gripper a preset locks
    by default (the Panda's fingers: MotionBenchMaker's requests give them 0.065, past
    example-robot-data's 0.04 limit): it keeps its lock, as MoveIt plans the arm's group alone.
    """
    model = robot.model
    locked = getattr(robot, "locked_joints", {}) or {}
    out = np.empty(robot.nv)
    for j in range(1, model.njoints):
        name = model.names[j]
        if name not in values:
            raise LfdPsoError(f"{what} has no value for joint {name!r}")
        out[model.idx_vs[j]] = _number(values[name], f"{what} joint {name!r}")
    known = set(model.names)
    extra = [n for n in values if n not in known and n not in locked]
    if extra:
        raise LfdPsoError(
            f"{what}: joint {extra[0]!r} is not a joint of {robot.name!r} (nor locked in it); "
            f"its joints: {', '.join(model.names[1:])}"
        )
    grippers = _gripper_joints(robot)
    for name in values:
        if name in locked and name not in grippers:
            v = _number(values[name], f"{what} joint {name!r}")
            if abs(v - locked[name]) > _LOCK_TOLERANCE:
                raise LfdPsoError(
                    f"{what}: joint {name!r} is {v:.6g} in the file but locked at {locked[name]:.6g} in "
                    f"{robot.name!r}; lock it at the file's value (--lock {name}={v:.6g}) or give the lock's"
                )
    return robot.check_q(out, what)


def _gripper_joints(robot) -> set[str]:
    """The joints a :func:`~lfdpso_pin.load_robot` preset locks by default: its gripper's."""
    preset = _PRESETS.get(getattr(robot, "preset", None) or "")
    return set(preset.locked_joints) if preset else set()
