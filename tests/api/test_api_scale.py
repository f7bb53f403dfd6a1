"""Large and growing results through a real uvicorn server: cursor pages of ``/runs`` while
rows are appended, the errors of a bad cursor or limit, a running job's counts against a
recount of its file, and a 200,000-row folder opened through the same routes.

The job is made in the store by the test and claimed (``running``) as a job runner would;
the server's runner looks for queued jobs every 60 s only, so it never touches it, and the
test appends the rows itself, as the batch layer would.
"""

from __future__ import annotations

import base64
import csv
import json
import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from api_server import Server
from api_synthetic import append_text, open_folder, running_job, template_lines

from api.store import JobStore
from espp_traffic.batch import write_statistics
from espp_traffic.batch.sink import (
    COMPARISON_CSV,
    RUNS_CSV,
    SUMMARY_CSV,
    read_runs,
    write_atomic,
)

pytestmark = pytest.mark.service

GROWING = {  # 3 planners x 25 speeds x 40 friction values = 3,000 runs
    "name": "growing",
    "planners": ["cpf_cs", "espp_apf", "apf_fb"],
    "scenario": {
        "ego_speed_mps": [20.0 + 0.5 * k for k in range(25)],
        "mu": [0.5 + 0.0125 * k for k in range(40)],
    },
    "traces": "none",
}
LARGE = {  # 2 planners x 100,000 sampled scenarios = 200,000 runs
    "name": "large",
    "planners": ["cpf_cs", "espp_apf"],
    "sampling": {"method": "random", "n": 100_000},
    "scenario": {"ego_speed_mps": {"dist": "uniform", "low": 20.0, "high": 35.0}},
    "traces": "none",
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("scale") / "data", workers=1, ESPP_POLL_INTERVAL_S="60")
    s.start()
    yield s
    s.kill()


def _job(server: Server, raw: dict[str, Any]) -> tuple[str, Path, Any]:
    store = JobStore(server.data_dir / "jobs.sqlite")
    try:
        job = running_job(store, raw)
    finally:
        store.close()
    out = server.data_dir / "jobs" / job.id
    return job.id, out, open_folder(out, raw)


def _recount(out: Path) -> tuple[int, int]:
    """(rows, rows not ok) of runs.csv by the csv module: the first row of a run id."""
    seen: set[str] = set()
    failed = 0
    with (out / RUNS_CSV).open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["run_id"] not in seen:
                seen.add(row["run_id"])
                failed += row["status"] != "ok"
    return len(seen), failed


def _served(out: Path) -> list[dict[str, Any]]:
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
        for r in read_runs(out).to_dict(orient="records")
    ]


