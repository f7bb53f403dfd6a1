"""The job runner: threads of the service that run queued jobs through the batch layer.

Each runner thread takes the oldest queued job from the store, marks it
``running`` and calls :func:`espp_traffic.batch.run_batch` on
``DATA/jobs/<id>/`` with the configured worker processes (or Dask scheduler).
The simulations run in the batch layer's worker processes, never in the
service's own process, so the event loop stays free.

Lifecycle of a job
------------------
``queued -> running -> succeeded | failed | cancelled``. A job is

* ``succeeded`` when every run of its spec has a row in ``runs.csv`` and at
  least one has ``status = ok`` (the rows with ``status = error`` are counted
  in ``progress.failed``);
* ``cancelled`` when a cancel was asked for: nothing more is submitted, the
  runs in flight finish and are kept;
* ``failed`` when every run ended in an error row, the batch layer raised, or
  the job passed the per-job time limit (``job_time_limit_s``, wall-clock
  seconds summed over every attempt).

CPU priority
------------
Each runner thread lowers its own scheduling priority by ``worker_nice``
before it starts any job; on Linux the worker processes it spawns inherit it,
so while every core is busy with simulations the service's event loop still
gets the CPU first and status calls stay fast.

Restarts and draining
---------------------
On start-up every job found ``running`` (the service was killed) is put back
in the queue and resumed before the others; rerunning a spec into its folder
skips the runs already in ``runs.csv``, so no finished run is lost or run
twice. On :meth:`JobRunner.stop` (SIGTERM) nothing more is submitted, the runs
in flight finish (up to ``drain_timeout_s``) and the job goes back to
``queued``, to be resumed by the next start.

The counts of a job (rows, rows not ``ok``) are kept as rows arrive by the
job's running reader (:mod:`api.live`, shared with the routes): it reads only
the bytes appended to ``runs.csv`` since it last looked. After every job
(whatever its end) ``summary.csv`` and ``comparison.csv`` (and a ``saltelli``
job's ``sensitivity.csv``) are written from ``runs.csv`` when it holds at least
one row.

Faults
------
No exception of the store or the batch ends a runner thread. A job whose batch
raised ends ``failed`` with the cause; a full, read-only or forbidden file
system is named as such (``disk full: DATA/jobs/<id>/runs.csv``, see
:func:`api.datadir.describe_fault`) and becomes the runner's
:attr:`JobRunner.fault`: while it is set the runner claims no job, ``/readyz``
answers 503 with it, and each look (:meth:`JobRunner.check_fault`, every
``poll_interval_s`` and on each ``/readyz``) writes a probe file in the data
dir and a row in the store; when both succeed the fault is cleared and the
queue is served again. A job whose end could not be written is written again
once the store takes writes (until then it stays ``running``; a restart
requeues it). ``POST /v1/jobs/{id}/resume`` puts a ``failed`` or ``cancelled``
job back in the queue; it goes on from the rows it kept.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from api.core.config import Settings
from api.datadir import describe_fault
from api.live import registry
from api.store import JobRecord, JobStore
from espp_traffic.batch.sink import repair_runs
from espp_traffic.batch.spec import BatchSpec, parse_spec

log = logging.getLogger("espp_traffic.api")

RunBatch = Callable[..., Any]
#: seconds between two progress writes to the store (the last one is always written)
PROGRESS_EVERY_S = 0.1
#: bytes the fault probe writes (and removes) in the data dir
PROBE_BYTES = 65_536
PROBE_FILE = ".write-probe"


def count_runs(spec: BatchSpec) -> int:
    """Number of runs ``spec`` expands into, without expanding it:
    ``len(BatchRuns(spec))`` (:class:`espp_traffic.batch.sampling.BatchRuns`, the
    batch layer's own count; the references run like planners)."""
    from espp_traffic.batch.sampling import BatchRuns

    return len(BatchRuns(spec))


def job_dir(settings: Settings, job_id: str) -> Path:
    """``DATA/jobs/<id>/``: the job's results folder (the batch layer's files)."""
    return settings.jobs_dir / job_id


def _default_run_batch() -> RunBatch:
    from espp_traffic.batch import run_batch

    return run_batch


class JobRunner:
    """Runs queued jobs, ``settings.concurrent_jobs`` at a time, in daemon threads.

    Parameters
    ----------
    settings, store
        The service's settings and job store.
    run_batch
        The batch runner (default :func:`espp_traffic.batch.run_batch`); any
        callable with its signature.
    """

    def __init__(
        self, settings: Settings, store: JobStore, run_batch: RunBatch | None = None
    ) -> None:
        self.settings = settings
        self.store = store
        self._run_batch = run_batch
        self._stopping = threading.Event()
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []
        self.resumed: list[str] = []
        #: this runner's id, recorded in the store with each job it claims
        self.id = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self._fault: str | None = None
        self._fault_lock = threading.Lock()

    # ------------------------------------------------------------------ control

    def start(self) -> None:
        """Requeue jobs left ``running`` by a crash, then start the runner threads."""
        self.resumed = self.store.requeue_running()
        if self.resumed:
            log.info("resuming %d job(s): %s", len(self.resumed), ", ".join(self.resumed))
        for i in range(self.settings.concurrent_jobs):
            t = threading.Thread(target=self._loop, name=f"espp-job-runner-{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def wake(self) -> None:
        """Look for queued jobs now (called after a submission)."""
        self._wake.set()

    def stop(self, timeout_s: float | None = None) -> bool:
        """Stop taking work, let the runs in flight end, wait for the threads.

        Returns ``True`` when every runner thread ended within ``timeout_s``
        (default ``settings.drain_timeout_s``).
        """
        self._stopping.set()
        self._wake.set()
        deadline = time.monotonic() + (
            self.settings.drain_timeout_s if timeout_s is None else timeout_s
        )
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
        return not any(t.is_alive() for t in self._threads)

    def begin_drain(self) -> None:
        """Submit no more runs from now on (the signal handler calls this first)."""
        self._stopping.set()
        self._wake.set()

    @property
    def stopping(self) -> bool:
        return self._stopping.is_set()

    def alive(self) -> bool:
        """``True`` while every runner thread is running (and not stopping)."""
        return (
            bool(self._threads)
            and not self._stopping.is_set()
            and all(t.is_alive() for t in self._threads)
        )

    # ------------------------------------------------------------------ faults

    @property
    def fault(self) -> str | None:
        """The file-system condition that keeps the runner from working (``None``: none)."""
        return self._fault

    def _set_fault(self, exc: BaseException, path: Path | None = None) -> str | None:
        """Record ``exc`` as the runner's fault when it is a file-system one; return it."""
        if path is None or isinstance(exc, sqlite3.Error):
            path = self.store.path  # SQLite's errors name no file
        said = describe_fault(exc, path)
        if said is not None:
            with self._fault_lock:
                if self._fault != said:
                    log.error("job runner: %s; no job is started until it clears", said)
                self._fault = said
        return said

    def probe(self) -> None:
        """Write (and remove) a probe file in the data dir and a row in the store.

        Raises the ``OSError`` or ``sqlite3.Error`` of a write that fails.
        """
        target = self.settings.data_dir / PROBE_FILE
        try:
            with target.open("wb") as fh:
                fh.write(b"\0" * PROBE_BYTES)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            if exc.filename is None:
                exc.filename = str(target)
            raise
        finally:
            with contextlib.suppress(OSError):
                target.unlink()
        self.store.probe_write()

    def check_fault(self) -> str | None:
        """Look again at the recorded fault: cleared (and the runner woken) when the
        probe succeeds. Returns the fault that remains."""
        if self._fault is None:
            return None
        try:
            self.probe()
        except Exception as exc:
            if self._set_fault(exc) is None:
                log.exception("job runner: the fault probe failed")
            return self._fault
        with self._fault_lock:
            if self._fault is not None:
                log.info("job runner: %s has cleared; serving the queue again", self._fault)
            self._fault = None
        self._wake.set()
        return None

    # ------------------------------------------------------------------ work

    def _lower_priority(self) -> None:
        """Renice this thread; the worker processes it starts inherit it (Linux)."""
        nice = self.settings.worker_nice
        if nice <= 0 or not hasattr(os, "setpriority"):
            return
        try:
            tid = threading.get_native_id()
            os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
        except OSError:  # not allowed here: run at the service's own priority
            log.warning("could not lower the priority of the job runner (worker_nice)")

    def _loop(self) -> None:
        self._lower_priority()
        while not self._stopping.is_set():
            job = None
            if self.check_fault() is None:
                try:
                    job = self.store.claim_next(self.id)
                except Exception as exc:  # a locked, full or broken database: try again later
                    if self._set_fault(exc) is None:
                        log.exception("could not claim a job")
            if job is None:
                self._wake.wait(self.settings.poll_interval_s)
                self._wake.clear()
                continue
            self._wake.set()  # another thread may take the next queued job
            try:
                self.run_job(job)
            except Exception as exc:  # never end the thread; the job ends failed, with why
                log.exception("job %s: the job runner failed", job.id)
                said = f"the job runner failed: {type(exc).__name__}: {exc}"[:2000]
                self._write_end(
                    job.id,
                    functools.partial(
                        self.store.finish, job.id, "failed", error=said, runner=job.runner
                    ),
                )

    def run_job(self, job: JobRecord) -> str:
        """Run one claimed job to its end; return the status it was left in."""
        out = job_dir(self.settings, job.id)
        started = time.monotonic()
        limit_s = self.settings.job_time_limit_s
        timed_out = False
        last_write = 0.0

        def elapsed() -> float:
            return job.elapsed_s + (time.monotonic() - started)

        def should_stop() -> bool:
            nonlocal timed_out
            if elapsed() > limit_s:
                timed_out = True
            return self._stopping.is_set() or timed_out or self._cancel_requested(job.id)

        def progress(p: Any) -> None:
            nonlocal last_write
            now = time.monotonic()
            if now - last_write < PROGRESS_EVERY_S and p.done < p.total:
                return
            last_write = now
            rate_min = getattr(p, "rate_per_min", None)
            rate = rate_min / 60.0 if rate_min is not None and math.isfinite(rate_min) else None
            done, failed = p.done, p.failed
            with contextlib.suppress(Exception):  # progress must never stop the batch
                # `failed` of the batch layer counts this session only: add the earlier ones
                failed = failed + failed_before
                self.store.update_progress(
                    job.id,
                    done=done,
                    failed=failed,
                    total=p.total,
                    rate_per_s=rate,
                    eta_s=p.eta_s,
                    elapsed_s=elapsed(),
                )

        error: str | None = None
        failed_before = 0
        try:
            spec = parse_spec(job.spec, f"job {job.id}")
            out.mkdir(parents=True, exist_ok=True)
            repair_runs(out)  # a resumed job: torn or invalid rows are dropped and rerun
            done0, failed_before = registry(self.settings.jobs_dir).counts(job.id, job.spec)
            self.store.update_progress(
                job.id, done=done0, failed=failed_before, elapsed_s=job.elapsed_s
            )
            run_batch = self._run_batch or _default_run_batch()
            run_batch(
                spec,
                out,
                workers=self.settings.workers,
                scheduler=self.settings.scheduler,
                progress=progress,
                should_stop=should_stop,
                **({"run_fn": self.settings.run_fn} if self.settings.run_fn else {}),
            )
        except Exception as exc:
            log.exception("job %s failed", job.id)
            error = (self._set_fault(exc, out) or f"{type(exc).__name__}: {exc}")[:2000]
        try:
            live = registry(self.settings.jobs_dir)
            done, failed = live.counts(job.id, job.spec) if out.is_dir() else (0, 0)
        except (ValueError, OSError) as exc:  # runs.csv unreadable: the job cannot be counted
            done, failed = 0, 0
            error = error or f"{type(exc).__name__}: {exc}"[:2000]
        total = job.runs_total
        if error is None and done < total and timed_out:
            error = f"the job passed its time limit of {limit_s:g} s (job_time_limit_s)"
        if error is None and done >= total and done and failed == done:
            error = f"every run ended in an error ({failed} rows with status = error)"
        if error is not None:
            status = "failed"
        elif done >= total:
            status = "succeeded"
        elif self._cancel_requested(job.id):
            status = "cancelled"
        elif self._stopping.is_set():
            status = "queued"  # drained: resumed by the next start
        else:
            status = "failed"
            error = f"the batch ended with {done} of {total} runs"
        if done:
            self._write_statistics(out)
        end = elapsed()

        def write_end() -> None:
            self.store.update_progress(
                job.id, done=done, failed=failed, rate_per_s=None, eta_s=None, elapsed_s=end
            )
            self.store.finish(job.id, status, error=error, elapsed_s=end, runner=job.runner)

        if not self._write_end(job.id, write_end):
            return "running"
        log.info("job %s: %s (%d/%d runs, %d failed)", job.id, status, done, total, failed)
        return status

    def _cancel_requested(self, job_id: str) -> bool:
        try:
            return self.store.cancel_requested(job_id)
        except Exception as exc:
            self._set_fault(exc)
            return False

    def _write_end(self, job_id: str, write: Callable[[], object]) -> bool:
        """``write()`` the end of a job, again every ``poll_interval_s`` while the
        store refuses it; ``False`` when the runner stops first (the job stays
        ``running``, and the next start requeues it)."""
        while True:
            try:
                write()
                return True
            except Exception as exc:
                if self._set_fault(exc) is None:
                    log.exception("job %s: could not write its end", job_id)
            if self._stopping.wait(self.settings.poll_interval_s):
                log.warning("job %s: its end is not written; the next start resumes it", job_id)
                return False

    @staticmethod
    def _write_statistics(out: Path) -> None:
        from espp_traffic.batch import write_statistics

        try:
            write_statistics(out)
        except Exception:  # the runs are kept; the statistics are recomputed on request
            log.exception("could not write the statistics of %s", out)
