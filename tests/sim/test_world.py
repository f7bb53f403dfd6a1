"""The SUMO world against hand-built answers: takeover, poses, collisions, cut-ins."""

from __future__ import annotations

import math

import pytest
from sim_helpers import T_S, cruise, make_spec

from espp_traffic.geometry import Box, body_box, overlap
from espp_traffic.sim.network import road_from_network
from espp_traffic.sim.world import EGO_ID, SumoWorld
from espp_traffic.types import EgoState, ObstacleState
from espp_traffic.vehicle.params import vehicle_params
from espp_traffic.world import WorldError

pytestmark = pytest.mark.sumo

SEDAN = vehicle_params("sedan")


def _box(o: ObstacleState) -> Box:
    return Box(o.x_m, o.y_m, o.heading_rad, o.length_m, o.width_m)


def _ego_box(e: EgoState) -> Box:
    p = SEDAN
    return body_box(e.x_m, e.y_m, e.heading_rad, p.lf_m, p.lr_m, p.length_m, p.width_m)


def _cutter(obs: list[ObstacleState]) -> ObstacleState:
    (c,) = [o for o in obs if o.vehicle_id == "cutter"]
    return c


def _drive(world: SumoWorld, ego: EgoState, until_s: float, **hold: float):
    """Advance the world with the ego cruising; yield (t, ego, obstacles) per control step."""
    k = round(ego.t_s / T_S)
    while k * T_S < until_s - 1e-9:
        k += 1
        ego = cruise(ego, k * T_S, **hold)
        world.advance(k * T_S, ego)
        yield k * T_S, ego, world.obstacles(k * T_S)


def test_takeover_state_is_the_ego_at_constant_speed(open_world) -> None:
    w = SumoWorld(make_spec(ego_speed_mps=25.0), takeover_time_s=2.0)
    open_world.append(w)
    assert w.road == road_from_network("paper")[0]
    ego = w.start()
    # front inserted at x 600, then 2 s at 25 m/s; CG is L/2 + (lf - lr)/2 behind the front
    front = 600.0 + 25.0 * 2.0
    assert ego.t_s == 0.0
    assert ego.x_m == pytest.approx(front - 2.4 - 0.5 * (SEDAN.lf_m - SEDAN.lr_m), abs=1e-6)
    assert ego.y_m == pytest.approx(w.road.lane_centres_m[0])
    assert ego.heading_rad == pytest.approx(0.0, abs=1e-9)
    assert ego.vx_mps == pytest.approx(25.0)


def test_takeover_by_distance(open_world) -> None:
    w = SumoWorld(make_spec(ego_speed_mps=20.0), takeover_distance_m=50.0)
    open_world.append(w)
    ego = w.start()
    assert ego.x_m + 2.4 + 0.5 * (SEDAN.lf_m - SEDAN.lr_m) == pytest.approx(650.0, abs=1e-6)


def test_pushed_pose_comes_back_from_sumo(open_world) -> None:
    w = SumoWorld(make_spec(cutter_rel_speed_mps=0.0), cutin_lead_s=5.0)
    open_world.append(w)
    ego = w.start()
    # onto the shoulder, yawed to the right: needs the permission-ignoring keepRoute bit
    target = EgoState(0.1, ego.x_m + 3.0, -1.5, -0.12, 29.0)
    w.advance(0.1, target)
    back = w.ego_as_seen_by_sumo()
    assert (back.x_m, back.y_m, back.heading_rad) == pytest.approx(
        (target.x_m, target.y_m, target.heading_rad), abs=1e-6
    )
    assert back.vx_mps == pytest.approx(29.0 * math.cos(0.12))  # speed along the road
    import libsumo

    assert libsumo.vehicle.getLaneID(EGO_ID) == "road_0"  # on the shoulder lane


def test_scripted_cutter_pose_in_sumo_matches_its_profile(open_world) -> None:
    w = SumoWorld(make_spec(), cutin_lead_s=0.5)
    open_world.append(w)
    ego = w.start()
    for t, _, obs in _drive(w, ego, 1.6):
        if abs(t - 1.6) < 1e-9:
            exact = _cutter(obs)
    seen = w.seen("cutter")  # what SUMO's getters report after the pose was pushed
    assert seen is not None and seen.t_s == pytest.approx(1.6)
    assert (seen.x_m, seen.y_m, seen.heading_rad) == pytest.approx(
        (exact.x_m, exact.y_m, exact.heading_rad), abs=1e-6
    )
    assert exact.lat_speed_mps < -0.5  # mid-manoeuvre, moving right


