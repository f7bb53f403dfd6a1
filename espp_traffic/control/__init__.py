"""Lateral path-tracking control: the MPC of the paper's Sec. V, solved with OSQP.

Modules: ``lateral_model`` (the prediction model, Eq. 22-25), ``qp_layout``
(the QP's row blocks and sparsity pattern), ``mpc`` (parameters, bounds, the
controller's set-up and solve, and :data:`CONTROL_PERIOD_S`).
"""

from espp_traffic.control.lateral_model import LateralState, discrete_lateral_model
from espp_traffic.control.mpc import (
    CONTROL_PERIOD_S,
    STATUS_INVALID_INPUT,
    STATUS_LOW_SPEED,
    LateralBounds,
    LateralMPC,
    MPCParams,
    MPCResult,
)
from espp_traffic.control.qp_layout import QPLayout

__all__ = [
    "CONTROL_PERIOD_S",
    "STATUS_INVALID_INPUT",
    "STATUS_LOW_SPEED",
    "LateralBounds",
    "LateralMPC",
    "LateralState",
    "MPCParams",
    "MPCResult",
    "QPLayout",
    "discrete_lateral_model",
]
