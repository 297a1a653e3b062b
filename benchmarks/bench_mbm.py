"""MotionBenchMaker shelves and boxes: LfD-PSO (hybrid + global search) vs OMPL RRT-Connect, leave-one-out.

Data: ``benchmarks/data/mbm/panda_problems.tar.bz2`` (MotionBenchMaker, Chamzas et al., RA-L 2022,
as redistributed by VAMP; see the README beside it), classes ``table_pick``, ``box`` and
``bookshelf_small``. The Panda with its collision meshes (example-robot-data's ``panda.urdf``, as
convex hulls, the SRDF's disabled pairs) and the fingers locked open at 0.04 m, as the problems
were made; R_safe = 1 mm.

Protocol, per class, leave-one-out over the valid problems:

* a problem is valid when its start and goal configurations are inside the joint limits and clear of
  its own scene by R_safe;
* the demonstrations of a held-out problem are minimum-jerk joint motions (T = 2 s, 50 samples)
  from the start to the goal configuration of every other valid problem of its class; the queries
  are their goals' end-effector positions, and an MPG is fitted on them (``--with-own-demo`` adds the
  held-out problem's own demonstration: the LfD then ends on its goal, which isolates the adaptation
  while the planner takes position goals only);
* the goal is the held-out goal configuration's end-effector pose (``panda_hand_tcp``): a
  ``pinocchio.SE3`` when the planner takes poses, else its position; the scene is the held-out
  problem's MoveIt scene; ours plans in joint space at its defaults but ``time_limit`` 30 s (the
  hybrid alone takes 5-15 s on these scenes), seed 0;
* OMPL RRT-Connect + ``simplify`` as its users run it (``harness.OmplBaseline``: validity =
  ``pin.computeCollisions`` with R_safe as the security margin, one C++ call per state, MoveIt's
  motion resolution) on the same problem, from the start to the goal configuration, 10 s limit, then
  a minimum-jerk time law on the same samples as ours;
* one checker for both, independent of the planner's (``harness.ExactChecker``: its own geometry
  model and Coal distances at the waypoints and every 1 mm of link travel between them; OMPL's path is
  checked as the line segments it plans), and the goal within 5 mm (position; 0.01 rad too for pose
  goals) of the held-out goal pose.

Per class: success, median and 95th-percentile planning time (wall), median CPU time of the planning
process (on a shared machine, wall / CPU shows the load), joint path length ``sum |dq|``,
integrated squared jerk, deviation from the LfD (mean end-effector distance to the LfD's at the same
sample), and which stage (and seed) produced our plans.

Usage::

    python benchmarks/bench_mbm.py [--quick] [--out results/bench] [--classes box] [--problems 10] [--ids 44 54]
        [--with-own-demo]

``--quick`` runs the first 3 valid problems of each class. Writes ``bench_mbm.md``.
"""

from __future__ import annotations

import sys
import tarfile
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
import pinocchio as pin
from bench_planners import jerk_cost, resample_min_jerk

import lfdpso_pin
from lfdpso_pin import MPG, Demonstrations, LfdPsoPlanner, Robot, load_robot, load_scene, min_jerk
from lfdpso_pin.collision import CollisionScene
from lfdpso_pin.moveit import load_request

DATA = Path(__file__).resolve().parent / "data" / "mbm" / "panda_problems.tar.bz2"
CLASSES = ("table_pick", "box", "bookshelf_small")
R_SAFE = 0.001  # m
FINGERS = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
POS_TOL, ROT_TOL = 0.005, 0.01  # m, rad
T_DEMO, N_DEMO = 2.0, 50
OMPL_LIMIT = 10.0  # s
#: Ours: the planner's time_limit (its global search starts no stage after it). The hybrid's own swarm,
#: polish and exact checks take 5-15 s on these scenes (Panda meshes: ~20 ms per trajectory), so
#: 10 s would leave the search no time at all.
OURS_LIMIT = 30.0  # s
OURS, OMPL = "ours (hybrid + global search)", "OMPL RRT-Connect + simplify"


