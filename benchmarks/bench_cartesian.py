"""Cartesian LfD-PSO (the paper's experiment): result, robustness, parameterization, speed, quality.

Paper arm, MPG learned from the 75 grid demonstrations, default planner (PSO constriction gbest
100 x 200, graded penalty, 10 RBFs per dimension, R_safe 1 mm, fitness in cm).

1. Paper scene (``paper.PAPER_QUERY`` / ``PAPER_OBSTACLES``), seeds 0-4: the LfD path collides;
   the adapted path has no waypoint within R + R_safe and is clear at 10 sub-steps
   (``report.ee.collision_free``), the goal is unchanged, fitness reduction >= 20x (paper 26.5x).
   Whole-arm results (``arm_*``) for information.
2. Robustness: 20 seeded random scenes (query uniform in the grid box, 1-2 spheres of radius 2-4 cm
   centred on an interior LfD waypoint in the middle 60 % of the path by arc length, plus 3 mm
   noise; scenes with a sphere (with R_safe) containing the start or the query are redrawn).
   EE-collision-free count (target >= 19/20), whole-arm-free count, for the default planner,
   the paper's binary penalty, the Gaussian swarm and the raw parameterization.
3. Raw vs RBF parameterization (graded penalty): median final fitness over the 20 scenes and over
   5 seeds on the paper scene, ratio raw / RBF.
4. Speed on the paper scene: planner wall time (median of 5, target <= 0.5 s), ratio to evaluating
   the bare objective on 100 x 201 random particles (the planner's 20,100 evaluations; target
   <= 1.5x), and pyswarms GlobalBestPSO on the same objective (target: ours no slower).
5. Quality: true fitness of our plan vs a gradient reference, SLSQP over the same
   parameterization with hard clearance constraints (every interior waypoint at >= R + R_safe from
   every sphere) and a smooth surrogate of the L1 terms (``sqrt(v^2 + eps^2) - eps``, eps
   continued 1e-2 -> 1e-4 cm), started from zero and from our solution; the library's true
   fitness is evaluated at the best feasible SLSQP point. Ratio ours / SLSQP.

Usage::

    python benchmarks/bench_cartesian.py [--quick] [--out results/bench] [--scenes 20]

Writes ``bench_cartesian.md`` and ``bench_cartesian.png`` (convergence on the paper scene).
"""

from __future__ import annotations

import os
import tempfile
import time
import warnings

# harness first: it pins BLAS threads before numpy is imported.
import harness as C
import numpy as np
from scipy.optimize import minimize

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations
from lfdpso_pin.fitness import paper_weights
from lfdpso_pin.paper import PAPER_FITNESS, PAPER_OBSTACLES, PAPER_QUERY
from lfdpso_pin.swarm import CONSTRICTION_C, CONSTRICTION_W, PSO

R_SAFE = 0.001
UNIT = 0.01

CONFIGS = {
    "PSO, rbf, graded (default)": dict(),
    "PSO, rbf, binary (paper penalty)": dict(penalty="binary"),
    "Gaussian, rbf, graded": dict(optimizer="gaussian"),
    "PSO, raw, graded": dict(parameterization="raw"),
    # Not Cartesian: the same scenes in joint space, whole arm against the spheres (Coal).
    "joint space, whole arm (PSO, rbf, graded)": dict(space="joint"),
}


# ----------------------------------------------------------------------------- helpers
def lfd_path(robot, mpg, query):
    """The planner's P_lfd: FK of the (joint-limit clipped) LfD trajectory."""
    _, q = mpg.predict(query)
    return robot.fk_batch(np.clip(q, robot.lower, robot.upper))


def objective_for(robot, mpg, query, obstacles, parameterization="rbf", penalty="graded"):
    """The planner's own swarm objective for this scene (LfdPsoPlanner.problem)."""
    prob = LfdPsoPlanner(robot, mpg, obstacles, parameterization=parameterization, penalty=penalty).problem(query)
    return prob.objective, prob.modification


def v_max_for(robot, mpg, query, obstacles) -> float:
    """The planner's velocity clamp for this query (``SwarmProblem.v_max``)."""
    return LfdPsoPlanner(robot, mpg, obstacles).problem(query).v_max


