"""Closed loops, rollouts over time, batches over seeds, and trials over iterations.

Layering (after diffrax: terms, solvers and the loop are separate):

* components (plant, controller, observer, environment) are pure ``init``/``step`` pairs;
* :class:`ClosedLoop` composes them into one pure ``init``/``step`` in the causal order of SPEC §4
  and §6, and flags divergence per run;
* :func:`rollout` scans a closed-loop step over time (``jax.lax.scan``) and optionally records
  trajectories or only streaming metrics;
* :func:`simulate` vmaps a rollout over Monte Carlo seeds (optionally in chunks) under ``jit``;
* :func:`run_trials` adds the iteration axis of the IESO (SPEC §4): an outer scan over trials
  carrying the learned feedforward ``f_ff``.

Everything static (windows, variants, which disturbance, horizon, record mode) lives in hashable
frozen dataclasses or Python values; everything numeric (gains, ω0, γ, noise levels, bounds) is a
traced leaf, so new values never recompile and ``jax.grad`` reaches them.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import metrics as M
from mfacjax._validate import check_int, check_interval
from mfacjax.angles import wrap_pi
from mfacjax.controllers.mfac import MFAC, MFACInputs, MFACParams, MFACState
from mfacjax.environment import Environment, EnvParams, EnvState
from mfacjax.estimators import dot_last
from mfacjax.observers import ESO, ObserverInputs, ObserverParams, ObserverState, learn_feedforward
from mfacjax.plants.benchmarks import PlantInputs, PlantState

RECORD_MODES = ("full", "metrics")


class LoopParams(NamedTuple):
    """All traced parameters of a closed loop. ``observer`` is ``None`` without observer.

    y_bound: a run is flagged diverged when ``|y| > y_bound`` or any signal is non-finite.
    T:       sample period [s], scales IAE/ISE.
    """

    plant: Any
    controller: MFACParams
    observer: ObserverParams | None
    env: EnvParams
    y_bound: Array
    T: Array


class LoopState(NamedTuple):
    plant: PlantState
    controller: MFACState
    observer: ObserverState | None
    env: EnvState
    acc: Array          # streaming metrics accumulator, see mfacjax.metrics
    diverged: Array     # bool (): the run left the valid region at step k_diverged
    k_diverged: Array   # int32 (): first step whose output was invalid (K if never)


class LoopInputs(NamedTuple):
    """Per-step inputs from the scan: step index ``k``, ``y*(k+1)``, feedforward ``f_ff(k)``."""

    k: Array
    y_ref_next: Array
    f_ff: Array


class LoopOutputs(NamedTuple):
    """Recorded per step ``k`` (shapes () unless stated)."""

    y: Array       # true output y(k)
    y_meas: Array  # measured output y(k) + v(k)
    u: Array       # applied input u(k)
    phi: Array     # PG estimate φ̂(k), (L,)
    dhat: Array    # disturbance estimate d̂(k) (0 without observer)
    d: Array       # true additive disturbance d(k)
    f_hat: Array   # observer's f̂(k) (0 without observer)


@dataclasses.dataclass(frozen=True)
class ClosedLoop:
    """A SISO MFAC loop: plant + controller (+ observer) in an environment.

    Without observer this is the classic MFAC (``d̂ ≡ 0``, SPEC §2); with ``observer=ieso()`` it is
    IESO-MFAC. Several such loops are composed for the AUV by stacking loop states along a leading
    axis and ``vmap``-ing :meth:`MFAC.step` (same windows) inside a larger step.
    """

    plant: Any
    controller: MFAC
    observer: ESO | None = None
    env: Environment = Environment()

    def params(
        self,
        controller: MFACParams,
        plant: Any = None,
        observer: ObserverParams | None = None,
        env: EnvParams | None = None,
        *,
        y_bound: float = 1e3,
        T: float | None = None,
    ) -> LoopParams:
        """Bundle component parameters; defaults are each component's own defaults."""
        dt = controller.rho.dtype
        if self.observer is not None and observer is None:
            observer = self.observer.params(dtype=dt)
        if self.observer is None and observer is not None:
            raise ValueError("observer params given, but the loop has observer=None")
        check_interval("y_bound", y_bound, 0.0)
        if T is None:
            T = observer.T if observer is not None else 1.0
        return LoopParams(
            plant=self.plant.params(dtype=dt) if plant is None else plant,
            controller=controller,
            observer=observer,
            env=self.env.params(dtype=dt) if env is None else env,
            y_bound=jnp.asarray(y_bound, dt),
            T=jnp.asarray(T, dt),
        )

    def init(self, params: LoopParams, key: Array) -> LoopState:
        dt = params.controller.rho.dtype
        plant = self.plant.init(params.plant)
        y0 = self.plant.output(plant)
        obs = None if self.observer is None else self.observer.init(params.observer, y0)
        return LoopState(
            plant=plant,
            controller=self.controller.init(params.controller, y_prev=y0),
            observer=obs,
            env=self.env.init(params.env, key),
            acc=M.init(dt),
            diverged=jnp.zeros((), bool),
            k_diverged=jnp.full((), jnp.iinfo(jnp.int32).max, jnp.int32),
        )

    def step(self, params: LoopParams, state: LoopState, inputs: LoopInputs) -> tuple[LoopState, LoopOutputs]:
        """One sample ``k``: measure → d̂(k) → PG update and law → limits → observer → plant."""
        k, y_ref_next, f_ff = inputs
        env, dist = self.env.step(params.env, state.env, k)
        y = self.plant.output(state.plant)
        y_meas = y + dist.v
        zero = jnp.zeros_like(y)
        if self.observer is None:
            dhat, obs, f_hat = zero, None, zero
        else:
            dhat = self.observer.estimate(params.observer, state.observer, f_ff)
        ctrl, c = self.controller.step(params.controller, state.controller, MFACInputs(y_meas, y_ref_next, dhat))
        if self.observer is not None:
            obs_in = ObserverInputs(
                y=y_meas,
                pg_increment=dot_last(c.phi, c.dH),
                du=c.dH[self.controller.pivot],
                f_ff=f_ff,
            )
            obs, o = self.observer.step(params.observer, state.observer, obs_in)
            f_hat = o.f_hat
        plant, y_next = self.plant.step(params.plant, state.plant, PlantInputs(c.u, k, dist.d))

        err = y_ref_next - y_next
        if self.controller.wrap_angle:
            err = wrap_pi(err)
        bad = ~jnp.isfinite(y_next) | (jnp.abs(y_next) > params.y_bound) | ~jnp.isfinite(c.u)
        diverged = state.diverged | bad
        du = c.dH[self.controller.pivot]
        acc = M.accumulate(state.acc, err, du, ~diverged)[..., :]
        new = LoopState(
            plant=plant,
            controller=ctrl,
            observer=obs,
            env=env,
            acc=acc.reshape(state.acc.shape),
            diverged=diverged,
            k_diverged=jnp.where(bad & ~state.diverged, k + 1, state.k_diverged).astype(jnp.int32),
        )
        # Once diverged, the dynamic state is frozen at its last valid value: outputs stay finite
        # and the flag (with k_diverged) carries the information instead of NaN or inf.
        keep = (state.plant, state.controller, state.observer, state.env)
        frozen = jax.tree.map(lambda old, nw: _select(diverged, old, nw), keep, (plant, ctrl, obs, env))
        new = new._replace(plant=frozen[0], controller=frozen[1], observer=frozen[2], env=frozen[3])
        out = LoopOutputs(y=y, y_meas=y_meas, u=c.u, phi=c.phi, dhat=dhat, d=dist.d, f_hat=f_hat)
        return new, out


