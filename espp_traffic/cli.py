"""The ``espp-traffic`` command.

Every sub-command's arguments are declared here; its work is done by a
function in the layer that owns it, imported only when that sub-command runs
(so ``espp-traffic --help`` never loads SUMO or the web framework).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from espp_traffic import __version__

# sub-command -> "module:function"; the function takes the parsed namespace
# and returns the process exit code.
_HANDLERS = {
    "vehicle-report": "espp_traffic.vehicle.report:cli_main",
    "scene": "espp_traffic.harness:cli_scene",
    "paper-table": "espp_traffic.paper:cli_paper_table",
    "run": "espp_traffic.runner:cli_run",
    "batch": "espp_traffic.batch.cli:cli_batch",
    "replay": "espp_traffic.batch.cli:cli_replay",
    "serve": "api.main:cli_serve",
    "dashboard": "dashboards.build:cli_dashboard",
}

VEHICLES = ("sedan", "suv", "van", "pickup", "truck")
PLANNER_HELP = "planner name (built-ins: cpf_cs, apf_fb, apf_no_lr, espp_apf)"


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--planner", default="espp_apf", help=PLANNER_HELP)
    p.add_argument("--vehicle", default="sedan", choices=VEHICLES, help="ego vehicle class")
    p.add_argument("--mu", type=float, default=0.75, help="road friction (default 0.75)")
    p.add_argument("--json", action="store_true", help="print the result row as JSON")
    p.add_argument("--trace", metavar="FILE", help="write the time series as CSV")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="espp-traffic",
        description="Traffic-level evaluation of emergency path planners (ESPP-APF).",
    )
    parser.add_argument("--version", action="version", version=f"espp-traffic {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("vehicle-report", help="manoeuvre tests of the plant against closed forms")
    p.add_argument("--vehicle", default="sedan", choices=VEHICLES)
    p.add_argument("--mu", type=float, default=1.0, help="road friction (default 1.0)")
    p.add_argument("--json", action="store_true", help="one JSON object per test")

    p = sub.add_parser("scene", help="one run of the paper's scene (no SUMO)")
    _add_scenario_args(p)
    p.add_argument("--speed", type=float, default=30.0, help="ego speed in m/s (default 30)")

    p = sub.add_parser("paper-table", help="the four planners at 20-35 m/s beside Table III")
    p.add_argument("--backend", choices=("harness", "sumo"), default="harness")
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", metavar="FILE", help="write the table (Markdown) to FILE")
    p.add_argument("--plots", metavar="DIR", help="write one path plot per planner and speed")
    p.add_argument(
        "--results", metavar="DIR", help="keep the batch's results folder here (default: temp)"
    )
    p.add_argument("--workers", type=int, default=None)

    p = sub.add_parser("run", help="one cut-in run in SUMO")
    _add_scenario_args(p)
    p.add_argument("--network", default="paper", help="network name (paper, freeway3)")
    p.add_argument("--cutin", choices=("scripted", "sumo"), default="scripted")
    p.add_argument("--ego-speed", type=float, default=30.0, help="m/s")
    p.add_argument("--gap", type=float, default=None, help="m; default one body length")
    p.add_argument("--lat-speed", type=float, default=2.0, help="cutter peak lateral m/s")
    p.add_argument(
        "--decel", type=float, default=None, help="cutter deceleration m/s^2 (default mu g)"
    )
    p.add_argument("--traffic", type=float, default=0.0, help="vehicles per hour per lane")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fcd", metavar="FILE", help="write SUMO's FCD output")

    p = sub.add_parser("batch", help="run a batch spec; write runs/summary/comparison CSVs")
    p.add_argument("spec", help="batch spec file (JSON or YAML) or preset name")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--dashboard", action="store_true", help="write dashboard.html beside")
    p.add_argument("--quiet", action="store_true", help="no progress line")

    p = sub.add_parser("replay", help="replay one run of a results folder exactly")
    p.add_argument("dir")
    p.add_argument("run_id")
    p.add_argument("--trace", metavar="FILE", required=True)

    p = sub.add_parser("serve", help="the REST job service")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--data", metavar="DIR", default=None)

    p = sub.add_parser("dashboard", help="CSV statistics -> one self-contained HTML file")
    p.add_argument("dir")
    p.add_argument("--out", metavar="FILE", default=None)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    module_name, func_name = _HANDLERS[args.command].split(":")
    handler = getattr(importlib.import_module(module_name), func_name)
    try:
        return int(handler(args) or 0)
    except ValueError as exc:  # bad input: say what and where, no traceback
        print(f"espp-traffic {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
