"""Compute time per planner step, all four planners, through the paper's 30 m/s scene.

Each planner drives the harness scene (``espp-traffic scene --speed 30``) to its
end ``--repeats`` times; every ``Planner.step`` call (APF, trigger, ESPP path,
MPC) and every 10 ms plant advance is timed with ``perf_counter_ns``. The plant
advance, measured in the same loop, is the same-run baseline: the ratio
``step / advance`` is what the machine's load does not change much. The load
average at the start is recorded because this machine is shared.

Writes ``benchmarks/results/planners.json`` and ``planners.md``.
Run: ``.venv/bin/python benchmarks/bench_planners.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from espp_traffic.harness import SceneWorld
from espp_traffic.loop import run_closed_loop
from espp_traffic.planning import PlannerConfig, make_planner
from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.vehicle.model import VehicleModel
from espp_traffic.vehicle.params import vehicle_params

RESULTS = Path(__file__).parent / "results"
PLANNERS = ("cpf_cs", "apf_fb", "apf_no_lr", "espp_apf")


class _Timed:
    """Wraps a planner (or plant) and records the wall time of each call in us."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.samples: list[float] = []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self, *args):
        t0 = time.perf_counter_ns()
        out = self.inner.step(*args)
        self.samples.append((time.perf_counter_ns() - t0) / 1e3)
        return out

    def advance(self, *args):
        t0 = time.perf_counter_ns()
        self.inner.advance(*args)
        self.samples.append((time.perf_counter_ns() - t0) / 1e3)


def _q(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def measure(planner_name: str, repeats: int) -> dict[str, float]:
    steps: list[float] = []
    plant_us: list[float] = []
    for _ in range(repeats):
        spec = RunSpec(planner=planner_name, scenario=ScenarioParams(ego_speed_mps=30.0))
        world = SceneWorld(spec)
        ego0 = world.start()
        params = vehicle_params("sedan")
        plant = _Timed(VehicleModel(params, 0.75, x_m=ego0.x_m, y_m=ego0.y_m, speed_mps=30.0))
        planner = make_planner(planner_name)
        planner.reset(world.road, params, PlannerConfig.from_overrides({}, mu=0.75))
        timed = _Timed(planner)
        run_closed_loop(world, timed, plant, spec, params)
        steps += timed.samples
        plant_us += plant.samples
    med_plant = statistics.median(plant_us)
    return {
        "steps": len(steps),
        "step_median_us": statistics.median(steps),
        "step_p99_us": _q(steps, 0.99),
        "step_max_us": max(steps),
        "plant_advance_median_us": med_plant,
        "ratio_step_median_to_plant_advance": statistics.median(steps) / med_plant,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    results = {name: measure(name, args.repeats) for name in PLANNERS}
    out = {
        "what": "planner step (APF + trigger + ESPP + MPC) in the paper's 30 m/s scene",
        "repeats": args.repeats,
        "load_average_1min_at_start": load,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "targets": {"espp_apf_step_median_us": 500, "espp_apf_step_p99_us": 2000},
        "planners": results,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "planners.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = [
        f"Planner step in the 30 m/s scene ({args.repeats} runs each, load {load:.1f}):",
        "",
        "| planner | steps | median us | p99 us | max us | median / plant advance |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['steps']} | {r['step_median_us']:.0f} | {r['step_p99_us']:.0f} "
            f"| {r['step_max_us']:.0f} | {r['ratio_step_median_to_plant_advance']:.1f} |"
        )
    (RESULTS / "planners.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
