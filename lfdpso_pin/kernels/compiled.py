"""The compiled inner loop: forward kinematics of the collision primitives, their signed distances, gradients.

Private, and imported only when a kernel is first used (:mod:`lfdpso_pin.kernels.geometry` does it), so
that ``import lfdpso_pin`` never imports numba. Every function is ``numba.njit(cache=True)``: the first call
compiles it (seconds) and writes the machine code next to this file (or numba's user cache), later
processes load it. No ``fastmath``: the arithmetic is IEEE's, in a fixed order, so one input gives one
output, bit for bit, and a plan stays the same for a seed.

Layout (built by :mod:`lfdpso_pin.kernels.shapes` and :mod:`lfdpso_pin.kernels.kinematics`):

* joints ``j = 0 .. nj-1`` in Pinocchio's order (a parent before its children; 0 is the universe):
  ``jtype`` (0 none, 1 revolute, 2 revolute unbounded (cos, sin), 3 prismatic), ``jaxis`` (local unit
  axis), ``jparent``, ``jplace`` (``model.jointPlacements``: 9 rotation entries row-major, then the
  translation), ``jiq`` / ``jiv`` (first index in q and in the tangent vector);
* shapes ``s``: ``kind`` (SPHERE, CAPSULE, CYLINDER, BOX, CONE), ``prm`` (radius and half length; or the
  box's half sides; Coal's conventions: the axis is local z, a cone's apex at +half length), ``sjoint``
  (0: fixed in the world), ``slocal`` (placement in its joint's frame, 12 entries as ``jplace``) and
  ``sbound`` (radius of a sphere about its centre that holds it);
* pairs ``(pa[k], pb[k])`` grouped: group ``g`` has pairs ``gstart[g] .. gstart[g+1]-1`` and its value is
  the minimum over them (an obstacle's distance is the minimum over the links).

Signed distances are Coal's convention: negative inside, the normal ``n`` unit from the first shape to
the second, witness points ``p_a`` on the first and ``p_b`` on the second with ``p_b - p_a = d n``.
(One exception: a capsule whose axis's deepest point in a box, cylinder or cone lies on a ridge between
two faces gets the mixture of the faces' normals, the gradient of that depth, shorter than 1.) The
gradient of a group's penetration ``max(0, margin - d)`` is ``-dd/dq = n^T (J_a(p_a) - J_b(p_b))``, with
``J(p)`` the world-frame Jacobian of the material point at ``p`` (columns ``a_i x (p - o_i)`` of the
revolute joints that carry it, ``a_i`` of the prismatic ones).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .pairs import pair


# ----------------------------------------------------------------------------- kinematics
@njit(cache=True, error_model="numpy")
def _compose(R, t, i, L, k, out_R, out_t, o):
    """``out[o] = M[i] * L[k]`` for placements stored as 12 numbers (rotation row-major, translation).

    Scalar locals, not loops over the rows: the stores into one array cannot then alias the loads, and
    the compiler keeps all 21 inputs in registers (3x faster than the loop form, same sums in the same
    order, so the same bits).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
        R[i, 0],
        R[i, 1],
        R[i, 2],
        R[i, 3],
        R[i, 4],
        R[i, 5],
        R[i, 6],
        R[i, 7],
        R[i, 8],
    )
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = (
        L[k, 0],
        L[k, 1],
        L[k, 2],
        L[k, 3],
        L[k, 4],
        L[k, 5],
        L[k, 6],
        L[k, 7],
        L[k, 8],
    )
    b0, b1, b2 = L[k, 9], L[k, 10], L[k, 11]
    t0, t1, t2 = t[i, 0], t[i, 1], t[i, 2]
    out_R[o, 0] = r00 * a00 + r01 * a10 + r02 * a20
    out_R[o, 1] = r00 * a01 + r01 * a11 + r02 * a21
    out_R[o, 2] = r00 * a02 + r01 * a12 + r02 * a22
    out_R[o, 3] = r10 * a00 + r11 * a10 + r12 * a20
    out_R[o, 4] = r10 * a01 + r11 * a11 + r12 * a21
    out_R[o, 5] = r10 * a02 + r11 * a12 + r12 * a22
    out_R[o, 6] = r20 * a00 + r21 * a10 + r22 * a20
    out_R[o, 7] = r20 * a01 + r21 * a11 + r22 * a21
    out_R[o, 8] = r20 * a02 + r21 * a12 + r22 * a22
    out_t[o, 0] = t0 + r00 * b0 + r01 * b1 + r02 * b2
    out_t[o, 1] = t1 + r10 * b0 + r11 * b1 + r12 * b2
    out_t[o, 2] = t2 + r20 * b0 + r21 * b1 + r22 * b2


