"""Inverse kinematics of a :class:`~lfdpso_pin.robot.Robot`: the solver interface, and damped least squares.

A robot owns its solver (``robot.ik_solver``) and delegates ``Robot.ik``, ``ik_path``, ``ik_null_space``
(and ``ik_attempt``, ``ik_target``, ``ik_errors``) to it, after converting configurations to joint
angles. :class:`IKSolver` is the interface, built from the model, the frame and the joint limits given
explicitly: a solver implements :meth:`IKSolver.closest` (the closest solution it finds, its error and
whether it is a real miss); the checked targets, the errors, the task's null space, the strict
:meth:`IKSolver.solve` and the warm-started :meth:`IKSolver.solve_path` are shared, and so is
:meth:`IKSolver.solutions` (every solution found, checked, with how: by default a search of
:meth:`closest` from spread restarts; a closed form lists its branches instead, see
:mod:`lfdpso_pin.world.ik_solutions`).
:class:`DampedLeastSquaresIK` is the default solver. FK and Jacobians are Pinocchio's; the DLS
iteration, its limits handling, its stationarity test and the null space of the task are ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._base.thread_data import ThreadData
from .._base.validation import as_array, check_positive
from ..errors import IKNotConvergedError, RobotLoadError, UnreachableError
from .ik_solutions import IKSolutions, revolute_mask, search

__all__ = ["PoseTarget", "IKSolver", "DampedLeastSquaresIK"]

#: Iterations of one damped-least-squares descent by default.
MAX_ITER = 2000


@dataclass(frozen=True)
class PoseTarget:
    """A pose IK target (:meth:`Robot.ik`): position (3,), rotation (3, 3), metres per radian ``weight``."""

    position: np.ndarray
    rotation: np.ndarray
    weight: float = 0.1


def _describe(target) -> str:
    if isinstance(target, PoseTarget):
        quat = pin.SE3ToXYZQUAT(pin.SE3(target.rotation, target.position))[3:]
        return (
            f"target pose {np.array2string(target.position, precision=4)} m, quaternion (x y z w) "
            f"{np.array2string(quat, precision=4)}"
        )
    return f"target {np.array2string(target, precision=4)} m"


class IKSolver:
    """The inverse kinematics a :class:`~lfdpso_pin.robot.Robot` delegates to (``robot.ik_solver``).

    Finds joint angles (nv) that put one frame of a Pinocchio model at a target, a position (3,) or
    a pose (:class:`PoseTarget`, from a ``pinocchio.SE3``), within the joint limits. A solver
    implements :meth:`closest`; the rest is shared. ``Robot(..., ik_solver=factory)`` builds its
    solver as ``factory(model, frame_id, lower, upper, configuration=..., posture=..., name=...)``
    (a subclass of this one, or a ``functools.partial`` of one with its own options).

    Parameters
    ----------
    model : pinocchio.Model
        Used read-only: the solver computes in a Data of its own per thread, never shared.
    frame_id : int
        The frame to place (the robot's end effector).
    lower, upper : ndarray, (nv,)
        Joint-angle limits (``-inf`` / ``+inf`` for continuous joints).
    configuration : callable
        Joint angles (nv,) -> Pinocchio configuration (nq,) (:meth:`Robot.configuration`).
    posture : ndarray, (nv,), optional
        A reference posture (the robot's ``q_ref``).
    name : str
        The robot's name, for messages.
    """

    #: The solver's name in reports (``IKSolutions.solver``).
    label = "IK"
    #: The target kinds :meth:`solutions` solves itself (``"pose"``, ``"position"``).
    kinds: tuple[str, ...] = ("pose", "position")
    #: True when :meth:`solutions` lists every branch (a closed form): no solution proves the target unreachable.
    complete = False
    #: :meth:`solutions`' search by default: restarts, solutions wanted, CPU budget (s), the restarts' seed.
    SEARCH = {"restarts": 64, "max_solutions": 1, "time_budget": 0.1, "seed": 0}

    def __init__(self, model, frame_id: int, lower, upper, *, configuration, posture=None, name: str = "robot"):
        self._model, self._frame_id = model, int(frame_id)
        self._lower, self._upper = lower, upper
        self._configuration, self._posture, self._name = configuration, posture, name
        self._data = ThreadData(model)
        self.revolute = revolute_mask(model)  # the joints with a 2π period

    @classmethod
    def for_robot(cls, robot, **options):
        """This solver for ``robot`` (its model, end-effector frame, limits, ``q_ref``), with ``options``."""
        return cls(
            robot.model, robot.ee_frame_id, robot.lower, robot.upper, configuration=robot.configuration,
            posture=robot.q_ref, name=robot.name, **options,
        )  # fmt: skip

    @property
    def model(self):
        """The Pinocchio model (read-only)."""
        return self._model

    @property
    def frame_id(self) -> int:
        """The frame it places (read-only)."""
        return self._frame_id

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint-angle limits ``(lower, upper)`` (read-only)."""
        return self._lower, self._upper

    # ------------------------------------------------------------------ what a solver implements
    def closest(self, target, q0, *, tol: float, restarts: int = 8, seed: int = 0, **options):
        """The closest solution found for a checked ``target`` (:meth:`target`) from angles ``q0`` (nv,).

        Returns ``(angles (nv,), error, stationary)``: the error is the task error's norm (metres;
        weighted for a pose, see :class:`DampedLeastSquaresIK`); ``stationary`` tells that the miss
        is real (no allowed motion reduces the error), not a lack of iterations. ``restarts`` and
        ``seed``: further seeded attempts while the error is above ``tol`` (an analytic solver may
        ignore them).
        """
        raise NotImplementedError(f"{type(self).__name__} does not implement closest()")

    def _still_converging(self, what: str, gap: str, tol: float, options) -> str:
        """The message of an :class:`IKNotConvergedError` (a miss that was not stationary)."""
        return (
            f"IK did not converge for {what} on {self._name}: {gap} from it (tolerance {tol * 1000:.3g} mm) "
            "and still improving, so the target looks reachable; raise tol"
        )

    def solutions(
        self,
        target,
        start,
        *,
        tol: float = 1e-6,
        seeds=None,
        restarts: int | None = None,
        max_solutions: int | None = None,
        time_budget: float | None = None,
        seed: int | None = None,
        first=None,
    ) -> IKSolutions:
        """Every solution found for a checked ``target`` within the limits, checked by FK, with how it was found.

        By default a search (:func:`lfdpso_pin.world.ik_solutions.search`): :meth:`closest` without
        restarts from ``start`` (angles, nv), each of ``seeds`` (m, nv), then ``restarts`` points of a
        seeded Latin hypercube, until ``max_solutions``, saturation or the CPU ``time_budget`` (defaults:
        :attr:`SEARCH`). Every solution is on the turns nearest ``start`` (the 2π rule). A closed form
        lists its branches instead, and ignores the search's options. ``first``: the descent from the start
        of an earlier search of the same target, start and ``tol`` (its ``start_descent``), not run again.
        """
        opts = dict(self.SEARCH)
        given = {"restarts": restarts, "max_solutions": max_solutions, "time_budget": time_budget, "seed": seed}
        opts.update({k: v for k, v in given.items() if v is not None})
        return search(self, target, np.asarray(start, dtype=float), tol=tol, seeds=seeds, first=first, **opts)

    # ------------------------------------------------------------------ shared
    def solve(self, target, q0, *, tol: float = 1e-6, orientation_weight: float = 0.1, **options) -> np.ndarray:
        """Joint angles (nv,) within ``tol`` of ``target`` (array (3,) or ``pinocchio.SE3``) from angles ``q0``.

        ``options`` are :meth:`closest`'s. Raises :class:`UnreachableError` for a real miss (the
        message gives the distance in mm), :class:`IKNotConvergedError` when the best attempt was
        still converging.
        """
        target = self.target(target, orientation_weight)
        best_q, best_err, stuck = self.closest(target, q0, tol=tol, **options)
        if not best_err <= tol:  # NaN (a target so far that the step overflowed) is a failure too
            self._raise_miss(_describe(target), best_err, stuck, tol, options, self.errors(target, best_q))
        return best_q

    def attempt(self, target, q0, *, tol: float = 1e-6, **options):
        """One attempt of :meth:`solve` from angles ``q0``, without restarts and without raising:
        ``(angles (nv,), error, stationary)`` as :meth:`closest`."""
        return self.closest(self.target(target), q0, tol=tol, restarts=0, **options)

    def solve_path(self, targets, q0, *, strict: bool = True, tol: float = 1e-6, guesses=None, **kwargs):
        """IK of positions (N, 3) from angles ``q0``, each warm-started from the previous solution (or its guess).

        ``guesses``: angles (N, nv) or None. See :meth:`Robot.ik_path`; ``kwargs`` are :meth:`closest`'s.
        """
        targets = as_array(targets, "targets", (None, 3))
        q = q0
        if guesses is not None and len(guesses) != len(targets):
            raise RobotLoadError(f"guesses must hold one configuration per target ({len(targets)}), got {len(guesses)}")
        restarts = kwargs.pop("restarts", 8) if strict else 0
        out = np.empty((len(targets), len(self._lower)))
        errors = np.empty(len(targets))
        for n, p in enumerate(targets):
            best = None
            if guesses is not None:
                best = self.closest(p, guesses[n], tol=tol, restarts=0, **kwargs)
            if best is None or not best[1] <= tol:
                warm = self.closest(p, q, tol=tol, restarts=restarts, **kwargs)
                best = warm if best is None or warm[1] <= best[1] else best
            q, errors[n], stuck = best
            if strict and not errors[n] <= tol:
                self._raise_miss(
                    f"waypoint {n}: target {np.array2string(p, precision=4)} m", errors[n], stuck, tol, kwargs
                )
            out[n] = q
        return out if strict else (out, errors)

    def target(self, target, orientation_weight: float = 0.1):
        """A checked IK target: a position (3,) array, or a :class:`PoseTarget` of a ``pinocchio.SE3``."""
        if isinstance(target, PoseTarget):
            return target
        if isinstance(target, pin.SE3):
            return PoseTarget(
                as_array(target.translation, "target translation", (3,)).copy(),
                as_array(target.rotation, "target rotation", (3, 3)).copy(),
                check_positive(orientation_weight, "orientation_weight"),
            )
        return as_array(target, "target", (3,))

    def null_space(self, target, q) -> np.ndarray:
        """Orthonormal basis (k, nv) of the joint motions that leave the IK task unchanged to first order at ``q``.

        ``q`` is a configuration (nq,). The null space of the task Jacobian (the end-effector frame's
        world-aligned Jacobian, its angular rows weighted as in :class:`DampedLeastSquaresIK` for a pose
        target), from its SVD: the rows of ``V^T``
        past its numerical rank (singular values below 1e-9 of the largest). A motion ``V^T c`` moves the
        arm along its self-motion manifold (7-DoF arm, pose target: k = 1 away from singularities).
        """
        target = self.target(target)
        J = self._task_jacobian(target, q)
        _, sv, Vt = np.linalg.svd(J)
        rank = int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))
        return Vt[rank:]

    @np.errstate(over="ignore", invalid="ignore")  # an absurd target (1e305 m) has an inf error, silently
    def errors(self, target, a) -> tuple[float, float | None]:
        """Position error (m) and, for a pose target, orientation error (rad) of angles ``a``."""
        _, e = self._ee_error(target, a)
        if isinstance(target, PoseTarget):
            return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]) / target.weight)
        return float(np.linalg.norm(e)), None

    def _raise_miss(self, what: str, err: float, stuck: bool, tol: float, options, errors=None):
        dp, dr = errors if errors is not None else (err, None)
        gap = f"{dp * 1000:.3g} mm" + ("" if dr is None else f" and {dr:.3g} rad")
        if stuck:
            raise UnreachableError(
                f"{what} is unreachable for {self._name}: closest end-effector "
                f"{'position' if dr is None else 'pose'} within the joint limits is {gap} away"
            )
        raise IKNotConvergedError(self._still_converging(what, gap, tol, options))

    def _ee_error(self, target, a):
        """Configuration of angles ``a`` and its task error: ``p* - p``, or for a pose
        ``[p* - p, w R log3(R^T R*)]`` (world axes; see :class:`DampedLeastSquaresIK`)."""
        q = self._configuration(a)
        data = self._data.get()
        pin.forwardKinematics(self._model, data, q)
        M = pin.updateFramePlacement(self._model, data, self._frame_id)
        if isinstance(target, PoseTarget):
            R = M.rotation
            e = np.empty(6)
            e[:3] = target.position - M.translation
            e[3:] = target.weight * (R @ pin.log3(R.T @ target.rotation))
            return q, e
        return q, target - M.translation

    def _task_jacobian(self, target, q):
        J = pin.computeFrameJacobian(self._model, self._data.get(), q, self._frame_id, pin.LOCAL_WORLD_ALIGNED)
        if isinstance(target, PoseTarget):
            J = J.copy()
            J[3:] *= target.weight
            return J
        return J[:3]


