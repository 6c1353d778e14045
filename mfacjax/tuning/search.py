"""Tuning methods at equal wall-clock: gradient descent with restarts and a horizon curriculum,
random search and CMA-ES, all on the same training distribution, chosen among their own
candidates on the same validation seeds.

Every method works in the unconstrained coordinates ``z`` of :func:`~mfacjax.tuning.unconstrain`
(flattened to a vector of ``d`` reals). The gradient's ``z`` is projected on the closed bounds
(:func:`~mfacjax.tuning.project`) after every step; a random or CMA-ES draw is not: the maps of
:mod:`mfacjax.tuning.bounds` reflect a ``z`` beyond a closed bound back inside, so the draws have
no point mass on the bound (a clip would put every draw past ``k_p = 0`` exactly on 0).

**Common random numbers.** Iteration ``t`` of any method (a gradient step, a random-search
batch, a CMA-ES generation) runs on the ``B`` training keys ``train_keys(seed, t, B)``: every
candidate of one iteration sees the same seeds, each iteration fresh ones, and every method the
same sequence. The population is one vmapped call, candidates × seeds in one batch.

**Selection.** Each method keeps a shortlist of its candidates (gradient: the end point of each
restart and of the curriculum; random search: its last incumbents; CMA-ES: its last means and
best candidates) and
returns the one with the lowest cost on ``V`` validation keys ``heldout_keys(seed, V, 3)`` at the
full horizon — seeds used neither in training nor in the held-out tests (sets 1 and 2).

**Budget.** Each method gets ``budget_s`` seconds of wall-clock and at most ``max_iters``
iterations (either may be ``None``, not both; an iteration: a gradient step, a random-search
batch, a CMA-ES generation). The clock starts after that method's compilation (ahead-of-time,
``jit(f).lower(...).compile()``, reported as ``compile_s``) and covers the search and its
validation calls; an iteration starts only if its expected end (the last iteration's duration,
plus the validation still to come) lies within ``budget_s`` plus half an iteration, so the
reported ``wall_s`` lands within half an iteration of the budget. ``max_iters`` is the total of
the method: the gradient splits it over its segments in the shares of its time (below,
:func:`gradient_plan`). The schedules (the gradient's learning rate, the surrogate's annealing)
run on the *progress* of the budget: the larger of the fraction of the time and the fraction of
the iterations spent (:func:`progress`), so either budget alone drives them. Each result records
the budget it was planned with (``MethodResult.planned``) beside what it spent.

**Starting points** (:func:`start_design`): a scrambled Sobol or Latin-hypercube design in the box
``z₀ ± width``, point 0 the initial gains.

**Gradient** (:func:`gradient`): ``restarts`` runs from the design on the first (shortest)
horizon of the curriculum, each for an equal share of the first stage (40 % of the budget when a
curriculum follows, else all of it); the best by validation cost is warm-started on each longer
horizon in turn, an equal share of the rest each (Adam restarted at half the learning rate,
cosine decay to 10 % over each segment's progress). **Random search**
(:func:`random`): each iteration the incumbent and ``popsize − 1`` draws ``z₀ + U(−width, width)``
on the same keys; the lowest becomes the incumbent. **CMA-ES** (:func:`cmaes`, ``pycma``, the
optional extra ``tuning``): mean ``z₀``, step size ``sigma0``, its default population, inside
the box ``z₀ ± CMA_BOX``; each generation asked, projected, evaluated on the same keys and told;
its shortlist: the best candidate and the mean of each of its last generations.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from mfacjax._validate import check_int
from mfacjax.tuning.gradients import (
    CHECKPOINT_OF,
    DEFAULT_MODE,
    check_mode,
    forward_chunk,
    per_seed_gradients,
    reduced_gradient,
    resolve_mode,
    seed_chunk,
    snr,
)
from mfacjax.tuning.optimize import constrain, gains_of, gradient_step, project, unconstrain
from mfacjax.tuning.train import heldout_keys, train_keys

DESIGNS = ("sobol", "lhs")
#: the gradient's step rules: ``"line"`` (a batched line search along the gradient, the default)
#: and ``"adam"`` (Adam with a cosine-decayed learning rate, the rule before it)
STEP_RULES = ("line", "adam")
#: the held-out key set of the validation seeds (1: held-out test, 2: harsher environment)
VALIDATION_SET = 3
#: half-width of CMA-ES's box around z₀ (unconstrained units; softplus(z₀ − 10) ≈ 4.5e-5 of a unit gain)
CMA_BOX = 10.0
CMA_MISSING = "--method cmaes needs the optional dependency pycma: pip install 'mfacjax[tuning]'"


def parse_methods(text: str | None) -> tuple[str, ...]:
    """``"gradient,random,cmaes"`` → the tuple of method names (order kept, no repeats; ``None``:
    :data:`DEFAULT_METHODS`); ``ValueError`` naming the allowed values (:data:`METHODS`) otherwise."""
    if text is None:
        return DEFAULT_METHODS
    names = [t.strip() for t in str(text).split(",")]
    bad = [n for n in names if n not in METHODS]
    if bad or not names or len(set(names)) != len(names):
        raise ValueError(
            f"method must be a comma-separated list of distinct names from {', '.join(METHODS)}; got {text!r}"
        )
    return tuple(names)


def require_cma() -> Any:
    """The ``cma`` module (pycma), or ``ImportError`` saying how to install it."""
    try:
        import cma
    except ImportError as exc:
        raise ImportError(CMA_MISSING) from exc
    return cma


def start_design(z0: np.ndarray, n: int, width: float, kind: str = "sobol", seed: int = 0) -> np.ndarray:
    """``n`` starting points (n, d) in the box ``z0 ± width`` (unconstrained coordinates): row 0
    is ``z0``, the others a scrambled Sobol (``kind="sobol"``) or Latin-hypercube (``"lhs"``)
    design of the box, from ``scipy.stats.qmc``."""
    from scipy.stats import qmc

    check_int("n", n, 1)
    if kind not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {kind!r}")
    z0 = np.asarray(z0, np.float64).reshape(-1)
    if n == 1:
        return z0[None, :]
    d = z0.size
    if kind == "sobol":
        u = qmc.Sobol(d, scramble=True, seed=seed).random(1 << math.ceil(math.log2(n - 1)))[: n - 1]
    else:
        u = qmc.LatinHypercube(d, seed=seed).random(n - 1)
    return np.concatenate([z0[None, :], z0[None, :] + width * (2.0 * u - 1.0)])


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Static configuration of the equal-budget methods (validated; errors name the field).

    budget_s > 0: wall-clock seconds per method (after compilation; ``None``: no wall-clock
    limit); max_iters ≥ 1: at most this many iterations per method in all — the gradient's steps
    over all its segments (split by :func:`gradient_plan`), random-search batches, CMA-ES
    generations (``None``: the wall-clock decides); at least one of the two is set. seeds: training
    seeds per iteration; validation_seeds: seeds of the selection among a method's candidates;
    seed: the base seed of every key set;
    restarts: starting points of the gradient (``design``: ``"sobol"`` or ``"lhs"``, in
    ``z₀ ± width``); learning_rate, clip_norm: Adam and global-norm clipping; grad_mode:
    ``"forward"`` or ``"reverse"``; curriculum: the training horizons in steps, increasing
    (empty: the full horizon only); popsize: candidates per random-search batch and CMA-ES
    generation (``None``: CMA-ES's default ``4 + ⌊3 ln d⌋``); width: half-width of the random
    search box and of the design; sigma0: CMA-ES's initial step size (unconstrained units);
    shortlist: candidates per validation call.

    The gradient's step rule (:func:`gradient`): step_rule ``"line"`` (default) or ``"adam"``;
    line_steps ≥ 2: step lengths of the line search, ``α_c · line_ratio^k`` (line_ratio > 1),
    centred on the last accepted step ``α_c`` (initially line_start > 0, unconstrained units);
    snr_min ≥ 0: below this median per-gain signal-to-noise ratio of the gradient the seeds per
    step double, up to max_seed_factor ≥ 1 times ``seeds``; min_alignment ∈ [−1, 1]: the smallest
    cosine between the gradient a stage or a surrogate trains on and the exact full-horizon
    gradient at the start point (a surrogate below it is refused, a curriculum stage dropped).

    The hand-off (:func:`handoff`): handoff_share ∈ (0, 1]: the largest share of the budget the
    gradient phase may use; handoff_sigma > 0: the smallest initial step of the CMA-ES phase
    (unconstrained units; it starts at ``max(handoff_sigma, last accepted line-search step)``,
    capped at sigma0).
    """

    budget_s: float | None = 60.0
    seeds: int = 32
    validation_seeds: int = 64
    seed: int = 0
    max_iters: int | None = None
    restarts: int = 4
    design: str = "sobol"
    learning_rate: float = 0.3
    clip_norm: float = 1.0
    grad_mode: str = DEFAULT_MODE
    curriculum: tuple[int, ...] = ()
    popsize: int | None = None
    width: float = 2.0
    sigma0: float = 1.0
    shortlist: int = 4
    step_rule: str = "line"
    line_steps: int = 8
    line_ratio: float = 2.0
    line_start: float = 1.0
    snr_min: float = 2.0
    max_seed_factor: int = 8
    min_alignment: float = 0.8
    handoff_share: float = 0.5
    handoff_sigma: float = 0.3

    def __post_init__(self) -> None:
        for name in ("seeds", "validation_seeds", "restarts", "shortlist", "max_seed_factor"):
            check_int(name, getattr(self, name), 1)
        check_int("line_steps", self.line_steps, 2)
        if self.step_rule not in STEP_RULES:
            raise ValueError(f"step_rule must be one of {STEP_RULES}, got {self.step_rule!r}")
        for name, lo, hi, lo_open in (("line_ratio", 1.0, math.inf, True), ("line_start", 0.0, math.inf, True),
                                      ("snr_min", 0.0, math.inf, False), ("min_alignment", -1.0, 1.0, False),
                                      ("handoff_share", 0.0, 1.0, True), ("handoff_sigma", 0.0, math.inf, True)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
            if not ok:
                raise ValueError(
                    f"{name} must be a finite number in {'(' if lo_open else '['}{lo:g}, "
                    f"{hi:g}{')' if hi == math.inf else ']'}, "
                    f"got {v!r}"
                )
        check_int("seed", self.seed, 0)
        if self.max_iters is not None:
            check_int("max_iters", self.max_iters, 1)
        if self.popsize is not None:
            check_int("popsize", self.popsize, 2)
        if self.budget_s is None and self.max_iters is None:
            raise ValueError(
                "budget_s and max_iters are both None: set at least one (seconds or iterations per method)"
            )
        for name in ("budget_s", "learning_rate", "clip_norm", "width", "sigma0"):
            v = getattr(self, name)
            if name == "budget_s" and v is None:
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {DESIGNS}, got {self.design!r}")
        c = tuple(self.curriculum)
        if any(not isinstance(k, int) or k < 2 for k in c) or list(c) != sorted(set(c)):
            raise ValueError(f"curriculum must be increasing horizons >= 2 steps, got {self.curriculum!r}")
        check_mode(self.grad_mode)


class MethodResult(NamedTuple):
    """What one method chose, what it spent and the budget it was planned with.

    ``planned`` (what the method was given, JSON-ready): ``budget_s`` (seconds or ``None``),
    ``max_iters`` (its total or ``None``), ``candidates_per_iteration`` (the gradient 1, a
    black-box method its population), ``seeds_per_iteration`` and ``segments``: per segment
    ``label``, ``horizon`` [steps], ``max_iters`` (its share of the total, ``None`` without one)
    and ``end_s`` (its planned end [s after the start of the clock], ``None`` without a
    wall-clock). ``wall_s``, ``iterations`` and ``rollouts`` are what it spent."""

    name: str
    params: Any           # the chosen candidate (constrained)
    z: np.ndarray         # its unconstrained vector (d,)
    gains: dict           # path name -> value
    validation_cost: float
    wall_s: float         # search + validation, after compilation
    compile_s: float      # compilation before the clock started
    iterations: int       # gradient steps / random batches / CMA-ES generations
    rollouts: int         # seed-rollouts run (candidates × seeds, each at its horizon)
    trace: dict           # {"wall_s": [...], "z": [[...]], "label": [...]}: the current point over time
    history: dict         # per iteration: training loss (best of the batch), horizon, segment
    stopped: str          # "max_iters" (the whole iteration cap spent) or "budget" (the wall-clock ended it)
    planned: dict  # the budget it was given (see above)
    chosen_by: str = ""  # which part of the method produced the chosen candidate (e.g. "line search, restart 0, K=700")


def progress(elapsed_s: float, budget_s: float | None, done: int, max_iters: int | None) -> float:
    """The fraction ∈ [0, 1] of a budget spent: ``max(elapsed_s / budget_s, done / max_iters)``,
    a ``None`` budget counting 0 (and one of 0 as spent) — the binding budget drives the schedules."""

    def spent(x: float, total: float | None) -> float:
        return 0.0 if total is None else (x / total if total > 0 else 1.0)

    return min(max(spent(elapsed_s, budget_s), spent(done, max_iters), 0.0), 1.0)


class Segment(NamedTuple):
    """One planned gradient segment: a restart or a curriculum stage."""

    label: str
    horizon: int               # training horizon [steps]
    restart: int | None        # the design point it starts from (None: warm start from the best so far)
    end_s: float | None        # planned end [s after the clock's start] (None: no wall-clock)
    max_iters: int | None      # its share of the iteration cap (None: no cap)


def gradient_plan(cfg: SearchConfig, horizons: Sequence[int], validation_s: float = 0.0) -> list[Segment]:
    """The gradient's segments under ``cfg``: ``cfg.restarts`` restarts on ``horizons[0]``, then one
    warm-started stage per longer horizon. The restarts share the first stage — 40 % of the budget
    when a curriculum follows, else all of it — each later stage an equal part of the rest.
    In seconds the shares are of the search time (``budget_s`` less the validation calls,
    ``validation_s`` each: after the restarts when a curriculum follows, and at the end); in
    iterations segment ``i`` ends at ``⌈N · cᵢ⌉`` of the total ``N = max_iters`` (``cᵢ``: the
    cumulative share), so the shares sum to ``N`` exactly, the earlier segments taking the
    remainders (a segment may get 0 iterations when ``N`` is below the number of segments)."""
    R, L = cfg.restarts, len(horizons) - 1
    first = Fraction(2, 5) if L else Fraction(1)
    shares = [first * (r + 1) / R for r in range(R)] + [first + (1 - first) * (j + 1) / L for j in range(L)]
    ends_s: list[float | None] = [None] * (R + L)
    if cfg.budget_s is not None:
        mid_val = -(-R // cfg.shortlist) * validation_s if L else 0.0
        final_val = validation_s * (1 if L else -(-R // cfg.shortlist))
        search = max(0.0, cfg.budget_s - mid_val - final_val)
        # the same shares as the iterations; the later stages start after the restarts' validation
        ends_s = [search * float(c) + (mid_val if i >= R else 0.0) for i, c in enumerate(shares)]
    caps: list[int | None] = [None] * (R + L)
    if cfg.max_iters is not None:
        ends_n = [math.ceil(cfg.max_iters * c) for c in shares]
        caps = [b - a for a, b in zip([0] + ends_n[:-1], ends_n)]
    labels = [(f"restart {r}, K={horizons[0]}", horizons[0], r) for r in range(R)]
    labels += [(f"warm start, K={K}", K, None) for K in horizons[1:]]
    return [Segment(lab, K, r, e, c) for (lab, K, r), e, c in zip(labels, ends_s, caps)]


def _planned(cfg: SearchConfig, candidates: int, segments: Sequence[Segment]) -> dict:
    return {
        "budget_s": cfg.budget_s,
        "max_iters": cfg.max_iters,
        "candidates_per_iteration": candidates,
        "seeds_per_iteration": cfg.seeds,
        "segments": [
            {"label": s.label, "horizon": s.horizon, "max_iters": s.max_iters, "end_s": s.end_s} for s in segments
        ],
    }


def budget_text(budget_s: float | None, max_iters: int | None) -> str:
    """``"120 s"``, ``"5 iterations"`` or ``"120 s and at most 5 iterations"``."""
    parts = ([f"{budget_s:g} s"] if budget_s is not None else []) + (
        [f"{'at most ' if budget_s is not None else ''}{max_iters} iterations"] if max_iters is not None else [])
    return " and ".join(parts)


# ----------------------------------------------------------------------------- the shared machinery
class Engine:
    """The compiled evaluations of one tuning problem, shared by the methods.

    ``loss``: the training :class:`~mfacjax.tuning.MonteCarloLoss`; ``params``: the starting
    point; ``xs_of(K)``: the loop inputs over ``K`` steps; ``horizon``: the full horizon;
    ``gains``: the tuned paths; ``validation_loss``: the loss of the selection (default ``loss``:
    the exact loop); ``train_params(params, fraction)``: the params the gradient trains on at that
    fraction of its budget (default: ``params``; e.g. annealed smooth surrogates,
    :mod:`mfacjax.tuning.surrogate`) with ``gradient_loss`` (default ``loss``; e.g. with the
    surrogate's corridor barrier). The black-box methods always evaluate ``loss`` on the exact loop.
    """

    def __init__(self, loss: Any, params: Any, xs_of: Callable[[int], Any], horizon: int, gains: Sequence[str],
                 config: SearchConfig, *, validation_loss: Any = None,
                 train_params: Callable[[Any, float], Any] | None = None, gradient_loss: Any = None) -> None:
        self.loss, self.params, self.xs_of, self.K, self.config = loss, params, xs_of, int(horizon), config
        self.validation_loss = loss if validation_loss is None else validation_loss
        self.gradient_loss = loss if gradient_loss is None else gradient_loss
        self.train_params = train_params
        z0 = unconstrain(params, gains)
        self.names = list(z0)
        flat, self.unravel = ravel_pytree(z0)
        self.dtype = flat.dtype
        self.z0 = np.asarray(flat, np.float64)
        self.d = self.z0.size
        self._xs: dict[int, Any] = {}
        self._compiled: dict[tuple, Any] = {}
        self.validation_keys = heldout_keys(config.seed, config.validation_seeds, VALIDATION_SET)
        self.validation_time_s = math.nan
        #: runs a host thread must get before a batch is split over threads (:meth:`parts`; None: simulate's rule)
        self.min_runs_per_thread: int | None = None

    # -- helpers
    def xs(self, K: int) -> Any:
        if K not in self._xs:
            self._xs[K] = self.xs_of(K)
        return self._xs[K]

    def horizons(self) -> list[int]:
        return sorted({min(int(k), self.K) for k in self.config.curriculum} | {self.K})

    def params_of(self, z: np.ndarray, base: Any = None) -> Any:
        # No projection: the fold map reflects a z beyond a closed bound back inside (a random or
        # CMA-ES draw past kp = 0 lands at |z|, not on 0; projecting first would clip it and put a
        # point mass of draws exactly on the bound). The gradient's z is projected after every
        # step, where both readings agree.
        return constrain(self.unravel(jnp.asarray(z, self.dtype)), self.params if base is None else base)

    def gains_of(self, z: np.ndarray) -> dict:
        return gains_of(self.params_of(z), self.names)

    def _compile(self, key: tuple, fn: Callable, *args: Any) -> tuple[Any, float]:
        """``fn`` compiled ahead of time for ``args`` (cached by ``key``) and the seconds it took."""
        if key in self._compiled:
            return self._compiled[key], 0.0
        t0 = time.perf_counter()
        c = jax.jit(fn).lower(*args).compile()
        self._compiled[key] = c
        return c, time.perf_counter() - t0

    # -- every core: a batch of candidates as equal slices, one compiled call per host thread
    def parts(self, n: int, runs_each: int = 1) -> tuple[int, int]:
        """``(w, m)``: a batch of ``n`` items (candidates, or seeds of a gradient) of ``runs_each``
        closed-loop runs each runs as ``w`` slices of ``m`` (``w·m ≥ n``) from ``w`` host threads
        (:func:`~mfacjax.sim.montecarlo.host_workers`, CPU backend), by :func:`simulate`'s rule:
        a thread only where it gets at least ``min_runs_per_thread`` runs (default
        ``MIN_CHUNKS_PER_THREAD`` seed chunks: 512 runs in float32 on two threads).

        Why: the hoisted time loop of one compiled call runs on one core (measured: ``mfacjax tune``
        at 99 % CPU of two cores); calls from different threads run concurrently. Each candidate's
        cost and each seed's gradient are computed alone (vmapped), so a slice gives the numbers of
        the whole batch (bit-equal; forward-mode gradients to rounding;
        ``tests/test_tuning_threads.py``). Below the rule's size the split's
        dispatch costs more than the second core gives (the benchmark's 6 ms gradient: 0.6×)."""
        from mfacjax.sim import _xla_cpu
        from mfacjax.sim.montecarlo import host_workers

        n = int(n)
        total = n * int(runs_each)
        floor = self.min_runs_per_thread
        if floor is None:
            floor = _xla_cpu.MIN_CHUNKS_PER_THREAD * _xla_cpu.auto_chunk_size(total, self.dtype)
        w = 1 if jax.default_backend() != "cpu" else max(1, min(host_workers(), n, total // max(1, floor)))
        return w, -(-n // w)

    def _on_threads(self, call: Callable[[Any], Any], Zh: np.ndarray, w: int, m: int) -> Any:
        """``call`` over ``Zh`` (n, d) as ``w`` slices of ``m`` rows (the last padded with copies of
        the last candidate), outputs concatenated and cut back to ``n`` rows."""
        Zh = np.asarray(Zh, np.float64).reshape(-1, self.d)
        n = Zh.shape[0]
        if w == 1:
            return call(jnp.asarray(Zh, self.dtype))
        from mfacjax.sim.montecarlo import host_map

        pad = np.concatenate([Zh, np.repeat(Zh[-1:], w * m - n, axis=0)])
        outs = host_map(call, [jnp.asarray(pad[i * m:(i + 1) * m], self.dtype) for i in range(w)])
        return jax.tree.map(lambda *o: np.concatenate([np.asarray(x) for x in o])[:n], *outs)

    # -- batched forward costs: candidates × seeds in one call per thread
    def batch(self, n: int, K: int, validation: bool = False) -> tuple[Callable[[np.ndarray, Any], np.ndarray], float]:
        """``(f, compile_s)``: ``f(Z (n, d), keys) -> costs (n,)`` at horizon ``K`` (non-finite → inf)."""
        loss = self.validation_loss if validation else self.loss
        unravel = self.unravel

        def costs(Z, keys, p, x):
            return jax.vmap(lambda v: loss(constrain(unravel(v), p), keys, x))(Z)  # reflected, as params_of

        keys = self.validation_keys if validation else train_keys(self.config.seed, 0, self.config.seeds)
        w, m = self.parts(n, keys.shape[0])
        Z = jnp.zeros((m, self.d), self.dtype)
        c, dt = self._compile(("batch", m, K, validation), costs, Z, keys, self.params, self.xs(K))
        xs = self.xs(K)

        def f(Zh: np.ndarray, keys: Any) -> np.ndarray:
            out = self._on_threads(lambda Zi: c(Zi, keys, self.params, xs), Zh, w, m)
            out = np.asarray(out, np.float64)
            return np.where(np.isfinite(out), out, np.inf)

        return f, dt

    def validator(self) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
        """``(f, compile_s)``: ``f(Z (m, d)) -> validation costs (m,)`` at the full horizon, in
        calls of ``shortlist`` candidates (padded with the last); the first use also times one call."""
        S = self.config.shortlist
        f, dt = self.batch(S, self.K, validation=True)

        def val(Z: np.ndarray) -> np.ndarray:
            Z = np.asarray(Z, np.float64).reshape(-1, self.d)
            out = []
            for i in range(0, Z.shape[0], S):
                chunk = Z[i:i + S]
                pad = np.concatenate([chunk, np.repeat(chunk[-1:], S - chunk.shape[0], axis=0)])
                out.append(f(pad, self.validation_keys)[: chunk.shape[0]])
            return np.concatenate(out)

        if not math.isfinite(self.validation_time_s):
            t0 = time.perf_counter()
            val(self.z0[None, :])
            self.validation_time_s = time.perf_counter() - t0
            dt += self.validation_time_s
        return val, dt

    def keys(self, t: int) -> Any:
        return train_keys(self.config.seed, t, self.config.seeds)

    # -- the line-search gradient's compiled pieces
    def gradient_fn(self, K: int, mode: str, exact: bool = False) -> tuple[Callable[..., Any], float]:
        """``(f, compile_s)``: ``f(z (d,), keys (B,), params, xs) -> (value, g (d,), C (B, d))`` of
        the gradient loss (``exact``: of ``loss``, the exact training loss) at horizon ``K`` in
        ``mode`` (resolved: ``"forward"``, ``"reverse"`` or ``"remat"``), ``C`` the per-seed
        contributions of :func:`~mfacjax.tuning.gradients.reduced_gradient`. A loss without
        ``per_seed`` and ``objective`` (a plain callable) gives ``C = g[None]`` (no spread)."""
        loss = self.loss if exact else self.gradient_loss
        unravel, ck = self.unravel, CHECKPOINT_OF[mode]
        B = self.config.seeds
        z = jnp.asarray(self.z0, self.dtype)
        p0 = self.params if exact else self.train_params_at(0.0)
        if not (hasattr(loss, "per_seed") and hasattr(loss, "objective")):
            from mfacjax.tuning.gradients import value_and_grad

            def f(z, keys, p, x):
                v, g = value_and_grad(lambda zz: loss(constrain(unravel(zz), p), keys, x, checkpoint=ck), mode)(z)
                return v, g, g[None, :]

            return self._compile(("vg", K, mode, exact), f, z, self.keys(0), p0, self.xs(K))
        # Per-seed costs and gradients are computed seed by seed, so the seeds split into slices
        # of m, one compiled call per host thread (Engine.parts), and are reduced once joined.
        w, m = self.parts(B, self.d if mode == "forward" else 1)  # forward mode: d tangent runs per seed
        if mode == "forward" and getattr(loss, "chunk_size", 0) is None:
            loss = dataclasses.replace(loss, chunk_size=seed_chunk(m, forward_chunk(self.d, self.dtype)))

        def per(z, keys, p, x):
            from mfacjax.sim._xla_cpu import auto_chunk_size

            return per_seed_gradients(
                lambda v, k: loss.per_seed(constrain(unravel(v), p), k, x, checkpoint=ck),
                mode,
                auto_chunk_size(m, self.dtype),
            )(z, keys)

        c, dt = self._compile(("vg", K, mode, exact, m), per, z, self.keys(0)[:m], p0, self.xs(K))
        # jit, not ahead of time: the seed-doubling of a noisy step reduces 2B, 4B, … seeds
        reduce = jax.jit(functools.partial(reduced_gradient, reduce=loss.objective.reduce))
        t0 = time.perf_counter()
        J0, G0 = jnp.zeros((m,), self.dtype), jnp.zeros((m, self.d), self.dtype)
        jax.block_until_ready(reduce(jnp.zeros((B,), self.dtype), jnp.zeros((B, self.d), self.dtype)))
        if w > 1:  # the split and join of B seeds, compiled now (not in the budget)
            jax.block_until_ready((_seed_slices(self.keys(0), m=m), _join_reduce([(J0, G0)] * w, n=B, reduce=reduce)))
        dt += time.perf_counter() - t0

        def f(z, keys, p, x):
            n = keys.shape[0]
            if n == m:
                return reduce(*c(z, keys, p, x))
            from mfacjax.sim.montecarlo import host_map

            # split and join jitted: as eager ops (a dozen per call) they cost the benchmark's
            # 11 ms gradient 20 %
            outs = host_map(lambda k: c(z, k, p, x), _seed_slices(keys, m=m))
            return _join_reduce(outs, n=n, reduce=reduce)

        return f, dt

    def line_batch(self, n: int, K: int) -> tuple[Callable[[np.ndarray, Any], np.ndarray], float]:
        """``(f, compile_s)``: ``f(Z (n, d), keys) -> (costs (n,), Zp (n, d))``: the exact training
        loss of the candidates ``Z`` *projected* on the closed bounds (:func:`project`; ``Zp``)
        at horizon ``K``, candidates × seeds in one vmapped call (non-finite → inf)."""
        loss, unravel, base = self.loss, self.unravel, self.params

        def costs(Z, keys, p, x):
            def one(v):
                zp = project(unravel(v), base)
                return loss(constrain(zp, p), keys, x), ravel_pytree(zp)[0]
            return jax.vmap(one)(Z)

        w, m = self.parts(n, self.config.seeds)
        Z = jnp.zeros((m, self.d), self.dtype)
        c, dt = self._compile(("line", m, K), costs, Z, self.keys(0), self.params, self.xs(K))
        xs = self.xs(K)

        def f(Zh: np.ndarray, keys: Any) -> tuple[np.ndarray, np.ndarray]:
            out, zp = self._on_threads(lambda Zi: c(Zi, keys, self.params, xs), Zh, w, m)
            out = np.asarray(out, np.float64)
            return np.where(np.isfinite(out), out, np.inf), np.asarray(zp, np.float64)

        return f, dt

    def train_params_at(self, fraction: float) -> Any:
        """The params the gradient trains on at ``fraction`` ∈ [0, 1] of its budget."""
        return (
            self.params if self.train_params is None else self.train_params(self.params, min(max(fraction, 0.0), 1.0))
        )


@functools.partial(jax.jit, static_argnames=("m",))
def _seed_slices(keys: Any, *, m: int) -> list[Any]:
    """``keys`` (n,) as slices of ``m``, the last padded with copies of the last key (dropped by
    :func:`_join_reduce`)."""
    n = keys.shape[0]
    s = -(-n // m)
    kp = keys[jnp.minimum(jnp.arange(s * m), n - 1)]
    return [kp[i * m:(i + 1) * m] for i in range(s)]


@functools.partial(jax.jit, static_argnames=("n", "reduce"))
def _join_reduce(outs: list[tuple[Any, Any]], *, n: int, reduce: Callable[..., Any]) -> Any:
    """The per-seed ``(J, G)`` of the slices joined, the padding dropped, then ``reduce(J, G)``."""
    J = jnp.concatenate([o[0] for o in outs])[:n]
    G = jnp.concatenate([o[1] for o in outs])[:n]
    return reduce(J, G)


class _Clock:
    """The wall-clock of one method: started after its compilation; ``go(dt, reserve)`` says
    whether an iteration of ``dt`` seconds, followed by ``reserve`` seconds of validation, is
    expected to end within the budget (plus half an iteration)."""

    def __init__(self, budget: float | None) -> None:
        self.budget = budget
        self.t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def go(self, dt: float, reserve: float, deadline: float | None = None) -> bool:
        end = self.budget if deadline is None else deadline
        return end is None or self.elapsed + 0.5 * dt + reserve <= end


def _finish(
    eng: Engine,
    name: str,
    shortlist: list[np.ndarray],
    clock: _Clock,
    compile_s: float,
    iters: int,
    rollouts: int,
    trace: dict,
    history: dict,
    planned: dict,
    labels: Sequence[str] | None = None,
) -> MethodResult:
    val, _ = eng.validator()
    Z = np.stack(shortlist)
    v = val(Z)
    wall = clock.elapsed  # the search ends with its validation; what follows is reporting
    best = int(np.argmin(v))
    z = Z[best]
    stopped = "max_iters" if iters == eng.config.max_iters else "budget"
    return MethodResult(name, eng.params_of(z), z, eng.gains_of(z), float(v[best]), wall, compile_s, iters,
                        rollouts + Z.shape[0] * eng.config.validation_seeds, trace, history, stopped, planned,
                        name if labels is None else labels[best])


def _record(trace: dict, clock: _Clock, z: np.ndarray, label: str) -> None:
    trace["wall_s"].append(clock.elapsed)
    trace["z"].append(np.asarray(z, np.float64).tolist())
    trace["label"].append(label)


# ----------------------------------------------------------------------------- gradient
def _lr_of(base: float, frac: float) -> float:
    """Cosine decay from ``base`` to ``0.1 · base`` over ``frac`` ∈ [0, 1] of a segment's
    progress (:func:`progress`: its time or its iterations, the larger)."""
    f = min(max(frac, 0.0), 1.0)
    return base * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * f)))


def gradient(eng: Engine) -> MethodResult:
    """Gradient descent (see the module docstring): restarts on the first horizon, the best by
    validation warm-started on the longer ones."""
    cfg = eng.config
    if cfg.step_rule == "line":
        return _line_gradient(eng)
    mode = resolve_mode(cfg.grad_mode, eng.d)
    loss = eng.gradient_loss
    if mode == "forward" and getattr(loss, "chunk_size", 0) is None:
        loss = dataclasses.replace(loss, chunk_size=seed_chunk(cfg.seeds, forward_chunk(eng.d, eng.dtype)))
    opt = optax.chain(
        optax.clip_by_global_norm(cfg.clip_norm), optax.inject_hyperparams(optax.adam)(learning_rate=cfg.learning_rate)
    )
    base = eng.params

    def objective(zz, keys, p, x):
        return loss(constrain(zz, p), keys, x, checkpoint=CHECKPOINT_OF[mode])

    step_fn = gradient_step(opt, objective, mode, lambda zz: project(zz, base))
    z_tree = project(eng.unravel(jnp.asarray(eng.z0, eng.dtype)), base)
    with jax.numpy_dtype_promotion("standard"):
        state0 = opt.init(z_tree)
    compile_s = 0.0
    horizons = eng.horizons()
    updates = {}
    for K in horizons:
        updates[K], dt = eng._compile(
            ("grad", K), step_fn, z_tree, state0, eng.keys(0), eng.train_params_at(0.0), eng.xs(K)
        )
        compile_s += dt
    val, dt = eng.validator()
    compile_s += dt
    tv = eng.validation_time_s
    t0 = time.perf_counter()  # the host-side helpers' first calls compile small kernels: not in the budget
    with jax.numpy_dtype_promotion("standard"):
        jax.block_until_ready((opt.init(project(eng.unravel(jnp.asarray(eng.z0, eng.dtype)), base)), eng.keys(0)))
    starts = start_design(eng.z0, cfg.restarts, cfg.width, cfg.design, cfg.seed)
    compile_s += time.perf_counter() - t0

    plan = gradient_plan(cfg, horizons, tv)
    clock = _Clock(cfg.budget_s)
    trace = {"wall_s": [], "z": [], "label": []}
    hist: dict[str, list] = {"loss": [], "grad_norm": [], "horizon": [], "segment": [], "wall_s": [], "lr": []}
    t, rollouts = 0, 0
    ends: list[np.ndarray] = []

    def run_segment(z: np.ndarray, seg: Segment, lr: float) -> np.ndarray:
        nonlocal t, rollouts
        K, deadline, cap = seg.horizon, seg.end_s, seg.max_iters
        seg_start = clock.elapsed
        zt = project(eng.unravel(jnp.asarray(z, eng.dtype)), base)
        with jax.numpy_dtype_promotion("standard"):
            state = opt.init(zt)
        dt, n = 0.0, 0
        _record(trace, clock, np.asarray(ravel_pytree(zt)[0]), seg.label)
        # a wall-clock segment runs at least one step; an iteration share of 0 runs none
        while (cap is None or n < cap) and (n == 0 or clock.go(dt, 0.0, deadline)):
            span = None if deadline is None else deadline - seg_start
            rate = _lr_of(lr, progress(clock.elapsed - seg_start, span, n, cap))
            state[1].hyperparams["learning_rate"] = jnp.asarray(rate, state[1].hyperparams["learning_rate"].dtype)
            t0 = time.perf_counter()
            p = eng.train_params_at(progress(clock.elapsed, cfg.budget_s, t, cfg.max_iters))
            zt, state, value, gnorm = updates[K](zt, state, eng.keys(t), p, eng.xs(K))
            value, gnorm = float(value), float(gnorm)
            dt = time.perf_counter() - t0
            t, n, rollouts = t + 1, n + 1, rollouts + cfg.seeds
            for k, v in (
                ("loss", value),
                ("grad_norm", gnorm),
                ("horizon", K),
                ("segment", seg.label),
                ("wall_s", clock.elapsed),
                ("lr", rate),
            ):
                hist[k].append(v)
            _record(trace, clock, np.asarray(ravel_pytree(zt)[0]), seg.label)
        return np.asarray(ravel_pytree(zt)[0], np.float64)

    first = [g for g in plan if g.restart is not None]
    for g in first:
        ends.append(run_segment(starts[g.restart], g, cfg.learning_rate))
    if len(plan) > len(first):
        v = val(np.stack(ends))
        rollouts += len(ends) * cfg.validation_seeds
        z = ends[int(np.argmin(v))]
        for g in plan[len(first):]:
            z = run_segment(z, g, 0.5 * cfg.learning_rate)
        shortlist = [z, ends[int(np.argmin(v))]]
    else:
        shortlist = ends
    planned = {**_planned(cfg, 1, plan), "step_rule": "adam", "grad_mode": mode}
    return _finish(eng, "gradient", shortlist, clock, compile_s, t, rollouts, trace, hist, planned)


def line_alphas(center: float, n: int, ratio: float) -> np.ndarray:
    """The ``n`` step lengths of one line search, increasing: ``center · ratio^k`` for
    ``k = −max(n − 3, 0), …, n − 1 − max(n − 3, 0)`` (8 steps, ratio 2: ``center/32 … 4·center``):
    mostly shorter than the last accepted step ``center``, two longer (room to grow ×4 a step)."""
    k = np.arange(n) - max(n - 3, 0)
    return center * float(ratio) ** k


def line_choice(alphas: np.ndarray, costs: np.ndarray) -> tuple[int, float]:
    """``(i, α)``: the best of the line search's candidates ``[0, *alphas]`` by ``costs`` (n + 1,)
    (``i = 0``: the current point, no step) and the step taken: the vertex of the parabola in
    ``α`` through the best candidate and its two neighbours when it has both, the best is not
    higher than either and the vertex lies between them (exact on a quadratic; otherwise the best ``α``).
    The vertex is not evaluated: it lies between two evaluated steps, neither lower than the best.
    (``argmin`` takes the first of equal costs, so the left neighbour is strictly higher; a tie on
    the right puts the vertex at the midpoint, where a quadratic's minimum is.)"""
    a = np.concatenate([[0.0], np.asarray(alphas, np.float64)])
    c = np.asarray(costs, np.float64)
    i = int(np.argmin(np.where(np.isfinite(c), c, np.inf)))
    if i == 0 or not np.isfinite(c[i]):
        return 0, 0.0
    if i + 1 < a.size and np.isfinite(c[i - 1]) and np.isfinite(c[i + 1]) and c[i] <= c[i - 1] and c[i] <= c[i + 1]:
        x0, x1, x2 = a[i - 1], a[i], a[i + 1]
        f0, f1, f2 = c[i - 1], c[i], c[i + 1]
        num = (x1 - x0) ** 2 * (f1 - f2) - (x1 - x2) ** 2 * (f1 - f0)
        den = (x1 - x0) * (f1 - f2) - (x1 - x2) * (f1 - f0)
        if den != 0:
            v = x1 - 0.5 * num / den
            if x0 < v < x2 and math.isfinite(v):
                return i, float(v)
    return i, float(a[i])


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(np.dot(a, b) / (na * nb)) if na > 0 and nb > 0 else math.nan


def _surrogate_tau(p: Any) -> float | None:
    from mfacjax.tuning.surrogate import softness_leaves

    leaves = softness_leaves(p)
    return float(np.max(np.asarray(leaves[0]))) if leaves else None


def _line_gradient(eng: Engine, stop_at_noise: bool = False) -> MethodResult:
    """The gradient with the line-search step rule (``SearchConfig.step_rule = "line"``).

    Each iteration at the point ``z``, on the training keys of iteration ``t``:

    1. the gradient ``g`` of the gradient loss and its per-seed contributions ``C`` (B, d)
       (:meth:`Engine.gradient_fn`, mode ``grad_mode``, ``"auto"`` resolved by ``d``);
    2. the line search: ``z`` and ``project(z − α_i g/‖g‖)`` for the ``line_steps`` lengths
       ``α_i = α_c · line_ratio^k`` (:func:`line_alphas`, unconstrained units) evaluated on the
       exact training loss, candidates × the *same* seeds in one vmapped call
       (:meth:`Engine.line_batch`); the step taken is the best candidate, refined by the parabola
       through it and its neighbours (:func:`line_choice`); ``α_c`` becomes the step taken (no
       step: the shortest length tried);
    3. the noise-aware endgame: the per-gain signal-to-noise ratio ``SNR_j = |mean_i C_ij| /
       (std_i C_ij / √(mB))`` over the ``m·B`` seeds of the step (:func:`~mfacjax.tuning.gradients.snr`);
       while its median over the gains is below ``snr_min`` the seeds per step double
       (``m ← 2m``, at most ``max_seed_factor``): the ``m`` sub-batches are the keys
       ``train_keys(seed, t, m·B)`` in slices of ``B`` (the first one the iteration's common keys),
       each through the same compiled calls (no recompilation), their gradients averaged and the
       line search's costs averaged over them.

    Before the first step (on the clock, on the keys of iteration 0, at the initial gains): the
    cosine between the gradient each segment trains on (each curriculum horizon, the surrogate's
    ``train_params`` at the start) and the exact full-horizon gradient. A surrogate below
    ``min_alignment`` is refused (``ValueError``); a curriculum stage below it is dropped, recorded
    in ``planned["alignment"]``. Restarts and segments are those of :func:`gradient_plan` over the
    horizons kept. One iteration costs ``m·B`` seeds of the gradient plus ``m·B·(line_steps + 1)``
    forward rollouts.

    ``stop_at_noise`` (the gradient phase of :func:`handoff`): instead of doubling the seeds, a
    segment ends after the first step whose median SNR is below ``snr_min``; ``planned["handoff"]``
    records where each segment stopped and the last accepted step length.
    """
    cfg = eng.config
    mode = resolve_mode(cfg.grad_mode, eng.d)
    P = cfg.line_steps + 1
    B = cfg.seeds
    full = eng.K
    all_h = eng.horizons()
    surrogate = eng.train_params is not None or eng.gradient_loss is not eng.loss
    compile_s = 0.0
    grads, lines = {}, {}
    for K in all_h:
        grads[K], dt = eng.gradient_fn(K, mode)
        compile_s += dt
        lines[K], dt = eng.line_batch(P, K)
        compile_s += dt
    exact_full = grads[full]
    if surrogate:
        exact_full, dt = eng.gradient_fn(full, mode, exact=True)
        compile_s += dt
    val, dt = eng.validator()
    compile_s += dt
    tv = eng.validation_time_s
    t0 = time.perf_counter()  # the host-side helpers' first calls compile small kernels: not in the budget
    proj = jax.jit(lambda v: ravel_pytree(project(eng.unravel(v), eng.params))[0])

    def project_flat(z: np.ndarray) -> np.ndarray:
        return np.asarray(proj(jnp.asarray(z, eng.dtype)), np.float64)

    jax.block_until_ready((eng.keys(0), train_keys(cfg.seed, 0, 2 * B), project_flat(eng.z0)))
    starts = start_design(eng.z0, cfg.restarts, cfg.width, cfg.design, cfg.seed)
    compile_s += time.perf_counter() - t0

    clock = _Clock(cfg.budget_s)
    trace = {"wall_s": [], "z": [], "label": []}
    hist: dict[str, list] = {"loss": [], "grad_norm": [], "horizon": [], "segment": [], "wall_s": [], "alpha": [],
                             "line_index": [], "snr_median": [], "seeds": [], "rule": []}
    rollouts = 0
    z0 = jnp.asarray(eng.z0, eng.dtype)

    # -- alignment of what each segment trains on with the exact full-horizon gradient, at the start
    alignment: list[dict] = []
    horizons = list(all_h)
    if surrogate or len(all_h) > 1:
        k0 = eng.keys(0)
        ref = np.asarray(exact_full(z0, k0, eng.params, eng.xs(full))[1], np.float64)
        rollouts += B
        p0 = eng.train_params_at(0.0)
        for K in all_h:
            if K == full and not surrogate:
                continue
            c = _cosine(np.asarray(grads[K](z0, k0, p0, eng.xs(K))[1], np.float64), ref)
            rollouts += B
            keep = bool(c >= cfg.min_alignment)
            alignment.append({"horizon": K, "surrogate": surrogate, "cosine": c, "kept": keep})
            if K == full and not keep:
                tau = _surrogate_tau(p0)
                raise ValueError(
                    f"surrogate: the gradient of the training surrogate (tau = {tau if tau is not None else 'n/a'} at "
                    "the start) "
                    f"has cosine {c:.3f} with the exact gradient at the initial gains, below min_alignment = "
                    f"{cfg.min_alignment:g}: "
                    f"it points elsewhere; train on the exact loop (surrogate 0) or a smaller tau"
                )
            if not keep:
                horizons.remove(K)

    plan = gradient_plan(cfg, horizons, tv)
    t = 0
    factor = [1]
    noisy = [False]  # stop_at_noise: the current segment's gradient fell below snr_min

    def step_at(z: np.ndarray, K: int, center: float, label: str) -> tuple[np.ndarray, float]:
        nonlocal t, rollouts
        m = factor[0]
        keys_all = train_keys(cfg.seed, t, m * B) if m > 1 else eng.keys(t)
        p = eng.train_params_at(progress(clock.elapsed, cfg.budget_s, t, cfg.max_iters))
        x = eng.xs(K)
        zj = jnp.asarray(z, eng.dtype)
        parts = [grads[K](zj, keys_all[j * B:(j + 1) * B], p, x) for j in range(m)]
        value = float(np.mean([float(v) for v, _, _ in parts]))
        g = np.mean([np.asarray(gg, np.float64) for _, gg, _ in parts], axis=0)
        C = np.concatenate([np.asarray(cc, np.float64) for _, _, cc in parts])
        gnorm = float(np.linalg.norm(g))
        s = snr(C)
        med = math.nan if np.all(np.isnan(s)) else float(np.nanmedian(s))
        alphas = line_alphas(center, cfg.line_steps, cfg.line_ratio)
        if math.isfinite(gnorm) and gnorm > 0:
            direction = -g / gnorm
            Z = np.concatenate([z[None, :], z[None, :] + alphas[:, None] * direction[None, :]])
            res = [lines[K](Z, keys_all[j * B:(j + 1) * B]) for j in range(m)]
            costs = np.mean([r[0] for r in res], axis=0)
            i, a = line_choice(alphas, costs)
            if i == 0:
                z_new, center = z, float(alphas[0])
            elif a == alphas[i - 1]:
                z_new, center = res[0][1][i], a
            else:
                # the refined step, projected as the candidates are
                z_new = project_flat(z + a * direction)
                center = a
            rollouts += m * B * P
        else:
            i, a, z_new = 0, 0.0, z
        rollouts += m * B
        t += 1
        for k, v in (
            ("loss", value),
            ("grad_norm", gnorm),
            ("horizon", K),
            ("segment", label),
            ("wall_s", clock.elapsed),
            ("alpha", a),
            ("line_index", i),
            ("snr_median", med),
            ("seeds", m * B),
            ("rule", "line"),
        ):
            hist[k].append(v)
        if math.isfinite(med) and med < cfg.snr_min:
            if stop_at_noise:
                noisy[0] = True
            elif factor[0] < cfg.max_seed_factor:
                factor[0] = min(2 * factor[0], cfg.max_seed_factor)
        return z_new, center

    def run_segment(z: np.ndarray, seg: Segment, center: float) -> tuple[np.ndarray, float]:
        deadline, cap = seg.end_s, seg.max_iters
        z = project_flat(z)
        dt, n = 0.0, 0
        noisy[0] = False
        _record(trace, clock, z, seg.label)
        while (cap is None or n < cap) and (n == 0 or clock.go(dt, 0.0, deadline)) and not noisy[0]:
            t1 = time.perf_counter()
            z, center = step_at(z, seg.horizon, center, seg.label)
            dt = time.perf_counter() - t1
            n += 1
            _record(trace, clock, z, seg.label)
        stops.append({"segment": seg.label, "steps": n, "noise": noisy[0], "at_s": clock.elapsed})
        return z, center

    stops: list[dict] = []
    first = [g for g in plan if g.restart is not None]
    ends: list[np.ndarray] = []
    labels: list[str] = []
    centers: list[float] = []
    for g in first:
        zend, c = run_segment(starts[g.restart], g, cfg.line_start)
        ends.append(zend)
        centers.append(c)
        labels.append(f"line search, {g.label}")
    if len(plan) > len(first):
        v = val(np.stack(ends))
        rollouts += len(ends) * cfg.validation_seeds
        b = int(np.argmin(v))
        z, c = ends[b], centers[b]
        for g in plan[len(first):]:
            z, c = run_segment(z, g, c)
        shortlist, labels = [z, ends[b]], [f"line search, {plan[-1].label}", labels[b]]
        last_step = c
    else:
        shortlist = ends
        last_step = float(np.median(centers))
    planned = {**_planned(cfg, P, plan), "step_rule": "line", "grad_mode": mode, "alignment": alignment,
               "seeds_per_iteration_final": factor[0] * B,
               "line_search": {"steps": cfg.line_steps, "ratio": cfg.line_ratio, "start": cfg.line_start},
               "endgame": {"snr_min": cfg.snr_min, "max_seed_factor": cfg.max_seed_factor}}
    if stop_at_noise:
        planned["handoff"] = {"segments": stops, "last_step": last_step}
    return _finish(eng, "gradient", shortlist, clock, compile_s, t, rollouts, trace, hist, planned, labels)


# ----------------------------------------------------------------------------- black box
def _popsize(eng: Engine) -> int:
    return eng.config.popsize or 4 + int(3 * math.log(eng.d))


def _black_box(
    eng: Engine,
    name: str,
    propose: Callable[[int], np.ndarray],
    observe: Callable[[np.ndarray, np.ndarray], np.ndarray],
    compile_extra: float = 0.0,
) -> MethodResult:
    """The loop shared by random search and CMA-ES: ``propose(t) -> Z (P, d)``, evaluated on the
    keys of iteration ``t``; ``observe(Z, costs) -> (m, d)``: the points it adds to its shortlist
    (the last is its incumbent)."""
    cfg = eng.config
    P = _popsize(eng)
    f, c1 = eng.batch(P, eng.K)
    val, c2 = eng.validator()
    t0 = time.perf_counter()
    jax.block_until_ready(eng.keys(0))
    compile_extra += time.perf_counter() - t0
    clock = _Clock(cfg.budget_s)
    tv = eng.validation_time_s
    trace = {"wall_s": [], "z": [], "label": []}
    hist: dict[str, list] = {"loss": [], "horizon": [], "wall_s": []}
    incumbents: list[np.ndarray] = [eng.z0]
    _record(trace, clock, eng.z0, "start")
    t, dt = 0, 0.0
    while (cfg.max_iters is None or t < cfg.max_iters) and (t == 0 or clock.go(dt, tv)):
        t0 = time.perf_counter()
        Z = propose(t)
        costs = f(Z, eng.keys(t))
        for inc in observe(Z, costs):
            if not any(np.array_equal(inc, x) for x in incumbents[-cfg.shortlist:]):
                incumbents.append(inc)
        dt = time.perf_counter() - t0
        t += 1
        hist["loss"].append(float(np.min(costs)))
        hist["horizon"].append(eng.K)
        hist["wall_s"].append(clock.elapsed)
        _record(trace, clock, incumbents[-1], f"iteration {t}")
    planned = _planned(cfg, P, [Segment("population batches", eng.K, None, cfg.budget_s, cfg.max_iters)])
    return _finish(
        eng,
        name,
        incumbents[-cfg.shortlist :],
        clock,
        compile_extra + c1 + c2,
        t,
        t * P * cfg.seeds,
        trace,
        hist,
        planned,
    )


def random(eng: Engine) -> MethodResult:
    """Random search with common random numbers: the incumbent and ``popsize − 1`` uniform draws
    in ``z₀ ± width`` each iteration, on that iteration's keys; the lowest is the new incumbent."""
    cfg = eng.config
    P = _popsize(eng)
    rng = np.random.default_rng(cfg.seed)
    inc = [eng.z0]

    def propose(t: int) -> np.ndarray:
        draws = eng.z0[None, :] + rng.uniform(-cfg.width, cfg.width, size=(P - 1, eng.d))
        return np.concatenate([inc[0][None, :], draws])

    def observe(Z: np.ndarray, costs: np.ndarray) -> np.ndarray:
        inc[0] = Z[int(np.argmin(costs))]
        return inc[0][None, :]

    return _black_box(eng, "random", propose, observe)


def cmaes(eng: Engine) -> MethodResult:
    """CMA-ES (pycma): mean ``z₀``, step ``sigma0``, population ``popsize``, in the box
    ``z₀ ± CMA_BOX``; the candidates projected on the closed bounds before evaluation, the
    unprojected ones told with the cost of their projection; the shortlist gets each
    generation's best candidate and the distribution's mean (the incumbent)."""
    cma = require_cma()
    cfg = eng.config
    P = _popsize(eng)
    # a box z0 ± BOX: far out, the maps of half-open ranges saturate (softplus, tanh) and a gain
    # reaches its open bound in float32 (μ = 0: a division by zero), where the cost is flat and
    # CMA-ES's mean would drift without bound
    lo, hi = (eng.z0 - CMA_BOX).tolist(), (eng.z0 + CMA_BOX).tolist()
    es = cma.CMAEvolutionStrategy(eng.z0.tolist(), cfg.sigma0, {"popsize": P, "seed": cfg.seed + 1, "verbose": -9,
                                                                "bounds": [lo, hi]})
    asked: list[np.ndarray] = []

    def propose(t: int) -> np.ndarray:
        asked[:] = [np.asarray(es.ask(), np.float64)]
        return asked[0]

    def observe(Z: np.ndarray, costs: np.ndarray) -> np.ndarray:
        worst = float(np.max(costs[np.isfinite(costs)])) if np.isfinite(costs).any() else 1.0
        es.tell(list(asked[0]), np.where(np.isfinite(costs), costs, 2.0 * abs(worst) + 1.0).tolist())
        mean = np.clip(np.asarray(es.mean, np.float64), lo, hi)
        return np.stack([Z[int(np.argmin(costs))], mean])

    return _black_box(eng, "cmaes", propose, observe)


def _with(eng: Engine, config: SearchConfig, z0: np.ndarray | None = None) -> Engine:
    """A view of ``eng`` with another configuration (and start ``z0``) sharing its compiled
    programs, inputs and validation set (the seeds of a view are those of ``eng``)."""
    view = copy.copy(eng)
    view.config = config
    if z0 is not None:
        view.z0 = np.asarray(z0, np.float64).copy()
    return view


def _offset(trace: dict, dt: float, prefix: str) -> dict:
    return {"wall_s": [w + dt for w in trace["wall_s"]], "z": list(trace["z"]),
            "label": [f"{prefix}{lab}" for lab in trace["label"]]}


def handoff(eng: Engine) -> MethodResult:
    """The gradient while its signal dominates, then CMA-ES from where it stopped.

    Phase 1: the line-search gradient (:func:`_line_gradient`, its restarts and step rule) with
    at most ``handoff_share`` of the budget (and of ``max_iters``), each segment ending at the
    first step whose median per-gain SNR is below ``snr_min`` (there the seed growth of
    :func:`gradient` would start: the remaining error is noise the gradient resolves only with
    many more seeds). Phase 2: CMA-ES (:func:`cmaes`) with the rest of the budget, its mean at the
    gradient's chosen point and its initial step ``σ₀ = min(sigma0, max(handoff_sigma, α))``,
    α the last accepted line-search step (unconstrained units). Both phases choose on the same
    validation seeds and the lower choice is returned: never worse on validation than phase 1's.
    The two phases share one clock (CMA-ES's compilation, if any, excluded like every method's);
    ``trace`` and ``history`` are the phases' in order, ``planned["handoff"]`` says where the
    gradient stopped and with what step.
    """
    cfg = eng.config
    share = cfg.handoff_share
    g_iters = None if cfg.max_iters is None else max(1, math.ceil(share * cfg.max_iters))
    g_cfg = dataclasses.replace(cfg, budget_s=None if cfg.budget_s is None else share * cfg.budget_s,
                                max_iters=g_iters)
    g = _line_gradient(_with(eng, g_cfg), stop_at_noise=True)
    info = dict(g.planned.get("handoff", {}))
    left_s = None if cfg.budget_s is None else cfg.budget_s - g.wall_s
    left_it = None if cfg.max_iters is None else cfg.max_iters - g.iterations
    if (left_s is not None and left_s <= 0) or (left_it is not None and left_it <= 0):
        planned = {**g.planned, "handoff": {**info, "cmaes": None}}
        return g._replace(name="handoff", planned=planned, chosen_by=f"gradient phase: {g.chosen_by}")
    sigma = float(min(cfg.sigma0, max(cfg.handoff_sigma, info.get("last_step", cfg.handoff_sigma))))
    c_cfg = dataclasses.replace(cfg, budget_s=left_s, max_iters=left_it, sigma0=sigma)
    c = cmaes(_with(eng, c_cfg, z0=g.z))
    trace = {k: list(g.trace[k]) + _offset(c.trace, g.wall_s, "cmaes ")[k] for k in g.trace}
    keys = list(dict.fromkeys([*g.history, *c.history]))
    n_g, n_c = len(g.history.get("loss", ())), len(c.history.get("loss", ()))
    history = {}
    for k in keys:
        a = list(g.history.get(k, [None] * n_g))
        b = list(c.history.get(k, [None] * n_c))
        if k == "wall_s":
            b = [w + g.wall_s for w in b]
        history[k] = a + b
    history["phase"] = ["gradient"] * n_g + ["cmaes"] * n_c
    planned = {**g.planned, "budget_s": cfg.budget_s, "max_iters": cfg.max_iters,
               "handoff": {**info, "gradient_wall_s": g.wall_s, "gradient_iterations": g.iterations,
                           "cmaes": {"sigma0": sigma, "budget_s": left_s, "max_iters": left_it,
                                     "popsize": c.planned.get("candidates_per_iteration")}}}
    # both phases chose on the same validation seeds: the lower of their choices (ties: phase 1)
    best = g if g.validation_cost <= c.validation_cost else c
    chosen = f"gradient phase: {g.chosen_by}" if best is g else f"cmaes phase: {c.chosen_by}"
    iters = g.iterations + c.iterations
    stopped = "max_iters" if cfg.max_iters is not None and iters >= cfg.max_iters else "budget"
    return MethodResult("handoff", best.params, best.z, best.gains, best.validation_cost, g.wall_s + c.wall_s,
                        g.compile_s + c.compile_s, iters, g.rollouts + c.rollouts, trace, history, stopped,
                        planned, chosen)


class Method(NamedTuple):
    """One entry of the tuning-method table :data:`TABLE`: ``name`` (the ``--method`` value and
    the key of ``tune.json``'s ``methods``), ``run`` (``Engine -> MethodResult``), ``color`` (a
    matplotlib colour of its curves), ``default`` (run when no ``--method`` is given) and
    ``requires`` (``() -> None``, raising ``ImportError`` with the install hint when an optional
    dependency is missing; ``None``: nothing optional)."""

    name: str
    run: Callable[[Engine], MethodResult]
    color: str
    default: bool = True
    requires: Callable[[], Any] | None = None


#: the tuning methods, in the order a study runs them. Adding a method: one function
#: ``Engine -> MethodResult`` and one entry here (CLI choices, defaults and colours follow).
TABLE: tuple[Method, ...] = (
    Method("gradient", gradient, "C3"),
    Method("random", random, "C2"),
    Method("cmaes", cmaes, "C1", requires=require_cma),
    Method("handoff", handoff, "C4", default=False, requires=require_cma),
)
#: the method names (``--method`` choices)
METHODS: tuple[str, ...] = tuple(m.name for m in TABLE)
#: what ``mfacjax tune`` runs without ``--method``
DEFAULT_METHODS: tuple[str, ...] = tuple(m.name for m in TABLE if m.default)
#: name → runner (kept for callers of the former dict)
RUNNERS: dict[str, Callable[[Engine], MethodResult]] = {m.name: m.run for m in TABLE}
#: name → colour of its curves (:mod:`mfacjax.figures.tuning`)
COLORS: dict[str, str] = {m.name: m.color for m in TABLE}


def method(name: str) -> Method:
    """The table entry ``name``; ``ValueError`` naming the allowed values otherwise."""
    for m in TABLE:
        if m.name == name:
            return m
    raise ValueError(f"method must be one of {METHODS}, got {name!r}")


def check_available(methods: Sequence[str]) -> None:
    """Each method of ``methods`` exists and its optional dependencies are installed
    (``ValueError`` / ``ImportError`` naming what is missing)."""
    for name in methods:
        m = method(name)
        if m.requires is not None:
            m.requires()


def run_methods(
    eng: Engine, methods: Sequence[str], report: Callable[[str], None] | None = None
) -> dict[str, MethodResult]:
    """Each method of ``methods`` on ``eng``, one after the other, each with the full budget;
    ``report(line)`` after each (e.g. ``print``)."""
    check_available(methods)
    out = {}
    for m in methods:
        r = out[m] = method(m).run(eng)
        if report is not None:
            budget = budget_text(eng.config.budget_s, eng.config.max_iters)
            report(f"{m}: validation cost {r.validation_cost:.5g} after {r.iterations} iterations, {r.wall_s:.1f} s "
                   f"(budget {budget}; +{r.compile_s:.1f} s compilation), stopped by {r.stopped}")
    return out


# ----------------------------------------------------------------------------- counted in candidates
class SearchResult(NamedTuple):
    params: Any           # the best candidate (constrained)
    z: dict
    costs: np.ndarray     # training cost of every candidate, (n,) (candidate 0: the initial gains)
    best_so_far: np.ndarray  # running minimum, (n,)
    gains: dict           # path name -> value of every candidate, (n, ...)


def random_search(
    loss: Any,
    params: Any,
    xs: Any,
    gains: Sequence[Any],
    *,
    budget: int,
    seeds: int,
    seed: int = 0,
    width: float = 2.0,
    batch: int = 8,
) -> SearchResult:
    """Random search over the same space as the gradient tuner: ``budget`` candidates ``z =
    z₀ + U(−width, width)`` per gain in the unconstrained coordinates (so each lies in its declared
    range; candidate 0 is ``z₀``), each a forward Monte Carlo rollout on the same fixed ``seeds``
    training keys (common random numbers: the keys of training step 0). ``budget`` is counted in
    forward rollouts of ``seeds`` seeds; give it the gradient run's cost in the same unit.
    Candidates are evaluated ``batch`` at a time (one vmapped call)."""
    check_int("budget", budget, 1)
    check_int("seeds", seeds, 1)
    check_int("batch", batch, 1)
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"width must be a finite number > 0, got {width!r}")
    z0 = unconstrain(params, gains)
    names = list(z0)
    flat0, unravel = ravel_pytree(z0)
    rng = np.random.default_rng(seed)
    cand = np.asarray(flat0)[None, :] + rng.uniform(-width, width, size=(budget, flat0.shape[0])).astype(
        np.asarray(flat0).dtype
    )
    cand[0] = np.asarray(flat0)
    keys = train_keys(seed, 0, seeds, fresh=False)

    @jax.jit
    def costs_of(zs, p, x):
        return jax.vmap(lambda v: loss(constrain(unravel(v), p), keys, x))(zs)

    pad = (-budget) % batch
    allz = np.concatenate([cand, np.repeat(cand[-1:], pad, axis=0)]) if pad else cand
    out = [np.asarray(costs_of(jnp.asarray(allz[i:i + batch]), params, xs)) for i in range(0, allz.shape[0], batch)]
    costs = np.concatenate(out)[:budget]
    costs = np.where(np.isfinite(costs), costs, np.inf)
    best = int(np.argmin(costs))
    zb = unravel(jnp.asarray(cand[best]))
    per = [gains_of(constrain(unravel(jnp.asarray(c)), params), names) for c in cand]
    return SearchResult(params=constrain(zb, params), z=zb, costs=costs, best_so_far=np.minimum.accumulate(costs),
                        gains={nm: np.asarray([g[nm] for g in per]) for nm in names})
