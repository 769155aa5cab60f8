"""POST /v1/profiles through the real app (validation, worker pool, encoding): every README example
answers 200 with coefficients that reproduce the samples, and bad input answers 422 naming the field."""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from schemas.profiles import ProfileResponse

PROBLEM = "application/problem+json"
ROS = "application/x-ros-joint-trajectory+json"
README = Path(__file__).resolve().parents[2] / "README.md"


def readme_examples() -> list[dict]:
    """The request bodies of the README's "Profiles" section (curl -d '...'), in order."""
    text = README.read_text()
    section = text.split("\n## Profiles", 1)[1].split("\n## ", 1)[0]
    return [json.loads(body) for body in re.findall(r"-d '(\{.*?\})'", section, flags=re.S)]


EXAMPLES = readme_examples()


def post(client, body, **kw):
    return client.post("/v1/profiles", json=body, **kw)


def ok(response) -> dict:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    ProfileResponse.model_validate(body)  # exactly the documented fields (unknown keys forbidden)
    return body


def with_(base: dict, **changes) -> dict:
    body = copy.deepcopy(base)
    body.update(changes)
    return body


def evaluate_coefficients(data: dict, t: np.ndarray, order: int) -> np.ndarray:
    """The order-th derivative (K, n) at times t from the response's breakpoints and coefficients."""
    breaks = np.array(data["breakpoints"])
    c = np.array(data["coefficients"])  # (M, n, d+1), ascending powers of the local time
    i = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    tau = t - breaks[i]
    out = np.zeros((t.size, c.shape[1]))
    for p in range(order, c.shape[2]):
        factor = math.factorial(p) / math.factorial(p - order)
        out += c[i, :, p] * factor * (tau ** (p - order))[:, None]
    return out


def test_readme_has_one_example_per_profile_and_method():
    kinds = {(b["profile"], b.get("method")) for b in EXAMPLES}
    expected = {(p, None) for p in ("linear", "cubic", "quintic", "trapezoidal", "bang-bang", "s-curve")}
    expected |= {("via-points", m) for m in ("parabolic-blends", "cubic-spline", "cubic-heuristic", "quintic")}
    assert expected <= kinds


@pytest.mark.parametrize(
    "body", EXAMPLES, ids=[f"{k}-{b['profile']}-{b.get('method', '')}" for k, b in enumerate(EXAMPLES)]
)
def test_readme_example_answers_with_coefficients_that_reproduce_the_samples(client, body):
    data = ok(post(client, body))
    assert data["profile"] == body["profile"]
    assert data["check"]["feasible"] is True
    assert set(data["timing_ms"]) == {"solve", "verify", "worker", "total"}
    samples = data["samples"]
    t = np.array(samples["time"])
    assert t[0] == 0 and t[-1] == pytest.approx(data["duration"], abs=1e-12)
    n = len(data["joint_names"])
    c = np.array(data["coefficients"])
    assert c.shape[:2] == (len(data["breakpoints"]) - 1, n)
    for order, name in enumerate(("positions", "velocities", "accelerations")):
        np.testing.assert_allclose(evaluate_coefficients(data, t, order), samples[name], atol=1e-9, err_msg=name)
    # the samples are one motion: trapezoidal integration of the velocities gives the positions
    q, qd = np.array(samples["positions"]), np.array(samples["velocities"])
    integrated = q[0] + np.concatenate(([np.zeros(n)], np.cumsum((qd[1:] + qd[:-1]) / 2 * np.diff(t)[:, None], axis=0)))
    scale = max(1.0, np.abs(q).max())
    np.testing.assert_allclose(integrated, q, atol=2e-3 * scale)
    if body["profile"] != "via-points":
        np.testing.assert_allclose(q[0], body["start"], atol=1e-9)
        np.testing.assert_allclose(q[-1], body["goal"], atol=1e-9)
    else:
        np.testing.assert_allclose(q[[0, -1]], np.array(body["waypoints"])[[0, -1]], atol=1e-9)
    assert data["segments"] and all(s["end"] > s["start"] for s in data["segments"])