class DampedLeastSquaresIK(IKSolver):
    """Position or pose inverse kinematics by damped least squares on Pinocchio frame Jacobians.

    (Its :meth:`solutions` is the base's search of :meth:`closest`, 2000 iterations per descent at most:
    :class:`~lfdpso_pin.world.ik_numeric.LevenbergMarquardtIK` is the faster search.)

    Each step solves ``dq = J^T (J J^T + lambda^2 I)^-1 e`` for the task error ``e`` over
    the joints that are free to move (a joint at a limit that the step would push further out
    is held, so the iteration converges to the closest point within the limits instead of
    stalling against them), then clips into the limits. Redundant arms may add a pull towards
    the posture (the robot's ``q_ref``; ``posture_gain``) projected exactly onto the null space of ``J``, so that it
    never disturbs the position task and the goal-to-angles map is smooth. The iteration runs
    until the error is within ``tol``, stops decreasing, or ``max_iter``; if the warm start
    fails, seeded random restarts are tried.

    For a pose (``pinocchio.SE3`` target) the task is 6-D, in the world frame throughout:
    ``e = [p* - p, w R log3(R^T R*)]`` against the frame Jacobian in ``LOCAL_WORLD_ALIGNED``
    (linear velocity of the frame origin and angular velocity, both in world axes), whose
    angular rows are scaled by the same ``w``. ``log3(R^T R*)`` is the rotation still to make,
    in the frame's own axes; ``R`` maps it to world axes, where the angular Jacobian lives.
    ``w = orientation_weight`` (m/rad) makes one radian of orientation error count as ``w``
    metres, so that ``tol`` bounds both: the default 0.1 m/rad is 1 mm per 0.01 rad, the
    planner's default tolerances.

    Options of :meth:`closest` (and so of ``Robot.ik``): ``tol`` (m), ``max_iter``, ``damping``
    (``lambda``), ``posture_gain``, ``restarts``, ``seed``; ``Robot.ik`` adds ``orientation_weight``.
    """

    label = "damped least squares"
    #: Stationarity test of a miss: the cosine between the error and the closest allowed joint motion.
    _STATIONARY = 1e-6

    def closest(
        self, target, q0, *, tol=1e-6, max_iter=MAX_ITER, damping=1e-3, posture_gain=0.0, restarts=8, seed=0
    ) -> tuple[np.ndarray, float, bool]:
        """The closest solution found: a descent from ``q0``, then up to ``restarts`` seeded random ones.

        See :class:`DampedLeastSquaresIK` for the descent; returns ``(angles, error, stationary)``
        as :meth:`IKSolver.closest`.
        """
        q, err, stuck = self._dls(target, np.clip(q0, self._lower, self._upper), tol, max_iter, damping, posture_gain)
        best = (q, err, stuck)
        if restarts <= 0 or err <= tol:
            # Converged (or no restarts asked): no generator to seed. A path's IK asks this per waypoint, and
            # seeding one costs more than its descent.
            return best
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self._lower), self._lower, -np.pi)
        hi = np.where(np.isfinite(self._upper), self._upper, np.pi)
        for _ in range(restarts):
            if best[1] <= tol:
                break
            q, err, stuck = self._dls(target, rng.uniform(lo, hi), tol, max_iter, damping, posture_gain)
            if err < best[1]:
                best = (q, err, stuck)
        return best

    def _still_converging(self, what: str, gap: str, tol: float, options) -> str:
        max_iter = options.get("max_iter", MAX_ITER)
        return (
            f"IK did not converge for {what} on {self._name}: {gap} from it after {max_iter} iterations "
            f"(tolerance {tol * 1000:.3g} mm) and still improving, so the target looks reachable; "
            "raise max_iter or tol"
        )

    @np.errstate(over="ignore", invalid="ignore")  # an absurd target (1e305 m) ends as an error, silently
    def _dls(self, target, a, tol, max_iter, damping, posture_gain, max_step=0.2):
        """DLS on joint angles ``a`` (nv,). Returns ``(angles, error, stationary)``.

        Every step must lower the error (backtracking by halves), so the error is monotone and a
        step that cannot lower it, at any length, marks a stationary point within the limits:
        then the miss is a real distance, not a lack of iterations.
        """
        # Norms as sqrt(x @ x) and no SVD per step: numpy's norm() costs more than the FK here.
        lam2 = damping**2
        lo, hi = self._lower, self._upper
        lo_in, hi_in = lo + 1e-12, hi - 1e-12  # a joint this close to a limit is at it
        damp = lam2 * np.eye(6 if isinstance(target, PoseTarget) else 3)
        q, e = self._ee_error(target, a)
        err = math.sqrt(e @ e)
        history = []
        for _ in range(max_iter):
            if err <= tol:
                return a, err, False
            history.append(err)
            if len(history) > 100 and history[-101] - err < 1e-2 * history[-101]:
                # Under 1 % progress in 100 steps: creeping along a limit (zigzag between held sets),
                # which converges to a point within the limits at a real distance. Converging IK gains
                # orders of magnitude in 100 steps.
                return a, err, True
            J = self._task_jacobian(target, q)
            # Hold the joints at a limit that the descent direction J^T e pushes further out.
            g = J.T @ e
            held = ((a <= lo_in) & (g < 0)) | ((a >= hi_in) & (g > 0))
            Jf = J * ~held
            # Stationary: no allowed motion reduces the error to first order (the Frobenius norm bounds
            # the spectral one from above, by at most sqrt(3) or sqrt(6)).
            gf = Jf.T @ e
            if math.sqrt(gf @ gf) <= self._STATIONARY * max(math.sqrt(np.vdot(Jf, Jf)), 1e-300) * err:
                return a, err, True
            task = Jf.T @ np.linalg.solve(Jf @ Jf.T + damp, e)
            steps = [task]
            if posture_gain > 0.0:
                # Exact null-space projector of the free Jacobian (SVD), so the pull has no first-order
                # effect on the position: a damped projector leaks lambda^2 / sigma^2 of it into the task.
                _, sv, Vt = np.linalg.svd(Jf)
                V = Vt[: int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))]
                pull = posture_gain * (self._posture - a) * ~held
                steps.insert(0, task + pull - V.T @ (V @ pull))
            accepted = False
            for da in steps:
                # A bounded step keeps far targets from flinging the arm onto another IK branch.
                big = np.abs(da).max()
                if not math.isfinite(big):  # a target ~1e305 m away overflows the step: stop, report err
                    return a, err, True
                if big > max_step:
                    da = da * (max_step / big)
                for _ in range(30):
                    a_new = np.minimum(np.maximum(a + da, lo), hi)  # np.clip's values, without its wrappers
                    q_new, e_new = self._ee_error(target, a_new)
                    err_new = math.sqrt(e_new @ e_new)
                    if err_new < err:
                        accepted = True
                        break
                    da = 0.5 * da
                if accepted:
                    break
            if not accepted:
                # No step along the descent direction lowers the error: a (numerically) stationary point.
                return a, err, True
            a, q, e, err = a_new, q_new, e_new, err_new
        return a, err, False
