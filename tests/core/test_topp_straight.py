"""core.topp.straight: the minimum time of a linear path under velocity and acceleration limits, a
trapezoid per straight run, against Ruckig's one-dimensional time-optimal motion (an independent
implementation; a jerk limit of 1e9 makes its S-curve a trapezoid to ~1e-8 s), against TOPP-RA
on its adaptive grid (the same problem discretised, which converges to it from above), and on
core.verify's dense check; and which requests it answers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import ruckig

from core import pipeline, robots, topp, verify
from core.errors import Infeasible
from core.limits import Limits
from core.paths import JointPath
from core.topp import straight
from core.trajectory import Sampling

HUGE_JERK = 1e9


def ruckig_duration(length: float, v0: float, v1: float, speed: float, accel: float) -> float:
    """Ruckig's one-DoF minimum time over ``length`` from speed v0 to v1 (the path's own limits)."""
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [length]
    inp.current_velocity, inp.target_velocity = [v0], [v1]
    inp.max_velocity = [min(speed, 1e9)]
    inp.max_acceleration, inp.max_jerk = [accel], [HUGE_JERK]
    out = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, out) == ruckig.Result.Working
    return out.duration


def random_case(rng: np.random.Generator) -> tuple[JointPath, Limits]:
    """A planner-like polyline: 2-12 waypoints in 1-7 joints, a joint still on some segments, a
    duplicate waypoint one time in three, random limits (velocity left out one time in four)."""
    n = int(rng.integers(1, 8))
    steps = rng.normal(size=(int(rng.integers(1, 12)), n)) * rng.choice([1e-3, 0.1, 1.0])
    if n > 1:
        steps[rng.random(steps.shape[0]) < 0.3, 0] = 0.0
    q = np.vstack([np.zeros(n), np.cumsum(steps, axis=0)])
    if rng.random() < 1 / 3:
        q = np.insert(q, int(rng.integers(0, q.shape[0])), q[int(rng.integers(0, q.shape[0]))], axis=0)
        q = q[np.r_[True, np.any(np.diff(q, axis=0) != 0, axis=1)]]  # the service drops repeats
    limits = Limits.create(n, velocity=None if rng.random() < 0.25 else rng.uniform(0.2, 3.0, n),
                           acceleration=rng.uniform(0.5, 20.0, n))
    return JointPath(q, interpolation="linear"), limits


def line_limits(run: JointPath, limits: Limits) -> tuple[float, float]:
    """The run's own speed and acceleration limits, from its first segment (apart from core's
    Limits.along_line): min_j limit_j / |dq_j / ds| over the moving joints."""
    slope = np.abs(run.waypoints[1] - run.waypoints[0]) / (run.knots[1] - run.knots[0])
    moving = slope > 0
    speed = np.inf if limits.velocity is None else float(np.min(limits.velocity[moving] / slope[moving]))
    return speed, float(np.min(limits.acceleration[moving] / slope[moving]))


def end_speeds(path: JointPath, limits: Limits, rng: np.random.Generator) -> tuple[float, float]:
    """Reachable path speeds at the ends, half the time at rest: up to the speed limit of the end's
    run and to what its acceleration limit reaches over half that run."""
    runs = path.runs()
    speeds = []
    for run in (runs[0], runs[-1]):
        speed, accel = line_limits(run, limits)
        speeds.append(0.0 if rng.random() < 0.5 else float(rng.uniform(0, 1) * min(np.sqrt(accel * run.length), speed)))
    return speeds[0], speeds[1]


@pytest.mark.parametrize("seed", range(30))
def test_each_run_is_ruckigs_optimum_and_toppra_converges_to_it_from_above(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path, limits = random_case(rng)
    v0, v1 = end_speeds(path, limits, rng)
    result = topp.time_optimal(path, limits, start_path_velocity=v0, end_path_velocity=v1)
    assert result.method == straight.METHOD and result.converged and result.estimated_excess == 0.0
    trajectory = result.trajectory
    runs = path.runs()
    ends = np.concatenate(([path.interval[0]], path.corner_knots, [path.interval[1]]))
    run_times = np.diff(trajectory.timing.time_at(ends))
    for k, run in enumerate(runs):
        speed, accel = line_limits(run, limits)
        expected = ruckig_duration(run.length, v0 if k == 0 else 0.0, v1 if k == len(runs) - 1 else 0.0, speed, accel)
        # Ruckig's S-curve is longer by ~accel / jerk per change of acceleration
        assert expected - 1e-7 <= run_times[k] <= expected + 1e-12 * max(1.0, expected), (k, run_times[k], expected)

    report = verify.check(trajectory, limits)
    assert report.feasible, report.max_ratio
    assert report.max_ratio["acceleration"] == pytest.approx(1.0, abs=1e-9)  # the optimum brakes at the limit

    grid = topp.time_optimal(path, limits, start_path_velocity=v0, end_path_velocity=v1, closed_form=False)
    assert grid.method.startswith("toppra-")
    excess = grid.trajectory.duration / trajectory.duration - 1
    # on very short moves TOPP-RA stops refining, unconverged: then within its own estimate
    assert -1e-9 <= excess <= max(topp.DEFAULT_TOLERANCE, grid.estimated_excess), excess


def test_the_phases_a_run_may_not_need() -> None:
    """One joint over 1 rad at 1 rad/s and 2 rad/s^2: a trapezoid (1.5 s), a triangle where the speed
    is not reached (at 2 rad/s: 2 sqrt(1 / 2) s), no acceleration phase from the speed limit, and one
    that accelerates the whole way (to sqrt(2 a L) = 2 rad/s)."""
    line = JointPath([[0.0], [1.0]], interpolation="linear")

    def timing(v, v0=0.0, v1=0.0):
        return topp.time_optimal(line, Limits.create(1, velocity=v, acceleration=2.0),
                                 start_path_velocity=v0, end_path_velocity=v1).trajectory.timing

    cases = [
        (timing(1.0), 1.5, [0, 0.25, 0.75, 1], [0, 1, 1, 0]),
        (timing(2.0), 2 * np.sqrt(0.5), [0, 0.5, 1], [0, 2, 0]),
        (timing(1.0, v0=1.0), 1.25, [0, 0.75, 1], [1, 1, 0]),
        (timing(2.0, v1=2.0), 1.0, [0, 1], [0, 4]),
    ]
    for t, duration, s, x in cases:
        assert t.duration == pytest.approx(duration, rel=1e-14)
        np.testing.assert_allclose(t.s, s, rtol=0, atol=1e-15)
        np.testing.assert_allclose(t.x, x, rtol=1e-14, atol=0)


def test_an_end_speed_out_of_reach_is_toppras_diagnosis() -> None:
    """The closed form hands an unreachable end speed to TOPP-RA, whose error names the field."""
    line = JointPath([[0.0], [1.0]], interpolation="linear")
    limits = Limits.create(1, velocity=3.0, acceleration=2.0)
    errors = []
    for closed_form in (True, False):
        with pytest.raises(Infeasible) as caught:
            topp.time_optimal(line, limits, end_path_velocity=2.5, closed_form=closed_form)
        errors.append(caught.value)
    assert errors[0].field == errors[1].field and errors[0].field[0] in ("start_path_velocity", "end_path_velocity")
    assert errors[0].message == errors[1].message


def test_what_stays_toppras() -> None:
    """Torque and frame speed limits do not scale along a line, a caller's grid is solved as given, a
    path without an acceleration limit steps its speed, and a curved path is no line."""
    panda = robots.load_builtin("panda")
    q = np.array([[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]])
    linear = JointPath(q, interpolation="linear")
    kinematic = Limits.create(7, velocity=1.0, acceleration=3.0)
    assert topp.time_optimal(linear, kinematic).method == straight.METHOD
    torque = Limits.for_robot(panda, 7, panda.joint_names, velocity=1.0, acceleration=3.0, jerk=None, torque="model")
    assert topp.time_optimal(linear, torque, panda).method.startswith("toppra-")
    assert topp.time_optimal(linear, kinematic, gridpoints=50).method.startswith("toppra-")
    assert topp.time_optimal(linear, Limits.create(7, velocity=1.0)).method.startswith("toppra-")
    assert topp.time_optimal(JointPath(q), kinematic).method.startswith("toppra-")


def test_the_maximum_velocity_curve_of_a_polyline() -> None:
    """The path's speed limit V of each run at its nodes, 0 at the corner."""
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]], interpolation="linear")
    limits = Limits.create(2, velocity=[1.0, 0.5], acceleration=2.0)
    result = topp.time_optimal(path, limits, max_velocity_curve=True)
    timing = result.trajectory.timing
    corner = timing.s == path.corner_knots[0]
    assert corner.sum() == 1 and result.s_dot_max[corner][0] == 0.0
    slope = path.run_slopes[1]  # |q'| per unit of s (knots by chord length: the run's unit vector)
    expected = np.where(timing.s < path.corner_knots[0], 1.0, 0.5 / slope[1])
    np.testing.assert_allclose(result.s_dot_max[~corner], expected[~corner], rtol=1e-12)
    assert np.all(timing.s_dot <= result.s_dot_max * (1 + 1e-12))


