r"""Prediction model of the lateral MPC (paper Sec. V, Eq. 22-25).

The 2-DOF linear bicycle of Eq. (22)-(23) with state
:math:`x = [Y, \beta, \psi, \dot\psi]^T` (:class:`LateralState`) and input the
front road-wheel angle :math:`u = \delta_f`, discretised as printed in
Eq. (24)-(25) (forward Euler, sampling time :math:`T_s`):

.. math::

    A = \begin{bmatrix}
        1 & T_s V & T_s V & 0 \\
        0 & 1 - T_s \frac{C_r + C_f}{m V} & 0 & T_s \frac{C_r l_r - C_f l_f}{m V^2} - T_s \\
        0 & 0 & 1 & T_s \\
        0 & T_s \frac{C_r l_r - C_f l_f}{I_z} & 0 & 1 - T_s \frac{C_r l_r^2 + C_f l_f^2}{I_z V}
    \end{bmatrix},\qquad
    B = \begin{bmatrix} 0 \\ T_s \frac{C_f}{m V} \\ 0 \\ T_s \frac{C_f l_f}{I_z} \end{bmatrix}.

The first row is the paper's small-angle kinematics
:math:`Y_{k+1} = Y_k + T_s V (\beta_k + \psi_k)`. ``A`` and ``B`` are rebuilt
at every call from the current speed ``V``, which falls under braking.

Low speed (the paper is silent). The matrices divide by ``V`` and the
sideslip and yaw-rate modes decay at rates :math:`k_\beta = (C_f + C_r)/(mV)`
and :math:`k_r = (C_f l_f^2 + C_r l_r^2)/(I_z V)` (about ``204 / V`` 1/s for
the sedan), so forward Euler loses accuracy once :math:`T_s \max(k_\beta,
k_r)` nears 1 and is unstable beyond 2 (backward Euler stays stable at any
speed: Ge et al., IEEE IV 2021). :func:`discrete_lateral_model` therefore
uses the printed forward-Euler matrices while :math:`T_s \max(k_\beta, k_r)
\le` ``forward_euler_max_decay`` (0.5 by default: about 4 m/s for the sedan)
and switches to backward Euler below, :math:`A = (I - T_s A_c)^{-1}`,
:math:`B = T_s A B_c`, whose eigenvalues lie inside the unit circle at any
speed.

Cornering stiffnesses are the axle values
``VehicleParams.cornering_stiffness_n_per_rad(mu)`` (the Magic Formula slope
at zero slip and static load) with the controller's ``mu``, so the model
matches the plant's linearisation on that road.

Prediction (:func:`free_and_step_responses`): with the input held after the
control horizon, the unit step response :math:`S_m = \sum_{l=0}^{m-1} A^l B`
and the free response :math:`f_k = A^k x_0 + S_k u_{-1}` give
:math:`x_k = f_k + \sum_{i=0}^{k-1} S_{k-i} \Delta u_i` (Eq. 30a, 30e).
"""

from __future__ import annotations

import enum
import math

import numpy as np

from espp_traffic.vehicle.params import VehicleParams

__all__ = [
    "N_LATERAL_STATES",
    "LateralState",
    "discrete_lateral_model",
    "free_and_step_responses",
]


class LateralState(enum.IntEnum):
    """Named indices of the MPC's state ``x = [Y, beta, psi, psi_dot]``."""

    Y = 0  # CG lateral position (m)
    BETA = 1  # sideslip at the CG (rad)
    PSI = 2  # heading (rad)
    R = 3  # yaw rate (rad/s)


N_LATERAL_STATES = len(LateralState)


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a positive finite number, got {value!r}")


