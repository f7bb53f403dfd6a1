"""docs/results/findings.py against the committed traffic study's summary.csv."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]
STUDY = REPO / "docs" / "results" / "traffic-study"


def test_findings_reproduce_the_summary_of_the_committed_study() -> None:
    proc = subprocess.run(
        [sys.executable, str(REPO / "docs" / "results" / "findings.py"), str(STUDY)],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    summary = pd.read_csv(STUDY / "summary.csv")
    overall = summary[summary["group"] == "all"].set_index("planner")
    lines = {
        m.group(1): m.group(0)
        for m in re.finditer(r"^  (\w+): collision .* left pavement .*$", proc.stdout, re.M)
    }
    assert set(lines) == set(overall.index)
    for planner, row in overall.iterrows():
        numbers = re.findall(
            r"(\d\.\d{3}) \[(\d\.\d{3}), (\d\.\d{3})\] \(n=(\d+)\)", lines[planner]
        )
        (c, c_lo, c_hi, n), (s, s_lo, s_hi, _) = numbers[:2]
        assert int(n) == row["n"]
        assert float(c) == round(row["collision_rate"], 3)
        assert (float(c_lo), float(c_hi)) == (
            round(row["collision_ci_low"], 3),
            round(row["collision_ci_high"], 3),
        )
        assert float(s) == round(row["safe_stop_rate"], 3)
        assert (float(s_lo), float(s_hi)) == (
            round(row["safe_stop_ci_low"], 3),
            round(row["safe_stop_ci_high"], 3),
        )
    assert (
        "usage"
        in subprocess.run(
            [sys.executable, str(REPO / "docs" / "results" / "findings.py")],
            capture_output=True,
            text=True,
        ).stderr
    )
