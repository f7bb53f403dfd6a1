"""Service settings: environment variables (prefix ``ESPP_``) and ``serve`` flags.

Every setting has a default that works on a laptop; limits are sane defaults
rather than hard maxima. ``Settings()`` reads the environment when it is
called, never at import time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Configuration of one service instance.

    Environment variables are the field names in capitals with the ``ESPP_``
    prefix (``ESPP_DATA_DIR``, ``ESPP_API_TOKEN``, ...); ``espp-traffic serve``
    flags override them.
    """

    model_config = SettingsConfigDict(env_prefix="ESPP_", extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="address uvicorn listens on")
    port: int = Field(8000, ge=0, le=65535, description="port (0: any free port)")
    data_dir: Path = Field(
        Path("espp-data"), description="job store (jobs.sqlite) and results (jobs/<id>/)"
    )
    workers: int | None = Field(
        None, ge=1, le=256, description="simulation processes per job; null = one per core"
    )
    scheduler: str | None = Field(
        None, description="Dask scheduler address; when set, jobs run on that cluster"
    )
    concurrent_jobs: int = Field(1, ge=1, le=16, description="jobs running at once")
    api_token: SecretStr | None = Field(
        None, description="when set, every endpoint but /healthz needs 'Bearer <token>'"
    )
    max_runs_per_job: int = Field(100_000, ge=1, le=10_000_000)
    max_queued_jobs: int = Field(100, ge=1, le=100_000)
    max_body_bytes: int = Field(1_048_576, ge=1_024, le=1_073_741_824)
    job_time_limit_s: float = Field(
        86_400.0, gt=0.0, le=31_536_000.0, description="wall-clock limit of one job"
    )
    worker_nice: int = Field(
        10,
        ge=0,
        le=19,
        description="niceness added to the simulation processes (and the job runner "
        "threads that start them), so API calls get the CPU first; 0 = none",
    )
    trace_workers: int = Field(1, ge=1, le=64, description="processes replaying traces")
    max_queued_traces: int = Field(
        4,
        ge=1,
        le=10_000,
        description="trace replays running or waiting at once; one more gets 429",
    )
    events_interval_s: float = Field(
        0.25, gt=0.0, le=60.0, description="how often the event stream looks for progress"
    )
    events_keepalive_s: float = Field(15.0, gt=0.0, le=600.0)
    drain_timeout_s: float = Field(
        60.0, ge=0.0, le=3_600.0, description="SIGTERM: how long the current runs may take"
    )
    run_fn: str | None = Field(
        None,
        pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$",
        description="'module:function' the workers call for each run instead of "
        "espp_traffic.runner:run_one (a user's own simulation); operator setting only",
    )
    poll_interval_s: float = Field(
        1.0, gt=0.0, le=60.0, description="job runner: how often it looks for queued jobs"
    )
    http_parser: Literal["auto", "httptools", "h11"] = Field(
        "auto",
        description="uvicorn's HTTP implementation: auto (httptools when installed, "
        "else h11), or one of them",
    )
    network_dir: Path | None = Field(
        None,
        description="a folder of networks requests may name besides the shipped ones: "
        "'<name>.net.xml' is the network '<name>'; operator setting only (a request "
        "names a network, never a file)",
    )

    @field_validator("api_token")
    @classmethod
    def _token_not_blank(cls, token: SecretStr | None) -> SecretStr | None:
        if token is not None and not token.get_secret_value().strip():
            return None  # ESPP_API_TOKEN="" means no token
        return token

    def network_names(self) -> list[str]:
        """The network names a request may use: the shipped ones, then ``network_dir``'s."""
        from espp_traffic.sim.network import NETWORK_NAMES, network_dir_names

        extra = network_dir_names(self.network_dir) if self.network_dir is not None else []
        return [*NETWORK_NAMES, *(n for n in extra if n not in NETWORK_NAMES)]

    @property
    def jobs_dir(self) -> Path:
        """``DATA/jobs``: one results folder per job, exactly as the batch layer writes it."""
        return self.data_dir / "jobs"

    @property
    def cache_dir(self) -> Path:
        """``DATA/cache``: derived files (partial statistics, dashboards, replayed traces)."""
        return self.data_dir / "cache"

    @property
    def db_path(self) -> Path:
        return self.data_dir / "jobs.sqlite"
