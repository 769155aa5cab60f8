"""What the two main callers send and need: a sampling planner's polylines and a ros2_control
joint_trajectory_controller. Planner-like paths come from tests/planner_paths.py (seeded corners,
irregular spacing, near-duplicate and exact-duplicate waypoints)."""

from __future__ import annotations

import numpy as np
import pytest

from core import robots
from tests.planner_paths import polyline

PANDA = robots.load_builtin("panda")
LIMITS = {"velocity": 2.0, "acceleration": 5.0}


def post(client, body, route="/v1/trajectories", **kw):
    return client.post(route, json=body, **kw)


def ok(response) -> dict:
    assert response.status_code == 200, response.text
    return response.json()


def problem(response, pointer: str) -> dict:
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["pointer"] == pointer, body
    return body


def distance_to_polyline(points: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Brute force, one segment at a time (independent of core.paths.polyline_deviation)."""
    best = np.full(len(points), np.inf)
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        d = b - a
        w = np.clip((points - a) @ d / max(d @ d, 1e-300), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + w[:, None] * d), axis=1))
    return best


@pytest.fixture(scope="module")
def planner_path() -> np.ndarray:
    """40 waypoints with a near-duplicate (20 -> 21) and an exact duplicate (17 -> 18)."""
    return polyline(40, PANDA.position_lower, PANDA.position_upper, seed=3, near_duplicate=True, exact_duplicate=True)


def test_repeated_waypoints_are_dropped_and_keep_their_twins_time(client, planner_path):
    body = ok(post(client, {"robot": "panda", "waypoints": planner_path.tolist(), "limits": LIMITS}))
    assert body["dropped_waypoints"] == [18, 21]
    times = body["waypoint_times"]
    assert len(times) == len(planner_path) and np.all(np.diff(times) >= 0)
    assert times[18] == times[17] and times[21] == times[20]
    assert body["check"]["feasible"]


@pytest.mark.parametrize("interpolation", ["cubic", "linear"])
def test_path_deviation_is_reported_against_the_polyline(client, planner_path, interpolation):
    body = ok(post(client, {"waypoints": planner_path.tolist(), "limits": LIMITS, "interpolation": interpolation,
                            "sample_period": 0.002}))
    deviation = body["path_deviation"]
    q = np.array(body["samples"]["positions"])
    sampled = distance_to_polyline(q, planner_path)
    assert sampled.max() <= deviation["max"] + 1e-9  # the dense check's samples are the denser ones
    if interpolation == "linear":
        assert deviation["max"] < 1e-9  # straight segments: on the polyline
    else:
        assert deviation["max"] > 1e-4  # a cubic spline leaves the segments the planner checked
        assert 0 <= deviation["segment"] < len(planner_path) - 1
        assert 0 <= deviation["time"] <= body["duration"]
        # the segment named is the one nearest the worst point
        at = np.array(body["samples"]["positions"])[np.argmin(np.abs(np.array(body["samples"]["time"]) -
                                                                      deviation["time"]))]
        k = deviation["segment"]
        near = distance_to_polyline(at[None], planner_path[k : k + 2])[0]
        assert near == pytest.approx(distance_to_polyline(at[None], planner_path)[0], abs=1e-3)


def test_a_path_beyond_path_tolerance_is_refused_naming_the_segment(client, planner_path):
    body = {"waypoints": planner_path.tolist(), "limits": LIMITS, "path_tolerance": 1e-4}
    refused = problem(post(client, body), "/path_tolerance")
    k = refused["details"]["segment"]
    assert f"from waypoint {k} to {k + 1}" in refused["detail"] and refused["details"]["value"] > 1e-4
    ok(post(client, {**body, "interpolation": "linear"}))  # on the segments: within any tolerance


def test_sample_count_and_sample_at_waypoints(client, planner_path):
    base = {"waypoints": planner_path.tolist(), "limits": LIMITS, "interpolation": "linear"}
    counted = ok(post(client, {**base, "sample_count": 7}))
    t = np.array(counted["samples"]["time"])
    assert t.size == 7 and t[0] == 0.0 and t[-1] == counted["duration"]
    np.testing.assert_allclose(np.diff(t), counted["duration"] / 6, rtol=1e-12)
    at_waypoints = ok(post(client, {**base, "sample_at_waypoints": True}))
    samples, dropped = at_waypoints["samples"], at_waypoints["dropped_waypoints"]
    kept = [k for k in range(len(planner_path)) if k not in dropped]
    # one sample per waypoint of the path: a controller refuses a repeated time_from_start
    assert samples["time"] == [at_waypoints["waypoint_times"][k] for k in kept]
    assert np.all(np.diff(samples["time"]) > 0)
    np.testing.assert_allclose(samples["positions"], planner_path[kept], atol=1e-9)
    problem(post(client, {**base, "sample_count": 7, "sample_at_waypoints": True}), "/sample_at_waypoints")


def test_a_ros_joint_trajectory_is_a_path_in_its_own_joint_order(client, planner_path):
    names = list(PANDA.joint_names[::-1])
    points = [{"positions": w[::-1].tolist(), "velocities": [0.0] * 7, "time_from_start": {"sec": k, "nanosec": 0}}
              for k, w in enumerate(planner_path[:6])]
    message = {"header": {"frame_id": "world"}, "joint_names": names, "points": points}
    body = ok(post(client, {"robot": "panda", "joint_trajectory": message, "sample_at_waypoints": True}))
    assert body["joint_names"] == names
    np.testing.assert_allclose(body["samples"]["positions"], planner_path[:6, ::-1], atol=1e-9)
    assert body["ignored_fields"] == ["joint_trajectory.header", "joint_trajectory.points[].time_from_start",
                                      "joint_trajectory.points[].velocities"]
    wrong = {"robot": "panda", "joint_trajectory": {**message, "joint_names": names[:-1] + ["elbow"]}}
    assert "elbow" in problem(post(client, wrong), "/joint_trajectory/joint_names/6")["detail"]
    twice = {"robot": "panda", "joint_trajectory": {**message, "joint_names": names[:-1] + [names[0]]}}
    problem(post(client, twice), "/joint_trajectory/joint_names")
    extra = {**message, "points": [{**points[0], "speed": 1}] + points[1:]}
    problem(post(client, {"robot": "panda", "joint_trajectory": extra}), "/joint_trajectory/points/0/speed")
    both = {"robot": {"name": "panda", "joints": names}, "joint_trajectory": message}
    problem(post(client, both), "/robot/joints")


def test_continuous_joints_take_the_short_way(client):
    """Kinova's joints 1, 4 and 6 are continuous: 0 -> 6.0 rad is a 0.28 rad turn the other way."""
    waypoints = [[0, 1.5, 1.0, 0, 3, 0], [6.0, 1.6, 1.1, 0.1, 3.1, 0.1]]
    body = ok(post(client, {"robot": "kinova", "waypoints": waypoints, "sample_count": 3}))
    assert body["unwound"] == [{"waypoint": 1, "joint": "j2s6s200_joint_1", "shift": pytest.approx(-2 * np.pi)}]
    assert body["samples"]["positions"][-1][0] == pytest.approx(6.0 - 2 * np.pi, abs=1e-9)


def test_positions_that_look_like_degrees_are_refused_with_that_hint(client):
    waypoints = [[0, 0, 0, -90, 0, 90, 0], [10, 10, 0, -80, 0, 100, 0]]
    detail = problem(post(client, {"robot": "panda", "waypoints": waypoints}), "/waypoints/0/3")["detail"]
    assert "look like degrees" in detail and "rad" in detail


@pytest.mark.parametrize("body, pointer, suggestion", [
    ({"waypoints": [[0], [1]], "limits": {"velocity": 1, "accelaration": 2}}, "/limits/accelaration", "acceleration"),
    ({"waypionts": [[0], [1]], "limits": {"velocity": 1}}, "/waypionts", "waypoints"),
])
def test_an_unknown_field_says_which_was_meant(client, body, pointer, suggestion):
    assert problem(post(client, body), pointer)["detail"].endswith(f"did you mean '{suggestion}'?")


def test_an_unknown_field_with_no_close_sibling_gets_no_guess(client):
    detail = problem(post(client, {"waypoints": [[0], [1]], "zzz": 1}), "/zzz")["detail"]
    assert "did you mean" not in detail


def test_answers_are_gzipped_when_the_client_accepts_it(client, planner_path):
    body = {"waypoints": planner_path.tolist(), "limits": LIMITS}
    r = client.post("/v1/trajectories", json=body, headers={"accept-encoding": "gzip"})
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    plain = client.post("/v1/trajectories", json=body, headers={"accept-encoding": "identity"})
    assert "content-encoding" not in plain.headers
    assert int(r.headers["content-length"]) < len(plain.content) / 2
    assert r.json()["duration"] == plain.json()["duration"]


def test_profiles_take_joint_names(client):
    body = {"profile": "quintic", "start": [0, 0], "goal": [1, 2], "duration": 2, "joint_names": ["a", "b"]}
    assert ok(post(client, body, "/v1/profiles"))["joint_names"] == ["a", "b"]
    problem(post(client, {**body, "joint_names": ["a"]}, "/v1/profiles"), "/joint_names")
    problem(post(client, {**body, "joint_names": ["a", "a"]}, "/v1/profiles"), "/joint_names")


def test_blended_paths_stay_within_path_tolerance_and_beat_stopping_at_corners(client, planner_path):
    """Straight segments joined by C2 blends: within path_tolerance of the polyline the planner
    checked (measured here on the samples, independently), no stop at the corners, finite jerk."""
    base = {"robot": "panda", "waypoints": planner_path.tolist(), "limits": LIMITS, "sample_period": 0.002}
    blended = ok(post(client, {**base, "interpolation": "blended", "path_tolerance": 0.005}))
    linear = ok(post(client, {**base, "interpolation": "linear"}))
    q = np.array(blended["samples"]["positions"])
    assert distance_to_polyline(q, planner_path).max() <= 0.005 * (1 + 1e-6)
    assert blended["path_deviation"]["max"] <= 0.005 * (1 + 1e-6)
    assert blended["duration"] < 0.97 * linear["duration"]
    assert np.isfinite(np.array(blended["samples"]["jerks"])).all()
    np.testing.assert_allclose(q[[0, -1]], planner_path[[0, -1]], atol=1e-9)
    problem(post(client, {**base, "interpolation": "blended", "knots": list(range(40))}), "/knots")


@pytest.mark.parametrize("jerk", [None, 30.0])
def test_a_blended_there_and_back_path_reaches_within_path_tolerance_of_its_far_waypoint(client, jerk):
    """A pick and return (the polyline turns back on itself): the motion's sample at the far
    waypoint's time is within path_tolerance of it, and no other is nearer. (Held to the distance
    from the polyline alone, which is 0 on a reversal, the blend turned back 0.248 rad short.)"""
    home, far = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], [0.5, -0.285, 0.5, -1.856, 0.5, 2.071, 1.285]
    limits = {**LIMITS, **({"jerk": jerk} if jerk else {})}
    body = ok(post(client, {"robot": "panda", "waypoints": [home, far, home], "interpolation": "blended",
                            "path_tolerance": 0.01, "limits": limits, "sample_at_waypoints": True}))
    q, t = np.array(body["samples"]["positions"]), np.array(body["samples"]["time"])
    at_far = int(np.flatnonzero(t == body["waypoint_times"][1])[0])
    miss = np.linalg.norm(q - far, axis=1)
    assert miss[at_far] == pytest.approx(0.01, rel=1e-9) and miss.min() == miss[at_far]
    assert body["check"]["feasible"]


