"""Optimizers on the same fitness and the same evaluation budget, paper arm, random scenes.

Every method minimizes the planner's own objective (``planner.problem(...)``: its fitness and modification,
``Fitness.objective``: exactly what :meth:`LfdPsoPlanner.plan` hands its swarm) with the budget of
the paper, 100 particles x (200 + 1) generations = 20,100 evaluations, in Cartesian space (the paper:
end-effector path vs spheres) and in joint space (whole arm, Coal distances):

* ours: ``PSO`` (constriction) and ``GaussianSwarm``, raw and RBF parameterization, binary (the
  paper's eq. 13) and graded penalty, initial sigma, velocity clamp and seed as the planner sets them;
* ours hybrid: ``LfdPsoPlanner.plan`` at the planner defaults (PSO 20 x 10 seeded with the zero
  modification, then the polish on the analytic gradient: Gauss-Newton, and L-BFGS-B on raw joint
  waypoints), and with ``polish="lbfgsb"`` (L-BFGS-B in every phase) or ``"chomp"``; its wall time is
  the swarm + polish stages of ``report.stages``, its evaluations those of every stage (far below the
  others' budget), and its result the executed trajectory of the plan;
* pyswarms ``GlobalBestPSO`` at the settings of its README (c1 0.5, c2 0.3, w 0.9), first exactly as
  documented (no ``init_pos``: particles start at U(0, 1), initial velocities U(0, 1)), then with
  ``init_pos`` = N(0, sigma^2) (velocities still U(0, 1)), then tuned: constriction coefficients,
  ``init_pos`` N(0, sigma^2) and ``velocity_clamp`` = +-v_max of the planner; run in a temporary
  folder (it writes ``report.log`` into the working directory), global ``np.random`` seeded;
* CMA-ES (``cma``): x0 = 0, sigma0 = the planner's initial sigma, popsize 100 (201 generations) or
  its default popsize (as many generations as fit in the budget), seed ``1000 + seed`` (cma treats
  seed 0 as "random");
* SciPy SLSQP reference with hard clearance constraints on the raw waypoints: the L1 objective
  (weighted minmod + minacc) smoothed as sqrt(v^2 + eps^2) with eps 1e-2 -> 1e-4 by continuation;
  Cartesian: ``|P_n - c_o| >= R_o + R_safe`` at every interior waypoint (analytic Jacobian); joint:
  whole-arm ``CollisionScene.distances >= R_safe`` (finite-difference Jacobian, block-diagonal) and
  the joint limits as bounds. Deterministic, one run per scene, from the zero modification.

Every result is scored with the same yardstick: the planner's default (graded) fitness of the final
trajectory (for a colliding binary-penalty result this differs from what that optimizer saw), in
the planner's units (cm in Cartesian; rad plus cm of penetration in joint space). Collision-free:
the paper's end-effector criterion with 10 sub-steps (Cartesian), whole arm at waypoints and
sub-steps via ``CollisionScene.check_path`` (joint). The ratio to SLSQP is taken per run against
SLSQP on the same scene, over the scenes where SLSQP satisfies its waypoint constraints (to 1 um);
SLSQP's own collision-free count uses the same sub-step criterion as everybody, which its
waypoint-only constraints do not guarantee. In Cartesian space a second SLSQP row also constrains the
9 interior points of the 10 linear sub-steps of every segment (``|p - c_o| >= R_o``), which makes its
answer collision-free by the sub-step criterion.

Usage::

    python benchmarks/bench_optimizers.py [--quick] [--out results/bench] [--jobs 2] [--modes cartesian joint]

Writes ``bench_optimizers.md`` and ``bench_optimizers.png`` (ratio-to-SLSQP box plots).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np
from scipy.optimize import minimize

from lfdpso_pin import PSO, GaussianSwarm, LfdPsoPlanner

ROBOT = "paper-arm"

# label -> (family, parameterization, penalty, options); "heavy" methods run on fewer seeds.
METHODS = {
    "ours PSO, raw, binary": ("pso", "raw", "binary", {}),
    "ours PSO, raw, graded": ("pso", "raw", "graded", {}),
    "ours PSO, rbf, binary": ("pso", "rbf", "binary", {}),
    "ours PSO, rbf, graded (swarm-only default)": ("pso", "rbf", "graded", {}),
    "ours Gaussian, raw, binary": ("gaussian", "raw", "binary", {}),
    "ours Gaussian, raw, graded": ("gaussian", "raw", "graded", {}),
    "ours Gaussian, rbf, binary": ("gaussian", "rbf", "binary", {}),
    "ours Gaussian, rbf, graded": ("gaussian", "rbf", "graded", {}),
    "pyswarms README (U(0,1) init), rbf": ("pyswarms", "rbf", "graded", dict(kind="readme")),
    "pyswarms README + init N(0,s), rbf": ("pyswarms", "rbf", "graded", dict(kind="readme0")),
    "pyswarms README + init N(0,s), raw": ("pyswarms", "raw", "graded", dict(kind="readme0", heavy=True)),
    "pyswarms tuned, rbf": ("pyswarms", "rbf", "graded", dict(kind="tuned")),
    "pyswarms tuned, raw": ("pyswarms", "raw", "graded", dict(kind="tuned", heavy=True)),
    "CMA-ES popsize 100, rbf": ("cma", "rbf", "graded", dict(popsize="budget", heavy=True)),
    "CMA-ES default popsize, rbf": ("cma", "rbf", "graded", dict(popsize=None, heavy=True)),
    "CMA-ES popsize 100, raw": ("cma", "raw", "graded", dict(popsize="budget", heavy=True)),
    "ours hybrid: PSO 20 x 10 + Gauss-Newton / L-BFGS-B (planner default)": ("hybrid", "rbf", "graded", {}),
    "ours hybrid, L-BFGS-B polish": ("hybrid", "rbf", "graded", dict(polish="lbfgsb")),
    "ours hybrid, CHOMP polish": ("hybrid", "rbf", "graded", dict(polish="chomp")),
    "SLSQP, hard constraints (reference)": ("slsqp", "raw", "graded", {}),
    "SLSQP, waypoints + 10 sub-steps (Cartesian)": ("slsqp", "raw", "graded", dict(substeps=True)),
}
REFERENCE = "SLSQP, hard constraints (reference)"

# Settings of the run, set by main() before the worker processes fork.
CFG: dict = {}
_PLANNERS: dict = {}


# ----------------------------------------------------------------------------- problems
def _planner(mode: str, scene_i: int, par: str, penalty: str) -> LfdPsoPlanner:
    key = (mode, scene_i, par, penalty)
    if key not in _PLANNERS:
        robot, _, mpg = C.learned(ROBOT)
        sc = CFG["scenes"][mode][scene_i]
        _PLANNERS[key] = LfdPsoPlanner(
            robot,
            mpg,
            sc.obstacles,
            space=mode,
            penalty=penalty,
            parameterization=par,
            r_safe=sc.r_safe,
            particles=CFG["particles"],
            iterations=CFG["iterations"],
        )
    return _PLANNERS[key]


_PROBLEMS: dict = {}


def _problem(mode, scene_i, par, penalty):
    """(planner, P_lfd, modification, objective): ``LfdPsoPlanner.problem``, what plan() optimizes."""
    key = (mode, scene_i, par, penalty)
    if key not in _PROBLEMS:
        pl = _planner(mode, scene_i, par, penalty)
        _PROBLEMS[key] = (pl, pl.problem(CFG["scenes"][mode][scene_i].query))
    pl, prob = _PROBLEMS[key]
    _VMAX[key[:2]] = prob.v_max
    return pl, prob.P_lfd, prob.modification, prob.objective


_VMAX: dict = {}  # (mode, scene) -> the planner's velocity clamp for that query (SwarmProblem.v_max)


def _yardstick(mode, scene_i):
    """The Fitness of the planner's defaults (graded penalty) for this scene."""
    _problem(mode, scene_i, "raw", "graded")
    return _PROBLEMS[(mode, scene_i, "raw", "graded")][1].fitness


