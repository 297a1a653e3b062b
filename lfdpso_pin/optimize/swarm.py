"""Particle swarm optimizers over the modification vector (paper section 2.2).

Two optimizers share one loop and one ``minimize`` signature:

* :class:`PSO`: the canonical velocity update of eq. (4)-(5), with the paper's literal
  Algorithm 1 (``variant="paper"``) and the two usual stabilizers, Clerc-Kennedy
  constriction (the default) and an inertia weight (constant or linearly decreasing).
* :class:`GaussianSwarm`: Krohling's Gaussian swarm, eq. (6), which needs no coefficients.

Both minimize a vectorized fitness ``fun(X) -> f`` with ``X`` of shape ``(S, D)`` (one row
per particle) and ``f`` of shape ``(S,)``. The swarm starts at ``N(x0, sigma^2)`` as in the
paper, and every run draws its random numbers from ``np.random.default_rng(seed)``: the
same seed gives bit-identical results.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .._base.validation import as_array, check_positive
from ..errors import LfdPsoError

__all__ = ["OptimizeResult", "PSO", "GaussianSwarm"]

#: Clerc-Kennedy constriction coefficient chi for phi = c1 + c2 = 4.1 (Clerc & Kennedy 2002).
CONSTRICTION_W = 0.7298
#: chi * 2.05: the acceleration coefficients that go with :data:`CONSTRICTION_W`.
CONSTRICTION_C = 1.49618

_VARIANTS = ("constriction", "inertia", "paper")
_TOPOLOGIES = ("gbest", "ring")


@dataclass
class OptimizeResult:
    """Outcome of a swarm run.

    Attributes
    ----------
    x : ndarray, shape (D,)
        Best position ever evaluated.
    fun : float
        Its fitness, ``fun(x[None])[0]`` (``inf`` if every evaluation was NaN or inf).
    history : ndarray, shape (n_iterations + 1,)
        Best fitness so far: ``history[0]`` after the initial swarm, ``history[i]`` after
        iteration ``i``. Non-increasing; ``history[-1] == fun``.
    n_evaluations : int
        Number of fitness evaluations (rows passed to ``fun``),
        ``n_particles * (n_iterations + 1)``.
    n_iterations : int
        Iterations run (fewer than requested only if the callback stopped the run).
    """

    x: np.ndarray
    fun: float
    history: np.ndarray
    n_evaluations: int
    n_iterations: int


def _ring_indices(n_particles: int, neighbors: int) -> np.ndarray:
    """Index table (S, 2k+1) of each particle's ring neighbourhood: itself and k on each side."""
    offsets = np.arange(-neighbors, neighbors + 1)
    return (np.arange(n_particles)[:, None] + offsets[None, :]) % n_particles


