"""XLA flag sets (``mfacjax/_xla_flags.py``): results against float64 references, and speed.

One worker process per flag set (XLA reads its flags once per process; the worker is started
with ``MFACJAX_XLA_FLAGS=<set>``). Each worker computes, in float32:

* the **calm** Lv.2 mission (IESO-FFDL, whole mission, current, waves and sensor noise at zero
  amplitude: a deterministic run, the same compiled program as the ocean run) — every metric;
* the Lv.2 mission in its **ocean** (``--lv2-seeds`` seeds) — every metric per seed, status;
* the paper's **benchmark** loop (FFDL(3,3), default gains, ``--bench-steps``) — ``y(k)``;

and the ``default`` worker also computes the calm mission and the benchmark in float64: the
references. A set passes when its calm metrics and benchmark trajectory are within the
tolerances below of float64, and its ocean results within ``OCEAN_RTOL`` of the default set's
float32 seed by seed (with random draws, float32 and float64 sample different noise from one
key: only float32 compares seed by seed). ``tests/test_xla_flags.py`` runs exactly this.

With ``--rounds R`` the workers then time one call each in turn (the order reversed every other
round; medians; wall and process-CPU seconds) on the Lv.2 chunk ``--time-seeds`` × ``--time-steps``:

    python benchmarks/flag_sets.py --rounds 7 --out benchmarks/results/flag_sets.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SETS = ("default", "hoisted", "hoisted+512", "512")
#: Tolerances, each ~10x what the default set measured on an AMD EPYC (AVX2), jax 0.10.2
#: (docs/scale.md, "XLA flag sets"): the calm mission float32 vs float64 — key metrics 4.2e-6
#: (corner deviation), every metric 2.9e-4 (PG motion, a sum of small increments); the benchmark
#: trajectory ~1e-7 (tests/test_sim.py); the ocean mission, hoisted vs default float32: 1.8e-6.
KEY_METRICS = ("cross_track_rmse", "depth_rmse", "heading_rmse", "pitch_rmse", "corner_deviation", "completion_time")
CALM_KEY_RTOL = 5e-5
CALM_ALL_RTOL = 3e-3
BENCH_ATOL = 1e-6
OCEAN_RTOL = 1e-4


# ----------------------------------------------------------------------------- worker side
def calm_ocean(dtype):
    """Ocean params with no current (speed 0), no waves (H_s = 0) and no sensor noise (every σ 0):
    the mission is deterministic, while the loop — and so the compiled program — is the one of
    the ocean run (the random draws still happen; every one of them is multiplied by zero)."""
    from mfacjax.ocean import Ocean

    zero = dict(sigma_position=0.0, sigma_depth=0.0, sigma_attitude=0.0, sigma_rate=0.0, sigma_velocity=0.0)
    return Ocean().params(current_speed=0.0, hs=0.0, sensors=zero, dtype=dtype)


def lv2(seeds: int, steps: int, dtype, calm: bool = False):
    """``(metrics {name: [seeds]}, status [seeds])`` of the Lv.2 mission (keys ``seed_keys(0, seeds)``).
    ``calm``: :func:`calm_ocean` — comparable step for step between float32 and float64 (in the
    ocean the two dtypes draw different random samples from the same key, so only the float32
    results of the flag sets compare seed by seed)."""
    import numpy as np

    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.scenarios.lv2_controllers import build_autopilot
    from mfacjax.sim import SaveAt, seed_keys, simulate

    loop = build_autopilot("ieso_ffdl")
    params = loop.params(
        waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=dtype, **({"ocean": calm_ocean(dtype)} if calm else {})
    )
    r = simulate(loop, params, seed_keys(0, seeds), loop.inputs(steps, dtype=dtype), save=SaveAt(steps=False))
    return {k: np.asarray(v, np.float64).tolist() for k, v in r.metrics.items()}, np.asarray(r.status).tolist()


def bench(steps: int, dtype):
    """The benchmark loop's output trajectory ``y(1…K)`` (one noise-free run, FFDL(3,3) with its
    default gains: the loop of ``tests/test_sim.py::test_float32_agrees_with_float64``)."""
    import jax.numpy as jnp
    import numpy as np

    from mfacjax import controllers, loops, plants
    from mfacjax.references import paper_reference
    from mfacjax.sim import SaveAt, seed_keys, simulate

    ctrl = controllers.ffdl(3, 3)
    loop = loops.siso(plants.PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(dtype=jnp.dtype(dtype)))
    r = simulate(loop, p, seed_keys(0, 1), loop.inputs(jnp.asarray(paper_reference(steps), dtype)), save=SaveAt())
    return np.asarray(r.trajectory.y, np.float64)[0]


def worker(a) -> int:
    from mfacjax import _xla_flags

    import jax
    import jax.numpy as jnp

    if a.f64:
        jax.config.update("jax_enable_x64", True)
    out = {"flags": _xla_flags.record()}
    t0 = time.perf_counter()
    m, st = lv2(a.lv2_seeds, a.lv2_steps, jnp.float32)
    out["ocean_f32"] = {"metrics": m, "status": st}
    m, st = lv2(a.lv2_seeds, a.lv2_steps, jnp.float32, calm=True)  # same shapes: the ocean run's program
    out["calm_f32"] = {"metrics": m, "status": st}
    out["bench_f32"] = bench(a.bench_steps, jnp.float32).tolist()
    if a.f64:
        m, st = lv2(a.lv2_seeds, a.lv2_steps, jnp.float64, calm=True)
        out["calm_f64"] = {"metrics": m, "status": st}
        out["bench_f64"] = bench(a.bench_steps, jnp.float64).tolist()
    out["results_s"] = time.perf_counter() - t0
    if a.rounds:
        from mfacjax.guidance import LV2_WAYPOINTS, waypoints
        from mfacjax.scenarios.lv2_controllers import build_autopilot
        from mfacjax.sim import SaveAt, seed_keys, simulate

        loop = build_autopilot("ieso_ffdl")
        params = loop.params(waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=jnp.float32)
        keys, xs = seed_keys(1, a.time_seeds), loop.inputs(a.time_steps, dtype=jnp.float32)
        fn = jax.jit(lambda p, k, x: simulate(loop, p, k, x, save=SaveAt(steps=False)))
        c0, t0 = time.process_time(), time.perf_counter()
        jax.block_until_ready(fn(params, keys, xs))
        out["time_first_call_s"], out["time_first_call_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    print(json.dumps(out), flush=True)
    if a.rounds:
        for _ in sys.stdin:  # one timed call per line
            c0, t0 = time.process_time(), time.perf_counter()
            jax.block_until_ready(fn(params, keys, xs))
            print(
                json.dumps(
                    {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0, "load": os.getloadavg()[0]}
                ),
                flush=True,
            )
    return 0


# ----------------------------------------------------------------------------- parent side
def start(name: str, a, f64: bool) -> subprocess.Popen:
    env = dict(os.environ, MFACJAX_XLA_FLAGS=name, MFACJAX_XLA_FLAGS_ALLOW_UNSAFE="1", JAX_PLATFORMS="cpu",
               PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]))
    env.pop("XLA_FLAGS", None)  # each worker runs its set and nothing else
    argv = [
        sys.executable,
        os.path.abspath(__file__),
        "--worker",
        "--lv2-seeds",
        str(a.lv2_seeds),
        "--lv2-steps",
        str(a.lv2_steps),
        "--bench-steps",
        str(a.bench_steps),
        "--rounds",
        str(a.rounds),
        "--time-seeds",
        str(a.time_seeds),
        "--time-steps",
        str(a.time_steps),
    ] + (["--f64"] if f64 else [])
    return subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)


def verdict(res: dict, ref: dict) -> dict:
    """One set's float32 results against the references: the calm mission's metrics and the
    benchmark trajectory against float64; the ocean mission's per-seed metrics against the
    ``default`` set's float32 (``ref`` is the default worker's output)."""
    import numpy as np

    def rel(a, b):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-12)))

    calm = {k: rel(v, ref["calm_f64"]["metrics"][k]) for k, v in res["calm_f32"]["metrics"].items()}
    ocean = {k: rel(v, ref["ocean_f32"]["metrics"][k]) for k, v in res["ocean_f32"]["metrics"].items()}
    dy = float(np.max(np.abs(np.asarray(res["bench_f32"]) - np.asarray(ref["bench_f64"]))))
    checks = {
        "calm_status": res["calm_f32"]["status"] == ref["calm_f64"]["status"] == [0] * len(ref["calm_f64"]["status"]),
        "calm_key_metrics": max(calm[k] for k in KEY_METRICS) < CALM_KEY_RTOL,
        "calm_all_metrics": max(calm.values()) < CALM_ALL_RTOL,
        "bench_trajectory": dy < BENCH_ATOL,
        "ocean_status": res["ocean_f32"]["status"] == ref["ocean_f32"]["status"],
        "ocean_vs_default_f32": max(ocean.values()) < OCEAN_RTOL,
        "ocean_finite": bool(np.all(np.isfinite(res["ocean_f32"]["metrics"]["cross_track_rmse"]))),
    }
    return {"calm_max_rel_vs_f64": calm, "ocean_max_rel_vs_default_f32": ocean, "bench_max_abs_vs_f64": dy,
            "ocean_mean_cross_track_rmse_m": float(np.mean(res["ocean_f32"]["metrics"]["cross_track_rmse"])),
            "checks": checks, "ok": all(checks.values())}


def run(a) -> dict:
    procs = {s: start(s, a, f64=(s == "default")) for s in a.sets}
    res = {s: json.loads(p.stdout.readline()) for s, p in procs.items()}
    ref = res["default"]
    out = {"sets": {s: {"flags": r["flags"], **verdict(r, ref)} for s, r in res.items()}}
    if a.rounds:
        times = {s: [] for s in a.sets}
        for r in range(a.rounds):
            for s in (a.sets if r % 2 == 0 else a.sets[::-1]):
                procs[s].stdin.write("go\n")
                procs[s].stdin.flush()
                times[s].append(json.loads(procs[s].stdout.readline()))
        ss = a.time_seeds * a.time_steps
        for s in a.sets:
            wall, cpu = statistics.median(t["wall"] for t in times[s]), statistics.median(t["cpu"] for t in times[s])
            out["sets"][s].update(
                first_call_s=res[s]["time_first_call_s"],
                first_call_cpu_s=res[s]["time_first_call_cpu_s"],
                wall_s=wall,
                cpu_s=cpu,
                seed_steps_per_s=ss / wall,
                seed_steps_per_cpu_s=ss / cpu,
                load=[t["load"] for t in times[s]],
            )
    for p in procs.values():
        p.stdin.close()
        p.wait()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--f64", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--sets", type=lambda s: tuple(s.split(",")), default=SETS)
    ap.add_argument("--lv2-seeds", type=int, default=4)
    ap.add_argument("--lv2-steps", type=int, default=4200)
    ap.add_argument("--bench-steps", type=int, default=700)
    ap.add_argument("--rounds", type=int, default=0, help="timed calls per set (0: results only)")
    ap.add_argument("--time-seeds", type=int, default=256)
    ap.add_argument("--time-steps", type=int, default=4200)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    if a.worker:
        return worker(a)
    if "default" not in a.sets:
        ap.error("--sets must include default (it computes the float64 references)")
    sys.path.insert(0, ROOT)
    from mfacjax import _host, _io

    t0 = time.perf_counter()
    out = {
        "command": " ".join([os.path.relpath(__file__, ROOT)] + (argv if argv is not None else sys.argv[1:])),
        "machine": _host.machine(),
        "versions": _io.versions(),
        "tolerances": {
            "calm_key_rtol": CALM_KEY_RTOL,
            "calm_all_rtol": CALM_ALL_RTOL,
            "bench_atol": BENCH_ATOL,
            "ocean_rtol": OCEAN_RTOL,
        },
        "lv2_seeds": a.lv2_seeds,
        "lv2_steps": a.lv2_steps,
        "bench_steps": a.bench_steps,
        "time_seeds": a.time_seeds,
        "time_steps": a.time_steps,
        **run(a),
    }
    out["wall_s"] = time.perf_counter() - t0
    out["load_average_end"] = list(os.getloadavg())
    for s, v in out["sets"].items():
        t = f" {v['seed_steps_per_cpu_s']:.3g} seed-steps/CPU-s, {v['seed_steps_per_s']:.3g}/s" if "cpu_s" in v else ""
        bad = [c for c, ok in v["checks"].items() if not ok]
        print(
            f"{s:12s} {'ok ' if v['ok'] else 'BAD ' + ','.join(bad)} calm vs f64 ≤ "
            f"{max(v['calm_max_rel_vs_f64'].values()):.1e}, "
            f"ocean vs default f32 ≤ {max(v['ocean_max_rel_vs_default_f32'].values()):.1e} (mean cross-track RMSE "
            f"{v['ocean_mean_cross_track_rmse_m']:.4f} m), bench |dy| ≤ {v['bench_max_abs_vs_f64']:.1e}{t}"
        )
    if a.out:
        _io.write_json(a.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