@njit(cache=True, error_model="numpy")
def _forward(q, jtype, jaxis, jparent, jplace, jiq, oR, ot, waxis, Mq):
    """Joint placements in the world (``oR`` 9 entries row-major, ``ot``) and world joint axes of one
    configuration: ``oMi[j] = oMi[parent] * jointPlacements[j] * M_j(q)``, as Pinocchio's FK. ``Mq``
    (1, 12): scratch for ``M_j(q)`` (its translation stays zero)."""
    for j in range(1, jtype.shape[0]):
        _compose(oR, ot, jparent[j], jplace, j, oR, ot, j)  # oMi[parent] * placement
        ax, ay, az = jaxis[j, 0], jaxis[j, 1], jaxis[j, 2]
        wx = oR[j, 0] * ax + oR[j, 1] * ay + oR[j, 2] * az
        wy = oR[j, 3] * ax + oR[j, 4] * ay + oR[j, 5] * az
        wz = oR[j, 6] * ax + oR[j, 7] * ay + oR[j, 8] * az
        waxis[j, 0], waxis[j, 1], waxis[j, 2] = wx, wy, wz
        t = jtype[j]
        if t == 3:  # prismatic: a translation along the axis
            v = q[jiq[j]]
            ot[j, 0] += wx * v
            ot[j, 1] += wy * v
            ot[j, 2] += wz * v
        elif t == 1 or t == 2:
            if t == 1:
                c, s = math.cos(q[jiq[j]]), math.sin(q[jiq[j]])
            else:
                c, s = q[jiq[j]], q[jiq[j] + 1]
            # Rodrigues: Rq = c I + s [a]x + (1 - c) a a^T
            C = 1.0 - c
            Mq[0, 0], Mq[0, 1], Mq[0, 2] = c + C * ax * ax, C * ax * ay - s * az, C * ax * az + s * ay
            Mq[0, 3], Mq[0, 4], Mq[0, 5] = C * ay * ax + s * az, c + C * ay * ay, C * ay * az - s * ax
            Mq[0, 6], Mq[0, 7], Mq[0, 8] = C * az * ax - s * ay, C * az * ay + s * ax, c + C * az * az
            _compose(oR, ot, j, Mq, 0, oR, ot, j)


@njit(cache=True, error_model="numpy")
def _place(sjoint, slocal, oR, ot, pose, moving_only):
    """World placements of the shapes (``pose[s]``: rotation row-major, then translation)."""
    for s in range(sjoint.shape[0]):
        j = sjoint[s]
        if moving_only and j == 0:
            continue
        _compose(oR, ot, j, slocal, s, pose, pose[:, 9:], s)


@njit(cache=True, error_model="numpy")
def _place_translations(sjoint, slocal, ot, oR, pose):
    """The translations alone of the moving shapes' world placements (``pose[s, 9:]``): the bounding-sphere
    test needs no more, and most pairs stop there. :func:`_compose`'s sums, so its bits (the full placement,
    when a pair needs it, writes them again)."""
    for s in range(sjoint.shape[0]):
        j = sjoint[s]
        if j == 0:
            continue
        b0, b1, b2 = slocal[s, 9], slocal[s, 10], slocal[s, 11]
        x = ot[j, 0] + oR[j, 0] * b0 + oR[j, 1] * b1 + oR[j, 2] * b2
        y = ot[j, 1] + oR[j, 3] * b0 + oR[j, 4] * b1 + oR[j, 5] * b2
        z = ot[j, 2] + oR[j, 6] * b0 + oR[j, 7] * b1 + oR[j, 8] * b2
        pose[s, 9], pose[s, 10], pose[s, 11] = x, y, z


@njit(cache=True, error_model="numpy")
def _add_point_jacobian(out, sign, j, px, py, pz, nx, ny, nz, jtype, jparent, jiv, ot, waxis):
    """``out += sign * n^T J(p)`` for a point ``p`` carried by joint ``j`` (every joint of its support)."""
    while j > 0:
        ax, ay, az = waxis[j, 0], waxis[j, 1], waxis[j, 2]
        if jtype[j] == 3:
            col = nx * ax + ny * ay + nz * az
        else:  # n . (a x (p - o))
            rx, ry, rz = px - ot[j, 0], py - ot[j, 1], pz - ot[j, 2]
            col = nx * (ay * rz - az * ry) + ny * (az * rx - ax * rz) + nz * (ax * ry - ay * rx)
        out[jiv[j]] += sign * col
        j = jparent[j]


@njit(cache=True, error_model="numpy")
def _init_world(nj, pose_fixed, sjoint):
    """Work arrays of one batch: joint frames (the universe's the identity) and shape placements with the
    fixed shapes' already in place."""
    oR = np.zeros((nj, 9))
    ot = np.zeros((nj, 3))
    waxis = np.zeros((nj, 3))
    oR[0, 0] = oR[0, 4] = oR[0, 8] = 1.0
    pose = pose_fixed.copy()
    return oR, ot, waxis, pose, np.zeros((1, 12))


