"""Batch evaluation: spec -> sampled runs -> executor -> runs/summary/comparison CSVs.

``BatchSpec`` (pydantic; JSON, YAML or a preset from ``examples/``) expands
into ``(scenario_index, RunSpec)`` pairs (:func:`expand`); :func:`run_batch`
runs them on a supervised local process pool or a Dask cluster and appends
each finished row to ``runs.csv``; :func:`read_runs` reads that file back
(typed; the one reader of it) and :func:`write_statistics` turns it into
``summary.csv`` and ``comparison.csv``. The files are documented in
``docs/results-schema.md``.
"""

from espp_traffic.batch.executor import BatchOutcome, Progress, run_batch
from espp_traffic.batch.sampling import expand, run_seed
from espp_traffic.batch.sink import read_runs
from espp_traffic.batch.spec import BatchSpec, load_spec, parse_spec, preset_names, spec_hash
from espp_traffic.batch.stats import mcnemar_exact_p, wilson_interval, write_statistics

__all__ = [
    "BatchOutcome",
    "BatchSpec",
    "Progress",
    "expand",
    "load_spec",
    "mcnemar_exact_p",
    "parse_spec",
    "preset_names",
    "read_runs",
    "run_batch",
    "run_seed",
    "spec_hash",
    "wilson_interval",
    "write_statistics",
]
