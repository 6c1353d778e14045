"""The ocean around the vehicle: NED current, sea-state waves and sensor noise (one key, one ocean)."""

from mfacjax.ocean.current import Current, CurrentParams, CurrentState
from mfacjax.ocean.ocean import REFERENCE_OCEAN, FluidAtVehicle, Ocean, OceanInputs, OceanParams, OceanState
from mfacjax.ocean.sensors import SensorParams, Sensors
from mfacjax.ocean.waves import WaveKinematics, WaveParams, Waves, WaveState, jonswap_spectrum, pm_spectrum

__all__ = [
    "Current", "CurrentParams", "CurrentState", "FluidAtVehicle", "Ocean", "OceanInputs", "OceanParams",
    "OceanState", "REFERENCE_OCEAN", "SensorParams", "Sensors", "WaveKinematics", "WaveParams", "WaveState", "Waves",
    "jonswap_spectrum", "pm_spectrum",
]
