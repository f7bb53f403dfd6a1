"""``/v1/jobs``: submit, list, follow, cancel, and read a job's results.

Submissions are validated by the batch layer's own schema
(``espp_traffic.batch.spec.BatchSpec``); its messages name the field and the
allowed range, and come back as a 422 in FastAPI's usual shape
(``{"detail": [{"loc": [...], "msg": ..., "type": ...}]}``).

A body is JSON (``application/json``) or YAML (``application/yaml``, also
``application/x-yaml`` and ``text/yaml``): the same spec file the command line
reads. A body that does not decode is a 400, another media type a 415. With a
token configured the token is checked first: a request without it gets 401
whatever its body.

Networks: a request names a network by one of the names the server serves
(the shipped ones and those of the operator's ``network_dir``), never by a
file path: any other value of ``scenario.network`` (alone, in a list, or in a
``choice`` distribution) is a 422 naming the field.

Idempotency: a submission with an ``Idempotency-Key`` header whose key is
already stored returns the stored job (200) when the spec is the same (same
``spec_hash``: a preset and the same spec written out count as the same), and
409 when it is another spec.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse, Response, StreamingResponse
from pydantic import ValidationError

from api import live, results
from api.deps import (
    AUTH_RESPONSES,
    Format,
    JobDep,
    RunId,
    RunnerDep,
    SettingsDep,
    StoreDep,
    require_token,
    wants_csv,
)
from api.jobs import count_runs
from api.models import JobList, JobPublic, PresetRef, ValidationErrors
from api.replays import ReplayQueue, ReplayQueueFull, RunIndex, replay_run
from api.store import RESUMABLE, IdempotencyConflict, JobStatus, QueueFull
from espp_traffic.batch.sink import COMPARISON_CSV, SUMMARY_CSV

#: what any POST can meet first (``api.main.BodySizeLimit``)
BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    413: {"description": "the body is larger than max_body_bytes"},
}
JSON_TYPES = ("application/json",)
YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml")


router = APIRouter(
    prefix="/v1/jobs",
    tags=["jobs"],
    dependencies=[Depends(require_token)],
    responses=AUTH_RESPONSES,
)

CSV = "text/csv; charset=utf-8"
#: seconds a client is asked to wait when the trace replays are at their limit
TRACE_RETRY_AFTER_S = 5
_TABLE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "JSON rows, or the CSV file itself",
        "content": {"application/json": {}, "text/csv": {}},
    },
    404: {"description": "no such job"},
}


def _error_422(errors: list[dict[str, Any]]) -> HTTPException:
    return HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=errors)


def _issues_422(exc: ValidationError, model: Any = None) -> HTTPException:
    """A ``ValidationError`` as a 422 whose ``loc``/``msg`` are the command line's
    ``field: message`` (``espp_traffic.batch.spec.spec_issues``)."""
    from espp_traffic.batch.spec import spec_issues

    return _error_422(
        [
            {"loc": ["body", *issue.loc], "msg": issue.message, "type": issue.kind}
            for issue in spec_issues(exc, model)
        ]
    )


def decode_body(raw: bytes, content_type: str) -> Any:
    """The body as JSON or YAML by its media type (no type: JSON); 400 or 415 otherwise."""
    import yaml

    media = content_type.split(";", 1)[0].strip().lower() or "application/json"
    if media not in JSON_TYPES + YAML_TYPES:
        raise HTTPException(
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
            detail=f"the body must be one of {', '.join(JSON_TYPES + YAML_TYPES)}; got {media}",
        )
    try:
        text = raw.decode("utf-8")
        return json.loads(text) if media in JSON_TYPES else yaml.safe_load(text)
    except (UnicodeDecodeError, json.JSONDecodeError, yaml.YAMLError) as exc:
        kind = "JSON" if media in JSON_TYPES else "YAML"
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HTTPException(
            status.HTTP_400_BAD_REQUEST, detail=f"the body is not valid {kind}: {detail}"
        ) from None


def _resolve_spec(body: Any) -> Any:
    """The ``BatchSpec`` a body names (a preset) or is; 422 with the spec's own errors."""
    from espp_traffic.batch.spec import load_spec, parse_spec, preset_names

    if not isinstance(body, dict):
        raise _error_422(
            [
                {
                    "loc": ["body"],
                    "msg": "Input should be a valid dictionary: a batch spec or "
                    f"{{'preset': NAME}}, got {type(body).__name__}",
                    "type": "dict_type",
                }
            ]
        )
    if "preset" in body:
        try:
            ref = PresetRef.model_validate(body)
        except ValidationError as exc:
            errs = exc.errors(include_url=False, include_context=False, include_input=False)
            for e in errs:
                if e["type"] == "extra_forbidden":
                    e["msg"] = "give either {'preset': NAME} alone or a whole spec"
            raise _error_422(
                jsonable_encoder([{**e, "loc": ["body", *e["loc"]]} for e in errs])
            ) from None
        names = preset_names()
        if ref.preset not in names:
            raise _error_422(
                [
                    {
                        "loc": ["body", "preset"],
                        "msg": f"unknown preset {ref.preset!r}; allowed: {', '.join(names)}",
                        "type": "value_error",
                    }
                ]
            )
        return load_spec(ref.preset)
    try:
        return parse_spec(body, "body")
    except ValidationError as exc:
        raise _issues_422(exc) from None
    except ValueError as exc:
        raise _error_422([{"loc": ["body"], "msg": str(exc), "type": "value_error"}]) from None


