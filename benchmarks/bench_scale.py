"""Scale: expansion, resume scan, statistics, run lookup and dashboard at 10,000 to 1,000,000
runs.

The batch is the traffic study's spec (``examples/traffic-study.yaml``: Latin
hypercube over seven parameters, four planners and two reference drivers) with
``sampling.n`` set to the run count over the six. The rows are synthesised from the
committed study's ``docs/results/traffic-study/runs.csv``: synthetic scenario ``i``
takes the rows of committed scenario ``i mod 1000`` with its own run id and scenario
index, written to ``runs.csv`` in the committed file's format; its columnar store
(``runs.store/``) is then built from it (case ``store_build``), as a batch's writer
builds it while the runs arrive. Every case runs in a fresh subprocess, which reports
its wall time and its peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``);
"peak" is that peak, "above base" the peak less the memory held before the
clock started (the interpreter, the imports and, for statistics, the input
rows).

Cases
    * ``expand``: ``BatchRuns(spec)`` and every ``(scenario_index, RunSpec)``
      built in order (what a fresh batch submits), none kept.
    * ``store_build``: :func:`espp_traffic.batch.store.sync_store` on a folder with
      no store (every line of ``runs.csv`` checked and typed once, as resume checks
      it, into Parquet and the run index): the one-off cost of a folder written
      before the store; a batch pays it a few thousand rows at a time as it writes.
    * ``resume``: a folder holding every run, ``runs.csv`` touched first (its
      modification time no longer the store's, as after a kill: the store's byte
      ranges are read again and their CRC-32 compared): ``open_results_dir`` (the
      run ids already there, from the run index) and ``BatchRuns.iter_missing``
      (nothing left to run).
    * ``stats``: ``RunningStatistics`` fed the rows 50,000 at a time, then both
      tables; the rows are in memory before the clock (a typed frame as
      ``read_runs`` gives it). ``stats_before`` is the same with the
      whole-frame computation this replaced (``--before REV``: the
      ``stats.py`` of that git revision).
    * ``write_statistics``: the whole command on the folder (the chunked reader
      over the store included).
    * ``lookup``: a run's stored row by id (``sink.find_row``: the run index, then the
      line at its byte offset) for a known and an unknown id, best of 20 after one
      warm-up, with ``BatchRuns.by_id``'s own lookup.
    * ``dashboard``: ``dashboards.build.build_dashboard`` on the folder (time, peak
      memory, page size), with its tables as a batch leaves them (``summary.csv`` and
      ``comparison.csv``: written by the ``write_statistics`` case before it, or
      untimed when that case is not run).

Usage: ``.venv/bin/python benchmarks/bench_scale.py [--sizes 10000,100000,1000000]
[--cases ...] [--before c711532] [--dask]`` writes ``benchmarks/results/scale.json``
and ``scale.md``; a case not run this time (``stats_before`` without ``--before``) keeps
its figures from the previous report, marked so. ``--dask`` (``--cases ''`` for it
alone) runs the Dask batches of :func:`dask_case` into ``scale-dask.json``;
``scale.md``'s Dask section and its Dask verdicts are rendered from that file whenever
the tables are written.
"""

from __future__ import annotations

import argparse
import csv
import gc
import importlib.util
import itertools
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
STUDY = ROOT / "docs" / "results" / "traffic-study"
CASES = (
    "expand",
    "store_build",
    "resume",
    "stats",
    "stats_before",
    "write_statistics",
    "lookup",
    "dashboard",
)
#: the cases that need the synthetic folder on disk
READERS = {"store_build", "resume", "write_statistics", "lookup", "dashboard"}
#: the issue's targets at 1,000,000 runs: (seconds, MB); expansion + resume share theirs
TARGETS = {
    "expand + resume": (10.0, 500.0),
    "stats": (20.0, 1000.0),
    "lookup": (0.050, None),
}


