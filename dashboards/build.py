"""A results folder's CSV statistics -> one self-contained HTML dashboard.

The dashboard reads only the files of a results folder (the batch layer's file
contract, ``docs/results-schema.md``):

- ``runs.csv`` (required): one row per run, columns ``RunResult.columns()``
  plus ``scenario_index``;
- ``summary.csv`` and ``comparison.csv``: a missing file is recomputed from
  ``runs.csv`` (and its columnar store, when current) with the batch layer's
  ``compute_statistics`` and written to a scratch folder (the results folder itself
  is never written to);
- ``manifest.json`` (optional): batch name, planner order, swept parameters,
  versions;
- ``traces/<run_id>.csv`` (optional): time series of single runs.

Every file is checked before anything is written: a missing file, an empty
CSV, unknown or missing columns, or a value of the wrong type raise a
``ValueError`` naming the file and the column(s), and no page is produced. The
page is written atomically (a temporary file in the target folder, then
``os.replace``), so a failure never leaves a half-written page.

The page embeds the statistics files, the kept traces and run rows as JSON and
draws every chart with Plotly (inlined, so it opens offline). ``runs.csv`` is read
in chunks (:func:`dashboards.aggregate.iter_runs`, the one reader), so the build's
time and memory grow linearly with the runs and the page does not grow at all:

- A batch of at most :data:`MAX_PAGE_RUNS` runs embeds every row. Filters by
  planner and by parameter range are applied in the browser to the rows; with no
  parameter filter active the headline numbers are those of ``summary.csv`` /
  ``comparison.csv``, otherwise they are recomputed in the page (95 % Wilson
  intervals, exact two-sided McNemar test), the same definitions as the batch
  layer's.
- A larger batch embeds :func:`aggregates` of every run, computed here (counts per
  planner and outcome, the outcome maps' cells for every pair of swept parameters,
  the box statistics of every metric), and the rows of :func:`shown_runs`: the
  :data:`N_WORST_RUNS` worst (:func:`severity_order`), the traced runs the explorer
  may draw and a seeded sample of :data:`N_SAMPLE_RUNS` (the smallest keyed hashes
  of the run ids: the same runs at every build). Only the planner filter applies
  (the counts cannot be re-cut in the page); the run table says what it holds and
  that ``runs.csv`` has the rest.

Choices made here (the contract is silent):

- Outcome maps use the intervals of ``summary.csv`` for a parameter the batch
  layer cut into intervals, so the maps and the summary agree. Otherwise a
  numeric parameter is binned by its distinct values when it has at most
  ``MAX_DISCRETE_VALUES`` of them, else into ``N_CONTINUOUS_BINS``
  equal-width bins over its range in the whole batch. Intervals are half-open
  ``[low, high)`` with the last one closed, and values beyond the end edges
  count in the end bins (as in the batch layer); bins do not move under filters.
- Without a manifest, the swept parameters are the scenario columns of
  ``runs.csv`` holding more than one distinct value.
- The paper's table (planner x ego speed) is shown only for the paper's grid:
  every ego speed is one of the paper's (``espp_traffic.paper.SPEEDS_MPS``, 20,
  25, 30 and 35 m/s) and every (planner, ego speed) pair holds exactly one
  run. A sampled study (about one distinct speed per scenario) never shows it,
  whatever its name.
- Road geometry for the run explorer: the lane widths of the run's network
  (its ``network`` column), from the manifest's ``roads`` or, for a folder
  written before manifests recorded them, from the network itself; the
  shoulder is each run's ``shoulder_width_m``.
- Traces are embedded for at most ``MAX_TRACES`` runs, worst first
  (:func:`severity_order`: collisions by impact speed, then errors, then runs
  without a safe stop, then by smallest distance and TTC), thinned to at most
  ``MAX_TRACE_STEPS`` time steps each (the first and last step always kept), fewer
  when the trace's vehicles would make more than ``MAX_TRACE_ROWS`` rows
  (:func:`trace_steps`), and rounded to ``TRACE_DECIMALS`` decimals (1 mm); the
  traces stop once ``MAX_TRACE_ROWS_TOTAL`` rows are embedded (a note counts them).
  Measured on the traffic study's rows: a trace row is about 60 bytes of JSON and a
  run row about 0.8 kB, so the traces stay under about 8 MB, the rows of a
  ``MAX_PAGE_RUNS`` batch about 4 MB, beside 4.6 MB of inlined Plotly and the
  statistics files (0.7 MB for the traffic study's 7 swept parameters).
- Every page has a run table, worst first, 50 rows a page.
- Plotly is inlined (``plotly_js="inline"``, the page opens anywhere offline) or
  written once as ``plotly.min.js`` beside the page (``"external"``, a page of
  the data alone that still opens offline from its folder).
- Chart and filter titles come from one table, :data:`COLUMN_TITLES` (a
  readable name; the unit from the column's suffix, as in
  ``docs/results-schema.md``).
- ``min_ttc_s`` is clipped at ``TTC_CLIP_S`` on its box plot (runs that never
  close in have TTCs of thousands of seconds); a note counts the runs above
  the clip, and the box statistics use every run.
- The footer names the results folder by its name only, never by its
  absolute path.
- A batch sampled with ``method: saltelli`` gets the panel "Which parameters decide
  the outcome" (``dashboards.sensitivity``: the Sobol indices of ``sensitivity.csv``).
- A batch whose spec names ``references`` (reference drivers) gets the panel
  "Planners against the reference drivers" (:func:`reference_panel`): every
  scenario placed by two swept parameters and coloured by who collided, the
  planner, the reference, both or neither, and the counts of ``summary.csv``'s
  preventability columns. It shows every scenario: the page's filters do not
  apply to it. ``summary.csv`` may carry the preventability columns of any
  reference its header names (:func:`summary_kinds`).
- A boundary search's folder (``search.json`` and ``boundary-maps.json``) gets the
  boundary panel (``dashboards/boundary.py`` and ``boundary.js``): the classifier's
  probability and its 0.5 contour over any pair of the swept parameters, with the runs.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import html
import itertools
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import plotly
import plotly.offline

from dashboards.aggregate import RunsDigest, iter_runs, map_counts, metric_boxes, severity_keys
from dashboards.boundary import boundary_panel
from dashboards.sensitivity import sensitivity_section
from espp_traffic.batch import sink
from espp_traffic.batch.sink import RUNS_CSV
from espp_traffic.batch.stats import (
    QUANTILES,
    compute_statistics,
    summary_columns,
    wilson_interval,
)
from espp_traffic.paper import SPEEDS_MPS as PAPER_SPEEDS_MPS
from espp_traffic.schema import OUTCOMES as RUN_OUTCOMES
from espp_traffic.schema import RunResult, ScenarioParams, metric_columns

ColumnKind = Literal["str", "int", "float", "bool"]

MAX_DISCRETE_VALUES = 10
N_CONTINUOUS_BINS = 5
MAX_TRACES = 200
#: a batch of at most this many runs embeds every row (the filters then apply to every
#: chart); a larger one embeds the counts and box statistics computed here and
#: ``N_WORST_RUNS`` + ``N_SAMPLE_RUNS`` rows (and the traced runs' rows)
MAX_PAGE_RUNS = 5000
N_WORST_RUNS = 500
N_SAMPLE_RUNS = 1000
#: rows (time steps x vehicles) one embedded trace keeps at most, and all traces together
MAX_TRACE_ROWS = 6000
MAX_TRACE_ROWS_TOTAL = 120_000
#: scenarios the reference-driver panel draws at most (the counts use every scenario)
MAX_REFERENCE_SCENARIOS = 20_000
MAX_TRACE_STEPS = 500
TRACE_DECIMALS = 3
TTC_CLIP_S = 10.0
PLOTLY_JS_FILE = "plotly.min.js"
PlotlyJs = Literal["inline", "external"]
DEFAULT_LANE_WIDTHS_M = (4.0, 4.0)

SUMMARY_KINDS: dict[str, ColumnKind] = {
    "planner": "str",
    "group": "str",
    "bin": "str",
    "bin_low": "float",
    "bin_high": "float",
    "n": "int",
    "n_error": "int",
    "collision_rate": "float",
    "collision_ci_low": "float",
    "collision_ci_high": "float",
    "safe_stop_rate": "float",
    "safe_stop_ci_low": "float",
    "safe_stop_ci_high": "float",
    # the outcome column's counts and shares (espp_traffic.batch.stats)
    **{
        f"outcome_{o}_{kind}": ("int" if kind == "n" else "float")
        for o in RUN_OUTCOMES
        for kind in ("n", "rate")
    },
    **{f"{m}_{q}": "float" for m in metric_columns() for q in QUANTILES},
}

COMPARISON_KINDS: dict[str, ColumnKind] = {
    "planner_a": "str",
    "planner_b": "str",
    "outcome": "str",
    "n_pairs": "int",
    "rate_a": "float",
    "rate_b": "float",
    "diff": "float",
    "a_only": "int",
    "b_only": "int",
    "mcnemar_p": "float",
}

TRACE_KINDS: dict[str, ColumnKind] = {
    "t_s": "float",
    "vehicle_id": "str",
    "role": "str",
    "x_m": "float",
    "y_m": "float",
    "heading_rad": "float",
    "speed_mps": "float",
    "length_m": "float",
    "width_m": "float",
    "steer_rad": "float",
    "ay_mps2": "float",
}

_UNITS = (  # longest suffix first
    ("_mps2", "m/s²"),
    ("_radps", "rad/s"),
    ("_mps", "m/s"),
    ("_rad", "rad"),
    ("_vph", "veh/h"),
    ("_1pm", "1/m"),
    ("_ms", "ms"),
    ("_m", "m"),
    ("_s", "s"),
)

_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


def scenario_parameter_columns() -> list[str]:
    """Scenario parameters that are also result columns, in schema order."""
    return [c for c in ScenarioParams.model_fields if c in RunResult.model_fields]


#: Readable names of the columns charts and filters show (the unit comes from the suffix).
COLUMN_TITLES: dict[str, str] = {
    "ego_speed_mps": "ego speed",
    "cutter_rel_speed_mps": "cutter speed relative to ego",
    "gap_m": "cut-in gap",
    "lat_speed_mps": "cutter peak lateral speed",
    "cutter_decel_mps2": "cutter braking",
    "mu": "road friction",
    "traffic_vph": "background traffic",
    "sensor_range_m": "sensor range",
    "shoulder_width_m": "shoulder width",
    "reaction_time_s": "reaction time",
    "time_limit_s": "time limit",
    "sumo_step_s": "SUMO step",
    "vehicle": "ego vehicle",
    "cutter_vehicle": "cutter vehicle",
    "network": "network",
    "cutin": "cut-in generator",
    "time_to_stop_s": "time to standstill",
    "stop_x_m": "standstill position x",
    "stop_y_m": "standstill lateral position",
    "max_abs_steer_rad": "largest road-wheel angle",
    "max_abs_steer_rate_radps": "largest steering rate",
    "max_abs_heading_rad": "largest heading",
    "max_abs_lat_accel_mps2": "largest lateral acceleration",
    "max_abs_sideslip_rad": "largest sideslip",
    "tyre_saturation_s": "time with a saturated tyre",
    "min_ttc_s": "smallest time-to-collision",
    "min_distance_m": "smallest distance to another vehicle",
    "avg_curvature_1pm": "mean path curvature (AC)",
    "response_time_s": "response time (RT)",
    "planner_step_p50_ms": "median planner step time",
    "planner_step_p99_ms": "99th percentile planner step time",
    "planner_step_max_ms": "longest planner step time",
    "collision_time_s": "collision time",
    "impact_speed_mps": "impact speed",
    "trigger_time_s": "trigger time",
    "cutin_gap_m": "measured cut-in gap",
    "cutin_ttc_s": "measured cut-in TTC",
    "cutin_peak_lat_speed_mps": "measured cutter peak lateral speed",
    "t_s": "time from cut-in start",
    "x_m": "x along the road",
    "y_m": "y lateral",
    "heading_rad": "heading",
    "speed_mps": "speed",
    "steer_rad": "road-wheel angle",
    "ay_mps2": "lateral acceleration",
    "gap_to_cutter_m": "gap to cutter",
    "ttc_to_cutter_s": "TTC to cutter",
}


def unit_of(column: str) -> str:
    """Unit of a column from its name's suffix (``"–"`` for a pure number).

    ``_mps2`` -> m/s², ``_radps`` -> rad/s, ``_mps`` -> m/s, ``_rad`` -> rad,
    ``_vph`` -> veh/h, ``_1pm`` -> 1/m, ``_ms`` -> ms, ``_m`` -> m, ``_s`` -> s.
    """
    for suffix, unit in _UNITS:
        if column.endswith(suffix):
            return unit
    return "–"


def axis_label(column: str) -> str:
    """Title of a column: its :data:`COLUMN_TITLES` name (else its name without the
    unit suffix), then the unit in brackets (none for a pure number)."""
    base = COLUMN_TITLES.get(column)
    if base is None:
        base = column
        for suffix, _ in _UNITS:
            if column.endswith(suffix):
                base = column[: -len(suffix)]
                break
        base = base.replace("_", " ")
    unit = unit_of(column)
    return base if unit == "–" else f"{base} ({unit})"


# --------------------------------------------------------------------------- reading


def _read_csv_text(path: Path, *, allow_no_rows: bool = False) -> pd.DataFrame:
    """Read a CSV as strings; an empty file (or one without rows) is an error."""
    if not path.is_file():
        raise ValueError(f"{path}: required file is missing")
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{path}: the file is empty (no header, no rows)") from None
    except pd.errors.ParserError as exc:
        raise ValueError(f"{path}: not a readable CSV file ({exc})") from None
    if frame.empty and not allow_no_rows:
        raise ValueError(f"{path}: the file is empty (a header but no rows)")
    return frame


def _check_columns(path: Path, frame: pd.DataFrame, expected: list[str]) -> None:
    unknown = [c for c in frame.columns if c not in expected]
    if unknown:
        raise ValueError(f"{path}: unknown column(s): {', '.join(map(str, unknown))}")
    missing = [c for c in expected if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing required column(s): {', '.join(missing)}")


def _convert(
    path: Path, frame: pd.DataFrame, kinds: dict[str, tuple[ColumnKind, bool]]
) -> dict[str, list[Any]]:
    """Typed column lists; an empty cell is ``None`` (``NaN`` for floats)."""
    out: dict[str, list[Any]] = {}
    for column, (kind, nullable) in kinds.items():
        if kind == "float":
            out[column] = _float_column(path, column, frame[column])
            continue
        values: list[Any] = []
        for i, raw in enumerate(frame[column].tolist()):
            cell = raw.strip() if isinstance(raw, str) else ""
            try:
                values.append(_parse_cell(cell, kind, nullable))
            except ValueError:
                raise ValueError(
                    f"{path}: column {column}, row {i + 1}: {cell!r} is not a valid {kind}"
                ) from None
        out[column] = values
    return out


def _float_column(path: Path, column: str, cells: pd.Series) -> list[float]:
    """A float column of text cells: an empty cell ``NaN``, every other cell what
    ``float`` makes of it (vectorised; the cells numpy does not parse go through
    ``float``)."""
    text = cells.astype(object).to_numpy().copy()
    empty = np.array([not isinstance(c, str) or not c.strip() for c in text], dtype=bool)
    text[empty] = "nan"
    try:  # Python's float of every cell (numpy calls it on an object array)
        return text.astype("float64").tolist()  # type: ignore[no-any-return]
    except ValueError:
        for i, c in enumerate(text):
            try:
                float(c)
            except ValueError:
                raise ValueError(
                    f"{path}: column {column}, row {i + 1}: {c.strip()!r} is not a valid float"
                ) from None
        raise


def _parse_cell(cell: str, kind: ColumnKind, nullable: bool) -> Any:
    if kind == "str":
        return cell
    if kind == "float":
        return math.nan if cell == "" else float(cell)
    if cell == "":
        if nullable:
            return None
        raise ValueError(cell)
    if kind == "int":
        return int(float(cell)) if float(cell).is_integer() else int(cell)
    low = cell.lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    raise ValueError(cell)


def read_runs(results_dir: Path) -> dict[str, list[Any]]:
    """``runs.csv`` of ``results_dir`` whole, as column lists, read by
    :func:`dashboards.aggregate.iter_runs` (the batch layer's rules: typed from
    ``RunResult``, the first row of a duplicate run id kept).

    Raises
    ------
    ValueError
        If the file is missing or holds no row, or a row is refused (naming the run
        id and the column).
    """
    path = results_dir / RUNS_CSV
    chunks = list(iter_runs(results_dir))
    if not chunks:
        raise ValueError(f"{path}: the file is empty (no rows)")
    frame = pd.concat(chunks, ignore_index=True)
    return {c: frame[c].tolist() for c in frame.columns}


def _read_table(
    path: Path, kinds: dict[str, ColumnKind], *, allow_no_rows: bool
) -> list[dict[str, Any]]:
    frame = _read_csv_text(path, allow_no_rows=allow_no_rows)
    _check_columns(path, frame, list(kinds))
    cols = _convert(path, frame, {c: (k, False) for c, k in kinds.items()})
    n = len(frame)
    return [{c: cols[c][i] for c in kinds} for i in range(n)]


def summary_kinds(columns: list[str]) -> dict[str, ColumnKind]:
    """The columns a ``summary.csv`` with this header must have: ``SUMMARY_KINDS``, and
    the preventability columns of every reference its header names
    (:func:`espp_traffic.batch.stats.summary_columns`; ``docs/results-schema.md``,
    "summary.csv with references"), counts as integers."""
    kinds = dict(SUMMARY_KINDS)
    every, counts = summary_columns(columns)
    for name in every:
        kinds.setdefault(name, "int" if name in counts else "float")
    return kinds


#: ``summary.csv`` columns added after the committed studies were written (the outcome
#: counts and the quantiles of the metrics from rank 10 on): a file lacking only these
#: was written by an earlier version and is recomputed, not refused
LATER_SUMMARY_COLUMNS = frozenset(
    [c for c in SUMMARY_KINDS if c.startswith("outcome_")]
    + [f"{m}_{q}" for m in metric_columns()[10:] for q in QUANTILES]
)


def _summary_predates_columns(path: Path) -> bool:
    """``summary.csv`` lacks some of :data:`LATER_SUMMARY_COLUMNS` and nothing else, and
    has no column this version does not know: written by an earlier version."""
    try:
        header = set(pd.read_csv(path, nrows=0).columns.tolist())
    except (pd.errors.EmptyDataError, pd.errors.ParserError):
        return False  # read_summary names the problem
    missing = set(SUMMARY_KINDS) - header
    known = set(summary_kinds(sorted(header)))
    return bool(missing) and missing <= LATER_SUMMARY_COLUMNS and header <= known


def read_summary(path: Path) -> list[dict[str, Any]]:
    """Read and check ``summary.csv`` (columns exactly :func:`summary_kinds` of its header:
    ``SUMMARY_KINDS`` and the references' preventability columns)."""
    header = list(_read_csv_text(path).columns)
    rows = _read_table(path, summary_kinds(header), allow_no_rows=False)
    if not any(r["group"] == "all" for r in rows):
        raise ValueError(f"{path}: column group: no row with group 'all'")
    return rows


def read_comparison(path: Path, n_planners: int) -> list[dict[str, Any]]:
    """Read and check ``comparison.csv``; it may hold no rows for one planner."""
    if n_planners < 2 and path.is_file() and path.stat().st_size == 0:
        return []
    rows = _read_table(path, COMPARISON_KINDS, allow_no_rows=n_planners < 2)
    bad = sorted({r["outcome"] for r in rows if r["outcome"] not in ("collision", "safe_stop")})
    if bad:
        raise ValueError(f"{path}: column outcome: unknown value(s) {', '.join(bad)}")
    return rows


def read_manifest(path: Path) -> dict[str, Any] | None:
    """Read ``manifest.json`` if present (``None`` otherwise)."""
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{path}: expected a JSON object")
    for key, typ in (("swept", list), ("planners", list), ("name", str)):
        if key in manifest and not isinstance(manifest[key], typ):
            raise ValueError(f"{path}: field {key} must be a {typ.__name__}")
    if "roads" in manifest:
        _check_roads(path, manifest["roads"])
    return manifest


def _read_trace_fast(path: Path) -> dict[str, list[Any]] | None:
    """A trace with its numbers parsed by pandas' C parser; ``None`` if the file is not
    exactly a trace (other columns, a cell that is not a number, no rows), for
    :func:`read_trace` to name the problem."""
    floats = [c for c, k in TRACE_KINDS.items() if k == "float"]
    try:
        frame = pd.read_csv(
            path,
            dtype={c: ("float64" if c in floats else str) for c in TRACE_KINDS},
            keep_default_na=False,
            na_values={c: [""] for c in floats},
        )
    except (ValueError, TypeError, OverflowError, pd.errors.ParserError):
        return None
    if list(frame.columns) != list(TRACE_KINDS) or frame.empty:
        return None
    text = [c for c in TRACE_KINDS if c not in floats]
    if frame[text].isna().to_numpy().any():
        return None
    out: dict[str, list[Any]] = {}
    for c in TRACE_KINDS:
        out[c] = frame[c].tolist() if c in floats else frame[c].astype(object).str.strip().tolist()
    return out


def read_trace(path: Path) -> dict[str, list[Any]]:
    """Read and check one ``traces/<run_id>.csv`` (columns exactly ``TRACE_KINDS``)."""
    fast = _read_trace_fast(path)
    if fast is not None:
        cols = fast
    else:
        frame = _read_csv_text(path)
        _check_columns(path, frame, list(TRACE_KINDS))
        cols = _convert(path, frame, {c: (k, True) for c, k in TRACE_KINDS.items()})
    bad = sorted({r for r in cols["role"] if r not in ("ego", "cutter", "traffic")})
    if bad:
        raise ValueError(f"{path}: column role: unknown value(s) {', '.join(bad)}")
    return cols


def _recompute_statistics(results_dir: Path) -> tuple[Path, Path]:
    """summary.csv/comparison.csv as the batch layer's ``write_statistics`` writes them,
    computed from the folder in place (its store read, nothing written there) and
    written into a scratch folder."""
    scratch = Path(tempfile.mkdtemp(prefix="espp-dashboard-stats-"))
    summary, comparison = compute_statistics(results_dir)
    paths = scratch / "summary.csv", scratch / "comparison.csv"
    summary.to_csv(paths[0], index=False, na_rep="")
    comparison.to_csv(paths[1], index=False, na_rep="")
    return paths


# --------------------------------------------------------------------------- analysis


def planner_order(
    runs: dict[str, list[Any]], manifest: dict[str, Any] | None, summary: list[dict[str, Any]]
) -> list[str]:
    """Planners in the manifest's order, then any others in order of appearance."""
    present = list(dict.fromkeys(runs["planner"]))
    order: list[str] = []
    sources = [
        (manifest or {}).get("planners", []),
        [r["planner"] for r in summary],
        present,
    ]
    for source in sources:
        for p in source:
            if p in present and p not in order:
                order.append(p)
    return order


def swept_parameters(runs: dict[str, list[Any]], manifest: dict[str, Any] | None) -> list[str]:
    """The scenario parameters that vary in the batch.

    The manifest's ``swept`` list (restricted to columns of ``runs.csv``) when
    there is a manifest, else every scenario column with more than one value.
    """
    if manifest is not None and "swept" in manifest:
        return [p for p in manifest["swept"] if p in runs]
    out = []
    for col in scenario_parameter_columns():
        values = {_key(v) for v in runs[col]}
        if len(values) > 1:
            out.append(col)
    return out


def _key(v: Any) -> Any:
    return "nan" if isinstance(v, float) and math.isnan(v) else v


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def parameter_bins(values: list[Any]) -> dict[str, Any]:
    r"""Bins of one swept parameter for the outcome maps.

    Strings and numeric parameters with at most ``MAX_DISCRETE_VALUES``
    distinct values give one bin per value (``kind = "discrete"``). Otherwise
    the range ``[v_min, v_max]`` is split into ``N_CONTINUOUS_BINS`` equal bins
    with edges :math:`e_i = v_{min} + i (v_{max} - v_{min}) / N`, a value
    :math:`v` falling in bin :math:`i` when :math:`e_i \le v < e_{i+1}` (the
    last bin also holds :math:`v_{max}`).
    """
    finite = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    distinct = sorted(set(finite), key=lambda v: (isinstance(v, str), v))
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in distinct)
    if not numeric or len(distinct) <= MAX_DISCRETE_VALUES:
        labels = [f"{v:.10g}" if numeric else str(v) for v in distinct]
        return {"kind": "discrete", "values": distinct, "labels": labels}
    lo, hi = float(distinct[0]), float(distinct[-1])
    n = N_CONTINUOUS_BINS
    edges = [lo + i * (hi - lo) / n for i in range(n)] + [hi]
    labels = [
        f"[{_fmt(edges[i])}, {_fmt(edges[i + 1])}{']' if i == n - 1 else ')'}" for i in range(n)
    ]
    return {"kind": "continuous", "edges": edges, "labels": labels}


