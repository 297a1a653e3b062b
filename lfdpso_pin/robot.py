"""Robots: a thin wrapper around a Pinocchio model, its geometry and an end-effector frame.

The wrapper never hides Pinocchio: ``robot.model``, ``robot.data``, ``robot.collision_model`` and
``robot.visual_model`` are the user's own objects, and everything here is a few calls into them
(forward kinematics, frame Jacobians). Thread safety: the methods here never touch ``robot.data``;
every thread computes in its own ``pinocchio.Data`` (created on its first call), so one ``Robot``
may be used by many threads at once. Three arms are known by name:

``paper-arm``
    The paper's 3-joint arm (Fig. 2), ``urdf/paper_arm.urdf``.
``panda``
    Franka Panda from example-robot-data (``panda_collision.urdf``: primitive collision shapes),
    arm joints only: the two fingers are locked with :func:`pinocchio.buildReducedModel`.
``ur5``
    Universal Robots UR5 from example-robot-data; its mesh collision shapes are replaced by convex
    hulls, about 100x faster for Coal distances.
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import os
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ._validation import as_array
from .errors import RobotLoadError, UnreachableError

__all__ = ["Robot", "load_robot", "ROBOT_NAMES", "PAPER_ARM_URDF", "PAPER_HOME", "example_robot_data_dir"]

#: The paper arm's URDF. The file lives in the repository's top-level ``urdf/`` folder, which the
#: build maps into the package as ``lfdpso_pin.urdf`` (see ``pyproject.toml``), so that a wheel
#: carries it and ``importlib.resources`` finds it in any install, editable or not.
PAPER_ARM_URDF = Path(str(importlib.resources.files("lfdpso_pin.urdf") / "paper_arm.urdf"))

#: Home of the paper arm, (q1, q2, q3) in rad. The paper does not give it. Its end effector sits
#: behind and below the base, at (6.6, 0.9, -16.0) cm, on the far side of both obstacles of
#: section 3.1 (2.9 cm and more clear of them), so that the reaching motion to the query
#: (12, -4, 4) cm swings the yaw joint through the obstacle at (15, -1, -5) cm, r 4 cm, as in
#: Fig. 4 (9 waypoints inside it, up to 2.6 cm deep), and clips the one at (10, -2, -14) cm
#: (2 waypoints). The elbow is bent (0.75 rad) rather than near full extension: from a stretched
#: home, any outward detour of the end effector near the start is out of reach, and IK cannot
#: follow a Cartesian adaptation there.
PAPER_HOME = (2.75, -0.4, 0.75)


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


@dataclass(frozen=True)
class _Preset:
    urdf: str  # relative to example-robot-data/robots, or "paper" for the bundled URDF
    ee_frame: str
    srdf: str | None = None
    locked_joints: tuple[str, ...] = ()
    q_ref: tuple[float, ...] | None = None  # None: the SRDF's "default" state, else zeros
    convex_hulls: bool = False


_PRESETS = {
    "paper-arm": _Preset(
        urdf="paper",
        ee_frame="end_effector",
        q_ref=PAPER_HOME,
    ),
    "panda": _Preset(
        urdf="panda_description/urdf/panda_collision.urdf",
        ee_frame="panda_hand_tcp",
        srdf="panda_description/srdf/panda.srdf",
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur5": _Preset(
        urdf="ur_description/urdf/ur5_robot.urdf",
        ee_frame="tool0",
        srdf="ur_description/srdf/ur5.srdf",
        q_ref=(0.0, -1.7, 1.7, -1.57, -1.57, 0.0),
        convex_hulls=True,
    ),
}
ROBOT_NAMES = tuple(_PRESETS)


class Robot:
    """An arm: a Pinocchio model, its collision and visual geometry, and an end-effector frame.

    Parameters
    ----------
    model : pinocchio.Model
        The kinematic model, used as given. Every joint must have ``nq == nv`` (revolute or
        prismatic): trajectories, DMPs and modifications live in the joint vector itself.
    collision_model, visual_model : pinocchio.GeometryModel, optional
        Geometry of the links, used as given (collision checks need ``collision_model``).
    ee_frame : str
        Name of the frame whose position is the end effector (the paper's P).
    q_ref : array_like, optional
        Reference ("home") posture, the start of every demonstration; defaults to the model's
        neutral configuration clipped into the joint limits.
    name : str, optional
        A label for reports.

    Raises
    ------
    RobotLoadError
        If the frame does not exist or the model has joints with ``nq != nv``.
    """

    def __init__(self, model: pin.Model, collision_model: pin.GeometryModel | None = None,
                 visual_model: pin.GeometryModel | None = None, *, ee_frame: str,
                 q_ref=None, name: str | None = None):
        if not isinstance(model, pin.Model):
            raise RobotLoadError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        if model.nq != model.nv:
            raise RobotLoadError(
                f"model has nq={model.nq} but nv={model.nv}: continuous or spherical joints are not "
                "supported, since trajectories are interpolated in the joint vector")
        if model.nq == 0:
            raise RobotLoadError("model has no degrees of freedom")
        if not isinstance(ee_frame, str) or not ee_frame:
            raise RobotLoadError(f"ee_frame must be a frame name (a non-empty str), got {ee_frame!r}")
        if not model.existFrame(ee_frame):
            names = ", ".join(f.name for f in model.frames)
            raise RobotLoadError(f"end-effector frame {ee_frame!r} not found in the model; frames: {names}")
        self.model = model
        self.data = model.createData()  # the user's: our methods compute in _kin_data() instead
        self._local = threading.local()
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.ee_frame = ee_frame
        self.ee_frame_id = model.getFrameId(ee_frame)
        self.name = name or model.name
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        if q_ref is None:
            q_ref = np.clip(pin.neutral(model), self.lower, self.upper)
        self.q_ref = self.check_q(q_ref, "q_ref")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path, ee_frame: str, *, package_dirs=None, q_ref=None, convex_hulls: bool = True,
                  name: str | None = None) -> "Robot":
        """Load a URDF with Pinocchio.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        ee_frame : str
            The end-effector frame.
        package_dirs : list of str, optional
            Folders where ``package://`` mesh paths are resolved.
        q_ref : array_like, optional
            Reference posture (see :class:`Robot`).
        convex_hulls : bool, default True
            Replace mesh collision shapes by their convex hulls: Coal distances against raw
            meshes cost ~2 ms per configuration on a UR5, against hulls ~18 us.
        """
        path = Path(path)
        if not path.is_file():
            raise RobotLoadError(f"URDF not found: {path}")
        dirs = [str(p) for p in (package_dirs or [])] or [str(path.parent)]
        with _native_stderr() as native:
            try:
                model, cmodel, vmodel = pin.buildModelsFromUrdf(str(path), package_dirs=dirs)
            except (RuntimeError, ValueError) as exc:
                detail = native.errors()
                raise RobotLoadError(f"cannot parse URDF {path}: {exc}" + (f" (urdfdom: {detail})" if detail else "")) from None
        if convex_hulls:
            _to_convex_hulls(cmodel)
        return cls(model, cmodel, vmodel, ee_frame=ee_frame, q_ref=q_ref, name=name or path.stem)

    # ------------------------------------------------------------------ threads
    def _kin_data(self) -> pin.Data:
        """This thread's own ``pinocchio.Data`` of ``self.model``: threads never share one.

        Created on the thread's first call (~12 us, more than one FK) and kept; rebuilt if
        ``self.model`` was replaced.
        """
        local = self._local
        if getattr(local, "model", None) is not self.model:
            local.data, local.model = self.model.createData(), self.model
        return local.data

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_local", None)  # per-thread scratch, not picklable and not to be shared by copies
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._local = threading.local()

    # ------------------------------------------------------------------ checks
    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.model.nq

    def check_q(self, q, name: str = "q") -> np.ndarray:
        """Validate a configuration: shape (nq,), finite, within the joint limits (1e-9 slack)."""
        q = as_array(q, name, (self.nq,))
        bad = (q < self.lower - 1e-9) | (q > self.upper + 1e-9)
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise RobotLoadError(
                f"{name}[{j}] = {q[j]:.4g} is outside the joint limits "
                f"[{self.lower[j]:.4g}, {self.upper[j]:.4g}] of {self.model.names[j + 1]!r}")
        return q

    # ------------------------------------------------------------------ kinematics
    def fk(self, q) -> np.ndarray:
        """End-effector position (3,) for one configuration, by Pinocchio's forward kinematics."""
        q = as_array(q, "q", (self.nq,))
        data = self._kin_data()
        pin.forwardKinematics(self.model, data, q)
        return pin.updateFramePlacement(self.model, data, self.ee_frame_id).translation.copy()

    def fk_batch(self, Q) -> np.ndarray:
        """End-effector positions (B, 3) of a batch of configurations (B, nq)."""
        Q = as_array(Q, "Q", (None, self.nq))
        model, data, fid = self.model, self._kin_data(), self.ee_frame_id
        out = np.empty((Q.shape[0], 3))
        for k, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            out[k] = pin.updateFramePlacement(model, data, fid).translation
        return out

    def frame_positions(self, Q, frames=None) -> np.ndarray:
        """Positions of several frames, for one configuration (F, 3) or a batch (B, F, 3).

        Parameters
        ----------
        Q : array_like, (nq,) or (B, nq)
        frames : list of str, optional
            Frame names; by default every body (link) frame of the model.
        """
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q = as_array(Q[None] if single else Q, "Q", (None, self.nq))
        if frames is None:
            ids = [i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY]
        else:
            ids = []
            for f in frames:
                if not self.model.existFrame(f):
                    raise RobotLoadError(f"frame {f!r} not found in the model")
                ids.append(self.model.getFrameId(f))
        out = np.empty((Q.shape[0], len(ids), 3))
        data = self._kin_data()
        for k, q in enumerate(Q):
            pin.framesForwardKinematics(self.model, data, q)
            for j, fid in enumerate(ids):
                out[k, j] = data.oMf[fid].translation
        return out[0] if single else out

    def reach(self, n_samples: int = 4096, seed: int = 0) -> tuple[np.ndarray, float]:
        """A sphere ``(center, radius)`` holding every end-effector position within the joint limits.

        The centre is the first joint; the radius is the largest end-effector distance from it over
        the corners of the joint-limit box, ``q_ref`` and ``n_samples`` seeded uniform samples (the
        farthest point of an arm usually has joints at their limits or stretched). Cached.
        """
        key = (n_samples, seed)
        if getattr(self, "_reach_cache", (None,))[0] != key:
            data = self._kin_data()
            pin.forwardKinematics(self.model, data, self.q_ref)
            center = data.oMi[1].translation.copy()
            lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
            hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
            corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(self.nq, -1).T
            rng = np.random.default_rng(seed)
            Q = np.vstack([corners, self.q_ref, rng.uniform(lo, hi, (n_samples, self.nq))])
            radius = float(np.linalg.norm(self.fk_batch(Q) - center, axis=1).max())
            self._reach_cache = (key, (center, radius))
        center, radius = self._reach_cache[1]
        return center.copy(), radius

    def ik(self, target, q0=None, *, tol: float = 1e-6, max_iter: int = 200, damping: float = 1e-3,
           posture_gain: float = 0.0, restarts: int = 8, seed: int = 0) -> np.ndarray:
        """Position inverse kinematics by damped least squares on Pinocchio frame Jacobians.

        Each step solves ``dq = J^T (J J^T + lambda^2 I)^-1 e`` for the position error ``e`` and
        clips the result into the joint limits. Redundant arms may add a null-space pull towards
        ``q_ref`` (``posture_gain``) so the goal-to-configuration map is well defined and smooth.
        If the warm start fails, a few seeded random restarts are tried before giving up.

        Parameters
        ----------
        target : array_like, (3,)
            End-effector position, metres.
        q0 : array_like, (nq,), optional
            Warm start; ``q_ref`` by default.
        tol : float
            Position tolerance in metres.

        Raises
        ------
        UnreachableError
            If no attempt reaches the target within ``tol`` inside the joint limits.
        """
        target = as_array(target, "target", (3,))
        q0 = self.q_ref if q0 is None else as_array(q0, "q0", (self.nq,))
        best_q, best_err = self._ik_best(target, q0, tol, max_iter, damping, posture_gain, restarts, seed)
        if not best_err <= tol:  # NaN (a target so far that the step overflowed) is a failure too
            raise UnreachableError(
                f"target {np.array2string(target, precision=4)} m is unreachable for {self.name}: "
                f"closest end-effector position within the joint limits is {best_err * 1000:.3g} mm away")
        return best_q

    def _ik_best(self, target, q0, tol=1e-6, max_iter=200, damping=1e-3, posture_gain=0.0, restarts=8, seed=0):
        """The closest IK solution found and its position error, without raising."""
        q, err = self._dls(target, np.clip(q0, self.lower, self.upper), tol, max_iter, damping, posture_gain)
        best_q, best_err = q, err
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        for _ in range(restarts):
            if best_err <= tol:
                break
            q, err = self._dls(target, rng.uniform(lo, hi), tol, max_iter, damping, posture_gain)
            if err < best_err:
                best_q, best_err = q, err
        return best_q, best_err

    @np.errstate(over="ignore", invalid="ignore")  # an absurd target (1e305 m) ends as an error, silently
    def _dls(self, target, q, tol, max_iter, damping, posture_gain, max_step=0.2):
        model, data, fid = self.model, self._kin_data(), self.ee_frame_id
        lam2 = damping**2
        err = np.inf
        for _ in range(max_iter):
            pin.forwardKinematics(model, data, q)
            e = target - pin.updateFramePlacement(model, data, fid).translation
            err = float(np.linalg.norm(e))
            if err <= tol:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            JJt = J @ J.T
            dq = J.T @ np.linalg.solve(JJt + lam2 * np.eye(3), e)
            if posture_gain > 0.0:
                # Null-space projection keeps the posture pull from disturbing the position task.
                N = np.eye(self.nq) - J.T @ np.linalg.solve(JJt + lam2 * np.eye(3), J)
                dq += N @ (posture_gain * (self.q_ref - q))
            # A bounded step keeps far targets from flinging the arm onto another IK branch.
            step = np.abs(dq).max()
            if not np.isfinite(step):  # a target ~1e305 m away overflows the step: stop, report err
                break
            if step > max_step:
                dq *= max_step / step
            q = np.clip(q + dq, self.lower, self.upper)
        return q, err

    def ik_path(self, targets, q0=None, *, strict: bool = True, tol: float = 1e-6, **kwargs):
        """IK of a sequence of positions (N, 3) -> (N, nq), each warm-started from the previous one.

        Parameters
        ----------
        strict : bool, default True
            Raise for an unreachable waypoint. With ``False``, return ``(Q, errors)``: the closest
            configuration for every waypoint and its position error in metres.

        Raises
        ------
        UnreachableError
            With ``strict``, naming the first waypoint that cannot be reached.
        """
        targets = as_array(targets, "targets", (None, 3))
        q = self.q_ref if q0 is None else as_array(q0, "q0", (self.nq,))
        out = np.empty((len(targets), self.nq))
        errors = np.empty(len(targets))
        for n, p in enumerate(targets):
            q, errors[n] = self._ik_best(p, q, tol=tol, restarts=kwargs.pop("restarts", 8) if strict else 0,
                                         **kwargs)
            if strict and not errors[n] <= tol:
                raise UnreachableError(
                    f"waypoint {n}: target {np.array2string(p, precision=4)} m is unreachable for {self.name}: "
                    f"closest end-effector position is {errors[n] * 1000:.3g} mm away")
            out[n] = q
        return out if strict else (out, errors)

    def __repr__(self) -> str:
        geoms = len(self.collision_model.geometryObjects) if self.collision_model is not None else 0
        return f"Robot({self.name!r}, nq={self.nq}, ee_frame={self.ee_frame!r}, collision geometries={geoms})"


class _native_stderr:
    """Collect what C++ code (urdfdom's console bridge) writes to file descriptor 2.

    urdfdom prints its parse errors straight to the process's stderr, which breaks the CLI's
    promise of a one-line message; the text is captured so the error message can quote it. On
    success it is written back to stderr unchanged.
    """

    def __enter__(self):
        self._tmp = None
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
        except (OSError, ValueError, AttributeError):  # no usable fd 2 (embedded interpreters)
            self._saved = None
            return self
        self._tmp = tempfile.TemporaryFile()
        os.dup2(self._tmp.fileno(), 2)
        return self

    def text(self) -> str:
        """Everything captured so far."""
        if self._tmp is None:
            return ""
        self._tmp.seek(0)
        return self._tmp.read().decode("utf-8", "replace")

    def errors(self) -> str:
        """The captured ``Error: ...`` lines, without their source locations, on one line."""
        lines = [ln.strip() for ln in self.text().splitlines()]
        return "; ".join(" ".join(ln[len("Error:"):].split()) for ln in lines if ln.startswith("Error:"))

    def __exit__(self, exc_type, exc, tb):
        if self._saved is None:
            return False
        os.dup2(self._saved, 2)
        os.close(self._saved)
        text = self.text()
        self._tmp.close()
        self._tmp = None
        if exc_type is None and text:
            sys.stderr.write(text)
        return False


def _to_convex_hulls(cmodel: pin.GeometryModel) -> None:
    """Replace mesh collision shapes by their convex hulls, in place."""
    import coal

    for go in cmodel.geometryObjects:
        geom = go.geometry
        if isinstance(geom, coal.BVHModelBase):
            geom.buildConvexHull(True, "Qt")
            go.geometry = geom.convex


def load_robot(name: str, *, convex_hulls: bool = True) -> Robot:
    """Load one of the known arms by name: ``paper-arm``, ``panda`` or ``ur5``.

    Parameters
    ----------
    name : str
        Robot name (see :data:`ROBOT_NAMES`).
    convex_hulls : bool, default True
        Convert mesh collision shapes to convex hulls (UR5). ``False`` keeps the raw meshes.

    Raises
    ------
    RobotLoadError
        For an unknown name or a missing data file.
    """
    if not isinstance(name, str) or name not in _PRESETS:
        raise RobotLoadError(f"unknown robot {name!r}; known robots: {', '.join(ROBOT_NAMES)}, or give a URDF path")
    p = _PRESETS[name]
    if p.urdf == "paper":
        return Robot.from_urdf(PAPER_ARM_URDF, p.ee_frame, q_ref=p.q_ref, convex_hulls=False, name=name)
    share = example_robot_data_dir()
    robots = share / "example-robot-data" / "robots"
    urdf = robots / p.urdf
    if not urdf.is_file():
        raise RobotLoadError(f"{name}: URDF not found at {urdf}")
    model, cmodel, vmodel = pin.buildModelsFromUrdf(str(urdf), package_dirs=[str(share)])
    srdf = robots / p.srdf if p.srdf else None
    q_full = pin.neutral(model)
    if srdf is not None and srdf.is_file():
        pin.loadReferenceConfigurations(model, str(srdf), False)
        if "default" in model.referenceConfigurations:
            q_full = model.referenceConfigurations["default"].copy()
    if p.locked_joints:
        ids = [model.getJointId(j) for j in p.locked_joints]
        locked_q = {model.idx_qs[j] + k for j in ids for k in range(model.nqs[j])}
        keep = [i for i in range(model.nq) if i not in locked_q]
        model, (cmodel, vmodel) = pin.buildReducedModel(model, [cmodel, vmodel], ids, q_full)
        q_full = q_full[keep]
    if srdf is not None and srdf.is_file():
        # Self-collision pairs the SRDF disables are removed; obstacle pairs are added by the scene.
        cmodel.addAllCollisionPairs()
        pin.removeCollisionPairs(model, cmodel, str(srdf), False)
    if convex_hulls and p.convex_hulls:
        _to_convex_hulls(cmodel)
    q_ref = np.array(p.q_ref) if p.q_ref is not None else q_full
    return Robot(model, cmodel, vmodel, ee_frame=p.ee_frame, q_ref=q_ref, name=name)

