"""Nonlinear single-track (bicycle) plant with wheel spin, ABS and actuators.

The paper's plant is CarSim (27 DOF, Sec. VI-A); this module is the project's
stand-in: a planar single-track model with one lumped wheel per axle, Magic
Formula tyres with combined slip (:mod:`espp_traffic.vehicle.tyre`),
longitudinal load transfer, brake/drive torques, an ABS slip regulator
(:mod:`espp_traffic.vehicle.abs`) and a rate- and angle-limited steering
actuator. Sources: Rajamani, *Vehicle Dynamics and Control*, ch. 2-3 (body
equations); Pacejka, *Tyre and Vehicle Dynamics*, ch. 4 (tyre).

State (:class:`State`): CG position ``X, Y`` in the road frame, heading
``psi``, body-frame velocities ``v_x, v_y``, yaw rate ``r``, axle spin speeds
``omega_f, omega_r`` and road-wheel steer angle ``delta``.

Equations (``F_{x,f}, F_{y,f}`` in the front wheel frame)

.. math::

    m(\\dot v_x - v_y r) &= F_{x,f}\\cos\\delta - F_{y,f}\\sin\\delta + F_{x,r} \\\\
    m(\\dot v_y + v_x r) &= F_{x,f}\\sin\\delta + F_{y,f}\\cos\\delta + F_{y,r} \\\\
    I_z \\dot r &= l_f (F_{x,f}\\sin\\delta + F_{y,f}\\cos\\delta) - l_r F_{y,r} \\\\
    J_f \\dot\\omega_f &= -R F_{x,f} - T_{b,f}\\,\\mathrm{sgn}\\,\\omega_f \\\\
    J_r \\dot\\omega_r &= T_d - R F_{x,r} - T_{b,r}\\,\\mathrm{sgn}\\,\\omega_r \\\\
    \\dot X = v_x\\cos\\psi - v_y\\sin\\psi, \\quad
    \\dot Y &= v_x\\sin\\psi + v_y\\cos\\psi, \\quad \\dot\\psi = r, \\quad
    \\dot\\delta = u_\\delta

Slips: ``kappa = (R omega - v_xw) / v_d``, ``alpha = -atan(v_yw / v_d)`` with
``v_xw, v_yw`` the wheel-centre velocity in the wheel frame. Normal loads
(longitudinal load transfer): ``F_zf = m g l_r / L - m a_x h / L``,
``F_zr = m g l_f / L + m a_x h / L`` with ``a_x`` the body-x acceleration of
the CG. Because every tyre force is ``F_z`` times a function of the slips
(no load sensitivity), the algebraic loop ``a_x -> F_z -> F_x -> a_x`` is
solved exactly: ``a_x = (F_zf0 g_f + F_zr0 g_r) / (m + (m h / L)(g_f - g_r))``
with ``g`` the body-x force per newton of load of each axle.

Choices where the paper leaves room, each tested:

* Drive torque acts on the rear axle (the brake split is
  ``VehicleParams.brake_front_share``). No aerodynamic drag or rolling
  resistance: the closed forms of the report then hold exactly.
* Low-speed blend (:data:`BLEND_SPEED_MPS` = 2 m/s, width 0.4 m/s): the slip
  denominator is ``v_d = w |v_xw| + (1 - w) v_b`` with the CommonRoad-style
  weight ``w = 0.5 (tanh((|v_xw| - v_b) / v_w) + 1)``. Above about 3 m/s this
  is the true slip definition; below, each tyre becomes a stiff damper on its
  slip velocity (``F ~ mu F_z B C (R omega - v_xw) / v_b``), which drives the
  wheel-centre velocities onto the no-slip constraints, i.e. onto the
  kinematic bicycle model ``r = v_x tan(delta) / L``, ``v_y = l_r r``. Blending
  at the force level (rather than blending two sets of derivatives, as
  CommonRoad's STD model does) keeps the model dissipative at every speed, so
  the energy bound below holds down to standstill.
* Energy: with ``T_d = 0`` the kinetic energy
  ``E = m (v_x^2 + v_y^2) / 2 + I_z r^2 / 2 + J (omega_f^2 + omega_r^2) / 2``
  never increases: ``dE/dt = sum [F_x (v_xw - R omega) + F_y v_yw] - T_b |omega|``,
  each term ``<= 0`` by the sign properties of the tyre.
* Integration: semi-implicit Euler per sub-step (at most 1 ms). Velocities
  explicitly from the forces at the start of the step, poses from the mean of
  the old and new velocities (midpoint rule), and the stiff wheel-spin equation linearly
  implicit with the tyre's secant slip stiffness,
  ``omega+ = omega + h omega_dot / (1 + h R^2 mu F_z k_s / (J v_d))``, which is
  stable at any speed (the explicit wheel mode near 5 m/s would need steps of
  about 0.3 ms on an SUV). First order, tested against a tight-tolerance
  ODE solver.
* Brake torque never spins a wheel backwards: a step that would carry a
  braked wheel through zero stops it at zero, and a wheel at rest stays there
  while the brake torque exceeds the tyre's torque (static holding).
* Standstill: once both wheels are held at rest by the brakes and the CG speed
  is below :data:`STANDSTILL_SPEED_MPS`, the body velocities are set to zero
  (the tyre would otherwise take the last few mm/s away exponentially). With
  zero velocities every force is zero, so the car stays exactly at rest.
* Brake capacity: :data:`BRAKE_CAPACITY_G` times ``m g R`` in total, enough to
  lock either axle on ``mu = 1.2`` for every vehicle class; brake pressure
  rises linearly to its demand at ``T_max / brake_buildup_s`` and releases at
  once.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass

import numpy as np

from espp_traffic.types import Command, EgoState, Longitudinal
from espp_traffic.vehicle.abs import AbsParams, abs_brake_torque
from espp_traffic.vehicle.params import G_MPS2, VehicleParams
from espp_traffic.vehicle.tyre import TyreShape, combined_slip

BLEND_SPEED_MPS = 2.0
"""Speed ``v_b`` of the dynamic-to-kinematic blend (slip denominator floor)."""
BLEND_WIDTH_MPS = 0.4
"""Width ``v_w`` of the tanh blend."""
BRAKE_CAPACITY_G = 1.8
"""Total brake torque capacity as a multiple of ``m g R``."""
STANDSTILL_SPEED_MPS = 0.05
"""CG speed below which a car with both wheels held by the brakes is at rest."""
DRIVE_ACCEL_MAX_MPS2 = 4.0
"""Largest acceleration the drive train delivers (ACCEL and HOLD_SPEED)."""
MU_RANGE = (0.05, 1.5)
"""Road friction coefficients the model accepts."""
MAX_SUBSTEP_S = 1e-3

_HOLD_KP_1PS = 2.0  # HOLD_SPEED: proportional gain (1/s) on the speed error
_HOLD_KI_1PS2 = 1.0  # HOLD_SPEED: integral gain (1/s^2); double pole at -1 1/s
_HOLD_INT_LIMIT_MS = 4.0  # anti-windup bound of the speed-error integral (m)
_ACCEL_KV_1PS = 2.0  # ACCEL: feedback gain on the integrated reference speed (1/s)
_ACCEL_VREF_BAND_MPS = 1.0  # ACCEL: reference kept within this band of v_x
_BLEND_CUT_MPS = BLEND_SPEED_MPS + 10.0 * BLEND_WIDTH_MPS  # w = 1 to 2e-9 beyond


class State(enum.IntEnum):
    """Named indices of the plant state vector."""

    X = 0  # CG x in the road frame (m)
    Y = 1  # CG y in the road frame (m)
    PSI = 2  # heading (rad)
    VX = 3  # body-frame longitudinal velocity (m/s)
    VY = 4  # body-frame lateral velocity (m/s)
    R = 5  # yaw rate (rad/s)
    OMEGA_F = 6  # front axle spin speed (rad/s)
    OMEGA_R = 7  # rear axle spin speed (rad/s)
    DELTA = 8  # front road-wheel steer angle (rad)


N_STATES = len(State)


def _finite(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")


@dataclass(frozen=True, slots=True)
class PlantInput:
    """Actuator-level inputs of the plant.

    ``brake_torque_*_nm`` are per-axle magnitudes (``>= 0``) acting against the
    wheel's spin; ``drive_torque_nm`` acts on the rear axle (negative is engine
    braking).
    """

    steer_rate_radps: float = 0.0
    brake_torque_front_nm: float = 0.0
    brake_torque_rear_nm: float = 0.0
    drive_torque_nm: float = 0.0

    def __post_init__(self) -> None:
        for name in ("steer_rate_radps", "drive_torque_nm"):
            _finite(name, getattr(self, name))
        for name in ("brake_torque_front_nm", "brake_torque_rear_nm"):
            value = getattr(self, name)
            _finite(name, value)
            if value < 0.0:
                raise ValueError(f"{name}: must be >= 0 (a magnitude), got {value}")


@dataclass(frozen=True, slots=True)
class PlantState:
    """Named snapshot of the plant state."""

    x_m: float
    y_m: float
    psi_rad: float
    vx_mps: float
    vy_mps: float
    r_radps: float
    omega_f_radps: float
    omega_r_radps: float
    delta_rad: float

    def as_array(self) -> np.ndarray:
        """State vector ordered by :class:`State`."""
        return np.array(
            [
                self.x_m,
                self.y_m,
                self.psi_rad,
                self.vx_mps,
                self.vy_mps,
                self.r_radps,
                self.omega_f_radps,
                self.omega_r_radps,
                self.delta_rad,
            ]
        )

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx_mps, self.vy_mps)


@dataclass(frozen=True, slots=True)
class PlantDiagnostics:
    """Tyre and brake quantities at the current state.

    ``force_ratio_*`` is ``|F| / (mu F_z)`` of the axle. ``tyre_saturated`` is
    True when either axle is above 0.95 of its friction limit or past its peak
    (normalised combined slip above 1). ``abs_active``: the ABS cut the brake
    torque of an axle in the last sub-step.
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


