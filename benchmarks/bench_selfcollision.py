"""Self-collision (issue #30, item 1): plans reported successful that self-collide, before and after; the cost.

Sets (the planner at its defaults, joint space, seed 0):

* ``planners``: bench_planners' random-sphere scenes (``harness.make_scenes``, seed 0), Panda and paper arm, the
  hybrid plan (the default);
* ``requests``: bench_requests' part 1 (Panda preset, pose goals around the demonstrations, 1-2 spheres on the
  request's own LfD path, R_safe 1 cm) and part 2 (starts near home to one position goal, no obstacles);
* ``mbm``: bench_mbm's three classes (Panda meshes as convex hulls, fingers open at 0.04 m, R_safe 1 mm, pose goal
  of the held-out goal configuration, leave-one-out MPG, time limit 30 s), the first ``--mbm-problems`` valid
  problems of each class;
* ``config goals``: the issue's case, Panda configuration goals drawn uniformly in the joint limits (fingers
  open, no obstacles).

"Before" is the same planner without its self-collision model (``planner._self_collision = None``, then its
builders rebuilt: no fitness term, no check, no refusal), which is the code before this change. Every plan is judged by
``harness.SelfChecker``: Pinocchio + Coal (``pin.computeCollisions``) on the SRDF-filtered pairs of the robot's
own collision model (the paper arm has no SRDF: all pairs minus adjacent links and those in contact at its
home), at the waypoints and 20 linear sub-steps per segment. Cost: CPU time (``time.process_time``) spent in
:class:`lfdpso_pin.SelfCollision`'s methods per plan, and each plan's CPU time, before and after (medians).

Usage::

    python benchmarks/bench_selfcollision.py [--quick] [--out results/bench] [--sets planners requests mbm config]
        [--scenes 20] [--mbm-problems 5]
"""

from __future__ import annotations

import functools
import sys
import tempfile
import time
import warnings
from pathlib import Path

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
import pinocchio as pin

from lfdpso_pin import (
    MPG,
    ConfigurationGoal,
    InfeasibleError,
    LfdPsoError,
    LfdPsoPlanner,
    load_robot,
    make_demonstrations,
)
from lfdpso_pin.scene import random_scene
from lfdpso_pin.world import self_collision as _sc

SETS = ("planners", "requests", "mbm", "config")
FINGERS = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}

# ----------------------------------------------------------------------------- CPU spent in self-collision
_spent = {"s": 0.0, "depth": 0}


def _timed(f):
    @functools.wraps(f)
    def g(*a, **k):
        _spent["depth"] += 1
        t = time.process_time()
        try:
            return f(*a, **k)
        finally:
            _spent["depth"] -= 1
            if _spent["depth"] == 0:  # the outermost call only
                _spent["s"] += time.process_time() - t

    return g


for _name in ("penetration_gradient", "check_path", "closest", "distances", "in_collision", "refuse"):
    setattr(_sc.SelfCollision, _name, _timed(getattr(_sc.SelfCollision, _name)))


# ----------------------------------------------------------------------------- one problem, both ways
def run(label, robot, checker, build, call) -> dict:
    """``build()`` -> planner, ``call(planner)`` -> plan, before and after; the independent verdicts."""
    out = dict(set=label)
    for mode in ("before", "after"):
        planner = build()
        if mode == "before":
            planner.__dict__["_self_collision"] = None
            planner._compose()  # its problem and report builders without it
        _spent["s"] = 0.0
        c0 = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                plan, err = call(planner), None
            except InfeasibleError as exc:
                plan, err = None, str(exc)
            except LfdPsoError as exc:  # unreachable etc.: the same both ways
                plan, err = None, str(exc)
        cpu = time.process_time() - c0
        rec = dict(cpu=cpu, self_cpu=_spent["s"], refused_self=bool(err and "self-collision" in err), error=err)
        if plan is not None:
            hits = checker.hits(plan.q)
            rec.update(
                success=plan.success,
                hits=hits,
                says_self=any(f.startswith("self-collision between") for f in plan.failures),
                min_self=None if plan.report.self_collision is None else plan.report.self_collision.min_distance_m,
            )
        else:
            rec.update(success=False, hits=None, says_self=False)
        out[mode] = rec
    return out


