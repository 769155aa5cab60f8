"""core.optimal: the CasADi objectives against closed forms, against each other, and against the
dense check; JerkTimedTrajectory against finite differences; solver control.

References: the minimum-jerk quintic s = 10 u^3 - 15 u^4 + 6 u^5 (Flash & Hogan 1985) with
int (d3s/dt3)^2 dt = 720 D^2 / T^5; the minimum-effort cubic 3 u^2 - 2 u^3 of a constant inertia I,
with int tau^2 dt = 12 I^2 D^2 / T^3 (Euler-Lagrange of int qdd^2 dt with rest-to-rest ends).
Stage counts are small to keep the suite fast; each new problem structure costs a CasADi build.
"""

from __future__ import annotations

import re
import time
from dataclasses import replace

import numpy as np
import pytest

from core import optimal, pipeline, topp, verify
from core.errors import BudgetExceeded, Infeasible, InvalidInput, OutOfTime, SolverFailed
from core.limits import Limits
from core.optimal import accuracy, build, cost, rounds, segments, solve
from core.optimal.figures import figures
from core.optimal.layout import Variables
from core.paths import JointPath
from core.profiles.single import minimum_durations, scurve_minimum
from core.robots import from_urdf, load_builtin
from core.trajectory import JerkTimedTrajectory

LINE = np.array([[0.0, 0.0], [1.0, 0.5]])
FAR = Limits.create(2, velocity=50.0, acceleration=500.0)  # never binds in 2 s over ~1.1 rad

# One revolute joint about z, the axis of gravity: no gravity torque, constant inertia
# I = I_zz + m d^2 about the axis (mass 2 kg at d = 0.3 m, I_zz = 0.01 kg m^2): I = 0.19 kg m^2.
TURNTABLE_INERTIA = 0.01 + 2.0 * 0.3**2
TURNTABLE_URDF = """<robot name="turntable">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.3 0 0"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="spin" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="20"/>
  </joint>
</robot>"""

PANDA_PATH = np.array(
    [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]]
)


def test_jerk_objective_reproduces_the_minimum_jerk_quintic():
    path = JointPath(LINE)
    T = 2.0
    res = optimal.optimise(path, FAR, None, "jerk", duration=T, stages=40)
    assert res.status in optimal.ACCEPTED
    t = np.linspace(0.0, T, 1001)
    u = t / T
    s = res.trajectory.path_state(t)[0]
    D = path.length
    assert np.abs(s - D * (10 * u**3 - 15 * u**4 + 6 * u**5)).max() <= 1e-3 * D
    # rest-to-rest: speed and path acceleration zero at both ends
    _, sd, sdd, _ = res.trajectory.path_state(np.array([0.0, T]))
    np.testing.assert_allclose([sd, sdd], 0.0, atol=1e-9)
    # the reported figure against the closed form 720 D^2 / T^5 (piecewise-constant path jerk
    # approximates the quadratic one from above)
    exact = 720 * D**2 / T**5
    assert exact <= res.value["squared_jerk"] <= 1.01 * exact
    assert verify.check(res.trajectory, FAR).feasible


def test_a_long_duration_is_solved_not_refused():
    """duration = 1e4 s (about 1e5 x the minimum time): every stage is longer than the former cap
    of 100 x T_min on a stage's duration, which made IPOPT report Infeasible_Problem_Detected.
    The answer is the same minimum-jerk quintic, slower."""
    path = JointPath(LINE)
    T = 1e4
    res = optimal.optimise(path, FAR, None, "jerk", duration=T, stages=20)
    assert res.trajectory.duration == pytest.approx(T, rel=1e-12)
    u = np.linspace(0.0, 1.0, 501)
    s = res.trajectory.path_state(T * u)[0]
    assert np.abs(s - path.length * (10 * u**3 - 15 * u**4 + 6 * u**5)).max() <= 1e-3 * path.length


def min_jerk_speed_limited(D: float, V: float, T: float, M: int = 60) -> float:
    """The least int j^2 dt of a rest-to-rest motion over D in T with speed <= V at M - 1 instants:
    an independent reference (SLSQP over M equal steps of constant jerk, the states linear in the
    jerks). Converges from above as O(1/M^2): 157.63, 157.15, 157.03 at M = 60, 120, 240 for
    D = V = 1, T = 1.5003."""
    from scipy.optimize import minimize

    dt = T / M
    A = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    b = np.array([dt**3 / 6, dt**2 / 2, dt])
    S = np.zeros((M + 1, 3, M))  # states (r, v, a) after k steps = S[k] @ jerks
    for k in range(M):
        S[k + 1] = A @ S[k]
        S[k + 1][:, k] += b
    cons = [{"type": "eq", "fun": lambda j: S[M] @ j - [D, 0, 0], "jac": lambda j: S[M]},
            {"type": "ineq", "fun": lambda j: V - S[1:M, 1] @ j, "jac": lambda j: -S[1:M, 1]}]
    u = (np.arange(M) + 0.5) / M
    res = minimize(lambda j: dt * j @ j, D / T**3 * (60 - 360 * u + 360 * u**2), jac=lambda j: 2 * dt * j,
                   constraints=cons, method="SLSQP", options={"maxiter": 500, "ftol": 1e-12})
    assert res.success, res.message
    return float(res.fun)


def test_jerk_objective_with_velocity_limits_only():
    """Issue 12: one joint over 1 rad, velocity 1 rad/s and no other limit, time factor 1.5. Well
    posed (the quintic would peak at 1.25 rad/s, so the limit binds), yet IPOPT stopped with
    Error_In_Step_Computation: TOPP-RA's warm start steps in speed and has no jerk in its stages,
    and the objective was scaled by 1 / 7e-28. Against an independent solve of the same problem
    (``min_jerk_speed_limited``) and the unconstrained quintic's 720 D^2 / T^5 below it."""
    path = JointPath(np.array([[0.0], [1.0]]))
    limits = Limits.create(1, velocity=1.0)
    res = optimal.optimise(path, limits, None, "jerk")
    T = res.trajectory.duration
    assert T == pytest.approx(1.5 * res.minimum_time, rel=1e-12) and res.minimum_time == pytest.approx(1.0, rel=1e-3)
    report = verify.check(res.trajectory, limits)
    assert report.feasible and report.max_ratio["velocity"] > 0.99  # the limit binds
    reference = min_jerk_speed_limited(1.0, 1.0, T)
    assert 720 / T**5 < reference
    assert 0.995 * reference <= res.value["squared_jerk"] <= 1.02 * reference


@pytest.mark.parametrize("size", [1e-2, 1e-5])
def test_a_motion_and_its_scaled_copy_have_one_solution(size):
    """The problem scaled in length (waypoints and limits x ``size``) is the same problem: the
    same duration, the objective x size^2, and about as many IPOPT iterations (the NLP's variables
    are O(1) in its units, layout.Units). Before, 1e-5 rad with a velocity limit returned a
    squared jerk of 188 size^2 instead of 159 size^2, and the UR5's 0.01 rad motions took 70 to
    137 iterations where 1 rad took 19."""
    line = np.array([[0.0], [1.0]])
    base = optimal.optimise(JointPath(line), Limits.create(1, velocity=1.0), None, "jerk", duration=1.5, stages=30)
    small = optimal.optimise(JointPath(size * line), Limits.create(1, velocity=size), None, "jerk", duration=1.5,
                             stages=30)
    assert small.value["squared_jerk"] == pytest.approx(base.value["squared_jerk"] * size**2, rel=1e-4)
    assert small.nlp_iterations <= base.nlp_iterations + 5