def _check_networks(spec: Any, allowed: list[str]) -> None:
    """422 for each value of ``scenario.network`` that is not one of ``allowed``."""
    from espp_traffic.batch.spec import Choice

    entry = spec.scenario.get("network")
    if entry is None:
        return
    if isinstance(entry, Choice):
        values: list[tuple[list[Any], Any]] = [
            (["values", i], v) for i, v in enumerate(entry.values)
        ]
    elif isinstance(entry, list):
        values = [([i], v) for i, v in enumerate(entry)]
    else:
        values = [([], entry)]
    errors = [
        {
            "loc": ["body", "scenario", "network", *where],
            "msg": f"{value!r} is not a network this server serves; allowed: "
            f"{', '.join(allowed)} (a request names a network, never a file)",
            "type": "value_error",
        }
        for where, value in values
        if not isinstance(value, str) or value not in allowed
    ]
    if errors:
        raise _error_422(errors)


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobPublic,
    summary="Submit a batch spec (or a preset) as a job",
    responses={
        200: {"model": JobPublic, "description": "the job this Idempotency-Key already named"},
        400: {"description": "the body is not valid JSON or YAML"},
        409: {"description": "the Idempotency-Key names a job with another spec"},
        **BODY_RESPONSES,
        415: {"description": "the body is neither JSON nor YAML"},
        422: {
            "model": ValidationErrors,
            "description": "invalid spec (each error's loc names the field, its msg what is "
            "allowed), unknown preset, or more runs than max_runs_per_job",
        },
        429: {"description": "max_queued_jobs jobs are already queued (see Retry-After)"},
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "description": "a batch spec (JSON Schema: `espp-traffic schema`) or "
            '{"preset": NAME}, as JSON or as YAML',
            "content": {
                media: {"schema": {"$ref": "#/components/schemas/JobCreate"}}
                for media in JSON_TYPES + YAML_TYPES
            },
        }
    },
)
async def create_job(
    request: Request,
    settings: SettingsDep,
    store: StoreDep,
    runner: RunnerDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            pattern=r"^[\x21-\x7e]{1,200}$",
            description="retry-safe submission: the same key returns the same job",
        ),
    ] = None,
) -> Response:
    body = decode_body(await request.body(), request.headers.get("content-type", ""))
    return await run_in_threadpool(_create_job, body, settings, store, runner, idempotency_key)


