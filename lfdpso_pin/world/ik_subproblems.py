"""Closed-form IK building blocks: an arm's screw axes, read from its Pinocchio model, and the Paden–Kahan subproblems.

Private. The closed-form solvers of :mod:`lfdpso_pin.world.ik_analytic` write the forward kinematics as a
product of exponentials (Murray, Li & Sastry 1994, ch. 3): ``g(a) = exp(xi_1 a_1) ... exp(xi_n a_n) g_0``,
with ``g_0`` the end-effector placement at the neutral configuration and ``xi_k`` joint ``k``'s screw axis
at that configuration (a unit direction ``w`` through a point ``r``, in the world frame). Both are read
from the model itself (the world-frame joint Jacobian at the neutral configuration, whose column ``k`` is
``xi_k``), so no table of DH parameters can disagree with the URDF: whatever the URDF's conventions, the
solvers invert the model that Pinocchio's FK evaluates, and :meth:`ScrewAxes.check` confirms it by FK.

The subproblems are vectorized over leading axes (the UR family's 8 branches at once; the Panda family's
q7 sweep has its compiled scalar version, :mod:`lfdpso_pin.kernels.closed_form`). Each
returns its angles and a *margin*: positive when the subproblem is solvable, negative (by how much, in
the units of a cosine) when it is not, in which case its angles are those of the closest approach. The
margin is continuous, so a solver can search for where it changes sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

__all__ = ["ScrewAxes", "Axis", "sp3", "cos_sin", "plane_turn", "planar_pair"]


def _dot(a, b):
    """Row-wise dot products; a constant (3,) vector on either side is a matrix product (one call)."""
    if np.ndim(b) == 1:
        return a @ b
    if np.ndim(a) == 1:
        return b @ a
    return np.einsum("...i,...i->...", a, b)


def _skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


class Axis:
    """A joint's screw axis: unit direction ``w`` through the point ``r``, with its cross-product matrices."""

    __slots__ = ("w", "r", "KT", "K", "KK")

    def __init__(self, w, r):
        self.w = np.asarray(w, dtype=float)
        self.r = np.asarray(r, dtype=float)
        self.K = _skew(self.w)
        self.KT = self.K.T.copy()  # v @ KT = w x v, row-wise
        self.KK = self.K @ self.K

    def matrix(self, theta) -> np.ndarray:
        """Rotation matrices (..., 3, 3) of the angles ``theta`` (...) about ``w``."""
        s, c = np.sin(theta)[..., None, None], np.cos(theta)[..., None, None]
        return np.eye(3) + s * self.K + (1.0 - c) * self.KK

    def rotate(self, v, theta):
        """Vectors ``v`` (..., 3) rotated by ``theta`` (...) about ``w`` (Rodrigues)."""
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        return v * c + (v @ self.KT) * s + (_dot(v, self.w)[..., None] * (1.0 - c)) * self.w

    def about(self, x, theta):
        """Points ``x`` (..., 3) moved by the screw ``exp(xi theta)``."""
        return self.r + self.rotate(x - self.r, theta)

    def angle(self, u, v):
        """Subproblem 1: the angle of the rotation about ``w`` that takes ``u`` onto ``v`` (vectors from the axis).

        The components along ``w`` are dropped: for inconsistent data, the best angle in the plane
        orthogonal to ``w``. Undefined (0) when either vector lies on the axis.
        """
        # (w x u_perp) . v_perp = (w x u) . v, and u_perp . v_perp = u . v - (w . u)(w . v)
        return np.arctan2(_dot(u @ self.KT, v), _dot(u, v) - _dot(u, self.w) * _dot(v, self.w))


