"""POST /v1/trajectories with the CasADi objectives: jerk, energy and jerk-limited time.

Through the real app and worker pool (shared ``client`` fixture). Small grids (gridpoints) keep
each solve well under a second; every 200 must carry a feasible dense check.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation
from test_cartesian_api import PANDA_Q0, frame_pose, pose

from core import robots
from schemas.trajectories import TrajectoryResponse
from service.app import create_app
from service.settings import Settings

PROBLEM = "application/problem+json"
P0 = [0, 0, 0, -1.5, 0, 1.5, 0]
P1 = [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]
P2 = [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]
PANDA = {"robot": "panda", "waypoints": [P0, P1, P2], "limits": {"acceleration": 5.0, "torque": "model"},
         "gridpoints": 31, "sample_period": 0.05}
KINEMATIC = {"waypoints": [[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]], "limits": {"velocity": 1.0, "acceleration": 2.0},
             "gridpoints": 31}


def post(client, body):
    """POST a trajectory request with its grid asked for (these tests check the CasADi grid)."""
    return client.post("/v1/trajectories", json={"include_grid": True, **body})


def ok(r) -> dict:
    assert r.status_code == 200, r.text
    data = r.json()
    TrajectoryResponse.model_validate(data)
    assert data["check"]["feasible"] is True
    if data["solver"]["method"] == "scp-lp-path-parameter-constant-jerk":  # jerk-limited time: core.jerk's LPs
        assert data["solver"]["converged"] is (data["solver"]["estimated_excess"] <= 1e-2)
        assert data["solver"]["status"] == ("converged" if data["solver"]["converged"] else "not-converged")
    else:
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


@pytest.mark.parametrize("move", [1e-8, 1e-6, 2e-6])
def test_jerk_limited_time_answers_tiny_moves_with_velocity_and_jerk_limits_only(client, move):
    """1e-8 to 2e-6 rad with velocity and jerk limits only were a 422 lp-Not Set (with an acceleration
    limit they answered): now a feasible 200 at the pure jerk optimum 4 (d / (2 J))^(1/3) (Ruckig's,
    tests/core/test_jerk.py), the motion's samples starting and ending at rest."""
    data = ok(post(client, {"waypoints": [[0.0], [move]], "limits": {"velocity": 1.0, "jerk": 10.0}}))
    t_star = 4 * (move / 20) ** (1 / 3)
    assert t_star * (1 - 1e-6) <= data["duration"] <= 1.001 * t_star
    assert data["solver"]["converged"] is True


def test_jerk_limited_time_with_end_speeds_has_zero_path_acceleration_at_them(client):
    """A moving end continues a constant-speed motion: s_ddot = 0 there (before: free, a step of
    acceleration into the motion), the dense check (jerk included) feasible."""
    body = {**KINEMATIC, "limits": {**KINEMATIC["limits"], "jerk": 10.0}, "start_path_velocity": 0.2,
            "end_path_velocity": 1e-9}
    del body["gridpoints"]
    data = ok(post(client, body))
    grid = data["grid"]
    assert grid["s_dot"][0] == pytest.approx(0.2) and grid["s_dot"][-1] == pytest.approx(1e-9)
    assert grid["s_ddot"][0] == 0.0 and grid["s_ddot"][-1] == 0.0
    assert data["check"]["max_ratio"]["jerk"] <= 1.001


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


@pytest.mark.parametrize("objective", ["jerk", "energy"])
@pytest.mark.parametrize("step", [1e-2, 1e-5])
def test_ur5_short_moves_without_acceleration_limits(client, objective, step):
    """Issue 12: UR5, two waypoints, no acceleration limit (so its velocity and effort limits
    apply): a 504 after 10 s. The NLP was badly scaled for short moves (SI units: r ~ 1e-2, stage
    durations ~ 1e-3 s, path jerks ~ 1e4 for 0.01 rad): 70 IPOPT iterations at 0.01 rad, 137 at
    1 mrad, out of the CPU budget at 1e-5 rad. In units of the motion (core.optimal.layout.Units)
    the same problem takes as many iterations as a long move."""
    start = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]
    goal = [start[0] + step, *start[1:]]
    data = ok(post(client, {"robot": "ur5", "waypoints": [start, goal], "objective": objective, "gridpoints": 31}))
    assert data["limits_applied"]["torque"]["source"] == ["default"] * 6
    assert data["solver"]["nlp_iterations"] <= 40
    assert data["duration"] == pytest.approx(1.5 * data["minimum_time"], rel=1e-9)


