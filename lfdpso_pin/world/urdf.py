"""Pinocchio models from URDF files: example-robot-data's folder, parse errors, locked joints, convex hulls.

The model-building helpers of :class:`~lfdpso_pin.robot.Robot` (``Robot.from_urdf``) and of
:func:`~lfdpso_pin.robot.load_robot`: every step is Pinocchio's (``buildModelsFromUrdf``,
``buildReducedModel``) or Coal's (convex hulls); what is here checks the inputs and words the errors.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._base.io import native_stderr
from ..errors import RobotLoadError

__all__ = ["example_robot_data_dir", "read_urdf", "example_robot_data_models", "apply_srdf"]


def example_robot_data_dir() -> Path:
    """The ``share`` folder of example-robot-data >= 6 (data only, installed by cmeel).

    URDFs there refer to meshes as ``package://example-robot-data/...``, so this folder is the
    ``package_dirs`` entry Pinocchio needs.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise RobotLoadError("example-robot-data is not installed: pip install example-robot-data") from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotLoadError(f"example-robot-data has no robots folder under {share}")
    return share


def _urdfdom_errors(text: str) -> str:
    """urdfdom's ``Error: ...`` lines of captured stderr, without their source locations, on one line."""
    lines = [ln.strip() for ln in text.splitlines()]
    return "; ".join(" ".join(ln[len("Error:") :].split()) for ln in lines if ln.startswith("Error:"))


def apply_srdf(model: pin.Model, cmodel, srdf) -> str:
    """Every pair of ``cmodel`` minus the SRDF's disabled ones (Pinocchio reads the file); the SRDF's path."""
    path = Path(srdf)
    if not path.is_file():
        raise RobotLoadError(f"SRDF not found: {path}")
    if cmodel is not None:
        cmodel.removeAllCollisionPairs()
        cmodel.addAllCollisionPairs()
        try:
            pin.removeCollisionPairs(model, cmodel, str(path), False)
        except (RuntimeError, ValueError) as exc:
            raise RobotLoadError(f"cannot read SRDF {path}: {' '.join(str(exc).split())}") from None
    return str(path)


def _to_convex_hulls(cmodel: pin.GeometryModel) -> None:
    """Replace mesh collision shapes by their convex hulls, in place."""
    import coal

    for go in cmodel.geometryObjects:
        geom = go.geometry
        if isinstance(geom, coal.BVHModelBase):
            geom.buildConvexHull(True, "Qt")
            go.geometry = geom.convex


def _check_locks(model: pin.Model, locked_joints, robot: str) -> dict[str, float]:
    """``locked_joints`` checked against the full model: known 1-dof joints, finite values within the limits."""
    if locked_joints is None:
        return {}
    if not hasattr(locked_joints, "items"):
        raise RobotLoadError(f"locked_joints must map joint names to values, got {type(locked_joints).__name__}")
    out = {}
    for name, value in locked_joints.items():
        name = str(name)
        if not model.existJointName(name) or name == "universe":
            names = ", ".join(model.names[1:])
            raise RobotLoadError(f"locked joint {name!r} is not a joint of {robot}; its joints: {names}")
        j = model.getJointId(name)
        if model.nvs[j] != 1:
            raise RobotLoadError(f"locked joint {name!r} has {model.nvs[j]} degrees of freedom; lock 1-dof joints")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise RobotLoadError(f"locked joint {name!r}: value {value!r} is not a number") from None
        if isinstance(value, bool) or not np.isfinite(v):
            raise RobotLoadError(f"locked joint {name!r}: value {value!r} is not a finite number")
        if model.nqs[j] == 1:  # a continuous joint (cos, sin) has no limits
            lo, hi = model.lowerPositionLimit[model.idx_qs[j]], model.upperPositionLimit[model.idx_qs[j]]
            if not lo - 1e-9 <= v <= hi + 1e-9:
                raise RobotLoadError(f"locked joint {name!r} = {v:g} is outside its limits [{lo:g}, {hi:g}]")
        out[name] = v
    return out


