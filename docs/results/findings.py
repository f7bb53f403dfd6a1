"""The cross-tabulations quoted in a study's README, recomputed from its runs.csv.

    python docs/results/findings.py docs/results/traffic-study
    python docs/results/findings.py docs/results/lane-change-study

Rates carry 95 % Wilson intervals (the same function as summary.csv). With the
study's ``traces/`` folder present (a full results folder, not the committed
copy), it also measures how far the ego's body went beyond the shoulder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from espp_traffic.batch.sink import read_runs
from espp_traffic.batch.stats import wilson_interval


def rate(flags: pd.Series) -> str:
    k, n = int(flags.sum()), int(flags.size)
    if n == 0:
        return "n=0"
    low, high = wilson_interval(k, n)
    return f"{k / n:.3f} [{low:.3f}, {high:.3f}] (n={n})"


def by_bins(df: pd.DataFrame, column: str, edges: list[float], what: str) -> None:
    print(f"\n{what} by {column}:")
    cut = pd.cut(df[column], edges, include_lowest=True)
    for interval, group in df.groupby(cut, observed=True):
        t = group.loc[group["espp_triggered"], "trigger_time_s"]
        print(
            f"  {column} in {interval}: collision {rate(group['collision'])}, "
            f"safe stop {rate(group['safe_stop'])}, triggered {rate(group['espp_triggered'])}, "
            f"trigger time after the cut-in starts median {t.median():.2f} s, "
            f"90th pct {t.quantile(0.9):.2f} s"
        )


def outer_edge_overshoot(trace: pd.DataFrame, shoulder_width_m: float) -> float:
    """How far (m) the ego's lowest body corner went below the shoulder's outer edge."""
    ego = trace[trace["role"] == "ego"]
    cos, sin = np.cos(ego["heading_rad"]), np.sin(ego["heading_rad"])
    lowest = ego["y_m"] - np.abs(sin) * ego["length_m"] / 2 - np.abs(cos) * ego["width_m"] / 2
    return float(-shoulder_width_m - lowest.min())


def main(out_dir: Path) -> None:
    runs = read_runs(out_dir)
    ok = runs[runs["status"] == "ok"]
    print(f"{len(runs)} runs, {len(ok)} ok, {len(runs) - len(ok)} not ok")
    e = ok[ok["planner"] == "espp_apf"]
    print(
        f"espp_apf runs: wall time median {e['wall_s'].median():.2f} s for "
        f"{e['sim_time_s'].median():.2f} s simulated; cutter's peak lateral speed over the "
        f"asked one, median {(ok['cutin_peak_lat_speed_mps'] / ok['lat_speed_mps']).median():.2f}"
    )

    print("\nper planner:")
    for planner, group in ok.groupby("planner", sort=False):
        print(
            f"  {planner}: collision {rate(group['collision'])}, "
            f"safe stop {rate(group['safe_stop'])}, "
            f"left pavement {rate(group['left_pavement'])}, "
            f"spun (|heading| > 90 deg) {rate(group['max_abs_heading_rad'] > np.pi / 2)}, "
            f"emergency before the cut-in began {rate(group['trigger_time_s'] < 0.0)}"
        )

    early = ok.groupby("scenario_index")["trigger_time_s"].min() < 0.0
    clean = ok
    if early.any():
        clean = ok[~ok["scenario_index"].isin(early[early].index)]
        n_clean = clean["scenario_index"].nunique()
        print(
            f"\nper planner, on the {n_clean} scenarios where no planner's emergency began early:"
        )
        for planner, group in clean.groupby("planner", sort=False):
            print(
                f"  {planner}: collision {rate(group['collision'])}, "
                f"safe stop {rate(group['safe_stop'])}"
            )

    espp_all = ok[ok["planner"] == "espp_apf"]
    espp = clean[clean["planner"] == "espp_apf"]
    if early.any():
        print("\n(espp_apf below: the scenarios without an early emergency, except by vehicle)")
    hits = espp[espp["collision"]]
    print("\nespp_apf collisions: with", hits["collision_with"].value_counts().to_dict())
    print(
        f"  impact speed median {hits['impact_speed_mps'].median():.1f} m/s, "
        f"quartiles {hits['impact_speed_mps'].quantile(0.25):.1f}-"
        f"{hits['impact_speed_mps'].quantile(0.75):.1f} m/s"
    )
    print(
        "  end reasons of non-collision, non-safe-stop runs:",
        espp[~espp["collision"] & ~espp["safe_stop"]]["end_reason"].value_counts().to_dict(),
    )

    never = hits[~hits["espp_triggered"]]
    late = hits[hits["espp_triggered"]]
    lead = late["collision_time_s"] - late["trigger_time_s"]
    print(
        f"  {len(never)} without an emergency trigger; {len(late)} after it, the contact "
        f"a median {lead.median():.2f} s after the trigger (triggered a median "
        f"{late['trigger_time_s'].median():.2f} s after the cut-in starts, against "
        f"{espp.loc[~espp['collision'] & espp['espp_triggered'], 'trigger_time_s'].median():.2f} s"
        " in the runs without collision)"
    )
    stopped = espp[~espp["collision"] & ~espp["safe_stop"] & (espp["end_reason"] == "standstill")]
    print(
        f"  of {len(stopped)} standstills without safe stop: "
        f"{int((stopped['stop_y_m'] >= 0).sum())} in the travel lanes (y >= 0), "
        f"{int(stopped['left_pavement'].sum())} beyond the shoulder, "
        "the rest straddling the road edge"
    )
    over = stopped[stopped["left_pavement"]]
    y = over["stop_y_m"]
    print(
        f"  the {len(over)} beyond the shoulder then stood at y median {y.median():.2f} m: "
        f"{int((y <= -1.2).sum())} at y <= -1.2 m, {int(((y > -1.2) & (y < 0)).sum())} "
        f"at -1.2 < y < 0, {int((y >= 0).sum())} at y >= 0; by vehicle "
        f"{over['vehicle'].value_counts().to_dict()}"
    )

    traces = out_dir / "traces"
    if traces.is_dir():
        overshoot = []
        over = espp[espp["left_pavement"]]
        for run_id, shoulder in zip(over["run_id"], over["shoulder_width_m"], strict=True):
            path = traces / f"{run_id}.csv"
            if path.exists():
                overshoot.append(outer_edge_overshoot(pd.read_csv(path), shoulder))
        if overshoot:
            o = pd.Series(overshoot)
            print(
                f"  beyond the shoulder's outer edge, {len(o)} traced runs: by median "
                f"{100 * o.median():.1f} cm, 90th pct {100 * o.quantile(0.9):.1f} cm, "
                f"max {100 * o.max():.1f} cm"
            )

    by_bins(espp, "cutter_decel_mps2", [2.0, 3.5, 5.0, 6.5, 7.8], "espp_apf")
    by_bins(espp, "gap_m", [2.0, 4.0, 6.0, 8.0, 9.6], "espp_apf")
    by_bins(espp, "lat_speed_mps", [0.5, 1.0, 1.5, 2.0, 2.5, 3.0], "espp_apf")
    by_bins(espp, "mu", [0.45, 0.55, 0.65, 0.8], "espp_apf")
    by_bins(espp, "ego_speed_mps", [20.0, 25.0, 30.0, 35.0], "espp_apf")
    by_bins(espp, "traffic_vph", [0.0, 600.0, 1200.0, 1800.0], "espp_apf")
    print("\nespp_apf by vehicle:")
    for vehicle, group in espp_all.groupby("vehicle"):
        print(
            f"  {vehicle}: collision {rate(group['collision'])}, "
            f"safe stop {rate(group['safe_stop'])}, "
            f"emergency before the cut-in began {rate(group['trigger_time_s'] < 0.0)}"
        )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python docs/results/findings.py RESULTS_DIR")
    main(Path(sys.argv[1]))
