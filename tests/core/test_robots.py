"""core.robots: the built-in registry, closed-form and Pinocchio-independent dynamics checks,
joint subsets and the input errors of model loading."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from core.errors import InvalidInput
from core.robots import BUILTIN_ROBOTS, builtin_names, builtin_urdf, from_urdf, load_builtin

EXPECTED_DOF = {
    "panda": 7,
    "ur5": 6,
    "ur10": 6,
    "kinova": 6,
    "double_pendulum": 2,
    "z1": 6,
    "xarm7": 7,
    "so100": 5,
}


def test_registry_has_the_robots_the_service_documents():
    for name in ("panda", "ur5", "kinova", "double_pendulum"):
        assert name in BUILTIN_ROBOTS
    assert builtin_names() == sorted(BUILTIN_ROBOTS)


@pytest.mark.parametrize("name", sorted(BUILTIN_ROBOTS))
def test_builtin_loads_with_its_dof_and_limit_shapes(name):
    robot = load_builtin(name)
    if name in EXPECTED_DOF:
        assert robot.dof == EXPECTED_DOF[name]
    entry = BUILTIN_ROBOTS[name]
    if entry.joints is not None:
        assert robot.joint_names == entry.joints
    assert len(robot.joint_names) == robot.dof == len(set(robot.joint_names))
    assert robot.model.nv == robot.dof
    for limit in (robot.position_lower, robot.position_upper, robot.velocity_limit, robot.effort_limit):
        assert limit.shape == (robot.dof,)
    assert np.all(robot.position_lower < robot.position_upper)
    for limit in (robot.velocity_limit, robot.effort_limit):
        assert np.all(np.isnan(limit) | (limit > 0))
    summary = robot.summary()
    assert summary["dof"] == robot.dof and summary["joint_names"] == list(robot.joint_names)
    # Dynamics run and have the right shapes at a configuration inside the limits.
    q = _inside_limits(robot, np.random.default_rng(0), 2)
    tau = robot.inverse_dynamics(q, np.zeros_like(q), np.zeros_like(q))
    assert tau.shape == (2, robot.dof) and np.all(np.isfinite(tau))


def test_double_pendulum_declares_no_velocity_or_effort_limits():
    robot = load_builtin("double_pendulum")
    assert np.isnan(robot.velocity_limit).all() and np.isnan(robot.effort_limit).all()
    assert robot.summary()["velocity_limit"] == [None, None]
    assert robot.summary()["effort_limit"] == [None, None]


def test_panda_limits_are_the_urdf_values():
    robot = load_builtin("panda")
    np.testing.assert_allclose(robot.velocity_limit, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(robot.effort_limit, [87.0] * 4 + [12.0] * 3)


def _inside_limits(robot, rng, k: int) -> np.ndarray:
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    return lo + (hi - lo) * rng.uniform(0.1, 0.9, (k, robot.dof))


# -- closed-form dynamics: single pendulum --------------------------------------------------------


def test_pendulum_inverse_dynamics_matches_closed_form(pendulum):
    robot = pendulum.robot
    assert robot.dof == 1 and robot.joint_names == ("hinge",)
    assert robot.velocity_limit[0] == 10.0 and robot.effort_limit[0] == 100.0
    assert (robot.position_lower[0], robot.position_upper[0]) == (-3.0, 3.0)
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, (50, 1))
    qd = rng.uniform(-5, 5, (50, 1))  # a single joint has no velocity-dependent torque
    qdd = rng.uniform(-20, 20, (50, 1))
    tau = robot.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(tau, pendulum.torque(q, qdd), rtol=1e-10, atol=1e-10)
    # At rest, horizontal: the whole weight on a lever of l.
    assert robot.inverse_dynamics([[0.0]], [[0.0]], [[0.0]])[0, 0] == pytest.approx(-pendulum.mgl)


def test_pendulum_path_dynamics_match_closed_form(pendulum):
    """Along q(s) with q', q'': m = I q', c = I q'', g = -mgl cos q."""
    rng = np.random.default_rng(2)
    q, dq, ddq = (rng.uniform(-2, 2, (20, 1)) for _ in range(3))
    m, c, g = pendulum.robot.path_dynamics(q, dq, ddq)
    np.testing.assert_allclose(m, pendulum.inertia * dq, rtol=1e-10)
    np.testing.assert_allclose(c, pendulum.inertia * ddq, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(g, -pendulum.mgl * np.cos(q), rtol=1e-10)


# -- path dynamics consistency --------------------------------------------------------------------


def _check_path_dynamics(robot, seed: int, k: int = 8) -> None:
    """m s_ddot + c s_dot^2 + g is the inverse dynamics of qd = q' s_dot, qdd = q'' s_dot^2 + q' s_ddot."""
    rng = np.random.default_rng(seed)
    q = _inside_limits(robot, rng, k)
    dq = rng.uniform(-1, 1, (k, robot.dof))
    ddq = rng.uniform(-2, 2, (k, robot.dof))
    sd = rng.uniform(0.1, 2.0, (k, 1))
    sdd = rng.uniform(-3.0, 3.0, (k, 1))
    m, c, g = robot.path_dynamics(q, dq, ddq)
    assert m.shape == c.shape == g.shape == (k, robot.dof)
    tau = robot.inverse_dynamics(q, dq * sd, ddq * sd**2 + dq * sdd)
    scale = max(1.0, float(np.abs(tau).max()))
    np.testing.assert_allclose(m * sdd + c * sd**2 + g, tau, rtol=0, atol=1e-9 * scale)
    # g is the torque at rest, m is linear in q'.
    np.testing.assert_allclose(g, robot.inverse_dynamics(q, 0 * dq, 0 * dq), atol=1e-9 * scale)
    m2, _, _ = robot.path_dynamics(q, 2 * dq, ddq)
    np.testing.assert_allclose(m2, 2 * m, atol=1e-9 * scale)


@pytest.mark.parametrize("name", ["panda", "kinova", "ur5"])
def test_path_dynamics_are_consistent_with_inverse_dynamics(name):
    _check_path_dynamics(load_builtin(name), seed=3)


def test_path_dynamics_consistent_on_a_permuted_joint_subset():
    _check_path_dynamics(load_builtin("ur5", ("elbow_joint", "shoulder_pan_joint", "wrist_2_joint")), seed=4)


# -- continuous joints: an independent model ------------------------------------------------------


def _kinova_as_revolute() -> pin.Model:
    """The kinova URDF with its continuous joints declared revolute: same kinematics and inertias,
    one plain angle per joint in Pinocchio (no cos/sin), so no conversion is involved."""
    text = builtin_urdf("kinova")
    assert 'type="continuous"' in text
    return pin.buildModelFromXML(text.replace('type="continuous"', 'type="revolute"'))


def test_kinova_continuous_joints_match_a_revolute_model():
    robot = load_builtin("kinova")
    assert robot.model.nq == 9 and robot.model.nv == 6  # three continuous joints store (cos, sin)
    assert np.isinf(robot.position_lower).sum() == 3
    reference = _kinova_as_revolute()
    assert reference.nq == reference.nv == 6
    assert list(reference.names)[1:] == list(robot.joint_names)
    data = reference.createData()
    rng = np.random.default_rng(5)
    q = rng.uniform(-np.pi, np.pi, (10, 6))
    qd, qdd = rng.uniform(-1, 1, (10, 6)), rng.uniform(-2, 2, (10, 6))
    tau = robot.inverse_dynamics(q, qd, qdd)
    for k in range(10):
        expected = pin.rnea(reference, data, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(tau[k], expected, rtol=1e-10, atol=1e-10)


def test_continuous_joints_are_periodic():
    robot = load_builtin("kinova")
    rng = np.random.default_rng(6)
    q = rng.uniform(-1, 1, (4, 6))
    shift = np.where(robot.continuous, 2 * np.pi, 0.0)  # only continuous joints are periodic
    qd, qdd = rng.uniform(-1, 1, (4, 6)), rng.uniform(-1, 1, (4, 6))
    np.testing.assert_allclose(
        robot.inverse_dynamics(q + shift, qd, qdd), robot.inverse_dynamics(q, qd, qdd), atol=1e-9
    )


# -- joint subsets --------------------------------------------------------------------------------


def _full_ur5() -> tuple[pin.Model, list[str]]:
    model = pin.buildModelFromXML(builtin_urdf("ur5"))
    return model, list(model.names)[1:]


@pytest.mark.parametrize(
    "joints",
    [
        ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"),
        ("elbow_joint", "shoulder_pan_joint", "wrist_2_joint"),  # not in the model's order
    ],
)
def test_joint_subset_locks_the_other_joints_at_zero(joints):
    robot = load_builtin("ur5", joints)
    assert robot.dof == 3 and robot.joint_names == joints
    full, names = _full_ur5()
    assert full.nq == full.nv == 6
    columns = [names.index(j) for j in joints]
    np.testing.assert_allclose(robot.velocity_limit, full.velocityLimit[columns])
    np.testing.assert_allclose(robot.effort_limit, full.effortLimit[columns])
    np.testing.assert_allclose(robot.position_lower, full.lowerPositionLimit[columns])

    data = full.createData()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd, qdd = (rng.uniform(-1, 1, 3) for _ in range(3))
        q_full, qd_full, qdd_full = np.zeros(6), np.zeros(6), np.zeros(6)
        q_full[columns], qd_full[columns], qdd_full[columns] = q, qd, qdd
        expected = pin.rnea(full, data, q_full, qd_full, qdd_full)[columns]
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd)[0], expected, rtol=1e-10, atol=1e-10)


def test_joint_subset_of_a_urdf_model(pendulum):
    two = pendulum.urdf.replace(
        "</robot>",
        """  <link name="tip"><inertial><origin xyz="0.2 0 0"/><mass value="0.5"/>
      <inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="wrist" type="revolute"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="5" velocity="3"/></joint>