def _score(mode, scene_i, P_lfd, P_mod) -> dict:
    """Yardstick fitness (graded, the planner default) and the collision verdict of a result."""
    pl = _planner(mode, scene_i, "raw", "graded")
    sc = CFG["scenes"][mode][scene_i]
    P = P_lfd + P_mod
    f = float(_yardstick(mode, scene_i)(P[None], P_mod[None])[0])
    if mode == "cartesian":
        v = C.ee_verdict(P, sc.obstacles, sc.r_safe)
    else:
        robot = pl.robot
        v = C.arm_verdict(pl.scene, np.clip(P, robot.lower, robot.upper))
    return dict(fitness=f, free=v["free"], min_clearance=v["min_clearance"])


# ----------------------------------------------------------------------------- runners
def _vmax(pl):
    """The clamp the planner uses for the scene of ``pl``."""
    return next(v for (m, i), v in _VMAX.items() if _PLANNERS.get((m, i, pl.parameterization, pl.penalty)) is pl)


def _run_ours(family, pl, mod, fun, seed):
    opt = (
        PSO(CFG["particles"], CFG["iterations"])
        if family == "pso"
        else GaussianSwarm(CFG["particles"], CFG["iterations"])
    )
    opt = copy.copy(opt)
    opt.seed = seed
    if opt.v_max is None:  # as the planner does
        opt.v_max = np.asarray(_vmax(pl), dtype=float)
    t0 = time.perf_counter()
    res = opt.minimize(fun, mod.encode_zero(), pl.init_sigma, initial=mod.encode_zero()[None])  # as the planner
    return res.x, time.perf_counter() - t0, res.n_evaluations


