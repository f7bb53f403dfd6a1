"""A planner's compute cost (``espp-traffic bench``) for every built-in planner, one process.

For each planner, :func:`espp_traffic.bench.run_bench`: the planner step on the paper's
scene (median, p99, slope per extra vehicle in range), the closed loop in SUMO with
1500 veh/h/lane on ``paper`` and SUMO alone on the same network, traffic, seeds and step
(same process, one after the other). The load average at the start and the end of each
planner is recorded beside its figures (the machine may be shared).

Writes ``benchmarks/results/loop.json`` and ``loop.md``.
Run: ``.venv/bin/python benchmarks/bench_loop.py [--seeds K] [--repeats N] [--planners ...]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from espp_traffic.bench import run_bench

RESULTS = Path(__file__).resolve().parent / "results"
PLANNERS = ("cpf_cs", "apf_fb", "apf_no_lr", "espp_apf")
TARGETS = {"closed_loop_rtf": ">= 50 (aim 100)", "planner_step_p50_ms": "<= 0.2 (espp_apf)"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--traffic", type=float, default=1500.0)
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS))
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    reports = [
        run_bench(p, "paper", args.traffic, args.seeds, repeats=args.repeats).to_dict()
        for p in args.planners
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    doc = {"targets": TARGETS, "reports": reports}
    (args.out / "loop.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")

    def f(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    lines = [
        "# Closed loop, planner step and SUMO alone (`espp-traffic bench`)",
        "",
        f"`paper` network, {args.traffic:g} veh/h/lane, scripted cut-in, SUMO step 0.1 s, "
        f"{args.seeds} seeds; planner step over {args.repeats} runs of the 30 m/s scene. "
        "Made by `benchmarks/bench_loop.py`. Targets: closed loop >= 50x real time, "
        "planner step p50 <= 0.2 ms (espp_apf), <= 5 us per obstacle in range.",
        "",
        "| planner | step p50 ms | step p99 ms | us / obstacle | closed loop RTF | "
        "SUMO alone RTF | ratio | loop us / control step (wall, CPU) | "
        "load 1 min (start, end) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in reports:
        load = r["load_average"]
        lines.append(
            f"| {r['planner']} | {r['planner_step_p50_ms']:.3f} | "
            f"{r['planner_step_p99_ms']:.3f} | {r['per_obstacle_us']:.1f} | "
            f"{f(r['closed_loop_rtf'], '.1f')} | {f(r['sumo_only_rtf'], '.0f')} | "
            f"{f(r['ratio_sumo_only_to_closed_loop'], '.1f')} | "
            f"{f(r['closed_loop_us_per_step'], '.0f')}, "
            f"{f(r['closed_loop_cpu_us_per_step'], '.0f')} | "
            f"{load['start'][0] if load['start'] else '-'}, "
            f"{load['end'][0] if load['end'] else '-'} |"
        )
    versions = reports[0]["versions"] if reports else {}
    lines += [
        "",
        "The loop's time per 10 ms control step is the median over the seeds of its wall "
        "time and of this process's CPU time (`time.process_time`, SUMO included: libsumo "
        "runs in the process); on a shared machine the CPU time moves less with the load.",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".",
    ]
    (args.out / "loop.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
