"""Stand-in run functions for the batch tests (module level, so workers can import them).

Each is a pure function of the ``RunSpec`` (planner, seed, scenario), so a row
never depends on which worker ran it or when.
"""

from __future__ import annotations

import os
import signal
import time
import zlib
from dataclasses import dataclass

import pandas as pd

from espp_traffic.schema import RunResult, RunSpec, scenario_columns

G_MPS2 = 9.81


@dataclass
class FakeOutput:
    result: RunResult
    trace: pd.DataFrame | None


def _code(spec: RunSpec) -> int:
    return zlib.crc32(f"{spec.planner}:{spec.seed}".encode())


def fake_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    """Outcome from a hash of planner and seed; metrics from closed forms of the scenario."""
    sc = spec.scenario
    code = _code(spec)
    collision = code % 3 == 0
    decel = sc.mu * G_MPS2
    row = RunResult(
        **scenario_columns(spec),
        end_reason="collision" if collision else "standstill",
        collision=collision,
        safe_stop=not collision and code % 5 != 0,
        time_to_stop_s=sc.reaction_time_s + sc.ego_speed_mps / decel,
        stop_y_m=-1.0 - (code % 100) / 100.0,
        min_distance_m=(code % 1000) / 100.0,
        max_abs_steer_rad=0.01 * (1 + code % 7),
        planner_step_p50_ms=0.5 + (time.perf_counter_ns() % 1000) / 1000.0,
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
    time.sleep(0.15)
    return fake_run(spec, trace=trace)


def dying_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    """Kills its own process for two particular runs (an exit and a SIGKILL)."""
    if spec.run_id == "s00001-espp_apf":
        os._exit(7)
    if spec.run_id == "s00002-cpf_cs":
        os.kill(os.getpid(), signal.SIGKILL)
    return fake_run(spec, trace=trace)


def hanging_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    if spec.run_id == "s00000-espp_apf":
        time.sleep(60.0)
    return fake_run(spec, trace=trace)


def raising_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    if spec.run_id == "s00000-cpf_cs":
        raise RuntimeError("solver exploded")
    return fake_run(spec, trace=trace)


def failing_run(spec: RunSpec, *, trace: bool = False) -> FakeOutput:
    raise RuntimeError("every run fails")


def comparable_rows(out_dir) -> dict[str, dict[str, str]]:
    """``runs.csv`` keyed by run id, without the wall-clock columns."""
    from espp_traffic.batch.sink import read_rows
    from espp_traffic.schema import WALL_CLOCK_COLUMNS

    skip = set(WALL_CLOCK_COLUMNS)
    rows = read_rows(out_dir)
    keyed = {r["run_id"]: {k: v for k, v in r.items() if k not in skip} for r in rows}
    assert len(keyed) == len(rows), "duplicate run ids in runs.csv"
    return keyed


class DiesOnArrival:
    """A run function whose worker process exits while unpickling it (a start-up failure)."""

    def __reduce__(self):
        return (os._exit, (3,))

    def __call__(self, spec: RunSpec, *, trace: bool = False) -> FakeOutput:
        return fake_run(spec, trace=trace)
