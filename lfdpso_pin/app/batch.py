"""Batch planning on Dask: many problems, one command, any number of machines.

:func:`plan_batch` runs planning problems on a ``distributed`` cluster and yields their results as
they complete; :func:`run_batch` (the ``lfdpso-pin batch`` command) reads them from a JSONL file,
writes every plan and a ``results.jsonl`` line as it comes, and resumes an interrupted batch.

* **Local or remote.** ``workers=N`` starts a ``distributed.LocalCluster`` of N single-threaded
  worker processes whose scheduler binds to 127.0.0.1 (no dashboard), shut down at the end, on
  failure and on Ctrl-C. ``scheduler="tcp://HOST:PORT"`` or ``client=`` use a running cluster
  (``dask scheduler`` / ``dask worker``, dask-jobqueue, Kubernetes).
* **Determinism.** A problem is a :class:`PlanSettings`; workers plan it through the same function
  as ``lfdpso-pin plan``, so its plan is bit for bit the plan that command gives with the same
  settings and seed, whichever worker runs it.
* **Builds once per worker.** Each worker keeps the robots and learned models it built, keyed by the
  settings they depend on, and reuses them for every later problem with the same robot and model.
  ``BatchResult.built`` says what a problem had to build.
* **No shared file system needed** for model files: the client reads them and ships their content
  (once per distinct file) to the workers. A URDF robot must be at the same path on every worker.
* **Failure isolation.** A bad problem (malformed line, bad obstacle, unreachable query) becomes a
  result with ``status="error"`` and a one-line message; the others still run. A worker that dies
  (killed, out of memory) is named in ``BatchResult.lost_workers`` of the problems it held, which Dask
  runs again elsewhere, or fails after ``distributed.scheduler.allowed-failures`` deaths.

Needs ``distributed`` (``pip install 'lfdpso_pin[dask]'``); this module imports without it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import re
import signal
import sys
import threading
import time
import warnings
import zipfile
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .._base.io import write_text
from .._base.validation import check_positive
from ..errors import LfdPsoError
from ..planning.plans import Plan, PlanReport
from .settings import (
    SCENE_FILES,
    Builds,
    PlanSettings,
    files_unchanged,
    input_digests,
    plan_from_settings,
    read_inputs,
    scene_file_digests,
    scene_file_obstacles,
    scene_obstacles,
)

__all__ = [
    "RESULTS_FILE",
    "BatchResult",
    "BatchSummary",
    "PlanSettings",
    "ProblemLine",
    "plan_batch",
    "read_problems",
    "run_batch",
]

#: The results file of :func:`run_batch`, in its output folder: one JSON line per problem.
RESULTS_FILE = "results.jsonl"
#: A problem id names its plan file ``<id>.npz``: letters, digits, ``.``, ``_``, ``-``; no leading dot.
_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,127}")
#: Robots and models kept per worker thread (least recently used dropped first).
_KEEP = 8
#: Seconds to wait for a remote scheduler.
CONNECT_TIMEOUT_S = 10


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


# ---------------------------------------------------------------------- on the client
def _require_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise LfdPsoError("batch planning needs distributed: pip install 'lfdpso_pin[dask]'") from None


def _check_id(pid) -> str:
    if isinstance(pid, int) and not isinstance(pid, bool):
        pid = str(pid)
    if not isinstance(pid, str) or not _ID.fullmatch(pid):
        raise LfdPsoError(
            f"id must be a string of letters, digits, '.', '_', '-' (at most 128, no leading "
            f"'.' or '-'), since it names the plan file; got {pid!r}"
        )
    return pid


def _check_workers(client, workers, scheduler):
    if sum(x is not None for x in (client, workers, scheduler)) > 1:
        raise LfdPsoError("give one of client, workers and scheduler")
    if client is None and scheduler is None:
        workers = check_positive(workers if workers is not None else os.cpu_count() or 1, "workers", integer=True)
    if scheduler is not None and not isinstance(scheduler, str):
        raise LfdPsoError(f"scheduler must be an address such as tcp://127.0.0.1:8786, got {scheduler!r}")
    return workers


def _probe_scheduler(scheduler: str, timeout: float) -> None:
    """Ask the address who it is, within ``timeout`` seconds for the connect, the handshake and the reply.

    ``Client`` bounds the TCP connect only: a port that accepts and stays silent hung it (still at 150 s),
    and an HTTP server's reply, read as a frame length, gave "MemoryError: Unable to allocate 3.07 EiB".
    """
    from concurrent.futures import ThreadPoolExecutor

    from distributed.core import rpc

    async def identity():
        remote = rpc(scheduler, timeout=timeout)
        try:
            return await remote.identity()
        finally:
            await remote.close_rpc()

    # A thread of its own: the caller may run an event loop already (Jupyter).
    with ThreadPoolExecutor(1) as pool:
        reply = pool.submit(asyncio.run, asyncio.wait_for(identity(), timeout)).result()
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ValueError(f"it answers, but is not a Dask scheduler ({str(reply)[:80]!r})")


def _connect(scheduler: str):
    from distributed import Client

    try:
        _probe_scheduler(scheduler, CONNECT_TIMEOUT_S)
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except TimeoutError:
        raise LfdPsoError(
            f"cannot connect to the scheduler {scheduler}: no Dask handshake within {CONNECT_TIMEOUT_S} s "
            "(is it a Dask scheduler's address and port?)"
        ) from None
    except (OSError, ValueError, TypeError, MemoryError, EOFError) as exc:
        # MemoryError, TypeError: what another protocol's bytes become when read as Dask frames.
        raise LfdPsoError(
            f"cannot connect to the scheduler {scheduler}: {type(exc).__name__}: {_one_line(exc)}"
        ) from None


def _check_cluster(client):
    """Workers that run another lfdpso_pin would plan differently: refuse them before any work."""
    __version__ = _versions()
    try:
        versions = client.run(_versions)
    except Exception as exc:  # e.g. a worker without lfdpso_pin cannot unpickle the function
        raise LfdPsoError(f"the workers cannot run lfdpso_pin: {_one_line(exc)}") from None
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        w, v = next(iter(other.items()))
        raise LfdPsoError(f"worker {w} runs lfdpso_pin {v}, this client {__version__}: plans would differ")


@contextlib.contextmanager
def _workers_ignore_sigint():
    """Processes spawned inside inherit SIGINT ignored (``SIG_IGN`` survives ``exec``; a handler does not).

    A Ctrl-C goes to the terminal's whole process group: the local workers then leave it to the client,
    which shuts the cluster down, instead of each dying with a traceback. Ctrl-C is ignored while the
    workers start (a few seconds).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _lost_workers(client, key) -> tuple:
    """The workers that died while they held task ``key``, from the scheduler's event log.

    Dask reschedules the task of a worker that died, silently: its ``remove-worker`` event is the only trace.
    """
    try:
        events = client.get_events("all")
    except Exception:  # an older scheduler, or one that is going away: nothing to report
        return ()
    lost = (
        msg.get("worker")
        for _, msg in events
        if isinstance(msg, dict)
        and msg.get("action") == "remove-worker"
        and not msg.get("expected")
        and key in (msg.get("processing-tasks") or ())
    )
    return tuple(dict.fromkeys(str(w) for w in lost))


