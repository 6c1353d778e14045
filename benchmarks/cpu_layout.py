#!/usr/bin/env python
"""Chunk size and time-scan unroll per workload on this CPU, measured in one process.

Two workloads, float32, one program on one thread (``jit`` of ``simulate``, so no host-thread
split), every variant compiled first and then timed in interleaved rounds (best of
``--rounds``), with the process CPU time beside the wall time (on a shared machine the wall time
includes the other jobs' load; CPU time per seed-step is the load-independent figure):

* ``bench``: the benchmark loop FFDL(3,3) on the paper plant, K = 700 (``closed_loop.Workload``),
  B = ``--bench-batch``;
* ``autopilot``: the guarded Lv.2 autopilot (``autopilot.Setup``), K = ``--autopilot-steps``,
  B = ``--autopilot-batch``.

Per variant (chunk size, unroll): kernels and bytes per step from the compiled HLO
(``hlo_count``; per chunk, i.e. the work of one chunk's step), compile time, seed-steps/s, CPU
seconds per 10⁶ seed-steps, bit-equality of the metrics with the first variant. The chosen
values live in ``mfacjax/sim/_xla_cpu.py`` (``auto_chunk_size``, ``auto_unroll``).

Usage: ``python benchmarks/cpu_layout.py --out benchmarks/results/cpu_layout.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))

from closed_loop import machine_info  # noqa: E402


def _variants(spec: str) -> list[tuple[int, int]]:
    """``"64x1,128x1,128x2"`` -> [(chunk, unroll), ...]."""
    return [tuple(int(v) for v in item.split("x")) for item in spec.split(",")]


def measure(name: str, B: int, K: int, make, variants, rounds: int) -> dict:
    """``make(chunk, unroll) -> (fn, args, metric)``: compile each variant, then interleaved timing."""
    import jax

    import hlo_count

    built = {}
    for chunk, unroll in variants:
        fn, args, metric = make(chunk, unroll)
        t0 = time.perf_counter()
        c = jax.jit(fn).lower(*args).compile()
        comp = time.perf_counter() - t0
        cnt = hlo_count.count(c.as_text())
        out = jax.block_until_ready(c(*args))
        built[(chunk, unroll)] = dict(c=c, args=args, compile_s=comp, kernels=cnt["kernels"], bytes=cnt["bytes"],
                                      metric=np.asarray(metric(out)), best=float("inf"), cpu=float("inf"))
    for _ in range(rounds):
        for v in built.values():
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(v["c"](*v["args"]))
            t, c = time.perf_counter() - t0, time.process_time() - c0
            if t < v["best"]:
                v["best"], v["cpu"] = t, c
    first = next(iter(built.values()))["metric"]
    rows = []
    for (chunk, unroll), v in built.items():
        n_chunks = -(-B // chunk)
        rows.append(
            dict(
                workload=name,
                B=B,
                K=K,
                chunk=chunk,
                unroll=unroll,
                compile_s=v["compile_s"],
                kernels_per_step_per_chunk=v["kernels"] / K / n_chunks,
                bytes_per_step_per_chunk=v["bytes"] / K / n_chunks,
                seed_steps_per_s=B * K / v["best"],
                cpu_s_per_1e6_seed_steps=v["cpu"] / (B * K) * 1e6,
                metrics_bit_equal_to_first=bool(np.array_equal(v["metric"], first, equal_nan=True)),
                load_average=list(os.getloadavg()),
            )
        )
        r = rows[-1]
        print(
            f"{name:9s} B={B:5d} chunk={chunk:5d} unroll={unroll} kernels/step/chunk "
            f"{r['kernels_per_step_per_chunk']:6.1f} "
            f"bytes {r['bytes_per_step_per_chunk']:9.0f} compile {r['compile_s']:5.1f}s "
            f"{r['seed_steps_per_s'] / 1e6:7.3f}M seed-steps/s "
            f"cpu {r['cpu_s_per_1e6_seed_steps']:.3f} s/1e6 equal {r['metrics_bit_equal_to_first']} load "
            f"{r['load_average'][0]:.1f}",
            flush=True,
        )
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "results", "cpu_layout.json"))
    ap.add_argument("--bench-batch", type=int, default=1024)
    ap.add_argument("--bench-variants", default="32x1,64x1,128x1,256x1,1024x1,128x2,128x4")
    ap.add_argument("--autopilot-batch", type=int, default=512)
    ap.add_argument("--autopilot-steps", type=int, default=100)
    ap.add_argument("--autopilot-variants", default="64x1,128x1,256x1")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--workloads", default="bench,autopilot")
    ap.add_argument("--device", default="cpu", choices=("cpu", "gpu"), help="JAX platform")
    a = ap.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cuda" if a.device == "gpu" else "cpu")
    load0 = list(os.getloadavg())
    import jax

    rows = []
    if "bench" in a.workloads:
        import closed_loop as CL

        w = CL.Workload(700)
        B = a.bench_batch
        keys, params = w.sim.seed_keys(0, B), w.batched_params(B)

        def make_bench(chunk, unroll):
            fwd = w.forward_fn(B, chunk, unroll)
            return fwd, (params, keys), lambda out: out[0]["rmse"]

        rows += measure("bench", B, w.K, make_bench, _variants(a.bench_variants), a.rounds)
    if "autopilot" in a.workloads:
        import autopilot as AP

        from mfacjax.sim import SaveAt, simulate

        s = AP.Setup(a.autopilot_batch, a.autopilot_steps, "float32")
        save = SaveAt(steps=False)

        def make_ap(chunk, unroll):
            def fn(p, k, x):
                r = simulate(s.loop, p, k, x, save=save, chunk_size=chunk, unroll=unroll)
                return r.metrics["cross_track_rmse"], r.status

            return fn, (s.params, s.keys, s.xs), lambda out: out[0]

        rows += measure(
            "autopilot", a.autopilot_batch, a.autopilot_steps, make_ap, _variants(a.autopilot_variants), a.rounds
        )
    res = dict(benchmark="chunk size and unroll per workload, one program on one thread, float32, interleaved rounds",
               command=" ".join([os.path.relpath(sys.executable)] + sys.argv), rows=rows,
               machine=machine_info() | dict(backend=jax.default_backend(), load_average_at_start=load0,
                                             load_average_at_end=list(os.getloadavg())),
               versions=dict(jax=jax.__version__, numpy=np.__version__))
    from mfacjax.sim import write_text_atomic

    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    write_text_atomic(a.out, json.dumps(res, indent=1))
    print("wrote", a.out)


if __name__ == "__main__":
    main()
