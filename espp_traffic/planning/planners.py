"""The four planners of the paper's evaluation (Sec. VI) behind one protocol.

``cpf_cs``
    Conventional PF (one non-adaptive Gaussian per obstacle), constant speed,
    road field kept, never triggers.
``apf_fb``
    Adaptive PF; once the emergency is sensed (the trigger of Sec. IV-B) it
    brakes fully after the reaction time; road field and MPC bounds kept.
``apf_no_lr``
    As ``apf_fb``, and once the emergency is sensed the lower road-edge field
    is removed and the MPC's lower bound moves to the shoulder (Eq. 30f).
``espp_apf``
    The full method: on the trigger, the emergency-stopping path of Sec. IV-C/D
    replaces the target field and the lower edge field, the MPC's lower bound
    moves to the shoulder, and the ego brakes fully after the reaction time.

Common to all: every control step the field's waypoints (Eq. 9, ``L = V T_s``
so that waypoint ``k`` is the reference at MPC step ``k``) feed the lateral
MPC; its state is ``(y, beta, psi, psi_dot)`` from the :class:`EgoState`. The
target of Eq. (5) lies ``target_ahead_m`` ahead in the centre of the lane the
ego occupies at its first step. Below ``standstill_speed_mps`` a planner
holds the brake and its last steering angle. The ESPP path is computed once
when the trigger fires and kept (in the road frame); it is recomputed from the
current state only when it becomes infeasible, i.e. when its stop point falls
into an obstacle's motion sector ``S2`` or its shadow ``S3``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from espp_traffic.control.mpc import LateralBounds, LateralMPC
from espp_traffic.planning.apf import (
    EdgeTerm,
    FieldTerm,
    LaneTerm,
    PotentialField,
    TargetTerm,
    apf_waypoints,
    obstacle_gaussians,
    smooth_references,
    waypoint_step_m,
)
from espp_traffic.planning.espp import (
    REGION_S2,
    REGION_S3,
    ClothoidQP,
    EsppPath,
    breach_point,
    classify_regions,
    coefficient_bounds,
    espp_waypoints,
    hybrid_waypoints,
    intersection_point,
    obstacle_sector,
    select_stop_point,
    stop_band_m,
    to_vehicle_frame,
)
from espp_traffic.planning.params import PlannerConfig
from espp_traffic.planning.trigger import braking_distance_m, evaluate_trigger
from espp_traffic.road import Road
from espp_traffic.types import Command, EgoState, Longitudinal, ObstacleState
from espp_traffic.vehicle.params import VehicleParams

__all__ = ["Planner", "PlannerVariant", "PotentialFieldPlanner", "StepRecord"]


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What one planner step decided, for traces and result rows.

    ``qp_*`` refer to the ESPP path QP of Eq. (18) (``""`` / 0 when no path
    was computed this step), ``mpc_*`` to the lateral MPC. ``compute_time_s``
    is the wall time of the whole step.
    """

    t_s: float
    triggered: bool = False
    trigger_time_s: float | None = None
    braking: bool = False
    gate_open: bool = False
    d_e2r_m: float = math.inf
    d_brake_m: float = math.nan
    psi_ref_rad: float = 0.0
    breach_point: tuple[float, float] | None = None
    stop_point: tuple[float, float] | None = None
    stop_status: str = ""
    path_coeffs: tuple[float, float, float, float] | None = None
    path_refreshes: int = 0
    qp_status: str = ""
    qp_iterations: int = 0
    mpc_status: str = ""
    mpc_ok: bool = False
    mpc_iterations: int = 0
    emergency_bounds: bool = False
    steer_rad: float = 0.0
    longitudinal: Longitudinal = Longitudinal.HOLD_SPEED
    y_ref_last_m: float = math.nan
    compute_time_s: float = 0.0


@runtime_checkable
class Planner(Protocol):
    """What the closed loop needs of a planner."""

    def reset(self, road: Road, vehicle: VehicleParams, config: PlannerConfig) -> None: ...

    def step(self, t_s: float, ego: EgoState, obstacles: Sequence[ObstacleState]) -> Command: ...

    @property
    def last_record(self) -> StepRecord | None: ...