def _run_hybrid(mode, scene_i, seed, polish=True):
    """The planner's own default pipeline; returns (P_mod of the executed trajectory, seconds, evaluations)."""
    robot, _, mpg = C.learned(ROBOT)
    sc = CFG["scenes"][mode][scene_i]
    planner = LfdPsoPlanner(robot, mpg, sc.obstacles, space=mode, r_safe=sc.r_safe, polish=polish)
    plan = planner.plan(sc.query, seed=seed)
    rep = plan.report
    P_mod = plan.ee - plan.ee_lfd if mode == "cartesian" else plan.q - plan.q_lfd
    return P_mod, float(rep.timing.optimizer_time_s), int(rep.fitness.n_evaluations)


def convergence(mode, scene_i=0, seed=0) -> dict:
    """Best fitness against wall time on one scene: the swarm alone (100 x 200) and the hybrid."""
    pl, P_lfd, mod, fun = _problem(mode, scene_i, "rbf", "graded")
    opt = copy.copy(PSO(100, 200))
    opt.seed, opt.v_max = seed, np.asarray(_vmax(pl))
    ts, fs = [], []
    t0 = time.perf_counter()

    def cb(it, x, f):
        ts.append(time.perf_counter() - t0)
        fs.append(f)

    opt.minimize(fun, mod.encode_zero(), pl.init_sigma, callback=cb, initial=mod.encode_zero()[None])
    robot, _, mpg = C.learned(ROBOT)
    sc = CFG["scenes"][mode][scene_i]
    plan = LfdPsoPlanner(robot, mpg, sc.obstacles, space=mode, r_safe=sc.r_safe).plan(sc.query, seed=seed)
    st = {s_.stage: s_ for s_ in plan.report.stages}
    t_sw = st["swarm"].time_s
    h = plan.fitness[: st["swarm"].n_evaluations // 20]  # the swarm's history (init + 10 iterations)
    ht = list(np.linspace(0, t_sw, len(h)))
    hf = list(h)
    if "polish" in st:
        ht.append(t_sw + st["polish"].time_s)
        hf.append(plan.report.fitness.final)
    return dict(swarm=(ts, fs), hybrid=(ht, hf))


def plot_convergence(curves, path):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(6 * len(curves), 4), squeeze=False)
    for ax, (mode, c) in zip(axes[0], curves.items()):
        ax.loglog(*c["swarm"], label="swarm alone (PSO 100 x 200)")
        ax.loglog(*c["hybrid"], "o-", label="hybrid (PSO 20 x 10, then the default polish)")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel("best fitness")
        ax.set_title(f"{mode} space, paper arm, scene 0")
        ax.legend()
        ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@contextlib.contextmanager
def _in_tempdir():
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="bench_pyswarms_") as d:
        os.chdir(d)
        try:
            yield
        finally:
            os.chdir(old)


