"""SUMO <-> planner conversions: closed-form cases and round trips."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from espp_traffic.geometry import body_box
from espp_traffic.sim.convert import (
    centre_to_front,
    cg_to_sumo,
    front_to_centre,
    heading_to_sumo_angle_deg,
    planner_to_sumo,
    sumo_angle_to_heading_rad,
    sumo_to_cg,
    sumo_to_planner,
    wrap_pi,
)
from espp_traffic.sim.network import Frame

FRAME = Frame(x_offset_m=10.0, y_offset_m=-8.0)


@pytest.mark.parametrize(
    ("angle_deg", "heading_rad"),
    [(90.0, 0.0), (0.0, math.pi / 2), (180.0, -math.pi / 2), (270.0, math.pi), (45.0, math.pi / 4)],
)
def test_compass_angle_to_heading(angle_deg: float, heading_rad: float) -> None:
    assert sumo_angle_to_heading_rad(angle_deg) == pytest.approx(heading_rad)


def test_front_bumper_is_half_a_length_ahead_of_the_centre() -> None:
    # heading 30 deg: the front is (L/2 cos 30, L/2 sin 30) from the centre
    xf, yf = centre_to_front(1.0, 2.0, math.radians(30.0), 4.0)
    assert (xf, yf) == pytest.approx((1.0 + 2.0 * math.sqrt(3) / 2, 2.0 + 1.0))


def test_sumo_pose_to_planner_by_hand() -> None:
    # SUMO front bumper (110, -6), angle 90 (east), length 4.8 -> centre at x 97.6, y 2
    assert sumo_to_planner(FRAME, 110.0, -6.0, 90.0, 4.8) == pytest.approx((97.6, 2.0, 0.0))


@given(st.floats(-1000, 1000), st.floats(-20, 20), st.floats(-3.1, 3.1), st.floats(2.0, 12.0))
def test_planner_sumo_round_trip(x: float, y: float, h: float, length: float) -> None:
    back = sumo_to_planner(FRAME, *planner_to_sumo(FRAME, x, y, h, length), length)
    assert back == pytest.approx((x, y, h), abs=1e-9)


@given(st.floats(0.0, 359.999), st.floats(-500, 500), st.floats(-30, 30))
def test_sumo_planner_round_trip(angle: float, xs: float, ys: float) -> None:
    x, y, h = sumo_to_planner(FRAME, xs, ys, angle, 4.5)
    xs2, ys2, angle2 = planner_to_sumo(FRAME, x, y, h, 4.5)
    assert (xs2, ys2) == pytest.approx((xs, ys), abs=1e-9)
    assert math.cos(math.radians(angle2 - angle)) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= angle2 < 360.0


@given(st.floats(-3.1, 3.1))
def test_heading_angle_round_trip(h: float) -> None:
    assert sumo_angle_to_heading_rad(heading_to_sumo_angle_deg(h)) == pytest.approx(h, abs=1e-12)
    assert -math.pi < wrap_pi(h + 4 * math.pi) <= math.pi


def test_front_centre_inverse() -> None:
    assert front_to_centre(*centre_to_front(3.0, -1.0, 0.3, 5.0), 0.3, 5.0) == pytest.approx(
        (3.0, -1.0)
    )


@given(st.floats(0, 3000), st.floats(-3.5, 8), st.floats(-0.5, 0.5))
def test_ego_cg_round_trip_and_front_matches_body_box(x: float, y: float, h: float) -> None:
    lf, lr, length, width = 1.232, 1.468, 4.8, 1.6
    xs, ys, ang = cg_to_sumo(FRAME, x, y, h, lf, lr, length)
    assert sumo_to_cg(FRAME, xs, ys, ang, lf, lr, length) == pytest.approx((x, y, h), abs=1e-9)
    # the SUMO position is the middle of the body box's front edge
    box = body_box(x, y, h, lf, lr, length, width)
    c = box.corners()
    front_mid = FRAME.to_sumo(0.5 * (c[0][0] + c[3][0]), 0.5 * (c[0][1] + c[3][1]))
    assert (xs, ys) == pytest.approx(front_mid, abs=1e-9)
