"""File I/O shared by plans, models and reports: ``.npz`` without pickles, atomic writes.

Private module.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import LfdPsoError

__all__ = ["npz_path", "read_npz", "atomic_path", "save_npz", "write_text"]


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


@contextlib.contextmanager
def atomic_path(path):
    """Write a file all at once: yield a temporary path beside ``path``, then ``os.replace`` it.

    If the writer fails (disk full, file-size limit, Ctrl-C), the temporary file is removed and an
    existing ``path`` is left untouched: a reader sees either the old file or the new one, never
    half of one. The temporary file is in the same directory, so the rename is atomic.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def save_npz(path, **arrays) -> Path:
    """``np.savez`` written atomically (see :func:`atomic_path`); returns the path written."""
    path = npz_path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def write_text(path, text: str) -> Path:
    """Write a text file atomically (see :func:`atomic_path`)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
