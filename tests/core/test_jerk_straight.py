"""core.jerk.straight: the jerk-limited minimum time of a linear path with corners under kinematic
limits, one S-curve per straight run, against Ruckig (an independent implementation of the
one-dimensional jerk-limited time-optimal motion) per run, core.verify's dense check and the
polyline the path must keep to; and which requests the pipeline gives it. core.jerk.runs, the
sequential LP run by run on such paths (torque limits, moving ends), against the exact S-curves."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import ruckig

from core import jerk, pipeline, robots, topp, verify
from core.errors import BudgetExceeded, Infeasible, OutOfTime, SolverFailed
from core.jerk import runs as jerk_runs
from core.limits import Limits
from core.paths import JointPath, chord_length_knots, polyline_deviation
from core.trajectory import Sampling


def ruckig_run_duration(a: np.ndarray, b: np.ndarray, limits: Limits) -> float:
    """Ruckig's one-DoF rest-to-rest time over |b - a| with the path's limits min_j limit_j / |u_j|."""
    step = b - a
    unit = np.abs(step) / np.linalg.norm(step)
    moving = unit > 0
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [float(np.linalg.norm(step))]
    bound = {q: float(np.min(getattr(limits, q)[moving] / unit[moving])) if getattr(limits, q) is not None else 1e9
             for q in ("velocity", "acceleration", "jerk")}
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [bound["velocity"]], [bound["acceleration"]], [bound["jerk"]]
    out = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, out) == ruckig.Result.Working
    return out.duration


def random_case(rng: np.random.Generator) -> tuple[np.ndarray, Limits]:
    """A random walk of 3-9 waypoints in 1-6 joints with turns at every waypoint (one joint still on
    some runs) and random limits, acceleration left out one time in four."""
    n = int(rng.integers(1, 7))
    steps = rng.normal(size=(int(rng.integers(2, 9)), n)) * rng.choice([1e-3, 0.1, 1.0])
    if n > 1:
        steps[rng.random(steps.shape[0]) < 0.3, 0] = 0.0  # a joint that does not move on a run
    if n == 1:
        steps = np.abs(steps) * np.where(np.arange(steps.shape[0]) % 2 == 0, 1.0, -1.0)[:, None]  # reversals
    q = np.vstack([np.zeros(n), np.cumsum(steps, axis=0)])
    limits = Limits.create(
        n,
        velocity=rng.uniform(0.2, 3.0, n),
        acceleration=None if rng.random() < 0.25 else rng.uniform(0.5, 20.0, n),
        jerk=rng.uniform(1.0, 500.0, n),
    )
    return q, limits


@pytest.mark.parametrize("seed", range(40))
def test_each_run_is_ruckigs_optimum_and_the_motion_holds_its_limits(seed: int) -> None:
    q, limits = random_case(np.random.default_rng(seed))
    path = JointPath(q, chord_length_knots(q), "linear")
    assert path.corners.size  # collinear waypoints (a joint still on two runs in a row) are inside a run
    result = jerk.straight.time_optimal_straight(path, limits)
    traj = result.trajectory
    expected = np.array([ruckig_run_duration(run.waypoints[0], run.waypoints[-1], limits) for run in path.runs()])
    np.testing.assert_allclose(result.run_durations, expected, rtol=1e-9, atol=1e-12)
    assert traj.duration == pytest.approx(expected.sum(), rel=1e-9)
    report = verify.check(traj, limits)
    assert report.feasible, report.max_ratio
    # optimal: on every run some limit is reached (the jerk at least, on a rest-to-rest S-curve)
    assert report.max_ratio["jerk"] == pytest.approx(1.0, abs=1e-9)
    # on the polyline, at rest at every corner and at the ends, on each waypoint at its time
    samples = traj.evaluate(np.linspace(0.0, traj.duration, 2001))
    assert polyline_deviation(q, samples.positions).distance < 1e-9 * max(1.0, np.abs(q).max())
    at_waypoints = traj.evaluate(traj.waypoint_times())
    np.testing.assert_allclose(at_waypoints.positions, q, atol=1e-12 * max(1.0, np.abs(q).max()))
    stops = np.concatenate(([0], path.corners, [q.shape[0] - 1]))
    assert np.abs(at_waypoints.velocities[stops]).max() <= 1e-9 * np.abs(samples.velocities).max()
    assert np.abs(at_waypoints.accelerations[stops]).max() <= 1e-9 * np.abs(samples.accelerations).max()


def test_the_pipeline_answers_a_linear_path_with_corners_by_it() -> None:
    q = np.array([[0.0, 0.0, 0.0], [0.5, 0.2, 0.1], [0.5, 0.7, 0.1], [1.0, 0.7, -0.3]])
    limits = Limits.create(3, velocity=[1.0, 0.8, 1.2], acceleration=[2.0, 3.0, 2.5], jerk=[10.0, 20.0, 15.0])
    path = JointPath(q, chord_length_knots(q), "linear")
    problem = pipeline.TrajectoryProblem(path, limits, ("a", "b", "c"), sampling=Sampling(period=0.01))
    solution = pipeline.solve(problem)
    assert solution.solver.method == jerk.straight.METHOD
    assert solution.solver.converged and solution.solver.estimated_excess == 0.0
    assert solution.check.feasible
    assert solution.trajectory.duration == pytest.approx(
        sum(ruckig_run_duration(a, b, limits) for a, b in zip(q[:-1], q[1:], strict=True)), rel=1e-9)
    # the runs' minimum time without the jerk limit, in closed form: what TOPP-RA converges to
    jerk_free = topp.time_optimal(path, limits).trajectory.duration
    assert solution.figures.minimum_time <= jerk_free <= solution.figures.minimum_time * (1 + 1e-3)
    assert solution.figures.minimum_time < solution.trajectory.duration
    assert solution.figures.comparison is None


@pytest.mark.parametrize("jerk_limit", [1e9, 1e13])
def test_a_jerk_limit_far_above_the_acceleration_approaches_the_trapezoid(jerk_limit: float) -> None:
    """Jerk phases of 2e-13 s (acceleration 2, jerk 1e13) against runs of ~1 s: each still changes
    the acceleration by all of it, so none may be dropped as short (a reviewer's 422 "discontinuous")."""
    q = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]])
    limits = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=jerk_limit)
    path = JointPath(q, chord_length_knots(q), "linear")
    solution = pipeline.solve(pipeline.TrajectoryProblem(path, limits, ("a", "b")))
    assert solution.check.feasible
    T, jerk_free = solution.trajectory.duration, solution.figures.minimum_time
    assert jerk_free <= T <= jerk_free * (1 + 1e-6)