def discrete_lateral_model(
    vehicle: VehicleParams,
    speed_mps: float,
    t_s: float,
    *,
    mu: float = 1.0,
    forward_euler_max_decay: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Discrete ``A``, ``B`` of the 2-DOF bicycle at speed ``V``.

    Forward Euler as printed in Eq. (24)-(25) while
    ``t_s * max(k_beta, k_r) <= forward_euler_max_decay`` with
    ``k_beta = (C_f + C_r) / (m V)``, ``k_r = (C_f l_f^2 + C_r l_r^2) / (I_z V)``;
    otherwise backward Euler ``A = (I - t_s A_c)^-1``, ``B = t_s A B_c`` of the
    continuous model (Eq. 22-23 with the kinematics ``Y' = V (beta + psi)``,
    ``psi' = r``).

    Returns
    -------
    A : (4, 4) ndarray
    B : (4,) ndarray
    forward_euler : bool
        Whether the printed forward-Euler matrices were used.
    """
    _positive("speed_mps", speed_mps)
    cf, cr = vehicle.cornering_stiffness_n_per_rad(mu)
    m, iz = vehicle.mass_kg, vehicle.yaw_inertia_kgm2
    lf, lr = vehicle.lf_m, vehicle.lr_m
    v = float(speed_mps)
    k_beta = (cr + cf) / (m * v)
    k_r = (cr * lr**2 + cf * lf**2) / (iz * v)
    a_br = (cr * lr - cf * lf) / (m * v**2) - 1.0
    a_rb = (cr * lr - cf * lf) / iz
    b_beta = cf / (m * v)
    b_r = cf * lf / iz
    if t_s * max(k_beta, k_r) <= forward_euler_max_decay:
        a = np.array(
            [
                [1.0, t_s * v, t_s * v, 0.0],  # Eq. (24): Y + T_s V beta + T_s V psi
                [0.0, 1.0 - t_s * k_beta, 0.0, t_s * a_br],
                [0.0, 0.0, 1.0, t_s],
                [0.0, t_s * a_rb, 0.0, 1.0 - t_s * k_r],
            ]
        )
        b = np.array([0.0, t_s * b_beta, 0.0, t_s * b_r])  # Eq. (24)
        return a, b, True
    a_c = np.array(
        [
            [0.0, v, v, 0.0],
            [0.0, -k_beta, 0.0, a_br],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, a_rb, 0.0, -k_r],
        ]
    )
    b_c = np.array([0.0, b_beta, 0.0, b_r])
    a = np.linalg.inv(np.eye(N_LATERAL_STATES) - t_s * a_c)
    return a, t_s * (a @ b_c), False


def free_and_step_responses(
    a: np.ndarray, b: np.ndarray, x0: np.ndarray, u_prev_rad: float, n_p: int
) -> tuple[np.ndarray, np.ndarray]:
    """Free response ``f`` (n_p, 4) under the held input and step responses ``S``.

    ``S`` has shape (n_p + 1, 4) with ``S[0] = 0`` and
    ``S[m] = sum_{l<m} A^l B``; ``f[k-1] = A^k x0 + S[k] u_prev``
    (Eq. 30a with ``u`` held).

    Both are the powers of the augmented matrix ``[[A, B], [0, 1]]``
    applied to ``[x0; u_prev]`` and ``[0; 1]``, computed by doubling
    (``ceil(log2 n_p)`` batched products instead of ``n_p`` steps).
    """
    n_x = N_LATERAL_STATES
    abar = np.zeros((n_x + 1, n_x + 1))
    abar[:n_x, :n_x] = a
    abar[:n_x, n_x] = b
    abar[n_x, n_x] = 1.0
    xi0 = np.zeros((n_x + 1, 2))
    xi0[:n_x, 0] = x0
    xi0[n_x, 0] = u_prev_rad
    xi0[n_x, 1] = 1.0
    traj = (abar @ xi0)[None]  # step 1
    power = abar  # abar ** len(traj)
    while traj.shape[0] < n_p:
        traj = np.concatenate((traj, power @ traj))
        power = power @ power
    steps = np.zeros((n_p + 1, n_x))
    steps[1:] = traj[:n_p, :n_x, 1]
    return traj[:n_p, :n_x, 0], steps
