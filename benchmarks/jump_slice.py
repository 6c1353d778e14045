"""A fine slice of the per-seed Lv.2 tuning cost along one gain: how many seeds *jump*
(docs/tuning.md, "Jumps in the Lv.2 cost: cause and removal").

Workload: the ``mfacjax tune --scenario lv2`` loss (:func:`mfacjax.studies.tune.problem`: the
scenario's objective terms 1e-3 · cross-track ISE + 1e-2 · depth ISE + 1e-2 · fin activity and
the failed-seed penalty, per seed ``J_i``, no reduction) of IESO-FFDL on the whole mission
(K = 4200 samples, 420 s), float32, at the shipped tuned gains (``mfacjax/scenarios/lv2_tuned.json``,
the ``lv2`` default; the same values as ``lv2_design`` with those gains set). The gains are taken
to the tuner's unconstrained coordinates ``z`` (:func:`mfacjax.tuning.unconstrain`, the default gain
paths of the controller); one element ``z_g`` (``--gains``, flat names such as
``heading.controller.lam`` or ``heading.controller.rho.1``) is moved over ``z_g* + Δ``,
``Δ ∈ [−h, h]`` on ``P`` evenly spaced points (default ``h = 0.05``, ``P = 41``: a step of
0.0025), every other gain held; the seeds are the first ``B`` training keys of step 0
(:func:`mfacjax.tuning.train_keys` ``(0, 0, B)``, default ``B = 32``).

Jump (per seed ``i``, adjacent differences ``d_ij = |J_i(Δ_{j+1}) − J_i(Δ_j)|``, ``j < P − 1``):
seed ``i`` jumps when ``max_j d_ij > 5 · median_j d_ij`` **and** ``max_j d_ij > 0.01 · median_j
J_i(Δ_j)`` (a step five times the seed's typical step and above 1 % of its cost). The count of
jumping seeds per gain is the result.

``--reset`` selects the PG reset rule of both attitude controllers
(:class:`mfacjax.controllers.MFAC` ``excitation_reset``): ``paper`` — the paper's rule, which
also resets φ̂ to φ̂(1) when ``‖ΔH(k−1)‖ ≤ ε`` (the jumps' cause), ``hold`` — without that test;
it is set on the loop the scenario builds, nothing else changes (default: as built).
``--joins`` selects whether the ALOS crab estimate is reset at a tangent join
(:class:`mfacjax.guidance.LOS` ``reset_at_joins``: ``reset`` — the module's rule, the remaining
jumps' cause — or ``keep``).

    python benchmarks/jump_slice.py --label before --reset paper
    python benchmarks/jump_slice.py --label after  --reset hold
    python benchmarks/jump_slice.py --label after_joins --reset hold --joins keep

Writes (merged by label) ``benchmarks/results/jump_slice.json`` and ``benchmarks/results/jump_slice_<label>.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

HERE = os.path.dirname(os.path.abspath(__file__))
DEFINITION = ("seed i jumps when max_j d_ij > RATIO * median_j d_ij and max_j d_ij > REL * median_j J_i, "
              "d_ij = |J_i(z_{j+1}) - J_i(z_j)| the adjacent-point change along the slice")


def with_reset(loop, reset: str | None):
    """``loop`` (the scenario's guarded autopilot: Guard(Metrics(Autopilot))) with the PG reset
    rule of both attitude controllers set (:class:`mfacjax.controllers.MFAC` ``excitation_reset``:
    ``"paper"`` → ``True``, ``"hold"`` → ``False``; ``None``: as built)."""
    if reset is None:
        return loop
    if "loop" in getattr(loop, "__dataclass_fields__", {}):  # a wrapper (it forwards attribute reads to .loop)
        return dataclasses.replace(loop, loop=with_reset(loop.loop, reset))
    flag = {"paper": True, "hold": False}[reset]
    ch = {}
    for part in ("heading", "pitch"):
        c = getattr(loop, part)
        if hasattr(c.controller, "excitation_reset"):
            ch[part] = dataclasses.replace(c, controller=dataclasses.replace(c.controller, excitation_reset=flag))
    return dataclasses.replace(loop, **ch)


def with_joins(loop, joins: str | None):
    """``loop`` with its guidance's ALOS reset at tangent joins set (:class:`mfacjax.guidance.LOS`
    ``reset_at_joins``: ``"reset"`` → ``True``, ``"keep"`` → ``False``; ``None``: as built)."""
    if joins is None:
        return loop
    if "loop" in getattr(loop, "__dataclass_fields__", {}):
        return dataclasses.replace(loop, loop=with_joins(loop.loop, joins))
    return dataclasses.replace(
        loop, guidance=dataclasses.replace(loop.guidance, reset_at_joins={"reset": True, "keep": False}[joins])
    )


def _autopilot(loop):
    while "loop" in getattr(loop, "__dataclass_fields__", {}):
        loop = loop.loop
    return loop


def flat_names(z) -> list[str]:
    """The dotted gain name of each element of ``ravel_pytree(z)``."""
    out = []
    for path, _ in jax.tree_util.tree_flatten_with_path(z)[0]:
        out.append(".".join(str(getattr(k, "key", getattr(k, "idx", k))) for k in path))
    return out


def count_jumps(J: np.ndarray, ratio: float = 5.0, rel: float = 0.01) -> dict:
    """``J`` (P, B): per-seed jump flags and sizes (module docstring)."""
    d = np.abs(np.diff(J, axis=0))
    med_d = np.median(d, axis=0)
    big = d.max(axis=0)
    cost = np.median(J, axis=0)
    jump = (big > ratio * med_d) & (big > rel * cost)
    return {
        "jumps": int(jump.sum()),
        "jumping_seeds": np.flatnonzero(jump).tolist(),
        "max_step_rel": (big / cost).tolist(),
        "max_step_over_median_step": (big / np.where(med_d > 0, med_d, np.nan)).tolist(),
        "argmax_step": d.argmax(axis=0).tolist(),
    }


def slice_costs(prob, loop, gain: str, half: float, points: int, seeds: int):
    """``(Δ (P,), J (P, B), z_g*, wall_s)`` along ``gain``."""
    from mfacjax import tuning
    from mfacjax.studies.tune import default_paths
    from mfacjax.tuning.objectives import MonteCarloLoss

    L0 = prob.loss
    loss = MonteCarloLoss(loop, L0.objective, L0.perturbation, L0.chunk_size, L0.truncate)
    z = tuning.unconstrain(prob.params, default_paths(prob))
    flat, unravel = ravel_pytree(z)
    names = flat_names(z)
    if gain not in names:
        raise SystemExit(f"--gains: {gain!r} is not among {names}")
    i = names.index(gain)
    keys = tuning.train_keys(0, 0, seeds)

    @jax.jit
    def J(dz):
        v = flat.at[i].add(dz)
        return loss.per_seed(tuning.constrain(unravel(v), prob.params), keys, prob.xs)

    deltas = np.linspace(-half, half, points)
    t0 = time.perf_counter()
    out = [np.asarray(J(jnp.asarray(d, flat.dtype))) for d in deltas]
    return deltas, np.stack(out), float(flat[i]), time.perf_counter() - t0


def figure(path: str, runs: dict, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gains = list(runs)
    fig, axes = plt.subplots(1, len(gains), figsize=(5.2 * len(gains), 4.0), squeeze=False)
    for ax, g in zip(axes[0], gains):
        r = runs[g]
        d, J = np.asarray(r["delta_z"]), np.asarray(r["per_seed_cost"])
        J0 = J[len(d) // 2]
        jumping = set(r["jumps"]["jumping_seeds"])
        for b in range(J.shape[1]):
            rel = 100.0 * (J[:, b] / J0[b] - 1.0)
            ax.plot(
                d,
                rel,
                color="C3" if b in jumping else "0.6",
                lw=1.2 if b in jumping else 0.6,
                alpha=0.9 if b in jumping else 0.6,
            )
        ax.set_xlabel(f"Δz of {g}")
        ax.set_ylabel("J_i / J_i(z*) − 1  [%]")
        ax.set_title(f"{label}: {r['jumps']['jumps']} of {J.shape[1]} seeds jump (red)", fontsize=10)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gains", default="heading.controller.lam,heading.controller.rho.1")
    ap.add_argument("--half", type=float, default=0.05, help="h: the slice spans z* ± h")
    ap.add_argument("--points", type=int, default=41)
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--ratio", type=float, default=5.0)
    ap.add_argument("--rel", type=float, default=0.01)
    ap.add_argument("--reset", default=None, choices=("paper", "hold"),
                    help="PG reset rule of the attitude controllers (default: as the scenario builds them)")
    ap.add_argument("--joins", default=None, choices=("reset", "keep"),
                    help="ALOS crab estimate at a tangent join: reset (the module's rule) or keep (default: as built)")
    ap.add_argument("--label", default="run")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "jump_slice.json"))
    args = ap.parse_args()
    sys.path.insert(0, HERE)
    from closed_loop import machine_info

    from mfacjax.studies.tune import problem

    load0 = os.getloadavg()
    t_all = time.perf_counter()
    prob = problem("lv2")
    loop = with_joins(with_reset(prob.loss.loop, args.reset), args.joins)
    runs = {}
    for g in args.gains.split(","):
        d, J, z0, wall = slice_costs(prob, loop, g, args.half, args.points, args.seeds)
        jumps = count_jumps(J, args.ratio, args.rel)
        runs[g] = {"z_star": z0, "delta_z": d.tolist(), "per_seed_cost": J.tolist(), "mean_cost": J.mean(1).tolist(),
                   "jumps": jumps, "wall_s": wall, "load_average_1_5_15min": os.getloadavg()}
        print(
            f"{args.label} {g}: {jumps['jumps']} of {args.seeds} seeds jump {jumps['jumping_seeds']} "
            f"(largest step {100 * max(jumps['max_step_rel']):.1f} % of the cost; {wall:.0f} s, load "
            f"{os.getloadavg()[0]:.2f})",
            file=sys.stderr,
            flush=True,
        )
    ap_ = _autopilot(loop)
    entry = {
        "label": args.label,
        "heading_controller": repr(ap_.heading.controller),
        "pitch_controller": repr(ap_.pitch.controller),
        "excitation_reset": getattr(ap_.heading.controller, "excitation_reset", True),
        "guidance": repr(ap_.guidance),
        "reset_at_joins": getattr(ap_.guidance, "reset_at_joins", True),
        "command": " ".join(["python", *sys.argv]),
        "wall_s": time.perf_counter() - t_all,
        "machine": machine_info()
        | {"load_average_1_5_15min_start": load0, "load_average_1_5_15min_end": os.getloadavg()},
        "versions": {"jax": jax.__version__, "numpy": np.__version__, "python": platform.python_version()},
        "runs": runs,
    }
    res = {}
    if os.path.exists(args.out):
        with open(args.out) as f:
            res = json.load(f)
    res.update(
        {
            "workload": "lv2 tuning loss per seed (scenario objective), IESO-FFDL, whole mission K = 4200, float32, "
                        "shipped "
            "tuned gains; one unconstrained gain z_g moved over z_g* + linspace(-h, h, P), train_keys(0, 0, B)",
            "definition": {
                "jump": DEFINITION,
                "RATIO": args.ratio,
                "REL": args.rel,
                "h": args.half,
                "P": args.points,
                "B": args.seeds,
            },
        }
    )
    res.setdefault("labels", {})[args.label] = entry
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(res, f, indent=1)
    figure(os.path.join(os.path.dirname(args.out), f"jump_slice_{args.label}.png"), runs, args.label)
    return 0


if __name__ == "__main__":
    sys.exit(main())
