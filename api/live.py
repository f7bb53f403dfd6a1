"""A job's ``runs.csv`` read as it grows: running counts, running statistics, pages.

``runs.csv`` is only ever appended while a job runs (a resume may rewrite it
whole, atomically, which gives it a new inode). :class:`RunsFile` keeps, per
job, the byte offset up to which it has read the file and what it learnt from
those bytes; each refresh reads only the bytes appended since (a ``stat`` when
nothing was). So a running job's status, its summary and a page of its runs
never cost a read of the whole file per request.

What a refresh keeps
--------------------
* **Counts**: rows (the first row of each run id) and rows whose ``status`` is
  not ``ok``: what :func:`espp_traffic.batch.sink.status_counts` counts.
  Records are cut at newlines outside quotes; only the ``run_id`` and
  ``status`` cells are looked at (the record checks are verified where rows
  are typed: pages and statistics).
* **Repeated run ids**: the offsets of the records that repeat a run id (the
  reader keeps the first row), so pages and statistics leave them out as
  :func:`~espp_traffic.batch.sink.read_runs` does. Run ids of the job's spec
  are marked in a bit array indexed by
  :meth:`espp_traffic.batch.sampling.BatchRuns.index_of` (one byte a run), others
  in a set.
* **Running statistics** (on request only): the records read since the last
  request are typed and added to a
  :class:`espp_traffic.batch.stats.RunningStatistics` built from the job's
  manifest, exactly as :func:`espp_traffic.batch.compute_statistics` adds the
  whole file; ``summary.csv`` and ``comparison.csv`` are rendered from its
  counts (the same bytes :func:`espp_traffic.batch.write_statistics` writes).
  A ``saltelli`` job's ``sensitivity.csv`` is not computed here: it is written
  with the final statistics, when the job ends.

Cursors
-------
A page of ``GET /v1/jobs/{id}/runs`` starts at a byte offset of the file; its
cursor (:func:`encode_cursor`) is that offset with the file's identity (device
and inode) and the job id, as URL-safe base64 of a small JSON object. Appending
rows does not move any offset, so a cursor stays valid while the job runs and
the pages list every row exactly once, in file order. A cursor of another job,
of a file that has since been rewritten (a resume that dropped torn rows), or
past the end of the file is refused (:class:`CursorError`, naming the field).
"""

from __future__ import annotations

import base64
import binascii
import csv
import io
import json
import math
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from espp_traffic.batch.sink import (
    MANIFEST_JSON,
    RECORD_CHECK,
    RUNS_CSV,
    record_check,
)

#: bytes read from the file at a time
BLOCK_BYTES = 4 * 1024 * 1024
#: rows of a page when the request names a cursor without a limit
DEFAULT_PAGE_ROWS = 1000
#: the largest page a request may ask for
MAX_PAGE_ROWS = 10_000
#: jobs whose readers are kept (the least recently used go first)
KEPT_JOBS = 64
CURSOR_VERSION = 1


class CursorError(ValueError):
    """A cursor that does not decode, or names another job or an older file."""

    def __init__(self, message: str, *, stale: bool = False) -> None:
        super().__init__(message)
        self.stale = stale


@dataclass(frozen=True, slots=True)
class Cursor:
    job: str
    dev: int
    ino: int
    offset: int