def test_side_collision_seen_by_boxes_and_by_sumo(open_world) -> None:
    w = SumoWorld(make_spec(cutter_rel_speed_mps=0.0, gap_m=0.0), cutin_lead_s=5.0)
    open_world.append(w)
    ego = w.start()
    c = _cutter(w.obstacles(0.0))
    # put the ego beside the cutter, 0.3 m into its side
    y_side = c.y_m - 0.5 * (c.width_m + SEDAN.width_m) + 0.3
    shift = c.x_m - _ego_box(ego).x_m
    ego = EgoState(0.0, ego.x_m + shift, y_side, 0.0, ego.vx_mps)
    overlaps = []
    for _, e, obs in _drive(w, ego, 0.3):
        overlaps.append(overlap(_ego_box(e), _box(_cutter(obs))))
    assert all(overlaps)
    hits = w.external_collisions()
    assert any({h.collider, h.victim} == {"ego", "cutter"} for h in hits)


def test_rear_end_collision_seen_by_boxes_and_by_sumo(open_world) -> None:
    # the ego holds 30 m/s behind a cutter that cuts in one length ahead and brakes at 7
    w = SumoWorld(make_spec(), cutin_lead_s=0.5)
    open_world.append(w)
    ego = w.start()
    first_overlap = None
    for t, e, obs in _drive(w, ego, 5.0):
        if first_overlap is None and overlap(_ego_box(e), _box(_cutter(obs))):
            first_overlap = t
            break
    assert first_overlap is not None
    for _, _, _ in _drive(w, e, first_overlap + 0.3):
        pass
    hits = [h for h in w.external_collisions() if h.involves("ego") and h.involves("cutter")]
    assert len(hits) == 1
    t_sumo = hits[0].t_s
    # SUMO checks at its steps (0.1 s): it sees the contact within one step of the boxes
    assert first_overlap - 1e-6 <= t_sumo <= first_overlap + 0.1 + 1e-6


@pytest.mark.parametrize("clearance_m", [2.4, 0.15])
def test_no_false_collision_side_by_side(open_world, clearance_m: float) -> None:
    w = SumoWorld(make_spec(cutter_rel_speed_mps=0.0, gap_m=0.0), cutin_lead_s=5.0)
    open_world.append(w)
    ego = w.start()
    c = _cutter(w.obstacles(0.0))
    y = c.y_m - 0.5 * (c.width_m + SEDAN.width_m) - clearance_m  # 0.15 m: in the cutter's lane
    ego = EgoState(0.0, ego.x_m + c.x_m - _ego_box(ego).x_m, y, 0.0, ego.vx_mps)
    for _, e, obs in _drive(w, ego, 1.0):
        assert not overlap(_ego_box(e), _box(_cutter(obs)))
    assert w.external_collisions() == []


@pytest.mark.parametrize(("rel_mps", "gap_m"), [(2.0, None), (-3.0, 8.0), (0.0, 2.0)])
def test_scripted_cutin_gap_and_peak_lateral_speed(open_world, rel_mps, gap_m) -> None:
    spec = make_spec(cutter_rel_speed_mps=rel_mps, gap_m=gap_m, lat_speed_mps=1.5)
    w = SumoWorld(spec, cutin_lead_s=0.8)
    open_world.append(w)
    ego = w.start()
    want = gap_m if gap_m is not None else SEDAN.length_m
    rows = list(_drive(w, ego, 4.0))
    info = w.cutin()
    assert info.start_time_s == pytest.approx(0.8, abs=1e-6)
    # the gap at the start, measured from the obstacles of the next control step
    t, e, obs = next(r for r in rows if r[0] >= info.start_time_s)
    c = _cutter(obs)
    gap_then = (c.x_m - 0.5 * c.length_m) - (_ego_box(e).x_m + 0.5 * SEDAN.length_m)
    assert gap_then - rel_mps * (t - info.start_time_s) == pytest.approx(want, abs=0.01)
    assert w.trigger_gap_m == pytest.approx(want, abs=1e-6)
    assert info.peak_lat_speed_mps == pytest.approx(1.5, abs=0.01)
    # crossing: near side reaches y 4 when the sinusoid has moved (6 - 0.8 - 4)... by hand
    y0, edge, half_w, v = 6.0, 4.0, 0.8, 1.5
    T = math.pi * 4.0 / (2 * v)
    t_cross = math.acos(1 - 2 * (y0 - (edge + half_w)) / 4.0) * T / math.pi
    assert info.cross_time_s == pytest.approx(0.8 + t_cross, abs=1e-3)