class _Consts:
    """Parameter-derived constants of one (vehicle, mu) pair, as plain floats."""

    __slots__ = (
        "brake_max_f",
        "brake_max_r",
        "drive_accel_max",
        "fzf0",
        "fzr0",
        "g",
        "h",
        "iz",
        "jf",
        "jr",
        "k_lt",
        "l",
        "lf",
        "lr",
        "m",
        "m_eff",
        "max_rate",
        "max_steer",
        "mu",
        "params",
        "peak_f",
        "peak_r",
        "rw",
        "shape_f",
        "shape_r",
    )

    def __init__(self, params: VehicleParams, mu: float) -> None:
        self.params = params
        self.mu = float(mu)
        self.m = params.mass_kg
        self.iz = params.yaw_inertia_kgm2
        self.lf = params.lf_m
        self.lr = params.lr_m
        self.l = params.wheelbase_m
        self.h = params.h_cg_m
        self.g = G_MPS2
        self.rw = params.wheel_radius_m
        self.jf = params.wheel_inertia_kgm2
        self.jr = params.wheel_inertia_kgm2
        self.fzf0 = params.static_load_front_n
        self.fzr0 = params.static_load_rear_n
        self.k_lt = self.m * self.h / self.l
        self.m_eff = self.m + (self.jf + self.jr) / self.rw**2
        front = TyreShape.from_params(params.tyre_front)
        rear = TyreShape.from_params(params.tyre_rear)
        self.shape_f = front.as_tuple()
        self.shape_r = rear.as_tuple()
        self.peak_f = front.peak_slip_ratio
        self.peak_r = rear.peak_slip_ratio
        t_max = BRAKE_CAPACITY_G * self.m * G_MPS2 * self.rw
        self.brake_max_f = params.brake_front_share * t_max
        self.brake_max_r = (1.0 - params.brake_front_share) * t_max
        # rear-drive traction limit a <= mu g l_f / (L - mu h), with 10 % margin
        denom = max(self.l - self.mu * self.h, 0.1 * self.l)
        traction = 0.9 * self.mu * G_MPS2 * self.lf / denom
        self.drive_accel_max = min(DRIVE_ACCEL_MAX_MPS2, traction)
        self.max_steer = params.max_steer_rad
        self.max_rate = params.max_steer_rate_radps


