"""core.paths: chord-length knots, interpolation end conditions, derivatives, input errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import InvalidInput
from core.paths import DEFAULT_PATH_TOLERANCE, INTERPOLATIONS, JointPath, chord_length_knots, polyline_deviation
from tests.planner_paths import polyline

WAYPOINTS = np.array(
    [
        [0.0, 0.5, -1.0],
        [0.4, 0.9, -0.7],
        [1.1, 0.2, -0.2],
        [0.8, -0.6, 0.3],
        [1.5, -0.4, 1.0],
    ]
)


def test_chord_length_knots_are_cumulative_euclidean_distances():
    expected = [0.0]
    for a, b in zip(WAYPOINTS[:-1], WAYPOINTS[1:], strict=True):
        expected.append(expected[-1] + math.dist(a, b))
    np.testing.assert_allclose(chord_length_knots(WAYPOINTS), expected, rtol=1e-14)
    path = JointPath(WAYPOINTS)
    np.testing.assert_allclose(path.knots, expected, rtol=1e-14)
    assert path.interval == (0.0, pytest.approx(expected[-1]))
    assert path.length == pytest.approx(expected[-1])
    assert path.dof == 3


def test_user_knots_are_kept():
    knots = [2.0, 2.5, 4.0, 4.1, 7.0]
    path = JointPath(WAYPOINTS, knots=knots)
    np.testing.assert_array_equal(path.knots, knots)
    assert path.interval == (2.0, 7.0)
    assert path.length == pytest.approx(5.0)


@pytest.mark.parametrize("interpolation", [i for i in INTERPOLATIONS if i != "blended"])  # blended: below
def test_spline_passes_through_waypoints(interpolation):
    path = JointPath(WAYPOINTS, interpolation=interpolation)
    np.testing.assert_allclose(path(path.knots), WAYPOINTS, atol=1e-12)
    for k, s in enumerate(path.knots):  # scalar evaluation gives one configuration
        q = path(float(s))
        assert q.shape == (3,)
        np.testing.assert_allclose(q, WAYPOINTS[k], atol=1e-12)


def test_natural_spline_has_zero_second_derivative_at_both_ends():
    path = JointPath(WAYPOINTS, interpolation="natural")
    np.testing.assert_allclose(path(np.array(path.interval), 2), 0.0, atol=1e-12)
    assert np.abs(path(np.array(path.interval), 1)).min() > 1e-3  # but it does move there


def test_clamped_spline_has_zero_first_derivative_at_both_ends():
    path = JointPath(WAYPOINTS, interpolation="clamped")
    np.testing.assert_allclose(path(np.array(path.interval), 1), 0.0, atol=1e-12)
    assert np.abs(path(np.array(path.interval), 2)).max() > 1e-3


def test_cubic_spline_is_not_a_knot():
    """Not-a-knot: q''' is continuous across the second and the second-to-last knots."""
    path = JointPath(WAYPOINTS)  # default interpolation
    assert path.interpolation == "cubic"
    eps = 1e-7
    for knot in (path.knots[1], path.knots[-2]):
        np.testing.assert_allclose(path(knot - eps, 3), path(knot + eps, 3), rtol=1e-6, atol=1e-9)
    # ... and does jump at an interior knot where the condition does not apply.
    knot = path.knots[2]
    assert np.abs(path(knot - eps, 3) - path(knot + eps, 3)).max() > 1e-3


def test_two_waypoints_give_a_straight_line_at_uniform_speed():
    path = JointPath([[0.0, 1.0], [3.0, -3.0]])  # chord length 5
    s = np.linspace(0.0, 5.0, 11)
    np.testing.assert_allclose(path(s), np.outer(s / 5.0, [3.0, -4.0]) + [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(path(s, 1), np.tile([0.6, -0.8], (11, 1)), atol=1e-12)
    np.testing.assert_allclose(path(s, 2), 0.0, atol=1e-12)


def _points_away_from_knots(path: JointPath, margin: float, count: int = 40) -> np.ndarray:
    s = np.linspace(*path.interval, count + 2)[1:-1]
    distance = np.abs(s[:, None] - path.knots[None, :]).min(axis=1)
    return s[distance > margin]


@pytest.mark.parametrize("interpolation", ["cubic", "natural", "clamped"])  # quintic: see below
def test_derivatives_match_central_finite_differences(interpolation):
    path = JointPath(WAYPOINTS, knots=[0.0, 0.7, 1.5, 2.6, 3.0], interpolation=interpolation)
    # On one cubic piece the central stencils below are exact but for rounding, except the first
    # derivative's, which is off by h^2 q''' / 6: it gets a smaller step.
    h, h1 = 1e-3, 1e-5
    s = _points_away_from_knots(path, margin=2.5 * h)
    assert s.size >= 20
    q = {k: path(s + k * h) for k in (-2, -1, 0, 1, 2)}
    first = (path(s + h1) - path(s - h1)) / (2 * h1)
    second = (q[1] - 2 * q[0] + q[-1]) / h**2
    third = (q[2] - 2 * q[1] + 2 * q[-1] - q[-2]) / (2 * h**3)
    np.testing.assert_allclose(path(s, 1), first, rtol=0, atol=1e-7)
    np.testing.assert_allclose(path(s, 2), second, rtol=0, atol=1e-6)
    np.testing.assert_allclose(path(s, 3), third, rtol=0, atol=1e-4)


