"""The FastAPI application factory: settings, worker pool, routers, error handlers, metrics."""

from __future__ import annotations

import asyncio
import logging
import os
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from starlette.middleware.gzip import GZipMiddleware

from . import errors, jobs
from .limits_middleware import BodySizeLimit
from .metrics import Metrics
from .routes import health, profiles, robots, trajectories, viewer
from .settings import Settings
from .workers import WorkerPool

logger = logging.getLogger(__name__)

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
GZIP_MINIMUM_BYTES = 1000


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Workers inherit the environment when they are spawned. One BLAS thread each: the pool
        # already uses the cores, and OpenBLAS threads inside toppra's setup made a solve 2-3x
        # slower whenever another worker was busy (tests/bench).
        for name in BLAS_THREAD_VARIABLES:
            os.environ.setdefault(name, "1")
        pool = WorkerPool(settings.workers, settings.max_queue, initializer=jobs.warm_up)
        app.state.pool = pool
        await pool.start()
        await asyncio.to_thread(robots.describe_all)  # GET /v1/robots then answers from memory
        logger.info("topp-service ready with %d solver workers", settings.workers)
        try:
            yield
        finally:
            await pool.close()

    app = FastAPI(
        title="topp-service",
        version="0.1.0",
        summary="Robot trajectories along a joint or task-space path (TOPP-RA, CasADi objectives) and classical "
        "time scalings, verified densely.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = Metrics()
    errors.install(app)
    _document_problems(app)
    for router in (trajectories.router, profiles.router, robots.router, health.router, viewer.router):
        app.include_router(router)

    # Added first, so it runs inside count_requests and the bodies it refuses (413) are counted too.
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    # Answers are mostly float text (~5x smaller gzipped); level 5, as level 9 costs ~8 MB/s of CPU.
    app.add_middleware(GZipMiddleware, minimum_size=GZIP_MINIMUM_BYTES, compresslevel=5)

    @app.middleware("http")
    async def count_requests(request: Request, call_next):
        response = await call_next(request)
        route = request.scope.get("route")
        app.state.metrics.requests.labels(getattr(route, "path", "unmatched"), str(response.status_code)).inc()
        return response

    return app


def _document_problems(app: FastAPI) -> None:
    """OpenAPI as the service answers: every error response is application/problem+json with the
    Problem schema (FastAPI would list the schema under application/json, and its own validation
    error shape for 422, which this service never sends)."""
    build = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            spec = build()
            problem = {"$ref": "#/components/schemas/Problem"}
            for operation in (op for item in spec.get("paths", {}).values() for op in item.values()):
                responses = operation.get("responses", {})
                for status, response in responses.items():
                    if status.isdigit() and int(status) >= 400:
                        response["content"] = {errors.PROBLEM_MEDIA_TYPE: {"schema": problem}}
                if "422" in responses and "requestBody" not in operation and operation.get("parameters"):
                    responses["422"]["description"] = "invalid path or query parameter"
            schemas = spec.get("components", {}).get("schemas", {})
            if "Problem" in schemas:
                for unused in ("HTTPValidationError", "ValidationError"):
                    schemas.pop(unused, None)
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi
