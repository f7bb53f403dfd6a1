"""The columnar copy of ``runs.csv`` (``runs.store/``) and the run index.

``runs.csv`` stays the source of truth (users read it; its format is unchanged). Beside
it, ``runs.store/`` holds the same rows typed, in Parquet, so that a batch of a
million runs is read in row groups (statistics, resume, the service) and a run is
found by its id without reading every row:

``part-NNNNNN.parquet``
    The rows of one byte range of ``runs.csv`` (whole lines), typed as
    :func:`~espp_traffic.batch.sink.read_runs` types them (every column of this
    version, a later column of an older file filled with its default), plus
    ``_offset``, the byte offset of the row's line in ``runs.csv``. Rows in file
    order; a second row of a run id is not stored (the first row wins, as the
    reader rules). A part is written whole or not at all.
``index.npy``
    The run index, for a folder whose manifest holds its spec: an ``int64`` array
    ``(len(BatchRuns(spec)), 2)``; row ``k`` (the run's position in
    :class:`~espp_traffic.batch.sampling.BatchRuns`, parsed from its id in O(1)) holds
    the run's row in the store and the byte offset of its line in ``runs.csv``, or
    ``-1, -1``. Read through a memory map: a lookup touches one entry. An entry whose
    row is not below the state's row count is not set (written before a crash that
    came before the state naming its part).
``state.json``
    What the store holds: the parts, each with its byte range of ``runs.csv`` and the
    CRC-32 of those bytes; the header line's length and CRC-32; the size and
    modification time of ``runs.csv`` when the store was last brought up to date.
    Written atomically after the part and the index entries it names.

Staleness
    The store is checked against ``runs.csv`` before any use (:func:`current_state`):
    when the file's size and modification time are those recorded, it is current;
    otherwise the header and every part's byte range are read again and their CRC-32
    compared (about 1 s for a 700 MB file), and the parts from the first that differs
    on are not used. What the store does not cover (lines appended since, or every
    line when there is no store) is read from ``runs.csv`` itself with the reader's
    rules. So a crash between a ``runs.csv`` append and the store's update loses and
    duplicates nothing: the CSV wins, and :func:`sync_store` extends the store from it.

Who writes
    Only the batch's writers (:func:`~espp_traffic.batch.sink.open_results_dir` and
    :class:`~espp_traffic.batch.sink.RunsWriter`, every :data:`SYNC_ROWS` rows and on
    close) call :func:`sync_store`; readers never write, so a folder opened only for
    reading (a committed study) gets no store and reads ``runs.csv`` as before. A line
    enters the store only when it passes the checks resume applies
    (:func:`~espp_traffic.batch.sink.repair_runs`: record check, types, a valid
    ``RunResult``), so resume checks only the lines after the store's range.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import zlib
from collections.abc import Container, Iterable, Iterator, Set
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from espp_traffic.batch.columns import MANIFEST_JSON, RUNS_CSV, write_atomic

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

    from espp_traffic.batch.columns import ColumnType
    from espp_traffic.batch.sampling import BatchRuns

log = logging.getLogger("espp_traffic.batch")

STORE_DIR = "runs.store"
STATE_JSON = "state.json"
INDEX_NPY = "index.npy"
OFFSET_COLUMN = "_offset"
STORE_VERSION = 1
#: rows a writer appends to ``runs.csv`` between two updates of the store
SYNC_ROWS = 2000
#: rows per Parquet row group (and per chunk of the chunked reader)
GROUP_ROWS = 50_000
_CRC_BLOCK = 1 << 22


# --------------------------------------------------------------------------- the state


@dataclass(frozen=True, slots=True)
class Part:
    """One Parquet file of the store: ``rows`` rows from bytes ``start..end`` of
    ``runs.csv`` (whole lines) whose CRC-32 is ``crc``."""

    file: str
    rows: int
    start: int
    end: int
    crc: int
    records: int = 0  # CSV records (lines) in the range, duplicates included


@dataclass(slots=True)
class StoreState:
    """``state.json``: see the module docstring."""

    header: list[str]
    header_end: int
    header_crc: int
    parts: list[Part] = field(default_factory=list)
    csv_size: int = -1
    csv_mtime_ns: int = -1
    #: ids of stored rows that are not runs of the manifest's spec (not in the index)
    other_ids: list[str] = field(default_factory=list)
    #: the index's length (len(BatchRuns(spec))); None: no index
    n_index: int | None = None
    #: parts left out by :func:`current_state` (they no longer match); not written
    dropped: int = 0

    @property
    def rows(self) -> int:
        return sum(p.rows for p in self.parts)

    @property
    def records(self) -> int:
        return sum(p.records for p in self.parts)

    @property
    def covered(self) -> int:
        """The byte offset in ``runs.csv`` up to which the store holds the lines."""
        return self.parts[-1].end if self.parts else self.header_end

    def to_json(self) -> str:
        data = {
            "version": STORE_VERSION,
            "header": self.header,
            "header_end": self.header_end,
            "header_crc": self.header_crc,
            "parts": [[p.file, p.rows, p.start, p.end, p.crc, p.records] for p in self.parts],
            "csv_size": self.csv_size,
            "csv_mtime_ns": self.csv_mtime_ns,
            "other_ids": self.other_ids,
            "n_index": self.n_index,
        }
        return json.dumps(data) + "\n"

    @classmethod
    def from_json(cls, text: str) -> StoreState:
        data = json.loads(text)
        if data.get("version") != STORE_VERSION:
            raise ValueError(f"store version {data.get('version')!r}")
        return cls(
            header=list(data["header"]),
            header_end=int(data["header_end"]),
            header_crc=int(data["header_crc"]),
            parts=[
                Part(str(f), int(r), int(s), int(e), int(c), int(n))
                for f, r, s, e, c, n in data["parts"]
            ],
            csv_size=int(data["csv_size"]),
            csv_mtime_ns=int(data["csv_mtime_ns"]),
            other_ids=[str(x) for x in data.get("other_ids", [])],
            n_index=None if data.get("n_index") is None else int(data["n_index"]),
        )


def store_dir(out_dir: Path) -> Path:
    return Path(out_dir) / STORE_DIR


def _runs_csv(out_dir: Path) -> Path:
    return Path(out_dir) / RUNS_CSV


def _crc_range(fh: Any, start: int, end: int) -> int:
    fh.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = fh.read(min(_CRC_BLOCK, left))
        if not block:
            return -1  # the file is shorter than the range
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def _stat(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


def _read_state(out_dir: Path) -> StoreState | None:
    path = store_dir(out_dir) / STATE_JSON
    if not path.is_file():
        return None
    try:
        return StoreState.from_json(path.read_text(encoding="utf-8"))
    except (ValueError, KeyError, TypeError) as exc:
        log.warning("%s: not a readable store state (%s); the store is not used", path, exc)
        return None


def current_state(out_dir: Path) -> StoreState | None:
    """The store's state, reduced to the parts that still match ``runs.csv``; ``None``
    when there is no usable store (no file, another header, another version).

    Nothing is written: a part that no longer matches is only left out of the returned
    state (:func:`sync_store` removes it).
    """
    state = _read_state(out_dir)
    path = _runs_csv(out_dir)
    if state is None or not path.is_file():
        return None
    size, mtime = _stat(path)
    if (size, mtime) == (state.csv_size, state.csv_mtime_ns):
        return state
    with path.open("rb") as fh:
        if size < state.header_end or _crc_range(fh, 0, state.header_end) != state.header_crc:
            return None
        kept: list[Part] = []
        for part in state.parts:
            if part.end > size or _crc_range(fh, part.start, part.end) != part.crc:
                break
            kept.append(part)
    state.dropped = len(state.parts) - len(kept)
    state.parts = kept
    return state


# --------------------------------------------------------------------------- columns


def _arrow_type(col: ColumnType) -> pa.DataType:
    import pyarrow as pa

    return {"str": pa.string(), "bool": pa.bool_(), "int": pa.int64(), "float": pa.float64()}[
        col.kind
    ]


def arrow_schema() -> pa.Schema:
    """The store's columns: :func:`~espp_traffic.batch.sink.runs_columns` typed, then
    :data:`OFFSET_COLUMN`."""
    import pyarrow as pa

    from espp_traffic.batch.columns import column_types

    fields = [
        pa.field(name, _arrow_type(col), nullable=col.nullable or col.kind == "float")
        for name, col in column_types().items()
    ]
    return pa.schema([*fields, pa.field(OFFSET_COLUMN, pa.int64(), nullable=False)])


def _table(typed: list[dict[str, Any]], offsets: list[int]) -> pa.Table:
    import pyarrow as pa

    from espp_traffic.batch.columns import column_types

    schema = arrow_schema()
    arrays = []
    for name, col in column_types().items():
        values = [r[name] for r in typed]
        if col.kind == "float":
            arrays.append(pa.array([np.nan if v is None else v for v in values], pa.float64()))
        else:
            arrays.append(pa.array(values, _arrow_type(col)))
    arrays.append(pa.array(offsets, pa.int64()))
    return pa.Table.from_arrays(arrays, schema=schema)


def frame_from_table(table: pa.Table, names: list[str] | None = None) -> pd.DataFrame:
    """Stored rows as :func:`~espp_traffic.batch.sink.read_runs` types them (same
    columns, dtypes and values; ``names``: only those columns)."""
    import pandas as pd

    from espp_traffic.batch.columns import column_types

    types_ = column_types()
    columns: dict[str, Any] = {}
    for name in types_ if names is None else names:
        col = types_[name]
        arr = table.column(name)
        if col.kind == "float":
            columns[name] = pd.Series(arr.to_numpy(), dtype="float64")
        elif col.kind in ("int", "bool") and not col.nullable:
            columns[name] = pd.Series(
                arr.to_numpy(), dtype="int64" if col.kind == "int" else "bool"
            )
        elif col.kind == "str" and not col.nullable:
            columns[name] = pd.Series(arr.to_numpy(zero_copy_only=False), dtype="object")
        else:
            columns[name] = pd.Series(np.array(arr.to_pylist(), dtype=object), dtype="object")
    return pd.DataFrame(columns)


def frame_from_typed(typed_rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Typed row dicts (the CSV reader's) as :func:`~espp_traffic.batch.sink.read_runs`'
    frame."""
    import math

    import pandas as pd

    from espp_traffic.batch.columns import column_types

    columns: dict[str, Any] = {}
    for name, col in column_types().items():
        values = [r[name] for r in typed_rows]
        if col.kind == "float":
            columns[name] = pd.Series(
                [math.nan if v is None else v for v in values], dtype="float64"
            )
        elif col.kind == "int" and not col.nullable:
            columns[name] = pd.Series(values, dtype="int64")
        elif col.kind == "bool" and not col.nullable:
            columns[name] = pd.Series(values, dtype="bool")
        else:
            columns[name] = pd.Series(values, dtype="object")
    return pd.DataFrame(columns)