def test_pages_list_every_row_once_in_order_while_rows_are_appended(server: Server) -> None:
    job_id, out, runs = _job(server, GROWING)
    n = len(runs)
    assert n == 3000
    append_text(out, template_lines(runs, 0, 1000))
    written = 1000
    seen: list[str] = []
    items: list[dict[str, Any]] = []
    cursor = None
    with server.client() as c:
        for _ in range(100):
            params: dict[str, Any] = {"limit": 250}
            if cursor:
                params["cursor"] = cursor
            r = c.get(f"/v1/jobs/{job_id}/runs", params=params)
            assert r.status_code == 200, r.text
            page = r.json()
            assert page["limit"] == 250 and len(page["items"]) <= 250
            assert page["next_cursor"]  # a running job: more rows may come
            assert page["next"] == f"/v1/jobs/{job_id}/runs?limit=250&cursor={page['next_cursor']}"
            items += page["items"]
            cursor = page["next_cursor"]
            if written < n:  # rows arrive between two pages
                append_text(out, template_lines(runs, written, min(n, written + 317)))
                written = min(n, written + 317)
            elif not page["items"]:
                break
            # the status of the running job: the counts of its file as it is now
            progress = c.get(f"/v1/jobs/{job_id}").json()["progress"]
            assert (progress["done"], progress["failed"]) == _recount(out)
        seen = [row["run_id"] for row in items]
        assert seen == [rs.run_id for _, rs in runs]  # every row once, in file order
        assert items == _served(out)  # typed as the unpaged answer types them
        assert c.get(f"/v1/jobs/{job_id}/runs").json() == items  # the unpaged answer still
        # CSV pages: the header, then the page's records as written; Link to the next
        body, link, pages = b"", f"/v1/jobs/{job_id}/runs?limit=999&format=csv", 0
        while link:
            r = c.get(link)
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
            header, _, records = r.content.partition(b"\n")
            body = body or header + b"\n"
            if not records:
                break
            body += records
            pages += 1
            assert r.headers["link"].endswith('>; rel="next"') and r.headers["x-next-cursor"]
            link = r.headers["link"][1 : r.headers["link"].index(">")]
        assert pages == 4 and body == (out / RUNS_CSV).read_bytes()
        # the running summary and comparison: the batch layer's own, from the whole file
        check = server.data_dir.parent / "check"
        shutil.copytree(out, check)
        write_statistics(check)
        assert (
            c.get(f"/v1/jobs/{job_id}/summary?format=csv").content
            == (check / SUMMARY_CSV).read_bytes()
        )
        assert (
            c.get(f"/v1/jobs/{job_id}/comparison?format=csv").content
            == (check / COMPARISON_CSV).read_bytes()
        )


def _detail(r: httpx.Response) -> Any:
    return r.json()["detail"]


def test_bad_cursors_and_limits_name_the_field(server: Server) -> None:
    job_id, out, runs = _job(server, GROWING)
    other_id, _, other_runs = _job(server, GROWING)
    append_text(out, template_lines(runs, 0, 20))
    with server.client() as c:
        first = c.get(f"/v1/jobs/{job_id}/runs", params={"limit": 5}).json()
        cursor = first["next_cursor"]
        for limit in (0, 10_001, "x"):
            r = c.get(f"/v1/jobs/{job_id}/runs", params={"limit": limit})
            assert r.status_code == 422 and _detail(r)[0]["loc"] == ["query", "limit"], r.text
        forged = base64.urlsafe_b64encode(json.dumps({"v": 1, "j": job_id}).encode()).decode()
        for bad in ("garbage", forged, cursor[:-3]):
            r = c.get(f"/v1/jobs/{job_id}/runs", params={"cursor": bad})
            assert r.status_code == 422, r.text
            (issue,) = _detail(r)
            assert issue["loc"] == ["query", "cursor"] and issue["msg"].startswith("cursor: ")
        r = c.get(f"/v1/jobs/{other_id}/runs", params={"cursor": cursor})  # another job's
        assert r.status_code == 422 and "another job" in _detail(r)[0]["msg"]
        # a resume that rewrites runs.csv (a new file): the cursor is stale
        write_atomic(out / RUNS_CSV, (out / RUNS_CSV).read_bytes())
        r = c.get(f"/v1/jobs/{job_id}/runs", params={"cursor": cursor})
        assert r.status_code == 410 and _detail(r).startswith("cursor: ")
        again = c.get(f"/v1/jobs/{job_id}/runs", params={"limit": 5}).json()
        assert again["items"] == first["items"]
        assert len(other_runs) == 3000
        # a job without rows: an empty first page
        empty = c.get(f"/v1/jobs/{other_id}/runs", params={"limit": 5}).json()
        assert empty["items"] == [] and empty["next_cursor"]


