#!/usr/bin/env python
"""Batched closed-loop benchmark: mfacjax (JAX) against a NumPy loop and a numba loop.

The workload (docs/equations.md §1–3, §6): FFDL(3, 3)-MFAC (``mfacjax.controllers.ffdl(3, 3)``) on the paper
benchmark plant (``mfacjax.plants.PaperBenchmark``), K = 700 steps, reference
``y*(k+1) = 0.5 sin(k/20)`` for ``k <= 360`` else ``0.5 sin(k/30) + 0.3 cos(k/20)`` (``y_ref[k]``
holds ``y*(k)``), gains λ = 1, ρ = 0.6, μ = 1, η = 1, ε = 1e-5, φ̂(1) = pivot 1, others 0; no
observer, noise-free (scenario 1), no actuator limits, divergence bound |y| <= 1e3.

Batch. Noise-free runs with shared gains are all the same computation, and ``vmap`` does not batch
what does not depend on the batched input: a plain ``simulate(loop, params, keys, ...)`` then
computes *one* run and broadcasts it (it reports billions of "seed-steps/s"). So every run gets
its own copy of the controller gains (``params_axis`` = controller only; all copies hold the
paper's values, so all runs have the same trajectory, which the numba/NumPy check uses), and the
plant and the reference are shared. The NumPy and numba loops do the same: per-run gain arrays,
one shared ``a(k)`` table.

Measured per batch size B, all in this one process:

* throughput in seed-steps/s = B·K / time, steady state (after a warm-up call), best of
  ``--repeats`` (JAX, numba; NumPy fewer at large B), with JAX and numba interleaved;
* JAX first-call time: wall time of the first call of a fresh ``jax.jit`` (caches cleared), i.e.
  tracing + XLA compilation + one run;
* JAX grad / forward: ``jax.grad`` of the Monte Carlo mean RMSE w.r.t. (λ, ρ, μ, η) against the
  forward of the same function (``save=METRICS_ONLY``);
* peak memory: (a) XLA's buffer assignment of the compiled executable (arguments + outputs +
  temporaries, ``compiled.memory_analysis()``; the CPU device has no ``memory_stats``), and (b)
  the growth of the process's peak RSS (``VmHWM``, reset through ``/proc/self/clear_refs``)
  during the steady-state calls;
* the agreement of the NumPy and numba results with JAX (max |Δy| over full trajectories for 64
  runs with spread gains, and max relative difference of the metrics at every B).

All cores, in the same process and interleaved with the above: the numba ``prange`` loop, and
JAX called the way a user calls it (``simulate`` outside ``jit``, which splits a large batch over
one host thread per core, :func:`mfacjax.sim.montecarlo.host_workers`); the better of the two JAX
calls is compared with numba ``prange``. ``--unroll`` (default 2, what ``simulate`` picks for a
long call of this loop, ``mfacjax/sim/_xla_cpu.py``) is measured against ``unroll = 1`` (the
earlier default) in the same process; kernels and bytes per step are read from the compiled HLO
(``benchmarks/hlo_count.py``).

Extras (subprocesses, so that they can set what must be set before JAX starts): JAX with the
process pinned to one core (``os.sched_setaffinity``), and a numba ``prange`` loop on all cores.

Usage: ``python benchmarks/closed_loop.py --out benchmarks/results/closed_loop.json``
(``make bench``); ``--quick`` for a short smoke run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
# The independent NumPy closed loop is the test suite's oracle (tests/oracles/siso_numpy.py).
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))

K_DEFAULT = 700
BATCHES_DEFAULT = (1, 64, 1024, 4096, 16384)
# The gains differentiated by the grad measurement, by path in the loop's params (mfacjax.tuning).
GAIN_PATHS = (("controller", "lam"), ("controller", "rho"), ("controller", "pg", "mu"), ("controller", "pg", "eta"))


# ----------------------------------------------------------------------------- helpers
def _status_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class PeakRSS:
    """Growth of the peak RSS (MiB) over a block: VmHWM after minus VmRSS before (reset first)."""

    def __enter__(self):
        self.ok = _reset_peak_rss()
        self.rss0 = _status_kb("VmRSS")
        return self

    def __exit__(self, *exc):
        hwm = _status_kb("VmHWM")
        self.mib = (hwm - self.rss0) / 1024.0 if self.ok else None
        self.hwm_mib = hwm / 1024.0
        return False


def best_time(fn, repeats: int, budget_s: float = float("inf")) -> tuple[float, list[float]]:
    ts = []
    t_start = time.perf_counter()
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        if time.perf_counter() - t_start > budget_s:
            break
    return min(ts), ts


def machine_info() -> dict:
    """Where a benchmark ran: CPU model, ISA, cores, memory, load now (``mfacjax._host.machine``)
    and the XLA flag set and flags in effect (``mfacjax._xla_flags``)."""
    from mfacjax import _host, _xla_flags

    return {**_host.machine(), "xla": _xla_flags.record()}


# ----------------------------------------------------------------------------- workload
class Workload:
    """The JAX side of the benchmark (built lazily so that subprocesses can configure JAX first)."""

    def __init__(self, K: int, dtype_name: str = "float32"):
        import jax
        import jax.numpy as jnp

        from mfacjax import controllers, loops, plants, sim
        from mfacjax.references import paper_reference
        from mfacjax.sim import _xla_cpu

        self.jax, self.jnp, self.sim, self.xla_cpu = jax, jnp, sim, _xla_cpu
        self.K = K
        self.dtype = jnp.dtype(dtype_name)
        self.ctrl = controllers.ffdl(3, 3)
        self.y_bound = 1e3
        self.loop = loops.siso(plants.PaperBenchmark(), self.ctrl, y_bound=self.y_bound)
        self.cp = self.ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, eps=1e-5, dtype=self.dtype)
        self.p = self.loop.params(self.cp)
        self.y_ref_np = paper_reference(K).astype(self.dtype)
        self.y_ref = jnp.asarray(self.y_ref_np)
        self.xs = self.loop.inputs(self.y_ref)
        # Only the controller gains are per run; plant, environment are shared.
        self.axes = loops.SISOParams(plant=None, controller=0, observer=None, env=None)

    def batched_params(self, B: int, cp=None):
        jax, jnp = self.jax, self.jnp
        cp = self.cp if cp is None else cp
        return self.p._replace(controller=jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), cp))

    def forward_fn(self, B: int, chunk: int | None, unroll: int, record: str = "metrics"):
        """``chunk``: ``simulate(chunk_size=...)``; None = simulate's default (automatic)."""
        sim, loop, xs, axes = self.sim, self.loop, self.xs, self.axes
        cs = chunk
        save = sim.SaveAt() if record == "full" else sim.METRICS_ONLY

        def fwd(params, keys):
            r = sim.simulate(loop, params, keys, xs, save=save, params_axis=axes, chunk_size=cs, unroll=unroll)
            return r if record == "full" else (r.metrics, r.failed, r.k_fail)

        return fwd

    def objective(self, B: int, chunk: int | None, unroll: int, checkpoint: bool):
        """Monte Carlo mean RMSE as a function of the shared gains (λ, ρ, μ, η)."""
        from mfacjax import tuning

        jax, jnp, sim, loop, xs, axes = self.jax, self.jnp, self.sim, self.loop, self.xs, self.axes
        cs = chunk
        base = self.p

        def obj(gains, keys):
            p = base
            for path, v in zip(GAIN_PATHS, gains):
                p = tuning.set(p, path, v)
            params = p._replace(controller=jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), p.controller))
            r = sim.simulate(
                loop,
                params,
                keys,
                xs,
                save=sim.METRICS_ONLY,
                params_axis=axes,
                chunk_size=cs,
                unroll=unroll,
                checkpoint=checkpoint,
            )
            return jnp.mean(r.metrics["rmse"])

        return obj

    def gains(self):
        from mfacjax import tuning

        return tuple(tuning.get(self.p, path) for path in GAIN_PATHS)


