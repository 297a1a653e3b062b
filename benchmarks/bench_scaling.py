"""How LfD-PSO plan time scales: particles, iterations, waypoints, obstacles, robot DOF.

One sweep per factor. "swarm" is the paper's algorithm (``polish=False``, PSO 100 x 200, RBF, graded);
"hybrid" is the planner default (PSO 20 x 10, then the L-BFGS-B polish); the waypoint and obstacle sweeps
run both:

* particles S and iterations I (cost ~ S x (I + 1) evaluations), paper arm, Cartesian and joint space;
* waypoints N: demonstrations rebuilt with N samples over the same T = 0.5 s (``make_demonstrations(n=N)``)
  and a new MPG fitted for each N, same query and spheres; paper arm, both spaces;
* obstacles: 1..10 spheres of radius 1-2.5 cm on the LfD path (smaller than the other benchmarks'
  2-4 cm so that 10 fit on the paper arm's path clear of start and goal); paper arm, both spaces;
* robot DOF: paper arm (3), UR5 (6), Panda (7), joint space, whole-arm distances; each robot on its own
  scene (``harness.make_scene``), so this mixes DOF with link count and geometry.

Plan time is ``plan.report.timing.wall_time_s`` (prediction, swarm and the final checks), the median of
``--repeats`` seeds. The exponent is the slope of ``np.polyfit(log x, log t, 1)``.

Usage::

    python benchmarks/bench_scaling.py [--quick] [--out results/bench] [--repeats 3]

Writes ``bench_scaling.md`` and ``bench_scaling.png`` (log-log subplots with the fitted exponents).
"""

from __future__ import annotations

import time
import warnings

import harness as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from lfdpso_pin import LfdPsoPlanner
from lfdpso_pin.errors import ExtrapolationWarning

ROBOT = "paper-arm"


def plan_time(robot, mpg, query, obstacles, r_safe, space, repeats, **kw) -> tuple[float, float]:
    """Median (wall, optimizer) seconds of ``repeats`` plans with seeds 0..repeats-1."""
    planner = LfdPsoPlanner(robot, mpg, obstacles, space=space, r_safe=r_safe, **kw)
    wall, opt = [], []
    for s in range(repeats):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            plan = planner.plan(query, seed=s)
        wall.append(plan.report.timing.wall_time_s)
        opt.append(plan.report.timing.optimizer_time_s)
    return float(np.median(wall)), float(np.median(opt))


def exponent(x, t) -> float:
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(t, float)), 1)[0])


