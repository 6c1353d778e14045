#!/usr/bin/env python
"""What each AUV model choice costs: kernels and bytes per sample of the compiled step, and the
Lv.2 autopilot's throughput, for the variants of ``benchmarks/accuracy_budget.py``, in one
process with the variants' repeats interleaved (they see the same machine load).

* Kernels/bytes per sample (:mod:`hlo_count`): ``jit(vmap(step))`` of one sample at the chunk
  size ``simulate`` uses (128 runs in float32), loops expanded by their trip counts: the vehicle
  + ocean open-loop step (:class:`mfacjax.loops.open_loop.OpenLoop`) and the whole guarded Lv.2
  autopilot step (IESO-FFDL, ocean with noise).
* Throughput: ``mfacjax.sim.simulate`` of the Lv.2 autopilot, float32, ``--B`` seeds × ``--K``
  samples, ``SaveAt(steps=False)``; seed-steps/s = B·K / time, best of ``--repeats``.

    python benchmarks/model_cost.py --out benchmarks/results/model_cost.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from closed_loop import machine_info  # noqa: E402

VARIANTS = ("before", "sub1_lagrk4", "default", "waves_E16")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--B", type=int, default=1024)
    ap.add_argument("--K", type=int, default=420)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cpu", choices=("cpu", "gpu"), help="JAX platform to run on")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cuda" if a.device == "gpu" else "cpu")
    import jax
    import jax.numpy as jnp

    import hlo_count
    from accuracy_budget import CANDIDATES, lv2_autopilot
    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.loops.open_loop import OpenLoop
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV
    from mfacjax.sim import SaveAt, seed_keys, simulate

    dt = jnp.float32
    names = a.variants.split(",")
    info = machine_info()
    info.update(jax=jax.__version__, backend=jax.default_backend(), load_average_at_start=list(os.getloadavg()))
    chunk = 128
    rows: dict = {}
    runs = {}
    for name in names:
        vcfg, ocfg = CANDIDATES[name]
        veh, oc = AUV("tsea1", **vcfg), Ocean(**ocfg)
        # vehicle + ocean open loop, one sample, a chunk of runs
        ol = OpenLoop(veh, Ocean(noise=False, **ocfg))
        pv = veh.params(0.1, dtype=dt)
        po = ol.ocean.params(sample_time=0.1, dtype=dt)
        olp = ol.params(pv, po, veh.init(pv, down=4.0, u=1.2, rpm=1500.0))
        xs = ol.inputs(jnp.full((1,), 0.05, dt), jnp.zeros((1,), dt), jnp.full((1,), 1500.0, dt), dtype=dt)
        x0 = jax.tree.map(lambda v: v[0], xs)
        keys = seed_keys(0, chunk)
        s_ol = jax.vmap(lambda k: ol.init(olp, k))(keys)
        c_ol = hlo_count.step_cost(jax.vmap(lambda s: ol.step(olp, s, x0)), s_ol)
        # the whole autopilot
        loop = lv2_autopilot(vehicle=veh, ocean=oc)
        params = loop.params(waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=dt)
        xa = loop.inputs(1, dtype=dt)
        xa0 = jax.tree.map(lambda v: v[0], xa)
        s_ap = jax.vmap(lambda k: loop.init(params, k))(keys)
        c_ap = hlo_count.step_cost(jax.vmap(lambda s: loop.step(params, s, xa0)), s_ap)
        rows[name] = dict(vehicle=vcfg, ocean=ocfg, per_sample_chunk=chunk,
                          open_loop=dict(kernels=c_ol["kernels"], bytes=c_ol["bytes"],
                                         loops_without_trip_count=c_ol["loops_without_trip_count"]),
                          autopilot=dict(kernels=c_ap["kernels"], bytes=c_ap["bytes"],
                                         loops_without_trip_count=c_ap["loops_without_trip_count"]),
                          times_s=[])
        big_keys = seed_keys(0, a.B)
        xs_k = loop.inputs(a.K, dtype=dt)
        save = SaveAt(steps=False)

        def call(loop=loop, params=params, xs_k=xs_k):
            r = simulate(loop, params, big_keys, xs_k, save=save)
            return jax.block_until_ready(r.metrics)

        t0 = time.perf_counter()
        call()
        rows[name]["first_call_s"] = time.perf_counter() - t0
        runs[name] = call
        print(f"{name:12s} open loop {c_ol['kernels']:5d} kernels {c_ol['bytes'] / 2**20:7.2f} MiB | autopilot "
              f"{c_ap['kernels']:5d} kernels {c_ap['bytes'] / 2**20:7.2f} MiB per sample (chunk {chunk}) | first call "
              f"{rows[name]['first_call_s']:.1f} s", flush=True)
    loads = []
    for _ in range(a.repeats):  # interleaved
        loads.append(os.getloadavg()[0])
        for name in names:
            t0 = time.perf_counter()
            runs[name]()
            rows[name]["times_s"].append(time.perf_counter() - t0)
    base = min(rows[names[0]]["times_s"])
    for name in names:
        r = rows[name]
        r["seed_steps_per_s"] = a.B * a.K / min(r["times_s"])
        r["speedup_vs_first"] = base / min(r["times_s"])
        print(f"{name:12s} {r['seed_steps_per_s']:10.0f} seed-steps/s  x{r['speedup_vs_first']:.2f} vs {names[0]}  "
              f"(times {['%.2f' % t for t in r['times_s']]})", flush=True)
    res = dict(benchmark="AUV model choices: kernels/bytes per sample and Lv.2 autopilot throughput",
               command=" ".join([os.path.relpath(sys.executable), os.path.relpath(sys.argv[0])] + sys.argv[1:]),
               B=a.B, K=a.K, dtype="float32", repeats=a.repeats, machine=info, load_1min_per_repeat=loads,
               kernel_definition=hlo_count.__doc__.strip().split("\n\n")[0], variants=rows)
    res["machine"]["load_average_at_end"] = list(os.getloadavg())
    if a.out:
        with open(a.out, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