# --------------------------------------------------------------------------- records


def iter_records(fh: Any, start: int) -> Iterator[tuple[int, bytes]]:
    """``(offset, record)`` of the complete CSV records of a binary file from byte
    ``start`` (a record ends at a newline after an even number of quote characters;
    a last record without its newline is not complete and not given)."""
    fh.seek(start)
    offset = start
    pending = b""
    while True:
        line = fh.readline()
        if not line:
            return
        pending += line
        if not pending.endswith(b"\n"):
            return  # a half-written last line
        if pending.count(b'"') % 2:
            continue  # a newline inside a quoted cell
        yield offset, pending
        offset += len(pending)
        pending = b""


def header_of(path: Path) -> tuple[list[str], int, int] | None:
    """``(header cells, its byte length, its CRC-32)`` of a ``runs.csv``; ``None`` when
    the header line is not complete."""
    with path.open("rb") as fh:
        for _, record in iter_records(fh, 0):
            cells = next(csv.reader(io.StringIO(record.decode("utf-8", errors="replace"))), [])
            return cells, len(record), zlib.crc32(record)
    return None


# --------------------------------------------------------------------------- the index


def _spec_runs(out_dir: Path) -> BatchRuns | None:
    """The manifest's runs (for the index); ``None`` without a readable manifest spec."""
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.spec import RECORDED_CONTEXT, BatchSpec

    try:
        manifest = json.loads((Path(out_dir) / MANIFEST_JSON).read_text(encoding="utf-8"))
        spec = BatchSpec.model_validate(manifest["spec"], context={RECORDED_CONTEXT: True})
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return BatchRuns(spec)


