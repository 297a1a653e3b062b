"""The compiled point terms of the Cartesian fitness: a trajectory's points against spheres (eq. 13) and
against the reach ball, value and gradient of a batch of trajectories in one pass.

Private, imported on first use by :func:`lfdpso_pin.kernels.geometry.compiled_spheres` (numba, ``cache=True``).
The arithmetic of :meth:`SphereObstacles.value_and_grad <lfdpso_pin.fitness.SphereObstacles.value_and_grad>`
and :meth:`Reach.value_and_grad <lfdpso_pin.fitness.Reach.value_and_grad>` (the same distances, hinge and
gradient formulas) in one loop instead of numpy's passes over (particle, obstacle, point, axis) temporaries,
which cost more than the arithmetic on a polish's one trajectory of ~100 points: the values agree with numpy's
to floating rounding (the order of the sums differs). No ``fastmath``: one input, one output, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .terms import huber


@njit(cache=True, nogil=True, error_model="numpy")
def sphere_depth(P, centers, thr, width, lu, midpoints, graded, value, G, max_depth):
    """The depth of the points of trajectories ``P`` (S, N, k) in the spheres of ``centers`` (O, k) grown to
    the radii ``thr`` (O,) (``R + R_safe``): the interior waypoints, then with ``midpoints`` the N-1 segment
    midpoints. Per trajectory ``value`` (S,) receives ``sum h(pen) / lu`` (``pen = max(thr - d, 0)``, ``h`` the
    Huber hinge of ``width``, ``term._huber_hinge``; 0: the exact hinge), plus the number of points inside
    with ``graded``; ``G`` (S, N, k) its gradient in the waypoints, ``max_depth`` (S,) the deepest ``pen``.
    Every output is zeros on entry."""
    S, N, k = P.shape
    n_obs = centers.shape[0]
    n_in = N - 2
    n_pts = n_in + (N - 1 if midpoints else 0)
    pt = np.empty(k)
    diff = np.empty(k)
    gp = np.empty(k)
    for s in range(S):
        acc = 0.0
        count = 0.0
        deepest = 0.0
        for i in range(n_pts):
            m = i - n_in
            for j in range(k):
                pt[j] = P[s, i + 1, j] if m < 0 else 0.5 * (P[s, m, j] + P[s, m + 1, j])
                gp[j] = 0.0
            hit = False
            for o in range(n_obs):
                sq = 0.0
                for j in range(k):
                    diff[j] = pt[j] - centers[o, j]
                    sq += diff[j] * diff[j]
                d = math.sqrt(sq)
                p = thr[o] - d
                if not p > 0.0:
                    continue
                hit = True
                h, dh = huber(p, width)
                acc += h
                count += 1.0
                deepest = max(deepest, p)
                w = -dh / (max(d, 1e-300) * lu)
                for j in range(k):
                    gp[j] += w * diff[j]
            if not hit:
                continue
            if m < 0:
                for j in range(k):
                    G[s, i + 1, j] += gp[j]
            else:
                for j in range(k):
                    half = 0.5 * gp[j]
                    G[s, m, j] += half
                    G[s, m + 1, j] += half
        value[s] = acc / lu + (count if graded else 0.0)
        max_depth[s] = deepest


@njit(cache=True, nogil=True, error_model="numpy")
def reach_excess(P, center, radius, lu, value, G):
    """How far the interior waypoints of trajectories ``P`` (S, N, 3) are outside the ball (``center``,
    ``radius``): ``value`` (S,) receives ``sum max(d - radius, 0) / lu``, ``G`` (S, N, 3) its gradient
    (zeros on entry)."""
    S, N, k = P.shape
    diff = np.empty(k)
    for s in range(S):
        acc = 0.0
        for n in range(1, N - 1):
            sq = 0.0
            for j in range(k):
                diff[j] = P[s, n, j] - center[j]
                sq += diff[j] * diff[j]
            d = math.sqrt(sq)
            if d > radius:
                acc += d - radius
                f = 1.0 / (max(d, 1e-300) * lu)
                for j in range(k):
                    G[s, n, j] = diff[j] * f
        value[s] = acc / lu


@njit(cache=True, nogil=True, error_model="numpy")
def sphere_gaps(P, centers, thr, count, gap):
    """The swarm's pass of the sphere term: ``gap`` (O, S, N-2) receives ``max(thr - d, 0)`` of every interior
    waypoint of trajectories ``P`` (S, N, k) and sphere, ``count`` (S,) (zeros on entry) how many are strictly
    within ``thr``. numpy's distances to the bit (the squares summed in axis order), in numpy's layout, so that
    numpy's sum of ``gap`` is the term's value to the bit."""
    S, N, k = P.shape
    for o in range(centers.shape[0]):
        t = thr[o]
        for s in range(S):
            for n in range(N - 2):
                sq = 0.0
                for j in range(k):
                    dj = P[s, n + 1, j] - centers[o, j]
                    sq += dj * dj
                d = math.sqrt(sq)
                if d < t:
                    count[s] += 1.0
                    gap[o, s, n] = t - d
                else:
                    gap[o, s, n] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def reach_gaps(P, center, radius, gap):
    """The swarm's pass of the reach term: ``gap`` (S, N-2) receives ``max(d - radius, 0)`` of every interior
    waypoint (numpy's distances to the bit, in numpy's layout: numpy's sum of it is the term's value)."""
    S, N, k = P.shape
    for s in range(S):
        for n in range(N - 2):
            sq = 0.0
            for j in range(k):
                dj = P[s, n + 1, j] - center[j]
                sq += dj * dj
            d = math.sqrt(sq)
            gap[s, n] = d - radius if d > radius else 0.0