def _create_job(
    body: Any, settings: Any, store: Any, runner: Any, idempotency_key: str | None
) -> Response:
    from espp_traffic.batch.spec import canonical_json, spec_hash

    spec = _resolve_spec(body)
    if spec.search is not None:
        raise _error_422(
            [
                {
                    "loc": ["body", "search"],
                    "msg": "the service runs batches; a spec with a search section runs in "
                    "rounds with espp-traffic search (docs/search.md)",
                    "type": "value_error",
                }
            ]
        )
    _check_networks(spec, settings.network_names())
    n_runs = count_runs(spec)
    if n_runs > settings.max_runs_per_job:
        raise _error_422(
            [
                {
                    "loc": ["body"],
                    "msg": f"the spec expands into {n_runs} runs; max_runs_per_job allows at "
                    f"most {settings.max_runs_per_job}",
                    "type": "value_error",
                }
            ]
        )
    try:
        job, new = store.create(
            name=spec.name,
            spec=json.loads(canonical_json(spec)),
            spec_hash=spec_hash(spec),
            runs_total=n_runs,
            idempotency_key=idempotency_key,
            max_queued=settings.max_queued_jobs,
        )
    except IdempotencyConflict as exc:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            detail=f"Idempotency-Key {exc.key!r} already names job {exc.job.id} with another "
            f"spec (spec_hash {exc.job.spec_hash}); use a new key for a new spec",
        ) from None
    except QueueFull:
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"{settings.max_queued_jobs} jobs are already queued (max_queued_jobs); "
            "retry once one has started",
            headers={"Retry-After": "10"},
        ) from None
    if new:
        runner.wake()
    public = JobPublic.from_record(job, detail=True)
    return JSONResponse(
        jsonable_encoder(public),
        status_code=status.HTTP_202_ACCEPTED if new else status.HTTP_200_OK,
        headers={"Location": public.links.self},
    )


@router.get("", response_model=JobList, summary="List jobs, newest first")
def list_jobs(
    store: StoreDep,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
    offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0,
) -> JobList:
    jobs, total = store.list_jobs(status=status_, limit=limit, offset=offset)
    nxt = None
    if offset + len(jobs) < total:
        nxt = f"/v1/jobs?limit={limit}&offset={offset + limit}"
        if status_:
            nxt += f"&status={status_}"
    return JobList(
        items=[JobPublic.from_record(j) for j in jobs],
        total=total,
        limit=limit,
        offset=offset,
        next=nxt,
    )


@router.get(
    "/{job_id}",
    response_model=JobPublic,
    summary="A job: status, progress, timestamps, and the summary once it has ended",
    responses={404: {"description": "no such job"}},
)
async def get_job(job: JobDep, settings: SettingsDep) -> Response:
    if not job.terminal:
        if job.status == "running":  # the counts of its runs.csv now (new bytes read only)
            job = await run_in_threadpool(results.with_live_counts, settings, job)
        public = JobPublic.from_record(job, detail=True)
        return Response(public.model_dump_json(), media_type="application/json")
    # an ended job's answer cannot change until it is resumed: kept once made
    body = results.kept_job_body(settings, job)
    if body is None:

        def render(summary: list[dict[str, Any]] | None) -> bytes:
            public = JobPublic.from_record(job, detail=True, summary=summary)
            return public.model_dump_json().encode()

        body = await run_in_threadpool(results.ended_job_body, settings, job, render)
    return Response(body, media_type="application/json")


def _table(request: Request, fmt: str | None, data: bytes, filename: str) -> Response:
    if wants_csv(request, fmt):
        return Response(
            data,
            media_type=CSV,
            headers={"Content-Disposition": f'inline; filename="{filename}"'},
        )
    return JSONResponse(results.csv_to_records(data))


def _cursor_error(exc: live.CursorError) -> HTTPException:
    if exc.stale:
        return HTTPException(status.HTTP_410_GONE, detail=str(exc))
    return _error_422([{"loc": ["query", "cursor"], "msg": str(exc), "type": "value_error"}])


