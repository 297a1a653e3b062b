"""Input checks shared by every module: arrays (shape, finiteness) and scalar settings.

Private: the public face of a check is the :class:`~lfdpso_pin.errors.LfdPsoError` it raises,
whose message names the offending input.
"""

from __future__ import annotations

import numpy as np

from ..errors import LfdPsoError

__all__ = ["as_array", "as_flag", "check_positive", "check_vector", "MAX_LENGTH"]

#: Largest coordinate or length (m) an obstacle may have. Coal squares distances: a sphere 1e160 m
#: away overflowed them to inf, and its distance call failed with an IndexError. 1e6 m (1000 km)
#: is far beyond any robot's workspace, and its square (1e12) is far from overflow.
MAX_LENGTH = 1e6

# dtype kinds that are real numbers: bool, signed and unsigned integers, floats. Not complex (its
# imaginary part would be dropped with a warning), strings ("0.04" is not a number), dates, objects.
_REAL_KINDS = "biuf"


def _real_array(x, name: str) -> np.ndarray:
    """``x`` as a float64 array, refusing strings, complex numbers and integers too large for a float."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise LfdPsoError(f"{name} must be numeric, got {type(x).__name__}: {str(exc).splitlines()[0]}") from None
    kind = raw.dtype.kind
    if kind == "O":
        bad = next((v for v in raw.flat if isinstance(v, (str, bytes, complex)) or v is None), None)
        if bad is not None:
            raise LfdPsoError(f"{name} must be numeric (real numbers), got {type(bad).__name__} {bad!r:.40}")
    elif kind not in _REAL_KINDS:
        what = {"U": "text", "S": "bytes", "c": "complex numbers", "M": "dates", "m": "time spans", "V": "records"}
        raise LfdPsoError(f"{name} must be numeric (real numbers), got {what.get(kind, raw.dtype.name)}")
    try:
        return raw.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        raise LfdPsoError(f"{name} must be numeric, got {type(x).__name__}: {exc}") from None
    except OverflowError:  # a Python int past 1.8e308 (a 400-digit JSON integer)
        raise LfdPsoError(f"{name} holds a number too large for a float (beyond 1.8e308)") from None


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
        If ``x`` is not real numbers (text, complex, a number beyond 1.8e308), has the wrong
        shape, or holds NaN/inf.
    """
    arr = _real_array(x, name)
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


def check_positive(value, name: str, *, integer: bool = False, minimum=None, maximum=None) -> float | int:
    """Check a scalar setting: finite, positive (or at least ``minimum``), at most ``maximum``,
    optionally integral.

    A bool is refused (``True`` would otherwise pass as 1), and so is text (``"0.04"``, which
    ``float`` would read): a setting is a number.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise LfdPsoError(f"{name} must be {'an integer' if integer else 'a number'}, got {value!r:.40}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{name} must be a number, got {value!r:.40}") from None
    except OverflowError:
        raise LfdPsoError(f"{name} is too large (beyond 1.8e308)") from None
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
    if maximum is not None and v > maximum:
        raise LfdPsoError(f"{name} must be <= {maximum:g}, got {v!r}")
    return v


def check_vector(value, name: str, n: int = 3, *, bound: float | None = MAX_LENGTH) -> tuple[float, ...]:
    """A finite vector of ``n`` numbers, each of magnitude at most ``bound`` (None: no bound),
    as a tuple of floats (for frozen dataclasses)."""
    v = as_array(value, name, (n,))
    if bound is not None and np.abs(v).max(initial=0.0) > bound:
        i = int(np.argmax(np.abs(v)))
        raise LfdPsoError(f"{name}[{i}] = {v[i]:g} is beyond +-{bound:g} m")
    return tuple(float(x) for x in v)


def as_flag(value, name: str) -> bool:
    """A true/false value, strictly: a bool, a numpy bool, or a one-element bool array.

    Text (``"no"``), numbers (NaN, 2) and None are refused: ``bool("no")`` and ``bool(nan)`` are
    both True, so a lenient reading of a damaged file's verdict would turn it into "clear".
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.ndarray) and value.dtype == np.bool_ and value.size == 1:
        return bool(value.reshape(()))
    shown = value.dtype if isinstance(value, np.ndarray) else type(value).__name__
    raise LfdPsoError(f"{name} must be true or false, got {shown} {value!r:.40}")
