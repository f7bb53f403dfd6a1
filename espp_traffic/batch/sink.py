"""A results folder: ``manifest.json``, ``runs.csv`` (appended, resumable), ``traces/``.

The files are described column by column in ``docs/results-schema.md``.
``runs.csv`` gets one row per finished run, written and flushed the moment the
run finishes, in completion order; a rerun of the same spec into the same
folder skips the run ids already there. A folder whose manifest holds another
spec is refused with both spec hashes named.

Faults
------
``manifest.json``, ``summary.csv``, ``comparison.csv`` and the traces are
written whole or not at all (:func:`write_atomic`: a temporary file in the same
folder, fsync, rename). ``runs.csv`` is appended; each line this version
writes ends with a ``record_crc32`` cell (CRC-32 of the rest of the line), so
a record torn or edited anywhere in the file is told apart from a good one.
Files written before that column existed (the committed studies) have no
such cell and read exactly as before. A write the file system refuses
(ENOSPC, EACCES, EROFS) is an ``OSError`` naming the file.

Resume (:func:`open_results_dir`) recomputes the manifest's ``spec_hash`` from
its ``spec`` (a mismatch is refused naming both hashes) and checks every
line of ``runs.csv`` (:func:`repair_runs`): a torn, edited or invalid line is
dropped (the file rewritten atomically without it, the drop logged) and its
run is run again.

Values are written so that they read back exactly: floats as Python's
shortest round-trip ``repr``, ``None`` as an empty field, booleans as
``True``/``False``.

Reading ``runs.csv``
--------------------
:func:`read_runs` (typed) and :func:`read_rows` (the cells as written) are the
one reader of the file: the statistics, the dashboard, the service and resume
all go through them, so they agree on every row.

* A half-written last line (a batch killed during a write) is not a row: it is
  left out, and resume runs that run again.
* A file whose header ends with ``record_crc32`` has a record check on every
  line; a line whose check does not match is a ``ValueError`` naming the file
  and the line (the file was torn or edited; resume drops the line and reruns
  its run). A file without that column (written before it existed) is read
  with no record checks.
* Columns are typed from ``RunResult``: ``str`` as written (a ``Literal``
  field must hold one of its values), ``bool`` from ``True``/``False``, ``int``
  and ``float`` as numbers, an empty cell ``None`` (NaN in a float column)
  where the field is optional. A cell that does not parse is a ``ValueError``
  naming the file, the run id and the column: the file was changed by hand or
  by another program, and every reader (resume included) refuses it rather
  than guess.
* A duplicate run id: the first row wins and later ones are left out. The
  executor never writes a run id twice (resume skips the ids already there);
  two batches writing into one folder at once can, and then the first row is
  the one every later session saw as done. Runs are deterministic, so the rows
  agree on everything but the wall-clock columns.
* A file written before a column existed loads: the missing column takes the
  field's default (a column without a default is an error). A column this
  version does not know is an error. Appending (resume) needs the exact
  columns of this version.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import platform
from collections.abc import Container, Iterator
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from espp_traffic._version import __version__
from espp_traffic.batch.columns import (
    MANIFEST_JSON,
    RECORD_CHECK,
    RUNS_CSV,
    ColumnType,
    _check_cells,
    _encode_cells,
    _parse_cell,
    column_types,
    file_columns,
    format_value,
    os_error_with_path,
    record_check,
    runs_columns,
    write_atomic,
)
from espp_traffic.batch.columns import ColumnKind as ColumnKind  # re-exported
from espp_traffic.batch.spec import (
    BatchSpec,
    Choice,
    canonical_json,
    parse_spec,
    run_planners,
    spec_hash,
    swept_parameters,
)
from espp_traffic.schema import ScenarioParams

if TYPE_CHECKING:
    import pandas as pd

    from espp_traffic.batch.store import StoreState

log = logging.getLogger("espp_traffic.batch")

SUMMARY_CSV = "summary.csv"
COMPARISON_CSV = "comparison.csv"
TRACES_DIR = "traces"
EVENTS_CSV = "events.csv"
#: ``events.csv``: the run's identity, then one emergent cut-in
#: (:data:`espp_traffic.events.EVENT_COLUMNS`); ``docs/results-schema.md``
EVENT_ID_COLUMNS = ("run_id", "planner", "seed", "scenario_index")
MANIFEST_KEYS = (
    "name",
    "spec",
    "spec_hash",
    "master_seed",
    "n_runs",
    "planners",
    "swept",
    "roads",
    "versions",
    "created_utc",
)


def is_older_header(header: list[str]) -> bool:
    """``header`` is this version's but for some :data:`~espp_traffic.schema.LATER_COLUMNS`
    (a folder written before them: it loads, and resumes when nothing is left to run)."""
    from espp_traffic.schema import LATER_COLUMNS

    for current in (runs_columns(), file_columns()):
        missing = [c for c in current if c not in header]
        if (
            missing
            and set(missing) <= set(LATER_COLUMNS)
            and [c for c in current if c in header] == header
        ):
            return True
    return False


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
        # the compiled kernels (espp_traffic.kernels) and the processor they run on: the
        # last bits of a run, and a few per cent of knife-edge verdicts, depend on both
        "numba": _package_version("numba"),
        "cpu": _cpu_model(),
        "os": platform.platform(),
    }


def _cpu_model() -> str:
    """The processor's model name (Linux ``/proc/cpuinfo``), else ``platform.machine()``."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine() or "unknown"


