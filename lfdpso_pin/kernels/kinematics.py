"""A Pinocchio model's joints as the compiled kernel's joint table (no numba here).

The kernel's forward kinematics is Pinocchio's own recursion, ``oMi[j] = oMi[parent] *
jointPlacements[j] * M_j(q)``, on the model's own placements; only the joint motions ``M_j(q)`` of 1-dof
joints are written out: revolute about an axis (``JointModelRX/RY/RZ``, ``RevoluteUnaligned``), revolute
unbounded (``RUBX/RUBY/RUBZ``, ``RevoluteUnboundedUnaligned``: ``q`` holds ``(cos, sin)``) and prismatic
(``PX/PY/PZ``, ``PrismaticUnaligned``). A model with any other joint (free flyer, spherical, planar,
helical, mimic, composite) has no kernel (:func:`joint_table` returns None) and keeps Pinocchio and Coal.
The tests compare every placement and Jacobian with Pinocchio's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .shapes import placement_row

NONE, REVOLUTE, REVOLUTE_UNBOUNDED, PRISMATIC = 0, 1, 2, 3
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
_KINDS = (
    ("JointModelRevoluteUnboundedUnaligned", REVOLUTE_UNBOUNDED),
    ("JointModelRevoluteUnaligned", REVOLUTE),
    ("JointModelPrismaticUnaligned", PRISMATIC),
    ("JointModelRUB", REVOLUTE_UNBOUNDED),
    ("JointModelR", REVOLUTE),
    ("JointModelP", PRISMATIC),
)


@dataclass(frozen=True)
class JointTable:
    """The arrays of :func:`lfdpso_pin.kernels.compiled.evaluate`'s joint arguments (read-only)."""

    jtype: np.ndarray  # (nj,) int64
    jaxis: np.ndarray  # (nj, 3)
    jparent: np.ndarray  # (nj,) int64
    jplace: np.ndarray  # (nj, 12)
    jiq: np.ndarray  # (nj,) int64
    jiv: np.ndarray  # (nj,) int64
    nq: int
    nv: int

    def arrays(self) -> tuple:
        return self.jtype, self.jaxis, self.jparent, self.jplace, self.jiq, self.jiv


def _kind(shortname: str) -> tuple[int, tuple[float, float, float] | None] | None:
    """``(type, axis or None for an unaligned joint's own)`` of a joint's short name, None if unsupported."""
    for prefix, kind in _KINDS:
        if shortname.startswith(prefix):
            rest = shortname[len(prefix) :]
            if rest in _AXES:
                return kind, _AXES[rest]
            if prefix.endswith("Unaligned") and rest == "":
                return kind, None
    return None


def joint_table(model) -> JointTable | None:
    """The joint table of a ``pinocchio.Model``, or None when it has a joint the kernel does not move."""
    nj = model.njoints
    jtype = np.zeros(nj, dtype=np.int64)
    jaxis = np.zeros((nj, 3))
    jparent = np.zeros(nj, dtype=np.int64)
    jplace = np.zeros((nj, 12))
    jplace[0] = placement_row(model.jointPlacements[0])
    jiq = np.zeros(nj, dtype=np.int64)
    jiv = np.zeros(nj, dtype=np.int64)
    for j in range(1, nj):
        jm = model.joints[j]
        found = _kind(jm.shortname())
        if found is None or model.nvs[j] != 1:
            return None
        kind, axis = found
        if axis is None:  # an unaligned joint's own axis: its motion subspace (RevoluteUnboundedUnaligned has no .axis)
            jd = jm.createData()
            jm.calc(jd, pin.neutral(model))
            S = np.asarray(jd.S, dtype=float).ravel()
            axis = tuple(S[:3] if kind == PRISMATIC else S[3:])
        if kind == REVOLUTE_UNBOUNDED and model.nqs[j] != 2:
            return None
        jtype[j] = kind
        jaxis[j] = axis
        jparent[j] = model.parents[j]
        jplace[j] = placement_row(model.jointPlacements[j])
        jiq[j] = model.idx_qs[j]
        jiv[j] = model.idx_vs[j]
        if jparent[j] >= j:  # Pinocchio orders parents first; the recursion relies on it
            return None
    for a in (jtype, jaxis, jparent, jplace, jiq, jiv):
        a.setflags(write=False)
    return JointTable(jtype, jaxis, jparent, jplace, jiq, jiv, int(model.nq), int(model.nv))
