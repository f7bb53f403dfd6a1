"""Vehicle parameters and the sub-stepped single-track plant."""

from espp_traffic.vehicle.params import (
    VEHICLE_CLASSES,
    TyreParams,
    VehicleParams,
    vehicle_params,
)

__all__ = ["VEHICLE_CLASSES", "TyreParams", "VehicleParams", "vehicle_params"]
