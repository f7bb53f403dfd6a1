"""The boundary and worst-case searches: the classifier on closed-form boundaries, the
optimiser on a known minimum, rounds through the executor, resume, bad input, and one
small real harness search."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import search_fakes
from pydantic import ValidationError
from threadpoolctl import threadpool_limits

from espp_traffic.batch import boundary
from espp_traffic.batch.replay import replay_run
from espp_traffic.batch.search import (
    BOUNDARY_CSV,
    POINTS_CSV,
    SEARCH_JSON,
    WORST_CSV,
    SearchRuns,
    measure_value,
    run_search,
)
from espp_traffic.batch.sink import read_rows
from espp_traffic.batch.spec import format_issues, parse_spec
from espp_traffic.schema import WALL_CLOCK_COLUMNS


def _spec(**search: object) -> dict:
    """A search over ego speed [15, 40] x mu [0.3, 1.2] (search_fakes' box)."""
    return {
        "name": "s",
        "planners": ["espp_apf"],
        "seed": 3,
        "sampling": {"method": "lhs", "n": 12},
        "scenario": {
            "backend": "harness",
            "ego_speed_mps": {"dist": "uniform", "low": 15.0, "high": 40.0},
            "mu": {"dist": "uniform", "low": 0.3, "high": 1.2},
        },
        "traces": "none",
        "search": {"method": "boundary", "budget_runs": 28, "round_runs": 8, **search},
    }


# --------------------------------------------------------------- the classifier alone


def _grid(n: int) -> np.ndarray:
    axis = (np.arange(n) + 0.5) / n
    return np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)


