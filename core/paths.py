"""Geometric joint paths q(s) through waypoints.

A ``JointPath`` interpolates K waypoints of n joints, ``waypoints`` of shape (K, n) (rad or m), at
path parameters ``knots`` of shape (K,), strictly increasing. Without knots the path parameter is the
cumulative chord length sum |q_k - q_{k-1}| (Euclidean, in joint units), so a unit of s is about a
unit of joint motion and the path speed ds/dt is comparable to joint speeds.

Interpolations (scipy.interpolate.CubicSpline, C2 cubic pieces between knots):
- ``cubic``: not-a-knot end conditions (the default);
- ``natural``: q'' = 0 at both ends;
- ``clamped``: q' = 0 at both ends.
q''' of a cubic spline is piecewise constant and jumps at the knots.

- ``quintic``: a C4 quintic spline (scipy.interpolate.make_interp_spline, k = 5) with
  q'' = q''' = 0 at both ends, so q''' is continuous along the whole path (two waypoints give
  the straight line). Joint jerk q''' s_dot^3 + 3 q'' s_dot s_ddot + q' s_dddot is then continuous
  wherever the time scaling's s_dddot is.

``JointPath.bspline()`` gives the same curve as a scipy ``BSpline`` (for CasADi's ``bspline``).

- ``linear``: straight segments between the waypoints. Every interior waypoint where q' changes
  (direction, or length when the knots are not the chord lengths) is a corner (below); collinear
  waypoints at chord-length knots are passed without one.

- ``blended``: straight segments between the waypoints, with a C2 blend at every corner (a turn of
  the polyline above ``BLEND_TURN`` rad) that passes within ``path_tolerance`` (rad, Euclidean
  joint-space distance) of the corner's waypoint, and so stays within it of the polyline; see
  "Blends" below. ``knots`` are refused: the path
  parameter is the polyline's chord length. No corners: the path is C2 everywhere.

Corners: ``corners`` names interior waypoints (indices) where the path is only C0. The path is then
one spline per corner-free run (each with the chosen end conditions), joined into one piecewise
polynomial; at a corner q' and q'' jump, so a motion along the path must stop there (path speed
zero at ``corner_knots``). Evaluated exactly at a corner, derivatives are the right-hand side's
(the next run's). ``runs()`` gives the runs as smooth JointPaths. Without corners nothing changes.

Pieces and waypoints: ``breaks`` (P+1,) are the path positions where its polynomial pieces join
(where q''' may jump, and q' at a corner); ``waypoint_s`` (K,) the path positions nearest the
waypoints. Both are ``knots`` for every interpolation but ``blended``, whose pieces are lines and
blends and whose blended waypoints are not on the path (``waypoint_s`` is still ``knots`` there).

Blends: s is the chord length of the polyline, s_k = ``knots[k]``; u_in and u_out are the unit
directions of the segments into and out of waypoint W_k, which turn by theta_k. The blend replaces
the polyline on [s_k - d_k, s_k + d_k] by the quartic (a quintic whose degree-5 term vanishes)

    q(sigma) = W_k - d_k u_in + sigma u_in + (u_out - u_in) 2 d_k (tau^3 - tau^4 / 2),
    sigma = s - s_k + d_k in [0, 2 d_k], tau = sigma / (2 d_k),

the one polynomial of degree <= 5 that matches q, q' and q'' = 0 of the lines at both ends: the path
is C2, q''' is finite (it steps at the blend's ends, to +-1.5 (u_out - u_in) / d_k^2), |q'| = 1 on
the lines and >= cos(theta_k / 2) in a blend. q'' = 6 tau (1 - tau) (u_out - u_in) / (2 d_k) rises
from and returns to 0 (a circular arc, TOTG's blend, steps q'' at its ends: infinite joint jerk).
The blend is symmetric about its middle q(d_k) = W_k + (3/16) d_k (u_out - u_in), at s_k, which is
the path point nearest W_k (so ``waypoint_s`` = ``knots``), ``BLEND_MISS`` d_k sin(theta_k / 2) =
(3/8) d_k sin(theta_k / 2) from it. Its distance from the incoming segment is
2 d_k g(tau) sin(theta_k), g = tau^3 - tau^4 / 2, increasing up to the middle, and mirrored from
the outgoing one: at most (3/16) d_k sin(theta_k), the miss times cos(theta_k / 2). So

    d_k = min(path_tolerance / (BLEND_MISS sin(theta_k / 2)), |W_k - W_k-1| / 2, |W_k+1 - W_k| / 2):

as long as the tolerance allows, using at most half of each adjacent segment (so blends never
overlap). The tolerance bounds the miss of the waypoint, the measure of TOTG's max_deviation and of
an industrial controller's blend radius or zone, not only the distance from the polyline: near a
reversal that distance vanishes (the blend turns back on the incoming segment) and would let the
blend stop short of W_k by 3/16 of the shorter segment. ``blend_extent`` gives d_k (K,), 0 where
the waypoint is passed exactly: the ends and the collinear waypoints (theta_k <= ``BLEND_TURN``).

``polyline_deviation`` (``JointPath.deviation_from_polyline``) measures how far points (a path's,
or a trajectory's samples) are from the polyline through the waypoints, for any interpolation.
"""