# ----------------------------------------------------------------------------- data
def extract(dest: Path) -> Path:
    with tarfile.open(DATA) as tar:
        tar.extractall(dest, filter="data")
    return dest / "problems"


def panda_meshes() -> Robot:
    """The Panda with example-robot-data's collision meshes (convex hulls), fingers locked open."""
    return load_robot("panda", collision="mesh", locked_joints=FINGERS)


def load_problem(folder: Path, i: int, robot):
    """``(obstacles, q_start, q_goal)`` of problem ``i`` of a class folder."""
    req = load_request(folder / f"request{i:04d}.yaml", robot)
    return load_scene(folder / f"scene{i:04d}.yaml"), req.start, req.goal


# ----------------------------------------------------------------------------- one problem
def _pose_goals() -> bool:
    return hasattr(lfdpso_pin, "ConfigurationGoal")


def goal_of(robot: Robot, q_goal):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_goal))
    M = data.oMf[robot.ee_frame_id].copy()
    return M if _pose_goals() else M.translation.copy()


def goal_error(robot: Robot, q, goal) -> tuple[float, float]:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q))
    M = data.oMf[robot.ee_frame_id]
    if isinstance(goal, pin.SE3):
        return float(np.linalg.norm(M.translation - goal.translation)), float(
            np.linalg.norm(pin.log3(goal.rotation.T @ M.rotation))
        )
    return float(np.linalg.norm(M.translation - goal)), 0.0


def verdict(robot, checker, q, goal, q_lfd, t_plan, path=None) -> dict:
    """Metrics of the trajectory ``q``; ``path`` (default ``q``) is what the checker checks."""
    chk = checker.check(q if path is None else path)
    pe, re = goal_error(robot, q[-1], goal)
    ee, ee_lfd = robot.fk_batch(q), robot.fk_batch(q_lfd)
    return dict(
        success=bool(chk["clear"]) and pe <= POS_TOL and re <= ROT_TOL,
        free=bool(chk["clear"]),
        pos_err=pe,
        rot_err=re,
        time=t_plan,
        length=float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()),
        jerk=jerk_cost(q, T_DEMO / (len(q) - 1)),
        deviation=float(np.linalg.norm(ee - ee_lfd, axis=1).mean()),
    )


def fit_model(robot, q_start, goals) -> MPG:
    t = np.linspace(0.0, T_DEMO, N_DEMO)
    Q, QD, QDD = zip(*(min_jerk(q_start, g, t) for g in goals))
    if _pose_goals():
        queries = np.array([goal_of(robot, g).translation for g in goals])  # the requests branch's embedding
    else:
        queries = np.array([goal_of(robot, g) for g in goals])
    demos = Demonstrations(queries, t, np.array(Q), np.array(QD), np.array(QDD))
    return MPG().fit(demos.queries, demos)