def random_scene(robot, mpg, rng, box, r_safe=R_SAFE):
    """Query uniform in the box, 1-2 spheres (r 2-4 cm) on the middle 60 % (arc length) of the LfD path."""
    for _ in range(1000):
        query = rng.uniform(*box)
        ee = lfd_path(robot, mpg, query)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ee, axis=0), axis=1))])
        s /= s[-1]
        mid = np.flatnonzero((s >= 0.2) & (s <= 0.8))
        mid = mid[(mid > 0) & (mid < len(ee) - 1)]
        n_sph = int(rng.integers(1, 3))
        spheres = []
        for _ in range(50 * n_sph):
            if len(spheres) == n_sph:
                break
            c = ee[rng.choice(mid)] + rng.normal(0.0, 0.003, 3)
            r = rng.uniform(0.02, 0.04)
            if min(np.linalg.norm(c - ee[0]), np.linalg.norm(c - query)) - r >= r_safe:
                spheres.append([*c, r])
        if len(spheres) == n_sph:
            return query, np.array(spheres)
    raise RuntimeError("could not draw a feasible scene")


def slsqp_reference(P_lfd, mod, obstacles, starts, eps_list=(1e-2, 1e-3, 1e-4)):
    """SLSQP with hard clearance constraints; smooth surrogate of the L1 terms; variables in cm.

    Returns the best feasible parameter vector (metres scale, the planner's X), its clearance
    and the SLSQP iterations. The parameterization is linear, ``vec(P_mod) = A x``.
    """
    N, d = P_lfd.shape
    D = mod.n_params
    A = np.stack([mod.decode(e).ravel() for e in np.eye(D)], axis=1)  # (N d, D), P_mod per unit x
    w = paper_weights()
    # In cm: x_cm = x / UNIT, P_mod[cm] = A x_cm. Second differences of the whole path.
    Pc, obs = P_lfd / UNIT, obstacles / UNIT
    Ai = A.reshape(N, d, D)[1:-1].reshape(-1, D)
    D2 = np.zeros((N - 2, N))
    for n in range(N - 2):
        D2[n, n : n + 3] = (1.0, -2.0, 1.0)
    D2 = np.kron(D2, np.eye(d))
    acc0, Aacc = D2 @ Pc.ravel(), D2 @ A
    Ar, Pin = A.reshape(N, d, D)[1:-1], Pc[1:-1]
    thr = obs[:, 3] + R_SAFE / UNIT
    scale = 0.01  # objective ~1e2-1e3: scaled for SLSQP's termination test

    def clr(x):
        diff = (Pin + Ar @ x)[:, None, :] - obs[None, :, :3]
        return (np.linalg.norm(diff, axis=2) - thr[None]).ravel()

    def clr_jac(x):
        diff = (Pin + Ar @ x)[:, None, :] - obs[None, :, :3]
        u = diff / np.linalg.norm(diff, axis=2)[..., None]
        return np.einsum("noj,njD->noD", u, Ar).reshape(-1, D)

    best = None
    for x0 in starts:
        x, nit = np.asarray(x0, float) / UNIT, 0
        for eps in eps_list:

            def f(x, eps=eps):
                a, b = Ai @ x, acc0 + Aacc @ x
                return scale * (
                    w["minmod"] * (np.sqrt(a * a + eps * eps) - eps).sum()
                    + w["minacc"] * (np.sqrt(b * b + eps * eps) - eps).sum()
                )

            def g(x, eps=eps):
                a, b = Ai @ x, acc0 + Aacc @ x
                return scale * (
                    w["minmod"] * Ai.T @ (a / np.sqrt(a * a + eps * eps))
                    + w["minacc"] * Aacc.T @ (b / np.sqrt(b * b + eps * eps))
                )

            res = minimize(
                f,
                x,
                jac=g,
                method="SLSQP",
                constraints=[dict(type="ineq", fun=clr, jac=clr_jac)],
                options=dict(maxiter=1000, ftol=1e-10),
            )
            x, nit = res.x, nit + res.nit
        c = float(clr(x).min()) * UNIT
        if c >= -1e-9 and (best is None or f(x) < best[3]):
            best = (x * UNIT, c, nit, f(x))
    return best


