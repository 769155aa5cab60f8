"""The wire model of POST /v1/trajectories, without HTTP: defaults, strictness, shapes."""

import pytest
from pydantic import ValidationError

from schemas import convert
from schemas.trajectories import RobotRef, TrajectoryRequest

BASE = {"waypoints": [[0.0, 1.0], [1.0, 0.5]]}


def test_defaults_follow_the_contract():
    req = TrajectoryRequest.model_validate(BASE)
    assert (req.interpolation, req.objective, req.format) == ("cubic", "time", "json")
    assert (req.start_path_velocity, req.end_path_velocity) == (0.0, 0.0)
    assert req.robot is None and req.knots is None and req.gridpoints is None
    # no sampling rule given: the contract's 0.01 s period
    assert (req.sample_period, req.sample_count, req.sample_at_waypoints) == (None, None, False)
    assert convert.sampling(req).times(0.05, []).tolist() == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    assert not (req.include_grid or req.ros_effort) and req.path_tolerance is None and req.tolerance is None


@pytest.mark.parametrize(
    "robot, expected",
    [
        ("panda", RobotRef(name="panda")),
        ({"name": "ur5", "joints": ["elbow_joint"]}, RobotRef(name="ur5", joints=["elbow_joint"])),
        ({"urdf": "<robot/>"}, RobotRef(urdf="<robot/>")),
    ],
)
def test_robot_forms(robot, expected):
    assert TrajectoryRequest.model_validate({**BASE, "robot": robot}).robot == expected


@pytest.mark.parametrize(
    "robot", ["", 3, ["panda"], {"name": "ur5", "urdf": "<robot/>"}, {}, {"name": "ur5", "joints": []}]
)
def test_robot_must_name_exactly_one_model(robot):
    with pytest.raises(ValidationError):
        TrajectoryRequest.model_validate({**BASE, "robot": robot})


@pytest.mark.parametrize(
    "change, location",
    [
        ({"waypoints": [[0.0, 1.0], [1.0]]}, ("waypoints",)),
        ({"waypoints": [[0.0, 1.0]]}, ("waypoints",)),
        ({"waypoints": [[0.0, "1"], [1.0, 0.0]]}, ("waypoints", 0, 1)),
        ({"waypoints": [[0.0, True], [1.0, 0.0]]}, ("waypoints", 0, 1)),
        ({"waypoints": [[0.0, float("nan")], [1.0, 0.0]]}, ("waypoints", 0, 1)),
        ({"knots": [0.0, 1.0, 2.0]}, ("knots",)),
        ({"limits": {"velocity": 0}}, ("limits", "velocity")),
        ({"limits": {"torque": "models"}}, ("limits", "torque")),
        ({"limits": {"speed": 1.0}}, ("limits", "speed")),
        ({"sample_period": 0.0}, ("sample_period",)),
        ({"gridpoints": 2.5}, ("gridpoints",)),
        ({"tolerance": 0.0}, ("tolerance",)),
        ({"tolerance": 1.0}, ("tolerance",)),
        ({"tolerance": float("nan")}, ("tolerance",)),
        ({"start_path_velocity": -1.0}, ("start_path_velocity",)),
        ({"objective": "fast"}, ("objective",)),
        ({"cartesian": {"frame": "panda_hand"}}, ("cartesian",)),
        ({"extra": 1}, ("extra",)),
    ],
)
def test_invalid_fields_are_located(change, location):
    with pytest.raises(ValidationError) as err:
        TrajectoryRequest.model_validate({**BASE, **change})
    locations = [e["loc"] for e in err.value.errors()]
    assert any(loc[: len(location)] == location for loc in locations), locations


def test_per_joint_limits_accept_a_number_or_a_list():
    req = TrajectoryRequest.model_validate({**BASE, "limits": {"velocity": 1, "acceleration": [1.0, 2.5]}})
    assert req.limits.velocity == 1.0 and req.limits.acceleration == [1.0, 2.5]
