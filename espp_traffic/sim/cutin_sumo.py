"""The cut-in generators of the SUMO world: ``scripted`` and ``sumo``.

Both share the trigger and the severity bookkeeping
(:class:`~espp_traffic.world.CutinInfo`):

* **Trigger.** With ``trigger = "gap"`` the cut-in starts when the gap from the
  ego's front bumper to the cutter's rear bumper reaches ``gap_m`` (from below
  for a faster cutter that overtakes, from above for a slower one the ego
  closes on; at equal speeds, at the planned time ``cutin_lead_s``). With
  ``trigger = "ttc"`` it starts when ``gap / closing speed`` falls to
  ``trigger_ttc_s``. The condition is written as ``c(t) >= 0`` with ``c``
  continuous in time, so its crossing is found by linear interpolation between
  two evaluations.
* **Crossing.** The cutter crosses into the ego's lane when its near side
  (``y - width / 2``) reaches the ego lane's left edge, the convention of the
  plain-Python harness; the time is interpolated between control steps, and so
  are the gap and the closing speed that give ``gap_at_cross_m`` and
  ``ttc_at_cross_s`` (None when not closing).
* **Peak lateral speed** is the largest ``|lat_speed_mps|`` perceived at the
  control steps after the start.

``scripted``: the trigger is found between control steps (10 ms) by the
interpolation above, exactly on the requested gap at constant speeds; from
then on the cutter follows :class:`espp_traffic.cutin.CutinProfile` (braking
from the crossing, the paper's "steers into the ego's lane ... and brakes
fully") and is placed there with ``moveToXY`` at every SUMO step; perception
reads the profile itself.

``sumo``: SUMO's sublane lane-change model makes the manoeuvre. A lane change
can start only at a SUMO step, so the trigger fires at the step nearest the
crossing of ``c`` (the gap is off by at most half a step of relative motion,
``|dv| * sumo_step_s / 2``). Then ``changeSublane`` moves the cutter by the
lateral distance to the ego lane's centre with lane-change mode 0 (TraCI
requests ignore other drivers) and speed mode 0 (no safe-speed, acceleration
or deceleration limits), at most ``maxSpeedLat = lat_speed_mps`` sideways
(the vType, :mod:`espp_traffic.sim.traffic`). From the crossing the cutter
brakes at ``cutter_decel_mps2`` through ``setSpeed`` at every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from espp_traffic.cutin import CutinProfile
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.world import WorldError

if TYPE_CHECKING:
    from espp_traffic.sim.world import SumoWorld

CUTTER_ID = "cutter"


@dataclass(slots=True)
class _Sample:
    """What the crossing interpolation needs from one control step."""

    t_s: float
    near_side_m: float
    gap_m: float
    closing_mps: float


def _world_vx(ego: EgoState) -> float:
    return ego.vx_mps * math.cos(ego.heading_rad) - ego.vy_mps * math.sin(ego.heading_rad)


class _Generator:
    """Trigger, crossing and peak bookkeeping shared by both generators."""

    def __init__(self, world: SumoWorld) -> None:
        self.w = world
        sc = world.spec.scenario
        self.rel_speed_mps = sc.cutter_rel_speed_mps
        self.started = False
        self.t_start_s: float | None = None
        self._c_prev: tuple[float, float] | None = None  # (t_s, c)
        self._prev: _Sample | None = None
        self._crossed = False

    # -- the trigger condition c(t) >= 0 ------------------------------------
    def gap_m(self, ego_front_x_m: float, cutter: ObstacleState) -> float:
        return (cutter.x_m - 0.5 * cutter.length_m) - ego_front_x_m

    def condition(self, t_s: float, ego_front_x_m: float, ego_vx_mps: float) -> float:
        """``c(t)``: non-negative once the cut-in is due."""
        w = self.w
        cutter = w.perceive(CUTTER_ID, t_s)
        if cutter is None:
            raise WorldError("the cutter is not in the simulation near the ego")
        gap = self.gap_m(ego_front_x_m, cutter)
        if w.trigger == "ttc":
            assert w.trigger_ttc_s is not None  # checked by SumoWorld
            return w.trigger_ttc_s * (ego_vx_mps - cutter.vx_mps) - gap
        if self.rel_speed_mps > 0.0:
            return gap - w.gap_m
        if self.rel_speed_mps < 0.0:
            return w.gap_m - gap
        return t_s - w.cutin_lead_s

    def _check_timeout(self, t_s: float) -> None:
        w = self.w
        if not self.started and t_s > w.cutin_timeout_s:
            cutter = w.perceive(CUTTER_ID, t_s)
            have = (
                f"{self.gap_m(w.ego_front_x_m(w._ego), cutter):.1f} m"
                if cutter is not None and w._ego is not None
                else "unknown"
            )
            raise WorldError(
                f"no cut-in within {w.cutin_timeout_s:g} s of the takeover "
                f"(trigger {w.trigger!r}, wanted gap {w._planned_trigger_gap_m():.1f} m, "
                f"gap now {have})"
            )

    # -- severity bookkeeping ------------------------------------------------
    def _update_info(self, t_s: float, ego: EgoState) -> None:
        w = self.w
        if not self.started or self.t_start_s is None or t_s < self.t_start_s - 1e-9:
            return
        o = w.perceive(CUTTER_ID, t_s)
        if o is None:
            return
        info = w.cutin()
        info.peak_lat_speed_mps = max(info.peak_lat_speed_mps, abs(o.lat_speed_mps))
        sample = _Sample(
            t_s,
            o.y_m - 0.5 * o.width_m,
            self.gap_m(w.ego_front_x_m(ego), o),
            _world_vx(ego) - o.vx_mps,
        )
        edge = w.ego_lane_left_edge_m
        if not self._crossed and sample.near_side_m <= edge:
            prev = self._prev
            if prev is None or prev.near_side_m <= edge:
                f = 1.0
                prev = sample
            else:
                f = (prev.near_side_m - edge) / (prev.near_side_m - sample.near_side_m)
            t_cross = prev.t_s + f * (sample.t_s - prev.t_s)
            gap = prev.gap_m + f * (sample.gap_m - prev.gap_m)
            closing = prev.closing_mps + f * (sample.closing_mps - prev.closing_mps)
            info.cross_time_s = t_cross
            info.gap_at_cross_m = gap
            info.ttc_at_cross_s = gap / closing if closing > 0.0 and gap > 0.0 else None
            self._crossed = True
            self.on_cross(t_cross, o)
        self._prev = sample

    def _start(self, t_s: float, gap_m: float) -> None:
        self.started = True
        self.t_start_s = t_s
        self.w.trigger_gap_m = gap_m
        info = self.w.cutin()
        info.start_time_s = t_s
        info.peak_lat_speed_mps = 0.0

    # -- hooks ---------------------------------------------------------------
    def on_cross(self, t_s: float, cutter: ObstacleState) -> None:
        """Called once, when the cutter's near side crosses into the ego lane."""

    def exact_state(self, t_s: float) -> ObstacleState | None:
        """The cutter's exact state when the generator knows it (None: ask SUMO)."""
        return None

    def before_sumo_step(self, t_next_s: float) -> None:
        """Commands for the SUMO step that ends at ``t_next_s``."""

    def after_sumo_step(self, t_s: float, ego: EgoState) -> None:
        """SUMO has just reached ``t_s``."""

    def at_control_step(self, t_s: float, ego: EgoState, *, first: bool) -> None:
        """The loop's control step ``t_s`` (after any SUMO step at ``t_s``)."""