def run_pyswarms(objective, D, sigma, v_max, seed, iters):
    """pyswarms GlobalBestPSO with our coefficients; in a temp dir (it writes report.log)."""
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            import pyswarms as ps  # its module-level Reporter creates report.log in the cwd at import

            np.random.seed(seed)  # noqa: NPY002 - pyswarms draws from the global numpy RNG
            init = sigma * np.random.default_rng(seed).standard_normal((100, D))
            opt = ps.single.GlobalBestPSO(
                n_particles=100,
                dimensions=D,
                options={"c1": CONSTRICTION_C, "c2": CONSTRICTION_C, "w": CONSTRICTION_W},
                velocity_clamp=(-v_max, v_max),
                init_pos=init,
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cost, _ = opt.optimize(objective, iters=iters, verbose=False)
        finally:
            os.chdir(cwd)
    return opt, float(cost), np.array(opt.cost_history)


# ----------------------------------------------------------------------------- sections
def paper_scene(robot, mpg, seeds):
    rows, plans = [], []
    for s in seeds:
        p = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES).plan(PAPER_QUERY, seed=s)
        r = p.report
        plans.append(p)
        rows.append(
            dict(
                seed=s,
                f0=r.fitness.initial,
                f1=r.fitness.final,
                # The paper's measure: eq. (14), binary delta, on the executed end-effector path.
                red=r.fitness.paper_initial / r.fitness.paper_final,
                ee_lfd=r.ee.colliding_waypoints_lfd,
                ee=r.ee.colliding_waypoints,
                ee_free=r.ee.collision_free,
                clr=r.ee.min_clearance_m,
                goal=r.goal.error_m,
                goal_shift=float(np.linalg.norm(p.ee[-1] - p.ee_lfd[-1])),
                arm_lfd=r.arm.colliding_waypoints_lfd,
                arm=r.arm.colliding_waypoints,
                arm_free=r.arm.collision_free,
                arm_d=r.arm.min_distance_m,
                wall=r.timing.wall_time_s,
                ik=r.ee.ik_max_error_m,
                f_exec=r.fitness.executed,
                eq14_0=r.fitness.paper_initial,
                eq14_1=r.fitness.paper_final,
            )
        )
    return rows, plans


def robustness(robot, mpg, scenes, configs):
    res = {name: [] for name in configs}
    for query, obs in scenes:
        for name, kw in configs.items():
            p = LfdPsoPlanner(robot, mpg, obs, **kw).plan(query, seed=0)
            r = p.report
            res[name].append(
                dict(
                    ee_free=r.ee.collision_free,
                    arm_free=r.arm.collision_free,
                    f0=r.fitness.initial,
                    f1=r.fitness.final,
                    ee_lfd=r.ee.colliding_waypoints_lfd,
                    ee=r.ee.colliding_waypoints,
                    clr=r.ee.min_clearance_m,
                    goal=r.goal.error_m,
                    wall=r.timing.wall_time_s,
                    pen=r.fitness.terms_final["obsavo"],
                    ik=r.get("ik_max_error_m", 0.0),
                )
            )
            if kw.get("space", "cartesian") == "cartesian":
                res[name][-1]["f_exec"] = r.fitness.executed
    return res


