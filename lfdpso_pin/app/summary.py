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
    e, arm, space = r.ee, r.arm, r.planner.space
    ee = (
        "clear"
        if e is not None and e.collision_free
        else (
            f"NOT clear ({(e and e.colliding_waypoints) or 0} waypoints within R+R_safe, "
            f"{(e and e.substeps_in_contact) or 0} segments touching between waypoints)"
        )
    )
    parts = [f"end effector {ee}"] if e is not None else []
    if arm is not None:
        if arm.collision_free:
            parts.append("whole arm clear at every waypoint and sub-step")
        else:
            parts.append(
                f"whole arm NOT clear: {arm.colliding_waypoints} of {len(plan.t)} waypoints and "
                f"{arm.colliding_substeps} sub-steps in contact (min distance "
                f"{1000 * arm.min_distance_m:.1f} mm)"
            )
    elif space == "cartesian":
        parts.append("whole arm not checked (the robot has no collision geometry)")
    if r.self_collision is not None:
        parts.append(_self_part(r.self_collision))
    verdict = ("collision-free: " if plan.collision_free else "NOT collision-free: ") + "; ".join(parts)
    if space == "cartesian" and e is not None and e.collision_free and arm is not None and arm.collision_free is False:
        verdict += (
            ". The paper's Cartesian method checks the end-effector point only: plan with --space joint "
            "to move the whole arm around the obstacles"
        )
    if arm is not None and arm.collision_free is False and not arm.colliding_waypoints and arm.colliding_substeps:
        # Every waypoint is clear: the arm touches only between them, where the optimizer does not look.
        verdict += (
            f". The arm touches only between waypoints: more waypoints would help (a model fitted with "
            f"'lfdpso-pin fit --samples auto', or --samples {3 * len(plan.t)} instead of {len(plan.t)})"
        )
    goal = r.goal.target or {}
    if plan.success:
        tol = f"{1000 * r.goal.position_tol:.3g} mm" + (
            f", {r.goal.orientation_tol:.3g} rad" if r.goal.orientation_error_rad is not None else ""
        )
        # In Cartesian space success is the paper's criterion (the end-effector point), not the arm's.
        clear = "whole arm clear" if space == "joint" else "end effector clear (the paper's criterion)"
        head = f"SUCCESS: reached the {goal.get('type', 'goal')} goal within {tol}, {clear}"
    else:
        head = "FAILED: " + "; ".join(plan.failures)
    lines = [head, verdict + "."]
    fit = r.fitness
    if fit.paper_initial is not None:
        f0, f1 = fit.paper_initial, fit.paper_final
        if abs(f0 - f1) <= 1e-9 * abs(f0):
            ratio = "unchanged"
        elif f1 < f0:
            ratio = f"{f0 / max(f1, 1e-12):.1f}x lower"
        else:  # the paper's eq. (14) is not what a graded or joint-space plan minimized: it can rise
            ratio = f"{f1 / max(f0, 1e-12):.1f}x higher"
        lines.append(
            f"eq. (14) fitness (the paper's, cm) {f0:.2f} -> {f1:.2f} ({ratio}); "
            f"optimized fitness {fit.initial:.4g} -> {fit.final:.4g}"
        )
    else:
        lines.append(f"optimized fitness {fit.initial:.4g} -> {fit.final:.4g}")
    stage = {
        "lfd": "the LfD trajectory itself (already clear)",
        "swarm": "the swarm",
        "polish": "the gradient polish",
    }.get(r.result_stage, str(r.result_stage))
    dp, dr = r.goal.position_error_m, r.goal.orientation_error_rad
    dp = r.goal.error_m if dp is None else dp  # a plan file from before goals were checked
    gap = f"goal error {1000 * dp:.3g} mm" + ("" if dr is None else f", {dr:.3g} rad")
    lines.append(f"result from {stage}; {gap}; {r.timing.wall_time_s:.2f} s")
    tm = r.motion
    if tm:
        fv, fa = max(tm["peak_velocity_fraction"].values()), max(tm["peak_acceleration_fraction"].values())
        how = {"lfd": "the demonstrations' timing", "dmp": "retimed (uniform slow-down)", "toppra": "retimed (TOPP-RA)"}
        lines.append(
            f"motion {tm['duration_s']:.3g} s, {how.get(tm['method'], tm['method'])}: peak velocity {100 * fv:.0f} %, "
            f"peak acceleration {100 * fa:.0f} % of the robot's limits"
            + (
                f" (accelerations defaulted for {', '.join(tm['acceleration_defaulted'])})"
                if tm["acceleration_defaulted"]
                else ""
            )
        )
    if r.goal.ik and r.goal.ik.get("method") == "ik":
        lines.append(_ik_line(r.goal.ik))
    return "\n".join(lines)


def _ik_line(ik: dict) -> str:
    """The goal IK in words: the solver, the solutions by branch, which one was taken, its CPU time."""
    by_branch = ik.get("solutions_by_branch") or {}
    tested = f", {ik.get('clear_solutions', 0)} of {ik['clear_tests']} tested clear" if "clear_tests" in ik else ""
    descent = f", then the descent out of contact ({ik['repelled']} tried)" if ik.get("repelled") else ""
    return (
        f"goal IK: {ik.get('solver', '?')}, {ik.get('solutions', 0)} solutions on {len(by_branch)} branches{tested}; "
        f"took {ik.get('branch', '?')} ({ik.get('start_distance_rad', float('nan')):.3g} rad from the start){descent}; "
        f"{1000 * ik.get('ik_cpu_time_s', 0.0):.3g} ms CPU of IK, {1000 * ik.get('cpu_time_s', 0.0):.3g} ms in all"
    )


def _self_part(own) -> str:
    """The arm against itself, in words: its minimum distance and pair, or where it collides; without an SRDF,
    how many link pairs in contact at the home posture are not checked."""
    a, b = own.closest_pair or ("?", "?")
    if own.collision_free:
        text = f"no self-collision (min self-distance {1000 * own.min_distance_m:.1f} mm, {a}-{b})"
    else:
        text = (
            f"SELF-COLLISION between {a} and {b}: {own.colliding_waypoints} waypoints and "
            f"{own.colliding_substeps} sub-steps"
        )
    if own.pairs_source == "reference configuration" and own.disabled_at_reference:
        n = len(own.disabled_at_reference)
        text += f" (no SRDF: {n} link pairs in contact at the home posture are not checked)"
    return text
