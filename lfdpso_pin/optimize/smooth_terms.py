"""The fitness's smooth terms of one trajectory in one compiled call, for the gradient polish.

A polish evaluates one trajectory per call, where numpy's per-term passes, a curvature per term and their sum
cost more than the arithmetic (~0.3 ms of a Gauss-Newton model on a Panda plan). :class:`SmoothTerms` takes the
:class:`~lfdpso_pin.fitness.MinModification`, :class:`~lfdpso_pin.fitness.MinAcceleration` and
:class:`~lfdpso_pin.fitness.JointLimits` of a fitness (exactly those classes: a subclass may compute something
else) and evaluates them in :func:`lfdpso_pin.kernels.terms.smooth_model`. The values equal the terms' own to
floating rounding (the order of the sums differs); ``LFDPSO_PIN_KERNELS=0`` keeps the terms' numpy code.

Private: :mod:`lfdpso_pin.optimize.polish` uses it.
"""

from __future__ import annotations

import numpy as np

from ..world.compiled_path import kernels_by_default
from .curvature import Curvature
from .fitness import JointLimits, MinAcceleration, MinModification

__all__ = ["SmoothTerms"]

_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)
#: The curvature's blocks when none is asked for (the kernel never writes them then).
_NO_BLOCKS = (np.zeros((0, 0, 0)), np.zeros((0, 0, 0)), np.zeros((0, 0)))


class SmoothTerms:
    """The compiled smooth terms of a list of terms (one of each kind at most), see the module notes.

    Parameters
    ----------
    mod, acc, lim : MinModification, MinAcceleration, JointLimits or None
    """

    def __init__(self, mod, acc, lim):
        from ..kernels.geometry import compiled_terms

        self.mod, self.acc, self.lim = mod, acc, lim
        self._kernel = compiled_terms().smooth_model
        self._lower = _EMPTY if lim is None else np.ascontiguousarray(lim.lower, dtype=float)
        self._upper = _EMPTY if lim is None else np.ascontiguousarray(lim.upper, dtype=float)

    @classmethod
    def split(cls, terms, dim: int) -> tuple[SmoothTerms | None, list]:
        """``(compiled, rest)``: the smooth terms of ``terms`` for trajectories of dimension ``dim`` (None when
        there are none, or the kernels are off) and the others, in their order."""
        if not kernels_by_default():
            return None, list(terms)
        picked = {MinModification: None, MinAcceleration: None, JointLimits: None}
        rest = []
        for t in terms:
            kind = type(t)
            fits = kind is not JointLimits or t.lower.shape[0] == dim  # else the term itself reports the mismatch
            if kind in picked and picked[kind] is None and fits:
                picked[kind] = t
            else:
                rest.append(t)
        if all(t is None for t in picked.values()):
            return None, rest
        return cls(picked[MinModification], picked[MinAcceleration], picked[JointLimits]), rest

    def evaluate(self, P, P_mod, smooth: float, H: Curvature | None = None) -> tuple[float, np.ndarray]:
        """Weighted value and gradient in ``P_mod`` (N, d) of the trajectory ``P = P_lfd + P_mod`` (N, d); with
        ``H`` (zeros, or the curvature so far) also adds their weighted quadratic models' curvature to it."""
        P = np.ascontiguousarray(P, dtype=float)
        P_mod = np.ascontiguousarray(P_mod, dtype=float)
        grad = np.zeros(P.shape)
        mod, acc, lim = self.mod, self.acc, self.lim
        want = H is not None
        total = self._kernel(
            P,
            P_mod,
            0.0 if mod is None else mod.weight,
            1.0 if mod is None else mod.length_unit,
            0.0 if acc is None else acc.weight,
            1.0 if acc is None else acc._scale,
            0.0 if lim is None else lim.weight,
            self._lower,
            self._upper,
            float(smooth),
            want,
            grad,
            H.diag if want else _NO_BLOCKS[0],
            H.off if want else _NO_BLOCKS[1],
            H.off2 if want else _NO_BLOCKS[2],
        )
        return float(total), grad
