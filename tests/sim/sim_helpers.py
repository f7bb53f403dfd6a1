"""Helpers for the SUMO world tests: specs and an ego that holds its course."""

from __future__ import annotations

from dataclasses import replace

from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.types import EgoState

T_S = 0.01  # the loop's control period


def make_spec(seed: int = 0, **scenario: object) -> RunSpec:
    params = {"backend": "sumo", **scenario}
    return RunSpec(run_id="t", seed=seed, scenario=ScenarioParams(**params))


def cruise(ego: EgoState, t_s: float, **changes: float) -> EgoState:
    """The ego moved on to ``t_s`` at constant speed along its heading."""
    import math

    dt = t_s - ego.t_s
    moved = replace(
        ego,
        t_s=t_s,
        x_m=ego.x_m + ego.vx_mps * math.cos(ego.heading_rad) * dt,
        y_m=ego.y_m + ego.vx_mps * math.sin(ego.heading_rad) * dt,
    )
    return replace(moved, **changes) if changes else moved
