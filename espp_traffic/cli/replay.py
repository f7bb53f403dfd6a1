"""``espp-traffic replay``: rerun runs of a results folder and check them against their rows.

``replay DIR RUN_ID --trace FILE``
    rebuilds the run's ``RunSpec`` from the manifest and the run id, reruns it
    with a trace, checks that the row equals the stored one (wall-clock columns
    aside) and writes the trace CSV; exit 0 on a match, 1 on a mismatch.

``replay DIR RUN_ID --bundle OUT``
    the same rerun (``--trace`` optional), writing its SUMO replay bundle to
    ``OUT`` (:func:`espp_traffic.export.sumo_bundle.bundle_stored_run`):
    ``sumo -c OUT/replay.sumocfg`` (or ``sumo-gui``) plays the run back.

``replay DIR --sample N [--seed S]``
    replays ``N`` rows chosen across planners and outcomes
    (:func:`espp_traffic.batch.replay.sample_run_ids`), one line per run;
    exit 0 when every one matches, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from espp_traffic.batch.replay import Replay


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "replay",
        help="replay one run of a results folder exactly (or a sample of its runs)",
        description="Rerun RUN_ID (with --trace FILE), or --sample N runs spread over "
        "planners and outcomes, and check each row against the stored one.",
    )
    p.add_argument("dir")
    p.add_argument("run_id", nargs="?", help="the run to replay (needs --trace or --bundle)")
    p.add_argument("--trace", metavar="FILE", help="write the replayed run's trace here")
    p.add_argument(
        "--bundle",
        metavar="OUT",
        help="write a SUMO replay bundle of the run (network, vTypes, FCD, replay.sumocfg)",
    )
    p.add_argument("--sample", type=int, metavar="N", help="replay N runs of the folder")
    p.add_argument("--seed", type=int, default=0, help="seed of the --sample choice (default 0)")
    p.set_defaults(handler=main, parser=p)


def _report_differences(result: Replay) -> None:
    for col, (old, new) in result.differences.items():
        print(f"  {col}: stored {old!r}, rerun {new!r}", file=sys.stderr)


def main(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args.parser
    if (args.run_id is None) == (args.sample is None):
        parser.error("give either RUN_ID (with --trace FILE or --bundle OUT) or --sample N")
    if args.run_id is not None:
        if args.trace is None and args.bundle is None:
            parser.error("RUN_ID needs --trace FILE or --bundle OUT")
        if args.bundle is not None:
            return _bundle(args.dir, args.run_id, Path(args.bundle), args.trace)
        return _one(args.dir, args.run_id, Path(args.trace))
    if args.trace is not None or args.bundle is not None:
        parser.error("--trace and --bundle go with RUN_ID, not with --sample")
    return _sample(args.dir, args.sample, args.seed)


def _one(folder: str, run_id: str, trace: Path) -> int:
    from espp_traffic.batch.replay import replay_run

    result = replay_run(folder, run_id, trace)
    if result.trace_path is not None:
        print(f"wrote {result.trace_path}")
    else:
        print("the run returned no trace", file=sys.stderr)
    if result.matches:
        print(f"{run_id}: the rerun reproduces the stored row")
        return 0
    print(f"{run_id}: the rerun differs from the stored row:", file=sys.stderr)
    _report_differences(result)
    return 1


def _bundle(folder: str, run_id: str, out: Path, trace: str | None) -> int:
    import shutil

    from espp_traffic.export.sumo_bundle import bundle_stored_run

    result, bundle = bundle_stored_run(folder, run_id, out)
    if trace is not None and result.trace_path is not None:
        shutil.copyfile(result.trace_path, trace)
        print(f"wrote {trace}")
    print(
        f"wrote {bundle.directory}: {len(bundle.vehicle_ids)} vehicles, SUMO time "
        f"{bundle.begin_s:g} to {bundle.end_s:g} s; play it with: sumo-gui -c {bundle.config}"
    )
    if result.matches:
        print(f"{run_id}: the rerun reproduces the stored row")
        return 0
    print(f"{run_id}: the rerun differs from the stored row:", file=sys.stderr)
    _report_differences(result)
    return 1


def _sample(folder: str, n: int, seed: int) -> int:
    from espp_traffic.batch.replay import outcome, replay_sample

    with tempfile.TemporaryDirectory(prefix="espp-replay-") as tmp:
        results = replay_sample(folder, n, Path(tmp), seed=seed)
    bad = 0
    for result in results:
        what = f"{result.spec.run_id} ({result.spec.planner}, {outcome(result.stored)})"
        if result.matches:
            print(f"OK   {what}")
        else:
            bad += 1
            print(f"DIFF {what}")
            _report_differences(result)
    print(f"{len(results) - bad} of {len(results)} replayed runs reproduce their rows")
    return 1 if bad else 0
