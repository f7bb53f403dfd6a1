"""Emergency triggering (Sec. IV-B): D_brake, P_int, D_E2R and the flag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from espp_traffic.planning.apf import EdgeTerm, LaneTerm, PotentialField
from espp_traffic.planning.params import APFParams
from espp_traffic.planning.trigger import (
    braking_distance_m,
    evaluate_trigger,
    lower_edge_intersection,
)
from espp_traffic.road import Road
from espp_traffic.vehicle.params import vehicle_params


def test_braking_distance_is_the_lyubenov_form() -> None:
    d = braking_distance_m(30.0, mu=0.75, reaction_time_s=0.3, buildup_s=0.2, abs_efficiency=0.9)
    a = 0.9 * 0.75 * 9.81
    assert d == pytest.approx(30.0 * (0.3 + 0.1) + 900.0 / (2 * a))
    assert braking_distance_m(0.0, mu=0.75, reaction_time_s=1, buildup_s=1, abs_efficiency=1) == 0
    with pytest.raises(ValueError, match="mu"):
        braking_distance_m(10.0, mu=0.0, reaction_time_s=0.3, buildup_s=0.2, abs_efficiency=0.9)


def test_p_int_and_d_e2r_by_hand() -> None:
    # from (10, 3) at -30 degrees: the edge y = 0 is 3 / sin(30 deg) = 6 m away
    p, d = lower_edge_intersection(10.0, 3.0, -math.pi / 6, 0.0)
    assert d == pytest.approx(6.0)
    assert p == pytest.approx((10.0 + 6.0 * math.cos(math.pi / 6), 0.0))
    # backwards and down (-135 deg): the point lies behind
    p, d = lower_edge_intersection(0.0, 1.0, -0.75 * math.pi, 0.0)
    assert d == pytest.approx(math.sqrt(2.0))
    assert p == pytest.approx((-1.0, 0.0))
    # pointing up or along the road: no intersection
    assert lower_edge_intersection(0.0, 1.0, 0.2, 0.0) == (None, math.inf)
    assert lower_edge_intersection(0.0, 1.0, 0.0, 0.0) == (None, math.inf)


def _eval(psi: float, last_y: float, d_brake: float = 90.0) -> object:
    return evaluate_trigger(
        x_m=0.0,
        y_m=1.3,
        psi_ref_rad=psi,
        waypoints_y_m=np.array([1.3, last_y]),
        y_lower_m=0.0,
        gate_edge_m=0.8,
        d_brake_m=d_brake,
    )


def test_trigger_needs_an_open_gate_and_a_short_d_e2r() -> None:
    # forward, down, waypoints well off the edge: the field's normal valley, no trigger
    r = _eval(-1.2, 1.3)
    assert not r.gate_open and not r.triggered and r.d_e2r_m < 90.0
    # last waypoint at the edge line: gate open, D_E2R = 1.3 / sin(1.2) < D_brake
    r = _eval(-1.2, 0.8)
    assert r.waypoint_reached_edge and r.triggered
    assert r.d_e2r_m == pytest.approx(1.3 / math.sin(1.2))
    # force backwards and down (a local minimum ahead): gate open, triggered
    r = _eval(-2.0, 1.3)
    assert r.force_backward and r.triggered
    # backwards but up: no P_int, no trigger
    r = _eval(2.5, 1.3)
    assert r.gate_open and r.p_int is None and not r.triggered
    # the ego can stop before the edge: D_E2R >= D_brake, no trigger
    r = _eval(-2.0, 1.3, d_brake=1.0)
    assert r.gate_open and not r.triggered


def _right_lane_valley_m(lane_width_m: float) -> float:
    """Where Table I's lane-divider and edge terms balance in the right lane: the root
    of their closed-form dU/dy (Eq. 1-2) between the edge and the first divider."""
    a = APFParams()

    def du_dy(y: float) -> float:
        lane = -a.a_lane * (y - lane_width_m) / a.zeta_m**2
        lane *= math.exp(-0.5 * ((y - lane_width_m) / a.zeta_m) ** 2)
        return lane - a.eta / y**3  # lower edge at 0; the upper edge is lanes away

    return brentq(du_dy, 0.5, lane_width_m - 0.1)


@pytest.mark.parametrize(("lane_width_m", "valley_m"), [(4.0, 1.29), (3.75, 1.17)])
def test_field_valley_and_the_wide_vehicle_gate(lane_width_m, valley_m) -> None:
    """The numbers behind the trigger's known limit (docs/planners.md): the valley
    height of the right lane, against the field itself and each class's gate line."""
    y0 = _right_lane_valley_m(lane_width_m)
    assert y0 == pytest.approx(valley_m, abs=0.005)
    a = APFParams()
    road = Road(lane_widths_m=(lane_width_m,) * 3, shoulder_width_m=3.5)
    field = PotentialField(
        [
            LaneTerm(road.dividers_m, a.a_lane, a.zeta_m),
            EdgeTerm(road.y_lower_m, +1, a.eta, a.edge_clamp_m),
            EdgeTerm(road.y_upper_m, -1, a.eta, a.edge_clamp_m),
        ]
    )
    # the full field (every divider, both edges) has its valley within 5 mm of it
    y_field = brentq(lambda y: field.value_grad(0.0, y)[2], 0.5, lane_width_m - 0.1)
    assert y_field == pytest.approx(y0, abs=0.005)
    # gate line Y_l + l_w / 2: the truck's lies within 0.1 m of the 3.75 m lanes' valley,
    # every other class's at least 0.15 m below any valley
    truck = vehicle_params("truck").width_m / 2
    assert truck == pytest.approx(1.10)
    assert (y0 - truck < 0.1) == (lane_width_m == 3.75)
    for name in ("sedan", "suv", "van", "pickup"):
        assert y0 - vehicle_params(name).width_m / 2 >= 0.15
