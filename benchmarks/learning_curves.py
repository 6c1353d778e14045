"""Per-trial learning curves on the feasible Lv.2 path (docs/learning.md §5): every learner of
:data:`mfacjax.learning.LEARNINGS` with PID and IESO-FFDL (inner loops by the rule), the mean
cross-track RMSE per trial over the seeds valid in every trial.

    .venv/bin/python benchmarks/learning_curves.py [--seeds 8] [--trials 6] [--redraw] [--decay P]
        [--controllers pid,ieso_ffdl] [--learnings none,ieso,ilc,mfailc,ieso_iter] [--kappa K]
        [--out benchmarks/results]

writes ``learning_curves[_redraw][_decayP].json`` and ``.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path as FsPath

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import _host
from mfacjax._io import versions
from mfacjax.guidance import LV2_WAYPOINTS
from mfacjax.guidance.paths import Path
from mfacjax.learning import LEARNINGS, RULE, learner
from mfacjax.scenarios.lv2_controllers import build_autopilot
from mfacjax.sim import METRICS_ONLY, run_trials, seed_keys

CONTROLLERS = ("pid", "ieso_ffdl")


def options(name: str, controller: str, decay: float = 0.0) -> dict:
    d = RULE[controller]
    if name == "ilc":
        return {"heading": d, "decay": decay}
    if name == "mfailc":
        return {"design": d, "rho": d.alpha}
    return {}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--redraw", action="store_true", help="a new current direction every trial")
    ap.add_argument("--decay", type=float, default=0.0, help="the ILC's gain schedule L j^-p (0: constant)")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--learnings", default=",".join(LEARNINGS))
    ap.add_argument(
        "--kappa", type=float, default=None, help="κ of the observer channels (the estimate applied outside the law)"
    )
    ap.add_argument("--out", default="benchmarks/results")
    a = ap.parse_args()
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = Path(LV2_WAYPOINTS, turn_radius_m=50.0)
    res: dict = {
        "command": "benchmarks/learning_curves.py " + " ".join(os.sys.argv[1:]),
        "seeds": a.seeds,
        "trials": a.trials,
        "redraw_current": a.redraw,
        "ilc_decay": a.decay,
        "kappa": a.kappa,
        "path": path.to_json(),
        "rate_loops": "rule",
        "dtype": "float32",
        "loadavg_start": os.getloadavg(),
        "versions": versions(),
        "machine": _host.machine(),
        "curves": {},
    }
    ctrls, names = a.controllers.split(","), a.learnings.split(",")
    for c in ctrls:
        loop = build_autopilot(c, rate_loops="rule")
        params = loop.params(path, dtype=jnp.float32)
        if a.kappa is not None and params["heading"].observer is not None:
            params = dict(
                params,
                **{ch: params[ch]._replace(kappa=jnp.asarray(a.kappa, jnp.float32)) for ch in ("heading", "pitch")},
            )
        xs = loop.inputs(4200, dtype=jnp.float32)
        for name in names:
            t0 = time.perf_counter()
            lr = (
                learner(name, loop, keep_current=not a.redraw, **options(name, c, a.decay))
                if name != "ieso"
                else loop.learner()
            )
            tr = jax.device_get(
                run_trials(loop, params, seed_keys(0, a.seeds), xs, a.trials, learner=lr, save=METRICS_ONLY)
            )
            x, st = np.asarray(tr.metrics["cross_track_rmse"]), np.asarray(tr.status)
            every = np.all(st == 0, axis=1)
            m = x[every].mean(axis=0) if every.any() else np.full(a.trials, np.nan)
            res["curves"][f"{c}/{name}"] = {
                "mean": m.tolist(),
                "per_seed": x.tolist(),
                "valid_in_every_trial": int(every.sum()),
                "ratio_last_first": float(m[-1] / m[0]),
                "wall_s": time.perf_counter() - t0,
            }
            print(f"{c:10s} {name:10s} " + " ".join(f"{v:.2f}" for v in m) + f"  ({every.sum()}/{a.seeds} valid, "
                  f"{time.perf_counter() - t0:.0f} s)", flush=True)
    res["loadavg_end"] = os.getloadavg()
    stem = "learning_curves" + ("_redraw" if a.redraw else "") + (f"_decay{a.decay:g}" if a.decay else "") + \
        ("" if a.kappa is None else f"_kappa{a.kappa:g}")
    (out / f"{stem}.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(ctrls), figsize=(5 * len(ctrls), 3.8), sharey=True, squeeze=False)
    axes = axes[0]
    j = np.arange(1, a.trials + 1)
    for ax, c in zip(axes, ctrls):
        for name in names:
            ax.plot(j, res["curves"][f"{c}/{name}"]["mean"], marker="o", label=name)
        ax.set_title(
            f"{'PID' if c == 'pid' else 'IESO-FFDL'}: {a.seeds} seeds, current {'redrawn' if a.redraw else 'kept'}"
        )
        ax.set_xlabel("trial j")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean cross-track RMSE [m]")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / f"{stem}.png", dpi=110)
    print(f"wrote {out / stem}.json, .png")


if __name__ == "__main__":
    main()
