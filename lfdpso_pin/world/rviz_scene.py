"""RViz's *Scene Geometry* text files (``.scene``, ``PlanningScene::saveGeometryToStream``) as obstacles.

Private: :func:`lfdpso_pin.world.moveit.load_planning_scene` reads them (see its module docstring).
"""

from __future__ import annotations

import math
import re
import warnings

import pinocchio as pin

from ..errors import LfdPsoError
from .ros_messages import _IDENTITY, MAX_SHAPES, _names, _pose, _primitive


def _scene_text(text: str, what: str) -> list:
    """The obstacles of RViz's scene-geometry text (old and new formats, as MoveIt tells them)."""
    lines = text.splitlines()
    if not lines:
        raise LfdPsoError(f"{what}: empty .scene file")
    rest = "\n".join(lines[1:])  # line 1 is the scene's name
    # MoveIt's rule: the line after the first "* id" holds spaces in the new format (the object's
    # pose, "x y z") and a single number (the shape count) in the old one.
    after = rest.split("\n")
    star = next((i for i, ln in enumerate(after) if ln.startswith("*")), None)
    new_format = star is not None and star + 1 < len(after) and " " in after[star + 1].strip()
    tokens = _Tokens(rest, what)
    objects, total = {}, 0  # id -> its obstacles; a later object of an id replaces the earlier, as in MoveIt
    while True:
        marker = tokens.word("'*' (an object) or '.' (the end)")
        if marker == ".":
            if not objects:
                warnings.warn(f"{what}: the scene has no objects", stacklevel=3)
            return [o for obs in objects.values() for o in obs]
        if marker != "*":
            raise LfdPsoError(f"{what}: unknown marker {marker!r} (line {tokens.line}); expected '*' or '.'")
        oid = tokens.rest_of_line() or f"object_{len(objects)}"
        where = f"{what}: object {oid!r}"
        top = tokens.pose(where) if new_format else _IDENTITY
        count = tokens.integer(f"{where} shape count")
        total += count
        if total > MAX_SHAPES:
            raise LfdPsoError(f"{where}: over {MAX_SHAPES} shapes in the scene; a scene holds at most {MAX_SHAPES}")
        if count == 0:
            raise LfdPsoError(f"{where}: no shapes specified (a shape count of 0)")
        shapes = []
        for j in range(count):
            kind = tokens.word(f"{where} shape {j} type").lower()
            if kind == "box":
                dims = [tokens.number(f"{where} box size") for _ in range(3)]
            elif kind == "sphere":
                dims = [tokens.number(f"{where} sphere radius")]
            elif kind in ("cylinder", "cone"):
                radius, length = (tokens.number(f"{where} {kind} {f}") for f in ("radius", "length"))
                dims = [length, radius]  # the SolidPrimitive's order
            elif kind in ("mesh", "plane"):
                raise LfdPsoError(
                    f"{where}: {kind} shapes of .scene files are not read; give a mesh as a file in a JSON or "
                    "YAML scene"
                )
            else:
                raise LfdPsoError(f"{where}: unknown shape type {kind!r}; known: box, sphere, cylinder, cone")
            local = tokens.pose(f"{where} shape {j}")
            for c in "rgba":
                tokens.number(f"{where} shape {j} colour {c}")
            shapes.append((kind, dims, local))
        if new_format:
            for j in range(tokens.integer(f"{where} subframe count")):
                tokens.word(f"{where} subframe {j} name")
                tokens.pose(f"{where} subframe {j}")
        if oid in objects:
            warnings.warn(f"{where} is given twice; the later one replaces the earlier, as in MoveIt", stacklevel=3)
            del objects[oid]
        objects[oid] = [
            _primitive(kind, dims, top * local, name, where)
            for name, (kind, dims, local) in zip(_names(oid, len(shapes)), shapes)
        ]


class _Tokens:
    """Whitespace-separated tokens of a text, with line numbers for the messages."""

    def __init__(self, text: str, what: str):
        self.what = what
        self._lines = text.split("\n")
        self._i, self._words = -1, []
        self.line = 1

    def _fill(self, what: str):
        while not self._words:
            self._i += 1
            if self._i >= len(self._lines):
                raise LfdPsoError(f"{self.what}: ends before {what} (no final '.')")
            self._words = self._lines[self._i].split()
            self.line = self._i + 2  # +1 for 1-based, +1 for the name line

    def word(self, what: str) -> str:
        self._fill(what)
        return self._words.pop(0)

    def rest_of_line(self) -> str:
        words, self._words = self._words, []
        return " ".join(words).strip()

    def number(self, what: str) -> float:
        w = self.word(what)
        try:
            x = float(w)
        except ValueError:
            raise LfdPsoError(f"{what}: {w!r} is not a number (line {self.line})") from None
        if not math.isfinite(x):
            raise LfdPsoError(f"{what} is not finite ({w}, line {self.line})")
        return x

    def integer(self, what: str) -> int:
        w = self.word(what)
        if not re.fullmatch(r"[0-9]{1,9}", w):  # ASCII digits: str.isdigit() takes "²", which int() refuses
            raise LfdPsoError(f"{what}: {w!r} is not a count (line {self.line})")
        return int(w)

    def pose(self, what: str) -> pin.SE3:
        p = [self.number(f"{what} position") for _ in range(3)]
        q = [self.number(f"{what} orientation") for _ in range(4)]
        return _pose(p, q, what)
