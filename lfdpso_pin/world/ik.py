"""Inverse kinematics of a :class:`~lfdpso_pin.robot.Robot`: damped least squares on positions and poses.

Private: a mixin of :class:`~lfdpso_pin.robot.Robot` (its methods are the robot's), split from
``robot.py`` by concern. FK and Jacobians are Pinocchio's; the DLS iteration, its limits handling, its
stationarity test and the null space of the task are ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import IKNotConvergedError, RobotLoadError, UnreachableError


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


class InverseKinematics:
    """Mixin of :class:`~lfdpso_pin.robot.Robot`: IK of a target (:meth:`ik`) or a path, and its null space."""

    #: Stationarity test of a miss: the cosine between the error and the closest allowed joint motion.
    _STATIONARY = 1e-6

    def ik(
        self,
        target,
        q0=None,
        *,
        tol: float = 1e-6,
        max_iter: int = 2000,
        damping: float = 1e-3,
        posture_gain: float = 0.0,
        restarts: int = 8,
        seed: int = 0,
        orientation_weight: float = 0.1,
    ) -> np.ndarray:
        """Position or pose inverse kinematics by damped least squares on Pinocchio frame Jacobians.

        Each step solves ``dq = J^T (J J^T + lambda^2 I)^-1 e`` for the task error ``e`` over
        the joints that are free to move (a joint at a limit that the step would push further out
        is held, so the iteration converges to the closest point within the limits instead of
        stalling against them), then clips into the limits. Redundant arms may add a pull towards
        ``q_ref`` (``posture_gain``) projected exactly onto the null space of ``J``, so that it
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

        Parameters
        ----------
        target : array_like (3,), or pinocchio.SE3
            End-effector position (metres), or placement of the end-effector frame in the world.
        q0 : array_like, (nv,) angles or (nq,) configuration, optional
            Warm start; ``q_ref`` by default.
        tol : float
            Tolerance in metres on the position error, or on the weighted 6-D error of a pose.
        orientation_weight : float, default 0.1
            Metres per radian of orientation error (pose targets).

        Returns
        -------
        ndarray, (nv,)
            Joint angles.

        Raises
        ------
        UnreachableError
            If the closest end-effector position within the joint limits is a real distance away:
            every attempt ended where no allowed joint motion reduces the error (the message gives
            the distance in mm).
        IKNotConvergedError
            (a subclass of ``UnreachableError``) if the best attempt was still converging when it
            stopped: the target looks reachable, but it was not reached within ``tol`` in
            ``max_iter`` iterations; raise ``max_iter`` or ``tol``.
        """
        target = self.ik_target(target, orientation_weight)
        q0 = self.q_ref if q0 is None else self.angles(self._config(q0, "q0", batch=False))
        best_q, best_err, stuck = self._ik_best(target, q0, tol, max_iter, damping, posture_gain, restarts, seed)
        if not best_err <= tol:  # NaN (a target so far that the step overflowed) is a failure too
            self._raise_miss(_describe(target), best_err, stuck, tol, max_iter, self.ik_errors(target, best_q))
        return best_q

    def ik_attempt(self, target, q0, *, tol: float = 1e-6, max_iter: int = 2000, damping: float = 1e-3):
        """One DLS descent of :meth:`ik` from ``q0``, without restarts and without raising.

        Returns ``(angles (nv,), error, stationary)``: the error is the task error's norm (metres;
        weighted for a pose, see :meth:`ik`), ``stationary`` tells that the descent ended where no
        allowed motion reduces it (a real miss, not a lack of iterations).
        """
        target = self.ik_target(target)
        q0 = np.clip(self.angles(self._config(q0, "q0", batch=False)), self.lower, self.upper)
        return self._dls(target, q0, tol, max_iter, damping, 0.0)

    def ik_target(self, target, orientation_weight: float = 0.1):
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

    def ik_null_space(self, target, a) -> np.ndarray:
        """Orthonormal basis (k, nv) of the joint motions that leave the IK task unchanged to first order at ``a``.

        The null space of the task Jacobian (the end-effector frame's world-aligned Jacobian, its
        angular rows weighted as in :meth:`ik` for a pose target), from its SVD: the rows of ``V^T``
        past its numerical rank (singular values below 1e-9 of the largest). A motion ``V^T c`` moves the
        arm along its self-motion manifold (7-DoF arm, pose target: k = 1 away from singularities).
        """
        target = self.ik_target(target)
        J = self._task_jacobian(target, self._config(a, "a", batch=False))
        _, sv, Vt = np.linalg.svd(J)
        rank = int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))
        return Vt[rank:]

    @np.errstate(over="ignore", invalid="ignore")  # an absurd target (1e305 m) has an inf error, silently
    def ik_errors(self, target, a) -> tuple[float, float | None]:
        """Position error (m) and, for a pose target, orientation error (rad) of angles ``a``."""
        _, e = self._ee_error(target, a)
        if isinstance(target, PoseTarget):
            return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]) / target.weight)
        return float(np.linalg.norm(e)), None

    def _raise_miss(self, what: str, err: float, stuck: bool, tol: float, max_iter: int, errors=None):
        dp, dr = errors if errors is not None else (err, None)
        gap = f"{dp * 1000:.3g} mm" + ("" if dr is None else f" and {dr:.3g} rad")
        if stuck:
            raise UnreachableError(
                f"{what} is unreachable for {self.name}: closest end-effector "
                f"{'position' if dr is None else 'pose'} within the joint limits is {gap} away"
            )
        raise IKNotConvergedError(
            f"IK did not converge for {what} on {self.name}: {gap} from it after {max_iter} iterations "
            f"(tolerance {tol * 1000:.3g} mm) and still improving, so the target looks reachable; "
            "raise max_iter or tol"
        )

    def _ik_best(self, target, q0, tol=1e-6, max_iter=2000, damping=1e-3, posture_gain=0.0, restarts=8, seed=0):
        """The closest IK solution found, its position error, and whether that attempt ended at a stationary point."""
        q, err, stuck = self._dls(target, np.clip(q0, self.lower, self.upper), tol, max_iter, damping, posture_gain)
        best = (q, err, stuck)
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        for _ in range(restarts):
            if best[1] <= tol:
                break
            q, err, stuck = self._dls(target, rng.uniform(lo, hi), tol, max_iter, damping, posture_gain)
            if err < best[1]:
                best = (q, err, stuck)
        return best

    def _ee_error(self, target, a):
        """Configuration of angles ``a`` and its task error: ``p* - p``, or for a pose
        ``[p* - p, w R log3(R^T R*)]`` (world axes; see :meth:`ik`)."""
        q = self.configuration(a)
        data = self._kin_data()
        pin.forwardKinematics(self.model, data, q)
        M = pin.updateFramePlacement(self.model, data, self.ee_frame_id)
        if isinstance(target, PoseTarget):
            R = M.rotation
            e = np.empty(6)
            e[:3] = target.position - M.translation
            e[3:] = target.weight * (R @ pin.log3(R.T @ target.rotation))
            return q, e
        return q, target - M.translation

    def _task_jacobian(self, target, q):
        J = pin.computeFrameJacobian(self.model, self._kin_data(), q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        if isinstance(target, PoseTarget):
            J = J.copy()
            J[3:] *= target.weight
            return J
        return J[:3]

    @np.errstate(over="ignore", invalid="ignore")  # an absurd target (1e305 m) ends as an error, silently
    def _dls(self, target, a, tol, max_iter, damping, posture_gain, max_step=0.2):
        """DLS on joint angles ``a`` (nv,). Returns ``(angles, error, stationary)``.

        Every step must lower the error (backtracking by halves), so the error is monotone and a
        step that cannot lower it, at any length, marks a stationary point within the limits:
        then the miss is a real distance, not a lack of iterations.
        """
        # Norms as sqrt(x @ x) and no SVD per step: numpy's norm() costs more than the FK here.
        lam2 = damping**2
        lo, hi = self.lower, self.upper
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
            held = ((a <= lo + 1e-12) & (g < 0)) | ((a >= hi - 1e-12) & (g > 0))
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
                pull = posture_gain * (self.q_ref - a) * ~held
                steps.insert(0, task + pull - V.T @ (V @ pull))
            accepted = False
            for da in steps:
                # A bounded step keeps far targets from flinging the arm onto another IK branch.
                big = np.abs(da).max()
                if not np.isfinite(big):  # a target ~1e305 m away overflows the step: stop, report err
                    return a, err, True
                if big > max_step:
                    da = da * (max_step / big)
                for _ in range(30):
                    a_new = np.clip(a + da, lo, hi)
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

    def ik_path(self, targets, q0=None, *, strict: bool = True, tol: float = 1e-6, guesses=None, **kwargs):
        """IK of a sequence of positions (N, 3) -> joint angles (N, nv), each warm-started from the previous one.

        Parameters
        ----------
        strict : bool, default True
            Raise for an unreachable waypoint. With ``False``, return ``(Q, errors)``: the closest
            angles for every waypoint and its position error in metres.
        guesses : array_like, (N, nq), optional
            A configuration per waypoint to start its IK from instead of the previous waypoint's
            solution (e.g. the LfD's configurations, when the targets are a small modification of
            its end-effector path: most waypoints then converge in a step or none). A waypoint
            whose guess misses the tolerance is solved again from the previous solution, and the
            closer of the two is kept.

        Raises
        ------
        UnreachableError
            With ``strict``, naming the first waypoint that cannot be reached
            (:class:`IKNotConvergedError` if it was still converging).
        """
        targets = as_array(targets, "targets", (None, 3))
        q = self.q_ref if q0 is None else self.angles(self._config(q0, "q0", batch=False))
        if guesses is not None:
            guesses = self.angles(self._config(guesses, "guesses", batch=True))
            if len(guesses) != len(targets):
                raise RobotLoadError(
                    f"guesses must hold one configuration per target ({len(targets)}), got {len(guesses)}"
                )
        restarts = kwargs.pop("restarts", 8) if strict else 0
        max_iter = kwargs.get("max_iter", 2000)
        out = np.empty((len(targets), self.nv))
        errors = np.empty(len(targets))
        for n, p in enumerate(targets):
            best = None
            if guesses is not None:
                best = self._ik_best(p, guesses[n], tol=tol, restarts=0, **kwargs)
            if best is None or not best[1] <= tol:
                warm = self._ik_best(p, q, tol=tol, restarts=restarts, **kwargs)
                best = warm if best is None or warm[1] <= best[1] else best
            q, errors[n], stuck = best
            if strict and not errors[n] <= tol:
                self._raise_miss(
                    f"waypoint {n}: target {np.array2string(p, precision=4)} m", errors[n], stuck, tol, max_iter
                )
            out[n] = q
        return out if strict else (out, errors)
