"""What an operator of a fleet reads and sets (issue 13): one JSON log line per request with its id,
the metrics, /healthz's versions, answers that do not depend on the worker, CORS by setting.

Through the shared two-worker app (TestClient), except the CORS app, which never starts its
workers: preflights and GET /healthz need none.
"""

from __future__ import annotations

import itertools
import json
import logging
import re
from importlib import metadata

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.observe import JsonFormatter
from service.settings import Settings
from tests.service.test_fleet_faults import PANDA, PROBLEM, TINY

LINE_KEYS = {"ts", "level", "logger", "msg", "request_id", "method", "route", "status", "problem_type", "objective",
             "duration_ms", "solve_ms", "worker_pid"}
_ids = itertools.count()


def request_id() -> str:
    return f"op-test-{next(_ids)}"


@pytest.fixture
def access_log():
    """The JSON lines the service.access logger writes during a test, parsed."""
    lines: list[dict] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            lines.append(json.loads(self.format(record)))

    handler = Collect()
    handler.setFormatter(JsonFormatter())
    logger = logging.getLogger("service.access")
    level = logger.level
    logger.setLevel(logging.INFO)
    logger.addHandler(handler)
    yield lines
    logger.removeHandler(handler)
    logger.setLevel(level)


def line_of(lines: list[dict], rid: str) -> dict:
    (line,) = [line for line in lines if line["request_id"] == rid]  # exactly one per request
    return line


# --------------------------------------------------------------------------------------------------
# Logs and request ids
# --------------------------------------------------------------------------------------------------


def test_one_json_log_line_per_request_with_the_operator_fields(client, access_log):
    requests = {
        "solved": ("POST", "/v1/trajectories", TINY),
        "invalid": ("POST", "/v1/trajectories", {"waypoints": [[0], [1]], "limits": {"velocity": -1}}),
        "infeasible": ("POST", "/v1/trajectories", {"robot": "panda", "waypoints": PANDA["waypoints"][:2],
                                                    "limits": {"torque": [1] * 7}}),
        "robot": ("GET", "/v1/robots/panda", None),
        "unknown": ("GET", "/no/such/route", None),
        "docs": ("GET", "/openapi.json", None),
    }
    ids = {}
    for name, (method, path, body) in requests.items():
        ids[name] = rid = request_id()
        r = client.request(method, path, json=body, headers={"X-Request-ID": rid})
        assert r.headers["x-request-id"] == rid
    lines = {name: line_of(access_log, rid) for name, rid in ids.items()}
    assert len(access_log) == len(requests)
    for line in lines.values():
        assert set(line) == LINE_KEYS, line
        assert line["logger"] == "service.access" and line["level"] == "info"
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", line["ts"])
        assert line["duration_ms"] > 0
    solved = lines["solved"]
    assert solved | {"ts": None, "duration_ms": None, "solve_ms": None, "worker_pid": None} == {
        "ts": None, "level": "info", "logger": "service.access", "msg": "request", "request_id": ids["solved"],
        "method": "POST", "route": "/v1/trajectories", "status": 200, "problem_type": None, "objective": "time",
        "duration_ms": None, "solve_ms": None, "worker_pid": None}
    assert 0 < solved["solve_ms"] < solved["duration_ms"] and isinstance(solved["worker_pid"], int)
    assert (lines["invalid"]["status"], lines["invalid"]["problem_type"]) == (422, "invalid-input")
    infeasible = lines["infeasible"]
    assert (infeasible["status"], infeasible["problem_type"], infeasible["objective"]) == (422, "infeasible", "time")
    assert infeasible["worker_pid"] is None  # the job failed in the worker: no result, no pid
    assert (lines["robot"]["route"], lines["robot"]["solve_ms"]) == ("/v1/robots/{name}", None)
    assert (lines["unknown"]["route"], lines["unknown"]["status"], lines["unknown"]["problem_type"]) == (
        "unmatched", 404, "not-found")  # the raw path is not logged
    assert lines["docs"]["route"] == "/openapi.json"
    text = json.dumps(list(lines.values()))
    assert "waypoints" not in text and "torque" not in text  # no bodies