def test_derivatives_of_order_one_and_two_are_continuous_at_knots():
    path = JointPath(WAYPOINTS)
    eps = 1e-9
    for knot in path.knots[1:-1]:
        for order in (0, 1, 2):
            np.testing.assert_allclose(path(knot - eps, order), path(knot + eps, order), atol=1e-6)


def test_order_out_of_range_is_rejected():
    path = JointPath(WAYPOINTS)
    with pytest.raises(ValueError):
        path(0.5, 6)


# -- invalid input ---------------------------------------------------------------------------------


def _field_of(**kwargs) -> tuple:
    with pytest.raises(InvalidInput) as err:
        JointPath(**kwargs)
    assert str(err.value)  # a message for people
    return err.value.field


@pytest.mark.parametrize("k", [1, 2, 4])
def test_consecutive_duplicate_waypoints(k):
    w = WAYPOINTS.copy()
    w[k] = w[k - 1]
    assert _field_of(waypoints=w) == ("waypoints", k)


def test_nearly_duplicate_waypoints_count_as_duplicates_but_small_steps_do_not():
    w = WAYPOINTS.copy()
    w[3] = w[2] + 1e-12
    assert _field_of(waypoints=w) == ("waypoints", 3)
    w[3] = w[2] + 1e-6
    JointPath(w)  # a small but real step is a valid path


def test_non_consecutive_repeats_are_a_valid_path():
    JointPath([[0.0], [1.0], [0.0], [1.0]])  # back and forth


def test_zero_length_path():
    assert _field_of(waypoints=[[0.3, 0.4]] * 3) == ("waypoints",)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_waypoint(bad):
    w = WAYPOINTS.copy()
    w[2, 1] = bad
    assert _field_of(waypoints=w) == ("waypoints", 2, 1)


@pytest.mark.parametrize(
    "waypoints",
    [
        pytest.param([0.0, 1.0, 2.0], id="1-d"),
        pytest.param([[0.0, 1.0]], id="one-waypoint"),
        pytest.param(np.zeros((3, 0)), id="no-joint"),
        pytest.param(np.zeros((2, 2, 2)), id="3-d"),
    ],
)
def test_waypoints_of_the_wrong_shape(waypoints):
    assert _field_of(waypoints=waypoints) == ("waypoints",)


@pytest.mark.parametrize(
    "knots, k",
    [
        ([0.0, 1.0, 1.0, 2.0, 3.0], 2),  # repeated
        ([0.0, 1.0, 2.0, 1.5, 3.0], 3),  # decreasing
        ([3.0, 2.0, 1.0, 0.5, 0.0], 1),  # reversed
    ],
)
def test_knots_not_strictly_increasing(knots, k):
    assert _field_of(waypoints=WAYPOINTS, knots=knots) == ("knots", k)


def test_non_finite_knot():
    assert _field_of(waypoints=WAYPOINTS, knots=[0.0, 1.0, float("nan"), 3.0, 4.0]) == ("knots", 2)


@pytest.mark.parametrize("count", [4, 6])
def test_wrong_number_of_knots(count):
    assert _field_of(waypoints=WAYPOINTS, knots=np.arange(count, dtype=float)) == ("knots",)


def test_unknown_interpolation():
    assert _field_of(waypoints=WAYPOINTS, interpolation="bezier") == ("interpolation",)


