"""What a safety engineer checks on the page, in a real headless Chromium: rounded
filters, readable titles with units, the clipped TTC chart, explained and
Holm-adjusted comparisons, separate palettes, the run explorer's markers, outlines,
slider and gap/TTC chart, traces worst first, and the page with Plotly beside it."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import dashboard_fixtures as fx
import pandas as pd
import pytest
from selenium.webdriver.support.ui import Select
from test_dashboard_browser import (
    figure,
    holm_ref,
    open_page,
    rerender,
    severe_logs,
    table,
)

from dashboards import build
from dashboards.build import build_dashboard
from espp_traffic import cli

pytestmark = pytest.mark.browser

JITTER = 0.013477705123
TRACED = ["espp_apf-0", "cpf_cs-1", "apf_fb-0"]  # in runs.csv: cpf_cs-1, apf_fb-0, espp_apf-0
IMPACT = {"cpf_cs-1": 5.0, "apf_fb-0": 9.0}
T_END_S = 3.0


def closing_trace() -> pd.DataFrame:
    """The ego at 30 m/s behind a cutter at 25 m/s in its lane, both heading along +x:
    gap (front to rear) 15.3 - 5 t m, TTC (15.3 - 5 t) / 5 s."""
    rows = []
    for k in range(int(T_END_S / 0.01) + 1):
        t = round(0.01 * k, 2)
        common = {"t_s": t, "heading_rad": 0.0, "length_m": 4.7, "width_m": 1.8}
        rows.append(
            {
                **common,
                "vehicle_id": "ego",
                "role": "ego",
                "x_m": 100.0 + 30.0 * t,
                "y_m": 2.0,
                "speed_mps": 30.0,
                "steer_rad": 0.0,
                "ay_mps2": 0.0,
            }
        )
        rows.append(
            {
                **common,
                "vehicle_id": "cutter",
                "role": "cutter",
                "x_m": 120.0 + 25.0 * t,
                "y_m": 2.0,
                "speed_mps": 25.0,
                "steer_rad": None,
                "ay_mps2": None,
            }
        )
    return pd.DataFrame(rows, columns=fx.TRACE_COLUMNS)


def sampled_runs() -> pd.DataFrame:
    runs = fx.make_runs()
    runs["lat_speed_mps"] = runs["lat_speed_mps"] + JITTER
    runs["gap_m"] = runs["gap_m"] + JITTER
    runs.loc[runs["scenario_index"] % 4 == 3, "min_ttc_s"] = 5000.0
    runs["trigger_time_s"] = None
    runs["collision_time_s"] = None
    runs["impact_speed_mps"] = None
    for run_id, speed in IMPACT.items():
        i = runs.index[runs["run_id"] == run_id][0]
        runs.loc[i, ["collision", "safe_stop"]] = [True, False]
        runs.loc[i, ["collision_time_s", "impact_speed_mps"]] = [2.9, speed]
    i = runs.index[runs["run_id"] == "espp_apf-0"][0]
    runs.loc[i, "trigger_time_s"] = 0.5
    return runs


@pytest.fixture(scope="module")
def sampled(tmp_path_factory: pytest.TempPathFactory) -> tuple[fx.Batch, Path]:
    root = tmp_path_factory.mktemp("sampled")
    batch = fx.write_batch(root / "results", runs=sampled_runs(), traces=[])
    (batch.path / "traces").mkdir()
    for run_id in TRACED:
        closing_trace().to_csv(batch.path / "traces" / f"{run_id}.csv", index=False)
    return batch, build_dashboard(batch.path, root / "dashboard.html")


def js(drv: Any, script: str, *args: Any) -> Any:
    return drv.execute_script(script, *args)


def chart_title(drv: Any, element_id: str) -> str:
    return js(drv, "return document.getElementById(arguments[0]).layout.title.text;", element_id)


def test_filters_show_rounded_bounds_that_keep_every_run(driver: Any, sampled: Any) -> None:
    batch, page = sampled
    open_page(driver, page)
    for param in ("gap_m", "lat_speed_mps"):
        lo = js(driver, f"return document.getElementById('filter-{param}-min').value;")
        hi = js(driver, f"return document.getElementById('filter-{param}-max').value;")
        values = batch.runs[param]
        span = values.max() - values.min()
        # a hundredth of the range, as a power of ten: 0.1 m for gaps of 10 m, 0.01 m/s
        decimals = 2 - math.floor(math.log10(span))
        for text in (lo, hi):
            assert re.fullmatch(rf"-?\d+(\.\d{{1,{decimals}}})?", text), text
        assert float(lo) <= values.min() and float(hi) >= values.max()
        assert values.min() - float(lo) < 10.0**-decimals
        assert float(hi) - values.max() < 10.0**-decimals
    assert driver.find_element("id", "filter-count").text == "36 of 36 runs shown."
    legends = js(
        driver,
        "return [...document.querySelectorAll('#filter-params legend')].map(l => l.textContent);",
    )
    assert legends == ["cut-in gap (m)", "cutter peak lateral speed (m/s)"]


def test_distribution_titles_are_readable_with_units(driver: Any, sampled: Any) -> None:
    _, page = sampled
    open_page(driver, page)
    assert (
        chart_title(driver, "dist-max_abs_lat_accel_mps2") == "largest lateral acceleration (m/s²)"
    )
    assert chart_title(driver, "dist-min_ttc_s") == "smallest time-to-collision (s)"
    for m in fx.METRICS:
        title = chart_title(driver, f"dist-{m}")
        assert "_" not in title and title == build.axis_label(m)


def test_ttc_chart_is_clipped_with_a_note_counting_the_runs_above(
    driver: Any, sampled: Any
) -> None:
    batch, page = sampled
    open_page(driver, page)
    layout = js(
        driver,
        "const g = document.getElementById('dist-min_ttc_s');"
        "return {range: g.layout.yaxis.range, notes: (g.layout.annotations || [])"
        ".map(a => a.text), n: g.data.map(t => t.y.length)};",
    )
    ok = batch.runs[(batch.runs["status"] == "ok") & batch.runs["min_ttc_s"].notna()]
    above = int((ok["min_ttc_s"] > build.TTC_CLIP_S).sum())
    assert above == 8  # 3 per planner, less the error run
    assert layout["range"][1] == build.TTC_CLIP_S
    assert sum(layout["n"]) == len(ok)  # every run is still in the boxes
    assert layout["notes"] == [
        f"{above} of {len(ok)} runs above 10 s (not closing in) lie above the chart; "
        "the boxes use every run."
    ]
    assert "8 of 35 runs above 10 s" in driver.find_element("id", "dist-note").text
    # another metric keeps its automatic range
    assert js(
        driver,
        "return document.getElementById('dist-min_distance_m').layout.yaxis.range"
        " === undefined || document.getElementById('dist-min_distance_m')"
        ".layout.yaxis.autorange !== false;",
    )


def test_comparison_explains_a_only_and_adds_holm_p(driver: Any, sampled: Any) -> None:
    batch, page = sampled
    open_page(driver, page)
    header = js(
        driver,
        "return [...document.querySelectorAll('#table-comparison thead th')]"
        ".map(th => th.textContent);",
    )
    assert header[-3:] == ["b only", "McNemar p", "Holm p"]
    rows = table(driver, "table-comparison")
    assert len(rows) == 6
    p = [float(r[9]) for r in rows]
    assert p == pytest.approx(list(batch.comparison["mcnemar_p"]))
    assert [float(r[10]) for r in rows] == pytest.approx(holm_ref(p))
    assert any(float(r[10]) > float(r[9]) for r in rows)  # the adjustment is not a no-op
    note = driver.find_element("id", "comparison-note").text
    assert "a only: scenarios where the outcome happened to planner a and not to planner b" in note
    assert "Holm's step-down method over the 6 tests" in note


def _rgb(color: str) -> tuple[int, int, int]:
    return int(color[1:3], 16), int(color[3:5], 16), int(color[5:7], 16)


def _hue_deg(color: str) -> float:
    r, g, b = (c / 255 for c in _rgb(color))
    mx, mn = max(r, g, b), min(r, g, b)
    if mx == mn:
        return -1.0  # grey: no hue
    if mx == r:
        h = ((g - b) / (mx - mn)) % 6
    elif mx == g:
        h = (b - r) / (mx - mn) + 2
    else:
        h = (r - g) / (mx - mn) + 4
    return 60.0 * h


def test_planner_colours_are_neither_collision_red_nor_safe_stop_green(
    driver: Any, sampled: Any
) -> None:
    _, page = sampled
    open_page(driver, page)
    outcome = [t["marker"]["color"] for t in figure(driver, "chart-rates")["data"]]
    planners = [t["marker"]["color"] for t in figure(driver, "dist-min_ttc_s")["data"]]
    assert len(set(planners)) == 3
    assert not set(planners) & set(outcome)
    red, green = _hue_deg(outcome[0]), _hue_deg(outcome[1])
    for c in planners:
        h = _hue_deg(c)
        if h >= 0:
            assert min(abs(h - red), 360 - abs(h - red)) > 30, c
            assert abs(h - green) > 30, c


def test_explorer_lists_traces_worst_first_and_marks_the_collision(
    driver: Any, sampled: Any
) -> None:
    _, page = sampled
    data = json.loads(
        re.search(
            r'<script type="application/json" id="dashboard-data">(.*?)</script>',
            page.read_text(encoding="utf-8"),
            re.S,
        ).group(1)
    )
    assert data["trace_order"] == ["apf_fb-0", "cpf_cs-1", "espp_apf-0"]
    open_page(driver, page)
    select = Select(driver.find_element("id", "select-run"))
    assert [o.get_attribute("value") for o in select.options] == data["trace_order"]
    assert select.options[0].text == "apf_fb-0 (collision at 9.0 m/s)"
    path = {t.get("meta"): t for t in figure(driver, "chart-path")["data"]}
    # the ego at the collision time (2.9 s: x = 100 + 30 * 2.9)
    assert path["collision"]["x"] == [pytest.approx(187.0)]
    assert path["collision"]["y"] == [pytest.approx(2.0)]
    assert "trigger" not in path
    for shapes in (figure(driver, "chart-signals"), figure(driver, "chart-gap")):
        marks = {s["name"]: s["x0"] for s in shapes["layout"]["shapes"]}
        assert marks["collision"] == pytest.approx(2.9)
    assert severe_logs(driver) == []


def test_explorer_outlines_slider_gap_and_ttc(driver: Any, sampled: Any) -> None:
    _, page = sampled
    open_page(driver, page)
    select = Select(driver.find_element("id", "select-run"))
    rerender(driver, lambda: select.select_by_value("espp_apf-0"))
    path = {t.get("meta"): t for t in figure(driver, "chart-path")["data"]}
    assert path["trigger"]["x"] == [pytest.approx(115.0)]  # the ego at 0.5 s
    # ego outlines at 0, 1, 2, 3 s: 4.7 m x 1.8 m rectangles around the centre
    xs = [x for x in path["footprints-ego"]["x"] if x is not None]
    ys = [y for y in path["footprints-ego"]["y"] if y is not None]
    assert len(xs) == 4 * 5
    for k, t in enumerate((0.0, 1.0, 2.0, 3.0)):
        corners = xs[5 * k : 5 * k + 5]
        assert min(corners) == pytest.approx(100 + 30 * t - 2.35)
        assert max(corners) == pytest.approx(100 + 30 * t + 2.35)
    assert min(ys) == pytest.approx(1.1) and max(ys) == pytest.approx(2.9)
    assert len([x for x in path["footprints-cutter"]["x"] if x is None]) == 4
    # the slider at its end (3.0 s) places every vehicle there; moved to 1.0 s, they follow
    assert driver.find_element("id", "time-value").text == "t = 3.00 s"
    n_steps = int(js(driver, "return document.getElementById('time-slider').max;")) + 1
    kept = build.MAX_TRACE_STEPS
    assert n_steps <= kept
    times = figure(driver, "chart-signals")["data"][0]["x"]
    index = (
        times.index(pytest.approx(1.0))
        if 1.0 in times
        else min(range(len(times)), key=lambda i: abs(times[i] - 1.0))
    )
    t_at = times[index]

    def move() -> None:
        js(
            driver,
            "const s = document.getElementById('time-slider'); s.value = arguments[0];"
            "s.dispatchEvent(new Event('input'));",
            index,
        )

    rerender(driver, move)
    now = {t.get("meta"): t for t in figure(driver, "chart-path")["data"]}["bodies-now"]
    centres = [x for x in now["x"] if x is not None]
    assert min(centres[:5]) == pytest.approx(100 + 30 * t_at - 2.35, abs=1e-6)
    assert min(centres[5:]) == pytest.approx(120 + 25 * t_at - 2.35, abs=1e-6)
    marks = {s["name"]: s["x0"] for s in figure(driver, "chart-gap")["layout"]["shapes"]}
    assert marks["slider"] == pytest.approx(t_at)
    # gap and TTC against time, from the closed forms of the trace
    gap = {t["meta"]: t for t in figure(driver, "chart-gap")["data"]}
    for t, g, ttc in zip(gap["gap"]["x"], gap["gap"]["y"], gap["ttc"]["y"], strict=True):
        assert g == pytest.approx(15.3 - 5 * t, abs=1e-6)
        assert ttc == pytest.approx((15.3 - 5 * t) / 5, abs=1e-6)
    titles = figure(driver, "chart-gap")["layout"]["titles"]
    assert titles["yaxis"] == "gap to cutter (m)"
    assert titles["yaxis2"] == "TTC to cutter (s)"
    assert severe_logs(driver) == []


def test_external_plotly_page_is_small_and_renders_offline(
    driver: Any, sampled: Any, tmp_path: Path
) -> None:
    batch, inline_page = sampled
    out = tmp_path / "site" / "dashboard.html"
    assert (
        cli.main(["dashboard", str(batch.path), "--out", str(out), "--plotly-js", "external"]) == 0
    )
    script = out.parent / "plotly.min.js"
    assert script.is_file() and script.stat().st_size > 1_000_000
    assert out.stat().st_size < inline_page.stat().st_size - 1_000_000
    text = out.read_text(encoding="utf-8")
    assert '<script src="plotly.min.js"></script>' in text
    open_page(driver, out)
    assert js(driver, "return document.querySelector('script[src]').src;") == script.as_uri()
    assert js(driver, "return typeof Plotly;") == "object"
    assert js(driver, "return document.getElementById('chart-rates')._fullLayout !== undefined;")
    assert (
        js(
            driver,
            "return performance.getEntriesByType('resource')"
            ".filter(r => !r.name.startsWith('file:')).length;",
        )
        == 0
    )
    assert severe_logs(driver) == []


def test_pages_embed_no_local_absolute_path(sampled: Any, tmp_path: Path) -> None:
    batch, page = sampled
    for p in (page, build_dashboard(batch.path, tmp_path / "x.html", plotly_js="external")):
        text = p.read_text(encoding="utf-8")
        assert str(batch.path.resolve()) not in text
        assert str(batch.path.resolve().parent) not in text
    data = build.load_results(batch.path).meta
    assert data["results_dir"] == "results"


def test_embedded_traces_are_decimated(tmp_path: Path) -> None:
    # a run of 15 s at the 10 ms control period, as the batch writes it: 1501 steps
    batch = fx.write_batch(tmp_path / "long", traces=[])
    (batch.path / "traces").mkdir()
    steps = []
    for k in range(1501):
        t = round(0.01 * k, 2)
        steps.append(
            {
                "t_s": t,
                "vehicle_id": "ego",
                "role": "ego",
                "x_m": 30.0 * t + 1e-5 * k,
                "y_m": 2.0,
                "heading_rad": 0.0,
                "speed_mps": 30.0,
                "length_m": 4.7,
                "width_m": 1.8,
                "steer_rad": 0.0,
                "ay_mps2": 0.0,
            }
        )
    pd.DataFrame(steps, columns=fx.TRACE_COLUMNS).to_csv(
        batch.path / "traces" / "cpf_cs-1.csv", index=False
    )
    trace = build.load_results(batch.path).traces["cpf_cs-1"]
    assert len(trace["t_s"]) <= 500  # a third of the steps or fewer
    assert trace["t_s"][0] == 0.0 and trace["t_s"][-1] == 15.0
    assert all(round(v, 3) == v for v in trace["x_m"])  # millimetres


def test_paper_section_hidden_on_a_sampled_study_shown_on_the_grid(
    driver: Any, tmp_path: Path
) -> None:
    runs = fx.make_runs(error_run=None)
    runs["ego_speed_mps"] = [20.0 + 15.0 * s / 11 + JITTER for s in runs["scenario_index"]]
    study = fx.write_batch(tmp_path / "study", runs=runs, manifest={"name": "paper"}, traces=[])
    open_page(driver, build_dashboard(study.path, tmp_path / "study.html"))
    assert not driver.find_element("id", "paper").is_displayed()
    assert js(driver, "return document.querySelectorAll('#table-paper th').length;") == 0
    grid = fx.write_batch(tmp_path / "grid", runs=fx.make_paper_runs(), manifest=False, traces=[])
    open_page(driver, build_dashboard(grid.path, tmp_path / "grid.html"))
    assert driver.find_element("id", "paper").is_displayed()
