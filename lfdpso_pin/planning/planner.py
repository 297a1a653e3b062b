"""The planner: LfD trajectory from the generalizer, adapted by a swarm over modifications (Fig. 1)."""

from __future__ import annotations

import copy
import time
from types import MappingProxyType

import numpy as np

from .._base.blas import one_blas_thread
from .._base.memory import check_memory, planner_bytes
from .._base.validation import check_positive
from ..errors import LfdPsoError
from ..learning.demonstrations import PAPER_N
from ..optimize.fitness import Term, paper_weights
from ..optimize.polish import POLISH_METHODS
from ..optimize.swarm import PSO, GaussianSwarm
from ..world.collision import CollisionScene
from ..world.limits import check_scale
from ..world.obstacles import Sphere, as_obstacles
from ..world.robot import Robot
from ..world.self_collision import SelfCollision, self_collision_of
from .plan_report import CARTESIAN_SUBSTEPS, PlanReporter  # noqa: F401 (CARTESIAN_SUBSTEPS re-exported)
from .plans import DEFAULT_ORIENTATION_TOL, DEFAULT_POSITION_TOL, Plan
from .problem import GOAL_REPEL_BUFFER, ProblemBuilder, SwarmProblem  # noqa: F401 (GOAL_REPEL_BUFFER re-exported)
from .report import PlannerSetup
from .stages import (  # noqa: F401 (the search's constants, re-exported)
    SAMPLING_MARGIN,
    SAMPLING_MARGIN_MIN,
    SEARCH_BUFFER,
    SEARCH_RESERVE,
    CoalRepair,
    Pipeline,
    PolishStage,
    SearchStage,
)

__all__ = ["Plan", "LfdPsoPlanner", "SwarmProblem"]


#: An LfD whose deepest waypoint is more than this (m) inside an obstacle is far from feasible: the
#: global search's sampling seed runs before the hybrid, which runs only if it finds nothing. The
#: random-sphere scenes of bench_planners (Panda, 3-6 cm spheres on the path) have LfDs 3.0-4.7 cm
#: deep, all cleared by the hybrid in 0.12-0.28 s; MotionBenchMaker's (first 12 per class) 1-15 cm,
#: 28/36 deeper than 5 cm, where the hybrid alone costs 2-4 s of CPU (on main, hybrid first, it made
#: 87 of the 281 clear plans of all 298 problems).
SEARCH_FIRST_DEPTH = 0.05
#: Swarm size and iterations of the hybrid planner (swarm, then gradient polish): a short global search.
HYBRID_SWARM = (20, 10)
#: Swarm size and iterations of the paper's algorithm (polish off): 100 particles, 200 iterations.
PAPER_SWARM = (100, 200)


