"""A large results folder made quickly from the committed traffic study's rows.

``make_scaled_folder(out, n_runs)`` repeats the rows of
``docs/results/traffic-study/runs.csv`` (6000 runs, 1000 scenarios x 6 planners) in
blocks of whole scenarios until ``n_runs`` rows: block ``b`` gets run ids
``b<b>-<run id>`` and scenario indices shifted by ``b`` x 1000, so every block is a
new set of scenarios with the same planners. A seeded relative jitter of at most 1e-3
on ``min_distance_m``, ``min_ttc_s`` and ``impact_speed_mps`` keeps the worst runs
distinct (a copy is never exactly as bad as another). The record check column is left
out (a file without it is read unchecked, as the batch layer allows).

``summary.csv`` and ``comparison.csv`` are the committed ones with every count
multiplied by the number of blocks (a partial last block is not allowed), so the
dashboard's consistency check (the counts of ``summary.csv``'s ``all`` rows against
``runs.csv``) holds. Rates stay those of one block; the intervals and p-values are
those of one block too (not recomputed): the folder is for sizes and counts, not for
statistics.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from dashboards.build import COMPARISON_KINDS, summary_kinds

TEMPLATE = Path(__file__).resolve().parents[2] / "docs" / "results" / "traffic-study"
JITTER_COLUMNS = ("min_distance_m", "min_ttc_s", "impact_speed_mps")
COMPARISON_COUNTS = ("n_pairs", "a_only", "b_only")


def template_runs() -> pd.DataFrame:
    """The committed rows as text (the record check column dropped)."""
    frame = pd.read_csv(TEMPLATE / "runs.csv", dtype=str, keep_default_na=False)
    return frame.drop(columns=["record_crc32"], errors="ignore")


def make_scaled_folder(out: Path, n_runs: int, *, seed: int = 7) -> Path:
    """Write ``out/runs.csv``, ``summary.csv``, ``comparison.csv`` and ``manifest.json``
    of ``n_runs`` rows (a multiple of the template's 6000)."""
    base = template_runs()
    if n_runs % len(base):
        raise ValueError(f"n_runs: must be a multiple of {len(base)}, got {n_runs}")
    blocks = n_runs // len(base)
    n_scenarios = int(base["scenario_index"].astype(int).max()) + 1
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    numeric = {c: pd.to_numeric(base[c].replace("", np.nan)) for c in JITTER_COLUMNS}
    index = base["scenario_index"].astype(int)
    with (out / "runs.csv").open("w", encoding="utf-8", newline="") as fh:
        for b in range(blocks):
            block = base.copy()
            block["run_id"] = f"b{b}-" + base["run_id"]
            block["scenario_index"] = (index + b * n_scenarios).astype(str)
            for c, values in numeric.items():
                jitter = 1.0 + 1e-3 * rng.random(len(block))
                block[c] = [("" if np.isnan(v) else repr(float(v))) for v in values * jitter]
            block.to_csv(fh, index=False, header=b == 0, lineterminator="\n")
    summary = pd.read_csv(TEMPLATE / "summary.csv", dtype=str, keep_default_na=False)
    kinds = summary_kinds(list(summary.columns))
    for c, kind in kinds.items():
        if kind == "int" and c in summary:
            summary[c] = (summary[c].astype(int) * blocks).astype(str)
    summary.to_csv(out / "summary.csv", index=False, lineterminator="\n")
    comparison = pd.read_csv(TEMPLATE / "comparison.csv", dtype=str, keep_default_na=False)
    assert set(COMPARISON_COUNTS) <= set(COMPARISON_KINDS)
    for c in COMPARISON_COUNTS:
        comparison[c] = (comparison[c].astype(int) * blocks).astype(str)
    comparison.to_csv(out / "comparison.csv", index=False, lineterminator="\n")
    manifest = json.loads((TEMPLATE / "manifest.json").read_text(encoding="utf-8"))
    manifest["n_runs"] = n_runs
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    return out


def write_traces(out: Path, run_ids: list[str], *, steps: int = 800, n_traffic: int = 20) -> None:
    """``traces/<run id>.csv`` for ``run_ids``: an ego, a cutter and ``n_traffic`` traffic
    vehicles over ``steps`` steps of 0.01 s (the size of a long trace in traffic)."""
    (out / "traces").mkdir(parents=True, exist_ok=True)
    t = np.round(np.arange(steps) * 0.01, 6)
    vehicles = [("ego", "ego", 0.0, 2.0), ("cutter", "cutter", 8.0, 5.5)]
    vehicles += [
        (f"veh{k}", "traffic", 15.0 * (k - n_traffic / 2), 2.0 + 3.5 * (k % 2))
        for k in range(n_traffic)
    ]
    parts = []
    for vid, role, x0, y0 in vehicles:
        ego = role == "ego"
        parts.append(
            pd.DataFrame(
                {
                    "t_s": t,
                    "vehicle_id": vid,
                    "role": role,
                    "x_m": 100.0 + x0 + 30.0 * t,
                    "y_m": y0 - (2.0 * t if ego else 0.0),
                    "heading_rad": -0.05 if ego else 0.0,
                    "speed_mps": 30.0 - 3.0 * t,
                    "length_m": 4.7,
                    "width_m": 1.8,
                    "steer_rad": -0.01 * t if ego else np.nan,
                    "ay_mps2": -0.5 * t if ego else np.nan,
                }
            )
        )
    frame = pd.concat(parts).sort_values("t_s", kind="stable")
    for run_id in run_ids:
        frame.to_csv(out / "traces" / f"{run_id}.csv", index=False)
