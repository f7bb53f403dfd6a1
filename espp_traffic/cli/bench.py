"""``espp-traffic bench``: a planner's compute cost (step, closed loop in SUMO, SUMO alone)."""

from __future__ import annotations

import argparse
import json

from espp_traffic.cli._common import network_choices
from espp_traffic.planning import planner_names

#: the scenario field each flag sets (for the error messages)
FLAGS = {"traffic_vph": "--traffic", "network": "--network", "planner": "--planner"}


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bench",
        help="a planner's compute cost: its step, the closed loop in SUMO, SUMO alone",
        description="Times the planner's step on the paper's scene (median, p99, cost per "
        "extra obstacle in range), then the closed loop in SUMO with traffic and SUMO alone "
        'on the same network, traffic and step, in one process (README, "Compute cost").',
    )
    p.add_argument(
        "--planner", default="espp_apf", choices=planner_names(), help="planner (registered)"
    )
    p.add_argument("--network", default="paper", choices=network_choices(), help="SUMO network")
    p.add_argument(
        "--traffic",
        type=float,
        default=1500.0,
        metavar="VPH",
        help="background traffic, vehicles per hour per lane (default 1500)",
    )
    p.add_argument(
        "--seeds", type=int, default=3, metavar="K", help="SUMO runs per measurement (default 3)"
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=3,
        metavar="N",
        help="runs of the paper scene for the step times (default 3)",
    )
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from espp_traffic.bench import run_bench, sumo_spec
    from espp_traffic.cli._common import with_flags

    if args.seeds < 1:
        raise ValueError(f"--seeds: {args.seeds} must be at least 1")
    if args.repeats < 1:
        raise ValueError(f"--repeats: {args.repeats} must be at least 1")
    # the scenario's own checks first (--traffic), before anything runs
    with_flags(
        {"scenario.traffic_vph": "--traffic", **FLAGS},
        lambda: sumo_spec(args.planner, args.network, args.traffic, 0),
    )
    report = run_bench(args.planner, args.network, args.traffic, args.seeds, repeats=args.repeats)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
        return 0

    def f(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    load = report.load_average
    lines = [
        f"planner {report.planner} on {report.network}, {report.traffic_vph:g} veh/h/lane, "
        f"{report.seeds} seed(s)",
        f"  planner step p50 / p99:   {report.planner_step_p50_ms:.3f} / "
        f"{report.planner_step_p99_ms:.3f} ms ({report.planner_steps} steps)",
        f"  per obstacle in range:    {report.per_obstacle_us:.1f} us",
        f"  closed loop in SUMO:      {f(report.closed_loop_rtf, '.1f')}x real time, "
        f"{f(report.closed_loop_us_per_step, '.0f')} us per control step "
        f"({f(report.closed_loop_cpu_us_per_step, '.0f')} us CPU)",
        f"  SUMO alone:               {f(report.sumo_only_rtf, '.1f')}x real time",
        f"  SUMO alone / closed loop: {f(report.ratio_sumo_only_to_closed_loop, '.1f')}",
        f"  load average (1, 5, 15 min): start {load['start']}, end {load['end']}",
    ]
    print("\n".join(lines))
    return 0
