"""What the online planner knows of a moving sphere: a prediction that is a set, not a point.

An :class:`ObstacleTrack` is a sphere seen now (``center``, ``radius``), its velocity, and a bound on
its acceleration. Where it may be ``tau`` seconds later is a ball around ``center + velocity * tau``
of radius ``radius + 0.5 * max_acceleration * tau**2`` (any path whose acceleration stays within the
bound ends there), the growth capped at the horizon ``tau_h`` (:func:`growth`): beyond it the
planner has re-planned many times over, and a set that keeps growing would block every motion.
Importable from :mod:`lfdpso_pin.reactive`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError

__all__ = [
    "ObstacleTrack",
    "DEFAULT_MAX_ACCELERATION",
    "DEFAULT_GROWTH_HORIZON",
    "DEFAULT_HOLD_HORIZON",
    "MAX_SPEED",
    "growth",
    "check_speeds",
]

#: Acceleration bound of a track that gives none, m/s^2: a hand moved deliberately (reaching
#: motions peak near 1 m/s^2 at these speeds), the issue's default.
DEFAULT_MAX_ACCELERATION = 1.0
#: Prediction time at which a track's growth stops, s (0.5 * 1 m/s^2 * 0.3^2 = 45 mm at the default).
DEFAULT_GROWTH_HORIZON = 0.3
#: How far ahead the online planner checks the arm at rest at the end of a motion, s: long enough to
#: see a sphere coming while an evasion within the robot's limits can still get out of its way.
DEFAULT_HOLD_HORIZON = 1.0
#: The fastest sphere a track or a prediction may have, m/s (a thrown ball is ~30 m/s): beyond it an
#: input is a unit error, and its product with a time would overflow (1e300 m/s).
MAX_SPEED = 1000.0


def check_speeds(V, name: str) -> np.ndarray:
    """Velocities (O, 3), finite and at most :data:`MAX_SPEED`, else a one-line :class:`LfdPsoError`."""
    V = np.asarray(V, dtype=float).reshape(-1, 3)
    speed = np.linalg.norm(V, axis=1) if np.isfinite(V).all() and np.abs(V).max(initial=0) < 1e150 else [np.inf]
    if np.max(speed, initial=0.0) > MAX_SPEED:
        raise LfdPsoError(f"{name}: a speed is above {MAX_SPEED:g} m/s (got {np.max(speed):.3g})")
    return V


@dataclass(frozen=True)
class ObstacleTrack:
    """A sphere and its prediction: where it is now, how fast it moves, how hard it may turn.

    Parameters
    ----------
    center : (3,) position now, m
    radius : float, m
    velocity : (3,), default zero
        m/s, at most :data:`MAX_SPEED`.
    max_acceleration : float, default :data:`DEFAULT_MAX_ACCELERATION` (1 m/s^2)
        Bound on the sphere's acceleration, m/s^2: its predicted ball grows by
        ``0.5 * max_acceleration * tau**2`` with the prediction time ``tau`` (capped at the planner's
        horizon). 0: it moves exactly as predicted.
    """

    center: tuple
    radius: float
    velocity: tuple = (0.0, 0.0, 0.0)
    max_acceleration: float = DEFAULT_MAX_ACCELERATION

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(as_array(self.center, "ObstacleTrack.center (m)", (3,))))
        object.__setattr__(self, "radius", float(check_positive(self.radius, "ObstacleTrack.radius (m)")))
        v = check_speeds(as_array(self.velocity, "ObstacleTrack.velocity (m/s)", (3,)), "ObstacleTrack.velocity")
        object.__setattr__(self, "velocity", tuple(v[0]))
        a = check_positive(self.max_acceleration, "ObstacleTrack.max_acceleration (m/s^2)", minimum=0.0, maximum=1e4)
        object.__setattr__(self, "max_acceleration", float(a))


def growth(tau, a_max, horizon: float) -> np.ndarray:
    """Growth of the predicted radii (..., O) at prediction times ``tau`` (...): ``0.5 a tau^2``, tau capped."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, horizon)
    return 0.5 * np.asarray(a_max, dtype=float) * (tau * tau)[..., None]