def spec_networks(spec: BatchSpec) -> list[str]:
    """The networks the runs of ``spec`` can run on (its ``network`` entry's values, or
    the ``ScenarioParams`` default), in the spec's order."""
    entry = spec.scenario.get("network", ScenarioParams.model_fields["network"].default)
    values = entry.values if isinstance(entry, Choice) else entry
    return list(dict.fromkeys(map(str, values if isinstance(values, list) else [values])))


def network_road(network: str) -> dict[str, list[float]]:
    """The travel lanes of a network as the manifest records them:
    ``{"lane_widths_m": [...]}`` (right to left), read from the network file.

    Raises
    ------
    ValueError
        When ``network`` names no network (the message names it).
    """
    from espp_traffic.sim.network import road_from_network

    road, _ = road_from_network(network)
    return {"lane_widths_m": [float(w) for w in road.lane_widths_m]}


def spec_roads(spec: BatchSpec) -> dict[str, dict[str, list[float]]]:
    """``manifest["roads"]``: :func:`network_road` of each of :func:`spec_networks`; a
    network without a road is left out (its runs end in error rows that name it)."""
    roads = {}
    for name in spec_networks(spec):
        try:
            roads[name] = network_road(name)
        except ValueError:
            continue
    return roads


def build_manifest(spec: BatchSpec, n_runs: int) -> dict[str, Any]:
    return {
        "name": spec.name,
        "spec": json.loads(canonical_json(spec)),
        "spec_hash": spec_hash(spec),
        "master_seed": spec.seed,
        "n_runs": n_runs,
        "planners": run_planners(spec),  # then the references
        "swept": swept_parameters(spec),
        "roads": spec_roads(spec),
        "versions": versions(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def read_manifest(out_dir: Path) -> dict[str, Any]:
    """``manifest.json`` decoded; a ``ValueError`` naming the file when it is missing,
    not JSON, or not an object."""
    path = Path(out_dir) / MANIFEST_JSON
    if not path.is_file():
        raise ValueError(f"{out_dir}: no {MANIFEST_JSON}; not a batch results folder")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable manifest ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a readable manifest (not a JSON object)")
    return data


def check_manifest(out_dir: Path) -> dict[str, Any]:
    """:func:`read_manifest`, with its ``spec_hash`` recomputed from its ``spec``.

    Raises
    ------
    ValueError
        When the recorded ``spec_hash`` is not the hash of the recorded ``spec``
        (one was edited): both hashes are named.
    """
    manifest = read_manifest(out_dir)
    path = Path(out_dir) / MANIFEST_JSON
    try:
        spec = parse_spec(manifest.get("spec"), f"{path}: spec")
    except (ValidationError, ValueError) as exc:
        raise ValueError(f"{path}: its spec is not a valid spec: {exc}") from None
    recorded, actual = manifest.get("spec_hash"), spec_hash(spec)
    if recorded != actual:
        raise ValueError(
            f"{path}: spec_hash {recorded} is recorded, but its spec hashes to {actual}: "
            "the manifest was edited; its rows may not belong to this spec"
        )
    return manifest


@dataclass(frozen=True, slots=True)
class DroppedRow:
    """A ``runs.csv`` line resume left out (its run is run again)."""

    line: int
    run_id: str
    reason: str


def _check_line(
    cells: list[str], header: list[str], types_: dict[str, ColumnType], seen: Container[str]
) -> str | None:
    """Why a split line of ``runs.csv`` is not a good row (``None``: it is)."""
    return _check_cells(cells, header, types_, seen)[0]


def _records(text: str) -> list[str]:
    """``text`` cut into CSV records with their newline (a quoted cell may hold one):
    a record ends at the first newline after an even number of quote characters."""
    out: list[str] = []
    start = quotes = 0
    for i, ch in enumerate(text):
        if ch == '"':
            quotes += 1
        elif ch == "\n" and quotes % 2 == 0:
            out.append(text[start : i + 1])
            start, quotes = i + 1, 0
    if start < len(text):
        out.append(text[start:])
    return out


def repair_runs(out_dir: Path, *, state: StoreState | None = None) -> list[DroppedRow]:
    """Check every line of ``runs.csv`` against ``RunResult`` (and its record check);
    rewrite the file atomically without the lines that fail, log each, return them.

    A half-written last line is dropped too. Good lines are kept byte for byte,
    in their order. The header must be this version's (with or without
    :data:`RECORD_CHECK`), or one written before some of
    :data:`~espp_traffic.schema.LATER_COLUMNS` (:func:`is_older_header`; such a
    folder resumes when nothing is left to run, :class:`RunsWriter` refuses a row).

    The lines the columnar store holds (:mod:`espp_traffic.batch.store`: it matches
    the file, CRC-32 of its byte range, and a line enters it only when it passes these
    checks) are not checked again: only the lines after its range are read. ``state``:
    the store's :func:`~espp_traffic.batch.store.current_state`, when the caller has it.

    Raises
    ------
    ValueError
        When the header is not this version's.
    """
    from espp_traffic.batch import store

    path = Path(out_dir) / RUNS_CSV
    if not path.is_file():
        return []
    if state is None:
        state = store.current_state(Path(out_dir))
    skip = 0 if state is None else state.covered
    with path.open("rb") as fh:  # the store's range is not read (only copied on a rewrite)
        header_bytes = fh.read(state.header_end) if state is not None else b""
        fh.seek(skip)
        text = fh.read().decode("utf-8", errors="replace")
    if state is not None:
        lines = [header_bytes.decode("utf-8", errors="replace"), *_records(text)]
    else:
        lines = _records(text)
    if not lines:
        return []
    if not lines[0].endswith("\n"):  # killed while writing the header: no runs yet
        write_atomic(path, b"")
        store.remove_store(Path(out_dir))
        return []
    header = next(csv.reader(io.StringIO(lines[0])), [])
    if header not in (runs_columns(), file_columns()) and not is_older_header(header):
        raise ValueError(
            f"out: {path} has other columns than this version writes (see docs/results-schema.md)"
        )
    types_ = column_types()
    kept = [lines[0].encode("utf-8")] if state is None else []
    dropped: list[DroppedRow] = []
    seen: Any = set() if state is None else store.stored_ids(Path(out_dir), state)
    first = 2 if state is None else 2 + state.records
    for number, line in enumerate(lines[1:], start=first):
        if not line.endswith("\n"):
            reason: str | None = "a half-written last line"
            cells: list[str] = []
        else:
            try:
                cells = next(csv.reader(io.StringIO(line)), [])
            except csv.Error as exc:
                cells = []
                reason = f"not CSV ({exc})"
            else:
                reason = _check_line(cells, header, types_, seen)
        if reason is None:
            seen.add(cells[header.index("run_id")])
            kept.append(line.encode("utf-8"))
            continue
        run_id = cells[0] if cells and header[0] == "run_id" else ""
        dropped.append(DroppedRow(number, run_id, reason))
    if dropped:
        if state is None:
            write_atomic(path, b"".join(kept))
        else:  # the store's range copied byte for byte, then the kept lines
            _rewrite_after(path, skip, b"".join(kept))
        for d in dropped:
            log.warning(
                "%s: line %d (run %s) dropped, to be run again: %s",
                path,
                d.line,
                d.run_id or "?",
                d.reason,
            )
    return dropped


def _has_rows(path: Path) -> bool:
    """``path`` holds a line after its header (read until a second newline, not whole)."""
    newlines = 0
    with path.open("rb") as fh:
        while block := fh.read(1 << 16):
            newlines += block.count(b"\n")
            if newlines > 1:
                return True
    return False


def _rewrite_after(path: Path, keep: int, tail: bytes) -> None:
    """Rewrite ``path`` atomically as its first ``keep`` bytes (copied, not held) and then
    ``tail``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with path.open("rb") as src, tmp.open("wb") as dst:
            left = keep
            while left > 0:
                block = src.read(min(left, 1 << 22))
                if not block:
                    break
                dst.write(block)
                left -= len(block)
            dst.write(tail)
            dst.flush()
            os.fsync(dst.fileno())
        tmp.replace(path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise os_error_with_path(exc, path) from exc


def open_results_dir(out_dir: Path, spec: BatchSpec, n_runs: int) -> AbstractSet[str]:
    """Prepare ``out_dir`` for ``spec``; return the run ids already in ``runs.csv``.

    The ids come from the columnar store's run index once the store is brought up to
    date (:func:`~espp_traffic.batch.store.sync_store`): a set-like
    :class:`~espp_traffic.batch.store.DoneRuns` whose ``in`` is O(1), without reading a
    row; a ``set`` when the store cannot be written.

    A new folder gets its manifest (written atomically). An existing one has its
    manifest checked (:func:`check_manifest`) and ``runs.csv`` repaired
    (:func:`repair_runs`: the runs of dropped lines are not returned, so they run
    again). A manifest that cannot be read in a folder with no runs yet (a
    write the disk refused, before this version wrote it atomically) is
    written again.

    Raises
    ------
    ValueError
        If the folder holds another spec's runs (both hashes are named), a
        manifest whose ``spec_hash`` is not its spec's, a ``runs.csv`` without
        a manifest or with other columns.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest_path = out_dir / MANIFEST_JSON
    runs_path = out_dir / RUNS_CSV
    digest = spec_hash(spec)
    has_runs = runs_path.is_file() and _has_rows(runs_path)
    if manifest_path.is_file():
        try:
            old = check_manifest(out_dir).get("spec_hash")
        except ValueError:
            if has_runs:
                raise
            log.warning("%s: unreadable and no runs yet; written again", manifest_path)
            old = None
            manifest_path.unlink()
        if old is not None and old != digest:
            raise ValueError(
                f"out: {out_dir} holds the runs of another spec (spec_hash {old}); this spec "
                f"has spec_hash {digest}; choose another folder"
            )
    elif has_runs:
        raise ValueError(f"out: {out_dir} holds a {RUNS_CSV} but no {MANIFEST_JSON}")
    if not manifest_path.is_file():
        write_atomic(manifest_path, json.dumps(build_manifest(spec, n_runs), indent=2) + "\n")
    if not runs_path.exists():
        return set()
    from espp_traffic.batch import store
    from espp_traffic.batch.sampling import BatchRuns

    checked = store.current_state(out_dir)  # read once for the repair and the update
    dropped = repair_runs(out_dir, state=checked)
    state = store.sync_store(out_dir, state=None if dropped else checked)
    if state is not None and state.covered == runs_path.stat().st_size:
        runs = BatchRuns(spec)
        mask = store.stored_positions(out_dir, state, runs)
        if mask is not None:
            return store.DoneRuns(runs, mask, set(state.other_ids))
    return {row["run_id"] for row in read_rows(out_dir)}


class RunsWriter:
    """Appends rows to ``runs.csv``, one flushed line per finished run.

    Every ``sync_rows`` rows (:data:`~espp_traffic.batch.store.SYNC_ROWS`) and on
    :meth:`close`, the columnar store is extended from the file
    (:func:`~espp_traffic.batch.store.sync_store`); rows written after the last update
    are read from ``runs.csv`` until the next.

    A new (or empty) file gets :func:`file_columns` and every line its record
    check; a file written before record checks existed is continued in its own
    format (no check cell). An ``OSError`` (a full disk) names the file.
    """

    def __init__(self, out_dir: Path, *, sync_rows: int | None = None) -> None:
        from espp_traffic.batch.store import SYNC_ROWS

        self.sync_rows = SYNC_ROWS if sync_rows is None else sync_rows
        self._unsynced = 0
        self._state: StoreState | None = None  # the last update's (the file appended since)
        self.path = Path(out_dir) / RUNS_CSV
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.checked = True
        self.older = False  # written before some later columns: nothing can be appended
        if not new:
            with self.path.open(newline="", encoding="utf-8") as fh:
                header = next(csv.reader(fh), [])
            self.checked = header == file_columns()
            self.older = header not in (runs_columns(), file_columns())
        try:
            self._fh = self.path.open("a", newline="", encoding="utf-8")
            if new:
                self._fh.write(_encode_cells(file_columns()) + "\n")
                self._fh.flush()
        except OSError as exc:
            raise os_error_with_path(exc, self.path) from exc

    def append(self, row: dict[str, Any]) -> None:
        self._append(row)
        self._unsynced += 1
        if self._unsynced >= self.sync_rows:
            self.sync()

    def sync(self) -> None:
        """Bring the columnar store up to date with the lines written so far."""
        from espp_traffic.batch.store import sync_store

        self._unsynced = 0
        self._state = sync_store(self.path.parent, after=self._state)

    def _append(self, row: dict[str, Any]) -> None:
        if self.older:
            raise ValueError(
                f"out: {self.path} was written before some columns of this version "
                "(schema.LATER_COLUMNS); it loads, but a run cannot be added to it"
            )
        cells = list(format_row(row).values())
        line = _encode_cells(cells)
        if self.checked:
            line += "," + record_check(line)
        try:
            self._fh.write(line + "\n")  # one write per row: a kill leaves at most one half line
            self._fh.flush()
        except OSError as exc:
            raise os_error_with_path(exc, self.path) from exc

    def close(self) -> None:
        try:
            self._fh.close()
        except OSError as exc:  # the buffer could not be written (a full disk)
            raise os_error_with_path(exc, self.path) from exc
        if self._unsynced:
            self.sync()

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
    is given (every writer in the package leaves it unset).
    """
    target = path if path is not None else Path(out_dir) / TRACES_DIR / f"{run_id}.csv"
    target.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(target, trace.to_csv(index=False, float_format=float_format))


def event_columns() -> list[str]:
    """The header of ``events.csv``."""
    from espp_traffic.events import EVENT_COLUMNS

    return [*EVENT_ID_COLUMNS, *EVENT_COLUMNS]


def event_rows(row: dict[str, Any], events: list[dict[str, Any]]) -> list[dict[str, str]]:
    """An exposure run's events as ``events.csv`` rows (cells as written), its identity
    from its ``runs.csv`` row."""
    cols = event_columns()
    out = []
    for ev in events:
        full = {**{k: row.get(k) for k in EVENT_ID_COLUMNS}, **ev}
        out.append({c: format_value(full.get(c)) for c in cols})
    return out


def write_events_csv(path: Path, rows: list[dict[str, str]], *, append: bool = False) -> Path:
    """Write (or append) ``events.csv`` rows; a new file gets the header. One write per
    run, flushed, so a kill leaves at most one run's events half written (the reader
    leaves a half line out)."""
    cols = event_columns()
    new = not append or not path.exists() or path.stat().st_size == 0
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    if new:
        writer.writerow(cols)
    for r in rows:
        writer.writerow([r[c] for c in cols])
    try:
        with path.open("w" if not append else "a", newline="", encoding="utf-8") as fh:
            fh.write(buf.getvalue())
            fh.flush()
    except OSError as exc:
        raise os_error_with_path(exc, path) from exc
    return path


def append_events(out_dir: Path, row: dict[str, Any], events: list[dict[str, Any]]) -> None:
    """Append an exposure run's events to ``<out_dir>/events.csv`` (written before its
    ``runs.csv`` row, so a run with a row has its events; a run rerun on resume after a
    kill between the two may repeat its events, which :func:`read_events` drops)."""
    path = Path(out_dir) / EVENTS_CSV
    write_events_csv(path, event_rows(row, events), append=True)


def read_events(out_dir: Path) -> pd.DataFrame:
    """``events.csv`` as a DataFrame (empty with the columns when there is none); a run's
    events repeated by a resume are kept once (the first, like ``runs.csv``), and only
    runs with a row in ``runs.csv`` are kept."""
    import pandas as pd

    path = Path(out_dir) / EVENTS_CSV
    cols = event_columns()
    if not path.exists():
        return pd.DataFrame(columns=cols)
    text = _complete_text(path)
    frame = pd.read_csv(io.StringIO(text), dtype={"run_id": str, "vehicle_id": str})
    frame = frame.drop_duplicates(subset=["run_id", "event"], keep="first")
    runs = read_runs(out_dir)
    if len(runs):
        frame = frame[frame["run_id"].isin(set(runs["run_id"]))]
    return frame.reset_index(drop=True)


def _complete_text(path: Path) -> str:
    """The file's text up to its last newline (a half-written last line left out)."""
    with path.open(encoding="utf-8", newline="") as fh:
        text = fh.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return text


