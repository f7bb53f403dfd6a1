"""The closed loop of one run, shared by every :class:`~espp_traffic.world.World`.

Per control step ``k`` (``t = k T_s``, ``T_s = 10 ms``, paper Table II):

1. the world reports every vehicle in sensor range at ``t``; the loop finds the
   first one whose oriented box overlaps the ego's body (the contact);
2. the end conditions are checked at ``t`` (:class:`EndConditions`): a contact,
   standstill, the time limit;
3. unless the run ends here, the planner computes a command from the ego state
   and the obstacles, the plant integrates the period in sub-steps of at most
   1 ms and the world advances to ``t + T_s`` with the new ego state;
4. the step (:class:`LoopStep`: what was seen at ``t`` and, unless it was the
   last, what the planner and the plant did) goes to every observer.

A run ends at a collision, at standstill (speed below
``standstill_speed_mps`` for ``standstill_hold_s`` after the cut-in started),
or at the time limit (``time_limit_s`` after the cut-in started). An exposure
run (``distance_km`` set: no staged cut-in) ends at a collision, at a
standstill, once the ego has driven ``distance_km`` along the road
(``distance``), or at its time cap, :data:`EXPOSURE_TIME_FACTOR` times the
distance at the scenario's ego speed (``time_limit``); ``time_limit_s`` is not
used there. Every time
in the result row and the trace is measured from the cut-in's start (negative
before it), so runs with different lead-ins compare.

Everything the row reports is measured by an observer (:class:`Observer`:
``update(step)`` at every step, ``fields()`` once at the end, giving columns of
:class:`~espp_traffic.schema.RunResult`); :func:`default_observers` lists them.
``docs/architecture.md`` ("Adding a metric") walks through adding one;
``docs/results-schema.md`` defines every column.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import operator
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from espp_traffic.cutin_severity import lane_intrusion_ttc, r157_formula_preventable
from espp_traffic.geometry import Box, body_box, distance, overlap
from espp_traffic.planning import CONTROL_PERIOD_S, Planner, StepRecord
from espp_traffic.road import Road
from espp_traffic.schema import EndReason, Outcome, RunSpec
from espp_traffic.types import Command, EgoState, ObstacleState
from espp_traffic.vehicle.params import VehicleParams
from espp_traffic.world import CUTTER_ID, EGO_ID, CutinInfo, World

TRACE_COLUMNS = (
    "t_s",
    "vehicle_id",
    "role",
    "x_m",
    "y_m",
    "heading_rad",
    "speed_mps",
    "length_m",
    "width_m",
    "steer_rad",
    "ay_mps2",
)


class Diagnostics(Protocol):
    """What the loop reads of the plant's diagnostics."""

    @property
    def tyre_saturated(self) -> bool: ...


class Plant(Protocol):
    """The ego vehicle's dynamics (:class:`espp_traffic.vehicle.model.VehicleModel`)."""

    @property
    def t_s(self) -> float: ...

    def advance(self, cmd: Command, period_s: float) -> None: ...

    def ego_state(self) -> EgoState: ...

    @property
    def diagnostics(self) -> Diagnostics: ...


#: an exposure run's time cap: this many times ``distance_km`` at ``ego_speed_mps``
EXPOSURE_TIME_FACTOR = 3.0


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """Timing and end conditions of the closed loop."""

    control_period_s: float = CONTROL_PERIOD_S  # paper Table II, T_s
    standstill_speed_mps: float = 0.1
    standstill_hold_s: float = 0.3
    max_wait_for_cutin_s: float = 30.0

    def __post_init__(self) -> None:
        if not 1e-4 <= self.control_period_s <= 0.1:
            raise ValueError(
                f"control_period_s: {self.control_period_s} s is outside [0.0001, 0.1] s"
            )


@dataclass(frozen=True, slots=True)
class Action:
    """What followed a control step: the planner's answer and where the plant took the ego.

    ``compute_ms`` is the wall time of ``planner.step``; ``ego_after`` the ego's
    state one period later (the next step's ``ego``).
    """

    command: Command
    record: StepRecord | None
    compute_ms: float
    ego_after: EgoState


