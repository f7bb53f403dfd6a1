"""``espp-traffic scene``: one run of the paper's scene on the plain-Python harness (no SUMO)."""

from __future__ import annotations

import argparse

from espp_traffic.cli._common import add_scenario_args, print_run, with_flags, write_run_trace

#: The columns printed without ``--json``.
SCENE_KEYS = (
    "planner",
    "ego_speed_mps",
    "status",
    "error",
    "end_reason",
    "collision",
    "safe_stop",
    "avg_curvature_1pm",
    "response_time_s",
    "max_abs_steer_rad",
    "max_abs_lat_accel_mps2",
    "tyre_saturation_s",
    "planner_step_p50_ms",
)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("scene", help="one run of the paper's scene (no SUMO)")
    add_scenario_args(p)
    p.add_argument("--speed", type=float, default=30.0, help="ego speed in m/s (default 30)")
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from espp_traffic.runner import run_one
    from espp_traffic.schema import RunSpec, ScenarioParams

    scenario = with_flags(
        {"ego_speed_mps": "--speed", "mu": "--mu"},
        lambda: ScenarioParams(
            backend="harness", ego_speed_mps=args.speed, mu=args.mu, vehicle=args.vehicle
        ),
    )
    spec = RunSpec(run_id="scene", planner=args.planner, scenario=scenario)
    out = run_one(spec, trace=bool(args.trace))
    write_run_trace(out, args.trace)
    return print_run(out, args.json, SCENE_KEYS, width=24)
