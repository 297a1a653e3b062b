"""Exceptions and warnings raised by lfdpso_pin.

Every bad request is refused before any work starts, with a message that names the
offending input. All errors derive from :class:`LfdPsoError`, itself a ``ValueError``,
so ``except ValueError`` keeps working for callers who do not know this library.
"""

from __future__ import annotations

import numpy as np


class LfdPsoError(ValueError):
    """Base class of every input error raised by lfdpso_pin."""


class UnreachableError(LfdPsoError):
    """A Cartesian target that inverse kinematics cannot reach within the joint limits."""


class InfeasibleError(LfdPsoError):
    """A planning request that no modification can satisfy (start or goal inside an obstacle)."""


class RobotLoadError(LfdPsoError):
    """A URDF that is missing or malformed, an unknown robot name, or a missing frame."""


class ExtrapolationWarning(UserWarning):
    """A query outside the box spanned by the training queries."""


def as_array(x, name: str, shape: tuple | None = None, *, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a float64 array after checking its shape and values.

    Parameters
    ----------
    x : array_like
        The user's input.
    name : str
        How the input is called in the error message.
    shape : tuple of int or None, optional
        Expected shape; ``None`` entries match any length. ``None`` skips the check.
    finite : bool, default True
        Refuse NaN and infinite entries.

    Raises
    ------
    LfdPsoError
        If ``x`` is not numeric, has the wrong shape, or holds NaN/inf.
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LfdPsoError(f"{name} must be numeric, got {type(x).__name__}: {exc}") from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise LfdPsoError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise LfdPsoError(f"{name} contains NaN or inf: {arr if arr.size <= 12 else '...'}")
    return arr


def check_positive(value, name: str, *, integer: bool = False, minimum=None) -> float | int:
    """Check a scalar setting: finite, positive (or at least ``minimum``), optionally integral."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v):
        raise LfdPsoError(f"{name} must be finite, got {value!r}")
    if integer:
        if v != int(v):
            raise LfdPsoError(f"{name} must be an integer, got {value!r}")
        v = int(v)
    if minimum is None:
        if v <= 0:
            raise LfdPsoError(f"{name} must be > 0, got {value!r}")
    elif v < minimum:
        raise LfdPsoError(f"{name} must be >= {minimum}, got {value!r}")
    return v
