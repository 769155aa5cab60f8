"""core.jerk: the jerk-limited minimum time by sequential LP, against independent references.

References: Ruckig (Berscheid & Kroeger 2021), the exact one-dimensional jerk-limited time-optimal
motion, for a straight line from rest to rest with the path parameter's limits
min_j(limit_j / |q'_j|); finite differences of the returned samples for the velocity, acceleration
and jerk they claim; core.verify's dense check, and a four times denser sampling of it, for the
limits; TOPP-RA (no jerk limit) as a lower bound on the duration.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import ruckig

from core import pipeline, robots, topp, verify
from core.budget import Deadline
from core.errors import BudgetExceeded, Infeasible, OutOfTime, SolverFailed
from core.jerk import grid as grids
from core.jerk import lp as jerk_lp
from core.jerk import scp, time_optimal_jerk
from core.jerk.solve import (
    COARSE_LPS,
    CONVERGED,
    FINE_LPS,
    JERK_SCALE,
    LP_GROWTH,
    MARGINS,
    PILOT_STAGES,
    REFINE_AT,
    GridAdvice,
    LpCost,
    Run,
    blend_nodes,
    budget_refusal,
    grid_advice,
    initial_margins,
    refined_excess,
)
from core.limits import Limits
from core.paths import JointPath, chord_length_knots
from core.trajectory import Sampling, StageJerkTrajectory
from core.waypoints import planner_path
from tests.planner_paths import polyline

LINE = np.array([[0.0, 0.0], [1.0, 0.5]])
KINEMATIC = {"velocity": [1.0, 2.0], "acceleration": [2.0, 3.0]}


def ruckig_duration(distance: float, v: float, a: float, j: float, end_acceleration: float = 0.0) -> float:
    """The exact minimum time of a motion from rest over ``distance`` to speed 0 and
    ``end_acceleration`` (0: to rest) with |v|, |a|, |j| bounds."""
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.target_acceleration = [end_acceleration]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    out = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, out) == ruckig.Result.Working
    return out.duration


def line_optimum(limits: Limits, line: np.ndarray = LINE) -> float:
    """T* of a straight line (LINE): the path parameter's limits are min_j limit_j / |q'_j|."""
    step = line[-1] - line[0]
    unit = np.abs(step) / np.linalg.norm(step)
    return ruckig_duration(float(np.linalg.norm(step)), *(float(np.min(getattr(limits, q) / unit))
                                                         for q in ("velocity", "acceleration", "jerk")))


def solve(path: JointPath, limits: Limits, robot=None) -> pipeline.Solution:
    """Through the service's own solve (dispatch, dense check, refusal), objective time with limits.jerk."""
    names = robot.joint_names if robot is not None else tuple(f"j{k}" for k in range(path.dof))
    return pipeline.solve(pipeline.TrajectoryProblem(path, limits, names, robot))


@pytest.mark.parametrize("move, jerk", [(1.0, 5.0), (1.0, 50.0), (1.0, 500.0), (1e-4, 50.0), (1e-5, 50.0),
                                        (1e-6, 50.0), (1.0, 1e5), (1.0, 1e6), (1.0, 1e8)])
@pytest.mark.parametrize("waypoints", [2, 10], ids=["two-waypoints", "ten-collinear-waypoints"])
def test_straight_line_matches_ruckig(waypoints, move, jerk):
    """T* <= T <= 1.001 T* (goal 1.0005) on the line from rest to rest, with kinematic limits only,
    through the general solver: the 10-waypoint line is 9 spline pieces of the same segment. Also
    LINE shrunk to ``move`` rad and huge jerk limits, where the LP's squared speeds near rest span
    twelve decades (unscaled, HiGHS's status was Unknown: a 422) and the end stages' ramps are
    under r's rounding (1e8)."""
    line = move * LINE
    path = JointPath(np.linspace(line[0], line[1], waypoints))
    limits = Limits.create(2, jerk=jerk, **KINEMATIC)
    t_star = line_optimum(limits, line)
    solution = solve(path, limits)
    assert solution.solver.method == "scp-lp-path-parameter-constant-jerk"
    assert solution.check.feasible
    assert t_star <= solution.duration <= 1.001 * t_star, solution.duration / t_star
    assert solution.solver.converged and solution.solver.estimated_excess <= 1e-2


@pytest.mark.parametrize("waypoints, jerk", [([[0.0], [1e-4]], 50.0), ([[0.0], [1e-5]], 50.0),
                                             ([[0.0], [0.5], [1.0]], 1e5), ([[0.0], [0.5], [1.0]], 1e6)],
                         ids=["1e-4-rad", "1e-5-rad", "jerk-1e5", "jerk-1e6"])
def test_tiny_moves_and_huge_jerk_limits_answer_near_ruckig(waypoints, jerk):
    """One joint, velocity 1, acceleration 2: the cases that were a 422 lp-Unknown (issue 12)."""
    path = JointPath(np.array(waypoints))
    limits = Limits.create(1, velocity=1.0, acceleration=2.0, jerk=jerk)
    t_star = ruckig_duration(waypoints[-1][0], 1.0, 2.0, jerk)
    solution = solve(path, limits)
    assert solution.check.feasible
    assert t_star <= solution.duration <= 1.001 * t_star, solution.duration / t_star
    assert solution.solver.converged


def test_samples_agree_with_their_finite_differences():
    """The reported velocities, accelerations and jerks are the derivatives of the positions:
    central differences of the samples (every 0.1 ms) agree, and the differenced jerk is within
    the limit as the dense check says."""
    limits = Limits.create(2, jerk=50.0, **KINEMATIC)
    traj = time_optimal_jerk(JointPath(LINE), limits).trajectory
    dt = 1e-4
    t = np.arange(2 * dt, traj.duration - 2 * dt, dt)
    smp = traj.evaluate(t)
    # central differences err by dt^2 / 6 times the third derivative: ~1e-7 for q and qd, and for
    # qdd at most ~0.3% of the limit on the shortest stages (the geometric refinement at rest);
    # the stages join to ~1e-9 rad and ~1e-7 rad/s (the model's relations hold to the LP's
    # tolerance), which a difference over 2 dt reads as up to ~1e-5 of the speed and ~5e-4 of the
    # acceleration; compared where the jerk does not step between the three samples (at nodes it does)
    step = np.abs(np.diff(smp.jerks, axis=0)).max(axis=1)
    smooth = (step[:-1] < 0.01 * limits.jerk.min()) & (step[1:] < 0.01 * limits.jerk.min())
    assert smooth.mean() > 0.95
    for lower, higher, tol in ((smp.positions, smp.velocities, 1e-5), (smp.velocities, smp.accelerations, 1e-3),
                               (smp.accelerations, smp.jerks, 5e-3)):
        fd = (lower[2:] - lower[:-2]) / (2 * dt)
        assert np.abs(fd - higher[1:-1]).max(axis=1)[smooth].max() <= tol * np.abs(higher).max()
    fd_jerk = (smp.accelerations[2:] - smp.accelerations[:-2]) / (2 * dt)
    assert np.max(np.abs(fd_jerk) / limits.jerk) <= 1.0 + verify.TOLERANCE


@pytest.fixture(scope="module")
def panda():
    return robots.load_builtin("panda")


@pytest.fixture(scope="module")
def planner_solutions(panda):
    """A 20-waypoint planner polyline, blended and as a cubic spline, at jerk 50 rad/s^3."""
    waypoints = polyline(20, panda.position_lower, panda.position_upper, seed=1)
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    out = {}
    for interpolation in ("blended", "cubic"):
        path = JointPath(waypoints, interpolation=interpolation)
        out[interpolation] = (path, limits, solve(path, limits, panda))
    return out


def sharp_turn(panda, turn_deg: float) -> tuple[JointPath, Limits, np.ndarray]:
    """Two 1.3 rad segments of a Panda path (every joint alike on the first) meeting at a turn of
    ``turn_deg`` (180: a pick and return), blended within 0.01 rad; the model's limits, 50 rad/s^3."""
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    u = np.ones(7) / np.sqrt(7)
    v = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.0])
    v = (v - (v @ u) * u) / np.linalg.norm(v - (v @ u) * u)
    turn = np.radians(turn_deg)
    corner = home + 1.3 * u
    waypoints = np.array([home, corner, corner + 1.3 * (np.cos(turn) * u + np.sin(turn) * v)])
    path = JointPath(waypoints, interpolation="blended", path_tolerance=0.01)
    return path, Limits.for_robot(panda, panda.dof, panda.joint_names, jerk=50.0), waypoints


def test_a_pick_and_return_answers_near_its_one_dimensional_optimum_and_says_how_near(panda):
    """The reversal: every joint moves on one line, out to 0.01 short of the waypoint (the blend's
    turn) and back, so T* is the one-dimensional optimum of that line's parameter (Ruckig, out to
    rest in speed at each turning acceleration, the best of them, twice; the torques stay under 0.3
    of their limits). The answer is within 2% of it, and its estimate is at least the true excess
    (1.2346 s, 1.2% over, estimate 0.11, not converged). With the blend's ends and middle its only
    nodes it was 2.81 s (excess estimate 0.94); with them and the last pair's estimate alone, 1.3125 s,
    7.6% over, said converged (7.9e-3)."""
    path, limits, waypoints = sharp_turn(panda, 180.0)
    step = waypoints[1] - waypoints[0]
    unit = np.abs(step) / np.linalg.norm(step)
    v, a, j = (float(np.min(getattr(limits, q) / unit)) for q in ("velocity", "acceleration", "jerk"))
    out = float(np.linalg.norm(step)) - 0.01  # to the blend's turn
    t_star = 2.0 * min(ruckig_duration(out, v, a, j, end_acceleration=-f * a) for f in np.linspace(0.0, 1.0, 21))
    solution = solve(path, limits, panda)
    assert solution.check.feasible
    assert t_star * (1 - verify.TOLERANCE) <= solution.duration <= 1.02 * t_star, solution.duration / t_star
    assert solution.duration / t_star - 1 <= solution.solver.estimated_excess
    assert solution.solver.converged == (solution.solver.estimated_excess <= CONVERGED)