def test_inline_corners_are_answered_but_not_called_the_optimum() -> None:
    """There and back along one line: the joints may turn decelerating through the reversal (Ruckig
    to the turn with acceleration -2, then back: 3.207 s), where the runs stop at rest (3.4 s); and
    collinear waypoints whose knots change the path speed need no stop at all (2.7 s without the
    knots)."""
    limits = Limits.create(1, velocity=1.0, acceleration=2.0, jerk=10.0)
    back = np.array([[0.0], [1.0], [0.0]])
    on = np.array([[0.0], [1.0], [2.0]])
    for path, T in ((JointPath(back, chord_length_knots(back), "linear"), 3.4),
                    (JointPath(on, np.array([0.0, 1.0, 3.0]), "linear"), 3.4)):
        assert path.inline_corners.tolist() == [1]
        solution = pipeline.solve(pipeline.TrajectoryProblem(path, limits, ("a",)))
        assert solution.check.feasible and solution.trajectory.duration == pytest.approx(T, rel=1e-9)
        assert solution.solver.estimated_excess is None and not solution.solver.converged
        assert solution.solver.status == pipeline.INLINE_STOPS
    # the same line by chord length has no corner; a turn, however sharp, is not inline
    assert JointPath(on, chord_length_knots(on), "linear").corners.size == 0
    turn = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1e-3]])
    assert JointPath(turn, chord_length_knots(turn), "linear").inline_corners.size == 0
    # run by run (a moving start) the same verdict
    moving = pipeline.solve(pipeline.TrajectoryProblem(JointPath(back, chord_length_knots(back), "linear"), limits,
                                                       ("a",), start_path_velocity=0.05))
    assert moving.solver.method == jerk.METHOD and moving.solver.status == pipeline.INLINE_STOPS
    assert moving.solver.estimated_excess is None and not moving.solver.converged


