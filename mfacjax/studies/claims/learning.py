"""Experiment E-A, claim C3: the IESO-MFAC learns from repeated iterations.

The Lv.2 mission repeated ``J`` trials per held-out key (the current's direction kept per key over
the trials unless an arm redraws it, waves and noise new in each). Arms ``controller/learning``
(:attr:`~mfacjax.studies.claims.core.Sizes.learning_arms`, learners of :mod:`mfacjax.learning`):
the first is the claim's, IESO-FFDL with the IESO's own trial-to-trial learning. Effect: the
paired per-key difference of the cross-track RMSE between the last trial and the first,
``e_J − e_1`` (negative: it learned). Every arm's per-trial curve (95 % t-intervals), ``e_J/e_1``
and the trials to 90 % of its converged error are recorded.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from mfacjax import stats
from mfacjax.scenarios import Scenario
from mfacjax.studies.claims.auv import metric_of, mission, tuned
from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets, valid

EXPERIMENT = "E-A learning: Lv.2 mission repeated J trials per key, current direction kept per key, waves and noise new"
C3 = ClaimSpec("C3", "IESO-MFAC learns from repeated iterations (the tracking error falls over the trials)", EXPERIMENT,
               "held-out cross-track RMSE [m], last trial - first trial of IESO-FFDL with its iteration learning, paired per seed",
               "negative")
METRIC = "cross_track_rmse_m"


def parse_arm(arm: str) -> tuple[str, str, bool]:
    """``"controller/learning[+redrawn]"`` → ``(controller, learning, keep_current)``."""
    ctrl, _, how = arm.partition("/")
    learning, _, extra = how.partition("+")
    if not ctrl or not learning or extra not in ("", "redrawn"):
        raise ValueError(f"a learning arm is 'controller/learning[+redrawn]', got {arm!r}")
    return ctrl, learning, extra != "redrawn"


@dataclasses.dataclass(frozen=True)
class Redrawn:
    """The learner ``inner`` with the current redrawn every trial: each trial's sea gets a NaN
    current direction, which the autopilot draws from that trial's key. For a learner that keeps
    the current itself and has no ``keep_current`` of its own (the IESO's, ``ieso``)."""

    inner: Any

    def init(self, params: dict, xs: Any) -> Any:
        return self.inner.init(params, xs)

    def apply(self, state: Any, params: dict, xs: Any) -> tuple[dict, Any]:
        params, xs = self.inner.apply(state, params, xs)
        sea = params["sea"]
        return dict(params, sea=sea._replace(current_direction=jnp.full_like(sea.current_direction, jnp.nan))), xs

    def save(self, out: Any) -> Any:
        return self.inner.save(out)

    def update(self, state: Any, params: dict, recorded: Any) -> Any:
        return self.inner.update(state, params, recorded)


def learner_of(name: str, keep_current: bool, sc: Scenario, ctrl: str) -> Any:
    """The learner ``name`` of :func:`mfacjax.learning.learner` for ``ctrl`` of ``sc``, the current
    kept over the trials or redrawn every trial (``keep_current`` false)."""
    from mfacjax.learning import learner

    loop, _, _ = sc.build(ctrl, steps=sc.steps, dtype="float32")
    if name == "ieso":  # the loop's own learner keeps the current and takes no keep_current
        own = learner(name, loop)
        return own if keep_current else Redrawn(own)
    # the controller's design rule (mfacjax.learning.RULE), as the documented learning runs
    return learner(name, loop, keep_current=keep_current, controller=ctrl)


def trials_to_90(curve: np.ndarray) -> int | None:
    """The first trial (1-based) whose mean error has covered 90 % of the drop from trial 1 to the
    best trial (``None`` when the error never fell)."""
    c = np.asarray(curve, float)
    drop = c[0] - np.nanmin(c)
    if not np.isfinite(drop) or drop <= 0:
        return None
    return int(np.argmax(c <= c[0] - 0.9 * drop)) + 1


def run(sc: Scenario, seeds: SeedSets, *, tune: bool = True, cache: dict | None = None) -> list[Outcome]:
    """C3 on ``sc`` with every arm of ``seeds.sizes.learning_arms``."""
    cache = {} if cache is None else cache
    J = seeds.sizes.trials
    held = seeds.held_out()
    arrays: dict[str, np.ndarray] = {}
    rec, tuning = {}, {}
    first = None
    for arm in seeds.sizes.learning_arms:
        ctrl, learning, keep = parse_arm(arm)
        gains, trec = tuned(sc, ctrl, seeds, tune, cache)
        tuning[ctrl] = trec
        tr = mission(sc, ctrl, held, gains=gains, trials=J, learner=learner_of(learning, keep, sc, ctrl))
        per = np.stack([metric_of(tr, sc, METRIC, j)[0] for j in range(J)], axis=1)  # (B, J)
        ok = np.all(valid(tr.status), axis=1)
        arrays[f"per_trial_{arm}"], arrays[f"valid_{arm}"] = per, ok
        curve = [stats.t_interval(per[ok, j]) for j in range(J)]
        mean = np.array([c[0] for c in curve])
        rec[arm] = {"label": f"{sc.labels[ctrl]}, {learning}" + ("" if keep else ", current redrawn"),
                    "failed_any_trial": int(np.sum(~ok)), "per_trial_mean": mean.tolist(),
                    "per_trial_ci95": [[c[1], c[2]] for c in curve],
                    "e_last_over_e_first": float(mean[-1] / mean[0]) if ok.any() else None,
                    "trials_to_90_percent": trials_to_90(mean) if ok.any() else None,
                    "last_minus_first": stats.paired_effect(per[:, -1], per[:, 0], ok, ok)._asdict()}
        if first is None:
            first = (per[:, -1], per[:, 0], ok)
    a, b, ok = first
    labels = {n: rec[n]["label"] for n in rec}
    return [Outcome(C3, a, b, ok, ok, arms=rec, tuning=tuning, arrays=arrays,
                    notes=[f"J = {J} trials; pairs: the keys valid in every trial; the claim's arm: {seeds.sizes.learning_arms[0]}"],
                    figure=lambda arr: _figure(arr, labels))]


def _figure(arrays: dict[str, np.ndarray], labels: dict[str, str]):
    from mfacjax.figures import claims as F

    return F.learning(arrays, labels, metric="cross-track RMSE [m]", unit="m")
