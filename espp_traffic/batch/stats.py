"""Batch statistics: ``summary.csv`` and ``comparison.csv`` from ``runs.csv``.

Rates with 95 % Wilson score intervals per planner and per bin of every
swept parameter, quantiles of the continuous metrics, and paired comparisons
between planners (common random numbers pair run ``s00042-a`` with
``s00042-b``) with the exact McNemar test. :func:`write_statistics` needs only
the results folder, so it also works on partial results while a batch runs.

Both tables come from :class:`RunningStatistics`, which keeps running counts
per planner and bin and discordant-pair counts per planner pair as rows
arrive (a chunk at a time, in any order), so rates, intervals and the paired
tests cost O(groups) at the end; the quantiles are exact, from the ok rows'
metric values (kept per planner with one bin code per swept parameter).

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
* With ``references`` in the spec (read from the manifest; a folder without one
  has none), every summary row gains per reference, and for the regulation's
  formula ``r157_formula``, the collisions among the scenarios the reference
  survived and the collisions avoided where it did not (``preventable_by_<ref>_*``,
  ``beyond_<ref>_*``), and the comparison pairs every planner with the formula
  ("Preventability" below). A scenario is paired only when the reference's run
  of it is ok; the formula's verdict is the scenario's ``r157_formula_preventable``
  (from any of its rows that has one; a scenario without one counts in neither group).
* Exposure runs (rows with a ``driven_distance_km``; "Exposure" below): every summary
  row gains the distance driven, counts and rates per 1000 km of cut-in events,
  collisions, emergency stops and false emergencies with exact (Garwood) Poisson 95 %
  intervals, and collisions and emergency stops per cut-in event with Wilson
  intervals. Without such rows (every staged cut-in study) the table is as before.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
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
    iter_runs,
    read_runs,
    write_atomic,
)
from espp_traffic.batch.spec import (
    FORMULA_REFERENCE,
    PLANNER_PARAM_DOMAIN,
    RECORDED_CONTEXT,
    SCENARIO_DOMAINS,
    BatchSpec,
    FieldDomain,
    Normal,
    Uniform,
    swept_planner_parameters,
    truncation,
)
from espp_traffic.schema import OUTCOMES as RUN_OUTCOMES
from espp_traffic.schema import metric_columns

Z_95 = 1.959964
#: the largest smaller discordant count for which McNemar's p is summed exactly
MCNEMAR_EXACT_MAX = 5_000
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
    # the outcome column's closed set: counts and shares of every run of the group
    *[f"outcome_{o}_{kind}" for o in RUN_OUTCOMES for kind in ("n", "rate")],
    *[f"{m}_{q}" for m in metric_columns() for q in QUANTILES],
]
#: ``_GroupCounts`` columns: rows, ok rows, error rows, the ``OUTCOMES`` among the ok
#: rows, then one count per value of the ``outcome`` column (``RUN_OUTCOMES``)
_N_FIXED = 3 + len(OUTCOMES)
_N_COUNTS = _N_FIXED + len(RUN_OUTCOMES)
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

    computed in exact rational arithmetic while ``min(a, b) <=``
    :data:`MCNEMAR_EXACT_MAX` (the binomial terms by their recurrence, each
    step one big-integer product), and above that as ``2 * bdtr(min(a, b), m,
    1/2)`` (``scipy.special.bdtr``, the regularised incomplete beta function,
    relative error about 1e-13), where the exact sum would take seconds; ``1.0``
    when ``m = 0``.
    """
    for name, v in (("a_only", a_only), ("b_only", b_only)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name}: must be a non-negative integer, got {v!r}")
    a, b = int(a_only), int(b_only)
    m = a + b
    if m == 0:
        return 1.0
    k = min(a, b)
    if k > MCNEMAR_EXACT_MAX:
        from scipy.special import bdtr

        return float(min(1.0, 2.0 * float(bdtr(k, m, 0.5))))
    term = tail = 1  # binom(m, 0)
    for i in range(k):
        term = term * (m - i) // (i + 1)  # binom(m, i + 1), exact
        tail += term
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
    # a recorded spec: its bins are read even when it predates the friction bound
    spec = BatchSpec.model_validate(manifest["spec"], context={RECORDED_CONTEXT: True})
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


def _varies_only_through_mu(df: pd.DataFrame) -> set[str]:
    """The cutter's braking is recorded twice, ``cutter_decel_mps2 = cutter_decel_share
    mu g``: when one of the two is constant, the other varies only because ``mu`` does
    and is no swept parameter of its own (a folder without a manifest)."""
    pair = ("cutter_decel_mps2", "cutter_decel_share")
    if not all(c in df and df[c].notna().any() for c in pair):
        return set()
    constant = [c for c in pair if df[c].nunique() <= 1]
    return {c for c in pair if c not in constant} if constant else set()


def _bins_from_data(df: pd.DataFrame) -> list[_Bins]:
    numeric = {n: d.kind == "number" for n, d in SCENARIO_DOMAINS.items()}
    numeric |= {c: True for c in df.columns if c.startswith(PLANNER_PARAM_GROUP)}
    out = []
    derived = _varies_only_through_mu(df)
    for name, is_number in numeric.items():
        if name not in df or df[name].nunique() <= 1 or name in derived:
            continue
        edges = None
        if is_number:
            values = pd.to_numeric(df[name], errors="coerce").dropna()
            if values.nunique() > 10:
                edges = np.linspace(values.min(), values.max(), N_BINS + 1)
        out.append(_Bins(name, edges))
    return out