def bins_from_summary(summary: list[dict[str, Any]], param: str) -> dict[str, Any] | None:
    """The intervals ``summary.csv`` uses for ``param`` (``None`` if it has none).

    Only a complete, contiguous set of intervals (``bin_low < bin_high``, each
    bin's ``bin_high`` the next one's ``bin_low``) is taken; point bins (a
    discrete parameter) give ``None``.
    """
    rows = [r for r in summary if r["group"] == param]
    spans: dict[tuple[float, float], str] = {}
    for r in rows:
        lo, hi = r["bin_low"], r["bin_high"]
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            return None
        spans.setdefault((lo, hi), r["bin"])
    if not spans:
        return None
    ordered = sorted(spans)
    if any(not math.isclose(a[1], b[0]) for a, b in itertools.pairwise(ordered)):
        return None
    edges = [lo for lo, _ in ordered] + [ordered[-1][1]]
    return {"kind": "continuous", "edges": edges, "labels": [spans[k] for k in ordered]}


def is_paper_table(runs: dict[str, list[Any]], manifest: dict[str, Any] | None) -> bool:
    """Whether the batch is the paper's grid: every ego speed one of the paper's
    (:data:`espp_traffic.paper.SPEEDS_MPS`) and one run per (planner, speed) pair,
    every planner at every speed. ``manifest`` is not consulted: a name says
    nothing about the grid."""
    del manifest
    speeds = set(runs["ego_speed_mps"])
    if not speeds or not speeds <= set(PAPER_SPEEDS_MPS):
        return False
    cells: dict[tuple[str, float], int] = {}
    for p, v in zip(runs["planner"], runs["ego_speed_mps"], strict=True):
        cells[(p, v)] = cells.get((p, v), 0) + 1
    planners = set(runs["planner"])
    return len(cells) == len(speeds) * len(planners) and all(n == 1 for n in cells.values())


