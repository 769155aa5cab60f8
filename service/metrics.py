"""Prometheus metrics of the service (served at GET /metrics) and the ASGI middleware that counts requests."""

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


class CountRequests:
    """ASGI middleware: ``topp_requests`` by route template and status. Plain ASGI, not Starlette's
    BaseHTTPMiddleware: that one raised "No response returned" (an ERROR with a traceback) whenever a
    client left before its answer. Such a request is counted with status 499 (nginx's "client closed
    request")."""

    def __init__(self, app, metrics: Metrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        status = "499"

        async def send_counted(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = str(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_counted)
        except Exception:
            status = "500"  # Starlette's outermost middleware answers it
            raise
        finally:
            route = getattr(scope.get("route"), "path", "unmatched")
            self.metrics.requests.labels(route, status).inc()