def _run_pyswarms(kind, pl, mod, fun, seed):
    import pyswarms as ps

    S, D, iters = CFG["particles"], mod.n_params, CFG["iterations"] + 1  # one evaluation per iter
    counter = [0]

    def f(X):
        counter[0] += len(X)
        return fun(np.ascontiguousarray(X))

    np.random.seed(seed)  # noqa: NPY002 - pyswarms draws from the global generator
    kw = {}
    if kind == "readme":
        options = dict(c1=0.5, c2=0.3, w=0.9)
    elif kind == "readme0":
        options = dict(c1=0.5, c2=0.3, w=0.9)
        kw["init_pos"] = pl.init_sigma * np.random.default_rng(seed).standard_normal((S, D))
    else:
        options = dict(c1=1.49618, c2=1.49618, w=0.7298)
        kw["init_pos"] = pl.init_sigma * np.random.default_rng(seed).standard_normal((S, D))
        kw["velocity_clamp"] = (-float(_vmax(pl)), float(_vmax(pl)))
    with _in_tempdir():
        t0 = time.perf_counter()
        opt = ps.single.GlobalBestPSO(n_particles=S, dimensions=D, options=options, **kw)
        opt.rep.logger.setLevel(logging.WARNING)
        _, x = opt.optimize(f, iters, verbose=False)
        dt = time.perf_counter() - t0
    return np.asarray(x, dtype=float), dt, counter[0]


def _run_cma(popsize, pl, mod, fun, seed):
    import cma

    D = mod.n_params
    budget = CFG["particles"] * (CFG["iterations"] + 1)
    opts = dict(seed=1000 + seed, verbose=-9, verb_log=0, verb_disp=0, maxfevals=budget)
    if popsize == "budget":
        opts["popsize"] = CFG["particles"]
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        es = cma.CMAEvolutionStrategy(np.zeros(D), pl.init_sigma, opts)
        lam, n = es.popsize, 0
        while n + lam <= budget:  # whole generations only: never above the budget
            X = es.ask()
            es.tell(X, fun(np.asarray(X)))
            n += lam
    x = np.asarray(es.result.xbest, dtype=float)
    return x, time.perf_counter() - t0, n


# ----------------------------------------------------------------------------- SLSQP reference
def _second_difference(N: int) -> np.ndarray:
    """(N-2, N-2) matrix of P[n+1] - 2P[n] + P[n-1], n = 1..N-2, for interior rows (ends fixed at 0)."""
    M = N - 2
    A = -2.0 * np.eye(M)
    A += np.eye(M, k=1) + np.eye(M, k=-1)
    return A