def _select(pred: Array, old: Array, new: Array) -> Array:
    """``jnp.where(pred, old, new)`` for a per-run state leaf; small vector leaves element by
    element, so that the select fuses with the split carry of :func:`rollout` (same values)."""
    if not _splittable(new):
        return jnp.where(pred, old, new)
    o, n = old.reshape(-1), new.reshape(-1)
    return jnp.stack([jnp.where(pred, o[i], n[i]) for i in range(n.size)]).reshape(new.shape)


class Rollout(NamedTuple):
    """Result of one run over ``K`` steps (leading batch axes added by :func:`simulate`).

    traj:       :class:`LoopOutputs` with time axis of length K (``None`` for ``record="metrics"``).
    y_final:    ``y(K)``; the full output record is ``y(0…K)`` = ``concat(traj.y, y_final)``.
    final:      the :class:`LoopState` after step K−1.
    metrics:    dict of :data:`mfacjax.metrics.METRIC_NAMES`, over the valid samples ``e(1…K)``.
    diverged:   bool, per run.
    k_diverged: first invalid step (``int32`` max if never).
    """

    traj: LoopOutputs | None
    y_final: Array
    final: LoopState
    metrics: dict
    diverged: Array
    k_diverged: Array

    def y_full(self) -> Array:
        """``y(0…K)``, shape (..., K+1)."""
        return jnp.concatenate([self.traj.y, self.y_final[..., None]], axis=-1)


