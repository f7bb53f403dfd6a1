"""Run a batch: a supervised local process pool, or a Dask distributed cluster.

Local (the default)
    ``workers`` processes (default: the usable cores) started with the
    ``spawn`` method, each running one run at a time (libsumo holds one
    simulation per process) with one thread per numeric library
    (``OMP_NUM_THREADS=1`` etc. unless set; the pool is the parallelism, as in
    Dask's nanny). The parent never imports the runner or libsumo.
    Compiled kernels (:mod:`espp_traffic.kernels`, numba ``cache=True``) are
    compiled once and then loaded from numba's on-disk cache by every worker;
    the workers share one cache folder: numba's own (``__pycache__`` beside the
    package, or the user-wide one when that is read-only), or, when the package
    folder is read-only and ``NUMBA_CACHE_DIR`` is not set, a per-user folder
    the workers are given in ``NUMBA_CACHE_DIR`` (:func:`kernel_cache_env`). On
    Dask, every worker applies the same rule to itself (a worker plugin the batch
    registers, :mod:`espp_traffic.batch.dask_worker`).
    A small supervisor hands each idle worker the next run over a pipe and
    waits on every pipe and process sentinel at once, so a worker that dies
    (segfault, ``os._exit``, OOM kill) is noticed at once: its run is recorded
    as ``status = error`` with the reason (exit code or signal) and a fresh
    worker takes its place; the batch goes on. A worker that dies *before*
    beginning its run (it could not start) has its run put back in the queue;
    three such deaths in a row stop the batch with a ``RuntimeError``, so a
    broken environment never fills ``runs.csv`` with error rows. A run that passes the spec's
    wall-clock ``time_limit_s`` is stopped the same way (its worker is killed
    and replaced).

    Workers never re-run the parent's ``__main__`` (a script's top level, where
    a plain script without an ``if __name__ == "__main__":`` guard would start
    the batch again in every worker). What a worker needs from the parent
    travels to it instead: the planners and cut-in generators registered in
    code (``register_planner``; by reference when their module is importable,
    which the worker then imports, by value with ``cloudpickle`` when they live
    in the script) and a ``run_fn`` given as a callable.

Dask (``scheduler="tcp://host:port"``)
    The same runs go to a ``distributed.Client`` as tasks of
    :func:`execute_runs`, each calling the same :func:`execute_run` for a group
    of consecutive runs: about :data:`DASK_TASK_S` seconds of runs by the mean
    run time so far (one run a task until a run has finished; at most
    :data:`DASK_MAX_CHUNK`), the groups shrinking as the batch ends so the
    workers finish together. At most three times the cluster's threads tasks
    are in flight, so the client holds O(window) runs; results come back with their
    futures and are written as they complete. A process-wide lock keeps one run
    per worker process even with several worker threads. Dask reschedules tasks
    of a worker that died and, after its ``allowed-failures``, raises
    ``KilledWorker``: the runs of such a task are tried again one a task, and a
    run whose own task fails so becomes an error row. The time limit is applied
    when the run returns (a run that took longer is recorded as an error), since
    Dask cannot stop a running task.

Both paths poll ``should_stop()`` before submitting each run (local) or task
(Dask) (when it returns true nothing more is submitted and the runs in flight
finish and are kept) and call ``progress(Progress)`` after each finished run.
Rows are appended to ``runs.csv`` in completion order, so which run finishes
first, or which runs share a task, never changes a row, only its position.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import tempfile
import threading
import time
import types
import uuid
from collections import deque
from collections.abc import Callable, Container, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from espp_traffic.batch.spec import BatchSpec, TracePolicy, load_spec
from espp_traffic.schema import RunResult, RunSpec, scenario_columns

if TYPE_CHECKING:
    from espp_traffic.batch.results import Results

#: the run function used when ``run_fn`` is not given (imported in the workers only)
DEFAULT_RUN_FN = "espp_traffic.runner:run_one"
#: seconds a run may overrun the limit before the supervisor kills its worker
_KILL_GRACE_S = 2.0
#: consecutive worker deaths before any run began after which the batch stops
_MAX_LOST_BEFORE_START = 3
#: what a worker sends when it begins a run (the time limit counts from then)
_STARTED = "started"
#: one thread per numeric library in a worker: the pool is the parallelism (as Dask's nanny)
_SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}

#: the folder under the user's cache (or the temp dir) the workers' kernels are cached in
KERNEL_CACHE_NAME = "espp-traffic-numba"

RunFn = Callable[..., Any]
RunFnRef = RunFn | str

#: the registries whose code-registered entries the workers receive: module, attribute
_CODE_REGISTRIES = (
    ("espp_traffic.planning.registry", "PLANNERS"),
    ("espp_traffic.sim.cutins.registry", "CUTINS"),
)
#: one worker start at a time swaps ``sys.modules["__main__"]`` (see _without_main)
_START_LOCK = threading.Lock()


class RunSource(Protocol):
    """What :func:`run_batch` reads of a batch's runs (``BatchRuns`` has it all)."""

    def __len__(self) -> int: ...

    def index_of(self, rid: str) -> int | None: ...

    def iter_missing(self, done: Container[str]) -> Iterator[tuple[int, RunSpec]]: ...


