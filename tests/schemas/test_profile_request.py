"""The wire model of POST /v1/profiles, without HTTP: defaults, strictness, counts and shapes."""

import pytest
from pydantic import ValidationError

from schemas.profiles import ProfileRequest

POINT = {"profile": "cubic", "start": [0.0, 1.0], "goal": [1.0, 0.0], "duration": 2.0}
VIA = {"profile": "via-points", "method": "cubic-spline", "waypoints": [[0, 0], [1, 1], [2, 0]],
       "segment_durations": [1.0, 1.0]}


def test_defaults():
    req = ProfileRequest.model_validate(POINT)
    assert (req.sample_period, req.format, req.through_points) == (0.01, "json", False)
    assert req.limits.velocity is None and req.method is None


def test_design_example_with_null_limits():
    req = ProfileRequest.model_validate(
        {"profile": "quintic", "start": [0.26], "goal": [1.31], "duration": 3.0, "start_velocity": None,
         "goal_velocity": None, "start_acceleration": None, "goal_acceleration": None, "limits": None,
         "sample_period": 0.01}
    )
    assert req.limits.acceleration is None


@pytest.mark.parametrize(
    "base, change, location",
    [
        (POINT, {"goal": [1.0]}, ("goal",)),
        (POINT, {"start_velocity": [1.0]}, ("start_velocity",)),
        (POINT, {"goal_acceleration": [1.0, 2.0, 3.0]}, ("goal_acceleration",)),
        (POINT, {"duration": 0}, ("duration",)),
        (POINT, {"duration": -1.0}, ("duration",)),
        (POINT, {"profile": "septic"}, ("profile",)),
        (POINT, {"start": []}, ("start",)),
        (POINT, {"durations": 1.0}, ("durations",)),
        (POINT, {"duration": "2"}, ("duration",)),
        (VIA, {"segment_durations": [1.0]}, ("segment_durations",)),
        (VIA, {"segment_durations": [1.0, 0.0]}, ("segment_durations", 1)),
        (VIA, {"segment_durations": [-1.0, 1.0]}, ("segment_durations", 0)),
        (VIA, {"waypoints": [[0, 0], [1]]}, ("waypoints",)),
        (VIA, {"waypoints": [[0, 0], [1, 1], [2]]}, ("waypoints",)),
        (VIA, {"method": "bezier"}, ("method",)),
        (VIA, {"via_velocities": [[0, 0], [1, 1]]}, ("via_velocities",)),
        (VIA, {"via_accelerations": [[0]]}, ("via_accelerations",)),
        (VIA, {"blend_acceleration": [1.0, -1.0]}, ("blend_acceleration", 1)),
        (VIA, {"limits": {"velocity": 0}}, ("limits", "velocity")),
    ],
)
def test_invalid_fields_are_located(base, change, location):
    with pytest.raises(ValidationError) as err:
        ProfileRequest.model_validate({**base, **change})
    def field_path(loc):  # drop the union members pydantic names in a location ("float", "list[...]")
        return tuple(p for p in loc if not (isinstance(p, str) and ("[" in p or p in ("float", "int", "list"))))

    locs = [field_path(e["loc"]) for e in err.value.errors()]
    assert any(loc[: len(location)] == location for loc in locs), err.value.errors()
