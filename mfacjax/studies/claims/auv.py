"""What every AUV claim experiment shares (scenario ``lv2``, docs/autopilot.md): the two Lv.2
paths, one mission run of a controller on the held-out keys with its chosen gains, trials and
learner, the fair tuning of a controller once per run, and a scenario metric read per key."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import scenarios, tree
from mfacjax.scenarios import Scenario
from mfacjax.sim import SaveAt, run_trials
from mfacjax.studies.claims.core import valid
from mfacjax.studies.claims.experiment import Context
from mfacjax.studies.claims.fair import StatedOnly, TuningRecord, apply_gains, fair_gains


class Signals(NamedTuple):
    """What the AUV claims keep per step (B, K) by default: time ``t`` [s], position ``north``,
    ``east`` [m], ``cross_track`` [m], ``heading_error`` [rad], ``rudder`` [rad], ``active``
    (the mission not yet complete)."""

    t: Any
    north: Any
    east: Any
    cross_track: Any
    heading_error: Any
    rudder: Any
    active: Any


def signals(o: Any) -> Signals:
    """The per-step signals kept for the figures (module level: a stable, hashable selector)."""
    return Signals(*(getattr(o, f) for f in Signals._fields))


def mission(sc: Scenario, ctrl: str, keys: Any, *, gains: dict[str, Any] | None = None, trials: int = 1,
            learner: Any = None, settings: Sequence[tuple[str, float]] = (), edit: Callable[[Any], Any] | None = None,
            save: SaveAt | None = None) -> Any:
    """``run_trials`` of controller ``ctrl`` of ``sc`` over its whole horizon on ``keys`` with
    ``gains`` set, then ``edit(params)`` applied (a change of the tree's structure, e.g. κ where a
    row has none, a disturbance the row lacks), then ``settings`` (dotted path → value, each set by
    :func:`mfacjax.tree.set_checked`: range-checked); ``learner`` the loop's own by default.
    Returns the host copy of :class:`mfacjax.sim.trials.Trials`."""
    loop, params, xs = sc.build(ctrl, steps=sc.steps, dtype="float32")
    if gains:
        params = apply_gains(params, gains)
    if edit is not None:
        params = edit(params)
    for path, value in settings:  # range-checked against the params types' declared ranges
        params = tree.set_checked(params, path, value, what=f"setting {path}")
    return jax.device_get(run_trials(loop, params, keys, xs, trials, learner=learner or loop.learner(),
                                     save=save or SaveAt(fn=signals)))


#: the tuning record of an arm run with its stated gains because tuning is off
UNTUNED = StatedOnly("tuning off (--no-tune): the controller's stated gains")


def tuned(ctx: Context, sc: Scenario, ctrl: str) -> tuple[dict[str, Any], TuningRecord | StatedOnly]:
    """The fairly tuned gains of ``ctrl`` on ``sc`` (once per scenario, path and controller:
    ``ctx.cache``), budgeted in ``ctx.sizes.auv_iterations`` iterations per method when set, or the
    stated gains when ``ctx.tune`` is off."""
    if not ctx.tune:
        return {}, UNTUNED
    key = (sc.name, float(sc.waypoints.length), ctrl)
    return ctx.cache.get(key, lambda: fair_gains(sc, ctrl, ctx.seeds, iterations=ctx.sizes.auv_iterations))


def metric_of(tr: Any, sc: Scenario, key: str, trial: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(values, valid)`` of the scenario metric ``key`` in trial ``trial`` (scaled to its unit;
    valid: the claims' rule, :func:`~mfacjax.studies.claims.core.valid`)."""
    m = sc.metric(key)
    return np.asarray(tr.metrics[m.source][:, trial], float) * m.scale, valid(tr.status[:, trial])



#: the attitude channels whose controller params :func:`law_edit` carries over
ATTITUDE_CHANNELS = ("heading", "pitch")


def law_edit(sc: Scenario, ctrl: str, gains: dict[str, Any] | None = None) -> Callable[[Any], Any]:
    """``edit(params)`` for :func:`mission` that gives another row (e.g. ``"ffdl"``, no observer)
    the controller params of both attitude channels of ``ctrl`` with ``gains`` applied (e.g. the
    tuned IESO-FFDL): the same law, so that a comparison with and without the observer changes the
    observer only. The rows' controllers must have the same structure (FFDL of the same orders)."""
    _, p, _ = sc.build(ctrl, steps=1, dtype="float32")
    if gains:
        p = apply_gains(p, gains)
    law = {ch: tree.get(p, (ch, "controller")) for ch in ATTITUDE_CHANNELS}

    def edit(q: Any) -> Any:
        for ch, c in law.items():
            q = tree.set(q, (ch, "controller"), c)
        return q

    return edit


def sharp_scenario() -> Scenario:
    """Lv.2 on the sharp polygon (corners not rounded)."""
    return scenarios.get("lv2", turn_radius_m=0.0)


def waypoints_of(sc: Scenario) -> np.ndarray:
    """The vertices (n, 3) [m, NED] of the scenario's path (the polygon its arcs round)."""
    wp = sc.waypoints
    return np.asarray(getattr(wp, "waypoints", wp), float)


def with_channel_kappa(params: dict, channel: str, kappa: float) -> dict:
    """``params`` with ``κ`` (the observer's estimate applied outside the law, in the dtype of the
    channel's controller) in the attitude ``channel`` (``"heading"`` or ``"pitch"``). A row that
    does not apply the estimate holds ``kappa=None``: this adds the leaf (a change of the tree's
    structure, which a setter of existing leaves cannot make)."""
    dt = jax.tree.leaves(tree.get(params, (channel, "controller")))[0].dtype
    path = (channel, "kappa")
    declared = tree.constraint(params, path)  # a row that applies the estimate declares κ's range
    if declared is not None:
        declared.check(tree.name(path), np.asarray(kappa))
    return tree.set(params, path, jnp.asarray(kappa, dt))
