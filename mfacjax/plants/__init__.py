"""Plants, selectable by name with :func:`get_plant`."""

from mfacjax.plants.benchmarks import (
    HouSwitched,
    HouSwitchedState,
    PaperBenchmark,
    PaperBenchmarkState,
    PlantInputs,
)
from mfacjax.plants.mimo import CoupledParams, HouCoupled2x2, MIMOPlantInputs, MIMOPlantState, mimo_reference

PLANTS = {"paper": PaperBenchmark, "hou_switched": HouSwitched}


def get_plant(name: str):
    """Plant block by name: one of ``PLANTS``."""
    try:
        return PLANTS[name]()
    except KeyError:
        raise ValueError(f"plant must be one of {sorted(PLANTS)}, got {name!r}") from None


__all__ = [
    "HouSwitched",
    "HouSwitchedState",
    "PaperBenchmark",
    "PaperBenchmarkState",
    "PlantInputs",
    "PLANTS",
    "get_plant",
    "CoupledParams",
    "HouCoupled2x2",
    "MIMOPlantInputs",
    "MIMOPlantState",
    "mimo_reference",
]
