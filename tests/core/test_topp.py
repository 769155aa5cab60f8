"""core.topp.time_optimal against independent references.

References used here, none of them produced by the code under test:
- closed-form bang-bang times of a straight-line motion with velocity and acceleration limits;
- an analytic maximum-velocity-curve solution of a torque-limited single pendulum;
- Richardson extrapolation of fine uniform grids (first-order convergence of the duration);
- dense verification of the returned trajectory (core.verify samples it on its own time grid).
"""

from __future__ import annotations

import functools
import importlib.machinery
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

import core
from core import verify
from core.errors import Infeasible, InvalidInput, ToppError
from core.limits import Limits
from core.paths import JointPath
from core.robots import load_builtin
from core.topp import DEFAULT_TOLERANCE, GridData, stagewise, time_optimal
from core.topp.adaptive import REPAIR_TOLERANCE
from core.topp.passes import GridSolver, solve_on_grid
from core.trajectory import PathTiming, PathTrajectory
from tests.planner_paths import polyline


def rest_to_rest_time(distance: float, v: float, a: float) -> float:
    """Minimum time over ``distance`` from rest to rest with |speed| <= v and |acceleration| <= a."""
    d = abs(distance)
    if d >= v * v / a:  # trapezoid: accelerate to v, cruise, brake
        return d / v + v / a
    return 2.0 * np.sqrt(d / a)  # triangle: accelerate half way, brake half way


def rel(value: float, reference: float) -> float:
    return value / reference - 1.0


# -- closed forms: one joint ----------------------------------------------------------------------

CLOSED_FORM_CASES = [
    # (start, D, v, a)
    (0.0, 2.0, 1.0, 1.0),  # trapezoid
    (0.0, 1.0, 1.0, 1.0),  # D = v^2/a: both formulas agree
    (0.0, 0.2, 1.0, 1.0),  # triangle
    (0.7, 3.0, 2.0, 0.5),  # triangle, long
    (0.0, 5.0, 0.3, 4.0),  # trapezoid with short ramps, long cruise
    (1.0, -2.0, 0.5, 3.0),  # moving down, trapezoid
    (0.0, -0.3, 2.0, 1.0),  # moving down, triangle
    (-0.4, -0.05, 2.0, 10.0),  # short and fast
]


@pytest.mark.parametrize("q0, D, v, a", CLOSED_FORM_CASES)
def test_single_joint_rest_to_rest_matches_closed_form(q0, D, v, a):
    path = JointPath([[q0], [q0 + D]])
    result = time_optimal(path, Limits.create(1, velocity=v, acceleration=a))
    expected = rest_to_rest_time(D, v, a)
    assert result.trajectory.duration == pytest.approx(expected, rel=1e-4)
    # The discrete solution is feasible for the continuous problem, so it is never faster.
    assert result.trajectory.duration >= expected * (1 - 1e-9)


@pytest.mark.parametrize("q0, D, v, a", CLOSED_FORM_CASES[:3])
def test_single_joint_closed_form_with_user_knots(q0, D, v, a):
    """Knots [5, 9] make s = 5 + 4 (q - q0) / D: the motion in joint space is unchanged."""
    path = JointPath([[q0], [q0 + D]], knots=[5.0, 9.0])
    result = time_optimal(path, Limits.create(1, velocity=v, acceleration=a))
    assert result.trajectory.duration == pytest.approx(rest_to_rest_time(D, v, a), rel=1e-4)
    assert result.trajectory.timing.s[0] == pytest.approx(5.0)
    assert result.trajectory.timing.s[-1] == pytest.approx(9.0)


# -- closed forms: n joints on a straight line ----------------------------------------------------

STRAIGHT_LINE_CASES = [
    # (D per joint, v per joint, a per joint)
    ([1.0, 0.5], [1.0, 1.0], [2.0, 2.0]),  # joint 0 decides both limits
    ([1.0, -2.0, 0.3], [1.0, 1.5, 0.2], [1.0, 4.0, 3.0]),  # joint 2 decides v, joint 0 decides a
    ([0.4, 0.4, -0.4, 0.1], [2.0, 0.5, 3.0, 1.0], [0.5, 9.0, 9.0, 9.0]),  # triangle, joint 0 decides a
    ([2.0, 0.0, -1.0], [0.8, 0.01, 0.9], [1.5, 0.01, 5.0]),  # a joint that does not move limits nothing
]


@pytest.mark.parametrize("D, v, a", STRAIGHT_LINE_CASES)
def test_straight_line_in_joint_space_matches_path_level_closed_form(D, v, a):
    D, v, a = (np.asarray(x, float) for x in (D, v, a))
    q0 = np.linspace(-0.5, 0.5, D.size)
    path = JointPath(np.vstack((q0, q0 + D)))
    # s is the chord length L and q_j(s) = q0_j + D_j s / L, so |qd_j| = |D_j| / L s_dot and
    # |qdd_j| = |D_j| / L |s_ddot|: path-level limits are the tightest joint's, scaled by L / |D_j|.
    L = float(np.linalg.norm(D))
    moving = D != 0
    v_path = float(np.min(v[moving] * L / np.abs(D[moving])))
    a_path = float(np.min(a[moving] * L / np.abs(D[moving])))
    expected = rest_to_rest_time(L, v_path, a_path)

    limits = Limits.create(D.size, velocity=v, acceleration=a)
    result = time_optimal(path, limits)
    assert result.trajectory.duration == pytest.approx(expected, rel=1e-4)
    assert result.trajectory.duration >= expected * (1 - 1e-9)
    # The slowest joint's own closed form is a lower bound: a joint alone could go faster.
    own = max(rest_to_rest_time(D[j], v[j], a[j]) for j in np.flatnonzero(moving))
    assert result.trajectory.duration >= own * (1 - 1e-9)


# -- non-zero boundary path speeds ----------------------------------------------------------------

BOUNDARY_CASES = [(2.0, 1.0, 1.0), (-1.5, 0.8, 2.0), (0.5, 1.0, 1.0), (4.0, 0.5, 0.2)]


@pytest.mark.parametrize("D, v, a", BOUNDARY_CASES)
def test_start_at_velocity_limit_cruises_then_brakes(D, v, a):
    assert abs(D) >= v * v / (2 * a)  # long enough to brake from v
    path = JointPath([[0.3], [0.3 + D]])  # chord length s = |q - q0|: ds/dt is the joint speed
    result = time_optimal(path, Limits.create(1, velocity=v, acceleration=a), start_path_velocity=v)
    expected = abs(D) / v + v / (2 * a)  # cruise |D| - v^2/(2a) at v, then brake for v/a
    assert result.trajectory.duration == pytest.approx(expected, rel=1e-4)
    samples = result.trajectory.evaluate(np.array([0.0]))
    assert abs(samples.velocities[0, 0]) == pytest.approx(v, rel=1e-8)  # TINY safeguards: 5e-9


@pytest.mark.parametrize("D, v, a", BOUNDARY_CASES)
def test_end_at_velocity_limit_accelerates_then_cruises(D, v, a):
    path = JointPath([[0.3], [0.3 + D]])
    result = time_optimal(path, Limits.create(1, velocity=v, acceleration=a), end_path_velocity=v)
    assert result.trajectory.duration == pytest.approx(abs(D) / v + v / (2 * a), rel=1e-4)


def test_start_path_velocity_is_in_user_s_units():
    """With knots [0, 4] over a joint motion of 1, ds/dt = 4 qd: joint speed v is s speed 4 v."""
    v, a = 0.5, 1.0
    path = JointPath([[0.0], [1.0]], knots=[0.0, 4.0])
    result = time_optimal(path, Limits.create(1, velocity=v, acceleration=a), start_path_velocity=4 * v)
    assert result.trajectory.duration == pytest.approx(1.0 / v + v / (2 * a), rel=1e-4)



@pytest.mark.parametrize(
    "which, factor",
    [
        ("start_path_velocity", 1.01),
        ("start_path_velocity", 1.2),
        pytest.param("end_path_velocity", 1.01),
        ("end_path_velocity", 1.2),
    ],
)
def test_boundary_path_velocity_above_velocity_limit_is_infeasible(which, factor):
    v = 0.8
    path = JointPath([[0.0], [2.0]])
    with pytest.raises(Infeasible) as err:
        time_optimal(path, Limits.create(1, velocity=v, acceleration=1.0), **{which: factor * v})
    assert err.value.field == (which,)
    assert err.value.details["limit"] == "velocity"
    assert err.value.details["bound"] == pytest.approx(v, rel=1e-6)


def test_start_path_velocity_too_fast_to_stop_is_infeasible():
    # Braking from 0.9 needs 0.9^2 / 2 = 0.405 > 0.1 of path; at most sqrt(2 a D) = 0.447 stops.
    path = JointPath([[0.0], [0.1]])
    with pytest.raises(Infeasible) as err:
        time_optimal(path, Limits.create(1, velocity=1.0, acceleration=1.0), start_path_velocity=0.9)
    assert err.value.field == ("start_path_velocity",)
    assert err.value.details["bound"] == pytest.approx(np.sqrt(2 * 1.0 * 0.1), rel=1e-3)


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf")])
def test_invalid_boundary_path_velocity(value):
    path = JointPath([[0.0], [1.0]])
    with pytest.raises(InvalidInput) as err:
        time_optimal(path, Limits.create(1, velocity=1.0), start_path_velocity=value)
    assert err.value.field == ("start_path_velocity",)


def test_no_limit_at_all_is_invalid():
    with pytest.raises(InvalidInput) as err:
        time_optimal(JointPath([[0.0], [1.0]]), Limits())
    assert err.value.field == ("limits",)


def test_torque_limit_without_robot_is_invalid():
    with pytest.raises(InvalidInput) as err:
        time_optimal(JointPath([[0.0], [1.0]]), Limits.create(1, velocity=1.0, torque=1.0))
    assert err.value.field == ("limits", "torque")


def test_limits_for_another_number_of_joints_are_invalid():
    path = JointPath([[0.0, 1.0], [0.5, 0.2], [1.0, 1.0]])
    with pytest.raises(InvalidInput) as err:
        time_optimal(path, Limits.create(1, velocity=1.0))
    assert err.value.field[:1] == ("limits",)


# -- torque-limited single pendulum ---------------------------------------------------------------

Q0, Q1 = -0.3, 0.3  # path of the pendulum tests, rad
V_GEN, A_GEN = 10.0, 20.0  # generous kinematic limits