def test_jerk_objective_on_a_blended_planner_path(client, planner_path):
    body = ok(post(client, {"waypoints": planner_path[:12].tolist(), "limits": LIMITS, "interpolation": "blended",
                            "objective": "jerk"}))
    assert body["check"]["feasible"] and body["objective_value"]["squared_jerk"] > 0


def test_path_deviation_names_the_segment_in_the_given_numbering(client):
    """A square corner: the cubic spline bulges most on the long second segment (waypoints 2 -> 3
    once the repeat at index 1 is counted). A blend passes the tolerance from its waypoint, so
    cos(turn / 2) of it from the polyline; one on a slight turn, on its tolerance to 5e-7, is not
    refused."""
    waypoints = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 3.0]]
    body = ok(post(client, {"waypoints": waypoints, "limits": LIMITS, "sample_period": 0.001}))
    assert body["dropped_waypoints"] == [1]
    q = np.array(body["samples"]["positions"])
    distances = [distance_to_polyline(q, np.array(waypoints[k : k + 2])) for k in (1, 2)]
    worst = int(np.argmax(distance_to_polyline(q, np.array(waypoints))))
    assert body["path_deviation"]["segment"] == 1 + int(np.argmin([d[worst] for d in distances]))
    blended = {"waypoints": [[0, 0], [1, 0], [1, 1]], "interpolation": "blended", "path_tolerance": 0.01,
               "limits": LIMITS}
    assert ok(post(client, blended))["path_deviation"]["max"] == pytest.approx(0.01 * np.cos(np.pi / 4), rel=1e-5)
    slight = {**blended, "waypoints": [[0, 0], [100, 0], [200, 0.2]]}
    assert ok(post(client, slight))["path_deviation"]["max"] == pytest.approx(0.01 * np.cos(np.arctan(2e-3) / 2),
                                                                             rel=1e-6)


