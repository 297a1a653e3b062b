"""Closed-form IK: the UR family, the Panda family (q7 swept), and 3-joint arms on positions.

Each solver recognizes its family by the arm's geometry, read from the Pinocchio model
(:class:`~lfdpso_pin.world.ik_subproblems.ScrewAxes`), never by the robot's name or a parameter table;
:func:`analytic_solver` returns the one that fits, after checking it by FK on random configurations
(a closed form that does not invert the model's own FK is refused, and the numerical solver is used).

:class:`URFamilyIK`
    Six revolute joints, the 2nd, 3rd and 4th parallel, the 5th and 6th meeting in a point: UR3, UR5,
    UR10 and their e-series. All 8 branches in closed form (Hawkins 2013's geometry, written on the
    product of exponentials): the first joint from the plane of the parallel joints, the 5th from the
    angle between that plane's normal and the 6th axis, the 6th from the orientation, then the planar
    2-3 pair, and the 4th from their sum. At a wrist singularity (5th joint at 0 or π) the 6th joint is
    free and is held at the start's.
:class:`PandaFamilyIK`
    Seven revolute joints, the first three meeting in a point (the shoulder), the 5th and 6th meeting in
    a point (He & Liu 2021's parameterization by the 7th joint): for a given q7 the arm is a 6-joint arm
    with a spherical shoulder and 8 closed-form branches (the elbow from the shoulder-wrist distance, the
    5th and 6th from where the shoulder lies seen from the 6th link, the shoulder from the orientation).
    q7 is swept over its range (plus the start's and the seeds' q7; compiled,
    :mod:`lfdpso_pin.kernels.closed_form`), and refined wherever the sampled
    margins leave room for a narrow run of solutions between two samples (:func:`_gaps`; measured on 100
    random Panda poses: 60 had such runs, 120 in all, that the 49 samples alone missed). The sweep is
    not exhaustive in q7: a run narrower than the refinement, or one the peak test does not flag, can be
    missed, and the refusal says how q7 was sampled.
:class:`ThreeJointPositionIK`
    Three revolute joints, the 2nd and 3rd parallel, on position targets (the paper's arm): up to 4
    solutions.

Every candidate goes through :func:`~lfdpso_pin.world.ik_solutions.checked` (the 2π rule, the limits,
Pinocchio's FK within the tolerance). Refusals are exact for the UR family and 3-joint arms; the Panda
family's say how q7 was sampled. Either way a refusal carries the closest pose that bounded LM finds (it costs
a few milliseconds, only when nothing was found).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin

from ..errors import RobotLoadError
from .ik import IKSolver, PoseTarget
from .ik_numeric import LevenbergMarquardtIK
from .ik_solutions import LIMIT_SLACK, checked, nearest_turns
from .ik_subproblems import ScrewAxes, cos_sin, planar_pair, plane_turn

__all__ = ["analytic_solver", "URFamilyIK", "PandaFamilyIK", "ThreeJointPositionIK"]

#: A closed form's solvability margin (a cosine's excess) tolerated as round-off at the edge of the workspace;
#: the FK check decides.
SOLVABLE = 1e-9


def analytic_solver(robot):
    """The closed-form solver that fits ``robot``'s geometry and passes its FK self-check, or ``None``."""
    for cls in (URFamilyIK, PandaFamilyIK, ThreeJointPositionIK):
        try:
            return cls.for_robot(robot)
        except RobotLoadError:
            continue
    return None


def _serial_revolute(model, frame_id: int, n: int):
    """The screw axes of ``model`` if it is a serial chain of ``n`` revolute joints ending at frame ``frame_id``."""
    if model.nv != n or model.nq != n or model.njoints != n + 1:
        return None
    if any(model.parents[j] != j - 1 for j in range(1, n + 1)) or model.frames[frame_id].parentJoint != n:
        return None
    axes = ScrewAxes.of(model, frame_id)
    return axes if bool(np.all(axes.revolute)) else None


