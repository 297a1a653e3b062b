"""Joint angles and Pinocchio configurations of a fixed-base arm, and its joint-angle limits.

Pinocchio's configuration vector ``q`` (``nq``) holds a continuous (unbounded revolute) joint as a
``(cos, sin)`` pair, while its tangent vector has one entry per degree of freedom (``nv``). A
:class:`JointMap` converts between the two, vectorized over leading axes; a
:class:`~lfdpso_pin.robot.Robot` owns one and gives its conversion to its IK solver (a plain object:
the solver then holds no reference back to the robot).
"""

from __future__ import annotations

import numpy as np

from ..errors import RobotLoadError

__all__ = ["JointMap"]


class JointMap:
    """The angle <-> configuration maps of ``model`` (1-dof revolute, prismatic and continuous joints).

    Attributes
    ----------
    nq, nv : int
    continuous : tuple of (int, int)
        ``(idx_q, idx_v)`` of every continuous joint.
    lower, upper : ndarray, (nv,)
        Joint-angle limits; ``-inf`` / ``+inf`` for continuous joints.

    Raises
    ------
    RobotLoadError
        For a joint that is not 1-dof.
    """

    def __init__(self, model):
        self.nq, self.nv = model.nq, model.nv
        continuous = []  # (idx_q, idx_v) of every continuous joint
        for j in range(1, model.njoints):
            nq_j, nv_j, short = model.nqs[j], model.nvs[j], model.joints[j].shortname()
            if nq_j == 2 and nv_j == 1 and short.startswith("JointModelRUB"):
                continuous.append((model.idx_qs[j], model.idx_vs[j]))
            elif not (nq_j == 1 and nv_j == 1):
                raise RobotLoadError(
                    f"joint {model.names[j]!r} ({short}, nq={nq_j}, nv={nv_j}) is not supported: only 1-dof "
                    "revolute, prismatic and continuous joints (a fixed-base arm)"
                )
        self.continuous = tuple(continuous)
        # Index maps between angles (nv) and configurations (nq), for vectorized conversion.
        cq = [iq for iq, _ in continuous]
        cv = [iv for _, iv in continuous]
        plain_v = sorted(set(range(model.nv)) - set(cv))
        plain_q = [model.idx_qs[j] for j in range(1, model.njoints) if model.idx_vs[j] in plain_v]
        self.plain_q, self.plain_v = np.array(plain_q, dtype=int), np.array(plain_v, dtype=int)
        self.cont_q, self.cont_v = np.array(cq, dtype=int), np.array(cv, dtype=int)
        self.lower = np.full(model.nv, -np.inf)
        self.upper = np.full(model.nv, np.inf)
        self.lower[self.plain_v] = np.asarray(model.lowerPositionLimit)[self.plain_q]
        self.upper[self.plain_v] = np.asarray(model.upperPositionLimit)[self.plain_q]

    def configuration(self, angles) -> np.ndarray:
        """Joint angles (..., nv) -> Pinocchio configurations (..., nq) (see :meth:`Robot.configuration`)."""
        a = np.asarray(angles, dtype=float)
        if not self.continuous:
            return a.copy()
        if a.shape[-1:] != (self.nv,):
            raise RobotLoadError(f"angles must have shape (..., {self.nv}), got {a.shape}")
        q = np.empty((*a.shape[:-1], self.nq))
        q[..., self.plain_q] = a[..., self.plain_v]
        q[..., self.cont_q] = np.cos(a[..., self.cont_v])
        q[..., self.cont_q + 1] = np.sin(a[..., self.cont_v])
        return q

    def angles(self, q) -> np.ndarray:
        """Pinocchio configurations (..., nq) -> joint angles (..., nv) (see :meth:`Robot.angles`)."""
        q = np.asarray(q, dtype=float)
        if not self.continuous:
            return q.copy()
        if q.shape[-1:] != (self.nq,):
            raise RobotLoadError(f"configurations must have shape (..., {self.nq}), got {q.shape}")
        a = np.empty((*q.shape[:-1], self.nv))
        a[..., self.plain_v] = q[..., self.plain_q]
        a[..., self.cont_v] = np.arctan2(q[..., self.cont_q + 1], q[..., self.cont_q])
        return a
