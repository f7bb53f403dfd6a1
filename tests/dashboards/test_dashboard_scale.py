"""A large batch's page: small, its counts those of every run, its worst runs the true worst.

The large folder (``dashboard_synthetic.make_scaled_folder``: 198,000 rows made from the committed
traffic study's) is checked against answers computed here from ``runs.csv`` with pandas
alone (``read_csv``, ``groupby``, ``sort_values``, ``Series.quantile``), and the page is
opened in the headless browser. The reader (``dashboards.aggregate.iter_runs``) is
checked against the batch layer's (``espp_traffic.batch.sink.read_runs``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import dashboard_fixtures as fx
import dashboard_synthetic as synthetic
import numpy as np
import pandas as pd
import pytest
from selenium.webdriver.support.ui import WebDriverWait
from test_dashboard_browser import expected_map, figure, open_page, rerender, severe_logs, table

from dashboards import aggregate, build
from dashboards.build import build_dashboard, load_results
from espp_traffic.batch import sink, store
from espp_traffic.schema import metric_columns

N_LARGE = 198_000
PAGE_LIMIT_BYTES = 20_000_000


@pytest.fixture(scope="module")
def large(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, pd.DataFrame]:
    """The large folder (with five small traces), its page and its runs.csv read here."""
    root = tmp_path_factory.mktemp("large")
    folder = synthetic.make_scaled_folder(root / "results", N_LARGE)
    runs = pd.read_csv(folder / "runs.csv", keep_default_na=False, na_values=[""])
    traced = runs["run_id"].iloc[[3, 50_000, 100_000, 150_000, 197_999]].tolist()
    synthetic.write_traces(folder, traced, steps=50, n_traffic=2)
    page = build_dashboard(folder, root / "dashboard.html")
    return folder, page, runs


def page_data(page: Path) -> dict[str, Any]:
    text = page.read_text(encoding="utf-8")
    match = re.search(
        r'<script type="application/json" id="dashboard-data">(.*?)</script>', text, re.S
    )
    assert match is not None
    return json.loads(match.group(1))  # type: ignore[no-any-return]


def bin_of(values: pd.Series, bins: dict[str, Any]) -> pd.Series:
    """The bin index of each value, from the bins' definition with pandas' ``cut``
    (half-open intervals, the last one closed)."""
    if bins["kind"] == "discrete":
        return values.map({v: i for i, v in enumerate(bins["values"])}).fillna(-1).astype(int)
    edges = bins["edges"]
    cut = pd.cut(values, edges, right=False, labels=False)
    return cut.where(values != edges[-1], len(edges) - 2).fillna(-1).astype(int)


def test_the_large_page_stays_small_and_embeds_few_rows(
    large: tuple[Path, Path, pd.DataFrame],
) -> None:
    _, page, runs = large
    assert page.stat().st_size < PAGE_LIMIT_BYTES
    data = page_data(page)
    assert data["n_runs"] == len(runs) == N_LARGE
    n_rows = len(data["runs"]["run_id"])
    assert n_rows <= build.N_WORST_RUNS + build.MAX_TRACES + build.N_SAMPLE_RUNS
    assert set(data["row_kind"]) == {"worst", "traced", "sample"}
    assert len(set(data["runs"]["run_id"])) == n_rows
    assert data["notes"][0].startswith(f"{N_LARGE} runs: the charts count every run")


def test_counts_equal_a_recount_of_the_csv(large: tuple[Path, Path, pd.DataFrame]) -> None:
    _, page, runs = large
    data = page_data(page)
    agg = data["aggregated"]
    ok = runs[runs["status"] == "ok"]
    per_planner = runs.groupby("planner").size()
    outcomes = runs.groupby(["planner", "outcome"]).size()
    hits = ok.groupby("planner")[["collision", "safe_stop"]].sum()
    for p in data["planners"]:
        c = agg["counts"][p]
        assert c["n"] == per_planner[p]
        assert c["n_ok"] == (ok["planner"] == p).sum()
        assert c["collision"] == hits.loc[p, "collision"]
        assert c["safe_stop"] == hits.loc[p, "safe_stop"]
        assert c["outcomes"] == {o: int(n) for o, n in outcomes[p].items()}
    swept = data["swept"]
    assert swept == ["ego_speed_mps", "gap_m", "lat_speed_mps", "cutter_decel_share", "mu",
                     "traffic_vph", "vehicle"]  # fmt: skip
    pairs = [(x, "") for x in swept] + [("gap_m", "lat_speed_mps"), ("vehicle", "mu")]
    for xp, yp in pairs:
        xi = bin_of(ok[xp], data["bins"][xp])
        yi = bin_of(ok[yp], data["bins"][yp]) if yp else pd.Series(0, index=ok.index)
        frame = ok.assign(xi=xi, yi=yi)
        frame = frame[(frame["xi"] >= 0) & (frame["yi"] >= 0)]
        recount = frame.groupby(["planner", "yi", "xi"]).agg(
            n=("run_id", "size"), collision=("collision", "sum"), safe_stop=("safe_stop", "sum")
        )
        for p in data["planners"]:
            cells = agg["maps"][xp][yp][p]
            for (planner, y, x), row in recount.iterrows():
                if planner == p:
                    assert cells["n"][y][x] == row["n"], (xp, yp, p, y, x)
                    assert cells["collision"][y][x] == row["collision"]
                    assert cells["safe_stop"][y][x] == row["safe_stop"]
            assert sum(map(sum, cells["n"])) == (frame["planner"] == p).sum()


def test_box_statistics_are_those_of_every_ok_run(large: tuple[Path, Path, pd.DataFrame]) -> None:
    _, page, runs = large
    agg = page_data(page)["aggregated"]
    ok = runs[runs["status"] == "ok"]
    for m in ("min_distance_m", "response_time_s", "min_ttc_s"):
        for p, stats in agg["boxes"][m].items():
            x = ok.loc[ok["planner"] == p, m]
            x = x[np.isfinite(x)]
            q1, q3 = x.quantile(0.25), x.quantile(0.75)
            iqr = q3 - q1
            assert stats["n"] == len(x)
            assert stats["median"] == pytest.approx(x.median(), rel=1e-12)
            assert (stats["q1"], stats["q3"]) == (pytest.approx(q1), pytest.approx(q3))
            assert stats["mean"] == pytest.approx(x.mean(), rel=1e-9)
            assert stats["lowerfence"] == x[x >= q1 - 1.5 * iqr].min()
            assert stats["upperfence"] == x[x <= q3 + 1.5 * iqr].max()
    ttc = ok.loc[np.isfinite(ok["min_ttc_s"]), "min_ttc_s"]
    assert agg["ttc_above_clip"] == (ttc > build.TTC_CLIP_S).sum()


def test_the_worst_runs_shown_are_the_true_worst(large: tuple[Path, Path, pd.DataFrame]) -> None:
    folder, page, runs = large
    data = page_data(page)
    shown = data["runs"]["run_id"]
    worst_shown = [r for r, k in zip(shown, data["row_kind"], strict=True) if k == "worst"]
    # the severity order written out in pandas: collisions by impact speed, errors, no safe
    # stop, the rest; then the smallest distance, the smallest TTC, the file order
    finite = lambda c: runs[c].where(np.isfinite(runs[c]), np.inf)  # noqa: E731
    keyed = runs.assign(
        group=np.select(
            [runs["collision"], runs["status"] != "ok", ~runs["safe_stop"]], [0, 1, 2], 3
        ),
        impact=np.where(runs["collision"], -runs["impact_speed_mps"].fillna(0.0), 0.0),
        dist=finite("min_distance_m"),
        ttc=finite("min_ttc_s"),
        pos=np.arange(len(runs)),
    ).sort_values(["group", "impact", "dist", "ttc", "pos"])
    assert worst_shown == keyed["run_id"].iloc[: build.N_WORST_RUNS].tolist()
    # the whole embedded table is worst first too
    rank = pd.Series(np.arange(len(keyed)), index=keyed["run_id"].to_numpy())
    assert list(rank[shown]) == sorted(rank[shown])
    # the explorer's traces are the traced runs, worst first
    traced = [r for r in keyed["run_id"] if (folder / "traces" / f"{r}.csv").is_file()]
    assert data["trace_order"] == traced


def test_the_reader_reads_as_the_batch_layer_whatever_the_chunks() -> None:
    folder = synthetic.TEMPLATE  # written with record checks on every line
    want = sink.read_runs(folder)
    for rows in (777, 6000):
        got = pd.concat(aggregate.iter_runs(folder, rows), ignore_index=True)
        pd.testing.assert_frame_equal(got, want)


def test_a_folder_with_its_columnar_store_reads_the_same_rows(tmp_path: Path) -> None:
    folder = synthetic.make_scaled_folder(tmp_path / "r", 12_000)
    without = pd.concat(aggregate.iter_runs(folder, 5_000), ignore_index=True)
    assert store.current_state(folder) is None
    assert store.sync_store(folder) is not None  # the copy a batch's writer keeps
    with_store = pd.concat(aggregate.iter_runs(folder, 5_000), ignore_index=True)
    pd.testing.assert_frame_equal(with_store, without)
    pd.testing.assert_frame_equal(without, sink.read_runs(folder))


def test_a_torn_record_is_refused_as_the_batch_layer_refuses_it(tmp_path: Path) -> None:
    folder = tmp_path / "r"
    folder.mkdir()
    lines = (synthetic.TEMPLATE / "runs.csv").read_text(encoding="utf-8").splitlines(True)
    assert "False" in lines[5]
    lines[5] = lines[5].replace("False", "True", 1)
    (folder / "runs.csv").write_text("".join(lines[:20]), encoding="utf-8")
    with pytest.raises(ValueError, match=r"runs\.csv: line 6: its record_crc32 does not match"):
        sink.read_runs(folder)
    with pytest.raises(ValueError, match=r"runs\.csv: line 6: its record_crc32 does not match"):
        list(aggregate.iter_runs(folder, 4))


def test_the_digest_does_not_depend_on_the_chunking(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = synthetic.make_scaled_folder(tmp_path / "r", 12_000)
    pages = []
    for rows in (50_000, 3_001):
        monkeypatch.setattr(build, "iter_runs", lambda d, n=rows: aggregate.iter_runs(d, n))
        data = load_results(folder)
        pages.append(build._jsonable([data.runs, data.row_kind, data.aggregated]))
    assert pages[0] == pages[1]
    assert pages[0][2] is not None and pages[0][1].count("sample") > 0


def test_an_aggregated_small_batch_draws_the_same_maps(
    driver: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The fixture batch as an aggregated page (every-run limit set below its 36 runs):
    the maps hold the counts the fixture's own recount gives."""
    monkeypatch.setattr(build, "MAX_PAGE_RUNS", 10)
    monkeypatch.setattr(build, "N_WORST_RUNS", 4)
    monkeypatch.setattr(build, "N_SAMPLE_RUNS", 5)
    batch = fx.write_batch(tmp_path / "results")
    page = build_dashboard(batch.path, tmp_path / "dashboard.html")
    open_page(driver, page)
    assert severe_logs(driver) == []
    for i, planner in enumerate(fx.PLANNERS):
        trace = figure(driver, f"map-{i}")["data"][0]
        want = expected_map(batch.runs, planner, "collision")
        assert [[None if v is None else pytest.approx(v) for v in r] for r in want] == trace["z"]
    data = page_data(page)
    assert len(data["runs"]["run_id"]) < len(batch.runs)
    assert driver.execute_script("return document.getElementById('filter-count').textContent") == (
        f"{len(batch.runs)} of {len(batch.runs)} runs shown."
    )


