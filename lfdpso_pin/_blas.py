"""BLAS threads: the library's matrices are tiny, and a second BLAS thread only costs time.

Private module.
"""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_THREADPOOLS: list[ThreadpoolController] = []


def one_blas_thread():
    """Context manager limiting BLAS to one thread (threadpoolctl, a scikit-learn dependency).

    The matrices here are tiny (2x2 to 75x75, and the L-BFGS-B vectors of the polish). On a
    loaded 2-core machine a second OpenBLAS thread made a 2x2 ``expm`` 300x slower (8 ms instead
    of 25 us), the GPR fit of 75 demos take 0.5-2.8 s instead of 0.4-0.5 s, and a hybrid plan
    of the paper scene 0.5-1.6 s instead of 0.09-0.14 s. The limit is process-wide while the
    context is open.
    """
    if not _THREADPOOLS:
        _THREADPOOLS.append(ThreadpoolController())
    return _THREADPOOLS[0].limit(limits=1, user_api="blas")
