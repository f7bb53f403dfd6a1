"""Results folders for the service's scale tests: real rows, or many rows from a template.

``real_rows`` runs ``api_fakes.quick_run`` through the batch layer's executor (a
row per run, as a batch writes it). ``template_lines`` writes rows fast: one real
row, with the run id, planner, seed and scenario index of each run put in and
the record check computed again, so every line reads as a valid row.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from api_fakes import quick_run

from api.store import JobRecord, JobStore
from espp_traffic.batch import parse_spec, spec_hash
from espp_traffic.batch.executor import execute_run
from espp_traffic.batch.sampling import BatchRuns, run_id, run_seed
from espp_traffic.batch.sink import (
    RUNS_CSV,
    RunsWriter,
    file_columns,
    format_row,
    open_results_dir,
    record_check,
)
from espp_traffic.batch.spec import canonical_json

_buf = io.StringIO()
_writer = csv.writer(_buf, lineterminator="\n")


def encode(cells: list[str]) -> str:
    """One ``runs.csv`` line with its record check, as the batch layer's writer writes it."""
    _buf.seek(0)
    _buf.truncate()
    _writer.writerow(cells)
    line = _buf.getvalue()[:-1]
    return f"{line},{record_check(line)}\n"


def open_folder(out: Path, raw: dict[str, Any]) -> BatchRuns:
    """The job's folder with its manifest and a header-only ``runs.csv``."""
    spec = parse_spec(raw)
    runs = BatchRuns(spec)
    open_results_dir(out, spec, len(runs))
    RunsWriter(out).close()  # the header
    return runs


def real_rows(runs: BatchRuns, start: int, stop: int) -> list[dict[str, Any]]:
    return [execute_run(rs, i, "none", quick_run, None).row for i, rs in runs[start:stop]]


def append_rows(out: Path, rows: list[dict[str, Any]]) -> None:
    with RunsWriter(out) as w:
        for row in rows:
            w.append(row)


def template_lines(runs: BatchRuns, start: int, stop: int) -> str:
    """Lines for runs ``start..stop-1`` made from the first run's real row (the run id,
    planner, seed and scenario index are each run's; no ``RunSpec`` is built)."""
    template = format_row(real_rows(runs, 0, 1)[0])
    cols = file_columns()[:-1]
    assert list(template) == cols
    pos = {c: cols.index(c) for c in ("run_id", "planner", "seed", "scenario_index")}
    base = list(template.values())
    out = []
    n_planners = len(runs.planners)
    seed = ""
    for k in range(start, stop):
        i, p = divmod(k, n_planners)
        if p == 0 or not seed:
            seed = str(run_seed(runs.spec.seed, i))
        planner = runs.planners[p]
        cells = list(base)
        cells[pos["run_id"]] = run_id(i, planner)
        cells[pos["planner"]] = planner
        cells[pos["seed"]] = seed
        cells[pos["scenario_index"]] = str(i)
        out.append(encode(cells))
    return "".join(out)


def append_text(out: Path, text: str) -> None:
    with (out / RUNS_CSV).open("a", encoding="utf-8", newline="") as fh:
        fh.write(text)


def running_job(store: JobStore, raw: dict[str, Any]) -> JobRecord:
    """A job created and claimed (``running``) in ``store``, as a runner would leave it."""
    spec = parse_spec(raw)
    store.create(
        name=spec.name,
        spec=json.loads(canonical_json(spec)),
        spec_hash=spec_hash(spec),
        runs_total=len(BatchRuns(spec)),
    )
    job = store.claim_next("test")
    assert job is not None
    return job
