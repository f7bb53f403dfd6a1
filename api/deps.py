"""Dependencies shared by the routes (``Annotated`` aliases).

They are ``async`` on purpose: each is a few microseconds of work (one
indexed SQLite read at most, which WAL never blocks), so running them on the
event loop saves a thread hop per dependency on every call.
"""

from __future__ import annotations

import hmac
from typing import Annotated, Any, Literal

from fastapi import Depends, HTTPException, Path, Query, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.core.config import Settings
from api.jobs import JobRunner
from api.results import RUN_ID_PATTERN
from api.store import JOB_ID_PATTERN, JobRecord, JobStore

#: the responses every route of the router can give with ``require_token``
AUTH_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"description": "a token is configured and the request has no bearer token"},
    403: {"description": "a token is configured and the bearer token is another"},
}
_bearer = HTTPBearer(auto_error=False, description="the service's ESPP_API_TOKEN")


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request) -> JobStore:
    return request.app.state.store


async def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]


async def require_token(
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """With a token configured: 401 without ``Authorization: Bearer``, 403 with another token."""
    if settings.api_token is None:
        return
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="this service needs 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    expected = settings.api_token.get_secret_value().encode()
    if not hmac.compare_digest(credentials.credentials.encode(), expected):
        raise HTTPException(status.HTTP_403_FORBIDDEN, detail="the bearer token is not valid")


JobId = Annotated[str, Path(pattern=JOB_ID_PATTERN, description="job id: 32 lowercase hex digits")]
RunId = Annotated[
    str,
    Path(pattern=RUN_ID_PATTERN, description="run id, e.g. s00000-espp_apf"),
]


async def get_job(job_id: JobId, store: StoreDep) -> JobRecord:
    """The job named in the path (its id already checked against the pattern), else 404."""
    job = store.get(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no job with id {job_id}")
    return job


JobDep = Annotated[JobRecord, Depends(get_job)]

Format = Annotated[
    Literal["json", "csv"] | None,
    Query(description="json (default) or csv; 'Accept: text/csv' asks for csv too"),
]


def wants_csv(request: Request, fmt: str | None) -> bool:
    """``?format=`` first, then the ``Accept`` header."""
    if fmt is not None:
        return fmt == "csv"
    accept = request.headers.get("accept", "")
    return "text/csv" in accept and "application/json" not in accept
