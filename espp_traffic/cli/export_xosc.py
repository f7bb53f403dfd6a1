"""``espp-traffic export-xosc``: a run of a results folder as an OpenSCENARIO scenario.

``export-xosc DIR RUN_ID --out OUT`` writes ``OUT/RUN_ID.xosc`` (OpenSCENARIO
1.2) and its road ``OUT/RUN_ID.xodr`` (OpenDRIVE 1.5), in which every vehicle
of the run's trace follows its recorded trajectory
(:mod:`espp_traffic.export.xosc`). The trace is the folder's own when the batch
kept it, else the run is replayed for it; exit 1 when that rerun differs from
the stored row.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "export-xosc",
        help="write a run as an OpenSCENARIO file on an OpenDRIVE road (esmini, CARLA)",
        description="Write OUT/RUN_ID.xosc and OUT/RUN_ID.xodr: the run's road and every "
        "vehicle of its trace following its recorded trajectory.",
    )
    p.add_argument("dir", help="a results folder")
    p.add_argument("run_id", help="the run to export")
    p.add_argument("--out", required=True, metavar="OUT", help="folder for the two files")
    p.add_argument(
        "--vertex-step",
        type=float,
        default=0.1,
        metavar="S",
        help="seconds between trajectory vertices (0.01 to 1; default 0.1)",
    )
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    from espp_traffic.export.xosc import export_stored_run

    exported, replay = export_stored_run(
        args.dir, args.run_id, Path(args.out), vertex_step_s=args.vertex_step
    )
    print(f"wrote {exported.xosc} and {exported.xodr} ({len(exported.trajectories)} vehicles)")
    print(f"scenario time 0 is the trace's t_s = {exported.time_offset_s:g} s (the takeover)")
    if replay is not None and not replay.matches:
        print(
            f"{args.run_id}: the rerun for the trace differs from the stored row:", file=sys.stderr
        )
        for col, (old, new) in replay.differences.items():
            print(f"  {col}: stored {old!r}, rerun {new!r}", file=sys.stderr)
        return 1
    return 0