def test_minimum_duration_reports_the_limiting_joint(client):
    body = {"profile": "trapezoidal", "start": [0, 0], "goal": [2.0, 0.5],
            "limits": {"velocity": 0.5, "acceleration": 1.0}}
    data = ok(post(client, body))
    assert data["duration"] == pytest.approx(2.0 / 0.5 + 0.5)  # |D| / v + v / a
    assert data["minimum"]["limiting_joint"] == "joint1"
    assert data["check"]["max_ratio"]["velocity"] == pytest.approx(1.0, abs=1e-6)
    assert data["check"]["max_ratio"]["acceleration"] == pytest.approx(1.0, abs=1e-6)
    assert any("minimum" in note for note in data["notes"])


def test_linear_notes_impulsive_acceleration(client):
    data = ok(post(client, {"profile": "linear", "start": [0], "goal": [1], "duration": 2.0}))
    assert any("impulsive" in note for note in data["notes"])
    assert data["segments"][0]["velocity"] == [0.5]


def test_samples_of_a_motion_shorter_than_a_nanosecond_start_at_the_start(client):
    # the linear profile at 1e10 rad/s lasts 1e-10 s; its samples were one, at the goal
    data = ok(post(client, {"profile": "linear", "start": [0], "goal": [1], "limits": {"velocity": 1e10}}))
    assert data["samples"]["time"] == [0.0, pytest.approx(1e-10, rel=1e-12)]
    assert data["samples"]["positions"] == [[0.0], [1.0]]


def test_a_stiff_blend_is_not_taken_for_a_lost_boundary(client):
    # a blend acceleration of 1e9 rad/s^2 over 180 s: the final velocity is off 0 by about the
    # acceleration times a ulp of the duration (3e-5 rad/s), which is rounding, not a lost boundary
    body = {"profile": "via-points", "method": "parabolic-blends", "waypoints": [[0], [1], [0], [2]],
            "segment_durations": [50, 60, 70], "blend_acceleration": 1e9, "sample_period": 0.5}
    data = ok(post(client, body))
    assert data["samples"]["positions"][-1] == [pytest.approx(2.0, abs=1e-9)]


def test_ros_format(client):
    body = {"profile": "quintic", "start": [0, 1], "goal": [1, 0], "duration": 1.0, "sample_period": 0.1}
    for kw in ({"json": with_(body, format="ros")}, {"json": body, "headers": {"accept": ROS}}):
        r = client.post("/v1/profiles", **kw)
        assert r.status_code == 200 and r.headers["content-type"].startswith(ROS)
        data = r.json()
        assert data["joint_names"] == ["joint1", "joint2"] and len(data["points"]) == 11
        assert data["points"][-1]["time_from_start"] == {"sec": 1, "nanosec": 0}


POINT = {"profile": "cubic", "start": [0.0, 1.0], "goal": [1.0, 0.0], "duration": 2.0}
VIA = {"profile": "via-points", "method": "parabolic-blends", "waypoints": [[10], [35], [25], [10]],
       "segment_durations": [2, 1, 3], "blend_acceleration": 50}

