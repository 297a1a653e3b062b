"""IK completeness and speed: random reachable poses (10 % at a joint limit) and MotionBenchMaker's goals.

Part 1, per robot (Panda and UR5 on poses of ``panda_hand_tcp`` / ``tool0``, the paper arm on positions of
its end effector): 1000 configurations uniform within the joint limits, 10 % of them with one joint
(chosen at random) within 1 mrad of one of its limits. Their FK poses are the targets, so every one is
reachable. For the robot's own solver (``Robot.ik_solutions``: the closed form of its family) and for the
numerical solver (``LevenbergMarquardtIK``, bounded Levenberg–Marquardt with restarts) on the same targets:

* refused (no solution returned): must be 0 for both;
* solved within tolerance, by an independent check (Pinocchio FK on a fresh Data: position within
  1e-6 m, orientation within 1e-5 rad, every joint within its limits);
* the original configuration among the solutions (up to whole turns), for the closed forms of the UR5 and
  the paper arm (they list every branch; the Panda's q7 sweep returns samples of its 1-D families, and the
  numerical solver stops at its first solution, as TRAC-IK does by default);
* median and 95th-percentile CPU time per call (``time.process_time``), all targets and the near-limit ones;
* median number of solutions.

Part 2: MotionBenchMaker's shared problems (``bench_mbm.py``'s data and validity rule, the Panda with its
mesh collision model and the fingers at 0.04 m): the goal pose of every valid problem (the FK of its goal
configuration) as the target, from its start: refused (target 0), CPU time; then the planner's own goal
choice (``LfdPsoPlanner.problem``, with bench_mbm's leave-one-out model: clear of the scene by R_safe =
1 mm, the branch nearest the start, then nearest the generalized goal, then the null-space descent out of
contact), without the optimization: how many problems end with no clear goal configuration (last round:
every IK solution found touched the shelf on bookshelf_small 53, 54 and 89, though the problem's own goal
configuration is clear), the goal IK's CPU time and number of solutions.

Usage::

    python benchmarks/bench_ik.py [--quick] [--out results/bench] [--n 1000] [--no-mbm]
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
import pinocchio as pin

from lfdpso_pin import InfeasibleError, LevenbergMarquardtIK, load_robot

ROBOTS = ("panda", "ur5", "paper-arm")
NEAR_LIMIT = 0.1  # share of configurations with a joint within 1 mrad of a limit
TOL = 1e-6  # the IK tolerance (m, weighted task error)
CHECK_P, CHECK_R = 1e-6, 1e-5  # the independent check (m, rad)


def configurations(robot, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """``n`` configurations uniform within the limits, the first NEAR_LIMIT share with a joint within 1 mrad of a
    limit; and the near-limit mask."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    Q = rng.uniform(lo, hi, (n, robot.nv))
    near = np.zeros(n, dtype=bool)
    near[: int(round(NEAR_LIMIT * n))] = True
    for k in np.flatnonzero(near):
        j = rng.integers(robot.nv)
        gap = rng.uniform(0.0, 1e-3)
        Q[k, j] = lo[j] + gap if rng.random() < 0.5 else hi[j] - gap
    return Q, near


def independent_check(robot, data, q, target) -> bool:
    """FK on a fresh Data: the solution reaches the target and respects the limits."""
    if np.any(q < robot.lower) or np.any(q > robot.upper):
        return False
    pin.forwardKinematics(robot.model, data, robot.configuration(q))
    M = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)
    if isinstance(target, pin.SE3):
        return bool(
            np.linalg.norm(M.translation - target.translation) <= CHECK_P
            and np.linalg.norm(pin.log3(M.rotation.T @ target.rotation)) <= CHECK_R
        )
    return bool(np.linalg.norm(M.translation - target) <= CHECK_P)


def same_up_to_turns(a, b) -> bool:
    d = np.asarray(a) - np.asarray(b)
    return bool(np.max(np.abs(d - 2 * np.pi * np.round(d / (2 * np.pi)))) < 1e-6)


def run_robot(name: str, n: int, seed: int) -> tuple[list[list], dict]:
    robot = load_robot(name)
    rng = np.random.default_rng(seed)
    Q, near = configurations(robot, n, rng)
    data = robot.model.createData()
    targets = []
    for q in Q:
        pin.forwardKinematics(robot.model, data, robot.configuration(q))
        M = pin.SE3(pin.updateFramePlacement(robot.model, data, robot.ee_frame_id))
        targets.append(M if name != "paper-arm" else M.translation.copy())
    closed, _ = robot.ik_solvers()
    rows, stats = [], {}
    for label, solver in (
        (closed.label if closed else "none", None),
        ("bounded LM (LevenbergMarquardtIK)", LevenbergMarquardtIK.for_robot(robot)),
    ):
        if label == "none":
            continue
        times, refused, ok, recovered, counts = np.zeros(n), 0, 0, 0, []
        for k, (q, target) in enumerate(zip(Q, targets, strict=True)):
            c0 = time.process_time()
            sols = robot.ik_solutions(target, tol=TOL, solver=solver)
            times[k] = time.process_time() - c0
            counts.append(len(sols))
            if not len(sols):
                refused += 1
                continue
            ok += all(independent_check(robot, data, s.angles, target) for s in sols)
            recovered += any(same_up_to_turns(s.angles, q) for s in sols)
        key = "analytic" if solver is None else "numeric"
        stats[key] = dict(refused=refused, ok=ok, median=np.median(times), p95=np.percentile(times, 95))
        rows.append(
            [
                name,
                label,
                n,
                refused,
                ok,
                recovered if name != "panda" and solver is None else "-",
                C.fmt(1e3 * np.median(times)),
                C.fmt(1e3 * np.percentile(times, 95)),
                C.fmt(1e3 * np.median(times[near])),
                C.fmt(1e3 * np.percentile(times[near], 95)),
                C.fmt(np.median(counts)),
            ]
        )
    return rows, stats