def statistics_consistent(
    status_counts: dict[tuple[str, str], int],
    planners: list[str],
    summary: list[dict[str, Any]],
    comparison: list[dict[str, Any]],
) -> list[str]:
    """Reasons why the statistics files do not describe ``runs.csv`` (empty if they do).

    ``summary.csv``'s ``all`` rows must count, per planner, the ``ok`` and
    ``error`` runs of ``runs.csv`` (``status_counts``: runs per (planner, status)),
    and ``comparison.csv`` must hold both outcomes for every pair of planners.
    """
    problems = []
    all_rows = {r["planner"]: r for r in summary if r["group"] == "all"}
    for p in planners:
        n_ok = status_counts.get((p, "ok"), 0)
        n_err = status_counts.get((p, "error"), 0)
        row = all_rows.get(p)
        if row is None:
            problems.append(f"summary.csv has no 'all' row for planner {p}")
        elif (row["n"], row["n_error"]) != (n_ok, n_err):
            problems.append(
                f"summary.csv counts {row['n']} ok / {row['n_error']} error runs for {p}, "
                f"runs.csv holds {n_ok} / {n_err}"
            )
    pairs = {(r["planner_a"], r["planner_b"], r["outcome"]) for r in comparison}
    for i, a in enumerate(planners):
        for b in planners[i + 1 :]:
            for outcome in ("collision", "safe_stop"):
                if (a, b, outcome) not in pairs and (b, a, outcome) not in pairs:
                    problems.append(f"comparison.csv has no {outcome} row for {a} / {b}")
    return problems