@dataclass(frozen=True, slots=True)
class Progress:
    """Where a batch stands, reported after each finished run.

    ``done`` counts every run of the batch that has a row (including the
    ``skipped`` ones found from an earlier session); ``failed`` this session's
    rows with ``status = error``; ``rate_per_min`` and ``eta_s`` use this
    session's runs only.
    """

    done: int
    failed: int
    total: int
    skipped: int
    rate_per_min: float
    eta_s: float | None


@dataclass(frozen=True, slots=True)
class BatchOutcome:
    """What :func:`run_batch` did: ``done`` runs this session (``failed`` of them
    with ``status = error``), ``skipped`` already present, ``total`` in the spec;
    ``stopped`` when ``should_stop`` ended it early."""

    done: int
    failed: int
    skipped: int
    total: int
    out_dir: Path
    stopped: bool = False

    def results(self) -> Results:
        """The results folder as typed DataFrames (runs, summary, comparison, events),
        read through the one reader: :func:`espp_traffic.batch.results.load_results`
        (statistics the folder lacks are computed in memory, nothing is written)."""
        from espp_traffic.batch.results import load_results

        return load_results(self.out_dir)


@dataclass(slots=True)
class RunRecord:
    """One finished run: its ``runs.csv`` row (with ``scenario_index``) and kept trace."""

    row: dict[str, Any]
    trace: Any = None  # pandas.DataFrame | None
    events: list[dict[str, Any]] | None = None  # an exposure run's cut-in events


# --------------------------------------------------------------------------- one run


@functools.lru_cache(maxsize=8)
def _import_ref(ref: str) -> RunFn:
    module, _, attr = ref.partition(":")
    if not module or not attr:
        raise ValueError(f"run_fn: {ref!r} is not of the form 'module:function'")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def resolve_run_fn(ref: RunFnRef | None) -> RunFn:
    """The callable behind ``ref`` (a callable, ``"module:function"`` or ``None``)."""
    if ref is None:
        ref = DEFAULT_RUN_FN
    return _import_ref(ref) if isinstance(ref, str) else ref


def error_row(spec: RunSpec, message: str, wall_s: float | None = None) -> dict[str, Any]:
    """A ``status = error`` result row for ``spec`` (identity and scenario filled)."""
    result = RunResult(
        **scenario_columns(spec),
        status="error",
        error=message,
        end_reason="error",
        wall_s=wall_s,
    )
    return result.model_dump()


def is_failure(row: dict[str, Any]) -> bool:
    """A run whose trace ``traces: failures`` keeps: error, collision, or no safe stop."""
    return row.get("status") != "ok" or bool(row.get("collision")) or not row.get("safe_stop")


_RUN_LOCK = threading.Lock()