# Largest per-run state leaf that the scan carries split into scalars (see _split_carry).
_SPLIT_MAX = 64


def _splittable(x: Array) -> bool:
    return x.ndim >= 1 and x.size <= _SPLIT_MAX and not jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _split_carry(state):
    """Carry layout of the time scan: every small vector leaf of the per-run state (``φ̂``, ``ΔH``,
    ``[y, u, d̂]``, the metrics accumulator, plant and observer states) becomes a tuple of scalars.

    Under ``vmap`` each scalar is one contiguous array of shape (B,) (struct of arrays, batch axis
    minor) instead of an array of shape (B, n) with the short axis minor. The step itself is
    unchanged: :func:`_join_carry` restacks the vectors at the top of the body and XLA folds every
    ``slice(concatenate(…))`` away, so one step compiles to a few element-wise loops over the
    batch. Pure data movement: results are bit-identical to carrying the vectors.
    """
    leaves, treedef = jax.tree.flatten(state)
    parts = [tuple(x.reshape(-1)[i] for i in range(x.size)) if _splittable(x) else x for x in leaves]
    shapes = [x.shape if _splittable(x) else None for x in leaves]
    return parts, (treedef, shapes)


def _join_carry(parts, layout):
    treedef, shapes = layout
    leaves = [x if shp is None else jnp.stack(x).reshape(shp) for x, shp in zip(parts, shapes)]
    return jax.tree.unflatten(treedef, leaves)


def _rollout(
    loop: ClosedLoop,
    params: LoopParams,
    key: Array,
    y_ref: Array,
    f_ff: Array | None,
    record: str,
    checkpoint: bool,
    unroll: int,
) -> Rollout:
    K = y_ref.shape[-1] - 1
    if K < 0:
        raise ValueError(f"steps K = len(y_ref) - 1 must be an integer >= 0, got y_ref of shape {y_ref.shape}")
    dt = params.controller.rho.dtype
    xs = LoopInputs(
        k=jnp.arange(K, dtype=jnp.int32),
        y_ref_next=jnp.asarray(y_ref[1:], dt),
        f_ff=jnp.zeros((K,), dt) if f_ff is None else jnp.asarray(f_ff, dt),
    )
    step = jax.checkpoint(loop.step) if checkpoint else loop.step
    carry0, layout = _split_carry(loop.init(params, key))

    def body(carry, x):
        state, out = step(params, _join_carry(carry, layout), x)
        return _split_carry(state)[0], (out if record == "full" else None)

    carry, traj = jax.lax.scan(body, carry0, xs, unroll=unroll)
    final = _join_carry(carry, layout)
    return Rollout(
        traj=traj,
        y_final=loop.plant.output(final.plant),
        final=final,
        metrics=M.summarize(final.acc, params.T),
        diverged=final.diverged,
        k_diverged=final.k_diverged,
    )