def pendulum_reference(p, torque: float, q0: float = Q0, q1: float = Q1) -> float:
    """Minimum time of the pendulum from q0 < q1 at rest to q1 at rest, by its phase-plane solution.

    With s = q - q0 (q' = 1, q'' = 0) and x = s_dot^2, the dynamics tau = I u - mgl cos q make every
    limit a bound on u = s_ddot that does not depend on x:
        u <= min(a, (tau_max + mgl cos q) / I),   u >= max(-a, (mgl cos q - tau_max) / I).
    The fastest profile is x*(s) = min(x_f, x_b, v^2): x_f accelerates at the upper bound from rest,
    x_b brakes at the lower bound into rest at the end. For the limits used here the upper bound is
    the acceleration limit a, the lower bound the torque, and v^2 is never reached (asserted below), so
        x_f = 2 a s,   x_b(s) = 2 / I * (tau_max r - mgl (sin q1 - sin(q1 - r))),  r = L - s,
    and the duration is sqrt(2 s_c / a) + int_{s_c}^{L} ds / sqrt(x_b), s_c where x_f = x_b.
    """
    inertia, mgl, L = p.inertia, p.mgl, q1 - q0
    q = np.linspace(q0, q1, 2001)
    assert np.all((torque + mgl * np.cos(q)) / inertia >= A_GEN)  # accelerating: the a limit binds
    assert np.all((torque - mgl * np.cos(q)) / inertia <= A_GEN)  # braking: the torque limit binds

    def k(r):  # x_b / r, written to stay accurate as r -> 0
        return 2.0 / inertia * (torque - mgl * np.cos(q1 - r / 2) * np.sinc(r / (2 * np.pi)))

    def x_b(s):
        return (L - s) * k(L - s)

    s_c = brentq(lambda s: 2 * A_GEN * s - x_b(s), 0.0, L, xtol=1e-15)
    s = np.linspace(s_c, L, 2001)
    assert np.all(x_b(s) < 2 * A_GEN * s + 1e-12)  # x_b stays below x_f after the crossing
    assert np.all(x_b(s[:-1]) > 0) and x_b(s).max() < V_GEN**2
    # int ds / sqrt(x_b) with s = L - w^2 removes the 1/sqrt singularity at the end.
    braking = quad(
        lambda w: 2.0 / np.sqrt(k(w * w)), 0.0, np.sqrt(L - s_c), epsabs=1e-13, epsrel=1e-12, limit=200
    )
    return float(np.sqrt(2 * s_c / A_GEN) + braking[0])


def pendulum_path(direction: int = +1) -> JointPath:
    q0, q1 = (Q0, Q1) if direction > 0 else (Q1, Q0)
    return JointPath([[q0], [q1]])


def test_pendulum_with_generous_limits_is_kinematic(pendulum):
    t_kin = rest_to_rest_time(Q1 - Q0, V_GEN, A_GEN)
    for torque in (None, 100.0):  # 100 N m is 20 x the gravity load
        limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=torque)
        result = time_optimal(pendulum_path(), limits, pendulum.robot)
        assert result.trajectory.duration == pytest.approx(t_kin, rel=1e-4)


@pytest.mark.parametrize("direction", [+1, -1])
def test_pendulum_torque_limit_above_gravity_load_slows_it_down(pendulum, direction):
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=1.3 * pendulum.mgl)
    result = time_optimal(pendulum_path(direction), limits, pendulum.robot)
    t_kin = rest_to_rest_time(Q1 - Q0, V_GEN, A_GEN)
    assert result.trajectory.duration > t_kin * 1.01

    report = verify.check(result.trajectory, limits, pendulum.robot)
    assert report.feasible
    assert all(r <= 1.001 for r in report.max_ratio.values()), report.max_ratio
    assert report.max_ratio["torque"] >= 0.99  # torque is the active limit while braking
    assert report.worst["torque"].joint == 0

    # Torques recomputed by the closed-form pendulum dynamics, not by Pinocchio.
    t = np.linspace(0.0, result.trajectory.duration, 4001)
    samples = result.trajectory.evaluate(t)
    tau = pendulum.torque(samples.positions[:, 0], samples.accelerations[:, 0])
    assert np.max(np.abs(tau)) <= 1.3 * pendulum.mgl * 1.001


@pytest.mark.parametrize("direction", [+1, -1])
@pytest.mark.parametrize(
    "factor",
    [
        1.3,
        pytest.param(
            1.05,
        ),
        pytest.param(
            1.0,
        ),
    ],
)
def test_pendulum_duration_matches_phase_plane_reference(pendulum, factor, direction):
    """Going down (+1) brakes against gravity; going up (-1) is its time reversal: same duration."""
    torque = factor * pendulum.mgl
    reference = pendulum_reference(pendulum, torque)
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=torque)
    result = time_optimal(pendulum_path(direction), limits, pendulum.robot)
    assert rel(result.trajectory.duration, reference) >= -1e-4  # never faster than the optimum
    assert rel(result.trajectory.duration, reference) <= DEFAULT_TOLERANCE


def test_pendulum_reference_agrees_with_fine_uniform_grids(pendulum):
    """Cross-check of the reference itself: Richardson extrapolation of two uniform grids."""
    torque = 1.3 * pendulum.mgl
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=torque)
    t_n, t_2n = (
        time_optimal(pendulum_path(), limits, pendulum.robot, gridpoints=n).trajectory.duration
        for n in (3201, 6401)
    )
    assert 2 * t_2n - t_n == pytest.approx(pendulum_reference(pendulum, torque), rel=2e-5)


def test_pendulum_passes_through_a_region_it_could_not_hold_still(pendulum):
    """0.99 mgl is below the static load m g l cos q for |q| < 0.14 rad, yet the path is feasible:
    moving, the arm may accelerate through that region (gravity helps) and brake after it."""
    torque = 0.99 * pendulum.mgl
    q = np.linspace(Q0, Q1, 1001)
    assert np.max(pendulum.mgl * np.cos(q)) > torque
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=torque)
    result = time_optimal(pendulum_path(), limits, pendulum.robot)
    report = verify.check(result.trajectory, limits, pendulum.robot)
    assert report.feasible and report.max_ratio["torque"] <= 1.001
    assert rel(result.trajectory.duration, pendulum_reference(pendulum, torque)) >= -1e-4


# The torque limit is below the static load m g l cos q everywhere on [-0.3, 0.3]: going down the
# arm can never brake (it cannot stop at the end), going up it can never start.
_BELOW_LOAD = 0.9 * np.cos(0.3)


@pytest.mark.parametrize(
    "direction",
    [
        +1,
        pytest.param(
            -1,
        ),
    ],
)
def test_pendulum_torque_limit_below_gravity_load_is_infeasible(pendulum, direction):
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=_BELOW_LOAD * pendulum.mgl)
    with pytest.raises(ToppError) as err:
        time_optimal(pendulum_path(direction), limits, pendulum.robot)
    assert isinstance(err.value, Infeasible), f"{type(err.value).__name__}: {err.value}"


@pytest.mark.parametrize("direction", [+1, -1])
def test_pendulum_torque_limit_below_gravity_load_names_torque_and_joint(pendulum, direction):
    limits = Limits.create(1, velocity=V_GEN, acceleration=A_GEN, torque=_BELOW_LOAD * pendulum.mgl)
    with pytest.raises(Infeasible) as err:
        time_optimal(pendulum_path(direction), limits, pendulum.robot)
    assert err.value.details["limit"] == "torque"
    assert err.value.details["joint"] == "hinge"


# -- accuracy of the adaptive grid on a real robot ------------------------------------------------


def panda_problem(seed: int):
    robot = load_builtin("panda")
    lo, hi = robot.position_lower, robot.position_upper
    rng = np.random.default_rng(seed)
    waypoints = (lo + hi) / 2 + 0.35 * (hi - lo) / 2 * rng.uniform(-1, 1, (6, robot.dof))
    limits = Limits.create(
        robot.dof,
        velocity=robot.velocity_limit,
        acceleration=5.0,
        torque=0.8 * robot.effort_limit,
        position_lower=lo,
        position_upper=hi,
    )
    return JointPath(waypoints), limits, robot


def interpolation_duration(path, limits, robot, stages: int) -> float:
    """The Interpolation scheme's duration on a uniform grid of ``stages`` (toppra's discretisation,
    independent of the trapezoidal scheme the service answers with)."""
    data = GridData(path, limits, robot, robot.joint_names if robot is not None else ("j",) * path.dof)
    sigma = np.linspace(0.0, 1.0, stages + 1)
    x, _ = solve_on_grid(data, sigma, 0.0, 0.0)
    return PathTiming(sigma, x).duration


@functools.cache
def panda_reference(seed: int = 0) -> float:
    """T* of ``panda_problem(seed)`` from the Interpolation scheme, which converges at first order on
    uniform grids, T(N) ~ T* + C / N, so T* = 2 T(2N) - T(N) (Richardson extrapolation)."""
    path, limits, robot = panda_problem(seed)
    t_n, t_2n = (interpolation_duration(path, limits, robot, n) for n in (6400, 12800))
    return 2 * t_2n - t_n


def test_grid_data_computes_each_point_once_and_reads_a_dropped_point_back_as_computed():
    """A coarser grid leaves points out; the next grid that has them again reads them back from
    what was computed, not by RNEA again, and equal to a fresh GridData's values there."""
    path, limits, robot = panda_problem(seed=0)
    calls = []

    class Counting:
        def __getattr__(self, name):
            return getattr(robot, name)

        def path_dynamics(self, q, dq, ddq):
            calls.append(len(q))
            return robot.path_dynamics(q, dq, ddq)

    data = GridData(path, limits, Counting(), robot.joint_names)
    fine = np.linspace(0.0, 1.0, 101)
    data.at(fine)
    data.at(fine[::4])
    assert data.sigma.size == 26 and data.dyn[0].shape == (26, robot.dof)
    data.at(fine)
    assert sum(calls) == fine.size
    fresh = GridData(path, limits, robot, robot.joint_names)
    fresh.at(fine)
    np.testing.assert_array_equal(data.sigma, fine)
    for mine, theirs in zip((data.dq, data.ddq, *data.dyn), (fresh.dq, fresh.ddq, *fresh.dyn), strict=True):
        np.testing.assert_array_equal(mine, theirs)
    data.at(np.union1d(fine, [0.005]))  # one point more: one point computed
    assert calls[-1] == 1 and data.sigma.size == 102