def header_plan(
    path: Path, header: list[str]
) -> tuple[list[str], bool, dict[str, ColumnType], dict[str, str]]:
    """The columns of a ``runs.csv`` header (without the record check), whether lines
    carry one, the column types and the text filling the columns the file lacks."""
    checked = bool(header) and header[-1] == RECORD_CHECK
    if checked:
        header = header[:-1]
    types_ = column_types()
    unknown = [c for c in header if c not in types_]
    if unknown:
        raise ValueError(f"{path}: unknown column(s): {', '.join(unknown)}")
    required = [n for n, col in types_.items() if n not in header and col.default is None]
    if required:
        raise ValueError(f"{path}: missing column(s) without a default: {', '.join(required)}")
    fill = {
        n: col.default for n, col in types_.items() if n not in header and col.default is not None
    }
    return header, checked, types_, fill


def type_row(
    path: Path, row: dict[str, str], types_: dict[str, ColumnType], fill: dict[str, str]
) -> tuple[dict[str, str], dict[str, Any]]:
    """One row of ``runs.csv`` (its cells by column, ``types_`` and ``fill`` from
    :func:`header_plan`): ``(cells with the missing columns filled, typed values)``.

    Raises ``ValueError`` naming the file, the run id and the column of a cell that
    does not parse, or an empty planner."""
    run_id = row.get("run_id", "")
    full = {name: row[name] if name in row else fill[name] for name in types_}
    typed: dict[str, Any] = {}
    for name, col in types_.items():
        try:
            typed[name] = _parse_cell(full[name], col)
        except ValueError as exc:
            raise ValueError(
                f"{path}: run {run_id}, column {name}: {full[name]!r} is not {exc}"
            ) from None
    if not typed["planner"]:
        raise ValueError(f"{path}: run {run_id}, column planner: empty")
    return full, typed


