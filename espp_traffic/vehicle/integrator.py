"""One semi-implicit Euler sub-step of the plant (at most :data:`MAX_SUBSTEP_S`).

Velocities explicitly from the forces at the start of the step
(:func:`~espp_traffic.vehicle.dynamics.tyre_forces`), poses from the mean of
the old and new velocities (midpoint rule), and the stiff wheel-spin equation
(D8) linearly implicit with the tyre's secant slip stiffness (D10),

.. math::

    \\omega^+ = \\omega + \\frac{h \\dot\\omega}{1 + h \\sigma},
    \\qquad \\sigma = \\frac{R^2 \\mu F_z k_s}{J v_d},

which is stable at any speed (the explicit wheel mode near 5 m/s would need
steps of about 0.3 ms on an SUV). First order, tested against a
tight-tolerance ODE solver.

* Brake torque never spins a wheel backwards: a step that would carry a
  braked wheel through zero stops it at zero, and a wheel at rest stays there
  while the brake torque exceeds the tyre's torque (static holding, D8).
* Standstill: once both wheels are held at rest by the brakes and the CG speed
  is below :data:`STANDSTILL_SPEED_MPS`, the body velocities are set to zero
  (the tyre would otherwise take the last few mm/s away exponentially). With
  zero velocities every force is zero, so the car stays exactly at rest.
* The steer angle integrates the actuator's rate and is clipped to
  ``VehicleParams.max_steer_rad``.
"""

from __future__ import annotations

import math

from espp_traffic.vehicle.dynamics import PlantConstants, TyreForces, wheel_accel

__all__ = ["MAX_SUBSTEP_S", "STANDSTILL_SPEED_MPS", "semi_implicit_step"]

MAX_SUBSTEP_S = 1e-3
"""Largest integration sub-step (s)."""
STANDSTILL_SPEED_MPS = 0.05
"""CG speed below which a car with both wheels held by the brakes is at rest."""


def semi_implicit_step(
    c: PlantConstants,
    h: float,
    s: list[float],
    f: TyreForces,
    rate: float,
    tbf: float,
    tbr: float,
    td: float,
) -> list[float]:
    """One sub-step of length ``h`` from state ``s`` with forces ``f = tyre_forces(s)``.

    ``rate`` is the steer rate, ``tbf``/``tbr`` the brake torque magnitudes,
    ``td`` the rear drive torque held over the step. Returns the new state list
    ordered by :class:`~espp_traffic.vehicle.dynamics.State`.
    """
    x, y, psi, vx, vy, r, wf, wr, d = s
    wf_dot = wheel_accel(wf, -c.rw * f.fx_front_n, tbf, c.jf)  # (D8)
    wr_dot = wheel_accel(wr, td - c.rw * f.fx_rear_n, tbr, c.jr)  # (D8)
    wf1 = wf + h * wf_dot / (1.0 + h * f.spin_stiffness_front_1ps)  # linearly implicit (D10)
    wr1 = wr + h * wr_dot / (1.0 + h * f.spin_stiffness_rear_1ps)
    # a brake never spins a wheel backwards: stop it at zero instead
    if tbf > 0.0 and (wf1 < 0.0 <= wf or wf1 > 0.0 >= wf):
        wf1 = 0.0
    if tbr > 0.0 and (wr1 < 0.0 <= wr or wr1 > 0.0 >= wr):
        wr1 = 0.0
    vx1 = vx + h * (f.ax_mps2 + vy * r)  # (D7): v_x_dot = a_x + v_y r
    vy1 = vy + h * (f.ay_mps2 - vx * r)  # (D7): v_y_dot = a_y - v_x r
    r1 = r + h * f.r_dot_radps2  # (D7)
    if (
        wf1 == 0.0
        and wr1 == 0.0
        and tbf + tbr > 0.0
        and vx1 * vx1 + vy1 * vy1 < STANDSTILL_SPEED_MPS * STANDSTILL_SPEED_MPS
    ):
        vx1 = vy1 = r1 = 0.0
    d1 = d + h * rate  # (D9)
    ms = c.max_steer
    if d1 > ms:
        d1 = ms
    elif d1 < -ms:
        d1 = -ms
    # poses by the midpoint of the old and new velocities (second order in h)
    psi1 = psi + 0.5 * h * (r + r1)  # (D9)
    psi_m = 0.5 * (psi + psi1)
    cp = math.cos(psi_m)
    sp = math.sin(psi_m)
    vxm = 0.5 * (vx + vx1)
    vym = 0.5 * (vy + vy1)
    return [
        x + h * (vxm * cp - vym * sp),  # (D9)
        y + h * (vxm * sp + vym * cp),  # (D9)
        psi1,
        vx1,
        vy1,
        r1,
        wf1,
        wr1,
        d1,
    ]