def test_the_trapezoidal_scheme_converges_at_second_order():
    """On grids uniform between the knots (as the adaptive grid's) of 200-1600 stages the trapezoidal
    scheme's duration drops about 4x per doubling (measured 3.8x, 4.1x; excess 7.5e-4, 1.8e-4, 3.6e-5,
    5e-8 against the Interpolation scheme's T*), and its 800 stages are closer to T* than the
    Interpolation scheme's 6400 (2.7e-4)."""
    from core import topp

    path, limits, robot = panda_problem(seed=0)
    data = GridData(path, limits, robot, robot.joint_names)
    solver = GridSolver(data, 0.0, 0.0, 0.0, 0.0)
    grid = topp.pilot_grid((path.breaks - path.breaks[0]) / path.length, 200)
    durations = []
    for _ in range(4):
        solver.solve(grid)
        grid = topp.bisect(grid)
        assert solver.scheme == "trapezoidal"
        durations.append(solver.iterations[-1][1])
    drops = -np.diff(durations)
    assert np.all(drops > 0) and np.all(drops[:-1] / drops[1:] > 3.0), drops
    t_star = panda_reference(0)
    assert abs(durations[2] - t_star) < abs(interpolation_duration(path, limits, robot, 6400) - t_star)


def test_adaptive_grid_is_within_tolerance_of_converged_reference_on_panda():
    path, limits, robot = panda_problem(seed=0)
    result = time_optimal(path, limits, robot)
    excess = rel(result.trajectory.duration, panda_reference(0))
    assert excess <= DEFAULT_TOLERANCE
    assert excess >= -1e-4
    report = verify.check(result.trajectory, limits, robot)
    assert report.feasible, report.max_ratio


@pytest.mark.parametrize("seed", range(6))
def test_the_estimate_bounds_the_excess_over_an_independent_reference_and_is_not_vacuous(seed):
    """``estimated_excess`` is of the repaired grid that is answered (core.topp.adaptive's
    coarsening_error): on six Panda paths, at the default tolerance, a looser and a tighter one (where
    the first repaired grid's estimate is often too large and the next try adds a bisection), it is
    at least the excess over the Interpolation scheme's T* (measured 1.5-5x it; before, it was of
    the grid before its repair, 40-90x) and within 10x of it or of T*'s own uncertainty (5e-6)."""
    path, limits, robot = panda_problem(seed)
    t_star = panda_reference(seed)
    for tolerance in (DEFAULT_TOLERANCE, 2e-3, 1e-4):
        result = time_optimal(path, limits, robot, tolerance=tolerance)
        excess = rel(result.trajectory.duration, t_star)
        assert result.converged and result.estimated_excess <= tolerance
        assert excess - 5e-6 <= result.estimated_excess <= 10 * max(excess, 5e-6), (tolerance, excess)


@pytest.mark.parametrize("tolerance", [2e-4, 2e-3, 1e-2])
def test_a_callers_tolerance_is_met_against_the_reference(tolerance):
    """``tolerance`` is the excess the caller accepts: converged means within it (against T*), and a
    looser one is reached with fewer stages than the default (a tighter one with no fewer: the
    estimate is conservative, so the default's grid may already meet it)."""
    path, limits, robot = panda_problem(seed=0)
    result = time_optimal(path, limits, robot, tolerance=tolerance)
    excess = rel(result.trajectory.duration, panda_reference(0))
    assert result.converged and result.estimated_excess <= tolerance
    assert -1e-4 <= excess <= tolerance
    default = time_optimal(path, limits, robot)
    assert (result.grid_size >= default.grid_size) if tolerance < DEFAULT_TOLERANCE else (
        result.grid_size < default.grid_size)
    assert verify.check(result.trajectory, limits, robot).feasible


def test_a_looser_tolerance_on_a_long_path_costs_no_more_than_the_default():
    """On a 40-waypoint Panda walk (tests/bench's scaling family) a looser tolerance started on a
    first grid of 1-2 stages per knot interval, where two solves agreed by chance, and ended on
    10,022 stages where the default's has 4,545. Now at most ~1.1x the default's stages (a repair
    from the coarser grids before it can add a few more), converged, and within its tolerance of the
    default's duration (either side: both are within their tolerances of the optimum)."""
    robot = load_builtin("panda")
    lo, hi = robot.position_lower, robot.position_upper
    rng = np.random.default_rng(11)
    centre, half = (lo + hi) / 2, (hi - lo) / 2 * 0.7
    points = [np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])]  # "ready", then steps of 0.25 rad
    while len(points) < 40:
        d = rng.normal(size=robot.dof)
        step = points[-1] + 0.25 * d / np.linalg.norm(d)
        if np.all(np.abs(step - centre) <= half):
            points.append(step)
    path = JointPath(np.array(points))
    limits = Limits.create(robot.dof, velocity=robot.velocity_limit,
                           acceleration=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0], torque=robot.effort_limit)
    default = time_optimal(path, limits, robot)
    for tolerance in (2e-3, 1e-2):
        loose = time_optimal(path, limits, robot, tolerance=tolerance)
        assert loose.converged and loose.grid_size <= 1.1 * default.grid_size, (tolerance, loose.grid_size)
        assert abs(rel(loose.trajectory.duration, default.trajectory.duration)) <= tolerance


def test_a_looser_tolerance_keeps_three_stages_per_knot_interval_on_its_first_grid():
    """The floor where it binds (9 to 33 knot intervals; beyond, the first grid is the default's
    100 stages): 15 waypoints, 14 intervals, at 1e-2 start on 42 stages (3 per interval) where the
    tolerance alone asks 22, plus at most the END_HALVINGS (8) points towards either end; at the
    default, on the default's 100."""
    rng = np.random.default_rng(3)
    path = JointPath(np.cumsum(rng.uniform(-0.2, 0.2, (15, 2)), axis=0))
    limits = Limits.create(2, velocity=1.0, acceleration=3.0)
    first = time_optimal(path, limits, tolerance=1e-2).iterations[0][0]
    assert 3 * 14 + 1 <= first <= 3 * 14 + 1 + 2 * 8, first
    assert time_optimal(path, limits).iterations[0][0] >= 100 + 1


@pytest.mark.parametrize("tolerance", [0.0, -1e-3, float("nan"), float("inf")])
def test_invalid_tolerance(tolerance):
    with pytest.raises(InvalidInput) as err:
        time_optimal(JointPath(GRID_PATH), Limits.create(2, **GRID_LIMITS), tolerance=tolerance)
    assert err.value.field == ("tolerance",)


# -- property test: random feasible problems ------------------------------------------------------


@st.composite
def random_problems(draw):
    n = draw(st.integers(1, 4))
    k = draw(st.integers(2, 6))
    unit = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
    start = np.array(draw(st.lists(unit, min_size=n, max_size=n)))
    steps = []
    for _ in range(k - 1):
        step = np.array(draw(st.lists(unit, min_size=n, max_size=n)))
        lead = draw(st.integers(0, n - 1))  # one component of at least 0.2: no duplicates
        step[lead] = draw(st.sampled_from([-1.0, 1.0])) * draw(st.floats(0.2, 1.0))
        steps.append(step)
    waypoints = start + np.vstack((np.zeros(n), np.cumsum(steps, axis=0)))  # inside [-6, 6]^n
    velocity = draw(st.lists(st.floats(0.2, 4.0), min_size=n, max_size=n))
    acceleration = draw(st.lists(st.floats(0.5, 20.0), min_size=n, max_size=n))
    return waypoints, velocity, acceleration


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(random_problems())
def test_random_problems_are_feasible_time_optimal_and_pass_waypoints(problem):
    # derandomize seeds the examples from this function's code: an edit draws new examples, and
    # about 1 in 60 hits the knot overshoot of KNOT_OVERSHOOT_CASES below until it is fixed.
    waypoints, velocity, acceleration = problem
    n = waypoints.shape[1]
    path = JointPath(waypoints)
    limits = Limits.create(n, velocity=velocity, acceleration=acceleration)
    result = time_optimal(path, limits)
    trajectory = result.trajectory

    report = verify.check(trajectory, limits)
    assert report.feasible, report.max_ratio
    assert set(report.max_ratio) == {"velocity", "acceleration", "position_jump", "velocity_jump"}
    assert report.max_ratio["position_jump"] < 1e-3 and report.max_ratio["velocity_jump"] < 1e-3
    assert all(r <= 1.001 for r in report.max_ratio.values()), report.max_ratio
    assert max(report.max_ratio.values()) >= 0.99, report.max_ratio  # some limit is active

    times = trajectory.waypoint_times()
    assert times.shape == (waypoints.shape[0],)
    assert times[0] == 0.0
    assert times[-1] == pytest.approx(trajectory.duration, rel=1e-9)
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(trajectory.evaluate(times).positions, waypoints, atol=1e-6, rtol=0)
    # Rest to rest.
    ends = trajectory.evaluate(np.array([0.0, trajectory.duration]))
    np.testing.assert_allclose(ends.velocities, 0.0, atol=1e-9)


# Counterexamples the property above finds with other seeds (about 1.7% of random problems of that
# family): the adaptive grid lets a stage straddle a spline knot, where q''' jumps, and the
# acceleration between the stage's ends overshoots by 0.17-0.5%, beyond verify.TOLERANCE.
KNOT_OVERSHOOT_CASES = [
    pytest.param(
        [[0.0, 0.0], [-1.0, 0.0], [-1.0, -0.5], [-2.0, -0.5], [-3.0, -0.5]],
        [0.25, 0.5],
        [1.0, 0.5],
        id="2-joints-corners",
    ),
    pytest.param([[0.0], [-0.5], [-1.0], [-1.5], [-1.75], [-1.25]], [1.0], [0.5], id="1-joint-reversal"),
]


@pytest.mark.parametrize("waypoints, velocity, acceleration", KNOT_OVERSHOOT_CASES)
def test_adaptive_solution_verifies_across_spline_knots(waypoints, velocity, acceleration):
    waypoints = np.asarray(waypoints, float)
    limits = Limits.create(waypoints.shape[1], velocity=velocity, acceleration=acceleration)
    result = time_optimal(JointPath(waypoints), limits)
    report = verify.check(result.trajectory, limits)
    assert report.feasible, report.max_ratio


@pytest.mark.parametrize("waypoints, velocity, acceleration", KNOT_OVERSHOOT_CASES)
def test_grid_containing_the_knots_verifies(waypoints, velocity, acceleration):
    """The same problems on a uniform grid to which the knots are added are within the limits."""
    waypoints = np.asarray(waypoints, float)
    path = JointPath(waypoints)
    limits = Limits.create(waypoints.shape[1], velocity=velocity, acceleration=acceleration)
    grid = np.union1d(np.linspace(*path.interval, 1001), path.knots)
    grid = grid[np.concatenate(([True], np.diff(grid) > 1e-9 * path.length))]
    grid[-1] = path.interval[1]
    result = time_optimal(path, limits, gridpoints=grid)
    report = verify.check(result.trajectory, limits)
    assert report.max_ratio["acceleration"] <= 1 + REPAIR_TOLERANCE, report.max_ratio
    assert report.feasible, report.max_ratio


# -- gridpoints -----------------------------------------------------------------------------------

