"""A robot's collision primitives and the obstacles around it, with compiled distances and gradients.

:class:`CompiledGeometry` holds the tables of :mod:`lfdpso_pin.kernels.kinematics` and
:mod:`lfdpso_pin.kernels.shapes` and calls :mod:`lfdpso_pin.kernels.compiled` on a whole batch of
configurations at once (a swarm's particles x waypoints x sub-steps): forward kinematics of the
primitives, every (primitive, obstacle) signed distance below a cap, and the gradient of the
penetration through the joint Jacobian, in one compiled call. numba is imported on the first
evaluation, never at ``import lfdpso_pin``; :func:`warm_up` compiles (or loads from numba's disk cache)
ahead of time and says how long it took.

:meth:`CompiledGeometry.build` returns None for anything without a kernel (a mesh, a hull, an octree, a
joint that is not 1-dof revolute or prismatic, a cylinder against a box): the caller keeps Coal then.
Coal stays the reference everywhere: the tests compare every kernel with Coal's distances on the same
shapes, the FK and the Jacobians with Pinocchio's.
"""

from __future__ import annotations

import hashlib
import os
import threading
import time
from pathlib import Path

import numpy as np

from .kinematics import JointTable, joint_table
from .shapes import KIND_NAMES, Shape, pair_supported, robot_shapes, world_shape

__all__ = ["CompiledGeometry", "warm_up"]

_LOCK = threading.Lock()
_MODULE = None
#: Seconds the first use took to compile or load the kernels (None before it), CPU time.
compile_seconds: float | None = None


#: The modules of compiled code (and the constants they read), in the cache key.
_JIT_SOURCES = ("shapes.py", "point.py", "gjk.py", "pairs.py", "compiled.py", "terms.py", "spheres.py")


def _cache_dir() -> str:
    """Where numba caches the kernels: a folder named by a hash of their sources.

    numba keys a function's cache on its own file's time stamp only, so an entry point compiled with an
    older version of a helper in another file would be loaded stale; one folder per version of all the
    sources rules that out. Inside ``NUMBA_CACHE_DIR`` when it is set, else next to the sources (numba's
    own default) when that is writable, else in numba's per-user cache folder.
    """
    import numba
    from numba.misc.appdirs import AppDirs

    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in _JIT_SOURCES:
        digest.update((here / name).read_bytes())
    tag = f"lfdpso_pin-kernels-{digest.hexdigest()[:16]}"
    if numba.config.CACHE_DIR:
        return os.path.join(numba.config.CACHE_DIR, tag)
    tree = here / "__pycache__" / tag
    try:
        tree.mkdir(parents=True, exist_ok=True)
        if os.access(tree, os.W_OK):
            return str(tree)
    except OSError:
        pass
    return os.path.join(AppDirs(appname="numba", appauthor=False).user_cache_dir, tag)


def _compiled():
    """The compiled module, imported (and its kernels compiled or loaded from the disk cache) on first use."""
    global _MODULE, compile_seconds
    if _MODULE is None:
        with _LOCK:
            if _MODULE is None:
                t0 = time.process_time()
                compiled = _import_jit("compiled")
                _compile_all(compiled)
                compile_seconds = time.process_time() - t0
                _MODULE = compiled
    return _MODULE


def _import_jit(name: str):
    """Import the compiled module ``name`` of this package with numba's cache in :func:`_cache_dir`."""
    import importlib

    import numba

    # numba reads its cache folder when a function is decorated (at import): set ours for the kernels'
    # import only, and give other numba users theirs back.
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = _cache_dir()
    try:
        return importlib.import_module(f"{__package__}.{name}")
    finally:
        numba.config.CACHE_DIR = saved


_TERMS = None


def compiled_terms():
    """The compiled smooth terms of the fitness (:mod:`lfdpso_pin.kernels.terms`), imported and compiled (or
    loaded from the disk cache) on first use."""
    global _TERMS
    if _TERMS is None:
        with _LOCK:
            if _TERMS is None:
                terms = _import_jit("terms")
                z, e = np.zeros((3, 1)), np.zeros(0)
                terms.smooth_model(
                    z,
                    z,
                    1.0,
                    1.0,
                    1.0,
                    1.0,
                    1.0,
                    e,
                    e,
                    0.1,
                    True,
                    z.copy(),
                    np.zeros((3, 1, 1)),
                    np.zeros((2, 1, 1)),
                    np.zeros((1, 1)),
                )
                _TERMS = terms
    return _TERMS


_SPHERES = None