# (id, body or raw JSON text, pointer, text the detail must contain, type suffix)
BAD_INPUTS = [
    ("nan", '{"profile": "cubic", "start": [0], "goal": [NaN], "duration": 1}', "/goal/0", "finite", "invalid-input"),
    ("infinite-duration", '{"profile": "cubic", "start": [0], "goal": [1], "duration": Infinity}',
     "/duration", "finite", "invalid-input"),
    ("durations-count", with_(VIA, segment_durations=[2, 1]), "/segment_durations", "4 waypoints need 3",
     "invalid-input"),
    ("zero-segment-duration", with_(VIA, segment_durations=[2, 0, 3]), "/segment_durations/1", "greater than 0",
     "invalid-input"),
    ("negative-duration", with_(POINT, duration=-1.0), "/duration", "greater than 0", "invalid-input"),
    ("zero-duration", with_(POINT, duration=0), "/duration", "greater than 0", "invalid-input"),
    ("limits-wrong-length", with_(POINT, limits={"velocity": [1, 2, 3]}), "/limits/velocity", "one number per joint",
     "invalid-input"),
    ("limit-negative", with_(POINT, limits={"acceleration": [1, -2]}), "/limits/acceleration/1", "greater than 0",
     "invalid-input"),
    ("goal-length", with_(POINT, goal=[1.0]), "/goal", "start has 2", "invalid-input"),
    ("end-velocity-length", with_(POINT, start_velocity=[1.0]), "/start_velocity", "one per joint", "invalid-input"),
    ("field-not-for-profile", with_(POINT, start_acceleration=[0, 0]), "/start_acceleration", "does not apply",
     "invalid-input"),
    ("waypoints-for-point", with_(POINT, waypoints=[[0, 0], [1, 1], [2, 2]]), "/waypoints", "does not apply",
     "invalid-input"),
    ("duration-for-via", with_(VIA, duration=3.0), "/duration", "does not apply", "invalid-input"),
    ("no-goal", {"profile": "cubic", "start": [0], "duration": 1}, "/goal", "needs goal", "invalid-input"),
    ("no-method", with_(VIA, method=None), "/method", "needs a method", "invalid-input"),
    ("two-waypoints", with_(VIA, waypoints=[[0], [1]], segment_durations=[1]), "/waypoints", "at least 3",
     "invalid-input"),
    ("no-limits-no-duration", {"profile": "quintic", "start": [0], "goal": [1]}, "/limits", "minimum duration",
     "invalid-input"),
    ("still-no-duration", {"profile": "cubic", "start": [1], "goal": [1], "limits": {"velocity": 1}}, "/goal",
     "start equals goal", "invalid-input"),
    ("linear-acceleration-limit", {"profile": "linear", "start": [0], "goal": [1], "limits": {"velocity": 1,
     "acceleration": 1}}, "/limits/acceleration", "impulsive", "invalid-input"),
    ("jerk-limit-trapezoid", {"profile": "trapezoidal", "start": [0], "goal": [1], "limits": {"acceleration": 1,
     "jerk": 1}}, "/limits/jerk", "impulsive jerk", "invalid-input"),
    # a blend acceleration taken from limits.acceleration: a scalar is pointed at as the field, a list by element
    ("blend-from-scalar-limit", {"profile": "trapezoidal", "start": [0, 0], "goal": [1, 1], "duration": 2,
     "limits": {"acceleration": 0.5}}, "/limits/acceleration", "4|D|/T^2", "infeasible"),
    ("blend-from-limit-list", {"profile": "trapezoidal", "start": [0, 0], "goal": [1, 1], "duration": 2,
     "limits": {"acceleration": [3, 0.5]}}, "/limits/acceleration/1", "4|D|/T^2", "infeasible"),
    ("scurve-without-jerk", {"profile": "s-curve", "start": [0], "goal": [1], "duration": 2}, "/limits/jerk",
     "limits.jerk", "invalid-input"),
    ("scurve-too-short", {"profile": "s-curve", "start": [0], "goal": [1], "duration": 0.5, "limits": {"jerk": 10}},
     "/duration", ">= 1.47", "infeasible"),
    ("trapezoid-acceleration-too-small", {"profile": "trapezoidal", "start": [0, 0], "goal": [1, 2], "duration": 2,
     "blend_acceleration": [1, 1]}, "/blend_acceleration/1", ">= 4|D|/T^2 = 2", "infeasible"),
    ("trapezoid-cruise-out-of-range", {"profile": "trapezoidal", "start": [0], "goal": [1], "duration": 2,
     "cruise_velocity": 1.5}, "/cruise_velocity", "(0.5, 1]", "infeasible"),
    ("trapezoid-both-parameters", {"profile": "trapezoidal", "start": [0], "goal": [1], "duration": 2,
     "cruise_velocity": 0.8, "blend_acceleration": 2}, "/cruise_velocity", "not both", "invalid-input"),
    ("trapezoid-parameter-without-duration", {"profile": "trapezoidal", "start": [0], "goal": [1],
     "blend_acceleration": 2, "limits": {"acceleration": 2}}, "/blend_acceleration", "give duration",
     "invalid-input"),
    ("blend-too-small", with_(VIA, blend_acceleration=5), "/blend_acceleration", "segment 0", "infeasible"),
    ("limit-exceeded", with_(POINT, duration=0.1, limits={"velocity": 1}), "/duration",
     "minimum duration of this profile under the limits is 1.5 s", "infeasible"),
    ("via-limit-exceeded", with_(VIA, limits={"velocity": 1}), "/segment_durations", "velocity limit", "infeasible"),
    # its acceleration peaks at 995 just before the via at t = 2.1 s (tests/core/test_profiles.py):
    # answered 200 "feasible" while the check sampled piece starts only
    ("via-limit-exceeded-before-a-via", {"profile": "via-points", "method": "cubic-heuristic",
     "waypoints": [[1], [0], [-2], [0], [0]], "segment_durations": [2, 0.1, 3, 3], "limits": {"acceleration": 950}},
     "/segment_durations", "acceleration limit of joint1 (995 against 950)", "infeasible"),
    # valid numbers whose combination loses the boundary values in floating point: were 200 with
    # the goal missed (0 instead of 1 rad; 10.7 instead of 1 rad; 1.99999998 instead of 2 rad)
    ("goal-lost-in-rounding", with_(POINT, start_velocity=[1e300, 0]), "/duration", "floating-point range",
     "invalid-input"),
    ("scurve-jerk-beyond-resolution", {"profile": "s-curve", "start": [0, 1], "goal": [1, -1],
     "limits": {"jerk": 1e300}}, "/duration", "floating-point range", "invalid-input"),
    ("via-lost-in-rounding", {"profile": "via-points", "method": "cubic-heuristic",
     "waypoints": [[0, 0], [1, 2], [2, 1]], "segment_durations": [1, 1e-12], "via_velocities": [[1, 1]]},
     "/segment_durations", "floating-point range", "invalid-input"),
    ("repeated-waypoint", {"profile": "via-points", "method": "cubic-spline", "waypoints": [[0], [1], [1]],
     "default_velocity": 1}, "/waypoints/2", "equal", "invalid-input"),
    ("no-durations", with_(VIA, segment_durations=None), "/segment_durations", "default_velocity", "invalid-input"),
    ("via-velocities-rows", with_(VIA, method="quintic", blend_acceleration=None, via_velocities=[[0]]),
     "/via_velocities", "2 interior", "invalid-input"),
    ("unknown-field", with_(POINT, durations=2), "/durations", "not permitted", "invalid-input"),
    ("unknown-profile", with_(POINT, profile="septic"), "/profile", "linear", "invalid-input"),
    ("too-many-samples", with_(POINT, sample_period=1e-5), "/sample_period", "cap is 20000", "cap-exceeded"),
    ("too-many-waypoints", with_(VIA, waypoints=[[k] for k in range(51)], segment_durations=[1] * 50),
     "/waypoints", "cap of 50", "cap-exceeded"),
    ("too-many-joints", with_(POINT, start=[0] * 33, goal=[1] * 33), "/start", "cap of 32", "cap-exceeded"),
]


@pytest.mark.parametrize("body, where, says, kind", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input(client, body, where, says, kind):
    if isinstance(body, str):
        r = client.post("/v1/profiles", content=body, headers={"content-type": "application/json"})
    else:
        r = post(client, body)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    problem = r.json()
    assert problem["pointer"] == where, problem
    assert says in problem["detail"], problem
    assert problem["type"].endswith(kind), problem
    assert problem["instance"] == "/v1/profiles"


def test_infeasible_details_give_the_admissible_values(client):
    r = post(client, {"profile": "trapezoidal", "start": [0], "goal": [1], "duration": 2, "cruise_velocity": 0.4})
    details = r.json()["details"]
    assert (details["minimum"], details["maximum"]) == pytest.approx((0.5, 1.0))
    r = post(client, with_(VIA, blend_acceleration=5))
    details = r.json()["details"]
    assert details["segment"] == 0 and details["joint"] == "joint1" and details["minimum"] > 5
    # the minimum it names is enough
    ok(post(client, with_(VIA, blend_acceleration=details["minimum"] * (1 + 1e-9))))
