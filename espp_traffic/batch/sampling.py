"""Runs of a batch spec, produced on demand: grid, random, Latin-hypercube, Sobol or Saltelli
scenarios.

A *scenario* is one assignment of every scenario (and planner) parameter; a
*run* is a scenario with one planner. :class:`BatchRuns` is the batch's runs
as a sequence: run ``k`` is scenario ``i = k // len(planners)`` with planner
``planners[k % len(planners)]``, ``run_id = f"s{i:05d}-{planner}"``, where
``planners`` is the spec's planners followed by its ``references`` (the
reference drivers run on every scenario like a planner, with the same seed;
their run ids are ``s00042-r157_cchd``; :func:`~espp_traffic.batch.spec.run_planners`). Each
run is built when it is asked for, so submitting, resuming and looking up a
run never holds the whole list; :func:`expand` is the list, for convenience.

Common random numbers
    Every planner gets exactly the same scenario and the same per-run seed for a
    given scenario index, so planners are compared on paired runs.

Seeds
    All randomness derives from the master seed through
    ``numpy.random.SeedSequence(master, spawn_key=(stream, ...))``: the run seed
    of scenario ``i`` is ``SeedSequence(master, spawn_key=(2, i))`` reduced to
    31 bits, the draws of random scenario ``i`` come from
    ``SeedSequence(master, spawn_key=(0, i))``, the LHS permutations from
    ``SeedSequence(master, spawn_key=(1,))``, the Sobol scrambling from
    ``SeedSequence(master, spawn_key=(3,))`` and the Saltelli design's scrambling
    from ``SeedSequence(master, spawn_key=(4,))`` (its first 32-bit word, the seed
    SALib hands to scipy's Sobol generator). Nothing depends on worker count
    or execution order.

Sampling
    For each varying dimension ``j`` (scenario fields in ``ScenarioParams``
    order, then planner parameters sorted by name) a unit number
    ``u_ij in [0, 1)`` is drawn and mapped through the inverse CDF:
    uniform ``low + u (high - low)``; truncated normal
    ``mean + sd * Phi^-1(Phi(a) + u (Phi(b) - Phi(a)))`` with
    ``a, b = (low - mean)/sd, (high - mean)/sd``; choice
    ``values[floor(u * k)]``. Lists in random/lhs/sobol/saltelli are sampled as
    ``choice``.

    * ``random`` draws ``u_ij`` independently per scenario.
    * ``lhs`` sets ``u_ij = (pi_j(i) + v_ij) / n`` with ``pi_j`` a random
      permutation of ``0..n-1`` and ``v_ij ~ U[0, 1)``, so each of the ``n``
      equal-probability strata of every dimension holds exactly one scenario.
      Only the permutations are kept; ``v_ij`` is drawn again on demand from
      the generator's state after ``pi_j`` (advanced by ``i`` draws).
    * ``sobol`` takes ``u_i`` as point ``i`` of a scrambled Sobol sequence
      (``scipy.stats.qmc.Sobol``, Owen scrambling with a digital shift). Point
      ``i`` does not depend on ``n``, so the sampler is *nested*: a study with a
      larger ``n`` keeps the scenarios (and run ids and seeds) of a smaller one
      as its first ones and grows in place. Its balance is best when ``n`` is a
      power of two.

    * ``saltelli`` is Saltelli's design for Sobol sensitivity indices, drawn by
      SALib's sampler (``SALib.sample.sobol.sample`` on the unit cube, scrambled,
      no skipped points): a scrambled Sobol sequence of dimension ``2 D`` gives
      ``n`` base points, each split into the rows ``A`` and ``B``; base point
      ``j`` yields the ``D + 2`` scenarios ``A_j, AB_j^(1), ..., AB_j^(D), B_j``
      (``AB^(i)``: ``A`` with its column ``i`` from ``B``), and with
      ``second_order`` the ``D`` scenarios ``BA_j^(i)`` before ``B_j``. Scenario
      ``i`` is row ``i`` of that matrix, the order SALib's analysis reads
      (:mod:`espp_traffic.batch.sensitivity`). The unit numbers then go through
      the same inverse CDFs as every other method, so a truncated normal or a
      list of numbers is an input of the analysis like a uniform. Every swept
      parameter must be numeric (a vehicle class is not:
      :func:`~espp_traffic.batch.spec.saltelli_dimensions`). The whole unit
      matrix is held (``8 D`` bytes per scenario). Base point ``j`` does not
      depend on ``n`` (the sequence is taken from its start), so a design with a
      larger ``n`` keeps a smaller one's scenarios as its first ones; SALib
      warns, and the estimates are best balanced, unless ``n`` is a power of two.

    ``random``, ``sobol`` and ``saltelli`` are nested; ``lhs`` is not (every
    stratum, hence scenario 0, depends on ``n``).
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from collections.abc import Container, Iterator, Mapping, Sequence
from statistics import NormalDist
from typing import Any, overload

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
    run_planners,
    truncation,
)
from espp_traffic.schema import RunSpec, ScenarioParams

_STREAM_RANDOM, _STREAM_LHS, _STREAM_SEED, _STREAM_SOBOL, _STREAM_SALTELLI = 0, 1, 2, 3, 4
_STD_NORMAL = NormalDist()
#: scenarios built at once while iterating (their unit numbers are drawn together)
CHUNK_SCENARIOS = 1024
_RUN_ID = re.compile(r"s(\d{5,})-(.+)")


def run_seed(master_seed: int, scenario_index: int) -> int:
    """Per-run seed (in ``[0, 2^31 - 1]``) from the master seed and the scenario index."""
    ss = np.random.SeedSequence(master_seed, spawn_key=(_STREAM_SEED, scenario_index))
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


# numpy's SeedSequence constants (numpy/random/bit_generator.pyx): the hash of the entropy
# into a pool of four 32-bit words and the first word of its generate_state
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R, _POOL, _SHIFT = 0xCA01F9DD, 0x4973F715, 4, 16


def _uint32_words(x: int) -> list[int]:
    """A non-negative int as SeedSequence reads it: 32-bit words, least significant first."""
    words = [x & 0xFFFFFFFF]
    x >>= 32
    while x:
        words.append(x & 0xFFFFFFFF)
        x >>= 32
    return words


def run_seeds(master_seed: int, start: int, stop: int) -> np.ndarray:
    """``[run_seed(master_seed, i) for i in range(start, stop)]`` as an ``int64`` array,
    computed for all ``i`` at once.

    The same arithmetic as ``SeedSequence(master_seed, spawn_key=(2, i))
    .generate_state(1, dtype=np.uint32)[0] >> 1`` on uint32 words (wrapping): the
    entropy words are the master seed's (padded with zeros to the pool's four, as
    SeedSequence does with a spawn key), then ``2`` and ``i``; only the last varies
    with ``i``, so each step of the hash is one array operation. An index of 2^32 or
    more (two entropy words) goes through :func:`run_seed`. A test checks the result
    bit for bit against numpy's SeedSequence.
    """
    if master_seed < 0:
        raise ValueError(f"seed: {master_seed} is negative; the master seed is >= 0")
    count = max(0, stop - start)
    if stop > 2**32:
        return np.array([run_seed(master_seed, i) for i in range(start, stop)], dtype=np.int64)
    u = np.uint32
    entropy = _uint32_words(master_seed)
    entropy += [0] * (_POOL - len(entropy))
    words: list[Any] = [u(w) for w in entropy]
    words += [u(_STREAM_SEED), np.arange(start, stop, dtype=np.uint64).astype(np.uint32)]
    hash_const = [u(_INIT_A)]

    def hashmix(value: Any) -> Any:
        value = value ^ hash_const[0]
        hash_const[0] = hash_const[0] * u(_MULT_A)
        value = value * hash_const[0]
        return value ^ (value >> u(_SHIFT))

    def mix(x: Any, y: Any) -> Any:
        out = u(_MIX_L) * x - u(_MIX_R) * y
        return out ^ (out >> u(_SHIFT))

    with np.errstate(over="ignore"):  # uint32 arithmetic wraps, as in SeedSequence
        pool = [hashmix(words[k]) for k in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for src in range(_POOL, len(words)):
            for dst in range(_POOL):
                pool[dst] = mix(pool[dst], hashmix(words[src]))
        first = (pool[0] ^ u(_INIT_B)) * (u(_INIT_B) * u(_MULT_B))
        first = first ^ (first >> u(_SHIFT))
    return np.broadcast_to(first >> u(1), (count,)).astype(np.int64)


def run_id(scenario_index: int, planner: str) -> str:
    return f"s{scenario_index:05d}-{planner}"


def saltelli_seed(master_seed: int) -> int:
    """The seed of a Saltelli design's scrambling (32 bits) from the master seed."""
    ss = np.random.SeedSequence(master_seed, spawn_key=(_STREAM_SALTELLI,))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def saltelli_rows_per_point(d: int, second_order: bool) -> int:
    """Scenarios per base point of a Saltelli design over ``d`` parameters."""
    return 2 * d + 2 if second_order else d + 2


