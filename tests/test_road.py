import pytest

from espp_traffic.road import Road


def test_paper_road_layout():
    road = Road()
    assert road.y_lower_m == 0.0
    assert road.y_upper_m == 8.0
    assert road.dividers_m == (4.0,)
    assert road.lane_centres_m == (2.0, 6.0)
    assert road.y_esl_m == -3.5


@pytest.mark.parametrize(
    ("y", "lane"), [(-3.5, -1), (-0.01, -1), (0.0, 0), (3.99, 0), (4.0, 1), (8.0, 1), (8.01, None)]
)
def test_lane_index(y, lane):
    assert Road().lane_index(y) == lane


def test_bad_road_names_the_field():
    with pytest.raises(ValueError, match="shoulder_width_m"):
        Road(shoulder_width_m=-1.0)
    with pytest.raises(ValueError, match=r"lane_widths_m\[1\]"):
        Road(lane_widths_m=(4.0, 9.0))
