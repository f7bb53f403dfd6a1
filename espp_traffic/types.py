"""Plain data exchanged between the planner stack and whatever drives it.

All positions are in the planner's road frame (paper Sec. III): ``x`` along the
road in the direction of travel, ``y`` lateral, left positive, ``y = 0`` at the
right edge of the travel lanes (the paper's ``Y_l``); headings are radians,
counter-clockwise from the ``x`` axis. Positions refer to the vehicle's
geometric centre unless a name says otherwise.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class EgoState:
    """What the planner knows of the ego vehicle at time ``t_s``.

    ``x_m``, ``y_m`` are the centre of gravity (the bicycle model's reference
    point); ``vx_mps``/``vy_mps`` are body-frame velocities.
    """

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    steer_rad: float = 0.0
    ax_mps2: float = 0.0
    ay_mps2: float = 0.0

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)

    @property
    def sideslip_rad(self) -> float:
        """Body sideslip angle ``beta = atan2(vy, vx)`` (0 at standstill)."""
        if self.speed_mps < 1e-6:
            return 0.0
        return math.atan2(self.vy_mps, self.vx_mps)

    def world_velocity(self) -> tuple[float, float]:
        """The CG's velocity in the road frame, ``R(psi) (vx, vy)``, m/s.

        The one rotation from the body frame to the road frame: every closing
        speed, impact speed and SUMO speed of the ego is taken from it, so they
        all mean the same thing.
        """
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return self.vx_mps * c - self.vy_mps * s, self.vx_mps * s + self.vy_mps * c


@dataclass(frozen=True, slots=True)
class ObstacleState:
    """A perceived vehicle: geometric centre, heading, speed and size.

    ``accel_mps2`` is the longitudinal acceleration along the heading (negative
    when braking); ``lat_speed_mps`` is the lateral velocity in the road frame
    (positive to the left).
    """

    vehicle_id: str
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    accel_mps2: float
    length_m: float
    width_m: float
    lat_speed_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    @property
    def vx_mps(self) -> float:
        return self.speed_mps * math.cos(self.heading_rad)

    @property
    def vy_mps(self) -> float:
        return self.speed_mps * math.sin(self.heading_rad)


class Longitudinal(enum.Enum):
    """Longitudinal command modes understood by the vehicle model."""

    HOLD_SPEED = "hold_speed"  # drive/brake torque holds ``target_speed_mps``
    ACCEL = "accel"  # track ``accel_mps2`` (negative = brake), friction-limited
    FULL_BRAKE = "full_brake"  # maximum brake pressure, ABS active


@dataclass(frozen=True, slots=True)
class Command:
    """What a planner asks of the vehicle for one control period.

    ``steer_rad`` is the demanded front road-wheel angle; the steering actuator
    applies its angle and rate limits.
    """

    steer_rad: float
    longitudinal: Longitudinal = Longitudinal.HOLD_SPEED
    target_speed_mps: float | None = None
    accel_mps2: float = 0.0