def saltelli_units(n: int, d: int, *, second_order: bool, seed: int) -> np.ndarray:
    """The unit numbers of a Saltelli design, ``(n * rows_per_point, d)``, from SALib's
    sampler on the unit cube (see the module docstring)."""
    from SALib.sample import sobol as salib_sobol

    problem = {"num_vars": d, "names": [f"x{j}" for j in range(d)], "bounds": [[0.0, 1.0]] * d}
    with warnings.catch_warnings():  # n not a power of two: SALib warns of the balance
        warnings.simplefilter("ignore", UserWarning)
        units = salib_sobol.sample(
            problem, n, calc_second_order=second_order, scramble=True, seed=seed
        )
    return np.asarray(units, dtype=float)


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
    dims += [
        ("driver_params", name, spec.driver_params[name], PLANNER_PARAM_DOMAIN)
        for name in sorted(spec.driver_params)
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


def _column_from_units(entry: Entry, domain: FieldDomain, units: np.ndarray) -> list[Any]:
    """:func:`_from_unit` of every unit number of one dimension. A uniform and a list
    are mapped as arrays (the same IEEE operations as the scalar formula, so the same
    floats: a test compares them); a truncated normal goes value by value."""
    if isinstance(entry, Uniform):
        return np.minimum(entry.low + units * (entry.high - entry.low), entry.high).tolist()
    if isinstance(entry, Normal):
        return [_from_unit(entry, domain, u) for u in units.tolist()]
    values: list[Any] = entry.values if isinstance(entry, Choice) else list(entry)  # type: ignore[arg-type]
    picks = np.minimum(np.floor(units * len(values)), len(values) - 1).astype(np.int64)
    return [values[k] for k in picks.tolist()]


def _is_varying(entry: Entry) -> bool:
    return isinstance(entry, Uniform | Normal | Choice | list)


class _Units:
    """The unit numbers ``u_ij`` of scenarios ``start..stop-1`` for one sampling method."""

    def __init__(self, spec: BatchSpec, m: int) -> None:
        self.method = spec.sampling.method
        self.seed = spec.seed
        self.n = int(spec.sampling.n or 0)
        self.m = m
        self._lhs: list[tuple[np.ndarray, Any]] = []  # permutation, generator state after it
        self._sobol: Any = None
        self._saltelli: np.ndarray | None = None
        if self.method == "saltelli":
            self._saltelli = saltelli_units(
                self.n,
                m,
                second_order=spec.sampling.second_order,
                seed=saltelli_seed(spec.seed),
            )
        elif self.method == "lhs":
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(_STREAM_LHS,)))
            for _ in range(m):
                perm = rng.permutation(self.n).astype(np.int32 if self.n < 2**31 else np.int64)
                # v_j is the next n doubles (one 64-bit draw each): keep the state, pass them
                self._lhs.append((perm, rng.bit_generator.state))
                rng.random(self.n)
        elif self.method == "sobol" and m:
            from scipy.stats import qmc

            rng = np.random.default_rng(
                np.random.SeedSequence(spec.seed, spawn_key=(_STREAM_SOBOL,))
            )
            self._sobol = qmc.Sobol(m, scramble=True, rng=rng)

    def __call__(self, start: int, stop: int) -> np.ndarray:
        count = stop - start
        if self.method == "random":
            units = np.empty((count, self.m))
            for row, i in enumerate(range(start, stop)):
                ss = np.random.SeedSequence(self.seed, spawn_key=(_STREAM_RANDOM, i))
                units[row] = np.random.default_rng(ss).random(self.m)
            return units
        if self.method == "lhs":
            units = np.empty((count, self.m))
            for j, (perm, state) in enumerate(self._lhs):
                bits = np.random.PCG64()
                bits.state = state
                bits.advance(start)
                v = np.random.Generator(bits).random(count)
                units[:, j] = (perm[start:stop] + v) / self.n
            return units
        if self._saltelli is not None:
            return self._saltelli[start:stop]
        if self._sobol is None:  # nothing varies
            return np.empty((count, 0))
        self._sobol.reset()
        if start:
            self._sobol.fast_forward(start)
        with warnings.catch_warnings():  # balance needs 2^k points; a slice is still exact
            warnings.simplefilter("ignore", UserWarning)
            return np.asarray(self._sobol.random(count))


