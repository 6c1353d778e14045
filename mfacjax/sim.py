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
from mfacjax.estimators import fold_sum, unstack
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
        new, out = self._step_elems(params, _to_elems(state), inputs)
        return _from_elems(new), out

    def _step_elems(self, params: LoopParams, state: LoopState, inputs: LoopInputs) -> tuple[LoopState, LoopOutputs]:
        """:meth:`step` on an *element state* (:func:`_to_elems`): the controller's vectors and the
        metrics accumulator are lists of their elements, so that :func:`rollout`, which carries
        the state split, never stacks and re-splits them within a step."""
        k, y_ref_next, f_ff = inputs
        env, dist = self.env.step(params.env, state.env, k)
        y = self.plant.output(state.plant)
        y_meas = y + dist.v
        zero = jnp.zeros_like(y)
        if self.observer is None:
            dhat, obs, f_hat = zero, None, zero
        else:
            dhat = self.observer.estimate(params.observer, state.observer, f_ff)
        ctrl, u, _ = self.controller._step_elems(params.controller, state.controller, MFACInputs(y_meas, y_ref_next, dhat))
        du = ctrl.dH[self.controller.pivot]  # the applied Δu(k)
        if self.observer is not None:
            obs_in = ObserverInputs(
                y=y_meas,
                pg_increment=fold_sum(f * h for f, h in zip(ctrl.phi, ctrl.dH)),
                du=du,
                f_ff=f_ff,
            )
            obs, o = self.observer.step(params.observer, state.observer, obs_in)
            f_hat = o.f_hat
        plant, y_next = self.plant.step(params.plant, state.plant, PlantInputs(u, k, dist.d))

        err = y_ref_next - y_next
        if self.controller.wrap_angle:
            err = wrap_pi(err)
        bad = ~jnp.isfinite(y_next) | (jnp.abs(y_next) > params.y_bound) | ~jnp.isfinite(u)
        diverged = state.diverged | bad
        new = LoopState(
            plant=plant,
            controller=ctrl,
            observer=obs,
            env=env,
            acc=M.accumulate_elems(state.acc, err, du, ~diverged),
            diverged=diverged,
            k_diverged=jnp.where(bad & ~state.diverged, k + 1, state.k_diverged).astype(jnp.int32),
        )
        # Once diverged, the dynamic state is frozen at its last valid value: outputs stay finite
        # and the flag (with k_diverged) carries the information instead of NaN or inf.
        keep = (state.plant, state.controller, state.observer, state.env)
        frozen = jax.tree.map(lambda old, nw: _select(diverged, old, nw), keep, (plant, ctrl, obs, env))
        new = new._replace(plant=frozen[0], controller=frozen[1], observer=frozen[2], env=frozen[3])
        out = LoopOutputs(y=y, y_meas=y_meas, u=u, phi=jnp.stack(ctrl.phi, axis=-1), dhat=dhat, d=dist.d, f_hat=f_hat)
        return new, out


def _to_elems(state: LoopState) -> LoopState:
    """Element state: controller vectors and accumulator as lists of their (last-axis) elements."""
    c = state.controller
    return state._replace(
        controller=MFACState(phi=unstack(c.phi), dH=unstack(c.dH), last=unstack(c.last)),
        acc=[jnp.squeeze(a, -1) for a in jnp.split(state.acc, M.N_ACC, axis=-1)],
    )


def _from_elems(state: LoopState) -> LoopState:
    """Inverse of :func:`_to_elems` (stacking as :meth:`MFAC.step` and :func:`metrics.accumulate`)."""
    c = state.controller
    return state._replace(
        controller=MFACState(phi=jnp.stack(c.phi, axis=-1), dH=jnp.stack(c.dH, axis=-1), last=jnp.stack(c.last)),
        acc=jnp.stack(state.acc, axis=-1),
    )


