"""What a plan achieved, in words: the result lines of ``lfdpso-pin plan``.

Private module: the public face is :func:`lfdpso_pin.cli.summary`.
"""

from __future__ import annotations


def summary(plan) -> str:
    """What a plan achieved, in words: success, what is clear (end effector, whole arm, sub-steps), the fitness, time.

    The first line is the verdict: ``SUCCESS`` or ``FAILED`` with what failed (the goal's gap, the
    contact); the second what is clear; a Cartesian plan (the paper's criterion: the end-effector point)
    whose arm still touches an obstacle says so and points to ``--space joint``.
    """
    r = plan.report
    ee = (
        "clear"
        if r.get("ee_collision_free")
        else (
            f"NOT clear ({r.get('ee_colliding_waypoints', 0)} waypoints within R+R_safe, "
            f"{r.get('ee_substeps_in_contact', 0)} segments touching between waypoints)"
        )
    )
    parts = [f"end effector {ee}"] if "ee_collision_free" in r else []
    if "arm_collision_free" in r:
        if r["arm_collision_free"]:
            parts.append("whole arm clear at every waypoint and sub-step")
        else:
            parts.append(
                f"whole arm NOT clear: {r['arm_colliding_waypoints']} of {len(plan.t)} waypoints and "
                f"{r['arm_colliding_substeps']} sub-steps in contact (min distance "
                f"{1000 * r['arm_min_distance_m']:.1f} mm)"
            )
    elif r.get("space") == "cartesian":
        parts.append("whole arm not checked (the robot has no collision geometry)")
    verdict = ("collision-free: " if plan.collision_free else "NOT collision-free: ") + "; ".join(parts)
    if r.get("space") == "cartesian" and r.get("ee_collision_free") and r.get("arm_collision_free") is False:
        verdict += (
            ". The paper's Cartesian method checks the end-effector point only: plan with --space joint "
            "to move the whole arm around the obstacles"
        )
    if (
        r.get("arm_collision_free") is False
        and not r.get("arm_colliding_waypoints")
        and r.get("arm_colliding_substeps")
    ):
        # Every waypoint is clear: the arm touches only between them, where the optimizer does not look.
        verdict += (
            f". The arm touches only between waypoints: more waypoints would help (a model fitted with "
            f"'lfdpso-pin fit --samples auto', or --samples {3 * len(plan.t)} instead of {len(plan.t)})"
        )
    goal = r.get("goal", {})
    if plan.success:
        tol = f"{1000 * r['position_tol']:.3g} mm" + (
            f", {r['orientation_tol']:.3g} rad" if r.get("goal_orientation_error_rad") is not None else ""
        )
        # In Cartesian space success is the paper's criterion (the end-effector point), not the arm's.
        clear = "whole arm clear" if r.get("space") == "joint" else "end effector clear (the paper's criterion)"
        head = f"SUCCESS: reached the {goal.get('type', 'goal')} goal within {tol}, {clear}"
    else:
        head = "FAILED: " + "; ".join(plan.failures)
    lines = [head, verdict + "."]
    if "paper_fitness_initial" in r:
        f0, f1 = r["paper_fitness_initial"], r["paper_fitness_final"]
        if abs(f0 - f1) <= 1e-9 * abs(f0):
            ratio = "unchanged"
        elif f1 < f0:
            ratio = f"{f0 / max(f1, 1e-12):.1f}x lower"
        else:  # the paper's eq. (14) is not what a graded or joint-space plan minimized: it can rise
            ratio = f"{f1 / max(f0, 1e-12):.1f}x higher"
        lines.append(
            f"eq. (14) fitness (the paper's, cm) {f0:.2f} -> {f1:.2f} ({ratio}); "
            f"optimized fitness {r['fitness_initial']:.4g} -> {r['fitness_final']:.4g}"
        )
    else:
        lines.append(f"optimized fitness {r['fitness_initial']:.4g} -> {r['fitness_final']:.4g}")
    stage = {
        "lfd": "the LfD trajectory itself (already clear)",
        "swarm": "the swarm",
        "polish": "the gradient polish",
    }.get(r.get("result_stage"), str(r.get("result_stage")))
    dp, dr = r.get("goal_position_error_m", r["goal_error_m"]), r.get("goal_orientation_error_rad")
    gap = f"goal error {1000 * dp:.3g} mm" + ("" if dr is None else f", {dr:.3g} rad")
    lines.append(f"result from {stage}; {gap}; {r['wall_time_s']:.2f} s")
    return "\n".join(lines)
