"""A small synchronous client of topp-service (httpx; orjson for the answers where it is installed);
imports nothing of the solver stack.

    from service.client import Client, Problem

    with Client("http://127.0.0.1:8000", retries=3) as topp:
        answer = topp.solve({"robot": "panda", "waypoints": [...]})
        answer.duration, answer.samples.positions, answer.check["max_ratio"]

``solve`` (POST /v1/trajectories), ``solve_ros`` (the same, in the ROS JointTrajectory shape),
``profile`` (POST /v1/profiles), ``batch`` (POST /v1/trajectories/batch, where the server has
it), ``robots`` and ``robot`` (GET /v1/robots[/name]). Answers are dataclasses of the fields this
client knows; fields a newer server adds are ignored by them and kept in ``raw``. An answer other
than 200 raises ``Problem``, carrying the problem+json (type, title, status, detail, pointer,
errors, details). With ``retries=N``, a 503 (all workers busy) is retried up to N times after its
Retry-After (at most ``max_wait`` s each).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar
from urllib.parse import quote

import httpx

try:  # ~6x the standard library's speed on a large answer (a 5 MB trajectory: ~30 ms for ~200 ms)
    from orjson import loads as _loads
except ImportError:  # the client copied where only httpx is installed
    from json import loads as _loads

__all__ = ["Client", "Problem", "Profile", "Robot", "RosTrajectory", "Samples", "Trajectory"]

T = TypeVar("T")


def _known(cls: type[T], data: dict[str, Any], **nested: Any) -> T:
    """``cls`` from the keys of ``data`` it declares (others ignored), ``raw`` the whole of it."""
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    values = {k: v for k, v in data.items() if k in names and k not in nested}
    if "raw" in names:
        values["raw"] = data
    return cls(**values, **nested)


@dataclass(frozen=True)
class Samples:
    """The trajectory at the sample times: ``time`` (s), per sample one value per joint of
    ``positions`` (rad or m), ``velocities``, ``accelerations``, ``jerks``; ``torques`` (N m)
    with a robot model."""

    time: list[float]
    positions: list[list[float]]
    velocities: list[list[float]]
    accelerations: list[list[float]]
    jerks: list[list[float]]
    torques: list[list[float]] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Samples:
        return _known(cls, data)


@dataclass(frozen=True)
class Trajectory:
    """An answer of POST /v1/trajectories (see the README's answer table for every field)."""

    objective: str
    duration: float
    joint_names: list[str]
    samples: Samples
    check: dict[str, Any]
    waypoint_times: list[float] = field(default_factory=list)
    limits_applied: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, Any] | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trajectory:
        return _known(cls, data, samples=Samples.from_dict(data["samples"]))


@dataclass(frozen=True)
class Profile:
    """An answer of POST /v1/profiles: the piecewise polynomial (``breakpoints`` s, ``coefficients``
    piece x joint x ascending powers of the local time) and its samples."""

    profile: str
    duration: float
    joint_names: list[str]
    breakpoints: list[float]
    coefficients: list[list[list[float]]]
    samples: Samples
    check: dict[str, Any]
    segments: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Profile:
        return _known(cls, data, samples=Samples.from_dict(data["samples"]))


@dataclass(frozen=True)
class RosTrajectory:
    """trajectory_msgs/JointTrajectory as JSON: ``points`` with positions, velocities,
    accelerations, effort and time_from_start {sec, nanosec}."""

    joint_names: list[str]
    points: list[dict[str, Any]]
    header: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RosTrajectory:
        return _known(cls, data)


@dataclass(frozen=True)
class Robot:
    """A built-in model: joints and their limits (None where the model declares none)."""

    name: str
    dof: int
    joint_names: list[str]
    position_lower: list[float | None] = field(default_factory=list)
    position_upper: list[float | None] = field(default_factory=list)
    velocity_limit: list[float | None] = field(default_factory=list)
    acceleration_limit: list[float | None] = field(default_factory=list)
    jerk_limit: list[float | None] = field(default_factory=list)
    effort_limit: list[float | None] = field(default_factory=list)
    description: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Robot:
        return _known(cls, data)


