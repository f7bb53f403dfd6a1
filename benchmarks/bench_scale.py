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
      memory, page size).

Usage: ``.venv/bin/python benchmarks/bench_scale.py [--sizes 10000,100000,1000000]
[--cases ...] [--before c711532] [--dask]`` writes ``benchmarks/results/scale.json``
and ``scale.md``; a case not run this time (``stats_before`` without ``--before``,
the Dask batch without ``--dask``) keeps its figures from the previous report,
marked so.
"""

from __future__ import annotations

import argparse
import csv
import gc
import importlib.util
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


def dask_case(n_runs: int) -> dict[str, Any]:
    """A 2,000-run harness batch on a LocalCluster of 4 worker processes, against the
    runs' own time: overhead per run = (wall x workers - sum of run times) / runs."""
    from distributed import LocalCluster

    from espp_traffic.batch import BatchSpec, read_runs, run_batch

    spec = BatchSpec(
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
    out = Path(tempfile.mkdtemp(prefix="bench-scale-dask-"))
    try:
        with LocalCluster(n_workers=4, threads_per_worker=1, processes=True) as cluster:
            t0 = time.perf_counter()
            outcome = run_batch(spec, out, scheduler=cluster.scheduler_address)
            wall = time.perf_counter() - t0
        rows = read_runs(out)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    busy = float(rows["wall_s"].sum())
    return {
        "runs": outcome.done,
        "failed": outcome.failed,
        "wall_s": wall,
        "sum_run_s": busy,
        "overhead_per_run_ms": 1e3 * (wall * 4 - busy) / max(outcome.done, 1),
    }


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
    if "dask" in report:
        d = report["dask"]
        lines += [
            "",
            "## Dask",
            "",
            f"Load average before: {report.get('dask_load_before', report['load_before'])}. "
            f"{d['runs']} harness runs ({d['failed']} failed) on a LocalCluster of 4 worker "
            f"processes: {d['wall_s']:.1f} s wall, {d['sum_run_s']:.1f} s of runs; overhead "
            f"per run {d['overhead_per_run_ms']:.2f} ms (wall x 4 workers less the runs' own "
            "time, per run; target <= 2 ms). On 2 cores the 4 worker processes share the "
            "CPU with each other and with other processes (the load above), so this is an upper "
            "bound on the scheduler's own cost, not an isolated figure: it also holds the end "
            "of the batch, when workers idle as the window drains, and the client handling "
            "each result in this process.",
        ]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--before", help="git revision whose stats.py is 'stats_before'")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--dask", action="store_true", help="also the 4-worker Dask batch")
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
            report["dask_load_before"] = ", ".join(f"{x:.2f}" for x in os.getloadavg())
            report["dask"] = dask_case(2000)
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
        if READERS & set(here):
            folder = Path(tempfile.mkdtemp(prefix=f"bench-scale-{n}-"))
            synthesise(folder, n)
            if "store_build" not in here:  # the store a batch's writer leaves, untimed
                # (in a subprocess: a child started later inherits this one's peak memory)
                _subprocess("store_build", n, folder, None)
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
        report["dask"] = dask_case(2000)
    elif "dask" in previous:  # the Dask section as the last --dask run wrote it
        report["dask"] = previous["dask"]
        report["dask_load_before"] = previous.get("dask_load_before", previous["load_before"])
    report["load_after"] = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    report["reader_max"] = args.reader_max
    report["dashboard_max"] = args.dashboard_max
    report["notes"], report["verdicts"], report["not_yet"] = _verdicts(report)
    _write(report)
    return 0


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
        verdicts.append(
            {
                "target": "dashboard <= 30 s, page <= 20 MB",
                "measured": f"{_fmt_s(d['seconds'])}, page {d['page_mb']:.1f} MB",
                "met": "yes" if ok else "no",
            }
        )
    if "dask" in report:
        d = report["dask"]
        verdicts.append(
            {
                "target": "Dask overhead per run <= 2 ms",
                "measured": f"{d['overhead_per_run_ms']:.2f} ms",
                "met": "yes" if d["overhead_per_run_ms"] <= 2.0 else "no",
            }
        )
    not_yet = [
        "The service at scale (paginated /runs, job status from running counts): not "
        "measured here; `sink.find_row` and `sink.status_counts` (the run index and the "
        "store's status column) are what it can call.",
    ]
    if big not in res.get("dashboard", {}):
        not_yet.append(
            "The dashboard at the largest size: not run (`--dashboard-max`); it reads "
            "what `dashboards/` reads, measured above where run."
        )
    return notes, verdicts, not_yet


if __name__ == "__main__":
    raise SystemExit(main())