@dataclass(frozen=True, slots=True)
class LoopStep:
    """One control step as the observers see it.

    ``ego``, ``ego_box`` (the ego's body), ``obstacles`` with their oriented boxes
    ``obstacle_boxes`` and ``cutin`` (a copy of the world's cut-in state) are taken
    at ``t_s``, before the planner runs.
    ``contact`` is the index in ``obstacles`` of the first vehicle whose box
    overlaps the ego's body (None: no contact). ``end_reason`` is set on the
    last step only; ``action`` is None on the last step only.
    """

    k: int
    t_s: float
    period_s: float
    ego: EgoState
    ego_box: Box
    obstacles: tuple[ObstacleState, ...]
    obstacle_boxes: tuple[Box, ...]
    contact: int | None
    cutin: CutinInfo
    end_reason: EndReason | None
    action: Action | None

    @property
    def cutin_started(self) -> bool:
        return self.cutin.start_time_s is not None

    @property
    def time_origin_s(self) -> float:
        """The cut-in's start (0 when it never started): the origin of every time in a row."""
        return self.cutin.start_time_s if self.cutin.start_time_s is not None else 0.0


class Observer(Protocol):
    """Measures a run: sees every step, then gives its columns of the result row."""

    def update(self, step: LoopStep) -> None: ...

    def fields(self) -> dict[str, Any]:
        """Columns of :class:`~espp_traffic.schema.RunResult` (name -> value)."""
        ...


@dataclass(slots=True)
class LoopOutcome:
    """Outcome columns of the result row, and the trace rows when asked for."""

    fields: dict[str, Any]
    trace_rows: list[tuple[Any, ...]] = field(default_factory=list)


def _role(vehicle_id: str) -> str:
    return "cutter" if vehicle_id == CUTTER_ID else "traffic"


def _ttc(ego_box: Box, ego_vx: float, o: ObstacleState) -> float:
    """Gap over closing speed to an obstacle ahead that overlaps laterally."""
    if abs(o.y_m - ego_box.y_m) >= 0.5 * (o.width_m + ego_box.width_m):
        return math.inf
    gap = (o.x_m - 0.5 * o.length_m) - (ego_box.x_m + 0.5 * ego_box.length_m)
    closing = ego_vx - o.vx_mps
    if gap < 0.0 or closing <= 0.0:
        return math.inf
    return gap / closing


class _LastStep:
    """Keeps the last step seen (the final one once the run has ended)."""

    _last: LoopStep | None

    def _final(self) -> LoopStep:
        if self._last is None:
            raise RuntimeError(f"{type(self).__name__}: fields() before any step")
        return self._last


# ---------------------------------------------------------------------------- end


class EndConditions:
    """When a run ends (checked at every step before the planner runs).

    In this order: a contact (``collision``); after the cut-in started, the
    speed below ``standstill_speed_mps`` for ``standstill_hold_s``
    (``standstill``) or ``time_limit_s`` elapsed (``time_limit``). A cut-in that
    has not started after ``max_wait_for_cutin_s`` is an error.
    """

    def __init__(
        self, config: LoopConfig, time_limit_s: float, distance_m: float | None = None
    ) -> None:
        self.config = config
        self.time_limit_s = time_limit_s
        self.distance_m = distance_m
        self._standstill_since: float | None = None
        self._x0_m: float | None = None

    @classmethod
    def for_scenario(cls, config: LoopConfig, spec: RunSpec) -> EndConditions:
        """The end conditions of ``spec``: an exposure run's distance and time cap, or
        the staged cut-in's time limit."""
        sc = spec.scenario
        if sc.distance_km is None:
            return cls(config, sc.time_limit_s)
        distance_m = 1000.0 * sc.distance_km
        return cls(config, EXPOSURE_TIME_FACTOR * distance_m / sc.ego_speed_mps, distance_m)

    def check(
        self, t_s: float, ego: EgoState, contact: int | None, cutin: CutinInfo
    ) -> EndReason | None:
        cfg = self.config
        if contact is not None:
            return "collision"
        if self.distance_m is not None:
            return self._check_exposure(t_s, ego)
        if cutin.start_time_s is not None:
            if self._standstill_held(t_s, ego):
                return "standstill"
            if t_s - cutin.start_time_s >= self.time_limit_s - 1e-9:
                return "time_limit"
        elif t_s >= cfg.max_wait_for_cutin_s:
            raise RuntimeError(f"no cut-in started within {cfg.max_wait_for_cutin_s:.0f} s")
        return None

    def _check_exposure(self, t_s: float, ego: EgoState) -> EndReason | None:
        """Standstill (at any time), the distance along the road, the time cap."""
        assert self.distance_m is not None  # the caller checked
        if self._x0_m is None:
            self._x0_m = ego.x_m
        if self._standstill_held(t_s, ego):
            return "standstill"
        if ego.x_m - self._x0_m >= self.distance_m - 1e-9:
            return "distance"
        if t_s >= self.time_limit_s - 1e-9:
            return "time_limit"
        return None

    def _standstill_held(self, t_s: float, ego: EgoState) -> bool:
        """The ego has been slower than ``standstill_speed_mps`` for ``standstill_hold_s``
        (the clock restarts whenever it is faster)."""
        cfg = self.config
        if ego.speed_mps >= cfg.standstill_speed_mps:
            self._standstill_since = None
            return False
        if self._standstill_since is None:
            self._standstill_since = t_s
        return t_s - self._standstill_since >= cfg.standstill_hold_s - 1e-9