def test_linear_path_is_straight_segments_with_corners_where_the_slope_changes():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    path = JointPath(q, interpolation="linear")
    assert path.corners.tolist() == [2]  # (1, 0) is collinear and at chord-length knots: no corner
    s = np.linspace(0.0, 3.0, 301)
    expected = np.where((s <= 2)[:, None], np.column_stack([s, 0 * s]), np.column_stack([2 + 0 * s, s - 2]))
    np.testing.assert_allclose(path(s), expected, atol=1e-12)
    np.testing.assert_allclose(path(s, 2), 0.0, atol=1e-12)
    np.testing.assert_allclose(path(np.array([1.9, 2.1]), 1), [[1.0, 0.0], [0.0, 1.0]])
    # knots that are not the chord lengths change |q'| at the middle waypoint: a corner there too
    assert JointPath(q[:3], knots=[0.0, 1.0, 3.0], interpolation="linear").corners.tolist() == [1]


# ----------------------------------------------------------------------------------------------
# Quintic interpolation (C4, q'' = q''' = 0 at the ends) and the B-spline form of every path.


def test_quintic_derivatives_match_finite_differences_of_the_order_below():
    path = JointPath(WAYPOINTS, knots=[0.0, 0.7, 1.5, 2.6, 3.0], interpolation="quintic")
    s = np.linspace(*path.interval, 301)[1:-1]
    h = 1e-5
    for order in (1, 2, 3):
        fd = (path(s + h, order - 1) - path(s - h, order - 1)) / (2 * h)
        scale = np.abs(path(s, order)).max()
        np.testing.assert_allclose(path(s, order), fd, rtol=0, atol=1e-6 * max(scale, 1.0))


def test_quintic_third_derivative_is_continuous_at_knots_and_ends_are_straight():
    path = JointPath(WAYPOINTS, interpolation="quintic")
    eps = 1e-7
    inner = path.knots[1:-1]
    for order in (1, 2, 3):
        left, right = path(inner - eps, order), path(inner + eps, order)
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-4)
    for order in (2, 3):
        np.testing.assert_allclose(path(np.array(path.interval), order), 0.0, atol=1e-9)
    # a cubic spline's q''' jumps at the knots (the reason the quintic exists)
    cubic = JointPath(WAYPOINTS)
    assert np.abs(cubic(inner - eps, 3) - cubic(inner + eps, 3)).max() > 1e-2


def test_quintic_through_two_waypoints_is_the_straight_line():
    a, b = np.array([0.1, -0.4, 2.0]), np.array([1.1, 0.2, 1.5])
    path = JointPath(np.array([a, b]), interpolation="quintic")
    s = np.linspace(*path.interval, 11)
    u = (s / path.length)[:, None]
    np.testing.assert_allclose(path(s), a + u * (b - a), atol=1e-12)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
def test_bspline_form_is_the_same_curve(interpolation):
    knots = None if interpolation == "blended" else [0.0, 0.7, 1.5, 2.6, 3.0]  # blended sets its own
    path = JointPath(WAYPOINTS, knots=knots, interpolation=interpolation)
    spline = path.bspline()
    s = np.linspace(*path.interval, 997)
    # scipy's BSpline.derivative refuses more than one derivative at the triple knots of corners
    for order in range(2 if path.corners.size else 4):
        np.testing.assert_allclose(spline.derivative(order)(s) if order else spline(s), path(s, order),
                                   rtol=0, atol=1e-9 * max(1.0, np.abs(path(s, order)).max()))


# ----------------------------------------------------------------------------------------------
# polyline_deviation and the blended interpolation (straight segments, a C2 blend at every corner),
# on seeded planner-like polylines (tests/planner_paths.py) inside the Panda's position limits.

PANDA_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])  # rad, published
PANDA_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def _planner(seed: int, count: int = 40) -> np.ndarray:
    return polyline(count, PANDA_LOWER, PANDA_UPPER, seed=seed)


