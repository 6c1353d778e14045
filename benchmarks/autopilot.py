#!/usr/bin/env python
"""Autopilot closed-loop benchmark: the full guarded AUV autopilot loop (scenario Lv.2) in JAX,
through the project's driver, against a plain NumPy implementation of the same loop step
(``benchmarks/autopilot_numpy.py``) and a numba port of the whole step with ``prange`` over the
seeds on all cores (``benchmarks/autopilot_numba.py``), in the same process.

Workload (docs/autopilot.md, :func:`mfacjax.studies.lv2.run_lv2`): ``autopilot("ieso_ffdl")`` —
ocean (0.2 m/s current, 64-component modified-PM waves H_s 0.5 m, T_p 3.5 s, sensor noise),
navigation filter, ALOS guidance on :data:`mfacjax.guidance.LV2_WAYPOINTS`, IESO-FFDL(1,1)-MFAC
heading and pitch channels, PI rate loops with fin limits, the T-SEA I as ``AUV()`` defaults (one
RK4 step per T = 0.1 s, closed-form cross-flow, exact lags; recorded in the JSON), monitors and metrics — from rest at
the origin, per seed its own ocean.

Measured per batch size B (default {1, 64, 1024}):

* JAX: ``mfacjax.sim.simulate(loop, params, keys, xs, save=SaveAt(steps=False))`` (metrics and
  status only; default chunks), float32 as the study runs (``--float64`` adds float64). First
  call = wall time of the first call after ``jax.clear_caches()`` (trace + compile + one run of K
  steps); the same program split into ``jit(...).lower()`` (trace) and ``.compile()``; steady
  state = best of ``--repeats`` calls after it. Seed-steps/s = B·K / time.
* NumPy: :class:`autopilot_numpy.NumpyAutopilot` on (B,) arrays in the same dtype, the same
  parameters, the same ocean realisation and the same sensor draws (taken from the JAX loop's
  state, so the per-seed results are comparable), ``--numpy-steps`` steps (fewer at B = 1024:
  its cost per step does not depend on the step), best of ``--numpy-repeats`` within a time budget.
* numba: :class:`autopilot_numba.NumbaAutopilot`, scalar float64 per seed, one seed per thread
  (``numba.get_num_threads()`` threads, recorded), the same parameters and ocean; it draws the
  sensor noise itself from the JAX loop's streams (float32 runs: the float32 23-bit grid, as
  JAX's float32 draws), the same K as JAX, best of ``--repeats`` after a compile call (compile
  time recorded once).
* Agreement: float64, 4 seeds, 300 steps, noise on (the JAX draws): max |Δ| of recorded
  trajectories, relative difference of every ported metric, statuses and failure steps, for
  both ports.
* Compile anatomy (B = 1): StableHLO and optimised HLO size, number of while loops, fusions.

Usage: ``python benchmarks/autopilot.py --out benchmarks/results/autopilot.json``; ``--quick``
for a short smoke run (B in {1, 64}, K = 240, one repeat).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from closed_loop import best_time, machine_info  # noqa: E402  (one helper for all benchmarks)

CONTROLLER = "ieso_ffdl"
RECORD = ("north", "east", "down", "yaw", "pitch", "rudder_cmd", "stern_cmd")
TARGET_RATIO = 50.0      # JAX / NumPy seed-steps/s at B = 1024 (issue 9)
TARGET_NUMPY = 3.0       # JAX / NumPy seed-steps/s at B = 1024 (issue 18)
TARGET_NUMBA = 1.0       # JAX / numba (all cores) seed-steps/s at B >= 1024 (issue 18)
TARGET_COMPILE_S = 10.0  # compile time


def record(out):
    """Recorded signals of the agreement check (module level: one stable selector)."""
    return {k: getattr(out, k) for k in RECORD}


class Setup:
    """The JAX loop, its params, keys and inputs for one dtype and B; NumPy twins of them."""

    def __init__(self, B: int, K: int, dtype: str):
        import jax.numpy as jnp

        from mfacjax.guidance import waypoints
        from mfacjax.scenarios.lv2_controllers import build_autopilot as autopilot
        from mfacjax.sim import seed_keys

        self.dt = jnp.dtype(dtype)
        self.loop = autopilot(CONTROLLER)
        self.params = self.loop.params(waypoints(), dtype=self.dt)
        self.keys = seed_keys(0, B)
        self.xs = self.loop.inputs(K, dtype=self.dt)
        self.B, self.K = B, K

    def numpy_loop(self, port: str = "numpy"):
        """The NumPy (``"numpy"``) or numba (``"numba"``) port with this loop's params and model."""
        import jax

        import autopilot_numba as AB
        import autopilot_numpy as AN

        v = self.loop.loop.vehicle
        cls = AN.NumpyAutopilot if port == "numpy" else AB.NumbaAutopilot
        return cls(
            jax.device_get(self.loop.resolve(self.params)),
            Ly=self.loop.heading.controller.Ly,
            Lu=self.loop.heading.controller.Lu,
            n_sub=v.n_sub,
            n_strips=v.n_strips,
            actuators=v.actuators,
            corner_radius=self.loop.loop.corner_radius,
        )


