"""``espp-traffic batch SPEC --out DIR [--workers N] [--scheduler ADDR] [--dashboard] [--quiet]``.

Runs a spec file or preset into ``DIR`` (resuming what is there), shows
progress on stderr (one line rewritten in place on a terminal, a plain line
every ~10 % otherwise), writes ``summary.csv`` and ``comparison.csv``, prints
the per-planner summary and, with ``--dashboard``, writes ``DIR/dashboard.html``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from espp_traffic.batch.executor import Progress


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("batch", help="run a batch spec; write runs/summary/comparison CSVs")
    p.add_argument("spec", help="batch spec file (JSON or YAML) or preset name")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--dashboard", action="store_true", help="write dashboard.html beside")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(handler=main)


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
    import pandas as pd

    from espp_traffic.batch.sink import SUMMARY_CSV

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
        from dashboards.build import build_dashboard
    except ImportError as exc:
        raise ValueError(f"--dashboard: the dashboard builder is not available ({exc})") from None
    return build_dashboard


def main(args: argparse.Namespace) -> int:
    """Run, write the statistics, print the summary."""
    from espp_traffic.batch.executor import run_batch
    from espp_traffic.batch.spec import load_spec
    from espp_traffic.batch.stats import write_statistics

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
