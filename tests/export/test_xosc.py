"""The OpenSCENARIO export, parsed back: entities, the OpenDRIVE road, trajectory end points."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from espp_traffic.batch.executor import run_batch
from espp_traffic.batch.replay import ResultsFolder
from espp_traffic.batch.sink import read_rows
from espp_traffic.batch.spec import BatchSpec
from espp_traffic.cli import main as cli_main
from espp_traffic.export.xosc import export_xosc, road_of_run
from espp_traffic.road import Road


def _batch(tmp: Path, backend: str, traces: str, **scenario) -> tuple[Path, str]:
    spec = BatchSpec(
        name=f"xosc-{backend}",
        planners=["espp_apf"],
        scenario={"backend": backend, **scenario},
        traces=traces,
    )
    out = tmp / backend
    assert run_batch(spec, out, workers=1).done == 1
    (row,) = read_rows(out)
    assert row["status"] == "ok", row["error"]
    return out, row["run_id"]


def _trajectories(root: ET.Element) -> dict[str, list[tuple[float, float, float, float]]]:
    """actor -> [(time, x, y, h)] of its FollowTrajectoryAction."""
    out = {}
    for group in root.iter("ManeuverGroup"):
        (actor,) = [e.get("entityRef") for e in group.iter("EntityRef")]
        (poly,) = list(group.iter("Polyline"))
        out[actor] = [
            (
                float(v.get("time")),
                float(v.find("Position/WorldPosition").get("x")),
                float(v.find("Position/WorldPosition").get("y")),
                float(v.find("Position/WorldPosition").get("h")),
            )
            for v in poly.iter("Vertex")
        ]
    return out


def _check_road(xodr: Path, road: Road) -> None:
    odr = ET.parse(xodr).getroot()
    (r,) = odr.iter("road")
    assert float(r.get("length")) == pytest.approx(road.x_end_m - road.x_start_m)
    geometry = r.find("planView/geometry")
    assert float(geometry.get("y")) == pytest.approx(road.y_upper_m)  # left edge of the lanes
    assert float(geometry.get("hdg")) == 0.0
    assert odr.find(".//laneSection/left") is None
    right = sorted(odr.find(".//laneSection/right"), key=lambda lane: -int(lane.get("id")))
    assert [int(lane.get("id")) for lane in right] == list(range(-1, -road.n_lanes - 2, -1))
    assert [lane.get("type") for lane in right] == ["driving"] * road.n_lanes + ["shoulder"]
    widths = [float(lane.find("width").get("a")) for lane in right]
    # lane -1 is the leftmost travel lane: the planner's lanes right to left, reversed
    assert widths == pytest.approx([*reversed(road.lane_widths_m), road.shoulder_width_m])


def _check_against_trace(export_dir: Path, run_id: str, trace: pd.DataFrame) -> None:
    root = ET.parse(export_dir / f"{run_id}.xosc").getroot()
    assert root.find("FileHeader").get("revMajor") == "1"
    logic = root.find("RoadNetwork/LogicFile").get("filepath")
    assert (export_dir / logic).is_file()
    names = [o.get("name") for o in root.iter("ScenarioObject")]
    assert names[0] == "ego" and set(names) == set(trace["vehicle_id"])
    boxes = {
        o.get("name"): o.find(".//BoundingBox/Dimensions") for o in root.iter("ScenarioObject")
    }
    t0 = trace["t_s"].min()
    t_end = trace["t_s"].max() - t0
    paths = _trajectories(root)
    assert set(paths) == set(names)
    teleports = {
        p.get("entityRef"): p.find(".//TeleportAction/Position/WorldPosition")
        for p in root.find("Storyboard/Init/Actions").iter("Private")
    }
    for vid, rows in trace.groupby("vehicle_id"):
        rows = rows.sort_values("t_s")
        first, last = rows.iloc[0], rows.iloc[-1]
        vertices = paths[vid]
        assert float(boxes[vid].get("length")) == first["length_m"]
        assert float(boxes[vid].get("width")) == first["width_m"]
        times = [v[0] for v in vertices]
        assert times == sorted(times) and times[0] == 0.0
        recorded = {round(v[0], 9): v[1:] for v in vertices}
        for row in (first, last):  # both recorded end points are vertices, at their times
            x, y, h = recorded[round(row["t_s"] - t0, 9)]
            assert (x, y, h) == pytest.approx((row["x_m"], row["y_m"], row["heading_rad"]))
        assert vertices[-1][0] == pytest.approx(t_end)  # extrapolated on if it left earlier
        tp = teleports[vid]
        assert (float(tp.get("x")), float(tp.get("y"))) == pytest.approx(vertices[0][1:3])
    for vid in ("ego", "cutter"):  # seen throughout: the polyline ends are the trace's
        rows = trace[trace["vehicle_id"] == vid].sort_values("t_s")
        assert paths[vid][0][1:3] == pytest.approx((rows["x_m"].iloc[0], rows["y_m"].iloc[0]))
        assert paths[vid][-1][1:3] == pytest.approx((rows["x_m"].iloc[-1], rows["y_m"].iloc[-1]))
    (stop,) = root.find("Storyboard/StopTrigger").iter("SimulationTimeCondition")
    assert float(stop.get("value")) == pytest.approx(t_end)


@pytest.mark.sumo
@pytest.mark.slow
def test_a_sumo_run_with_traffic_exports_from_its_stored_trace(tmp_path, capsys):
    results, run_id = _batch(tmp_path, "sumo", "all", traffic_vph=900.0)
    out = tmp_path / "xosc"
    assert cli_main(["export-xosc", str(results), run_id, "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    trace = pd.read_csv(results / "traces" / f"{run_id}.csv")
    assert (trace["role"] == "traffic").any()
    _check_against_trace(out, run_id, trace)
    road = road_of_run(ResultsFolder.open(results).runs[run_id][1])
    assert road.lane_widths_m == (4.0, 4.0) and road.shoulder_width_m == 3.5  # paper.net.xml
    _check_road(out / f"{run_id}.xodr", road)


def test_a_harness_run_without_a_stored_trace_is_replayed_for_it(tmp_path):
    results, run_id = _batch(tmp_path, "harness", "none", shoulder_width_m=3.0)
    out = tmp_path / "xosc"
    assert cli_main(["export-xosc", str(results), run_id, "--out", str(out)]) == 0
    trace_file = tmp_path / "t.csv"
    assert cli_main(["replay", str(results), run_id, "--trace", str(trace_file)]) == 0
    trace = pd.read_csv(trace_file)
    _check_against_trace(out, run_id, trace)
    road = road_of_run(ResultsFolder.open(results).runs[run_id][1])
    assert road.shoulder_width_m == 3.0  # the run's own shoulder
    _check_road(out / f"{run_id}.xodr", road)


def test_bad_export_arguments_are_refused(tmp_path, capsys):
    trace = pd.DataFrame(
        {
            "t_s": [0.0, 0.01],
            "vehicle_id": ["ego", "ego"],
            "x_m": [0.0, 0.3],
            "y_m": [2.0, 2.0],
            "heading_rad": [0.0, 0.0],
            "speed_mps": [30.0, 30.0],
            "length_m": [4.8, 4.8],
            "width_m": [1.6, 1.6],
        }
    )
    road = Road(lane_widths_m=(4.0, 4.0), shoulder_width_m=3.5, x_start_m=0.0, x_end_m=100.0)
    with pytest.raises(ValueError, match="vertex_step_s"):
        export_xosc(trace, road, tmp_path, "r", vertex_step_s=5.0)
    with pytest.raises(ValueError, match="trace"):
        export_xosc(trace.iloc[:0], road, tmp_path, "r")
    with pytest.raises(ValueError, match="name"):
        export_xosc(trace, road, tmp_path, "a/b")
    done = export_xosc(trace, road, tmp_path, "r", vertex_step_s=0.5)
    assert [v.t_s for v in done.trajectories["ego"]] == [0.0, 0.01]  # the last one kept
    results, _ = _batch(tmp_path, "harness", "none")
    assert cli_main(["export-xosc", str(results), "nope", "--out", str(tmp_path / "o")]) == 2
    assert "run_id: 'nope'" in capsys.readouterr().err