# ---------------------------------------------------------------------- observers


def outcome_of(
    *,
    end_reason: EndReason | None,
    safe_stop: bool,
    left_pavement: bool,
    y_low_m: float,
    y_high_m: float,
    road: Road,
    margin_m: float,
) -> Outcome:
    """The run's outcome, one of the closed set :data:`espp_traffic.schema.OUTCOMES`.

    In this order (``docs/results-schema.md``, "Outcomes"): ``error``; ``collision``
    (the run ended at a contact); ``moving_at_time_limit`` (also the end of an exposure
    run's distance: the ego was still moving when the run ended); then, for a standstill
    whose body spans ``[y_low_m, y_high_m]`` laterally: ``safe_stop``;
    ``stopped_off_road`` (the body left the pavement during the run, reaches beyond
    it now, or stands closer than ``margin_m`` to the shoulder's outer edge);
    ``stopped_in_lane`` (wholly in the travel lanes, ``y >= 0``);
    ``stopped_straddling`` (across the lane edge ``y = 0``, or wholly on the shoulder
    but closer than ``margin_m`` to a vehicle).
    """
    if end_reason in (None, "error"):
        return "error"
    if end_reason == "collision":
        return "collision"
    if end_reason in ("time_limit", "distance"):
        return "moving_at_time_limit"
    if safe_stop:
        return "safe_stop"
    if left_pavement or y_low_m < road.y_esl_m + margin_m or y_high_m > road.y_upper_m:
        return "stopped_off_road"
    if y_low_m >= road.y_lower_m:
        return "stopped_in_lane"
    # across the lane edge, or wholly on the shoulder, clear of its edge and never off
    # the pavement yet not safe: then only the margin to a vehicle is left to fail
    return "stopped_straddling"


