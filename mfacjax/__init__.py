"""mfacjax: differentiable, batched model-free adaptive control (MFAC) with extended state observers.

Components are pure ``init``/``step`` pairs over pytrees; see :mod:`mfacjax.sim` for how they are
composed, scanned over time, vmapped over seeds and repeated over trials.
"""

__version__ = "0.1.0"

from mfacjax import metrics
from mfacjax.controllers import MFAC, MFACParams, cfdl, ffdl, pfdl
from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.estimators import PGParams, projection_update
from mfacjax.observers import ESO, ieso, learn_feedforward, linear_eso
from mfacjax.plants import HouSwitched, PaperBenchmark, get_plant
from mfacjax.references import paper_reference
from mfacjax.sim import ClosedLoop, Rollout, Trials, rollout, run_trials, seed_keys, simulate

__all__ = [
    "ClosedLoop", "ESO", "Environment", "HouSwitched", "MFAC", "MFACParams", "PGParams", "PaperBenchmark",
    "Rollout", "Trials", "cfdl", "ffdl", "get_plant", "ieso", "learn_feedforward", "linear_eso", "metrics",
    "noise_std_from_snr", "paper_reference", "pfdl", "projection_update", "rollout", "run_trials",
    "seed_keys", "simulate",
]
