"""Hand-built situations shared by the planner tests."""

from __future__ import annotations

from espp_traffic.types import EgoState, ObstacleState


def cutting_in_obstacle(x_m: float = 10.0, y_m: float = 4.5) -> ObstacleState:
    """A sedan just ahead, moving into the ego's lane at 2 m/s and braking at 7 m/s^2."""
    return ObstacleState(
        vehicle_id="cutter",
        x_m=x_m,
        y_m=y_m,
        heading_rad=-0.066,
        speed_mps=30.0,
        accel_mps2=-7.0,
        length_m=4.8,
        width_m=1.6,
        lat_speed_mps=-2.0,
    )


def ego_at(t_s: float = 0.0, x_m: float = 0.0, y_m: float = 1.3, v: float = 30.0) -> EgoState:
    return EgoState(t_s=t_s, x_m=x_m, y_m=y_m, heading_rad=0.0, vx_mps=v)
