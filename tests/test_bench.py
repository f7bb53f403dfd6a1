"""``espp-traffic bench`` and ``espp_traffic.bench``: the mechanics (never a wall-clock limit)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from espp_traffic import __version__
from espp_traffic import bench as bench_mod
from espp_traffic.cli import main
from espp_traffic.cli._common import EXIT_USAGE
from espp_traffic.harness import SceneWorld

REQUIRED = {
    "planner": str,
    "planner_step_p50_ms": float,
    "planner_step_p99_ms": float,
    "closed_loop_rtf": float,
    "sumo_only_rtf": float,
    "ratio_sumo_only_to_closed_loop": float,
    "per_obstacle_us": float,
    "load_average": dict,
    "versions": dict,
}


def test_quantile_is_numpys_linear_percentile() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 100):
        xs = list(rng.exponential(size=n))
        for q in (0.0, 0.5, 0.9, 0.99, 1.0):
            assert bench_mod._quantile(xs, q) == pytest.approx(
                float(np.percentile(xs, 100 * q)), rel=1e-12
            )


def test_per_obstacle_slope_is_the_least_squares_slope(monkeypatch: pytest.MonkeyPatch) -> None:
    # hand-built step times: 100 us + 5 us per extra vehicle (+ noise that averages out)
    def fake(planner: str, n: int) -> list[float]:
        base = 0.1 + 0.005 * n
        return [base - 0.001, base, base + 0.002]  # ms; the median is ``base``

    monkeypatch.setattr(bench_mod, "_scene_step_ms", fake)
    slope, medians = bench_mod.per_obstacle_cost("espp_apf", (0, 2, 4, 8))
    assert slope == pytest.approx(5.0, rel=1e-9)
    assert medians == pytest.approx({0: 100.0, 2: 110.0, 4: 120.0, 8: 140.0}, rel=1e-9)
    fit = np.polyfit([0, 1, 3], [1.0, 2.5, 2.0], 1)[0]
    monkeypatch.setattr(bench_mod, "_scene_step_ms", lambda p, n: [{0: 1.0, 1: 2.5, 3: 2.0}[n]])
    assert bench_mod.per_obstacle_cost("espp_apf", (0, 1, 3))[0] == pytest.approx(1e3 * fit)
    with pytest.raises(ValueError, match="counts"):
        bench_mod.per_obstacle_cost("espp_apf", (2, 2))


def test_the_extra_vehicles_are_in_range_behind_the_ego_and_follow_it() -> None:
    spec = bench_mod.scene_spec("espp_apf")
    inner = SceneWorld(spec)
    world = bench_mod._WithFollowers(inner, 3, inner.road.lane_centres_m[1])
    ego = world.start()
    obs = world.obstacles(0.0)
    followers = [o for o in obs if o.vehicle_id.startswith("follower")]
    assert len(followers) == 3 and len(obs) == 3 + len(inner.obstacles(0.0))
    for i, o in enumerate(followers):
        assert o.x_m == pytest.approx(ego.x_m - bench_mod.EXTRA_SPACING_M * (i + 1))
        assert o.y_m == inner.road.lane_centres_m[1]
        assert o.speed_mps == ego.vx_mps
        assert math.hypot(o.x_m - ego.x_m, o.y_m - ego.y_m) < spec.scenario.sensor_range_m
    moved = dataclasses.replace(ego, t_s=0.01, x_m=ego.x_m + 0.3)
    world.advance(0.01, moved)
    first = next(o for o in world.obstacles(0.01) if o.vehicle_id == "follower0")
    assert first.x_m == pytest.approx(moved.x_m - bench_mod.EXTRA_SPACING_M)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--repeats", "0"], "--repeats"),
        (["--traffic", "-1"], "--traffic"),
    ],
)
def test_bad_input_is_a_usage_error_naming_the_flag(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", *argv]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("espp-traffic bench: error:") and needle in err


@pytest.mark.parametrize("argv", [["--planner", "nope"], ["--network", "nowhere"]])
def test_unknown_planner_or_network_is_a_usage_error(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv])
    assert exc.value.code == EXIT_USAGE
    assert "invalid choice" in capsys.readouterr().err


def test_library_refuses_bad_input_naming_the_field() -> None:
    with pytest.raises(ValueError, match="planner"):
        bench_mod.run_bench("nope")
    with pytest.raises(ValueError, match="network"):
        bench_mod.run_bench("espp_apf", "nowhere")
    with pytest.raises(ValueError, match="seeds"):
        bench_mod.run_bench("espp_apf", seeds=0)


@pytest.mark.sumo
@pytest.mark.slow
def test_bench_json_has_every_field_with_its_type(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--seeds", "1", "--repeats", "1", "--traffic", "600", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key, kind in REQUIRED.items():
        assert isinstance(out[key], kind), key
    assert out["planner"] == "espp_apf" and out["network"] == "paper"
    assert out["traffic_vph"] == 600.0 and out["seeds"] == 1
    assert 0.0 < out["planner_step_p50_ms"] <= out["planner_step_p99_ms"]
    assert out["ratio_sumo_only_to_closed_loop"] == pytest.approx(
        out["sumo_only_rtf"] / out["closed_loop_rtf"], rel=1e-12
    )
    (loop,) = out["closed_loop_runs"]
    (alone,) = out["sumo_only_runs"]
    # the baseline covers the closed loop's simulated time, same seed
    assert alone["sim_s"] == loop["sim_s"] > 0.0 and alone["seed"] == loop["seed"] == 0
    assert out["closed_loop_rtf"] == pytest.approx(loop["sim_s"] / loop["loop_wall_s"])
    assert loop["control_steps"] == round(loop["sim_s"] / 0.01)
    assert out["closed_loop_us_per_step"] == pytest.approx(
        1e6 * loop["loop_wall_s"] / loop["control_steps"]
    )
    assert out["closed_loop_cpu_us_per_step"] == pytest.approx(
        1e6 * loop["loop_cpu_s"] / loop["control_steps"]
    )
    assert loop["loop_cpu_s"] > 0.0
    assert sorted(out["per_obstacle_median_us"]) == sorted(
        str(n) for n in bench_mod.OBSTACLE_COUNTS
    )
    assert set(out["load_average"]) == {"start", "end"}
    assert out["versions"]["espp-traffic"] == __version__
    assert set(bench_mod.VERSION_PACKAGES) <= set(out["versions"])
