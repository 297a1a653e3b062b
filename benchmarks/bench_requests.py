"""Planning requests (issue #19): pose goals reached or failed loudly, any start, pose goals from recordings.

Three parts, public API only, every result checked by Pinocchio's FK on a fresh ``pinocchio.Data``
(``pin.forwardKinematics`` + ``pin.updateFramePlacements``) and, for clearance, by the harness's
``CollisionScene.check_path`` verdict (the same checker every benchmark uses):

1. **Pose goals.** The Panda and its preset demonstrations (125 position goals in a 30 x 50 x 40 cm
   box, position queries); pose goals with positions uniform in the box grown by 30 % per side (some
   inside the demonstrations' convex hull, some outside) and orientations the home hand turned by a
   uniform random rotation of up to 0.6 rad; one or two spheres on the request's own LfD path. Every
   plan must either succeed (goal within 1 mm and 0.01 rad, arm clear) or say ``success=False`` with
   its gap; a request refused before planning (``UnreachableError``/``InfeasibleError``, one line)
   is counted apart. A *silent miss* is a plan that says success and is not (FK or clearance).
   Timed: the goal refinement (``report.goal.ik``), the IK that replaces the raw generalized
   goal configuration, in CPU time of the process (the target) and wall time: on a machine whose
   2 cores run a dozen processes the wall time measures the queue, not the refinement.
2. **Starts.** 20 random starts whose end effector lies within 10 cm of the home's, to one position
   goal, no obstacles (the plan is the LfD): the trajectory must start exactly at the start; its RMS
   deviation from the trajectory from ``q_ref`` to the same goal is reported (rad, and mm of
   end-effector path), next to the RMS of the start offset itself.
3. **Recordings with pose goals.** ``bench_demos``' 40 Panda recordings (CSV, 50-200 Hz, 0.5 mrad
   noise); each held out, its goal pose (the end-effector pose of its last sample) predicted from
   the other 39 (``MPG(query_kind="pose")`` and the position model), then refined as the planner
   refines it (``lfdpso_pin.lfd.goal_configuration``); median position and orientation error before
   and after.

Targets: 0 silent misses; every plan succeeds or says what failed; median refinement time <= 5 ms;
every start exact; after refinement median leave-one-out errors <= 1 mm and <= 0.01 rad.

Usage::

    python benchmarks/bench_requests.py [--quick] [--out results/bench] [--seed 0]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: a second BLAS thread only contends

import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import harness  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from bench_demos import law, reachable_goals, record  # noqa: E402
from harness import Target, arm_verdict, fmt, table  # noqa: E402
from scipy.spatial import Delaunay  # noqa: E402

from lfdpso_pin import (  # noqa: E402
    MPG,
    ExtrapolationWarning,
    InfeasibleError,
    LfdPsoPlanner,
    UnreachableError,
    load_robot,
)
from lfdpso_pin.collision import CollisionScene  # noqa: E402
from lfdpso_pin.demonstrations import load_demonstrations  # noqa: E402
from lfdpso_pin.goals import as_goal  # noqa: E402
from lfdpso_pin.lfd import goal_configuration  # noqa: E402
from lfdpso_pin.scene import random_scene  # noqa: E402

POSITION_TOL, ORIENTATION_TOL = 1e-3, 0.01


def fresh_fk(robot, q) -> pin.SE3:
    """The end-effector placement on a fresh Data: independent of the library's own FK calls."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(robot.angles(np.asarray(q))))
    pin.updateFramePlacements(robot.model, data)
    return data.oMf[robot.ee_frame_id]


def pose_gap(robot, q, pose: pin.SE3) -> tuple[float, float]:
    M = fresh_fk(robot, q)
    return float(np.linalg.norm(M.translation - pose.translation)), float(
        np.linalg.norm(pin.log3(M.rotation.T @ pose.rotation))
    )