def _search_closed_form(inside, rounds: int, per_round: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    U = boundary.sobol_points(16, 2, rng)
    y = inside(U)
    with threadpool_limits(limits=1):
        for r in range(rounds):
            model = boundary.fit_classifier(U, y, r)
            assert model is not None
            new = boundary.choose_next(model, per_round, rng)
            U, y = np.vstack([U, new]), np.concatenate([y, inside(new)])
        model = boundary.fit_classifier(U, y, 99)
        assert model is not None
        return U, model, boundary.estimate(model, rng)


def test_disc_share_and_misclassification_against_the_exact_disc() -> None:
    centre, radius = np.array([0.45, 0.55]), 0.3

    def inside(U: np.ndarray) -> np.ndarray:
        return ((U - centre) ** 2).sum(axis=1) < radius**2

    U, model, est = _search_closed_form(inside, rounds=10, per_round=8)
    exact = math.pi * radius**2  # the disc lies inside the square
    lo, hi = est.failure_share_interval
    assert lo <= exact <= hi
    assert abs(est.failure_share - exact) < 0.03
    G = _grid(150)
    measured = float(np.mean((model.probability(G) > 0.5) != inside(G)))
    assert measured < 0.03
    assert measured <= est.misclassification_interval[1]
    # uncertainty sampling spends its runs near the boundary: most of the adaptive
    # points lie within 0.1 of the circle (a uniform design puts about 36 % there)
    near = np.abs(np.sqrt(((U[16:] - centre) ** 2).sum(axis=1)) - radius) < 0.1
    assert near.mean() > 0.6


def test_boundary_points_lie_on_a_half_plane_boundary() -> None:
    def inside(U: np.ndarray) -> np.ndarray:
        return U[:, 0] + U[:, 1] > 1.2

    _, model, est = _search_closed_form(inside, rounds=6, per_round=8, seed=1)
    exact = 0.8**2 / 2
    lo, hi = est.failure_share_interval
    assert lo <= exact <= hi
    points = boundary.boundary_points(model, np.random.default_rng(0), n=50)
    assert len(points) > 10
    # points on the estimated boundary lie close to the true line u + v = 1.2
    assert np.median(np.abs(points.sum(axis=1) - 1.2)) < 0.05
    # and the estimated boundary is where the model is undecided
    np.testing.assert_allclose(model.probability(points), 0.5, atol=0.05)


def test_the_latent_posterior_is_the_regressors_without_the_label_noise() -> None:
    rng = np.random.default_rng(4)
    U = rng.random((30, 3))
    y = U[:, 0] > U[:, 2]
    with threadpool_limits(limits=1):
        model = boundary.fit_classifier(U, y, 0)
    assert model is not None
    X = rng.random((40, 3))
    mean, var = model.latent(X)
    ref_mean, ref_sd = model.gpr.predict(X, return_std=True)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(var + model.noise_var, ref_sd**2, rtol=1e-7, atol=1e-9)
    joint_mean, cov = model.joint_latent(X)
    np.testing.assert_allclose(joint_mean, mean, atol=1e-9)
    np.testing.assert_allclose(np.diag(cov), var, atol=1e-9)


def test_one_outcome_only_gives_no_classifier() -> None:
    U = np.random.default_rng(0).random((10, 2))
    assert boundary.fit_classifier(U, np.zeros(10, dtype=bool), 0) is None
    assert boundary.fit_classifier(U, np.ones(10, dtype=bool), 0) is None


# --------------------------------------------------------------- rounds through the executor


def _rows_without_wall_clock(out) -> list[dict[str, str]]:
    rows = sorted(read_rows(out), key=lambda r: int(r["scenario_index"]))
    return [{k: v for k, v in r.items() if k not in WALL_CLOCK_COLUMNS} for r in rows]


def test_boundary_search_on_a_half_plane_through_the_executor(tmp_path) -> None:
    spec = parse_spec(_spec())
    out = tmp_path / "s"
    result = run_search(spec, out, workers=1, run_fn="search_fakes:half_plane_run")
    assert (result.done, result.total, result.rounds) == (28, 28, 3)
    report = json.loads((out / SEARCH_JSON).read_text())
    assert report["runs"] == 28 and report["error_rows"] == 0
    lo, hi = report["failure_share_interval"]
    assert lo <= search_fakes.HALF_PLANE_SHARE <= hi
    with (out / BOUNDARY_CSV).open() as fh:
        points = list(csv.DictReader(fh))
    assert points and set(points[0]) == {"scenario.ego_speed_mps", "scenario.mu"}
    with (out / POINTS_CSV).open() as fh:
        rounds = [int(r["round"]) for r in csv.DictReader(fh)]
    assert rounds == [0] * 12 + [1] * 8 + [2] * 8
    assert (out / "summary.csv").is_file()
    # rerunning the finished search runs nothing and reports the same
    again = run_search(spec, out, workers=1, run_fn="search_fakes:half_plane_run")
    assert (again.done, again.skipped) == (0, 28)
    assert again.report == report


def test_interrupted_search_resumes_to_the_same_numbers_on_one_worker_or_two(tmp_path) -> None:
    spec = parse_spec(_spec())
    whole = tmp_path / "whole"
    run_search(spec, whole, workers=2, run_fn="search_fakes:half_plane_run")

    cut = tmp_path / "cut"
    submitted = {"n": 0}

    def stop_in_round_one() -> bool:
        submitted["n"] += 1
        return submitted["n"] > 15  # 12 of round 0, then 3 of round 1

    first = run_search(
        spec, cut, workers=1, run_fn="search_fakes:half_plane_run", should_stop=stop_in_round_one
    )
    assert first.stopped and first.done == 15 and not (cut / SEARCH_JSON).exists()
    resumed = run_search(spec, cut, workers=1, run_fn="search_fakes:half_plane_run")
    assert (resumed.skipped, resumed.done) == (15, 13)
    assert (cut / POINTS_CSV).read_text() == (whole / POINTS_CSV).read_text()
    assert _rows_without_wall_clock(cut) == _rows_without_wall_clock(whole)
    assert json.loads((cut / SEARCH_JSON).read_text()) == json.loads(
        (whole / SEARCH_JSON).read_text()
    )


def test_worst_case_search_finds_the_known_minimum(tmp_path) -> None:
    raw = _spec(method="worst_case", measure="min_distance_m", budget_runs=52, round_runs=10)
    raw["sampling"]["n"] = 12
    spec = parse_spec(raw)
    out = tmp_path / "w"
    result = run_search(spec, out, workers=1, run_fn="search_fakes:bowl_run")
    report = result.report
    assert report["runs"] == 52 and report["rounds"] == 5
    best = report["worst"][0]
    # the bowl's minimum is 0.5 at (u, v) = (0.7, 0.2): speed 32.5 m/s, mu 0.48
    assert best["measure"] < search_fakes.MIN_DISTANCE_M + 0.05
    initial_best = report["best_after_round"][0]["best"]
    assert best["measure"] < initial_best
    assert best["round"] > 0
    assert abs(best["scenario.ego_speed_mps"] - 32.5) < 2.5
    assert abs(best["scenario.mu"] - 0.48) < 0.09
    values = [w["measure"] for w in report["worst"]]
    assert values == sorted(values)
    with (out / WORST_CSV).open() as fh:
        listed = list(csv.DictReader(fh))
    assert listed[0]["run_id"] == best["run_id"]
    assert float(listed[0]["min_distance_m"]) == best["measure"]


@pytest.mark.parametrize(
    ("row", "measure", "expected"),
    [
        ({"status": "ok", "collision": True, "impact_speed_mps": 7.5}, "distance_or_impact", -7.5),
        ({"status": "ok", "collision": False, "min_distance_m": 1.25}, "distance_or_impact", 1.25),
        ({"status": "ok", "collision": True, "impact_speed_mps": 3.0}, "neg_impact_speed_mps", -3),
        ({"status": "ok", "collision": False}, "neg_impact_speed_mps", 0.0),
        ({"status": "ok", "min_ttc_s": float("nan")}, "min_ttc_s", 1000.0),
        ({"status": "ok", "min_ttc_s": 0.8}, "min_ttc_s", 0.8),
        ({"status": "error", "min_distance_m": 1.0}, "min_distance_m", None),
    ],
)
def test_measures(row, measure, expected) -> None:
    assert measure_value(row, measure) == expected


# --------------------------------------------------------------- bad input


def _swept(n: int) -> dict:
    fields = [
        ("ego_speed_mps", 15.0, 40.0),
        ("mu", 0.3, 1.2),
        ("gap_m", 0.0, 40.0),
        ("lat_speed_mps", 0.5, 3.0),
        ("cutter_rel_speed_mps", -5.0, 5.0),
        ("reaction_time_s", 0.0, 1.5),
        ("sensor_range_m", 50.0, 200.0),
    ]
    return {name: {"dist": "uniform", "low": lo, "high": hi} for name, lo, hi in fields[:n]}


def _issue(raw: dict) -> str:
    with pytest.raises(ValidationError) as exc:
        parse_spec(raw)
    return format_issues(exc.value)


@pytest.mark.parametrize(("n", "method"), [(1, "boundary"), (7, "boundary"), (1, "worst_case")])
def test_two_to_six_swept_parameters(n: int, method: str) -> None:
    raw = _spec(method=method)
    raw["scenario"] = {"backend": "harness", **_swept(n)}
    text = _issue(raw)
    assert text.startswith("scenario: a search sweeps 2 to 6 numeric parameters"), text
    assert f"got {n}" in text


def test_six_swept_parameters_are_accepted() -> None:
    raw = _spec()
    raw["scenario"] = {"backend": "harness", **_swept(6)}
    assert parse_spec(raw).search is not None


def test_a_non_numeric_swept_parameter() -> None:
    raw = _spec()
    raw["scenario"]["vehicle"] = ["sedan", "suv"]
    text = _issue(raw)
    assert text.startswith("scenario.vehicle: a search sweeps numeric parameters only"), text


def test_a_swept_list_is_not_an_interval() -> None:
    raw = _spec()
    raw["scenario"]["gap_m"] = [5.0, 10.0]
    assert _issue(raw).startswith("scenario.gap_m: a search sweeps an interval")


def test_a_budget_below_one_round() -> None:
    text = _issue(_spec(budget_runs=15, round_runs=8))
    assert text.startswith("search.budget_runs: 15 is below the initial design"), text
    assert "sampling.n 12" in text and "search.round_runs 8" in text


@pytest.mark.parametrize(
    ("search", "field"),
    [
        ({"outcome": "crash"}, "search.outcome"),
        ({"method": "worst_case", "measure": "ttc"}, "search.measure"),
        ({"method": "sweep"}, "search.method"),
    ],
)
def test_unknown_outcome_measure_or_method(search: dict, field: str) -> None:
    text = _issue(_spec(**search))
    assert text.startswith(f"{field}: "), text


def test_an_unknown_planner_and_more_than_one_planner() -> None:
    raw = _spec()
    raw["planners"] = ["no_such_planner"]
    assert _issue(raw).startswith("planners[0]: unknown planner 'no_such_planner'")
    raw["planners"] = ["espp_apf", "apf_fb"]
    assert _issue(raw).startswith("planners: a search runs one planner, got 2")


def test_a_grid_or_a_measure_with_the_boundary_method() -> None:
    assert _issue(_spec(measure="min_ttc_s")).startswith("search.measure: goes with method")
    raw = _spec(method="worst_case", outcome="collision")
    assert _issue(raw).startswith("search.outcome: goes with method boundary")


def test_a_batch_of_a_search_spec_is_refused_before_any_run(tmp_path) -> None:
    from espp_traffic.batch.executor import run_batch

    with pytest.raises(ValueError, match=r"^search: a spec with a search section"):
        run_batch(parse_spec(_spec()), tmp_path / "b", workers=1)
    assert not (tmp_path / "b").exists()


def test_a_points_file_of_another_search_is_refused(tmp_path) -> None:
    spec = parse_spec(_spec())
    runs = SearchRuns(spec)
    runs.write_points(tmp_path)
    other = _spec()
    other["seed"] = 4  # another initial design
    with pytest.raises(ValueError, match="round 0 is not this spec's initial design"):
        SearchRuns.read(tmp_path, parse_spec(other))


# --------------------------------------------------------------- one real harness search


def test_a_small_real_boundary_search_on_the_harness_replays(tmp_path) -> None:
    raw = _spec(budget_runs=10, round_runs=4)
    raw["sampling"]["n"] = 6
    raw["scenario"]["gap_m"] = 8.0
    spec = parse_spec(raw)
    out = tmp_path / "real"
    result = run_search(spec, out, workers=1)
    assert (result.done, result.failed, result.rounds) == (10, 0, 2)
    report = json.loads((out / SEARCH_JSON).read_text())
    assert report["runs"] == 10 and report["outcome"] == "collision"
    rows = read_rows(out)
    assert {r["gap_m"] for r in rows} == {"8.0"}
    with (out / POINTS_CSV).open() as fh:
        last = list(csv.DictReader(fh))[-1]
    assert last["round"] == "1"
    rid = f"s{int(last['scenario_index']):05d}-espp_apf"
    stored = next(r for r in rows if r["run_id"] == rid)
    assert float(stored["mu"]) == float(last["scenario.mu"])
    replay = replay_run(out, rid, tmp_path / "trace.csv")
    assert replay.matches, replay.differences


def test_the_command_refuses_bad_input_before_any_run(tmp_path, capsys) -> None:
    import yaml

    from espp_traffic.cli import main

    raw = _spec(budget_runs=13)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert main(["search", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "espp-traffic search: error: search.budget_runs: 13 is below the initial design" in err
    assert not (tmp_path / "out").exists()
    assert main(["search", "paper", "--out", str(tmp_path / "out")]) == 2
    assert "search: the spec has no search section" in capsys.readouterr().err


@pytest.mark.dask
def test_a_search_on_dask_matches_the_local_pool(tmp_path) -> None:
    import distributed

    spec = parse_spec(_spec(budget_runs=20))
    local = tmp_path / "local"
    run_search(spec, local, workers=1, run_fn=search_fakes.half_plane_run)
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None, silence_logs=40
    ) as cluster:
        remote = tmp_path / "dask"
        run_search(
            spec, remote, scheduler=cluster.scheduler_address, run_fn=search_fakes.half_plane_run
        )
    assert (remote / POINTS_CSV).read_text() == (local / POINTS_CSV).read_text()
    assert _rows_without_wall_clock(remote) == _rows_without_wall_clock(local)


# --------------------------------------------------------------- the committed comparisons


def _bench():
    """benchmarks/bench_search.py as a module (the benchmarks are scripts, not a package)."""
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_search.py"
    spec = importlib.util.spec_from_file_location("bench_search", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_search", module)
    spec.loader.exec_module(module)
    return module


_RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results" / "search"


def test_isolated_points_of_a_hand_built_grid() -> None:
    import pandas as pd

    bench = _bench()
    # 5 x 5: collisions fill columns 0-2, but for one escape at (2, 0) inside them; one
    # collision at (2, 4) alone outside: exactly those two are unlike most neighbours
    table = np.zeros((5, 5), dtype=bool)
    table[:, :3] = True
    table[2, 0] = False
    table[2, 4] = True
    a, b = np.meshgrid(np.arange(5.0), np.arange(5.0), indexing="ij")
    grid = pd.DataFrame({"p": a.ravel(), "q": b.ravel()})
    flags = bench._neighbour_majority(grid, ["p", "q"], table.ravel())
    expected = np.zeros((5, 5), dtype=bool)
    expected[2, 0] = expected[2, 4] = True
    assert (flags.reshape(5, 5) == expected).all()
    # not a full grid: no neighbours to count
    assert bench._neighbour_majority(grid.iloc[:-1], ["p", "q"], table.ravel()[:-1]) is None


@pytest.mark.parametrize(
    ("search_dir", "grid_dir", "json_name"),
    [
        ("boundary", "grid", "boundary-vs-grid.json"),
        ("gap-speed/boundary", "gap-speed/grid", "gap-speed/boundary-vs-grid.json"),
    ],
)
def test_the_committed_boundary_comparisons_recompute(search_dir, grid_dir, json_name) -> None:
    """bench_search.py boundary, from the committed folders, gives the committed figures."""
    bench = _bench()
    with threadpool_limits(limits=1):
        got = bench.compare_boundary(_RESULTS / search_dir, _RESULTS / grid_dir)
    want = json.loads((_RESULTS / json_name).read_text())
    assert set(got) == set(want)
    for key, value in want.items():
        if isinstance(value, float) or (
            isinstance(value, list) and value and isinstance(value[0], float)
        ):
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert got[key] == value, key
    # the acceptance figures themselves, against a count of the grid's own rows
    rows = read_rows(_RESULTS / grid_dir)
    hits = sum(r["outcome"] == "collision" for r in rows)
    assert got["grid_share"] == hits / len(rows)
    assert got["misclassified_measured"] == got["misclassified_points"] / len(rows)
    lo, hi = want["misclassified_estimate_interval"]
    assert got["estimate_covers_measured"] == (lo <= got["misclassified_measured"] <= hi)


def test_the_committed_pilots_and_the_space_they_chose() -> None:
    bench = _bench()
    want = json.loads((_RESULTS / "pilots" / "pilots.json").read_text())
    got = bench.choose_pilot(
        [bench.pilot_summary(_RESULTS / "pilots" / p["pilot"]) for p in want["pilots"]]
    )
    got["references"] = [
        bench.pilot_summary(_RESULTS / "pilots" / p["pilot"]) for p in want["references"]
    ]
    assert got == want
    # each pilot's counts against its rows by hand: a full 12 x 12 grid of cell centres
    for p in want["pilots"]:
        rows = read_rows(_RESULTS / "pilots" / p["pilot"])
        assert len(rows) == p["runs"] == 144
        assert p["share"] == sum(r["outcome"] == "collision" for r in rows) / len(rows)
    # the criterion by hand: in [10 %, 90 %], the fewest isolated flips
    eligible = [p for p in want["pilots"] if 0.1 <= p["share"] <= 0.9]
    assert got["chosen"] == min(eligible, key=lambda p: p["isolated_points"])["pilot"]
    assert (_RESULTS / got["chosen"] / "grid").is_dir()


def test_the_committed_flip_explanation_recomputes_from_its_runs() -> None:
    bench = _bench()
    want = json.loads((_RESULTS / "flips-vs-trigger.json").read_text())
    got = bench._flips_report(
        Path(want["grid"]),
        [d.split(".", 1)[1] for d in want["dimensions"]],
        want["runs"],
        want["outcome"],
    )
    got["grid"] = want["grid"]
    assert got == want
    # every run the trigger fired for at its first open gate stopped safely
    fired = [r for r in want["runs"] if r["gate"]["triggered"]]
    assert fired and all(r["outcome"] != "collision" for r in fired)


def test_a_flip_pair_differs_in_the_sign_of_the_lateral_force_at_the_first_open_gate() -> None:
    """Two neighbouring grid runs (mu 0.64875, 33.4375 and 34.0625 m/s): rerun, the safe one
    triggers at the first open gate with the field pushing the ego down, the colliding one
    does not, with the field pushing it up; the ego's lateral positions there differ by
    millimetres."""
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.runner import run_one

    bench = _bench()
    spec = parse_spec(
        json.loads((_RESULTS / "grid" / "manifest.json").read_text())["spec"], recorded=True
    )
    runs = BatchRuns(spec)
    seen = {}
    for rid in ("s01175-espp_apf", "s01215-espp_apf"):
        _, rs = runs[runs.index_of(rid)]
        probe = bench._FirstOpenGate(rs)
        out = run_one(rs, observers=[probe])
        seen[rid] = (out.result.outcome, probe.found)
    (o_safe, g_safe), (o_hit, g_hit) = seen["s01175-espp_apf"], seen["s01215-espp_apf"]
    assert (o_safe, o_hit) == ("safe_stop", "collision")
    assert g_safe["t_s"] == pytest.approx(g_hit["t_s"])
    assert g_safe["triggered"] and g_safe["total_fy"] < 0.0
    assert not g_hit["triggered"] and g_hit["total_fy"] > 0.0
    assert abs(g_safe["ego_y_m"] - g_hit["ego_y_m"]) < 0.005
    # the net lateral force is a small residual of the lane field's
    assert abs(g_hit["total_fy"]) < 0.05 * abs(g_hit["lane_fy"])


def test_leave_one_out_means_are_refits_without_the_run() -> None:
    from sklearn.gaussian_process import GaussianProcessRegressor

    bench = _bench()
    rng = np.random.default_rng(5)
    U = rng.random((30, 2))
    y = U[:, 0] + 0.3 * U[:, 1] > 0.6
    y[3] = not y[3]  # one flip
    model = boundary.fit_classifier(U, y, 0)
    assert model is not None
    loo = bench.loo_means(model.gpr)
    for i in (0, 3, 17):
        keep = np.arange(len(U)) != i
        refit = GaussianProcessRegressor(kernel=model.gpr.kernel_, optimizer=None)
        refit.fit(U[keep], np.where(y[keep], 1.0, -1.0))
        assert loo[i] == pytest.approx(float(refit.predict(U[i : i + 1])[0]), abs=1e-8)
