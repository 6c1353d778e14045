#!/usr/bin/env python
"""Vehicle-step benchmark: the AUV sample step (actuators + 6-DOF dynamics + RK4 + ocean:
current and 64-component waves at the vehicle) of the default model (``AUV()``: ``n_sub`` = 1,
cross-flow integral in closed form, exact lags; ``--model before`` for the earlier n_sub = 5,
20 strips, lags in RK4) in JAX against a numba port of the same step
(``benchmarks/vehicle_numba.py``), in the same process. JAX runs the open loop
(:class:`mfacjax.loops.open_loop.OpenLoop`) through :func:`mfacjax.sim.simulate` (chunks of 64
runs in float64, time blocks: ``mfacjax/sim/_xla_cpu.py``), and, for comparison, as a plain
``jit(vmap(scan))`` of the same step over the whole batch (column ``jax_plain_*``).

Workload: REMUS 100, T = 0.1 s, K = 200 samples from depth 2 m at 2.5 m/s, rudder 5°,
stern −2°, 1525 rpm; per seed its own ocean (current direction, wave phases, frequencies and
heading from the seed's key). Seed-steps/s = B·K / time (best of ``--repeats``, after a warm-up);
first-call time = trace + compile + first run of a fresh ``jax.jit``. The JAX and numba final
states are compared (max |Δ|).

Usage: ``python benchmarks/vehicle.py --out benchmarks/results/vehicle.json``.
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


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(HERE, "results", "vehicle.json"))
    ap.add_argument("--batches", default="1,64,1024,4096")
    ap.add_argument("--K", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--float32", action="store_true")
    ap.add_argument("--unroll", action="store_true", help="unrolled RK4 stages (AUV(unroll=True)): slower here")
    ap.add_argument("--model", default="default", choices=("default", "before"),
                    help="default: AUV() as shipped; before: n_sub 5, 20 cross-flow strips, lags in RK4")
    ap.add_argument("--device", default="cpu", choices=("cpu", "gpu"), help="JAX platform (numba stays on the CPU)")
    a = ap.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cuda" if a.device == "gpu" else "cpu")
    load0 = list(os.getloadavg())
    import jax

    if not a.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import vehicle_numba as vn
    from mfacjax.loops.open_loop import OpenLoop
    from mfacjax.ocean import Ocean, OceanInputs
    from mfacjax.plants.auv import AUV, AUVInputs
    from mfacjax.sim import SaveAt, simulate

    dt = jnp.float32 if a.float32 else jnp.float64
    cfg = dict(n_sub=5, n_strips=20, actuators="rk4") if a.model == "before" else {}
    veh = AUV("remus100", unroll=a.unroll, **cfg)
    nb_model = (veh.n_sub, 0 if veh.n_strips is None else veh.n_strips, veh.actuators == "exact")
    pv = veh.params(0.1, dtype=dt)
    oc = Ocean(noise=False, n_waves=64)
    po = oc.params(sample_time=0.1, dtype=dt)
    K = a.K
    cmd = (np.radians(5.0), np.radians(-2.0), 1525.0)

    def one(key):
        s = veh.init(pv, down=2.0, u=2.5, rpm=1525.0)
        so = oc.init(po, key)

        def body(c, k):
            s, so = c
            so, fl = oc.step(po, so, OceanInputs(k, s.north, s.east, s.down))
            s, _ = veh.step(pv, s, AUVInputs.with_fluid(*cmd, fl))
            return (s, so), None

        (s, so), _ = jax.lax.scan(body, (s, so), jnp.arange(K))
        return jnp.stack(list(s)), so

    def make():
        return jax.jit(jax.vmap(one))

    loop = OpenLoop(veh, oc)
    lp = loop.params(pv, po, veh.init(pv, down=2.0, u=2.5, rpm=1525.0))
    xs = loop.inputs(np.full(K, cmd[0]), np.full(K, cmd[1]), np.full(K, cmd[2]), dtype=dt)
    save = SaveAt(steps=False)

    def sim(keys):
        r = simulate(loop, lp, keys, xs, save=save)
        return jnp.stack(list(r.final.vehicle), -1), r.final.ocean

    P = vn.vehicle_vector(pv)
    rows = []
    for B in [int(b) for b in a.batches.split(",")]:
        keys = jax.random.split(jax.random.key(0), B)
        jax.clear_caches()
        f = make()
        t0 = time.perf_counter()
        plain_out, _ = f(keys)
        plain_out.block_until_ready()
        plain_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        out, so = sim(keys)
        out.block_until_ready()
        first = time.perf_counter() - t0
        tj, tp = [], []
        for _ in range(a.repeats):  # interleaved: the two see the same machine load
            t0 = time.perf_counter()
            sim(keys)[0].block_until_ready()
            tj.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            f(keys)[0].block_until_ready()
            tp.append(time.perf_counter() - t0)
        # numba inputs: the same oceans
        X = np.zeros((B, 15))
        X[:, 2], X[:, 6], X[:, 14] = 2.0, 2.5, 1525.0
        cs = so.current
        cur = np.stack([np.asarray(cs.speed * jnp.cos(cs.direction)), np.asarray(cs.speed * jnp.sin(cs.direction)),
                        np.zeros(B)], 1)
        ws = so.waves
        wa, wo, wk, wp, wh = (np.asarray(ws.amplitude, np.float64), np.asarray(ws.omega, np.float64),
                              np.asarray(ws.wavenumber, np.float64), np.asarray(ws.phase, np.float64),
                              np.asarray(ws.heading, np.float64))
        cm = np.array(cmd)
        if not rows:
            t0 = time.perf_counter()
            vn.run_batch(P, X[:1].copy(), cm, cur[:1], wa[:1], wo[:1], wk[:1], wp[:1], wh[:1], 2, *nb_model)
            numba_compile = time.perf_counter() - t0
        tn = []
        for _ in range(a.repeats):
            Xc = X.copy()
            t0 = time.perf_counter()
            vn.run_batch(P, Xc, cm, cur, wa, wo, wk, wp, wh, K, *nb_model)
            tn.append(time.perf_counter() - t0)
        diff = float(np.max(np.abs(Xc - np.asarray(out, np.float64))))
        row = dict(B=B, K=K, jax_seed_steps_per_s=B * K / min(tj), numba_seed_steps_per_s=B * K / min(tn),
                   jax_over_numba=min(tn) / min(tj), jax_first_call_s=first, max_abs_diff_final_state=diff,
                   jax_plain_seed_steps_per_s=B * K / min(tp), jax_plain_over_numba=min(tn) / min(tp),
                   jax_plain_first_call_s=plain_first,
                   max_abs_diff_plain_vs_simulate=float(np.max(np.abs(np.asarray(plain_out) - np.asarray(out)))),
                   times_s=dict(jax=tj, jax_plain=tp, numba=tn))
        rows.append(row)
        print(json.dumps(row))
    from closed_loop import machine_info

    res = dict(
        benchmark=f"vehicle step: actuators + 6-DOF + RK4(n_sub={veh.n_sub}) + ocean (current + 64 waves)",
        model=dict(name=a.model, n_sub=veh.n_sub, n_strips=veh.n_strips, actuators=veh.actuators),
        jax_driver="mfacjax.sim.simulate(OpenLoop), default chunks; jax_plain: jit(vmap(scan)) unchunked",
        dtype="float32" if a.float32 else "float64",
        K=K,
        jax_unroll=a.unroll,
        n_waves=64,
        rows=rows,
        numba_first_call_s=numba_compile,
        machine=machine_info()
        | dict(backend=jax.default_backend(), load_average_at_start=load0, load_average_at_end=list(os.getloadavg())),
        versions=dict(jax=jax.__version__, numpy=np.__version__, numba=vn.nb.__version__),
    )
    from mfacjax.sim import write_text_atomic

    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    write_text_atomic(a.out, json.dumps(res, indent=2))
    print("wrote", a.out)


if __name__ == "__main__":
    main()
