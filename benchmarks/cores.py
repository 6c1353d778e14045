#!/usr/bin/env python
"""Monte Carlo throughput on one core against every core of the host (issue 10, item 0).

The workload is ``benchmarks/closed_loop.py``'s: FFDL(3, 3)-MFAC on the paper benchmark, K = 700
steps, float32, ``save=METRICS_ONLY``, per-run copies of the controller gains (so that noise-free
runs are not collapsed by ``vmap``); with ``--noise`` also white measurement noise
(``Environment("none", noise=True)``, σ = 1e-5, one normal draw per step and run).

Every configuration runs in its own subprocess (what must be set before JAX starts can be set),
steady state, best of ``--repeats`` calls after a warm-up call; throughput in seed-steps/s =
B·K / wall time. The configurations:

* ``one_core``: the process pinned to one core (``os.sched_setaffinity``), default settings;
* ``single_program``: every core allowed, ``host_workers(1)`` (the driver before item 0: one
  program whose chunks run one after the other);
* ``threads`` (the default now): every core, ``simulate`` splits the batch over one host thread
  per core (``mfacjax.sim.montecarlo.host_workers``);
* ``devices``: ``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>``,
  ``simulate(..., devices=jax.devices())`` (the cached ``shard_map`` path);
* ``large_chunk``: every core, one program, ``chunk_size = B / cores`` (XLA:CPU's intra-op
  thread pool over large buffers);
* ``processes``: one process per core, each pinned to its core, ``jax.distributed`` on localhost
  (``mfacjax.sim.distributed.simulate``: each runs B / cores seeds, the metrics are gathered);
  the time is the slowest process's, gather included.

``--interleaved`` instead measures, in one process with every core allowed, single-program and
threaded calls alternately (``host_workers(1)`` / the default), best of ``--repeats`` each: on a
machine shared with other jobs this A/B is the robust one (both sides see the same load), and it
is added under ``"interleaved"`` to an existing ``--out`` file.

Usage: ``python benchmarks/cores.py --out benchmarks/results/cores.json`` then
``python benchmarks/cores.py --interleaved --out benchmarks/results/cores.json`` (``--quick``:
B = 1024, 16384 only, 3 repeats). The machine's load average is recorded with each result: the numbers
are only comparable between rows measured at a similar load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
K = 700
MODES = ("one_core", "single_program", "threads", "devices", "large_chunk", "processes")


def workload(B: int, noise: bool):
    """The closed-loop benchmark's workload (``closed_loop.Workload``: FFDL(3,3), K = 700, float32,
    every run its own copy of the gains), with 90 dB-like measurement noise if ``noise``."""
    import jax
    import jax.numpy as jnp

    from closed_loop import Workload
    from mfacjax import Environment, loops, plants, sim

    w = Workload(K)
    loop, p = w.loop, w.p
    if noise:
        loop = loops.siso(plants.PaperBenchmark(), w.ctrl, env=Environment("none", noise=True), y_bound=w.y_bound)
        p = loop.params(w.cp, env=loop.env.params(noise_std=1e-5, dtype=jnp.float32))
    params = p._replace(controller=jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), w.cp))
    return w, loop, params, sim.seed_keys(0, B)


def child(mode: str, B: int, noise: bool, repeats: int, proc: tuple | None = None) -> dict:
    ncores = len(os.sched_getaffinity(0))
    if mode == "one_core":
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    sys.path.insert(0, HERE)
    if mode == "processes":
        coord, n_proc, pid = proc
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[pid % ncores]})
        from mfacjax.sim import distributed

        distributed.initialize(coord, n_proc, pid)
    import jax
    import numpy as np

    from mfacjax import sim
    from mfacjax.sim import montecarlo

    w, loop, params, keys = workload(B, noise)
    kw = dict(save=sim.METRICS_ONLY, params_axis=w.axes)
    if mode in ("single_program", "devices", "large_chunk"):
        montecarlo.host_workers(1)
    if mode == "devices":
        kw["devices"] = jax.devices()
    if mode == "large_chunk":
        kw["chunk_size"] = B // ncores

    def call():
        r = sim.simulate(loop, params, keys, w.xs, **kw)
        return jax.block_until_ready(r.metrics["rmse"])

    if mode == "processes":
        from mfacjax.sim import distributed

        def call():
            return distributed.simulate(loop, params, keys, w.xs, **kw).metrics["rmse"]

    t0 = time.perf_counter()
    rmse = np.asarray(call())
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        ts.append(time.perf_counter() - t0)
    return {
        "mode": mode, "B": B, "noise": noise, "cores_allowed": len(os.sched_getaffinity(0)),
        "devices": len(jax.devices()), "host_workers": montecarlo.host_workers(),
        "seed_steps_per_s": B * K / min(ts), "times_s": ts, "first_call_s": first,
        "rmse_mean": float(np.mean(rmse)), "loadavg_1min": os.getloadavg()[0],
    }


def interleaved(B: int, noise: bool, repeats: int) -> dict:
    """Single program and threads alternately in this process (see the module docstring)."""
    sys.path.insert(0, HERE)
    import jax

    from mfacjax import sim
    from mfacjax.sim import montecarlo

    w, loop, params, keys = workload(B, noise)
    every = len(os.sched_getaffinity(0))

    def call(workers):
        montecarlo.host_workers(workers)
        r = sim.simulate(loop, params, keys, w.xs, save=sim.METRICS_ONLY, params_axis=w.axes)
        return jax.block_until_ready(r.metrics["rmse"])

    ts = {1: [], every: []}
    for wk in ts:
        call(wk)
    for _ in range(repeats):
        for wk in ts:
            t0 = time.perf_counter()
            call(wk)
            ts[wk].append(time.perf_counter() - t0)
    one, all_ = B * K / min(ts[1]), B * K / min(ts[every])
    return {"B": B, "noise": noise, "host_workers": every, "single_program_seed_steps_per_s": one,
            "threads_seed_steps_per_s": all_, "speedup": all_ / one, "times_single_s": ts[1],
            "times_threads_s": ts[every], "loadavg_1min": os.getloadavg()[0]}


def run_processes(B: int, noise: bool, repeats: int) -> dict:
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    n = len(os.sched_getaffinity(0))
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--child",
        "processes",
        "--B",
        str(B),
        "--repeats",
        str(repeats),
    ] + (["--noise"] if noise else [])
    procs = [
        subprocess.Popen(
            cmd + ["--proc", f"localhost:{port},{n},{i}"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(n)
    ]
    outs = [p.communicate(timeout=1200) for p in procs]
    for p, (o, e) in zip(procs, outs):
        if p.returncode:
            raise RuntimeError(f"processes B={B} noise={noise} failed:\n{e[-2000:]}")
    rows = [json.loads(o.strip().splitlines()[-1]) for o, _ in outs]
    slow = min(rows, key=lambda r: r["seed_steps_per_s"])
    return dict(slow, processes=n, per_process_seed_steps_per_s=[r["seed_steps_per_s"] for r in rows])


def run_child(mode: str, B: int, noise: bool, repeats: int) -> dict:
    if mode == "processes":
        return run_processes(B, noise, repeats)
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    if mode == "devices":
        env["XLA_FLAGS"] = (
            env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={os.cpu_count()}"
        ).strip()
    cmd = [sys.executable, os.path.abspath(__file__), "--child", mode, "--B", str(B), "--repeats", str(repeats)] + (
        ["--noise"] if noise else []
    )
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1200)
    if out.returncode:
        raise RuntimeError(f"{mode} B={B} noise={noise} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="write the results as JSON here (atomically)")
    ap.add_argument("--quick", action="store_true", help="B = 1024, 16384 and 3 repeats")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--interleaved", action="store_true", help="single program vs threads, alternately in one process")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--B", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--noise", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--proc", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        proc = None
        if args.proc:
            coord, n, i = args.proc.rsplit(",", 2)
            proc = (coord, int(n), int(i))
        print(json.dumps(child(args.child, args.B, args.noise, args.repeats, proc)))
        return
    sizes = (1024, 16384) if args.quick else (1024, 16384, 65536)
    repeats = 3 if args.quick else args.repeats
    if args.interleaved:
        rows = []
        for B in sizes:
            for noise in (False, True):
                r = interleaved(B, noise, repeats)
                rows.append(r)
                print(
                    f"B={B:6d} noise={'on ' if noise else 'off'} load={r['loadavg_1min']:.1f} | single program "
                    f"{r['single_program_seed_steps_per_s'] / 1e6:6.1f}M  threads "
                    f"{r['threads_seed_steps_per_s'] / 1e6:6.1f}M  ({r['speedup']:.2f}x)",
                    flush=True,
                )
        for B in sizes:
            on, off = (next(r for r in rows if r["B"] == B and r["noise"] == n) for n in (True, False))
            print(
                f"B={B:6d} threads: noise on costs "
                f"{off['threads_seed_steps_per_s'] / on['threads_seed_steps_per_s']:.2f}x noise off"
            )
        if args.out:
            sys.path.insert(0, os.path.dirname(HERE))
            from mfacjax.sim import write_text_atomic

            doc = json.load(open(args.out)) if os.path.exists(args.out) else {}
            from closed_loop import machine_info

            doc["interleaved"] = {"command": " ".join([os.path.basename(sys.executable)] + sys.argv), "results": rows,
                                  "machine": machine_info()}
            write_text_atomic(args.out, json.dumps(doc, indent=1))
            print("wrote", args.out)
        return
    modes = args.modes.split(",")
    t_start = time.perf_counter()
    rows = []
    for B in sizes:
        for noise in (False, True):
            group = {}
            for mode in modes:
                r = run_child(mode, B, noise, repeats)
                group[mode] = r
                rows.append(r)
            base = group.get("one_core")
            line = " ".join(
                f"{m} {r['seed_steps_per_s'] / 1e6:6.1f}M"
                + (f" ({r['seed_steps_per_s'] / base['seed_steps_per_s']:.2f}x)" if base else "")
                for m, r in group.items()
            )
            print(f"B={B:6d} noise={'on ' if noise else 'off'} load={os.getloadavg()[0]:.1f} | {line}", flush=True)
    for B in sizes:
        for mode in modes:
            on = next((r for r in rows if r["B"] == B and r["mode"] == mode and r["noise"]), None)
            off = next((r for r in rows if r["B"] == B and r["mode"] == mode and not r["noise"]), None)
            if on and off:
                print(
                    f"B={B:6d} {mode:15s} noise on costs {off['seed_steps_per_s'] / on['seed_steps_per_s']:.2f}x noise "
                    "off"
                )
    if args.out:
        sys.path.insert(0, os.path.dirname(HERE))
        from mfacjax.sim import write_text_atomic
        from closed_loop import machine_info
        from mfacjax._io import versions

        doc = {
            "command": " ".join([os.path.basename(sys.executable)] + sys.argv),
            "workload": "FFDL(3,3) on the paper benchmark, K=700, float32, save=METRICS_ONLY, per-run controller "
                        "gains; noise: sigma=1e-5",
            "metric": "seed-steps/s = B*K / wall time, best of repeats after a warm-up call",
            "cpu_count": os.cpu_count(),
            "machine": machine_info(),
            "versions": versions(),
            "wall_s": time.perf_counter() - t_start,
            "results": rows,
        }
        write_text_atomic(args.out, json.dumps(doc, indent=1))
        print("wrote", args.out)


if __name__ == "__main__":
    main()
