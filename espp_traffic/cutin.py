"""The scripted cut-in: an exact, parameterised lateral profile.

Shared by the plain-Python harness and the SUMO layer's ``scripted`` generator,
so both move the cutter along the same curve.

The cutter drives straight in its own lane at ``v0``; at the trigger it moves
laterally by ``dy`` with a sinusoidal lateral speed (the ALKS cut-in
convention: ASAM OSC-ALKS cut-in scenario 4.4, "max lateral velocity
0.5-3.0 m/s, sinusoidal lane change")::

    v_lat(t) = v_peak * sin(pi * t / T),   T = pi * |dy| / (2 * v_peak)

so that the integral over ``[0, T]`` is exactly ``dy``. It starts braking at
``decel`` when its body first crosses into the target lane (``brake_onset =
"intrusion"``, the paper's "steers into the ego's lane ... and brakes fully")
or at the trigger (``"start"``), and brakes to a standstill at that constant
deceleration. Its heading follows its velocity: ``atan2(v_lat, v_x)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True, slots=True)
class CutinProfile:
    """Exact kinematics of a scripted cut-in, relative to its trigger.

    Parameters
    ----------
    x0_m, y0_m
        Cutter's centre at the trigger (planner frame).
    dy_m
        Signed lateral displacement (negative: moving right, into a lower lane).
    speed0_mps
        Speed at the trigger.
    peak_lat_speed_mps
        Peak of the sinusoidal lateral speed.
    decel_mps2
        Constant braking deceleration (>= 0).
    brake_start_s
        Time after the trigger at which braking starts.
    """

    x0_m: float
    y0_m: float
    dy_m: float
    speed0_mps: float
    peak_lat_speed_mps: float
    decel_mps2: float
    brake_start_s: float

    def __post_init__(self) -> None:
        if self.peak_lat_speed_mps <= 0.0:
            raise ValueError(f"peak_lat_speed_mps: must be > 0, got {self.peak_lat_speed_mps}")
        if self.decel_mps2 < 0.0:
            raise ValueError(f"decel_mps2: must be >= 0, got {self.decel_mps2}")
        if self.speed0_mps < 0.0:
            raise ValueError(f"speed0_mps: must be >= 0, got {self.speed0_mps}")

    @classmethod
    def build(
        cls,
        *,
        x0_m: float,
        y0_m: float,
        y_target_m: float,
        speed0_mps: float,
        peak_lat_speed_mps: float,
        decel_mps2: float,
        width_m: float,
        y_lane_edge_m: float,
        brake_onset: Literal["intrusion", "start"] = "intrusion",
    ) -> CutinProfile:
        """Profile from the cutter's lane centre to ``y_target_m``.

        ``y_lane_edge_m`` is the boundary of the target lane that the cutter
        crosses; braking starts when the cutter's near side reaches it.
        """
        dy = y_target_m - y0_m
        probe = cls(x0_m, y0_m, dy, speed0_mps, peak_lat_speed_mps, decel_mps2, math.inf)
        t_brake = 0.0
        if brake_onset == "intrusion":
            # near side reaches the edge: centre at edge + half width on the far side
            y_cross = y_lane_edge_m - math.copysign(0.5 * width_m, dy)
            t_brake = probe.time_at_lateral(y_cross)
        return cls(x0_m, y0_m, dy, speed0_mps, peak_lat_speed_mps, decel_mps2, t_brake)

    @property
    def duration_s(self) -> float:
        """Duration ``T`` of the lateral manoeuvre."""
        return math.pi * abs(self.dy_m) / (2.0 * self.peak_lat_speed_mps)

    def lateral(self, t_s: float) -> tuple[float, float]:
        """Lateral position and lateral speed at ``t_s`` after the trigger."""
        T = self.duration_s
        if t_s <= 0.0 or T == 0.0:
            return self.y0_m, 0.0
        if t_s >= T:
            return self.y0_m + self.dy_m, 0.0
        sign = math.copysign(1.0, self.dy_m)
        w = math.pi / T
        v = sign * self.peak_lat_speed_mps * math.sin(w * t_s)
        y = self.y0_m + sign * self.peak_lat_speed_mps / w * (1.0 - math.cos(w * t_s))
        return y, v

    def time_at_lateral(self, y_m: float) -> float:
        """First time the centre reaches ``y_m`` (inf if it never does)."""
        frac = (y_m - self.y0_m) / self.dy_m if self.dy_m != 0.0 else math.inf
        if not 0.0 <= frac <= 1.0:
            return math.inf
        # y(t) - y0 = dy * (1 - cos(w t)) / 2
        return math.acos(1.0 - 2.0 * frac) * self.duration_s / math.pi

    @property
    def stop_time_s(self) -> float:
        """Time after the trigger at which the cutter stands still (inf if never)."""
        if self.decel_mps2 == 0.0:
            return math.inf
        return self.brake_start_s + self.speed0_mps / self.decel_mps2

    def longitudinal(self, t_s: float) -> tuple[float, float, float]:
        """Distance travelled since the trigger, speed and acceleration."""
        v0, a, tb = self.speed0_mps, self.decel_mps2, self.brake_start_s
        if t_s <= tb or a == 0.0:
            return v0 * t_s, v0, 0.0
        t_stop = tb + v0 / a
        if t_s >= t_stop:
            return v0 * tb + 0.5 * v0 * v0 / a, 0.0, 0.0
        tau = t_s - tb
        return v0 * tb + v0 * tau - 0.5 * a * tau * tau, v0 - a * tau, -a

    def state(self, t_s: float) -> tuple[float, float, float, float, float, float]:
        """``(x_m, y_m, heading_rad, speed_mps, accel_mps2, lat_speed_mps)`` at ``t_s``.

        ``speed_mps`` is the speed along the heading, ``accel_mps2`` the
        longitudinal acceleration (negative when braking).
        """
        s, vx, ax = self.longitudinal(t_s)
        y, vy = self.lateral(min(t_s, self.stop_time_s))
        if t_s >= self.stop_time_s:
            vy = 0.0  # a stopped cutter stays where it stopped, laterally too
        heading = math.atan2(vy, vx) if (vx > 0.0 or vy != 0.0) else 0.0
        return self.x0_m + s, y, heading, math.hypot(vx, vy), ax, vy
