"""A Pinocchio ``Data`` per thread: threads never share one.

A ``pinocchio.Data`` holds the results of the last computation made in it (placements, Jacobians);
two threads computing in one would read each other's. :class:`ThreadData` gives each thread its
own, created on the thread's first call (~12 us, more than one FK) and kept.

Private module.
"""

from __future__ import annotations

import threading

__all__ = ["ThreadData"]


class ThreadData:
    """This thread's own ``model.createData()``, from :meth:`get`.

    A copy or a pickle starts with none (the per-thread scratch is neither picklable nor to be
    shared by copies); the model is kept.
    """

    def __init__(self, model):
        self.model = model
        self._local = threading.local()

    def get(self):
        """The calling thread's Data of :attr:`model`."""
        local = self._local
        data = getattr(local, "data", None)
        if data is None:
            data = local.data = self.model.createData()
        return data

    def __getstate__(self):
        return {"model": self.model}

    def __setstate__(self, state):
        self.model = state["model"]
        self._local = threading.local()
