"""``/v1/jobs``: submit, list, follow, cancel, and read a job's results.

Submissions are validated by the batch layer's own schema
(``espp_traffic.batch.spec.BatchSpec``); its messages name the field and the
allowed range, and come back as a 422 in FastAPI's usual shape
(``{"detail": [{"loc": [...], "msg": ..., "type": ...}]}``).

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

from fastapi import APIRouter, Body, Depends, Header, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse, Response, StreamingResponse
from pydantic import ValidationError

from api import results
from api.deps import (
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
from api.models import JobCreate, JobList, JobPublic, PresetRef
from api.store import RESUMABLE, IdempotencyConflict, JobStatus, QueueFull
from espp_traffic.batch.sink import COMPARISON_CSV, SUMMARY_CSV

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], dependencies=[Depends(require_token)])

CSV = "text/csv; charset=utf-8"
_TABLE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "JSON rows, or the CSV file itself",
        "content": {"application/json": {}, "text/csv": {}},
    },
    404: {"description": "no such job"},
}


def _error_422(errors: list[dict[str, Any]]) -> HTTPException:
    return HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=errors)


def _resolve_spec(body: dict[str, Any]) -> Any:
    """The ``BatchSpec`` a body names (a preset) or is; 422 with the spec's own errors."""
    from espp_traffic.batch.spec import load_spec, parse_spec, preset_names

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
        errs = exc.errors(include_url=False, include_context=False, include_input=False)
        raise _error_422(
            jsonable_encoder([{**e, "loc": ["body", *e["loc"]]} for e in errs])
        ) from None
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
        409: {"description": "the Idempotency-Key names a job with another spec"},
        413: {"description": "the body is larger than max_body_bytes"},
        422: {"description": "invalid spec, unknown preset, or more runs than max_runs_per_job"},
        429: {"description": "max_queued_jobs jobs are already queued"},
    },
)
def create_job(
    body: Annotated[JobCreate, Body()],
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
    from espp_traffic.batch.spec import canonical_json, spec_hash

    spec = _resolve_spec(body.model_dump())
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
    summary = None
    if job.terminal:
        summary = await run_in_threadpool(results.summary_records, settings, job)
    public = JobPublic.from_record(job, detail=True, summary=summary)
    return Response(public.model_dump_json(), media_type="application/json")


def _table(request: Request, fmt: str | None, data: bytes, filename: str) -> Response:
    if wants_csv(request, fmt):
        return Response(
            data,
            media_type=CSV,
            headers={"Content-Disposition": f'inline; filename="{filename}"'},
        )
    return JSONResponse(results.csv_to_records(data))


@router.get(
    "/{job_id}/runs",
    summary="runs.csv: one row per finished run",
    responses={**_TABLE_RESPONSES, 409: {"description": "runs.csv cannot be read (named)"}},
)
def get_runs(
    job: JobDep, settings: SettingsDep, request: Request, format: Format = None
) -> Response:
    if wants_csv(request, format):
        return _table(request, format, results.runs_csv(settings, job), "runs.csv")
    try:
        return JSONResponse(results.runs_records(settings, job))
    except ValueError as exc:
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"runs.csv of job {job.id} is unreadable: {exc}"
        ) from None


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
    },
)
async def get_trace(
    job: JobDep, run_id: RunId, settings: SettingsDep, request: Request
) -> Response:
    found = await run_in_threadpool(results.find_run, job, run_id)
    if found is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"job {job.id} has no run {run_id}")
    _, run_spec = found
    target = results.trace_cache_path(settings, job.id, run_id)
    if not target.is_file():
        pool = request.app.state.trace_pool()
        future = pool.submit(
            results.replay_trace, run_spec.model_dump_json(), settings.run_fn, str(target)
        )
        try:
            await asyncio.wrap_future(future)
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
    responses={404: {"description": "no such job"}, 409: {"description": "the job has ended"}},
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