def execute_run(
    spec: RunSpec,
    scenario_index: int,
    traces: TracePolicy,
    run_fn: RunFnRef | None,
    time_limit_s: float | None,
) -> RunRecord:
    """Run one spec and build its row; never raises for a failing run.

    ``run_fn(spec, trace=...)`` returns an object with ``result`` (a
    ``RunResult``) and ``trace`` (a DataFrame or ``None``), like
    ``espp_traffic.runner.run_one``. An exception becomes an error row; so does
    a run slower than ``time_limit_s`` wall-clock seconds. The trace is asked
    for unless ``traces == "none"`` and returned only when the policy keeps it.
    """
    with _RUN_LOCK:  # one simulation per process, even on a multi-threaded Dask worker
        t0 = time.perf_counter()
        trace = None
        events = None
        try:
            fn = resolve_run_fn(run_fn)
            out = fn(spec, trace=traces != "none")
            result = out.result if hasattr(out, "result") else out
            if not isinstance(result, RunResult):
                result = RunResult.model_validate(result)
            row = result.model_dump()
            trace = getattr(out, "trace", None)
            events = getattr(out, "events", None)
        except Exception as exc:
            row = error_row(spec, f"{type(exc).__name__}: {exc}")
        wall = time.perf_counter() - t0
    if row.get("wall_s") is None:
        row["wall_s"] = wall
    if time_limit_s is not None and wall > time_limit_s:
        row = error_row(
            spec, f"run exceeded the time limit of {time_limit_s:g} s (took {wall:.1f} s)", wall
        )
        trace = None
        events = None
    row["scenario_index"] = scenario_index
    keep = traces == "all" or (traces == "failures" and is_failure(row))
    return RunRecord(row=row, trace=trace if keep else None, events=events)


# --------------------------------------------------------------------------- local pool


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def kernel_cache_env(environ: dict[str, str] | None = None) -> dict[str, str]:
    """``{"NUMBA_CACHE_DIR": folder}`` for the workers, or ``{}`` when numba's own place does.

    numba caches a compiled kernel in ``__pycache__`` beside its source; when that is
    read-only (a system-wide install) it falls back to a user-wide folder that may
    not be writable either (no home in a container), and then every worker compiles
    every kernel again at start-up. So when ``NUMBA_CACHE_DIR`` is not set (in
    ``environ``, default ``os.environ``) and the package folder is read-only, the
    workers are given ``$XDG_CACHE_HOME/espp-traffic-numba`` (default
    ``~/.cache/...``), or ``<temp dir>/espp-traffic-numba-<uid>`` when that cannot be
    made: one folder that all of them share, so a kernel compiled by one is loaded
    by the others and by the next batch. A Dask worker applies the same rule to
    itself (:func:`apply_kernel_cache_env`, :mod:`espp_traffic.batch.dask_worker`).
    """
    env = os.environ if environ is None else environ
    if env.get("NUMBA_CACHE_DIR"):
        return {}
    package = Path(__file__).resolve().parents[1]
    pycache = package / "__pycache__"
    if os.access(pycache if pycache.is_dir() else package, os.W_OK):
        return {}
    candidates = [Path(tempfile.gettempdir()) / f"{KERNEL_CACHE_NAME}-{os.getuid()}"]
    try:
        base = env.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        candidates.insert(0, Path(base) / KERNEL_CACHE_NAME)
    except RuntimeError:  # no home directory to be found
        pass
    for folder in candidates:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK):
            return {"NUMBA_CACHE_DIR": str(folder)}
    return {}


def apply_kernel_cache_env() -> dict[str, str]:
    """:func:`kernel_cache_env` set in this process's own environment; what was set.

    For a process whose environment the batch did not make (a Dask worker); numba's
    configuration is re-read when numba is already imported, so kernels decorated
    from now on cache in that folder.
    """
    env = kernel_cache_env()
    if env:
        os.environ.update(env)
        if "numba" in sys.modules:
            from numba.core import config

            config.reload_config()
    return env


