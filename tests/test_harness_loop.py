"""The paper's scene world and the closed loop, with hand-built plants, planners and worlds.

The plant and planner here are deliberately trivial (constant speed or a constant
deceleration, straight or a scripted lateral motion), so that every verdict has a
closed-form answer to compare with.
"""

import math
from dataclasses import dataclass

import pytest

from espp_traffic.cutin import CutinProfile
from espp_traffic.harness import EGO_X0_M, SceneWorld
from espp_traffic.loop import run_closed_loop
from espp_traffic.road import Road
from espp_traffic.runner import run_one
from espp_traffic.schema import RunResult, RunSpec, ScenarioParams
from espp_traffic.types import Command, EgoState, Longitudinal, ObstacleState
from espp_traffic.vehicle.params import SEDAN
from espp_traffic.world import CUTTER_ID, CutinInfo, ExternalCollision


@dataclass
class _Diag:
    tyre_saturated: bool = False


class KinematicPlant:
    """Point-mass plant: FULL_BRAKE decelerates at ``decel``; ``lateral(t)`` sets y."""

    def __init__(self, ego0: EgoState, decel=8.0, lateral=None):
        self.x, self.y, self.v = ego0.x_m, ego0.y_m, ego0.vx_mps
        self.t_s = 0.0
        self.decel = decel
        self.lateral = lateral
        self.diagnostics = _Diag()

    def advance(self, cmd: Command, period_s: float) -> None:
        a = -self.decel if cmd.longitudinal is Longitudinal.FULL_BRAKE else 0.0
        v1 = max(0.0, self.v + a * period_s)
        self.x += 0.5 * (self.v + v1) * period_s
        self.v = v1
        self.t_s += period_s
        if self.lateral is not None:
            self.y = self.lateral(self.t_s)

    def ego_state(self) -> EgoState:
        return EgoState(self.t_s, self.x, self.y, 0.0, self.v)


class FixedPlanner:
    def __init__(self, longitudinal=Longitudinal.HOLD_SPEED, brake_after_s=math.inf):
        self.longitudinal = longitudinal
        self.brake_after_s = brake_after_s
        self.last_record = None

    def step(self, t_s, ego, obstacles):
        mode = Longitudinal.FULL_BRAKE if t_s >= self.brake_after_s else self.longitudinal
        return Command(0.0, mode)


def spec(**kw):
    return RunSpec(scenario=ScenarioParams(**kw))


def ego_front(world, ego):
    p = world.ego_params
    return ego.x_m + 0.5 * (p.lf_m - p.lr_m) + 0.5 * p.length_m


def test_gap_at_trigger_is_the_requested_gap():
    for gap in (None, 2.0, 15.0):
        world = SceneWorld(spec(gap_m=gap))
        ego = world.start()
        lead = world.lead_in_s
        ego_t = EgoState(lead, ego.x_m + ego.vx_mps * lead, ego.y_m, 0.0, ego.vx_mps)
        world.advance(lead, ego_t)
        cutter = world.obstacles(lead)[0]
        want = gap if gap is not None else SEDAN.length_m
        assert cutter.x_m - 0.5 * cutter.length_m - ego_front(world, ego_t) == pytest.approx(want)
        assert world.cutin().start_time_s == pytest.approx(lead)


def test_crossing_gap_and_ttc_match_the_closed_form():
    sc = spec(
        ego_speed_mps=30.0, cutter_rel_speed_mps=2.0, lat_speed_mps=2.0, cutter_decel_mps2=7.0
    )
    world = SceneWorld(sc)
    ego0 = world.start()
    plant = KinematicPlant(ego0)
    out = run_closed_loop(world, FixedPlanner(), plant, sc, SEDAN)
    # closed form: crossing when the near side reaches y = 4, the centre at 4.8
    prof = CutinProfile.build(
        x0_m=0.0,
        y0_m=6.0,
        y_target_m=2.0,
        speed0_mps=32.0,
        peak_lat_speed_mps=2.0,
        decel_mps2=7.0,
        width_m=1.6,
        y_lane_edge_m=4.0,
    )
    t_cross = prof.time_at_lateral(4.8)
    # braking starts exactly at the crossing, so the gap there is the trigger gap plus
    # the 2 m/s speed difference over t_cross
    want_gap = SEDAN.length_m + 2.0 * t_cross
    info = world.cutin()
    # the crossing is interpolated between control steps (espp_traffic.cutin_severity)
    assert info.cross_time_s == pytest.approx(world.lead_in_s + t_cross, abs=1e-5)
    assert info.gap_at_cross_m == pytest.approx(want_gap, abs=1e-4)
    assert out.fields["cutin_gap_m"] == info.gap_at_cross_m
    assert info.ttc_at_cross_s is None  # the cutter is still faster: not closing
    assert info.peak_lat_speed_mps == pytest.approx(2.0, rel=1e-3)
    # a constant-speed ego rear-ends the braking cutter: the closed-form contact time
    # (cutter rear meets ego front, cutter now fully in the lane) within one step
    assert out.fields["collision"] and out.fields["collision_with"] == "cutter"
    gap0 = want_gap

    def gap_at(tau):  # tau after the crossing: cutter brakes at 7, ego holds 30
        return gap0 + (32.0 - 30.0) * tau - 0.5 * 7.0 * tau * tau

    tau_hit = (2.0 + math.sqrt(4.0 + 2 * 7.0 * gap0)) / 7.0
    assert gap_at(tau_hit) == pytest.approx(0.0, abs=1e-9)
    assert out.fields["collision_time_s"] == pytest.approx(t_cross + tau_hit, abs=0.011)
    assert out.fields["end_reason"] == "collision"
    assert out.fields["sumo_collision"] is None  # the harness has no engine of its own


