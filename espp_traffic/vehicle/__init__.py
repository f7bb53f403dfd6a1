"""Vehicle parameters and the sub-stepped single-track plant."""

from espp_traffic.vehicle.abs import AbsParams
from espp_traffic.vehicle.model import (
    PlantDiagnostics,
    PlantInput,
    PlantState,
    State,
    VehicleModel,
    derivatives,
    kinetic_energy_j,
)
from espp_traffic.vehicle.params import (
    VEHICLE_CLASSES,
    TyreParams,
    VehicleParams,
    vehicle_params,
)

__all__ = [
    "VEHICLE_CLASSES",
    "AbsParams",
    "PlantDiagnostics",
    "PlantInput",
    "PlantState",
    "State",
    "TyreParams",
    "VehicleModel",
    "VehicleParams",
    "derivatives",
    "kinetic_energy_j",
    "vehicle_params",
]
