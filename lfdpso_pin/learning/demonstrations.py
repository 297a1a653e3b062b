"""Demonstrations: minimum-jerk joint trajectories to goal points (section 3.1), and recorded ones from files.

The paper records 75 demonstrations of T = 0.5 s with dt = 0.01 s and N = 50 samples. The text's
eq. (7) and (8) disagree on whether the last sample is at (N-1) dt or N dt; we place the N = 50
samples at ``t_k = k T / (N - 1)``, k = 0..49, so that the first sample is the home pose at t = 0
and the last is the goal at t = T exactly (spacing 10.2 ms, not 10 ms).

Recorded demonstrations (:func:`load_demonstrations`) come from files, one per demonstration
(CSV ``t,<joint names>`` or ``.npz``), each with its own duration, sample rate and noise; they
keep their own time base, and each DMP learns its own tau.

The data set itself (:class:`Demonstrations`) lives in :mod:`lfdpso_pin.learning.dataset`, the recorded
files in :mod:`lfdpso_pin.learning.recordings`; their names are importable from here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.robot import PAPER_HOME, Robot
from .dataset import (  # noqa: F401 (re-exported: the data set Z)
    MAX_DURATION,
    MIN_DURATION,
    MIN_RECORDED_SAMPLES,
    Demonstrations,
    _goal_poses,
    _locked,
    check_duration,
)
from .recordings import (  # noqa: F401 (re-exported: recorded demonstration files)
    LIMIT_TOLERANCE,
    _angles_of,
    _csv_cells,
    _csv_error,
    _is_float,
    _read_csv,
    _read_csv_table,
    _read_npz,
    _read_queries,
    _recorded_goal_pose,
    dof_names,
    load_demonstrations,
    read_demonstration,
)

__all__ = [
    "Demonstrations",
    "min_jerk",
    "paper_time",
    "goal_grid",
    "make_demonstrations",
    "PAPER_GOALS",
    "PAPER_T",
    "PAPER_N",
    "PAPER_HOME",
    "load_demonstrations",
    "read_demonstration",
    "dof_names",
    "fit_report",
]

PAPER_T = 0.5
PAPER_N = 50


def _grid(xs, ys, zs) -> np.ndarray:
    g = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1)
    return g.reshape(-1, 3)


#: The paper's 75 goals (Fig. 3): x in {12, 14, 16} cm, y and z in {-4, -2, 0, 2, 4} cm, in metres.
PAPER_GOALS = _grid([0.12, 0.14, 0.16], np.linspace(-0.04, 0.04, 5), np.linspace(-0.04, 0.04, 5))

_GRIDS = {
    "paper-arm": PAPER_GOALS,
    # The box x 0.35-0.65 m, y -0.25-0.25 m, z 0.25-0.65 m in front of the Panda, 5 x 5 x 5 goals:
    # the paper's 3 levels in x, 15 cm apart, left 3-6 mm generalization errors between them.
    "panda": _grid(np.linspace(0.35, 0.65, 5), np.linspace(-0.25, 0.25, 5), np.linspace(0.25, 0.65, 5)),
    # A comparable box in front of the UR5's reference posture (tool0 at (0.43, 0.11, 0.43) m).
    "ur5": _grid([0.35, 0.45, 0.55], np.linspace(-0.10, 0.30, 5), np.linspace(0.25, 0.55, 5)),
}


def goal_grid(robot: str | Robot) -> np.ndarray:
    """The grid of demonstration goals (M, 3) in metres of a :func:`~lfdpso_pin.load_robot` preset.

    ``robot`` is a preset name or a Robot; a Robot has a grid only when ``load_robot`` built it
    (``robot.preset``), never by its name: a ``Robot(model, ...)`` or ``Robot.from_urdf`` of the
    same URDF has another home posture, so the preset's grid would not fit it.
    """
    # arms engineer (#13.3): the grid follows robot.preset (set by load_robot), not robot.name.
    name = robot.preset if isinstance(robot, Robot) else robot
    if name not in _GRIDS:
        what = f"robot {robot.name!r} (not a load_robot preset)" if isinstance(robot, Robot) else f"robot {name!r}"
        raise LfdPsoError(f"no goal grid for {what}; presets with a grid: {', '.join(_GRIDS)}; pass goals explicitly")
    return _GRIDS[name].copy()


def paper_time(T: float = PAPER_T, n: int = PAPER_N) -> np.ndarray:
    """Sample times ``linspace(0, T, n)``: both endpoints included (see the module docstring)."""
    T = check_positive(T, "T")
    n = check_positive(n, "n", integer=True, minimum=3)
    return np.linspace(0.0, T, n)


def min_jerk(q0, q1, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk trajectory from ``q0`` at ``t[0]`` to ``q1`` at ``t[-1]`` (paper ref. [18]).

    ``q(t) = q0 + (q1 - q0) s(u)``, ``s = 10u^3 - 15u^4 + 6u^5``, ``u = (t - t0) / T``: velocity and
    acceleration are zero at both ends.

    Parameters
    ----------
    q0, q1 : array_like, (nq,)
        Start and end configurations.
    t : array_like, (N,)
        Increasing sample times.

    Returns
    -------
    q, qd, qdd : ndarray, (N, nq)
        Positions, velocities and accelerations.
    """
    q0 = as_array(q0, "q0", (None,))
    q1 = as_array(q1, "q1", q0.shape)
    t = as_array(t, "t", (None,))
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise LfdPsoError("t must hold at least 2 strictly increasing times")
    T = t[-1] - t[0]
    u = ((t - t[0]) / T)[:, None]
    s = u**3 * (10 - 15 * u + 6 * u**2)
    sd = 30 * u**2 * (1 - u) ** 2 / T
    sdd = 60 * u * (1 - u) * (1 - 2 * u) / T**2
    dq = q1 - q0
    return q0 + dq * s, dq * sd, dq * sdd


