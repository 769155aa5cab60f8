"""Dependencies of the routes, as Annotated aliases. Coroutines: FastAPI runs a plain function
dependency in its thread pool, three thread hand-offs a solve (0.6 ms of a 15 ms round trip)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .metrics import Metrics
from .settings import Settings
from .workers import WorkerPool


async def _settings(request: Request) -> Settings:
    return request.app.state.settings


async def _pool(request: Request) -> WorkerPool:
    return request.app.state.pool


async def _metrics(request: Request) -> Metrics:
    return request.app.state.metrics


SettingsDep = Annotated[Settings, Depends(_settings)]
PoolDep = Annotated[WorkerPool, Depends(_pool)]
MetricsDep = Annotated[Metrics, Depends(_metrics)]