def _iter_checked(
    out_dir: Path, start: int = 0, seen: Any = None, first_line: int = 2
) -> Iterator[tuple[int, dict[str, str], dict[str, Any]]]:
    """``(byte offset, cells as written, typed values)`` of the rows of ``runs.csv``
    from byte ``start`` (0: from the first row; otherwise a line start after the
    header, ``seen`` the run ids before it and ``first_line`` its line number), one
    at a time, by the rules of the module docstring."""
    from espp_traffic.batch.store import iter_records

    path = Path(out_dir) / RUNS_CSV
    if not path.is_file():
        return
    with path.open("rb") as fh:
        records = iter_records(fh, 0)
        first = next(records, None)
        if first is None:  # killed before the header was flushed: no runs yet
            return
        raw_header = next(csv.reader(io.StringIO(first[1].decode("utf-8"))), [])
        header, checked, types_, fill = header_plan(path, raw_header)
        if start:
            records = iter_records(fh, start)
        seen = set() if seen is None else seen
        width = len(raw_header)
        line = first_line - 1
        for offset, record in records:
            cells = next(csv.reader(io.StringIO(record.decode("utf-8"))), [])
            if not cells:
                continue  # a blank line is no record (as csv.DictReader reads it)
            line += 1
            if len(cells) != width:
                raise ValueError(
                    f"{path}: line {line} has another number of fields than the header"
                )
            if checked:
                check = cells.pop()
                if record_check(_encode_cells(cells)) != check:
                    raise ValueError(
                        f"{path}: line {line}: its {RECORD_CHECK} does not match (a torn or "
                        "edited record); resuming the batch drops it and runs it again"
                    )
            row = dict(zip(header, cells, strict=True))
            run_id = row.get("run_id", "")
            if not run_id:
                raise ValueError(f"{path}: line {line}: column run_id is empty")
            if run_id in seen:
                continue  # the first row of a run id wins
            seen.add(run_id)
            full, typed = type_row(path, row, types_, fill)
            yield offset, full, typed


