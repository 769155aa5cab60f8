"""Regression tests of the faults found when the service was run as a fleet (issue 13).

Each test goes through the public behaviour: HTTP requests to the real app (TestClient, or uvicorn
on 127.0.0.1 where the connection itself matters), real spawned workers, real signals.
"""

from __future__ import annotations

import asyncio
import functools
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.workers import WorkerCrashed, WorkerLost, WorkerPool

# Job functions must be importable by name in spawned workers (see test_workers.py).
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
import _worker_jobs as pool_jobs  # noqa: E402

PROBLEM = "application/problem+json"

TINY = {"waypoints": [[0], [1]], "limits": {"velocity": 1, "acceleration": 1}}
PANDA = {
    "robot": "panda",
    "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]],
    "limits": {"acceleration": 5.0, "torque": "model"},
    "sample_period": 0.1,
}
# About 0.5 s of solving (5 000 grid points with the Panda's torque model): long enough to be
# killed in the middle.
HEAVY = {**PANDA, "gridpoints": 5_000}

# Two workers, a generous budget, a worker memory limit well above a warmed worker (~400 MB mapped)
# and output caps far above it, so that a request can run out of memory before it hits a cap.
FLEET_SETTINGS = dict(workers=2, max_queue=4, solve_timeout_s=60.0, worker_memory_mb=1024,
                      max_samples=10**9, max_output_values=10**10)


def worker_pids(parent: int) -> set[int]:
    """Live worker processes spawned by ``parent`` (not multiprocessing's resource tracker)."""
    pids = set()
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry.name}/cmdline", "rb") as f:
                cmdline = f.read()
        except OSError:
            continue
        if int(fields[1]) == parent and fields[0] != "Z" and b"spawn_main" in cmdline:
            pids.add(int(entry.name))
    return pids


def running(pid: int) -> bool:
    """The process is on a CPU or waiting for one (a worker computing), not asleep on its pipe."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "R"
    except OSError:
        return False


def wait_for(predicate, timeout: float = 60.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        assert time.monotonic() < deadline, f"{what} not reached within {timeout} s"
        time.sleep(0.005)
    return value


def metric(client, name: str) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    raise AssertionError(f"no {name} in /metrics")


class Fleet:
    """The app of this module and the pids of its workers (children of this process that were not
    there before it started: the session's shared app has workers too)."""

    def __init__(self, client: TestClient, foreign: set[int]) -> None:
        self.client, self.foreign = client, foreign

    def workers(self) -> set[int]:
        return worker_pids(os.getpid()) - self.foreign

    def idle(self, full: bool = False) -> dict:
        """A worker up (``full``: every worker) and none busy, whatever the last test did. Not waiting
        for full strength lets a replacement start while the next test runs."""
        def check():
            r = self.client.get("/readyz")
            body = r.json()
            return (r.status_code == 200 and body["busy"] == 0 and (body["status"] == "ready" or not full)
                    and body)
        return wait_for(check, what="full strength" if full else "an idle worker")

    def busy_worker(self, among: set[int]) -> int:
        """The worker of ``among`` computing a job (a replacement warming up computes too: it is not
        among the workers up when the test began)."""
        return wait_for(lambda: next((p for p in among if running(p)), None), timeout=30.0, what="a busy worker")


@pytest.fixture(scope="module")
def fleet():
    foreign = worker_pids(os.getpid())
    with TestClient(create_app(Settings(**FLEET_SETTINGS)), raise_server_exceptions=False) as c:
        yield Fleet(c, foreign)


class InThread:
    """A request in a background thread; ``response()`` joins it."""

    def __init__(self, client, body) -> None:
        self.result: dict = {}
        self.thread = threading.Thread(target=lambda: self.result.setdefault("r", post(client, body)))
        self.thread.start()

    def response(self):
        self.thread.join(120.0)
        return self.result["r"]


def post(client, body, **kw):
    return client.post("/v1/trajectories", json=body, **kw)


def problem_of(response, status: int) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM), response.headers
    body = response.json()
    assert body["status"] == status and body["detail"], body
    return body


