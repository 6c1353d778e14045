"""Signal-to-noise ratio of the tuning gradient against the number of seeds per estimate, on the
Lv.2 whole mission, with and without the training surrogate (docs/tuning.md, "Gradient variance
and cost").

Workload: the ``mfacjax tune --scenario lv2`` loss (the scenario's objective terms and failed-seed
penalty, mean over seeds) on the whole mission (K = 4200 samples, 420 s), float32, at the
controller's shipped gains; gains = the tuner's default paths of that controller
(:func:`mfacjax.studies.tune.default_paths`), differentiated in the unconstrained space ``z``.

Per seed ``i`` of ``M`` training seeds the forward-mode gradient ``g_i = ∂J_i/∂z`` (one vmapped
``jax.jvp`` per gain direction; the per-seed costs' tangents are the per-seed gradients, at the
cost of the mean's). For ``n`` seeds per estimate the ``M // n`` disjoint subsets give estimates
``ĝ_s = mean_{i ∈ s} g_i`` and, per gain,

    SNR_subsets(n) = |mean_s ĝ_s| / std_s ĝ_s          (ddof 1; only with at least 4 subsets)
    SNR_iid(n)     = √n · |mean_i g_i| / std_i g_i      (the same for i.i.d. seeds, from all M)

"exact": the loop as evaluated (τ = 0, guard as built); "surrogate": the training surrogate at
temperature ``--tau`` (:func:`mfacjax.tuning.surrogate.training_params`, corridor relaxed, the
corridor barrier in the objective: :func:`mfacjax.tuning.surrogate.training_objective`). One
compiled function serves both (τ is traced).

    python benchmarks/gradient_snr.py --out benchmarks/results/gradient_snr.json
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree


def per_seed_gradients(prob, gains, *, tau: float, seeds: int, block: int, seed: int = 0):
    """``(J (M,), g (M, n), names)``: per-seed cost and forward-mode gradient in ``z`` of the first
    ``seeds`` training keys of step 0, ``block`` seeds per call; τ = 0: the exact objective,
    τ > 0: the training surrogate."""
    from mfacjax import tuning
    from mfacjax.sim.rollout import horizon
    from mfacjax.tuning import surrogate

    z = tuning.unconstrain(prob.params, gains)
    flat, unravel = ravel_pytree(z)
    n = flat.shape[0]
    exact_obj = prob.loss.objective
    train_obj = surrogate.training_objective(exact_obj, prob.params)
    K = horizon(prob.xs)
    basis = jnp.eye(n, dtype=flat.dtype)

    @jax.jit
    def block_grads(keys, t):
        def J(v):
            p = surrogate.training_params(tuning.constrain(unravel(v), prob.params), t)
            r = prob.loss.run(p, keys, prob.xs)
            je = exact_obj.per_seed(r.metrics, r.status, r.k_fail, K)
            jt = train_obj.per_seed(r.metrics, r.status, r.k_fail, K)
            return jnp.where(t > 0, jt, je)

        return jax.vmap(lambda d: jax.jvp(J, (flat,), (d,)), out_axes=(None, 0))(basis)

    all_keys = tuning.train_keys(seed, 0, seeds)
    Js, Gs = [], []
    for b0 in range(0, seeds, block):
        v, g = jax.device_get(block_grads(all_keys[b0:b0 + block], jnp.asarray(tau, flat.dtype)))
        Js.append(np.asarray(v))
        Gs.append(np.asarray(g).T)
    return np.concatenate(Js), np.concatenate(Gs), flat_names(z)


def flat_names(z) -> list[str]:
    """The dotted gain name of each element of ``ravel_pytree(z)`` (its order: sorted dict keys)."""
    out = []
    for path, _ in jax.tree_util.tree_flatten_with_path(z)[0]:
        out.append(".".join(str(getattr(k, "key", getattr(k, "idx", k))) for k in path))
    return out


def snr_table(g: np.ndarray, sizes) -> dict:
    """Per ``n``: SNR per gain by disjoint subsets and by the i.i.d. formula (module docstring)."""
    M = g.shape[0]
    mean, std = g.mean(0), g.std(0, ddof=1)
    out = {}
    for n in sizes:
        row = {
            "seeds_per_estimate": n,
            "snr_iid": (np.sqrt(n) * np.abs(mean) / np.where(std > 0, std, np.nan)).tolist(),
        }
        S = M // n
        if S >= 4:  # fewer subsets give no usable std
            est = g[: S * n].reshape(S, n, -1).mean(1)
            sd = est.std(0, ddof=1)
            row["subsets"] = S
            row["snr_subsets"] = (np.abs(est.mean(0)) / np.where(sd > 0, sd, np.nan)).tolist()
        out[str(n)] = row
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controllers", default="ieso_ffdl,pid")
    ap.add_argument("--seeds", type=int, default=256, help="M: per-seed gradients computed per controller and setting")
    ap.add_argument("--block", type=int, default=128, help="seeds per compiled call")
    ap.add_argument("--sizes", default="8,16,32,64,128")
    ap.add_argument(
        "--tau", type=float, default=0.1, help="surrogate temperature (relative to each limit's half-width)"
    )
    ap.add_argument("--horizon", type=int, default=None, help="samples (default: the whole mission)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from closed_loop import machine_info  # CPU model and SIMD width, as every benchmark
    from gradients import write_result

    from mfacjax.studies.tune import default_paths, problem

    sizes = [int(s) for s in args.sizes.split(",")]
    load_start = os.getloadavg()
    t_all = time.perf_counter()
    results = []
    for ctrl in args.controllers.split(","):
        prob = problem("lv2", horizon=args.horizon, controller=ctrl)
        gains = default_paths(prob)
        for label, tau in (("exact", 0.0), ("surrogate", args.tau)):
            t0 = time.perf_counter()
            J, g, names = per_seed_gradients(prob, gains, tau=tau, seeds=args.seeds, block=args.block)
            wall = time.perf_counter() - t0
            tab = snr_table(g, sizes)
            results.append(
                {
                    "controller": ctrl,
                    "setting": label,
                    "tau": tau,
                    "steps": int(prob.xs.k.shape[0]),
                    "gains": names,
                    "seeds": args.seeds,
                    "cost_mean": float(J.mean()),
                    "cost_std": float(J.std(ddof=1)),
                    "grad_mean": g.mean(0).tolist(),
                    "grad_std": g.std(0, ddof=1).tolist(),
                    "grad_zero_fraction": (g == 0).mean(0).tolist(),
                    "nonfinite": int((~np.isfinite(g)).sum()),
                    "snr": tab,
                    "wall_s": wall,
                    "load_average_1_5_15min": os.getloadavg(),
                }
            )
            med = {
                n: float(np.nanmedian(r.get("snr_subsets", r["snr_iid"])))
                for n, r in ((int(k), v) for k, v in tab.items())
            }
            print(
                f"{ctrl:10s} {label:9s} J {J.mean():.4g} ± {J.std(ddof=1):.3g}; median SNR over gains by n: "
                + ", ".join(f"{n}: {v:.2f}" for n, v in med.items())
                + f"  ({wall:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    res = {
        "workload": "lv2 tuning loss (scenario objective, mean over seeds), whole mission unless --horizon, float32, "
                    "shipped gains, "
        "forward-mode per-seed gradients in the unconstrained space",
        "machine": machine_info()
        | {"load_average_1_5_15min_start": load_start, "load_average_1_5_15min_end": os.getloadavg()},
        "versions": {"jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()},
        "command": " ".join(sys.argv),
        "wall_s": time.perf_counter() - t_all,
        "results": results,
    }
    write_result(args.out, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