def _check_mu(mu: float) -> None:
    if not (isinstance(mu, int | float) and math.isfinite(mu)):
        raise ValueError(f"mu: must be a finite number, got {mu!r}")
    lo, hi = MU_RANGE
    if not lo <= mu <= hi:
        raise ValueError(f"mu: must lie in [{lo}, {hi}], got {mu}")


@functools.lru_cache(maxsize=128)
def _consts(params: VehicleParams, mu: float) -> _Consts:
    _check_mu(mu)
    return _Consts(params, mu)


def _slip_speed(v_mps: float) -> float:
    """Slip denominator ``v_d``: ``|v|`` blended to ``v_b`` at low speed."""
    a = v_mps if v_mps >= 0.0 else -v_mps
    if a >= _BLEND_CUT_MPS:
        return a
    w = 0.5 * (math.tanh((a - BLEND_SPEED_MPS) / BLEND_WIDTH_MPS) + 1.0)
    return w * a + (1.0 - w) * BLEND_SPEED_MPS


def _core(
    c: _Consts, vx: float, vy: float, r: float, wf: float, wr: float, delta: float
) -> tuple[float, ...]:
    """Tyre forces and body accelerations at one state (the shared physics).

    Returns
    -------
    tuple
        ``(ax, ay, r_dot, fxf, fxr, fzf, fzr, sig_f, sig_r, kf, kr, af, ar,
        den_f, den_r, vxf, sf, sr, nf, nr)``: body-frame CG accelerations
        (``ax = v_x_dot - v_y r``, ``ay = v_y_dot + v_x r``), yaw acceleration,
        longitudinal tyre forces in the wheel frames, normal loads, wheel-spin
        stiffnesses ``R^2 mu F_z k_s / (J v_d)`` (1/s), slip ratios, slip angles,
        slip denominators, front wheel-centre speed along the wheel, normalised
        combined slips and force ratios ``|F| / (mu F_z)``.
    """
    mu = c.mu
    cd = math.cos(delta)
    sd = math.sin(delta)
    # wheel-centre velocities in the wheel frames
    vy_f = vy + c.lf * r
    vxf = vx * cd + vy_f * sd
    vyf = -vx * sd + vy_f * cd
    vyr = vy - c.lr * r
    den_f = _slip_speed(vxf)
    den_r = _slip_speed(vx)
    rw = c.rw
    kf = (rw * wf - vxf) / den_f
    kr = (rw * wr - vx) / den_r
    af = -math.atan(vyf / den_f)
    ar = -math.atan(vyr / den_r)
    pxf, pyf, secf, sf = combined_slip(kf, af, c.shape_f)
    pxr, pyr, secr, sr = combined_slip(kr, ar, c.shape_r)
    # body-x force per newton of normal load, then the exact load-transfer solve
    gxf = mu * (pxf * cd - pyf * sd)
    gxr = mu * pxr
    k_lt = c.k_lt
    ax = (c.fzf0 * gxf + c.fzr0 * gxr) / (c.m + k_lt * (gxf - gxr))
    fzf = c.fzf0 - k_lt * ax  # load transfer: F_zf = m g l_r / L - m a_x h / L
    fzr = c.fzr0 + k_lt * ax
    if fzf < 0.0:
        fzf = 0.0
    if fzr < 0.0:
        fzr = 0.0
    muf = mu * fzf
    mur = mu * fzr
    fxf = muf * pxf
    fyf = muf * pyf
    fxr = mur * pxr
    fyr = mur * pyr
    fy_front_body = fxf * sd + fyf * cd
    ay = (fy_front_body + fyr) / c.m
    r_dot = (c.lf * fy_front_body - c.lr * fyr) / c.iz
    sig_f = rw * rw * muf * secf / (c.jf * den_f)
    sig_r = rw * rw * mur * secr / (c.jr * den_r)
    nf = math.sqrt(pxf * pxf + pyf * pyf)
    nr = math.sqrt(pxr * pxr + pyr * pyr)
    return (
        ax,
        ay,
        r_dot,
        fxf,
        fxr,
        fzf,
        fzr,
        sig_f,
        sig_r,
        kf,
        kr,
        af,
        ar,
        den_f,
        den_r,
        vxf,
        sf,
        sr,
        nf,
        nr,
    )


