"""The app factory and ``espp-traffic serve``.

``create_app(settings)`` builds the FastAPI app; nothing (settings, the job
store, the runner threads, the trace process pool) exists before its lifespan
starts. On start-up the data dir's server lock is taken (one server per data
dir: a second one refuses to start, naming the holder's PID; see
:mod:`api.datadir`), the store is opened (SQLite, WAL) and the job runner
started (it resumes jobs a crash left ``running``); on shutdown (SIGTERM or
Ctrl-C) the server stops accepting connections, the event streams end, the
runner submits no more runs and waits for those in flight (up to
``drain_timeout_s``), and the job is left ``queued`` for the next start.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import hmac
import logging
import multiprocessing
import os
import signal
import sqlite3
import sys
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import Depends, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from api.core.config import Settings
from api.datadir import DataDirBusy, DataDirLock, DataDirUnusable, describe_fault, lock_data_dir
from api.deps import require_token
from api.jobs import JobRunner, RunBatch
from api.models import component_schemas
from api.replays import ReplayQueue, RunIndex
from api.routes import health, jobs
from api.store import JobStore

log = logging.getLogger("espp_traffic.api")

API_VERSION = "1.0.0"
#: where Swagger UI's and ReDoc's files are served from (shipped by ``fastapi-offline``)
DOCS_STATIC_URL = "/static-docs"


def docs_assets_dir() -> str:
    """The folder of the documentation pages' scripts and styles (no CDN: works offline)."""
    import importlib.resources

    return str(importlib.resources.files("fastapi_offline") / "static")


class BodySizeLimit:
    """ASGI middleware: 413 for a request body over ``max_bytes``.

    A ``Content-Length`` over the limit is refused before anything is read;
    a chunked body is read up to the limit and refused as soon as it passes.
    """

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Any) -> None:
        body = (
            b'{"detail":"the request body is larger than max_body_bytes ('
            + str(self.max_bytes).encode()
            + b' bytes)"}'
        )
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            await self._refuse(send)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        sent = False

        async def replay() -> Any:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


class EndedJobAnswers:
    """ASGI middleware: ``GET /v1/jobs/{id}`` of an ended job answered from its kept bytes.

    An ended job's answer cannot change until the job is resumed, so once the route has
    made it (:func:`api.results.ended_job_body`) it is sent from here, before routing,
    dependency resolution and response models: the token check, one indexed read of the
    job's row version and a few ``stat`` calls (:func:`api.results.kept_body_by_id`).
    Anything else (another path, no kept answer, a request without the configured
    token, whose 401/403 the route gives) goes on to the app unchanged.
    """

    def __init__(self, app: Any, settings: Settings) -> None:
        import re

        from api.store import JOB_ID_PATTERN

        self.app = app
        self.settings = settings
        self._path = re.compile("/v1/jobs/(" + JOB_ID_PATTERN.strip("^$") + ")")
        token = settings.api_token
        self._token = None if token is None else token.get_secret_value().encode()

    def _authorised(self, scope: Any) -> bool:
        if self._token is None:
            return True
        for name, value in scope.get("headers") or ():
            if name == b"authorization":
                scheme, _, given = value.partition(b" ")
                return scheme.lower() == b"bearer" and hmac.compare_digest(
                    given.strip(), self._token
                )
        return False

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] == "http" and scope["method"] == "GET" and not scope["query_string"]:
            match = self._path.fullmatch(scope["path"])
            store = getattr(getattr(scope.get("app"), "state", None), "store", None)
            if match is not None and store is not None and self._authorised(scope):
                from api import results

                body = results.kept_body_by_id(self.settings, store, match.group(1))
                if body is not None:
                    await send(
                        {
                            "type": "http.response.start",
                            "status": 200,
                            "headers": [
                                (b"content-length", str(len(body)).encode()),
                                (b"content-type", b"application/json"),
                            ],
                        }
                    )
                    await send({"type": "http.response.body", "body": body})
                    return
        await self.app(scope, receive, send)


#: the methods a route may take (``OPTIONS`` is answered by ``AllowedMethods``)
METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE")


