"""Decentralised SISO MFAC per channel versus MIMO MFAC on the coupled 2 × 2 benchmark.

Monte Carlo with white Gaussian measurement noise σ on each output (MIMO and decentralised runs
of the same seed see the same noise), CFDL, PFDL(2) and FFDL(1,1) with the source's gains
(:func:`mfacjax.studies.mimo.run_mimo`); prints a Markdown table of the tracking RMSE per output
(mean ± std over the valid seeds, whole run k = 1…K) and writes the study's JSON with ``--out``.

    python benchmarks/mimo_vs_siso.py --seeds 100 --steps 800 --noise-std 0.05
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mfacjax import scenarios
from mfacjax import _host
from mfacjax._io import jsonable, versions
from mfacjax.scenarios.mimo import LABELS as MIMO_LABELS
from mfacjax.sim import write_text_atomic
from mfacjax.studies.mimo import run_mimo


def table(summary: dict) -> str:
    rows = ["| form | output | MIMO RMSE | decentralised SISO RMSE | failed (MIMO / SISO) |", "|---|---|---|---|---|"]
    for key, res in summary["schemes"].items():
        dec = summary["decentralized"][key]
        for out in ("y1", "y2"):
            a, b = res["metrics"][out]["rmse"], dec["metrics"][out]["rmse"]
            fmt = lambda r: "—" if r["mean"] is None or r["mean"] != r["mean"] else f"{r['mean']:.4f} ± {r['std']:.4f}"  # noqa: E731
            rows.append(
                f"| {MIMO_LABELS[key][5:]} | {out} | {fmt(a)} | {fmt(b)} | {res['metrics']['failed']} / "
                f"{dec['metrics']['failed']} |"
            )
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--noise-std", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--out", default=None, help="write mimo_vs_siso.json into this directory")
    a = ap.parse_args()
    if a.dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    sc = scenarios.get("mimo", steps=a.steps, noise_std=a.noise_std)
    summary = run_mimo(sc, seeds=a.seeds, seed=a.seed, record="metrics", dtype=a.dtype).summary
    print(f"{a.seeds} seeds, K = {a.steps}, measurement noise σ = {a.noise_std:g} per output, {a.dtype}\n")
    print(table(summary))
    if a.out:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        write_text_atomic(
            Path(a.out) / "mimo_vs_siso.json",
            json.dumps(
                jsonable({**summary, "machine": _host.machine(), "versions": versions()}), indent=2, allow_nan=False
            ),
        )


if __name__ == "__main__":
    main()
