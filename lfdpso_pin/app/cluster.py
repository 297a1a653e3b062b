"""The Dask side of a batch, on the client: the cluster (started here or connected to) and the tasks run on it.

* ``workers=N`` starts a ``distributed.LocalCluster`` of N single-threaded worker processes whose scheduler
  binds to 127.0.0.1 (no dashboard); ``scheduler="tcp://HOST:PORT"`` connects to a running one, asked first
  whether it is a Dask scheduler at all (within :data:`CONNECT_TIMEOUT_S`); ``client=`` uses the caller's.
* Workers that run another lfdpso_pin are refused before any work (they would plan differently).
* Input files and scenes are scattered once per distinct content, to every worker.
* A worker that dies while it holds a problem is named in the problem's ``BatchResult.lost_workers``, read
  from the scheduler's event log (Dask reschedules the task silently).

Private module: the public face is :mod:`lfdpso_pin.batch`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import signal
import threading

from .._base.validation import check_positive
from ..errors import LfdPsoError
from .settings import SCENE_FILES, input_digests
from .task import BatchResult, _one_line, _plan_task, _versions

#: Seconds to wait for a remote scheduler.
CONNECT_TIMEOUT_S = 10


def _require_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise LfdPsoError("batch planning needs distributed: pip install 'lfdpso_pin[dask]'") from None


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
    A worker holds a task while it runs it (``processing-tasks``) and, once it has planned it, while it keeps
    the result the client has not fetched yet (``lost-computed-tasks``): a death then costs the plan, which
    Dask computes again elsewhere (#34.7: this second case went unreported).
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
        and (key in (msg.get("processing-tasks") or ()) or key in (msg.get("lost-computed-tasks") or ()))
    )
    return tuple(dict.fromkeys(str(w) for w in lost))


@contextlib.contextmanager
def _cluster(client, workers, scheduler):
    """The client to plan on, checked (:func:`_check_cluster`): ``client`` itself (left open), one connected to
    ``scheduler``, or a new ``LocalCluster`` of ``workers`` processes on 127.0.0.1; what was started here is
    shut down at the exit, also on failure and on Ctrl-C. Every connection error is raised here, before any
    problem is submitted (and before ``run_batch`` draws its progress bar)."""
    from distributed import Client, LocalCluster

    cluster = own = None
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
        yield client
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def _run(items, client):
    """Run ``(id, settings, inputs, scene)`` items on the client's cluster; yield BatchResults as they complete.

    Closing the iteration early cancels the problems not yet done.
    """
    from distributed import as_completed

    futures = {}
    try:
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
            try:
                res, failure = fut.result(), None
            except Exception as exc:  # the cluster lost it (workers died, its inputs were lost), not planning
                res, failure = None, exc
            # Read once the result is in: a death that made Dask compute it again (or give it up) is logged by then.
            lost = _lost_workers(client, fut.key)
            if failure is not None:
                if lost:  # Dask's KilledWorker text names the task key, not the problem: say it in our words
                    msg = (
                        f"not planned: worker {' then '.join(lost)} died while holding it, and Dask gives a task up "
                        f"after distributed.scheduler.allowed-failures such deaths ({type(failure).__name__})"
                    )
                else:
                    msg = f"the cluster failed the task: {type(failure).__name__}: {_one_line(failure)[:300]}"
                res = BatchResult(pid, "error", msg)
            res.lost_workers = lost
            fut.release()
            yield res
    finally:
        if futures:
            client.cancel(list(futures))


def _results(items, client, workers, scheduler):
    """Run ``(id, settings, inputs, scene)`` items on the cluster; yield BatchResults as they complete."""
    with _cluster(client, workers, scheduler) as client, contextlib.closing(_run(items, client)) as results:
        yield from results
