"""Compiled sub-step loop of :meth:`espp_traffic.vehicle.model.VehicleModel.advance`.

:func:`advance_substeps` runs the ``n`` sub-steps of one control period in one
call: steering servo, longitudinal demands, brake ramp, tyre forces (D1-D7,
D10, D11), ABS, drive-train limits with traction control, and the
semi-implicit step, on a flat array of constants (:func:`kernel_constants`).
It is the same physics as the modular implementation in
:mod:`~espp_traffic.vehicle.dynamics`, :mod:`~espp_traffic.vehicle.longitudinal`,
:mod:`~espp_traffic.vehicle.abs` and :mod:`~espp_traffic.vehicle.integrator`,
which stays the reference: ``tests/vehicle/test_kernel.py`` compares the two
on randomised states and commands (1e-9). Compiled with
:func:`espp_traffic.kernels.kernel`; ``ESPP_TRAFFIC_KERNELS=reference`` makes
the model use the modular path instead.
"""

from __future__ import annotations

import math

import numpy as np

from espp_traffic.kernels import kernel
from espp_traffic.vehicle.abs import AbsParams
from espp_traffic.vehicle.dynamics import (
    _BLEND_CUT_MPS,
    BLEND_SPEED_MPS,
    BLEND_WIDTH_MPS,
    ROLLING_SPEED_MPS,
    PlantConstants,
)
from espp_traffic.vehicle.integrator import STANDSTILL_SPEED_MPS
from espp_traffic.vehicle.longitudinal import (
    ACCEL_KV_1PS,
    ACCEL_VREF_BAND_MPS,
    HOLD_INT_LIMIT_M,
    HOLD_KI_1PS2,
    HOLD_KP_1PS,
)
from espp_traffic.vehicle.tyre import _S_LINEAR

__all__ = [
    "MODE_ACCEL",
    "MODE_FULL_BRAKE",
    "MODE_HOLD",
    "advance_substeps",
    "kernel_constants",
    "tyre_saturated",
]

MODE_FULL_BRAKE = 0
MODE_HOLD = 1
MODE_ACCEL = 2

# index of each constant in the array of kernel_constants
_NAMES = [
    "mu",
    "lf",
    "lr",
    "rw",
    "jf",
    "jr",
    "m",
    "iz",
    "fzf0",
    "fzr0",
    "h_l",
    "la_f",
    "lb_f",
    "la_r",
    "lb_r",
    "d0_f",
    "d0_r",
    "d1_f",
    "d1_r",
    "d2_f",
    "d2_r",
    "drag_k",
    "roll_f",
    "brake_max_f",
    "brake_max_r",
    "a_min",
    "drive_accel_max",
    "drive_torque_max",
    "p_max",
    "max_steer",
    "max_rate",
    "m_eff",
    "front_share",
    "peak_f",
    "peak_r",
    "peak_ar",
    "bxf",
    "cxf",
    "exf",
    "kpf",
    "byf",
    "cyf",
    "eyf",
    "apf",
    "bxr",
    "cxr",
    "exr",
    "kpr",
    "byr",
    "cyr",
    "eyr",
    "apr",
    "abs_gain",
    "abs_cutoff",
    "abs_fraction",
]
_I = {name: i for i, name in enumerate(_NAMES)}


def kernel_constants(c: PlantConstants, abs_params: AbsParams) -> np.ndarray:
    """The flat constant array :func:`advance_substeps` reads (order of ``_NAMES``)."""
    values = {name: getattr(c, name) for name in _NAMES[: _I["front_share"]]}
    values["front_share"] = c.params.brake_front_share
    values["peak_f"], values["peak_r"], values["peak_ar"] = c.peak_f, c.peak_r, c.peak_ar
    for side, shape in (("f", c.shape_f), ("r", c.shape_r)):
        for key, v in zip(("bx", "cx", "ex", "kp", "by", "cy", "ey", "ap"), shape, strict=True):
            values[key + side] = v
    values["abs_gain"] = abs_params.gain_1ps
    values["abs_cutoff"] = abs_params.cutoff_speed_mps
    values["abs_fraction"] = abs_params.target_fraction
    return np.array([float(values[name]) for name in _NAMES])


