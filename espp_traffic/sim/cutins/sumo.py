"""The ``sumo`` cut-in: SUMO's sublane lane-change model makes the manoeuvre.

A lane change can start only at a SUMO step, so the trigger fires at the step
nearest the crossing of the trigger condition (the gap is off by at most half
a step of relative motion, ``|dv| * sumo_step_s / 2``). Then ``changeSublane``
moves the cutter by the lateral distance to the ego lane's centre with
lane-change mode 0 (TraCI requests ignore other drivers) and speed mode 0 (no
safe-speed, acceleration or deceleration limits), at most ``maxSpeedLat =
lat_speed_mps`` sideways (the vType, :mod:`espp_traffic.sim.traffic`). From the
crossing the cutter brakes at ``cutter_decel_mps2`` through ``setSpeed`` at
every step. Needs SUMO's sublane model (``lateral_resolution_m`` set).
"""

from __future__ import annotations

import math

from espp_traffic.cutin_severity import bumper_gap_m
from espp_traffic.sim.cutins.base import CutinContext, TriggeredCutin
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.world import CUTTER_ID, WorldError


class SumoCutin(TriggeredCutin):
    """SUMO's own sublane lane change, then emergency braking."""

    def __init__(self, ctx: CutinContext) -> None:
        super().__init__(ctx)
        self.t_brake_s: float | None = None
        self.v_brake0_mps = 0.0
        cfg = self.config
        dy = abs(cfg.ego_lane_y_m - cfg.cutter_lane_y_m)
        # a sinusoid of the same peak would take pi*dy/(2 v); allow three times that
        self.max_manoeuvre_s = 3.0 * math.pi * dy / (2.0 * cfg.scenario.lat_speed_mps) + 2.0

    def _boundary_check(self, t_s: float, ego: EgoState) -> None:
        h = 0.5 * self.config.step_s
        front = self.ctx.ego_front_x_m(ego)
        vx = ego.world_velocity()[0]
        c_ahead = self.condition(t_s + h, front + vx * h, vx)
        if c_ahead >= 0.0:
            o = self.cutter(t_s)
            v = self.ctx.connection.vehicle
            v.setSpeedMode(CUTTER_ID, 0)
            v.changeSublane(CUTTER_ID, self.config.ego_lane_y_m - o.y_m)
            self.begin(t_s, bumper_gap_m(front, o))
        else:
            self.check_timeout(t_s, ego)

    def after_sumo_step(self, t_s: float, ego: EgoState) -> None:
        if not self.started:
            self._boundary_check(t_s, ego)

    def at_control_step(self, t_s: float, ego: EgoState, *, first: bool) -> None:
        if first and not self.started:
            self._boundary_check(t_s, ego)
        self.record(t_s, ego)
        t0 = self.info.start_time_s
        if t0 is not None and not self.monitor.crossed and t_s - t0 > self.max_manoeuvre_s:
            raise WorldError(
                f"SUMO's lane-change model did not bring the cutter into the ego's lane "
                f"within {self.max_manoeuvre_s:.1f} s of the cut-in's start"
            )

    def on_cross(self, t_s: float, cutter: ObstacleState) -> None:
        self.t_brake_s = t_s
        self.v_brake0_mps = cutter.vx_mps

    def before_sumo_step(self, t_next_s: float) -> None:
        if self.t_brake_s is None:
            return
        a = self.config.scenario.cutter_decel_resolved_mps2
        v = max(0.0, self.v_brake0_mps - a * (t_next_s - self.t_brake_s))
        self.ctx.connection.vehicle.setSpeed(CUTTER_ID, v)