def test_sumo_cutin_gap_peak_and_braking(open_world) -> None:
    spec = make_spec(
        cutin="sumo", cutter_rel_speed_mps=2.0, lat_speed_mps=2.0, cutter_decel_mps2=7.0
    )
    w = SumoWorld(spec, cutin_lead_s=0.8)
    open_world.append(w)
    ego = w.start()
    rows = list(_drive(w, ego, 4.0))
    info = w.cutin()
    assert info.start_time_s is not None and info.cross_time_s is not None
    # the lane change starts at a SUMO step: gap within |dv| * step / 2 of the request
    assert w.trigger_gap_m == pytest.approx(SEDAN.length_m, abs=2.0 * 0.1 / 2 + 1e-6)
    assert info.peak_lat_speed_mps == pytest.approx(2.0, abs=0.05)
    final = _cutter(rows[-1][2])
    assert final.y_m == pytest.approx(w.road.lane_centres_m[0], abs=0.05)  # in the ego lane
    # braking at cutter_decel (7 m/s^2) from the crossing: speed falls linearly
    speeds = [(t, _cutter(o).speed_mps) for t, _, o in rows if t > info.cross_time_s + 0.3]
    (t1, v1), (t2, v2) = speeds[0], speeds[-1]
    assert (v1 - v2) / (t2 - t1) == pytest.approx(7.0, rel=0.05)


def test_ttc_trigger(open_world) -> None:
    spec = make_spec(cutter_rel_speed_mps=-5.0)
    w = SumoWorld(spec, trigger="ttc", trigger_ttc_s=2.0, cutin_lead_s=0.5)
    open_world.append(w)
    ego = w.start()
    for _ in _drive(w, ego, 1.0):
        pass
    assert w.cutin().start_time_s == pytest.approx(0.5, abs=1e-6)
    assert w.trigger_gap_m / 5.0 == pytest.approx(2.0, abs=1e-6)


def test_no_cutin_is_a_world_error(open_world) -> None:
    # the ego speeds up to 40 m/s: the 32 m/s cutter never gets a gap ahead of it
    w = SumoWorld(make_spec(), cutin_lead_s=1.0, cutin_timeout_s=2.0)
    open_world.append(w)
    ego = w.start()
    with pytest.raises(WorldError, match="no cut-in within 2 s"):
        for _ in _drive(w, ego, 3.0, vx_mps=40.0):
            pass


def _snapshot(seed: int) -> list[tuple[str, float, float, float]]:
    w = SumoWorld(make_spec(seed=seed, traffic_vph=1500.0, cutter_rel_speed_mps=0.0))
    try:
        ego = w.start()
        for _ in _drive(w, ego, 0.5):
            pass
        return [(o.vehicle_id, o.x_m, o.y_m, o.speed_mps) for o in w.obstacles(0.5)]
    finally:
        w.close()


def test_seeds_decide_the_traffic() -> None:
    a, b, c = _snapshot(4), _snapshot(4), _snapshot(5)
    assert len(a) > 2  # traffic around the ego besides the cutter
    assert a == b
    assert [r for r in a if r[0] != "cutter"] != [r for r in c if r[0] != "cutter"]


def test_traffic_only_in_travel_lanes_and_ids(open_world) -> None:
    w = SumoWorld(make_spec(seed=2, traffic_vph=1500.0))
    open_world.append(w)
    ego = w.start()
    obs = w.obstacles(0.0)
    assert all(o.vehicle_id != "ego" for o in obs)
    assert all(0.0 < o.y_m < w.road.y_upper_m for o in obs)
    assert all(math.hypot(o.x_m - ego.x_m, o.y_m - ego.y_m) <= 150.0 for o in obs)


def test_sumo_errors_become_world_errors(open_world) -> None:
    w = SumoWorld(make_spec(), sumo_args=("--no-such-option", "1"))
    open_world.append(w)
    with pytest.raises(WorldError, match="SUMO failed to start"):
        w.start()
    w2 = SumoWorld(make_spec())
    open_world.append(w2)
    ego = w2.start()
    import libsumo

    libsumo.vehicle.remove(EGO_ID)  # SUMO loses the ego
    libsumo.simulationStep()
    with pytest.raises(WorldError, match="SUMO failed while advancing"):
        for _ in _drive(w2, ego, 0.2):
            pass


