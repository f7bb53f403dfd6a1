"""Cost of one 10 ms plant advance (10 sub-steps of 1 ms) in an ABS stop with steering.

Manoeuvre: sedan on mu = 1.0 from 30 m/s, full ABS braking while the steer
command follows a 0.5 Hz sine of 0.03 rad until standstill; every ``advance``
call is timed with ``perf_counter_ns``. Baseline measured in the same run: one
bare sub-step of the plant (tyre forces plus the integration step, no
controllers), so the ratio shows the per-advance overhead over ten bare
sub-steps. Writes ``benchmarks/results/plant.json`` and ``plant.md``.

Run: ``.venv/bin/python benchmarks/bench_plant.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from pathlib import Path

from espp_traffic.types import Command, Longitudinal
from espp_traffic.vehicle.dynamics import PlantInput
from espp_traffic.vehicle.model import VehicleModel
from espp_traffic.vehicle.params import vehicle_params

RESULTS = Path(__file__).parent / "results"


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def time_advances(repeats: int) -> list[float]:
    """Microseconds per 10 ms advance over ``repeats`` braking manoeuvres."""
    params = vehicle_params("sedan")
    samples: list[float] = []
    for _ in range(repeats):
        model = VehicleModel(params, 1.0, speed_mps=30.0)
        while model.state.speed_mps > 0.0 and model.t_s < 10.0:
            steer = 0.03 * math.sin(2.0 * math.pi * 0.5 * model.t_s)
            cmd = Command(steer, Longitudinal.FULL_BRAKE)
            t0 = time.perf_counter_ns()
            model.advance(cmd, 0.01)
            samples.append((time.perf_counter_ns() - t0) / 1e3)
    return samples


def time_bare_substep(n: int) -> float:
    """Median microseconds of one bare 1 ms plant sub-step (batches of 100)."""
    model = VehicleModel(vehicle_params("sedan"), 1.0, speed_mps=30.0)
    u = PlantInput(steer_rate_radps=0.01, brake_torque_front_nm=1000.0)
    batches = []
    for _ in range(n // 100):
        t0 = time.perf_counter_ns()
        for _ in range(100):
            model.advance_plant(u, 1e-3)
        batches.append((time.perf_counter_ns() - t0) / 1e3 / 100)
        if model.state.speed_mps < 5.0:
            model = VehicleModel(vehicle_params("sedan"), 1.0, speed_mps=30.0)
    return statistics.median(batches)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    time_advances(1)  # warm-up
    samples = time_advances(args.repeats)
    bare = time_bare_substep(20000)
    median = statistics.median(samples)
    p99 = _quantile(samples, 0.99)
    result = {
        "benchmark": "plant_advance_10ms",
        "manoeuvre": "sedan, mu 1.0, 30 m/s full ABS stop, 0.03 rad 0.5 Hz steer sine",
        "substeps_per_advance": 10,
        "advances": len(samples),
        "median_us": round(median, 2),
        "p99_us": round(p99, 2),
        "target_us": 100.0,
        "baseline_bare_substep_us": round(bare, 3),
        "ratio_median_to_10_bare_substeps": round(median / (10.0 * bare), 3),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),  # the 2 cores are shared
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "plant.json").write_text(json.dumps(result, indent=2) + "\n")
    line = (
        f"plant advance (10 ms, 10 sub-steps, ABS stop with steering): median "
        f"{median:.1f} us, p99 {p99:.1f} us (target < 100 us); one bare sub-step "
        f"{bare:.2f} us, ratio {result['ratio_median_to_10_bare_substeps']:.2f} x ten bare "
        f"sub-steps ({len(samples)} advances, Python {result['python']})\n"
    )
    (RESULTS / "plant.md").write_text(line)
    print(line, end="")


if __name__ == "__main__":
    main()
