"""``runs.csv`` read in chunks, and what the dashboard draws computed from them.

:func:`iter_runs` is the dashboard's one reader of ``runs.csv``: typed chunks of
at most ``chunk_rows`` rows, read by the batch layer's rules
(:mod:`espp_traffic.batch.sink`, "Reading runs.csv": a half-written last line left
out, the ``record_crc32`` check of every line, cells typed from ``RunResult``'s
column types, a cell that does not parse a ``ValueError`` naming the file, the run
id and the column, the first row of a duplicate run id kept, a column missing from
an older file filled with its default). A folder with a current columnar store
(:mod:`espp_traffic.batch.store`, written by every batch) is read from it by
:func:`espp_traffic.batch.sink.iter_runs`; a folder without one (the committed
studies) is parsed here, a block of records at a time by pandas' C parser.

:class:`RunsDigest` takes the chunks one by one and keeps what the page needs, in
memory that grows at most linearly with the runs (a few numeric columns per run):

- the counts per planner (status, outcome column, collisions and safe stops of the
  ok runs) and the outcome maps' counts (:func:`map_counts`), exact;
- the box statistics of every metric per planner (:func:`box_stats`: quartiles with
  linear interpolation, whiskers at the furthest values within 1.5 IQR, mean), exact;
- the worst ``n_worst`` runs (:func:`severity_keys`), the traced runs worst first and
  a seeded sample of ``n_sample`` runs (the runs whose hash of their run id is
  smallest: the same runs whatever the chunking or the order of the file), whole rows.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from espp_traffic.batch import sink, store
from espp_traffic.batch.sink import RECORD_CHECK, RUNS_CSV, ColumnType, column_types
from espp_traffic.schema import metric_columns

#: rows per chunk :func:`iter_runs` yields
READ_CHUNK_ROWS = 50_000
#: the key of the seeded sample's hash (16 bytes, pandas' ``hash_pandas_object``)
SAMPLE_HASH_KEY = "espp-dash-sample"
_TRUE = frozenset({"true", "1"})
_FALSE = frozenset({"false", "0"})


# --------------------------------------------------------------------------- reading


#: bytes of text :func:`_record_blocks` reads at a time
READ_BLOCK_BYTES = 8_000_000


def _record_blocks(path: Path) -> Iterator[tuple[list[int], list[str]]]:
    """The complete records of a CSV file in blocks: ``(line numbers, record texts)``. A
    record may span lines inside quotes; a last record without its newline (or with an
    open quote) at the end of the file is left out."""
    with path.open(encoding="utf-8", newline="") as fh:
        number = 0  # lines before this block
        carry: list[str] = []  # the lines of a record a block boundary cut
        while True:
            lines = fh.readlines(READ_BLOCK_BYTES)
            if not lines:
                return
            if carry:
                number -= len(carry)
                lines = carry + lines
                carry = []
            if not lines[-1].endswith("\n"):
                lines.pop()  # only the file's last line: half-written
            if not any('"' in line for line in lines):
                yield list(range(number + 1, number + 1 + len(lines))), lines
                number += len(lines)
                continue
            records: list[str] = []
            numbers: list[int] = []
            pending: list[str] = []
            quotes = 0
            start = 0
            for line in lines:
                number += 1
                if not pending:
                    start = number
                pending.append(line)
                quotes += line.count('"')
                if quotes % 2 == 0:
                    records.append("".join(pending))
                    numbers.append(start)
                    pending, quotes = [], 0
            carry = pending
            yield numbers, records


def _bad_cell(path: Path, run_id: str, column: str, cell: str, expected: str) -> ValueError:
    return ValueError(f"{path}: run {run_id}, column {column}: {cell!r} is not {expected}")


def _typed_column(
    path: Path, name: str, col: ColumnType, cells: pd.Series, run_ids: pd.Series
) -> pd.Series:
    """One column typed as :func:`espp_traffic.batch.sink.read_runs` types it."""
    text = cells.astype(object)
    empty = text == ""

    def fail(bad: pd.Series, expected: str) -> ValueError:
        i = int(np.flatnonzero(bad.to_numpy())[0])
        return _bad_cell(path, str(run_ids.iloc[i]), name, str(text.iloc[i]), expected)

    if col.kind == "str":
        if col.choices:
            bad = ~text.isin(col.choices) & ~(empty & col.nullable)
            if bad.any():
                raise fail(bad, f"one of {', '.join(col.choices)}")
        out = text.where(~empty, None) if col.nullable else text
        return out.astype(object)
    if empty.any() and not col.nullable:
        expected = {"bool": "True or False", "int": "an integer", "float": "a number"}
        raise fail(empty, expected[col.kind])
    if col.kind == "bool":
        true, false = text == "True", text == "False"  # as the batch layer writes them
        if not (true | false | empty).all():
            low = text.str.strip().str.lower()
            true, false = low.isin(_TRUE), low.isin(_FALSE)
        bad = ~(true | false | empty)
        if bad.any():
            raise fail(bad, "True or False")
        if not col.nullable:
            return pd.Series(true.to_numpy(), index=cells.index, dtype="bool")
        return pd.Series(np.where(empty, None, true), index=cells.index, dtype=object)
    kind = "float64" if col.kind == "float" else "int64"
    cells_ = text.to_numpy(dtype=object).copy()
    cells_[empty.to_numpy()] = "nan" if col.kind == "float" else "0"
    try:  # Python's float / int of every cell (numpy calls them on an object array)
        numbers = cells_.astype(kind)
    except (ValueError, TypeError):
        parse_one = float if col.kind == "float" else int
        for i, cell in enumerate(cells_):
            try:
                parse_one(cell)
            except (ValueError, TypeError):
                raise _bad_cell(
                    path,
                    str(run_ids.iloc[i]),
                    name,
                    str(text.iloc[i]),
                    "an integer" if col.kind == "int" else "a number",
                ) from None
        raise
    if col.kind == "float" or not col.nullable:
        return pd.Series(numbers, index=cells.index, dtype=kind)
    return pd.Series(
        [None if e else int(v) for e, v in zip(empty, numbers, strict=True)],
        index=cells.index,
        dtype=object,
    )


def iter_runs(results_dir: Path, chunk_rows: int = READ_CHUNK_ROWS) -> Iterator[pd.DataFrame]:
    """``runs.csv`` of ``results_dir`` as typed DataFrames of at most ``chunk_rows`` rows
    (columns :func:`espp_traffic.batch.sink.column_types`, in file order, each run id
    once), by the batch layer's rules (module docstring).

    Raises
    ------
    ValueError
        If the file is missing, a column is unknown or missing without a default, a line
        has another number of fields than the header or fails its record check, or a
        cell does not parse (naming the run id and the column).
    """
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows: must be at least 1, got {chunk_rows}")
    if store.current_state(Path(results_dir)) is not None:
        # a folder a batch wrote has its columnar copy: the batch layer reads it a row
        # group at a time (and the lines after its range by the same rules as below)
        yield from sink.iter_runs(Path(results_dir), chunk_rows)
        return
    path = Path(results_dir) / RUNS_CSV
    if not path.is_file():
        raise ValueError(f"{path}: required file is missing")
    types_ = column_types()
    blocks = _record_blocks(path)
    first: tuple[list[int], list[str]] | None = next(blocks, None)
    while first is not None and not first[1]:
        first = next(blocks, None)
    if first is None:
        return
    header_text = first[1][0]
    header = next(csv.reader(io.StringIO(header_text)))
    names, checked, _, _ = sink.header_plan(path, header)
    seen: set[str] = set()

    fast_types = {
        n: {"float": "float64", "int": "int64", "bool": "bool"}[types_[n].kind]
        for n in names
        if types_[n].kind == "float"
        or (types_[n].kind in ("int", "bool") and not types_[n].nullable)
    }
    strict_floats = [n for n in names if types_[n].kind == "float" and not types_[n].nullable]

    def parse_fast(batch: list[str]) -> pd.DataFrame | None:
        """The chunk with its numbers parsed by pandas' C parser (its default precision
        gives Python's float of a cell the batch layer wrote; the reader's test compares
        every value; its booleans are True/TRUE/true and False/FALSE/false, as the batch
        layer's); ``None`` when anything looks amiss (a cell the C parser refuses, an
        empty cell where none may be, a short line), so that :func:`parse` finds and
        names it."""
        try:
            frame = pd.read_csv(
                io.StringIO(header_text + "".join(batch)),
                dtype={n: fast_types.get(n, object) for n in header},
                keep_default_na=False,
                na_values={n: [""] for n in fast_types if fast_types[n] == "float64"},
            )
        except (ValueError, TypeError, OverflowError):
            return None
        text = [n for n in frame.columns if n not in fast_types]
        if len(frame) != len(batch) or frame[text].isna().to_numpy().any():
            return None
        if strict_floats and frame[strict_floats].isna().to_numpy().any():
            return None
        return frame

    def parse(batch: list[str], numbers: list[int]) -> pd.DataFrame:
        fast = parse_fast(batch)
        if fast is not None:
            return typed(fast, numbers)
        frame = pd.read_csv(
            io.StringIO(header_text + "".join(batch)),
            dtype=str,
            keep_default_na=False,
            na_filter=False,
        )
        if len(frame) != len(batch) or frame.isna().to_numpy().any():
            sizes = [len(next(csv.reader(io.StringIO(r)))) for r in batch]
            line = next((n for n, s in zip(numbers, sizes, strict=True) if s != len(header)), 0)
            raise ValueError(f"{path}: line {line} has another number of fields than the header")
        return typed(frame, numbers)

    def typed(frame: pd.DataFrame, numbers: list[int]) -> pd.DataFrame:
        if checked:
            frame = frame.drop(columns=[RECORD_CHECK])
        ids = frame["run_id"].astype(object)
        if (ids == "").any():
            line = numbers[int(np.flatnonzero((ids == "").to_numpy())[0])]
            raise ValueError(f"{path}: line {line}: column run_id is empty")
        # membership one id at a time: isin would rebuild a table of every id seen
        earlier = np.fromiter((i in seen for i in ids.tolist()), dtype=bool, count=len(ids))
        keep = ~ids.duplicated() & ~earlier
        frame = frame[keep.to_numpy()].reset_index(drop=True)
        ids = ids[keep.to_numpy()].reset_index(drop=True)
        seen.update(ids.tolist())
        out: dict[str, pd.Series] = {}
        for name, col in types_.items():
            if name in frame and frame[name].dtype in ("float64", "int64", "bool"):
                out[name] = frame[name].astype(frame[name].dtype)
                continue
            cells = (
                frame[name]
                if name in frame
                else pd.Series([col.default] * len(frame), dtype=object, index=frame.index)
            )
            out[name] = _typed_column(path, name, col, cells, ids)
        return pd.DataFrame(out)

    batch: list[str] = []
    numbers: list[int] = []
    rest = [(first[0][1:], first[1][1:])]
    for block_numbers, records in itertools.chain(rest, blocks):
        if checked:
            for number, record in zip(block_numbers, records, strict=True):
                body, _, check = record.rstrip("\r\n").rpartition(",")
                if f"{zlib.crc32(body.encode('utf-8')):08x}" != check:
                    raise ValueError(
                        f"{path}: line {number}: its {RECORD_CHECK} does not match (a torn or "
                        "edited record); resuming the batch drops it and runs it again"
                    )
        batch.extend(records)
        numbers.extend(block_numbers)
        while len(batch) >= chunk_rows:
            yield parse(batch[:chunk_rows], numbers[:chunk_rows])
            batch, numbers = batch[chunk_rows:], numbers[chunk_rows:]
    if batch:
        yield parse(batch, numbers)


# --------------------------------------------------------------------------- severity


def _finite_or(values: pd.Series, default: float) -> np.ndarray:
    x = pd.to_numeric(values, errors="coerce").to_numpy(dtype="float64")
    return np.where(np.isfinite(x), x, default)


def severity_keys(frame: pd.DataFrame, positions: np.ndarray) -> np.ndarray:
    """The sort keys of :func:`dashboards.build.severity_order` as a ``(5, n)`` array:
    group (0 collision, 1 error, 2 no safe stop, 3 the rest), minus the impact speed of
    a collision, the smallest distance, the smallest TTC (a missing or infinite value
    last), the run's position in the file. ``np.lexsort(keys[::-1])`` orders worst first.
    """
    collision = (frame["collision"] == True).to_numpy()  # noqa: E712 (object column)
    error = (frame["status"] != "ok").to_numpy()
    unsafe = ~(frame["safe_stop"] == True).to_numpy()  # noqa: E712
    group = np.where(collision, 0, np.where(error, 1, np.where(unsafe, 2, 3)))
    impact = np.where(collision, -_finite_or(frame["impact_speed_mps"], 0.0), 0.0)
    return np.vstack(
        [
            group.astype("float64"),
            impact,
            _finite_or(frame["min_distance_m"], math.inf),
            _finite_or(frame["min_ttc_s"], math.inf),
            positions.astype("float64"),
        ]
    )


def _order(keys: np.ndarray) -> np.ndarray:
    return np.lexsort(keys[::-1])


class _TopRows:
    """The ``k`` rows of smallest key seen so far (whole rows, with their keys)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.rows: pd.DataFrame | None = None
        self.keys = np.empty((0, 0))

    def add(self, rows: pd.DataFrame, keys: np.ndarray) -> None:
        if self.k <= 0 or rows.empty:
            return
        if len(rows) > self.k:  # the chunk's own best first: concatenate k rows, not all
            best = _order(keys)[: self.k]
            rows, keys = rows.iloc[best].reset_index(drop=True), keys[:, best]
        if self.rows is not None:
            rows = pd.concat([self.rows, rows], ignore_index=True)
            keys = np.hstack([self.keys, keys])
        order = _order(keys)[: self.k]
        self.rows = rows.iloc[order].reset_index(drop=True)
        self.keys = keys[:, order]


