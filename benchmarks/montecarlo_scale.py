#!/usr/bin/env python
"""Monte Carlo at scale: the streamed ``mfacjax montecarlo`` against one large in-memory batch.

Workload: the paper benchmark with FFDL(3,3) (``mfacjax montecarlo --scenario benchmark``: K = 700,
the paper's gains, measurement noise of scenario 2 (SNR 90 dB), lost-tracking guard, float32),
metrics only. Every run draws its own noise, so every seed is a distinct computation.

Measured, each in its own subprocess (so that each peak RSS is that of one process):

1. in-memory: ``simulate(loop, params, seed_keys(0, B), xs, save=METRICS_ONLY)`` for one batch of
   ``--inmem-seeds`` seeds, first call (compile + run) and a second, timed call: seed-steps/s;
2. streamed: the CLI ``mfacjax montecarlo --scenario benchmark --seeds N`` (N = 10⁶ by default):
   end-to-end wall time of the process, the chunk loop's steady seed-steps/s (the chunks after
   the first, which compiles; as recorded in its ``montecarlo.json``), peak RSS (``VmHWM``);
3. in-memory again (the machine is shared: load drifts; both are reported), and the same loop
   without measurement noise, every run its own copy of the gains (the workload of
   ``closed_loop.py``): what the per-step noise draws cost;
4. interleaved, in one process: the in-memory batch and the streamed run of the same seeds
   (chunk 65 536), alternating three times — both under the same load; the median ratio;
5. ``lv2``: the CLI with ``--scenario lv2`` for ``--lv2-seeds`` seeds (one chunk), its throughput,
   and the wall time of 10⁵ seeds extrapolated from it (stated as an extrapolation).

The load average (``/proc/loadavg``) is recorded before and after every step.

Usage: ``python benchmarks/montecarlo_scale.py --out benchmarks/results/montecarlo_scale.json``
(``--quick``: 10⁵ benchmark seeds, 16 lv2 seeds, K_lv2 = 600).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

INMEM = r"""
import json, sys, time, jax, jax.numpy as jnp
from mfacjax import scenarios
from mfacjax.studies.montecarlo import peak_rss_mib
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate
B, variant = int(sys.argv[1]), sys.argv[2]
axis = None
if variant == "noisy":
    loop, params, xs = scenarios.get("benchmark").build("ffdl")
else:  # the same loop without measurement noise; every run its own copy of the gains (as in closed_loop.py)
    from mfacjax import Environment, ffdl, siso
    from mfacjax.plants import get_plant
    from mfacjax.references import paper_reference
    from mfacjax.scenarios.paper import BENCHMARK_TRACKING, Gains
    c = ffdl(3, 3)
    loop = siso(get_plant("paper"), c, None, Environment("none", noise=False), y_bound=1e3, tracking=BENCHMARK_TRACKING)
    p = loop.params(Gains().params(c, jnp.float32))
    params = p._replace(controller=jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), p.controller))
    axis = p._replace(plant=None, controller=0, observer=None, env=None)
    xs = loop.inputs(jnp.asarray(paper_reference(700), jnp.float32))
keys = seed_keys(0, B)
run = lambda: jax.block_until_ready(simulate(loop, params, keys, xs, save=METRICS_ONLY, params_axis=axis))
t = time.perf_counter(); r = run(); first = time.perf_counter() - t
t = time.perf_counter(); r = run(); dt = time.perf_counter() - t
print(json.dumps({"variant": variant, "seeds": B, "steps": 700, "first_call_s": first, "run_s": dt,
                  "seed_steps_per_s": B * 700 / dt, "failed": int((r.status != 0).sum()),
                  "peak_rss_mib": peak_rss_mib()}))
"""


INTERLEAVED = r"""
import json, sys, time, jax
from mfacjax import scenarios
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate
from mfacjax.sim.streaming import stream
B, C, R = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
loop, params, xs = scenarios.get("benchmark").build("ffdl")
keys = seed_keys(0, B)
run = lambda: jax.block_until_ready(simulate(loop, params, keys, xs, save=METRICS_ONLY))
run()
stream(loop, params, xs, C, chunk=C, progress=False)  # compiles the chunk
rows = []
for _ in range(R):  # alternate, so that both see the same load
    t = time.perf_counter(); run(); a = B * 700 / (time.perf_counter() - t)
    s = stream(loop, params, xs, B, chunk=C, progress=False)
    rows.append({"inmemory": a, "streamed": B * 700 / s.wall_s})
