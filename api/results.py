"""The result files of a job, as the service hands them out.

``runs.csv``, ``summary.csv`` and ``comparison.csv`` are exactly the batch
layer's files (``docs/results-schema.md``). While a job runs (or before it
has ended), the statistics come from running counts (:mod:`api.live`): the
rows appended since the last request are typed and added to the job's
:class:`espp_traffic.batch.stats.RunningStatistics`, and the tables rendered
from its counts, the same bytes :func:`espp_traffic.batch.write_statistics`
writes from the whole file. A ``saltelli`` job's ``sensitivity.csv`` (a
bootstrap of a few seconds) is written with the final statistics only, when
the job ends; while it runs there is none. The dashboard of a running job is
built from a *snapshot* of the partial ``runs.csv`` in ``DATA/cache/<id>/``
(with those running tables); the job's own folder is only ever written by the
batch layer and the job runner.

The JSON form of ``runs.csv`` is the batch layer's typed reading of it
(:func:`espp_traffic.batch.sink.read_runs`), one object per run: values typed
as ``RunResult`` declares them, an empty optional field ``null``, the first row
of a duplicated run id. A page of it (``limit``/``cursor``) is read from a byte
offset of the file (:mod:`api.live`). The JSON forms of ``summary.csv`` and
``comparison.csv`` are the files read by pandas (empty fields ``null``).

Traces are replayed: the run's ``RunSpec`` is rebuilt from the job's spec
(``espp_traffic.batch.BatchRuns``, by the run id's position: ``api.replays``), run
again with ``trace=True`` in a worker process (the simulation is deterministic
given the spec and seed), and the trace cached as ``DATA/cache/<id>/traces/<run_id>.csv``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import shutil
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from api.core.config import Settings
from api.jobs import job_dir
from api.live import CursorError, LiveRuns, json_rows, registry
from api.store import JobRecord
from dashboards.build import build_dashboard
from espp_traffic.batch.sink import (
    COMPARISON_CSV,
    MANIFEST_JSON,
    RUNS_CSV,
    SUMMARY_CSV,
    read_runs,
    runs_columns,
)

#: a run id (``espp_traffic.schema.RunSpec.run_id``), not starting with a dot
RUN_ID_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$"

_locks: dict[str, threading.Lock] = {}
_locks_guard = threading.Lock()


@contextmanager
def _job_lock(job_id: str) -> Iterator[None]:
    with _locks_guard:
        lock = _locks.setdefault(job_id, threading.Lock())
    with lock:
        yield


def live_runs(settings: Settings) -> LiveRuns:
    """The :class:`~api.live.LiveRuns` of the settings' jobs folder."""
    return registry(settings.jobs_dir)


def live_tables(settings: Settings, job: JobRecord) -> tuple[bytes, bytes] | None:
    """``(summary.csv, comparison.csv)`` from the job's running counts; ``None`` while
    the job's folder has no manifest (not started: no rows)."""
    if not (job_dir(settings, job.id) / MANIFEST_JSON).is_file():
        return None
    f = live_runs(settings).get(job.id, job.spec)
    with f.lock:
        f.refresh()
        if not f.header:
            return None
        return f.tables()


def with_live_counts(settings: Settings, job: JobRecord) -> JobRecord:
    """The running job with ``runs_done``/``runs_failed`` counted from its ``runs.csv``
    as it is now (the running reader reads the bytes appended since its last look)."""
    try:
        done, failed = live_runs(settings).counts(job.id, job.spec)
    except OSError:
        return job
    if not (job_dir(settings, job.id) / RUNS_CSV).is_file():
        return job
    return dataclasses.replace(job, runs_done=done, runs_failed=failed)


@dataclass(frozen=True, slots=True)
class RunsPage:
    """One page of ``runs.csv``: JSON rows or CSV bytes, and the cursor that follows."""

    items: list[dict[str, Any]]
    csv: bytes
    next_cursor: str | None