from __future__ import annotations

from functools import cached_property
from typing import Literal, NamedTuple

import numpy as np
from scipy.interpolate import BSpline, CubicSpline, PPoly, make_interp_spline, make_lsq_spline

from .errors import InvalidInput

Interpolation = Literal["cubic", "natural", "clamped", "quintic", "linear", "blended"]
INTERPOLATIONS: tuple[str, ...] = ("cubic", "natural", "clamped", "quintic", "linear", "blended")
_BC = {"cubic": "not-a-knot", "natural": "natural", "clamped": "clamped", "quintic": None, "linear": None,
       "blended": None}
# Relative difference of q' on the two sides of a waypoint of a linear path above which it is a corner.
LINEAR_CORNER_TOLERANCE = 1e-9

# Relative size below which two consecutive waypoints count as the same point.
DUPLICATE_TOLERANCE = 1e-9
# solver.status of an answer that stops at inline corners where the joints need not (see inline_corners)
INLINE_STOPS = "stops-at-inline-corners"
# Largest accepted coordinate or knot: keeps every derived quantity (chord lengths, spline
# coefficients, squared speeds) far from floating-point overflow.
MAX_COORDINATE = 1e6
MIN_KNOT_STEP = 1e-9  # relative to the knots' span (or 1); closer knots make q' overflow

DEFAULT_PATH_TOLERANCE = 0.01  # rad: the largest distance of a blended path's blend from its waypoint
BLEND_TURN = 1e-9  # rad: a waypoint where the polyline turns by at most this is passed without a blend
BLEND_MISS = 3.0 / 8.0  # distance of a blend's middle from its waypoint, per unit d_k and sin(turn / 2)


def chord_length_knots(waypoints: np.ndarray) -> np.ndarray:
    """Cumulative Euclidean distance along the waypoints, starting at 0; shape (K,)."""
    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    return np.concatenate(([0.0], np.cumsum(steps)))


class PolylineDeviation(NamedTuple):
    """The point farthest from a polyline: its ``distance`` (joint units, Euclidean), the
    ``segment`` k (waypoints k -> k+1) nearest to it, and its index ``sample`` among the points."""

    distance: float
    segment: int
    sample: int


