"""Where the online planner evades to when no clear motion to the goal is found: candidate rest poses.

Private to :mod:`lfdpso_pin.reactive` (an object :class:`~lfdpso_pin.reactive.ReactivePlanner` owns).
Two families of targets, from the commit point ``a_c``, tried in turn by the planner (each one reached
by a Ruckig move within the robot's limits, :func:`~lfdpso_pin.planning.profiles.rest_to_rest`, and
kept only if its exact check passes):

* **away along the clearance gradient**: the joint direction that increases the arm's distance to the
  predicted spheres (Coal's witness points and normals with the joint Jacobians,
  :meth:`~lfdpso_pin.planning.spacetime.MovingScene.penetration_gradient`), summed over the next
  prediction instants, weighted by how deep each instant is inside a wide margin;
* **back along the path**: where the path was ``BACK_S`` seconds of DMP time before the commit
  point (what the arm came from).
"""

from __future__ import annotations

import numpy as np

from .tracks import growth

__all__ = ["Evasion"]


class Evasion:
    """Candidate targets of an evasion (see the module notes).

    Parameters
    ----------
    robot : Robot
    r_safe : float, m
    horizon_s : float
        How far ahead the gradient looks, s.
    growth_horizon_s : float
        Where the spheres' growth stops, s.
    """

    #: Step lengths along the clearance gradient, rad (max over joints).
    STEPS_RAD = (0.15, 0.3, 0.6)
    #: How far back along the path, s of DMP time.
    BACK_S = (0.2, 0.4, 0.8)
    #: The gradient sees spheres within this much more than their grown radius and r_safe, m.
    REACH_M = 0.05
    #: Prediction instants over the horizon the gradient sums over (every 0.1 s at the default 1 s): at 4, a
    #: sphere that crosses the resting arm between two of them gave no direction, and no "away" target.
    INSTANTS = 11

    #: Points of the path a way back after an evasion may join, as fractions of the rest of it: where the
    #: evasion left it first, then farther on (a sphere that turned onto the path there blocks it for long).
    REJOIN_FRACTIONS = (0.0, 0.5, 1.0)

    def rejoin_phases(self, phi: float, duration: float) -> list[float]:
        """DMP times of the path a way back from an evasion that left it at ``phi`` may join, in the order tried."""
        out = [phi + f * (duration - phi) for f in self.REJOIN_FRACTIONS]
        return [p for k, p in enumerate(out) if k == 0 or p > out[k - 1] + 1e-9]  # at the goal: the goal only

    def __init__(self, robot, r_safe: float, horizon_s: float, growth_horizon_s: float):
        self.robot, self.r_safe, self.horizon_s, self.growth_horizon_s = robot, r_safe, horizon_s, growth_horizon_s

    def away(self, mscene, a_c, centres, V, amax, t, t_c) -> np.ndarray | None:
        """The unit (max-norm) joint direction away from the predicted spheres at ``a_c``, or None."""
        taus = np.linspace(0.0, self.horizon_s, self.INSTANTS)
        times = t_c + taus
        C = centres[None] + V[None] * (times - t)[:, None, None]
        n_obs = len(mscene.gdatas)
        margins = np.full((len(times), n_obs), self.r_safe + self.REACH_M)
        sph = np.asarray(mscene.spheres, dtype=int)
        if sph.size:
            margins[:, sph] += growth(times - t, amax[sph], self.growth_horizon_s)
        Qa = mscene.configurations(np.repeat(np.asarray(a_c, dtype=float)[None], len(times), 0), C)
        pen, grad = mscene.penetration_gradient(Qa, margins)
        d = -np.einsum("bo,bov->v", pen, grad)  # grad is d(penetration)/dq: descend it
        norm = float(np.abs(d).max(initial=0.0))
        return None if norm < 1e-12 else d / norm

    def targets(self, mscene, a_c, centres, V, amax, t, t_c, path_at, phi_c) -> list[tuple[str, np.ndarray]]:
        """``(kind, angles)`` to try, nearest first: ``"away"`` along the gradient, ``"back"`` along the path.

        ``path_at(phi)``: the path's angles at DMP time ``phi``.
        """
        lo, hi = self.robot.lower, self.robot.upper
        d = self.away(mscene, a_c, centres, V, amax, t, t_c)
        away = [] if d is None else [("away", np.clip(a_c + s * d, lo, hi)) for s in self.STEPS_RAD]
        back = [("back", path_at(max(phi_c - b, 0.0))) for b in self.BACK_S if phi_c > 1e-9]
        out = []
        for k in range(max(len(away), len(back))):
            out += away[k : k + 1] + back[k : k + 1]
        return [(kind, a) for kind, a in out if np.abs(a - a_c).max(initial=0.0) > 1e-6]
