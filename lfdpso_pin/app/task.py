"""One problem of a batch as a Dask task: the function a worker runs, and the :class:`BatchResult` it returns.

Each worker thread keeps the robots and learned models it built (:class:`~lfdpso_pin.app.settings.Builds`),
and plans a problem through :func:`~lfdpso_pin.app.settings.plan_from_settings`, the path of
``lfdpso-pin plan``: the same settings and seed give the same plan on any worker. Every failure becomes
a result with ``status="error"`` and a one-line message, so that the other problems still run.

Private module: the public face is :mod:`lfdpso_pin.batch`.
"""

from __future__ import annotations

import os
import threading
import time
import warnings
from dataclasses import dataclass, field

from ..errors import LfdPsoError
from ..planning.plans import Plan, PlanReport
from .settings import Builds, PlanSettings, plan_from_settings, scene_obstacles

#: Robots and models kept per worker thread (least recently used dropped first).
_KEEP = 8


@dataclass
class BatchResult:
    """The outcome of one problem of a batch.

    Attributes
    ----------
    id : str or None
        The problem's id (None for a line that is not valid JSON).
    status : {"ok", "error"}
    error : str or None
        The one-line message of a failed problem.
    plan : Plan or None
        The plan (without its robot attached: ``Plan.load(path, robot)`` or ``plan.robot = ...``).
    worker : str or None
        Address of the worker that planned it.
    built : tuple of str
        What the worker built for this problem (``"robot"``, ``"model"``) instead of reusing it.
    line : int or None
        Line of the problems file (``run_batch``).
    task_time_s, task_cpu_s : float or None
        Wall and CPU time of the whole task on its worker: builds, planner construction and plan.
    warnings : tuple of str
        Warnings raised while planning (e.g. an ``ExtrapolationWarning``), one line each.
    lost_workers : tuple of str
        Workers that died while they held the problem (killed, out of memory): the scheduler gave it to
        another worker, whose plan this is (the same plan: it depends on the settings only), or, after
        ``distributed.scheduler.allowed-failures`` such deaths, failed it (``status="error"``).
    """

    id: str | None
    status: str
    error: str | None = None
    plan: Plan | None = field(default=None, repr=False)
    worker: str | None = None
    built: tuple = ()
    line: int | None = None
    task_time_s: float | None = None
    task_cpu_s: float | None = None
    warnings: tuple = ()
    lost_workers: tuple = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def record(self) -> dict:
        """The ``results.jsonl`` line of the problem (JSON-native)."""
        rep = self.plan.report if self.plan is not None else PlanReport()
        return {
            "id": self.id,
            "line": self.line,
            "status": self.status,
            "error": self.error,
            "success": None if self.plan is None else bool(self.plan.success),
            "collision_free": None if self.plan is None else bool(self.plan.collision_free),
            "goal_position_error_m": rep.goal.position_error_m,
            "goal_orientation_error_rad": rep.goal.orientation_error_rad,
            "wall_time_s": rep.timing.wall_time_s,
            "fitness_final": rep.fitness.final,
            "worker": self.worker,
            "plan": None if self.plan is None else f"{self.id}.npz",
            "built": list(self.built),
            "task_time_s": self.task_time_s,
            "task_cpu_s": self.task_cpu_s,
            "warnings": list(self.warnings),
            "lost_workers": list(self.lost_workers),
        }


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ---------------------------------------------------------------------- on the workers
_local = threading.local()


def _worker_builds() -> Builds:
    """This worker thread's robots and models (Pinocchio ``Data`` is never shared between threads)."""
    builds = getattr(_local, "builds", None)
    if builds is None:
        builds = _local.builds = Builds(keep=_KEEP)
    return builds


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):  # not on a dask worker
        return f"pid {os.getpid()}"


def _plan_task(pid: str, settings: PlanSettings, inputs: dict, scene=None) -> BatchResult:
    """One problem, on a worker: every failure becomes an error result, so that the others still run.

    ``scene``: the obstacles of the problem's scene files, read on the client (shared by the problems of a scene).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    worker = _worker_name()
    builds = _worker_builds()
    before = dict(builds.counts)
    caught, plan, error = [], None, None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            obstacles = None if scene is None else scene_obstacles(settings, scene)
            plan = plan_from_settings(settings, inputs=inputs, obstacles=obstacles, builds=builds)
        plan.robot = None  # the robot's GeometryData does not pickle; the client has the settings
    except LfdPsoError as exc:
        error = _one_line(exc)
    except Exception as exc:  # a bug must not stop the batch; its type tells it from a bad input
        error = f"internal error: {type(exc).__name__}: {_one_line(exc)}"
    built = tuple(k for k, n in builds.counts.items() if n > before[k])
    msgs = tuple(dict.fromkeys(f"{w.category.__name__}: {_one_line(w.message)}" for w in caught))
    return BatchResult(
        pid,
        "error" if plan is None else "ok",
        error,
        plan,
        worker,
        built,
        task_time_s=time.perf_counter() - t0,
        task_cpu_s=time.process_time() - c0,
        warnings=msgs,
    )


def _versions():
    """The package's version (the package itself sits on top of every module)."""
    import lfdpso_pin

    return lfdpso_pin.__version__
