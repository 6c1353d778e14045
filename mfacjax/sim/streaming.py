"""Streaming Monte Carlo: millions of seeds in jitted chunks from a host loop, metrics only.

:func:`stream` runs ``P × N`` rollouts (``P`` parameter points, e.g. a sweep, times ``N`` seeds)
as a host loop over chunks of ``C`` runs. Each chunk is one concrete call of
:func:`~mfacjax.sim.simulate` on arrays of the same shapes (compiled once, at the first chunk;
every core used as ``simulate`` uses them), its keys ``fold_in(key(seed), i)`` and parameter
points computed by one small jitted function of the chunk's first run index, so run ``(p, i)`` draws
from ``seed_keys(seed, N)[i]`` whatever the chunk size (the same seeds at every point: common
random numbers). Only metrics, status and ``k_fail`` leave a chunk (``SaveAt(steps=False)``):
memory is the per-seed metrics (a few bytes per seed and metric, kept to give exact quantiles and
the worst seeds) plus one chunk, independent of the horizon and of ``N`` otherwise.

With a ``store`` directory every finished chunk is written atomically to
``store/chunk_<i>.npz`` next to a manifest (``store/stream.json``: the configuration's
fingerprint); a run interrupted at any point resumes (``resume=True``) from its last finished
chunk and gives the same per-seed arrays as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax._validate import check_int
from mfacjax.sim.montecarlo import _axes, _is_none, simulate
from mfacjax.sim.result import save_npz, write_text_atomic
from mfacjax.sim.rollout import METRICS_ONLY, as_inputs, horizon

MANIFEST = "stream.json"
#: Default chunk: large enough that the host loop costs nothing measurable (2**16 runs × 700
#: steps of the noisy benchmark take ~4 s on 2 cores), small enough that a chunk's buffers stay a
#: few MiB.
DEFAULT_CHUNK = 65536


def balanced_chunk(total: int, target: int = DEFAULT_CHUNK, multiple: int = 128) -> int:
    """The chunk for ``total`` runs closest to ``target`` that wastes little padding: as many
    chunks as ``target`` needs, equal in size, rounded up to a multiple of ``multiple`` (the
    seed chunk of :func:`~mfacjax.sim.simulate`). 10⁶ runs → 16 chunks of 62 592 (0.15 %
    padding) instead of 16 of 65 536 (4.9 %)."""
    check_int("total", total, 1)
    check_int("target", target, 1)
    n = -(-total // target)
    c = -(-total // n)
    return min(-(-c // multiple) * multiple, max(target, c))


@dataclasses.dataclass(frozen=True)
class StreamResult:
    """Per-run arrays of a streamed batch, shape (P, N): point ``p``, seed ``i``.

    metrics: loop metric name → float array (P, N); status, k_fail: int32 (P, N).
    chunk_s: wall time of each chunk computed in this call (the first includes compilation);
    chunks_run / chunks_resumed: chunks computed now / read back from ``store``.
    """

    metrics: dict[str, np.ndarray]
    status: np.ndarray
    k_fail: np.ndarray
    steps: int
    chunk: int
    chunk_s: tuple[float, ...]
    chunks_run: int
    chunks_resumed: int

    @property
    def wall_s(self) -> float:
        """Wall time of the chunks computed in this call, compilation included."""
        return float(sum(self.chunk_s))

    @property
    def seed_steps_per_s(self) -> float:
        """Steady-state throughput: computed runs (a padded last chunk counts whole) × K per second
        over the chunks after the first (the first compiles); with a single chunk, that chunk,
        compilation included. NaN if none ran."""
        if not self.chunk_s:
            return math.nan
        t = self.chunk_s[1:] or self.chunk_s
        return len(t) * self.chunk * self.steps / sum(t)


def _leaf_axes(params: Any, params_axis: Any) -> tuple | None:
    """``params_axis`` as one axis (``None``/``0``) per params leaf, in ``jax.tree.leaves(params)``
    order: a hashable static argument even when the params tree holds dicts."""
    if params_axis is None:
        return None
    shared = -1  # stands for None: a None leaf would vanish from the flattened tree
    per_leaf = jax.tree.map(lambda ax, sub: jax.tree.map(lambda _: shared if ax is None else ax, sub),
                            _axes(params_axis, params), params, is_leaf=_is_none)
    return tuple(None if a == shared else a for a in jax.tree.leaves(per_leaf))


def n_points(params: Any, params_axis: Any) -> int:
    """Number of parameter points ``P``: the common leading size of the leaves batched by
    ``params_axis`` (1 when nothing is batched)."""
    axes = _leaf_axes(params, params_axis)
    if axes is None or all(a is None for a in axes):
        return 1
    sizes = {
        int(jnp.shape(x)[0]) if jnp.ndim(x) else 0 for ax, x in zip(axes, jax.tree.leaves(params)) if ax is not None
    }
    if len(sizes) != 1 or 0 in sizes:
        raise ValueError(
            "params_axis: the batched parameter leaves must share one leading size (the points), got sizes "
            f"{sorted(sizes)}"
        )
    return sizes.pop()


def _chunk_axis(params: Any, axes: tuple | None) -> Any:
    """``params_axis`` of a chunk for :func:`simulate` (static, so hashable): the per-leaf axes as
    a tree; ``0`` (every leaf batched) when that tree holds dicts (the autopilot's params)."""
    if axes is None:
        return None
    tree = jax.tree.unflatten(jax.tree.structure(params), list(axes))
    try:
        hash(tree)
    except TypeError:
        return 0
    return tree


@functools.partial(jax.jit, static_argnames=("chunk", "axes", "batch_all"))
def _chunk_inputs(params, base, start, seeds, *, chunk, axes, batch_all):
    """Keys and parameters of runs ``start … start + chunk − 1`` of the flattened (point, seed)
    index space: run ``g`` is seed ``g mod N`` (key ``fold_in(key(seed), g mod N)``, as
    :func:`~mfacjax.sim.seed_keys`) at point ``g div N``."""
    g = start + jnp.arange(chunk, dtype=jnp.int32)
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(base, (g % seeds).astype(jnp.uint32))
    if axes is None:
        return keys, params
    leaves, treedef = jax.tree.flatten(params)
    P = next(int(x.shape[0]) for ax, x in zip(axes, leaves) if ax is not None)
    point = jnp.minimum(g // seeds, P - 1)  # the padded tail of the last chunk repeats the last point
    leaves = [x[point] if ax is not None else (jnp.broadcast_to(x, (chunk,) + jnp.shape(x)) if batch_all else x)
              for ax, x in zip(axes, leaves)]
    return keys, jax.tree.unflatten(treedef, leaves)


def fingerprint_of(params: Any, xs: Any, **config: Any) -> str:
    """SHA-256 of the configuration: ``config`` (JSON) and the bytes of every params/xs leaf."""
    h = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode())
    for leaf in jax.tree.leaves((params, xs)):
        a = np.asarray(leaf)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _bar(total: int, progress: bool | Callable[[int, int, float], None], desc: str = "montecarlo"):
    """``update(done, seconds)``, ``close()``: tqdm on a terminal, one line per chunk otherwise."""
    if callable(progress):
        return (lambda done, dt: progress(done, total, dt)), (lambda: None)
    if not progress:
        return (lambda done, dt: None), (lambda: None)
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="seed", unit_scale=True, desc=desc, smoothing=0.3)
        last = [0]

        def update(done: int, dt: float) -> None:
            bar.update(done - last[0])
            last[0] = done

        return update, bar.close
    t0 = time.perf_counter()
    shown = [-math.inf]

    def line(done: int, dt: float) -> None:
        el = time.perf_counter() - t0
        if done < total and el - shown[0] < 5.0:  # a line every 5 s at most (logs stay short)
            return
        shown[0] = el
        rate = done / el if el > 0 else math.nan
        eta = (total - done) / rate if rate > 0 else math.nan
        print(f"{desc}: {done}/{total} runs, {rate:.3g} seeds/s, ETA {eta:.0f} s", file=sys.stderr, flush=True)

    return line, lambda: None