class ScriptedCutin(_Generator):
    """The exact, parameterised profile (:class:`~espp_traffic.cutin.CutinProfile`)."""

    def __init__(self, world: SumoWorld) -> None:
        super().__init__(world)
        self.profile: CutinProfile | None = None

    def at_control_step(self, t_s: float, ego: EgoState, *, first: bool) -> None:
        w = self.w
        if not self.started:
            front = w.ego_front_x_m(ego)
            vx = _world_vx(ego)
            c = self.condition(t_s, front, vx)
            if c >= -1e-9:
                if first or self._c_prev is None or self._c_prev[1] >= 0.0:
                    t_star = t_s
                else:
                    t0, c0 = self._c_prev
                    t_star = t0 + (t_s - t0) * (-c0) / (c - c0)
                self._trigger(t_star, front - vx * (t_s - t_star))
            else:
                self._c_prev = (t_s, c)
                self._check_timeout(t_s)
        self._update_info(t_s, ego)

    def _trigger(self, t_star: float, ego_front_x_m: float) -> None:
        w = self.w
        sc = w.spec.scenario
        o = w.perceive(CUTTER_ID, t_star)
        if o is None:
            raise WorldError("the cutter is not in the simulation near the ego")
        p = w.cutter_params
        self.profile = CutinProfile.build(
            x0_m=o.x_m,
            y0_m=o.y_m,
            y_target_m=w.ego_lane_y_m,
            speed0_mps=o.vx_mps,
            peak_lat_speed_mps=sc.lat_speed_mps,
            decel_mps2=sc.cutter_decel_resolved_mps2,
            width_m=p.width_m,
            y_lane_edge_m=w.ego_lane_left_edge_m,
        )
        self._start(t_star, self.gap_m(ego_front_x_m, o))
        from espp_traffic.sim.world import _libsumo

        _libsumo().vehicle.setSpeedMode(CUTTER_ID, 0)

    def exact_state(self, t_s: float) -> ObstacleState | None:
        if self.profile is None or self.t_start_s is None or t_s < self.t_start_s:
            return None
        x, y, psi, v, a, vy = self.profile.state(t_s - self.t_start_s)
        p = self.w.cutter_params
        return ObstacleState(CUTTER_ID, x, y, psi, v, a, p.length_m, p.width_m, lat_speed_mps=vy)

    def before_sumo_step(self, t_next_s: float) -> None:
        state = self.exact_state(t_next_s)
        if state is not None:
            self.w.push_cutter_pose(t_next_s, state)


