"""The geometric path a retimed plan follows: its checked waypoints joined by straight joint-space
segments, each corner rounded by a circular arc that the path check covers.

A plan is checked (:meth:`lfdpso_pin.collision.CollisionScene.check_path`) at its waypoints and at
sub-steps along the straight joint-space segments between them. A motion through a corner of that
polyline at a non-zero speed needs an infinite acceleration, so the corner is cut by an arc, tangent to
both segments (Kunz and Stilman's blends, MoveIt's Time-Optimal Trajectory Generation), and the arc
is sized so that the check still covers it:

* its tangent points lie at most half-way along the adjacent segments (blends never overlap);
* no point of the arm on the arc is farther than :data:`KEEP` times the clearance of the checked
  polyline there from where it is on the polyline. The arc lies within ``delta = ell * tan(theta/4) * cos(theta/2)``
  (``ell`` the tangent length, ``theta`` the turn) of the polyline, at a polyline point at most ``ell``
  from the waypoint; any point of the arm moves at most ``sum_j reach_j |dq_j| <= |reach| |dq|``
  (:meth:`~lfdpso_pin.collision.CollisionScene.swept_bound`) between two configurations, and a distance
  changes no faster than the points move. So the arm's clearance on the arc is at least
  ``w - ell * max(D_in / L_in, D_out / L_out) - |reach| * delta``, ``w`` the waypoint's clearance,
  ``D`` and ``L`` the adjacent segments' swept bounds and lengths; or, from the check's own minimum,
  at least ``floor - |reach| * delta`` with ``floor = min_distance - swept_step / 2`` (every point of the
  polyline is within half a sub-step of a checked one). ``ell`` is the largest value that either proof
  keeps at ``(1 - KEEP)`` of its bound.

The blends are then *proven* clear (by at least half the clearance they start from), a stronger statement
than the check's own verdict on the polyline. A waypoint with no clearance (a plan in contact) gets no
arc: the motion stops there, on the checked path. Without a collision scene (no obstacles) only the
half-segment rule applies. Arc-length parameter ``s`` (Euclidean in joint angles): unit speed on every
piece, curvature ``1 / r`` on the arcs, 0 on the lines.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BlendedPath", "blend_lengths", "distinct_rows", "KEEP"]

#: Fraction of a waypoint's clearance that its blend may use (see the module's docstring).
KEEP = 0.5
#: Turns below this (rad) are straight: no arc.
_STRAIGHT = 1e-9


def _segments(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (N-1,) and unit directions (N-1, n) of the polyline's segments (a zero segment: 0, 0)."""
    d = np.diff(Q, axis=0)
    L = np.linalg.norm(d, axis=1)
    U = np.divide(d, L[:, None], out=np.zeros_like(d), where=L[:, None] > 0)
    return L, U


def _turns(U: np.ndarray) -> np.ndarray:
    """The turn angle at every interior waypoint (N-2,)."""
    return np.arccos(np.clip((U[:-1] * U[1:]).sum(axis=1), -1.0, 1.0))


