"""Which pairs of the robot's own links the self-collision check measures (:class:`SelfPairs`).

Every pair of the robot's enabled collision geometries, minus

* pairs on the same joint (one rigid body: their distance never changes, and parts of a link that touch
  would touch in every configuration);
* adjacent links, on a parent and a child joint (a joint's two links meet at the joint);
* with an SRDF (a preset's, ``Robot.from_urdf(..., srdf=)``, CLI ``--srdf``): its ``disable_collisions``
  pairs, removed by Pinocchio's own ``pin.removeCollisionPairs``;
* for an object attached to a link (:mod:`lfdpso_pin.world.attached`): none of the rules above, but its
  own link and its touch links (MoveIt's attached bodies); it is checked against every other link, the
  adjacent ones too, and never disabled at ``q_ref``;
* without one: the pairs of a user's own ``GeometryModel`` when it lists collision pairs; otherwise all
  pairs, minus those in contact at the robot's reference configuration ``q_ref`` (named in
  ``disabled_at_reference`` and in the plan's report).

The geometry is a copy of the robot's (the user's objects are never modified): meshes as convex hulls, as
the obstacle scene checks them, and a cylinder with a sphere of its radius on each end (example-robot-data's
Panda is made of them) as one capsule: the same solid, so the same distances where apart and the same
verdict (checked in the tests), with a ninth of the Coal calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import LfdPsoError
from . import attached
from .broad_phase import _no_warm_start

__all__ = ["SelfPairs", "self_pairs", "PAIR_SOURCES"]

#: Where the checked pairs come from (:attr:`SelfPairs.source`).
PAIR_SOURCES = ("srdf", "collision model", "reference configuration")


@dataclass(frozen=True)
class SelfPairs:
    """The checked pairs: ``geom_model`` (the copied geometry, with exactly these collision pairs), per pair its
    two links (frame names) and joints, the pairs' ``source`` (:data:`PAIR_SOURCES`), the SRDF, and the link
    pairs the no-SRDF rule disabled."""

    geom_model: pin.GeometryModel
    links: list
    joints: list
    source: str
    srdf: str | None
    disabled_at_reference: list


def self_pairs(robot, srdf=None) -> SelfPairs:
    """The self-collision pairs of ``robot`` (see the module notes); ``srdf`` overrides ``robot.srdf``.

    Raises
    ------
    LfdPsoError
        An SRDF that is missing or that Pinocchio cannot read.
    """
    model = robot.model
    srdf = srdf if srdf is not None else getattr(robot, "srdf", None)
    srdf = None if srdf is None else str(srdf)
    gm, parts = _own_geometry(robot.collision_model)
    held = attached.attached_geometries(robot)  # by the user's geometry index
    # An attached object's own part (never fused: fusing takes cylinders and spheres of one link).
    objects = {a: held[parts[a][0]] for a in range(len(parts)) if parts[a][0] in held}
    wanted = _wanted_pairs(model, robot.collision_model, srdf)
    source = "srdf" if srdf else ("collision model" if wanted is not None else "reference configuration")
    joint = [go.parentJoint for go in gm.geometryObjects]
    frame_link = [model.frames[go.parentFrame].name for go in gm.geometryObjects]
    parents = model.parents
    for a in range(len(parts)):
        for b in range(a + 1, len(parts)):
            ja, jb = joint[a], joint[b]
            if a in objects or b in objects:
                if ja != jb and _attached_pair(objects, frame_link, a, b):
                    gm.addCollisionPair(pin.CollisionPair(a, b))
                continue  # on one joint: a constant distance, refused by attach() when in contact
            if ja == jb or parents[ja] == jb or parents[jb] == ja:
                continue  # one rigid body, or adjacent links
            if wanted is None or any((min(i, j), max(i, j)) in wanted for i in parts[a] for j in parts[b]):
                gm.addCollisionPair(pin.CollisionPair(a, b))
    link = [objects[k].name if k in objects else frame_link[k] for k in range(len(parts))]
    disabled = []
    if source == "reference configuration" and len(gm.collisionPairs):
        gd = gm.createData()
        _no_warm_start(gd)
        pin.computeCollisions(model, model.createData(), gm, gd, robot.configuration(robot.q_ref), False)
        # Indices, not the pair objects: those are views into the vector that a removal shifts. An attached
        # object's pairs stay: it touches what it may touch by its touch links, as in MoveIt, never by q_ref.
        hits = zip(gm.collisionPairs, gd.collisionResults)
        touching = [
            (cp.first, cp.second)
            for cp, r in hits
            if r.isCollision() and cp.first not in objects and cp.second not in objects
        ]
        for a, b in touching:
            gm.removeCollisionPair(pin.CollisionPair(a, b))
        disabled = sorted({_ordered(link[a], link[b]) for a, b in touching})
    pairs = [(cp.first, cp.second) for cp in gm.collisionPairs]
    return SelfPairs(
        geom_model=gm,
        links=[(link[a], link[b]) for a, b in pairs],
        joints=[(joint[a], joint[b]) for a, b in pairs],
        source=source,
        srdf=srdf,
        disabled_at_reference=disabled,
    )


def _attached_pair(objects: dict, frame_link: list, a: int, b: int) -> bool:
    """Whether the pair (a, b) with an attached object is checked: not when the other is its link or a touch
    link (of either, for two attached objects)."""
    return not any(x in objects and frame_link[y] in objects[x].exempt for x, y in ((a, b), (b, a)))


def _wanted_pairs(model, cmodel, srdf) -> set | None:
    """The user's geometry pairs allowed by the SRDF or listed in the collision model; None: all."""
    if srdf is None:
        listed = {(min(cp.first, cp.second), max(cp.first, cp.second)) for cp in cmodel.collisionPairs}
        return listed or None
    if not Path(srdf).is_file():
        raise LfdPsoError(f"SRDF not found: {srdf}")
    full = cmodel.copy()
    full.removeAllCollisionPairs()
    full.addAllCollisionPairs()
    try:
        pin.removeCollisionPairs(model, full, srdf, False)
    except (RuntimeError, ValueError) as exc:
        raise LfdPsoError(f"cannot read SRDF {srdf}: {' '.join(str(exc).split())}") from None
    return {(min(cp.first, cp.second), max(cp.first, cp.second)) for cp in full.collisionPairs}


