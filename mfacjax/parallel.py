"""Spreading Monte Carlo batches over several devices.

The batch axis of :func:`mfacjax.sim.simulate` and :func:`mfacjax.sim.run_trials` is the leading
axis of ``keys``; seeds never interact, so placing the keys sharded along that axis over a 1-D
device mesh is all it takes: ``jit`` partitions the vmapped loop and every device runs its own
seeds, with results sharded the same way. The number of seeds must be a multiple of the device
count.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np
from jax import Array
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def seed_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """Sharding of a batch axis over ``devices`` (default: all), named ``"seeds"``."""
    devs = np.asarray(jax.devices() if devices is None else list(devices))
    return NamedSharding(Mesh(devs, ("seeds",)), PartitionSpec("seeds"))


def shard_seeds(keys: Array, devices: Sequence[jax.Device] | None = None) -> Array:
    """Place ``keys`` (shape (B, ...)) sharded along the seed axis over ``devices``."""
    sharding = seed_sharding(devices)
    n = sharding.mesh.devices.size
    if keys.shape[0] % n:
        raise ValueError(f"number of seeds ({keys.shape[0]}) must be a multiple of the device count ({n})")
    return jax.device_put(keys, sharding)


def simulate_sharded(loop, params, keys: Array, y_ref: Array, f_ff: Array | None = None, *, devices=None, **kwargs):
    """:func:`mfacjax.sim.simulate` with the seeds split over ``devices`` (``shard_map``).

    Each device runs ``simulate`` (with its own chunking) on its block of seeds; parameters,
    reference and a shared ``f_ff`` are replicated. Unlike placing sharded keys into the plain
    jitted call, this keeps the work partitioned when ``simulate`` chunks the batch (``lax.map``
    over chunks would otherwise be replicated). Results are sharded along the seed axis and equal
    the single-device batch.
    """
    from mfacjax.sim import simulate

    sharding = seed_sharding(devices)
    keys = shard_seeds(keys, devices)
    spec = PartitionSpec("seeds")
    ff_spec = None if f_ff is None or f_ff.ndim == 1 else spec

    def local(k, ff):
        return simulate(loop, params, k, y_ref, ff, **kwargs)

    return jax.jit(
        jax.shard_map(
            local,
            mesh=sharding.mesh,
            in_specs=(spec, ff_spec if ff_spec else PartitionSpec()),
            out_specs=spec,
            # Seeds never communicate; the per-device loop is ordinary code (no varying-axis typing).
            check_vma=False,
        )
    )(keys, f_ff)
