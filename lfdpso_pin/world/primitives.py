"""Primitive obstacles: small frozen dataclasses that become Coal geometries.

:class:`Sphere`, :class:`Box` (half extents), :class:`Capsule`, :class:`Cylinder` and :class:`Cone`. Each is
immutable and validated on construction; ``to_coal()`` gives the Coal geometry and its placement. The
helpers that check names and rotations serve the mesh and point-cloud obstacles too. All are importable
from :mod:`lfdpso_pin.obstacles`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .._base.validation import MAX_LENGTH, check_positive, check_vector
from ..errors import LfdPsoError

__all__ = ["Sphere", "Box", "Capsule", "Cylinder", "Cone"]


def _label(kind: str, name: str | None) -> str:
    return f"{kind} {name!r}" if name else kind


def _rotation(value, what: str) -> tuple[tuple[float, ...], ...] | None:
    if value is None:
        return None
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise LfdPsoError(f"{what} must be a 3x3 rotation matrix, got {type(value).__name__}") from None
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise LfdPsoError(f"{what} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    # (max abs instead of np.allclose: this runs for every object of a scene file, ~10x cheaper)
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise LfdPsoError(f"{what} is not a rotation matrix (R^T R != I or det < 0)")
    return tuple(tuple(float(v) for v in row) for row in R)


def _rot_array(R) -> np.ndarray:
    return np.eye(3) if R is None else np.array(R, dtype=float)


@dataclass(frozen=True)
class Sphere:
    """A sphere obstacle.

    Parameters
    ----------
    center : array_like, (3,)
        Centre in the world frame, metres.
    radius : float
        Radius > 0, metres.
    name : str, optional
        Label used in error messages and as the name of the GeometryObject.

    Raises
    ------
    LfdPsoError
        If the radius is not finite and positive or the centre is not 3 finite numbers.
    """

    center: tuple[float, float, float]
    radius: float
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Sphere", self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Coal geometry and its world placement."""
        return coal.Sphere(self.radius), pin.SE3(np.eye(3), np.array(self.center))

    def as_row(self) -> np.ndarray:
        """``[x, y, z, radius]``, the (O, 4) layout of plans and :class:`~lfdpso_pin.fitness.SphereObstacles`."""
        return np.array([*self.center, self.radius])


@dataclass(frozen=True)
class Box:
    """A box obstacle, axis-aligned unless a rotation is given.

    **Half** side lengths, unlike ``coal.Box``, which takes full side lengths: ``Box(c, [0.1, 0.1, 0.1])``
    is a 20 cm cube. :meth:`from_size` takes full side lengths, as Coal does.

    Parameters
    ----------
    center : array_like, (3,)
        Centre in the world frame, metres.
    half_extents : array_like, (3,)
        HALF side lengths along the box's own x, y, z axes, each > 0, metres.
    rotation : array_like, (3, 3), optional
        Orientation of the box axes in the world frame (columns = box axes); identity by default.
    name : str, optional
    """

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rotation: tuple | None = None
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Box", self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        he = check_vector(self.half_extents, f"{label} half_extents")
        for axis, h in zip("xyz", he):
            check_positive(h, f"{label} half_extents[{axis}]", maximum=MAX_LENGTH)
        object.__setattr__(self, "half_extents", he)
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))

    @classmethod
    def from_size(cls, center, size, rotation=None, name: str | None = None) -> Box:
        """A box of FULL side lengths ``size`` (x, y, z), metres, as ``coal.Box`` takes them."""
        return cls(center, 0.5 * np.asarray(check_vector(size, _label("Box", name) + " size")), rotation, name)

    @property
    def size(self) -> tuple[float, float, float]:
        """Full side lengths (x, y, z), metres: twice :attr:`half_extents`."""
        return tuple(2.0 * h for h in self.half_extents)

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """Coal geometry (``coal.Box`` takes full side lengths) and its world placement."""
        sides = 2.0 * np.array(self.half_extents)
        return coal.Box(*sides), pin.SE3(_rot_array(self.rotation), np.array(self.center))