@kernel
def _slip_speed(v: float) -> float:
    a = v if v >= 0.0 else -v
    if a >= _BLEND_CUT_MPS:
        return a
    w = 0.5 * (math.tanh((a - BLEND_SPEED_MPS) / BLEND_WIDTH_MPS) + 1.0)
    return w * a + (1.0 - w) * BLEND_SPEED_MPS


@kernel
def _combined(
    kappa: float,
    alpha: float,
    bx: float,
    cx: float,
    ex: float,
    kp: float,
    by: float,
    cy: float,
    ey: float,
    ap: float,
) -> tuple[float, float, float, float]:
    sx = kappa / kp
    sy = alpha / ap
    s = math.sqrt(sx * sx + sy * sy)
    if s < _S_LINEAR:
        secant = bx * cx
        return secant * kappa, by * cy * alpha, secant, s
    ux = s * kp
    tx = bx * ux
    mfx = math.sin(cx * math.atan(tx - ex * (tx - math.atan(tx))))
    uy = s * ap
    ty = by * uy
    mfy = math.sin(cy * math.atan(ty - ey * (ty - math.atan(ty))))
    secant = mfx / ux
    return secant * kappa, mfy * sy / s, secant, s


@kernel
def _wheel_accel(omega: float, net: float, brake: float, inertia: float) -> float:
    if brake == 0.0:
        return net / inertia
    if omega > 0.0:
        return (net - brake) / inertia
    if omega < 0.0:
        return (net + brake) / inertia
    if net > brake:
        return (net - brake) / inertia
    if net < -brake:
        return (net + brake) / inertia
    return 0.0


@kernel
def _abs_torque(
    demand: float,
    slip: float,
    target: float,
    fx: float,
    wheel_speed: float,
    slip_speed: float,
    ax: float,
    rw: float,
    j: float,
    gain: float,
    cutoff: float,
) -> tuple[float, bool]:
    if demand <= 0.0 or wheel_speed < cutoff:
        return demand, False
    t_abs = -rw * fx - j / rw * (ax + slip_speed * gain * (-target - slip))
    if t_abs >= demand:
        return demand, False
    return (t_abs if t_abs > 0.0 else 0.0), True


@kernel
def tyre_saturated(s: np.ndarray, k: np.ndarray, limit: float) -> bool:
    """Whether either axle is saturated at the state ``s`` (ordered by ``State``).

    :attr:`espp_traffic.vehicle.model.PlantDiagnostics.tyre_saturated` without the
    rest of the diagnostics: the force ratio ``|F| / D`` of an axle above ``limit``
    or its normalised combined slip above 1, from the slips of
    :func:`~espp_traffic.vehicle.dynamics.tyre_forces` (D1-D4), computed with its
    operations in its order.
    """
    lf, lr, rw = k[1], k[2], k[3]
    bxf, cxf, exf, kpf, byf, cyf, eyf, apf = k[36], k[37], k[38], k[39], k[40], k[41], k[42], k[43]
    bxr, cxr, exr, kpr, byr, cyr, eyr, apr = k[44], k[45], k[46], k[47], k[48], k[49], k[50], k[51]
    vx, vy, r, wf, wr, d = s[3], s[4], s[5], s[6], s[7], s[8]
    cd = math.cos(d)
    sd = math.sin(d)
    vy_f = vy + lf * r
    vxf = vx * cd + vy_f * sd
    vyf = -vx * sd + vy_f * cd
    vyr = vy - lr * r
    den_f = _slip_speed(vxf)
    den_r = _slip_speed(vx)
    kf = (rw * wf - vxf) / den_f
    kr = (rw * wr - vx) / den_r
    af = -math.atan(vyf / den_f)
    ar = -math.atan(vyr / den_r)
    pxf, pyf, _, sf = _combined(kf, af, bxf, cxf, exf, kpf, byf, cyf, eyf, apf)
    pxr, pyr, _, sr = _combined(kr, ar, bxr, cxr, exr, kpr, byr, cyr, eyr, apr)
    nf = math.sqrt(pxf * pxf + pyf * pyf)
    nr = math.sqrt(pxr * pxr + pyr * pyr)
    return nf > limit or nr > limit or sf > 1.0 or sr > 1.0