def stream(
    loop: Any,
    params: Any,
    xs: Any,
    seeds: int,
    *,
    seed: int = 0,
    chunk: int = DEFAULT_CHUNK,
    params_axis: Any = None,
    store: str | Path | None = None,
    resume: bool = False,
    config: dict[str, Any] | None = None,
    progress: bool | Callable[[int, int, float], None] = True,
    desc: str = "montecarlo",
) -> StreamResult:
    """Metrics of ``P × N`` rollouts of ``loop``, computed in chunks of ``chunk`` runs.

    Args:
      loop, params, xs: as for :func:`mfacjax.sim.simulate`.
      seeds: ``N`` ≥ 1; run ``(p, i)`` uses key ``seed_keys(seed, N)[i]`` at every point ``p``.
      seed: base seed ≥ 0.
      chunk: runs per jitted call ``C`` ≥ 1 (the last chunk is padded and the padding dropped);
        results do not depend on it.
      params_axis: ``None`` (one point) or a prefix tree with ``0`` at the leaves that hold one
        value per point along a leading axis of size ``P`` (``None`` elsewhere: shared).
      store: directory for the finished chunks and the manifest (created); ``None``: keep
        nothing on disk.
      resume: read back the chunks already in ``store`` (its manifest must hold the same
        fingerprint: same loop configuration, parameters, inputs, seeds and chunk) and compute
        only the rest. Without it an existing ``store`` is started afresh.
      config: JSON-able description of the loop configuration, part of the fingerprint (the
        parameters and inputs enter it by value).
      progress: ``True`` a bar (tqdm on a terminal, lines otherwise), ``False`` none, or
        ``callable(done_runs, total_runs, chunk_seconds)`` called after each finished chunk
        (after its file is written).
      desc: what the progress bar or line is labelled with (e.g. the controller).

    Returns:
      :class:`StreamResult` with per-run metrics, status and ``k_fail`` of shape (P, N).
    """
    check_int("seeds", seeds, 1)
    check_int("chunk", chunk, 1)
    check_int("seed", seed, 0)
    xs = as_inputs(xs)
    K = horizon(xs)
    P = n_points(params, params_axis)
    total = P * seeds
    if total >= 2**31 - chunk:
        raise ValueError(f"points × seeds = {total} must stay below 2**31 − chunk (int32 run index)")
    n_chunks = -(-total // chunk)
    fp = fingerprint_of(params, xs, config=config or {}, seeds=seeds, seed=seed, chunk=chunk, points=P, steps=K)
    done: dict[int, dict[str, np.ndarray]] = {}
    store = None if store is None else Path(store)
    if store is not None:
        if store.exists() and not store.is_dir():
            raise ValueError(f"store must be a directory, but {str(store)!r} is a file")
        store.mkdir(parents=True, exist_ok=True)
        done = _open_store(store, fp, n_chunks, resume, config)

    base = jax.random.key(seed)
    axes = _leaf_axes(params, params_axis)
    chunk_axis = _chunk_axis(params, axes)

    def run_chunk(i: int):
        # simulate is called concretely (not inside a jit of ours): it compiles once for the chunk
        # shape and spreads a concrete batch over every core (a traced call would stay one program).
        keys, p = _chunk_inputs(params, base, jnp.int32(i * chunk), jnp.int32(seeds), chunk=chunk, axes=axes,
                                batch_all=isinstance(chunk_axis, int))
        r = simulate(loop, p, keys, xs, save=METRICS_ONLY, params_axis=chunk_axis)
        return r.metrics, r.status, r.k_fail

    out_m: dict[str, np.ndarray] | None = None
    status = np.zeros(total, np.int32)
    k_fail = np.zeros(total, np.int32)

    def put(i: int, m: dict[str, np.ndarray], st: np.ndarray, kf: np.ndarray) -> None:
        nonlocal out_m
        if out_m is None:
            out_m = {k: np.empty(total, v.dtype) for k, v in m.items()}
        lo, hi = i * chunk, min(total, (i + 1) * chunk)
        for k, v in m.items():
            out_m[k][lo:hi] = v[: hi - lo]
        status[lo:hi] = st[: hi - lo]
        k_fail[lo:hi] = kf[: hi - lo]

    for i, arrays in done.items():
        put(
            i,
            {k[len("metric_") :]: v for k, v in arrays.items() if k.startswith("metric_")},
            arrays["status"],
            arrays["k_fail"],
        )
    todo = [i for i in range(n_chunks) if i not in done]
    update, close = _bar(total, progress, desc)
    finished = sum(min(total, (i + 1) * chunk) - i * chunk for i in done)
    times: list[float] = []
    try:
        if finished:
            update(finished, 0.0)
        for i in todo:
            tc = time.perf_counter()
            m, st, kf = jax.device_get(run_chunk(i))
            m = {k: np.asarray(v) for k, v in m.items()}
            st, kf = np.asarray(st), np.asarray(kf)
            n_i = min(total, (i + 1) * chunk) - i * chunk
            if store is not None:
                arrays = {f"metric_{k}": v[:n_i] for k, v in m.items()}
                save_npz(store / f"chunk_{i:06d}.npz", {**arrays, "status": st[:n_i], "k_fail": kf[:n_i]})
            put(i, m, st, kf)
            finished += n_i
            times.append(time.perf_counter() - tc)
            update(finished, times[-1])
    finally:
        close()
    metrics = {k: v.reshape(P, seeds) for k, v in (out_m or {}).items()}
    return StreamResult(
        metrics=metrics, status=status.reshape(P, seeds), k_fail=k_fail.reshape(P, seeds), steps=K, chunk=chunk,
        chunk_s=tuple(times), chunks_run=len(todo), chunks_resumed=len(done),
    )


def _open_store(
    store: Path, fp: str, n_chunks: int, resume: bool, config: dict | None
) -> dict[int, dict[str, np.ndarray]]:
    """Finished chunks to resume from (``{}`` for a fresh run, whose stale chunks are removed)."""
    manifest = store / MANIFEST
    if resume and manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != fp:
            raise ValueError(
                f"resume: {str(store)!r} holds chunks of a different configuration (fingerprint "
                f"{old.get('fingerprint', '?')[:12]}…, "
                f"this run {fp[:12]}…: loop, parameters, inputs, seeds, seed and chunk must all be the same); run "
                "without resume to start afresh"
            )
        done = {}
        for i in range(n_chunks):
            f = store / f"chunk_{i:06d}.npz"
            if f.exists():
                with np.load(f) as z:
                    done[i] = {k: z[k] for k in z.files}
        return done
    for f in store.glob("chunk_*.npz"):
        f.unlink()
    write_text_atomic(
        manifest, json.dumps({"fingerprint": fp, "chunks": n_chunks, "config": config}, indent=1, default=str)
    )
    return {}


def clear_store(store: str | Path) -> None:
    """Remove the chunk files and the manifest of a finished run (its results are assembled)."""
    store = Path(store)
    for f in store.glob("chunk_*.npz"):
        f.unlink()
    (store / MANIFEST).unlink(missing_ok=True)
    try:
        store.rmdir()
    except OSError:
        pass
