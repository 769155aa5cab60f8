"""Building blocks shared by the wire models: strict base model, per-joint values, problem details."""

from __future__ import annotations

import difflib
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field


def _whole_number(value: Any) -> Any:
    """97.0 is 97: JSON Schema's "integer" admits a float with no fractional part, so validation does too
    (the models are strict otherwise). 97.5 is refused by name."""
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError(f"must be a whole number (an integer), got {value!r}")
        return int(value)
    return value


# After the int's constraints in an Annotated (Annotated[int, Field(ge=2), IntegralFloatAsInt]), so that
# OpenAPI still shows them as "minimum" etc.
IntegralFloatAsInt = BeforeValidator(_whole_number)
PositiveFinite = Annotated[float, Field(gt=0, allow_inf_nan=False)]
PerJoint = PositiveFinite | list[PositiveFinite]
# Output fields of every solving route.
SamplePeriod = Annotated[
    float,
    Field(gt=0, allow_inf_nan=False, description="s; output sampling period (the exact final time is always included)"),
]
OutputFormat = Annotated[
    Literal["json", "ros"],
    Field(description="\"ros\": trajectory_msgs/JointTrajectory shape (also via the Accept header)"),
]


class Strict(BaseModel):
    """Request models reject unknown fields, so a typo is an error instead of a silent default,
    and are strict about types: "1" or true is not a number (an integer still is)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class Answer(BaseModel):
    """Response models describe the wire exactly: a key the encoder writes that a model does not
    declare fails the test that validates encoded bodies against them (tests/schemas)."""

    model_config = ConfigDict(extra="forbid")


class FieldError(BaseModel):
    pointer: str = Field(description="JSON pointer into the request body, e.g. /waypoints/1/0")
    detail: str = Field(description="what is wrong with that field")


class Problem(BaseModel):
    """RFC 9457 problem details, served as application/problem+json."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="URI of the problem type, e.g. /problems/infeasible")
    title: str = Field(description="short summary of the problem type")
    status: int = Field(description="HTTP status code")
    detail: str = Field(description="what went wrong in this request, with the numbers")
    instance: str | None = Field(None, description="the request path")
    pointer: str | None = Field(None, description="JSON pointer of the offending field")
    errors: list[FieldError] | None = Field(None, description="invalid-input: every field error of the request")
    details: dict[str, Any] | None = Field(
        None, description="structured fields: limit, joint, s, value, bound, status, reason, cap, minimum_time, ..."
    )


def _models_in(annotation) -> list[type[BaseModel]]:
    """The pydantic models an annotation can hold (through Optional, unions, lists, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in get_args(annotation) for m in _models_in(arg)]


def did_you_mean(model: type[BaseModel], loc: tuple) -> str | None:
    """For an unknown field at ``loc`` (keys and indices under ``model``), the closest field name
    of its siblings, when one is close (difflib), else None."""
    *parents, name = loc
    models = [model]
    for part in parents:
        if isinstance(part, int):
            continue
        models = [m for parent in models if part in parent.model_fields
                  for m in _models_in(parent.model_fields[part].annotation)]
    siblings = [field for m in models for field in m.model_fields]
    close = difflib.get_close_matches(str(name), siblings, n=1, cutoff=0.7)
    return close[0] if close else None
