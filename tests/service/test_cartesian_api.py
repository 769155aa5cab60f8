"""Task-space paths through POST /v1/trajectories: requests with `cartesian`, answers and errors.

Poses are made with forward kinematics of known configurations; what the service returns is
checked against the geometry of the commanded path (a line, its orientation, the end pose) and
against limits recomputed here from the returned samples.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core import robots
from schemas.trajectories import TrajectoryResponse

PROBLEM = "application/problem+json"
PANDA_Q0 = [0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785]
UR5_Q0 = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]
UR5_WRIST_SINGULAR = np.array([0.0, -1.2, 1.5, -1.9, 0.0, 0.0])


def frame_pose(robot: str, frame: str, q) -> tuple[np.ndarray, np.ndarray]:
    model = robots.load_builtin(robot)
    p, R = robots.frame_placements(model, np.array([q], float), robots.frame_id(model, frame))
    return p[0], R[0]


def pose(p, R) -> dict:
    return {"position": list(map(float, p)), "orientation": list(map(float, Rotation.from_matrix(R).as_quat()))}


def line_request(robot="panda", frame="panda_hand", q0=PANDA_Q0, offset=(0.0, 0.3, -0.15), **extra) -> dict:
    p0, R0 = frame_pose(robot, frame, q0)
    body = {
        "robot": robot,
        "initial_configuration": q0,
        "cartesian": {"frame": frame, "poses": [pose(p0, R0), pose(p0 + np.array(offset), R0)]},
        "limits": {"acceleration": 5.0},
    }
    body.update(extra)
    return body


def post(client, body, **kw):
    """POST a trajectory request with its grid asked for (the corner tests check the grid)."""
    return client.post("/v1/trajectories", json={"include_grid": True, **body}, **kw)


def ok(response) -> dict:
    assert response.status_code == 200, response.text
    return response.json()


def problem(response, status=422) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM)
    return response.json()


def quat_angle(q1, q2) -> np.ndarray:
    dots = np.abs(np.einsum("ki,ki->k", np.atleast_2d(q1), np.atleast_2d(q2)))
    return 2 * np.arccos(np.clip(dots, -1, 1))


@pytest.mark.parametrize(
    "robot, frame, q0, offset, torque",
    [("panda", "panda_hand", PANDA_Q0, (0.0, 0.3, -0.15), None), ("ur5", "tool0", UR5_Q0, (0.1, 0.2, 0.1), "model")],
)
def test_straight_line_with_a_speed_limit(client, robot, frame, q0, offset, torque):
    body = line_request(robot, frame, q0, offset)
    body["limits"]["cartesian"] = {"linear_velocity": 0.15}
    if torque is not None:
        body["limits"]["torque"] = torque
    d = ok(post(client, body))
    TrajectoryResponse.model_validate(d)  # the documented response shape, cartesian included
    assert ("torques" in d["samples"]) and (("torque" in d["check"]["max_ratio"]) == (torque is not None))
    start = np.array(body["cartesian"]["poses"][0]["position"])
    end = np.array(body["cartesian"]["poses"][1]["position"])
    cart = d["cartesian"]
    p = np.array(cart["positions"])
    assert p.shape == (len(d["samples"]["time"]), 3)
    direction = (end - start) / np.linalg.norm(end - start)
    rel = p - start
    assert np.linalg.norm(rel - (rel @ direction)[:, None] * direction, axis=1).max() <= 1e-4
    q_cmd = np.array(body["cartesian"]["poses"][0]["orientation"])
    assert quat_angle(np.array(cart["orientations"]), q_cmd[None]).max() <= 1e-3
    np.testing.assert_allclose(p[-1], end, atol=1e-6)
    np.testing.assert_array_equal(d["samples"]["positions"][0], q0)
    assert cart["max_deviation"]["position"] <= 1e-4 and cart["max_deviation"]["orientation"] <= 1e-3
    assert cart["max_deviation"]["samples"] == d["check"]["samples"]
    assert cart["tolerance"] == {"position": 1e-4, "orientation": 1e-3}
    np.testing.assert_allclose(cart["pose_times"], [0.0, d["duration"]], atol=1e-9)
    # The speed limit binds and holds; the dense check reports it with the frame's name.
    ratio = d["check"]["max_ratio"]["cartesian_linear_velocity"]
    assert 1 - 1e-3 <= ratio <= 1 + 1e-3 and d["check"]["feasible"]
    assert d["check"]["worst"]["cartesian_linear_velocity"]["joint"] == frame
    t = np.array(d["samples"]["time"])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)  # chord speeds <= peak speed
    assert speed.max() <= 0.15 * (1 + 1e-3)
    assert d["duration"] >= np.linalg.norm(end - start) / 0.15


def test_screw_and_decoupled_reach_the_same_end_by_different_ways(client):
    p0, R0 = frame_pose("panda", "panda_hand", PANDA_Q0)
    R1 = R0 @ Rotation.from_rotvec([0, 0, 0.8]).as_matrix()
    end = p0 + np.array([0.0, 0.3, -0.1])
    off = {}
    for interpolation in ("screw", "decoupled"):
        body = {
            "robot": "panda",
            "initial_configuration": PANDA_Q0,
            "cartesian": {
                "frame": "panda_hand", "interpolation": interpolation, "poses": [pose(p0, R0), pose(end, R1)]
            },
            "limits": {"acceleration": 5.0},
        }
        d = ok(post(client, body))
        p = np.array(d["cartesian"]["positions"])
        np.testing.assert_allclose(p[-1], end, atol=1e-6)
        assert quat_angle(d["cartesian"]["orientations"][-1], Rotation.from_matrix(R1).as_quat())[0] < 1e-6
        direction = (end - p0) / np.linalg.norm(end - p0)
        rel = p - p0
        off[interpolation] = np.linalg.norm(rel - (rel @ direction)[:, None] * direction, axis=1).max()
        assert d["cartesian"]["interpolation"] == interpolation
    assert off["decoupled"] <= 1e-4
    assert off["screw"] > 0.02


def test_ros_format_with_a_cartesian_path(client):
    d = ok(post(client, line_request(format="ros")))
    assert d["points"][0]["positions"] == PANDA_Q0


def test_pose_outside_the_workspace(client):
    body = line_request(offset=(0.9, 0.0, 0.0))
    pr = problem(post(client, body))
    assert pr["type"].endswith("infeasible")
    assert pr["pointer"] == "/cartesian/poses/1"
    assert pr["details"]["reason"] == "unreachable" and pr["details"]["pose_index"] == 1
    assert 0 < pr["details"]["fraction"] < 1
    assert "out of reach" in pr["detail"] and "poses[0] and poses[1]" in pr["detail"]


def test_wrist_singularity(client):
    qa, qb = UR5_WRIST_SINGULAR + [0, 0, 0, 0, 0.3, 0], UR5_WRIST_SINGULAR - [0, 0, 0, 0, 0.3, 0]
    body = {
        "robot": "ur5",
        "initial_configuration": qa.tolist(),
        "cartesian": {"frame": "tool0", "interpolation": "screw",
                      "poses": [pose(*frame_pose("ur5", "tool0", qa)), pose(*frame_pose("ur5", "tool0", qb))]},
    }
    pr = problem(post(client, body))
    assert pr["type"].endswith("infeasible") and pr["pointer"] == "/cartesian/poses/1"
    assert pr["details"]["reason"] == "singular" and pr["details"]["limit"] == "singularity"
    assert pr["details"]["fraction"] == pytest.approx(0.5, abs=1e-6)
    assert "singular" in pr["detail"] and "50%" in pr["detail"]


def _without(body, *path):
    out = copy.deepcopy(body)
    node = out
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return out


def _with(body, value, *path):
    out = copy.deepcopy(body)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


LINE = line_request()
BAD = [
    ("no-robot", _without(LINE, "robot"), "/robot", "robot model"),
    ("no-initial-configuration", _without(LINE, "initial_configuration"), "/initial_configuration",
     "initial_configuration"),
    ("initial-configuration-elsewhere", _with(LINE, [0.1] + PANDA_Q0[1:], "initial_configuration"),
     "/initial_configuration", "poses[0]"),
    ("initial-configuration-length", _with(LINE, PANDA_Q0[:6], "initial_configuration"), "/initial_configuration", "7"),
    ("unknown-frame", _with(LINE, "gripper", "cartesian", "frame"), "/cartesian/frame", "panda_hand"),
    ("zero-quaternion", _with(LINE, [0, 0, 0, 0], "cartesian", "poses", 1, "orientation"),
     "/cartesian/poses/1/orientation", "unit quaternion"),
    ("short-position", _with(LINE, [0.1, 0.2], "cartesian", "poses", 0, "position"),
     "/cartesian/poses/0/position", "at least 3"),
    ("one-pose", _with(LINE, LINE["cartesian"]["poses"][:1], "cartesian", "poses"), "/cartesian/poses", "at least 2"),
    ("interpolation", _with(LINE, "helix", "cartesian", "interpolation"), "/cartesian/interpolation", "screw"),
    ("knots-with-cartesian", _with(LINE, [0.0, 1.0], "knots"), "/knots", "joint waypoints"),
    ("tolerance-zero", _with(LINE, {"position": 0.0}, "cartesian", "tolerance"),
     "/cartesian/tolerance/position", "greater than or equal"),
    ("no-path", _without(_without(LINE, "cartesian"), "initial_configuration"), "", "waypoints"),
    ("cartesian-limit-without-cartesian",
     {"robot": "panda", "waypoints": [PANDA_Q0, PANDA_Q0[:3] + [-1.8] + PANDA_Q0[4:]],
      "limits": {"cartesian": {"linear_velocity": 0.1}}}, "/limits/cartesian", "cartesian path"),
    ("cartesian-limit-not-positive", _with(LINE, {"linear_velocity": 0}, "limits", "cartesian"),
     "/limits/cartesian/linear_velocity", "greater than 0"),
]


@pytest.mark.parametrize("body, where, says", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_cartesian_requests(client, body, where, says):
    pr = problem(post(client, body))
    assert pr["type"].endswith("invalid-input"), pr
    assert pr["pointer"] == where, pr
    assert says in pr["detail"], pr


def _mutations(body, rng):
    """Every leaf path of a request body, and values a careless or hostile client might put there."""
    def leaves(node, at=()):
        if isinstance(node, dict):
            for k, v in node.items():
                yield from leaves(v, at + (k,))
        elif isinstance(node, list) and node and not isinstance(node[0], (int, float)):
            for i, v in enumerate(node):
                yield from leaves(v, at + (i,))
        else:
            yield at
    paths = list(leaves(body))
    junk = [0, -1, 1e-300, 1e300, -1e300, "x", None, [], {}, [0.0, 0.0, 0.0], [0, 0, 0, 1], [0, 0, 0, 0],
            [1.0] * 7, True, "panda_link0", "panda_joint7", "universe", 2.5e-7]
    out = copy.deepcopy(body)
    for _ in range(int(rng.integers(1, 4))):
        path = paths[int(rng.integers(len(paths)))]
        node = out
        for key in path[:-1]:
            node = node[key] if not isinstance(node, list) or key < len(node) else node[-1]
        key = path[-1]
        if isinstance(node, dict) and rng.random() < 0.15:
            node.pop(key, None)
            continue
        present = (isinstance(node, dict) and key in node) or (isinstance(node, list) and key < len(node))
        old = node[key] if present else None
        if isinstance(old, list) and old and isinstance(old[0], (int, float)) and rng.random() < 0.6:
            i = int(rng.integers(len(old)))
            old[i] = float(old[i]) * float(rng.choice([0.0, -1.0, 1e3, 1e-6])) + float(rng.normal(scale=0.05))
        else:
            node[key] = junk[int(rng.integers(len(junk)))]
    return out


def test_seeded_fuzz_of_cartesian_requests_never_answers_5xx(client):
    # Mutated valid bodies (a line, a screw with a corner and speed limits, the UR5): every answer
    # is a 200 or a 4xx problem+json, never a server error.
    screw = line_request()
    screw["cartesian"]["interpolation"] = "screw"
    screw["cartesian"]["poses"].append(copy.deepcopy(screw["cartesian"]["poses"][0]))
    screw["limits"]["cartesian"] = {"linear_velocity": 0.1, "angular_velocity": 0.5}
    bases = [line_request(), screw, line_request("ur5", "tool0", UR5_Q0, (0.1, 0.2, 0.1))]
    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(60):
        body = _mutations(bases[int(rng.integers(len(bases)))], rng)
        r = post(client, body)
        assert r.status_code < 500, (body, r.text)
        if r.status_code != 200:
            assert r.headers["content-type"].startswith(PROBLEM), r.text
        seen.add(r.status_code)
    assert 200 in seen and 422 in seen  # the mutations reach the solver, not only the schema


def test_limits_not_met_on_a_cartesian_path_advises_poses_not_waypoints():
    from core import refusal, verify
    from core.errors import SolverFailed

    over = verify.Check(False, {"acceleration": 1.007}, {"acceleration": verify.Worst(1.007, 1.4, 3, -1.06, 1.05)})
    names = ("j1", "j2", "j3", "j4")
    with pytest.raises(SolverFailed) as err:
        refusal.raise_limits_not_met(over, names, 339, user_grid=False, frame="tool0")
    assert err.value.field == ("cartesian",) and err.value.details["joint"] == "j4"
    assert "intermediate poses" in str(err.value) and "waypoints" not in str(err.value)
    with pytest.raises(SolverFailed) as err:
        refusal.raise_limits_not_met(over, names, 339, user_grid=False)
    assert err.value.field == ("waypoints",) and "fewer waypoints" in str(err.value)


def test_output_cap_counts_the_frame_poses():
    """A cartesian answer adds 7 values per sample (position, quaternion): the output cap counts them."""
    from core.budget import Budget
    from core.errors import BudgetExceeded
    from core.trajectory import Sampling

    budget = Budget(max_samples=10_000, max_output_values=7_000)  # 1000 samples of 7 joints
    budget.check_samples(9.0, Sampling(0.01), 7)  # 901 samples x 7 joints: within the cap
    with pytest.raises(BudgetExceeded) as err:
        budget.check_samples(9.0, Sampling(0.01), 7, frame=True)  # 901 x (7 + 2) > 7000
    assert err.value.details["cap"] == 7_000 // 9
    assert "frame pose" in str(err.value)


# --- Corners between segments -----------------------------------------------------------------------

# Multi-pose requests of a seeded fuzz (random reachable poses, see the README's "Task-space
# paths") that were refused with 422 limits-not-met: the C2 joint spline through a corner bent on
# a ~1e-6 m scale. Now the frame stops at each corner.
CORNER_CASES = json.loads((Path(__file__).parent / "corner_cases.json").read_text())


def _polyline_distance(p: np.ndarray, P: np.ndarray) -> np.ndarray:
    dist = np.full(len(p), np.inf)
    for a, b in zip(P[:-1], P[1:], strict=True):
        w = np.clip((p - a) @ (b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        dist = np.minimum(dist, np.linalg.norm(p - (a + w[:, None] * (b - a)), axis=1))
    return dist


@pytest.mark.parametrize("case", sorted(CORNER_CASES))
def test_fuzzed_paths_with_corners_stop_there_and_pass_the_check(answers, case):
    body = CORNER_CASES[case]
    d = ok(answers.get("/v1/trajectories", body))
    TrajectoryResponse.model_validate(d)
    assert d["check"]["feasible"] and max(d["check"]["max_ratio"].values()) <= 1 + 1e-3, d["check"]["max_ratio"]
    cart = d["cartesian"]
    tol = cart["tolerance"]
    assert cart["max_deviation"]["position"] <= tol["position"]
    assert cart["max_deviation"]["orientation"] <= tol["orientation"]
    assert cart["corners"], "these paths turn at their poses"
    grid_s, grid_sd = np.array(d["grid"]["s"]), np.array(d["grid"]["s_dot"])
    for k in cart["corners"]:
        at = grid_s == cart["pose_s"][k]
        assert at.sum() == 1 and grid_sd[at][0] == 0.0  # the grid holds the corner, at rest
    # forward kinematics of the returned samples (here, not the service's): on the commanded
    # polyline for decoupled paths, at the last pose at the end
    model = robots.load_builtin(body["robot"])
    p, _ = robots.frame_placements(model, np.array(d["samples"]["positions"]), robots.frame_id(model, cart["frame"]))
    P = np.array([ps["position"] for ps in body["cartesian"]["poses"]])
    if body["cartesian"]["interpolation"] == "decoupled":
        assert _polyline_distance(p, P).max() <= tol["position"]
    assert np.linalg.norm(p[-1] - P[-1]) <= tol["position"]


def _ell_request() -> dict:
    p0, R0 = frame_pose("panda", "panda_hand", PANDA_Q0)
    poses = [pose(p0, R0), pose(p0 + [0.0, 0.2, 0.0], R0), pose(p0 + [0.0, 0.2, -0.15], R0)]
    return {
        "robot": "panda",
        "initial_configuration": PANDA_Q0,
        "cartesian": {"frame": "panda_hand", "poses": poses},
        "limits": {"acceleration": 5.0, "cartesian": {"linear_velocity": 0.15}},
        "sample_period": 0.01,
    }


def test_an_ell_stops_at_its_corner_and_collinear_poses_do_not(client):
    d = ok(post(client, _ell_request()))
    cart = d["cartesian"]
    assert cart["corners"] == [1]
    model = robots.load_builtin("panda")
    fid = robots.frame_id(model, "panda_hand")
    q, qd = np.array(d["samples"]["positions"]), np.array(d["samples"]["velocities"])
    speed = robots.frame_speeds(model, q, qd, fid)[:, 0]
    t = np.array(d["samples"]["time"])
    t_c = cart["pose_times"][1]
    assert speed.max() == pytest.approx(0.15, rel=2e-3)
    assert speed[np.abs(t - t_c) <= 0.011].max() < 0.15 * 0.2  # slow on both sides of the corner
    # the same poses in a straight line (the second leg continues the first): no stop
    line = _ell_request()
    p0 = np.array(line["cartesian"]["poses"][0]["position"])
    line["cartesian"]["poses"][2]["position"] = list(p0 + [0.0, 0.35, 0.0])
    d = ok(post(client, line))
    assert d["cartesian"]["corners"] == []
    t = np.array(d["samples"]["time"])
    q, qd = np.array(d["samples"]["positions"]), np.array(d["samples"]["velocities"])
    speed = robots.frame_speeds(model, q, qd, fid)[:, 0]
    near = np.abs(t - d["cartesian"]["pose_times"][1]) <= 0.011
    assert speed[near].min() == pytest.approx(0.15, rel=2e-3)  # cruising through the middle pose


@pytest.mark.parametrize("objective, extra", [("jerk", {}), ("energy", {"torque": "model"}), ("time", {"jerk": 50.0})])
def test_casadi_objectives_stop_at_a_corner(client, objective, extra):
    """The CasADi objectives put a node on each corner with path speed and acceleration 0 (energy
    too: any other acceleration there overshoots the corner inside a stage): joint velocities are
    continuous (0) there, the frame speed limit holds, and the executed tool path stays on the
    commanded polyline. At 24 stages (the default 60 cost about 20 s of IPOPT for the three; the
    corner node and its conditions are the same at any stage count)."""
    body = {**_ell_request(), "gridpoints": 25}
    if objective != "time":
        body["objective"] = objective
    body["limits"].update(extra)
    d = ok(post(client, body))
    cart = d["cartesian"]
    assert cart["corners"] == [1] and d["check"]["feasible"]
    assert d["check"]["max_ratio"]["velocity_jump"] < 1e-3
    assert d["check"]["max_ratio"]["cartesian_linear_velocity"] <= 1 + 1e-3
    grid = d["grid"]
    at = np.flatnonzero(np.isclose(grid["s"], cart["pose_s"][1], rtol=0, atol=1e-12))
    assert at.size == 1 and grid["s_dot"][at[0]] == 0.0 and grid["s_ddot"][at[0]] == 0.0
    assert np.all(np.diff(grid["s"]) > 0)  # never past the corner and back
    model = robots.load_builtin("panda")
    p, _ = robots.frame_placements(model, np.array(d["samples"]["positions"]), robots.frame_id(model, "panda_hand"))
    P = np.array([ps["position"] for ps in body["cartesian"]["poses"]])
    assert _polyline_distance(p, P).max() <= cart["tolerance"]["position"]