def random_rotation(rng, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return pin.exp3(axis / np.linalg.norm(axis) * rng.uniform(0, max_angle))


class _Path:
    """A stand-in generalizer for ``scene.random_scene``: the request's own LfD trajectory."""

    def __init__(self, t, q):
        self.t, self.q = t, q

    def predict(self, query):
        return self.t, self.q


# ----------------------------------------------------------------------------- 1. pose goals
def pose_goals(n: int, seed: int):
    robot, demos, mpg = harness.learned("panda")
    rng = np.random.default_rng(seed)
    lo, hi = demos.queries.min(axis=0), demos.queries.max(axis=0)
    grow = 0.3 * (hi - lo)
    hull = Delaunay(demos.queries)
    home = fresh_fk(robot, robot.q_ref)
    free = LfdPsoPlanner(robot, mpg, space="joint")
    rows, outcomes = [], []
    for i in range(n):
        goal = pin.SE3(random_rotation(rng, 0.6) @ home.rotation, rng.uniform(lo - grow, hi + grow))
        inside = bool(hull.find_simplex(goal.translation) >= 0)
        rec = dict(i=i, inside=inside)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            try:
                prob = free.problem(goal)
                spheres = random_scene(
                    robot, _Path(prob.t, prob.q_lfd), None, int(rng.integers(1, 3)), rng, (0.03, 0.06), 0.01
                )
                planner = LfdPsoPlanner(robot, mpg, spheres, space="joint", r_safe=0.01)
                plan = planner.plan(goal, seed=seed + i)
            except (UnreachableError, InfeasibleError) as exc:
                rec.update(outcome=f"refused ({type(exc).__name__})")
                outcomes.append(rec)
                continue
        dp, dr = pose_gap(robot, plan.q[-1], goal)
        clear = arm_verdict(CollisionScene(robot, plan.obstacles, r_safe=0.01), plan.q)["free"]
        truly = dp <= POSITION_TOL and dr <= ORIENTATION_TOL and clear
        told = (not plan.success) and bool(plan.failures) and "FAILED" in repr(plan)
        rec.update(
            outcome="success" if plan.success else "failed (said so)" if told else "failed (NOT said)",
            silent=plan.success and not truly,
            dp=dp,
            dr=dr,
            ik_ms=1000 * plan.report.goal.ik["time_s"],
            ik_cpu_ms=1000 * plan.report.goal.ik["cpu_time_s"],
            gen_dp=plan.report.goal.ik["generalized_goal_position_error_m"],
            gen_dr=plan.report.goal.ik["generalized_goal_orientation_error_rad"],
            attempts=plan.report.goal.ik["attempts"],
            wall=plan.report.timing.wall_time_s,
            failures="; ".join(plan.failures),
        )
        outcomes.append(rec)
    for group, sel in (("inside the hull", True), ("outside the hull", False), ("all", None)):
        g = [r for r in outcomes if sel is None or r["inside"] == sel]
        planned = [r for r in g if "dp" in r]
        rows.append(
            [
                group,
                len(g),
                sum(r["outcome"] == "success" for r in g),
                sum(r["outcome"] == "failed (said so)" for r in g),
                sum(r["outcome"].startswith("refused") for r in g),
                sum(r.get("silent", False) or r["outcome"] == "failed (NOT said)" for r in g),
                fmt(np.median([r["gen_dp"] for r in planned]) * 1e3) if planned else "-",
                fmt(np.median([r["gen_dr"] for r in planned])) if planned else "-",
                fmt(max(r["dp"] for r in planned) * 1e3) if planned else "-",
                fmt(max(r["dr"] for r in planned)) if planned else "-",
                fmt(np.median([r["ik_cpu_ms"] for r in planned])) if planned else "-",
                fmt(np.median([r["ik_ms"] for r in planned])) if planned else "-",
            ]
        )
    return outcomes, rows


# ----------------------------------------------------------------------------- 2. starts
def starts(n: int, seed: int):
    robot, _, mpg = harness.learned("panda")
    rng = np.random.default_rng(seed + 1)
    goal = np.array([0.5, -0.1, 0.45])
    planner = LfdPsoPlanner(robot, mpg, space="joint")  # no obstacles: the plan is the LfD trajectory
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)
        base = planner.plan(goal)
    home = robot.fk(robot.q_ref)
    out = []
    while len(out) < n:
        q0 = robot.q_ref + rng.normal(0, 0.08, robot.nv)
        if np.any(q0 < robot.lower) or np.any(q0 > robot.upper) or np.linalg.norm(robot.fk(q0) - home) > 0.10:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            plan = planner.plan(goal, start=q0)
        ee_dev = np.linalg.norm(robot.fk_batch(plan.q) - robot.fk_batch(base.q), axis=1)
        out.append(
            dict(
                exact=bool(np.array_equal(plan.q[0], robot.configuration(q0))),
                success=plan.success,
                offset_ee=float(np.linalg.norm(robot.fk(q0) - home)),
                offset_rms=float(np.sqrt(np.mean((q0 - robot.q_ref) ** 2))),
                rms=float(np.sqrt(np.mean((plan.q - base.q) ** 2))),
                ee_rms=float(np.sqrt(np.mean(ee_dev**2))),
                end_dp=pose_gap(robot, plan.q[-1], pin.SE3(np.eye(3), goal))[0],
            )
        )
    return out


# ----------------------------------------------------------------------------- 3. recordings
def recordings(m: int, seed: int):
    robot = load_robot("panda")
    rng = np.random.default_rng(seed)  # bench_demos' draws: the same 40 recordings for the same seed
    goals, configs = reachable_goals(robot, m, rng)
    durations = law(robot, goals) * (1 + 0.03 * rng.standard_normal(m))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        demos = load_demonstrations(record(robot, configs, durations, rng, Path(tmp)), robot)
        for kind in ("position", "pose"):
            model = MPG(query_kind=kind).fit(None if kind == "pose" else demos.queries, demos)
            loo = model.leave_one_out()
            before, after, times = [], [], []
            for k in range(m):
                pose = pin.XYZQUATToSE3(demos.goal_poses[k])
                before.append(pose_gap(robot, loo["y_end"][k], pose))
                t0 = time.perf_counter()
                q, _ = goal_configuration(
                    robot,
                    as_goal(pose, robot),
                    loo["y_end"][k],
                    position_tol=POSITION_TOL,
                    orientation_tol=ORIENTATION_TOL,
                )
                times.append(time.perf_counter() - t0)
                after.append(pose_gap(robot, q, pose))
            b, a = np.array(before), np.array(after)
            rows.append(
                dict(
                    kind=kind,
                    before_dp=np.median(b[:, 0]),
                    before_dr=np.median(b[:, 1]),
                    after_dp=np.median(a[:, 0]),
                    after_dr=np.median(a[:, 1]),
                    max_dp=a[:, 0].max(),
                    max_dr=a[:, 1].max(),
                    ms=1000 * np.median(times),
                )
            )
    return rows