def polyline_deviation(waypoints: np.ndarray, q: np.ndarray, block: int = 200_000) -> PolylineDeviation:
    """The largest distance of points q (M, n) from the polyline through ``waypoints`` (K, n): each
    point's distance to the nearest point of any segment, the largest over the points.

    Vectorised over points and segments, in chunks of points of at most ``block`` point x segment x
    joint products: products that small stay on one thread in OpenBLAS, where more threads on a
    busy machine cost several times what they give (10^4 points x 200 segments of 7 joints: about
    0.1 s on a shared 2-core machine). The expanded |p - a - t v|^2 (about the waypoints' mean, so
    its squares are small) picks each point's two nearest segments, whose distances are then
    recomputed from the coordinates: a point on the polyline is at distance 0 to the rounding of
    its coordinates.
    """
    W = np.asarray(waypoints, dtype=float)
    P = np.atleast_2d(np.asarray(q, dtype=float))
    if W.ndim != 2 or W.shape[0] < 1 or P.ndim != 2 or P.shape[1] != W.shape[1] or P.shape[0] < 1:
        raise ValueError(f"need waypoints (K, n) and points (M, n) of the same n, got {W.shape} and {P.shape}")
    centre = W.mean(axis=0)
    W, P = W - centre, P - centre
    if W.shape[0] == 1:
        W = np.vstack((W, W))
    A, V = W[:-1], np.diff(W, axis=0)  # segment k: A[k] + t V[k], t in [0, 1]
    S, n = V.shape
    vv = np.einsum("ij,ij->i", V, V)
    av, aa = np.einsum("ij,ij->i", A, V), np.einsum("ij,ij->i", A, A)
    inv = np.divide(1.0, vv, out=np.zeros_like(vv), where=vv > 0)  # a zero-length segment is its point
    chunk = max(1, block // (S * n))
    best = PolylineDeviation(-1.0, 0, 0)
    for start in range(0, P.shape[0], chunk):
        p = P[start : start + chunk]
        rows = np.arange(p.shape[0])
        pv = p @ V.T
        pv -= av  # (p - a) . v, (chunk, S)
        t = np.clip(pv * inv, 0.0, 1.0)
        d2 = p @ A.T  # |p - a - t v|^2 = |p|^2 - 2 p . a + |a|^2 - t (2 (p - a) . v - t |v|^2)
        d2 *= -2.0
        d2 += aa
        d2 += np.einsum("ij,ij->i", p, p)[:, None]
        pv *= 2.0
        pv -= t * vv
        pv *= t
        d2 -= pv
        near = [np.argmin(d2, axis=1)]
        if S > 1:  # and the second nearest
            d2[rows, near[0]] = np.inf
            near.append(np.argmin(d2, axis=1))
        exact = np.stack([np.linalg.norm(p - A[k] - t[rows, k][:, None] * V[k], axis=1) for k in near], axis=1)
        pick = np.argmin(exact, axis=1)
        dist = exact[rows, pick]
        i = int(np.argmax(dist))
        if dist[i] > best.distance:
            best = PolylineDeviation(float(dist[i]), int(near[pick[i]][i]), start + i)
    return best


def _blend_extents(q: np.ndarray, s: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """d_k (K,) of the module docstring's blends, 0 at the ends and at collinear waypoints, and
    where the tolerance, not half a segment, sets it (K,) bool."""
    lengths = np.diff(s)
    u = np.diff(q, axis=0) / lengths[:, None]
    u_in, u_out = u[:-1], u[1:]
    # 2 atan2(|u_out - u_in|, |u_out + u_in|): accurate for small turns and near reversals alike
    turn = 2.0 * np.arctan2(np.linalg.norm(u_out - u_in, axis=1), np.linalg.norm(u_out + u_in, axis=1))
    per_unit = BLEND_MISS * np.sin(0.5 * turn)  # the blend's miss of its waypoint per unit of d_k
    by_tolerance = np.divide(tolerance, per_unit, out=np.full_like(per_unit, np.inf), where=per_unit > 0)
    half = 0.5 * np.minimum(lengths[:-1], lengths[1:])
    d = np.minimum(by_tolerance, half)
    d[turn <= BLEND_TURN] = 0.0
    bound = (d > 0) & (by_tolerance < half)
    return np.concatenate(([0.0], d, [0.0])), np.concatenate(([False], bound, [False]))


def _blended_pieces(q: np.ndarray, s: np.ndarray, d: np.ndarray) -> PPoly:
    """One PPoly (degree 4) of the lines and blends (module docstring) of waypoints q (K, n) at
    chord lengths s (K,) with blend extents d (K,). A line that two blends leave empty (each took
    half of its segment) is left out; the next blend then starts where the last one ends."""
    K, n = q.shape
    u = np.diff(q, axis=0) / np.diff(s)[:, None]
    starts: list[float] = []
    coeffs: list[np.ndarray] = []  # (5, n) each, highest power first
    for k in range(K - 1):  # the line of segment k, then the blend at waypoint k + 1
        a, b = s[k] + d[k], s[k + 1] - d[k + 1]
        if b - a > MIN_KNOT_STEP * (s[k + 1] - s[k]):
            c = np.zeros((5, n))
            c[3], c[4] = u[k], q[k] + d[k] * u[k]
            starts.append(a)
            coeffs.append(c)
        else:
            b = a  # to rounding: no line between the blends
        if d[k + 1] > 0:
            dk, delta = d[k + 1], u[k + 1] - u[k]
            c = np.zeros((5, n))
            c[0], c[1] = -delta / (16.0 * dk**3), delta / (4.0 * dk**2)
            c[3], c[4] = u[k], q[k + 1] - dk * u[k]
            starts.append(b)
            coeffs.append(c)
    return PPoly(np.stack(coeffs, axis=1), np.array(starts + [s[-1]]), extrapolate=True)


def _blend_tolerance(interpolation: str, knots, corners, path_tolerance: float | None) -> float | None:
    """The path tolerance (rad) of a blended path, None for another interpolation; refuses what
    blended sets itself (knots, corners) and a tolerance given to another interpolation."""
    if interpolation != "blended":
        if path_tolerance is not None:
            raise InvalidInput(
                f"path_tolerance applies to interpolation blended, not {interpolation}", field=("path_tolerance",)
            )
        return None
    if knots is not None:
        raise InvalidInput(
            "knots cannot be given with interpolation blended: it sets its own (the chord length along the "
            "waypoints)",
            field=("knots",),
        )
    if corners is not None and np.size(corners):
        raise InvalidInput("corners cannot be given with interpolation blended: it blends every corner",
                           field=("corners",))
    tolerance = DEFAULT_PATH_TOLERANCE if path_tolerance is None else float(path_tolerance)
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise InvalidInput(
            f"path_tolerance must be a finite number > 0 (rad), got {tolerance:g}; "
            "interpolation linear passes every waypoint exactly",
            field=("path_tolerance",),
        )
    return tolerance


class JointPath:
    """A path q(s): R -> R^n through (or, blended, near) waypoints; see the module docstring.

    Attributes: ``waypoints`` (K, n), ``knots`` (K,), ``interpolation``, ``corners`` (C,) waypoint
    indices, ``breaks`` (P+1,) piece boundaries, ``blend_extent`` (K,) d_k of each blend (0 where
    none), ``tolerance_bound`` (K,) the blends whose d_k the tolerance sets (shorter than half
    their shorter segment), ``path_tolerance`` (rad, blended; else None).
    """

    def __init__(
        self,
        waypoints: np.ndarray,
        knots: np.ndarray | None = None,
        interpolation: Interpolation = "cubic",
        corners=None,
        path_tolerance: float | None = None,
    ) -> None:
        """``path_tolerance`` (rad, default ``DEFAULT_PATH_TOLERANCE``) is for ``blended`` only."""
        q = np.asarray(waypoints, dtype=float)
        if q.ndim != 2 or q.shape[0] < 2 or q.shape[1] < 1:
            raise InvalidInput(
                f"waypoints must be a K x n array with K >= 2 and n >= 1, got shape {q.shape}",
                field=("waypoints",),
            )
        if not np.isfinite(q).all():
            k, j = np.argwhere(~np.isfinite(q))[0]
            raise InvalidInput(f"waypoints[{k}][{j}] is not finite", field=("waypoints", int(k), int(j)))
        if interpolation not in _BC:
            raise InvalidInput(
                f"interpolation '{interpolation}' is not one of {list(INTERPOLATIONS)}",
                field=("interpolation",),
            )
        if np.abs(q).max() > MAX_COORDINATE:
            k, j = np.argwhere(np.abs(q) > MAX_COORDINATE)[0]
            raise InvalidInput(
                f"waypoints[{k}][{j}] = {q[k, j]:g} is beyond {MAX_COORDINATE:g} (rad or m)",
                field=("waypoints", int(k), int(j)),
            )
        steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        scale = max(float(np.abs(q).max()), 1.0)
        if steps.sum() <= DUPLICATE_TOLERANCE * scale:
            raise InvalidInput(
                f"the path has zero length: all waypoints are one point to within {DUPLICATE_TOLERANCE * scale:.2g} "
                f"({DUPLICATE_TOLERANCE:g} of the largest |coordinate|, or of 1)",
                field=("waypoints",),
            )
        dup = np.flatnonzero(steps <= DUPLICATE_TOLERANCE * scale)
        if dup.size:
            k = int(dup[0]) + 1
            raise InvalidInput(
                f"waypoints[{k}] repeats waypoints[{k - 1}]; remove consecutive duplicates "
                "(a stop at a waypoint is expressed by the time scaling, not by repeating it)",
                field=("waypoints", k),
            )
        tolerance = _blend_tolerance(interpolation, knots, corners, path_tolerance)
        if knots is None:
            s = chord_length_knots(q)
        else:
            s = np.asarray(knots, dtype=float)
            if s.shape != (q.shape[0],):
                raise InvalidInput(
                    f"knots must have one entry per waypoint ({q.shape[0]}), got {s.size}",
                    field=("knots",),
                )
            if not np.isfinite(s).all():
                k = int(np.flatnonzero(~np.isfinite(s))[0])
                raise InvalidInput(f"knots[{k}] is not finite", field=("knots", k))
            if np.abs(s).max() > MAX_COORDINATE:
                k = int(np.argmax(np.abs(s)))
                raise InvalidInput(f"knots[{k}] = {s[k]:g} is beyond {MAX_COORDINATE:g}", field=("knots", k))
            bad = np.flatnonzero(np.diff(s) <= MIN_KNOT_STEP * max(s[-1] - s[0], 1.0))
            if bad.size:
                k = int(bad[0]) + 1
                raise InvalidInput(
                    (
                        f"knots must be strictly increasing: knots[{k}] = {s[k]:g} <= knots[{k - 1}] = {s[k - 1]:g}"
                        if s[k] <= s[k - 1]
                        else f"knots[{k}] and knots[{k - 1}] are too close: their step {s[k] - s[k - 1]:g} is "
                        f"below {MIN_KNOT_STEP:g} of the knots' span"
                    ),
                    field=("knots", k),
                )
        self.waypoints = q
        self.knots = s
        self.interpolation = interpolation
        self.path_tolerance = tolerance
        self.blend_extent = np.zeros(q.shape[0])
        self.tolerance_bound = np.zeros(q.shape[0], bool)
        c = np.unique(np.asarray([] if corners is None else corners, dtype=int))
        if interpolation == "linear":
            slopes = np.diff(q, axis=0) / np.diff(s)[:, None]
            change = np.linalg.norm(np.diff(slopes, axis=0), axis=1)
            size = np.maximum(np.linalg.norm(slopes[:-1], axis=1), np.linalg.norm(slopes[1:], axis=1))
            c = np.union1d(c, 1 + np.flatnonzero(change > LINEAR_CORNER_TOLERANCE * size)).astype(int)
        if c.size and (c[0] < 1 or c[-1] > q.shape[0] - 2):
            raise InvalidInput(
                f"corners must be indices of interior waypoints (1 .. {q.shape[0] - 2}), got {c.tolist()}",
                field=("corners",),
            )
        if c.size and interpolation == "quintic":
            raise InvalidInput("corners are supported for cubic interpolations only", field=("corners",))
        self.corners = c
        if c.size:
            bounds = self.run_bounds
            self._runs = [
                JointPath(q[a : b + 1], s[a : b + 1], interpolation)
                for a, b in zip(bounds[:-1], bounds[1:], strict=True)
            ]
            # One PPoly of the runs' pieces: the breakpoints are the knots, each corner once.
            coeffs = np.concatenate([r._spline.c for r in self._runs], axis=1)
            self._spline = PPoly(coeffs, s, extrapolate=True)
        elif interpolation == "blended":
            self.blend_extent, self.tolerance_bound = _blend_extents(q, s, tolerance)
            self._spline = _blended_pieces(q, s, self.blend_extent)
        elif interpolation == "linear":  # one straight run: cubic pieces of zero curvature
            coeffs = np.zeros((4, q.shape[0] - 1, q.shape[1]))
            coeffs[2] = np.diff(q, axis=0) / np.diff(s)[:, None]
            coeffs[3] = q[:-1]
            self._spline = PPoly(coeffs, s, extrapolate=True)
        elif interpolation == "quintic":
            zero = np.zeros(q.shape[1])
            ends = [(2, zero), (3, zero)]
            self._spline = make_interp_spline(s, q, k=5, bc_type=(ends, ends), axis=0)
        else:
            self._spline = CubicSpline(s, q, axis=0, bc_type=_BC[interpolation])
        self.breaks = self._spline.x.copy() if interpolation == "blended" else s
        self._derivatives = [self._spline] + [self._spline.derivative(k) for k in (1, 2, 3, 4, 5)]

    @property
    def waypoint_s(self) -> np.ndarray:
        """Path positions (K,) nearest the waypoints: where the path passes them, or for a blended
        corner the blend's middle; ``knots`` for every interpolation (see the module docstring)."""
        return self.knots

    def deviation_from_polyline(self, q: np.ndarray) -> PolylineDeviation:
        """The largest distance of points q (M, n) (the path's, or a trajectory's samples) from the
        polyline through this path's waypoints; see ``polyline_deviation``."""
        return polyline_deviation(self.waypoints, q)

    @property
    def run_bounds(self) -> np.ndarray:
        """The waypoint indices (R + 1,) where the runs between corners start and end: 0, the corners,
        the last waypoint."""
        return np.concatenate(([0], self.corners, [self.waypoints.shape[0] - 1])).astype(int)

    @property
    def run_slopes(self) -> np.ndarray:
        """|q'_j| (R, n) on each run between corners of a linear path (R = corners + 1), the largest over
        its pieces: how far each joint moves per unit of s (on a run the pieces' slopes agree to
        LINEAR_CORNER_TOLERANCE)."""
        pieces = np.abs(np.diff(self.waypoints, axis=0) / np.diff(self.knots)[:, None])
        return np.maximum.reduceat(pieces, self.run_bounds[:-1], axis=0)

    @property
    def speed_corners(self) -> np.ndarray:
        """The inline corners (indices) that are no reversal: collinear waypoints (to rounding) where
        the path's model has a corner, knots that change the path speed or a waypoint off the line by
        rounding. The model stops there (s_dot is continuous, so q' s_dot would step) where the
        joints need not slow at all; at a reversal they must stop anyway."""
        return self._inline_kinds[1]

    @property
    def inline_corners(self) -> np.ndarray:
        """The corners (indices, (R,)) of a linear path that do not turn it off its line: a reversal
        (straight back), where the joints may turn decelerating through it, or collinear waypoints
        whose ``knots`` change the path speed, where they need not slow at all. At any other corner a
        motion stops with zero acceleration (with a jerk limit q' s_ddot must not step), and every
        solver here stops at these too (its s_dot is continuous, s_ddot 0 at corners). Curved runs
        (cubic corners, core only) are not examined."""
        back, on = self._inline_kinds
        return np.union1d(back, on)

    @cached_property
    def _inline_kinds(self) -> tuple[np.ndarray, np.ndarray]:
        """The inline corners (indices) that reverse the path, and those that keep its direction."""
        if self.interpolation != "linear" or not self.corners.size:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        steps = np.diff(self.waypoints, axis=0)
        length = np.linalg.norm(steps, axis=1)
        unit = steps / length[:, None]
        c = self.corners
        # a step's direction is known to the rounding of its ends over its length (a waypoint 1e-8 rad
        # off a line through joints near 3 rad: 1e-9 off by that alone)
        tolerance = LINEAR_CORNER_TOLERANCE + 8 * np.finfo(float).eps * np.abs(self.waypoints).max() / np.minimum(
            length[c - 1], length[c])
        back = np.linalg.norm(unit[c - 1] + unit[c], axis=1) <= tolerance
        on = np.linalg.norm(unit[c - 1] - unit[c], axis=1) <= tolerance
        return c[back], c[on]

    @property
    def corner_knots(self) -> np.ndarray:
        """Path positions (C,) of the corners, where the path speed must be zero; empty if none."""
        return self.knots[self.corners]

    @property
    def blend_pieces(self) -> np.ndarray:
        """Indices of the pieces (between ``breaks``) that are blends of a blended path, where it
        curves (its lines have q'' = 0); empty for the other interpolations."""
        if self.interpolation != "blended":
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.any(self._spline.c[:3] != 0.0, axis=(0, 2)))

    def runs(self) -> list[JointPath]:
        """The corner-free runs as smooth JointPaths (the path itself when it has no corners)."""
        return list(self._runs) if self.corners.size else [self]

    def bspline(self) -> BSpline:
        """The path as a scipy BSpline of degree 3 (4 for blended, 5 for quintic) over ``interval``:
        the same piecewise polynomials. The pieces join with C2 at ``breaks`` (a knot of
        multiplicity degree - 2 reproduces that) and C0 at a corner (multiplicity = degree)."""
        if isinstance(self._spline, BSpline):
            return self._spline
        s, k = self.breaks, 4 if self.interpolation == "blended" else 3
        inner = np.sort(np.concatenate((np.repeat(s[1:-1], k - 2), np.repeat(self.corner_knots, 2))))
        t = np.concatenate(([s[0]] * (k + 1), inner, [s[-1]] * (k + 1)))
        # Least squares on k + 2 points per piece: the path lies in this spline space, so the fit
        # reproduces it to rounding.
        x = np.unique(np.concatenate([np.linspace(a, b, k + 2) for a, b in zip(s[:-1], s[1:], strict=True)]))
        return make_lsq_spline(x, self._spline(x), t, k=k, axis=0)

    @property
    def dof(self) -> int:
        return self.waypoints.shape[1]

    @property
    def interval(self) -> tuple[float, float]:
        return float(self.knots[0]), float(self.knots[-1])

    @property
    def length(self) -> float:
        return float(self.knots[-1] - self.knots[0])

    def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
        """d^order q / ds^order at s: shape (len(s), n) for an array, (n,) for a scalar. Orders
        0..5: the pieces are of degree <= 5 (at a break, a derivative that steps is the right-hand
        piece's; orders 4 and 5 give core.optimal each piece's exact Taylor coefficients)."""
        if not 0 <= order <= 5:
            raise ValueError("order must be 0..5")
        s0, s1 = self.interval
        return self._derivatives[order](np.clip(s, s0, s1))


def polyline_deviation_along(
    waypoints: np.ndarray, knots: np.ndarray, q: np.ndarray, s: np.ndarray
) -> PolylineDeviation:
    """``polyline_deviation`` of points q (M, n) of a path through ``waypoints`` (K, n) at path
    positions s (M,) (``knots`` (K,): the waypoints' positions): the same answer, found faster.

    A point between knots k and k + 1 is first measured against segments k - 1 .. k + 1 only: an
    upper bound of its distance to the whole polyline. Points are then measured against every
    segment in descending order of that bound, until the bound of the next is below the largest
    exact distance found: the result is exact, at a cost near M x 3 segments when the path stays
    close to its own segments (a blended or cubic path does)."""
    W, P = np.asarray(waypoints, float), np.atleast_2d(np.asarray(q, float))
    K = W.shape[0]
    k = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, K - 2)
    bound = np.full(P.shape[0], np.inf)
    for offset in (-1, 0, 1):
        seg = np.clip(k + offset, 0, K - 2)
        a, v = W[seg], W[seg + 1] - W[seg]
        vv = np.einsum("ij,ij->i", v, v)
        t = np.clip(np.einsum("ij,ij->i", P - a, v) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
        bound = np.minimum(bound, np.linalg.norm(P - a - t[:, None] * v, axis=1))
    order = np.argsort(-bound)
    best = PolylineDeviation(-1.0, 0, 0)
    chunk = 64
    for start in range(0, order.size, chunk):
        idx = order[start : start + chunk]
        if bound[idx[0]] <= best.distance:
            break
        found = polyline_deviation(W, P[idx])
        if found.distance > best.distance:
            best = PolylineDeviation(found.distance, found.segment, int(idx[found.sample]))
    return best