@pytest.fixture(scope="module")
def one_second_client():
    """One worker with a 1 s budget: long for a refusal (~0.03 s), short for the solves refused."""
    settings = Settings(workers=1, max_queue=0, solve_timeout_s=1.0)
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def test_a_solve_predicted_over_the_budget_is_a_422_before_it_runs(one_second_client):
    """Building and solving a 400-stage Panda problem takes seconds (predicted 6 s here). Before,
    the pool's timeout answered 504 after the whole budget and replaced the worker; now
    core.optimal.cost predicts it before any solve: a 422 cap-exceeded at /gridpoints with the
    predicted time and what to change, and no worker is replaced. (With the small pool's 0.1 s
    budget, the refusal itself missed it on a loaded machine: a 504.)"""
    client = one_second_client
    restarts_before = restarts(client)
    t0 = time.perf_counter()
    body = problem(post(client, {**PANDA, "objective": "jerk", "gridpoints": 401}), "/gridpoints", "cap-exceeded")
    assert time.perf_counter() - t0 < 1.0
    details = body["details"]
    assert details["budget"] == "time" and details["time_budget_s"] == 1.0 and details["predicted_s"] > 1.0
    assert "predicted to take" in body["detail"] and "TOPP_SOLVE_TIMEOUT_S" in body["detail"]
    assert restarts(client) == restarts_before


def restarts(client) -> float:
    """The pool's count of workers replaced after a timeout or crash, from /metrics."""
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("topp_pool_worker_restarts "):
            return float(line.split()[1])
    raise AssertionError("/metrics has no topp_pool_worker_restarts")


@pytest.mark.parametrize("objective", ["jerk", "energy"])
def test_every_two_waypoint_grid_answers_or_is_refused_within_the_budget(client, objective):
    """Issue 12: no request valid per the schema holds a worker for the whole budget on two
    waypoints. The stage count is what makes such a request costly: at the largest grid (2000
    stages) the UR5's request is refused before it runs, at 200 stages it answers well within the
    budget of the shared app (60 s)."""
    ur5 = {"robot": "ur5", "waypoints": [[0.0, -1.2, 1.5, -1.9, -1.57, 0.0], [0.5, -1.0, 1.2, -1.5, -1.2, 0.4]],
           "objective": objective}
    body = problem(post(client, {**ur5, "gridpoints": 2001}), "/gridpoints", "cap-exceeded")
    assert body["details"]["stages"] == 2000 and body["details"]["suggested_gridpoints"] < 2001
    t0 = time.perf_counter()
    ok(post(client, {**ur5, "gridpoints": 201}))
    assert time.perf_counter() - t0 < 30.0


def test_objectives_report_a_measured_estimated_excess(client):
    """solver.estimated_excess of the CasADi objectives: measured (a second solve on half the
    stages, and the margins' cost), so it falls with the stage count (order 2: about 4x per
    doubling, here with the margins' constant part), and converged is whether it is <= 1e-2."""
    line = {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 1.0}, "objective": "jerk", "duration": 1.5}
    coarse = ok(post(client, {**line, "gridpoints": 16}))["solver"]
    fine = ok(post(client, {**line, "gridpoints": 61}))["solver"]
    assert coarse["estimated_excess"] > 2 * fine["estimated_excess"] > 0
    assert coarse["converged"] is (coarse["estimated_excess"] <= 1e-2) and fine["converged"] is True


def test_non_convergence_is_solver_failed_naming_the_ipopt_status(client):
    """At exactly the minimum time a smooth (zero end acceleration) motion does not exist on a
    coarse grid: IPOPT proves it infeasible, and no trajectory is returned."""
    body = problem(post(client, {**KINEMATIC, "objective": "jerk", "time_factor": 1.0}), "/objective", "solver-failed")
    status = body["details"]["status"]  # Infeasible_Problem_Detected with IPOPT 3.14 / MUMPS
    assert status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert status in body["detail"]


