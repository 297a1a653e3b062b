"""Exceptions and warnings raised by lfdpso_pin.

Every bad request is refused before any work starts, with a message that names the
offending input. All errors derive from :class:`LfdPsoError`, itself a ``ValueError``,
so ``except ValueError`` keeps working for callers who do not know this library.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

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
        # The first offending entry by index: short, and one line for any shape (the CLI prints
        # messages as single lines).
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = "[" + ", ".join(map(str, idx)) + "]" if idx else ""
        raise LfdPsoError(f"{name} contains NaN or inf: {name}{where} = {arr[idx]}")
    return arr


def check_positive(value, name: str, *, integer: bool = False, minimum=None) -> float | int:
    """Check a scalar setting: finite, positive (or at least ``minimum``), optionally integral."""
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


def npz_path(path) -> Path:
    """The file ``np.savez(path, ...)`` writes: ``.npz`` is appended unless the name ends with it."""
    path = Path(path)
    return path if path.name.endswith(".npz") else path.with_name(path.name + ".npz")


def read_npz(path, what: str = "file") -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` archive, read with ``allow_pickle=False``.

    ``path`` may omit the ``.npz`` that :func:`numpy.savez` appends (see :func:`npz_path`).

    Parameters
    ----------
    path : str or Path
    what : str
        How the file is called in error messages, e.g. ``"model file"``.

    Raises
    ------
    LfdPsoError
        A missing file, a file holding object arrays (which only pickle can read: refused), or a
        file that is not an ``.npz`` archive (a single ``.npy`` array, empty, truncated, other).
    """
    path = Path(path)
    if not path.is_file() and npz_path(path).is_file():
        path = npz_path(path)
    if not path.is_file():
        raise LfdPsoError(f"no such {what}: {path}")
    pickled = (f"refusing to load {path}: it holds object arrays, which would need pickle; "
               "lfdpso_pin never unpickles")
    try:
        archive = np.load(path, allow_pickle=False)
    except ValueError as exc:  # numpy takes any unknown format for a pickle
        raise LfdPsoError(f"{pickled} ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise LfdPsoError(f"{path} is not a .npz {what}: {exc or type(exc).__name__}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise LfdPsoError(f"{path} is not a .npz {what}: it holds a single array")
    with archive:
        try:
            return {k: archive[k] for k in archive.files}
        except ValueError as exc:
            raise LfdPsoError(f"{pickled} ({exc})") from None
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise LfdPsoError(f"{path} is a damaged .npz {what}: {exc or type(exc).__name__}") from None