def test_request_id_is_echoed_in_the_header_and_in_problems_and_made_when_absent_or_unfit(client):
    r = client.post("/v1/trajectories", json={"waypoints": [[0], [1]], "zzz": 1}, headers={"X-Request-ID": "abc.42"})
    assert r.headers["content-type"].startswith(PROBLEM)
    assert r.headers["x-request-id"] == "abc.42" and r.json()["request_id"] == "abc.42"
    made = client.get("/healthz").headers["x-request-id"]
    assert re.fullmatch(r"[0-9a-f]{32}", made)
    assert client.get("/healthz").headers["x-request-id"] != made
    for unfit in ("x" * 129, "two words", '{"json": 1}'):
        r = client.post("/v1/trajectories", json={}, headers={"X-Request-ID": unfit})
        assert re.fullmatch(r"[0-9a-f]{32}", r.headers["x-request-id"])
        assert r.json()["request_id"] == r.headers["x-request-id"]
    # refused before the app reads the body (BodyLimits): the same id in header and problem
    r = client.post("/v1/trajectories", content=b"[" * 70_000, headers={"X-Request-ID": "big-1",
                                                                         "content-type": "application/json"})
    assert r.status_code == 413 and r.json()["request_id"] == "big-1" and r.headers["x-request-id"] == "big-1"


# --------------------------------------------------------------------------------------------------
# Metrics and /healthz
# --------------------------------------------------------------------------------------------------


def metric_lines(client) -> list[str]:
    r = client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    return r.text.splitlines()


def test_metrics_have_the_process_python_request_problem_and_queue_series(client):
    assert client.post("/v1/trajectories", json=TINY).status_code == 200
    assert client.post("/v1/trajectories", json={**TINY, "objective": "jerk"}).status_code == 200
    assert client.post("/v1/trajectories", json={"waypoints": [[0], [1]]}).status_code == 422
    for path in ("/docs", "/redoc", "/openapi.json"):
        assert client.get(path).status_code == 200
    lines = metric_lines(client)

    def value(prefix: str) -> float:
        (line,) = [line for line in lines if line.startswith(prefix + " ")]
        return float(line.rsplit(" ", 1)[1])

    assert value("process_resident_memory_bytes") > 50e6  # the server process, not its workers
    assert value("process_open_fds") > 0
    assert any(line.startswith("python_gc_objects_collected_total{") for line in lines)
    assert any(line.startswith("python_info{") for line in lines)
    for objective in ("time", "jerk"):
        assert value(f'topp_request_duration_seconds_count{{objective="{objective}",route="/v1/trajectories"}}') >= 1
    assert value('topp_problems_total{type="invalid-input"}') >= 1
    assert value("topp_pool_waiting_requests") == 0  # the queue depth, read when scraped
    assert value("topp_pool_queue_limit") == 16 and value("topp_pool_workers") == 2
    assert value("topp_pool_live_workers") == 2
    for path in ("/docs", "/redoc", "/openapi.json"):
        assert value(f'topp_requests_total{{route="{path}",status="200"}}') >= 1


def test_healthz_reports_the_service_and_solver_library_versions(client):
    r = client.get("/healthz")
    assert r.status_code == 200
    assert r.json() == {
        "status": "ok",
        "version": metadata.version("topp-service"),
        "libraries": {"toppra": metadata.version("toppra"), "pinocchio": metadata.version("pin"),
                      "casadi": metadata.version("casadi"), "numpy": metadata.version("numpy")},
    }


