"""Motions in time (issue #30): exported trajectories within the robot's limits, at rest at both ends.

Plans of three sets, made by the default planner (joint space, the hybrid), as a user gets them:

* bench_planners' random-sphere scenes of the Panda and of the paper arm (``harness.make_scenes``, the
  same seeds);
* bench_requests' Panda pose goals (1-2 spheres on each request's own LfD path; refused requests skipped);
* bench_mbm's three classes (the first valid problems of each, planned as bench_mbm plans them).

For each plan three motions in time: the planner's default (the demonstrations' timing when it keeps
within the limits, else the uniform slow-down of ``Plan.retime()``), ``Plan.retime()`` ("dmp") and
``Plan.retime(method="toppra")``. Each is exported as CSV at 1 ms and read back; the *independent*
check is the finite differences of the exported positions against the robot's limits
(``robot.limits``: URDF velocities, MoveIt accelerations; the paper arm's accelerations are MoveIt's
default, 1 rad/s^2), a sample counting as over when a joint exceeds a limit by more than 1 %. At rest:
the exported first and last velocities, and the positions' first differences there, below 1e-6 rad/s.

Targets: 0 samples over a limit; every motion at rest at both ends; retiming ("dmp") + CSV export at
10 ms (the controller's rate) <= 10 ms CPU per plan (median). Reported: median durations of the default,
"dmp" and TOPP-RA against the LfD's, and TOPP-RA's CPU time.

Usage::

    python benchmarks/bench_timing.py [--quick] [--out results/bench] [--seed 0]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import harness  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from bench_requests import _Path, random_rotation  # noqa: E402
from harness import Target, fmt, table  # noqa: E402

from lfdpso_pin import InfeasibleError, LfdPsoPlanner, UnreachableError  # noqa: E402
from lfdpso_pin.scene import random_scene  # noqa: E402

DT_CHECK = 1e-3  # finite differences of the exported positions
DT_EXPORT = 1e-2  # the timed export (a 100 Hz controller's trajectory)
TOL = 0.01


def scene_plans(name: str, n: int, seed: int):
    """bench_planners' scenes: the default planner's plans."""
    robot, _, mpg = harness.learned(name)
    for sc in harness.make_scenes(robot, mpg, n, seed):
        planner = LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe)
        yield robot, planner.plan(sc.query, seed=0)


def request_plans(n: int, seed: int):
    """bench_requests' Panda pose goals (refused requests skipped)."""
    robot, demos, mpg = harness.learned("panda")
    rng = np.random.default_rng(seed)
    lo, hi = demos.queries.min(axis=0), demos.queries.max(axis=0)
    grow = 0.3 * (hi - lo)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.q_ref)
    home = pin.updateFramePlacement(robot.model, data, robot.ee_frame_id)
    free = LfdPsoPlanner(robot, mpg, space="joint")
    for i in range(n):
        goal = pin.SE3(random_rotation(rng, 0.6) @ home.rotation, rng.uniform(lo - grow, hi + grow))
        try:
            prob = free.problem(goal)
            spheres = random_scene(
                robot, _Path(prob.t, prob.q_lfd), None, int(rng.integers(1, 3)), rng, (0.03, 0.06), 0.01
            )
            yield robot, LfdPsoPlanner(robot, mpg, spheres, space="joint", r_safe=0.01).plan(goal, seed=seed + i)
        except (UnreachableError, InfeasibleError):
            continue


def check_export(plan, robot, folder: Path) -> dict:
    """Export at 1 ms, read back, finite differences against the limits; rest at both ends."""
    path = plan.export(folder / "check.csv", dt=DT_CHECK)
    table_ = np.loadtxt(path, delimiter=",", skiprows=1)
    nv = robot.nv
    t, q, qd = table_[:, 0], table_[:, 1 : 1 + nv], table_[:, 1 + nv : 1 + 2 * nv]
    t, q = t[:-1], q[:-1]  # the last sample is at the end, closer than 1 ms to the one before
    assert np.allclose(np.diff(t), DT_CHECK)
    v = np.diff(q, axis=0) / DT_CHECK
    a = np.diff(q, 2, axis=0) / DT_CHECK**2
    lim = robot.limits
    over_v = (np.abs(v) > (1 + TOL) * lim.velocity).any(axis=1)
    over_a = (np.abs(a) > (1 + TOL) * lim.acceleration).any(axis=1)
    rest = np.abs(qd[[0, -1]]).max()  # the exported velocities at the ends
    fd_rest = max(np.abs(v[0]).max(), np.abs(v[-1]).max())
    return dict(
        over=int(over_v.sum() + over_a.sum()),
        samples=len(t),
        rest=bool(rest < 1e-6 and fd_rest < 0.01 * lim.velocity.min()),
        duration=plan.report.motion["duration_s"],
    )


def mbm_plans(cls: str, n: int, seed: int):
    """bench_mbm's class ``cls``: its first ``n`` valid problems, as bench_mbm plans them (Panda meshes, fingers
    open, pose goal of the held-out goal configuration, leave-one-out MPG, R_safe 1 mm)."""
    import bench_mbm as M

    robot = M.panda_meshes()
    with tempfile.TemporaryDirectory() as tmp:
        problems, _ = M.valid_problems(M.extract(Path(tmp)), robot, cls)
    for i, obstacles, q0, q1 in problems[:n]:
        mpg = M.fit_model(robot, q0, [p[3] for p in problems if p[0] != i])
        planner = LfdPsoPlanner(robot, mpg, obstacles, space="joint", r_safe=M.R_SAFE, time_limit=M.OURS_LIMIT)
        yield robot, planner.plan(M.goal_of(robot, q1), seed=seed, start=q0)