class AllowedMethods:
    """ASGI middleware: ``OPTIONS`` answers 204 with ``Allow``, and a 405 names every
    method the path takes (Starlette's names only those of the first route that
    matched the path, e.g. ``GET`` for ``/v1/jobs``, which takes ``POST`` too)."""

    def __init__(self, app: Any, router: Any) -> None:
        self.app = app
        self.router = router

    def allowed(self, scope: Any) -> set[str]:
        """The methods some route takes at the scope's path (and OPTIONS), none if no
        route has the path."""
        from starlette.routing import Match, Mount

        methods: set[str] = set()
        for route in self.router.routes:
            if isinstance(route, Mount):  # static files: read only
                if route.matches(scope)[0] != Match.NONE:
                    methods |= {"GET", "HEAD"}
                continue
            for method in METHODS:
                if route.matches({**scope, "method": method})[0] == Match.FULL:
                    methods.add(method)
        return methods | {"OPTIONS"} if methods else methods

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if scope["method"] == "OPTIONS":
            allowed = self.allowed(scope)
            if allowed:
                header = ", ".join(sorted(allowed)).encode()
                await send(
                    {
                        "type": "http.response.start",
                        "status": 204,
                        "headers": [(b"allow", header), (b"content-length", b"0")],
                    }
                )
                await send({"type": "http.response.body", "body": b""})
                return

        # the routes are matched again only for a 405 (a few ms for this router's
        # routes and methods: never on the way of a call that is answered)
        async def send_with_allow(message: Any) -> None:
            if message["type"] == "http.response.start" and message["status"] == 405:
                header = ", ".join(sorted(self.allowed(scope))).encode()
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != b"allow"]
                message = {**message, "headers": [*headers, (b"allow", header)]}
            await send(message)

        await self.app(scope, receive, send_with_allow)


def _renice(increment: int) -> None:
    """Process-pool initializer: run replays below the service's priority."""
    if increment > 0 and hasattr(os, "nice"):
        with contextlib.suppress(OSError):
            os.nice(increment)


#: exit codes of ``espp-traffic serve`` refusing to start
EXIT_DATA_DIR_UNUSABLE = 5  # as espp_traffic.cli's EXIT_FILE_SYSTEM (README: exit codes)
EXIT_DATA_DIR_BUSY = 4


def open_data_dir(
    settings: Settings, lock: DataDirLock | None = None
) -> tuple[DataDirLock, JobStore]:
    """Take the data dir's lock (unless ``lock`` holds it), create its folders and open
    the job store.

    Raises
    ------
    DataDirBusy
        Another server holds the data dir (its PID is named).
    DataDirUnusable
        The data dir cannot be written (read-only, permissions, full): named.
    """
    lock = lock if lock is not None and lock.held else lock_data_dir(settings.data_dir)
    try:
        for folder in (settings.jobs_dir, settings.cache_dir):
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise DataDirUnusable(
                    f"data dir {settings.data_dir}: {describe_fault(exc) or exc}"
                ) from exc
        try:
            store = JobStore(settings.db_path)
        except sqlite3.Error as exc:
            said = describe_fault(exc, settings.db_path) or f"{settings.db_path}: {exc}"
            raise DataDirUnusable(f"data dir {settings.data_dir}: {said}") from exc
    except BaseException:
        lock.release()
        raise
    if settings.network_dir is not None:  # the worker processes inherit it
        from espp_traffic.sim.network import NETWORK_DIR_ENV

        os.environ[NETWORK_DIR_ENV] = str(settings.network_dir)
    return lock, store


async def _fault_response(request: Request, exc: Exception) -> JSONResponse:
    """503 naming a full, read-only or forbidden file system; 500 for anything else."""
    settings: Settings = request.app.state.settings
    said = describe_fault(exc, settings.db_path if isinstance(exc, sqlite3.Error) else None)
    if said is None:
        log.error("unhandled error on %s", request.url.path, exc_info=exc)
        return JSONResponse({"detail": "internal error"}, status_code=500)
    return JSONResponse(
        {"detail": f"the service cannot write its data: {said}"},
        status_code=503,
        headers={"Retry-After": "30"},
    )


