"""Signed distances of a point to each primitive, and their gradients (compiled; see :mod:`.compiled`).

Private, imported with the kernels on first use. Every function takes the shape's own parameters in
Coal's conventions and a point in the shape's frame, and returns ``(s, g)``: the signed distance
(negative inside) and the unit outward gradient (for a point inside, the outward normal of the nearest
boundary). ``_sd_point`` dispatches on the shape table and works in the world frame.
"""

from __future__ import annotations

import math

from numba import njit

from .shapes import BOX, CAPSULE, CYLINDER, SPHERE


# ----------------------------------------------------------------------------- small vector algebra
@njit(cache=True, error_model="numpy")
def _local(pose, s, x, y, z):
    """World point -> the frame of shape ``s`` (``R^T (p - t)``)."""
    dx, dy, dz = x - pose[s, 9], y - pose[s, 10], z - pose[s, 11]
    return (
        pose[s, 0] * dx + pose[s, 3] * dy + pose[s, 6] * dz,
        pose[s, 1] * dx + pose[s, 4] * dy + pose[s, 7] * dz,
        pose[s, 2] * dx + pose[s, 5] * dy + pose[s, 8] * dz,
    )


@njit(cache=True, error_model="numpy")
def _rotate(pose, s, x, y, z):
    """A vector of shape ``s``'s frame in the world (``R v``)."""
    return (
        pose[s, 0] * x + pose[s, 1] * y + pose[s, 2] * z,
        pose[s, 3] * x + pose[s, 4] * y + pose[s, 5] * z,
        pose[s, 6] * x + pose[s, 7] * y + pose[s, 8] * z,
    )


@njit(cache=True, error_model="numpy")
def _any_perpendicular(ax, ay, az):
    """A unit vector perpendicular to the unit vector a (for degenerate normals)."""
    if abs(ax) < 0.9:
        px, py, pz = 0.0, az, -ay  # a x e_x
    else:
        px, py, pz = -az, 0.0, ax  # a x e_y
    n = math.sqrt(px * px + py * py + pz * pz)
    return px / n, py / n, pz / n


# ----------------------------------------------------------------------------- point signed distances
@njit(cache=True, error_model="numpy")
def _sd_box(hx, hy, hz, x, y, z):
    """Signed distance of a local point to a box of half sides h, and the unit outward gradient."""
    qx, qy, qz = abs(x) - hx, abs(y) - hy, abs(z) - hz
    sx = 1.0 if x >= 0.0 else -1.0
    sy = 1.0 if y >= 0.0 else -1.0
    sz = 1.0 if z >= 0.0 else -1.0
    if qx > 0.0 or qy > 0.0 or qz > 0.0:
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        s = math.sqrt(ox * ox + oy * oy + oz * oz)
        return s, sx * ox / s, sy * oy / s, sz * oz / s
    # Inside: the nearest face (ties to the lowest axis).
    if qx >= qy and qx >= qz:
        return qx, sx, 0.0, 0.0
    if qy >= qz:
        return qy, 0.0, sy, 0.0
    return qz, 0.0, 0.0, sz


@njit(cache=True, error_model="numpy")
def _sd_cylinder(r, hl, x, y, z):
    """Signed distance of a local point to a cylinder (axis z, radius r, half length hl), and its gradient.

    The true signed distance inside too (the nearer of the side and the caps): Coal's specialized
    sphere-cylinder distance reports the radial depth whenever the centre is between the caps, which
    jumps at the caps; both agree outside and on the sign everywhere.
    """
    rho = math.sqrt(x * x + y * y)
    if rho > 0.0:
        ux, uy = x / rho, y / rho
    else:
        ux, uy = 1.0, 0.0
    sz = 1.0 if z >= 0.0 else -1.0
    dr, dz = rho - r, abs(z) - hl
    if dr > 0.0 or dz > 0.0:
        a, b = max(dr, 0.0), max(dz, 0.0)
        s = math.sqrt(a * a + b * b)
        return s, a / s * ux, a / s * uy, b / s * sz
    if dr >= dz:
        return dr, ux, uy, 0.0
    return dz, 0.0, 0.0, sz


