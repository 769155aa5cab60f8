"""What a planner's joint waypoints need before they are a path.

A sampling planner's output (MoveIt-like: 20-200 waypoints, some repeated exactly or to within
rounding) and a robot model's conventions meet here, on arrays of shape (K, n_joints) in rad (or m):

- ``drop_repeats``: a waypoint within ``REPEAT_TOLERANCE`` (Euclidean; relative to the largest
  coordinate where that exceeds 1) of the last kept one is dropped, not refused; the answer then
  lists the dropped indices and gives a dropped waypoint its twin's time.
- ``unwind``: continuous joints (URDF type continuous, no position limits) take the short way
  between consecutive waypoints, as MoveIt does: each step is wrapped into (-pi, pi].
- ``check_units``: waypoints outside a joint's position range that would fit if read as degrees
  are refused with that hint (positions are in rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidInput
from .paths import DEFAULT_PATH_TOLERANCE, DUPLICATE_TOLERANCE, JointPath

REPEAT_TOLERANCE = DUPLICATE_TOLERANCE  # rad; JointPath refuses what is closer, so it is dropped first


@dataclass(frozen=True)
class Kept:
    """Waypoints after dropping repeats: ``waypoints`` (M, n) and ``knots`` (M,) or None, the
    ``dropped`` indices of the given ones, and ``index`` (K,): for each given waypoint, the kept
    waypoint it is (a dropped one: its twin)."""

    waypoints: np.ndarray
    knots: np.ndarray | None
    dropped: list[int] = field(default_factory=list)
    index: np.ndarray | None = None


def drop_repeats(waypoints: np.ndarray, knots: np.ndarray | None = None) -> Kept:
    """Drop every waypoint within REPEAT_TOLERANCE of the last kept one (and its knot)."""
    q = np.asarray(waypoints, float)
    tolerance = REPEAT_TOLERANCE * max(float(np.abs(q).max()), 1.0)
    keep, index, dropped = [0], np.zeros(q.shape[0], int), []
    for k in range(1, q.shape[0]):
        if np.linalg.norm(q[k] - q[keep[-1]]) <= tolerance:
            dropped.append(k)
        else:
            keep.append(k)
        index[k] = len(keep) - 1
    if len(keep) < 2:  # all one point: JointPath says so
        return Kept(q, None if knots is None else np.asarray(knots, float), [], np.arange(q.shape[0]))
    kept_knots = None if knots is None else np.asarray(knots, float)[keep]
    return Kept(q[keep], kept_knots, dropped, index)


@dataclass(frozen=True)
class Unwound:
    """Where a continuous joint's step was wrapped: waypoint index, joint name and the shift (rad)."""

    waypoint: int
    joint: str
    shift: float


def unwind(waypoints: np.ndarray, continuous: np.ndarray, names) -> tuple[np.ndarray, list[Unwound]]:
    """Waypoints (K, n) with each step of a continuous joint (``continuous``, (n,) bool) the short way."""
    q = np.array(waypoints, float)
    shifts = []
    for j in np.flatnonzero(continuous):
        for k in range(1, q.shape[0]):
            step = q[k, j] - q[k - 1, j]
            short = (step + np.pi) % (2 * np.pi) - np.pi
            if short == -np.pi and step > 0:  # a half turn either way: keep the caller's direction
                short = np.pi
            if abs(short - step) > 1e-12:
                shifts.append(Unwound(k, names[j], float(short - step)))
                q[k, j] = q[k - 1, j] + short
    shifts.sort(key=lambda u: (u.waypoint, u.joint))
    return q, shifts


def check_units(waypoints: np.ndarray, lower: np.ndarray, upper: np.ndarray, names, field_of) -> None:
    """Refuse waypoints outside the position range that would all fit if they were degrees, when
    one of them is beyond a full turn (a value just past a limit is a radian off by a little);
    ``field_of(k, j)`` is the request field of waypoint k, joint j."""
    q = np.asarray(waypoints, float)
    outside = (q < lower) | (q > upper)
    if not outside.any() or np.abs(q[outside]).max() <= 2 * np.pi:
        return
    radians = np.deg2rad(q)
    if np.all((radians >= lower) & (radians <= upper)):
        k, j = (int(i) for i in np.argwhere(outside)[0])
        raise InvalidInput(
            f"waypoints[{k}][{j}] = {q[k, j]:g} is outside the range [{lower[j]:.4g}, {upper[j]:.4g}] of "
            f"{names[j]}; these look like degrees; positions are in rad",
            field=field_of(k, j),
            joint=names[j],
            value=float(q[k, j]),
        )



@dataclass(frozen=True)
class PlannerPath:
    """A joint path made from a planner's waypoints: ``path``, the ``polyline`` (M, n) it follows
    (unwound, repeats dropped), the ``path_tolerance`` it must keep to it (rad, or None: reported
    only), and for the answer ``index`` (K,) of each given waypoint into the path's, the
    ``dropped`` repeats and where continuous joints were ``unwound``."""

    path: JointPath
    polyline: np.ndarray
    path_tolerance: float | None
    index: np.ndarray
    dropped: list[int]
    unwound: list[Unwound]


def planner_path(
    waypoints: np.ndarray,
    knots,
    interpolation: str,
    path_tolerance: float | None,
    names,
    robot=None,
    field_of=lambda k, j: ("waypoints", k, j),
) -> PlannerPath:
    """Unwind continuous joints, catch degrees, drop repeats and build the path (see the module
    docstring); ``blended`` keeps to ``path_tolerance`` (default ``DEFAULT_PATH_TOLERANCE``)."""
    q = np.asarray(waypoints, float)
    if knots is not None and len(knots) != q.shape[0]:
        raise InvalidInput(f"knots has {len(knots)} entries but there are {q.shape[0]} waypoints", field=("knots",))
    unwound = []
    if robot is not None:
        q, unwound = unwind(q, robot.continuous, names)
        check_units(q, robot.position_lower, robot.position_upper, names, field_of)
    kept = drop_repeats(q, knots)
    blended = interpolation == "blended"
    if blended and path_tolerance is None:
        path_tolerance = DEFAULT_PATH_TOLERANCE
    path = JointPath(kept.waypoints, kept.knots, interpolation, path_tolerance=path_tolerance if blended else None)
    return PlannerPath(path, kept.waypoints, path_tolerance, kept.index, kept.dropped, unwound)