def sample_keys(run_ids: pd.Series) -> np.ndarray:
    """The seeded sample's key of each run: a 64-bit hash of its run id (keyed with
    :data:`SAMPLE_HASH_KEY`), as a ``(1, n)`` array (smallest first)."""
    hashed = pd.util.hash_pandas_object(
        run_ids.astype(str), index=False, hash_key=SAMPLE_HASH_KEY
    ).to_numpy()
    # unsigned 64-bit hashes ordered exactly: split into two exact float halves
    return np.vstack(
        [
            (hashed >> np.uint64(32)).astype("float64"),
            (hashed & np.uint64(0xFFFFFFFF)).astype("float64"),
        ]
    )


# --------------------------------------------------------------------------- statistics


def bin_indices(values: pd.Series, bins: dict[str, Any]) -> np.ndarray:
    """The bin of each value (``-1``: in none), as the page's ``binIndex`` places it:
    a discrete parameter by equality with one of ``bins["values"]``, a continuous one
    in half-open ``[e_i, e_{i+1})`` (the last bin closed, values beyond the end edges
    in the end bins, NaN in none)."""
    if bins["kind"] == "discrete":
        lookup = {v: i for i, v in enumerate(bins["values"])}
        return np.array([lookup.get(v, -1) for v in values.tolist()], dtype="int64")
    x = pd.to_numeric(values, errors="coerce").to_numpy(dtype="float64")
    inner = np.asarray(bins["edges"][1:-1], dtype="float64")
    idx = np.searchsorted(inner, x, side="right")
    return np.where(np.isnan(x), -1, idx).astype("int64")


