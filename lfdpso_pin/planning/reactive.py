"""Online adaptation of a learned motion around moving obstacles: re-plan the rest of it at every tick.

:class:`ReactivePlanner` plans a whole motion once (:meth:`~ReactivePlanner.start`), then, at a
control rate, returns the remaining motion from the current time (:meth:`~ReactivePlanner.update`),
warm-started from the previous modification. What it guarantees, for every :class:`Motion` it
returns:

* **No jump.** The motion starts at ``q_now`` and, when ``q_now`` is where the last command puts
  the arm at ``t``, it *is* the last command up to the commit time ``t_c``, the first waypoint at or
  after ``t + budget_s``: positions and velocities are those of the last command there, so the
  arm may switch to the new motion at any instant before ``t_c`` (the planner's latency)
  without a jump. After ``t_c`` the path is piecewise linear in joint space, as every plan of
  :class:`~lfdpso_pin.planner.LfdPsoPlanner` (the velocity changes at the waypoints, as there);
  the phase rate changes (stop, resume) ramp linearly, sampled every 20 ms, instead of jumping.
* **Clear of the predicted obstacles.** From ``t_c`` on, every waypoint and every sub-step is
  whole-arm clear (exact Coal distances, every link) by ``r_safe`` of the obstacles *at their
  predicted positions at that instant*: ``center + velocity * (time - t)``, their radii grown by
  ``0.5 a_max tau^2`` for an :class:`ObstacleTrack` (:mod:`~lfdpso_pin.planning.tracks`), and the
  arm at rest at the end of the motion is checked up to ``t + horizon_s``. Sub-steps are dense
  enough that no point of the arm moves, relative to any obstacle, more than ``r_safe`` between
  two checks, so the continuous motion keeps ``r_safe / 2`` (with the prediction).
* **A stop, said so.** When no clear motion is found within the budget, the motion is a stop:
  the last command up to ``t_c``, then a constant deceleration of the phase rate along the same
  path; ``Motion.status == "stop"`` (``report["stop_clear"]`` says whether the stop itself is clear
  of the predictions, None when no time was left to check it). The next update tries again from
  where the arm is; the robot resumes with a ramp and still arrives at the goal, later.
* **An evasion, when a stop is not clear.** A Ruckig move within the limits to a rest pose away
  from the predicted spheres (:mod:`~lfdpso_pin.planning.evasion`), checked; ``status == "evade"``.
  Later updates keep it while clear and resume toward the goal when the way back is clear.
* **Within budget.** Every optimizer evaluation checks the clock; the final exact check's time is
  reserved from the measured cost of the previous ones. ``report["latency_s"]`` is the measured
  wall time of the call.

A motion is the LfD trajectory plus a modification, as a function of the *phase*: the time of the
learned motion on a time law within the robot's limits (:mod:`~lfdpso_pin.planning.online_timing`:
TOPP-RA on the learned path when the DMP's own timing breaks them, with a share of the accelerations
left for the ramps), executed at phase rate 1 except while stopping or resuming. The obstacles'
motion enters the check through Pinocchio: every sphere sits on a translation joint appended to a
copy of the robot's model, so one batched C++ call checks a whole motion, with the spheres where
they will be, and nothing is rebuilt per update.
"""

from __future__ import annotations

import time

import numpy as np

from .._base.blas import one_blas_thread
from .._base.validation import as_array, check_positive
from ..errors import InfeasibleError, LfdPsoError
from ..world.limits import KinematicLimits
from .evasion import Evasion
from .motion import CLEAR, EVADE, STOP, Motion, _phase_profile
from .online_check import MotionCheck
from .online_inputs import OnlineInputs
from .online_search import OnlineSearch
from .online_timing import ramp_limits, timed_lfd
from .planner import LfdPsoPlanner
from .profiles import phase_acceleration, rest_to_rest
from .tracks import DEFAULT_GROWTH_HORIZON, DEFAULT_HOLD_HORIZON, ObstacleTrack

__all__ = ["Motion", "ReactivePlanner", "ObstacleTrack"]


#: Share of an update's budget the search leaves for a stop or an evasion when it fails.
EVADE_SHARE = 0.3
#: Sampling of the evasions' Ruckig moves, s.
EVADE_DT = 0.01
#: How much farther (m) from the predicted spheres an evasion that is not clear must keep the arm than the stop
#: or hold it replaces, to be chosen over it.
BETTER_GAP = 0.005
#: Share of the rest of the path over which a commit point off it (after an evasion) joins it again.
OFF_PATH_FADE = 0.3