def _brute_force_distances(waypoints: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(M,) distance of each point to the polyline: every segment's nearest point, one segment at
    a time, straight from the coordinates (no expanded squares)."""
    best = np.full(q.shape[0], np.inf)
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        v = b - a
        t = np.clip((q - a) @ v / (v @ v), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * v), axis=1))
    return best


def _dense_s(path: JointPath, count: int = 20001) -> np.ndarray:
    """Uniform samples with every break and waypoint position (where the blends peak) among them."""
    return np.unique(np.concatenate((np.linspace(*path.interval, count), path.breaks, path.waypoint_s)))


def _corners(path: JointPath) -> np.ndarray:
    return np.flatnonzero(path.blend_extent > 0)


# -- polyline_deviation ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_polyline_deviation_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    waypoints = _planner(seed, 120)
    q = np.concatenate((
        waypoints[rng.integers(0, 120, 50)] + rng.normal(scale=0.02, size=(50, 7)),  # near the path
        rng.uniform(PANDA_LOWER, PANDA_UPPER, (50, 7)),  # anywhere
        waypoints[:-1] + rng.uniform(0, 1, (119, 1)) * np.diff(waypoints, axis=0),  # on it
    ))
    brute = _brute_force_distances(waypoints, q)
    dev = polyline_deviation(waypoints, q, block=5000)  # several chunks
    assert dev.distance == pytest.approx(brute.max(), rel=1e-12) and dev.sample == int(np.argmax(brute))
    worst = q[dev.sample]
    a, b = waypoints[dev.segment], waypoints[dev.segment + 1]
    t = np.clip((worst - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    assert np.linalg.norm(worst - a - t * (b - a)) == pytest.approx(dev.distance, rel=1e-12)  # the nearest segment
    on = polyline_deviation(waypoints, q[-119:])
    assert on.distance <= 1e-15 * 3 * np.abs(waypoints).max()  # on the polyline: 0 to coordinate rounding


def test_polyline_deviation_of_a_cubic_path_and_of_a_single_point():
    path = JointPath(WAYPOINTS)  # a cubic spline bulges beyond its polyline
    q = path(np.linspace(*path.interval, 3001))
    dev = path.deviation_from_polyline(q)
    assert dev.distance == pytest.approx(_brute_force_distances(WAYPOINTS, q).max(), rel=1e-12)
    assert dev.distance > 0.01
    single = polyline_deviation(WAYPOINTS[:2], WAYPOINTS[1] + [0.0, 0.3, 0.4])
    assert single == (pytest.approx(0.5), 0, 0)
    with pytest.raises(ValueError):
        polyline_deviation(WAYPOINTS, np.zeros((3, 2)))


# -- blended ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_blended_path_is_c2_at_every_blend_boundary_with_finite_third_derivative(seed):
    path = JointPath(_planner(seed), interpolation="blended")
    assert _corners(path).size >= 3 and path.corners.size == 0
    inner = path.breaks[1:-1]
    eps = 1e-9
    for order in (0, 1, 2):
        scale = max(1.0, float(np.abs(path(_dense_s(path), order)).max()))
        right = path(inner, order)  # at a break, the piece that starts there
        left = path(inner - eps, order) + eps * path(inner - eps, order + 1)  # the one ending there, to O(eps^2)
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * scale, err_msg=f"order {order}")
    third = path(_dense_s(path), 3)
    d_min = path.blend_extent[_corners(path)].min()
    # |q'''| <= 1.5 |u_out - u_in| / d_k^2 <= 3 / d_k^2: finite, and as the module docstring says
    assert np.isfinite(third).all() and np.linalg.norm(third, axis=1).max() <= 3.0 / d_min**2 * (1 + 1e-9)


@pytest.mark.parametrize("seed, tolerance", [(0, 0.01), (1, 0.01), (2, 1e-3), (3, 2e-4)])
def test_blended_path_passes_within_the_tolerance_of_each_waypoint_and_of_its_polyline(seed, tolerance):
    waypoints = _planner(seed)
    path = JointPath(waypoints, interpolation="blended", path_tolerance=tolerance)
    s = _dense_s(path)
    q = path(s)
    dev = path.deviation_from_polyline(q)
    brute = _brute_force_distances(waypoints, q)
    assert dev.distance == pytest.approx(brute.max(), rel=0, abs=1e-12)
    assert brute[dev.sample] == pytest.approx(dev.distance, rel=0, abs=1e-12)
    assert dev.distance <= tolerance * (1 + 1e-9)
    # each blended waypoint's distance from the path (the nearest of the dense samples), which bounds
    # the polyline's: within the tolerance, and each blend as long as allowed: at the tolerance, or at
    # half of a segment
    lengths = np.diff(path.knots)
    half = 0.5 * np.minimum(lengths[:-1], lengths[1:])
    k = _corners(path)
    miss = np.array([np.linalg.norm(q - waypoints[c], axis=1).min() for c in k])
    assert miss.max() <= tolerance * (1 + 1e-9)
    at_half = np.isclose(path.blend_extent[k], half[k - 1], rtol=1e-12)
    assert np.all(at_half | np.isclose(miss, tolerance, rtol=1e-9)), (miss, tolerance)
    np.testing.assert_array_equal(path.tolerance_bound, np.isin(np.arange(waypoints.shape[0]), k[~at_half]))
    if tolerance < 0.005:
        assert not at_half.all()  # the tolerance binds somewhere
    peak = _brute_force_distances(waypoints, path(path.waypoint_s[k]))
    assert np.all(peak <= miss * (1 + 1e-12))  # and the polyline is nearer than the waypoint
    # the rest is the polyline itself
    in_blend = np.zeros(s.size, bool)
    for c in k:
        in_blend |= np.abs(s - path.knots[c]) < path.blend_extent[c]
    assert brute[~in_blend].max() <= 1e-12


@pytest.mark.parametrize("seed", range(3))
def test_each_blend_uses_at_most_half_of_each_adjacent_segment(seed):
    path = JointPath(_planner(seed), interpolation="blended", path_tolerance=1.0)  # the segments bind
    lengths = np.diff(path.knots)
    d = path.blend_extent
    assert d[0] == d[-1] == 0.0
    assert np.all(d[1:-1] <= 0.5 * lengths[:-1] * (1 + 1e-12)) and np.all(d[1:-1] <= 0.5 * lengths[1:] * (1 + 1e-12))
    k = _corners(path)
    for edge in (path.knots[k] - d[k], path.knots[k] + d[k]):  # every blend is one piece, its ends breaks
        assert np.abs(path.breaks[:, None] - edge[None, :]).min(axis=0).max() <= 1e-12
    assert path.breaks.size <= 2 * k.size + (path.knots.size - 1) + 1


@pytest.mark.parametrize("seed", range(3))
def test_blended_ends_and_collinear_waypoints_are_passed_exactly(seed):
    waypoints = _planner(seed)
    path = JointPath(waypoints, interpolation="blended")
    ends = path(np.array(path.interval))
    np.testing.assert_allclose(ends, waypoints[[0, -1]], rtol=0, atol=1e-15)
    collinear = np.flatnonzero(path.blend_extent[1:-1] == 0) + 1
    assert collinear.size >= 5  # the planner's straight runs
    np.testing.assert_allclose(path(path.knots[collinear]), waypoints[collinear], rtol=0, atol=1e-14)


def test_a_collinear_waypoint_gets_no_blend_and_a_tiny_turn_does():
    w = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 1.0]])
    path = JointPath(w, interpolation="blended")
    assert path.blend_extent[1] == 0.0 and path.blend_extent[2] > 0.0
    np.testing.assert_array_equal(path(1.0), [1.0, 0.0])
    np.testing.assert_array_equal(path(np.array([0.5, 1.0, 1.5]), 1), [[1.0, 0.0]] * 3)  # straight through it
    for turn, blended in ((5e-10, False), (2e-9, True)):  # BLEND_TURN = 1e-9 rad
        tilted = np.array([[0.0, 0.0], [1.0, 0.0], [1.0 + np.cos(turn), np.sin(turn)]])
        assert (JointPath(tilted, interpolation="blended").blend_extent[1] > 0) == blended, turn


def test_the_blend_is_the_quartic_of_the_module_docstring():
    """A right angle in the plane, blend extent d: q(d) = W + (3/16) d (u_out - u_in) (its middle,
    the tolerance from W), q'' there 0.75 (u_out - u_in) / d, q''' steps to 1.5 (u_out - u_in) / d^2
    at its start."""
    tol = 0.01
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], interpolation="blended", path_tolerance=tol)
    d = path.blend_extent[1]
    assert d == pytest.approx(tol / (3 / 8 * np.sin(np.pi / 4)))
    delta = np.array([-1.0, 1.0])
    np.testing.assert_allclose(path(1.0), [1.0, 0.0] + 3 / 16 * d * delta, atol=1e-15)
    assert np.linalg.norm(path(1.0) - [1.0, 0.0]) == pytest.approx(tol, rel=1e-12)
    np.testing.assert_allclose(path(1.0, 2), 0.75 * delta / d, rtol=1e-12)
    np.testing.assert_allclose(path(1.0 - d, 3), 1.5 * delta / d**2, rtol=1e-12)
    np.testing.assert_allclose(path(1.0, 1), [0.5, 0.5], atol=1e-15)  # |q'| = cos(pi/4) at the middle


@pytest.mark.parametrize("tolerance", [0.01, 0.1])
def test_a_reversal_turns_back_within_the_tolerance_of_its_waypoint(tolerance):
    """Turning by pi, the blend runs back on the incoming segment (deviation 0 from the polyline) and
    turns 3/8 d short of the waypoint: the tolerance, d = tolerance / (3/8), where half the shorter
    segment (0.25) allows. Bounded by the distance from the polyline alone, it took that half and
    turned 0.094 short of a waypoint asked for within 0.01."""
    path = JointPath([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]], interpolation="blended", path_tolerance=tolerance)
    d = path.blend_extent[1]
    assert d == pytest.approx(min(tolerance / (3 / 8), 0.25))
    s = _dense_s(path, 2001)
    assert np.abs(path(s)[:, 1]).max() == 0.0
    assert path(s)[:, 0].max() == pytest.approx(1.0 - 3 / 8 * d)
    assert 1.0 - path(s)[:, 0].max() <= tolerance * (1 + 1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_waypoint_s_is_the_path_point_nearest_each_waypoint(seed):
    waypoints = _planner(seed)
    path = JointPath(waypoints, interpolation="blended")
    ws = path.waypoint_s
    assert np.all(np.diff(ws) > 0) and ws[0] == path.interval[0] and ws[-1] == path.interval[1]
    s = _dense_s(path, 40001)
    q = path(s)
    for k in range(1, waypoints.shape[0] - 1):  # nearest among the path points between the neighbours
        near = (s >= ws[k - 1]) & (s <= ws[k + 1])
        nearest = np.linalg.norm(q[near] - waypoints[k], axis=1).min()
        assert np.linalg.norm(path(ws[k]) - waypoints[k]) <= nearest + 1e-15, k


def test_other_interpolations_have_breaks_and_waypoint_s_at_their_knots():
    for interpolation in INTERPOLATIONS:
        if interpolation != "blended":
            path = JointPath(WAYPOINTS, knots=[0.0, 0.7, 1.5, 2.6, 3.0], interpolation=interpolation)
            np.testing.assert_array_equal(path.breaks, path.knots)
            np.testing.assert_array_equal(path.waypoint_s, path.knots)
            assert path.path_tolerance is None and not path.blend_extent.any()


def test_blended_input_errors():
    assert _field_of(waypoints=WAYPOINTS, knots=[0.0, 1.0, 2.0, 3.0, 4.0], interpolation="blended") == ("knots",)
    assert _field_of(waypoints=WAYPOINTS, interpolation="blended", corners=[2]) == ("corners",)
    for bad in (0.0, -0.1, float("nan"), float("inf")):
        assert _field_of(waypoints=WAYPOINTS, interpolation="blended", path_tolerance=bad) == ("path_tolerance",)
    assert _field_of(waypoints=WAYPOINTS, interpolation="cubic", path_tolerance=0.01) == ("path_tolerance",)
    assert JointPath(WAYPOINTS, interpolation="blended").path_tolerance == DEFAULT_PATH_TOLERANCE


@pytest.mark.parametrize("interpolation", ["cubic", "blended", "quintic"])
def test_the_answers_path_deviation_is_the_paths_largest_distance_from_the_polyline(interpolation):
    """core.pipeline measures path_deviation on the path (the motion follows it), a few points per
    piece refined by a scalar search: the largest distance from the polyline that 2,000 points per
    piece find, or a little more (their spacing misses the peak), never less; its time is when the
    trajectory is there."""
    from core import pipeline
    from core.limits import Limits
    from core.waypoints import planner_path

    rng = np.random.default_rng(3)
    waypoints = np.cumsum(rng.uniform(-0.4, 0.4, (12, 3)), axis=0)
    planned = planner_path(waypoints, None, interpolation, None, ("a", "b", "c"))
    limits = Limits.create(3, velocity=1.0, acceleration=2.0)
    problem = pipeline.TrajectoryProblem(planned.path, limits, ("a", "b", "c"), polyline=planned.polyline,
                                         waypoint_index=planned.index)
    solution = pipeline.solve(problem)
    deviation = solution.path_deviation
    breaks = planned.path.breaks
    s = np.unique(np.concatenate([np.linspace(a, b, 2001) for a, b in zip(breaks[:-1], breaks[1:], strict=True)]))
    brute = polyline_deviation(planned.polyline, planned.path(s)).distance
    # At least what the dense sampling finds, and a distance of a point of the path (so at most the
    # true largest, which 2,000 points per piece miss by ~1e-8 here).
    assert brute <= deviation.max <= brute + 1e-6
    assert polyline_deviation(planned.polyline, planned.path(np.array([deviation.s]))).distance == deviation.max
    position = solution.trajectory.evaluate(np.array([deviation.time])).positions[0]
    np.testing.assert_allclose(position, planned.path(np.array([deviation.s]))[0], atol=1e-9)