@kernel
def advance_substeps(
    s: np.ndarray,
    ctrl: np.ndarray,
    k: np.ndarray,
    mode: int,
    target_mps: float,
    accel_cmd: float,
    steer_cmd: float,
    n: int,
    h: float,
    rise_f: float,
    rise_r: float,
) -> tuple[float, float, float, float, float, float, bool]:
    """Run ``n`` sub-steps of ``h`` in place on ``s`` (the state, ordered by
    ``State``) and ``ctrl`` (``[hold integral, ACCEL reference speed, ramp
    front, ramp rear]``). Returns ``(a_x, a_y, steer rate, front brake, rear
    brake, drive torque, abs active)`` of the last sub-step (the flag: any)."""
    mu, lf, lr, rw = k[0], k[1], k[2], k[3]
    jf, jr, m, iz = k[4], k[5], k[6], k[7]
    fzf0, fzr0, hl = k[8], k[9], k[10]
    la_f, lb_f, la_r, lb_r = k[11], k[12], k[13], k[14]
    d0_f, d0_r, d1_f, d1_r, d2_f, d2_r = k[15], k[16], k[17], k[18], k[19], k[20]
    drag_k, roll_f = k[21], k[22]
    brake_max_f, brake_max_r, a_min, a_max = k[23], k[24], k[25], k[26]
    t_drive_max, p_max, max_steer, max_rate, m_eff = k[27], k[28], k[29], k[30], k[31]
    front_share, peak_f, peak_r, peak_ar = k[32], k[33], k[34], k[35]
    bxf, cxf, exf, kpf, byf, cyf, eyf, apf = k[36], k[37], k[38], k[39], k[40], k[41], k[42], k[43]
    bxr, cxr, exr, kpr, byr, cyr, eyr, apr = k[44], k[45], k[46], k[47], k[48], k[49], k[50], k[51]
    gain, cutoff, frac = k[52], k[53], k[54]
    x, y, psi, vx, vy, r, wf, wr, d = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    integral, v_ref, ramp_f, ramp_r = ctrl[0], ctrl[1], ctrl[2], ctrl[3]
    ax = ay = rate = tbf = tbr = td = 0.0
    abs_any = False
    for _ in range(n):
        # steering servo
        rate = (steer_cmd - d) / h
        if rate > max_rate:
            rate = max_rate
        elif rate < -max_rate:
            rate = -max_rate
        # longitudinal demands
        if mode == MODE_FULL_BRAKE:
            dem_f, dem_r, td = brake_max_f, brake_max_r, 0.0
        else:
            if mode == MODE_HOLD:
                err = target_mps - vx
                a_des = HOLD_KP_1PS * err + HOLD_KI_1PS2 * integral
                if a_des > a_max:
                    a_des = a_max
                elif a_des < a_min:
                    a_des = a_min
                else:
                    integral = integral + err * h
                    if integral > HOLD_INT_LIMIT_M:
                        integral = HOLD_INT_LIMIT_M
                    elif integral < -HOLD_INT_LIMIT_M:
                        integral = -HOLD_INT_LIMIT_M
                torque = rw * m_eff * a_des
            else:
                a_des = min(max(accel_cmd, a_min), a_max)
                v_new = v_ref + a_des * h
                v_ref = min(max(v_new, vx - ACCEL_VREF_BAND_MPS, 0.0), vx + ACCEL_VREF_BAND_MPS)
                load = drag_k * vx * (vx if vx >= 0.0 else -vx)
                if vx != 0.0:
                    load += roll_f * math.tanh(vx / ROLLING_SPEED_MPS)
                torque = rw * (m_eff * a_des + load + m * ACCEL_KV_1PS * (v_ref - vx))
                if accel_cmd > a_max and torque > 0.0:
                    torque = math.inf
            if torque >= 0.0:
                dem_f, dem_r, td = 0.0, 0.0, torque
            else:
                dem_f = -torque * front_share
                dem_r = -torque - dem_f
                td = 0.0
        # brake ramp
        ramp_f = min(dem_f, ramp_f + rise_f)
        ramp_r = min(dem_r, ramp_r + rise_r)
        # tyre forces (D1-D7, D10, D11)
        cd = math.cos(d)
        sd = math.sin(d)
        vy_f = vy + lf * r
        vxf = vx * cd + vy_f * sd
        vyf = -vx * sd + vy_f * cd
        vyr = vy - lr * r
        den_f = _slip_speed(vxf)
        den_r = _slip_speed(vx)
        kf = (rw * wf - vxf) / den_f
        kr = (rw * wr - vx) / den_r
        af = -math.atan(vyf / den_f)
        ar = -math.atan(vyr / den_r)
        pxf, pyf, secf, _ = _combined(kf, af, bxf, cxf, exf, kpf, byf, cyf, eyf, apf)
        pxr, pyr, secr, _ = _combined(kr, ar, bxr, cxr, exr, kpr, byr, cyr, eyr, apr)
        qf = pxf * cd - pyf * sd
        qr = pxr
        c0 = qf * d0_f + qr * d0_r
        c1 = qr * d1_r - qf * d1_f - 1.0
        c2 = qf * d2_f + qr * d2_r
        disc = c1 * c1 - 4.0 * c2 * c0
        fx_sum = 2.0 * c0 / (math.sqrt(disc) - c1) if disc > 0.0 else -c0 / c1
        fzf = fzf0 - hl * fx_sum
        fzr = fzr0 + hl * fx_sum
        if fzf < 0.0:
            fzf = 0.0
        if fzr < 0.0:
            fzr = 0.0
        muf = mu * fzf * (la_f + lb_f * fzf)
        mur = mu * fzr * (la_r + lb_r * fzr)
        if muf < 0.0:
            muf = 0.0
        if mur < 0.0:
            mur = 0.0
        fxf = muf * pxf
        fyf = muf * pyf
        fxr = mur * pxr
        fyr = mur * pyr
        res = drag_k * vx * (vx if vx >= 0.0 else -vx)
        if vx != 0.0:
            res += roll_f * math.tanh(vx / ROLLING_SPEED_MPS)
        ax = (fxf * cd - fyf * sd + fxr - res) / m
        fy_front_body = fxf * sd + fyf * cd
        ay = (fy_front_body + fyr) / m
        r_dot = (lf * fy_front_body - lr * fyr) / iz
        sig_f = rw * rw * muf * secf / (jf * den_f)
        sig_r = rw * rw * mur * secr / (jr * den_r)
        # ABS
        tbf, cut_f = _abs_torque(
            ramp_f, kf, frac * peak_f, fxf, vxf, den_f, ax, rw, jf, gain, cutoff
        )
        tbr, cut_r = _abs_torque(
            ramp_r, kr, frac * peak_r, fxr, vx, den_r, ax, rw, jr, gain, cutoff
        )
        abs_any = abs_any or cut_f or cut_r
        # drive train limits and traction control
        if td > 0.0:
            t = td if td < t_drive_max else t_drive_max
            if wr * t > p_max:
                t = p_max / wr
            sy = ar / peak_ar
            room = 1.0 - sy * sy
            kappa_t = frac * peak_r * math.sqrt(room) if room > 0.0 else 0.0
            t_tcs = rw * fxr + jr / rw * (ax + den_r * gain * (kappa_t - kr))
            if t_tcs < t:
                t = t_tcs
            td = t if t > 0.0 else 0.0
        # semi-implicit step
        wf_dot = _wheel_accel(wf, -rw * fxf, tbf, jf)
        wr_dot = _wheel_accel(wr, td - rw * fxr, tbr, jr)
        wf1 = wf + h * wf_dot / (1.0 + h * sig_f)
        wr1 = wr + h * wr_dot / (1.0 + h * sig_r)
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
        if d1 > max_steer:
            d1 = max_steer
        elif d1 < -max_steer:
            d1 = -max_steer
        psi1 = psi + 0.5 * h * (r + r1)
        psi_m = 0.5 * (psi + psi1)
        cp = math.cos(psi_m)
        sp = math.sin(psi_m)
        vxm = 0.5 * (vx + vx1)
        vym = 0.5 * (vy + vy1)
        x = x + h * (vxm * cp - vym * sp)
        y = y + h * (vxm * sp + vym * cp)
        psi, vx, vy, r, wf, wr, d = psi1, vx1, vy1, r1, wf1, wr1, d1
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8] = x, y, psi, vx, vy, r, wf, wr, d
    ctrl[0], ctrl[1], ctrl[2], ctrl[3] = integral, v_ref, ramp_f, ramp_r
    return ax, ay, rate, tbf, tbr, td, abs_any