def speed(robot, mpg, n_rep, seed):
    """Wall and CPU medians of: planner.plan, the bare objective, our PSO and pyswarms on it."""
    planner = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES, polish=False)  # the swarm alone (paper algorithm)
    v_max = v_max_for(robot, mpg, PAPER_QUERY, PAPER_OBSTACLES)
    planner.plan(PAPER_QUERY, seed=seed)  # warm-up (caches, imports)
    seeds = iter(range(seed, seed + 10 * n_rep))
    plan_w, plan_c, plans = C.clock_median(lambda: planner.plan(PAPER_QUERY, seed=next(seeds)), n_rep)
    hybrid = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES)  # the default: short swarm + L-BFGS-B polish
    seeds = iter(range(seed, seed + 10 * n_rep))
    hyb_w, hyb_c, hyb = C.clock_median(lambda: hybrid.plan(PAPER_QUERY, seed=next(seeds)), n_rep)
    opt_w = float(np.median([p.report.timing.optimizer_time_s for p in plans]))
    obj, mod = objective_for(robot, mpg, PAPER_QUERY, PAPER_OBSTACLES)
    f_zero = float(obj(mod.encode_zero()[None])[0])
    f_ref = plans[-1].report.fitness.initial
    assert np.isclose(f_zero, f_ref, rtol=1e-12), (f_zero, f_ref)
    S, n_calls = 100, 201
    rng = np.random.default_rng(seed)
    Xs = [0.01 * rng.standard_normal((S, mod.n_params)) for _ in range(n_calls)]

    def bare():
        for X in Xs:
            obj(X)

    bare_w, bare_c, _ = C.clock_median(bare, n_rep)
    # Our optimizer on the very same objective (no prediction, IK or report), and pyswarms.
    seeds = iter(range(seed, seed + 10 * n_rep))
    ours_w, ours_c, res = C.clock_median(
        lambda: PSO(100, 200, seed=next(seeds), v_max=v_max).minimize(
            obj, mod.encode_zero(), planner.init_sigma, initial=mod.encode_zero()[None]
        ),
        n_rep,
    )
    seeds = iter(range(seed, seed + 10 * n_rep))
    pys_w, pys_c, pys = C.clock_median(
        lambda: run_pyswarms(obj, mod.n_params, planner.init_sigma, v_max, next(seeds), 200), n_rep
    )
    # The planner's work outside the swarm, timed separately on the last plan.
    last = plans[-1]
    parts = {
        "MPG predict + FK": C.clock_median(lambda: robot.fk_batch(mpg.predict(PAPER_QUERY)[1]), n_rep)[:2],
        "IK of the 48 adapted waypoints (ik_path)": C.clock_median(
            lambda: robot.ik_path(last.ee[1:-1], last.q_lfd[0], strict=False), n_rep
        )[:2],
        "report: whole-arm check_path of LfD and plan (Coal)": C.clock_median(
            lambda: (planner.scene.check_path(last.q_lfd), planner.scene.check_path(last.q)), n_rep
        )[:2],
    }
    return dict(
        plan=(plan_w, plan_c),
        opt=opt_w,
        parts=parts,
        bare=(bare_w, bare_c),
        ours=(ours_w, ours_c),
        pys=(pys_w, pys_c),
        ours_f=float(np.median([r.fun for r in res])),
        pys_f=float(np.median([r[1] for r in pys])),
        pys_hist=pys[0][2],
        plan_f=float(np.median([p.report.fitness.final for p in plans])),
        walls=[p.report.timing.wall_time_s for p in plans],
        n_calls=n_calls,
        D=mod.n_params,
        v_max=v_max,
        sigma=planner.init_sigma,
        hybrid=(hyb_w, hyb_c),
        hybrid_f=float(np.median([p.report.fitness.final for p in hyb])),
    )


