"""Planners on the same joint-space scenes: LfD-PSO (joint space) vs OMPL RRT-Connect vs the raw LfD.

Scenes (``harness.make_scenes``): a query uniform in the robot's demonstration box and 1-2 spheres on
the LfD end-effector path, clear of start and goal (paper arm: r 2-4 cm, R_safe 1 mm, the same
scenes as ``bench_optimizers``; Panda: r 3-6 cm, R_safe 1 cm). Every method goes from the LfD start
``q_lfd[0]`` to the LfD goal configuration ``q_lfd[-1]``.

* ours hybrid: ``LfdPsoPlanner(space="joint")`` at its defaults (PSO 20 x 10, then the polish on the
  analytic gradient: Gauss-Newton in the RBF parameterization, L-BFGS-B on the raw waypoints; RBF, graded
  penalty), seed 0; planning time = ``plan.report.timing.wall_time_s`` (GPR prediction, swarm, polish,
  checks); the per-stage evaluations and times come from ``plan.report.stages``;
* ours hybrid with ``polish="lbfgsb"`` (L-BFGS-B in both phases: the default before Gauss-Newton), on
  the same scenes and seed, for the ratio of the two polishes within one run;
* ours swarm only: ``polish=False`` (the paper's PSO, 100 x 200), seed 0;
* OMPL 2.x RRT-Connect + ``PathSimplifier.simplify(path, 1 s)`` as its users run it
  (``harness.OmplBaseline``): the validity checker is one C++ call per state,
  ``pin.computeCollisions(model, data, gmodel, gdata, q, True)`` on a GeometryModel of the robot's
  collision objects and the obstacles with ``security_margin = R_safe``; two rows:

  - *as users run it*: MoveIt's default motion resolution (``longest_valid_segment_fraction`` 0.005 of
    the state space's maximum extent: 65 mrad on the Panda);
  - *strict*: a motion resolution of ``R_safe / 2`` of link travel along the worst joint
    (``R_safe / 2 / max(lever)``, ``harness.ExactChecker.lever``: 4.2 mrad, 5 mm on the Panda).

  Planning time = OMPL setup + solve + simplify (the GeometryModel is built once per scene, untimed,
  as our CollisionScene is). For the smoothness metrics the simplified path is resampled by arc length
  at a minimum-jerk progress ``s(t)`` over the same T and N samples as the LfD. OMPL's global RNG is
  seeded once (``ompl.util.RNG.setSeed``).
* LfD: the generalizer's trajectory itself; its "planning time" is the GPR prediction + DMP rollout.

Metrics: success = collision-free by ONE independent exact checker for every method
(``harness.ExactChecker``: its own GeometryModel and ``pin.computeDistances``, whole arm, contact d < 0,
at waypoints and at sub-steps of at most 1 mm of link travel by its own lever bound; for OMPL the path it
returns, linear between its states; for ours ``plan.q``) and goal reached (end-effector within 5 mm of the
query); joint-path length
``sum |q[k+1] - q[k]|_2``; integrated squared jerk ``sum_k |d3q/dt3|^2 dt`` by third finite
differences at the trajectory's own dt; deviation = mean over samples of the end-effector distance to
the LfD end-effector trajectory at the same sample; minimum clearance over the checker's checks.

Usage::

    python benchmarks/bench_planners.py [--quick] [--out results/bench] [--robots paper-arm panda]

Writes ``bench_planners.md`` and ``bench_planners.png``.
"""

from __future__ import annotations

import os
import sys
import time
import warnings

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.demonstrations import min_jerk
from lfdpso_pin.errors import ExtrapolationWarning

GOAL_TOL = 0.005  # m
CHECK_STEP = 0.001  # m of link travel between two checks of the independent checker
METHODS = (
    "ours hybrid (default: PSO 20 x 10 + Gauss-Newton / L-BFGS-B polish)",
    "OMPL RRT-Connect + simplify, as users run it (MoveIt resolution)",
    "OMPL RRT-Connect + simplify, strict (R_safe / 2 link travel)",
    "LfD (no obstacles)",
    "ours swarm only (PSO 100 x 200, --no-polish)",
    'ours hybrid, polish="lbfgsb" (L-BFGS-B in both phases)',
)
HYBRID, OMPL, OMPL_STRICT, LFD, SWARM, HYBRID_LBFGSB = METHODS