class LfdPsoPlanner:
    """Adapt the LfD trajectory of a query around obstacles with a particle swarm (Fig. 1).

    The generalizer gives the LfD trajectory ``P_lfd``; the swarm optimizes a modification of
    every interior waypoint, ``P = P_lfd + P_mod`` with both endpoints fixed (eq. 7-8), to
    minimize the weighted fitness of eq. (9)/(14).

    By default the planner is a hybrid (``polish=True``): a short swarm (20 particles x 10
    iterations) is the global search, then the best particle is polished on the analytic gradient
    of the fitness (:mod:`lfdpso_pin.polish`): in joint space by Gauss-Newton in the swarm's
    smooth parameterization, then by L-BFGS-B on the raw waypoints with the joint limits as
    bounds; in Cartesian space by L-BFGS-B on the raw waypoints. When the LfD trajectory is
    already clear, it is returned at once (report ``result_stage = "lfd"``). ``polish=False``
    with ``optimizer="pso"`` is the paper's algorithm (100 x 200 by default).

    Every setting below is read-only once the planner is built (the scene, the fitness and the memory
    check are built from them): build another planner to change one, or use :meth:`with_obstacles`.

    Parameters
    ----------
    robot : Robot
    generalizer : MPG or RTG (or anything with ``predict(query) -> (t, q)``)
        A fitted generalizer.
    obstacles : array_like (O, 4) or list of collision obstacles
        Spheres as rows (x, y, z, radius) in metres; in joint space also ``collision.Box`` /
        ``collision.Capsule`` objects.
    space : {"cartesian", "joint"}
        ``"cartesian"``: the paper. The modification is added to the end-effector path, the
        obstacle term checks the end-effector point against spheres (eq. 13), and ``q`` comes
        from IK at each waypoint, warm-started from the previous one.
        ``"joint"``: the modification is added to the joint trajectory, and the obstacle term
        uses exact Coal distances between every link and every obstacle.
    optimizer : {"pso", "gaussian"} or PSO or GaussianSwarm
        The swarm; a string builds it with ``particles`` and ``iterations``. Its seed is
        replaced by :meth:`plan`'s ``seed``. The swarm always contains the zero modification
        (one particle at ``x0``), so a plan is never worse than the LfD trajectory.
    particles, iterations : int, optional
        Swarm size and iterations; default 20 x 10 with the polish, 100 x 200 without.
    polish : {"gauss-newton", "lbfgsb", "chomp"} or bool, default True
        Local optimizer run after the swarm on the analytic gradient; False: the swarm alone.
        "gauss-newton": Levenberg-Marquardt steps on the terms' quadratic models, except on the
        raw joint waypoints, which keep L-BFGS-B (see :meth:`lfdpso_pin.planning.stages.PolishStage.run`);
        "lbfgsb": L-BFGS-B in every phase; "chomp": CHOMP's step on the raw waypoints (the smooth phase is
        L-BFGS-B's). True = "gauss-newton" in joint space, "lbfgsb" in Cartesian space (with
        Gauss-Newton the end effector ended in contact in 5 of 100 ``bench_optimizers`` runs
        against 1: it ends nearer the margin, where the IK error of the executed path matters).
        The polish's report entry names each phase's method (``method_phases``).
    polish_buffer : float, optional
        Extra obstacle margin (m) of the polish's surrogate, so that its optimum lies strictly
        outside ``R_safe``; default ``r_safe / 2``.
    polish_space : {"both", "swarm", "raw"}
        What the polish moves: the swarm's parameters, the raw waypoints, or both in turn (joint
        space; see :meth:`lfdpso_pin.planning.stages.PolishStage.run`).
    polish_options : dict, optional
        Keywords of :func:`lfdpso_pin.polish.polish` for both phases (``tol``, ``max_iter``, ``smooth``, ...).
    penalty : {"graded", "binary"}
        ``"binary"`` is the paper's delta of eq. (13) alone: 1 per obstacle and waypoint inside
        ``R + r_safe``. ``"graded"`` (default) adds the penetration depth
        ``sum max(0, R + r_safe - d)`` to the count, with the same weight: unlike the count it
        tells the swarm which way is out when a path runs deep into an obstacle.
    parameterization : {"rbf", "raw"}
        ``"raw"``: one value per interior waypoint and dimension, as in the paper,
        D = (N - 2) d. ``"rbf"`` (default): ``n_basis`` Gaussian bumps per dimension times a
        window that vanishes at both ends; smoother and far fewer dimensions.
    weights : dict, optional
        Overrides of the paper's weights ``{"minmod": 10, "minacc": 10, "obsavo": 1000}``, and of
        ours: ``"reach"`` (1000, Cartesian: waypoints beyond the arm's reach sphere), ``"joint_limits"``
        and ``"selfcol"`` (1000 each, joint space: the arm into itself). ``obsavo`` weighs both obstacle terms.
    r_safe : float
        Safety margin R_safe in metres (the paper: 0.1 cm).
    length_unit : float, default 0.01
        Lengths in the fitness are divided by it. Inputs are always metres, but the paper's
        weights were chosen for its cm, so the fitness is computed in cm by default. In joint
        space it applies to the obstacle penetration only (modification and acceleration are in
        rad and rad per step squared).
    init_sigma : float, optional
        Standard deviation of the initial particles (metres or rad). Default 1 mm or 0.01 rad.
    v_max : float, optional
        Velocity clamp of the swarm, used when the optimizer has none of its own; default 20 %
        of the smallest radius among the spheres the LfD end-effector path comes within one
        radius of (Cartesian space; obstacles far from the path do not change it), 0.05 rad in
        joint space. ``np.inf`` disables it.
    extra_terms : list of Term
        User terms added to the fitness (e.g. ``fitness.VelocityLimit``).
    position_tol, orientation_tol : float
        Goal tolerances, metres (default 1 mm) and radians (default 0.01): a plan whose last
        configuration is farther from its goal is not a :attr:`Plan.success`. They also set the
        goal refinement's IK: it converges to 1e-3 of them, weighing one radian of orientation
        error as ``position_tol / orientation_tol`` metres.
    search : bool, default True
        The hybrid in joint space with obstacles: when its plan fails the exact check, run the global
        search of :mod:`lfdpso_pin.search` (OMPL's RRT-Connect path as a seed when OMPL is installed,
        via points, re-targeted demonstrations). Plans that pass at once never pay for it.
    time_limit : float, default 10.0
        Seconds a plan may take before the global search stops starting new stages and
        RRT-Connect stops (the search only; the LfD, swarm and polish always run). A safety cap:
        the stages are bounded by budgets of their own, so within the cap the plan does not
        depend on the machine's speed. When the hybrid alone has used it up, the search still
        gets ``SEARCH_RESERVE`` of it (its first stage starts), so that a hard scene is not
        handed back in contact unsearched on a busy machine. The report says when it cut the
        search (``report.search.timed_out``).
    """

    def __init__(
        self,
        robot: Robot,
        generalizer,
        obstacles=(),
        *,
        space: str = "cartesian",
        optimizer="pso",
        particles: int | None = None,
        iterations: int | None = None,
        polish: bool | str = True,
        polish_buffer: float | None = None,
        polish_space: str = "both",
        polish_options: dict | None = None,
        penalty: str = "graded",
        parameterization: str = "rbf",
        n_basis: int = 10,
        weights: dict | None = None,
        r_safe: float = 0.001,
        length_unit: float = 0.01,
        init_sigma: float | None = None,
        v_max: float | None = None,
        extra_terms=(),
        position_tol: float = DEFAULT_POSITION_TOL,
        orientation_tol: float = DEFAULT_ORIENTATION_TOL,
        search: bool = True,
        time_limit: float = 10.0,
        allowed_collisions=(),
    ):
        if not isinstance(robot, Robot):
            raise LfdPsoError(f"robot must be a lfdpso_pin.Robot, got {type(robot).__name__}")
        if not hasattr(generalizer, "predict"):
            raise LfdPsoError("generalizer must have predict(query) -> (t, q); fit an MPG or RTG first")
        if space not in ("cartesian", "joint"):
            raise LfdPsoError(f"space must be 'cartesian' or 'joint', got {space!r}")
        if penalty not in ("graded", "binary"):
            raise LfdPsoError(f"penalty must be 'graded' or 'binary', got {penalty!r}")
        if parameterization not in ("rbf", "raw"):
            raise LfdPsoError(f"parameterization must be 'rbf' or 'raw', got {parameterization!r}")
        self.polish = _polish_method(polish, space)
        if polish_space not in ("both", "swarm", "raw"):
            raise LfdPsoError(f"polish_space must be 'both', 'swarm' or 'raw', got {polish_space!r}")
        self.polish_space = polish_space
        self.polish_options = MappingProxyType(_polish_options(polish_options))  # read-only
        self.robot = robot
        self.generalizer = generalizer
        self.space = space
        self.penalty = penalty
        self.parameterization = parameterization
        self.n_basis = check_positive(n_basis, "n_basis", integer=True)
        self.position_tol = check_positive(position_tol, "position_tol")
        self.orientation_tol = check_positive(orientation_tol, "orientation_tol")
        self.r_safe = check_positive(r_safe, "r_safe", minimum=0.0)
        self.length_unit = check_positive(length_unit, "length_unit")
        self.polish_buffer = check_positive(
            0.5 * self.r_safe if polish_buffer is None else polish_buffer, "polish_buffer", minimum=0.0
        )
        default_size = HYBRID_SWARM if self.polish else PAPER_SWARM
        particles = default_size[0] if particles is None else particles
        iterations = default_size[1] if iterations is None else iterations
        # Before the swarm is built (a PSO of 1e11 iterations allocates its schedule at once).
        opt_size = (
            (optimizer.n_particles, optimizer.iterations)
            if isinstance(optimizer, (PSO, GaussianSwarm))
            else (particles, iterations)
        )
        self._check_memory(*opt_size, _count(obstacles))  # reliability (#11.2): refuse what cannot fit
        self.optimizer = _make_optimizer(optimizer, particles, iterations)
        all_weights = dict(paper_weights(), joint_limits=1000.0, reach=1000.0, selfcol=1000.0)
        for k, v in (weights or {}).items():
            if k not in all_weights:
                raise LfdPsoError(f"unknown weight {k!r}; known: {', '.join(all_weights)}")
            all_weights[k] = check_positive(v, f"weight {k!r}", minimum=0.0)
        self.weights = MappingProxyType(all_weights)  # read-only, like every setting
        self.extra_terms = tuple(extra_terms)
        self.search = bool(search)
        self.time_limit = check_positive(time_limit, "time_limit")
        for term in self.extra_terms:
            if not isinstance(term, Term):
                raise LfdPsoError(f"extra_terms must be fitness.Term objects, got {type(term).__name__}")

        default_sigma = 0.001 if space == "cartesian" else 0.01
        self.init_sigma = check_positive(init_sigma if init_sigma is not None else default_sigma, "init_sigma")
        self.v_max = None if v_max is None or v_max == np.inf else check_positive(v_max, "v_max")
        self._v_max_off = v_max == np.inf
        self._check_generalizer()
        self.allowed_collisions = tuple((str(a), str(b)) for a, b in allowed_collisions)
        missing = {b for _, b in self.allowed_collisions} - {
            b for _, b in self._allowed_among(tuple(as_obstacles(obstacles)))
        }
        if missing:
            raise LfdPsoError(f"allowed_collisions: no obstacle named {sorted(missing)[0]!r}")
        self._self_collision = self_collision_of(robot, self.r_safe)  # the arm against itself, in every plan
        self._set_obstacles(obstacles)

    #: Settings fixed at construction. The scene is built from ``r_safe``, ``space`` and ``robot``; the memory
    #: check from the swarm size, the parameterization and the generalizer's waypoints; every value was
    #: validated once: assigning one later would plan with stale state (the defect of #23.1, for obstacles).
    _READ_ONLY = frozenset(
        {
            "robot", "generalizer", "space", "optimizer", "polish", "polish_space", "polish_options", "polish_buffer",
            "penalty", "parameterization",
            "n_basis", "weights", "r_safe", "length_unit", "init_sigma", "v_max", "extra_terms", "position_tol",
            "orientation_tol", "search", "time_limit", "allowed_collisions",
        }
    )  # fmt: skip

    def __setattr__(self, name, value) -> None:
        if name in self._READ_ONLY and name in self.__dict__:
            raise AttributeError(
                f"a planner's {name} is read-only (its scene, fitness and checks were built from its settings): "
                f"build a new LfdPsoPlanner(..., {name}=...), or planner.with_obstacles(obstacles) for new obstacles"
            )
        super().__setattr__(name, value)

    def _check_generalizer(self) -> None:
        """The generalizer's joints are the robot's, and its locked joints the robot's locked joints."""
        robot, generalizer = self.robot, self.generalizer
        n_joints = getattr(generalizer, "n_joints_", None)
        # Joint trajectories are joint angles: robot.nv of them (nq counts continuous joints twice; arms engineer).
        if n_joints is not None and n_joints != robot.nv:
            raise LfdPsoError(
                f"the generalizer was trained on {n_joints}-joint trajectories, but robot "
                f"{robot.name!r} has {robot.nv} joints: fit it on this robot's demonstrations"
            )
        if getattr(generalizer, "locked_joints_", None) is not None:  # fingers open vs closed: another robot
            generalizer.check_locked_joints(robot.locked_joints)

    def _with_generalizer(self, generalizer) -> LfdPsoPlanner:
        """This planner with another generalizer, checked as the constructor checks it (the settings path
        validates every setting before it learns the demonstrations)."""
        new = copy.copy(self)
        new.__dict__["generalizer"] = generalizer  # __setattr__ refuses it: this is the one way in
        new._check_generalizer()
        new._check_memory(new.optimizer.n_particles, new.optimizer.iterations, _count(new.obstacles))
        new._compose()
        return new

    def _set_obstacles(self, obstacles) -> None:
        """Validate the obstacles and build what depends on them: the sphere rows and the scene."""
        obstacles = tuple(as_obstacles(obstacles))
        space, robot = self.space, self.robot
        spheres = [o for o in obstacles if isinstance(o, Sphere)]
        if space == "cartesian" and len(spheres) != len(obstacles):
            other = sorted({type(o).__name__ for o in obstacles if not isinstance(o, Sphere)})
            raise LfdPsoError(
                f"Cartesian space (the paper's) checks the end-effector point against spheres only "
                f"(eq. 13), got {', '.join(other)}: use space='joint' (--space joint), whose "
                "whole-arm distances handle boxes, capsules, meshes and point clouds"
            )
        # Whole-arm checks need link geometry; without it only the end-effector point is checked
        # (a URDF without <collision> elements gives an empty, not a missing, collision model).
        has_geometry = robot.collision_model is not None and any(
            not go.disableCollision for go in robot.collision_model.geometryObjects
        )
        if space == "joint" and obstacles and not has_geometry:
            raise LfdPsoError("joint space needs a robot with collision geometry to avoid obstacles")
        self._obstacles = obstacles
        self._spheres = np.array([[*o.center, o.radius] for o in spheres]).reshape(-1, 4)
        self._scene = (
            CollisionScene(robot, obstacles, r_safe=self.r_safe, allowed_collisions=self._allowed_among(obstacles))
            if has_geometry and obstacles
            else None
        )
        self._compose()

    def _compose(self) -> None:
        """Build the objects the planner owns from its settings, obstacles and generalizer: the problem
        builder and the report builder (again whenever the obstacles or the generalizer change)."""
        common = dict(
            robot=self.robot,
            space=self.space,
            obstacles=self._obstacles,
            spheres=self._spheres,
            scene=self._scene,
            r_safe=self.r_safe,
            position_tol=self.position_tol,
            orientation_tol=self.orientation_tol,
            self_collision=self._self_collision,
        )
        self._problems = ProblemBuilder(
            **common,
            generalizer=self.generalizer,
            penalty=self.penalty,
            parameterization=self.parameterization,
            n_basis=self.n_basis,
            weights=self.weights,
            length_unit=self.length_unit,
            extra_terms=self.extra_terms,
            init_sigma=self.init_sigma,
            v_max=self.v_max,
            v_max_off=self._v_max_off,
        )
        setup = PlannerSetup(
            space=self.space,
            penalty=self.penalty,
            parameterization=self.parameterization,
            polish=self.polish or "off",
            length_unit=self.length_unit,
            r_safe=self.r_safe,
            fitness_distances=_fitness_distances(self.space, self._scene),
        )
        self._reporter = PlanReporter(**common, setup=setup)

    def _pipeline(self) -> Pipeline:
        """The stages of one plan, from the settings as they are now (``polish_space`` and ``polish_options``
        may change between plans; each plan's stages keep the values it started with)."""
        robot = self.robot
        polish = search = None
        if self.polish:
            polish = PolishStage(
                method=self.polish,
                buffer=self.polish_buffer,
                space=self.space,
                lower=robot.lower,
                upper=robot.upper,
                polish_space=self.polish_space,
                options=dict(self.polish_options),
            )
        if self.search and polish is not None and self.space == "joint" and self.scene is not None:
            search = SearchStage(
                scene=self.scene,
                lower=robot.lower,
                upper=robot.upper,
                generalizer=self.generalizer,
                r_safe=self.r_safe,
                time_limit=self.time_limit,
                polish=polish,
                reporter=self._reporter,
            )
        repair = None
        if polish is not None and _fitness_distances(self.space, self.scene) == "compiled":
            repair = CoalRepair(scene=self.scene, lower=robot.lower, upper=robot.upper, buffer=self.polish_buffer)
        # SEARCH_FIRST_DEPTH is read here, at each plan (a setting of this module).
        return Pipeline(self._reporter, polish=polish, search=search, repair=repair, first_depth=SEARCH_FIRST_DEPTH)

    # The obstacles and the scene built from them are read-only: a plan is always checked against
    # the obstacles it reports (issue #23.1: assigning new obstacles once left the old scene in use).
    @property
    def obstacles(self) -> tuple:
        """The obstacles as typed objects, a tuple (read-only: :meth:`with_obstacles` gives a planner with others)."""
        return self._obstacles

    @obstacles.setter
    def obstacles(self, value) -> None:
        raise AttributeError(
            "a planner's obstacles are read-only (its collision scene is built from them): "
            "use planner.with_obstacles(obstacles) for a planner with new obstacles"
        )

    @property
    def scene(self) -> CollisionScene | None:
        """The whole-arm :class:`~lfdpso_pin.collision.CollisionScene` of :attr:`obstacles`, or None
        (no obstacles, or no link geometry); read-only, like the obstacles."""
        return self._scene

    @scene.setter
    def scene(self, value) -> None:
        raise AttributeError(
            "a planner's scene is read-only (it is built from its obstacles): "
            "use planner.with_obstacles(obstacles) for a planner with new obstacles"
        )

    def _allowed_among(self, obstacles) -> list:
        """The allowed (link, object) pairs whose object is among ``obstacles`` (by name or MoveIt id)."""
        names = [o.name or "" for o in obstacles]
        return [(a, b) for a, b in self.allowed_collisions if any(n == b or n.startswith(b + "/") for n in names)]

    @property
    def self_collision(self) -> SelfCollision | None:
        """The robot's :class:`~lfdpso_pin.SelfCollision`, or None (no collision geometry or no pair); read-only."""
        return self._self_collision

    def with_obstacles(self, obstacles) -> LfdPsoPlanner:
        """A planner with the same robot, generalizer and settings, and these obstacles.

        Cheap: nothing is learned again, only the collision scene of the new obstacles is built.
        The robot and the generalizer are shared, not copied (planning uses both read-only);
        the settings are read-only, and so shared too.

        Parameters
        ----------
        obstacles : see the constructor

        Returns
        -------
        LfdPsoPlanner
        """
        new = copy.copy(self)  # the settings (weights, extra terms, polish options) are read-only: shared
        new._check_memory(self.optimizer.n_particles, self.optimizer.iterations, _count(obstacles))
        new._set_obstacles(obstacles)
        return new

    def _check_memory(self, particles, iterations, n_obstacles) -> None:
        """Refuse a request whose swarm and fitness arrays cannot fit in memory (one line, before any work).

        The waypoint count is the generalizer's predictions' (``n_samples_``, else ``t_``) when it has one,
        else the paper's 50 (a model fitted with ``n_samples=400`` or from recordings has no 50-sample ``t_``).
        """
        particles = check_positive(particles, "n_particles", integer=True, minimum=2)
        iterations = check_positive(iterations, "iterations", integer=True, minimum=1)
        t = getattr(self.generalizer, "t_", None)
        n = getattr(self.generalizer, "n_samples_", None) or (len(t) if t is not None else PAPER_N)
        dim = 3 if self.space == "cartesian" else self.robot.nv  # joint angles (arms engineer)
        n_params = (n - 2) * dim if self.parameterization == "raw" else min(self.n_basis, n - 2) * dim
        need = planner_bytes(particles, n_params, n, dim, n_obstacles, iterations)
        check_memory(
            need, f"a swarm of {particles} particles over {n} waypoints x {dim} dimensions and {iterations} iterations"
        )

    # ------------------------------------------------------------------ planning
    def problem(self, goal, *, start=None) -> SwarmProblem:
        """The optimization problem of a request, as the swarm sees it, without solving it.

        Checks the goal and the start, refines the goal configuration (see :meth:`plan`), and
        checks the request (start and goal clear of the obstacles) exactly as :meth:`plan` does.
        Use it to run another optimizer on the very same fitness: ``prob.objective`` maps
        particles (S, D) to fitness (S,).
        """
        return self._problems.build(goal, start=start)

    def plan(
        self,
        goal,
        *,
        start=None,
        seed: int | None = 0,
        progress: bool = False,
        velocity_scale: float = 1.0,
        acceleration_scale: float = 1.0,
    ) -> Plan:
        """Plan a motion from ``start`` to ``goal``.

        The goal configuration: a configuration goal is used as given; for a position or pose goal
        the generalizer's goal configuration ``g`` is refined by IK on the goal (seeded with ``g``;
        among the solutions, one clear of the obstacles and closest to ``g``, see
        :func:`lfdpso_pin.lfd.goal_configuration`), so that the LfD trajectory ends on the goal. The endpoints are
        then fixed: the plan starts exactly at ``start`` and ends exactly at that configuration.

        What a new start does to the learned motion (:mod:`lfdpso_pin.lfd`): the DMP's ``y0`` is
        ``start``, while ``w`` and ``tau`` stay the generalizer's prediction for the goal query. In
        Ude's form the forcing term does not scale with ``g - y0``, so a start ``y0 + d`` adds the
        spring's response to ``d`` to the motion to the same goal, fading from ``d`` at the start to
        0 at the goal, and keeps the learned shape: a start a few cm (end effector) from the
        demonstrations' start stays close to the demonstrated motion.

        Stages, each recorded in ``report.stages`` (evaluations and seconds) and the one that
        produced the result in ``report.result_stage``:

        1. ``"lfd"``: the LfD trajectory; returned at once when there are no obstacles, or (with
           the polish on) when it is already clear: no obstacle penalty at the waypoints and the
           exact checks (waypoints and sub-steps) pass.
        2. ``"swarm"``: the swarm over the modification, seeded with the zero modification.
        3. ``"polish"``: the gradient polish of the swarm's best (kept only if the true fitness
           improves); its entry also says why each phase stopped (``stop`` for the last,
           ``stop_phases`` by phase; see :attr:`lfdpso_pin.polish.PolishResult.stop`) and which
           method ran it (``method_phases``).
        4. Only when that plan fails the exact check (the hybrid in joint space, ``search=True``):
           the global search of :mod:`lfdpso_pin.search`, stages ``"sampling-seed"``,
           ``"via-point"`` and ``"retarget"``, within ``time_limit``. Its first clear plan is the result
           (``result_stage`` is its stage, ``report.result_seed`` the seed it grew from, e.g.
           ``"via 1x20x10 sigma 0.4"`` or ``"rrt-connect"``; ``"lfd"`` for the stages above), and
           ``report.search`` records every candidate. When none is clear, the plan of stage 3
           is returned, reported as in contact. A clear plan from the search may have a higher
           fitness than the colliding plan it replaces (it moves farther from the LfD).

        An LfD that runs deeper than ``SEARCH_FIRST_DEPTH`` (5 cm) into an obstacle at one of its
        waypoints is far from feasible: the search's ``"sampling-seed"`` stage runs right after
        stage 1, and stages 2-4 (the search without its sampling seed) only if it finds nothing
        clear. ``report.search`` then has ``first`` True and the LfD's ``lfd_depth_m``.

        The search's stages are bounded by budgets (RRT-Connect's validity tests, the swarm
        sizes), ``time_limit`` only caps them: the same seed gives the same plan unless
        ``report.search.timed_out`` says the cap cut the search.

        The fitness has no goal term, for positions or poses alike: both endpoints are fixed
        (eq. 8), and the last one is a goal configuration that already has the goal's position and
        orientation, so a goal term would be identically zero for every particle.

        Parameters
        ----------
        goal : array_like (3,), pinocchio.SE3 or ConfigurationGoal
            An end-effector position (metres), a placement of the end-effector frame in the world
            frame, or a configuration (:class:`lfdpso_pin.ConfigurationGoal`); see
            :mod:`lfdpso_pin.goals`. Cartesian space takes positions only.
        start : array_like, (nv,) angles or (nq,) configuration, optional
            The first configuration, inside the joint limits and clear of the obstacles; default
            ``robot.q_ref`` (the demonstrations' start).
        seed : int or None
            Seed of the swarm's ``numpy.random.Generator``: the same seed gives the same plan.
        progress : bool
            Show a tqdm bar over the iterations.
        velocity_scale, acceleration_scale : float in (0, 1]
            MoveIt's scaling factors of the robot's limits (:attr:`lfdpso_pin.Robot.limits`) for the motion
            in time (see below).

        Returns
        -------
        Plan
            A motion in time within the scaled limits (:attr:`Plan.motion`, :meth:`Plan.sample`,
            :meth:`Plan.export`): the demonstrations' own timing when it keeps within them, else retimed
            by a uniform slow-down (:meth:`Plan.retime`, ``"dmp"``) with a :class:`lfdpso_pin.TimingWarning`.
            ``report.motion`` gives each joint's peaks as fractions of its limits.
            ``plan.success`` is True only when the plan is clear (whole arm in joint space, end
            effector in Cartesian space, not of itself: ``report.self_collision``), ends within the goal
            tolerances (Pinocchio FK of its last configuration) and its motion keeps within the scaled
            limits; ``plan.failures`` says what failed otherwise.

        Raises
        ------
        LfdPsoError
            Bad goal or start (type, shape, NaN, joint limits), a pose or configuration goal in
            Cartesian space.
        UnreachableError
            If IK cannot reach the goal within the tolerances.
        InfeasibleError
            A start or goal inside an obstacle (with R_safe), or in self-collision (naming the pair).
        """
        # One BLAS thread: the polish's vectors and the fitness's matrices are tiny, and on a busy
        # 2-core machine a second OpenBLAS thread made a hybrid plan 4-12x slower.
        check_scale(velocity_scale, "velocity_scale")
        check_scale(acceleration_scale, "acceleration_scale")
        with one_blas_thread():
            plan = self._plan(goal, start, seed, progress)
        # In time: the demonstrations' timing if it keeps within the robot's limits, else retimed (#30).
        return plan._within_limits(self.scene, velocity_scale, acceleration_scale)

    def _plan(self, goal, start, seed, progress) -> Plan:
        t_start = time.perf_counter()
        self._check_memory(self.optimizer.n_particles, self.optimizer.iterations, len(self.obstacles))  # #11.2
        opt = copy.copy(self.optimizer)
        opt.seed = seed  # checked here, before any work
        prob = self.problem(goal, start=start)
        if opt.v_max is None and prob.v_max is not None:
            opt.v_max = np.asarray(prob.v_max, dtype=float)
        return self._pipeline().run(prob, opt, seed, t_start, progress=progress)


