"""The accuracy budget of the AUV model (docs/vehicle.md): the reference, the candidates, the errors.

Reference: the same vehicle by RK4 at h = 0.01 s (``mfacjax.plants.auv.vehicle.REFERENCE``:
``n_sub = 10`` at T = 0.1 s, lags integrated with the body, cross-flow integral exact) in the
reference ocean (``mfacjax.ocean.ocean.REFERENCE_OCEAN``: 64 equal-width wave bands), float64.

Budget: every manoeuvring-trial value of ``mfacjax maneuver`` (speed, turn, pitch, zig-zag with
their default arguments, both presets) within 0.5 % of the reference; the Lv.2 per-seed
cross-track RMSE (IESO-FFDL autopilot, whole mission, 4200 samples, all noise on) within 1 % of
the reference on every one of 64 seeds.

    python benchmarks/accuracy_budget.py --out benchmarks/results/accuracy_budget.json
    python benchmarks/accuracy_budget.py --candidates default --lv2-seeds 16   # quicker

``tests/test_accuracy_budget.py`` pins the chosen model against the reference values stored in
the JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax.ocean import Ocean
from mfacjax.ocean.ocean import REFERENCE_OCEAN
from mfacjax.plants.auv import AUV
from mfacjax.plants.auv.vehicle import REFERENCE

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from closed_loop import machine_info  # noqa: E402  (one helper for all benchmarks)

PRESETS = ("remus100", "tsea1")
TRIAL_BUDGET = 0.005  # relative, every manoeuvring-trial value
LV2_BUDGET = 0.01  # relative, per-seed cross-track RMSE
LV2_K = 4200

#: model variants (static AUV / Ocean configurations, preset set per trial)
CANDIDATES: dict[str, tuple[dict, dict]] = {
    # name: (AUV config, Ocean config); U64 = the reference wave field (64 equal-width bands)
    "reference": (dict(n_sub=10, n_strips=None, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "reference_lagexact": (dict(n_sub=10, actuators="exact"), dict(n_waves=64, wave_bands="uniform")),
    "before": (dict(n_sub=5, n_strips=20, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "sub5_lagrk4": (dict(n_sub=5, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "sub2_lagrk4": (dict(n_sub=2, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "sub1_lagrk4": (dict(n_sub=1, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "sub2_lagexact": (dict(n_sub=2, actuators="exact"), dict(n_waves=64, wave_bands="uniform")),
    "sub1_lagexact": (dict(n_sub=1, actuators="exact"), dict(n_waves=64, wave_bands="uniform")),
    "sub1_strips4": (dict(n_sub=1, n_strips=4, actuators="exact"), dict(n_waves=64, wave_bands="uniform")),
    "default": ({}, {}),
    "waves_E8": ({}, dict(n_waves=8, wave_bands="energy")),
    "waves_E16": ({}, dict(n_waves=16, wave_bands="energy")),
    "waves_E32": ({}, dict(n_waves=32, wave_bands="energy")),
    "waves_E64": ({}, dict(n_waves=64, wave_bands="energy")),
    "waves_U16": ({}, dict(n_waves=16)),
    "waves_U32": ({}, dict(n_waves=32)),
    # float32 (what the Monte Carlo runs), against the reference in float32: the per-step draws
    # of a seed (current direction, wave phases) differ between float32 and float64
    "reference_f32": (dict(n_sub=10, n_strips=None, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "before_f32": (dict(n_sub=5, n_strips=20, actuators="rk4"), dict(n_waves=64, wave_bands="uniform")),
    "default_f32": ({}, {}),
    "waves_E16_f32": ({}, dict(n_waves=16, wave_bands="energy")),
}


TRIALS_SKIP = (
    "waves_E8",
    "waves_E16",
    "waves_E32",
    "waves_E64",
    "waves_U16",
    "waves_U32",
    "reference_f32",
    "default_f32",
    "before_f32",
    "waves_E16_f32",
)  # ocean-only variants: same trials


def vehicle(preset: str, cfg: dict) -> AUV:
    return AUV(preset, **cfg)


@contextlib.contextmanager
def _maneuvers_with(cfg: dict):
    """``mfacjax.maneuvers`` builds ``AUV(preset, n_sub=n_sub)``; run its trials with the
    variant ``cfg`` instead (its ``n_sub`` argument is overridden)."""
    try:
        import mfacjax.studies.maneuvers as man
    except ImportError:
        import mfacjax.maneuvers as man

    def build(preset, n_sub=None, **kw):
        return AUV(preset, **{**kw, **cfg}) if cfg else AUV(preset)

    with mock.patch.object(man, "AUV", build):
        yield man


KINDS = ("speed", "turn", "pitch", "zigzag")


def trial_values(preset: str, cfg: dict, kinds: tuple[str, ...] = KINDS) -> dict[str, float]:
    """Every scalar value of the trials ``kinds`` of ``mfacjax maneuver`` (default arguments),
    calm water, float64, for the vehicle variant ``cfg`` (``{}``: the default model)."""
    out: dict[str, float] = {}
    with _maneuvers_with(cfg) as man:
        for name in kinds:
            fn = getattr(man, f"{name}_trial")
            res, _ = fn(preset)
            for k, v in res.items():
                if isinstance(v, bool) or k == "rudder_deg":
                    continue
                if isinstance(v, list):
                    for i, x in enumerate(v):
                        out[f"{name}.{k}[{i}]"] = float(x)
                else:
                    out[f"{name}.{k}"] = float(v)
    return out


def lv2_autopilot(**kw):
    """The guarded Lv.2 IESO-FFDL autopilot with blocks ``kw`` (vehicle, ocean), from the
    scenario's builder (``mfacjax.scenarios.lv2_controllers``) or, in older trees, the loop's."""
    try:
        from mfacjax.scenarios.lv2_controllers import build_autopilot
    except ImportError:
        from mfacjax.loops.autopilot import autopilot as build_autopilot
    return build_autopilot("ieso_ffdl", **kw)


def lv2_cross_track(vcfg: dict, ocfg: dict, seeds: int, *, steps: int = LV2_K, dtype=jnp.float64) -> np.ndarray:
    """Per-seed cross-track RMSE [m] of Lv.2 (IESO-FFDL, one mission per seed, keys
    ``seed_keys(0, seeds)``) with the vehicle and ocean variants."""
    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.sim import SaveAt, seed_keys, simulate

    loop = lv2_autopilot(vehicle=AUV("tsea1", **vcfg), ocean=Ocean(**ocfg))
    params = loop.params(waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=dtype)
    r = simulate(loop, params, seed_keys(0, seeds), loop.inputs(steps, dtype=dtype), save=SaveAt(steps=False))
    rmse = np.asarray(r.metrics["cross_track_rmse"])
    return np.where(np.asarray(r.status) == 0, rmse, np.nan)


def rel_errors(values: dict[str, float], ref: dict[str, float]) -> dict[str, float]:
    return {k: abs(values[k] - ref[k]) / abs(ref[k]) if ref[k] != 0 else abs(values[k]) for k in ref}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--candidates", default="all", help="comma-separated names of CANDIDATES, or 'all'")
    ap.add_argument("--lv2-seeds", type=int, default=64)
    ap.add_argument("--no-lv2", action="store_true")
    ap.add_argument("--no-trials", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    asked = list(CANDIDATES) if a.candidates == "all" else a.candidates.split(",")
    refs = ["reference"] + (["reference_f32"] if any(n.endswith("_f32") for n in asked) else [])
    names = refs + [n for n in asked if n not in refs]  # the references first
    res: dict = dict(
        benchmark="accuracy budget of the AUV model (docs/vehicle.md)",
        machine=machine_info(),
        load_at_start=os.getloadavg(),
        trial_budget=TRIAL_BUDGET,
        lv2_budget=LV2_BUDGET,
        lv2_seeds=a.lv2_seeds,
        lv2_steps=LV2_K,
        reference=dict(
            vehicle=dataclasses.asdict(REFERENCE) | {"preset": "per trial"}, ocean=dataclasses.asdict(REFERENCE_OCEAN)
        ),
        defaults=dict(vehicle=dataclasses.asdict(AUV()), ocean=dataclasses.asdict(Ocean())),
        candidates={},
    )
    ref_trials: dict[str, dict] = {}
    refs_lv2: dict[bool, np.ndarray] = {}  # float32?: the reference's per-seed values
    for name in names:
        vcfg, ocfg = CANDIDATES[name]
        row: dict = dict(vehicle=vcfg, ocean=ocfg)
        t0 = time.perf_counter()
        if not a.no_trials and (name == "reference" or name not in TRIALS_SKIP):  # trials: calm water
            row["trials"] = {p: trial_values(p, vcfg) for p in PRESETS}
            if name == "reference":
                ref_trials = row["trials"]
            else:
                errs = {p: rel_errors(row["trials"][p], ref_trials[p]) for p in PRESETS}
                row["trial_rel_error"] = errs
                worst = max((e, p, k) for p in PRESETS for k, e in errs[p].items())
                row["trial_worst"] = dict(rel_error=worst[0], preset=worst[1], value=worst[2])
        t1 = time.perf_counter()
        if not a.no_lv2:
            x = lv2_cross_track(vcfg, ocfg, a.lv2_seeds, dtype=jnp.float32 if name.endswith("_f32") else jnp.float64)
            row["lv2_cross_track_rmse_m"] = x.tolist()
            if name.startswith("reference") and name != "reference_lagexact":
                refs_lv2[name.endswith("_f32")] = x
            else:
                ref_lv2 = refs_lv2[name.endswith("_f32")]
                e = np.abs(x - ref_lv2) / ref_lv2
                row["lv2_rel_error_max"] = float(np.nanmax(e))
                row["lv2_rel_error_mean"] = float(np.nanmean(e))
                row["lv2_rel_error_p95"] = float(np.nanpercentile(e, 95))
                # the ensemble: mean and p95 of the per-seed values against the reference's
                row["lv2_rel_error_of_mean"] = float(abs(np.nanmean(x) / np.nanmean(ref_lv2) - 1.0))
                row["lv2_rel_error_of_p95"] = float(abs(np.nanpercentile(x, 95) / np.nanpercentile(ref_lv2, 95) - 1.0))
        row["wall_s"] = dict(trials=t1 - t0, lv2=time.perf_counter() - t1)
        res["candidates"][name] = row
        msg = f"{name:14s}"
        if "trial_worst" in row:
            w = row["trial_worst"]
            msg += f" trials max {100 * w['rel_error']:.3f}% ({w['preset']} {w['value']})"
        if "lv2_rel_error_max" in row:
            msg += (
                f"  lv2 per seed max {100 * row['lv2_rel_error_max']:.3f}% mean {100 * row['lv2_rel_error_mean']:.3f}%;"
                f" of the mean {100 * row['lv2_rel_error_of_mean']:.3f}%, of p95 "
                f"{100 * row['lv2_rel_error_of_p95']:.3f}%"
            )
        print(msg + f"  [{row['wall_s']['trials']:.0f}+{row['wall_s']['lv2']:.0f} s]", flush=True)
        res["load_after"] = os.getloadavg()
        if a.out:  # after every candidate: an interrupted run keeps what it measured
            with open(a.out + ".tmp", "w") as f:
                json.dump(res, f, indent=1, default=float)
            os.replace(a.out + ".tmp", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
