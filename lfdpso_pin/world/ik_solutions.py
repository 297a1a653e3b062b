"""What an IK solver's ``solutions(target, start)`` returns, and how any solver's candidates become solutions.

:meth:`lfdpso_pin.world.ik.IKSolver.solutions` lists the configurations of a robot whose end-effector frame
reaches a target (a position (3,), or a :class:`~lfdpso_pin.world.ik.PoseTarget`), within the joint limits,
as :class:`IKSolutions`. Solvers differ in how they find them: the closed forms of
:mod:`lfdpso_pin.world.ik_analytic` (the UR family, the Panda family, 3-joint position arms) list every
branch; any solver's :meth:`~lfdpso_pin.world.ik.IKSolver.closest` (the bounded Levenberg–Marquardt of
:mod:`lfdpso_pin.world.ik_numeric`, the damped least squares of :mod:`lfdpso_pin.world.ik`) is run from the
start, the seeds and spread restarts by :func:`search`. Every candidate then goes through :func:`checked`:

* **the 2π rule**: a revolute joint whose limits span more than 2π reaches the same pose at ``a ± 2π``;
  among these equivalents (and for a continuous joint, among all its turns) the one nearest the start is
  kept, and :attr:`IKSolution.equivalents` counts them (:meth:`IKSolutions.equivalents` lists them);
* **the limits**: a solution is kept only within the joint limits (1e-9 rad of round-off is clipped);
* **the check**: Pinocchio's FK of the returned angles must reach the target within ``tol`` (the task
  error's norm, metres; a pose's orientation error weighted by the target's metres per radian, as
  :class:`~lfdpso_pin.world.ik.DampedLeastSquaresIK` weighs it). Nothing is returned that it did not pass.

An empty result is a refusal (:meth:`IKSolutions.refusal`): from a complete solver it proves the target
unreachable within the limits (:class:`~lfdpso_pin.errors.UnreachableError`); from a search it says what was
searched and the closest pose found (:class:`~lfdpso_pin.errors.IKNotFoundError`), never more.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from ..errors import IKNotFoundError, UnreachableError

__all__ = [
    "IKSolution",
    "IKSolutions",
    "nearest_turns",
    "describe_target",
    "revolute_mask",
    "count_branches",
    "search",
    "checked",
]

TWO_PI = 2.0 * math.pi
#: Joint-limit round-off a closed form may leave (rad or m): clipped, then checked again by FK.
LIMIT_SLACK = 1e-9
#: Two solutions closer than this (rad, every joint) are one.
SAME = 1e-6


def _is_pose(target) -> bool:
    return hasattr(target, "rotation")  # a PoseTarget (positions are arrays)


def describe_target(target) -> str:
    """A target in words, for messages."""
    if _is_pose(target):
        quat = pin.SE3ToXYZQUAT(pin.SE3(target.rotation, target.position))[3:]
        return (
            f"target pose {np.array2string(target.position, precision=4)} m, quaternion (x y z w) "
            f"{np.array2string(quat, precision=4)}"
        )
    return f"target {np.array2string(np.asarray(target), precision=4)} m"


def revolute_mask(model: pin.Model) -> np.ndarray:
    """(nv,) True for the tangent entries of revolute joints (limited or continuous): those with a 2π period."""
    out = np.zeros(model.nv, dtype=bool)
    for j in range(1, model.njoints):
        if model.joints[j].shortname().startswith("JointModelR"):
            out[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = True
    return out


@np.errstate(invalid="ignore")
def nearest_turns(A, ref, lower, upper, revolute):
    """The 2π rule: the revolute joints of angles ``A`` (..., nv) moved by whole turns, nearest ``ref`` in the limits.

    Returns ``(B, margin)``: ``B`` the shifted angles, and ``margin`` (...) the smallest distance of any joint
    to its limits (negative: the joint is outside them at every turn, by that much; ``B`` is then the turn
    closest to the limits). Prismatic joints are never shifted.
    """
    A = np.asarray(A, dtype=float)
    near = A + TWO_PI * np.round((ref - A) / TWO_PI)  # the turn nearest ref
    lo_turn = A + TWO_PI * np.ceil((lower - A) / TWO_PI)  # the lowest turn above the lower limit
    hi_turn = A + TWO_PI * np.floor((upper - A) / TWO_PI)  # the highest turn below the upper limit
    # The turns within the limits are lo_turn, lo_turn + 2π, ..., hi_turn: the nearest ref is near, clipped.
    B = np.clip(near, lo_turn, hi_turn)
    # None within them (a span under 2π missed): the turn that breaks them least.
    B = np.where(lo_turn > hi_turn, np.where(lo_turn - upper <= lower - hi_turn, lo_turn, hi_turn), B)
    B = np.where(revolute, B, A)
    return B, np.minimum(B - lower, upper - B).min(axis=-1)


def count_branches(solutions) -> dict[str, int]:
    """The number of :class:`IKSolution` s on each branch, in the order found."""
    out: dict[str, int] = {}
    for s in solutions:
        out[s.branch] = out.get(s.branch, 0) + 1
    return out


@dataclass(frozen=True, eq=False)
class IKSolution:
    """One IK solution, checked by FK.

    Attributes
    ----------
    angles : ndarray, (nv,)
        Joint angles within the limits (read-only), at the turns nearest the start (the 2π rule).
    branch : str
        Which branch of the solution set it lies on, e.g. ``"shoulder +, wrist -, elbow +"`` (UR family),
        ``"elbow -, wrist +, shoulder +, q7 run 1"`` (Panda family: a connected piece of the self-motion
        manifold within the limits), :data:`SEARCHED` (a search's: it does not tell branches apart).
    method : str
        How it was found, e.g. ``"closed form"``, ``"closed form at q7 = 0.42"``, ``"bounded LM from start 3"``.
    position_error : float
        Metres, by Pinocchio's FK.
    orientation_error : float or None
        Radians (pose targets), the geodesic angle.
    equivalents : int
        Configurations ``angles + 2π k`` within the limits that reach the same placement of every link
        (1: this one only; 0: unbounded, a continuous joint).
    """

    angles: np.ndarray
    branch: str
    method: str
    position_error: float
    orientation_error: float | None
    equivalents: int = 1

    def __post_init__(self):
        a = np.array(self.angles, dtype=float)
        a.setflags(write=False)
        object.__setattr__(self, "angles", a)


@dataclass(frozen=True, eq=False)
class IKSolutions:
    """What an :class:`IKSolver` found for a target: its solutions, and what it searched.

    Iterating gives the :class:`IKSolution` s; ``len()`` counts them.

    Attributes
    ----------
    solutions : tuple of IKSolution
    solver : str
        The solver's name (``IKSolver.name``).
    complete : bool
        True when the solver lists every branch (a closed form): no solution then proves the target
        unreachable within the limits.
    searched : str
        What was searched, in words (branches, q7 values, starts, budget spent).
    cpu_time_s : float
        This process's CPU time for the solve.
    target : position (3,) or PoseTarget
    closest : IKSolution or None
        When nothing was found: the closest configuration found within the limits (its errors are the
        gap), if the solver looked for one.
    timed_out : bool
        The time budget cut the search (a numerical solver).
    lower, upper, revolute : ndarray
        The robot's limits and revolute joints, for :meth:`equivalents`.
    start_descent : tuple or None
        A search's descent from the start, ``(angles, error)`` as it ended (before the 2π rule and the
        checks): another search of the same target, start and tolerance by the same solver starts with the
        same descent, and takes it as its ``first`` instead of running it again. None for a closed form.
    """

    solutions: tuple
    solver: str
    complete: bool
    searched: str
    cpu_time_s: float
    target: object
    closest: IKSolution | None = None
    timed_out: bool = False
    lower: np.ndarray = field(default=None, repr=False)
    upper: np.ndarray = field(default=None, repr=False)
    revolute: np.ndarray = field(default=None, repr=False)
    start_descent: tuple | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.solutions)

    def __iter__(self):
        return iter(self.solutions)

    def __getitem__(self, k) -> IKSolution:
        return self.solutions[k]

    @property
    def angles(self) -> np.ndarray:
        """The solutions' angles, (n, nv)."""
        return np.array([s.angles for s in self.solutions]).reshape(len(self.solutions), -1)

    def by_branch(self) -> dict[str, int]:
        """The number of solutions on each branch, in the order found."""
        return count_branches(self.solutions)

    def equivalents(self, k: int) -> np.ndarray:
        """Every configuration ``solutions[k].angles + 2π n`` within the limits, (m, nv), the solution's own first.

        A continuous joint (no limits) keeps its one turn, the one nearest the start.
        """
        a = self.solutions[k].angles
        options = []
        for j, x in enumerate(a):
            if not self.revolute[j] or not (np.isfinite(self.lower[j]) and np.isfinite(self.upper[j])):
                options.append([x])
                continue
            lo = math.ceil((self.lower[j] - x) / TWO_PI - 1e-12)
            hi = math.floor((self.upper[j] - x) / TWO_PI + 1e-12)
            options.append([x] + [x + TWO_PI * n for n in range(lo, hi + 1) if n != 0])
        return np.array(list(itertools.product(*options)))

    def describe(self) -> str:
        """The search and its outcome in a sentence."""
        found = f"{len(self)} solution{'s' * (len(self) != 1)}"
        if self.solutions:
            found += " (" + ", ".join(f"{b}: {n}" for b, n in self.by_branch().items()) + ")"
        return f"{self.solver}: {found}; {self.searched}; {self.cpu_time_s * 1e3:.3g} ms CPU"

    def refusal(self, robot_name: str, what: str | None = None) -> UnreachableError:
        """The error that an empty result raises: exact from a complete solver, the search's extent otherwise."""
        what = what or describe_target(self.target)
        gap = ""
        if self.closest is not None:
            c = self.closest
            dist = f"{c.position_error * 1000:.3g} mm" + (
                "" if c.orientation_error is None else f" and {c.orientation_error:.3g} rad"
            )
            kind = "position" if c.orientation_error is None else "pose"
            gap = f"closest end-effector {kind} found within the joint limits is {dist} away; "
        if self.complete:
            return UnreachableError(f"{what} is unreachable for {robot_name}: {gap}{self.searched}")
        return IKNotFoundError(
            f"no IK solution found for {what} on {robot_name}: {gap}{self.searched}. The search is not "
            "exhaustive: the target may still be reachable (more restarts or a larger time budget may find it)"
        )

    def raise_if_empty(self, robot_name: str, what: str | None = None) -> IKSolutions:
        """``self`` when it holds a solution; else raise :meth:`refusal`."""
        if not self.solutions:
            raise self.refusal(robot_name, what)
        return self