def _run_slsqp(mode, scene_i, substeps: bool = False):
    """SLSQP on the raw waypoints with hard clearance constraints.

    The objective is the weighted minmod + minacc of eq. (10)-(12), an L1 norm, made smooth as
    ``sum sqrt(v^2 + eps^2)`` with eps decreasing 1e-2, 1e-3, 1e-4 (fitness units; each stage warm
    starts the next). An exact epigraph form with slack variables (432 variables) was tried first:
    SciPy's dense SLSQP then took 0.15 s per iteration and had not converged after 100 iterations
    (13 s), with a worse objective than this smoothed form reaches in ~1 s.

    In Cartesian space the planner's Reach term is a constraint as well (interior waypoints inside
    ``robot.reach()``). ``substeps=True`` (Cartesian only) adds ``|p - c_o| >= R_o`` at the 9 interior points of the
    verdict's 10 linear sub-steps of every segment, so that the chords cannot cut into a sphere.
    """
    # The planner's own LfD (what every other method modifies and what _score adds P_mod to): since
    # the goal configuration is refined by IK it differs from the scene's LfD by up to a few mm.
    pl, P_lfd, _, _ = _problem(mode, scene_i, "raw", "graded")
    sc = CFG["scenes"][mode][scene_i]
    N, d = P_lfd.shape
    M = (N - 2) * d
    # Variables in the fitness's units (cm in Cartesian, rad in joint space): O(1) gradients.
    unit = pl.length_unit if mode == "cartesian" else 1.0
    wa, wb = pl.weights["minmod"], pl.weights["minacc"]
    A = np.kron(_second_difference(N), np.eye(d))  # acts on x flattened waypoint-major
    acc0 = (P_lfd[2:] - 2 * P_lfd[1:-1] + P_lfd[:-2]).ravel() / unit
    idx = np.arange(N - 2)
    # 1 um over the margin: SLSQP meets constraints to ~1e-12, and the paper's delta (d < R + R_safe,
    # strict) would count a waypoint sitting exactly on the margin as a collision.
    tol = 1e-6

    if mode == "cartesian":
        cen, thr = sc.obstacles[:, :3], sc.obstacles[:, 3] + sc.r_safe + tol

        def clear(x):
            P = P_lfd[1:-1] + x.reshape(-1, 3) * unit
            return ((np.linalg.norm(P[:, None] - cen[None], axis=2) - thr) / unit).ravel()

        def clear_jac(x):
            P = P_lfd[1:-1] + x.reshape(-1, 3) * unit
            diff = P[:, None] - cen[None]  # (n, O, 3)
            g = diff / np.maximum(np.linalg.norm(diff, axis=2, keepdims=True), 1e-12)
            J = np.zeros((N - 2, len(cen), N - 2, 3))
            J[idx, :, idx, :] = g
            return J.reshape(-1, M)

        bounds = None
        if substeps:
            s = np.arange(1, C.EE_SUBSTEPS) / C.EE_SUBSTEPS
            L = np.zeros((N - 1, len(s), N))  # sub-step k of segment n = (1 - s) P[n] + s P[n+1]
            L[np.arange(N - 1), :, np.arange(N - 1)] = 1 - s
            L[np.arange(N - 1), :, np.arange(1, N)] = s
            L = L.reshape(-1, N)
            Li = L[:, 1:-1]
            thr_s = sc.obstacles[:, 3] + tol
            wp_clear, wp_jac = clear, clear_jac

            def sub_points(x):
                P = P_lfd.copy()
                P[1:-1] += x.reshape(-1, 3) * unit
                return L @ P

            def clear(x):
                p = sub_points(x)
                sub = (np.linalg.norm(p[:, None] - cen[None], axis=2) - thr_s) / unit
                return np.concatenate([wp_clear(x), sub.ravel()])

            def clear_jac(x):
                diff = sub_points(x)[:, None] - cen[None]
                g = diff / np.maximum(np.linalg.norm(diff, axis=2, keepdims=True), 1e-12)  # (k, O, 3)
                J = g[:, :, None, :] * Li[:, None, :, None]  # (k, O, N-2, 3)
                return np.vstack([wp_jac(x), J.reshape(-1, M)])

        # The planner's Reach term (waypoints inside the arm's reach sphere) as a constraint too.
        r_c, r_R = pl.robot.reach()
        obs_clear, obs_jac = clear, clear_jac

        def clear(x):
            P = P_lfd[1:-1] + x.reshape(-1, 3) * unit
            return np.concatenate([obs_clear(x), (r_R - np.linalg.norm(P - r_c, axis=1)) / unit])

        def clear_jac(x):
            P = P_lfd[1:-1] + x.reshape(-1, 3) * unit
            g = -(P - r_c) / np.maximum(np.linalg.norm(P - r_c, axis=1, keepdims=True), 1e-12)
            J = np.zeros((N - 2, N - 2, 3))
            J[idx, idx, :] = g
            return np.vstack([obs_jac(x), J.reshape(-1, M)])
    else:
        scene, h, robot = pl.scene, 1e-4, pl.robot

        def clear(x):
            return ((scene.distances(P_lfd[1:-1] + x.reshape(-1, d)) - sc.r_safe - tol) / pl.length_unit).ravel()

        def clear_jac(x):
            Q = P_lfd[1:-1] + x.reshape(-1, d)
            d0 = scene.distances(Q)
            J = np.zeros((N - 2, d0.shape[1], N - 2, d))
            for j in range(d):  # waypoint n's distances depend on q_n only: block-diagonal
                Qp = Q.copy()
                Qp[:, j] += h
                J[idx, :, idx, j] = (scene.distances(Qp) - d0) / h / pl.length_unit
            return J.reshape(-1, M)

        bounds = list(zip((robot.lower - P_lfd[1:-1]).ravel(), (robot.upper - P_lfd[1:-1]).ravel()))

    x, nfev, ok = np.zeros(M), 0, True
    t0 = time.perf_counter()
    for eps in (1e-2, 1e-3, 1e-4):

        def f(x, eps=eps):
            a = A @ x + acc0
            return wa * np.sqrt(x * x + eps * eps).sum() + wb * np.sqrt(a * a + eps * eps).sum()

        def g(x, eps=eps):
            a = A @ x + acc0
            return wa * x / np.sqrt(x * x + eps * eps) + wb * (A.T @ (a / np.sqrt(a * a + eps * eps)))

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(
                f,
                x,
                jac=g,
                method="SLSQP",
                bounds=bounds,
                constraints=[dict(type="ineq", fun=clear, jac=clear_jac)],
                options=dict(maxiter=CFG["slsqp_maxiter"], ftol=1e-10),
            )
        x, nfev = res.x, nfev + int(res.nfev)
    ok = bool(res.success)
    dt = time.perf_counter() - t0
    return x * unit, dt, nfev, ok, float(np.min(clear(x)) * pl.length_unit)


