"""Liveness (``/healthz``, never needs a token) and readiness (``/readyz``)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response, status

from api.deps import AUTH_RESPONSES, RunnerDep, StoreDep, require_token
from api.models import Health, Readiness

router = APIRouter(tags=["health"])


#: the answer of ``/healthz``, made once
HEALTHY = b'{"status":"ok"}'


@router.get(
    "/healthz",
    response_model=Health,
    summary="The process answers",
    response_class=Response,
    responses={200: {"model": Health, "content": {"application/json": {}}}},
)
async def healthz() -> Response:
    # on the event loop (no thread hop) and pre-serialised: the cheapest answer there is
    return Response(HEALTHY, media_type="application/json")


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="The job store answers, the job runner is alive, the data dir takes writes",
    dependencies=[Depends(require_token)],
    responses={503: {"model": Readiness, "description": "not ready"}, **AUTH_RESPONSES},
)
def readyz(store: StoreDep, runner: RunnerDep, response: Response) -> Readiness:
    ok_store, ok_runner = store.ping(), runner.alive()
    condition = runner.check_fault()  # a full or read-only data dir, until it clears
    ready = ok_store and ok_runner and condition is None
    if not ready:
        response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
    return Readiness(
        status="ready" if ready else "not ready",
        store=ok_store,
        job_runner=ok_runner,
        condition=condition,
    )
