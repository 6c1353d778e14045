"""``mfacjax tune``: gradient tuning of a study's gains, held-out evaluation, a random-search
baseline at equal budget, resumable; ``DIR/tune.json``, ``DIR/tune.npz`` and figures.

Scenarios (:func:`scenario`):

* ``benchmark`` — FFDL(3,3) on the paper benchmark (§4.1 scenario 2: white measurement noise at
  90 dB SNR) plus a sine output disturbance (0.05, period 60 steps), 700 steps, plants perturbed
  per seed (``a_bias``, ``a_amp`` × exp(0.05 ξ)). Gains: λ, one shared ρ, μ, η (the study's
  :class:`~mfacjax.studies.Gains`, so ``mfacjax reproduce … --gains DIR/tune.json`` runs them).
  Cost per seed: ISE + 0.01 · effort. Harsher environment: disturbance 0.1, 80 dB, plant
  perturbation 0.15. ``--robust`` trains over a wider distribution than the held-out test
  (:data:`ROBUST_TRAINING`: plant 0.15, disturbance amplitude × exp(0.5 ξ), noise σ × exp(ξ)),
  held-out and harsher tests unchanged.
* ``lv2`` — the AUV autopilot (IESO-FFDL-MFAC) of scenario Lv.2 (:mod:`mfacjax.auv_study`) on the
  first ``--horizon`` steps of the mission. Gains: λ, ρ (both factors) and ω0 of the heading and
  the pitch loops. Cost per seed: 1e-3 · cross-track ISE [m²s] + 1e-2 · depth ISE [m²s] + 1e-2 ·
  fin activity [rad]; a run not yet at the final waypoint at the horizon counts as valid.
  Harsher environment: current 0.4 m/s, H_s 1.0 m. ``mfacjax demo --gains DIR/tune.json`` runs
  the tuned gains.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import tuning
from mfacjax._timing import time_call
from mfacjax.base import Status
from mfacjax.sim import SaveAt, save_npz, simulate, write_text_atomic
from mfacjax.tuning.objectives import MonteCarloLoss, Objective, Perturbation

SCENARIOS = ("benchmark", "lv2")
DEFAULT_GAINS = {
    "benchmark": ("controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"),
    "lv2": ("heading.controller.lam", "heading.controller.rho", "heading.observer.omega0",
            "pitch.controller.lam", "pitch.controller.rho", "pitch.observer.omega0"),
}
DEFAULTS = {  # per scenario: steps, seeds, horizon, test seeds, learning rate, the measured faster gradient mode
    "benchmark": dict(steps=50, seeds=32, horizon=700, test_seeds=256, lr=0.3, grad_mode="forward"),
    "lv2": dict(steps=50, seeds=8, horizon=1500, test_seeds=16, lr=0.3, grad_mode="forward"),
}


@dataclasses.dataclass(frozen=True)
class Scenario:
    """What a tuning study runs: the training loss with its loop, params and inputs, and the
    harsher environment for the second held-out test."""

    name: str
    loss: MonteCarloLoss
    params: Any
    xs: Any
    harsh_loss: MonteCarloLoss
    harsh_params: Any
    description: dict
    record: Any  # SaveAt for the before/after figure
    train_loss: MonteCarloLoss | None = None  # what training and random search minimise (None: ``loss``)

    @property
    def training(self) -> MonteCarloLoss:
        return self.loss if self.train_loss is None else self.train_loss


def _bench_record(o):
    return (o.y_next, o.u)


def _lv2_record(o):
    return (o.north, o.east, o.down, o.cross_track)


# ``--robust`` (benchmark): the training distribution widened to cover the harsher environment —
# plant mismatch at the harsh level, and the disturbance amplitude and the noise level drawn per
# seed around the nominal (lognormal; 0.5 puts 0.1 = 2x the nominal amplitude at +1.4 sigma, 1.0
# the harsh 80 dB noise (3.2x) at +1.2 sigma).
ROBUST_TRAINING = (("plant.a_bias", 0.15), ("plant.a_amp", 0.15), ("env.amplitude", 0.5), ("env.noise_std", 1.0))


def scenario(name: str, *, horizon: int | None = None, risk: str = "mean", dtype: str = "float32",
             robust: bool = False, truncate: int | None = None) -> Scenario:
    """The configuration of scenario ``name`` (``benchmark`` or ``lv2``). ``robust`` (benchmark
    only): train over :data:`ROBUST_TRAINING` instead of the held-out test's distribution.
    ``truncate`` (benchmark only): truncated-horizon gradients, cut every that many steps
    (:class:`mfacjax.loops.TruncateGradient`)."""
    if name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {name!r}")
    if robust and name != "benchmark":
        raise ValueError("robust training is defined for the benchmark scenario only")
    if truncate is not None and name != "benchmark":
        raise ValueError("truncated gradients need a loop with a Metrics wrapper: the benchmark scenario only "
                         "(the autopilot accumulates its cost in its own state)")
    dt = jnp.dtype(dtype)
    K = DEFAULTS[name]["horizon"] if horizon is None else int(horizon)
    if name == "benchmark":
        from mfacjax.controllers import ffdl
        from mfacjax.environment import Environment, noise_std_from_snr
        from mfacjax.loops import siso
        from mfacjax.plants import PaperBenchmark
        from mfacjax.references import paper_reference
        from mfacjax.studies import BENCHMARK_TRACKING, Gains

        c = ffdl(3, 3)
        env = Environment("sine", noise=True)
        y = paper_reference(K)
        power = float(np.mean(y**2))
        loop = siso(PaperBenchmark(), c, None, env, tracking=BENCHMARK_TRACKING)
        params = loop.params(Gains().params(c, dt), env=env.params(noise_std=noise_std_from_snr(90.0, power), amplitude=0.05, period=60.0, dtype=dt))
        harsh = params._replace(env=env.params(noise_std=noise_std_from_snr(80.0, power), amplitude=0.1, period=60.0, dtype=dt))
        obj = Objective((("ise", 1.0), ("effort", 0.01)), risk=risk, fail_cost=1.0)
        loss = MonteCarloLoss(loop, obj, Perturbation((("plant.a_bias", 0.05), ("plant.a_amp", 0.05))), truncate=truncate)
        harsh_loss = MonteCarloLoss(loop, obj, Perturbation((("plant.a_bias", 0.15), ("plant.a_amp", 0.15))))
        desc = {"loop": "FFDL(3,3) on PaperBenchmark, guard y_bound 1e3 + lost tracking", "steps": K,
                "environment": {"noise_snr_db": 90.0, "disturbance": "sine, amplitude 0.05, period 60 steps"},
                "plant_perturbation": {"plant.a_bias": 0.05, "plant.a_amp": 0.05, "law": "x * exp(sigma * N(0,1)) per seed"},
                "harsh": {"noise_snr_db": 80.0, "disturbance": "sine, amplitude 0.1, period 60 steps",
                          "plant_perturbation": {"plant.a_bias": 0.15, "plant.a_amp": 0.15}}}
        xs = loop.inputs(jnp.asarray(y, dt))
        if truncate is not None:
            desc["gradient_truncation"] = {"every_steps": truncate, "how": "stop_gradient on the loop state every N steps, inside Metrics"}
        train = None
        if robust:
            train = MonteCarloLoss(loop, obj, Perturbation(ROBUST_TRAINING), truncate=truncate)
            desc["training_distribution"] = {"perturbation": dict(ROBUST_TRAINING), "law": "x * exp(sigma * N(0,1)) per seed",
                                             "held_out": "the nominal distribution above (not the training one)"}
        return Scenario(name, loss, params, xs, harsh_loss, harsh, desc, SaveAt(fn=_bench_record), train)
    from mfacjax.auv_study import lv2_loop
    from mfacjax.ocean import Ocean

    loop, params = lv2_loop("ieso_ffdl", dt)
    harsh = dict(params, ocean=Ocean().params(current_speed=0.4, hs=1.0, sample_time=0.1, dtype=dt))
    obj = Objective((("cross_track_ise", 1e-3), ("depth_ise", 1e-2), ("fin_activity", 1e-2)), risk=risk, fail_cost=50.0,
                    ok_status=(int(Status.OK), int(Status.NOT_COMPLETED)))
    loss = MonteCarloLoss(loop, obj)
    desc = {"loop": "autopilot('ieso_ffdl'), scenario Lv.2 (auv_study.LV2Study)", "steps": K, "sample_time_s": 0.1,
            "environment": {"current_speed_mps": 0.2, "hs_m": 0.5, "tp_s": 3.5, "current_direction": "uniform per seed"},
            "harsh": {"current_speed_mps": 0.4, "hs_m": 1.0}, "valid_statuses": ["ok", "not_completed"]}
    return Scenario(name, loss, params, loop.inputs(K, dtype=dt), loss, harsh, desc, SaveAt(fn=_lv2_record))


def run(sc: Scenario, gains, config: tuning.TrainConfig, *, test_seeds: int, out: Path, resume: bool = False,
        progress: bool = True, plot: bool = True, command: str | None = None) -> dict:
    """Tune, evaluate initial / tuned / random search on held-out and harsher seeds, write the
    results into ``out``; returns the summary (the content of ``tune.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    res = tuning.train(sc.training, sc.params, sc.xs, gains, config, checkpoint_path=out / "tune_checkpoint.npz",
                       resume=resume, progress=progress, fingerprint_extra={"scenario": sc.name, "description": sc.description})
    names = list(res.gains)
    # cost of one update in forward rollouts of the same batch (measured here, after compilation)
    fwd_keys = tuning.train_keys(config.seed, 0, config.seeds, fresh=False)
    forward = jax.jit(lambda p, x: sc.training(p, fwd_keys, x))
    t_fwd = time_call(forward, sc.params, sc.xs)
    t_grad = float(np.median(res.step_time_s[1:])) if res.step_time_s.size > 1 else math.nan
    ratio = t_grad / t_fwd if math.isfinite(t_grad) else math.nan
    budget = max(1, int(math.ceil(res.steps_done * (ratio if math.isfinite(ratio) else 1.0))))
    rs = tuning.random_search(sc.training, sc.params, sc.xs, gains, budget=budget, seeds=config.seeds, seed=config.seed)
    test = tuning.heldout_keys(config.seed, test_seeds, 1)
    hard = tuning.heldout_keys(config.seed, test_seeds, 2)
    entries = {}
    for key, p in (("initial", sc.params), ("tuned", res.params), ("random_search", rs.params)):
        h = tuning.evaluate(sc.loss, p, sc.xs, test)
        hh = tuning.evaluate(sc.harsh_loss, _harsh(sc, p, names), sc.xs, hard)
        tr = tuning.evaluate(sc.training, p, sc.xs, fwd_keys)
        entries[key] = {
            "gains": tuning.gains_of(p, names),
            "train_cost": tr["cost"], "heldout_cost": h["cost"], "harsh_cost": hh["cost"],
            "heldout": {k: v for k, v in h.items() if k != "per_seed"},
            "harsh": {k: v for k, v in hh.items() if k != "per_seed"},
        }
    if sc.name == "benchmark":
        for key in entries:
            g = entries[key]["gains"]
            entries[key]["study_gains"] = {"lam": g.get("controller.lam", 1.0), "rho": g.get("controller.rho.*", 0.6),
                                           "mu": g.get("controller.pg.mu", 1.0), "eta": g.get("controller.pg.eta", 1.0)}
    else:
        for key in entries:
            entries[key]["controller"] = "ieso_ffdl"
    from mfacjax.studies import jsonable, versions

    summary = {
        "scenario": sc.name,
        "config": {
            "gains": names, "train": dataclasses.asdict(config), "test_seeds": test_seeds,
            "objective": dataclasses.asdict(sc.loss.objective),
            "penalty": "failed seed: P*(1 + (1 - min(k_fail, K)/K) + log1p(c/P)), P = fail_cost",
            "scenario": sc.description,
            "keys": "train: fold_in(fold_in(fold_in(key(seed),0),step),i); held-out: fold_in(fold_in(key(seed),1),i); "
                    "harsh: fold_in(fold_in(key(seed),2),i)",
            "command": command if command is not None else " ".join(sys.argv), "versions": versions(),
        },
        **entries,
        "random_search": {**entries["random_search"], "candidates": int(rs.costs.size), "width_unconstrained": 2.0,
                          "keys": "the fixed training keys of step 0 (common random numbers)"},
        "budget": {"forward_time_s": t_fwd, "update_time_s": t_grad, "update_over_forward": ratio,
                   "gradient_steps": res.steps_done, "forward_equivalents": budget,
                   "rule": "random search gets ceil(steps * update_over_forward) candidates, each one forward rollout of the same seeds"},
        "history": {"loss": res.loss, "grad_norm": res.grad_norm, "gains": {n: v for n, v in res.gains.items()},
                    "stopped_early": res.stopped_early, "traces": res.traces},
        "ratios": {"heldout_initial_over_tuned": entries["initial"]["heldout_cost"] / entries["tuned"]["heldout_cost"],
                   "heldout_random_search_over_tuned": entries["random_search"]["heldout_cost"] / entries["tuned"]["heldout_cost"],
                   "harsh_initial_over_tuned": entries["initial"]["harsh_cost"] / entries["tuned"]["harsh_cost"]},
        "wall_s": time.perf_counter() - t_start,
    }
    arrays = {"loss": res.loss, "grad_norm": res.grad_norm, "random_search_costs": rs.costs,
              "random_search_best_so_far": rs.best_so_far}
    for n, v in res.gains.items():
        arrays[f"gain/{n}"] = v
    for n, v in rs.gains.items():
        arrays[f"random_search_gain/{n}"] = v
    traj = {}
    one = tuning.heldout_keys(config.seed, 1, 1)
    for key, p in (("initial", sc.params), ("tuned", res.params)):
        r = jax.device_get(simulate(sc.loss.loop, p, one, sc.xs, save=sc.record))
        traj[key] = [np.asarray(x)[0] for x in r.trajectory]
        for i, x in enumerate(traj[key]):
            arrays[f"closed_loop/{key}/{i}"] = x
    save_npz(out / "tune.npz", arrays)
    if plot:
        summary["figures"] = [str(p) for p in figures(sc, summary, rs, traj, out)]
    write_text_atomic(out / "tune.json", json.dumps(jsonable(summary), indent=2, allow_nan=False))
    return summary


def _log_panel(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title)


def _harsh(sc: Scenario, p: Any, names) -> Any:
    """The harsher environment's params with the gains of ``p``."""
    return tuning.with_gains(sc.harsh_params, tuning.gains_of(p, names))


def figures(sc: Scenario, summary: dict, rs, traj: dict, out: Path) -> list[Path]:
    # No matplotlib.use(): it would turn off inline figures in a notebook; without a display
    # matplotlib falls back to Agg by itself.
    import matplotlib.pyplot as plt

    from mfacjax.plotting import save

    h = summary["history"]
    loss = np.asarray(h["loss"], float)
    paths = []
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    a.plot(np.arange(loss.size), loss, "o-", ms=3, label="training loss (fresh seeds per step)" if summary["config"]["train"]["fresh_seeds"] else "training loss")
    for key, c in (("initial", "k"), ("tuned", "C3"), ("random_search", "C2")):
        a.axhline(summary[key]["heldout_cost"], color=c, ls="--", lw=1, label=f"held-out cost, {key.replace('_', ' ')}")
    _log_panel(a, "optimizer step", "cost J (objective units)", f"{sc.name}: loss ({summary['config']['objective']['risk']} over seeds)")
    bud = summary["budget"]["update_over_forward"]
    x = np.arange(1, rs.best_so_far.size + 1)
    b.plot(x, rs.best_so_far, color="C2", label="random search: best so far (train seeds)")
    b.plot(np.arange(1, loss.size + 1) * (bud if math.isfinite(bud) else 1.0), loss, color="C0", label="gradient: training loss")
    _log_panel(b, "budget [forward rollouts of the training batch]", "cost (objective units)",
               f"equal budget (1 update = {bud:.1f} forward rollouts)")
    paths.append(save(fig, out / "tune_loss.png"))
    plt.close(fig)
    names = list(h["gains"])
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.4), layout="constrained", squeeze=False)
    for ax, n in zip(axes[0], names):
        v = np.asarray(h["gains"][n], float)
        v = v.reshape(v.shape[0], -1)
        for j in range(v.shape[1]):
            ax.plot(v[:, j], label=f"component {j}" if v.shape[1] > 1 else None)
        ax.set_title(n, fontsize=9)
        ax.set_xlabel("optimizer step")
        ax.set_ylabel("ω0 [rad/s]" if n.endswith("omega0") else "value [-] (dimensionless gain)")
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        if v.shape[1] > 1:
            ax.legend(fontsize=7)
    fig.suptitle(f"{sc.name}: gain trajectories")
    paths.append(save(fig, out / "tune_gains.png"))
    plt.close(fig)
    if sc.name == "benchmark":
        fig, (a, e_ax, b) = plt.subplots(3, 1, figsize=(11, 8), layout="constrained", sharex=True)
        yref = np.asarray(sc.xs.y_ref_next)
        k = np.arange(1, yref.size + 1)
        a.plot(k, yref, "k--", lw=1, label="y*(k)")
        for key, c in (("initial", "C0"), ("tuned", "C3")):
            a.plot(k, traj[key][0], color=c, lw=1, label=f"y(k), {key}")
            e_ax.semilogy(k, np.abs(yref - traj[key][0]) + 1e-12, color=c, lw=0.8, label=f"|e(k)|, {key}")
            b.plot(k - 1, traj[key][1], color=c, lw=1, label=f"u(k), {key}")
        a.set_ylabel("output y [-]")
        e_ax.set_ylabel("|y*(k) - y(k)| [-]")
        b.set_ylabel("input u [-]")
        b.set_xlabel("step k (T = 1)")
        for ax in (a, e_ax, b):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, ncol=3)
        a.set_title("closed loop on a held-out seed (disturbance, noise, perturbed plant): initial vs tuned gains")
    else:
        from mfacjax.guidance import LV2_WAYPOINTS

        wp = np.asarray(LV2_WAYPOINTS)
        fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5), layout="constrained")
        a.plot(wp[:, 1], wp[:, 0], "k--o", ms=3, lw=1, label="path")
        t = np.arange(1, traj["initial"][0].size + 1) * 0.1
        for key, c in (("initial", "C0"), ("tuned", "C3")):
            n, e, d, xt = traj[key]
            a.plot(e, n, color=c, lw=1.2, label=key)
            b.plot(t, xt, color=c, lw=1.2, label=f"cross-track, {key}")
        a.set_xlabel("east [m]")
        a.set_ylabel("north [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
        a.set_title("top view, held-out seed")
        b.set_xlabel("time [s]")
        b.set_ylabel("horizontal distance to the path [m]")
        b.grid(alpha=0.3)
        b.legend(fontsize=8)
        b.set_title("cross-track error, held-out seed")
    paths.append(save(fig, out / "tune_closed_loop.png"))
    plt.close(fig)
    return paths


def load_gains(path: str | Path, which: str = "tuned") -> dict:
    """The gains of entry ``which`` (``initial``, ``tuned``, ``random_search``) of a ``tune.json``
    (path name → value), and the controller/scenario they belong to."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or which not in data or "gains" not in data[which]:
        raise ValueError(f"{str(path)!r} is not a tune.json (no '{which}.gains')")
    return {"scenario": data.get("scenario"), "controller": data[which].get("controller"), "gains": data[which]["gains"]}


def apply_gains(params: Any, controller: str, path: str | Path) -> Any:
    """``params`` of the autopilot variant ``controller`` with the tuned gains of an lv2
    ``tune.json`` when they were tuned for that variant (the other variants keep theirs)."""
    g = load_gains(path)
    if g["scenario"] != "lv2":
        raise ValueError(f"{str(path)!r} is a tune.json of scenario {g['scenario']!r}, not lv2")
    return tuning.with_gains(params, g["gains"]) if g["controller"] == controller else params


# ----------------------------------------------------------------------------- CLI
def add_parser(sub) -> Any:
    from mfacjax.cli import _int_at_least

    p = sub.add_parser("tune", help="tune gains by gradient descent through the closed loop; DIR/tune.{json,npz,png}")
    p.add_argument("--scenario", choices=SCENARIOS, default="benchmark", help="benchmark (scenario 2 + disturbance) or lv2 (AUV)")
    p.add_argument("--gains", default=None, metavar="PATHS", help="comma-separated gain paths (default per scenario, e.g. controller.lam,controller.rho.*)")
    p.add_argument("--steps", type=_int_at_least(1, "--steps"), default=None, help="optimizer steps (default 50)")
    p.add_argument("--seeds", type=_int_at_least(1, "--seeds"), default=None, help="training seeds per step (benchmark 32, lv2 8)")
    p.add_argument("--test-seeds", type=_int_at_least(1, "--test-seeds"), default=None, help="held-out seeds (benchmark 256, lv2 16)")
    p.add_argument("--horizon", type=_int_at_least(2, "--horizon"), default=None, help="steps K per rollout (benchmark 700, lv2 1500)")
    p.add_argument("--risk", default="mean", help="mean or cvar:ALPHA, ALPHA in (0, 1)")
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate > 0 (default 0.3)")
    p.add_argument("--grad-mode", choices=tuning.GRAD_MODES, default=None,
                   help="gradient mode (default forward: measured faster for these gains, docs/tuning.md)")
    p.add_argument("--truncate", type=_int_at_least(1, "--truncate"), default=None, metavar="N",
                   help="benchmark: truncated-horizon gradients, the state's derivatives cut every N steps (default: full horizon)")
    p.add_argument("--robust", action="store_true",
                   help="benchmark: train over a wider distribution (plant mismatch 15 %%, disturbance amplitude and noise level "
                        "drawn per seed) than the held-out test, so that the gains survive the harsher environment")
    p.add_argument("--fixed-seeds", action="store_true", help="one fixed training seed set (default: fresh seeds every step)")
    p.add_argument("--patience", type=_int_at_least(0, "--patience"), default=0, help="early stop after N steps without improvement (0: off)")
    p.add_argument("--checkpoint-every", type=_int_at_least(1, "--checkpoint-every"), default=5, help="checkpoint every N steps (default 5)")
    p.add_argument("--seed", type=_int_at_least(0, "--seed"), default=0, help="base seed of training, held-out and search keys")
    p.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    p.add_argument("--out", default="results/tune", help="output directory (default results/tune)")
    p.add_argument("--resume", action="store_true", help="continue the run checkpointed in DIR")
    p.add_argument("--no-plot", action="store_true", help="write no figures")
    return p


def main(parser, args) -> int:
    from mfacjax.cli import check_out_dir

    out = check_out_dir(parser, args.out)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    d = DEFAULTS[args.scenario]
    try:
        tuning.parse_risk(args.risk)
    except ValueError as exc:
        parser.error(f"--risk: {exc}")
    if args.lr is not None and not (math.isfinite(args.lr) and args.lr > 0):
        parser.error(f"--lr must be a finite number > 0, got {args.lr}")
    gains = tuple(g.strip() for g in args.gains.split(",")) if args.gains else DEFAULT_GAINS[args.scenario]
    if args.robust and args.scenario != "benchmark":
        parser.error("--robust applies to the benchmark scenario only")
    if args.truncate is not None and args.scenario != "benchmark":
        parser.error("--truncate applies to the benchmark scenario only (the autopilot keeps its cost in its own state)")
    sc = scenario(args.scenario, horizon=args.horizon, risk=args.risk, dtype=args.dtype, robust=args.robust, truncate=args.truncate)
    try:
        tuning.unconstrain(sc.params, gains)
    except ValueError as exc:
        parser.error(f"--gains: {exc}")
    if args.resume and not (out / "tune_checkpoint.npz").exists():
        parser.error(f"--resume: no checkpoint {str(out / 'tune_checkpoint.npz')!r}")
    config = tuning.TrainConfig(steps=args.steps or d["steps"], learning_rate=args.lr or d["lr"], seeds=args.seeds or d["seeds"],
                                seed=args.seed, fresh_seeds=not args.fixed_seeds, grad_mode=args.grad_mode or d["grad_mode"],
                                patience=args.patience, checkpoint_every=args.checkpoint_every)
    summary = run(sc, gains, config, test_seeds=args.test_seeds or d["test_seeds"], out=out, resume=args.resume,
                  progress=True, plot=not args.no_plot)
    print(f"tune {args.scenario}: wrote {out / 'tune.json'}, {out / 'tune.npz'}")
    for key in ("initial", "tuned", "random_search"):
        e = summary[key]
        print(f"  {key:13s} train {e['train_cost']:.5g}  held-out {e['heldout_cost']:.5g}  harsh {e['harsh_cost']:.5g}  "
              f"failed {e['heldout']['failed']}/{e['heldout']['seeds']}")
    b = summary["budget"]
    print(f"  update/forward {b['update_over_forward']:.2f}; random search {summary['random_search']['candidates']} candidates")
    return 0
