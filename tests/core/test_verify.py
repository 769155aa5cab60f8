"""core.verify.check on trajectories whose extremes are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from core import verify
from core.limits import Limits
from core.paths import JointPath
from core.trajectory import PathTiming, PathTrajectory, Samples, Trajectory


class SineTrajectory(Trajectory):
    """q_j(t) = centre_j + amplitude_j sin(w t) on [0, pi / w]: every extreme is known.

    max |qd_j| = A_j w at t = 0, max |qdd_j| = A_j w^2 at t = pi / (2 w), max |qddd_j| = A_j w^3 at 0,
    max q_j = centre_j + A_j at t = pi / (2 w).
    """

    def __init__(self, centre, amplitude, omega: float) -> None:
        self.centre = np.asarray(centre, float)
        self.amplitude = np.asarray(amplitude, float)
        self.omega = omega
        self.duration = np.pi / omega
        self.dof = self.centre.size

    def evaluate(self, t, jerk=True):
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)[:, None]
        w, A = self.omega, self.amplitude
        return Samples(
            time=t[:, 0],
            positions=self.centre + A * np.sin(w * t),
            velocities=A * w * np.cos(w * t),
            accelerations=-A * w**2 * np.sin(w * t),
            jerks=-A * w**3 * np.cos(w * t),
        )


CENTRE = [0.1, -0.2, 0.5]
AMPLITUDE = np.array([0.5, 1.0, 0.25])
OMEGA = 2.0
PEAK = {  # per joint
    "velocity": AMPLITUDE * OMEGA,
    "acceleration": AMPLITUDE * OMEGA**2,
    "jerk": AMPLITUDE * OMEGA**3,
}


def _limits_with(quantity: str, joint: int, ratio: float, **others) -> Limits:
    """Limits under which ``joint`` reaches ``ratio`` of its ``quantity`` limit, the others 0.9."""
    peak = PEAK[quantity]
    limit = peak / 0.9
    limit[joint] = peak[joint] / ratio
    return Limits.create(3, **{quantity: limit}, **others)


@pytest.mark.parametrize("quantity", ["velocity", "acceleration", "jerk"])
@pytest.mark.parametrize("joint", [0, 1, 2])
def test_one_percent_over_a_limit_is_infeasible_with_the_worst_joint(quantity, joint):
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    report = verify.check(trajectory, _limits_with(quantity, joint, 1.01))
    assert not report.feasible
    assert set(report.max_ratio) == {quantity}
    assert report.max_ratio[quantity] == pytest.approx(1.01, rel=1e-4)
    worst = report.worst[quantity]
    assert worst.joint == joint
    assert abs(worst.value) == pytest.approx(PEAK[quantity][joint], rel=1e-4)
    assert worst.limit == pytest.approx(PEAK[quantity][joint] / 1.01)
    expected_time = np.pi / (2 * OMEGA) if quantity == "acceleration" else 0.0
    assert worst.time == pytest.approx(expected_time, abs=2 * trajectory.duration / report.samples)


@pytest.mark.parametrize("ratio, feasible", [(0.95, True), (1.0, True), (1.0005, True), (1.002, False)])
def test_feasible_within_the_tolerance(ratio, feasible):
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    report = verify.check(trajectory, _limits_with("velocity", 1, ratio))
    assert report.max_ratio["velocity"] == pytest.approx(ratio, rel=1e-9)  # t = 0 is sampled
    assert report.feasible is feasible
    assert report.tolerance == verify.TOLERANCE == 1e-3


def test_all_quantities_inside_is_feasible_and_reports_each():
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    limits = Limits.create(3, velocity=PEAK["velocity"] / 0.8, acceleration=4.0, jerk=100.0)
    report = verify.check(trajectory, limits)
    assert report.feasible
    assert set(report.max_ratio) == {"velocity", "acceleration", "jerk"}
    assert report.max_ratio["velocity"] == pytest.approx(0.8, rel=1e-9)
    assert report.max_ratio["acceleration"] == pytest.approx(PEAK["acceleration"].max() / 4.0, rel=1e-4)
    assert report.max_ratio["jerk"] == pytest.approx(PEAK["jerk"].max() / 100.0, rel=1e-9)


def test_one_quantity_over_makes_the_whole_report_infeasible():
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    limits = Limits.create(3, velocity=100.0, acceleration=PEAK["acceleration"] / 1.05)
    report = verify.check(trajectory, limits)
    assert report.max_ratio["velocity"] < 0.1
    assert not report.feasible


def test_position_bounds_report_the_nearer_bound():
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    top = np.asarray(CENTRE) + AMPLITUDE  # reached at t = pi / (2 w)
    lower = np.asarray(CENTRE) - 2.0  # far below: sin >= 0 on [0, pi / w]
    upper = top + 1.0
    # Joint 2 overshoots its upper bound by 1% of its half-range h: top - (lower + h) = 1.01 h.
    half = (top[2] - lower[2]) / 2.01
    upper[2] = lower[2] + 2 * half
    limits = Limits.create(3, velocity=100.0, position_lower=lower, position_upper=upper)
    report = verify.check(trajectory, limits)
    assert not report.feasible
    assert report.max_ratio["position"] == pytest.approx(1.01, rel=1e-5)
    worst = report.worst["position"]
    assert worst.joint == 2
    assert worst.value == pytest.approx(top[2], rel=1e-6)
    assert worst.limit == pytest.approx(upper[2])


def test_unbounded_joints_are_not_checked_for_position():
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    inf = np.inf
    limits = Limits.create(
        3, velocity=100.0, position_lower=[-inf, -inf, -10.0], position_upper=[inf, inf, 10.0]
    )
    report = verify.check(trajectory, limits)
    assert report.worst["position"].joint == 2
    assert report.max_ratio["position"] == pytest.approx((CENTRE[2] + AMPLITUDE[2]) / 10.0, rel=1e-5)


# -- torque: only with a robot --------------------------------------------------------------------


def test_torque_is_checked_only_with_a_robot(pendulum):
    trajectory = SineTrajectory([0.0], [0.3], 3.0)
    t = np.linspace(0.0, trajectory.duration, 20001)
    samples = trajectory.evaluate(t)
    peak = np.abs(pendulum.torque(samples.positions[:, 0], samples.accelerations[:, 0])).max()
    limits = Limits.create(1, velocity=100.0, torque=peak / 1.01)

    with_robot = verify.check(trajectory, limits, pendulum.robot)
    assert not with_robot.feasible
    assert with_robot.max_ratio["torque"] == pytest.approx(1.01, rel=1e-4)
    assert with_robot.worst["torque"].joint == 0

    without = verify.check(trajectory, limits)
    assert "torque" not in without.max_ratio and "torque" not in without.worst
    assert without.feasible  # velocity alone is far inside

    inside = verify.check(trajectory, Limits.create(1, velocity=100.0, torque=peak / 0.99), pendulum.robot)
    assert inside.feasible and inside.max_ratio["torque"] == pytest.approx(0.99, rel=1e-4)


# -- sampling -------------------------------------------------------------------------------------


def test_samples_without_pieces_are_uniform():
    trajectory = SineTrajectory(CENTRE, AMPLITUDE, OMEGA)
    limits = Limits.create(3, velocity=10.0)
    assert verify.check(trajectory, limits).samples == verify.MIN_SAMPLES
    assert verify.check(trajectory, limits, uniform=123).samples == 123


def test_every_stage_is_sampled_however_short():
    """Uniform-in-time sampling misses fast stages; check samples each stage per_piece times."""
    from core.topp import time_optimal

    path = JointPath([[0.0], [1.0], [0.0]])
    result = time_optimal(path, Limits.create(1, velocity=1.0), gridpoints=101)
    times = verify.check_times(result.trajectory)
    stage_starts = result.trajectory.breakpoints()
    counts = np.histogram(times, bins=stage_starts)[0]
    assert counts.min() >= verify.PER_PIECE
    assert times[0] == 0.0 and times[-1] == result.trajectory.duration


def test_check_sees_a_violation_inside_a_fast_stage():
    """A coarse user grid around a turnaround, where speed is bounded at the nodes only: the
    check's ratio agrees with a 100-samples-per-stage reference."""
    from core.topp import time_optimal

    path = JointPath([[0.0], [1.0], [0.0]])
    limits = Limits.create(1, velocity=1.0)
    result = time_optimal(path, limits, gridpoints=101)
    report = verify.check(result.trajectory, limits)
    reference = verify.check(result.trajectory, limits, per_piece=100)
    assert report.max_ratio["velocity"] == pytest.approx(reference.max_ratio["velocity"], rel=0.02)


