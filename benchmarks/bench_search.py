"""The searches against their blind baselines, from committed results folders (no runs).

``boundary``: a finished boundary search (``search.json``) against a dense grid of the
same space and planner (a grid batch whose scenarios are cell centres: each grid run
stands for an equal share of the box). The search's classifier is fitted again from its
folder exactly as its report was (:func:`espp_traffic.batch.search.boundary_model`) and
evaluated at the grid's points; the measured misclassified share is the share of grid
points where the plug-in region (``p > 1/2``) and the grid's outcome disagree. Printed:
the runs of each, the share of the box with the outcome (grid against the search's
estimate and interval), the measured misclassified share against the target (2 %) and
against the search's own estimate and its 95 % interval (covered or not), and the grid's
binomial standard error of the measured share.

``pilot``: pilot grids of candidate spaces (small full grids, batches): per pilot its two
swept parameters, runs, the outcome's share and its isolated flips (grid points whose
outcome is not that of most of their up to 8 neighbours), and the candidate the stated
criterion picks (:func:`choose_pilot`).

``flips``: why a dense grid's isolated flips flip. Reruns every isolated flip of the
grid and its 8 neighbours and reports, at each run's first step with the trigger's gate
open, the ego's lateral position, the reference heading ``psi_ref`` and whether the
trigger fired there, and the lateral force on the ego split into the road's terms (lane
field, both edges, target) and the obstacle's Gaussians; then how often "collision" is
exactly "no trigger at the first open gate", and how far the verdicts lie from any
threshold (impact speeds, stop clearances, the collision time against the time limit).

``worst``: a finished worst-case search against a batch of the same space (a Latin
hypercube of as many runs): the worst measure found by each and its run, the runs each
needed to reach its worst, and the search's best after each round.

Usage::

    .venv/bin/python benchmarks/bench_search.py boundary --search DIR --grid DIR
    .venv/bin/python benchmarks/bench_search.py worst --search DIR --batch DIR
    .venv/bin/python benchmarks/bench_search.py pilot --grid DIR [DIR ...]
    .venv/bin/python benchmarks/bench_search.py flips --grid DIR [--limit N]

Prints Markdown (the tables of ``docs/results/search/README.md``); ``--json FILE``
writes the figures too.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from espp_traffic.batch.search import boundary_model, measure_value, open_search
from espp_traffic.batch.sink import read_manifest, read_runs

#: the misclassified share the boundary search is held to (its acceptance target)
TARGET_MISCLASSIFIED = 0.02


def compare_boundary(search_dir: Path, grid_dir: Path) -> dict[str, Any]:
    spec, runs, rows = open_search(search_dir)
    assert spec.search is not None
    report = json.loads((search_dir / "search.json").read_text())
    model, runs = boundary_model(search_dir)
    if model is None:
        raise SystemExit(f"{search_dir}: the search found one outcome only")
    grid = read_runs(grid_dir)
    grid = grid[grid["status"] == "ok"]
    planners = set(grid["planner"])
    if planners != {runs.planner}:
        raise SystemExit(f"{grid_dir}: planners {sorted(planners)}, the search ran {runs.planner}")
    columns = []
    for d in runs.dims:
        if d.section != "scenario":
            raise SystemExit("a grid comparison needs scenario parameters only")
        values = grid[d.name].to_numpy(dtype=float)
        if values.min() < d.low or values.max() > d.high:
            raise SystemExit(f"{grid_dir}: {d.name} leaves the search's [{d.low}, {d.high}]")
        columns.append(d.to_unit(values))
    U = np.column_stack(columns)
    truth = (grid["outcome"] == spec.search.boundary_outcome).to_numpy()
    predicted = model.probability(U) > 0.5
    wrong = predicted != truth
    measured = float(wrong.mean())
    n_grid = len(grid)
    lo, hi = report["misclassification_interval"]
    share_lo, share_hi = report["failure_share_interval"]
    grid_share = float(truth.mean())
    isolated = _isolated_points(grid, [d.name for d in runs.dims], truth)
    return {
        "search": search_dir.name,
        "grid": grid_dir.name,
        "outcome": spec.search.boundary_outcome,
        "planner": runs.planner,
        "dimensions": [d.key for d in runs.dims],
        "search_runs": report["runs"],
        "grid_runs": n_grid,
        "runs_ratio": report["runs"] / n_grid,
        "grid_share": grid_share,
        "estimated_share": report["failure_share"],
        "estimated_share_interval": [share_lo, share_hi],
        "share_covered": share_lo <= grid_share <= share_hi,
        "misclassified_measured": measured,
        "misclassified_points": int(wrong.sum()),
        "misclassified_se": math.sqrt(max(measured * (1 - measured), 1e-12) / n_grid),
        "misclassified_target": TARGET_MISCLASSIFIED,
        "target_met": measured <= TARGET_MISCLASSIFIED,
        "misclassified_estimate": report["misclassification"],
        "misclassified_estimate_interval": [lo, hi],
        "estimate_covers_measured": lo <= measured <= hi,
        "grid_isolated_points": isolated,
        "misclassified_isolated": _count_isolated_wrong(
            grid, [d.name for d in runs.dims], truth, wrong
        ),
        **_initial_design_loo(model, runs, rows),
    }


def loo_means(gpr: Any) -> np.ndarray:
    """Leave-one-out means of a fitted regressor's training labels, its kernel fixed
    (GPML eq. 5.12)."""
    from scipy.linalg import cho_solve

    k_inv = cho_solve((gpr.L_, True), np.eye(len(gpr.L_)))
    y = np.asarray(gpr.y_train_, dtype=float).ravel()
    return np.asarray(y - np.asarray(gpr.alpha_).ravel() / np.diag(k_inv))


def _initial_design_loo(model: Any, runs: Any, rows: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """The search's own check of its grid-level error, without the grid: leave-one-out on
    the initial design. Each run of round 0 (a Latin hypercube: uniform over the box, like
    a grid's points) is predicted by the classifier's plug-in region fitted to every other
    run, with the fitted kernel (GPML eq. 5.12: ``mean_-i = y_i - [K^-1 y]_i / [K^-1]_ii``);
    the share it gets wrong, with its Wilson interval, counts isolated flips as the grid
    does, where the model's own estimate counts only the latent's uncertainty."""
    from espp_traffic.batch.stats import wilson_interval

    ok = [i for i in sorted(rows) if rows[i].get("status") == "ok"]
    initial = np.array([runs.rounds[i] == 0 for i in ok])
    y = np.asarray(model.gpr.y_train_, dtype=float).ravel()
    wrong = (loo_means(model.gpr) > 0.0) != (y > 0.0)
    k, n = int(wrong[initial].sum()), int(initial.sum())
    lo, hi = wilson_interval(k, n)
    return {
        "initial_design_loo_wrong": k,
        "initial_design_runs": n,
        "initial_design_loo_share": k / n if n else None,
        "initial_design_loo_interval": [lo, hi],
    }


def _neighbour_majority(grid: Any, names: list[str], truth: np.ndarray) -> np.ndarray | None:
    """Per grid point, whether its outcome differs from that of most of its neighbours
    (the up to 8 adjacent cells of a full 2-D grid); ``None`` for another design."""
    if len(names) != 2:
        return None
    xs = np.unique(grid[names[0]].to_numpy(dtype=float))
    ys = np.unique(grid[names[1]].to_numpy(dtype=float))
    if len(xs) * len(ys) != len(grid):
        return None
    ix = np.searchsorted(xs, grid[names[0]].to_numpy(dtype=float))
    iy = np.searchsorted(ys, grid[names[1]].to_numpy(dtype=float))
    table = np.zeros((len(xs), len(ys)), dtype=int)
    table[ix, iy] = truth
    out = np.zeros(len(grid), dtype=bool)
    for k, (a, b) in enumerate(zip(ix, iy, strict=True)):
        block = table[max(a - 1, 0) : a + 2, max(b - 1, 0) : b + 2]
        others = block.sum() - table[a, b]
        count = block.size - 1
        out[k] = (others / count > 0.5) != bool(table[a, b])
    return out


def _isolated_points(grid: Any, names: list[str], truth: np.ndarray) -> int | None:
    flags = _neighbour_majority(grid, names, truth)
    return None if flags is None else int(flags.sum())


def _count_isolated_wrong(
    grid: Any, names: list[str], truth: np.ndarray, wrong: np.ndarray
) -> int | None:
    flags = _neighbour_majority(grid, names, truth)
    return None if flags is None else int((flags & wrong).sum())


#: a pilot's outcome share must lie in this range: the boundary runs through the box
PILOT_SHARE_RANGE = (0.10, 0.90)
#: the outcome the pilots and the flips are counted for
PILOT_OUTCOME = "collision"


def _grid_axes(grid_dir: Path) -> list[str]:
    """The swept scenario parameters of a grid batch (its lists of more than one value)."""
    spec = read_manifest(grid_dir)["spec"]
    return sorted(
        name
        for name, value in spec["scenario"].items()
        if isinstance(value, list) and len(value) > 1
    )


def pilot_summary(grid_dir: Path, outcome: str = PILOT_OUTCOME) -> dict[str, Any]:
    """A pilot grid's outcome share and isolated flips."""
    grid = read_runs(grid_dir)
    grid = grid[grid["status"] == "ok"]
    names = _grid_axes(grid_dir)
    truth = (grid["outcome"] == outcome).to_numpy()
    flags = _neighbour_majority(grid, names, truth)
    if flags is None:
        raise SystemExit(f"{grid_dir}: a pilot is a full grid over 2 parameters ({names})")
    return {
        "pilot": grid_dir.name,
        "dimensions": [f"scenario.{n}" for n in names],
        "runs": len(grid),
        "outcome": outcome,
        "share": float(truth.mean()),
        "isolated_points": int(flags.sum()),
        "isolated_share": float(flags.mean()),
    }


def choose_pilot(pilots: list[dict[str, Any]]) -> dict[str, Any]:
    """The criterion (fixed before the pilots ran): of the pilots whose outcome share lies
    in :data:`PILOT_SHARE_RANGE`, the one with the smallest share of isolated flips; a tie
    goes to the first given."""
    lo, hi = PILOT_SHARE_RANGE
    eligible = [p for p in pilots if lo <= p["share"] <= hi]
    if not eligible:
        return {"pilots": pilots, "chosen": None}
    best = min(eligible, key=lambda p: p["isolated_share"])  # min keeps the first of a tie
    return {"pilots": pilots, "share_range": list(PILOT_SHARE_RANGE), "chosen": best["pilot"]}


def _pilot_md(r: dict[str, Any]) -> str:
    lo, hi = PILOT_SHARE_RANGE
    lines = [
        f"| pilot grid | space | runs | {PILOT_OUTCOME} share | isolated flips |",
        "|---|---|---|---|---|",
    ]
    for p in r["pilots"]:
        lines.append(
            f"| {p['pilot']} | {' x '.join(p['dimensions'])} | {p['runs']} | "
            f"{100 * p['share']:.2f} % | {p['isolated_points']} "
            f"({100 * p['isolated_share']:.2f} %) |"
        )
    for p in r.get("references", []):
        lines.append(
            f"| {p['pilot']} (reference, not a candidate) | {' x '.join(p['dimensions'])} | "
            f"{p['runs']} | {100 * p['share']:.2f} % | {p['isolated_points']} "
            f"({100 * p['isolated_share']:.2f} %) |"
        )
    lines += [
        "",
        f"Chosen (share in [{100 * lo:.0f} %, {100 * hi:.0f} %], fewest isolated flips): "
        f"{r['chosen'] or 'none'}.",
    ]
    return "\n".join(lines)


class _FirstOpenGate:
    """At a run's first step with the trigger's gate open: the ego's lateral position, the
    planner's ``psi_ref`` and trigger, and the lateral force of the field's terms there,
    rebuilt from the public field terms (ESPP-APF's: lane, both edges, target, the
    obstacles' adaptive Gaussians)."""

    def __init__(self, rs: Any) -> None:
        from espp_traffic.planning import PlannerConfig
        from espp_traffic.planning.apf import EdgeTerm, LaneTerm
        from espp_traffic.runner import make_world
        from espp_traffic.vehicle.params import vehicle_params

        sc = rs.scenario
        world = make_world(rs)
        try:
            road = world.road
        finally:
            world.close()
        self.cfg = PlannerConfig.from_overrides(
            sc.planner_params, mu=sc.mu, reaction_time_s=sc.reaction_time_s
        )
        apf = self.cfg.apf
        side = 0.5 * vehicle_params(sc.vehicle).width_m if apf.edge_field_at_body_side else 0.0
        self.lane = LaneTerm(road.dividers_m, apf.a_lane, apf.zeta_m)
        self.edges = (
            EdgeTerm(road.y_lower_m + side, +1, apf.eta, apf.edge_clamp_m),
            EdgeTerm(road.y_upper_m - side, -1, apf.eta, apf.edge_clamp_m),
        )
        self.centres = road.lane_centres_m
        self.y_target: float | None = None
        self.found: dict[str, Any] | None = None

    def update(self, step: Any) -> None:
        from espp_traffic.planning.apf import TargetTerm, obstacle_gaussians

        if self.y_target is None:
            self.y_target = min(self.centres, key=lambda c: abs(c - step.ego.y_m))
        rec = step.action.record if step.action is not None else None
        if self.found is not None or rec is None or not rec.gate_open:
            return
        x, y, v = step.ego.x_m, step.ego.y_m, step.ego.speed_mps
        apf = self.cfg.apf
        target = TargetTerm(x + apf.target_ahead_m, self.y_target, apf.target_gain)
        road_terms = [self.lane, *self.edges, target]
        obst_terms = [
            g for o in step.obstacles for g in obstacle_gaussians(o, apf, ego_speed_mps=v)
        ]
        road_fy = -sum(t.value_grad(x, y)[2] for t in road_terms)
        obst_fy = -sum(t.value_grad(x, y)[2] for t in obst_terms)
        self.found = {
            "t_s": step.t_s,
            "ego_y_m": y,
            "psi_ref_rad": rec.psi_ref_rad,
            "triggered": bool(rec.triggered),
            "lane_fy": -self.lane.value_grad(x, y)[2],
            "road_fy": road_fy,
            "obstacle_fy": obst_fy,
            "total_fy": road_fy + obst_fy,
        }

    def fields(self) -> dict[str, Any]:
        return {}


def explain_flips(
    grid_dir: Path, outcome: str = PILOT_OUTCOME, limit: int | None = None
) -> dict[str, Any]:
    """Rerun a dense grid's isolated flips and their neighbours (module docstring); with
    ``limit``, that many isolated flips evenly spaced in the grid's order."""
    from espp_traffic.batch.sampling import BatchRuns
    from espp_traffic.batch.spec import parse_spec
    from espp_traffic.runner import run_one

    spec = parse_spec(read_manifest(grid_dir)["spec"], f"{grid_dir}/manifest.json", recorded=True)
    runs = BatchRuns(spec)
    grid = read_runs(grid_dir)
    grid = grid[grid["status"] == "ok"].reset_index(drop=True)
    names = _grid_axes(grid_dir)
    truth = (grid["outcome"] == outcome).to_numpy()
    flags = _neighbour_majority(grid, names, truth)
    if flags is None:
        raise SystemExit(f"{grid_dir}: needs a full grid over 2 parameters ({names})")
    axes = [np.unique(grid[n].to_numpy(dtype=float)) for n in names]
    idx = np.column_stack(
        [
            np.searchsorted(a, grid[n].to_numpy(dtype=float))
            for a, n in zip(axes, names, strict=True)
        ]
    )
    where = {(int(a), int(b)): k for k, (a, b) in enumerate(idx)}
    chosen: set[int] = set()
    isolated = np.flatnonzero(flags)
    if limit is not None and limit < len(isolated):
        isolated = isolated[np.linspace(0, len(isolated) - 1, limit).round().astype(int)]
    flags = np.zeros_like(flags)
    flags[isolated] = True
    for k in isolated:
        a, b = idx[k]
        for da in (-1, 0, 1):
            for db in (-1, 0, 1):
                if (int(a) + da, int(b) + db) in where:
                    chosen.add(where[(int(a) + da, int(b) + db)])
    rows = []
    for k in sorted(chosen):
        stored = grid.iloc[k]
        _, rs = runs[runs.index_of(str(stored["run_id"]))]
        probe = _FirstOpenGate(rs)
        out = run_one(rs, observers=[probe])
        rows.append(
            {
                "run_id": str(stored["run_id"]),
                "isolated": bool(flags[k]),
                "cell": [int(i) for i in idx[k]],
                "outcome": out.result.outcome,
                "reproduced": out.result.outcome == stored["outcome"],
                "impact_speed_mps": out.result.impact_speed_mps,
                "collision_time_s": out.result.collision_time_s,
                "stop_clearance_m": out.result.stop_clearance_m,
                "time_limit_s": rs.scenario.time_limit_s,
                "gate": probe.found,
            }
        )
    return _flips_report(grid_dir, names, rows, outcome)


def _flips_report(
    grid_dir: Path, names: list[str], rows: list[dict[str, Any]], outcome: str
) -> dict[str, Any]:
    gated = [r for r in rows if r["gate"] is not None]
    fired = [r for r in gated if r["gate"]["triggered"]]
    held = [r for r in gated if not r["gate"]["triggered"]]
    cells = {tuple(r["cell"]): r for r in gated}
    # the lateral position gap between an isolated flip and its neighbours of the other verdict
    dy = []
    pairs_differ = 0
    for r in gated:
        if not r["isolated"]:
            continue
        a, b = r["cell"]
        for da in (-1, 0, 1):
            for db in (-1, 0, 1):
                o = cells.get((a + da, b + db))
                if (
                    o is not None
                    and o is not r
                    and (o["outcome"] == outcome) != (r["outcome"] == outcome)
                ):
                    dy.append(abs(o["gate"]["ego_y_m"] - r["gate"]["ego_y_m"]))
                    pairs_differ += o["gate"]["triggered"] != r["gate"]["triggered"]
    hits = [r for r in rows if r["outcome"] == outcome]
    clear = [
        float(r["stop_clearance_m"])
        for r in rows
        if r["outcome"] != outcome
        and r["stop_clearance_m"] is not None
        and not math.isnan(r["stop_clearance_m"])
    ]

    def q(values: list[float], f: Any) -> float | None:
        return float(f(values)) if values else None

    def fy(r: dict[str, Any], key: str = "total_fy") -> float:
        return float(r["gate"][key])

    return {
        "grid": grid_dir.name,
        "dimensions": [f"scenario.{n}" for n in names],
        "outcome": outcome,
        "reruns": len(rows),
        "isolated_reruns": sum(r["isolated"] for r in rows),
        "reproduced": sum(r["reproduced"] for r in rows),
        "with_open_gate": len(gated),
        "first_open_gate_s": [
            q([r["gate"]["t_s"] for r in gated], min),
            q([r["gate"]["t_s"] for r in gated], max),
        ],
        "fired_at_first_open_gate": len(fired),
        "fired_then_outcome": sum(r["outcome"] == outcome for r in fired),
        "held_at_first_open_gate": len(held),
        "held_then_outcome": sum(r["outcome"] == outcome for r in held),
        "fired_with_force_down": sum(fy(r) < 0.0 for r in fired),
        "held_with_force_up": sum(fy(r) >= 0.0 for r in held),
        "lane_fy_median_abs": q([abs(fy(r, "lane_fy")) for r in gated], np.median),
        "road_fy_median_abs": q([abs(fy(r, "road_fy")) for r in gated], np.median),
        "obstacle_fy_median_abs": q([abs(fy(r, "obstacle_fy")) for r in gated], np.median),
        "total_fy_median_abs": q([abs(fy(r)) for r in gated], np.median),
        "ego_y_range_m": [
            q([r["gate"]["ego_y_m"] for r in gated], min),
            q([r["gate"]["ego_y_m"] for r in gated], max),
        ],
        "flip_pairs": len(dy),
        "flip_pairs_trigger_differs": int(pairs_differ),
        "flip_neighbour_dy_median_m": q(dy, np.median),
        "flip_neighbour_dy_max_m": q(dy, max),
        "impact_speed_min_mps": q([float(r["impact_speed_mps"]) for r in hits], min),
        "collision_time_max_s": q([float(r["collision_time_s"]) for r in hits], max),
        "time_limit_s": rows[0]["time_limit_s"] if rows else None,
        "other_stop_clearance_min_m": q(clear, min),
        "runs": rows,
    }


def _flips_md(r: dict[str, Any]) -> str:
    def f(x: float | None, fmt: str) -> str:
        return "n/a" if x is None else format(x, fmt)

    ylo, yhi = r["ego_y_range_m"]
    tlo, thi = r["first_open_gate_s"]
    o = r["outcome"]
    dy = (
        f"{f(1e3 * r['flip_neighbour_dy_median_m'], '.2f')} / "
        f"{f(1e3 * r['flip_neighbour_dy_max_m'], '.2f')} mm"
        if r["flip_neighbour_dy_median_m"] is not None
        else "n/a"
    )
    return "\n".join(
        [
            f"| isolated flips of {r['grid']} ({' x '.join(r['dimensions'])}), rerun | |",
            "|---|---|",
            f"| reruns: isolated flips and their neighbours | {r['reruns']} "
            f"({r['isolated_reruns']} isolated); {r['reproduced']} reproduce the stored outcome |",
            f"| runs whose trigger gate opens; its first open step | {r['with_open_gate']}; "
            f"t = {f(tlo, '.2f')} to {f(thi, '.2f')} s (loop time) |",
            f"| trigger fired at the first open gate: runs, of them {o} | "
            f"{r['fired_at_first_open_gate']}, {r['fired_then_outcome']} |",
            f"| trigger held at the first open gate: runs, of them {o} | "
            f"{r['held_at_first_open_gate']}, {r['held_then_outcome']} |",
            f"| fired with the lateral force pointing down / held with it pointing up | "
            f"{r['fired_with_force_down']} of {r['fired_at_first_open_gate']} / "
            f"{r['held_with_force_up']} of {r['held_at_first_open_gate']} |",
            f"| lateral force there, median abs: lane field / all road terms / obstacle / total "
            f"| {f(r['lane_fy_median_abs'], '.4f')} / {f(r['road_fy_median_abs'], '.4f')} / "
            f"{f(r['obstacle_fy_median_abs'], '.4f')} / {f(r['total_fy_median_abs'], '.4f')} |",
            f"| ego's lateral position there | {f(ylo, '.4f')} to {f(yhi, '.4f')} m |",
            "| pairs of an isolated flip and a neighbour of the other verdict; of them, the "
            f"trigger's decision at the first open gate differs | {r['flip_pairs']}; "
            f"{r['flip_pairs_trigger_differs']} |",
            f"| the ego's lateral position gap in those pairs there: median / max | {dy} |",
            f"| verdict margins: slowest impact / latest collision (time limit) / smallest "
            f"stop clearance otherwise | {f(r['impact_speed_min_mps'], '.2f')} m/s / "
            f"{f(r['collision_time_max_s'], '.2f')} s ({f(r['time_limit_s'], 'g')} s) / "
            f"{f(r['other_stop_clearance_min_m'], '.2f')} m |",
        ]
    )


def compare_worst(search_dir: Path, batch_dir: Path) -> dict[str, Any]:
    spec, runs, rows = open_search(search_dir)
    assert spec.search is not None
    measure = spec.search.worst_case_measure
    report = json.loads((search_dir / "search.json").read_text())
    batch_spec = read_manifest(batch_dir)["spec"]
    batch = read_runs(batch_dir).sort_values("scenario_index")
    scored = [
        (v, k, str(r["run_id"]))
        for k, r in enumerate(batch.to_dict("records"))
        if (v := measure_value(r, measure)) is not None
    ]
    if not scored:
        raise SystemExit(f"{batch_dir}: no ok run")
    b_value, b_pos, b_id = min(scored)
    worst = report["worst"][0]
    s_pos = sorted(rows).index(worst["scenario_index"])
    return {
        "search": search_dir.name,
        "batch": batch_dir.name,
        "batch_sampling": batch_spec.get("sampling"),
        "measure": measure,
        "planner": runs.planner,
        "search_runs": report["runs"],
        "batch_runs": len(batch),
        "search_worst": worst["measure"],
        "search_worst_run": worst["run_id"],
        "search_worst_outcome": worst["outcome"],
        "search_worst_at_run": s_pos + 1,
        "batch_worst": b_value,
        "batch_worst_run": b_id,
        "batch_worst_at_run": b_pos + 1,
        "search_at_least_as_severe": worst["measure"] <= b_value,
        "best_after_round": report["best_after_round"],
        "search_worst_scenario": {d.key: worst[d.key] for d in runs.dims},
    }


def _boundary_md(r: dict[str, Any]) -> str:
    def pct(x: float) -> str:
        return f"{100 * x:.2f} %"

    lo, hi = r["misclassified_estimate_interval"]
    slo, shi = r["estimated_share_interval"]
    return "\n".join(
        [
            f"| {r['outcome']} boundary, {r['planner']}, {' x '.join(r['dimensions'])} | |",
            "|---|---|",
            f"| runs: search / dense grid | {r['search_runs']} / {r['grid_runs']} "
            f"({pct(r['runs_ratio'])}) |",
            f"| {r['outcome']} share of the box: grid | {pct(r['grid_share'])} |",
            f"| {r['outcome']} share: search's estimate [95 % interval] | "
            f"{pct(r['estimated_share'])} [{pct(slo)}, {pct(shi)}] "
            f"({'covers' if r['share_covered'] else 'misses'} the grid's) |",
            f"| misclassified share, measured on the grid | {pct(r['misclassified_measured'])} "
            f"({r['misclassified_points']} of {r['grid_runs']} points; binomial s.e. "
            f"{pct(r['misclassified_se'])}) |",
            f"| target | at most {pct(r['misclassified_target'])}: "
            f"{'met' if r['target_met'] else 'not met'} |",
            f"| misclassified share, the search's own estimate [95 % interval] | "
            f"{pct(r['misclassified_estimate'])} [{pct(lo)}, {pct(hi)}] "
            f"({'covers' if r['estimate_covers_measured'] else 'does not cover'} the measured) |",
            f"| misclassified share, leave-one-out on the search's uniform initial design "
            f"[95 % Wilson interval] | {pct(r['initial_design_loo_share'])} "
            f"({r['initial_design_loo_wrong']} of {r['initial_design_runs']}) "
            f"[{pct(r['initial_design_loo_interval'][0])}, "
            f"{pct(r['initial_design_loo_interval'][1])}] |",
        ]
        + (
            [
                f"| grid points whose outcome is not that of most of their 8 neighbours | "
                f"{r['grid_isolated_points']} ({pct(r['grid_isolated_points'] / r['grid_runs'])}); "
                f"{r['misclassified_isolated']} of the {r['misclassified_points']} misclassified |"
            ]
            if r.get("grid_isolated_points") is not None
            else []
        )
    )


def _worst_md(r: dict[str, Any]) -> str:
    rounds = ", ".join(
        f"{b['runs']}: {b['best']:.3f}" for b in r["best_after_round"] if b["best"] is not None
    )
    return "\n".join(
        [
            f"| worst {r['measure']}, {r['planner']} (lower is worse) | search (TPE) | "
            f"Latin hypercube |",
            "|---|---|---|",
            f"| runs | {r['search_runs']} | {r['batch_runs']} |",
            f"| worst found | {r['search_worst']:.4f} ({r['search_worst_run']}, "
            f"{r['search_worst_outcome']}) | {r['batch_worst']:.4f} ({r['batch_worst_run']}) |",
            f"| found at run | {r['search_worst_at_run']} | {r['batch_worst_at_run']} |",
            f"| search at least as severe | {'yes' if r['search_at_least_as_severe'] else 'no'} "
            "| |",
            "",
            f"The search's best after each round (runs: best): {rounds}.",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    b = sub.add_parser("boundary")
    b.add_argument("--search", required=True, type=Path)
    b.add_argument("--grid", required=True, type=Path)
    b.add_argument("--json", type=Path)
    w = sub.add_parser("worst")
    w.add_argument("--search", required=True, type=Path)
    w.add_argument("--batch", required=True, type=Path)
    w.add_argument("--json", type=Path)
    pl = sub.add_parser("pilot")
    pl.add_argument("--grid", required=True, type=Path, nargs="+")
    pl.add_argument("--reference", type=Path, nargs="*", default=[])
    pl.add_argument("--json", type=Path)
    fl = sub.add_parser("flips")
    fl.add_argument("--grid", required=True, type=Path)
    fl.add_argument("--limit", type=int, help="rerun this many isolated flips, evenly spaced")
    fl.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    if args.what == "boundary":
        result = compare_boundary(args.search, args.grid)
        text = _boundary_md(result)
    elif args.what == "pilot":
        result = choose_pilot([pilot_summary(g) for g in args.grid])
        result["references"] = [pilot_summary(g) for g in args.reference]
        text = _pilot_md(result)
    elif args.what == "flips":
        result = explain_flips(args.grid, limit=args.limit)
        text = _flips_md(result)
    else:
        result = compare_worst(args.search, args.batch)
        text = _worst_md(result)
    sys.stdout.write(text + "\n")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