def test_early_full_brake_stops_in_lane_without_safe_stop():
    sc = spec(ego_speed_mps=20.0, cutter_decel_mps2=0.0, cutter_rel_speed_mps=5.0)
    world = SceneWorld(sc)
    plant = KinematicPlant(world.start(), decel=8.0)
    out = run_closed_loop(world, FixedPlanner(brake_after_s=1.0), plant, sc, SEDAN)
    f = out.fields
    assert f["end_reason"] == "standstill"
    assert not f["collision"]
    assert not f["safe_stop"]  # standing in the travel lane is not a safe stop
    # braking from t = 1 s (= the cut-in start) at 8 m/s^2: 2.5 s, then the hold time
    assert f["time_to_stop_s"] == pytest.approx(20.0 / 8.0 + 0.3, abs=0.021)


def test_stop_in_the_shoulder_is_a_safe_stop_and_beyond_it_is_not():
    def to_shoulder(t):  # glide from the lane centre to the shoulder centre in 2 s
        return 2.0 - min(t / 2.0, 1.0) * 3.75

    sc = spec(ego_speed_mps=20.0, cutter_decel_mps2=0.0, cutter_rel_speed_mps=5.0)
    world = SceneWorld(sc)
    plant = KinematicPlant(world.start(), decel=8.0, lateral=to_shoulder)
    out = run_closed_loop(world, FixedPlanner(brake_after_s=1.0), plant, sc, SEDAN)
    assert out.fields["safe_stop"] and not out.fields["left_pavement"]
    assert out.fields["stop_y_m"] == pytest.approx(-1.75)

    def too_far(t):
        return 2.0 - min(t / 2.0, 1.0) * 5.0  # centre at -3.0: body beyond -3.5

    world = SceneWorld(sc)
    plant = KinematicPlant(world.start(), decel=8.0, lateral=too_far)
    out = run_closed_loop(world, FixedPlanner(brake_after_s=1.0), plant, sc, SEDAN)
    assert out.fields["left_pavement"] and not out.fields["safe_stop"]


def test_trace_is_long_format_with_times_from_the_cutin_start():
    sc = spec(time_limit_s=0.5, cutter_decel_mps2=0.0, cutter_rel_speed_mps=5.0)
    world = SceneWorld(sc)
    plant = KinematicPlant(world.start())
    out = run_closed_loop(world, FixedPlanner(), plant, sc, SEDAN, trace=True)
    rows = out.trace_rows
    assert rows[0][0] == pytest.approx(-world.lead_in_s)
    roles = {r[2] for r in rows}
    assert roles == {"ego", "cutter"}
    assert rows[-1][0] == pytest.approx(0.5)
    assert out.fields["end_reason"] == "time_limit"


def test_leaving_the_pavement_does_not_end_a_run():
    # the run above that goes beyond the shoulder still ends at its standstill
    def too_far(t):
        return 2.0 - min(t / 2.0, 1.0) * 5.0

    sc = spec(ego_speed_mps=20.0, cutter_decel_mps2=0.0, cutter_rel_speed_mps=5.0)
    world = SceneWorld(sc)
    plant = KinematicPlant(world.start(), decel=8.0, lateral=too_far)
    f = run_closed_loop(world, FixedPlanner(brake_after_s=1.0), plant, sc, SEDAN).fields
    assert f["left_pavement"] and f["end_reason"] == "standstill"
    assert f["time_to_stop_s"] == pytest.approx(20.0 / 8.0 + 0.3, abs=0.021)


# ------------------------------------------------------------- a world of the test's own


PARKED_X_M = 60.0  # centre of a parked car in the ego's lane


