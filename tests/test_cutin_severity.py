"""The one cut-in severity monitor against hand-computed crossings, gaps and TTCs."""

from __future__ import annotations

import math

import pytest

from espp_traffic.cutin import CutinProfile
from espp_traffic.cutin_severity import CutinSeverityMonitor, bumper_gap_m, ego_front_x_m
from espp_traffic.harness import SceneWorld
from espp_traffic.schema import RunSpec, ScenarioParams
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.vehicle.params import SEDAN

EDGE_M = 4.0  # the ego lane's left edge in the paper's scene


def _front(x_cg_m: float) -> float:
    # heading 0: the geometric centre is (lf - lr)/2 ahead of the CG, the front L/2 further
    return x_cg_m + 0.5 * (SEDAN.lf_m - SEDAN.lr_m) + 0.5 * SEDAN.length_m


def _cutter(x_m: float, y_m: float, vx_mps: float, lat_mps: float = 0.0) -> ObstacleState:
    heading = math.atan2(lat_mps, vx_mps)
    speed = math.hypot(vx_mps, lat_mps)
    return ObstacleState("cutter", x_m, y_m, heading, speed, 0.0, 4.8, 1.6, lat_speed_mps=lat_mps)


def test_front_bumper_and_gap_by_hand() -> None:
    ego = EgoState(0.0, 100.0, 2.0, 0.0, 30.0)
    assert ego_front_x_m(ego, SEDAN) == pytest.approx(_front(100.0), abs=1e-12)
    # yawed by 0.2 rad: the front's x is the centre's x plus L/2 cos(0.2)
    yawed = EgoState(0.0, 100.0, 2.0, 0.2, 30.0)
    centre_x = 100.0 + 0.5 * (SEDAN.lf_m - SEDAN.lr_m) * math.cos(0.2)
    want = centre_x + 0.5 * SEDAN.length_m * math.cos(0.2)
    assert ego_front_x_m(yawed, SEDAN) == pytest.approx(want, abs=1e-12)
    assert bumper_gap_m(110.0, _cutter(120.0, 6.0, 30.0)) == pytest.approx(7.6)


def test_crossing_is_interpolated_between_two_control_steps() -> None:
    m = CutinSeverityMonitor(SEDAN, EDGE_M)
    ego_x = 100.0
    # before the start nothing is recorded
    assert m.update(0.5, EgoState(0.5, ego_x, 2.0, 0.0, 30.0), _cutter(150.0, 6.0, 20.0)) is None
    assert m.info.peak_lat_speed_mps == 0.0 and not m.started
    m.start(1.0)
    # near side 5.1 - 0.8 = 4.3 at t 1.00, 4.7 - 0.8 = 3.9 at t 1.01: crosses at f = 0.75
    f0 = _front(ego_x)
    c0 = _cutter(f0 + 10.0 + 2.4, 5.1, 20.0, -1.5)
    assert m.update(1.0, EgoState(1.0, ego_x, 2.0, 0.0, 30.0), c0) is None
    f1 = _front(ego_x + 0.3)
    c1 = _cutter(f1 + 9.8 + 2.4, 4.7, 20.0, -2.5)
    t_cross = m.update(1.01, EgoState(1.01, ego_x + 0.3, 2.0, 0.0, 30.0), c1)
    assert t_cross == pytest.approx(1.0075, abs=1e-12)
    info = m.info
    assert info.cross_time_s == t_cross
    assert info.gap_at_cross_m == pytest.approx(10.0 + 0.75 * (9.8 - 10.0), abs=1e-9)
    assert info.ttc_at_cross_s == pytest.approx(9.85 / 10.0, abs=1e-9)  # closing 30 - 20
    assert info.peak_lat_speed_mps == pytest.approx(2.5)
    # recorded once: a later step deeper in the lane changes the peak only
    c2 = _cutter(f1 + 5.0, 3.0, 20.0, -3.0)
    assert m.update(1.02, EgoState(1.02, ego_x + 0.6, 2.0, 0.0, 30.0), c2) is None
    assert info.cross_time_s == t_cross and info.peak_lat_speed_mps == pytest.approx(3.0)