def lane_widths(
    runs: dict[str, list[Any]], manifest: dict[str, Any] | None
) -> tuple[dict[str, list[float]], list[str]]:
    """Lane widths (right to left) of each network the runs ran on, and notes.

    From the manifest's ``roads`` (the batch layer records the road of every
    network of the spec); for a network it does not hold (a folder written
    before manifests recorded roads) read from the network itself
    (:func:`espp_traffic.batch.sink.network_road`); a network known to neither
    is drawn as the paper's two 4 m lanes, with a note saying so.
    """
    recorded = (manifest or {}).get("roads") or {}
    widths: dict[str, list[float]] = {}
    notes: list[str] = []
    for network in dict.fromkeys(runs["network"]):
        if network in recorded:
            widths[network] = [float(w) for w in recorded[network]["lane_widths_m"]]
            continue
        try:
            widths[network] = sink.network_road(network)["lane_widths_m"]
        except ValueError:
            widths[network] = list(DEFAULT_LANE_WIDTHS_M)
            notes.append(f"network {network}: road unknown, drawn as two 4 m lanes")
    return widths, notes


def _check_roads(path: Path, roads: Any) -> None:
    if not isinstance(roads, dict):
        raise ValueError(f"{path}: field roads must be a dict")
    for name, road in roads.items():
        w = road.get("lane_widths_m") if isinstance(road, dict) else None
        if not (
            isinstance(w, list)
            and w
            and all(isinstance(x, int | float) and not isinstance(x, bool) and x > 0 for x in w)
        ):
            raise ValueError(
                f"{path}: field roads.{name}.lane_widths_m must be a list of positive numbers"
            )