@router.get(
    "/{job_id}/runs",
    summary="runs.csv: one row per finished run (all of it, or a page with limit/cursor)",
    responses={
        200: {
            "description": "without limit and cursor: every row (JSON rows, or the CSV "
            "file); with either: a page, JSON {items, limit, next_cursor, next}, or CSV "
            "(the header and the page's records) with X-Next-Cursor and Link headers",
            "content": {"application/json": {}, "text/csv": {}},
        },
        404: {"description": "no such job"},
        409: {"description": "runs.csv cannot be read (named)"},
        410: {"description": "the cursor's runs.csv has been rewritten (a resume)"},
        422: {"description": "a cursor this service did not issue, or limit out of range"},
    },
)
def get_runs(
    job: JobDep,
    settings: SettingsDep,
    request: Request,
    format: Format = None,
    limit: Annotated[
        int | None,
        Query(
            ge=1,
            le=live.MAX_PAGE_ROWS,
            description=f"rows per page (1 to {live.MAX_PAGE_ROWS}; default "
            f"{live.DEFAULT_PAGE_ROWS} with a cursor): asks for a page",
        ),
    ] = None,
    cursor: Annotated[
        str | None,
        Query(
            max_length=512,
            description="the next_cursor of the previous page (opaque): asks for the page "
            "that follows it",
        ),
    ] = None,
) -> Response:
    csv_out = wants_csv(request, format)
    if limit is None and cursor is None:  # the whole file, as before pages existed
        if csv_out:
            return _table(request, format, results.runs_csv(settings, job), "runs.csv")
        try:
            return JSONResponse(results.runs_records(settings, job))
        except ValueError as exc:
            raise HTTPException(
                status.HTTP_409_CONFLICT, detail=f"runs.csv of job {job.id} is unreadable: {exc}"
            ) from None
    n = limit if limit is not None else live.DEFAULT_PAGE_ROWS
    try:
        page = results.runs_page(
            settings, job, live.decode_cursor(cursor) if cursor else None, n, as_json=not csv_out
        )
    except live.CursorError as exc:
        raise _cursor_error(exc) from None
    except ValueError as exc:
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"runs.csv of job {job.id} is unreadable: {exc}"
        ) from None
    nxt = None
    if page.next_cursor is not None:
        nxt = f"/v1/jobs/{job.id}/runs?limit={n}&cursor={page.next_cursor}"
        if csv_out:
            nxt += "&format=csv"
    if csv_out:
        headers = {"Content-Disposition": 'inline; filename="runs.csv"'}
        if page.next_cursor is not None:
            headers["X-Next-Cursor"] = page.next_cursor
            headers["Link"] = f'<{nxt}>; rel="next"'
        return Response(page.csv, media_type=CSV, headers=headers)
    return JSONResponse(
        {"items": page.items, "limit": n, "next_cursor": page.next_cursor, "next": nxt}
    )


@router.get(
    "/{job_id}/summary",
    summary="summary.csv (recomputed from the finished runs while the job runs)",
    responses=_TABLE_RESPONSES,
)
def get_summary(
    job: JobDep, settings: SettingsDep, request: Request, format: Format = None
) -> Response:
    data = results.statistics_csv(settings, job, SUMMARY_CSV)
    return _table(request, format, data, SUMMARY_CSV)


@router.get(
    "/{job_id}/comparison",
    summary="comparison.csv (recomputed from the finished runs while the job runs)",
    responses=_TABLE_RESPONSES,
)
def get_comparison(
    job: JobDep, settings: SettingsDep, request: Request, format: Format = None
) -> Response:
    data = results.statistics_csv(settings, job, COMPARISON_CSV)
    return _table(request, format, data, COMPARISON_CSV)


@router.get(
    "/{job_id}/runs/{run_id}/trace",
    summary="One run replayed with its trace (CSV, long format)",
    response_class=Response,
    responses={
        200: {"content": {"text/csv": {}}, "description": "the trace"},
        404: {"description": "no such job, or no such run in its spec"},
        409: {"description": "the run ends in an error and has no trace"},
        429: {
            "description": "max_queued_traces replays are already running or waiting "
            "(see Retry-After)"
        },
    },
)
async def get_trace(
    job: JobDep, run_id: RunId, settings: SettingsDep, request: Request
) -> Response:
    index: RunIndex = request.app.state.run_index
    found = await run_in_threadpool(index.find, job.spec, job.spec_hash, run_id)
    if found is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job {job.id} has no run {run_id}")
    target = results.trace_cache_path(settings, job.id, run_id)
    if not target.is_file():
        pool = request.app.state.trace_pool()

        async def replay() -> Any:
            return await asyncio.wrap_future(
                pool.submit(replay_run, job.spec, found, run_id, settings.run_fn, str(target))
            )

        queue: ReplayQueue = request.app.state.replay_queue
        try:
            await queue.run(str(target), replay)
        except ReplayQueueFull as exc:
            raise HTTPException(
                status.HTTP_429_TOO_MANY_REQUESTS,
                detail=f"{exc.limit} trace replays are already running or waiting "
                "(max_queued_traces); retry later",
                headers={"Retry-After": str(TRACE_RETRY_AFTER_S)},
            ) from None
        except results.NoTrace as exc:
            raise HTTPException(
                status.HTTP_409_CONFLICT,
                detail=f"run {run_id} ends in an error and has no trace: {exc}",
            ) from None
    data = await run_in_threadpool(target.read_bytes)
    return Response(
        data,
        media_type=CSV,
        headers={"Content-Disposition": f'inline; filename="{job.id}-{run_id}.csv"'},
    )


