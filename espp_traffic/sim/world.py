"""The SUMO co-simulation world: traffic, the cut-in and the ego's pose, via libsumo.

:class:`SumoWorld` implements :class:`espp_traffic.world.World` for the closed
loop (:mod:`espp_traffic.loop`). ``docs/sumo.md`` describes the time model and
the measured costs; in short:

* **Before the takeover** SUMO drives everything. Background flows fill the
  road (a warm-up long enough for them to reach past the ego's sensor range),
  the ego (id ``ego``) is inserted in its travel lane at the scenario's speed,
  the cutter (id ``cutter``) in the lane to its left, placed so that, at
  constant speeds, its rear is ``gap`` ahead of the ego's front
  ``cutin_lead_s`` after the takeover (as in the plain-Python harness). Both
  hold their speed (``setSpeed``, lane changes off). The takeover is
  ``takeover_time_s`` after the ego's insertion, or once it has covered
  ``takeover_distance_m``; it is ``t_s = 0``.
* **After the takeover** the loop calls :meth:`SumoWorld.advance` every control
  period (10 ms). At every SUMO step boundary (``sumo_step_s``, a whole
  multiple of the control period) the ego's pose from the vehicle model is
  pushed with ``moveToXY`` (keepRoute 6: exact position, lane permissions
  ignored so the ego may enter the shoulder; TraCI ``vehicle.moveToXY``) and its
  speed with ``setSpeed``, then SUMO steps, so the traffic behind reacts.
* **Perception** (:meth:`SumoWorld.obstacles`): every vehicle whose centre lies
  within ``sensor_range_m`` of the ego's CG. Between SUMO steps the scripted
  cutter comes from its exact :class:`~espp_traffic.cutin.CutinProfile`; other
  vehicles are extrapolated from their last longitudinal speed and
  acceleration and lateral speed.
* **Cut-in** (:mod:`espp_traffic.sim.cutin_sumo`): triggered when the cutter's
  rear reaches ``gap`` ahead of the ego's front (or, as an option, when the
  time-to-collision falls to ``trigger_ttc_s``), then either the scripted
  profile (``cutin = "scripted"``) or SUMO's sublane lane-change model
  (``cutin = "sumo"``) moves it.

Any libsumo exception becomes a :class:`~espp_traffic.world.WorldError`.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from espp_traffic.geometry import body_box
from espp_traffic.schema import RunSpec
from espp_traffic.sim import cutin_sumo
from espp_traffic.sim.convert import (
    cg_to_sumo,
    planner_to_sumo,
    sumo_to_cg,
    sumo_to_planner,
)
from espp_traffic.sim.network import network_path, read_network, road_from_layout
from espp_traffic.sim.traffic import (
    CUTTER_TYPE,
    EGO_TYPE,
    ROUTE_ID,
    TrafficParams,
    write_route_file,
)
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.vehicle.params import vehicle_params
from espp_traffic.world import CutinInfo, ExternalCollision, WorldError

EGO_ID = "ego"
CUTTER_ID = "cutter"
# moveToXY keepRoute bits: 2 = exact x/y (may leave the lanes), 4 = ignore lane
# permissions (the shoulder forbids passenger cars); TraCI vehicle.moveToXY
KEEP_ROUTE_FREE_ANY_LANE = 2 | 4
_EPS = 1e-9

_active: SumoWorld | None = None  # libsumo is one simulation per process


def _libsumo():  # imported lazily: only this package touches libsumo
    import libsumo

    return libsumo


def _sumo_errors() -> tuple[type[BaseException], ...]:
    ls = _libsumo()
    return (ls.TraCIException, ls.FatalTraCIError)


@dataclass(frozen=True, slots=True)
class _Seen:
    """A vehicle as SUMO last reported it, in the planner frame (geometric centre)."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float  # longitudinal (along the road)
    accel_mps2: float
    lat_speed_mps: float
    length_m: float
    width_m: float

    def at(self, t_s: float) -> tuple[float, float, float, float]:
        """Extrapolated ``(x, y, longitudinal speed, lateral speed)`` at ``t_s``.

        Constant acceleration along the road, stopping at zero speed; constant
        lateral speed.
        """
        dt = t_s - self.t_s
        v, a = self.speed_mps, self.accel_mps2
        if a < 0.0 and v + a * dt < 0.0:
            s = -0.5 * v * v / a
            v_new = 0.0
        else:
            s = v * dt + 0.5 * a * dt * dt
            v_new = v + a * dt
        return self.x_m + s, self.y_m + self.lat_speed_mps * dt, v_new, self.lat_speed_mps


