"""Signed distances of pairs of primitives with witness points and normal (compiled; see :mod:`.compiled`).

Private, imported with the kernels on first use. :func:`pair` dispatches on the kinds: a sphere against
anything (the signed distance of its centre, minus its radius), two capsules (closest points of their
segments), a capsule against a box, cylinder or cone (a 1-D convex search on its axis), and the
other pairs (cylinders, boxes, cones among themselves) by GJK (:mod:`.gjk`), which measures them apart
and reports an overlap as NaN: its depth is Coal's (EPA) to give.
"""

from __future__ import annotations

import math

from numba import njit

from .gjk import gjk
from .point import _any_perpendicular, _sd_point
from .shapes import CAPSULE, SPHERE

#: The search on a capsule's axis stops when its best distance is certified within this of the minimum (m).
LINE_TOL = 1e-10


# ----------------------------------------------------------------------------- pairs
@njit(cache=True, error_model="numpy")
def _sphere_vs(kind, prm, pose, a, b):
    """Sphere ``a`` against any shape ``b``: the signed distance of its centre minus its radius (exact for
    a convex ``b``: the offset of a convex set by r has signed distance ``sd - r``)."""
    cx, cy, cz, r = pose[a, 9], pose[a, 10], pose[a, 11], prm[a, 0]
    s, gx, gy, gz = _sd_point(kind, prm, pose, b, cx, cy, cz)
    nx, ny, nz = -gx, -gy, -gz
    return (s - r, cx + r * nx, cy + r * ny, cz + r * nz, cx + s * nx, cy + s * ny, cz + s * nz, nx, ny, nz)


