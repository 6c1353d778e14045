"""mfacjax: differentiable, batched model-free adaptive control (MFAC) with extended state observers.

Blocks (plants, estimators, controllers, observers, environments) follow one protocol
(:mod:`mfacjax.base`); loops are wired from them (:mod:`mfacjax.loops`); drivers run any loop over
time, seeds and trials (:mod:`mfacjax.sim`); :mod:`mfacjax.tuning` tunes any parameter by path;
:mod:`mfacjax.scenarios` names missions, :mod:`mfacjax.studies` runs them,
:mod:`mfacjax.figures` draws them, :mod:`mfacjax.cli` is the ``mfacjax`` command.

The names below are imported on first use (so that ``mfacjax --help`` does not load JAX).
"""

from __future__ import annotations

import importlib
from typing import Any

from mfacjax import _xla_flags
from mfacjax._version import __version__

# Before any JAX import of the package: XLA reads XLA_FLAGS once, when its backend starts.
_xla_flags.apply()

#: public name → the module that defines it
_EXPORTS = {
    "metrics": None,
    "explore": None,
    "design": None,
    "Status": "mfacjax.base",
    **{n: "mfacjax.controllers" for n in ("MFAC", "PID", "MFACParams", "cfdl", "ffdl", "pfdl")},
    **{n: "mfacjax.environment" for n in ("Environment", "noise_std_from_snr")},
    **{n: "mfacjax.estimators" for n in ("PGParams", "projection_update")},
    **{n: "mfacjax.loops" for n in ("Guard", "LostTracking", "Metrics", "SISOLoop", "siso")},
    **{n: "mfacjax.observers" for n in ("ESO", "cfdl_model_eso", "gao_eso", "ieso", "learn_feedforward", "linear_eso")},
    **{n: "mfacjax.plants" for n in ("HouSwitched", "PaperBenchmark", "get_plant")},
    "paper_reference": "mfacjax.references",
    **{
        n: "mfacjax.sim"
        for n in ("METRICS_ONLY", "Result", "SaveAt", "Trials", "rollout", "run_trials", "seed_keys", "simulate")
    },
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = _EXPORTS[name]
        value = (
            importlib.import_module(f"mfacjax.{name}")
            if module is None
            else getattr(importlib.import_module(module), name)
        )
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mfacjax' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = ["__version__", *sorted(_EXPORTS)]
