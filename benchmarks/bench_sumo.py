"""Cost of the SUMO co-simulation: closed-loop real-time factor and SUMO's step cost.

Two measurements, written to ``benchmarks/results/sumo.json`` and ``sumo.md``:

1. **Closed loop.** The paper's scene (``paper`` network, ego 30 m/s, cutter
   +2 m/s one body length ahead, scripted cut-in) with background traffic at
   1500 veh/h/lane, for each built-in planner, run through
   :func:`espp_traffic.runner.run_one`. The real-time factor is simulated
   seconds (from the takeover to the run's end) per wall second; "loop" counts
   only the closed loop, "total" also SUMO's start and warm-up. The floor is
   the same scenario with SUMO driving the ego and nothing else
   (:meth:`SumoWorld.coast`) for the same simulated time.
2. **SUMO step.** Wall time per SUMO step over 30 simulated seconds after the
   takeover, same traffic, with the sublane model off and at several
   ``--lateral-resolution`` values, for the 0.1 s and 0.01 s SUMO steps.

Timing is wall-clock on whatever machine runs it (never asserted in tests).
Run: ``.venv/bin/python benchmarks/bench_sumo.py [--repeats N] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path
from typing import Any, ClassVar

from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.sim import world as world_mod
from espp_traffic.sim.options import SumoOptions
from espp_traffic.sim.world import SumoWorld

PLANNERS = ("cpf_cs", "apf_fb", "apf_no_lr", "espp_apf")
TRAFFIC_VPH = 1500.0
RESULTS = Path(__file__).resolve().parent / "results"


def _spec(planner: str, seed: int, sumo_step_s: float = 0.1) -> RunSpec:
    return RunSpec(
        run_id=f"bench-{planner}-{seed}",
        planner=planner,
        seed=seed,
        scenario=ScenarioParams(
            backend="sumo",
            network="paper",
            cutin="scripted",
            traffic_vph=TRAFFIC_VPH,
            sumo_step_s=sumo_step_s,
        ),
    )


class _TimedWorld(SumoWorld):
    """A SumoWorld that remembers how long its start() took."""

    start_wall_s: ClassVar[list[float]] = []

    def start(self):  # type: ignore[override]
        t0 = time.perf_counter()
        try:
            return super().start()
        finally:
            _TimedWorld.start_wall_s.append(time.perf_counter() - t0)


def closed_loop(planner: str, seeds: list[int]) -> dict[str, Any]:
    from espp_traffic.runner import run_one

    rows = []
    original = world_mod.SumoWorld
    world_mod.SumoWorld = _TimedWorld  # run_one builds its world through this name
    try:
        for seed in seeds:
            _TimedWorld.start_wall_s.clear()
            t0 = time.perf_counter()
            out = run_one(_spec(planner, seed))
            wall = time.perf_counter() - t0
            r = out.result
            if r.status != "ok" or not r.sim_time_s:
                rows.append({"seed": seed, "status": r.status, "error": r.error})
                continue
            start = _TimedWorld.start_wall_s[0] if _TimedWorld.start_wall_s else 0.0
            rows.append(
                {
                    "seed": seed,
                    "status": r.status,
                    "end_reason": r.end_reason,
                    "sim_s": r.sim_time_s,
                    "wall_s": wall,
                    "start_wall_s": start,
                    "rtf_total": r.sim_time_s / wall,
                    "rtf_loop": r.sim_time_s / max(wall - start, 1e-9),
                    "planner_step_p50_ms": r.planner_step_p50_ms,
                }
            )
    finally:
        world_mod.SumoWorld = original
    ok = [x for x in rows if x["status"] == "ok"]
    return {
        "planner": planner,
        "runs": rows,
        "rtf_loop_median": statistics.median(x["rtf_loop"] for x in ok) if ok else None,
        "rtf_total_median": statistics.median(x["rtf_total"] for x in ok) if ok else None,
        "sim_s_median": statistics.median(x["sim_s"] for x in ok) if ok else None,
    }


def floor(seeds: list[int], sim_s: float) -> dict[str, Any]:
    rows = []
    for seed in seeds:
        w = SumoWorld(_spec("espp_apf", seed))
        try:
            t0 = time.perf_counter()
            w.start()
            t1 = time.perf_counter()
            w.coast(sim_s)
            t2 = time.perf_counter()
        finally:
            w.close()
        rows.append(
            {
                "seed": seed,
                "sim_s": sim_s,
                "start_wall_s": t1 - t0,
                "rtf_loop": sim_s / (t2 - t1),
                "rtf_total": sim_s / (t2 - t0),
            }
        )
    return {
        "planner": "sumo_only",
        "runs": rows,
        "rtf_loop_median": statistics.median(x["rtf_loop"] for x in rows),
        "rtf_total_median": statistics.median(x["rtf_total"] for x in rows),
        "sim_s_median": sim_s,
    }


def step_cost(
    lateral_resolution_m: float | None, sumo_step_s: float, sim_s: float, seed: int = 0
) -> dict[str, Any]:
    w = SumoWorld(
        _spec("espp_apf", seed, sumo_step_s),
        SumoOptions(lateral_resolution_m=lateral_resolution_m),
    )
    try:
        w.start()
        n_vehicles = len(w.vehicle_ids())
        steps = round(sim_s / sumo_step_s)
        t0 = time.perf_counter()
        w.coast(sim_s)
        dt = time.perf_counter() - t0
    finally:
        w.close()
    return {
        "lateral_resolution_m": lateral_resolution_m,
        "sumo_step_s": sumo_step_s,
        "vehicles": n_vehicles,
        "steps": steps,
        "us_per_step": 1e6 * dt / steps,
        "real_time_factor": sim_s / dt,
    }


def write_markdown(result: dict[str, Any], path: Path) -> None:
    lines = [
        "# SUMO co-simulation cost",
        "",
        f"Machine: {result['machine']}; SUMO {result['sumo_version']}; "
        f"traffic {TRAFFIC_VPH:.0f} veh/h/lane on `paper`; SUMO step 0.1 s, "
        f"lateral resolution {result['lateral_resolution_m']} m; control period 10 ms.",
        "",
        "## Closed loop (simulated s per wall s, median over seeds)",
        "",
        "| planner | loop RTF | total RTF (with start + warm-up) | simulated s |",
        "|---|---|---|---|",
    ]
    for row in result["closed_loop"]:

        def f(x: float | None, fmt: str = ".1f") -> str:
            return "-" if x is None else format(x, fmt)

        lines.append(
            f"| {row['planner']} | {f(row['rtf_loop_median'])} | "
            f"{f(row['rtf_total_median'])} | {f(row['sim_s_median'], '.2f')} |"
        )
    lines += [
        "",
        "## SUMO step cost",
        "",
        "| lateral resolution | SUMO step | vehicles | us / step | real-time factor |",
        "|---|---|---|---|---|",
    ]
    for row in result["step_cost"]:
        res = "off" if row["lateral_resolution_m"] is None else f"{row['lateral_resolution_m']} m"
        lines.append(
            f"| {res} | {row['sumo_step_s']} s | {row['vehicles']} | "
            f"{row['us_per_step']:.0f} | {row['real_time_factor']:.0f}x |"
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="seeds per planner")
    ap.add_argument("--quick", action="store_true", help="one seed, fewer step settings")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    seeds = list(range(1 if args.quick else args.repeats))

    from importlib.metadata import version

    closed_loop(PLANNERS[0], [99])  # warm-up: imports and first-call costs, not recorded
    loops = [closed_loop(p, seeds) for p in PLANNERS]
    sims = [x["sim_s_median"] for x in loops if x["sim_s_median"]]
    loops.append(floor(seeds, statistics.median(sims) if sims else 7.0))
    resolutions: list[float | None] = [None, 0.8] if args.quick else [None, 0.4, 0.8, 1.6]
    steps = [0.1] if args.quick else [0.1, 0.01]
    costs = [step_cost(r, s, 30.0 if s >= 0.1 else 10.0) for s in steps for r in resolutions]
    result = {
        "machine": f"{platform.machine()} {platform.processor() or ''} "
        f"Python {platform.python_version()}".strip(),
        "sumo_version": version("eclipse-sumo"),
        "traffic_vph": TRAFFIC_VPH,
        "lateral_resolution_m": 0.8,
        "closed_loop": loops,
        "step_cost": costs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sumo.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    write_markdown(result, args.out / "sumo.md")
    print((args.out / "sumo.md").read_text(encoding="utf-8"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