def _frame_speeds_by_finite_differences(robot: str, frame: str, times, positions) -> tuple[np.ndarray, np.ndarray]:
    """Linear (m/s) and angular (rad/s) speed of ``frame`` from forward kinematics of the joint
    samples, by second-order finite differences in time (independent of the service's Jacobians)."""
    model = robots.load_builtin(robot)
    p, R = robots.frame_placements(model, np.asarray(positions, float), robots.frame_id(model, frame))
    t = np.asarray(times, float)
    linear = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    # angular speed: the rotation between neighbours, over their time step (central)
    rel = Rotation.from_matrix(np.einsum("kji,kjl->kil", R[:-2], R[2:]))
    angular = np.linalg.norm(rel.as_rotvec(), axis=1) / (t[2:] - t[:-2])
    return linear[1:-1], angular


@pytest.mark.parametrize("bound, turn", [("linear_velocity", 0.0), ("angular_velocity", 0.8)])
def test_frame_speed_limit_binds_in_the_jerk_limited_minimum_time(client, bound, turn):
    """limits.cartesian is a constraint of the CasADi NLP too: on a Panda line (turning the hand
    about z by ``turn`` rad for the angular case) the jerk-limited minimum time drives the frame
    speed to its limit and not beyond, by finite differences of forward kinematics."""
    p0, R0 = frame_pose("panda", "panda_hand", PANDA_Q0)
    R1 = R0 @ Rotation.from_rotvec([0.0, 0.0, turn]).as_matrix()
    limit = 0.15 if bound == "linear_velocity" else 0.3
    body = {
        "robot": "panda", "initial_configuration": PANDA_Q0,
        "cartesian": {"frame": "panda_hand", "poses": [pose(p0, R0), pose(p0 + np.array([0.0, 0.3, -0.15]), R1)]},
        "limits": {"acceleration": 5.0, "jerk": 50.0, "cartesian": {bound: limit}},
        "sample_period": 0.002,
    }
    data = ok(post(client, body))
    name = f"cartesian_{bound}"
    assert abs(data["check"]["max_ratio"][name] - 1.0) <= 1e-3
    assert data["check"]["max_ratio"]["jerk"] <= 1.001
    s = data["samples"]
    linear, angular = _frame_speeds_by_finite_differences("panda", "panda_hand", s["time"], s["positions"])
    fd = linear if bound == "linear_velocity" else angular
    assert limit * (1 - 2e-3) <= fd.max() <= limit * (1 + 1e-3)


def _limits_not_met(body: dict) -> str:
    """Solve ``body`` in process (gridpoints dropped: the default stage count, where the TOPP-RA hint
    would blame the path) and return the message of its SolverFailed, which must be limits-not-met
    at gridpoints."""
    from core import pipeline
    from core.budget import Budget
    from core.errors import SolverFailed
    from schemas.convert import trajectory_problem
    from schemas.trajectories import TrajectoryRequest

    body = {k: v for k, v in body.items() if k != "gridpoints"}
    with pytest.raises(SolverFailed) as err:
        pipeline.solve(trajectory_problem(TrajectoryRequest.model_validate(body)), Budget(max_samples=10_000))
    assert err.value.details["status"] == "limits-not-met"
    assert err.value.field == ("gridpoints",)
    return str(err.value)


def test_limits_not_met_after_a_casadi_solve_suggests_more_stages_or_time(monkeypatch):
    """When the CasADi result still exceeds a limit between its collocation points, the 422
    points at gridpoints and says what helps there (more stages, more time), not "smooth the
    path" (the TOPP-RA grid's advice). Provoked in-process: one solve, margins above 1; objective jerk
    (jerk-limited time is core.jerk's, on a path with corners run by run: the next test)."""
    from core.optimal import rounds

    monkeypatch.setattr(rounds, "MAX_ROUNDS", 1)
    monkeypatch.setattr(rounds, "MAX_ROUNDS_EXACT", 1)
    monkeypatch.setattr(rounds, "MARGINS", {q: 1.05 for q in rounds.MARGINS})
    message = _limits_not_met({**KINEMATIC, "objective": "jerk", "interpolation": "linear",
                               "time_factor": 1.05})  # near the minimum time: at its limits
    assert "more gridpoints" in message and "smooth" not in message