# ----------------------------------------------------------------------------- the sets
def planners_set(names, n, seed):
    for name in names:
        robot, _, mpg = C.learned(name)
        checker = C.SelfChecker(robot)
        for sc in C.make_scenes(robot, mpg, n, seed):

            def build(sc=sc, robot=robot, mpg=mpg):
                return LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe)

            yield run(f"planners: {name}", robot, checker, build, lambda pl, sc=sc: pl.plan(sc.query, seed=0))


def requests_set(n_pose, n_starts, seed):
    from bench_requests import _Path, fresh_fk, random_rotation

    robot, demos, mpg = C.learned("panda")
    checker = C.SelfChecker(robot)
    rng = np.random.default_rng(seed)  # bench_requests' part 1 draws, in its order
    lo, hi = demos.queries.min(axis=0), demos.queries.max(axis=0)
    grow = 0.3 * (hi - lo)
    home = fresh_fk(robot, robot.q_ref)
    free = LfdPsoPlanner(robot, mpg, space="joint")
    free.__dict__["_self_collision"] = None  # the scenes of bench_requests, as it drew them
    free._compose()  # its problem and report builders without it
    for i in range(n_pose):
        goal = pin.SE3(random_rotation(rng, 0.6) @ home.rotation, rng.uniform(lo - grow, hi + grow))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                prob = free.problem(goal)
            except LfdPsoError:
                continue
            n_spheres = int(rng.integers(1, 3))
            spheres = random_scene(robot, _Path(prob.t, prob.q_lfd), None, n_spheres, rng, (0.03, 0.06), 0.01)

        def build(spheres=spheres):
            return LfdPsoPlanner(robot, mpg, spheres, space="joint", r_safe=0.01)

        yield run("requests: pose goals", robot, checker, build, lambda pl, g=goal, i=i: pl.plan(g, seed=seed + i))
    rng = np.random.default_rng(seed + 1)  # part 2's starts
    goal, k = np.array([0.5, -0.1, 0.45]), 0
    while k < n_starts:
        q0 = robot.q_ref + rng.normal(0, 0.08, robot.nv)
        outside = np.any(q0 < robot.lower) or np.any(q0 > robot.upper)
        if outside or np.linalg.norm(robot.fk(q0) - home.translation) > 0.1:
            continue
        k += 1
        yield run(
            "requests: starts",
            robot,
            checker,
            lambda: LfdPsoPlanner(robot, mpg, space="joint"),
            lambda pl, q0=q0: pl.plan(goal, start=q0),
        )


def mbm_set(n_max, seed):
    import bench_mbm as M

    robot = M.panda_meshes()
    checker = C.SelfChecker(robot)
    with tempfile.TemporaryDirectory() as tmp:
        root = M.extract(Path(tmp))
        for cls in M.CLASSES:
            problems, _ = M.valid_problems(root, robot, cls)
            for i, obstacles, q0, q1 in problems[:n_max]:
                mpg = M.fit_model(robot, q0, [p[3] for p in problems if p[0] != i])
                goal = M.goal_of(robot, q1)

                def build(obstacles=obstacles, mpg=mpg):
                    return LfdPsoPlanner(robot, mpg, obstacles, space="joint", r_safe=M.R_SAFE, time_limit=M.OURS_LIMIT)

                r = run(f"mbm: {cls}", robot, checker, build, lambda pl, g=goal, q0=q0: pl.plan(g, seed=seed, start=q0))
                print(f"    {cls} {i}: " + _line(r), file=sys.stderr, flush=True)
                yield r


def config_set(n, seed):
    robot = load_robot("panda", locked_joints=FINGERS)
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    checker = C.SelfChecker(robot)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(robot.lower, robot.upper)
        yield run(
            "config goals (fingers open)",
            robot,
            checker,
            lambda: LfdPsoPlanner(robot, mpg, space="joint"),
            lambda pl, q=q: pl.plan(ConfigurationGoal(q)),
        )


