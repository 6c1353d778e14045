"""Controllers: MFAC for any ``(Ly, Lu)`` window."""

from mfacjax.controllers.mfac import (
    MFAC,
    MFACInputs,
    MFACOutputs,
    MFACParams,
    MFACState,
    cfdl,
    ffdl,
    pfdl,
)

__all__ = ["MFAC", "MFACInputs", "MFACOutputs", "MFACParams", "MFACState", "cfdl", "ffdl", "pfdl"]
