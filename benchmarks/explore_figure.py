"""The README's picture of the bench: what the ``mfacjax.explore`` widget shows — one slider per gain
(drawn here at its position on its log or linear scale between its bounds), the panel it redraws on
each move (seed bands of output and input) and the metrics table with the failure count — for the
ship-heading example of docs/own_plant.md at 1 000 seeds with the step-test design's first gains.
(A headless run has no browser to screenshot the live widget: this draws the same content.)

    PYTHONPATH=. python benchmarks/explore_figure.py docs/explore_ship.png

Prints the round trip of three programmatic slider moves (what a user's drag costs) and the
number of compilations (1: a slider never recompiles)."""

from __future__ import annotations

import sys

import jax.numpy as jnp
import numpy as np

import mfacjax
from mfacjax import design as D
from mfacjax import ffdl

T, K = 0.5, 400
LIMITS = dict(u_min=-35.0, u_max=35.0, du_max=5.0 * T)


def main(out: str = "docs/explore_ship.png") -> None:
    ship = D.ShipHeading(T)
    u, y = D.step_test(ship, ship.params(), steps=120, k0=10, du=5.0, noise_std=0.2)
    design = D.from_step(u, y, T, controller=ffdl(1, 1), reference=D.ship_reference(K, T), limits=LIMITS)
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    params = design.apply(D.ship_params(loop, c.params(**LIMITS)))
    ref = D.ship_reference(K, T)
    ex = mfacjax.explore(
        loop,
        params,
        None,
        ["controller.lam", "controller.rho", "controller.pg.mu", "controller.pg.eta"],
        seeds=1000,
        references={"20° step": (loop.inputs(jnp.asarray(ref)), ref[:-1])},
        labels={"y": "heading ψ [deg]", "u": "rudder δ [deg]"},
    )
    lam = float(np.asarray(params.controller.lam))
    times = [ex.set("controller.lam", v) for v in (2.0 * lam, 0.5 * lam, lam)]
    print(f"round trip {np.median(times):.3f} s (median of 3), compilations {ex.compiles}")
    print("gains:", ex.set_line())
    picture(ex).savefig(out, dpi=110)
    print("wrote", out)


def picture(ex: "mfacjax.explore.Explorer"):
    """Sliders on the left, the explorer's own panel on the right, the metrics table below."""
    import io

    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    ex.figure().savefig(buf, format="png", dpi=110)
    panel = mpimg.imread(io.BytesIO(buf.getvalue()))
    fig = plt.figure(figsize=(13.0, 6.2))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.0, 2.6), height_ratios=(4.0, 1.3), wspace=0.05, hspace=0.08)
    ax = fig.add_subplot(gs[0, 0])
    specs = list(ex.specs.values())
    for i, sp in enumerate(specs):
        v = ex.values[sp.path]
        f = (np.log(v / sp.lo) / np.log(sp.hi / sp.lo)) if sp.log else (v - sp.lo) / (sp.hi - sp.lo)
        yy = len(specs) - 1 - i
        ax.plot([0, 1], [yy, yy], color="0.75", lw=4, solid_capstyle="round")
        ax.plot([0, f], [yy, yy], color="tab:blue", lw=4, solid_capstyle="round")
        ax.plot([f], [yy], "o", color="tab:blue", ms=9)
        ax.text(0, yy + 0.28, f"{sp.path} = {v:.4g}", fontsize=9)
        ax.text(
            1, yy - 0.42, f"[{sp.lo:.3g}, {sp.hi:.3g}]{' log' if sp.log else ''}", fontsize=7, ha="right", color="0.4"
        )
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(-0.8, len(specs) - 0.3)
    ax.axis("off")
    ax.set_title(f"sliders ({ex.N} seeds, reference {ex.reference_name!r})", fontsize=10, loc="left")
    ax = fig.add_subplot(gs[0, 1])
    ax.imshow(panel)
    ax.axis("off")
    ax = fig.add_subplot(gs[1, :])
    ax.axis("off")
    s = ex.result.summary()
    names = [n for n in ex.result.metrics if n in s]
    cells = [[n] + [f"{s[n][c]:.4g}" for c in ("mean", "p05", "p50", "p95")] for n in names]
    t = ax.table(cellText=cells, colLabels=["metric", "mean", "p05", "p50", "p95"], loc="center", cellLoc="right")
    t.auto_set_font_size(False)
    t.set_fontsize(8)
    t.scale(1.0, 1.1)
    ax.set_title(f"failed {s['failed']}/{s['seeds']}; round trip {ex.last_seconds:.2f} s, compilations {ex.compiles}",
                 fontsize=9, loc="left")
    return fig


if __name__ == "__main__":
    main(*sys.argv[1:])