def _ring_best(pbest_f: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Index (S,) of the best personal best in each particle's ring neighbourhood.

    Ties go to the first entry of the neighbourhood row, so the result is deterministic.
    """
    local = np.argmin(pbest_f[ring], axis=1)
    return ring[np.arange(ring.shape[0]), local]


class _Swarm:
    """Shared loop: initialization, bounds, clamp, personal/neighbourhood bests, history.

    Subclasses implement :meth:`_step`, which writes the new velocity into ``V`` in place.
    """

    _label = "swarm"

    def __init__(self, n_particles, iterations, topology, neighbors, v_max, seed):
        self.n_particles = check_positive(n_particles, "n_particles", integer=True, minimum=2)
        self.iterations = check_positive(iterations, "iterations", integer=True, minimum=1)
        if topology not in _TOPOLOGIES:
            raise LfdPsoError(f"topology must be one of {_TOPOLOGIES}, got {topology!r}")
        self.topology = topology
        self.neighbors = check_positive(neighbors, "neighbors", integer=True, minimum=1)
        if v_max is None:
            self.v_max = None
        else:
            vm = as_array(v_max, "v_max")
            if vm.ndim > 1:
                raise LfdPsoError(f"v_max must be a scalar or have shape (D,), got {vm.shape}")
            if np.any(vm <= 0):
                raise LfdPsoError(f"v_max must be > 0, got {v_max!r}")
            self.v_max = vm
        self.seed = seed

    @property
    def seed(self):
        """Seed of the ``numpy.random.default_rng`` built at the start of every :meth:`minimize`.

        Validated on assignment too, so a caller that reseeds a copy (as the planner does) gets
        the error before any run.
        """
        return self._seed

    @seed.setter
    def seed(self, value) -> None:
        try:
            np.random.default_rng(value)
        except (TypeError, ValueError) as exc:
            raise LfdPsoError(f"seed {value!r} is not accepted by numpy.random.default_rng: {exc}") from None
        self._seed = value

    # -- hooks -------------------------------------------------------------------------
    def _initial_velocity(self, S: int, D: int) -> np.ndarray:
        return np.zeros((S, D))

    def _step(self, it, V, X, pbest, lbest, rng, tmp) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- validation ----------------------------------------------------------------------
    def _check_problem(self, fun, x0, sigma, bounds, callback):
        if not callable(fun):
            raise LfdPsoError(f"fun must be callable, got {type(fun).__name__}")
        if callback is not None and not callable(callback):
            raise LfdPsoError(f"callback must be callable or None, got {type(callback).__name__}")
        x0 = as_array(x0, "x0", shape=(None,))
        D = x0.shape[0]
        if D < 1:
            raise LfdPsoError("x0 must have at least one dimension")
        sigma = as_array(sigma, "sigma")
        if sigma.ndim != 0 and sigma.shape != (D,):
            raise LfdPsoError(f"sigma must be a scalar or have shape ({D},), got {sigma.shape}")
        if np.any(sigma <= 0):
            raise LfdPsoError(f"sigma must be > 0, got {sigma if sigma.size <= 12 else '...'}")
        if self.v_max is not None and self.v_max.ndim == 1 and self.v_max.shape != (D,):
            raise LfdPsoError(f"v_max must be a scalar or have shape ({D},), got {self.v_max.shape}")
        lo = hi = None
        if bounds is not None:
            try:
                lo, hi = bounds
            except (TypeError, ValueError):
                raise LfdPsoError("bounds must be a pair (lo, hi)") from None
            lo = as_array(lo, "bounds lo", finite=False)
            hi = as_array(hi, "bounds hi", finite=False)
            for arr, nm in ((lo, "lo"), (hi, "hi")):
                if arr.ndim != 0 and arr.shape != (D,):
                    raise LfdPsoError(f"bounds {nm} must be a scalar or have shape ({D},), got {arr.shape}")
                if np.any(np.isnan(arr)):
                    raise LfdPsoError(f"bounds {nm} contains NaN")
            if np.any(lo > hi):
                raise LfdPsoError("bounds must satisfy lo <= hi in every dimension")
            if np.any(x0 < lo) or np.any(x0 > hi):
                raise LfdPsoError("x0 lies outside bounds")
            lo = np.broadcast_to(lo, (D,)).copy()
            hi = np.broadcast_to(hi, (D,)).copy()
        return x0, sigma, lo, hi

    # -- the loop ------------------------------------------------------------------------
    def minimize(
        self,
        fun: Callable[[np.ndarray], np.ndarray],
        x0,
        sigma,
        *,
        bounds=None,
        callback: Callable[[int, np.ndarray, float], bool | None] | None = None,
        progress: bool = False,
        initial=None,
    ) -> OptimizeResult:
        """Minimize ``fun`` starting from the swarm ``N(x0, sigma^2)``.

        Parameters
        ----------
        fun : callable
            Vectorized fitness: takes the positions ``X`` (S, D) (read-only) and returns the
            fitness of every particle, shape (S,). NaN is treated as ``+inf``.
        x0 : array_like, shape (D,)
            Mean of the initial particles (the paper: the zero modification).
        sigma : float or array_like, shape (D,)
            Standard deviation of the initial particles, > 0 (the paper: 0.01).
        bounds : (lo, hi), optional
            Box constraint; each a scalar or (D,), ``lo <= hi``, infinite entries allowed.
            Positions are clipped into the box, and the velocity of every clipped
            coordinate is set to zero. ``x0`` must lie inside.
        callback : callable, optional
            ``callback(iteration, best_x, best_f)`` after every iteration (1-based) with a
            copy of the best position so far. A true return value stops the run.
        progress : bool or str, default False
            Show a tqdm progress bar over the iterations; a string is the bar's label.
        initial : array_like, (k, D), optional
            Positions that replace the first ``k <= n_particles`` particles of the initial swarm
            (after the random draw, so the other particles are unchanged), e.g. ``x0[None]``: the
            zero modification is then evaluated, and the result is never worse than it.

        Returns
        -------
        OptimizeResult

        Raises
        ------
        LfdPsoError
            Bad inputs (before any evaluation), or ``fun`` returning something that is not
            a numeric array of shape (S,).
        """
        x0, sigma, lo, hi = self._check_problem(fun, x0, sigma, bounds, callback)
        S, D = self.n_particles, x0.shape[0]
        initial = self._check_initial(initial, S, D)
        rng = np.random.default_rng(self.seed)
        evaluate = self._evaluator(fun, S, D)
        X = x0 + sigma * rng.standard_normal((S, D))
        if initial is not None:
            X[: len(initial)] = initial
        return self._run(evaluate, X, lo, hi, rng, progress, callback)

    @staticmethod
    def _check_initial(initial, S: int, D: int):
        if initial is None:
            return None
        initial = as_array(initial, "initial", (None, D))
        if not 1 <= initial.shape[0] <= S:
            raise LfdPsoError(f"initial must hold 1 to n_particles={S} positions, got {initial.shape[0]}")
        return initial

    @staticmethod
    def _evaluator(fun, S: int, D: int):
        """``fun`` wrapped: read-only positions, output checked to be (S,) real, NaN -> inf."""

        def evaluate(X: np.ndarray) -> np.ndarray:
            view = X.view()
            view.flags.writeable = False  # a fitness that edits X would corrupt the swarm
            out = fun(view)
            try:
                f = np.asarray(out)
            except (TypeError, ValueError) as exc:
                msg = f"fun must return a numeric array of shape ({S},): {exc}"
                raise LfdPsoError(msg) from None
            if f.dtype.kind not in "biuf":
                raise LfdPsoError(
                    f"fun must return a real numeric array of shape ({S},), got dtype {f.dtype} "
                    f"from {type(out).__name__}"
                )
            f = f.astype(float, copy=False)
            if f.shape != (S,):
                raise LfdPsoError(
                    f"fun must map positions of shape (S, D)=({S}, {D}) to fitness of shape "
                    f"(S,)=({S},), got shape {f.shape}"
                )
            nan = np.isnan(f)
            if nan.any():
                f = np.where(nan, np.inf, f)
            return f

        return evaluate

    def _run(self, evaluate, X, lo, hi, rng, progress, callback) -> OptimizeResult:
        """The swarm loop from the initial positions X (S, D)."""
        (S, D), n_it, v_max = X.shape, self.iterations, self.v_max
        V = self._initial_velocity(S, D)
        if lo is not None:
            np.clip(X, lo, hi, out=X)
        f = evaluate(X)
        pbest = X.copy()
        pbest_f = f.copy()
        best = int(np.argmin(pbest_f))
        history = np.empty(n_it + 1)
        history[0] = pbest_f[best]

        ring = _ring_indices(S, self.neighbors) if self.topology == "ring" else None
        tmp = np.empty((S, D))

        if progress:
            from tqdm.auto import tqdm  # imported lazily: tqdm.auto costs ~0.2 s to import

            bar = tqdm(range(1, n_it + 1), desc=progress if isinstance(progress, str) else self._label, disable=False)
            iterator = bar
        else:
            bar = None
            iterator = range(1, n_it + 1)

        done = n_it
        try:
            for it in iterator:
                lbest = pbest[best] if ring is None else pbest[_ring_best(pbest_f, ring)]
                self._step(it, V, X, pbest, lbest, rng, tmp)
                if v_max is not None:
                    np.clip(V, -v_max, v_max, out=V)
                X += V
                if lo is not None:
                    clipped = (X < lo) | (X > hi)
                    if clipped.any():
                        np.clip(X, lo, hi, out=X)
                        V[clipped] = 0.0
                f = evaluate(X)
                # Personal best against the personal-best cost (not the previous cost).
                improved = f < pbest_f
                if improved.any():
                    np.copyto(pbest, X, where=improved[:, None])
                    np.copyto(pbest_f, f, where=improved)
                    best = int(np.argmin(pbest_f))
                history[it] = pbest_f[best]
                if bar is not None:
                    bar.set_postfix(best=f"{history[it]:.6g}", refresh=False)
                if callback is not None and callback(it, pbest[best].copy(), float(history[it])):
                    done = it
                    break
        finally:
            if bar is not None:
                bar.close()

        return OptimizeResult(
            x=pbest[best].copy(),
            fun=float(history[done]),
            history=history[: done + 1].copy(),
            n_evaluations=S * (done + 1),
            n_iterations=done,
        )


class PSO(_Swarm):
    """Particle Swarm Optimization, eq. (4)-(5) and Algorithm 1 of the paper.

    Velocity and position update, synchronous over the swarm:

        V <- w V + phi1 (pbest - X) + phi2 (lbest - X),   X <- X + V,

    with ``phi1 = rand(0, c1)`` and ``phi2 = rand(0, c2)`` drawn independently for every
    particle and dimension, and ``lbest`` the best personal best of the particle's
    neighbourhood (the whole swarm for ``topology="gbest"``).

    Parameters
    ----------
    n_particles : int, default 100
        Swarm size S (>= 2). The paper uses 100.
    iterations : int, default 200
        Number of velocity/position updates (>= 1). The paper uses 200. Each run costs
        ``n_particles * (iterations + 1)`` evaluations.
    variant : {"constriction", "inertia", "paper"}, default "constriction"
        * ``"constriction"``: Clerc-Kennedy constriction, ``w = 0.7298`` and
          ``c1 = c2 = 1.49618`` (chi = 0.7298 for phi = 4.1, already folded into c1, c2).
          ``c1``/``c2`` may be overridden; ``inertia`` may not (use ``"inertia"``).
        * ``"inertia"``: inertia-weight PSO (Shi & Eberhart). ``inertia`` is a constant
          ``w`` or a pair ``(w_start, w_end)`` decreased linearly over the iterations;
          default ``(0.9, 0.4)`` with ``c1 = c2 = 2.0``.
        * ``"paper"``: Algorithm 1 literally: ``w = 1`` (eq. (4) has no inertia),
          ``c1 = c2 = 2.0`` unless given, no velocity clamp unless ``v_max`` is given.
          Without a clamp this classic form is only marginally stable; it is provided for
          reproducing the paper, not as a good default.
    inertia : float or (float, float), optional
        Inertia weight for ``variant="inertia"`` (>= 0). A pair means linearly
        decreasing: ``w_i = w_start + (w_end - w_start) (i - 1) / (iterations - 1)`` at
        iteration ``i = 1..iterations``.
    c1, c2 : float, optional
        Cognitive and social learning factors (>= 0); defaults depend on ``variant``.
    topology : {"gbest", "ring"}, default "gbest"
        ``"gbest"``: every particle follows the best of the swarm. ``"ring"`` (lbest): a
        particle's neighbourhood is itself plus ``neighbors`` particles on each side of a
        ring ordered by particle index (static; wraps around).
    neighbors : int, default 2
        Ring neighbours on each side (>= 1); ignored for ``"gbest"``.
    v_max : float or array_like (D,), optional
        Velocity clamp: every velocity component is clipped to ``[-v_max, v_max]`` before
        the position update. Default: no clamp (for every variant).
    seed : int, numpy.random.SeedSequence or Generator, optional
        Passed to ``numpy.random.default_rng`` at the start of every ``minimize`` call, so
        an integer seed gives bit-identical runs.

    Notes
    -----
    Deviations from Algorithm 1, in every variant:

    * Personal best: line 14 compares the new cost ``C_{i+1}(s)`` with the *previous*
      cost ``C_i(s)``, so a particle that worsened and then improved a little would
      replace a better personal best. We compare with the *personal-best* cost, the
      standard PSO rule and what "previous best position" in the text describes.
    * Global best: lines 18-19 take ``gbest`` as the best particle of the *current*
      iteration. We keep the best position ever evaluated (elitist), so the reported
      fitness history is non-increasing.

    Initial velocities are zero (Algorithm 1 does not initialize them; zero keeps the
    first step inside the initial swarm's spread). The initial swarm is ``N(x0, sigma^2)``
    as in the paper's experiments rather than Algorithm 1's uniform box.
    """

    _label = "PSO"

    def __init__(
        self,
        n_particles: int = 100,
        iterations: int = 200,
        *,
        variant: str = "constriction",
        inertia=None,
        c1: float | None = None,
        c2: float | None = None,
        topology: str = "gbest",
        neighbors: int = 2,
        v_max=None,
        seed=None,
    ):
        if variant not in _VARIANTS:
            raise LfdPsoError(f"variant must be one of {_VARIANTS}, got {variant!r}")
        if variant == "constriction":
            if inertia is not None:
                raise LfdPsoError("variant='constriction' fixes w=0.7298; pass variant='inertia' to set inertia")
            default_c, w = CONSTRICTION_C, (CONSTRICTION_W, CONSTRICTION_W)
        elif variant == "paper":
            if inertia is not None:
                raise LfdPsoError("variant='paper' has no inertia (eq. (4)); use variant='inertia'")
            default_c, w = 2.0, (1.0, 1.0)
        else:
            default_c = 2.0
            if inertia is None:
                inertia = (0.9, 0.4)
            if np.ndim(inertia) == 0:
                w0 = float(check_positive(inertia, "inertia", minimum=0.0))
                w = (w0, w0)
            else:
                try:
                    a, b = inertia
                except (TypeError, ValueError):
                    raise LfdPsoError(f"inertia must be a number or a pair (w_start, w_end), got {inertia!r}") from None
                w = (
                    float(check_positive(a, "inertia w_start", minimum=0.0)),
                    float(check_positive(b, "inertia w_end", minimum=0.0)),
                )
        self.variant = variant
        self.inertia = w if w[0] != w[1] else w[0]
        self.c1 = default_c if c1 is None else float(check_positive(c1, "c1", minimum=0.0))
        self.c2 = default_c if c2 is None else float(check_positive(c2, "c2", minimum=0.0))
        super().__init__(n_particles, iterations, topology, neighbors, v_max, seed)
        if w[0] == w[1]:
            self._w = np.full(self.iterations + 1, w[0])
        else:
            self._w = np.empty(self.iterations + 1)
            self._w[0] = w[0]
            self._w[1:] = np.linspace(w[0], w[1], self.iterations) if self.iterations > 1 else w[0]
        self._c = np.array([self.c1, self.c2])[:, None, None]

    def __repr__(self) -> str:
        return (
            f"PSO(n_particles={self.n_particles}, iterations={self.iterations}, "
            f"variant={self.variant!r}, inertia={self.inertia!r}, c1={self.c1}, c2={self.c2}, "
            f"topology={self.topology!r}, neighbors={self.neighbors}, "
            f"v_max={None if self.v_max is None else self.v_max.tolist()}, seed={self.seed!r})"
        )

    def _step(self, it, V, X, pbest, lbest, rng, tmp) -> None:
        # phi1 = rand(0, c1), phi2 = rand(0, c2) per particle and dimension, eq. (4).
        phi = rng.random((2,) + X.shape)
        phi *= self._c
        w = self._w[it]
        if w != 1.0:
            V *= w
        np.subtract(pbest, X, out=tmp)
        tmp *= phi[0]
        V += tmp
        np.subtract(lbest, X, out=tmp)
        tmp *= phi[1]
        V += tmp


class GaussianSwarm(_Swarm):
    """Krohling's Gaussian swarm, eq. (6).

        V <- |randn| (pbest - X) + |randn| (lbest - X),   X <- X + V,

    with the ``|N(0, 1)|`` factors drawn independently for every particle and dimension.
    There is no velocity memory and no coefficient to tune (the mean of ``|N(0, 1)|`` is
    ``sqrt(2/pi) ~ 0.80``).

    Parameters
    ----------
    n_particles : int, default 100
        Swarm size (>= 2).
    iterations : int, default 200
        Number of updates (>= 1).
    topology : {"gbest", "ring"}, default "gbest"
        As in :class:`PSO`.
    neighbors : int, default 2
        Ring neighbours on each side (>= 1).
    v_max : float or array_like (D,), optional
        Velocity clamp; default none.
    seed : int, numpy.random.SeedSequence or Generator, optional
        As in :class:`PSO`.

    Notes
    -----
    Personal bests are compared with the personal-best cost and the global best is the
    best position ever evaluated, as in :class:`PSO`.
    """

    _label = "GaussianSwarm"

    def __init__(
        self,
        n_particles: int = 100,
        iterations: int = 200,
        *,
        topology: str = "gbest",
        neighbors: int = 2,
        v_max=None,
        seed=None,
    ):
        super().__init__(n_particles, iterations, topology, neighbors, v_max, seed)

    def __repr__(self) -> str:
        return (
            f"GaussianSwarm(n_particles={self.n_particles}, iterations={self.iterations}, "
            f"topology={self.topology!r}, neighbors={self.neighbors}, "
            f"v_max={None if self.v_max is None else self.v_max.tolist()}, seed={self.seed!r})"
        )

    def _step(self, it, V, X, pbest, lbest, rng, tmp) -> None:
        g = rng.standard_normal((2,) + X.shape)
        np.abs(g, out=g)
        np.subtract(pbest, X, out=V)
        V *= g[0]
        np.subtract(lbest, X, out=tmp)
        tmp *= g[1]
        V += tmp