@njit(cache=True, nogil=True, error_model="numpy")
def evaluate(
    Q,
    jtype,
    jaxis,
    jparent,
    jplace,
    jiq,
    jiv,
    kind,
    prm,
    sjoint,
    slocal,
    sbound,
    pose_fixed,
    pa,
    pb,
    gstart,
    gconst,
    cap,
    margin,
    want_grad,
    out_d,
    out_g,
):
    """Every group's signed distance (exact below ``cap``, ``cap`` above it) for a batch of configurations.

    ``out_d`` (B, G) receives ``min(gconst[g], cap, min over the group's pairs)``; a pair whose bounding
    spheres are at least the running minimum apart is skipped. With ``want_grad``, ``out_g`` (B, G, nv)
    (zeros on entry) receives ``-dd/dq`` of the closest pair of every group with ``d < margin`` (zero
    where the minimum is the constant ``gconst``). A group with an overlapping GJK pair (no depth) gets
    NaN and a zero gradient.

    A configuration's shapes are placed in two steps: their translations at once (the bounding-sphere test
    reads nothing else), their whole placements only when a first pair is measured: a swarm's configurations
    far from every obstacle never need the rotations. The translations are the same sums either way, so the
    same bits.
    """
    nj = jtype.shape[0]
    oR, ot, waxis, pose, Mq = _init_world(nj, pose_fixed, sjoint)
    G = gstart.shape[0] - 1
    for b in range(Q.shape[0]):
        _forward(Q[b], jtype, jaxis, jparent, jplace, jiq, oR, ot, waxis, Mq)
        # Translations first: where every bounding sphere is clear (most of a swarm's configurations) the
        # rotations are never needed.
        _place_translations(sjoint, slocal, ot, oR, pose)
        rotated = False
        for g in range(G):
            best = min(gconst[g], cap)
            kbest = -1
            overlap = False
            w = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for k in range(gstart[g], gstart[g + 1]):
                a, c = pa[k], pb[k]
                dx = pose[a, 9] - pose[c, 9]
                dy = pose[a, 10] - pose[c, 10]
                dz = pose[a, 11] - pose[c, 11]
                if math.sqrt(dx * dx + dy * dy + dz * dz) - sbound[a] - sbound[c] >= best:
                    continue
                if not rotated:  # the first pair measured of this configuration: the whole placements
                    _place(sjoint, slocal, oR, ot, pose, True)
                    rotated = True
                out = pair(kind, prm, pose, a, c, best)
                if out[0] < best:
                    best, kbest, w = out[0], k, out
                elif math.isnan(out[0]):
                    overlap = True
            if overlap:
                out_d[b, g] = math.nan
                continue
            out_d[b, g] = best
            if want_grad and kbest >= 0 and best < margin:
                row = out_g[b, g]
                _add_point_jacobian(
                    row, 1.0, sjoint[pa[kbest]], w[1], w[2], w[3], w[7], w[8], w[9], jtype, jparent, jiv, ot, waxis
                )
                _add_point_jacobian(
                    row, -1.0, sjoint[pb[kbest]], w[4], w[5], w[6], w[7], w[8], w[9], jtype, jparent, jiv, ot, waxis
                )


@njit(cache=True, nogil=True, error_model="numpy")
def placements(Q, jtype, jaxis, jparent, jplace, jiq, sjoint, slocal, pose_fixed):
    """World placements (B, S, 12) of every shape for a batch of configurations (for tests and viewers)."""
    nj = jtype.shape[0]
    oR, ot, waxis, pose, Mq = _init_world(nj, pose_fixed, sjoint)
    out = np.empty((Q.shape[0], sjoint.shape[0], 12))
    for b in range(Q.shape[0]):
        _forward(Q[b], jtype, jaxis, jparent, jplace, jiq, oR, ot, waxis, Mq)
        _place(sjoint, slocal, oR, ot, pose, True)
        out[b] = pose
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def pair_batch(kind, prm, poses, pa, pb):
    """``pair`` of shapes ``pa[k]``, ``pb[k]`` at placements ``poses[k]`` (K, S, 12), (K, 10) (for tests)."""
    out = np.empty((pa.shape[0], 10))
    for k in range(pa.shape[0]):
        r = pair(kind, prm, poses[k], pa[k], pb[k], math.inf)
        for i in range(10):
            out[k, i] = r[i]
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def bound_need(A, A0, D0, A1, D1, reach, thr, use_fixed):
    """Flat indices ``b G + g`` (ascending) of the (configuration, group) entries that no distance bound clears:
    ``D0[b, g] - |A[b] - A0[b]| . reach[g] < thr`` and, with ``use_fixed``, the same of ``(A1, D1)``."""
    B, nv = A.shape
    G = reach.shape[0]
    out = np.empty(B * G, dtype=np.int64)
    m = 0
    for b in range(B):
        for g in range(G):
            t = 0.0
            for v in range(nv):
                t += abs(A[b, v] - A0[b, v]) * reach[g, v]
            if not D0[b, g] - t < thr:
                continue
            if use_fixed:
                t = 0.0
                for v in range(nv):
                    t += abs(A[b, v] - A1[b, v]) * reach[g, v]
                if not D1[b, g] - t < thr:
                    continue
            out[m] = b * G + g
            m += 1
    return out[:m]
