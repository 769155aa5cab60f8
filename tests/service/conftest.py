"""Fixtures of the HTTP API tests: apps started with their lifespan, so the worker pool is real.

Each app costs about two seconds to start (spawned workers import the solver stack and load the
built-in robots), so the main app is shared by the whole session and the special-purpose one
(a single worker, no queue, a tight solve budget) by one module.
"""

from __future__ import annotations

import json
import time

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

# Caps of the shared app, small enough that the cap tests need only small bodies.
MAIN_SETTINGS = dict(
    workers=2,
    max_queue=16,
    solve_timeout_s=60.0,
    max_body_bytes=64_000,
    max_waypoints=50,
    max_joints=32,
    max_gridpoints=20_001,
    max_samples=20_000,
)

# One worker, no wait queue, and a solve budget far below what a 20 000-point torque solve takes
# (about 2 s) yet far above what a small kinematic solve takes (about 10 ms).
SMALL_POOL_SETTINGS = dict(workers=1, max_queue=0, solve_timeout_s=0.1, max_body_bytes=64_000)


def _wait_ready(client: TestClient, timeout: float = 60.0) -> dict:
    """Poll /readyz until every worker is up (e.g. after a worker was replaced); its body."""
    deadline = time.monotonic() + timeout
    while True:
        r = client.get("/readyz")
        if r.status_code == 200 and r.json()["status"] == "ready" and r.json()["busy"] == 0:
            return r.json()
        if time.monotonic() > deadline:
            raise AssertionError(f"pool not ready after {timeout} s: {r.status_code} {r.text}")
        time.sleep(0.02)


@pytest.fixture(scope="session")
def wait_ready():
    """``wait_ready(client)``: poll /readyz until every worker is up and idle; its body."""
    return _wait_ready


@pytest.fixture(scope="session")
def api_settings() -> Settings:
    return Settings(**MAIN_SETTINGS)


@pytest.fixture(scope="session")
def client(api_settings: Settings):
    # raise_server_exceptions=False: a 500 reaches the test as a status code to assert on, like a
    # client would see it, instead of the server's exception.
    with TestClient(create_app(api_settings), raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def small_pool_client():
    with TestClient(create_app(Settings(**SMALL_POOL_SETTINGS)), raise_server_exceptions=False) as c:
        yield c


class Answers:
    """Responses of the shared app, posted once per session for tests that read the same requests
    (the README examples and corner cases are read by their own tests and by the golden test)."""

    def __init__(self, client: TestClient) -> None:
        self.client, self._seen = client, {}

    def get(self, route: str, body: dict | None):
        key = (route, json.dumps(body, sort_keys=True))
        if key not in self._seen:
            self._seen[key] = self.client.get(route) if body is None else self.client.post(route, json=body)
        return self._seen[key]


@pytest.fixture(scope="session")
def answers(client) -> Answers:
    return Answers(client)