def _open_index(out_dir: Path, n: int, *, write: bool) -> np.ndarray | None:
    path = store_dir(out_dir) / INDEX_NPY
    if not path.is_file():
        if not write:
            return None
        arr = np.lib.format.open_memmap(path, mode="w+", dtype=np.int64, shape=(n, 2))
        arr[:] = -1
        arr.flush()
        return arr
    arr = np.load(path, mmap_mode="r+" if write else "r")
    if arr.shape != (n, 2) or arr.dtype != np.int64:
        if not write:
            return None
        path.unlink()
        return _open_index(out_dir, n, write=True)
    return arr


class _Seen:
    """The run ids already stored (for the first-row-wins rule while extending)."""

    def __init__(
        self, index: np.ndarray | None, runs: BatchRuns | None, rows: int, other: set[str]
    ):
        self.index, self.runs, self.rows, self.other = index, runs, rows, other
        self.new: dict[int, tuple[int, int]] = {}  # index position -> (row, offset)

    def position(self, rid: str) -> int | None:
        return None if self.runs is None or self.index is None else self.runs.index_of(rid)

    def __contains__(self, rid: object) -> bool:
        if not isinstance(rid, str):
            return False
        k = self.position(rid)
        if k is None:
            return rid in self.other
        if k in self.new:
            return True
        row = int(self.index[k, 0])  # type: ignore[index]
        return 0 <= row < self.rows

    def add(self, rid: str, row: int = -1, offset: int = -1) -> None:
        k = self.position(rid)
        if k is None:
            self.other.add(rid)
        else:
            self.new[k] = (row, offset)