def run_problem(robot, obstacles, q_start, q_goal, others, seed) -> list[dict]:
    checker = C.ExactChecker(robot, obstacles)
    goal = goal_of(robot, q_goal)
    mpg = fit_model(robot, q_start, others)
    planner = LfdPsoPlanner(robot, mpg, obstacles, space="joint", r_safe=R_SAFE, time_limit=OURS_LIMIT)
    rows = []
    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            plan = planner.plan(goal, seed=seed, start=q_start) if _pose_goals() else planner.plan(goal, seed=seed)
            err = None
        except lfdpso_pin.LfdPsoError as exc:
            plan, err = None, str(exc)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    if plan is None:
        rows.append(dict(method=OURS, success=False, free=False, time=dt, cpu=cpu, error=err))
        q_lfd = None
    else:
        q_lfd = robot.angles(plan.q_lfd)
        r = verdict(robot, checker, robot.angles(plan.q), goal, q_lfd, dt)
        srch = plan.report.search
        stages = () if srch is None else srch.stages
        tried = ", ".join(
            f"{s.stage} {s.time_s:.1f} s ({sum(c['clear'] for c in s.candidates)}/{len(s.candidates)})"
            + (f" {s.rrt_connect_checks} RRT checks" if s.rrt_connect_checks is not None else "")
            for s in stages
        )
        won = [c for s in stages for c in s.candidates if c["clear"]]
        r.update(
            method=OURS,
            cpu=cpu,
            polish_fraction=won[-1].get("polish_fraction") if won else None,
            stage=plan.report.result_stage,
            seed_name=plan.report.result_seed,
            search=(tried or "not run") + (", time limit reached" if srch is not None and srch.timed_out else ""),
            lfd_depth=None if srch is None else srch.lfd_depth_m,
        )
        rows.append(r)
    t = np.linspace(0.0, T_DEMO, N_DEMO)
    baseline = C.OmplBaseline(robot, obstacles, R_SAFE)  # its collision model exists before a user plans
    c0 = time.process_time()
    V, dt, _ = baseline.plan(q_start, q_goal, timeout=OMPL_LIMIT)
    cpu = time.process_time() - c0
    if V is None:
        rows.append(dict(method=OMPL, success=False, free=False, time=dt, cpu=cpu))
    else:
        ref = q_lfd if q_lfd is not None else min_jerk(q_start, q_goal, t)[0]
        r = verdict(robot, checker, resample_min_jerk(V, t), goal, ref, dt, path=V)
        rows.append(dict(method=OMPL, cpu=cpu, **r))
    return rows


# ----------------------------------------------------------------------------- one class
def valid_problems(root: Path, robot, name: str) -> tuple[list[tuple], int]:
    """A class's problems ``(i, obstacles, q_start, q_goal)`` whose start and goal are clear by R_safe, and how
    many problems the class has (the others: a request outside example-robot-data's limits, or in contact)."""
    folder = root / f"{name}_panda"
    ids = sorted(int(p.stem[5:]) for p in folder.glob("scene*.yaml"))
    problems = []
    for i in ids:
        try:
            obstacles, q0, q1 = load_problem(folder, i, robot)
        except lfdpso_pin.LfdPsoError:  # a request outside example-robot-data's joint limits
            continue
        d = CollisionScene(robot, obstacles, r_safe=R_SAFE).distances(np.stack([q0, q1])).min(axis=1)
        if d.min() >= R_SAFE:
            problems.append((i, obstacles, q0, q1))
    return problems, len(ids)


def run_class(
    root: Path, robot, name: str, n_max: int | None, seed: int, own: bool, only=None
) -> tuple[list[dict], dict]:
    problems, total = valid_problems(root, robot, name)
    rows = []
    held = [p for p in problems if only is None or p[0] in only]
    held = held if n_max is None else held[:n_max]
    for i, obstacles, q0, q1 in held:
        others = [p[3] for p in problems if own or p[0] != i]
        for r in run_problem(robot, obstacles, q0, q1, others, seed):
            r.update(cls=name, problem=i)
            rows.append(r)
            print(
                f"  {name} {i:4d} {r['method'][:4]} {'ok ' if r['success'] else 'FAIL'} {r['time']:6.2f} s"
                f" {r.get('stage', '')} {r.get('seed_name', '')} {r.get('polish_fraction', '')} {r.get('error', '')}"
                + (f" | depth {r['lfd_depth']:.3f} m, {r['search']}" if r.get("lfd_depth") is not None else ""),
                file=sys.stderr,
                flush=True,
            )
    return rows, dict(valid=len(problems), total=total)


def _stat(rows, key, q=50.0):
    v = [r[key] for r in rows if r.get("success") and key in r]
    return float(np.percentile(v, q)) if v else float("nan")