# ----------------------------------------------------------------------------- metrics
def jerk_cost(q, dt) -> float:
    """Integrated squared jerk ``sum_k |q'''_k|^2 dt`` (third finite differences), rad^2/s^5."""
    if len(q) < 4:
        return 0.0
    j = np.diff(q, n=3, axis=0) / dt**3
    return float((j**2).sum() * dt)


def metrics(robot, checker, sc, t, q, plan_time, path=None) -> dict:
    """Metrics of the trajectory ``q`` at times ``t``; ``path`` (default ``q``) is what the checker checks."""
    chk = checker.check(q if path is None else path)
    ee = robot.fk_batch(q)
    goal_err = float(np.linalg.norm(ee[-1] - sc.query))
    dt = float(t[1] - t[0])
    return dict(
        success=chk["clear"] and goal_err <= GOAL_TOL,
        free=chk["clear"],
        goal_err=goal_err,
        time=plan_time,
        length=float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()),
        jerk=jerk_cost(q, dt),
        deviation=float(np.linalg.norm(ee - sc.ee_lfd, axis=1).mean()),
        clearance=chk["min_distance"],
    )


# ----------------------------------------------------------------------------- OMPL
def resample_min_jerk(path: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A piecewise-linear joint path (V, nq) -> samples at the times ``t``: arc length ``s(t)``
    follows a minimum-jerk profile from 0 to the path length over ``[t[0], t[-1]]``."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s_v = np.concatenate([[0.0], np.cumsum(seg)])
    L = s_v[-1]
    if L == 0.0:
        return np.repeat(path[:1], len(t), axis=0)
    s, _, _ = min_jerk(np.zeros(1), np.array([L]), t)
    s = np.clip(s[:, 0], 0.0, L)
    return np.column_stack([np.interp(s, s_v, path[:, j]) for j in range(path.shape[1])])


# ----------------------------------------------------------------------------- one robot
def run_robot(name: str, n_scenes: int, seed: int, quick: bool, timeout: float, swarm_scenes: int = 1000) -> list[dict]:
    robot, _, mpg = C.learned(name)
    scenes = C.make_scenes(robot, mpg, n_scenes, seed)
    kw_swarm = dict(particles=30, iterations=40) if quick else {}
    rows = []
    for sc in scenes:
        spheres = [C.Sphere(o[:3], o[3]) for o in sc.obstacles]
        checker = C.ExactChecker(robot, spheres, CHECK_STEP)
        n0 = len(rows)
        # LfD: its time is the generalizer's prediction.
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            mpg.predict(sc.query)
        rows.append(
            dict(
                robot=name,
                scene=sc.index,
                method=LFD,
                **metrics(robot, checker, sc, sc.t, sc.q_lfd, time.perf_counter() - t0),
            )
        )
        # Ours: the hybrid (default) and the swarm alone.
        runs = [(HYBRID, {}), (HYBRID_LBFGSB, dict(polish="lbfgsb"))]
        if sc.index < swarm_scenes:
            runs.append((SWARM, dict(kw_swarm, polish=False)))
        for label, kw in runs:
            planner = LfdPsoPlanner(robot, mpg, sc.obstacles, space="joint", r_safe=sc.r_safe, **kw)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExtrapolationWarning)
                plan = planner.plan(sc.query, seed=0)
            rep = plan.report
            st = {s_.stage: s_ for s_ in rep.stages}
            rows.append(
                dict(
                    robot=name,
                    scene=sc.index,
                    method=label,
                    fitness=rep.fitness.final,
                    result_stage=rep.result_stage,
                    n_evaluations=rep.fitness.n_evaluations,
                    own_check=bool(plan.collision_free),
                    **{
                        f"{k}_{f}": getattr(st[k], f)
                        for k in ("swarm", "polish")
                        if k in st
                        for f in ("time_s", "n_evaluations")
                    },
                    **metrics(robot, checker, sc, plan.t, plan.q, rep.timing.wall_time_s),
                )
            )
        # OMPL, as users run it and strict.
        ompl = C.OmplBaseline(robot, spheres, sc.r_safe)
        strict = 0.5 * sc.r_safe / float(checker.lever().max())
        for label, res in ((OMPL, None), (OMPL_STRICT, strict)):
            V, dt, info = ompl.plan(sc.q_lfd[0], sc.q_lfd[-1], resolution=res, timeout=timeout)
            if V is None:
                nan = dict(goal_err=np.nan, length=np.nan, jerk=np.nan, deviation=np.nan, clearance=np.nan)
                rows.append(
                    dict(robot=name, scene=sc.index, method=label, success=False, free=False, time=dt, **nan, **info)
                )
            else:
                q = resample_min_jerk(V, sc.t)
                m = metrics(robot, checker, sc, sc.t, q, dt, path=V)
                rows.append(dict(robot=name, scene=sc.index, method=label, **m, **info))
        print(
            f"  {name} scene {sc.index}: "
            + ", ".join(
                f"{r['method'].split(' (')[0].split(',')[-1].strip()} {'ok' if r['success'] else 'FAIL'} "
                f"{r['time']:.3g}s"
                for r in rows[n0:]
            ),
            flush=True,
        )
    return rows


