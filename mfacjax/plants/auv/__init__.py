"""6-DOF torpedo AUV (Fossen's form) with the REMUS 100 and T-SEA I presets.

``AUV(preset)`` is a Moore block: ``params(...)``, ``init(params, ...)``, ``output(params, state)``
and ``step(params, state, AUVInputs) -> (state, AUVOutput)``. Equations: :mod:`.vehicle`;
coefficient derivations: :mod:`.presets`; both restated in ``docs/vehicle.md``.
"""

from mfacjax.plants.auv.presets import PRESET_INFO, PRESETS, preset_values
from mfacjax.plants.auv.vehicle import (
    ACTUATORS,
    AUV,
    REFERENCE,
    AUVInputs,
    AUVOutput,
    AUVParams,
    AUVState,
    crossflow_integrals,
    lag_rate_exact,
    mass_matrix,
    safe_atan2,
    safe_norm,
)

__all__ = [
    "ACTUATORS", "AUV", "AUVInputs", "AUVOutput", "AUVParams", "AUVState", "PRESETS", "PRESET_INFO", "REFERENCE",
    "crossflow_integrals", "lag_rate_exact", "mass_matrix", "preset_values", "safe_atan2", "safe_norm",
]
