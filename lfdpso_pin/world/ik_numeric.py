"""Numerical IK for any URDF: projected Levenberg–Marquardt within the joint limits, restarts, a time budget.

:class:`LevenbergMarquardtIK` is what :meth:`lfdpso_pin.Robot.ik_solutions` falls back on when no closed form
fits the arm (:func:`lfdpso_pin.world.ik_analytic.analytic_solver`), and for targets a closed form does not
take (a position on a 6- or 7-joint arm). As TRAC-IK does, it treats the limits as bounds of the
problem rather than clipping after the fact, and it restarts from points spread over the joint space:

* each descent is a Levenberg–Marquardt iteration on the task error (Pinocchio's frame Jacobian),
  *projected*: a joint at a limit that the descent direction pushes further out is held for that step,
  and every step is clipped into the box and accepted only if it lowers the error (the damping grows
  otherwise), so a descent ends either on the target or at a point where no allowed motion helps;
* :meth:`~lfdpso_pin.world.ik.IKSolver.solutions` (the search of :mod:`lfdpso_pin.world.ik_solutions`)
  starts descents at the start configuration, the caller's seeds, then ``restarts`` points of a Latin
  hypercube over the limits (a seeded ``numpy.random.Generator``: one seed, one result), until
  ``max_solutions`` distinct solutions are found (by default the first, as TRAC-IK returns), the search
  saturates, or the CPU ``time_budget`` is spent.

The scipy least-squares solvers would run the same descent, but their per-iteration overhead (tens of
microseconds of Python around a 2 µs Pinocchio FK) is what the time budget is spent on; the loop here is
a few numpy calls per step.

Its refusals are about the search, not the robot: :class:`~lfdpso_pin.errors.IKNotFoundError` says how
many starts ran, the time spent, and the closest pose found.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .._base.validation import check_positive
from .ik import IKSolver, PoseTarget
from .ik_solutions import spread_starts

__all__ = ["LevenbergMarquardtIK"]


class LevenbergMarquardtIK(IKSolver):
    """Projected Levenberg–Marquardt with spread restarts, for any arm and any target kind.

    Built like every :class:`~lfdpso_pin.world.ik.IKSolver` (``LevenbergMarquardtIK.for_robot(robot, ...)``
    is the short way), plus the search's options.

    Parameters
    ----------
    restarts : int, default 64
        Latin-hypercube starts of :meth:`solutions` after the start configuration and the seeds.
    max_solutions : int, default 1
        :meth:`solutions` stops once this many distinct solutions are found (more: a choice, e.g. of a
        clear goal).
    time_budget : float, default 0.1
        CPU seconds of :meth:`solutions`; no descent starts after it (``IKSolutions.timed_out`` says so).
        (Measured on 1000 random reachable Panda poses: with 32 restarts and 50 ms, 2 refused; 64 and
        0.1 s found them.)
    max_iter : int, default 60
        Iterations per descent.
    seed : int, default 0
        Seed of the restarts.
    """

    label = "bounded Levenberg-Marquardt"
    #: A descent stops when STALL steps in a row left more than STALL_RATIO of the error, 100 tolerances away or more.
    STALL, STALL_RATIO = 5, 0.9
    #: The damping's factors after an accepted and after a rejected step.
    LAM_DOWN, LAM_UP = 0.3, 5.0

    def __init__(
        self,
        model,
        frame_id: int,
        lower,
        upper,
        *,
        configuration,
        posture=None,
        name: str = "robot",
        restarts: int = 64,
        max_solutions: int = 1,
        time_budget: float = 0.1,
        max_iter: int = 60,
        seed: int = 0,
    ):
        super().__init__(model, frame_id, lower, upper, configuration=configuration, posture=posture, name=name)
        self.max_iter = int(max_iter)
        self.SEARCH = {
            "restarts": int(restarts),
            "max_solutions": int(max_solutions),
            "time_budget": check_positive(time_budget, "time_budget"),
            "seed": int(seed),
        }

    def closest(self, target, q0, *, tol: float = 1e-6, restarts: int = 8, seed: int = 0, **options):
        """The closest solution found: a descent from ``q0``, then up to ``restarts`` Latin-hypercube ones.

        Returns ``(angles, error, stationary)`` as :meth:`IKSolver.closest`: ``stationary`` is False only
        when the best descent ran out of iterations still improving.
        """
        best = self.descend(target, q0, tol)
        if restarts and not best[1] <= tol:
            for a0 in spread_starts(self._lower, self._upper, restarts, seed):
                out = self.descend(target, a0, tol)
                if out[1] < best[1]:
                    best = out
                if best[1] <= tol:
                    break
        return best

    def _still_converging(self, what: str, gap: str, tol: float, options) -> str:
        return (
            f"IK did not converge for {what} on {self._name}: {gap} from it after {self.max_iter} iterations "
            f"(tolerance {tol * 1000:.3g} mm) and still improving, so the target looks reachable; "
            "raise max_iter or tol"
        )

    def jacobian(self, target, q, e) -> np.ndarray:
        """Minus the derivative of the task error ``e`` (at configuration ``q``) in the joint angles, (3 or 6, nv).

        For a pose, the orientation rows are the exact derivative of ``w log3(R* R^T)``: ``Jlog3`` of that
        rotation times the weighted angular rows (the damped least squares takes ``Jlog3 = I``, exact at the
        target only, which slows the descents that start far from it).
        """
        J = self._task_jacobian(target, q)
        if isinstance(target, PoseTarget):
            J[3:] = pin.Jlog3(pin.exp3(e[3:] / target.weight)) @ J[3:]
        return J

    @np.errstate(over="ignore", invalid="ignore")  # a target 1e305 m away ends as an error, silently
    def descend(self, target, a, tol: float) -> tuple[np.ndarray, float, bool]:
        """One projected LM descent from angles ``a``: ``(angles, error, stationary)``.

        A step is ``J^T (J J^T + lambda I)^-1 e`` over the free joints (the dual form: a 3x3 or 6x6
        system), with ``lambda`` relative to the mean squared singular value and ``J`` the exact
        Jacobian of the task error (for a pose, its orientation rows through ``Jlog3``). Stops on the target (error
        within ``tol``), at a point where no allowed motion lowers the error (the projected gradient
        vanishes, or no damping gives a lower error), when STALL steps gained under 10 % together far from
        the target (creeping along a limit, or a local minimum), or after ``max_iter`` steps (then not
        stationary).
        """
        lo, hi = self._lower, self._upper
        a = np.clip(np.asarray(a, dtype=float), lo, hi)
        q, e = self._ee_error(target, a)
        err2 = float(e @ e)
        lam = 1e-4
        history = []
        for _ in range(self.max_iter):
            if math.sqrt(err2) <= tol:
                return a, math.sqrt(err2), False
            history.append(err2)
            if (
                len(history) > self.STALL
                and err2 > self.STALL_RATIO**2 * history[-1 - self.STALL]
                and err2 > 1e4 * tol**2
            ):
                # Under 10 % gained in STALL steps, far from the target: a local minimum or a slow valley. A
                # descent in the basin of a solution converges quadratically (11-15 FK calls, median, on random
                # UR5 and Panda poses); a fresh start costs less than creeping on.
                return a, math.sqrt(err2), True
            J = self.jacobian(target, q, e)
            g = J.T @ e  # minus the gradient of |e|^2 / 2: the direction that lowers the error
            held = ((a <= lo + 1e-12) & (g < 0.0)) | ((a >= hi - 1e-12) & (g > 0.0))
            if held.any():
                J = J * ~held
                g = J.T @ e
            JJ = J @ J.T
            scale = max(float(np.trace(JJ)) / len(JJ), 1e-300)
            if math.sqrt(float(g @ g)) <= 1e-12 * math.sqrt(scale * err2):
                return a, math.sqrt(err2), True  # stationary within the limits
            eye = np.eye(len(JJ))
            while lam < 1e8:
                d = J.T @ np.linalg.solve(JJ + (lam * scale) * eye, e)
                big = float(np.abs(d).max())
                if not np.isfinite(big):
                    return a, math.sqrt(err2), True
                if big > 1.0:  # a bounded step keeps a far target from flinging the arm across branches
                    d *= 1.0 / big
                a_new = np.clip(a + d, lo, hi)
                q_new, e_new = self._ee_error(target, a_new)
                err2_new = float(e_new @ e_new)
                if err2_new < err2:
                    lam = max(lam * self.LAM_DOWN, 1e-12)
                    break
                lam *= self.LAM_UP
            else:
                return a, math.sqrt(err2), True  # no damping lowers the error: stationary
            a, q, e, err2 = a_new, q_new, e_new, err2_new
        return a, math.sqrt(err2), False  # out of iterations, still improving