def test_sumo_step_must_be_a_multiple_of_the_control_period() -> None:
    with pytest.raises(ValueError, match="sumo_step_s"):
        SumoWorld(make_spec(sumo_step_s=0.015))


def test_close_twice_and_a_stale_world(open_world, tmp_path) -> None:
    fcd = tmp_path / "fcd.xml"
    w1 = SumoWorld(make_spec(), fcd_file=fcd)
    open_world.append(w1)
    w1.start()
    w2 = SumoWorld(make_spec(seed=1))
    open_world.append(w2)
    ego = w2.start()  # closes w1's simulation first
    for _ in _drive(w2, ego, 0.2):
        pass
    with pytest.raises(WorldError):
        w1.advance(0.01, ego)
    w2.close()
    w2.close()
    assert 'id="ego"' in fcd.read_text()


def test_collision_between_sumo_steps_is_still_reported(open_world) -> None:
    # stop at the first control step whose boxes overlap, as the loop does
    w = SumoWorld(make_spec(gap_m=3.3, cutter_decel_mps2=7.0), cutin_lead_s=0.5)
    open_world.append(w)
    ego = w.start()
    t = math.nan
    for t_k, e, obs in _drive(w, ego, 5.0):
        if overlap(_ego_box(e), _box(_cutter(obs))):
            t = t_k
            break
    assert abs(t / 0.1 - round(t / 0.1)) > 0.05  # the contact falls between SUMO steps
    hits = w.external_collisions()
    (hit,) = [h for h in hits if h.involves("ego") and h.involves("cutter")]
    t_sumo = hit.t_s
    assert t < t_sumo < t + 0.1  # SUMO checked at its next step, carried on to it
    assert w.external_collisions() == hits  # asking again changes nothing


def test_freeway3_with_a_narrow_shoulder_and_a_sumo_cutin(open_world) -> None:
    spec = make_spec(network="freeway3", shoulder_width_m=2.5, cutin="sumo", traffic_vph=800.0)
    w = SumoWorld(spec, ego_lane=1)
    open_world.append(w)
    assert w.road.shoulder_width_m == 2.5 and w.road.lane_widths_m == (3.75,) * 3
    ego = w.start()
    assert ego.y_m == pytest.approx(w.road.lane_centres_m[1], abs=0.01)  # the middle lane
    for _ in _drive(w, ego, 4.5):
        pass
    info = w.cutin()
    assert info.cross_time_s is not None
    assert _cutter(w.obstacles(4.5)).y_m == pytest.approx(w.road.lane_centres_m[1], abs=0.05)


def test_aggressive_traffic_reaches_sumo(open_world) -> None:
    """The aggressive driver preset is what SUMO's traffic vType carries (read back
    through libsumo), and an out-of-range driver parameter is refused by name."""
    import libsumo

    from espp_traffic.sim.traffic import TRAFFIC_TYPE, TrafficParams

    wild = TrafficParams.aggressive()
    w = SumoWorld(make_spec(seed=3, traffic_vph=1500.0), traffic=wild)
    open_world.append(w)
    w.start()
    vt = libsumo.vehicletype
    assert vt.getTau(TRAFFIC_TYPE) == pytest.approx(wild.tau_s)
    assert vt.getMinGap(TRAFFIC_TYPE) == pytest.approx(wild.min_gap_m)
    assert vt.getImperfection(TRAFFIC_TYPE) == pytest.approx(wild.sigma)
    veh = libsumo.vehicle
    drivers = [v for v in veh.getIDList() if veh.getTypeID(v) == TRAFFIC_TYPE]
    assert drivers
    for key, value in [
        ("lcPushy", wild.lc_pushy),
        ("lcImpatience", wild.lc_impatience),
        ("lcAssertive", wild.lc_assertive),
        ("lcCooperative", wild.lc_cooperative),
        ("lcSigma", wild.lc_sigma),
    ]:
        got = float(veh.getParameter(drivers[0], f"laneChangeModel.{key}"))
        assert got == pytest.approx(value), key
    assert wild.tau_s < TrafficParams().tau_s and wild.lc_pushy > TrafficParams().lc_pushy
    with pytest.raises(ValueError, match=r"lc_pushy: 2\.0 is outside \[0\.0, 1\.0\]"):
        TrafficParams(lc_pushy=2.0)
