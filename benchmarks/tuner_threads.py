"""The tuner's compiled calls on one host thread against all of them (``Engine.parts``), interleaved.

For each case (``benchmarks/gradient_cost.py``'s cases: a scenario's tuning problem, its gains,
``B`` seeds, the horizon) the same Engine calls are compiled for ``w = 1`` and for ``w =``
:func:`mfacjax.sim.montecarlo.host_workers` and then timed in turn — one call of each variant per
round, ``--rounds`` rounds, medians; wall clock — for

* ``batch``: :meth:`Engine.batch` with ``--candidates`` candidates (a random-search batch or
  CMA-ES generation),
* ``grad``: :meth:`Engine.gradient_fn` in forward mode (value, gradient and per-seed
  contributions on ``B`` seeds),

and their results compared (the batch's costs bit-equal, the gradient to rounding). The record
states the CPU, its ISA and the load (``mfacjax._host.machine``), the package versions, the XLA flag set and
flags in effect (``mfacjax._io.versions``).

    python benchmarks/tuner_threads.py --out benchmarks/results/tuner_threads.json
    python benchmarks/tuner_threads.py --cases lv2 --lv2-steps 600 --seeds 32 --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import gradient_cost as GC  # noqa: E402

from mfacjax import _host  # noqa: E402
from mfacjax._io import versions  # noqa: E402
from mfacjax.sim import montecarlo  # noqa: E402


def timed(f) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = jax.block_until_ready(f())
    return time.perf_counter() - t0, out


def run_case(name: str, seeds: int | None, lv2_steps: int | None, n: int, rounds: int, force: bool) -> dict:
    workers = montecarlo.host_workers()
    calls, compile_s = {}, {}
    for w in (1, workers):
        montecarlo.host_workers(w)
        eng, _, B = GC.case(name, seeds, lv2_steps)
        if force:
            eng.min_runs_per_thread = 1
        split = {"batch": eng.parts(n, B)[0], "grad": eng.parts(B, eng.d)[0]}
        rng = np.random.default_rng(0)
        Z = eng.z0[None, :] + 0.2 * rng.standard_normal((n, eng.d))
        keys = eng.keys(0)
        f, c1 = eng.batch(n, eng.K)
        g, c2 = eng.gradient_fn(eng.K, "forward")
        z = jnp.asarray(eng.z0, eng.dtype)
        x = eng.xs(eng.K)
        calls[w] = {"batch": (lambda f=f, Z=Z, keys=keys: f(Z, keys)),
                    "grad": (lambda g=g, z=z, keys=keys, p=eng.params, x=x: g(z, keys, p, x))}
        compile_s[w] = c1 + c2
        for c in calls[w].values():
            c()  # warm-up
    montecarlo.host_workers(workers)
    times = {w: {k: [] for k in calls[w]} for w in calls}
    outs = {}
    for _ in range(rounds):
        for k in ("batch", "grad"):
            for w in calls:
                dt, out = timed(calls[w][k])
                times[w][k].append(dt)
                outs[(w, k)] = out
    med = {w: {k: statistics.median(v) for k, v in times[w].items()} for w in times}
    b1, b2 = np.asarray(outs[(1, "batch")]), np.asarray(outs[(workers, "batch")])
    g1, g2 = (np.asarray(outs[(1, "grad")][1]), np.asarray(outs[(workers, "grad")][1]))
    return {
        "case": name, "B": B, "K": eng.K, "d": eng.d, "candidates": n, "workers": workers, "rounds": rounds,
        "threads_used": split, "forced": force,
        "median_s": {str(w): med[w] for w in med},
        "speedup": {k: med[1][k] / med[workers][k] for k in ("batch", "grad")},
        "compile_s": {str(w): compile_s[w] for w in compile_s},
        "batch_bit_equal": bool(np.array_equal(b1, b2)),
        "grad_max_rel": float(np.max(np.abs(g1 - g2)) / max(np.max(np.abs(g1)), 1e-300)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="benchmark-4,lv2")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--lv2-steps", type=int, default=600)
    ap.add_argument("--candidates", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--force-split", action="store_true", help="split every call (Engine.min_runs_per_thread = 1)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    res = {"host": _host.machine(), "versions": versions(), "load_before": os.getloadavg(), "cases": []}
    for name in a.cases.split(","):
        r = run_case(name, a.seeds, a.lv2_steps, a.candidates, a.rounds, a.force_split)
        print(json.dumps(r))
        res["cases"].append(r)
    res["load_after"] = os.getloadavg()
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
