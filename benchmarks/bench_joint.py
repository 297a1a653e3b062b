"""Joint-space LfD-PSO with whole-arm Coal distances: speed against the C++ floor, Panda success rate.

1. Speed (paper-arm on the paper scene, R_safe 1 mm; Panda on a seeded 2-sphere scene, R_safe 1 cm;
   100 particles x 200 iterations): wall and CPU time per plan, trajectory evaluations per second,
   and the "C++ floor": the per-configuration cost of a tight loop of ``pin.forwardKinematics`` +
   ``pin.updateGeometryPlacements`` + ``pin.computeDistances`` (every link against every obstacle)
   over a sample of the configurations the swarm really evaluated, measured in the same run.
   Ratio = plan time / (n_evaluations x (N - 2) x floor), target <= 1.3. The library's exact broad
   phase skips most distance computations, so the ratio can be below 1 (explained in the output).
   Paper arm target: <= 3 s per plan.
2. Success: 20 seeded random Panda scenes (goal uniform in x 0.35-0.65, y -0.25-0.25, z 0.25-0.65 m;
   1-3 spheres of radius 4-8 cm centred on the LfD end-effector path in its middle 60 % by arc
   length, plus 1 cm noise, none within 2 R_safe of the arm at the start or goal configuration),
   ``space="joint"``, R_safe 1 cm: plans collision-free at every link, waypoint and sub-step
   (``plan.collision_free``; target >= 19/20), median wall time, LfD colliding waypoints, min
   clearance. Scenes run in ``--jobs`` worker processes.

Usage::

    python benchmarks/bench_joint.py [--quick] [--out results/bench] [--scenes 20] [--jobs 2]
        [--particles 100 --iterations 200] [--planner-kw '{"init_sigma": 0.02}']

Writes ``bench_joint.md`` and ``bench_joint.png`` (clearance and time per Panda scene).
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor

# harness first: it pins BLAS threads before numpy is imported.
import harness as C
import numpy as np
import pinocchio as pin

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations
from lfdpso_pin.collision import CollisionScene, Sphere
from lfdpso_pin.paper import PAPER_OBSTACLES, PAPER_QUERY

PANDA_BOX = (np.array([0.35, -0.25, 0.25]), np.array([0.65, 0.25, 0.65]))
PANDA_R_SAFE = 0.01


# ----------------------------------------------------------------------------- scenes
def panda_random_scene(robot, mpg, rng, n_spheres, radius=(0.04, 0.08), r_safe=PANDA_R_SAFE, noise=0.01):
    """Goal uniform in the box; spheres on the middle 60 % (arc length) of the LfD EE path.

    A sphere is kept only if the arm at the LfD start and goal configurations is more than
    2 R_safe away from it (as ``scene.random_scene``); after 200 failed draws a new goal is drawn.
    """
    for _ in range(200):
        query = rng.uniform(*PANDA_BOX)
        _, q = mpg.predict(query)
        q = np.clip(q, robot.lower, robot.upper)
        ee = robot.fk_batch(q)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ee, axis=0), axis=1))])
        s /= s[-1]
        mid = np.flatnonzero((s >= 0.2) & (s <= 0.8))
        spheres = []
        for _ in range(200):
            if len(spheres) == n_spheres:
                break
            sph = Sphere(ee[rng.choice(mid)] + rng.normal(0.0, noise, 3), rng.uniform(*radius))
            if CollisionScene(robot, [sph], r_safe=r_safe).distances(q[[0, -1]]).min() > 2 * r_safe:
                spheres.append(sph)
        if len(spheres) == n_spheres:
            return query, np.array([[*o.center, o.radius] for o in spheres])
    raise RuntimeError("no feasible Panda scene found")


# ----------------------------------------------------------------------------- speed
class _Recorder:
    """Wraps ``scene.penetration`` (the obstacle term's only call): time, count, sample of configs."""

    def __init__(self, scene, rng, keep_per_call=25):
        self.scene, self.inner = scene, scene.penetration
        self.rng, self.keep = rng, keep_per_call
        self.time, self.n_configs, self.sample = 0.0, 0, []

    def __call__(self, Q):
        t0 = time.perf_counter()
        out = self.inner(Q)
        self.time += time.perf_counter() - t0
        flat = Q.reshape(-1, Q.shape[-1])
        self.n_configs += flat.shape[0]
        self.sample.append(flat[self.rng.choice(flat.shape[0], self.keep, replace=False)].copy())
        return out


def _floor_chunk(scene, Q) -> tuple[float, float]:
    """Wall and CPU time per configuration of FK + placements + every (link, obstacle) distance."""
    model, data = scene.model, scene.model.createData()
    gm = scene.geom_model
    gd = gm.createData()  # every (link, obstacle) pair active
    fk, upd, dist = pin.forwardKinematics, pin.updateGeometryPlacements, pin.computeDistances
    for q in Q[:50]:  # warm-up
        fk(model, data, q), upd(model, data, gm, gd), dist(gm, gd)
    w, c, _ = C.clock(lambda: [(fk(model, data, q), upd(model, data, gm, gd), dist(gm, gd)) for q in Q])
    return w / len(Q), c / len(Q)


def floor_cost(scene, Q, chunks) -> dict:
    """The floor (median over ``chunks`` timed passes: CPU time per call varies 2-4x on this shared
    VM from one second to the next) and the cost of the library's own parts, per configuration."""
    parts = np.array_split(Q, chunks)
    fl = np.array([_floor_chunk(scene, part) for part in parts])
    _, cb, near = C.clock(lambda: scene.near(Q))
    _, ca, _ = C.clock(lambda: scene.in_collision(Q, margin=scene.margin))
    _, ce, _ = C.clock(lambda: scene.distances(Q[:2000]))
    _, cp, _ = C.clock(lambda: scene.penetration(Q))
    n = len(Q)
    return dict(
        floor_w=float(np.median(fl[:, 0])),
        floor_c=float(np.median(fl[:, 1])),
        floor_c_range=(float(fl[:, 1].min()), float(fl[:, 1].max())),
        n_pairs=len(scene.geom_model.collisionPairs),
        broad_c=cb / n,
        broad_all_c=ca / n,
        near_frac=float(near.mean()),
        any_near=float(near.any(axis=1).mean()),
        exact_c=ce / min(n, 2000),
        pen_c=cp / n,
        n_sample=n,
    )


def speed_case(label, robot, mpg, query, obstacles, r_safe, particles, iterations, seed, rng, repeat=1):
    """Plan ``repeat`` times (the first one instrumented); floor chunks measured between the plans."""
    # The swarm alone (polish off): this section measures the swarm's cost model per configuration.
    planner = LfdPsoPlanner(
        robot, mpg, obstacles, space="joint", r_safe=r_safe, particles=particles, iterations=iterations, polish=False
    )
    rec = _Recorder(planner.scene, rng)
    planner.scene.penetration = rec  # instance attribute: instrumentation only
    w, c, plan = C.clock(lambda: planner.plan(query, seed=seed))
    del planner.scene.penetration
    Q = np.concatenate(rec.sample)
    times, floors = [(w, c, plan.report.timing.optimizer_time_s)], []
    for k in range(1, repeat):
        floors.append(floor_cost(planner.scene, Q, 3))
        w, c, p = C.clock(lambda k=k: planner.plan(query, seed=seed + k))
        times.append((w, c, p.report.timing.optimizer_time_s))
    fl = floor_cost(planner.scene, Q, 5)
    for key in ("floor_w", "floor_c"):
        fl[key] = float(np.median([f[key] for f in floors] + [fl[key]]))
    r = plan.report
    N = len(plan.t)
    n_cfg = r.fitness.n_evaluations * (N - 2)
    # + the LfD clear check and the report (before, after, executed)
    assert n_cfg + 4 * (N - 2) == rec.n_configs, (n_cfg, rec.n_configs)
    t = np.median(np.array(times), axis=0)
    return dict(
        label=label,
        nq=robot.nq,
        n_geoms=len(planner.scene.robot_geometry_ids),
        O=len(obstacles),
        wall=t[0],
        cpu=t[1],
        opt=t[2],
        repeat=repeat,
        pen_time=rec.time,
        n_eval=r.fitness.n_evaluations,
        n_cfg=n_cfg,
        free=plan.collision_free,
        f0=r.fitness.initial,
        f1=r.fitness.final,
        arm_lfd=r.arm.colliding_waypoints_lfd,
        arm=r.arm.colliding_waypoints,
        d_min=r.arm.min_distance_m,
        **fl,
    )


# ----------------------------------------------------------------------------- success (workers)
_W = {}


def _init_worker():
    robot = load_robot("panda")
    demos = make_demonstrations(robot)
    _W["robot"], _W["mpg"] = robot, MPG().fit(demos.queries, demos)


def _plan_scene(job):
    k, query, obstacles, kw, seed = job
    robot, mpg = _W["robot"], _W["mpg"]
    planner = LfdPsoPlanner(robot, mpg, obstacles, space="joint", **kw)
    w, c, plan = C.clock(lambda: planner.plan(query, seed=seed))
    r = plan.report
    lfd = planner.scene.check_path(plan.q_lfd)
    return dict(
        k=k,
        free=plan.collision_free,
        wall=w,
        cpu=c,
        arm_lfd=r.arm.colliding_waypoints_lfd,
        arm=r.arm.colliding_waypoints,
        sub=r.arm.colliding_substeps,
        d_min=r.arm.min_distance_m,
        d_lfd=lfd["min_distance"],
        f0=r.fitness.initial,
        f1=r.fitness.final,
        pen=r.fitness.terms_final["obsavo"],
        jl=r.fitness.terms_final.get("joint_limits", 0.0),
        k_sub=r.arm.substeps_per_segment,
        O=len(obstacles),
    )


def success(scenes, kw, jobs, seed=0):
    work = [(k, q, o, kw, seed) for k, (q, o) in enumerate(scenes)]
    if jobs <= 1:
        _init_worker()
        return [_plan_scene(j) for j in work]
    with ProcessPoolExecutor(jobs, initializer=_init_worker) as ex:
        return list(ex.map(_plan_scene, work))


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=20)
    p.add_argument("--jobs", type=int, default=2, help="worker processes for the Panda scenes")
    p.add_argument("--particles", type=int, default=None, help="default 100 (quick: 30)")
    p.add_argument("--iterations", type=int, default=None, help="default 200 (quick: 30)")
    p.add_argument("--planner-kw", default="{}", help="JSON of extra LfdPsoPlanner keywords for section 2")
    p.add_argument("--skip-speed", action="store_true")
    args = p.parse_args(argv)
    T0 = time.perf_counter()
    quick = args.quick
    S = args.particles or (30 if quick else 100)
    n_it = args.iterations or (30 if quick else 200)
    extra = json.loads(args.planner_kw)
    out = [C.header("bench_joint: joint space with Coal, speed and Panda success", quick)]
    targets = []
    rng = np.random.default_rng(args.seed)

    arm = load_robot("paper-arm")
    demos = make_demonstrations(arm)
    arm_mpg = MPG().fit(demos.queries, demos)
    panda = load_robot("panda")
    demos = make_demonstrations(panda)
    panda_mpg = MPG().fit(demos.queries, demos)

    # 1. speed
    if not args.skip_speed:
        pq, pobs = panda_random_scene(panda, panda_mpg, np.random.default_rng(args.seed + 7), 2)
        reps = (1, 1) if quick else (3, 1)
        cases = [
            speed_case(
                "paper-arm, paper scene",
                arm,
                arm_mpg,
                PAPER_QUERY,
                PAPER_OBSTACLES,
                0.001,
                S,
                n_it,
                args.seed,
                rng,
                reps[0],
            ),
            speed_case("panda, 2 spheres", panda, panda_mpg, pq, pobs, PANDA_R_SAFE, S, n_it, args.seed, rng, reps[1]),
        ]
        out.append(
            f"## 1. Speed: {S} particles x {n_it} iterations, joint space, median of {reps[0]} plan(s) "
            f"(paper arm) and {reps[1]} (Panda), seeds {args.seed}...\n"
        )
        out.append(
            f"Panda speed scene: goal {np.round(pq, 3).tolist()} m, spheres "
            f"{'; '.join(str(np.round(o, 3).tolist()) for o in pobs)} (x, y, z, r) m.\n"
        )
        rows = []
        for cs in cases:
            denom = cs["n_cfg"] * cs["floor_w"]
            denom_c = cs["n_cfg"] * cs["floor_c"]
            cs["ratio_w"], cs["ratio_c"] = cs["wall"] / denom, cs["cpu"] / denom_c
            rows.append(
                [
                    cs["label"],
                    f"{cs['nq']} / {cs['n_geoms']} / {cs['O']}",
                    C.fmt(cs["wall"], ".2f"),
                    C.fmt(cs["cpu"], ".2f"),
                    C.fmt(cs["n_eval"] / cs["opt"], ".0f"),
                    C.fmt(cs["n_cfg"] / cs["opt"] / 1e3, ".0f"),
                    f"{cs['floor_c'] * 1e6:.2f} "
                    f"({cs['floor_c_range'][0] * 1e6:.2f}-{cs['floor_c_range'][1] * 1e6:.2f})",
                    C.fmt(denom_c, ".2f"),
                    C.fmt(cs["ratio_w"], ".2f"),
                    C.fmt(cs["ratio_c"], ".2f"),
                    C.fmt(cs["free"]),
                ]
            )
        out.append(
            C.table(
                [
                    "case",
                    "nq / link geoms / obstacles",
                    "plan wall [s]",
                    "plan CPU [s]",
                    "trajectory evals / s (wall)",
                    "configs / s [k] (wall)",
                    "floor per config, CPU [us] (median; range of the last 5 passes)",
                    "n_eval x (N-2) x floor, CPU [s]",
                    "ratio (wall / wall floor)",
                    "ratio (CPU / CPU floor)",
                    "plan collision-free",
                ],
                rows,
            )
        )
        out.append(
            "\nWhere the time goes (per configuration, CPU, measured on a sample of the configurations the "
            "swarm evaluated):\n"
        )
        out.append(
            C.table(
                [
                    "case",
                    "sampled configs",
                    "(link, obstacle) pairs",
                    "floor: FK + placements + all distances [us]",
                    "library broad phase `near` (one pool call per obstacle) [us]",
                    "one pool call for all obstacles (`in_collision` at R_safe) [us]",
                    "library exact `distances` [us]",
                    "library `penetration` (broad + exact) [us]",
                    "pairs flagged by broad phase",
                    "configs with any flag",
                    "obstacle term share of swarm time",
                ],
                [
                    [
                        cs["label"],
                        cs["n_sample"],
                        cs["n_pairs"],
                        C.fmt(cs["floor_c"] * 1e6, ".2f"),
                        C.fmt(cs["broad_c"] * 1e6, ".2f"),
                        C.fmt(cs["broad_all_c"] * 1e6, ".2f"),
                        C.fmt(cs["exact_c"] * 1e6, ".2f"),
                        C.fmt(cs["pen_c"] * 1e6, ".2f"),
                        f"{cs['near_frac'] * 100:.1f} %",
                        f"{cs['any_near'] * 100:.1f} %",
                        f"{cs['pen_time'] / cs['opt'] * 100:.0f} %",
                    ]
                    for cs in cases
                ],
            )
        )
        out.append(
            "\nThe floor computes every (link, obstacle) distance. The library first runs Pinocchio's batched "
            "yes/no test (`computeCollisionsInParallel` at `security_margin = R_safe`, kinematics in C++, one "
            "call per obstacle for the whole swarm) and computes exact distances only for the flagged pairs, "
            "so a plan can cost less than n_eval x (N-2) x floor: the ratio falls below 1 when few "
            "configurations come within R_safe, and rises towards (broad + flagged share x exact) / floor "
            "when the swarm crowds the obstacle surface. The floor loop itself is three Python calls per "
            "configuration (about 1 us of interpreter overhead included).\n"
        )
        for cs in cases:
            targets.append(
                C.Target(f"{cs['label']}: plan / floor ratio (CPU)", cs["ratio_c"], 1.3, unit="x", spec=".2f")
            )
            targets.append(
                C.Target(f"{cs['label']}: plan / floor ratio (wall)", cs["ratio_w"], 1.3, unit="x", spec=".2f")
            )
        targets.append(C.Target("paper-arm joint plan wall time", cases[0]["wall"], 3.0, unit="s", spec=".2f"))
        targets.append(C.Target("paper-arm joint plan CPU time", cases[0]["cpu"], 3.0, unit="s", spec=".2f"))

    # 2. success on random Panda scenes
    n_sc = 2 if quick else args.scenes
    srng = np.random.default_rng(args.seed + 2000)
    scenes = [panda_random_scene(panda, panda_mpg, srng, int(srng.integers(1, 4))) for _ in range(n_sc)]
    # Section 2 runs the planner defaults (the hybrid) unless a swarm size is given.
    size = dict(particles=S, iterations=n_it, polish=False) if (args.particles or args.iterations or quick) else {}
    kw = dict(dict(r_safe=PANDA_R_SAFE, **size), **extra)
    t0 = time.perf_counter()
    res = success(scenes, kw, 1 if quick else args.jobs)
    t_succ = time.perf_counter() - t0
    n_free = sum(r["free"] for r in res)
    out.append(
        f"## 2. Success: {n_sc} random Panda scenes (seed {args.seed + 2000}), joint space, "
        f"planner keywords {kw}, plan seed 0, {1 if quick else args.jobs} worker process(es)\n"
    )
    out.append(
        C.table(
            [
                "scene",
                "goal [m]",
                "spheres",
                "radii [cm]",
                "LfD arm waypoints in contact",
                "LfD min distance [mm]",
                "plan waypoints / sub-steps in contact",
                "plan min distance [mm]",
                "collision-free",
                "final fitness (obstacle term)",
                "wall [s]",
                "CPU [s]",
            ],
            [
                [
                    r["k"],
                    np.round(scenes[r["k"]][0], 3).tolist(),
                    r["O"],
                    ", ".join(f"{x * 100:.1f}" for x in scenes[r["k"]][1][:, 3]),
                    r["arm_lfd"],
                    C.fmt(r["d_lfd"] * 1e3, ".1f"),
                    f"{r['arm']} / {r['sub']}",
                    C.fmt(r["d_min"] * 1e3, ".2f"),
                    C.fmt(r["free"]),
                    f"{r['f1']:.1f} ({r['pen']:.2g})",
                    C.fmt(r["wall"], ".1f"),
                    C.fmt(r["cpu"], ".1f"),
                ]
                for r in res
            ],
        )
    )
    walls = np.array([r["wall"] for r in res])
    cpus = np.array([r["cpu"] for r in res])
    d_min = np.array([r["d_min"] for r in res])
    out.append(
        f"\n**{n_free}/{n_sc} collision-free** (every link, every waypoint and sub-step, no margin). "
        f"Median wall {np.median(walls):.1f} s (max {walls.max():.1f}), median CPU {np.median(cpus):.1f} s "
        f"(max {cpus.max():.1f}); {np.mean([r['arm_lfd'] for r in res]):.1f} LfD waypoints in contact on "
        f"average (median {np.median([r['arm_lfd'] for r in res]):.0f}); plan min distance median "
        f"{np.median(d_min) * 1e3:.2f} mm, min {d_min.min() * 1e3:.2f} mm (R_safe {kw['r_safe'] * 1e3:g} mm). "
        f"Section wall time {t_succ:.0f} s.\n"
    )
    targets.append(
        C.Target(f"Panda random scenes collision-free ({S}x{n_it})", n_free, int(np.ceil(0.95 * n_sc)), ">=", spec="d")
    )

    if not args.no_png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
        ks = [r["k"] for r in res]
        a1.bar(ks, d_min * 1e3, color=["C2" if r["free"] else "C3" for r in res])
        a1.axhline(kw["r_safe"] * 1e3, color="k", ls=":", label="R_safe")
        a1.set_xlabel("scene")
        a1.set_ylabel("plan min distance [mm]")
        a1.legend(fontsize=8)
        a2.bar(ks, walls, label="wall")
        a2.bar(ks, cpus, alpha=0.6, label="CPU")
        a2.set_xlabel("scene")
        a2.set_ylabel("time per plan [s]")
        a2.legend(fontsize=8)
        fig.suptitle(f"Panda joint space, {n_free}/{n_sc} collision-free")
        fig.tight_layout()
        png = C.save_figure(fig, args.out, "bench_joint.png")
        out.append(f"![panda scenes]({png.name})\n")

    return C.finish(out, targets, T0, args.out, "bench_joint")


if __name__ == "__main__":
    raise SystemExit(main())