def _perpendicular(n) -> np.ndarray:
    """A unit vector orthogonal to the unit vector ``n``."""
    e = np.eye(3)[int(np.argmin(np.abs(n)))]
    m = e - n * (n @ e)
    return m / np.linalg.norm(m)


def _wrap(a):
    return np.mod(a + math.pi, 2.0 * math.pi) - math.pi


class _ClosedForm(IKSolver):
    """A closed-form solver: the family's geometry, its FK self-check, and refusals with the closest pose.

    Built like every :class:`~lfdpso_pin.world.ik.IKSolver`; raises :class:`~lfdpso_pin.errors.RobotLoadError`
    when the model is not of the family, or when the closed form fails its self-check against the
    model's FK. Targets of another kind, and the closest pose of a refusal, go to a bounded LM.
    """

    complete = True
    #: Whether ``seeds`` change what :meth:`solutions` lists (the Panda family's q7 sweep takes theirs); a closed
    #: form that ignores them lists the same solutions for the same target, start and tolerance.
    uses_seeds = True
    #: The family, in messages.
    family = "closed-form"
    #: Random configurations of the FK self-check.
    SELF_CHECK = 6

    def __init__(self, model, frame_id: int, lower, upper, *, configuration, posture=None, name: str = "robot"):
        super().__init__(model, frame_id, lower, upper, configuration=configuration, posture=posture, name=name)
        geometry = self.geometry(model, frame_id)
        if geometry is None:
            raise RobotLoadError(f"{name} is not a {self.family} arm: {self.label} does not apply")
        self.axes = geometry["axes"]
        self.ax = [self.axes.axis(k) for k in range(len(self.axes.w))]
        self._setup(geometry)
        self._numeric = LevenbergMarquardtIK(
            model, frame_id, lower, upper, configuration=configuration, posture=posture, name=name, restarts=8
        )
        if not self.self_check():
            raise RobotLoadError(f"{self.label} does not invert {name}'s FK (self-check on random configurations)")

    @classmethod
    def geometry(cls, model, frame_id):
        """A dict of the family's geometry (``axes``: the screw axes, and more) of the model, else ``None``."""
        raise NotImplementedError

    def _setup(self, geometry) -> None:
        """Keep what the family's closed form needs from :meth:`geometry`."""

    def _placement(self, a) -> pin.SE3:
        data = self._data.get()
        pin.forwardKinematics(self._model, data, self._configuration(a))
        return pin.updateFramePlacement(self._model, data, self._frame_id)

    def self_check(self, seed: int = 0) -> bool:
        """Every one of SELF_CHECK random configurations (within the limits) is among the solutions of its own pose."""
        rng = np.random.default_rng(seed)
        lo, hi = np.maximum(self._lower, -np.pi), np.minimum(self._upper, np.pi)
        for _ in range(self.SELF_CHECK):
            a = rng.uniform(lo, hi)
            M = self._placement(a)
            p = M.translation.copy()
            target = PoseTarget(p, M.rotation.copy()) if "pose" in self.kinds else p
            sols = self.solutions(target, a, tol=1e-8, seeds=a[None])
            if not any(np.max(np.abs(s.angles - a)) < 1e-6 for s in sols):
                return False
        return True

    def solutions(self, target, start, *, tol: float = 1e-6, seeds=None, **search):
        """Every branch's solutions for ``target`` (the family's kinds; others go to bounded LM with ``search``)."""
        if self.kind(target) not in self.kinds:
            return self._numeric.solutions(target, start, tol=tol, seeds=seeds, **search)
        return self._solve(target, np.asarray(start, dtype=float), tol, seeds)

    def _solve(self, target, start, tol, seeds):
        raise NotImplementedError

    def closest(self, target, q0, *, tol: float = 1e-6, restarts: int = 8, seed: int = 0, **options):
        """The solution nearest ``q0``; without one, the closest pose bounded LM finds, as a real miss (the
        closed form is exact)."""
        if self.kind(target) in self.kinds:
            sols = self.solutions(target, q0, tol=tol)
            if len(sols):
                a = min((s.angles for s in sols), key=lambda a: float(np.linalg.norm(a - q0)))
                _, e = self._ee_error(target, a)
                return a, float(np.sqrt(e @ e)), False
            a, err, _ = self._numeric.closest(target, q0, tol=tol, restarts=restarts, seed=seed)
            return a, err, True
        return self._numeric.closest(target, q0, tol=tol, restarts=restarts, seed=seed)

    @staticmethod
    def kind(target) -> str:
        return "pose" if isinstance(target, PoseTarget) else "position"

    def _all_branches(self, target, start, tol, c0, Q, labels, margin):
        """The checked solutions of a closed form that lists every branch: angles ``Q``, ``labels``, solvability
        ``margin`` (one per branch)."""
        ok = margin >= -SOLVABLE
        cands = [(Q[k], labels[k], "closed form") for k in np.flatnonzero(ok)]
        return self._finish(cands, target, start, tol, c0, _branch_words(self, Q[ok], len(Q), int(ok.sum()), start))

    def _finish(self, candidates, target, start, tol, c0, searched):
        """The checked solutions; when there are none, the closest pose by bounded LM (a few ms) for the refusal."""
        result = checked(self, candidates, target, start, tol, c0, searched)
        if len(result):
            return result
        near = self._numeric.solutions(target, start, tol=tol)
        if len(near):  # the closed form missed a solution that LM found: return it, and say so
            return checked(
                self,
                [(s.angles, "bounded LM", "bounded LM (the closed form found none)") for s in near],
                target,
                start,
                tol,
                c0,
                f"{searched}; bounded LM found one",
            )
        return checked(self, [], target, start, tol, c0, searched, closest=near.closest)


