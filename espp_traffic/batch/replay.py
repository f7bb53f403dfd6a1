"""Replaying runs: rerun a run of a results folder and check it against its stored row.

A run is a pure function of its ``RunSpec`` (planner, seed, scenario), and the
spec is rebuilt from the folder's manifest and the run id, so a rerun must give
the stored row again, column for column as written (``runs.csv`` holds exact
round-trip values), wall-clock columns aside.

* :func:`rerun`: one ``RunSpec`` run again with its trace (written atomically):
  what ``espp-traffic replay`` and the REST service's trace endpoint both use.
* :func:`replay_run`: rerun one run of a folder and compare its row.
* :func:`sample_run_ids` and :func:`replay_sample`: a sample of a folder's rows
  spread over planners and outcomes, each replayed.

A stored ``runs.csv`` written before a column existed
(:data:`espp_traffic.schema.LATER_COLUMNS`: ``sumo_step_s``) lacks it; such a
column is not compared (it is named in :attr:`Replay.unchecked`), every other
column is, and one the file lacks is a difference.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from espp_traffic.batch.executor import RunFnRef, execute_run
from espp_traffic.batch.sampling import BatchRuns
from espp_traffic.batch.sink import (
    find_row,
    format_row,
    read_manifest,
    read_rows,
    stored_columns,
    write_trace,
)
from espp_traffic.batch.spec import BatchSpec, parse_spec
from espp_traffic.schema import LATER_COLUMNS, WALL_CLOCK_COLUMNS, RunSpec

#: The stored value of a column the stored file does not have (and should).
MISSING = "<no such column>"


@dataclass(frozen=True, slots=True)
class Rerun:
    """A run done again: its row (as ``runs.csv`` holds it) and the trace written."""

    row: dict[str, Any]
    trace_path: Path | None


def rerun(
    run_spec: RunSpec,
    trace_path: Path,
    *,
    scenario_index: int = 0,
    run_fn: RunFnRef | None = None,
) -> Rerun:
    """Run ``run_spec`` again with its trace; write the trace to ``trace_path``.

    Never raises for a failing run (it is an error row without a trace, as in
    a batch); ``trace_path`` is then not written.
    """
    record = execute_run(run_spec, scenario_index, "all", run_fn, None)
    written = None
    if record.trace is not None:
        written = write_trace(trace_path.parent, run_spec.run_id, record.trace, path=trace_path)
    return Rerun(record.row, written)


@dataclass(frozen=True)
class Replay:
    """A replayed run: its spec, the stored and the new row, and the columns that differ.

    ``unchecked``: columns this version writes that the stored file does not have.
    """

    spec: RunSpec
    stored: dict[str, str]
    new: dict[str, str]
    differences: dict[str, tuple[str, str]] = field(default_factory=dict)
    trace_path: Path | None = None
    unchecked: tuple[str, ...] = ()

    @property
    def matches(self) -> bool:
        return not self.differences


class StoredRows(Mapping[str, dict[str, str]]):
    """A folder's stored rows by run id (cells as written, the first row of an id).

    A lookup goes through :func:`~espp_traffic.batch.sink.find_row`: O(1) with the
    folder's run index (the row read at its byte offset; an unknown id answered
    without reading a row); iterating reads every row once (:func:`read_rows`).
    """

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self._all: dict[str, dict[str, str]] | None = None

    def _rows(self) -> dict[str, dict[str, str]]:
        if self._all is None:
            self._all = {row["run_id"]: row for row in read_rows(self.out_dir)}
        return self._all

    def __getitem__(self, run_id: str) -> dict[str, str]:
        if self._all is not None:
            return self._all[run_id]
        row = find_row(self.out_dir, run_id)
        if row is None:
            raise KeyError(run_id)
        return row

    def __iter__(self) -> Iterator[str]:
        return iter(self._rows())

    def __len__(self) -> int:
        return len(self._rows())


@dataclass(frozen=True)
class ResultsFolder:
    """A results folder's spec (from its manifest), its runs and its stored rows.

    ``runs`` maps a run id to ``(scenario_index, RunSpec)``; it is the batch's
    :attr:`~espp_traffic.batch.sampling.BatchRuns.by_id` view, which parses the
    id (O(1)) instead of holding every run.
    """

    path: Path
    spec: BatchSpec
    runs: Mapping[str, tuple[int, RunSpec]]
    rows: Mapping[str, dict[str, str]]
    columns: tuple[str, ...]

    @classmethod
    def open(cls, out_dir: str | Path) -> ResultsFolder:
        out = Path(out_dir)
        manifest = read_manifest(out)
        spec = parse_spec(manifest["spec"], f"{out}/manifest.json")
        runs: Mapping[str, tuple[int, RunSpec]] = BatchRuns(spec).by_id
        if spec.search is not None:  # chosen round by round: the folder lists them
            from espp_traffic.batch.search import SearchRuns

            runs = SearchRuns.read(out, spec).by_id
        return cls(out, spec, runs, StoredRows(out), stored_columns(out))

    def replay(self, run_id: str, trace_path: Path, *, run_fn: RunFnRef | None = None) -> Replay:
        """Rerun ``run_id`` with its trace and compare its row with the stored one."""
        if run_id not in self.runs:
            raise ValueError(f"run_id: {run_id!r} is not a run of the batch in {self.path}")
        stored = self.rows.get(run_id)
        if stored is None:
            raise ValueError(f"run_id: {run_id!r} has no row in {self.path}/runs.csv yet")
        index, rs = self.runs[run_id]
        done = rerun(rs, trace_path, scenario_index=index, run_fn=run_fn)
        new = format_row(done.row)
        skip = set(WALL_CLOCK_COLUMNS)
        unchecked = tuple(c for c in LATER_COLUMNS if c not in self.columns)
        # a column the stored file lacks is a difference, unless it is a later one
        diffs = {
            c: (stored.get(c, MISSING) if c in self.columns else MISSING, new[c])
            for c in new
            if c not in skip
            and c not in unchecked
            and (c not in self.columns or stored.get(c, MISSING) != new[c])
        }
        return Replay(rs, stored, new, diffs, done.trace_path, unchecked)


def replay_run(
    out_dir: str | Path, run_id: str, trace_path: str | Path, *, run_fn: RunFnRef | None = None
) -> Replay:
    """Rerun ``run_id`` of ``out_dir`` with a trace and compare its row with the stored one."""
    return ResultsFolder.open(out_dir).replay(run_id, Path(trace_path), run_fn=run_fn)


def outcome(row: dict[str, str]) -> str:
    """A stored row's outcome: ``error``, ``collision``, ``safe_stop`` or ``other``."""
    if row.get("status") != "ok":
        return "error"
    if row.get("collision") == "True":
        return "collision"
    return "safe_stop" if row.get("safe_stop") == "True" else "other"


