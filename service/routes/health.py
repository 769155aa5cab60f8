"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from ..deps import MetricsDep, PoolDep

router = APIRouter(tags=["operations"])


@router.get("/healthz", summary="The process answers")
async def healthz() -> dict:
    return {"status": "ok"}


@router.get("/readyz", summary="Every solver worker is up and warmed")
async def readyz(pool: PoolDep) -> JSONResponse:
    ready = pool.ready
    body = {"status": "ready" if ready else "starting", "workers": pool.size, "busy": pool.busy}
    return JSONResponse(body, status_code=200 if ready else 503)


@router.get("/metrics", summary="Prometheus metrics")
async def metrics(pool: PoolDep, m: MetricsDep) -> Response:
    m.pool_busy.set(pool.busy)
    m.pool_waiting.set(pool.waiting)
    m.pool_restarts.set(pool.restarts)
    return Response(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)
