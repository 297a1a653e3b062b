"""Compiled closed-form IK: the Panda family's 8 branches at every q7 of a sweep, in one call.

Private, imported only when :class:`lfdpso_pin.world.ik_analytic.PandaFamilyIK` first solves (numba is
never imported by ``import lfdpso_pin``). The same product-of-exponentials solution as that class's
docstring gives, written with scalar 3-vectors (tuples) so that a sample costs no allocation: per q7,
the elbow from the shoulder-wrist distance (subproblem 3), the 5th and 6th joints from where the
shoulder lies seen from the 6th link (subproblem 2), the 1st and 2nd from the direction of the 3rd
axis (subproblem 2), the 3rd from a vector across it (subproblem 1). numpy's version of these
subproblems (:mod:`lfdpso_pin.world.ik_subproblems`) serves the UR family and 3-joint arms, one target
at a time; the sweep solves hundreds of 6-joint problems per target, where numpy's per-call overhead
was two thirds of the time. No ``fastmath``: IEEE arithmetic in a fixed order, one input, one output.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _rot(w, v, theta):
    """``v`` rotated by ``theta`` about the unit vector ``w`` (Rodrigues)."""
    c, s = math.cos(theta), math.sin(theta)
    k = _dot(w, v) * (1.0 - c)
    x = _cross(w, v)
    return (v[0] * c + x[0] * s + w[0] * k, v[1] * c + x[1] * s + w[1] * k, v[2] * c + x[2] * s + w[2] * k)


@njit(cache=True, inline="always")
def _about(w, r, x, theta):
    """The point ``x`` moved by ``exp(xi theta)`` about the axis (``w``, through ``r``)."""
    y = _rot(w, (x[0] - r[0], x[1] - r[1], x[2] - r[2]), theta)
    return (y[0] + r[0], y[1] + r[1], y[2] + r[2])


@njit(cache=True, inline="always")
def _mat(M, v):
    return (
        M[0, 0] * v[0] + M[0, 1] * v[1] + M[0, 2] * v[2],
        M[1, 0] * v[0] + M[1, 1] * v[1] + M[1, 2] * v[2],
        M[2, 0] * v[0] + M[2, 1] * v[1] + M[2, 2] * v[2],
    )


@njit(cache=True, inline="always")
def _mat_t(M, v):
    return (
        M[0, 0] * v[0] + M[1, 0] * v[1] + M[2, 0] * v[2],
        M[0, 1] * v[0] + M[1, 1] * v[1] + M[2, 1] * v[2],
        M[0, 2] * v[0] + M[1, 2] * v[1] + M[2, 2] * v[2],
    )


@njit(cache=True, inline="always")
def _angle(w, u, v):
    """Subproblem 1: the rotation about ``w`` that takes ``u`` onto ``v`` (components along ``w`` dropped)."""
    return math.atan2(_dot(_cross(w, u), v), _dot(u, v) - _dot(u, w) * _dot(v, w))


@njit(cache=True, inline="always")
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def _sp2_ab(c12, u2, v1):
    """Subproblem 2's components along the two axes: ``c = alpha w1 + beta w2 + gamma (w1 x w2)``."""
    den = c12 * c12 - 1.0
    return (c12 * u2 - v1) / den, (c12 * v1 - u2) / den


