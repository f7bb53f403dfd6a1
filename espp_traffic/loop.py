"""The closed loop of one run, shared by every :class:`~espp_traffic.world.World`.

Per control step ``k`` (``t = k T_s``, ``T_s = 10 ms``, paper Table II):

1. the world reports every vehicle in sensor range at ``t``;
2. the verdicts are checked at ``t``: oriented-box collision between the ego's
   body and every obstacle, leaving the pavement, standstill;
3. the planner computes a command from the ego state and the obstacles;
4. the plant integrates the period in sub-steps of at most 1 ms;
5. the world advances to ``t + T_s`` with the new ego state.

A run ends at a collision, at standstill (speed below
``standstill_speed_mps`` for ``standstill_hold_s`` after the cut-in started),
or at the time limit (``time_limit_s`` after the cut-in started). Every time
in the result row and the trace is measured from the cut-in's start (negative
before it), so runs with different lead-ins compare.

Metric definitions (``docs/results-schema.md`` has the full list):

* ``avg_curvature_1pm`` (paper's AC): mean of ``|d chi / d s|`` over control
  steps from the cut-in start to the end at speeds above 1 m/s, where
  ``chi = psi + beta`` is the course angle of the CG path.
* ``response_time_s`` (paper's RT): time from the cut-in start to the end of
  the planner's response, i.e. the collision or the standstill (the time limit
  when neither happens). The paper's clock starts some seconds before its cut-in,
  so its RT values are larger by that lead-in.
* ``min_ttc_s``: over the run, the smallest ``gap / closing speed`` to an obstacle
  ahead whose body overlaps the ego's laterally.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from espp_traffic.geometry import Box, body_box, distance, overlap
from espp_traffic.schema import RunSpec
from espp_traffic.types import Command, EgoState, ObstacleState
from espp_traffic.vehicle.params import VehicleParams
from espp_traffic.world import EGO_ID, World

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


class Plant(Protocol):
    t_s: float

    def advance(self, cmd: Command, period_s: float) -> None: ...

    def ego_state(self) -> EgoState: ...

    @property
    def diagnostics(self) -> Any: ...


class PlannerLike(Protocol):
    def step(self, t_s: float, ego: EgoState, obstacles: list[ObstacleState]) -> Command: ...

    @property
    def last_record(self) -> Any: ...


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """Timing and end conditions of the closed loop."""

    control_period_s: float = 0.01  # paper Table II, T_s
    standstill_speed_mps: float = 0.1
    standstill_hold_s: float = 0.3
    max_wait_for_cutin_s: float = 30.0

    def __post_init__(self) -> None:
        if not 1e-4 <= self.control_period_s <= 0.1:
            raise ValueError(
                f"control_period_s: {self.control_period_s} s is outside [0.0001, 0.1] s"
            )


@dataclass(slots=True)
class LoopOutcome:
    """Outcome columns of the result row, and the trace rows when asked for."""

    fields: dict[str, Any]
    trace_rows: list[tuple[Any, ...]] = field(default_factory=list)


def _role(vehicle_id: str) -> str:
    return "cutter" if vehicle_id == "cutter" else "traffic"


def _obstacle_box(o: ObstacleState) -> Box:
    return Box(o.x_m, o.y_m, o.heading_rad, o.length_m, o.width_m)


def _ttc(ego_box: Box, ego_vx: float, o: ObstacleState) -> float:
    """Gap over closing speed to an obstacle ahead that overlaps laterally."""
    if abs(o.y_m - ego_box.y_m) >= 0.5 * (o.width_m + ego_box.width_m):
        return math.inf
    gap = (o.x_m - 0.5 * o.length_m) - (ego_box.x_m + 0.5 * ego_box.length_m)
    closing = ego_vx - o.vx_mps
    if gap < 0.0 or closing <= 0.0:
        return math.inf
    return gap / closing


def _trigger_of(record: Any) -> bool:
    return bool(getattr(record, "triggered", False)) if record is not None else False


def run_closed_loop(
    world: World,
    planner: PlannerLike,
    plant: Plant,
    spec: RunSpec,
    ego_params: VehicleParams,
    *,
    config: LoopConfig | None = None,
    trace: bool = False,
) -> LoopOutcome:
    """Run one closed loop to its end and measure it (see the module docstring)."""
    cfg = config or LoopConfig()
    sc = spec.scenario
    road = world.road
    ts = cfg.control_period_s
    p = ego_params

    ego = plant.ego_state()
    k = 0
    t = 0.0
    step_ms: list[float] = []
    rows: list[tuple[Any, ...]] = []

    collision_with = ""
    collision_t: float | None = None
    impact_speed: float | None = None
    left_pavement = False
    end_reason = "time_limit"
    standstill_since: float | None = None
    trigger_t: float | None = None
    min_ttc = math.inf
    min_dist = math.inf
    max_steer = max_rate = max_heading = max_ay = max_beta = 0.0
    sat_steps = 0
    curv_sum = 0.0
    curv_n = 0
    prev_steer = ego.steer_rad
    prev_course: float | None = None

    while True:
        obstacles = world.obstacles(t)
        info = world.cutin()
        started = info.start_time_s is not None
        t0 = info.start_time_s if started else math.nan
        ego_box = body_box(ego.x_m, ego.y_m, ego.heading_rad, p.lf_m, p.lr_m, p.length_m, p.width_m)

        # --- verdicts at t ---------------------------------------------------
        for o in obstacles:
            ob = _obstacle_box(o)
            if overlap(ego_box, ob):
                collision_with = o.vehicle_id
                collision_t = t
                vx_e = ego.vx_mps * math.cos(ego.heading_rad) - ego.vy_mps * math.sin(
                    ego.heading_rad
                )
                vy_e = ego.vx_mps * math.sin(ego.heading_rad) + ego.vy_mps * math.cos(
                    ego.heading_rad
                )
                impact_speed = math.hypot(vx_e - o.vx_mps, vy_e - o.vy_mps)
                min_dist = 0.0
                break
            dx, dy = ob.x_m - ego_box.x_m, ob.y_m - ego_box.y_m
            reach = ob.circumradius_m + ego_box.circumradius_m
            if dx * dx + dy * dy < (reach + min_dist) ** 2:
                min_dist = min(min_dist, distance(ego_box, ob))
            if started:
                min_ttc = min(min_ttc, _ttc(ego_box, ego.vx_mps, o))
        ys = [c[1] for c in ego_box.corners()]
        if min(ys) < road.y_esl_m or max(ys) > road.y_upper_m:
            left_pavement = True

        if trace:
            rows.append(
                (
                    t,
                    "ego",
                    "ego",
                    ego_box.x_m,
                    ego_box.y_m,
                    ego.heading_rad,
                    ego.speed_mps,
                    p.length_m,
                    p.width_m,
                    ego.steer_rad,
                    ego.ay_mps2,
                )
            )
            for o in obstacles:
                rows.append(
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

        if collision_t is not None:
            end_reason = "collision"
            break
        if started:
            if ego.speed_mps < cfg.standstill_speed_mps:
                if standstill_since is None:
                    standstill_since = t
                if t - standstill_since >= cfg.standstill_hold_s - 1e-9:
                    end_reason = "standstill"
                    break
            else:
                standstill_since = None
            if t - t0 >= sc.time_limit_s - 1e-9:
                end_reason = "time_limit"
                break
        elif t >= cfg.max_wait_for_cutin_s:
            raise RuntimeError(f"no cut-in started within {cfg.max_wait_for_cutin_s:.0f} s")

        # --- plan, move ------------------------------------------------------
        c0 = time.perf_counter()
        cmd = planner.step(t, ego, obstacles)
        step_ms.append((time.perf_counter() - c0) * 1e3)
        if trigger_t is None and _trigger_of(planner.last_record):
            trigger_t = t
        plant.advance(cmd, ts)
        ego = plant.ego_state()
        k += 1
        t = k * ts
        world.advance(t, ego)

        # --- dynamics over the response (from the cut-in start) --------------
        if started:
            max_steer = max(max_steer, abs(ego.steer_rad))
            max_rate = max(max_rate, abs(ego.steer_rad - prev_steer) / ts)
            max_heading = max(max_heading, abs(ego.heading_rad))
            max_ay = max(max_ay, abs(ego.ay_mps2))
            max_beta = max(max_beta, abs(ego.sideslip_rad))
            if plant.diagnostics.tyre_saturated:
                sat_steps += 1
            if ego.speed_mps > 1.0:
                course = ego.heading_rad + ego.sideslip_rad
                if prev_course is not None:
                    curv_sum += abs(course - prev_course) / (ego.speed_mps * ts)
                    curv_n += 1
                prev_course = course
            else:
                prev_course = None
        prev_steer = ego.steer_rad

    info = world.cutin()
    t0 = info.start_time_s if info.start_time_s is not None else 0.0
    end_t = t
    stopped = end_reason == "standstill"
    in_shoulder = all(road.y_esl_m <= y <= road.y_lower_m for y in ys)
    step_arr = np.asarray(step_ms) if step_ms else np.zeros(1)

    def rel(x: float | None) -> float | None:
        return None if x is None else x - t0

    external = world.external_collisions()
    fields: dict[str, Any] = {
        "end_reason": end_reason,
        "collision": collision_t is not None,
        "collision_with": collision_with,
        "collision_time_s": rel(collision_t),
        "impact_speed_mps": impact_speed,
        # the world's own engine (SUMO): only collisions with the ego count
        "sumo_collision": (None if external is None else any(c.involves(EGO_ID) for c in external)),
        "safe_stop": stopped and collision_t is None and not left_pavement and in_shoulder,
        "stop_x_m": ego.x_m if stopped else None,
        "stop_y_m": ego.y_m if stopped else None,
        "left_pavement": left_pavement,
        "time_to_stop_s": rel(end_t) if stopped else None,
        "avg_curvature_1pm": curv_sum / curv_n if curv_n else 0.0,
        "response_time_s": rel(end_t),
        "espp_triggered": trigger_t is not None,
        "trigger_time_s": rel(trigger_t),
        "max_abs_steer_rad": max_steer,
        "max_abs_steer_rate_radps": max_rate,
        "max_abs_heading_rad": max_heading,
        "max_abs_lat_accel_mps2": max_ay,
        "max_abs_sideslip_rad": max_beta,
        "tyre_saturation_s": sat_steps * ts,
        "min_ttc_s": None if math.isinf(min_ttc) else min_ttc,
        "min_distance_m": None if math.isinf(min_dist) else min_dist,
        "cutin_gap_m": info.gap_at_cross_m,
        "cutin_ttc_s": info.ttc_at_cross_s,
        "cutin_peak_lat_speed_mps": info.peak_lat_speed_mps,
        "planner_step_p50_ms": float(np.percentile(step_arr, 50)),
        "planner_step_p99_ms": float(np.percentile(step_arr, 99)),
        "planner_step_max_ms": float(step_arr.max()),
        "sim_time_s": end_t,
    }
    if trace:  # trace times from the cut-in start, like every time in the row
        rows = [(r[0] - t0, *r[1:]) for r in rows]
    return LoopOutcome(fields, rows)