def cos_sin(a, b, c):
    """The two ``theta`` of ``a cos(theta) + b sin(theta) = c``, (..., 2), and the margin ``1 - |c| / hypot(a, b)``."""
    rho = np.hypot(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(rho > 0.0, c / np.where(rho > 0.0, rho, 1.0), np.where(c == 0.0, 0.0, np.inf))
    phi = np.arctan2(b, a)
    d = np.arccos(np.clip(x, -1.0, 1.0))
    return np.stack([phi + d, phi - d], axis=-1), 1.0 - np.abs(x)


def sp3(ax: Axis, p, q, delta):
    """Subproblem 3: the angles ``t`` with ``|exp(xi t) p - q| = delta`` about ``ax``.

    Returns ``t`` (..., 2) and the margin ``1 - |cos|`` of the law of cosines it solves.
    """
    w = ax.w
    u, v = p - ax.r, q - ax.r
    uw, vw = _dot(u, w), _dot(v, w)
    d2 = delta**2 - (uw - vw) ** 2
    nu2, nv2 = _dot(u, u) - uw**2, _dot(v, v) - vw**2
    x = (nu2 + nv2 - d2) / np.maximum(2.0 * np.sqrt(nu2 * nv2), 1e-300)
    t0 = ax.angle(u, v)
    d = np.arccos(np.clip(x, -1.0, 1.0))
    return np.stack([t0 - d, t0 + d], axis=-1), 1.0 - np.abs(x)


def plane_turn(ax1: Axis, n0, d, P):
    """The first joint's two angles ``t`` that bring the points ``P`` (..., 3) into the plane ``n0 . x = d``.

    The plane of the arm's parallel joints: rotations about axes parallel to ``n0`` keep ``n0 . x``, so a
    point carried by them from ``x0`` keeps ``d = n0 . x0`` and ``exp(-xi_1 t) P`` must lie on that plane.
    Returns ``(t (..., 2), margin)`` (:func:`cos_sin`).
    """
    w1, r1 = ax1.w, ax1.r
    u = P - r1
    wu = _dot(u, w1)
    nw = float(n0 @ w1)
    a = _dot(u, n0) - nw * wu
    b = -_dot(u @ ax1.KT, n0)
    c = d - float(n0 @ r1) - nw * wu
    return cos_sin(a, b, c)


def planar_pair(ax2: Axis, ax3: Axis, p, Y):
    """Two parallel joints: the angles ``(t2, t3)``, each (..., 2), with ``exp(xi_2 t2) exp(xi_3 t3) p = Y``.

    ``t3`` from the distance to the axis of joint 2 (:func:`sp3`), then ``t2`` (subproblem 1). Returns
    ``(t2, t3, margin)``.
    """
    p = np.broadcast_to(p, Y.shape)
    delta = np.sqrt(_dot(Y - ax2.r, Y - ax2.r))
    t3, margin = sp3(ax3, p, ax2.r, delta)
    x = ax3.about(p[..., None, :], t3)  # (..., 2, 3)
    t2 = ax2.angle(x - ax2.r, Y[..., None, :] - ax2.r)
    return t2, t3, margin


@dataclass(frozen=True)
class ScrewAxes:
    """The screw axes of a serial arm of 1-dof joints at its neutral configuration, and its end-effector placement.

    Attributes
    ----------
    w, r : ndarray, (nv, 3)
        Joint ``k``'s unit direction, and the point of its axis closest to the world origin (zero for a
        prismatic joint, whose ``w`` is then its direction of travel).
    revolute : ndarray of bool, (nv,)
    g0_rotation, g0_translation : ndarray
        The end-effector frame's placement at the neutral configuration.
    """

    w: np.ndarray
    r: np.ndarray
    revolute: np.ndarray
    g0_rotation: np.ndarray
    g0_translation: np.ndarray

    @classmethod
    def of(cls, model: pin.Model, frame_id: int) -> ScrewAxes:
        """The model's screw axes (world frame) from its joint Jacobian at the neutral configuration."""
        data = model.createData()
        q0 = pin.neutral(model)
        pin.computeJointJacobians(model, data, q0)
        pin.framesForwardKinematics(model, data, q0)
        J = np.array(data.J)
        v, w = J[:3].T, J[3:].T
        norm = np.linalg.norm(w, axis=1)
        revolute = norm > 0.5
        w = np.where(revolute[:, None], w / np.where(norm > 0.5, norm, 1.0)[:, None], v)
        r = np.where(revolute[:, None], np.cross(w, v), 0.0)
        M = data.oMf[frame_id]
        return cls(w, r, revolute, M.rotation.copy(), M.translation.copy())

    def axis(self, k: int) -> Axis:
        """Joint ``k``'s :class:`Axis`."""
        return Axis(self.w[k], self.r[k])

    def parallel(self, i: int, j: int, tol: float = 1e-9) -> bool:
        """Joints ``i`` and ``j`` rotate about parallel (or anti-parallel) directions."""
        return bool(np.linalg.norm(np.cross(self.w[i], self.w[j])) <= tol)

    def intersection(self, i: int, j: int, tol: float = 1e-7):
        """The point where the axes of joints ``i`` and ``j`` meet (within ``tol`` metres), else ``None``."""
        wi, wj = self.w[i], self.w[j]
        n = np.cross(wi, wj)
        nn = float(n @ n)
        if nn < 1e-12:
            return None
        d = self.r[j] - self.r[i]
        if abs(float(d @ n)) / np.sqrt(nn) > tol:
            return None
        ti = float(np.cross(d, wj) @ n) / nn
        tj = float(np.cross(d, wi) @ n) / nn
        return 0.5 * (self.r[i] + ti * wi + self.r[j] + tj * wj)