_new_object = object.__new__
_set_attr = object.__setattr__
_RUN_FIELDS = frozenset(RunSpec.model_fields)


def _same_model(a: RunSpec, b: RunSpec) -> bool:
    """``a`` and ``b`` are the same object state (what ``==``, dumps and copies read)."""
    return (
        a == b
        and a.__dict__ == b.__dict__
        and set(a.__pydantic_fields_set__) == set(b.__pydantic_fields_set__)
        and a.__pydantic_extra__ == b.__pydantic_extra__
        and a.__pydantic_private__ == b.__pydantic_private__
        and a.model_dump() == b.model_dump()
    )


class BatchRuns(Sequence[tuple[int, RunSpec]]):
    """The runs of a batch as a lazy sequence of ``(scenario_index, RunSpec)``.

    Scenario-major: for scenario ``i`` the planners appear in the spec's order
    and share the scenario and the seed ``run_seed(spec.seed, i)`` (common
    random numbers). ``len``, indexing, slicing and iteration build only the
    runs asked for (iteration in chunks of :data:`CHUNK_SCENARIOS`
    scenarios); memory is O(1) in the number of runs, except Latin hypercube's
    per-dimension permutations (4 bytes per scenario and dimension).
    :meth:`index_of` and :attr:`by_id` look a run id up in O(1).
    """

    def __init__(self, spec: BatchSpec) -> None:
        self.spec = spec
        self.planners = run_planners(spec)  # the planners, then the references
        dims = _dimensions(spec)
        self._units_obj: _Units | None = None
        self._units_spec: tuple[BatchSpec, int] | None = None
        self._fixed = [(s, k, e) for s, k, e, _ in dims if not _is_varying(e)]
        self._varying = [(s, k, e, d) for s, k, e, d in dims if _is_varying(e)]
        if spec.sampling.method == "grid":
            self._axes: list[list[Any]] = [list(e) for _, _, e, _ in self._varying]  # type: ignore[arg-type]
            self.n_scenarios = math.prod(len(a) for a in self._axes)
        else:
            self._axes = []
            self.n_scenarios = int(spec.sampling.n or 0)
            if spec.sampling.method == "saltelli":  # n base points
                per_point = saltelli_rows_per_point(len(self._varying), spec.sampling.second_order)
                self.n_scenarios *= per_point
            self._units_spec = (spec, len(self._varying))  # built when a scenario is asked for
        self._check_run_fields()

    @property
    def _units(self) -> _Units | None:
        """The unit numbers' source (``None`` for a grid), built on first use: a run-id
        lookup (:meth:`index_of`) needs only the counts, not Latin hypercube's
        permutations or a Saltelli design."""
        if self._units_obj is None and self._units_spec is not None:
            self._units_obj = _Units(*self._units_spec)
        return self._units_obj

    # ------------------------------------------------------------------ scenarios

    def _rows(self, start: int, stop: int) -> list[list[Any]]:
        """The varying values of scenarios ``start..stop-1``, one list per scenario."""
        if self._units is None:  # grid: the mixed-radix digits of i, the last axis fastest
            rows = []
            for i in range(start, stop):
                digits = []
                for axis in reversed(self._axes):
                    i, d = divmod(i, len(axis))
                    digits.append(axis[d])
                rows.append(digits[::-1])
            return rows
        units = self._units(start, stop)
        columns = [
            _column_from_units(e, d, units[:, j]) for j, (_, _, e, d) in enumerate(self._varying)
        ]
        return (
            [list(row) for row in zip(*columns, strict=True)] if columns else [[]] * (stop - start)
        )

    def scenarios(self, start: int = 0, stop: int | None = None) -> list[dict[str, dict[str, Any]]]:
        """Scenarios ``start..stop-1`` as ``{"scenario": {...}, "planner_params": {...}}``."""
        stop = self.n_scenarios if stop is None else min(stop, self.n_scenarios)
        out: list[dict[str, dict[str, Any]]] = []
        for row in self._rows(start, stop) if start < stop else []:
            scen: dict[str, dict[str, Any]] = {
                "scenario": {},
                "planner_params": {},
                "driver_params": {},
            }
            for section, key, value in self._fixed:
                scen[section][key] = value
            for (section, key, _, _), value in zip(self._varying, row, strict=True):
                scen[section][key] = value
            out.append(scen)
        return out

    def _build_run(self, run_id: str, planner: str, seed: int, scenario: ScenarioParams) -> RunSpec:
        """A ``RunSpec`` of fields already checked (:meth:`_check_run_fields`), without
        validation: the object ``RunSpec.model_construct`` makes, set up directly."""
        rs = _new_object(RunSpec)
        _set_attr(
            rs,
            "__dict__",
            {"run_id": run_id, "planner": planner, "seed": seed, "scenario": scenario},
        )
        _set_attr(rs, "__pydantic_fields_set__", _RUN_FIELDS)
        _set_attr(rs, "__pydantic_extra__", None)
        _set_attr(rs, "__pydantic_private__", None)
        return rs

    def _check_run_fields(self) -> None:
        """Validate, once for the batch, the fields of a ``RunSpec`` that
        :meth:`_scenario_runs` then sets without validation: every planner's run id
        at the largest scenario index (the longest id; the pattern and the length
        limit) and the seed bounds. A seed is a 32-bit word shifted right by one, in
        ``[0, 2^31 - 1]`` by construction; a ``ScenarioParams`` is validated for each
        scenario (its cross-field checks depend on the values)."""
        last = max(self.n_scenarios - 1, 0)
        for planner in self.planners:
            RunSpec(run_id=run_id(last, planner), planner=planner, seed=2**31 - 1)
        # the direct construction is model_construct's object, or model_construct is used
        scenario = ScenarioParams()
        fast = self._build_run(run_id(0, "x"), "x", 1, scenario)
        built = RunSpec.model_construct(
            run_id=run_id(0, "x"), planner="x", seed=1, scenario=scenario
        )
        valid = RunSpec(run_id=run_id(0, "x"), planner="x", seed=1, scenario=scenario)
        if not _same_model(fast, built) or not _same_model(fast, valid):
            self._build_run = self._construct  # type: ignore[method-assign]

    @staticmethod
    def _construct(run_id: str, planner: str, seed: int, scenario: ScenarioParams) -> RunSpec:
        return RunSpec.model_construct(run_id=run_id, planner=planner, seed=seed, scenario=scenario)

    def _scenario_runs(self, start: int, stop: int) -> Iterator[tuple[int, RunSpec]]:
        seeds = run_seeds(self.spec.seed, start, stop).tolist()
        build = self._build_run  # fields checked once (_check_run_fields)
        for i, scen in enumerate(self.scenarios(start, stop), start=start):
            params = {k: float(v) for k, v in scen["planner_params"].items()}
            drivers = {k: float(v) for k, v in scen["driver_params"].items()}
            scenario = ScenarioParams(
                **scen["scenario"], planner_params=params, driver_params=drivers
            )
            seed = seeds[i - start]
            for planner in self.planners:
                rs = build(run_id=run_id(i, planner), planner=planner, seed=seed, scenario=scenario)
                yield i, rs

    # ------------------------------------------------------------------ the sequence

    def __len__(self) -> int:
        return self.n_scenarios * len(self.planners)

    @overload
    def __getitem__(self, k: int) -> tuple[int, RunSpec]: ...

    @overload
    def __getitem__(self, k: slice) -> list[tuple[int, RunSpec]]: ...

    def __getitem__(self, k: int | slice) -> tuple[int, RunSpec] | list[tuple[int, RunSpec]]:
        if isinstance(k, slice):
            return [self[j] for j in range(*k.indices(len(self)))]
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise TypeError(f"run index: expected an integer, got {k!r}")
        k = int(k)
        n = len(self)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(f"run index: {k} is outside [0, {n - 1}]")
        i, p = divmod(k, len(self.planners))
        return list(self._scenario_runs(i, i + 1))[p]

    def __iter__(self) -> Iterator[tuple[int, RunSpec]]:
        return self.iter_from(0)

    def iter_from(self, k: int) -> Iterator[tuple[int, RunSpec]]:
        """The runs from run ``k`` on, built a chunk of scenarios at a time."""
        first, skip = divmod(max(0, k), len(self.planners))
        for start in range(first, self.n_scenarios, CHUNK_SCENARIOS):
            chunk = self._scenario_runs(start, min(start + CHUNK_SCENARIOS, self.n_scenarios))
            yield from itertools.islice(chunk, skip, None)
            skip = 0

    def iter_missing(self, done: Container[str]) -> Iterator[tuple[int, RunSpec]]:
        """The runs whose ids are not in ``done``, in order (resume): a chunk of
        scenarios whose runs are all done is passed over without being built."""
        per_chunk = CHUNK_SCENARIOS
        npl = len(self.planners)
        mask_for = getattr(done, "mask_for", None)  # store.DoneRuns: a mask over positions
        mask = mask_for(self) if callable(mask_for) else None
        for start in range(0, self.n_scenarios, per_chunk):
            stop = min(start + per_chunk, self.n_scenarios)
            if mask is not None:
                if mask[start * npl : stop * npl].all():
                    continue
                for k, (i, rs) in enumerate(self._scenario_runs(start, stop), start=start * npl):
                    if not mask[k]:
                        yield i, rs
                continue
            if all(run_id(i, p) in done for i in range(start, stop) for p in self.planners):
                continue
            for i, rs in self._scenario_runs(start, stop):
                if rs.run_id not in done:
                    yield i, rs

    # ------------------------------------------------------------------ run ids

    def index_of(self, rid: str) -> int | None:
        """The position of run id ``rid`` in the sequence; ``None`` if it is not a run
        of this batch. O(1): the id is parsed, never searched for."""
        match = _RUN_ID.fullmatch(rid) if isinstance(rid, str) else None
        if match is None:
            return None
        i, planner = int(match.group(1)), match.group(2)
        if i >= self.n_scenarios or planner not in self.planners or run_id(i, planner) != rid:
            return None
        return i * len(self.planners) + self.planners.index(planner)

    def __contains__(self, item: object) -> bool:
        """A run id is looked up in O(1); a ``(scenario_index, RunSpec)`` pair is compared
        with the run at its place."""
        if isinstance(item, str):
            return self.index_of(item) is not None
        if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[1], RunSpec)):
            return False
        k = self.index_of(item[1].run_id)
        return k is not None and self[k] == item

    @property
    def by_id(self) -> RunsById:
        """The runs as a read-only mapping ``run_id -> (scenario_index, RunSpec)``."""
        return RunsById(self)