class Verdicts(_LastStep):
    """How the run ended: collision (with whom, when, how fast), pavement, safe stop,
    the clearances at the stop, and the run's ``outcome`` (:func:`outcome_of`).

    ``impact_speed_mps`` is the relative speed of the ego's CG (road frame) and
    the obstacle at the contact step; ``left_pavement`` is any corner of the
    ego's body beyond the shoulder's outer edge or the upper road edge at any
    step. At a standstill, ``stop_clearance_m`` is the smallest distance from the
    ego's body to any vehicle in sensor range (None when there is none) and
    ``stop_edge_clearance_m`` the distance from the body's lowest corner to the
    shoulder's outer edge (positive inside the pavement). A safe stop is a
    standstill without collision and without ever leaving the pavement, with the
    whole body on the shoulder and both clearances at least ``margin_m`` (the
    scenario's ``safe_stop_margin_m``; with the default 0 this is the body wholly
    in the shoulder, touching nothing).
    """

    def __init__(self, road: Road, margin_m: float = 0.0) -> None:
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise ValueError(f"margin_m: {margin_m} m must be a number >= 0")
        self.road = road
        self.margin_m = margin_m
        self._last = None
        self._left_pavement = False

    def update(self, step: LoopStep) -> None:
        self._last = step
        if not self._left_pavement:
            low, high = step.ego_box.y_extent()
            if low < self.road.y_esl_m or high > self.road.y_upper_m:
                self._left_pavement = True

    def fields(self) -> dict[str, Any]:
        last = self._final()
        road, ego, t0 = self.road, last.ego, last.time_origin_s
        collision_with = ""
        collision_t: float | None = None
        impact_speed: float | None = None
        if last.contact is not None:
            o = last.obstacles[last.contact]
            collision_with = o.vehicle_id
            collision_t = last.t_s - t0
            vx_e, vy_e = ego.world_velocity()
            impact_speed = math.hypot(vx_e - o.vx_mps, vy_e - o.vy_mps)
        stopped = last.end_reason == "standstill"
        low, high = last.ego_box.y_extent()
        clearance: float | None = None
        edge_clearance: float | None = None
        if stopped:
            dists = [distance(last.ego_box, b) for b in last.obstacle_boxes]
            clearance = min(dists) if dists else None
            edge_clearance = low - road.y_esl_m
        margin = self.margin_m
        in_shoulder = road.y_esl_m <= low and high <= road.y_lower_m
        safe = (
            stopped
            and collision_t is None
            and not self._left_pavement
            and in_shoulder
            and edge_clearance is not None
            and edge_clearance >= margin
            and (clearance is None or clearance >= margin)
        )
        outcome = outcome_of(
            end_reason=last.end_reason,
            safe_stop=safe,
            left_pavement=self._left_pavement,
            y_low_m=low,
            y_high_m=high,
            road=road,
            margin_m=margin,
        )
        return {
            "end_reason": last.end_reason,
            "outcome": outcome,
            "collision": collision_t is not None,
            "collision_with": collision_with,
            "collision_time_s": collision_t,
            "impact_speed_mps": impact_speed,
            "safe_stop": safe,
            "stop_x_m": ego.x_m if stopped else None,
            "stop_y_m": ego.y_m if stopped else None,
            "stop_clearance_m": clearance,
            "stop_edge_clearance_m": edge_clearance,
            "left_pavement": self._left_pavement,
            "time_to_stop_s": last.t_s - t0 if stopped else None,
            "sim_time_s": last.t_s,
        }


class EngineCollision:
    """``sumo_collision``: the world's own engine saw the ego collide (None: no engine)."""

    def __init__(self, world: World) -> None:
        self.world = world

    def update(self, step: LoopStep) -> None:
        return None

    def fields(self) -> dict[str, Any]:
        cols = self.world.external_collisions()
        return {"sumo_collision": None if cols is None else any(c.involves(EGO_ID) for c in cols)}


class Response(_LastStep):
    """The paper's response metrics: AC, RT, and the emergency trigger.

    * ``avg_curvature_1pm`` (paper's AC): mean of ``|d chi / d s|`` over control
      steps from the cut-in start to the end at speeds above 1 m/s, where
      ``chi = psi + beta`` is the course angle of the CG path.
    * ``response_time_s`` (paper's RT): time from the cut-in start to the end of
      the planner's response, i.e. the collision or the standstill (the time
      limit when neither happens). The paper's clock starts some seconds before
      its cut-in, so its RT values are larger by that lead-in.
    * ``espp_triggered``, ``trigger_time_s``: the first step whose planner record
      says ``triggered``.
    """

    def __init__(self) -> None:
        self._last = None
        self._trigger_t: float | None = None
        self._curv_sum = 0.0
        self._curv_n = 0
        self._prev_course: float | None = None

    def update(self, step: LoopStep) -> None:
        self._last = step
        act = step.action
        if act is None:
            return
        record = act.record
        if self._trigger_t is None and record is not None and record.triggered:
            self._trigger_t = step.t_s
        if step.cutin_started:
            ego = act.ego_after
            v = ego.speed_mps
            if v > 1.0:
                # EgoState.sideslip_rad with its speed test (v > 1 m/s passes it)
                course = ego.heading_rad + math.atan2(ego.vy_mps, ego.vx_mps)
                if self._prev_course is not None:
                    self._curv_sum += abs(course - self._prev_course) / (v * step.period_s)
                    self._curv_n += 1
                self._prev_course = course
            else:
                self._prev_course = None

    def fields(self) -> dict[str, Any]:
        last = self._final()
        t0 = last.time_origin_s
        return {
            "avg_curvature_1pm": self._curv_sum / self._curv_n if self._curv_n else 0.0,
            "response_time_s": last.t_s - t0,
            "espp_triggered": self._trigger_t is not None,
            "trigger_time_s": None if self._trigger_t is None else self._trigger_t - t0,
        }


