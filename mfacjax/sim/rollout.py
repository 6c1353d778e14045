"""The time axis: one run of any loop, scanned with ``jax.lax.scan``.

The driver knows only the loop protocol of :mod:`mfacjax.base`: ``loop.init(params, key)``,
``loop.step(params, state, x_k)``, and optionally ``loop.status(state)`` and
``loop.metrics(params, state)``. What it keeps of each step is chosen by a :class:`SaveAt`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax._validate import check_int
from mfacjax.base import Status, statuses_of
from mfacjax.sim import _xla_cpu
from mfacjax.sim.result import NEVER, Result


@dataclasses.dataclass(frozen=True)
class SaveAt:
    """What a rollout keeps of each step (after diffrax's ``SaveAt``).

    fn:    function of the step outputs returning the pytree to keep (``None``: every output).
           Static: define it once (a new lambda per call is a new configuration and recompiles).
    steps: keep per-step values at all; ``False`` keeps metrics, status and the final state only
           (memory independent of the horizon: large Monte Carlo batches, gradients).
    every: keep every ``every``-th step (the outputs of steps ``every−1, 2·every−1, …``); the
           steps in between still run.
    """

    fn: Callable[[Any], Any] | None = None
    steps: bool = True
    every: int = 1

    def __post_init__(self) -> None:
        check_int("every", self.every, 1)

    def select(self, outputs: Any) -> Any:
        if not self.steps:
            return None
        return outputs if self.fn is None else self.fn(outputs)


METRICS_ONLY = SaveAt(steps=False)


def traced(*trees: Any) -> bool:
    """Whether any leaf of ``trees`` is a tracer: the call is part of a user's program (``jit``,
    ``grad``), so a driver stays one program (no host threads, no host loop)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(trees))


def as_inputs(xs: Any) -> Any:
    """``xs`` as a pytree with a leading time axis: an int ``K`` means the step indices
    ``0…K−1`` (int32), for loops whose only exogenous input is the step index."""
    if isinstance(xs, int) and not isinstance(xs, bool):
        check_int("steps", xs, 1)
        return jnp.arange(xs, dtype=jnp.int32)
    return xs


def horizon(xs: Any) -> int:
    """Number of steps ``K`` of ``xs`` (leading axis of every leaf); ``ValueError`` if the leaves
    disagree or there are none."""
    leaves = jax.tree.leaves(xs)
    if not leaves:
        raise ValueError(
            "xs must be a pytree of arrays with a leading time axis (or an int number of steps), got no leaves"
        )
    Ks = {jnp.shape(x)[0] if jnp.ndim(x) else None for x in leaves}
    if None in Ks or len(Ks) != 1:
        raise ValueError(
            f"every leaf of xs must have the same leading (time) axis, got leading sizes {sorted(map(str, Ks))}"
        )
    K = Ks.pop()
    if K < 1:
        raise ValueError(f"xs must have at least one step (leading axis >= 1), got {K}")
    return K


def run(
    loop: Any, params: Any, key: Array, xs: Any, save: SaveAt, checkpoint: bool | str, unroll: int | None
) -> Result:
    """:func:`rollout` without argument checks (the body of every driver)."""
    K = horizon(xs)
    carry0, layout = _xla_cpu.split_carry(loop.init(params, key))
    if unroll is None:  # simulate's default for a long call: by the size of the carry
        unroll = _xla_cpu.auto_unroll(carry0, checkpoint)

    def step(carry, x):
        state, out = loop.step(params, _xla_cpu.join_carry(carry, layout), x)
        return _xla_cpu.split_carry(state)[0], save.select(out)

    body = jax.checkpoint(step, prevent_cse=False) if checkpoint else step
    if save.every == 1 or not save.steps:
        carry, traj = _xla_cpu.scan_blocks(body, carry0, xs, K, unroll, _xla_cpu.time_block(K, xs),
                                           remat=checkpoint == "blocks")
    else:
        n, tail = divmod(K, save.every)
        if n == 0:
            raise ValueError(f"SaveAt.every = {save.every} is longer than the horizon K = {K}")
        head = jax.tree.map(lambda a: a[: n * save.every].reshape((n, save.every) + a.shape[1:]), xs)

        def group(c, xg):
            c, recs = jax.lax.scan(body, c, xg, unroll=unroll)
            return c, jax.tree.map(lambda r: r[-1], recs)

        carry, traj = jax.lax.scan(group, carry0, head)
        if tail:
            carry, _ = jax.lax.scan(body, carry, jax.tree.map(lambda a: a[n * save.every :], xs), unroll=unroll)
    final = _xla_cpu.join_carry(carry, layout)
    status_fn = getattr(loop, "status", None)
    status, k_fail = status_fn(final) if callable(status_fn) else (jnp.int32(Status.OK), jnp.int32(NEVER))
    metrics_fn = getattr(loop, "metrics", None)
    metrics = metrics_fn(params, final) if callable(metrics_fn) else {}
    return Result(trajectory=traj if save.steps else None, final=final, metrics=metrics, status=status, k_fail=k_fail,
                  statuses=tuple(int(s) for s in statuses_of(loop)))


