import math

import pytest

from espp_traffic.geometry import Box, body_box, distance, overlap


def test_axis_aligned_overlap_and_gap():
    a = Box(0.0, 0.0, 0.0, 4.0, 2.0)
    assert overlap(a, Box(3.9, 0.0, 0.0, 4.0, 2.0))
    assert not overlap(a, Box(4.1, 0.0, 0.0, 4.0, 2.0))
    assert distance(a, Box(4.1, 0.0, 0.0, 4.0, 2.0)) == pytest.approx(0.1)
    # side by side in adjacent 4 m lanes: no contact, 2 m apart
    assert not overlap(a, Box(0.0, 4.0, 0.0, 4.0, 2.0))
    assert distance(a, Box(0.0, 4.0, 0.0, 4.0, 2.0)) == pytest.approx(2.0)


def test_rotated_diamond_against_square():
    # unit square rotated by 45 deg has its corner at sqrt(2)/2 from the centre
    diamond = Box(0.0, 0.0, math.pi / 4, 1.0, 1.0)
    r = math.sqrt(2) / 2
    square_right = Box(r + 0.5 + 0.01, 0.0, 0.0, 1.0, 1.0)
    assert not overlap(diamond, square_right)
    assert distance(diamond, square_right) == pytest.approx(0.01, abs=1e-9)
    # the same square pushed in by 0.02 touches the diamond's corner
    assert overlap(diamond, Box(r + 0.5 - 0.01, 0.0, 0.0, 1.0, 1.0))
    # corner-to-corner: the separating axis is the square's, not the diamond's
    assert not overlap(diamond, Box(r + 0.5 + 0.01, r + 0.5 + 0.01, 0.0, 1.0, 1.0))


def test_corners_counter_clockwise_from_front_left():
    c = Box(1.0, 2.0, math.pi / 2, 4.0, 2.0).corners()
    assert c[0] == pytest.approx((0.0, 4.0))  # front-left: front is +y, left is -x
    assert c[2] == pytest.approx((2.0, 0.0))


def test_body_box_centre_behind_cg_when_lr_longer():
    b = body_box(10.0, 0.0, 0.0, 1.232, 1.468, 4.8, 1.6)
    assert b.x_m == pytest.approx(10.0 - 0.118)
    assert b.y_m == pytest.approx(0.0)
