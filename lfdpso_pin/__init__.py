"""lfdpso_pin: learning from demonstration, adapted around obstacles by particle swarms.

Demonstrations -> DMPs -> generalization (MPG/RTG) -> LfD trajectory -> swarm over
modifications -> plan -> viewer, on Pinocchio models with Coal distances.

The package is a folder per concern, upstream first (an import never runs back up):

    errors      the exception classes
    _base/      private helpers: validation, atomic files, memory bounds, BLAS
    world/      the robot, its IK, goals, obstacles, scene files and MoveIt import, the collision scene
    learning/   demonstrations, DMPs, the generalizers MPG and RTG, the LfD trajectory, model files
    optimize/   fitness terms, modifications, swarms, the polish, the global search
    planning/   the planner, plans and their reports, the online planner, the simulator
    viz/        the MeshCat viewer, static pages, the paper's figures
    app/        the command line, batch planning on Dask, settings, the paper's experiment

The public API is flat here. The flat module paths of earlier releases (``lfdpso_pin.reactive``,
``lfdpso_pin.moveit``, ...) are aliases of the same modules (:mod:`lfdpso_pin._aliases`).
"""

from . import _aliases
from .errors import (
    ExtrapolationWarning,
    IKNotConvergedError,
    IKNotFoundError,
    InfeasibleError,
    LfdPsoError,
    PredictionWarning,
    RobotLoadError,
    TimingWarning,
    UnreachableError,
)
from .learning.demonstrations import Demonstrations, load_demonstrations, make_demonstrations, min_jerk, paper_time
from .learning.dmp import DMP
from .learning.generalization import MPG, RTG
from .optimize.swarm import PSO, GaussianSwarm
from .planning.planner import LfdPsoPlanner
from .planning.plans import Plan
from .planning.report import PlanReport
from .world.goals import ConfigurationGoal
from .world.ik import DampedLeastSquaresIK, IKSolver
from .world.ik_numeric import LevenbergMarquardtIK
from .world.limits import KinematicLimits
from .world.obstacles import Box, Capsule, Cone, Cylinder, Mesh, PointCloud, Sphere
from .world.robot import Robot, example_robot_data_dir, load_robot
from .world.scene import load_scene, save_scene
from .world.self_collision import SelfCollision

_aliases.install()

__version__ = "0.1.0"


def __getattr__(name):
    # lfdpso_pin.reactive etc. without an import of its own, as when the modules were flat
    return _aliases.module(name)


__all__ = [
    "Robot",
    "load_robot",
    "IKSolver",
    "DampedLeastSquaresIK",
    "LevenbergMarquardtIK",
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
    "PlanReport",
    "ConfigurationGoal",
    "LfdPsoError",
    "UnreachableError",
    "InfeasibleError",
    "RobotLoadError",
    "ExtrapolationWarning",
    "PredictionWarning",
    "TimingWarning",
    "KinematicLimits",
    "IKNotConvergedError",
    "IKNotFoundError",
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
    "SelfCollision",
]
