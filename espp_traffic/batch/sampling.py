"""Expand a batch spec into runs: grid, random or Latin-hypercube scenarios.

A *scenario* is one assignment of every scenario (and planner) parameter; a
*run* is a scenario with one planner. :func:`expand` returns, for each
scenario index ``i`` and each planner in the spec's order, ``(i, RunSpec)``
with ``run_id = f"s{i:05d}-{planner}"``.

Common random numbers
    Every planner gets exactly the same scenario and the same per-run seed for a
    given scenario index, so planners are compared on paired runs.

Seeds
    All randomness derives from the master seed through
    ``numpy.random.SeedSequence(master, spawn_key=(stream, ...))``: the run seed
    of scenario ``i`` is ``SeedSequence(master, spawn_key=(2, i))`` reduced to
    31 bits, the draws of random scenario ``i`` come from
    ``SeedSequence(master, spawn_key=(0, i))``, and the LHS permutations from
    ``SeedSequence(master, spawn_key=(1,))``. Nothing depends on worker count
    or execution order; a random batch with a larger ``n`` keeps the first
    scenarios of a smaller one.

Sampling
    For each varying dimension ``j`` (scenario fields in ``ScenarioParams``
    order, then planner parameters sorted by name) a unit number
    ``u_ij in [0, 1)`` is drawn and mapped through the inverse CDF:
    uniform ``low + u (high - low)``; truncated normal
    ``mean + sd * Phi^-1(Phi(a) + u (Phi(b) - Phi(a)))`` with
    ``a, b = (low - mean)/sd, (high - mean)/sd``; choice
    ``values[floor(u * k)]``. ``random`` draws ``u_ij`` independently; ``lhs``
    sets ``u_ij = (pi_j(i) + v_ij) / n`` with ``pi_j`` a random permutation of
    ``0..n-1`` and ``v_ij ~ U[0, 1)``, so each of the ``n`` equal-probability
    strata of every dimension holds exactly one scenario. Lists in random/lhs
    are sampled as ``choice``.
"""

from __future__ import annotations

import itertools
import math
from statistics import NormalDist
from typing import Any

import numpy as np

from espp_traffic.batch.spec import (
    PLANNER_PARAM_DOMAIN,
    SCENARIO_DOMAINS,
    BatchSpec,
    Choice,
    Entry,
    FieldDomain,
    Normal,
    Uniform,
    truncation,
)
from espp_traffic.schema import RunSpec, ScenarioParams

_STREAM_RANDOM, _STREAM_LHS, _STREAM_SEED = 0, 1, 2
_STD_NORMAL = NormalDist()


def run_seed(master_seed: int, scenario_index: int) -> int:
    """Per-run seed (in ``[0, 2^31 - 1]``) from the master seed and the scenario index."""
    ss = np.random.SeedSequence(master_seed, spawn_key=(_STREAM_SEED, scenario_index))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


def run_id(scenario_index: int, planner: str) -> str:
    return f"s{scenario_index:05d}-{planner}"


def _dimensions(spec: BatchSpec) -> list[tuple[str, str, Entry, FieldDomain]]:
    """``(section, name, entry, domain)`` for every entry, in a fixed order."""
    dims = [
        ("scenario", name, spec.scenario[name], SCENARIO_DOMAINS[name])
        for name in SCENARIO_DOMAINS
        if name in spec.scenario
    ]
    dims += [
        ("planner_params", name, spec.planner_params[name], PLANNER_PARAM_DOMAIN)
        for name in sorted(spec.planner_params)
    ]
    return dims


def _from_unit(entry: Entry, domain: FieldDomain, u: float) -> Any:
    """Map a unit number through the entry's inverse CDF (see the module docstring)."""
    if isinstance(entry, Uniform):
        return min(entry.low + u * (entry.high - entry.low), entry.high)
    if isinstance(entry, Normal):
        low, high = truncation(entry, domain)
        a, b = (low - entry.mean) / entry.sd, (high - entry.mean) / entry.sd
        pa, pb = _STD_NORMAL.cdf(a), _STD_NORMAL.cdf(b)
        p = min(max(pa + u * (pb - pa), 1e-300), 1.0 - 1e-16)
        x = entry.mean + entry.sd * _STD_NORMAL.inv_cdf(p)
        return min(max(x, low), high)
    values: list[Any] = entry.values if isinstance(entry, Choice) else list(entry)  # type: ignore[arg-type]
    return values[min(math.floor(u * len(values)), len(values) - 1)]


def _is_varying(entry: Entry) -> bool:
    return isinstance(entry, Uniform | Normal | Choice | list)


def sample_scenarios(spec: BatchSpec) -> list[dict[str, dict[str, Any]]]:
    """Every scenario of the batch as ``{"scenario": {...}, "planner_params": {...}}``."""
    dims = _dimensions(spec)
    fixed = [(s, k, e) for s, k, e, _ in dims if not _is_varying(e)]
    varying = [(s, k, e, d) for s, k, e, d in dims if _is_varying(e)]
    rows: list[list[Any]] = []
    if spec.sampling.method == "grid":
        axes = [e for _, _, e, _ in varying]
        rows = [list(combo) for combo in itertools.product(*axes)]  # type: ignore[arg-type]
    else:
        n = int(spec.sampling.n or 0)
        m = len(varying)
        if spec.sampling.method == "random":
            units = np.empty((n, m))
            for i in range(n):
                rng = np.random.default_rng(
                    np.random.SeedSequence(spec.seed, spawn_key=(_STREAM_RANDOM, i))
                )
                units[i] = rng.random(m)
        else:
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(_STREAM_LHS,)))
            units = np.empty((n, m))
            for j in range(m):
                units[:, j] = (rng.permutation(n) + rng.random(n)) / n
        rows = [
            [_from_unit(e, d, float(units[i, j])) for j, (_, _, e, d) in enumerate(varying)]
            for i in range(n)
        ]
    out: list[dict[str, dict[str, Any]]] = []
    for row in rows:
        scen: dict[str, dict[str, Any]] = {"scenario": {}, "planner_params": {}}
        for section, key, value in fixed:
            scen[section][key] = value
        for (section, key, _, _), value in zip(varying, row, strict=True):
            scen[section][key] = value
        out.append(scen)
    return out


def expand(spec: BatchSpec) -> list[tuple[int, RunSpec]]:
    """All runs of the batch as ``(scenario_index, RunSpec)``, scenario-major.

    Returns
    -------
    list of (int, RunSpec)
        ``n_scenarios * len(spec.planners)`` runs; for scenario ``i`` the
        planners appear in the spec's order and share the scenario and the seed
        ``run_seed(spec.seed, i)`` (common random numbers).
    """
    runs: list[tuple[int, RunSpec]] = []
    for i, scen in enumerate(sample_scenarios(spec)):
        params = {k: float(v) for k, v in scen["planner_params"].items()}
        scenario = ScenarioParams(**scen["scenario"], planner_params=params)
        seed = run_seed(spec.seed, i)
        for planner in spec.planners:
            rs = RunSpec(run_id=run_id(i, planner), planner=planner, seed=seed, scenario=scenario)
            runs.append((i, rs))
    return runs