print(json.dumps({"seeds": B, "chunk": C, "repeats": rows}))
"""


def interleaved(B: int, C: int, R: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", INTERLEAVED, str(B), str(C), str(R)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    ratios = sorted(r["streamed"] / r["inmemory"] for r in rec["repeats"])
    rec["ratio_median"] = ratios[len(ratios) // 2]
    rec["loadavg_after"] = loadavg()
    return rec


def loadavg() -> list[float]:
    return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except OSError:
        return ""


def inmem(B: int, variant: str = "noisy") -> dict:
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", INMEM, str(B), variant], capture_output=True, text=True, cwd=ROOT, check=True
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec["process_wall_s"] = time.perf_counter() - t
    rec["loadavg_after"] = loadavg()
    return rec


def cli(args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "mfacjax.cli", "montecarlo", *args, "--no-plot", "--out", tmp]
        t = time.perf_counter()
        subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
        wall = time.perf_counter() - t
        d = json.loads((Path(tmp) / "montecarlo.json").read_text())
    ctrl = next(iter(d["controllers"].values()))
    s = ctrl["points"][0]["summary"]
    main = "rmse" if "rmse" in s else "cross_track_rmse_m"
    return {
        "command": "mfacjax montecarlo " + " ".join(args),
        "seeds": d["config"]["seeds"],
        "steps": d["config"]["steps"],
        "chunk": d["config"]["chunk"],
        "process_wall_s": wall,
        "study_wall_s": d["wall_s"],
        "first_chunk_s": ctrl["first_chunk_s"],
        "chunk_loop_s": ctrl["wall_s"],
        "chunks": ctrl["chunks_run"],
        "seed_steps_per_s": d["throughput_seed_steps_per_s"],
        "peak_rss_mib": d["peak_rss_mib"],
        "failure_probability": s["failure_probability"]["any"],
        main: s[main],
        "loadavg_after": loadavg(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1_000_000)
    ap.add_argument("--inmem-seeds", type=int, default=262_144)
    ap.add_argument("--lv2-seeds", type=int, default=64)
    ap.add_argument("--lv2-steps", type=int, default=4200)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    if a.quick:
        a.seeds, a.inmem_seeds, a.lv2_seeds, a.lv2_steps = 100_000, 65_536, 16, 600
    from mfacjax.sim import write_text_atomic
    from mfacjax._io import jsonable, versions

    from closed_loop import machine_info  # CPU model and SIMD width, as every benchmark

    rec: dict = {
        "benchmark": "montecarlo_scale", "command": " ".join([sys.executable, *sys.argv]), "versions": versions(),
        "machine": machine_info() | {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                                     "uptime_before": uptime()},
        "loadavg_before": loadavg(),
    }
    print(f"load before: {rec['loadavg_before']}", file=sys.stderr)
    rec["inmemory_before"] = inmem(a.inmem_seeds)
    print("in-memory:", rec["inmemory_before"], file=sys.stderr)
    rec["streamed"] = cli(["--scenario", "benchmark", "--seeds", str(a.seeds)])
    print("streamed:", rec["streamed"], file=sys.stderr)
    rec["inmemory_after"] = inmem(a.inmem_seeds)
    print("in-memory:", rec["inmemory_after"], file=sys.stderr)
    # the fair comparison: in one process, alternating, same load (streamed wall time of all its
    # chunks, none compiling: the chunk shape was compiled before)
    rec["interleaved"] = interleaved(a.inmem_seeds, 65536 if not a.quick else 16384, 3)
    print("interleaved:", rec["interleaved"], file=sys.stderr)
    rec["inmemory_noise_free"] = inmem(a.inmem_seeds, "noise_free")
    print("in-memory, noise-free:", rec["inmemory_noise_free"], file=sys.stderr)
    best_inmem = max(rec["inmemory_before"]["seed_steps_per_s"], rec["inmemory_after"]["seed_steps_per_s"])
    # two chunks: the second gives the steady rate (the first compiles)
    rec["lv2_measured"] = cli(
        ["--scenario", "lv2", "--seeds", str(2 * a.lv2_seeds), "--chunk", str(a.lv2_seeds), "--steps", str(a.lv2_steps)]
    )
    print("lv2:", rec["lv2_measured"], file=sys.stderr)
    rate = rec["lv2_measured"]["seed_steps_per_s"]
    rec["lv2_1e5_extrapolated"] = {
        "seeds": 100_000,
        "steps": 4200,
        "from": f"the second chunk of {a.lv2_seeds} seeds × {a.lv2_steps} steps measured above (same machine, same "
                "load)",
        "chunk_loop_s": 1e5 * 4200 / rate,
        "hours": 1e5 * 4200 / rate / 3600,
        "note": "extrapolated, not run: linear in seeds (chunks are independent); the measured rate already includes "
                "batching over the chunk",
    }
    s = rec["streamed"]
    rec["targets"] = {
        "throughput_ratio_interleaved": {
            "value": rec["interleaved"]["ratio_median"],
            "target": ">= 0.9",
            "met": rec["interleaved"]["ratio_median"] >= 0.9,
            "against": "in-memory batch of the same seeds, alternating in one process (median of 3)",
        },
        "throughput_ratio_streamed_over_inmemory": {
            "value": s["seed_steps_per_s"] / best_inmem,
            "target": ">= 0.9",
            "met": s["seed_steps_per_s"] / best_inmem >= 0.9,
            "against": "the faster of the two in-memory measurements",
        },
        "peak_rss_mib": {"value": s["peak_rss_mib"], "target": "< 1024", "met": s["peak_rss_mib"] < 1024},
        "wall_1e6_s": {
            "value": s["process_wall_s"],
            "target": "10–15 s at ~7e7 seed-steps/s (noise-free rate)",
            "met": s["process_wall_s"] <= 15.0,
        },
    }
    rec["loadavg_after"] = loadavg()
    rec["machine"]["uptime_after"] = uptime()
    text = json.dumps(jsonable(rec), indent=1, allow_nan=False)
    if a.out:
        write_text_atomic(a.out, text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
