"""The verdicts and the report of a planner's result: the exact checks of a plan, its goal errors, its :class:`Plan`.

:class:`PlanReporter` turns a modification of the LfD trajectory into the :class:`Plan` the arm executes,
checked exactly (the end-effector point against the spheres, the whole arm against every obstacle, at the
waypoints and sub-steps; the goal by Pinocchio FK), with its typed :class:`~lfdpso_pin.planning.report.PlanReport`.
The planner owns one, built with its obstacles; the global search judges its candidates with the same one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..optimize.fitness import SphereObstacles, paper_fitness
from ..world import attached
from ..world.collision import CollisionScene, interpolate_path
from ..world.obstacles import obstacle_to_dict
from ..world.robot import Robot
from ..world.self_collision import SelfCollision
from .plans import Plan
from .report import (
    ArmReport,
    EndEffectorReport,
    FitnessReport,
    GoalReport,
    PlannerSetup,
    PlanReport,
    SelfCollisionReport,
)

__all__ = ["PlanReporter", "CARTESIAN_SUBSTEPS"]

#: Sub-steps between waypoints for the end-effector (Cartesian) clearance check.
CARTESIAN_SUBSTEPS = 10


@dataclass(frozen=True, eq=False)
class PlanReporter:
    """The exact verdicts, the report and the :class:`Plan` of a result.

    Attributes
    ----------
    robot : Robot
    space : {"cartesian", "joint"}
        The verdict a plan is judged by: the whole arm in joint space, the end-effector path in Cartesian space.
    obstacles : tuple of obstacles
        Every obstacle (the plan and its report list them); ``spheres`` (O, 4) the sphere rows among them.
    scene : CollisionScene or None
        The whole-arm scene of the obstacles (None: no obstacles, or no link geometry).
    r_safe, position_tol, orientation_tol : float
        R_safe (m) and the goal tolerances (m, rad).
    setup : PlannerSetup
        The planner's settings for the report (its ``optimizer`` is filled in per plan).
    self_collision : SelfCollision or None
        The arm against itself, checked in either space (None: no collision geometry, or no pair to check).
    """

    robot: Robot
    space: str
    obstacles: tuple
    spheres: np.ndarray
    scene: CollisionScene | None
    r_safe: float
    position_tol: float
    orientation_tol: float
    setup: PlannerSetup
    self_collision: SelfCollision | None = None

    # ------------------------------------------------------------------ verdicts
    def clear(self, plan) -> bool:
        """The verdict this space optimizes: the whole arm in joint space, the end-effector path (the
        paper's criterion, eq. 13 and sub-steps) in Cartesian space; no self-collision in both."""
        if self.space == "joint":
            return bool(plan.collision_free)
        own = plan.report.self_collision
        return bool(plan.report.ee.collision_free and (own is None or own.collision_free))

    def path_clear(self, prob, P_mod) -> bool:
        """The whole-arm verdict of ``P_lfd + P_mod`` (joint space) without building the plan
        (:meth:`CollisionScene.path_clear` and :meth:`SelfCollision.path_clear`, the verdict of :meth:`finish`'s
        checks)."""
        Q = np.clip(prob.P_lfd + P_mod, self.robot.lower, self.robot.upper)
        if self.scene is not None and not self.scene.path_clear(Q):
            return False
        return self.self_collision is None or self.self_collision.path_clear(Q)

    def verdict(self, prob, P_mod) -> bool:
        """:meth:`path_clear` for the plan's own result: the same verdict, by the check whose report :meth:`finish`
        then reuses when it is clear (:meth:`PathChecker.clear_with_report
        <lfdpso_pin.world.path_check.PathChecker.clear_with_report>`); candidates are rejected by :meth:`path_clear`."""
        Q = np.clip(prob.P_lfd + P_mod, self.robot.lower, self.robot.upper)
        if self.scene is not None and not self.scene.path_checker.clear_with_report(Q):
            return False
        return self.self_collision is None or self.self_collision.path_clear(Q)

    def lfd_self_check(self, prob) -> dict | None:
        """The LfD path's self-collision check, once per plan (None without pairs to check)."""
        if self.self_collision is not None and prob.lfd_self_check is None:
            prob.lfd_self_check = self.self_collision.check_path(prob.q_lfd)
        return prob.lfd_self_check

    def lfd_check(self, prob) -> dict:
        """The exact check of the LfD path, once per plan: the LfD test, and every report, reuse it."""
        if prob.lfd_check is None:
            prob.lfd_check = self.scene.check_path(prob.q_lfd)
        return prob.lfd_check

    def lfd_terms(self, prob) -> dict:
        """The LfD's fitness terms (``fitness.breakdown`` of ``P_lfd`` unmodified), once per plan: its test and its
        report's initial fitness read them."""
        if prob.lfd_terms is None:
            zero = np.zeros_like(prob.P_lfd)[None]
            prob.lfd_terms = {k: float(v[0]) for k, v in prob.fitness.breakdown(prob.P_lfd[None], zero).items()}
        return dict(prob.lfd_terms)

    def lfd_clear(self, prob) -> bool:
        """No obstacle or self-collision penalty at the LfD waypoints, and the exact checks (sub-steps) pass."""
        parts = self.lfd_terms(prob)
        own = self.lfd_self_check(prob)
        if parts.get("selfcol", 0.0) != 0.0 or (own is not None and not own["collision_free"]):
            return False
        if not self.obstacles:
            return True
        if parts.get("obsavo", 0.0) != 0.0:
            return False
        if len(self.spheres) and self._ee(prob.ee_lfd, prob.ee_lfd).collision_free is False:
            return False
        return self.scene is None or bool(self.lfd_check(prob)["collision_free"])

    # ------------------------------------------------------------------ the plan
    def finish(self, prob, P_mod, res, opt) -> Plan:
        """Joint trajectory, checks and report of the modification ``P_mod`` (``res``: its fitness history and
        evaluations; ``opt``: the swarm, named in the report)."""
        robot, q_lfd, ee_lfd, P_lfd = self.robot, prob.q_lfd, prob.ee_lfd, prob.P_lfd
        P = P_lfd + P_mod
        cartesian = self.space == "cartesian"
        if cartesian:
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
            arm_lfd = self.lfd_check(prob)
        else:
            # All the report reads of the LfD's check: its whole check costs 0.3-0.5 s on a
            # MotionBenchMaker scene (an LfD deep in a shelf), its waypoints 10 ms.
            arm_lfd = dict(colliding_waypoints=self.scene.path_checker.waypoint_clearance(q_lfd) < 0.0)
        fitness = self._fitness(prob, P, P_mod, ee if cartesian else q, ee, res)
        ee_rep = self._ee(ee_lfd, ee, float(ik_err.max(initial=0.0)) if cartesian else None)
        arm = None if self.scene is None else self._arm(q_lfd, q, arm_lfd)
        own = None if self.self_collision is None else self._self(prob, q)
        collision_free = (
            ee_rep.collision_free if arm is None else arm.collision_free and (ee_rep.collision_free or not cartesian)
        )
        collision_free = bool(collision_free and (own is None or own.collision_free))
        goal, reached = self._goal(prob, q, ee, ee_lfd)
        clear = (ee_rep.collision_free and (own is None or own.collision_free)) if cartesian else collision_free
        report = PlanReport(
            success=bool(clear and reached),
            collision_free=collision_free,
            goal=goal,
            fitness=fitness,
            ee=ee_rep,
            arm=arm,
            self_collision=own,
            # What it was checked with besides the obstacles: Plan.load refuses a robot without the same objects
            # attached, and Plan.retime rebuilds its scene with the same allowed contacts.
            planner=replace(
                self.setup,
                optimizer=repr(opt),
                attached=tuple(attached.attached_record(robot)),
                allowed_collisions=() if self.scene is None else self.scene.allowed_collisions,
            ),
            # Every obstacle, typed: Plan.load rebuilds Plan.obstacles from these entries.
            # JSON-native scene entries (arms engineer): scene.load_scene(report.obstacles) reloads them.
            obstacles=[obstacle_to_dict(o) for o in self.obstacles],
        )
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
            collision_free=collision_free,
            report=report,
            robot=robot,
        )

    # ------------------------------------------------------------------ its parts
    def _fitness(self, prob, P, P_mod, P_exec, ee, res) -> FitnessReport:
        """The fitness of the LfD, of the modified waypoints ``P``, and of what the arm really does (``P_exec``:
        in Cartesian space IK may not follow P exactly), by term; the paper's eq. (14) of the path ``ee``."""
        fitness, P_lfd, ee_lfd = prob.fitness, prob.P_lfd, prob.ee_lfd
        before = self.lfd_terms(prob)
        after = {k: float(v[0]) for k, v in fitness.breakdown(P[None], P_mod[None]).items()}
        D_exec = P_exec - P_lfd
        if np.array_equal(P_exec, P) and np.array_equal(D_exec, P_mod):
            executed = dict(after)  # the same inputs, bit for bit (joint space, within the limits): the same terms
        else:
            executed = {k: float(v[0]) for k, v in fitness.breakdown(P_exec[None], D_exec[None]).items()}
        paper_initial = paper_final = None
        if len(self.spheres):
            # The paper's own measure, eq. (14) on the end-effector path with the binary delta, in
            # cm: comparable across spaces, penalties and parameterizations, and with 7935.99 -> 299.92.
            eq14 = paper_fitness(self.spheres[:, :3], self.spheres[:, 3], penalty="binary", length_unit=0.01)
            paper_initial = float(eq14(ee_lfd[None], np.zeros_like(ee_lfd)[None])[0])
            paper_final = float(eq14(ee[None], (ee - ee_lfd)[None])[0])
        return FitnessReport(
            initial=float(sum(before.values())),
            final=float(res.fun),
            executed=float(sum(executed.values())),
            terms_initial=before,
            terms_final=after,
            terms_executed=executed,
            paper_initial=paper_initial,
            paper_final=paper_final,
            n_evaluations=int(res.n_evaluations),
        )

    def _goal(self, prob, q, ee, ee_lfd) -> tuple[GoalReport, bool]:
        """The goal, its errors at the plan's last configuration (Pinocchio FK), and whether it is reached."""
        goal = prob.goal
        dp, dr = goal.errors(self.robot, q[-1])
        gen_query = prob.gen_query
        rep = GoalReport(
            target=goal.to_dict(),
            start=tuple(float(x) for x in prob.start),
            configuration=tuple(float(x) for x in prob.q_goal),
            ik=prob.goal_ik,
            position_tol=self.position_tol,
            orientation_tol=self.orientation_tol,
            position_error_m=dp,
            orientation_error_rad=dr,
            joint_error_rad=None if goal.q is None else float(np.abs(q[-1] - goal.q).max()),
            generalizer_query=None if gen_query is None or len(gen_query) == 3 else tuple(float(x) for x in gen_query),
            error_m=float(np.linalg.norm(ee[-1] - prob.query)),
            error_lfd_m=float(np.linalg.norm(ee_lfd[-1] - prob.query)),
        )
        return rep, bool(dp <= self.position_tol and (dr is None or dr <= self.orientation_tol))

    def _ee(self, ee_lfd, ee, ik_max_error_m=None) -> EndEffectorReport:
        """The end-effector point against the spheres (eq. 13) at the waypoints and sub-steps."""
        if not len(self.spheres):
            return EndEffectorReport(collision_free=True, ik_max_error_m=ik_max_error_m)
        sph = SphereObstacles(self.spheres[:, :3], self.spheres[:, 3], self.r_safe)
        waypoints = int(sph.colliding_waypoints(ee[None])[0].sum())
        # Sub-steps: the end-effector path between waypoints, by linear interpolation.
        clear = sph.clearance(interpolate_path(ee, CARTESIAN_SUBSTEPS)[None])[0]
        substeps = int((clear < 0).any(axis=1).sum())
        return EndEffectorReport(
            collision_free=bool(waypoints == 0 and substeps == 0),
            colliding_waypoints=waypoints,
            colliding_waypoints_lfd=int(sph.colliding_waypoints(ee_lfd[None])[0].sum()),
            min_clearance_m=float(clear.min()),
            substeps_in_contact=substeps,
            ik_max_error_m=ik_max_error_m,
        )

    def _self(self, prob, q) -> SelfCollisionReport:
        """The arm against itself at the waypoints and sub-steps of the plan (and of its LfD)."""
        sc, lfd = self.self_collision, self.lfd_self_check(prob)
        check = lfd if np.array_equal(q, prob.q_lfd) else sc.check_path(q)
        return SelfCollisionReport(
            collision_free=bool(check["collision_free"]),
            min_distance_m=float(check["min_distance"]),
            closest_pair=None if check["pair"] is None else tuple(check["pair"]),
            colliding_waypoints=int(np.sum(check["colliding_waypoints"])),
            colliding_waypoints_lfd=int(np.sum(lfd["colliding_waypoints"])),
            colliding_substeps=int(check["colliding_substeps"]),
            substeps_per_segment=int(check["k"]),
            pairs_source=sc.source,
            srdf=sc.srdf,
            link_pairs=len(sc.link_pairs),
            disabled_at_reference=tuple(tuple(p) for p in sc.disabled_at_reference),
        )

    def _arm(self, q_lfd, q, arm_lfd=None) -> ArmReport:
        """The whole arm (Coal) at the waypoints and sub-steps, LfD and plan (``arm_lfd``: the LfD's check)."""
        arm_lfd = self.scene.check_path(q_lfd) if arm_lfd is None else arm_lfd
        # The result is the LfD itself (already clear, or nothing better found): the same check.
        arm = arm_lfd if np.array_equal(q, q_lfd) else self.scene.check_path(q)
        return ArmReport(
            collision_free=bool(arm["collision_free"]),
            colliding_waypoints=int(np.sum(arm["colliding_waypoints"])),
            colliding_waypoints_lfd=int(np.sum(arm_lfd["colliding_waypoints"])),
            colliding_substeps=int(arm["colliding_substeps"]),
            min_distance_m=float(arm["min_distance"]),
            substeps_per_segment=int(arm["k"]),
            substeps_capped=bool(arm["k_capped"]),  # see CollisionScene.check_path's max_checks
        )