def _num(v: Any, default: float) -> float:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else default


def severity_order(runs: dict[str, list[Any]]) -> list[int]:
    """Row indices of ``runs``, worst first.

    Collisions first (highest ``impact_speed_mps`` first), then error rows, then
    runs without a safe stop, then the rest; within each group the smallest
    ``min_distance_m``, then the smallest ``min_ttc_s``, then file order.
    """

    def key(i: int) -> tuple[int, float, float, float, int]:
        collision = runs["collision"][i] is True
        error = runs["status"][i] != "ok"
        unsafe = runs["safe_stop"][i] is not True
        group = 0 if collision else 1 if error else 2 if unsafe else 3
        impact = -_num(runs["impact_speed_mps"][i], 0.0) if collision else 0.0
        return (
            group,
            impact,
            _num(runs["min_distance_m"][i], math.inf),
            _num(runs["min_ttc_s"][i], math.inf),
            i,
        )

    return sorted(range(len(runs["run_id"])), key=key)


def trace_steps(n_rows: int, n_times: int) -> int:
    """Time steps an embedded trace keeps at most: ``MAX_TRACE_STEPS``, fewer when its
    vehicles would make more than ``MAX_TRACE_ROWS`` rows (rows per step the mean of
    the trace's, rounded up), never fewer than 2 (the first and last step)."""
    per_step = math.ceil(n_rows / max(n_times, 1))
    return max(2, min(MAX_TRACE_STEPS, MAX_TRACE_ROWS // max(per_step, 1)))


def _thin_trace(cols: dict[str, list[Any]]) -> dict[str, list[Any]]:
    """Keep at most :func:`trace_steps` time steps (every k-th, the first and the last
    kept) and round the numbers."""
    times = sorted(set(cols["t_s"]))
    max_steps = trace_steps(len(cols["t_s"]), len(times))
    keep_all = len(times) <= max_steps
    if not keep_all:
        stride = math.ceil((len(times) - 1) / (max_steps - 1))
        kept = set(times[::stride]) | {times[-1]}
    idx = [i for i, t in enumerate(cols["t_s"]) if keep_all or t in kept]
    out: dict[str, list[Any]] = {}
    for c, kind in TRACE_KINDS.items():
        vals = [cols[c][i] for i in idx]
        if kind == "float":
            vals = [round(v, TRACE_DECIMALS) for v in vals]
        out[c] = vals
    return out


# --------------------------------------------------------------------------- references


def manifest_references(manifest: dict[str, Any] | None, planners: list[str]) -> list[str]:
    """The spec's reference drivers (``spec.references`` of the manifest) that have runs."""
    spec = (manifest or {}).get("spec")
    refs = spec.get("references") if isinstance(spec, dict) else None
    return [r for r in refs or [] if isinstance(r, str) and r in planners]


def reference_panel(
    runs: dict[str, Any], planners: list[str], references: list[str], swept: list[str]
) -> dict[str, Any] | None:
    """What the "planners against the reference drivers" panel draws (``None`` without
    references).

    Per scenario (sorted by ``scenario_index``): the swept parameters' values and, per
    planner and reference, ``1`` (collided), ``0`` (no collision) or ``None`` (no ok
    run; the first row of a scenario and planner counts). Per planner that is not a
    reference and per reference, the counts of ``summary.csv``'s ``all`` row
    (``preventable_by_<ref>_*``, ``beyond_<ref>_*``) recomputed from those outcomes,
    with 95 % Wilson intervals, and ``both``: scenarios where both collided. The
    drawn scenarios are at most :data:`MAX_REFERENCE_SCENARIOS`: those where some
    planner or reference collided first, then the others, each in index order
    (``shown`` of ``total``); the counts are over every scenario.
    """
    if not references:
        return None
    frame = pd.DataFrame(
        {c: runs[c] for c in ["scenario_index", "planner", "status", "collision", *swept]}
    )
    frame = frame.astype({"planner": object, "status": object})
    firsts = frame.drop_duplicates("scenario_index").sort_values("scenario_index")
    order = firsts["scenario_index"].tolist()
    scenarios: dict[str, list[Any]] = {"scenario_index": order}
    for param in swept:
        scenarios[param] = firsts[param].astype(object).tolist()
    # the first row of a scenario and planner: 1 collided, 0 not, None no ok run
    mine = frame[frame["planner"].isin(planners)].drop_duplicates(["planner", "scenario_index"])
    ok = (mine["status"] == "ok").to_numpy()
    hit = (mine["collision"] == True).to_numpy()  # noqa: E712 (object column)
    code = np.where(ok, np.where(hit, 1.0, 0.0), np.nan)
    position = pd.Index(order)
    grid = np.full((len(planners), len(order)), np.nan)
    rows = pd.Index(planners).get_indexer(mine["planner"])
    grid[rows, position.get_indexer(mine["scenario_index"])] = code
    codes = {p: [None if np.isnan(v) else int(v) for v in grid[i]] for i, p in enumerate(planners)}
    pairs = []
    for ref in references:
        b = grid[planners.index(ref)]
        for planner in [p for p in planners if p not in references]:
            a = grid[planners.index(planner)]
            both = ~np.isnan(a) & ~np.isnan(b)
            n_prev = int((both & (b == 0)).sum())
            k_prev = int((both & (b == 0) & (a == 1)).sum())
            n_beyond = int((both & (b == 1)).sum())
            k_beyond = int((both & (b == 1) & (a == 0)).sum())
            pairs.append(
                {
                    "planner": planner,
                    "reference": ref,
                    "preventable_n": n_prev,
                    "preventable_collisions": k_prev,
                    "preventable_ci": list(wilson_interval(k_prev, n_prev)),
                    "beyond_n": n_beyond,
                    "beyond_avoided": k_beyond,
                    "beyond_ci": list(wilson_interval(k_beyond, n_beyond)),
                    "both": n_beyond - k_beyond,
                }
            )
    total = len(order)
    if total > MAX_REFERENCE_SCENARIOS:
        collided = (grid == 1).any(axis=0)
        hit_k = np.flatnonzero(collided)
        rest = np.flatnonzero(~collided)
        keep = sorted(np.concatenate([hit_k, rest])[:MAX_REFERENCE_SCENARIOS].tolist())
        scenarios = {c: [v[k] for k in keep] for c, v in scenarios.items()}
        codes = {p: [v[k] for k in keep] for p, v in codes.items()}
    return {
        "references": references,
        "scenarios": scenarios,
        "codes": codes,
        "pairs": pairs,
        "shown": len(scenarios["scenario_index"]),
        "total": total,
    }


# --------------------------------------------------------------------------- page


@dataclass
class DashboardData:
    """Everything the page embeds (JSON-serialisable through :meth:`payload`)."""

    title: str
    runs: dict[str, list[Any]]
    summary: list[dict[str, Any]]
    comparison: list[dict[str, Any]]
    planners: list[str]
    swept: list[str]
    bins: dict[str, dict[str, Any]]
    paper_table: bool
    lane_widths_m: dict[str, list[float]]  # per network
    traces: dict[str, dict[str, list[Any]]]
    stale: list[str]
    notes: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    references: dict[str, Any] | None = None  # reference_panel(...)
    boundary: dict[str, Any] | None = None  # dashboards.boundary.boundary_panel(...)
    panels: list[str] = field(default_factory=list)  # self-contained <section>s, in order
    n_runs: int = 0  # runs in the batch (``runs`` may hold fewer: see ``aggregated``)
    #: ``None`` when ``runs`` holds every run; else what the page draws instead of
    #: recounting rows (:func:`aggregates`)
    aggregated: dict[str, Any] | None = None
    #: why each embedded row is there ("worst", "traced", "sample"; "" when all are)
    row_kind: list[str] = field(default_factory=list)
    #: indices of ``runs`` worst first (:func:`severity_order`), the run table's order
    table_order: list[int] = field(default_factory=list)

    def payload(self) -> dict[str, Any]:
        columns = list(self.runs)
        labels = {c: axis_label(c) for c in columns}
        labels.update({c: axis_label(c) for c in [*TRACE_KINDS, *COLUMN_TITLES]})
        return _jsonable(
            {
                "title": self.title,
                "columns": columns,
                "runs": self.runs,
                "summary": self.summary,
                "comparison": self.comparison,
                "planners": self.planners,
                "swept": self.swept,
                "bins": self.bins,
                "paper_table": self.paper_table,
                "lane_widths_m": self.lane_widths_m,
                "traces": self.traces,
                "stale": self.stale,
                "notes": self.notes,
                "meta": self.meta,
                "labels": labels,
                "metrics": metric_columns(),
                "trace_order": list(self.traces),
                "ttc_clip_s": TTC_CLIP_S,
                "references": self.references,
                "boundary": self.boundary,
                "n_runs": self.n_runs or len(self.runs.get("run_id", [])),
                "aggregated": self.aggregated,
                "row_kind": self.row_kind,
                "table_order": self.table_order,
            }
        )


def _jsonable(obj: Any) -> Any:
    """``NaN`` -> ``None`` throughout (JSON has no NaN)."""
    if isinstance(obj, float):
        return None if math.isnan(obj) or math.isinf(obj) else obj
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def _traced_run_ids(results_dir: Path) -> set[str]:
    """Run ids with a ``traces/<run_id>.csv`` file (one listing of the folder)."""
    trace_dir = results_dir / "traces"
    if not trace_dir.is_dir():
        return set()
    return {
        f.name[: -len(".csv")]
        for f in os.scandir(trace_dir)
        if f.name.endswith(".csv") and f.is_file()
    }


def digest_runs(results_dir: Path, manifest: dict[str, Any] | None, traced: set[str]) -> RunsDigest:
    """Stream ``runs.csv`` (:func:`dashboards.aggregate.iter_runs`) into a
    :class:`~dashboards.aggregate.RunsDigest`: the columns the counts and the maps
    need for every run, every row while there are at most :data:`MAX_PAGE_RUNS`,
    the :data:`N_WORST_RUNS` worst, the :data:`MAX_TRACES` worst traced runs and the
    seeded sample of :data:`N_SAMPLE_RUNS`.

    Raises
    ------
    ValueError
        If ``runs.csv`` is missing, holds no row or a row is refused.
    """
    keep = [
        "planner",
        "status",
        "outcome",
        "collision",
        "safe_stop",
        "scenario_index",
        "network",
        "ego_speed_mps",
        *((manifest or {}).get("swept") or scenario_parameter_columns()),
        *metric_columns(),
    ]
    keep = [c for c in dict.fromkeys(keep) if c in RunResult.model_fields or c == "scenario_index"]
    digest = RunsDigest(
        keep,
        traced,
        n_all=MAX_PAGE_RUNS,
        n_worst=N_WORST_RUNS,
        n_traced=MAX_TRACES,
        n_sample=N_SAMPLE_RUNS,
    )
    for chunk in iter_runs(results_dir):
        digest.add(chunk)
    if digest.n == 0:
        raise ValueError(f"{results_dir / RUNS_CSV}: the file is empty (no rows)")
    return digest


def _columns(frame: pd.DataFrame) -> dict[str, list[Any]]:
    return {c: frame[c].tolist() for c in frame.columns if c != "_position"}


def _distinct(frame: pd.DataFrame) -> dict[str, list[Any]]:
    """Each column's distinct values in order of appearance (NaN once)."""
    return {c: pd.unique(frame[c].astype(object)).tolist() for c in frame.columns}


def shown_runs(digest: RunsDigest) -> tuple[pd.DataFrame, list[str]]:
    """The rows an aggregated page embeds, worst first: the worst runs, the traced
    runs the page may draw, then the seeded sample (a run once), with why each is
    there."""
    parts, kinds = [], []
    for kind, top in (
        ("worst", digest.worst),
        ("traced", digest.worst_traced),
        ("sample", digest.sample),
    ):
        if top.rows is not None:
            parts.append(top.rows)
            kinds += [kind] * len(top.rows)
    frame = pd.concat(parts, ignore_index=True).assign(_kind=kinds)
    frame = frame.drop_duplicates("run_id", keep="first")
    order = np.lexsort(severity_keys(frame, frame["_position"].to_numpy())[::-1])
    frame = frame.iloc[order].reset_index(drop=True)
    return frame.drop(columns=["_kind"]), frame["_kind"].tolist()


def aggregates(
    frame: pd.DataFrame,
    planners: list[str],
    bins: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """What an aggregated page draws, from every run (``frame``: the digest's columns):

    - ``counts[planner]``: ``n`` (runs), ``n_ok``, ``n_error``, ``collision`` and
      ``safe_stop`` (ok runs with each), ``outcomes`` (runs per value of the outcome
      column, every run);
    - ``maps``: :func:`dashboards.aggregate.map_counts` over ``bins``;
    - ``boxes``: :func:`dashboards.aggregate.metric_boxes`, and ``ttc_above_clip``:
      ok runs whose ``min_ttc_s`` exceeds :data:`TTC_CLIP_S`, ``ttc_min``: the
      smallest ``min_ttc_s`` of the ok runs.
    """
    ok = frame["status"] == "ok"
    counts: dict[str, Any] = {}
    for p in planners:
        mine = frame["planner"] == p
        outcomes = frame.loc[mine, "outcome"].astype(object).value_counts()
        counts[p] = {
            "n": int(mine.sum()),
            "n_ok": int((mine & ok).sum()),
            "n_error": int((mine & ~ok).sum()),
            "collision": int((mine & ok & (frame["collision"] == True)).sum()),  # noqa: E712
            "safe_stop": int((mine & ok & (frame["safe_stop"] == True)).sum()),  # noqa: E712
            "outcomes": {str(k): int(v) for k, v in outcomes.items()},
        }
    ttc = pd.to_numeric(frame.loc[ok & frame["planner"].isin(planners), "min_ttc_s"])
    ttc = ttc[np.isfinite(ttc)]
    return {
        "counts": counts,
        "maps": map_counts(frame, planners, bins),
        "boxes": metric_boxes(frame, planners),
        "ttc_above_clip": int((ttc > TTC_CLIP_S).sum()),
        "ttc_min": float(ttc.min()) if len(ttc) else None,
    }


def load_results(results_dir: Path) -> DashboardData:
    """Read and check every file of a results folder.

    ``runs.csv`` is streamed in chunks (:func:`digest_runs`): a batch of at most
    :data:`MAX_PAGE_RUNS` runs embeds every row; a larger one embeds
    :func:`aggregates` of every run and the rows :func:`shown_runs` picks.

    Raises
    ------
    ValueError
        On a missing required file, an empty CSV, unknown or missing columns, or
        a cell of the wrong type; the message names the file and the column(s).
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise ValueError(f"{results_dir}: results folder does not exist")
    manifest = read_manifest(results_dir / "manifest.json")
    traced = _traced_run_ids(results_dir)
    digest = digest_runs(results_dir, manifest, traced)
    frame = digest.frame()
    everything = digest.all_rows()
    distinct = _distinct(
        frame[
            [
                c
                for c in frame.columns
                if c not in metric_columns() or c in scenario_parameter_columns()
            ]
        ]
    )
    planners_present = distinct["planner"]
    n_planners = len(planners_present)

    summary_path = results_dir / "summary.csv"
    comparison_path = results_dir / "comparison.csv"
    notes = []
    scratch: Path | None = None
    older = summary_path.is_file() and _summary_predates_columns(summary_path)
    if older or not summary_path.is_file() or not comparison_path.is_file():
        new_summary, new_comparison = _recompute_statistics(results_dir)
        scratch = new_summary.parent
        if older:
            summary_path = new_summary
            notes.append(
                "summary.csv was written before some of its columns existed (the outcome "
                "counts, later metrics): recomputed from runs.csv"
            )
        elif not summary_path.is_file():
            summary_path = new_summary
            notes.append("summary.csv was missing: recomputed from runs.csv")
        if not comparison_path.is_file():
            comparison_path = new_comparison
            notes.append("comparison.csv was missing: recomputed from runs.csv")
    try:
        summary = read_summary(summary_path)
        comparison = read_comparison(comparison_path, n_planners)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)

    planners = planner_order({"planner": planners_present}, manifest, summary)
    swept = swept_parameters(distinct, manifest)
    if manifest is not None:
        ignored = [p for p in manifest.get("swept", []) if p not in distinct]
        if ignored:
            notes.append(f"swept parameters without a runs.csv column: {', '.join(ignored)}")
    bins = {p: bins_from_summary(summary, p) or parameter_bins(distinct[p]) for p in swept}

    if everything is not None:
        runs = _columns(everything)
        row_kind: list[str] = []
        table_order = severity_order(runs)
        aggregated = None
    else:
        shown, row_kind = shown_runs(digest)
        runs = _columns(shown)
        table_order = list(range(len(shown)))
        aggregated = aggregates(frame, planners, bins)
        n_sample = row_kind.count("sample")
        notes.append(
            f"{digest.n} runs: the charts count every run; the run table and the explorer "
            f"hold {len(shown)} of them (the {row_kind.count('worst')} worst, "
            f"{row_kind.count('traced')} more traced runs and a seeded sample of {n_sample}); "
            "every run is in runs.csv"
        )

    traces: dict[str, dict[str, list[Any]]] = {}
    n_rows = 0
    if digest.worst_traced.rows is not None:
        for run_id in digest.worst_traced.rows["run_id"].tolist():
            if len(traces) >= MAX_TRACES or n_rows >= MAX_TRACE_ROWS_TOTAL:
                break
            trace = _thin_trace(read_trace(results_dir / "traces" / f"{run_id}.csv"))
            n_rows += len(trace["t_s"])
            traces[run_id] = trace
    n_files = digest.n_traced_rows
    if n_files > len(traces):
        notes.append(
            f"{n_files} traces in the folder; the {len(traces)} worst runs' are embedded"
            f" (at most {MAX_TRACES} traces, {MAX_TRACE_ROWS_TOTAL} trace rows)"
        )

    meta = {
        "results_dir": results_dir.resolve().name,
        "built_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "plotly": plotly.__version__,
    }
    if manifest is not None:
        for key in ("name", "spec_hash", "master_seed", "n_runs", "created_utc", "versions"):
            if key in manifest:
                meta[key] = manifest[key]
    title = str((manifest or {}).get("name") or results_dir.resolve().name)
    roads, road_notes = lane_widths({"network": distinct["network"]}, manifest)
    notes.extend(road_notes)
    status_counts = {
        (str(p), str(st)): int(n)
        for (p, st), n in frame.groupby(["planner", "status"], observed=True).size().items()
    }
    paper = everything is not None and is_paper_table(_columns(everything), manifest)
    references = manifest_references(manifest, planners)
    ref_columns = ["scenario_index", "planner", "status", "collision", *swept]
    return DashboardData(
        title=title,
        runs=runs,
        summary=summary,
        comparison=comparison,
        planners=planners,
        swept=swept,
        bins=bins,
        paper_table=paper,
        lane_widths_m=roads,
        traces=traces,
        stale=statistics_consistent(status_counts, planners, summary, comparison),
        notes=notes,
        meta=meta,
        references=reference_panel(
            {c: frame[c] for c in ref_columns} if references else {},
            planners,
            references,
            swept,
        ),
        boundary=boundary_panel(results_dir),
        panels=[p for p in (sensitivity_section(results_dir),) if p],
        n_runs=digest.n,
        aggregated=aggregated,
        row_kind=row_kind,
        table_order=table_order,
    )


def _asset(name: str) -> str:
    return (Path(__file__).parent / name).read_text(encoding="utf-8")


def _script_json(obj: Any) -> str:
    """JSON safe to place inside a ``<script>`` element."""
    text = json.dumps(obj, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render_html(data: DashboardData, plotly_js: PlotlyJs = "inline") -> str:
    """The page: template, style, Plotly, the embedded data and the page script.

    ``plotly_js="inline"`` embeds Plotly in the page; ``"external"`` loads it from
    ``plotly.min.js`` in the page's folder (:func:`build_dashboard` writes it).
    """
    if plotly_js == "inline":
        plotly_tag = "<script>\n" + plotly.offline.get_plotlyjs() + "\n</script>"
    elif plotly_js == "external":
        plotly_tag = f'<script src="{PLOTLY_JS_FILE}"></script>'
    else:
        raise ValueError(f"plotly_js: must be 'inline' or 'external', got {plotly_js!r}")
    page = _asset("template.html")
    replacements = {
        "{{TITLE}}": html.escape(data.title),
        "{{STYLE}}": _asset("dashboard.css"),
        "{{PLOTLYJS}}": plotly_tag,
        "{{DATA}}": _script_json(data.payload()),
        "{{SCRIPT}}": _asset("dashboard.js") + "\n" + _asset("boundary.js"),
        "{{PANELS}}": "".join(data.panels),
    }
    # Substitute in one pass so no inserted text is scanned for placeholders.
    out, rest = [], page
    while rest:
        hits = [(rest.find(k), k) for k in replacements if rest.find(k) >= 0]
        if not hits:
            out.append(rest)
            break
        pos, key = min(hits)
        out.append(rest[:pos])
        out.append(replacements[key])
        rest = rest[pos + len(key) :]
    return "".join(out)


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _write_atomic(out_file: Path, text: str) -> None:
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out_file.name}.", suffix=".tmp", dir=out_file.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp_name, 0o666 & ~_current_umask())  # mkstemp makes it private (0600)
        os.replace(tmp_name, out_file)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def build_dashboard(results_dir: Path, out_file: Path, *, plotly_js: PlotlyJs = "inline") -> Path:
    """Build the dashboard of a results folder into one HTML file.

    Parameters
    ----------
    results_dir
        Folder holding ``runs.csv`` and (see the module docstring) the other files.
    out_file
        Page to write; its folder is created if needed. Written atomically.
    plotly_js
        ``"inline"`` (default): Plotly inside the page, one self-contained file.
        ``"external"``: the page loads ``plotly.min.js`` from its own folder,
        written there too (replaced if present), so a page holds its data only.

    Returns
    -------
    Path
        ``out_file``.

    Raises
    ------
    ValueError
        If the folder's files are missing, empty or malformed (nothing is written).
    """
    out_file = Path(out_file)
    text = render_html(load_results(Path(results_dir)), plotly_js)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    if plotly_js == "external":
        _write_atomic(out_file.parent / PLOTLY_JS_FILE, plotly.offline.get_plotlyjs())
    _write_atomic(out_file, text)
    return out_file


def cli_dashboard(args: argparse.Namespace) -> int:
    """``espp-traffic dashboard DIR [--out FILE] [--plotly-js inline|external]``
    (default ``DIR/dashboard.html``, Plotly inlined)."""
    results_dir = Path(args.dir)
    out = Path(args.out) if args.out else results_dir / "dashboard.html"
    path = build_dashboard(results_dir, out, plotly_js=getattr(args, "plotly_js", "inline"))
    print(path)
    return 0
