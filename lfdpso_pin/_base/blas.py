"""BLAS threads: the library's matrices are tiny, and a second BLAS thread only costs time.

It also costs determinism: OpenBLAS splits a product differently with 1 and 2 threads, and a GPR
prediction differed by ~1e-12 between ``OPENBLAS_NUM_THREADS`` unset and 1, which a plan amplified to
1e-2 rad. So everything that learns, loads, predicts or plans runs on one BLAS thread, whatever the
environment: :func:`one_blas_thread` as a context, :func:`single_blas_thread` on the public methods.

Private module.
"""

from __future__ import annotations

import functools
import threading

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread", "single_blas_thread"]

_THREADPOOLS: list[ThreadpoolController] = []
_LOCK = threading.Lock()
_STATE = {"depth": 0, "limiter": None}


class _OneThread:
    """The process-wide limit, counted: the outermost context sets it and restores the original limits.

    threadpoolctl's ``limit`` restores what it found on exit; when two threads overlap, the first to leave
    would restore several BLAS threads under the other one. The count keeps one thread until the last leaves.
    """

    def __enter__(self):
        with _LOCK:
            if _STATE["depth"] == 0:
                if not _THREADPOOLS:
                    _THREADPOOLS.append(ThreadpoolController())
                _STATE["limiter"] = _THREADPOOLS[0].limit(limits=1, user_api="blas")
            _STATE["depth"] += 1
        return self

    def __exit__(self, *exc):
        with _LOCK:
            _STATE["depth"] -= 1
            if _STATE["depth"] == 0:
                _STATE["limiter"].restore_original_limits()
                _STATE["limiter"] = None
        return False


def one_blas_thread():
    """Context manager limiting BLAS to one thread (threadpoolctl, a scikit-learn dependency).

    The matrices here are tiny (2x2 to 75x75, and the L-BFGS-B vectors of the polish). On a
    loaded 2-core machine a second OpenBLAS thread made a 2x2 ``expm`` 300x slower (8 ms instead
    of 25 us), the GPR fit of 75 demos take 0.5-2.8 s instead of 0.4-0.5 s, and a hybrid plan
    of the paper scene 0.5-1.6 s instead of 0.09-0.14 s. The limit is process-wide while a
    context is open (nested and concurrent contexts share it).
    """
    return _OneThread()


def single_blas_thread(func):
    """Decorator: ``func`` runs inside :func:`one_blas_thread` (learning, loading, prediction)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper
