"""The built page in a real headless Chromium: charts drawn, numbers right, filters work.

Every chart's numbers are read back from the Plotly figure (``div.data``) and
compared with the fixture's CSV values and with statistics computed here from
closed forms (``dashboard_fixtures.wilson_ref``, scipy's binomial test).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import dashboard_fixtures as fx
import numpy as np
import pandas as pd
import pytest
from selenium.webdriver.support.ui import Select, WebDriverWait

from dashboards.build import build_dashboard
from espp_traffic.schema import metric_columns

pytestmark = pytest.mark.browser

CHART_IDS = [
    "chart-rates",
    "map-0",
    "map-1",
    "map-2",
    *(f"dist-{m}" for m in metric_columns()),
    "chart-path",
    "chart-signals",
]


@pytest.fixture(scope="module")
def main(tmp_path_factory: pytest.TempPathFactory) -> tuple[fx.Batch, Path]:
    root = tmp_path_factory.mktemp("main")
    batch = fx.write_batch(root / "results")
    return batch, build_dashboard(batch.path, root / "dashboard.html")


@pytest.fixture(scope="module")
def freeway(tmp_path_factory: pytest.TempPathFactory) -> tuple[fx.Batch, Path]:
    """The main fixture's runs on freeway3 (three 3.75 m lanes, a 3 m shoulder), with a
    manifest that records no road (as the committed studies')."""
    root = tmp_path_factory.mktemp("freeway")
    runs = fx.make_runs().assign(network="freeway3", shoulder_width_m=3.0)
    batch = fx.write_batch(root / "results", runs=runs)
    return batch, build_dashboard(batch.path, root / "dashboard.html")


def open_page(drv: Any, page: Path) -> None:
    drv.get(page.as_uri())
    WebDriverWait(drv, 60).until(lambda d: d.execute_script("return window.dashboardReady"))


def rerender(drv: Any, action: Any) -> None:
    """Run ``action`` and wait until the page has redrawn its charts."""
    before = drv.execute_script("return window.dashboardRenders")
    action()
    WebDriverWait(drv, 30).until(
        lambda d: d.execute_script("return window.dashboardRenders") > before
    )


def set_input(drv: Any, element_id: str, value: str) -> None:
    drv.execute_script(
        "const el = document.getElementById(arguments[0]); el.value = arguments[1];"
        "el.dispatchEvent(new Event('change'));",
        element_id,
        value,
    )


def figure(drv: Any, element_id: str) -> dict[str, Any]:
    return drv.execute_script(
        "const g = document.getElementById(arguments[0]);"
        "return {data: g.data, layout: {shapes: g.layout.shapes || [],"
        " titles: Object.fromEntries(Object.entries(g._fullLayout)"
        "   .filter(([k, v]) => /^[xy]axis\\d*$/.test(k))"
        "   .map(([k, v]) => [k, v.title && v.title.text]))}};",
        element_id,
    )


def table(drv: Any, element_id: str) -> list[list[str]]:
    return drv.execute_script(
        "return Array.from(document.querySelectorAll('#' + arguments[0] + ' tbody tr'))"
        ".map(tr => Array.from(tr.cells).map(c => c.dataset.value ?? c.textContent));",
        element_id,
    )


def holm_ref(ps: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values, written from the definition: for the i-th
    smallest p (1-based), max over j <= i of min(1, (m - j + 1) p_(j))."""
    m = len(ps)
    order = sorted(range(m), key=lambda i: ps[i])
    out = [0.0] * m
    for rank, idx in enumerate(order):
        out[idx] = max(min(1.0, (m - j) * ps[order[j]]) for j in range(rank + 1))
    return out


def severe_logs(drv: Any) -> list[dict[str, Any]]:
    return [e for e in drv.get_log("browser") if e["level"] == "SEVERE"]


def expected_rates(runs: pd.DataFrame, planner: str, outcome: str) -> tuple[float, float, float]:
    ok = runs[(runs["planner"] == planner) & (runs["status"] == "ok")]
    return fx.wilson_ref(int(ok[outcome].astype(bool).sum()), len(ok))


def assert_headline(drv: Any, runs: pd.DataFrame, planners: list[str]) -> None:
    fig = figure(drv, "chart-rates")
    assert [t["name"] for t in fig["data"]] == ["collision rate", "safe-stop rate"]
    for trace, outcome in zip(fig["data"], ("collision", "safe_stop"), strict=True):
        assert trace["x"] == planners
        for i, p in enumerate(planners):
            rate, lo, hi = expected_rates(runs, p, outcome)
            assert trace["y"][i] == pytest.approx(rate, abs=1e-12)
            assert trace["y"][i] + trace["error_y"]["array"][i] == pytest.approx(hi, abs=1e-9)
            assert trace["y"][i] - trace["error_y"]["arrayminus"][i] == pytest.approx(lo, abs=1e-9)


def test_every_chart_renders_offline_without_console_errors(
    driver: Any, main: tuple[fx.Batch, Path], tmp_path: Path
) -> None:
    _, page = main
    open_page(driver, page)
    rendered = driver.execute_script(
        "return arguments[0].map(id => { const g = document.getElementById(id);"
        " return !!g && g.classList.contains('js-plotly-plot') && !!g._fullLayout"
        " && g.querySelectorAll('.main-svg').length > 0; });",
        CHART_IDS,
    )
    assert dict(zip(CHART_IDS, rendered, strict=True)) == dict.fromkeys(CHART_IDS, True)
    assert driver.execute_script("return performance.getEntriesByType('resource').length") == 0
    assert severe_logs(driver) == []
    titles = figure(driver, "chart-rates")["layout"]["titles"]
    assert titles["yaxis"] == "rate (fraction of ok runs, –)"
    height = driver.execute_script("return document.body.scrollHeight")
    driver.set_window_size(1400, min(height + 50, 8000))
    shot = tmp_path / "dashboard.png"
    assert driver.save_screenshot(str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    driver.set_window_size(1400, 1000)


def test_headline_and_tables_hold_the_csv_numbers(driver: Any, main: tuple[fx.Batch, Path]) -> None:
    batch, page = main
    open_page(driver, page)
    assert_headline(driver, batch.runs, fx.PLANNERS)
    summary = table(driver, "table-summary")
    assert [(r[0], int(r[1]), int(r[2])) for r in summary] == [
        ("cpf_cs", 12, 0),
        ("apf_fb", 12, 0),
        ("espp_apf", 11, 1),
    ]
    shown = table(driver, "table-comparison")
    assert len(shown) == len(batch.comparison) == 6
    for row, (_, want) in zip(shown, batch.comparison.iterrows(), strict=True):
        assert row[:3] == [want["planner_a"], want["planner_b"], want["outcome"]]
        got = [float(v) for v in row[3:10]]
        assert got == pytest.approx(
            [
                want[c]
                for c in ("n_pairs", "rate_a", "rate_b", "diff", "a_only", "b_only", "mcnemar_p")
            ]
        )
    assert "summary.csv" in driver.find_element("id", "headline-source").text


def expected_map(runs: pd.DataFrame, planner: str, outcome: str) -> list[list[float | None]]:
    """Rates per (lateral-speed interval, gap) cell, built with numpy from the CSV."""
    ok = runs[(runs["planner"] == planner) & (runs["status"] == "ok")]
    lat_bin = np.clip(np.searchsorted(fx.LAT_EDGES, ok["lat_speed_mps"], side="right") - 1, 0, 4)
    z: list[list[float | None]] = []
    for b in range(5):
        row: list[float | None] = []
        for gap in fx.GAPS_M:
            cell = ok[(lat_bin == b) & (ok["gap_m"] == gap)][outcome].astype(bool)
            row.append(float(cell.mean()) if len(cell) else None)
        z.append(row)
    return z


def test_outcome_maps_hold_the_cell_rates(driver: Any, main: tuple[fx.Batch, Path]) -> None:
    batch, page = main
    open_page(driver, page)
    for outcome in ("collision", "safe_stop"):
        if outcome == "safe_stop":
            rerender(
                driver,
                lambda: Select(driver.find_element("id", "map-outcome")).select_by_value(
                    "safe_stop"
                ),
            )
        for i, planner in enumerate(fx.PLANNERS):
            fig = figure(driver, f"map-{i}")
            trace = fig["data"][0]
            assert trace["x"] == ["5", "10", "15"]
            assert trace["y"] == ["[0.5, 1)", "[1, 1.5)", "[1.5, 2)", "[2, 2.5)", "[2.5, 3]"]
            want = expected_map(batch.runs, planner, outcome)
            assert [[None if v is None else pytest.approx(v) for v in r] for r in want] == trace[
                "z"
            ]
            assert fig["layout"]["titles"]["xaxis"] == "cut-in gap (m)"
            assert fig["layout"]["titles"]["yaxis"] == "cutter peak lateral speed (m/s)"


def test_distributions_hold_each_planners_values(driver: Any, main: tuple[fx.Batch, Path]) -> None:
    batch, page = main
    open_page(driver, page)
    runs = batch.runs
    for metric in metric_columns():
        fig = figure(driver, f"dist-{metric}")
        assert [t["name"] for t in fig["data"]] == fx.PLANNERS
        for trace in fig["data"]:
            ok = runs[(runs["planner"] == trace["name"]) & (runs["status"] == "ok")]
            want = sorted(ok[metric].dropna().astype(float))
            assert sorted(trace["y"]) == pytest.approx(want)
        unit = metric.rsplit("_", 1)[1]
        units = {"s": "s", "m": "m", "rad": "rad", "mps2": "m/s²", "ms": "ms", "1pm": "1/m"}
        expected_unit = units[unit]
        assert fig["layout"]["titles"]["yaxis"].endswith(f"({expected_unit})")


def test_planner_filter_hides_that_planner_everywhere(
    driver: Any, main: tuple[fx.Batch, Path]
) -> None:
    batch, page = main
    open_page(driver, page)
    rerender(driver, lambda: driver.find_element("id", "filter-planner-0").click())
    kept = fx.PLANNERS[1:]
    assert_headline(driver, batch.runs, kept)
    assert {tuple(r[:2]) for r in table(driver, "table-comparison")} == {("apf_fb", "espp_apf")}
    assert driver.execute_script("return document.getElementById('map-0')") is None
    assert [t["name"] for t in figure(driver, "dist-min_ttc_s")["data"]] == kept
    assert driver.find_element("id", "filter-count").text == "24 of 36 runs shown."
    assert severe_logs(driver) == []


def test_range_filter_recomputes_rates_intervals_and_mcnemar(
    driver: Any, main: tuple[fx.Batch, Path]
) -> None:
    batch, page = main
    open_page(driver, page)
    rerender(driver, lambda: set_input(driver, "filter-lat_speed_mps-max", "2.0"))
    sub = batch.runs[batch.runs["lat_speed_mps"] <= 2.0]
    assert len(sub) == 3 * 8
    assert_headline(driver, sub, fx.PLANNERS)
    assert "Recomputed" in driver.find_element("id", "headline-source").text
    want = fx.comparison_rows(sub, fx.PLANNERS)
    shown = table(driver, "table-comparison")
    for row, (_, w) in zip(shown, want.iterrows(), strict=True):
        assert row[:3] == [w["planner_a"], w["planner_b"], w["outcome"]]
        got = [float(v) for v in row[3:10]]
        cols = ("n_pairs", "rate_a", "rate_b", "diff", "a_only", "b_only", "mcnemar_p")
        assert got == pytest.approx([w[c] for c in cols])
    assert any(float(r[9]) < 1.0 for r in shown)  # the p-values are not all trivial
    holm = holm_ref([float(r[9]) for r in shown])
    assert [float(r[10]) for r in shown] == pytest.approx(holm)
    # the distribution charts follow the filter too
    trace = figure(driver, "dist-max_abs_steer_rad")["data"][0]
    ok = sub[(sub["planner"] == "cpf_cs") & (sub["status"] == "ok")]
    assert sorted(trace["y"]) == pytest.approx(sorted(ok["max_abs_steer_rad"]))
    # and the reset brings back the statistics files' numbers
    rerender(driver, lambda: driver.find_element("id", "filter-reset").click())
    assert_headline(driver, batch.runs, fx.PLANNERS)
    assert "summary.csv" in driver.find_element("id", "headline-source").text


def test_run_explorer_draws_the_trace_and_the_road(
    driver: Any, main: tuple[fx.Batch, Path]
) -> None:
    batch, page = main
    open_page(driver, page)
    select = Select(driver.find_element("id", "select-run"))
    assert [o.get_attribute("value") for o in select.options] == ["cpf_cs-1", "espp_apf-0"]
    rerender(driver, lambda: select.select_by_value("espp_apf-0"))
    trace = batch.traces["espp_apf-0"]
    ego = trace[trace["role"] == "ego"]
    cutter = trace[trace["role"] == "cutter"]
    path = figure(driver, "chart-path")
    assert path["data"][0]["x"] == pytest.approx(ego["x_m"].tolist(), abs=1e-3)
    assert path["data"][0]["y"] == pytest.approx(ego["y_m"].tolist(), abs=1e-3)
    by_name = {t["name"]: t for t in path["data"]}
    assert by_name["cutter"]["y"] == pytest.approx(cutter["y_m"].tolist(), abs=1e-3)
    run = batch.runs[batch.runs["run_id"] == "espp_apf-0"].iloc[0]
    assert by_name["stop point"]["x"] == [pytest.approx(run["stop_x_m"])]
    shapes = path["layout"]["shapes"]
    band = [s for s in shapes if s["type"] == "rect"]
    assert [(s["y0"], s["y1"]) for s in band] == [(-3.5, 0)]
    lines = sorted(s["y0"] for s in shapes if s["type"] == "line")
    assert lines == [-3.5, 0, 4, 8]
    assert path["layout"]["titles"]["xaxis"] == "x along the road (m)"
    assert path["layout"]["titles"]["yaxis"] == "y lateral (m)"
    signals = figure(driver, "chart-signals")
    for i, col in enumerate(("steer_rad", "speed_mps", "ay_mps2")):
        assert signals["data"][i]["x"] == pytest.approx(ego["t_s"].tolist(), abs=1e-3)
        assert signals["data"][i]["y"] == pytest.approx(ego[col].tolist(), abs=1e-3)
    titles = signals["layout"]["titles"]
    assert (titles["xaxis"], titles["yaxis"], titles["yaxis2"], titles["yaxis3"]) == (
        "time from cut-in start (s)",
        "road-wheel angle (rad)",
        "speed (m/s)",
        "lateral acceleration (m/s²)",
    )
    # the explorer lists only traced runs that pass the filters (cpf_cs-1 has 0.8 m/s)
    rerender(driver, lambda: set_input(driver, "filter-lat_speed_mps-max", "0.7"))
    assert [o.get_attribute("value") for o in select.options] == ["espp_apf-0"]


def test_paper_table_shows_one_run_per_planner_and_speed(driver: Any, tmp_path: Path) -> None:
    batch = fx.write_batch(tmp_path / "paper", runs=fx.make_paper_runs(), manifest=False, traces=[])
    open_page(driver, build_dashboard(batch.path, tmp_path / "paper.html"))
    assert driver.find_element("id", "paper").is_displayed()
    rows = table(driver, "table-paper")
    assert [r[0] for r in rows] == ["apf_fb", "espp_apf"]
    for row, planner in zip(rows, ["apf_fb", "espp_apf"], strict=True):
        runs = batch.runs[batch.runs["planner"] == planner].sort_values("ego_speed_mps")
        want: list[Any] = []
        for _, r in runs.iterrows():
            want += [r["avg_curvature_1pm"], r["response_time_s"]]
            want += [str(not r["collision"]).lower(), str(bool(r["safe_stop"])).lower()]
        got = [float(v) if i % 4 < 2 else v for i, v in enumerate(row[1:])]
        assert got == [pytest.approx(w) if isinstance(w, float) else w for w in want]
    assert (
        driver.execute_script(
            "return document.querySelector('#table-paper thead').textContent"
        ).count("ego speed")
        == 4
    )
    assert severe_logs(driver) == []


def test_stale_statistics_are_recomputed_and_flagged(driver: Any, tmp_path: Path) -> None:
    batch = fx.write_batch(tmp_path / "stale", traces=[])
    summary = batch.summary.copy()
    summary.loc[summary["group"] == "all", ["n", "collision_rate"]] = [99, 0.5]
    summary.to_csv(batch.path / "summary.csv", index=False)
    open_page(driver, build_dashboard(batch.path, tmp_path / "stale.html"))
    assert "do not match runs.csv" in driver.find_element("id", "warning-stale").text
    assert_headline(driver, batch.runs, fx.PLANNERS)
    assert "No traces" in driver.find_element("id", "explorer-note").text
    assert severe_logs(driver) == []


def test_run_explorer_draws_the_road_of_the_run_network(
    driver: Any, freeway: tuple[fx.Batch, Path]
) -> None:
    _, page = freeway
    open_page(driver, page)
    select = Select(driver.find_element("id", "select-run"))
    rerender(driver, lambda: select.select_by_value("espp_apf-0"))
    shapes = figure(driver, "chart-path")["layout"]["shapes"]
    assert [(s["y0"], s["y1"]) for s in shapes if s["type"] == "rect"] == [(-3.0, 0)]
    lines = sorted(s["y0"] for s in shapes if s["type"] == "line")
    assert lines == pytest.approx([-3.0, 0.0, 3.75, 7.5, 11.25])
