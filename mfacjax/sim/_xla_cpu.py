"""Layout heuristics measured on XLA:CPU (``benchmarks/closed_loop.py``); pure data movement.

Nothing here changes what is computed — only how the time scan and the seed batch are laid out
for the CPU backend — so the drivers stay correct on any backend and fast on the one they are
measured on. Private: the numbers are measurements, not API.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# Largest per-run state leaf that the scan carries split into scalars (see split_carry). 32, not
# 64: the AUV ocean's wave realisation (four constant (64,) leaves) split into 256 scalars cost the
# autopilot 925 fusions instead of 418, ~13 s of compile instead of ~9 s and 0.7x the throughput
# at B = 1024 (benchmarks/autopilot.py). The largest vector a block updates is the MIMO PG
# matrix, m·mL = 24 for FFDL(3,3) on a 2x2 plant: still split.
_SPLIT_MAX = 32

# XLA:CPU runs the kernels of a loop body sequentially on the calling thread (no thread-pool
# dispatch per kernel) when every buffer they touch is at most this many bytes.
SMALL_BUFFER_BYTES = 512

# simulate splits a batch over host threads when each thread gets at least this many chunks
# (B >= 512 in float32 on two cores). Each thread runs the whole time scan on its slice, so the
# split costs one dispatch per call, not per step. Measured on the idle 2-core AMD EPYC (AVX2),
# float32, interleaved in one process (docs/scale.md): the Lv.2 autopilot at B = 1024, K = 600
# 2.56e5 -> 5.82e5 seed-steps/s (2.3x) with the split; the FFDL(3,3) benchmark loop at B = 1024
# 2.85e7 -> 3.23e7 (1.13x). The former threshold (16 chunks, B >= 4096) was set under load, when
# the second core was not free: pinned to one core the split costs ~16 % (0.84x at B = 1024).
MIN_CHUNKS_PER_THREAD = 2
# ... and cuts it into up to this many slices per thread (see montecarlo._threaded).
SLICES_PER_THREAD = 4


def _splittable(x) -> bool:
    return x.ndim >= 1 and x.size <= _SPLIT_MAX and not jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def split_carry(state):
    """Carry layout of the time scan: every small vector leaf of a run's state becomes a tuple of
    scalars (blocks hold their vectors natively as tuples of scalars already; this catches the
    vector leaves of user blocks).

    Why: under ``vmap`` a vector leaf is an array (B, n) with the short axis minor, and every step
    then runs reductions, concatenates and selects over that minor axis as separate kernels;
    split, each scalar is one batch-contiguous (B,) array and a step is a few fused element-wise
    loops.
    """
    leaves, treedef = jax.tree.flatten(state)
    parts = [tuple(jnp.split(x.reshape(-1), x.size)) if _splittable(x) else x for x in leaves]
    parts = [tuple(p.reshape(()) for p in x) if isinstance(x, tuple) else x for x in parts]
    shapes = [x.shape if _splittable(x) else None for x in leaves]
    return parts, (treedef, shapes)


def join_carry(parts, layout):
    treedef, shapes = layout
    leaves = [x if shp is None else jnp.stack(x).reshape(shp) for x, shp in zip(parts, shapes)]
    return jax.tree.unflatten(treedef, leaves)


# The time scan of a loop whose split carry has at most this many leaves is unrolled twice by
# default (simulate ``unroll=None``) in a call of at least UNROLL_MIN_SEED_STEPS seed-steps.
# Measured on the AMD EPYC AVX2 VM, float32, one process, results bit-equal (docs/scale.md,
# "Unrolling"): the benchmark loop FFDL(3,3) (29 leaves) 53 -> 43 kernels per step (the window
# shifts become renames between the two steps instead of copies), 1.16-1.22x the throughput at
# B = 64 and 1024, compile +0.5-1.3 s under load (3.0 -> 4.4 s); the Lv.2 autopilot (100 leaves)
# 450 -> 416 kernels per sample but 0.58x the throughput and +33 % compile (a body twice as
# large). The seed-step floor keeps short calls (tests, single studies) at the shorter compile:
# ~2^24 seed-steps is where ~20 % of a run at ~2e7 seed-steps/s repays a second of compile.
UNROLL_MAX_LEAVES = 64
UNROLL_MIN_SEED_STEPS = 2**24


def auto_unroll(carry, checkpoint: bool) -> int:
    """Default ``lax.scan`` unroll of a run's time scan in a long call: 2 for a small split carry
    (:data:`UNROLL_MAX_LEAVES`) in the forward pass, else 1 (a checkpointed step is
    differentiated: not measured unrolled, left as it was)."""
    return 2 if not checkpoint and len(jax.tree.leaves(carry)) <= UNROLL_MAX_LEAVES else 1


def time_block(K: int, xs) -> int:
    """Steps per block of :func:`scan_blocks`: the per-step inputs of a block fit
    :data:`SMALL_BUFFER_BYTES` (128 steps of one float32 input); a divisor of ``K`` in the upper
    half of that range if there is one (no tail scan: one copy of the step less to compile)."""
    itemsize = max([jnp.dtype(x.dtype).itemsize * max(1, x[0].size) for x in jax.tree.leaves(xs)] or [4])
    cap = max(1, SMALL_BUFFER_BYTES // max(itemsize, 4))
    return next((b for b in range(cap, cap // 2, -1) if K % b == 0), cap)


def scan_blocks(body, carry, xs, K: int, unroll: int, block: int, remat: bool = False):
    """``lax.scan(body, carry, xs)`` over ``K`` steps as an outer scan over blocks of ``block``
    steps (and a shorter tail). Same steps in the same order; outputs as from one scan.

    ``remat``: ``jax.checkpoint`` the outer body too (nested rematerialisation, the √K scheme of
    reverse mode: the forward pass stores the carry at the ``K / block`` block boundaries only,
    the backward pass recomputes each block's steps; memory O((K/block + block) · carry) instead of
    O(K · carry), one more forward pass of work). Values are unchanged.

    Why: XLA:CPU's thunk executor runs a loop body's kernels one after the other on the calling
    thread only if every buffer they touch is at most 512 bytes; otherwise it dispatches
    independent kernels to its thread pool, and for a body of ~40 small kernels that
    synchronization costs more than the kernels (measured: ~2x at B = 64 on 2 cores). A plain
    scan reads its per-step inputs from arrays of length K, so its body is never "small"; a
    block's inputs are.
    """
    n_blk, tail = divmod(K, block)
    if n_blk <= 1 and tail == 0 or n_blk == 0:
        return jax.lax.scan(body, carry, xs, unroll=unroll)
    head = n_blk * block
    blocks = jax.tree.map(lambda a: a[:head].reshape((n_blk, block) + a.shape[1:]), xs)

    def outer(c, xb):
        return jax.lax.scan(body, c, xb, unroll=unroll)

    if remat:
        outer = jax.checkpoint(outer, prevent_cse=False)
    carry, ys = jax.lax.scan(outer, carry, blocks)
    ys = jax.tree.map(lambda a: a.reshape((head,) + a.shape[2:]), ys)
    if tail:
        carry, ys_tail = jax.lax.scan(body, carry, jax.tree.map(lambda a: a[head:], xs), unroll=unroll)
        ys = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), ys, ys_tail)
    return carry, ys


def auto_chunk_size(B: int, dtype=jnp.float32) -> int:
    """Default seed chunk of :func:`mfacjax.sim.simulate`: as many runs as fit a 512-byte buffer
    of ``dtype`` (128 in float32, 64 in float64), or ``B`` if that is smaller (no chunking).

    Why: a step is ~40 small element-wise kernels over the batch; buffers of 128 float32 runs are
    small enough that XLA:CPU runs them sequentially on one thread and keeps them in L1; larger
    chunks are dispatched to the thread pool and, for B of several thousands, spill the per-step
    working set out of L2 (measured: a plain batch of 16384 ran at ~0.6x the throughput of 1024,
    chunks of 128 at ~1x).
    """
    return min(B, max(1, SMALL_BUFFER_BYTES // jnp.dtype(dtype).itemsize))