</robot>""",
    )
    both = from_urdf(two)
    assert both.joint_names == ("hinge", "wrist")
    wrist = from_urdf(two, ("wrist",))
    assert wrist.dof == 1 and wrist.effort_limit[0] == 5.0
    # With the hinge locked at 0 the tip hangs 0.5 m out: the wrist holds 0.5 kg at 0.2 m.
    assert wrist.inverse_dynamics([[0.0]], [[0.0]], [[0.0]])[0, 0] == pytest.approx(-0.5 * 9.81 * 0.2)


# -- errors ---------------------------------------------------------------------------------------


def test_unknown_robot():
    with pytest.raises(InvalidInput) as err:
        load_builtin("r2d2")
    assert err.value.field == ("robot",)
    assert err.value.details["robot"] == "r2d2"


@pytest.mark.parametrize("k", [0, 2])
def test_unknown_joint_of_a_builtin(k):
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
    joints[k] = "no_such_joint"
    with pytest.raises(InvalidInput) as err:
        load_builtin("ur5", tuple(joints))
    assert err.value.field == ("robot", "joints", k)
    assert err.value.details["joint"] == "no_such_joint"


def test_joint_listed_twice():
    with pytest.raises(InvalidInput) as err:
        load_builtin("ur5", ("elbow_joint", "elbow_joint"))
    assert err.value.field == ("robot", "joints")
    assert err.value.details["joint"] == "elbow_joint"


def test_no_joint_selected():
    with pytest.raises(InvalidInput) as err:
        load_builtin("ur5", ())
    assert err.value.field == ("robot", "joints")


def test_unknown_joint_of_a_urdf(pendulum):
    with pytest.raises(InvalidInput) as err:
        from_urdf(pendulum.urdf, ("elbow",))
    assert err.value.field == ("robot", "joints", 0)


@pytest.mark.parametrize(
    "text",
    [
        pytest.param("this is not xml", id="not-xml"),
        pytest.param("<robot name='x'><link name='a'></robot>", id="broken-xml"),
        pytest.param("", id="empty"),
    ],
)
def test_unparsable_urdf(text):
    with pytest.raises(InvalidInput) as err:
        from_urdf(text)
    assert err.value.field == ("robot", "urdf")
    assert "URDF" in str(err.value)


def test_urdf_without_a_movable_joint():
    with pytest.raises(InvalidInput) as err:
        from_urdf("<robot name='rock'><link name='base'/></robot>")
    assert err.value.field == ("robot", "urdf")


def test_builtin_urdf_is_the_text_the_built_in_model_is_read_from():
    """``builtin_urdf`` (for a model built elsewhere: the tests' independent models, the bench's Drake
    plant) gives the URDF whose joints the built-in model has."""
    text = builtin_urdf("panda")
    assert text.lstrip().startswith("<") and "<robot" in text
    assert all(f'name="{joint}"' in text for joint in load_builtin("panda").joint_names)
