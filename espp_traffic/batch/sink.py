"""A results folder: ``manifest.json``, ``runs.csv`` (appended, resumable), ``traces/``.

The files are described column by column in ``docs/results-schema.md``.
``runs.csv`` gets one row per finished run, written and flushed the moment the
run finishes, in completion order; a rerun of the same spec into the same
folder skips the run ids already there. A folder whose manifest holds another
spec is refused with both spec hashes named.

Values are written so that they read back exactly: floats as Python's
shortest round-trip ``repr``, ``None`` as an empty field, booleans as
``True``/``False``.
"""

from __future__ import annotations

import csv
import io
import json
import platform
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espp_traffic import __version__
from espp_traffic.batch.spec import BatchSpec, canonical_json, spec_hash, swept_parameters
from espp_traffic.schema import RunResult

if TYPE_CHECKING:
    import pandas as pd

MANIFEST_JSON = "manifest.json"
RUNS_CSV = "runs.csv"
SUMMARY_CSV = "summary.csv"
COMPARISON_CSV = "comparison.csv"
TRACES_DIR = "traces"
MANIFEST_KEYS = (
    "name",
    "spec",
    "spec_hash",
    "master_seed",
    "n_runs",
    "planners",
    "swept",
    "versions",
    "created_utc",
)


def runs_columns() -> list[str]:
    """The columns of ``runs.csv``: ``RunResult.columns()`` then ``scenario_index``."""
    return [*RunResult.columns(), "scenario_index"]


def wall_clock_columns() -> list[str]:
    """Columns that measure the computer rather than the run (excluded from replay checks)."""
    return [c for c in RunResult.columns() if c == "wall_s" or c.startswith("planner_step_")]


def format_value(value: Any) -> str:
    """One CSV field: ``repr`` for floats (exact round trip), empty for ``None``."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def format_row(row: dict[str, Any]) -> dict[str, str]:
    return {c: format_value(row.get(c)) for c in runs_columns()}


def _package_version(*names: str) -> str:
    for name in names:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"


def versions() -> dict[str, str]:
    """Versions recorded in the manifest (read from package metadata: no SUMO import)."""
    import numpy

    return {
        "espp_traffic": __version__,
        "sumo": _package_version("eclipse-sumo", "libsumo", "sumolib"),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "osqp": _package_version("osqp"),
        "os": platform.platform(),
    }


def build_manifest(spec: BatchSpec, n_runs: int) -> dict[str, Any]:
    return {
        "name": spec.name,
        "spec": json.loads(canonical_json(spec)),
        "spec_hash": spec_hash(spec),
        "master_seed": spec.seed,
        "n_runs": n_runs,
        "planners": list(spec.planners),
        "swept": swept_parameters(spec),
        "versions": versions(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def read_manifest(out_dir: Path) -> dict[str, Any]:
    path = Path(out_dir) / MANIFEST_JSON
    if not path.is_file():
        raise ValueError(f"{out_dir}: no {MANIFEST_JSON}; not a batch results folder")
    return json.loads(path.read_text(encoding="utf-8"))


def _repair_tail(path: Path) -> None:
    """Drop a half-written last line (a batch killed in the middle of a write)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def open_results_dir(out_dir: Path, spec: BatchSpec, n_runs: int) -> set[str]:
    """Prepare ``out_dir`` for ``spec``; return the run ids already in ``runs.csv``.

    Raises
    ------
    ValueError
        If the folder holds another spec's runs (both hashes are named), or a
        ``runs.csv`` without a manifest or with other columns.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest_path = out_dir / MANIFEST_JSON
    runs_path = out_dir / RUNS_CSV
    digest = spec_hash(spec)
    if manifest_path.is_file():
        old = read_manifest(out_dir).get("spec_hash")
        if old != digest:
            raise ValueError(
                f"out: {out_dir} holds the runs of another spec (spec_hash {old}); this spec "
                f"has spec_hash {digest}; choose another folder"
            )
    elif runs_path.exists():
        raise ValueError(f"out: {out_dir} holds a {RUNS_CSV} but no {MANIFEST_JSON}")
    else:
        manifest_path.write_text(
            json.dumps(build_manifest(spec, n_runs), indent=2) + "\n", encoding="utf-8"
        )
    if not runs_path.exists():
        return set()
    _repair_tail(runs_path)
    with runs_path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return set()
        if header != runs_columns():
            raise ValueError(
                f"out: {runs_path} has other columns than this version writes "
                f"(see docs/results-schema.md)"
            )
        return {row[0] for row in reader if row}


class RunsWriter:
    """Appends rows to ``runs.csv``, one flushed line per finished run."""

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / RUNS_CSV
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._fh, fieldnames=runs_columns(), lineterminator="\n")
        if new:
            self._writer.writeheader()
            self._fh.flush()

    def append(self, row: dict[str, Any]) -> None:
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=runs_columns(), lineterminator="\n").writerow(
            format_row(row)
        )
        self._fh.write(buf.getvalue())  # one write per row: a kill leaves at most one half line
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> RunsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_trace(
    out_dir: Path,
    run_id: str,
    trace: pd.DataFrame,
    path: Path | None = None,
    *,
    float_format: str | None = None,
) -> Path:
    """Write a run's trace as ``traces/<run_id>.csv`` (or to ``path``), atomically.

    Floats are written as pandas writes them (round trip) unless ``float_format``
    is given (``espp-traffic scene/run --trace``: ``"%.6g"``).
    """
    target = path if path is not None else Path(out_dir) / TRACES_DIR / f"{run_id}.csv"
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".part")
    trace.to_csv(tmp, index=False, float_format=float_format)
    tmp.replace(target)
    return target


def read_rows(out_dir: Path) -> list[dict[str, str]]:
    """``runs.csv`` as a list of string dicts (exactly what was written)."""
    path = Path(out_dir) / RUNS_CSV
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        lines = fh.read()
    if lines and not lines.endswith("\n"):
        lines = lines[: lines.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(lines)))
