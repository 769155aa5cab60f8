"""Grids in r (the chord length along the path, 0..R) for the jerk-limited minimum time.

A grid follows a reference timing t(r) (TOPP-RA's, then a coarser solve's): its nodes are
equally spaced in that time, so stages last about equally long wherever the motion is slow or
fast (``timed_grid``). Every break of the path (where q''' jumps) is a node, and nodes closer to a
break than a third of their stage are dropped. At both ends the path acceleration is 0 and the
motion starts with a jerk ramp (at rest: the model's constant-jerk start, core.jerk.model), so
the first stages must be short against that ramp: they grow geometrically (ratio ``END_GROWTH``)
from ``END_FRACTION`` of the ramp's length, r_ramp = v a / j + a^3 / (6 j^2), v the end's path
speed, a and j the largest path acceleration and jerk the limits allow at the end
(min_j limit_j / |q'_j|), up to the grid's spacing, and at least ``END_FLOOR`` R
(at 1e8 rad/s^3 on a 1 rad path the ramp is 1e-16 rad, under the rounding of r near R; a first
stage of length d longer than its ramp costs ~ sqrt(d / a), 5e-6 of the duration at the floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..topp import coarsen, with_knots

END_GROWTH = 1.25
END_FRACTION = 0.1
END_FLOOR = 1e-10
CLOSENESS = 1.0 / 3.0


def timed_grid(r_ref: np.ndarray, t_ref: np.ndarray, stages: int, breaks: np.ndarray,
               ramps: tuple[float | None, float | None]) -> np.ndarray:
    """About ``stages`` stages equally spaced in the reference time t_ref at r_ref (both (M,),
    increasing), with the ``breaks`` (r, both ends included) and, at the ends (``ramps``: the
    ramp length r_ramp at the start and at the end, None: none), geometric refinement. Returns
    the grid (N+1,) from 0 to R."""
    timed = _timed(r_ref, t_ref, stages, float(breaks[-1]))
    extra = end_refinement(timed, ramps)
    return with_breaks(np.union1d(timed, extra) if extra.size else timed, breaks)


def _timed(r_ref: np.ndarray, t_ref: np.ndarray, stages: int, R: float) -> np.ndarray:
    t = np.linspace(t_ref[0], t_ref[-1], stages + 1)
    grid = np.interp(t, t_ref, r_ref)
    grid[0], grid[-1] = 0.0, R
    return np.unique(grid)


def end_refinement(grid: np.ndarray, ramps: tuple[float | None, float | None]) -> np.ndarray:
    """The nodes (sorted) that refine the ends of ``grid`` (0 to R): from ``END_FRACTION`` of the
    ramp (at least ``END_FLOOR`` R) growing by ``END_GROWTH`` up to half the grid's end stage.
    Their count grows as that stage does, so a grid asked for fewer stages can have more nodes."""
    R = float(grid[-1])
    extra = []
    for side, ramp in enumerate(ramps):
        if ramp is None:
            continue
        step = grid[1] - grid[0] if side == 0 else grid[-1] - grid[-2]
        d, pos, out = max(END_FRACTION * min(ramp, step), END_FLOOR * R), 0.0, []
        while pos + d < 0.5 * step:
            pos += d
            out.append(pos)
            d *= END_GROWTH
        extra.append(np.array(out) if side == 0 else R - np.array(out))
    return np.unique(np.concatenate(extra)) if extra else np.zeros(0)


@dataclass(frozen=True)
class Family:
    """The grids of one path on one reference timing (r_ref, t_ref (M,), increasing), by the
    ``stages`` asked: ``fine`` (``timed_grid`` with the ``nodes`` every grid has: the breaks, piece
    middles and tight blends' inner nodes, core.jerk.solve.blend_nodes) and its ``coarse`` subset
    (the ``breaks`` kept). A grid's size is not monotone
    in the stages asked: fewer timed stages mean longer end stages and more end refinement (a
    2-waypoint line at 50 rad/s^3: 1 asked -> 70 stages, 20 -> 42, 60 -> 68), and a timed node
    near a node is dropped."""

    r_ref: np.ndarray
    t_ref: np.ndarray
    nodes: np.ndarray
    breaks: np.ndarray
    ramps: tuple[float | None, float | None]

    def fine(self, stages: int) -> np.ndarray:
        return timed_grid(self.r_ref, self.t_ref, stages, self.nodes, self.ramps)

    def coarse(self, grid: np.ndarray) -> np.ndarray:
        """Every other node of ``grid``, the breaks and both ends kept: about half the stages (the
        grid solved before ``grid``, and the accuracy estimate's other solve)."""
        return coarsen(grid, self.breaks)

    def sizes(self, stages: int) -> tuple[int, int]:
        """The stages of the fine grid asked for ``stages`` and of its coarse subset."""
        grid = self.fine(stages)
        return grid.size - 1, self.coarse(grid).size - 1

    def refined(self, stages: int) -> int:
        """How many of the fine grid's nodes (asked for ``stages``) refine its ends."""
        extra = end_refinement(_timed(self.r_ref, self.t_ref, stages, float(self.nodes[-1])), self.ramps)
        return int(np.isin(extra, self.fine(stages)).sum())

    def at_least(self, stages: int) -> int:
        """A lower bound on the fine grid's stages asked for ``stages``: its ``stages`` + 1 timed
        nodes, of which each node of ``nodes`` drops at most its two neighbours (``with_breaks``;
        up to timed nodes that round to one)."""
        return stages - 2 * self.nodes.size


def with_breaks(grid: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """``grid`` with the ``breaks`` added, dropping nodes closer to a break than ``CLOSENESS`` of
    their stage (a sliver stage is a needless stage): core.topp's ``with_knots``."""
    return with_knots(grid, breaks, CLOSENESS)


def ramp_length(dq: np.ndarray, acceleration, jerk, speed: float = 0.0) -> float:
    """r_ramp = v a / j + a^3 / (6 j^2) at an end with q' = dq (n,) per unit r, path speed v
    (``speed``, r units) and path acceleration 0 there: the distance a jerk ramp to the largest
    path acceleration covers (a = min_j A_j / |q'_j|, j likewise). At rest (v = 0) the stage
    from the end is the model's exact constant-jerk start; at a slow moving end the motion is
    nearly that ramp too, and its stages must be as short (a first stage of ``step`` from a speed
    of 1e-9 is a poor read of its acceleration, and the LP can be infeasible)."""
    with np.errstate(divide="ignore", over="ignore"):
        a = np.min(acceleration / np.abs(dq)) if acceleration is not None else np.inf
        j = np.min(jerk / np.abs(dq))
    unlimited = not np.isfinite(a)  # no acceleration limit: a = j^(2/3), the scale of a unit-length jerk motion
    with np.errstate(over="ignore", under="ignore"):  # (a ramp longer than the floats is inf: longer than any path)
        if unlimited:
            a = j ** (2 / 3)
        cube, square = a**3, 6 * j**2
        if all(np.isfinite(v) and v >= np.finfo(float).tiny for v in (j, cube, square)):
            return float(speed * a / j + cube / square)
        # j, a^3 or j^2 beyond the normal floats (jerk limits from ~1e154 or under ~1e-154, or a
        # jerk / |q'_j| past them on a many-joint path): the same ramp through k = j^(1/3)
        with np.errstate(divide="ignore"):
            k = np.min(np.cbrt(jerk) / np.cbrt(np.abs(dq)))
        if unlimited:
            a = k * k
        return float(speed * (a / k) / k / k + (a / (k * k) / 6 ** (1 / 3)) ** 3)
