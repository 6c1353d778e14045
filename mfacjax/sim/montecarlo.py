"""The seed axis: a Monte Carlo batch of rollouts (``vmap``, chunks, padding, devices).

:func:`simulate` runs :func:`mfacjax.sim.rollout` for each of ``B`` typed keys under one ``jit``.
Seeds never interact, so a batch can be cut into sequential chunks (``lax.map``), split over
host threads (every core of the machine, by default) and over devices (``shard_map``) without
changing any result.
"""

from __future__ import annotations

import concurrent.futures
import functools
import os
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mfacjax._validate import check_int
# the seed-count rule of a confidence interval over seeds, re-exported beside the seed keys
from mfacjax._validate import MIN_CI_SEEDS, MIN_CI_SEEDS_HARD, FewSeedsWarning, check_ci_seeds  # noqa: F401
from mfacjax.base import dtype_of
from mfacjax.sim import _xla_cpu
from mfacjax.sim.result import Result
from mfacjax.sim.rollout import SaveAt, _check_key, as_inputs, check_tree, diagnose, horizon, run, traced


def seed_keys(seed: int, n: int) -> Array:
    """``n`` independent typed keys, shape (n,); key ``i`` depends only on ``(seed, i)``, not on ``n``."""
    check_int("seeds", n, 1)
    check_int("seed", seed, 0)
    return fold_range(jax.random.key(seed), n)


def fold_range(base: Array, n: int) -> Array:
    """``fold_in(base, i)`` for ``i = 0 … n−1``, shape (n,): the one way the project derives a
    set of independent keys from a key (seeds, training and held-out sets, random draws)."""
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n, dtype=jnp.uint32))


def _is_none(x) -> bool:
    return x is None


class _FrozenAxes(tuple):
    """A prefix tree of axes as ``(leaves, treedef)``: hashable, so that a dict-shaped tree (the
    autopilot's params) can be a static argument of the jitted drivers."""

    @classmethod
    def of(cls, spec: Any) -> Any:
        if spec is None or isinstance(spec, (int, cls)):
            return spec
        leaves, treedef = jax.tree.flatten(spec, is_leaf=_is_none)
        return cls((tuple(leaves), treedef))

    def thaw(self) -> Any:
        leaves, treedef = self
        return jax.tree.unflatten(treedef, leaves)


def _axes(spec: Any, tree: Any) -> Any:
    """``spec`` (``None``, ``0`` or a prefix tree of them) broadcast to one axis per leaf."""
    if spec is None:
        return None
    if isinstance(spec, _FrozenAxes):
        spec = spec.thaw()
    return jax.tree.broadcast(spec, tree, is_leaf=_is_none)


def _take(tree: Any, axes: Any, idx: Array) -> Any:
    if axes is None:
        return tree
    return jax.tree.map(lambda ax, x: x if ax is None else x[idx], axes, tree, is_leaf=_is_none)


