"""Networks: rebuilt from their sources they match the committed files; Road and Frame."""

from __future__ import annotations

from pathlib import Path

import pytest

from espp_traffic.road import Road
from espp_traffic.sim.network import (
    NETS_DIR,
    NETWORK_NAMES,
    Frame,
    build_network,
    network_path,
    read_network,
    road_from_network,
    sumo_binary,
)

pytestmark = pytest.mark.sumo


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_rebuilt_network_matches_committed_file(name: str, tmp_path: Path) -> None:
    built = build_network(name, tmp_path)
    assert read_network(built) == read_network(NETS_DIR / f"{name}.net.xml")
    # the date and temporary paths of netconvert's header are not kept
    assert "generated on" not in built.read_text(encoding="utf-8")


def test_paper_network_geometry_and_permissions() -> None:
    layout = read_network(NETS_DIR / "paper.net.xml")
    assert [lane.width_m for lane in layout.lanes] == [3.5, 4.0, 4.0]
    assert layout.shoulder.allow.split() == ["emergency", "authority"]
    assert all(lane.allow == "" and lane.disallow == "" for lane in layout.travel_lanes)
    # lanes are adjacent: each lane's left edge is the next lane's right edge
    for a, b in zip(layout.lanes, layout.lanes[1:], strict=False):
        assert a.y_centre_m + 0.5 * a.width_m == pytest.approx(b.y_centre_m - 0.5 * b.width_m)
    assert layout.shoulder.x_end_m - layout.shoulder.x_start_m == pytest.approx(4000.0)


def test_road_from_paper_network() -> None:
    road, frame = road_from_network("paper")
    assert road == Road(lane_widths_m=(4.0, 4.0), shoulder_width_m=3.5, x_end_m=4000.0)
    layout = read_network(NETS_DIR / "paper.net.xml")
    # planner y = 0 is the shoulder's left edge; lane centres map to 2 and 6 m
    sh = layout.shoulder
    assert frame.to_planner(0.0, sh.y_centre_m + 0.5 * sh.width_m) == pytest.approx((0.0, 0.0))
    for lane, y in zip(layout.travel_lanes, road.lane_centres_m, strict=True):
        assert frame.to_planner(100.0, lane.y_centre_m) == pytest.approx((100.0, y))
    assert frame.to_planner(*frame.to_sumo(12.5, -1.25)) == pytest.approx((12.5, -1.25))


def test_road_from_freeway3_network() -> None:
    road, _ = road_from_network("freeway3")
    assert road.lane_widths_m == (3.75, 3.75, 3.75)
    assert road.shoulder_width_m == 3.0
    assert road.y_upper_m == pytest.approx(11.25)


def test_shoulder_width_variant_changes_only_the_shoulder(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("ESPP_TRAFFIC_NET_CACHE", str(tmp_path))
    road, frame = road_from_network("paper", shoulder_width_m=2.5)
    base_road, base_frame = road_from_network("paper")
    assert road.shoulder_width_m == 2.5
    assert road.lane_widths_m == base_road.lane_widths_m
    assert frame == base_frame  # the travel lanes stay where they were
    # the variant is cached: a second request gives the same file without a rebuild
    p1 = network_path("paper", 2.5)
    mtime = p1.stat().st_mtime_ns
    assert network_path("paper", 2.5) == p1 and p1.stat().st_mtime_ns == mtime
    # the committed width needs no variant
    assert network_path("paper", 3.5) == NETS_DIR / "paper.net.xml"


def test_read_network_rejects_a_shoulder_open_to_cars(tmp_path: Path) -> None:
    net = tmp_path / "open.net.xml"
    net.write_text(
        '<net><edge id="e" from="a" to="b">'
        '<lane id="e_0" index="0" width="3" speed="30" length="100" shape="0,-7 100,-7"/>'
        '<lane id="e_1" index="1" width="4" speed="30" length="100" shape="0,-3.5 100,-3.5"/>'
        "</edge></net>"
    )
    with pytest.raises(ValueError, match="lane 0 must be a shoulder"):
        read_network(net)


def test_unknown_network_name() -> None:
    with pytest.raises(ValueError, match="network: unknown network 'nowhere'"):
        road_from_network("nowhere")


def test_netconvert_is_found() -> None:
    exe = sumo_binary("netconvert")
    assert exe.is_file()
    assert isinstance(Frame(0.0, 0.0).to_sumo(1.0, 2.0), tuple)