class TwoRamps(Trajectory):
    """q(t) = v1 t on [0, 1], then q(1) + jump + v2 (t - 1) on (1, 2]: a breakpoint at t = 1 where
    the position steps by ``jump`` and the velocity from v1 to v2."""

    def __init__(self, v1: float, v2: float, jump: float = 0.0) -> None:
        self.v1, self.v2, self.jump = v1, v2, jump
        self.duration, self.dof = 2.0, 1

    def evaluate(self, t, jerk=True):
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        second = t >= 1.0
        q = np.where(second, self.v1 + self.jump + self.v2 * (t - 1.0), self.v1 * t)
        v = np.where(second, self.v2, self.v1)
        zero = np.zeros_like(t)[:, None]
        return Samples(time=t, positions=q[:, None], velocities=v[:, None], accelerations=zero, jerks=zero)

    def breakpoints(self):
        return np.array([0.0, 1.0, 2.0])


def test_continuous_velocity_at_a_breakpoint_passes():
    report = verify.check(TwoRamps(0.5, 0.5), Limits.create(1, velocity=1.0))
    assert report.feasible
    assert report.max_ratio["velocity_jump"] == 0.0 and report.max_ratio["position_jump"] < 1e-3


def test_a_velocity_step_at_a_breakpoint_is_infeasible_though_within_the_limit():
    # both speeds are within the limit: only the continuity check can see the step
    report = verify.check(TwoRamps(0.2, 0.9), Limits.create(1, velocity=1.0))
    assert not report.feasible
    worst = report.worst["velocity_jump"]
    assert worst.time == 1.0 and worst.value == pytest.approx(0.7)
    assert worst.ratio == pytest.approx(0.7 / (verify.TOLERANCE * 1.0))
    assert report.max_ratio["velocity"] == pytest.approx(0.9)


