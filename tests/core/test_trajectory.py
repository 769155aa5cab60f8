"""core.trajectory: PathTiming on hand-built grids, sample_times, PathTrajectory derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.limits import Limits
from core.paths import JointPath
from core.topp import time_optimal
from core.trajectory import PathTiming, PathTrajectory, sample_times

# -- PathTiming -----------------------------------------------------------------------------------


def _uneven_grid(length: float, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    inner = np.sort(rng.uniform(0.0, length, n - 2))
    return np.concatenate(([0.0], inner, [length]))


def test_constant_acceleration_from_rest():
    """x = s_dot^2 = 2 a s is constant path acceleration a: s = a t^2 / 2, t(s) = sqrt(2 s / a)."""
    a, length = 1.7, 2.0
    s = _uneven_grid(length, 23)
    timing = PathTiming(s, 2 * a * s)
    np.testing.assert_allclose(timing.t, np.sqrt(2 * s / a), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(timing.s_dot, np.sqrt(2 * a * s), rtol=1e-12)
    np.testing.assert_allclose(timing.s_ddot, a, rtol=1e-12)
    assert timing.duration == pytest.approx(np.sqrt(2 * length / a), rel=1e-12)

    t = np.linspace(0.0, timing.duration, 97)
    pos, speed, acc = timing.at_time(t)
    np.testing.assert_allclose(pos, a * t**2 / 2, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(speed, a * t, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(acc, a, rtol=1e-12)

    s_query = np.linspace(0.0, length, 101)
    np.testing.assert_allclose(timing.time_at(s_query), np.sqrt(2 * s_query / a), rtol=1e-10, atol=1e-14)


def test_constant_acceleration_from_a_start_speed():
    """x = v0^2 + 2 a s: t(s) = (sqrt(v0^2 + 2 a s) - v0) / a."""
    v0, a, length = 0.8, -0.1, 3.0  # decelerating, never stopping: 0.64 - 0.6 > 0
    s = _uneven_grid(length, 17, seed=1)
    timing = PathTiming(s, v0**2 + 2 * a * s)
    expected = (np.sqrt(v0**2 + 2 * a * s) - v0) / a
    np.testing.assert_allclose(timing.t, expected, rtol=1e-10)
    t = np.linspace(0.0, timing.duration, 51)
    pos, speed, _ = timing.at_time(t)
    np.testing.assert_allclose(pos, v0 * t + a * t**2 / 2, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(speed, v0 + a * t, rtol=1e-10)


def test_accelerate_then_brake_to_rest():
    """Triangle profile: x = 2 a min(s, L - s); duration 2 sqrt(L / a)."""
    a, length = 2.0, 1.0
    s = np.linspace(0.0, length, 11)  # the switch s = L / 2 is a grid point
    timing = PathTiming(s, 2 * a * np.minimum(s, length - s))
    assert timing.duration == pytest.approx(2 * np.sqrt(length / a), rel=1e-12)
    np.testing.assert_allclose(timing.s_ddot, np.where(s[:-1] < length / 2, a, -a), rtol=1e-12)
    mid = timing.duration / 2
    pos, speed, _ = timing.at_time(np.array([mid, timing.duration]))
    np.testing.assert_allclose(pos, [length / 2, length], rtol=1e-12)
    np.testing.assert_allclose(speed, [np.sqrt(a * length), 0.0], rtol=1e-10, atol=1e-12)


def test_at_time_and_time_at_are_inverse():
    s = _uneven_grid(1.5, 30, seed=2)
    x = 0.3 + np.sin(3 * s) ** 2
    timing = PathTiming(s, x)
    t = np.linspace(0.0, timing.duration, 200)
    np.testing.assert_allclose(timing.time_at(timing.at_time(t)[0]), t, rtol=1e-10, atol=1e-12)


def test_times_outside_the_motion_are_clipped():
    timing = PathTiming(np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    pos, speed, _ = timing.at_time(np.array([-1.0, 5.0]))
    np.testing.assert_allclose(pos, [0.0, 1.0])
    np.testing.assert_allclose(speed, [1.0, 1.0])


def test_a_segment_at_rest_at_both_ends_is_rejected():
    with pytest.raises(ValueError):
        PathTiming(np.array([0.0, 0.5, 1.0]), np.array([0.0, 0.0, 1.0]))


def _linear_timing(seed: int = 3, n: int = 13, length: float = 2.0) -> PathTiming:
    """A rest-to-rest timing with a path acceleration linear in s on each segment, random and
    symmetric: u > 0 drawn at the nodes of an uneven grid of the first half, 0 in the middle,
    mirrored (u(L - s) = -u(s)) on the second half; x integrated by the trapezoid rule."""
    rng = np.random.default_rng(seed)
    half = _uneven_grid(length / 2, n, seed)
    s = np.concatenate((half, length - half[::-1][1:]))
    u_half = np.concatenate((rng.uniform(0.5, 1.5, n - 1), [0.0]))
    u = np.concatenate((u_half, -u_half[::-1][1:]))
    x_half = np.concatenate(([0.0], np.cumsum(np.diff(half) * (u_half[:-1] + u_half[1:]))))
    x = np.concatenate((x_half, x_half[::-1][1:]))
    return PathTiming(s, x, u[:-1])


def test_linear_path_acceleration_matches_an_ode_integration():
    """s_ddot = u(s), u linear in s on each segment: integrated numerically (scipy's DOP853) from
    rest, the time at every grid point and s, s_dot at sampled times agree with the closed form."""
    from scipy.integrate import solve_ivp

    timing = _linear_timing()
    s_grid = timing.s

    def rhs(t, y):
        i = min(max(np.searchsorted(s_grid, y[0], side="right") - 1, 0), s_grid.size - 2)
        return [y[1], timing.u_start[i] + timing.du_ds[i] * (y[0] - s_grid[i])]

    t = np.linspace(0.0, timing.t[-2], 400)  # up to the last stage, where it comes to rest
    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0], t_eval=t, method="DOP853", rtol=1e-12, atol=1e-14, max_step=1e-3)
    s, sd, _ = timing.at_time(t)
    np.testing.assert_allclose(s, sol.y[0], atol=2e-9)
    np.testing.assert_allclose(sd, sol.y[1], atol=2e-8)
    np.testing.assert_allclose(timing.time_at(s_grid[:-1]), timing.t[:-1], rtol=1e-12, atol=1e-15)


def test_linear_path_acceleration_derivatives_match_finite_differences():
    timing = _linear_timing(seed=4)
    t = np.linspace(0.0, timing.duration, 3001)[1:-1]
    t = t[np.min(np.abs(t[:, None] - timing.t[None, :]), axis=1) > 2e-5]  # away from the nodes
    eps = 1e-6
    s_lo, sd_lo, sdd_lo, _ = timing.state_at(t - eps)
    s_hi, sd_hi, sdd_hi, _ = timing.state_at(t + eps)
    _, sd, sdd, sddd = timing.state_at(t)
    np.testing.assert_allclose((s_hi - s_lo) / (2 * eps), sd, atol=1e-7)
    np.testing.assert_allclose((sd_hi - sd_lo) / (2 * eps), sdd, atol=1e-6)
    np.testing.assert_allclose((sdd_hi - sdd_lo) / (2 * eps), sddd, atol=1e-5)
    # x(s) is the segment's quadratic, and at_time / time_at are inverse
    s, sd = timing.at_time(t)[:2]
    np.testing.assert_allclose(timing.x_at(s), sd**2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(timing.time_at(s), t, rtol=1e-10, atol=1e-12)


def test_a_harmonic_segment_is_a_sine():
    """u from 0 to -1 over [0, 1] from speed 1: s_ddot = -s, so s = sin t, at rest at s = 1, t = pi / 2."""
    timing = PathTiming(np.array([0.0, 1.0]), np.array([1.0, 0.0]), np.array([0.0]))
    assert timing.u_end[0] == pytest.approx(-1.0) and timing.duration == pytest.approx(np.pi / 2, rel=1e-13)
    t = np.linspace(0.0, np.pi / 2, 50)
    s, sd, sdd = timing.at_time(t)
    np.testing.assert_allclose(s, np.sin(t), atol=1e-13)
    np.testing.assert_allclose(sd, np.cos(t), atol=1e-12)
    np.testing.assert_allclose(sdd, -np.sin(t), atol=1e-12)


def test_a_strongly_curved_segment_takes_the_first_crossing():
    """From rest with u 0.17 -> -0.085 over 1.226 (k = -0.208: harmonic), the path reaches the end at
    w t = 2 pi / 3 (w = sqrt(0.208)), long before it would turn back: the guess from the speeds at
    the ends (7.6 s) is past that turning point (6.9 s) and must not be taken."""
    h, u0, k = 1.22624083, 0.17012208, -0.20810196
    x1 = 2 * u0 * h + k * h**2
    timing = PathTiming(np.array([0.0, h]), np.array([0.0, x1]), np.array([u0]))
    w = np.sqrt(-k)
    expected = np.arccos(1 - h * w**2 / u0) / w  # s = u0 (1 - cos w t) / w^2
    assert timing.duration == pytest.approx(expected, rel=1e-12)


def _time_density(r: float, h: float, x0: float, u0: float, k: float) -> float:
    """dt / dr for s = h r^2 on a segment with x(s) = x0 + 2 u0 s + k s^2."""
    s = h * r * r
    return 2 * h * r / np.sqrt(x0 + 2 * u0 * s + k * s * s)


def test_segment_times_are_the_integral_of_one_over_the_speed():
    """Each segment's time is the integral of ds / sqrt(x(s)) over its quadratic x (closed form in
    core.trajectory._time_to_cover): against adaptive quadrature (scipy.integrate.quad, which knows
    nothing of the closed forms) on random segments, both signs of du/ds, from rest or moving,
    short and long, near-constant speeds included (where the closed forms' small-k limits cancel)."""
    from scipy.integrate import quad

    rng = np.random.default_rng(5)
    checked = 0
    while checked < 200:
        h = 10 ** rng.uniform(-6, 0.5)
        x0 = 0.0 if rng.uniform() < 0.2 else 10 ** rng.uniform(-4, 1)
        u0 = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-6, 1.5)
        k = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-9, 2)
        s = np.linspace(0.0, h, 1001)
        x_s = x0 + 2 * u0 * s + k * s**2
        if x_s[1:].min() <= 0:
            continue  # the motion stops inside: not a segment the solvers make
        x1 = x_s[-1]
        timing = PathTiming(np.array([0.0, h]), np.array([x0, x1]), np.array([u0]))
        # substitute s = h r^2 near a rest start, where 1 / sqrt(x) is singular
        exact, _ = quad(_time_density, 0.0, 1.0, args=(h, x0, u0, k), epsabs=0.0, epsrel=1e-13, limit=200)
        assert timing.duration == pytest.approx(exact, rel=1e-9), (h, x0, u0, k)
        checked += 1