def test_the_pipeline_reports_the_closed_form() -> None:
    """solver.method, status exact, estimate 0, converged, and the grid is the answer's nodes."""
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.2, 0.4]], interpolation="linear")
    limits = Limits.create(2, velocity=1.0, acceleration=2.0)
    problem = pipeline.TrajectoryProblem(path, limits, ("a", "b"), sampling=Sampling(period=0.01))
    solution = pipeline.solve(problem)
    report = solution.solver
    assert (report.method, report.status, report.estimated_excess, report.converged) == (
        straight.METHOD, "exact", 0.0, True)
    assert report.gridpoints == solution.grid.s.size == 10  # 3 stages per run, the corners shared
    assert solution.check.feasible


def test_collinear_waypoints_whose_knots_change_speed_are_not_called_the_optimum() -> None:
    """0 -> 1 -> 2 rad with knots [0, 1, 3]: the path's model stops at the middle waypoint (3.0 s, two
    trapezoids) where the joint need not (2.5 s by chord length); a reversal's stop is the optimum."""
    limits = Limits.create(1, velocity=1.0, acceleration=2.0)
    speed_change = topp.time_optimal(JointPath([[0.0], [1.0], [2.0]], [0.0, 1.0, 3.0], "linear"), limits)
    assert speed_change.trajectory.duration == pytest.approx(3.0, rel=1e-14)
    assert (speed_change.status, speed_change.converged, np.isnan(speed_change.estimated_excess)) == (
        pipeline.INLINE_STOPS, False, True)
    chord = topp.time_optimal(JointPath([[0.0], [1.0], [2.0]], interpolation="linear"), limits)
    assert chord.trajectory.duration == pytest.approx(2.5, rel=1e-14) and chord.status == "exact"
    reversal = topp.time_optimal(JointPath([[0.0], [1.0], [0.0]], interpolation="linear"), limits)
    assert reversal.trajectory.duration == pytest.approx(3.0, rel=1e-14)
    assert (reversal.status, reversal.converged, reversal.estimated_excess) == ("exact", True, 0.0)


