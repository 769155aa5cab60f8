"""Wire format of POST /v1/trajectories/batch: many trajectory requests in one, answered in order.

The items are validated one by one by the route (an invalid item is answered in its result, not as
a 422 of the batch), so the request model takes them as any JSON value; the schema still names
what a valid item is.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from .common import Answer, Problem, Strict
from .trajectories import RosJointTrajectory, TrajectoryResponse


class BatchRequest(Strict):
    requests: list[Any] = Field(
        min_length=1,
        description="bodies of POST /v1/trajectories, at most TOPP_MAX_BATCH (32). Each is validated on "
        "its own: one that is invalid is answered in its result with the problem it would have had alone",
        json_schema_extra={"items": {"$ref": "#/components/schemas/TrajectoryRequest"}},
    )


class BatchResult(Answer):
    status: int = Field(
        description="the HTTP status the request would have had alone (422 cap-exceeded past the batch's byte cap, "
        "504 batch-timeout past its time bound)"
    )
    body: TrajectoryResponse | RosJointTrajectory | None = Field(
        None, description="with status 200: the answer POST /v1/trajectories gives (timing_ms: this item's)"
    )
    problem: Problem | None = Field(
        None, description="otherwise: its problem details; pointers are relative to the item (/waypoints/1)"
    )
    retry_after: int | None = Field(
        None, description="s; with status 503: when to send the request again (alone, the Retry-After header)"
    )


class BatchResponse(Answer):
    results: list[BatchResult] = Field(description="one per request, in the order of the requests")