def measure_jax_forward(w: Workload, B: int, chunk, unroll: int, repeats: int) -> dict:
    jax = w.jax
    keys = w.sim.seed_keys(0, B)
    params = w.batched_params(B)
    fwd = w.forward_fn(B, chunk, unroll)
    jax.clear_caches()
    t0 = time.perf_counter()
    out = jax.jit(fwd)(params, keys)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    compiled = jax.jit(fwd).lower(params, keys).compile()
    import hlo_count

    cnt = hlo_count.count(compiled.as_text())
    ma = compiled.memory_analysis()
    run = lambda: jax.block_until_ready(compiled(params, keys))  # noqa: E731
    run()
    with PeakRSS() as rss:
        best, ts = best_time(run, repeats)
    metrics, diverged, _ = compiled(params, keys)
    return {
        "first_call_s": first,
        "time_s": best,
        "times_s": ts,
        "seed_steps_per_s": B * w.K / best,
        "xla_bytes": int(ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes),
        "xla_temp_bytes": int(ma.temp_size_in_bytes),
        "kernels_per_step": cnt["kernels"] / w.K,
        "bytes_per_step": cnt["bytes"] / w.K,
        "rss_peak_growth_mib": rss.mib,
        "rss_hwm_mib": rss.hwm_mib,
        "metrics": {k: np.asarray(v) for k, v in metrics.items()},
        "n_diverged": int(np.asarray(diverged).sum()),
    }


def measure_jax_user_call(w: Workload, B: int, chunk, unroll: int, repeats: int) -> dict:
    """``simulate`` called concretely (not inside ``jit``): the host-thread split applies."""
    from mfacjax.sim import montecarlo

    jax = w.jax
    keys = w.sim.seed_keys(0, B)
    params = w.batched_params(B)
    fwd = w.forward_fn(B, chunk, unroll)
    run = lambda: jax.block_until_ready(fwd(params, keys))  # noqa: E731
    run()
    best, ts = best_time(run, repeats)
    threads = montecarlo._host_parts(keys, params, w.xs, chunk)
    return {"time_s": best, "times_s": ts, "seed_steps_per_s": B * w.K / best, "host_threads": threads}


