"""Stand-in run functions for the service tests (module level: worker processes import them).

Rows are pure functions of the ``RunSpec``; ``slow_run`` takes a fixed time so
that a job stays running long enough to be cancelled, killed or drained.
"""

from __future__ import annotations

import os
import time
import zlib
from dataclasses import dataclass

import pandas as pd

from espp_traffic.schema import RunResult, RunSpec, scenario_columns

#: seconds one slow run takes (ESPP_TEST_RUN_S overrides it)
SLOW_RUN_S = float(os.environ.get("ESPP_TEST_RUN_S", "0.4"))


@dataclass
class FakeOutput:
    result: RunResult
    trace: pd.DataFrame | None


def quick_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    """Outcome from a hash of the planner and the seed; a two-sample trace."""
    sc = spec.scenario
    code = zlib.crc32(f"{spec.planner}:{spec.seed}:{sc.ego_speed_mps}".encode())
    collision = code % 3 == 0
    row = RunResult(
        **scenario_columns(spec),
        end_reason="collision" if collision else "standstill",
        collision=collision,
        safe_stop=not collision,
        time_to_stop_s=sc.reaction_time_s + sc.ego_speed_mps / (sc.mu * 9.81),
        stop_y_m=-1.0 - (code % 100) / 100.0,
        min_distance_m=(code % 1000) / 100.0,
    )
    frame = None
    if trace:
        frame = pd.DataFrame(
            {
                "t_s": [0.0, 0.01],
                "vehicle_id": ["ego", "ego"],
                "role": ["ego", "ego"],
                "x_m": [0.0, sc.ego_speed_mps * 0.01],
                "y_m": [2.0, 2.0],
                "heading_rad": [0.0, 0.0],
                "speed_mps": [sc.ego_speed_mps] * 2,
                "length_m": [4.8, 4.8],
                "width_m": [1.6, 1.6],
                "steer_rad": [0.0, 0.0],
                "ay_mps2": [0.0, 0.0],
            }
        )
    return FakeOutput(row, frame)


def slow_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    time.sleep(SLOW_RUN_S)
    return quick_run(spec, trace=trace)
