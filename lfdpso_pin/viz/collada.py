"""Collada (.dae) text made compact for the viewer's pages: its numbers written to a precision the eye cannot tell.

A Collada mesh stores its vertices, normals and texture coordinates as decimal text, seven or eight
significant digits each (the Panda's visual meshes: 10.5 MB of XML). Written to 1e-4 of each array's
extent (30 µm on a 30 cm link, far below a pixel) and normals to 1e-3 (0.06 degree), the same file
compresses to two thirds: what keeps a robot's page under 5 MB. Only the text of ``<float_array>``
elements changes; the structure, materials and indices are the file's. Private to :mod:`lfdpso_pin.viz`.
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np

#: Positions (and any array but normals) to this fraction of the array's extent.
RELATIVE_STEP = 1e-4
#: Normals (unit vectors) to this many decimals.
NORMAL_DECIMALS = 3

_FLOAT_ARRAY = re.compile(r"(<float_array\b[^>]*>)([^<]*)(</float_array>)")


def _decimals(head: str, x: np.ndarray) -> int:
    if "normal" in head.lower():
        return NORMAL_DECIMALS
    extent = float(np.ptp(x)) or float(np.abs(x).max()) or 1.0
    return max(0, math.ceil(-math.log10(RELATIVE_STEP * extent)))


def _compact_array(match: re.Match) -> str:
    head, body, tail = match.groups()
    try:
        x = np.array(body.split(), dtype=float)
    except ValueError:  # not plain numbers: leave it to the browser's loader as it is
        return match.group(0)
    if not x.size or not np.all(np.isfinite(x)):
        return match.group(0)
    d = _decimals(head, x)
    # Integers with a decimal exponent ("1262e-5"): xs:double text, read by three.js's parseFloat.
    q = np.round(x * 10.0**d).astype(np.int64).tolist()
    suffix = f"e-{d}" if d else ""
    return head + " ".join(f"{v}{suffix}" if v else "0" for v in q) + tail


@functools.lru_cache(maxsize=64)
def compact_collada(text: str) -> str:
    """``text`` (a Collada document) with every ``<float_array>`` rounded as the module says."""
    return _FLOAT_ARRAY.sub(_compact_array, text)


def compact_mesh_object(obj):
    """A MeshCat mesh object with its Collada text compacted in place (Pinocchio's or MeshCat's class); returned."""
    if hasattr(obj, "dae_raw"):  # pinocchio.visualize's DaeMeshGeometry
        obj.dae_raw = compact_collada(obj.dae_raw)
    elif getattr(obj, "mesh_format", None) == "dae" and isinstance(getattr(obj, "contents", None), str):
        obj.contents = compact_collada(obj.contents)
    return obj