class Dynamics:
    """Peaks of the ego's dynamics over the response (each period after the cut-in started).

    Sampled after the plant's period: steer, steer rate (change over the period),
    heading, lateral acceleration, combined acceleration ``hypot(a_x, a_y)`` (the
    tyre forces over the mass, body frame: how much of the friction circle
    ``mu g`` the ego used), sideslip; ``tyre_saturation_s`` is the time the plant
    reported a saturated tyre at the end of a period (its ``diagnostics.tyre_saturated``,
    or its own ``tyre_saturated`` property when it has one, the same flag without the
    rest of the diagnostics: :attr:`espp_traffic.vehicle.model.VehicleModel.tyre_saturated`).
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        # a plant with a ``tyre_saturated`` property of its own (VehicleModel) gives the
        # flag without building its whole diagnostics; any other plant its diagnostics'
        self._flag_only = isinstance(getattr(type(plant), "tyre_saturated", None), property)
        self._steer = self._rate = self._heading = self._ay = self._beta = 0.0
        self._a2 = 0.0  # the largest a_x^2 + a_y^2
        self._sat_steps = 0
        self._period_s = 0.0

    def update(self, step: LoopStep) -> None:
        act = step.action
        if act is None or not step.cutin_started:
            return
        ego, ts = act.ego_after, step.period_s
        self._period_s = ts
        self._steer = max(self._steer, abs(ego.steer_rad))
        self._rate = max(self._rate, abs(ego.steer_rad - step.ego.steer_rad) / ts)
        self._heading = max(self._heading, abs(ego.heading_rad))
        self._ay = max(self._ay, abs(ego.ay_mps2))
        self._a2 = max(self._a2, ego.ax_mps2 * ego.ax_mps2 + ego.ay_mps2 * ego.ay_mps2)
        self._beta = max(self._beta, abs(ego.sideslip_rad))
        plant: Any = self.plant  # the plant is at ego_after now
        if plant.tyre_saturated if self._flag_only else plant.diagnostics.tyre_saturated:
            self._sat_steps += 1

    def fields(self) -> dict[str, Any]:
        return {
            "max_abs_steer_rad": self._steer,
            "max_abs_steer_rate_radps": self._rate,
            "max_abs_heading_rad": self._heading,
            "max_abs_lat_accel_mps2": self._ay,
            "max_abs_combined_accel_mps2": math.sqrt(self._a2),
            "max_abs_sideslip_rad": self._beta,
            "tyre_saturation_s": self._sat_steps * self._period_s,
        }


class Proximity:
    """How close the ego came: ``min_distance_m`` (box to box) and ``min_ttc_s``.

    ``min_distance_m``: the smallest distance between the ego's body and any
    obstacle's box over the run (0 at a contact; obstacles after the contact's
    in that step's list are not looked at). ``min_ttc_s``: after the cut-in
    started, the smallest ``gap / closing speed`` to an obstacle ahead whose body
    overlaps the ego's laterally. The closing speed takes the ego's BODY-frame
    ``vx`` (not its road-frame velocity, :meth:`EgoState.world_velocity`), as
    the committed studies were computed; using the road frame changes rows.
    """

    def __init__(self) -> None:
        self._min_ttc = math.inf
        self._min_dist = math.inf

    def update(self, step: LoopStep) -> None:
        ego_box = step.ego_box
        if not step.obstacles:
            return
        ex, ey, er = ego_box.x_m, ego_box.y_m, ego_box.circumradius_m
        started, contact, boxes = step.cutin_started, step.contact, step.obstacle_boxes
        for i, o in enumerate(step.obstacles):
            if i == contact:
                self._min_dist = 0.0
                break
            ob = boxes[i]
            dx, dy = ob.x_m - ex, ob.y_m - ey
            reach = ob.circumradius_m + er
            if dx * dx + dy * dy < (reach + self._min_dist) ** 2:
                self._min_dist = min(self._min_dist, distance(ego_box, ob))
            if started:
                self._min_ttc = min(self._min_ttc, _ttc(ego_box, step.ego.vx_mps, o))

    def fields(self) -> dict[str, Any]:
        return {
            "min_ttc_s": None if math.isinf(self._min_ttc) else self._min_ttc,
            "min_distance_m": None if math.isinf(self._min_dist) else self._min_dist,
        }


class CutinSeverity:
    """The cut-in's own severity as the world measured it (``CutinInfo``), read at the end.

    Read from the world itself when the run's columns are gathered, after
    :class:`EngineCollision`: asking SUMO for its collisions can step it once more
    (to its next step boundary) and the severity includes that step.
    UN R157's formula columns compare the cut-in with an ego that drives on at
    its takeover speed, the first step's
    (:func:`espp_traffic.cutin_severity.lane_intrusion_ttc`).
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._takeover_vx_mps: float | None = None

    def update(self, step: LoopStep) -> None:
        if self._takeover_vx_mps is None:  # the unreacted ego of R157's formula
            self._takeover_vx_mps = step.ego.world_velocity()[0]

    def fields(self) -> dict[str, Any]:
        info = self.world.cutin()
        v0 = self._takeover_vx_mps
        intrusion = None if v0 is None else lane_intrusion_ttc(info, v0)
        ttc_i = None if intrusion is None else intrusion[1]
        v_rel_i = None if intrusion is None else intrusion[2]
        return {
            "cutin_gap_m": info.gap_at_cross_m,
            "cutin_ttc_s": info.ttc_at_cross_s,
            "cutin_peak_lat_speed_mps": info.peak_lat_speed_mps,
            # UN R157's cut-in formula, from the cut-in alone (espp_traffic.cutin_severity)
            "ttc_lane_intrusion_s": ttc_i,
            "v_rel_lane_intrusion_mps": v_rel_i,
            "r157_formula_preventable": r157_formula_preventable(ttc_i, v_rel_i),
        }