def main(argv=None):
    p = C.parser(__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=None, help="seeds per point (default 3, quick 1)")
    p.add_argument(
        "--sweeps",
        nargs="+",
        default=["particles", "iterations", "waypoints", "obstacles", "DOF"],
        choices=["particles", "iterations", "waypoints", "obstacles", "DOF"],
        help="which sweeps to run",
    )
    args = p.parse_args(argv)
    q = args.quick
    reps = args.repeats or (1 if q else 3)
    base = dict(particles=20, iterations=20, polish=False) if q else dict(particles=100, iterations=200, polish=False)
    planners = {"swarm": base, "hybrid": {}}  # hybrid: the planner defaults
    sweeps_x = dict(
        particles=[10, 20, 40] if q else [25, 50, 100, 200, 400],
        iterations=[10, 20, 40] if q else [25, 50, 100, 200, 400],
        waypoints=[25, 50, 100] if q else [25, 50, 100, 200],
        obstacles=[1, 2, 4] if q else [1, 2, 4, 6, 8, 10],
    )
    robots = ["paper-arm", "ur5", "panda"]
    t_start = time.perf_counter()
    robot, _, mpg = C.learned(ROBOT)
    sc = C.make_scene(robot, mpg, np.random.default_rng([args.seed, 0]), n_spheres=2)
    results = []  # dicts: sweep, space, x, wall, opt

    def record(sweep, space, x, wall_opt):
        results.append(dict(sweep=sweep, space=space, x=x, wall=wall_opt[0], opt=wall_opt[1]))
        print(f"  {sweep:10s} {space:9s} x={x:<5} wall {wall_opt[0]:.3g} s (optimizer {wall_opt[1]:.3g} s)", flush=True)

    for space in ("cartesian", "joint") if "particles" in args.sweeps else ():
        for S in sweeps_x["particles"]:
            record(
                "particles",
                f"{space} swarm",
                S,
                plan_time(robot, mpg, sc.query, sc.obstacles, sc.r_safe, space, reps, **dict(base, particles=S)),
            )
        for it in sweeps_x["iterations"] if "iterations" in args.sweeps else ():
            record(
                "iterations",
                f"{space} swarm",
                it,
                plan_time(robot, mpg, sc.query, sc.obstacles, sc.r_safe, space, reps, **dict(base, iterations=it)),
            )
    for N in sweeps_x["waypoints"] if "waypoints" in args.sweeps else ():
        robot_n, _, mpg_n = C.learned(ROBOT, n=N)
        for space in ("cartesian", "joint"):
            for label, kw in planners.items():
                record(
                    "waypoints",
                    f"{space} {label}",
                    N,
                    plan_time(robot_n, mpg_n, sc.query, sc.obstacles, sc.r_safe, space, reps, **kw),
                )
    for k in sweeps_x["obstacles"] if "obstacles" in args.sweeps else ():
        sk = C.make_scene(robot, mpg, np.random.default_rng([args.seed, 100 + k]), n_spheres=k, radius=(0.01, 0.025))
        for space in ("cartesian", "joint"):
            for label, kw in planners.items():
                record(
                    "obstacles",
                    f"{space} {label}",
                    k,
                    plan_time(robot, mpg, sk.query, sk.obstacles, sk.r_safe, space, reps, **kw),
                )
    dof_reps = 1 if q else 2
    for name in robots if "DOF" in args.sweeps else ():
        rb, _, mp = C.learned(name)
        s = C.make_scene(rb, mp, np.random.default_rng([args.seed, 0]), n_spheres=2)
        record(
            "DOF", "joint swarm", rb.nq, plan_time(rb, mp, s.query, s.obstacles, s.r_safe, "joint", dof_reps, **base)
        )

    # ---------------------------------------------------------------- table and figure
    sweeps = [sw for sw in ["particles", "iterations", "waypoints", "obstacles", "DOF"] if sw in args.sweeps]
    xlabel = dict(
        particles="particles S",
        iterations="iterations I",
        waypoints="waypoints N",
        obstacles="spheres",
        DOF="robot DOF (paper arm 3, UR5 6, Panda 7)",
    )
    rows = []
    fits = {}
    labels = [f"{sp} {pl}" for sp in ("cartesian", "joint") for pl in ("swarm", "hybrid")]
    for sw in sweeps:
        for space in labels:
            rs = [r for r in results if r["sweep"] == sw and r["space"] == space]
            if len(rs) < 2:
                continue
            x = [r["x"] for r in rs]
            wall = [r["wall"] for r in rs]
            e, e_opt = exponent(x, wall), exponent(x, [r["opt"] for r in rs])
            fits[(sw, space)] = (x, wall, e)
            rows.append(
                [
                    sw,
                    space,
                    ", ".join(str(v) for v in x),
                    ", ".join(C.fmt(v, ".3g") for v in wall),
                    C.fmt(e, ".2f"),
                    C.fmt(e_opt, ".2f"),
                ]
            )
    cap = (
        f"Paper arm unless noted; sphere scene drawn from default_rng([{args.seed}, 0]) (2 spheres r 2-4 cm) "
        f"except the obstacle sweep (r 1-2.5 cm); swarm = {base['particles']} particles x "
        f"{base['iterations']} iterations without polish, hybrid = the planner default; N = 50, RBF, graded. "
        f"Plan time = report wall_time_s, median of "
        f"{reps} seed(s) ({dof_reps} for the DOF sweep). Exponent = slope of log(time) on log(x) "
        f"(np.polyfit); 'optimizer' = the same for the swarm call alone. Runs are sequential on a shared "
        f"2-core machine: timings are noisy."
    )
    head = ["sweep", "space, planner", "x", "plan time [s]", "exponent (plan)", "exponent (optimizer)"]
    md = "\n".join(
        [
            C.header("Scaling of the LfD-PSO plan time (bench_scaling)", q),
            cap,
            "",
            C.table(head, rows),
            "",
            f"Total benchmark time {time.perf_counter() - t_start:.0f} s.",
        ]
    )
    print(md)
    out = C.write(args.out, "bench_scaling", md)

    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(1, len(sweeps), figsize=(4.0 * len(sweeps), 3.8))
    for ax, sw in zip(axes, sweeps):
        for space, mk in zip(labels, ("o", "^", "s", "D")):
            if (sw, space) not in fits:
                continue
            x, t, e = fits[(sw, space)]
            (line,) = ax.loglog(x, t, mk, label=f"{space} plan: t ~ x^{e:.2f}")
            xs = np.geomspace(min(x), max(x), 50)
            c = np.polyfit(np.log(x), np.log(t), 1)
            ax.loglog(xs, np.exp(np.polyval(c, np.log(xs))), "-", color=line.get_color(), lw=0.8)
            t_opt = [r["opt"] for r in results if r["sweep"] == sw and r["space"] == space]
            c = np.polyfit(np.log(x), np.log(t_opt), 1)
            ax.loglog(x, t_opt, mk, mfc="none", color=line.get_color(), label=f"{space} optimizer: x^{c[0]:.2f}")
            ax.loglog(xs, np.exp(np.polyval(c, np.log(xs))), "--", color=line.get_color(), lw=0.8)
        xs_all = sorted({r["x"] for r in results if r["sweep"] == sw})
        ax.set_xticks(xs_all)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(xlabel[sw])
        ax.set_ylabel("time [s]")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    fig.suptitle("LfD-PSO plan time scaling (log-log; filled: whole plan, hollow/dashed: swarm call only)")
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    plt.close(fig)
    print(f"wrote {out} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
