import math
import random

import numpy as np
import pytest

from espp_traffic import geometry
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


def _random_pair(rng: random.Random, i: int) -> tuple[Box, Box]:
    """Boxes from far apart to overlapping; a third parallel, some exactly axis-aligned."""
    a = Box(
        rng.uniform(-50.0, 50.0),
        rng.uniform(-5.0, 5.0),
        rng.uniform(-math.pi, math.pi) if i % 3 else 0.0,
        rng.uniform(0.5, 12.0),
        rng.uniform(0.5, 2.6),
    )
    heading = rng.choice([0.0, a.heading_rad, rng.uniform(-math.pi, math.pi)])
    reach = rng.choice([1.0, 4.0, 12.0])
    b = Box(
        a.x_m + rng.uniform(-reach, reach) * 2.0,
        a.y_m + rng.uniform(-reach, reach),
        heading,
        rng.uniform(0.5, 12.0),
        rng.uniform(0.5, 2.6),
    )
    return a, b


def test_compiled_distance_is_the_reference_bit_for_bit() -> None:
    """distance (kernel + hypot over the candidates) == distance_reference, exactly."""
    rng = random.Random(12)
    kinds = {"overlap": 0, "apart": 0, "near": 0}
    for i in range(20000):
        a, b = _random_pair(rng, i)
        expected = geometry.distance_reference(a, b)
        assert geometry.distance(a, b) == expected, (a, b)
        kinds["overlap" if expected == 0.0 else "near" if expected < 0.5 else "apart"] += 1
    assert min(kinds.values()) > 1000  # every regime is exercised


def test_distance_candidates_plain_and_compiled_agree() -> None:
    """The kernel's plain Python (``py_func``) gives the same offsets as the compiled one."""
    rng = random.Random(7)
    out_c, out_p = np.zeros((32, 2)), np.zeros((32, 2))
    for i in range(2000):
        a, b = _random_pair(rng, i)
        args = (a.x_m, a.y_m, a.heading_rad, a.length_m, a.width_m)
        args += (b.x_m, b.y_m, b.heading_rad, b.length_m, b.width_m, i % 2 == 0)
        n = geometry.distance_candidates(*args, out_c)
        assert n == geometry.distance_candidates.py_func(*args, out_p)
        if n > 0:
            np.testing.assert_array_equal(out_c[:n], out_p[:n])


def test_touching_and_symmetric_boxes() -> None:
    """Hand-built cases: edge contact is distance 0; symmetric gaps give the one value."""
    a = Box(0.0, 0.0, 0.0, 4.0, 2.0)
    assert geometry.distance(a, Box(4.0, 0.0, 0.0, 4.0, 2.0)) == 0.0  # touching faces
    assert geometry.distance(a, Box(0.0, 2.5, 0.0, 4.0, 2.0)) == 0.5  # side by side
    assert geometry.distance(a, Box(5.0, 3.0, 0.0, 4.0, 2.0)) == math.hypot(1.0, 1.0)
    turned = Box(0.0, -2.25, math.pi, 4.0, 2.0)  # cos(pi) rounds: 0.25 to ~1e-16
    assert geometry.distance(a, turned) == pytest.approx(0.25, abs=1e-12)
    assert geometry.distance(a, turned) == geometry.distance_reference(a, turned)


def test_compiled_overlap_is_the_reference() -> None:
    """overlap (screen + compiled axis test) == overlap_reference on random pairs."""
    rng = random.Random(3)
    hits = 0
    for i in range(20000):
        a, b = _random_pair(rng, i)
        expected = geometry.overlap_reference(a, b)
        assert overlap(a, b) is expected, (a, b)
        hits += expected
    assert 1000 < hits < 19000


def test_not_a_number_gives_the_plain_answer() -> None:
    """A NaN coordinate takes the same path through the compiled tests as the plain ones."""
    a = Box(0.0, 0.0, 0.0, 4.0, 2.0)
    for b in (
        Box(math.nan, 0.0, 0.0, 4.0, 2.0),
        Box(3.0, 1.0, math.nan, 4.0, 2.0),
        Box(9.0, 0.0, 0.0, math.nan, 2.0),
        Box(2.0, 0.5, 0.3, 4.0, math.nan),
    ):
        assert overlap(a, b) is geometry.overlap_reference(a, b), b
        d, ref = geometry.distance(a, b), geometry.distance_reference(a, b)
        assert d == ref or (math.isnan(d) and math.isnan(ref)), (b, d, ref)
