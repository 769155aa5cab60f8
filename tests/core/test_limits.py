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


def test_torque_from_the_model_needs_declared_effort_limits():
    panda = load_builtin("panda")
    assert Limits.for_robot(panda, 7, panda.joint_names, torque_from_model=True).torque.tolist() == [
        87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0
    ]
    pendulum = load_builtin("double_pendulum")
    with pytest.raises(InvalidInput, match="no effort limit") as err:
        Limits.for_robot(pendulum, 2, pendulum.joint_names, acceleration=1.0, torque_from_model=True)
    assert err.value.field == ("limits", "torque")


def test_a_joint_bounded_by_nothing_is_refused():
    pendulum = load_builtin("double_pendulum")  # its URDF declares no velocity limits
    with pytest.raises(InvalidInput, match="no limit bounds the motion") as err:
        Limits.for_robot(pendulum, 2, pendulum.joint_names)
    assert err.value.field == ("limits",)
    with pytest.raises(InvalidInput, match="need a robot model"):
        Limits.for_robot(None, 1, ("j",), velocity=1.0, torque=5.0)


@pytest.mark.parametrize("bad, where", [(0.0, ("limits", "velocity")), ([1.0, -2.0], ("limits", "velocity", 1)),
                                        ([1.0, 2.0, 3.0], ("limits", "velocity")), (float("nan"), ("limits", "velocity"))])
def test_limits_must_be_positive_and_one_per_joint(bad, where):
    with pytest.raises(InvalidInput) as err:
        Limits.create(2, ("a", "b"), velocity=bad)
    assert err.value.field == where