def _med(rows, key):
    v = np.array([r[key] for r in rows if key in r and np.isfinite(r[key])], dtype=float)
    return float(np.median(v)) if v.size else np.nan


def render(rows, name, n_scenes, cfg_note) -> str:
    preset = C.SCENE_PRESETS[name]
    cap = (
        f"**{name}**, joint space, {n_scenes} scenes, 1 seed; "
        f"spheres r {preset['radius'][0] * 100:g}-{preset['radius'][1] * 100:g} cm, "
        f"R_safe {preset['r_safe'] * 1000:g} mm. {cfg_note} Medians over the scenes each method solved "
        f"(length, jerk, deviation, clearance) or over all scenes (time). Jerk: integrated squared jerk "
        f"[rad^2/s^5], T = 0.5 s, N = 50 samples for every method."
    )
    head = [
        "method",
        "success",
        "collision-free",
        "median plan time [s]",
        "joint-path length [rad]",
        "sq. jerk [rad^2/s^5]",
        "deviation from LfD [mm]",
        "min clearance [mm]",
    ]
    body = []
    for m in METHODS:
        rs = [r for r in rows if r["method"] == m]
        ok = [r for r in rs if np.isfinite(r["length"])]
        body.append(
            [
                m,
                f"{sum(r['success'] for r in rs)}/{len(rs)}",
                f"{sum(r['free'] for r in rs)}/{len(rs)}",
                C.fmt(_med(rs, "time"), ".3g"),
                C.fmt(_med(ok, "length"), ".3g"),
                C.fmt(_med(ok, "jerk"), ".3g"),
                C.fmt(1000 * _med(ok, "deviation"), ".3g"),
                C.fmt(1000 * _med(ok, "clearance"), ".3g"),
            ]
        )
    hyb = [r for r in rows if r["method"] == HYBRID]
    t_ompl = _med([r for r in rows if r["method"] == OMPL], "time")
    t_strict = _med([r for r in rows if r["method"] == OMPL_STRICT], "time")
    stages = {k: sum(r["result_stage"] == k for r in hyb) for k in ("lfd", "swarm", "polish")}
    cap += (
        f" Hybrid: median plan time {_med(hyb, 'time') / t_ompl:.2f}x OMPL's as users run it and "
        f"{_med(hyb, 'time') / t_strict:.2f}x OMPL's strict, in this run; clear by its own exact check "
        f"(CollisionScene.check_path) in {sum(r['own_check'] for r in hyb)}/{len(hyb)} scenes; result from the "
        f"LfD (already clear) / swarm / polish in {stages['lfd']} / {stages['swarm']} / {stages['polish']} scenes; "
        f"median swarm {C.fmt(_med(hyb, 'swarm_time_s'), '.3g')} s ({C.fmt(_med(hyb, 'swarm_n_evaluations'), '.0f')} "
        f"evaluations), polish {C.fmt(_med(hyb, 'polish_time_s'), '.3g')} s "
        f"({C.fmt(_med(hyb, 'polish_n_evaluations'), '.0f')} evaluations). Median final fitness: hybrid "
        f"{C.fmt(_med(hyb, 'fitness'), '.4g')}, swarm only "
        f"{C.fmt(_med([r for r in rows if r['method'] == SWARM], 'fitness'), '.4g')}."
    )
    lb = {(r["robot"], r["scene"]): r for r in rows if r["method"] == HYBRID_LBFGSB}
    pairs = [(r, lb[(r["robot"], r["scene"])]) for r in hyb if (r["robot"], r["scene"]) in lb]
    if pairs:
        cap += (
            f" Against the L-BFGS-B polish on the same scenes: median plan time "
            f"{_med([r for r in rows if r['method'] == HYBRID_LBFGSB], 'time'):.3g} s, per-scene ratio of plan times "
            f"(default / L-BFGS-B) median {np.median([a['time'] / b['time'] for a, b in pairs]):.3f}, of polish "
            f"evaluations {np.median([a['polish_n_evaluations'] / b['polish_n_evaluations'] for a, b in pairs]):.3f}"
            f", of final fitness {np.median([a['fitness'] / b['fitness'] for a, b in pairs]):.3f} (worst "
            f"{max(a['fitness'] / b['fitness'] for a, b in pairs):.3f})."
        )
    for label, what in ((OMPL, "as users run it"), (OMPL_STRICT, "strict")):
        rs = [r for r in rows if r["method"] == label and "solve_s" in r]
        states = [(r["raw_states"], r["simplified_states"]) for r in rs if "raw_states" in r]
        if rs and states:
            cap += (
                f" OMPL {what} (resolution {1000 * _med(rs, 'resolution_rad'):.3g} mrad): solve() took a median "
                f"{_med(rs, 'solve_s'):.3g} s of its plan time, the rest is simplify; median "
                f"{np.median([s_[0] for s_ in states]):.0f} states before and "
                f"{np.median([s_[1] for s_ in states]):.0f} after simplification."
            )
    return cap + "\n\n" + C.table(head, body)