def test_what_it_does_not_solve() -> None:
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    kinematic = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    linear = JointPath(q, chord_length_knots(q), "linear")
    assert jerk.straight.applies(linear, kinematic, 0.0, 0.0)
    assert not jerk.straight.applies(JointPath(q, interpolation="blended"), kinematic, 0.0, 0.0)  # curves
    assert not jerk.straight.applies(JointPath(q[:2], chord_length_knots(q[:2]), "linear"), kinematic, 0.0, 0.0)
    assert not jerk.straight.applies(linear, Limits.create(2, velocity=1.0, acceleration=2.0), 0.0, 0.0)
    assert not jerk.straight.applies(linear, kinematic, 0.1, 0.0)  # a moving end is no rest-to-rest run
    assert not jerk.straight.applies(linear, dataclasses.replace(kinematic, torque=np.ones(2)), 0.0, 0.0)
    # a frame speed limit (core.cartesian.FrameSpeedLimit; only its presence matters here)
    assert not jerk.straight.applies(linear, dataclasses.replace(kinematic, cartesian=object()), 0.0, 0.0)


def test_a_callers_gridpoints_keeps_the_grid_solver() -> None:
    q = np.array([[0.0], [0.5], [0.2]])
    limits = Limits.create(1, velocity=1.0, acceleration=2.0, jerk=10.0)
    problem = pipeline.TrajectoryProblem(JointPath(q, chord_length_knots(q), "linear"), limits, ("a",),
                                         gridpoints=21)
    solution = pipeline.solve(problem)
    assert solution.solver.method != jerk.straight.METHOD
    exact = jerk.straight.time_optimal_straight(problem.path, limits).trajectory.duration
    assert solution.check.feasible and solution.trajectory.duration >= exact * (1 - 1e-9)


# -- core.jerk.runs: the general solver run by run (torque limits, moving ends) -------------------


@pytest.mark.parametrize("seed", range(4))
def test_run_by_run_sequential_lp_reaches_the_exact_optimum(seed: int) -> None:
    """The same polylines through core.jerk run by run: the joined motion is feasible, at rest at
    the corners, and within core.jerk's accuracy of the exact S-curves (never below them)."""
    rng = np.random.default_rng(100 + seed)
    q = np.vstack([np.zeros(2), np.cumsum(rng.normal(size=(3, 2)) * 0.4, axis=0)])
    limits = Limits.create(2, velocity=rng.uniform(0.5, 2.0, 2), acceleration=rng.uniform(1.0, 10.0, 2),
                           jerk=rng.uniform(5.0, 200.0, 2))
    path = JointPath(q, chord_length_knots(q), "linear")
    exact = jerk.straight.time_optimal_straight(path, limits).trajectory.duration
    result = jerk.time_optimal_jerk_runs(path, limits)
    traj = result.trajectory
    assert exact * (1 - 1e-9) <= traj.duration <= exact * 1.003
    assert result.converged and 0 <= result.estimated_excess <= 1e-2
    assert verify.check(traj, limits).feasible
    stops = traj.evaluate(traj.waypoint_times()[np.concatenate(([0], path.corners, [q.shape[0] - 1]))])
    assert np.abs(stops.velocities).max() <= 1e-9 and np.abs(stops.accelerations).max() <= 1e-6
    np.testing.assert_allclose(stops.positions, q[np.concatenate(([0], path.corners, [q.shape[0] - 1]))], atol=1e-9)