def _wheel_accel(omega: float, net_nm: float, brake_nm: float, inertia: float) -> float:
    """Spin acceleration with Coulomb brake torque (static hold at ``omega = 0``)."""
    if brake_nm == 0.0:
        return net_nm / inertia
    if omega > 0.0:
        return (net_nm - brake_nm) / inertia
    if omega < 0.0:
        return (net_nm + brake_nm) / inertia
    if net_nm > brake_nm:
        return (net_nm - brake_nm) / inertia
    if net_nm < -brake_nm:
        return (net_nm + brake_nm) / inertia
    return 0.0


def derivatives(x: np.ndarray, u: PlantInput, params: VehicleParams, mu: float) -> np.ndarray:
    """State derivative ``dx/dt = f(x, u, p)`` of the plant (pure function).

    Parameters
    ----------
    x
        State vector of length 9, ordered by :class:`State`.
    u
        Actuator inputs.
    params
        Vehicle parameters.
    mu
        Road friction coefficient, in :data:`MU_RANGE`.

    Returns
    -------
    numpy.ndarray
        ``dx/dt``, ordered by :class:`State`.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (N_STATES,):
        raise ValueError(f"x: must have shape ({N_STATES},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x: every state must be finite")
    c = _consts(params, float(mu))
    vals = [float(v) for v in x]
    psi, vx, vy, r = vals[State.PSI], vals[State.VX], vals[State.VY], vals[State.R]
    wf, wr, delta = vals[State.OMEGA_F], vals[State.OMEGA_R], vals[State.DELTA]
    res = _core(c, vx, vy, r, wf, wr, delta)
    ax, ay, r_dot, fxf, fxr = res[0], res[1], res[2], res[3], res[4]
    dx = np.empty(N_STATES)
    cp, sp = math.cos(psi), math.sin(psi)
    dx[State.X] = vx * cp - vy * sp
    dx[State.Y] = vx * sp + vy * cp
    dx[State.PSI] = r
    dx[State.VX] = ax + vy * r
    dx[State.VY] = ay - vx * r
    dx[State.R] = r_dot
    dx[State.OMEGA_F] = _wheel_accel(wf, -c.rw * fxf, u.brake_torque_front_nm, c.jf)
    dx[State.OMEGA_R] = _wheel_accel(
        wr, u.drive_torque_nm - c.rw * fxr, u.brake_torque_rear_nm, c.jr
    )
    dx[State.DELTA] = u.steer_rate_radps
    return dx


def kinetic_energy_j(x: np.ndarray | PlantState, params: VehicleParams) -> float:
    """Kinetic energy: translation, yaw and wheel spin (J)."""
    v = x.as_array() if isinstance(x, PlantState) else np.asarray(x, dtype=float)
    return 0.5 * (
        params.mass_kg * (v[State.VX] ** 2 + v[State.VY] ** 2)
        + params.yaw_inertia_kgm2 * v[State.R] ** 2
        + params.wheel_inertia_kgm2 * (v[State.OMEGA_F] ** 2 + v[State.OMEGA_R] ** 2)
    )


def _integrate(
    c: _Consts,
    h: float,
    s: list[float],
    res: tuple[float, ...],
    rate: float,
    tbf: float,
    tbr: float,
    td: float,
) -> list[float]:
    """One semi-implicit Euler sub-step from ``s`` with forces ``res = _core(s)``."""
    x, y, psi, vx, vy, r, wf, wr, d = s
    ax, ay, r_dot, fxf, fxr = res[0], res[1], res[2], res[3], res[4]
    wf_dot = _wheel_accel(wf, -c.rw * fxf, tbf, c.jf)
    wr_dot = _wheel_accel(wr, td - c.rw * fxr, tbr, c.jr)
    wf1 = wf + h * wf_dot / (1.0 + h * res[7])
    wr1 = wr + h * wr_dot / (1.0 + h * res[8])
    # a brake never spins a wheel backwards: stop it at zero instead
    if tbf > 0.0 and (wf1 < 0.0 <= wf or wf1 > 0.0 >= wf):
        wf1 = 0.0
    if tbr > 0.0 and (wr1 < 0.0 <= wr or wr1 > 0.0 >= wr):
        wr1 = 0.0
    vx1 = vx + h * (ax + vy * r)
    vy1 = vy + h * (ay - vx * r)
    r1 = r + h * r_dot
    if (
        wf1 == 0.0
        and wr1 == 0.0
        and tbf + tbr > 0.0
        and vx1 * vx1 + vy1 * vy1 < STANDSTILL_SPEED_MPS * STANDSTILL_SPEED_MPS
    ):
        vx1 = vy1 = r1 = 0.0
    d1 = d + h * rate
    ms = c.max_steer
    if d1 > ms:
        d1 = ms
    elif d1 < -ms:
        d1 = -ms
    # poses by the midpoint of the old and new velocities (second order in h)
    psi1 = psi + 0.5 * h * (r + r1)
    psi_m = 0.5 * (psi + psi1)
    cp = math.cos(psi_m)
    sp = math.sin(psi_m)
    vxm = 0.5 * (vx + vx1)
    vym = 0.5 * (vy + vy1)
    return [
        x + h * (vxm * cp - vym * sp),
        y + h * (vxm * sp + vym * cp),
        psi1,
        vx1,
        vy1,
        r1,
        wf1,
        wr1,
        d1,
    ]


class VehicleModel:
    """The sub-stepped plant with its steering actuator, speed controller and ABS.

    Parameters
    ----------
    params
        Vehicle parameters.
    mu
        Road friction coefficient, in :data:`MU_RANGE`.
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
    Longitudinal controller (inside every sub-step; gains are choices):

    * ``HOLD_SPEED``: PI on the speed error (2 1/s, 1 1/s^2, conditional
      integration against wind-up)
      gives an acceleration demand; torque ``T = R m_eff a`` with
      ``m_eff = m + (J_f + J_r) / R^2``. Target ``cmd.target_speed_mps``, or
      the speed when HOLD_SPEED began if that is None.
    * ``ACCEL``: ``a = cmd.accel_mps2`` clipped to ``[-mu g, a_drive]``;
      ``T = R (m_eff a + m k_v (v_ref - v_x))`` with ``v_ref`` the integral of
      ``a`` (kept within 1 m/s of ``v_x``), ``k_v = 2`` 1/s.
    * ``FULL_BRAKE``: the full brake capacity, ABS active.

    A positive ``T`` is drive torque on the rear axle; a negative one is brake
    torque split by ``brake_front_share``. Brake demands pass the pressure ramp
    and then the ABS (which acts on every brake application).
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
            _finite(name, value)
        if not 0.0 <= speed_mps <= 60.0:
            raise ValueError(f"speed_mps: must lie in [0, 60] m/s, got {speed_mps}")
        if not 0.0 < substep_s <= MAX_SUBSTEP_S:
            raise ValueError(f"substep_s: must lie in (0, {MAX_SUBSTEP_S}] s, got {substep_s}")
        self.params = params
        self.mu = float(mu)
        self.abs_params = abs_params if abs_params is not None else AbsParams()
        self._c = _consts(params, self.mu)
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
        self._mode: Longitudinal | None = None
        self._hold_latched_mps = float(speed_mps)
        self._hold_int = 0.0
        self._v_ref = float(speed_mps)
        self._brake_f = 0.0  # brake torque after the pressure ramp (N m)
        self._brake_r = 0.0
        self._last_input = (0.0, 0.0, 0.0, 0.0)
        self._abs_active = False
        self._ax = 0.0
        self._ay = 0.0

    # ------------------------------------------------------------------ views
    @property
    def state(self) -> PlantState:
        """Named snapshot of the current state."""
        return PlantState(*self._s)

    def state_vector(self) -> np.ndarray:
        """Current state vector ordered by :class:`State`."""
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
        """Tyre slips, force ratios and ABS state at the current state."""
        _, _, _, vx, vy, r, wf, wr, d = self._s
        res = _core(self._c, vx, vy, r, wf, wr, d)
        sf, sr, nf, nr = res[16], res[17], res[18], res[19]
        _, tbf, tbr, td = self._last_input
        return PlantDiagnostics(
            slip_ratio_front=res[9],
            slip_ratio_rear=res[10],
            slip_angle_front_rad=res[11],
            slip_angle_rear_rad=res[12],
            force_ratio_front=nf,
            force_ratio_rear=nr,
            normal_load_front_n=res[5],
            normal_load_rear_n=res[6],
            brake_torque_front_nm=tbf,
            brake_torque_rear_nm=tbr,
            drive_torque_nm=td,
            tyre_saturated=bool(nf > 0.95 or nr > 0.95 or sf > 1.0 or sr > 1.0),
            abs_active=self._abs_active,
        )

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
        _finite("period_s", period_s)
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
            res = _core(c, s[3], s[4], s[5], s[6], s[7], s[8])
            self._ax, self._ay = res[0], res[1]
            s = _integrate(c, h, s, res, rate, tbf, tbr, td)
        self._s = s
        self._last_input = (rate, tbf, tbr, td)
        self._abs_active = False
        self.t_s += period_s

    def advance(self, cmd: Command, period_s: float) -> None:
        """Advance by ``period_s`` under ``cmd`` in equal sub-steps of at most
        ``substep_s``, running the steering actuator, the longitudinal
        controller, the brake ramp and the ABS in every sub-step."""
        n, h = self._substeps(period_s)
        c = self._c
        mode = cmd.longitudinal
        _finite("cmd.steer_rad", cmd.steer_rad)
        s = self._s
        if mode is Longitudinal.HOLD_SPEED:
            if self._mode is not Longitudinal.HOLD_SPEED:
                self._hold_latched_mps = s[3]
                self._hold_int = 0.0
            target = cmd.target_speed_mps
            if target is None:
                target = self._hold_latched_mps
            _finite("cmd.target_speed_mps", target)
        elif mode is Longitudinal.ACCEL:
            _finite("cmd.accel_mps2", cmd.accel_mps2)
            if self._mode is not Longitudinal.ACCEL:
                self._v_ref = s[3]
            target = 0.0
        else:
            target = 0.0
        self._mode = mode

        ms, mr = c.max_steer, c.max_rate
        steer_cmd = min(max(cmd.steer_rad, -ms), ms)
        a_min = -c.mu * c.g
        a_max = c.drive_accel_max
        share = c.params.brake_front_share
        t_b = c.params.brake_buildup_s
        ramp_f = math.inf if t_b == 0.0 else c.brake_max_f / t_b * h
        ramp_r = math.inf if t_b == 0.0 else c.brake_max_r / t_b * h
        ap = self.abs_params
        gain, cutoff, frac = ap.gain_1ps, ap.cutoff_speed_mps, ap.target_fraction
        rw, jf, jr = c.rw, c.jf, c.jr
        brake_f, brake_r = self._brake_f, self._brake_r
        hold_int, v_ref = self._hold_int, self._v_ref
        accel_cmd = cmd.accel_mps2
        abs_any = False
        tbf = tbr = td = rate = 0.0
        for _ in range(n):
            vx = s[3]
            # steering actuator: rate- and angle-limited servo
            rate = (steer_cmd - s[8]) / h
            if rate > mr:
                rate = mr
            elif rate < -mr:
                rate = -mr
            # longitudinal controller -> brake demands and drive torque
            if mode is Longitudinal.FULL_BRAKE:
                dem_f, dem_r, td = c.brake_max_f, c.brake_max_r, 0.0
            else:
                if mode is Longitudinal.HOLD_SPEED:
                    err = target - vx
                    a_des = _HOLD_KP_1PS * err + _HOLD_KI_1PS2 * hold_int
                    if a_des > a_max:
                        a_des = a_max
                    elif a_des < a_min:
                        a_des = a_min
                    else:  # conditional integration: no wind-up while saturated
                        hold_int += err * h
                        if hold_int > _HOLD_INT_LIMIT_MS:
                            hold_int = _HOLD_INT_LIMIT_MS
                        elif hold_int < -_HOLD_INT_LIMIT_MS:
                            hold_int = -_HOLD_INT_LIMIT_MS
                    torque = rw * c.m_eff * a_des
                else:
                    a_des = min(max(accel_cmd, a_min), a_max)
                    v_ref += a_des * h
                    v_ref = min(
                        max(v_ref, vx - _ACCEL_VREF_BAND_MPS, 0.0), vx + _ACCEL_VREF_BAND_MPS
                    )
                    torque = rw * (c.m_eff * a_des + c.m * _ACCEL_KV_1PS * (v_ref - vx))
                if torque >= 0.0:
                    dem_f = dem_r = 0.0
                    td = torque
                else:
                    dem_f = -torque * share
                    dem_r = -torque - dem_f
                    td = 0.0
            # brake pressure build-up: linear rise, immediate release
            brake_f = min(dem_f, brake_f + ramp_f)
            brake_r = min(dem_r, brake_r + ramp_r)
            res = _core(c, vx, s[4], s[5], s[6], s[7], s[8])
            ax = res[0]
            tbf, act_f = abs_brake_torque(
                brake_f,
                res[9],
                frac * c.peak_f,
                res[3],
                res[15],
                res[13],
                ax,
                rw,
                jf,
                gain,
                cutoff,
            )
            tbr, act_r = abs_brake_torque(
                brake_r, res[10], frac * c.peak_r, res[4], vx, res[14], ax, rw, jr, gain, cutoff
            )
            abs_any = act_f or act_r
            s = _integrate(c, h, s, res, rate, tbf, tbr, td)
            self._ax, self._ay = ax, res[1]
        self._s = s
        self._brake_f, self._brake_r = brake_f, brake_r
        self._hold_int, self._v_ref = hold_int, v_ref
        self._last_input = (rate, tbf, tbr, td)
        self._abs_active = abs_any
        self.t_s += period_s