def make_demonstrations(
    robot: Robot, goals=None, q_home=None, T: float = PAPER_T, n: int = PAPER_N, **ik_kwargs
) -> Demonstrations:
    """Minimum-jerk demonstrations from ``q_home`` to ``IK(goal)`` for every goal.

    IK is warm-started from the home pose for every goal, so that all demonstrations stay on one
    IK branch and the goal-to-joints map the generalizer learns is smooth.

    Parameters
    ----------
    robot : Robot
    goals : array_like, (M, 3), optional
        Goal points in metres; the robot's :func:`goal_grid` by default.
    q_home : array_like, (nq,), optional
        Start configuration; ``robot.q_ref`` by default.
    T, n : float, int
        Duration and number of samples (the paper: 0.5 s, 50).

    Raises
    ------
    UnreachableError
        Naming the first goal that IK cannot reach.
    """
    goals = goal_grid(robot) if goals is None else as_array(goals, "goals", (None, 3))
    if len(goals) == 0:
        raise LfdPsoError("goals are empty")
    q_home = robot.q_ref if q_home is None else robot.check_q(q_home, "q_home")
    t = paper_time(T, n)
    ik_kwargs.setdefault("posture_gain", 0.1 if robot.nq > 3 else 0.0)
    Q, QD, QDD = [], [], []
    for g in goals:
        q_goal = robot.ik(g, q_home, **ik_kwargs)
        q, qd, qdd = min_jerk(q_home, q_goal, t)
        Q.append(q), QD.append(qd), QDD.append(qdd)
    poses = _goal_poses(robot, [q[-1] for q in Q])
    return Demonstrations(
        goals.copy(), t, np.array(Q), np.array(QD), np.array(QDD), locked_joints=_locked(robot), goal_poses=poses
    )


def fit_report(model, demos: Demonstrations, robot: Robot) -> dict:
    """What ``lfdpso-pin fit`` prints: the demonstrations, the DMP fit and the leave-one-out errors.

    Parameters
    ----------
    model : MPG or RTG
        Fitted on ``demos``.
    demos : Demonstrations
    robot : Robot
        For the end-effector positions (Pinocchio FK) of the leave-one-out predictions.

    Returns
    -------
    dict
        ``n_demos``; ``durations_s`` and ``n_samples`` (M,); ``fit_error_rad`` (M,), the largest
        joint deviation of each demonstration's DMP from its samples, and ``fit_rms_rad`` (M,)
        the RMS of those deviations (about the sensor noise); ``loo_goal_error_m`` (M,),
        the distance from each demonstration's query to the end-effector position at the end of
        the trajectory predicted from all the other demonstrations; ``loo_duration_error`` (M,),
        the relative error of that prediction's duration; ``loo_orientation_error_rad`` (M,), the
        angle between each demonstration's goal orientation (:attr:`Demonstrations.goal_poses`,
        else FK of its last sample) and the end-effector orientation at the end of that prediction.
    """
    loo = model.leave_one_out()
    ee = robot.fk_batch(loo["y_end"])
    durations = demos.durations
    goal_rot = demos.goal_rotations
    if goal_rot is None:
        ends = demos.q[:, -1] if not demos.per_demo else np.array([q[-1] for q in demos.q])
        goal_rot = np.array([robot.fk_pose(q).rotation for q in ends])
    rot_err = np.array(
        [np.linalg.norm(pin.log3(robot.fk_pose(q).rotation.T @ R)) for q, R in zip(loo["y_end"], goal_rot)]
    )
    return dict(
        n_demos=len(demos),
        durations_s=durations,
        n_samples=demos.n_samples,
        fit_error_rad=np.asarray(model.fit_error_),
        fit_rms_rad=np.asarray(model.fit_rms_),
        loo_goal_error_m=np.linalg.norm(ee - demos.queries, axis=1),
        loo_duration_error=np.abs(loo["tau"] / durations - 1.0),
        loo_orientation_error_rad=rot_err,
    )