GRID_PATH = [[0.0, 1.0], [0.5, 0.2], [1.0, 1.0], [1.4, 0.6]]
GRID_LIMITS = dict(velocity=1.0, acceleration=2.0)


def contains(grid: np.ndarray, points: np.ndarray) -> bool:
    """Every one of ``points`` is in ``grid`` (to rounding)."""
    k = np.clip(np.searchsorted(grid, points), 1, grid.size - 1)
    return bool(np.all(np.minimum(np.abs(grid[k] - points), np.abs(grid[k - 1] - points)) <= 1e-12))


@pytest.mark.parametrize("n", [3, 7, 50, 401])
def test_gridpoints_as_a_number_is_a_minimum(n):
    """The caller's uniform grid is kept, and split where a stage breaks a limit inside (as the
    automatic grid is): the answer passes the dense check and its size is the final grid's."""
    path = JointPath(GRID_PATH)
    limits = Limits.create(2, **GRID_LIMITS)
    result = time_optimal(path, limits, gridpoints=n)
    assert result.grid_size >= n and result.grid_size == result.iterations[-1][0]
    assert contains(result.trajectory.timing.s, np.linspace(*path.interval, n))
    assert verify.check(result.trajectory, limits).feasible
    if n >= 401:  # fine enough already: only the stages around switches between limits are split
        assert result.grid_size <= 1.5 * n


def test_gridpoints_as_positions_are_a_minimum():
    path = JointPath(GRID_PATH, knots=[1.0, 2.0, 4.0, 5.0])
    s = 1.0 + 4.0 * np.linspace(0.0, 1.0, 41) ** 1.5  # non-uniform, from 1 to 5
    limits = Limits.create(2, **GRID_LIMITS)
    result = time_optimal(path, limits, gridpoints=s)
    assert result.grid_size >= s.size and contains(result.trajectory.timing.s, s)
    assert verify.check(result.trajectory, limits).feasible
    # A finer uniform grid can only be as fast or faster (first-order convergence from above).
    fine = time_optimal(path, Limits.create(2, **GRID_LIMITS), gridpoints=2001)
    assert fine.trajectory.duration <= result.trajectory.duration * (1 + 1e-9)


@pytest.mark.parametrize(
    "gridpoints",
    [
        pytest.param(lambda L: np.linspace(0.01, L, 33), id="not-at-start"),
        pytest.param(lambda L: np.linspace(-0.5, L, 33), id="before-start"),
        pytest.param(lambda L: np.linspace(0.0, 0.9 * L, 33), id="not-at-end"),
        pytest.param(lambda L: np.array([0.0, 0.6 * L, 0.3 * L, L]), id="not-increasing"),
        pytest.param(lambda L: np.array([0.0]), id="single-point"),
        pytest.param(lambda L: 1, id="number-below-2"),
    ],
)
def test_invalid_gridpoints(gridpoints):
    path = JointPath(GRID_PATH)
    with pytest.raises(InvalidInput) as err:
        time_optimal(path, Limits.create(2, **GRID_LIMITS), gridpoints=gridpoints(path.length))
    assert err.value.field == ("gridpoints",)


def test_one_stage_grid_from_rest_to_rest_is_invalid():
    """One stage with zero speed at both ends cannot move: a domain error, not a bare ValueError.
    (On a path with knots inside, the caller's grid gets them, and two points are enough.)"""
    with pytest.raises(InvalidInput) as err:
        time_optimal(JointPath([GRID_PATH[0], GRID_PATH[-1]]), Limits.create(2, **GRID_LIMITS), gridpoints=2)
    assert err.value.field == ("gridpoints",)
    result = time_optimal(JointPath(GRID_PATH), Limits.create(2, **GRID_LIMITS), gridpoints=2)
    assert verify.check(result.trajectory, Limits.create(2, **GRID_LIMITS)).feasible


def test_one_stage_grid_with_a_start_speed_moves():
    """With a start speed one stage is enough. The trapezoidal scheme holds |u| <= a at both ends
    with x_1 = x_0 + D (u_0 + u_1): the greedy u_0 = 0, u_1 = -1, and s_ddot = -s on the stage, so
    s = sin t, which reaches D = 1 at rest at t = pi / 2 (braking uniformly would take 2; the
    optimum, cruising then braking at a, 1.5)."""
    v, a, D = 1.0, 1.0, 1.0
    path = JointPath([[0.0], [D]])
    limits = Limits.create(1, velocity=v, acceleration=a)
    result = time_optimal(path, limits, start_path_velocity=v, gridpoints=2)
    assert result.grid_size == 2
    assert result.trajectory.duration == pytest.approx(np.pi / 2, rel=1e-7)  # TINY safeguards
    assert verify.check(result.trajectory, limits).feasible


# -- the lean reachability pass against toppra's own ----------------------------------------------
@pytest.mark.parametrize("name, x_start, x_end", [("panda", 0.0, 0.0), ("ur5", 0.0, 0.0), ("kinova", 0.01, 0.0)])
def test_reachability_pass_reproduces_toppra(name, x_start, x_end):
    """core.topp.reachability_pass must give toppra's answer: same K and x on the same constraints."""
    import toppra.algorithm

    from core import topp
    from core.robots import load_builtin

    robot = load_builtin(name)
    rng = np.random.default_rng(5)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -3.0)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, 3.0)
    waypoints = [lo + (hi - lo) * rng.uniform(0.35, 0.65, robot.dof)]
    for _ in range(3):
        waypoints.append(np.clip(waypoints[-1] + rng.uniform(-0.4, 0.4, robot.dof), lo + 0.05, hi - 0.05))
    path = JointPath(np.array(waypoints))
    limits = Limits.create(
        robot.dof, velocity=robot.velocity_limit, acceleration=4.0, torque=robot.effort_limit * 0.8
    )
    data = topp.GridData(path, limits, robot, robot.joint_names)
    sigma = np.linspace(0.0, 1.0, 401)
    data.at(sigma)
    reference = toppra.algorithm.TOPPRA(
        topp.path_constraints(data), topp.UnitPath(path.dof, data.R), gridpoints=data.R * sigma, solver_wrapper="seidel"
    )
    _sdd, sd, _v, K_ref = reference.compute_parameterization(np.sqrt(x_start), np.sqrt(x_end), return_data=True)
    fresh = toppra.algorithm.TOPPRA(
        topp.path_constraints(data), topp.UnitPath(path.dof, data.R), gridpoints=data.R * sigma, solver_wrapper="seidel"
    )
    x, K = topp.reachability_pass(fresh.solver_wrapper, x_start, x_end)
    np.testing.assert_allclose(K, K_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(x, np.asarray(sd) ** 2, rtol=1e-12, atol=1e-14)
    # The compiled passes solve each stage's LP exactly where toppra's seidel LP has its own
    # rounding: the same answer to 1e-7 relative (measured: 4e-8 to 9e-8 on Panda, UR5, UR10 and
    # Kinova paths of 50-3000 stages), far below the 5e-4 the grid aims at.
    if stagewise.available():
        R = data.R
        x_c, K_c = stagewise.compiled_pass(data, sigma, x_start / R**2, x_end / R**2)
        np.testing.assert_allclose(K_c * R**2, K_ref, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(x_c * R**2, np.asarray(sd) ** 2, rtol=1e-6, atol=1e-9)


def test_the_compiled_passes_are_built_where_there_is_a_c_compiler():
    """The README's test command builds them in the source tree the tests import; where a compiler
    is installed and they did not load, every other test would silently run toppra's fallback."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the compiled passes cannot be built here; toppra's fallback is tested")
    assert stagewise.available(), "a C compiler is installed but core/topp/_stagewise.c is not built: run " \
        "`pip install --no-deps -e .` (the README's test command does)"


def test_a_compiled_pass_that_does_not_load_falls_back_to_toppra(tmp_path):
    """A built file that the loader refuses (built for another platform, truncated) must leave the
    passes to toppra's wrapper, as a missing one does, not fail every solve: a copy of core whose
    kernel is not a shared library still answers, and says the compiled passes are not there."""
    shutil.copytree(pathlib.Path(core.__file__).parent, tmp_path / "core",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    (tmp_path / "core" / "topp" / f"_stagewise{suffix}").write_bytes(b"not a shared library")
    script = ("from core.topp import stagewise, time_optimal; from core.paths import JointPath; "
              "from core.limits import Limits; "
              "r = time_optimal(JointPath([[0.0], [1.0]]), Limits.create(1, velocity=1.0, acceleration=1.0)); "
              "print(stagewise.available(), round(r.trajectory.duration, 3))")
    run = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(tmp_path)}, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["False", "2.0"]


@pytest.mark.skipif(not stagewise.available(), reason="the compiled passes are not built (no C compiler at install)")
@pytest.mark.parametrize("name, seed", [("kinova", 5), ("panda", 7), ("ur5", 6)])
def test_compiled_passes_fail_where_toppra_fails_and_agree_elsewhere(name, seed):
    """On tight torque limits some random paths have no solution: the compiled passes must fail on
    the same problems (an answer where toppra has none would skip core.topp.diagnose), and agree
    with toppra's passes on the others, on coarse and fine grids."""
    robot = load_builtin(name)
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -3.0)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, 3.0)
    waypoints = [lo + (hi - lo) * rng.uniform(0.35, 0.65, robot.dof)]
    for _ in range(5):
        waypoints.append(np.clip(waypoints[-1] + rng.uniform(-0.4, 0.4, robot.dof), lo + 0.05, hi - 0.05))
    limits = Limits.create(robot.dof, velocity=robot.velocity_limit, acceleration=4.0, torque=robot.effort_limit * 0.5)
    data = GridData(JointPath(np.array(waypoints)), limits, robot, robot.joint_names)
    for n in (51, 401, 3001):
        sigma = np.linspace(0.0, 1.0, n)
        x_ref, K_ref = solve_on_grid(data, sigma, 0.0, 0.0, compiled=False)
        x, K = solve_on_grid(data, sigma, 0.0, 0.0)
        assert (x is None) == (x_ref is None)
        if x is not None:
            np.testing.assert_allclose(x, x_ref, rtol=1e-6, atol=1e-12)
            np.testing.assert_allclose(K, K_ref, rtol=1e-6, atol=1e-12)