@pytest.mark.parametrize(
    "x, u_start",
    [
        ([0.0, 1.0], [0.0]),  # leaves rest with no path acceleration: never starts
        ([1.0, 0.0], [-1.0]),  # u_end = 0 at the end at rest: x ~ (s - 1)^2, never arrives
        ([1.0, 1.0], [-3.0]),  # x dips below 0 inside: the motion stops there
    ],
)
def test_a_linear_segment_that_never_ends_is_rejected(x, u_start):
    with pytest.raises(ValueError):
        PathTiming(np.array([0.0, 1.0]), np.array(x), np.array(u_start))


# -- sample_times ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "duration, period",
    [
        (1.0, 0.3),  # remainder 0.1
        (0.3, 0.1),  # 0.3 / 0.1 = 2.9999999999999996 in floating point
        (1.0, 0.1),
        (2.0, 0.001),
        (0.7, 0.01),  # 0.7 / 0.01 = 69.99999999999999
        (0.05, 0.1),  # shorter than one period
        (123.456, 0.004),
    ],
)
def test_sample_times_end_exactly_at_the_duration_without_a_sliver(duration, period):
    t = sample_times(duration, period)
    assert t[0] == 0.0
    assert t[-1] == duration  # exactly
    steps = np.diff(t)
    assert np.all(steps > 0)
    np.testing.assert_allclose(steps[:-1], period, rtol=1e-9)  # regular before the end
    assert steps[-1] <= period * (1 + 1e-9)
    # The last step is a real remainder, never a rounding sliver.
    remainder = duration - period * np.floor(duration / period + 1e-9)
    if remainder > 1e-6 * period:
        assert steps[-1] == pytest.approx(remainder, rel=1e-6)
    else:
        assert steps[-1] == pytest.approx(period, rel=1e-6)
    assert t.size == int(np.ceil(duration / period - 1e-9)) + 1