def _select(pred: Array, old: Array, new: Array) -> Array:
    """``jnp.where(pred, old, new)`` for a per-run state leaf; small vector leaves element by
    element, so that the select fuses with the split carry of :func:`rollout` (same values)."""
    if not _splittable(new):
        return jnp.where(pred, old, new)
    o, n = unstack(old.reshape(-1)), unstack(new.reshape(-1))
    return jnp.stack([jnp.where(pred, a, b) for a, b in zip(o, n)]).reshape(new.shape)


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
    """Carry layout of the time scan: every small vector leaf of the per-run state (plant and
    observer states; the controller's ``φ̂``, ``ΔH``, ``[y, u, d̂]`` and the metrics accumulator
    are already lists in the element state of :func:`_to_elems`) becomes a tuple of scalars.

    Why (measured on XLA:CPU, FFDL(3, 3), see ``benchmarks/closed_loop.py``): under ``vmap`` a
    vector leaf is an array of shape (B, n) with the short axis minor, and every step then ran
    reductions over that minor axis, concatenates and (B, n) selects as separate kernels. Split,
    each scalar is one contiguous array of shape (B,) (struct of arrays, batch axis minor) and a
    step is a few element-wise loops over the batch. In reverse mode, vectors that are stacked and
    re-split within a step cost vector-sized pad/concatenate kernels per backward step, which is
    why the controller state stays split through the whole step (``_step_elems``).
    Pure data movement: the arithmetic per element is that of the vector form (results can differ
    by rounding only, because XLA:CPU contracts ``a*b + c`` into FMAs within a fusion).
    """
    leaves, treedef = jax.tree.flatten(state)
    parts = [tuple(unstack(x.reshape(-1))) if _splittable(x) else x for x in leaves]
    shapes = [x.shape if _splittable(x) else None for x in leaves]
    return parts, (treedef, shapes)


def _join_carry(parts, layout):
    treedef, shapes = layout
    leaves = [x if shp is None else jnp.stack(x).reshape(shp) for x, shp in zip(parts, shapes)]
    return jax.tree.unflatten(treedef, leaves)


# XLA:CPU runs the kernels of a loop body sequentially on the calling thread (no thread-pool
# dispatch per kernel) when every buffer they touch is at most this many bytes.
SMALL_BUFFER_BYTES = 512


