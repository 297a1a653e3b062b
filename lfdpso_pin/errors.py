"""Exceptions and warnings raised by lfdpso_pin.

Every bad request is refused before any work starts, with a message that names the
offending input. All errors derive from :class:`LfdPsoError`, itself a ``ValueError``,
so ``except ValueError`` keeps working for callers who do not know this library.
"""

from __future__ import annotations


class LfdPsoError(ValueError):
    """Base class of every input error raised by lfdpso_pin."""


class UnreachableError(LfdPsoError):
    """A Cartesian target that inverse kinematics cannot reach within the joint limits."""


class IKNotConvergedError(UnreachableError):
    """Inverse kinematics stopped while still converging: the target looks reachable, not yet reached.

    Raise ``max_iter`` or ``tol``; a plain :class:`UnreachableError` gives a real miss distance.
    """


class IKNotFoundError(UnreachableError):
    """A numerical IK search ended without a solution: a statement about the search, not about the robot.

    The message says what was searched (starts, iterations, time) and the closest pose found; the target
    may still be reachable. An :class:`UnreachableError` proper comes from a closed-form solver, and is exact.
    """


class InfeasibleError(LfdPsoError):
    """A planning request that no modification can satisfy (start or goal inside an obstacle)."""


class RobotLoadError(LfdPsoError):
    """A URDF that is missing or malformed, an unknown robot name, or a missing frame."""


class ExtrapolationWarning(UserWarning):
    """A query outside the box spanned by the training queries."""


class PredictionWarning(UserWarning):
    """An LfD trajectory that leaves the joint limits or ends too far from its query."""


class TimingWarning(UserWarning):
    """A plan whose demonstrated timing broke the robot's limits, and was retimed (its timing changed)."""