def measure_jax_grad(w: Workload, B: int, chunk, unroll: int, repeats: int, checkpoint: bool) -> dict:
    jax = w.jax
    keys = w.sim.seed_keys(0, B)
    g0 = w.gains()
    obj = w.objective(B, chunk, unroll, checkpoint)
    jax.clear_caches()
    t0 = time.perf_counter()
    g = jax.jit(jax.grad(obj))(g0, keys)
    jax.block_until_ready(g)
    first = time.perf_counter() - t0
    cg = jax.jit(jax.grad(obj)).lower(g0, keys).compile()
    cf = jax.jit(obj).lower(g0, keys).compile()
    ma = cg.memory_analysis()
    rg = lambda: jax.block_until_ready(cg(g0, keys))  # noqa: E731
    rf = lambda: jax.block_until_ready(cf(g0, keys))  # noqa: E731
    rg(), rf()
    tg, tf = [], []
    with PeakRSS() as rss:
        for _ in range(repeats):  # interleaved
            tf.append(best_time(rf, 1)[0])
            tg.append(best_time(rg, 1)[0])
    grad = [np.asarray(x).tolist() for x in cg(g0, keys)]
    return {
        "first_call_s": first,
        "grad_time_s": min(tg),
        "fwd_time_s": min(tf),
        "ratio": min(tg) / min(tf),
        "xla_bytes": int(ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes),
        "rss_peak_growth_mib": rss.mib,
        "rss_hwm_mib": rss.hwm_mib,
        "grad": grad,
        "finite": bool(all(np.all(np.isfinite(x)) for x in grad)),
    }


# ----------------------------------------------------------------------------- NumPy / numba side
def ref_args(w: Workload, B: int, gains=None):
    """Per-run parameter arrays for the NumPy/numba loops (same values as the JAX params)."""
    dt = np.dtype(w.dtype.name)
    cp = w.cp if gains is None else gains
    L = w.ctrl.L

    def per_run(x, shape=()):
        x = np.asarray(x, dt)
        return (
            np.ascontiguousarray(np.broadcast_to(x, (B,) + shape)) if x.ndim <= len(shape) else np.ascontiguousarray(x)
        )

    # a(k) = a_bias + a_amp sin(2πk/a_period), computed in the working dtype (shared by all runs)
    pp = w.p.plant
    k = np.arange(w.K).astype(dt)
    a_k = (
        np.asarray(pp.a_bias, dt)
        + np.asarray(pp.a_amp, dt) * np.sin(dt.type(2.0 * np.pi) * k / np.asarray(pp.a_period, dt))
    ).astype(dt)
    return (
        per_run(cp.lam),
        per_run(np.stack(cp.rho, axis=-1), (L,)),
        per_run(cp.pg.mu),
        per_run(cp.pg.eta),
        per_run(cp.pg.eps),
        per_run(np.stack(cp.pg.phi1, axis=-1), (L,)),
        per_run(cp.limits.u_min),
        per_run(cp.limits.u_max),
        per_run(cp.limits.du_max),
        dt.type(w.y_bound),
        np.ascontiguousarray(w.y_ref_np[1:]),
        a_k,
    )


def acc_metrics(acc: np.ndarray, T: float = 1.0) -> dict:
    """:func:`mfacjax.metrics.summarize` of a NumPy accumulator (B, 5) (the oracle's layout)."""
    from mfacjax import metrics

    return {
        k: np.asarray(v) for k, v in metrics.summarize(metrics.Accumulator(*(acc[:, i] for i in range(5))), T).items()
    }


def max_rel(a: dict, b: dict) -> float:
    out = 0.0
    for k in a:
        x, y = np.asarray(a[k], np.float64), np.asarray(b[k], np.float64)
        out = max(out, float(np.max(np.abs(x - y) / np.maximum(np.abs(y), 1e-12))))
    return out


