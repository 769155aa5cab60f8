"""core.limits: validation and completion from a robot model."""

import numpy as np
import pytest

from core.errors import InvalidInput
from core.limits import Limits
from core.robots import load_builtin


def test_velocity_and_positions_default_from_the_model():
    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, acceleration=5.0)
    np.testing.assert_array_equal(limits.velocity, panda.velocity_limit)
    np.testing.assert_array_equal(limits.position_upper, panda.position_upper)
    assert limits.torque is None and limits.acceleration.tolist() == [5.0] * 7


def test_given_limits_win_over_the_model():
    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, velocity=1.0, torque=[10.0] * 7)
    assert limits.velocity.tolist() == [1.0] * 7 and limits.torque.tolist() == [10.0] * 7


PANDA_ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]  # Franka's published joint limits
PANDA_JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
PANDA_EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]


def test_torque_from_the_model_needs_declared_effort_limits():
    panda = load_builtin("panda")
    assert Limits.for_robot(panda, 7, panda.joint_names, torque="model").torque.tolist() == PANDA_EFFORT
    pendulum = load_builtin("double_pendulum")
    with pytest.raises(InvalidInput, match="no effort limit") as err:
        Limits.for_robot(pendulum, 2, pendulum.joint_names, acceleration=1.0, torque="model")
    assert err.value.field == ("limits", "torque")


@pytest.mark.parametrize("given", [{}, {"velocity": 1.0}, {"jerk": 100.0}])
def test_a_robot_without_acceleration_or_torque_limits_gets_the_models(given):
    """The safety default: a robot is never held to its velocity limits alone."""
    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, **given)
    assert limits.acceleration.tolist() == PANDA_ACCELERATION
    assert limits.torque.tolist() == PANDA_EFFORT
    assert limits.sources["acceleration"] == ("default",) * 7 and limits.sources["torque"] == ("default",) * 7
    ur5 = load_builtin("ur5")  # publishes no acceleration limits: its effort limits alone apply
    limits = Limits.for_robot(ur5, 6, ur5.joint_names, **given)
    assert limits.acceleration is None and limits.torque.tolist() == [150.0] * 3 + [28.0] * 3


def test_an_acceleration_or_torque_limit_given_is_all_that_applies_of_the_two():
    panda = load_builtin("panda")
    only_acceleration = Limits.for_robot(panda, 7, panda.joint_names, acceleration=5.0)
    assert only_acceleration.torque is None
    only_torque = Limits.for_robot(panda, 7, panda.joint_names, torque=[10.0] * 7)
    assert only_torque.acceleration is None


def test_a_robot_with_neither_acceleration_nor_effort_limits_is_refused_naming_the_joints():
    pendulum = load_builtin("double_pendulum")
    with pytest.raises(InvalidInput, match="no effort limit for") as err:
        Limits.for_robot(pendulum, 2, pendulum.joint_names, velocity=1.0)
    assert err.value.field == ("limits",)
    assert err.value.details["joints"] == list(pendulum.joint_names)
    assert "limits.acceleration or limits.torque" in err.value.message


def test_published_acceleration_and_jerk_limits_are_read_with_model():
    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, acceleration="model", jerk="model", velocity="model")
    assert limits.acceleration.tolist() == PANDA_ACCELERATION and limits.jerk.tolist() == PANDA_JERK
    assert limits.velocity.tolist() == panda.velocity_limit.tolist()
    assert limits.sources["jerk"] == ("model",) * 7 and limits.torque is None
    ur5 = load_builtin("ur5")
    with pytest.raises(InvalidInput, match="no acceleration limit") as err:
        Limits.for_robot(ur5, 6, ur5.joint_names, acceleration="model")
    assert err.value.field == ("limits", "acceleration") and err.value.details["joints"] == list(ur5.joint_names)
    with pytest.raises(InvalidInput, match="give 'robot'") as err:
        Limits.for_robot(None, 1, ("j",), velocity=1.0, jerk="model")
    assert err.value.field == ("limits", "jerk")


def test_scaling_factors_scale_velocity_and_acceleration_only():
    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, jerk=100.0, velocity_scale=0.5, acceleration_scale=0.25)
    np.testing.assert_allclose(limits.velocity, 0.5 * panda.velocity_limit)
    np.testing.assert_allclose(limits.acceleration, 0.25 * np.array(PANDA_ACCELERATION))
    assert limits.jerk.tolist() == [100.0] * 7 and limits.torque.tolist() == PANDA_EFFORT
    applied = limits.applied()
    assert applied["velocity"]["scale"] == 0.5 and applied["acceleration"]["scale"] == 0.25
    assert "scale" not in applied["torque"] and applied["jerk"]["source"] == ["request"] * 7
    ur5 = load_builtin("ur5")
    with pytest.raises(InvalidInput, match="max_acceleration_scaling_factor") as err:
        Limits.for_robot(ur5, 6, ur5.joint_names, acceleration_scale=0.5)
    assert err.value.field == ("max_acceleration_scaling_factor",)
    with pytest.raises(InvalidInput, match="max_velocity_scaling_factor") as err:
        Limits.for_robot(None, 1, ("j",), acceleration=1.0, velocity_scale=0.5)  # no velocity limit to scale
    assert err.value.field == ("max_velocity_scaling_factor",)


def test_applied_lists_every_limit_in_force_with_none_for_unbounded_joints():
    ur5 = load_builtin("ur5")  # continuous-range wrist joints have position limits; all do here
    applied = Limits.for_robot(ur5, 6, ur5.joint_names).applied()
    assert set(applied) == {"velocity", "torque", "position"}
    assert applied["velocity"]["source"] == ["default"] * 6 and applied["position"]["source"] == ["model"] * 6
    free = Limits(velocity=np.array([1.0, np.inf])).applied()
    assert free == {"velocity": {"value": [1.0, None], "source": ["request", "request"]}}


def test_a_joint_bounded_by_nothing_is_refused():
    with pytest.raises(InvalidInput, match="no limit bounds the motion") as err:
        Limits.for_robot(None, 2, ("a", "b"))
    assert err.value.field == ("limits",)
    with pytest.raises(InvalidInput, match="need a robot model"):
        Limits.for_robot(None, 1, ("j",), velocity=1.0, torque=5.0)


@pytest.mark.parametrize("bad, where", [(0.0, ("limits", "velocity")), ([1.0, -2.0], ("limits", "velocity", 1)),
                                        ([1.0, 2.0, 3.0], ("limits", "velocity")),
                                        (float("nan"), ("limits", "velocity"))])
def test_limits_must_be_positive_and_one_per_joint(bad, where):
    with pytest.raises(InvalidInput) as err:
        Limits.create(2, ("a", "b"), velocity=bad)
    assert err.value.field == where


def test_the_velocity_factor_scales_a_frame_speed_limit_too():
    from core.cartesian import FrameSpeedLimit

    panda = load_builtin("panda")
    limits = Limits.for_robot(panda, 7, panda.joint_names, velocity_scale=0.5, frame_speed=True)
    framed = limits.with_frame_speed(FrameSpeedLimit(panda, "panda_hand", 0, 0.8, None))
    assert (framed.cartesian.linear, framed.cartesian.angular) == (0.4, None)
    assert framed.applied()["cartesian"] == {"linear_velocity": {"value": 0.4, "source": "request", "scale": 0.5}}