def _read_checked(out_dir: Path) -> tuple[list[dict[str, str]], list[dict[str, Any]]]:
    """``runs.csv`` as written and typed, row by row (the rules in the module docstring)."""
    raw_rows: list[dict[str, str]] = []
    typed_rows: list[dict[str, Any]] = []
    for _, raw, typed in _iter_checked(Path(out_dir)):
        raw_rows.append(raw)
        typed_rows.append(typed)
    return raw_rows, typed_rows


def iter_runs(
    out_dir: Path, chunk_rows: int | None = None, columns: list[str] | None = None
) -> Iterator[pd.DataFrame]:
    """``runs.csv`` as typed DataFrames of at most ``chunk_rows`` rows, in file order:
    :func:`read_runs` a chunk at a time (the same rows, columns, dtypes and values;
    ``columns``: only those), so the whole file is never held.

    The rows the columnar store holds (:mod:`espp_traffic.batch.store`, when it matches
    the file) are read from it a row group at a time; the lines after its range (or
    every line, without a store) are read from ``runs.csv`` by the reader's rules.
    Nothing is written.
    """
    from espp_traffic.batch import store

    out_dir = Path(out_dir)
    size = chunk_rows or store.GROUP_ROWS
    state = store.current_state(out_dir)
    names = list(column_types()) if columns is None else list(columns)
    start, seen, first_line = 0, None, 2
    if state is not None:
        wanted = None if columns is None else [*names, "run_id"]
        for table in store.iter_store_tables(out_dir, state, wanted):
            frame = store.frame_from_table(table, names)
            for lo in range(0, len(frame), size):
                yield frame.iloc[lo : lo + size].reset_index(drop=True)
        start, first_line = state.covered, 2 + state.records
        path = out_dir / RUNS_CSV
        if path.stat().st_size == start:
            return
        seen = store.stored_ids(out_dir, state)
    batch: list[dict[str, Any]] = []
    for _, _, typed in _iter_checked(out_dir, start, seen, first_line):
        batch.append(typed)
        if len(batch) == size:
            yield store.frame_from_typed(batch)[names]
            batch = []
    if batch:
        yield store.frame_from_typed(batch)[names]


