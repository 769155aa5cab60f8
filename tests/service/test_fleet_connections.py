"""Regression tests of issue 13's faults that need a real server: clients that stall or leave,
connection bounds, a lone worker that dies, SIGTERM.

One `topp-service serve` subprocess on 127.0.0.1 (one worker, timeouts of a second or two) serves
the whole module; every request opens its own connection and closes it, so that the tests' own
connections never count against the server's connection cap. The last test stops the server and
reads its log (JSON lines).
"""

from __future__ import annotations

import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.service.test_fleet_faults import wait_for, worker_pids

# One server for the module, and its last test reads the log of the others: under pytest-xdist
# (``--dist loadgroup``, pyproject.toml) they all run on one worker, in order.
pytestmark = pytest.mark.xdist_group("fleet-connections")

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = "application/problem+json"
ENV = {
    "TOPP_HEADER_TIMEOUT_S": "1",
    "TOPP_BODY_IDLE_TIMEOUT_S": "1",
    "TOPP_BODY_TIMEOUT_S": "2",
    "TOPP_MAX_CONNECTIONS": "4",
    "TOPP_SOLVE_TIMEOUT_S": "2",
    "TOPP_SHUTDOWN_DRAIN_S": "1",
}
TINY = {"waypoints": [[0], [1]], "limits": {"velocity": 1, "acceleration": 1}}
# Long enough to be killed while it computes: 5 000 grid points with the Panda's torque model.
HEAVY = {"robot": "panda", "limits": {"acceleration": 5.0, "torque": "model"}, "gridpoints": 5_000,
         "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4],
                       [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]]}


class Server:
    def __init__(self, process: subprocess.Popen, port: int, log: Path) -> None:
        self.process, self.port, self.log = process, port, log

    def request(self, method: str, path: str, body: dict | None = None, timeout: float = 60.0):
        """(status, headers, body bytes) over a connection of its own, closed afterwards."""
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        try:
            headers = {"connection": "close"}
            data = None
            if body is not None:
                data, headers["content-type"] = json.dumps(body).encode(), "application/json"
            conn.request(method, path, body=data, headers=headers)
            r = conn.getresponse()
            return r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
        finally:
            conn.close()

    def readyz(self) -> tuple[int, dict]:
        status, _, body = self.request("GET", "/readyz")
        return status, json.loads(body)

    def metric(self, name: str) -> float:
        for line in self.request("GET", "/metrics")[2].decode().splitlines():
            if line.startswith(name + " "):
                return float(line.split()[1])
        raise AssertionError(f"no {name} in /metrics")

    def connect(self) -> socket.socket:
        return socket.create_connection(("127.0.0.1", self.port), timeout=10.0)

    def workers(self) -> set[int]:
        return worker_pids(self.process.pid)


def read_until_closed(sock: socket.socket, limit: float = 15.0) -> bytes:
    """Everything the server sends until it closes the connection (bounded by ``limit`` s)."""
    data, deadline = b"", time.monotonic() + limit
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except ConnectionResetError:
            break
        if not chunk:
            return data
        data += chunk
    raise AssertionError(f"the server did not close the connection within {limit} s; got {data!r}")


def problem_in(raw: bytes, status: int) -> dict:
    head, _, body = raw.partition(b"\r\n\r\n")
    assert head.startswith(f"HTTP/1.1 {status} ".encode()), raw
    assert PROBLEM.encode() in head.lower() and b"connection: close" in head.lower(), head
    problem = json.loads(body)
    assert problem["status"] == status
    return problem


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = tmp_path_factory.mktemp("server") / "server.log"
    env = {**os.environ, **ENV, "PYTHONPATH": str(ROOT)}
    with open(log, "wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
             "--workers", "1"],
            cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
        )
    srv = Server(process, port, log)

    def up():
        assert process.poll() is None, log.read_text()
        try:
            return srv.readyz()[0] == 200
        except OSError:
            return False

    try:
        wait_for(up, timeout=120.0, what="server start")
        yield srv
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(30)


# --------------------------------------------------------------------------------------------------
# Clients that stall or leave: timed out, answered problem+json, no traceback
# --------------------------------------------------------------------------------------------------


def test_connection_that_sends_nothing_is_closed(server):
    with server.connect() as sock:
        assert read_until_closed(sock) == b""  # closed silently: no answer a later request could take


def test_half_a_request_head_is_408_and_closed(server):
    with server.connect() as sock:
        sock.sendall(b"POST /v1/trajectories HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: appl")
        problem = problem_in(read_until_closed(sock), 408)
    assert problem["type"] == "/problems/request-timeout" and "TOPP_HEADER_TIMEOUT_S" in problem["detail"]


def test_stalled_body_is_408_and_closed(server):
    with server.connect() as sock:
        sock.sendall(b"POST /v1/trajectories HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 100\r\n\r\n{\"waypoints\"")
        problem = problem_in(read_until_closed(sock), 408)
    assert problem["type"] == "/problems/request-timeout" and "TOPP_BODY_IDLE_TIMEOUT_S" in problem["detail"]
    assert problem["pointer"] == ""