class ReactivePlanner:
    """Adapt a learned motion online around moving obstacles, warm-started at every update.

    Built from a :class:`~lfdpso_pin.planner.LfdPsoPlanner`: its robot, generalizer, weights,
    ``r_safe``, ``length_unit``, polish buffer and swarm seed. It works in joint space with the
    whole arm (the robot needs collision geometry), whatever the planner's ``space``. See the
    module notes for what every returned motion guarantees.

    Parameters
    ----------
    planner : LfdPsoPlanner
        Its obstacles are not used: obstacles are given to :meth:`start` and :meth:`update`.
    stop_time_s : float, default 0.15
        Time to decelerate from phase rate 1 to 0 (and to ramp up again when resuming), s.
    max_iter : int, default 30
        L-BFGS-B iterations of one update's polish (it stops earlier at its deadline).
    swarm : (int, int), default (8, 3)
        Particles and iterations of the small swarm run when the warm start fails the exact check.
    nthreads : int, default 1
        Threads of Pinocchio's batched collision call.
    clock : callable, default time.perf_counter
        The clock the budget is measured on (seconds). A simulation on a shared machine may pass
        ``time.process_time``: the CPU time of this process, what an idle machine would take.
    tracking_tol_rad : float, default 1e-3
        ``q_now`` farther than this from the last command at ``t`` (max over joints, rad) is a
        tracking error: reported (``report["tracking_error_rad"]``, on every update) and planned
        from, by a checked Ruckig move back to the last command's path point at ``t``.
    horizon_s : float, default 1.0
        A motion that ends (at rest) before ``t + horizon_s`` is checked at rest up to it, s: a
        hold at the goal, a stop or an evasion that a sphere is predicted to reach is not clear.
    growth_horizon_s : float, default 0.3
        Prediction time at which the spheres' growth (:class:`ObstacleTrack`) stops, s.
    max_acceleration : float, default 0
        The acceleration bound (m/s^2) of plain spheres given with ``velocities``; 0 keeps the
        point prediction of earlier releases. :class:`ObstacleTrack` obstacles carry their own
        (default 1 m/s^2).
    limits : KinematicLimits, optional
        The limits every motion it returns keeps, default the robot's (``limits_``, set by
        :meth:`start`). A learned motion beyond them is followed on a time law within them
        (:func:`~lfdpso_pin.planning.online_timing.timed_lfd`: TOPP-RA on its path, ``timing_`` says
        which); its own moves (stops, evasions, the ways back, the ramps of resumes) keep them too.

    Notes
    -----
    Obstacles: spheres may move (``velocities``), boxes and capsules are static. The check is of
    the arm against each sphere *at its predicted position at the time of each waypoint and
    sub-step*, not against the volume it sweeps; the sub-step density covers the motion in
    between (see the module notes).
    """

    def __init__(
        self,
        planner: LfdPsoPlanner,
        *,
        stop_time_s: float = 0.15,
        max_iter: int = 30,
        swarm=(8, 3),
        nthreads: int = 1,
        clock=time.perf_counter,
        tracking_tol_rad: float = 1e-3,
        horizon_s: float = DEFAULT_HOLD_HORIZON,
        growth_horizon_s: float = DEFAULT_GROWTH_HORIZON,
        max_acceleration: float = 0.0,
        limits: KinematicLimits | None = None,
    ):
        if not isinstance(planner, LfdPsoPlanner):
            raise LfdPsoError(f"planner must be a LfdPsoPlanner, got {type(planner).__name__}")
        robot = planner.robot
        if robot.collision_model is None or not any(
            not go.disableCollision for go in robot.collision_model.geometryObjects
        ):
            raise LfdPsoError(
                f"robot {robot.name!r} has no collision geometry: the reactive planner checks the whole arm"
            )
        self.planner = planner
        self.robot = robot
        # The LfD of a request in joint space whatever the planner's space (a Cartesian planner refuses pose
        # goals): a joint-space twin with the same generalizer, tolerances and safety settings.
        self._problems = planner
        if planner.space != "joint":
            self._problems = LfdPsoPlanner(
                robot, planner.generalizer, space="joint", r_safe=planner.r_safe, length_unit=planner.length_unit,
                polish_buffer=planner.polish_buffer, weights=dict(planner.weights), position_tol=planner.position_tol,
                orientation_tol=planner.orientation_tol, search=False,
            )  # fmt: skip
        self.tracking_tol_rad = float(check_positive(tracking_tol_rad, "tracking_tol_rad"))
        self.horizon_s = float(check_positive(horizon_s, "horizon_s", maximum=60.0))
        self.growth_horizon_s = float(check_positive(growth_horizon_s, "growth_horizon_s", maximum=60.0))
        self.max_acceleration = float(check_positive(max_acceleration, "max_acceleration", minimum=0.0, maximum=1e4))
        self._amax = np.zeros(0)  # the current obstacles' acceleration bounds, set by every start and update
        if limits is not None and (not isinstance(limits, KinematicLimits) or limits.n != robot.nv):
            raise LfdPsoError(f"limits must be a KinematicLimits of the robot's {robot.nv} joints")
        self.limits = limits
        self.limits_ = robot.limits  # those of the current motion, set by start
        self._ramp_limits = ramp_limits(robot.limits)
        self.timing_: dict = {}
        self.stop_time_s = float(check_positive(stop_time_s, "stop_time_s"))
        self.max_iter = int(check_positive(max_iter, "max_iter", integer=True))
        self.swarm = tuple(int(check_positive(v, "swarm", integer=True)) for v in swarm)
        self.nthreads = int(check_positive(nthreads, "nthreads", integer=True))
        self.clock = clock
        self.r_safe = planner.r_safe
        if self.r_safe <= 0:
            raise LfdPsoError("the reactive planner needs r_safe > 0 (its sub-step density derives from it)")
        self._self_collision = planner.self_collision  # the arm against itself: in every check and polish
        H, Hg = self.horizon_s, self.growth_horizon_s
        self._check = MotionCheck(robot, self.r_safe, H, Hg, self._self_collision, clock)
        self._evasion = Evasion(robot, self.r_safe, H, Hg)
        self._search = OnlineSearch(planner, self._check, clock, self.max_iter, self.swarm, Hg)
        self._inputs = OnlineInputs(planner, self.nthreads)
        self.motion: Motion | None = None

    # ------------------------------------------------------------------ inputs
    def _obstacles(self, obstacles, velocities):
        """The scene, sphere centres and velocities (:class:`~lfdpso_pin.planning.online_inputs.OnlineInputs`);
        sets the obstacles' acceleration bounds (``_amax``, (O,))."""
        mscene, centres, V, self._amax = self._inputs.read(obstacles, velocities, self.max_acceleration)
        return mscene, centres, V

    # ------------------------------------------------------------------ public
    def start(
        self, goal, start=None, obstacles=(), velocities=None, *, t: float = 0.0, budget_s: float = 1.0
    ) -> Motion:
        """Plan the whole motion to ``goal`` from ``start`` (default the robot's ``q_ref``), at rest at time ``t``.

        Parameters
        ----------
        goal : array_like (3,), pinocchio.SE3 or ConfigurationGoal
            A goal position (m), a pose of the end-effector frame, or a configuration, as
            :meth:`LfdPsoPlanner.plan` takes them.
        start : array_like, (nq,), optional
            Start configuration; default ``robot.q_ref``.
        obstacles : list of Sphere, Box, Capsule, Cylinder, Cone, or (O, 4) sphere rows
        velocities : array_like, (O, 3), optional
            Sphere velocities, m/s (zero: static).
        t : float
            The caller's clock at the start, s.
        budget_s : float, default 1.0
            Time allowed, s.

        Returns
        -------
        Motion
        """
        t0 = self.clock()
        check_positive(budget_s, "budget_s")
        mscene, centres, V = self._obstacles(obstacles, velocities)
        t_lfd, q_lfd = self._lfd(goal, start)
        self.limits_ = self.limits if self.limits is not None else self.robot.limits
        self._ramp_limits = ramp_limits(self.limits_)  # what the phase-rate ramps may add to the path's own
        # The learned path on a time law within the limits (its own when it is): the phase is this motion's time.
        t_lfd, q_lfd, self.timing_ = timed_lfd(t_lfd, q_lfd, self.limits_)
        self._t_lfd, self._q_lfd = t_lfd, q_lfd
        self.t_lfd_, self.q_lfd_ = t_lfd, self.robot.configuration(q_lfd)  # the timed LfD (the viewer's ghost)
        self.duration = float(t_lfd[-1])
        self._mod = np.zeros_like(q_lfd)  # the last modification on the DMP's grid
        d0 = mscene.min_distance(mscene.configurations(q_lfd[:1], centres[None]))
        if d0 < self.r_safe:
            raise InfeasibleError(
                f"infeasible request: the arm at the start is within R_safe of an obstacle (distance {d0:.4g} m)"
            )
        rest = Motion(
            t=np.array([t]), q=self.robot.configuration(q_lfd[:1]), phase=np.zeros(1), status=STOP,
            t_commit=t, duration=self.duration,
        )  # fmt: skip
        with one_blas_thread():
            self.motion = self._replan(rest, t, float(t), rest.q[0], 1.0, mscene, centres, V, t0 + budget_s, t0)
        return self.motion

    def update(self, t, q_now, obstacles=(), velocities=None, budget_s: float = 0.05) -> Motion:
        """The remaining motion from time ``t``, warm-started from the previous one.

        Parameters
        ----------
        t : float
            The caller's clock, s (the same clock as :meth:`start`'s ``t``).
        q_now : array_like, (nq,)
            The arm's configuration at ``t``.
        obstacles : list of Sphere, Box, Capsule, Cylinder, Cone, or (O, 4) sphere rows
            Where the obstacles are at ``t``.
        velocities : array_like, (O, 3), optional
            Their velocities, m/s: the prediction is ``center + velocity * (time - t)``.
        budget_s : float, default 0.05
            Time allowed for this call, s (20 Hz); also sets the commit time ``t_c`` (the first
            waypoint at or after ``t + budget_s``).

        Returns
        -------
        Motion
            Starts at ``(t, q_now)``; ``status`` ``"clear"`` or ``"stop"``.
        """
        t0 = self.clock()
        if self.motion is None:
            raise LfdPsoError("call start(goal, ...) before update(...)")
        budget_s = float(check_positive(budget_s, "budget_s"))
        t = float(as_array(t, "t", ()))
        q_now = self.robot.check_q(q_now, "q_now")
        mscene, centres, V = self._obstacles(obstacles, velocities)
        old = self.motion
        # The commit time: the first sample of the last command at or after t + budget (the arm is
        # there, on the last command, whatever the latency of this call); t + budget after its end.
        later = old.t[old.t >= t + budget_s]
        t_c = float(later[0]) if later.size else t + budget_s
        robot = self.robot
        a_cmd = robot.angles(old.at(t))
        error = float(np.abs(q_now - a_cmd).max(initial=0.0))
        with one_blas_thread():
            motion = None
            deadline = t0 + budget_s
            if error <= self.tracking_tol_rad and old.status == EVADE:
                motion = self._resume(old, t, t_c, q_now, mscene, centres, V, deadline, t0)
            if motion is not None:
                pass
            elif error <= self.tracking_tol_rad:
                t_end = self._move_end(old, t_c)
                if t_end > t_c:  # inside a move off the phase clock (a way back): on to its end, if still clear
                    motion = self._finish_move(old, t, t_c, t_end, q_now, mscene, centres, V, deadline, t0)
                else:
                    motion = self._replan(old, t, t_c, q_now, None, mscene, centres, V, deadline, t0)
            else:
                motion = self._rejoin(old, t, q_now, a_cmd, mscene, centres, V, t0 + budget_s, t0)
        motion.report["tracking_error_rad"] = error
        self.motion = motion
        return motion

    # ------------------------------------------------------------------ the work
    def _rejoin(self, old, t, q_now, a_cmd, mscene, centres, V, deadline, t0) -> Motion:
        """The arm is off the last command: back to it (where it is at ``t``) by a straight move within the
        limits, from rest (Ruckig), then on from there from rest; the whole motion checked from ``t``."""
        taus, A = rest_to_rest(q_now, a_cmd, self.limits_)
        phi = old.phase_at(t)
        prefix = Motion(
            t=t + taus, q=self.robot.configuration(A), phase=np.full(len(taus), phi), status=old.status,
            t_commit=t + float(taus[-1]), duration=self.duration,
        )  # fmt: skip
        motion = self._replan(old, t, prefix.t_commit, A[-1], 0.0, mscene, centres, V, deadline, t0, prefix=prefix)
        clear = motion.report["checked_clear"] and self._clear(A, t + taus, mscene, centres, V, t)
        report = dict(motion.report, checked_clear=clear, stage=motion.report["stage"])
        status = motion.status
        if not clear:  # the way back is not clear of the predictions: a hold where the arm is, checked
            held = Motion(t=np.array([t]), q=q_now[None], phase=np.array([phi]), status=STOP, t_commit=t,
                          duration=self.duration)  # fmt: skip
            return self._finish_report(held, STOP, "stop", t0, mscene, centres, V, t)
        return Motion(t=motion.t, q=motion.q, phase=motion.phase, status=status, t_commit=t, duration=self.duration,
                      report=report)  # fmt: skip

    def _lfd(self, goal, start):
        """The LfD trajectory ``(t, q)`` (joint angles) of a request: the planner's own
        (:meth:`LfdPsoPlanner.problem`): the generalized goal configuration refined by IK on the
        goal's position or pose (a configuration goal as given), the DMP rolled out from ``start``
        exactly to it. Unreachable goals and bad starts are refused here, before any other work.
        """
        prob = self._problems.problem(goal, start=start)
        return prob.t, prob.q_lfd

    def _prefix(self, old: Motion, t, q_now, t_c) -> Motion:
        """The last command on [t, t_c], starting at ``q_now`` (held at its end after its last sample)."""
        inside = (old.t > t + 1e-12) & (old.t < t_c - 1e-12)
        return Motion(
            t=np.concatenate([[t], old.t[inside], [t_c]]) if t_c > t else np.array([t]),
            q=np.vstack([np.asarray(q_now, dtype=float)[None], old.q[inside], old.at(t_c)[None]])
            if t_c > t
            else np.asarray(q_now, dtype=float)[None],
            phase=np.concatenate([[old.phase_at(t)], old.phase[inside], [old.phase_at(t_c)]])
            if t_c > t
            else np.array([old.phase_at(t)]),
            status=old.status,
            t_commit=float(t_c),
            duration=self.duration,
        )

    def _replan(self, old, t, t_c, q_now, rate_c, mscene, centres, V, deadline, t0, prefix=None) -> Motion:
        """Prefix of the last command to t_c (or ``prefix``), then a clear motion to the goal, or a stop."""
        robot = self.robot
        prefix = self._prefix(old, t, q_now, t_c) if prefix is None else prefix
        A_prefix = robot.angles(prefix.q)
        phi_c = float(prefix.phase[-1])
        if rate_c is None:  # the phase rate of the last command just after t_c
            # At a sample of a ramp the rate is between its segments' (the mean, for a linear ramp): starting
            # the new ramp from the segment's after would jump the rate, and the joints' accelerations with it.
            k = int(np.searchsorted(old.t, t_c + 1e-12, side="right"))
            rate_c = 0.0 if k >= len(old.t) else (old.phase[k] - old.phase[k - 1]) / (old.t[k] - old.t[k - 1])
            if 2 <= k < len(old.t) and abs(old.t[k - 1] - t_c) < 1e-9:
                before = (old.phase[k - 1] - old.phase[k - 2]) / max(old.t[k - 1] - old.t[k - 2], 1e-12)
                rate_c = 0.5 * (rate_c + before)
        rate_c = float(np.clip(rate_c, 0.0, 1.0))
        t_grid, q_lfd, T = self._t_lfd, self._q_lfd, self.duration
        if phi_c >= T - 1e-9:  # at the goal: the hold is checked over the horizon
            hold = self._finish_report(prefix, CLEAR, "hold", t0, mscene, centres, V, t)
            if hold.report["checked_clear"]:
                return hold
            after = prefix.t >= t_c - 1e-12
            rest = (A_prefix[after], prefix.t[after])
            evade = self._evade(prefix, t, t_c, mscene, centres, V, deadline, t0, fallback=rest)
            if evade is not None:
                return evade
            return self._finish_report(prefix, STOP, "hold", t0, mscene, centres, V, t, clear=False)
        # The nodes of the new path: the commit point, then the DMP's grid after it.
        grid = t_grid[t_grid > phi_c + 1e-9]
        phases = np.concatenate([[phi_c], grid])
        ref = np.stack([np.interp(phases, t_grid, q_lfd[:, j]) for j in range(q_lfd.shape[1])], axis=1)
        warm = np.stack([np.interp(phases, t_grid, self._mod[:, j]) for j in range(q_lfd.shape[1])], axis=1)
        off = A_prefix[-1] - ref[0] - warm[0]  # the commit point is fixed: where the last command is at t_c
        if np.abs(off).max(initial=0.0) > self.tracking_tol_rad and len(phases) > 2:
            # Off the path (an evasion whose ways back are blocked): the offset fades over a share of the rest,
            # not in the first segment, whose slope would bound the ramp to a crawl of hundreds of nodes (#33).
            fade = np.clip(1.0 - (phases - phi_c) / (OFF_PATH_FADE * (T - phi_c)), 0.0, 1.0)
            warm += fade[:, None] * off[None]
        warm[0] = A_prefix[-1] - ref[0]
        warm[-1] = 0.0
        # Wall times of the nodes: resume (or keep) rate 1 with a ramp from the rate at t_c.
        # The ramp's phase acceleration: at most 1 / stop_time_s, and within the joints' limits on this path.
        accel = phase_acceleration(phases, ref + warm, phi_c, 1.0, self._ramp_limits, 1.0 / self.stop_time_s)
        taus, phis = _phase_profile(phases, phi_c, rate_c, 1.0, accel, 0.02)
        stage, n_eval = None, 0
        if len(phis) >= 2:
            # Nodes at the profile's samples (DMP grid and ramp samples); the modification lives on them.
            node_ref = np.stack([np.interp(phis, t_grid, q_lfd[:, j]) for j in range(q_lfd.shape[1])], axis=1)
            node_warm = np.stack([np.interp(phis, phases, warm[:, j]) for j in range(warm.shape[1])], axis=1)
            times = t_c + taus
            prev = (prefix.t[-2], A_prefix[-2]) if len(prefix.t) >= 2 and prefix.t[-1] > prefix.t[-2] else None
            if len(phis) == 2:  # the last segment, to the goal: nothing to optimize, only to check
                A_new = node_ref + node_warm
                ok = self._clear(A_new, times, mscene, centres, V, t)
                stage, n_eval, A_new = ("warm", 0, A_new) if ok else (None, 0, None)
            else:
                # A share of what is left of the budget is kept for a stop or an evasion, should the search fail
                # (of what is left: a first call that spent most of its budget loading still searches).
                search_deadline = deadline - EVADE_SHARE * max(deadline - self.clock(), 0.0)
                stage, n_eval, A_new = self._search.optimize(
                    node_ref, node_warm, times, prev, mscene, centres, V, t, search_deadline, self._amax
                )
            if stage is not None:
                self._store(phis, A_new)
                Q = robot.configuration(A_new)
                new = Motion(
                    t=np.concatenate([prefix.t, times[1:]]),
                    q=np.vstack([prefix.q, Q[1:]]),
                    phase=np.concatenate([prefix.phase, phis[1:]]),
                    status=CLEAR,
                    t_commit=t_c,
                    duration=T,
                )
                return self._finish_report(new, CLEAR, stage, t0, mscene, centres, V, t, n_eval, clear=True)
        return self._stop(old, prefix, t, t_c, rate_c, mscene, centres, V, t0, n_eval, deadline)

    def _store(self, phis, A):
        """Keep the new path as the modification on the DMP's grid (for the next warm start)."""
        t_grid = self._t_lfd
        after = t_grid >= phis[0]
        for j in range(A.shape[1]):
            self._mod[after, j] = np.interp(t_grid[after], phis, A[:, j]) - self._q_lfd[after, j]

    def _stop(self, old, prefix, t, t_c, rate_c, mscene, centres, V, t0, n_eval, deadline) -> Motion:
        """The last command to t_c, then the phase rate decelerates to zero along the same path.

        The stop is checked only if the check fits in what is left of the budget (it is returned
        either way: there is nothing else to return); ``report["stop_clear"]`` is None otherwise.
        """
        phi_c = float(prefix.phase[-1])
        path_phase, path_q = old.phase, old.q
        later = path_phase > phi_c + 1e-12
        A_path = self.robot.angles(path_q)
        accel = phase_acceleration(path_phase, A_path, phi_c, rate_c, self._ramp_limits, 1.0 / self.stop_time_s)
        taus, phis = _phase_profile(path_phase[later], phi_c, rate_c, 0.0, accel, 0.02)
        taus, phis = taus[1:], phis[1:]
        Q = np.stack([np.interp(phis, path_phase, path_q[:, j]) for j in range(path_q.shape[1])], axis=1)
        motion = Motion(
            t=np.concatenate([prefix.t, t_c + taus]),
            q=np.vstack([prefix.q, Q]) if len(Q) else prefix.q,
            phase=np.concatenate([prefix.phase, phis]),
            status=STOP,
            t_commit=t_c,
            duration=self.duration,
        )
        after = motion.t >= t_c - 1e-12
        A = self.robot.angles(motion.q[after])
        clear = self._check.clear(A, motion.t[after], mscene, centres, V, t, self._amax, deadline)
        if clear:
            return self._finish_report(motion, STOP, "stop", t0, mscene, centres, V, t, n_eval, clear=True)
        # The stop is not clear of the predictions (or there was no time to check it): evade, if a clear way
        # out exists within the budget.
        evade = self._evade(prefix, t, t_c, mscene, centres, V, deadline, t0, n_eval, (A, motion.t[after]))
        if evade is not None:
            return evade
        verdict = "unchecked" if clear is None else False
        return self._finish_report(motion, STOP, "stop", t0, mscene, centres, V, t, n_eval, clear=verdict)

    def _resume(self, old, t, t_c, q_now, mscene, centres, V, deadline, t0) -> Motion | None:
        """After an evasion: the rest of it (checked again), then back to the path by a straight move within
        the limits and on to the goal from rest, if all of it is clear; else the evasion kept, if still
        clear; None when neither is (a new stop or evasion from ``t_c``)."""
        robot = self.robot
        t_r = max(float(old.t[-1]), t_c)  # the evasion's end: the arm at rest
        stay = self._prefix(old, t, q_now, t_r)
        A_stay = robot.angles(stay.q)
        after = stay.t >= t_c - 1e-12
        if not self._clear(A_stay[after], stay.t[after], mscene, centres, V, t):
            return None
        way = self._way_back(A_stay[-1], float(stay.phase[-1]), t_r, mscene, centres, V, t, deadline)
        if way is not None:
            phi, taus, A_back = way
            back = Motion(
                t=np.concatenate([stay.t, t_r + taus[1:]]), q=np.vstack([stay.q, robot.configuration(A_back[1:])]),
                phase=np.concatenate([stay.phase, np.full(len(taus) - 1, phi)]), status=EVADE,
                t_commit=t_r + float(taus[-1]), duration=self.duration,
            )  # fmt: skip
            # The way on from the path, from rest; its own search leaves no evasion share (the evasion is kept).
            resumed = self._replan(old, t, back.t_commit, A_back[-1], 0.0, mscene, centres, V, deadline, t0, back)
            if resumed.status == CLEAR:
                report = dict(resumed.report, stage="resume")
                return Motion(t=resumed.t, q=resumed.q, phase=resumed.phase, status=CLEAR, t_commit=t_c,
                              duration=self.duration, report=report)  # fmt: skip
            # The way back alone (checked, with its rest on the path to the horizon): the way on is planned from
            # rest on the path by a later update. Keeping the evasion instead left every later update to plan the
            # way back, its check and the way on in one budget: none was ever left for the way on (#33).
            ret = Motion(t=back.t, q=back.q, phase=back.phase, status=EVADE, t_commit=t_c, duration=self.duration)
            out = self._finish_report(ret, EVADE, "back", t0, mscene, centres, V, t, clear=True)
            out.report["evade"] = dict(old.report.get("evade", {}), back=True)
            return out
        # No straight way back is clear: the way on from where the evasion rests, off the path (joining it later);
        # not from an evasion at the goal, where the way on is the way back (a hold off the path is no arrival).
        phi_r = float(stay.phase[-1])
        resumed = None
        if phi_r < self.duration - 1e-9:
            resumed = self._replan(old, t, t_r, A_stay[-1], 0.0, mscene, centres, V, deadline, t0, stay)
        if resumed is not None and resumed.status == CLEAR:
            return Motion(t=resumed.t, q=resumed.q, phase=resumed.phase, status=CLEAR, t_commit=t_c,
                          duration=self.duration, report=dict(resumed.report, stage="resume"))  # fmt: skip
        held = Motion(t=stay.t, q=stay.q, phase=stay.phase, status=EVADE, t_commit=t_c, duration=self.duration)
        out = self._finish_report(held, EVADE, "evade", t0, mscene, centres, V, t, clear=True)
        out.report["evade"] = dict(old.report.get("evade", {}), kept=True)
        return out

    def _way_back(self, a, phi, t_r, mscene, centres, V, t, deadline):
        """(phase, taus, angles) of the first clear straight move within the limits from rest at ``a`` (time
        ``t_r``) to a point of the path at or after ``phi`` (:meth:`Evasion.rejoin_phases`), held there to the horizon;
        None when none is found within the budget."""
        for k, target in enumerate(self._evasion.rejoin_phases(phi, self.duration)):
            taus, A = rest_to_rest(a, self._path_at(target), self.limits_, EVADE_DT)
            if k > 0 and self.clock() + self._reserve(len(taus)) > deadline:
                return None
            if self._clear(A, t_r + taus, mscene, centres, V, t):
                return target, taus, A
        return None

    @staticmethod
    def _move_end(old: Motion, t_c: float) -> float:
        """The end of the move the command is in at ``t_c`` when it moves without advancing the phase (an
        evasion's way back to the path), else ``t_c``: a new path from a point of it would start from rest."""
        k = int(np.searchsorted(old.t, t_c - 1e-12))
        n = len(old.t)
        while k + 1 < n and old.phase[k + 1] == old.phase[k] and np.any(old.q[k + 1] != old.q[k]):
            k += 1
        return max(float(old.t[k]), t_c) if k < n else t_c

    def _finish_move(self, old, t, t_c, t_end, q_now, mscene, centres, V, deadline, t0) -> Motion:
        """The command up to the end of its move (checked again from ``t_c``), then on from rest; an evasion
        from ``t_c`` when the move is no longer clear; the command kept, not clear, when neither is found."""
        robot = self.robot
        ext = self._prefix(old, t, q_now, t_end)
        after = ext.t >= t_c - 1e-12
        if self._clear(robot.angles(ext.q[after]), ext.t[after], mscene, centres, V, t):
            return self._replan(old, t, t_end, q_now, 0.0, mscene, centres, V, deadline, t0, prefix=ext)
        prefix = self._prefix(old, t, q_now, t_c)
        kept = self._prefix(old, t, q_now, max(float(old.t[-1]), t_c))
        after = kept.t >= t_c - 1e-12
        evade = self._evade(
            prefix, t, t_c, mscene, centres, V, deadline, t0, fallback=(robot.angles(kept.q[after]), kept.t[after])
        )
        if evade is not None:
            return evade
        return self._finish_report(kept, STOP, "stop", t0, mscene, centres, V, t, clear=False)

    def _path_at(self, phi) -> np.ndarray:
        """The current path's angles at DMP time ``phi`` (the LfD plus the last modification)."""
        P = self._q_lfd + self._mod
        return np.array([np.interp(phi, self._t_lfd, P[:, j]) for j in range(P.shape[1])])

    def _evade(self, prefix, t, t_c, mscene, centres, V, deadline, t0, n_eval=0, fallback=None) -> Motion | None:
        """A clear move from the commit point (with the command's velocity there) to a rest pose out of the
        predicted spheres, within the robot's limits (Ruckig); None when none is found within the budget.

        ``fallback``: the angles and times (from ``t_c``) of the motion returned otherwise, a stop or a hold
        that is not clear. When no move is clear, the move whose :meth:`MotionCheck.gap` (the distance to the
        point predictions) is larger than the fallback's by :data:`BETTER_GAP` is returned instead, as an
        evasion that is not clear (``report["checked_clear"]`` False): a stop known to be in a sphere's way
        is the worse choice."""
        robot = self.robot
        A_prefix = robot.angles(prefix.q)
        a_c, phi_c = A_prefix[-1], float(prefix.phase[-1])
        v_c = np.zeros(len(a_c))
        if len(prefix.t) >= 2 and prefix.t[-1] > prefix.t[-2]:
            v_c = (A_prefix[-1] - A_prefix[-2]) / (prefix.t[-1] - prefix.t[-2])
        targets = self._evasion.targets(mscene, a_c, centres, V, self._amax, t, t_c, self._path_at, phi_c)
        best = None  # (gap, kind, target, taus, A) of the best move that is not clear
        for kind, target in targets:
            if self.clock() + 2e-3 > deadline:
                break
            try:
                taus, A = rest_to_rest(a_c, target, self.limits_, EVADE_DT, v0=v_c, bounds=(robot.lower, robot.upper))
            except LfdPsoError:  # ruckig finds no move from this state within the limits and bounds
                continue
            ok = self._check.clear(A, t_c + taus, mscene, centres, V, t, self._amax, deadline)
            if not ok:
                if ok is False and fallback is not None and self.clock() + 3e-3 < deadline:
                    g = self._check.gap(A, t_c + taus, mscene, centres, V, t)
                    best = max(best, (g, kind, target, taus, A), key=lambda b: -np.inf if b is None else b[0])
                continue
            return self._evasion_motion(prefix, t, t_c, kind, target, taus, A, mscene, centres, V, t0, n_eval, True)
        if best is not None and self.clock() + 2e-3 < deadline:
            base = self._check.gap(fallback[0], fallback[1], mscene, centres, V, t)
            if best[0] > base + BETTER_GAP:
                out = self._evasion_motion(prefix, t, t_c, *best[1:], mscene, centres, V, t0, n_eval, False)
                out.report["evade"].update(gap_m=float(best[0]), fallback_gap_m=float(base))
                return out
        return None

    def _evasion_motion(self, prefix, t, t_c, kind, target, taus, A, mscene, centres, V, t0, n_eval, clear):
        robot, phi_c = self.robot, float(prefix.phase[-1])
        motion = Motion(
            t=np.concatenate([prefix.t, t_c + taus[1:]]), q=np.vstack([prefix.q, robot.configuration(A[1:])]),
            phase=np.concatenate([prefix.phase, np.full(len(taus) - 1, phi_c)]), status=EVADE, t_commit=t_c,
            duration=self.duration,
        )  # fmt: skip
        out = self._finish_report(motion, EVADE, "evade", t0, mscene, centres, V, t, n_eval, clear=clear)
        out.report["evade"] = dict(kind=kind, target=[float(x) for x in target], duration_s=float(taus[-1]))
        return out

    def _dense(self, A, times, V):
        return self._check.dense(A, times, V)

    def _reserve(self, n_nodes) -> float:
        return self._check.reserve(n_nodes)

    def _clear(self, A, times, mscene, centres, V, t) -> bool:
        """The exact check (:meth:`MotionCheck.clear`) against the current obstacles' grown predictions."""
        return self._check.clear(A, times, mscene, centres, V, t, self._amax)

    def _finish_report(self, motion, status, stage, t0, mscene, centres, V, t, n_eval=0, clear=None) -> Motion:
        """The motion with its status and report; ``clear`` None: check it from ``t_commit`` on
        ("unchecked": not checked, for want of time)."""
        if clear is None:
            A = self.robot.angles(motion.q)
            after = motion.t >= motion.t_commit - 1e-12
            clear = self._clear(A[after], motion.t[after], mscene, centres, V, t)
        clear = None if clear == "unchecked" else bool(clear)
        report = dict(stage=stage, n_evaluations=int(n_eval), checked_clear=clear, latency_s=self.clock() - t0)
        if status == EVADE:
            report["reason"] = "no motion to the goal clear of the predicted obstacles: evading them"
        if status == STOP:
            report["stop_clear"] = clear  # None: no time was left to check it
            report["reason"] = (
                "the arm at rest is within r_safe of the predicted obstacles"
                if stage == "hold"
                else "no motion clear of the predicted obstacles was found within the budget"
            )
        return Motion(
            t=motion.t, q=motion.q, phase=motion.phase, status=status, t_commit=motion.t_commit,
            duration=self.duration, report=report,
        )  # fmt: skip