# --------------------------------------------------------------------------- writing


def _write_part(path: Path, table: pa.Table) -> None:
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp, row_group_size=GROUP_ROWS, compression="zstd")
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        tmp.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _stored_ids(out_dir: Path, state: StoreState) -> set[str]:
    """Every stored run id (a folder without an index)."""
    out: set[str] = set()
    for table in iter_store_tables(out_dir, state, ["run_id"]):
        out.update(table.column("run_id").to_pylist())
    return out


def stored_ids(out_dir: Path, state: StoreState) -> _Seen:
    """The stored run ids as a container (``in``, ``add``): the index's entries for the
    runs of the manifest's spec (nothing read but the ids asked for), a set otherwise."""
    runs = _spec_runs(out_dir) if state.n_index is not None else None
    index = None
    if runs is not None and len(runs) == state.n_index:
        index = _open_index(out_dir, len(runs), write=False)
    if index is None:
        return _Seen(None, None, state.rows, _stored_ids(out_dir, state))
    return _Seen(index, runs, state.rows, set(state.other_ids))


#: bytes of runs.csv converted at a time (whole lines; about 6,000 rows of the traffic
#: study, whose cells as Python objects take some 60 MB while the block is converted)
BLOCK_BYTES = 1 << 22
#: a block of at least this many lines goes through the columnar path (:func:`_fast_block`)
FAST_MIN_LINES = 2048