def runs_page(
    settings: Settings, job: JobRecord, cursor: Any, limit: int, *, as_json: bool
) -> RunsPage:
    """Up to ``limit`` rows of the job's ``runs.csv`` from ``cursor`` (``None``: the
    first row), in file order, the first row of a repeated run id only.

    ``next_cursor`` is ``None`` once an ended job's last row is on the page; a
    running job's always names the end of what was read (rows appended later come
    on the next page). Raises :class:`api.live.CursorError`, or ``ValueError`` for a
    record that does not read.
    """
    f = live_runs(settings).get(job.id, job.spec)
    with f.lock:
        f.refresh()
        if not f.header:  # no file yet (or not even a header): an empty page
            start = None
        else:
            start = f.header_end if cursor is None else f.check_cursor(job.id, cursor)
        if start is None:
            if cursor is not None:
                raise CursorError(
                    f"cursor: job {job.id} has no runs.csv yet; leave the cursor out", stale=True
                )
            body = b"" if as_json else empty_runs_csv()
            return RunsPage([], body, None)
        rows, end = f.page(start, limit)
        records = [r for _, r in rows]
        more = end < f.offset or not job.terminal
        nxt = f.cursor(job.id, end) if more else None
        if as_json:
            return RunsPage(json_rows(f.header, records, f.path), b"", nxt)
        return RunsPage([], f.header_bytes + b"".join(r + b"\n" for r in records), nxt)


class NoTrace(Exception):
    """The replayed run produced no trace (it ended in an error)."""


def complete_lines(path: Path) -> bytes:
    """The file's bytes up to its last newline (a row being appended is left out)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return b""
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
    return data


def empty_runs_csv() -> bytes:
    return (",".join(runs_columns()) + "\n").encode()


def runs_csv(settings: Settings, job: JobRecord) -> bytes:
    """The job's ``runs.csv`` (its complete lines; a header alone before the first run)."""
    data = complete_lines(job_dir(settings, job.id) / RUNS_CSV)
    return data or empty_runs_csv()


def runs_records(settings: Settings, job: JobRecord) -> list[dict[str, Any]]:
    """The job's runs as JSON-ready objects (typed by the batch layer's reader).

    Raises
    ------
    ValueError
        When the reader refuses ``runs.csv`` (it names the run id and column).
    """
    frame = read_runs(job_dir(settings, job.id))
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}
        for row in frame.to_dict(orient="records")
    ]


def csv_to_records(data: bytes) -> list[dict[str, Any]]:
    """CSV bytes as a list of row objects (pandas types; empty fields ``None``)."""
    if not data.strip():
        return []
    frame = pd.read_csv(io.BytesIO(data), keep_default_na=False, na_values=[""])
    if frame.empty:
        return []
    return json.loads(frame.to_json(orient="records", double_precision=15))


@dataclass(frozen=True, slots=True)
class Snapshot:
    """A folder with a copy of the job's complete ``runs.csv`` lines and fresh statistics."""

    path: Path
    n_bytes: int


def _snapshot_root(settings: Settings, job_id: str) -> Path:
    return settings.cache_dir / job_id


def _current_files(settings: Settings, job: JobRecord) -> Path | None:
    """The job folder itself when its statistics are final and newer than its runs."""
    out = job_dir(settings, job.id)
    if not job.terminal:
        return None
    try:
        runs_m = (out / RUNS_CSV).stat().st_mtime_ns
        if (
            min((out / SUMMARY_CSV).stat().st_mtime_ns, (out / COMPARISON_CSV).stat().st_mtime_ns)
            < runs_m
        ):
            return None
    except FileNotFoundError:
        return None
    return out