def test_two_workers_give_identical_answers_to_the_same_request(client, access_log):
    answers: dict[int, dict] = {}
    for _ in range(20):  # the pool hands idle workers out in turn: two requests usually suffice
        rid = request_id()
        r = client.post("/v1/trajectories", json=PANDA, headers={"X-Request-ID": rid})
        assert r.status_code == 200, r.text
        body = r.json()
        body.pop("timing_ms")
        answers.setdefault(line_of(access_log, rid)["worker_pid"], body)
        if len(answers) == 2:
            break
    assert len(answers) == 2, f"only worker(s) {sorted(answers)} answered"
    first, second = answers.values()
    assert first == second  # to the last bit: floats compared exactly


# --------------------------------------------------------------------------------------------------
# CORS
# --------------------------------------------------------------------------------------------------

ORIGIN = "https://planner.example.com"
PREFLIGHT = {"Origin": ORIGIN, "Access-Control-Request-Method": "POST",
             "Access-Control-Request-Headers": "content-type, x-request-id"}


@pytest.fixture(scope="module")
def cors_client():
    # Not entered as a context: no lifespan, so no workers (none of these requests needs one).
    return TestClient(create_app(Settings(workers=1, cors_origins=[ORIGIN])), raise_server_exceptions=False)


def test_cors_preflight_and_simple_request_with_the_setting(cors_client):
    r = cors_client.options("/v1/trajectories", headers=PREFLIGHT)
    assert r.status_code == 200
    assert r.headers["access-control-allow-origin"] == ORIGIN
    assert "POST" in r.headers["access-control-allow-methods"]
    assert {"content-type", "x-request-id"} <= {h.strip().lower()
                                                for h in r.headers["access-control-allow-headers"].split(",")}
    r = cors_client.get("/healthz", headers={"Origin": ORIGIN})
    assert r.status_code == 200 and r.headers["access-control-allow-origin"] == ORIGIN
    exposed = {h.strip().lower() for h in r.headers["access-control-expose-headers"].split(",")}
    assert exposed == {"server-timing", "x-request-id", "retry-after"}
    # another origin is not allowed
    assert "access-control-allow-origin" not in cors_client.get("/healthz", headers={"Origin": "https://evil.example"}
                                                                ).headers
    assert cors_client.options("/v1/trajectories", headers={**PREFLIGHT, "Origin": "https://evil.example"}
                               ).status_code == 400


def test_cors_is_off_without_the_setting(client):
    r = client.get("/healthz", headers={"Origin": ORIGIN})
    assert r.status_code == 200
    assert not any(h.startswith("access-control-") for h in r.headers)
    r = client.options("/v1/trajectories", headers=PREFLIGHT)
    assert r.status_code == 405 and "access-control-allow-origin" not in r.headers


def test_cors_origins_setting_is_a_json_list(monkeypatch):
    assert Settings().cors_origins == []
    monkeypatch.setenv("TOPP_CORS_ORIGINS", '["https://a.example", "https://b.example"]')
    assert Settings().cors_origins == ["https://a.example", "https://b.example"]


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "1e7"])
def test_an_idle_release_time_a_worker_cannot_wait_is_refused_at_start(monkeypatch, value):
    monkeypatch.setenv("TOPP_WORKER_IDLE_RELEASE_S", value)
    with pytest.raises(ValueError, match="worker_idle_release_s"):
        Settings()


def test_the_workers_jerk_limited_warm_up_solves_and_a_failure_of_it_only_warns(monkeypatch, caplog):
    """service.jobs.warm_up's one jerk-limited solve (a speed-up of a worker's first requests)
    answers; where it fails the worker still starts, with a warning in the log."""
    from service import jobs

    with caplog.at_level(logging.WARNING, logger="service.jobs"):
        jobs.warm_up()
    assert not [r for r in caplog.records if r.name == "service.jobs"]

    def failing(*args, **kwargs):
        raise RuntimeError("no LP solver")

    monkeypatch.setattr(jobs, "solve_trajectory", failing)
    with caplog.at_level(logging.WARNING, logger="service.jobs"):
        jobs.warm_up()
    assert [r for r in caplog.records if r.name == "service.jobs" and "warm-up solve failed" in r.getMessage()]