def _fitness_distances(space: str, scene) -> str | None:
    """The whole-arm distances of the fitness: "compiled", "coal", or None (none: Cartesian space, no scene)."""
    if space != "joint" or scene is None:
        return None
    return "compiled" if scene.compiled is not None else "coal"


def _polish_method(polish, space: str):
    if polish is True:
        # Cartesian: Gauss-Newton ends nearer the buffered margin than L-BFGS-B (fitness / SLSQP 1.04 against
        # 1.07 in bench_optimizers), and the executed path's IK error (~1-2 mm) then put the end effector in
        # contact in 5 of 100 runs against 1 of 100: the default stays L-BFGS-B there.
        return "gauss-newton" if space == "joint" else "lbfgsb"
    if polish is False or polish is None:
        return None
    if polish in POLISH_METHODS:
        return polish
    raise LfdPsoError(f"polish must be True, False or one of {POLISH_METHODS}, got {polish!r}")


def _count(obstacles) -> int:
    """How many obstacles, before they are parsed: rows of an array, items of a list, else one."""
    try:
        return len(obstacles)
    except TypeError:
        return 1


def _make_optimizer(optimizer, particles, iterations):
    if isinstance(optimizer, (PSO, GaussianSwarm)):
        return optimizer
    if optimizer == "pso":
        return PSO(particles, iterations)
    if optimizer == "gaussian":
        return GaussianSwarm(particles, iterations)
    raise LfdPsoError(f"optimizer must be 'pso', 'gaussian' or a swarm object, got {optimizer!r}")


def _polish_options(options) -> dict:
    """``polish_options`` checked by name against :func:`lfdpso_pin.polish.polish`'s keywords (its own checks
    judge the values when the polish runs); the planner's own settings (bounds, buffer, method) are not options."""
    import inspect

    from ..optimize.polish import polish

    if options is None:
        return {}
    if not isinstance(options, dict):
        raise LfdPsoError(f"polish_options must be a dict of lfdpso_pin.polish.polish keywords, got {options!r}")
    allowed = set(inspect.signature(polish).parameters) - {"fitness", "P_lfd", "modification", "x0", "method",
                                                         "bounds", "buffer"}  # fmt: skip
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise LfdPsoError(f"polish_options: unknown keyword {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")
    return dict(options)