def test_a_sharp_turn_blended_within_its_tolerance_converges_near_stopping_there(panda):
    """120 degrees against stopping at the waypoint (two rest-to-rest lines, each Ruckig's optimum at
    the path parameter's limits): at most 2% slower (the tight blend, q''' ~ 1 / d^2, is crossed
    slowly; 1.3% measured), converged. With the blend's ends and middle its only nodes, 1.617 s
    (1.10x), not converged."""
    path, limits, waypoints = sharp_turn(panda, 120.0)
    stopping = line_optimum(limits, waypoints[:2]) + line_optimum(limits, waypoints[1:])
    solution = solve(path, limits, panda)
    assert solution.check.feasible and solution.solver.converged
    assert solution.duration <= 1.02 * stopping, solution.duration / stopping
    assert np.linalg.norm(path(path.waypoint_s[1]) - waypoints[1]) == pytest.approx(0.01, rel=1e-9)


@pytest.mark.parametrize("jerk", [50.0, 500.0])
def test_a_tight_blends_nodes_keep_clear_of_the_nodes_every_grid_has(jerk):
    """A reviewer's request (5 waypoints of 3 joints, path_tolerance 0.0571): a tight blend's middle,
    once among its inner nodes, lay an ulp from its piece's middle, which every grid has: a stage of
    2e-15 whose node times did not increase, a 500."""
    waypoints = np.array([[-0.03130835837858584, -1.8036852607477158, -0.23718128214773312],
                          [-0.42736115412788256, -0.10728482040546591, -0.5335797533992825],
                          [-1.4994987990404969, 1.0795152392105625, -0.5208147266473605],
                          [-0.6369028381252151, -0.6748736105307189, -0.9464140516828858],
                          [1.4143485260213746, -0.91384070493767, 1.1225653579262584]])
    path = JointPath(waypoints, interpolation="blended", path_tolerance=0.057103356654606044)
    inner = blend_nodes(path)
    assert inner.size > 0
    b = path.breaks
    nodes = np.union1d(np.union1d(b, 0.5 * (b[:-1] + b[1:])), inner)
    assert np.diff(nodes).min() > 1e-9 * path.length
    solution = solve(path, Limits.create(3, velocity=2.0, acceleration=5.0, jerk=jerk))
    assert solution.check.feasible


@pytest.mark.parametrize("interpolation", ["blended", "cubic"])
def test_planner_path_is_feasible_on_a_denser_check_and_slower_than_toppra(planner_solutions, panda, interpolation):
    path, limits, solution = planner_solutions[interpolation]
    assert solution.check.feasible
    assert isinstance(solution.trajectory, StageJerkTrajectory)
    denser = verify.check(solution.trajectory, limits, panda, per_piece=4 * verify.PER_PIECE, uniform=20_000)
    assert denser.feasible, denser.max_ratio
    assert solution.check.max_ratio["jerk"] >= 0.99  # the jerk limit is what decides
    jerk_free = Limits(velocity=limits.velocity, acceleration=limits.acceleration)
    t_topp = topp.time_optimal(path, jerk_free).trajectory.duration
    assert solution.duration > t_topp
    assert solution.figures.minimum_time == pytest.approx(t_topp, rel=1e-9)
    report = solution.solver
    assert report.converged == (report.estimated_excess <= 1e-2)
    assert 0 <= report.estimated_excess < 0.05
    # the grid grows with the path: at least two stages per piece
    assert report.gridpoints - 1 >= 2 * (path.breaks.size - 1)


def test_higher_jerk_limits_approach_the_jerk_free_minimum():
    path = JointPath(LINE)
    base = Limits.create(2, **KINEMATIC)
    t_topp = topp.time_optimal(path, base).trajectory.duration
    durations = [time_optimal_jerk(path, Limits.create(2, jerk=j, **KINEMATIC)).trajectory.duration
                 for j in (5.0, 50.0, 5000.0)]
    assert durations[0] > durations[1] > durations[2] > t_topp
    assert durations[2] < 1.01 * t_topp


def test_a_request_predicted_over_its_budget_is_refused_after_the_pilot():
    """The pilot's LPs, timed, predict the rest: a budget they cannot fit is a BudgetExceeded at
    gridpoints with the prediction (over the budget), not a solve that runs until the pool kills it."""
    limits = Limits.create(2, **KINEMATIC, jerk=[5.0, 5.0])
    with pytest.raises(BudgetExceeded) as err:
        time_optimal_jerk(JointPath(LINE), limits, budget_s=1e-3)  # less than the TOPP-RA solve alone
    assert err.value.field == ("gridpoints",)
    details = err.value.details
    assert details["budget"] == "time" and details["time_budget_s"] == 1e-3
    # out of time before the pilot's first LP (the deadline), or predicted over it after the pilot
    assert details.get("predicted_s", np.inf) > 1e-3
    assert "TOPP_SOLVE_TIMEOUT_S" in str(err.value)
    answered = time_optimal_jerk(JointPath(LINE), limits, budget_s=60.0)  # room: the same answer as unbounded
    assert answered.converged and answered.check.feasible


def test_a_budget_refusal_suggests_no_gridpoints_over_the_callers_cap(monkeypatch):
    """The advice of a refusal is a count a caller may send: at most ``max_gridpoints`` (the
    service's TOPP_MAX_GRIDPOINTS), though the default grid it was asked for is finer (before: a
    lowered cap of 21 and the advice "use gridpoints 47", refused as cap-exceeded when followed).
    The rest's prediction is made 1 s a fine stage, so the refusal and its advice do not depend on
    this machine's speed."""
    monkeypatch.setattr(LpCost, "solves", lambda self, fine, coarse: float(fine))
    limits = Limits.create(2, **KINEMATIC, jerk=50.0)
    suggested = {}
    for cap in (None, 21):
        with pytest.raises(BudgetExceeded) as err:
            time_optimal_jerk(JointPath(LINE), limits, budget_s=60.0, max_gridpoints=cap)
        suggested[cap] = err.value.details["suggested_gridpoints"]
    assert suggested[None] > 21 and 2 <= suggested[21] <= 21


