"""The machine's share of a newcomer's path with their own plant: step test → first gains →
bench at 1 000 seeds → a tune click → gains for the CLI, timed step by step (wall clock).

The plant is the ship of ``docs/own_plant.md`` (``mfacjax.design.ShipHeading``: Nomoto
K = 0.5 1/s, T = 10 s, rudder ±35° at 5°/s, waves, σ = 0.2° heading noise), as
``notebooks/explore.ipynb`` runs it. What a person spends reading and typing is not in it; the
install (``make venv`` from a clean clone) is timed by the shell around it:

    t0=$(date +%s); git clone -q REPO /tmp/nc && cd /tmp/nc && make venv; echo install $(( $(date +%s) - t0 )) s
    .venv/bin/python benchmarks/newcomer.py --out /tmp/newcomer.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

T0 = time.perf_counter()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1000)
    ap.add_argument("--tune-steps", type=int, default=None, help="the tune button's steps (default: the bench's)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    marks: dict[str, float] = {}

    def mark(name: str) -> None:
        marks[name] = time.perf_counter() - T0
        print(f"{marks[name]:7.1f} s  {name}", flush=True)

    import jax.numpy as jnp
    import numpy as np

    import mfacjax
    from mfacjax import design as D
    from mfacjax import ffdl

    mark("import mfacjax")
    T, K = 0.5, 400
    limits = dict(u_min=-35.0, u_max=35.0, du_max=5.0 * T)
    ship = D.ShipHeading(T)
    u, y = D.step_test(ship, ship.params(), steps=120, k0=10, du=5.0, noise_std=0.2)
    reference = D.ship_reference(K, T)
    design = D.from_step(u, y, T, controller=ffdl(1, 1), reference=reference, limits=limits)
    mark("step test and first gains (design.from_step)")
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    params = design.apply(D.ship_params(loop, c.params(**limits)))
    ex = mfacjax.explore(loop, params, loop.inputs(jnp.asarray(reference)),
                         ["controller.lam", "controller.rho", "controller.pg.mu", "controller.pg.eta"],
                         seeds=a.seeds)
    mark(f"bench built and first run ({a.seeds} seeds, compiled)")
    before = float(ex.result.summary()["ise"]["mean"])
    times = [ex.set("controller.lam", float(ex.values["controller.lam"]) * f) for f in (1.5, 0.75, 1.0)]
    mark("three slider moves")
    ex.tune(a.tune_steps)
    after = float(ex.result.summary()["ise"]["mean"])
    mark("tune button (its gradient step compiled, then its steps)")
    line = ex.set_line()
    mark("gains as a --set line")
    from mfacjax._io import versions

    rec = {"marks_s": marks, "slider_round_trip_s": float(np.median(times)), "compiles": ex.compiles,
           "ise_design": before, "ise_after_tune": after, "set_line": line,
           "machine": mfacjax._host.machine(), "versions": versions(), "load": os.getloadavg()}
    print(json.dumps({k: v for k, v in rec.items() if k not in ("machine", "versions")}))
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(rec, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