def encode_cursor(cursor: Cursor) -> str:
    fields = {"v": CURSOR_VERSION, "j": cursor.job, "d": cursor.dev, "i": cursor.ino}
    raw = json.dumps({**fields, "o": cursor.offset}, separators=(",", ":")).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(text: str) -> Cursor:
    """The cursor ``text`` stands for; :class:`CursorError` when it is not one of ours."""
    try:
        raw = base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))
        obj = json.loads(raw)
        if not isinstance(obj, dict) or obj.get("v") != CURSOR_VERSION:
            raise ValueError("unknown version")
        job, dev, ino, off = obj["j"], obj["d"], obj["i"], obj["o"]
        if not isinstance(job, str) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (dev, ino, off)
        ):
            raise ValueError("bad fields")
    except (binascii.Error, ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise CursorError(
            "cursor: not a cursor this service issued (pass back the next_cursor of a "
            "previous page unchanged, or leave it out for the first page)"
        ) from None
    return Cursor(job, dev, ino, off)


def split_records(data: bytes, base: int) -> tuple[list[tuple[int, bytes]], int]:
    """Complete CSV records of ``data`` (which starts at file offset ``base``) as
    ``(offset, record bytes without its newline)``, and the offset after the last one.

    A record ends at a newline outside quotes; a trailing part without one (a row
    being written) is left for the next read."""
    out: list[tuple[int, bytes]] = []
    pos = 0
    start = 0
    pending_quotes = 0
    n = len(data)
    while pos < n:
        nl = data.find(b"\n", pos)
        if nl < 0:
            break
        pending_quotes += data.count(b'"', pos, nl)
        pos = nl + 1
        if pending_quotes % 2 == 0:
            out.append((base + start, data[start:nl]))
            start = pos
            pending_quotes = 0
    return out, base + start


def _cells(record: bytes) -> list[str]:
    return next(csv.reader(io.StringIO(record.decode("utf-8", errors="replace"))), [])


class RunsFile:
    """One job's ``runs.csv``, read incrementally (see the module docstring).

    Parameters
    ----------
    out
        The job's results folder.
    n_runs, index_of
        The number of runs of the job's spec and its run-id look-up
        (:meth:`~espp_traffic.batch.sampling.BatchRuns.index_of`); without them the
        run ids seen are kept in a set.
    """

    def __init__(self, out: Path, n_runs: int = 0, index_of: Any = None) -> None:
        self.out = Path(out)
        self.path = self.out / RUNS_CSV
        self._n_runs = n_runs
        self._index_of = index_of
        self.lock = threading.Lock()
        self._reset(None)

    def _reset(self, identity: tuple[int, int] | None) -> None:
        self.identity = identity
        self.header: list[str] = []
        self.header_bytes = b""
        self.header_end = 0
        self.offset = 0  # everything before has been counted
        self.rows = 0
        self.failed = 0
        self.duplicates: set[int] = set()
        self._seen = bytearray(self._n_runs if self._index_of is not None else 0)
        self._seen_other: set[str] = set()
        self._run_id_col = 0
        self._status_col = -1
        self._stats: Any = None
        self._stats_offset = 0
        self._tables: tuple[int, bytes, bytes] | None = None

    # ------------------------------------------------------------------ reading

    def refresh(self) -> None:
        """Read the bytes appended since the last refresh (all of them for a new file).

        Call with :attr:`lock` held."""
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            if self.identity is not None:
                self._reset(None)
            return
        identity = (st.st_dev, st.st_ino)
        if identity != self.identity or st.st_size < self.offset:
            self._reset(identity)
        if st.st_size == self.offset:
            return
        with open(self.path, "rb") as fh:
            fh.seek(self.offset)
            while True:
                data = fh.read(BLOCK_BYTES)
                if not data:
                    break
                records, end = split_records(data, self.offset)
                if not records:
                    if len(data) < BLOCK_BYTES:
                        break  # a row being written: next time
                    # a record longer than a block: read on until it ends
                    more = data
                    while not records:
                        chunk = fh.read(BLOCK_BYTES)
                        if not chunk:
                            break
                        more += chunk
                        records, end = split_records(more, self.offset)
                    if not records:
                        break
                self._count(records)
                self.offset = end
                fh.seek(end)

    def _count(self, records: list[tuple[int, bytes]]) -> None:
        if not self.header:
            offset, first = records[0]
            self.header = _cells(first)
            self.header_bytes = first + b"\n"
            self.header_end = offset + len(first) + 1
            records = records[1:]
            if "run_id" in self.header:
                self._run_id_col = self.header.index("run_id")
            if "status" in self.header:
                self._status_col = self.header.index("status")
        rid_col, status_col = self._run_id_col, self._status_col
        last = max(rid_col, status_col)
        for offset, record in records:
            if not record:
                continue
            parts = record.split(b",", last + 1)  # the cells up to the last one looked at
            head = len(record) - len(parts[-1]) if len(parts) > last + 1 else len(record)
            quote = record.find(b'"', 0, head)
            if len(parts) <= last or quote >= 0:
                cells = _cells(record)  # a quoted cell before them: the csv module
                if len(cells) <= last:
                    continue  # not a row (every reader refuses it; pages say why)
                rid, row_status = cells[rid_col], cells[status_col] if status_col >= 0 else "ok"
            else:
                rid = parts[rid_col].decode("utf-8", errors="replace")
                row_status = "ok" if status_col < 0 or parts[status_col] == b"ok" else "-"
            if self._mark(rid):
                self.duplicates.add(offset)
                continue
            self.rows += 1
            if row_status != "ok":
                self.failed += 1

    def _mark(self, rid: str) -> bool:
        """Record run id ``rid``; ``True`` when it was seen before."""
        k = self._index_of(rid) if self._index_of is not None else None
        if k is not None:
            if self._seen[k]:
                return True
            self._seen[k] = 1
            return False
        if rid in self._seen_other:
            return True
        self._seen_other.add(rid)
        return False

    # ------------------------------------------------------------------ pages

    def cursor(self, job_id: str, offset: int) -> str:
        assert self.identity is not None
        return encode_cursor(Cursor(job_id, self.identity[0], self.identity[1], offset))

    def check_cursor(self, job_id: str, cursor: Cursor) -> int:
        """The offset a cursor of this job's current file points at.

        Raises :class:`CursorError` for another job's, an older file's (``stale``) or
        an offset that is not where a record starts."""
        if cursor.job != job_id:
            raise CursorError(f"cursor: it was issued for another job, not {job_id}")
        if self.identity is None or (cursor.dev, cursor.ino) != self.identity:
            raise CursorError(
                f"cursor: runs.csv of job {job_id} was rewritten since the cursor was issued "
                "(a resume dropped torn rows); start again without a cursor",
                stale=True,
            )
        off = cursor.offset
        if off < self.header_end or off > self.offset:
            raise CursorError(
                f"cursor: offset {off} is outside the rows of runs.csv of job {job_id} "
                f"[{self.header_end}, {self.offset}]"
            )
        if off > self.header_end:
            with open(self.path, "rb") as fh:
                fh.seek(off - 1)
                if fh.read(1) != b"\n":
                    raise CursorError(f"cursor: offset {off} is not where a row starts")
        return off

    def page(self, start: int, limit: int) -> tuple[list[tuple[int, bytes]], int]:
        """Up to ``limit`` rows from offset ``start`` (repeated run ids left out), and
        the offset after the last record looked at. Reads only the bytes it needs
        (nothing past :attr:`offset`)."""
        out: list[tuple[int, bytes]] = []
        pos = max(start, self.header_end)
        if pos >= self.offset:
            return out, pos
        with open(self.path, "rb") as fh:
            fh.seek(pos)
            block = max(64 * 1024, min(BLOCK_BYTES, limit * 2048))
            while len(out) < limit and pos < self.offset:
                data = fh.read(min(block, self.offset - pos))
                if not data:
                    break
                records, end = split_records(data, pos)
                if not records:
                    block *= 2
                    fh.seek(pos)
                    continue
                for offset, record in records:
                    if len(out) == limit:
                        end = offset
                        break
                    if offset not in self.duplicates and record:
                        out.append((offset, record))
                pos = end
                fh.seek(pos)
        return out, pos

    # ------------------------------------------------------------------ statistics

    def tables(self) -> tuple[bytes, bytes]:
        """``(summary.csv, comparison.csv)`` of the rows read so far.

        Only the records read since the last call are typed and counted. Raises
        ``ValueError`` when a record does not read (named) or the folder has no
        manifest."""
        if self._tables is not None and self._tables[0] == self.offset:
            return self._tables[1], self._tables[2]
        if self._stats is None:
            self._stats = new_statistics(self.out)
            self._stats_offset = self.header_end
        if self.offset > self._stats_offset:
            rows, _ = self.page(self._stats_offset, 1 << 62)
            if rows:
                self._stats.add(typed_frame(self.header, [r for _, r in rows], self.path))
            self._stats_offset = self.offset
        summary = self._stats.summary().to_csv(index=False, na_rep="").encode()
        comparison = self._stats.comparison().to_csv(index=False, na_rep="").encode()
        self._tables = (self.offset, summary, comparison)
        return summary, comparison


def new_statistics(out: Path) -> Any:
    """A :class:`~espp_traffic.batch.stats.RunningStatistics` for the folder's manifest,
    as :func:`espp_traffic.batch.compute_statistics` builds it."""
    from espp_traffic.batch.stats import (
        RunningStatistics,
        _bins_from_manifest,
        _manifest_references,
    )

    path = out / MANIFEST_JSON
    if not path.is_file():
        raise ValueError(f"{out}: no {MANIFEST_JSON} yet")
    manifest = json.loads(path.read_text(encoding="utf-8"))
    planners = list(manifest.get("planners") or [])
    return RunningStatistics(
        planners, _bins_from_manifest(manifest), _manifest_references(manifest, planners)
    )


# ---------------------------------------------------------------------- typing rows


def typed_rows(header: list[str], records: list[bytes], path: Path) -> list[dict[str, Any]]:
    """Records of ``runs.csv`` typed as :func:`espp_traffic.batch.sink.read_runs` types
    them (record checks verified, missing later columns filled with their defaults).

    Raises ``ValueError`` naming the file, the run id and the column."""
    from espp_traffic.batch.sink import header_plan, type_row

    _, checked, types_, fill = header_plan(path, header)
    out = []
    for record in records:
        text = record.decode("utf-8")
        cells = _cells(record)
        if len(cells) != len(header):
            raise ValueError(f"{path}: a record has another number of fields than the header")
        row = dict(zip(header, cells, strict=True))
        if checked:
            body = text[: text.rfind(",")]
            if record_check(body) != cells[-1]:
                raise ValueError(
                    f"{path}: run {row.get('run_id', '?')}: its {RECORD_CHECK} does not match "
                    "(a torn or edited record); resuming the batch drops it and runs it again"
                )
        out.append(type_row(path, row, types_, fill)[1])
    return out


def json_rows(header: list[str], records: list[bytes], path: Path) -> list[dict[str, Any]]:
    """Typed rows as JSON-ready objects (NaN as ``None``), as the unpaged ``/runs`` gives."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}
        for row in typed_rows(header, records, path)
    ]


def typed_frame(header: list[str], records: list[bytes], path: Path) -> Any:
    """Typed rows as a DataFrame with :func:`~espp_traffic.batch.sink.read_runs`'s dtypes."""
    from espp_traffic.batch.store import frame_from_typed

    return frame_from_typed(typed_rows(header, records, path))


# ---------------------------------------------------------------------- per job


class LiveRuns:
    """The :class:`RunsFile` of each job asked about lately (:data:`KEPT_JOBS` at most)."""

    def __init__(self, jobs_dir: Path, kept: int = KEPT_JOBS) -> None:
        self.jobs_dir = Path(jobs_dir)
        self.kept = kept
        self._files: OrderedDict[str, RunsFile] = OrderedDict()
        self._guard = threading.Lock()

    def get(self, job_id: str, spec: dict[str, Any] | None = None) -> RunsFile:
        """The job's reader (made on first use; ``spec`` sizes its run-id bit array)."""
        with self._guard:
            found = self._files.get(job_id)
            if found is not None:
                self._files.move_to_end(job_id)
                return found
        n_runs, index_of = 0, None
        if spec is not None:
            from espp_traffic.batch.sampling import BatchRuns
            from espp_traffic.batch.spec import parse_spec

            runs = BatchRuns(parse_spec(spec))
            n_runs, index_of = len(runs), runs.index_of
        made = RunsFile(self.jobs_dir / job_id, n_runs, index_of)
        with self._guard:
            found = self._files.setdefault(job_id, made)
            self._files.move_to_end(job_id)
            while len(self._files) > self.kept:
                self._files.popitem(last=False)
        return found

    def counts(self, job_id: str, spec: dict[str, Any] | None = None) -> tuple[int, int]:
        """``(rows, rows not ok)`` of the job's ``runs.csv`` now (new bytes read only)."""
        f = self.get(job_id, spec)
        with f.lock:
            f.refresh()
            return f.rows, f.failed

    def forget(self, job_id: str) -> None:
        with self._guard:
            self._files.pop(job_id, None)


_registries: dict[Path, LiveRuns] = {}
_registries_guard = threading.Lock()


def registry(jobs_dir: Path) -> LiveRuns:
    """The :class:`LiveRuns` of a jobs folder (one per folder and process, shared by the
    routes and the job runner)."""
    key = Path(jobs_dir)
    with _registries_guard:
        found = _registries.get(key)
        if found is None:
            found = _registries[key] = LiveRuns(key)
        return found