def vehicle_model() -> dict:
    """The vehicle and ocean model choices the benchmarked loop runs (its blocks' configuration)."""
    s = Setup(1, 1, "float32")
    ap = s.loop
    while not hasattr(ap, "vehicle"):
        ap = ap.loop
    v, o = ap.vehicle, ap.ocean
    return {"rk4_substeps": v.n_sub, "cross_flow": "closed form" if v.n_strips is None else f"{v.n_strips} strips",
            "actuators": v.actuators, "waves": o.n_waves, "wave_bands": o.wave_bands}


def measure_jax(B: int, K: int, dtype: str, repeats: int, anatomy: bool = False) -> dict:
    import jax

    from mfacjax.sim import SaveAt, simulate

    s = Setup(B, K, dtype)
    save = SaveAt(steps=False)

    def call():
        r = simulate(s.loop, s.params, s.keys, s.xs, save=save)
        return jax.block_until_ready((r.metrics, r.status, r.k_fail))

    jax.clear_caches()
    t0, c0 = time.perf_counter(), time.process_time()
    call()
    first, first_cpu = time.perf_counter() - t0, time.process_time() - c0
    # the same program, split: trace + lower, then XLA compile (fresh caches). CPU time of the
    # process alongside wall time: on a shared machine the wall time includes other jobs' load.
    fn = lambda p, k, x: simulate(s.loop, p, k, x, save=save)  # noqa: E731
    jax.clear_caches()
    t0, c0 = time.perf_counter(), time.process_time()
    lowered = jax.jit(fn).lower(s.params, s.keys, s.xs)
    t_lower, c_lower = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = lowered.compile()
    t_compile, c_compile = time.perf_counter() - t0, time.process_time() - c0
    out = {"B": B, "K": K, "dtype": dtype, "first_call_s": first, "first_call_cpu_s": first_cpu, "lower_s": t_lower,
           "lower_cpu_s": c_lower, "compile_s": t_compile, "compile_cpu_s": c_compile}
    if anatomy:
        shlo = lowered.as_text()
        hlo = compiled.as_text()
        out["anatomy"] = {
            "stablehlo_chars": len(shlo), "optimized_hlo_chars": len(hlo),
            "hlo_while_loops": len(re.findall(r"\bwhile\(", hlo)),
            "hlo_fusions": len(re.findall(r" fusion\(", hlo)),
            "hlo_instructions": sum(1 for ln in hlo.splitlines() if " = " in ln),
        }
    call()  # warm (cached by simulate's jit)
    best, ts = best_time(call, repeats)
    r = simulate(s.loop, s.params, s.keys, s.xs, save=save)
    out.update(time_s=best, times_s=ts, seed_steps_per_s=B * K / best,
               status_counts=np.bincount(np.asarray(r.status), minlength=9).tolist(),
               cross_track_rmse_valid_mean=float(r.valid_mean("cross_track_rmse")))
    return out


