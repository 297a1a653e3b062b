"""lfdpso_pin: learning from demonstration, adapted around obstacles by particle swarms.

Demonstrations -> DMPs -> generalization (MPG/RTG) -> LfD trajectory -> swarm over
modifications -> plan -> viewer, on Pinocchio models with Coal distances.
"""

from .demonstrations import Demonstrations, load_demonstrations, make_demonstrations, min_jerk, paper_time
from .dmp import DMP
from .errors import (
    ExtrapolationWarning,
    IKNotConvergedError,
    InfeasibleError,
    LfdPsoError,
    PredictionWarning,
    RobotLoadError,
    UnreachableError,
)
from .generalization import MPG, RTG
from .goals import ConfigurationGoal
from .obstacles import Box, Capsule, Cone, Cylinder, Mesh, PointCloud, Sphere
from .planner import LfdPsoPlanner
from .plans import Plan
from .robot import Robot, example_robot_data_dir, load_robot
from .scene import load_scene, save_scene
from .swarm import PSO, GaussianSwarm

__version__ = "0.1.0"

__all__ = [
    "Robot",
    "load_robot",
    "Demonstrations",
    "load_demonstrations",
    "make_demonstrations",
    "min_jerk",
    "paper_time",
    "DMP",
    "MPG",
    "RTG",
    "PSO",
    "GaussianSwarm",
    "LfdPsoPlanner",
    "Plan",
    "ConfigurationGoal",
    "LfdPsoError",
    "UnreachableError",
    "InfeasibleError",
    "RobotLoadError",
    "ExtrapolationWarning",
    "PredictionWarning",
    "IKNotConvergedError",
    "example_robot_data_dir",
    "Sphere",
    "Box",
    "Capsule",
    "Cylinder",
    "Cone",
    "Mesh",
    "PointCloud",
    "load_scene",
    "save_scene",
]
