"""The world the arm moves in: the robot and its inverse kinematics, goals, obstacles, scene files and
MoveIt import, the collision scene with its path checks, and the arm's self-collision (Pinocchio kinematics,
Coal distances)."""

from .collision import CollisionScene, interpolate_path
from .goals import ConfigurationGoal
from .ik import DampedLeastSquaresIK, IKSolver
from .moveit import load_planning_scene, load_request
from .obstacles import Box, Capsule, Cone, Cylinder, Mesh, PointCloud, Sphere
from .robot import Robot, example_robot_data_dir, load_robot
from .scene import load_scene, random_scene, save_scene
from .self_collision import SelfCollision

__all__ = [
    "Robot",
    "load_robot",
    "IKSolver",
    "DampedLeastSquaresIK",
    "example_robot_data_dir",
    "ConfigurationGoal",
    "Sphere",
    "Box",
    "Capsule",
    "Cylinder",
    "Cone",
    "Mesh",
    "PointCloud",
    "CollisionScene",
    "SelfCollision",
    "interpolate_path",
    "load_scene",
    "save_scene",
    "random_scene",
    "load_planning_scene",
    "load_request",
]