@functools.partial(
    jax.jit, static_argnames=("loop", "save", "checkpoint", "unroll", "chunk_size", "params_axis", "xs_axis")
)
def _simulate(loop, params, keys, xs, *, save, checkpoint, unroll, chunk_size, params_axis, xs_axis) -> Result:
    p_axes = _axes(params_axis, params)
    x_axes = _axes(xs_axis, xs)
    B = keys.shape[0]

    def one(p, key, x):
        return run(loop, p, key, x, save, checkpoint, unroll)

    batched = jax.vmap(one, in_axes=(p_axes, 0, x_axes))
    B_run = B
    if chunk_size is None:
        chunk_size = _xla_cpu.auto_chunk_size(B, dtype_of(params))
        if chunk_size < B and B % chunk_size:  # pad with copies of the last run, dropped below
            B_run = -(-B // chunk_size) * chunk_size
            idx = jnp.minimum(jnp.arange(B_run), B - 1)
            keys, params, xs = keys[idx], _take(params, p_axes, idx), _take(xs, x_axes, idx)
    if chunk_size >= B_run:
        return batched(params, keys, xs)
    if B_run % chunk_size:
        raise ValueError(
            f"the number of seeds ({B}) must be a multiple of chunk_size ({chunk_size}), or leave chunk_size=None"
        )
    n = B_run // chunk_size

    def split(x):
        return x.reshape((n, chunk_size) + x.shape[1:])

    # Only the batched operands are scanned over; shared ones are closed over.
    def batched_part(tree, axes):
        if axes is None:
            return None
        return jax.tree.map(lambda ax, x: None if ax is None else split(x), axes, tree, is_leaf=_is_none)

    def merge(part, axes, full):
        if part is None:
            return full
        return jax.tree.map(lambda ax, c, f: f if ax is None else c, axes, part, full, is_leaf=_is_none)

    def chunk(a):
        p_i, keys_i, x_i = a
        return batched(merge(p_i, p_axes, params), keys_i, merge(x_i, x_axes, xs))

    out = jax.lax.map(chunk, (batched_part(params, p_axes), split(keys), batched_part(xs, x_axes)))
    return jax.tree.map(lambda x: x.reshape((B_run,) + x.shape[2:])[:B], out)


def simulate(
    loop: Any,
    params: Any,
    keys: Array,
    xs: Any,
    *,
    save: SaveAt = SaveAt(),
    checkpoint: bool | str = False,
    unroll: int | None = None,
    chunk_size: int | None = None,
    params_axis: Any = None,
    xs_axis: Any = None,
    devices: Sequence[jax.Device] | None = None,
) -> Result:
    """Monte Carlo batch: one rollout of ``loop`` per key, jitted (compiled once per loop
    configuration, horizon, batch size and ``save``; new parameter values never recompile).

    Args:
      loop, params: the loop (static) and its parameters, shared by every run unless
        ``params_axis`` says otherwise.
      keys: typed PRNG keys, shape (B,) (:func:`seed_keys`): run ``i`` draws all its randomness
        from ``keys[i]``, so a seed's result does not depend on the batch it runs in.
      xs: per-step inputs with a leading time axis (see :func:`~mfacjax.sim.rollout`), shared
        by every run unless ``xs_axis=0`` (then shape (B, K, …)); or an int ``K``.
      save: what to keep per step (:class:`~mfacjax.sim.SaveAt`); ``SaveAt(steps=False)`` keeps
        only metrics and status (memory independent of K).
      checkpoint: ``jax.checkpoint`` the step (for gradients: memory O(carry) per step);
        ``"blocks"``: the blocks of steps of the time scan as well (nested, √K rematerialisation:
        memory O((K/128 + 128) · carry), one more forward pass in the backward pass).
      params_axis: ``0`` batches every parameter leaf along a leading axis of size B (one
        parameter set per key, e.g. a sweep); a prefix tree of ``0``/``None`` batches some.
      xs_axis: the same for ``xs``.
      unroll: ``lax.scan`` unroll of the time scan (results are identical for every value);
        ``None`` (default): 2 for a loop with a small state in a long forward call (at least
        2^24 seed-steps), else 1 (``mfacjax.sim._xla_cpu.auto_unroll``).
      chunk_size: run the batch as sequential chunks of ``chunk_size`` vmapped runs (``B`` a
        multiple of it). ``None`` (default) chooses 128 runs in float32 (64 in float64; see
        ``mfacjax.sim._xla_cpu.auto_chunk_size``) and pads the batch internally. Results are
        identical to one unchunked batch.
      devices: split the seeds over these devices (``shard_map``; ``B`` a multiple of their
        number); each device runs its own chunked batch. ``None``: the default device, and, for
        a concrete call (not inside ``jit``/``grad``) on the CPU with at least two chunks per
        core, the batch split over one host thread per core (:func:`host_workers`; results
        bit-identical to one program, docs/scale.md).

    Returns:
      :class:`~mfacjax.sim.result.Result` with the batch axis (B,) in front of every field.
      Failed runs (``result.status != 0``) have metrics over their valid samples only: mask them
      (``result.valid``, ``result.valid_mean(name)``, ``result.summary()``) before averaging.
    """
    _check_key(keys, None)
    if keys.ndim != 1:
        raise ValueError(f"keys must have shape (B,) (one typed key per run), got shape {keys.shape}")
    if chunk_size is not None:
        check_int("chunk_size", chunk_size, 1)
    if unroll is not None:
        check_int("unroll", unroll, 1)
    xs = as_inputs(xs)
    check_tree("params", params)
    check_tree("xs", xs)
    K = horizon(xs if xs_axis is None else jax.tree.map(lambda x: x[0], xs))
    if unroll is None and keys.shape[0] * K < _xla_cpu.UNROLL_MIN_SEED_STEPS:
        unroll = 1  # a short call: the compile of an unrolled body would not pay (None: run() decides)
    frozen_p, frozen_x = _FrozenAxes.of(params_axis), _FrozenAxes.of(xs_axis)
    kw = dict(
        save=save, checkpoint=checkpoint, unroll=unroll, chunk_size=chunk_size, params_axis=frozen_p, xs_axis=frozen_x
    )
    try:
        if devices is not None:
            return _sharded(tuple(devices), **kw)(loop, params, keys, xs)
        parts = _host_parts(keys, params, xs, chunk_size)
        if parts > 1:
            return _threaded(parts, loop, params, keys, xs, **kw)
        return _simulate(loop, params, keys, xs, **kw)
    except (TypeError, AttributeError, IndexError, KeyError) as e:
        # A raw array (or a tree of another loop) fails deep inside the step ("iteration over a
        # 0-d array"); say which argument does not fit, then re-raise anything else unchanged.
        p1 = params if params_axis is None else jax.tree.map(lambda a, ax: a if ax is None else a[0],
                                                              params, _axes(frozen_p, params), is_leaf=_is_none)
        x1 = xs if xs_axis is None else jax.tree.map(lambda a, ax: a if ax is None else a[0],
                                                     xs, _axes(frozen_x, xs), is_leaf=_is_none)
        diagnose(loop, p1, keys[0], x1, e)
        raise


# ----------------------------------------------------------------------------- every core of the host
_WORKERS: int | None = None
_POOL: concurrent.futures.ThreadPoolExecutor | None = None


def host_workers(n: int | None = None) -> int:
    """Number of host threads :func:`simulate` runs a large batch on (and, with ``n``, set it).

    Default: the ``MFACJAX_HOST_WORKERS`` environment variable, else the number of cores this
    process may run on (``os.sched_getaffinity``). ``1`` restores one program on one thread.
    Only concrete calls on the CPU backend use it; see :func:`simulate`.
    """
    global _WORKERS, _POOL
    if n is not None:
        _WORKERS = check_int("host_workers", n, 1)
        if _POOL is not None:
            _POOL.shutdown(wait=False)  # idle threads of the old size would linger otherwise
        _POOL = None
    if _WORKERS is None:
        env = os.environ.get("MFACJAX_HOST_WORKERS")
        _WORKERS = check_int("MFACJAX_HOST_WORKERS", int(env), 1) if env else len(os.sched_getaffinity(0))
    return _WORKERS


def _host_parts(keys: Array, params: Any, xs: Any, chunk_size: int | None) -> int:
    """How many host threads a call runs on: 1 unless every argument is concrete (a traced call
    is part of a user's program: ``jit``, ``grad``), the default device is a CPU and the batch has
    at least ``_xla_cpu.MIN_CHUNKS_PER_THREAD`` chunks per thread."""
    w = host_workers()
    if w == 1 or traced(keys, params, xs):
        return 1
    if jax.default_backend() != "cpu":
        return 1
    B = keys.shape[0]
    if chunk_size is not None and B % chunk_size:
        return 1  # one program, which refuses the batch with the documented message
    chunk = chunk_size or _xla_cpu.auto_chunk_size(B, dtype_of(params))
    return max(1, min(w, B // (_xla_cpu.MIN_CHUNKS_PER_THREAD * chunk)))


def _threaded(parts: int, loop, params, keys, xs, *, chunk_size, params_axis, xs_axis, **kw) -> Result:
    """The batch as equal slices (up to ``SLICES_PER_THREAD`` per thread), each a multiple of the
    chunk, run by the same compiled :func:`_simulate` from ``parts`` host threads, concatenated.

    Why: XLA:CPU runs one program's chunks one after the other on one core (the per-chunk loop
    body is kept small precisely so that it stays on the calling thread), but it executes calls
    made from different host threads concurrently. The slices are padded like ``_simulate``'s
    chunks (copies of the last run, dropped), so every run keeps its position within its chunk
    and its result is bit-identical to the single-program call.
    """
    B = keys.shape[0]
    chunk = chunk_size or _xla_cpu.auto_chunk_size(B, dtype_of(params))
    # More slices than threads, taken in turn by whichever thread is free: a core that another
    # process also uses then runs fewer of them instead of holding the whole call back.
    n_slices = max(parts, min(_xla_cpu.SLICES_PER_THREAD * parts, B // (_xla_cpu.MIN_CHUNKS_PER_THREAD * chunk)))
    per = -(-B // (n_slices * chunk)) * chunk
    args = _split(params, keys, xs, n=n_slices, per=per, params_axis=params_axis, xs_axis=xs_axis)
    run_one = functools.partial(_simulate, loop, chunk_size=chunk, params_axis=params_axis, xs_axis=xs_axis, **kw)
    return _join(host_map(lambda a: run_one(*a), args), B=B)


def host_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``, run by the :func:`host_workers` threads of one shared pool,
    each result blocked on in its thread (in the order of ``items``).

    Why: XLA:CPU executes calls made from different host threads concurrently, while one
    program's loop runs on one core; the simulation's slices (:func:`simulate`) and the tuner's
    candidate batches (:mod:`mfacjax.tuning.search`) use this to fill every core. Blocking in the
    worker makes a thread take its next item only once its last one has run (an asynchronous
    dispatch would hand out every item at once, and a core another process holds would keep
    the whole map waiting)."""
    global _POOL
    if _POOL is None:
        _POOL = concurrent.futures.ThreadPoolExecutor(max_workers=host_workers(), thread_name_prefix="mfacjax-sim")
    return list(_POOL.map(lambda x: jax.block_until_ready(fn(x)), items))


# Split and join are jitted: as eager ops, one per leaf and slice, they cost more than the runs
# at B ~ 1000 (measured 5 ms of 10 ms).
@functools.partial(jax.jit, static_argnames=("n", "per", "params_axis", "xs_axis"))
def _split(params, keys, xs, *, n, per, params_axis, xs_axis):
    """``n`` slices of ``per`` runs, padded with copies of the last run as ``_simulate`` pads."""
    B = keys.shape[0]
    p_axes, x_axes = _axes(params_axis, params), _axes(xs_axis, xs)
    idx = jnp.minimum(jnp.arange(n * per), B - 1)
    keys, params, xs = keys[idx], _take(params, p_axes, idx), _take(xs, x_axes, idx)
    return [(_take(params, p_axes, jnp.arange(i * per, (i + 1) * per)), keys[i * per : (i + 1) * per],
             _take(xs, x_axes, jnp.arange(i * per, (i + 1) * per))) for i in range(n)]


@functools.partial(jax.jit, static_argnames=("B",))
def _join(outs, *, B):
    return jax.tree.map(lambda *xs_: jnp.concatenate(xs_)[:B], *outs)


def seed_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """Sharding of a batch axis over ``devices`` (default: all), mesh axis named ``"seeds"``."""
    devs = np.asarray(jax.devices() if devices is None else list(devices))
    return NamedSharding(Mesh(devs, ("seeds",)), PartitionSpec("seeds"))


@functools.lru_cache(maxsize=64)
def _sharded(devices: tuple, *, save, checkpoint, unroll, chunk_size, params_axis, xs_axis):
    """One jitted ``shard_map`` per configuration (cached: building it per call re-traced it)."""
    mesh = seed_sharding(devices).mesh
    seeds = PartitionSpec("seeds")

    def spec(axes_spec):
        return PartitionSpec() if axes_spec is None else seeds

    @functools.partial(jax.jit, static_argnums=0)
    def call(loop, params, keys, xs):
        n = len(devices)
        if keys.shape[0] % n:
            raise ValueError(f"the number of seeds ({keys.shape[0]}) must be a multiple of the device count ({n})")

        def local(p, k, x):
            return _simulate(loop, p, k, x, save=save, checkpoint=checkpoint, unroll=unroll, chunk_size=chunk_size,
                             params_axis=params_axis, xs_axis=xs_axis)

        p_spec = (
            jax.tree.map(lambda ax: spec(ax), _axes(params_axis, params), is_leaf=_is_none)
            if params_axis is not None
            else PartitionSpec()
        )
        x_spec = (
            jax.tree.map(lambda ax: spec(ax), _axes(xs_axis, xs), is_leaf=_is_none)
            if xs_axis is not None
            else PartitionSpec()
        )
        return jax.shard_map(local, mesh=mesh, in_specs=(p_spec, seeds, x_spec), out_specs=seeds, check_vma=False)(
            params, keys, xs
        )

    return call
