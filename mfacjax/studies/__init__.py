"""Studies: each runs a scenario (:mod:`mfacjax.scenarios`) and returns a
:class:`~mfacjax.studies.result.StudyResult` (``.save(dir)``, ``.table()``, ``.summary``) and
writes nothing itself: the command saves it (``StudyResult.save``), and
``StudyResult.load(dir)`` reads a saved one back (typed records for the studies that register
theirs: Monte Carlo, tuning, the Lv.2 mission, MIMO and the benchmark studies).

Siblings on one floor: :mod:`~mfacjax.studies.paper` (the benchmark scenarios, the observer
study), :mod:`~mfacjax.studies.mimo`, :mod:`~mfacjax.studies.lv2` (the AUV mission),
:mod:`~mfacjax.studies.montecarlo` (streamed seeds, worst case, replay) with
:mod:`~mfacjax.studies.sweeps`, :mod:`~mfacjax.studies.tune` and
:mod:`~mfacjax.studies.maneuvers` (one table of trials); :mod:`~mfacjax.studies.settings` holds
what the user changes (``--set``, ``--gains``) and the record of the params that ran. A
scenario's study options are typed per study kind (:mod:`mfacjax.scenarios.options`).

:func:`run` runs the study a scenario names (``Scenario.study``).
"""

from __future__ import annotations

from typing import Any

from mfacjax.studies.result import StudyResult
from mfacjax.studies.settings import GainsFile, Overrides, Setting


def _table() -> dict[str, Any]:
    from mfacjax.studies.lv2 import run_lv2
    from mfacjax.studies.mimo import run_mimo
    from mfacjax.studies.paper import run_observer, run_paper

    return {"siso": run_paper, "trials": run_observer, "multivariable": run_mimo, "mission": run_lv2}


def run(scenario: Any, **kw: Any) -> StudyResult:
    """Run the study of ``scenario`` (a :class:`~mfacjax.scenarios.Scenario` or a name) with
    ``kw`` (seeds, seed, steps, dtype, controllers, overrides, progress, …)."""
    from mfacjax import scenarios

    sc = scenarios.get(scenario)
    table = _table()
    if sc.study not in table:
        raise ValueError(f"scenario {sc.name!r}: study must be one of {tuple(table)}, got {sc.study!r}")
    return table[sc.study](sc, **kw)


__all__ = ["GainsFile", "Overrides", "Setting", "StudyResult", "run"]
