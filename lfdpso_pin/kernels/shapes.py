"""Coal primitives as the compiled kernel's shape table (no numba here).

A shape is a kind (the codes of :mod:`lfdpso_pin.kernels.compiled`), up to three parameters in Coal's own
conventions (``Sphere.radius``; ``Capsule``/``Cylinder``/``Cone`` ``radius, halfLength`` about local z;
``Box.halfSide``), the joint that carries it (0: fixed in the world) and its placement in that joint's
frame. Only these primitives have a kernel; a mesh, a convex hull, an octree, a plane or a half space has
none, and a scene that holds one keeps Coal's path (:func:`shape_of` returns None).

Every pair of these kinds has a kernel (:data:`PAIRS`): a sphere against every kind (exact: the signed
distance of its centre, minus its radius); two capsules (the closest points of their segments, exact);
a capsule against a box, a cylinder or a cone (a 1-D convex search on the capsule's axis, within
``pairs.LINE_TOL`` when apart); cylinders, boxes and cones among themselves by GJK (within
``gjk.GJK_TOL`` when apart; :data:`GJK_PAIRS`): where those overlap the kernel gives no depth (NaN),
and Coal's EPA gives it.

A robot link modelled as a cylinder with a sphere of the same radius on each end cap (the Panda's
``panda_collision.urdf``: 13 such triples) *is* a capsule: the union of the three is the capsule, point
for point. :func:`robot_shapes` fuses each such triple into one capsule; its distance is then the
minimum of Coal's three distances exactly whenever it is >= 0 (a distance to a union is the least
distance to its parts), and in penetration it is the capsule's depth, which is at least the deepest part's.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

SPHERE, CAPSULE, CYLINDER, BOX, CONE = 0, 1, 2, 3, 4
KIND_NAMES = ("sphere", "capsule", "cylinder", "box", "cone")
#: Pairs of kinds (low code first) that have a kernel: all of them.
PAIRS = frozenset((a, b) for a in range(5) for b in range(a, 5))
#: The pairs measured by GJK: exact apart, no depth in penetration (NaN: Coal's EPA decides).
GJK_PAIRS = frozenset((a, b) for a in (CYLINDER, BOX, CONE) for b in (CYLINDER, BOX, CONE) if a <= b)
#: A sphere is a cylinder's end cap when its radius and centre match to within this (m).
FUSE_TOL = 1e-9


def pair_supported(ka: int, kb: int) -> bool:
    """Whether the kinds ``ka`` and ``kb`` (either order) have a kernel."""
    return (min(ka, kb), max(ka, kb)) in PAIRS


def shape_of(geometry) -> tuple[int, tuple[float, float, float]] | None:
    """``(kind, params)`` of a Coal primitive, or None for any other geometry (mesh, hull, octree, ...)."""
    # Exact type checks: a subclass (or Coal's ConvexBase of a hull) is not the primitive.
    t = type(geometry)
    if t is coal.Sphere:
        return SPHERE, (float(geometry.radius), 0.0, 0.0)
    if t is coal.Capsule:
        return CAPSULE, (float(geometry.radius), float(geometry.halfLength), 0.0)
    if t is coal.Cylinder:
        return CYLINDER, (float(geometry.radius), float(geometry.halfLength), 0.0)
    if t is coal.Box:
        h = np.asarray(geometry.halfSide, dtype=float)
        return BOX, (float(h[0]), float(h[1]), float(h[2]))
    if t is coal.Cone:
        return CONE, (float(geometry.radius), float(geometry.halfLength), 0.0)
    return None


def bound_radius(kind: int, prm) -> float:
    """Radius of the smallest sphere about the shape's centre that holds it."""
    a, b, c = prm
    if kind == SPHERE:
        return a
    if kind == CAPSULE:
        return a + b
    if kind in (CYLINDER, CONE):
        return float(np.hypot(a, b))
    return float(np.sqrt(a * a + b * b + c * c))


def placement_row(se3) -> np.ndarray:
    """A placement (``pinocchio.SE3`` or ``coal.Transform3s``) as 12 numbers: rotation row-major, translation."""
    R = np.asarray(se3.rotation, dtype=float)
    t = np.asarray(se3.translation, dtype=float)
    return np.concatenate([R.ravel(), t])


@dataclass(frozen=True)
class Shape:
    """One primitive of the table: its kind, parameters, joint and placement in that joint's frame.

    ``sources`` are the indices of the geometry objects it stands for (three for a fused capsule).
    """

    kind: int
    prm: tuple[float, float, float]
    joint: int
    placement: np.ndarray  # (12,)
    sources: tuple[int, ...]

    @property
    def bound(self) -> float:
        return bound_radius(self.kind, self.prm)


def robot_shapes(geom_model, ids, fuse: bool = True) -> list[Shape] | None:
    """The shapes of the geometry objects ``ids`` of a ``pinocchio.GeometryModel``, or None if one is not a
    primitive. With ``fuse``, a cylinder with a sphere of its radius on each cap becomes one capsule."""
    objs = {}
    for gid in ids:
        go = geom_model.geometryObjects[gid]
        sp = shape_of(go.geometry)
        if sp is None:
            return None
        objs[gid] = (sp, int(go.parentJoint), go.placement)
    used: set[int] = set()
    out: list[Shape] = []
    if fuse:
        for gid, ((kind, prm), joint, M) in objs.items():
            if kind != CYLINDER:
                continue
            r, hl = prm[0], prm[1]
            caps = []
            for z in (hl, -hl):
                centre = M.act(np.array([0.0, 0.0, z]))
                for sid, ((k2, p2), j2, M2) in objs.items():
                    if (
                        k2 == SPHERE
                        and sid not in used
                        and sid not in caps
                        and j2 == joint
                        and abs(p2[0] - r) <= FUSE_TOL
                        and np.linalg.norm(M2.translation - centre) <= FUSE_TOL
                    ):
                        caps.append(sid)
                        break
            if len(caps) == 2:
                used.update([gid, *caps])
                out.append(Shape(CAPSULE, (r, hl, 0.0), joint, placement_row(M), (gid, *caps)))
    for gid, ((kind, prm), joint, M) in objs.items():
        if gid not in used:
            out.append(Shape(kind, prm, joint, placement_row(M), (gid,)))
    out.sort(key=lambda s: s.sources[0])  # the geometry model's order
    return out


def world_shape(geometry, placement, source: int = -1) -> Shape | None:
    """A shape fixed in the world (an obstacle), or None if ``geometry`` is not a primitive."""
    sp = shape_of(geometry)
    if sp is None:
        return None
    return Shape(sp[0], sp[1], 0, placement_row(placement), (source,))
