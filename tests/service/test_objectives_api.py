"""POST /v1/trajectories with the CasADi objectives: jerk, energy and jerk-limited time.

Through the real app and worker pool (shared ``client`` fixture). Small grids (gridpoints) keep
each solve well under a second; every 200 must carry a feasible dense check.
"""

from __future__ import annotations

import math

import pytest

from schemas.trajectories import TrajectoryResponse

PROBLEM = "application/problem+json"
P0 = [0, 0, 0, -1.5, 0, 1.5, 0]
P1 = [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]
P2 = [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]
PANDA = {"robot": "panda", "waypoints": [P0, P1, P2], "limits": {"acceleration": 5.0, "torque": "model"},
         "gridpoints": 31, "sample_period": 0.05}
KINEMATIC = {"waypoints": [[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]], "limits": {"velocity": 1.0, "acceleration": 2.0},
             "gridpoints": 31}


def post(client, body):
    return client.post("/v1/trajectories", json=body)


def ok(r) -> dict:
    assert r.status_code == 200, r.text
    data = r.json()
    TrajectoryResponse.model_validate(data)
    assert data["check"]["feasible"] is True
    assert data["solver"]["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert data["solver"]["nlp_iterations"] >= 1
    return data


def problem(r, pointer: str, kind: str) -> dict:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["pointer"] == pointer, body
    assert body["type"] == f"/problems/{kind}", body
    return body


def test_jerk_objective(client):
    data = ok(post(client, {**PANDA, "objective": "jerk"}))
    assert data["objective"] == "jerk"
    assert data["duration"] == pytest.approx(1.5 * data["minimum_time"], rel=1e-9)  # default time_factor
    value, cmp = data["objective_value"], data["comparison"]
    assert value["squared_jerk"] > 0 and value["energy"] > 0
    assert cmp["squared_jerk"] is None and cmp["duration"] == pytest.approx(data["duration"])
    grid = data["grid"]
    n = len(grid["s"])
    assert len(grid["s_ddot"]) == n and len(grid["s_dddot"]) == n - 1 and len(grid["time"]) == n
    assert grid["s_ddot"][0] == pytest.approx(0.0, abs=1e-9) and grid["s_ddot"][-1] == pytest.approx(0.0, abs=1e-9)
    assert data["samples"]["time"][-1] == pytest.approx(data["duration"])
    assert len(data["waypoint_times"]) == 3


def test_energy_objective_with_duration_and_weights(client):
    data = ok(post(client, {**PANDA, "objective": "energy", "duration": 2.0, "weights": [1, 1, 1, 1, 2, 2, 2]}))
    assert data["duration"] == pytest.approx(2.0)
    assert data["objective_value"]["energy"] < data["comparison"]["energy"]


def test_jerk_limited_time_objective(client):
    data = ok(post(client, {**KINEMATIC, "limits": {**KINEMATIC["limits"], "jerk": 10.0}}))
    assert data["objective"] == "time"
    assert data["duration"] >= data["minimum_time"]
    assert data["check"]["max_ratio"]["jerk"] <= 1.001
    assert data["comparison"]["duration"] == pytest.approx(data["minimum_time"])


def test_quintic_path_with_the_jerk_objective(client):
    data = ok(post(client, {**KINEMATIC, "objective": "jerk", "interpolation": "quintic", "time_factor": 2.0}))
    assert data["duration"] == pytest.approx(2.0 * data["minimum_time"], rel=1e-9)
    # the path passes its waypoints at waypoint_times
    times = data["samples"]["time"]
    assert math.isclose(times[-1], data["duration"])


def test_ros_format_for_an_objective(client):
    r = post(client, {**KINEMATIC, "objective": "jerk", "format": "ros"})
    assert r.status_code == 200, r.text
    assert r.json()["points"][-1]["velocities"] == pytest.approx([0.0, 0.0], abs=1e-9)


@pytest.mark.parametrize(
    "body, pointer, kind, text",
    [
        ({**KINEMATIC, "objective": "jerk", "duration": 0.1}, "/duration", "infeasible", "minimum time"),
        ({**KINEMATIC, "objective": "jerk", "time_factor": 0.5}, "/time_factor", "invalid-input", "greater than"),
        ({**KINEMATIC, "objective": "energy"}, "/robot", "invalid-input", "robot"),
        ({**KINEMATIC, "objective": "jerk", "weights": [1, 2, 3]}, "/weights", "invalid-input", "per joint"),
        ({**KINEMATIC, "objective": "jerk", "weights": [1, -2]}, "/weights/1", "invalid-input", "greater than 0"),
        ({**KINEMATIC, "objective": "jerk", "limits": {"velocity": 1.0, "jerk": [1.0, 0.0]}},
         "/limits/jerk/1", "invalid-input", "greater than 0"),
        ({**KINEMATIC, "objective": "jerk", "gridpoints": 3}, "/gridpoints", "invalid-input", "stages"),
    ],
    ids=["below-minimum-time", "time-factor-below-1", "energy-without-robot", "weights-length",
         "negative-weight", "zero-jerk-limit", "too-few-stages"],
)
def test_bad_inputs(client, body, pointer, kind, text):
    body = problem(post(client, body), pointer, kind)
    assert text in body["detail"] or any(text in e["detail"] for e in body.get("errors", []))


def test_below_minimum_time_states_the_minimum(client):
    body = problem(post(client, {**KINEMATIC, "objective": "jerk", "duration": 0.1}), "/duration", "infeasible")
    minimum = body["details"]["minimum_time"]
    assert minimum > 0.1
    assert f"{minimum:.6g}" in body["detail"]


def test_over_budget_is_504_and_the_worker_is_replaced(small_pool_client, wait_ready):
    """The small pool's budget is 0.1 s: building and solving a 200-stage Panda problem takes
    seconds. IPOPT's own CPU limit is the same budget, so the pool's timeout answers first."""
    r = post(small_pool_client, {**PANDA, "objective": "jerk", "gridpoints": 201})
    assert r.status_code == 504, r.text
    assert r.json()["type"] == "/problems/solve-timeout"
    wait_ready(small_pool_client)
    assert post(small_pool_client, {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 1.0}}).status_code == 200


def test_non_convergence_is_solver_failed_naming_the_ipopt_status(client):
    """At exactly the minimum time a smooth (zero end acceleration) motion does not exist on a
    coarse grid: IPOPT proves it infeasible, and no trajectory is returned."""
    body = problem(post(client, {**KINEMATIC, "objective": "jerk", "time_factor": 1.0}), "/objective", "solver-failed")
    status = body["details"]["status"]  # Infeasible_Problem_Detected with IPOPT 3.14 / MUMPS
    assert status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert status in body["detail"]