# ----------------------------------------------------------------------------- MotionBenchMaker
def run_mbm(quick: bool) -> tuple[list[list], dict]:
    from bench_mbm import CLASSES, R_SAFE, extract, fit_model, goal_of, panda_meshes, valid_problems

    from lfdpso_pin import LfdPsoPlanner

    robot = panda_meshes()
    rows, totals = [], dict(problems=0, refused=0)
    with tempfile.TemporaryDirectory() as tmp:
        root = extract(Path(tmp))
        for cls in CLASSES:
            problems, _ = valid_problems(root, robot, cls)  # valid, as bench_mbm counts them
            times, refused, no_clear, missed, ik_ms, by_solutions = [], 0, 0, [], [], []
            for i, obstacles, start, q_goal in problems[:5] if quick else problems:
                M = goal_of(robot, q_goal)
                c0 = time.process_time()
                sols = robot.ik_solutions(M, start, tol=5e-6, orientation_weight=0.5)
                times.append(time.process_time() - c0)
                if not len(sols):
                    refused += 1
                    continue
                # The planner's own goal choice, leave-one-out as bench_mbm fits it (no optimization).
                mpg = fit_model(robot, start, [p[3] for p in problems if p[0] != i])
                planner = LfdPsoPlanner(robot, mpg, obstacles, space="joint", r_safe=R_SAFE)
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        prob = planner.problem(M, start=start)
                    ik_ms.append(1e3 * prob.goal_ik["ik_cpu_time_s"])
                    by_solutions.append(prob.goal_ik["solutions"])
                except InfeasibleError:
                    no_clear += 1
                    missed.append(i)
            totals["problems"] += len(times)
            totals["refused"] += refused
            rows.append(
                [
                    cls,
                    len(times),
                    refused,
                    C.fmt(1e3 * np.median(times)) if times else "-",
                    C.fmt(1e3 * np.percentile(times, 95)) if times else "-",
                    C.fmt(np.median(ik_ms)) if ik_ms else "-",
                    C.fmt(np.median(by_solutions)) if by_solutions else "-",
                    no_clear,
                    ", ".join(map(str, missed)) or "-",
                ]
            )
    return rows, totals


def main() -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1000, help="random configurations per robot")
    p.add_argument("--no-mbm", action="store_true", help="skip MotionBenchMaker")
    args = p.parse_args()
    n = 100 if args.quick else args.n
    t0 = time.perf_counter()
    parts = [C.header("IK: completeness and speed (bench_ik)", args.quick)]
    rows, targets = [], []
    for name in ROBOTS:
        r, stats = run_robot(name, n, args.seed)
        rows += r
        for key, s in stats.items():
            bound = 2.0 if key == "analytic" else 20.0
            targets.append(C.Target(f"{name} {key}: refused", s["refused"], 0, spec="d"))
            targets.append(C.Target(f"{name} {key}: solved within tolerance", s["ok"], n, op=">=", spec="d"))
            targets.append(C.Target(f"{name} {key}: median CPU time", 1e3 * s["median"], bound, unit="ms"))
    parts += [
        f"\n## Random reachable targets ({n} per robot, {NEAR_LIMIT:.0%} within 1 mrad of a limit)\n",
        C.table(
            [
                "robot",
                "solver",
                "targets",
                "refused",
                "all solutions checked",
                "original among solutions",
                "median ms CPU",
                "p95 ms",
                "near-limit median ms",
                "near-limit p95 ms",
                "median solutions",
            ],
            rows,
        ),
    ]
    if not args.no_mbm:
        mrows, totals = run_mbm(args.quick)
        targets.append(C.Target("MotionBenchMaker goal poses refused", totals["refused"], 0, spec="d"))
        parts += [
            "\n## MotionBenchMaker goal poses (Panda meshes, fingers 0.04 m, R_safe 1 mm)\n",
            C.table(
                [
                    "class",
                    "valid problems",
                    "refused",
                    "median ms CPU",
                    "p95 ms",
                    "planner's goal IK, median ms CPU",
                    "median solutions",
                    "no clear goal configuration",
                    "which",
                ],
                mrows,
            ),
        ]
    return C.finish(parts, targets, t0, args.out, "bench_ik")


if __name__ == "__main__":
    raise SystemExit(main())