def test_trickled_body_hits_the_total_timeout(server):
    with server.connect() as sock:
        sock.sendall(b"POST /v1/trajectories HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 100\r\n\r\n")
        sock.settimeout(0.3)
        answer = b""
        for _ in range(60):  # a byte every 0.3 s: never idle for 1 s, done after 2 s
            try:
                answer = sock.recv(65536)
            except TimeoutError:
                try:
                    sock.sendall(b" ")
                except OSError:
                    break
                continue
            break
        sock.settimeout(10.0)
        problem = problem_in(answer + read_until_closed(sock), 408)
    assert "did not arrive within 2 s" in problem["detail"] and "TOPP_BODY_TIMEOUT_S" in problem["detail"]


def test_client_leaving_mid_body_is_counted_not_logged(server):
    with server.connect() as sock:
        sock.sendall(b"POST /v1/trajectories HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 100\r\n\r\n{\"waypoints\"")
    wait_for(lambda: 'status="499"' in server.request("GET", "/metrics")[2].decode(), timeout=10.0,
             what="the abandoned request counted")
    assert server.request("POST", "/v1/trajectories", TINY)[0] == 200
    # The log is read at the end of the module: no traceback, no ERROR.


def test_connections_beyond_the_cap_are_503_with_retry_after(server):
    held = [server.connect() for _ in range(4)]  # the cap; each would be closed after 1 s without a head
    try:
        status, headers, body = server.request("GET", "/healthz", timeout=10.0)
    finally:
        for sock in held:
            sock.close()
    assert status == 503, body
    assert headers["content-type"] == PROBLEM and headers["retry-after"] == "1"
    problem = json.loads(body)
    assert problem["type"] == "/problems/too-many-connections" and "TOPP_MAX_CONNECTIONS" in problem["detail"]
    wait_for(lambda: server.request("GET", "/healthz")[0] == 200, timeout=10.0, what="capacity back")


# --------------------------------------------------------------------------------------------------
# The lone worker: dies while idle, or is killed with no budget left for a retry
# --------------------------------------------------------------------------------------------------


def test_lone_idle_worker_death_is_replaced_without_a_request(server):
    wait_for(lambda: server.readyz()[1]["status"] == "ready", what="the worker up")
    restarts = server.metric("topp_pool_worker_restarts")
    (worker,) = server.workers()
    os.kill(worker, signal.SIGKILL)
    # No solve request: /readyz is 503 while no worker is up, then 200 once the replacement is.
    assert wait_for(lambda: server.readyz()[0] == 503, timeout=10.0, what="503 without a worker")
    status, body = wait_for(lambda: (r := server.readyz())[0] == 200 and r, what="the replacement")
    assert body["status"] == "ready" and body["workers"] == 1
    assert server.metric("topp_pool_worker_restarts") == restarts + 1
    assert worker not in server.workers()


def test_worker_killed_with_no_budget_left_for_a_retry_is_503_worker_lost(server):
    wait_for(lambda: server.readyz()[1]["status"] == "ready", what="the worker up")
    (worker,) = server.workers()
    result: dict = {}
    thread = threading.Thread(target=lambda: result.setdefault("r", server.request("POST", "/v1/trajectories", HEAVY)))
    thread.start()

    def computing():
        with open(f"/proc/{worker}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "R"

    wait_for(computing, timeout=10.0, what="the worker computing")
    os.kill(worker, signal.SIGKILL)
    # Hold the replacement in its warm-up (SIGSTOP) until the request is answered: no worker is free
    # within what is left of the 2 s budget, whatever this machine's start-up time.
    stopped: set[int] = set()
    try:
        while thread.is_alive():
            for pid in server.workers() - stopped - {worker}:
                os.kill(pid, signal.SIGSTOP)
                stopped.add(pid)
            time.sleep(0.005)
    finally:
        for pid in stopped:
            os.kill(pid, signal.SIGCONT)
    thread.join(60.0)
    status, headers, body = result["r"]
    assert status == 503, body
    assert headers["content-type"] == PROBLEM and headers["retry-after"].isdigit()
    problem = json.loads(body)
    assert problem["type"] == "/problems/worker-lost" and f"retry after {headers['retry-after']} s" in problem["detail"]


# --------------------------------------------------------------------------------------------------
# SIGTERM: /readyz 503 while the server still answers for the drain period, then a clean exit
# --------------------------------------------------------------------------------------------------


def test_sigterm_turns_readyz_503_drains_and_exits_cleanly(server):
    server.process.send_signal(signal.SIGTERM)
    status, body = wait_for(lambda: (r := server.readyz())[0] == 503 and r, timeout=10.0, what="503 on SIGTERM")
    assert body["status"] == "stopping"
    assert server.request("GET", "/healthz")[0] == 200  # still serving while it drains
    assert server.process.wait(60) == 0
    log = server.log.read_text()
    assert "Traceback" not in log, log
    # The server logs JSON lines (uvicorn's access log off): one per request from service.access.
    lines = [json.loads(line) for line in log.splitlines()]
    # (the pool's own errors are left out: the tests before this one kill and stop workers on purpose)
    errors = [line for line in lines if line["level"] in ("error", "critical") and line["logger"] != "service.workers"]
    assert not errors, log
    access = [line for line in lines if line["logger"] == "service.access"]
    assert len(access) >= 10 and all({"request_id", "route", "status", "duration_ms"} <= set(line) for line in access)
    assert {line["status"] for line in access} >= {200, 408, 499, 503}