def test_torque_limits_on_a_polyline_are_solved_run_by_run() -> None:
    """A UR5 polyline whose torque limits bind (model effort x 0.25): core.jerk on each run, at rest at
    the corner, slower than the same path's exact optimum under the kinematic limits alone."""
    robot = robots.load_builtin("ur5")
    q = np.array([[0.0, -1.57, 1.57, 0.0, 0.0, 0.0], [0.3, -1.3, 1.3, 0.1, 0.1, 0.0],
                  [0.1, -1.1, 1.5, 0.2, 0.0, 0.1]])
    path = JointPath(q, chord_length_knots(q), "linear")
    limits = Limits.for_robot(robot, 6, robot.joint_names, acceleration=3.0, jerk=50.0,
                              torque=(0.25 * robot.effort_limit).tolist())
    solution = pipeline.solve(pipeline.TrajectoryProblem(path, limits, robot.joint_names, robot))
    assert solution.solver.method == jerk.METHOD and solution.check.feasible and solution.solver.converged
    assert solution.check.max_ratio["torque"] == pytest.approx(1.0, abs=2e-3)  # it binds
    kinematic = dataclasses.replace(limits, torque=None)
    kinematic_optimum = jerk.straight.time_optimal_straight(path, kinematic).trajectory.duration
    assert solution.trajectory.duration > 1.01 * kinematic_optimum
    traj = solution.trajectory
    corner = traj.evaluate(traj.waypoint_times()[1:2])
    np.testing.assert_allclose(corner.positions[0], q[1], atol=1e-9)
    assert np.abs(corner.velocities).max() <= 1e-9 and np.abs(corner.accelerations).max() <= 1e-6


def test_a_path_whose_runs_cannot_fit_the_budget_is_refused_at_waypoints(monkeypatch) -> None:
    q = np.cumsum(np.tile([[0.3, 0.0], [0.0, 0.3]], (20, 1)), axis=0)  # a staircase: 40 waypoints, 39 runs
    limits = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    path = JointPath(q, chord_length_knots(q), "linear")
    solve_run = jerk_runs.time_optimal_jerk

    def slow_run(*args, **kwargs):  # at least 0.05 s a run, however fast the machine
        time.sleep(0.05)
        return solve_run(*args, **kwargs)

    monkeypatch.setattr(jerk_runs, "time_optimal_jerk", slow_run)
    with pytest.raises(BudgetExceeded) as info:
        jerk.time_optimal_jerk_runs(path, limits, budget_s=1.0)  # 39 x 0.05 s at least
    assert not isinstance(info.value, OutOfTime)  # refused on the pace, before the deadline
    assert info.value.field == ("waypoints",) and info.value.details["runs"] == 39
    assert info.value.details["predicted_s"] > 1.0 and 1 <= info.value.details["runs_solved"] < 20


def test_a_run_out_of_time_is_the_paths_504_at_waypoints() -> None:
    q = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, -0.5]])
    limits = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    path = JointPath(q, chord_length_knots(q), "linear")
    for budget in (0.0, 1e-4):
        with pytest.raises(OutOfTime) as info:
            jerk.time_optimal_jerk_runs(path, limits, budget_s=budget)
        assert info.value.field == ("waypoints",) and info.value.details["time_budget_s"] == budget
        assert info.value.details["runs"] == 2 and "fewer waypoints" in str(info.value)


def test_the_pipelines_check_of_a_stage_jerk_answer_is_as_dense_as_core_jerks_own() -> None:
    """A sparser check in the pipeline could call feasible an answer whose own check, after core.jerk's
    last round, had failed (both sample the same times at the same density: the same verdict)."""
    from core.jerk.solve import CHECK_DENSITY
    from core.trajectory import StageJerkTrajectory

    assert StageJerkTrajectory.check_per_piece == CHECK_DENSITY * verify.PER_PIECE