@njit(cache=True, error_model="numpy")
def _sd_capsule(r, hl, x, y, z):
    """Signed distance of a local point to a capsule (segment on z of half length hl, radius r), and its gradient."""
    t = min(max(z, -hl), hl)
    vx, vy, vz = x, y, z - t
    L = math.sqrt(vx * vx + vy * vy + vz * vz)
    if L > 0.0:
        return L - r, vx / L, vy / L, vz / L
    return -r, 1.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def _seg2(px, pz, ax, az, bx, bz):
    """2-D distance from (px, pz) to the segment a-b, and the closest point."""
    ex, ez = bx - ax, bz - az
    t = ((px - ax) * ex + (pz - az) * ez) / (ex * ex + ez * ez)
    t = min(max(t, 0.0), 1.0)
    cx, cz = ax + t * ex, az + t * ez
    return math.sqrt((px - cx) ** 2 + (pz - cz) ** 2), cx, cz


@njit(cache=True, error_model="numpy")
def _sd_cone(r, hl, x, y, z):
    """Signed distance of a local point to a cone (Coal's: base radius r at z = -hl, apex at +hl), and its gradient.

    In the half plane (rho, z) the cone is the triangle apex (0, hl), rim (r, -hl), base centre (0, -hl);
    its surface is the slant edge and the base edge (the axis edge is inside the solid).
    """
    rho = math.sqrt(x * x + y * y)
    if rho > 0.0:
        ux, uy = x / rho, y / rho
    else:
        ux, uy = 1.0, 0.0
    d1, c1r, c1z = _seg2(rho, z, 0.0, hl, r, -hl)  # slant
    d2, c2r, c2z = _seg2(rho, z, r, -hl, 0.0, -hl)  # base
    inside = z >= -hl and z <= hl and rho * 2.0 * hl <= r * (hl - z)
    L = math.sqrt(4.0 * hl * hl + r * r)
    if inside:
        if d1 <= d2:
            return -d1, 2.0 * hl / L * ux, 2.0 * hl / L * uy, r / L
        return -d2, 0.0, 0.0, -1.0
    if d1 <= d2:
        d, cr, cz = d1, c1r, c1z
    else:
        d, cr, cz = d2, c2r, c2z
    if d > 0.0:
        gr, gz = (rho - cr) / d, (z - cz) / d
    elif d1 <= d2:
        gr, gz = 2.0 * hl / L, r / L
    else:
        gr, gz = 0.0, -1.0
    return d, gr * ux, gr * uy, gz


@njit(cache=True, error_model="numpy")
def _sd_point(kind, prm, pose, s, x, y, z):
    """Signed distance of a world point to shape ``s`` and the unit outward gradient (world)."""
    lx, ly, lz = _local(pose, s, x, y, z)
    k = kind[s]
    if k == SPHERE:
        L = math.sqrt(lx * lx + ly * ly + lz * lz)
        if L > 0.0:
            d, gx, gy, gz = L - prm[s, 0], lx / L, ly / L, lz / L
        else:
            d, gx, gy, gz = -prm[s, 0], 1.0, 0.0, 0.0
    elif k == CAPSULE:
        d, gx, gy, gz = _sd_capsule(prm[s, 0], prm[s, 1], lx, ly, lz)
    elif k == CYLINDER:
        d, gx, gy, gz = _sd_cylinder(prm[s, 0], prm[s, 1], lx, ly, lz)
    elif k == BOX:
        d, gx, gy, gz = _sd_box(prm[s, 0], prm[s, 1], prm[s, 2], lx, ly, lz)
    else:
        d, gx, gy, gz = _sd_cone(prm[s, 0], prm[s, 1], lx, ly, lz)
    wx, wy, wz = _rotate(pose, s, gx, gy, gz)
    return d, wx, wy, wz