@pytest.mark.parametrize("stages", [10, 20, 40])
def test_estimated_excess_of_the_jerk_objective_against_the_quintic(stages):
    """solver.estimated_excess is measured (a second solve on half the stages, order 2, and the
    margins' cost by IPOPT's multipliers), never a constant: on the minimum-jerk line its estimate
    follows the true excess over 720 D^2 / T^5 (0.052, 0.0126, 0.0031 at 10, 20, 40 stages) within
    20%, and the order 2 it assumes shows: the true excess falls 4x per doubling."""
    path = JointPath(LINE)
    res = optimal.optimise(path, FAR, None, "jerk", duration=2.0, stages=stages)
    true = res.value["squared_jerk"] / (720 * path.length**2 / 2.0**5) - 1
    assert res.accuracy.half_stages == stages // 2
    assert 0.8 * true <= res.estimated_excess <= 1.2 * true
    assert res.converged == (res.estimated_excess <= 1e-2)
    assert true * stages**2 == pytest.approx(5.0, rel=0.05)  # C / N^2: 5.2, 5.1, 5.0


def test_estimated_excess_under_a_binding_velocity_limit():
    """The velocity-limited line of ``test_jerk_objective_with_velocity_limits_only`` in 1.5 s: the
    optimum, Richardson-extrapolated (order 2) from the independent solve at 60 and 120 steps, is
    156.99; at 30 and 60 stages the answer exceeds it by 2.2% and 1.0%, of which the velocity
    margin (0.1%) costs 0.4% at every stage count. The estimate sees both parts."""
    path = JointPath(np.array([[0.0], [1.0]]))
    limits = Limits.create(1, velocity=1.0)
    coarse, fine = (min_jerk_speed_limited(1.0, 1.0, 1.5, M) for M in (60, 120))
    optimum = fine - (coarse - fine) / 3
    for stages in (30, 60):
        res = optimal.optimise(path, limits, None, "jerk", duration=1.5, stages=stages)
        true = res.value["squared_jerk"] / optimum - 1
        assert 0.7 * true <= res.estimated_excess <= 1.3 * true, stages
        assert res.accuracy.margins / res.value["squared_jerk"] == pytest.approx(0.004, rel=0.25)
    assert res.converged  # 60 stages: 0.8% estimated


def test_estimated_excess_of_the_energy_objective_against_the_cubic():
    """The turntable's least effort 12 I^2 D^2 / T^3: the minimum-effort cubic has a constant
    jerk, so every stage count represents it exactly. The true excess is 0 and so is the estimate;
    with a velocity limit that binds (the cubic peaks at 1.5 D / T = 1.2 rad/s), it is not."""
    robot = from_urdf(TURNTABLE_URDF)
    path = JointPath(np.array([[0.0], [1.2]]))
    limits = Limits.for_robot(robot, 1, robot.joint_names, acceleration=100.0)
    res = optimal.min_energy(path, limits, robot, duration=1.5, stages=20)
    assert res.value["energy"] == pytest.approx(12 * TURNTABLE_INERTIA**2 * 1.2**2 / 1.5**3, rel=1e-9)
    assert res.estimated_excess < 1e-6 and res.converged
    bound = replace(limits, velocity=np.array([1.0]))
    res = optimal.min_energy(path, bound, robot, duration=1.5, stages=20)
    assert 1e-4 < res.estimated_excess < 0.05


def test_estimated_excess_of_the_jerk_limited_time_against_the_s_curve():
    """Straight line, joint 0 moving 1 rad (joint 1 half of it) at velocity 1, acceleration 2,
    jerk 10: the exact minimum time is the S-curve's, 2 (v/a + a/j) + (D - v (v/a + a/j)) / v = 1.7 s.
    The relative excess of the duration and its estimate agree within a factor 2 (the margins
    and the rounds' tightening make the true excess move less regularly with the stage count)."""
    path = JointPath(LINE)
    limits = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    for stages in (30, 60):
        res = optimal.optimise(path, limits, None, "time", stages=stages)
        true = res.trajectory.duration / 1.7 - 1
        assert 0 < true < 5e-3
        assert 0.5 * true <= res.estimated_excess <= 2 * true, stages
        assert res.converged


def test_a_request_predicted_over_its_time_budget_is_refused_before_solving():
    """core.optimal.cost: 1000 stages of the Panda with torque limits are predicted at more than
    half a 10 s budget: BudgetExceeded at gridpoints before any IPOPT solve or build (no NLP is
    built), naming the prediction and gridpoints that fit; the same at the default
    60 stages is admitted and answers."""
    robot = load_builtin("panda")
    limits = Limits.for_robot(robot, 7, robot.joint_names, acceleration=5.0, torque="model")
    path = JointPath(PANDA_PATH[:2])
    build.clear_cache()
    with pytest.raises(BudgetExceeded) as err:
        optimal.optimise(path, limits, robot, "jerk", stages=1000, budget_s=10.0)
    assert build.built() == 0  # refused before any NLP was built (so before any IPOPT solve)
    assert err.value.field == ("gridpoints",)
    d = err.value.details
    assert d["budget"] == "time" and d["predicted_s"] > 5.0 and d["time_budget_s"] == 10.0
    assert 5 <= d["suggested_gridpoints"] < 1000
    assert f"gridpoints <= {d['suggested_gridpoints']}" in str(err.value)
    assert "TOPP_SOLVE_TIMEOUT_S" in str(err.value)
    res = optimal.optimise(path, limits, robot, "jerk", budget_s=10.0)
    assert verify.check(res.trajectory, limits, robot).feasible


def test_no_stage_count_is_suggested_below_what_the_paths_layout_takes():
    """cost.check with ``least``: a 60-waypoint blended walk takes 175 stages whatever is asked; a
    count that fits below that is not suggested (it was: gridpoints <= 47), and the message says
    how many stages the path takes."""
    pred = cost.Prediction(((cost.Structure(175, 5, 7, 3, True), False), (cost.Structure(175, 5, 7, 3, True), False)))
    assert 4 <= pred.fitting(175, 0.5) < 175  # what half of a 1 s budget fits: the prediction alone suggests it
    with pytest.raises(BudgetExceeded) as err:
        cost.check(pred, 1.0, "energy", 175, least=175)
    assert err.value.details["suggested_gridpoints"] is None
    assert "gridpoints <=" not in str(err.value) and "take 175 stages at least" in str(err.value)
    with pytest.raises(BudgetExceeded) as err:
        cost.check(pred, 1.0, "energy", 175, least=4)
    assert err.value.details["suggested_gridpoints"] == pred.fitting(175, 0.5) + 1


def test_the_suggested_stage_count_is_the_largest_that_fits():
    """cost.Prediction.fitting: the prediction grows faster than N with dynamics (the per-iteration
    cost per stage grows with N, measured), so the stage count that fits is searched, not scaled."""
    pred = cost.Prediction(((cost.Structure(2000, 3, 6, 2, True), False), (cost.Structure(1000, 3, 6, 2, True), False)))
    fit = pred.fitting(2000, 5.0)
    assert pred.scaled(fit / 2000).seconds <= 5.0 < pred.scaled((fit + 1) / 2000).seconds
    assert fit > int(2000 * 5.0 / pred.seconds)  # more than linear scaling would allow
    assert pred.fitting(2000, 1e-6) == 0


