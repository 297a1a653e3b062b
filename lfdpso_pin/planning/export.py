"""Trajectory files a robot's controller reads: CSV, JSON, and YAML as a ``trajectory_msgs/JointTrajectory``.

Written atomically (:func:`lfdpso_pin._base.io.write_text`). Positions are joint angles (rad; m for
prismatic joints), one column or entry per joint of the robot's velocity order (``nv``: a continuous
joint is one angle, as ROS writes it), velocities and accelerations their time derivatives.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._base.io import write_text
from ..errors import LfdPsoError

__all__ = ["write_trajectory", "SUFFIXES", "time_from_start", "joint_trajectory"]

SUFFIXES = (".csv", ".json", ".yaml", ".yml")


def time_from_start(t: float) -> dict:
    """``{sec, nanosec}`` of a ROS 2 ``builtin_interfaces/Duration`` (nanosec in [0, 1e9))."""
    ns = int(round(float(t) * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_trajectory(names, t, q, qd, qdd) -> dict:
    """A ``trajectory_msgs/JointTrajectory`` as plain data: ``joint_names`` and ``points``."""
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(names),
        "points": [
            {
                "positions": q[i].tolist(),
                "velocities": qd[i].tolist(),
                "accelerations": qdd[i].tolist(),
                "effort": [],
                "time_from_start": time_from_start(t[i]),
            }
            for i in range(len(t))
        ],
    }


def _yaml_floats(row) -> str:
    """A YAML flow sequence of floats that YAML 1.1 (PyYAML) and 1.2 (yaml-cpp, ROS) both read as floats:
    Python's shortest repr, with a mantissa dot where repr has none (``1e-05`` is a string to YAML 1.1)."""
    return "[" + ", ".join(r if "." in r or "e" not in r else r.replace("e", ".0e") for r in map(repr, row)) + "]"


def write_trajectory(path, names, t, q, qd, qdd) -> Path:
    """Write samples ``(t, q, qd, qdd)`` by the file's suffix (:data:`SUFFIXES`); returns the path.

    ``.csv``: a header row ``time`` then ``position/JOINT``, ``velocity/JOINT``, ``acceleration/JOINT``
    for every joint, one row per sample (``%.17g``: the values read back bit for bit). ``.json`` and
    ``.yaml``: a ``trajectory_msgs/JointTrajectory`` (:func:`joint_trajectory`). The writers are
    hand-rolled where the generic ones are slow (PyYAML: ~0.1 s for 400 points): the YAML is plain flow
    sequences, read back by any YAML parser (tests/test_timing.py reads it with PyYAML's safe loader).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise LfdPsoError(f"cannot export to {path}: the suffix must be one of {', '.join(SUFFIXES)}")
    if suffix == ".csv":
        header = ["time"] + [f"{k}/{n}" for k in ("position", "velocity", "acceleration") for n in names]
        table = np.column_stack([t, q, qd, qdd])
        row = ",".join(["%.17g"] * table.shape[1])
        return write_text(path, ",".join(header) + "\n" + "\n".join(row % tuple(r) for r in table.tolist()) + "\n")
    if suffix == ".json":
        return write_text(path, json.dumps(joint_trajectory(names, t, q, qd, qdd)) + "\n")
    lines = ["header:", "  stamp: {sec: 0, nanosec: 0}", "  frame_id: ''", "joint_names: " + json.dumps(list(names))]
    lines.append("points:" if len(t) else "points: []")
    for i in range(len(t)):
        d = time_from_start(t[i])
        lines += [
            "- positions: " + _yaml_floats(q[i].tolist()),
            "  velocities: " + _yaml_floats(qd[i].tolist()),
            "  accelerations: " + _yaml_floats(qdd[i].tolist()),
            "  effort: []",
            f"  time_from_start: {{sec: {d['sec']}, nanosec: {d['nanosec']}}}",
        ]
    return write_text(path, "\n".join(lines) + "\n")
