"""A robot's joint speed limits: velocities from the URDF, accelerations (and jerks) from a MoveIt joint_limits.yaml.

:class:`KinematicLimits` is immutable (read-only arrays): a plan's report and a retimed motion refer to the
limits they were checked against, and nothing can change those afterwards. A robot carries one
(:attr:`lfdpso_pin.Robot.limits`): velocities from Pinocchio's ``model.velocityLimit`` (the URDF's
``<limit velocity=...>``), accelerations and jerks from a MoveIt ``joint_limits.yaml``
(:meth:`KinematicLimits.with_yaml`), and where neither gives an acceleration,
:data:`DEFAULT_ACCELERATION` (MoveIt's own default), recorded in :attr:`KinematicLimits.defaulted`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._base.io import read_yaml
from ..errors import LfdPsoError

__all__ = ["KinematicLimits", "DEFAULT_ACCELERATION", "DEFAULT_VELOCITY", "check_scale"]

#: Acceleration limit (rad/s^2 or m/s^2) of a joint whose limits give none: MoveIt's default for the
#: same case (``DEFAULT_ACCEL_MAX = 1.0`` in moveit_core's iterative_time_parameterization.cpp), so that a
#: robot without a MoveIt configuration is timed as MoveIt would time it.
DEFAULT_ACCELERATION = 1.0
#: Velocity limit of a joint whose URDF gives none (``velocity="0"`` or absent): MoveIt's ``DEFAULT_VEL_MAX``.
DEFAULT_VELOCITY = 1.0


def check_scale(value, name: str) -> float:
    """A MoveIt scaling factor: a finite number in (0, 1], else a one-line :class:`LfdPsoError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{name} must be a number in (0, 1], got {value!r}") from None
    if isinstance(value, bool) or not (0.0 < v <= 1.0):
        raise LfdPsoError(f"{name} must be in (0, 1] (a fraction of the robot's limits), got {value!r}")
    return v


def _positive(a, what: str, names) -> np.ndarray:
    a = np.array(a, dtype=float).reshape(-1)
    if a.shape != (len(names),):
        raise LfdPsoError(f"{what} must have {len(names)} entries (one per joint), got {a.size}")
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise LfdPsoError(f"{what} of joint {names[j]!r} must be a finite number > 0, got {a[j]!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class KinematicLimits:
    """Per-joint velocity, acceleration and (optional) jerk limits, SI units, one entry per joint (nv).

    Parameters
    ----------
    names : sequence of str
        The joints, in the model's velocity order.
    velocity, acceleration : array_like, (nv,)
        Finite, > 0 (rad/s, rad/s^2; m/s, m/s^2 for prismatic joints).
    jerk : array_like (nv,), optional
        Finite, > 0 where known, NaN where not. Recorded and reported; not enforced by the retiming
        (MoveIt's time parameterizations, TOTG and its predecessors, do not enforce it either).
    defaulted : sequence of bool, optional
        The joints whose acceleration is :data:`DEFAULT_ACCELERATION` (no source gave one).
    source : str
        Where the values come from, for reports.
    """

    names: tuple
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray | None = None
    defaulted: tuple = ()
    source: str = ""

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        if not names:
            raise LfdPsoError("limits need at least one joint")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "velocity", _positive(self.velocity, "velocity limit", names))
        object.__setattr__(self, "acceleration", _positive(self.acceleration, "acceleration limit", names))
        jerk = np.full(len(names), np.nan) if self.jerk is None else np.array(self.jerk, dtype=float).reshape(-1)
        if jerk.shape != (len(names),) or np.any(jerk[~np.isnan(jerk)] <= 0) or np.isinf(jerk).any():
            raise LfdPsoError(f"jerk limits must be {len(names)} finite numbers > 0 (NaN: unknown), got {jerk}")
        jerk.setflags(write=False)
        object.__setattr__(self, "jerk", jerk)
        d = tuple(bool(x) for x in self.defaulted) or (False,) * len(names)
        if len(d) != len(names):
            raise LfdPsoError(f"defaulted must have {len(names)} entries, got {len(d)}")
        object.__setattr__(self, "defaulted", d)

    @property
    def n(self) -> int:
        return len(self.names)

    @classmethod
    def from_model(cls, model) -> KinematicLimits:
        """Velocities of a Pinocchio model (``model.velocityLimit``, the URDF's), accelerations defaulted.

        A joint whose URDF gives no velocity (0) gets :data:`DEFAULT_VELOCITY`, as in MoveIt.
        """
        names = [model.names[j] for j in range(1, model.njoints) for _ in range(model.nvs[j])]
        v = np.array(model.velocityLimit, dtype=float)
        v = np.where(np.isfinite(v) & (v > 0), v, DEFAULT_VELOCITY)
        return cls(
            names,
            v,
            np.full(len(names), DEFAULT_ACCELERATION),
            defaulted=(True,) * len(names),
            source=f"URDF velocities; accelerations defaulted to {DEFAULT_ACCELERATION:g} (MoveIt's default)",
        )

    def with_values(self, source: str, *, velocity=None, acceleration=None, jerk=None) -> KinematicLimits:
        """A copy with some joints' values replaced: each argument maps joint names to values."""
        v, a, j = self.velocity.copy(), self.acceleration.copy(), self.jerk.copy()
        d = list(self.defaulted)
        for table, arr, kind in ((velocity, v, "velocity"), (acceleration, a, "acceleration"), (jerk, j, "jerk")):
            for name, value in (table or {}).items():
                if name not in self.names:
                    raise LfdPsoError(f"{source}: {kind} limit for {name!r}, which is not a joint of the robot")
                arr[self.names.index(name)] = value
                if kind == "acceleration":
                    d[self.names.index(name)] = False
        return KinematicLimits(self.names, v, a, j, tuple(d), source)

    def with_yaml(self, path) -> KinematicLimits:
        """These limits overridden by a MoveIt ``joint_limits.yaml``.

        Reads ``joint_limits: {JOINT: {has_velocity_limits, max_velocity, has_acceleration_limits,
        max_acceleration, has_jerk_limits, max_jerk}}``, at the top level or under
        ``robot_description_planning`` (MoveIt 2's layout). A value counts only where its ``has_*`` flag
        is true, as in MoveIt; a joint the file does not name, or names without an acceleration, keeps
        its value (for accelerations: :data:`DEFAULT_ACCELERATION`, reported). Joints of the file that
        the robot does not have (a gripper's fingers) are ignored.

        Raises
        ------
        LfdPsoError
            One line: a missing or unreadable file, YAML that is not this layout, a value that is not a
            finite number > 0.
        """
        path = Path(path)
        data = read_yaml(path, "joint limits")
        if isinstance(data, dict) and isinstance(data.get("robot_description_planning"), dict):
            data = data["robot_description_planning"]
        table = data.get("joint_limits") if isinstance(data, dict) else None
        if not isinstance(table, dict):
            raise LfdPsoError(f"{path}: not a MoveIt joint_limits.yaml (no 'joint_limits' mapping of joints)")
        out = {"velocity": {}, "acceleration": {}, "jerk": {}}
        for name, entry in table.items():
            if not isinstance(entry, dict):
                raise LfdPsoError(f"{path}: joint_limits.{name} must be a mapping, got {type(entry).__name__}")
            if str(name) not in self.names:
                continue
            for kind in out:
                flag = entry.get(f"has_{kind}_limits", False)
                if not isinstance(flag, bool):
                    raise LfdPsoError(f"{path}: joint_limits.{name}.has_{kind}_limits must be true or false")
                if not flag:
                    continue
                value = entry.get(f"max_{kind}")
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
                if not ok or value <= 0:
                    raise LfdPsoError(
                        f"{path}: joint_limits.{name}.max_{kind} must be a finite number > 0 "
                        f"(has_{kind}_limits is true), got {value!r}"
                    )
                out[kind][str(name)] = float(value)
        return self.with_values(f"{path.name}", **out)

    def scaled(self, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """``(velocity, acceleration)`` times MoveIt's scaling factors, each checked in (0, 1]."""
        vs = check_scale(velocity_scale, "velocity_scale")
        a_s = check_scale(acceleration_scale, "acceleration_scale")
        return self.velocity * vs, self.acceleration * a_s

    def to_dict(self) -> dict:
        """JSON-native: per joint its limits, and where they came from."""
        return {
            "source": self.source,
            "joints": {
                n: {
                    "max_velocity": float(self.velocity[i]),
                    "max_acceleration": float(self.acceleration[i]),
                    "acceleration_defaulted": self.defaulted[i],
                    **({} if np.isnan(self.jerk[i]) else {"max_jerk": float(self.jerk[i])}),
                }
                for i, n in enumerate(self.names)
            },
        }

    def __repr__(self) -> str:
        d = sum(self.defaulted)
        return (
            f"KinematicLimits({self.n} joints, velocity {np.round(self.velocity, 4).tolist()}, "
            f"acceleration {np.round(self.acceleration, 4).tolist()}"
            + (f", {d} defaulted to {DEFAULT_ACCELERATION:g}" if d else "")
            + ")"
        )


#: The presets' accelerations (and jerks) from their robots' MoveIt configurations (values read from the
#: files named, rad/s^2 and rad/s^3; velocities stay the URDF's, which those files repeat):
#: - panda: moveit_resources, panda_moveit_config/config/joint_limits.yaml (MoveIt 2's Panda config);
#: - ur5: Universal_Robots_ROS2_Driver, ur_moveit_config/config/joint_limits.yaml (5.0 for every joint,
#:   "chosen conservatively" there, since the arm itself limits torques only).
#: The paper arm has no MoveIt configuration: its accelerations are :data:`DEFAULT_ACCELERATION`.
PRESET_LIMITS = {
    "panda": dict(
        source="MoveIt's panda_moveit_config joint_limits.yaml (moveit_resources)",
        acceleration={
            "panda_joint1": 3.75,
            "panda_joint2": 1.875,
            "panda_joint3": 2.5,
            "panda_joint4": 3.125,
            "panda_joint5": 3.75,
            "panda_joint6": 5.0,
            "panda_joint7": 5.0,
        },
        jerk={f"panda_joint{i}": 500.0 for i in range(1, 8)},
    ),
    "ur5": dict(
        source="ur_moveit_config joint_limits.yaml (Universal_Robots_ROS2_Driver)",
        acceleration=dict.fromkeys(
            (
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint",
            ),
            5.0,
        ),
    ),
}


def preset_limits(name: str, limits: KinematicLimits) -> KinematicLimits:
    """``limits`` (the URDF's) with the preset's MoveIt accelerations; unchanged for a preset without any."""
    p = PRESET_LIMITS.get(name)
    if p is None:
        return limits
    known = {k: v for k, v in p.items() if k != "source"}
    known = {k: {j: x for j, x in table.items() if j in limits.names} for k, table in known.items()}
    return limits.with_values(f"URDF velocities; {p['source']}", **known)
