"""Path plots of ``paper-table --plots``: equal aspect on request, trigger and collision
markers at the ego's position at those times, body outlines every second."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import pandas as pd
import pytest
from matplotlib.patches import Polygon

from espp_traffic import cli
from espp_traffic.paper import PLANNERS, path_figure, plot_paths

matplotlib.use("Agg")
TRACE_COLUMNS = ["t_s", "vehicle_id", "role", "x_m", "y_m", "heading_rad", "speed_mps",
                 "length_m", "width_m", "steer_rad", "ay_mps2"]  # fmt: skip


def write_folder(root: Path) -> pd.DataFrame:
    """Four planners at 30 m/s; cpf_cs collides at 2.5 s, espp_apf triggers at 0.5 s.
    Ego: x = 100 + 30 t, y = 2 - 0.5 t, heading -0.1 rad; cutter: x = 110 + 28 t, y = 6."""
    (root / "traces").mkdir(parents=True)
    rows = []
    for planner in PLANNERS:
        run_id = f"s0-{planner}"
        rows.append(
            {
                "run_id": run_id, "planner": planner, "ego_speed_mps": 30.0,
                "shoulder_width_m": 3.5, "collision": planner == "cpf_cs",
                "safe_stop": planner == "espp_apf", "end_reason": "time_limit",
                "collision_time_s": 2.5 if planner == "cpf_cs" else None,
                "trigger_time_s": 0.5 if planner == "espp_apf" else None,
            }
        )  # fmt: skip
        steps = []
        for k in range(301):
            t = round(0.01 * k, 2)
            steps.append([t, "ego", "ego", 100 + 30 * t, 2 - 0.5 * t, -0.1, 30.0, 4.8, 1.8, 0, 0])
            steps.append(
                [t, "cutter", "cutter", 110 + 28 * t, 6.0, 0.0, 28.0, 4.8, 1.8, None, None]
            )
        pd.DataFrame(steps, columns=TRACE_COLUMNS).to_csv(
            root / "traces" / f"{run_id}.csv", index=False
        )
    runs = pd.DataFrame(rows)
    runs.to_csv(root / "runs.csv", index=False)
    return runs


def panel(fig, planner: str):
    return fig.axes[PLANNERS.index(planner)]


def markers(ax) -> dict[str, tuple[float, float]]:
    return {
        line.get_label().split(" (")[0]: (line.get_xdata()[0], line.get_ydata()[0])
        for line in ax.get_lines()
        if line.get_marker() in ("^", "X")
    }


def test_markers_sit_at_the_ego_at_trigger_and_collision(tmp_path: Path) -> None:
    runs = write_folder(tmp_path)
    fig = path_figure(tmp_path, runs, 30.0)
    assert markers(panel(fig, "cpf_cs")) == {
        "collision": (pytest.approx(175.0), pytest.approx(0.75))
    }
    assert markers(panel(fig, "espp_apf")) == {
        "trigger": (pytest.approx(115.0), pytest.approx(1.75))
    }
    assert markers(panel(fig, "apf_fb")) == {}


def test_body_outlines_every_second(tmp_path: Path) -> None:
    runs = write_folder(tmp_path)
    ax = panel(path_figure(tmp_path, runs, 30.0), "apf_fb")
    bodies = [p for p in ax.patches if isinstance(p, Polygon)]
    assert len(bodies) == 2 * 4  # ego and cutter at 0, 1, 2, 3 s
    ego_1s = bodies[1].get_xy()[:4]
    c, s = math.cos(-0.1), math.sin(-0.1)
    want = [(130 + a * c - b * s, 1.5 + a * s + b * c)
            for a, b in ((2.4, 0.9), (-2.4, 0.9), (-2.4, -0.9), (2.4, -0.9))]  # fmt: skip
    assert [tuple(p) for p in ego_1s] == [pytest.approx(w) for w in want]


def test_equal_aspect_on_request(tmp_path: Path) -> None:
    runs = write_folder(tmp_path)
    assert {ax.get_aspect() for ax in path_figure(tmp_path, runs, 30.0).axes} == {"auto"}
    equal = path_figure(tmp_path, runs, 30.0, equal_aspect=True)
    assert {ax.get_aspect() for ax in equal.axes} == {1.0}
    assert {ax.get_xlim() for ax in equal.axes} == {(100.0, 194.0)}  # one scale for all


def test_plot_paths_writes_one_png_per_speed(tmp_path: Path) -> None:
    runs = write_folder(tmp_path / "r")
    written = plot_paths(tmp_path / "r", runs, tmp_path / "plots", equal_aspect=True)
    assert [p.name for p in written] == [f"paths_{v}mps.png" for v in (20, 25, 30, 35)]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in written)


def test_equal_aspect_needs_plots(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["paper-table", "--equal-aspect"]) == 2
    assert "--equal-aspect: draws the path plots, give --plots DIR too" in capsys.readouterr().err
