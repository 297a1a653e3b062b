"""The model file of :class:`lfdpso_pin.generalization.MPG` / ``RTG``: its members, written and read back checked.

``.npz`` without pickle: the training queries and DMP parameters, the sample times, the fitted kernel
hyperparameters and every setting. Reading checks every field, with bounds, before anything is built
from it: an edited or damaged file fails with one line, not deep inside scikit-learn or numpy.

The robot a model was fitted on (its joint names, end-effector frame and locked joints, recorded in the file)
is checked against another robot here too (:func:`check_names_record`, :func:`check_locked_record`).

Private module: :meth:`MPG.save` and :meth:`MPG.load` are the public face (and :meth:`MPG.check_joint_names`,
:meth:`MPG.check_locked_joints`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._base.io import read_npz
from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError
from .dmp import MIN_SAMPLES

FORMAT = "lfdpso_pin.generalization/1"

REQUIRED_KEYS = (
    "cls",
    "kernel",
    "n_basis",
    "alpha_z",
    "beta_z",
    "alpha_x",
    "substeps",
    "n_restarts_optimizer",
    "random_state",
    "X_train",
    "Y_train",
    "t",
    "n_joints",
    "theta",
)
#: The members a model file may have; nothing else in the archive is read, so a member that
#: :meth:`MPG.save` writes must be listed here (tests/test_file_defects.py checks it).
MODEL_KEYS = (
    "format",
    *REQUIRED_KEYS,
    "n_out",
    "n_samples",
    "fit_error",
    "fit_rms",
    "theta_tau",
    "theta_y0",
    "joint_names",
    "ee_frame",
    "bandwidth",
    "locked_names",
    "locked_values",
    "query_kind",
    "orientation_reference",
)


def setting(data: dict, key: str, path: Path, *, integer: bool = False, minimum=None):
    """One numeric setting of a model file: a single real number (bounds are the class's)."""
    v = data[key]
    if v.shape != () or v.dtype.kind not in "iuf":
        raise LfdPsoError(f"{path} is damaged: {key} must be a single number, got {v.dtype} of shape {v.shape}")
    return check_positive(v.item(), f"{path.name}: {key}", integer=integer, minimum=minimum)


def text(data: dict, key: str, path: Path) -> str:
    """One text field of a model file."""
    v = data[key]
    if v.shape != () or v.dtype.kind != "U":
        raise LfdPsoError(f"{path} is damaged: {key} must be text, got {v.dtype} of shape {v.shape}")
    return str(v)


def _locked_arrays(locked: dict | None) -> dict:
    """The model file's record of the locked joints: names and values (an empty record: none locked)."""
    if locked is None:
        return {}
    names = sorted(locked)
    return {
        "locked_names": np.array(names, dtype=str).reshape(len(names)),
        "locked_values": np.array([locked[n] for n in names], dtype=float),
    }


def model_arrays(model, thetas: dict) -> dict:
    """The members of ``model``'s file: what :meth:`MPG.save` writes (``thetas``: the GPRs' hyperparameters)."""
    theta = thetas.get("shape", np.empty(0))
    rs = -1 if model.random_state is None else int(model.random_state)
    return dict(
        format=np.array(FORMAT),
        cls=np.array(type(model).__name__),
        kernel=np.array(model.kernel),
        n_basis=np.array(model.dmp_.n_basis),
        alpha_z=np.array(model.dmp_.alpha_z),
        beta_z=np.array(model.dmp_.beta_z),
        alpha_x=np.array(model.dmp_.alpha_x),
        substeps=np.array(model.dmp_.substeps),
        n_restarts_optimizer=np.array(int(model.n_restarts_optimizer)),
        random_state=np.array(rs),
        X_train=model.X_train_,
        Y_train=model.Y_train_,
        n_joints=np.array(model.n_joints_),
        theta=theta,
        **{k: np.array(v) for k, v in model._extra_settings().items()},
        # Recorded demonstrations (each its own time base) store an empty t; n_out is the
        # sample count of predictions, n_samples the setting (-1: None).
        t=model.t_ if model.t_ is not None else np.empty(0),
        n_out=np.array(model.n_samples_),
        n_samples=np.array(-1 if model.n_samples is None else int(model.n_samples)),
        fit_error=getattr(model, "fit_error_", np.empty(0)),
        fit_rms=getattr(model, "fit_rms_", np.empty(0)),
        **{f"theta_{name}": th for name, th in thetas.items() if name != "shape"},
        **({} if model.joint_names_ is None else {"joint_names": np.array(model.joint_names_, dtype=str)}),
        **({} if model.ee_frame_ is None else {"ee_frame": np.array(model.ee_frame_)}),
        **_locked_arrays(getattr(model, "locked_joints_", None)),
        query_kind=np.array(model.query_kind),
        **({} if model.orientation_reference_ is None else {"orientation_reference": model.orientation_reference_}),
    )


def read_header(path: Path, cls_name: str) -> tuple[dict, str, dict]:
    """The members of a model file, the class name it holds, and its (common) settings, each checked.

    Class-specific settings (RTG's ``bandwidth``) are the class's ``_load_extra``.
    """
    data = read_npz(path, "model file", keys=MODEL_KEYS)
    if "format" not in data or text(data, "format", path) != FORMAT:
        raise LfdPsoError(f"{path} was not written by {cls_name}.save")
    missing = set(REQUIRED_KEYS) - set(data)
    if missing:
        raise LfdPsoError(f"{path} is incomplete: missing {sorted(missing)}")
    kind = text(data, "cls", path)
    rs = setting(data, "random_state", path, integer=True, minimum=-1)
    settings = dict(
        n_basis=setting(data, "n_basis", path, integer=True, minimum=1),
        alpha_z=setting(data, "alpha_z", path),
        beta_z=setting(data, "beta_z", path),
        alpha_x=setting(data, "alpha_x", path),
        n_restarts_optimizer=setting(data, "n_restarts_optimizer", path, integer=True, minimum=0),
        random_state=None if rs < 0 else rs,
        kernel=text(data, "kernel", path),
        substeps=setting(data, "substeps", path, integer=True, minimum=1),
    )
    if "n_samples" in data:
        n_samples = setting(data, "n_samples", path, integer=True, minimum=-1)
        if n_samples > 0:
            settings["n_samples"] = n_samples
    settings["query_kind"] = text(data, "query_kind", path) if "query_kind" in data else "position"
    return data, kind, settings


def read_fit(data: dict, path: Path, dmp, query_kind: str) -> dict:
    """The fitted state of a model file, checked against its DMP (``dmp``) and query kind.

    Returns
    -------
    dict
        ``nq``, ``X``, ``Y``, ``t``, ``n_out`` (for ``MPG._set_data``); ``fit_error``, ``fit_rms``,
        ``joint_names``, ``ee_frame``, ``locked_joints``, ``orientation_reference``; ``thetas``: the stored
        hyperparameters by group (``shape``, ``tau``, ``y0``).
    """
    nq = setting(data, "n_joints", path, integer=True, minimum=1)
    X = as_array(data["X_train"], f"{path.name}: X_train", (None, None))
    if X.shape[0] < 2 or X.shape[1] < 1:
        raise LfdPsoError(f"{path} is damaged: X_train has shape {X.shape}; a model has 2 or more demonstrations")
    Y = as_array(data["Y_train"], f"{path.name}: Y_train", (X.shape[0], nq * dmp.n_basis + 1 + 2 * nq))
    if np.any(Y[:, nq * dmp.n_basis] <= 0):
        raise LfdPsoError(f"{path} is damaged: a demonstration's duration tau (Y_train) is not > 0")
    t = as_array(data["t"], f"{path.name}: t", (None,))
    if t.size and (t.size < MIN_SAMPLES or np.any(np.diff(t) <= 0)):
        raise LfdPsoError(f"{path} is damaged: t must be empty or {MIN_SAMPLES}+ strictly increasing times")
    t = t if t.size else None
    if "n_out" in data:
        n_out = setting(data, "n_out", path, integer=True, minimum=2)
    elif t is not None:  # a file written before per-demonstration time bases
        n_out = len(t)
    else:
        raise LfdPsoError(f"{path} is incomplete: missing ['n_out']")
    dmp.check_samples(n_out, f"{path.name}: a prediction")
    out = dict(nq=nq, X=X, Y=Y, t=t, n_out=n_out)
    for name in ("fit_error", "fit_rms"):
        v = as_array(data.get(name, np.empty(0)), f"{path.name}: {name}", (None,))
        if v.size not in (0, X.shape[0]):
            raise LfdPsoError(f"{path} is damaged: {name} has {v.size} values for {X.shape[0]} demonstrations")
        out[name] = v
    names = data.get("joint_names")
    if names is not None and (names.dtype.kind != "U" or names.ndim > 1):
        raise LfdPsoError(f"{path} is damaged: joint_names must be text (n_joints,), got {names.dtype}")
    out["joint_names"] = None if names is None else tuple(str(n) for n in np.atleast_1d(names))
    if out["joint_names"] is not None and (len(out["joint_names"]) != nq or len(set(out["joint_names"])) != nq):
        raise LfdPsoError(f"{path} is damaged: joint_names {list(out['joint_names'])[:8]} for {nq} joints")
    out["ee_frame"] = text(data, "ee_frame", path) if "ee_frame" in data else None
    out["locked_joints"] = None
    if "locked_names" in data:  # absent from files saved before locked joints were recorded
        locked = np.atleast_1d(data["locked_names"])
        if locked.dtype.kind != "U" or locked.ndim > 1 or len(set(locked.tolist())) != locked.size:
            raise LfdPsoError(f"{path} is damaged: locked_names must be distinct text names")
        values = as_array(np.atleast_1d(data.get("locked_values", [])), f"{path.name}: locked_values", (locked.size,))
        out["locked_joints"] = dict(zip([str(n) for n in locked], values.tolist()))
    out["orientation_reference"] = None
    if query_kind == "pose":  # a file written before poses has no query_kind: positions
        if "orientation_reference" not in data or X.shape[1] != 6:
            raise LfdPsoError(f"{path} is damaged: a pose model needs 6-D queries and its orientation_reference")
        R = as_array(data["orientation_reference"], f"{path.name}: orientation_reference", (3, 3))
        if not (np.abs(R.T @ R - np.eye(3)).max() <= 1e-9 and np.linalg.det(R) > 0):
            raise LfdPsoError(f"{path} is damaged: orientation_reference is not a rotation matrix")
        out["orientation_reference"] = R
    out["thetas"] = {"shape": data["theta"], **{g: data[f"theta_{g}"] for g in ("tau", "y0") if f"theta_{g}" in data}}
    return out


def check_thetas(stored: dict, groups, prior, kernel: str, dim: int, path: Path) -> dict:
    """The hyperparameters of every regressed group, each of its kernel's length and within its bounds.

    Every group needs them (else loading would search for them, and predict differently from the saved
    model). ``prior``: the kernel the fit started from (its ``n_dims`` and log-space ``bounds``) on
    ``dim``-D queries.
    """
    thetas = {}
    for group in groups:
        key = "theta" if group == "shape" else f"theta_{group}"
        if group not in stored or stored[group].size == 0:
            raise LfdPsoError(f"{path} is damaged: missing {key}, the hyperparameters of the {group} GPR")
        theta = as_array(stored[group], f"{path.name}: {key}", (None,))
        if theta.shape != (prior.n_dims,):
            raise LfdPsoError(
                f"{path} is damaged: {key} has {theta.size} values; a {kernel!r} kernel on "
                f"{dim}-D queries has {prior.n_dims}"
            )
        bounds = prior.bounds  # log-space: where the fit's bounded search leaves theta
        out = (theta < bounds[:, 0] - 1e-9) | (theta > bounds[:, 1] + 1e-9)
        if np.any(out):
            i = int(np.flatnonzero(out)[0])
            raise LfdPsoError(
                f"{path} is damaged: {key}[{i}] = {theta[i]:g} is outside the kernel's bounds "
                f"[{bounds[i, 0]:g}, {bounds[i, 1]:g}] (log scale)"
            )
        thetas[group] = theta
    return thetas


# ---------------------------------------------------------------------- the model's robot, checked
def check_locked_record(mine: dict | None, locked_joints) -> None:
    """Refuse locked joints other than (or at other values than) those the model recorded (``mine``, its
    ``locked_joints_``); nothing is checked without a record. The check of :meth:`MPG.check_locked_joints`."""
    if mine is None or locked_joints is None:
        return
    theirs = {str(k): float(v) for k, v in dict(locked_joints).items()}
    for name in sorted(set(mine) | set(theirs)):
        a, b = mine.get(name), theirs.get(name)
        if a is None or b is None or abs(a - b) > 1e-12 * max(1.0, abs(a)):
            fmt = lambda v: "free" if v is None else f"locked at {v:g}"  # noqa: E731
            raise LfdPsoError(
                f"the model was fitted with joint {name!r} {fmt(a)}, the robot has it {fmt(b)}: "
                "fit it on demonstrations of this robot"
            )


def check_names_record(n_joints: int, recorded_names, recorded_ee_frame, names, ee_frame: str | None = None) -> None:
    """Refuse joint names (or an end-effector frame) other than those the model recorded; without recorded
    names only the joint count is checked. The check of :meth:`MPG.check_joint_names`."""
    names = tuple(str(n) for n in names)
    if len(names) != n_joints:
        raise LfdPsoError(f"the model has {n_joints} joints, the robot {len(names)}")
    mine = recorded_names
    if mine is not None and tuple(mine) != names:
        extra = [n for n in mine if n not in names]
        lacking = [n for n in names if n not in mine]
        if extra or lacking:
            what = (
                f"model joint {extra[0]!r} is not on the robot"
                if extra
                else f"robot joint {lacking[0]!r} is not in the model"
            )
        else:
            k = next(i for i, (a, b) in enumerate(zip(mine, names)) if a != b)
            what = f"joint {k} is {mine[k]!r} in the model but {names[k]!r} on the robot"
        raise LfdPsoError(f"the model was fitted on another robot: {what}")
    if ee_frame is not None and recorded_ee_frame is not None and ee_frame != recorded_ee_frame:
        raise LfdPsoError(
            f"the model's queries are positions of frame {recorded_ee_frame!r}, "
            f"the robot's end effector is {ee_frame!r}"
        )
