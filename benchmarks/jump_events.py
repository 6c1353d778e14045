"""What decides discretely at a jump of the Lv.2 slice (docs/tuning.md, "Jumps in the Lv.2 cost:
cause and removal"): one seed of ``benchmarks/jump_slice.py`` re-run with every step recorded at
slice points ``j−1, j, j+1, j+2`` (``j`` the seed's largest step of a stored run, or ``--at``),
and per point the discrete events of the run: segment switch steps, the completion step, the steps
where either PG estimate is reset to exactly φ̂(1), the number of steps with a rate-limited
attitude command (``Δu = 0`` exactly), fin saturation counts, the monitor flags, and the cost's
terms. The pair (j, j+1) straddles the jump; (j−1, j) and (j+1, j+2) are smooth neighbours.

    python benchmarks/jump_events.py --label after --gain heading.controller.lam --seed 12
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

HERE = os.path.dirname(os.path.abspath(__file__))


def rec(o):
    return {"segment": o.segment, "done": o.done, "active": o.active, "phi_h": o.phi_heading, "phi_p": o.phi_pitch,
            "hdu": o.heading_du, "pdu": o.pitch_du, "rudder": o.rudder, "stern": o.stern, "flag": o.flag,
            "e_y": o.cross_track, "e_z": o.depth_error, "r_cmd": o.r_cmd, "psi_ref": o.psi_ref}


SAVE = None


def main() -> int:
    global SAVE
    ap = argparse.ArgumentParser()
    ap.add_argument("--label", default="after")
    ap.add_argument("--gain", default="heading.controller.lam")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--at", type=int, default=None)
    ap.add_argument("--json", default=os.path.join(HERE, "results", "jump_slice.json"))
    args = ap.parse_args()
    sys.path.insert(0, HERE)
    from jump_slice import flat_names, with_reset

    from mfacjax import tuning
    from mfacjax.sim import SaveAt, simulate
    from mfacjax.studies.tune import default_paths, problem

    with open(args.json) as f:
        entry = json.load(f)["labels"][args.label]
    run = entry["runs"][args.gain]
    j = run["jumps"]["argmax_step"][args.seed] if args.at is None else args.at
    reset = "paper" if entry["excitation_reset"] else "hold"
    prob = problem("lv2")
    loop = with_reset(prob.loss.loop, reset)
    assert not (prob.loss.perturbation and prob.loss.perturbation.paths)
    z = tuning.unconstrain(prob.params, default_paths(prob))
    flat, unravel = ravel_pytree(z)
    i = flat_names(z).index(args.gain)
    keys = tuning.train_keys(0, 0, max(32, args.seed + 1))[args.seed: args.seed + 1]
    SAVE = SaveAt(fn=rec)

    @jax.jit
    def go(dz):
        p = tuning.constrain(unravel(flat.at[i].add(dz)), prob.params)
        r = simulate(loop, p, keys, prob.xs, save=SAVE)
        return r, p

    deltas = np.asarray(run["delta_z"])
    Js = np.asarray(run["per_seed_cost"])[:, args.seed]
    print(f"{args.label} ({reset}) {args.gain} seed {args.seed}: jump between points {j} and {j + 1} "
          f"(Δz {deltas[j]:+.4f} → {deltas[j + 1]:+.4f}), J {Js[j]:.4f} → {Js[j + 1]:.4f}")
    prev = None
    for jj in (j - 1, j, j + 1, j + 2):
        if not 0 <= jj < len(deltas):
            continue
        r, p = go(jnp.asarray(deltas[jj], flat.dtype))
        t = jax.tree.map(lambda x: np.asarray(x)[0], r.trajectory)
        m = {k: float(np.asarray(v)[0]) for k, v in r.metrics.items()} if isinstance(r.metrics, dict) else r.metrics
        sw = np.flatnonzero(np.diff(t["segment"]) != 0) + 1
        done = np.flatnonzero(t["done"])
        phi1h = np.asarray(p_phi1(p, "heading"))
        phi1p = np.asarray(p_phi1(p, "pitch"))
        rh = np.flatnonzero(np.all(t["phi_h"] == phi1h, axis=-1))
        rp = np.flatnonzero(np.all(t["phi_p"] == phi1p, axis=-1))
        act = t["active"]
        print(
            f" point {jj} (Δz {deltas[jj]:+.4f}) J {Js[jj]:.5f}: switches {sw.tolist()} done@{done[:1].tolist()} "
            f"flags {sorted(set(t['flag'].tolist()))} heading φ̂=φ̂(1) steps {len(rh)} (last {rh[-5:].tolist()}) "
            f"pitch φ̂=φ̂(1) steps {len(rp)}; Δr_c=0 {int(((t['hdu'] == 0) & act).sum())}, Δq_c=0 "
            f"{int(((t['pdu'] == 0) & act).sum())}; "
            f"metrics {m}"
        )
        if prev is not None:
            d = np.abs(t["e_y"] - prev["e_y"])
            k0 = int(np.argmax(d > 1e-3)) if (d > 1e-3).any() else -1
            dphi = np.abs(t["phi_h"] - prev["phi_h"]).max(-1)
            kp = int(np.argmax(dphi > 1e-3)) if (dphi > 1e-3).any() else -1
            dpsi = np.abs(np.angle(np.exp(1j * (t["psi_ref"] - prev["psi_ref"]))))
            print(f"   vs previous point: max |Δe_y| {d.max():.4f} m, first |Δe_y| > 1 mm at step {k0}, "
                  f"first |Δφ̂_h| > 1e-3 at step {kp}; max |Δψ_R| {dpsi.max():.2e} rad at step {int(dpsi.argmax())}")
        prev = t
    return 0


def p_phi1(p, part):
    return np.stack([np.asarray(x) for x in p[part].controller.pg.phi1])


if __name__ == "__main__":
    sys.exit(main())