def read_row_at(out_dir: Path, offset: int) -> dict[str, str]:
    """The row of the ``runs.csv`` line at byte ``offset`` as :func:`read_rows` gives it
    (cells as written, every column of this version); its record check is verified."""
    from espp_traffic.batch.store import iter_records

    path = Path(out_dir) / RUNS_CSV
    with path.open("rb") as fh:
        first = next(iter_records(fh, 0), None)
        if first is None or offset < len(first[1]):
            raise ValueError(f"{path}: byte {offset} is not the start of a row")
        raw_header = next(csv.reader(io.StringIO(first[1].decode("utf-8"))), [])
        header, checked, types_, fill = header_plan(path, raw_header)
        found = next(iter_records(fh, offset), None)
    if found is None:
        raise ValueError(f"{path}: no complete row at byte {offset}")
    cells = next(csv.reader(io.StringIO(found[1].decode("utf-8"))), [])
    if len(cells) != len(raw_header) or (
        checked and record_check(_encode_cells(cells[:-1])) != cells[-1]
    ):
        raise ValueError(f"{path}: the row at byte {offset} does not read (torn or edited)")
    row = dict(zip(header, cells[: len(header)], strict=True))
    return {name: row[name] if name in row else fill[name] for name in types_}


def find_row(out_dir: Path, run_id: str) -> dict[str, str] | None:
    """The row of ``run_id`` as :func:`read_rows` gives it, or ``None`` when the folder has
    no row of it.

    With a current columnar store and its run index (a batch's folder), this is O(1):
    the index gives the line's byte offset, and an id the index lacks is known absent
    when the store covers the whole file, without reading a row. Otherwise the rows
    are read (:func:`read_rows`).
    """
    from espp_traffic.batch import store

    out_dir = Path(out_dir)
    state = store.current_state(out_dir)
    if state is not None and state.n_index is not None:
        found = store.locate(out_dir, run_id, state)
        if found is not None:
            return read_row_at(out_dir, found[1])
        if state.covered == (out_dir / RUNS_CSV).stat().st_size and not state.other_ids:
            return None
    for row in read_rows(out_dir):
        if row["run_id"] == run_id:
            return row
    return None