@pytest.mark.skipif(not stagewise.available(), reason="the compiled passes are not built (no C compiler at install)")
@pytest.mark.parametrize("limited", ["acceleration and torque", "acceleration", "torque, some joints unlimited"])
def test_compiled_node_rows_are_numpys_bit_for_bit(limited):
    """The trapezoidal scheme's rows written by the kernel (stagewise.fill_node_rows) are
    constraints.fill_node_rows' to the last bit, with the neighbours' rows added where a point's
    rows hardly bound u (a one-joint reversal's middle point)."""
    from core.topp.constraints import node_rows

    robot = load_builtin("panda")
    torque = robot.effort_limit * 0.5
    if limited.startswith("torque"):
        torque = np.where(np.arange(robot.dof) % 3 == 0, np.inf, torque)
    limits = Limits(velocity=robot.velocity_limit, torque=None if limited == "acceleration" else torque,
                    acceleration=None if limited.startswith("torque") else np.full(robot.dof, 4.0))
    q0 = 0.5 * (robot.position_lower + robot.position_upper)
    reversal = np.array([q0, q0 + 0.3 * np.eye(robot.dof)[1], q0])  # joint 1 out and back
    for waypoints in (panda_problem(3)[0].waypoints, reversal):
        data = GridData(JointPath(waypoints), limits, robot, robot.joint_names)
        for n in (2, 9, 1001):
            data.at(np.linspace(0.0, 1.0, n))
            numpy_rows, compiled_rows = node_rows(data), node_rows(data, stagewise.fill_node_rows)
            for ours, theirs in zip(numpy_rows, compiled_rows, strict=True):
                assert ours.shape == theirs.shape and np.array_equal(ours, theirs)
        if waypoints is reversal:  # its middle point has its neighbours' rows too
            live = sum(int(np.isfinite(v).sum()) for v in (limits.acceleration, limits.torque) if v is not None)
            assert numpy_rows[0].shape[1] == 3 * (2 * live + 2)


# -- review findings: speeds inside stages, pilots on dense knots, estimates -----------------------
def test_velocity_holds_inside_stages_at_a_turning_point():
    """Joint 1 turns around at the middle waypoint: v / |q'| is unbounded there, so bounding the
    speed at grid points alone let it reach 2.3x the limit between them."""
    path = JointPath([[0.0], [1.0], [0.0]])
    limits = Limits.create(1, velocity=1.0)
    result = time_optimal(path, limits)
    report = verify.check(result.trajectory, limits, per_piece=50)
    assert report.max_ratio["velocity"] <= 1.0 + 1e-3
    # 1 rad out and back at 1 rad/s, the reversal instantaneous without an acceleration limit.
    assert result.trajectory.duration == pytest.approx(2.0, rel=5e-4)
    assert result.trajectory.duration >= 2.0


def test_pilot_grids_subdivide_every_knot_interval():
    from core import topp

    knots = np.concatenate(([0.0], np.sort(np.random.default_rng(1).uniform(0, 1, 500)), [1.0]))
    coarse = topp.pilot_grid(knots, 100)
    fine = topp.bisect(coarse)
    assert np.isin(knots, coarse).all()
    assert np.histogram(coarse, bins=knots)[0].min() >= 1  # at least one stage per interval
    assert fine.size - 1 == 2 * (coarse.size - 1) and np.isin(coarse, fine).all()


C = 1e-3  # the error constant of the made-up sequences below


@pytest.mark.parametrize(
    "durations, expected, order",
    [
        ([1 + 2 * C, 1 + C], C / (1 + C), 1.0),  # two solves: first order, the larger estimate
        ([1 + 8 * C, 1 + 4 * C, 1 + 2 * C, 1 + C], C / (1 + C), 1.0),  # e ~ C / N
        ([1 + 64 * C, 1 + 16 * C, 1 + 4 * C, 1 + C], C / (1 + C), 2.0),  # e ~ C / N^2
        ([1 + 512 * C, 1 + 64 * C, 1 + 8 * C, 1 + C], 7 * C / 3 / (1 + C), 2.0),  # order 3 is used as 2
        # slower than order 0.5 (drops 12, 10, 9): estimated as if it were 0.5
        ([1 + 31 * C, 1 + 19 * C, 1 + 9 * C, 1.0], 9 * C / (2**0.5 - 1), 0.5),
    ],
)
def test_refinement_error_estimate(durations, expected, order):
    from core import topp

    error, used = topp.refinement_error(durations)
    assert error == pytest.approx(expected) and used == pytest.approx(order)


@pytest.mark.parametrize("durations", [
    [1 + 64 * C, 1 + 16 * C, 1 + 12 * C, 1 + C],  # a drop grows (an unresolved ramp): not converging yet
    [1 + 4 * C, 1 + 5 * C, 1 + 2 * C, 1 + C],  # a drop changes sign
    [1.0, 1.001],  # the finer is slower
    [1.0, 1.0000001],  # two solves that agree are not enough
])
def test_refinement_error_gives_no_estimate_where_the_drops_say_nothing(durations):
    from core import topp

    assert np.isnan(topp.refinement_error(durations, accept=1e-5)[0])


def test_solves_that_agree_to_rounding_are_converged():
    """Three solves whose drops are both within AGREE x accept, one of them slower: converged, at the
    larger of the two changes."""
    from core import topp

    error, _ = topp.refinement_error([1.0000001, 1.0, 1.0000001], accept=1e-5)
    assert error == pytest.approx(1e-7, rel=1e-3)


def test_dense_waypoints_are_verified_and_reported_honestly():
    """200 waypoints a few mrad apart: the default result must pass the dense check; if the stage
    budget stops it short of the tolerance it says so rather than claiming convergence."""
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 6.0, 200)
    waypoints = 0.3 * np.column_stack((np.sin(s), np.cos(1.3 * s))) + rng.normal(scale=0.002, size=(200, 2))
    limits = Limits.create(2, velocity=2.0, acceleration=5.0)
    result = time_optimal(JointPath(waypoints), limits)
    report = verify.check(result.trajectory, limits)
    assert report.feasible, report.max_ratio
    assert result.converged == (result.estimated_excess <= 5e-4)


def test_a_path_of_a_few_milliradians_is_solved():
    """The README's Panda path shrunk 1000x: sigma-normalised coefficients of ~1e-3 used to be
    misread as infeasible by toppra's fixed thresholds; the solver now works in chord length.
    Rest-to-rest under acceleration limits the time scales as sqrt(size)."""
    from core.robots import load_builtin

    panda = load_builtin("panda")
    base = np.array(
        [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]]
    )
    limits = Limits.for_robot(panda, 7, panda.joint_names, acceleration=5.0)
    durations = []
    for scale in (1.0, 1e-3):
        result = time_optimal(JointPath(base[0] + (base - base[0]) * scale), limits, panda)
        assert verify.check(result.trajectory, limits, panda).feasible
        durations.append(result.trajectory.duration)
    # Velocity limits do not bind on the small path; on the large one they may: at most sqrt.
    assert durations[1] == pytest.approx(durations[0] * np.sqrt(1e-3), rel=0.35)
    assert durations[1] >= durations[0] * np.sqrt(1e-3) * (1 - 1e-3)


def test_the_check_samples_around_spline_knots_inside_a_users_coarse_stage():
    """A caller's coarse grid need not contain the knots, where q''' jumps and joint acceleration
    kinks; the check splits stages there, so what it reports matches a far denser sampling."""
    waypoints = [[0.0918, -0.5026, 0.6441], [-0.3430, -0.3371, -0.3668], [0.7841, -0.6241, -0.8711],
                 [0.7582, 0.1070, 0.7653], [-0.3595, -0.6661, -0.1570], [-0.2910, -0.7277, 0.8517]]
    path = JointPath(waypoints, [0, 0.14486, 1.04732, 1.19639, 1.92888, 2.59191], "natural")
    limits = Limits.create(3, velocity=[1.7042, 0.5742, 1.1876], acceleration=[0.8805, 0.7235, 0.5011])
    # The solve on that grid as it is (time_optimal would split the stages the check fails).
    sigma = np.linspace(0.0, 1.0, 4)
    x = solve_on_grid(GridData(path, limits, None, ("a", "b", "c")), sigma, 0.0, 0.0)[0]
    trajectory = PathTrajectory(path, PathTiming(path.interval[0] + path.length * sigma, x * path.length**2))
    report = verify.check(trajectory, limits)
    dense = verify.check(trajectory, limits, per_piece=400)
    assert report.max_ratio["acceleration"] == pytest.approx(dense.max_ratio["acceleration"], rel=2e-3)
    assert not report.feasible
    assert verify.check(time_optimal(path, limits, gridpoints=4).trajectory, limits).feasible


def test_a_callers_grid_on_a_torque_limited_planner_path_is_repaired():
    """A UR10 planner path (40 waypoints, model effort limits) on a caller's uniform grid: its
    stages over a knot broke the torque limit there by 0.1-0.7% and every such request was refused;
    the grid is now split where a stage breaks a limit inside, the knots included."""
    robot = load_builtin("ur10")
    waypoints = polyline(40, np.maximum(robot.position_lower, -3.0), np.minimum(robot.position_upper, 3.0), seed=0)
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, torque="model")
    path = JointPath(waypoints)
    result = time_optimal(path, limits, robot, gridpoints=4001)
    assert result.grid_size > 4001 and contains(result.trajectory.timing.s, np.linspace(*path.interval, 4001))
    report = verify.check(result.trajectory, limits, robot)
    assert report.feasible, report.max_ratio
    assert report.max_ratio["torque"] > 0.999  # torque binds: the case is the one meant


def test_the_speed_cap_is_not_called_convergence():
    """With no binding limit the internal speed cap sets the duration: not a converged optimum."""
    result = time_optimal(JointPath([[0.0, 0.0], [1.0, 1.0], [0.0, 2.0]]), Limits.create(2, acceleration=1e12))
    assert result.converged is False


# -- paths with corners: a stop at each -----------------------------------------------------------


def _ell(scale: float = 1.0) -> JointPath:
    """Joint 0 moves 1 on s in [0, 1], then joint 1 moves ``scale`` on s in [1, 2]: q' jumps from
    (1, 0) to (0, scale) at the corner s = 1."""
    return JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, scale]], [0.0, 1.0, 2.0], corners=[1])


def test_a_corner_path_is_c0_with_each_runs_own_spline():
    from scipy.interpolate import CubicSpline

    q = np.array([[0.0, 0.0], [0.4, 0.1], [1.0, 0.0], [1.2, 0.7], [0.9, 1.0], [1.1, 1.6]])
    s = np.array([0.0, 0.5, 1.0, 1.6, 2.1, 3.0])
    path = JointPath(q, s, corners=[2])
    left, right = CubicSpline(s[:3], q[:3]), CubicSpline(s[2:], q[2:])  # the references
    x_left, x_right = np.linspace(0.0, 1.0, 101)[:-1], np.linspace(1.0, 3.0, 201)
    for order in range(4):
        np.testing.assert_allclose(path(x_left, order), left(x_left, order), atol=1e-12)
        np.testing.assert_allclose(path(x_right, order), right(x_right, order), atol=1e-12)
    np.testing.assert_allclose(path(np.nextafter(1.0, 0.0)), path(1.0), atol=1e-12)  # C0 ...
    assert np.abs(left(1.0, 1) - right(1.0, 1)).max() > 0.1  # ... and not C1
    assert path.corner_knots.tolist() == [1.0] and [r.interval for r in path.runs()] == [(0.0, 1.0), (1.0, 3.0)]
    b = path.bspline()  # triple knot at the corner: the same curve
    x = np.linspace(0.0, 3.0, 3001)
    np.testing.assert_allclose(b(x), path(x), atol=1e-10)
    np.testing.assert_allclose(b.derivative(1)(x[x != 1.0]), path(x[x != 1.0], 1), atol=1e-8)
    with pytest.raises(InvalidInput):
        JointPath(q, s, corners=[0])


