"""A Panda on a table with its allowed-collision matrix, holding a box: plans checked independently.

The MoveIt scene (``benchmarks/data/moveit/grasped_table.yaml``, a PlanningScene YAML) holds a table whose
top is 3 mm above the robot's base (``panda_link0`` inside it, allowed by the scene's
``allowed_collision_matrix``), a cup, and a box of 4 x 4 x 8 cm attached to ``panda_hand``
(``robot_state.attached_collision_objects``, touch links the two fingers). It is read as a MoveIt user's file
is: ``load_scene``, ``moveit.attach_scene_objects``, ``moveit.load_allowed_collisions``. Three position goals
over the table: the learned motion to the first sweeps the box through the cup; at the last the hand is 5 cm
over the table, where a hand pointing down would put the box 1.4 cm into it.

Each plan is judged by a check of its own, built here from Pinocchio's FK and Coal (never the library's
checker): every collision geometry of the robot (meshes as convex hulls) against the world (the base-table
pair allowed), and the box, at FK(panda_hand) x its offset, against the world, the table, and the robot's
links but its own and its touch links, at every waypoint and 10 joint-space points per segment. The same
goals planned for the robot without the box show what the box's checks change.

A part of ``bench_moveit.py`` (not a ``bench_*`` script, so that ``run_all.py`` runs it once, there). Alone::

    python benchmarks/grasped_table.py [--out results/bench]
"""

from __future__ import annotations

import time
import warnings

import coal
import harness as C  # noqa: I001 (sets BLAS threads first)
import numpy as np
import pinocchio as pin

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, load_scene, make_demonstrations  # noqa: E402
from lfdpso_pin.moveit import attach_scene_objects, load_allowed_collisions  # noqa: E402

SCENE = C.ROOT / "benchmarks" / "data" / "moveit" / "grasped_table.yaml"
GOALS = ([0.5, 0.15, 0.2], [0.5, 0.15, 0.07], [0.5, 0.15, 0.05])
KEYS = ("arm", "box_world", "box_table", "box_links")


def independent_check(robot, Q, world, box_half, offset, exempt_links, substeps: int = 10) -> dict:
    """Smallest signed distances (m) along ``Q`` by Pinocchio's FK and Coal: ``arm`` (robot geometry to the
    world, panda_link0-table allowed), ``box_world``, ``box_table`` and ``box_links`` (the box to the links
    not in ``exempt_links``)."""
    m, cm = robot.model, robot.collision_model
    data, gd = m.createData(), pin.GeometryData(cm)
    hand = m.getFrameId("panda_hand", pin.FrameType.BODY)
    geoms = []
    for go in cm.geometryObjects:
        g = go.geometry.clone()
        if isinstance(g, coal.BVHModelBase):
            g.buildConvexHull(True, "Qt")
            g = g.convex
        geoms.append(g)
    links = [m.frames[go.parentFrame].name for go in cm.geometryObjects]
    shapes = [(o.name, *o.to_coal()) for o in world]
    box = coal.Box(*(2 * np.asarray(box_half)))
    t = np.linspace(0.0, 1.0, substeps, endpoint=False)[None, :, None]
    P = np.vstack([(Q[:-1, None] * (1 - t) + Q[1:, None] * t).reshape(-1, Q.shape[1]), Q[-1:]])

    def dist(g1, M1, g2, M2):
        return coal.distance(
            g1, coal.Transform3s(M1.rotation, M1.translation), g2, coal.Transform3s(M2.rotation, M2.translation),
            coal.DistanceRequest(), coal.DistanceResult(),
        )  # fmt: skip

    out = dict.fromkeys(KEYS, np.inf)
    for q in P:
        pin.framesForwardKinematics(m, data, q)
        pin.updateGeometryPlacements(m, data, cm, gd, q)
        B = data.oMf[hand] * offset
        for name, g, M in shapes:
            for i in range(len(geoms)):
                if (links[i], name) != ("panda_link0", "table"):
                    out["arm"] = min(out["arm"], dist(geoms[i], gd.oMg[i], g, M))
            d = dist(box, B, g, M)
            out["box_world"] = min(out["box_world"], d)
            if name == "table":
                out["box_table"] = min(out["box_table"], d)
        for i in range(len(geoms)):
            if links[i] not in exempt_links:
                out["box_links"] = min(out["box_links"], dist(box, B, geoms[i], gd.oMg[i]))
    return out


def run() -> tuple[list[str], list]:
    """The report's parts and targets."""
    bare = load_robot("panda", collision="mesh")
    world = load_scene(SCENE, robot=bare)
    robot = attach_scene_objects(SCENE, bare)
    allowed = load_allowed_collisions(SCENE, robot, world)
    (box,) = robot.attached
    offset = pin.SE3(box.placement)
    # On the links of the hand's joint (one rigid body with the box) only the fingers may touch it; the rest
    # are at a constant distance, checked by attach(): the check here measures them anyway.
    exempt = {"panda_hand", *box.touch_links}
    axes = (np.linspace(0.35, 0.65, 3), np.linspace(-0.25, 0.25, 3), np.linspace(0.25, 0.65, 3))
    goals = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    demos = make_demonstrations(bare, goals)
    mpg = MPG().fit(demos.queries, demos)
    rows, clear, box_table = [], 0, []
    for goal in GOALS:
        got = {}
        for who, r in (("box", robot), ("no box", bare)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # extrapolation beyond the 3 x 3 x 3 grid; the retiming
                planner = LfdPsoPlanner(r, mpg, world, space="joint", allowed_collisions=allowed)
                _, cpu, plan = C.clock(lambda planner=planner, goal=goal: planner.plan(goal, seed=0))
            d = independent_check(bare, plan.q, world, box.obstacle.half_extents, offset, exempt)
            got[who] = (plan, cpu, d)
        plan, cpu, d = got["box"]
        ok = plan.success and min(d.values()) > 0.0
        clear += ok
        box_table.append(d["box_table"])
        blind, _, dn = got["no box"]
        rows.append(
            [
                str(goal), C.fmt(plan.success), C.fmt(cpu), *(C.fmt(1e3 * d[k]) for k in KEYS), C.fmt(ok),
                f"{C.fmt(blind.success)}: box-world {C.fmt(1e3 * dn['box_world'])}, box-table "
                f"{C.fmt(1e3 * dn['box_table'])}",
            ]
        )  # fmt: skip
    parts = [
        "### A grasped box over a table (Panda, collision meshes as convex hulls; ACM: panda_link0-table)\n",
        C.table(
            [
                "goal [m]",
                "success",
                "CPU [s]",
                "arm-world [mm]",
                "box-world [mm]",
                "box-table [mm]",
                "box-links [mm]",
                "clear (independent)",
                "without the box: success, box distances [mm]",
            ],
            rows,
        ),  # fmt: skip
        "\nDistances are the smallest along the plan (waypoints and 10 points per segment), by Pinocchio FK and "
        "Coal built in the benchmark. Without the box, the library plans for the bare arm: its verdict is "
        "right for the arm, and the box's distances show where the held box would have gone.\n",
    ]
    targets = [
        C.Target("grasped box: plans clear by the independent check", clear, len(GOALS), ">=", spec="d"),
        C.Target("grasped box: smallest box-table distance", 1e3 * min(box_table), 0.0, ">=", "mm"),
    ]
    return parts, targets


def main() -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args()
    t0 = time.perf_counter()
    parts, targets = run()
    parts = [C.header("A grasped box over a table", args.quick), *parts]
    return C.finish(parts, targets, t0, args.out, "grasped_table")


if __name__ == "__main__":
    raise SystemExit(main())