class RefLoops:
    def __init__(self, w: Workload):
        import reference_loops as R
        from oracles import siso_numpy

        self.R, self.np_loop, self.w = R, siso_numpy.numpy_loop, w
        dt = np.dtype(w.dtype.name)
        self.dt = dt
        # compile numba once (types do not depend on B)
        t0 = time.perf_counter()
        self.nb = R.numba_loop(w.ctrl.Ly, w.ctrl.Lu)
        self._run_numba(self.nb, 2)
        self.numba_compile_s = time.perf_counter() - t0

    def _out(self, B):
        return np.zeros((B, 5), self.dt), np.zeros(B, bool), np.zeros(B, np.int32), np.zeros((0, 0), self.dt)

    def _run_numba(self, f, B, args=None):
        args = ref_args(self.w, B) if args is None else args
        acc, div, kd, yrec = self._out(B)
        f(*args, acc, div, kd, yrec)
        return acc, div, kd

    def numba(self, B: int, repeats: int, f=None) -> dict:
        f = self.nb if f is None else f
        args = ref_args(self.w, B)
        outs = self._out(B)
        run = lambda: f(*args, *outs)  # noqa: E731
        run()
        with PeakRSS() as rss:
            best, ts = best_time(run, repeats)
        return {"time_s": best, "times_s": ts, "seed_steps_per_s": B * self.w.K / best, "rss_peak_growth_mib": rss.mib,
                "metrics": acc_metrics(outs[0]), "n_diverged": int(outs[1].sum())}

    def numpy(self, B: int, repeats: int, budget_s: float) -> dict:
        args = ref_args(self.w, B)
        w = self.w
        res = {}

        def run():
            res["out"] = self.np_loop(w.ctrl.Ly, w.ctrl.Lu, *args)

        with PeakRSS() as rss:
            best, ts = best_time(run, repeats, budget_s)
        acc, div, _, _ = res["out"]
        return {"time_s": best, "times_s": ts, "seed_steps_per_s": B * w.K / best, "rss_peak_growth_mib": rss.mib,
                "metrics": acc_metrics(acc), "n_diverged": int(div.sum())}


def agreement_check(w: Workload, refs: RefLoops, B: int = 64, spread: float = 0.5, seed: int = 0) -> dict:
    """JAX vs NumPy vs numba on full trajectories, B runs with gains spread around the paper's."""
    jax, jnp = w.jax, w.jnp
    rng = np.random.default_rng(seed)
    dt = refs.dt
    L = w.ctrl.L
    rho = np.clip(0.6 * np.exp(spread * rng.uniform(-1, 1, (B, L))), 0.05, 1.0)
    bc = lambda x: jnp.broadcast_to(x, (B,))  # noqa: E731
    cp = w.cp._replace(
        lam=jnp.asarray(np.exp(spread * rng.uniform(-1, 1, B)), dt),
        rho=tuple(jnp.asarray(rho[:, i], dt) for i in range(L)),
        pg=w.cp.pg._replace(
            mu=jnp.asarray(np.exp(spread * rng.uniform(-1, 1, B)), dt),
            eta=jnp.asarray(np.clip(np.exp(spread * rng.uniform(-1, 0, B)), 0.05, 1.0), dt),
            eps=bc(w.cp.pg.eps),
            phi1=tuple(bc(x) for x in w.cp.pg.phi1),
        ),
        limits=jax.tree.map(bc, w.cp.limits),
    )
    params = w.p._replace(controller=cp)
    r = jax.jit(w.forward_fn(B, None, 1, record="full"))(params, w.sim.seed_keys(0, B))
    y_jax = np.asarray(w.loop.y_record(r.trajectory))
    m_jax = {k: np.asarray(v) for k, v in r.metrics.items()}
    args = ref_args(w, B, gains=cp)
    acc_np, div_np, kd_np, y_np = refs.np_loop(w.ctrl.Ly, w.ctrl.Lu, *args, record=True)
    f = refs.R.numba_loop(w.ctrl.Ly, w.ctrl.Lu, record=True)
    acc_nb, div_nb, kd_nb = np.zeros((B, 5), dt), np.zeros(B, bool), np.zeros(B, np.int32)
    y_nb = np.zeros((B, w.K + 1), dt)
    f(*args, acc_nb, div_nb, kd_nb, y_nb)
    return {
        "runs": B,
        "gain_spread": spread,
        "max_abs_dy_numpy_vs_jax": float(np.max(np.abs(y_np - y_jax))),
        "max_abs_dy_numba_vs_jax": float(np.max(np.abs(y_nb - y_jax))),
        "max_abs_y": float(np.max(np.abs(y_jax))),
        "numpy_equals_numba_bitwise": bool(np.array_equal(y_np, y_nb) and np.array_equal(acc_np, acc_nb)),
        "max_rel_metrics_numba_vs_jax": max_rel(acc_metrics(acc_nb), m_jax),
        "max_rel_metrics_numpy_vs_jax": max_rel(acc_metrics(acc_np), m_jax),
        "diverged_equal": bool(np.array_equal(div_nb, np.asarray(r.failed)) and np.array_equal(div_np, div_nb)),
        "k_diverged_equal": bool(np.array_equal(kd_nb, np.asarray(r.k_fail))),
    }


# ----------------------------------------------------------------------------- subprocess extras
def run_extra(args, kind: str) -> dict | None:
    """Re-run this script in a subprocess for one extra variant; returns its JSON (or None)."""
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--extra",
        kind,
        "--batches",
        args.batches,
        "--steps",
        str(args.steps),
        "--repeats",
        str(args.repeats),
        "--chunk",
        str(args.chunk),
        "--unroll",
        str(args.unroll),
    ]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        line = [ln for ln in p.stdout.splitlines() if ln.startswith("EXTRA_JSON ")]
        if not line:
            return {"error": (p.stderr or p.stdout)[-2000:]}
        return json.loads(line[-1][len("EXTRA_JSON "):])
    except Exception as e:  # noqa: BLE001
        return {"error": repr(e)}


