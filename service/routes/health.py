"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, PlainTextResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel, Field

from ..deps import MetricsDep, PoolDep

router = APIRouter(tags=["operations"])


class Readiness(BaseModel):
    status: Literal["ready", "degraded", "starting", "stopping"] = Field(
        description="ready: every worker up; degraded: some up (still 200); starting: none up yet (or all being "
        "replaced); stopping: the server is shutting down"
    )
    workers: int = Field(description="solver workers up")
    busy: int = Field(description="workers running a job")


@router.get("/healthz", summary="The process answers")
async def healthz() -> dict:
    return {"status": "ok"}


@router.get(
    "/readyz",
    summary="At least one solver worker is up and the server is not shutting down",
    response_model=Readiness,
    responses={200: {"description": "at least one worker up (status ready or degraded)"},
               503: {"model": Readiness, "description": "no worker up yet, or the server is shutting down"}},
)
async def readyz(request: Request, pool: PoolDep) -> JSONResponse:
    live = pool.live
    if getattr(request.app.state, "shutting_down", False) or pool.closed:
        status = "stopping"
    elif live == 0:
        status = "starting"
    else:
        status = "ready" if live == pool.size else "degraded"
    body = {"status": status, "workers": live, "busy": pool.busy}
    return JSONResponse(body, status_code=200 if status in ("ready", "degraded") else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                     "description": "Prometheus text exposition format"}},
)
async def metrics(pool: PoolDep, m: MetricsDep) -> PlainTextResponse:
    m.pool_busy.set(pool.busy)
    m.pool_waiting.set(pool.waiting)
    m.pool_restarts.set(pool.restarts)
    m.pool_retries.set(pool.retries)
    return PlainTextResponse(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)
