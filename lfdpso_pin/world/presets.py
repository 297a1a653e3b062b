"""The arms known by name (:func:`lfdpso_pin.world.robot.load_robot`): where their files are and how they are loaded.

Data only: which URDF, SRDF and end-effector frame, which joints are locked, the reference configuration
and the collision models of each preset. :mod:`lfdpso_pin.world.robot` loads them (and re-exports the
public names, their old path).
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ROBOT_NAMES", "COLLISION_MODELS", "PAPER_ARM_URDF", "PAPER_HOME"]

#: The paper arm's URDF. The file lives in the repository's top-level ``urdf/`` folder, which the
#: build maps into the package as ``lfdpso_pin.urdf`` (see ``pyproject.toml``), so that a wheel
#: carries it and ``importlib.resources`` finds it in any install, editable or not.
PAPER_ARM_URDF = Path(str(importlib.resources.files("lfdpso_pin.urdf") / "paper_arm.urdf"))

#: Home of the paper arm, (q1, q2, q3) in rad. The paper does not give it. Its end effector sits
#: behind and below the base, at (6.6, 0.9, -16.0) cm, on the far side of both obstacles of
#: section 3.1 (2.9 cm and more clear of them), so that the reaching motion to the query
#: (12, -4, 4) cm swings the yaw joint through the obstacle at (15, -1, -5) cm, r 4 cm, as in
#: Fig. 4 (9 waypoints inside it, up to 2.6 cm deep), and clips the one at (10, -2, -14) cm
#: (2 waypoints). The elbow is bent (0.75 rad) rather than near full extension: from a stretched
#: home, any outward detour of the end effector near the start is out of reach, and IK cannot
#: follow a Cartesian adaptation there.
PAPER_HOME = (2.75, -0.4, 0.75)


@dataclass(frozen=True)
class _Preset:
    urdf: str  # relative to example-robot-data/robots, or "paper" for the bundled URDF
    ee_frame: str
    srdf: str | None = None
    locked_joints: tuple[str, ...] = ()
    q_ref: tuple[float, ...] | None = None  # None: the SRDF's "default" state, else zeros
    convex_hulls: bool = False
    collision: str = "primitive"  # what `urdf`'s collision shapes are
    mesh_urdf: str | None = None  # another URDF of the same robot with mesh collision shapes


_PRESETS = {
    "paper-arm": _Preset(
        urdf="paper",
        ee_frame="end_effector",
        q_ref=PAPER_HOME,
    ),
    "panda": _Preset(
        urdf="panda_description/urdf/panda_collision.urdf",
        ee_frame="panda_hand_tcp",
        srdf="panda_description/srdf/panda.srdf",
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        mesh_urdf="panda_description/urdf/panda.urdf",
    ),
    "ur5": _Preset(
        urdf="ur_description/urdf/ur5_robot.urdf",
        ee_frame="tool0",
        srdf="ur_description/srdf/ur5.srdf",
        q_ref=(0.0, -1.7, 1.7, -1.57, -1.57, 0.0),
        convex_hulls=True,
        collision="mesh",
    ),
}
ROBOT_NAMES = tuple(_PRESETS)
#: Collision models of the presets (``load_robot(name, collision=...)``), the first the default.
COLLISION_MODELS = {name: (p.collision,) + (("mesh",) if p.mesh_urdf else ()) for name, p in _PRESETS.items()}
