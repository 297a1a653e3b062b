"""GJK distance between two convex primitives, from their support points (compiled; see :mod:`.compiled`).

Private, imported with the kernels on first use. Gilbert-Johnson-Keerthi on the Minkowski difference
``A - B``: the closest point ``v`` of a simplex of support points to the origin (Ericson's Voronoi-region
tests, Real-Time Collision Detection 5.1.5-5.1.6), a new support point along ``-v``, until the duality
gap ``|v| - v.w / |v|`` (an upper minus a lower bound of the distance) is below :data:`GJK_TOL`. The same
algorithm as Coal's GJK, at a tighter tolerance (Coal's is 1e-6, relative). It measures shapes that are
apart; when the origin is inside the simplex the shapes overlap, and the depth is EPA's (Coal's) to give.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .point import _local, _rotate
from .shapes import BOX, CAPSULE, CYLINDER, SPHERE

#: Stop when the distance's upper and lower bounds are this close (m).
GJK_TOL = 1e-10
#: Most GJK iterations (curved shapes converge linearly; the gap then bounds the error).
GJK_MAX_ITER = 128


@njit(cache=True, error_model="numpy")
def support(kind, prm, pose, s, dx, dy, dz):
    """The world point of shape ``s`` farthest along the direction ``d`` (ties: the + side)."""
    lx, ly, lz = _local(pose, s, dx + pose[s, 9], dy + pose[s, 10], dz + pose[s, 11])  # R^T d
    k = kind[s]
    sz = 1.0 if lz >= 0.0 else -1.0
    if k == SPHERE or k == CAPSULE:
        n = math.sqrt(lx * lx + ly * ly + lz * lz)
        r = prm[s, 0]
        if n > 0.0:
            px, py, pz = r * lx / n, r * ly / n, r * lz / n
        else:
            px, py, pz = r, 0.0, 0.0
        if k == CAPSULE:
            pz += sz * prm[s, 1]
    elif k == CYLINDER:
        rho = math.sqrt(lx * lx + ly * ly)
        r = prm[s, 0]
        if rho > 0.0:
            px, py = r * lx / rho, r * ly / rho
        else:
            px, py = 0.0, 0.0
        pz = sz * prm[s, 1]
    elif k == BOX:
        px = prm[s, 0] if lx >= 0.0 else -prm[s, 0]
        py = prm[s, 1] if ly >= 0.0 else -prm[s, 1]
        pz = prm[s, 2] * sz
    else:  # cone: the apex or a point of the base rim
        r, hl = prm[s, 0], prm[s, 1]
        rho = math.sqrt(lx * lx + ly * ly)
        if lz * hl >= r * rho - lz * hl:
            px, py, pz = 0.0, 0.0, hl
        elif rho > 0.0:
            px, py, pz = r * lx / rho, r * ly / rho, -hl
        else:
            px, py, pz = 0.0, 0.0, -hl
    wx, wy, wz = _rotate(pose, s, px, py, pz)
    return wx + pose[s, 9], wy + pose[s, 10], wz + pose[s, 11]


@njit(cache=True, error_model="numpy")
def _triangle(W, i, j, k):
    """Barycentric weights of the point of triangle ``W[i], W[j], W[k]`` closest to the origin (Ericson 5.1.5)."""
    ax, ay, az = W[i, 0], W[i, 1], W[i, 2]
    abx, aby, abz = W[j, 0] - ax, W[j, 1] - ay, W[j, 2] - az
    acx, acy, acz = W[k, 0] - ax, W[k, 1] - ay, W[k, 2] - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bx, by, bz = W[j, 0], W[j, 1], W[j, 2]
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3) if d1 - d3 > 0.0 else 0.0
        return 1.0 - v, v, 0.0
    cx, cy, cz = W[k, 0], W[k, 1], W[k, 2]
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6) if d2 - d6 > 0.0 else 0.0
        return 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        e = (d4 - d3) + (d5 - d6)
        w = (d4 - d3) / e if e > 0.0 else 0.0
        return 0.0, 1.0 - w, w
    s = va + vb + vc
    if not s > 0.0:  # a flat (collinear) triangle: its closest point is on an edge
        return _flat_triangle(W, i, j, k)
    v, w = vb / s, vc / s
    return 1.0 - v - w, v, w


@njit(cache=True, error_model="numpy")
def _segment(W, i, j):
    """Weight t of W[j] in the point of segment W[i]-W[j] closest to the origin."""
    ex, ey, ez = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    ee = ex * ex + ey * ey + ez * ez
    if not ee > 0.0:
        return 0.0
    return min(max(-(W[i, 0] * ex + W[i, 1] * ey + W[i, 2] * ez) / ee, 0.0), 1.0)


@njit(cache=True, error_model="numpy")
def _flat_triangle(W, i, j, k):
    """The closest of the three edges of a degenerate triangle, as barycentric weights."""
    best, out = np.inf, (1.0, 0.0, 0.0)
    for e in range(3):
        if e == 0:
            p, q = i, j
        elif e == 1:
            p, q = i, k
        else:
            p, q = j, k
        t = _segment(W, p, q)
        x = (1 - t) * W[p, 0] + t * W[q, 0]
        y = (1 - t) * W[p, 1] + t * W[q, 1]
        z = (1 - t) * W[p, 2] + t * W[q, 2]
        d2 = x * x + y * y + z * z
        if d2 < best:
            best = d2
            if e == 0:
                out = (1.0 - t, t, 0.0)
            elif e == 1:
                out = (1.0 - t, 0.0, t)
            else:
                out = (0.0, 1.0 - t, t)
    return out


@njit(cache=True, error_model="numpy")
def _closest(W, n, lam):
    """Weights ``lam`` of the point of the simplex ``W[:n]`` closest to the origin; True if the origin is
    inside a (non-degenerate) tetrahedron."""
    for i in range(4):
        lam[i] = 0.0
    if n == 1:
        lam[0] = 1.0
    elif n == 2:
        t = _segment(W, 0, 1)
        lam[0], lam[1] = 1.0 - t, t
    elif n == 3:
        lam[0], lam[1], lam[2] = _triangle(W, 0, 1, 2)
    else:
        inside = True
        best = np.inf
        for f in range(4):
            # Face (i, j, k) and the opposite vertex l.
            if f == 0:
                i, j, k, m = 0, 1, 2, 3
            elif f == 1:
                i, j, k, m = 0, 2, 3, 1
            elif f == 2:
                i, j, k, m = 0, 3, 1, 2
            else:
                i, j, k, m = 1, 3, 2, 0
            ux, uy, uz = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
            vx, vy, vz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            s_origin = -(W[i, 0] * nx + W[i, 1] * ny + W[i, 2] * nz)
            s_other = (W[m, 0] - W[i, 0]) * nx + (W[m, 1] - W[i, 1]) * ny + (W[m, 2] - W[i, 2]) * nz
            if s_origin * s_other < 0.0 or s_other == 0.0:  # the origin beyond this face (or a flat tetrahedron)
                inside = False
                li, lj, lk = _triangle(W, i, j, k)
                px = li * W[i, 0] + lj * W[j, 0] + lk * W[k, 0]
                py = li * W[i, 1] + lj * W[j, 1] + lk * W[k, 1]
                pz = li * W[i, 2] + lj * W[j, 2] + lk * W[k, 2]
                d2 = px * px + py * py + pz * pz
                if d2 < best:
                    best = d2
                    for q in range(4):
                        lam[q] = 0.0
                    lam[i], lam[j], lam[k] = li, lj, lk
        if inside:
            return True
    return False


@njit(cache=True, error_model="numpy")
def gjk(kind, prm, pose, a, b, stop_above):
    """``(status, d, p_a, p_b, n)`` of shapes ``a`` and ``b``: status 0 apart (``d`` the distance, to
    ``GJK_TOL``), 1 overlapping (no depth), 2 proven at least ``stop_above`` apart (``d`` a lower bound)."""
    W = np.empty((4, 3))
    PA = np.empty((4, 3))
    PB = np.empty((4, 3))
    lam = np.empty(4)
    vx, vy, vz = pose[a, 9] - pose[b, 9], pose[a, 10] - pose[b, 10], pose[a, 11] - pose[b, 11]
    if vx == 0.0 and vy == 0.0 and vz == 0.0:
        vx = 1.0
    n = 0
    for it in range(GJK_MAX_ITER):
        sax, say, saz = support(kind, prm, pose, a, -vx, -vy, -vz)
        sbx, sby, sbz = support(kind, prm, pose, b, vx, vy, vz)
        wx, wy, wz = sax - sbx, say - sby, saz - sbz
        vv = vx * vx + vy * vy + vz * vz
        vw = vx * wx + vy * wy + vz * wz
        vn = math.sqrt(vv)
        if n > 0 and vw > 0.0 and vw / vn >= stop_above:
            return 2, vw / vn, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if n > 0 and vv - vw <= GJK_TOL * vn:
            break
        W[n, 0], W[n, 1], W[n, 2] = wx, wy, wz
        PA[n, 0], PA[n, 1], PA[n, 2] = sax, say, saz
        PB[n, 0], PB[n, 1], PB[n, 2] = sbx, sby, sbz
        n += 1
        if _closest(W, n, lam):
            return 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        # Keep the support points the closest point needs.
        m = 0
        for i in range(n):
            if lam[i] > 0.0:
                for c in range(3):
                    W[m, c], PA[m, c], PB[m, c] = W[i, c], PA[i, c], PB[i, c]
                lam[m] = lam[i]
                m += 1
        n = m
        ux = uy = uz = 0.0
        for i in range(n):
            ux += lam[i] * W[i, 0]
            uy += lam[i] * W[i, 1]
            uz += lam[i] * W[i, 2]
        uu = ux * ux + uy * uy + uz * uz
        if uu <= 1e-28:  # the origin on the simplex: touching or overlapping
            return 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        vx, vy, vz = ux, uy, uz
        if uu >= vv and it > 0:  # no progress (rounding): as close as it gets
            break
    pax = pay = paz = pbx = pby = pbz = 0.0
    for i in range(n):
        pax += lam[i] * PA[i, 0]
        pay += lam[i] * PA[i, 1]
        paz += lam[i] * PA[i, 2]
        pbx += lam[i] * PB[i, 0]
        pby += lam[i] * PB[i, 1]
        pbz += lam[i] * PB[i, 2]
    d = math.sqrt(vx * vx + vy * vy + vz * vz)
    return 0, d, pax, pay, paz, pbx, pby, pbz, -vx / d, -vy / d, -vz / d