def rollout(
    loop: ClosedLoop,
    params: LoopParams,
    key: Array,
    y_ref: Array,
    *,
    f_ff: Array | None = None,
    record: str = "full",
    checkpoint: bool = False,
    unroll: int = 1,
) -> Rollout:
    """One run over the horizon ``K = len(y_ref) − 1`` (not jitted; see :func:`simulate`).

    Args:
      loop: the closed loop (static).
      params: its traced parameters.
      key: typed PRNG key of this run (``jax.random.key``).
      y_ref: reference ``y*(0…K)``, shape (K+1,); step ``k`` receives ``y*(k+1)`` (SPEC §6).
      f_ff: feedforward disturbance-rate profile ``f_ff(0…K−1)``, shape (K,) (SPEC §4).
      record: ``"full"`` records :class:`LoopOutputs` per step; ``"metrics"`` keeps only the
        streaming metrics (memory independent of K).
      checkpoint: wrap the step in ``jax.checkpoint`` (reverse mode stores only the carry).
      unroll: ``lax.scan`` unroll factor (static).
    """
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")
    return _rollout(loop, params, key, y_ref, f_ff, record, checkpoint, unroll)


def seed_keys(seed: int, n: int) -> Array:
    """``n`` independent typed keys; key ``i`` depends only on ``(seed, i)``, not on ``n``."""
    check_int("seeds", n, 1)
    check_int("seed", seed, 0)
    base = jax.random.key(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n, dtype=jnp.uint32))


@functools.partial(jax.jit, static_argnames=("loop", "record", "checkpoint", "unroll", "chunk_size", "params_axis"))
def simulate(
    loop: ClosedLoop,
    params: LoopParams,
    keys: Array,
    y_ref: Array,
    f_ff: Array | None = None,
    *,
    record: str = "full",
    checkpoint: bool = False,
    unroll: int = 1,
    chunk_size: int | None = None,
    params_axis: int | None = None,
) -> Rollout:
    """Monte Carlo batch: :func:`rollout` vmapped over ``keys`` (shape (B,)), jitted.

    ``params_axis=0`` batches the parameters too (one gain set per key, e.g. a sweep).
    ``f_ff`` may be shared, shape (K,), or per run, shape (B, K).
    ``chunk_size`` runs the batch as ``B / chunk_size`` sequential chunks (``lax.map``) of
    ``chunk_size`` vmapped runs, bounding the working set for very large ``B``; ``B`` must be a
    multiple of it. Results are identical to the unchunked batch.
    """
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")
    B = keys.shape[0]
    ff_axis = None if (f_ff is None or f_ff.ndim == 1) else 0

    def one(p, key, ff):
        return _rollout(loop, p, key, y_ref, ff, record, checkpoint, unroll)

    batched = jax.vmap(one, in_axes=(params_axis, 0, ff_axis))
    if chunk_size is None or chunk_size >= B:
        return batched(params, keys, f_ff)
    if B % chunk_size:
        raise ValueError(f"number of seeds ({B}) must be a multiple of chunk_size ({chunk_size})")
    n = B // chunk_size

    def split(x, axis):
        return x if axis is None else x.reshape((n, chunk_size) + x.shape[1:])

    # Only the batched operands are scanned over; shared ones are closed over.
    p_c = jax.tree.map(lambda x: split(x, params_axis), params) if params_axis is not None else None
    ff_c = split(f_ff, ff_axis) if ff_axis is not None else None

    def chunk(a):
        p_i, keys_i, ff_i = a
        return batched(params if p_i is None else p_i, keys_i, f_ff if ff_i is None else ff_i)

    out = jax.lax.map(chunk, (p_c, split(keys, 0), ff_c))
    return jax.tree.map(lambda x: x.reshape((B,) + x.shape[2:]), out)


class Trials(NamedTuple):
    """Result of :func:`run_trials` for one seed (leading batch axis added under ``vmap``).

    metrics:    dict of per-trial metrics, each shape (J,).
    diverged:   per-trial flags, shape (J,).
    last:       the :class:`Rollout` of the last trial (full trajectory).
    f_ff:       feedforward profile learned after the last trial, shape (K,).
    traj:       per-trial trajectories (J, K, …) when ``keep="all"``, else ``None``.
    """

    metrics: dict
    diverged: Array
    last: Rollout
    f_ff: Array
    traj: LoopOutputs | None