def test_limits_not_met_after_the_jerk_limited_lp_suggests_more_stages_or_looser_jerk(monkeypatch):
    """The same for core.jerk (a path without corners, and run by run on one with corners): no rounds,
    margins above 1."""
    from core.jerk import solve as jerk_solve

    monkeypatch.setattr(jerk_solve, "MAX_ROUNDS", 0)
    monkeypatch.setattr(jerk_solve, "MARGINS", {q: 1.05 for q in jerk_solve.MARGINS})
    message = _limits_not_met({**KINEMATIC, "limits": {**KINEMATIC["limits"], "jerk": 10.0}})
    assert "more gridpoints" in message and "looser limits.jerk" in message and "smooth" not in message
    # run by run on a path with corners (a moving start: not the straight runs' S-curves): which run
    message = _limits_not_met({**KINEMATIC, "limits": {**KINEMATIC["limits"], "jerk": 10.0}, "interpolation": "linear",
                               "start_path_velocity": 0.1})
    assert "looser limits.jerk" in message and "run between waypoints 0 and 1" in message


def _random_request(rng) -> dict:
    """A random objective request: kinematic, Panda (torque limits sometimes) or a Panda cartesian
    line with frame speed limits; random interpolation, jerk limits, T, grid and start speed.
    Jerk limits with jerk / energy come with a time_factor >= 2, where the solves stay short."""
    kind = rng.choice(["kinematic", "panda", "cartesian"], p=[0.4, 0.35, 0.25])
    objective = str(rng.choice(["jerk", "energy", "time"] if kind != "kinematic" else ["jerk", "time"]))
    if kind == "kinematic":
        n, k = int(rng.integers(1, 4)), int(rng.integers(2, 6))
        body = {"waypoints": np.cumsum(rng.uniform(-1, 1, (k, n)), axis=0).tolist(),
                "limits": {"velocity": rng.uniform(0.5, 3, n).tolist(), "acceleration": rng.uniform(1, 10, n).tolist()}}
    elif kind == "panda":
        k = int(rng.integers(2, 6))
        body = {"robot": "panda",
                "waypoints": (np.array(P0) + np.cumsum(rng.uniform(-0.3, 0.3, (k, 7)), axis=0)).tolist(),
                "limits": {"acceleration": float(rng.uniform(2, 10))}}
        if rng.random() < 0.6:
            body["limits"]["torque"] = "model"
    else:
        p0, R0 = frame_pose("panda", "panda_hand", PANDA_Q0)
        R1 = R0 @ Rotation.from_rotvec(rng.uniform(-0.3, 0.3, 3)).as_matrix()
        body = {"robot": "panda", "initial_configuration": PANDA_Q0,
                "cartesian": {"frame": "panda_hand",
                              "poses": [pose(p0, R0), pose(p0 + rng.uniform(-0.12, 0.12, 3), R1)]},
                "limits": {"acceleration": 5.0, "cartesian": {"linear_velocity": float(rng.uniform(0.05, 0.4))}}}
        if rng.random() < 0.5:
            body["limits"]["cartesian"]["angular_velocity"] = float(rng.uniform(0.1, 1.0))
    if kind != "cartesian" and rng.random() < 0.5:
        body["interpolation"] = str(rng.choice(["quintic", "natural", "clamped"]))
    if objective == "time" or rng.random() < 0.3:
        body["limits"]["jerk"] = float(rng.uniform(5, 200))
    if objective != "time":
        body["objective"] = objective
        low = 2.0 if "jerk" in body["limits"] else 1.0
        u = rng.random()
        if u < 0.3:
            body["duration"] = float(10 ** rng.uniform(-1, 3))
        elif u < 0.7:
            body["time_factor"] = float(rng.uniform(low, 4))
        elif low > 1:
            body["time_factor"] = low
    if rng.random() < 0.4:
        body["gridpoints"] = int(rng.integers(21, 61))
    if rng.random() < 0.2:
        body["start_path_velocity"] = float(rng.uniform(0, 0.3))
    body["sample_period"] = max(0.02, body.get("duration", 1.0) / 500)
    return body


