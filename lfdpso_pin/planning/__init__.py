"""Planning: the planner (LfD, swarm, polish, search, verdict), plans and their files, the online planner
for moving obstacles, its space-time checks, and the simulated clock that runs it."""

from .planner import LfdPsoPlanner
from .plans import Plan
from .reactive import Motion, ReactivePlanner
from .report import PlanReport
from .sim import simulate

__all__ = ["LfdPsoPlanner", "Plan", "PlanReport", "ReactivePlanner", "Motion", "simulate"]