def extra_main(args) -> None:
    batches = [int(b) for b in args.batches.split(",")]
    out = {"kind": args.extra, "per_B": {}}
    if args.extra == "jax_1core":
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})  # before JAX creates its thread pool: one runtime thread
        w = Workload(args.steps)
        refs = RefLoops(w)  # numba on the same single core, for a like-for-like ratio
        for B in batches:
            r = measure_jax_forward(w, B, _chunk(args.chunk, B), args.unroll, args.repeats)
            n = refs.numba(B, args.repeats)
            out["per_B"][B] = {
                "seed_steps_per_s": r["seed_steps_per_s"],
                "time_s": r["time_s"],
                "first_call_s": r["first_call_s"],
                "numba_seed_steps_per_s": n["seed_steps_per_s"],
            }
    elif args.extra == "numba_parallel":
        w = Workload(args.steps)
        import reference_loops as R

        refs = RefLoops(w)
        f = R.numba_loop(w.ctrl.Ly, w.ctrl.Lu, parallel=True)
        refs._run_numba(f, 4)
        import numba

        out["threads"] = numba.get_num_threads()
        for B in batches:
            r = refs.numba(B, args.repeats, f=f)
            out["per_B"][B] = {"seed_steps_per_s": r["seed_steps_per_s"], "time_s": r["time_s"]}
    print("EXTRA_JSON " + json.dumps(out))


# ----------------------------------------------------------------------------- main
def _chunk(spec: str, B: int):
    """--chunk: ``auto`` -> None (simulate's default), ``none`` -> B (unchunked), int -> that."""
    if spec == "auto":
        return None
    if spec in ("none", "None", "0"):
        return B
    c = int(spec)
    return c if (c >= B or B % c == 0) else None


