"""File I/O shared by plans, models and reports: ``.npz`` without pickles, atomic writes; C++ stderr captured.

Private module.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import stat
import sys
import tempfile
import threading
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import LfdPsoError
from .memory import check_memory

__all__ = [
    "npz_path",
    "read_npz",
    "read_npy",
    "parse_json",
    "atomic_path",
    "save_npz",
    "write_text",
    "check_output",
    "native_stderr",
]


def npz_path(path) -> Path:
    """The file ``np.savez(path, ...)`` writes: ``.npz`` is appended unless the name ends with it."""
    path = Path(path)
    return path if path.name.endswith(".npz") else path.with_name(path.name + ".npz")


def read_npz(path, what: str = "file", keys=None) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive, read without pickle, each bounded before it is read.

    ``path`` may omit the ``.npz`` that :func:`numpy.savez` appends (see :func:`npz_path`).
    Only the members named in ``keys`` are decompressed (a zero array added to a 1.5 MB file
    used to cost 1.7 GB although nothing read it); the header of every member is read, and a
    file with an object (pickled) member is refused whole. Before a member is read, the shape in its
    ``.npy`` header must account for exactly the size the archive declares for it (zipfile
    stops at that size: a member cannot decompress to more), and that size must fit in memory
    (:func:`lfdpso_pin._base.memory.check_memory`).

    Parameters
    ----------
    path : str or Path
    what : str
        How the file is called in error messages, e.g. ``"model file"``.
    keys : iterable of str, optional
        The members to read; absent ones are left out of the result (the caller says which it
        requires). Default: every member.

    Raises
    ------
    LfdPsoError
        A missing file, a member holding object arrays (which only pickle can read: refused), a
        member larger than it declares or than memory, or a file that is not an ``.npz``
        archive (a single ``.npy`` array, empty, truncated, other).
    """
    path = Path(path)
    if not path.is_file() and npz_path(path).is_file():
        path = npz_path(path)
    if not path.is_file():
        raise LfdPsoError(f"no such {what}: {path}")
    kind = _sniff(path)
    if kind == "npy":
        try:
            with open(path, "rb") as f:
                pickled = _npy_header(f)[1].hasobject
        except (OSError, ValueError):
            pickled = False
        if pickled:
            _refuse_pickled(path, "it")
    if kind != "zip":
        detail = {
            "text": "it is a plain text file",
            "npy": "it holds a single array",
            "pickle": "it is a pickle, which lfdpso_pin never loads",
        }.get(kind, "unknown format")
        raise LfdPsoError(f"{path} is not a .npz {what}: {detail}")
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        raise LfdPsoError(f"{path} is not a .npz {what}: {_first_line(exc)}") from None
    try:
        with archive:
            members = {i.filename[:-4]: i for i in archive.infolist() if i.filename.endswith(".npy")}
            for name, info in members.items():  # a file with pickled members is refused whole
                with archive.open(info) as f:  # only the header is decompressed
                    if _npy_header(f)[1].hasobject:
                        _refuse_pickled(path, name)
            wanted = members if keys is None else [k for k in keys if k in members]
            return {key: _read_member(archive, members[key], path, what) for key in wanted}
    except LfdPsoError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, NotImplementedError) as exc:
        raise LfdPsoError(f"{path} is a damaged .npz {what}: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _npy_header(f) -> tuple[tuple, np.dtype, int]:
    """Shape, dtype and header length of the ``.npy`` stream ``f`` (numpy's public header readers)."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
    elif version in ((2, 0), (3, 0)):
        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise ValueError(f"unknown .npy format version {version}")
    return shape, dtype, f.tell()


def _refuse_pickled(path, name: str):
    raise LfdPsoError(
        f"refusing to load {path}: {name} holds object arrays, which would need pickle; lfdpso_pin never unpickles"
    )


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path, what: str) -> np.ndarray:
    """One member of an open archive, checked against its declared size before it is allocated."""
    name = info.filename[:-4]
    with archive.open(info) as f:
        shape, dtype, header = _npy_header(f)
    if dtype.hasobject:
        _refuse_pickled(path, name)
    nbytes = math.prod(shape) * dtype.itemsize
    if header + nbytes != info.file_size:
        raise LfdPsoError(
            f"{path} is a damaged .npz {what}: {name} claims shape {shape} ({nbytes} bytes), "
            f"but the archive declares {info.file_size - header} bytes of data for it"
        )
    check_memory(nbytes, f"{path}: reading {name}")
    with archive.open(info) as f:
        return np.lib.format.read_array(f, allow_pickle=False)


def read_npy(path, what: str = "file") -> np.ndarray:
    """A single ``.npy`` array, without pickle, its header checked against the file size first.

    A 128-byte file whose header claims 10^12 elements is refused in one line instead of an
    8 TB allocation.
    """
    path = Path(path)
    if not path.is_file():
        raise LfdPsoError(f"no such {what}: {path}")
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            shape, dtype, header = _npy_header(f)
            if dtype.hasobject:
                _refuse_pickled(path, "it")
            nbytes = math.prod(shape) * dtype.itemsize
            if header + nbytes != size:
                raise LfdPsoError(
                    f"{path} is a damaged .npy {what}: its header claims shape {shape} ({nbytes} bytes), "
                    f"the file has {size - header}"
                )
            check_memory(nbytes, f"{path}: reading it")
            f.seek(0)
            return np.load(f, allow_pickle=False)
    except LfdPsoError:
        raise
    except (OSError, EOFError, ValueError) as exc:
        raise LfdPsoError(f"{path} is not a readable .npy {what}: {_first_line(exc)}") from None


#: Deepest nesting a JSON file of ours may have (a scene is 5 deep: obstacles, entry, rotation rows).
JSON_MAX_DEPTH = 32
#: Digits of the longest integer read as an int; longer ones read as floats (inf past 1.8e308), so
#: that a 400-digit integer reaches the finiteness checks instead of failing float() deep inside.
_JSON_INT_DIGITS = 18


def _json_int(text: str):
    return int(text) if len(text.lstrip("-")) <= _JSON_INT_DIGITS else float(text)


def parse_json(text: str, what: str):
    """JSON text parsed with bounds: nesting at most :data:`JSON_MAX_DEPTH`, long integers as floats.

    Raises
    ------
    LfdPsoError
        One line: invalid JSON (with its line and column), or nesting too deep (100k nested
        brackets used to raise a RecursionError, and deep data would fail wherever it is used).
    """
    too_deep = f"{what}: JSON nested deeper than {JSON_MAX_DEPTH} levels"
    try:
        content = json.loads(text, parse_int=_json_int, parse_constant=_json_constant)
    except json.JSONDecodeError as exc:
        raise LfdPsoError(f"{what}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:  # json's own limit (about 1000 levels), reached before ours is checked
        raise LfdPsoError(too_deep) from None
    except ValueError as exc:
        raise LfdPsoError(f"{what}: not valid JSON: {_first_line(exc)}") from None
    stack = [(content, 1)] if isinstance(content, (dict, list)) else []
    while stack:  # without recursion: what json accepted may be ~1000 levels deep
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node
        for child in children:
            if isinstance(child, (dict, list)):
                if depth + 1 > JSON_MAX_DEPTH:
                    raise LfdPsoError(too_deep)
                stack.append((child, depth + 1))
    return content


def _json_constant(name: str) -> float:
    """``NaN``, ``Infinity``, ``-Infinity``: Python's json reads them; they stay floats (checked later)."""
    return float(name.replace("Infinity", "inf"))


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


# ---------------------------------------------------------------------- what C++ code prints
#: File descriptor 2 is the process's: one redirection at a time (threads load robots and meshes too).
_STDERR_LOCK = threading.RLock()


class _Captured:
    """What C++ code wrote to file descriptor 2 inside :func:`native_stderr` (readable during and after)."""

    def __init__(self):
        self._sink = None
        self._text = ""

    def text(self) -> str:
        """Everything captured so far."""
        if self._sink is not None:
            self._sink.seek(0)
            return self._sink.read().decode("utf-8", "replace")
        return self._text

    def replay(self) -> None:
        """Write the captured text to ``sys.stderr``, as if it had never been captured."""
        if self.text():
            sys.stderr.write(self.text())


@contextlib.contextmanager
def native_stderr(replay: bool = True):
    """Capture what C++ code (urdfdom, Coal's mesh loader, Eigen) prints on file descriptor 2 meanwhile.

    Such text breaks the CLI's promise of one line per error: urdfdom prints its parse errors before
    Pinocchio raises, and Coal's loader prints Eigen's "too many iterations in Jacobi transform" 24
    times for a mesh scaled by 1e300. The caller quotes the text in its error, or, with ``replay``, it
    is written back to stderr when the block ends without an exception (nothing of the library's is lost).
    Without a usable fd 2 (embedded interpreters) nothing is captured.

    Yields
    ------
    object with ``text()`` and ``replay()``
    """
    captured = _Captured()
    with _STDERR_LOCK:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError, AttributeError):
            yield captured
            return
        with tempfile.TemporaryFile() as sink:
            captured._sink = sink
            os.dup2(sink.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                captured._text = captured.text()
                captured._sink = None
    if replay:
        captured.replay()


# ---------------------------------------------------------------------- YAML
def read_yaml(path, kind: str):
    """The plain data of a YAML file (PyYAML's safe loader: never Python objects), or a one-line error."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise LfdPsoError(f"{kind} file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"cannot read {kind} file {path}: {exc}") from None
    try:
        return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise LfdPsoError(f"{path}: not valid YAML{at}: {getattr(exc, 'problem', None) or 'parse error'}") from None
