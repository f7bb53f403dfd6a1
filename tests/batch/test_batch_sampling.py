"""expand(): grid contents, LHS strata, random reproducibility, common random numbers."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import truncnorm

from espp_traffic.batch.sampling import expand, run_seed
from espp_traffic.batch.spec import BatchSpec

PLANNERS = ["cpf_cs", "apf_fb", "espp_apf"]


def spec(**kw):
    return BatchSpec.model_validate({"name": "t", "planners": PLANNERS} | kw)


def by_scenario(runs):
    out: dict[int, list] = {}
    for i, rs in runs:
        out.setdefault(i, []).append(rs)
    return out


def test_grid_is_the_full_product_in_order():
    speeds, mus, vehicles = [20, 30], [0.5, 0.75, 1.0], ["sedan", "truck"]
    runs = expand(
        spec(scenario={"ego_speed_mps": speeds, "mu": mus, "vehicle": vehicles, "gap_m": 5})
    )
    assert len(runs) == len(speeds) * len(mus) * len(vehicles) * len(PLANNERS)
    scen = by_scenario(runs)
    combos = [
        (r[0].scenario.ego_speed_mps, r[0].scenario.mu, r[0].scenario.vehicle)
        for r in scen.values()
    ]
    # ScenarioParams field order: ego_speed_mps, mu, vehicle; the last varies fastest
    assert combos == list(itertools.product([20.0, 30.0], mus, vehicles))
    assert all(rs.scenario.gap_m == 5.0 for _, rs in runs)
    assert [rs.run_id for _, rs in runs[:4]] == [
        "s00000-cpf_cs",
        "s00000-apf_fb",
        "s00000-espp_apf",
        "s00001-cpf_cs",
    ]


def test_grid_without_lists_is_one_scenario_and_planner_params_multiply():
    assert len(expand(spec())) == len(PLANNERS)
    runs = expand(spec(scenario={"mu": [0.5, 0.8]}, planner_params={"w1": [0.5, 0.7, 0.9]}))
    assert len(runs) == 2 * 3 * len(PLANNERS)
    pairs = {(rs.scenario.mu, rs.scenario.planner_params["w1"]) for _, rs in runs}
    assert pairs == set(itertools.product([0.5, 0.8], [0.5, 0.7, 0.9]))


@pytest.mark.parametrize("method", ["grid", "random", "lhs"])
def test_common_random_numbers(method):
    kw = {"sampling": {"method": method} | ({} if method == "grid" else {"n": 12})}
    if method == "grid":
        kw["scenario"] = {"ego_speed_mps": [20, 25, 30]}
    else:
        kw["scenario"] = {
            "ego_speed_mps": {"dist": "uniform", "low": 20, "high": 35},
            "vehicle": ["sedan", "suv", "truck"],
        }
    s = spec(seed=11, **kw)
    groups = by_scenario(expand(s))
    seeds = set()
    for i, runs in groups.items():
        assert [r.planner for r in runs] == PLANNERS
        assert all(r.scenario == runs[0].scenario for r in runs)
        assert len({r.seed for r in runs}) == 1
        assert runs[0].seed == run_seed(11, i)
        seeds.add(runs[0].seed)
    assert len(seeds) == len(groups)  # distinct seeds per scenario


def test_run_seed_depends_on_master_and_index_only():
    a = [run_seed(3, i) for i in range(50)]
    assert a == [run_seed(3, i) for i in range(50)]
    assert a != [run_seed(4, i) for i in range(50)]
    assert all(0 <= s <= 2**31 - 1 for s in a)
    # independent of the batch's size: a bigger random batch keeps the first runs
    small = expand(spec(seed=3, sampling={"method": "random", "n": 5}, scenario={"mu": [0.5, 0.9]}))
    big = expand(spec(seed=3, sampling={"method": "random", "n": 9}, scenario={"mu": [0.5, 0.9]}))
    assert big[: len(small)] == small


def test_random_is_reproducible_and_seeded():
    kw = {
        "sampling": {"method": "random", "n": 40},
        "scenario": {"mu": {"dist": "uniform", "low": 0.45, "high": 0.8}},
    }
    a, b = expand(spec(seed=5, **kw)), expand(spec(seed=5, **kw))
    c = expand(spec(seed=6, **kw))
    assert a == b
    assert [r.scenario.mu for _, r in a] != [r.scenario.mu for _, r in c]
    mus = np.array([r.scenario.mu for _, r in a[:: len(PLANNERS)]])
    assert np.all((mus >= 0.45) & (mus <= 0.8))


@pytest.mark.parametrize("n", [1, 7, 50])
def test_lhs_hits_every_stratum_once_per_dimension(n):
    normal = {"dist": "normal", "mean": 5.0, "sd": 3.0, "low": 1.0, "high": 12.0}
    s = spec(
        seed=9,
        sampling={"method": "lhs", "n": n},
        scenario={
            "backend": "sumo",  # traffic is SUMO's
            "lat_speed_mps": {"dist": "uniform", "low": 0.5, "high": 3.0},
            "gap_m": normal,
            "traffic_vph": {"dist": "uniform", "low": 0.0, "high": 1800.0},
        },
    )
    scen = [runs[0].scenario for runs in by_scenario(expand(s)).values()]
    assert len(scen) == n
    lat = np.array([x.lat_speed_mps for x in scen])
    gap = np.array([x.gap_m for x in scen])
    vph = np.array([x.traffic_vph for x in scen])
    for values, lo, hi in ((lat, 0.5, 3.0), (vph, 0.0, 1800.0)):
        assert np.all((values >= lo) & (values <= hi))
        strata = np.floor((values - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))
    # the normal's strata are equal-probability: map through its own CDF (scipy)
    a, b = (1.0 - 5.0) / 3.0, (12.0 - 5.0) / 3.0
    cdf = truncnorm.cdf(gap, a, b, loc=5.0, scale=3.0)
    assert np.all((gap >= 1.0) & (gap <= 12.0))
    assert sorted(np.floor(cdf * n + 1e-9).astype(int).clip(0, n - 1)) == list(range(n))


def test_lhs_lists_are_balanced_choices():
    s = spec(
        sampling={"method": "lhs", "n": 20},
        scenario={"vehicle": ["sedan", "suv", "van", "pickup", "truck"]},
    )
    vehicles = [runs[0].scenario.vehicle for runs in by_scenario(expand(s)).values()]
    assert {v: vehicles.count(v) for v in set(vehicles)} == dict.fromkeys(
        ["sedan", "suv", "van", "pickup", "truck"], 4
    )


def test_truncated_normal_sample_moments():
    # a wide truncation barely changes N(30, 2): the sample mean and sd agree
    s = spec(
        sampling={"method": "lhs", "n": 400},
        scenario={"ego_speed_mps": {"dist": "normal", "mean": 30.0, "sd": 2.0}},
    )
    v = np.array([runs[0].scenario.ego_speed_mps for runs in by_scenario(expand(s)).values()])
    assert math.isclose(v.mean(), 30.0, abs_tol=0.02)
    assert math.isclose(v.std(), 2.0, rel_tol=0.03)