def snapshot(settings: Settings, job: JobRecord) -> Snapshot:
    """A snapshot of the job's results (rebuilt only when ``runs.csv`` has grown).

    Call with the job's lock held (:func:`_job_lock`).
    """
    from espp_traffic.batch import write_statistics
    from espp_traffic.batch.sink import open_results_dir
    from espp_traffic.batch.spec import parse_spec

    out = job_dir(settings, job.id)
    data = complete_lines(out / RUNS_CSV)
    root = _snapshot_root(settings, job.id)
    target = root / f"snap-{len(data)}"
    if (target / SUMMARY_CSV).is_file() and (target / COMPARISON_CSV).is_file():
        return Snapshot(target, len(data))
    tmp = root / f".tmp-{len(data)}-{os.getpid()}-{threading.get_ident()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tables = None
    if (out / MANIFEST_JSON).is_file():
        shutil.copyfile(out / MANIFEST_JSON, tmp / MANIFEST_JSON)
        tables = live_tables(settings, job)
    else:  # not started yet: the manifest the batch layer would write
        from api.jobs import count_runs

        spec = parse_spec(job.spec)
        open_results_dir(tmp, spec, count_runs(spec))
    (tmp / RUNS_CSV).write_bytes(data or empty_runs_csv())
    if (out / "traces").is_dir():
        os.symlink((out / "traces").resolve(), tmp / "traces")
    if tables is not None and len(tables[0]) and live_covers(settings, job, len(data)):
        (tmp / SUMMARY_CSV).write_bytes(tables[0])
        (tmp / COMPARISON_CSV).write_bytes(tables[1])
    else:  # no rows yet (or the file changed under the copy): from the copy
        write_statistics(tmp)
    shutil.rmtree(target, ignore_errors=True)
    os.replace(tmp, target)
    for old in root.glob("snap-*"):
        if old != target:
            shutil.rmtree(old, ignore_errors=True)
    return Snapshot(target, len(data))


def live_covers(settings: Settings, job: JobRecord, n_bytes: int) -> bool:
    """The job's running reader has read exactly the first ``n_bytes`` of ``runs.csv``."""
    f = live_runs(settings).get(job.id, job.spec)
    with f.lock:
        return f.offset == n_bytes


def statistics_csv(settings: Settings, job: JobRecord, which: str) -> bytes:
    """``summary.csv`` or ``comparison.csv`` of the job (from running counts while it
    runs, :func:`live_tables`)."""
    if which not in (SUMMARY_CSV, COMPARISON_CSV):
        raise ValueError(f"which: {which!r}; allowed: {SUMMARY_CSV}, {COMPARISON_CSV}")
    final = _current_files(settings, job)
    if final is not None:
        return (final / which).read_bytes()
    tables = live_tables(settings, job)
    if tables is not None:
        return tables[0] if which == SUMMARY_CSV else tables[1]
    with _job_lock(job.id):
        snap = snapshot(settings, job)
        return (snap.path / which).read_bytes()


#: ended jobs' summary rows: job id -> (what they were read from, the rows), newest last
_summaries: OrderedDict[str, tuple[tuple[Any, ...], list[dict[str, Any]]]] = OrderedDict()
_summaries_guard = threading.Lock()
#: ended jobs whose summary rows are kept in memory (the least recently asked go first)
SUMMARY_CACHE_JOBS = 256


def _summary_key(job: JobRecord, final: Path) -> tuple[Any, ...]:
    """What an ended job's summary rows depend on: its end, and the file's identity."""
    st = (final / SUMMARY_CSV).stat()
    return (job.status, job.finished_at, st.st_ino, st.st_size, st.st_mtime_ns)


def forget_summary(job_id: str) -> None:
    """Drop the job's kept summary rows and answer (a resumed job writes its summary again)."""
    with _summaries_guard:
        _summaries.pop(job_id, None)
        _bodies.pop(job_id, None)


#: ended jobs' whole ``GET /v1/jobs/{id}`` answers: job id -> (job, summary key, body)
_bodies: OrderedDict[str, tuple[JobRecord, tuple[Any, ...], bytes]] = OrderedDict()


def kept_job_body(settings: Settings, job: JobRecord) -> bytes | None:
    """The kept answer for an ended job, if it was made from this very record and file.

    Costs a few ``stat`` calls (no read, no parse): cheap enough for the event loop.
    """
    if not job.terminal:
        return None
    with _summaries_guard:
        kept = _bodies.get(job.id)
    if kept is None or kept[0] != job:
        return None
    try:
        final = _current_files(settings, job)
        if final is None or _summary_key(job, final) != kept[1]:
            return None
    except OSError:
        return None
    with _summaries_guard:
        if job.id in _bodies:
            _bodies.move_to_end(job.id)
    return kept[2]


