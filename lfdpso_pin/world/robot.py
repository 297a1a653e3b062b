"""Robots: a thin wrapper around a Pinocchio model, its geometry and an end-effector frame.

The wrapper never hides Pinocchio: ``robot.model``, ``robot.data``, ``robot.collision_model`` and
``robot.visual_model`` are the user's own objects, and everything here is a few calls into them
(forward kinematics, frame Jacobians). Inverse kinematics is the robot's solver's
(``robot.ik_solver``, :mod:`lfdpso_pin.world.ik`), which ``Robot.ik`` and its kin delegate to. Thread
safety: the methods here never touch ``robot.data``; every thread computes in its own
``pinocchio.Data`` (created on its first call), so one ``Robot`` may be used by many threads at once.
Three arms are known by name:

``paper-arm``
    The paper's 3-joint arm (Fig. 2), ``urdf/paper_arm.urdf``.
``panda``
    Franka Panda from example-robot-data, arm joints only: the two fingers are locked with
    :func:`pinocchio.buildReducedModel` (at the SRDF's default unless ``locked_joints`` says
    otherwise). ``collision="primitive"`` (default): ``panda_collision.urdf``'s capsules, cylinders
    and spheres; ``collision="mesh"``: ``panda.urdf``'s collision meshes as convex hulls.
``ur5``
    Universal Robots UR5 from example-robot-data; its mesh collision shapes are replaced by convex
    hulls, about 100x faster for Coal distances.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from .._base.thread_data import ThreadData
from .._base.validation import as_array
from ..errors import RobotLoadError
from . import attached
from .ik import DampedLeastSquaresIK, IKSolver, PoseTarget  # noqa: F401 (PoseTarget re-exported)
from .ik_analytic import analytic_solver
from .ik_numeric import LevenbergMarquardtIK
from .ik_solutions import IKSolutions
from .joints import JointMap
from .limits import KinematicLimits, preset_limits
from .presets import _PRESETS, COLLISION_MODELS, PAPER_ARM_URDF, PAPER_HOME, ROBOT_NAMES
from .urdf import apply_srdf, example_robot_data_dir, example_robot_data_models, read_urdf

__all__ = [
    "Robot",
    "load_robot",
    "ROBOT_NAMES",
    "COLLISION_MODELS",
    "PAPER_ARM_URDF",
    "PAPER_HOME",
    "example_robot_data_dir",
]


class Robot:
    """An arm: a Pinocchio model, its collision and visual geometry, and an end-effector frame.

    Joint **angles** and **configurations**: Pinocchio's configuration vector ``q`` (``nq``) holds
    a continuous (unbounded revolute) joint as a ``(cos, sin)`` pair, while its tangent vector has
    one entry per degree of freedom (``nv``). The method works on joint angles (``nv``): DMPs,
    modifications, joint-space fitness and collision inputs are angles, unwrapped for continuous
    joints. :meth:`configuration` and :meth:`angles` convert, and every kinematic method here
    accepts either shape (for revolute/prismatic arms ``nq == nv`` and both are the same vector).
    Saved arrays named ``q`` are configurations (``nq``).

    Parameters
    ----------
    model : pinocchio.Model or pinocchio.RobotWrapper
        The kinematic model, used as given. A ``RobotWrapper`` gives its ``model``,
        ``collision_model`` and ``visual_model`` (pass neither geometry model then). Joints must
        be 1-dof: revolute, prismatic, or continuous (``JointModelRUB*``); a fixed base.
    collision_model, visual_model : pinocchio.GeometryModel, optional
        Geometry of the links, used as given (collision checks need ``collision_model``).
    ee_frame : str
        Name of the frame whose position is the end effector (the paper's P).
    q_ref : array_like, optional
        Reference ("home") posture, the start of every demonstration, as angles (nv,) or a
        configuration (nq,); defaults to the model's neutral configuration clipped into the
        joint limits. Stored as angles.
    name : str, optional
        A label for reports.
    locked_joints : mapping of str to float, optional
        For a reduced model (:func:`pinocchio.buildReducedModel`): the joints of the full model
        that were fixed, and their values. Recorded, not applied (see :meth:`from_urdf`).
    ik_solver : callable, optional
        Builds the inverse kinematics: ``ik_solver(model, ee_frame_id, lower, upper, configuration=...,
        posture=q_ref, name=...)`` returns an :class:`~lfdpso_pin.world.ik.IKSolver`;
        :class:`~lfdpso_pin.world.ik.DampedLeastSquaresIK` by default.

    Attributes
    ----------
    lower, upper : ndarray, (nv,)
        Joint-angle limits; ``-inf``/``+inf`` for continuous joints.
    preset : str or None
        The :func:`load_robot` preset this robot was built from, ``None`` otherwise. Preset data
        (the demonstration goal grid) follows it, never the robot's name.
    locked_joints : dict of str to float
        Joints of the full model fixed in this one, and their values (rad or m): a copy, empty
        unless the robot was built with locked joints. Models fitted on this robot record them.
    collision : str or None
        The preset's collision model (``"primitive"`` or ``"mesh"``), ``None`` for other robots.
    ik_solver : IKSolver
        The inverse kinematics :meth:`ik`, :meth:`ik_path` and :meth:`ik_null_space` delegate to.

    The model, the frame, the limits, ``q_ref``, the name and the solver are read-only (the solver
    was built from them): a new ``Robot`` is the way to change one.

    Raises
    ------
    RobotLoadError
        If the frame does not exist or the model has a joint that is not 1-dof.
    """

    def __init__(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel | None = None,
        visual_model: pin.GeometryModel | None = None,
        *,
        ee_frame: str,
        q_ref=None,
        name: str | None = None,
        locked_joints=None,
        ik_solver=None,
    ):
        if isinstance(model, pin.RobotWrapper):
            if collision_model is not None or visual_model is not None:
                raise RobotLoadError(
                    "a RobotWrapper carries its own geometry models: pass "
                    "Robot(wrapper, ee_frame=...) without collision_model/visual_model"
                )
            model, collision_model, visual_model = model.model, model.collision_model, model.visual_model
        if not isinstance(model, pin.Model):
            raise RobotLoadError(f"model must be a pinocchio.Model or RobotWrapper, got {type(model).__name__}")
        if model.nq == 0:
            raise RobotLoadError("model has no degrees of freedom")
        self._joints = JointMap(model)  # raises for joints that are not 1-dof
        if not isinstance(ee_frame, str) or not ee_frame:
            raise RobotLoadError(f"ee_frame must be a frame name (a non-empty str), got {ee_frame!r}")
        if not model.existFrame(ee_frame):
            names = ", ".join(f.name for f in model.frames)
            raise RobotLoadError(f"end-effector frame {ee_frame!r} not found in the model; frames: {names}")
        self.model = model
        self.data = model.createData()  # the user's: our methods compute in _kin_data() instead
        self._threads = ThreadData(model)
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.ee_frame = ee_frame
        self.ee_frame_id = _frame_id(model, ee_frame)
        self.name = name or model.name
        self.preset: str | None = None
        self.collision: str | None = None
        self._srdf: str | None = None  # set by from_urdf(srdf=) and load_robot: the self-collision pairs' source
        # A tuple of pairs, copied out by the property: the record cannot go stale by mutation.
        self._locked = tuple(sorted((str(k), float(v)) for k, v in dict(locked_joints or {}).items()))
        self.lower, self.upper = self._joints.lower, self._joints.upper
        if q_ref is None:
            q_ref = np.clip(self.angles(pin.neutral(model)), self.lower, self.upper)
        self.q_ref = self.check_q(q_ref, "q_ref")
        self.ik_solver = (DampedLeastSquaresIK if ik_solver is None else ik_solver)(
            model, self.ee_frame_id, self.lower, self.upper, configuration=self._joints.configuration,
            posture=self.q_ref, name=self.name,
        )  # fmt: skip
        if not isinstance(self.ik_solver, IKSolver):
            raise RobotLoadError(f"ik_solver must build an IKSolver, got {type(self.ik_solver).__name__}")

    #: Set once: the IK solver was built from them, so a new value would leave it stale.
    _READ_ONLY = frozenset({"model", "ee_frame", "ee_frame_id", "lower", "upper", "q_ref", "name", "ik_solver"})

    def __setattr__(self, name, value) -> None:
        if name in self._READ_ONLY and name in self.__dict__:
            raise AttributeError(f"a Robot's {name} is read-only (its IK solver was built from it): build a new Robot")
        super().__setattr__(name, value)

    @property
    def srdf(self) -> str | None:
        """The SRDF whose disabled pairs the self-collision check removes (read-only), or None: then pairs in
        contact at ``q_ref`` are disabled (:mod:`lfdpso_pin.world.self_collision`)."""
        return self._srdf

    @property
    def attached(self) -> tuple:
        """The objects attached to links (:class:`~lfdpso_pin.world.attached.AttachedObject`, immutable), in order."""
        return getattr(self, "_attached", ())

    def attach(self, link: str, obstacle, *, touch_links=(), q=None) -> Robot:
        """A new robot with ``obstacle`` attached to ``link``, exempt against ``touch_links``; this one is
        unchanged (:func:`lfdpso_pin.world.attached.attach`: the object in the link's frame, or in the base
        frame at configuration ``q``)."""
        return attached.attach(self, link, obstacle, touch_links=touch_links, q=q)

    @property
    def locked_joints(self) -> dict[str, float]:
        """Joints of the full model fixed in this one, and their values (a copy)."""
        return dict(self._locked)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path,
        ee_frame: str,
        *,
        package_dirs=None,
        q_ref=None,
        convex_hulls: bool = True,
        name: str | None = None,
        locked_joints=None,
        joint_limits=None,
        srdf=None,
    ) -> Robot:
        """Load a URDF with Pinocchio.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        ee_frame : str
            The end-effector frame.
        package_dirs : list of str, optional
            Folders where ``package://`` mesh paths are resolved (the URDF's own folder when not
            given). For example-robot-data 6 (data only: ``import example_robot_data`` fails),
            pass ``[example_robot_data_dir()]``.
        q_ref : array_like, optional
            Reference posture (see :class:`Robot`), of the model after locking, or of the full
            model (angles, nv entries: the locked joints' are dropped).
        convex_hulls : bool, default True
            Replace mesh collision shapes by their convex hulls: Coal distances against raw
            meshes cost ~2 ms per configuration on a UR5, against hulls ~18 us.
        locked_joints : mapping of str to float, optional
            Joints to fix at the given values (rad or m, within their limits), e.g. a gripper's
            fingers open: they leave the model (:func:`pinocchio.buildReducedModel`, applied to
            the collision and visual models too), and :attr:`locked_joints` records them.
        joint_limits : str or Path, optional
            A MoveIt ``joint_limits.yaml``: its accelerations (and velocities, jerks) override the
            URDF's in :attr:`limits` (see :meth:`lfdpso_pin.KinematicLimits.with_yaml`).
        srdf : str or Path, optional
            The robot's SRDF (MoveIt's): its ``disable_collisions`` pairs are not checked for self-collision
            (``pin.removeCollisionPairs`` on the collision model). Without one, pairs in contact at ``q_ref``
            are not checked, and plan reports say so.

        Raises
        ------
        RobotLoadError
            An unreadable URDF or SRDF; an unknown locked joint, or a value outside its limits.
        LfdPsoError
            A bad ``joint_limits`` file (one line).
        """
        model, cmodel, vmodel, q_ref, locked = read_urdf(
            path,
            package_dirs=package_dirs,
            q_ref=q_ref,
            convex_hulls=convex_hulls,
            name=name,
            locked_joints=locked_joints,
        )
        srdf = None if srdf is None else apply_srdf(model, cmodel, srdf)
        robot = cls(
            model, cmodel, vmodel, ee_frame=ee_frame, q_ref=q_ref, name=name or Path(path).stem, locked_joints=locked
        )
        robot._srdf = srdf
        if joint_limits is not None:
            robot.limits = robot.limits.with_yaml(joint_limits)
        return robot

    # ------------------------------------------------------------------ threads
    def _kin_data(self) -> pin.Data:
        """This thread's own ``pinocchio.Data`` of ``self.model``: threads never share one (created on
        the thread's first call and kept; copies and pickles start without)."""
        return self._threads.get()

    # ------------------------------------------------------------------ angles and configurations
    @property
    def nq(self) -> int:
        """Size of Pinocchio's configuration vector (``model.nq``; 2 per continuous joint)."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of joint angles (degrees of freedom, ``model.nv``): the size of every joint trajectory."""
        return self.model.nv

    def configuration(self, angles) -> np.ndarray:
        """Joint angles (..., nv) -> Pinocchio configurations (..., nq).

        The same map as ``pin.integrate(model, pin.neutral(model), angles)`` (checked in the
        tests), vectorized over leading axes: a continuous joint's angle becomes ``(cos, sin)``,
        other joints are copied. Identity for arms without continuous joints.
        """
        return self._joints.configuration(angles)

    def angles(self, q) -> np.ndarray:
        """Pinocchio configurations (..., nq) -> joint angles (..., nv), ``pin.difference(neutral, q)``.

        A continuous joint's angle comes back in (-pi, pi]: unwrap a trajectory with
        ``numpy.unwrap(robot.angles(Q), axis=0)``. Identity for arms without continuous joints.
        """
        return self._joints.angles(q)

    def _config(self, x, name: str, batch: bool) -> np.ndarray:
        """Angles or configurations, one (n,) or a batch (B, n), -> configurations, after checks."""
        shape = (None, None) if batch else (None,)
        x = as_array(x, name, shape)
        n = x.shape[-1]
        if n == self.nq:
            return x
        if n == self.nv:
            return self.configuration(x)
        lead = "any, " if batch else ""
        alt = f" (joint angles) or ({lead}{self.nq}) (a configuration)" if self.nq != self.nv else ""
        raise RobotLoadError(f"{name} must have shape ({lead}{self.nv}){alt}, got {x.shape}")

    # ------------------------------------------------------------------ checks
    def check_q(self, q, name: str = "q") -> np.ndarray:
        """Validate a posture given as angles (nv,) or a configuration (nq,); return its angles (nv,).

        Finite and within the joint limits (1e-9 slack; continuous joints have none).
        """
        q = self.angles(self._config(q, name, batch=False))
        bad = (q < self.lower - 1e-9) | (q > self.upper + 1e-9)
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            joint = next(k for k in range(1, self.model.njoints) if self.model.idx_vs[k] == j)
            raise RobotLoadError(
                f"{name}[{j}] = {q[j]:.4g} is outside the joint limits "
                f"[{self.lower[j]:.4g}, {self.upper[j]:.4g}] of {self.model.names[joint]!r}"
            )
        return q

    # ------------------------------------------------------------------ kinematics
    def fk(self, q) -> np.ndarray:
        """End-effector position (3,) for one posture (angles (nv,) or configuration (nq,)), by Pinocchio's FK."""
        q = self._config(q, "q", batch=False)
        data = self._kin_data()
        pin.forwardKinematics(self.model, data, q)
        return pin.updateFramePlacement(self.model, data, self.ee_frame_id).translation.copy()

    def fk_pose(self, q) -> pin.SE3:
        """End-effector placement (``pinocchio.SE3``, world frame) for one posture, by Pinocchio's FK."""
        q = self._config(q, "q", batch=False)
        data = self._kin_data()
        pin.forwardKinematics(self.model, data, q)
        return pin.SE3(pin.updateFramePlacement(self.model, data, self.ee_frame_id))

    def fk_batch(self, Q) -> np.ndarray:
        """End-effector positions (B, 3) of a batch of postures (B, nv) angles or (B, nq) configurations."""
        Q = self._config(Q, "Q", batch=True)
        model, data, fid = self.model, self._kin_data(), self.ee_frame_id
        out = np.empty((Q.shape[0], 3))
        for k, q in enumerate(Q):
            pin.forwardKinematics(model, data, q)
            out[k] = pin.updateFramePlacement(model, data, fid).translation
        return out

    def frame_positions(self, Q, frames=None) -> np.ndarray:
        """Positions of several frames, for one posture (F, 3) or a batch (B, F, 3).

        Parameters
        ----------
        Q : array_like, (nv,) or (B, nv) angles, or (nq,) / (B, nq) configurations
        frames : list of str, optional
            Frame names; by default every body (link) frame of the model.
        """
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q = self._config(Q[None] if single else Q, "Q", batch=True)
        if frames is None:
            ids = [i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY]
        else:
            ids = []
            for f in frames:
                if not self.model.existFrame(f):
                    raise RobotLoadError(f"frame {f!r} not found in the model")
                ids.append(_frame_id(self.model, f))
        out = np.empty((Q.shape[0], len(ids), 3))
        data = self._kin_data()
        for k, q in enumerate(Q):
            pin.framesForwardKinematics(self.model, data, q)
            for j, fid in enumerate(ids):
                out[k, j] = data.oMf[fid].translation
        return out[0] if single else out

    # ------------------------------------------------------------------ inverse kinematics (the solver's)
    def ik(self, target, q0=None, **options) -> np.ndarray:
        """Inverse kinematics of a position or a pose, by :attr:`ik_solver` (damped least squares by default).

        Parameters
        ----------
        target : array_like (3,), or pinocchio.SE3
            End-effector position (metres), or placement of the end-effector frame in the world.
        q0 : array_like, (nv,) angles or (nq,) configuration, optional
            Warm start; ``q_ref`` by default.
        **options
            The solver's (:class:`~lfdpso_pin.world.ik.DampedLeastSquaresIK`: ``tol`` (m, on the position
            error, or on the weighted 6-D error of a pose), ``max_iter``, ``damping``, ``posture_gain``,
            ``restarts``, ``seed``, ``orientation_weight`` (m/rad, pose targets)).

        Returns
        -------
        ndarray, (nv,)
            Joint angles.

        Raises
        ------
        UnreachableError
            If the closest end-effector position within the joint limits is a real distance away:
            every attempt ended where no allowed joint motion reduces the error (the message gives
            the distance in mm).
        IKNotConvergedError
            (a subclass of ``UnreachableError``) if the best attempt was still converging when it
            stopped: the target looks reachable, but it was not reached within ``tol`` in
            ``max_iter`` iterations; raise ``max_iter`` or ``tol``.
        """
        q0 = self.q_ref if q0 is None else self.angles(self._config(q0, "q0", batch=False))
        return self.ik_solver.solve(target, q0, **options)

    def ik_path(self, targets, q0=None, *, strict: bool = True, tol: float = 1e-6, guesses=None, **kwargs):
        """IK of a sequence of positions (N, 3) -> joint angles (N, nv), each warm-started from the previous one.

        Parameters
        ----------
        strict : bool, default True
            Raise for an unreachable waypoint. With ``False``, return ``(Q, errors)``: the closest
            angles for every waypoint and its position error in metres.
        guesses : array_like, (N, nq), optional
            A configuration per waypoint to start its IK from instead of the previous waypoint's
            solution (e.g. the LfD's configurations, when the targets are a small modification of
            its end-effector path: most waypoints then converge in a step or none). A waypoint
            whose guess misses the tolerance is solved again from the previous solution, and the
            closer of the two is kept.

        Raises
        ------
        UnreachableError
            With ``strict``, naming the first waypoint that cannot be reached
            (:class:`IKNotConvergedError` if it was still converging).
        """
        targets = as_array(targets, "targets", (None, 3))
        q = self.q_ref if q0 is None else self.angles(self._config(q0, "q0", batch=False))
        if guesses is not None:
            guesses = self.angles(self._config(guesses, "guesses", batch=True))
        return self.ik_solver.solve_path(targets, q, strict=strict, tol=tol, guesses=guesses, **kwargs)

    def ik_attempt(self, target, q0, *, tol: float = 1e-6, **options):
        """One attempt of :meth:`ik` from ``q0`` (angles or configuration), without restarts and without
        raising: ``(angles (nv,), error, stationary)`` (:meth:`IKSolver.attempt`)."""
        return self.ik_solver.attempt(target, self.angles(self._config(q0, "q0", batch=False)), tol=tol, **options)

    def ik_target(self, target, orientation_weight: float = 0.1):
        """A checked IK target: a position (3,) array, or a :class:`PoseTarget` of a ``pinocchio.SE3``."""
        return self.ik_solver.target(target, orientation_weight)

    def ik_null_space(self, target, a) -> np.ndarray:
        """Orthonormal basis (k, nv) of the joint motions that leave the IK task unchanged to first order at
        ``a`` (angles or configuration): :meth:`IKSolver.null_space`."""
        return self.ik_solver.null_space(target, self._config(a, "a", batch=False))

    def ik_errors(self, target, a) -> tuple[float, float | None]:
        """Position error (m) and, for a pose target, orientation error (rad) of angles ``a``."""
        return self.ik_solver.errors(target, a)

    def ik_solvers(self) -> tuple[IKSolver | None, IKSolver]:
        """:meth:`ik_solutions`' solvers, made on first use: the closed form of the arm's family (``None`` if
        none fits; :func:`~lfdpso_pin.world.ik_analytic.analytic_solver`) and bounded Levenberg–Marquardt."""
        solvers = self.__dict__.get("_solution_solvers")
        if solvers is None:
            solvers = self._solution_solvers = (analytic_solver(self), LevenbergMarquardtIK.for_robot(self))
        return solvers

    def ik_solutions(
        self,
        target,
        start=None,
        *,
        tol: float = 1e-6,
        orientation_weight: float = 0.1,
        seeds=None,
        solver=None,
        **search,
    ) -> IKSolutions:
        """Every IK solution found for ``target`` (array (3,) or ``pinocchio.SE3``), within the limits, checked by FK.

        By the closed form of the arm's family for the target's kind (the UR and Panda families on poses,
        3-joint arms on positions: every branch), else bounded Levenberg–Marquardt from spread restarts,
        or by ``solver`` (any :class:`IKSolver`). ``start`` (angles or configuration; ``q_ref`` by
        default): the 2π rule keeps the turns nearest it. ``tol`` (m) and ``orientation_weight`` (m/rad)
        as in :meth:`ik`; ``seeds`` (m, nv): where solutions are wanted; ``search``: the options of
        :meth:`IKSolver.solutions` (``restarts``, ``max_solutions``, ``time_budget``, ``seed``), which a
        closed form ignores. An empty result's ``raise_if_empty(robot.name)`` raises the refusal: exact
        (:class:`~lfdpso_pin.errors.UnreachableError`) from a closed form, about the search
        (:class:`~lfdpso_pin.errors.IKNotFoundError`) otherwise. See :mod:`lfdpso_pin.world.ik_solutions`.
        """
        target = self.ik_target(target, orientation_weight)
        if start is None:
            start = self.q_ref.copy()
        else:  # angles are kept as given (a continuous joint's turn), a configuration gives its angles
            checked = self.check_q(start, "start")
            start = np.asarray(start, dtype=float) if np.size(start) == self.nv else checked
        if seeds is not None:
            seeds = self.angles(self._config(seeds, "seeds", batch=True))
        if solver is None:
            closed, numeric = self.ik_solvers()
            kind = "pose" if isinstance(target, PoseTarget) else "position"
            solver = closed if closed is not None and kind in closed.kinds else numeric
        return solver.solutions(target, start, tol=tol, seeds=seeds, **search)

    def reach(self, n_samples: int = 4096, seed: int = 0) -> tuple[np.ndarray, float]:
        """A sphere ``(center, radius)`` holding every end-effector position within the joint limits.

        The centre is the first joint; the radius is the largest end-effector distance from it over
        the corners of the joint-limit box, ``q_ref`` and ``n_samples`` seeded uniform samples (the
        farthest point of an arm usually has joints at their limits or stretched). Cached.
        """
        key = (n_samples, seed)
        if getattr(self, "_reach_cache", (None,))[0] != key:
            data = self._kin_data()
            pin.forwardKinematics(self.model, data, self.configuration(self.q_ref))
            center = data.oMi[1].translation.copy()
            lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
            hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
            corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(self.nv, -1).T
            rng = np.random.default_rng(seed)
            Q = np.vstack([corners, self.q_ref, rng.uniform(lo, hi, (n_samples, self.nv))])
            radius = float(np.linalg.norm(self.fk_batch(Q) - center, axis=1).max())
            self._reach_cache = (key, (center, radius))
        center, radius = self._reach_cache[1]
        return center.copy(), radius

    @property
    def limits(self) -> KinematicLimits:
        """The joints' velocity, acceleration and jerk limits (immutable; see :mod:`lfdpso_pin.world.limits`).

        By default the URDF's velocities (``model.velocityLimit``) and MoveIt's default acceleration; the
        presets carry their MoveIt configurations' accelerations; :meth:`from_urdf`'s ``joint_limits``
        reads a MoveIt ``joint_limits.yaml``. Assign a :class:`KinematicLimits` of the same joints to change them.
        """
        if getattr(self, "_limits", None) is None:
            self._limits = KinematicLimits.from_model(self.model)
        return self._limits

    @limits.setter
    def limits(self, value) -> None:
        if not isinstance(value, KinematicLimits):
            raise RobotLoadError(f"limits must be a KinematicLimits, got {type(value).__name__}")
        names = KinematicLimits.from_model(self.model).names
        if value.names != names:
            raise RobotLoadError(f"limits are for joints {list(value.names)}, the robot's are {list(names)}")
        self._limits = value

    def __repr__(self) -> str:
        geoms = len(self.collision_model.geometryObjects) if self.collision_model is not None else 0
        return (
            f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, ee_frame={self.ee_frame!r}, "
            f"collision geometries={geoms})"
        )


