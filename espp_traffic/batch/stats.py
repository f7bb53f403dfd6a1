"""Batch statistics: ``summary.csv`` and ``comparison.csv`` from ``runs.csv``.

Rates with 95 % Wilson score intervals per planner and per bin of every
swept parameter, quantiles of the continuous metrics, and paired comparisons
between planners (common random numbers pair run ``s00042-a`` with
``s00042-b``) with the exact McNemar test. :func:`write_statistics` needs only
the results folder, so it also works on partial results while a batch runs.

Choices made where no source fixes them
---------------------------------------
* Wilson interval for ``n = 0``: ``[0, 1]`` (no information); the rate itself
  is then undefined and left empty.
* Rates, intervals and quantiles use the runs with ``status == ok`` only;
  error runs are counted in ``n_error``.
* Quantiles are numpy's default (linear interpolation between order
  statistics), over the runs where the metric is defined.
* A parameter swept by a list or a ``choice`` is binned by value; one drawn
  from a ``uniform`` or ``normal`` distribution is cut into ``N_BINS = 5``
  equal-width intervals over the distribution's ``[low, high]``, the last one
  closed. Without a manifest, a numeric parameter with at most 10 distinct
  values is discrete, otherwise binned over its observed range.
* A swept planner parameter (``planner_params`` in the spec) is binned the same
  way, as the group ``planner_params.NAME``.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from espp_traffic.batch.sink import (
    COMPARISON_CSV,
    MANIFEST_JSON,
    RUNS_CSV,
    SUMMARY_CSV,
    read_runs,
    write_atomic,
)
from espp_traffic.batch.spec import (
    PLANNER_PARAM_DOMAIN,
    SCENARIO_DOMAINS,
    BatchSpec,
    FieldDomain,
    Normal,
    Uniform,
    swept_planner_parameters,
    truncation,
)
from espp_traffic.schema import metric_columns

Z_95 = 1.959964
N_BINS = 5
QUANTILES = {"p05": 0.05, "p50": 0.50, "p95": 0.95}
#: ``summary.csv`` group of a swept planner parameter: this prefix and its name
PLANNER_PARAM_GROUP = "planner_params."
OUTCOMES = ("collision", "safe_stop")
SUMMARY_COLUMNS = [
    "planner",
    "group",
    "bin",
    "bin_low",
    "bin_high",
    "n",
    "n_error",
    "collision_rate",
    "collision_ci_low",
    "collision_ci_high",
    "safe_stop_rate",
    "safe_stop_ci_low",
    "safe_stop_ci_high",
    *[f"{m}_{q}" for m in metric_columns() for q in QUANTILES],
]
COMPARISON_COLUMNS = [
    "planner_a",
    "planner_b",
    "outcome",
    "n_pairs",
    "rate_a",
    "rate_b",
    "diff",
    "a_only",
    "b_only",
    "mcnemar_p",
]


# --------------------------------------------------------------------------- tests


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``.

    .. math::

        \\frac{\\hat p + z^2/(2n) \\pm z \\sqrt{\\hat p (1 - \\hat p)/n + z^2/(4 n^2)}}
             {1 + z^2/n}, \\qquad \\hat p = k/n

    (Wilson 1927). ``n = 0`` gives ``(0, 1)``. The bounds are exactly 0 for
    ``k = 0`` and exactly 1 for ``k = n``.

    Raises
    ------
    ValueError
        Unless ``0 <= k <= n`` are integers and ``z > 0``.
    """
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise ValueError(f"k, n: must be integers, got k={k!r}, n={n!r}")
    k, n = int(k), int(n)
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"k: must lie in [0, n] with n >= 0, got k={k}, n={n}")
    if not (math.isfinite(z) and z > 0):
        raise ValueError(f"z: must be a positive number, got {z}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def mcnemar_exact_p(a_only: int, b_only: int) -> float:
    """Exact two-sided McNemar p-value from the discordant pair counts.

    With ``m = a_only + b_only`` discordant pairs, under the null each is
    ``a_only`` with probability 1/2, so

    .. math::  p = \\min\\Big(1,\\; 2 \\sum_{i=0}^{\\min(a, b)} \\binom{m}{i} 2^{-m}\\Big),

    computed in exact rational arithmetic; ``1.0`` when ``m = 0``.
    """
    for name, v in (("a_only", a_only), ("b_only", b_only)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name}: must be a non-negative integer, got {v!r}")
    a, b = int(a_only), int(b_only)
    m = a + b
    if m == 0:
        return 1.0
    tail = sum(math.comb(m, i) for i in range(min(a, b) + 1))
    return float(min(Fraction(1), Fraction(2 * tail, 2**m)))


# --------------------------------------------------------------------------- binning


def _fmt(x: float) -> str:
    text = f"{x:.6g}"
    return text if any(c in text for c in ".en") else text + ".0"


class _Bins:
    """How one swept parameter is grouped: by value, or into intervals ``edges``."""

    def __init__(self, name: str, edges: np.ndarray | None) -> None:
        self.name = name
        self.edges = edges
        self.numeric = name.startswith(PLANNER_PARAM_GROUP) or (
            name in SCENARIO_DOMAINS and SCENARIO_DOMAINS[name].kind == "number"
        )

    def groups(self, df: pd.DataFrame) -> list[tuple[str, float | None, float | None, pd.Series]]:
        col = df[self.name]
        if self.edges is not None:
            values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
            idx = np.clip(np.searchsorted(self.edges, values, side="right") - 1, 0, N_BINS - 1)
            out: list[tuple[str, float | None, float | None, pd.Series]] = []
            for b in range(len(self.edges) - 1):
                lo, hi = float(self.edges[b]), float(self.edges[b + 1])
                close = "]" if b == len(self.edges) - 2 else ")"
                mask = pd.Series((idx == b) & np.isfinite(values), index=df.index)
                out.append((f"[{_fmt(lo)}, {_fmt(hi)}{close}", lo, hi, mask))
            return out
        if self.numeric:
            values = pd.to_numeric(col, errors="coerce")
            return [
                (_fmt(float(v)), float(v), float(v), values == v)
                for v in sorted(values.dropna().unique())
            ]
        return [(str(v), None, None, col == v) for v in sorted(col.dropna().unique())]


def _edges(entry: object, domain: FieldDomain) -> np.ndarray | None:
    """``N_BINS`` equal intervals over a distribution's range; ``None`` for values."""
    if isinstance(entry, Uniform):
        return np.linspace(entry.low, entry.high, N_BINS + 1)
    if isinstance(entry, Normal):
        return np.linspace(*truncation(entry, domain), N_BINS + 1)
    return None


def _bins_from_manifest(manifest: dict[str, Any]) -> list[_Bins]:
    if "spec" not in manifest:
        return [_Bins(name, None) for name in manifest.get("swept", [])]
    spec = BatchSpec.model_validate(manifest["spec"])
    out = [
        _Bins(name, _edges(spec.scenario.get(name), SCENARIO_DOMAINS[name]))
        for name in manifest.get("swept", [])
    ]
    out += [
        _Bins(PLANNER_PARAM_GROUP + name, _edges(spec.planner_params[name], PLANNER_PARAM_DOMAIN))
        for name in swept_planner_parameters(spec)
    ]
    return out


def _with_planner_param_columns(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` with one numeric column ``planner_params.NAME`` per planner parameter
    found in the JSON column ``planner_params``."""
    parsed = [
        json.loads(text) if isinstance(text, str) and text.strip() else {}
        for text in runs["planner_params"]
    ]
    names = sorted({k for p in parsed for k in p})
    extra = {
        PLANNER_PARAM_GROUP + k: [float(p[k]) if k in p else math.nan for p in parsed]
        for k in names
    }
    return runs.assign(**extra) if extra else runs


def _bins_from_data(df: pd.DataFrame) -> list[_Bins]:
    numeric = {n: d.kind == "number" for n, d in SCENARIO_DOMAINS.items()}
    numeric |= {c: True for c in df.columns if c.startswith(PLANNER_PARAM_GROUP)}
    out = []
    for name, is_number in numeric.items():
        if name not in df or df[name].nunique() <= 1:
            continue
        edges = None
        if is_number:
            values = pd.to_numeric(df[name], errors="coerce").dropna()
            if values.nunique() > 10:
                edges = np.linspace(values.min(), values.max(), N_BINS + 1)
        out.append(_Bins(name, edges))
    return out


# --------------------------------------------------------------------------- tables


def _group_stats(sel: pd.DataFrame) -> dict[str, Any]:
    ok = sel[sel["status"] == "ok"]
    n = len(ok)
    row: dict[str, Any] = {"n": n, "n_error": int((sel["status"] == "error").sum())}
    for outcome in OUTCOMES:
        k = int(ok[outcome].sum())
        low, high = wilson_interval(k, n)
        row[f"{outcome}_rate"] = k / n if n else math.nan
        row[f"{outcome}_ci_low"], row[f"{outcome}_ci_high"] = low, high
    for metric in metric_columns():
        values = ok[metric].dropna().to_numpy(dtype=float)
        qs = np.quantile(values, list(QUANTILES.values())) if len(values) else [math.nan] * 3
        for q, v in zip(QUANTILES, qs, strict=True):
            row[f"{metric}_{q}"] = float(v)
    return row


def summarize(runs: pd.DataFrame, planners: list[str], bins: list[_Bins]) -> pd.DataFrame:
    """One row per planner and group (see ``docs/results-schema.md``)."""
    rows = []
    for planner in planners:
        sel = runs[runs["planner"] == planner]
        rows.append(
            {"planner": planner, "group": "all", "bin": "all", "bin_low": None, "bin_high": None}
            | _group_stats(sel)
        )
        for b in bins:
            for label, lo, hi, mask in b.groups(sel):
                rows.append(
                    {"planner": planner, "group": b.name, "bin": label, "bin_low": lo}
                    | {"bin_high": hi}
                    | _group_stats(sel[mask])
                )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def compare(runs: pd.DataFrame, planners: list[str]) -> pd.DataFrame:
    """Paired comparison of every pair of planners on every outcome."""
    ok = runs[runs["status"] == "ok"]
    by_planner = {p: ok[ok["planner"] == p].set_index("scenario_index") for p in planners}
    rows = []
    for i, a in enumerate(planners):
        for b in planners[i + 1 :]:
            joined = by_planner[a][list(OUTCOMES)].merge(
                by_planner[b][list(OUTCOMES)],
                how="inner",
                left_index=True,
                right_index=True,
                suffixes=("_a", "_b"),
            )
            for outcome in OUTCOMES:
                xa = joined[f"{outcome}_a"].astype(bool)
                xb = joined[f"{outcome}_b"].astype(bool)
                n = len(joined)
                a_only, b_only = int((xa & ~xb).sum()), int((~xa & xb).sum())
                rate_a = float(xa.mean()) if n else math.nan
                rate_b = float(xb.mean()) if n else math.nan
                rows.append(
                    {
                        "planner_a": a,
                        "planner_b": b,
                        "outcome": outcome,
                        "n_pairs": n,
                        "rate_a": rate_a,
                        "rate_b": rate_b,
                        "diff": rate_a - rate_b,
                        "a_only": a_only,
                        "b_only": b_only,
                        "mcnemar_p": mcnemar_exact_p(a_only, b_only),
                    }
                )
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def compute_statistics(out_dir: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The two tables of ``out_dir`` (from ``runs.csv`` and the manifest, when there),
    in memory: what :func:`write_statistics` writes, without writing anything.

    Returns
    -------
    (DataFrame, DataFrame)
        The summary and the comparison, columns ``SUMMARY_COLUMNS`` and
        ``COMPARISON_COLUMNS``.
    """
    out = Path(out_dir)
    if not (out / RUNS_CSV).is_file():
        raise ValueError(f"out: {out} has no {RUNS_CSV}")
    runs = _with_planner_param_columns(read_runs(out))
    manifest_path = out / MANIFEST_JSON
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        planners = list(manifest.get("planners") or [])
        bins = _bins_from_manifest(manifest)
    else:
        planners = list(dict.fromkeys(runs["planner"]))
        bins = _bins_from_data(runs)
    return summarize(runs, planners, bins), compare(runs, planners)


def write_statistics(out_dir: str | Path) -> tuple[Path, Path]:
    """Read ``runs.csv`` (and the manifest, when there) and write the two tables.

    Returns
    -------
    (Path, Path)
        ``summary.csv`` and ``comparison.csv``.
    """
    out = Path(out_dir)
    summary, comparison = compute_statistics(out)
    summary_path, comparison_path = out / SUMMARY_CSV, out / COMPARISON_CSV
    # whole files or none (a full disk leaves the previous tables in place)
    write_atomic(summary_path, summary.to_csv(index=False, na_rep=""))
    write_atomic(comparison_path, comparison.to_csv(index=False, na_rep=""))
    return summary_path, comparison_path