def spread_starts(lower, upper, restarts: int, seed: int) -> np.ndarray:
    """``restarts`` starts (restarts, nv) of a Latin hypercube over the limits (continuous joints: one turn), seeded."""
    lo = np.where(np.isfinite(lower), lower, -np.pi)
    hi = np.where(np.isfinite(upper), upper, np.pi)
    rng = np.random.default_rng(seed)
    strata = np.argsort(rng.random((restarts, len(lo))), axis=0)  # a permutation of the strata per joint
    return lo + (strata + rng.random((restarts, len(lo)))) / max(restarts, 1) * (hi - lo)


#: The branch of every solution :func:`search` finds.
SEARCHED = "found by search (branches not told apart)"
#: Converged descents in a row that found no new solution, after which :func:`search` stops.
SATURATION = 4
#: Two solutions of :func:`search` closer than this (rad, every joint) after the 2π rule are one.
DISTINCT = 1e-3


def search(
    solver,
    target,
    start,
    *,
    tol: float,
    seeds=None,
    restarts: int,
    max_solutions: int,
    time_budget: float,
    seed: int,
    first=None,
) -> IKSolutions:
    """Solutions of any solver by its :meth:`closest` without restarts, from the start, the seeds, then restarts.

    ``first``: the descent from the start, ``(angles, error)``, when an earlier search of the same target,
    start and ``tol`` by this solver made it (its :attr:`IKSolutions.start_descent`): the same result, not
    run again (the planner's reachability check and then its goal search start alike).

    The restarts are a seeded Latin hypercube over the limits (:func:`spread_starts`). The search stops
    at ``max_solutions`` distinct solutions, when it saturates (SATURATION converged descents in a row
    found nothing new: an arm with few solutions has given them all), or when the CPU ``time_budget``
    is spent (no new descent starts after it; ``timed_out`` says so). What it searched is in words in
    ``searched``, and the closest configuration found is ``closest``.
    """
    c0 = time.process_time()
    lo, hi = solver.limits
    seeds = np.zeros((0, len(lo))) if seeds is None else np.atleast_2d(np.asarray(seeds, dtype=float))
    starts = [("the start", start)] + [(f"seed {k}", s) for k, s in enumerate(seeds)]
    starts += [(f"restart {k}", s) for k, s in enumerate(spread_starts(lo, hi, restarts, seed))] if restarts else []
    found: list[tuple[np.ndarray, str, str]] = []
    best, ran, timed_out, repeats, start_descent = None, 0, False, 0, None
    for label, a0 in starts:
        if time.process_time() - c0 > time_budget:
            timed_out = True
            break
        if ran == 0 and first is not None:
            a, err = np.array(first[0], dtype=float), float(first[1])
        else:
            a, err, _ = solver.closest(target, np.clip(np.asarray(a0, dtype=float), lo, hi), tol=tol, restarts=0)
        if ran == 0:
            start_descent = (a.copy(), err)
        ran += 1
        if best is None or err < best[1]:
            best = (a, err, label)
        if not err <= tol:
            continue
        a, _ = nearest_turns(a, start, lo, hi, solver.revolute)
        if any(np.max(np.abs(a - b)) < DISTINCT for b, _, _ in found):
            repeats += 1
            if repeats >= SATURATION:
                break
            continue
        repeats = 0
        # One branch for all: a search does not tell branches apart (on a redundant arm its solutions are
        # mostly one self-motion manifold), so the goal choice takes the one nearest the generalized goal.
        found.append((a, SEARCHED, f"{solver.label} from {label}"))
        if len(found) >= max_solutions:
            break
    n = len(seeds)
    searched = (
        f"{solver.label} from {ran} of {len(starts)} starts (the start, {n} seed{'s' * (n != 1)}, {restarts} "
        f"Latin-hypercube restarts of seed {seed}), {(time.process_time() - c0) * 1e3:.3g} ms CPU of a "
        f"{time_budget * 1e3:.3g} ms budget" + (" (budget spent)" if timed_out else "")
    )
    closest = None
    if best is not None:
        dp, dr = solver.errors(target, best[0])
        n_eq = int(equivalent_turns(best[0][None], lo, hi, solver.revolute)[0])
        closest = IKSolution(best[0], "closest", f"{solver.label} from {best[2]}", dp, dr, n_eq)
    out = checked(solver, found, target, start, tol, c0, searched, closest=closest, timed_out=timed_out)
    return replace(out, start_descent=start_descent)


