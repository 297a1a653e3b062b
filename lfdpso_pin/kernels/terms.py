"""The compiled smooth terms of the fitness: minimum modification, minimum acceleration and joint limits of one
trajectory, value, gradient and the curvature of their quadratic model in one pass.

Private, imported on first use by :func:`lfdpso_pin.kernels.geometry.compiled_terms` (numba, ``cache=True``).
The same arithmetic as :class:`~lfdpso_pin.fitness.MinModification`, :class:`~lfdpso_pin.fitness.MinAcceleration`
and :class:`~lfdpso_pin.fitness.JointLimits` (their ``value_and_grad`` and ``quadratic_model``), summed with the
terms' weights in one loop instead of one numpy pass per term and a curvature per term added afterwards: the
values agree with numpy's to floating rounding (the order of the sums differs). No ``fastmath``: one input, one
output, bit for bit.
"""

from __future__ import annotations

import math

from numba import njit

#: Smallest violation a joint limit's curvature divides by (``term._MODEL_FLOOR``).
_FLOOR = 1e-6


@njit(cache=True, nogil=True, error_model="numpy")
def smooth_model(P, P_mod, w_mod, lu_mod, w_acc, s_acc, w_lim, lower, upper, eps, want_h, grad, diag, off, off2):
    """Weighted value of the three terms of the trajectory ``P`` (N, d); ``grad`` (N, d) receives the gradient
    in ``P_mod`` (P = P_lfd + P_mod), and with ``want_h`` the curvature's blocks ``diag`` (N, d, d), ``off``
    (N-1, d, d) and ``off2`` (N-2, d) receive theirs (every output array is zeros on entry). A weight of 0 leaves
    its term out; ``w_lim`` applies where ``lower``/``upper`` are given (empty arrays: no such term)."""
    N, d = P.shape
    total = 0.0
    if w_mod != 0.0:
        acc_v = 0.0
        for n in range(N):
            for j in range(d):
                v = P_mod[n, j] / lu_mod
                if eps > 0.0:
                    r = math.sqrt(v * v + eps * eps)
                    acc_v += r - eps
                    grad[n, j] += w_mod * (v / r / lu_mod)
                    if want_h:
                        diag[n, j, j] += w_mod * (1.0 / math.sqrt(v * v + eps * eps) / (lu_mod * lu_mod))
                else:
                    acc_v += abs(v)
                    sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
                    grad[n, j] += w_mod * (sg / lu_mod)
        total += w_mod * acc_v
    if w_acc != 0.0 and N >= 3:
        acc_v = 0.0
        for m in range(N - 2):
            for j in range(d):
                a = (P[m + 2, j] - 2.0 * P[m + 1, j] + P[m, j]) * s_acc
                if eps > 0.0:
                    r = math.sqrt(a * a + eps * eps)
                    acc_v += r - eps
                    ga = a / r * s_acc
                    if want_h:
                        c = w_acc * (1.0 / math.sqrt(a * a + eps * eps) * (s_acc * s_acc))
                        diag[m, j, j] += c
                        diag[m + 1, j, j] += 4.0 * c
                        diag[m + 2, j, j] += c
                        off[m, j, j] -= 2.0 * c
                        off[m + 1, j, j] -= 2.0 * c
                        off2[m, j] += c
                else:
                    acc_v += abs(a)
                    ga = (1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)) * s_acc
                grad[m + 2, j] += w_acc * ga
                grad[m + 1, j] -= w_acc * (2.0 * ga)
                grad[m, j] += w_acc * ga
        total += w_acc * acc_v
    if w_lim != 0.0 and lower.shape[0] == d:
        acc_v = 0.0
        for n in range(N):
            for j in range(d):
                q = P[n, j]
                below = lower[j] - q
                above = q - upper[j]
                if below > 0.0:
                    acc_v += below
                    grad[n, j] -= w_lim
                if above > 0.0:
                    acc_v += above
                    grad[n, j] += w_lim
                viol = max(below, above)
                if want_h and viol > 0.0:
                    diag[n, j, j] += w_lim * (1.0 / max(viol, _FLOOR))
        total += w_lim * acc_v
    return total


@njit(cache=True, nogil=True, error_model="numpy")
def huber(p, width):
    """The obstacle terms' hinge of one penetration ``p > 0`` and its slope (``term._huber_hinge``, the same
    formula: the same bits): ``p^2 / (2 width)`` below ``width``, ``p - width / 2`` above; width 0: ``p``."""
    if width <= 0.0:
        return p, 1.0
    if p < width:
        return p * p / (2.0 * width), p / width
    return p - 0.5 * width, 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def hinge_points(pen, grad, width, lu, midpoints, want_h, h_out, G_out, diag, off):
    """The obstacle terms' hinge on penetrations ``pen`` (S, n, O) with gradients ``grad`` (S, n, O, d) at the
    points a term checks (the interior waypoints, then with ``midpoints`` the segment midpoints). ``h_out``
    (S, n, O) receives the hinge (``term._huber_hinge``, the same formula: the same bits), ``G_out`` (S, N, d)
    its gradient on the trajectory (divided by ``lu``), and with ``want_h`` (S = 1) ``diag``/``off`` the
    Gauss-Newton curvature ``sum c g g^T``, ``c = h'(pen) / pen / lu`` (``term._hinge_curvature``); every
    output is zeros on entry. ``width`` 0: the exact hinge."""
    S, n_pts, n_obs = pen.shape
    d = grad.shape[3]
    n_in = G_out.shape[1] - 2
    for s in range(S):
        for i in range(n_pts):
            for o in range(n_obs):
                p = pen[s, i, o]
                if not p > 0.0:
                    continue
                h, dh = huber(p, width)
                h_out[s, i, o] = h
                f = dh / lu
                if i < n_in:
                    for q in range(d):
                        G_out[s, i + 1, q] += f * grad[s, i, o, q]
                else:
                    m = i - n_in
                    for q in range(d):
                        half = 0.5 * (f * grad[s, i, o, q])
                        G_out[s, m, q] += half
                        G_out[s, m + 1, q] += half
                if want_h and s == 0:
                    c = dh / max(p, _FLOOR) / lu
                    if i < n_in:
                        for a in range(d):
                            ca = c * grad[0, i, o, a]
                            for b in range(d):
                                diag[i + 1, a, b] += ca * grad[0, i, o, b]
                    else:
                        m = i - n_in
                        for a in range(d):
                            ca = 0.25 * c * grad[0, i, o, a]
                            for b in range(d):
                                v = ca * grad[0, i, o, b]
                                diag[m, a, b] += v
                                diag[m + 1, a, b] += v
                                off[m, a, b] += v