# --------------------------------------------------------------------------------------------------
# duration / time_factor that overflow the solver's arithmetic: bounded in the schema
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({**TINY, "objective": "jerk", "duration": 1.7e308}, "duration"),
        ({**PANDA, "objective": "jerk", "time_factor": 1e308}, "time_factor"),
        ({**PANDA, "objective": "energy", "time_factor": 1e308}, "time_factor"),
        ({**TINY, "objective": "energy", "duration": 10_000.5}, "duration"),
        ({**TINY, "objective": "jerk", "time_factor": 1000.5}, "time_factor"),
    ],
    ids=["jerk-duration", "jerk-time_factor", "energy-time_factor", "duration-just-over", "time_factor-just-over"],
)
def test_overflowing_duration_or_time_factor_is_422_naming_the_field(fleet, body, field):
    problem = problem_of(post(fleet.client, body), 422)
    assert problem["pointer"] == f"/{field}"
    assert problem["detail"].startswith(f"/{field}: ")


def test_duration_and_time_factor_bounds_are_in_openapi_and_solvable(fleet):
    client = fleet.client
    props = client.get("/openapi.json").json()["components"]["schemas"]["TrajectoryRequest"]["properties"]
    duration = next(s for s in props["duration"]["anyOf"] if s.get("type") == "number")
    time_factor = next(s for s in props["time_factor"]["anyOf"] if s.get("type") == "number")
    assert duration["maximum"] == 1e4 and time_factor["maximum"] == 1e3
    # At the bounds the solver's arithmetic stays finite: an answer, not a 500.
    for extra in ({"duration": 1e4}, {"time_factor": 1e3}):
        r = post(client, {**TINY, "objective": "jerk", "sample_period": 1.0, **extra})
        assert r.status_code == 200, r.text


# --------------------------------------------------------------------------------------------------
# OpenAPI says what the service does: media types, statuses, and the request shapes it accepts
# --------------------------------------------------------------------------------------------------

PENDULUM_URDF = """<robot name="pendulum"><link name="base"/><link name="arm">
  <inertial><origin xyz="0 0 -0.5"/><mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0"
  izz="0.01"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
  <limit lower="-3" upper="3" effort="15" velocity="3"/></joint></robot>"""


def openapi(client) -> dict:
    return client.get("/openapi.json").json()


def resolve(spec: dict, schema: dict) -> dict:
    ref = schema.get("$ref")
    return spec["components"]["schemas"][ref.rsplit("/", 1)[1]] if ref else schema


def test_metrics_and_readyz_are_documented_as_served(fleet):
    c = fleet.client
    paths = openapi(c)["paths"]
    metrics = paths["/metrics"]["get"]["responses"]["200"]["content"]
    assert list(metrics) == ["text/plain"]
    assert c.get("/metrics").headers["content-type"].startswith("text/plain")
    readyz = paths["/readyz"]["get"]["responses"]
    assert set(readyz) == {"200", "503"}
    for status in ("200", "503"):  # the same body, not a problem
        assert readyz[status]["content"]["application/json"]["schema"]["$ref"].endswith("/Readiness")


def documented_robots(spec: dict) -> list:
    """One value for each shape the OpenAPI schema of ``robot`` admits: a name, each source of a
    RobotRef (name or urdf, with and without joints), and null."""
    values = []
    for member in spec["components"]["schemas"]["TrajectoryRequest"]["properties"]["robot"]["anyOf"]:
        member = resolve(spec, member)
        if member.get("type") == "string":
            values.append("double_pendulum")
        elif member.get("type") == "null":
            values.append(None)
        else:
            assert set(member["properties"]) == {"name", "urdf", "joints"}, member
            values += [{"name": "double_pendulum"}, {"name": "ur5", "joints": ["shoulder_pan_joint", "elbow_joint"]},
                       {"urdf": PENDULUM_URDF}, {"urdf": PENDULUM_URDF, "joints": ["hinge"]}]
    return values


def test_every_documented_shape_of_robot_and_gridpoints_is_accepted(fleet):
    c = fleet.client
    spec = openapi(c)
    robots = documented_robots(spec)
    assert "double_pendulum" in robots and None in robots and {"urdf": PENDULUM_URDF} in robots
    for robot in robots:
        dof = 1 if robot and "urdf" in robot else 2
        body = {"waypoints": [[0.0] * dof, [0.5] * dof], "limits": {"velocity": 1.0, "acceleration": 2.0},
                "sample_period": 0.1}
        r = post(c, body if robot is None else {**body, "robot": robot})
        assert r.status_code == 200, (robot, r.text)
    gridpoints = next(m for m in spec["components"]["schemas"]["TrajectoryRequest"]["properties"]["gridpoints"]["anyOf"]
                      if m.get("type") == "integer")
    # JSON Schema's "integer" admits 97.0: so does the service.
    for value in (97, 97.0, float(gridpoints["minimum"] + 1)):
        r = post(c, {**TINY, "gridpoints": value})
        assert r.status_code == 200, (value, r.text)
        assert r.json()["solver"]["gridpoints"] == int(value)


