"""The paper-table comparison on hand-built rows (no simulation)."""

import pandas as pd

from espp_traffic.paper import PAPER_TABLE_III, compare_with_paper, to_markdown


def _row(planner, speed, collision, safe_stop, status="ok"):
    return {
        "planner": planner,
        "ego_speed_mps": speed,
        "status": status,
        "collision": collision,
        "safe_stop": safe_stop,
        "avg_curvature_1pm": 1e-3,
        "response_time_s": 5.0,
        "end_reason": "collision" if collision else "standstill",
        "collision_with": "cutter" if collision else float("nan"),  # empty CSV cell
        "max_abs_steer_rad": 0.1,
        "max_abs_heading_rad": 0.1,
        "max_abs_lat_accel_mps2": 1.0,
        "tyre_saturation_s": 2.0,
        "stop_y_m": -2.0,
        "planner_step_p50_ms": 0.4,
        "error": float("nan"),
    }


def test_verdicts_are_compared_with_table_iii():
    runs = pd.DataFrame(
        [
            _row("espp_apf", 30.0, False, True),  # the paper: avoided, safe stop
            _row("apf_no_lr", 30.0, True, False),  # the paper: avoided, safe stop
            _row("cpf_cs", 20.0, False, False, status="error"),  # errors never count as CA
        ]
    )
    table = compare_with_paper(runs).set_index(["planner", "ego_speed_mps"])
    assert table.loc[("espp_apf", 30.0), "verdict_matches_paper"]
    assert not table.loc[("apf_no_lr", 30.0), "verdict_matches_paper"]
    assert table.loc[("apf_no_lr", 30.0), "paper_ac_1pm"] == PAPER_TABLE_III["apf_no_lr"][30.0][0]
    cpf = table.loc[("cpf_cs", 20.0)]
    assert not cpf["ca"] and not cpf["ss"] and cpf["verdict_matches_paper"]
    text = to_markdown(compare_with_paper(runs), "harness")
    assert "Verdicts (CA and SS) as in the paper: 2 of 3." in text
    assert "error in cpf_cs at 20 m/s" in text
