"""Recorded demonstrations: one file each (CSV ``t,<joint names>`` or ``.npz``), read and checked.

Each recording keeps its own time base (duration, sample rate, sample count) and its sensor noise; its
columns are matched to the robot's joints by name (:func:`dof_names`), its samples checked against the
joint limits (:data:`LIMIT_TOLERANCE`). :func:`load_demonstrations` reads every file before it returns a
:class:`~lfdpso_pin.demonstrations.Demonstrations` with a time base per demonstration.

Private module: the public face is :mod:`lfdpso_pin.demonstrations`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .._base.io import read_npy, read_npz
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from ..world.robot import Robot
from .dataset import MIN_RECORDED_SAMPLES, Demonstrations, _goal_poses, _locked, check_duration

#: How far outside the joint limits a recorded sample may lie, rad (see :func:`read_demonstration`).
LIMIT_TOLERANCE = 5e-3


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
