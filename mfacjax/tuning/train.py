"""The tuning loop: optax steps on a Monte Carlo loss, held-out evaluation, resumable runs (the
equal-budget methods, random search among them: :mod:`mfacjax.tuning.search`).

Seeds: training, held-out and random-search keys all derive from one base seed ``s``:

* training step ``t``, seed ``i``: ``fold_in(fold_in(fold_in(key(s), 0), t'), i)`` with ``t' = t``
  (fresh seeds every step) or ``t' = 0`` (a fixed training set);
* held-out seed ``i`` of set ``j`` (1: nominal test, 2: harsher environment):
  ``fold_in(fold_in(key(s), j), i)`` — never drawn in training.

The update is one jitted function of ``(z, optimizer state, step, params, xs)``: the gains are
traced, the step index picks the keys inside, so it compiles once for a whole run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from mfacjax._validate import check_int
from mfacjax.sim.montecarlo import fold_range
from mfacjax.sim.result import save_npz
from mfacjax import tree
from mfacjax.tuning.gradients import CHECKPOINT_OF, DEFAULT_MODE, check_mode, forward_chunk, resolve_mode, seed_chunk
from mfacjax.tuning.optimize import constrain, gains_of, gradient_step, project, unconstrain, warn_on_bounds

SCHEDULES = ("constant", "cosine")


# ----------------------------------------------------------------------------- keys
def train_keys(seed: int, step: Array | int, n: int, fresh: bool = True) -> Array:
    """The ``n`` training keys of step ``step`` (traced ``step`` allowed; see the module docstring)."""
    base = jax.random.fold_in(jax.random.key(seed), 0)
    s = jax.random.fold_in(base, jnp.asarray(step if fresh else 0, jnp.uint32))
    return fold_range(s, n)


def heldout_keys(seed: int, n: int, set_index: int = 1) -> Array:
    """``n`` held-out keys of set ``set_index`` ≥ 1 (1: nominal test seeds, 2: harsher environment)."""
    check_int("set_index", set_index, 1)
    return fold_range(jax.random.fold_in(jax.random.key(seed), set_index), n)


# ----------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static configuration of a tuning run (every field validated; errors name the field).

    steps: optimizer steps (upper bound with early stopping); learning_rate > 0 (Adam);
    schedule: ``"constant"`` or ``"cosine"`` (decay to 10 % over ``steps``); clip_norm > 0:
    global-norm clipping of the gradient; seeds: training seeds per step; seed: the base seed;
    fresh_seeds: new training seeds every step (else one fixed set); grad_mode: ``"forward"``,
    ``"reverse"``, ``"remat"`` or ``"auto"`` (:mod:`mfacjax.tuning.gradients`); patience: stop after this many steps without
    a relative improvement of the best loss by ``min_delta`` (0: never); checkpoint_every: write
    the checkpoint every this many steps (0: only at the end, when a path is given).
    """

    steps: int = 50
    learning_rate: float = 0.05
    schedule: str = "cosine"
    clip_norm: float = 1.0
    seeds: int = 32
    seed: int = 0
    fresh_seeds: bool = True
    grad_mode: str = DEFAULT_MODE
    patience: int = 0
    min_delta: float = 1e-3
    checkpoint_every: int = 0

    def __post_init__(self) -> None:
        check_int("steps", self.steps, 1)
        check_int("seeds", self.seeds, 1)
        check_int("seed", self.seed, 0)
        check_int("patience", self.patience, 0)
        check_int("checkpoint_every", self.checkpoint_every, 0)
        for name in ("learning_rate", "clip_norm"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.min_delta) and self.min_delta >= 0):
            raise ValueError(f"min_delta must be a finite number >= 0, got {self.min_delta!r}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {SCHEDULES}, got {self.schedule!r}")
        check_mode(self.grad_mode)

    def optimizer(self) -> optax.GradientTransformation:
        lr: Any = self.learning_rate
        if self.schedule == "cosine":
            lr = optax.cosine_decay_schedule(self.learning_rate, self.steps, alpha=0.1)
        return optax.chain(optax.clip_by_global_norm(self.clip_norm), optax.adam(lr))


class TrainResult(NamedTuple):
    params: Any            # tuned, constrained parameters (after the last update)
    z: dict                # the tuned unconstrained gains
    loss: np.ndarray       # training loss before each update, (n,)
    grad_norm: np.ndarray  # gradient norm (unconstrained, before clipping) per update, (n,)
    gains: dict            # path name -> value before each update and after the last, (n + 1, ...)
    steps_done: int        # n (< steps when stopped early)
    stopped_early: bool
    traces: int            # how many times the loss was traced (1: compiled once)
    step_time_s: np.ndarray  # wall time of each update in this process (the first includes compilation)
    on_bound: tuple = ()   # the BoundWarning messages: gains that ended on a bound of their range


