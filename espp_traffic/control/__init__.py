"""Lateral path-tracking control: the MPC of the paper's Sec. V, solved with OSQP."""

from espp_traffic.control.mpc import (
    STATUS_INVALID_INPUT,
    STATUS_LOW_SPEED,
    LateralBounds,
    LateralMPC,
    MPCParams,
    MPCResult,
    discrete_lateral_model,
)

__all__ = [
    "STATUS_INVALID_INPUT",
    "STATUS_LOW_SPEED",
    "LateralBounds",
    "LateralMPC",
    "MPCParams",
    "MPCResult",
    "discrete_lateral_model",
]