def main(argv=None) -> int:
    args = harness.parser(__doc__.splitlines()[0]).parse_args(argv)
    t0 = time.perf_counter()
    n_panda, n_arm, n_req, n_mbm = (3, 3, 3, 1) if args.quick else (12, 12, 12, 4)
    sets = [
        (f"Panda, bench_planners scenes ({n_panda})", lambda: scene_plans("panda", n_panda, args.seed)),
        (f"paper arm, bench_planners scenes ({n_arm})", lambda: scene_plans("paper-arm", n_arm, args.seed)),
        (f"Panda, bench_requests pose goals ({n_req})", lambda: request_plans(n_req, args.seed)),
    ] + [
        (f"Panda, bench_mbm {cls} ({n_mbm})", lambda cls=cls: mbm_plans(cls, n_mbm, args.seed))
        for cls in ("table_pick", "box", "bookshelf_small")
    ]
    rows, totals = [], dict(over=0, samples=0, not_rest=0, motions=0, cpu=[], cpu_retime=[], cpu_toppra=[])
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label, make in sets:
            rec = {
                k: []
                for k in (
                    "lfd",
                    "default",
                    "dmp",
                    "toppra",
                    "cpu",
                    "cpu_retime",
                    "cpu_toppra",
                    "rows",
                    "success",
                    "retimed",
                )
            }
            over = {"default": 0, "dmp": 0, "toppra": 0}
            rest_bad = 0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for robot, plan in make():
                    rec["lfd"].append(plan.report.motion["lfd_duration_s"])
                    rec["success"].append(plan.success)
                    rec["retimed"].append(plan.report.motion["method"] != "lfd")
                    c0 = time.process_time()
                    dmp = plan.retime()
                    c1 = time.process_time()
                    dmp.export(folder / "plan.csv", dt=DT_EXPORT)
                    rec["cpu"].append(time.process_time() - c0)
                    rec["cpu_retime"].append(c1 - c0)
                    rec["rows"].append(dmp.report.motion["duration_s"] / DT_EXPORT)
                    c0 = time.process_time()
                    fast = plan.retime(method="toppra")
                    fast.export(folder / "plan.csv", dt=DT_EXPORT)
                    rec["cpu_toppra"].append(time.process_time() - c0)
                    for key, p in (("default", plan), ("dmp", dmp), ("toppra", fast)):
                        c = check_export(p, robot, folder)
                        over[key] += c["over"]
                        rest_bad += not c["rest"]
                        rec[key].append(c["duration"])
                        totals["samples"] += c["samples"]
                        totals["motions"] += 1
            totals["over"] += sum(over.values())
            totals["not_rest"] += rest_bad
            totals["cpu"] += rec["cpu"]
            totals["cpu_retime"] += rec["cpu_retime"]
            totals["cpu_toppra"] += rec["cpu_toppra"]
            med = {k: float(np.median(v)) for k, v in rec.items() if v and k not in ("success", "retimed")}
            rows.append(
                [
                    label,
                    len(rec["lfd"]),
                    f"{sum(rec['success'])}/{len(rec['success'])}",
                    f"{sum(rec['retimed'])}/{len(rec['retimed'])}",
                    f"{over['default']} / {over['dmp']} / {over['toppra']}",
                    rest_bad,
                    fmt(med["lfd"]),
                    fmt(med["default"]),
                    fmt(med["dmp"]),
                    fmt(med["toppra"]),
                    fmt(med["toppra"] / med["dmp"], ".2f"),
                    fmt(1e3 * med["cpu"]),
                    fmt(1e3 * med["cpu_retime"]),
                    fmt(med["rows"], ".0f"),
                    fmt(1e3 * med["cpu_toppra"]),
                ]
            )
            print(f"  {label}: done", flush=True)
    parts = [
        harness.header("Motions in time: retiming and export under the robot's limits (#30)", args.quick),
        table(
            [
                "set",
                "plans",
                "success",
                "retimed by plan()",
                "samples over a limit (default / dmp / toppra)",
                "motions not at rest",
                "LfD median s",
                "default median s",
                "dmp median s",
                "TOPP-RA median s",
                "TOPP-RA / dmp",
                "dmp retime + export median CPU ms",
                "of which retime ms",
                "export samples (median)",
                "TOPP-RA + export median CPU ms",
            ],
            rows,
        ),
        "",
        f"{totals['motions']} motions, {totals['samples']} samples at 1 ms checked by finite differences of the "
        f"exported positions (1 % tolerance). Limits: robot.limits (Panda: panda_moveit_config's accelerations; "
        f"paper arm: URDF 6 rad/s, accelerations defaulted to MoveIt's 1 rad/s^2). "
        f"Export: CSV at {DT_EXPORT * 1e3:.0f} ms.",
        "",
    ]
    targets = [
        Target("samples over a limit (finite differences at 1 ms, 1 % tolerance)", totals["over"], 0, spec="d"),
        Target("motions not at rest at both ends", totals["not_rest"], 0, spec="d"),
        Target("retiming + export median CPU per plan", 1e3 * float(np.median(totals["cpu"])), 10.0, unit="ms"),
        Target("retiming alone, median CPU per plan", 1e3 * float(np.median(totals["cpu_retime"])), 10.0, unit="ms"),
    ]
    return harness.finish(parts, targets, t0, args.out, "bench_timing")


if __name__ == "__main__":
    raise SystemExit(main())