class RunsById(Mapping[str, tuple[int, RunSpec]]):
    """``run_id -> (scenario_index, RunSpec)`` over a :class:`BatchRuns`, in O(1) per
    lookup (nothing is held but the runs' sequence)."""

    def __init__(self, runs: BatchRuns) -> None:
        self.runs = runs

    def __getitem__(self, rid: str) -> tuple[int, RunSpec]:
        k = self.runs.index_of(rid)
        if k is None:
            raise KeyError(rid)
        return self.runs[k]

    def __contains__(self, rid: object) -> bool:
        return isinstance(rid, str) and self.runs.index_of(rid) is not None

    def __iter__(self) -> Iterator[str]:
        for i in range(self.runs.n_scenarios):
            for planner in self.runs.planners:
                yield run_id(i, planner)

    def __len__(self) -> int:
        return len(self.runs)


def sample_scenarios(spec: BatchSpec) -> list[dict[str, dict[str, Any]]]:
    """Every scenario of the batch as ``{"scenario": {...}, "planner_params": {...}}``."""
    return BatchRuns(spec).scenarios()


def expand(spec: BatchSpec) -> list[tuple[int, RunSpec]]:
    """All runs of the batch as a list of ``(scenario_index, RunSpec)``, scenario-major:
    ``list(BatchRuns(spec))`` (see :class:`BatchRuns`; prefer it for large batches).
    """
    return list(BatchRuns(spec))