# ----------------------------------------------------------------------------- one task
def run_task(task):
    mode, label, scene_i, seed = task
    family, par, penalty, opt = METHODS[label]
    t_all = time.perf_counter()
    extra = {}
    if family == "slsqp":
        _, P_lfd, mod, _ = _problem(mode, scene_i, "raw", "graded")
        x, dt, nev, ok, cmin = _run_slsqp(mode, scene_i, substeps=opt.get("substeps", False))
        extra = dict(slsqp_success=ok, slsqp_min_constraint=cmin)
    else:
        pl, P_lfd, mod, fun = _problem(mode, scene_i, par, penalty)
        try:
            if family == "hybrid":  # the planner itself: its plan's modification, not a parameter vector
                P_mod, dt, nev = _run_hybrid(mode, scene_i, seed, opt.get("polish", True))
                x = None
            elif family in ("pso", "gaussian"):
                x, dt, nev = _run_ours(family, pl, mod, fun, seed)
            elif family == "pyswarms":
                x, dt, nev = _run_pyswarms(opt["kind"], pl, mod, fun, seed)
            else:
                x, dt, nev = _run_cma(opt["popsize"], pl, mod, fun, seed)
        except Exception as exc:  # a peer that blows up is a result, not a crash of the benchmark
            return dict(mode=mode, method=label, scene=scene_i, seed=seed, error=f"{type(exc).__name__}: {exc}")
    if x is not None:
        P_mod = mod.decode(x)
    out = dict(
        mode=mode,
        method=label,
        scene=scene_i,
        seed=seed,
        time=dt,
        n_evaluations=nev,
        task_time=time.perf_counter() - t_all,
        **_score(mode, scene_i, P_lfd, P_mod),
        **extra,
    )
    return out


def _tasks(mode, n_scenes, n_seeds, n_seeds_heavy):
    tasks = []
    for label, (family, _, _, opt) in METHODS.items():
        if opt.get("substeps") and mode != "cartesian":
            continue
        seeds = [0] if family == "slsqp" else range(n_seeds_heavy if opt.get("heavy") else n_seeds)
        for i in range(n_scenes):
            for s in seeds:
                tasks.append((mode, label, i, s))
    return tasks


# ----------------------------------------------------------------------------- report
def summarize(results, mode):
    rows_out = []
    res = [r for r in results if r["mode"] == mode]
    ref = {r["scene"]: r for r in res if r["method"] == REFERENCE and "error" not in r}
    ok_ref = {i: r["fitness"] for i, r in ref.items() if r["slsqp_min_constraint"] >= -1e-6}
    for label in METHODS:
        rs = [r for r in res if r["method"] == label]
        if not rs:
            continue
        good = [r for r in rs if "error" not in r]
        errors = len(rs) - len(good)
        if not good:
            rows_out.append(dict(label=label, n=len(rs), errors=errors))
            continue
        f = np.array([r["fitness"] for r in good])
        ratios = np.array([r["fitness"] / ok_ref[r["scene"]] for r in good if r["scene"] in ok_ref])
        rows_out.append(
            dict(
                label=label,
                n=len(rs),
                errors=errors,
                scenes=len({r["scene"] for r in good}),
                seeds=len({r["seed"] for r in good}),
                f_med=float(np.median(f)),
                f_q1=float(np.percentile(f, 25)),
                f_q3=float(np.percentile(f, 75)),
                free=sum(r["free"] for r in good),
                time=float(np.median([r["time"] for r in good])),
                evals=int(np.median([r["n_evaluations"] for r in good])),
                ratio=float(np.median(ratios)) if ratios.size else np.nan,
                ratios=ratios,
                ratio_best=float(np.min(ratios)) if ratios.size else np.nan,
            )
        )
    return rows_out, len(ok_ref), len(ref)