@njit(cache=True)
def panda_branches(W, P, WP, R, p, t, Q, margin):
    """Angles ``Q`` (S, 8, 7) of the 8 branches at the q7 values ``t`` (S,), and solvability margins (S, 8).

    ``W``, ``P`` (7, 3): the joints' unit directions and axis points at the neutral configuration; ``(R, p)``
    the target composed with the inverse of the neutral end-effector placement (``R = R* R0^T``,
    ``p = p* - R p0``); ``WP`` (3, 3) rows: the shoulder point, the wrist point, a unit vector across the
    3rd axis. Branch ``(i4 * 2 + i56) * 2 + i12``: the elbow, wrist and shoulder roots. Margins as
    :mod:`lfdpso_pin.world.ik_subproblems`' (negative: unsolvable, the angles those of the closest approach).
    """
    w1, w2, w3, w4, w5, w6, w7 = (
        (W[0, 0], W[0, 1], W[0, 2]),
        (W[1, 0], W[1, 1], W[1, 2]),
        (W[2, 0], W[2, 1], W[2, 2]),
        (W[3, 0], W[3, 1], W[3, 2]),
        (W[4, 0], W[4, 1], W[4, 2]),
        (W[5, 0], W[5, 1], W[5, 2]),
        (W[6, 0], W[6, 1], W[6, 2]),
    )
    r4 = (P[3, 0], P[3, 1], P[3, 2])
    r7 = (P[6, 0], P[6, 1], P[6, 2])
    S = (WP[0, 0], WP[0, 1], WP[0, 2])
    W0 = (WP[1, 0], WP[1, 1], WP[1, 2])
    m3 = (WP[2, 0], WP[2, 1], WP[2, 2])
    c12 = _dot(w1, w2)
    cr12 = _cross(w1, w2)
    n12 = _dot(cr12, cr12)
    c56 = _dot(w5, w6)
    cr56 = _cross(w5, w6)
    n56 = _dot(cr56, cr56)
    for k in range(t.shape[0]):
        q7 = t[k]
        # G = (R, p) exp(-xi_7 q7): x -> R (r7 + Rot7(-q7)(x - r7)) + p
        wr = _about(w7, r7, W0, -q7)
        Wg = _mat(R, wr)
        Wg = (Wg[0] + p[0], Wg[1] + p[1], Wg[2] + p[2])  # the wrist point at the goal
        d = (Wg[0] - S[0], Wg[1] - S[1], Wg[2] - S[2])
        delta2 = _dot(d, d)
        # Z = G^-1 S: the shoulder seen from the 6th link's neutral frame
        y = _mat_t(R, (S[0] - p[0], S[1] - p[1], S[2] - p[2]))
        Z = _about(w7, r7, y, q7)
        # subproblem 3 about the 4th axis: |exp(xi_4 q4) W0 - S| = delta
        u = (W0[0] - r4[0], W0[1] - r4[1], W0[2] - r4[2])
        v = (S[0] - r4[0], S[1] - r4[1], S[2] - r4[2])
        uw, vw = _dot(u, w4), _dot(v, w4)
        d2 = delta2 - (uw - vw) ** 2
        nu2, nv2 = _dot(u, u) - uw * uw, _dot(v, v) - vw * vw
        x = (nu2 + nv2 - d2) / max(2.0 * math.sqrt(max(nu2 * nv2, 0.0)), 1e-300)
        m4 = 1.0 - abs(x)
        t0 = _angle(w4, u, v)
        dd = math.acos(min(max(x, -1.0), 1.0))
        for i4 in range(2):
            q4 = t0 - dd if i4 == 0 else t0 + dd
            s4 = _about(w4, r4, S, -q4)
            # subproblem 2 about the 5th (outer) and 6th (inner) axes through W0: exp5 exp6 Z = s4
            uu = (Z[0] - W0[0], Z[1] - W0[1], Z[2] - W0[2])
            vv = (s4[0] - W0[0], s4[1] - W0[1], s4[2] - W0[2])
            a56, b56 = _sp2_ab(c56, _dot(uu, w6), _dot(vv, w5))
            luu = max(_dot(uu, uu), 1e-300)
            g2n = luu - a56 * a56 - b56 * b56 - 2.0 * a56 * b56 * c56
            m56 = g2n / luu
            gam = math.sqrt(max(g2n, 0.0) / n56)
            for i56 in range(2):
                sg = gam if i56 == 0 else -gam
                cc = (
                    a56 * w5[0] + b56 * w6[0] + sg * cr56[0],
                    a56 * w5[1] + b56 * w6[1] + sg * cr56[1],
                    a56 * w5[2] + b56 * w6[2] + sg * cr56[2],
                )
                q5 = _angle(w5, cc, vv)
                q6 = _angle(w6, uu, cc)
                # R123 = G_R Rot6(-q6) Rot5(-q5) Rot4(-q4), applied to w3 and m3
                a3 = _mat(R, _rot(w7, _rot(w6, _rot(w5, _rot(w4, w3, -q4), -q5), -q6), -q7))
                am = _mat(R, _rot(w7, _rot(w6, _rot(w5, _rot(w4, m3, -q4), -q5), -q6), -q7))
                # subproblem 2 about the 1st (outer) and 2nd (inner) axes: exp1 exp2 w3 = a3 (directions)
                a12, b12 = _sp2_ab(c12, _dot(w3, w2), _dot(a3, w1))
                g2 = 1.0 - a12 * a12 - b12 * b12 - 2.0 * a12 * b12 * c12
                gm = math.sqrt(max(g2, 0.0) / n12)
                for i12 in range(2):
                    sh = gm if i12 == 0 else -gm
                    c2 = (
                        a12 * w1[0] + b12 * w2[0] + sh * cr12[0],
                        a12 * w1[1] + b12 * w2[1] + sh * cr12[1],
                        a12 * w1[2] + b12 * w2[2] + sh * cr12[2],
                    )
                    q1 = _angle(w1, c2, a3)
                    q2 = _angle(w2, w3, c2)
                    q3 = _angle(w3, m3, _rot(w2, _rot(w1, am, -q1), -q2))
                    b = (i4 * 2 + i56) * 2 + i12
                    Q[k, b, 0] = _wrap(q1)
                    Q[k, b, 1] = _wrap(q2)
                    Q[k, b, 2] = _wrap(q3)
                    Q[k, b, 3] = _wrap(q4)
                    Q[k, b, 4] = _wrap(q5)
                    Q[k, b, 5] = _wrap(q6)
                    Q[k, b, 6] = _wrap(q7)
                    margin[k, b] = min(m4, m56, g2)


def solve(W, P, WP, R, p, t) -> tuple[np.ndarray, np.ndarray]:
    """:func:`panda_branches` with its outputs allocated: ``(Q (S, 8, 7), margin (S, 8))``."""
    t = np.ascontiguousarray(t, dtype=float)
    Q = np.empty((len(t), 8, 7))
    margin = np.empty((len(t), 8))
    panda_branches(W, P, WP, np.ascontiguousarray(R), np.ascontiguousarray(p), t, Q, margin)
    return Q, margin