def quality(robot, mpg, query, obstacles, parameterization, seed=0):
    p = LfdPsoPlanner(robot, mpg, obstacles, parameterization=parameterization, polish=False).plan(query, seed=seed)
    P_lfd = lfd_path(robot, mpg, query)
    obj, mod = objective_for(robot, mpg, query, obstacles, parameterization)
    # The planner's own best X is not in the Plan; re-run its swarm on the rebuilt objective
    # (same seed and settings, hence the same result: checked against the report).
    planner = LfdPsoPlanner(robot, mpg, obstacles, parameterization=parameterization, polish=False)
    r = PSO(100, 200, seed=seed, v_max=v_max_for(robot, mpg, query, obstacles)).minimize(
        obj, mod.encode_zero(), planner.init_sigma, initial=mod.encode_zero()[None]
    )
    assert np.isclose(r.fun, p.report.fitness.final, rtol=1e-9), (r.fun, p.report.fitness.final)
    t0 = time.perf_counter()
    best = slsqp_reference(P_lfd, mod, obstacles, [mod.encode_zero(), r.x])
    dt = time.perf_counter() - t0
    if best is None:
        return dict(ours=r.fun, slsqp=np.nan, ratio=np.nan, time=dt, clr=np.nan, nit=0)
    f_ref = float(obj(best[0][None])[0])
    return dict(ours=r.fun, slsqp=f_ref, ratio=r.fun / f_ref, time=dt, clr=best[1], nit=best[2], history=r.history)


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=20, help="random scenes (full mode)")
    args = p.parse_args(argv)
    T0 = time.perf_counter()
    quick = args.quick
    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    box = (demos.queries.min(axis=0), demos.queries.max(axis=0))
    out = [C.header("bench_cartesian: the paper experiment, robustness, speed, quality", quick)]
    targets = []

    # 1. paper scene
    seeds = [0] if quick else [0, 1, 2, 3, 4]
    rows, plans = paper_scene(robot, mpg, seeds)
    out.append(
        "## 1. Paper scene (query (12, -4, 4) cm, spheres (15, -1, -5) r 4 and (10, -2, -14) r 2 cm), default planner\n"
    )
    out.append(
        C.table(
            [
                "seed",
                "own fitness before [cm]",
                "after [cm]",
                "eq. (14) reduction (paper's measure)",
                "own fitness, executed path FK(q) [cm]",
                "EE waypoints in R+R_safe (LfD -> plan)",
                "EE clear at 10 sub-steps",
                "EE min clearance [mm]",
                "goal error [mm]",
                "goal shift vs LfD [mm]",
                "IK error [mm]",
                "arm waypoints in contact (LfD -> plan)",
                "whole arm clear",
                "arm min distance [mm]",
                "wall [s]",
            ],
            [
                [
                    r["seed"],
                    C.fmt(r["f0"], ".2f"),
                    C.fmt(r["f1"], ".2f"),
                    C.fmt(r["red"], ".1f") + "x",
                    C.fmt(r["f_exec"], ".2f"),
                    f"{r['ee_lfd']} -> {r['ee']}",
                    C.fmt(r["ee_free"]),
                    C.fmt(r["clr"] * 1e3),
                    C.fmt(r["goal"] * 1e3),
                    C.fmt(r["goal_shift"] * 1e3),
                    C.fmt(r["ik"] * 1e3, ".2g"),
                    f"{r['arm_lfd']} -> {r['arm']}",
                    C.fmt(r["arm_free"]),
                    C.fmt(r["arm_d"] * 1e3),
                    C.fmt(r["wall"], ".3f"),
                ]
                for r in rows
            ],
        )
    )
    red = np.array([r["red"] for r in rows])
    out.append(
        f"\nMedian reduction {np.median(red):.1f}x (min {red.min():.1f}x) over {len(rows)} seed(s); the paper: "
        f"{PAPER_FITNESS[0]} -> {PAPER_FITNESS[1]} = {PAPER_FITNESS[0] / PAPER_FITNESS[1]:.1f}x (binary "
        "penalty, raw waypoints; absolute values differ because the home pose and arm layout are ours). "
        "`after` is the report's fitness_final, computed on the swarm's path P; `executed` is the same "
        "fitness on FK(q), the path the arm follows after IK. `IK error` = max |P_n - FK(q_n)| "
        "(report ik_max_error_m): when the swarm's detour leaves the reachable workspace the arm does not "
        "follow it, and the collision checks (made on FK(q)) judge a different path. "
        "EE min clearance is measured from the sphere surface (no R_safe) at the 10 sub-steps; "
        "the goal configuration is the LfD's, so the goal error is the LfD's own.\n"
    )
    r0 = rows[0]
    targets += [
        C.Target("paper scene: LfD EE waypoints in collision", r0["ee_lfd"], 1, ">=", spec="d"),
        C.Target("paper scene: adapted EE waypoints within R+R_safe", r0["ee"], 0, spec="d"),
        C.Target(
            "paper scene: EE clear at 10 sub-steps (all seeds)",
            sum(r["ee_free"] for r in rows),
            len(rows),
            ">=",
            spec="d",
        ),
        C.Target("paper scene: goal shift vs LfD", max(r["goal_shift"] for r in rows) * 1e3, 0.0, unit="mm"),
        C.Target(
            "paper scene: eq. (14) fitness reduction (median of seeds)",
            float(np.median(red)),
            20.0,
            ">=",
            unit="x",
            spec=".1f",
        ),
        C.Target(
            "paper scene: adapted path executable, IK error (max over seeds)",
            max(r["ik"] for r in rows) * 1e3,
            1.0,
            unit="mm",
        ),
    ]

    # 2. robustness
    n_sc = 4 if quick else args.scenes
    rng = np.random.default_rng(args.seed + 1000)
    scenes = [random_scene(robot, mpg, rng, box) for _ in range(n_sc)]
    rob = robustness(robot, mpg, scenes, CONFIGS)
    out.append(f"## 2. Robustness: {n_sc} random scenes (seed {args.seed + 1000}), plan seed 0\n")
    rows = []
    for name, rs in rob.items():
        rows.append(
            [
                name,
                f"{sum(r['ee_free'] for r in rs)}/{n_sc}",
                f"{sum(r['ee'] == 0 for r in rs)}/{n_sc}",
                f"{sum(r['ik'] <= 1e-3 for r in rs)}/{n_sc}",
                f"{sum(r['arm_free'] for r in rs)}/{n_sc}",
                C.fmt(np.median([r["f1"] for r in rs]), ".1f"),
                C.fmt(np.median([r["f0"] / r["f1"] for r in rs]), ".1f") + "x",
                C.fmt(min(r["clr"] for r in rs) * 1e3),
                C.fmt(max(r["goal"] for r in rs) * 1e3),
                C.fmt(np.median([r["wall"] for r in rs]), ".3f"),
            ]
        )
    out.append(
        C.table(
            [
                "configuration",
                "EE clear (waypoints + 10 sub-steps)",
                "EE waypoints clear of R+R_safe",
                "IK error <= 1 mm (path executable)",
                "whole arm clear",
                "median final fitness [cm]",
                "median reduction",
                "worst EE min clearance [mm]",
                "max goal error [mm]",
                "median wall [s]",
            ],
            rows,
        )
    )
    out.append(
        "\nPer scene (default planner). `IK error` = worst distance between an adapted waypoint and "
        "the end effector the IK reached (``report.ee.ik_max_error_m``); `residual` = penetration left in "
        "the R + R_safe zone by the swarm (graded term / 1000 x 1 cm):\n"
    )
    d = rob["PSO, rbf, graded (default)"]

    def cause(r):
        if r["ee_free"]:
            return "-" if r["ik"] <= 1e-3 else f"clear, but the arm does not follow P (IK error {r['ik'] * 1e3:.1f} mm)"
        if r["ik"] > 1e-3:
            return f"adapted path unreachable: IK error {r['ik'] * 1e3:.1f} mm"
        if r["pen"] > 0:
            return f"residual penetration of R_safe zone {r['pen'] * UNIT / 1000 * 1e6:.2g} um"
        return "sub-step only"

    out.append(
        C.table(
            [
                "scene",
                "query [cm]",
                "spheres (x, y, z, r) [cm]",
                "LfD EE waypoints in R+R_safe",
                "plan",
                "EE clear",
                "arm clear",
                "final fitness (of P)",
                "fitness of FK(q)",
                "EE min clearance [mm]",
                "IK error [mm]",
                "why not clear / note",
            ],
            [
                [
                    k,
                    np.round(q * 100, 1).tolist(),
                    "; ".join(str(np.round(o * 100, 1).tolist()) for o in obs),
                    d[k]["ee_lfd"],
                    d[k]["ee"],
                    C.fmt(d[k]["ee_free"]),
                    C.fmt(d[k]["arm_free"]),
                    C.fmt(d[k]["f1"], ".1f"),
                    C.fmt(d[k]["f_exec"], ".1f"),
                    C.fmt(d[k]["clr"] * 1e3),
                    C.fmt(d[k]["ik"] * 1e3, ".2g"),
                    cause(d[k]),
                ]
                for k, (q, obs) in enumerate(scenes)
            ],
        )
    )
    need = int(np.ceil(0.95 * n_sc))
    default = "PSO, rbf, graded (default)"
    targets.append(
        C.Target(
            "random scenes, default planner: EE collision-free",
            sum(r["ee_free"] for r in rob[default]),
            need,
            ">=",
            spec="d",
        )
    )
    targets.append(
        C.Target(
            "random scenes, default planner: EE collision-free AND IK error <= 1 mm",
            sum(r["ee_free"] and r["ik"] <= 1e-3 for r in rob[default]),
            need,
            ">=",
            spec="d",
        )
    )
    out.append(
        f"\nTarget (default planner only): >= {need}/{n_sc} EE collision-free; the other rows are for "
        "comparison. Whole-arm clearance is not what the Cartesian planner optimizes (eq. 13 checks the "
        "end-effector point only), so it is reported, not targeted.\n"
    )

    # 3. raw vs rbf
    f_rbf = np.array([r["f1"] for r in rob["PSO, rbf, graded (default)"]])
    f_raw = np.array([r["f1"] for r in rob["PSO, raw, graded"]])
    pr_rbf = np.array(
        [LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES).plan(PAPER_QUERY, seed=s).report.fitness.final for s in seeds]
    )
    pr_raw = np.array(
        [
            LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES, parameterization="raw")
            .plan(PAPER_QUERY, seed=s)
            .report.fitness.final
            for s in seeds
        ]
    )
    out.append("\n## 3. Raw vs RBF parameterization (PSO, graded penalty), final fitness [cm]\n")
    out.append(
        C.table(
            [
                "set",
                "n",
                "median raw",
                "median rbf",
                "ratio raw / rbf (of medians)",
                "median of per-case ratios",
                "rbf better in",
            ],
            [
                [
                    f"{n_sc} random scenes",
                    n_sc,
                    C.fmt(np.median(f_raw), ".1f"),
                    C.fmt(np.median(f_rbf), ".1f"),
                    C.fmt(np.median(f_raw) / np.median(f_rbf), ".2f") + "x",
                    C.fmt(np.median(f_raw / f_rbf), ".2f") + "x",
                    f"{int((f_rbf < f_raw).sum())}/{n_sc}",
                ],
                [
                    f"paper scene, {len(seeds)} seeds",
                    len(seeds),
                    C.fmt(np.median(pr_raw), ".1f"),
                    C.fmt(np.median(pr_rbf), ".1f"),
                    C.fmt(np.median(pr_raw) / np.median(pr_rbf), ".2f") + "x",
                    C.fmt(np.median(pr_raw / pr_rbf), ".2f") + "x",
                    f"{int((pr_rbf < pr_raw).sum())}/{len(seeds)}",
                ],
            ],
        )
    )
    out.append(
        "\nOn a 50 x 3 toy path, PSO reached about 5x lower fitness with the RBF basis than with raw waypoints "
        "(graded penalty, its own scene and units).\n"
    )

    # 4. speed
    n_rep = 2 if quick else 5
    sp = speed(robot, mpg, n_rep, args.seed)
    bw, bc = sp["bare"]
    out.append(
        f"## 4. Speed, paper scene, 100 particles x 200 iterations (D = {sp['D']} RBF parameters), median of {n_rep}\n"
    )

    def srow(label, wc, f="-"):
        return [
            label,
            C.fmt(wc[0], ".3f"),
            C.fmt(wc[1], ".3f"),
            C.fmt(wc[0] / bw, ".2f") + "x",
            C.fmt(wc[1] / bc, ".2f") + "x",
            f,
        ]

    out.append(
        C.table(
            [
                "measurement",
                "wall [s]",
                "CPU [s]",
                "wall ratio to bare fitness",
                "CPU ratio to bare fitness",
                "final fitness [cm]",
            ],
            [
                srow(
                    "hybrid planner.plan (default: PSO 20 x 10 + L-BFGS-B polish)",
                    sp["hybrid"],
                    C.fmt(sp["hybrid_f"], ".1f"),
                ),
                srow(
                    "planner.plan, --no-polish (predict + swarm + IK + report incl. whole-arm check)",
                    sp["plan"],
                    C.fmt(sp["plan_f"], ".1f"),
                ),
                [
                    "  of which the swarm (report optimizer_time_s, wall)",
                    C.fmt(sp["opt"], ".3f"),
                    "-",
                    C.fmt(sp["opt"] / bw, ".2f") + "x",
                    "-",
                    "-",
                ],
                *[srow(f"  {k} (timed separately)", v) for k, v in sp["parts"].items()],
                srow(f"bare objective, {sp['n_calls']} calls x 100 random particles", sp["bare"]),
                srow("our PSO.minimize on the same objective", sp["ours"], C.fmt(sp["ours_f"], ".1f")),
                srow(
                    "pyswarms 1.3 GlobalBestPSO, same objective and coefficients", sp["pys"], C.fmt(sp["pys_f"], ".1f")
                ),
            ],
        )
    )
    out.append(
        f"\npyswarms: c1 = c2 = {CONSTRICTION_C}, w = {CONSTRICTION_W}, init_pos = N(0, {sp['sigma']:g}^2) "
        f"(np.random.seed(k)), velocity_clamp = +-{sp['v_max']:g} m (the planner's v_max), verbose off, run "
        "in a temp dir; it evaluates 200 x 100 (ours 201 x 100) and starts with velocities "
        "U(-v_max, v_max) (ours 0). Wall times include waiting for a core on the shared machine; CPU "
        "time is this process's. Planner wall times: "
        f"{', '.join(f'{w:.3f}' for w in sp['walls'])} s.\n"
    )
    for kind, i in (("wall", 0), ("CPU", 1)):
        targets += [
            C.Target(f"hybrid planner time, {kind} (paper scene)", sp["hybrid"][i], 0.05, unit="s"),
            C.Target(f"planner time --no-polish, {kind} (paper scene)", sp["plan"][i], 0.5, unit="s"),
            C.Target(f"planner / bare fitness, {kind}", sp["plan"][i] / sp["bare"][i], 1.5, unit="x", spec=".2f"),
            C.Target(
                f"our PSO / pyswarms on the same objective, {kind}",
                sp["ours"][i] / sp["pys"][i],
                1.0,
                unit="x",
                spec=".2f",
            ),
        ]

    # 5. quality vs SLSQP
    out.append("## 5. Quality: true fitness of our plan vs SLSQP with hard clearance constraints [cm]\n")
    qrows, q_rbf = [], None
    cases = [("paper scene", PAPER_QUERY, PAPER_OBSTACLES)]
    for par in ("rbf", "raw"):
        for label, q, obs in cases:
            qq = quality(robot, mpg, q, obs, par)
            q_rbf = qq if (par == "rbf" and q_rbf is None) else q_rbf
            qrows.append(
                [
                    label,
                    par,
                    C.fmt(qq["ours"], ".1f"),
                    C.fmt(qq["slsqp"], ".1f"),
                    C.fmt(qq["ratio"], ".2f"),
                    C.fmt(qq["clr"] * 1e3, ".2g"),
                    qq["nit"],
                    C.fmt(qq["time"], ".2f"),
                ]
            )
            if par == "raw":
                raw_opt = qq["slsqp"]
    n_q = 2 if quick else n_sc
    ratios = []
    for q, obs in scenes[:n_q]:
        qq = quality(robot, mpg, q, obs, "rbf")
        ratios.append(qq["ratio"])
    ratios = np.array(ratios)
    qrows.append(
        [
            f"{n_q} random scenes (median)",
            "rbf",
            "-",
            "-",
            C.fmt(np.nanmedian(ratios), ".2f") + f" (max {np.nanmax(ratios):.2f})",
            "-",
            "-",
            "-",
        ]
    )
    out.append(
        C.table(
            [
                "scene",
                "parameterization",
                "ours (PSO)",
                "SLSQP",
                "ours / SLSQP",
                "SLSQP min clearance - R_safe [mm]",
                "SLSQP iterations",
                "SLSQP time [s]",
            ],
            qrows,
        )
    )
    out.append(
        f"\nRBF plan vs the raw-space SLSQP optimum (a lower bound for every parameterization) on the paper "
        f"scene: {q_rbf['ours'] / raw_opt:.2f}x. SLSQP is a local method: started from zero and from our "
        "solution, the better feasible end point is kept.\n"
    )
    targets.append(
        C.Target("paper scene: ours / SLSQP (same RBF parameterization)", q_rbf["ratio"], 1.5, unit="x", spec=".2f")
    )

    if not args.no_png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        ax.semilogy(plans[0].fitness, label="ours, planner (PSO, rbf, graded)")
        ax.semilogy(np.arange(1, len(sp["pys_hist"]) + 1), sp["pys_hist"], "--", label="pyswarms GlobalBestPSO")
        raw_plan = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES, parameterization="raw").plan(PAPER_QUERY, seed=0)
        ax.semilogy(raw_plan.fitness, label="ours, raw waypoints")
        ax.axhline(q_rbf["slsqp"], color="k", ls=":", label="SLSQP reference (rbf)")
        ax.axhline(raw_opt, color="grey", ls=":", label="SLSQP reference (raw)")
        ax.axhline(PAPER_FITNESS[1], color="r", ls="-.", lw=0.8, label="paper final (299.92)")
        ax.set_xlabel("iteration")
        ax.set_ylabel("best fitness [cm units]")
        ax.set_title("paper scene: convergence (seed 0)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        png = C.save_figure(fig, args.out, "bench_cartesian.png")
        out.append(f"![convergence]({png.name})\n")

    return C.finish(out, targets, T0, args.out, "bench_cartesian")


if __name__ == "__main__":
    raise SystemExit(main())