def test_sample_times_of_a_whole_number_of_periods_computed_in_floating_point():
    period = 0.01
    for k in range(1, 400):
        duration = k * period  # rounding makes duration / period slightly off k
        t = sample_times(duration, period)
        assert t.size == k + 1
        assert t[-1] == duration
        assert np.diff(t).min() > 0.99 * period


@pytest.mark.parametrize("duration, period", [(1e-10, 0.01), (1e-21, 0.01), (2.0, 1e300)])
def test_sample_times_keep_the_start_of_a_motion_far_shorter_than_a_period(duration, period):
    # the sliver rule (a last step under 1e-9 max(period, 1) s is merged) had dropped t = 0 here,
    # leaving one sample at the end: a profile's samples then started at its goal
    np.testing.assert_array_equal(sample_times(duration, period), [0.0, duration])


@pytest.mark.parametrize("period", [0.0, -0.1, float("nan"), float("inf")])
def test_sample_times_rejects_a_bad_period(period):
    with pytest.raises(InvalidInput) as err:
        sample_times(1.0, period)
    assert err.value.field == ("sample_period",)


# -- PathTrajectory derivatives -------------------------------------------------------------------

KNOTS = np.array([0.0, 0.6, 1.3, 2.0, 2.4])
WAYPOINTS = np.array(
    [
        [0.0, 0.5, -0.2],
        [0.4, 0.9, 0.1],
        [1.0, 0.3, 0.3],
        [0.8, -0.4, 0.9],
        [1.3, -0.2, 1.1],
    ]
)


