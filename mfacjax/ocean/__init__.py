"""The ocean around the vehicle: NED current, sea-state waves, sensor noise (one key, one ocean)
and a repeatable position-dependent yaw moment."""

from mfacjax.ocean.current import Current, CurrentParams, CurrentState
from mfacjax.ocean.ocean import REFERENCE_OCEAN, FluidAtVehicle, Ocean, OceanInputs, OceanParams, OceanState
from mfacjax.ocean.sensors import SensorParams, Sensors
from mfacjax.ocean.waves import WaveKinematics, WaveParams, Waves, WaveState, jonswap_spectrum, pm_spectrum
from mfacjax.ocean.yaw_moment import YawMomentParams, bumps_along, yaw_moment, yaw_moment_params

__all__ = [
    "Current", "CurrentParams", "CurrentState", "FluidAtVehicle", "Ocean", "OceanInputs", "OceanParams",
    "OceanState", "REFERENCE_OCEAN", "SensorParams", "Sensors", "WaveKinematics", "WaveParams", "WaveState", "Waves",
    "YawMomentParams", "bumps_along", "jonswap_spectrum", "pm_spectrum", "yaw_moment", "yaw_moment_params",
]