class URFamilyIK(_ClosedForm):
    """All 8 closed-form branches of a UR-type arm (see the module docstring), on pose targets."""

    label = "closed form (UR family)"
    family = "UR-family (6 joints, the 2nd to 4th parallel, the 5th and 6th meeting)"
    kinds = ("pose",)

    @classmethod
    def geometry(cls, model, frame_id):
        axes = _serial_revolute(model, frame_id, 6)
        if axes is None or not (axes.parallel(1, 2) and axes.parallel(1, 3)) or axes.parallel(0, 1):
            return None
        wrist = axes.intersection(4, 5)
        return None if wrist is None else {"axes": axes, "wrist": wrist}

    def _setup(self, geometry) -> None:
        self.wrist = geometry["wrist"]  # where the 5th and 6th axes meet, at the neutral configuration
        self._m = _perpendicular(self.axes.w[1])

    def branches(self, R, p, q6_ref: float):
        """The 8 branches' angles (8, 6) for the pose (``R``, ``p``), their labels and solvability margins (8,)."""
        ax, x = self.axes, self.ax
        w = ax.w
        AR = R @ ax.g0_rotation.T  # exp(xi_1 q1) ... exp(xi_6 q6) = (AR, At)
        At = p - AR @ ax.g0_translation
        n0 = w[1]
        q1, m1 = plane_turn(x[0], n0, float(n0 @ self.wrist), AR @ self.wrist + At)  # (2,)
        R1t = x[0].matrix(-q1)  # (2, 3, 3)
        wv = R1t @ (AR @ w[5])  # the 6th axis at the goal, seen before the first joint
        c56 = float(w[4] @ w[5])
        a5 = float(n0 @ w[5]) - float(n0 @ w[4]) * c56
        b5 = float(n0 @ np.cross(w[4], w[5]))
        q5, m5 = cos_sin(a5, b5, wv @ n0 - float(n0 @ w[4]) * c56)  # (2, 2)
        Q1, Q5 = np.repeat(q1, 2), q5.reshape(4)
        M = np.minimum(m1, np.repeat(m5, 2))
        A = R1t[[0, 0, 1, 1]] @ AR  # R2 R3 R4 R5 R6, (4, 3, 3)
        xv = n0 @ A  # A^T n0, row-wise
        y = x[4].rotate(n0, -Q5)
        xp2 = 1.0 - (xv @ w[5]) ** 2  # |A^T n0| = 1: its squared share off the 6th axis
        Q6 = np.where(xp2 > 1e-18, x[5].angle(xv, y), q6_ref)
        R234 = A @ x[5].matrix(-Q6) @ x[4].matrix(-Q5)
        th = x[1].angle(self._m, R234 @ self._m)
        X = x[5].about(x[4].about(ax.r[3], -Q5), -Q6) @ AR.T + At
        Y = x[0].about(X, -Q1)
        q2, q3, m3 = planar_pair(x[1], x[2], ax.r[3], Y)  # (4, 2)
        Q2, Q3 = q2.reshape(8), q3.reshape(8)
        Q4 = np.repeat(th, 2) - Q2 - Q3
        Q = np.stack([np.repeat(Q1, 2), Q2, Q3, Q4, np.repeat(Q5, 2), np.repeat(Q6, 2)], axis=1)
        margin = np.minimum(np.repeat(M, 2), np.repeat(m3, 2))
        labels = [
            f"shoulder {'+-'[i]}, wrist {'+-'[j]}, elbow {'+-'[k]}" for i in (0, 1) for j in (0, 1) for k in (0, 1)
        ]
        return _wrap(Q), labels, margin

    def _solve(self, target, start, tol, seeds):
        """All 8 branches, each at the turns nearest ``start`` (the 2π rule), checked by FK (``seeds``: unused)."""
        c0 = time.process_time()
        return self._all_branches(
            target, start, tol, c0, *self.branches(target.rotation, target.position, float(start[5]))
        )