@pytest.mark.parametrize("case", ["one joint", "panda torque"])
def test_the_cost_prediction_admits_requests_at_the_default_stages(case):
    """Refusals must not turn away what finishes: at the default stages these requests are predicted
    well inside the refusal threshold (half the service's default budget), and the prediction counts the two
    solves the call makes. Its calibration against measured CPU time is a benchmark
    (tests/bench/bench_optimal_cost.py), not a timed test."""
    if case == "one joint":
        path, limits, robot = JointPath(np.array([[0.0], [1.0]])), Limits.create(1, velocity=1.0), None
    else:
        robot = load_builtin("panda")
        limits = Limits.for_robot(robot, 7, robot.joint_names, acceleration=5.0, torque="model")
        path = JointPath(PANDA_PATH[:2])
    res = optimal.optimise(path, limits, robot, "jerk", stages=60, budget_s=100.0)
    assert res.nlp_iterations >= 2 * cost.TYPICAL_ITERATIONS / 3  # two solves, as predicted
    assert 0 < res.predicted_seconds < 0.25 * 10.0, res.predicted_seconds  # 10 s: TOPP_SOLVE_TIMEOUT_S default


def test_jerk_objective_on_an_ell_with_a_corner_is_two_minimum_jerk_quintics():
    """Joint path (0,0) -> (1,0) -> (1,1) with a corner at the middle waypoint: the motion stops
    there (speed and path acceleration 0), so each leg is a rest-to-rest line; least total jerk
    720 (D1^2/T1^5 + D2^2/T2^5) with T1 + T2 = T and D1 = D2 splits T in halves, and each leg is
    the minimum-jerk quintic in its half."""
    path = JointPath(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), corners=[1])
    T = 4.0
    res = optimal.optimise(path, FAR, None, "jerk", duration=T, stages=40)
    traj = res.trajectory
    t = np.linspace(0.0, T, 2001)
    q = traj.evaluate(t).positions
    u = np.clip(np.where(t <= T / 2, t / (T / 2), t / (T / 2) - 1.0), 0.0, 1.0)
    quintic = 10 * u**3 - 15 * u**4 + 6 * u**5
    expected = np.where((t <= T / 2)[:, None], np.column_stack([quintic, 0 * u]), np.column_stack([1 + 0 * u, quintic]))
    assert np.abs(q - expected).max() <= 1e-3
    _, sd, sdd, _ = traj.path_state(np.array([T / 2]))
    assert abs(traj.waypoint_times()[1] - T / 2) <= 1e-3 * T
    np.testing.assert_allclose([sd[0], sdd[0]], 0.0, atol=1e-6)
    report = verify.check(traj, FAR)
    assert report.feasible and report.max_ratio["velocity_jump"] < 1e-3


def test_group_starts_a_segment_at_every_corner():
    d = np.full(12, 0.1)  # twelve short pieces: grouped, but never across a corner
    first = optimal.group_pieces(d, 10, breaks=[5, 11])
    assert 5 in first and 11 in first and first[0] == 0 and first[-1] == 12
    assert len(optimal.group_pieces(d, 10)) < len(d) + 1  # without breaks: still grouped


def test_jerk_objective_on_a_quintic_path_through_the_same_line():
    path = JointPath(LINE, interpolation="quintic")
    res = optimal.optimise(path, FAR, None, "jerk", duration=2.0, stages=40)
    u = np.linspace(0, 1, 201)
    s = res.trajectory.path_state(2.0 * u)[0]
    assert np.abs(s - path.length * (10 * u**3 - 15 * u**4 + 6 * u**5)).max() <= 1e-3 * path.length


def test_energy_objective_reproduces_the_minimum_effort_cubic():
    robot = from_urdf(TURNTABLE_URDF)
    D, T = 1.2, 1.5
    path = JointPath(np.array([[0.0], [D]]))
    limits = Limits.for_robot(robot, 1, robot.joint_names, acceleration=100.0)
    res = optimal.min_energy(path, limits, robot, duration=T, stages=40)
    t = np.linspace(0.0, T, 1001)
    u = t / T
    q = res.trajectory.evaluate(t).positions[:, 0]
    assert np.abs(q - D * (3 * u**2 - 2 * u**3)).max() <= 1e-3 * D
    exact = 12 * TURNTABLE_INERTIA**2 * D**2 / T**3
    assert exact * (1 - 1e-6) <= res.value["energy"] <= 1.01 * exact
    # the torques of the energy figure are Pinocchio's: no gravity about a vertical axis
    tau = res.trajectory.evaluate_with_torques(t, robot).torques[:, 0]
    qdd = res.trajectory.evaluate(t).accelerations[:, 0]
    np.testing.assert_allclose(tau, TURNTABLE_INERTIA * qdd, atol=1e-9)


def test_energy_objective_with_a_jerk_limit_starts_and_ends_without_an_acceleration_step():
    """The minimum-effort cubic starts from rest with qdd = 6 D / T^2: a step of acceleration, an
    infinite jerk at t = 0 that the dense check (inside the trajectory) cannot see. With
    limits.jerk the energy objective, like jerk and time, starts and ends with zero acceleration."""
    robot = from_urdf(TURNTABLE_URDF)
    path = JointPath(np.array([[0.0], [1.2]]))
    limits = Limits.for_robot(robot, 1, robot.joint_names, acceleration=100.0, jerk=20.0)
    res = optimal.min_energy(path, limits, robot, duration=1.5, stages=40)
    ends = res.trajectory.evaluate(np.array([0.0, 1.5]))
    np.testing.assert_allclose(ends.accelerations, 0.0, atol=1e-9)
    np.testing.assert_allclose(ends.velocities, 0.0, atol=1e-9)
    report = verify.check(res.trajectory, limits, robot)
    assert report.feasible and report.max_ratio["jerk"] <= 1.001


@pytest.fixture(scope="module")
def panda_results():
    robot = load_builtin("panda")
    limits = Limits.for_robot(robot, 7, robot.joint_names, acceleration=5.0, torque="model")
    path = JointPath(PANDA_PATH)
    out = {obj: optimal.optimise(path, limits, robot, obj, time_factor=1.4, stages=30) for obj in ("jerk", "energy")}
    return robot, limits, out


def test_panda_energy_and_jerk_objectives_beat_each_other_and_stretched_toppra(panda_results):
    robot, limits, res = panda_results
    jerk, energy = res["jerk"], res["energy"]
    for r in (jerk, energy):
        assert verify.check(r.trajectory, limits, robot).feasible
        assert r.trajectory.duration == pytest.approx(1.4 * r.minimum_time, rel=1e-9)
        assert r.comparison["duration"] == pytest.approx(r.trajectory.duration, rel=1e-12)
    # energy: below the stretched TOPP-RA solution's and the jerk objective's
    assert energy.value["energy"] < energy.comparison["energy"]
    assert energy.value["energy"] < jerk.value["energy"]
    # jerk: below the energy objective's; TOPP-RA's path acceleration steps, so its jerk is
    # impulsive and its integrated squared jerk infinite (None)
    assert jerk.value["squared_jerk"] < energy.value["squared_jerk"]
    assert jerk.comparison["squared_jerk"] is None
    assert jerk.comparison["squared_jerk_inside_stages"] > 0