def equivalent_turns(A, lower, upper, revolute) -> np.ndarray:
    """The number of 2π-equivalents within the limits of each row of angles ``A`` (k, nv); 0: unbounded."""
    A = np.atleast_2d(A)
    with np.errstate(invalid="ignore"):
        n = np.floor((upper - A) / TWO_PI + 1e-12) - np.ceil((lower - A) / TWO_PI - 1e-12) + 1
    n = np.where(revolute, n, 1.0)
    if np.any(revolute & ~(np.isfinite(lower) & np.isfinite(upper))):
        return np.zeros(len(A), dtype=int)
    return np.prod(n, axis=1).astype(int)


def checked(
    solver, candidates, target, start, tol: float, c0: float, searched: str, closest=None, timed_out: bool = False
) -> IKSolutions:
    """The solutions of ``candidates`` (an iterable of ``(angles, branch, method)``) that pass the checks.

    Each is moved to the turns nearest ``start``, refused outside the limits (beyond LIMIT_SLACK, clipped
    within it), checked by the solver's FK (``solver._ee_error``, Pinocchio) against ``tol``, and dropped
    if it repeats a kept solution. ``c0`` is the solve's start (``time.process_time``).
    """
    lo, hi = solver.limits
    candidates = list(candidates)
    kept: list[IKSolution] = []
    if candidates:
        A, margin = nearest_turns(np.array([c[0] for c in candidates], dtype=float), start, lo, hi, solver.revolute)
        A = np.clip(A, lo, hi)
        n_equiv = equivalent_turns(A, lo, hi, solver.revolute)
        ok = np.flatnonzero(margin >= -LIMIT_SLACK)
        # One within SAME (every joint) of an earlier candidate within the limits repeats it: dropped before any FK.
        B = A[ok]
        repeat = np.triu(np.abs(B[:, None, :] - B[None, :, :]).max(axis=2) < SAME, 1).any(axis=0)
        for k in ok[~repeat]:
            a = A[k]
            _, e = solver._ee_error(target, a)
            err2 = float(e @ e)
            if not err2 <= tol * tol:
                continue
            if _is_pose(target):
                dp, dr = math.sqrt(float(e[:3] @ e[:3])), math.sqrt(float(e[3:] @ e[3:])) / target.weight
            else:
                dp, dr = math.sqrt(err2), None
            kept.append(IKSolution(a, candidates[k][1], candidates[k][2], dp, dr, int(n_equiv[k])))
    return IKSolutions(
        tuple(kept),
        solver.label,
        solver.complete,
        searched,
        time.process_time() - c0,
        target,
        closest=None if kept else closest,
        timed_out=timed_out,
        lower=lo.copy(),
        upper=hi.copy(),
        revolute=solver.revolute.copy(),
    )