# ----------------------------------------------------------------------------- checkpoints
def _fingerprint(config: TrainConfig, names: Sequence[str], extra: Any) -> str:
    return json.dumps({"config": dataclasses.asdict(config), "gains": list(names), "extra": extra}, sort_keys=True, default=str)


def _save_checkpoint(path: Path, fingerprint: str, z, opt_state, step: int, hist: dict, best: float, since: int) -> None:
    arrays: dict[str, np.ndarray] = {"fingerprint": np.asarray(fingerprint), "step": np.asarray(step),
                                     "best": np.asarray(best), "since": np.asarray(since)}
    for i, leaf in enumerate(jax.tree.leaves(z)):
        arrays[f"z_{i}"] = np.asarray(leaf)
    for i, leaf in enumerate(jax.tree.leaves(opt_state)):
        arrays[f"opt_{i}"] = np.asarray(leaf)
    arrays["loss"] = np.asarray(hist["loss"], np.float64)
    arrays["grad_norm"] = np.asarray(hist["grad_norm"], np.float64)
    for n, v in hist["gains"].items():
        arrays[f"gain_{n}"] = np.asarray(v, np.float64)
    save_npz(path, arrays)


def _load_checkpoint(path: Path, fingerprint: str, z, opt_state, names):
    with np.load(path, allow_pickle=False) as f:
        if str(f["fingerprint"]) != fingerprint:
            raise ValueError(f"resume: checkpoint {str(path)!r} was written by a different configuration; "
                             "rerun without --resume or with the same options")
        zl, zt = jax.tree.flatten(z)
        ol, ot = jax.tree.flatten(opt_state)
        z = jax.tree.unflatten(zt, [jnp.asarray(f[f"z_{i}"], x.dtype) for i, x in enumerate(zl)])
        opt_state = jax.tree.unflatten(ot, [jnp.asarray(f[f"opt_{i}"], jnp.asarray(x).dtype) for i, x in enumerate(ol)])
        hist = {"loss": list(f["loss"]), "grad_norm": list(f["grad_norm"]),
                "gains": {n: [np.asarray(v).tolist() for v in f[f"gain_{n}"]] for n in names}}
        return z, opt_state, int(f["step"]), hist, float(f["best"]), int(f["since"])


