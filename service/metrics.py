"""Prometheus metrics of the service (served at GET /metrics)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram


class Metrics:
    """One registry per app, so several apps (tests) do not collide in the global registry."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "topp_requests", "HTTP requests by route and status", ["route", "status"], registry=self.registry
        )
        self.solve_seconds = Histogram(
            "topp_solve_seconds", "Time spent in the solver worker per request", ["route"],
            buckets=(0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 30), registry=self.registry,
        )
        self.pool_busy = Gauge("topp_pool_busy_workers", "Workers running a job", registry=self.registry)
        self.pool_waiting = Gauge("topp_pool_waiting_requests", "Requests waiting for a worker", registry=self.registry)
        self.pool_restarts = Gauge(
            "topp_pool_worker_restarts", "Workers replaced after timeout or crash", registry=self.registry
        )
        self.pool_retries = Gauge(
            "topp_pool_crash_retries", "Jobs run again on another worker after theirs died", registry=self.registry
        )