@pytest.fixture(scope="module")
def trajectory() -> PathTrajectory:
    """A hand-built timing, rest to rest, whose grid contains the knots of the path."""
    path = JointPath(WAYPOINTS, knots=KNOTS)
    s = np.unique(np.concatenate([np.linspace(a, b, 7) for a, b in zip(KNOTS[:-1], KNOTS[1:], strict=True)]))
    assert np.isin(KNOTS, s).all() and np.diff(s).min() > 0.05
    x = 1.5 * np.sin(np.pi * s / KNOTS[-1]) ** 0.8  # smooth inside, rest at both ends
    x[[0, -1]] = 0.0
    return PathTrajectory(path, PathTiming(s, x))


def _segment_midpoints(trajectory: PathTrajectory) -> tuple[np.ndarray, float]:
    t = trajectory.timing.t
    return (t[:-1] + t[1:]) / 2, float(np.diff(t).min())


def test_evaluate_shapes_and_clipping(trajectory):
    samples = trajectory.evaluate(np.array([-1.0, 0.0, trajectory.duration, trajectory.duration + 3]))
    for array in (samples.positions, samples.velocities, samples.accelerations, samples.jerks):
        assert array.shape == (4, 3)
    assert samples.torques is None
    np.testing.assert_allclose(samples.positions[:2], WAYPOINTS[[0, 0]], atol=1e-12)
    np.testing.assert_allclose(samples.positions[2:], WAYPOINTS[[-1, -1]], atol=1e-12)
    np.testing.assert_allclose(samples.velocities, 0.0, atol=1e-12)
    assert trajectory.evaluate(0.5).positions.shape == (1, 3)  # a scalar time