@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_corner_path_stops_at_the_corner_in_the_closed_form_time(scale):
    # Two straight legs from rest to rest, one joint each: 2 sqrt(1 / a) + 2 sqrt(scale / a).
    # With scale 3 the second leg's q' is 3 times the first's: a sample exactly at the corner reads
    # the second leg (its q' and its path acceleration), one before it the first leg.
    a, v = 2.0, 10.0
    limits = Limits(velocity=np.array([v, v]), acceleration=np.array([a, a]))
    path = _ell(scale)
    result = time_optimal(path, limits)
    traj = result.trajectory
    reference = rest_to_rest_time(1.0, v, a) + rest_to_rest_time(scale, v, a)
    assert traj.duration >= reference * (1 - 1e-9)
    assert rel(traj.duration, reference) < 2 * DEFAULT_TOLERANCE
    assert 1.0 in traj.timing.s and traj.timing.x[traj.timing.s == 1.0][0] == 0.0
    # Just before the corner the first leg's q' (1) applies, at it the second's (scale): both in limits.
    t_corner = traj.timing.t[int(np.flatnonzero(traj.timing.s == 1.0)[0])]
    around = traj.evaluate(np.array([np.nextafter(t_corner, 0.0), t_corner]))
    assert np.all(np.abs(around.accelerations) <= a * (1 + 1e-6))
    report = verify.check(traj, limits)
    assert report.feasible, report.max_ratio
    assert report.max_ratio["acceleration"] == pytest.approx(1.0, abs=1e-3)
    # the motion does not stop elsewhere: the path speed is positive between the ends and the corner
    inner = (traj.timing.s > 0) & (traj.timing.s < 2) & (traj.timing.s != 1.0)
    assert traj.timing.x[inner].min() > 0


def test_corner_path_without_the_stop_would_jump_and_the_smooth_path_does_not_stop():
    limits = Limits(velocity=np.array([10.0, 10.0]), acceleration=np.array([2.0, 2.0]))
    smooth = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [0.0, 1.0, 2.0])
    traj = time_optimal(smooth, limits).trajectory
    assert traj.timing.x[np.argmin(np.abs(traj.timing.s - 1.0))] > 0.01  # a C2 path rounds the corner


def test_corner_path_with_a_user_grid_gets_the_corner_and_the_boundary_speeds():
    limits = Limits(velocity=np.array([1.0, 1.0]), acceleration=np.array([2.0, 2.0]))
    result = time_optimal(_ell(), limits, gridpoints=40, start_path_velocity=0.5, end_path_velocity=0.25)
    timing = result.trajectory.timing
    assert 1.0 in timing.s and timing.x[timing.s == 1.0][0] == 0.0
    assert timing.s_dot[0] == pytest.approx(0.5) and timing.s_dot[-1] == pytest.approx(0.25)
    assert np.isnan(result.estimated_excess)
    assert verify.check(result.trajectory, limits).feasible


def test_corner_path_with_torque_limits_holds_both_sides_of_the_corner():
    # Panda, a joint-space L whose second leg moves the heavy shoulder joint: torque limited.
    robot = load_builtin("panda")
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785])
    q1, q2 = q0.copy(), q0.copy()
    q1[0] += 0.5
    q2[0] += 0.5
    q2[1] += 0.6
    path = JointPath(np.array([q0, q1, q2]), [0.0, 0.5, 0.8], corners=[1])
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=50.0, torque="model")
    limits = Limits(**{**limits.__dict__, "torque": 0.6 * limits.torque})
    traj = time_optimal(path, limits, robot).trajectory
    report = verify.check(traj, limits, robot)
    assert report.feasible, report.max_ratio
    assert report.max_ratio["torque"] > 0.999
    assert traj.timing.x[traj.timing.s == 0.5][0] == 0.0


def test_corner_path_with_a_tiny_user_grid_still_stops_and_moves():
    limits = Limits(velocity=np.array([10.0, 10.0]), acceleration=np.array([2.0, 2.0]))
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]], [0.0, 1.0, 2.0, 3.0], corners=[1, 2])
    timing = time_optimal(path, limits, gridpoints=3).trajectory.timing  # 3 points for 3 runs
    assert {1.0, 2.0} <= set(timing.s.tolist()) and (timing.x[1:-1] > 0).sum() == 3  # one inside each run
    assert timing.x[np.isin(timing.s, [1.0, 2.0])].tolist() == [0.0, 0.0]


def test_a_corner_where_gravity_cannot_be_held_is_named_as_the_corner(pendulum):
    # The pendulum swings up to horizontal (q = 0, the largest gravity load m g l) and back: a
    # corner (q' turns from +1 to -1). With a torque limit of 0.8 m g l it can start and end at rest
    # (loads 0.54 and 0.36 m g l) but not stop at the corner.
    path = JointPath([[-1.0], [0.0], [-1.2]], corners=[1])
    limits = Limits(velocity=np.array([5.0]), torque=np.array([0.8 * pendulum.mgl]))
    with pytest.raises(Infeasible) as err:
        time_optimal(path, limits, pendulum.robot)
    assert err.value.details["corner_s"] == pytest.approx(1.0)
    assert "corner" in str(err.value) and err.value.field == ("limits", "torque")


# -- blended paths: a planner's polyline without the stops ----------------------------------------


@pytest.mark.parametrize("seed", [0, 1])
def test_a_blended_planner_path_is_feasible_and_faster_than_stopping_at_every_corner(seed):
    """The same 40-waypoint planner polyline, blended (within 0.01 rad of it) and linear (a stop at
    every corner), at 2 rad/s and 5 rad/s^2: both pass the dense check, blended is faster (measured:
    by 8-10%: 1.577 s against 1.757 s, 1.619 s against 1.768 s), and it passes the waypoints in
    order at its points nearest them."""
    panda = load_builtin("panda")
    waypoints = polyline(40, panda.position_lower, panda.position_upper, seed=seed)
    limits = Limits.create(7, velocity=2.0, acceleration=5.0)
    blended = JointPath(waypoints, interpolation="blended", path_tolerance=0.01)
    linear = JointPath(waypoints, interpolation="linear")
    assert linear.corners.size >= 3 and blended.corners.size == 0
    fast = time_optimal(blended, limits).trajectory
    stopping = time_optimal(linear, limits).trajectory
    for trajectory in (fast, stopping):
        report = verify.check(trajectory, limits)
        assert report.feasible, report.max_ratio
    assert fast.duration < 0.97 * stopping.duration, (fast.duration, stopping.duration)

    times = fast.waypoint_times()
    assert times[0] == 0.0 and times[-1] == pytest.approx(fast.duration, rel=1e-12) and np.all(np.diff(times) > 0)
    np.testing.assert_allclose(fast.evaluate(times).positions, blended(blended.waypoint_s), atol=1e-6, rtol=0)
    assert np.isin(fast.break_times(), fast.breakpoints()).all()
    samples = fast.evaluate(np.linspace(0.0, fast.duration, 4001))
    assert blended.deviation_from_polyline(samples.positions).distance <= 0.01 * (1 + 1e-9)


# -- the maximum velocity curve (TimeOptimalResult.s_dot_max) ---------------------------------------


def test_max_velocity_curve_of_a_line_with_only_a_velocity_limit_is_that_limit():
    # one joint, chord-length knots: |q'| = 1, so the path speed bound is the joint's v
    v = 0.7
    result = time_optimal(JointPath([[0.0], [1.0]]), Limits.create(1, velocity=v), max_velocity_curve=True)
    timing = result.trajectory.timing
    assert result.s_dot_max.shape == timing.s.shape
    np.testing.assert_allclose(result.s_dot_max, v, rtol=1e-12)
    assert np.all(timing.s_dot <= result.s_dot_max * (1 + 1e-9))


def _admits_some_acceleration(data: GridData, i: int, x: float) -> bool:
    """Whether grid point i of ``data`` admits some path acceleration u at squared speed x (sigma
    units): the velocity bound, and the intersection of the u-intervals of every row."""
    if x > data.velocity_bound()[i]:
        return False
    lim, rows = data.limits, []
    if lim.acceleration is not None:
        rows += zip(data.dq[i], data.ddq[i], np.zeros(data.dq.shape[1]), lim.acceleration, strict=True)
    if lim.torque is not None:
        rows += zip(*(d[i] for d in data.dyn), lim.torque, strict=True)
    lo, hi = -np.inf, np.inf
    for a, b, c, bound in rows:
        if a == 0:
            if abs(b * x + c) > bound:
                return False
            continue
        ends = sorted(((-bound - c - b * x) / a, (bound - c - b * x) / a))
        lo, hi = max(lo, ends[0]), min(hi, ends[1])
    return lo <= hi


def test_max_velocity_curve_is_the_largest_admissible_speed_and_bounds_the_solution():
    robot = load_builtin("panda")
    path = JointPath([[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4],
                      [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]])
    limits = Limits.for_robot(robot, 7, robot.joint_names, velocity=None, acceleration=5.0, jerk=None,
                              torque="model")
    result = time_optimal(path, limits, robot, max_velocity_curve=True)
    timing = result.trajectory.timing
    assert np.all(timing.s_dot <= result.s_dot_max * (1 + 1e-9))
    data = GridData(path, limits, robot, robot.joint_names)
    sigma = (timing.s - path.interval[0]) / path.length
    data.at(sigma)
    x_max = (result.s_dot_max / path.length) ** 2
    for i in range(0, sigma.size, 13):
        assert _admits_some_acceleration(data, i, x_max[i] * (1 - 1e-9)), i
        assert not _admits_some_acceleration(data, i, x_max[i] * (1 + 1e-6)), i


def test_max_velocity_curve_is_zero_at_a_corner():
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], interpolation="linear")
    # TOPP-RA's grid solve of the runs (a linear path's default is its closed form: core.topp.straight)
    result = time_optimal(path, Limits.create(2, velocity=1.0, acceleration=2.0), max_velocity_curve=True,
                          closed_form=False)
    s = result.trajectory.timing.s
    corner = np.flatnonzero(s == path.corner_knots[0])  # set exactly (core.topp.runs)
    assert corner.size == 1 and result.s_dot_max[corner[0]] == 0.0
    assert result.s_dot_max.max() == pytest.approx(1.0)