def rollout(
    loop: Any,
    params: Any,
    key: Array,
    xs: Any,
    *,
    save: SaveAt = SaveAt(),
    checkpoint: bool = False,
    unroll: int = 1,
) -> Result:
    """One run of ``loop`` over the horizon of ``xs`` (not jitted; see :func:`simulate`).

    Args:
      loop: any loop of the protocol in :mod:`mfacjax.base` (static).
      params: its parameters (a pytree; traced).
      key: typed PRNG key of this run (``jax.random.key``), the source of all its randomness.
      xs: per-step exogenous inputs, a pytree whose leaves have a leading time axis ``K``
        (e.g. :meth:`mfacjax.loops.SISOLoop.inputs` of a reference), or an int ``K`` for the
        step indices ``0…K−1``.
      save: what to keep of each step (:class:`SaveAt`).
      checkpoint: wrap the step in ``jax.checkpoint`` (reverse mode stores only the carry and
        recomputes the step; on XLA:CPU also the faster gradient).
      unroll: ``lax.scan`` unroll factor (static; results are identical for every value).

    Returns:
      :class:`~mfacjax.sim.result.Result` with the saved trajectory (time axis K), the final
      state, the loop's metrics and its status per run.
    """
    check_int("unroll", unroll, 1)
    _check_key(key, ())
    xs = as_inputs(xs)
    check_tree("params", params)
    check_tree("xs", xs)
    try:
        return run(loop, params, key, xs, save, checkpoint, unroll)
    except (TypeError, AttributeError, IndexError, KeyError) as e:
        diagnose(loop, params, key, xs, e)
        raise


#: What a driver's arguments are, for the messages of :func:`diagnose`.
_EXPECTED = {
    "params": "the loop's parameter tree (e.g. loop.params(...), a pytree of arrays)",
    "xs": "the loop's per-step inputs with a leading time axis (e.g. loop.inputs(y_ref) for a SISO loop), "
          "or an int number of steps for a loop whose only input is the step index",
}


def _what(x: Any) -> str:
    if hasattr(x, "shape") and hasattr(x, "dtype") and not hasattr(x, "_fields"):
        return f"a raw {type(x).__name__} of shape {tuple(x.shape)} and dtype {x.dtype}"
    return type(x).__name__


def check_tree(name: str, tree: Any) -> None:
    """``TypeError`` naming ``name`` if ``tree`` holds a leaf that is not an array or a number
    (a string, an object): jit would refuse it with a message that names no argument."""
    for path, x in jax.tree_util.tree_flatten_with_path(tree)[0]:
        if isinstance(x, (str, bytes)) or not (hasattr(x, "dtype") or isinstance(x, (bool, int, float, complex))):
            where = jax.tree_util.keystr(path) or "<root>"
            raise TypeError(
                f"{name} must be {_EXPECTED[name]}; its leaf {name}{where} is {type(x).__name__} {x!r:.60}, "
                "not an array or a number"
            )


def diagnose(loop: Any, params: Any, key: Any, x: Any, error: BaseException, *, batched: bool = False) -> None:
    """After a driver failed with ``error`` (a ``TypeError``/``AttributeError``/... from deep inside
    the loop): find which argument does not fit ``loop`` and raise a ``TypeError`` naming it and
    what is expected (chained to ``error``). Returns when neither ``params`` nor ``xs`` is at
    fault (the caller re-raises ``error``). Abstract evaluation only: nothing runs or compiles."""
    name = type(loop).__name__
    try:
        state = jax.eval_shape(loop.init, params, key)
    except Exception as e:  # noqa: BLE001 - any failure of init with these params says params do not fit
        raise TypeError(
            f"params must be {_EXPECTED['params']}; got {_what(params)}: {name}.init(params, key) failed with "
            f"{type(e).__name__}: {e}"
        ) from error
    try:
        x0 = jax.tree.map(lambda a: a[0], x)
        jax.eval_shape(loop.step, params, state, x0)
    except Exception as e:  # noqa: BLE001 - init passed: the step's inputs are at fault
        raise TypeError(f"xs must be {_EXPECTED['xs']}; got {_what(x)}: {name}.step(params, state, xs[0]) failed with "
                        f"{type(e).__name__}: {e}") from error


def _check_key(keys: Any, shape: tuple[int, ...] | None) -> None:
    """``keys`` must be a typed PRNG key array (of ``shape`` when given)."""
    dtype = getattr(keys, "dtype", None)
    if dtype is None or not jnp.issubdtype(dtype, jax.dtypes.prng_key):
        raise ValueError(
            f"keys must be a typed PRNG key array (jax.random.key / mfacjax.sim.seed_keys), got {type(keys).__name__}"
            + (f" of dtype {dtype}" if dtype is not None else "")
        )
    if shape is not None and keys.shape != shape:
        raise ValueError(f"keys must have shape {shape or '()'} (one key per run), got {keys.shape}")