def map_counts(
    frame: pd.DataFrame, planners: list[str], bins: dict[str, dict[str, Any]]
) -> dict[str, dict[str, dict[str, dict[str, list[list[int]]]]]]:
    """The outcome maps' cells: ``out[x][y][planner]`` (``y`` ``""`` for none) holds
    ``n`` (ok runs in the cell), ``collision`` and ``safe_stop`` (those among them),
    each a ``[y bin][x bin]`` list of counts."""
    ok = (frame["status"] == "ok").to_numpy()
    collision = (frame["collision"] == True).to_numpy()  # noqa: E712
    safe = (frame["safe_stop"] == True).to_numpy()  # noqa: E712
    planner = frame["planner"].to_numpy(dtype=object)
    index = {p: bin_indices(frame[p], b) for p, b in bins.items()}
    sizes = {p: len(b["labels"]) for p, b in bins.items()}
    out: dict[str, dict[str, dict[str, dict[str, list[list[int]]]]]] = {}
    masks = {p: ok & (planner == p) for p in planners}
    for xp in bins:
        out[xp] = {}
        for yp in ["", *[p for p in bins if p != xp]]:
            nx, ny = sizes[xp], sizes[yp] if yp else 1
            xi = index[xp]
            yi = index[yp] if yp else np.zeros(len(frame), dtype="int64")
            inside = (xi >= 0) & (yi >= 0)
            cell = yi * nx + xi
            out[xp][yp] = {}
            for p in planners:
                sel = masks[p] & inside
                grids = {}
                for name, hit in (
                    ("n", sel),
                    ("collision", sel & collision),
                    ("safe_stop", sel & safe),
                ):
                    counts = np.bincount(cell[hit], minlength=nx * ny)
                    grids[name] = counts.reshape(ny, nx).tolist()
                out[xp][yp][p] = grids
    return out