class ComputeCost:
    """Wall time of the planner's steps: median, 99th percentile, maximum (ms)."""

    def __init__(self) -> None:
        self._step_ms: list[float] = []

    def update(self, step: LoopStep) -> None:
        if step.action is not None:
            self._step_ms.append(step.action.compute_ms)

    def fields(self) -> dict[str, Any]:
        arr = np.asarray(self._step_ms) if self._step_ms else np.zeros(1)
        return {
            "planner_step_p50_ms": float(np.percentile(arr, 50)),
            "planner_step_p99_ms": float(np.percentile(arr, 99)),
            "planner_step_max_ms": float(arr.max()),
        }


class TraceRecorder(_LastStep):
    """The run's time series, one row per vehicle and step (``TRACE_COLUMNS``).

    Times are from the cut-in start, like every time in the row. Gives no
    columns; the rows are :meth:`rows`.
    """

    def __init__(self, ego_params: VehicleParams) -> None:
        self.ego_params = ego_params
        self._last = None
        self._rows: list[tuple[Any, ...]] = []

    def update(self, step: LoopStep) -> None:
        self._last = step
        p, ego, t = self.ego_params, step.ego, step.t_s
        box = step.ego_box
        self._rows.append(
            (
                t,
                EGO_ID,
                "ego",
                box.x_m,
                box.y_m,
                ego.heading_rad,
                ego.speed_mps,
                p.length_m,
                p.width_m,
                ego.steer_rad,
                ego.ay_mps2,
            )
        )
        for o in step.obstacles:
            self._rows.append(
                (
                    t,
                    o.vehicle_id,
                    _role(o.vehicle_id),
                    o.x_m,
                    o.y_m,
                    o.heading_rad,
                    o.speed_mps,
                    o.length_m,
                    o.width_m,
                    math.nan,
                    math.nan,
                )
            )

    def rows(self) -> list[tuple[Any, ...]]:
        t0 = self._final().time_origin_s
        return [(r[0] - t0, *r[1:]) for r in self._rows]

    def fields(self) -> dict[str, Any]:
        return {}


def default_observers(world: World, plant: Plant, spec: RunSpec | None = None) -> list[Observer]:
    """The observers behind every column of a run's outcome (not the trace).

    Their ``fields()`` are gathered in this order; :class:`CutinSeverity` must
    come after :class:`EngineCollision` (see there).
    """
    return [
        Verdicts(world.road, 0.0 if spec is None else spec.scenario.safe_stop_margin_m),
        EngineCollision(world),
        CutinSeverity(world),
        Response(),
        Dynamics(plant),
        Proximity(),
        ComputeCost(),
    ]


