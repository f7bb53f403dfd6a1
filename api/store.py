"""The job store: one SQLite file (WAL mode) holding every job and its progress.

The results themselves live in files (``DATA/jobs/<id>/``, written by the batch
layer); the store keeps what the service needs to answer fast: a job's spec,
status, progress counters and timestamps, and the idempotency keys.

Concurrency: every thread gets its own connection (``sqlite3`` connections are
not shared between threads); WAL lets readers go on while the job runner
writes; ``busy_timeout`` makes a writer wait instead of failing. Writes that
must not race (claiming a job, idempotent insertion) run in ``BEGIN
IMMEDIATE`` transactions.

Ownership: a claim records the claiming runner's id in the job's ``runner``
column inside that transaction, and a runner's end-of-job write changes the
job only while that column still names it; together with the data dir's
server lock (:mod:`api.datadir`) no job is run by two runners.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, get_args

#: the states of a job (the one definition: the models and the routes use it)
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JOB_STATUSES: tuple[JobStatus, ...] = get_args(JobStatus)
#: the states a job never leaves
TERMINAL: frozenset[JobStatus] = frozenset({"succeeded", "failed", "cancelled"})
#: a job id: 32 lowercase hex digits (a UUID4 without dashes)
JOB_ID_PATTERN = r"^[0-9a-f]{32}$"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    name TEXT NOT NULL,
    status TEXT NOT NULL,
    spec TEXT NOT NULL,
    spec_hash TEXT NOT NULL,
    idempotency_key TEXT UNIQUE,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT,
    updated_at TEXT NOT NULL,
    runs_total INTEGER NOT NULL,
    runs_done INTEGER NOT NULL DEFAULT 0,
    runs_failed INTEGER NOT NULL DEFAULT 0,
    rate_per_s REAL,
    eta_s REAL,
    elapsed_s REAL NOT NULL DEFAULT 0,
    attempts INTEGER NOT NULL DEFAULT 0,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    error TEXT,
    runner TEXT
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, seq);
CREATE TABLE IF NOT EXISTS probe (k INTEGER PRIMARY KEY, at TEXT NOT NULL);
"""
#: the states a job can be resumed from (``POST /v1/jobs/{id}/resume``)
RESUMABLE: frozenset[JobStatus] = frozenset({"failed", "cancelled"})