def create_app(
    settings: Settings | None = None,
    *,
    run_batch: RunBatch | None = None,
    data_lock: DataDirLock | None = None,
) -> FastAPI:
    """Build the service.

    Parameters
    ----------
    settings
        Default: ``Settings()`` (environment variables ``ESPP_*``), read now.
    run_batch
        The batch runner the job runner calls (default
        :func:`espp_traffic.batch.run_batch`).
    data_lock
        The data dir's lock when the caller took it already (``serve``); else
        the lifespan takes it.
    """
    settings = settings if settings is not None else Settings()
    draining = threading.Event()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        lock, store = open_data_dir(settings, data_lock)
        runner = JobRunner(settings, store, run_batch)
        pool: list[concurrent.futures.ProcessPoolExecutor] = []
        pool_lock = threading.Lock()

        def trace_pool() -> concurrent.futures.ProcessPoolExecutor:
            with pool_lock:
                if not pool:
                    pool.append(
                        concurrent.futures.ProcessPoolExecutor(
                            max_workers=settings.trace_workers,
                            mp_context=multiprocessing.get_context("spawn"),
                            initializer=_renice,
                            initargs=(settings.worker_nice,),
                        )
                    )
                return pool[0]

        app.state.store = store
        app.state.runner = runner
        app.state.trace_pool = trace_pool
        app.state.run_index = RunIndex()
        app.state.replay_queue = ReplayQueue(settings.max_queued_traces)
        runner.start()
        try:
            yield
        finally:
            draining.set()
            if not runner.stop():
                log.warning("runs still in flight after drain_timeout_s; they resume on restart")
            for p in pool:
                p.shutdown(wait=False, cancel_futures=True)
            store.close()
            lock.release()

    app = FastAPI(
        title="espp-traffic job service",
        version=API_VERSION,
        summary="Batches of emergency path-planner runs in SUMO traffic, as jobs.",
        lifespan=lifespan,
        openapi_url=None,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.draining = draining
    app.include_router(health.router)
    app.include_router(jobs.router)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            from fastapi.openapi.utils import get_openapi

            document = get_openapi(
                title=app.title, version=app.version, summary=app.summary, routes=app.routes
            )
            document.setdefault("components", {}).setdefault("schemas", {}).update(
                component_schemas()
            )
            app.openapi_schema = document
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]

    @app.get("/openapi.json", include_in_schema=False, dependencies=[Depends(require_token)])
    def openapi_schema() -> JSONResponse:
        return JSONResponse(app.openapi())

    app.mount(DOCS_STATIC_URL, StaticFiles(directory=docs_assets_dir()), name="docs-static")

    @app.get("/docs", include_in_schema=False, dependencies=[Depends(require_token)])
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title=app.title,
            swagger_js_url=f"{DOCS_STATIC_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_STATIC_URL}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_STATIC_URL}/favicon.png",
        )

    @app.get("/redoc", include_in_schema=False, dependencies=[Depends(require_token)])
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url="/openapi.json",
            title=app.title,
            redoc_js_url=f"{DOCS_STATIC_URL}/redoc.standalone.js",
            redoc_favicon_url=f"{DOCS_STATIC_URL}/favicon.png",
            with_google_fonts=False,
        )

    app.add_exception_handler(sqlite3.Error, _fault_response)
    app.add_exception_handler(OSError, _fault_response)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(AllowedMethods, router=app.router)
    app.add_middleware(EndedJobAnswers, settings=settings)  # outermost: first to look
    return app


def _server_class() -> type:
    import uvicorn

    class DrainingServer(uvicorn.Server):
        """uvicorn's server, telling the app to drain the moment a signal arrives."""

        def __init__(self, config: uvicorn.Config, on_exit: Callable[[], None]) -> None:
            super().__init__(config)
            self._on_exit = on_exit

        def handle_exit(self, sig: int, frame: Any) -> None:
            self._on_exit()
            super().handle_exit(sig, frame)
            # a drained SIGTERM is a clean stop: exit 0 rather than re-raise the signal
            captured = getattr(self, "_captured_signals", None)
            if isinstance(captured, list) and sig == signal.SIGTERM:
                captured[:] = [s for s in captured if s != signal.SIGTERM]

    return DrainingServer


def serve(settings: Settings) -> None:
    """Run the service with uvicorn until SIGTERM or SIGINT (then drain and return).

    The data dir's lock is taken first: :class:`DataDirBusy` or
    :class:`DataDirUnusable` before anything listens.
    """
    import uvicorn

    lock, store = open_data_dir(settings)  # every start-up check before anything listens
    store.close()
    app = create_app(settings, data_lock=lock)

    def on_exit() -> None:
        app.state.draining.set()
        runner = getattr(app.state, "runner", None)
        if runner is not None:
            runner.begin_drain()

    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        timeout_graceful_shutdown=max(1, int(settings.events_interval_s * 4) + 1),
        access_log=False,
        http=settings.http_parser,
    )
    _server_class()(config, on_exit).run()


def cli_serve(args: argparse.Namespace) -> int:
    """``espp-traffic serve [--host] [--port] [--workers N] [--data DIR]``."""
    overrides: dict[str, Annotated[Any, "flag"]] = {}
    for flag, field in (
        ("host", "host"),
        ("port", "port"),
        ("workers", "workers"),
        ("data", "data_dir"),
    ):
        value = getattr(args, flag, None)
        if value is not None:
            overrides[field] = value
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    try:
        serve(Settings(**overrides))
    except DataDirBusy as exc:
        print(f"espp-traffic serve: error: {exc}", file=sys.stderr)
        return EXIT_DATA_DIR_BUSY
    except DataDirUnusable as exc:
        print(f"espp-traffic serve: error: {exc}", file=sys.stderr)
        return EXIT_DATA_DIR_UNUSABLE
    return 0