def test_a_joint_trajectory_is_held_to_the_size_caps_and_its_knots_to_its_points(client, api_settings):
    points = [{"positions": [k * 1e-3]} for k in range(api_settings.max_waypoints + 1)]
    problem(post(client, {"joint_trajectory": {"joint_names": ["a"], "points": points}, "limits": LIMITS}),
            "/joint_trajectory/points")
    short = {"joint_trajectory": {"joint_names": ["a"], "points": [{"positions": [0]}, {"positions": [1]},
                                                                     {"positions": [2]}]},
             "knots": [0, 1], "limits": LIMITS}
    problem(post(client, short), "/knots")


def test_sample_count_over_the_cap_is_refused_before_the_solve(client, api_settings):
    problem(post(client, {"waypoints": [[0], [1]], "limits": LIMITS, "sample_count": api_settings.max_samples + 1}),
            "/sample_count")
    assert ok(post(client, {"waypoints": [[0], [1]], "limits": LIMITS, "sample_count": 5.0}))["samples"]["time"]


def test_sample_at_waypoints_is_refused_with_a_task_space_path(client):
    body = {"robot": "panda", "initial_configuration": [0, -0.3, 0, -2.0, 0, 1.7, 0.7853981634],
            "cartesian": {"frame": "panda_hand", "poses": [
                {"position": [0.46486, 0.0, 0.5846], "orientation": [1, 0, 0, 0]},
                {"position": [0.46486, 0.1, 0.5846], "orientation": [1, 0, 0, 0]}]},
            "limits": {"acceleration": 5.0}, "sample_at_waypoints": True}
    problem(post(client, body), "/sample_at_waypoints")


