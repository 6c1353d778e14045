"""The tuning study (``mfacjax tune``): gradient tuning of a scenario's gains from its
:class:`~mfacjax.scenarios.TuningDefaults`, held-out evaluation on fresh seeds and on the
scenario's harsher environment, a random-search baseline at equal budget, resumable;
``DIR/tune.json``, ``DIR/tune.npz``, ``DIR/gains.json`` (the best method's gains by dotted path,
read back by ``--gains`` of every command) and figures.

Built-in defaults (docs/tuning.md): ``benchmark`` — FFDL(3,3) on the paper benchmark with white
measurement noise at 90 dB and a sine output disturbance (0.05, period 60 steps), plants perturbed
per seed; gains λ, one shared ρ, μ, η; cost ISE + 0.01 · effort; harsher: disturbance 0.1, 80 dB,
plant perturbation 0.15; ``--robust`` trains over a wider distribution. ``lv2`` — the AUV
autopilot (IESO-FFDL) on the first 1500 steps; gains λ, ρ and ω0 of the heading and pitch loops;
cost 1e-3 · cross-track ISE [m²s] + 1e-2 · depth ISE [m²s] + 1e-2 · fin activity [rad]; harsher:
current 0.4 m/s, H_s 1.0 m.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import tuning
from mfacjax._timing import time_call
from mfacjax import scenarios
from mfacjax._io import command, versions, write_json
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt, save_npz, simulate
from mfacjax.studies.settings import Overrides, scalar_gains, write_gains
from mfacjax.tuning.objectives import MonteCarloLoss, Objective, Perturbation

@dataclasses.dataclass(frozen=True)
class Problem:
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
    scenario: Any = None  # the mfacjax.scenarios.Scenario
    controller: str = ""
    gains: tuple[str, ...] = ()  # the scenario's default gain paths for this controller

    @property
    def training(self) -> MonteCarloLoss:
        return self.loss if self.train_loss is None else self.train_loss


def _siso_record(o):
    return (o.y_next, o.u)


def _path_record(o):
    return (o.north, o.east, o.down, o.cross_track)


def problem(scenario: str | Scenario = "benchmark", *, horizon: int | None = None, risk: str = "mean", dtype: str = "float32",
            robust: bool = False, truncate: int | None = None, controller: str | None = None,
            overrides: Overrides = Overrides()) -> Problem:
    """The tuning problem of ``scenario`` (a name, ``module:factory`` or a :class:`Scenario`)
    from its :class:`~mfacjax.scenarios.TuningDefaults`: the training / held-out loss (objective
    terms, failed-seed penalty, per-seed parameter spread), the harsher test and the variant to
    tune on. ``robust``: train over the scenario's ``robust_perturbation`` instead of the
    held-out distribution. ``truncate``: truncated-horizon gradients, cut every that many steps
    (:class:`mfacjax.loops.TruncateGradient`). ``overrides`` (``--set``, ``--gains``) set the
    starting point."""
    sc = scenarios.get(scenario)
    d = sc.tuning
    if d is None:
        raise ValueError(f"scenario {sc.name!r} declares no tuning defaults (Scenario.tuning)")
    if robust and d.robust_perturbation is None:
        raise ValueError(f"robust training: scenario {sc.name!r} declares no robust_perturbation")
    ctrl = controller or d.controller or sc.defaults[0]
    K = (d.horizon or sc.steps) if horizon is None else int(horizon)
    loop, params, xs = sc.build(ctrl, steps=K, dtype=dtype, variant=d.variant)
    params = overrides.apply(ctrl, params)
    dt = jnp.dtype(dtype)
    if sc.harsh is None:
        raise ValueError(f"scenario {sc.name!r} declares no harsher environment (Scenario.harsh)")
    harsh = sc.harsh(params, dt)
    obj = Objective(d.terms, risk=risk, fail_cost=d.fail_cost, ok_status=d.ok_status)
    loss = MonteCarloLoss(loop, obj, Perturbation(d.perturbation) if d.perturbation else None, truncate=truncate)
    harsh_loss = MonteCarloLoss(loop, obj, Perturbation(d.harsh_perturbation) if d.harsh_perturbation else None)
    desc = {**sc.describe(), "controller": ctrl, "steps": K, "variant": d.variant,
            "objective_terms": dict(d.terms), "plant_perturbation": dict(d.perturbation),
            "law": "x * exp(sigma * N(0,1)) per seed", "harsh": {"perturbation": dict(d.harsh_perturbation),
                                                                 "environment": (sc.harsh.__doc__ or "").strip()},
            "valid_statuses": [int(s) for s in d.ok_status], "settings": [str(s) for s in overrides.all]}
    if truncate is not None:
        desc["gradient_truncation"] = {"every_steps": truncate, "how": "stop_gradient on the loop state every N steps, inside Metrics"}
    train = None
    if robust:
        train = MonteCarloLoss(loop, obj, Perturbation(d.robust_perturbation), truncate=truncate)
        desc["training_distribution"] = {"perturbation": dict(d.robust_perturbation), "law": "x * exp(sigma * N(0,1)) per seed",
                                         "held_out": "the nominal distribution above (not the training one)"}
    record = SaveAt(fn=_path_record if sc.waypoints is not None else _siso_record)
    return Problem(sc.name, loss, params, xs, harsh_loss, harsh, desc, record, train, sc, ctrl, d.gains)


def run(sc: Problem, gains, config: tuning.TrainConfig, *, test_seeds: int, out: Path, resume: bool = False,
        progress: bool = True, plot: bool = True, cmd: str | None = None) -> dict:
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
    aliases = dict(sc.scenario.tuning.aliases)
    for key in entries:
        entries[key]["controller"] = sc.controller
        if aliases:  # short names of the scenario's gains (the benchmark's lam, rho, mu, eta)
            g = entries[key]["gains"]
            entries[key]["study_gains"] = {aliases[n]: v for n, v in g.items() if n in aliases}

    summary = {
        "scenario": sc.name,
        "config": {
            "gains": names, "train": dataclasses.asdict(config), "test_seeds": test_seeds,
            "objective": dataclasses.asdict(sc.loss.objective),
            "penalty": "failed seed: P*(1 + (1 - min(k_fail, K)/K) + log1p(c/P)), P = fail_cost",
            "scenario": sc.description,
            "keys": "train: fold_in(fold_in(fold_in(key(seed),0),step),i); held-out: fold_in(fold_in(key(seed),1),i); "
                    "harsh: fold_in(fold_in(key(seed),2),i)",
            "command": cmd if cmd is not None else command(), "versions": versions(),
        },
        **entries,
        "random_search": {**entries["random_search"], "candidates": int(rs.costs.size), "width_unconstrained": 2.0,
                          "keys": "the fixed training keys of step 0 (common random numbers)"},
        "budget": {"forward_time_s": t_fwd, "update_time_s": t_grad, "update_over_forward": ratio,
                   "gradient_steps": res.steps_done, "forward_equivalents": budget,
                   "rule": "random search gets ceil(steps * update_over_forward) candidates, each one forward rollout of the same seeds"
                           + ("" if math.isfinite(ratio) else "; update_over_forward not measured (one step, whose time includes "
                              "compilation): one candidate per step")},
        "on_bound": list(getattr(res, "on_bound", ()) or ()),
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
    best = "tuned" if entries["tuned"]["heldout_cost"] <= entries["random_search"]["heldout_cost"] else "random_search"
    summary["best"] = best
    summary["gains_file"] = str(write_gains(out / "gains.json", sc.scenario.name, sc.controller,
                                            scalar_gains(entries[best]["gains"]), method=best,
                                            heldout_cost=entries[best]["heldout_cost"], command=summary["config"]["command"]))
    write_json(out / "tune.json", summary)
    (out / "tune_checkpoint.npz").unlink(missing_ok=True)  # the run is complete: nothing left to resume
    return summary


def _harsh(sc: Problem, p: Any, names) -> Any:
    """The harsher environment's params with the gains of ``p``."""
    return tuning.with_gains(sc.harsh_params, tuning.gains_of(p, names))


