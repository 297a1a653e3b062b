"""The paper's experiment (section 3): learn MPG from 75 demonstrations, plan for (12, -4, 4) cm
around the two spheres, compare the swarms, penalties and parameterizations, and write Fig. 4-7.

Run ``python demos/paper.py --out results/paper`` (or ``lfdpso-pin demo paper``; ``make demo``).
Writes ``plan.npz`` (the paper's Cartesian method with our swarm), ``plan_joint.npz`` (the
whole-arm joint-space plan), ``plan_hybrid.npz`` (the planner's default: swarm + gradient
polish), Fig. 4-7 as PNG, ``scene.html`` / ``scene_cartesian.html``
(MeshCat pages), ``table.md`` and ``summary.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations
from lfdpso_pin.paper import (
    HYBRID_RUN,
    JOINT_RUN,
    PAPER_FITNESS,
    PAPER_OBSTACLES,
    PAPER_QUERY,
    SWARM_RUN,
    paper_runs,
    save_results,
)
from lfdpso_pin.plot import save_paper_figures


def row(label: str, plan) -> dict:
    r = plan.report
    return {
        "run": label,
        "eq14_initial_cm": r.fitness.paper_initial,
        "eq14_final_cm": r.fitness.paper_final,
        "reduction": r.fitness.paper_initial / max(r.fitness.paper_final, 1e-12),
        "optimized_initial": r.fitness.initial,
        "optimized_final": r.fitness.final,
        "ee_colliding_lfd": r.ee.colliding_waypoints_lfd,
        "ee_colliding": r.ee.colliding_waypoints,
        "ee_free_substeps": r.ee.collision_free,
        "arm_colliding_lfd": getattr(r.arm, "colliding_waypoints_lfd", None),  # None: no link geometry
        "arm_colliding": getattr(r.arm, "colliding_waypoints", None),
        "arm_free": getattr(r.arm, "collision_free", None),
        "goal_error_mm": r.goal.error_m * 1000,
        "wall_s": r.timing.wall_time_s,
    }


def markdown_table(rows: list[dict]) -> str:
    """The full table (table.md). Every fitness column says which fitness it is."""
    head = (
        "| run | eq. (14) before [cm] | eq. (14) after [cm] | eq. (14) reduction "
        "| optimized fitness before -> after (the run's own terms) "
        "| EE waypoints in R+R_safe (LfD -> plan) | EE clear incl. 10 sub-steps | arm waypoints in contact "
        "| whole arm clear incl. sub-steps | goal error [mm] | wall [s] |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['eq14_initial_cm']:.2f} | {r['eq14_final_cm']:.2f} | {r['reduction']:.1f}x "
            f"| {r['optimized_initial']:.1f} -> {r['optimized_final']:.1f} "
            f"| {r['ee_colliding_lfd']} -> {r['ee_colliding']} | {'yes' if r['ee_free_substeps'] else 'no'} "
            f"| {r['arm_colliding_lfd']} -> {r['arm_colliding']} | {'yes' if r['arm_free'] else 'no'} "
            f"| {r['goal_error_mm']:.3f} | {r['wall_s']:.2f} |"
        )
    return "\n".join(lines)


def terminal_table(rows: list[dict]) -> str:
    """A table that fits an 100-column terminal: the paper's eq. (14) and what is clear."""
    w = max(len(r["run"]) for r in rows)
    lines = [f"{'run':<{w}}  eq.(14) before -> after [cm]  reduction  EE clear  arm clear  wall [s]"]
    for r in rows:
        lines.append(
            f"{r['run']:<{w}}  {r['eq14_initial_cm']:>9.2f} -> {r['eq14_final_cm']:>9.2f}    "
            f"{r['reduction']:>7.1f}x  {'yes' if r['ee_free_substeps'] else 'no':>8}  "
            f"{'yes' if r['arm_free'] else 'no':>9}  {r['wall_s']:>8.2f}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="demos/paper.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    p.add_argument("--particles", type=int, default=100, help="swarm size (default 100, the paper's)")
    p.add_argument("--iterations", type=int, default=200, help="swarm iterations (default 200, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="seed of every run (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--no-html", action="store_true", help="skip the MeshCat pages")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    robot = load_robot("paper-arm")
    t0 = time.perf_counter()
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    t_learn = time.perf_counter() - t0
    print(f"learned MPG from {len(demos)} demonstrations in {t_learn:.2f} s")

    plans, rows = {}, []
    for label, kwargs in paper_runs(args.particles, args.iterations).items():
        planner = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES, **kwargs)
        plans[label] = planner.plan(PAPER_QUERY, seed=args.seed, progress=False if args.no_progress else label)
        rows.append(row(label, plans[label]))
    # Fig. 4-7 show the paper's method (the swarm, so that Fig. 7 has its iterations).
    default = plans[SWARM_RUN]
    default.save(out / "plan.npz")
    plans[JOINT_RUN].save(out / "plan_joint.npz")
    plans[HYBRID_RUN].save(out / "plan_hybrid.npz")
    figs = save_paper_figures(default, out, others={k: v for k, v in plans.items() if k != SWARM_RUN})
    table = markdown_table(rows)
    paper_line = (
        f"The paper (section 3.2): eq. (14) fitness {PAPER_FITNESS[0]} -> {PAPER_FITNESS[1]} "
        f"({PAPER_FITNESS[0] / PAPER_FITNESS[1]:.1f}x), end-effector point only. eq. (14) is the "
        "paper's measure (binary delta, cm, on the end-effector path) for every row; 'own fitness' is "
        "what each run optimized (the graded runs add the penetration depth; the joint-space run "
        "measures the modification in rad and the penetration of every link)."
    )
    save_results(
        out, table + "\n\n" + paper_line + "\n", {"rows": rows, "paper_fitness": PAPER_FITNESS, "learn_time_s": t_learn}
    )
    print()
    print(terminal_table(rows))
    print()
    print(paper_line)
    print(f"full table: {out / 'table.md'}")
    if not args.no_html:
        # The whole-arm plan: the arm itself moves around the obstacles. The paper's Cartesian
        # plan keeps only the end effector clear, so its forearm sweeps through.
        print(f"wrote {plans[JOINT_RUN].to_html(out / 'scene.html')}")
        print(f"wrote {default.to_html(out / 'scene_cartesian.html')}")
    print(f"wrote {', '.join(str(f) for f in figs)}, {out / 'plan.npz'}, {out / 'plan_joint.npz'}, {out / 'table.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