def blend_lengths(Q, clearance=None, swept=None, reach_norm: float | None = None, floor: float = 0.0) -> np.ndarray:
    """The tangent length ``ell`` of every interior waypoint's blend (N-2,), see the module's docstring.

    Parameters
    ----------
    Q : ndarray, (N, n)
        Waypoints (joint angles), without repeated consecutive rows.
    clearance : ndarray (N,), optional
        The arm's clearance (m) at every waypoint (:meth:`CollisionScene.clearance`); with ``swept``
        ((N-1,), :meth:`CollisionScene.swept_bound`) and ``reach_norm`` (``|scene.reach|``). None: no
        obstacle, only the half-segment rule.
    floor : float
        A lower bound (m) on the arm's clearance anywhere on the polyline, from the path check
        (``min_distance - swept_step / 2``, see :meth:`CollisionScene.check_path`): a second proof, used
        where it allows a larger arc than the waypoint's own clearance does.
    """
    Q = np.asarray(Q, dtype=float)
    L, U = _segments(Q)
    if len(Q) < 3:
        return np.zeros(0)
    theta = _turns(U)
    ell = 0.5 * np.minimum(L[:-1], L[1:])
    if clearance is not None:
        w = np.asarray(clearance, dtype=float)[1:-1]
        D = np.asarray(swept, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            zone = np.maximum(D[:-1] / L[:-1], D[1:] / L[1:])
        coef = reach_norm * np.tan(theta / 4.0) * np.cos(theta / 2.0) + np.nan_to_num(zone)
        with np.errstate(divide="ignore", invalid="ignore"):
            cap = np.where(coef > 0, KEEP * w / coef, np.inf)
        cap = np.where(w > 0, cap, 0.0)
        if floor > 0:  # the arc within KEEP * floor of a polyline that is at least floor clear
            dev = reach_norm * np.tan(theta / 4.0) * np.cos(theta / 2.0)
            with np.errstate(divide="ignore"):
                cap = np.maximum(cap, np.where(dev > 0, KEEP * floor / dev, np.inf))
        ell = np.minimum(ell, cap)
    ell[theta < _STRAIGHT] = 0.0
    return np.maximum(ell, 0.0)


def distinct_rows(Q) -> np.ndarray:
    """Indices of the rows of ``Q`` that differ from the previous one (a path without repeated waypoints)."""
    Q = np.asarray(Q, dtype=float)
    return np.flatnonzero(np.r_[True, np.abs(np.diff(Q, axis=0)).max(axis=1, initial=0.0) > 0])


class BlendedPath:
    """Waypoints joined by straight segments, each corner cut by a circular arc (see the module).

    Parameters
    ----------
    Q : array_like, (N, n)
        Joint angles, no two consecutive rows equal (:func:`distinct_rows`).
    ell : array_like, (N-2,)
        Tangent length of each interior waypoint's arc (:func:`blend_lengths`); 0: a sharp corner, where
        the motion must stop (:attr:`stops`).

    Attributes
    ----------
    length : float
        Total arc length.
    waypoint_s : ndarray, (N,)
        Path position of every waypoint: its arc's midpoint (the point nearest to it), the waypoint
        itself at a sharp corner or where the path goes straight on.
    stops : ndarray of float
        Path positions where the motion must be at rest: both ends and the sharp corners.
    knots : ndarray
        Every piece boundary (where the curvature jumps), for TOPP-RA's grid.
    max_deviation : float
        The largest distance (rad) of the path from the polyline.
    """

    def __init__(self, Q, ell):
        Q = np.array(Q, dtype=float)
        if len(Q) > 1 and not (np.linalg.norm(np.diff(Q, axis=0), axis=1) > 0).all():
            raise ValueError("BlendedPath: repeated consecutive waypoints (merge them first: distinct_rows)")
        ell = np.asarray(ell, dtype=float)
        self.Q = Q
        self.ell = ell.copy()
        self.dof = Q.shape[1]
        N = len(Q)
        L, U = _segments(Q)
        theta = _turns(U) if N > 2 else np.zeros(0)
        ell_full = np.r_[0.0, ell, 0.0] if N > 1 else np.zeros(N)
        # The pieces in path order, built at once: segment i's straight part (candidate 2i), then the arc at
        # waypoint i + 1 (candidate 2i + 1); a piece of no length is left out. Sums in the loop's order
        # (np.cumsum is sequential, and adding a left-out piece's 0.0 changes nothing): the same floats.
        e = ell_full[1:-1]
        arc = (e > 0) & (theta >= _STRAIGHT)
        ia = np.flatnonzero(arc)
        r_arc = e[ia] / np.tan(theta[ia] / 2.0)
        arc_len = np.zeros(len(e))
        arc_len[ia] = r_arc * theta[ia]
        cand = np.zeros(max(2 * N - 3, 0))
        cand[0::2] = L - ell_full[:-1] - ell_full[1:]
        cand[1::2] = arc_len
        kept = cand > 0
        ends = np.cumsum(np.where(kept, cand, 0.0))
        begin = np.r_[0.0, ends[:-1]] if len(ends) else ends
        s = float(ends[-1]) if len(ends) else 0.0
        way_s = np.zeros(N)
        at = begin[1::2]  # path position reached before each interior waypoint's arc (or corner)
        if N > 2:
            way_s[1:-1] = at
            way_s[1 + ia] = at[ia] + 0.5 * r_arc * theta[ia]
        way_s[-1] = s
        sharp = ~arc & (theta >= _STRAIGHT)
        self.length = s
        self.waypoint_s = way_s
        self.stops = np.unique(np.r_[0.0, at[sharp], s])
        self.max_deviation = float(np.max(r_arc * (1.0 - np.cos(theta[ia] / 2.0)), initial=0.0))
        dof = self.dof
        P0, dirs, normals = (np.zeros((len(cand), dof)) for _ in range(3))
        radii = np.full(len(cand), np.inf)
        P0[0::2] = Q[:-1] + ell_full[:-1, None] * U
        dirs[0::2] = U
        if N > 2:
            P0[1::2] = Q[1:-1] - e[:, None] * U[:-1]
            dirs[1::2] = U[:-1]
        for i, r in zip(ia, r_arc):  # per arc, as np.dot and norm compute it
            n = U[i + 1] - np.dot(U[i + 1], U[i]) * U[i]
            normals[2 * i + 1] = n / np.linalg.norm(n)
            radii[2 * i + 1] = r
        kinds = np.zeros(len(cand), dtype=int)
        kinds[1::2] = 1
        self._kind = kinds[kept]
        self._s0 = begin[kept]
        self._len = cand[kept]
        self._P0 = P0[kept].reshape(-1, dof)
        self._U = dirs[kept].reshape(-1, dof)
        self._N = normals[kept].reshape(-1, dof)
        self._r = radii[kept]
        self.knots = np.r_[self._s0, s]

    def __call__(self, s, order: int = 0) -> np.ndarray:
        """The path (order 0), its tangent (1) or curvature vector (2) at positions ``s``, (len(s), n)."""
        return self.orders(s, (order,))[0]

    def orders(self, s, orders=(0, 1, 2)) -> tuple:
        """:meth:`__call__` of each of ``orders`` at positions ``s``, the pieces looked up and the arcs'
        trigonometry done once for all of them (a motion's samples need the path and both derivatives)."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        if not len(self._s0):  # a path of one point
            return tuple(
                np.repeat(self.Q[:1], len(s), axis=0) if o == 0 else np.zeros((len(s), self.dof)) for o in orders
            )
        k = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self._s0) - 1)
        x = np.minimum(s - self._s0[k], self._len[k])
        U = self._U[k]
        outs = [self._P0[k] + x[:, None] * U if o == 0 else U.copy() if o == 1 else np.zeros_like(U) for o in orders]
        arc = np.flatnonzero(self._kind[k] == 1)
        if arc.size:  # only the samples on arcs pay for the trigonometry
            ka, r = k[arc], self._r[k[arc]][:, None]
            phi = x[arc][:, None] / r
            c, sn, Ua, Na = np.cos(phi), np.sin(phi), U[arc], self._N[ka]
            for o, out in zip(orders, outs):
                if o == 0:
                    out[arc] = self._P0[ka] + r * (1.0 - c) * Na + r * sn * Ua
                elif o == 1:
                    out[arc] = sn * Na + c * Ua
                else:
                    out[arc] = (c * Na - sn * Ua) / r
        return tuple(outs)

    def distance_to_polyline(self, P) -> np.ndarray:
        """Distance of every configuration of ``P`` (M, n) to the polyline through :attr:`Q` (for tests)."""
        P = np.atleast_2d(P)
        a, b = self.Q[:-1], self.Q[1:]
        d = b - a
        L2 = np.maximum((d * d).sum(axis=1), 1e-300)
        f = np.clip(((P[:, None, :] - a[None]) * d[None]).sum(axis=2) / L2, 0.0, 1.0)
        return np.linalg.norm(P[:, None, :] - (a[None] + f[..., None] * d[None]), axis=2).min(axis=1)
