"""Prometheus metrics of the service (served at GET /metrics), on a registry of the app's own.

The requests' metrics are observed by ``service.observe.Observe``; the pool's gauges are read from
the pool when scraped; the process and Python collectors are prometheus-client's defaults (those of
the server process: the solver workers are separate processes).
"""

from __future__ import annotations

from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    GCCollector,
    Histogram,
    PlatformCollector,
    ProcessCollector,
)

# s; from a tiny kinematic solve (~5 ms) to the solve budget and a batch's bound.
DURATION_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60)


class Metrics:
    """One registry per app, so several apps (tests) do not collide in the global registry."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        ProcessCollector(registry=self.registry)
        PlatformCollector(registry=self.registry)
        GCCollector(registry=self.registry)
        self.requests = Counter(
            "topp_requests", "HTTP requests by route and status", ["route", "status"], registry=self.registry
        )
        self.request_seconds = Histogram(
            "topp_request_duration_seconds",
            "Time from a request's arrival to its answer, by route template and objective (trajectories)",
            ["route", "objective"], buckets=DURATION_BUCKETS, registry=self.registry,
        )
        self.problems = Counter(
            "topp_problems", "Problems answered, by problem type (a batch's items included)", ["type"],
            registry=self.registry,
        )
        self.solve_seconds = Histogram(
            "topp_solve_seconds", "Time spent in the solver worker per request", ["route"],
            buckets=(0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 30), registry=self.registry,
        )
        self.pool_size = Gauge("topp_pool_workers", "Solver workers the pool is configured with",
                               registry=self.registry)
        self.pool_live = Gauge("topp_pool_live_workers", "Solver workers up", registry=self.registry)
        self.pool_busy = Gauge("topp_pool_busy_workers", "Workers running a job", registry=self.registry)
        self.pool_waiting = Gauge(
            "topp_pool_waiting_requests", "Queue depth: requests waiting for a worker", registry=self.registry
        )
        self.pool_queue_limit = Gauge(
            "topp_pool_queue_limit", "Requests that may wait for a worker before 503 (TOPP_MAX_QUEUE)",
            registry=self.registry,
        )
        self.pool_restarts = Gauge(
            "topp_pool_worker_restarts", "Workers replaced after timeout or crash", registry=self.registry
        )
        self.pool_retries = Gauge(
            "topp_pool_crash_retries", "Jobs run again on another worker after theirs died", registry=self.registry
        )

    def watch_pool(self, pool, max_queue: int) -> None:
        """Read the pool's gauges from ``pool`` whenever the registry is scraped."""
        self.pool_size.set(pool.size)
        self.pool_queue_limit.set(max_queue)
        self.pool_live.set_function(lambda: pool.live)
        self.pool_busy.set_function(lambda: pool.busy)
        self.pool_waiting.set_function(lambda: pool.waiting)
        self.pool_restarts.set_function(lambda: pool.restarts)
        self.pool_retries.set_function(lambda: pool.retries)