def test_the_browser_opens_the_large_page_and_draws_it(
    driver: Any, large: tuple[Path, Path, pd.DataFrame]
) -> None:
    _, page, runs = large
    data = page_data(page)
    driver.get(page.as_uri())
    WebDriverWait(driver, 180).until(lambda d: d.execute_script("return window.dashboardReady"))
    assert severe_logs(driver) == []
    charts = ["chart-rates", "chart-outcomes", "chart-reference", "chart-path",
              *(f"map-{i}" for i in range(len(data["planners"]))),
              *(f"dist-{m}" for m in metric_columns())]  # fmt: skip
    drawn = driver.execute_script(
        "return arguments[0].map(id => { const g = document.getElementById(id);"
        " return !!g && !!g._fullLayout && g.querySelectorAll('.main-svg').length > 0; });",
        charts,
    )
    assert dict(zip(charts, drawn, strict=True)) == dict.fromkeys(charts, True)
    fsm = data["planners"].index("fsm")
    heat = figure(driver, f"map-{fsm}")["data"][0]
    cells = data["aggregated"]["maps"]["gap_m"]["lat_speed_mps"]["fsm"]
    want = [
        [k / n if n else None for k, n in zip(ks, ns, strict=True)]
        for ks, ns in zip(cells["collision"], cells["n"], strict=True)
    ]
    assert heat["type"] == "heatmap" and heat["z"] == want
    box = figure(driver, "dist-min_distance_m")["data"]
    ok = runs[(runs["status"] == "ok") & (runs["planner"] == box[0]["name"])]
    assert box[0]["median"][0] == pytest.approx(ok["min_distance_m"].median())
    rows = table(driver, "table-runs")
    assert len(rows) == 50 and rows[0][0] == data["runs"]["run_id"][0]
    assert (
        driver.execute_script("return document.querySelectorAll('#filter-params input').length")
        == 0
    )
    # a planner switched off: its runs leave the count, its map goes
    rerender(driver, lambda: driver.find_element("css selector", "[data-planner='fsm']").click())
    n_left = len(runs) - (runs["planner"] == "fsm").sum()
    assert driver.execute_script("return document.getElementById('filter-count').textContent") == (
        f"{n_left} of {len(runs)} runs shown."
    )
    assert (
        driver.execute_script("return document.getElementById(arguments[0])", f"map-{fsm}") is None
    )


def test_records_across_lines_and_blocks_read_as_the_batch_layer_reads_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A quoted cell holding newlines and quotes, block boundaries anywhere, a half-written
    last line: the rows are the batch layer's."""
    rows = synthetic.template_runs().iloc[:40].copy()
    rows.loc[rows.index[[3, 17, 18]], "error"] = ['one\ntwo "quoted"\nthree', "a\nb", 'c, "d"']
    folder = tmp_path / "r"
    folder.mkdir()
    text = rows.to_csv(index=False, lineterminator="\n")
    (folder / "runs.csv").write_text(text + text.splitlines()[1][:30], encoding="utf-8")
    want = sink.read_runs(folder)
    assert len(want) == 40 and want["error"].iloc[3] == 'one\ntwo "quoted"\nthree'
    for block_bytes, rows_per_chunk in ((300, 7), (5_000, 40), (10**6, 3)):
        monkeypatch.setattr(aggregate, "READ_BLOCK_BYTES", block_bytes)
        got = pd.concat(aggregate.iter_runs(folder, rows_per_chunk), ignore_index=True)
        pd.testing.assert_frame_equal(got, want)
