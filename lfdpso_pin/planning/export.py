"""Trajectory files a robot's controller reads: CSV, JSON, and YAML as a ``trajectory_msgs/JointTrajectory``.

Written atomically (:func:`lfdpso_pin._base.io.write_text`). Positions are joint angles (rad; m for
prismatic joints), one column or entry per joint of the robot's velocity order (``nv``: a continuous
joint is one angle, as ROS writes it), velocities and accelerations their time derivatives.
"""

from __future__ import annotations

import json
import re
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


#: A float's repr whose mantissa has no dot (``1e-05``): YAML 1.1 (PyYAML) reads it as a string.
_NO_DOT = re.compile(r"(?<![.\d])(\d+)(e[+-]\d+)")


def _rows(table: np.ndarray) -> list[str]:
    """Every row as ``a, b, c``: Python's shortest repr of each float (it reads back bit for bit), made by
    one ``str`` of the nested list (C code: PyYAML takes ~0.1 s for 400 points)."""
    text = str(np.asarray(table, dtype=float).tolist())
    return text[2:-2].split("], [") if table.size else []


def write_trajectory(path, names, t, q, qd, qdd) -> Path:
    """Write samples ``(t, q, qd, qdd)`` by the file's suffix (:data:`SUFFIXES`); returns the path.

    ``.csv``: a header row ``time`` then ``position/JOINT``, ``velocity/JOINT``, ``acceleration/JOINT``
    for every joint, one row per sample (``%.17g``: the values read back bit for bit).
    ``.json`` and ``.yaml``: a ``trajectory_msgs/JointTrajectory`` (:func:`joint_trajectory`). The writers are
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
        # exact: 17 significant digits read back bit for bit. One format over the whole table: a format per
        # row costs a third more (the CSV is most of an export's time).
        rows = (",".join(["%.17g"] * table.shape[1]) + "\n") * table.shape[0]
        return write_text(path, ",".join(header) + "\n" + rows % tuple(table.ravel().tolist()))
    if suffix == ".json":
        return write_text(path, json.dumps(joint_trajectory(names, t, q, qd, qdd)) + "\n")
    lines = ["header:", "  stamp: {sec: 0, nanosec: 0}", "  frame_id: ''", "joint_names: " + json.dumps(list(names))]
    lines.append("points:" if len(t) else "points: []")
    columns = ([_NO_DOT.sub(r"\1.0\2", r) for r in _rows(x)] for x in (q, qd, qdd))
    for i, (p, v, a) in enumerate(zip(*columns)):
        d = time_from_start(t[i])
        lines += [
            f"- positions: [{p}]",
            f"  velocities: [{v}]",
            f"  accelerations: [{a}]",
            "  effort: []",
            f"  time_from_start: {{sec: {d['sec']}, nanosec: {d['nanosec']}}}",
        ]
    return write_text(path, "\n".join(lines) + "\n")