class _PartWriter:
    """One part written a row group at a time to a temporary file, renamed into place
    on :meth:`close` (a part is whole or absent)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self._writer: Any = None

    def write(self, table: pa.Table) -> None:
        import pyarrow.parquet as pq

        if self._writer is None:
            self._writer = pq.ParquetWriter(self.tmp, arrow_schema(), compression="zstd")
        self._writer.write_table(table, row_group_size=GROUP_ROWS)

    def close(self) -> None:
        if self._writer is None:
            self.write(_table([], []))
        self._writer.close()
        with self.tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        self.tmp.replace(self.path)

    def discard(self) -> None:
        if self._writer is not None:
            self._writer.close()
        with contextlib.suppress(OSError):
            self.tmp.unlink()


def _read_block(fh: Any, start: int) -> bytes:
    """Up to :data:`BLOCK_BYTES` of whole lines from ``start`` (more when one line is
    longer); ``b""`` at the end or before a half-written last line."""
    fh.seek(start)
    data = fh.read(BLOCK_BYTES)
    while data and not data.endswith(b"\n"):
        more = fh.read(BLOCK_BYTES)
        if not more:
            cut = data.rfind(b"\n")
            return data[: cut + 1] if cut >= 0 else b""
        data += more
        cut = data.rfind(b"\n")
        if cut >= 0:
            return data[: cut + 1]
    return data


def _checked_record(
    record: bytes, header: list[str], types_: dict[str, ColumnType], seen: _Seen
) -> tuple[str | None, dict[str, Any] | None]:
    from espp_traffic.batch.columns import _check_cells

    try:
        cells = next(csv.reader(io.StringIO(record.decode("utf-8"))), [])
    except (UnicodeDecodeError, csv.Error):
        return "not UTF-8 CSV", None
    return _check_cells(cells, header, types_, seen)


def _columnar_checks_suffice() -> bool:
    """``RunResult`` checks nothing but its fields' types and its status-outcome rule,
    which :func:`_fast_block` applies column by column (a constraint or a validator
    added to ``RunResult`` turns the columnar path off until it learns it)."""
    from espp_traffic.schema import Metric, RunResult

    decorators = RunResult.__pydantic_decorators__
    return (
        set(decorators.model_validators) == {"_outcome_matches_status"}
        and not decorators.field_validators
        and all(
            isinstance(m, Metric) for info in RunResult.model_fields.values() for m in info.metadata
        )
    )


_BOOLS = {"true": True, "1": True, "false": False, "0": False}


def _parse_column(values: list[str], col: ColumnType) -> list[Any]:
    """:func:`~espp_traffic.batch.columns._parse_cell` of a whole column (the same
    values; a ``ValueError`` or ``KeyError`` where a cell does not parse)."""
    nullable = col.nullable
    if col.kind == "str":
        if col.choices:
            allowed = set(col.choices)
            out_s: list[Any] = [None if v == "" and nullable else v for v in values]
            if any(v is not None and v not in allowed for v in out_s):
                raise ValueError("a value outside the column's choices")
            return out_s
        return [None if v == "" else v for v in values] if nullable else values
    if col.kind == "bool":
        if nullable:
            return [None if v == "" else _BOOLS[v.strip().lower()] for v in values]
        return [_BOOLS[v.strip().lower()] for v in values]
    conv = int if col.kind == "int" else float
    if nullable:
        return [None if v == "" else conv(v) for v in values]
    return [conv(v) for v in values]


def _fast_block(
    block: bytes,
    start: int,
    header: list[str],
    types_: dict[str, ColumnType],
    seen: _Seen,
    row: int,
) -> tuple[pa.Table, int] | None:
    """A block of whole lines converted column by column: the same rows as the line by
    line path (:func:`~espp_traffic.batch.columns._check_cells`), or ``None`` when any
    line is not plain (a quoted newline, a blank line, a record check that does not
    match its bytes, a cell that does not parse, a row ``RunResult`` refuses): the
    block then goes line by line, which stops at the first bad line."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    lines = block.count(b"\n")
    if lines < FAST_MIN_LINES or not _FAST_OK:
        return None
    head = (",".join(f"c{j}" for j in range(len(header))) + "\n").encode()
    try:
        table = pacsv.read_csv(
            io.BytesIO(head + block),
            parse_options=pacsv.ParseOptions(newlines_in_values=False, ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types={f"c{j}": pa.string() for j in range(len(header))},
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
            read_options=pacsv.ReadOptions(
                use_threads=False, block_size=len(block) + len(head) + 1
            ),
        )
    except (pa.ArrowInvalid, UnicodeDecodeError):
        return None
    if table.num_rows != lines:
        return None
    cells = {name: table.column(j).to_pylist() for j, name in enumerate(header)}
    raw = block.split(b"\n")[:-1]
    if b"\r" in block:
        return None
    if header[-1] == "record_crc32":
        from espp_traffic.batch.columns import _encode_cells

        columns = [cells[name] for name in header[:-1]]
        for k, (line, check) in enumerate(zip(raw, cells["record_crc32"], strict=True)):
            cut = line.rfind(b",")
            if cut < 0 or f"{zlib.crc32(line[:cut]):08x}" != check:
                return None
            # a quoted cell: the check is over the cells as the writer encodes them
            if b'"' in line and _encode_cells([c[k] for c in columns]).encode() != line[:cut]:
                return None
    typed: dict[str, list[Any]] = {}
    try:
        for name, col in types_.items():
            if name in cells:
                typed[name] = _parse_column(cells[name], col)
            else:  # a later column of an older file: its field's default
                from espp_traffic.batch.columns import _parse_cell

                typed[name] = [_parse_cell(col.default or "", col)] * lines
    except (ValueError, KeyError):
        return None
    status, outcome = typed["status"], typed["outcome"]
    ids, planners = typed["run_id"], typed["planner"]
    for rid, planner, st, out in zip(ids, planners, status, outcome, strict=True):
        if not rid or not planner or ((out == "error") != (st == "error") and out is not None):
            return None
    offsets = np.cumsum([0, *(len(x) + 1 for x in raw[:-1])], dtype=np.int64) + start
    keep: list[int] = []
    for k, rid in enumerate(typed["run_id"]):
        if rid in seen:
            continue
        seen.add(rid, row + len(keep), int(offsets[k]))
        keep.append(k)
    if len(keep) < lines:
        typed = {name: [vals[k] for k in keep] for name, vals in typed.items()}
        offsets = offsets[keep]
    arrays = []
    for name, col in types_.items():
        vals = typed[name]
        if col.kind == "float":
            arrays.append(pa.array([np.nan if v is None else v for v in vals], pa.float64()))
        else:
            arrays.append(pa.array(vals, _arrow_type(col)))
    arrays.append(pa.array(offsets, pa.int64()))
    return pa.Table.from_arrays(arrays, schema=arrow_schema()), lines


def _still_matches(path: Path, last: StoreState) -> StoreState | None:
    """``last`` (what this process's previous :func:`sync_store` returned) when
    ``runs.csv`` was only appended to since: its header and last part's bytes unchanged
    (their CRC-32), the file no shorter; ``None`` otherwise."""
    with path.open("rb") as fh:
        if os.fstat(fh.fileno()).st_size < last.covered:
            return None
        if _crc_range(fh, 0, last.header_end) != last.header_crc:
            return None
        if last.parts:
            part = last.parts[-1]
            if _crc_range(fh, part.start, part.end) != part.crc:
                return None
    return last


def sync_store(
    out_dir: Path, *, state: StoreState | None = None, after: StoreState | None = None
) -> StoreState | None:
    """Bring ``runs.store/`` up to date with ``runs.csv`` and return its state.

    Parts that no longer match the file are removed; the lines after the store's
    range that pass resume's checks are added as one new part (a line that fails
    ends the range: the store stops before it, and readers read it from
    ``runs.csv`` with their rules). ``None`` when ``runs.csv`` has no complete header.
    A store that cannot be written (a read-only or full disk) is logged and left as
    it was; ``runs.csv`` is unaffected.

    ``state``: :func:`current_state` as the caller just read it (the file unchanged
    since), so that the file is not checked twice. ``after``: the state this process's
    previous update returned, the file only appended to since
    (:class:`~espp_traffic.batch.sink.RunsWriter`): then only the header and the last
    part's range are checked, not every part's.
    """
    from espp_traffic.batch.columns import column_types

    out_dir = Path(out_dir)
    path = _runs_csv(out_dir)
    if not path.is_file():
        return None
    head = header_of(path)
    if head is None:
        return None
    header, header_end, header_crc = head
    try:
        sdir = store_dir(out_dir)
        sdir.mkdir(exist_ok=True)
        if state is None and after is not None:
            state = _still_matches(path, after)
        if state is None:
            state = current_state(out_dir)
        if state is None or state.header != header or (state.dropped and state.other_ids):
            remove_store(out_dir)
            sdir.mkdir(exist_ok=True)
            state = StoreState(header, header_end, header_crc)
        listed = {p.file for p in state.parts}
        for stale in sdir.glob("part-*.parquet"):  # parts of a range that no longer matches
            if stale.name not in listed:
                stale.unlink()
        runs = _spec_runs(out_dir)
        n_index = None if runs is None else len(runs)
        if state.n_index != n_index:  # another index (none, or another length): rebuilt
            if state.parts:
                remove_store(out_dir)
                sdir.mkdir(exist_ok=True)
                state = StoreState(header, header_end, header_crc)
            state.n_index = n_index
        index = None if n_index is None else _open_index(out_dir, n_index, write=True)
        if index is not None:  # entries of rows the state no longer holds (parts removed)
            gone = index[:, 0] >= state.rows
            if gone.any():
                index[gone] = -1
                index.flush()  # type: ignore[attr-defined]
        other = set(state.other_ids)
        if index is None and state.parts:
            other = _stored_ids(out_dir, state)
        seen = _Seen(index, runs, state.rows, other)
        types_ = column_types()
        name = f"part-{len(state.parts):06d}.parquet"
        part = _PartWriter(sdir / name)
        start = end = state.covered
        crc = records = 0
        row = state.rows
        with path.open("rb") as fh:
            size, mtime = os.fstat(fh.fileno()).st_size, os.fstat(fh.fileno()).st_mtime_ns
            while True:
                block = _read_block(fh, end)
                if not block:
                    break
                fast = _fast_block(block, end, header, types_, seen, row)
                if fast is not None:
                    table, lines = fast
                    part.write(table)
                    crc, records, row = zlib.crc32(block, crc), records + lines, row + len(table)
                    end += len(block)
                    continue
                typed_rows: list[dict[str, Any]] = []
                offsets: list[int] = []
                stop = False
                before = records
                for offset, record in iter_records(fh, end):
                    if offset >= end + len(block):
                        break
                    reason, typed = _checked_record(record, header, types_, seen)
                    if reason == "a second row of this run id":
                        pass  # the first row wins: the line is covered, not stored
                    elif reason is not None or typed is None:
                        stop = True
                        break
                    else:
                        seen.add(typed["run_id"], row, offset)
                        typed_rows.append(typed)
                        offsets.append(offset)
                        row += 1
                    crc = zlib.crc32(record, crc)
                    records += 1
                    end = offset + len(record)
                if typed_rows:
                    part.write(_table(typed_rows, offsets))
                if stop or records == before:
                    break
        if end > start:
            part.close()
            if index is not None and seen.new:
                ks = np.fromiter(seen.new.keys(), dtype=np.int64, count=len(seen.new))
                vals = np.array(list(seen.new.values()), dtype=np.int64).reshape(-1, 2)
                index[ks] = vals
                index.flush()  # type: ignore[attr-defined]
            state.parts.append(Part(name, row - state.rows, start, end, crc, records))
            state.other_ids = sorted(seen.other) if index is not None else []
        else:
            part.discard()
        if end == size:  # every complete line is covered: the file as it is now is current
            state.csv_size, state.csv_mtime_ns = size, mtime
        else:
            state.csv_size, state.csv_mtime_ns = -1, -1
        write_atomic(sdir / STATE_JSON, state.to_json())
        return state
    except OSError as exc:
        log.warning(
            "%s: the store could not be written (%s); runs.csv is read instead", out_dir, exc
        )
        return None


_FAST_OK = _columnar_checks_suffice()


def remove_store(out_dir: Path) -> None:
    """Remove ``runs.store/`` (``runs.csv`` was rewritten: the store is rebuilt from it)."""
    import shutil

    sdir = store_dir(out_dir)
    if sdir.exists():
        shutil.rmtree(sdir, ignore_errors=True)


# --------------------------------------------------------------------------- reading


def iter_store_tables(
    out_dir: Path, state: StoreState, columns: list[str] | None = None
) -> Iterator[pa.Table]:
    """The stored rows, a row group at a time, in file order."""
    import pyarrow.parquet as pq

    for part in state.parts:
        pf = pq.ParquetFile(store_dir(out_dir) / part.file)
        for g in range(pf.num_row_groups):
            yield pf.read_row_group(g, columns=columns)


def stored_positions(out_dir: Path, state: StoreState, runs: BatchRuns) -> np.ndarray | None:
    """A boolean mask over ``runs``' positions: the runs with a stored row (from the index,
    without reading a row); ``None`` when the store has no index of that length."""
    if state.n_index != len(runs):
        return None
    index = _open_index(out_dir, len(runs), write=False)
    if index is None:
        return None
    rows = index[:, 0]
    return (rows >= 0) & (rows < state.rows)


def locate(out_dir: Path, rid: str, state: StoreState | None = None) -> tuple[int, int] | None:
    """``(row in the store, byte offset in runs.csv)`` of run ``rid`` from the index, in
    O(1) (one memory-mapped entry); ``None`` when the store does not hold it or has no
    index (the caller reads what the store does not cover)."""
    state = current_state(out_dir) if state is None else state
    if state is None or state.n_index is None:
        return None
    from espp_traffic.batch.sampling import BatchRuns  # noqa: F401 (the id parse below)

    runs = _spec_runs(out_dir)
    if runs is None or len(runs) != state.n_index:
        return None
    k = runs.index_of(rid)
    if k is None:
        return None
    index = _open_index(out_dir, state.n_index, write=False)
    if index is None:
        return None
    row, offset = (int(x) for x in index[k])
    return (row, offset) if 0 <= row < state.rows else None


class DoneRuns(Set[str]):
    """The run ids of a folder's rows, as resume needs them: ``in`` is O(1) (the index's
    mask over the batch's positions), iteration builds the ids on demand. Ids that are
    no run of the batch are held as a set."""

    def __init__(self, runs: BatchRuns, mask: np.ndarray, other: set[str]) -> None:
        self.runs, self.mask, self.other = runs, mask, other

    @classmethod
    def _from_iterable(cls, it: Any) -> set[Any]:  # type: ignore[override]  # operators' results
        return set(it)

    def __repr__(self) -> str:
        return f"DoneRuns({len(self)} of {len(self.runs)} runs)"

    def __contains__(self, rid: object) -> bool:
        if not isinstance(rid, str):
            return False
        k = self.runs.index_of(rid)
        return bool(self.mask[k]) if k is not None else rid in self.other

    def __iter__(self) -> Iterator[str]:
        from espp_traffic.batch.sampling import run_id

        npl = len(self.runs.planners)
        for k in np.flatnonzero(self.mask).tolist():
            yield run_id(k // npl, self.runs.planners[k % npl])
        yield from self.other

    def __len__(self) -> int:
        return int(self.mask.sum()) + len(self.other)

    def mask_for(self, runs: BatchRuns) -> np.ndarray | None:
        """The done mask over ``runs``' positions when ``runs`` is this batch (the same
        spec), else ``None`` (``BatchRuns.iter_missing`` then asks id by id)."""
        same = runs is self.runs or (len(runs) == len(self.runs) and runs.spec == self.runs.spec)
        return self.mask if same else None


def count_done(runs: Any, done: Container[str] | Iterable[str]) -> int:
    """How many runs of ``runs`` (a batch's run source) ``done`` holds: the mask's count
    for :class:`DoneRuns` of the same batch, else one id at a time."""
    from espp_traffic.batch.sampling import BatchRuns

    if isinstance(done, DoneRuns) and isinstance(runs, BatchRuns):
        mask = done.mask_for(runs)
        if mask is not None:
            return int(mask.sum())
    return sum(runs.index_of(rid) is not None for rid in done)  # type: ignore[union-attr]
