"""The service's interfaces against real uvicorn servers: the documentation pages offline in
Chromium, the published spec schema, JSON and YAML bodies, the token before the body, the
status codes in the OpenAPI document, OPTIONS and Allow, the run index and the replay bound.
"""

from __future__ import annotations

import concurrent.futures
import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml
from api_server import Server
from selenium import webdriver
from selenium.common.exceptions import WebDriverException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.support.ui import WebDriverWait

from espp_traffic.batch.spec import SCENARIO_DOMAINS
from espp_traffic.planning import planner_names

pytestmark = pytest.mark.service

TOKEN = "tok-3n"
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")


def spec(name: str, speeds: list[float]) -> dict:
    return {
        "name": name,
        "planners": ["cpf_cs", "espp_apf"],
        "scenario": {"ego_speed_mps": speeds},
        "traces": "none",
    }


@pytest.fixture(scope="module")
def open_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """No token; fake runs of 0.5 s, so replays last long enough to fill their queue."""
    server = Server(
        tmp_path_factory.mktemp("open") / "data",
        workers=1,
        ESPP_RUN_FN="api_fakes:slow_run",
        ESPP_TEST_RUN_S="0.5",
        ESPP_MAX_QUEUED_TRACES="2",
        ESPP_TRACE_WORKERS="1",
    ).start()
    yield server
    server.kill()


@pytest.fixture(scope="module")
def token_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    server = Server(
        tmp_path_factory.mktemp("token") / "data",
        workers=1,
        ESPP_RUN_FN="api_fakes:quick_run",
        ESPP_API_TOKEN=TOKEN,
    ).start()
    yield server
    server.kill()


# ----------------------------------------------------------------------------- the docs pages


@pytest.fixture(scope="module")
def offline_browser() -> Iterator[Any]:
    """Headless Chromium that resolves no host name but 127.0.0.1: a CDN is unreachable."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        pytest.fail(f"{', '.join(missing)} missing: run scripts/install-browser.sh (as root)")
    profile = tempfile.mkdtemp(prefix="espp-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        "--window-size=1400,1000",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        f"--user-data-dir={profile}",
    ):
        opts.add_argument(flag)
    drv = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


def test_the_browser_is_offline(offline_browser: Any) -> None:
    """The CDN FastAPI's default pages load Swagger UI from does not resolve here."""
    with pytest.raises(WebDriverException, match="ERR_NAME_NOT_RESOLVED"):
        offline_browser.get("https://cdn.jsdelivr.net/npm/swagger-ui-dist@5/swagger-ui.css")


def test_swagger_ui_renders_offline(open_server: Server, offline_browser: Any) -> None:
    offline_browser.get(f"{open_server.url}/docs")
    ops = WebDriverWait(offline_browser, 30).until(
        lambda d: (
            d.execute_script(
                "return Array.from(document.querySelectorAll('.opblock-summary-path'))"
                ".map(e => e.textContent.trim())"
            )
            or None
        )
    )
    assert {"/v1/jobs", "/v1/jobs/{job_id}", "/v1/jobs/{job_id}/runs/{run_id}/trace"} <= {
        op.replace("\u200b", "") for op in ops
    }
    scripts = offline_browser.execute_script(
        "return Array.from(document.scripts).map(s => s.src).filter(s => s)"
    )
    assert scripts and all(s.startswith(open_server.url) for s in scripts), scripts


def test_redoc_renders_offline(open_server: Server, offline_browser: Any) -> None:
    offline_browser.get(f"{open_server.url}/redoc")
    text = WebDriverWait(offline_browser, 30).until(
        lambda d: (
            d.execute_script("return document.body.innerText")
            if "Submit a batch spec" in d.execute_script("return document.body.innerText")
            else None
        )
    )
    assert "espp-traffic job service" in text and "List jobs, newest first" in text


# ----------------------------------------------------------------------------- the schema


@pytest.fixture(scope="module")
def openapi(open_server: Server) -> dict:
    with open_server.client() as c:
        return c.get("/openapi.json").json()


