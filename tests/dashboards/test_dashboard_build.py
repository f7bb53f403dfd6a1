"""The dashboard builder without a browser: reading, checking, embedding, writing."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import dashboard_fixtures as fx
import pandas as pd
import plotly.offline
import pytest

from dashboards import build
from dashboards.build import build_dashboard, load_results
from espp_traffic import cli

REPO = Path(__file__).resolve().parents[2]


def page_data(page: Path) -> dict:
    """The JSON the page embeds, read back from the HTML text."""
    text = page.read_text(encoding="utf-8")
    start_tag = '<script type="application/json" id="dashboard-data">'
    start = text.index(start_tag) + len(start_tag)
    return json.loads(text[start : text.index("</script>", start)])


@pytest.fixture()
def batch(tmp_path: Path) -> fx.Batch:
    return fx.write_batch(tmp_path / "results")


def test_page_embeds_the_runs_as_written(batch: fx.Batch, tmp_path: Path) -> None:
    page = build_dashboard(batch.path, tmp_path / "out" / "page.html")
    data = page_data(page)
    assert data["planners"] == fx.PLANNERS
    assert data["swept"] == ["gap_m", "lat_speed_mps"]
    runs = data["runs"]
    assert runs["run_id"] == batch.runs["run_id"].tolist()
    assert runs["collision"] == batch.runs["collision"].astype(bool).tolist()
    assert runs["scenario_index"] == batch.runs["scenario_index"].tolist()
    expected_tts = [None if pd.isna(v) else v for v in batch.runs["time_to_stop_s"]]
    assert runs["time_to_stop_s"] == pytest.approx(expected_tts)
    assert runs["status"].count("error") == 1
    assert runs["sumo_collision"] == [None] * len(batch.runs)
    assert set(data["traces"]) == set(fx.TRACED)
    trace = batch.traces["cpf_cs-1"]
    assert data["traces"]["cpf_cs-1"]["x_m"] == pytest.approx(trace["x_m"].tolist(), abs=1e-4)
    assert data["stale"] == []
    assert data["paper_table"] is False
    assert data["lane_widths_m"] == {"paper": [4.0, 4.0]}  # read from the paper network


def test_page_is_readable_like_any_new_file(batch: fx.Batch, tmp_path: Path) -> None:
    mask = os.umask(0o027)
    try:
        page = build_dashboard(batch.path, tmp_path / "page.html")
    finally:
        os.umask(mask)
    assert page.stat().st_mode & 0o777 == 0o640


def test_page_is_self_contained(batch: fx.Batch, tmp_path: Path) -> None:
    page = build_dashboard(batch.path, tmp_path / "page.html")
    text = page.read_text(encoding="utf-8")
    assert plotly.offline.get_plotlyjs() in text
    assert "<script src" not in text.lower()
    assert "<link" not in text.lower()
    assert "{{" not in text.replace(plotly.offline.get_plotlyjs(), "")


def test_embedded_json_cannot_close_the_script(tmp_path: Path) -> None:
    runs = fx.make_runs()
    runs.loc[0, "error"] = "</script><script>alert(1)</script>"
    b = fx.write_batch(tmp_path / "r", runs=runs)
    page = build_dashboard(b.path, tmp_path / "page.html")
    assert "<script>alert(1)" not in page.read_text(encoding="utf-8")
    assert page_data(page)["runs"]["error"][0] == "</script><script>alert(1)</script>"


@pytest.mark.parametrize(
    ("column", "label"),
    [
        ("gap_m", "cut-in gap (m)"),
        ("ego_speed_mps", "ego speed (m/s)"),
        ("max_abs_lat_accel_mps2", "largest lateral acceleration (m/s²)"),
        ("max_abs_steer_rate_radps", "largest steering rate (rad/s)"),
        ("max_abs_steer_rad", "largest road-wheel angle (rad)"),
        ("time_to_stop_s", "time to standstill (s)"),
        ("avg_curvature_1pm", "mean path curvature (AC) (1/m)"),
        ("planner_step_p50_ms", "median planner step time (ms)"),
        ("traffic_vph", "background traffic (veh/h)"),
        ("mu", "road friction"),
        ("some_new_column_m", "some new column (m)"),
    ],
)
def test_axis_labels_carry_the_unit_of_the_suffix(column: str, label: str) -> None:
    assert build.axis_label(column) == label


def test_continuous_parameter_bins_are_equal_width() -> None:
    values = [fx.lat_speed(s) for s in range(fx.N_SCENARIOS)]
    bins = build.parameter_bins(values)
    assert bins["kind"] == "continuous"
    width = (2.8 - 0.6) / build.N_CONTINUOUS_BINS
    assert bins["edges"] == pytest.approx([0.6 + i * width for i in range(6)])
    assert bins["labels"][0] == "[0.6, 1.04)"
    assert bins["labels"][-1] == "[2.36, 2.8]"


def test_maps_use_the_intervals_of_the_summary(batch: fx.Batch) -> None:
    data = load_results(batch.path)
    assert data.bins["lat_speed_mps"] == {
        "kind": "continuous",
        "edges": fx.LAT_EDGES,
        "labels": ["[0.5, 1)", "[1, 1.5)", "[1.5, 2)", "[2, 2.5)", "[2.5, 3]"],
    }
    # gap_m has point bins in the summary: binned by its values
    assert data.bins["gap_m"]["kind"] == "discrete"
    assert data.bins["gap_m"]["values"] == fx.GAPS_M


def test_summary_intervals_with_a_hole_are_not_used() -> None:
    rows = [
        {"group": "mu", "bin": "[0.1, 0.5)", "bin_low": 0.1, "bin_high": 0.5},
        {"group": "mu", "bin": "[0.6, 1.0]", "bin_low": 0.6, "bin_high": 1.0},
    ]
    assert build.bins_from_summary(rows, "mu") is None
    assert build.bins_from_summary(rows[:1], "mu")["edges"] == [0.1, 0.5]
    assert build.bins_from_summary(rows, "gap_m") is None


def test_discrete_parameter_bins_hold_each_value() -> None:
    assert build.parameter_bins([10.0, 5.0, 15.0, 5.0]) == {
        "kind": "discrete",
        "values": [5.0, 10.0, 15.0],
        "labels": ["5", "10", "15"],
    }
    assert build.parameter_bins(["van", "sedan", "van"])["values"] == ["sedan", "van"]


def test_swept_parameters_without_manifest_are_the_varying_columns(tmp_path: Path) -> None:
    b = fx.write_batch(tmp_path / "r", manifest=False)
    data = load_results(b.path)
    assert data.swept == ["gap_m", "lat_speed_mps"]
    assert data.title == "r"


def test_manifest_orders_planners_and_names_the_road(tmp_path: Path) -> None:
    manifest = {
        "name": "custom",
        "planners": ["espp_apf", "cpf_cs", "apf_fb"],
        "swept": ["lat_speed_mps", "not_a_column"],
        "roads": {"paper": {"lane_widths_m": [3.5, 3.5, 3.75]}},
    }
    b = fx.write_batch(tmp_path / "r", manifest=manifest)
    data = load_results(b.path)
    assert data.planners == ["espp_apf", "cpf_cs", "apf_fb"]
    assert data.swept == ["lat_speed_mps"]
    assert data.lane_widths_m == {"paper": [3.5, 3.5, 3.75]}  # the recorded road wins
    assert any("not_a_column" in n for n in data.notes)


def test_the_freeway3_study_is_drawn_on_its_three_lanes() -> None:
    # the committed study's manifest predates recorded roads: the road comes from the
    # network its runs name (freeway3: three 3.75 m lanes, sumo_nets/freeway3.edg.xml)
    data = load_results(REPO / "docs" / "results" / "lane-change-study")
    assert data.lane_widths_m == {"freeway3": [3.75, 3.75, 3.75]}
    assert not any("road" in n for n in data.notes)


def test_each_network_gets_its_road_and_an_unknown_one_a_note(tmp_path: Path) -> None:
    runs = fx.make_runs()
    runs.loc[runs["planner"] == "apf_fb", "network"] = "freeway3"
    runs.loc[runs["planner"] == "cpf_cs", "network"] = "nowhere"
    data = load_results(fx.write_batch(tmp_path / "r", runs=runs).path)
    assert data.lane_widths_m == {
        "nowhere": [4.0, 4.0],
        "freeway3": [3.75, 3.75, 3.75],
        "paper": [4.0, 4.0],
    }
    assert data.notes == ["network nowhere: road unknown, drawn as two 4 m lanes"]


def test_a_malformed_road_in_the_manifest_is_refused(tmp_path: Path) -> None:
    manifest = {"name": "x", "roads": {"paper": {"lane_widths_m": [4.0, -1.0]}}}
    b = fx.write_batch(tmp_path / "r", manifest=manifest)
    with pytest.raises(ValueError, match=r"roads\.paper\.lane_widths_m must be a list"):
        load_results(b.path)


def test_paper_table_is_detected(tmp_path: Path) -> None:
    paper = fx.write_batch(tmp_path / "p", runs=fx.make_paper_runs(), manifest=False, traces=[])
    assert load_results(paper.path).paper_table is True
    assert load_results(fx.write_batch(tmp_path / "m", traces=[]).path).paper_table is False


def test_paper_table_is_not_shown_for_a_sampled_study(tmp_path: Path) -> None:
    # one run per (planner, speed) as in the paper's grid, but 12 sampled speeds, and a
    # name that says "paper": a sampled study, whose table would have a column per speed
    runs = fx.make_runs(error_run=None)
    runs["ego_speed_mps"] = [20.0 + 15.0 * s / 11 + 1e-3 for s in runs["seed"] - 1000]
    sampled = fx.write_batch(tmp_path / "s", runs=runs, manifest={"name": "paper"}, traces=[])
    assert len(set(sampled.runs["ego_speed_mps"])) == 12
    assert load_results(sampled.path).paper_table is False
    # the paper's speeds, but two scenarios per (planner, speed): not the paper's grid
    grid = fx.make_paper_runs()
    twice = pd.concat(
        [grid, grid.assign(run_id=grid["run_id"] + "b", scenario_index=grid["scenario_index"] + 4)]
    )
    doubled = fx.write_batch(tmp_path / "d", runs=twice, manifest=False, traces=[])
    assert load_results(doubled.path).paper_table is False


def test_stale_statistics_are_flagged(batch: fx.Batch) -> None:
    summary = batch.summary.copy()
    summary.loc[summary["group"] == "all", "n"] += 1
    summary.to_csv(batch.path / "summary.csv", index=False)
    comparison = batch.comparison[batch.comparison["outcome"] == "collision"]
    comparison.to_csv(batch.path / "comparison.csv", index=False)
    stale = load_results(batch.path).stale
    assert sum("summary.csv counts" in s for s in stale) == 3
    assert sum("no safe_stop row" in s for s in stale) == 3


def test_one_planner_allows_a_comparison_without_rows(tmp_path: Path) -> None:
    runs = fx.make_runs()
    b = fx.write_batch(tmp_path / "r", runs=runs[runs["planner"] == "apf_fb"], traces=[])
    assert b.comparison.empty
    assert load_results(b.path).comparison == []
    (b.path / "comparison.csv").write_text("")
    assert load_results(b.path).comparison == []


def _drop(path: Path, column: str) -> None:
    pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=[column]).to_csv(
        path, index=False
    )


def _add(path: Path, column: str) -> None:
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    frame[column] = "1"
    frame.to_csv(path, index=False)


def _set(path: Path, column: str, value: str) -> None:
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    frame.loc[2, column] = value
    frame.to_csv(path, index=False)


BAD_INPUTS = {
    "runs missing": (lambda d: (d / "runs.csv").unlink(), r"runs\.csv: required file is missing"),
    "runs zero bytes": (lambda d: (d / "runs.csv").write_text(""), r"runs\.csv: the file is empty"),
    "runs header only": (
        lambda d: (d / "runs.csv").write_text((d / "runs.csv").read_text().splitlines()[0] + "\n"),
        r"runs\.csv: the file is empty \(no rows\)",
    ),
    "runs unknown column": (
        lambda d: _add(d / "runs.csv", "colour"),
        r"runs\.csv: unknown column\(s\): colour",
    ),
    "runs missing column": (
        lambda d: _drop(d / "runs.csv", "planner"),
        r"runs\.csv: missing column\(s\) without a default: planner",
    ),
    "runs bad bool": (
        lambda d: _set(d / "runs.csv", "collision", "maybe"),
        r"runs\.csv: run cpf_cs-2, column collision: 'maybe' is not True or False",
    ),
    "runs bad float": (
        lambda d: _set(d / "runs.csv", "gap_m", "wide"),
        r"runs\.csv: run cpf_cs-2, column gap_m: 'wide' is not a number",
    ),
    "runs bad status": (
        lambda d: _set(d / "runs.csv", "status", "done"),
        r"runs\.csv: run cpf_cs-2, column status: 'done' is not one of ok, error",
    ),
    "summary unknown column": (
        lambda d: _add(d / "summary.csv", "extra_p99"),
        r"summary\.csv: unknown column\(s\): extra_p99",
    ),
    "summary missing column": (
        lambda d: _drop(d / "summary.csv", "safe_stop_ci_high"),
        r"summary\.csv: missing required column\(s\): safe_stop_ci_high",
    ),
    "summary empty": (
        lambda d: (d / "summary.csv").write_text(""),
        r"summary\.csv: the file is empty",
    ),
    "comparison missing column": (
        lambda d: _drop(d / "comparison.csv", "mcnemar_p"),
        r"comparison\.csv: missing required column\(s\): mcnemar_p",
    ),
    "comparison header only": (
        lambda d: (d / "comparison.csv").write_text(",".join(fx.COMPARISON_COLUMNS) + "\n"),
        r"comparison\.csv: the file is empty \(a header but no rows\)",
    ),
    "trace missing column": (
        lambda d: _drop(d / "traces" / "cpf_cs-1.csv", "ay_mps2"),
        r"cpf_cs-1\.csv: missing required column\(s\): ay_mps2",
    ),
    "trace bad role": (
        lambda d: _set(d / "traces" / "cpf_cs-1.csv", "role", "pedestrian"),
        r"cpf_cs-1\.csv: column role: unknown value\(s\) pedestrian",
    ),
    "manifest not json": (
        lambda d: (d / "manifest.json").write_text("{name"),
        r"manifest\.json: not valid JSON",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_names_file_and_column_and_writes_nothing(
    case: str, batch: fx.Batch, tmp_path: Path
) -> None:
    spoil, message = BAD_INPUTS[case]
    spoil(batch.path)
    out = tmp_path / "out" / "page.html"
    with pytest.raises(ValueError, match=message):
        build_dashboard(batch.path, out)
    assert not out.parent.exists()


def test_failed_build_keeps_the_previous_page(batch: fx.Batch, tmp_path: Path) -> None:
    out = tmp_path / "page.html"
    out.write_text("previous page")
    (batch.path / "runs.csv").write_text("")
    with pytest.raises(ValueError, match=r"runs\.csv"):
        build_dashboard(batch.path, out)
    assert out.read_text() == "previous page"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["page.html", "results"]


def test_interrupted_write_leaves_no_partial_file(
    batch: fx.Batch, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "page.html"
    out.write_text("previous page")

    def failing_replace(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(build.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        build_dashboard(batch.path, out)
    assert [p.name for p in out_dir.iterdir()] == ["page.html"]
    assert out.read_text() == "previous page"


def test_missing_statistics_are_recomputed_by_the_batch_layer(
    batch: fx.Batch, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[Path] = []

    def compute_statistics(out_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
        out_dir = Path(out_dir)
        calls.append(out_dir)
        runs = pd.read_csv(out_dir / "runs.csv")
        return fx.summary_rows(runs, fx.PLANNERS), fx.comparison_rows(runs, fx.PLANNERS)

    monkeypatch.setattr(build, "compute_statistics", compute_statistics)
    (batch.path / "summary.csv").unlink()
    (batch.path / "comparison.csv").unlink()
    before = sorted(p.name for p in batch.path.iterdir())
    scratch_before = set(Path(tempfile.gettempdir()).glob("espp-dashboard-stats-*"))

    data = page_data(build_dashboard(batch.path, tmp_path / "page.html"))
    assert calls == [batch.path]  # read in place
    # written to a scratch folder, which is removed; the results folder is never written
    assert set(Path(tempfile.gettempdir()).glob("espp-dashboard-stats-*")) <= scratch_before
    assert sorted(p.name for p in batch.path.iterdir()) == before
    all_rows = [r for r in data["summary"] if r["group"] == "all"]
    assert [r["n"] for r in all_rows] == [12, 12, 11]
    assert len(data["comparison"]) == 6
    assert any("recomputed" in n for n in data["notes"])


def test_a_summary_older_than_the_outcome_columns_is_recomputed(
    batch: fx.Batch, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def compute_statistics(out_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
        runs = pd.read_csv(Path(out_dir) / "runs.csv")
        return fx.summary_rows(runs, fx.PLANNERS), fx.comparison_rows(runs, fx.PLANNERS)

    monkeypatch.setattr(build, "compute_statistics", compute_statistics)
    old = pd.read_csv(batch.path / "summary.csv")
    old.drop(columns=[c for c in old.columns if c.startswith("outcome_")]).to_csv(
        batch.path / "summary.csv", index=False
    )
    data = page_data(build_dashboard(batch.path, tmp_path / "page.html"))
    assert any("written before some of its columns existed" in n for n in data["notes"])
    espp = next(r for r in data["summary"] if r["group"] == "all" and r["planner"] == "espp_apf")
    runs = batch.runs[batch.runs["planner"] == "espp_apf"]
    assert espp["outcome_error_n"] == 1 == int((runs["status"] == "error").sum())
    assert espp["outcome_safe_stop_n"] == int((runs["outcome"] == "safe_stop").sum())
    # the runs reach the page with their outcome (the outcome-share chart reads them)
    assert "outcome" in data["columns"]


def test_trace_is_thinned_to_the_step_limit(
    batch: fx.Batch, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(build, "MAX_TRACE_STEPS", 10)
    trace = load_results(batch.path).traces["cpf_cs-1"]
    times = sorted(set(trace["t_s"]))
    assert len(times) <= 11
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.39)
    assert len(trace["t_s"]) == 2 * len(times)  # ego and cutter at every kept step


def test_cli_writes_the_default_page(batch: fx.Batch, capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["dashboard", str(batch.path)]) == 0
    page = batch.path / "dashboard.html"
    assert capsys.readouterr().out.strip() == str(page)
    assert page_data(page)["planners"] == fx.PLANNERS


def test_cli_reports_bad_input(
    batch: fx.Batch, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    _drop(batch.path / "runs.csv", "mu")
    out = tmp_path / "x.html"
    assert cli.main(["dashboard", str(batch.path), "--out", str(out)]) == 2
    assert "missing column(s) without a default: mu" in capsys.readouterr().err
    assert not out.exists()
    assert cli.main(["dashboard", str(tmp_path / "nowhere")]) == 2
    assert "results folder does not exist" in capsys.readouterr().err


def test_summary_values_survive_the_round_trip(batch: fx.Batch) -> None:
    data = load_results(batch.path)
    row = next(r for r in data.summary if r["planner"] == "espp_apf" and r["group"] == "all")
    rate, lo, hi = fx.wilson_ref(1, 11)
    assert (row["n"], row["n_error"]) == (11, 1)
    assert row["collision_rate"] == pytest.approx(rate)
    assert row["collision_ci_low"] == pytest.approx(lo)
    assert row["collision_ci_high"] == pytest.approx(hi)
    assert math.isnan(row["time_to_stop_s_p05"]) is False
