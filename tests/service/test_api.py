"""The public HTTP API (DESIGN.md, "Public API contract (v1)") exercised through the real app.

Every request goes through FastAPI, the body-size middleware, validation, the worker pool (real
spawned processes) and back, so these tests see what a client sees: status codes, media types,
problem+json bodies with JSON pointers, and the numbers of a solved trajectory.
"""

from __future__ import annotations

import copy
import json
import math
import random
import re
import threading
import time

import numpy as np
import pytest

from schemas.trajectories import TrajectoryResponse

PROBLEM = "application/problem+json"
ROS = "application/x-ros-joint-trajectory+json"
ROBOTS = {"panda": 7, "ur5": 6, "ur10": 6, "kinova": 6, "double_pendulum": 2}
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
UR5_SUBSET = ["shoulder_pan_joint", "elbow_joint", "wrist_1_joint"]

P0 = [0, 0, 0, -1.5, 0, 1.5, 0]
P1 = [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]
P2 = [0.9, 0.5, 0.3, -1.0, 0.2, 1.8, 0.8]

# The request of DESIGN.md, verbatim.
DESIGN_EXAMPLE = {
    "robot": "panda",
    "waypoints": [P0, P1],
    "knots": None,
    "interpolation": "cubic",
    "limits": {"velocity": None, "acceleration": 5.0, "jerk": None, "torque": "model"},
    "objective": "time",
    "duration": None,
    "time_factor": 1.5,
    "start_path_velocity": 0.0,
    "end_path_velocity": 0.0,
    "gridpoints": None,
    "sample_period": 0.01,
}
KINEMATIC = {"waypoints": [[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]], "limits": {"velocity": 1.0, "acceleration": 2.0}}
SMALL = {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 1.0, "acceleration": 2.0}}
# Well over the small pool's 0.1 s budget: 20 000 grid points with the torque model of the panda
# (about 0.5 s of solving and checking).
HEAVY = {"robot": "panda", "waypoints": [P0, P1, P2], "limits": {"acceleration": 5.0, "torque": "model"},
         "gridpoints": 20_000}

# A hanging pendulum: mass 2 kg with its centre 0.5 m below a hinge about y, so
# tau = (I_yy + m l^2) q'' + m g l sin(q).
PENDULUM_URDF = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0 0 -0.5"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="15" velocity="3"/>
  </joint>
