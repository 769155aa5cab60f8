"""Seeded joint paths shaped like a sampling planner's output, for tests and benches.

A planner (MoveIt's OMPL pipeline, say) sends a collision-checked piecewise-linear joint path:
20-200 waypoints, irregularly spaced (3 mrad to 4 cm between neighbours), straight runs that turn
sharply at corners, and now and then a waypoint repeated exactly or to within rounding.
``polyline`` makes such a path inside a robot's position limits, reproducibly from a seed.
"""

from __future__ import annotations

import numpy as np

MIN_STEP = 3e-3  # rad between neighbouring waypoints
MAX_STEP = 4e-2
NEAR_DUPLICATE = 1e-10  # rad: a "copy" a planner's rounding leaves


def polyline(
    waypoints: int,
    lower: np.ndarray,
    upper: np.ndarray,
    seed: int = 0,
    *,
    run: tuple[int, int] = (3, 8),
    near_duplicate: bool = False,
    exact_duplicate: bool = False,
) -> np.ndarray:
    """(waypoints, n) positions within the middle half of [lower, upper] (rad).

    Straight runs of ``run`` waypoints (random lengths per step in [MIN_STEP, MAX_STEP]) join at
    corners of random direction; with ``near_duplicate`` / ``exact_duplicate`` one waypoint of the
    middle is followed by a copy of itself (offset by NEAR_DUPLICATE, or exact), the total count
    unchanged.
    """
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    centre, half = (lower + upper) / 2, (upper - lower) / 4
    n = centre.size
    points = [centre + rng.uniform(-0.5, 0.5, n) * half]
    direction, left = None, 0
    while len(points) < waypoints:
        if direction is None or left == 0:
            direction = rng.normal(size=n)
            direction /= np.linalg.norm(direction)
            left = int(rng.integers(run[0], run[1] + 1))
        step = points[-1] + direction * rng.uniform(MIN_STEP, MAX_STEP)
        if np.any(np.abs(step - centre) > half):  # bounce off the box: turn instead
            direction = None
            continue
        points.append(step)
        left -= 1
    out = np.array(points)
    middle = waypoints // 2
    if near_duplicate:
        out[middle + 1] = out[middle] + NEAR_DUPLICATE / np.sqrt(n)
    if exact_duplicate:
        k = middle - 3 if near_duplicate else middle
        out[k + 1] = out[k]
    return out