def test_job_create_publishes_the_spec_schema(openapi: dict) -> None:
    schemas = openapi["components"]["schemas"]
    create = schemas["JobCreate"]
    assert create != {"properties": {}, "additionalProperties": True}
    assert {r["$ref"] for r in create["anyOf"]} == {
        "#/components/schemas/PresetRef",
        "#/components/schemas/BatchSpec",
    }
    batch = schemas["BatchSpec"]
    scenario = batch["properties"]["scenario"]
    assert set(scenario["properties"]) == set(SCENARIO_DOMAINS)
    assert scenario["properties"]["gap_m"]["x-unit"] == "m"
    assert batch["properties"]["planners"]["items"]["enum"] == planner_names()
    body = openapi["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]
    assert {"application/json", "application/yaml"} <= set(body)
    # the OpenAPI form validates what the loader validates
    resolver_doc = {**batch, "$defs": {k: v for k, v in schemas.items()}}
    text = json.dumps(resolver_doc).replace("#/components/schemas/", "#/$defs/")
    validator = jsonschema.Draft202012Validator(json.loads(text))
    assert validator.is_valid(spec("ok", [20.0]))
    assert not validator.is_valid(spec("far", [99.0]))


def test_status_codes_are_listed_where_they_occur(openapi: dict) -> None:
    paths = openapi["paths"]
    post = paths["/v1/jobs"]["post"]["responses"]
    assert {"400", "401", "403", "413", "415", "422", "429"} <= set(post)
    assert "ValidationErrors" in post["422"]["content"]["application/json"]["schema"]["$ref"]
    assert {"401", "403", "429"} <= set(
        paths["/v1/jobs/{job_id}/runs/{run_id}/trace"]["get"]["responses"]
    )
    assert {"401", "403", "413"} <= set(paths["/v1/jobs/{job_id}/cancel"]["post"]["responses"])
    for path, ops in paths.items():
        for method, op in ops.items():
            if path != "/healthz":
                assert {"401", "403"} <= set(op["responses"]), (method, path)


# ----------------------------------------------------------------------------- bodies, token


def test_yaml_body_is_the_same_job_as_json(open_server: Server) -> None:
    raw = spec("yaml", [21.0])
    with open_server.client() as c:
        as_yaml = c.post(
            "/v1/jobs",
            content=yaml.safe_dump(raw).encode(),
            headers={"Content-Type": "application/yaml", "Idempotency-Key": "y1"},
        )
        assert as_yaml.status_code == 202, as_yaml.text
        as_json = c.post("/v1/jobs", json=raw, headers={"Idempotency-Key": "y1"})
        assert as_json.status_code == 200 and as_json.json()["id"] == as_yaml.json()["id"]
        bad_yaml = c.post(
            "/v1/jobs", content=b"name: [unclosed", headers={"Content-Type": "application/yaml"}
        )
        assert bad_yaml.status_code == 400 and "not valid YAML" in bad_yaml.json()["detail"]
        bad_json = c.post(
            "/v1/jobs", content=b"{not json", headers={"Content-Type": "application/json"}
        )
        assert bad_json.status_code == 400 and "not valid JSON" in bad_json.json()["detail"]
        other = c.post("/v1/jobs", content=b"x", headers={"Content-Type": "text/plain"})
        assert other.status_code == 415


def test_422_names_the_field_like_the_command_line(open_server: Server) -> None:
    raw = spec("bad", [20.0, 99.0]) | {"planner_params": {"psi_max_rad": 0.3}, "outs": 1}
    with open_server.client() as c:
        r = c.post("/v1/jobs", json=raw)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert {(tuple(d["loc"]), d["msg"]) for d in detail} == {
        (("body", "scenario", "ego_speed_mps"), "99.0 is outside the allowed range [1, 45]"),
        (
            ("body", "planner_params", "psi_max_rad"),
            "ambiguous, psi_max_rad is a parameter of apf and mpc; "
            "write apf.psi_max_rad or mpc.psi_max_rad",
        ),
        (
            ("body", "outs"),
            "unknown field (allowed: name, planners, seed, sampling, scenario, "
            "planner_params, traces, time_limit_s, references, search, driver_params)",
        ),
    }
    assert "errors.pydantic.dev" not in r.text and "Value error" not in r.text


def test_the_token_is_checked_before_the_body(token_server: Server) -> None:
    with token_server.client() as anon, token_server.client("wrong") as bad:
        for content, media in (
            (b"{not json", "application/json"),
            (b"name: [unclosed", "application/yaml"),
            (json.dumps({"name": "x"}).encode(), "application/json"),
            (b"x", "text/plain"),
        ):
            r = anon.post("/v1/jobs", content=content, headers={"Content-Type": media})
            assert r.status_code == 401, (content, r.text)
            r = bad.post("/v1/jobs", content=content, headers={"Content-Type": media})
            assert r.status_code == 403, (content, r.text)
        r = anon.post("/v1/jobs", json={"name": "x"}, headers={"Idempotency-Key": "a b"})
        assert r.status_code == 401
    with token_server.client(TOKEN) as c:
        r = c.post("/v1/jobs", content=b"{not json", headers={"Content-Type": "application/json"})
        assert r.status_code == 400


# ----------------------------------------------------------------------------- methods


def test_options_and_allow(open_server: Server) -> None:
    with open_server.client() as c:
        r = c.request("OPTIONS", "/v1/jobs")
        assert r.status_code == 204 and r.headers["allow"] == "GET, OPTIONS, POST"
        r = c.request("OPTIONS", f"/v1/jobs/{'0' * 32}/cancel")
        assert r.status_code == 204 and r.headers["allow"] == "OPTIONS, POST"
        r = c.delete("/v1/jobs")
        assert r.status_code == 405 and r.headers["allow"] == "GET, OPTIONS, POST"
        r = c.get(f"/v1/jobs/{'0' * 32}/cancel")
        assert r.status_code == 405 and r.headers["allow"] == "OPTIONS, POST"
        r = c.put("/healthz")
        assert r.status_code == 405 and r.headers["allow"] == "GET, OPTIONS"
        assert c.head("/v1/jobs").headers["allow"] == "GET, OPTIONS, POST"  # 405: GET only
        r = c.request("OPTIONS", "/static-docs/swagger-ui.css")
        assert r.headers["allow"] == "GET, HEAD, OPTIONS"
        assert c.request("OPTIONS", "/no/such/path").status_code == 404


# ----------------------------------------------------------------------------- traces


def test_unknown_run_ids_of_a_large_spec_are_404(open_server: Server) -> None:
    """Run ids are parsed into their position (``BatchRuns.index_of``), never searched for
    in a built run list (``test_api_live`` checks that no list is built)."""
    big = {
        "name": "big",
        "planners": ["cpf_cs", "espp_apf"],
        "sampling": {"method": "random", "n": 25_000},
        "scenario": {"ego_speed_mps": {"dist": "uniform", "low": 20.0, "high": 35.0}},
        "traces": "none",
    }
    with open_server.client() as c:
        job = c.post("/v1/jobs", json=big)
        assert job.status_code == 202, job.text
        job_id = job.json()["id"]
        c.post(f"/v1/jobs/{job_id}/cancel")
        for unknown in ("s99999999-cpf_cs", "s25000-cpf_cs", "s00001-apf_fb", "nope"):
            r = c.get(f"/v1/jobs/{job_id}/runs/{unknown}/trace")
            assert r.status_code == 404 and r.json()["detail"].endswith(f"has no run {unknown}")


def test_replays_are_bounded_with_retry_after(open_server: Server) -> None:
    with open_server.client() as c:
        job = c.post("/v1/jobs", json=spec("traces", [20.0, 22.0, 24.0, 26.0])).json()
        runs = [f"s{i:05d}-{p}" for i in range(4) for p in ("cpf_cs", "espp_apf")]

        def get(run_id: str) -> Any:
            with open_server.client() as own:
                return own.get(f"/v1/jobs/{job['id']}/runs/{run_id}/trace")

        with concurrent.futures.ThreadPoolExecutor(len(runs)) as pool:
            answers = list(pool.map(get, runs))
    codes = sorted(r.status_code for r in answers)
    assert codes.count(200) >= 2 and codes.count(429) >= 1 and set(codes) <= {200, 429}, codes
    refused = next(r for r in answers if r.status_code == 429)
    assert refused.headers["retry-after"].isdigit()
    assert "max_queued_traces" in refused.json()["detail"]
    with open_server.client() as c:  # the queue empties: the refused ones are served later
        for run_id, r in zip(runs, answers, strict=True):
            if r.status_code == 429:
                assert c.get(f"/v1/jobs/{job['id']}/runs/{run_id}/trace").status_code == 200