def measure_numpy(B: int, K: int, dtype: str, repeats: int, budget_s: float) -> dict:
    import autopilot_numpy as AN

    s = Setup(B, K, dtype)
    ocean = AN.ocean_from_jax(s.loop, s.params, s.keys)
    z = AN.noise_from_jax(s.loop, s.params, s.keys, K)  # the JAX loop's draws: the same sea and sensors
    npl = s.numpy_loop()
    res = {}

    def run():
        res["out"] = npl.run(ocean, K, noise=lambda k: z[k])

    best, ts = best_time(run, repeats, budget_s)
    return {"B": B, "K": K, "dtype": dtype, "time_s": best, "times_s": ts, "seed_steps_per_s": B * K / best,
            "status_counts": np.bincount(res["out"]["status"], minlength=9).tolist()}


def measure_numba(B: int, K: int, dtype: str, repeats: int) -> dict:
    import numba

    import autopilot_numba as AB
    import autopilot_numpy as AN

    s = Setup(B, K, dtype)
    ocean = AN.ocean_from_jax(s.loop, s.params, s.keys)
    streams = AB.sensor_streams(s.loop, s.params, s.keys)
    nbl = s.numpy_loop("numba")
    f64 = dtype == "float64"
    t0 = time.perf_counter()
    nbl.run(ocean, streams, 1, f64=f64)  # compiles on the first call of the process
    first = time.perf_counter() - t0
    res = {}

    def run():
        res["out"] = nbl.run(ocean, streams, K, f64=f64)

    best, ts = best_time(run, repeats)
    return {"B": B, "K": K, "dtype": dtype, "compute_dtype": "float64", "draws": "float64" if f64 else "float32 grid",
            "threads": numba.get_num_threads(), "first_call_s": first, "time_s": best, "times_s": ts,
            "seed_steps_per_s": B * K / best, "status_counts": np.bincount(res["out"]["status"], minlength=9).tolist()}


def _diffs(r, out, names) -> dict:
    """Max |Δ| per recorded signal, the worst relative metric difference (ported metrics)."""
    dtraj = {k: float(np.max(np.abs(np.asarray(r.trajectory[k]) - out["trajectory"][k]))) for k in names}
    rel = {}
    for k, b in out["metrics"].items():
        a = np.asarray(r.metrics[k])
        both = np.isfinite(a) & np.isfinite(b)
        rel[k] = float(np.max(np.abs(a[both] - b[both]) / np.maximum(np.abs(a[both]), 1e-12))) if both.any() else 0.0
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            rel[k] = float("inf")
    return {
        "max_abs_diff_trajectory": dtraj,
        "max_rel_diff_metrics": max(rel.values()),
        "worst_metric": max(rel, key=rel.get),
        "metrics_not_ported": sorted(set(r.metrics) - set(out["metrics"])),
        "status_equal": bool(np.array_equal(np.asarray(r.status), out["status"])),
        "k_fail_equal": bool(np.array_equal(np.asarray(r.k_fail), out["k_fail"])),
    }