def main(argv=None) -> int:
    args = harness.parser(__doc__.splitlines()[0]).parse_args(argv)
    t0 = time.perf_counter()
    n_goals, n_starts, n_demos = (8, 5, 12) if args.quick else (50, 20, 40)
    parts = [harness.header("Planning requests: pose goals, starts, recordings with poses (#19)", args.quick)]

    outcomes, rows = pose_goals(n_goals, args.seed)
    parts += [
        f"## 1. Panda, {n_goals} random pose goals (joint space, 1-2 spheres on each LfD path)\n",
        table(
            [
                "goals",
                "n",
                "success",
                "failed, said so",
                "refused (one line)",
                "silent misses",
                "generalizer alone: median mm",
                "median rad",
                "plan end: max mm",
                "max rad",
                "refinement median CPU ms",
                "wall ms",
            ],
            rows,
        ),
        "",
        "Refused: "
        + (
            ", ".join(
                f"{sum(r['outcome'] == o for r in outcomes)} {o[len('refused (') : -1]}"
                for o in sorted({r["outcome"] for r in outcomes if r["outcome"].startswith("refused")})
            )
            or "none"
        )
        + ". Failed plans and their summary: "
        + ("; ".join(f"#{r['i']}: {r['failures']}" for r in outcomes if r["outcome"] == "failed (said so)") or "none")
        + ".",
        "",
    ]
    planned = [r for r in outcomes if "dp" in r]
    silent = sum(r.get("silent", False) or r["outcome"] == "failed (NOT said)" for r in outcomes)

    st = starts(n_starts, args.seed)
    parts += [
        f"## 2. Panda, {n_starts} random starts within 10 cm (end effector) of the home, one position goal\n",
        table(
            [
                "starts",
                "exact start",
                "success",
                "start offset: EE mm",
                "joint RMS mrad",
                "deviation RMS mrad",
                "deviation EE RMS mm",
                "end error max mm",
            ],
            [
                [
                    len(st),
                    sum(s["exact"] for s in st),
                    sum(s["success"] for s in st),
                    f"{fmt(min(s['offset_ee'] for s in st) * 1e3)}-{fmt(max(s['offset_ee'] for s in st) * 1e3)}",
                    fmt(np.median([s["offset_rms"] for s in st]) * 1e3),
                    fmt(np.median([s["rms"] for s in st]) * 1e3),
                    fmt(np.median([s["ee_rms"] for s in st]) * 1e3),
                    fmt(max(s["end_dp"] for s in st) * 1e3),
                ]
            ],
        ),
        "",
        "The deviation is the trajectory's RMS difference from the one from `q_ref` to the same goal: in "
        "Ude's DMP a new start adds the spring's fading response to the offset (`lfdpso_pin.lfd`).",
        "",
    ]

    rec = recordings(n_demos, args.seed)
    parts += [
        f"## 3. Leave-one-out, {n_demos} Panda recordings (bench_demos'), pose goals\n",
        table(
            [
                "model",
                "before: median mm",
                "median rad",
                "after refinement: median mm",
                "median rad",
                "max mm",
                "max rad",
                "refinement median ms",
            ],
            [
                [
                    r["kind"],
                    fmt(r["before_dp"] * 1e3),
                    fmt(r["before_dr"]),
                    fmt(r["after_dp"] * 1e3),
                    fmt(r["after_dr"]),
                    fmt(r["max_dp"] * 1e3),
                    fmt(r["max_dr"]),
                    fmt(r["ms"]),
                ]
                for r in rec
            ],
        ),
        "",
    ]
    pose_row = next(r for r in rec if r["kind"] == "pose")
    targets = [
        Target("silent misses (pose goals)", silent, 0, spec="d"),
        Target(
            "plans neither successful nor saying what failed",
            sum(r["outcome"] == "failed (NOT said)" for r in outcomes),
            0,
            spec="d",
        ),
        Target("median goal refinement CPU time", float(np.median([r["ik_cpu_ms"] for r in planned])), 5.0, unit="ms"),
        Target("starts not exact", sum(not s["exact"] for s in st), 0, spec="d"),
        Target("LOO pose goals, median position error after refinement", pose_row["after_dp"] * 1e3, 1.0, unit="mm"),
        Target("LOO pose goals, median orientation error after refinement", pose_row["after_dr"], 0.01, unit="rad"),
    ]
    return harness.finish(parts, targets, t0, args.out, "bench_requests")


if __name__ == "__main__":
    raise SystemExit(main())
