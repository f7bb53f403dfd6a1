"""The four planners in the paper's scene at 30 m/s, in the plain-Python harness.

Paper Sec. VI (Table III, Fig. 6): the constant-speed PF and the full-braking APF
collide, ESPP-APF avoids the obstacle and stops on the shoulder with smaller steering
and heading excursions than the APF without the lower road field. Our plant and
scene differ from CarSim (``docs/results/paper-table.md``); these are the verdicts
that must hold for the planners to be the paper's.
"""

import pytest

from espp_traffic.runner import run_one
from espp_traffic.schema import RunSpec, ScenarioParams

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def at_30():
    return {
        name: run_one(
            RunSpec(run_id=name, planner=name, scenario=ScenarioParams(ego_speed_mps=30.0))
        ).result
        for name in ("cpf_cs", "apf_fb", "apf_no_lr", "espp_apf")
    }


def test_every_run_completes(at_30):
    for name, r in at_30.items():
        assert r.status == "ok", (name, r.error)


def test_espp_apf_avoids_the_cutter_and_stops_inside_the_shoulder(at_30):
    r = at_30["espp_apf"]
    assert not r.collision
    assert r.espp_triggered
    assert r.end_reason == "standstill" and r.safe_stop
    half_width = 0.8  # sedan, paper Table I l_w = 1.6 m
    assert -r.shoulder_width_m + half_width <= r.stop_y_m <= -half_width
    assert not r.left_pavement


def test_baselines_without_a_breach_collide_with_the_cutter(at_30):
    for name in ("cpf_cs", "apf_fb"):
        r = at_30[name]
        assert r.collision and r.collision_with == "cutter", name
        assert not r.safe_stop
    # the full-braking APF hits later and slower than the constant-speed PF
    assert at_30["apf_fb"].collision_time_s > at_30["cpf_cs"].collision_time_s
    assert at_30["apf_fb"].impact_speed_mps < at_30["cpf_cs"].impact_speed_mps


def test_espp_steers_less_than_the_apf_without_lower_road_field(at_30):
    espp, no_lr = at_30["espp_apf"], at_30["apf_no_lr"]
    assert espp.max_abs_heading_rad < no_lr.max_abs_heading_rad
    assert espp.max_abs_steer_rad < no_lr.max_abs_steer_rad
    assert espp.max_abs_lat_accel_mps2 < no_lr.max_abs_lat_accel_mps2