def test_phases_below_the_rounding_of_s_are_dropped() -> None:
    """Far from s = 0 a phase longer than 1e-12 of the run can be below one ulp of s: its node would
    repeat its neighbour's s (a stage of zero length, an infinite path acceleration)."""
    line = JointPath([[0.0], [0.1]], [1e5, 1e5 + 0.1], "linear")
    result = topp.time_optimal(line, Limits.create(1, velocity=1.0, acceleration=1e4), start_path_velocity=0.99999995)
    timing = result.trajectory.timing
    assert np.all(np.diff(timing.s) > 0) and np.isfinite(timing.u_start).all()
    assert verify.check(result.trajectory, Limits.create(1, velocity=1.0, acceleration=1e4)).feasible


def test_the_closed_form_has_no_solver_speed_cap() -> None:
    """The grid solver's X_CAP on the boundary speeds is checked per run with that run's scaling; the
    closed form represents any speed, so a fast end on a long last run is answered, as TOPP-RA did."""
    path = JointPath([[0.0], [1000.0], [999.0]], [0.0, 1.0, 1001.0], "linear")
    limits = Limits.create(1, acceleration=400.0)
    grid = topp.time_optimal(path, limits, end_path_velocity=2e4, closed_form=False)
    exact = topp.time_optimal(path, limits, end_path_velocity=2e4)
    assert exact.method == straight.METHOD
    assert exact.trajectory.duration <= grid.trajectory.duration <= exact.trajectory.duration * (1 + 1e-3)


def test_a_waypoint_past_a_position_limit_is_refused_where_uniform_samples_miss_it() -> None:
    """The position range is read at the waypoints too: a linear path's extremes, which 2000 uniform
    samples miss when the excess is narrow (1e-6 rad here, at a knot between two samples)."""
    limits = Limits.create(1, velocity=1.0, acceleration=2.0, position_lower=[-1.0], position_upper=[1.0])
    path = JointPath([[0.0], [1.0 + 1e-6], [0.0]], interpolation="linear")
    for closed_form in (True, False):
        with pytest.raises(Infeasible) as caught:
            topp.time_optimal(path, limits, closed_form=closed_form)
        assert caught.value.details["limit"] == "position" and caught.value.field == ("waypoints",)


def test_a_refused_motion_is_refused_as_such_before_the_sample_cap(monkeypatch) -> None:
    """The dense check comes before the output's size: an answer it refuses (here made to read a
    step in position) is that refusal even where sample_period would also exceed the cap, whose
    advice would only have led to it."""
    from core.budget import Budget
    from core.errors import BudgetExceeded, ToppError

    path = JointPath([[0.0], [1.0], [0.0]], interpolation="linear")
    problem = pipeline.TrajectoryProblem(path, Limits.create(1, velocity=1.0, acceleration=2.0), ("a",),
                                         sampling=Sampling(period=1e-6))
    with pytest.raises(BudgetExceeded):
        pipeline.solve(problem, Budget(max_samples=1000))
    check = verify.check

    def stepped(trajectory, *args, **kwargs):
        report = check(trajectory, *args, **kwargs)
        step = dataclasses.replace(report.worst["position_jump"], ratio=50.0, value=5e-5)
        return dataclasses.replace(report, feasible=False, max_ratio={**report.max_ratio, "position_jump": 50.0},
                                   worst={**report.worst, "position_jump": step})

    monkeypatch.setattr(verify, "check", stepped)
    with pytest.raises(ToppError) as refused:
        pipeline.solve(problem, Budget(max_samples=1000))
    assert not isinstance(refused.value, BudgetExceeded) and "discontinuous" in str(refused.value)
