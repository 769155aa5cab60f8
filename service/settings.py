"""Service settings, read once from the environment (prefix TOPP_), e.g. TOPP_WORKERS=4."""

from __future__ import annotations

import os

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from core.budget import Budget


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TOPP_", extra="ignore")

    workers: int = Field(default_factory=lambda: max(1, os.cpu_count() or 1), ge=1, description="solver processes")
    max_queue: int = Field(16, ge=0, description="requests waiting for a worker before 503")
    solve_timeout_s: float = Field(10.0, gt=0, description="time budget of one solve; past it 504")
    max_body_bytes: int = Field(2_000_000, gt=0, description="request body cap; past it 413")
    max_waypoints: int = Field(2_000, ge=2)
    max_joints: int = Field(32, ge=1)
    max_gridpoints: int = Field(20_001, ge=2)
    max_samples: int = Field(100_000, ge=2, description="output samples per response")
    max_response_bytes: int = Field(
        25_000_000, ge=10_000, description="bytes of an answer, uncompressed, estimated before encoding; past it 422"
    )
    max_output_values: int = Field(
        1_000_000, ge=2, description="output samples x joints per response (bounds its size, ~25 MB)"
    )
    # A client may hold a connection only so long: uvicorn bounds neither the request head nor the body.
    header_timeout_s: float = Field(10.0, gt=0, description="time to send the request line and headers; past it 408")
    body_idle_timeout_s: float = Field(10.0, gt=0, description="longest pause within a request body; past it 408")
    body_timeout_s: float = Field(30.0, gt=0, description="time to send the whole request body; past it 408")
    max_connections: int = Field(512, ge=1, description="open connections; a request on one more is answered 503")
    shutdown_drain_s: float = Field(
        0.0, ge=0, description="on SIGTERM, seconds /readyz answers 503 while requests are still served, before "
        "the server stops (for a load balancer that polls readiness)"
    )
    # Measured: a warmed worker maps ~380 MB (RSS ~180 MB); the largest in-cap requests tried peaked at
    # ~960 MB mapped (RSS ~660 MB). 2048 leaves room for those and refuses what would swap or OOM.
    worker_memory_mb: int = Field(
        2048, ge=0, description="address-space limit (RLIMIT_AS) of each solver worker in MB; past it 422; 0: none"
    )
    worker_idle_release_s: float = Field(
        30.0, ge=0, le=86_400, allow_inf_nan=False,
        description="seconds a solver worker waits for its next job before it gives its freed memory back to the "
        "system (until then it keeps it for the next job); 0: after every job; at most a day",
    )

    # POST /v1/trajectories/batch: each item has the solve budget; these bound the batch as a whole.
    max_batch: int = Field(32, ge=1, description="requests in one batch; more is a 422")
    max_batch_bytes: int = Field(
        25_000_000, gt=0, description="bytes of a batch's answers, uncompressed; the items past it are answered "
        "422 cap-exceeded"
    )
    batch_timeout_s: float = Field(
        60.0, gt=0, description="time bound of one batch; an item not answered by then is answered 504 batch-timeout"
    )
    # Browsers on these origins may call the API (a JSON list, e.g. ["https://app.example.com"]; ["*"]: any).
    cors_origins: list[str] = Field(default_factory=list, description="origins allowed by CORS; empty: CORS off")

    def budget(self) -> Budget:
        """What one request may cost (core.budget.Budget): the caps and the solve time."""
        return Budget(
            max_samples=self.max_samples,
            max_output_values=self.max_output_values,
            time_s=self.solve_timeout_s,
            max_waypoints=self.max_waypoints,
            max_joints=self.max_joints,
            max_gridpoints=self.max_gridpoints,
            max_response_bytes=self.max_response_bytes,
        )