def _time_block(K: int, dtype) -> int:
    """Steps per block of :func:`_scan_blocks`: per-step inputs of a block fit
    :data:`SMALL_BUFFER_BYTES` (at most 128 steps in float32); a divisor of ``K`` in the upper half
    of that range if there is one (no tail scan: one copy of the step less to compile)."""
    cap = max(1, SMALL_BUFFER_BYTES // max(jnp.dtype(dtype).itemsize, 4))
    return next((b for b in range(cap, cap // 2, -1) if K % b == 0), cap)


def _scan_blocks(body, carry, xs, K: int, unroll: int, block: int):
    """``lax.scan(body, carry, xs)`` over ``K`` steps as an outer scan over blocks of ``block``
    steps (and a shorter tail). Same steps in the same order; outputs are returned as from one
    scan.

    Why: XLA:CPU's thunk executor runs a loop body's kernels one after the other on the calling
    thread only if every buffer they touch is at most 512 bytes; otherwise it dispatches
    independent kernels to its thread pool, and for a body of ~40 small kernels that
    synchronization costs more than the kernels (measured: ~2x at B = 64 on 2 cores). A plain
    scan reads its per-step inputs from arrays of length K (2.8 kB for K = 700), so its body is
    never "small"; a block's inputs are (see also simulate's default chunk size).
    """
    n_blk, tail = divmod(K, block)
    if n_blk <= 1 and tail == 0 or n_blk == 0:
        return jax.lax.scan(body, carry, xs, unroll=unroll)
    head = n_blk * block
    blocks = jax.tree.map(lambda a: a[:head].reshape((n_blk, block) + a.shape[1:]), xs)

    def outer(c, xb):
        return jax.lax.scan(body, c, xb, unroll=unroll)

    carry, ys = jax.lax.scan(outer, carry, blocks)
    ys = jax.tree.map(lambda a: a.reshape((head,) + a.shape[2:]), ys)
    if tail:
        carry, ys_tail = jax.lax.scan(body, carry, jax.tree.map(lambda a: a[head:], xs), unroll=unroll)
        ys = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), ys, ys_tail)
    return carry, ys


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
    carry0, layout = _split_carry(_to_elems(loop.init(params, key)))
    # The controller's vector gains enter the loop as lists of their elements (split once, here,
    # rather than in every step; see _split_carry).
    c = params.controller
    p_loop = params._replace(controller=c._replace(rho=unstack(c.rho), pg=c.pg._replace(phi1=unstack(c.pg.phi1))))

    def step(carry, x):
        state, out = loop._step_elems(p_loop, _join_carry(carry, layout), x)
        return _split_carry(state)[0], (out if record == "full" else None)

    body = jax.checkpoint(step, prevent_cse=False) if checkpoint else step
    carry, traj = _scan_blocks(body, carry0, xs, K, unroll, _time_block(K, dt))
    final = _from_elems(_join_carry(carry, layout))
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
      checkpoint: wrap the step in ``jax.checkpoint`` (reverse mode stores only the carry and
        recomputes the step). On XLA:CPU this is also the faster gradient (about 2x for
        FFDL(3, 3): fewer per-step residual writes), besides using less memory.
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


def _is_none(x) -> bool:
    return x is None


def auto_chunk_size(B: int, dtype=jnp.float32) -> int:
    """Default ``chunk_size`` of :func:`simulate`: as many runs as fit a 512-byte buffer of
    ``dtype`` (128 in float32, 64 in float64), or ``B`` if that is smaller (no chunking)."""
    return min(B, max(1, SMALL_BUFFER_BYTES // jnp.dtype(dtype).itemsize))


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
    params_axis: int | None | LoopParams = None,
) -> Rollout:
    """Monte Carlo batch: :func:`rollout` vmapped over ``keys`` (shape (B,)), jitted.

    ``params_axis=0`` batches the parameters too (one gain set per key, e.g. a sweep). It may
    also be a :class:`LoopParams` prefix of ``0``/``None`` naming which parameters are batched,
    e.g. ``LoopParams(plant=None, controller=0, observer=None, env=None, y_bound=None, T=None)``
    for one controller gain set per run and one shared plant and environment.
    ``f_ff`` may be shared, shape (K,), or per run, shape (B, K).
    ``chunk_size`` runs the batch as ``B / chunk_size`` sequential chunks (``lax.map``) of
    ``chunk_size`` vmapped runs; ``B`` must be a multiple of it; ``chunk_size >= B`` runs the
    batch unchunked. ``None`` (default) chooses: chunks of :func:`auto_chunk_size` runs (128 in
    float32) when ``B`` is larger, the batch padded internally to a multiple of it (the padding
    repeats the last run and is dropped from the results). Results are identical to the
    unchunked batch.

    Why chunks of 128: on XLA:CPU a step is ~40 small element-wise kernels over the batch. Their
    buffers of 128 float32 runs (512 bytes) are small enough that the runtime executes them
    sequentially on one thread and keeps them in L1; larger chunks make it dispatch them to its
    thread pool (synchronization per kernel) and, for B of several thousands, spill the per-step
    working set out of L2 (measured with ``benchmarks/closed_loop.py``: a plain batch of 16384
    ran at ~0.6x the throughput of 1024, chunks of 128 at ~1x).

    Layout: under ``vmap`` every element of the split scan carry of :func:`rollout` is one
    contiguous array of shape (B,) (struct of arrays, batch axis minor).
    """
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {RECORD_MODES}, got {record!r}")
    if params_axis is not None:  # one axis (0 or None) per parameter leaf
        params_axis = jax.tree.broadcast(params_axis, params, is_leaf=_is_none)
    B = keys.shape[0]
    ff_axis = None if (f_ff is None or f_ff.ndim == 1) else 0

    def one(p, key, ff):
        return _rollout(loop, p, key, y_ref, ff, record, checkpoint, unroll)

    batched = jax.vmap(one, in_axes=(params_axis, 0, ff_axis))

    B_run = B
    if chunk_size is None:
        chunk_size = auto_chunk_size(B, params.controller.rho.dtype)
        if chunk_size < B and B % chunk_size:  # pad with copies of the last run
            B_run = -(-B // chunk_size) * chunk_size
            idx = jnp.minimum(jnp.arange(B_run), B - 1)
            keys = keys[idx]
            if params_axis is not None:
                params = jax.tree.map(lambda ax, x: x if ax is None else x[idx], params_axis, params, is_leaf=_is_none)
            if ff_axis is not None:
                f_ff = f_ff[idx]
    if chunk_size >= B_run:
        return batched(params, keys, f_ff)
    if B_run % chunk_size:
        raise ValueError(f"number of seeds ({B}) must be a multiple of chunk_size ({chunk_size})")
    n = B_run // chunk_size

    def split(x):
        return x.reshape((n, chunk_size) + x.shape[1:])

    # Only the batched operands are scanned over; shared ones are closed over.
    if params_axis is None:
        p_c = None
    else:
        p_c = jax.tree.map(lambda ax, x: None if ax is None else split(x), params_axis, params, is_leaf=_is_none)
    ff_c = split(f_ff) if ff_axis is not None else None

    def chunk(a):
        p_i, keys_i, ff_i = a
        if p_i is not None:
            p_i = jax.tree.map(lambda ax, c, full: full if ax is None else c, params_axis, p_i, params, is_leaf=_is_none)
        return batched(params if p_i is None else p_i, keys_i, f_ff if ff_i is None else ff_i)

    out = jax.lax.map(chunk, (p_c, split(keys), ff_c))
    return jax.tree.map(lambda x: x.reshape((B_run,) + x.shape[2:])[:B], out)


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