def _event(kind: str, payload: str, seq: int | None = None) -> str:
    head = f"id: {seq}\n" if seq is not None else ""
    return f"{head}event: {kind}\ndata: {payload}\n\n"


@router.get(
    "/{job_id}/events",
    summary="Progress as server-sent events, ending when the job ends",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/event-stream": {}},
            "description": "'progress' events (a JobPublic each time the counts change), "
            "then one 'end' event with the final job",
        }
    },
)
async def job_events(
    job: JobDep, store: StoreDep, settings: SettingsDep, request: Request
) -> Response:
    draining = request.app.state.draining
    job_id = job.id

    async def stream() -> Any:
        seq = 0
        last_key: tuple[Any, ...] | None = None
        last_sent = time.monotonic()
        yield "retry: 2000\n\n"
        while True:
            current = await run_in_threadpool(store.get, job_id)
            if current is None:
                return
            key = (
                current.status,
                current.runs_done,
                current.runs_failed,
                current.runs_total,
                current.cancel_requested,
            )
            payload = JobPublic.from_record(current).model_dump_json()
            if key != last_key:
                seq += 1
                last_key = key
                last_sent = time.monotonic()
                yield _event("progress", payload, seq)
            if current.terminal:
                yield _event("end", payload, seq + 1)
                return
            if draining.is_set():
                yield _event("shutdown", json.dumps({"detail": "the service is stopping"}))
                return
            if time.monotonic() - last_sent > settings.events_keepalive_s:
                last_sent = time.monotonic()
                yield ": keep-alive\n\n"
            await asyncio.sleep(settings.events_interval_s)

    return StreamingResponse(
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


@router.post(
    "/{job_id}/cancel",
    response_model=JobPublic,
    status_code=status.HTTP_202_ACCEPTED,
    summary="Cancel a queued or running job (its finished runs are kept)",
    responses={
        404: {"description": "no such job"},
        409: {"description": "the job has ended"},
        **BODY_RESPONSES,
    },
)
def cancel_job(job: JobDep, store: StoreDep) -> JobPublic:
    if job.terminal:
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"job {job.id} has already ended ({job.status})"
        )
    after = store.request_cancel(job.id)
    if after is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no job with id {job.id}")
    return JobPublic.from_record(after, detail=True)


@router.post(
    "/{job_id}/resume",
    response_model=JobPublic,
    status_code=status.HTTP_202_ACCEPTED,
    summary="Resume a failed or cancelled job from the runs it kept",
    responses={
        404: {"description": "no such job"},
        409: {"description": "the job is queued, running or succeeded (not resumable)"},
    },
)
def resume_job(job: JobDep, store: StoreDep, runner: RunnerDep) -> JobPublic:
    after, requeued = store.resume(job.id)
    results.forget_summary(job.id)  # the resumed job writes its summary again
    if after is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no job with id {job.id}")
    if not requeued:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            detail=f"job {job.id} is {after.status}; only a job that is "
            f"{' or '.join(sorted(RESUMABLE))} can be resumed",
        )
    runner.wake()
    return JobPublic.from_record(after, detail=True)


@router.get(
    "/{job_id}/dashboard",
    summary="The job's HTML dashboard (rebuilt when it has new runs)",
    response_class=Response,
    responses={
        200: {"content": {"text/html": {}}, "description": "one self-contained page"},
        409: {"description": "no dashboard yet (the job has no runs)"},
    },
)
def get_dashboard(job: JobDep, settings: SettingsDep) -> Response:
    try:
        page = results.dashboard_html(settings, job)
    except ValueError as exc:
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"no dashboard for job {job.id} yet: {exc}"
        ) from None
    return Response(page, media_type="text/html; charset=utf-8")