def test_a_position_step_is_infeasible_and_unlimited_velocity_is_scaled_by_the_peak_speed():
    report = verify.check(TwoRamps(0.5, 0.5, jump=1e-3), Limits.create(1, acceleration=1.0))
    assert not report.feasible
    assert report.worst["position_jump"].ratio == pytest.approx(1e-3 / verify.POSITION_JUMP, rel=1e-6)
    report = verify.check(TwoRamps(0.5, 0.5 + 1e-5), Limits.create(1, acceleration=1.0))
    # a step of 1e-5 against 1e-3 x the peak speed 0.50001
    assert report.max_ratio["velocity_jump"] == pytest.approx(1e-5 / (1e-3 * 0.50001), rel=1e-6)


def _dense_and_exact_torques(trajectory, robot, limit, monkeypatch):
    """The dense check's torques at its own times (``evaluate_densely``) with the number of samples
    it gave to RNEA, and RNEA of every sample."""
    t = verify.check_times(trajectory)
    calls = []
    inverse_dynamics = robot.inverse_dynamics

    def counted(q, qd, qdd):
        calls.append(len(q))
        return inverse_dynamics(q, qd, qdd)

    with monkeypatch.context() as patch:
        patch.setattr(robot, "inverse_dynamics", counted)
        dense = trajectory.evaluate_densely(t, robot, torque_limit=limit).torques
    exact = trajectory.evaluate_with_torques(t, robot).torques
    return dense, sum(calls), exact


@pytest.mark.parametrize("case", ["cubic with a corner", "blended", "coarse grid", "jerk-limited"])
def test_dense_torques_from_path_dynamics_are_rnea_within_the_interpolation_error(case, monkeypatch):
    """The dense check's torques of a path-following trajectory, tau = m s_ddot + c s_dot^2 + g with
    m, c, g from the stage ends (core.trajectory.torques_along_path), against RNEA of every sample:
    within twice INTERPOLATION_ERROR of the limits (the interpolation's error and the estimate of
    it that moves each reading away from zero) and no smaller in magnitude; on the solver's own
    grids nearly every sample is read that way (all but a corner's or a path end's few stages), on a
    coarse grid (knots inside its stages) none is, and the check's verdict is RNEA's."""
    from core.dynamics import INTERPOLATION_ERROR
    from core.jerk import time_optimal_jerk
    from core.robots import load_builtin
    from core.topp import time_optimal
    from tests.planner_paths import polyline

    robot = load_builtin("panda")
    waypoints = polyline(8, robot.position_lower, robot.position_upper, seed=3)
    torque = 0.5 * robot.effort_limit
    limits = Limits.create(robot.dof, velocity=robot.velocity_limit, acceleration=6.0, torque=torque)
    if case == "cubic with a corner":
        trajectory = time_optimal(JointPath(waypoints, corners=[4]), limits, robot).trajectory
    elif case == "blended":
        trajectory = time_optimal(JointPath(waypoints, interpolation="blended"), limits, robot).trajectory
    elif case == "coarse grid":  # 11 stages over 7 knot intervals: knots inside stages, pieces of 1-2 stages
        path = JointPath(waypoints)
        trajectory = PathTrajectory(path, PathTiming(np.linspace(*path.interval, 12), np.full(12, 0.04)))
    else:
        jerk_limits = Limits.create(robot.dof, velocity=robot.velocity_limit, acceleration=6.0, torque=torque,
                                    jerk=200.0)
        trajectory = time_optimal_jerk(JointPath(waypoints, interpolation="blended"), jerk_limits, robot).trajectory
    dense, by_rnea, exact = _dense_and_exact_torques(trajectory, robot, torque, monkeypatch)
    assert np.all(np.abs(dense - exact) <= 2 * INTERPOLATION_ERROR * torque)
    assert np.all(np.abs(dense) >= np.abs(exact) - 1e-12 * torque)
    if case == "coarse grid":
        assert by_rnea == len(exact)
    else:
        assert by_rnea < 0.05 * len(exact)
    report = verify.check(trajectory, limits, robot)
    assert report.max_ratio["torque"] == pytest.approx(np.max(np.abs(exact) / torque), abs=2 * INTERPOLATION_ERROR)