def _reduce(model, cmodel, vmodel, locked: dict[str, float], q_full):
    """The models with the ``locked`` joints fixed at their values (the rest of ``q_full`` kept)."""
    q_full = np.array(q_full, dtype=float)
    ids = sorted(model.getJointId(n) for n in locked)
    for n, v in locked.items():
        j = model.getJointId(n)
        iq = model.idx_qs[j]
        if model.nqs[j] == 2:
            q_full[iq : iq + 2] = np.cos(v), np.sin(v)
        else:
            q_full[iq] = v
    dropped = {model.idx_qs[j] + k for j in ids for k in range(model.nqs[j])}
    keep = [i for i in range(model.nq) if i not in dropped]
    geoms = [g for g in (cmodel, vmodel) if g is not None]
    reduced, geoms = pin.buildReducedModel(model, geoms, ids, q_full)
    geoms = iter(geoms)
    cmodel = next(geoms) if cmodel is not None else None
    vmodel = next(geoms) if vmodel is not None else None
    return reduced, cmodel, vmodel, q_full[keep]


def read_urdf(path, *, package_dirs=None, q_ref=None, convex_hulls: bool = True, name=None, locked_joints=None):
    """The models of a URDF file for :meth:`Robot.from_urdf` (its parameters): ``(model, collision model,
    visual model, q_ref, locked joints)``, the locked joints fixed (and dropped from a full model's ``q_ref``)."""
    path = Path(path)
    if not path.is_file():
        raise RobotLoadError(f"URDF not found: {path}")
    dirs = [str(p) for p in (package_dirs or [])] or [str(path.parent)]
    with native_stderr() as native:  # urdfdom prints its parse errors on fd 2
        try:
            model, cmodel, vmodel = pin.buildModelsFromUrdf(str(path), package_dirs=dirs)
        except (RuntimeError, ValueError) as exc:
            detail = _urdfdom_errors(native.text())
            hint = ""
            if "package://" in str(exc):
                hint = (
                    "; pass the folder that holds the package as package_dirs=[...] (CLI: --package-dir DIR), "
                    "for example-robot-data lfdpso_pin.example_robot_data_dir()"
                )
            msg = " ".join(str(exc).split())
            raise RobotLoadError(
                f"cannot parse URDF {path}: {msg}{hint}" + (f" (urdfdom: {detail})" if detail else "")
            ) from None
    locked = _check_locks(model, locked_joints, name or path.stem)
    if locked:
        full_nv = model.nv
        reduced = _reduce(model, cmodel, vmodel, locked, pin.neutral(model))
        if q_ref is not None and np.size(q_ref) == full_nv != reduced[0].nv:
            # a home of the full model: the locked joints' entries go
            dropped = {model.idx_vs[model.getJointId(n)] for n in locked}
            q_ref = [v for i, v in enumerate(np.ravel(q_ref)) if i not in dropped]
        model, cmodel, vmodel, _ = reduced
    if convex_hulls:
        _to_convex_hulls(cmodel)
    return model, cmodel, vmodel, q_ref, locked


def example_robot_data_models(urdf, srdf, q_ref, preset_locks, locked_joints, convex_hulls: bool, name: str):
    """The models of an example-robot-data arm for :func:`load_robot`: ``(model, collision model, visual
    model, q_full, locked joints)``.

    ``urdf`` and ``srdf`` (or None) are relative to its ``robots`` folder; the home is ``q_ref`` (of the
    full model) or the SRDF's ``default`` state; the joints ``preset_locks`` are fixed there, and
    ``locked_joints`` (checked) as given; the SRDF's disabled self-collision pairs are removed.
    """
    share = example_robot_data_dir()
    robots = share / "example-robot-data" / "robots"
    urdf = robots / urdf
    if not urdf.is_file():
        raise RobotLoadError(f"{name}: URDF not found at {urdf}")
    model, cmodel, vmodel = pin.buildModelsFromUrdf(str(urdf), package_dirs=[str(share)])
    srdf = robots / srdf if srdf else None
    q_full = pin.neutral(model)
    if srdf is not None and srdf.is_file():
        pin.loadReferenceConfigurations(model, str(srdf), False)
        if "default" in model.referenceConfigurations:
            q_full = model.referenceConfigurations["default"].copy()
    if q_ref is not None:  # the preset's home, in the full model's joints
        q_full = np.array(q_ref, dtype=float)
    user = _check_locks(model, locked_joints, name)
    locked = {j: float(q_full[model.idx_qs[model.getJointId(j)]]) for j in preset_locks} | user
    if locked:
        model, cmodel, vmodel, q_full = _reduce(model, cmodel, vmodel, locked, q_full)
    if srdf is not None and srdf.is_file():
        # Self-collision pairs the SRDF disables are removed; obstacle pairs are added by the scene.
        cmodel.addAllCollisionPairs()
        pin.removeCollisionPairs(model, cmodel, str(srdf), False)
    if convex_hulls:
        _to_convex_hulls(cmodel)
    return model, cmodel, vmodel, q_full, locked
