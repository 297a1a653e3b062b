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

The Dask side (the cluster, the tasks, lost workers) is :mod:`lfdpso_pin.app.cluster`, a problem's task and
its result :mod:`lfdpso_pin.app.task`; their names are importable from here too.
"""

from __future__ import annotations

import contextlib
import json
import re
import sys
import time
import zipfile
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .._base.io import write_text
from ..errors import LfdPsoError
from ..planning.plans import Plan, PlanReport  # noqa: F401 (PlanReport: importable here)

# The Dask side and the task moved to modules of their own; their names stay importable from here.
from .cluster import (  # noqa: F401
    CONNECT_TIMEOUT_S,
    _check_cluster,
    _check_workers,
    _cluster,
    _connect,
    _lost_workers,
    _probe_scheduler,
    _require_distributed,
    _results,
    _run,
    _workers_ignore_sigint,
)
from .settings import (  # noqa: F401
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
from .task import _KEEP, BatchResult, _local, _one_line, _plan_task, _versions, _worker_builds, _worker_name  # noqa: F401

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


def _check_id(pid) -> str:
    if isinstance(pid, int) and not isinstance(pid, bool):
        pid = str(pid)
    if not isinstance(pid, str) or not _ID.fullmatch(pid):
        raise LfdPsoError(
            f"id must be a string of letters, digits, '.', '_', '-' (at most 128, no leading "
            f"'.' or '-'), since it names the plan file; got {pid!r}"
        )
    return pid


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
    """One non-blank line of a problems file: its settings, or why it is not a problem.

    ``space_chosen``: the line has a pose or configuration goal and no ``space``, so joint space was chosen.
    """

    line: int
    id: str | None
    settings: PlanSettings | None = None
    error: str | None = None
    space_chosen: bool = False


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
            settings = PlanSettings.from_dict(obj, ignore=("id",))
            entries.append(ProblemLine(n, pid, settings, space_chosen="space" not in obj and settings.query is None))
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
    chosen = [e.id for e, *_ in todo if e.space_chosen]
    if chosen:  # the default space of a pose or configuration goal (#34.3): say so, as `plan` does
        ids = ", ".join(chosen[:10]) + (f" and {len(chosen) - 10} more" if len(chosen) > 10 else "")
        summary.notes.append(
            f"{len(chosen)} problem{'s' * (len(chosen) > 1)} with a pose or configuration goal and no space "
            f"planned in joint space (Cartesian space plans to end-effector positions only): {ids}"
        )
    # results.jsonl describes this problems file: the lines of the problems already done, the bad
    # lines, then each problem as it completes.
    write_text(results, "".join(json.dumps(r) + "\n" for r in lines))
    if todo:
        _require_distributed()
        from tqdm.auto import tqdm

        line_of = {e.id: e.line for e, *_ in todo}
        replanned, lost = [], {}
        items = [(e.id, e.settings, i, o) for e, i, o in todo]
        # The bar comes once the cluster is there: a scheduler that cannot be reached is one line, no "0%" (#34.6).
        with (
            _cluster(client, workers, scheduler) as cluster_client,
            contextlib.closing(_run(items, cluster_client)) as completed,
            open(results, "a", encoding="utf-8") as f,
            tqdm(total=len(todo), disable=not progress, unit="plan", desc="batch", file=sys.stderr) as bar,
        ):
            for res in completed:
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