def figures(sc: Problem, summary: dict, rs, traj: dict, out: Path) -> list[Path]:
    """The three tuning figures (:mod:`mfacjax.figures.tuning`) of a finished run."""
    from mfacjax.figures import tuning as F

    s = sc.scenario
    ref = np.asarray(sc.xs.y_ref_next) if s.waypoints is None else None
    return F.write(summary, rs.best_so_far, traj, out, name=sc.name, reference=ref,
                   waypoints=None if s.waypoints is None else np.asarray(s.waypoints), sample_time=s.sample_time)


def default_paths(prob: Problem) -> tuple[str, ...]:
    """The gain paths tuned by default: the scenario's, restricted to those the tuned controller
    has (a PID has no ``controller.lam``); else every declared gain of its attitude controllers."""
    from mfacjax.tuning import paths as P

    have = []
    for g in prob.gains:
        try:
            P.get(prob.params, P.as_path(g[:-2] if g.endswith(".*") else g))
            have.append(g)
        except ValueError:
            pass
    if have:
        return tuple(have)

    def gain(p: tuple) -> bool:  # a controller's or observer's own gain: not a limit, not an unset value
        if p[0] not in ("controller", "heading", "pitch") or "limits" in p:
            return False
        return bool(np.all(np.isfinite(np.asarray(jax.tree.leaves(P.get(prob.params, p)), float))))

    return tuple(P.path_name(p) for p in P.tunable_paths(prob.params, gain))


def table(summary: dict) -> str:
    """The printed result of a tuning run."""
    lines = [f"tune {summary['scenario']} ({summary['initial'].get('controller', '')}): best {summary.get('best')}, "
             f"gains in {summary.get('gains_file')}"]
    for key in ("initial", "tuned", "random_search"):
        e = summary[key]
        lines.append(f"  {key:13s} train {e['train_cost']:.5g}  held-out {e['heldout_cost']:.5g}  harsh {e['harsh_cost']:.5g}  "
                     f"failed {e['heldout']['failed']}/{e['heldout']['seeds']}")
    b = summary["budget"]
    lines.append(f"  update/forward {b['update_over_forward']:.2f}; random search {summary['random_search']['candidates']} candidates")
    for msg in summary.get("on_bound", ()):
        lines.append(f"  on a bound: {msg}")
    if summary.get("figures"):
        lines.append("  figures: " + ", ".join(summary["figures"]))
    return "\n".join(lines)