def stored_columns(out_dir: Path) -> tuple[str, ...]:
    """The columns ``runs.csv`` was written with (its header); ``()`` without a file.

    A file written before a newer column existed lacks it; the readers fill it
    with the field's default, and a replay does not compare it.
    """
    path = Path(out_dir) / RUNS_CSV
    if not path.is_file():
        return ()
    text = _complete_text(path)
    header = next(csv.reader(io.StringIO(text)), []) if text else []
    return tuple(c for c in header if c != RECORD_CHECK)


def read_rows(out_dir: Path) -> list[dict[str, str]]:
    """The rows of ``runs.csv`` as written (text cells, every column of this version),
    checked and deduplicated as :func:`read_runs` reads them; ``[]`` without a file.

    For exact comparisons with :func:`format_row`; everything else wants the typed
    :func:`read_runs`.
    """
    return _read_checked(Path(out_dir))[0]


def status_counts(out_dir: Path) -> tuple[int, int]:
    """``(rows, rows with status = error)`` of ``out_dir/runs.csv`` (0, 0 when absent),
    read as :func:`read_runs` reads it (a ``ValueError`` when it refuses the file)."""
    rows = failed = 0
    for chunk in iter_runs(Path(out_dir), columns=["status"]):
        rows += len(chunk)
        failed += int((chunk["status"] != "ok").sum())
    return rows, failed


def read_runs(out_dir: Path) -> pd.DataFrame:
    """``runs.csv`` as a typed DataFrame, one row per run id, in file order.

    Columns are :func:`runs_columns`: ``str`` columns hold text, ``bool`` ones
    booleans, ``int`` ones ``int64``, ``float`` ones (optional or not)
    ``float64`` with NaN where empty, and optional booleans ``True``/``False``/
    ``None``. No file gives an empty frame with those columns.

    Raises
    ------
    ValueError
        On an unknown column, a missing column without a default, or a cell
        that does not parse (naming the run id and the column); see the module
        docstring for the rules.
    """
    import pandas as pd

    from espp_traffic.batch.store import frame_from_typed

    chunks = list(iter_runs(Path(out_dir)))
    if not chunks:
        return frame_from_typed([])
    if len(chunks) == 1:
        return chunks[0]
    return pd.concat(chunks, ignore_index=True)
