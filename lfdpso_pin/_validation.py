"""Input checks shared by every module: arrays (shape, finiteness) and scalar settings.

Private: the public face of a check is the :class:`~lfdpso_pin.errors.LfdPsoError` it raises,
whose message names the offending input.
"""

from __future__ import annotations

import numpy as np

from .errors import LfdPsoError

__all__ = ["as_array", "check_positive", "check_vector"]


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
        # The first offending entry by index: short, and one line for any shape (the CLI prints
        # messages as single lines).
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = "[" + ", ".join(map(str, idx)) + "]" if idx else ""
        raise LfdPsoError(f"{name} contains NaN or inf: {name}{where} = {arr[idx]}")
    return arr


def check_positive(value, name: str, *, integer: bool = False, minimum=None) -> float | int:
    """Check a scalar setting: finite, positive (or at least ``minimum``), optionally integral.

    A bool is refused: ``True`` would otherwise pass as 1.
    """
    if isinstance(value, (bool, np.bool_)):
        raise LfdPsoError(f"{name} must be {'an integer' if integer else 'a number'}, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{name} must be a number, got {value!r}") from None
    # Messages show the plain float: numpy scalars would print as np.float64(...).
    if not np.isfinite(v):
        raise LfdPsoError(f"{name} must be finite, got {v!r}")
    if integer:
        if v != int(v):
            raise LfdPsoError(f"{name} must be an integer, got {v!r}")
        v = int(v)
    if minimum is None:
        if v <= 0:
            raise LfdPsoError(f"{name} must be > 0, got {v!r}")
    elif v < minimum:
        raise LfdPsoError(f"{name} must be >= {minimum}, got {v!r}")
    return v


def check_vector(value, name: str, n: int = 3) -> tuple[float, ...]:
    """A finite vector of ``n`` numbers, as a tuple of floats (for frozen dataclasses)."""
    return tuple(float(v) for v in as_array(value, name, (n,)))
