"""Regression tests of the faults found when the service was run as a fleet (issue 13).

Each test goes through the public behaviour: HTTP requests to the real app (TestClient, or uvicorn
on 127.0.0.1 where the connection itself matters), real spawned workers, real signals.
"""

from __future__ import annotations

import pytest

PROBLEM = "application/problem+json"

TINY = {"waypoints": [[0], [1]], "limits": {"velocity": 1, "acceleration": 1}}
PANDA = {
    "robot": "panda",
    "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]],
    "limits": {"acceleration": 5.0, "torque": "model"},
    "sample_period": 0.1,
}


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
def test_overflowing_duration_or_time_factor_is_422_naming_the_field(client, body, field):
    problem = problem_of(post(client, body), 422)
    assert problem["pointer"] == f"/{field}"
    assert problem["detail"].startswith(f"/{field}: ")


def test_duration_and_time_factor_bounds_are_in_openapi_and_solvable(client):
    props = client.get("/openapi.json").json()["components"]["schemas"]["TrajectoryRequest"]["properties"]
    duration = next(s for s in props["duration"]["anyOf"] if s.get("type") == "number")
    time_factor = next(s for s in props["time_factor"]["anyOf"] if s.get("type") == "number")
    assert duration["maximum"] == 1e4 and time_factor["maximum"] == 1e3
    # At the bounds the solver's arithmetic stays finite: an answer, not a 500.
    for extra in ({"duration": 1e4}, {"time_factor": 1e3}):
        r = post(client, {**TINY, "objective": "jerk", "sample_period": 1.0, **extra})
        assert r.status_code == 200, r.text