def test_a_line_converges_on_the_pilots_with_an_estimate_that_bounds_its_excess():
    """Bang-bang on a line, T* = 2 sqrt(D / a): the trapezoidal scheme's linear u across the switch
    stage costs O(h^2), and toppra-style safeguards (TINY per stage) a little; the pilots already
    converge, and the estimate is no smaller than the true excess."""
    result = time_optimal(JointPath([[0.0], [1.0]]), Limits.create(1, acceleration=1.0))
    excess = rel(result.trajectory.duration, 2.0)
    assert result.converged and 0 <= excess <= result.estimated_excess <= DEFAULT_TOLERANCE
    assert result.grid_size <= 401


@pytest.mark.parametrize("gridpoints", [4, 20])
def test_a_coarse_caller_grid_on_a_planner_path_is_repaired_until_dense_feasible(gridpoints):
    """A caller's grid is a minimum: 4 or 20 points on a 50-waypoint Panda planner path with the
    model's limits are split until the dense check passes (4 was refused after 6 repair rounds; on
    20 the acceleration peaked at 0.9 of a stage, 0.14% over, between the repair check's quarters)."""
    panda = load_builtin("panda")
    waypoints = polyline(50, panda.position_lower, panda.position_upper, seed=0)
    limits = Limits.for_robot(panda, 7, panda.joint_names)
    result = time_optimal(JointPath(waypoints), limits, panda, gridpoints=gridpoints)
    assert result.grid_size > gridpoints
    assert verify.check(result.trajectory, limits, panda).feasible
    automatic = time_optimal(JointPath(waypoints), limits, panda).trajectory.duration
    assert automatic <= result.trajectory.duration <= 1.1 * automatic


@pytest.mark.parametrize("gridpoints", [30, 60])
def test_a_callers_grid_on_a_blended_path_gets_the_knots_where_the_third_derivative_steps(gridpoints):
    """A blend's third derivative steps at its knot (3e4 on this path; q'' is continuous): on a
    caller's uniform grid a stage across that knot peaked 1.3% over the acceleration limit between
    the repair check's points (30 points on a blended 25-waypoint planner path answered 422 after
    401 points of repair). The caller's grid gets the knots, as the automatic grid has them, and is
    dense-feasible."""
    from core.waypoints import planner_path

    panda = load_builtin("panda")
    waypoints = polyline(25, panda.position_lower, panda.position_upper, seed=4)
    path = planner_path(waypoints, None, "blended", None, panda.joint_names).path
    limits = Limits.create(7, velocity=panda.velocity_limit, acceleration=3.0)
    result = time_optimal(path, limits, gridpoints=gridpoints)
    s = result.trajectory.timing.s
    nearest = np.abs(path.breaks[:, None] - s[None, :]).min(axis=1)
    assert np.all(nearest <= 1e-12 * path.length)
    assert verify.check(result.trajectory, limits).feasible


def test_a_blended_path_whose_finer_grids_are_slower_is_repaired_early_and_converges():
    """On this blended 25-waypoint planner path the unrepaired solves get slower as the grid is
    bisected (the coarse ones break the limits inside their stages), so their drops have no order
    to read, and the bisections ran to 15,233 stages; trying the repair once two solves agree
    answers on 4777 points (the first tries' coarser grids were faster by more than the estimate
    accepts), within 1e-4 of the Interpolation scheme's T* on grids through the knots (measured
    -6e-5: the repair leaves up to 5e-4 of a limit inside stages, which buys a little)."""
    from core.topp.grid import pilot_grid
    from core.waypoints import planner_path

    panda = load_builtin("panda")
    path = planner_path(polyline(25, panda.position_lower, panda.position_upper, seed=7), None, "blended", None,
                        panda.joint_names).path
    limits = Limits.create(7, velocity=panda.velocity_limit, acceleration=3.0)
    result = time_optimal(path, limits)
    assert result.converged and result.grid_size < 6000
    assert verify.check(result.trajectory, limits).feasible
    data = GridData(path, limits, None, panda.joint_names)
    knots = (path.breaks - path.breaks[0]) / path.length
    t_n, t_2n = (PathTiming(g, solve_on_grid(data, g, 0.0, 0.0)[0]).duration
                 for g in (pilot_grid(knots, n) for n in (25600, 51200)))
    assert abs(rel(result.trajectory.duration, 2 * t_2n - t_n)) <= 1e-4


@pytest.mark.parametrize("gridpoints", [6, 11, 51])
def test_a_callers_grid_point_a_rounding_away_from_a_knot_is_the_knot(gridpoints):
    """Uniform knots 0..5 and gridpoints 5 m + 1: linspace and the knots differ by an ulp, and their
    union left stages of 4e-16, where du/ds was 2e16 and the joint jerk 8e14 rad/s^3 in a 200; and
    6 points, one stage per knot interval, were 2.3% over the acceleration limit between the
    repair check's quarters (now the quadratic's miss at the stage's ends reads as over)."""
    panda = load_builtin("panda")
    path = JointPath(panda_problem(0)[0].waypoints, knots=np.arange(6.0))
    limits = Limits.create(7, velocity=panda.velocity_limit, acceleration=5.0, torque=0.8 * panda.effort_limit)
    result = time_optimal(path, limits, panda, gridpoints=gridpoints)
    timing = result.trajectory.timing
    assert np.diff(timing.s).min() > 1e-6 * path.length
    assert np.abs(timing.du_ds).max() < 1e7
    assert verify.check(result.trajectory, limits, panda).feasible


@pytest.mark.parametrize("seed", range(4))
def test_coarse_caller_grids_are_repaired_until_dense_feasible(seed):
    """2 to 5 points on 6-waypoint Panda paths with binding torque limits: stages far longer than
    any the automatic grid makes, which the repair check must read as over where they are, whatever
    their shape (the cubic through the ends and thirds missed a peak of 1.21 at 0.91 of a stage of a
    3-point grid; its miss at the middle now counts)."""
    path, limits, robot = panda_problem(seed)
    limits = _gravity_bound_limits(path, robot)
    for gridpoints in (2, 3, 4, 5):
        result = time_optimal(path, limits, robot, gridpoints=gridpoints)
        assert verify.check(result.trajectory, limits, robot).feasible, gridpoints


# -- the trapezoidal scheme's own mechanisms -------------------------------------------------------


def test_the_trapezoidal_solution_holds_the_limits_at_its_grid_points_and_its_relation():
    """On the Panda problem: the acceleration and torque limits hold at every grid point for the
    point's own (u, x) (u linear in s, so these are the values there), x_{i+1} = x_i + h (u_i + u_{i+1}),
    and the boundary speeds are exact (rest is 0, not a rounding above it)."""
    path, limits, robot = panda_problem(seed=0)
    data = GridData(path, limits, robot, robot.joint_names)
    sigma = np.linspace(0.0, 1.0, 301)
    x, u = stagewise.compiled_trapezoid(data, sigma, 0.0, 0.0)
    h = np.diff(sigma)
    u_end = np.diff(x) / h - u
    np.testing.assert_allclose(u_end[:-1], u[1:], atol=1e-9 * np.abs(u).max())  # u continuous
    assert x[0] == 0.0 and x[-1] == 0.0
    u_node = np.concatenate((u, [u_end[-1]]))
    qdd = data.dq * u_node[:, None] + data.ddq * x[:, None]
    assert np.max(np.abs(qdd) / limits.acceleration) <= 1 + 1e-7
    m, c, g = data.dyn
    tau = m * u_node[:, None] + c * x[:, None] + g
    assert np.max(np.abs(tau) / limits.torque) <= 1 + 1e-7


def test_a_one_joint_reversal_holds_its_limits():
    """q' = 0 at the turn: the points there hardly bound u and take their neighbours' rows too;
    without them the answer was 0.77% over the acceleration limit."""
    path = JointPath([[0.0], [1.0], [0.0]])
    limits = Limits.create(1, velocity=1.0, acceleration=1.0)
    report = verify.check(time_optimal(path, limits).trajectory, limits)
    assert report.feasible and report.max_ratio["acceleration"] <= 1 + REPAIR_TOLERANCE, report.max_ratio


def test_random_lines_that_say_converged_are_within_their_tolerance():
    """Bang-bang lines converge irregularly (where the switch falls between grid points varies with
    the grid): on 40 random lines and tolerances, converged means within the tolerance of the
    closed form (near the 1e-5 bound of the field the passes' safeguards and the switch's plateaus are
    as large: 3.03e-5 said converged at 3e-5). A two-solve estimate said converged at 2e-7 on a line
    1.6e-5 above its optimum."""
    rng = np.random.default_rng(3)
    for _ in range(40):
        D, v, a = 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-0.5, 0.5), 10 ** rng.uniform(-0.7, 1)
        tolerance = float(rng.choice([1e-4, 5e-4, 2e-3, 1e-2]))
        result = time_optimal(JointPath([[0.0], [D]]), Limits.create(1, velocity=v, acceleration=a),
                              tolerance=tolerance)
        excess = rel(result.trajectory.duration, rest_to_rest_time(D, v, a))
        assert not result.converged or excess <= tolerance, (D, v, a, tolerance, result.estimated_excess, excess)