def sample_run_ids(rows: Iterable[dict[str, str]], n: int, seed: int = 0) -> list[str]:
    """``n`` run ids spread over planners and outcomes (collision, safe stop, other, error).

    The rows are put in strata by planner and outcome. The strata take turns, a
    round visiting every planner once and each planner's outcomes in turn
    (starting one further along for each next planner, so that even a sample
    smaller than the strata sees several outcomes); each gives a random row of
    its own (``seed``) until ``n`` are chosen or every row is. Deterministic
    given the rows and the seed.
    """
    if n < 1:
        raise ValueError(f"sample: must be at least 1, got {n}")
    strata: dict[str, dict[str, list[str]]] = {}
    for row in rows:
        by_outcome = strata.setdefault(row["planner"], {})
        by_outcome.setdefault(outcome(row), []).append(row["run_id"])
    rng = random.Random(seed)
    queues: list[list[list[str]]] = []  # per planner, its outcomes' shuffled run ids
    for j, planner in enumerate(sorted(strata)):
        outcomes = sorted(strata[planner])
        k = j % len(outcomes)
        ids_by_outcome = []
        for name in outcomes[k:] + outcomes[:k]:
            ids = sorted(set(strata[planner][name]))
            rng.shuffle(ids)
            ids_by_outcome.append(ids)
        queues.append(ids_by_outcome)
    chosen: list[str] = []
    next_outcome = [0] * len(queues)  # per planner, the outcome whose turn it is
    while len(chosen) < n and any(any(q) for q in queues):
        for j, planner_queues in enumerate(queues):
            if len(chosen) == n:
                break
            m = len(planner_queues)
            for step in range(m):
                i = (next_outcome[j] + step) % m
                if planner_queues[i]:
                    chosen.append(planner_queues[i].pop())
                    next_outcome[j] = i + 1
                    break
    return chosen


def replay_sample(
    out_dir: str | Path,
    n: int,
    trace_dir: Path,
    *,
    seed: int = 0,
    run_fn: RunFnRef | None = None,
) -> list[Replay]:
    """Replay ``n`` rows of ``out_dir`` chosen by :func:`sample_run_ids`.

    The traces are written to ``trace_dir``.
    """
    folder = ResultsFolder.open(out_dir)
    ids = sample_run_ids((r for r in folder.rows.values() if r["run_id"] in folder.runs), n, seed)
    return [folder.replay(i, trace_dir / f"{i}.csv", run_fn=run_fn) for i in ids]