class SumoCutin(_Generator):
    """SUMO's own sublane lane change, then emergency braking."""

    def __init__(self, world: SumoWorld) -> None:
        super().__init__(world)
        self.t_brake_s: float | None = None
        self.v_brake0_mps = 0.0
        sc = world.spec.scenario
        dy = abs(world.ego_lane_y_m - world.cutter_lane_y_m)
        # a sinusoid of the same peak would take pi*dy/(2 v); allow three times that
        self.max_manoeuvre_s = 3.0 * math.pi * dy / (2.0 * sc.lat_speed_mps) + 2.0

    def _boundary_check(self, t_s: float, ego: EgoState) -> None:
        w = self.w
        h = 0.5 * w.step_s
        front = w.ego_front_x_m(ego)
        vx = _world_vx(ego)
        c_ahead = self.condition(t_s + h, front + vx * h, vx)
        if c_ahead >= 0.0:
            from espp_traffic.sim.world import _libsumo

            ls = _libsumo()
            o = w.perceive(CUTTER_ID, t_s)
            assert o is not None  # condition() raised otherwise
            ls.vehicle.setSpeedMode(CUTTER_ID, 0)
            ls.vehicle.changeSublane(CUTTER_ID, w.ego_lane_y_m - o.y_m)
            self._start(t_s, self.gap_m(front, o))
        else:
            self._check_timeout(t_s)

    def after_sumo_step(self, t_s: float, ego: EgoState) -> None:
        if not self.started:
            self._boundary_check(t_s, ego)

    def at_control_step(self, t_s: float, ego: EgoState, *, first: bool) -> None:
        if first and not self.started:
            self._boundary_check(t_s, ego)
        self._update_info(t_s, ego)
        if (
            self.started
            and not self._crossed
            and self.t_start_s is not None
            and t_s - self.t_start_s > self.max_manoeuvre_s
        ):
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
        from espp_traffic.sim.world import _libsumo

        a = self.w.spec.scenario.cutter_decel_resolved_mps2
        v = max(0.0, self.v_brake0_mps - a * (t_next_s - self.t_brake_s))
        _libsumo().vehicle.setSpeed(CUTTER_ID, v)


def make_generator(world: SumoWorld) -> _Generator:
    """The generator named by ``world.spec.scenario.cutin``."""
    kind = world.spec.scenario.cutin
    if kind == "scripted":
        return ScriptedCutin(world)
    if kind == "sumo":
        return SumoCutin(world)
    raise ValueError(f"cutin: unknown generator {kind!r}; allowed: scripted, sumo")
