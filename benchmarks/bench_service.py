"""Latency of ``GET /v1/jobs/{id}`` for an ended job, 50 concurrent clients.

Starts ``espp-traffic serve`` (a real uvicorn server) on a free loopback port with
``--workers 2``, submits one job whose runs return at once (``bench_service:instant_run``,
a row computed from the spec: 4 planners x 16 speeds x 3 friction values = 192 runs, so
``summary.csv`` has the size of a real study's), waits for it to end, then has 50
concurrent clients (one kept-alive connection each, opened by one untimed call) send a
bounded number of calls, back to back:

* ``job``: ``GET /v1/jobs/{id}``, the job with its summary rows: once made, the answer
  is sent from its kept bytes before routing (``api.main.EndedJobAnswers``);
* ``job_routed``: the same call with a query string (``?via=route``), which the kept
  answer leaves to the route: FastAPI's routing, dependencies and the route's own
  cache of the answer (what the call cost before ``EndedJobAnswers``), same run;
* ``summary_file``: ``GET /v1/jobs/{id}/summary``, the same rows parsed from
  ``summary.csv`` by pandas on every call: what the job call cost before the rows
  were kept, measured in the same run as the baseline;
* ``healthz``: ``GET /healthz``, the server's floor (no store, no file, a few bytes).

The whole is done twice, with uvicorn's two HTTP parsers (``ESPP_HTTP_PARSER``:
``httptools``, the default when installed, then ``h11``, pure Python; ``job`` and
``healthz`` only for h11). Then, with the server stopped, the app is opened in this
process on the same data dir and each of ``job``, ``job_routed`` and ``healthz`` is
called through ASGI directly (no socket, no HTTP parser): the app's own CPU time per
call, the part of the latency the service's code decides.

Client-side latency (``time.perf_counter``); the load generator shares the machine, and
the 1-minute load average before each window is recorded beside its figures. Target:
``job`` p99 <= 50 ms. Writes ``benchmarks/results/service.json`` and ``service.md``.

Usage: ``.venv/bin/python benchmarks/bench_service.py [--requests 2000] [--clients 50]``
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import sys
import tempfile
import time
import zlib
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_api import _clients, _Server, _stats  # the same server and client

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
TARGET_P99_MS = 50.0
SPEC = {
    "name": "bench-service",
    "planners": ["cpf_cs", "apf_fb", "apf_no_lr", "espp_apf"],
    "scenario": {
        "backend": "harness",
        "ego_speed_mps": [float(v) for v in range(20, 36)],
        "mu": [0.5, 0.75, 1.0],
    },
    "traces": "none",
}


def instant_run(spec: Any, *, trace: bool = False) -> Any:
    """A row at once, from a hash of the spec (the service's cost, not a simulation's)."""
    from espp_traffic.runner import RunOutput
    from espp_traffic.schema import RunResult, scenario_columns

    sc = spec.scenario
    code = zlib.crc32(f"{spec.planner}:{spec.seed}:{sc.ego_speed_mps}:{sc.mu}".encode())
    collision = code % 3 == 0
    row = RunResult(
        **scenario_columns(spec),
        end_reason="collision" if collision else "standstill",
        collision=collision,
        impact_speed_mps=(code % 700) / 100.0 if collision else None,
        safe_stop=not collision,
        time_to_stop_s=sc.reaction_time_s + sc.ego_speed_mps / (sc.mu * 9.81),
        stop_y_m=-1.0 - (code % 100) / 100.0,
        min_distance_m=(code % 1000) / 100.0,
        sim_time_s=5.0 + (code % 300) / 100.0,
    )
    return RunOutput(row, None)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (all its threads) so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_for_end(c: httpx.Client, path: str) -> int:
    deadline = time.monotonic() + 300
    while (state := c.get(path).json())["status"] not in ("succeeded", "failed"):
        if time.monotonic() > deadline:
            raise RuntimeError("the job did not end")
        time.sleep(0.3)
    if state["status"] != "succeeded" or not state["summary"]:
        raise RuntimeError(f"the job ended {state['status']} without a summary")
    return len(state["summary"])


def measure(
    n_clients: int, n_requests: int, data: Path, parser: str, labels: tuple[str, ...]
) -> dict[str, Any]:
    """The cases ``labels`` against a server using HTTP parser ``parser``."""
    server = _Server(data, "bench_service:instant_run", ESPP_HTTP_PARSER=parser)
    try:
        with httpx.Client(base_url=server.url, timeout=60) as c:
            job = c.post("/v1/jobs", json=SPEC).json()
            path = f"/v1/jobs/{job['id']}"
            out: dict[str, Any] = {"job_id": job["id"], "summary_rows": _wait_for_end(c, path)}
            c.get(path)  # the route makes the answer and keeps it
            targets = {
                "job": path,
                "job_routed": f"{path}?via=route",
                "summary_file": f"{path}/summary",
                "healthz": "/healthz",
            }
            for label in labels:
                time.sleep(2.0)  # let the load average settle a little
                load_1min = os.getloadavg()[0]
                cpu0, own0 = _cpu_s(server.proc.pid), time.process_time()
                t0 = time.perf_counter()
                latencies = asyncio.run(_clients(server.url, targets[label], n_clients, n_requests))
                wall = time.perf_counter() - t0
                cpu, own = _cpu_s(server.proc.pid) - cpu0, time.process_time() - own0
                r = _stats(latencies)
                # the server process's CPU per call (the 50 first calls opening the
                # connections included): not blurred by the load of other processes
                calls = len(latencies) + n_clients
                r["server_cpu_us_per_call"] = round(cpu / calls * 1e6, 1)
                r["client_cpu_us_per_call"] = round(own / calls * 1e6, 1)  # the load generator
                r["window_s"] = round(wall, 3)
                r["requests_per_s"] = round(len(latencies) / wall, 1)
                r["load_average_1min_before"] = round(load_1min, 2)
                out[label] = r
            kept, routed = c.get(path), c.get(targets["job_routed"])
            assert kept.content == routed.content  # the kept answer is the route's
            assert kept.json()["summary"] == c.get(f"{path}/summary").json()
        return out
    finally:
        server.stop()


def asgi_cost(data: Path, job_id: str, n_calls: int) -> dict[str, float]:
    """Microseconds of this process's CPU per call of the app through ASGI (no socket)."""
    from api.core.config import Settings
    from api.main import create_app

    app = create_app(Settings(data_dir=data, poll_interval_s=60.0))
    path = f"/v1/jobs/{job_id}"

    async def call(target: str, query: bytes) -> int:
        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "GET",
            "scheme": "http",
            "path": target,
            "raw_path": target.encode(),
            "query_string": query,
            "root_path": "",
            "headers": [(b"host", b"127.0.0.1")],
            "client": ("127.0.0.1", 1),
            "server": ("127.0.0.1", 80),
        }
        sent: list[dict[str, Any]] = []

        async def receive() -> dict[str, Any]:
            return {"type": "http.request", "body": b"", "more_body": False}

        async def send(message: Any) -> None:
            sent.append(message)

        await app(scope, receive, send)
        return int(sent[0]["status"])

    async def run() -> dict[str, float]:
        out = {}
        async with app.router.lifespan_context(app):
            for label, target, query in (
                ("job", path, b""),
                ("job_routed", path, b"via=route"),
                ("healthz", "/healthz", b""),
            ):
                for _ in range(50):  # warm: the answer made and kept
                    if await call(target, query) != 200:
                        raise RuntimeError(f"GET {target}?{query.decode()} failed")
                t0 = time.process_time()
                for _ in range(n_calls):
                    await call(target, query)
                out[label] = round((time.process_time() - t0) / n_calls * 1e6, 1)
        return out

    return asyncio.run(run())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--requests", type=int, default=2000)
    p.add_argument("--clients", type=int, default=50)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="espp-bench-service-") as tmp:
        fast = measure(
            args.clients,
            args.requests,
            Path(tmp) / "data",
            "httptools",
            ("job", "job_routed", "summary_file", "healthz"),
        )
        slow = measure(
            args.clients, args.requests, Path(tmp) / "data-h11", "h11", ("job", "healthz")
        )
        asgi = asgi_cost(Path(tmp) / "data", fast["job_id"], 2000)
    job, base, floor = fast["job"], fast["summary_file"], fast["healthz"]
    result = {
        "benchmark": "GET /v1/jobs/{id} of an ended job, concurrent clients",
        "clients": args.clients,
        "requests": args.requests,
        "workers": 2,
        "summary_rows": fast["summary_rows"],
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "http_parser": "httptools",
        "job": job,
        "job_routed": fast["job_routed"],
        "summary_file": base,
        "healthz": floor,
        "h11": {"job": slow["job"], "healthz": slow["healthz"]},
        "asgi_cpu_us_per_call": asgi,
        "ratio_median_file_to_job": round(base["median_ms"] / job["median_ms"], 2),
        "ratio_p99_job_to_healthz": round(job["p99_ms"] / floor["p99_ms"], 2),
        "target_p99_ms": TARGET_P99_MS,
        "target_met": job["p99_ms"] <= TARGET_P99_MS,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "service.json").write_text(json.dumps(result, indent=2) + "\n")
    rows = [
        "| parser | call | calls | median ms | p90 ms | p99 ms | max ms | calls/s "
        "| server CPU us/call | client CPU us/call | load 1 min before |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for parser, label, r in (
        ("httptools", "`GET /v1/jobs/{id}` (kept bytes)", job),
        ("httptools", "`GET /v1/jobs/{id}?via=route` (routed)", fast["job_routed"]),
        ("httptools", "`GET .../summary` (file parsed)", base),
        ("httptools", "`GET /healthz` (floor)", floor),
        ("h11", "`GET /v1/jobs/{id}` (kept bytes)", slow["job"]),
        ("h11", "`GET /healthz` (floor)", slow["healthz"]),
    ):
        rows.append(
            f"| {parser} | {label} | {r['n']} | {r['median_ms']} | {r['p90_ms']} | {r['p99_ms']} | "
            f"{r['max_ms']} | {r['requests_per_s']} | {r['server_cpu_us_per_call']} | "
            f"{r['client_cpu_us_per_call']} | {r['load_average_1min_before']} |"
        )
    md = [
        "# Job service: an ended job's status call",
        "",
        f"{args.clients} concurrent clients, {args.requests} calls per case, on a job that has",
        f"ended ({fast['summary_rows']} summary rows); `--workers 2` on a "
        f"{os.cpu_count()}-core machine; client-side latency, the load generator shares the",
        "machine. The routed call is the same answer through FastAPI's routing and",
        "dependencies; the summary call parses `summary.csv` with pandas on every call (what",
        "the job call did before the rows were kept): same-run baselines. Made by",
        "`benchmarks/bench_service.py`.",
        "",
        *rows,
        "",
        "The app's own CPU time per call, through ASGI in one process (no socket, no HTTP",
        "parser; 2000 calls each, same run):",
        "",
        "| call | us per call |",
        "|---|---|",
        f"| `GET /v1/jobs/{{id}}` (kept bytes) | {asgi['job']} |",
        f"| `GET /v1/jobs/{{id}}?via=route` (routed) | {asgi['job_routed']} |",
        f"| `GET /healthz` | {asgi['healthz']} |",
        "",
        f"Server CPU per kept-bytes call: {job['server_cpu_us_per_call']} us, so a round of "
        f"{args.clients} calls takes {args.clients * job['server_cpu_us_per_call'] / 1e3:.1f} ms "
        f"of one core; the load generator spends {job['client_cpu_us_per_call']} us per call "
        f"on the same cores; 1-minute load average {job['load_average_1min_before']} on "
        f"{os.cpu_count()} cores.",
        "",
        f"Median, file parsed / kept bytes: {result['ratio_median_file_to_job']}x; "
        f"p99, job / healthz: {result['ratio_p99_job_to_healthz']}x.",
        f"Target `GET /v1/jobs/{{id}}` p99 <= {TARGET_P99_MS:g} ms: "
        f"{'met' if result['target_met'] else 'NOT met'} (p99 {job['p99_ms']} ms, "
        f"`/healthz` p99 {floor['p99_ms']} ms in the same run).",
        "",
    ]
    (RESULTS / "service.md").write_text("\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