def utc_now() -> str:
    """The current time as ISO 8601 UTC with microseconds (sorts as text)."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


@dataclass(frozen=True, slots=True)
class JobRecord:
    """One row of the store."""

    id: str
    name: str
    status: str
    spec: dict[str, Any]
    spec_hash: str
    idempotency_key: str | None
    created_at: str
    started_at: str | None
    finished_at: str | None
    updated_at: str
    runs_total: int
    runs_done: int
    runs_failed: int
    rate_per_s: float | None
    eta_s: float | None
    elapsed_s: float
    attempts: int
    cancel_requested: bool
    error: str | None
    runner: str | None = None

    @property
    def terminal(self) -> bool:
        return self.status in TERMINAL

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> JobRecord:
        data = {k: row[k] for k in row.keys() if k != "seq"}  # noqa: SIM118
        data["spec"] = json.loads(data["spec"])
        data["cancel_requested"] = bool(data["cancel_requested"])
        return cls(**data)


class IdempotencyConflict(Exception):
    """An idempotency key already names a job with another spec."""

    def __init__(self, key: str, job: JobRecord) -> None:
        super().__init__(key)
        self.key = key
        self.job = job


class QueueFull(Exception):
    """The number of queued jobs is at the configured maximum."""


class JobStore:
    """Jobs in one SQLite database file.

    Parameters
    ----------
    path
        The database file; its folder is created. ``":memory:"`` is refused
        (each thread would see its own empty database).
    """

    def __init__(self, path: Path) -> None:
        if str(path) == ":memory:":
            raise ValueError("path: the job store needs a file, not ':memory:'")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._all: list[sqlite3.Connection] = []
        self._lock = threading.Lock()
        con = self._con()
        con.executescript(_SCHEMA)
        columns = {r["name"] for r in con.execute("PRAGMA table_info(jobs)")}
        if "runner" not in columns:  # a store written before job ownership
            con.execute("ALTER TABLE jobs ADD COLUMN runner TEXT")

    # ------------------------------------------------------------------ connections

    def _con(self) -> sqlite3.Connection:
        con: sqlite3.Connection | None = getattr(self._local, "con", None)
        if con is None:
            con = sqlite3.connect(
                self.path, timeout=30.0, isolation_level=None, check_same_thread=False
            )
            con.row_factory = sqlite3.Row
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("PRAGMA synchronous=NORMAL")
            con.execute("PRAGMA busy_timeout=30000")
            self._local.con = con
            with self._lock:
                self._all.append(con)
        return con

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        con = self._con()
        con.execute("BEGIN IMMEDIATE")
        try:
            yield con
        except BaseException:
            con.execute("ROLLBACK")
            raise
        con.execute("COMMIT")

    def close(self) -> None:
        """Close every connection this store opened (safe twice)."""
        with self._lock:
            for con in self._all:
                con.close()
            self._all.clear()
        self._local = threading.local()

    def ping(self) -> bool:
        """``True`` when the database answers a query."""
        try:
            return self._con().execute("SELECT count(*) FROM jobs").fetchone() is not None
        except sqlite3.Error:
            return False

    def probe_write(self) -> None:
        """Write one row (raises ``sqlite3.Error`` when the database cannot be written)."""
        with self._tx() as con:
            con.execute("INSERT OR REPLACE INTO probe (k, at) VALUES (1, ?)", (utc_now(),))

    def journal_mode(self) -> str:
        return str(self._con().execute("PRAGMA journal_mode").fetchone()[0])

    # ------------------------------------------------------------------ reads

    def get(self, job_id: str) -> JobRecord | None:
        row = self._con().execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return JobRecord.from_row(row) if row is not None else None

    def version(self, job_id: str) -> tuple[str, str, int] | None:
        """``(status, updated_at, attempts)`` of a job: what changes with every write of
        its row (``updated_at`` has microseconds, ``attempts`` grows with each start);
        ``None`` for no such job. One indexed read, nothing decoded."""
        row = (
            self._con()
            .execute("SELECT status, updated_at, attempts FROM jobs WHERE id = ?", (job_id,))
            .fetchone()
        )
        return (str(row[0]), str(row[1]), int(row[2])) if row is not None else None

    def list_jobs(
        self, *, status: str | None = None, limit: int = 20, offset: int = 0
    ) -> tuple[list[JobRecord], int]:
        """Jobs newest first, and the total count matching the filter."""
        where, args = ("WHERE status = ?", (status,)) if status else ("", ())
        con = self._con()
        total = int(con.execute(f"SELECT count(*) FROM jobs {where}", args).fetchone()[0])
        rows = con.execute(
            f"SELECT * FROM jobs {where} ORDER BY seq DESC LIMIT ? OFFSET ?",
            (*args, limit, offset),
        ).fetchall()
        return [JobRecord.from_row(r) for r in rows], total

    def count(self, status: str) -> int:
        row = self._con().execute("SELECT count(*) FROM jobs WHERE status = ?", (status,))
        return int(row.fetchone()[0])

    # ------------------------------------------------------------------ writes

    def create(
        self,
        *,
        name: str,
        spec: dict[str, Any],
        spec_hash: str,
        runs_total: int,
        idempotency_key: str | None = None,
        max_queued: int | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job; return it and whether it is new.

        With an ``idempotency_key`` already in the store, the job it names is
        returned (``new = False``) when its spec hash is ``spec_hash``;
        otherwise :class:`IdempotencyConflict` is raised. With ``max_queued``,
        :class:`QueueFull` is raised when that many jobs are already queued.
        """
        now = utc_now()
        with self._tx() as con:
            if idempotency_key is not None:
                row = con.execute(
                    "SELECT * FROM jobs WHERE idempotency_key = ?", (idempotency_key,)
                ).fetchone()
                if row is not None:
                    old = JobRecord.from_row(row)
                    if old.spec_hash != spec_hash:
                        raise IdempotencyConflict(idempotency_key, old)
                    return old, False
            if max_queued is not None:
                queued = con.execute("SELECT count(*) FROM jobs WHERE status = 'queued'")
                if int(queued.fetchone()[0]) >= max_queued:
                    raise QueueFull(max_queued)
            job_id = uuid.uuid4().hex
            con.execute(
                "INSERT INTO jobs (id, name, status, spec, spec_hash, idempotency_key,"
                " created_at, updated_at, runs_total) VALUES (?, ?, 'queued', ?, ?, ?, ?, ?, ?)",
                (
                    job_id,
                    name,
                    json.dumps(spec, sort_keys=True),
                    spec_hash,
                    idempotency_key,
                    now,
                    now,
                    runs_total,
                ),
            )
            row = con.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return JobRecord.from_row(row), True

    def claim_next(self, runner: str = "") -> JobRecord | None:
        """Mark the oldest queued job ``running`` for ``runner`` and return it
        (``None``: nothing queued).

        Jobs that ran before (resumed after a restart or a drain) come first.
        The claim is one ``BEGIN IMMEDIATE`` transaction that changes the job
        only while it is still queued: two runners never claim the same job.
        """
        now = utc_now()
        with self._tx() as con:
            row = con.execute(
                "SELECT id FROM jobs WHERE status = 'queued' ORDER BY attempts > 0 DESC, seq"
                " LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            claimed = con.execute(
                "UPDATE jobs SET status = 'running', started_at = coalesce(started_at, ?),"
                " updated_at = ?, attempts = attempts + 1, runner = ?"
                " WHERE id = ? AND status = 'queued'",
                (now, now, runner, row["id"]),
            ).rowcount
            if claimed != 1:
                return None
            out = con.execute("SELECT * FROM jobs WHERE id = ?", (row["id"],)).fetchone()
        return JobRecord.from_row(out)

    def resume(self, job_id: str) -> tuple[JobRecord | None, bool]:
        """Put a ``failed`` or ``cancelled`` job back in the queue (its rows are kept).

        Returns the job after, and whether it was requeued (``False``: it is in
        another state, or there is no such job: ``(None, False)``).
        """
        now = utc_now()
        with self._tx() as con:
            changed = con.execute(
                "UPDATE jobs SET status = 'queued', error = NULL, finished_at = NULL,"
                " cancel_requested = 0, eta_s = NULL, rate_per_s = NULL, runner = NULL,"
                " updated_at = ? WHERE id = ? AND status IN ('failed', 'cancelled')",
                (now, job_id),
            ).rowcount
            row = con.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return (JobRecord.from_row(row) if row is not None else None), changed == 1

    def requeue_running(self) -> list[str]:
        """Put every ``running`` job back in the queue (start-up after a crash)."""
        with self._tx() as con:
            ids = [r["id"] for r in con.execute("SELECT id FROM jobs WHERE status = 'running'")]
            con.execute(
                "UPDATE jobs SET status = 'queued', runner = NULL, updated_at = ?"
                " WHERE status = 'running'",
                (utc_now(),),
            )
        return ids

    def update_progress(
        self,
        job_id: str,
        *,
        done: int,
        failed: int,
        total: int | None = None,
        rate_per_s: float | None = None,
        eta_s: float | None = None,
        elapsed_s: float | None = None,
    ) -> None:
        with self._tx() as con:
            con.execute(
                "UPDATE jobs SET runs_done = ?, runs_failed = ?,"
                " runs_total = coalesce(?, runs_total), rate_per_s = ?, eta_s = ?,"
                " elapsed_s = coalesce(?, elapsed_s), updated_at = ? WHERE id = ?",
                (done, failed, total, rate_per_s, eta_s, elapsed_s, utc_now(), job_id),
            )

    def finish(
        self,
        job_id: str,
        status: str,
        *,
        error: str | None = None,
        elapsed_s: float | None = None,
        runner: str | None = None,
    ) -> bool:
        """Set a terminal status (or ``queued``: left resumable) with its time.

        With ``runner``, only while the job is still that runner's (returns
        whether the job was changed).
        """
        if status not in JOB_STATUSES or status == "running":
            raise ValueError(f"status: {status!r}; allowed: queued or one of {sorted(TERMINAL)}")
        now = utc_now()
        finished = now if status in TERMINAL else None
        with self._tx() as con:
            changed = con.execute(
                "UPDATE jobs SET status = ?, error = ?, finished_at = ?, updated_at = ?,"
                " eta_s = CASE WHEN ? IS NULL THEN eta_s ELSE NULL END,"
                " elapsed_s = coalesce(?, elapsed_s), runner = NULL"
                " WHERE id = ? AND (? IS NULL OR runner = ?)",
                (status, error, finished, now, finished, elapsed_s, job_id, runner, runner),
            ).rowcount
        return changed == 1

    def request_cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a queued job at once; flag a running one. Returns the job after."""
        now = utc_now()
        with self._tx() as con:
            con.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ?, updated_at = ?,"
                " cancel_requested = 1 WHERE id = ? AND status = 'queued'",
                (now, now, job_id),
            )
            con.execute(
                "UPDATE jobs SET cancel_requested = 1, updated_at = ?"
                " WHERE id = ? AND status = 'running'",
                (now, job_id),
            )
            row = con.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return JobRecord.from_row(row) if row is not None else None

    def cancel_requested(self, job_id: str) -> bool:
        row = (
            self._con()
            .execute("SELECT cancel_requested FROM jobs WHERE id = ?", (job_id,))
            .fetchone()
        )
        return bool(row is not None and row[0])
