"""A commanded motion in time, the result of the online planner, and the phase clock it runs on.

A :class:`Motion` is what :class:`~lfdpso_pin.reactive.ReactivePlanner` returns at every tick:
samples in the caller's time, their configurations and the DMP time (the *phase*) each one reaches.
The phase advances at rate 1 except while stopping or resuming, where the rate ramps linearly
(:func:`_phase_profile`). Importable from :mod:`lfdpso_pin.reactive`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Motion", "CLEAR", "STOP", "EVADE"]

#: Status of a motion that reaches the goal clear of the predictions, of a stop, and of an evasion.
CLEAR, STOP, EVADE = "clear", "stop", "evade"


@dataclass(frozen=True)
class Motion:
    """A commanded motion in time, from :meth:`ReactivePlanner.start` or :meth:`ReactivePlanner.update`.

    The arm moves linearly in joint space between samples (linearly in time); after the last
    sample it holds ``q[-1]``.

    Attributes
    ----------
    t : ndarray, (M,)
        Sample times, s (the caller's clock).
    q : ndarray, (M, nq)
        Configurations.
    phase : ndarray, (M,)
        DMP time of each sample, s: ``phase[-1] == duration`` when the motion reaches the goal.
    status : {"clear", "stop", "evade"}
        ``"clear"``: reaches the goal, clear of the predicted obstacles from ``t_commit`` on.
        ``"stop"``: nothing clear was found within the budget; the arm decelerates on the path.
        ``"evade"``: no clear motion to the goal, but a clear one out of the predicted spheres: a move
        within the robot's limits to a rest pose away from them (``report["evade"]`` says which);
        the next updates resume toward the goal when it clears.
    t_commit : float
        The commit time ``t_c``: the motion equals the last command before it.
    report : dict
        ``stage`` (``"warm"``: the warm start passed the check; ``"polish"``, ``"swarm"``, ``"stop"``,
        ``"hold"``: at the goal, ``"evade"``, ``"resume"``), ``n_evaluations``, ``checked_clear`` (the
        motion from ``t_commit`` passed the exact check), ``latency_s`` (on the planner's clock),
        ``tracking_error_rad`` (updates: how far ``q_now`` is from the last command at ``t``); for a
        stop also ``stop_clear`` and ``reason``; for an evasion ``evade`` (``kind`` "away" or "back",
        ``target``, ``duration_s``) and ``reason``.
    """

    t: np.ndarray
    q: np.ndarray
    phase: np.ndarray
    status: str
    t_commit: float
    duration: float
    report: dict = field(default_factory=dict, compare=False)

    @property
    def reaches_goal(self) -> bool:
        """The motion ends at the goal (the end of the DMP's time)."""
        return bool(self.phase[-1] >= self.duration - 1e-12)

    @property
    def arrival(self) -> float | None:
        """Time at which the goal is reached, s; None for a stop."""
        return float(self.t[-1]) if self.reaches_goal else None

    def at(self, t) -> np.ndarray:
        """Configuration(s) at time(s) ``t``: (nq,) or (T, nq); held before the first and after the last sample."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(tt, self.t, self.q[:, j]) for j in range(self.q.shape[1])], axis=-1)
        return out[0] if np.ndim(t) == 0 else out

    def velocity(self, t) -> np.ndarray:
        """Joint velocity (nq,) at time ``t`` (of the segment that starts at ``t``), rad/s."""
        k = int(np.searchsorted(self.t, float(t), side="right")) - 1
        if k < 0 or k >= len(self.t) - 1:
            return np.zeros(self.q.shape[1])
        return (self.q[k + 1] - self.q[k]) / (self.t[k + 1] - self.t[k])

    def phase_at(self, t) -> float:
        """DMP time reached at time ``t``."""
        return float(np.interp(float(t), self.t, self.phase))


def _phase_profile(phases, phi_c, r0, r1, accel, dt):
    """Times at which a phase rate that ramps linearly from ``r0`` to ``r1`` (|slope| ``accel``, per s),
    then stays at ``r1``, passes ``phases`` (increasing, >= phi_c), plus samples every ``dt`` on the ramp.

    Returns (tau, phi): times since the start of the ramp and the phases there, increasing. With
    ``r1 == 0`` the profile ends where the rate reaches zero (phases beyond are dropped).
    """
    a = accel if r1 >= r0 else -accel
    tau_r = abs(r1 - r0) / accel
    phi_r = phi_c + r0 * tau_r + 0.5 * a * tau_r * tau_r
    taus = [0.0]
    phis = [phi_c]
    for p in phases:
        if p <= phi_c + 1e-12:
            continue
        if p <= phi_r:
            # r0 tau + a tau^2 / 2 = p - phi_c, the root on the ramp
            disc = max(r0 * r0 + 2 * a * (p - phi_c), 0.0)
            tau = (-r0 + np.sqrt(disc)) / a if a != 0 else (p - phi_c) / r0
        elif r1 > 0:
            tau = tau_r + (p - phi_r) / r1
        else:
            break
        taus.append(tau)
        phis.append(p)
    ramp = np.arange(dt, tau_r, dt)
    ramp_phis = phi_c + r0 * ramp + 0.5 * a * ramp * ramp
    if len(phases):  # a slow ramp may not end before the path does: its samples stop at the path's end
        inside = ramp_phis <= max(float(np.max(phases)), phi_c) + 1e-12
        ramp, ramp_phis = ramp[inside], ramp_phis[inside]
    taus = np.concatenate([taus, ramp])
    phis = np.concatenate([phis, ramp_phis])
    if r1 == 0 and tau_r > 0:
        taus, phis = np.append(taus, tau_r), np.append(phis, phi_r)
    order = np.argsort(taus, kind="stable")
    taus, phis = taus[order], phis[order]
    keep = np.concatenate([[True], np.diff(taus) > 1e-9])
    return taus[keep], np.maximum.accumulate(phis[keep])