def test_stretched_toppra_figures_scale_as_uniform_time_scaling(panda_results):
    """Stretching by k divides the energy's acceleration part, not gravity: check the jerk part,
    which scales exactly as 1 / k^5 (jerk ~ k^-3, squared, times dt ~ k)."""
    robot, limits, _ = panda_results
    traj = topp.time_optimal(JointPath(PANDA_PATH), limits, robot).trajectory
    w = np.ones(7)
    base = optimal.figures(traj, robot, w)
    k = 1.7
    stretched = optimal.figures(traj, robot, w, duration=k * traj.duration)
    assert stretched["squared_jerk_inside_stages"] == pytest.approx(base["squared_jerk_inside_stages"] / k**5, rel=1e-9)


def test_jerk_limited_minimum_time():
    path = JointPath(np.array([[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]]))
    base = Limits.create(2, velocity=1.0, acceleration=2.0)
    t_min = topp.time_optimal(path, base).trajectory.duration
    durations = []
    for jerk in (4.0, 15.0, 80.0):
        limits = replace(base, jerk=np.full(2, jerk))
        res = optimal.optimise(path, limits, None, "time", stages=40)
        report = verify.check(res.trajectory, limits)
        assert report.feasible
        assert report.max_ratio["jerk"] <= 1.001
        assert res.trajectory.duration >= t_min
        assert res.minimum_time == pytest.approx(t_min, rel=1e-12)
        durations.append(res.trajectory.duration)
    assert durations[0] > durations[1] > durations[2]
    assert durations[2] < 1.1 * t_min  # approaching the jerk-free minimum


def test_duration_below_the_minimum_time_is_infeasible_and_states_it():
    path = JointPath(LINE)
    t_min = topp.time_optimal(path, FAR).trajectory.duration
    with pytest.raises(Infeasible) as err:
        optimal.optimise(path, FAR, None, "jerk", duration=0.9 * t_min, stages=10)
    assert err.value.field == ("duration",)
    assert err.value.details["minimum_time"] == pytest.approx(t_min)
    assert f"{t_min:.6g}" in str(err.value)
    with pytest.raises(Infeasible) as err:
        optimal.optimise(path, FAR, None, "jerk", time_factor=0.5, stages=10)
    assert err.value.field == ("time_factor",)


def test_input_errors():
    path = JointPath(LINE)
    with pytest.raises(InvalidInput) as err:
        optimal.optimise(path, FAR, None, "energy", stages=10)
    assert err.value.field == ("robot",)
    with pytest.raises(InvalidInput) as err:
        optimal.optimise(path, FAR, None, "time", stages=10)
    assert err.value.field == ("limits", "jerk")
    with pytest.raises(InvalidInput) as err:
        optimal.optimise(path, FAR, None, "jerk", weights=[1.0, 2.0, 3.0], stages=10)
    assert err.value.field == ("weights",)
    with pytest.raises(InvalidInput) as err:
        optimal.optimise(path, FAR, None, "jerk", weights=[1.0, -2.0], stages=10)
    assert err.value.field == ("weights", 1)
    with pytest.raises(InvalidInput):
        optimal.optimise(path, FAR, None, "jerk", weights=0.0, stages=10)


def test_weights_shift_the_jerk_between_joints():
    """On a two-joint path whose joints move by different amounts, a heavy weight on joint 0
    lowers joint 0's integrated squared jerk relative to the unweighted solution."""
    path = JointPath(np.array([[0.0, 0.0], [1.0, 0.2], [1.2, 1.0]]))

    def per_joint(res):
        t = np.linspace(0, res.trajectory.duration, 4001)
        return (res.trajectory.evaluate(t).jerks ** 2).mean(axis=0)

    plain = optimal.optimise(path, FAR, None, "jerk", duration=3.0, stages=30)
    heavy = optimal.optimise(path, FAR, None, "jerk", duration=3.0, stages=30, weights=[100.0, 1.0])
    assert per_joint(heavy)[0] < per_joint(plain)[0]
    assert heavy.value["squared_jerk"] > plain.value["squared_jerk"]  # weighted figure


def test_non_convergence_names_the_ipopt_status(monkeypatch):
    monkeypatch.setattr(build, "MAX_ITER", 1)
    with pytest.raises(SolverFailed) as err:
        optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=12)
    assert err.value.details["status"] == "Maximum_Iterations_Exceeded"
    assert "Maximum_Iterations_Exceeded" in str(err.value)


def test_stages_that_do_not_join_are_never_returned():
    """An accepted IPOPT point may violate the continuity constraints (Solved_To_Acceptable_Level
    allows 1e-2): the trajectory would jump at a node, which the dense check of limits does not
    see. Every accepted solve passes ``solve.check_continuity``: here the real solution's decision
    vector (r = s on this line) passes, and the same with one interior node moved by 1e-4 rad is refused."""
    res = optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=12)
    traj = res.trajectory
    variables = Variables(12)
    x = variables.pack(np.column_stack([traj.s - traj.s[0], traj.s_dot, traj.s_ddot]), traj.s_dddot, np.diff(traj.t))
    solve.check_continuity(variables, x, res.status, res.nlp_iterations)
    variables.states(x)[5, 0] += 1e-4  # r of node 5
    with pytest.raises(SolverFailed) as err:
        solve.check_continuity(variables, x, "Solved_To_Acceptable_Level", res.nlp_iterations)
    assert err.value.details["status"] == "discontinuous"
    assert err.value.details["ipopt_status"] == "Solved_To_Acceptable_Level"


def test_cpu_budget_stops_ipopt(monkeypatch):
    """A budget far below the predicted cost is refused before solving; where the prediction
    admits it (here made to admit anything), IPOPT stops itself at the budget."""
    with pytest.raises(BudgetExceeded) as err:
        optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=14, budget_s=1e-6)
    assert err.value.details["budget"] == "time"
    monkeypatch.setattr(cost, "SHARE", 1e12)
    with pytest.raises(OutOfTime) as err:  # ran out while solving: the service's 504, not a 422
        optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=14, budget_s=1e-6)
    # the request's deadline (Tally.stop_at), or IPOPT's own caps per solve
    assert err.value.details["status"] in solve.OUT_OF_TIME and err.value.field == ("gridpoints",)
    assert "time budget" in str(err.value)


def test_every_ipopt_solve_stops_at_the_requests_deadline(monkeypatch):
    """The cached solver's own caps count from each solve's start: a request whose first solve ran
    long could start a re-solve with the whole cap again and pass the budget (a 504 after 10 s on a
    60-waypoint blended path). Tally.stop_at stops every solve at the request's deadline."""
    monkeypatch.setattr(cost, "SHARE", 1e12)  # admitted whatever the prediction
    tally = solve.Tally(stop_at=time.perf_counter() - 1.0)  # passed already: the first iteration stops
    problem = rounds.Problem.create(JointPath(LINE), FAR, None, "jerk", 2.0,
                                    topp.time_optimal(JointPath(LINE), FAR).trajectory, np.ones(2), 0.0, 0.0, 14,
                                    None)
    with pytest.raises(OutOfTime) as err:
        problem.solve(tally)
    assert err.value.details["status"] == "User_Requested_Stop" and "time budget" in str(err.value)
    assert optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=14).trajectory is not None


