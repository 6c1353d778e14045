"""The seed axis over several processes (``jax.distributed``): one study, seeds split by process.

Every process runs the same program (SPMD): it calls :func:`initialize` once, then
:func:`simulate` with the *same* full key array; it runs only its own contiguous slice of the
seeds, on its own devices (:func:`mfacjax.sim.simulate`, which shards over the local devices
when there are several, and otherwise uses every core of the host), and the per-seed results
are gathered so that every process returns the full batch. Run ``i``'s result depends only on
``keys[i]``, so the gathered batch equals the single-process one (float64: bit for bit; float32:
up to the rounding of a different batch layout, see README "Seeds").

Launch on one machine (what ``tests/test_distributed.py`` does)::

    python study.py --coordinator localhost:12355 --num-processes 2 --process-id 0 &
    python study.py --coordinator localhost:12355 --num-processes 2 --process-id 1

and on a GPU cluster (one process per node, each with its local GPUs) see ``docs/scale.md``.
The single-process :func:`mfacjax.sim.simulate` stays the default; nothing here runs unless
called.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax._validate import check_int
from mfacjax.sim.montecarlo import _axes, _take
from mfacjax.sim.montecarlo import simulate as _simulate_local
from mfacjax.sim.result import Result


def initialize(coordinator: str, num_processes: int, process_id: int, *, local_devices: Any = None) -> None:
    """``jax.distributed.initialize`` with CPU collectives enabled (gloo), so that the same code
    runs on a cluster of CPU hosts, on localhost and on GPU nodes.

    Args:
      coordinator: ``"host:port"`` of process 0 (reachable by every process).
      num_processes: number of processes of the study (≥ 1).
      process_id: this process, ``0 … num_processes − 1``.
      local_devices: optional ``local_device_ids`` (e.g. one GPU per process).

    Must be called before anything else touches JAX's backends.
    """
    check_int("num_processes", num_processes, 1)
    check_int("process_id", process_id, 0)
    if process_id >= num_processes:
        raise ValueError(f"process_id must lie in [0, {num_processes - 1}], got {process_id}")
    if not isinstance(coordinator, str) or ":" not in coordinator:
        raise ValueError(f"coordinator must be 'host:port', got {coordinator!r}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator, num_processes=num_processes, process_id=process_id, local_device_ids=local_devices
    )


def process_slice(B: int, process_id: int | None = None, num_processes: int | None = None, multiple: int = 1) -> slice:
    """The contiguous seeds ``[i·n, (i+1)·n)`` of process ``i``, ``n = ⌈B / P⌉`` rounded up to a
    multiple of ``multiple`` (the local device count); clipped to ``B`` (the last processes may
    get fewer, or none). Defaults: this process and the process count of ``jax.distributed``."""
    P = jax.process_count() if num_processes is None else num_processes
    i = jax.process_index() if process_id is None else process_id
    check_int("multiple", multiple, 1)
    n = -(-(-(-B // P)) // multiple) * multiple
    return slice(min(i * n, B), min((i + 1) * n, B))


def simulate(
    loop: Any, params: Any, keys: Array, xs: Any, *, params_axis: Any = None, xs_axis: Any = None, **kw: Any
) -> Result:
    """:func:`mfacjax.sim.simulate` of the whole batch ``keys`` (B,), each process running
    :func:`process_slice` of it on its local devices; returns the full gathered :class:`Result`
    (host NumPy arrays, batch axis (B,) in front) on every process.

    Every process must call it with the same arguments (shapes, static configuration). The
    slices are padded to equal length with copies of the last run (dropped after the gather):
    the collective needs equal shapes. ``kw``: the other keywords of
    :func:`mfacjax.sim.simulate` (``save``, ``chunk_size``, ``checkpoint``, ``unroll``); with
    several local devices the local slice is sharded over them (``devices``), a multiple of
    their number after padding.
    """
    B = keys.shape[0]
    P = jax.process_count()
    local = jax.local_devices()
    n = -(-(-(-B // P)) // len(local)) * len(local)
    idx = jnp.minimum(jnp.arange(n) + jax.process_index() * n, B - 1)
    p_axes, x_axes = _axes(params_axis, params), _axes(xs_axis, xs)
    if len(local) > 1:
        kw.setdefault("devices", local)
    res = _simulate_local(
        loop,
        _take(params, p_axes, idx),
        keys[idx],
        _take(xs, x_axes, idx),
        params_axis=params_axis,
        xs_axis=xs_axis,
        **kw,
    )
    leaves, treedef = jax.tree.flatten(res)
    # typed keys (in the final state) travel as their key data and are wrapped again after
    impls = [jax.random.key_impl(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else None for x in leaves]
    host = [np.asarray(jax.random.key_data(x) if impl is not None else x) for x, impl in zip(leaves, impls)]
    if P > 1:
        from jax.experimental import multihost_utils

        host = multihost_utils.process_allgather(host, tiled=True)
    host = [np.asarray(x)[:B] for x in host]
    out = [x if impl is None else jax.random.wrap_key_data(x, impl=impl) for x, impl in zip(host, impls)]
    return jax.tree.unflatten(treedef, out)