def _results(items, client, workers, scheduler):
    """Run ``(id, settings, inputs)`` items on the cluster; yield BatchResults as they complete."""
    from distributed import Client, LocalCluster, as_completed

    cluster = own = None
    futures = {}
    try:
        if client is None:
            if scheduler is not None:
                client = own = _connect(scheduler)
            else:
                with _workers_ignore_sigint():
                    try:
                        cluster = LocalCluster(
                            n_workers=workers,
                            threads_per_worker=1,
                            processes=True,
                            host="127.0.0.1",
                            dashboard_address=None,
                            # With no dashboard the scheduler still serves HTTP (health, metrics) on 8787 by
                            # default, and warns on stderr when another cluster holds that port: any free port
                            # on 127.0.0.1 instead.
                            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                            # Its scheduler's ERROR lines ("Task ... marked as failed because 1 workers died")
                            # repeat what the results say per problem, and break the one-line promise.
                            silence_logs=logging.CRITICAL,
                        )
                    except Exception as exc:  # e.g. a worker process killed while the cluster starts
                        raise LfdPsoError(
                            f"the local cluster of {workers} workers did not start: {type(exc).__name__}: "
                            f"{_one_line(exc)[:300]}"
                        ) from None
                client = own = Client(cluster, set_as_default=False)  # the caller's default client stays theirs
        _check_cluster(client)
        # One scattered copy per distinct input file and per distinct scene, shared by the problems using it:
        # the client neither re-reads nor re-sends a scene per problem.
        shipped = {}
        for pid, settings, inputs, scene in items:
            remote = {}
            for name, content in inputs.items():
                key = (name, json.dumps(content) if name == SCENE_FILES else repr(input_digests({name: content})))
                if key not in shipped:
                    # On every worker: a worker that dies must not take the only copy with it. A list: a tuple is
                    # one object.
                    shipped[key] = client.scatter([content], hash=False, broadcast=True)[0]
                remote[name] = shipped[key]
            if scene is not None:
                key = ("scene", settings.scene)
                if key not in shipped:
                    shipped[key] = client.scatter([scene], hash=False, broadcast=True)[0]
                scene = shipped[key]
            futures[
                client.submit(
                    _plan_task,
                    pid,
                    settings,
                    remote,
                    scene,
                    pure=False,
                    key=f"lfdpso-plan-{pid}-{os.urandom(4).hex()}",
                )
            ] = pid
        for fut in as_completed(list(futures), loop=client.loop):
            pid = futures.pop(fut)
            lost = _lost_workers(client, fut.key)
            try:
                res = fut.result()
            except Exception as exc:  # the cluster lost it (workers died, its inputs were lost), not planning
                if lost:  # Dask's KilledWorker text names the task key, not the problem: say it in our words
                    msg = (
                        f"not planned: worker {' then '.join(lost)} died while holding it, and Dask gives a task up "
                        f"after distributed.scheduler.allowed-failures such deaths ({type(exc).__name__})"
                    )
                else:
                    msg = f"the cluster failed the task: {type(exc).__name__}: {_one_line(exc)[:300]}"
                res = BatchResult(pid, "error", msg)
            res.lost_workers = lost
            fut.release()
            yield res
    finally:
        if futures and client is not None:
            client.cancel(list(futures))
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def _problem_items(problems):
    """``(id, settings)`` pairs of the ``plan_batch`` input, checked (ids unique)."""
    if isinstance(problems, Mapping):
        pairs = [(pid, p) for pid, p in problems.items()]
    else:
        pairs = []
        for k, p in enumerate(problems):
            pid = p.get("id", str(k)) if isinstance(p, Mapping) else str(k)
            pairs.append((pid, p))
    out, seen = [], set()
    for k, (pid, p) in enumerate(pairs):
        where = f"problem {k}"
        try:
            pid = _check_id(pid)
        except LfdPsoError as exc:
            raise LfdPsoError(f"{where}: {exc}") from None
        if pid in seen:
            raise LfdPsoError(f"{where}: duplicate id {pid!r}")
        seen.add(pid)
        if isinstance(p, Mapping):
            try:
                p = PlanSettings.from_dict(dict(p), ignore=("id",))
            except LfdPsoError as exc:
                raise LfdPsoError(f"{where} ({pid}): {exc}") from None
        elif not isinstance(p, PlanSettings):
            raise LfdPsoError(f"{where}: a problem is a PlanSettings or a dict of its fields, got {type(p).__name__}")
        out.append((pid, p))
    if not out:
        raise LfdPsoError("no problems to plan")
    return out


