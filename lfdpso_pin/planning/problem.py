"""The optimization problem of one request (:class:`SwarmProblem`), and what builds it from the planner's settings.

:class:`ProblemBuilder` checks a request (goal, start, both clear of the obstacles), refines the goal
configuration, rolls out the LfD trajectory (:mod:`lfdpso_pin.lfd`) and sets up the fitness (eq. 9/14
with the planner's terms) and the modification (eq. 7-8) that the swarm and the polish optimize. The
planner owns one, built from its settings, obstacles and generalizer
(:meth:`LfdPsoPlanner.problem <lfdpso_pin.planner.LfdPsoPlanner.problem>`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import InfeasibleError, LfdPsoError
from ..learning.lfd import demonstrated_goals, generalizer_query, goal_configuration, lfd_trajectory, predict
from ..optimize.fitness import (
    ArmObstacles,
    Fitness,
    JointLimits,
    MinAcceleration,
    MinModification,
    RawModification,
    RBFModification,
    Reach,
    SelfCollisionTerm,
    SphereObstacles,
)
from ..world.collision import CollisionScene
from ..world.goals import Goal, as_goal
from ..world.obstacles import Sphere, describe_obstacle
from ..world.robot import Robot
from ..world.self_collision import SelfCollision

__all__ = ["SwarmProblem", "ProblemBuilder", "GOAL_REPEL_BUFFER"]

#: Buffer (m) beyond R_safe of the goal refinement's null-space descent out of contact
#: (:func:`lfdpso_pin.lfd.goal_configuration`'s ``repel``): the goal configuration then keeps a few mm, so
#: that the motion into it is not born grazing the obstacle.
GOAL_REPEL_BUFFER = 0.005


@dataclass
class SwarmProblem:
    """What the swarm optimizes for one query (see :meth:`LfdPsoPlanner.problem`).

    Attributes
    ----------
    objective : callable
        ``objective(X) -> f``: particles (S, D) to fitness (S,), eq. (14) with the planner's terms.
    modification : RawModification or RBFModification
        Decodes a particle into ``P_mod`` (N, d), zero at both ends (eq. 8).
    fitness : Fitness
        The weighted terms; ``fitness.breakdown(P[None], P_mod[None])`` explains a value.
    P_lfd : ndarray, (N, d)
        The trajectory being modified: end-effector path (Cartesian) or joint trajectory.
    x0, sigma
        Mean and spread of the initial swarm (the zero modification, and ``init_sigma``).
    v_max : float or None
        The swarm's velocity clamp for this query (``None``: no clamp).
    goal : Goal
        The checked goal; ``query`` is its position, ``gen_query`` what the generalizer was asked.
    start, q_goal : ndarray (nv,)
        The first and last configuration (angles) of ``q_lfd``: both are fixed.
    """

    query: np.ndarray
    t: np.ndarray
    q_lfd: np.ndarray
    ee_lfd: np.ndarray
    P_lfd: np.ndarray
    fitness: Fitness
    modification: object
    objective: object
    x0: np.ndarray
    sigma: float
    v_max: float | None = None
    goal: Goal | None = None
    gen_query: np.ndarray | None = None
    start: np.ndarray | None = None
    q_goal: np.ndarray | None = None
    #: What the goal refinement did (report.goal.ik).
    goal_ik: dict = field(default_factory=dict)
    #: The exact whole-arm check of the LfD path (CollisionScene.check_path), computed once per plan.
    lfd_check: dict | None = field(default=None, repr=False)
    #: The LfD path's self-collision check (SelfCollision.check_path), computed once per plan.
    lfd_self_check: dict | None = field(default=None, repr=False)
    #: The fitness terms of the LfD itself (fitness.breakdown of P_lfd, no modification), computed once per plan.
    lfd_terms: dict | None = field(default=None, repr=False)


@dataclass(frozen=True, eq=False)
class ProblemBuilder:
    """The :class:`SwarmProblem` of a request, from the planner's settings (all validated by the planner).

    Attributes
    ----------
    robot : Robot
    generalizer : MPG or RTG
    space : {"cartesian", "joint"}
    obstacles : tuple of obstacles
        The typed obstacles; ``spheres`` (O, 4) the sphere rows among them.
    scene : CollisionScene or None
        The whole-arm scene of the obstacles (None: no obstacles, or no link geometry).
    r_safe, position_tol, orientation_tol : float
        R_safe (m) and the goal tolerances (m, rad).
    penalty, parameterization, n_basis, weights, length_unit, extra_terms
        The fitness and the modification (see :class:`~lfdpso_pin.planner.LfdPsoPlanner`).
    init_sigma : float
        Spread of the initial swarm.
    v_max : float or None
        The user's velocity clamp; None: the default of :meth:`default_v_max`. ``v_max_off``: no clamp.
    self_collision : SelfCollision or None
        The arm against itself (None: no collision geometry, or no pair to check).
    """

    robot: Robot
    generalizer: object
    space: str
    obstacles: tuple
    spheres: np.ndarray
    scene: CollisionScene | None
    r_safe: float
    position_tol: float
    orientation_tol: float
    penalty: str
    parameterization: str
    n_basis: int
    weights: Mapping
    length_unit: float
    extra_terms: tuple
    init_sigma: float
    v_max: float | None
    v_max_off: bool
    self_collision: SelfCollision | None = None

    # ------------------------------------------------------------------ fitness
    def fitness(self, dim: int, P_lfd=None) -> Fitness:
        """The weighted terms of this space (eq. 9/14), the user's extra terms last; in joint space the
        self-collision term, whose distance bounds start from the LfD trajectory ``P_lfd``."""
        w = self.weights
        unit = self.length_unit if self.space == "cartesian" else 1.0
        terms = [MinModification(w["minmod"], length_unit=unit), MinAcceleration(w["minacc"], length_unit=unit)]
        # "graded" keeps the paper's count and adds the penetration depth: the depth tells the swarm
        # which way is out, and the count makes a residual micrometre inside cost a whole W_obsavo,
        # so the swarm ends strictly outside R + R_safe.
        penalty = self.penalty
        if self.space == "cartesian":
            if len(self.spheres):
                terms.append(
                    SphereObstacles(
                        self.spheres[:, :3],
                        self.spheres[:, 3],
                        self.r_safe,
                        penalty=penalty,
                        weight=w["obsavo"],
                        length_unit=self.length_unit,
                    )
                )
            center, radius = self.robot.reach()
            terms.append(Reach(center, radius, weight=w["reach"], length_unit=self.length_unit))
        else:
            if self.scene is not None:
                terms.append(
                    ArmObstacles(self.scene, penalty=penalty, weight=w["obsavo"], length_unit=self.length_unit)
                )
            terms.append(JointLimits(self.robot.lower, self.robot.upper, weight=w["joint_limits"]))
            if self.self_collision is not None:
                terms.append(
                    SelfCollisionTerm(
                        self.self_collision, P_lfd, penalty=penalty, weight=w["selfcol"], length_unit=self.length_unit
                    )
                )
        return Fitness([*terms, *self.extra_terms])

    def modification(self, n: int, dim: int):
        """The swarm's parameterization of a modification of ``n`` waypoints of ``dim`` dimensions."""
        if self.parameterization == "raw":
            return RawModification(n, dim)
        return RBFModification(n, dim, n_basis=min(self.n_basis, n - 2))

    def default_v_max(self, ee_lfd) -> float:
        """The swarm's velocity clamp: 0.05 rad in joint space; in Cartesian space 20 % of the
        smallest radius among the spheres that the LfD end-effector path comes within one radius
        of (all spheres when none does), so an obstacle far from the path cannot change it."""
        if self.v_max is not None:
            return self.v_max
        if self.space == "joint" or not len(self.spheres):
            return 0.05
        c, r = self.spheres[:, :3], self.spheres[:, 3]
        gap = np.linalg.norm(ee_lfd[:, None, :] - c[None], axis=2).min(axis=0) - r
        near = gap < r + self.r_safe
        return 0.2 * float((r[near] if near.any() else r).min())

    # ------------------------------------------------------------------ checks
    def check_points(self, start_ee, goal_position) -> None:
        """Refuse a start or goal end-effector point inside a sphere (with R_safe): no modification,
        and no other goal configuration, can fix it."""
        if len(self.spheres):
            for label, p in (("start", start_ee), ("goal", goal_position)):
                d = np.linalg.norm(self.spheres[:, :3] - p, axis=1) - self.spheres[:, 3]
                k = int(np.argmin(d))
                if d[k] < self.r_safe:
                    # "inside" only when it is: a point 9.9 cm clear with R_safe = 10 cm is within R_safe.
                    sphere = [o for o in self.obstacles if isinstance(o, Sphere)][k]
                    which = describe_obstacle(sphere, self.obstacles.index(sphere))
                    where = (
                        f"inside {which}" if d[k] < 0 else f"within R + R_safe of {which}, outside the sphere itself"
                    )
                    raise InfeasibleError(
                        f"infeasible request: the {label} {np.array2string(p, precision=4)} m lies {where} "
                        f"(radius {self.spheres[k, 3]:.4g} m, R_safe {self.r_safe:.4g} m); "
                        f"its clearance is {d[k]:.4g} m"
                    )

    def check_arm(self, q_lfd) -> None:
        """Refuse (joint space) a start or goal configuration whose arm is within R_safe of an obstacle."""
        if self.scene is not None and self.space == "joint":
            d = self.scene.distances(q_lfd[[0, -1]])
            for row, label in ((0, "start"), (1, "goal")):
                k = int(np.argmin(d[row]))
                if d[row, k] < self.r_safe:
                    raise InfeasibleError(
                        f"infeasible request: the arm at the {label} configuration is within R_safe of "
                        f"{describe_obstacle(self.scene.obstacles[k], k)} "
                        f"(signed distance {d[row, k]:.4g} m)"
                    )

    def check_start(self, start) -> None:
        """Refuse (joint space) a start whose arm touches an obstacle, naming the link and the object:
        no goal can fix it (it used to be blamed on every IK solution of the goal)."""
        if self.scene is None or self.space != "joint":
            return
        d = self.scene.distances(np.asarray(start)[None])[0]
        k = int(np.argmin(d))
        if d[k] >= self.r_safe:
            return
        pairs = self.scene.pair_distances(start)[k]
        first = self.scene.robot_geometry_ids[int(np.argmin(pairs))]
        link = self.scene.geometry_owners[first]  # a link, or an object attached to one
        ob = self.scene.obstacles[k]
        oid = (ob.name or "").split("/")[0]
        hint = (
            f"; if the contact is intended (a base on its table), allow it: --allow {link}:{oid} "
            f"(allowed_collisions=[({link!r}, {oid!r})])"
            if oid
            else ""
        )
        what = "attached object" if link in {a.name for a in getattr(self.robot, "attached", ())} else "link"
        raise InfeasibleError(
            f"infeasible request: the start configuration puts {what} {link!r} within R_safe of "
            f"{describe_obstacle(ob, k)} (signed distance {d[k]:.4g} m){hint}"
        )

    def check_self(self, goal: Goal, start) -> None:
        """Refuse a start or a configuration goal in self-collision, naming the pair: no motion can leave it."""
        if self.self_collision is not None:
            self.self_collision.refuse(start, "start")
            if goal.kind == "configuration":
                self.self_collision.refuse(goal.q, "goal configuration")

    def configuration_repel(self, a) -> tuple[float, np.ndarray]:
        """The arm's penetration at angles ``a`` beyond R_safe + GOAL_REPEL_BUFFER (summed over the obstacles and
        its own body pairs) and its gradient in the angles: the goal refinement's way out of contact."""
        depth, grad = 0.0, np.zeros(self.robot.nv)
        for model in (self.scene, self.self_collision):
            if model is not None:
                pen, g = model.penetration_gradient(np.asarray(a)[None], self.r_safe + GOAL_REPEL_BUFFER)
                depth, grad = depth + float(pen.sum()), grad + g[0].sum(axis=0)
        return depth, grad

    def configuration_clear(self, a) -> bool:
        """The arm at angles ``a`` is at least R_safe from itself, and in joint space from every obstacle."""
        a = np.asarray(a)[None]
        if self.self_collision is not None and not self.self_collision.clearance(a)[0] >= self.r_safe:
            return False
        return self.space != "joint" or self.scene is None or bool(self.scene.distances(a).min() >= self.r_safe)

    # ------------------------------------------------------------------ the problem
    def build(self, goal, *, start=None) -> SwarmProblem:
        """The problem of a request (:meth:`LfdPsoPlanner.problem <lfdpso_pin.planner.LfdPsoPlanner.problem>`)."""
        robot = self.robot
        goal = as_goal(goal, robot)
        if self.space == "cartesian" and goal.kind != "position":
            raise LfdPsoError(
                f"Cartesian space (the paper's) plans to end-effector positions; a {goal.kind} goal needs "
                "space='joint' (--space joint)"
            )
        start = robot.q_ref.copy() if start is None else robot.check_q(start, "start")
        self.check_self(goal, start)
        reachable = None
        if goal.kind == "position":  # raises UnreachableError before any other work
            reachable = robot.ik_solutions(goal.position, start, tol=1e-3 * self.position_tol).raise_if_empty(
                robot.name, f"the goal {goal.describe()}"
            )
        self.check_points(robot.fk(start), goal.position)
        self.check_start(start)
        gen_query = generalizer_query(self.generalizer, goal)
        t, q_pred, g, params = predict(self.generalizer, robot, gen_query, start)
        joint = self.space == "joint"
        q_goal, goal_ik = goal_configuration(
            robot,
            goal,
            g,
            position_tol=self.position_tol,
            orientation_tol=self.orientation_tol,
            # Joint space: the whole arm clear at the goal; Cartesian space: the end-effector point (the
            # paper's criterion), which is the goal's own and was checked above.
            clear=self.configuration_clear if joint or self.self_collision is not None else None,
            r_safe=self.r_safe,
            seeds=demonstrated_goals(self.generalizer),
            repel=self.configuration_repel
            if joint and (self.scene is not None or self.self_collision is not None)
            else None,
            start=start,
            prior=reachable,  # its descent from the start is the goal search's first
        )
        q_lfd = lfd_trajectory(self.generalizer, robot, q_pred, params, start, q_goal)
        ee_lfd = robot.fk_batch(q_lfd)
        self.check_arm(q_lfd)
        P_lfd = ee_lfd if self.space == "cartesian" else q_lfd
        N, dim = P_lfd.shape
        fitness = self.fitness(dim, P_lfd)
        mod = self.modification(N, dim)
        return SwarmProblem(
            query=np.array(goal.position),
            t=np.asarray(t, dtype=float),
            q_lfd=q_lfd,
            ee_lfd=ee_lfd,
            P_lfd=P_lfd,
            fitness=fitness,
            modification=mod,
            objective=fitness.objective(P_lfd, mod),
            x0=mod.encode_zero(),
            sigma=self.init_sigma,
            v_max=None if self.v_max_off else self.default_v_max(ee_lfd),
            goal=goal,
            gen_query=gen_query,
            start=start,
            q_goal=q_goal,
            goal_ik=goal_ik,
        )
