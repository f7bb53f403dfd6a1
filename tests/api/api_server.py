"""A real ``espp-traffic serve`` in a subprocess on a free loopback port, and an SSE reader."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """``python -m espp_traffic.cli serve`` on 127.0.0.1, in its own process group."""

    def __init__(self, data_dir: Path, *, workers: int = 2, **env: str) -> None:
        self.data_dir = Path(data_dir)
        self.workers = workers
        self.env = {
            "ESPP_POLL_INTERVAL_S": "0.2",
            "ESPP_EVENTS_INTERVAL_S": "0.1",
            "ESPP_DRAIN_TIMEOUT_S": "30",
            **env,
        }
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0
        self.log_path = self.data_dir.parent / f"{self.data_dir.name}-server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 60.0) -> Server:
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("ESPP_")}
        env.update(self.env)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(HERE), str(REPO), env.get("PYTHONPATH", "")) if p
        )
        cmd = [
            sys.executable,
            "-m",
            "espp_traffic.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--workers",
            str(self.workers),
            "--data",
            str(self.data_dir),
        ]
        log = self.log_path.open("ab")
        self.proc = subprocess.Popen(
            cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()
        raise RuntimeError(f"the server did not come up in {timeout_s} s:\n{self.log()}")

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-4000:]

    def kill(self) -> None:
        """SIGKILL the server and every process it started (its process group)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)
        self.proc = None

    def terminate(self, timeout_s: float = 60.0) -> int:
        """SIGTERM the server alone; wait for it to exit; return its exit code."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise
        # the server exited; end any straggler of its group
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc = None
        return code

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, timeout=60.0, headers=headers)


def sse_events(
    client: httpx.Client, path: str, timeout_s: float = 90.0
) -> Iterator[dict[str, Any]]:
    """Parse a ``text/event-stream`` into ``{"event", "data", "id"}`` dicts until it ends."""
    deadline = time.monotonic() + timeout_s
    with client.stream("GET", path, timeout=timeout_s) as resp:
        resp.raise_for_status()
        assert resp.headers["content-type"].startswith("text/event-stream")
        event: dict[str, Any] = {}
        for line in resp.iter_lines():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{path}: no end after {timeout_s} s")
            if not line:
                if "data" in event:
                    event["data"] = json.loads(event["data"])
                    yield event
                event = {}
                continue
            if line.startswith(":"):
                continue
            field, _, value = line.partition(":")
            event[field] = value.lstrip(" ")


def wait_for(predicate: Any, timeout_s: float = 60.0, every_s: float = 0.1) -> Any:
    """Poll ``predicate()`` until it returns something truthy (bounded)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every_s)
    raise TimeoutError(f"condition not met in {timeout_s} s")