def render(rows, mode, n_ok_ref, n_ref, cfg) -> str:
    unit = "cm" if mode == "cartesian" else "rad + cm penetration"
    crit = (
        "end-effector at waypoints (R + R_safe) and 10 linear sub-steps (paper criterion)"
        if mode == "cartesian"
        else "whole arm at waypoints and check_path sub-steps (Coal, d >= 0)"
    )
    cap = (
        f"**{mode.capitalize()} space**, paper arm. Budget {cfg['particles']} x {cfg['iterations'] + 1} = "
        f"{cfg['particles'] * (cfg['iterations'] + 1)} evaluations. {cfg['n_scenes'][mode]} scenes x "
        f"{cfg['n_seeds'][mode]} seeds for ours and the cheap peers, {cfg['n_scenes'][mode]} scenes x "
        f"{cfg['n_seeds_heavy'][mode]} seed(s) for the rows marked heavy (pyswarms raw, CMA-ES: their own "
        f"per-solution overhead makes them slow), SLSQP once per scene"
        + (" (reduced from the issue's 20 scenes x 5 seeds to fit ~10 min)" if cfg["reduced"][mode] else "")
        + f". Fitness = the planner's default fitness (penalty 'graded': minmod + minacc + the paper's "
        f"binary count + penetration depth, + {'reach' if mode == 'cartesian' else 'joint limits'}) "
        f"[{unit}] of the final trajectory, median "
        f"[IQR]. Collision-free: {crit}. Ratio: per run, fitness / SLSQP fitness on the same scene, median "
        f"and best, over the {n_ok_ref}/{n_ref} scenes where SLSQP meets its waypoint constraints. Wall time: the "
        f"optimizer call only."
    )
    head = [
        "method",
        "runs",
        "median fitness [IQR]",
        "collision-free",
        "median wall [s]",
        "evals",
        "ratio to SLSQP (median / best)",
    ]
    body = []
    for r in rows:
        heavy = METHODS[r["label"]][3].get("heavy")
        name = r["label"] + (" (heavy)" if heavy else "")
        if "f_med" not in r:
            body.append([name, r["n"], f"all {r['errors']} runs failed", "-", "-", "-", "-"])
            continue
        err = f" ({r['errors']} errors)" if r["errors"] else ""
        body.append(
            [
                name,
                f"{r['n']}{err}",
                f"{C.fmt(r['f_med'], '.4g')} [{C.fmt(r['f_q1'], '.4g')}, {C.fmt(r['f_q3'], '.4g')}]",
                f"{r['free']}/{r['n'] - r['errors']}",
                C.fmt(r["time"], ".3g"),
                r["evals"],
                f"{C.fmt(r['ratio'], '.3g')} / {C.fmt(r['ratio_best'], '.3g')}",
            ]
        )
    return cap + "\n\n" + C.table(head, body)


