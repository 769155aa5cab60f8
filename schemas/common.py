"""Building blocks shared by the wire models: strict base model, per-joint values, problem details."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

PositiveFinite = Annotated[float, Field(gt=0, allow_inf_nan=False)]
PerJoint = PositiveFinite | list[PositiveFinite]


class Strict(BaseModel):
    """Request models reject unknown fields, so a typo is an error instead of a silent default,
    and are strict about types: "1" or true is not a number (an integer still is)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class FieldError(BaseModel):
    pointer: str = Field(description="JSON pointer into the request body, e.g. /waypoints/1/0")
    detail: str


class Problem(BaseModel):
    """RFC 9457 problem details, served as application/problem+json."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="URI of the problem type, e.g. /problems/infeasible")
    title: str
    status: int
    detail: str
    instance: str | None = None
    pointer: str | None = Field(None, description="JSON pointer of the offending field")
    errors: list[FieldError] | None = None
    details: dict[str, Any] | None = Field(None, description="structured fields: joint, limit, s, value, bound")