@pytest.mark.parametrize(
    ("robot", "message"),
    [(5, "robot must be a built-in name"), ("", "robot name must not be empty"),
     ({"name": "panda", "urdf": "<robot/>"}, "give exactly one of 'name'"), ({"nme": "panda"}, "Extra inputs")],
)
def test_robot_validation_messages_are_kept(fleet, robot, message):
    problem = problem_of(post(fleet.client, {**TINY, "robot": robot}), 422)
    assert problem["pointer"].startswith("/robot") and message in problem["detail"], problem


@pytest.mark.parametrize("value", [97.5, 2.5])
def test_fractional_gridpoints_is_422_naming_the_field(fleet, value):
    problem = problem_of(post(fleet.client, {**TINY, "gridpoints": value}), 422)
    assert problem["pointer"] == "/gridpoints"
    assert problem["detail"] == f"/gridpoints: must be a whole number (an integer), got {value!r}"


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_pages_reference_only_assets_the_service_serves(fleet, page):
    """/docs and /redoc were blank without internet (their assets came from a CDN)."""
    import re

    c = fleet.client
    r = c.get(page)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "http://" not in r.text and "https://" not in r.text
    urls = re.findall(r"""(?:src|href|spec-url)=["']([^"']+)["']|url: *'([^']+)'""", r.text)
    urls = [a or b for a, b in urls]
    assert "/openapi.json" in urls and len(urls) >= 3, urls
    for url in urls:
        assert url.startswith("/") and not url.startswith("//"), url  # on this host
        asset = c.get(url)
        assert asset.status_code == 200 and len(asset.content) > 100, url


def test_an_answer_over_the_byte_cap_is_refused_before_it_is_built_giving_the_period_that_fits():
    """A 215-byte request gave a 69 MB answer: the uncompressed body is bounded by
    TOPP_MAX_RESPONSE_BYTES, estimated from the samples before encoding (here 200 kB).

    Its own app, started before the tests below kill the fleet's workers: started after them, its
    worker's warm-up shared the CPU with the fleet's replacements and took 12 s instead of 3."""
    body = {"robot": "panda", "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]],
            "limits": {"acceleration": 5.0}, "sample_period": 1e-4}
    with TestClient(create_app(Settings(workers=1, max_response_bytes=200_000))) as client:
        refused = client.post("/v1/trajectories", json=body)
        assert refused.status_code == 422 and refused.json()["pointer"] == "/sample_period", refused.text
        detail = refused.json()["detail"]
        assert "at most 200000 bytes" in detail
        period = float(detail.rsplit(">= ", 1)[1])
        answered = client.post("/v1/trajectories", json={**body, "sample_period": period * 1.001},
                               headers={"accept-encoding": "identity"})
        assert answered.status_code == 200, answered.text
        assert len(answered.content) <= 200_000  # the estimate bounds the real body


# --------------------------------------------------------------------------------------------------
# Workers that die: noticed while idle, retried once when killed during a solve, memory-limited
# --------------------------------------------------------------------------------------------------


def test_idle_worker_death_is_noticed_within_1s_and_replaced_while_readyz_stays_200(fleet):
    c = fleet.client
    fleet.idle(full=True)
    restarts = metric(c, "topp_pool_worker_restarts")
    victim, survivor = sorted(fleet.workers())
    os.kill(victim, signal.SIGKILL)
    killed = time.monotonic()
    statuses = []
    # No solve request from here on: the pool finds the dead worker by itself.
    while metric(c, "topp_pool_worker_restarts") == restarts:
        statuses.append(c.get("/readyz").status_code)
        assert time.monotonic() - killed < 1.0, "the dead worker was not noticed within 1 s"
    while (r := c.get("/readyz")).json()["status"] != "ready":
        statuses.append(r.status_code)
        assert time.monotonic() - killed < 60.0, r.json()
    assert set(statuses) <= {200}, statuses  # one worker was up all along
    assert r.json()["workers"] == 2
    workers = fleet.workers()
    assert victim not in workers and survivor in workers and len(workers) == 2