def _ordered(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


def _own_geometry(cmodel: pin.GeometryModel) -> tuple[pin.GeometryModel, list[list[int]]]:
    """Copies of the enabled collision objects (meshes as convex hulls, capsules fused), and per copy the
    indices of the user's objects it stands for."""
    objs = list(cmodel.geometryObjects)
    used: set[int] = set()
    gm, parts = pin.GeometryModel(), []
    for i, go in enumerate(objs):
        if go.disableCollision or i in used:
            continue
        ends = _capsule_ends(objs, i, used) if isinstance(go.geometry, coal.Cylinder) else None
        g = go.copy()
        if ends is not None:
            g.geometry = coal.Capsule(go.geometry.radius, 2.0 * go.geometry.halfLength)
            used.update(ends)
        else:
            geom = go.geometry.clone()
            if isinstance(geom, coal.BVHModelBase):
                geom.buildConvexHull(True, "Qt")
                geom = geom.convex
            g.geometry = geom
        used.add(i)
        gm.addGeometryObject(g)
        parts.append([i, *(ends or ())])
    return gm, parts


def _capsule_ends(objs, i: int, used: set) -> list[int] | None:
    """The two spheres that make cylinder ``objs[i]`` a capsule: its radius, centred on its end caps, on its body."""
    cyl = objs[i]
    r, h = cyl.geometry.radius, cyl.geometry.halfLength
    tol = 1e-9 * max(1.0, r, h)
    ends = []
    for z in (h, -h):
        c = cyl.placement.act(np.array([0.0, 0.0, z]))
        match = next(
            (
                j
                for j, o in enumerate(objs)
                if j not in used
                and j not in ends
                and not o.disableCollision
                and isinstance(o.geometry, coal.Sphere)
                and o.parentJoint == cyl.parentJoint
                and o.parentFrame == cyl.parentFrame
                and abs(o.geometry.radius - r) <= tol
                and np.linalg.norm(o.placement.translation - c) <= tol
            ),
            None,
        )
        if match is None:
            return None
        ends.append(match)
    return ends