def test_a_stage_that_ends_at_a_corner_is_not_interpolated_across_it():
    """At a corner q' steps, and the node there holds the next piece's m, c, g (the path reads the
    piece after a break): DynamicsBetween leaves it out of the piece before, whose last stage is
    then read by RNEA, however smooth the values look (here they do not step at all)."""
    from core.dynamics import DynamicsBetween

    nodes = np.linspace(0.0, 2.0, 21)  # a corner at 1.0, node 10
    dyn = [np.cos(nodes)[:, None] * np.ones((1, 2)) for _ in range(3)]
    stages = np.arange(20)
    plain = DynamicsBetween(nodes, dyn, np.array([0.0, 1.0, 2.0]), stages)
    cornered = DynamicsBetween(nodes, dyn, np.array([0.0, 1.0, 2.0]), stages, corners=np.array([1.0]))
    assert plain.usable.all()
    assert not cornered.usable[9] and np.delete(cornered.usable, 9).all()
    with pytest.raises(ValueError, match="five nodes"):
        cornered.torques(np.array([9]), np.array([0.95]), np.array([1.0]), np.array([0.0]))
    # the stage before it is interpolated from nodes 5..9 only: exact for a cubic, as without the corner
    cubic = [(nodes**3)[:, None] * np.ones((1, 2)) for _ in range(3)]
    tau = DynamicsBetween(nodes, cubic, np.array([0.0, 1.0, 2.0]), stages, corners=np.array([1.0])).torques(
        np.array([8]), np.array([0.85]), np.array([1.0]), np.array([1.0]))
    np.testing.assert_allclose(tau, 3 * 0.85**3, rtol=1e-12)


def test_a_denser_check_only_adds_samples():
    """A trajectory's check_per_piece (40 for the CasADi answers) adds to the default sampling and
    takes none of it away: the 1000 uniform samples of a trajectory of under 100 pieces stayed only
    while per_piece x pieces was under 1000, so a 60-stage CasADi answer lost them at 40 a piece and
    read one case lower than at 10 (1.000343 against 1.000458)."""
    from core.trajectory import JerkTimedTrajectory

    path = JointPath(np.array([[0.0, 0.0], [0.4, 0.2], [1.0, 0.5]]))
    n = 60
    t = np.linspace(0.0, 3.0, n + 1)
    s = path.interval[0] + (path.interval[1] - path.interval[0]) * (3 * (t / 3) ** 2 - 2 * (t / 3) ** 3)
    s_dot = (path.interval[1] - path.interval[0]) * (6 * t / 9 - 6 * t**2 / 27)
    s_ddot = (path.interval[1] - path.interval[0]) * (6 / 9 - 12 * t / 27)
    trajectory = JerkTimedTrajectory(path, t, s, s_dot, s_ddot, np.diff(s_ddot) / np.diff(t))
    assert trajectory.check_per_piece == 40
    default, sparse = verify.check_times(trajectory), verify.check_times(trajectory, verify.PER_PIECE)
    assert np.isin(sparse, default).all() and default.size > sparse.size
    assert sparse.size > verify.MIN_SAMPLES  # the uniform samples are there, and kept