def test_a_value_just_past_a_limit_is_not_taken_for_degrees(client):
    """UR5's elbow is limited to +-pi: 3.2 rad is out of range, not a degree."""
    waypoints = [[0, -1.57, 3.2, 0, 0, 0], [0.1, -1.5, 1.0, 0, 0, 0]]
    detail = problem(post(client, {"robot": "ur5", "waypoints": waypoints, "limits": {"acceleration": 3.0}}),
                     "/waypoints")["detail"]
    assert "degrees" not in detail


def test_a_linear_planner_path_under_kinematic_limits_is_a_trapezoid_per_run(client, planner_path):
    """The polyline (duplicates dropped) stops at every turn; each run between turns is the 1-D
    trapezoid at the path's own limits V = min_j v / |u_j|, A = min_j a / |u_j| over its length d
    (u its unit direction; chord-length knots), computed here apart from core. With torque limits
    it stays TOPP-RA's."""
    base = {"robot": "panda", "waypoints": planner_path.tolist(), "interpolation": "linear"}
    body = ok(post(client, {**base, "limits": LIMITS, "tolerance": 1e-3, "include_grid": True}))
    solver = body["solver"]
    assert (solver["method"], solver["status"], solver["estimated_excess"], solver["converged"]) == (
        "trapezoid-per-straight-run", "exact", 0.0, True)
    assert solver["tolerance"] == 1e-3 and solver["gridpoints"] == len(body["grid"]["s"])
    q = np.delete(planner_path, body["dropped_waypoints"], axis=0)
    steps = np.diff(q, axis=0)
    unit = steps / np.linalg.norm(steps, axis=1)[:, None]
    turns = np.flatnonzero(np.linalg.norm(np.diff(unit, axis=0), axis=1) > 1e-9) + 1
    expected = 0.0
    for a, b in zip(np.r_[0, turns], np.r_[turns, len(q) - 1], strict=True):
        d = np.linalg.norm(q[b] - q[a])
        u = np.abs(q[b] - q[a]) / d
        v, acc = LIMITS["velocity"] / u.max(), LIMITS["acceleration"] / u.max()
        expected += 2 * np.sqrt(d / acc) if d < v**2 / acc else d / v + v / acc
    assert body["duration"] == pytest.approx(expected, rel=1e-12)
    assert body["check"]["feasible"] and body["check"]["max_ratio"]["acceleration"] == pytest.approx(1.0, abs=1e-9)
    times = body["waypoint_times"]
    assert np.all(np.diff(times) >= 0) and times[18] == times[17]

    torque = ok(post(client, {**base, "limits": {**LIMITS, "torque": "model"}}))
    assert torque["solver"]["method"] == "toppra-trapezoidal" and torque["duration"] >= body["duration"]