# --------------------------------------------------------------------------- running counts


class _GroupCounts:
    """Counts of one parameter's bins for one planner, by bin code: rows (any status),
    ok rows, error rows, among the ok ones collisions and safe stops, and the rows of
    every value of the ``outcome`` column."""

    __slots__ = ("counts",)

    def __init__(self) -> None:
        self.counts = np.zeros((0, _N_COUNTS), dtype=np.int64)

    def add(
        self,
        codes: np.ndarray,
        ok: np.ndarray,
        error: np.ndarray,
        outcomes: np.ndarray,
        outcome_hot: np.ndarray,
    ) -> None:
        keep = codes >= 0
        if not keep.any():
            return
        codes = codes[keep]
        size = int(codes.max()) + 1
        if size > len(self.counts):
            grown = np.zeros((size, _N_COUNTS), dtype=np.int64)
            grown[: len(self.counts)] = self.counts
            self.counts = grown
        cols = [np.ones(len(codes), dtype=np.int64), ok[keep], error[keep]]
        cols += [outcomes[keep, j] & ok[keep] for j in range(len(OUTCOMES))]
        cols += [outcome_hot[keep, j] for j in range(len(RUN_OUTCOMES))]
        for c, values in enumerate(cols):
            self.counts[:, c] += np.bincount(codes, weights=values, minlength=len(self.counts))[
                : len(self.counts)
            ].astype(np.int64)


class _BinCoder:
    """Turns one swept parameter's column into bin codes (``-1``: in no bin).

    Intervals (``edges``) have fixed codes ``0..N_BINS-1``; bins by value get a
    code per distinct value in order of first appearance, and are sorted by
    value when the table is written.
    """

    def __init__(self, bins: _Bins) -> None:
        self.bins = bins
        self.keys: list[Any] = []
        self._codes: dict[Any, int] = {}

    def codes(self, chunk: pd.DataFrame) -> np.ndarray:
        b = self.bins
        if b.name not in chunk:
            return np.full(len(chunk), -1, dtype=np.int64)
        col = chunk[b.name]
        if b.edges is not None:
            values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
            idx = np.clip(np.searchsorted(b.edges, values, side="right") - 1, 0, N_BINS - 1)
            return np.where(np.isfinite(values), idx, -1).astype(np.int64)
        raw = pd.to_numeric(col, errors="coerce") if b.numeric else col
        out = np.empty(len(chunk), dtype=np.int64)
        for r, v in enumerate(raw.tolist()):
            if v is None or (isinstance(v, float) and math.isnan(v)):
                out[r] = -1
                continue
            key = float(v) if b.numeric else v
            code = self._codes.get(key)
            if code is None:
                code = self._codes[key] = len(self.keys)
                self.keys.append(key)
            out[r] = code
        return out

    def labelled(self, present: np.ndarray) -> list[tuple[str, float | None, float | None, int]]:
        """``(label, low, high, code)`` of the bins a planner's table lists, in order."""
        b = self.bins
        if b.edges is not None:
            out: list[tuple[str, float | None, float | None, int]] = []
            for code in range(len(b.edges) - 1):
                lo, hi = float(b.edges[code]), float(b.edges[code + 1])
                close = "]" if code == len(b.edges) - 2 else ")"
                out.append((f"[{_fmt(lo)}, {_fmt(hi)}{close}", lo, hi, code))
            return out
        codes = [c for c in range(len(self.keys)) if c < len(present) and present[c]]
        codes.sort(key=lambda c: self.keys[c])
        if b.numeric:
            return [(_fmt(self.keys[c]), self.keys[c], self.keys[c], c) for c in codes]
        return [(str(self.keys[c]), None, None, c) for c in codes]


class _PlannerState:
    """One planner's running counts and, for the quantiles, its ok rows' metric values
    with their bin codes (appended a chunk at a time)."""

    def __init__(self, n_bins: int) -> None:
        self.all = _GroupCounts()
        self.groups = [_GroupCounts() for _ in range(n_bins)]
        self.values: list[list[np.ndarray]] = [[] for _ in metric_columns()]
        self.codes: list[list[np.ndarray]] = [[] for _ in range(n_bins)]
        #: the ok rows' exposure facts (:data:`_EXPOSURE_FACTS`), aligned with ``codes``
        self.exposure: list[np.ndarray] = []