def box_stats(values: np.ndarray) -> dict[str, float | int] | None:
    """Box statistics of finite ``values`` (``None`` if there are none): ``n``, ``min``,
    ``q1``, ``median``, ``q3`` (linear interpolation between order statistics),
    ``max``, ``mean``, and the whiskers ``lowerfence`` / ``upperfence``: the smallest
    and largest values within 1.5 IQR of the quartiles."""
    x = values[np.isfinite(values)]
    if x.size == 0:
        return None
    q1, median, q3 = (float(v) for v in np.quantile(x, [0.25, 0.5, 0.75]))
    iqr = q3 - q1
    low = x[x >= q1 - 1.5 * iqr]
    high = x[x <= q3 + 1.5 * iqr]
    return {
        "n": int(x.size),
        "min": float(x.min()),
        "q1": q1,
        "median": median,
        "q3": q3,
        "max": float(x.max()),
        "mean": float(x.mean()),
        "lowerfence": float(low.min()),
        "upperfence": float(high.max()),
    }


class RunsDigest:
    """What the page needs of every run, taken chunk by chunk (module docstring).

    ``keep_columns``: the columns kept for every run (the swept parameters and the
    columns the counts use); ``traced``: run ids with a trace file; ``n_all``: the
    page embeds every row while the batch holds at most this many runs.
    """

    def __init__(
        self,
        keep_columns: list[str],
        traced: set[str],
        *,
        n_all: int,
        n_worst: int,
        n_traced: int,
        n_sample: int,
    ) -> None:
        self.keep_columns = list(dict.fromkeys(keep_columns))
        self.traced = traced
        self.n_all = n_all
        self.n = 0
        self.n_traced_rows = 0  # rows whose run has a trace file
        self._parts: list[pd.DataFrame] = []
        self._all: list[pd.DataFrame] | None = []
        self.worst = _TopRows(n_worst)
        self.worst_traced = _TopRows(n_traced)
        self.sample = _TopRows(n_sample)

    def add(self, chunk: pd.DataFrame) -> None:
        positions = np.arange(self.n, self.n + len(chunk))
        self.n += len(chunk)
        part = chunk[self.keep_columns].copy()
        for c in part.columns:
            if part[c].dtype == object and all(
                isinstance(v, str) for v in part[c].head(1000).tolist()
            ):
                part[c] = part[c].astype("category")
        self._parts.append(part)
        if self._all is not None:
            self._all.append(chunk)
            if self.n > self.n_all:
                self._all = None
        keys = severity_keys(chunk, positions)
        self.worst.add(chunk.assign(_position=positions), keys)
        if self.traced:
            hit = chunk["run_id"].isin(self.traced).to_numpy()
            self.n_traced_rows += int(hit.sum())
            if hit.any():
                self.worst_traced.add(chunk[hit].assign(_position=positions[hit]), keys[:, hit])
        if self.sample.k > 0:
            self.sample.add(chunk.assign(_position=positions), sample_keys(chunk["run_id"]))

    def frame(self) -> pd.DataFrame:
        """The kept columns of every run, in file order."""
        if not self._parts:
            return pd.DataFrame(columns=self.keep_columns)
        cats = {
            c: pd.api.types.union_categoricals([p[c] for p in self._parts]).categories
            for c in self.keep_columns
            if all(isinstance(p[c].dtype, pd.CategoricalDtype) for p in self._parts)
        }
        parts = [
            p.assign(**{c: pd.Categorical(p[c], categories=cats[c]) for c in cats})
            for p in self._parts
        ]
        return pd.concat(parts, ignore_index=True)

    def all_rows(self) -> pd.DataFrame | None:
        """Every row (all columns) when the batch holds at most ``n_all`` runs."""
        if self._all is None or not self._all:
            return None
        return pd.concat(self._all, ignore_index=True)


def metric_boxes(frame: pd.DataFrame, planners: list[str]) -> dict[str, dict[str, Any]]:
    """:func:`box_stats` of every metric column per planner (ok runs):
    ``out[metric][planner]`` (``None`` without a finite value)."""
    ok = (frame["status"] == "ok").to_numpy()
    planner = frame["planner"].to_numpy(dtype=object)
    masks = {p: ok & (planner == p) for p in planners}
    out: dict[str, dict[str, Any]] = {}
    for m in metric_columns():
        x = pd.to_numeric(frame[m], errors="coerce").to_numpy(dtype="float64")
        out[m] = {p: box_stats(x[masks[p]]) for p in planners}
    return out
