"""File I/O shared by plans, models and reports: ``.npz`` without pickles, atomic writes.

Private module.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import LfdPsoError

__all__ = ["npz_path", "read_npz", "atomic_path", "save_npz", "write_text", "check_output"]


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
    pickled = f"refusing to load {path}: it holds object arrays, which would need pickle; lfdpso_pin never unpickles"
    kind = _sniff(path)
    if kind == "text":
        raise LfdPsoError(f"{path} is not a .npz {what}: it is a plain text file")
    try:
        archive = np.load(path, allow_pickle=False)
    except ValueError as exc:  # numpy takes any unknown format for a pickle
        if kind == "other":  # neither zip, npy, a binary pickle nor text
            raise LfdPsoError(f"{path} is not a .npz {what}: unknown format") from None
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


def _sniff(path: Path) -> str:
    """``"zip"``, ``"npy"``, ``"pickle"`` (binary protocol 2+), ``"text"`` (printable UTF-8) or ``"other"``.

    numpy calls every file that is neither zip nor npy a pickle; a text file is not one.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return "other"
    if head.startswith(b"PK"):
        return "zip"
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"\x80"):
        return "pickle"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return "other"
    return "text" if text and all(c.isprintable() or c in "\r\n\t" for c in text) else "other"


def check_output(path, what: str = "--out", *, folder: bool = False, npz: bool = False) -> Path:
    """Check that ``path`` can be written, before any work: raise a one-line LfdPsoError if not.

    A file must not be empty nor an existing folder; a folder (``folder=True``) must not be an
    existing file. The nearest existing parent must be a folder in which a file can really be
    created: this is probed with a temporary file, removed at once (``os.access`` says yes to
    root for ``/proc``). Nothing is created otherwise: missing parents are made by the writer.
    With ``npz``, the path checked and returned is :func:`npz_path` of ``path``.
    """
    if not str(path).strip():
        raise LfdPsoError(f"{what}: the output path is empty")
    path = Path(path)
    if folder:
        if path.exists() and not path.is_dir():
            raise LfdPsoError(f"{what} {path}: exists and is not a folder")
    else:
        for p in (path, npz_path(path)) if npz else (path,):  # "results" would be written as results.npz
            if p.is_dir():
                raise LfdPsoError(f"{what} {p}: is a folder; give a file name")
        path = npz_path(path) if npz else path
    parent = path if folder and path.is_dir() else path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise LfdPsoError(f"{what} {path}: {parent} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".lfdpso-write-test.", dir=parent)
    except OSError as exc:
        raise LfdPsoError(f"{what} {path}: cannot write in {parent}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def _new_file(path: Path) -> Path:
    """Create an empty, uniquely named file beside ``path``, with ``path``'s future permissions."""
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mode = None
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
        except FileExistsError:
            continue
        try:
            if mode is not None:
                os.chmod(fd, mode)
        finally:
            os.close(fd)
        return tmp
    raise FileExistsError(f"cannot create a temporary file beside {path}")


@contextlib.contextmanager
def atomic_path(path):
    """Write a file all at once: yield a temporary path beside ``path``, then ``os.replace`` it.

    If the writer fails (disk full, file-size limit, Ctrl-C), the temporary file is removed and an
    existing ``path`` is left untouched: a reader sees either the old file or the new one, never
    half of one. The temporary file is in the same directory, so the rename is atomic. The new
    file gets the permissions a plain ``open(path, "w")`` would give: those of the file it
    replaces, else ``0o666`` minus the umask (``tempfile.mkstemp`` would make it ``0o600``).
    """
    path = Path(path)
    if path.is_dir():  # os.replace would fail only after all the writing, with a raw OSError
        raise LfdPsoError(f"cannot write {path}: it is a folder; give a file name")
    tmp = _new_file(path)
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
