"""Batch throughput: the same harness runs on 1 and 2 local workers and on Dask.

Runs one small batch (the paper's four planners x four speeds x two friction
values, harness backend, no traces: 32 runs of about half a second each) three
ways and writes ``benchmarks/results/batch.json`` and ``batch.md``:

* ``local_1``: the local pool with one worker process;
* ``local_2``: the local pool with two worker processes;
* ``dask_2``: a ``distributed.LocalCluster(n_workers=2, processes=True,
  threads_per_worker=1)`` started before the clock (a cluster exists before a
  batch is sent to it), the runs sent through ``run_batch(scheduler=...)``.

Two rates per case: end to end (runs / wall time of ``run_batch``, including
the workers' start-up and first imports) and steady state (runs between the
first and the last completion over that interval). Targets: ``local_2`` at
least 1.8x ``local_1``; ``dask_2`` within 10 % of ``local_2``. The machine's
load average is recorded beside the numbers: other processes on the two cores
lower every rate.

Usage: ``.venv/bin/python benchmarks/bench_batch.py [--repeat N]`` (best of N).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from espp_traffic.batch import BatchSpec, Progress, run_batch

RESULTS = Path(__file__).resolve().parent / "results"
SPEC = BatchSpec(
    name="bench-batch",
    planners=["cpf_cs", "apf_fb", "apf_no_lr", "espp_apf"],
    scenario={"backend": "harness", "ego_speed_mps": [20, 25, 30, 35], "mu": [0.6, 0.75]},
    traces="none",
)


def _measure(**kwargs: Any) -> dict[str, float]:
    out = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    stamps: list[float] = []

    def progress(_: Progress) -> None:
        stamps.append(time.perf_counter())

    try:
        t0 = time.perf_counter()
        outcome = run_batch(SPEC, out, progress=progress, **kwargs)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    if outcome.failed:
        raise RuntimeError(f"{outcome.failed} runs failed; the benchmark needs clean runs")
    n = outcome.done
    steady = (n - 1) / (stamps[-1] - stamps[0]) * 60.0 if n > 1 else float("nan")
    return {
        "runs": n,
        "wall_s": round(wall, 3),
        "runs_per_min": round(n / wall * 60.0, 2),
        "steady_runs_per_min": round(steady, 2),
    }


def _best(cases: list[dict[str, float]]) -> dict[str, float]:
    return max(cases, key=lambda c: c["runs_per_min"])


def _median(cases: list[dict[str, float]], key: str) -> float:
    return round(statistics.median(c[key] for c in cases), 2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="best of N (default 1)")
    args = parser.parse_args()

    from distributed import LocalCluster

    load_before = os.getloadavg()
    results: dict[str, list[dict[str, float]]] = {"local_1": [], "local_2": [], "dask_2": []}
    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as cluster:
        for _ in range(args.repeat):
            results["local_1"].append(_measure(workers=1))
            results["local_2"].append(_measure(workers=2))
            results["dask_2"].append(_measure(scheduler=cluster.scheduler_address))
    best = {k: _best(v) for k, v in results.items()}
    ratios = {
        "local_2_over_local_1": round(
            best["local_2"]["runs_per_min"] / best["local_1"]["runs_per_min"], 3
        ),
        "dask_2_over_local_2": round(
            best["dask_2"]["runs_per_min"] / best["local_2"]["runs_per_min"], 3
        ),
        "steady_local_2_over_local_1": round(
            best["local_2"]["steady_runs_per_min"] / best["local_1"]["steady_runs_per_min"], 3
        ),
        "steady_dask_2_over_local_2": round(
            best["dask_2"]["steady_runs_per_min"] / best["local_2"]["steady_runs_per_min"], 3
        ),
    }
    medians = {k: _median(v, "runs_per_min") for k, v in results.items()}
    ratios["median_local_2_over_local_1"] = round(medians["local_2"] / medians["local_1"], 3)
    ratios["median_dask_2_over_local_2"] = round(medians["dask_2"] / medians["local_2"], 3)
    report = {
        "benchmark": "batch throughput",
        "spec": json.loads(SPEC.model_dump_json()),
        "machine": {
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "os": platform.platform(),
            "load_avg_before": [round(x, 2) for x in load_before],
            "load_avg_after": [round(x, 2) for x in os.getloadavg()],
        },
        "repeat": args.repeat,
        "results": best,
        "median_runs_per_min": medians,
        "all_results": results,
        "ratios": ratios,
        "targets": {"local_2_over_local_1": ">= 1.8", "dask_2_over_local_2": ">= 0.9"},
        "met": {
            "local_2_over_local_1": ratios["local_2_over_local_1"] >= 1.8,
            "dask_2_over_local_2": ratios["dask_2_over_local_2"] >= 0.9,
        },
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "batch.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    lines = [
        "# Batch throughput",
        "",
        f"{best['local_1']['runs']} harness runs (4 planners x 4 speeds x 2 friction values), "
        f"best of {args.repeat}; {os.cpu_count()} cores, load average before "
        f"{load_before[0]:.2f}. Written by `benchmarks/bench_batch.py`.",
        "",
        "| case | wall s | runs/min end to end | runs/min steady |",
        "|---|---|---|---|",
    ]
    lines[-2] = "| case | wall s (best) | runs/min end to end | runs/min steady | median runs/min |"
    lines[-1] = "|---|---|---|---|---|"
    for name, r in best.items():
        lines.append(
            f"| {name} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} "
            f"| {r['steady_runs_per_min']:.1f} | {medians[name]:.1f} |"
        )
    lines += [
        "",
        "| ratio | best, end to end | best, steady | median | target |",
        "|---|---|---|---|---|",
        f"| 2 workers / 1 worker | {ratios['local_2_over_local_1']:.2f} "
        f"| {ratios['steady_local_2_over_local_1']:.2f} "
        f"| {ratios['median_local_2_over_local_1']:.2f} | >= 1.8 |",
        f"| Dask (2) / local (2) | {ratios['dask_2_over_local_2']:.2f} "
        f"| {ratios['steady_dask_2_over_local_2']:.2f} "
        f"| {ratios['median_dask_2_over_local_2']:.2f} | >= 0.9 |",
        "",
        f"Load average after: {os.getloadavg()[0]:.2f}. Other processes on the two cores "
        "lower every rate and the 2-worker rates most; read the ratios with the load.",
        "",
    ]
    (RESULTS / "batch.md").write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
