"""Status-call latency of the job service while its workers are saturated.

Starts ``espp-traffic serve`` twice on a free loopback port, each time with
one job running on ``--workers 2`` (this machine's cores):

* *idle*: the job's runs only sleep (``bench_api:idle_run``), so the worker
  processes use no CPU: the same job state and the same call, unloaded;
* *busy*: the job's runs are real harness simulations
  (``espp_traffic.runner.run_one``), which keep both cores busy.

In each case 50 concurrent clients (one kept-alive connection each, opened
by one untimed call) send a bounded number of ``GET /v1/jobs/{id}`` calls,
back to back, then stop; the latency
of every call (client side, ``time.perf_counter``) gives the median and p99.
The load generator runs on the same machine, so its own scheduling is in the
numbers, and so is any other load on the machine (the 1-minute load average
before each window is recorded). Writes ``benchmarks/results/api.json`` and ``api.md``.

Usage: ``.venv/bin/python benchmarks/bench_api.py [--requests 2000] [--clients 50]``
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import platform
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
TARGET_P99_MS = 100.0


def idle_run(spec: Any, *, trace: bool = False) -> Any:
    """A run that sleeps one second and uses no CPU (worker processes stay idle)."""
    from espp_traffic.runner import RunOutput
    from espp_traffic.schema import RunResult, scenario_columns

    time.sleep(1.0)
    return RunOutput(RunResult(**scenario_columns(spec), end_reason="standstill"), None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Server:
    def __init__(self, data: Path, run_fn: str | None, **extra_env: str) -> None:
        self.port = _free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("ESPP_")}
        env.update(extra_env)
        env["PYTHONPATH"] = os.pathsep.join([str(REPO / "benchmarks"), str(REPO)])
        if run_fn:
            env["ESPP_RUN_FN"] = run_fn
        cmd = [sys.executable, "-m", "espp_traffic.cli", "serve", "--port", str(self.port)]
        cmd += ["--workers", "2", "--data", str(data)]
        self.log = (data.parent / f"{data.name}.log").open("wb")
        self.proc = subprocess.Popen(
            cmd,
            cwd=REPO,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.url = f"http://127.0.0.1:{self.port}"
        for _ in range(600):
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.1)
        raise RuntimeError("the server did not start")

    def stop(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)
        self.log.close()


class _Connection:
    """One kept-alive HTTP/1.1 connection; a deliberately light client.

    A full client library costs about as much CPU per call as the server does,
    and it would share the machine with the server; this one writes a fixed
    request and reads the status line, headers and ``Content-Length`` body.
    """

    def __init__(self, host: str, port: int, path: str) -> None:
        self.host, self.port = host, port
        self.request = f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode()

    async def open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)

    async def get(self) -> int:
        self.writer.write(self.request)
        head = await self.reader.readuntil(b"\r\n\r\n")
        match = _CONTENT_LENGTH.search(head)
        if match is None:
            raise RuntimeError(f"no Content-Length in {head!r}")
        await self.reader.readexactly(int(match.group(1)))
        return int(head.split(b" ", 2)[1])

    async def close(self) -> None:
        self.writer.close()
        with contextlib.suppress(OSError):
            await self.writer.wait_closed()


_CONTENT_LENGTH = re.compile(rb"(?i)\r\ncontent-length:\s*(\d+)")


async def _clients(url: str, path: str, n_clients: int, n_requests: int) -> list[float]:
    """``n_requests`` calls shared by ``n_clients`` concurrent clients; latencies in ms."""
    host, port = url.removeprefix("http://").split(":")
    per = [n_requests // n_clients + (i < n_requests % n_clients) for i in range(n_clients)]
    latencies: list[float] = []
    ready = asyncio.Event()

    async def one(count: int) -> None:
        conn = _Connection(host, int(port), path)
        await conn.open()
        if await conn.get() != 200:  # the first call opens the connection: not timed
            raise RuntimeError(f"GET {path} failed")
        await ready.wait()
        for _ in range(count):
            t0 = time.perf_counter()
            code = await conn.get()
            latencies.append((time.perf_counter() - t0) * 1e3)
            if code != 200:
                raise RuntimeError(f"GET {path}: HTTP {code}")
        await conn.close()

    tasks = [asyncio.create_task(one(k)) for k in per]
    await asyncio.sleep(1.0)  # every client connected and waiting
    ready.set()
    await asyncio.gather(*tasks)
    return latencies


def _stats(ms: list[float]) -> dict[str, float]:
    q = statistics.quantiles(ms, n=100, method="inclusive")
    return {
        "n": len(ms),
        "median_ms": round(statistics.median(ms), 3),
        "p90_ms": round(q[89], 3),
        "p99_ms": round(q[98], 3),
        "max_ms": round(max(ms), 3),
        "mean_ms": round(statistics.fmean(ms), 3),
    }


def measure(run_fn: str | None, n_clients: int, n_requests: int, data: Path) -> dict[str, Any]:
    server = _Server(data, run_fn)
    try:
        spec = {
            "name": "bench",
            "planners": ["cpf_cs", "apf_fb", "apf_no_lr", "espp_apf"],
            "scenario": {"backend": "harness", "ego_speed_mps": [float(v) for v in range(20, 36)]},
            "traces": "none",
        }
        with httpx.Client(base_url=server.url, timeout=30) as c:
            job = c.post("/v1/jobs", json=spec).json()
            path = f"/v1/jobs/{job['id']}"
            deadline = time.monotonic() + 120
            while c.get(path).json()["progress"]["done"] < 2:  # workers up and running
                if time.monotonic() > deadline:
                    raise RuntimeError("the job did not start")
                time.sleep(0.2)
            before = c.get(path).json()
            load_1min = os.getloadavg()[0]
            t0 = time.perf_counter()
            latencies = asyncio.run(_clients(server.url, path, n_clients, n_requests))
            wall = time.perf_counter() - t0
            after = c.get(path).json()
        if after["status"] != "running":
            raise RuntimeError("the job ended during the measurement: make it longer")
        out = _stats(latencies)
        out["window_s"] = round(wall, 3)
        out["requests_per_s"] = round(len(latencies) / wall, 1)
        out["runs_finished_in_window"] = after["progress"]["done"] - before["progress"]["done"]
        out["load_average_1min_before"] = round(load_1min, 2)
        return out
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--requests", type=int, default=2000)
    p.add_argument("--clients", type=int, default=50)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="espp-bench-api-") as tmp:
        idle = measure("bench_api:idle_run", args.clients, args.requests, Path(tmp) / "idle")
        busy = measure(None, args.clients, args.requests, Path(tmp) / "busy")
    result = {
        "benchmark": "GET /v1/jobs/{id} latency, 50 concurrent clients",
        "clients": args.clients,
        "requests": args.requests,
        "workers": 2,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "idle_workers": idle,
        "saturated_workers": busy,
        "ratio_median": round(busy["median_ms"] / idle["median_ms"], 2),
        "ratio_p99": round(busy["p99_ms"] / idle["p99_ms"], 2),
        "target_p99_ms": TARGET_P99_MS,
        "target_met": busy["p99_ms"] < TARGET_P99_MS,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "api.json").write_text(json.dumps(result, indent=2) + "\n")
    rows = [
        "| workers | calls | median ms | p90 ms | p99 ms | max ms | calls/s | runs done |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in (("idle", idle), ("saturated", busy)):
        rows.append(
            f"| {label} | {r['n']} | {r['median_ms']} | {r['p90_ms']} | {r['p99_ms']} | "
            f"{r['max_ms']} | {r['requests_per_s']} | {r['runs_finished_in_window']} |"
        )
    md = [
        "# Job service: status-call latency under load",
        "",
        f"`GET /v1/jobs/{{id}}` from {args.clients} concurrent clients, {args.requests} calls in",
        "all, on a running job; `--workers 2` on a 2-core machine. *idle*: the job's runs sleep;",
        "*saturated*: real harness simulations keep both cores busy. Client-side latency; the",
        "load generator shares the machine. Made by `benchmarks/bench_api.py`.",
        "",
        *rows,
        "",
        f"Ratio saturated/idle: median {result['ratio_median']}x, p99 {result['ratio_p99']}x.",
        f"Target p99 under {TARGET_P99_MS:g} ms with saturated workers: "
        f"{'met' if result['target_met'] else 'NOT met'}.",
        "",
    ]
    (RESULTS / "api.md").write_text("\n".join(md))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
