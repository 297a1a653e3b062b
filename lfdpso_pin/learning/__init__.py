"""Learning motions: demonstrations, DMPs (Ude's form), the generalizers MPG and RTG (section 2), the LfD
trajectory to a new goal, the waypoint count, and the model files."""

from .demonstrations import Demonstrations, load_demonstrations, make_demonstrations, min_jerk, paper_time
from .dmp import DMP
from .generalization import MPG, RTG
from .lfd import lfd_trajectory
from .sampling import sample_count

__all__ = [
    "Demonstrations",
    "load_demonstrations",
    "make_demonstrations",
    "min_jerk",
    "paper_time",
    "DMP",
    "MPG",
    "RTG",
    "lfd_trajectory",
    "sample_count",
]