@dataclass(frozen=True)
class Capsule:
    """A capsule obstacle: all points within ``radius`` of the segment ``a``-``b``.

    Parameters
    ----------
    a, b : array_like, (3,)
        End points of the axis segment, metres (``a == b`` gives a sphere).
    radius : float
        Radius > 0.
    name : str, optional

    See Also
    --------
    Capsule.from_axis : the (centre, radius, length, rotation) form, Coal's own.
    """

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    name: str | None = field(default=None, compare=False)

    def __post_init__(self):
        label = _label("Capsule", self.name)
        object.__setattr__(self, "a", check_vector(self.a, f"{label} a"))
        object.__setattr__(self, "b", check_vector(self.b, f"{label} b"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))

    @classmethod
    def from_axis(cls, center, radius: float, length: float, rotation=None, name: str | None = None) -> Capsule:
        """Capsule centred at ``center`` whose segment of ``length`` runs along the z column of ``rotation``."""
        label = _label("Capsule", name)
        c = np.array(check_vector(center, f"{label} center"))
        length = check_positive(length, f"{label} length", minimum=0.0, maximum=MAX_LENGTH)
        axis = _rot_array(_rotation(rotation, f"{label} rotation"))[:, 2]
        return cls(c - 0.5 * length * axis, c + 0.5 * length * axis, radius, name=name)

    @property
    def length(self) -> float:
        """Length of the axis segment (cylinder part)."""
        return float(np.linalg.norm(np.subtract(self.b, self.a)))

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """``coal.Capsule(radius, length)`` (axis = local z, centred) and its world placement."""
        a, b = np.array(self.a), np.array(self.b)
        u = b - a
        L = float(np.linalg.norm(u))
        if L > 0.0:
            # Any rotation taking z to u will do; the capsule is symmetric about its axis.
            R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), u / L).matrix()
        else:
            R = np.eye(3)
        return coal.Capsule(self.radius, L), pin.SE3(R, 0.5 * (a + b))


@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder obstacle: ``coal.Cylinder(radius, length)``, its axis the local z, centred.

    Flat ends, unlike :class:`Capsule` (a capsule of the same radius and length holds it, and more:
    a can modelled as a capsule reaches ``radius`` past each end).

    Parameters
    ----------
    center : array_like, (3,)
        Centre (the middle of the axis) in the world frame, metres.
    radius : float
        Radius > 0, metres.
    length : float
        Full length of the axis > 0, metres (MoveIt's cylinder ``height``).
    rotation : array_like, (3, 3), optional
        Orientation in the world; its z column is the axis. Identity (axis = world z) by default.
    name : str, optional

    Notes
    -----
    Distances are Coal's, signed. Measured with Coal 3: for a sphere whose centre is inside,
    Coal's sphere-cylinder test reads the radial depth, even where an end is nearer (a sphere at
    the end face reads as deep as at the middle); still negative, so contact all the same.
    """

    center: tuple[float, float, float]
    radius: float
    length: float
    rotation: tuple | None = None
    name: str | None = field(default=None, compare=False)

    _coal = coal.Cylinder

    def __post_init__(self):
        label = _label(type(self).__name__, self.name)
        object.__setattr__(self, "center", check_vector(self.center, f"{label} center"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"{label} radius", maximum=MAX_LENGTH))
        object.__setattr__(self, "length", check_positive(self.length, f"{label} length", maximum=MAX_LENGTH))
        object.__setattr__(self, "rotation", _rotation(self.rotation, f"{label} rotation"))

    @property
    def axis(self) -> np.ndarray:
        """Unit direction of the axis in the world (the z column of :attr:`rotation`)."""
        return _rot_array(self.rotation)[:, 2].copy()

    def to_coal(self) -> tuple[coal.CollisionGeometry, pin.SE3]:
        """``coal.Cylinder(radius, length)`` (``coal.Cone`` for a cone) and its world placement."""
        return type(self)._coal(self.radius, self.length), pin.SE3(_rot_array(self.rotation), np.array(self.center))


@dataclass(frozen=True)
class Cone(Cylinder):
    """A solid cone obstacle: ``coal.Cone(radius, length)``, centred on its axis (the local z), its
    base (of ``radius``) at ``-length / 2`` and its tip at ``+length / 2``, as MoveIt's cone.

    The parameters are :class:`Cylinder`'s (``isinstance(cone, Cylinder)`` is true: same fields,
    another Coal shape).
    """

    _coal = coal.Cone
