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
    python benchmarks/gradients.py --lv2-only --repeats 3 --out benchmarks/results/gradients_lv2.json

lv2 (``--lv2``, ``--lv2-only``): the ``mfacjax tune --scenario lv2`` loss of each of
``--lv2-controllers`` at ``--lv2-batch`` seeds and ``--lv2-steps`` samples, the variants of
:func:`measure_lv2` timed interleaved in one process.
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
    out = {
        "B": B,
        "gains": list(gains),
        "n_gains": n,
        "steps": horizon,
        "forward_s": t_fwd,
        "forward_first_call_s": c_fwd,
    }
    rev = jax.jit(
        tuning.value_and_grad(lambda zz: loss(tuning.constrain(zz, sc.params), keys, sc.xs, checkpoint=True), "reverse")
    )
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


def measure_lv2(B: int, horizon: int, repeats: int, controller: str = "ieso_ffdl", reverse: bool = False,
                variants: tuple[str, ...] | None = None) -> dict:
    """The lv2 tuning loss (autopilot, the tuner's default gains of ``controller``): the forward
    pass and the value-and-gradient variants, timed **interleaved** (each repeat runs every variant
    once, so a change of the machine's load hits all alike); medians after compilation.

    * ``forward_mode``: vmapped ``jax.jvp`` (:func:`mfacjax.tuning.value_and_grad`), seed chunk = B;
    * ``forward_mode_chunked``: seed chunk divided by the number of gains (:func:`forward_chunk`);
    * ``forward_mode_local_waves``: chunk B, the wave field through its local Jacobian
      (:func:`mfacjax.tuning.gradients.local_wave_jacobian`: same value and first derivatives);
    * ``reverse`` (``reverse=True``): ``jax.value_and_grad`` through ``simulate(checkpoint=True)``.

    ``variants``: the names to time besides ``forward`` (``None``: all). Wall time and the
    process's CPU time (all threads) are both recorded: on a loaded machine the CPU time is the
    steadier measure of the work.
    """
    from mfacjax import tuning
    from mfacjax.studies.tune import default_paths, problem
    from mfacjax.tuning.gradients import forward_chunk, local_wave_jacobian

    sc = problem("lv2", horizon=horizon, controller=controller)
    gains = default_paths(sc)
    keys = tuning.train_keys(0, 0, B)
    z = tuning.unconstrain(sc.params, gains)
    n = sum(int(np.size(v)) for v in jax.tree.leaves(z))

    def vg(loss, mode="forward", **kw):
        return jax.jit(tuning.value_and_grad(lambda zz: loss(tuning.constrain(zz, sc.params), keys, sc.xs, **kw), mode))

    fns = {
        "forward": jax.jit(lambda zz: sc.loss(tuning.constrain(zz, sc.params), keys, sc.xs)),
        "forward_mode": vg(dataclasses.replace(sc.loss, chunk_size=B)),
        "forward_mode_chunked": vg(dataclasses.replace(sc.loss, chunk_size=min(B, forward_chunk(n)))),
        "forward_mode_local_waves": vg(
            dataclasses.replace(sc.loss, loop=local_wave_jacobian(sc.loss.loop), chunk_size=B)
        ),
    }
    if reverse:
        fns["reverse"] = vg(sc.loss, "reverse", checkpoint=True)
    out = {
        "scenario": "lv2",
        "controller": controller,
        "B": B,
        "steps": horizon,
        "gains": list(gains),
        "n_gains": n,
        "forward_chunk": min(B, forward_chunk(n)),
        "timing": "interleaved, median of repeats after the first (compiling) call",
    }
    fns = {k: f for k, f in fns.items() if k == "forward" or variants is None or k in variants}
    times: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for k, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(z))
        out[f"{k}_first_call_s"] = time.perf_counter() - t0
        print(f"  lv2 {controller} {k}: first call {out[f'{k}_first_call_s']:.1f} s", file=sys.stderr, flush=True)
    for _ in range(repeats):
        for k, f in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(f(z))
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    # under load the wall time includes waiting for a core; the process's CPU time does not
    t_fwd, c_fwd = float(np.median(times["forward"])), float(np.median(cpu["forward"]))
    for k in fns:
        out[f"{k}_s"], out[f"{k}_cpu_s"] = float(np.median(times[k])), float(np.median(cpu[k]))
        if k != "forward":
            out[f"{k}_over_forward"] = out[f"{k}_s"] / t_fwd
            out[f"{k}_cpu_over_forward"] = out[f"{k}_cpu_s"] / c_fwd
    if "forward_mode" in fns and "forward_mode_local_waves" in fns:
        ref = np.concatenate([np.ravel(x) for x in jax.tree.leaves(fns["forward_mode"](z)[1])])
        loc = np.concatenate([np.ravel(x) for x in jax.tree.leaves(fns["forward_mode_local_waves"](z)[1])])
        out["max_rel_diff_local_waves"] = float(np.max(np.abs(loc - ref) / (np.abs(ref) + 1e-30)))
    return out