def compiled_spheres():
    """The compiled point terms of the Cartesian fitness (:mod:`lfdpso_pin.kernels.spheres`), imported and
    compiled (or loaded from the disk cache) on first use."""
    global _SPHERES
    if _SPHERES is None:
        with _LOCK:
            if _SPHERES is None:
                _SPHERES = _import_jit("spheres")
    return _SPHERES


def bound_need(A, A0, D0, fixed, reach, thr: float) -> np.ndarray:
    """Flat indices ``b G + g`` of the (configuration, group) entries whose distance bound from ``(A0, D0)`` (and
    from ``fixed = (A1, D1)`` when given: either clears) is below ``thr``: ``D0 - |A - A0| @ reach.T < thr``, in
    one compiled pass (``SelfCollision.penetration_gradient``'s filter, without numpy's temporaries)."""
    A1, D1 = (A0, D0) if fixed is None else fixed
    c = np.ascontiguousarray
    return _compiled().bound_need(c(A), c(A0), c(D0), c(A1), c(D1), c(reach), float(thr), fixed is not None)


def _compile_all(compiled) -> None:
    """Run the planner's entry point once on a one-joint, two-shape problem, so that the first real call
    is not the one that compiles (the signature is the real one: int64 and float64 C arrays, read-only
    tables). ``placements`` and ``pair_batch`` (tests, viewers) compile on their first call."""
    g = _tiny()
    g._run(compiled, np.zeros((1, 1)), g._obstacle_pairs, 1.0, 1.0, True)
    z = np.zeros((1, 1))
    compiled.bound_need(z, z, z, z, z, z, 1.0, True)


def warm_up() -> float:
    """Compile the kernels now (or load them from numba's disk cache); returns the CPU seconds that took
    in this process (0 after the first time)."""
    before = _MODULE is not None
    _compiled()
    return 0.0 if before else float(compile_seconds)


def _readonly(a) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


class _Pairs:
    """Pairs of shape indices grouped for a minimum (an obstacle's group: every link against it)."""

    def __init__(self, groups: list[list[tuple[int, int]]], constant=None):
        flat = [p for g in groups for p in g]
        self.pa = _readonly(np.array([a for a, _ in flat], dtype=np.int64).reshape(-1))
        self.pb = _readonly(np.array([b for _, b in flat], dtype=np.int64).reshape(-1))
        self.gstart = _readonly(np.cumsum([0] + [len(g) for g in groups], dtype=np.int64))
        c = np.full(len(groups), np.inf) if constant is None else np.asarray(constant, dtype=float)
        self.gconst = _readonly(c)
        self.n_groups = len(groups)