class _Inputs:
    """Input files read on the client (once per path), and the obstacles of scene files (once per scene).

    Scenes are loaded here, so that their mesh files need not exist on the workers; the digests of the
    files they name go with the inputs (``SCENE_FILES``). Problems that share a file share one copy.
    """

    def __init__(self):
        self.cache = {}
        self.scenes = {}

    def __call__(self, settings: PlanSettings) -> tuple[dict, list | None]:
        scene = None
        if settings.scene:
            if settings.scene not in self.scenes:
                obstacles = scene_file_obstacles(settings)
                self.scenes[settings.scene] = (obstacles, scene_file_digests(obstacles))
            scene, files = self.scenes[settings.scene]
        key = tuple(sorted(settings.files().items()))
        if key not in self.cache:
            inputs = read_inputs(settings)
            if settings.scene:
                inputs[SCENE_FILES] = files
            self.cache[key] = inputs
        # The sphere rows of the problem are checked here too, before any work.
        scene_obstacles(settings, scene if scene is not None else [])
        return self.cache[key], scene


def plan_batch(problems, client=None, workers: int | None = None, *, scheduler: str | None = None):
    """Plan many problems on a Dask cluster; yield a :class:`BatchResult` per problem as it completes.

    Parameters
    ----------
    problems : sequence or mapping
        :class:`PlanSettings` or dicts of their fields (the JSONL keys); a dict's ``"id"`` names
        the problem, otherwise its index does. A mapping ``{id: problem}`` names them by key.
    client : distributed.Client, optional
        A running cluster's client (left open).
    workers : int, optional
        Start a ``LocalCluster`` of this many single-threaded worker processes on 127.0.0.1
        (default: one per core), shut down when the iteration ends, fails or is interrupted.
    scheduler : str, optional
        Address of a running scheduler (``tcp://HOST:PORT``) to connect to.

    Returns
    -------
    iterator of BatchResult
        In completion order. A failed problem is a result with ``status="error"``.

    Raises
    ------
    LfdPsoError
        Before any work: a malformed problem, a duplicate or unsafe id, an unreadable model file,
        more than one of ``client``, ``workers``, ``scheduler``, or no ``distributed``.

    Notes
    -----
    Local workers are spawned processes, which import the main module again: in a script, call
    ``plan_batch`` under ``if __name__ == "__main__":``. Breaking out of the iteration (or closing
    it) cancels the problems not yet done and shuts a cluster started here down.

    Examples
    --------
    >>> problems = [PlanSettings(query=(0.12, -0.04, 0.04), obstacles=[(0.15, -0.01, -0.05, 0.04)], seed=s)
    ...             for s in range(8)]
    >>> for r in plan_batch(problems, workers=2):  # doctest: +SKIP
    ...     print(r.id, r.status, r.plan.collision_free if r.ok else r.error)
    """
    items = _problem_items(problems)
    workers = _check_workers(client, workers, scheduler)
    _require_distributed()
    inputs = _Inputs()
    return _results([(pid, s, *inputs(s)) for pid, s in items], client, workers, scheduler)


