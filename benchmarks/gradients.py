"""Cost of a tuning gradient against a forward pass, forward mode vs checkpointed reverse mode,
and the gradient norm against the horizon (mfacjax.tuning; docs/tuning.md).

Workload: the ``mfacjax tune --scenario benchmark`` loss (FFDL(3,3) on the paper benchmark, sine
disturbance, 90 dB noise, plants perturbed per seed, cost ISE + 0.01 effort, mean over seeds),
700 steps, float32. Gains: 4 = (λ, shared ρ, μ, η); 8 = (λ, ρ₁…ρ₆, μ).

For B ∈ {64, 1024} and 4 / 8 gains: the median wall time of the jitted forward loss and of the
jitted value-and-gradient in

* ``reverse``: ``jax.value_and_grad`` through ``simulate(checkpoint=True)``;
* ``forward``: vmapped ``jax.jvp`` (:func:`mfacjax.tuning.value_and_grad`), default seed chunk;
* ``forward_chunked``: the same with the seed chunk divided by the number of gains
  (:func:`mfacjax.tuning.gradients.forward_chunk`).

Gradient norm against horizon: ``|∇_z J|`` (reverse mode, float64, 64 seeds) at K = 50 … 1000,
with full-horizon gradients and with the state's derivatives cut every N steps (``--truncate``,
:class:`mfacjax.loops.TruncateGradient`; the loss values are the same).

    python benchmarks/gradients.py --out benchmarks/results/gradients.json
    python benchmarks/gradients.py --horizon-only --out benchmarks/results/gradient_horizon.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

GAINS4 = ("controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta")
GAINS8 = ("controller.lam", "controller.rho", "controller.pg.mu")


def _median_time(fn, *args, repeats: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), first


def measure(B: int, gains, repeats: int, horizon: int = 700) -> dict:
    from mfacjax import tuning
    from mfacjax.studies.tune import problem
    from mfacjax.tuning.gradients import forward_chunk

    sc = problem("benchmark", horizon=horizon)
    keys = tuning.train_keys(0, 0, B)
    z = tuning.unconstrain(sc.params, gains)
    n = sum(int(np.size(v)) for v in jax.tree.leaves(z))
    loss = sc.loss
    fwd = jax.jit(lambda zz: loss(tuning.constrain(zz, sc.params), keys, sc.xs))
    t_fwd, c_fwd = _median_time(fwd, z, repeats=repeats)
    out = {"B": B, "gains": list(gains), "n_gains": n, "steps": horizon, "forward_s": t_fwd, "forward_first_call_s": c_fwd}
    rev = jax.jit(tuning.value_and_grad(lambda zz: loss(tuning.constrain(zz, sc.params), keys, sc.xs, checkpoint=True), "reverse"))
    t, c = _median_time(rev, z, repeats=repeats)
    out["reverse_s"], out["reverse_first_call_s"], out["reverse_over_forward"] = t, c, t / t_fwd
    for name, chunk in (("forward", None), ("forward_chunked", forward_chunk(n))):
        lc = dataclasses.replace(loss, chunk_size=min(B, chunk) if chunk else None)
        f = jax.jit(tuning.value_and_grad(lambda zz: lc(tuning.constrain(zz, sc.params), keys, sc.xs), "forward"))
        t, c = _median_time(f, z, repeats=repeats)
        out[f"{name}_s"], out[f"{name}_first_call_s"], out[f"{name}_over_forward"] = t, c, t / t_fwd
        if chunk:
            out["forward_chunk"] = min(B, chunk)
    g_r = rev(z)[1]
    g_f = f(z)[1]
    out["max_rel_diff_forward_reverse"] = float(max(
        np.max(np.abs(np.asarray(a) - np.asarray(b)) / (np.abs(np.asarray(b)) + 1e-12))
        for a, b in zip(jax.tree.leaves(g_f), jax.tree.leaves(g_r))))
    return out


def measure_lv2(B: int, horizon: int, repeats: int) -> dict:
    """The lv2 tuning loss (autopilot, 8 scalar gains of the heading and pitch loops): forward
    time and both gradient modes, as in :func:`measure`."""
    from mfacjax import tuning
    from mfacjax.studies.tune import default_paths, problem
    from mfacjax.tuning.gradients import forward_chunk

    sc = problem("lv2", horizon=horizon)
    gains = default_paths(sc)
    keys = tuning.train_keys(0, 0, B)
    z = tuning.unconstrain(sc.params, gains)
    n = sum(int(np.size(v)) for v in jax.tree.leaves(z))
    fwd = jax.jit(lambda zz: sc.loss(tuning.constrain(zz, sc.params), keys, sc.xs))
    t_fwd, c_fwd = _median_time(fwd, z, repeats=repeats)
    out = {"scenario": "lv2", "B": B, "steps": horizon, "gains": list(gains), "n_gains": n, "forward_s": t_fwd, "forward_first_call_s": c_fwd}
    rev = jax.jit(tuning.value_and_grad(lambda zz: sc.loss(tuning.constrain(zz, sc.params), keys, sc.xs, checkpoint=True), "reverse"))
    t, c = _median_time(rev, z, repeats=repeats)
    out.update(reverse_s=t, reverse_first_call_s=c, reverse_over_forward=t / t_fwd)
    lc = dataclasses.replace(sc.loss, chunk_size=min(B, forward_chunk(n)))
    f = jax.jit(tuning.value_and_grad(lambda zz: lc(tuning.constrain(zz, sc.params), keys, sc.xs), "forward"))
    t, c = _median_time(f, z, repeats=repeats)
    out.update(forward_chunked_s=t, forward_chunked_first_call_s=c, forward_chunked_over_forward=t / t_fwd, forward_chunk=min(B, forward_chunk(n)))
    return out


def grad_norm_vs_horizon(horizons, B: int, truncations=(None,)) -> list[dict]:
    from mfacjax import tuning
    from mfacjax.studies.tune import problem

    rows = []
    for K, every in ((K, every) for K in horizons for every in truncations):
        sc = problem("benchmark", horizon=K, dtype="float64", truncate=every)
        keys = tuning.train_keys(0, 0, B)
        z = tuning.unconstrain(sc.params, GAINS4)
        v, g = jax.jit(tuning.value_and_grad(lambda zz: sc.loss(tuning.constrain(zz, sc.params), keys, sc.xs, checkpoint=True), "reverse"))(z)
        rows.append({"steps": K, "truncate": every, "loss": float(v), "grad_norm": float(jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(g)))),
                     "grad_norm_per_loss": float(jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(g))) / v),
                     "grad": {k: float(x) for k, x in g.items()}})
        print(f"  K = {K}, truncate {every}: loss {rows[-1]['loss']:.4g}, |grad| {rows[-1]['grad_norm']:.4g}", file=sys.stderr, flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", default="64,1024")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--horizons", default="50,100,200,400,700,1000")
    ap.add_argument("--truncate", default="50", help="comma-separated cut intervals N of the horizon study, besides the full gradient")
    ap.add_argument("--horizon-only", action="store_true", help="only the gradient norm against horizon")
    ap.add_argument("--lv2", action="store_true", help="also the lv2 loss (B = 8, K = 1500; minutes of compilation)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    import os

    load_start = os.getloadavg()
    rows = []
    for B in (() if args.horizon_only else (int(b) for b in args.batches.split(","))):
        for gains in (GAINS4, GAINS8):
            r = measure(B, gains, args.repeats)
            rows.append(r)
            print(f"B={B:5d} n={r['n_gains']}: forward {r['forward_s'] * 1e3:.1f} ms; grad/forward reverse {r['reverse_over_forward']:.2f}, "
                  f"forward {r['forward_over_forward']:.2f}, forward chunked {r['forward_chunked_over_forward']:.2f}", file=sys.stderr, flush=True)
    if args.lv2 and not args.horizon_only:
        r = measure_lv2(8, 1500, max(1, args.repeats // 2))
        rows.append(r)
        print(f"lv2 B=8 n={r['n_gains']}: forward {r['forward_s']:.3f} s; grad/forward reverse {r['reverse_over_forward']:.2f}, "
              f"forward chunked {r['forward_chunked_over_forward']:.2f}", file=sys.stderr, flush=True)
    jax.config.update("jax_enable_x64", True)
    cuts = (None,) + tuple(int(n) for n in args.truncate.split(",") if n.strip())
    horizon = grad_norm_vs_horizon([int(k) for k in args.horizons.split(",")], 64, cuts)
    from closed_loop import machine_info  # CPU model and SIMD width, as every benchmark

    res = {"workload": "mfacjax tune --scenario benchmark loss, FFDL(3,3), float32 (horizon study float64)",
           "machine": machine_info() | {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                       "load_average_1_5_15min_start": load_start, "load_average_1_5_15min_end": os.getloadavg()},
           "versions": {"jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()},
           "command": " ".join(sys.argv), "timings": rows, "grad_norm_vs_horizon": horizon}
    if args.out:
        from mfacjax.sim import write_text_atomic

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out, json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