def plot(all_rows, path):
    import matplotlib.pyplot as plt

    modes = list(all_rows)
    fig, axes = plt.subplots(1, len(modes), figsize=(7 * len(modes), 7), squeeze=False)
    for ax, mode in zip(axes[0], modes):
        rows = [r for r in all_rows[mode] if "ratios" in r and r["ratios"].size]
        ax.set_title(f"{mode} space, paper arm")
        if not rows:
            ax.text(0.5, 0.5, "no scene where SLSQP met its constraints", ha="center", transform=ax.transAxes)
            continue
        ax.boxplot([r["ratios"] for r in rows], orientation="horizontal", tick_labels=[r["label"] for r in rows])
        ax.set_xscale("log")
        ax.axvline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("fitness / SLSQP fitness (same scene)")
        ax.invert_yaxis()
        ax.tick_params(axis="y", labelsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--jobs", type=int, default=2, help="worker processes (the machine has 2 cores)")
    p.add_argument("--modes", nargs="+", default=["cartesian", "joint"], choices=["cartesian", "joint"])
    p.add_argument(
        "--methods",
        nargs="+",
        default=None,
        metavar="WORD",
        help="run only the methods whose label contains one of these words (the SLSQP reference always)",
    )
    args = p.parse_args(argv)
    if args.quick:
        cfg = dict(
            particles=20,
            iterations=30,
            slsqp_maxiter=150,
            n_scenes=dict(cartesian=2, joint=1),
            n_seeds=dict(cartesian=1, joint=1),
            n_seeds_heavy=dict(cartesian=1, joint=1),
        )
    else:
        cfg = dict(
            particles=100,
            iterations=200,
            slsqp_maxiter=500,
            n_scenes=dict(cartesian=20, joint=5),
            n_seeds=dict(cartesian=5, joint=2),
            n_seeds_heavy=dict(cartesian=1, joint=1),
        )
    cfg["reduced"] = {
        m: not args.quick and (cfg["n_scenes"][m] < 20 or cfg["n_seeds_heavy"][m] < 5) for m in ("cartesian", "joint")
    }
    t0 = time.perf_counter()
    robot, _, mpg = C.learned(ROBOT)
    n_max = max(cfg["n_scenes"][m] for m in args.modes)
    scenes = C.make_scenes(robot, mpg, n_max, args.seed)
    CFG.update(cfg, scenes={m: scenes[: cfg["n_scenes"][m]] for m in ("cartesian", "joint")})
    tasks = []
    for m in args.modes:
        tasks += _tasks(m, cfg["n_scenes"][m], cfg["n_seeds"][m], cfg["n_seeds_heavy"][m])
    if args.methods:
        tasks = [t for t in tasks if t[1] == REFERENCE or any(w in t[1] for w in args.methods)]
    # Longest first, so that the pool does not end on one slow task.
    weight = {"cma": 5, "slsqp": 4, "pyswarms": 2, "pso": 1, "gaussian": 1, "hybrid": 1}
    tasks.sort(
        key=lambda t: (
            -(weight[METHODS[t[1]][0]] * (3 if METHODS[t[1]][1] == "raw" else 1) * (10 if t[0] == "joint" else 1))
        )
    )
    print(f"{len(tasks)} runs on {args.jobs} worker(s)...", flush=True)
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as ex:
            results = list(ex.map(run_task, tasks, chunksize=1))
    else:
        results = [run_task(t) for t in tasks]
    for r in results:
        if "error" in r:
            print(f"error: {r['mode']} {r['method']} scene {r['scene']} seed {r['seed']}: {r['error']}")

    text = [C.header("Optimizers on the LfD-PSO fitness (bench_optimizers)", args.quick)]
    text.append(
        f"Scenes: query uniform in the paper grid box (x 12-16 cm, y and z -4..4 cm), 1-2 spheres of "
        f"radius 2-4 cm centred on the LfD end-effector path (within 0.25 r), clear of start and goal; "
        f"scene i is drawn from default_rng([{args.seed}, i]). {args.jobs} runs in parallel on the 2 "
        f"shared cores, so wall times include contention.\n"
    )
    all_rows = {}
    for m in args.modes:
        rows, n_ok, n_ref = summarize(results, m)
        all_rows[m] = rows
        text.append(render(rows, m, n_ok, n_ref, cfg) + "\n")
    text.append(f"Total benchmark time {time.perf_counter() - t0:.0f} s.")
    md = "\n".join(text)
    print(md)
    out = C.write(args.out, "bench_optimizers", md)
    plot(all_rows, out.with_suffix(".png"))
    conv = out.with_name("bench_optimizers_convergence.png")
    plot_convergence({m: convergence(m) for m in args.modes}, conv)
    print(f"wrote {out}, {out.with_suffix('.png')} and {conv}")


if __name__ == "__main__":
    main()
