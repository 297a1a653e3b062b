"""Numerical IK for any URDF: projected Levenberg–Marquardt within the joint limits, restarts, a time budget.

:class:`NumericIK` is what :meth:`lfdpso_pin.Robot.ik_solutions` falls back on when no closed form fits
the arm (:func:`lfdpso_pin.world.ik_analytic.analytic_solver`), and for targets a closed form does not
take (a position on a 6- or 7-joint arm). As TRAC-IK does, it treats the limits as bounds of the
problem rather than clipping after the fact, and it restarts from points spread over the joint space:

* each descent is a Levenberg–Marquardt iteration on the task error (Pinocchio's frame Jacobian),
  *projected*: a joint at a limit that the descent direction pushes further out is held for that step,
  and every step is clipped into the box and accepted only if it lowers the error (the damping grows
  otherwise), so a descent ends either on the target or at a point where no allowed motion helps;
* the starts are the start configuration, the caller's seeds, then ``restarts`` points of a Latin
  hypercube over the limits (a seeded ``numpy.random.Generator``: one seed, one result), until
  ``max_solutions`` distinct solutions are found (by default the first, as TRAC-IK returns), the
  search saturates (``SATURATION`` converged descents in a row found nothing new: an arm with few
  solutions has given them all) or the CPU ``time_budget`` is spent.

The scipy least-squares solvers would do the same descent, but their per-iteration overhead (tens of
microseconds of Python around a 2 µs Pinocchio FK) is what the time budget is spent on; the loop here
is a few numpy calls per step.

Its refusals are about the search, not the robot: :class:`~lfdpso_pin.errors.IKNotFoundError` says how
many starts ran, the time spent, and the closest pose found.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._base.validation import check_positive
from .ik_solutions import IKSolution, IKSolutions, IKSolver, nearest_turns

__all__ = ["NumericIK"]


class NumericIK(IKSolver):
    """Projected Levenberg–Marquardt with spread restarts, for any arm and any target kind.

    Parameters
    ----------
    robot : lfdpso_pin.Robot
    restarts : int, default 32
        Latin-hypercube starts after the start configuration and the seeds.
    max_solutions : int, default 1
        Stop once this many distinct solutions are found (more: a choice, e.g. of a clear goal).
    time_budget : float, default 0.05
        CPU seconds; no new start begins after it (``IKSolutions.timed_out`` then says so).
    max_iter : int, default 100
        Iterations per descent.
    seed : int, default 0
        Seed of the restarts' generator.
    """

    name = "bounded Levenberg-Marquardt"
    complete = False
    #: Two solutions closer than this (rad, every joint) after the 2π rule are one.
    DISTINCT = 1e-3
    #: Converged descents in a row that found no new solution, after which the search stops.
    SATURATION = 4
    #: The damping's factors after an accepted and after a rejected step.
    LAM_DOWN, LAM_UP = 0.3, 5.0

    def __init__(
        self,
        robot,
        *,
        restarts: int = 32,
        max_solutions: int = 1,
        time_budget: float = 0.05,
        max_iter: int = 100,
        seed: int = 0,
    ):
        super().__init__(robot)
        self.restarts = int(restarts)
        self.max_solutions = int(max_solutions)
        self.time_budget = check_positive(time_budget, "time_budget")
        self.max_iter = int(max_iter)
        self.seed = int(seed)
        lo, hi = robot.lower, robot.upper
        # Continuous joints: one turn around zero is the whole of their range.
        self._box = (np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi))

    def starts(self, start, seeds, restarts: int, seed: int) -> list[tuple[str, np.ndarray]]:
        """The descents' starts, labelled: the start, the seeds, then a seeded Latin hypercube over the limits."""
        lo, hi = self._box
        out = [("the start", np.clip(start, lo, hi))]
        for k, s in enumerate(np.zeros((0, self.robot.nv)) if seeds is None else np.atleast_2d(seeds)):
            out.append((f"seed {k}", np.clip(np.asarray(s, dtype=float), lo, hi)))
        if restarts > 0:
            rng = np.random.default_rng(seed)
            strata = np.argsort(rng.random((restarts, self.robot.nv)), axis=0)  # a permutation per joint
            u = (strata + rng.random((restarts, self.robot.nv))) / restarts
            out += [(f"restart {k}", lo + u[k] * (hi - lo)) for k in range(restarts)]
        return out

    def solve(
        self,
        target,
        start=None,
        *,
        tol: float = 1e-6,
        seeds=None,
        restarts: int | None = None,
        max_solutions: int | None = None,
        seed: int | None = None,
    ) -> IKSolutions:
        """Descents from the start, the seeds and the restarts until ``max_solutions`` or the budget (see the class).

        ``restarts``, ``max_solutions`` and ``seed`` override the solver's for this call.
        """
        c0 = time.process_time()
        start = self._start(start)
        restarts = self.restarts if restarts is None else int(restarts)
        max_solutions = self.max_solutions if max_solutions is None else int(max_solutions)
        seed = self.seed if seed is None else int(seed)
        starts = self.starts(start, seeds, restarts, seed)
        found: list[tuple[np.ndarray, str, str]] = []
        best, iterations, ran, timed_out, repeats = None, 0, 0, False, 0
        for label, a0 in starts:
            if time.process_time() - c0 > self.time_budget:
                timed_out = True
                break
            a, err, its = self.descend(target, a0, tol)
            ran += 1
            iterations += its
            if best is None or err < best[1]:
                best = (a, err, label)
            if not err <= tol:
                continue
            a, _ = nearest_turns(a, start, self.robot.lower, self.robot.upper, self.revolute)
            if any(np.max(np.abs(a - b)) < self.DISTINCT for b, _, _ in found):
                repeats += 1
                if repeats >= self.SATURATION:
                    break
                continue
            repeats = 0
            found.append((a, f"descent from {label}", f"bounded LM from {label}"))
            if len(found) >= max_solutions:
                break
        n_seeds = len(starts) - 1 - restarts
        searched = (
            f"bounded LM from {ran} of {len(starts)} starts (the start, {n_seeds} seed{'s' * (n_seeds != 1)}, "
            f"{restarts} Latin-hypercube restarts of seed {seed}), {iterations} iterations, "
            f"{(time.process_time() - c0) * 1e3:.3g} ms CPU of a {self.time_budget * 1e3:.3g} ms budget"
            + (" (budget spent)" if timed_out else "")
        )
        closest = None
        if best is not None:
            dp, dr = self.errors(target, best[0])
            closest = IKSolution(
                best[0], "closest", f"bounded LM from {best[2]}", dp, dr, int(self._equivalents(best[0])[0])
            )
        return self._result(found, target, start, tol, c0, searched, closest=closest, timed_out=timed_out)

    @np.errstate(over="ignore", invalid="ignore")  # a target 1e305 m away ends as an error, silently
    def descend(self, target, a, tol: float) -> tuple[np.ndarray, float, int]:
        """One projected LM descent from angles ``a``: ``(angles, error, iterations)``.

        A step is ``J^T (J J^T + lambda I)^-1 e`` over the free joints (the dual form: a 3x3 or 6x6
        system), with ``lambda`` relative to the mean squared singular value. Stops on the target (error within
        ``tol``), at a point where no allowed motion lowers the error (the projected gradient vanishes,
        or no damping gives a lower error), after 20 steps that gained under 0.1 % together, or after
        ``max_iter`` steps.
        """
        lo, hi = self.robot.lower, self.robot.upper
        a = np.clip(np.asarray(a, dtype=float), lo, hi)
        e = self.task_error(target, a)
        err2 = float(e @ e)
        lam = 1e-4  # relative to the mean squared singular value
        history = []
        it = 0
        while it < self.max_iter and math.sqrt(err2) > tol:
            it += 1
            history.append(err2)
            if len(history) > 20 and history[-21] - err2 < 2e-3 * history[-21]:
                break  # creeping: a local minimum, or along a limit
            J = self.task_jacobian(target, a)
            g = J.T @ e  # minus the gradient of |e|^2 / 2: the direction that lowers the error
            held = ((a <= lo + 1e-12) & (g < 0.0)) | ((a >= hi - 1e-12) & (g > 0.0))
            if held.any():
                J = J * ~held
            gf = J.T @ e
            JJ = J @ J.T
            scale = max(float(np.trace(JJ)) / len(JJ), 1e-300)
            if math.sqrt(float(gf @ gf)) <= 1e-12 * math.sqrt(scale * err2):
                break  # stationary within the limits
            eye = np.eye(len(JJ))
            accepted = False
            while lam < 1e8:
                d = J.T @ np.linalg.solve(JJ + (lam * scale) * eye, e)
                big = float(np.abs(d).max())
                if not np.isfinite(big):
                    break
                if big > 1.0:  # a bounded step keeps a far target from flinging the arm across branches
                    d *= 1.0 / big
                a_new = np.clip(a + d, lo, hi)
                e_new = self.task_error(target, a_new)
                err2_new = float(e_new @ e_new)
                if err2_new < err2:
                    accepted = True
                    lam = max(lam * self.LAM_DOWN, 1e-12)
                    break
                lam *= self.LAM_UP
            if not accepted:
                break
            a, e, err2 = a_new, e_new, err2_new
        return a, math.sqrt(err2), it