def grad_norm_vs_horizon(horizons, B: int, truncations=(None,)) -> list[dict]:
    from mfacjax import tuning
    from mfacjax.studies.tune import problem

    rows = []
    for K, every in ((K, every) for K in horizons for every in truncations):
        sc = problem("benchmark", horizon=K, dtype="float64", truncate=every)
        keys = tuning.train_keys(0, 0, B)
        z = tuning.unconstrain(sc.params, GAINS4)
        v, g = jax.jit(
            tuning.value_and_grad(
                lambda zz: sc.loss(tuning.constrain(zz, sc.params), keys, sc.xs, checkpoint=True), "reverse"
            )
        )(z)
        rows.append(
            {
                "steps": K,
                "truncate": every,
                "loss": float(v),
                "grad_norm": float(jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(g)))),
                "grad_norm_per_loss": float(jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(g))) / v),
                "grad": {k: float(x) for k, x in g.items()},
            }
        )
        print(
            f"  K = {K}, truncate {every}: loss {rows[-1]['loss']:.4g}, |grad| {rows[-1]['grad_norm']:.4g}",
            file=sys.stderr,
            flush=True,
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", default="64,1024")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--horizons", default="50,100,200,400,700,1000")
    ap.add_argument(
        "--truncate",
        default="50",
        help="comma-separated cut intervals N of the horizon study, besides the full gradient",
    )
    ap.add_argument("--horizon-only", action="store_true", help="only the gradient norm against horizon")
    ap.add_argument("--lv2", action="store_true", help="also the lv2 loss (minutes of compilation per variant)")
    ap.add_argument(
        "--lv2-only", action="store_true", help="only the lv2 loss (no benchmark timings, no horizon study)"
    )
    ap.add_argument("--lv2-controllers", default="ieso_ffdl,pid")
    ap.add_argument("--lv2-batch", type=int, default=64)
    ap.add_argument("--lv2-steps", type=int, default=600)
    ap.add_argument("--lv2-reverse", action="store_true", help="also checkpointed reverse mode on lv2")
    ap.add_argument("--lv2-variants", default=None, help="comma list of the lv2 variants to time (default: all)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    import os

    load_start = os.getloadavg()
    rows = []
    for B in (() if args.horizon_only or args.lv2_only else (int(b) for b in args.batches.split(","))):
        for gains in (GAINS4, GAINS8):
            r = measure(B, gains, args.repeats)
            rows.append(r)
            print(
                f"B={B:5d} n={r['n_gains']}: forward {r['forward_s'] * 1e3:.1f} ms; grad/forward reverse "
                f"{r['reverse_over_forward']:.2f}, "
                f"forward {r['forward_over_forward']:.2f}, forward chunked {r['forward_chunked_over_forward']:.2f}",
                file=sys.stderr,
                flush=True,
            )
    if (args.lv2 or args.lv2_only) and not args.horizon_only:
        for ctrl in args.lv2_controllers.split(","):
            r = measure_lv2(args.lv2_batch, args.lv2_steps, args.repeats, ctrl, reverse=args.lv2_reverse,
                            variants=None if args.lv2_variants is None else tuple(args.lv2_variants.split(",")))
            rows.append(r)
            print(
                f"lv2 {ctrl} B={args.lv2_batch} K={args.lv2_steps} n={r['n_gains']}: forward {r['forward_s']:.3f} s; "
                "grad/forward "
                + ", ".join(
                    f"{k[: -len('_over_forward')]} {v:.2f}" for k, v in r.items() if k.endswith("_over_forward")
                ),
                file=sys.stderr,
                flush=True,
            )
    horizon = []
    if not args.lv2_only:
        jax.config.update("jax_enable_x64", True)
        cuts = (None,) + tuple(int(n) for n in args.truncate.split(",") if n.strip())
        horizon = grad_norm_vs_horizon([int(k) for k in args.horizons.split(",")], 64, cuts)
    from closed_loop import machine_info  # CPU model and SIMD width, as every benchmark

    res = {
        "workload": "mfacjax tune --scenario benchmark loss, FFDL(3,3), float32 (horizon study float64); lv2: the lv2 "
                    "tuning loss",
        "machine": machine_info()
        | {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_1_5_15min_start": load_start,
            "load_average_1_5_15min_end": os.getloadavg(),
        },
        "versions": {"jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()},
        "command": " ".join(sys.argv),
        "timings": rows,
        "grad_norm_vs_horizon": horizon,
    }
    write_result(args.out, res)
    return 0


def write_result(path: str | None, res: dict) -> None:
    """``res`` as indented JSON into ``path`` (atomically; nothing when ``path`` is None)."""
    if path:
        from mfacjax.sim import write_text_atomic

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, json.dumps(res, indent=2))


if __name__ == "__main__":
    sys.exit(main())