class RunningStatistics:
    """``summary.csv`` and ``comparison.csv`` kept current as rows arrive.

    :meth:`add` takes rows (a DataFrame with :func:`~espp_traffic.batch.sink.read_runs`'s
    columns, any number at a time, in any order, each run id once) and updates

    * per planner and bin: rows, ok rows, errors, collisions and safe stops, so
      rates and Wilson intervals need only these counts;
    * per planner pair and outcome: paired runs and the discordant counts
      (a scenario's rows are held only until every planner's row has come);
    * per planner and metric: the ok rows' values (8 bytes a value) with one bin
      code per swept parameter (8 bytes), from which :meth:`summary` takes the
      exact quantiles (numpy's default, linear), so the tables are the same as
      those computed from the whole ``runs.csv`` at once.

    ``planners`` orders the tables; rows of other planners are not counted.
    ``references`` (those of ``planners`` that are a spec's reference drivers) add,
    per planner, reference and bin, the preventable and beyond counts (and those of
    the regulation's formula) of :class:`_Preventability`: the summary's
    ``preventable_by_<ref>_*`` and ``beyond_<ref>_*`` columns and the comparison's
    rows against ``r157_formula``; without references the tables are as before.
    """

    def __init__(
        self, planners: list[str], bins: list[_Bins], references: Sequence[str] = ()
    ) -> None:
        self.planners = list(planners)
        self._prevent = _Preventability(self.planners, list(references), len(bins))
        self._coders = [_BinCoder(b) for b in bins]
        self._state = {p: _PlannerState(len(bins)) for p in self.planners}
        self._pos = {p: k for k, p in enumerate(self.planners)}
        #: some ok row had a driven distance: the summary carries the exposure columns
        self.exposure = False
        npl = len(self.planners)
        # [a, b, outcome, (pairs, a true, b true, a only, b only)] of complete scenarios
        self._pairs = np.zeros((npl, npl, len(OUTCOMES), 5), dtype=np.int64)
        # rows of scenarios some planner's row has not come for yet: scenario index,
        # planner position, outcome bits (bit o: OUTCOMES[o]) or -1 for a row not ok
        empty = np.empty(0, dtype=np.int64)
        self._open = (empty, empty, empty)

    def add(self, runs: pd.DataFrame) -> None:
        """Count ``runs`` (typed rows; a swept planner parameter is read from the
        ``planner_params`` JSON column when its own column is absent)."""
        if not len(runs):
            return
        wanted = [c.bins.name for c in self._coders if c.bins.name.startswith(PLANNER_PARAM_GROUP)]
        if any(name not in runs for name in wanted) and "planner_params" in runs:
            runs = _with_planner_param_columns(runs)
        codes = [c.codes(runs) for c in self._coders]
        status = runs["status"].to_numpy()
        ok_all = status == "ok"
        error_all = status == "error"
        outcomes_all = np.column_stack([runs[o].astype(bool).to_numpy() for o in OUTCOMES])
        hot_all = _outcome_one_hot(runs)
        facts_all = _exposure_facts(runs)
        self.exposure |= bool(np.isfinite(facts_all[ok_all, 0]).any())
        planner_col = runs["planner"].to_numpy()
        for p, state in self._state.items():
            sel = planner_col == p
            if not sel.any():
                continue
            ok, error, outs, hot = ok_all[sel], error_all[sel], outcomes_all[sel], hot_all[sel]
            state.all.add(np.zeros(int(sel.sum()), dtype=np.int64), ok, error, outs, hot)
            for g, group_codes in enumerate(codes):
                state.groups[g].add(group_codes[sel], ok, error, outs, hot)
                state.codes[g].append(group_codes[sel][ok])
            sub = runs.loc[sel]
            for m, metric in enumerate(metric_columns()):
                state.values[m].append(sub[metric].to_numpy(dtype=float)[ok])
            state.exposure.append(facts_all[sel][ok])
        self._pair(runs["scenario_index"].to_numpy(), planner_col, ok_all, outcomes_all)
        self._prevent.add(runs, ok_all, codes)

    def _pair(
        self, index: np.ndarray, planner: np.ndarray, ok: np.ndarray, outcomes: np.ndarray
    ) -> None:
        pos = np.array([self._pos.get(p, -1) for p in planner.tolist()], dtype=np.int64)
        bits = np.where(ok, outcomes.astype(np.int64) @ (1 << np.arange(len(OUTCOMES))), -1)
        keep = pos >= 0
        held_index, held_pos, held_bits = self._open
        index = np.concatenate([held_index, index.astype(np.int64)[keep]])
        pos = np.concatenate([held_pos, pos[keep]])
        bits = np.concatenate([held_bits, bits[keep]])
        scenarios, matrix = _pair_matrix(index, pos, bits, len(self.planners))
        complete = (matrix != _ABSENT).all(axis=1)
        self._pairs += _pair_counts(matrix[complete])
        held = np.isin(index, scenarios[~complete])
        self._open = (index[held], pos[held], bits[held])

    def summary(self) -> pd.DataFrame:
        """One row per planner and group (see ``docs/results-schema.md``)."""
        prevent = self._prevent.final()
        exposure = exposure_columns() if self.exposure else []
        rows = []
        for planner, state in self._state.items():
            values = [_joined(v) for v in state.values]
            facts = (
                np.concatenate(state.exposure)
                if state.exposure
                else np.empty((0, len(_EXPOSURE_FACTS)))
            )
            rows.append(
                {
                    "planner": planner,
                    "group": "all",
                    "bin": "all",
                    "bin_low": None,
                    "bin_high": None,
                }
                | _stats_row(state.all.counts, 0, values)
                | prevent.row(planner, 0, 0)
                | (_exposure_row(facts) if exposure else {})
            )
            for g, coder in enumerate(self._coders):
                counts = state.groups[g].counts
                codes = _joined(state.codes[g], np.int64)
                order = np.argsort(codes, kind="stable")  # each bin's values contiguous
                by_code = [v[order] for v in values]
                facts_by_code = facts[order]
                sorted_codes = codes[order]
                for label, lo, hi, code in coder.labelled(counts[:, 0] > 0):
                    first, last = np.searchsorted(sorted_codes, [code, code + 1])
                    rows.append(
                        {"planner": planner, "group": coder.bins.name, "bin": label}
                        | {"bin_low": lo, "bin_high": hi}
                        | _stats_row(counts, code, [v[first:last] for v in by_code])
                        | prevent.row(planner, g + 1, code)
                        | (_exposure_row(facts_by_code[first:last]) if exposure else {})
                    )
        return pd.DataFrame(rows, columns=[*SUMMARY_COLUMNS, *prevent.columns(), *exposure])

    def comparison(self) -> pd.DataFrame:
        """Paired comparison of every pair of planners on every outcome."""
        pairs = self._pairs + _pair_counts(_pair_matrix(*self._open, len(self.planners))[1])
        rows = []
        for a_pos, a in enumerate(self.planners):
            for b_pos in range(a_pos + 1, len(self.planners)):
                for o, outcome in enumerate(OUTCOMES):
                    n, k_a, k_b, a_only, b_only = (int(v) for v in pairs[a_pos, b_pos, o])
                    rate_a = k_a / n if n else math.nan
                    rate_b = k_b / n if n else math.nan
                    rows.append(
                        {
                            "planner_a": a,
                            "planner_b": self.planners[b_pos],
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
        rows += self._prevent.final().formula_comparison()
        return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def _outcome_one_hot(runs: pd.DataFrame) -> np.ndarray:
    """One column per value of the ``outcome`` column (``RUN_OUTCOMES``), 1 where a row
    has it. A row without an outcome (an ok row of a file older than the column) has
    none: it counts in ``n`` but in no ``outcome_*_n``."""
    hot = np.zeros((len(runs), len(RUN_OUTCOMES)), dtype=np.int64)
    if "outcome" not in runs:
        return hot
    col = runs["outcome"].to_numpy(dtype=object)
    for j, name in enumerate(RUN_OUTCOMES):
        hot[:, j] = col == name
    return hot


_ABSENT = -2


def _pair_matrix(
    index: np.ndarray, pos: np.ndarray, bits: np.ndarray, n_planners: int
) -> tuple[np.ndarray, np.ndarray]:
    """The distinct scenario indices and, per scenario and planner, the row's outcome
    bits (``-1``: not ok, ``_ABSENT``: no row)."""
    scenarios, slot = np.unique(index, return_inverse=True)
    matrix = np.full((len(scenarios), n_planners), _ABSENT, dtype=np.int64)
    matrix[slot, pos] = bits
    return scenarios, matrix


def _pair_counts(matrix: np.ndarray) -> np.ndarray:
    """Per planner pair ``a < b`` and outcome: runs paired (both ok), ``a`` true,
    ``b`` true, ``a`` only, ``b`` only."""
    npl = matrix.shape[1]
    out = np.zeros((npl, npl, len(OUTCOMES), 5), dtype=np.int64)
    ok = matrix >= 0
    for a in range(npl):
        for b in range(a + 1, npl):
            both = ok[:, a] & ok[:, b]
            for o in range(len(OUTCOMES)):
                xa = both & ((matrix[:, a] >> o) & 1).astype(bool)
                xb = both & ((matrix[:, b] >> o) & 1).astype(bool)
                out[a, b, o] = (both.sum(), xa.sum(), xb.sum(), (xa & ~xb).sum(), (xb & ~xa).sum())
    return out


def _joined(parts: list[np.ndarray], dtype: Any = float) -> np.ndarray:
    return np.concatenate(parts) if parts else np.empty(0, dtype=dtype)


def _stats_row(counts: np.ndarray, code: int, values: list[np.ndarray]) -> dict[str, Any]:
    """A summary row: bin ``code``'s counts, rates and intervals, and the quantiles of
    its ok rows' ``values`` (one array per metric, NaN where undefined)."""
    cells = [int(v) for v in counts[code]] if code < len(counts) else [0] * _N_COUNTS
    rows, n, n_error = cells[:3]
    row: dict[str, Any] = {"n": n, "n_error": n_error}
    for outcome, k in zip(OUTCOMES, cells[3:_N_FIXED], strict=True):
        low, high = wilson_interval(k, n)
        row[f"{outcome}_rate"] = k / n if n else math.nan
        row[f"{outcome}_ci_low"], row[f"{outcome}_ci_high"] = low, high
    for name, k in zip(RUN_OUTCOMES, cells[_N_FIXED:], strict=True):
        row[f"outcome_{name}_n"] = k
        row[f"outcome_{name}_rate"] = k / rows if rows else math.nan
    for metric, group_values in zip(metric_columns(), values, strict=True):
        sel = group_values[~np.isnan(group_values)]
        qs = np.quantile(sel, list(QUANTILES.values())) if len(sel) else [math.nan] * 3
        for q, v in zip(QUANTILES, qs, strict=True):
            row[f"{metric}_{q}"] = float(v)
    return row


# --------------------------------------------------------------------------- preventability
#
# A batch whose spec names ``references`` (reference drivers, UN R157's careful driver
# among them) runs them on every scenario like a planner. Scenario ``i`` is
# *preventable by* reference ``R`` when R's run of it is ok and did not collide; it is
# *beyond* R when R's run is ok and collided (R's run not ok: neither). By the
# regulation's formula (the pseudo-reference :data:`FORMULA_REFERENCE`) the verdict is the
# scenario's ``r157_formula_preventable``, which every row of it that reached the lane
# intrusion carries (a run that collided before has none; no row with one: neither).
# Per planner, reference and bin the counts are: ok runs of the planner on preventable
# scenarios and its collisions there, ok runs on scenarios beyond the reference and the
# collisions it avoided there.

#: the run column holding the regulation's verdict of the cut-in (True: preventable)
FORMULA_COLUMN = "r157_formula_preventable"
#: the four counts per planner, reference and bin
_PREVENT_COUNTS = ("preventable_n", "preventable_collisions", "beyond_n", "beyond_avoided")


def preventability_columns(reference: str) -> list[str]:
    """The ``summary.csv`` columns of one reference (``docs/results-schema.md``)."""
    pre, beyond = f"preventable_by_{reference}", f"beyond_{reference}"
    return [
        f"{pre}_n",
        f"{pre}_collisions",
        f"{pre}_collision_rate",
        f"{pre}_collision_ci_low",
        f"{pre}_collision_ci_high",
        f"{beyond}_n",
        f"{beyond}_avoided",
        f"{beyond}_avoided_rate",
        f"{beyond}_avoided_ci_low",
        f"{beyond}_avoided_ci_high",
    ]


def summary_columns(header: Sequence[str]) -> tuple[list[str], list[str]]:
    """The columns of a ``summary.csv`` with this header and, of those, the preventability
    and exposure counts (integers): :data:`SUMMARY_COLUMNS`, then
    :func:`preventability_columns` of every reference the header names (a
    ``preventable_by_<ref>_n`` column), in its order, then :func:`exposure_columns` when
    it has ``exposure_km``."""
    prefix, suffix = "preventable_by_", "_n"
    named = [c for c in header if c.startswith(prefix) and c.endswith(suffix)]
    refs = [c[len(prefix) : -len(suffix)] for c in named]
    extra = [c for ref in refs for c in preventability_columns(ref)]
    counts = [c for c in extra if c.endswith(("_n", "_collisions", "_avoided"))]
    if EXPOSURE_KM in header:  # a summary of exposure runs
        extra += exposure_columns()
        counts += [c for c in exposure_columns() if c.endswith("_n")]
    return [*SUMMARY_COLUMNS, *extra], counts


def _verdicts(col: pd.Series) -> np.ndarray:
    """A boolean column that may be empty as ``1`` (true), ``0`` (false), ``-1`` (empty)."""
    out = np.full(len(col), -1, dtype=np.int64)
    if col.dtype == bool:
        return col.to_numpy().astype(np.int64)
    out[col.isin([False]).to_numpy()] = 0  # 0 and 0.0 too; None and NaN match neither
    out[col.isin([True]).to_numpy()] = 1
    return out


def _add_counts(target: np.ndarray, codes: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``target[code] += values`` (rows ``(n, 4)``) with ``target`` grown to the largest code;
    a code ``-1`` is in no bin."""
    keep = codes >= 0
    if not keep.any():
        return target
    codes, values = codes[keep], values[keep]
    size = max(len(target), int(codes.max()) + 1)
    if size > len(target):
        target = np.concatenate([target, np.zeros((size - len(target), 4), dtype=np.int64)])
    for c in range(4):
        target[:, c] += np.bincount(codes, weights=values[:, c], minlength=size).astype(np.int64)
    return target


class _Preventability:
    """The preventability counts of :class:`RunningStatistics` (nothing without references).

    ``counts[g][p][r]`` is an ``(n_codes, 4)`` array of :data:`_PREVENT_COUNTS` for group
    ``g`` (0: ``all``, ``1 + j``: swept parameter ``j``), planner ``p`` and reference ``r``
    (the references, then the formula). The paired counts need every planner's row of a
    scenario; a scenario's rows (scenario index, planner position, collision bit or -1,
    bin codes) are held until the last one comes, as for the comparison.
    """

    def __init__(self, planners: list[str], references: list[str], n_groups: int) -> None:
        self.planners = planners
        self.references = [r for r in references if r in planners]
        self.names = [*self.references, FORMULA_REFERENCE] if self.references else []
        self._ref_pos = [planners.index(r) for r in self.references]
        self.n_groups = n_groups
        empty = np.zeros((0, 4), dtype=np.int64)
        self.counts = [
            [[empty.copy() for _ in self.names] for _ in planners] for _ in range(n_groups + 1)
        ]
        none = np.empty(0, dtype=np.int64)
        self._open = (none, none, none, np.empty((0, n_groups), dtype=np.int64), none)

    def copy(self) -> _Preventability:
        out = _Preventability.__new__(_Preventability)
        out.__dict__.update(self.__dict__)
        out.counts = [[[c.copy() for c in per_p] for per_p in per_g] for per_g in self.counts]
        return out

    def add(self, runs: pd.DataFrame, ok: np.ndarray, codes: list[np.ndarray]) -> None:
        if not self.names:
            return
        # each row's planner position, -1 for a planner not listed
        pos = pd.Categorical(runs["planner"], categories=self.planners).codes.astype(np.int64)
        collided = runs["collision"].astype(bool).to_numpy()
        group_codes = np.column_stack(
            [np.zeros(len(runs), dtype=np.int64), *codes]
        )  # column 0: the "all" group
        # the reference drivers: paired by scenario, counted once every row has come
        # (the formula's verdict too: a run that collided before the lane intrusion has
        # none, and the scenario's verdict is the one its other rows carry)
        keep = pos >= 0
        bits = np.where(ok, collided.astype(np.int64), -1)
        formula = (
            _verdicts(runs[FORMULA_COLUMN])
            if FORMULA_COLUMN in runs
            else np.full(len(runs), -1, dtype=np.int64)
        )
        held_index, held_pos, held_bits, held_codes, held_formula = self._open
        index = np.concatenate(
            [held_index, runs["scenario_index"].to_numpy().astype(np.int64)[keep]]
        )
        pos_all = np.concatenate([held_pos, pos[keep]])
        bits_all = np.concatenate([held_bits, bits[keep]])
        codes_all = np.concatenate([held_codes, group_codes[keep, 1:]])
        formula_all = np.concatenate([held_formula, formula[keep]])
        matrix, scen_codes, scen_formula, slot = self._scenarios(
            index, pos_all, bits_all, codes_all, formula_all
        )
        complete = (matrix != _ABSENT).all(axis=1)
        self._count_pairs(matrix[complete], scen_codes[complete], scen_formula[complete])
        held = ~complete[slot]
        self._open = (
            index[held],
            pos_all[held],
            bits_all[held],
            codes_all[held],
            formula_all[held],
        )

    def _scenarios(
        self,
        index: np.ndarray,
        pos: np.ndarray,
        bits: np.ndarray,
        codes: np.ndarray,
        formula: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rows to one row per scenario: the planners' collision bits, the bin codes, the
        formula's verdict (the largest of its rows': -1 only when no row has one) and
        each row's scenario slot."""
        scenarios, slot = np.unique(index, return_inverse=True)
        matrix = np.full((len(scenarios), len(self.planners)), _ABSENT, dtype=np.int64)
        matrix[slot, pos] = bits
        scen_codes = np.zeros((len(scenarios), self.n_groups + 1), dtype=np.int64)
        scen_codes[slot, 1:] = codes  # the same for every row of a scenario
        scen_formula = np.full(len(scenarios), -1, dtype=np.int64)
        np.maximum.at(scen_formula, slot, formula)
        return matrix, scen_codes, scen_formula, slot

    def _count_pairs(
        self, matrix: np.ndarray, scen_codes: np.ndarray, scen_formula: np.ndarray
    ) -> None:
        f = len(self.names) - 1  # the formula, after the references
        prev_f = scen_formula == 1
        for p in range(len(self.planners)):
            mine = matrix[:, p]
            sel = (mine >= 0) & (scen_formula >= 0)
            coll = mine == 1
            values = np.column_stack(
                [sel & prev_f, sel & prev_f & coll, sel & ~prev_f, sel & ~prev_f & ~coll]
            ).astype(np.int64)
            for g in range(self.n_groups + 1):
                self.counts[g][p][f] = _add_counts(self.counts[g][p][f], scen_codes[:, g], values)
        for r, ref_pos in enumerate(self._ref_pos):
            ref = matrix[:, ref_pos]
            for p in range(len(self.planners)):
                mine = matrix[:, p]
                both = (mine >= 0) & (ref >= 0)
                prev, beyond, coll = both & (ref == 0), both & (ref == 1), mine == 1
                values = np.column_stack([prev, prev & coll, beyond, beyond & ~coll])
                values = values.astype(np.int64)
                for g in range(self.n_groups + 1):
                    self.counts[g][p][r] = _add_counts(
                        self.counts[g][p][r], scen_codes[:, g], values
                    )

    def final(self) -> _Preventability:
        """The counts with the held (incomplete) scenarios' pairs counted too, as a copy."""
        out = self.copy()
        if not self.names or not len(self._open[0]):
            return out
        matrix, scen_codes, scen_formula, _ = self._scenarios(*self._open)
        out._count_pairs(matrix, scen_codes, scen_formula)
        return out

    def columns(self) -> list[str]:
        return [c for name in self.names for c in preventability_columns(name)]

    def _get(self, p: int, r: int, g: int, code: int) -> list[int]:
        counts = self.counts[g][p][r]
        return [int(v) for v in counts[code]] if code < len(counts) else [0, 0, 0, 0]

    def row(self, planner: str, g: int, code: int) -> dict[str, Any]:
        """The preventability cells of one summary row (none without references)."""
        out: dict[str, Any] = {}
        if not self.names:
            return out
        p = self.planners.index(planner)
        for r, name in enumerate(self.names):
            n_prev, k_prev, n_beyond, k_beyond = self._get(p, r, g, code)
            cells = [n_prev, k_prev, k_prev / n_prev if n_prev else math.nan]
            cells += [*wilson_interval(k_prev, n_prev), n_beyond, k_beyond]
            cells += [k_beyond / n_beyond if n_beyond else math.nan]
            cells += wilson_interval(k_beyond, n_beyond)
            out |= dict(zip(preventability_columns(name), cells, strict=True))
        return out

    def formula_comparison(self) -> list[dict[str, Any]]:
        """``comparison.csv`` rows of every planner against the regulation's formula: the
        formula "collides" where it calls the cut-in not preventable."""
        if not self.names:
            return []
        rows = []
        f = len(self.names) - 1
        for p, planner in enumerate(self.planners):
            n_prev, k_prev, n_beyond, k_beyond = self._get(p, f, 0, 0)
            n = n_prev + n_beyond
            collided = k_prev + (n_beyond - k_beyond)
            rate_a = collided / n if n else math.nan
            rate_b = n_beyond / n if n else math.nan
            rows.append(
                {
                    "planner_a": planner,
                    "planner_b": FORMULA_REFERENCE,
                    "outcome": "collision",
                    "n_pairs": n,
                    "rate_a": rate_a,
                    "rate_b": rate_b,
                    "diff": rate_a - rate_b,
                    "a_only": k_prev,
                    "b_only": k_beyond,
                    "mcnemar_p": mcnemar_exact_p(k_prev, k_beyond),
                }
            )
        return rows


def _manifest_references(manifest: dict[str, Any], planners: list[str]) -> list[str]:
    """The spec's ``references`` (those among the manifest's planners); none without one."""
    spec = manifest.get("spec") if isinstance(manifest, dict) else None
    refs = spec.get("references") if isinstance(spec, dict) else None
    return [r for r in refs or [] if r in planners]


def preventability(runs: pd.DataFrame, references: Sequence[str]) -> pd.DataFrame:
    """Per scenario: ``preventable_by_<ref>`` for every reference and the regulation's
    ``r157_formula_preventable`` (when the runs have it), indexed by ``scenario_index``.

    ``preventable_by_<ref>`` is True when the reference's run of the scenario is ok and did
    not collide, False when it is ok and collided, and empty (``pd.NA``) when the reference
    has no ok run of it. The formula's verdict is the scenario's: every planner's row that
    reached the lane intrusion carries the cut-in's own value (true if any says true).
    """
    scenarios = pd.Index(sorted(set(runs["scenario_index"].tolist())), name="scenario_index")
    out = pd.DataFrame(index=scenarios)
    ok = runs[runs["status"] == "ok"]
    for ref in references:
        mine = ok[ok["planner"] == ref].drop_duplicates("scenario_index")
        verdict = pd.Series(
            ~mine["collision"].astype(bool).to_numpy(), index=mine["scenario_index"].to_numpy()
        )
        out[f"preventable_by_{ref}"] = verdict.reindex(scenarios).astype("boolean")
    if FORMULA_COLUMN in runs:
        codes = pd.Series(_verdicts(runs[FORMULA_COLUMN]), index=runs["scenario_index"].to_numpy())
        best = codes.groupby(level=0).max().reindex(scenarios, fill_value=-1)
        formula = pd.array([None if c < 0 else bool(c) for c in best], dtype="boolean")
        out[FORMULA_COLUMN] = pd.Series(formula, index=scenarios)
    return out


# --------------------------------------------------------------------------- exposure
#
# An exposure run drives a distance through traffic (a run ends at a collision, a stop or
# after its distance) and records ``driven_distance_km`` and ``cutin_events_n`` (the cut-ins
# into its lane ahead), and ``false_emergency`` (an emergency without a preventable
# conflict). Over the ok rows of a planner and bin that have a distance, with the exposure
# ``E = sum driven_distance_km``:
#
# * counts ``k`` and rates ``1000 k / E`` per 1000 km, each with the exact (Garwood 1936)
#   Poisson interval ``[chi2(a/2; 2k) / 2, chi2(1 - a/2; 2k + 2) / 2] * 1000 / E``, a = 0.05
#   (lower end 0 for k = 0), of: cut-in events (the sum of ``cutin_events_n``), collisions
#   (rows with ``collision``), emergency stops (``espp_triggered`` and ``end_reason =
#   standstill``) and false emergencies (``false_emergency`` true);
# * per cut-in event: collisions and emergency stops of the runs that had at least one
#   event, over the events, with Wilson intervals (a run ends at its first collision or
#   stop, so there are never more of them than events).
#
# No exposure (no such row in the bin): the rates and their intervals are empty. The
# exposure is summed with ``math.fsum`` (correctly rounded, so independent of the order
# in which rows arrive).

#: the run column an exposure run's distance is in (km); a row without it is no exposure run
DISTANCE_COLUMN = "driven_distance_km"
#: the run column of the cut-in events of an exposure run
EVENTS_COLUMN = "cutin_events_n"
#: the run column marking an emergency without a preventable conflict
FALSE_EMERGENCY_COLUMN = "false_emergency"
#: ``summary.csv`` column of the distance driven: its presence marks an exposure summary
EXPOSURE_KM = "exposure_km"
#: the counts with rates per 1000 km, as ``summary.csv`` names them
EXPOSURE_COUNTS = ("cutin_events", "collisions", "emergency_stops", "false_emergencies")
#: the counts with rates per cut-in event
PER_EVENT_COUNTS = ("collisions", "emergency_stops")
EXPOSURE_ALPHA = 0.05
#: per ok row: distance (NaN: no exposure run), events, collision, emergency stop, false
#: emergency
_EXPOSURE_FACTS = ("distance_km", "events", "collision", "emergency_stop", "false_emergency")


def garwood_interval(k: int, exposure: float, alpha: float = EXPOSURE_ALPHA) -> tuple[float, float]:
    """Exact (Garwood) ``1 - alpha`` interval of a Poisson rate, ``k`` events in ``exposure``.

    .. math::

        \\Big[\\tfrac{1}{2}\\chi^2_{\\alpha/2}(2k),\\;
              \\tfrac{1}{2}\\chi^2_{1-\\alpha/2}(2k + 2)\\Big] / E

    (Garwood 1936), computed as the inverse regularised incomplete gamma function,
    ``chi2.ppf(p, 2k) / 2 = gammaincinv(k, p)``; the lower end is 0 for ``k = 0``.

    Raises
    ------
    ValueError
        Unless ``k >= 0`` is an integer, ``exposure > 0`` and ``0 < alpha < 1``.
    """
    from scipy.special import gammaincinv

    if isinstance(k, bool) or int(k) != k or k < 0:
        raise ValueError(f"k: must be a non-negative integer, got {k!r}")
    if not (math.isfinite(exposure) and exposure > 0.0):
        raise ValueError(f"exposure: must be a positive number, got {exposure!r}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha: must lie in (0, 1), got {alpha!r}")
    k = int(k)
    low = 0.0 if k == 0 else float(gammaincinv(k, alpha / 2.0))
    high = float(gammaincinv(k + 1, 1.0 - alpha / 2.0))
    return low / exposure, high / exposure


def exposure_columns() -> list[str]:
    """The ``summary.csv`` columns of an exposure summary (``docs/results-schema.md``)."""
    cols = [EXPOSURE_KM]
    for name in EXPOSURE_COUNTS:
        rate = f"{name}_per_1000km"
        cols += [f"{name}_n", rate, f"{rate}_ci_low", f"{rate}_ci_high"]
    for name in PER_EVENT_COUNTS:
        rate = f"{name}_per_event"
        cols += [f"{name}_with_events_n", rate, f"{rate}_ci_low", f"{rate}_ci_high"]
    return cols


def _exposure_facts(runs: pd.DataFrame) -> np.ndarray:
    """Per row the :data:`_EXPOSURE_FACTS` (distance NaN when the row has none)."""
    n = len(runs)
    out = np.zeros((n, len(_EXPOSURE_FACTS)), dtype=float)
    if DISTANCE_COLUMN not in runs:
        out[:, 0] = math.nan
        return out
    out[:, 0] = pd.to_numeric(runs[DISTANCE_COLUMN], errors="coerce").to_numpy(dtype=float)
    if EVENTS_COLUMN in runs:
        events = pd.to_numeric(runs[EVENTS_COLUMN], errors="coerce").to_numpy(dtype=float)
        out[:, 1] = np.nan_to_num(events, nan=0.0)
    out[:, 2] = runs["collision"].astype(bool).to_numpy()
    stop = runs["end_reason"].to_numpy(dtype=object) == "standstill"
    out[:, 3] = runs["espp_triggered"].astype(bool).to_numpy() & stop
    if FALSE_EMERGENCY_COLUMN in runs:
        out[:, 4] = _verdicts(runs[FALSE_EMERGENCY_COLUMN]) == 1
    return out


def _exposure_row(facts: np.ndarray) -> dict[str, Any]:
    """The exposure cells of one summary row from its ok rows' facts."""
    facts = facts[np.isfinite(facts[:, 0])]
    exposure = math.fsum(facts[:, 0].tolist())
    events = facts[:, 1]
    with_events = events > 0
    counts = {
        "cutin_events": round(math.fsum(events.tolist())),
        "collisions": int(facts[:, 2].sum()),
        "emergency_stops": int(facts[:, 3].sum()),
        "false_emergencies": int(facts[:, 4].sum()),
    }
    row: dict[str, Any] = {EXPOSURE_KM: exposure}
    for name in EXPOSURE_COUNTS:
        k = counts[name]
        rate = f"{name}_per_1000km"
        row[f"{name}_n"] = k
        if exposure > 0.0:
            low, high = garwood_interval(k, exposure / 1000.0)
            row[rate], row[f"{rate}_ci_low"], row[f"{rate}_ci_high"] = (
                k / (exposure / 1000.0),
                low,
                high,
            )
        else:
            row[rate] = row[f"{rate}_ci_low"] = row[f"{rate}_ci_high"] = math.nan
    n_events = counts["cutin_events"]
    for name, col in (("collisions", 2), ("emergency_stops", 3)):
        k = int(facts[with_events, col].sum())
        rate = f"{name}_per_event"
        row[f"{name}_with_events_n"] = k
        row[rate] = k / n_events if n_events else math.nan
        row[f"{rate}_ci_low"], row[f"{rate}_ci_high"] = wilson_interval(k, n_events)
    return row


#: rows counted at a time when the tables are computed from a whole ``runs.csv``
CHUNK_ROWS = 50_000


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
    manifest_path = out / MANIFEST_JSON
    if manifest_path.is_file():  # the bins are the spec's: the rows are read a chunk at a time
        manifest: dict[str, Any] = json.loads(manifest_path.read_text(encoding="utf-8"))
        planners = list(manifest.get("planners") or [])
        stats = RunningStatistics(
            planners, _bins_from_manifest(manifest), _manifest_references(manifest, planners)
        )
        for chunk in iter_runs(out, CHUNK_ROWS):
            stats.add(chunk)
        return stats.summary(), stats.comparison()
    # no manifest: the bins come from the values of every row, so all are read first
    runs = _with_planner_param_columns(read_runs(out))
    planners = list(dict.fromkeys(runs["planner"]))
    stats = RunningStatistics(planners, _bins_from_data(runs), [])
    for start in range(0, len(runs), CHUNK_ROWS):
        stats.add(runs.iloc[start : start + CHUNK_ROWS])
    return stats.summary(), stats.comparison()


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
    from espp_traffic.batch.sensitivity import write_sensitivity

    write_sensitivity(out)  # sensitivity.csv of a saltelli design; nothing otherwise
    return summary_path, comparison_path