# --------------------------------------------------------------------------- loop


def _step_facts(
    ego: EgoState, obstacles: Sequence[ObstacleState], p: VehicleParams
) -> tuple[Box, tuple[Box, ...], int | None]:
    """The ego's body box, every obstacle's box, and the index of the first obstacle
    the ego overlaps."""
    ego_box = body_box(ego.x_m, ego.y_m, ego.heading_rad, p.lf_m, p.lr_m, p.length_m, p.width_m)
    if not obstacles:
        return ego_box, (), None
    boxes = tuple([Box(o.x_m, o.y_m, o.heading_rad, o.length_m, o.width_m) for o in obstacles])
    ex, ey, er = ego_box.x_m, ego_box.y_m, ego_box.circumradius_m
    for i, b in enumerate(boxes):
        dx, dy = b.x_m - ex, b.y_m - ey
        # overlap's own screen (the same operations), then its axis test
        if dx * dx + dy * dy > (er + b.circumradius_m) ** 2:
            continue
        if overlap(ego_box, b):
            return ego_box, boxes, i
    return ego_box, boxes, None


_CUTIN_VALUES = operator.attrgetter(*(f.name for f in dataclasses.fields(CutinInfo)))


class _CutinSnapshots:
    """``copy.copy(world.cutin())`` of every step, without a copy per step.

    The world fills its one :class:`CutinInfo` in place as the cut-in happens; each
    step keeps a copy of it as it was then. While its values stay the same the copy
    of the step before is handed out again (a step's ``cutin`` is read, never written).
    """

    def __init__(self) -> None:
        self._values: tuple[Any, ...] | None = None
        self._copy: CutinInfo | None = None

    def __call__(self, info: CutinInfo) -> CutinInfo:
        if type(info) is not CutinInfo:  # a world's own kind: copied as before
            return copy.copy(info)
        values = _CUTIN_VALUES(info)
        if self._copy is None or values != self._values:
            self._values = values
            self._copy = CutinInfo(*values)
        return self._copy


def run_closed_loop(
    world: World,
    planner: Planner,
    plant: Plant,
    spec: RunSpec,
    ego_params: VehicleParams,
    *,
    config: LoopConfig | None = None,
    trace: bool = False,
    observers: Sequence[Observer] = (),
) -> LoopOutcome:
    """Run one closed loop to its end and measure it (see the module docstring).

    ``observers`` are measured beside :func:`default_observers`; their columns
    join the outcome's (a column given twice is a ``ValueError``).
    """
    cfg = config or LoopConfig()
    ts = cfg.control_period_s
    ending = EndConditions.for_scenario(cfg, spec)
    recorder = TraceRecorder(ego_params) if trace else None
    watching: list[Observer] = [*default_observers(world, plant, spec), *observers]
    if recorder is not None:
        watching.append(recorder)

    snapshot = _CutinSnapshots()
    ego = plant.ego_state()
    k = 0
    while True:
        t = k * ts
        obstacles = tuple(world.obstacles(t))
        info = snapshot(world.cutin())
        ego_box, boxes, contact = _step_facts(ego, obstacles, ego_params)
        end = ending.check(t, ego, contact, info)
        action: Action | None = None
        if end is None:
            c0 = time.perf_counter()
            cmd = planner.step(t, ego, obstacles)
            compute_ms = (time.perf_counter() - c0) * 1e3
            plant.advance(cmd, ts)
            ego_after = plant.ego_state()
            world.advance((k + 1) * ts, ego_after)
            action = Action(cmd, planner.last_record, compute_ms, ego_after)
        step = LoopStep(k, t, ts, ego, ego_box, obstacles, boxes, contact, info, end, action)
        for observer in watching:
            observer.update(step)
        if action is None:
            break
        ego = action.ego_after
        k += 1

    fields: dict[str, Any] = {}
    for observer in watching:
        for name, value in observer.fields().items():
            if name in fields:
                raise ValueError(f"observers: column {name!r} is given by two observers")
            fields[name] = value
    return LoopOutcome(fields, recorder.rows() if recorder is not None else [])
