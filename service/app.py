"""The FastAPI application factory: settings, worker pool, routers, error handlers, metrics."""

from __future__ import annotations

import asyncio
import logging
import os
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from starlette.middleware.cors import CORSMiddleware
from starlette.middleware.gzip import GZipMiddleware

from . import errors, heap, jobs
from .limits_middleware import BodyLimits
from .metrics import Metrics
from .observe import REQUEST_ID_HEADER, Observe, RouteNames
from .routes import batch, health, profiles, robots, solving, trajectories, viewer
from .settings import Settings
from .workers import WorkerPool

logger = logging.getLogger(__name__)

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
GZIP_MINIMUM_BYTES = 1000
# What a browser's script may read of an answer beyond the CORS-safelisted headers.
CORS_EXPOSED_HEADERS = ("Server-Timing", REQUEST_ID_HEADER, "Retry-After")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Workers inherit the environment when they are spawned. One BLAS thread each: the pool
        # already uses the cores, and OpenBLAS threads inside toppra's setup made a solve 2-3x
        # slower whenever another worker was busy (tests/bench).
        for name in BLAS_THREAD_VARIABLES:
            os.environ.setdefault(name, "1")
        for name, value in heap.MALLOC_VARIABLES.items():  # an operator's own setting wins
            os.environ.setdefault(name, value)
        pool = WorkerPool(
            settings.workers, settings.max_queue, initializer=jobs.warm_up,
            crash_retries=1,  # a worker killed from outside (OOM killer, operator) is not the request's fault
            memory_limit_mb=settings.worker_memory_mb or None,
            on_idle=heap.release, idle_after_s=settings.worker_idle_release_s,
        )
        app.state.pool = pool
        await pool.start()
        app.state.metrics.watch_pool(pool, settings.max_queue)
        await asyncio.to_thread(robots.describe_all)  # GET /v1/robots then answers from memory
        # The route templates come from the OpenAPI document, ~0.5 s to build: not on the event loop.
        await asyncio.to_thread(app.state.route_names.patterns)
        logger.info("topp-service ready with %d solver workers", settings.workers)
        try:
            yield
        finally:
            app.state.shutting_down = True
            await pool.close()

    # /docs and /redoc with Swagger UI's and ReDoc's assets served from the package fastapi-offline
    # (FastAPI's pages load them from a CDN: blank without internet). Without a validator Swagger UI
    # fetches no badge from validator.swagger.io.
    app = FastAPIOffline(
        swagger_ui_parameters={"validatorUrl": None},
        title="topp-service",
        version=health.SERVICE_VERSION,
        summary="Robot trajectories along a joint or task-space path (TOPP-RA, CasADi objectives) and classical "
        "time scalings, verified densely.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = Metrics()
    app.state.shutting_down = False  # /readyz answers 503 once set (by the lifespan, or cli on SIGTERM)
    errors.install(app)
    _document_problems(app)
    for router in (trajectories.router, batch.router, profiles.router, robots.router, health.router, viewer.router):
        app.include_router(router)

    # The last added runs first. Innermost, so that what it refuses (413, 408) is logged, counted and
    # given CORS headers like any answer.
    app.add_middleware(BodyLimits, max_bytes=settings.max_body_bytes,
                       idle_timeout=settings.body_idle_timeout_s, total_timeout=settings.body_timeout_s)
    # Answers are mostly float text (~5x smaller gzipped); level 5, as level 9 costs ~8 MB/s of CPU.
    app.add_middleware(GZipMiddleware, minimum_size=GZIP_MINIMUM_BYTES, compresslevel=5)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST"],
            allow_headers=["Content-Type", "Accept", REQUEST_ID_HEADER], expose_headers=list(CORS_EXPOSED_HEADERS),
        )
    # Outermost: its duration is the whole answer's, and every request gets an id and a log line.
    app.state.route_names = RouteNames(app)
    app.add_middleware(Observe, metrics=app.state.metrics, route_names=app.state.route_names)

    return app


def _document_problems(app: FastAPI) -> None:
    """OpenAPI as the service answers: every error response is application/problem+json with the
    Problem schema (FastAPI would list the schema under application/json, and its own validation
    error shape for 422, which this service never sends). A response documented with a model of its
    own (/readyz's 503) stays as it is."""
    build = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            spec = build()
            problem = {"$ref": "#/components/schemas/Problem"}
            for operation in (op for item in spec.get("paths", {}).values() for op in item.values()):
                responses = operation.get("responses", {})
                for status, response in responses.items():
                    if status.isdigit() and int(status) >= 400 and not _own_model(response):
                        response["content"] = {errors.PROBLEM_MEDIA_TYPE: {"schema": problem}}
                if "422" in responses and "requestBody" not in operation and operation.get("parameters"):
                    responses["422"]["description"] = "invalid path or query parameter"
            schemas = spec.setdefault("components", {}).setdefault("schemas", {})
            schemas.update(solving.ros_components())
            if "Problem" in schemas:
                for unused in ("HTTPValidationError", "ValidationError"):
                    schemas.pop(unused, None)
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi


def _own_model(response: dict) -> bool:
    refs = [media.get("schema", {}).get("$ref", "") for media in response.get("content", {}).values()]
    generic = ("#/components/schemas/Problem", "#/components/schemas/HTTPValidationError", "")
    return any(ref not in generic for ref in refs)