def test_solver_prints_nothing_on_stdout(capfd):
    build.clear_cache()  # the build as well as the solve
    capfd.readouterr()
    optimal.optimise(JointPath(LINE), FAR, None, "jerk", duration=2.0, stages=16)
    out, _ = capfd.readouterr()
    assert out == ""


def test_jerk_timed_trajectory_derivatives_match_finite_differences():
    path = JointPath(np.array([[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]]), interpolation="quintic")
    rng = np.random.default_rng(3)
    N = 7
    t = np.concatenate(([0.0], np.cumsum(rng.uniform(0.2, 0.4, N))))
    j = rng.uniform(-1, 1, N)
    s, v, a = [0.0], [3.0], [0.0]  # fast enough that s(t) keeps increasing
    for h, jj in zip(np.diff(t), j, strict=True):  # integrate the stages exactly
        s.append(s[-1] + v[-1] * h + a[-1] * h**2 / 2 + jj * h**3 / 6)
        v.append(v[-1] + a[-1] * h + jj * h**2 / 2)
        a.append(a[-1] + jj * h)
    assert min(v) > 0
    scale = 0.9 * path.length / s[-1]  # stay inside the path
    traj = JerkTimedTrajectory(path, t, np.array(s) * scale, np.array(v) * scale, np.array(a) * scale, j * scale)
    mids = 0.5 * (t[:-1] + t[1:])
    h = 1e-5
    smp = traj.evaluate(np.concatenate([mids - h, mids, mids + h]))
    k = mids.size
    for name, lower in (("velocities", "positions"), ("accelerations", "velocities"), ("jerks", "accelerations")):
        low = getattr(smp, lower)
        fd = (low[2 * k :] - low[:k]) / (2 * h)
        np.testing.assert_allclose(getattr(smp, name)[k : 2 * k], fd, rtol=1e-5, atol=1e-6)
    # the waypoints' times are where s(t) passes the knots
    wt = traj.waypoint_times()
    inside = path.knots < traj.s[-1]
    np.testing.assert_allclose(traj.path_state(wt[inside][1:])[0], path.knots[inside][1:], atol=1e-9)
    assert np.all(np.isin(traj.t, traj.breakpoints()))


@pytest.mark.parametrize("seed", range(4))
def test_random_paths_pass_the_dense_check(seed):
    """Property: on random 3-joint paths, the jerk objective and the jerk-limited time meet every
    limit on the dense samples of core.verify (the judge of every returned trajectory)."""
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.uniform(-0.8, 0.8, (4, 3)), axis=0)
    path = JointPath(waypoints, interpolation="quintic" if seed % 2 else "cubic")
    limits = Limits.create(3, velocity=[1.0, 1.5, 2.0], acceleration=[3.0, 2.0, 4.0], jerk=[20.0, 30.0, 15.0])
    for objective in ("jerk", "time"):
        res = optimal.optimise(path, limits, None, objective, stages=30)
        report = verify.check(res.trajectory, limits)
        assert report.feasible, (objective, report.max_ratio)
        assert res.trajectory.duration >= res.minimum_time


def test_a_random_many_piece_path_passes_the_dense_check_on_grouped_stages():
    """12 random waypoints (11 short pieces) at 12 stages, the jerk objective: on grouped
    segments the solution moves collocation points to other pieces (re-assigned and re-solved,
    up to MAX_REASSIGN times a round) and exceeds limits between them (margins tightened, in all
    stages where once did not reduce the excess), round after round; the answer passes the
    dense check, still on the grouped grid."""
    rng = np.random.default_rng(1)
    path = JointPath(np.cumsum(rng.uniform(-0.3, 0.3, (12, 3)), axis=0))
    limits = Limits.create(3, velocity=[1.0, 1.5, 2.0], acceleration=[3.0, 2.0, 4.0], jerk=[20.0, 30.0, 15.0])
    res = optimal.optimise(path, limits, None, "jerk", stages=12)
    assert verify.check(res.trajectory, limits).feasible
    assert res.grid_size == 13 < 3 * (path.knots.size - 1)
    assert len(res.rounds) > 1 + rounds.MAX_REASSIGN


@pytest.mark.parametrize("objective, limited, dynamics, frame", [
    ("jerk", ("velocity", "acceleration", "torque"), True, False),
    ("energy", ("velocity",), True, False),
    ("time", ("velocity", "acceleration", "jerk"), False, False),
    ("time", ("velocity", "jerk"), False, True),  # with the frame speed constraint
])
def test_stage_wise_derivatives_equal_casadi_automatic_differentiation(objective, limited, dynamics, frame):
    """The hand-assembled Jacobian, gradient and Hessian given to IPOPT against CasADi's AD of
    the same NLP (f, g) at a random point."""
    ca = optimal.load_backend()
    solver = build.nlp(8, 3, objective, limited, dynamics, None, frame).cold
    oracle = solver.oracle()
    x, p = ca.MX.sym("x", oracle.size1_in(0)), ca.MX.sym("p", oracle.size1_in(1))
    out = oracle(x=x, p=p)
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", out["g"].shape[0])
    ref = ca.Function("ref", [x, p, lam_f, lam_g], [
        ca.jacobian(out["g"], x), ca.gradient(out["f"], x),
        ca.triu(ca.hessian(lam_f * out["f"] + ca.dot(lam_g, out["g"]), x)[0]),
    ])
    rng = np.random.default_rng(1)
    xv, pv = rng.uniform(0.1, 1.0, x.shape[0]), rng.uniform(0.1, 1.0, p.shape[0])
    lg = rng.normal(size=lam_g.shape[0])
    jac, grad, hess = (np.array(v.full()) for v in ref(xv, pv, 0.7, lg))
    jac_g = np.array(solver.get_function("nlp_jac_g")(xv, pv)[1].full())
    np.testing.assert_allclose(jac_g, jac, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.array(solver.get_function("nlp_grad_f")(xv, pv)[1].full()).ravel(), grad.ravel(),
                               rtol=1e-12, atol=1e-12)
    mine = np.array(solver.get_function("nlp_hess_l")(xv, pv, 0.7, lg).full())
    np.testing.assert_allclose(mine, hess, rtol=1e-10, atol=1e-10 * np.abs(hess).max())