class SumoWorld:
    """:class:`~espp_traffic.world.World` of a freeway in SUMO (see the module docstring).

    Parameters
    ----------
    spec
        The run. Used: ``seed`` and the scenario's ``network``,
        ``shoulder_width_m``, ``cutin``, ``ego_speed_mps``,
        ``cutter_rel_speed_mps``, ``gap_m`` (None = one cutter body length),
        ``lat_speed_mps``, ``cutter_decel_mps2``, ``traffic_vph``, ``vehicle``,
        ``cutter_vehicle``, ``sensor_range_m``, ``sumo_step_s``.
    control_period_s
        The loop's control period; ``sumo_step_s`` must be a whole multiple.
    fcd_file
        Write SUMO's floating-car data (every vehicle, every step) there.
    takeover_time_s, takeover_distance_m
        The takeover comes ``takeover_time_s`` after the ego's insertion, or,
        when ``takeover_distance_m`` is given, once the ego has driven that far.
    cutin_lead_s
        Nominal time from the takeover to the cut-in's trigger (the harness's
        ``lead_in_s``).
    trigger, trigger_ttc_s
        ``"gap"``: the cut-in starts when the cutter's rear is ``gap_m`` ahead
        of the ego's front. ``"ttc"``: when ``gap / closing speed`` falls to
        ``trigger_ttc_s`` (needs a slower cutter, ``cutter_rel_speed_mps < 0``).
    cutin_timeout_s
        No cut-in by this time after the takeover is a :class:`WorldError`.
    lateral_resolution_m
        SUMO's ``--lateral-resolution`` (sublane model); None switches the
        sublane model off (then only the scripted cut-in is available).
    ego_start_x_m
        Where the ego's front is inserted (planner ``x``).
    ego_lane
        The ego's travel lane (0 = rightmost); the cutter comes from the lane
        to its left.
    traffic
        Driver parameters of the background traffic.
    sumo_args
        Extra command-line options for SUMO.
    """

    def __init__(
        self,
        spec: RunSpec,
        *,
        control_period_s: float = 0.01,
        fcd_file: str | Path | None = None,
        takeover_time_s: float = 1.0,
        takeover_distance_m: float | None = None,
        cutin_lead_s: float = 1.0,
        trigger: Literal["gap", "ttc"] = "gap",
        trigger_ttc_s: float | None = None,
        cutin_timeout_s: float = 20.0,
        lateral_resolution_m: float | None = 0.8,
        ego_start_x_m: float = 600.0,
        ego_lane: int = 0,
        traffic: TrafficParams | None = None,
        sumo_args: tuple[str, ...] = (),
    ) -> None:
        sc = spec.scenario
        self.spec = spec
        if not 1e-4 <= control_period_s <= 0.1:
            raise ValueError(f"control_period_s: {control_period_s} s is outside [0.0001, 0.1] s")
        ratio = sc.sumo_step_s / control_period_s
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"sumo_step_s: {sc.sumo_step_s} s must be a whole multiple of the control "
                f"period {control_period_s} s"
            )
        if not 0.0 <= takeover_time_s <= 60.0:
            raise ValueError(f"takeover_time_s: {takeover_time_s} s is outside [0, 60] s")
        if takeover_distance_m is not None and not 0.0 <= takeover_distance_m <= 2000.0:
            raise ValueError(f"takeover_distance_m: {takeover_distance_m} m is outside [0, 2000] m")
        if not 0.0 <= cutin_lead_s <= 30.0:
            raise ValueError(f"cutin_lead_s: {cutin_lead_s} s is outside [0, 30] s")
        if trigger not in ("gap", "ttc"):
            raise ValueError(f"trigger: {trigger!r} is not one of 'gap', 'ttc'")
        if trigger == "ttc":
            if trigger_ttc_s is None or not 0.1 <= trigger_ttc_s <= 30.0:
                raise ValueError(f"trigger_ttc_s: {trigger_ttc_s} must lie in [0.1, 30] s")
            if sc.cutter_rel_speed_mps >= 0.0:
                raise ValueError(
                    "trigger: 'ttc' needs a cutter slower than the ego (cutter_rel_speed_mps < 0)"
                )
        if not cutin_lead_s < cutin_timeout_s <= 120.0:
            raise ValueError(
                f"cutin_timeout_s: {cutin_timeout_s} s must lie in (cutin_lead_s, 120] s"
            )
        if lateral_resolution_m is not None and not 0.05 <= lateral_resolution_m <= 4.0:
            raise ValueError(
                f"lateral_resolution_m: {lateral_resolution_m} m is outside [0.05, 4] m"
            )
        if sc.cutin == "sumo" and lateral_resolution_m is None:
            raise ValueError("lateral_resolution_m: the 'sumo' cut-in needs the sublane model")
        if sc.ego_speed_mps + sc.cutter_rel_speed_mps <= 0.0:
            raise ValueError(
                "cutter_rel_speed_mps: the cutter's speed "
                f"{sc.ego_speed_mps} + {sc.cutter_rel_speed_mps} m/s must be positive"
            )

        try:
            self.net_file = network_path(sc.network, sc.shoulder_width_m)
            self.layout = read_network(self.net_file)
        except (OSError, RuntimeError) as exc:
            raise WorldError(f"network {sc.network!r}: {exc}") from exc
        except Exception as exc:  # ElementTree.ParseError and friends
            if isinstance(exc, ValueError):
                raise
            raise WorldError(f"network {sc.network!r}: {exc}") from exc
        self.road, self.frame = road_from_layout(self.layout)
        if not 0 <= ego_lane < self.road.n_lanes - 1:
            raise ValueError(
                f"ego_lane: {ego_lane} must leave a lane to its left (0..{self.road.n_lanes - 2})"
            )
        if not 50.0 <= ego_start_x_m <= self.road.x_end_m - 500.0:
            raise ValueError(
                f"ego_start_x_m: {ego_start_x_m} m is outside [50, {self.road.x_end_m - 500.0}] m"
            )
        self.ego_params = vehicle_params(sc.vehicle)
        self.cutter_params = vehicle_params(sc.cutter_vehicle)
        self.gap_m = sc.gap_m if sc.gap_m is not None else self.cutter_params.length_m
        self.control_period_s = control_period_s
        self.step_s = sc.sumo_step_s
        self.fcd_file = Path(fcd_file) if fcd_file is not None else None
        self.takeover_time_s = takeover_time_s
        self.takeover_distance_m = takeover_distance_m
        self.cutin_lead_s = cutin_lead_s
        self.trigger = trigger
        self.trigger_ttc_s = trigger_ttc_s
        self.cutin_timeout_s = cutin_timeout_s
        self.lateral_resolution_m = lateral_resolution_m
        self.ego_start_x_m = ego_start_x_m
        self.ego_lane = ego_lane
        self.traffic = traffic or TrafficParams()
        self.sumo_args = tuple(sumo_args)

        self._ego_sumo_lane = self.layout.travel_lanes[ego_lane].index
        self._cutter_sumo_lane = self.layout.travel_lanes[ego_lane + 1].index
        edges = self.road.lane_edges_m
        self.ego_lane_y_m = self.road.lane_centres_m[ego_lane]
        self.cutter_lane_y_m = self.road.lane_centres_m[ego_lane + 1]
        self.ego_lane_left_edge_m = edges[ego_lane + 1]

        self._tmp: Path | None = None
        self._running = False
        self._closed = False
        self._tau0 = 0.0  # SUMO time at the takeover
        self._t_sumo = 0.0  # t_s of SUMO's current state
        self._t_ctrl = 0.0  # t_s of the last control step seen
        self._seen: dict[str, _Seen] = {}
        self._sizes: dict[str, tuple[float, float]] = {}
        self._ego: EgoState | None = None
        self._info = CutinInfo(cutter_id=CUTTER_ID)
        self._collisions: list[ExternalCollision] = []
        self._collision_keys: set[tuple[str, str]] = set()
        self._cutin = cutin_sumo.make_generator(self)
        self.trigger_gap_m: float | None = None  # measured gap at the trigger

    # ------------------------------------------------------------------ helpers
    def _guarded(self, what: str, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except _sumo_errors() as exc:
            raise WorldError(f"SUMO failed while {what}: {exc}") from exc

    def sumo_command(self) -> list[str]:
        """The SUMO command line of this run (the route file path once started)."""
        cmd = [
            "sumo",
            "-n",
            str(self.net_file),
            "--step-length",
            f"{self.step_s:.6g}",
            "--seed",
            str(self.spec.seed),
            "--collision.action",
            "warn",
            "--collision.mingap-factor",
            "0",
            "--time-to-teleport",
            "-1",
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--duration-log.disable",
            "true",
            # try every pending vehicle, so a queue of flow vehicles at the road's
            # start (saturated entry) cannot hold back the ego's insertion mid-road
            "--eager-insert",
            "true",
        ]
        if self.lateral_resolution_m is not None:
            cmd += ["--lateral-resolution", f"{self.lateral_resolution_m:.6g}"]
        if self._tmp is not None:
            cmd += ["-r", str(self._tmp / "run.rou.xml")]
        if self.fcd_file is not None:
            cmd += ["--fcd-output", str(self.fcd_file)]
        return cmd + list(self.sumo_args)

    def ego_front_x_m(self, ego: EgoState) -> float:
        """Planner ``x`` of the ego's front bumper (from its CG state)."""
        p = self.ego_params
        b = body_box(ego.x_m, ego.y_m, ego.heading_rad, p.lf_m, p.lr_m, p.length_m, p.width_m)
        return b.x_m + 0.5 * p.length_m * math.cos(ego.heading_rad)

    def _read(self, vid: str) -> _Seen:
        ls = _libsumo()
        v = ls.vehicle
        if vid not in self._sizes:
            self._sizes[vid] = (v.getLength(vid), v.getWidth(vid))
        length, width = self._sizes[vid]
        xs, ys = v.getPosition(vid)
        x, y, heading = sumo_to_planner(self.frame, xs, ys, v.getAngle(vid), length)
        return _Seen(
            self._t_sumo,
            x,
            y,
            heading,
            v.getSpeed(vid),
            v.getAcceleration(vid),
            v.getLateralSpeed(vid),
            length,
            width,
        )

    def _refresh(self) -> None:
        """Read every vehicle near the ego after a SUMO step."""
        ls = _libsumo()
        ego = self._ego
        reach = self.spec.scenario.sensor_range_m + 60.0
        seen: dict[str, _Seen] = {}
        for vid in ls.vehicle.getIDList():
            if vid == EGO_ID:
                continue
            if ego is not None and vid != CUTTER_ID:
                xs, ys = ls.vehicle.getPosition(vid)
                xp, yp = self.frame.to_planner(xs, ys)
                if math.hypot(xp - ego.x_m, yp - ego.y_m) > reach:
                    continue
            seen[vid] = self._read(vid)
        self._seen = seen
        for gone in ls.simulation.getArrivedIDList():
            self._sizes.pop(gone, None)

    def _record_collisions(self) -> None:
        ls = _libsumo()
        for c in ls.simulation.getCollisions():
            key = (c.collider, c.victim)
            if key in self._collision_keys:
                continue
            self._collision_keys.add(key)
            self._collisions.append(
                ExternalCollision(c.collider, c.victim, c.type, self._t_sumo, c.lane)
            )

    def _sumo_step(self) -> None:
        ls = _libsumo()
        ls.simulationStep()
        self._t_sumo = ls.simulation.getTime() - self._tau0

    def seen(self, vid: str) -> _Seen | None:
        """SUMO's last report of a vehicle near the ego (None if absent)."""
        return self._seen.get(vid)

    def ego_as_seen_by_sumo(self) -> EgoState:
        """The ego's state as SUMO holds it now (CG, planner frame)."""
        ls = _libsumo()
        v = ls.vehicle
        p = self.ego_params

        def read() -> EgoState:
            xs, ys = v.getPosition(EGO_ID)
            x, y, h = sumo_to_cg(self.frame, xs, ys, v.getAngle(EGO_ID), p.lf_m, p.lr_m, p.length_m)
            return EgoState(
                t_s=self._t_sumo,
                x_m=x,
                y_m=y,
                heading_rad=h,
                vx_mps=v.getSpeed(EGO_ID),
                ax_mps2=v.getAcceleration(EGO_ID),
            )

        return self._guarded("reading the ego", read)

    # ------------------------------------------------------------------ World
    def start(self) -> EgoState:
        """Start SUMO, fill the road, insert ego and cutter, drive to the takeover."""
        global _active
        if self._closed:
            raise WorldError("SumoWorld: start() after close()")
        if self._running:
            raise WorldError("SumoWorld: start() called twice")
        ls = _libsumo()
        if _active is not None and _active is not self:
            _active.close()
        if ls.simulation.isLoaded():
            ls.close()
        self._tmp = Path(tempfile.mkdtemp(prefix="espp-sumo-"))
        sc = self.spec.scenario
        try:
            write_route_file(
                self._tmp / "run.rou.xml",
                edge_id=self.layout.edge_id,
                travel_lanes=tuple(lane.index for lane in self.layout.travel_lanes),
                ego=self.ego_params,
                cutter=self.cutter_params,
                traffic=self.traffic,
                traffic_vph=sc.traffic_vph,
                ego_speed_mps=sc.ego_speed_mps,
                lane_speed_mps=self.layout.travel_lanes[self.ego_lane].speed_mps,
                lat_speed_mps=sc.lat_speed_mps,
                cutter_dy_m=self.ego_lane_y_m - self.cutter_lane_y_m,
            )
            try:
                ls.start(self.sumo_command())
            except _sumo_errors() as exc:
                if ls.simulation.isLoaded():
                    ls.close()
                raise WorldError(f"SUMO failed to start: {exc}") from exc
            self._running = True
            _active = self
            return self._guarded("preparing the run", self._prepare)
        except BaseException:
            self.close()
            raise

    def _warmup_s(self) -> float:
        sc = self.spec.scenario
        if sc.traffic_vph <= 0.0:
            return 0.0
        v = max(5.0, self.traffic.speed_ratio_mean * sc.ego_speed_mps)
        return min(400.0, (self.ego_start_x_m + sc.sensor_range_m + 100.0) / v)

    def _prepare(self) -> EgoState:
        ls = _libsumo()
        sc = self.spec.scenario
        ve = sc.ego_speed_mps
        vc = ve + sc.cutter_rel_speed_mps
        self._tau0 = 0.0
        n_warm = math.ceil(self._warmup_s() / self.step_s - _EPS)
        for _ in range(n_warm):
            self._sumo_step()

        # nominal timeline from the insertion: takeover, then the trigger
        t_takeover = (
            self.takeover_distance_m / ve
            if self.takeover_distance_m is not None
            else self.takeover_time_s
        )
        t_trigger = t_takeover + self.cutin_lead_s
        gap = self._planned_trigger_gap_m()
        x_ego_front = self.ego_start_x_m
        x_cut_front = x_ego_front + gap + self.cutter_params.length_m + (ve - vc) * t_trigger
        if not 10.0 <= x_cut_front <= self.road.x_end_m - 100.0:
            raise WorldError(
                f"the cutter's start {x_cut_front:.1f} m lies off the road; "
                "adjust cutin_lead_s or ego_start_x_m"
            )
        self._clear_around(self._ego_sumo_lane, x_ego_front, self.ego_params.length_m, ve)
        self._clear_around(self._cutter_sumo_lane, x_cut_front, self.cutter_params.length_m, vc)
        v = ls.vehicle
        for vid, vtype, lane, x_front, speed in (
            (EGO_ID, EGO_TYPE, self._ego_sumo_lane, x_ego_front, ve),
            (CUTTER_ID, CUTTER_TYPE, self._cutter_sumo_lane, x_cut_front, vc),
        ):
            v.add(
                vid,
                ROUTE_ID,
                typeID=vtype,
                depart="now",
                departLane=str(lane),
                departPos=f"{x_front:.4f}",  # lane position = planner x (same origin)
                departSpeed=f"{speed:.6g}",
            )
        self._sumo_step()
        present = set(v.getIDList())
        for vid in (EGO_ID, CUTTER_ID):
            if vid not in present:
                raise WorldError(f"SUMO could not insert {vid!r} (no room in its lane)")
        for vid, speed in ((EGO_ID, ve), (CUTTER_ID, vc)):
            v.setLaneChangeMode(vid, 0)
            v.setSpeed(vid, speed)
        t_insert = ls.simulation.getTime()
        x0 = v.getPosition(EGO_ID)[0]
        while True:
            t_since = ls.simulation.getTime() - t_insert
            if self.takeover_distance_m is not None:
                done = v.getPosition(EGO_ID)[0] - x0 >= self.takeover_distance_m - _EPS
            else:
                done = t_since >= self.takeover_time_s - _EPS
            if done:
                break
            if t_since > 120.0:
                raise WorldError("the ego did not reach its takeover within 120 s")
            self._sumo_step()

        # the takeover: t_s = 0 from here on
        self._tau0 = ls.simulation.getTime()
        self._t_sumo = 0.0
        self._t_ctrl = 0.0
        v.setSpeedMode(EGO_ID, 0)
        ego = self.ego_as_seen_by_sumo()
        self._ego = replace(ego, t_s=0.0, ax_mps2=0.0)
        self._refresh()
        self._cutin.at_control_step(0.0, self._ego, first=True)
        return self._ego

    def _planned_trigger_gap_m(self) -> float:
        sc = self.spec.scenario
        if self.trigger == "ttc":
            assert self.trigger_ttc_s is not None  # checked in __init__
            return self.trigger_ttc_s * (-sc.cutter_rel_speed_mps)
        return self.gap_m

    def _clear_around(
        self, sumo_lane: int, x_front_m: float, length_m: float, speed_mps: float
    ) -> None:
        """Remove traffic that would block an insertion at ``x_front_m`` and ``speed_mps``.

        SUMO inserts a vehicle only with safe gaps to its new leader and
        follower. The lane is cleared behind the vehicle's rear by what a fast
        follower (desired speed two deviations above the mean) needs to slow
        to ``speed_mps`` at the traffic's deceleration plus two headways, and
        ahead of its front by what the vehicle needs to slow to a slow leader
        plus two seconds (chosen; a few vehicles per lane at 1500 veh/h/lane).
        """
        ls = _libsumo()
        v = ls.vehicle
        tp = self.traffic
        mean = tp.speed_ratio_mean * self.spec.scenario.ego_speed_mps
        v_fast = mean * (1.0 + 2.0 * tp.speed_ratio_dev)
        v_slow = mean * (1.0 - 2.0 * tp.speed_ratio_dev)
        b = tp.decel_mps2
        behind = 2.0 * tp.tau_s * v_fast + max(0.0, v_fast**2 - speed_mps**2) / (2 * b) + 15.0
        ahead = 2.0 * speed_mps + max(0.0, speed_mps**2 - v_slow**2) / (2 * b) + 15.0
        lane_id = f"{self.layout.edge_id}_{sumo_lane}"
        lo = x_front_m - length_m - behind
        hi = x_front_m + ahead
        for vid in list(v.getIDList()):
            if vid in (EGO_ID, CUTTER_ID):
                continue
            xs, ys = v.getPosition(vid)
            xf, yf = self.frame.to_planner(xs, ys)
            xr = xf - v.getLength(vid)
            on_lane = v.getLaneID(vid) == lane_id or abs(
                yf - self.road.lane_centres_m[sumo_lane - 1]
            ) < 0.5 * (self.layout.lanes[sumo_lane].width_m + v.getWidth(vid))
            if on_lane and xf >= lo and xr <= hi:
                v.remove(vid)

    def perceive(self, vid: str, t_s: float) -> ObstacleState | None:
        """A vehicle's perceived state at ``t_s`` (None if SUMO does not hold it near the ego)."""
        if vid == CUTTER_ID:
            exact = self._cutin.exact_state(t_s)
            if exact is not None:
                return exact
        s = self._seen.get(vid)
        if s is None:
            return None
        x, y, v_long, v_lat = s.at(t_s)
        speed = math.hypot(v_long, v_lat)
        accel = s.accel_mps2 if v_long > 0.0 else 0.0
        return ObstacleState(
            vid,
            x,
            y,
            s.heading_rad,
            speed,
            accel,
            s.length_m,
            s.width_m,
            lat_speed_mps=v_lat,
        )

    def obstacles(self, t_s: float) -> list[ObstacleState]:
        """Every vehicle whose centre is within ``sensor_range_m`` of the ego's CG."""
        ego = self._ego
        if ego is None:
            raise WorldError("SumoWorld.start() must be called before obstacles()")
        rng = self.spec.scenario.sensor_range_m
        out = []
        for vid in sorted(self._seen):
            o = self.perceive(vid, t_s)
            if o is not None and math.hypot(o.x_m - ego.x_m, o.y_m - ego.y_m) <= rng:
                out.append(o)
        return out

    def advance(self, t_s: float, ego: EgoState) -> None:
        """Move on to ``t_s`` with the ego at ``ego``; SUMO steps at its step boundaries."""
        if not self._running:
            raise WorldError("SumoWorld.advance() before start() or after close()")
        if ego.x_m > self.road.x_end_m - 20.0:
            raise WorldError(f"the ego reached the end of the network at x = {ego.x_m:.1f} m")
        self._ego = ego
        self._guarded("advancing", self._advance, t_s, ego)

    def _advance(self, t_s: float, ego: EgoState, *, control_step: bool = True) -> None:
        ls = _libsumo()
        v = ls.vehicle
        p = self.ego_params
        while self._t_sumo + self.step_s <= t_s + 1e-7:
            t_next = self._t_sumo + self.step_s
            xs, ys, ang = cg_to_sumo(
                self.frame, ego.x_m, ego.y_m, ego.heading_rad, p.lf_m, p.lr_m, p.length_m
            )
            v.moveToXY(EGO_ID, "", -1, xs, ys, ang, KEEP_ROUTE_FREE_ANY_LANE)
            vx_world = ego.vx_mps * math.cos(ego.heading_rad) - ego.vy_mps * math.sin(
                ego.heading_rad
            )
            v.setSpeed(EGO_ID, max(0.0, vx_world))
            self._cutin.before_sumo_step(t_next)
            self._sumo_step()
            self._record_collisions()
            self._refresh()
            self._cutin.after_sumo_step(self._t_sumo, ego)
        if control_step:
            self._cutin.at_control_step(t_s, ego, first=False)
            self._t_ctrl = t_s

    def push_cutter_pose(self, t_s: float, state: ObstacleState) -> None:
        """Place the cutter in SUMO at ``state`` (geometric centre) for the coming step."""
        ls = _libsumo()
        xs, ys, ang = planner_to_sumo(
            self.frame, state.x_m, state.y_m, state.heading_rad, state.length_m
        )
        ls.vehicle.moveToXY(CUTTER_ID, "", -1, xs, ys, ang, KEEP_ROUTE_FREE_ANY_LANE)
        ls.vehicle.setSpeed(CUTTER_ID, max(0.0, state.vx_mps))

    def cutin(self) -> CutinInfo:
        return self._info

    def external_collisions(self) -> list[ExternalCollision]:
        """SUMO's collisions since the takeover, each pair of vehicles once.

        SUMO checks collisions only when it steps. When the loop ends between
        two SUMO steps (it stops at the control step of its own box collision),
        SUMO is first brought to the next step boundary with the ego carried on
        at its last velocity, so its check sees the final configuration; this
        happens once per control step and only then.
        """
        if self._running and self._ego is not None and self._t_ctrl > self._t_sumo + 1e-7:
            self._guarded("checking collisions", self._flush)
        return list(self._collisions)

    def _flush(self) -> None:
        ego = self._ego
        assert ego is not None  # checked by the caller
        dt = self._t_sumo + self.step_s - self._t_ctrl
        c, s = math.cos(ego.heading_rad), math.sin(ego.heading_rad)
        ahead = replace(
            ego,
            t_s=ego.t_s + dt,
            x_m=ego.x_m + (ego.vx_mps * c - ego.vy_mps * s) * dt,
            y_m=ego.y_m + (ego.vx_mps * s + ego.vy_mps * c) * dt,
        )
        self._advance(self._t_sumo + self.step_s, ahead, control_step=False)

    def vehicle_ids(self) -> list[str]:
        """Every vehicle SUMO holds now (ego and cutter included)."""
        return list(self._guarded("listing vehicles", _libsumo().vehicle.getIDList))

    def coast(self, duration_s: float) -> None:
        """Let SUMO drive every vehicle, the ego too, for ``duration_s`` (no pose pushes).

        The floor of the co-simulation's cost (``benchmarks/bench_sumo.py``);
        not for use inside a closed loop.
        """
        if not self._running:
            raise WorldError("SumoWorld.coast() before start() or after close()")
        n = math.ceil(duration_s / self.step_s - _EPS)

        def run() -> None:
            for _ in range(n):
                self._sumo_step()
                self._record_collisions()

        self._guarded("coasting", run)

    def close(self) -> None:
        """Close SUMO and remove the run's files; safe to call twice."""
        global _active
        if self._running:
            ls = _libsumo()
            try:
                if ls.simulation.isLoaded():
                    ls.close()
            except _sumo_errors():
                pass
            self._running = False
        if _active is self:
            _active = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
        self._closed = True