def code_registered() -> list[tuple[str, str, str, bytes]]:
    """What this process registered in code, pickled for the workers.

    ``(registry module, attribute, name, cloudpickle of the factory)`` for every
    entry of the planner and cut-in registries that :meth:`Registry.register` added
    (a registry module not imported here has none).

    Raises
    ------
    ValueError
        If a factory cannot be pickled, naming it.
    """
    import cloudpickle

    out = []
    for module, attr in _CODE_REGISTRIES:
        mod = sys.modules.get(module)
        if mod is None:
            continue
        registry = getattr(mod, attr)
        for name, factory in registry.registered_in_code().items():
            try:
                blob = cloudpickle.dumps(factory)
            except Exception as exc:
                raise ValueError(
                    f"{registry.field}: the {registry.kind} {name!r} registered in code "
                    f"cannot be sent to the worker processes ({exc}); register it from a "
                    "module the workers can import"
                ) from None
            out.append((module, attr, name, blob))
    return out


def _register_in_worker(registered: list[tuple[str, str, str, bytes]]) -> None:
    import cloudpickle

    for module, attr, name, blob in registered:
        registry: Any = getattr(importlib.import_module(module), attr)
        registry.register(name, cloudpickle.loads(blob), replace=True)


@contextlib.contextmanager
def _without_main() -> Any:
    """Start processes with the ``spawn`` method without their re-running ``__main__``.

    ``spawn`` re-imports the parent's main script in each child (the reason for
    the ``__main__`` guard); while a worker starts, ``sys.modules["__main__"]`` is
    an empty module, so the child is told of no main script to run.
    """
    with _START_LOCK:
        main = sys.modules.get("__main__")
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            yield
        finally:
            if main is not None:
                sys.modules["__main__"] = main


