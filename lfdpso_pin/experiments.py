"""The paper's experiment (section 3) and the whole-arm Panda demo, as used by ``lfdpso-pin demo``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .swarm import PSO, GaussianSwarm

__all__ = ["paper_experiment", "panda_experiment", "paper_runs", "PAPER_QUERY", "PAPER_OBSTACLES",
           "PAPER_FITNESS"]

PAPER_QUERY = np.array([0.12, -0.04, 0.04])
#: Section 3.1: spheres at (15, -1, -5) cm, r 4 cm, and (10, -2, -14) cm, r 2 cm.
PAPER_OBSTACLES = np.array([[0.15, -0.01, -0.05, 0.04], [0.10, -0.02, -0.14, 0.02]])
#: The paper's fitness before and after adaptation (section 3.2), in its cm units.
PAPER_FITNESS = (7935.99, 299.92)


def paper_runs(particles: int = 100, iterations: int = 200) -> dict:
    """The configurations compared by the paper experiment: label -> planner keyword arguments.

    All use the paper's weights, R_safe = 0.1 cm and fitness in cm. ``paper`` is Algorithm 1
    literally (no inertia, raw waypoints, binary penalty, initial particles N(0, 0.01^2) cm);
    the others add the stabilizers, the graded penalty and the smooth basis one at a time, and the
    last plans in joint space against every link.
    """
    base = dict(space="cartesian", length_unit=0.01, r_safe=0.001)
    pso = lambda **kw: PSO(particles, iterations, **kw)  # noqa: E731
    gauss = GaussianSwarm(particles, iterations)
    return {
        "paper: Algorithm 1, raw, binary": dict(base, optimizer=pso(variant="paper"), penalty="binary",
                                                  parameterization="raw", init_sigma=1e-4),
        "PSO, raw, binary": dict(base, optimizer=pso(), penalty="binary", parameterization="raw"),
        "Gaussian, raw, binary": dict(base, optimizer=gauss, penalty="binary", parameterization="raw"),
        "PSO, raw, graded": dict(base, optimizer=pso(), penalty="graded", parameterization="raw"),
        "Gaussian, raw, graded": dict(base, optimizer=gauss, penalty="graded", parameterization="raw"),
        "PSO, rbf, binary": dict(base, optimizer=pso(), penalty="binary", parameterization="rbf"),
        "PSO, rbf, graded (default)": dict(base, optimizer=pso(), penalty="graded", parameterization="rbf"),
        "Gaussian, rbf, graded": dict(base, optimizer=gauss, penalty="graded", parameterization="rbf"),
        # Beyond the paper: the modification in joint space, and every link checked with Coal.
        # Its fitness mixes rad (modification, acceleration) and cm (penetration).
        "joint space, whole arm, PSO, rbf, graded": dict(base, space="joint", optimizer=pso(), penalty="graded",
                                                        parameterization="rbf"),
    }


def _row(label: str, plan) -> dict:
    r = plan.report
    return {
        "run": label,
        "eq14_initial_cm": r["paper_fitness_initial"],
        "eq14_final_cm": r["paper_fitness_final"],
        "reduction": r["paper_fitness_initial"] / max(r["paper_fitness_final"], 1e-12),
        "optimized_initial": r["fitness_initial"],
        "optimized_final": r["fitness_final"],
        "ee_colliding_lfd": r.get("ee_colliding_waypoints_lfd"),
        "ee_colliding": r.get("ee_colliding_waypoints"),
        "ee_free_substeps": r["ee_collision_free"],
        "arm_colliding_lfd": r.get("arm_colliding_waypoints_lfd"),
        "arm_colliding": r.get("arm_colliding_waypoints"),
        "arm_free": r.get("arm_collision_free"),
        "goal_error_mm": r["goal_error_m"] * 1000,
        "wall_s": r["wall_time_s"],
    }


def _table(rows: list[dict]) -> str:
    head = ("| run | eq. (14) before [cm] | eq. (14) after [cm] | reduction | own fitness before -> after "
            "| EE waypoints in R+R_safe (LfD -> plan) | EE clear incl. 10 sub-steps | arm waypoints in contact "
            "| whole arm clear incl. sub-steps | goal error [mm] | wall [s] |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['eq14_initial_cm']:.2f} | {r['eq14_final_cm']:.2f} | {r['reduction']:.1f}x "
            f"| {r['optimized_initial']:.1f} -> {r['optimized_final']:.1f} "
            f"| {r['ee_colliding_lfd']} -> {r['ee_colliding']} | {'yes' if r['ee_free_substeps'] else 'no'} "
            f"| {r['arm_colliding_lfd']} -> {r['arm_colliding']} | {'yes' if r['arm_free'] else 'no'} "
            f"| {r['goal_error_mm']:.3f} | {r['wall_s']:.2f} |")
    return "\n".join(lines)


def paper_experiment(out="results/paper", *, particles: int = 100, iterations: int = 200, seed: int = 0,
                     progress: bool = True, html: bool = True) -> dict:
    """Reproduce section 3: learn MPG from the 75 demonstrations, plan for (12, -4, 4) cm around
    the two spheres, and print the table.

    Writes Fig. 4-7 and ``plan.npz`` of the default Cartesian plan (the paper's method),
    ``plan_joint.npz`` of the whole-arm joint-space plan, ``scene.html`` (joint-space plan) and
    ``scene_cartesian.html`` (MeshCat pages), ``table.md`` and ``summary.json``.

    Returns
    -------
    dict
        ``{"rows": [...], "plans": {label: Plan}, "paper": (7935.99, 299.92)}``.
    """
    from .demonstrations import make_demonstrations
    from .generalization import MPG
    from .planner import LfdPsoPlanner
    from .plot import save_paper_figures
    from .robot import load_robot

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = load_robot("paper-arm")
    t0 = time.perf_counter()
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    t_learn = time.perf_counter() - t0
    print(f"learned MPG from {len(demos)} demonstrations in {t_learn:.2f} s")

    plans, rows = {}, []
    for label, kwargs in paper_runs(particles, iterations).items():
        planner = LfdPsoPlanner(robot, mpg, PAPER_OBSTACLES, **kwargs)
        plan = planner.plan(PAPER_QUERY, seed=seed, progress=progress)
        plans[label] = plan
        rows.append(_row(label, plan))
    default = plans["PSO, rbf, graded (default)"]
    default.save(out / "plan.npz")
    figs = save_paper_figures(default, out, others={k: p for k, p in plans.items() if "default" not in k})
    table = _table(rows)
    paper_line = (f"The paper (section 3.2): eq. (14) fitness {PAPER_FITNESS[0]} -> {PAPER_FITNESS[1]} "
                  f"({PAPER_FITNESS[0] / PAPER_FITNESS[1]:.1f}x), end-effector point only. eq. (14) is the "
                  "paper's measure (binary delta, cm, on the end-effector path) for every row; 'own fitness' is "
                  "what each run optimized (the graded runs add the penetration depth; the joint-space run "
                  "measures the modification in rad and the penetration of every link).")
    (out / "table.md").write_text(table + "\n\n" + paper_line + "\n")
    (out / "summary.json").write_text(json.dumps({"rows": rows, "paper_fitness": PAPER_FITNESS,
                                                  "learn_time_s": t_learn}, indent=2))
    print()
    print(table)
    print()
    print(paper_line)
    joint = plans["joint space, whole arm, PSO, rbf, graded"]
    joint.save(out / "plan_joint.npz")
    if html:
        # The page shows the whole-arm plan: the arm itself moves around the obstacles. The
        # paper's Cartesian plan keeps only the end effector clear, so its forearm sweeps through.
        print(f"wrote {joint.to_html(out / 'scene.html')}")
        print(f"wrote {default.to_html(out / 'scene_cartesian.html')}")
    print(f"wrote {', '.join(str(f) for f in figs)}, {out / 'plan.npz'}, {out / 'plan_joint.npz'}, {out / 'table.md'}")
    return {"rows": rows, "plans": plans, "paper": PAPER_FITNESS}


def panda_scene(robot, mpg, query, n_spheres: int, rng, radius=(0.04, 0.08), r_safe=0.01, attempts: int = 300):
    """Spheres of random radius on the path the arm sweeps along its LfD motion, clear of start and goal.

    Each candidate is centred on the trajectory of one of the robot's link frames (chosen at
    random), at 30-70 % of that frame's arc length, plus 1 cm noise. Only spheres farther than
    ``2 r_safe`` from the whole arm at the start and at the goal are kept. (Spheres on the
    end-effector path alone are rare on the Panda: its forearm and hand at the goal lie along the
    path its end effector has just travelled.) May return fewer than ``n_spheres`` rows.
    """
    from .collision import CollisionScene, Sphere

    _, q_lfd = mpg.predict(query)
    paths = robot.frame_positions(q_lfd)  # (N, F, 3)
    arcs = np.concatenate([np.zeros((1, paths.shape[1])),
                           np.cumsum(np.linalg.norm(np.diff(paths, axis=0), axis=2), axis=0)])
    moving = np.flatnonzero(arcs[-1] > 0.05)
    spheres = []
    for _ in range(attempts):
        if len(spheres) == n_spheres or len(moving) == 0:
            break
        f = rng.choice(moving)
        s = rng.uniform(0.3, 0.7) * arcs[-1, f]
        centre = np.array([np.interp(s, arcs[:, f], paths[:, f, k]) for k in range(3)]) + rng.normal(0, 0.01, 3)
        sphere = Sphere(centre, rng.uniform(*radius))
        if CollisionScene(robot, [sphere], r_safe=r_safe).distances(q_lfd[[0, -1]]).min() > 2 * r_safe:
            spheres.append(sphere)
    return np.array([[*s.center, s.radius] for s in spheres]).reshape(-1, 4)


def panda_experiment(out="results/panda", *, particles: int = 100, iterations: int = 200, seed: int = 0,
                     progress: bool = True, html: bool = True) -> dict:
    """Whole-arm, joint-space planning on the Panda around spheres placed on the LfD path."""
    from .demonstrations import make_demonstrations
    from .generalization import MPG
    from .planner import LfdPsoPlanner
    from .plot import save_paper_figures
    from .robot import load_robot

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = load_robot("panda")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    query = np.array([0.5, -0.25, 0.45])
    obstacles = panda_scene(robot, mpg, query, 2, np.random.default_rng(seed))
    if len(obstacles) == 0:
        raise RuntimeError("no sphere fits on this LfD path clear of the start and goal")
    planner = LfdPsoPlanner(robot, mpg, obstacles, space="joint", particles=particles, iterations=iterations,
                            r_safe=0.01)
    plan = planner.plan(query, seed=seed, progress=progress)
    plan.save(out / "plan.npz")
    save_paper_figures(plan, out, unit="cm")
    r = plan.report
    print(f"Panda, joint space, {len(obstacles)} spheres: fitness {r['fitness_initial']:.4g} -> {r['fitness_final']:.4g}, "
          f"arm waypoints in collision {r['arm_colliding_waypoints_lfd']} -> {r['arm_colliding_waypoints']}, "
          f"collision_free={plan.collision_free}, {r['wall_time_s']:.2f} s")
    if html:
        print(f"wrote {plan.to_html(out / 'scene.html')}")
    return {"plan": plan}