def _spec(n_runs: int) -> Any:
    from espp_traffic.batch import load_spec
    from espp_traffic.batch.spec import run_planners

    spec = load_spec("traffic-study")
    data = json.loads(spec.model_dump_json())
    data["sampling"] = {"method": "lhs", "n": n_runs // len(run_planners(spec))}
    return type(spec).model_validate(data)


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3  # kB on Linux


def synthesise(out: Path, n_runs: int) -> None:
    """A results folder for the scaled spec holding ``n_runs`` rows (see the docstring),
    without its store (case ``store_build`` builds it)."""
    from espp_traffic.batch.sink import RUNS_CSV, column_types, open_results_dir, runs_columns
    from espp_traffic.batch.spec import run_planners

    spec = _spec(n_runs)
    open_results_dir(out, spec, n_runs)
    header = runs_columns()
    types_ = column_types()
    with (STUDY / RUNS_CSV).open(newline="", encoding="utf-8") as fh:
        # a column written later than the study takes its default, as the reader fills it
        source = [
            [row.get(c, types_[c].default or "") for c in header] for row in csv.DictReader(fh)
        ]
    by_scenario: dict[int, list[list[str]]] = {}
    ix, rid = header.index("scenario_index"), header.index("run_id")
    for row in source:
        by_scenario.setdefault(int(row[ix]), []).append(row)
    base = sorted(by_scenario)
    with (out / RUNS_CSV).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")  # as the batch's writer ends its lines
        w.writerow(header)
        for i in range(n_runs // len(run_planners(spec))):
            for row in by_scenario[base[i % len(base)]]:
                row = list(row)
                row[ix] = str(i)
                row[rid] = f"s{i:05d}-{row[header.index('planner')]}"
                w.writerow(row)


def _frame(n_runs: int) -> Any:
    """The typed rows of ``n_runs`` runs in memory, tiled from the committed study."""
    import numpy as np

    from espp_traffic.batch.sink import read_runs
    from espp_traffic.batch.stats import _with_planner_param_columns

    base = _with_planner_param_columns(read_runs(STUDY))
    rows = np.arange(n_runs)
    frame = base.take(rows % len(base)).reset_index(drop=True)  # one copy, no larger transient
    per = len(base) // base["planner"].nunique()
    block = rows // len(base)
    frame["scenario_index"] = frame["scenario_index"].to_numpy() + block * per
    pairs = zip(frame["scenario_index"], frame["planner"], strict=True)
    frame["run_id"] = [f"s{i:05d}-{p}" for i, p in pairs]
    return frame


def _load_module(path: Path, name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def case(name: str, n_runs: int, folder: Path | None, before: Path | None) -> dict[str, Any]:
    """Run one case in this process and return its figures."""
    from espp_traffic.batch.sampling import BatchRuns

    spec = _spec(n_runs)
    total = len(BatchRuns(spec))  # n_runs rounded down to whole scenarios
    extra: dict[str, Any] = {"runs": total}
    if name == "expand":
        base = _rss_mb()
        t0 = time.perf_counter()
        count = sum(1 for _ in BatchRuns(spec))
        seconds = time.perf_counter() - t0
        assert count == total
    elif name == "store_build":
        from espp_traffic.batch.store import sync_store

        assert folder is not None
        base = _rss_mb()
        t0 = time.perf_counter()
        state = sync_store(folder)
        seconds = time.perf_counter() - t0
        assert state is not None and state.rows == total
        extra["parts"] = len(state.parts)
        extra["store_mb"] = sum(p.stat().st_size for p in (folder / "runs.store").iterdir()) / 1e6
        extra["csv_mb"] = (folder / "runs.csv").stat().st_size / 1e6
    elif name == "resume":
        from espp_traffic.batch.sink import open_results_dir

        assert folder is not None
        os.utime(folder / "runs.csv")  # as after a kill: the store is checked against the file
        base = _rss_mb()
        t0 = time.perf_counter()
        existing = open_results_dir(folder, spec, n_runs)
        left = sum(1 for _ in BatchRuns(spec).iter_missing(existing))
        seconds = time.perf_counter() - t0
        assert left == 0 and len(existing) == total
        extra["done_type"] = type(existing).__name__
    elif name in ("stats", "stats_before"):
        import numpy as np

        frame = _frame(n_runs)
        manifest = json.loads((STUDY / "manifest.json").read_text(encoding="utf-8"))
        manifest["spec"] = json.loads(spec.model_dump_json())
        gc.collect()
        base = _rss_mb()
        t0 = time.perf_counter()
        if name == "stats":
            from espp_traffic.batch import stats

            bins = stats._bins_from_manifest(manifest)
            running = stats.RunningStatistics(manifest["planners"], bins)
            for start in range(0, len(frame), stats.CHUNK_ROWS):
                running.add(frame.iloc[start : start + stats.CHUNK_ROWS])
            summary, comparison = running.summary(), running.comparison()
        else:
            assert before is not None
            old = _load_module(before, "stats_before")
            bins = old._bins_from_manifest(manifest)
            summary = old.summarize(frame, manifest["planners"], bins)
            comparison = old.compare(frame, manifest["planners"])
        seconds = time.perf_counter() - t0
        extra["summary_rows"] = len(summary)
        extra["n_pairs"] = int(np.asarray(comparison["n_pairs"]).max())
    elif name == "write_statistics":
        from espp_traffic.batch.stats import write_statistics

        assert folder is not None
        base = _rss_mb()
        t0 = time.perf_counter()
        write_statistics(folder)
        seconds = time.perf_counter() - t0
    elif name == "lookup":
        from espp_traffic.batch.sink import find_row

        assert folder is not None
        base = _rss_mb()
        t0 = time.perf_counter()
        runs = BatchRuns(spec)
        setup = time.perf_counter() - t0
        known = f"s{runs.n_scenarios - 1:05d}-espp_apf"
        unknown = f"s{runs.n_scenarios:05d}-espp_apf"
        times = {}
        for rid in (known, unknown):
            best = best_ids = math.inf
            found = find_row(folder, rid)  # warm-up
            for _ in range(20):
                t = time.perf_counter()
                found = find_row(folder, rid)
                best = min(best, time.perf_counter() - t)
                t = time.perf_counter()
                _ = rid in runs.by_id and runs.by_id[rid]
                best_ids = min(best_ids, time.perf_counter() - t)
            key = "known" if found is not None else "unknown"
            times[key], times[f"{key}_by_id"] = best, best_ids
        assert set(times) == {"known", "unknown", "known_by_id", "unknown_by_id"}
        seconds = max(times["known"], times["unknown"])
        extra |= {"setup_s": setup} | {f"{k}_s": v for k, v in times.items()}
    elif name == "dashboard":
        from dashboards.build import build_dashboard

        assert folder is not None
        page = Path(tempfile.mkdtemp(prefix="bench-scale-page-")) / "dashboard.html"
        base = _rss_mb()
        t0 = time.perf_counter()
        build_dashboard(folder, page)
        seconds = time.perf_counter() - t0
        extra["page_mb"] = page.stat().st_size / 1e6
        shutil.rmtree(page.parent, ignore_errors=True)
    else:
        raise ValueError(f"case: unknown case {name!r}; one of {', '.join(CASES)}")
    peak = _peak_mb()
    return {"seconds": seconds, "peak_mb": peak, "above_base_mb": peak - base} | extra


def _subprocess(name: str, n_runs: int, folder: Path | None, before: Path | None) -> dict:
    cmd = [sys.executable, __file__, "--case", name, "--n", str(n_runs)]
    if folder is not None:
        cmd += ["--folder", str(folder)]
    if before is not None:
        cmd += ["--before-file", str(before)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{name} at {n_runs}: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _exponent(points: dict[int, float]) -> float | None:
    """The slope of log(cost) against log(n) between the smallest and the largest n."""
    ns = sorted(n for n, v in points.items() if v and v > 0)
    if len(ns) < 2:
        return None
    return math.log(points[ns[-1]] / points[ns[0]]) / math.log(ns[-1] / ns[0])


#: the Dask case: a LocalCluster of this many worker processes, one thread each
DASK_WORKERS = 4
#: runs in each Dask batch
DASK_RUNS = 2000
DASK_JSON = RESULTS / "scale-dask.json"


def trivial_run(spec: Any, *, trace: bool = False) -> Any:
    """A run that returns at once (its row: the run's identity and scenario), so a batch
    of them measures the executor and the scheduler alone. Imported by the workers as
    ``bench_scale:trivial_run`` (this folder is on their path)."""
    from espp_traffic.schema import RunResult, scenario_columns

    return RunResult(**scenario_columns(spec), end_reason="standstill")


def _dask_spec(n_runs: int) -> Any:
    from espp_traffic.batch import BatchSpec

    return BatchSpec(
        name="bench-scale-dask",
        planners=["cpf_cs", "apf_fb", "apf_no_lr", "espp_apf"],
        sampling={"method": "sobol", "n": n_runs // 4},
        scenario={
            "backend": "harness",
            "ego_speed_mps": {"dist": "uniform", "low": 20.0, "high": 35.0},
            "mu": {"dist": "uniform", "low": 0.45, "high": 0.8},
        },
        traces="none",
    )


class _TimedRuns:
    """A batch's runs (``BatchRuns``) that time the client's building of each run and
    note when the last run was taken for submission (the start of the batch's tail)."""

    def __init__(self, runs: Any) -> None:
        self.runs = runs
        self.build_s = 0.0
        self.last_taken: float | None = None

    def __len__(self) -> int:
        return len(self.runs)

    def index_of(self, rid: str) -> int | None:
        return self.runs.index_of(rid)

    def iter_missing(self, done: Any) -> Any:
        it = self.runs.iter_missing(done)
        while True:
            t = time.perf_counter()
            run = next(it, None)
            now = time.perf_counter()
            self.build_s += now - t
            if run is None:
                return
            self.last_taken = now
            yield run


def _client_handling_s(out: Path, rows: list[dict[str, Any]]) -> float:
    """Seconds per run of what ``run_batch`` does with each finished run on the client
    (the sink's append of its row, and a ``Progress``), on these rows again."""
    from espp_traffic.batch.executor import Progress
    from espp_traffic.batch.sink import RunsWriter

    again = out / "again"
    again.mkdir()
    t0 = time.perf_counter()
    with RunsWriter(again) as writer:
        for k, row in enumerate(rows, 1):
            writer.append(row)
            Progress(done=k, failed=0, total=len(rows), skipped=0, rate_per_min=1.0, eta_s=0.0)
    return (time.perf_counter() - t0) / max(len(rows), 1)


def _payload(spec: Any, run_fn: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Pickled bytes per run of what a task carries (its runs and options) and returns
    (its records), for a one-run task and a full one, and the client's time to pickle
    a run's share of a full task."""
    import pickle

    from espp_traffic.batch.executor import DASK_MAX_CHUNK, RunRecord
    from espp_traffic.batch.sampling import BatchRuns

    runs = BatchRuns(spec)[:DASK_MAX_CHUNK]
    records = [RunRecord(row=row) for row in rows[:DASK_MAX_CHUNK]]
    one = len(pickle.dumps((runs[:1], spec.traces, run_fn, spec.time_limit_s), protocol=5))
    full = pickle.dumps((runs, spec.traces, run_fn, spec.time_limit_s), protocol=5)
    t0 = time.perf_counter()
    for _ in range(10):
        pickle.dumps((runs, spec.traces, run_fn, spec.time_limit_s), protocol=5)
    pickle_s = (time.perf_counter() - t0) / (10 * len(runs))
    return {
        "task_bytes_one_run": one,
        "task_bytes_per_run_full": len(full) / len(runs),
        "result_bytes_per_run": len(pickle.dumps(records[:1], protocol=5)),
        "result_bytes_per_run_full": len(pickle.dumps(records, protocol=5)) / len(records),
        "pickle_s_per_run": pickle_s,
        "full_task_runs": len(runs),
    }


def _dask_batch(address: str, client: Any, spec: Any, run_fn: str, runner: Any) -> dict:
    """One batch through ``runner`` (``run_batch``) on the cluster, and where its
    worker-time went. The worker-time ``workers x wall`` is split exactly into the
    runs' own time (the rows' ``wall_s``), the rest of each task (``execute_runs``
    around the runs, the results' pickling), and each worker's idle time before its
    first task (start: the client's connection, the first imports), between tasks
    (round trips the window did not hide), and after its last task (the tail: the
    window draining); from the scheduler's task stream (compute start and stop of
    every task)."""
    from distributed import get_task_stream

    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.sink import read_rows

    out = Path(tempfile.mkdtemp(prefix="bench-scale-dask-"))
    load_before = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    try:
        runs = _TimedRuns(BatchRuns(spec))
        stamps: list[float] = []
        with get_task_stream(client=client) as ts:
            t0, w0 = time.perf_counter(), time.time()
            outcome = runner(
                spec,
                out,
                scheduler=address,
                run_fn=run_fn,
                runs=runs,
                progress=lambda _: stamps.append(time.perf_counter()),
            )
            wall = time.perf_counter() - t0
            w1 = time.time()  # the workers' clock: the split uses it alone
        rows = read_rows(out)
        handling_s = _client_handling_s(out, rows)
        payload = _payload(spec, run_fn, rows)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    n = max(outcome.done, 1)
    sum_run = sum(float(r["wall_s"]) for r in rows)
    by_worker: dict[str, list[tuple[float, float]]] = {}
    sizes = []
    for rec in ts.data:
        for ss in rec["startstops"]:
            if ss["action"] == "compute":
                by_worker.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
        sizes.append(int(str(rec["key"]).split("-")[-2]) if "espp-runs-" in str(rec["key"]) else 1)
    compute = before = between = after = overlap = 0.0
    for spans in by_worker.values():
        spans.sort()
        compute += sum(b - a for a, b in spans)
        before += max(0.0, spans[0][0] - w0)
        between += sum(max(0.0, c - b) for (_, b), (c, _) in itertools.pairwise(spans))
        overlap += sum(max(0.0, b - c) for (_, b), (c, _) in itertools.pairwise(spans))
        after += max(0.0, w1 - spans[-1][1])
    # a worker that never got a task; a worker restarted after a death is a new address
    before += (w1 - w0) * (DASK_WORKERS - len(by_worker))
    ms = 1e3 / n
    return {
        "runs": outcome.done,
        "failed": outcome.failed,
        "tasks": len(ts.data),
        "runs_per_task_max": max(sizes, default=0),
        "load_before": load_before,
        "load_after": ", ".join(f"{x:.2f}" for x in os.getloadavg()),
        "wall_s": wall,
        "sum_run_s": sum_run,
        "overhead_per_run_ms": (wall * DASK_WORKERS - sum_run) * ms,
        "split_per_run_ms": {
            "in_task_outside_runs": (compute - sum_run) * ms,
            "idle_before_first_task": before * ms,
            "idle_between_tasks": between * ms,
            "idle_after_last_task": after * ms,
        },
        "steady_overhead_per_run_ms": (compute - sum_run + between) * ms,
        "workers_seen": len(by_worker),
        "overlap_per_run_ms": overlap * ms,  # compute spans of one worker that overlap
        "wall_by_workers_clock_s": w1 - w0,
        "first_result_s": stamps[0] - t0 if stamps else None,
        "tail_s": wall - (runs.last_taken - t0) if runs.last_taken is not None else None,
        "client_build_us_per_run": 1e6 * runs.build_s / n,
        "client_handling_us_per_run": 1e6 * handling_s,
        "payload": payload,
    }


def _executor_before(rev: str) -> Any:
    """``run_batch`` of ``espp_traffic/batch/executor.py`` at git revision ``rev``, as
    a module the workers import by name (its folder goes on ``sys.path`` before the
    cluster starts, and the workers inherit it)."""
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:espp_traffic/batch/executor.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    folder = Path(tempfile.mkdtemp(prefix="bench-scale-before-"))
    (folder / "executor_before.py").write_text(text, encoding="utf-8")
    sys.path.insert(0, str(folder))
    import executor_before  # type: ignore[import-not-found]

    return executor_before.run_batch


def dask_case(n_runs: int, *, harness: bool = True, before: str | None = None) -> dict:
    """Batches of ``n_runs`` on one LocalCluster of :data:`DASK_WORKERS` worker
    processes: the trivial run function on fresh workers (``trivial_cold``: their
    first imports count) and again (``trivial_warm``), with the executor of git
    revision ``before`` (``trivial_before``, fresh workers of their own), and the
    harness runs (``harness``). Overhead per run = (wall x workers - the runs' own
    time) / runs, split as :func:`_dask_batch` says."""
    from distributed import Client, LocalCluster

    from espp_traffic.batch import run_batch

    spec = _dask_spec(n_runs)
    out: dict[str, Any] = {}
    old = _executor_before(before) if before else None
    kwargs = {"n_workers": DASK_WORKERS, "threads_per_worker": 1, "processes": True}
    kwargs |= {"dashboard_address": None, "silence_logs": 40}
    if old is not None:
        with LocalCluster(**kwargs) as cluster, Client(cluster, set_as_default=False) as c:
            out["trivial_before"] = _dask_batch(
                cluster.scheduler_address, c, spec, "bench_scale:trivial_run", old
            )
    with LocalCluster(**kwargs) as cluster, Client(cluster, set_as_default=False) as c:
        for name in ("trivial_cold", "trivial_warm"):
            out[name] = _dask_batch(
                cluster.scheduler_address, c, spec, "bench_scale:trivial_run", run_batch
            )
            print(f"  {name}: {out[name]}", file=sys.stderr, flush=True)
        if harness:
            out["harness"] = _dask_batch(
                cluster.scheduler_address, c, spec, "espp_traffic.runner:run_one", run_batch
            )
    return out


def _fmt_s(x: float) -> str:
    if x < 1e-3:
        return f"{x * 1e6:.1f} us"
    return f"{x * 1e3:.2f} ms" if x < 0.1 else f"{x:.2f} s"


def _table(report: dict[str, Any]) -> str:
    sizes = report["sizes"]
    res = report["cases"]
    big = max(sizes)
    lines = [
        "# Scale",
        "",
        f"The traffic study's spec scaled to n runs (Latin hypercube, 4 planners and 2 "
        "reference drivers, n rounded down to whole scenarios); rows "
        f"synthesised from `docs/results/traffic-study/runs.csv`. {report['machine']}; load "
        f"average before {report['load_before']}, after {report['load_after']}. Written by "
        "`benchmarks/bench_scale.py` (each case a fresh subprocess; memory is its peak "
        "resident set, and the peak above what it held before the clock).",
        "",
        "| case | " + " | ".join(f"{n:,} runs" for n in sizes) + " | exponent | target at "
        f"{big:,} |",
        "|---|" + "---|" * (len(sizes) + 2),
    ]
    notes = report["notes"]
    for name in CASES:
        if name not in res:
            continue
        cells = []
        for n in sizes:
            r = res[name].get(str(n))
            text = (
                "—"
                if r is None
                else f"{_fmt_s(r['seconds'])}, {r['peak_mb']:.0f} MB (+{r['above_base_mb']:.0f})"
            )
            if r is not None and "page_mb" in r:
                text += f", page {r['page_mb']:.1f} MB"
            cells.append(text)
        exp = report["exponents"].get(name)
        label = f"{name} (previous report)" if name in report.get("carried", []) else name
        lines.append(
            f"| {label} | "
            + " | ".join(cells)
            + f" | {'—' if exp is None else f'{exp:.2f}'} | {notes.get(name, '')} |"
        )
    lines += [
        "",
        "## Targets at 1,000,000 runs",
        "",
        "| target | measured | met |",
        "|---|---|---|",
    ]
    for row in report["verdicts"]:
        lines.append(f"| {row['target']} | {row['measured']} | {row['met']} |")
    lines += ["", "## Not yet measured", ""]
    lines += [f"* {text}" for text in report["not_yet"]]
    lines += _dask_lines()
    return "\n".join(lines) + "\n"


def _dask_report() -> dict[str, Any] | None:
    """The Dask figures (``scale-dask.json``, written by ``--dask``), if any."""
    return json.loads(DASK_JSON.read_text(encoding="utf-8")) if DASK_JSON.exists() else None


#: the Dask batches in the order they are shown, with what each one is
DASK_BATCHES = {
    "trivial_before": "trivial runs, the executor before (one run a task)",
    "trivial_cold": "trivial runs, fresh workers (their first imports count)",
    "trivial_warm": "trivial runs, the same workers again",
    "harness": "harness runs (the closed loop), the same workers",
}


#: what the Dask figures are, below the section's tables
DASK_NOTES = (
    "On 2 cores the workers, the scheduler and the client share the CPU with each other "
    "and with other processes (the load averages above): time a worker waits for a core "
    "while a task starts or ends counts as overhead, so these are upper bounds on the "
    "scheduler's own cost.",
    "A harness run's `wall_s` is the runner's own clock (`espp_traffic.runner.run_one`): "
    "the runner's import on each worker's first run and the closing of each run's world "
    "are outside it, and counted in 'outside runs'; the compiled kernels' loading (or "
    "compiling, when numba's cache is empty) on a worker's first run is inside it.",
    "The trivial batches are bound by the client on 2 cores: per run it builds the run, "
    "pickles it, unpickles its result and appends its row (the figures above), while the "
    "scheduler shares its process (a LocalCluster).",
)


def _dask_lines() -> list[str]:
    """The Dask section of ``scale.md``, from ``scale-dask.json``."""
    d = _dask_report()
    if d is None:
        return []
    lines = [
        "",
        "## Dask",
        "",
        f"{d['runs']} runs (the spec of `_dask_spec`) per batch on a LocalCluster of "
        f"{d['workers']} worker processes (one thread each); {d['machine']}. Written by "
        f"`{d['command']}` into `benchmarks/results/scale-dask.json`. Overhead per run = "
        "(wall x workers - the runs' own time, the rows' `wall_s`) / runs; it is split "
        "exactly, from the scheduler's task stream, into the tasks' time outside the runs "
        "and each worker's idle time before its first task (the client's connection, the "
        "workers' first imports), between tasks (round trips the window of tasks in "
        "flight did not hide) and after its last task (the tail); the residual is what "
        "that split leaves (the wall measured on the client's clock against the workers' "
        "clock, overlapping spans). Steady = outside the runs + between tasks. The "
        "trivial run function returns at once, so its batches measure the executor and "
        "the scheduler alone. The runs' own time is the rows' `wall_s`: a harness run's "
        "is timed by the runner, so its import on a worker's first run and the closing "
        "of its world fall outside it.",
        "",
        "| batch | load before | wall | runs' time | tasks (most runs in one) | overhead "
        "per run | outside runs | before first | between | after last (tail) | residual | "
        "steady |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, what in DASK_BATCHES.items():
        b = d["batches"].get(name)
        if b is None:
            continue
        sp = b["split_per_run_ms"]
        residual = b["overhead_per_run_ms"] - sum(sp.values())
        lines.append(
            f"| {what} | {b['load_before']} | {b['wall_s']:.2f} s | {b['sum_run_s']:.2f} s | "
            f"{b['tasks']} ({b['runs_per_task_max']}) | **{b['overhead_per_run_ms']:.2f} ms** "
            f"| {sp['in_task_outside_runs']:.2f} ms | {sp['idle_before_first_task']:.2f} ms | "
            f"{sp['idle_between_tasks']:.2f} ms | {sp['idle_after_last_task']:.2f} ms | "
            f"{residual:.2f} ms | {b['steady_overhead_per_run_ms']:.2f} ms |"
        )
    lines += ["", "On the client, per run:", ""]
    for name, what in DASK_BATCHES.items():
        b = d["batches"].get(name)
        if b is None:
            continue
        pl = b["payload"]
        first = "—" if b["first_result_s"] is None else f"{b['first_result_s']:.2f} s"
        tail = "—" if b["tail_s"] is None else f"{b['tail_s']:.2f} s"
        lines.append(
            f"* {what}: building the run {b['client_build_us_per_run']:.0f} us, handling its "
            f"result (sink append and progress) {b['client_handling_us_per_run']:.0f} us, "
            f"pickling its share of a {pl['full_task_runs']}-run task "
            f"{1e6 * pl['pickle_s_per_run']:.0f} us; a task carries "
            f"{pl['task_bytes_one_run']} bytes for one run, {pl['task_bytes_per_run_full']:.0f} "
            f"a run in a full task, and returns {pl['result_bytes_per_run']} bytes for one run "
            f"({pl['result_bytes_per_run_full']:.0f} a run in a full one); first result after "
            f"{first}, tail (from the last run taken to the end) {tail}."
        )
    lines += [""] + [f"* {text}" for text in DASK_NOTES]
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--before", help="git revision whose stats.py is 'stats_before'")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument(
        "--dask", action="store_true", help="also the Dask batches (into scale-dask.json)"
    )
    parser.add_argument(
        "--dask-before", help="git revision whose executor is 'trivial_before' (with --dask)"
    )
    parser.add_argument(
        "--dask-no-harness", action="store_true", help="the trivial Dask batches only"
    )
    parser.add_argument(
        "--reader-max",
        type=int,
        default=100_000,
        help="run the cases that read runs.csv (resume, write_statistics) up to this size",
    )
    parser.add_argument(
        "--dashboard-max",
        type=int,
        default=100_000,
        help="run the dashboard case up to this size (it reads what dashboards/ reads)",
    )
    parser.add_argument("--case", help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--folder", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--before-file", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(case(args.case, args.n, args.folder, args.before_file)))
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    wanted = [c for c in args.cases.split(",") if c]
    if not wanted:  # the Dask case alone (or nothing: the tables again), into the last report
        report = json.loads((RESULTS / "scale.json").read_text(encoding="utf-8"))
        if args.dask:
            _dask_main(args)
        for key in ("dask", "dask_load_before"):  # superseded by scale-dask.json
            report.pop(key, None)
        report["notes"], report["verdicts"], report["not_yet"] = _verdicts(report)
        _write(report)
        return 0
    before_file = None
    if args.before:
        text = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{args.before}:espp_traffic/batch/stats.py"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        before_file = Path(tempfile.mkdtemp(prefix="bench-scale-")) / "stats_before.py"
        before_file.write_text(text, encoding="utf-8")
    elif "stats_before" in wanted:
        wanted.remove("stats_before")
    load_before = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    results: dict[str, dict[str, Any]] = {}
    for n in sizes:
        folder = None
        here = [c for c in wanted if c not in READERS or n <= args.reader_max]
        here = [c for c in here if c != "dashboard" or n <= args.dashboard_max]
        here.sort(key=CASES.index)  # write_statistics leaves the tables the dashboard reads
        if READERS & set(here):
            folder = Path(tempfile.mkdtemp(prefix=f"bench-scale-{n}-"))
            synthesise(folder, n)
            if "store_build" not in here:  # the store a batch's writer leaves, untimed
                # (in a subprocess: a child started later inherits this one's peak memory)
                _subprocess("store_build", n, folder, None)
            if "dashboard" in here and "write_statistics" not in here:
                # the tables a batch leaves at its end, untimed, as the store above
                _subprocess("write_statistics", n, folder, None)
        try:
            for name in here:
                print(f"{name} at {n:,} ...", file=sys.stderr, flush=True)
                results.setdefault(name, {})[str(n)] = _subprocess(name, n, folder, before_file)
                print(f"  {results[name][str(n)]}", file=sys.stderr, flush=True)
        finally:
            if folder is not None:
                shutil.rmtree(folder, ignore_errors=True)
    report: dict[str, Any] = {
        "sizes": sizes,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}",
        "load_before": load_before,
        "cases": results,
        "exponents": {
            name: _exponent({int(n): r["seconds"] for n, r in by_n.items()})
            for name, by_n in results.items()
        },
    }
    previous = _previous_report()
    for name, by_n in previous.get("cases", {}).items():  # a case not run this time
        if name in CASES and name not in results:
            results[name] = by_n
            report.setdefault("carried", []).append(name)
            report["exponents"][name] = previous.get("exponents", {}).get(name)
        elif name in results and set(by_n) - set(results[name]):  # sizes not run this time
            merged = {n: by_n[n] for n in by_n if n not in results[name]}
            results[name] = dict(
                sorted({**merged, **results[name]}.items(), key=lambda x: int(x[0]))
            )
            report["exponents"][name] = _exponent(
                {int(n): r["seconds"] for n, r in results[name].items()}
            )
    report["sizes"] = sorted({int(n) for by_n in results.values() for n in by_n})
    if args.dask:
        _dask_main(args)
    report["load_after"] = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    report["reader_max"] = args.reader_max
    report["dashboard_max"] = args.dashboard_max
    report["notes"], report["verdicts"], report["not_yet"] = _verdicts(report)
    _write(report)
    return 0


def _dask_main(args: argparse.Namespace) -> None:
    """Run :func:`dask_case` and write ``scale-dask.json``."""
    command = ".venv/bin/python benchmarks/bench_scale.py --cases '' --dask"
    if args.dask_before:
        command += f" --dask-before {args.dask_before}"
    if args.dask_no_harness:
        command += " --dask-no-harness"
    batches = dask_case(DASK_RUNS, harness=not args.dask_no_harness, before=args.dask_before)
    report = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}",
        "command": command,
        "runs": DASK_RUNS,
        "workers": DASK_WORKERS,
        "batches": batches,
    }
    RESULTS.mkdir(exist_ok=True)
    DASK_JSON.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


def _previous_report() -> dict[str, Any]:
    path = RESULTS / "scale.json"
    if not path.is_file():
        return {}
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def _write(report: dict[str, Any]) -> None:
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scale.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    (RESULTS / "scale.md").write_text(_table(report), encoding="utf-8")


def _verdicts(report: dict[str, Any]) -> tuple[dict[str, str], list[dict[str, str]], list[str]]:
    res, big = report["cases"], str(max(report["sizes"]))
    notes = {
        "expand": "with resume: <= 10 s, <= 500 MB",
        "store_build": "(once for a folder written without a store; a batch's writer spreads it)",
        "resume": "with expand: <= 10 s, <= 500 MB",
        "stats": "<= 20 s, <= 1 GB (its peak holds the typed rows, in memory before the "
        "clock; the computation is the part above base)",
        "stats_before": "(the code this replaced)",
        "write_statistics": "<= 20 s, <= 1 GB (includes the reader)",
        "lookup": "(the slower of a known and an unknown id) unknown id <= 50 ms",
        "dashboard": "<= 30 s, page <= 20 MB",
    }
    verdicts = []

    def add(target: str, seconds: float, mb: float | None, limit_s: float, limit_mb: float | None):
        measured = _fmt_s(seconds) + ("" if mb is None else f", {mb:.0f} MB peak")
        ok = seconds <= limit_s and (limit_mb is None or mb is None or mb <= limit_mb)
        verdicts.append({"target": target, "measured": measured, "met": "yes" if ok else "no"})

    if big in res.get("expand", {}) and big in res.get("resume", {}):
        e, r = res["expand"][big], res["resume"][big]
        add(
            "expansion + resume scan <= 10 s, <= 500 MB",
            e["seconds"] + r["seconds"],
            max(e["peak_mb"], r["peak_mb"]),
            10.0,
            500.0,
        )
        verdicts[-1]["measured"] += (
            f" (expansion {_fmt_s(e['seconds'])}, {e['peak_mb']:.0f} MB; resume "
            f"{_fmt_s(r['seconds'])}, {r['peak_mb']:.0f} MB)"
        )
    elif big in res.get("expand", {}):
        e = res["expand"][big]
        add("expansion alone (of <= 10 s, <= 500 MB)", e["seconds"], e["peak_mb"], 10.0, 500.0)
    if big in res.get("stats", {}) and big in res.get("stats_before", {}):
        new_s, old_s = res["stats"][big]["seconds"], res["stats_before"][big]["seconds"]
        verdicts.append(
            {
                "target": "statistics, the code this replaced",
                "measured": f"{_fmt_s(old_s)} before, {_fmt_s(new_s)} now "
                f"({old_s / new_s:.0f}x; most of it the exact McNemar sum and the "
                "per-group masks)",
                "met": "—",
            }
        )
    for name in sorted(READERS):
        by_n = res.get(name, {})
        if big not in by_n and by_n:
            top = max(by_n, key=int)
            scale = int(big) / int(top)
            r = by_n[top]
            extra = ""
            if "page_mb" in r:
                extra = f" and a {r['page_mb'] * scale:.0f} MB page"
            verdicts.append(
                {
                    "target": f"{name} at {int(big):,}",
                    "measured": f"not run: about {r['seconds'] * scale:.0f} s, "
                    f"{r['above_base_mb'] * scale / 1e3:.1f} GB{extra} by linear extrapolation "
                    f"from {int(top):,}",
                    "met": "no",
                }
            )
    if big in res.get("stats", {}):
        s = res["stats"][big]
        add(
            "statistics on rows already in memory <= 20 s, <= 1 GB",
            s["seconds"],
            s["peak_mb"],
            20.0,
            1000.0,
        )
        verdicts[-1]["measured"] += (
            f" ({s['peak_mb'] - s['above_base_mb']:.0f} MB of it the typed rows held before "
            f"the clock, {s['above_base_mb']:.0f} MB the computation; write_statistics below "
            "reads the rows a chunk at a time)"
        )
        # the rows in memory are the benchmark's set-up, not the statistics' cost: the
        # target is judged on write_statistics, which reads the folder a chunk at a time
        verdicts[-1]["target"] = "statistics on rows already in memory (the target: below)"
        verdicts[-1]["met"] = "—"
    if big in res.get("write_statistics", {}):
        s = res["write_statistics"][big]
        add(
            "write_statistics from the folder <= 20 s, <= 1 GB",
            s["seconds"],
            s["peak_mb"],
            20.0,
            1000.0,
        )
    if big in res.get("lookup", {}):
        add(
            "row lookup of an unknown id <= 50 ms",
            res["lookup"][big]["unknown_s"],
            None,
            0.05,
            None,
        )
    if big in res.get("dashboard", {}):
        d = res["dashboard"][big]
        ok = d["seconds"] <= 30.0 and d["page_mb"] <= 20.0
        measured = f"{_fmt_s(d['seconds'])}, page {d['page_mb']:.1f} MB"
        verdicts.append(
            {
                "target": "dashboard <= 30 s, page <= 20 MB",
                "measured": measured,
                "met": "yes" if ok else "no",
            }
        )
    dask = _dask_report()
    batches = {} if dask is None else dask["batches"]
    for name in ("trivial_warm", "harness"):
        b = batches.get(name)
        if b is not None:
            sp = b["split_per_run_ms"]
            idle = sp["idle_before_first_task"] + sp["idle_between_tasks"]
            idle += sp["idle_after_last_task"]
            verdicts.append(
                {
                    "target": f"Dask overhead per run <= 2 ms ({DASK_BATCHES[name]})",
                    "measured": f"{b['overhead_per_run_ms']:.2f} ms: {idle:.2f} ms of it the "
                    "workers idle (before their first task, between tasks, the tail), "
                    f"{sp['in_task_outside_runs']:.2f} ms in the tasks outside the runs' "
                    "own time",
                    "met": "yes" if b["overhead_per_run_ms"] <= 2.0 else "no",
                }
            )
    if "trivial_before" in batches and "trivial_warm" in batches:
        old, new = batches["trivial_before"], batches["trivial_warm"]
        verdicts.append(
            {
                "target": "Dask overhead per run, the executor this replaced (trivial runs)",
                "measured": f"{old['overhead_per_run_ms']:.2f} ms before (one run a task, "
                f"each result fetched alone), {new['overhead_per_run_ms']:.2f} ms now "
                f"({old['overhead_per_run_ms'] / new['overhead_per_run_ms']:.0f}x)",
                "met": "—",
            }
        )
    not_yet = [
        "The service at scale (cursor pages of /runs, job status from running counts, "
        "`api.live`): tested on a 200,000-row folder (`tests/api/test_api_scale.py`) and "
        "timed in `benchmarks/results/service.md`, not here.",
    ]
    if big not in res.get("dashboard", {}):
        not_yet.append(
            "The dashboard at the largest size: not run (`--dashboard-max`); it reads "
            "what `dashboards/` reads, measured above where run."
        )
    return notes, verdicts, not_yet


if __name__ == "__main__":
    raise SystemExit(main())