def _worker_main(
    conn: multiprocessing.connection.Connection,
    run_fn: RunFnRef | bytes | None,
    registered: list[tuple[str, str, str, bytes]] | None = None,
) -> None:
    """A worker process: register what the parent registered in code, then receive
    ``(index, spec, traces, limit)`` and send a RunRecord."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    try:
        _register_in_worker(registered or [])
        if isinstance(run_fn, bytes):
            import cloudpickle

            run_fn = cloudpickle.loads(run_fn)
    except Exception as exc:  # the parent reports the worker's death before any run
        # a text exit code: multiprocessing writes it to stderr, the exit code is 1
        raise SystemExit(
            f"espp-traffic worker: could not load what the batch registered in code: {exc}"
        ) from None
    assert not isinstance(run_fn, bytes)
    with contextlib.suppress(Exception):  # a failure is reported per run by execute_run
        resolve_run_fn(run_fn)  # import the runner once, before the first run
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the supervisor is gone
            return
        if msg is None:
            return
        index, spec, traces, limit = msg
        try:
            conn.send(_STARTED)
            record = execute_run(spec, index, traces, run_fn, limit)
            conn.send(record)
        except (BrokenPipeError, OSError):
            return


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "the worker process stopped answering during this run"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the worker process was killed by {name} during this run"
    return f"the worker process exited with code {code} during this run"


class _Slot:
    """One worker process of the local pool and the run it holds."""

    def __init__(
        self,
        ctx: Any,
        run_fn: RunFnRef | bytes | None,
        registered: list[tuple[str, str, str, bytes]],
        env: dict[str, str] | None = None,
    ) -> None:
        self._ctx = ctx
        self._run_fn = run_fn
        self._registered = registered
        self._env = {**_SINGLE_THREAD_ENV, **(env or {})}
        self.proc: Any = None
        self.conn: Any = None
        self.task: tuple[int, RunSpec] | None = None
        self.started = 0.0
        self.running = False  # the worker has begun the run (and its clock has started)

    def _start(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        self.proc = self._ctx.Process(
            target=_worker_main,
            args=(child, self._run_fn, self._registered),
            daemon=True,
            name="espp-worker",
        )
        # the child inherits the environment at start; a value the user set is kept
        added = {k: v for k, v in self._env.items() if k not in os.environ}
        os.environ.update(added)
        try:
            with _without_main():
                self.proc.start()
        finally:
            for k in added:
                os.environ.pop(k, None)
        child.close()
        self.conn = parent

    def assign(self, task: tuple[int, RunSpec], traces: str, limit: float | None) -> None:
        if self.proc is None:
            self._start()
        self.task = task
        self.started = time.monotonic()
        self.running = False
        self.conn.send((task[0], task[1], traces, limit))

    def discard(self) -> None:
        """Kill the process (if any) and forget it; the next ``assign`` starts a new one."""
        if self.proc is not None:
            if self.proc.is_alive():
                self.proc.kill()
            self.proc.join(timeout=5)
            self.conn.close()
        self.proc = self.conn = None
        self.task = None
        self.running = False

    def shutdown(self) -> None:
        if self.proc is None:
            return
        with contextlib.suppress(BrokenPipeError, OSError):
            self.conn.send(None)
        self.proc.join(timeout=3)
        self.discard()


class _Pending:
    """The runs still to submit: a stream, and the runs handed back (tried first)."""

    def __init__(self, runs: Iterator[tuple[int, RunSpec]]) -> None:
        self._runs = runs
        self._back: deque[tuple[int, RunSpec]] = deque()
        self._next: tuple[int, RunSpec] | None = None

    def __bool__(self) -> bool:
        if self._back or self._next is not None:
            return True
        self._next = next(self._runs, None)
        return self._next is not None

    def pop(self) -> tuple[int, RunSpec]:
        if self._back:
            return self._back.popleft()
        task = self._next if self._next is not None else next(self._runs, None)
        self._next = None
        if task is None:
            raise IndexError("no run left to submit")
        return task

    def push_back(self, task: tuple[int, RunSpec]) -> None:
        self._back.appendleft(task)


def _run_local(
    todo: Iterator[tuple[int, RunSpec]],
    n_todo: int,
    n_workers: int,
    spec: BatchSpec,
    run_fn: RunFnRef | None,
    on_record: Callable[[RunRecord], None],
    should_stop: Callable[[], bool] | None,
) -> bool:
    ctx = multiprocessing.get_context("spawn")
    pending = _Pending(todo)
    registered = code_registered()
    sent_fn: RunFnRef | bytes | None = run_fn
    if run_fn is not None and not isinstance(run_fn, str):
        import cloudpickle

        sent_fn = cloudpickle.dumps(run_fn)  # by value when it lives in the main script
    env = kernel_cache_env()  # one kernel cache that every worker can write and read
    slots = [_Slot(ctx, sent_fn, registered, env) for _ in range(min(n_workers, n_todo))]
    limit = spec.time_limit_s
    stopped = False
    lost_before_start = 0  # consecutive runs whose worker died before beginning them
    try:
        while True:
            for slot in slots:
                if slot.task is None and pending and not stopped:
                    if should_stop is not None and should_stop():
                        stopped = True
                        break
                    slot.assign(pending.pop(), spec.traces, limit)
            busy = [s for s in slots if s.task is not None]
            tasks = [s.task for s in busy if s.task is not None]
            if not busy:
                return stopped
            timeout = 1.0
            running = [s for s in busy if s.running]
            if limit is not None and running:
                now = time.monotonic()
                first = min(s.started + limit + _KILL_GRACE_S - now for s in running)
                timeout = min(max(0.01, first), 1.0)
            waitables = [s.conn for s in busy] + [s.proc.sentinel for s in busy]
            multiprocessing.connection.wait(waitables, timeout=timeout)
            for slot, task in zip(busy, tasks, strict=True):
                was_running = slot.running
                record = _collect(slot, task, limit)
                if slot.running and not was_running:
                    lost_before_start = 0
                if isinstance(record, _NotStarted):
                    # the worker died before the run began: not the run's fault
                    pending.push_back(task)
                    lost_before_start += 1
                    if lost_before_start >= _MAX_LOST_BEFORE_START:
                        raise RuntimeError(
                            f"workers: {lost_before_start} worker processes in a row died "
                            f"before starting a run ({record.reason}); see their stderr."
                        )
                elif record is not None:
                    lost_before_start = 0
                    on_record(record)
    finally:
        for slot in slots:
            slot.shutdown()


@dataclass(frozen=True, slots=True)
class _NotStarted:
    """A worker died before it began its run (start-up failure, or killed while idle)."""

    reason: str


def _collect(
    slot: _Slot, task: tuple[int, RunSpec], limit: float | None
) -> RunRecord | _NotStarted | None:
    """The slot's finished run; an error record if its worker died during the run or
    overran the limit; ``_NotStarted`` if it died before the run began; else None."""
    index, spec = task
    reason = None
    while reason is None and slot.conn.poll():
        try:
            msg = slot.conn.recv()
        except (EOFError, OSError):
            slot.proc.join(timeout=2)
            reason = _describe_exit(slot.proc.exitcode)
            break
        if msg == _STARTED:
            slot.started, slot.running = time.monotonic(), True
            continue
        slot.task, slot.running = None, False
        return msg
    if reason is None and not slot.proc.is_alive():
        slot.proc.join(timeout=2)
        reason = _describe_exit(slot.proc.exitcode)
    if (
        reason is None
        and slot.running
        and limit is not None
        and time.monotonic() - slot.started > limit + _KILL_GRACE_S
    ):
        reason = f"run exceeded the time limit of {limit:g} s; its worker process was stopped"
    if reason is None:
        return None
    if not slot.running:
        slot.discard()
        return _NotStarted(reason.replace(" during this run", ""))
    wall = time.monotonic() - slot.started
    slot.discard()
    row = error_row(spec, reason, wall)
    row["scenario_index"] = index
    return RunRecord(row=row)


# --------------------------------------------------------------------------- Dask


#: a Dask task's target duration in seconds: runs are grouped so that a task takes about
#: this long. A task costs its worker some milliseconds of idle time (the round trip to
#: the scheduler and the client; measured by ``benchmarks/bench_scale.py --dask`` on 2
#: shared cores: 4 ms a task with harness runs at a load average of 4, 23 ms at 10), so
#: a run of a millisecond alone in a task is mostly overhead; at 2 s that cost is about
#: 1 % of the task, and a stop waits for at most two tasks a worker (the batch's end does
#: not: the tasks shrink as it ends, see ``_ChunkSizer``)
DASK_TASK_S = 2.0
#: at most this many runs in one Dask task: bounds a task's payload and result, and the
#: runs the client holds (the window of tasks times this)
DASK_MAX_CHUNK = 64


def execute_runs(
    runs: list[tuple[int, RunSpec]],
    traces: TracePolicy,
    run_fn: RunFnRef | None,
    time_limit_s: float | None,
) -> list[RunRecord]:
    """:func:`execute_run` for each ``(scenario_index, RunSpec)`` in turn: one Dask task."""
    return [execute_run(rs, index, traces, run_fn, time_limit_s) for index, rs in runs]


class _ChunkSizer:
    """How many runs the next Dask task gets.

    ``task_s / mean run time`` so a task takes about ``task_s`` (the mean of the
    runs finished so far; one run per task until a first run has finished, since
    nothing is known of their length), at most ``max_chunk``, and, when the number
    of runs left to submit is known, at most ``ceil(left / (2 * slots))``: the tasks
    shrink as the batch ends (guided self-scheduling), so the last tasks are short
    and the workers finish close together.
    """

    def __init__(self, slots: int, left: int | None, task_s: float, max_chunk: int) -> None:
        if task_s <= 0:
            raise ValueError(f"task_s: must be positive, got {task_s}")
        if max_chunk < 1:
            raise ValueError(f"max_chunk: must be at least 1, got {max_chunk}")
        self.slots = max(1, slots)
        self.left = left
        self.task_s = task_s
        self.max_chunk = max_chunk
        self._runs = 0
        self._run_s = 0.0

    def finished(self, row: dict[str, Any]) -> None:
        wall = row.get("wall_s")
        if wall is not None and math.isfinite(wall) and wall >= 0:
            self._runs += 1
            self._run_s += float(wall)

    def submitted(self, n: int) -> None:
        if self.left is not None:
            self.left = max(0, self.left - n)

    def size(self) -> int:
        if not self._runs:
            return 1
        mean = self._run_s / self._runs
        size = self.max_chunk if mean <= 0 else min(self.max_chunk, int(self.task_s / mean))
        if self.left is not None:
            size = min(size, -(-self.left // (2 * self.slots)))
        return max(1, size)


def _run_dask(
    todo: Iterator[tuple[int, RunSpec]],
    address: str,
    spec: BatchSpec,
    run_fn: RunFnRef | None,
    on_record: Callable[[RunRecord], None],
    should_stop: Callable[[], bool] | None,
    *,
    n_todo: int | None = None,
    task_s: float = DASK_TASK_S,
    max_chunk: int = DASK_MAX_CHUNK,
) -> bool:
    """Run ``todo`` on the Dask cluster at ``address``; true when ``should_stop`` ended it.

    Runs go in tasks of :func:`execute_runs` sized by :class:`_ChunkSizer`; at most
    ``3 x`` the cluster's threads tasks are in flight, so the client holds at most
    that many times ``max_chunk`` runs, whatever the batch's size. Results are
    gathered with the futures (``as_completed(with_results=True)``) and handled a
    batch of finished tasks at a time. A task that failed as a whole (a worker
    died: ``KilledWorker``) is tried again one run per task, so only the run that
    fails on its own becomes an error row, never the runs it shared a task with.
    """
    from distributed import Client, as_completed

    pending = _Pending(todo)  # built as submitted: O(window) runs are held
    alone: deque[tuple[int, RunSpec]] = deque()  # runs of a failed task, one per task now
    stopped = False
    from espp_traffic.batch.dask_worker import KernelCachePlugin

    with Client(address, set_as_default=False) as client:
        client.register_plugin(
            KernelCachePlugin(apply_kernel_cache_env)
        )  # the workers' one kernel cache
        slots = max(1, sum(client.nthreads().values()))
        # the workers hold about one task a thread more than they run (the scheduler's
        # worker-saturation); the window's third share waits on the scheduler, which
        # hands a worker its next task as it frees up, without waiting for this client
        window = 3 * slots
        sizer = _ChunkSizer(slots, n_todo, task_s, max_chunk)
        owners: dict[str, list[tuple[int, RunSpec]]] = {}

        def submit() -> Any:
            if alone:
                chunk = [alone.popleft()]
            else:
                size = sizer.size()
                chunk = [pending.pop()]
                while len(chunk) < size and pending:
                    chunk.append(pending.pop())
                sizer.submitted(len(chunk))
            first_id = chunk[0][1].run_id
            fut = client.submit(
                execute_runs,
                chunk,
                spec.traces,
                run_fn,
                spec.time_limit_s,
                key=f"espp-runs-{first_id}-{len(chunk)}-{uuid.uuid4().hex[:12]}",
                pure=False,
            )
            owners[fut.key] = chunk
            return fut

        def more() -> bool:
            """Whether another task may be submitted (polls ``should_stop`` once); the
            runs of a failed task were submitted before any stop and are always tried."""
            nonlocal stopped
            if alone:
                return True
            if stopped or not pending:
                return False
            if should_stop is not None and should_stop():
                stopped = True
                return False
            return True

        first: list[Any] = []
        while len(first) < window and more():
            first.append(submit())
        queue = as_completed(first, loop=client.loop, with_results=True, raise_errors=False)
        in_flight = len(first)
        for batch in queue.batches():
            for fut, result in batch:
                chunk = owners.pop(fut.key)
                in_flight -= 1
                failed = fut.status != "finished"
                fut.release()
                if failed and len(chunk) > 1:
                    alone.extend(chunk)  # which run failed is not known: each alone
                    continue
                if failed:
                    exc = result[1] if isinstance(result, tuple) else result
                    index, rs = chunk[0]
                    row = error_row(rs, f"the Dask task failed: {type(exc).__name__}: {exc}")
                    row["scenario_index"] = index
                    records = [RunRecord(row=row)]
                else:
                    records = result
                for record in records:
                    sizer.finished(record.row)
                    on_record(record)
            while in_flight < window and more():
                queue.add(submit())
                in_flight += 1
    return stopped


# --------------------------------------------------------------------------- the batch


def run_batch(
    spec: BatchSpec | str | Path,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[Progress], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    run_fn: RunFnRef | None = None,
    runs: RunSource | None = None,
) -> BatchOutcome:
    """Run every run of ``spec`` not yet in ``out_dir/runs.csv``.

    Parameters
    ----------
    spec
        A :class:`BatchSpec`, or a spec file / preset name for :func:`load_spec`.
    out_dir
        The results folder (created; resumed when it holds this spec's runs).
    workers
        Local worker processes (default: the usable cores); ignored with
        ``scheduler``.
    scheduler
        A Dask scheduler address (``tcp://host:port``): run on that cluster.
    progress
        Called with a :class:`Progress` after each finished run.
    should_stop
        Polled before each run is submitted; once true, nothing more is
        submitted and the runs in flight finish.
    run_fn
        ``run_fn(spec, *, trace) -> RunOutput`` (or ``"module:function"``);
        default ``espp_traffic.runner.run_one``. It must be importable by the
        worker processes (a module-level function).
    runs
        The runs to do instead of ``BatchRuns(spec)``: an object with its ``len``,
        ``index_of`` and ``iter_missing`` (a search's runs so far,
        :class:`espp_traffic.batch.search.SearchRuns`). A spec with a ``search``
        section needs it: its runs are chosen round by round.

    Returns
    -------
    BatchOutcome
    """
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.sink import RunsWriter, append_events, open_results_dir, write_trace
    from espp_traffic.batch.store import count_done

    if not isinstance(spec, BatchSpec):
        spec = load_spec(spec)
    if workers is not None and workers < 1:
        raise ValueError(f"workers: must be at least 1, got {workers}")
    if spec.search is not None and runs is None:
        raise ValueError(
            "search: a spec with a search section runs in rounds; use espp-traffic search "
            "(espp_traffic.batch.search.run_search)"
        )
    out = Path(out_dir)
    if runs is None:
        runs = BatchRuns(spec)  # built on demand, never held whole
    existing = open_results_dir(out, spec, len(runs))
    skipped = count_done(runs, existing)  # the run index's mask, not every id
    n_todo = len(runs) - skipped
    todo = runs.iter_missing(existing)
    if run_fn is None:
        run_fn = DEFAULT_RUN_FN  # read at call time; the workers import it themselves
    done = failed = 0
    t0 = time.monotonic()

    with RunsWriter(out) as writer:

        def on_record(record: RunRecord) -> None:
            nonlocal done, failed
            if record.trace is not None:
                write_trace(out, record.row["run_id"], record.trace)
            if record.events:
                append_events(out, record.row, record.events)
            writer.append(record.row)
            done += 1
            failed += record.row.get("status") != "ok"
            if progress is not None:
                minutes = max(time.monotonic() - t0, 1e-9) / 60.0
                rate = done / minutes
                remaining = n_todo - done
                progress(
                    Progress(
                        done=skipped + done,
                        failed=failed,
                        total=len(runs),
                        skipped=skipped,
                        rate_per_min=rate,
                        eta_s=60.0 * remaining / rate if rate > 0 else None,
                    )
                )

        stopped = False
        if n_todo:
            if scheduler:
                stopped = _run_dask(
                    todo, scheduler, spec, run_fn, on_record, should_stop, n_todo=n_todo
                )
            else:
                n = workers if workers is not None else default_workers()
                stopped = _run_local(todo, n_todo, n, spec, run_fn, on_record, should_stop)
    return BatchOutcome(
        done=done, failed=failed, skipped=skipped, total=len(runs), out_dir=out, stopped=stopped
    )