def test_a_jerk_timed_trajectory_on_a_cartesian_path_is_tracked_at_its_own_path_position():
    """core.cartesian measures the frame's deviation at the path position the trajectory is at.
    A JerkTimedTrajectory knows it exactly (``timing``); recovering it from q(t) by nearest path
    samples picked a wrong place on this six-pose zig-zag and reported 8 cm off the commanded path
    (a false 422 off-path for every CasADi objective) though q(t) is on the joint path exactly."""
    from scipy.spatial.transform import Rotation

    from core import cartesian, robots

    robot = load_builtin("panda")
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785])
    p, R = robots.frame_placements(robot, q0[None], robots.frame_id(robot, "panda_hand"))
    k = np.arange(6)
    poses = p[0] + np.column_stack([np.zeros(6), 0.06 * k, 0.05 * (k % 2)])
    rotations = np.array([R[0] @ Rotation.from_rotvec([0, 0, 0.1 * (i % 2)]).as_matrix() for i in k])
    plan = cartesian.plan(robot, "panda_hand", poses, rotations, "decoupled", q0, 1e-4, 1e-3)
    path, T = plan.path, 2.0
    t = np.linspace(0.0, T, 5)
    v = path.length / T  # constant path speed: s(t) = s0 + v t, exactly
    traj = JerkTimedTrajectory(path, t, path.knots[0] + v * t, np.full(5, v), np.zeros(5), np.zeros(4))
    deviation = cartesian.tracking(plan, traj, verify.check_times(traj))
    assert deviation.position <= 1e-4 and deviation.orientation <= 1e-3
    pose_times = cartesian.path_times(plan, traj, plan.task.knots)
    np.testing.assert_allclose(pose_times, (plan.task.knots - path.knots[0]) / v, atol=1e-9)


def _many_waypoints(K: int, amplitude: float = 0.15) -> np.ndarray:
    """K Panda waypoints on a smooth curve (K - 1 short spline pieces), waving by ``amplitude`` rad."""
    p0, p1 = PANDA_PATH[0], PANDA_PATH[2]
    u = np.linspace(0.0, 1.0, K)[:, None]
    return p0 + (p1 - p0) * u + amplitude * np.sin(2 * np.pi * u * np.arange(1, 8) / 3)


def test_grouping_keeps_long_pieces_alone_and_groups_short_ones():
    """Segments of ``group_pieces``: every piece lasting 3 stages or more alone, short ones together
    until they last that long; the segments cover all pieces in order."""
    d = np.array([5.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 4.0, 0.2, 0.2])  # 10 s, N = 10: 3 stages = 3 s
    first = optimal.group_pieces(d, 10)
    assert first[0] == 0 and first[-1] == d.size and np.all(np.diff(first) > 0)
    assert list(first) == [0, 1, 7, 8, 10]  # 5 s alone; six 0.1 s together; 4 s alone; the rest
    assert list(optimal.group_pieces(np.full(6, 1.0), 60)) == list(range(7))  # the standard case: unchanged



def test_short_blends_are_segments_of_their_own_and_long_ones_change_nothing():
    """Segments.create with ``blends``: a blend (odd pieces here) shorter than 3 stages is a segment
    of BLEND_STAGES stages at least, a short line between blends of 1, every stage BLEND_POINTS
    points; where every blend lasts 3 stages or more the layout is the one without blends."""
    d = np.array([3.0, 0.2, 0.1, 0.2, 4.0, 0.3, 2.2])  # 10 s, N = 10: 3 stages = 3 s
    knots = np.concatenate(([0.0], np.cumsum(d)))
    seg = segments.Segments.create(d, 10, knots, blends=[1, 3, 5])
    assert list(seg.first) == list(range(8)) and seg.points == segments.BLEND_POINTS
    assert list(seg.n_g[[1, 3, 5]] >= segments.BLEND_STAGES) == [True] * 3
    assert seg.n_g[[2, 6]].min() >= 1 and seg.n_g[[0, 4]].min() >= segments.MIN_PER_SEGMENT  # 2.2 s: short
    assert seg.stages == 2 * 3 + 3 * 2 + 2 * 1  # the least of each, over N = 10
    plain = segments.Segments.create(d, 10, knots)
    assert list(plain.first) == [0, 1, 4, 5, 7] and plain.points == 3  # the blends grouped with lines
    long = np.array([3.0, 3.5, 3.0, 3.5])
    with_blends = segments.Segments.create(long, 20, np.r_[0.0, np.cumsum(long)], blends=[1, 3])
    without = segments.Segments.create(long, 20, np.r_[0.0, np.cumsum(long)])  # 3 stages: 1.95 s
    assert (list(with_blends.first), list(with_blends.n_g), with_blends.points) == (
        list(without.first), list(without.n_g), without.points)

MANY_STAGES = 20  # with 19 pieces a piece lasts about one stage, as 59 pieces do at the default 60


@pytest.fixture(scope="module")
def many_piece_results():
    """A 20-waypoint Panda path (19 pieces) with torque and jerk limits, each objective at 20
    stages: grouped segments (6, of 4 pieces mostly). Small, so that the exact layout's solves in
    the comparison stay short; the curve waves gently (0.02 rad), so that, as on a 60-waypoint
    path, q''' steps little at the knots inside grouped stages."""
    robot = load_builtin("panda")
    limits = Limits.for_robot(robot, 7, robot.joint_names, acceleration=5.0, torque="model")
    path = JointPath(_many_waypoints(20, amplitude=0.02))
    out = {obj: optimal.optimise(path, limits, robot, obj, stages=MANY_STAGES) for obj in ("jerk", "energy")}
    jerk_limits = replace(limits, jerk=np.full(7, 50.0))
    out["time"] = optimal.optimise(path, jerk_limits, robot, "time", stages=MANY_STAGES)
    return robot, limits, jerk_limits, path, out


def test_a_many_piece_path_solves_every_objective_on_grouped_stages(many_piece_results):
    """Each objective answers a trajectory that the dense check accepts, on about the number of
    stages asked for (not 3 per piece), with its boundary conditions."""
    robot, limits, jerk_limits, path, out = many_piece_results
    for objective, res in out.items():
        lim = jerk_limits if objective == "time" else limits
        report = verify.check(res.trajectory, lim, robot)
        assert report.feasible, (objective, report.max_ratio)
        assert res.grid_size <= 2 * MANY_STAGES < 3 * (path.knots.size - 1), objective
        traj = res.trajectory
        assert traj.s[0] == path.interval[0] and traj.s[-1] == pytest.approx(path.interval[1], abs=1e-9)
        assert traj.s_dot[0] == 0.0 and traj.s_dot[-1] == pytest.approx(0.0, abs=1e-12)
        assert res.trajectory.duration >= res.minimum_time * (1 - 1e-9)
    assert out["time"].value["duration"] == out["time"].trajectory.duration
    assert verify.check(out["time"].trajectory, jerk_limits, robot).max_ratio["jerk"] <= 1.001


def test_grouped_stages_match_one_segment_per_piece(many_piece_results):
    """Second method: the exact layout (one segment of 3 stages per piece, as before grouping)
    on the same path. The grouped jerk objective is within 5% of its integrated squared jerk and
    its energy objective within 1% of its energy (both measured on the returned trajectories): the
    grouped grid is coarser (20 stages against 57), which costs a little optimality, not limits."""
    robot, limits, _, path, out = many_piece_results
    for objective, key, rel in (("jerk", "squared_jerk", 0.05), ("energy", "energy", 0.01)):
        exact = optimal.optimise(path, limits, robot, objective, stages=MANY_STAGES, group=False)
        assert exact.grid_size >= 3 * (path.knots.size - 1)
        assert out[objective].value[key] == pytest.approx(exact.value[key], rel=rel), objective