class ParkedCarWorld:
    """A straight road and one parked car ahead in the ego's lane; the cut-in "started" at 0.

    ``engine`` is what the world's own collision engine reports: a list of
    :class:`ExternalCollision` records, or None for a world without one.
    """

    def __init__(self, engine):
        self.road = Road(lane_widths_m=(4.0, 4.0), shoulder_width_m=3.5)
        self.engine = engine
        self._info = CutinInfo(cutter_id=CUTTER_ID, start_time_s=0.0)

    def start(self):
        return EgoState(0.0, 0.0, 2.0, 0.0, 20.0)

    def obstacles(self, t_s):
        return [ObstacleState("parked", PARKED_X_M, 2.0, 0.0, 0.0, 0.0, 4.0, 1.8)]

    def advance(self, t_s, ego):
        return None

    def cutin(self):
        return self._info

    def external_collisions(self):
        return self.engine

    def close(self):
        return None


def _hit_the_parked_car(engine, observers=()):
    world = ParkedCarWorld(engine)
    plant = KinematicPlant(world.start())
    sc = spec(time_limit_s=10.0)
    return run_closed_loop(world, FixedPlanner(), plant, sc, SEDAN, observers=observers)


def test_a_constant_speed_ego_hits_a_parked_car_when_the_closed_form_says():
    f = _hit_the_parked_car(None).fields
    front0 = 0.5 * (SEDAN.lf_m - SEDAN.lr_m) + 0.5 * SEDAN.length_m  # ego front at t = 0
    gap0 = (PARKED_X_M - 2.0) - front0
    k_hit = math.ceil(gap0 / (20.0 * 0.01) - 1e-9)  # first control step with the fronts met
    assert f["end_reason"] == "collision" and f["collision_with"] == "parked"
    assert f["collision_time_s"] == pytest.approx(k_hit * 0.01, abs=1e-9)
    assert f["impact_speed_mps"] == pytest.approx(20.0)  # the parked car stands
    assert f["min_distance_m"] == 0.0
    # the last step before the contact: the smallest gap, closing at 20 m/s
    assert f["min_ttc_s"] == pytest.approx((gap0 - 20.0 * 0.01 * (k_hit - 1)) / 20.0)
    assert f["sumo_collision"] is None  # no collision engine: no cross-check
    assert not f["safe_stop"] and f["stop_x_m"] is None


@pytest.mark.parametrize(
    ("engine", "seen"),
    [
        ([], False),
        ([ExternalCollision("ego", "parked", "collision", 1.2, "e_0")], True),
        ([ExternalCollision("parked", "ego")], True),  # the ego as the victim counts too
        ([ExternalCollision("car_1", "car_2")], False),  # a collision elsewhere does not
    ],
)
def test_sumo_collision_is_whether_the_engine_saw_the_ego_collide(engine, seen):
    assert _hit_the_parked_car(engine).fields["sumo_collision"] is seen


# ------------------------------------------------------------------ adding a metric


class DistanceTravelled:
    """A metric of the test's own: the ego's travel from the first step to the last."""

    def __init__(self):
        self.first_x_m = None
        self.last_x_m = None

    def update(self, step):
        if self.first_x_m is None:
            self.first_x_m = step.ego.x_m
        self.last_x_m = step.ego.x_m

    def fields(self):
        return {"distance_travelled_m": self.last_x_m - self.first_x_m}


def test_a_metric_observer_of_the_tests_own_gets_its_column():
    # 20 m/s for 1 s, then 8 m/s^2 to a stop: 20 + 20^2 / (2 8) = 45 m, whatever the hold
    sc = spec(ego_speed_mps=20.0, cutter_decel_mps2=0.0, cutter_rel_speed_mps=5.0)
    world = SceneWorld(sc)
    plant = KinematicPlant(world.start(), decel=8.0)
    out = run_closed_loop(
        world, FixedPlanner(brake_after_s=1.0), plant, sc, SEDAN, observers=[DistanceTravelled()]
    )
    assert out.fields["end_reason"] == "standstill"
    assert out.fields["distance_travelled_m"] == pytest.approx(45.0, abs=1e-9)


def test_a_metric_column_reaches_the_result_row():
    class Row(RunResult):  # step 2 of "Adding a metric": the column in the schema
        distance_travelled_m: float | None = None

    rs = RunSpec(run_id="m", planner="espp_apf", scenario=ScenarioParams(ego_speed_mps=25.0))
    out = run_one(rs, observers=[DistanceTravelled()], result_type=Row)
    row = out.result.model_dump()
    assert row["status"] == "ok" and row["end_reason"] == "standstill"
    # the harness's ego starts at x = 100 m; it stops where the row says it stopped
    assert row["distance_travelled_m"] == pytest.approx(row["stop_x_m"] - EGO_X0_M, abs=1e-12)
    # at least the 1 s lead-in at 25 m/s and then a stop at the friction limit (mu 0.75)
    assert row["distance_travelled_m"] > 25.0 + 25.0**2 / (2 * 0.75 * 9.81)


def test_two_observers_giving_one_column_is_an_error():
    class Shadow:
        def update(self, step):
            return None

        def fields(self):
            return {"min_ttc_s": 1.0}

    with pytest.raises(ValueError, match="min_ttc_s"):
        _hit_the_parked_car(None, observers=[Shadow()])
