"""Request and response models of the service (``JobCreate``, ``JobPublic``, ...)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, RootModel

from api.store import JobRecord, JobStatus
from espp_traffic.batch.spec import BatchSpec


class PresetRef(BaseModel):
    """A submission naming a shipped preset instead of giving a spec."""

    model_config = ConfigDict(extra="forbid")

    preset: str = Field(
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$",
        description="name of a preset in examples/ (paper, traffic-study, ...)",
        examples=["paper"],
    )


class JobCreate(RootModel[PresetRef | BatchSpec]):
    """The body of ``POST /v1/jobs``: a batch spec, or ``{"preset": NAME}``.

    The spec is the batch layer's ``BatchSpec`` (``espp_traffic.batch.spec``):
    ``name``, ``planners``, ``seed``, ``sampling``, ``scenario``,
    ``planner_params``, ``traces``, ``time_limit_s``; its JSON Schema names every
    scenario and planner parameter with its unit and range, and the registered
    planners (``espp-traffic schema`` prints the same for spec files). No field
    names a file.
    """

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"preset": "paper"},
                {
                    "name": "two-planners",
                    "planners": ["cpf_cs", "espp_apf"],
                    "scenario": {"backend": "harness", "ego_speed_mps": [25.0, 30.0]},
                },
            ]
        },
    )


def component_schemas(ref_template: str = "#/components/schemas/{model}") -> dict[str, Any]:
    """``JobCreate`` and the models it refers to, as OpenAPI component schemas (the
    route reads its body itself, JSON or YAML, so FastAPI does not add them)."""
    schema = JobCreate.model_json_schema(ref_template=ref_template)
    defs = schema.pop("$defs", {})
    return {**defs, "JobCreate": schema}


class ValidationIssue(BaseModel):
    """One problem of a request: where and what."""

    loc: list[str | int] = Field(
        description="where: 'body' then the field's path, e.g. ['body', 'scenario', 'gap_m']"
    )
    msg: str = Field(description="what is wrong, with the allowed values or range")
    type: str = Field(description="the kind of problem, e.g. value_error, extra_forbidden")


class ValidationErrors(BaseModel):
    """A 422: every problem found."""

    detail: list[ValidationIssue]


class Progress(BaseModel):
    """Runs of a job: finished (``done``, of which ``failed`` with ``status = error``)."""

    done: int = Field(ge=0, description="runs with a row in runs.csv")
    failed: int = Field(ge=0, description="finished runs whose row has status = error")
    total: int = Field(ge=0, description="runs in the spec")
    fraction: float = Field(ge=0.0, le=1.0)
    rate_per_s: float | None = Field(None, description="runs per second in this attempt")
    eta_s: float | None = Field(None, description="estimated seconds to the end")
    elapsed_s: float = Field(0.0, ge=0.0, description="wall-clock seconds run, all attempts")


class JobLinks(BaseModel):
    self: str
    runs: str
    summary: str
    comparison: str
    events: str
    cancel: str
    dashboard: str


class JobPublic(BaseModel):
    """A job as the service shows it."""

    id: str
    name: str
    status: JobStatus
    spec_hash: str = Field(description="sha256 of the canonical spec (espp_traffic.batch)")
    created_at: str
    started_at: str | None
    finished_at: str | None
    updated_at: str
    progress: Progress
    attempts: int = Field(description="times the job was started (more after a restart)")
    cancel_requested: bool
    error: str | None
    links: JobLinks
    spec: dict[str, Any] | None = Field(None, description="the canonical spec (one job only)")
    summary: list[dict[str, Any]] | None = Field(
        None, description="summary.csv rows, once the job has ended (one job only)"
    )

    @classmethod
    def from_record(
        cls,
        job: JobRecord,
        *,
        detail: bool = False,
        summary: list[dict[str, Any]] | None = None,
    ) -> JobPublic:
        base = f"/v1/jobs/{job.id}"
        total = job.runs_total
        return cls(
            id=job.id,
            name=job.name,
            status=job.status,  # type: ignore[arg-type]
            spec_hash=job.spec_hash,
            created_at=job.created_at,
            started_at=job.started_at,
            finished_at=job.finished_at,
            updated_at=job.updated_at,
            progress=Progress(
                done=job.runs_done,
                failed=job.runs_failed,
                total=total,
                fraction=min(1.0, job.runs_done / total) if total else 1.0,
                rate_per_s=job.rate_per_s,
                eta_s=job.eta_s,
                elapsed_s=max(0.0, job.elapsed_s),
            ),
            attempts=job.attempts,
            cancel_requested=job.cancel_requested,
            error=job.error,
            links=JobLinks(
                self=base,
                runs=f"{base}/runs",
                summary=f"{base}/summary",
                comparison=f"{base}/comparison",
                events=f"{base}/events",
                cancel=f"{base}/cancel",
                dashboard=f"{base}/dashboard",
            ),
            spec=job.spec if detail else None,
            summary=summary,
        )


class JobList(BaseModel):
    """One page of jobs, newest first."""

    items: list[JobPublic]
    total: int = Field(description="jobs matching the filter")
    limit: int
    offset: int
    next: str | None = Field(None, description="link to the next page, if any")


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    status: Literal["ready", "not ready"]
    store: bool
    job_runner: bool
    condition: str | None = Field(
        None,
        description="what keeps the job runner from working (for example "
        "'disk full: DATA/jobs/<id>/runs.csv'); null when nothing does",
    )