def test_velocity_and_acceleration_match_finite_differences_in_time(trajectory):
    mid, shortest = _segment_midpoints(trajectory)
    h = 1e-3 * shortest  # stays inside the segment: the acceleration jumps at grid points
    at = trajectory.evaluate
    pos = {k: at(mid + k * h).positions for k in (-1, 0, 1)}
    vel = {k: at(mid + k * h).velocities for k in (-1, 1)}
    samples = at(mid)
    np.testing.assert_allclose(samples.velocities, (pos[1] - pos[-1]) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(
        samples.accelerations, (pos[1] - 2 * pos[0] + pos[-1]) / h**2, rtol=1e-4, atol=1e-4
    )
    np.testing.assert_allclose(samples.accelerations, (vel[1] - vel[-1]) / (2 * h), rtol=1e-5, atol=1e-7)


def test_jerk_inside_a_segment_matches_finite_differences(trajectory):
    mid, shortest = _segment_midpoints(trajectory)
    h = 1e-3 * shortest
    acc_plus = trajectory.evaluate(mid + h).accelerations
    acc_minus = trajectory.evaluate(mid - h).accelerations
    np.testing.assert_allclose(
        trajectory.evaluate(mid).jerks, (acc_plus - acc_minus) / (2 * h), rtol=1e-5, atol=1e-6
    )


def test_velocity_of_a_solved_trajectory_matches_finite_differences():
    """Also on an adaptive grid that does not contain the knots (the velocity is continuous)."""
    path = JointPath(WAYPOINTS, knots=KNOTS)
    result = time_optimal(path, Limits.create(3, velocity=[1.0, 0.8, 1.2], acceleration=[2.0, 3.0, 1.5]))
    traj = result.trajectory
    t = np.linspace(0.0, traj.duration, 301)[1:-1]
    h = 1e-6 * traj.duration
    fd = (traj.evaluate(t + h).positions - traj.evaluate(t - h).positions) / (2 * h)
    np.testing.assert_allclose(traj.evaluate(t).velocities, fd, rtol=0, atol=1e-5)


def test_waypoint_times_of_constant_path_acceleration():
    """A straight line (q = s) at constant acceleration a from rest: waypoint k at sqrt(2 s_k / a)."""
    a = 0.9
    path = JointPath([[0.0], [1.0], [3.0], [3.5]])  # collinear: chord knots 0, 1, 3, 3.5
    np.testing.assert_allclose(path(np.linspace(0, 3.5, 8)), np.linspace(0, 3.5, 8)[:, None], atol=1e-12)
    s = np.linspace(0.0, 3.5, 8)  # does not contain the knot 1
    trajectory = PathTrajectory(path, PathTiming(s, 2 * a * s))
    expected = np.sqrt(2 * np.array([0.0, 1.0, 3.0, 3.5]) / a)
    np.testing.assert_allclose(trajectory.waypoint_times(), expected, rtol=1e-12)
    positions = trajectory.evaluate(expected).positions[:, 0]
    np.testing.assert_allclose(positions, [0.0, 1.0, 3.0, 3.5], atol=1e-12)


def test_sample_includes_the_final_time_and_torques_with_a_robot(pendulum):
    timing = PathTiming(np.array([0.0, 0.3, 0.6]), np.array([0.0, 0.36, 0.0]))
    one_joint = PathTrajectory(JointPath([[-0.3], [0.3]]), timing)
    samples = one_joint.sample(0.07, robot=pendulum.robot)
    assert samples.time[-1] == one_joint.duration
    assert len(samples) == samples.time.size
    expected = pendulum.torque(samples.positions[:, 0], samples.accelerations[:, 0])
    np.testing.assert_allclose(samples.torques[:, 0], expected, rtol=1e-9, atol=1e-9)
    assert one_joint.sample(0.07).torques is None