class ThreeJointPositionIK(_ClosedForm):
    """A 3-joint arm, the 2nd and 3rd joints parallel, on position targets: up to 4 closed-form solutions."""

    uses_seeds = False

    label = "closed form (3-joint arm)"
    family = "3-joint (the 2nd and 3rd parallel)"
    kinds = ("position",)

    @classmethod
    def geometry(cls, model, frame_id):
        axes = _serial_revolute(model, frame_id, 3)
        if axes is None or not axes.parallel(1, 2) or axes.parallel(0, 1):
            return None
        return {"axes": axes}

    def branches(self, p):
        """The 4 branches' angles (4, 3) reaching the point ``p``, their labels and solvability margins (4,)."""
        ax, x = self.axes, self.ax
        p0 = ax.g0_translation
        q1, m1 = plane_turn(x[0], ax.w[1], float(ax.w[1] @ p0), p)  # (2,)
        Y = x[0].about(np.broadcast_to(p, (2, 3)), -q1)
        q2, q3, m3 = planar_pair(x[1], x[2], p0, Y)  # (2, 2)
        Q = np.stack([np.repeat(q1, 2), q2.reshape(4), q3.reshape(4)], axis=1)
        margin = np.minimum(m1, np.repeat(m3, 2))
        labels = [f"base {'+-'[i]}, elbow {'+-'[k]}" for i in (0, 1) for k in (0, 1)]
        return _wrap(Q), labels, margin

    def _solve(self, target, start, tol, seeds):
        """The up to 4 solutions, at the turns nearest ``start``, checked by FK."""
        c0 = time.process_time()
        return self._all_branches(target, start, tol, c0, *self.branches(np.asarray(target, dtype=float)))