# ----------------------------------------------------------------------------- report
def _line(r) -> str:
    def one(x):
        if x["hits"] is None:
            return "refused (self)" if x["refused_self"] else "refused"
        return f"{'ok' if x['success'] else 'FAIL'} hits {x['hits']}"

    return f"before {one(r['before'])}, after {one(r['after'])}, self {1e3 * r['after']['self_cpu']:.1f} ms"


def table_rows(rows):
    out = []
    for label in dict.fromkeys(r["set"] for r in rows):
        g = [r for r in rows if r["set"] == label]
        b, a = [r["before"] for r in g], [r["after"] for r in g]
        med = lambda xs, k: float(np.median([x[k] for x in xs])) if xs else float("nan")  # noqa: E731
        out.append(
            [
                label,
                len(g),
                sum(x["success"] for x in b),
                sum(bool(x["success"] and x["hits"]) for x in b),
                sum(x["success"] for x in a),
                sum(bool(x["success"] and x["hits"]) for x in a),
                sum(x["refused_self"] for x in a),
                sum(x["says_self"] for x in a),
                C.fmt(med(b, "cpu")),
                C.fmt(med(a, "cpu")),
                C.fmt(1e3 * med(a, "self_cpu")),
            ]
        )
    return out


def main(argv=None) -> int:
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--sets", nargs="+", default=list(SETS), choices=SETS)
    p.add_argument("--scenes", type=int, default=None, help="bench_planners scenes per robot (default 20, quick 4)")
    p.add_argument("--mbm-problems", type=int, default=None, help="valid problems per MBM class (default 5, quick 1)")
    args = p.parse_args(argv)
    q = args.quick
    n_scenes = args.scenes or (4 if q else 20)
    n_mbm = args.mbm_problems or (1 if q else 5)
    t0 = time.perf_counter()
    rows = []
    gens = dict(
        planners=lambda: planners_set(("panda", "paper-arm"), n_scenes, args.seed),
        requests=lambda: requests_set(10 if q else 50, 5 if q else 20, args.seed),
        mbm=lambda: mbm_set(n_mbm, args.seed),
        config=lambda: config_set(10 if q else 60, args.seed),
    )
    for s in args.sets:
        for r in gens[s]():
            rows.append(r)
            print(f"  {r['set']}: {_line(r)}", file=sys.stderr, flush=True)
    headers = [
        "set",
        "plans",
        "before: success",
        "before: success, self-colliding",
        "after: success",
        "after: success, self-colliding",
        "after: refused (self-collision)",
        "after: failed, says self-collision",
        "plan CPU before (s)",
        "plan CPU after (s)",
        "self-collision CPU per plan (ms)",
    ]
    parts = [
        C.header("Self-collision: plans reported successful that self-collide, before and after", q),
        f"bench_planners: {n_scenes} scenes per robot; bench_requests: {10 if q else 50} pose goals, "
        f"{5 if q else 20} starts; MotionBenchMaker: the first {n_mbm} valid problems of each class; "
        f"{10 if q else 60} random configuration goals. Independent check: pin.computeCollisions on the "
        "SRDF-filtered pairs, waypoints and 20 sub-steps per segment. Medians of CPU time (process_time).\n",
        C.table(headers, table_rows(rows)),
    ]
    after_bad = sum(bool(r["after"]["success"] and r["after"]["hits"]) for r in rows)
    before_bad = sum(bool(r["before"]["success"] and r["before"]["hits"]) for r in rows)
    cost = [r["after"]["self_cpu"] / max(r["after"]["cpu"], 1e-9) for r in rows if r["after"]["hits"] is not None]
    parts.append(
        f"\nAll sets: {before_bad} plans reported successful self-collided before, {after_bad} after. "
        f"Self-collision share of a plan's CPU time: median {100 * np.median(cost):.1f} %.\n"
    )
    targets = [C.Target("plans reported successful that self-collide (after)", after_bad, 0, "<=", "", "d")]
    return C.finish(parts, targets, t0, args.out, "bench_selfcollision")


if __name__ == "__main__":
    sys.exit(main())
