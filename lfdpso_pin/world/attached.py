"""Objects attached to a link of the robot (a grasped box): MoveIt's attached collision objects.

:meth:`Robot.attach <lfdpso_pin.Robot.attach>` (this module's :func:`attach`) returns a **new** robot whose
collision and visual models are copies of the robot's with one more geometry object, the attached object, on
the link's joint. The robot it was called on is left as it was: a planner built on it keeps checking what it
was built with. Every check builds its geometry from ``robot.collision_model``, so the object moves with its
link in all of them (the fitness, the search's validity test, the verdict, the reactive checks), and the
viewer, which draws ``robot.visual_model``, draws it.

What it is checked against, as MoveIt checks an attached body:

* the world's obstacles (the object's name stands for a link in ``allowed_collisions``, so a MoveIt matrix
  entry between the object and a world object allows that pair, and one between its link and the table
  does not allow the object to touch the table);
* the robot's links, but its own link and its ``touch_links`` (the fingers that hold it). A link on the same
  joint as the object (one rigid body with it, e.g. the Panda's ``panda_link7`` when the fingers are locked)
  is at a constant distance from it: a contact with one that is not a touch link is refused here, once, since
  it would be a collision in every configuration.

The object's placement in its link is recorded (:attr:`AttachedObject.placement`), and the collision model's
copy is checked against the record wherever it is used (:func:`attached_geometries`): a robot whose collision
model was replaced after the attach is refused rather than checked without its object.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .._base.thread_data import ThreadData
from ..errors import LfdPsoError
from .obstacles import PointCloud, as_obstacles, obstacle_to_dict

__all__ = ["AttachedObject", "attach", "attached_geometries", "geometry_owners", "attached_record", "check_attached"]

#: The colour the viewer draws attached objects in (RGBA).
ATTACHED_RGBA = (0.85, 0.55, 0.15, 1.0)


@dataclass(frozen=True)
class AttachedObject:
    """An object attached to a link: its name, the link, the links it may touch, and its placement in the link.

    Attributes
    ----------
    name : str
        The object's name (its obstacle's, a MoveIt object id): the name of its geometry object and the name
        ``allowed_collisions`` use for it.
    link : str
        The link (body frame) it moves with.
    touch_links : tuple of str
        Links it may touch (its own link is always one).
    placement : ndarray, (4, 4)
        Its shape's frame in the link's frame (homogeneous; a read-only array, rebuilt from the immutable
        record on every read, so that no copy, pickle or edit can change it).
    obstacle : Obstacle
        The obstacle as given to :func:`attach` (frozen).
    """

    name: str
    link: str
    touch_links: tuple[str, ...]
    matrix: tuple[tuple[float, ...], ...]
    obstacle: object

    @property
    def placement(self) -> np.ndarray:
        out = np.array(self.matrix, dtype=float)
        out.flags.writeable = False
        return out

    @property
    def exempt(self) -> frozenset[str]:
        """The links it is never checked against: its link and its touch links."""
        return frozenset((self.link, *self.touch_links))


def attach(robot, link: str, obstacle, *, touch_links=(), q=None):
    """A new robot with ``obstacle`` attached to ``link`` (see the module notes).

    Parameters
    ----------
    robot : Robot
    link : str
        A link (body frame) of the robot.
    obstacle : Sphere, Box, Capsule, Cylinder, Cone or Mesh
        The object (a mesh is checked as its convex hull, as the robot's own meshes), placed in the frame of
        ``link`` (MoveIt's ``AttachedCollisionObject`` with ``header.frame_id`` the link), or in the robot's
        base frame when ``q`` is given.
    touch_links : iterable of str
        Links the object may touch (the fingers that hold it); its own link always may.
    q : array_like, optional
        Joint angles (nv,) or a configuration (nq,) at which ``obstacle`` is placed in the base frame: the
        object is then fixed to the link where the link is at ``q``.

    Returns
    -------
    Robot
        A copy of ``robot`` (the same model, IK solver, limits and SRDF) with copies of its collision and
        visual models holding the object; ``robot`` itself is unchanged.

    Raises
    ------
    LfdPsoError
        A robot without a collision model; an unknown link or touch link; a point cloud; a name already taken
        by a geometry of the robot; a contact with a link on the same joint that is not a touch link.
    """
    if robot.collision_model is None:
        raise LfdPsoError(f"robot {robot.name!r} has no collision model to attach an object to")
    model = robot.model
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    _check_link(link, links, robot.name, "link")
    touch = tuple(dict.fromkeys(str(t) for t in _names(touch_links)))
    for t in touch:
        _check_link(t, links, robot.name, "touch_links")
    (ob,) = as_obstacles([obstacle])
    if isinstance(ob, PointCloud):
        raise LfdPsoError("attach: a point cloud cannot be attached; attach a primitive or a mesh")
    name = ob.name or "attached_object"
    taken = {go.name for go in robot.collision_model.geometryObjects}
    if name in taken:
        raise LfdPsoError(f"attach: robot {robot.name!r} already has a geometry named {name!r}; name the object")
    geom, M = ob.to_coal()
    fid = model.getFrameId(link, pin.FrameType.BODY)
    frame = model.frames[fid]
    if q is not None:
        data = model.createData()  # our own: never the user's robot.data, never a shared one
        pin.framesForwardKinematics(model, data, robot.configuration(robot.check_q(q, "q")))
        M = data.oMf[fid].inverse() * M
    matrix = tuple(tuple(float(x) for x in row) for row in M.homogeneous)
    obj = AttachedObject(name=name, link=link, touch_links=touch, matrix=matrix, obstacle=ob)
    go = pin.GeometryObject(name, frame.parentJoint, fid, frame.placement * M, geom)
    go.meshColor = np.array(ATTACHED_RGBA)
    _refuse_rigid_contacts(robot, go, obj)
    new = copy.copy(robot)
    cm = robot.collision_model.copy()
    cm.addGeometryObject(go)
    new.collision_model = cm
    if robot.visual_model is not None:
        vm = robot.visual_model.copy()
        vm.addGeometryObject(pin.GeometryObject(go))
        new.visual_model = vm
    new._threads = ThreadData(model)  # its own per-thread Data (copies start without)
    new._attached = tuple(robot.attached) + (obj,)
    return new


def attached_geometries(robot, gmodel=None) -> dict[int, AttachedObject]:
    """The attached objects of ``robot`` by the index of their geometry in ``gmodel`` (``robot.collision_model``
    by default, or a copy of it in the same order), checked against the record.

    Raises
    ------
    LfdPsoError
        If the geometry model no longer holds an attached object where it was attached (a collision model
        replaced after :func:`attach`).
    """
    objects = tuple(getattr(robot, "attached", ()))
    if not objects:
        return {}
    gmodel = robot.collision_model if gmodel is None else gmodel
    index = {go.name: i for i, go in enumerate(gmodel.geometryObjects)}
    out = {}
    for obj in objects:
        i = index.get(obj.name)
        go = gmodel.geometryObjects[i] if i is not None else None
        fid = robot.model.getFrameId(obj.link, pin.FrameType.BODY)
        if go is None or go.parentFrame != fid:
            raise LfdPsoError(
                f"robot {robot.name!r}: its collision model no longer holds the attached object {obj.name!r} on "
                f"{obj.link!r} (the model was replaced after attach): attach it again"
            )
        out[i] = obj
    return out


def geometry_owners(robot, gmodel) -> list[str]:
    """Per geometry object of ``gmodel`` (the robot's collision model or a copy in its order), what owns it:
    its link's name, or an attached object's name (what messages and ``allowed_collisions`` call it)."""
    attached = attached_geometries(robot, gmodel)
    frames = robot.model.frames
    return [
        attached[i].name if i in attached else frames[go.parentFrame].name
        for i, go in enumerate(gmodel.geometryObjects)
    ]


def attached_record(robot) -> list[dict]:
    """The attached objects of ``robot`` as JSON-native records (what a plan file stores, in order): name,
    link, touch links, placement (4x4 rows) and the obstacle's scene entry."""
    return [
        dict(
            name=o.name,
            link=o.link,
            touch_links=list(o.touch_links),
            placement=[list(row) for row in o.matrix],
            obstacle=obstacle_to_dict(o.obstacle),
        )
        for o in getattr(robot, "attached", ())
    ]


def check_attached(record, robot, what: str) -> None:
    """Refuse ``robot`` unless it carries the attached objects of ``record`` (:func:`attached_record` of the
    robot something was checked with, as JSON read it back), exactly: the same names, links, touch links,
    placements and shapes.

    ``record`` None (a file of a release before attached objects) stands for none, and is refused only for a
    robot that carries some.

    Raises
    ------
    LfdPsoError
        One line naming the first object that differs, or a malformed record.
    """
    if record is not None and (
        not isinstance(record, list | tuple) or not all(isinstance(r, dict) and "name" in r for r in record)
    ):
        raise LfdPsoError(f"{what}: malformed record of attached objects: expected an array of objects with a name")
    # JSON text, as a file holds it: tuples as lists, floats as read back (repr round-trips them exactly).
    mine = {r["name"]: r for r in json.loads(json.dumps(attached_record(robot)))}
    theirs = {r["name"]: r for r in record or ()}
    name = getattr(robot, "name", "?")
    for key, r in theirs.items():
        if key not in mine:
            raise LfdPsoError(
                f"{what} was checked with the object {key!r} attached to {r.get('link')!r}, which robot {name!r} "
                "does not carry: attach it (Robot.attach) as it was"
            )
        diff = [k for k in ("link", "touch_links", "placement", "obstacle") if mine[key].get(k) != r.get(k)]
        if diff:
            raise LfdPsoError(
                f"{what}: robot {name!r}'s attached object {key!r} differs from the one it was checked with "
                f"(its {', '.join(diff)}): attach it as it was"
            )
    for key, r in mine.items():
        if key not in theirs:
            old = " (a file that records none)" if record is None else ""
            raise LfdPsoError(
                f"{what} was checked without the object {key!r} that robot {name!r} carries on {r['link']!r}{old}: "
                "use the robot it was checked with"
            )


def _names(x) -> list:
    if isinstance(x, str):
        return [x]
    return list(x or ())


def _check_link(name, links: set, robot_name: str, what: str) -> None:
    if not isinstance(name, str) or name not in links:
        raise LfdPsoError(
            f"attach: {what} {name!r} is not a link of {robot_name!r}; its links: {', '.join(sorted(links))}"
        )


def _refuse_rigid_contacts(robot, go: pin.GeometryObject, obj: AttachedObject) -> None:
    """Refuse a contact between the object and a link on its joint that is not exempt: one rigid body, so the
    contact would hold in every configuration (the checks leave such constant pairs out)."""
    frames = robot.model.frames
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    for other in robot.collision_model.geometryObjects:
        if other.disableCollision or other.parentJoint != go.parentJoint:
            continue
        owner = frames[other.parentFrame].name
        if owner in obj.exempt:
            continue
        result.clear()
        d = coal.distance(go.geometry, _tf(go.placement), other.geometry, _tf(other.placement), request, result)
        if d < 0.0:
            raise LfdPsoError(
                f"attach: {obj.name!r} on {obj.link!r} touches link {owner!r} (signed distance {d:.4g} m), which "
                f"moves with it: add {owner!r} to touch_links if the contact is intended"
            )


def _tf(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(M.rotation, M.translation)
