"""Task-space paths (core.cartesian) and the frame kinematics they rest on (core.robots).

References are independent of the code under test: pinocchio's own exp3 / exp6 / log3, scipy's
quaternions, finite differences of forward kinematics, the geometry of a line and of a helix,
and the Panda's reach.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from core import cartesian as ca
from core import robots, topp, verify
from core.errors import BudgetExceeded, Infeasible, InvalidInput
from core.limits import Limits
from core.trajectory import Trajectory

PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785])
UR5_Q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
UR5_WRIST_SINGULAR = np.array([0.0, -1.2, 1.5, -1.9, 0.0, 0.0])  # wrist_2 = 0: wrist 1 and 3 axes align
ARMS = {"panda": ("panda_hand", PANDA_Q0), "ur5": ("tool0", UR5_Q0)}


def arm(name):
    robot = robots.load_builtin(name)
    frame, q0 = ARMS[name]
    return robot, frame, robots.frame_id(robot, frame), q0


def fk(robot, fid, q):
    p, R = robots.frame_placements(robot, np.atleast_2d(q), fid)
    return p, R


# --- SE(3) helpers --------------------------------------------------------------------------------


def test_exp3_and_exp6_match_pinocchio():
    rng = np.random.default_rng(0)
    w = np.vstack((rng.normal(size=(20, 3)), 1e-8 * rng.normal(size=(3, 3)), np.zeros((1, 3))))
    v = rng.normal(size=w.shape)
    R = ca.exp3(w)
    p, R6 = ca.exp6(v, w)
    for k in range(w.shape[0]):
        np.testing.assert_allclose(R[k], pin.exp3(w[k]), atol=1e-12)
        ref = pin.exp6(pin.Motion(v[k], w[k]))
        np.testing.assert_allclose(R6[k], ref.rotation, atol=1e-12)
        np.testing.assert_allclose(p[k], ref.translation, atol=1e-12)
        assert ca.rotation_angle(R[k][None])[0] == pytest.approx(np.linalg.norm(pin.log3(R[k])), abs=1e-12)


def test_quaternions_follow_ros_order_and_round_trip():
    rots = Rotation.random(30, random_state=3)
    for xyzw in rots.as_quat():
        np.testing.assert_allclose(
            ca.rotation_from_quaternion(xyzw, ()), Rotation.from_quat(xyzw).as_matrix(), atol=1e-14
        )
    q = ca.quaternions(rots.as_matrix())
    np.testing.assert_allclose(np.abs(np.einsum("ki,ki->k", q, rots.as_quat())), 1.0, atol=1e-14)
    assert (np.einsum("ki,ki->k", q[1:], q[:-1]) >= 0).all()  # no sign flips along a sequence
    # [x, y, z, w]: a quarter turn about z
    np.testing.assert_allclose(
        ca.rotation_from_quaternion([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], ()),
        [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15,
    )


@pytest.mark.parametrize("xyzw", [[0, 0, 0, 0], [0, 0, 0, 2], [1, 1, 0, 0]])
def test_non_unit_quaternions_are_rejected(xyzw):
    with pytest.raises(InvalidInput) as err:
        ca.rotation_from_quaternion(xyzw, ("cartesian", "poses", 1, "orientation"))
    assert err.value.field == ("cartesian", "poses", 1, "orientation")


def test_near_unit_quaternion_is_normalised():
    R = ca.rotation_from_quaternion([0, 0, 0, 1.0005], ())
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)


# --- The commanded path ---------------------------------------------------------------------------


def _two_poses(angle=1.0):
    R0 = Rotation.from_rotvec([np.pi, 0, 0]).as_matrix()
    R1 = R0 @ Rotation.from_rotvec([0, 0, angle]).as_matrix()
    return np.array([[0.4, -0.1, 0.5], [0.5, 0.2, 0.4]]), np.array([R0, R1])


def test_decoupled_is_a_line_and_a_slerp_screw_is_a_helix_with_the_same_rotation():
    P, R = _two_poses()
    line, screw = ca.TaskPath(P, R, "decoupled"), ca.TaskPath(P, R, "screw")
    assert line.length == pytest.approx(np.hypot(np.linalg.norm(P[1] - P[0]), 0.1 * 1.0))
    s = np.linspace(0, line.length, 101)
    tau = s / line.length
    p_l, R_l = line.pose(s)
    p_s, R_s = screw.pose(s)
    np.testing.assert_allclose(p_l, P[0] + tau[:, None] * (P[1] - P[0]), atol=1e-14)
    np.testing.assert_allclose(R_s, R_l, atol=1e-12)  # same rotation, about one fixed axis
    np.testing.assert_allclose(ca.rotation_angle(np.swapaxes(R[0], 0, 1) @ R_l), tau * 1.0, atol=1e-12)
    np.testing.assert_allclose(p_s[-1], P[1], atol=1e-12)
    np.testing.assert_allclose(R_s[-1], R[1], atol=1e-12)
    # Helix: constant distance from the screw axis, linear advance along it.
    twist = pin.log6(pin.SE3(R[0], P[0]).actInv(pin.SE3(R[1], P[1])))
    w, v = twist.angular, twist.linear
    axis = R[0] @ w / np.linalg.norm(w)
    centre = P[0] + R[0] @ (np.cross(w, v) / (w @ w))
    rel = p_s - centre
    along = rel @ axis
    radius = np.linalg.norm(rel - along[:, None] * axis, axis=1)
    np.testing.assert_allclose(radius, radius[0], atol=1e-12)
    np.testing.assert_allclose(along - along[0], tau * (w @ v) / np.linalg.norm(w), atol=1e-12)
    off_line = np.linalg.norm(p_s - p_l, axis=1).max()
    assert off_line > 0.01  # centimetres, not rounding


def test_half_turns_and_repeated_poses_are_rejected():
    P, R = _two_poses(angle=np.pi)
    with pytest.raises(InvalidInput) as err:
        ca.TaskPath(P, R, "screw")
    assert err.value.field == ("cartesian", "poses", 1, "orientation")
    with pytest.raises(InvalidInput) as err:
        ca.TaskPath(np.array([P[0], P[0]]), np.array([R[0], R[0]]), "decoupled")
    assert err.value.field == ("cartesian", "poses", 1)


# --- Frame kinematics -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_frame_speeds_match_finite_differences_of_forward_kinematics(name):
    robot, _frame, fid, q0 = arm(name)
    rng = np.random.default_rng(1)
    q = q0 + 0.3 * rng.normal(size=(5, robot.dof))
    qd = rng.normal(size=q.shape)
    h = 1e-6
    p_plus, R_plus = fk(robot, fid, q + h * qd)
    p_minus, R_minus = fk(robot, fid, q - h * qd)
    linear = np.linalg.norm(p_plus - p_minus, axis=1) / (2 * h)
    angular = ca.rotation_angle(np.swapaxes(R_minus, 1, 2) @ R_plus) / (2 * h)
    speeds = robots.frame_speeds(robot, q, qd, fid)
    np.testing.assert_allclose(speeds[:, 0], linear, rtol=1e-6)
    np.testing.assert_allclose(speeds[:, 1], angular, rtol=1e-6)


def test_unknown_frame_lists_the_links():
    robot = robots.load_builtin("panda")
    with pytest.raises(InvalidInput) as err:
        robots.frame_id(robot, "gripper")
    assert err.value.field == ("cartesian", "frame")
    assert "panda_hand" in str(err.value) and "panda_link8" in str(err.value)


# --- Inverse kinematics along the path ------------------------------------------------------------


def _line(name, offset, interpolation="decoupled"):
    robot, frame, fid, q0 = arm(name)
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0], p0[0] + offset])
    plan = ca.plan(robot, frame, P, np.array([R0[0], R0[0]]), interpolation, q0)
    return robot, fid, plan, P, R0[0]


@pytest.mark.parametrize("name, offset", [("panda", [0.0, 0.3, -0.15]), ("ur5", [0.1, 0.2, 0.1])])
def test_straight_line_stays_on_the_line_with_the_commanded_orientation(name, offset):
    robot, fid, plan, P, R0 = _line(name, offset)
    s = np.linspace(*plan.path.interval, 5001)
    q = plan.path(s)
    p, R = fk(robot, fid, q)
    direction = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
    rel = p - P[0]
    along = rel @ direction
    assert np.linalg.norm(rel - along[:, None] * direction, axis=1).max() <= 1e-4
    assert along.min() >= -1e-4 and along.max() <= np.linalg.norm(P[1] - P[0]) + 1e-4
    assert ca.rotation_angle(R0.T @ R).max() <= 1e-3
    np.testing.assert_array_equal(q[0], ARMS[name][1])  # starts exactly at the initial configuration
    np.testing.assert_allclose(p[-1], P[1], atol=1e-8)
    # continuous: no joint moves more than a smooth path would between close samples
    assert np.abs(np.diff(q, axis=0)).max() < 20 * np.abs(np.diff(q, axis=0)).mean() + 1e-3
    assert plan.path.knots.size < 200


def test_screw_and_decoupled_both_reach_the_end_pose_but_only_decoupled_is_straight():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0], p0[0] + [0.0, 0.3, -0.1]])
    R = np.array([R0[0], R0[0] @ Rotation.from_rotvec([0, 0, 0.8]).as_matrix()])
    off = {}
    for interpolation in ("screw", "decoupled"):
        plan = ca.plan(robot, frame, P, R, interpolation, q0)
        s = np.linspace(*plan.path.interval, 2001)
        p, Rs = fk(robot, fid, plan.path(s))
        np.testing.assert_allclose(p[-1], P[1], atol=1e-8)
        assert ca.rotation_angle((R[1].T @ Rs[-1])[None])[0] < 1e-8
        d = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
        rel = p - P[0]
        off[interpolation] = np.linalg.norm(rel - (rel @ d)[:, None] * d, axis=1).max()
        p_cmd, R_cmd = plan.task.pose(s)
        dp, dr = ca.pose_errors(p, Rs, p_cmd, R_cmd)
        assert dp.max() <= 1e-4 and dr.max() <= 1e-3
    assert off["decoupled"] <= 1e-4
    assert off["screw"] > 0.02


def test_tighter_tolerance_needs_more_points_and_holds():
    robot, frame, fid, q0 = arm("ur5")
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0], p0[0] + [0.1, 0.2, 0.1], p0[0] + [0.2, 0.1, -0.1]])
    R = np.array([R0[0]] * 3)
    loose = ca.plan(robot, frame, P, R, "decoupled", q0, 1e-3, 1e-2)
    tight = ca.plan(robot, frame, P, R, "decoupled", q0, 1e-6, 1e-5)
    assert tight.path.knots.size > loose.path.knots.size
    s = np.linspace(*tight.path.interval, 20001)
    p, Rs = fk(robot, fid, tight.path(s))
    dp, dr = ca.pose_errors(p, Rs, *tight.task.pose(s))
    assert dp.max() <= 1e-6 and dr.max() <= 1e-5  # the corner at poses[1] included
    with pytest.raises(BudgetExceeded) as err:
        ca.plan(robot, frame, P, R, "decoupled", q0, 1e-6, 1e-5, max_points=tight.path.knots.size - 1)
    assert err.value.field == ("cartesian", "tolerance")


def test_pose_outside_the_workspace_is_named_where_the_reach_ends():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0], [1.4, 0.0, p0[0][2]]])
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, frame, P, np.array([R0[0], R0[0]]), "decoupled", q0)
    e = err.value
    assert e.field == ("cartesian", "poses", 1)
    assert e.details["reason"] == "unreachable" and e.details["pose_index"] == 1
    assert 0 < e.details["fraction"] < 1
    where = P[0] + e.details["fraction"] * (P[1] - P[0])
    shoulder = np.array([0.0, 0.0, 0.333])  # panda_joint2's axis; the arm from there is ~0.86 m + hand
    assert 0.75 < np.linalg.norm(where - shoulder) < 1.1


def test_screw_through_the_ur5_wrist_singularity_is_named_halfway():
    robot, frame, fid, _ = arm("ur5")
    qa, qb = UR5_WRIST_SINGULAR + [0, 0, 0, 0, 0.3, 0], UR5_WRIST_SINGULAR - [0, 0, 0, 0, 0.3, 0]
    (pa, Ra), (pb, Rb) = fk(robot, fid, qa), fk(robot, fid, qb)
    P, R = np.array([pa[0], pb[0]]), np.array([Ra[0], Rb[0]])
    # A turn of wrist_2 alone is a screw motion: it passes wrist_2 = 0 halfway.
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, frame, P, R, "screw", qa)
    assert err.value.details["reason"] == "singular"
    assert err.value.details["fraction"] == pytest.approx(0.5, abs=1e-6)
    assert err.value.field == ("cartesian", "poses", 1)
    # The straight line between the same poses passes close by: joint rates explode.
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, frame, P, R, "decoupled", qa)
    assert err.value.details["reason"] == "near-singular"
    assert err.value.details["fraction"] == pytest.approx(0.5, abs=0.02)
    # A singular pose given as a pose is named by its index.
    ps, Rs = fk(robot, fid, UR5_WRIST_SINGULAR)
    qc = UR5_WRIST_SINGULAR + [-0.15, -0.05, 0.05, 0, -0.4, 0]
    pc, Rc = fk(robot, fid, qc)
    qa2 = UR5_WRIST_SINGULAR + [0.15, 0.05, -0.05, 0, 0.4, 0]
    pa2, Ra2 = fk(robot, fid, qa2)
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, frame, np.array([pa2[0], ps[0], pc[0]]), np.array([Ra2[0], Rs[0], Rc[0]]), "decoupled", qa2)
    assert err.value.details["reason"] == "singular" and err.value.details["pose_index"] == 1
    assert err.value.details["fraction"] == 0.0 and err.value.field == ("cartesian", "poses", 1)


def test_initial_configuration_must_hold_the_frame_at_the_first_pose():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0] + [0.0, 0.0, 0.01], p0[0] + [0.0, 0.2, 0.0]])
    with pytest.raises(InvalidInput) as err:
        ca.plan(robot, frame, P, np.array([R0[0], R0[0]]), "decoupled", q0)
    assert err.value.field == ("initial_configuration",)
    np.testing.assert_allclose(err.value.details["position"], p0[0], atol=1e-12)
    assert err.value.details["position_error"] == pytest.approx(0.01)


# --- Frame speed limits in the time-optimal solve -------------------------------------------------


def test_frame_speed_limit_binds_and_holds_against_finite_differences():
    robot, fid, plan, P, _ = _line("panda", [0.0, 0.3, -0.15])
    base = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=5.0)
    limit = ca.FrameSpeedLimit(robot, "panda_hand", fid, linear=0.1, angular=0.5)
    limits = base.with_frame_speed(limit)
    result = topp.time_optimal(plan.path, limits)
    report = verify.check(result.trajectory, limits, robot)
    ratio = report.max_ratio["cartesian_linear_velocity"]
    assert 1 - 1e-3 <= ratio <= 1 + 1e-3
    assert report.feasible
    # Independent: the frame's speed from positions by central differences in time.
    t = np.linspace(0, result.trajectory.duration, 20001)
    p, _ = fk(robot, fid, result.trajectory.evaluate(t, jerk=False).positions)
    speed = np.linalg.norm(p[2:] - p[:-2], axis=1) / (t[2:] - t[:-2])
    assert speed.max() <= 0.1 * (1 + 1e-3)
    assert speed.max() >= 0.1 * (1 - 2e-3)
    # A straight line at constant speed: the duration is at least length / speed limit.
    assert result.trajectory.duration >= np.linalg.norm(P[1] - P[0]) / 0.1
    # and the limit is what slows it down
    free = topp.time_optimal(plan.path, base)
    assert free.trajectory.duration < 0.7 * result.trajectory.duration


def test_angular_speed_limit_binds_on_a_pure_rotation():
    robot, frame, fid, q0 = arm("ur5")
    p0, R0 = fk(robot, fid, q0)
    R1 = R0[0] @ Rotation.from_rotvec([0.0, 0.0, 1.0]).as_matrix()
    plan = ca.plan(robot, frame, np.array([p0[0], p0[0]]), np.array([R0[0], R1]), "screw", q0)
    base = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=10.0)
    limits = base.with_frame_speed(ca.FrameSpeedLimit(robot, frame, fid, angular=0.4))
    result = topp.time_optimal(plan.path, limits)
    report = verify.check(result.trajectory, limits, robot)
    assert report.max_ratio["cartesian_angular_velocity"] == pytest.approx(1.0, abs=1e-3)
    assert "cartesian_linear_velocity" not in report.max_ratio
    assert result.trajectory.duration >= 1.0 / 0.4


def test_joint_limit_is_named_where_the_joint_reaches_it():
    robot, frame, fid, _ = arm("ur5")
    q0 = UR5_Q0.copy()
    q0[5] = 6.0  # wrist_3, limit 2 pi; tool0's z axis is wrist_3's axis
    p0, R0 = fk(robot, fid, q0)
    R1 = R0[0] @ Rotation.from_rotvec([0.0, 0.0, 1.0]).as_matrix()
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, frame, np.array([p0[0], p0[0]]), np.array([R0[0], R1]), "screw", q0)
    d = err.value.details
    assert d["reason"] == "joint-limit" and d["joint"] == "wrist_3_joint"
    # a turn of the tool about its own axis is a turn of wrist_3 alone: the limit is met after 2 pi - 6 rad
    assert d["fraction"] == pytest.approx((2 * np.pi - 6.0) / 1.0, abs=2e-4)
    assert err.value.field == ("cartesian", "poses", 1)


def test_positions_far_away_are_rejected():
    P, R = _two_poses()
    P[1, 0] = 1e6
    with pytest.raises(InvalidInput) as err:
        ca.TaskPath(P, R, "decoupled")
    assert err.value.field == ("cartesian", "poses", 1, "position")


def test_one_joint_model_turns_by_the_commanded_angle(pendulum):
    # The pendulum's hinge is about y at the origin: a pure turn of its link about y is the joint angle,
    # and along the path q(s) = s / ROTATION_SCALE (the pose distance of a turn is 0.1 m per rad).
    R1 = Rotation.from_rotvec([0.0, 0.4, 0.0]).as_matrix()
    plan = ca.plan(pendulum.robot, "arm", np.zeros((2, 3)), np.array([np.eye(3), R1]), "screw", np.array([0.0]))
    s = np.linspace(*plan.path.interval, 101)
    np.testing.assert_allclose(plan.path(s)[:, 0], s / ca.ROTATION_SCALE, atol=1e-9)
    assert plan.path.interval[1] == pytest.approx(0.4 * ca.ROTATION_SCALE)


class _Opaque(Trajectory):
    """A trajectory that hides its path and timing: only evaluate() is known."""

    def __init__(self, inner):
        self.inner, self.duration, self.dof = inner, inner.duration, inner.dof

    def evaluate(self, t, jerk=True):
        return self.inner.evaluate(t, jerk)


def test_tracking_recovers_the_path_position_of_any_trajectory():
    robot, fid, plan, P, _ = _line("panda", [0.0, 0.3, -0.15])
    base = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=5.0)
    traj = topp.time_optimal(plan.path, base).trajectory
    t = verify.check_times(traj)
    direct = ca.tracking(plan, traj, t)
    opaque = _Opaque(traj)
    np.testing.assert_allclose(ca.path_positions(plan, opaque, t), traj.timing.at_time(t)[0], atol=1e-7)
    recovered = ca.tracking(plan, opaque, t)
    assert recovered.position == pytest.approx(direct.position, rel=1e-3, abs=1e-9)
    assert recovered.orientation == pytest.approx(direct.orientation, rel=1e-3, abs=1e-9)
    assert ca.path_times(plan, opaque, plan.task.knots) is None


def test_a_line_given_as_many_close_poses_is_followed_and_the_cap_names_the_poses():
    # 1500 poses 0.2 mm apart on a 0.3 m line: one IK point per pose fits the 2000-point cap (two
    # per segment did not: 2999 points, refused as if the path were too long).
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    tau = np.linspace(0.0, 1.0, 1500)[:, None]
    P = p0[0] + tau * np.array([0.0, 0.3, -0.15])
    plan = ca.plan(robot, frame, P, np.repeat(R0, 1500, axis=0), "decoupled", q0)
    assert plan.path.knots.size <= ca.MAX_POINTS
    s = np.linspace(*plan.path.interval, 20001)
    p, R = fk(robot, fid, plan.path(s))
    direction = (P[-1] - P[0]) / np.linalg.norm(P[-1] - P[0])
    rel = p - P[0]
    assert np.linalg.norm(rel - (rel @ direction)[:, None] * direction, axis=1).max() <= 1e-4
    assert ca.rotation_angle(R0[0].T @ R).max() <= 1e-3
    np.testing.assert_allclose(p[-1], P[-1], atol=1e-8)
    with pytest.raises(BudgetExceeded) as err:
        ca.plan(robot, frame, P, np.repeat(R0, 1500, axis=0), "decoupled", q0, max_points=1000)
    assert err.value.field == ("cartesian", "poses")
    assert "1500 poses" in str(err.value) and "1500 inverse-kinematics points" in str(err.value)


def test_frame_speed_bound_of_a_huge_limit_is_unlimited_without_warnings():
    # A client may send 1e300 m/s; (1e300 / rate)^2 overflows to inf, the bound of no limit, and
    # must not warn (a RuntimeWarning per solve, or an error where warnings are errors).
    robot, frame, fid, q0 = arm("panda")
    limit = ca.FrameSpeedLimit(robot, frame, fid, linear=1e300, angular=0.5)
    qd = np.zeros((2, robot.dof))
    qd[0, 0] = 1.0  # a turn of joint 1 moves and turns the hand; none does nothing
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x = limit.x_bound(np.array([q0, q0]), qd)
    w = robots.frame_speeds(robot, q0[None], qd[:1], fid)[0, 1]
    assert x[0] == pytest.approx((0.5 / w) ** 2, rel=1e-12)
    assert x[1] == np.inf


# Two task-space paths with sharp bends (found by a seeded fuzz of the API): the time-optimal
# solve's repair of stages used to sample acceleration and torque only at the middle of a stage,
# where the bend's peak is not; the dense check then refused the trajectory (torque 3.7% over,
# acceleration 0.19% over). Poses 1.. as sent; pose 0 is the UR5's tool0 at UR5_Q0.
BENDS = {
    "torque": (
        "screw",
        [[0.5907832012548913, 0.2892029248382423, 0.6180969721150085],
         [0.4919676950399242, 0.43385495214132586, 0.17884563250840438]],
        [[0.7236245659069611, -0.6298836386516826, 0.272047718725189, -0.07486072475803764],
         [0.7767910729174619, -0.6143792793120013, -0.1331194660404041, 0.03758906688017542]],
        (1.497253138103728e-06, 0.03008393821563539), dict(torque="model"), 0.41755480254798355,
    ),
    "acceleration": (
        "screw",
        [[0.5180994237530858, 0.1255622139912531, 0.21042902842163644],
         [0.6432918541738757, 0.12871701745726666, 0.31354844515224684],
         [0.6187370452434022, 0.022686421097312753, 0.26701827162791586],
         [0.4772841412859932, -0.23807877551074663, 0.7636879121349981]],
        [[-0.6006678403927089, 0.7723686560917123, 0.1799357542729067, 0.10133078969040715],
         [0.7265677534321983, -0.681991960622814, 0.064105342070944, -0.038179957636795894],
         [0.7190282541576598, -0.6928753892721214, 0.03699145989118573, -0.039416957760746954],
         [0.7150041638383546, -0.5823291011505016, 0.23371758411900576, -0.308282264362775]],
        (0.00019101091801768984, 3.661014056944368e-05), dict(acceleration=11.672463864124714), 0.2676111072745358,
    ),
}


@pytest.mark.parametrize("case", list(BENDS))
def test_time_optimal_motion_through_sharp_bends_passes_the_dense_check(case):
    interpolation, positions, quats, tol, limit, start_speed = BENDS[case]
    robot, frame, fid, q0 = arm("ur5")
    p0, R0 = fk(robot, fid, q0)
    P = np.vstack((p0, positions))
    R = np.concatenate((R0, Rotation.from_quat(quats).as_matrix()))
    plan = ca.plan(robot, frame, P, R, interpolation, q0, *tol)
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, **limit)
    result = topp.time_optimal(plan.path, limits, robot, start_path_velocity=start_speed)
    report = verify.check(result.trajectory, limits, robot)
    assert report.feasible, report.max_ratio


@pytest.mark.parametrize("frame", ["panda_link2", "panda_link4"])
def test_a_link_moved_by_fewer_than_six_joints_is_not_singular_everywhere(frame):
    # A turn of joint 1 carries panda_link2 (moved by joints 1-2) or panda_link4 (1-4) about the
    # base z axis: a screw motion that joint 1 alone follows, q1 linear in the path, the other joints
    # still. It used to be refused as "singular": the Jacobian's columns of the joints beyond the
    # link are zero, so its sixth singular value is 0 whatever the configuration.
    robot = robots.load_builtin("panda")
    fid = robots.frame_id(robot, frame)
    q0 = PANDA_Q0
    q1 = q0 + np.array([0.5, 0, 0, 0, 0, 0, 0])
    P, R = fk(robot, fid, np.array([q0, q1]))
    plan = ca.plan(robot, frame, P, R, "screw", q0)
    s = np.linspace(*plan.path.interval, 501)
    q = plan.path(s)
    np.testing.assert_allclose(q[:, 0], q0[0] + 0.5 * s / plan.path.interval[1], atol=1e-6)
    np.testing.assert_allclose(q[:, 1:], np.broadcast_to(q0[1:], (s.size, 6)), atol=1e-9)
    # A frame no joint moves is still singular (it cannot follow any motion).
    base = robots.frame_id(robot, "panda_link0")
    p_base, R_base = fk(robot, base, q0)
    with pytest.raises(Infeasible) as err:
        ca.plan(robot, "panda_link0", np.array([p_base[0], p_base[0] + [0, 0, 0.1]]), np.repeat(R_base, 2, axis=0),
                "decoupled", q0)
    assert err.value.details["reason"] == "singular"


# --- Corners between segments -----------------------------------------------------------------------


def test_turn_angles_of_unit_twists_match_the_geometry():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    p, R = p0[0], R0[0]
    d = np.array([0.0, 0.1, -0.05])
    # collinear poses (unequal steps): tangent, no corner
    line = ca.TaskPath(np.array([p, p + d, p + 2.5 * d]), np.array([R, R, R]), "decoupled")
    assert line.turn_angles()[0] == pytest.approx(0.0, abs=1e-12)
    assert line.corners().size == 0
    # an L: the direction of travel turns by a right angle
    ell = ca.TaskPath(np.array([p, p + [0, 0.2, 0], p + [0, 0.2, -0.1]]), np.array([R, R, R]), "decoupled")
    assert ell.turn_angles()[0] == pytest.approx(np.pi / 2, abs=1e-12)
    np.testing.assert_array_equal(ell.corners(), [1])
    # straight on, but the second segment also turns the hand by 0.3 rad: the unit twist (in m and
    # 0.1 m per rad) goes from (d, 0) / |d| to (d, 0.03 axis) / sqrt(|d|^2 + 0.03^2)
    R2 = R @ Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix()
    turn = ca.TaskPath(np.array([p, p + d, p + 2 * d]), np.array([R, R, R2]), "decoupled")
    assert turn.turn_angles()[0] == pytest.approx(np.arctan2(0.03, np.linalg.norm(d)), rel=1e-9)
    # one screw motion continued (poses X0 exp(k xi) with steps 1 and 2): tangent, no corner
    xi = pin.Motion(np.array([0.05, 0.02, 0.0]), np.array([0.0, 0.0, 0.4]))
    X = [pin.SE3(R, p) * pin.exp6(xi * k) for k in (0.0, 1.0, 3.0)]
    screw = ca.TaskPath(np.array([x.translation for x in X]), np.array([x.rotation for x in X]), "screw")
    assert screw.turn_angles()[0] == pytest.approx(0.0, abs=1e-9)
    assert screw.corners().size == 0


def _dense_times(trajectory, around, width=1e-3):
    return np.union1d(np.linspace(0.0, trajectory.duration, 20001), around + np.linspace(-width, width, 201))


@pytest.mark.parametrize(
    "name, legs, turn, interpolation",
    [
        ("panda", ([0.0, 0.2, 0.0], [0.0, 0.0, -0.2]), 0.0, "decoupled"),  # an L, hand fixed
        ("ur5", ([0.0, 0.1, 0.0], [0.05, 0.05, 0.0]), 0.5, "screw"),  # 40 degrees, turning the tool
    ],
)
def test_a_corner_is_followed_by_stopping_there(name, legs, turn, interpolation):
    robot, frame, fid, q0 = arm(name)
    p0, R0 = fk(robot, fid, q0)
    P = np.array([p0[0], p0[0] + legs[0], p0[0] + legs[0] + legs[1]])
    R = np.array([R0[0], R0[0] @ Rotation.from_rotvec([0.0, 0.0, turn]).as_matrix(), R0[0]])
    plan = ca.plan(robot, frame, P, R, interpolation, q0)
    np.testing.assert_array_equal(plan.task.corners(), [1])
    assert plan.path.corner_knots.tolist() == [plan.task.knots[1]]
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=2.0)
    limits = limits.with_frame_speed(ca.FrameSpeedLimit(robot, frame, fid, 0.3, 0.5))
    result = topp.time_optimal(plan.path, limits, robot)
    traj = result.trajectory
    report = verify.check(traj, limits, robot)
    assert report.feasible, report.max_ratio
    assert max(report.max_ratio["acceleration"], report.max_ratio["cartesian_linear_velocity"]) > 0.999  # binds
    # the grid holds the corner, at rest
    assert plan.task.knots[1] in traj.timing.s
    assert traj.timing.x[traj.timing.s == plan.task.knots[1]][0] == 0.0
    t_c = traj.timing.time_at(plan.task.knots[1:2])[0]
    t = _dense_times(traj, t_c)
    samples = traj.evaluate(t, jerk=False)
    p, Rk = fk(robot, fid, samples.positions)
    # forward kinematics against the commanded path, both legs (independent of core.cartesian:
    # distance to the polyline, and the slerp's rotation angle at most the commanded turn)
    dist = np.full(t.size, np.inf)
    for a, b in zip(P[:-1], P[1:], strict=True):
        w = np.clip((p - a) @ (b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        dist = np.minimum(dist, np.linalg.norm(p - (a + w[:, None] * (b - a)), axis=1))
    if interpolation == "decoupled":
        assert dist.max() <= plan.position_tolerance
    deviation = ca.tracking(plan, traj, t)
    assert deviation.position <= plan.position_tolerance and deviation.orientation <= plan.orientation_tolerance
    np.testing.assert_allclose(p[-1], P[-1], atol=plan.position_tolerance)
    # the frame stops at the corner and its speed grows from zero on both sides
    speed = robots.frame_speeds(robot, samples.positions, samples.velocities, fid)
    at = samples.positions[t == t_c], samples.velocities[t == t_c]
    assert np.abs(at[1]).max() == 0.0
    near = np.abs(t - t_c) <= 1e-4
    assert speed[near].max() <= 1e-3 * speed.max(axis=0).max()
    assert speed.max(axis=0)[0] > 0.1  # and it does move: this is not a stalled solve
    # the joint velocity is continuous: no step between consecutive dense samples near the corner
    qd = samples.velocities[np.abs(t - t_c) <= 1e-3]
    assert np.abs(np.diff(qd, axis=0)).max() <= 1e-3


def test_collinear_poses_are_passed_without_stopping():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    d = np.array([0.0, 0.1, -0.05])
    P = np.array([p0[0], p0[0] + d, p0[0] + 2.5 * d])
    plan = ca.plan(robot, frame, P, np.repeat(R0, 3, axis=0), "decoupled", q0)
    assert plan.path.corners.size == 0
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, acceleration=2.0)
    limits = limits.with_frame_speed(ca.FrameSpeedLimit(robot, frame, fid, 0.2, None))
    traj = topp.time_optimal(plan.path, limits).trajectory
    assert verify.check(traj, limits, robot).feasible
    t_mid = traj.timing.time_at(plan.task.knots[1:2])
    samples = traj.evaluate(t_mid)
    speed = robots.frame_speeds(robot, samples.positions, samples.velocities, fid)[0, 0]
    assert speed == pytest.approx(0.2, rel=1e-3)  # cruising at the speed limit through the pose


def test_a_corner_below_the_threshold_is_not_a_stop():
    robot, frame, fid, q0 = arm("panda")
    p0, R0 = fk(robot, fid, q0)
    d = np.array([0.0, 0.1, 0.0])
    kink = 0.5 * ca.CORNER_ANGLE  # the second leg turns by half the threshold
    d2 = 0.1 * np.array([0.0, np.cos(kink), -np.sin(kink)])
    task = ca.TaskPath(np.array([p0[0], p0[0] + d, p0[0] + d + d2]), np.repeat(R0, 3, axis=0), "decoupled")
    assert task.turn_angles()[0] == pytest.approx(kink, rel=1e-6)
    assert task.corners().size == 0
