"""Demonstrations: minimum-jerk joint trajectories to goal points (section 3.1), and recorded ones from files.

The paper records 75 demonstrations of T = 0.5 s with dt = 0.01 s and N = 50 samples. The text's
eq. (7) and (8) disagree on whether the last sample is at (N-1) dt or N dt; we place the N = 50
samples at ``t_k = k T / (N - 1)``, k = 0..49, so that the first sample is the home pose at t = 0
and the last is the goal at t = T exactly (spacing 10.2 ms, not 10 ms).

Recorded demonstrations (:func:`load_demonstrations`) come from files, one per demonstration
(CSV ``t,<joint names>`` or ``.npz``), each with its own duration, sample rate and noise; they
keep their own time base, and each DMP learns its own tau.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._base.io import read_npy, read_npz
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.robot import PAPER_HOME, Robot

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

#: Fewest samples a recorded demonstration may have (a DMP has 20 weights per joint: below ~10
#: samples the least-squares fit is mostly the minimum-norm guess).
MIN_RECORDED_SAMPLES = 10
#: How far outside the joint limits a recorded sample may lie, rad (see :func:`read_demonstration`).
LIMIT_TOLERANCE = 5e-3
#: Shortest and longest duration of a demonstration, s. A DMP's accelerations scale as 1/tau^2: a
#: 1e-308 s demonstration gives infinite ones; 1e9 s (30 years) is a unit mistake (ms, ns).
MIN_DURATION, MAX_DURATION = 1e-3, 1e5


def check_duration(duration: float, what: str) -> None:
    """Refuse a demonstration duration outside [:data:`MIN_DURATION`, :data:`MAX_DURATION`] s."""
    if not MIN_DURATION <= duration <= MAX_DURATION:
        raise LfdPsoError(
            f"{what}: lasts {duration:.6g} s; a demonstration lasts {MIN_DURATION:g} to {MAX_DURATION:g} s "
            "(are the times in seconds?)"
        )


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


@dataclass
class Demonstrations:
    """A set of demonstrations, the paper's data set Z (eq. 1).

    Two layouts share this class:

    * one common time base (the paper's synthetic grids): ``t`` (N,) and arrays ``q``, ``qd``,
      ``qdd`` of shape (M, N, nv);
    * a time base per demonstration (recordings, :func:`load_demonstrations`): ``t`` is a list of
      M arrays (N_k,) and ``q`` a list of M arrays (N_k, nv), each with its own duration, sample
      rate and sample count; ``qd`` and ``qdd`` are then None.

    Attributes
    ----------
    queries : ndarray, (M, 3)
        Task parameters of each demonstration: its goal point, metres.
    t : ndarray (N,), or list of M ndarrays (N_k,)
        Sample times, seconds.
    q : ndarray (M, N, nv), or list of M ndarrays (N_k, nv)
        Joint angles (rad or m), in the robot's order of degrees of freedom. For arms without
        continuous joints these are Pinocchio configurations too (nq == nv).
    qd, qdd : ndarray (M, N, nv), or None
        Velocities and accelerations; None when they are not known (recordings: the DMPs are
        then fitted on positions only, see :meth:`lfdpso_pin.dmp.DMP.fit_positions`).
    joint_names : tuple of str, optional
        Name of the joint of every column of ``q`` (Pinocchio's ``model.names``).
    ee_frame : str, optional
        The frame whose position the queries are.
    sources : tuple of str, optional
        The file each demonstration was read from.
    locked_joints : dict of str to float, optional
        The robot's locked joints and their values (:attr:`Robot.locked_joints`), when known:
        the demonstrations hold for those values only.
    goal_poses : ndarray (M, 7), optional
        The end-effector pose at the last sample of every demonstration, ``x y z qx qy qz qw``
        (metres; quaternion x y z w): from its file, else Pinocchio's FK. A model fitted with
        ``MPG(query_kind="pose")`` learns from them.
    """

    queries: np.ndarray
    t: np.ndarray | list
    q: np.ndarray | list
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    joint_names: tuple | None = None
    ee_frame: str | None = None
    sources: tuple | None = None
    locked_joints: dict | None = None
    goal_poses: np.ndarray | None = None

    def __post_init__(self):
        self.queries = as_array(self.queries, "demonstrations.queries", (None, None))
        M = len(self.queries)
        if M == 0:
            raise LfdPsoError("demonstrations are empty")
        if isinstance(self.t, (list, tuple)) and len(self.t) > 0 and np.ndim(self.t[0]) == 1:
            self._check_per_demo(M)
        else:
            self._check_common(M)
        if self.joint_names is not None:
            self.joint_names = tuple(str(n) for n in self.joint_names)
            if len(self.joint_names) != self.n_joints:
                raise LfdPsoError(
                    f"demonstrations.joint_names has {len(self.joint_names)} names for {self.n_joints} joint columns"
                )
        if self.sources is not None:
            self.sources = tuple(str(s) for s in self.sources)
        if self.locked_joints is not None:
            self.locked_joints = {str(k): float(v) for k, v in dict(self.locked_joints).items()}
        if self.goal_poses is not None:
            self.goal_poses = as_array(self.goal_poses, "demonstrations.goal_poses", (M, 7)).copy()
            norms = np.linalg.norm(self.goal_poses[:, 3:], axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-6):
                k = int(np.argmax(np.abs(norms - 1.0)))
                raise LfdPsoError(
                    f"demonstrations.goal_poses[{k}]: the quaternion (x y z w) has norm {norms[k]:.6g}, not 1"
                )

    @property
    def goal_rotations(self) -> np.ndarray | None:
        """The orientations of :attr:`goal_poses` as rotation matrices (M, 3, 3), or None."""
        if self.goal_poses is None:
            return None
        return np.array([pin.XYZQUATToSE3(p).rotation for p in self.goal_poses])

    def _check_common(self, M):
        self.t = as_array(self.t, "demonstrations.t", (None,))
        N = len(self.t)
        if N >= 2:
            check_duration(float(self.t[-1] - self.t[0]), "demonstrations.t")
        for name in ("q", "qd", "qdd"):
            arr = getattr(self, name)
            if arr is None and name != "q":
                continue
            if isinstance(arr, (list, tuple)) and len({np.shape(d) for d in arr}) > 1:
                raise LfdPsoError(
                    f"demonstrations.{name} have unequal lengths (shapes "
                    f"{sorted({np.shape(d) for d in arr})}) but share one time base t; "
                    "give t as a list of one time array per demonstration"
                )
            arr = as_array(arr, f"demonstrations.{name}")
            if arr.ndim != 3 or arr.shape[:2] != (M, N) or (name != "q" and arr.shape != self.q.shape):
                raise LfdPsoError(f"demonstrations.{name} must have shape (M={M}, N={N}, nq), got {arr.shape}")
            setattr(self, name, arr)

    def _check_per_demo(self, M):
        if len(self.t) != M or len(self.q) != M:
            raise LfdPsoError(
                f"demonstrations: {M} queries but {len(self.t)} time arrays and {len(self.q)} trajectories"
            )
        if self.qd is not None or self.qdd is not None:
            raise LfdPsoError(
                "demonstrations with a time base per demonstration take positions only (qd and qdd must be None)"
            )
        ts, qs = [], []
        for k, (t, q) in enumerate(zip(self.t, self.q)):
            t = as_array(t, f"demonstrations.t[{k}]", (None,))
            if len(t) < MIN_RECORDED_SAMPLES or np.any(np.diff(t) <= 0):
                raise LfdPsoError(
                    f"demonstrations.t[{k}] must hold at least {MIN_RECORDED_SAMPLES} strictly increasing times"
                )
            check_duration(float(t[-1] - t[0]), f"demonstrations.t[{k}]")
            q = as_array(q, f"demonstrations.q[{k}]", (len(t), None if not qs else qs[0].shape[1]))
            ts.append(t), qs.append(q)
        self.t, self.q = ts, qs

    @property
    def per_demo(self) -> bool:
        """True when every demonstration has its own time base (``t`` is a list)."""
        return isinstance(self.t, list)

    @property
    def n_joints(self) -> int:
        """Number of joint columns (nv)."""
        return int(self.q[0].shape[-1])

    @property
    def durations(self) -> np.ndarray:
        """Duration ``t[-1] - t[0]`` of every demonstration (M,), seconds: the DMPs' tau."""
        if self.per_demo:
            return np.array([t[-1] - t[0] for t in self.t])
        return np.full(len(self), self.t[-1] - self.t[0])

    @property
    def n_samples(self) -> np.ndarray:
        """Sample count of every demonstration (M,)."""
        if self.per_demo:
            return np.array([len(t) for t in self.t])
        return np.full(len(self), len(self.t))

    def __len__(self) -> int:
        return len(self.queries)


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


def _goal_poses(robot: Robot, q_end) -> np.ndarray:
    """End-effector poses ``x y z qx qy qz qw`` (M, 7) of the last samples, by Pinocchio's FK."""
    return np.array([pin.SE3ToXYZQUAT(robot.fk_pose(q)) for q in q_end]).reshape(-1, 7)


# ---------------------------------------------------------------------------- recorded demonstrations
def dof_names(robot: Robot) -> tuple[str, ...]:
    """Name of the joint of every degree of freedom (nv), in Pinocchio's order (``model.names``).

    These are the column names of a demonstration file. Joints with more than one degree of
    freedom (spherical, free flyer) have no single angle and are refused.
    """
    model = robot.model
    names = []
    for j in range(1, model.njoints):
        if model.nvs[j] != 1:
            raise LfdPsoError(
                f"joint {model.names[j]!r} has {model.nvs[j]} degrees of freedom: demonstrations "
                "are read for 1-dof joints (revolute, prismatic, continuous) only"
            )
        names.append(str(model.names[j]))
    return tuple(names)


def _angles_of(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """Pinocchio configurations (N, nq) -> joint angles (N, nv), unwrapped along time."""
    to_angles = getattr(robot, "angles", None)  # robot.angles comes with continuous-joint support
    if to_angles is not None:
        A = np.asarray(to_angles(Q), dtype=float)
    elif robot.model.nq == robot.model.nv:
        A = Q.copy()
    else:  # pragma: no cover - only without robot.angles
        raise LfdPsoError(f"{robot.name} has continuous joints, which this version of Robot cannot convert")
    return np.unwrap(A, axis=0) if robot.model.nq != robot.model.nv else A


def _csv_cells(line: str) -> list[str]:
    return [c.strip().strip('"') for c in line.split(",")]


def _read_csv(path: Path) -> tuple[list[str], np.ndarray, object]:
    """Header names, values (rows, cols), and a function giving the file line of a row.

    Blank lines and lines starting with '#' are skipped. The values are parsed by numpy's C reader
    (``np.loadtxt``), which streams the file: a 1e6-row file used to peak at 16 times its size
    as lists of Python floats. A file numpy refuses is scanned once more, line by line, for the
    line and column to name.
    """
    header, header_line = None, 0
    try:
        with open(path, encoding="utf-8-sig") as f:  # spreadsheets save a byte-order mark
            for lineno, line in enumerate(f, start=1):
                line = line.strip()
                if line and not line.startswith("#"):
                    header, header_line = _csv_cells(line), lineno
                    break
    except (OSError, UnicodeDecodeError) as exc:
        raise LfdPsoError(f"{path}: cannot read demonstration file ({exc})") from None
    if header is None:
        raise LfdPsoError(f"{path}: empty demonstration file (expected a header 't,<joint names>')")
    if header[0] != "t":
        raise LfdPsoError(
            f"{path}: line {header_line}: the header must start with 't' (time, s), then the joint "
            f"names; got {','.join(header)[:80]!r}"
        )
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise LfdPsoError(f"{path}: line {header_line}: column {dup!r} appears twice in the header")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": checked below
            values = np.loadtxt(
                path, delimiter=",", comments="#", skiprows=header_line, ndmin=2, encoding="utf-8-sig", quotechar='"'
            )
        ok = values.size == 0 or values.shape[1] == len(header)
    except (ValueError, UnicodeDecodeError):
        ok = False
    if not ok:
        _csv_error(path, header, header_line)
    values = values.reshape(-1, len(header))

    def line_of(row: int) -> int:
        """File line of data row ``row`` (only computed for an error message)."""
        with open(path, encoding="utf-8-sig") as f:
            seen = -1
            for lineno, line in enumerate(f, start=1):
                text = line.strip()
                if lineno > header_line and text and not text.startswith("#"):
                    seen += 1
                    if seen == row:
                        return lineno
        return -1

    return header, values, line_of


def _csv_error(path: Path, header: list[str], header_line: int):
    """Raise the error of the first bad data line (numpy refused the file), storing nothing."""
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for lineno, line in enumerate(f, start=1):
            line = line.strip()
            if lineno <= header_line or not line or line.startswith("#"):
                continue
            cells = _csv_cells(line.split("#")[0])
            if len(cells) != len(header):
                raise LfdPsoError(
                    f"{path}: line {lineno}: {len(cells)} values, but the header has {len(header)} columns"
                )
            col = next((i for i, c in enumerate(cells) if not _is_float(c)), None)
            if col is not None:
                raise LfdPsoError(f"{path}: line {lineno}, column {header[col]!r}: {cells[col]!r} is not a number")
    raise LfdPsoError(f"{path}: not a table of numbers (numpy cannot read it)")


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_npz(path: Path, robot: Robot) -> tuple[list[str], np.ndarray, object]:
    """``t (N,)``, ``q (N, nq-columns)`` and ``joint_names``: as a CSV table of angles (rows = samples)."""
    data = read_npz(path, "demonstration file", keys=("t", "q", "joint_names"))
    missing = [k for k in ("t", "q", "joint_names") if k not in data]
    if missing:
        raise LfdPsoError(
            f"{path}: missing array(s) {', '.join(missing)} (expected t (N,), q (N, n), joint_names (n,))"
        )
    if data["joint_names"].dtype.kind != "U" or data["joint_names"].ndim > 1:
        raise LfdPsoError(f"{path}: joint_names must be text (n,), got {data['joint_names'].dtype}")
    names = [str(n) for n in np.atleast_1d(data["joint_names"])]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise LfdPsoError(f"{path}: joint {dup!r} appears twice in joint_names")
    t = np.asarray(data["t"])
    q = np.asarray(data["q"])
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise LfdPsoError(f"{path}: t must have shape (N,) and q (N, n), got {t.shape} and {q.shape}")
    if t.dtype.kind not in "iuf" or q.dtype.kind not in "iuf":  # not complex, bool or text
        raise LfdPsoError(f"{path}: t and q must be real numbers, got {t.dtype} and {q.dtype}")
    model = robot.model
    # The file's q holds Pinocchio configuration columns: 2 per continuous joint (cos, sin).
    widths = [int(model.nqs[model.getJointId(n)]) if model.existJointName(n) else 1 for n in names]
    if sum(widths) != q.shape[1]:
        raise LfdPsoError(
            f"{path}: q has {q.shape[1]} columns but joint_names {names} need {sum(widths)} "
            "(one per joint, two (cos, sin) per continuous joint)"
        )
    order = dof_names(robot)
    if set(names) == set(order) and robot.model.nq != robot.model.nv:
        # Reorder configuration columns into the model's order, then map to angles.
        starts = np.cumsum([0] + widths[:-1])
        cols = np.concatenate(
            [np.arange(starts[names.index(n)], starts[names.index(n)] + widths[names.index(n)]) for n in order]
        )
        Q = q[:, cols].astype(float)
        if not np.all(np.isfinite(Q)):
            i, c = np.argwhere(~np.isfinite(Q))[0]
            raise LfdPsoError(f"{path}: sample {i}: q contains NaN or inf (column {int(cols[c])})")
        values = np.column_stack([t, _angles_of(robot, Q)])
        names = list(order)
    else:
        values = np.column_stack([t, q]).astype(float)
    return ["t", *names], values, lambda row: row


def read_demonstration(
    path, robot: Robot, *, limit_tolerance: float = LIMIT_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """Read one recorded demonstration and check it against the robot.

    Parameters
    ----------
    path : str or Path
        ``.csv``: a header ``t,<joint names>`` (any column order), then one row per sample: time in
        seconds, joint angles in radians (metres for prismatic joints), continuous joints unwrapped.
        Blank lines and lines starting with ``#`` are skipped. ``.npz``: ``t (N,)``, ``q (N, n)``
        (Pinocchio configuration columns, ``(cos, sin)`` for a continuous joint) and
        ``joint_names (n,)``, read without pickle.
    robot : Robot
    limit_tolerance : float, default 5e-3
        How far (rad or m) a sample may lie outside the joint limits: a home pose at a limit (the
        Kinova's fifth joint) read with 0.5 mrad noise crosses it by 1-2 mrad; 5 mrad is 10
        sigma of that noise, and far below a demonstration that really leaves the limits.

    Returns
    -------
    t : ndarray (N,)
        Sample times as recorded (any start, any rate).
    angles : ndarray (N, nv)
        Joint angles in the robot's order (:func:`dof_names`).

    Raises
    ------
    LfdPsoError
        Naming the file and the line (CSV) or sample (npz) and column: a missing joint column or a
        column the robot lacks, a value that is not a number or is NaN, non-increasing ``t``, fewer
        than 10 samples, a sample outside the joint limits.
    """
    path = Path(path)
    if not path.is_file():
        raise LfdPsoError(f"no such demonstration file: {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        header, values, line_of = _read_csv(path)
        where = lambda i: f"line {line_of(i)}"  # noqa: E731
    elif suffix == ".npz":
        header, values, _ = _read_npz(path, robot)
        where = lambda i: f"sample {i}"  # noqa: E731
    else:
        raise LfdPsoError(f"{path}: unknown demonstration format {suffix!r}; use .csv or .npz")
    order = dof_names(robot)
    columns = header[1:]
    for k, name in enumerate(columns):
        if name not in order:
            raise LfdPsoError(
                f"{path}: column {name!r} (column {k + 2}) is not a joint of {robot.name}; "
                f"its joints: {', '.join(order)}"
            )
    for name in order:
        if name not in columns:
            raise LfdPsoError(f"{path}: missing joint column {name!r}; header: {','.join(header)}")
    n = len(values)
    if n < MIN_RECORDED_SAMPLES:
        raise LfdPsoError(f"{path}: {n} samples; a demonstration needs at least {MIN_RECORDED_SAMPLES}")
    bad = ~np.isfinite(values)
    if np.any(bad):
        i, c = np.argwhere(bad)[0]
        raise LfdPsoError(f"{path}: {where(i)}, column {header[c]!r}: {values[i, c]} (NaN or inf)")
    t = values[:, 0]
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise LfdPsoError(
            f"{path}: {where(i)}: t = {float(t[i])!r} s does not increase (previous sample: {float(t[i - 1])!r} s)"
        )
    check_duration(t[-1] - t[0], str(path))
    angles = values[:, [1 + columns.index(name) for name in order]]
    # A continuous joint's angle is known up to whole turns: start every demonstration within half
    # a turn of the home posture, so that all of them (CSV unwrapped from any turn, npz (cos, sin))
    # agree and the start and the goal generalize.
    model = robot.model
    turns = [model.idx_vs[j] for j in range(1, model.njoints) if model.nqs[j] == 2 and model.nvs[j] == 1]
    if turns:
        home = np.asarray(robot.q_ref, dtype=float)
        home = home if home.shape == (angles.shape[1],) else _angles_of(robot, home[None])[0]
        angles[:, turns] -= 2 * np.pi * np.round((angles[0, turns] - home[turns]) / (2 * np.pi))
    tol = check_positive(limit_tolerance, "limit_tolerance", minimum=0.0)
    lower = np.asarray(robot.lower, dtype=float)
    upper = np.asarray(robot.upper, dtype=float)
    if lower.shape == (angles.shape[1],):  # angle limits (nv); infinite for continuous joints
        out = (angles < lower - tol) | (angles > upper + tol)
        if np.any(out):
            i, j = np.argwhere(out)[0]
            raise LfdPsoError(
                f"{path}: {where(i)}, column {order[j]!r}: {angles[i, j]:.6g} is outside the joint "
                f"limits [{lower[j]:.6g}, {upper[j]:.6g}]"
            )
    return t, angles


def _read_queries(queries, m: int) -> np.ndarray:
    """Explicit queries: an array (M, d), or a file (.npy (M, d), or .csv with a header row)."""
    if isinstance(queries, (str, Path)):
        path = Path(queries)
        if not path.is_file():
            raise LfdPsoError(f"no such queries file: {path}")
        if path.suffix.lower() == ".npy":
            arr = read_npy(path, "queries file")
        elif path.suffix.lower() == ".csv":
            header, arr, lines = _read_csv_table(path)
        else:
            raise LfdPsoError(f"{path}: unknown queries format {path.suffix!r}; use .csv or .npy")
        name = str(path)
    else:
        arr, name = queries, "queries"
    arr = as_array(arr, name, (None, None))
    if arr.shape[0] != m:
        raise LfdPsoError(f"{name}: {arr.shape[0]} queries for {m} demonstrations")
    return arr


def _read_csv_table(path: Path):
    """A numeric CSV with one header row (any names), for query files."""
    text = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip() and not ln.startswith("#")]
    if not text:
        raise LfdPsoError(f"{path}: empty queries file")
    header = [c.strip() for c in text[0].split(",")]
    rows = []
    for lineno, line in enumerate(text[1:], start=2):
        try:
            rows.append([float(c) for c in line.split(",")])
        except ValueError:
            raise LfdPsoError(f"{path}: line {lineno}: {line[:80]!r} is not a row of numbers") from None
        if len(rows[-1]) != len(header):
            raise LfdPsoError(f"{path}: line {lineno}: {len(rows[-1])} values, the header has {len(header)}")
    return header, np.array(rows).reshape(len(rows), len(header)), None


def load_demonstrations(
    paths, robot: Robot, queries=None, *, limit_tolerance: float = LIMIT_TOLERANCE
) -> Demonstrations:
    """Read recorded demonstrations (one file each) into :class:`Demonstrations` with a time base per demo.

    Every file is read and checked (:func:`read_demonstration`) before anything is returned, so a
    bad file is reported before any fitting. Each demonstration keeps its own times, shifted to
    start at 0: its duration is the tau its DMP learns.

    Parameters
    ----------
    paths : str, Path or sequence of them
        ``.csv`` or ``.npz`` demonstration files, see :func:`read_demonstration`.
    robot : Robot
        The arm the demonstrations were recorded on; columns are matched to its joints by name.
    queries : array_like (M, d), str or Path, optional
        The query of every demonstration, in the order of ``paths``: an array, or a ``.npy``
        (M, d) or ``.csv`` (a header row, then M rows) file. Default: the end-effector position
        (Pinocchio FK of ``robot.ee_frame``) at the last sample of each demonstration.
    limit_tolerance : float, default 5e-3
        See :func:`read_demonstration`.

    Returns
    -------
    Demonstrations
        ``t`` and ``q`` are lists (per-demonstration time base), ``qd = qdd = None``,
        ``joint_names`` and ``ee_frame`` set, ``sources`` the file names.
    """
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    if not paths:
        raise LfdPsoError("no demonstration files given")
    ts, qs = [], []
    for p in paths:
        t, angles = read_demonstration(p, robot, limit_tolerance=limit_tolerance)
        ts.append(t - t[0])
        qs.append(angles)
    poses = _goal_poses(robot, [a[-1] for a in qs])
    for k, p in enumerate(paths):
        recorded = _recorded_goal_pose(Path(p))
        if recorded is not None:
            poses[k] = recorded
    if queries is None:
        q_end = np.array([a[-1] for a in qs])
        queries = robot.fk_batch(q_end)  # robot.fk_batch takes angles once continuous joints are supported
    else:
        queries = _read_queries(queries, len(paths))
    return Demonstrations(
        queries,
        ts,
        qs,
        joint_names=dof_names(robot),
        ee_frame=robot.ee_frame,
        sources=tuple(str(p) for p in paths),
        locked_joints=_locked(robot),
        goal_poses=poses,
    )


def _locked(robot) -> dict | None:
    """The robot's locked joints (a Robot built by this package records them; others: unknown)."""
    return getattr(robot, "locked_joints", None)


def _recorded_goal_pose(path: Path) -> np.ndarray | None:
    """An npz demonstration's own ``goal_pose`` (7,): x y z qx qy qz qw, when it has one."""
    if path.suffix.lower() != ".npz":
        return None
    data = read_npz(path, "demonstration file", keys=("goal_pose",))
    if "goal_pose" not in data:
        return None
    pose = as_array(data["goal_pose"], f"{path}: goal_pose (x y z qx qy qz qw)", (7,))
    n = float(np.linalg.norm(pose[3:]))
    if abs(n - 1.0) > 1e-3:
        raise LfdPsoError(f"{path}: goal_pose: the quaternion (x y z w) has norm {n:.6g}, not 1")
    return np.r_[pose[:3], pose[3:] / n]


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
