"""Verdicts with margins, the outcome column, the combined acceleration and the
friction-bounded cut-in, against hand-built cases and closed forms."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from espp_traffic.batch.sampling import expand
from espp_traffic.batch.spec import load_spec, parse_spec, preset_names
from espp_traffic.geometry import Box
from espp_traffic.loop import Action, Dynamics, LoopStep, Verdicts, outcome_of
from espp_traffic.road import Road
from espp_traffic.schema import OUTCOMES, RunResult, RunSpec, ScenarioParams, scenario_columns
from espp_traffic.types import Command, EgoState, ObstacleState
from espp_traffic.world import CutinInfo

G = 9.81
ROAD = Road(lane_widths_m=(3.75, 3.75), shoulder_width_m=3.5)
L, W = 4.8, 1.8  # the ego's body in these hand-built steps (a centred CG)


# ---------------------------------------------------------------- cut-in and friction


@pytest.mark.parametrize("name", preset_names())
def test_no_preset_scenario_brakes_the_cutter_beyond_mu_g(name: str) -> None:
    for _, rs in expand(load_spec(name)):
        sc = rs.scenario
        row = scenario_columns(rs)
        assert row["cutter_decel_mps2"] <= sc.mu * G * (1 + 1e-12), rs.run_id
        assert row["cutter_decel_share"] == pytest.approx(row["cutter_decel_mps2"] / (sc.mu * G))
        assert 0.0 < row["cutter_decel_share"] <= 1.0 + 1e-12


def test_share_resolves_to_a_deceleration_and_back() -> None:
    sc = ScenarioParams(mu=0.5, cutter_decel_share=0.8)
    assert sc.cutter_decel_resolved_mps2 == pytest.approx(0.8 * 0.5 * 9.81)
    row = scenario_columns(RunSpec(scenario=sc))
    assert (row["cutter_decel_mps2"], row["cutter_decel_share"]) == pytest.approx((3.924, 0.8))
    # neither field: full braking at mu g, share 1; an explicit value: its share
    assert scenario_columns(RunSpec(scenario=ScenarioParams(mu=0.6)))["cutter_decel_share"] == 1
    explicit = ScenarioParams(mu=0.6, cutter_decel_mps2=2.943)
    assert explicit.cutter_decel_resolved_share == pytest.approx(0.5)


def test_explicit_braking_beyond_mu_g_is_refused_naming_value_and_bound() -> None:
    with pytest.raises(ValueError, match=r"cutter_decel_mps2: 7\.8 m/s\^2 .* 4\.415 m/s\^2"):
        ScenarioParams(mu=0.45, cutter_decel_mps2=7.8)
    with pytest.raises(ValueError, match="cutter_decel_share"):
        ScenarioParams(mu=0.45, cutter_decel_mps2=2.0, cutter_decel_share=0.5)
    with pytest.raises(ValueError, match="cutter_decel_share"):
        ScenarioParams(cutter_decel_share=1.2)
    ScenarioParams(mu=0.45, cutter_decel_mps2=0.45 * 9.81)  # at the bound is allowed


def _spec(**scenario: object) -> dict[str, object]:
    return {
        "name": "t",
        "planners": ["espp_apf"],
        "sampling": {"method": "lhs", "n": 4},
        "scenario": scenario,
    }


def test_a_spec_that_can_brake_beyond_mu_g_is_refused_before_any_run() -> None:
    mu = {"dist": "uniform", "low": 0.45, "high": 0.8}
    decel = {"dist": "uniform", "low": 2.0, "high": 7.8}
    with pytest.raises(ValueError) as err:
        parse_spec(_spec(mu=mu, cutter_decel_mps2=decel))
    text = str(err.value)
    assert "scenario.cutter_decel_mps2" in text and "7.8 m/s^2" in text
    assert "4.415 m/s^2" in text and "cutter_decel_share" in text
    # within the bound at the lowest mu it passes; a list is checked at its extremes
    parse_spec(_spec(mu=mu, cutter_decel_mps2={"dist": "uniform", "low": 1.0, "high": 4.4}))
    with pytest.raises(ValueError, match="cutter_decel_mps2"):
        parse_spec(_spec(mu=[0.3, 0.8], cutter_decel_mps2=[2.0, 3.0]))
    # mu not given: the default 0.75 bounds it (7.3575 m/s^2)
    with pytest.raises(ValueError, match=r"mu g = 7\.357 m/s"):
        parse_spec(_spec(cutter_decel_mps2=7.5))
    # a recorded folder's spec is still read (its bins, its dashboard)
    parse_spec(_spec(mu=mu, cutter_decel_mps2=decel), recorded=True)
    shares = parse_spec(_spec(mu=mu, cutter_decel_share={"dist": "uniform", "low": 0.3, "high": 1}))
    assert all(rs.scenario.cutter_decel_resolved_share <= 1 for _, rs in expand(shares))


# ---------------------------------------------------------------- verdicts


def _ego(x: float, y: float, heading: float = 0.0, speed: float = 0.0) -> EgoState:
    return EgoState(t_s=0.0, x_m=x, y_m=y, heading_rad=heading, vx_mps=speed)


def _obstacle(x: float, y: float, vid: str = "cutter") -> ObstacleState:
    return ObstacleState(vid, x, y, 0.0, 0.0, 0.0, L, W)


def _step(
    ego: EgoState,
    obstacles: tuple[ObstacleState, ...] = (),
    end: str | None = "standstill",
    contact: int | None = None,
) -> LoopStep:
    return LoopStep(
        k=0,
        t_s=5.0,
        period_s=0.01,
        ego=ego,
        ego_box=Box(ego.x_m, ego.y_m, ego.heading_rad, L, W),
        obstacles=obstacles,
        obstacle_boxes=tuple(Box(o.x_m, o.y_m, 0.0, L, W) for o in obstacles),
        contact=contact,
        cutin=CutinInfo(start_time_s=0.0),
        end_reason=end,  # type: ignore[arg-type]
        action=None,
    )


def _verdict(margin: float, *steps: LoopStep) -> dict[str, object]:
    v = Verdicts(ROAD, margin)
    for s in steps:
        v.update(s)
    return v.fields()


def test_clearances_at_a_stop_on_the_shoulder_are_the_hand_computed_gaps() -> None:
    # body 1.8 m wide centred at y = -1.5: spans [-2.4, -0.6]; the edge is at -3.5
    cutter = _obstacle(100.0 + L + 0.3, 1.875)  # in lane 0, ahead and to the left
    f = _verdict(0.0, _step(_ego(100.0, -1.5), (cutter,)))
    dx, dy = 0.3, (1.875 - W / 2) - (-0.6)  # corner to corner
    assert f["stop_clearance_m"] == pytest.approx(math.hypot(dx, dy))
    assert f["stop_edge_clearance_m"] == pytest.approx(-2.4 - (-3.5))
    assert f["safe_stop"] is True and f["outcome"] == "safe_stop"
    # a margin the gap to the cutter (2.78 m) meets, the edge (1.1 m) does not
    f = _verdict(1.5, _step(_ego(100.0, -1.5), (cutter,)))
    assert f["safe_stop"] is False and f["outcome"] == "stopped_off_road"
    # the cutter on the shoulder right ahead: 0.3 m gap, a margin of 0.5 m fails it
    close = _obstacle(100.0 + L + 0.3, -1.5)
    f = _verdict(0.5, _step(_ego(100.0, -1.5), (close,)))
    assert f["stop_clearance_m"] == pytest.approx(0.3)
    assert f["safe_stop"] is False and f["outcome"] == "stopped_straddling"
    assert _verdict(0.25, _step(_ego(100.0, -1.5), (close,)))["outcome"] == "safe_stop"


def test_rotated_body_edge_clearance_is_its_lowest_corner() -> None:
    h = 0.2  # the lowest corner: centre minus (L sin h + W cos h) / 2
    f = _verdict(0.0, _step(_ego(50.0, -1.5, heading=h)))
    low = -1.5 - 0.5 * (L * math.sin(h) + W * math.cos(h))
    assert f["stop_edge_clearance_m"] == pytest.approx(low + 3.5)
    assert f["stop_clearance_m"] is None  # no vehicle in range


@pytest.mark.parametrize(
    ("y", "expected"),
    [
        (1.875, "stopped_in_lane"),  # lane 0's centre
        (0.0, "stopped_straddling"),  # across the lane edge
        (-3.2, "stopped_off_road"),  # the lowest corner at -4.1, beyond the edge
        (-1.75, "safe_stop"),
    ],
)
def test_where_a_stop_ends_decides_its_outcome(y: float, expected: str) -> None:
    assert _verdict(0.0, _step(_ego(10.0, y)))["outcome"] == expected


def test_an_excursion_off_the_pavement_makes_any_later_stop_off_road() -> None:
    out = _step(_ego(0.0, -3.3, speed=10.0), end=None)  # lowest corner -4.2
    f = _verdict(0.0, out, _step(_ego(20.0, -1.75)))
    assert f["left_pavement"] is True and f["safe_stop"] is False
    assert f["outcome"] == "stopped_off_road"


def test_collision_and_time_limit_outcomes() -> None:
    hit = _step(_ego(0.0, 1.875, speed=10.0), (_obstacle(4.0, 1.875),), "collision", 0)
    f = _verdict(0.0, hit)
    assert (f["outcome"], f["collision"], f["stop_clearance_m"]) == ("collision", True, None)
    f = _verdict(0.0, _step(_ego(0.0, 1.875, speed=10.0), end="time_limit"))
    assert f["outcome"] == "moving_at_time_limit" and f["stop_edge_clearance_m"] is None


def test_outcome_set_is_closed_and_error_rows_say_error() -> None:
    assert OUTCOMES == (
        "collision",
        "safe_stop",
        "stopped_in_lane",
        "stopped_off_road",
        "stopped_straddling",
        "moving_at_time_limit",
        "error",
    )
    cols = scenario_columns(RunSpec())
    assert RunResult(**cols, status="error", end_reason="error").outcome == "error"
    with pytest.raises(ValueError, match="outcome"):
        RunResult(**cols, end_reason="standstill", outcome="error")
    with pytest.raises(ValueError, match="outcome"):
        RunResult(**cols, status="error", end_reason="error", outcome="safe_stop")
    assert (
        outcome_of(
            end_reason="error",
            safe_stop=False,
            left_pavement=False,
            y_low_m=0.0,
            y_high_m=1.0,
            road=ROAD,
            margin_m=0.0,
        )
        == "error"
    )


# ---------------------------------------------------------------- dynamics


def test_combined_acceleration_is_the_largest_hypotenuse() -> None:
    d = Dynamics(plant=_NoSaturation())
    for ax, ay in [(-7.0, 0.5), (-3.0, 4.0), (-1.0, 4.8)]:
        before = _ego(0.0, 0.0, speed=20.0)
        after = EgoState(0.01, 0.2, 0.0, 0.0, 20.0, ax_mps2=ax, ay_mps2=ay)
        step = _step(before, end=None)
        step = LoopStep(
            **{f: getattr(step, f) for f in LoopStep.__slots__ if f != "action"},
            action=Action(Command(0.0), None, 0.0, after),
        )
        d.update(step)
    f = d.fields()
    assert f["max_abs_combined_accel_mps2"] == pytest.approx(math.hypot(-7.0, 0.5))
    assert f["max_abs_lat_accel_mps2"] == pytest.approx(4.8)


class _Diag:
    tyre_saturated = False


class _NoSaturation:
    t_s = 0.0
    diagnostics = _Diag()


def test_harness_run_reports_outcome_clearances_and_friction_use() -> None:
    from espp_traffic.runner import run_one

    for planner in ("espp_apf", "cpf_cs"):
        spec = RunSpec(planner=planner, scenario=ScenarioParams(ego_speed_mps=30.0))
        row = run_one(spec).result
        assert row.status == "ok" and row.outcome in OUTCOMES
        assert (row.outcome == "safe_stop") == row.safe_stop
        assert (row.outcome == "collision") == row.collision
        assert row.max_abs_combined_accel_mps2 is not None
        assert row.max_abs_lat_accel_mps2 is not None
        assert row.max_abs_combined_accel_mps2 >= row.max_abs_lat_accel_mps2
        # the tyres give at most mu m g in all; drag and rolling resistance add well
        # under 0.5 m/s^2 at these speeds
        assert row.max_abs_combined_accel_mps2 <= 0.75 * G + 0.5
        if row.end_reason == "standstill":
            assert row.stop_edge_clearance_m is not None
            assert row.safe_stop == (
                row.stop_edge_clearance_m >= 0
                and row.stop_y_m is not None
                and row.stop_y_m < 0
                and not row.left_pavement
                and row.outcome == "safe_stop"
            )


# ---------------------------------------------------------------- traces


def test_cli_trace_keeps_millimetres_far_down_the_road(tmp_path) -> None:
    from espp_traffic.cli._common import write_run_trace

    class _Out:
        trace = pd.DataFrame({"t_s": [0.01], "x_m": [12345.678912345], "y_m": [-1.2345678]})

        class result:
            run_id = "r"

    path = tmp_path / "t.csv"
    write_run_trace(_Out(), str(path))
    back = pd.read_csv(path)
    assert back["x_m"][0] == 12345.678912345  # %.6g would give 12345.7
    assert back["y_m"][0] == -1.2345678


# ------------------------------------------------------------- per-step bookkeeping


def test_each_step_keeps_the_cutin_as_it_was_then() -> None:
    """The loop's cut-in snapshots: a copy per change, never the world's live object."""
    import copy
    import dataclasses

    from espp_traffic.loop import _CutinSnapshots

    live = CutinInfo(cutter_id="cutter")
    snap = _CutinSnapshots()
    first = snap(live)
    assert first is not live and first == copy.copy(live)
    assert snap(live) is first  # unchanged: the same snapshot again
    live.start_time_s = 1.25
    live.peak_lat_speed_mps = 0.4
    second = snap(live)
    assert second is not first and second == copy.copy(live)
    assert first.start_time_s is None and first.peak_lat_speed_mps == 0.0  # kept as it was
    live.peak_lat_speed_mps = 0.7
    third = snap(live)
    assert second.peak_lat_speed_mps == 0.4 and third.peak_lat_speed_mps == 0.7
    # every field of CutinInfo travels into the snapshot
    for f in dataclasses.fields(CutinInfo):
        if f.name != "cutter_id":
            setattr(live, f.name, 3.5)
    assert dataclasses.asdict(snap(live)) == dataclasses.asdict(live)


def test_dynamics_reads_the_plants_own_saturation_flag() -> None:
    """A plant with a ``tyre_saturated`` property is read through it, others through
    their diagnostics; the counted time is the same either way."""

    class _Diag:
        tyre_saturated = True

    class WithDiagnostics:
        t_s = 0.0
        diagnostics = _Diag()

    class WithFlag(WithDiagnostics):
        @property
        def tyre_saturated(self) -> bool:
            return True

        @property
        def diagnostics(self) -> _Diag:  # type: ignore[override]
            raise AssertionError("the flag alone must be read")

    ego = EgoState(0.0, 0.0, 0.0, 0.0, 20.0)
    step = LoopStep(
        k=0,
        t_s=1.0,
        period_s=0.01,
        ego=ego,
        ego_box=Box(0.0, 0.0, 0.0, L, W),
        obstacles=(),
        obstacle_boxes=(),
        contact=None,
        cutin=CutinInfo(start_time_s=0.5),
        end_reason=None,
        action=Action(Command(0.0), None, 0.1, ego),
    )
    for plant in (WithDiagnostics(), WithFlag()):
        d = Dynamics(plant)  # type: ignore[arg-type]
        d.update(step)
        d.update(step)
        assert d.fields()["tyre_saturation_s"] == pytest.approx(0.02)
