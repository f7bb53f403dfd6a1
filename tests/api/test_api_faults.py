"""The service under real faults: a full data dir, a second server on the same data,
file paths in requests, a network SUMO refuses, a read-only data dir.

Nothing already computed is lost in any of them: every run with a row keeps it,
and a resumed job ends with one row per run.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from api_server import REPO, Server, free_port, sse_events, wait_for
from fault_fs import fill, small_tmpfs

from api.store import JobStore
from espp_traffic.batch import expand, parse_spec
from espp_traffic.sim.network import NETS_DIR, NETWORK_NAMES

pytestmark = pytest.mark.service


def small_spec(name: str, speeds: list[float], **scenario: Any) -> dict:
    return {
        "name": name,
        "planners": ["cpf_cs", "espp_apf"],
        "scenario": {"backend": "harness", "ego_speed_mps": speeds, **scenario},
        "traces": "none",
    }


def run_ids(spec: dict) -> set[str]:
    return {rs.run_id for _, rs in expand(parse_spec(spec))}


def complete_lines(path: Path) -> list[bytes]:
    data = path.read_bytes()
    return data[: data.rfind(b"\n") + 1].splitlines(keepends=True)


def follow_end(client: Any, job_id: str, timeout_s: float = 120.0) -> dict:
    events = list(sse_events(client, f"/v1/jobs/{job_id}/events", timeout_s))
    assert events[-1]["event"] == "end"
    return events[-1]["data"]


def serve_cmd(data: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "espp_traffic.cli",
        "serve",
        "--port",
        str(free_port()),
        "--data",
        str(data),
    ]


# ----------------------------------------------------------------------------- full disk


def test_a_full_data_dir_fails_the_job_with_its_cause_and_the_runner_goes_on(
    tmp_path: Path,
) -> None:
    with small_tmpfs(tmp_path / "mnt", 24 * 1024) as mnt:
        server = Server(
            mnt / "data", workers=1, ESPP_RUN_FN="api_fakes:slow_run", ESPP_TEST_RUN_S="0.2"
        ).start()
        try:
            spec = small_spec("full", [float(v) for v in range(20, 35)])  # 30 runs
            runs_csv = mnt / "data" / "jobs"
            with server.client() as c:
                job = c.post("/v1/jobs", json=spec).json()
                runs_csv = runs_csv / job["id"] / "runs.csv"
                wait_for(lambda: c.get(f"/v1/jobs/{job['id']}").json()["progress"]["done"] >= 3)
                filler = fill(mnt)
                ready = wait_for(
                    lambda: (r := c.get("/readyz")).status_code == 503 and r.json(), 60
                )
                assert ready["condition"].startswith("disk full: ")
                assert str(mnt / "data") in ready["condition"]
                kept = complete_lines(runs_csv)
                # a submission while full is accepted or refused with the cause, never a 500
                second = c.post("/v1/jobs", json=small_spec("second", [20.0]))
                assert second.status_code in (202, 503), second.text
                if second.status_code == 503:
                    assert "disk full" in second.json()["detail"]

                filler.unlink()  # space again: ready again, the queue is served
                wait_for(lambda: c.get("/readyz").status_code == 200, 60)
                failed = wait_for(
                    lambda: (
                        (j := c.get(f"/v1/jobs/{job['id']}").json())["status"] == "failed" and j
                    ),
                    60,
                )
                assert failed["error"].startswith("disk full: "), failed["error"]
                assert str(runs_csv.parent) in failed["error"]
                if second.status_code == 202:
                    assert follow_end(c, second.json()["id"])["status"] == "succeeded"

                # resumed through the API from the rows it kept
                resumed = c.post(f"/v1/jobs/{job['id']}/resume")
                assert resumed.status_code == 202 and resumed.json()["status"] == "queued"
                end = follow_end(c, job["id"])
                assert end["status"] == "succeeded" and end["error"] is None
                ids = [r["run_id"] for r in c.get(f"/v1/jobs/{job['id']}/runs").json()]
                assert len(ids) == len(set(ids)) and set(ids) == run_ids(spec)
                assert complete_lines(runs_csv)[: len(kept)] == kept  # nothing lost
                again = c.post(f"/v1/jobs/{job['id']}/resume")
                assert again.status_code == 409 and "succeeded" in again.json()["detail"]
        finally:
            server.kill()


# ----------------------------------------------------------------------------- two servers


def test_a_second_server_on_the_same_data_dir_refuses_naming_the_holder(tmp_path: Path) -> None:
    data = tmp_path / "data"
    first = Server(data, workers=1, ESPP_RUN_FN="api_fakes:slow_run", ESPP_TEST_RUN_S="0.2")
    first.start()
    try:
        assert first.proc is not None
        spec = small_spec("once", [float(v) for v in range(20, 30)])  # 20 runs
        with first.client() as c:
            job = c.post("/v1/jobs", json=spec).json()
            wait_for(lambda: c.get(f"/v1/jobs/{job['id']}").json()["status"] == "running")
            second = subprocess.run(
                serve_cmd(data), cwd=REPO, capture_output=True, text=True, timeout=120
            )
            assert second.returncode == 4, second.stderr
            lines = [ln for ln in second.stderr.splitlines() if "error:" in ln]
            assert len(lines) == 1, second.stderr
            assert f"is in use by another server (PID {first.proc.pid}" in lines[0]
            assert str(data) in lines[0]
            end = follow_end(c, job["id"])
            assert end["status"] == "succeeded"
            assert end["progress"]["done"] == end["progress"]["total"] == 20
            ids = [r["run_id"] for r in c.get(f"/v1/jobs/{job['id']}/runs").json()]
            assert len(ids) == 20 and set(ids) == run_ids(spec)
    finally:
        first.kill()
    # the lock ends with its process: the next server starts and finds the job done
    again = Server(data, workers=1).start()
    try:
        with again.client() as c:
            assert c.get(f"/v1/jobs/{job['id']}").json()["status"] == "succeeded"
    finally:
        again.kill()


def test_concurrent_claims_never_give_one_job_twice(tmp_path: Path) -> None:
    db = tmp_path / "jobs.sqlite"
    first = JobStore(db)
    for i in range(40):
        first.create(name=f"j{i}", spec={}, spec_hash=str(i), runs_total=1)
    claimed: list[list[str]] = [[] for _ in range(4)]

    def claim(k: int) -> None:
        store = JobStore(db)  # its own connections, as another process would have
        while (job := store.claim_next(f"runner-{k}")) is not None:
            assert job.runner == f"runner-{k}"
            claimed[k].append(job.id)
        store.close()

    threads = [threading.Thread(target=claim, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    every = [i for ids in claimed for i in ids]
    assert len(every) == len(set(every)) == 40


# ----------------------------------------------------------------------------- networks


@pytest.fixture(scope="module")
def net_server(tmp_path_factory: pytest.TempPathFactory) -> Any:
    base = tmp_path_factory.mktemp("nets")
    nets = base / "networks"
    nets.mkdir()
    # the shipped network without its start junction: SUMO refuses it at load
    text = (NETS_DIR / "paper.net.xml").read_text()
    (nets / "broken.net.xml").write_text(
        "\n".join(ln for ln in text.splitlines() if '<junction id="start"' not in ln)
    )
    server = Server(base / "data", workers=1, ESPP_NETWORK_DIR=str(nets)).start()
    yield server
    server.kill()


@pytest.mark.parametrize(
    ("network", "loc"),
    [
        ("/etc/hostname", ["body", "scenario", "network"]),
        (str(NETS_DIR / "paper.net.xml"), ["body", "scenario", "network"]),
        (["paper", "../sumo_nets/paper.net.xml"], ["body", "scenario", "network", 1]),
        (
            {"dist": "choice", "values": ["freeway3", "/tmp/x.net.xml"]},
            ["body", "scenario", "network", "values", 1],
        ),
    ],
)
def test_a_path_in_a_request_is_a_422_naming_the_field(
    net_server: Server, network: Any, loc: list
) -> None:
    spec = small_spec("path", [20.0], network=network)
    spec["scenario"]["backend"] = "sumo"
    if isinstance(network, dict):  # a distribution: drawn by random sampling
        spec["sampling"] = {"method": "random", "n": 2}
        del spec["scenario"]["ego_speed_mps"]
    with net_server.client() as c:
        r = c.post("/v1/jobs", json=spec)
        assert r.status_code == 422, r.text
        (err,) = r.json()["detail"]
        assert err["loc"] == loc
        assert "never a file" in err["msg"]
        assert all(name in err["msg"] for name in (*NETWORK_NAMES, "broken"))
        assert c.get("/v1/jobs").json()["total"] == 0 or all(
            j["name"] != "path" for j in c.get("/v1/jobs").json()["items"]
        )


def test_a_network_of_network_dir_runs_and_sumos_refusal_is_in_the_row(
    net_server: Server,
) -> None:
    spec = small_spec("broken", [20.0], network="broken")
    spec["planners"] = ["espp_apf"]
    spec["scenario"]["backend"] = "sumo"
    with net_server.client() as c:
        r = c.post("/v1/jobs", json=spec)
        assert r.status_code == 202, r.text
        end = follow_end(c, r.json()["id"], 180)
        # its only run failed, so the job did (a job with some good runs succeeds)
        assert end["status"] == "failed" and end["progress"]["failed"] == 1
        (row,) = c.get(f"/v1/jobs/{r.json()['id']}/runs").json()
        assert row["status"] == "error"
        assert "SUMO failed to start" in row["error"]
        assert "Unknown from-node 'start' for edge 'road'" in row["error"]


# ----------------------------------------------------------------------------- read-only


def test_a_read_only_data_dir_is_named_as_such_at_start(tmp_path: Path) -> None:
    with small_tmpfs(tmp_path / "mnt", 1024) as mnt:
        (mnt / "data").mkdir()
        remount = subprocess.run(
            ["mount", "-o", "remount,ro", str(mnt)], capture_output=True, text=True
        )
        if remount.returncode != 0:
            pytest.fail(f"cannot remount the tmpfs read-only: {remount.stderr.strip()}")
        expected = {
            mnt / "data": f" ({mnt / 'data' / 'server.lock'})",  # there: its lock file
            mnt / "new": "",  # to be made: the data dir itself
        }
        for data, where in expected.items():
            done = subprocess.run(
                serve_cmd(data), cwd=REPO, capture_output=True, text=True, timeout=120
            )
            assert done.returncode == 5, done.stderr
            lines = [ln for ln in done.stderr.splitlines() if "error:" in ln]
            assert lines == [
                f"espp-traffic serve: error: data dir {data} is on a read-only file system{where}"
            ]
            assert "Traceback" not in done.stderr


def test_a_data_dir_without_write_permission_is_named_at_start(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    # immutable: not even root may create a file in it (EPERM)
    made = subprocess.run(["chattr", "+i", str(data)], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.fail(f"cannot make a folder immutable for the permission test: {made.stderr}")
    try:
        done = subprocess.run(
            serve_cmd(data), cwd=REPO, capture_output=True, text=True, timeout=120
        )
    finally:
        subprocess.run(["chattr", "-i", str(data)], check=False)
    assert done.returncode == 5, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if "error:" in ln]
    assert lines == [
        f"espp-traffic serve: error: data dir {data} cannot be written (permission denied) "
        f"({data / 'server.lock'})"
    ]