def summarize(rows, counts) -> tuple[str, list]:
    head = ["class", "method", "success", "median time [s]", "p95 time [s]", "median CPU [s]"]
    head += ["length [rad]", "jerk", "deviation [m]"]
    body = []
    for cls in counts:
        for m in (OURS, OMPL):
            rs = [r for r in rows if r["cls"] == cls and r["method"] == m]
            if not rs:
                continue
            times = [r["time"] for r in rs]
            body.append(
                [
                    cls,
                    m,
                    f"{sum(r['success'] for r in rs)}/{len(rs)}",
                    C.fmt(float(np.median(times))),
                    C.fmt(float(np.percentile(times, 95))),
                    C.fmt(float(np.median([r["cpu"] for r in rs]))) if all("cpu" in r for r in rs) else "",
                    C.fmt(_stat(rs, "length")),
                    C.fmt(_stat(rs, "jerk")),
                    C.fmt(_stat(rs, "deviation")),
                ]
            )
    return C.table(head, body), body


def main(argv=None) -> int:
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--classes", nargs="+", default=list(CLASSES), choices=CLASSES)
    p.add_argument("--problems", type=int, default=None, help="held-out problems per class (default: all valid)")
    p.add_argument(
        "--ids", type=int, nargs="+", default=None, help="hold out only these problems (leave-one-out on all)"
    )
    p.add_argument(
        "--with-own-demo",
        action="store_true",
        help="also demonstrate the held-out problem's own motion (the LfD ends on its goal: isolates the adaptation)",
    )
    args = p.parse_args(argv)
    n_max = 3 if args.quick and args.problems is None else args.problems
    t0 = time.perf_counter()
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(args.seed + 1)
    robot = panda_meshes()
    rows, counts = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        root = extract(Path(tmp))
        for cls in args.classes:
            r, counts[cls] = run_class(root, robot, cls, n_max, args.seed, args.with_own_demo, args.ids)
            rows += r
    tab, _ = summarize(rows, counts)
    ours = [r for r in rows if r["method"] == OURS]
    ompl = [r for r in rows if r["method"] == OMPL]
    stages = Counter(f"{r.get('stage')} ({r.get('seed_name')})" for r in ours if r.get("success"))
    fails = [
        f"{r['cls']} {r['problem']}: "
        + (
            r.get("error")
            or f"arm {'clear' if r['free'] else 'IN CONTACT'}, goal {r['pos_err'] * 1e3:.1f} mm "
            f"{r['rot_err']:.3g} rad, {r['time']:.1f} s, search (stage, time, clear candidates): {r['search']}"
        )
        for r in ours
        if not r["success"]
    ]
    goal_kind = "pose (pinocchio.SE3)" if _pose_goals() else "position (the planner takes no poses yet)"
    parts = [
        C.header("MotionBenchMaker (Panda meshes, fingers open, R_safe 1 mm): ours vs OMPL RRT-Connect", args.quick),
        "Valid problems (start and goal clear by R_safe): "
        + ", ".join(f"{k} {v['valid']}/{v['total']}" for k, v in counts.items())
        + f". Goal: the held-out goal's {goal_kind}. Time limits: ours {OURS_LIMIT:g} s (`time_limit`), "
        + f"OMPL {OMPL_LIMIT:g} s."
        + (" The held-out problem's own demonstration is among the demonstrations." if args.with_own_demo else "")
        + "\n",
        tab,
        "\nOur successful plans by result stage (seed): "
        + (", ".join(f"{k} {v}" for k, v in stages.most_common()) or "none")
        + ".\n",
        "Our failures: " + ("; ".join(fails) if fails else "none") + ".\n",
    ]
    med = lambda rs: float(np.median([r["time"] for r in rs])) if rs else float("nan")  # noqa: E731
    targets = [
        C.Target("ours: success", 100.0 * np.mean([r["success"] for r in ours]), 99.0, ">=", "%", ".1f"),
        C.Target("ours / OMPL median plan time", med(ours) / med(ompl), 1.0, "<=", "x", ".2f"),
    ]
    for key in ("length", "jerk", "deviation"):
        ratio = _stat(ours, key) / _stat(ompl, key)
        targets.append(C.Target(f"ours / OMPL median {key}", ratio, 1.0, "<=", "x", ".3g"))
    return C.finish(parts, targets, t0, args.out, "bench_mbm")


if __name__ == "__main__":
    sys.exit(main())