@dataclass(frozen=True, slots=True)
class PlannerVariant:
    """Switches that make one of the paper's planners out of the common machinery."""

    name: str
    adaptive: bool
    can_trigger: bool
    remove_lower_edge: bool
    espp: bool


class PotentialFieldPlanner:
    """A potential-field planner with the lateral MPC (see the module docstring)."""

    def __init__(self, variant: PlannerVariant) -> None:
        self.variant = variant
        self._record: StepRecord | None = None
        self._ready = False

    @property
    def last_record(self) -> StepRecord | None:
        return self._record

    # ------------------------------------------------------------------ reset
    def reset(self, road: Road, vehicle: VehicleParams, config: PlannerConfig) -> None:
        self.road = road
        self.vehicle = vehicle
        self.config = config
        half_w = 0.5 * vehicle.width_m
        bounds = LateralBounds(
            y_lower_m=road.y_lower_m + half_w,
            y_esl_m=min(road.y_esl_m + half_w, road.y_lower_m + half_w),
            y_upper_m=road.y_upper_m - half_w,
        )
        self.mpc = LateralMPC(config.mpc, vehicle, bounds, mu=config.mu)
        self.qp = ClothoidQP()
        apf = config.apf
        self._lane = LaneTerm(road.dividers_m, apf.a_lane, apf.zeta_m)
        self._lower = EdgeTerm(road.y_lower_m, +1, apf.eta, apf.edge_clamp_m)
        self._upper = EdgeTerm(road.y_upper_m, -1, apf.eta, apf.edge_clamp_m)
        offset = config.espp.trigger_edge_offset_m
        self._gate_edge = road.y_lower_m + (half_w if offset is None else offset)
        self._triggered = False
        self._trigger_t: float | None = None
        self._path: EsppPath | None = None
        self._stop_status = ""
        self._bp: tuple[float, float] | None = None
        self._refreshes = 0
        self._u_prev: float | None = None
        self._v_hold: float | None = None
        self._y_target: float | None = None
        self._record = None
        self._ready = True

    # ------------------------------------------------------------------ helpers
    def _target_lane_y(self, y_m: float) -> float:
        centres = self.road.lane_centres_m
        return min(centres, key=lambda c: abs(c - y_m))

    def _obstacle_terms(self, obstacles: Sequence[ObstacleState], ego_v: float) -> list[FieldTerm]:
        terms: list[FieldTerm] = []
        for o in obstacles:
            terms.extend(
                obstacle_gaussians(
                    o, self.config.apf, ego_speed_mps=ego_v, adaptive=self.variant.adaptive
                )
            )
        return terms

    def _sectors(self, obstacles: Sequence[ObstacleState]) -> list:
        mp = self.config.mpc
        return [
            obstacle_sector(
                o, n_p=mp.n_p, t_s=mp.t_s, dpsi_max_rad=self.config.espp.obs_dpsi_max_rad
            )
            for o in obstacles
            if o.heading_rad <= 0.0
        ]

    def _build_path(
        self,
        ego: EgoState,
        wp_x: np.ndarray,
        wp_y: np.ndarray,
        obstacles: Sequence[ObstacleState],
        d_brake: float,
    ) -> tuple[str, int]:
        """Algorithms 1 and 2 from the current state; sets ``self._path``."""
        road, cfg = self.road, self.config
        if ego.y_m > road.y_lower_m:
            p_bp, n_before = breach_point(wp_x, wp_y, road.y_lower_m)
        else:
            p_bp, n_before = (ego.x_m, ego.y_m), 0
        self._bp = p_bp
        sp_res = select_stop_point(
            ego_xy_m=(ego.x_m, ego.y_m),
            p_bp=p_bp,
            d_brake_m=d_brake,
            y_lower_m=road.y_lower_m,
            y_esl_m=road.y_esl_m,
            vehicle_width_m=self.vehicle.width_m,
            sectors=self._sectors(obstacles),
            params=cfg.espp,
        )
        self._stop_status = sp_res.status
        if sp_res.point is None:
            self._path = None
            return "", 0
        p_sp = sp_res.point
        p_ip = intersection_point(p_bp, p_sp, ego.heading_rad, cfg.espp)
        pts_x, pts_y, w = hybrid_waypoints(
            wp_x[:n_before], wp_y[:n_before], p_bp, p_ip, p_sp, cfg.espp
        )
        xv, yv = to_vehicle_frame(pts_x, pts_y, ego.x_m, ego.y_m, ego.heading_rad)  # Eq. (12)
        lo, hi = coefficient_bounds(ego.speed_mps, cfg.mu, self.vehicle, cfg.espp)
        fit = self.qp.solve(xv, yv, w, lo, hi)  # Eq. (18)
        if not fit.ok:
            self._path = None
            self._stop_status = "qp_failed"
            return fit.status, fit.iterations
        x_sp_v = float(xv[-1])
        c = fit.coeffs
        self._path = EsppPath(
            ego.x_m,
            ego.y_m,
            ego.heading_rad,
            (float(c[0]), float(c[1]), float(c[2]), float(c[3])),
            x_sp_v,
            p_sp,
            y_floor_m=stop_band_m(
                road.y_lower_m, road.y_esl_m, self.vehicle.width_m, cfg.espp.stop_margin_m
            )[0]
            - ego.y_m,
        )
        return fit.status, fit.iterations

    def _path_infeasible(self, obstacles: Sequence[ObstacleState]) -> bool:
        if self._path is None:
            return False
        x_sp, y_sp = self._path.stop_point
        region = classify_regions(np.array([x_sp]), np.array([y_sp]), self._sectors(obstacles))
        return bool(region[0] in (REGION_S2, REGION_S3))

    # ------------------------------------------------------------------ step
    def step(self, t_s: float, ego: EgoState, obstacles: Sequence[ObstacleState]) -> Command:
        if not self._ready:
            raise RuntimeError("reset() must be called before step()")
        c0 = time.perf_counter()
        cfg, road, var = self.config, self.road, self.variant
        if self._u_prev is None:
            self._u_prev = ego.steer_rad
        if self._v_hold is None:
            self._v_hold = ego.speed_mps
        if self._y_target is None:
            self._y_target = self._target_lane_y(ego.y_m)
        v = ego.speed_mps

        if v < cfg.espp.standstill_speed_mps:
            cmd = Command(self._u_prev, Longitudinal.FULL_BRAKE)
            self._record = StepRecord(
                t_s=t_s,
                triggered=self._triggered,
                trigger_time_s=self._trigger_t,
                braking=True,
                stop_point=self._path.stop_point if self._path else None,
                stop_status=self._stop_status,
                mpc_status="standstill",
                steer_rad=cmd.steer_rad,
                longitudinal=cmd.longitudinal,
                compute_time_s=time.perf_counter() - c0,
            )
            return cmd

        n = cfg.mpc.n_p
        step = waypoint_step_m(v, cfg.mpc.t_s, cfg.apf.min_step_m)
        obs_terms = self._obstacle_terms(obstacles, v)
        target = TargetTerm(ego.x_m + cfg.apf.target_ahead_m, self._y_target, cfg.apf.target_gain)
        drop_lower = self._triggered and (var.remove_lower_edge or var.espp)
        road_terms: list[FieldTerm] = [self._lane, self._upper]
        if not drop_lower:
            road_terms.append(self._lower)
        d_brake = braking_distance_m(
            v,
            mu=cfg.mu,
            reaction_time_s=cfg.reaction_time_s,
            buildup_s=cfg.espp.brake_buildup_s,
            abs_efficiency=cfg.espp.abs_efficiency,
        )
        qp_status, qp_iter = "", 0
        trig = None
        wp = None
        if self._triggered and var.espp and self._path is not None:
            # Following the ESPP path: the APF chain is needed only to refit an
            # infeasible path (the trigger is latched), so it is not computed otherwise.
            if self._path_infeasible(obstacles):
                self._refreshes += 1
                field = PotentialField([*road_terms, *obs_terms, target])
                wp = apf_waypoints(field, ego.x_m, ego.y_m, n, step, cfg.apf.psi_max_rad)
                qp_status, qp_iter = self._build_path(ego, wp.x_m, wp.y_m, obstacles, d_brake)
        else:
            field = PotentialField([*road_terms, *obs_terms, target])
            wp = apf_waypoints(field, ego.x_m, ego.y_m, n, step, cfg.apf.psi_max_rad)
            trig = evaluate_trigger(
                x_m=ego.x_m,
                y_m=ego.y_m,
                psi_ref_rad=wp.psi_ref0_rad,
                waypoints_y_m=wp.y_m,
                y_lower_m=road.y_lower_m,
                gate_edge_m=self._gate_edge,
                d_brake_m=d_brake,
            )
            if var.can_trigger and not self._triggered and trig.triggered:
                self._triggered = True  # latched
                self._trigger_t = t_s
                if var.espp:
                    qp_status, qp_iter = self._build_path(ego, wp.x_m, wp.y_m, obstacles, d_brake)
                if var.remove_lower_edge or var.espp:
                    field = PotentialField([self._lane, self._upper, *obs_terms, target])
                    wp = apf_waypoints(field, ego.x_m, ego.y_m, n, step, cfg.apf.psi_max_rad)

        if self._triggered and var.espp and self._path is not None:
            lookahead = max(v * cfg.espp.lookahead_s, cfg.espp.min_lookahead_m)
            chain_x, chain_y, _ = espp_waypoints(
                [self._lane, self._upper, *obs_terms],
                self._path,
                ego.x_m,
                ego.y_m,
                n=n,
                step_m=step,
                psi_max_rad=cfg.apf.psi_max_rad,
                lookahead_m=lookahead,
                params=cfg.espp,
            )
        else:
            assert wp is not None  # computed above whenever no ESPP path is followed
            chain_x, chain_y = wp.x_m, wp.y_m

        ref_y, ref_psi = smooth_references(
            ego.x_m,
            ego.y_m,
            chain_x,
            chain_y,
            speed_mps=v,
            t_s=cfg.mpc.t_s,
            lat_speed_max_mps=cfg.apf.ref_lat_speed_max_mps,
        )
        emergency = self._triggered and (var.remove_lower_edge or var.espp)
        res = self.mpc.solve(
            y_m=ego.y_m,
            beta_rad=ego.sideslip_rad,
            psi_rad=ego.heading_rad,
            yaw_rate_radps=ego.yaw_rate_radps,
            speed_mps=v,
            u_prev_rad=self._u_prev,
            y_ref_m=ref_y,
            psi_ref_rad=ref_psi,
            emergency=emergency,
        )
        steer = float(res.steer_rad)
        self._u_prev = steer
        braking = (
            self._triggered
            and self._trigger_t is not None
            and t_s >= self._trigger_t + cfg.reaction_time_s - 1e-9
        )
        if braking:
            cmd = Command(steer, Longitudinal.FULL_BRAKE)
        else:
            cmd = Command(steer, Longitudinal.HOLD_SPEED, target_speed_mps=self._v_hold)
        path = self._path
        self._record = StepRecord(
            t_s=t_s,
            triggered=self._triggered,
            trigger_time_s=self._trigger_t,
            braking=braking,
            gate_open=trig.gate_open if trig else False,
            d_e2r_m=trig.d_e2r_m if trig else math.inf,
            d_brake_m=d_brake,
            psi_ref_rad=wp.psi_ref0_rad if wp else math.nan,
            breach_point=self._bp,
            stop_point=path.stop_point if path else None,
            stop_status=self._stop_status,
            path_coeffs=path.coeffs if path else None,
            path_refreshes=self._refreshes,
            qp_status=qp_status,
            qp_iterations=qp_iter,
            mpc_status=res.status,
            mpc_ok=res.ok,
            mpc_iterations=res.iterations,
            emergency_bounds=emergency,
            steer_rad=steer,
            longitudinal=cmd.longitudinal,
            y_ref_last_m=float(ref_y[-1]),
            compute_time_s=time.perf_counter() - c0,
        )
        return cmd