def _branch_words(solver, Q, n_branches: int, n_solvable: int, start) -> str:
    """What a closed form searched and, when nothing is left, why: out of reach, or which limit every branch breaks."""
    words = f"closed form, all {n_branches} branches"
    if n_solvable == 0:
        return f"{words}: the target is out of the arm's reach (no branch reaches it, limits aside)"
    lo, hi = solver.limits
    B, margin = nearest_turns(Q, start, lo, hi, solver.revolute)
    if np.all(margin < -LIMIT_SLACK):
        k = int(np.argmax(margin))
        viol = np.maximum(lo - B[k], B[k] - hi)
        j = int(np.argmax(viol))
        return (
            f"{words}: {n_solvable} reach the target, each outside the joint limits (the nearest breaks joint {j} "
            f"by {viol[j]:.3g})"
        )
    return words


class PandaFamilyIK(_ClosedForm):
    """A Panda-type arm on pose targets: q7 swept, 8 closed-form branches per q7 (see the module docstring).

    Built like every :class:`~lfdpso_pin.world.ik.IKSolver`, plus:

    Parameters
    ----------
    samples : int, default 49
        q7 values of the sweep, evenly over its limits (plus the start's and the seeds' q7).
    spacing : float, default 0.5
        Along each run of a branch within the limits, a solution every ``spacing`` rad of q7 besides the
        one nearest the start (more choice for a goal that must also be clear).
    """

    label = "closed form (Panda family, q7 swept)"
    family = "Panda-family (7 joints, the first three meeting, the 5th and 6th meeting)"
    kinds = ("pose",)
    #: Points and levels of each refinement of the sweep.
    ZOOM_POINTS, ZOOM_LEVELS = 9, 3
    #: A zoomed bracket whose best margin stays below -HOPE after a level is given up.
    HOPE = 0.01
    #: A jump of a branch between neighbouring q7 samples (rad, any joint) larger than this splits its run.
    JUMP = 0.5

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
        samples: int = 49,
        spacing: float = 0.5,
    ):
        self.samples, self.spacing = int(samples), float(spacing)
        super().__init__(model, frame_id, lower, upper, configuration=configuration, posture=posture, name=name)

    def _setup(self, geometry) -> None:
        self.shoulder, self.wrist = geometry["shoulder"], geometry["wrist"]
        self._m3 = _perpendicular(self.axes.w[2])
        self._points = np.ascontiguousarray([self.shoulder, self.wrist, self._m3])  # the kernel's

    @classmethod
    def geometry(cls, model, frame_id):
        axes = _serial_revolute(model, frame_id, 7)
        if axes is None:
            return None
        s01, s12, wrist = axes.intersection(0, 1), axes.intersection(1, 2), axes.intersection(4, 5)
        if s01 is None or s12 is None or wrist is None or np.linalg.norm(s01 - s12) > 1e-7:
            return None
        # The elbow must move the wrist relative to the shoulder: neither point on the 4th axis.
        for pt in (s01, wrist):
            d = pt - axes.r[3]
            if np.linalg.norm(d - axes.w[3] * (d @ axes.w[3])) < 1e-6:
                return None
        return {"axes": axes, "shoulder": s01, "wrist": wrist}

    def branches(self, R, p, t):
        """Angles (S, 8, 7) of the 8 branches at the q7 values ``t`` (S,), and their solvability margins (S, 8).

        Compiled (:mod:`lfdpso_pin.kernels.closed_form`, numba imported on the first solve): numpy's
        per-call overhead on these small arrays was two thirds of a solve.
        """
        from ..kernels import closed_form  # numba, on first use only

        ax = self.axes
        AR = R @ ax.g0_rotation.T  # exp(xi_1 q1) ... exp(xi_7 q7) = (AR, At)
        At = p - AR @ ax.g0_translation
        return closed_form.solve(ax.w, ax.r, self._points, AR, At, t)

    _LABELS = [f"elbow {'+-'[i]}, wrist {'+-'[j]}, shoulder {'+-'[k]}" for i in (0, 1) for j in (0, 1) for k in (0, 1)]

    def _evaluate(self, R, p, t, start):
        """Branches at ``t`` moved by the 2π rule: angles (S, 8, 7); the feasibility margin (S, 8) (negative:
        unsolvable or outside the limits); the distance to ``start`` (S, 8) (inf where infeasible); and the
        margin of each constraint (S, 8, 8): each joint's distance to its limits, then the solvability
        margin."""
        Q, ms = self.branches(R, p, t)
        lo, hi = self._lower, self._upper
        Q, ml = nearest_turns(Q, start, lo, hi, self.revolute)
        margin = np.minimum(ml, np.where(ms >= -SOLVABLE, np.inf, ms))
        dist = np.where(margin >= -LIMIT_SLACK, np.linalg.norm(Q - start, axis=2), np.inf)
        C = np.concatenate([np.minimum(Q - lo, hi - Q), ms[..., None]], axis=2)
        return Q, margin, dist, C

    def _zoom(self, R, p, brackets, start):
        """The largest margin in each bracket ``(branch, t_lo, t_hi)`` of q7, all brackets at once.

        Up to ZOOM_LEVELS levels of ZOOM_POINTS (brackets of the same q7 interval share their points), each
        level around the previous level's best point and within the bracket; a bracket's zoom ends once it
        holds a feasible point, or when its best margin is below -HOPE (a heuristic: 9 points across it
        left the margin that far from zero). Returns one ``(branch, q7, angles, margin)`` per bracket, the
        best point seen.
        """
        n = self.ZOOM_POINTS
        best = [None] * len(brackets)
        cur = {k: (a, c) for k, (_, a, c) in enumerate(brackets)}
        box = dict(cur)
        for _ in range(self.ZOOM_LEVELS):
            spans = sorted(set(cur.values()))
            if not spans:
                break
            T = np.concatenate([np.linspace(a, c, n) for a, c in spans])
            Q, margin, _, _ = self._evaluate(R, p, T, start)
            row = {span: j * n for j, span in enumerate(spans)}
            for k, (a, c) in list(cur.items()):
                b = brackets[k][0]
                sl = slice(row[(a, c)], row[(a, c)] + n)
                i = int(np.argmax(margin[sl, b]))
                if best[k] is None or margin[sl][i, b] > best[k][3]:
                    best[k] = (b, float(T[sl][i]), Q[sl][i, b], float(margin[sl][i, b]))
                if best[k][3] >= -LIMIT_SLACK or best[k][3] < -self.HOPE:
                    del cur[k]  # found, or the finer look left no room for a solution
                    continue
                h = (c - a) / (n - 1)  # the next level: the best point's neighbourhood, within the bracket
                cur[k] = (max(box[k][0], best[k][1] - h), min(box[k][1], best[k][1] + h))
        return best

    def _solve(self, target, start, tol, seeds):
        """Representatives of every run of every branch within the limits (see the class), checked by FK."""
        c0 = time.process_time()
        R, p = target.rotation, target.position
        lo7, hi7 = self._lower[6], self._upper[6]
        seeds = np.zeros((0, 7)) if seeds is None else np.atleast_2d(np.asarray(seeds, dtype=float))
        t = np.unique(np.clip(np.concatenate([np.linspace(lo7, hi7, self.samples), [start[6]], seeds[:, 6]]), lo7, hi7))
        Q, margin, dist, C = self._evaluate(R, p, t, start)
        feasible = margin >= -LIMIT_SLACK
        cands, runs = [], 0
        for b in range(8):
            for run in _runs(np.flatnonzero(feasible[:, b]), Q[:, b], self.JUMP):
                runs += 1
                label = self._LABELS[b] + f", q7 run {runs}"
                # The run's sample nearest the start first: the distance is flat at its minimum, so a sample
                # within half a spacing of q7 is within a fraction of it of the best.
                i = run[int(np.argmin(dist[run, b]))]
                cands.append((Q[i, b], label, f"closed form at q7 = {t[i]:.4g} (nearest the start)"))
                last = -np.inf
                for i in run:  # spread along the run
                    if t[i] - last >= self.spacing:
                        cands.append((Q[i, b], label, f"closed form at q7 = {t[i]:.4g}"))
                        last = t[i]
                for s in seeds:  # the run's sample nearest each seed
                    k = run[int(np.argmin(np.linalg.norm(Q[run, b] - s, axis=1)))]
                    cands.append((Q[k, b], label, f"closed form at q7 = {t[k]:.4g}"))
        # Gaps: neighbouring samples both infeasible whose margins leave room for a solution between them.
        gaps = _gaps(t, C, feasible)
        refined = 0
        if gaps:
            for b, q7, a, m in self._zoom(R, p, gaps, start):
                if m >= -LIMIT_SLACK:
                    refined += 1
                    cands.append((a, self._LABELS[b] + ", narrow run", f"closed form at q7 = {q7:.6g} (refined)"))
        searched = (
            f"closed form, 8 branches at {len(t)} values of q7 over [{lo7:.4g}, {hi7:.4g}] (spacing "
            f"{(hi7 - lo7) / (self.samples - 1):.3g} rad): {runs} runs within the limits; refined in "
            f"{len(gaps)} gaps between samples where the margins left room ({refined} held a solution)"
        )
        return self._finish(cands, target, start, tol, c0, searched)