def test_a_200000_row_folder_opens_through_the_same_routes(server: Server) -> None:
    job_id, out, runs = _job(server, LARGE)
    n = len(runs)
    assert n == 200_000
    for start in range(0, n, 50_000):
        append_text(out, template_lines(runs, start, start + 50_000))
    done, failed = _recount(out)
    assert done == n
    with server.client() as c:
        progress = c.get(f"/v1/jobs/{job_id}").json()["progress"]
        assert (progress["done"], progress["failed"], progress["total"]) == (n, failed, n)
        append_text(out, template_lines(runs, 0, 3))  # repeated run ids: not counted again
        assert c.get(f"/v1/jobs/{job_id}").json()["progress"]["done"] == n
        page = c.get(f"/v1/jobs/{job_id}/runs", params={"limit": 100}).json()
        assert [r["run_id"] for r in page["items"]] == [rs.run_id for _, rs in runs[:100]]
        nxt = c.get(f"/v1/jobs/{job_id}/runs", params={"cursor": page["next_cursor"]}).json()
        assert len(nxt["items"]) == 1000  # the default page with a cursor
        assert [r["run_id"] for r in nxt["items"]] == [rs.run_id for _, rs in runs[100:1100]]
        for unknown in ("s100000-cpf_cs", "s00001-nope", "zzz"):
            r = c.get(f"/v1/jobs/{job_id}/runs/{unknown}/trace")
            assert r.status_code == 404 and unknown in _detail(r), r.text


def _ended_job(server: Server, raw: dict[str, Any], n_rows: int) -> tuple[str, Path]:
    """A job with ``n_rows`` rows and its final statistics, ended ``succeeded`` in the store
    from this process (as a runner would end it)."""
    job_id, out, runs = _job(server, raw)
    append_text(out, template_lines(runs, 0, n_rows))
    write_statistics(out)
    store = JobStore(server.data_dir / "jobs.sqlite")
    try:
        store.update_progress(job_id, done=n_rows, failed=0)
        store.finish(job_id, "succeeded", runner="test")
    finally:
        store.close()
    return job_id, out


def test_an_ended_jobs_kept_answer_is_the_routed_one_and_follows_the_store(
    server: Server,
) -> None:
    job_id, out = _ended_job(server, GROWING, 3000)
    path = f"/v1/jobs/{job_id}"
    with server.client() as c:
        made = c.get(path)  # the route makes the answer and keeps it
        kept = [c.get(path) for _ in range(3)]  # sent from the kept bytes
        routed = c.get(path, params={"by": "route"})  # a query string: through the route
        assert made.status_code == routed.status_code == 200
        assert all(r.content == made.content == routed.content for r in kept)
        assert all(r.headers["content-type"] == "application/json" for r in [*kept, routed])
        state = made.json()
        assert state["status"] == "succeeded" and state["progress"]["done"] == 3000
        rows = list(csv.DictReader((out / SUMMARY_CSV).open(encoding="utf-8")))
        assert [(r["planner"], r["group"], r["bin"]) for r in rows] == [
            (r["planner"], r["group"], r["bin"]) for r in state["summary"]
        ]
        # the job's row changes under the server (another process writes it): seen at once
        store = JobStore(server.data_dir / "jobs.sqlite")
        try:
            store.update_progress(job_id, done=2999, failed=1)
        finally:
            store.close()
        after = c.get(path).json()
        assert after["status"] == "succeeded" and after["progress"]["failed"] == 1
        assert c.get(path).content == c.get(path, params={"by": "route"}).content


def test_the_kept_answer_asks_for_the_token_like_the_route(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    s = Server(
        tmp_path_factory.mktemp("token") / "data",
        workers=1,
        ESPP_POLL_INTERVAL_S="60",
        ESPP_API_TOKEN="tok-scale",
    ).start()
    try:
        job_id, _ = _ended_job(s, GROWING, 30)
        path = f"/v1/jobs/{job_id}"
        with s.client("tok-scale") as c, s.client() as anon, s.client("wrong") as bad:
            first, second = c.get(path), c.get(path)
            assert first.status_code == second.status_code == 200
            assert first.content == second.content
            r = anon.get(path)
            assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
            r = bad.get(path)
            assert r.status_code == 403 and _detail(r) == "the bearer token is not valid"
            raw = httpx.get(s.url + path, headers={"Authorization": "Basic tok-scale"})
            assert raw.status_code == 401
    finally:
        s.kill()