class Problem(Exception):
    """An answer other than 200: the service's problem+json (RFC 9457). ``pointer`` names the
    offending request field (a JSON pointer, "" for the whole request), ``errors`` every field error
    of a validation failure, ``details`` the structured figures (limit, joint, s, ...);
    ``retry_after`` (s) of a 503."""

    def __init__(self, status: int, body: dict[str, Any], retry_after: float | None = None) -> None:
        self.status = status
        self.type: str = body.get("type", "about:blank")
        self.title: str = body.get("title", "")
        self.detail: str = body.get("detail", "")
        self.pointer: str | None = body.get("pointer")
        self.errors: list[dict[str, str]] = body.get("errors") or []
        self.details: dict[str, Any] = body.get("details") or {}
        self.retry_after = retry_after
        self.body = body
        super().__init__(f"{status} {self.type}: {self.detail}" + (f" (at {self.pointer})" if self.pointer else ""))


class Client:
    """Client of one topp-service at ``base_url``. ``timeout``: s per request (a solve may take the
    server's budget, 10 s by default). ``retries``: how many times a 503 is retried after its
    Retry-After, each wait at most ``max_wait`` s. ``http``: an httpx.Client to use instead of
    one of its own (e.g. a test's), kept open by ``close``."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        timeout: float = 30.0,
        retries: int = 0,
        max_wait: float = 30.0,
        http: httpx.Client | None = None,
    ) -> None:
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.retries, self.max_wait = retries, max_wait
        self._own = http is None
        self._http = http if http is not None else httpx.Client(base_url=base_url, timeout=timeout)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._own:
            self._http.close()

    # -- the routes ------------------------------------------------------------------------------

    def solve(self, body: dict[str, Any]) -> Trajectory:
        """POST /v1/trajectories: the trajectory along the request's path (JSON format)."""
        return Trajectory.from_dict(self._call("POST", "/v1/trajectories", {**body, "format": "json"}))

    def solve_ros(self, body: dict[str, Any]) -> RosTrajectory:
        """POST /v1/trajectories answered as a ROS trajectory_msgs/JointTrajectory."""
        return RosTrajectory.from_dict(self._call("POST", "/v1/trajectories", {**body, "format": "ros"}))

    def profile(self, body: dict[str, Any]) -> Profile:
        """POST /v1/profiles: a classical time scaling."""
        return Profile.from_dict(self._call("POST", "/v1/profiles", body))

    def batch(self, bodies: list[dict[str, Any]]) -> list[Trajectory | Problem]:
        """POST /v1/trajectories/batch: one result per request, in order, a ``Problem`` for each
        that failed. A server without the batch route answers 404, raised as ``Problem``."""
        results = self._call("POST", "/v1/trajectories/batch", {"requests": list(bodies)})["results"]
        return [Trajectory.from_dict(r["body"]) if r.get("status", 200) == 200 and "body" in r
                else Problem(int(r.get("status", 422)), r.get("problem") or {}) for r in results]

    def robots(self) -> list[Robot]:
        """GET /v1/robots: the built-in models."""
        return [Robot.from_dict(r) for r in self._call("GET", "/v1/robots")["robots"]]

    def robot(self, name: str) -> Robot:
        """GET /v1/robots/{name}; an unknown name raises ``Problem`` (404)."""
        return Robot.from_dict(self._call("GET", f"/v1/robots/{quote(name, safe='')}"))

    # -- the wire --------------------------------------------------------------------------------

    def _call(self, method: str, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        attempt = 0
        while True:
            response = self._http.request(method, path, json=body)
            if response.status_code == 200:
                return _loads(response.content)
            problem = _problem(response)
            if problem.status != 503 or attempt >= self.retries:
                raise problem
            attempt += 1
            time.sleep(min(problem.retry_after if problem.retry_after is not None else 1.0, self.max_wait))


def _problem(response: httpx.Response) -> Problem:
    retry_after = None
    header = response.headers.get("retry-after")
    if header is not None:
        try:
            retry_after = max(0.0, float(header))
        except ValueError:  # an HTTP date: not sent by this service
            retry_after = None
    try:
        body = _loads(response.content)
    except ValueError:
        body = None
    if not isinstance(body, dict):
        body = {"title": response.reason_phrase, "detail": response.text[:500]}
    return Problem(response.status_code, body, retry_after)
