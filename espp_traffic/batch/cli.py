"""``espp-traffic batch`` and ``espp-traffic replay`` (arguments in ``espp_traffic.cli``).

``batch SPEC --out DIR [--workers N] [--scheduler ADDRESS] [--dashboard] [--quiet]``
    runs a spec file or preset into ``DIR`` (resuming what is there), shows
    progress on stderr (one line rewritten in place on a terminal, a plain line
    every ~10 % otherwise), writes ``summary.csv`` and ``comparison.csv`` and
    prints the per-planner summary.

``replay DIR RUN_ID --trace FILE``
    rebuilds the run's ``RunSpec`` from the manifest and the run id, reruns it
    with a trace, checks that the row equals the stored one (wall-clock columns
    aside) and writes the trace CSV.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pandas as pd

from espp_traffic.batch.executor import Progress, RunFnRef, execute_run, run_batch
from espp_traffic.batch.sampling import expand
from espp_traffic.batch.sink import (
    SUMMARY_CSV,
    format_row,
    read_manifest,
    read_rows,
    wall_clock_columns,
    write_trace,
)
from espp_traffic.batch.spec import load_spec, parse_spec
from espp_traffic.batch.stats import write_statistics
from espp_traffic.schema import RunSpec


def _duration(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "--"
    seconds = round(seconds)
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


class TerminalProgress:
    """Progress on a stream: rewritten in place on a TTY, every ~10 % otherwise."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._decile = -1
        self._width = 0

    @staticmethod
    def line(p: Progress) -> str:
        return (
            f"{p.done}/{p.total} runs, {p.failed} failed, "
            f"{p.rate_per_min:.1f} runs/min, {_duration(p.eta_s)} left"
        )

    def __call__(self, p: Progress) -> None:
        text = self.line(p)
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
            self.stream.flush()
            return
        decile = (10 * p.done) // max(p.total, 1)
        if decile > self._decile:
            self._decile = decile
            self.stream.write(text + "\n")
            self.stream.flush()

    def finish(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0


def summary_table(out_dir: Path) -> str:
    """The per-planner ``all`` rows of ``summary.csv`` as a small text table."""
    summary = pd.read_csv(Path(out_dir) / SUMMARY_CSV)
    rows = summary[summary["group"] == "all"]

    def rate(r: Any, name: str) -> str:
        if pd.isna(r[f"{name}_rate"]):
            return "-"
        return f"{r[f'{name}_rate']:.3f} [{r[f'{name}_ci_low']:.3f}, {r[f'{name}_ci_high']:.3f}]"

    header = ("planner", "n ok", "errors", "collision [95% CI]", "safe stop [95% CI]")
    body = [
        (
            str(r["planner"]),
            str(int(r["n"])),
            str(int(r["n_error"])),
            rate(r, "collision"),
            rate(r, "safe_stop"),
        )
        for _, r in rows.iterrows()
    ]
    widths = [max(len(x) for x in col) for col in zip(header, *body, strict=True)]
    lines = [
        "  ".join(x.ljust(w) for x, w in zip(line, widths, strict=True)).rstrip()
        for line in (header, *body)
    ]
    return "\n".join(lines)


def _dashboard_builder() -> Callable[[Path, Path], Any]:
    try:
        module = importlib.import_module("dashboards.build")
    except ModuleNotFoundError as exc:
        raise ValueError(f"--dashboard: the dashboard builder is not available ({exc})") from None
    builder = getattr(module, "build_dashboard", None)
    if builder is None:
        raise ValueError("--dashboard: dashboards.build has no build_dashboard function")
    return builder


def cli_batch(args: argparse.Namespace) -> int:
    """``espp-traffic batch``: run, write the statistics, print the summary."""
    spec = load_spec(args.spec)
    out = Path(args.out)
    build = _dashboard_builder() if getattr(args, "dashboard", False) else None
    reporter = None if getattr(args, "quiet", False) else TerminalProgress()
    interrupted = False
    try:
        outcome = run_batch(
            spec,
            out,
            workers=getattr(args, "workers", None),
            scheduler=getattr(args, "scheduler", None),
            progress=reporter,
        )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if reporter is not None:
            reporter.finish()
    if not (out / "runs.csv").is_file():
        return 130 if interrupted else 0
    write_statistics(out)
    if interrupted:
        print(f"interrupted; rerun the same command to resume into {out}", file=sys.stderr)
    else:
        print(
            f"{spec.name}: {outcome.done} runs done ({outcome.failed} errors), "
            f"{outcome.skipped} already there, {outcome.total} in the spec -> {out}"
        )
    print(summary_table(out))
    if build is not None:
        target = out / "dashboard.html"
        build(out, target)
        print(f"wrote {target}")
    return 130 if interrupted else 0


# --------------------------------------------------------------------------- replay


@dataclass
class Replay:
    """A replayed run: its spec, the stored and the new row, and the columns that differ."""

    spec: RunSpec
    stored: dict[str, str]
    new: dict[str, str]
    differences: dict[str, tuple[str, str]] = field(default_factory=dict)
    trace_path: Path | None = None

    @property
    def matches(self) -> bool:
        return not self.differences


def replay_run(
    out_dir: str | Path, run_id: str, trace_path: str | Path, *, run_fn: RunFnRef | None = None
) -> Replay:
    """Rerun ``run_id`` of ``out_dir`` with a trace and compare its row with the stored one."""
    out = Path(out_dir)
    manifest = read_manifest(out)
    spec = parse_spec(manifest["spec"], f"{out}/manifest.json")
    found = [(i, rs) for i, rs in expand(spec) if rs.run_id == run_id]
    if not found:
        raise ValueError(f"run_id: {run_id!r} is not a run of the batch in {out}")
    stored = [r for r in read_rows(out) if r["run_id"] == run_id]
    if not stored:
        raise ValueError(f"run_id: {run_id!r} has no row in {out}/runs.csv yet")
    index, rs = found[0]
    record = execute_run(rs, index, "all", run_fn, None)
    new = format_row(record.row)
    skip = set(wall_clock_columns())
    diffs = {c: (stored[0][c], new[c]) for c in new if c not in skip and stored[0][c] != new[c]}
    written = None
    if record.trace is not None:
        written = write_trace(out, run_id, record.trace, path=Path(trace_path))
    return Replay(rs, stored[0], new, diffs, written)


def cli_replay(args: argparse.Namespace) -> int:
    """``espp-traffic replay``: exit 0 when the rerun reproduces the stored row."""
    result = replay_run(args.dir, args.run_id, args.trace)
    if result.trace_path is not None:
        print(f"wrote {result.trace_path}")
    else:
        print("the run returned no trace", file=sys.stderr)
    if result.matches:
        print(f"{args.run_id}: the rerun reproduces the stored row")
        return 0
    print(f"{args.run_id}: the rerun differs from the stored row:", file=sys.stderr)
    for col, (old, new) in result.differences.items():
        print(f"  {col}: stored {old!r}, rerun {new!r}", file=sys.stderr)
    return 1
