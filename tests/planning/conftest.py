"""Shared fixtures of the planner tests: the paper's road, the sedan, a blind-alley scene."""

from __future__ import annotations

import pytest

from espp_traffic.road import Road
from espp_traffic.vehicle.params import VehicleParams, vehicle_params


@pytest.fixture
def road() -> Road:
    return Road(lane_widths_m=(4.0, 4.0), shoulder_width_m=3.5)


@pytest.fixture
def sedan() -> VehicleParams:
    return vehicle_params("sedan")