def fmt_rate(x):
    return f"{x / 1e6:8.2f}M" if x is not None else "     n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "results", "closed_loop.json"))
    ap.add_argument("--batches", default=",".join(map(str, BATCHES_DEFAULT)))
    ap.add_argument("--steps", type=int, default=K_DEFAULT)
    ap.add_argument("--repeats", type=int, default=7, help="steady-state repeats (best of) for JAX and numba")
    ap.add_argument("--grad-repeats", type=int, default=3)
    ap.add_argument("--numpy-repeats", type=int, default=3)
    ap.add_argument("--numpy-budget", type=float, default=6.0, help="seconds of NumPy repeats per B (at least one run)")
    ap.add_argument(
        "--chunk", default="auto", help="chunk_size for simulate: auto (simulate's default), none, or an int"
    )
    ap.add_argument(
        "--unroll",
        type=int,
        default=2,
        help="time-scan unroll of the forward (2: simulate's choice for a long call of this loop)",
    )
    ap.add_argument("--no-grad", action="store_true", help="skip the gradient measurements (forward A/B runs)")
    ap.add_argument(
        "--grad-chunk", type=int, default=4096, help="chunk_size of the second grad measurement (min(B, this))"
    )
    ap.add_argument("--no-checkpoint-grad", action="store_true", help="differentiate without simulate(checkpoint=True)")
    ap.add_argument("--no-extras", action="store_true", help="skip the subprocess variants (1-core JAX, numba prange)")
    ap.add_argument("--quick", action="store_true", help="smoke run: B in {1, 64, 1024}, fewer repeats, no extras")
    ap.add_argument("--extra", default=None, help=argparse.SUPPRESS)
    ap.add_argument(
        "--device", default="cpu", choices=("cpu", "gpu"), help="JAX platform (NumPy and numba stay on the CPU)"
    )
    args = ap.parse_args()
    os.environ.setdefault("JAX_PLATFORMS", "cuda" if args.device == "gpu" else "cpu")
    if args.quick:
        args.batches, args.repeats, args.grad_repeats, args.numpy_repeats, args.no_extras = "1,64,1024", 3, 2, 1, True
    if args.extra:
        extra_main(args)
        return
    batches = [int(b) for b in args.batches.split(",")]
    checkpoint_grad = not args.no_checkpoint_grad

    t_all = time.perf_counter()
    w = Workload(args.steps)
    import jax
    import jaxlib

    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        sys.exit("numba is required: pip install -e '.[bench]'")

    info = machine_info()
    info.update(
        jax=jax.__version__,
        jaxlib=jaxlib.__version__,
        numpy=np.__version__,
        numba=numba_version,
        backend=jax.default_backend(),
        devices=[str(d) for d in jax.devices()],
        XLA_FLAGS=os.environ.get("XLA_FLAGS", ""),
        dtype=w.dtype.name,
        numba_dtype=w.dtype.name,
        numpy_dtype=w.dtype.name,
        device_memory_stats=jax.devices()[0].memory_stats(),
    )
    print(
        f"# {info.get('cpu_model', '?')}, {info['cpus_allowed']} CPUs, jax {jax.__version__}, numba {numba_version}, "
        f"numpy {np.__version__}, dtype {w.dtype.name}"
    )
    refs = RefLoops(w)
    print(f"# numba compile (first call): {refs.numba_compile_s:.2f} s")
    import reference_loops as R

    nb_par = R.numba_loop(w.ctrl.Ly, w.ctrl.Lu, parallel=True)
    refs._run_numba(nb_par, 4)
    info.update(numba_threads=numba.get_num_threads(), load_average_at_start=list(os.getloadavg()))
    check = agreement_check(w, refs)
    print(
        f"# agreement, {check['runs']} runs with spread gains, full trajectories: max|y_numba - y_jax| = "
        f"{check['max_abs_dy_numba_vs_jax']:.3g}, "
        f"max|y_numpy - y_jax| = {check['max_abs_dy_numpy_vs_jax']:.3g} (max|y| = {check['max_abs_y']:.3g}); "
        f"metrics max rel {check['max_rel_metrics_numba_vs_jax']:.3g}; numpy == numba bitwise: "
        f"{check['numpy_equals_numba_bitwise']}; "
        f"divergence flags equal: {check['diverged_equal']}"
    )

    rows = {}
    for B in batches:
        chunk = _chunk(args.chunk, B)
        jf = measure_jax_forward(w, B, chunk, args.unroll, args.repeats)
        nb = refs.numba(B, args.repeats)
        u1 = measure_jax_forward(w, B, chunk, 1, args.repeats) if args.unroll != 1 else None  # the earlier default
        nbp = refs.numba(B, args.repeats, f=nb_par)
        ju = measure_jax_user_call(w, B, chunk, args.unroll, args.repeats)
        jf2 = measure_jax_forward(w, B, chunk, args.unroll, max(2, args.repeats // 2))  # second JAX pass: interleaving
        if jf2["time_s"] < jf["time_s"]:
            jf.update({k: jf2[k] for k in ("time_s", "seed_steps_per_s")})
        jf["times_s"] = jf["times_s"] + jf2["times_s"]
        nbp2 = refs.numba(B, args.repeats, f=nb_par)
        if nbp2["time_s"] < nbp["time_s"]:
            nbp = nbp2
        load_row = list(os.getloadavg())
        npy = refs.numpy(B, args.numpy_repeats, args.numpy_budget)
        # the gradients at unroll 1 (an unrolled checkpointed step is not what simulate runs)
        nan_grad = {
            "ratio": float("nan"),
            "grad_time_s": float("nan"),
            "first_call_s": float("nan"),
            "xla_bytes": 0,
            "rss_hwm_mib": None,
        }
        jg = nan_grad if args.no_grad else measure_jax_grad(w, B, chunk, 1, args.grad_repeats, checkpoint_grad)
        # reverse mode prefers large chunks (fewer kernel launches; residual traffic dominates)
        jg_big = (
            dict(nan_grad)
            if args.no_grad
            else measure_jax_grad(w, B, min(B, args.grad_chunk), 1, args.grad_repeats, checkpoint_grad)
        )
        jg_big["ratio_to_default_forward"] = jg_big["grad_time_s"] / jf["time_s"]
        jg["ratio_to_default_forward"] = jg["grad_time_s"] / jf["time_s"]
        best_jax = max(jf["seed_steps_per_s"], ju["seed_steps_per_s"])
        chunk_eff = w.xla_cpu.auto_chunk_size(B, w.dtype) if chunk is None else min(chunk, B)
        row = {
            "B": B,
            "chunk_size": chunk_eff,
            "chunk_size_arg": chunk if chunk is not None else "default (None: automatic)",
            "unroll": args.unroll,
            "jax": {k: v for k, v in jf.items() if k != "metrics"},
            "numba": {k: v for k, v in nb.items() if k != "metrics"},
            "numba_prange": {k: v for k, v in nbp.items() if k != "metrics"},
            "jax_user_call": ju,
            "jax_unroll_1": None if u1 is None else {k: v for k, v in u1.items() if k != "metrics"},
            "ratio_jax_over_numba_prange": best_jax / nbp["seed_steps_per_s"],
            "ratio_unroll_over_unroll_1": None if u1 is None else jf["seed_steps_per_s"] / u1["seed_steps_per_s"],
            "load_average": load_row,
            "numpy": {k: v for k, v in npy.items() if k != "metrics"},
            "jax_grad": jg,
            "jax_grad_large_chunks": dict(jg_big, chunk_size=min(B, args.grad_chunk)),
            "ratio_jax_over_numba": jf["seed_steps_per_s"] / nb["seed_steps_per_s"],
            "ratio_jax_over_numpy": jf["seed_steps_per_s"] / npy["seed_steps_per_s"],
            "ratio_numba_over_numpy": nb["seed_steps_per_s"] / npy["seed_steps_per_s"],
            "max_rel_metrics_numba_vs_jax": max_rel(nb["metrics"], jf["metrics"]),
            "max_rel_metrics_numpy_vs_jax": max_rel(npy["metrics"], jf["metrics"]),
            "rmse_mean_jax": float(np.mean(jf["metrics"]["rmse"])),
        }
        rows[B] = row
        print(
            f"B={B:6d} all cores: JAX user call {fmt_rate(ju['seed_steps_per_s'])} ({ju['host_threads']} host "
            "threads), numba prange "
            f"{fmt_rate(nbp['seed_steps_per_s'])} -> JAX/numba-prange {row['ratio_jax_over_numba_prange']:.2f} | "
            f"unroll {args.unroll} "
            f"{jf['kernels_per_step']:.1f} kernels/step"
            + (
                ""
                if u1 is None
                else f", unroll 1 {fmt_rate(u1['seed_steps_per_s'])} "
                f"{u1['kernels_per_step']:.1f} kernels/step -> {row['ratio_unroll_over_unroll_1']:.2f}x"
            )
            + f" | load {load_row[0]:.1f}",
            flush=True,
        )
        print(
            f"B={B:6d} chunk={chunk_eff:5d} JAX {fmt_rate(jf['seed_steps_per_s'])} numba "
            f"{fmt_rate(nb['seed_steps_per_s'])} "
            f"numpy {fmt_rate(npy['seed_steps_per_s'])} | JAX/numba {row['ratio_jax_over_numba']:5.2f} JAX/numpy "
            f"{row['ratio_jax_over_numpy']:6.1f} | "
            f"first {jf['first_call_s']:.2f}s grad/fwd {jg['ratio']:.2f} [large chunks {jg_big['ratio']:.2f}, vs "
            f"default fwd {jg_big['ratio_to_default_forward']:.2f}] (grad first {jg['first_call_s']:.2f}s) | "
            f"mem XLA {jf['xla_bytes'] / 2**20:.1f} MiB, grad {jg['xla_bytes'] / 2**20:.1f} MiB | metrics rel "
            f"{row['max_rel_metrics_numba_vs_jax']:.1e}",
            flush=True,
        )

    extras = {}
    if not args.no_extras:
        for kind in ("jax_1core", "numba_parallel"):
            extras[kind] = run_extra(args, kind)

    # ------------------------------------------------------------------ table
    print()
    hdr = (
        f"{'B':>6} | {'JAX':>9} {'numba':>9} {'NumPy':>9} | {'JAX/nb':>6} {'JAX/np':>7} {'nb/np':>6} | {'first':>6} | "
        f"{'grad/fwd':>8} {'g/f big':>7} {'grad1st':>7} | {'XLA MiB':>8} {'gXLA MiB':>8} {'RSS MiB':>8} | "
        f"{'rel err':>7}"
    )
    print(
        "Throughput in seed-steps/s (M = 1e6), times in s; grad/fwd: same chunking as the forward; g/f big: grad with "
        "chunks of "
        f"min(B, {args.grad_chunk}) over the default forward; memory: XLA buffer assignment (fwd, grad), process peak "
        "RSS after the grad"
    )
    print(hdr)
    print("-" * len(hdr))
    for B, r in rows.items():
        rss = r["jax_grad_large_chunks"]["rss_hwm_mib"]
        print(
            f"{B:>6} | {fmt_rate(r['jax']['seed_steps_per_s'])} {fmt_rate(r['numba']['seed_steps_per_s'])} "
            f"{fmt_rate(r['numpy']['seed_steps_per_s'])} | "
            f"{r['ratio_jax_over_numba']:6.2f} {r['ratio_jax_over_numpy']:7.1f} {r['ratio_numba_over_numpy']:6.1f} | "
            f"{r['jax']['first_call_s']:6.2f} | "
            f"{r['jax_grad']['ratio']:8.2f} {r['jax_grad_large_chunks']['ratio_to_default_forward']:7.2f} "
            f"{r['jax_grad']['first_call_s']:7.2f} | {r['jax']['xla_bytes'] / 2**20:8.2f} "
            f"{r['jax_grad']['xla_bytes'] / 2**20:8.1f} {rss if rss is not None else float('nan'):8.1f} | "
            f"{r['max_rel_metrics_numba_vs_jax']:7.1e}"
        )
    if extras:
        print()
        for kind, e in extras.items():
            if not e or "error" in e:
                print(f"extra {kind}: failed: {(e or {}).get('error', '')[:300]}")
                continue
            for B, r in e["per_B"].items():
                main_r = rows.get(int(B))
                line = f"extra {kind:15s} B={int(B):6d} {fmt_rate(r['seed_steps_per_s'])}"
                if "numba_seed_steps_per_s" in r:
                    line += (
                        f"  numba(1 core) {fmt_rate(r['numba_seed_steps_per_s'])}  "
                        f"ratio {r['seed_steps_per_s'] / r['numba_seed_steps_per_s']:.2f}"
                    )
                if main_r and kind == "numba_parallel":
                    line += (
                        f"  JAX(default)/numba_prange {main_r['jax']['seed_steps_per_s'] / r['seed_steps_per_s']:.2f}"
                    )
                print(line)

    # ------------------------------------------------------------------ targets
    big = [B for B in batches if B >= 1024]
    targets = {}
    if big:
        targets["jax_ge_1.0x_numba_for_B_ge_1024"] = {
            "met": all(rows[B]["ratio_jax_over_numba"] >= 1.0 for B in big),
            "values": {B: rows[B]["ratio_jax_over_numba"] for B in big},
        }
    if 64 in rows:
        targets["jax_ge_0.5x_numba_at_B_64"] = {
            "met": rows[64]["ratio_jax_over_numba"] >= 0.5,
            "value": rows[64]["ratio_jax_over_numba"],
        }
        targets["jax_ge_0.7x_numba_prange_at_B_64 (issue 18)"] = {"met": rows[64]["ratio_jax_over_numba_prange"] >= 0.7,
                                                                  "value": rows[64]["ratio_jax_over_numba_prange"]}
    if big:
        targets["jax_ge_1.0x_numba_prange_for_B_ge_1024 (issue 18)"] = {
            "met": all(rows[B]["ratio_jax_over_numba_prange"] >= 1.0 for B in big),
            "values": {B: rows[B]["ratio_jax_over_numba_prange"] for B in big}}
    if 1024 in rows and 16384 in rows:
        s = rows[16384]["jax"]["seed_steps_per_s"] / rows[1024]["jax"]["seed_steps_per_s"]
        targets["throughput_16384_ge_0.9x_1024"] = {"met": s >= 0.9, "value": s}
    targets["grad_over_fwd_le_3"] = {
        "met": all(
            min(r["jax_grad"]["ratio"], r["jax_grad_large_chunks"]["ratio_to_default_forward"]) <= 3
            for r in rows.values()
        ),
        "values": {B: r["jax_grad"]["ratio"] for B, r in rows.items()},
        "values_large_chunk_grad_vs_default_forward": {
            B: r["jax_grad_large_chunks"]["ratio_to_default_forward"] for B, r in rows.items()
        },
    }
    if not targets["grad_over_fwd_le_3"]["met"]:
        targets["grad_over_fwd_le_3"]["limit"] = (
            "Reverse mode on XLA:CPU. Each kernel has one output (no multi-output fusion on CPU), so a forward step is "
            "~40 small kernels and a checkpointed grad step ~140 (forward with per-step carry writes into (K, B) "
            "residual "
            "stacks, recompute, backward); the residual stacks exceed XLA:CPU's 512-byte 'small buffer' limit, so the "
            "grad loops run under the thread-pool executor, while the default forward runs its kernels sequentially in "
            "L1. "
            "Profiled (jax.profiler, B=1024): ~150 kernels per step in the grad vs ~37 in the forward, plus DRAM "
            "traffic for "
            "the residuals (XLA temp 54 MiB at B=1024, 764 MiB at B=16384). Without checkpoint=True the grad is ~2x "
            "slower "
            "(54 residual writes per step). Pinning to one core does not change the grad (measured 12.7x)."
        )
    targets["first_call_le_1s"] = {"met": all(r["jax"]["first_call_s"] <= 1.0 for r in rows.values()),
                                   "values": {B: r["jax"]["first_call_s"] for B, r in rows.items()}}
    print()
    for name, t in targets.items():
        print(f"target {name}: {'MET' if t['met'] else 'NOT MET'}  {t.get('value', t.get('values'))}")

    result = {
        "benchmark": "closed_loop FFDL(3,3) on PaperBenchmark, docs/equations.md §6 reference, noise-free",
        "command": " ".join(
            [os.path.relpath(sys.executable, os.getcwd()) if sys.executable.startswith(os.getcwd()) else sys.executable]
            + sys.argv
        ),
        "steps": args.steps,
        "gains": {"lam": 1.0, "rho": 0.6, "mu": 1.0, "eta": 1.0, "eps": 1e-5, "phi1": "pivot 1, others 0"},
        "batching": "one controller gain set per run (params_axis = controller only), shared plant/reference; "
                    "noise-free",
        "machine": info,
        "jax_options": {"chunk": args.chunk, "unroll": args.unroll, "grad_checkpoint": checkpoint_grad},
        "numba_compile_s": refs.numba_compile_s,
        "agreement": check,
        "per_B": {str(B): r for B, r in rows.items()},
        "extras": extras,
        "targets": targets,
        "measurement_notes": {
            "throughput": "seed-steps/s = B*K/time; steady state (after a warm-up call), best of the repeats",
            "first_call": "wall time of the first call of a fresh jax.jit after jax.clear_caches(): trace + compile + "
                          "one run",
            "grad_over_fwd": "jit(grad(mean RMSE)) vs jit(mean RMSE), both record='metrics', interleaved, best of",
            "memory": "xla_bytes: arguments+outputs+temporaries of the compiled executable (memory_analysis); "
            "rss_peak_growth_mib: VmHWM growth over the steady-state calls after resetting it (clear_refs)",
        },
        "total_wall_s": time.perf_counter() - t_all,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(f"\nwrote {args.out} ({result['total_wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
