"""The planner: LfD trajectory from the generalizer, adapted by a swarm over modifications (Fig. 1)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import LfdPsoError

__all__ = ["Plan"]

_PLAN_ARRAYS = ("t", "q", "ee", "q_lfd", "ee_lfd", "fitness", "obstacles", "query")


@dataclass
class Plan:
    """The result of :meth:`LfdPsoPlanner.plan`.

    Attributes
    ----------
    t : ndarray, (N,)
        Sample times, seconds.
    q : ndarray, (N, nq)
        The adapted joint trajectory.
    ee : ndarray, (N, 3)
        Its end-effector positions (FK of ``q``), metres.
    q_lfd, ee_lfd : ndarray
        The LfD trajectory before adaptation, same shapes.
    fitness : ndarray, (iterations + 1,)
        Best fitness after initialization and after every iteration (Fig. 7).
    obstacles : ndarray, (O, 4)
        Sphere obstacles as rows (x, y, z, radius), metres.
    query : ndarray, (3,)
        The goal point.
    collision_free : bool
        True only if every waypoint and every checked sub-step is clear.
    report : dict
        JSON-serializable details: fitness before/after per term, colliding waypoints, goal
        error, clearances, wall time, settings.
    robot : Robot or None
        The robot the plan is for (not saved; pass it to :meth:`load` to attach it again).
    """

    t: np.ndarray
    q: np.ndarray
    ee: np.ndarray
    q_lfd: np.ndarray
    ee_lfd: np.ndarray
    fitness: np.ndarray
    obstacles: np.ndarray
    query: np.ndarray
    collision_free: bool
    report: dict = field(default_factory=dict)
    robot: object = field(default=None, repr=False, compare=False)

    def save(self, path) -> Path:
        """Write the plan as ``.npz`` (no pickles): the arrays, ``collision_free`` and the report as JSON."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: np.asarray(getattr(self, k), dtype=float) for k in _PLAN_ARRAYS}
        np.savez(path, **arrays, collision_free=np.array(bool(self.collision_free)),
                 report=np.array(json.dumps(self.report, default=_json_default)))
        return path

    @classmethod
    def load(cls, path, robot=None) -> "Plan":
        """Read a plan written by :meth:`save`; files holding pickled objects are refused."""
        path = Path(path)
        if not path.is_file():
            raise LfdPsoError(f"plan file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in (*_PLAN_ARRAYS, "collision_free") if k not in z.files]
                if missing:
                    raise LfdPsoError(f"{path} is not a plan file: missing {', '.join(missing)}")
                arrays = {k: z[k] for k in _PLAN_ARRAYS}
                free = bool(z["collision_free"])
                report = json.loads(str(z["report"])) if "report" in z.files else {}
        except ValueError as exc:
            if isinstance(exc, LfdPsoError):
                raise
            raise LfdPsoError(f"refusing to load {path}: {exc}") from None
        return cls(**arrays, collision_free=free, report=report, robot=robot)

    def to_html(self, path, robot=None) -> Path:
        """Export a self-contained MeshCat scene (robot, obstacles, trails, animation) as HTML."""
        from .viz import plan_to_html

        robot = robot or self.robot
        if robot is None:
            raise LfdPsoError("this plan has no robot attached: pass robot=... to to_html")
        return plan_to_html(self, robot, path)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