def plot(rows, robots, path):
    import matplotlib.pyplot as plt

    keys = [
        ("time", "plan time [s]", True),
        ("jerk", "squared jerk [rad^2/s^5]", True),
        ("deviation", "deviation from LfD [m]", False),
        ("clearance", "min clearance [m]", False),
    ]
    fig, axes = plt.subplots(len(robots), len(keys), figsize=(4.2 * len(keys), 3.6 * len(robots)), squeeze=False)
    short = ["hybrid", "OMPL", "OMPL strict", "LfD", "swarm", "hybrid L-BFGS-B"]
    for a, name in zip(axes, robots):
        for ax, (k, label, log) in zip(a, keys):
            data = [
                [r[k] for r in rows if r["robot"] == name and r["method"] == m and np.isfinite(r[k])] for m in METHODS
            ]
            keep = [i for i, d in enumerate(data) if d]
            if keep:
                ax.boxplot([data[i] for i in keep], tick_labels=[short[i] for i in keep])
            if log:
                ax.set_yscale("log")
            if k == "clearance":
                ax.axhline(0.0, color="r", lw=0.8)
            ax.set_title(f"{name}: {label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--robots", nargs="+", default=["paper-arm", "panda"], choices=["paper-arm", "panda", "ur5"])
    p.add_argument("--timeout", type=float, default=10.0, help="OMPL solve time limit per scene [s]")
    p.add_argument(
        "--swarm-scenes",
        type=int,
        default=1000,
        help="run the swarm-only row (PSO 100 x 200, seconds per Panda scene) on the first K scenes only",
    )
    args = p.parse_args(argv)
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(args.seed + 1)  # OMPL takes 0 as "no seed"
    full = {"paper-arm": 20, "panda": 20, "ur5": 20}
    t0 = time.perf_counter()
    rows, text = [], [C.header("Planners on joint-space scenes (bench_planners)", args.quick)]
    note = (
        "QUICK: the swarm-only row at 30 particles x 40 iterations."
        if args.quick
        else "Ours at the planner defaults (hybrid) and with --no-polish (PSO 100 x 200, RBF, graded)."
    )
    for name in args.robots:
        n = 2 if args.quick else full[name]
        print(f"{name}: {n} scenes", flush=True)
        r = run_robot(name, n, args.seed, args.quick, 2.0 if args.quick else args.timeout, args.swarm_scenes)
        rows += r
        text.append(render(r, name, n, note) + "\n")
    text.append(
        f"Success: collision-free (whole arm, waypoints + sub-steps, d >= 0) and goal within "
        f"{GOAL_TOL * 1000:g} mm; collision-free by one independent exact checker (harness.ExactChecker, "
        f"{CHECK_STEP * 1000:g} mm of link travel between checks) for every method. OMPL gets the LfD goal "
        f"configuration (IK not timed) and is run once "
        f"per scene (seeded). Total benchmark time {time.perf_counter() - t0:.0f} s."
    )
    md = "\n".join(text)
    print(md)
    out = C.write(args.out, "bench_planners", md)
    plot(rows, args.robots, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}", flush=True)
    # nanobind reports OMPL objects as "leaked" at interpreter exit (dozens of lines on stderr);
    # they are freed by the OS either way, so skip the noisy teardown.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