def test_the_jerk_objectives_apply_to_a_blended_path():
    """A blended path is C2 (q''' finite, stepping at the blends' ends): the jerk objective and the
    jerk-limited time meet every limit on the dense check, with a finite integrated squared jerk,
    on the path's pieces (lines and quartic blends, ``path.breaks``)."""
    waypoints = np.array([[0.0, 0.0, 0.0], [0.5, 0.1, 0.0], [0.7, 0.6, 0.2], [1.2, 0.7, 0.1], [1.3, 1.2, 0.5]])
    path = JointPath(waypoints, interpolation="blended", path_tolerance=0.02)
    assert path.breaks.size == 2 * 3 + 2  # three blends between four lines
    limits = Limits.create(3, velocity=[1.0, 1.5, 2.0], acceleration=[3.0, 2.0, 4.0], jerk=[20.0, 30.0, 15.0])
    for objective in ("jerk", "time"):
        res = optimal.optimise(path, limits, None, objective, stages=30)
        report = verify.check(res.trajectory, limits)
        assert report.feasible, (objective, report.max_ratio)
        assert np.isfinite(res.value["squared_jerk"]), objective
        assert np.isin(res.trajectory.break_times(), res.trajectory.breakpoints()).all()
        assert res.trajectory.duration >= res.minimum_time


def test_the_accuracy_solve_is_skipped_when_the_answers_own_solve_says_it_would_pass_the_deadline():
    """The estimate's second solve (half the stages) is predicted from what the answer's solve
    took, not from a typical iteration count: a Panda jerk solve on 300 stages took 29 IPOPT
    iterations (15 typical) and 6 s of a 10 s budget, its estimate, admitted at 1.6 s, took 3 s
    and the request was a 504 with its answer ready. Here the answer's solve is said to have
    taken 4 s in 150 iterations: a half solve costs about 2 s, so with 1 s left it is skipped."""
    path = JointPath(LINE)
    T = 2.0
    warm = topp.time_optimal(path, FAR).trajectory
    problem = rounds.Problem.create(path, FAR, None, "jerk", T, warm, np.ones(2), 0.0, 0.0, 40, None)
    solved = problem.solve(solve.Tally())
    value = figures(solved.trajectory, None, np.ones(2))
    slow = solve.Tally(iterations=150, seconds=4.0)
    acc = accuracy.estimate(problem, solved, value, None, slow, deadline=time.perf_counter() + 1.0,
                            answer_seconds=4.0)
    assert acc.excess is None and acc.reason == "no time left for the second solve"
    assert slow.iterations == 150  # nothing was solved


def test_the_accuracy_solve_stops_at_a_multiple_of_the_answers_own_time(monkeypatch):
    """The estimate is optional: its second solve stops after ESTIMATE_SHARE x the answer's time
    (+ ESTIMATE_FLOOR_S), predicted or not. On a blended 20-waypoint Panda walk it took 6.9 s
    after a 1.0 s answer, to the budget's end. Here the prediction is made to say it fits and the
    allowance is 1 ms (less than building the half problem's NLP): IPOPT is stopped in its first
    iteration and the answer keeps no estimate."""
    path = JointPath(LINE)
    warm = topp.time_optimal(path, FAR).trajectory
    problem = rounds.Problem.create(path, FAR, None, "jerk", 2.0, warm, np.ones(2), 0.0, 0.0, 40, None)
    solved = problem.solve(solve.Tally())
    value = figures(solved.trajectory, None, np.ones(2))
    monkeypatch.setattr(cost, "solve_seconds", lambda *args, **kw: 0.0)
    monkeypatch.setattr(accuracy, "ESTIMATE_FLOOR_S", 1e-3)
    answer = solve.Tally(iterations=20, seconds=0.0)
    acc = accuracy.estimate(problem, solved, value, None, answer, answer_seconds=0.0)
    assert acc.excess is None and acc.reason == "the second solve did not finish in its time"
    assert answer.iterations - 20 <= 1
    # The same with an answer that took 60 s (its IPOPT time still 0): an estimate
    acc = accuracy.estimate(problem, solved, value, None, solve.Tally(iterations=20, seconds=0.0),
                            answer_seconds=60.0)
    assert acc.excess is not None and acc.half_stages == 20


def blended_walk(count: int, seed: int = 5) -> JointPath:
    """A planner-like Panda path: a random walk of ``count`` waypoints, steps up to 0.12 rad per
    joint, blended (its blends are short: the path turns at every waypoint)."""
    rng = np.random.default_rng(seed)
    start = np.array([[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]])
    return JointPath(np.cumsum(np.vstack([start, rng.uniform(-0.12, 0.12, (count - 1, 7))]), axis=0),
                     interpolation="blended")


def test_every_short_blend_is_a_segment_of_its_own():
    """A blend shorter than 3 stages is a segment of its own (BLEND_STAGES stages, BLEND_POINTS
    points). Grouped with the lines, the energy objective on this 20-waypoint walk re-assigned
    14-20 collocation points a solve, read 6.8 x the acceleration limit inside blends after 4
    solves, and was infeasible after 353 IPOPT iterations (the service: a 504 after 8 s). Here
    the answer is feasible in at most 4 solves."""
    robot = load_builtin("panda")
    path = blended_walk(20)
    limits = Limits.for_robot(robot, 7, robot.joint_names, acceleration="model", torque="model")
    warm = topp.time_optimal(path, limits, robot).trajectory
    problem = rounds.Problem.create(path, limits, robot, "energy", 1.5 * warm.duration, warm, np.ones(7), 0.0, 0.0,
                                    60, None)
    durations = problem.piece_durations()
    short = segments.short_pieces(durations, 60, problem.blends)
    assert short.size >= 10 and problem.grouped()
    attempt = rounds.Attempt(problem, True, solve.Tally())
    layout = attempt.segments
    assert layout.points == segments.BLEND_POINTS
    alone = np.flatnonzero(np.diff(layout.first) == 1)  # segments of one piece
    assert set(short) <= set(layout.first[alone])
    assert np.all(layout.n_g[np.isin(layout.first[:-1], short)] >= segments.BLEND_STAGES)
    traj, report, _ = attempt.run()
    assert report.feasible, report.max_ratio
    assert len(attempt.tally.rounds) <= 4


def test_an_estimate_whose_half_layout_is_no_coarser_is_left_out():
    """A blended path at 20 stages: the half problem's grouped layout (10 stages) gives no feasible
    trajectory, and its one-segment-per-piece layout has 21, more than the answer's: there is no
    second resolution to compare (it was a ZeroDivisionError, a 500), and that layout is not solved
    (it was, for nothing, and under a loaded test run the time allowance stopped it)."""
    waypoints = np.array([[0.0, 0.0, 0.0], [0.5, 0.1, 0.0], [0.7, 0.6, 0.2], [1.2, 0.7, 0.1], [1.3, 1.2, 0.5]])
    path = JointPath(waypoints, interpolation="blended", path_tolerance=0.02)
    limits = Limits.create(3, velocity=[1.0, 1.5, 2.0], acceleration=[3.0, 2.0, 4.0], jerk=[20.0, 30.0, 15.0])
    res = optimal.optimise(path, limits, None, "jerk", stages=20)
    assert res.estimated_excess is None and not res.converged
    assert res.accuracy.reason.startswith("the second solve failed"), res.accuracy.reason
    half = accuracy.half_problem(rounds.Problem.create(
        path, limits, None, "jerk", res.trajectory.duration, topp.time_optimal(path, limits).trajectory,
        np.ones(3), 0.0, 0.0, 20, None))
    assert half.layout(True).stages == 10 and half.layout(False).stages > 20
    assert verify.check(res.trajectory, limits).feasible


