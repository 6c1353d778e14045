"""The MIMO study (docs/mimo.md; ``mfacjax reproduce mimo``): every MIMO MFAC scheme of scenario
``mimo`` and, on the same seeds, its decentralised SISO twin (one loop per output/input pair,
:func:`mfacjax.scenarios.mimo.decentralized_setup`). MIMO and decentralised runs with the same
seed see the same noise (both draw ``rng.normals(rng.stream(key), k, 2)``)."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from mfacjax._io import command, versions
from mfacjax.metrics import METRIC_DEFINITIONS
from mfacjax.scenarios import MimoOptions, Scenario, options_of
from mfacjax.scenarios.mimo import MIMO_GAINS, decentralized_setup, siso_gains
from mfacjax.sim import SaveAt, seed_keys, simulate, summarize_metrics
from mfacjax.studies.paper import check_sizes
from mfacjax.studies.result import StudyResult
from mfacjax.studies.settings import Overrides, controller_setups


def _mimo_traj(o):
    return (o.y, o.u, o.Phi, o.y_next)


def _dec_traj(o):
    return (o.y, o.y_next, {n: c.u for n, c in o.channel.items()})


def _per_output(summary: dict[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """``summarize_metrics`` of ``y1_rmse, …`` regrouped as ``{"y1": {"rmse": …}, …}`` (the
    failure counts stay at the top: a run fails as a whole)."""
    out: dict[str, Any] = {n: {} for n in names}
    rest: dict[str, Any] = {}
    for key, v in summary.items():
        head, _, metric = key.partition("_")
        if head in out and metric:
            out[head][metric] = v
        else:
            rest[key] = v
    return {**out, **rest}


def run_mimo(sc: Scenario, *, seeds: int = 5, seed: int = 0, steps: int | None = None, record: str = "full",
             dtype: str = "float32", controllers: tuple[str, ...] | None = None, overrides: Overrides = Overrides(),
             progress=None) -> StudyResult:
    """Every MIMO scheme of ``sc`` and (option ``decentralized``) its decentralised twin."""
    K = sc.steps if steps is None else steps
    check_sizes(seeds, K, seed, record)
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    keys = seed_keys(seed, seeds)
    save = record == "full"
    opt = options_of(sc, MimoOptions)
    noise_std = float(opt.noise_std)
    arrays: dict[str, np.ndarray] = {"y_ref": np.asarray(sc.reference(K))}
    schemes: dict[str, Any] = {}
    dec: dict[str, Any] = {}
    recorded: dict[str, Any] = {}
    for key, loop, params, xs, rec in controller_setups(sc, ctrl, K, dtype, overrides):
        recorded[key] = rec
        c = loop.loop.loop.controller if hasattr(loop.loop, "loop") else loop.loop.controller
        cp = params.controller
        r = jax.device_get(simulate(loop, params, keys, xs, save=SaveAt(fn=_mimo_traj) if save else SaveAt(steps=False)))
        if r.trajectory is not None:
            y, u, Phi, y_next = r.trajectory
            arrays[f"y_{key}"] = np.concatenate([y, y_next[:, -1:]], axis=1)
            arrays[f"u_{key}"] = u
            arrays[f"phi_{key}"] = Phi
        arrays[f"pivot_{key}"] = np.asarray(c.pivot)
        for gname in ("b1", "b2", "alpha"):
            arrays[f"{gname}_{key}"] = np.asarray(getattr(cp, gname))
        arrays[f"status_{key}"] = np.asarray(r.status)
        arrays[f"k_fail_{key}"] = np.asarray(r.k_fail)
        for mname, v in r.metrics.items():
            arrays[f"{mname}_{key}"] = np.asarray(v)
        Phi1 = np.zeros((c.m, c.m * c.L))
        Phi1[:, c.pivot : c.pivot + c.m] = MIMO_GAINS["Phi_p1"]
        rec = {
            "name": c.name, "m": c.m, "Ly": c.Ly, "Lu": c.Lu, "lambda": MIMO_GAINS["lam"],
            "rho": [MIMO_GAINS["rho"]] * c.L, "mu": MIMO_GAINS["mu"], "eta": MIMO_GAINS["eta"], "b1": MIMO_GAINS["b1"],
            "b2": MIMO_GAINS["b2"], "alpha": MIMO_GAINS["alpha"], "Phi1": Phi1.tolist(),
            "u_min": np.asarray(cp.limits.u_min).tolist(), "u_max": np.asarray(cp.limits.u_max).tolist(),
            "du_max": np.asarray(cp.limits.du_max).tolist(),
        }
        schemes[key] = {"controller": rec, "metrics": _per_output(summarize_metrics(r.metrics, r.status), loop.names)}
        if progress is not None:
            progress(key)
        if not opt.decentralized:
            continue
        dloop, dparams, dxs, sc_ctrl = decentralized_setup(sc, key, K, dtype)
        g = siso_gains(MIMO_GAINS)
        dr = jax.device_get(simulate(dloop, dparams, keys, dxs, save=SaveAt(fn=_dec_traj) if save else SaveAt(steps=False)))
        if dr.trajectory is not None:
            yd, ynd, ud = dr.trajectory
            names = loop.names
            arrays[f"y_siso_{key}"] = np.concatenate(
                [np.stack([yd[n] for n in names], -1), np.stack([ynd[n] for n in names], -1)[:, -1:]], axis=1)
            arrays[f"u_siso_{key}"] = np.stack([ud[n] for n in names], -1)
        arrays[f"status_siso_{key}"] = np.asarray(dr.status)
        for mname, v in dr.metrics.items():
            arrays[f"{mname}_siso_{key}"] = np.asarray(v)
        dec[key] = {
            "controller": {"name": sc_ctrl.name, "Ly": sc_ctrl.Ly, "Lu": sc_ctrl.Lu, "per_channel": True, "lambda": g["lam"],
                           "rho": [g["rho"]] * sc_ctrl.L, "mu": g["mu"], "eta": g["eta"], "epsilon": g["eps"],
                           "phi_p1": g["phi_p1"]},
            "metrics": _per_output(summarize_metrics(dr.metrics, dr.status), loop.names),
        }
        if progress is not None:
            progress(f"siso_{key}")
    summary = {
        "study": sc.name,
        "config": {
            **sc.describe(), "plant": dict(sc.record)["plant"], "steps": K, "seeds": seeds, "seed": seed,
            "noise": {"std": noise_std, "kind": "white Gaussian measurement noise per output, mfacjax.rng.normal(stream(key), k, i, m)"},
            "y_bound": opt.y_bound, "dtype": dtype, "record": record, "settings": [str(s) for s in overrides.all],
            "metric_definitions": METRIC_DEFINITIONS, "params": recorded, "command": command(), "versions": versions(),
        },
        "schemes": schemes,
    }
    if opt.decentralized:
        summary["decentralized"] = dec
    figures = {}
    if save:
        from mfacjax.figures.paper import plot_mimo

        noise = "noise-free" if noise_std == 0 else f"measurement noise σ = {noise_std:g}"
        figures[f"{sc.name}.png"] = lambda: plot_mimo(arrays, ctrl, labels=sc.labels,
                                                      title=f"MIMO MFAC on the coupled 2×2 benchmark (HouCoupled2x2), {noise}")
    return StudyResult(sc.name, summary, arrays, figures, table_fn=mimo_table)


def _fmt(v: Any) -> str:
    return "None" if v is None or v != v else format(v, ".5f")


def mimo_table(summary: dict[str, Any]) -> str:
    seeds = summary["config"]["seeds"]
    lines = []
    for group, rows in (("MIMO", summary["schemes"]), ("SISO", summary.get("decentralized", {}))):
        for name, res in rows.items():
            m = res["metrics"]
            outs = [k for k in m if isinstance(m[k], dict) and "rmse" in m[k]]
            cells = ", ".join(f"{o} {_fmt(m[o]['rmse']['mean'])}" for o in outs)
            lines.append(f"  {group} {name:5s} RMSE {cells}  failed {m['failed']}/{seeds}")
    return "\n".join(lines)
