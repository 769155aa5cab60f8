"""Limits that mean something: model defaults, published limits, scaling factors, limits_applied.

A robot is never held to its velocity limits alone: with neither an acceleration nor a torque
limit given, the model's published acceleration limits and its effort limits apply, and the answer
lists every limit that ``check.feasible`` vouches for.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from core import robots
from tests.planner_paths import polyline

PANDA_ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
PANDA_JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
PANDA_EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
TOLERANCE = 1e-3  # core.verify's


def post(client, body):
    return client.post("/v1/trajectories", json=body)


def ok(response) -> dict:
    assert response.status_code == 200, response.text
    return response.json()


def problem(response, pointer: str) -> dict:
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["pointer"] == pointer, body
    return body


@pytest.fixture(scope="module")
def panda():
    return robots.load_builtin("panda")


@pytest.fixture(scope="module")
def planner_path(panda):
    return polyline(48, panda.position_lower, panda.position_upper, seed=1)  # the shared app caps 50


def test_a_robot_without_limits_is_held_to_its_published_acceleration_and_effort_limits(client, panda, planner_path):
    """The safety defect: a planner path with no limits was answered with 1.7e5 rad/s^2
    and 214 kN m called feasible. Checked here on the samples, independently of the service:
    torques by Pinocchio's own RNEA, accelerations by finite differences of the velocities."""
    body = ok(post(client, {"robot": "panda", "waypoints": planner_path.tolist(), "sample_period": 0.002}))
    applied = body["limits_applied"]
    assert applied["acceleration"] == {"value": PANDA_ACCELERATION, "source": ["default"] * 7, "scale": 1.0}
    assert applied["torque"] == {"value": PANDA_EFFORT, "source": ["default"] * 7}
    assert applied["velocity"]["source"] == ["default"] * 7 and set(applied) >= {"position"}
    assert body["check"]["feasible"] and body["check"]["max_ratio"]["acceleration"] > 0.99  # it binds

    samples = body["samples"]
    q, qd, qdd = (np.array(samples[k]) for k in ("positions", "velocities", "accelerations"))
    model, data = panda.model, panda.model.createData()
    tau = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    assert np.max(np.abs(tau) / PANDA_EFFORT) <= 1 + TOLERANCE
    np.testing.assert_allclose(tau, np.array(samples["torques"]), atol=1e-6 * np.max(np.abs(tau)))
    fd = np.diff(qd, axis=0) / np.diff(samples["time"])[:, None]  # mean acceleration between samples
    assert np.max(np.abs(fd) / PANDA_ACCELERATION) <= 1 + TOLERANCE


@pytest.mark.parametrize("objective", ["jerk", "energy"])
def test_every_objective_gets_the_model_limits(client, objective):
    waypoints = [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]]
    body = ok(post(client, {"robot": "panda", "waypoints": waypoints, "objective": objective}))
    assert body["limits_applied"]["torque"]["source"] == ["default"] * 7
    assert body["limits_applied"]["acceleration"]["value"] == PANDA_ACCELERATION
    assert {"acceleration", "torque"} <= set(body["check"]["max_ratio"])


def test_an_acceleration_limit_given_replaces_the_defaults(client):
    body = ok(post(client, {"robot": "ur5", "waypoints": [[0] * 6, [0.5] * 6], "limits": {"acceleration": 2.0}}))
    assert set(body["limits_applied"]) == {"velocity", "acceleration", "position"}
    assert body["limits_applied"]["acceleration"]["source"] == ["request"] * 6


def test_published_limits_are_served_and_read_with_model(client):
    robot = client.get("/v1/robots/panda").json()
    assert robot["acceleration_limit"] == PANDA_ACCELERATION and robot["jerk_limit"] == PANDA_JERK
    assert client.get("/v1/robots/ur5").json()["acceleration_limit"] == [None] * 6
    body = ok(post(client, {"robot": "panda",
                            "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]],
                            "limits": {"acceleration": "model", "torque": "model"}}))
    assert body["limits_applied"]["acceleration"]["source"] == ["model"] * 7
    detail = problem(post(client, {"robot": "ur5", "waypoints": [[0] * 6, [0.5] * 6],
                                   "limits": {"acceleration": "model"}}), "/limits/acceleration")["detail"]
    assert "shoulder_pan_joint" in detail and "give limits.acceleration as numbers" in detail
    problem(post(client, {"waypoints": [[0], [1]], "limits": {"velocity": 1, "jerk": "model"}}), "/limits/jerk")


def test_a_robot_with_neither_acceleration_nor_effort_limits_is_refused(client):
    detail = problem(post(client, {"robot": "double_pendulum", "waypoints": [[0, 0], [1, 1]],
                                   "limits": {"velocity": 1.0}}), "/limits")["detail"]
    assert "['joint1', 'joint2']" in detail and "limits.acceleration or limits.torque" in detail


def test_scaling_factors_scale_velocity_and_acceleration_as_moveit_does(client):
    """One joint, 1 rad at rest to rest: the trapezoid T = D / v + v / a with the scaled limits."""
    base = {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 1.0, "acceleration": 2.0}}
    body = ok(post(client, {**base, "max_velocity_scaling_factor": 0.5, "max_acceleration_scaling_factor": 0.5}))
    assert body["duration"] == pytest.approx(1.0 / 0.5 + 0.5 / 1.0, rel=1e-3)
    assert body["limits_applied"]["velocity"] == {"value": [0.5], "source": ["request"], "scale": 0.5}
    assert body["limits_applied"]["acceleration"] == {"value": [1.0], "source": ["request"], "scale": 0.5}
    jerk = ok(post(client, {**base, "limits": {**base["limits"], "jerk": 50.0}, "max_velocity_scaling_factor": 0.5}))
    assert jerk["limits_applied"]["jerk"] == {"value": [50.0], "source": ["request"]}


@pytest.mark.parametrize("name", ["max_velocity_scaling_factor", "max_acceleration_scaling_factor"])
@pytest.mark.parametrize("value", [0.0, -0.5, 1.5])
def test_a_scaling_factor_outside_zero_one_is_refused(client, name, value):
    problem(post(client, {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 1.0, "acceleration": 2.0},
                          name: value}), f"/{name}")


def test_a_velocity_factor_with_no_velocity_limit_is_refused(client):
    detail = problem(post(client, {"waypoints": [[0.0], [1.0]], "limits": {"acceleration": 2.0},
                                   "max_velocity_scaling_factor": 0.5}), "/max_velocity_scaling_factor")
    assert "limits.velocity" in detail["detail"]


def test_an_acceleration_factor_with_no_acceleration_limit_is_refused(client):
    detail = problem(post(client, {"robot": "ur5", "waypoints": [[0] * 6, [0.5] * 6],
                                   "max_acceleration_scaling_factor": 0.5}), "/max_acceleration_scaling_factor")
    assert "limits.acceleration" in detail["detail"]
