"""The composed plant: dynamics, integrator, steering actuator and longitudinal control.

:class:`VehicleModel` sub-steps the single-track dynamics of
:mod:`espp_traffic.vehicle.dynamics` with the semi-implicit Euler step of
:mod:`espp_traffic.vehicle.integrator` and runs, in every sub-step, the
rate- and angle-limited steering servo, the longitudinal controllers and the
ABS of :mod:`espp_traffic.vehicle.longitudinal`. The equations and the
choices made where the paper leaves room are documented in those modules.

Public names (also exported by :mod:`espp_traffic.vehicle`):
:class:`VehicleModel`, :class:`PlantDiagnostics`; the model's state and input
types :class:`~espp_traffic.vehicle.dynamics.State`,
:class:`~espp_traffic.vehicle.dynamics.PlantInput`,
:class:`~espp_traffic.vehicle.dynamics.PlantState` and the pure
:func:`~espp_traffic.vehicle.dynamics.derivatives` live in ``dynamics``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from espp_traffic.kernels import compiled_kernels
from espp_traffic.types import Command, EgoState, Longitudinal
from espp_traffic.vehicle.abs import AbsParams
from espp_traffic.vehicle.dynamics import (
    PlantInput,
    PlantState,
    finite,
    plant_constants,
    tyre_forces,
)
from espp_traffic.vehicle.integrator import MAX_SUBSTEP_S, semi_implicit_step
from espp_traffic.vehicle.kernel import (
    MODE_ACCEL,
    MODE_FULL_BRAKE,
    MODE_HOLD,
    advance_substeps,
    kernel_constants,
    tyre_saturated,
)
from espp_traffic.vehicle.longitudinal import (
    BrakeRamp,
    LongitudinalController,
    abs_torques,
    drive_torque,
)
from espp_traffic.vehicle.params import VehicleParams

__all__ = ["PlantDiagnostics", "VehicleModel"]

SATURATION_FORCE_RATIO = 0.95
"""``|F| / D`` of an axle (``D`` its peak force) above which its tyre counts as saturated."""


@dataclass(frozen=True, slots=True)
class PlantDiagnostics:
    """Tyre and brake quantities of the plant.

    Slips, force ratios (``|F| / D``, ``D`` the axle's peak force) and normal loads are
    evaluated at the current state. ``tyre_saturated`` is True when, at the
    current state, either axle is above :data:`SATURATION_FORCE_RATIO` of its
    friction limit or past its peak (normalised combined slip above 1): a
    sample at the end of the last advance, which is what the closed loop's
    ``tyre_saturation_s`` counts (control steps whose end state is saturated,
    times the control period). The torques are those of the last sub-step.
    ``abs_active``: the ABS cut the brake torque of an axle in any sub-step of
    the last :meth:`VehicleModel.advance` (False after
    :meth:`VehicleModel.advance_plant`).
    """

    slip_ratio_front: float
    slip_ratio_rear: float
    slip_angle_front_rad: float
    slip_angle_rear_rad: float
    force_ratio_front: float
    force_ratio_rear: float
    normal_load_front_n: float
    normal_load_rear_n: float
    brake_torque_front_nm: float
    brake_torque_rear_nm: float
    drive_torque_nm: float
    tyre_saturated: bool
    abs_active: bool


def steer_servo_rate(steer_cmd_rad: float, delta_rad: float, h_s: float, max_rate: float) -> float:
    """Steering actuator: the rate that reaches the command in one sub-step, rate-limited."""
    rate = (steer_cmd_rad - delta_rad) / h_s
    if rate > max_rate:
        rate = max_rate
    elif rate < -max_rate:
        rate = -max_rate
    return rate


class VehicleModel:
    """The sub-stepped plant with its steering actuator, speed controller and ABS.

    Parameters
    ----------
    params
        Vehicle parameters.
    mu
        Road friction coefficient, in :data:`~espp_traffic.vehicle.dynamics.MU_RANGE`.
    x_m, y_m, heading_rad
        Initial CG pose in the road frame.
    speed_mps
        Initial speed, in [0, 60] m/s; the car starts rolling straight with the
        wheels at their free-rolling speed and the steering centred.
    substep_s
        Largest integration step, in (0, 1e-3] s.
    abs_params
        ABS tuning.

    Notes
    -----
    Every sub-step of :meth:`advance` runs, in this order: the steering servo
    (:func:`steer_servo_rate`), the longitudinal controller's demands
    (:class:`~espp_traffic.vehicle.longitudinal.LongitudinalController`), the
    brake pressure ramp, the tyre forces at the sub-step's start, the ABS, and
    the integration step.
    """

    def __init__(
        self,
        params: VehicleParams,
        mu: float,
        *,
        x_m: float = 0.0,
        y_m: float = 0.0,
        heading_rad: float = 0.0,
        speed_mps: float = 0.0,
        substep_s: float = MAX_SUBSTEP_S,
        abs_params: AbsParams | None = None,
    ) -> None:
        for name, value in (
            ("x_m", x_m),
            ("y_m", y_m),
            ("heading_rad", heading_rad),
            ("speed_mps", speed_mps),
            ("substep_s", substep_s),
        ):
            finite(name, value)
        if not 0.0 <= speed_mps <= 60.0:
            raise ValueError(f"speed_mps: must lie in [0, 60] m/s, got {speed_mps}")
        if not 0.0 < substep_s <= MAX_SUBSTEP_S:
            raise ValueError(f"substep_s: must lie in (0, {MAX_SUBSTEP_S}] s, got {substep_s}")
        self.params = params
        self.mu = float(mu)
        self.abs_params = abs_params if abs_params is not None else AbsParams()
        self._c = plant_constants(params, self.mu)
        self.substep_s = float(substep_s)
        self.t_s = 0.0
        omega0 = speed_mps / params.wheel_radius_m
        self._s: list[float] = [
            float(x_m),
            float(y_m),
            float(heading_rad),
            float(speed_mps),
            0.0,
            0.0,
            omega0,
            omega0,
            0.0,
        ]
        self._control = LongitudinalController(self._c, float(speed_mps))
        self._ramp = BrakeRamp()  # brake torque after the pressure ramp (N m)
        self._last_input = (0.0, 0.0, 0.0, 0.0)
        self._abs_active = False
        self._ax = 0.0
        self._ay = 0.0
        self.use_kernel = compiled_kernels()
        """Run :meth:`advance` through the compiled sub-step loop
        (:mod:`espp_traffic.vehicle.kernel`); False: the modular reference."""
        self._k = kernel_constants(self._c, self.abs_params)
        self._ctrl = np.zeros(4)
        # the same every period: (period, substep) -> (n, h, rise_f, rise_r)
        self._periods: dict[tuple[float, float], tuple[int, float, float, float]] = {}

    # ------------------------------------------------------------------ views
    @property
    def state(self) -> PlantState:
        """Named snapshot of the current state."""
        return PlantState(*self._s)

    def state_vector(self) -> np.ndarray:
        """Current state vector ordered by :class:`~espp_traffic.vehicle.dynamics.State`."""
        return np.array(self._s)

    def ego_state(self) -> EgoState:
        """The planner's view; ``ax``/``ay`` are body-frame CG accelerations
        over the last sub-step."""
        x, y, psi, vx, vy, r, _, _, d = self._s
        return EgoState(
            t_s=self.t_s,
            x_m=x,
            y_m=y,
            heading_rad=psi,
            vx_mps=vx,
            vy_mps=vy,
            yaw_rate_radps=r,
            steer_rad=d,
            ax_mps2=self._ax,
            ay_mps2=self._ay,
        )

    @property
    def diagnostics(self) -> PlantDiagnostics:
        """Tyre slips, force ratios and ABS state (see :class:`PlantDiagnostics`)."""
        _, _, _, vx, vy, r, wf, wr, d = self._s
        f = tyre_forces(self._c, vx, vy, r, wf, wr, d)
        nf, nr = f.force_ratio_front, f.force_ratio_rear
        sf, sr = f.combined_slip_front, f.combined_slip_rear
        _, tbf, tbr, td = self._last_input
        limit = SATURATION_FORCE_RATIO
        return PlantDiagnostics(
            slip_ratio_front=f.slip_ratio_front,
            slip_ratio_rear=f.slip_ratio_rear,
            slip_angle_front_rad=f.slip_angle_front_rad,
            slip_angle_rear_rad=f.slip_angle_rear_rad,
            force_ratio_front=nf,
            force_ratio_rear=nr,
            normal_load_front_n=f.fz_front_n,
            normal_load_rear_n=f.fz_rear_n,
            brake_torque_front_nm=tbf,
            brake_torque_rear_nm=tbr,
            drive_torque_nm=td,
            tyre_saturated=bool(nf > limit or nr > limit or sf > 1.0 or sr > 1.0),
            abs_active=self._abs_active,
        )

    @property
    def tyre_saturated(self) -> bool:
        """``diagnostics.tyre_saturated`` alone (what the closed loop reads every step).

        The compiled :func:`~espp_traffic.vehicle.kernel.tyre_saturated` with kernels
        on (the same flag: the same slips in the same operations), else the
        diagnostics' own.
        """
        if self.use_kernel:
            return bool(tyre_saturated(np.array(self._s), self._k, SATURATION_FORCE_RATIO))
        return self.diagnostics.tyre_saturated

    @property
    def brake_capacity_nm(self) -> tuple[float, float]:
        """Largest brake torque of the front and rear axle (N m)."""
        return self._c.brake_max_f, self._c.brake_max_r

    @property
    def peak_slip_ratios(self) -> tuple[float, float]:
        """Peak slip ratio of the front and rear tyre (the ABS target)."""
        return self._c.peak_f, self._c.peak_r

    # --------------------------------------------------------------- stepping
    def _substeps(self, period_s: float) -> tuple[int, float]:
        finite("period_s", period_s)
        if period_s <= 0.0:
            raise ValueError(f"period_s: must be positive, got {period_s}")
        n = max(1, math.ceil(period_s / self.substep_s - 1e-9))
        return n, period_s / n

    def advance_plant(self, u: PlantInput, period_s: float) -> None:
        """Integrate the bare plant under constant actuator inputs (no
        controllers, no ABS, no ramp); the steer rate is applied as given."""
        n, h = self._substeps(period_s)
        c = self._c
        s = self._s
        rate, tbf, tbr, td = (
            u.steer_rate_radps,
            u.brake_torque_front_nm,
            u.brake_torque_rear_nm,
            u.drive_torque_nm,
        )
        for _ in range(n):
            f = tyre_forces(c, s[3], s[4], s[5], s[6], s[7], s[8])
            self._ax, self._ay = f.ax_mps2, f.ay_mps2
            s = semi_implicit_step(c, h, s, f, rate, tbf, tbr, td)
        self._s = s
        self._last_input = (rate, tbf, tbr, td)
        self._abs_active = False
        self.t_s += period_s

    def _period(self, period_s: float) -> tuple[int, float, float, float]:
        """Sub-steps, their length and the brake ramp's rise per sub-step of a period.

        Computed once per distinct ``period_s`` (the closed loop's is always the same)
        by :meth:`_substeps` and the controller's ``ramp_rise_nm``, the same values.
        """
        key = (period_s, self.substep_s)
        got = self._periods.get(key)
        if got is None:
            n, h = self._substeps(period_s)
            got = (n, h, *self._control.ramp_rise_nm(h))
            if len(self._periods) < 8:
                self._periods[key] = got
        return got

    def advance(self, cmd: Command, period_s: float) -> None:
        """Advance by ``period_s`` under ``cmd`` in equal sub-steps of at most
        ``substep_s``, running the steering actuator, the longitudinal
        controller, the brake ramp and the ABS in every sub-step."""
        n, h, rise_f, rise_r = self._period(period_s)
        c = self._c
        finite("cmd.steer_rad", cmd.steer_rad)
        s = self._s
        control = self._control
        control.begin(cmd, s[3])
        ms, mr = c.max_steer, c.max_rate
        steer_cmd = min(max(cmd.steer_rad, -ms), ms)
        ramp = self._ramp
        if self.use_kernel:
            self._advance_kernel(n, h, steer_cmd, rise_f, rise_r)
            self.t_s += period_s
            return
        ap = self.abs_params
        abs_any = False
        tbf = tbr = td = rate = 0.0
        for _ in range(n):
            vx = s[3]
            rate = steer_servo_rate(steer_cmd, s[8], h, mr)
            dem_f, dem_r, td = control.demands(vx, h)
            brake_f, brake_r = ramp.apply(dem_f, dem_r, rise_f, rise_r)
            f = tyre_forces(c, vx, s[4], s[5], s[6], s[7], s[8])
            tbf, tbr, cut = abs_torques(brake_f, brake_r, f, vx, c, ap)
            abs_any = abs_any or cut
            if td > 0.0:
                td = drive_torque(td, f, s[7], c, ap)
            s = semi_implicit_step(c, h, s, f, rate, tbf, tbr, td)
            self._ax, self._ay = f.ax_mps2, f.ay_mps2
        self._s = s
        self._last_input = (rate, tbf, tbr, td)
        self._abs_active = abs_any
        self.t_s += period_s

    def _advance_kernel(
        self, n: int, h: float, steer_cmd: float, rise_f: float, rise_r: float
    ) -> None:
        """The sub-steps of :meth:`advance` in the compiled kernel (same physics)."""
        control = self._control
        ramp = self._ramp
        ctrl = self._ctrl
        ctrl[0] = control.holder.integral_m
        ctrl[1] = control.tracker.v_ref_mps
        ctrl[2] = ramp.front_nm
        ctrl[3] = ramp.rear_nm
        s_arr = np.array(self._s)
        mode = control._mode
        if mode is Longitudinal.HOLD_SPEED:
            code = MODE_HOLD
        elif mode is Longitudinal.ACCEL:
            code = MODE_ACCEL
        else:  # FULL_BRAKE, or no command yet
            code = MODE_FULL_BRAKE
        ax, ay, rate, tbf, tbr, td, abs_any = advance_substeps(
            s_arr,
            ctrl,
            self._k,
            code,
            control._target,
            control._accel_cmd,
            steer_cmd,
            n,
            h,
            rise_f,
            rise_r,
        )
        control.holder.integral_m = float(ctrl[0])
        control.tracker.v_ref_mps = float(ctrl[1])
        ramp.front_nm = float(ctrl[2])
        ramp.rear_nm = float(ctrl[3])
        self._s = s_arr.tolist()
        self._ax, self._ay = ax, ay
        self._last_input = (rate, tbf, tbr, td)
        self._abs_active = bool(abs_any)