def test_short_lines_stop_refining_where_finer_grids_are_only_slower():
    """On 1-100 mrad lines the passes' safeguards (x lowered by 1e-8 per stage) cost more the more
    stages there are, and finer grids are slower on every halving: refining went on to 29,697 points
    and answered 5.7% above T*, not converged (it had converged on 233). They stop where a finer
    grid would be slower, with twice the first drop as the estimate."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        D, v, a = 10 ** rng.uniform(-3, -1), 10 ** rng.uniform(-0.5, 0.5), 10 ** rng.uniform(-0.7, 1)
        result = time_optimal(JointPath([[0.0], [D]]), Limits.create(1, velocity=v, acceleration=a))
        excess = rel(result.trajectory.duration, rest_to_rest_time(D, v, a))
        assert result.grid_size < 2000 and excess <= DEFAULT_TOLERANCE, (D, v, a, excess, result.grid_size)
        assert result.converged, (D, v, a, excess, result.estimated_excess)


@pytest.mark.parametrize("tolerance", [1e-2, 2e-3, DEFAULT_TOLERANCE, 1e-4, 1e-5])
@pytest.mark.parametrize("v, a", [(1.0, 1.0), (1.0, 4.0), (1.0, None)])
def test_converged_lines_are_within_the_tolerance_of_the_closed_form(tolerance, v, a):
    """Rest to rest on a line of length 2 (with a = None a speed limit alone: T* = D / v, where the
    pilot's halved end stages hold the jump to full speed): converged means within the tolerance.
    At 1e-5, the bound of the tolerance field, the passes' safeguards (x lowered by 1e-8 per stage)
    make finer grids slower (a = 1: 3e-5 above T* on 7425 stages, 1.3e-4 on 29697), and the answer
    may say it is not converged."""
    limits = Limits.create(1, velocity=v, acceleration=a) if a is not None else Limits.create(1, velocity=v)
    result = time_optimal(JointPath([[0.0], [2.0]]), limits, tolerance=tolerance)
    t_star = rest_to_rest_time(2.0, v, a) if a is not None else 2.0 / v
    excess = rel(result.trajectory.duration, t_star)
    assert result.converged or tolerance < 1e-4
    assert excess >= 0 and (excess <= tolerance or not result.converged)
    if a is None and tolerance >= 1e-4:
        assert result.grid_size <= 300  # 3200 stages before the end halvings


@pytest.mark.parametrize("interpolation", ["cubic", "blended"])
def test_interpolated_path_dynamics_are_within_their_bound_of_rnea(interpolation):
    """``DynamicsBetween`` (the repair check's torques inside a stage, from the grid points' m, c, g)
    against RNEA of the same joint states at random points of every stage, on a uniform grid and
    on it with some stages split into 2-8 pieces (as the repair does): where its error estimate
    accepts a stage (within INTERPOLATION_ERROR of the limits), the torques are that close to RNEA;
    on 2000 stages of a 12-waypoint path the estimate is above the error everywhere and tiny (under
    1e-7 of the limits); on 60 stages it sends some stages to RNEA. The estimate is not a bound
    on coarse grids: on 48 grids of 30-2000 stages (cubic, blended, quintic; waypoint seeds
    0-3) the error reached 2.2x it, at 3e-6 of a limit in a blend; accepted stages' errors were at
    most 4.6e-6 of the limits. No stage with a knot inside it is read by value."""
    from core.dynamics import INTERPOLATION_ERROR, DynamicsBetween

    robot = load_builtin("panda")
    for seed, stages in ((1, 120), (4, 60), (4, 2000)):
        waypoints = polyline(12, robot.position_lower, robot.position_upper, seed=seed)
        path = JointPath(waypoints, interpolation=interpolation)
        limits = _gravity_bound_limits(path, robot)
        data = GridData(path, limits, robot, robot.joint_names)
        knots = (path.breaks - path.interval[0]) / path.length
        rng = np.random.default_rng(0)
        uniform = np.union1d(np.linspace(0.0, 1.0, stages + 1), knots)
        split = rng.choice(uniform.size - 1, size=uniform.size // 5, replace=False)
        pieces = [uniform[i] + np.diff(uniform)[i] * np.arange(1, p) / p
                  for i, p in zip(split, rng.integers(2, 9, split.size), strict=True)]
        for sigma in (uniform, np.union1d(uniform, np.concatenate(pieces))):
            data.at(sigma)
            index = np.arange(sigma.size - 1)
            between = DynamicsBetween(sigma, data.dyn, knots, index)
            lo, h = sigma[:-1], np.diff(sigma)
            x0 = rng.uniform(0.0, 2.0, index.size)
            u = rng.uniform(-5.0, 5.0, index.size)
            at = lo + h * rng.uniform(0.0, 1.0, index.size)
            tau = between.torques(index[between.usable], at[between.usable], x0[between.usable], u[between.usable])
            s = path.interval[0] + path.length * at[between.usable]
            dq = path(s, 1) * path.length
            qd = dq * np.sqrt(x0[between.usable])[:, None]
            qdd = dq * u[between.usable, None] + path(s, 2) * path.length**2 * x0[between.usable, None]
            exact = robot.inverse_dynamics(path(s, 0), qd, qdd)
            bound = between.error(np.abs(u), x0)[between.usable]
            ratio = (bound / limits.torque).max(axis=1)
            accepted = ratio <= INTERPOLATION_ERROR
            assert np.all(np.abs(tau - exact)[accepted] <= INTERPOLATION_ERROR * limits.torque)
            if stages == 2000:
                assert between.usable.mean() > 0.95 and ratio.max() < 1e-2 * INTERPOLATION_ERROR
                assert np.all(np.abs(tau - exact) <= bound + 1e-12 * np.abs(exact).max())
            else:
                assert not accepted.all()  # some stages are read by RNEA
            inside = (knots[None, 1:-1] > lo[:, None]) & (knots[None, 1:-1] < sigma[1:, None])
            assert not np.any(between.usable & inside.any(axis=1))


def test_compiled_interpolated_torques_equal_numpys():
    """DynamicsBetween.torques by the C kernel (core/_dynamics.c) and by its numpy loop, the
    reference: the same values to rounding, in stages of one piece and of the pieces either side of
    a break, at points in any order and repeated; and a mismatched argument is refused, not read
    out of bounds."""
    from core import dynamics
    from core.dynamics import DynamicsBetween

    if not dynamics.compiled_available():
        if shutil.which("cc") is None and shutil.which("gcc") is None:
            pytest.skip("no C compiler: core/_dynamics.c cannot be built here; numpy's loop is tested")
        pytest.fail("a C compiler is installed but core/_dynamics.c is not built: run `pip install --no-deps -e .`")
    rng = np.random.default_rng(3)
    nodes = np.union1d(np.sort(rng.uniform(0.0, 1.0, 3000)), [0.0, 0.4, 1.0])
    dyn = [rng.normal(size=(nodes.size, 7)) * 10.0 ** rng.uniform(-3, 3, 7) for _ in range(3)]
    between = DynamicsBetween(nodes, dyn, np.array([0.0, 0.4, 1.0]), np.arange(nodes.size - 1))
    usable = np.flatnonzero(between.usable)
    which = rng.choice(usable, 20_000)  # in no order, with repeats (the repair's thirds and peaks)
    at = nodes[which] + rng.uniform(0.0, 1.0, which.size) * (nodes[which + 1] - nodes[which])
    x, u = rng.uniform(0.0, 3.0, which.size), rng.normal(size=which.size)
    compiled = between.torques(which, at, x, u)
    reference = between.torques(which, at, x, u, compiled=False)
    np.testing.assert_allclose(compiled, reference, rtol=1e-13, atol=1e-13 * np.abs(reference).max())
    with pytest.raises(ValueError, match="one shape"):
        between.torques(which, at[:-1], x, u)
    # m, c, g in Fortran order and float32 (the kernel reads C-ordered float64): the same values
    other = DynamicsBetween(nodes, [np.asfortranarray(d).astype(np.float32) for d in dyn], np.array([0.0, 0.4, 1.0]),
                            np.arange(nodes.size - 1))
    np.testing.assert_allclose(other.torques(which, at, x, u), other.torques(which, at, x, u, compiled=False),
                               rtol=1e-13, atol=1e-13 * np.abs(reference).max())


def _gravity_bound_limits(path: JointPath, robot) -> Limits:
    """Torque limits 1.15x the largest gravity load along ``path`` (+1 N m): they bind, and leave
    room to move."""
    s = np.linspace(*path.interval, 2000)
    q = path(s, 0)
    gravity = np.abs(robot.inverse_dynamics(q, 0 * q, 0 * q)).max(axis=0)
    return Limits.create(robot.dof, velocity=robot.velocity_limit, acceleration=8.0, torque=1.15 * gravity + 1.0)


@pytest.mark.parametrize("stages", [40, 120, 400])
@pytest.mark.parametrize("which", ["panda seed 0", "planner path"])
def test_the_repair_check_sees_every_torque_breach_that_dense_sampling_sees(which, stages):
    """``stage_excess`` (torque at the stage's ends from the grid points' dynamics, RNEA at 1/3,
    2/3 and at the cubic's predicted peak) against RNEA at 201 points of every stage of a uniform
    grid, torque limits binding: no stage the dense sampling finds more than REPAIR_TOLERANCE over
    reads within it (measured: the quarters missed 1-2 per grid, an end-and-middle quadratic 4), and
    near the limit the check reads within 2% of the dense peak (measured 1.4e-2 on 40 stages of
    the planner path, 2e-3 on 400)."""
    from core.topp.passes import stage_excess

    robot = load_builtin("panda")
    if which == "planner path":
        path = JointPath(polyline(30, robot.position_lower, robot.position_upper, seed=2))
    else:
        path = panda_problem(0)[0]
    limits = _gravity_bound_limits(path, robot)
    sigma = np.linspace(0.0, 1.0, stages + 1)
    x, u = GridSolver(GridData(path, limits, robot, robot.joint_names), 0.0, 0.0, 0.0, 0.0).solve(sigma)
    torque_only = GridData(path, Limits.create(robot.dof, torque=limits.torque), robot, robot.joint_names)
    read = stage_excess(torque_only, sigma, x, u)

    frac = np.linspace(0.0, 1.0, 201)
    timing = PathTiming(sigma, x, u)
    at = (sigma[:-1, None] + np.diff(sigma)[:, None] * frac).ravel()
    i = np.repeat(np.arange(stages), frac.size)
    d = at - sigma[i]
    x_at, u_at = x[i] + 2 * u[i] * d + timing.du_ds[i] * d**2, u[i] + timing.du_ds[i] * d
    s = path.interval[0] + path.length * at
    dq, ddq = path(s, 1) * path.length, path(s, 2) * path.length**2
    tau = robot.inverse_dynamics(path(s, 0), dq * np.sqrt(np.maximum(x_at, 0.0))[:, None],
                                 dq * u_at[:, None] + ddq * x_at[:, None])
    dense = (np.abs(tau) / limits.torque).max(axis=1).reshape(stages, frac.size).max(axis=1) - 1.0
    assert dense.max() > REPAIR_TOLERANCE  # the case has breaches to find
    assert not np.any((dense > REPAIR_TOLERANCE) & (read <= REPAIR_TOLERANCE))
    near = dense > -0.02
    assert np.all(dense[near] - read[near] <= 2e-2)


def test_an_end_speed_over_a_velocity_limit_names_the_joint_with_a_still_joint_beside_it():
    """The joint that sets the bound is named; a joint that does not move (q' = 0) binds nothing
    and is read without a numpy warning (a divide by zero was logged with every such 422)."""
    import warnings

    path = JointPath(np.array([[0.0, 0.0], [1.0, 0.0]]))
    limits = Limits.create(2, velocity=[1.0, 1.0], acceleration=[2.0, 2.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(Infeasible) as info:
            core.topp.time_optimal(path, limits, end_path_velocity=1000.0)
    assert info.value.field == ("end_path_velocity",) and info.value.details["joint"] == "joint 0"