def _run_trials(loop, params, key, y_ref, n_trials, carry_pg, keep, checkpoint, lead, q_window):
    K = y_ref.shape[-1] - 1
    dt = params.controller.rho.dtype
    gamma = params.observer.gamma if params.observer is not None else jnp.zeros((), dt)

    def trial(carry, j):
        f_ff, phi1 = carry
        p = params._replace(controller=params.controller._replace(pg=params.controller.pg._replace(phi1=phi1)))
        r = _rollout(loop, p, jax.random.fold_in(key, j), y_ref, f_ff, "full", checkpoint, 1)
        # SPEC §4 iteration axis, with phase lead and Q-filter (see learn_feedforward).
        f_next = learn_feedforward(f_ff, r.traj.f_hat, gamma, lead=lead, q_window=q_window)
        # Carrying the PG means the next trial's initial and reset value φ̂(1) is this trial's
        # final estimate (the reset rule fires at k = 0, where ΔH(−1) = 0).
        phi_next = r.final.controller.phi if carry_pg else phi1
        out = (r.metrics, r.diverged, r.traj if keep == "all" else None)
        return (f_next, phi_next), (out, r)

    def body(carry, j):
        carry, (out, _) = trial(carry, j)
        return carry, out

    init = (jnp.zeros((K,), dt), params.controller.pg.phi1)
    carry, (m, div, traj) = jax.lax.scan(body, init, jnp.arange(n_trials - 1, dtype=jnp.uint32))
    (f_final, _), (last_out, last) = trial(carry, jnp.uint32(n_trials - 1))
    cat = lambda a, b: jnp.concatenate([a, b[None]], axis=0)
    metrics = {name: cat(m[name], last_out[0][name]) for name in last_out[0]}
    traj_all = None if keep != "all" else jax.tree.map(cat, traj, last.traj)
    return Trials(metrics=metrics, diverged=cat(div, last_out[1]), last=last, f_ff=f_final, traj=traj_all)


@functools.partial(jax.jit, static_argnames=("loop", "n_trials", "carry_pg", "keep", "checkpoint", "lead", "q_window"))
def run_trials(
    loop: ClosedLoop,
    params: LoopParams,
    keys: Array,
    y_ref: Array,
    n_trials: int,
    *,
    carry_pg: bool = False,
    keep: str = "last",
    checkpoint: bool = False,
    lead: int = 3,
    q_window: int = 5,
) -> Trials:
    """Repeat the same task for ``n_trials`` trials, learning ``f_ff`` between them (SPEC §4).

    Outer ``lax.scan`` over trials ``j`` (carry: ``f_ff`` of shape (K,) and ``φ̂(1)``), inner
    scan over time, vmapped over ``keys`` (shape (B,)). Trial ``j`` of seed key ``s`` draws its
    randomness from ``fold_in(s, j)``: repeatable disturbances (step, sine) are identical in every
    trial, random ones (noise, random walk) are new. With ``γ = 0`` (or no observer) and
    ``carry_pg=False`` every trial is an independent single run.

    Args:
      n_trials: J ≥ 1 (static).
      carry_pg: start trial j+1 from trial j's final PG estimate instead of φ̂(1).
      keep: ``"last"`` (full trajectory of the last trial only) or ``"all"`` (every trial).
      lead, q_window: phase lead and Q-filter width of the learning update
        (:func:`mfacjax.observers.learn_feedforward`; ``lead=0, q_window=1`` is SPEC §4 literally).
    """
    check_int("trials", n_trials, 1)
    if keep not in ("last", "all"):
        raise ValueError(f"keep must be 'last' or 'all', got {keep!r}")
    f = lambda key: _run_trials(loop, params, key, y_ref, n_trials, carry_pg, keep, checkpoint, lead, q_window)
    return jax.vmap(f)(keys)