@njit(cache=True, error_model="numpy")
def _capsule_capsule(prm, pose, a, b):
    """Closest points of two segments (Ericson, Real-Time Collision Detection 5.1.9), minus the radii: Coal's
    capsule-capsule distance (also when the segments cross: then ``-(r_a + r_b)``)."""
    ha, hb = prm[a, 1], prm[b, 1]
    ux, uy, uz = pose[a, 2], pose[a, 5], pose[a, 8]
    vx, vy, vz = pose[b, 2], pose[b, 5], pose[b, 8]
    # Segments P(s) = A0 + s d1, Q(t) = B0 + t d2 with s, t in [0, 1].
    p0x, p0y, p0z = pose[a, 9] - ha * ux, pose[a, 10] - ha * uy, pose[a, 11] - ha * uz
    q0x, q0y, q0z = pose[b, 9] - hb * vx, pose[b, 10] - hb * vy, pose[b, 11] - hb * vz
    d1x, d1y, d1z = 2.0 * ha * ux, 2.0 * ha * uy, 2.0 * ha * uz
    d2x, d2y, d2z = 2.0 * hb * vx, 2.0 * hb * vy, 2.0 * hb * vz
    rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
    A = d1x * d1x + d1y * d1y + d1z * d1z
    E = d2x * d2x + d2y * d2y + d2z * d2z
    F = d2x * rx + d2y * ry + d2z * rz
    if A <= 1e-30 and E <= 1e-30:
        s = t = 0.0
    elif A <= 1e-30:
        s, t = 0.0, min(max(F / E, 0.0), 1.0)
    else:
        C = d1x * rx + d1y * ry + d1z * rz
        if E <= 1e-30:
            t, s = 0.0, min(max(-C / A, 0.0), 1.0)
        else:
            Bd = d1x * d2x + d1y * d2y + d1z * d2z
            den = A * E - Bd * Bd
            s = min(max((Bd * F - C * E) / den, 0.0), 1.0) if den > 1e-30 else 0.0
            t = (Bd * s + F) / E
            if t < 0.0:
                t, s = 0.0, min(max(-C / A, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((Bd - C) / A, 0.0), 1.0)
    c1x, c1y, c1z = p0x + s * d1x, p0y + s * d1y, p0z + s * d1z
    c2x, c2y, c2z = q0x + t * d2x, q0y + t * d2y, q0z + t * d2z
    wx, wy, wz = c2x - c1x, c2y - c1y, c2z - c1z
    L = math.sqrt(wx * wx + wy * wy + wz * wz)
    if L > 0.0:
        nx, ny, nz = wx / L, wy / L, wz / L
    else:  # crossing segments: the common perpendicular separates them fastest
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        m = math.sqrt(nx * nx + ny * ny + nz * nz)
        if m > 1e-12:
            nx, ny, nz = nx / m, ny / m, nz / m
        else:
            nx, ny, nz = _any_perpendicular(ux, uy, uz)
    ra, rb = prm[a, 0], prm[b, 0]
    return (
        L - ra - rb,
        c1x + ra * nx,
        c1y + ra * ny,
        c1z + ra * nz,
        c2x - rb * nx,
        c2y - rb * ny,
        c2z - rb * nz,
        nx,
        ny,
        nz,
    )


@njit(cache=True, error_model="numpy")
def _capsule_vs(kind, prm, pose, a, b, stop_above):
    """Capsule ``a`` against a convex shape ``b`` by a 1-D convex search on its axis.

    ``f(t) = sd_b(c + t u)`` on ``[-hl, hl]`` is convex (a convex function of an affine map), and the
    point distance's gradient ``g`` gives a subgradient ``g.u`` of it. The search keeps a bracket
    ``lo < hi`` with ``f'(lo) < 0 < f'(hi)``, steps by regula falsi on ``f'`` (Illinois' variant, with a
    bisection when the bracket stalls) and stops when the best value is within ``LINE_TOL`` of the lower
    bound where the two end tangents cross: a certificate, since a convex function lies above its
    tangents. Minus the radius that is the capsule's distance when apart; in penetration it is the depth
    of the deepest point of the axis, a lower bound of Coal's (EPA's) depth, which must move the whole
    capsule out (equal when one end dips into a face). Once that lower bound is at least
    ``stop_above`` the search stops (the pair is not the closest; witness points zero). In penetration
    the returned normal is the depth's gradient direction, shorter than 1 on a ridge (see below).
    """
    hl, r = prm[a, 1], prm[a, 0]
    cx, cy, cz = pose[a, 9], pose[a, 10], pose[a, 11]
    ux, uy, uz = pose[a, 2], pose[a, 5], pose[a, 8]
    lo, hi = -hl, hl
    fl, lx, ly, lz = _sd_point(kind, prm, pose, b, cx + lo * ux, cy + lo * uy, cz + lo * uz)
    dl = lx * ux + ly * uy + lz * uz
    fh, hx, hy, hz = _sd_point(kind, prm, pose, b, cx + hi * ux, cy + hi * uy, cz + hi * uz)
    dh = hx * ux + hy * uy + hz * uz
    bracket = dl < 0.0 < dh
    if dl >= 0.0:  # a subgradient >= 0 at the low end: the minimum is there
        t = lo
    elif dh <= 0.0:
        t = hi
    else:
        t, best = (lo, fl) if fl <= fh else (hi, fh)
        sl, sh = dl, dh  # the step's (Illinois-scaled) slopes; dl, dh stay true for the bound
        side, stalls = 0, 0
        for _ in range(100):
            tc = (fh - fl + dl * lo - dh * hi) / (dl - dh)
            bound = fl + dl * (tc - lo)
            if best - bound <= LINE_TOL:
                break
            if bound - r >= stop_above:
                return (bound - r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            width = hi - lo
            x = 0.5 * (lo + hi) if stalls >= 2 else lo - sl * width / (sh - sl)
            x = min(max(x, lo + 1e-6 * width), hi - 1e-6 * width)
            f, gx, gy, gz = _sd_point(kind, prm, pose, b, cx + x * ux, cy + x * uy, cz + x * uz)
            d = gx * ux + gy * uy + gz * uz
            if f < best:
                t, best = x, f
            if d < 0.0:
                lo, fl, dl, sl, lx, ly, lz = x, f, d, d, gx, gy, gz
                if side == -1:
                    sh *= 0.5
                side = -1
            elif d > 0.0:
                hi, fh, dh, sh, hx, hy, hz = x, f, d, d, gx, gy, gz
                if side == 1:
                    sl *= 0.5
                side = 1
            else:  # a zero subgradient: the minimum
                t, bracket = x, False
                break
            stalls = stalls + 1 if hi - lo > 0.5 * width else 0
            if hi - lo <= LINE_TOL:
                break
    px, py, pz = cx + t * ux, cy + t * uy, cz + t * uz
    s, gx, gy, gz = _sd_point(kind, prm, pose, b, px, py, pz)
    nx, ny, nz = -gx, -gy, -gz
    if bracket and s < 0.0:
        # Inside, sd is a maximum of pieces and the axis's deepest point may sit on a ridge between two
        # (slopes dl < 0 < dh): there the depth moves with the weights that keep the slope zero,
        # w dl + (1 - w) dh = 0, so its gradient is the mixture of the two pieces' (a vector shorter
        # than 1: the ridge point slides along the axis). Where f is smooth the two ends agree anyway.
        # The witness points sit on the ridge (where the tangents cross) along the mixture, so that the
        # point Jacobian at them gives exactly that gradient.
        w = dh / (dh - dl)
        mx, my, mz = -(w * lx + (1.0 - w) * hx), -(w * ly + (1.0 - w) * hy), -(w * lz + (1.0 - w) * hz)
        m = math.sqrt(mx * mx + my * my + mz * mz)
        tc = min(max((fh - fl + dl * lo - dh * hi) / (dl - dh), lo), hi)
        px, py, pz = cx + tc * ux, cy + tc * uy, cz + tc * uz
        if m > 1e-9:
            ex, ey, ez = mx / m, my / m, mz / m
        else:  # opposite faces balance (an axis through a slab): no direction moves the depth
            ex, ey, ez = nx, ny, nz
        return (s - r, px + r * ex, py + r * ey, pz + r * ez, px + s * ex, py + s * ey, pz + s * ez, mx, my, mz)
    return (s - r, px + r * nx, py + r * ny, pz + r * nz, px + s * nx, py + s * ny, pz + s * nz, nx, ny, nz)


@njit(cache=True, error_model="numpy")
def _by_gjk(kind, prm, pose, a, b, stop_above):
    st, d, pax, pay, paz, pbx, pby, pbz, nx, ny, nz = gjk(kind, prm, pose, a, b, stop_above)
    if st == 1:
        d = math.nan  # overlapping: the depth is EPA's
    return (d, pax, pay, paz, pbx, pby, pbz, nx, ny, nz)


@njit(cache=True, error_model="numpy")
def pair(kind, prm, pose, a, b, stop_above):
    """``(d, p_a (3), p_b (3), n (3))`` of shapes ``a`` and ``b`` (see :mod:`.compiled`'s conventions).

    ``d`` is NaN where a pair measured by GJK overlaps. Where it is at least ``stop_above`` it may be a
    lower bound only (GJK stops once it proves that; the witness points are then zeros).
    """
    ka, kb = kind[a], kind[b]
    swap = ka > kb
    if swap:
        a, b, ka, kb = b, a, kb, ka
    if ka == SPHERE:
        out = _sphere_vs(kind, prm, pose, a, b)
    elif ka == CAPSULE and kb == CAPSULE:
        out = _capsule_capsule(prm, pose, a, b)
    elif ka == CAPSULE:
        out = _capsule_vs(kind, prm, pose, a, b, stop_above)
    else:
        out = _by_gjk(kind, prm, pose, a, b, stop_above)
    if swap:
        return (out[0], out[4], out[5], out[6], out[1], out[2], out[3], -out[7], -out[8], -out[9])
    return out