def test_a_later_runs_errors_speak_of_the_path() -> None:
    """A run's refusal as the path's: a torque limit too small to stop at a corner says it is a
    corner (as TOPP-RA's does) and names the run's waypoints, and a run's failed check gives its
    time in the path's motion."""
    robot = robots.load_builtin("ur5")
    q = np.array([[0.0, -1.57, 0.0, 0.0, 0.0, 0.0], [0.1, -0.3, 0.0, 0.1, 0.0, 0.0],  # the corner: arm out
                  [0.2, -1.57, 0.0, 0.2, 0.0, 0.1]])
    path = JointPath(q, chord_length_knots(q), "linear")
    limits = Limits.for_robot(robot, 6, robot.joint_names, acceleration=3.0, jerk=50.0,
                              torque=(0.25 * robot.effort_limit).tolist())
    with pytest.raises(Infeasible) as jerk_limited:
        jerk.time_optimal_jerk_runs(path, limits, robot, joint_names=robot.joint_names, start_path_velocity=0.0)
    with pytest.raises(Infeasible) as jerk_free:
        topp.time_optimal(path, dataclasses.replace(limits, jerk=None), robot, joint_names=robot.joint_names)
    assert "corner" in str(jerk_limited.value) and "corner" in str(jerk_free.value)
    assert jerk_limited.value.details.get("corner_s") == jerk_free.value.details.get("corner_s")
    k = jerk_limited.value.details["run_waypoints"]
    assert k in ([0, 1], [1, 2]) and f"in the run between waypoints {k[0]} and {k[1]}" in str(jerk_limited.value)


def test_a_later_runs_failed_check_is_timed_in_the_path(monkeypatch) -> None:
    q = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, -0.5], [1.0, -1.0]])
    limits = Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    path = JointPath(q, chord_length_knots(q), "linear")
    solve_run, calls = jerk_runs.time_optimal_jerk, []

    def failing_second_run(*args, **kwargs):  # the second run's own check reads 1.5 x its jerk limit
        result = solve_run(*args, **kwargs)
        calls.append(result.trajectory.duration)
        if len(calls) == 2:
            worst = dataclasses.replace(result.check.worst["jerk"], ratio=1.5, time=0.1)
            result.check = dataclasses.replace(result.check, feasible=False,
                                               worst={**result.check.worst, "jerk": worst})
        return result

    monkeypatch.setattr(jerk_runs, "time_optimal_jerk", failing_second_run)
    with pytest.raises(SolverFailed) as info:
        jerk.time_optimal_jerk_runs(path, limits, start_path_velocity=0.05)
    assert len(calls) == 2  # the third run is not solved
    assert info.value.details["time"] == pytest.approx(calls[0] + 0.1)
    assert "run between waypoints 1 and 2" in str(info.value)


def test_a_waypoint_off_a_line_by_rounding_is_an_inline_corner() -> None:
    """A repeat 1e-8 rad off (kept: repeats are dropped within 1e-9) on a line through joints near
    3 rad turns the path by rounding only: a corner of the model, not a turn."""
    a, b = np.full(6, 3.0), np.full(6, 3.0) + np.linspace(0.1, 0.6, 6)
    mid = (a + b) / 2
    q = np.array([a, mid, mid + 1e-8 * (b - a) / np.linalg.norm(b - a), b])
    path = JointPath(q, chord_length_knots(q), "linear")
    assert set(path.inline_corners) == set(path.corners)


def test_a_straight_line_timed_from_the_closed_form_keeps_core_jerks_accuracy() -> None:
    """core.jerk times its pilot grid by the TOPP-RA timing, which on a linear path is now the closed
    form's three stages: read between them, not interpolated (a 2-waypoint UR5 line at 50 rad/s^3
    was 1.2e-4 over Ruckig's optimum when the pilot interpolated r(t) between the nodes, 3.4e-5 with
    the timing read at equal times, as with TOPP-RA's grid)."""
    robot = robots.load_builtin("ur5")
    q = np.array([[0.0, -1.57, 1.57, 0.0, 0.0, 0.0], [0.4, -1.2, 1.2, 0.2, 0.1, 0.0]])
    limits = Limits.for_robot(robot, 6, robot.joint_names, acceleration=3.0, jerk=50.0, torque=None)
    result = jerk.time_optimal_jerk(JointPath(q, interpolation="linear"), limits, joint_names=robot.joint_names)
    optimum = ruckig_run_duration(q[0], q[1], limits)
    assert optimum <= result.trajectory.duration <= optimum * (1 + 6e-5)
