"""The IESO's own trial learning on the autopilot (docs/equations.md §4) and the learner that
learns nothing (the baseline of every learning comparison)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from mfacjax.observers import learn_feedforward


@dataclasses.dataclass(frozen=True)
class AutopilotLearner:
    """Trial-to-trial learning of each attitude loop's IESO feedforward (docs/equations.md §4):
    ``f_ff,j+1(k) = f_ff,j(k) + γ Q[f̂_j(k + lead)]`` per loop (γ: that loop's observer ``gamma``;
    :func:`mfacjax.observers.learn_feedforward`), for :func:`mfacjax.sim.run_trials`. It also keeps
    each seed's current direction from its first trial, so that the repeated path is run in the
    same current (waves and sensor noise are new each trial). Without an observer nothing is
    learned. State: ``(f_ff_heading (K,), f_ff_pitch (K,), current direction)``.
    """

    lead: int = 3
    q_window: int = 25
    heading_observer: bool = True
    pitch_observer: bool = True

    def init(self, params: dict, xs: Any):
        return (xs.f_ff_heading, xs.f_ff_pitch, params["sea"].current_direction)

    def apply(self, state, params: dict, xs: Any):
        fh, fp, d = state
        params = dict(params)
        params["sea"] = params["sea"]._replace(current_direction=d)
        return params, xs._replace(f_ff_heading=fh, f_ff_pitch=fp)

    def save(self, out: Any):
        return (out.f_hat_heading, out.f_hat_pitch, out.current_direction)

    def update(self, state, params: dict, recorded):
        fh, fp, _ = state
        z = jnp.zeros((), fh.dtype)
        gh = params["heading"].observer.gamma if self.heading_observer else z
        gp = params["pitch"].observer.gamma if self.pitch_observer else z
        fh = learn_feedforward(fh, recorded[0], gh, lead=self.lead, q_window=self.q_window)
        fp = learn_feedforward(fp, recorded[1], gp, lead=self.lead, q_window=self.q_window)
        return (fh, fp, recorded[2][0])


@dataclasses.dataclass(frozen=True)
class NoLearning:
    """Trials without learning: each seed's current kept over its trials (``keep_current``) or
    redrawn; waves and noise new each trial. State: the current direction."""

    keep_current: bool = True

    def init(self, params: dict, xs: Any):
        return params["sea"].current_direction

    def apply(self, state, params: dict, xs: Any):
        d = state if self.keep_current else jnp.full_like(state, jnp.nan)
        return dict(params, sea=params["sea"]._replace(current_direction=d)), xs

    def save(self, out: Any):
        return out.current_direction

    def update(self, state, params: dict, recorded):
        return recorded[0]