def agreement(B: int = 4, K: int = 300) -> dict:
    """float64, noise on (the JAX draws): JAX trajectories/metrics/status against the NumPy loop."""
    import jax

    import autopilot_numpy as AN
    from mfacjax.sim import SaveAt, simulate

    import autopilot_numba as AB

    s = Setup(B, K, "float64")
    r = jax.device_get(simulate(s.loop, s.params, s.keys, s.xs, save=SaveAt(fn=record)))
    ocean = AN.ocean_from_jax(s.loop, s.params, s.keys)
    out = s.numpy_loop().run(
        ocean, K, noise=(lambda z: lambda k: z[k])(AN.noise_from_jax(s.loop, s.params, s.keys, K)), record=RECORD
    )
    out_nb = s.numpy_loop("numba").run(ocean, AB.sensor_streams(s.loop, s.params, s.keys), K, record=True)
    return {
        "B": B,
        "K": K,
        "dtype": "float64",
        "noise": "on: NumPy takes the JAX loop's draws, numba draws them from its streams",
        **_diffs(r, out, RECORD),
        "numba": _diffs(r, out_nb, RECORD),
        "status_jax": np.asarray(r.status).tolist(),
        "k_fail_jax": np.asarray(r.k_fail).tolist(),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "results", "autopilot.json"))
    ap.add_argument("--batches", default="1,64,1024,4096")
    ap.add_argument("--steps", type=int, default=600, help="JAX horizon K (T = 0.1 s; default 600 = 60 s from rest)")
    ap.add_argument(
        "--numpy-steps", default="600,600,100,50", help="NumPy horizon per batch size (comma list or one int)"
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy-repeats", type=int, default=3)
    ap.add_argument(
        "--numpy-budget", type=float, default=20.0, help="seconds of NumPy repeats per B (at least one run)"
    )
    ap.add_argument("--float64", default="64", help="batch sizes also measured in float64 (comma list; '' for none)")
    ap.add_argument(
        "--quick", action="store_true", help="smoke run: B in {1, 64}, K = 240, NumPy K = 24, one repeat, no float64"
    )
    ap.add_argument(
        "--device",
        default="cpu",
        choices=("cpu", "gpu"),
        help="JAX platform (the NumPy and numba ports stay on the CPU)",
    )
    a = ap.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cuda" if a.device == "gpu" else "cpu")
    if a.quick:
        a.batches, a.steps, a.numpy_steps, a.repeats, a.numpy_repeats, a.float64 = "1,64", 240, "24", 1, 1, ""
    import jax
    import jaxlib

    from mfacjax._io import jsonable, versions
    from mfacjax.sim import write_text_atomic

    batches = [int(b) for b in a.batches.split(",")]
    nps = [int(x) for x in a.numpy_steps.split(",")]
    nps = dict(zip(batches, nps if len(nps) == len(batches) else nps[:1] * len(batches)))
    f64 = [int(b) for b in a.float64.split(",") if b]
    t_all = time.perf_counter()
    info = machine_info()
    info.update(jax=jax.__version__, jaxlib=jaxlib.__version__, numpy=np.__version__, backend=jax.default_backend(),
                XLA_FLAGS=os.environ.get("XLA_FLAGS", ""), load_average_at_start=list(os.getloadavg()))
    import numba

    from mfacjax.sim import montecarlo

    info.update(numba=numba.__version__, numba_threads=numba.get_num_threads())

    if hasattr(montecarlo, "host_workers"):  # simulate may run a large batch from several host threads
        info["simulate_host_workers"] = montecarlo.host_workers()
    print(
        f"# {info.get('cpu_model', '?')}, {info['cpus_allowed']} CPUs, jax {jax.__version__}, numpy {np.__version__}, "
        f"load {info['load_average_at_start']}",
        flush=True,
    )

    rows, check = {}, None
    for dtype in ["float32", "float64"]:
        if dtype == "float64":
            # float32 first with x64 off, exactly as the study runs; then x64 for the float64 parts
            jax.config.update("jax_enable_x64", True)
            check = agreement()
            for name, c in (("NumPy", check), ("numba", check["numba"])):
                print(
                    f"# agreement {name} float64, {check['B']} seeds x {check['K']} steps, noise on: max|dx| "
                    f"{max(c['max_abs_diff_trajectory'].values()):.2e}, metrics max rel "
                    f"{c['max_rel_diff_metrics']:.2e} "
                    f"({c['worst_metric']}), status equal {c['status_equal']}, k_fail equal {c['k_fail_equal']}",
                    flush=True,
                )
        for B in batches if dtype == "float32" else f64:
            j = measure_jax(B, a.steps, dtype, a.repeats, anatomy=(B == batches[0] and dtype == "float32"))
            n = measure_numpy(B, nps.get(B, nps[batches[-1]]), dtype, a.numpy_repeats, a.numpy_budget)
            m = measure_numba(B, a.steps, dtype, a.repeats)
            row = {
                "jax": j,
                "numpy": n,
                "numba": m,
                "ratio_jax_over_numpy": j["seed_steps_per_s"] / n["seed_steps_per_s"],
                "ratio_jax_over_numba": j["seed_steps_per_s"] / m["seed_steps_per_s"],
                "load_average": list(os.getloadavg()),
            }
            rows[f"{dtype}/{B}"] = row
            print(
                f"{dtype} B={B:5d} JAX {j['seed_steps_per_s']:10.0f} seed-steps/s (first call {j['first_call_s']:.1f} "
                "s = "
                f"lower {j['lower_s']:.1f} + compile {j['compile_s']:.1f} (cpu {j['compile_cpu_s']:.1f}) + run) | "
                f"NumPy {n['seed_steps_per_s']:10.0f} "
                f"(K={n['K']}) | numba {m['seed_steps_per_s']:10.0f} ({m['threads']} threads) | JAX/NumPy "
                f"{row['ratio_jax_over_numpy']:6.2f} | JAX/numba {row['ratio_jax_over_numba']:5.2f} | load "
                f"{row['load_average'][0]:.1f}",
                flush=True,
            )

    targets = {}
    key = "float32/1024"
    if key in rows:
        ratio = rows[key]["ratio_jax_over_numpy"]
        targets["jax_ge_50x_numpy_at_B_1024 (issue 9)"] = {"met": ratio >= TARGET_RATIO, "value": ratio}
        targets["jax_ge_3x_numpy_at_B_1024 (issue 18)"] = {"met": ratio >= TARGET_NUMPY, "value": ratio}
    big = {
        k: r["ratio_jax_over_numba"]
        for k, r in rows.items()
        if k.startswith("float32/") and int(k.split("/")[1]) >= 1024
    }
    if big:
        targets["jax_ge_1x_numba_all_cores_at_B_ge_1024 (issue 18)"] = {
            "met": min(big.values()) >= TARGET_NUMBA,
            "values": big,
        }
    comp = {k: r["jax"]["compile_s"] for k, r in rows.items()}
    targets["compile_le_10s"] = {"met": all(v <= TARGET_COMPILE_S for v in comp.values()), "values": comp,
                                 "cpu_s": {k: r["jax"]["compile_cpu_s"] for k, r in rows.items()},
                                 "first_call_s": {k: r["jax"]["first_call_s"] for k, r in rows.items()}}
    for name, t in targets.items():
        print(f"target {name}: {'MET' if t['met'] else 'NOT MET'}  {t.get('value', t.get('values'))}")
    result = {
        "benchmark": "autopilot closed loop (scenario Lv.2, autopilot('ieso_ffdl'), T-SEA I, ALOS, ocean with noise)",
        "command": " ".join([os.path.relpath(sys.executable)] + [os.path.relpath(sys.argv[0])] + sys.argv[1:]),
        "config": {
            "controller": CONTROLLER,
            "batches": batches,
            "jax_steps": a.steps,
            "numpy_steps": nps,
            "repeats": a.repeats,
            "numpy_repeats": a.numpy_repeats,
            "numpy_budget_s": a.numpy_budget,
            "float64_batches": f64,
            "sample_time_s": 0.1,
            **vehicle_model(),
            "path": "mfacjax.guidance.LV2_WAYPOINTS",
            "jax_driver": "mfacjax.sim.simulate, SaveAt(steps=False), default chunks",
            "numpy": "benchmarks/autopilot_numpy.py NumpyAutopilot, (B,) arrays, same params/ocean/sensor draws as JAX",
            "numba": "benchmarks/autopilot_numba.py NumbaAutopilot, prange over seeds, scalar float64, same "
                     "params/ocean, "
            "draws its own sensor noise from the JAX loop's streams",
        },
        "machine": info,
        "versions": versions(),
        "agreement": check,
        "per_B": rows,
        "targets": targets,
        "measurement_notes": {
            "throughput": "seed-steps/s = B*K/time, best of the repeats after a warm-up call (JAX) / best of the "
                          "repeats (NumPy)",
            "first_call": "wall time of the first simulate call after jax.clear_caches(): trace + compile + one run of "
                          "K steps",
            "lower_compile": "jax.jit(simulate).lower() and .compile() of the same program after jax.clear_caches()",
            "machine": "2-core VM shared with other jobs: wall times include their load (load_average_at_start)",
        },
        "total_wall_s": time.perf_counter() - t_all,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    import json

    result["machine"]["load_average_at_end"] = list(os.getloadavg())
    write_text_atomic(a.out, json.dumps(jsonable(result), indent=1, allow_nan=False))
    print(f"wrote {a.out} ({result['total_wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
