"""The planner's verdicts and reports: the exact checks of a plan, its goal errors, its ``report``, the :class:`Plan`.

Private: a mixin of :class:`~lfdpso_pin.planner.LfdPsoPlanner` (its methods are the planner's), split
from ``planner.py`` by concern.
"""

from __future__ import annotations

import numpy as np

from ..optimize.fitness import SphereObstacles, paper_fitness
from ..world.collision import interpolate_path
from ..world.obstacles import obstacle_to_dict
from .plans import Plan

#: Sub-steps between waypoints for the end-effector (Cartesian) clearance check.
CARTESIAN_SUBSTEPS = 10


class PlanReports:
    """Mixin of :class:`~lfdpso_pin.planner.LfdPsoPlanner`: the exact verdicts, the report and the Plan of a result."""

    def _clear(self, plan) -> bool:
        """The verdict this space optimizes: the whole arm in joint space, the end-effector path (the
        paper's criterion, eq. 13 and sub-steps) in Cartesian space."""
        return bool(plan.collision_free if self.space == "joint" else plan.report["ee_collision_free"])

    def _lfd_clear(self, prob) -> bool:
        """No obstacle penalty at the LfD waypoints, and the exact checks (sub-steps) pass."""
        if not self.obstacles:
            return True
        zero = np.zeros_like(prob.P_lfd)[None]
        parts = prob.fitness.breakdown(prob.P_lfd[None], zero)
        if parts.get("obsavo", np.zeros(1))[0] != 0.0:
            return False
        if len(self._spheres) and self._ee_report(prob.ee_lfd, prob.ee_lfd)["ee_collision_free"] is False:
            return False
        return self.scene is None or bool(self._lfd_check(prob)["collision_free"])

    def _lfd_check(self, prob) -> dict:
        """The exact check of the LfD path, once per plan: the LfD test, and every report, reuse it."""
        if prob.lfd_check is None:
            prob.lfd_check = self.scene.check_path(prob.q_lfd)
        return prob.lfd_check

    def _finish(self, prob, P_mod, res, opt, t_start) -> Plan:
        """Joint trajectory, checks and report of the chosen modification."""
        robot, q_lfd, ee_lfd, P_lfd = self.robot, prob.q_lfd, prob.ee_lfd, prob.P_lfd
        P = P_lfd + P_mod
        if self.space == "cartesian":
            q = np.empty_like(q_lfd)
            q[0], q[-1] = q_lfd[0], q_lfd[-1]  # the goal configuration stays that of the LfD
            # An adapted waypoint may leave the workspace: keep the closest configuration and report
            # its error, so that every check below is made on what the arm really does (FK of q).
            if np.any(P_mod):
                q[1:-1], ik_err = robot.ik_path(P[1:-1], q_lfd[0], strict=False, guesses=q_lfd[1:-1])
            else:
                q[1:-1], ik_err = q_lfd[1:-1], np.zeros(0)
        else:
            q = np.clip(P, robot.lower, robot.upper)
            ik_err = np.zeros(0)
        ee = robot.fk_batch(q)
        if self.scene is None:
            arm_lfd = None
        elif prob.lfd_check is not None or np.array_equal(q, q_lfd):
            arm_lfd = self._lfd_check(prob)
        else:
            # All the report reads of the LfD's check: its whole check costs 0.3-0.5 s on a
            # MotionBenchMaker scene (an LfD deep in a shelf), its waypoints 10 ms.
            arm_lfd = dict(colliding_waypoints=self.scene.clearance(q_lfd) < 0.0)
        report = self._report(prob.fitness, P_lfd, P, P_mod, q_lfd, q, ee_lfd, ee, prob.query, res, opt, arm_lfd)
        # The fitness of what the arm really does: in Cartesian space IK may not follow P exactly.
        P_exec = ee if self.space == "cartesian" else q
        executed = prob.fitness.breakdown(P_exec[None], (P_exec - P_lfd)[None])
        report["terms_executed"] = {k: float(v[0]) for k, v in executed.items()}
        report["fitness_executed"] = float(sum(report["terms_executed"].values()))
        if self.space == "cartesian":
            report["ik_max_error_m"] = float(ik_err.max(initial=0.0))
        report.update(self._goal_report(prob, q))
        clear = report["collision_free"] if self.space == "joint" else report["ee_collision_free"]
        report["success"] = bool(clear and report.pop("_goal_reached"))
        # Joint angles (nv) inside, Pinocchio configurations (nq) in Plan.q (arms engineer: continuous joints).
        return Plan(
            t=prob.t,
            q=robot.configuration(q),
            ee=ee,
            q_lfd=robot.configuration(q_lfd),
            ee_lfd=ee_lfd,
            fitness=res.history,
            obstacles=list(self.obstacles),
            query=prob.query,
            collision_free=report["collision_free"],
            report=report,
            robot=robot,
        )

    def _goal_report(self, prob, q) -> dict:
        """The goal, its errors at the plan's last configuration (Pinocchio FK), and the verdict."""
        goal = prob.goal
        dp, dr = goal.errors(self.robot, q[-1])
        rep = {
            "goal": goal.to_dict(),
            "start": [float(x) for x in prob.start],
            "goal_configuration": [float(x) for x in prob.q_goal],
            "goal_ik": prob.goal_ik,
            "position_tol": self.position_tol,
            "orientation_tol": self.orientation_tol,
            "goal_position_error_m": dp,
            "goal_orientation_error_rad": dr,
        }
        if goal.q is not None:
            rep["goal_joint_error_rad"] = float(np.abs(q[-1] - goal.q).max())
        if prob.gen_query is not None and len(prob.gen_query) != 3:
            rep["generalizer_query"] = [float(x) for x in prob.gen_query]
        rep["_goal_reached"] = bool(dp <= self.position_tol and (dr is None or dr <= self.orientation_tol))
        return rep

    def _report(self, fitness, P_lfd, P, P_mod, q_lfd, q, ee_lfd, ee, query, res, opt, arm_lfd=None) -> dict:
        zero = np.zeros_like(P_mod)
        before = {k: float(v[0]) for k, v in fitness.breakdown(P_lfd[None], zero[None]).items()}
        after = {k: float(v[0]) for k, v in fitness.breakdown(P[None], P_mod[None]).items()}
        rep = {
            "space": self.space,
            "penalty": self.penalty,
            "parameterization": self.parameterization,
            "optimizer": repr(opt),
            "n_evaluations": int(res.n_evaluations),
            "length_unit": self.length_unit,
            "r_safe": self.r_safe,
            # Every obstacle, typed: Plan.load rebuilds Plan.obstacles from these entries.
            # JSON-native scene entries (arms engineer): scene.load_scene(report["obstacles"]) reloads them.
            "obstacles": [obstacle_to_dict(o) for o in self.obstacles],
            "fitness_initial": float(sum(before.values())),
            "fitness_final": float(res.fun),
            "terms_initial": before,
            "terms_final": after,
            "goal_error_m": float(np.linalg.norm(ee[-1] - query)),
            "goal_error_lfd_m": float(np.linalg.norm(ee_lfd[-1] - query)),
        }
        rep.update(self._ee_report(ee_lfd, ee))
        if self.scene is not None:
            rep.update(self._arm_report(q_lfd, q, arm_lfd))
            rep["collision_free"] = rep["arm_collision_free"] and (rep["ee_collision_free"] or self.space == "joint")
        else:
            rep["collision_free"] = rep["ee_collision_free"]
        return rep

    def _ee_report(self, ee_lfd, ee) -> dict:
        """The end-effector point against the spheres: the paper's eq. (14) and its sub-steps."""
        if not len(self._spheres):
            return {"ee_collision_free": True}
        rep = {}
        # The paper's own measure, eq. (14) on the end-effector path with the binary delta, in
        # cm: comparable across spaces, penalties and parameterizations, and with 7935.99 -> 299.92.
        eq14 = paper_fitness(self._spheres[:, :3], self._spheres[:, 3], penalty="binary", length_unit=0.01)
        rep["paper_fitness_initial"] = float(eq14(ee_lfd[None], np.zeros_like(ee_lfd)[None])[0])
        rep["paper_fitness_final"] = float(eq14(ee[None], (ee - ee_lfd)[None])[0])
        sph = SphereObstacles(self._spheres[:, :3], self._spheres[:, 3], self.r_safe)
        rep["ee_colliding_waypoints_lfd"] = int(sph.colliding_waypoints(ee_lfd[None])[0].sum())
        rep["ee_colliding_waypoints"] = int(sph.colliding_waypoints(ee[None])[0].sum())
        # Sub-steps: the end-effector path between waypoints, by linear interpolation.
        clear = sph.clearance(interpolate_path(ee, CARTESIAN_SUBSTEPS)[None])[0]
        rep["ee_min_clearance_m"] = float(clear.min())
        rep["ee_substeps_in_contact"] = int((clear < 0).any(axis=1).sum())
        rep["ee_collision_free"] = bool(rep["ee_colliding_waypoints"] == 0 and rep["ee_substeps_in_contact"] == 0)
        return rep

    def _arm_report(self, q_lfd, q, arm_lfd=None) -> dict:
        """The whole arm (Coal) at the waypoints and sub-steps, LfD and plan (``arm_lfd``: the LfD's check)."""
        arm_lfd = self.scene.check_path(q_lfd) if arm_lfd is None else arm_lfd
        # The result is the LfD itself (already clear, or nothing better found): the same check.
        arm = arm_lfd if np.array_equal(q, q_lfd) else self.scene.check_path(q)
        return {
            "arm_colliding_waypoints_lfd": int(np.sum(arm_lfd["colliding_waypoints"])),
            "arm_colliding_waypoints": int(np.sum(arm["colliding_waypoints"])),
            "arm_colliding_substeps": int(arm["colliding_substeps"]),
            "arm_min_distance_m": float(arm["min_distance"]),
            "arm_substeps_per_segment": int(arm["k"]),
            "arm_substeps_capped": bool(arm["k_capped"]),  # see CollisionScene.check_path's max_checks
            "arm_collision_free": bool(arm["collision_free"]),
        }