class CompiledGeometry:
    """Compiled signed distances between a robot's primitives and fixed obstacles, and their gradients.

    Build it with :meth:`build`. Inputs are Pinocchio configurations ``Q`` (B, nq); gradients are in the
    tangent space (nv), as Pinocchio's Jacobians. One object may be used from several threads (every call
    works in arrays of its own).

    Attributes
    ----------
    shapes : tuple of Shape
        The robot's shapes (fused capsules included), then one per obstacle.
    n_robot : int
        How many of ``shapes`` are the robot's.
    n_obstacles : int
    """

    def __init__(self, joints: JointTable, robot: list[Shape], obstacles: list[Shape]):
        self._joints = joints
        self.shapes = tuple(robot) + tuple(obstacles)
        self.n_robot = len(robot)
        self.n_obstacles = len(obstacles)
        self.nq, self.nv = joints.nq, joints.nv
        shapes = self.shapes
        self._kind = _readonly(np.array([s.kind for s in shapes], dtype=np.int64).reshape(-1))
        self._prm = _readonly(np.array([s.prm for s in shapes], dtype=float).reshape(-1, 3))
        self._sjoint = _readonly(np.array([s.joint for s in shapes], dtype=np.int64).reshape(-1))
        self._slocal = _readonly(np.array([s.placement for s in shapes], dtype=float).reshape(-1, 12))
        self._sbound = _readonly(np.array([s.bound for s in shapes], dtype=float).reshape(-1))
        # Shapes fixed in the world are placed once: their local placement is their world placement.
        self._pose_fixed = _readonly(self._slocal.copy())
        self._moving = [i for i in range(self.n_robot) if robot[i].joint != 0]
        self._fixed = [i for i in range(self.n_robot) if robot[i].joint == 0]
        self._pairs_lock = threading.Lock()
        self._obstacle_pairs_: _Pairs | None = None  # built on first use (it needs the kernels)

    @property
    def static_distance(self) -> np.ndarray:
        """Each obstacle's distance to the robot's shapes fixed in the world (a base link), +inf if none:
        constant, computed once (O,)."""
        return self._obstacle_pairs.gconst

    @property
    def _obstacle_pairs(self) -> _Pairs:
        """Every moving shape against every obstacle, one group per obstacle, with the fixed shapes'
        distances as the groups' constants."""
        if self._obstacle_pairs_ is None:
            with self._pairs_lock:
                if self._obstacle_pairs_ is None:
                    obs = range(self.n_robot, len(self.shapes))
                    static = np.full(self.n_obstacles, np.inf)
                    if self._fixed and self.n_obstacles:
                        fixed = _Pairs([[(i, o) for i in self._fixed] for o in obs])
                        # Any configuration: these shapes do not move.
                        static = self._evaluate(np.zeros((1, self.nq)), fixed, np.inf, 0.0, False)[0][0]
                    self._obstacle_pairs_ = _Pairs([[(i, o) for i in self._moving] for o in obs], static)
        return self._obstacle_pairs_

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, model, geom_model, robot_ids, obstacle_ids, *, fuse: bool = True) -> CompiledGeometry | None:
        """The compiled geometry of a scene, or None when some part of it has no kernel.

        Parameters
        ----------
        model : pinocchio.Model
        geom_model : pinocchio.GeometryModel
            Holds the robot's collision objects ``robot_ids`` (on their joints) and the obstacles
            ``obstacle_ids`` (fixed in the world: their placement is their world placement).
        robot_ids, obstacle_ids : sequence of int
        fuse : bool, default True
            A cylinder with a sphere of its radius on each cap becomes one capsule (see
            :mod:`lfdpso_pin.kernels.shapes`).

        Returns
        -------
        CompiledGeometry or None
            None if a joint is not 1-dof revolute or prismatic, a geometry is not a sphere, capsule,
            cylinder, box or cone, an obstacle is not fixed in the world, or a (link, obstacle) pair of
            kinds has no kernel (:data:`lfdpso_pin.kernels.shapes.PAIRS`).
        """
        joints = joint_table(model)
        if joints is None:
            return None
        robot = robot_shapes(geom_model, robot_ids, fuse)
        if robot is None:
            return None
        obstacles = []
        for oid in obstacle_ids:
            go = geom_model.geometryObjects[oid]
            if go.parentJoint != 0:
                return None
            sh = world_shape(go.geometry, go.placement, oid)
            if sh is None:
                return None
            obstacles.append(sh)
        if any(not pair_supported(r.kind, o.kind) for r in robot for o in obstacles):
            return None
        return cls(joints, robot, obstacles)

    def describe(self) -> str:
        """One line: the robot's shapes and the obstacles, by kind."""

        def count(shapes):
            kinds = [KIND_NAMES[s.kind] for s in shapes]
            return ", ".join(f"{kinds.count(k)} {k}" for k in KIND_NAMES if k in kinds) or "none"

        return f"robot: {count(self.shapes[: self.n_robot])}; obstacles: {count(self.shapes[self.n_robot :])}"

    # ------------------------------------------------------------------ evaluation
    def _batch(self, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise ValueError(f"Q must have shape (B, {self.nq}) (configurations), got {Q.shape}")
        return Q

    def _run(self, compiled, Q, pairs: _Pairs, cap, margin, want_grad):
        B = Q.shape[0]
        out_d = np.empty((B, pairs.n_groups))
        out_g = np.zeros((B, pairs.n_groups, self.nv) if want_grad else (1, 1, self.nv))
        compiled.evaluate(
            Q,
            *self._joints.arrays(),
            self._kind,
            self._prm,
            self._sjoint,
            self._slocal,
            self._sbound,
            self._pose_fixed,
            pairs.pa,
            pairs.pb,
            pairs.gstart,
            pairs.gconst,
            float(cap),
            float(margin),
            bool(want_grad),
            out_d,
            out_g,
        )
        return out_d, (out_g if want_grad else None)

    def _evaluate(self, Q, pairs, cap, margin, want_grad):
        return self._run(_compiled(), self._batch(Q), pairs, cap, margin, want_grad)

    def distances(self, Q, cap: float = np.inf) -> np.ndarray:
        """Signed distance of every obstacle to the robot (minimum over its shapes), (B, O).

        Exact below ``cap`` (to the kernels' tolerance), ``cap`` where every shape is at least that far.
        """
        return self._evaluate(Q, self._obstacle_pairs, cap, 0.0, False)[0]

    def penetration(self, Q, margin: float) -> np.ndarray:
        """``max(0, margin - d)`` per configuration and obstacle, (B, O)."""
        d = self.distances(Q, margin)
        return np.maximum(margin - d, 0.0, out=d)

    def penetration_gradient(self, Q, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """``max(0, margin - d)`` (B, O) and its gradient in the tangent space (B, O, nv).

        The gradient is ``-dd/dq`` of the closest (shape, obstacle) pair: ``n^T J(p)`` with ``n`` the unit
        normal from the link to the obstacle and ``J(p)`` the link's world Jacobian at its witness point
        (zero where the penetration is zero, or where the closest shape is fixed in the world).
        """
        d, g = self._evaluate(Q, self._obstacle_pairs, margin, margin, True)
        return np.maximum(margin - d, 0.0, out=d), g

    def pair_distances(self, Q, pairs, *, gradient: bool = False, margin: float = np.inf, cap: float = np.inf):
        """Signed distances of pairs of the robot's own shapes (self-collision), (B, K), and optionally the
        gradient of ``max(0, margin - d)`` (B, K, nv): ``n^T (J_a(p_a) - J_b(p_b))``.

        Parameters
        ----------
        Q : (B, nq)
        pairs : sequence of (int, int)
            Indices into :attr:`shapes` (robot shapes, or obstacles); each pair's kinds must have a kernel.
        gradient : bool
        margin : float
            Where ``d < margin`` the gradient row is filled (zero elsewhere).
        cap : float
            Distances at least ``cap`` are reported as ``cap``.
        """
        prepared = self.pair_groups([[p] for p in pairs])  # checks the range
        for a, b in zip(prepared.pa.tolist(), prepared.pb.tolist()):
            if not pair_supported(self.shapes[a].kind, self.shapes[b].kind):
                ka, kb = KIND_NAMES[self.shapes[a].kind], KIND_NAMES[self.shapes[b].kind]
                raise ValueError(f"pair ({a}, {b}): {ka} against {kb} has no kernel")
        d, g = self._evaluate(Q, prepared, cap, margin, gradient)
        return (d, g) if gradient else d

    def pair_groups(self, groups) -> _Pairs:
        """Groups of pairs of :attr:`shapes` (lists of ``(a, b)``), prepared for :meth:`group_penetration`: a
        group's value is the minimum over its pairs (a body pair of the robot: its shapes against each other)."""
        groups = [[(int(a), int(b)) for a, b in g] for g in groups]
        for a, b in (p for g in groups for p in g):
            if not (0 <= a < len(self.shapes) and 0 <= b < len(self.shapes)):
                raise ValueError(f"pair ({a}, {b}) is out of range of the {len(self.shapes)} shapes")
        return _Pairs(groups)

    def group_distances(self, Q, groups: _Pairs, margin: float | None = None, cap: float = np.inf):
        """Signed distance (B, G) of every group of :meth:`pair_groups` (its closest pair; exact below ``cap``,
        ``cap`` above it; NaN where a GJK pair of the group overlaps: no depth, Coal's EPA gives it) and, with a
        ``margin``, the gradient of ``max(0, margin - d)`` in the tangent space (B, G, nv): ``n^T (J_a(p_a) -
        J_b(p_b))`` of the closest pair where ``d < margin``, zero elsewhere; else None."""
        want = margin is not None
        return self._evaluate(Q, groups, cap, margin if want else 0.0, want)

    def placements(self, Q) -> np.ndarray:
        """World placements (B, S, 12) of every shape: rotation row-major, then translation."""
        compiled = _compiled()
        return compiled.placements(
            self._batch(Q), *self._joints.arrays()[:5], self._sjoint, self._slocal, self._pose_fixed
        )

    def __repr__(self) -> str:
        return f"CompiledGeometry({self.describe()})"


def _tiny() -> CompiledGeometry:
    """A one-joint robot with one capsule and one sphere obstacle, for compiling the kernels."""
    I12 = np.array([1.0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0])
    jt = JointTable(
        jtype=_readonly(np.array([0, 1], dtype=np.int64)),
        jaxis=_readonly(np.array([[0.0, 0, 0], [0, 0, 1]])),
        jparent=_readonly(np.array([0, 0], dtype=np.int64)),
        jplace=_readonly(np.array([I12, I12])),
        jiq=_readonly(np.array([0, 0], dtype=np.int64)),
        jiv=_readonly(np.array([0, 0], dtype=np.int64)),
        nq=1,
        nv=1,
    )
    robot = [Shape(1, (0.05, 0.1, 0.0), 1, I12, (0,))]
    obstacles = [Shape(0, (0.05, 0.0, 0.0), 0, np.r_[I12[:9], 0.3, 0.0, 0.0], (1,))]
    return CompiledGeometry(jt, robot, obstacles)