def _frame_id(model: pin.Model, name: str) -> int:
    """The id of frame ``name``; when several frames share it (a URDF joint and its child link often
    do), the body frame, then an operational frame, then a joint frame."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if len(ids) == 1:
        return ids[0]
    order = (pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)
    return min(ids, key=lambda i: order.index(model.frames[i].type) if model.frames[i].type in order else len(order))


def load_robot(name: str, *, convex_hulls: bool = True, collision: str | None = None, locked_joints=None) -> Robot:
    """Load one of the known arms by name: ``paper-arm``, ``panda`` or ``ur5``.

    Parameters
    ----------
    name : str
        Robot name (see :data:`ROBOT_NAMES`).
    convex_hulls : bool, default True
        Convert mesh collision shapes to convex hulls (UR5, the Panda's meshes). ``False`` keeps
        the raw meshes.
    collision : {"primitive", "mesh"}, optional
        The collision model (see :data:`COLLISION_MODELS`); the preset's first by default. For the
        Panda, ``"primitive"`` is ``panda_collision.urdf`` (39 capsules, cylinders and spheres:
        fatter than the arm, cheaper) and ``"mesh"`` is ``panda.urdf``'s collision meshes as
        convex hulls (closer to the arm, as MoveIt and MotionBenchMaker check it), with the same
        SRDF pairs and default state.
    locked_joints : mapping of str to float, optional
        Joints to fix at the given values, within their limits (rad or m), in addition to the
        preset's own (the Panda's fingers, at the SRDF's default unless given here): e.g.
        ``{"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}`` opens the Panda's hand.

    Raises
    ------
    RobotLoadError
        For an unknown name or collision model, a missing data file, an unknown locked joint or
        a value outside its limits.
    """
    if not isinstance(name, str) or name not in _PRESETS:
        raise RobotLoadError(f"unknown robot {name!r}; known robots: {', '.join(ROBOT_NAMES)}, or give a URDF path")
    p = _PRESETS[name]
    choices = COLLISION_MODELS[name]
    collision = choices[0] if collision is None else collision
    if collision not in choices:
        raise RobotLoadError(f"{name} has no {collision!r} collision model; its collision models: {', '.join(choices)}")
    if p.urdf == "paper":
        robot = Robot.from_urdf(
            PAPER_ARM_URDF, p.ee_frame, q_ref=p.q_ref, convex_hulls=False, name=name, locked_joints=locked_joints
        )
        robot.preset, robot.collision = name, collision
        robot.limits = preset_limits(name, robot.limits)
        return robot
    model, cmodel, vmodel, q_full, locked = example_robot_data_models(
        p.mesh_urdf if collision == "mesh" and p.mesh_urdf else p.urdf,
        p.srdf,
        p.q_ref,
        p.locked_joints,
        locked_joints,
        convex_hulls and (p.convex_hulls or collision == "mesh"),
        name,
    )
    robot = Robot(model, cmodel, vmodel, ee_frame=p.ee_frame, q_ref=q_full, name=name, locked_joints=locked)
    robot.preset = name  # preset data (the goal grid) follows this, never robot.name
    robot.collision = collision
    robot.limits = preset_limits(name, robot.limits)  # the MoveIt configuration's accelerations
    srdf = example_robot_data_dir() / "example-robot-data" / "robots" / p.srdf if p.srdf else None
    robot._srdf = str(srdf) if srdf is not None and srdf.is_file() else None  # what example_robot_data_models read
    return robot
