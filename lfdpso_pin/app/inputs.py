"""The input files of a request: their content (the batch client reads and ships it) and their digests.

A plan records the SHA-256 of every file it depends on (the model and scene files, the files those name,
a URDF robot's URDF and meshes): a resumed batch plans a problem again when one changed.

Private module: the public face is :mod:`lfdpso_pin.batch`.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from ..errors import LfdPsoError


def read_inputs(settings) -> dict[str, bytes]:
    """The content of every input file of the settings (``model``, ``scene``), read here.

    The batch client reads them and ships the bytes, so that workers need no shared file system.
    """
    out = {}
    for name, paths in settings.files().items():
        contents = []
        for path in (paths,) if isinstance(paths, str) else paths:
            try:
                contents.append(Path(path).read_bytes())
            except OSError as exc:
                raise LfdPsoError(f"cannot read {name} file {path}: {exc.strerror or exc}") from None
        out[name] = contents[0] if isinstance(paths, str) else tuple(contents)
    return out


def input_digests(inputs: dict[str, bytes]) -> dict[str, str]:
    """SHA-256 of every input file's content: the plan report records them, and resume compares them.

    The digests of the files those name (``inputs[SCENE_FILES]``, see :func:`scene_file_digests`) are not
    among them: the report keeps them with the robot's, under ``"files"`` (:func:`plan_from_settings`).
    """

    def digest(v):
        return hashlib.sha256(v).hexdigest() if isinstance(v, bytes) else [digest(x) for x in v]

    return {k: digest(v) for k, v in sorted(inputs.items()) if k != SCENE_FILES}


# ---------------------------------------------------------------------- files the inputs name
#: Key of ``inputs`` holding the digests of the files that scene files name (meshes, point clouds), which the
#: batch client reads with the scenes.
SCENE_FILES = "scene_files"
_FILE_DIGESTS: dict = {}  # (path, inode, size, mtime) -> SHA-256: a file is hashed again only when it changed


def file_digests(paths) -> dict[str, str]:
    """SHA-256 of each file (``"missing"`` for one that cannot be read), by absolute path."""
    out = {}
    for path in paths:
        p = str(Path(path).resolve())
        try:
            st = os.stat(p)
            key = (p, st.st_ino, st.st_size, st.st_mtime_ns)
            if key not in _FILE_DIGESTS:
                if len(_FILE_DIGESTS) > 4096:  # bounded: a long-lived worker sees many files
                    _FILE_DIGESTS.clear()
                h = hashlib.sha256()
                with open(p, "rb") as f:
                    for chunk in iter(lambda: f.read(1 << 20), b""):
                        h.update(chunk)
                _FILE_DIGESTS[key] = h.hexdigest()
            out[p] = _FILE_DIGESTS[key]
        except OSError:
            out[p] = "missing"
    return out


def scene_file_digests(obstacles) -> dict[str, str]:
    """Digests of the files the obstacles were read from (a mesh's file, a point cloud's ``.npy``/``.ply``)."""
    return file_digests(sorted({o.path for o in obstacles if getattr(o, "path", None)}))


def robot_file_digests(robot, settings) -> dict[str, str]:
    """Digests of a URDF robot's files: the URDF and every mesh its geometry was built from.

    A preset's files are data of the installed packages, whose versions the batch checks.
    """
    from ..world.robot import ROBOT_NAMES

    limits = file_digests([settings.joint_limits]) if getattr(settings, "joint_limits", None) else {}
    if settings.robot in ROBOT_NAMES:
        return limits
    paths = [settings.robot, *([settings.srdf] if getattr(settings, "srdf", None) else [])]
    for gmodel in (robot.collision_model, robot.visual_model):
        for go in gmodel.geometryObjects if gmodel is not None else ():
            if go.meshPath and Path(go.meshPath).is_file():
                paths.append(go.meshPath)
    return {**file_digests(sorted(set(paths))), **limits}


def files_unchanged(recorded) -> bool:
    """Whether every file a plan recorded (``report.inputs_sha256["files"]``) still has its digest."""
    if not isinstance(recorded, dict) or not all(isinstance(k, str) for k in recorded):
        return False
    return file_digests(recorded) == recorded
