"""Controllers: MFAC for any ``(Ly, Lu)`` window, and a discrete PID baseline; the contract every
SISO controller follows is :mod:`mfacjax.controllers.base`."""

from mfacjax.controllers.base import Controller, ControllerInputs, has_data_model

from mfacjax.controllers.limits import Limits, apply_limits, limits
from mfacjax.controllers.mfac import MFAC, MFACInputs, MFACOutputs, MFACParams, MFACState, cfdl, ffdl, pfdl
from mfacjax.controllers.mimo import (
    MIMOMFAC,
    MIMOInputs,
    MIMOOutputs,
    MIMOParams,
    MIMOState,
    mimo_cfdl,
    mimo_ffdl,
    mimo_pfdl,
)
from mfacjax.controllers.pid import PID, PIDOutputs, PIDParams, PIDState

__all__ = [
    "Controller",
    "ControllerInputs",
    "has_data_model",
    "Limits",
    "MFAC",
    "MFACInputs",
    "MFACOutputs",
    "MFACParams",
    "MFACState",
    "PID",
    "PIDOutputs",
    "PIDParams",
    "PIDState",
    "apply_limits",
    "cfdl",
    "ffdl",
    "limits",
    "pfdl",
    "MIMOInputs",
    "MIMOMFAC",
    "MIMOOutputs",
    "MIMOParams",
    "MIMOState",
    "mimo_cfdl",
    "mimo_ffdl",
    "mimo_pfdl",
]
