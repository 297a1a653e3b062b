"""The typed report of a plan (:attr:`Plan.report <lfdpso_pin.Plan.report>`): its checks, goal, fitness, stages, time.

:class:`PlanReport` is a frozen dataclass of a few nested ones: the checks of the end-effector path
(:class:`EndEffectorReport`) and of the whole arm (:class:`ArmReport`), the goal and its errors
(:class:`GoalReport`), the fitness (:class:`FitnessReport`), the stages (:class:`StageReport`, and the
global search's :class:`SearchReport`), the time (:class:`TimingReport`) and the planner that made it
(:class:`PlannerSetup`). Its fields cannot be reassigned (``dataclasses.replace`` gives a changed copy);
the JSON objects it holds as they were recorded (the goal, the terms, the scene entries) are plain dicts
and lists.

Its JSON form, :meth:`PlanReport.to_dict`, is the flat object of earlier releases, key for key: plan
files keep their format, and :meth:`PlanReport.from_dict` reads the files of every release (a key it
does not know is kept, in :attr:`PlanReport.extra`, and written back).

Reading the flat keys (``report["collision_free"]``, ``report.get(...)``, ``"key" in report``,
``report.keys()``) still works for one release, with a :class:`DeprecationWarning` that names the
attribute to read instead (``report.collision_free``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass

from ..errors import LfdPsoError

__all__ = [
    "PlanReport",
    "GoalReport",
    "FitnessReport",
    "EndEffectorReport",
    "ArmReport",
    "SelfCollisionReport",
    "StageReport",
    "SearchReport",
    "TimingReport",
    "PlannerSetup",
    "as_report",
]


# ---------------------------------------------------------------- the flat JSON form, field by field
def _item(key: str | None = None, *, load=None, keep_none: bool = False, default=None, factory=None):
    """A field stored under ``key`` of the flat JSON object (default: the field's name).

    ``load(value, key)`` converts the JSON value (not called on null); ``keep_none`` writes a None value
    as null (the keys that earlier releases always wrote) instead of leaving the key out.
    """
    meta = {"key": key, "load": load, "keep_none": keep_none}
    return (
        field(default_factory=factory, metadata=meta) if factory is not None else field(default=default, metadata=meta)
    )


def _group(cls, *, optional: bool = False):
    """A field holding the record ``cls``, whose own fields are keys of the same flat object.

    An ``optional`` group is None when the object has none of its keys (e.g. no whole-arm check)."""
    meta = {"group": cls, "optional": optional}
    return field(default=None, metadata=meta) if optional else field(default_factory=cls, metadata=meta)


def _key(f) -> str:
    return f.metadata.get("key") or f.name


def _list(value, key: str) -> list:
    if not isinstance(value, list | tuple):
        raise LfdPsoError(f"report key {key!r}: expected a JSON array, got {type(value).__name__}")
    return list(value)


def _tuple(value, key: str) -> tuple:
    return tuple(_list(value, key))


def _records(cls):
    """The loader of an array of ``cls`` records."""
    return lambda value, key: tuple(cls.from_dict(v, f"report key {key!r}") for v in _list(value, key))


def _record(cls):
    return lambda value, key: cls.from_dict(value, f"report key {key!r}")


def _fields_from(cls, flat: Mapping, used: set) -> dict:
    """The keyword arguments of ``cls`` found in ``flat`` (groups included); their keys are added to ``used``."""
    kw = {}
    for f in fields(cls):
        group = f.metadata.get("group")
        if group is not None:
            sub = _fields_from(group, flat, used)
            if sub or not f.metadata["optional"]:
                kw[f.name] = group(**sub)
        elif f.name != "extra" and _key(f) in flat:
            key = _key(f)
            used.add(key)
            value, load = flat[key], f.metadata.get("load")
            kw[f.name] = load(value, key) if load is not None and value is not None else value
    return kw


def _from_dict(cls, d, what: str):
    if not isinstance(d, Mapping):
        raise LfdPsoError(f"{what}: expected a JSON object, got {type(d).__name__}")
    used: set = set()
    kw = _fields_from(cls, d, used)
    return cls(**kw, extra={k: v for k, v in d.items() if k not in used})


def _json(value):
    """JSON-native copy: records as their flat objects, tuples as lists."""
    if is_dataclass(value):
        return _to_dict(value)
    if isinstance(value, list | tuple):
        return [_json(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _json(v) for k, v in value.items()}
    return value


def _to_dict(record, out: dict | None = None) -> dict:
    out = {} if out is None else out
    for f in fields(record):
        value = getattr(record, f.name)
        if f.metadata.get("group") is not None:
            if value is not None:
                _to_dict(value, out)
        elif f.name == "extra":
            for k, v in value.items():
                out.setdefault(k, _json(v))  # a key of the schema is its field's, never an extra's
        elif value is not None or f.metadata.get("keep_none"):
            out[_key(f)] = _json(value)
    return out


def _paths(cls, prefix: str = "") -> dict:
    """Flat key -> attribute path (``"arm_min_distance_m"`` -> ``"arm.min_distance_m"``)."""
    out = {}
    for f in fields(cls):
        group = f.metadata.get("group")
        if group is not None:
            out.update(_paths(group, f"{prefix}{f.name}."))
        elif f.name != "extra":
            out[_key(f)] = prefix + f.name
    return out


# ---------------------------------------------------------------- records
@dataclass(frozen=True)
class PlannerSetup:
    """The planner settings a plan was made with (:class:`~lfdpso_pin.planner.LfdPsoPlanner`'s arguments).

    Attributes
    ----------
    space : str
        ``"cartesian"`` (the paper's) or ``"joint"``.
    penalty : str
        The obstacle penalty, ``"graded"`` or ``"binary"``.
    parameterization : str
        The swarm's modification, ``"rbf"`` or ``"raw"``.
    optimizer : str
        The swarm, as ``repr`` gives it (with its seed).
    polish : str
        The polish method, or ``"off"``.
    length_unit : float
        Lengths in the fitness are divided by it (m).
    r_safe : float
        The safety margin R_safe (m).
    fitness_distances : str or None
        The whole-arm distances of the fitness: ``"compiled"`` (:mod:`lfdpso_pin.kernels`) or ``"coal"``;
        None when the fitness has none (Cartesian space, no obstacles). Coal judges the plan either way.
    attached : tuple of dict or None
        The objects attached to the robot it was checked with
        (:func:`~lfdpso_pin.world.attached.attached_record`: name, link, touch links, placement, shape);
        :meth:`Plan.load <lfdpso_pin.Plan.load>` refuses a robot that does not carry the same. None: a file
        of an earlier release.
    allowed_collisions : tuple of (str, str) or None
        The (link or attached object, obstacle) pairs that were allowed to touch; the scene that
        :meth:`Plan.retime <lfdpso_pin.Plan.retime>` rebuilds allows them. None: an earlier release's file.
    """

    space: str | None = _item()
    penalty: str | None = _item()
    parameterization: str | None = _item()
    optimizer: str | None = _item()
    polish: str | None = _item()
    length_unit: float | None = _item()
    r_safe: float | None = _item()
    fitness_distances: str | None = _item()
    attached: tuple | None = _item(load=_tuple)
    allowed_collisions: tuple | None = _item(load=_tuple)


@dataclass(frozen=True)
class GoalReport:
    """The goal, its configuration and its errors at the plan's last configuration (Pinocchio FK).

    Attributes
    ----------
    target : dict
        The goal (:meth:`lfdpso_pin.goals.Goal.to_dict`): ``type``, ``position`` (m), ``quaternion``
        (x, y, z, w; pose goals), ``configuration`` (rad; configuration goals).
    start : tuple of float, (nv,)
        The first configuration (joint angles, rad).
    configuration : tuple of float, (nv,)
        The goal configuration: the last configuration of the plan and of its LfD.
    ik : dict
        What the goal refinement did (:func:`lfdpso_pin.lfd.goal_configuration`).
    position_tol, orientation_tol : float
        The planner's goal tolerances (m, rad).
    position_error_m : float
        Distance of the last end-effector position from the goal's (m).
    orientation_error_rad : float or None
        Rotation angle between the last end-effector orientation and the goal's (rad); None for a
        position goal.
    joint_error_rad : float or None
        Largest joint error from a configuration goal (rad).
    generalizer_query : tuple of float or None
        What the generalizer was asked, when it is not the goal position (a pose query).
    error_m, error_lfd_m : float
        Distance of the last end-effector point of the plan, and of the LfD, from the goal position (m).
    """

    target: dict | None = _item("goal")
    start: tuple | None = _item(load=_tuple)
    configuration: tuple | None = _item("goal_configuration", load=_tuple)
    ik: dict | None = _item("goal_ik")
    position_tol: float | None = _item()
    orientation_tol: float | None = _item()
    position_error_m: float | None = _item("goal_position_error_m")
    orientation_error_rad: float | None = _item("goal_orientation_error_rad", keep_none=True)
    joint_error_rad: float | None = _item("goal_joint_error_rad")
    generalizer_query: tuple | None = _item(load=_tuple)
    error_m: float | None = _item("goal_error_m")
    error_lfd_m: float | None = _item("goal_error_lfd_m")


@dataclass(frozen=True)
class FitnessReport:
    """The fitness (eq. 9/14 with the planner's terms) of the LfD and of the plan, in total and by term.

    Attributes
    ----------
    initial, final : float
        The LfD's fitness and the plan's (as optimized: the modified waypoints).
    executed : float
        The fitness of what the arm really does (in Cartesian space IK may not follow the waypoints).
    terms_initial, terms_final, terms_executed : dict
        The same by term name (``"minmod"``, ``"minacc"``, ``"obsavo"``, ...).
    paper_initial, paper_final : float or None
        The paper's own measure, eq. (14) on the end-effector path with the binary penalty, in cm
        (with sphere obstacles only).
    n_evaluations : int
        Fitness evaluations of the swarm and the polish.
    coal_repairs : int or None
        Polishes on Coal's distances of a plan the compiled fitness passed and Coal did not (stage
        ``"coal-repair"``); None when the fitness's distances are Coal's.
    """

    initial: float | None = _item("fitness_initial")
    final: float | None = _item("fitness_final")
    executed: float | None = _item("fitness_executed")
    terms_initial: dict | None = _item()
    terms_final: dict | None = _item()
    terms_executed: dict | None = _item()
    paper_initial: float | None = _item("paper_fitness_initial")
    paper_final: float | None = _item("paper_fitness_final")
    n_evaluations: int | None = _item()
    coal_repairs: int | None = _item()


@dataclass(frozen=True)
class EndEffectorReport:
    """The end-effector point against the sphere obstacles (eq. 13), at the waypoints and sub-steps.

    Attributes
    ----------
    collision_free : bool
        No waypoint within R + R_safe of a sphere and no sub-step inside one (True without spheres).
    colliding_waypoints, colliding_waypoints_lfd : int or None
        Waypoints within R + R_safe of a sphere, of the plan and of the LfD.
    min_clearance_m : float or None
        Smallest ``d - R`` at the waypoints and sub-steps (m; negative: inside).
    substeps_in_contact : int or None
        Segments with a sub-step inside a sphere.
    ik_max_error_m : float or None
        Cartesian space: the largest IK error of the executed path from the planned waypoints (m).
    """

    collision_free: bool | None = _item("ee_collision_free")
    colliding_waypoints: int | None = _item("ee_colliding_waypoints")
    colliding_waypoints_lfd: int | None = _item("ee_colliding_waypoints_lfd")
    min_clearance_m: float | None = _item("ee_min_clearance_m")
    substeps_in_contact: int | None = _item("ee_substeps_in_contact")
    ik_max_error_m: float | None = _item("ik_max_error_m")


@dataclass(frozen=True)
class ArmReport:
    """The whole arm (every link, Coal distances) at the waypoints and sub-steps
    (:meth:`~lfdpso_pin.collision.CollisionScene.check_path`).

    Attributes
    ----------
    collision_free : bool
        Every link clear by R_safe at every waypoint and sub-step.
    colliding_waypoints, colliding_waypoints_lfd : int
        Waypoints in contact, of the plan and of the LfD.
    colliding_substeps : int
        Sub-steps in contact.
    min_distance_m : float
        Smallest signed distance of a link to an obstacle (m).
    substeps_per_segment : int
        Sub-steps checked between two waypoints.
    substeps_capped : bool
        The sub-step count was capped (``check_path``'s ``max_checks``).
    check_digest : str or None
        A fingerprint of the waypoints checked: the retiming's blends use :attr:`min_distance_m` only for them.
    """

    collision_free: bool | None = _item("arm_collision_free")
    colliding_waypoints: int | None = _item("arm_colliding_waypoints")
    colliding_waypoints_lfd: int | None = _item("arm_colliding_waypoints_lfd")
    colliding_substeps: int | None = _item("arm_colliding_substeps")
    min_distance_m: float | None = _item("arm_min_distance_m")
    substeps_per_segment: int | None = _item("arm_substeps_per_segment")
    substeps_capped: bool | None = _item("arm_substeps_capped")
    check_digest: str | None = _item("arm_check_digest")


@dataclass(frozen=True)
class SelfCollisionReport:
    """The arm against itself (:meth:`~lfdpso_pin.SelfCollision.check_path`), at the waypoints and sub-steps.

    Attributes
    ----------
    collision_free : bool
        No checked pair in contact at any waypoint or sub-step.
    min_distance_m : float
        Smallest distance between two checked links (m; exact below ``self_collision.EXACT_BELOW``).
    closest_pair : tuple of str
        Its two links.
    colliding_waypoints, colliding_waypoints_lfd, colliding_substeps : int
        Waypoints in self-collision, of the plan and of the LfD; sub-steps in self-collision.
    substeps_per_segment : int
        Sub-steps checked between two waypoints.
    pairs_source : str
        Where the pairs came from: ``"srdf"``, ``"collision model"`` or ``"reference configuration"`` (no SRDF:
        the pairs in contact at the robot's ``q_ref`` are not checked).
    srdf : str or None
    link_pairs : int
        Link pairs checked.
    disabled_at_reference : tuple of (str, str)
        Without an SRDF, the link pairs in contact at ``q_ref``, not checked.
    """

    collision_free: bool | None = _item("self_collision_free")
    min_distance_m: float | None = _item("self_min_distance_m")
    closest_pair: tuple | None = _item("self_closest_pair", load=_tuple)
    colliding_waypoints: int | None = _item("self_colliding_waypoints")
    colliding_waypoints_lfd: int | None = _item("self_colliding_waypoints_lfd")
    colliding_substeps: int | None = _item("self_colliding_substeps")
    substeps_per_segment: int | None = _item("self_substeps_per_segment")
    pairs_source: str | None = _item("self_pairs_source")
    srdf: str | None = _item("self_srdf")
    link_pairs: int | None = _item("self_link_pairs")
    disabled_at_reference: tuple = _item(
        "self_pairs_disabled_at_reference", load=lambda v, key: tuple(tuple(_list(p, key)) for p in _list(v, key)),
        default=(),
    )  # fmt: skip


@dataclass(frozen=True)
class StageReport:
    """One stage of a plan (:meth:`~lfdpso_pin.planner.LfdPsoPlanner.plan`): the LfD, the swarm, the polish,
    or a stage of the global search (:mod:`lfdpso_pin.search`); fields a stage does not have are None.

    Attributes
    ----------
    stage : str
        ``"lfd"``, ``"swarm"``, ``"polish"``, ``"coal-repair"`` (a short polish on Coal's distances where the
        compiled ones passed a plan Coal does not: ``accepted`` says whether it made the plan clear),
        ``"sampling-seed"``, ``"via-point"`` or ``"retarget"``.
    n_evaluations : int
        Fitness evaluations.
    time_s : float
        Wall time (s).
    fitness : float or None
        The best fitness the swarm or the polish reached.
    method, n_iterations, converged, stop, accepted : optional
        The polish: its method, iterations, whether it converged, why its last phase stopped
        (:attr:`lfdpso_pin.polish.PolishResult.stop`), whether its result was kept (the true
        fitness improved).
    stop_phases, method_phases : dict or None
        The polish: each phase's stop reason and method.
    rejected_by_exact_check : bool or None
        The polish's result failed the exact check where the swarm's passed: the swarm's is the plan.
    candidates : tuple of dict
        The search: every candidate tried (its seed, verdict, fitness).
    timed_out : bool or None
        The search: the time limit cut the stage.
    skipped : str or None
        The search: why the stage did not run (e.g. OMPL missing).
    rrt_connect_s, rrt_connect_checks, motion_step_rad : optional
        The sampling seed: RRT-Connect's time (s), validity tests and motion step (rad).
    extra : dict
        Keys of a record that this release does not know.
    """

    stage: str | None = _item()
    n_evaluations: int | None = _item()
    time_s: float | None = _item()
    fitness: float | None = _item()
    method: str | None = _item()
    n_iterations: int | None = _item()
    converged: bool | None = _item()
    stop: str | None = _item()
    stop_phases: dict | None = _item()
    method_phases: dict | None = _item()
    accepted: bool | None = _item()
    rejected_by_exact_check: bool | None = _item()
    candidates: tuple | None = _item(load=_tuple)
    timed_out: bool | None = _item()
    skipped: str | None = _item()
    rrt_connect_s: float | None = _item()
    rrt_connect_checks: int | None = _item()
    motion_step_rad: float | None = _item()
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d, what: str = "stage record") -> StageReport:
        """The record of a stage's JSON object (unknown keys go to :attr:`extra`)."""
        return _from_dict(cls, d, what)

    def to_dict(self) -> dict:
        """The JSON object (None fields left out)."""
        return _to_dict(self)


@dataclass(frozen=True)
class SearchReport:
    """The global search of a plan (:func:`lfdpso_pin.search.global_search`), when it ran.

    Attributes
    ----------
    stage : str or None
        The stage that found the plan; None when nothing clear was found.
    seed : str or None
        The seed it grew from (``"via 1x20x10 sigma 0.4"``, ``"rrt-connect"``, ...).
    timed_out : bool
        The planner's ``time_limit`` cut the search.
    stages : tuple of StageReport
        Every stage it ran, with every candidate.
    first : bool or None
        The sampling seed ran before the hybrid (an LfD deeper than ``SEARCH_FIRST_DEPTH``).
    lfd_depth_m : float or None
        The LfD's deepest penetration (m), when it was measured.
    extra : dict
        Keys of a record that this release does not know.
    """

    stage: str | None = _item(keep_none=True)
    seed: str | None = _item(keep_none=True)
    timed_out: bool | None = _item()
    stages: tuple = _item(load=_records(StageReport), default=())
    first: bool | None = _item()
    lfd_depth_m: float | None = _item()
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d, what: str = "search record") -> SearchReport:
        """The record of the search's JSON object (unknown keys go to :attr:`extra`)."""
        return _from_dict(cls, d, what)

    def to_dict(self) -> dict:
        """The JSON object."""
        return _to_dict(self)


@dataclass(frozen=True)
class TimingReport:
    """Where the time of a plan went.

    Attributes
    ----------
    wall_time_s : float
        Wall time of the whole plan (s).
    optimizer_time_s : float
        Wall time of every stage after the LfD (swarm, polish, search; s).
    """

    wall_time_s: float | None = _item()
    optimizer_time_s: float | None = _item()


@dataclass(frozen=True)
class PlanReport:
    """What a plan checked and found: the verdicts, the goal, the fitness, the stages, the time.

    Built by :meth:`LfdPsoPlanner.plan <lfdpso_pin.planner.LfdPsoPlanner.plan>`; read from a plan file by
    :meth:`from_dict`. Fields the plan has no value for are None (e.g. :attr:`arm` without link geometry).

    Attributes
    ----------
    success : bool
        Clear (the whole arm in joint space, the end effector in Cartesian space, and of itself in both) and at
        the goal within the tolerances: :attr:`Plan.success <lfdpso_pin.Plan.success>`.
    collision_free : bool
        Every checked point clear: the whole arm at every waypoint and sub-step, of the obstacles and of
        itself, and in Cartesian space the end effector too.
    result_stage : str
        The stage that produced the plan (``"lfd"``, ``"swarm"``, ``"polish"`` or a search stage).
    result_seed : str
        The search seed it grew from, ``"lfd"`` for the stages before the search.
    lfd_clear : bool
        The LfD trajectory itself was clear.
    stages : tuple of StageReport
        Every stage run, in order.
    search : SearchReport or None
        The global search, when it ran.
    goal : GoalReport
        The goal and its errors.
    fitness : FitnessReport
        The fitness of the LfD and of the plan.
    ee : EndEffectorReport or None
        The end-effector point against the spheres.
    arm : ArmReport or None
        The whole arm against every obstacle (a robot with link geometry, and obstacles).
    self_collision : SelfCollisionReport or None
        The arm against itself (a robot with link geometry and pairs to check).
    timing : TimingReport
        The time it took.
    motion : dict or None
        The motion in time (:meth:`Plan.retime <lfdpso_pin.Plan.retime>`): its method, scales, ``duration_s``,
        each joint's peaks and their fractions of its limits, ``within_limits``, the limits and the blends; a
        JSON object (``"motion"`` of the flat form).
    path_success : bool or None
        The path's own verdict (clear, at the goal) before its motion in time: :attr:`success` needs both.
    planner : PlannerSetup
        The planner's settings.
    obstacles : list of dict
        Every obstacle as a scene entry, the list that :func:`lfdpso_pin.scene.load_scene` reloads.
    settings, inputs_sha256 : dict or None
        A plan made from settings (the CLI, a batch): the settings, and the digests of its input files.
    extra : dict
        Keys of a report (an older file) that this release does not know.
    """

    success: bool = _item(default=False)
    collision_free: bool | None = _item()
    result_stage: str | None = _item()
    result_seed: str | None = _item()
    lfd_clear: bool | None = _item()
    stages: tuple = _item(load=_records(StageReport), default=())
    search: SearchReport | None = _item(load=_record(SearchReport), keep_none=True)
    goal: GoalReport = _group(GoalReport)
    fitness: FitnessReport = _group(FitnessReport)
    ee: EndEffectorReport | None = _group(EndEffectorReport, optional=True)
    arm: ArmReport | None = _group(ArmReport, optional=True)
    self_collision: SelfCollisionReport | None = _group(SelfCollisionReport, optional=True)
    timing: TimingReport = _group(TimingReport)
    planner: PlannerSetup = _group(PlannerSetup)
    motion: dict | None = _item()
    path_success: bool | None = _item()
    obstacles: list = _item(load=_list, factory=list)
    settings: dict | None = _item()
    inputs_sha256: dict | None = _item()
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d, what: str = "report") -> PlanReport:
        """The typed report of a flat report object (a plan file's, of any release).

        Raises
        ------
        LfdPsoError
            ``d`` is not an object, or a record in it (a stage, the search) is not an object or an array of them.
        """
        return _from_dict(cls, d, what)

    def to_dict(self) -> dict:
        """The flat JSON object of the report, as plan files store it (the keys of earlier releases)."""
        return _to_dict(self)

    # ------------------------------------------------------------ the flat keys, deprecated
    def _legacy(self, what: str, key=None) -> dict:
        if key is None:
            new = "its attributes (or plan.report.to_dict() for the flat object)"
        else:
            new = "plan.report." + _PATHS.get(key, f"extra[{key!r}]")
        warnings.warn(
            f"plan.report{what} is deprecated and goes in the next release: read {new}",
            DeprecationWarning,
            stacklevel=3,
        )
        return self.to_dict()

    def __getitem__(self, key):
        return self._legacy(f"[{key!r}]", key)[key]

    def get(self, key, default=None):
        """Deprecated: ``report.get(key)`` of the flat object; read the attribute."""
        return self._legacy(f".get({key!r})", key).get(key, default)

    def __contains__(self, key) -> bool:
        return key in self._legacy(f": {key!r} in report", key)

    def keys(self):
        """Deprecated: the flat object's keys; read the attributes, or :meth:`to_dict`."""
        return self._legacy(".keys()").keys()

    def items(self):
        """Deprecated: the flat object's items; read the attributes, or :meth:`to_dict`."""
        return self._legacy(".items()").items()

    def __iter__(self):
        return iter(self._legacy(": iterating over it"))

    def __setitem__(self, key, value):
        raise TypeError(
            f"a plan report is read-only: dataclasses.replace(plan.report, ...) gives a copy with other values "
            f"(the flat key {key!r} is plan.report.{_PATHS.get(key, 'extra')})"
        )


#: Flat key of the JSON report -> attribute path of :class:`PlanReport`.
_PATHS = _paths(PlanReport)


def as_report(report) -> PlanReport:
    """``report`` if it is a :class:`PlanReport`, else the typed report of a flat dict (None: an empty one).

    For plan-like objects (a viewer's episode, a user's namespace) whose ``report`` is the flat JSON form.
    """
    return report if isinstance(report, PlanReport) else PlanReport.from_dict({} if report is None else report)
