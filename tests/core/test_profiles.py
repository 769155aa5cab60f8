"""core.profiles against closed forms, hand-computed textbook values, finite differences and the
dense check: boundary conditions, continuity at piece joints, limits met exactly at the minimum
duration by the limiting joint, admissible-range errors.

The textbook numbers were computed by hand here (not copied from the course material); each test
says how.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core import verify
from core.errors import Infeasible, InvalidInput
from core.limits import Limits
from core.profiles import (
    JointParam,
    JointPieces,
    PiecewisePolynomial,
    heuristic_velocities,
    merge,
    minimum_durations,
    point_to_point,
    via_points,
)
from core.profiles.polynomial import taylor_shift
from core.profiles.single import scurve_minimum

EXAMPLES = int(os.environ.get("PROFILE_EXAMPLES", 40))  # hypothesis examples per property test

NAMES3 = ("joint1", "joint2", "joint3")
Q0 = np.array([0.0, 1.0, 0.5])
QF = np.array([2.0, 0.5, 0.5])  # joint3 does not move
SMOOTH_ACCELERATION = {"quintic", "s-curve"}


def lim(n=3, **kw) -> Limits:
    return Limits.create(n, **kw)


def piece_ends(traj: PiecewisePolynomial):
    """Derivatives 0..3 (4, M-1, n) at the end of every piece but the last, and at the start of the
    next piece, from the coefficients themselves (no evaluation near a breakpoint)."""
    c = traj.coefficients
    h = np.diff(traj.breaks)[:-1]
    left, right = [], []
    for order in range(4):
        d = c.copy()
        for _ in range(order):
            d = d[..., 1:] * np.arange(1, d.shape[-1])
        if d.shape[-1] == 0:
            d = np.zeros(c.shape[:2] + (1,))
        powers = h[:, None, None] ** np.arange(d.shape[-1])
        left.append((d[:-1] * powers).sum(-1))
        right.append(d[1:, :, 0])
    return np.array(left), np.array(right)


def assert_continuous(traj, orders, tol=1e-9):
    if traj.breaks.size <= 2:
        return
    left, right = piece_ends(traj)
    for order in orders:
        scale = max(1.0, np.abs(left[order]).max())
        np.testing.assert_allclose(left[order], right[order], atol=tol * scale, err_msg=f"derivative {order}")


def assert_finite_differences(traj, rtol=2e-5):
    """Central differences of q, qd, qdd match qd, qdd, qddd away from breakpoints."""
    h = 1e-6 * max(traj.duration, 1.0)
    t = np.linspace(0, traj.duration, 401)[1:-1]
    gap = np.min(np.abs(t[:, None] - traj.breaks[None, :]), axis=1)
    t = t[gap > 10 * h]
    lo, mid, hi = traj.evaluate(t - h), traj.evaluate(t), traj.evaluate(t + h)
    for name, deriv in (("positions", "velocities"), ("velocities", "accelerations"), ("accelerations", "jerks")):
        fd = (getattr(hi, name) - getattr(lo, name)) / (2 * h)
        ref = getattr(mid, deriv)
        scale = max(1e-6, np.abs(ref).max())
        np.testing.assert_allclose(fd, ref, atol=rtol * scale, err_msg=f"d/dt {name}")


# ---------------------------------------------------------------- the polynomial trajectory


def test_taylor_shift_matches_direct_evaluation():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(5, 6))
    h = rng.uniform(-1, 1, size=5)
    shifted = taylor_shift(c, h)
    tau = 0.37
    direct = np.polynomial.polynomial.polyval(tau + h, c.T, tensor=False)
    np.testing.assert_allclose(np.polynomial.polynomial.polyval(tau, shifted.T, tensor=False), direct, rtol=1e-12)


def test_merge_keeps_every_joint_and_unites_breakpoints():
    a = JointPieces(np.array([0.0, 1.0, 2.0]), np.array([[0.0, 1.0], [1.0, -1.0]]))  # tent
    b = JointPieces(np.array([0.0, 0.5, 2.0]), np.array([[0.0, 0.0, 1.0], [0.25, 1.0, 0.0]]))
    traj = merge([a, b], 2)
    np.testing.assert_allclose(traj.breaks, [0.0, 0.5, 1.0, 2.0])
    t = np.array([0.2, 0.7, 1.3, 1.9])
    s = traj.evaluate(t)
    np.testing.assert_allclose(s.positions[:, 0], [0.2, 0.7, 0.7, 0.1])
    np.testing.assert_allclose(s.positions[:, 1], [0.04, 0.45, 1.05, 1.65])
    np.testing.assert_allclose(s.accelerations[:, 1], [2.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------- point to point: textbook values


def test_cubic_textbook_15_to_75_deg_in_3_s():
    # a0 = 15, a1 = 0, a2 = 3 D / T^2 = 3 * 60 / 9 = 20, a3 = -2 D / T^3 = -120 / 27 = -40/9 (deg, s)
    p = point_to_point("cubic", [15.0], [75.0], lim(1), ("j",), 3.0)
    np.testing.assert_allclose(p.trajectory.coefficients[0, 0], [15.0, 0.0, 20.0, -40.0 / 9.0], rtol=1e-12, atol=1e-12)


def test_cubic_with_end_velocities_hand_computed():
    # q0 = 0, qf = 1, v0 = 1, vf = 0, T = 1: a2 = 3D - 2 v0 - vf = 1, a3 = -2 D + v0 + vf = -1
    p = point_to_point("cubic", [0.0], [1.0], lim(1), ("j",), 1.0, start_velocity=np.array([1.0]))
    np.testing.assert_allclose(p.trajectory.coefficients[0, 0], [0.0, 1.0, 1.0, -1.0], atol=1e-12)


def test_quintic_rest_to_rest_is_the_minimum_jerk_polynomial():
    # q = q0 + D (10 s^3 - 15 s^4 + 6 s^5), s = t / T
    T, D = 2.0, 1.05
    p = point_to_point("quintic", [0.26], [0.26 + D], lim(1), ("j",), T)
    expected = [0.26, 0, 0, 10 * D / T**3, -15 * D / T**4, 6 * D / T**5]
    np.testing.assert_allclose(p.trajectory.coefficients[0, 0], expected, atol=1e-12)


def test_bang_bang_and_trapezoid_hand_computed():
    # bang-bang D = 1, T = 2: a = 4 D / T^2 = 1, peak speed 2 D / T = 1 at t = 1
    p = point_to_point("bang-bang", [0.0], [1.0], lim(1), ("j",), 2.0)
    s = p.trajectory.evaluate(np.array([0.5, 1.0, 1.5]))
    np.testing.assert_allclose(s.accelerations[:, 0], [1, -1, -1])  # t = 1 starts the second phase
    np.testing.assert_allclose(s.velocities[:, 0], [0.5, 1.0, 0.5])
    # LSPB D = 1, T = 2, a = 2: t_b = 1 - sqrt(1 - 1/2) = 0.29289, cruise a t_b = 0.58579
    p = point_to_point("trapezoidal", [0.0], [1.0], lim(1), ("j",), 2.0,
                       blend_acceleration=JointParam(np.array([2.0]), ("blend_acceleration",)))
    tb = 1 - math.sqrt(0.5)
    assert p.segments[0]["blend_time"][0] == pytest.approx(tb, abs=1e-12)
    assert p.segments[0]["cruise_velocity"][0] == pytest.approx(2 * tb, abs=1e-12)
    assert p.segments[0]["blend_acceleration"][0] == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(p.trajectory.breaks, [0, tb, 2 - tb, 2], atol=1e-12)


@pytest.mark.parametrize(
    "d, jerk, accel, speed, expected",
    [
        # no limit but jerk: 4 (d / (2 J))^(1/3) = 4 (1/4)^(1/3)
        (1.0, 2.0, None, None, 4 * 0.25 ** (1 / 3)),
        # acceleration reached, no cruise: v_p^2 / a + v_p a / J = d -> v_p = (-0.1 + sqrt(0.01 + 4)) / 2,
        # T = 2 (v_p / a + a / J)
        (1.0, 10.0, 1.0, None, 2 * ((-0.1 + math.sqrt(4.01)) / 2 + 0.1)),
        # cruise: T_a = v / a + a / J = 0.6, v T_a = 0.3 <= d, T = d / v + T_a = 2.6
        (1.0, 10.0, 1.0, 0.5, 2.6),
        # cruise without reaching a: v J = 0.5 < a^2 = 4: T_a = 2 sqrt(v / J) = 2 sqrt(0.1), T = d / v + T_a
        (1.0, 5.0, 2.0, 0.5, 2.0 + 2 * math.sqrt(0.1)),
    ],
)
def test_scurve_minimum_hand_computed(d, jerk, accel, speed, expected):
    assert scurve_minimum(d, jerk, accel, speed) == pytest.approx(expected, rel=1e-12)


def test_scurve_minimum_agrees_with_ruckig():
    """A second method: ruckig (a jerk-limited online trajectory generator) computes the time-optimal
    rest-to-rest motion under the same velocity / acceleration / jerk limits, over all regimes (cruise
    or not, a_max reached or not), distances from 1e-6 to 1e3."""
    ruckig = pytest.importorskip("ruckig")
    rng = np.random.default_rng(8)
    for _ in range(500):
        d, v = 10 ** rng.uniform(-6, 3), 10 ** rng.uniform(-1, 1)
        a, j = 10 ** rng.uniform(-1, 1.5), 10 ** rng.uniform(-1, 3)
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [d]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
        reference = ruckig.Trajectory(1)
        ruckig.Ruckig(1).calculate(inp, reference)
        assert scurve_minimum(d, j, a, v) == pytest.approx(reference.duration, rel=1e-8), (d, v, a, j)


# ---------------------------------------------------------------- point to point: promises


ALL_LIMITS = dict(velocity=[1.0, 2.0, 1.0], acceleration=[2.0, 0.5, 1.0], jerk=[5.0, 3.0, 2.0])


def limits_for(profile: str) -> Limits:
    if profile == "linear":
        return lim(velocity=ALL_LIMITS["velocity"])
    if profile in SMOOTH_ACCELERATION:
        return lim(**ALL_LIMITS)
    return lim(velocity=ALL_LIMITS["velocity"], acceleration=ALL_LIMITS["acceleration"])


@pytest.mark.parametrize("profile", ["linear", "cubic", "quintic", "trapezoidal", "bang-bang", "s-curve"])
def test_point_to_point_minimum_duration_promises(profile):
    limits = limits_for(profile)
    p = point_to_point(profile, Q0, QF, limits, NAMES3)
    traj = p.trajectory
    T = traj.duration
    assert T == pytest.approx(p.extra["minimum"]["duration"])
    s = traj.evaluate(np.array([0.0, T]))
    np.testing.assert_allclose(s.positions, [Q0, QF], atol=1e-9)
    if profile != "linear":
        np.testing.assert_allclose(s.velocities, 0.0, atol=1e-9)
    else:
        np.testing.assert_allclose(s.velocities, [(QF - Q0) / T] * 2, atol=1e-12)
    if profile in SMOOTH_ACCELERATION:
        np.testing.assert_allclose(s.accelerations, 0.0, atol=1e-9)
    assert_continuous(traj, (0, 1, 2) if profile in SMOOTH_ACCELERATION else (0, 1))
    assert_finite_differences(traj)
    # the joint that does not move stays still
    dense = traj.evaluate(np.linspace(0, T, 301))
    np.testing.assert_allclose(dense.positions[:, 2], 0.5, atol=1e-12)
    np.testing.assert_allclose(dense.velocities[:, 2], 0.0, atol=1e-12)
    report = verify.check(traj, limits)
    assert report.feasible, report.max_ratio


# (profile, D, limits, quantities the limiting joint must meet with ratio 1, closed-form T)
MINIMUM_CASES = [
    ("linear", 2.0, dict(velocity=0.5), ("velocity",), 2.0 / 0.5),
    ("cubic", 2.0, dict(velocity=0.5, acceleration=100.0), ("velocity",), 1.5 * 2.0 / 0.5),
    ("cubic", 2.0, dict(velocity=100.0, acceleration=0.5), ("acceleration",), math.sqrt(6 * 2.0 / 0.5)),
    ("quintic", 2.0, dict(velocity=0.5, acceleration=100.0), ("velocity",), 15 * 2.0 / (8 * 0.5)),
    ("quintic", 2.0, dict(velocity=100.0, acceleration=0.5), ("acceleration",),
     math.sqrt(10 * 2.0 / (math.sqrt(3) * 0.5))),
    # jerk 60 D / T^3 at the ends
    ("quintic", 2.0, dict(velocity=100.0, acceleration=100.0, jerk=0.5), ("jerk",), (60 * 2.0 / 0.5) ** (1 / 3)),
    ("bang-bang", 2.0, dict(velocity=0.5, acceleration=100.0), ("velocity",), 2 * 2.0 / 0.5),
    ("bang-bang", 2.0, dict(velocity=100.0, acceleration=0.5), ("acceleration",), 2 * math.sqrt(2.0 / 0.5)),
    # d >= v^2 / a: cruise, T = d / v + v / a; both limits met
    ("trapezoidal", 2.0, dict(velocity=0.5, acceleration=1.0), ("velocity", "acceleration"), 2.0 / 0.5 + 0.5),
    # d < v^2 / a: triangular, T = 2 sqrt(d / a); acceleration met, speed 2 d / T below its limit
    ("trapezoidal", 2.0, dict(velocity=5.0, acceleration=1.0), ("acceleration",), 2 * math.sqrt(2.0)),
    ("s-curve", 2.0, dict(velocity=0.5, acceleration=1.0, jerk=10.0), ("velocity", "acceleration", "jerk"),
     2.0 / 0.5 + 0.5 + 0.1),
    ("s-curve", 2.0, dict(velocity=50.0, acceleration=1.0, jerk=10.0), ("acceleration", "jerk"), None),
    ("s-curve", 2.0, dict(velocity=50.0, acceleration=50.0, jerk=10.0), ("jerk",), 4 * (2.0 / 20.0) ** (1 / 3)),
]


@pytest.mark.parametrize("profile, D, limit, binding, closed_form", MINIMUM_CASES)
def test_limiting_joint_meets_its_limits_at_the_minimum_duration(profile, D, limit, binding, closed_form):
    # joint2 moves a quarter of the distance with the same limits: the joint1 sets the duration
    limits = Limits.create(2, **limit)
    p = point_to_point(profile, [0.0, 0.0], [D, -D / 4], limits, ("joint1", "joint2"))
    traj = p.trajectory
    if closed_form is not None:
        assert traj.duration == pytest.approx(closed_form, rel=1e-12)
    assert p.extra["minimum"]["limiting_joint"] == "joint1"
    report = verify.check(traj, limits, per_piece=200, uniform=20001)
    for quantity in binding:
        w = report.worst[quantity]
        assert w.joint == 0
        assert w.ratio == pytest.approx(1.0, abs=1e-6), quantity
    for quantity in set(limit) - set(binding):
        assert report.worst[quantity].ratio < 1 - 1e-3
    assert report.feasible
    # the other joint arrives at the same time and is within its limits
    np.testing.assert_allclose(traj.evaluate(np.array([traj.duration])).positions[0], [D, -D / 4], atol=1e-9)


@pytest.mark.parametrize("profile", ["cubic", "quintic", "bang-bang", "linear"])
def test_a_shorter_duration_breaks_the_limit(profile):
    limits = Limits.create(1, velocity=0.5) if profile == "linear" else Limits.create(1, velocity=0.5, acceleration=0.7)
    T = float(minimum_durations(profile, np.array([2.0]), limits)[0])
    short = point_to_point(profile, [0.0], [2.0], limits, ("j",), T * (1 - 1e-4))
    # speeds scale with 1/T, accelerations with 1/T^2: the binding ratio grows by >= 1e-4
    report = verify.check(short.trajectory, limits, per_piece=200, uniform=20001)
    assert max(report.max_ratio.values()) > 1 + 9e-5


def test_trapezoid_synchronised_joints_cruise_at_the_smaller_of_their_limit_and_2d_over_T():
    limits = Limits.create(3, velocity=[1.0, 0.3, 10.0], acceleration=[1.0, 1.0, 1.0])
    D = np.array([3.0, 1.0, 0.5])
    p = point_to_point("trapezoidal", np.zeros(3), D, limits, NAMES3)
    T = p.trajectory.duration
    assert T == pytest.approx(4.0)  # joint1: 3 / 1 + 1 / 1; joint2: 1/0.3 + 0.3 = 3.63
    cruise = np.abs(p.segments[0]["cruise_velocity"])
    np.testing.assert_allclose(cruise, [1.0, 0.3, 2 * 0.5 / T], rtol=1e-12)
    report = verify.check(p.trajectory, limits)
    assert report.feasible
    np.testing.assert_allclose(p.trajectory.evaluate(np.array([T])).positions[0], D, atol=1e-12)


def test_scurve_with_a_given_duration():
    limits = Limits.create(2, acceleration=1.0, jerk=[10.0, 4.0])
    p = point_to_point("s-curve", [0.0, 0.0], [1.0, -0.4], limits, ("a", "b"), 3.0)
    traj = p.trajectory
    s = traj.evaluate(np.array([0.0, 3.0]))
    np.testing.assert_allclose(s.positions, [[0, 0], [1.0, -0.4]], atol=1e-9)
    np.testing.assert_allclose(s.velocities, 0, atol=1e-9)
    np.testing.assert_allclose(s.accelerations, 0, atol=1e-9)
    assert_continuous(traj, (0, 1, 2))
    assert_finite_differences(traj)
    report = verify.check(traj, limits)
    assert report.worst["jerk"].ratio == pytest.approx(1.0, abs=1e-9)  # the jerk phases use J
    assert report.feasible
    with pytest.raises(Infeasible) as err:
        point_to_point("s-curve", [0.0], [1.0], Limits.create(1, jerk=10.0), ("a",), 0.5)
    minimum = 4 * (1 / 20) ** (1 / 3)
    assert err.value.field == ("duration",)
    assert err.value.details["minimum"] == pytest.approx(minimum)


@pytest.mark.parametrize("jerk, T", [(1e3, 60.0), (1e5, 20.0), (1e12, 20.0)])
def test_scurve_with_a_given_duration_reaches_the_goal_whatever_the_jerk(jerk, T):
    """Peak speed v_p solves v_p (T - T_a(v_p)) = d, T_a = 2 sqrt(v_p / J): with a long duration or
    a large jerk, v_p is a tiny part of its bracket (up to J T^2 / 16) and a bracket-relative
    tolerance missed the goal (by 2.6e-9 and 7e-10 rad in the first two cases; in the third the
    joints did not move at all)."""
    d = np.array([1.0, -2.0])
    p = point_to_point("s-curve", [0.0, 0.0], d, Limits.create(2, jerk=jerk), ("a", "b"), T)
    np.testing.assert_allclose(p.trajectory.evaluate(np.array([T])).positions[0], d, rtol=0, atol=1e-12)
    vp = np.abs(p.segments[0]["peak_velocity"])
    np.testing.assert_allclose(vp * (T - 2 * np.sqrt(vp / jerk)), np.abs(d), rtol=1e-14)  # the phase equation


def test_trapezoid_admissible_ranges():
    T, D = 2.0, 1.0  # 4 D / T^2 = 1, cruise in (0.5, 1]
    acc = lambda a: JointParam(np.array([a, a]), ("blend_acceleration",), per_joint=True)  # noqa: E731
    with pytest.raises(Infeasible) as err:
        point_to_point("trapezoidal", [0, 0], [D, D / 2], lim(2), ("a", "b"), T, blend_acceleration=acc(0.99))
    assert err.value.field == ("blend_acceleration", 0)
    assert err.value.details["minimum"] == pytest.approx(1.0)
    # the limit case is the triangle: t_b = T/2, peak 2 D / T
    tri = point_to_point("trapezoidal", [0, 0], [D, D / 2], lim(2), ("a", "b"), T, blend_acceleration=acc(1.0))
    assert tri.segments[0]["blend_time"][0] == pytest.approx(1.0)
    assert tri.trajectory.evaluate(np.array([1.0])).velocities[0, 0] == pytest.approx(1.0)
    vel = lambda v: JointParam(np.array([v]), ("cruise_velocity",), per_joint=False)  # noqa: E731
    for bad in (0.5, 1.01):
        with pytest.raises(Infeasible) as err:
            point_to_point("trapezoidal", [0], [D], lim(1), ("a",), T, cruise_velocity=vel(bad))
        assert err.value.field == ("cruise_velocity",)
        assert (err.value.details["minimum"], err.value.details["maximum"]) == pytest.approx((0.5, 1.0))
    ok = point_to_point("trapezoidal", [0], [D], lim(1), ("a",), T, cruise_velocity=vel(0.8))
    # t_b = T - D / v = 0.75, a = v / t_b
    assert ok.segments[0]["blend_time"][0] == pytest.approx(0.75)
    assert ok.segments[0]["blend_acceleration"][0] == pytest.approx(0.8 / 0.75)
    assert ok.trajectory.evaluate(np.array([T])).positions[0, 0] == pytest.approx(D, abs=1e-12)


def test_minimum_duration_needs_limits_and_motion():
    with pytest.raises(InvalidInput) as err:
        point_to_point("trapezoidal", [0], [1], lim(1, velocity=1.0), ("a",))
    assert err.value.field == ("limits",)
    with pytest.raises(InvalidInput) as err:
        point_to_point("cubic", [1], [1], lim(1, velocity=1.0), ("a",))
    assert err.value.field == ("goal",)
    with pytest.raises(InvalidInput) as err:
        point_to_point("cubic", [0], [1], lim(1, velocity=1.0), ("a",), start_velocity=np.array([0.5]))
    assert err.value.field == ("duration",)


def test_quintic_with_end_velocities_and_accelerations():
    v0, vf, a0, af = np.array([0.5, -1]), np.array([0.0, 2]), np.array([1.0, 0]), np.array([-3.0, 0.5])
    p = point_to_point("quintic", [0, 1], [1, 0], lim(2), ("a", "b"), 1.5, start_velocity=v0, goal_velocity=vf,
                       start_acceleration=a0, goal_acceleration=af)
    s = p.trajectory.evaluate(np.array([0.0, 1.5]))
    np.testing.assert_allclose(s.positions, [[0, 1], [1, 0]], atol=1e-9)
    np.testing.assert_allclose(s.velocities, [v0, vf], atol=1e-9)
    np.testing.assert_allclose(s.accelerations, [a0, af], atol=1e-9)
    assert_finite_differences(p.trajectory)


# ---------------------------------------------------------------- via points

CRAIG = np.array([[10.0], [35.0], [25.0], [10.0]])  # deg; the course example, solved here by hand
CRAIG_T = np.array([2.0, 1.0, 3.0])


def blend_param(a, n=1):
    return JointParam(np.full(n, float(a)), ("blend_acceleration",), per_joint=False)


def test_parabolic_blends_hand_computed():
    # first: t1 = 2 - sqrt(4 - 2*25/50) = 2 - sqrt 3, slope 25 / (2 - t1/2) = 25 / (1 + sqrt(3)/2)
    # last: t4 = 3 - sqrt(9 - 2*15/50) = 3 - sqrt(8.4), slope -15 / (3 - t4/2); interior slope -10
    # t2 = |-10 - v12| / 50, t3 = |v34 + 10| / 50; linear times T - blends (whole end blend, half interior)
    p = via_points("parabolic-blends", CRAIG, lim(1), ("j",), CRAIG_T, blend_acceleration=blend_param(50))
    t1, t4 = 2 - math.sqrt(3), 3 - math.sqrt(8.4)
    v12, v23, v34 = 25 / (1 + math.sqrt(3) / 2), -10.0, -15 / (3 - t4 / 2)
    t2, t3 = abs(v23 - v12) / 50, abs(v34 - v23) / 50
    blends = [b["duration"][0] for b in p.extra["blends"]]
    np.testing.assert_allclose(blends, [t1, t2, t3, t4], rtol=1e-12)
    linear = [s["linear_time"][0] for s in p.segments]
    np.testing.assert_allclose(linear, [2 - t1 - t2 / 2, 1 - t2 / 2 - t3 / 2, 3 - t4 - t3 / 2], rtol=1e-12)
    accelerations = [b["acceleration"][0] for b in p.extra["blends"]]
    np.testing.assert_allclose(accelerations, [50, -50, 50, 50])
    traj = p.trajectory
    s = traj.evaluate(np.array([0.0, 6.0]))
    np.testing.assert_allclose(s.positions[:, 0], [10, 10], atol=1e-9)
    np.testing.assert_allclose(s.velocities[:, 0], [0, 0], atol=1e-9)
    assert_continuous(traj, (0, 1))
    assert_finite_differences(traj)
    # on the linear parts the velocity is the slope; the line of segment 1 passes through both vias
    mid = traj.evaluate(np.array([1.0, 2.5, 4.5]))
    np.testing.assert_allclose(mid.velocities[:, 0], [v12, v23, v34], rtol=1e-12)
    assert mid.positions[1, 0] == pytest.approx(35 + v23 * 0.5, abs=1e-9)


def test_blend_acceleration_too_small_names_segment_and_minimum():
    with pytest.raises(Infeasible) as err:
        via_points("parabolic-blends", CRAIG, lim(1), ("j",), CRAIG_T, blend_acceleration=blend_param(5))
    e = err.value
    assert e.field == ("blend_acceleration",)
    assert e.details["segment"] == 0
    amin = e.details["minimum"]
    via_points("parabolic-blends", CRAIG, lim(1), ("j",), CRAIG_T, blend_acceleration=blend_param(amin * (1 + 1e-9)))
    with pytest.raises(Infeasible):
        via_points("parabolic-blends", CRAIG, lim(1), ("j",), CRAIG_T,
                   blend_acceleration=blend_param(amin * (1 - 1e-6)))


def test_minimum_blend_acceleration_of_an_interior_segment_in_closed_form():
    # segments 1-3 are interior: their slopes do not depend on a, so segment 2 (short, between two
    # reversals) needs a >= (|v2 - v1| + |v3 - v2|) / (2 T2)
    W = np.array([[0.0], [1.0], [2.0], [1.0], [2.0], [3.0]])
    T = np.array([1.0, 1.0, 0.2, 1.0, 1.0])
    slopes = np.diff(W[:, 0]) / T
    expected = (abs(slopes[2] - slopes[1]) + abs(slopes[3] - slopes[2])) / (2 * T[2])
    with pytest.raises(Infeasible) as err:
        via_points("parabolic-blends", W, lim(1), ("j",), T, blend_acceleration=blend_param(20))
    assert err.value.details["segment"] == 2
    assert err.value.details["minimum"] == pytest.approx(expected, rel=1e-9)


def test_through_points_pass_exactly_through_the_interior_vias():
    W = np.array([[10.0, 0.0], [35.0, 5.0], [25.0, 10.0], [10.0, 0.0]])
    p = via_points("parabolic-blends", W, lim(2), ("a", "b"), CRAIG_T, blend_acceleration=blend_param(200, 2),
                   through_points=True)
    times = np.concatenate(([0], np.cumsum(CRAIG_T)))
    s = p.trajectory.evaluate(times)
    np.testing.assert_allclose(s.positions, W, atol=1e-9)
    np.testing.assert_allclose(s.velocities[1:-1], heuristic_velocities(W, CRAIG_T), atol=1e-9)
    assert_continuous(p.trajectory, (0, 1))
    # given via velocities are honoured
    given = np.array([[5.0, 1.0], [-2.0, 0.0]])
    p = via_points("parabolic-blends", W, lim(2), ("a", "b"), CRAIG_T, blend_acceleration=blend_param(200, 2),
                   through_points=True, via_velocities=given)
    s = p.trajectory.evaluate(times)
    np.testing.assert_allclose(s.positions, W, atol=1e-9)
    np.testing.assert_allclose(s.velocities[1:-1], given, atol=1e-9)
    # without through points the vias are cut
    p = via_points("parabolic-blends", W, lim(2), ("a", "b"), CRAIG_T, blend_acceleration=blend_param(200, 2))
    assert abs(p.trajectory.evaluate(times[1:2]).positions[0, 0] - 35.0) > 1e-3


def test_heuristic_via_velocities_hand_computed():
    # slopes 12.5, -10, -5: via 1 changes sign -> 0; via 2 keeps it -> mean -7.5
    np.testing.assert_allclose(heuristic_velocities(CRAIG, CRAIG_T)[:, 0], [0.0, -7.5])


@pytest.mark.parametrize("method", ["cubic-spline", "cubic-heuristic", "quintic"])
def test_polynomial_via_methods(method):
    W = np.array([[10.0, 0.0], [35.0, 5.0], [25.0, 10.0], [10.0, 0.0]])
    v0, vf = np.array([1.0, 0.0]), np.array([0.0, -2.0])
    kw = dict(start_velocity=v0, goal_velocity=vf)
    if method == "quintic":
        kw.update(via_velocities=np.array([[1.0, 2.0], [-3.0, 0.0]]),
                  via_accelerations=np.array([[0.5, 0.0], [0.0, -1.0]]),
                  start_acceleration=np.array([0.0, 1.0]))
    p = via_points(method, W, lim(2), ("a", "b"), CRAIG_T, **kw)
    traj = p.trajectory
    times = np.concatenate(([0], np.cumsum(CRAIG_T)))
    np.testing.assert_allclose(traj.breaks, times)
    s = traj.evaluate(times)
    np.testing.assert_allclose(s.positions, W, atol=1e-9)
    np.testing.assert_allclose(s.velocities[[0, -1]], [v0, vf], atol=1e-9)
    if method == "cubic-heuristic":
        np.testing.assert_allclose(s.velocities[1:-1], heuristic_velocities(W, CRAIG_T), atol=1e-9)
    if method == "quintic":
        np.testing.assert_allclose(s.velocities[1:-1], kw["via_velocities"], atol=1e-9)
        np.testing.assert_allclose(s.accelerations[1:-1], kw["via_accelerations"], atol=1e-9)
        np.testing.assert_allclose(s.accelerations[[0, -1]], [[0, 1], [0, 0]], atol=1e-9)
    assert_continuous(traj, (0, 1) if method == "cubic-heuristic" else (0, 1, 2))
    assert_finite_differences(traj)


@pytest.mark.parametrize("method, quantity, peak", [
    # segment 1 (0.1 s) from 0 to -2, via velocities -10.25 (mean of slopes -0.5, -20) and 0 (sign
    # change): a cubic's end acceleration is (-6 (q1 - q0) + 2 h v0 + 4 h v1) / h^2 = 995 at t = 2.1-
    ("cubic-heuristic", "acceleration", 995.0),
    # a quintic's jerk at the segment's end, zero end accelerations: 60 (q1 - q0) / h^3
    # - (24 v0 + 36 v1) / h^2 = -120000 + 24600, magnitude 95400
    ("quintic", "jerk", 95400.0),
])
def test_check_sees_a_derivative_that_peaks_just_before_a_via(method, quantity, peak):
    """The stepping derivative's extreme is the left limit at a via, where the next segment starts
    lower; the dense check must report it (it sampled piece starts only and saw 0.85-0.87)."""
    W = np.array([[1.0], [0.0], [-2.0], [0.0], [0.0]])
    T = np.array([2.0, 0.1, 3.0, 3.0])
    traj = via_points(method, W, lim(1), ("j",), T).trajectory
    report = verify.check(traj, lim(1, **{quantity: peak}))
    assert report.max_ratio[quantity] == pytest.approx(1.0, abs=1e-9)
    assert report.worst[quantity].time == pytest.approx(2.1, abs=1e-12)
    assert not verify.check(traj, lim(1, **{quantity: 0.99 * peak})).feasible


@pytest.mark.parametrize("method", ["cubic-spline", "cubic-heuristic", "quintic"])
def test_check_sees_the_peaks_between_its_samples(method):
    """With 100 pieces or more the check samples each piece 10 times and nowhere else, so a smooth
    peak between two samples went unseen (up to 3 % below the quintic's peak acceleration): its
    ratios must match a reference that samples every piece 2000 times."""
    rng = np.random.default_rng(4)
    W = np.cumsum(rng.uniform(-1, 1, (160, 2)), axis=0)
    traj = via_points(method, W, lim(2), ("a", "b"), rng.uniform(0.5, 2, 159)).trajectory
    t = (traj.breaks[:-1, None] + np.diff(traj.breaks)[:, None] * np.linspace(0, 1, 2000)).ravel()
    dense = traj.evaluate(t)
    peak = {"velocity": np.abs(dense.velocities).max(axis=0), "acceleration": np.abs(dense.accelerations).max(axis=0)}
    report = verify.check(traj, lim(2, **peak))
    for q in peak:
        assert report.max_ratio[q] == pytest.approx(1.0, abs=1e-6), q


def test_cubic_spline_reaches_a_lower_peak_acceleration_than_a_kink_would_allow():
    # second method: with continuous acceleration the spline's per-segment cubics are the clamped
    # spline; compare with the tridiagonal system for the via velocities solved by hand for K = 3,
    # T = (1, 1), rest at the ends: 4 v1 = 3 (q2 - q0) -> v1 = 0.75 (q2 - q0)
    W = np.array([[0.0], [1.0], [3.0]])
    p = via_points("cubic-spline", W, lim(1), ("j",), np.array([1.0, 1.0]))
    assert p.trajectory.evaluate(np.array([1.0])).velocities[0, 0] == pytest.approx(0.75 * 3.0, abs=1e-12)


def test_durations_from_default_velocity():
    W = np.array([[0.0, 0.0], [2.0, 0.5], [3.0, 3.5], [3.0, 4.0]])
    v = JointParam(np.array([1.0, 2.0]), ("default_velocity",), per_joint=True)
    p = via_points("cubic-heuristic", W, lim(2), ("a", "b"), default_velocity=v)
    # T_i = max_j |D_ij| / v_j: max(2, 0.25), max(1, 1.5), max(0, 0.25)
    np.testing.assert_allclose(np.diff(p.extra["via_times"]), [2.0, 1.5, 0.25])
    # parabolic blends add v / (2 a) in the end segments, so the limiting joint cruises at v there
    p = via_points("parabolic-blends", W, lim(2), ("a", "b"), default_velocity=v, blend_acceleration=blend_param(10, 2))
    np.testing.assert_allclose(np.diff(p.extra["via_times"]), [2.0 + 0.05, 1.5, 0.25 + 0.1])
    assert p.trajectory.evaluate(np.array([1.0])).velocities[0, 0] == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(InvalidInput) as err:
        via_points("cubic-spline", np.array([[0.0], [1.0], [1.0]]), lim(1), ("j",),
                   default_velocity=JointParam(np.array([1.0]), ("default_velocity",)))
    assert err.value.field == ("waypoints", 2)


def test_via_points_input_errors():
    with pytest.raises(InvalidInput) as err:
        via_points("cubic-spline", CRAIG, lim(1), ("j",), np.array([1.0, 2.0]))
    assert err.value.field == ("segment_durations",)
    with pytest.raises(InvalidInput) as err:
        via_points("cubic-spline", CRAIG, lim(1), ("j",), np.array([1.0, 0.0, 2.0]))
    assert err.value.field == ("segment_durations", 1)
    with pytest.raises(InvalidInput) as err:
        via_points("cubic-spline", CRAIG[:2], lim(1), ("j",), np.array([1.0]))
    assert err.value.field == ("waypoints",)


# ---------------------------------------------------------------- property tests

positions = st.floats(-3, 3, allow_nan=False)
positive = st.floats(0.2, 5.0, allow_nan=False)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    profile=st.sampled_from(["linear", "cubic", "quintic", "trapezoidal", "bang-bang", "s-curve"]),
    start=st.lists(positions, min_size=2, max_size=3),
    delta=st.lists(st.floats(-3, 3).filter(lambda x: abs(x) > 1e-3 or x == 0), min_size=3, max_size=3),
    v=positive, a=positive, j=st.floats(1.0, 50.0),
    slower=st.floats(1.0, 3.0),
)
def test_property_point_to_point_is_feasible_at_and_above_its_minimum(profile, start, delta, v, a, j, slower):
    n = len(start)
    q0 = np.array(start)
    qf = q0 + np.array(delta[:n])
    if not np.any(qf != q0):
        qf[0] += 1.0
    kw = dict(velocity=v)
    if profile != "linear":
        kw["acceleration"] = a
    if profile in SMOOTH_ACCELERATION:
        kw["jerk"] = j
    limits = Limits.create(n, **kw)
    names = tuple(f"j{k}" for k in range(n))
    fastest = point_to_point(profile, q0, qf, limits, names)
    T = fastest.trajectory.duration
    # with a duration, trapezoidal takes limits.acceleration as its blend acceleration
    for p in (fastest, point_to_point(profile, q0, qf, limits, names, T * slower)):
        report = verify.check(p.trajectory, limits)
        assert max(report.max_ratio.values()) <= 1 + 1e-9, report.max_ratio
        end = p.trajectory.evaluate(np.array([0.0, p.trajectory.duration]))
        np.testing.assert_allclose(end.positions, [q0, qf], atol=1e-9)
    # at the minimum some limit is met (ratio 1 to 1e-6): the duration cannot be shorter
    dense = verify.check(fastest.trajectory, limits, per_piece=200, uniform=20001)
    assert max(dense.max_ratio.values()) == pytest.approx(1.0, abs=1e-6)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    method=st.sampled_from(["parabolic-blends", "cubic-spline", "cubic-heuristic", "quintic"]),
    steps=st.lists(st.lists(st.floats(-2, 2, allow_nan=False), min_size=2, max_size=2), min_size=2, max_size=5),
    durations=st.lists(st.floats(0.3, 3.0), min_size=6, max_size=6),
    through=st.booleans(),
)
def test_property_via_points_pass_and_join(method, steps, durations, through):
    W = np.cumsum(np.vstack(([[0.0, 0.0]], steps)), axis=0)
    T = np.array(durations[: len(W) - 1])
    times = np.concatenate(([0], np.cumsum(T)))
    kw = {}
    if method == "parabolic-blends":
        kw = dict(blend_acceleration=blend_param(1e4, 2), through_points=through)  # large: always a linear part
    p = via_points(method, W, lim(2), ("a", "b"), T, **kw)
    traj = p.trajectory
    s = traj.evaluate(times[[0, -1]])
    np.testing.assert_allclose(s.positions, W[[0, -1]], atol=1e-9)
    np.testing.assert_allclose(s.velocities, 0, atol=1e-9)
    if method != "parabolic-blends" or through:
        np.testing.assert_allclose(traj.evaluate(times).positions, W, atol=1e-9)
    assert_continuous(traj, (0, 1, 2) if method in ("cubic-spline", "quintic") else (0, 1))
    assert_finite_differences(traj)