def kept_body_by_id(settings: Settings, store: Any, job_id: str) -> bytes | None:
    """The kept ``GET /v1/jobs/{id}`` answer of an ended job, checked without building
    the job's record: the store's :meth:`~api.store.JobStore.version` of the row (one
    indexed read of three columns) must be the one the answer was made from, and the
    job's final files the same (a few ``stat`` calls). ``None``: answer the usual way."""
    with _summaries_guard:
        kept = _bodies.get(job_id)
    if kept is None:
        return None
    job, key, body = kept
    if store.version(job_id) != (job.status, job.updated_at, job.attempts):
        return None
    try:
        final = _current_files(settings, job)
        if final is None or _summary_key(job, final) != key:
            return None
    except OSError:
        return None
    return body


def ended_job_body(
    settings: Settings,
    job: JobRecord,
    render: Callable[[list[dict[str, Any]] | None], bytes],
) -> bytes:
    """``render(summary rows)`` for an ended job, kept for :func:`kept_job_body`.

    Kept only when the rows come from the job's final ``summary.csv`` and it did not
    change while they were read (:func:`summary_records`).
    """
    rows = summary_records(settings, job)
    body = render(rows)
    try:
        final = _current_files(settings, job) if job.terminal else None
        key = _summary_key(job, final) if final is not None else None
    except OSError:
        key = None
    with _summaries_guard:
        kept = _summaries.get(job.id)
        if key is not None and kept is not None and kept[0] == key and kept[1] is rows:
            _bodies[job.id] = (job, key, body)
            _bodies.move_to_end(job.id)
            while len(_bodies) > SUMMARY_CACHE_JOBS:
                _bodies.popitem(last=False)
    return body


def summary_records(settings: Settings, job: JobRecord) -> list[dict[str, Any]] | None:
    """The summary rows of an ended job, or ``None`` (no runs, or the file cannot be read).

    An ended job's ``summary.csv`` does not change until the job is resumed, so its rows
    are read once and kept (:data:`SUMMARY_CACHE_JOBS` jobs at most). They are read again
    when the job's end or the file's identity, size or modification time differ from what
    they were read from, and after :func:`forget_summary` (the resume route calls it).
    The rows returned are shared: do not modify them.
    """
    try:
        final = _current_files(settings, job)
        if final is None:  # not ended, or its statistics are older than its runs
            return csv_to_records(statistics_csv(settings, job, SUMMARY_CSV))
        key = _summary_key(job, final)
        with _summaries_guard:
            kept = _summaries.get(job.id)
            if kept is not None and kept[0] == key:
                _summaries.move_to_end(job.id)
                return kept[1]
        rows = csv_to_records((final / SUMMARY_CSV).read_bytes())
        if _summary_key(job, final) != key:  # rewritten while it was read: keep nothing
            return rows
        with _summaries_guard:
            _summaries[job.id] = (key, rows)
            _summaries.move_to_end(job.id)
            while len(_summaries) > SUMMARY_CACHE_JOBS:
                _summaries.popitem(last=False)
        return rows
    except (OSError, ValueError):
        return None


# ------------------------------------------------------------------------- dashboard


def dashboard_html(settings: Settings, job: JobRecord) -> bytes:
    """The job's dashboard page, rebuilt when ``runs.csv`` has grown.

    Raises
    ------
    ValueError
        When the dashboard builder refuses the folder (it names the problem).
    """
    with _job_lock(job.id):
        snap = snapshot(settings, job)
        page = snap.path / "dashboard.html"
        if not page.is_file():
            build_dashboard(snap.path, page)
        return page.read_bytes()


# ------------------------------------------------------------------------- traces


def trace_cache_path(settings: Settings, job_id: str, run_id: str) -> Path:
    return _snapshot_root(settings, job_id) / "traces" / f"{run_id}.csv"


def replay_trace(run_spec_json: str, run_fn: str | None, target: str) -> str:
    """Worker-process entry: rerun one run with its trace and write it to ``target``.

    The replay of ``espp-traffic replay`` (:func:`espp_traffic.batch.replay.rerun`).
    Returns the path written. Raises :class:`NoTrace` (with the run's error)
    when the run gives no trace.
    """
    from espp_traffic.batch.replay import rerun
    from espp_traffic.schema import RunSpec

    spec = RunSpec.model_validate_json(run_spec_json)
    done = rerun(spec, Path(target), run_fn=run_fn)
    if done.trace_path is None:
        raise NoTrace(str(done.row.get("error") or "the run returned no trace"))
    return str(done.trace_path)
