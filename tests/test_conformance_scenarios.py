"""Every registered scenario (``mfacjax.scenarios.names()``) against the scenario contract: it
builds every controller of its table, the loop runs 2 steps on 2 seeds, it declares its metrics
and statuses and they come out as declared (finite on every seed the guard did not flag), its
record is JSON. A new registered scenario is covered with no edit here.

The first default controller of each scenario runs in the default suite; the other rows (the AUV
mission compiles ~25 s per controller) are marked ``slow``.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from mfacjax import scenarios, tuning
from mfacjax.base import Status
from mfacjax.metrics import PG_METRIC_NAMES
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

STEPS = 2
SEEDS = 2


def _rows() -> list:
    out = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        first = sc.defaults[0]
        for c in sc.controller_names:
            marks = () if c == first else (pytest.mark.slow,)
            out.append(pytest.param(name, c, marks=marks, id=f"{name}-{c}"))
    return out


ROWS = _rows()


def test_every_registered_scenario_is_covered():
    covered = {p.values[0] for p in ROWS}
    assert covered == set(scenarios.names()) and len(covered) >= 6, covered
    assert all(any(p.values[0] == n and not p.marks for p in ROWS) for n in covered)  # one row each in the default run


@pytest.mark.parametrize("name,controller", ROWS)
def test_scenario_builds_runs_and_reports_its_metrics(name, controller):
    sc = scenarios.get(name)
    for variant in (sc.variants or (None,))[:1 if controller != sc.defaults[0] else None]:
        loop, params, xs = sc.build(controller, steps=STEPS, variant=variant)
        r = jax.device_get(simulate(loop, params, seed_keys(0, SEEDS), xs, save=METRICS_ONLY))
        status = np.asarray(r.status)
        assert status.shape == (SEEDS,)
        declared = {int(s) for s in r.statuses}
        assert declared and all(isinstance(Status(s), Status) for s in declared)
        assert set(status[status != 0].tolist()) <= declared, (status, declared)
        reported = sc.report(r.metrics)
        assert reported, f"{name}: no metrics"
        if sc.metrics:  # declared metrics: exactly those, from sources the loop has, then the PG diagnostics
            pg = [n for n in PG_METRIC_NAMES if n in r.metrics]
            assert list(reported) == [m.key for m in sc.metrics] + pg
            assert pg == list(PG_METRIC_NAMES), f"{name}/{controller}: the loop streams no PG diagnostics"
            assert all(m.source in r.metrics for m in sc.metrics)
        assert sc.main_metric in reported or any(k.endswith(sc.main_metric) for k in reported), (
            sc.main_metric,
            list(reported),
        )
        finite_somewhere = 0
        for k, v in reported.items():
            v = np.asarray(v)
            assert v.shape == (SEEDS,), (k, v.shape)
            # finite on every seed the guard let through; a flagged seed may have an undefined one
            # (the completion time of a mission that did not complete)
            assert np.all(np.isfinite(v) | (status != 0)), (name, controller, variant, k, v, status)
            finite_somewhere += bool(np.all(np.isfinite(v)))
        assert finite_somewhere >= len(reported) // 2, (name, controller, reported)
        json.dumps(sc.describe())


@pytest.mark.parametrize("name", scenarios.names())
def test_scenario_tables_are_consistent(name):
    """Cheap, no run: names, defaults, variants and the tuning defaults' paths exist."""
    sc = scenarios.get(name)
    assert sc.defaults and set(sc.defaults) <= set(sc.controller_names)
    for c in sc.controllers:
        assert c.name and c.label and callable(c.build)
    with pytest.raises(ValueError, match="controller"):
        sc.build("no-such-controller", steps=STEPS)
    with pytest.raises(ValueError, match="steps"):
        sc.build(steps=0)
    with pytest.raises(ValueError, match="variant"):
        sc.build(steps=STEPS, variant="no-such-variant")
    if sc.tuning is not None:
        ctrl = sc.tuning.controller or sc.defaults[0]
        _, params, _ = sc.build(ctrl, steps=STEPS, variant=sc.tuning.variant)
        for g in sc.tuning.gains:
            p = tuning.as_path(g)
            p = p[:-1] if p and p[-1] == tuning.SHARED else p
            tuning.get(params, p)  # ValueError naming the path if the default gains do not exist