def test_lp_cost_scales_as_stages_to_its_growth_and_inverts():
    cost = LpCost(per_lp=0.01, stages=60)
    assert cost.seconds(120, 10) == pytest.approx(10 * 0.01 * 2**LP_GROWTH)
    fit = cost.stages_within(5.0, 26, 10)
    total = cost.seconds(fit, 26) + cost.seconds(fit // 2, 10)
    assert total <= 5.0 * (1 + 1e-9) < cost.seconds(fit + 2, 26) + cost.seconds((fit + 2) // 2, 10)
    assert cost.stages_within(0.0, 26, 10) == 0


def test_without_scipys_highs_binding_the_milp_fallback_gives_the_same_optimum(monkeypatch):
    """core.jerk.lp warm-starts HiGHS through scipy's private binding; where a scipy lacks it,
    scipy.optimize.milp (cold) must give the same line optimum, only slower."""
    from core.jerk import lp

    monkeypatch.setattr(lp, "_highs", None)
    limits = Limits.create(2, jerk=50.0, **KINEMATIC)
    solution = solve(JointPath(LINE), limits)
    t_star = line_optimum(limits)
    assert solution.check.feasible and t_star <= solution.duration <= 1.001 * t_star


@pytest.fixture(scope="module")
def blended_model(panda):
    """core.jerk's model of a blended 20-waypoint planner path on a 40-stage grid, and a z off its
    solution: random path accelerations and speeds 10% off TOPP-RA's (every term of the jerk alive)."""
    from core.jerk import grid as grids
    from core.jerk.model import Model

    waypoints = polyline(20, panda.position_lower, panda.position_upper, seed=1)
    path = JointPath(waypoints, interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    tm = topp.time_optimal(path, Limits(velocity=limits.velocity, acceleration=limits.acceleration)).trajectory.timing
    R = float(chord_length_knots(path.waypoints)[-1])  # the grid's unit; a uniform grid in it suffices here
    r = grids.with_breaks(np.linspace(0.0, R, 41), (path.breaks - path.interval[0]) * R / path.length)
    model = Model(path, limits, panda, r, 0.0, 0.0)
    rng = np.random.default_rng(0)
    x = tm.x_at(model.s_of(model.r)) * model.scale**2 * (1 + 0.1 * rng.uniform(-1, 1, model.N + 1))
    a = rng.normal(size=model.N + 1) * 0.02
    x[0] = x[-1] = a[0] = a[-1] = 0.0
    z = np.concatenate([x, a])
    v = np.sqrt(x)
    assert np.all((0.5 * (v[:-1] + v[1:])) ** 2 > np.diff(a) * model.d / 3)  # every stage a cubic (h smooth)
    return model, z


def test_the_jerk_rows_are_its_first_order_expansion(blended_model):
    """Model.jerk_linearised against finite differences of Model.jerk_ratios (v = sqrt(x) and
    1 / h exact): off by second-order terms only (100x less per 10x smaller step), and a small
    part of the change it models. Frozen v and 1 / h (the former rows) were off to first order.
    (Its value at the point equals jerk_ratios' by construction, b = f(z) - A z: not a check.)"""
    model, z = blended_model
    A, b = model.jerk_linearised(z)
    f0 = model.jerk_ratios(z)
    rng = np.random.default_rng(1)
    step = rng.normal(size=z.size) * np.abs(z).max()
    step[[0, model.N, model.N + 1, -1]] = 0.0  # the rest ends stay at rest
    errors, changes = [], []
    for eps in (1e-5, 1e-6):
        dz = eps * step
        linear = np.einsum("nfjk,nk->nfj", A, (z + dz)[model.cols]) + b
        errors.append(np.abs(linear - model.jerk_ratios(z + dz)).max())
        changes.append(np.abs(model.jerk_ratios(z + dz) - f0).max())
    assert errors[1] < 0.03 * errors[0]
    assert errors[0] < 1e-2 * changes[0] and errors[1] < 1e-3 * changes[1]  # the gradient, not only the value


def test_the_stage_relations_are_their_first_order_expansion(blended_model):
    """Model.equalities_linearised: G z - b is the residual x_i+1 - x_i - (a_i + a_i+1)(d_i + c_i(z))
    to second order about the point (Model.residuals, the same relation, as reference): off by
    100x less per 10x smaller step, and a small part of the change. (At the point they are equal
    by construction, b = G z - residual(z): not a check.)"""
    model, z = blended_model

    def residual(z):  # Model.residuals is relative to the largest x
        return model.residuals(z) * z[: model.N + 1].max()

    G, b = model.equalities_linearised(z)  # on every stage's columns
    step = np.random.default_rng(2).normal(size=z.size) * np.abs(z).max()
    step[[0, model.N, model.N + 1, -1]] = 0.0
    errors = []
    for eps in (1e-5, 1e-6):
        dz = eps * step
        change = np.abs(residual(z + dz) - residual(z)).max()
        errors.append(np.abs(np.abs((G * (z + dz)[model.cols]).sum(axis=1) - b) - residual(z + dz)).max())
        assert errors[-1] < 1e-2 * change
    assert errors[1] < 0.03 * errors[0]


def test_a_blended_planner_path_at_a_high_jerk_limit_converges(panda):
    """Issue 12's failures were at high jerk limits on blended planner paths (tight blends, where
    the jerk's own speed bound drops steeply): an oscillating SLP (60 waypoints) and an infeasible
    first LP (200 waypoints), both too slow for this suite (tests/bench/bench_jerk.py has them;
    one 200-waypoint case is below, on a caller's grid). A short path of the same kind: feasible
    on the dense check, converged, and between TOPP-RA's minimum time and 1.1 of it."""
    jerk = 200.0
    waypoints = polyline(8, panda.position_lower, panda.position_upper, seed=0)
    path = JointPath(waypoints, interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=jerk)
    solution = solve(path, limits, panda)
    assert solution.check.feasible
    t_topp = solution.figures.minimum_time
    assert t_topp < solution.duration < 1.1 * t_topp
    assert solution.solver.converged and solution.solver.estimated_excess <= 1e-2


@pytest.mark.parametrize("move", [1e-8, 1e-7, 1e-6, 2e-6, 5e-6, 1e-5, 1e-4])
def test_tiny_moves_with_velocity_and_jerk_limits_only_answer_at_ruckigs_optimum(move):
    """One joint, velocity 1 and jerk 10 only (before: a 422 lp-Not Set from 1e-8 to 2e-6 rad,
    22-39% slow and not converged at 5e-6 and 1e-5). TOPP-RA without an acceleration limit is at
    the speed limit an instant after the ends, 1e8 x the x a jerk ramp reaches on 1e-6 rad: the
    first LP under that bound answered x = 0 inside the path. Reference: Ruckig (an acceleration
    limit of 1e9, never reached: T* = 4 (d / 20)^(1/3))."""
    solution = solve(JointPath([[0.0], [move]]), Limits.create(1, velocity=1.0, jerk=10.0))
    t_star = ruckig_duration(move, 1.0, 1e9, 10.0)
    assert t_star == pytest.approx(4 * (move / 20) ** (1 / 3), rel=1e-6)
    assert solution.check.feasible and solution.solver.converged
    assert t_star * (1 - 1e-6) <= solution.duration <= 1.001 * t_star, solution.duration / t_star


@pytest.mark.parametrize("joints, jerk, t_star", [
    (1, 1e-300, (32 / 1e-300) ** (1 / 3)), (1, 1e-160, (32 / 1e-160) ** (1 / 3)), (1, 1e154, 1.0), (1, 1e300, 1.0),
    (4, 1e308, 1.0)])
def test_jerk_limits_at_the_ends_of_the_floats_answer_the_closed_form(joints, jerk, t_star):
    """One joint, 1 rad, velocity 1 and a jerk limit of 1e-300 ... 1e300 only: the end ramp's length
    (core.jerk.grid.ramp_length, a^3 / 6 j^2 with a = j^(2/3) without an acceleration limit, 1/6)
    was inf / inf or 0 / 0 at 1e300 and 1e-300, a NaN that left the ends unrefined (0.7% slow at
    1e300, not converged at 1e-300), and 0 at 1e154 (j^2 overflows, a^3 not: not converged); on 4
    joints moving alike, jerk / |q'_j| = 2e308 is past the floats. Closed forms, each joint 1 rad:
    (32 d / j)^(1/3) where the jerk never lets the speed limit bind, d / v where it does at once."""
    dq = np.full(joints, 1 / np.sqrt(joints))  # q' per unit chord length at the ends
    assert grids.ramp_length(dq, None, np.full(joints, jerk)) == pytest.approx(1 / 6)
    problem = pipeline.TrajectoryProblem(JointPath([[0.0] * joints, [1.0] * joints]),
                                         Limits.create(joints, velocity=1.0, jerk=jerk),
                                         tuple(f"j{k}" for k in range(joints)),
                                         sampling=Sampling(count=3))  # (1e100 s at the default 100 Hz: refused)
    solution = pipeline.solve(problem)
    assert solution.check.feasible and solution.solver.converged
    assert t_star * (1 - 1e-9) <= solution.duration <= 1.005 * t_star, solution.duration / t_star


def test_the_lp_refuses_non_finite_data():
    """core.jerk.lp.WarmLP: a NaN row bound, an infinite coefficient, a NaN cost or variable bound
    is a typed solver error (a 422 solver-failed), never an LP solved (HiGHS answered each of
    these "optimal": the NaN bound as none, the inf row dropped in the scaling). A finite LP
    gives scipy's linprog's optimum."""
    from scipy.optimize import linprog

    from core.jerk.lp import WarmLP

    c, A = np.array([-1.0, -2.0]), np.array([[1.0, 1.0], [1.0, 3.0]])
    lb, ub, lz, uz = np.full(2, -np.inf), np.array([4.0, 6.0]), np.zeros(2), np.full(2, 10.0)
    reference = linprog(c, A_ub=A, b_ub=ub, bounds=list(zip(lz, uz, strict=True))).x
    assert np.allclose(WarmLP().solve(c, A, lb, ub, lz, uz), reference, atol=1e-9)
    bad_A = A.copy()
    bad_A[0, 1] = np.inf
    for args in ((c, A, lb, np.array([np.nan, 6.0]), lz, uz), (c, bad_A, lb, ub, lz, uz),
                 (np.array([np.nan, -2.0]), A, lb, ub, lz, uz), (c, A, lb, ub, np.array([0.0, np.nan]), uz),
                 (c, A, np.array([np.inf, -np.inf]), ub, lz, uz)):
        with pytest.raises(SolverFailed) as err:
            WarmLP().solve(*args)
        assert err.value.details["status"] == "lp-non-finite-data" and err.value.field == ("limits", "jerk")
    with pytest.raises(SolverFailed):  # a scale that underflows the cost to inf
        WarmLP().solve(c, A, lb, ub, lz, uz, scale=np.array([1e-320, 1.0]))


POLYTOPE = (20, 2000)  # variables, rows


def polytope(seed: int = 3):
    """A polytope of 2000 random halfspaces in 20 variables (most of them redundant): rng, A, the
    rows' bounds, and a mask with all but 10 rows lazy."""
    rng = np.random.default_rng(seed)
    n, m = POLYTOPE
    lazy = np.ones(m, bool)
    lazy[:10] = False
    return rng, rng.normal(size=(m, n)), np.full(m, -np.inf), 1.0 + rng.uniform(0.0, 0.05, m), lazy


def solve_like_scp(lp, rng, A, lb, ub, lazy, steps: int) -> tuple[np.ndarray, list[int]]:
    """``steps`` LPs on the polytope with moving costs and a trust box about the last answer, as
    core.jerk.scp has, each checked against linprog with every row; the last answer and the rows
    HiGHS held at each."""
    from scipy.optimize import linprog

    c0, z, held = rng.normal(size=A.shape[1]), np.zeros(A.shape[1]), []
    for _ in range(steps):
        c = c0 + 0.1 * rng.normal(size=c0.size)
        lz, uz = z - 0.2, z + 0.2
        reference = linprog(c, A_ub=A, b_ub=ub, bounds=list(zip(lz, uz, strict=True)))
        z = lp.solve(c, A, lb, ub, lz, uz, lazy=lazy, at=z)
        assert c @ z == pytest.approx(reference.fun, rel=1e-7, abs=1e-9)
        assert np.max(A @ z - ub) <= 1e-7
        held.append(lp.rows_solved - sum(held))
    return z, held


def test_lazy_rows_give_the_optimum_of_the_whole_lp():
    """core.jerk.lp's lazy rows: a sequence of LPs of 2000 rows (``polytope``, ``solve_like_scp``)
    answers as linprog does with every row, cold from a point (``at``) and warm from the last
    basis; the answers meet every row, left out or not, though HiGHS held a fraction of them when
    warm; an LP whose relaxation is infeasible is an ``LPFailed`` (as the whole one is)."""
    from core.jerk.lp import LPFailed, WarmLP

    rng, A, lb, ub, lazy = polytope()
    lp = WarmLP()
    z, held = solve_like_scp(lp, rng, A, lb, ub, lazy, 6)
    assert max(held[1:]) < A.shape[0] / 4, held  # warm, HiGHS held under a quarter of the rows
    with pytest.raises(LPFailed):
        lp.solve(np.ones(z.size), A, np.full(A.shape[0], 5.0), ub, z - 0.2, z + 0.2, lazy=lazy, at=z)


def test_lazy_rows_of_any_scale_give_the_optimum_of_the_whole_lp():
    """core.jerk.lp scales each row by its largest entry as HiGHS is given it (the rows it holds,
    those added, a cold start's every row): the polytope's rows multiplied by 1e-6 ... 1e6, bounds
    alike, and the variables given a scale, answer as the unscaled polytope solved whole does."""
    from core.jerk.lp import WarmLP

    rng, A, lb, ub, lazy = polytope(seed=5)
    factors = 10.0 ** rng.uniform(-6, 6, A.shape[0])
    scaled = WarmLP()
    c0, z, z_ref = rng.normal(size=A.shape[1]), np.zeros(A.shape[1]), WarmLP()
    for _ in range(4):
        c = c0 + 0.1 * rng.normal(size=c0.size)
        lz, uz = z - 0.2, z + 0.2
        reference = z_ref.solve(c, A, lb, ub, lz, uz)  # every row, unscaled rows
        z = scaled.solve(c, A * factors[:, None], lb * factors, ub * factors, lz, uz,
                         scale=np.full(A.shape[1], 0.5), lazy=lazy, at=z)
        assert c @ z == pytest.approx(c @ reference, rel=1e-7, abs=1e-9)
        assert np.max(A @ z - ub) <= 1e-7


def test_a_row_that_cannot_be_scaled_is_refused_where_it_is_scaled():
    """core.jerk.lp: a row whose scaling overflows (one entry of 1e-310: its factor 1 / 1e-310 is
    inf) or underflows (1e-320 on a variable of scale 1e-5: every entry scaled to 0) is an
    ``LPDataInvalid`` where it is scaled: in a cold LP (every row is, to pick the near ones), and
    held in a warm one; lazy in a warm LP whose answer meets it unscaled it is not scaled, and the
    LP answers as without it. (The underflow was an all-zero row HiGHS was given: its bound lost.)"""
    from core.jerk.lp import WarmLP

    rng, A, lb, ub, lazy = polytope(seed=7)
    c, z = rng.normal(size=A.shape[1]), np.zeros(A.shape[1])
    lz, uz = z - 0.2, z + 0.2
    reference = WarmLP().solve(c, A, lb, ub, lz, uz)

    def extended(entry: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        row = np.zeros((1, A.shape[1]))
        row[0, 0] = entry
        return np.vstack((A, row)), np.r_[lb, -np.inf], np.r_[ub, 1.0]  # slack: |entry z_0| << 1

    scale = np.ones(A.shape[1])
    for entry, scale[0] in ((1e-310, 1.0), (1e-320, 1e-5)):
        A2, lb2, ub2 = extended(entry)
        with pytest.raises(SolverFailed) as err:  # cold, the row lazy: scaled with every row
            WarmLP().solve(c, A2, lb2, ub2, lz, uz, scale=scale, lazy=np.r_[lazy, True], at=z)
        assert err.value.details["status"] == "lp-non-finite-data"
        for held in (True, False):
            lp = WarmLP()
            A1, lb1, ub1 = extended(1.0)  # the same shape with a harmless row: the next LP is warm
            lp.solve(c, A1, lb1, ub1, lz, uz, scale=scale, lazy=np.r_[lazy, not held], at=z)
            if held:
                with pytest.raises(SolverFailed) as err:
                    lp.solve(c, A2, lb2, ub2, lz, uz, scale=scale, lazy=np.r_[lazy, False], at=z)
                assert err.value.details["status"] == "lp-non-finite-data"
            else:
                answer = lp.solve(c, A2, lb2, ub2, lz, uz, scale=scale, lazy=np.r_[lazy, True], at=z)
                assert c @ answer == pytest.approx(c @ reference, rel=1e-9)


def test_a_stalled_simplex_run_is_finished_by_the_interior_point_method(monkeypatch):
    """core.jerk.lp: a simplex run past the stall limit is stopped and the LP solved by HiGHS's
    interior point method (on a blended planner path the dual simplex ran 20 s on a 17k-row LP that
    the interior point method proved infeasible in 0.05 s). With a stall limit of 0 every run
    stalls: the LPs of the lazy-rows test (cold, warm after an interior point answer, lazy and
    whole) still answer linprog's optimum, the infeasible one is still an ``LPFailed``, the stalls
    are counted, and HiGHS is left on its own choice of solver."""
    from core.jerk import lp as lps

    monkeypatch.setattr(lps, "STALL_S", 0.0)
    monkeypatch.setattr(lps, "STALL_PER_ROW_S", 0.0)
    rng, A, lb, ub, lazy = polytope()
    for rows in (lazy, None):
        lp = lps.WarmLP()
        z, _ = solve_like_scp(lp, rng, A, lb, ub, rows, 3)
        assert lp.highs.getOptionValue("solver")[1] == "choose"  # the simplex again for the next LP
        assert lp.stalls == lp.rounds / 2  # every run a stall and an interior point run
        runs = lp.rounds
        with pytest.raises(lps.LPFailed):
            lp.solve(np.ones(z.size), A, np.full(A.shape[0], 5.0), ub, z - 0.2, z + 0.2, lazy=rows, at=z)
        assert runs < lp.rounds and lp.highs.getOptionValue("solver")[1] == "choose"


def test_a_lazy_relaxation_that_is_unbounded_is_solved_whole():
    """core.jerk.lp: a column bounded only by lazy rows makes the reduced LP unbounded; the LP is
    then solved whole (cold) and answers linprog's optimum with every row."""
    from scipy.optimize import linprog

    from core.jerk.lp import WarmLP

    A = np.array([[1.0, 0.0], [1.0, -1.0], [0.0, 1.0], [0.0, -1.0]])  # x1 <= 4, x1 - x2 <= 1; lazy: |x2| <= 3
    lb, ub = np.full(4, -np.inf), np.array([4.0, 1.0, 3.0, 3.0])
    lz, uz = np.array([0.0, -np.inf]), np.array([10.0, np.inf])
    lazy = np.array([False, False, True, True])
    at = np.array([0.0, 0.0])  # far (scaled) from both lazy bounds: a cold LP leaves them out at first
    for c in (np.array([0.0, -1.0]), np.array([-1.0, -2.0])):  # up x2: without the lazy rows unbounded
        reference = linprog(c, A_ub=A, b_ub=ub, bounds=list(zip(lz, uz, strict=True)))
        z = WarmLP().solve(c, A, lb, ub, lz, uz, lazy=lazy, at=at)
        assert c @ z == pytest.approx(reference.fun, rel=1e-9) and z[1] == pytest.approx(3.0)


@pytest.fixture(scope="module")
def coarse_and_fine(panda):
    """A 6-waypoint blended Panda path's Run, its coarse and fine models (a Family on TOPP-RA's
    timing) and the coarse grid's solution."""

    path = JointPath(polyline(6, panda.position_lower, panda.position_upper, seed=2), interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    run = Run(path, limits, None, topp.time_optimal(path, limits, None).trajectory, 0.0, 0.0)
    family = grids.Family(*run.topp_times(), run.nodes, run.breaks, run.ramps)
    fine_r = family.fine(120)
    fine, coarse = run.model(fine_r), run.model(family.coarse(fine_r))
    margins = {q: np.full(coarse.N, v) for q, v in MARGINS.items()}
    bound = run.topp_bound(coarse)
    solution = run.solve(coarse, scp.start(coarse, bound, margins))
    assert solution.converged
    return run, coarse, fine, solution.z


def test_a_coarse_solution_carried_to_its_fine_grid_is_the_same_motion(coarse_and_fine):
    """Run.carried: the coarse solution's state at the fine grid's nodes (every other one the
    coarse grid's) splits each coarse stage into two of the same constant jerk: the stage
    relations hold on the fine grid (before, linear interpolation of x and a broke them near a
    slow end by more than the first trust region, and the first LP was infeasible), the coarse
    nodes keep their x and a, and the fine grid's trajectory is the coarse one's motion."""
    run, coarse, fine, z = coarse_and_fine
    carried = run.carried(coarse, z, fine)
    assert fine.residuals(carried).max() <= 1e-9, fine.residuals(carried).max()
    on = np.isin(fine.r, coarse.r)
    assert on.sum() == coarse.r.size
    np.testing.assert_allclose(fine.node_x(carried)[on], coarse.node_x(z), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fine.node_a(carried)[on], coarse.node_a(z), rtol=1e-9, atol=1e-9)
    before, after = run.trajectory(coarse, z), run.trajectory(fine, carried)
    assert after.duration == pytest.approx(before.duration, rel=1e-9)
    t = np.linspace(0.0, before.duration, 777)
    np.testing.assert_allclose(after.evaluate(t).positions, before.evaluate(t).positions, atol=1e-9)
    np.testing.assert_allclose(after.evaluate(t).velocities, before.evaluate(t).velocities, atol=1e-7)


def test_a_restart_that_ends_worse_than_the_kept_steps_gives_them_back(coarse_and_fine, monkeypatch):
    """scp.solve: an infeasible LP after kept steps restarts from ``start`` (a pilot's rescue), but
    a restart that ends unconverged and worse than the last kept iterate (more stages it cannot
    time, infeasible where it was feasible, or slower or more infeasible) answers that iterate.
    Before, a 200-waypoint pilot restarted at 15.30 s and ended on the restart's 16.03 s, and the
    grids timed by it gave a 200 of 24.4 s (``gridpoints`` 2399, below). Here a carried start with
    x 5% high (too fast) is restored by the first LP; the second LP, and the first after the
    restart, are made infeasible, so the restart ends on ``start``'s jerk-free iterate."""

    run, coarse, fine, z = coarse_and_fine
    start = run.carried(coarse, z, fine)
    fine.node_x(start)[1:-1] *= 1.05  # (a view)
    margins = {q: np.full(fine.N, v) for q, v in MARGINS.items()}
    calls, starts = [], []
    solve, cold = jerk_lp.WarmLP.solve, scp.start

    def infeasible_second_and_fourth(self, *args, **kwargs):  # (the third is start's own LP)
        calls.append(1)
        if len(calls) in (2, 4):
            raise jerk_lp.LPFailed("Infeasible")
        return solve(self, *args, **kwargs)

    def restart(*args, **kwargs):
        starts.append(1)
        return cold(*args, **kwargs)

    monkeypatch.setattr(jerk_lp.WarmLP, "solve", infeasible_second_and_fourth)
    monkeypatch.setattr(scp, "start", restart)
    out = scp.solve(fine, start, margins, delta=0.1)
    assert starts == [1] and len(calls) == 4 and not out.converged
    restored = out.durations[1]  # the first LP's step, kept (it restores the too fast start: slower)
    assert restored > fine.duration(start) and out.duration == restored == out.durations[-1]
    assert fine.residuals(out.z).max() < fine.residuals(start).max()


def test_a_restart_from_a_start_within_the_rows_that_ends_worse_gives_the_start_back(coarse_and_fine,
                                                                                       monkeypatch):
    """scp.solve: a warm start within the linear rows (here a coarse solution carried to the fine
    grid) whose LPs are infeasible, within its trust region and within DELTA0, restarts from
    ``start``; ending worse than that start, it answers the start (a review's find: a round whose
    steps were all rejected answered ``start``'s iterate, far more infeasible than its own start).
    Here the first, second and fourth LPs are made infeasible (the third is ``start``'s own)."""

    run, coarse, fine, z = coarse_and_fine
    carried = run.carried(coarse, z, fine)
    calls = []
    solve = jerk_lp.WarmLP.solve

    def infeasible_but_the_third(self, *args, **kwargs):
        calls.append(1)
        if len(calls) != 3:
            raise jerk_lp.LPFailed("Infeasible")
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(jerk_lp.WarmLP, "solve", infeasible_but_the_third)
    out = scp.solve(fine, carried, {q: np.full(fine.N, v) for q, v in MARGINS.items()}, delta=0.1)
    assert len(calls) == 4 and not out.converged
    np.testing.assert_array_equal(out.z, carried)
    assert out.duration == fine.duration(carried) == out.durations[-1]


def test_time_at_reads_nodes_exactly_and_inverts_s_between_them(coarse_and_fine, monkeypatch):
    """StageJerkTrajectory.time_at: a node's own time where s is a node's position (no bisection:
    every break of core.jerk's grids is a node, and break_times is read by every dense check), and
    between nodes the time whose s(t) is that position, in one call mixing both."""
    from core.trajectory import JerkTimedTrajectory

    run, coarse, _, z = coarse_and_fine
    traj = run.trajectory(coarse, z)
    bisect = JerkTimedTrajectory.time_at
    with monkeypatch.context() as patched:
        patched.setattr(JerkTimedTrajectory, "time_at", lambda self, s: pytest.fail("bisected for nodes"))
        np.testing.assert_array_equal(traj.time_at(traj.s), traj.t)
        np.testing.assert_array_equal(traj.break_times(), traj.time_at(run.node_s(run.breaks)))
    assert JerkTimedTrajectory.time_at is bisect
    t_mid = 0.5 * (traj.t[:-1] + traj.t[1:])
    s_mid = traj.path_state(t_mid)[0]
    moving = np.diff(traj.s) > 0
    mixed = np.concatenate((s_mid[moving], traj.s[1:-1]))
    out = traj.time_at(mixed)
    np.testing.assert_allclose(out[: moving.sum()], t_mid[moving], rtol=0, atol=1e-9 * traj.duration)
    np.testing.assert_array_equal(out[moving.sum():], traj.t[1:-1])


def test_a_slowed_motion_scales_every_derivative_by_its_order(coarse_and_fine):
    """JerkTimedTrajectory.slowed(k): the motion at k t is the original's at t, its velocities
    / k, accelerations / k^2, jerks / k^3 (what ``slowing_factor`` relies on); which asks the
    k that brings the largest over-limit ratio to 1 + tolerance / 2 by its order, 1 where none is
    over, and None where a check slowing cannot fix (torque, jumps) fails."""
    from core.jerk.solve import slowing_factor as slowing

    run, coarse, _, z = coarse_and_fine
    traj, k = run.trajectory(coarse, z), 1.01
    slow = traj.slowed(k)
    assert slow.duration == pytest.approx(k * traj.duration, rel=1e-12)
    t = np.linspace(0.0, traj.duration, 501)
    a, b = traj.evaluate(t), slow.evaluate(k * t)
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-12)
    for ours, theirs, order in ((b.velocities, a.velocities, 1), (b.accelerations, a.accelerations, 2),
                                (b.jerks, a.jerks, 3)):
        np.testing.assert_allclose(ours, theirs / k**order, rtol=1e-9, atol=1e-9)

    def check(**ratios):
        return verify.Check(feasible=False, max_ratio=ratios)

    target = 1.0 + 0.5 * verify.TOLERANCE
    assert slowing(check(velocity=0.9, jerk=1.0009)) == 1.0
    assert slowing(check(velocity=1.004, jerk=1.003)) == pytest.approx(1.004 / target)  # > (1.003 / target)^(1/3)
    assert slowing(check(acceleration=1.003, jerk=1.003)) == pytest.approx((1.003 / target) ** 0.5)
    assert slowing(check(jerk=1.003, torque=1.002)) is None
    assert slowing(check(jerk=1.003, velocity_jump=2.0)) is None
    assert slowing(check(jerk=float("nan"))) is None


def test_out_of_time_on_the_fine_grid_the_coarse_answer_stands(monkeypatch):
    """time_optimal_jerk: the fine solve (from the coarse solution, keeping a round's time) that
    runs out of its budget leaves the coarse grid's answer: dense-feasible, its estimate NaN, not
    converged (a 504 would discard a usable motion)."""
    calls = []
    solve = Run.solve

    def out_on_the_third(self, m, *args, **kwargs):  # pilot, coarse, then the fine grid
        calls.append(m.N)
        if len(calls) == 3:
            raise Deadline.after(0.0).exceeded("out of time", field=("gridpoints",))
        return solve(self, m, *args, **kwargs)

    monkeypatch.setattr(Run, "solve", out_on_the_third)
    limits = Limits.create(2, **KINEMATIC, jerk=50.0)
    result = time_optimal_jerk(JointPath(LINE), limits, budget_s=30.0)
    assert calls[2] > calls[1]  # the fine grid, after the coarse one
    assert result.grid_size == calls[1] + 1 and result.check.feasible
    assert np.isnan(result.estimated_excess) and not result.converged
    assert result.trajectory.duration >= line_optimum(limits) * (1 - 1e-6)


def test_a_fine_answer_with_a_stage_it_cannot_time_gives_way_to_the_coarse_one(monkeypatch):
    """time_optimal_jerk: a fine answer with a stage no cubic from its node reaches the next one
    (Model.unreachable: its trajectory's position would step there, which no round of margins
    mends) leaves the coarse grid's answer, as running out of time does."""
    calls = []
    solve = Run.solve

    def spoilt_third(self, m, *args, **kwargs):  # pilot, coarse, then the fine grid
        calls.append(m.N)
        out = solve(self, m, *args, **kwargs)
        if len(calls) == 3:
            k = m.N // 2
            out.z = out.z.copy()
            m.node_a(out.z)[k] = -1e3 * (m.node_x(out.z)[k] + 1.0) / m.d[k]  # braking through zero speed
            assert m.unreachable(out.z)
        return out

    monkeypatch.setattr(Run, "solve", spoilt_third)
    limits = Limits.create(2, **KINEMATIC, jerk=50.0)
    result = time_optimal_jerk(JointPath(LINE), limits)
    assert calls[2] > calls[1] and result.grid_size == calls[1] + 1  # the coarse grid's answer
    assert result.check.feasible and result.check.max_ratio["position_jump"] <= 1.0
    assert np.isnan(result.estimated_excess) and not result.converged
    assert result.trajectory.duration >= line_optimum(limits) * (1 - 1e-6)


@pytest.fixture(scope="module")
def hardest_bench_path(panda):
    """(path, limits) of the jerk bench's hardest row: its 200-waypoint blended Panda body (seed 0),
    as the service builds the path, at 3 rad/s^2 and 50 rad/s^3."""
    waypoints = polyline(200, panda.position_lower, panda.position_upper, seed=0).round(6)  # the bench's body
    path = planner_path(waypoints, None, "blended", None, panda.joint_names, panda).path  # and the service's path
    return path, Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)


@pytest.mark.parametrize("stages", [1300, 2398])
def test_a_200_waypoint_path_on_a_callers_grid_answers_near_its_default_grids_answer(panda, hardest_bench_path,
                                                                                     stages):
    """A 200-waypoint blended planner path (the bench's, seed 0, jerk 50 rad/s^3) on a caller's
    grid. On 1300 stages the fine solve's start, the coarse motion carried to the fine grid, is
    infeasible within the warm start's trust region (0.1) and feasible within the first one (0.5):
    before, the solve restarted from the jerk-free LP, 80x as infeasible, whose steps the filter
    refused against the carried start's infeasibility; its answer had a stage it could not time,
    and the request was a 422 "defect of the solver" (a 0.2 mrad step of position). On 2398 the
    pilot restarted at 15.30 s and ended on the restart's 16.03 s; on grids timed by that, the fine
    solve restarted after 35 kept steps (at 13.41 s) and ended on 13.68 s, and the rounds from the
    coarse answer made it 24.4 s (now the pilot answers 15.30 s, and the coarse and fine solves
    converge, 13.34 s). Without a budget, ~6 s each; with the compiled passes (core.topp.stagewise,
    as the install builds them: toppra's solver wrapper gives other pilot timings)."""
    path, limits = hardest_bench_path
    result = time_optimal_jerk(path, limits, panda, stages=stages)
    assert result.check.feasible and result.check.max_ratio["position_jump"] <= 1.0
    # the default grid's answer at c965aa9 (1332 stages): 13.4268 s; the coarse grid's on 1300: 13.68 s
    assert result.minimum_time < result.trajectory.duration <= 13.4268 * 1.01


def test_the_benchs_200_waypoint_blended_path_converges_on_its_default_grid(panda, hardest_bench_path):
    """The bench's hardest row (200-waypoint blended planner path, seed 0, jerk 50 rad/s^3) on its
    default grid, without a budget. With one trust region common to every point the solves' kept
    steps alternated about optima that are no vertex of the LP (the fine solve's true infeasibility
    0.108 / 0.202 for 38 LPs at trust region 0.2, in the service's budget) and the answer was not
    converged (13.3641 s, in 6.5 s); with each point's own trust region (scp.adapted_move_limits) it
    converges (13.3598 s, in 5.5 s). With the compiled passes, as the test above."""
    path, limits = hardest_bench_path
    result = time_optimal_jerk(path, limits, panda)
    assert result.converged and result.estimated_excess <= 1e-2
    assert result.check.feasible and result.check.max_ratio["position_jump"] <= 1.0
    assert result.minimum_time < result.trajectory.duration <= 13.40


def test_adapted_move_limits_halve_a_reversed_points_trust_region_and_restore_a_steady_ones():
    """scp.adapted_move_limits, per point: moved back against the last kept step (by more than SETTLED of
    its trust region), its trust region halves; moved on the same way, it doubles, up to delta's;
    a move under SETTLED of its trust region has no direction and leaves it as it was."""
    factor = np.array([[1.0, 0.5, 0.5, 0.25, 0.5]])
    region = 0.2 * factor
    direction = np.array([[1.0, 1.0, 1.0, 1.0, 0.0]])
    moved = np.array([[0.1, -0.1, 0.01, 0.1, -0.1]])
    factor, now = scp.adapted_move_limits(moved, region, factor, direction)
    np.testing.assert_array_equal(now, [[1, -1, 0, 1, -1]])
    np.testing.assert_array_equal(factor, [[1.0, 0.25, 0.5, 0.5, 0.5]])
    first, _ = scp.adapted_move_limits(moved, region, np.ones((1, 5)), None)  # a first step: nothing to compare with
    np.testing.assert_array_equal(first, np.ones((1, 5)))


def spoil_solve(monkeypatch, nth: int, outcome: str) -> list[int]:
    """Run.solve with its ``nth`` call raising SolverFailed (``outcome`` "failed") or returning
    unconverged ("not converged"); the stage counts of every call, in order."""
    calls = []
    solve = Run.solve

    def spoilt(self, m, *args, **kwargs):
        calls.append(m.N)
        if len(calls) == nth and outcome == "failed":
            raise SolverFailed("the LP failed", field=("limits", "jerk"))
        out = solve(self, m, *args, **kwargs)
        if len(calls) == nth:
            out.converged = False
        return out

    monkeypatch.setattr(Run, "solve", spoilt)
    return calls


@pytest.mark.parametrize("outcome", ["failed", "not converged"])
def test_a_refinement_that_fails_or_does_not_converge_leaves_the_fine_answer(monkeypatch, panda, outcome):
    """time_optimal_jerk: the refinement (the fine grid doubled, optional) that fails or ends
    unconverged, as the sequential LP can on grids that fine, leaves the fine grid's answer: a
    usable motion, never a 422 or an unconverged grid's answer in its place. (This path, at
    JointPath's default blend, refines from 140 to 261 stages: its fine estimate is 1.25e-2.)"""
    calls = spoil_solve(monkeypatch, 4, outcome)  # pilot, coarse, fine, then the refinement
    path = JointPath(polyline(20, panda.position_lower, panda.position_upper, seed=0), interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=200.0)
    result = time_optimal_jerk(path, limits, panda)
    assert len(calls) >= 4 and calls[3] > 1.5 * calls[2]  # the refinement was tried, on about twice the stages
    assert result.grid_size == calls[2] + 1 and result.check.feasible
    assert result.estimated_excess > REFINE_AT * CONVERGED and not result.converged  # the fine pair's estimate


def cubic_ur5_path() -> tuple[JointPath, Limits, object]:
    """A cubic spline through 30 dense planner waypoints, UR5, jerk 1000 rad/s^3 only: one doubling
    of its fine grid leaves the estimate at 1.65e-2, a second at 1.3e-2 (its drop, 0.77%, is 0.63 of
    the one before: the geometric tail; 8.3e-3 by the pair alone), a third at 3.9e-3."""
    ur5 = robots.load_builtin("ur5")
    waypoints = polyline(30, 0.5 * ur5.position_lower, 0.5 * ur5.position_upper, seed=2).round(6)
    limits = Limits.for_robot(ur5, ur5.dof, ur5.joint_names, jerk=1000.0)
    return JointPath(waypoints, interpolation="cubic"), limits, ur5


@pytest.mark.parametrize("order", [1.0, 0.5, 2.0])
def test_the_three_grid_estimate_is_the_excess_of_a_power_law_in_the_stages(order):
    """T(N) = T* (1 + C N^-p) on grids 1.9x apart, the excess relative to the answer as the estimate
    is: at order 1 or above the Richardson estimate of the last pair (exact at 1, 2.9x the excess
    at 2), at order 0.5 the geometric tail of the drops (exact: N^-0.5 falls by a constant ratio per
    grid), where the pair alone says 0.42 of it."""
    t_star, c, n = 2.0, 5.0, np.array([100.0, 190.0, 361.0])
    t = t_star * (1 + c * n**-order)
    excess = 1 - t_star / t[2]
    estimate = refined_excess(*t, 1.9)
    assert estimate >= excess * (1 - 1e-12)
    assert estimate == pytest.approx(excess, rel=1e-9) if order <= 1.0 else estimate < 3 * excess
    # approached from below (durations rising to T*), the same reading of the drops' sizes
    below = 2 * t_star - t
    if order <= 1.0:
        assert refined_excess(*below, 1.9) == pytest.approx(t_star / below[2] - 1, rel=1e-9)


def test_the_three_grid_estimate_of_drops_that_do_not_fall_is_large_and_continuous():
    """Equal or growing drops read as TAIL_RATIO / (1 - TAIL_RATIO) = 3x the last, the same on
    either side of equal drops (it jumped from 1e11 to 4e-3 there); drops of both signs read as at
    least the larger."""
    last = 4e-3
    for first in (4e-3 * (1 + 1e-12), 4e-3, 4e-3 * (1 - 1e-12), 2e-3):
        t_fine = 1.0
        estimate = refined_excess(t_fine + last + first, t_fine + last, t_fine, 1.9)
        assert estimate == pytest.approx(3 * last, rel=1e-9), first
    assert refined_excess(1.02, 0.995, 1.0, 1.9) >= 0.025


def test_the_fine_grid_doubles_again_while_its_estimate_is_not_converged():
    """time_optimal_jerk: where one doubling of the fine grid leaves the estimate over CONVERGED,
    the grid doubles again, each refinement about twice the last grid, each answer faster, and the
    estimate from the last three grids is converged."""
    result = time_optimal_jerk(*cubic_ur5_path())
    nodes, durations = zip(*result.iterations, strict=True)  # pilot, coarse, fine, refinements, rounds
    refined = [k for k in range(3, len(nodes)) if nodes[k] > 1.5 * nodes[k - 1]]
    assert refined == [3, 4, 5]
    assert all(nodes[k] < 2.2 * nodes[k - 1] and durations[k] < durations[k - 1] for k in refined)
    assert result.grid_size == nodes[5] and result.check.feasible
    assert result.converged and result.estimated_excess <= CONVERGED


@pytest.mark.parametrize("outcome", ["failed", "not converged"])
def test_a_second_refinement_that_fails_leaves_the_first_ones_answer(monkeypatch, outcome):
    """time_optimal_jerk: a second doubling that fails or ends unconverged gives back the first
    refinement's answer (the last grid that stood), with that pair's estimate, not the fine grid's."""
    calls = spoil_solve(monkeypatch, 5, outcome)  # pilot, coarse, fine, first refinement, then the second
    result = time_optimal_jerk(*cubic_ur5_path())
    assert len(calls) >= 5 and calls[4] > 1.5 * calls[3] > 2.25 * calls[2]  # both refinements were tried
    assert result.grid_size == calls[3] + 1 and result.check.feasible
    assert result.estimated_excess == pytest.approx(1.65e-2, rel=0.05) and not result.converged


@pytest.mark.parametrize("how", ["predicted", "ran out"])
def test_a_refinement_whose_round_does_not_fit_gives_way_to_the_fine_answer(monkeypatch, panda, how):
    """time_optimal_jerk: a refinement that converged but whose dense check needs a round that does
    not fit the budget (predicted not to, or running out in its LPs) gives way to the fine grid's
    solve (checked, and its rounds run, on its own grid): a 200, where the round alone was a 504."""
    state = {"solves": [], "refined": None}
    solve, seconds, check = Run.solve, LpCost.seconds, verify.check

    def counted(self, m, *args, **kwargs):
        if how == "ran out" and state["refined"] is not None and m.N == state["refined"]:
            raise Deadline.after(0.0).exceeded("out of time", field=("gridpoints",))  # its round
        out = solve(self, m, *args, **kwargs)
        state["solves"].append(m.N)
        if len(state["solves"]) == 4:  # pilot, coarse, fine, then the refinement
            state["refined"] = m.N
        return out

    def no_time_for_the_refined_grid(self, stages, lps):  # once refined, its rounds never fit
        return 1e9 if how == "predicted" and stages == state["refined"] else seconds(self, stages, lps)

    def refined_fails(trajectory, *args, **kwargs):  # by a jerk excess no slowing within 1e-3 takes off
        report = check(trajectory, *args, **kwargs)
        if state["refined"] is not None and trajectory.t.size == state["refined"] + 1:
            return dataclasses.replace(report, feasible=False, max_ratio={**report.max_ratio, "jerk": 1.5})
        return report

    monkeypatch.setattr(Run, "solve", counted)
    monkeypatch.setattr(LpCost, "seconds", no_time_for_the_refined_grid)
    monkeypatch.setattr(verify, "check", refined_fails)
    path = JointPath(polyline(20, panda.position_lower, panda.position_upper, seed=0), interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=200.0)
    result = time_optimal_jerk(path, limits, panda, budget_s=60.0)
    fine = state["solves"][2]
    assert state["refined"] is not None and state["refined"] > 1.5 * fine  # refined, then given up
    assert result.grid_size == fine + 1 and result.check.feasible
    assert result.estimated_excess > REFINE_AT * CONVERGED and not result.converged  # the fine pair's estimate


def test_a_check_failed_by_a_small_kinematic_excess_is_passed_by_slowing(monkeypatch):
    """time_optimal_jerk: jerk margins of 1.002 (the LPs allow 0.2% over the limit) fail the dense
    check by ~0.2%; with no margin rounds left (MAX_ROUNDS 0: the state after the last round) the
    motion is slowed uniformly onto the limits instead of being refused: the answer passes the
    check, its jerk ratio at 1 + tolerance / 2, ~(1.002 / 1.0005)^(1/3) slower than the fine solve,
    and the slowing is in the estimate."""
    from core.jerk import solve as jerk_solve

    monkeypatch.setattr(jerk_solve, "MARGINS", {**jerk_solve.MARGINS, "jerk": 1.002})
    monkeypatch.setattr(jerk_solve, "MAX_ROUNDS", 0)
    limits = Limits.create(2, **KINEMATIC, jerk=50.0)
    result = time_optimal_jerk(JointPath(LINE), limits)
    assert result.check.feasible
    assert result.check.max_ratio["jerk"] == pytest.approx(1.0 + 0.5 * verify.TOLERANCE, abs=1e-6)
    fine = result.iterations[2][1]  # (pilot, coarse, fine): the fine solve's duration
    slower = result.trajectory.duration / fine
    assert 1.0003 <= slower <= (1.002 / (1.0 + 0.5 * verify.TOLERANCE)) ** (1 / 3) * (1 + 1e-6)
    assert result.estimated_excess >= slower - 1.0


def test_the_sequential_lp_stops_at_its_deadline(panda):
    """scp.solve with a Deadline (core.budget): every LP gets HiGHS's time limit from what is left,
    and none left is the BudgetExceeded at gridpoints the prediction raises (before: each LP could
    run to HiGHS's own 20 s inside a 10 s request). A 600-stage grid of a blended planner path: its
    LPs take ~0.5 s each, 40 of them unbounded."""
    from core.jerk.model import FRACTIONS, Model

    path = JointPath(polyline(20, panda.position_lower, panda.position_upper, seed=1), interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    model = Model(path, limits, panda, np.linspace(0.0, float(chord_length_knots(path.waypoints)[-1]), 601), 0.0, 0.0)
    margins = {q: np.full(model.N, v) for q, v in MARGINS.items()}
    tm = topp.time_optimal(path, Limits(velocity=limits.velocity, acceleration=limits.acceleration)).trajectory.timing
    bound = tm.x_at(model.s_of(model.point_r().ravel())).reshape(model.N, -1) * model.scale**2
    with pytest.raises(BudgetExceeded) as err:
        scp.start(model, bound, margins, deadline=Deadline.after(0.0))
    assert "fewer waypoints" in str(err.value)
    line = Model(JointPath(LINE), Limits.create(2, velocity=1.0, acceleration=2.0, jerk=10.0), None,
                 np.linspace(0.0, float(chord_length_knots(LINE)[-1]), 41), 0.0, 0.0)
    with pytest.raises(OutOfTime) as out:  # two waypoints: no fewer to suggest
        scp.start(line, np.full((line.N, FRACTIONS.size), 1.0), {q: np.full(line.N, v) for q, v in MARGINS.items()},
                  deadline=Deadline.after(0.0))
    assert "fewer waypoints" not in str(out.value) and "no limits.jerk" in str(out.value)
    z0 = scp.start(model, bound, margins)
    for seconds in (0.0, 0.05):
        t0 = time.perf_counter()
        with pytest.raises(BudgetExceeded) as err:
            scp.solve(model, z0, margins, deadline=Deadline.after(seconds))
        # HiGHS reads its clock between simplex iterations: 0.2-0.26 s over with the machine's other
        # core busy; the solve without a deadline runs ~40 LPs of ~0.5 s.
        assert time.perf_counter() - t0 < seconds + 1.0
        assert err.value.field == ("gridpoints",) and err.value.details["budget"] == "time"
        assert err.value.details["time_budget_s"] == seconds and "TOPP_SOLVE_TIMEOUT_S" in str(err.value)
        assert isinstance(err.value, OutOfTime)  # run out, not predicted: the service's 504


def ruckig_line_duration(limits: Limits, line: np.ndarray, start_speed: float, end_speed: float) -> float:
    """T* of LINE-like straight lines between path speeds (path acceleration 0 at both ends)."""
    step = line[-1] - line[0]
    unit = np.abs(step) / np.linalg.norm(step)
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [float(np.linalg.norm(step))]
    inp.current_velocity, inp.target_velocity = [start_speed], [end_speed]
    inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([float(np.min(getattr(limits, q) / unit))]
                                                            for q in ("velocity", "acceleration", "jerk"))
    out = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(inp, out) == ruckig.Result.Working
    return out.duration


@pytest.mark.parametrize("start_speed, end_speed", [(1e-9, 0.0), (0.0, 1e-9), (1e-9, 1e-9), (0.3, 0.0), (0.3, 0.5)])
def test_a_moving_end_continues_with_zero_path_acceleration(start_speed, end_speed):
    """A jerk limit means a continuous acceleration: an end with a path speed continues a
    constant-speed motion, so its path acceleration is 0 (before: free, a step into the motion,
    and the answer was up to 14% faster than the optimum that starts at zero acceleration).
    Reference: Ruckig's exact 1-DoF optimum on the line with those boundary speeds and zero
    boundary accelerations; the dense check (jerk included) holds, and at speeds of 1e-9 the
    answer is the rest-to-rest one."""
    limits = Limits.create(2, jerk=50.0, **KINEMATIC)
    problem = pipeline.TrajectoryProblem(JointPath(LINE), limits, ("j0", "j1"), start_path_velocity=start_speed,
                                         end_path_velocity=end_speed)
    solution = pipeline.solve(problem)
    traj = solution.trajectory
    t_star = ruckig_line_duration(limits, LINE, start_speed, end_speed)
    assert t_star <= solution.duration <= 1.001 * t_star, solution.duration / t_star
    assert traj.s_ddot[0] == 0.0 and traj.s_ddot[-1] == 0.0
    assert traj.s_dot[0] == pytest.approx(start_speed, rel=1e-9)
    assert traj.s_dot[-1] == pytest.approx(end_speed, rel=1e-9)
    ends = traj.evaluate(np.array([0.0, traj.duration]))
    assert np.abs(ends.accelerations).max() <= 1e-9  # a line: q'' = 0, so the joints' too
    assert solution.check.feasible and solution.check.max_ratio["jerk"] <= 1.0 + verify.TOLERANCE
    if max(start_speed, end_speed) <= 1e-9:
        assert solution.duration >= line_optimum(limits) * (1 - 1e-6)  # at least the rest-to-rest optimum


@pytest.mark.parametrize("robot_name, waypoints, seed, interpolation, speeds", [
    ("panda", 8, 0, "blended", (0.0, 1e-9)),  # an infeasible first LP: TOPP-RA's end x a rounding under 1e-18
    ("ur5", 6, 1, "cubic", (2.3e-10, 3.19e-9)),  # the same
    ("ur5", 6, 0, "cubic", (9.93e-11, 1.92e-13)),  # a position step of 6e-6 rad at 3 s (a first stage of 3 s)
], ids=["panda-blended-1e-9", "ur5-cubic-3e-9", "ur5-cubic-1e-10"])
def test_near_zero_end_speeds_answer_as_from_rest(robot_name, waypoints, seed, interpolation, speeds):
    """Found by fuzzing boundary speeds of 1e-13 to 1e-3 on planner paths (before: 2 infeasible
    first LPs, 2 motions with steps refused, 2 out of time in the rounds of 24): an end at 1e-9
    answers feasible, at zero path acceleration, within 1e-3 of the rest-to-rest answer (which it
    cannot beat by more than the speed gives: 1e-9 of the path's length per second)."""
    robot = robots.load_builtin(robot_name)
    scale = 1.0 if robot_name == "panda" else 0.5
    path = JointPath(polyline(waypoints, scale * robot.position_lower, scale * robot.position_upper, seed=seed),
                     interpolation=interpolation)
    extra = {"acceleration": 3.0, "jerk": 50.0} if robot_name == "panda" else {"jerk": 100.0}
    limits = Limits.for_robot(robot, robot.dof, robot.joint_names, **extra)
    rest = pipeline.solve(pipeline.TrajectoryProblem(path, limits, robot.joint_names, robot))
    moving = pipeline.solve(pipeline.TrajectoryProblem(path, limits, robot.joint_names, robot,
                                                       start_path_velocity=speeds[0], end_path_velocity=speeds[1]))
    assert moving.check.feasible and moving.solver.converged
    assert moving.trajectory.s_ddot[0] == 0.0 and moving.trajectory.s_ddot[-1] == 0.0
    assert abs(moving.duration / rest.duration - 1.0) <= 1e-3, moving.duration / rest.duration


ADVICE_COST = LpCost(per_lp=0.01, stages=60)  # a fixed machine: the advice is then deterministic


def grid_family(path: JointPath, limits: Limits, robot=None) -> grids.Family:
    """The grids of ``path`` on TOPP-RA's timing (time_optimal_jerk times them on its pilot's)."""
    run = Run(path, limits, robot, topp.time_optimal(path, limits, None).trajectory, 0.0, 0.0)
    return grids.Family(*run.topp_times(), run.nodes, run.breaks, run.ramps)


@pytest.fixture(scope="module")
def line_family() -> grids.Family:
    return grid_family(JointPath(LINE), Limits.create(2, **KINEMATIC, jerk=50.0))


@pytest.fixture(scope="module")
def planner_families(panda) -> dict[int, grids.Family]:
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    return {k: grid_family(JointPath(polyline(k, panda.position_lower, panda.position_upper, seed=0),
                                     interpolation="blended"), limits, panda) for k in (20, 200)}


def predicted(family: grids.Family, asked: int) -> float:
    """The budget check's prediction (after the pilot) of the grid asked for ``asked`` stages."""
    return ADVICE_COST.solves(*family.sizes(asked))


def assert_advice_is_exact(family: grids.Family, seconds: float, most: int) -> GridAdvice:
    """grid_advice against every count from 1 to ``most``: the fewest stages, the largest count that
    fits (followed, its prediction fits), the run of counts that all fit."""
    advice = grid_advice(ADVICE_COST, seconds, family, most)
    sizes = [family.sizes(n)[0] for n in range(1, most + 1)]
    fits = [predicted(family, n) <= seconds for n in range(1, most + 1)]
    assert advice.least == min(sizes) and sizes[advice.least_asked - 1] == advice.least
    assert all(size >= family.at_least(n) for n, size in enumerate(sizes, start=1))
    if not any(fits):
        assert advice.asked is None and advice.stages is None
        assert advice.least_seconds == predicted(family, advice.least_asked)
        return advice
    assert advice.asked == max(n for n, fit in enumerate(fits, start=1) if fit)
    assert predicted(family, advice.asked) <= seconds  # followed, the check's prediction fits
    assert advice.stages == sizes[advice.asked - 1]
    assert all(fits[advice.lowest - 1:advice.highest])
    assert advice.lowest == 1 or not fits[advice.lowest - 2]
    return advice


def test_the_grid_advice_tries_few_counts_where_no_grid_can_fit(planner_families, monkeypatch):
    """Every grid holds every node (breaks and piece middles), so where they alone are over the
    stages that fit, no count fits and the least is among the smallest counts: at most
    LEAST_TRIES grids are built, whatever ``most`` (the search went on to ~3 x nodes counts: 13.8 s
    on a 2000-waypoint path at gridpoints 20001), and the least found is within 1% of the nodes."""
    from core.jerk.solve import LEAST_TRIES

    family = planner_families[200]
    built = []
    sizes = grids.Family.sizes
    monkeypatch.setattr(grids.Family, "sizes", lambda self, n: built.append(n) or sizes(self, n))
    seconds = ADVICE_COST.solves(family.nodes.size // 2, family.nodes.size // 4)  # the nodes alone are over it
    advice = grid_advice(ADVICE_COST, seconds, family, 20_000)
    assert advice.asked is None and len(built) <= LEAST_TRIES
    others = min(sizes(family, n)[0] for n in (1, 10, 60, 120, 400, 2000))
    assert family.nodes.size - 1 <= advice.least <= 1.01 * others


def test_the_grid_advice_does_not_assume_a_grid_grows_with_the_stages_asked(line_family):
    """The review's D1: on a 2-waypoint line the end refinement dominates (it runs up to the grid's
    spacing, so fewer stages asked give more nodes: 1 -> 70 stages, 20 -> 42, 60 -> 68). The
    fewest is found, and a budget that the grid of 1 stage asked misses has counts that fit (before:
    "at least 70 stages ... fewer gridpoints cannot help", while gridpoints 21 answered on 42)."""
    assert line_family.sizes(1)[0] > line_family.sizes(20)[0] < line_family.sizes(60)[0]
    seconds = predicted(line_family, 50)
    advice = assert_advice_is_exact(line_family, seconds, 120)
    assert advice.least < line_family.sizes(1)[0] and predicted(line_family, 1) > seconds
    assert advice.asked >= 50 and advice.lowest > 1
    refusal = budget_refusal(advice, line_family, 0.1, 0.1 + predicted(line_family, 119), 0.1 + seconds, 126,
                             JointPath(LINE))
    message, details = str(refusal), refusal.details
    assert refusal.field == ("gridpoints",) and details["suggested_gridpoints"] == advice.asked + 1
    assert f"use gridpoints {advice.asked + 1} ({advice.stages} stages" in message
    assert f"every gridpoints from {advice.lowest + 1} to {advice.highest + 1} fits, {advice.lowest} not" in message
    assert details["stages_that_fit"] == advice.stages and details["least_stages"] == advice.least
    # two waypoints: no fewer waypoints; the refinement is most of the grid: no larger jerk limit
    assert "fewer waypoints" not in message and "limits.jerk," not in message and "cannot help" not in message


def test_the_grid_advice_names_grids_coarser_than_the_pilot(line_family):
    """The review's D2: a count under the pilot's 60 stages that fits is advice (before: dropped, and
    the refusal said "fewer gridpoints cannot help" with the least under what fits)."""
    seconds = predicted(line_family, 25)
    advice = assert_advice_is_exact(line_family, seconds, 120)
    assert advice.asked is not None and advice.asked < PILOT_STAGES
    message = str(budget_refusal(advice, line_family, 0.1, 1.0, 0.1 + seconds, 126, JointPath(LINE)))
    assert f"use gridpoints {advice.asked + 1}" in message and "may not be converged" in message


@pytest.mark.parametrize("fit", [80, 150, 250, 400])
def test_a_followed_grid_advice_is_predicted_within_the_budget(planner_families, fit):
    """The review's S1: the advice assumed a coarse grid of half the fine one, while the coarse grid
    keeps every break (0.55-0.65 of it): followed, it was predicted 1.05-1.08 x the time allowed. It
    now searches with the check's own prediction, every count it names fits."""
    family = planner_families[20]
    seconds = ADVICE_COST.seconds(fit, FINE_LPS) + ADVICE_COST.seconds(fit, COARSE_LPS) * 0.5**LP_GROWTH
    advice = assert_advice_is_exact(family, seconds, 500)
    assert advice.asked is not None
    message = str(budget_refusal(advice, family, 0.5, 20.0, 0.5 + seconds, 400, JointPath(LINE)))
    fitting = (f"<= {advice.highest + 1}" if advice.lowest == 1
               else f"from {advice.lowest + 1} to {advice.highest + 1}")  # (fit 80: counts 1-3 refine more)
    assert f"use gridpoints {advice.asked + 1}" in message and f"every gridpoints {fitting} fits" in message


def test_where_no_grid_fits_the_refusal_says_why_and_names_no_gridpoints(planner_families):
    """200 waypoints: every break and piece middle is a node (~490 stages at the least); a budget
    for ~300 has no grid, and the refusal says so with the least grid's size and prediction."""
    family = planner_families[200]
    advice = assert_advice_is_exact(family, predicted(family, 1) * 0.6, 1000)
    assert advice.asked is None and advice.least > 400
    path = JointPath(np.zeros((200, 2)) + np.arange(200)[:, None])  # more than two waypoints
    refusal = budget_refusal(advice, family, 1.0, 30.0, 8.0, 900, path)
    message, details = str(refusal), refusal.details
    assert details["suggested_gridpoints"] is None and details["stages_that_fit"] is None
    assert details["least_stages"] == advice.least and "gridpoints <=" not in message
    assert "no gridpoints fits" in message
    assert f"the smallest grid found has {advice.least} stages" in message
    assert f"{family.nodes.size} of its nodes are the path's breaks and piece middles" in message
    for remedy in ("fewer waypoints", "a larger limits.jerk", "no limits.jerk", "TOPP_SOLVE_TIMEOUT_S"):
        assert remedy in message


def test_a_budget_refusal_on_200_waypoints_gives_advice_that_can_be_followed(panda):
    """End to end, with a budget of 1.5 s (predicted ~7 s; the service's 0.8 x 10 s fits this path
    since the LPs hold only their active rows): a 422 at gridpoints whose advice is the
    prediction's (the tests above check it deterministically)."""
    path = JointPath(polyline(200, panda.position_lower, panda.position_upper, seed=0), interpolation="blended")
    limits = Limits.for_robot(panda, panda.dof, panda.joint_names, acceleration=3.0, jerk=50.0)
    with pytest.raises(BudgetExceeded) as err:
        time_optimal_jerk(path, limits, panda, budget_s=1.5)
    message, details = str(err.value), err.value.details
    assert err.value.field == ("gridpoints",) and details["budget"] == "time"
    for advice in ("fewer waypoints", "no limits.jerk", "TOPP_SOLVE_TIMEOUT_S"):
        assert advice in message
    if "predicted_s" not in details:  # out of time in the pilot's LPs (a slow machine): no prediction
        return
    if details["suggested_gridpoints"] is None:
        assert "no gridpoints fits" in message and f"has {details['least_stages']} stages" in message
    else:
        assert f"use gridpoints {details['suggested_gridpoints']} ({details['stages_that_fit']} stages" in message


@pytest.mark.parametrize("end", ["start", "end"])
def test_a_moving_end_faster_than_zero_path_acceleration_allows_is_infeasible_at_its_field(end):
    """With limits.jerk a moving end has path acceleration 0, where the joint accelerations are
    q'' s_dot^2: above sqrt(A / |q''_j|) (0.5506 at this curved path's start, 0.4082 at its end,
    below TOPP-RA's admissible 0.5844 at the start, whose path acceleration is free) no motion
    exists. The refusal is Infeasible at that end's field, naming the acceleration limit and the
    exact bound (before: a solver-failed from the first LP, worded as a jerk problem); just under
    the bound the answer is feasible at zero path acceleration (before 89d7b02, 0.58 answered with a
    step to s_ddot = 0.40 at t = 0)."""
    path = JointPath(np.array([[0.0, 0.0], [0.2, 0.4], [0.0, 0.8], [-0.5, 0.3]]))
    limits = Limits.create(2, velocity=2.0, acceleration=1.0, jerk=20.0)
    s = path.interval[0] if end == "start" else path.interval[1]
    bound = float(np.sqrt(1.0 / np.abs(path(np.array([s]), 2)[0]).max()))
    name = f"{end}_path_velocity"

    def problem(speed):
        return pipeline.TrajectoryProblem(path, limits, ("j0", "j1"), **{name: speed})

    with pytest.raises(Infeasible) as err:
        pipeline.solve(problem(1.001 * bound))
    assert err.value.field == (name,) and f"lower {name}" in str(err.value)
    details = err.value.details
    assert details["limit"] == "acceleration" and details["bound"] == pytest.approx(bound, rel=1e-12)
    answered = pipeline.solve(problem(0.999 * bound))
    index = 0 if end == "start" else -1
    assert answered.check.feasible and answered.trajectory.s_ddot[index] == 0.0


# A random UR10 planner walk (random_requests.py, seed 71, its first 16 waypoints), blended at the
# default tolerance: its tight blends between long lines are where the first LP stopped.
UR10_WALK = np.array([
    [0.3428, -0.7104, 0.0432, 0.174, 0.7078, 0.9595], [0.6617, -0.6544, 0.1229, 0.3279, 1.1758, 0.8837],
    [0.4976, -0.6543, 0.0274, 0.0319, 0.9994, 1.3164], [1.2468, -1.0376, 0.3146, -0.1318, 1.1498, 1.3428],
    [1.1648, -0.6621, 0.2078, -0.3798, 1.1407, 1.0782], [1.0732, -0.9808, 0.2412, -0.224, 0.855, 0.975],
    [1.3425, -0.8901, 0.281, 0.0326, 0.9437, 1.1607], [1.0349, -1.0279, 0.4504, -0.2832, 1.6177, 0.7637],
    [1.9879, -1.3312, 0.8969, 0.5232, 1.4089, 0.8432], [1.9354, -1.1948, 0.5221, 0.7523, 1.3591, 0.4],
    [1.8357, -1.1497, 0.3548, 0.692, 1.7266, -0.1118], [1.8179, -1.654, 0.5488, 0.4575, 1.9121, 0.0039],
    [1.8831, -1.8209, 0.5807, 0.2932, 1.8333, -0.3539], [1.9528, -1.9396, 0.6643, -0.1516, 2.0489, -0.3746],
    [1.6145, -2.407, 0.5996, -0.0352, 1.8263, -0.2295], [1.4904, -2.3151, 0.7584, 0.2564, 2.0278, -0.2421],
])


def test_a_first_lp_that_stops_inside_the_path_is_not_the_start():
    """On this walk at 20 rad/s^3 the first LP (sum x / bound) gives up nodes in the middle of long
    lines (large bounds, small weights) and stops there; the LP weighing every node alike does not,
    and is the faster start. From the stopping start the sequential LP ended at 72.7 s, not converged,
    failing its dense check; from the faster one: 13.64 s, converged, feasible."""
    robot = robots.load_builtin("ur10")
    limits = Limits.for_robot(robot, 6, robot.joint_names, acceleration=11.726, jerk=20.0, torque=None)
    path = JointPath(UR10_WALK, interpolation="blended")
    topp_time = topp.time_optimal(path, dataclasses.replace(limits, jerk=None)).trajectory
    run = Run(path, limits, None, topp_time, 0.0, 0.0, None)
    pilot = run.model(grids.timed_grid(*run.topp_times(), PILOT_STAGES, run.nodes, run.ramps))
    bound = np.minimum(run.topp_bound(pilot), JERK_SCALE * np.minimum(pilot.jerk_speed_bound(),
                                                                      pilot.ramp_speed_bound()))
    weighted = scp.start(pilot, bound, initial_margins(pilot.N))
    even = scp.start(pilot, bound, initial_margins(pilot.N), even=True)
    assert np.any(pilot.node_x(weighted)[1:-1] <= 0.0) and np.all(pilot.node_x(even)[1:-1] > 0.0)
    assert pilot.duration(even) < pilot.duration(weighted)

    result = time_optimal_jerk(path, limits, joint_names=robot.joint_names)
    assert result.converged and result.check.feasible
    assert result.minimum_time < result.trajectory.duration < 3.0 * result.minimum_time