</robot>"""


def post(client, body, **kw):
    """POST a trajectory request; the solver's grid is asked for (include_grid), as most tests here
    check it (test_the_grid_is_in_the_answer_only_when_asked checks the default)."""
    return client.post("/v1/trajectories", json={"include_grid": True, **body}, **kw)


def post_raw(client, text: str | bytes, content_type: str = "application/json"):
    return client.post("/v1/trajectories", content=text, headers={"content-type": content_type})


def ok(response) -> dict:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    if "objective" in body:  # exactly the documented fields (unknown keys forbidden)
        TrajectoryResponse.model_validate(body)
    return body


def assert_problem(response, status: int | None = None) -> dict:
    """An RFC 9457 problem details answer; returns its body."""
    assert 400 <= response.status_code < 500, (response.status_code, response.text)
    if status is not None:
        assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM), response.headers
    body = response.json()
    for key in ("type", "title", "status", "detail"):
        assert key in body, body
    assert body["status"] == response.status_code
    assert isinstance(body["detail"], str) and body["detail"]
    return body


def assert_problem_5xx(response, status: int) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM)
    body = response.json()
    for key in ("type", "title", "status", "detail"):
        assert key in body, body
    assert body["status"] == status
    return body


def with_(base: dict, **changes) -> dict:
    body = copy.deepcopy(base)
    body.update(changes)
    return body


def assert_valid_trajectory(data: dict, waypoints, sample_period: float) -> None:
    """Invariants of every 200 answer of POST /v1/trajectories."""
    assert data["objective"] == "time"
    check = data["check"]
    assert check["feasible"] is True, check
    assert check["max_ratio"], check
    for quantity, ratio in check["max_ratio"].items():
        assert ratio <= 1.001, (quantity, ratio)

    duration = data["duration"]
    assert duration > 0
    samples = data["samples"]
    t = np.array(samples["time"])
    assert t[0] == 0.0
    assert t[-1] == duration  # the exact final time is always a sample
    steps = np.diff(t)
    np.testing.assert_allclose(steps[:-1], sample_period, rtol=0, atol=1e-9)
    assert 0 < steps[-1] <= sample_period + 1e-9

    n = len(data["joint_names"])
    q = np.array(samples["positions"])
    assert q.shape == (len(t), n)
    for key in ("velocities", "accelerations", "jerks"):
        assert np.array(samples[key]).shape == (len(t), n), key
    np.testing.assert_allclose(q[0], waypoints[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(q[-1], waypoints[-1], rtol=0, atol=1e-9)
    # rest to rest by default
    np.testing.assert_allclose(np.array(samples["velocities"])[[0, -1]], 0.0, atol=1e-6)

    grid = data["grid"]
    s = np.array(grid["s"])
    assert s[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(s) > 0)
    chord = np.linalg.norm(np.diff(np.asarray(waypoints, float), axis=0), axis=1).sum()
    assert s[-1] == pytest.approx(chord, rel=1e-12)  # default knots: cumulative chord length
    assert len(grid["s_dot"]) == len(s)
    assert len(grid["s_ddot"]) == len(s) - 1
    assert np.all(np.array(grid["s_dot"]) >= 0)

    wt = np.array(data["waypoint_times"])
    assert len(wt) == len(waypoints)
    assert wt[0] == 0.0 and np.all(np.diff(wt) > 0)
    assert wt[-1] == pytest.approx(duration, rel=1e-12)


# --------------------------------------------------------------------------------------------------
# 1. Routes
# --------------------------------------------------------------------------------------------------


def test_healthz(client):
    r = client.get("/healthz")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"  # and the versions (test_operations)


def test_readyz(client, api_settings):
    r = client.get("/readyz")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ready"
    assert body["workers"] == api_settings.workers


def test_robots_list(client):
    r = client.get("/v1/robots")
    assert r.status_code == 200
    listed = {robot["name"]: robot for robot in r.json()["robots"]}
    for name, dof in ROBOTS.items():
        assert name in listed, sorted(listed)
        robot = listed[name]
        assert robot["dof"] == dof
        assert len(robot["joint_names"]) == dof
        assert all(isinstance(j, str) and j for j in robot["joint_names"])
    assert listed["panda"]["joint_names"] == PANDA_JOINTS
    assert set(UR5_SUBSET) <= set(listed["ur5"]["joint_names"])


def test_robot_panda(client):
    r = client.get("/v1/robots/panda")
    assert r.status_code == 200
    panda = r.json()
    assert panda["dof"] == 7
    assert panda["joint_names"] == PANDA_JOINTS
    assert panda["effort_limit"] == [87, 87, 87, 87, 12, 12, 12]
    assert all(v > 0 for v in panda["velocity_limit"])
    assert all(lo < hi for lo, hi in zip(panda["position_lower"], panda["position_upper"], strict=True))


def test_robot_double_pendulum_declares_no_limits(client):
    r = client.get("/v1/robots/double_pendulum")
    assert r.status_code == 200
    assert r.json()["effort_limit"] == [None, None]


def test_unknown_robot_is_404_problem(client):
    body = assert_problem(client.get("/v1/robots/nope"), 404)
    assert "nope" in body["detail"]
    assert body["instance"] == "/v1/robots/nope"


def test_unknown_route_is_404_problem(client):
    assert_problem(client.get("/v2/nothing-here"), 404)


def test_wrong_method_is_405_problem(client):
    assert_problem(client.get("/v1/trajectories"), 405)


def test_openapi(client):
    r = client.get("/openapi.json")
    assert r.status_code == 200
    spec = r.json()
    assert "/v1/trajectories" in spec["paths"]
    assert "post" in spec["paths"]["/v1/trajectories"]
    assert "/v1/robots" in spec["paths"]
    # errors are documented as the service answers them: problem+json with the Problem schema
    for path, method, status in (("/v1/trajectories", "post", "422"), ("/v1/profiles", "post", "504"),
                                 ("/v1/robots/{name}", "get", "404")):
        content = spec["paths"][path][method]["responses"][status]["content"]
        assert content == {PROBLEM: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    assert "HTTPValidationError" not in spec["components"]["schemas"]


def test_docs(client):
    r = client.get("/docs")
    assert r.status_code == 200
    assert "text/html" in r.headers["content-type"]


def test_metrics(client):
    assert client.get("/healthz").status_code == 200
    r = client.get("/metrics")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/plain")
    assert "topp_requests" in r.text
    assert 'route="/healthz"' in r.text
    assert "topp_pool_busy_workers" in r.text


# --------------------------------------------------------------------------------------------------
# 2. POST /v1/trajectories: happy paths
# --------------------------------------------------------------------------------------------------


def test_design_example(client):
    r = post(client, DESIGN_EXAMPLE)
    data = ok(r)
    assert_valid_trajectory(data, DESIGN_EXAMPLE["waypoints"], 0.01)
    assert data["joint_names"] == PANDA_JOINTS
    torques = np.array(data["samples"]["torques"])
    assert torques.shape == (len(data["samples"]["time"]), 7)
    assert np.all(np.isfinite(torques))
    # every limit the request names is verified, and the model's velocity limits by default
    assert {"acceleration", "torque", "velocity"} <= set(data["check"]["max_ratio"])
    # acceleration-limited: some joint rides its limit (time-optimal), none exceeds it
    assert data["check"]["max_ratio"]["acceleration"] == pytest.approx(1.0, abs=1e-3)
    assert np.abs(np.array(data["samples"]["accelerations"])).max() <= 5.0 * 1.001
    assert np.all(np.abs(torques) <= np.array([87] * 4 + [12] * 3) * 1.001)
    assert set(data["timing_ms"]) >= {"solve", "total"}
    assert "solve;dur=" in r.headers["server-timing"]


def test_linear_interpolation_stops_at_every_corner(client):
    """Straight joint-space segments: the motion stops at each interior waypoint (q' steps there),
    positions stay on the segments, velocities are continuous, and the limits hold."""
    data = ok(post(client, with_(KINEMATIC, interpolation="linear")))
    assert data["check"]["feasible"] and data["check"]["max_ratio"]["velocity_jump"] < 1e-3
    s, s_dot = np.array(data["grid"]["s"]), np.array(data["grid"]["s_dot"])
    corner = float(np.hypot(1.0, 0.5))  # chord length to the middle waypoint
    at = np.flatnonzero(np.isclose(s, corner, rtol=0, atol=1e-12))
    assert at.size == 1 and s_dot[at[0]] == 0.0
    q = np.array(data["samples"]["positions"])
    a, b, c = (np.array(w) for w in KINEMATIC["waypoints"])
    def distance(p, u, v):  # to the segment u-v
        w = np.clip((p - u) @ (v - u) / np.dot(v - u, v - u), 0.0, 1.0)
        return np.linalg.norm(p - (u + w[:, None] * (v - u)), axis=1)
    assert np.minimum(distance(q, a, b), distance(q, b, c)).max() <= 1e-9


def test_kinematic_only_has_no_torques(client):
    data = ok(post(client, KINEMATIC))
    assert_valid_trajectory(data, KINEMATIC["waypoints"], 0.01)
    assert data["joint_names"] == ["joint1", "joint2"]
    assert "torques" not in data["samples"]
    assert set(data["check"]["max_ratio"]) == {"velocity", "acceleration", "position_jump", "velocity_jump"}
    assert np.abs(np.array(data["samples"]["velocities"])).max() <= 1.0 * 1.001


def test_robot_subset(client):
    waypoints = [[0.0, 0.0, 0.0], [0.8, -0.6, 0.4], [1.2, -1.0, 0.9]]
    body = {"robot": {"name": "ur5", "joints": UR5_SUBSET}, "waypoints": waypoints,
            "limits": {"acceleration": 3.0, "torque": "model"}, "sample_period": 0.02}
    data = ok(post(client, body))
    assert_valid_trajectory(data, waypoints, 0.02)
    assert data["joint_names"] == UR5_SUBSET
    assert np.array(data["samples"]["torques"]).shape[1] == 3
    # velocity limits default from the model: 3.15, 3.15, 3.2 rad/s for these joints
    assert "velocity" in data["check"]["max_ratio"]
    qd = np.abs(np.array(data["samples"]["velocities"])).max(axis=0)
    assert np.all(qd <= np.array([3.15, 3.15, 3.2]) * 1.001)


def test_urdf_robot(client):
    body = {"robot": {"urdf": PENDULUM_URDF}, "waypoints": [[0.0], [1.2]],
            "limits": {"torque": "model"}, "sample_period": 0.005}
    data = ok(post(client, body))
    assert_valid_trajectory(data, body["waypoints"], 0.005)
    assert data["joint_names"] == ["hinge"]
    s = data["samples"]
    q, qdd = np.array(s["positions"])[:, 0], np.array(s["accelerations"])[:, 0]
    tau = np.array(s["torques"])[:, 0]
    # the torques are the pendulum's inverse dynamics, within its effort limit of 15 N m
    np.testing.assert_allclose(tau, (0.02 + 2.0 * 0.5**2) * qdd + 2.0 * 9.81 * 0.5 * np.sin(q), atol=1e-6)
    assert np.abs(tau).max() <= 15 * 1.001
    assert data["check"]["max_ratio"]["torque"] == pytest.approx(1.0, abs=1e-3)  # time-optimal: it binds


def test_ros_format(client):
    data = ok(post(client, DESIGN_EXAMPLE))
    duration_ns = round(data["duration"] * 1e9)
    by_header = post(client, DESIGN_EXAMPLE, headers={"accept": ROS})
    by_field = post(client, with_(DESIGN_EXAMPLE, format="ros"))
    for r in (by_header, by_field):
        assert r.status_code == 200, r.text
        assert r.headers["content-type"].startswith(ROS)
        msg = r.json()
        assert msg["joint_names"] == PANDA_JOINTS
        assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
        points = msg["points"]
        assert len(points) == len(data["samples"]["time"])
        for point in (points[0], points[len(points) // 2], points[-1]):
            assert set(point) >= {"positions", "velocities", "accelerations", "effort", "time_from_start"}
            for key in ("positions", "velocities", "accelerations"):
                assert len(point[key]) == 7, key
            # a joint_trajectory_controller refuses effort unless it commands effort
            assert point["effort"] == []
            stamp = point["time_from_start"]
            assert set(stamp) == {"sec", "nanosec"}
            assert isinstance(stamp["sec"], int) and isinstance(stamp["nanosec"], int)
            assert 0 <= stamp["nanosec"] < 1_000_000_000
        assert points[0]["time_from_start"] == {"sec": 0, "nanosec": 0}
        last = points[-1]["time_from_start"]
        assert abs(last["sec"] * 1_000_000_000 + last["nanosec"] - duration_ns) <= 1
        np.testing.assert_allclose(points[-1]["positions"], P1, atol=1e-9)
        np.testing.assert_allclose(points[10]["positions"], data["samples"]["positions"][10], atol=1e-12)
        stamps = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in points]
        assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))


def test_ros_effort_only_when_asked(client):
    data = ok(post(client, DESIGN_EXAMPLE))
    msg = post(client, with_(DESIGN_EXAMPLE, format="ros", ros_effort=True)).json()
    np.testing.assert_allclose([p["effort"] for p in msg["points"]], data["samples"]["torques"], atol=1e-9)


def test_single_joint_closed_form(client):
    # 1 rad at v = 1 rad/s, a = 2 rad/s^2: 0.5 s accelerating, 0.5 s cruising, 0.5 s braking.
    data = ok(post(client, SMALL))
    assert data["duration"] == pytest.approx(1.5, abs=1e-4)
    qd = np.array(data["samples"]["velocities"])[:, 0]
    t = np.array(data["samples"]["time"])
    np.testing.assert_allclose(qd[np.abs(t - 0.75) < 0.2], 1.0, atol=1e-3)  # cruising
    np.testing.assert_allclose(qd[np.abs(t - 0.25) < 1e-9], 0.5, atol=1e-3)  # half-way up the ramp


def test_explicit_knots_and_grid(client):
    body = with_(KINEMATIC, knots=[0.0, 2.0, 3.0], gridpoints=101, interpolation="natural")
    data = ok(post(client, body))
    s = np.array(data["grid"]["s"])
    assert len(s) == data["solver"]["gridpoints"] >= 101
    assert np.abs(s[:, None] - np.linspace(0.0, 3.0, 101)).min(axis=0).max() < 1e-12  # the caller's grid, kept
    assert s[0] == 0.0 and s[-1] == pytest.approx(3.0)  # grid in the units of the knots
    assert data["check"]["feasible"] is True


# --------------------------------------------------------------------------------------------------
# 3. Bad input: problem+json naming the field
# --------------------------------------------------------------------------------------------------

BAD_URDF = "<robot name='broken'><link name='a'></robot"

# (id, body or raw JSON text, expected status, expected pointer, text the detail must contain,
#  expected type suffix)
BAD_INPUTS = [
    ("nan", '{"waypoints": [[0, 0], [NaN, 1]], "limits": {"velocity": 1}}',
      422, "/waypoints/1/0", "finite", "invalid-input"),
    ("infinity", '{"waypoints": [[0, 0], [1, Infinity]], "limits": {"velocity": 1}}',
      422, "/waypoints/1/1", "finite", "invalid-input"),
    ("ragged", with_(KINEMATIC, waypoints=[[0, 0], [1], [2, 2]]), 422, "/waypoints", "waypoints[1]", "invalid-input"),
    ("single-waypoint", with_(KINEMATIC, waypoints=[[0, 0]]), 422, "/waypoints", "at least 2", "invalid-input"),
    ("empty-waypoint", with_(KINEMATIC, waypoints=[[], []]), 422, "/waypoints", "empty", "invalid-input"),
    ("waypoints-not-a-list", with_(KINEMATIC, waypoints="0 0 1 1"), 422, "/waypoints", "list", "invalid-input"),
    ("wrong-joint-count", with_(DESIGN_EXAMPLE, waypoints=[[0, 0], [1, 1]]),
      422, "/waypoints/0", "7 positions", "invalid-input"),
    ("two-sampling-rules", with_(KINEMATIC, sample_period=0.1, sample_count=10),
      422, "/sample_count", "one sampling rule", "invalid-input"),
    ("path-tolerance-with-cartesian", with_(KINEMATIC, path_tolerance=0.01, waypoints=None,
                                            cartesian={"frame": "x", "poses": [{"position": [0, 0, 0],
                                                       "orientation": [0, 0, 0, 1]}] * 2}, robot="panda",
                                            initial_configuration=[0] * 7),
      422, "/path_tolerance", "cartesian.tolerance", "invalid-input"),
    ("zero-length-path", with_(KINEMATIC, waypoints=[[1, 1], [1, 1], [1, 1]]),
      422, "/waypoints", "zero length", "invalid-input"),
    ("knots-not-increasing", with_(KINEMATIC, knots=[0.0, 0.0, 1.0]),
      422, "/knots/1", "strictly increasing", "invalid-input"),
    ("knots-wrong-length", with_(KINEMATIC, knots=[0.0, 1.0]), 422, "/knots", "3 waypoints", "invalid-input"),
    ("negative-velocity", with_(KINEMATIC, limits={"velocity": -1.0}),
      422, "/limits/velocity", "greater than 0", "invalid-input"),
    ("zero-acceleration", with_(KINEMATIC, limits={"velocity": 1.0, "acceleration": 0}),
      422, "/limits/acceleration", "greater than 0", "invalid-input"),
    ("per-joint-negative", with_(KINEMATIC, limits={"velocity": [1.0, -1.0]}),
      422, "/limits/velocity/1", "greater than 0", "invalid-input"),
    ("per-joint-wrong-length", with_(KINEMATIC, limits={"velocity": [1.0, 1.0, 1.0]}),
      422, "/limits/velocity", "one number per joint", "invalid-input"),
    ("negative-jerk-limit", with_(KINEMATIC, limits={"velocity": 1.0, "jerk": -10.0}),
      422, "/limits/jerk", "greater than 0", "invalid-input"),
    ("unknown-robot", with_(DESIGN_EXAMPLE, robot="nope"), 422, "/robot", "unknown robot 'nope'", "invalid-input"),
    ("robot-not-a-name", with_(KINEMATIC, robot=42), 422, "/robot", "built-in name", "invalid-input"),
    ("robot-name-and-urdf", with_(KINEMATIC, robot={"name": "ur5", "urdf": PENDULUM_URDF}),
      422, "/robot", "exactly one", "invalid-input"),
    ("unknown-joint", with_(KINEMATIC, robot={"name": "ur5", "joints": ["bogus_joint", "elbow_joint"]}),
      422, "/robot/joints/0", "bogus_joint", "invalid-input"),
    ("unknown-joint-second", with_(KINEMATIC, robot={"name": "ur5", "joints": ["elbow_joint", "bogus_joint"]}),
      422, "/robot/joints/1", "bogus_joint", "invalid-input"),
    ("joint-listed-twice", with_(KINEMATIC, robot={"name": "ur5", "joints": ["elbow_joint", "elbow_joint"]}),
      422, "/robot/joints", "twice", "invalid-input"),
    ("urdf-does-not-parse", with_(SMALL, robot={"urdf": BAD_URDF}), 422, "/robot/urdf", "URDF", "invalid-input"),
    ("torque-without-robot", with_(KINEMATIC, limits={"velocity": 1.0, "torque": 10.0}),
      422, "/limits/torque", "robot", "invalid-input"),
    ("torque-model-undeclared", with_(KINEMATIC, robot="double_pendulum", limits={"velocity": 1.0, "torque": "model"}),
      422, "/limits/torque", "no effort limit", "invalid-input"),
    ("infeasible-torque", with_(DESIGN_EXAMPLE, limits={"torque": [1.0] * 7}),
      422, "/limits/torque", "torque limit", "infeasible"),
    ("infeasible-start-velocity", with_(KINEMATIC, start_path_velocity=100.0),
      422, "/start_path_velocity", "start_path_velocity", "infeasible"),
    ("position-range", with_(DESIGN_EXAMPLE, waypoints=[P0, [3.5] + P1[1:]]),
      422, "/waypoints", "position range", "infeasible"),
    ("negative-start-velocity", with_(KINEMATIC, start_path_velocity=-1.0),
      422, "/start_path_velocity", "greater than or equal to 0", "invalid-input"),
    ("unknown-field", with_(KINEMATIC, waypionts=[[0], [1]]), 422, "/waypionts", "not permitted", "invalid-input"),
    ("unknown-limit", with_(KINEMATIC, limits={"velocity": 1.0, "speed": 2.0}),
      422, "/limits/speed", "not permitted", "invalid-input"),
    ("objective-energy-without-robot", with_(KINEMATIC, objective="energy"), 422, "/robot", "robot", "invalid-input"),
    ("objective-unknown", with_(KINEMATIC, objective="fastest"), 422, "/objective", "time", "invalid-input"),
    ("duration-with-time", with_(KINEMATIC, duration=5.0), 422, "/duration", "objective time", "invalid-input"),
    ("weights-with-time", with_(KINEMATIC, weights=[1.0, 2.0]), 422, "/weights", "jerk and energy", "invalid-input"),
    ("interpolation-unknown", with_(KINEMATIC, interpolation="bezier"),
      422, "/interpolation", "cubic", "invalid-input"),
    ("cartesian-and-waypoints", with_(KINEMATIC, cartesian={"frame": "panda_hand", "poses": [
        {"position": [0.5, 0, 0.5], "orientation": [1, 0, 0, 0]},
        {"position": [0.5, 0.1, 0.5], "orientation": [1, 0, 0, 0]}]}),
      422, "/cartesian", "not both", "invalid-input"),
    ("negative-sample-period", with_(KINEMATIC, sample_period=-0.01),
      422, "/sample_period", "greater than 0", "invalid-input"),
    ("tolerance-too-small", with_(KINEMATIC, tolerance=1e-6),
      422, "/tolerance", "greater than or equal to 0.00001", "invalid-input"),
    ("tolerance-too-large", with_(KINEMATIC, tolerance=0.5),
      422, "/tolerance", "less than or equal to 0.1", "invalid-input"),
    ("tolerance-with-jerk", with_(KINEMATIC, objective="jerk", tolerance=1e-3),
      422, "/tolerance", "TOPP-RA", "invalid-input"),
    ("gridpoints-one", with_(KINEMATIC, gridpoints=1),
      422, "/gridpoints", "greater than or equal to 2", "invalid-input"),
    ("gridpoints-over-cap", with_(KINEMATIC, gridpoints=10**6), 422, "/gridpoints", "cap of 20001", "cap-exceeded"),
    ("format-unknown", with_(KINEMATIC, format="yaml"), 422, "/format", "'ros'", "invalid-input"),
    ("not-json", "this is not JSON", 422, "", "JSON", "invalid-input"),
    ("truncated-json", '{"waypoints": [[0], [1]', 422, "", "JSON", "invalid-input"),
    ("body-not-an-object", "[1, 2, 3]", 422, "", "", "invalid-input"),
    ("too-many-waypoints", with_(SMALL, waypoints=[[0.01 * k] for k in range(51)]),
      422, "/waypoints", "cap of 50", "cap-exceeded"),
    ("no-limits", with_(KINEMATIC, limits={}), 422, "/limits", "no limit bounds the motion", "invalid-input"),
    ("no-limits-model-without-any", with_(KINEMATIC, robot="double_pendulum", limits={}),
      422, "/limits", "nothing bounds how hard the joints are driven", "invalid-input"),
    ("too-many-samples", with_(SMALL, sample_period=1e-5), 422, "/sample_period", "cap is 20000", "cap-exceeded"),
    ("absurd-sample-period", with_(SMALL, sample_period=1e-300),
      422, "/sample_period", "cap is 20000", "cap-exceeded"),
]


@pytest.mark.parametrize(
    "body, status, where, says, kind", [case[1:] for case in BAD_INPUTS], ids=[case[0] for case in BAD_INPUTS]
)
def test_bad_input(client, body, status, where, says, kind):
    r = post_raw(client, body) if isinstance(body, str) else post(client, body)
    problem = assert_problem(r, status)
    assert problem["pointer"] == where, problem
    assert says in problem["detail"], problem
    assert problem["type"].endswith(kind), problem
    assert problem["instance"] == "/v1/trajectories"
    if problem["type"].endswith("invalid-input") and "errors" in problem:  # validation errors: each listed
        assert problem["errors"][0]["pointer"] == where


def test_infeasible_names_limit_joint_and_position(client):
    problem = assert_problem(post(client, with_(DESIGN_EXAMPLE, limits={"torque": [1.0] * 7})), 422)
    assert problem["type"].endswith("infeasible")
    details = problem["details"]
    assert details["limit"] == "torque"
    assert details["joint"] in PANDA_JOINTS
    assert details["joint"] in problem["detail"]
    assert 0.0 <= details["s"] <= np.linalg.norm(np.subtract(P1, P0)) + 1e-9
    assert details["value"] > details["bound"] == 1.0


def test_infeasible_start_velocity_names_the_bound(client):
    problem = assert_problem(post(client, with_(KINEMATIC, start_path_velocity=100.0)), 422)
    assert problem["type"].endswith("infeasible")
    assert problem["pointer"] == "/start_path_velocity"
    assert problem["details"]["limit"] == "velocity"
    assert problem["details"]["joint"] in ("joint1", "joint2")
    assert 0 < problem["details"]["bound"] < 100.0


def test_caps_report_the_cap(client, api_settings):
    problem = assert_problem(post(client, with_(SMALL, waypoints=[[0.01 * k] for k in range(51)])), 422)
    assert problem["details"] == {"cap": api_settings.max_waypoints}
    problem = assert_problem(post(client, with_(SMALL, sample_period=1e-5)), 422)
    assert problem["details"]["cap"] == api_settings.max_samples


@pytest.mark.parametrize("declared", [True, False], ids=["content-length", "chunked"])
def test_oversized_body_is_413(client, api_settings, declared):
    # Valid JSON, just too long: the cap is on bytes, before any parsing.
    rows = ",".join("[0.0]" for _ in range(api_settings.max_body_bytes // 5 + 10))
    text = ('{"waypoints": [' + rows + '], "limits": {"velocity": 1}}').encode()
    assert len(text) > api_settings.max_body_bytes
    if declared:
        r = post_raw(client, text)
    else:  # a generator body goes out with Transfer-Encoding: chunked, no Content-Length
        def chunks():
            for k in range(0, len(text), 4096):
                yield text[k:k + 4096]
        r = client.post("/v1/trajectories", content=chunks(), headers={"content-type": "application/json"})
    problem = assert_problem(r, 413)
    assert problem["type"].endswith("request-too-large")
    assert str(api_settings.max_body_bytes) in problem["detail"]
    assert problem["pointer"] == ""


def test_server_still_answers_after_bad_inputs(client, api_settings):
    # the whole batch again, back to back (so this test stands alone), then a valid request
    for _, body, status, *_ in BAD_INPUTS:
        r = post_raw(client, body) if isinstance(body, str) else post(client, body)
        assert r.status_code == status
    assert post_raw(client, b"[" * (api_settings.max_body_bytes + 1)).status_code == 413
    metrics = client.get("/metrics").text
    assert 'route="/v1/trajectories",status="422"' in metrics
    assert 'route="/v1/trajectories",status="413"' in metrics  # refused before routing, counted by its route
    assert_valid_trajectory(ok(post(client, DESIGN_EXAMPLE)), DESIGN_EXAMPLE["waypoints"], 0.01)
    assert client.get("/readyz").json() == {"status": "ready", "workers": api_settings.workers, "busy": 0}
    assert "topp_pool_worker_restarts 0.0" in client.get("/metrics").text  # no worker died


# --------------------------------------------------------------------------------------------------
# 4. Pool behaviour through HTTP: 504 on a blown budget, 503 with Retry-After when saturated
# --------------------------------------------------------------------------------------------------


def _restarts(client) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("topp_pool_worker_restarts "):
            return float(line.split()[1])
    raise AssertionError("no topp_pool_worker_restarts in /metrics")


def test_solve_timeout_is_504_and_the_worker_is_replaced(small_pool_client, wait_ready):
    c = small_pool_client
    wait_ready(c)
    restarts = _restarts(c)
    started = time.monotonic()
    problem = assert_problem_5xx(post(c, HEAVY), 504)
    assert time.monotonic() - started < 5.0  # answered at the budget, not after the whole solve
    assert problem["type"].endswith("solve-timeout")
    assert "0.1" in problem["detail"]
    # The busy worker was killed; a replacement comes up and serves the next request.
    wait_ready(c)
    assert _restarts(c) == restarts + 1
    data = ok(post(c, SMALL))
    assert data["duration"] == pytest.approx(1.5, abs=1e-4)


def test_saturated_pool_is_503_with_retry_after(small_pool_client, wait_ready):
    c = small_pool_client
    wait_ready(c)
    heavy: dict = {}

    def run_heavy():
        heavy["response"] = post(c, HEAVY)

    thread = threading.Thread(target=run_heavy)
    thread.start()
    try:
        deadline = time.monotonic() + 10.0
        while c.get("/readyz").json()["busy"] < 1:  # the heavy job holds the only worker
            assert time.monotonic() < deadline, "the heavy request never occupied the worker"
            assert thread.is_alive() or "response" not in heavy, heavy
            time.sleep(0.005)
        # With the worker busy (or, had the budget just run out, being replaced) and no queue,
        # the pool is saturated either way.
        r = post(c, SMALL)
        problem = assert_problem_5xx(r, 503)
        assert problem["type"].endswith("saturated")
        retry_after = r.headers["retry-after"]
        assert retry_after.isdigit() and 1 <= int(retry_after) <= 60
        assert retry_after in problem["detail"]
    finally:
        thread.join(30.0)
    assert heavy["response"].status_code == 504, heavy["response"].text
    wait_ready(c)
    ok(post(c, SMALL))
    metrics = c.get("/metrics").text
    assert 'route="/v1/trajectories",status="503"' in metrics


# --------------------------------------------------------------------------------------------------
# 5. Never 500 for anything a client sends
# --------------------------------------------------------------------------------------------------

# Extreme magnitudes, each alone, from the two smallest valid bodies.
EXTREMES = [
    ("velocity-1e308", with_(SMALL, limits={"velocity": 1e308, "acceleration": 1e308}), None),
    ("acceleration-1e308", with_(SMALL, limits={"acceleration": 1e308}), None),
    ("velocity-1e-100", with_(SMALL, limits={"velocity": 1e-100}), None),  # duration 1e100: sample cap
    ("waypoint-1e150", with_(SMALL, waypoints=[[0.0], [1e150]]), None),
    ("waypoint-1e-300", with_(SMALL, waypoints=[[0.0], [1e-300]]), None),  # zero length
    ("waypoint-minus-zero", with_(SMALL, waypoints=[[-0.0], [1.0]]), None),
    ("sample-period-1e308", with_(SMALL, sample_period=1e308), None),
    ("sample-period-1e-308", with_(SMALL, sample_period=1e-308), None),
    ("sample-period-5e-324", with_(SMALL, sample_period=5e-324), None),
    ("knots-1e308", with_(SMALL, knots=[-1e308, 1e308]), None),
    ("torque-1e308", with_(DESIGN_EXAMPLE, limits={"torque": [1e308] * 7}), None),
    ("torque-1e-300", with_(DESIGN_EXAMPLE, limits={"torque": [1e-300] * 7, "acceleration": 1.0}), None),
    ("gridpoints-2-moving-ends", with_(SMALL, gridpoints=2, start_path_velocity=0.5, end_path_velocity=0.5), None),
    ("gridpoints-2-rest-to-rest", with_(SMALL, gridpoints=2), None),
    ("time-factor-2**70", with_(SMALL, time_factor=2**70), None),
    ("velocity-1e-300", with_(SMALL, limits={"velocity": 1e-300}), None),
    ("knots-spacing-1e-300", with_(SMALL, knots=[0.0, 1e-300]), None),
    ("waypoint-1e308", with_(SMALL, waypoints=[[0.0], [1e308]]), None),
    ("waypoints-plus-minus-1e308", with_(KINEMATIC, waypoints=[[0.0, 0.0], [-1e308, 0.5], [1.5, -0.5]]), None),
    ("start-path-velocity-1e308", with_(SMALL, start_path_velocity=1e308), None),
    ("end-path-velocity-1e308", with_(SMALL, end_path_velocity=1e308), None),
]


@pytest.mark.parametrize(
    "body",
    [pytest.param(body, marks=[pytest.mark.xfail(strict=True, reason=bug)] if bug else [], id=name)
     for name, body, bug in EXTREMES],
)
def test_extreme_magnitudes_never_500(client, body):
    r = post_raw(client, json.dumps(body))
    assert r.status_code < 500, r.text
    if r.status_code == 200:
        data = r.json()
        assert data["check"]["feasible"] is True
        assert math.isfinite(data["duration"]) and data["duration"] > 0
    else:
        assert "pointer" in assert_problem(r, 422)


NASTY_VALUES = [
    "1", "abc", "", None, True, False, 0, -0.0, -1, 1e308, -1e308, 1e-308, 5e-324, 2**70,
    [], [[]], [[1.0]], [1e308, 1e308], [[1e308, -1e308], [0, 0]], {}, {"a": 1}, [None], ["model"],
    [[True, False], [False, True]], [[0, 0], [1e-300, 1e-300]], "model",
]
MUTABLE_PATHS = [
    ("waypoints",), ("waypoints", 0), ("waypoints", 1, 0), ("knots",), ("interpolation",), ("limits",),
    ("limits", "velocity"), ("limits", "acceleration"), ("limits", "torque"), ("robot",), ("objective",),
    ("start_path_velocity",), ("end_path_velocity",), ("gridpoints",), ("sample_period",), ("format",),
    ("duration",), ("time_factor",),
]


def _mutate(body: dict, path: tuple, value) -> dict:
    body = copy.deepcopy(body)
    target = body
    for key in path[:-1]:
        target = target.setdefault(key, {}) if isinstance(target, dict) else target[key]
    target[path[-1]] = copy.deepcopy(value)
    return body


def _numbers(value):
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        yield float(value)
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, dict):
        for v in value.values():
            yield from _numbers(v)


def _fuzz_cases(n: int = 40) -> list[dict]:
    """``n`` deterministic mutations of valid bodies: one field replaced by a value of a wrong type,
    shape or magnitude."""
    rng = random.Random(20240617)
    bases = [DESIGN_EXAMPLE, KINEMATIC,
             with_(SMALL, limits={"velocity": 1.0}), with_(SMALL, limits={"acceleration": 2.0})]
    cases: list[dict] = []
    while len(cases) < n:
        base, path, value = rng.choice(bases), rng.choice(MUTABLE_PATHS), rng.choice(NASTY_VALUES)
        if path[0] == "waypoints" and len(path) > 1 and path[1] >= len(base["waypoints"]):
            continue
        body = _mutate(base, path, value)
        cases.append(body)
    return cases


def test_fuzz_never_500(client):
    statuses = []
    for k, body in enumerate(_fuzz_cases()):
        text = json.dumps(body)
        r = post_raw(client, text)
        assert r.status_code < 500, (k, text, r.status_code, r.text)
        statuses.append(r.status_code)
        if r.status_code == 200:
            data = r.json()
            assert data["check"]["feasible"] is True, text
            assert math.isfinite(data["duration"]) and data["duration"] > 0, text
        else:
            assert "pointer" in assert_problem(r, 422), (text, r.text)
    assert statuses.count(422) >= 20  # most mutations are invalid input
    ok(post(client, SMALL))


# --------------------------------------------------------------------------------------------------
# 6. Review findings
# --------------------------------------------------------------------------------------------------


def test_robot_subset_in_another_order_keeps_its_columns(client):
    """Waypoint columns follow the listed joints, torques included (a permuted subset was a 500)."""
    listed = ["elbow_joint", "shoulder_pan_joint"]
    body = {"robot": {"name": "ur5", "joints": listed}, "waypoints": [[0.0, 0.0], [0.5, -0.4]],
            "limits": {"acceleration": 3.0}}
    data = ok(post(client, body))
    assert data["joint_names"] == listed
    assert np.asarray(data["samples"]["positions"])[-1] == pytest.approx([0.5, -0.4])
    assert np.asarray(data["samples"]["torques"]).shape[1] == 2
    same = ok(post(client, {**body, "robot": {"name": "ur5", "joints": listed[::-1]},
                            "waypoints": [[0.0, 0.0], [-0.4, 0.5]]}))
    np.testing.assert_allclose(np.asarray(same["samples"]["torques"])[:, ::-1], data["samples"]["torques"],
                               rtol=1e-6, atol=1e-6)


def test_a_grid_too_coarse_for_the_limits_is_a_minimum_and_repaired(client):
    """gridpoints is a minimum: 5 points break the limits between them, so the stages that do are
    split, and solver.gridpoints is the final size of the grid."""
    data = ok(post(client, with_(KINEMATIC, gridpoints=5)))
    s = np.asarray(data["grid"]["s"])
    assert data["solver"]["gridpoints"] == s.size > 5
    assert np.abs(s[:, None] - np.linspace(s[0], s[-1], 5)).min(axis=0).max() < 1e-12  # the caller's 5, kept
    assert data["check"]["feasible"] is True and data["solver"]["converged"] is False


def test_the_default_grid_reports_convergence(client):
    solver = ok(post(client, KINEMATIC))["solver"]
    assert solver["converged"] is True and solver["estimated_excess"] <= 5e-4
    assert solver["tolerance"] == 5e-4


def test_a_looser_tolerance_is_met_on_a_smaller_grid(client):
    """tolerance reaches the adaptive grid: converged means within it, and a caller who accepts more
    excess gets fewer stages; the duration moves by no more than the tolerances allow."""
    body = with_(DESIGN_EXAMPLE, waypoints=[P0, P1, P2])  # two waypoints: the pilots are exact already
    tight, loose = (ok(post(client, with_(body, tolerance=t))) for t in (1e-4, 1e-2))
    for data, t in ((tight, 1e-4), (loose, 1e-2)):
        assert data["solver"]["tolerance"] == t
        assert data["solver"]["converged"] is True and data["solver"]["estimated_excess"] <= t
        assert data["check"]["feasible"] is True
    assert loose["solver"]["gridpoints"] < tight["solver"]["gridpoints"]
    assert tight["duration"] <= loose["duration"] <= tight["duration"] * (1 + 1e-2 + 1e-4)


def test_tolerance_is_refused_where_it_would_be_dropped(client):
    """With gridpoints there is no automatic grid for it to size; with limits.jerk another solver runs."""
    both = assert_problem(post(client, with_(KINEMATIC, gridpoints=50, tolerance=1e-3)), 422)
    assert both["pointer"] == "/tolerance" and "give one of them" in both["detail"]
    jerk = with_(KINEMATIC, tolerance=1e-3, limits={**KINEMATIC["limits"], "jerk": 50.0})
    refused = assert_problem(post(client, jerk), 422)
    assert refused["pointer"] == "/tolerance" and "gridpoints sets their grid" in refused["detail"]


MIMIC_URDF = PENDULUM_URDF.replace("</robot>", """  <link name="arm2">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="follower" type="revolute">
    <parent link="arm"/><child link="arm2"/><axis xyz="0 1 0"/><mimic joint="hinge"/>
    <limit lower="-3" upper="3" effort="15" velocity="3"/>
  </joint>
</robot>""")


@pytest.mark.parametrize(
    "urdf, says",
    [(MIMIC_URDF, "mimic"), (PENDULUM_URDF.replace('value="2.0"', 'value="-5"'), "impossible inertia"),
     (PENDULUM_URDF.replace('iyy="0.02"', 'iyy="-0.02"'), "impossible inertia")],
    ids=["mimic-joint", "negative-mass", "indefinite-inertia"],
)
def test_urdfs_the_dynamics_cannot_honour_are_refused(client, urdf, says):
    body = {"robot": {"urdf": urdf, "joints": ["hinge"]}, "waypoints": [[0.0], [0.5]],
            "limits": {"acceleration": 3.0, "torque": 50.0}}
    problem = assert_problem(post(client, body), 422)
    assert problem["pointer"] == "/robot/urdf" and says in problem["detail"]


def test_pool_errors_map_to_problems():
    from service.errors import domain_problem
    from service.workers import PoolError, WorkerCrashed

    unavailable = domain_problem(PoolError("worker pool has no live workers"), None)
    assert unavailable.status_code == 503 and unavailable.headers["retry-after"].isdigit()
    crashed = domain_problem(WorkerCrashed(-11), None)
    assert crashed.status_code == 422 and json.loads(crashed.body)["type"].endswith("solver-crashed")


def test_a_solve_out_of_time_is_a_504_and_a_predicted_one_a_422():
    """A Deadline that ran out inside a solve (core.errors.OutOfTime) may fit on a less loaded
    machine: the pool's own 504; a solve predicted over the budget before it runs cannot: 422."""
    from core.budget import Deadline
    from core.errors import BudgetExceeded
    from service.errors import domain_problem

    ran_out = domain_problem(Deadline.after(0.1).exceeded("out of time", field=("gridpoints",)), None)
    body = json.loads(ran_out.body)
    assert ran_out.status_code == 504 and body["type"].endswith("solve-timeout") and body["pointer"] == "/gridpoints"
    assert body["details"] == {"budget": "time", "time_budget_s": 0.1}
    predicted = domain_problem(BudgetExceeded("predicted 3 s", field=("gridpoints",), budget="time"), None)
    assert predicted.status_code == 422 and json.loads(predicted.body)["type"].endswith("cap-exceeded")


@pytest.mark.parametrize(
    "accept, ros",
    [("application/x-ros-joint-trajectory+json", True), ("application/x-ros-joint-trajectory+json;q=0", False),
     ("application/json, application/x-ros-joint-trajectory+json; q=0.5", True), ("application/json", False)],
)
def test_accept_header_media_ranges(client, accept, ros):
    r = post(client, SMALL, headers={"accept": accept})
    assert r.status_code == 200
    assert ("points" in r.json()) is ros


def test_responses_match_the_documented_schema(client):
    """The route returns encoded bytes, so FastAPI does not validate them: check the schema here."""
    from schemas.trajectories import TrajectoryResponse

    for body in (DESIGN_EXAMPLE, KINEMATIC):
        TrajectoryResponse.model_validate(ok(post(client, body)))


def test_the_grid_is_in_the_answer_only_when_asked(client):
    """The grid was 87% of a planner path's answer: it comes with include_grid only."""
    plain = client.post("/v1/trajectories", json=KINEMATIC)
    assert plain.status_code == 200 and "grid" not in plain.json()
    asked = client.post("/v1/trajectories", json={**KINEMATIC, "include_grid": True}).json()
    assert len(asked["grid"]["s_dot"]) == len(asked["grid"]["s"]) == asked["solver"]["gridpoints"]


def test_every_schema_reference_in_openapi_resolves(client):
    spec = client.get("/openapi.json").json()
    refs = set(re.findall(r'"#/components/schemas/([^"]+)"', json.dumps(spec)))
    assert refs and refs <= set(spec["components"]["schemas"]), refs - set(spec["components"]["schemas"])
    ros = spec["paths"]["/v1/trajectories"]["post"]["responses"]["200"]["content"][ROS]
    assert ros["schema"] == {"$ref": "#/components/schemas/RosJointTrajectory"}