def test_a_total_time_below_the_jerk_limits_rest_to_rest_bound_is_refused_at_once():
    """3 Panda waypoints, jerk 5 rad/s^3: the default T (1.5 x the 0.19 s minimum time without jerk
    limits) is below the least time in which panda_joint2 covers its 0.165 rad from rest to rest at
    that jerk (1.02 s), and IPOPT took the whole budget to give up (a 504 after 8 s). Refused before
    any IPOPT solve, at time_factor (at duration when that is given), with the bound. Above the
    path's jerk-limited minimum time (1.51 s; the bound is a necessary condition, not that time) it
    answers, feasible."""
    robot = load_builtin("panda")
    waypoints = np.array([[0.395627, -0.155289, -0.28613, -1.786475, -0.057986, 1.749843, -0.000198],
                          [0.439461, 0.035631, -0.357569, -1.735378, -0.015463, 1.760699, 0.060649],
                          [0.435847, 0.010226, -0.348813, -1.762796, -0.079669, 1.687583, 0.149117]])
    path = JointPath(waypoints, interpolation="quintic")
    limits = Limits.for_robot(robot, 7, robot.joint_names, torque="model", jerk=5.0)
    least, j, moved = optimal.rest_to_rest_time(path, limits)
    assert j == 1 and moved == pytest.approx(abs(waypoints[-1, 1] - waypoints[0, 1]))  # 0.1655 rad
    assert limits.acceleration is None  # torque limits given: no acceleration limit of the model's
    assert least == pytest.approx(scurve_minimum(moved, 5.0, None, float(limits.velocity[1])))
    assert least == pytest.approx((32 * moved / 5.0) ** (1 / 3))  # the velocity limit is not reached
    build.clear_cache()
    for kw, field in (({}, ("time_factor",)), ({"duration": 0.9 * least}, ("duration",))):
        with pytest.raises(Infeasible) as err:
            optimal.optimise(path, limits, robot, "energy", budget_s=10.0, **kw)
        d = err.value.details
        assert err.value.field == field and d["least_duration"] == pytest.approx(least)
        assert d["joint"] == "panda_joint2" and d["least_time_factor"] == pytest.approx(least / d["minimum_time"])
        suggested = re.search(r"duration >= ([0-9.e+-]+) or time_factor >= ([0-9.e+-]+)", str(err.value))
        assert float(suggested[1]) >= least and float(suggested[2]) >= d["least_time_factor"]  # rounded up
    assert build.built() == 0  # no NLP built, so no IPOPT solve
    res = optimal.optimise(path, limits, robot, "energy", duration=2.5, stages=20, estimate=False)
    assert res.trajectory.duration == pytest.approx(2.5) and verify.check(res.trajectory, limits, robot).feasible


def test_on_a_straight_run_the_bound_couples_the_joints():
    """On a line the joints' limits bind together: joint a's jerk (alone: 1.474 s over its 1 rad)
    and joint b's speed (alone: 1.0 s) give the path S-curve 1.632 s. A duration of 1.55 s is above
    either joint's own bound and still refused, before any NLP is built."""
    path = JointPath(np.array([[0.0, 0.0], [1.0, 1.0]]), interpolation="linear")
    limits = Limits.create(2, velocity=[100.0, 1.0], acceleration=[100.0, 100.0], jerk=[10.0, 1e6])
    alone = minimum_durations("s-curve", np.array([1.0, 1.0]), limits)
    least, _, _ = optimal.rest_to_rest_time(path, limits)
    assert alone.max() == pytest.approx((32 / 10.0) ** (1 / 3)) and least == pytest.approx(1.0 + 2 * np.sqrt(0.1))
    build.clear_cache()
    with pytest.raises(Infeasible) as err:
        optimal.optimise(path, limits, None, "jerk", duration=1.55, budget_s=10.0)
    assert err.value.field == ("duration",) and err.value.details["least_duration"] == pytest.approx(least)
    assert err.value.details["joint"] is None  # both joints set it
    assert build.built() == 0
    advised = float(re.search(r"duration >= ([0-9.e+-]+)", str(err.value))[1])
    assert advised >= least * (1 + optimal.objectives.NEAR_LEAST)
    res = optimal.optimise(path, limits, None, "jerk", duration=advised, budget_s=10.0)  # followed, it solves
    assert verify.check(res.trajectory, limits).feasible


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_rest_to_rest_bound_is_below_the_jerk_limited_minimum_time(seed):
    """rest_to_rest_time is a lower bound: the service's own jerk-limited minimum time (objective
    time with limits.jerk) on random 4-waypoint paths is never below it, on a cubic through them
    (core.jerk's sequential LP, a solver independent of the bound); on the polyline (linear, 2
    corners where the motion stops) the bound is that time, the straight runs' S-curves, and
    core.optimal's CasADi formulation (given gridpoints) is not below it either."""
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.uniform(-0.6, 0.6, (4, 3)), axis=0)
    limits = Limits.create(3, velocity=[1.0, 1.5, 2.0], acceleration=[3.0, 2.0, 4.0], jerk=[20.0, 10.0, 15.0])
    for interpolation in ("cubic", "linear"):
        path = JointPath(waypoints, interpolation=interpolation)
        least, _, _ = optimal.rest_to_rest_time(path, limits)
        T = pipeline.solve(pipeline.TrajectoryProblem(path, limits, ("a", "b", "c"))).trajectory.duration
        assert least <= T * (1 + 1e-9), (interpolation, least, T)
        assert least >= 0.3 * T  # and not vacuous
        if interpolation == "linear":
            assert least == pytest.approx(T, rel=1e-9)
            casadi = pipeline.solve(pipeline.TrajectoryProblem(path, limits, ("a", "b", "c"), gridpoints=41))
            assert casadi.solver.method.startswith("casadi") and least <= casadi.trajectory.duration * (1 + 1e-9)


def test_the_dense_check_of_a_casadi_answer_reads_its_peaks():
    """The CasADi objectives' stages are long and the joint acceleration can peak sharply inside
    one: on a blended z1 walk (energy, jerk 500 rad/s^3) the dense check's 10 samples a piece read
    4.5e-4 of the acceleration limit below what 400 a piece read (a 25-waypoint walk: 1.00054
    where the motion reached 1.00292, called feasible). JerkTimedTrajectory's 40 a piece read
    within 3e-4 of 400 here."""
    robot = load_builtin("z1")
    rng = np.random.default_rng(1)
    middle = (robot.position_lower + robot.position_upper) / 2
    path = JointPath(np.cumsum(np.vstack([middle, rng.normal(size=(7, robot.dof)) * 0.1]), axis=0),
                     interpolation="blended")
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=4.79, jerk=500.0)
    res = optimal.optimise(path, limits, robot, "energy", estimate=False)
    assert JerkTimedTrajectory.check_per_piece == 40
    default = verify.check(res.trajectory, limits).max_ratio["acceleration"]
    dense = verify.check(res.trajectory, limits, per_piece=400).max_ratio["acceleration"]
    assert dense - 3e-4 <= default <= dense
    assert dense - verify.check(res.trajectory, limits, per_piece=10).max_ratio["acceleration"] > 3e-4