# ----------------------------------------------------------------------------- the loop
def train(
    loss: Any,
    params: Any,
    xs: Any,
    gains: str | Sequence[Any],
    config: TrainConfig = TrainConfig(),
    *,
    checkpoint_path: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    callback: Callable[[int, dict], None] | None = None,
    fingerprint_extra: Any = None,
) -> TrainResult:
    """Minimize ``loss(params, keys, xs, checkpoint=…)`` (a :class:`~mfacjax.tuning.MonteCarloLoss`)
    over the gains at ``gains`` with ``config.optimizer()``.

    Each step evaluates the loss and its gradient on that step's training keys, clips, and
    updates, then projects the gains onto their closed bounds (:mod:`mfacjax.tuning.bounds`: a gain
    on a closed bound moves inward when the gradient asks, stays when it pushes outward); a
    non-finite loss or gradient leaves the gains and the optimizer state unchanged (the step is
    still counted). Any number of seeds and gains: forward mode runs the seeds in even chunks
    (:func:`~mfacjax.tuning.gradients.seed_chunk`) and the loss pads a remainder with masked
    seeds. A gain that ends on a bound raises a :class:`~mfacjax.tuning.BoundWarning`. ``checkpoint_path``: write gains, optimizer state, step and
    history there (atomically) every ``config.checkpoint_every`` steps and at the end;
    ``resume=True`` continues from it (the keys are a function of the step, so a resumed run
    ends exactly where an uninterrupted one does). ``callback(step, record)`` after each step
    (``record``: loss, grad_norm, gains) — e.g. to stop a run from outside by raising.
    """
    names = list(unconstrain(params, gains))
    z = unconstrain(params, gains)
    opt = config.optimizer()
    with jax.numpy_dtype_promotion("standard"):
        opt_state = opt.init(z)
    n = sum(int(np.size(v)) for v in jax.tree.leaves(z))
    mode = resolve_mode(config.grad_mode, n)
    if mode == "forward" and getattr(loss, "chunk_size", 0) is None:
        # the n tangents widen every buffer n-fold: chunks of at most forward_chunk(n) seeds, as
        # even as possible (50 seeds, 4 gains: 2 x 25); the loss pads a remainder (masked)
        dt = jax.tree.leaves(z)[0].dtype
        loss = dataclasses.replace(loss, chunk_size=seed_chunk(config.seeds, forward_chunk(n, dt)))
    traces = [0]

    def objective(zz, step, p, x):
        traces[0] += 1
        return loss(constrain(zz, p), train_keys(config.seed, step, config.seeds, config.fresh_seeds), x,
                    checkpoint=CHECKPOINT_OF[mode])

    update = jax.jit(gradient_step(opt, objective, mode, lambda zz: project(zz, params)))

    fp = _fingerprint(config, names, fingerprint_extra)
    path = None if checkpoint_path is None else Path(checkpoint_path)
    hist: dict[str, Any] = {"loss": [], "grad_norm": [], "gains": {nm: [] for nm in names}}
    start, best, since = 0, math.inf, 0
    if resume:
        if path is None or not path.exists():
            raise ValueError(f"resume: no checkpoint at {str(path)!r}")
        z, opt_state, start, hist, best, since = _load_checkpoint(path, fp, z, opt_state, names)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=start, desc="tune", unit="step", file=sys.stderr, dynamic_ncols=True)
    times = []
    stopped = False
    step = start
    try:
        while step < config.steps:
            if config.patience and since >= config.patience:
                stopped = True
                break
            current = gains_of(constrain(z, params), names)
            t0 = time.perf_counter()
            z, opt_state, value, gnorm = update(z, opt_state, jnp.asarray(step, jnp.int32), params, xs)
            value, gnorm = float(value), float(gnorm)
            times.append(time.perf_counter() - t0)
            for nm in names:
                hist["gains"][nm].append(current[nm])
            hist["loss"].append(value)
            hist["grad_norm"].append(gnorm)
            improved = math.isfinite(value) and (not math.isfinite(best) or value < best * (1.0 - config.min_delta))
            if improved:
                best, since = value, 0
            else:
                since += 1
            step += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"loss {value:.4g} |g| {gnorm:.3g} " + " ".join(
                    f"{nm.split('.')[-1] if nm.split('.')[-1] != '*' else nm.split('.')[-2]}={_short(v)}" for nm, v in current.items()))
            if path is not None and config.checkpoint_every and step % config.checkpoint_every == 0:
                _save_checkpoint(path, fp, z, opt_state, step, hist, best, since)
            if callback is not None:
                callback(step, {"loss": value, "grad_norm": gnorm, "gains": current})
    finally:
        if bar is not None:
            bar.close()
    if path is not None:
        _save_checkpoint(path, fp, z, opt_state, step, hist, best, since)
    final = constrain(z, params)
    on_bound = tuple(warn_on_bounds(final, params, names))
    gains_hist = {nm: np.asarray(hist["gains"][nm] + [gains_of(final, [nm])[nm]]) for nm in names}
    return TrainResult(params=final, z=z, loss=np.asarray(hist["loss"]), grad_norm=np.asarray(hist["grad_norm"]),
                       gains=gains_hist, steps_done=step, stopped_early=stopped, traces=traces[0],
                       step_time_s=np.asarray(times), on_bound=on_bound)


def _short(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ",".join(f"{x:.3g}" for x in v) + "]"
    return f"{v:.3g}"


# ----------------------------------------------------------------------------- evaluation
def evaluate(loss: Any, params: Any, xs: Any, keys: Array) -> dict[str, Any]:
    """Forward Monte Carlo evaluation: the loss, the per-seed cost, how many seeds failed and the
    mean of each metric over the valid seeds (host numbers)."""
    return summarize_run(loss, jax.device_get(loss.run(params, keys, xs)), xs)


def summarize_run(loss: Any, r: Any, xs: Any) -> dict[str, Any]:
    """:func:`evaluate`'s record of a finished run ``r`` (``loss.run(params, keys, xs)`` on the host)."""
    from mfacjax.sim.rollout import horizon
    from mfacjax.sim.summary import failure_counts

    J = np.asarray(loss.objective.per_seed(r.metrics, r.status, r.k_fail, horizon(xs)))
    ok = np.isin(np.asarray(r.status), loss.objective.ok_status)
    return {
        "cost": float(loss.objective.reduce(jnp.asarray(J))),
        "per_seed": J.tolist(),
        "seeds": int(J.size),
        "failed": int(np.sum(~ok)),
        "failures": {k: v for k, v in failure_counts(r.status).items() if v},
        "metrics_valid_mean": {k: (float(np.mean(np.asarray(v)[ok])) if ok.any() else None) for k, v in r.metrics.items()},
    }


# ----------------------------------------------------------------------------- loading gains
def with_gains(params: Any, gains: dict[str, Any]) -> Any:
    """``params`` with the constrained values ``gains`` (path name → number or list, as in a
    ``tune.json``) set in place by :func:`mfacjax.tree.set_checked`: each path must declare a
    range and every value lie in it (``ValueError`` naming the path). A shared path
    (``"controller.rho.*"``) sets every leaf below it; a scheduled gain takes its knots."""
    return tree.set_many(params, gains, require_range=True)