@pytest.mark.parametrize("seed", range(12))
def test_random_objective_requests_are_feasible_or_a_clear_422(client, seed):
    """Property over random paths, limits and objectives: a 200 carries a feasible dense check,
    the requested boundary speeds and a duration >= the TOPP-RA minimum, and its samples meet the
    joint velocity limits (recomputed here); anything else is a 422 problem naming a field. Never 500."""
    body = _random_request(np.random.default_rng(seed))
    r = post(client, body)
    assert r.status_code in (200, 422), (r.status_code, r.text, body)
    if r.status_code == 422:
        assert r.headers["content-type"].startswith(PROBLEM)
        assert r.json()["pointer"], r.text
        return
    data = ok(r)
    assert data["duration"] >= data["minimum_time"] * (1 - 1e-9)
    if "duration" in body:
        assert data["duration"] == pytest.approx(body["duration"], rel=1e-9)
    grid = data["grid"]
    assert grid["s_dot"][0] == pytest.approx(body.get("start_path_velocity", 0.0), abs=1e-9)
    assert grid["s_dot"][-1] == pytest.approx(0.0, abs=1e-9)
    if data["objective"] != "energy":  # rest ends of jerk and time: no acceleration step
        assert grid["s_ddot"][-1] == pytest.approx(0.0, abs=1e-9)
        if "start_path_velocity" not in body:
            assert grid["s_ddot"][0] == pytest.approx(0.0, abs=1e-9)
    velocity = body["limits"].get("velocity")
    if velocity is not None:
        assert (np.abs(data["samples"]["velocities"]) <= np.asarray(velocity) * (1 + 1e-3)).all()


def test_a_discontinuous_motion_is_refused_as_a_solver_defect():
    """Whatever made it, a trajectory whose velocity steps at a breakpoint is never returned."""
    from core import verify
    from core.errors import SolverFailed
    from core.refusal import raise_if_discontinuous, raise_limits_not_met

    def report(step: float) -> verify.Check:
        jump = verify.Worst(step / 1e-3, 1.0, 0, step, 1e-3)  # velocity limit 1: a step of 1e-3 is ratio 1
        speed = verify.Worst(0.9, 1.5, 0, 0.9, 1.0)
        worst = {"velocity": speed, "velocity_jump": jump}
        return verify.Check(False, {k: w.ratio for k, w in worst.items()}, worst)

    with pytest.raises(SolverFailed) as err:
        raise_limits_not_met(report(0.7), ["joint1"], 10, user_grid=False)
    assert err.value.details["status"] == "discontinuous" and err.value.details["joint"] == "joint1"
    assert "velocity of joint1 steps by 0.7" in str(err.value)
    raise_if_discontinuous(report(1e-6), ["joint1"])  # within the allowance: no error


@pytest.mark.parametrize("objective", ["jerk", "energy", "time"])
def test_a_task_space_line_of_many_ik_points_answers_every_objective(client, objective):
    """A Panda line of 0.34 m has ~35 IK points (34 joint spline pieces): the CasADi objectives
    group the short pieces into segments of stages, so the default grid stays at ~60 stages
    (not 3 per piece); jerk-limited time (core.jerk, the path has no corner) grades its grid by
    the path, about 3 stages per piece and more where the motion is slow; each objective answers a
    feasible 200 (jerk-limited time: jerk ratio <= 1.001 on the dense check)."""
    p0, R0 = frame_pose("panda", "panda_hand", PANDA_Q0)
    body = {"robot": "panda", "initial_configuration": PANDA_Q0,
            "cartesian": {"frame": "panda_hand", "poses": [pose(p0, R0), pose(p0 + np.array([0.0, 0.3, -0.15]), R0)]},
            "limits": {"acceleration": 5.0, "torque": "model"}, "sample_period": 0.05}
    if objective == "time":
        body["limits"]["jerk"] = 50.0
    else:
        body["objective"] = objective
    data = ok(post(client, body))
    pieces = data["cartesian"]["ik_points"] - 1
    assert pieces >= 30
    if objective == "time":
        assert data["solver"]["method"] == "scp-lp-path-parameter-constant-jerk"
        assert 2 * pieces <= data["solver"]["gridpoints"] - 1 <= 6 * pieces
    else:
        assert data["solver"]["gridpoints"] - 1 < 3 * pieces
    assert data["duration"] >= data["minimum_time"] * (1 - 1e-9)
    if objective == "time":
        assert data["check"]["max_ratio"]["jerk"] <= 1.001
    else:
        assert data["duration"] == pytest.approx(1.5 * data["minimum_time"], rel=1e-9)