def test_worker_killed_during_a_solve_is_retried_on_a_fresh_worker(fleet):
    c = fleet.client
    fleet.idle(full=True)
    up = fleet.workers()
    retries = metric(c, "topp_pool_crash_retries")
    request = InThread(c, HEAVY)
    os.kill(fleet.busy_worker(up), signal.SIGKILL)
    r = request.response()
    assert r.status_code == 200, r.text
    assert r.json()["check"]["feasible"] is True
    assert metric(c, "topp_pool_crash_retries") == retries + 1


def test_request_that_exhausts_worker_memory_is_422_naming_the_limit(fleet):
    c = fleet.client
    fleet.idle()
    restarts = metric(c, "topp_pool_worker_restarts")
    # 2e8 samples of a 2 s motion: gigabytes of arrays, within the (raised) output caps.
    problem = problem_of(post(c, {**TINY, "sample_period": 1e-8}), 422)
    assert problem["type"].endswith("cap-exceeded")
    assert "1024 MB" in problem["detail"] and "sample_period" in problem["detail"]
    assert problem["details"] == {"budget": "memory_mb", "cap": 1024}
    # The worker is replaced (a failed allocation may leave native state half-built), not left broken.
    assert metric(c, "topp_pool_worker_restarts") == restarts + 1


def test_pool_retries_a_crashed_job_once_then_reports_the_crash():
    async def scenario():
        async with WorkerPool(2, 0, crash_retries=1) as pool:
            with pytest.raises(WorkerCrashed) as info:
                await pool.run(pool_jobs.exit_hard, 3, timeout=30)
            assert info.value.exitcode == 3
            assert pool.retries == 1 and pool.restarts == 2

    asyncio.run(scenario())


def test_pool_retry_without_a_worker_in_the_remaining_budget_is_worker_lost():
    async def scenario():
        # A replacement needs 1 s to start; the job's budget is 0.3 s.
        async with WorkerPool(1, 0, initializer=functools.partial(time.sleep, 1.0), crash_retries=1) as pool:
            with pytest.raises(WorkerLost) as info:
                await pool.run(pool_jobs.exit_hard, 3, timeout=0.3)
            assert info.value.exitcode == 3 and info.value.retry_after >= 1
            assert "retry after" in str(info.value)

    asyncio.run(scenario())


def test_second_crash_of_the_same_request_is_422_solver_crashed(fleet):
    c = fleet.client
    fleet.idle(full=True)
    up = fleet.workers()
    request = InThread(c, HEAVY)
    first = fleet.busy_worker(up)
    os.kill(first, signal.SIGKILL)
    os.kill(fleet.busy_worker(up - {first}), signal.SIGKILL)  # the retry's worker
    problem = problem_of(request.response(), 422)
    assert problem["type"].endswith("solver-crashed")
    assert problem["pointer"] == ""


# --------------------------------------------------------------------------------------------------
# The image (no Docker engine here: the Dockerfile is read for its essentials)
# --------------------------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    lines = [line.strip() for line in text.splitlines()]
    return [tuple(line.split(None, 1)) for line in lines if line and not line.startswith("#")]


def test_dockerfile_has_libgomp_a_numeric_user_and_caches_in_tmp():
    instructions = dockerfile_instructions()
    runs = " ".join(arg for op, arg in instructions if op == "RUN")
    assert "apt-get install" in runs and "libgomp1" in runs  # Pinocchio's wheel links libgomp.so.1
    users = [arg for op, arg in instructions if op == "USER"]
    assert users and users[-1].split(":")[0] == "10001"  # numeric: runAsNonRoot can check it
    env = " ".join(arg for op, arg in instructions if op == "ENV")
    for variable in ("MPLCONFIGDIR", "XDG_CACHE_HOME", "HOME"):
        assert f"{variable}=/tmp" in env, variable
    # Meshes go, the URDFs of the built-in robots stay.
    from core.robots import BUILTIN_ROBOTS

    assert "! -name '*.urdf'" in runs and all(r.urdf.endswith(".urdf") for r in BUILTIN_ROBOTS.values())


def test_dockerignore_keeps_the_context_to_what_the_image_copies():
    patterns = [line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()
                if line.strip() and not line.startswith("#")]
    assert patterns[0] == "*"  # everything out (.venv, .git, caches, tests) ...
    back_in = {p[1:].rstrip("/") for p in patterns if p.startswith("!")}
    copied = set()
    for op, arg in dockerfile_instructions():
        if op == "COPY":
            copied.update(arg.split()[:-1])
    assert copied and copied <= back_in, (copied, back_in)  # ... but what the Dockerfile copies
    assert not any(p.startswith((".venv", ".git", "tests")) for p in back_in)