# ---------------------------------------------------------------------- JSONL files
@dataclass
class ProblemLine:
    """One non-blank line of a problems file: its settings, or why it is not a problem."""

    line: int
    id: str | None
    settings: PlanSettings | None = None
    error: str | None = None


def read_problems(path) -> list[ProblemLine]:
    """The problems of a JSONL file, one per non-blank line; a malformed line is an entry with an error.

    Raises
    ------
    LfdPsoError
        If the file cannot be read or holds no problem.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (spreadsheets, Windows editors) is no JSON
    except FileNotFoundError:
        raise LfdPsoError(f"no such problems file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"cannot read problems file {path}: {getattr(exc, 'strerror', None) or exc}") from None
    entries, first = [], {}
    for n, raw in enumerate(text.splitlines(), 1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError as exc:
            entries.append(ProblemLine(n, None, error=f"not valid JSON: {exc.msg} (column {exc.colno})"))
            continue
        pid = None
        try:
            if not isinstance(obj, dict):
                raise LfdPsoError(f"a problem must be a JSON object, got {type(obj).__name__}")
            pid = _check_id(obj.get("id", f"line-{n}"))
            if pid in first:
                raise LfdPsoError(f"duplicate id {pid!r} (first on line {first[pid]})")
            first[pid] = n
            entries.append(ProblemLine(n, pid, PlanSettings.from_dict(obj, ignore=("id",))))
        except LfdPsoError as exc:
            entries.append(ProblemLine(n, pid, error=_one_line(exc)))
    if not entries:
        raise LfdPsoError(f"{path} holds no problems (one JSON object per line)")
    return entries


@dataclass
class BatchSummary:
    """What :func:`run_batch` did: counts, the errors ``(line, id, message)``, model builds per worker, and
    ``notes``: one line per thing the user should know that is not a problem's failure (a plan file in ``out``
    that could not be read and was planned again, workers that died and whose problems ran again elsewhere).

    ``n_ok`` counts the problems planned (this run), ``n_unsuccessful`` the plans among them and the
    skipped ones whose ``success`` is false (goal missed or not clear)."""

    out: Path
    n_ok: int = 0
    n_error: int = 0
    n_skipped: int = 0
    n_unsuccessful: int = 0
    errors: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    model_builds: Counter = field(default_factory=Counter)
    wall_time_s: float = 0.0

    def line(self) -> str:
        builds = ", ".join(f"{n} on {w}" for w, n in sorted(self.model_builds.items())) or "none"
        return (
            f"{self.n_ok} ok, {self.n_error} failed, {self.n_skipped} already done"
            + (f", {self.n_unsuccessful} plans unsuccessful (goal missed or not clear)" if self.n_unsuccessful else "")
            + f"; model builds: {builds}; "
            f"{self.wall_time_s:.1f} s; results in {self.out / RESULTS_FILE}"
        )


#: What reading a damaged plan file may raise besides LfdPsoError (an older reader's parse errors, a zip
#: archive cut short, a report nested past the recursion limit): resume plans such a problem again.
_UNREADABLE = (
    LfdPsoError,
    OSError,
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    AttributeError,
    RecursionError,
    zipfile.BadZipFile,
)


def _done(out: Path, entry: ProblemLine, inputs: dict, old: dict, notes: list):
    """The results line of a problem whose plan is already in ``out`` for these very settings, or None.

    The same settings, the same input files (model, scenes) and every file the plan recorded (the URDF and its
    meshes, the meshes and point clouds of its scenes) with the digest it had. A plan file that cannot be read
    adds one line to ``notes`` and is planned again.
    """
    path = out / f"{entry.id}.npz"
    if not path.is_file():
        return None
    try:
        plan = Plan.load(path)
    except _UNREADABLE as exc:
        notes.append(f"{path}: cannot read it ({_one_line(exc)}); planning it again")
        return None
    digests = plan.report.inputs_sha256
    if plan.report.settings != entry.settings.to_dict() or not isinstance(digests, dict):
        return None
    recorded = digests.get("files")
    if {k: v for k, v in digests.items() if k != "files"} != input_digests(inputs) or not files_unchanged(recorded):
        return None
    if not set(inputs.get(SCENE_FILES, {})) <= set(recorded):
        return None
    rec = old.get(entry.id) or BatchResult(entry.id, "ok", plan=plan).record()
    return {**rec, "line": entry.line}


def _check_slots(out: Path, ids) -> None:
    """Every plan file to write must be writable, checked before any planning (not after an hour of it)."""
    bad = [out / f"{pid}.npz" for pid in ids if (out / f"{pid}.npz").exists() and not (out / f"{pid}.npz").is_file()]
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise LfdPsoError(f"cannot write the plan {bad[0]}{more}: it exists and is not a file")


def run_batch(
    problems_file, out, *, client=None, workers: int | None = None, scheduler: str | None = None, progress: bool = False
) -> BatchSummary:
    """``lfdpso-pin batch``: plan every problem of a JSONL file into ``out``, resuming earlier runs.

    Writes ``out/<id>.npz`` (the format of ``lfdpso-pin plan --out``, atomically) and
    ``out/results.jsonl``: one line per problem (``id``, ``line``, ``status``, ``error``,
    ``success``, ``collision_free``, ``goal_position_error_m``, ``goal_orientation_error_rad``,
    ``wall_time_s``, ``fitness_final``, ``worker``, ``plan``, ``built``,
    ``task_time_s``, ``task_cpu_s``, ``warnings``, ``lost_workers``), appended and flushed as each problem
    completes, so that an interrupted batch loses only the problems in flight. A problem whose plan is already in
    ``out`` for the same settings and input files is skipped (its line is kept).

    Parameters
    ----------
    problems_file : path
        One JSON object per line with :class:`PlanSettings` keys and an ``id``.
    out : path
        Output folder (created).
    client, workers, scheduler
        The cluster, as for :func:`plan_batch`.
    progress : bool
        A tqdm bar over the completed problems (on stderr).

    Raises
    ------
    LfdPsoError
        Unreadable problems file, bad ``out``, bad cluster arguments, or a plan that cannot be written.
    """
    t0 = time.perf_counter()
    entries = read_problems(problems_file)
    workers = _check_workers(client, workers, scheduler)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise LfdPsoError(f"--out {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LfdPsoError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
    summary = BatchSummary(out)
    results = out / RESULTS_FILE
    old = {}
    if results.is_file():
        for raw in results.read_text(encoding="utf-8", errors="replace").splitlines():
            try:
                rec = json.loads(raw)
            except json.JSONDecodeError:  # a line cut by a crash
                continue
            if isinstance(rec, dict) and rec.get("status") == "ok" and isinstance(rec.get("id"), str):
                old[rec["id"]] = rec

    lines, todo, read = [], [], _Inputs()
    for e in entries:
        err, inputs, obstacles = e.error, {}, None
        if err is None:
            try:
                inputs, obstacles = read(e.settings)
            except LfdPsoError as exc:
                err = _one_line(exc)
        if err is not None:
            lines.append(BatchResult(e.id, "error", err, line=e.line).record())
            summary.n_error += 1
            summary.errors.append((e.line, e.id, err))
            continue
        rec = _done(out, e, inputs, old, summary.notes)
        if rec is not None:
            lines.append(rec)
            summary.n_skipped += 1
            summary.n_unsuccessful += rec.get("success") is not True
        else:
            todo.append((e, inputs, obstacles))
    _check_slots(out, [e.id for e, *_ in todo])
    # results.jsonl describes this problems file: the lines of the problems already done, the bad
    # lines, then each problem as it completes.
    write_text(results, "".join(json.dumps(r) + "\n" for r in lines))
    if todo:
        _require_distributed()
        from tqdm.auto import tqdm

        line_of = {e.id: e.line for e, *_ in todo}
        replanned, lost = [], {}
        with (
            open(results, "a", encoding="utf-8") as f,
            tqdm(total=len(todo), disable=not progress, unit="plan", desc="batch", file=sys.stderr) as bar,
        ):
            for res in _results([(e.id, e.settings, i, o) for e, i, o in todo], client, workers, scheduler):
                res.line = line_of[res.id]
                if res.plan is not None:
                    try:
                        res.plan.save(out / f"{res.id}.npz")
                    except OSError as exc:
                        raise LfdPsoError(
                            f"cannot write the plan of {res.id} into {out}: {exc.strerror or exc}"
                        ) from None
                    summary.n_ok += 1
                    summary.n_unsuccessful += not res.plan.success
                else:
                    summary.n_error += 1
                    summary.errors.append((res.line, res.id, res.error))
                if "model" in res.built:
                    summary.model_builds[res.worker] += 1
                if res.lost_workers and res.ok:
                    replanned.append(res.id)
                    lost.update(dict.fromkeys(res.lost_workers))
                f.write(json.dumps(res.record()) + "\n")
                f.flush()
                bar.update()
        if replanned:
            ids = ", ".join(replanned[:10]) + (f" and {len(replanned) - 10} more" if len(replanned) > 10 else "")
            summary.notes.append(
                f"{len(lost)} worker{'s' * (len(lost) > 1)} died during the batch ({', '.join(lost)}); "
                f"{len(replanned)} problem{'s' * (len(replanned) > 1)} {'they' if len(lost) > 1 else 'it'} held "
                f"ran again on other workers: {ids}"
            )
    summary.wall_time_s = time.perf_counter() - t0
    return summary