def test_closing_speed_is_the_road_frame_velocity_and_first_sample_inside_is_taken() -> None:
    m = CutinSeverityMonitor(SEDAN, EDGE_M)
    m.start(0.0)
    # yawed ego with side slip: road-frame vx = 30 cos 0.1 - 1 sin 0.1
    ego = EgoState(0.0, 100.0, 2.0, 0.1, 30.0, vy_mps=1.0)
    front = ego_front_x_m(ego, SEDAN)
    cutter = _cutter(front + 6.0 + 2.4, 4.5, 25.0)  # near side 3.7: already inside
    assert m.update(0.0, ego, cutter) == 0.0
    closing = 30.0 * math.cos(0.1) - 1.0 * math.sin(0.1) - 25.0
    assert m.info.gap_at_cross_m == pytest.approx(6.0, abs=1e-9)
    assert m.info.ttc_at_cross_s == pytest.approx(6.0 / closing, rel=1e-12)


def test_no_ttc_when_not_closing_and_no_update_without_a_cutter() -> None:
    m = CutinSeverityMonitor(SEDAN, EDGE_M)
    m.start(0.0)
    ego = EgoState(0.0, 100.0, 2.0, 0.0, 30.0)
    assert m.update(0.0, ego, None) is None
    assert m.update(0.0, ego, _cutter(_front(100.0) + 5.0 + 2.4, 4.0, 32.0, -2.0)) == 0.0
    assert m.info.gap_at_cross_m == pytest.approx(5.0) and m.info.ttc_at_cross_s is None
    with pytest.raises(ValueError, match="lane_edge_m"):
        CutinSeverityMonitor(SEDAN, math.nan)


@pytest.mark.parametrize(("rel_mps", "gap_m"), [(2.0, None), (-3.0, 8.0)])
def test_scene_world_crossing_gap_and_ttc_in_closed_form(rel_mps: float, gap_m) -> None:
    """The harness's cut-in through the shared monitor: the crossing to microseconds."""
    spec = RunSpec(
        scenario=ScenarioParams(
            cutter_rel_speed_mps=rel_mps, gap_m=gap_m, lat_speed_mps=2.0, cutter_decel_mps2=0.0
        )
    )
    world = SceneWorld(spec)
    ego = world.start()
    assert world.external_collisions() is None  # no collision engine of its own
    t_s = 0.0
    for k in range(1, 400):  # the loop's order: obstacles at t, then advance to t + T_s
        world.obstacles(t_s)
        t_s = k * 0.01
        ego = EgoState(t_s, ego.x_m + 30.0 * 0.01, ego.y_m, 0.0, 30.0)
        world.advance(t_s, ego)
    prof = CutinProfile.build(
        x0_m=0.0,
        y0_m=6.0,
        y_target_m=2.0,
        speed0_mps=30.0 + rel_mps,
        peak_lat_speed_mps=2.0,
        decel_mps2=0.0,
        width_m=1.6,
        y_lane_edge_m=EDGE_M,
    )
    t_cross = prof.time_at_lateral(EDGE_M + 0.8)  # the near side at the edge
    want_gap = (gap_m if gap_m is not None else SEDAN.length_m) + rel_mps * t_cross
    info = world.cutin()
    assert info.start_time_s == pytest.approx(1.0)
    # between control steps 10 ms apart: the sinusoid's curvature leaves microseconds
    assert info.cross_time_s == pytest.approx(1.0 + t_cross, abs=1e-5)
    assert info.gap_at_cross_m == pytest.approx(want_gap, abs=1e-4)
    if rel_mps < 0.0:
        assert info.ttc_at_cross_s == pytest.approx(want_gap / -rel_mps, abs=1e-4)
    else:
        assert info.ttc_at_cross_s is None
    assert info.peak_lat_speed_mps == pytest.approx(2.0, abs=1e-3)