def _runs(idx, Qb, jump: float):
    """Consecutive sample indices ``idx`` split where a branch jumps (its angles ``Qb`` (S, nv))."""
    if not len(idx):
        return []
    cuts = np.flatnonzero((np.diff(idx) > 1) | (np.abs(np.diff(Qb[idx], axis=0)).max(axis=1) > jump)) + 1
    return np.split(idx, cuts)


def _gaps(t, C, feasible, most: int = 16):
    """Brackets ``(branch, t_lo, t_hi)`` between two infeasible q7 samples where a run of solutions may hide.

    ``C`` (S, 8, 8) holds each constraint's margin (the joints' distances to their limits, the solvability
    margin): smooth functions of q7, each, while their minimum has kinks. A run missed between two
    samples needs every constraint above zero somewhere between them. For each constraint the lines
    through the samples on either side (rising into the bracket, falling out of it) meet above its peak
    when it is concave there (as it is around a maximum); a bracket is returned when every constraint's
    estimate reaches zero, the most promising first, at most ``most``.
    """
    if len(t) < 4:
        return []
    dt = np.diff(t)[:, None, None]
    slope = np.diff(C, axis=0) / np.maximum(dt, 1e-12)  # (S-1, 8, 8): slope over bracket s
    zero = np.zeros_like(slope[:1])
    sl = np.concatenate([zero, slope[:-1]])  # the slope into bracket s (0 at the first)
    sr = np.concatenate([slope[1:], zero])  # the slope out of it (0 at the last)
    t0, t1 = t[:-1, None, None], t[1:, None, None]
    m0, m1 = C[:-1], C[1:]
    rising, falling = np.maximum(sl, 0.0), np.minimum(sr, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        # where m0 + rising (x - t0) = m1 + falling (x - t1), clamped into the bracket
        x = np.clip((m1 - m0 + rising * t0 - falling * t1) / (rising - falling), t0, t1)
        peak = np.where(rising - falling > 0.0, np.minimum(m0 + rising * (x - t0), m1 + falling * (x - t1)), -np.inf)
    peak = np.maximum(peak, np.maximum(m0, m1)).min(axis=2)  # (S-1, 8): the bracket's weakest constraint
    hope = ~feasible[:-1] & ~feasible[1:] & (peak >= -1e-6)
    s, b = np.nonzero(hope)
    order = np.argsort(-peak[s, b], kind="stable")[:most]
    return [(int(b[k]), float(t[s[k]]), float(t[s[k] + 1])) for k in order]
