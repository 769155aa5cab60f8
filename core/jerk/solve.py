"""``time_optimal_jerk``: the jerk-limited minimum time along a path, its grids, rounds and estimate.

1. TOPP-RA (``core.topp.time_optimal``, no jerk limits) gives an upper bound on x = r_dot^2 that
   every jerk-feasible motion is below, and a first timing.
2. A pilot grid of ``PILOT_STAGES`` stages equally spaced in TOPP-RA's time (core.jerk.grid) is
   solved by sequential LP (core.jerk.scp) from the jerk-free LP under that bound (capped at
   ``JERK_SCALE`` x the jerk's own speed bound), ``PILOT_ITERATIONS`` LPs at most.
3. The fine grid: equally spaced in the pilot's time, ``stages`` stages (default: ``STAGES_PER_PIECE``
   per path piece, within [``MIN_STAGES``, ``MAX_STAGES``]), every break and the middle of every
   piece a node; and its coarse half (every other node, the breaks kept). The coarse grid is
   solved first, from the pilot's solution, and the fine grid from the coarse solution (``carried``:
   its motion's state at the fine nodes, so each coarse stage's halves keep its jerk): grid
   sequencing. On 200-waypoint paths the fine grid took 19-40 LPs from the pilot (whose solution
   is 15% slower: its 60 timed stages are few among the path's nodes), 4-20 from the coarse
   solution, which takes 16-28 LPs at about half their cost (12 requests, seeds 0-3, jerk 5, 50,
   500); on one, from the pilot it stalled 0.7% slower. Out of time in the fine solve (which
   keeps a round's time), or with a fine answer that has a stage it cannot time
   (``Model.unreachable``), the coarse grid's answer stands, not converged. When the estimate (5.)
   exceeds ``REFINE_AT`` x ``CONVERGED`` and the budget allows (``REFINE_LPS`` and a round's LPs,
   priced from the fine solve's own), the fine grid doubles, equally spaced in the fine
   solution's time, where that grid has at most ``MAX_REFINED_STAGES``, solved from it; the
   estimate then reads those two with the pair before (``refined_excess``); and so on while it
   exceeds ``CONVERGED``, at most
   ``REFINEMENTS`` times (cubic splines through 30-100 dense waypoints: 1.7-4.7e-2 after one
   doubling, 14 of 38 fuzzed requests not converged, 0.3-1.1% slower than after two). A
   refinement that runs out of time, fails or does not converge is dropped, and so is one whose
   dense check needs a round that does not fit: the last grid's answer stands.
4. The fine solution becomes a ``StageJerkTrajectory`` (every stage from its node's s, s_dot,
   s_ddot with the model's constant path jerk (a_i+1 - a_i) / h_i, at the model's node times) and
   is checked densely (``core.verify``). Where only kinematic limits are exceeded, by at most
   ``MAX_SLOWING`` in time, the motion is slowed uniformly to meet them (``slowing_factor``; rest
   to rest only) when that passes the check. Else, where a limit is exceeded, that quantity's
   margins in the stages where it is exceeded (and their neighbours) are tightened by the excess
   (in every stage when the last tightening did not reduce it) and the fine grid solved again
   from its last solution (at most ``MAX_ROUNDS``; the last one's result may still be slowed).
   (A quintic Hermite through the nodes was tried: on stages of a few microseconds, at tiny
   pieces of a blended path, its jerk is the rounding of the node positions over h^3, 3x the
   limit on a 200-waypoint path.)
5. ``estimated_excess``: with T_c, T_f the model durations of the coarse and fine solves and
   ``ORDER`` p the convergence order, the Richardson estimate |T_c - T_f| / ((N_f / N_c)^p - 1) / T_f
   of the fine solve's excess over the model's optimum (after a refinement, ``refined_excess`` of
   the last three grids), plus what the rounds' margins or a slowing
   cost (T_final / T_f - 1). The order is not asymptotic on these grids: on a 20-waypoint blended
   Panda path at jerk 50 the fine grids asked for 120, 240, 480, 960 stages (151, 270, 504, 995
   nodes) give 1.12924, 1.12595, 1.12458, 1.12326 s, drops falling 2.4x then not at all (orders
   ~1.3, then ~0); on a 200-waypoint path (seed 1, jerk 50) 1341, 2234, 4204 nodes give 13.3227,
   13.2557, 13.1987 s, an order near 0.7. 1.0 is used: with 1.5 (an earlier measurement, 1.8) the
   default grid's estimate on the 20-waypoint path was 4.7e-3 for an excess of at least 5.3e-3
   (against the 995-node answer); with 1.0 it is 7.9e-3. It is an estimate, not a bound.
   ``converged`` when it is at most ``CONVERGED`` (1e-2) and the solves it reads (fine and
   coarse, after a refinement the last three grids') converged (core.jerk.scp).

Units: r the chord length along the path (core.topp's unit), s the path's own parameter, t in s.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .. import verify
from ..budget import Deadline
from ..errors import BudgetExceeded, Infeasible, InvalidInput, OutOfTime, SolverFailed
from ..limits import Limits
from ..paths import JointPath, chord_length_knots
from ..topp import time_optimal
from ..trajectory import PathTrajectory, StageJerkTrajectory
from . import grid as grids
from . import scp
from .model import Model

logger = logging.getLogger(__package__)

METHOD = "scp-lp-path-parameter-constant-jerk"  # solver.method in the answer
PILOT_STAGES = 60
TIMED_READINGS = 8 * PILOT_STAGES + 1  # of TOPP-RA's timing, for the pilot's grid (Run.topp_times)
PILOT_ITERATIONS = 12  # the pilot only times the fine grid
PILOT_TOLERANCE = 1e-3  # of T, the pilot's (it only times the fine grid)
ROUND_ITERATIONS = 12  # a round starts from the last solution, with tighter margins
STAGES_PER_PIECE = 3
BLEND_STAGES = 8  # stages of a blend kept short by the tolerance, in every grid but a coarse one (blend_nodes)
# The rounds check CHECK_DENSITY x as densely as core.verify: the joint jerk's peaks inside a stage
# (a polynomial of high degree in t) fall between the check's samples, and the answer must pass
# that check whatever the peaks' phase (0.14% over at 4x density on a blended Panda path).
CHECK_DENSITY = 3
MIN_STAGES, MAX_STAGES = 120, 1200
# The most stages a refined grid has: a 200-waypoint path's second doubling (2513-2547 measured, the
# breaks and piece middles added to 2 x 1200) fits; a 300-400-waypoint one's (2680+) not: on a
# 400-waypoint cubic path its LPs outran the budget's prediction and the request was a 504.
MAX_REFINED_STAGES = 2600
MAX_ROUNDS = 6
REFINEMENTS = 3  # times the fine grid may double while the estimate is over REFINE_AT x CONVERGED
REFINE_AT = 0.8  # x CONVERGED: the model estimate the first refinement needs (the rounds add their cost)
REFINE_AGAIN_AT = 1.0  # x CONVERGED: a later one's (each costs about twice the last)
ORDER = 1.0  # of T(N) - T*: measured ~0-1.3 and ~0.7, not asymptotic (see the module docstring)
TAIL_RATIO = 0.75  # the largest ratio of successive drops refined_excess sums as a geometric series
CONVERGED = 1e-2
MAX_STAGE_SHARE = 0.05  # of the duration: a converged answer has no stage longer (fine grids have 120+)
MARGINS = {"velocity": 1.0, "acceleration": 1.0, "jerk": 1.0, "torque": 1.0}
WARM_DELTA = 0.1  # the first trust region of the fine solve and the refinement (from the last grid's motion)
ROUND_DELTA = 0.05  # a round's first trust region: its start is the last solution, a little too fast
JERK_SCALE = 2.0  # the pilot's first bound: at most this times Model.jerk_speed_bound
# The time budget: the pilot's LPs, timed on this machine, scale to the rest as stages^LP_GROWTH:
# COARSE_LPS on the coarse grid and FINE_LPS on the fine one (its solve and the dense check's rounds).
# Predicted over the budget after the pilot: BudgetExceeded. These are typical counts, not bounds:
# measured on blended Panda paths of 20, 60, 200 waypoints (seeds 0-3, jerk 5, 50, 500; 36
# requests), LP time grew as stages^0.87 (1.0 is used: the larger grids' share, and a margin), the
# coarse grid took 3-29 LPs, the fine one 3-20 and its rounds 0-24 (at 200 waypoints 16-28 and
# 9-29 with the rounds). With 25 + 25 the prediction was 0.74-2.48 x the time taken without the
# optional refinement (median 1.17; 0.74-1.39 x at 200 waypoints); 30 + 30 were 1.0-1.65 x there,
# refusing requests that took half the budget (1.27-8 x with the slower LPs before devex pricing
# and the LP matrix built once). A solve slower than predicted ends at the deadline: the coarse
# answer (the fine solve keeps a round's time) or a 504 (core.errors.OutOfTime).
LP_GROWTH = 1.0
COARSE_LPS = 25
FINE_LPS = 25
REFINE_LPS = 12  # a refinement's, from the fine solution (4-12 measured on 200-waypoint paths)
# What a dense check's excess in the kinematic limits alone may be taken off by slowing the whole
# motion (relative time) instead of a round of tightened margins (~10% of a solve): a round's time
# is ~0.005% longer than the fine solve's, a slowing by k - 1 costs k - 1.
MAX_SLOWING = 1e-3


def blend_nodes(path: JointPath) -> np.ndarray:
    """Path positions s that split each blend that ``path_tolerance`` keeps shorter than half its
    shorter segment into BLEND_STAGES equal stages (none for another path). Such a blend, at a sharp
    turn between long segments, has q''' ~ 1 / d^2 and slows a jerk-limited motion far more than
    TOPP-RA's timing, which spaces the grids, says, while the grids' other nodes (the pieces' ends
    and middles) are few there. With its ends and middle only, a pick-and-return Panda path (a
    reversal blended within 0.01 rad, 50 rad/s^3) answered 2.81 s, unconverged (excess 0.94), and
    stopping at the waypoint 1.37 s (Ruckig). A blend at half a segment (dense planner waypoints) has
    its neighbours' nodes around it."""
    tight = np.flatnonzero(path.tolerance_bound)
    frac = 2.0 * np.arange(1, BLEND_STAGES) / BLEND_STAGES - 1.0  # in (-1, 1) of the blend's half-width
    # not its middle: that is the piece's middle, a node already, and the two differ by an ulp (a
    # stage of 2e-15 whose node times do not increase: a 500 that a reviewer found)
    frac = frac[frac != 0.0]
    return (path.knots[tight, None] + path.blend_extent[tight, None] * frac).ravel()


def initial_margins(stages: int) -> dict[str, np.ndarray]:
    """``MARGINS`` per quantity for each of ``stages`` stages (the rounds tighten them per stage)."""
    return {q: np.full(stages, v) for q, v in MARGINS.items()}


class FineAnswer(NamedTuple):
    """The last grid's solve (the fine grid's, or a refinement's), kept while a refinement of it
    stands in for it: its model, its result, the solves its estimate compares, that estimate, and
    the measured cost of its LPs. One grid deep: a refinement that stands replaces it with its
    own grid's, and the time kept for that grid's round (``kept``) is what makes it usable."""

    model: Model
    result: scp.ScpResult
    solved: list
    excess: float
    round_cost: LpCost


@dataclass
class JerkResult:
    """The trajectory and how it was found: TOPP-RA's minimum time (s), the (grid points, duration)
    of every solve run to its end (pilot, coarse, fine, the refinements, rounds; a dropped fine
    solve or refinement too, the rounds then on the last grid that stood; a slowing adds none), the
    estimate and its verdict, LP time (s)."""

    trajectory: StageJerkTrajectory
    minimum_time: float
    topp: PathTrajectory | None  # None: run by run (core.jerk.runs), no TOPP-RA solution of the whole path
    estimated_excess: float
    converged: bool
    iterations: list[tuple[int, float]] = field(default_factory=list)
    lp_iterations: int = 0
    lp_seconds: float = 0.0
    check: verify.Check | None = None

    @property
    def grid_size(self) -> int:
        return self.trajectory.t.size


class Run:
    """One path's problem in r units: limits, boundary speeds, TOPP-RA's solution, and the solves."""

    def __init__(self, path: JointPath, limits: Limits, robot, topp: PathTrajectory, sd_start: float, sd_end: float,
                 deadline: Deadline | None = None):
        self.path, self.limits, self.robot, self.topp = path, limits, robot, topp
        self.deadline = deadline  # every LP's time limit is what is left of it (core.jerk.scp)
        self.R = float(chord_length_knots(path.waypoints)[-1])  # r's unit, as core.topp's
        self.scale, self.s0 = self.R / path.length, path.interval[0]
        self.x_start, self.x_end = (sd_start * self.scale) ** 2, (sd_end * self.scale) ** 2
        self.breaks = (path.breaks - self.s0) * self.scale
        self.breaks[0], self.breaks[-1] = 0.0, self.R
        # nodes every grid has: the breaks, and the middle of every piece (a blend's q'' peaks
        # there, and one stage over a whole blend reads its motion too coarsely), and more in a blend
        # the tolerance keeps short against its segments (blend_nodes)
        self.nodes = np.union1d(self.breaks, 0.5 * (self.breaks[:-1] + self.breaks[1:]))
        self.nodes = np.union1d(self.nodes, (blend_nodes(path) - self.s0) * self.scale)
        ends = ((0.0, self.x_start), (self.R, self.x_end))
        self.ramps = tuple(grids.ramp_length(path(self.s0 + r / self.scale, 1) / self.scale, limits.acceleration,
                                             limits.jerk, float(np.sqrt(x))) for r, x in ends)
        self.solves: list[tuple[int, float]] = []
        self.lp_seconds = 0.0
        self.lp_iterations = 0

    def model(self, r: np.ndarray) -> Model:
        return Model(self.path, self.limits, self.robot, r, self.x_start, self.x_end)

    def topp_bound(self, m: Model) -> np.ndarray:
        """TOPP-RA's x at the evaluation points (N, F) (exact: its timing's x(s))."""
        return self.topp.timing.x_at(m.s_of(m.point_r().ravel())).reshape(m.N, -1) * self.scale**2

    def topp_times(self) -> tuple[np.ndarray, np.ndarray]:
        """TOPP-RA's path positions (r) and times at its nodes and, where it has fewer than
        TIMED_READINGS, at that many equal times read from its timing: lines between the three
        stages a run of a closed-form answer misplace a timed grid's nodes. (A grid answer's nodes
        are used as they are: read there too, the bench's 200-waypoint cubic pilot moved and its
        refinement no longer fitted the budget.)"""
        tm = self.topp.timing
        if tm.t.size >= TIMED_READINGS:
            return (tm.s - self.s0) * self.scale, tm.t
        t = np.union1d(tm.t, np.linspace(0.0, tm.duration, TIMED_READINGS))
        return (tm.at_time(t)[0] - self.s0) * self.scale, t

    def carried(self, old: Model, z: np.ndarray, new: Model) -> np.ndarray:
        """Another grid's solution z on ``old`` as a z on ``new``: the state (x, path acceleration)
        of ``old``'s motion (``trajectory``) where it reaches ``new``'s nodes. Where ``new`` splits
        ``old``'s stages (the fine grid of its coarse subset) the halves of a stage keep its constant
        jerk, so the stage relations hold from the start; linear interpolation of x and a broke them
        near a slow end by more than the first trust region allows (an infeasible first LP)."""
        traj = self.trajectory(old, z)
        v, a, j = (q * self.scale for q in (traj.s_dot, traj.s_ddot, traj.s_dddot))  # r units
        i = np.clip(np.searchsorted(old.r, new.r, side="right") - 1, 0, old.N - 1)
        # the time into stage i at which it has covered d, by bisection in r (nodes near a slow end are
        # closer to it than node_s's snapping to a break: the trajectory's own time_at reads them as the end)
        d, lo, hi = new.r - old.r[i], np.zeros(new.r.size), np.diff(traj.t)[i]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = mid * (v[i] + mid * (a[i] / 2 + mid * j[i] / 6)) < d
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        tau = 0.5 * (lo + hi)
        x, acc = (v[i] + tau * (a[i] + 0.5 * j[i] * tau)) ** 2, a[i] + j[i] * tau
        k = np.clip(np.searchsorted(old.r, new.r), 0, old.N)
        on = old.r[k] == new.r  # an old node: its own state (near a rest end the bisection's time is rough)
        x[on], acc[on] = old.node_x(z)[k[on]], old.node_a(z)[k[on]]
        return np.concatenate([x, acc])

    def solve(self, m: Model, z0: np.ndarray, margins=None, iterations=scp.MAX_ITERATIONS, delta=scp.DELTA0,
              tolerance=scp.TOLERANCE, reserve: float = 0.0, move_limits: bool = True):
        """scp.solve on ``m`` within the run's deadline less ``reserve`` seconds (kept for later steps)."""
        margins = margins or initial_margins(m.N)
        deadline = self.deadline.before(reserve) if self.deadline is not None else None
        out = scp.solve(m, z0, margins, iterations, delta, tolerance, deadline=deadline, move_limits=move_limits)
        self.solves.append((m.N + 1, out.duration))
        self.lp_seconds += out.lp_seconds
        self.lp_iterations += out.lps
        logger.debug("jerk: %d stages, %d LPs, converged %s, durations %s", m.N, out.lps, out.converged,
                     out.durations)
        return out

    def trajectory(self, m: Model, z: np.ndarray) -> StageJerkTrajectory:
        x, a = m.node_x(z), m.node_a(z)
        v = np.sqrt(np.maximum(x, 0.0))
        # Each stage lasts the h at which its cubic from (v_i, a_i) with jerk (a_i+1 - a_i) / h ends
        # on the next node, d = v_i h + A h^2, A = (2 a_i + a_i+1) / 6: the root nearest the model's
        # h (d = h vbar - h^2 (a_i+1 - a_i) / 12; decelerating to rest, the other root is the wrong
        # one). So position and acceleration join exactly, and the speed as well as the model's
        # relations hold (a step of s at a slow stage is a step the dense check refuses).
        h_model = m.stage_times(z)
        A = (2 * a[:-1] + a[1:]) / 6.0
        disc = v[:-1] ** 2 + 4 * A * m.d
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            h1 = 2 * m.d / (v[:-1] + root)  # the smaller root, stable form
            h2 = np.where(A < 0, (-v[:-1] - root) / (2 * A), np.inf)  # the larger one (A < 0 only)
        h = np.where(np.abs(h2 - h_model) < np.abs(h1 - h_model), h2, h1)
        h = np.where((disc >= 0) & np.isfinite(h) & (h > 0), h, h_model)
        t = np.concatenate(([0.0], np.cumsum(h)))
        return StageJerkTrajectory(self.path, t, self.node_s(m.r), v / self.scale, a / self.scale,
                                   np.diff(a) / h / self.scale)

    def node_s(self, r: np.ndarray) -> np.ndarray:
        """The nodes' path positions s (N+1,), those on a break exactly the break (r -> s rounds
        by an ulp, and a node an ulp before a break would read the next piece's third derivative
        with the previous stage's path jerk at that instant)."""
        s = self.s0 + np.asarray(r, float) / self.scale
        b = self.path.breaks
        k = np.clip(np.searchsorted(b, s), 1, b.size - 1)
        near = np.where(np.abs(b[k] - s) < np.abs(b[k - 1] - s), k, k - 1)
        on = np.abs(b[near] - s) <= 1e-9 * (1.0 + np.abs(b[near]))
        s[on] = b[near[on]]
        return s


def time_optimal_jerk(
    path: JointPath,
    limits: Limits,
    robot=None,
    *,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    stages: int | None = None,
    joint_names: tuple[str, ...] | None = None,
    budget_s: float | None = None,
    max_gridpoints: int | None = None,
    refuse_predicted: bool = True,
) -> JerkResult:
    """The jerk-limited minimum-time trajectory along ``path`` (see the module docstring).

    ``stages``: the fine grid's stage count (default from the path). Raises ``InvalidInput`` for a
    path with corners (``time_optimal_jerk_runs`` solves those) or without ``limits.jerk``, and core.topp's
    errors where even the jerk-free problem has no solution. ``budget_s``: wall seconds the call
    may take (None: unbounded); ``BudgetExceeded`` (at ``gridpoints``, with the predicted time and
    the stages that fit, never over ``max_gridpoints``, the caller's cap) when the pilot's LPs
    predict more; ``OutOfTime`` when an LP of the pilot, the coarse solve or a round runs out of
    it (every LP gets what is left), or the dense check's rounds would not fit. Without
    ``refuse_predicted`` the pilot's prediction refuses nothing (the deadline alone stops it). Out of time in
    the fine solve (which keeps a round's time), or with a fine answer that has a stage it cannot
    time (``Model.unreachable``), the coarse grid's answer stands, its estimate NaN, not
    converged; a refinement is left out when it would not fit, and dropped, the last grid's answer
    standing, when it runs out (keeping a round's time), fails or does not converge, or when a
    round on its grid would not fit. A moving end faster than path acceleration 0 allows is
    ``Infeasible`` (``check_moving_ends``)."""
    started = time.perf_counter()
    if limits.jerk is None:
        raise InvalidInput("the jerk-limited minimum time needs limits.jerk", field=("limits", "jerk"))
    if path.corners.size:
        raise InvalidInput("core.jerk solves paths without corners", field=("waypoints",))
    topp = time_optimal(
        path, limits, robot if limits.torque is not None else None, start_path_velocity=start_path_velocity,
        end_path_velocity=end_path_velocity, joint_names=joint_names,
    ).trajectory
    check_moving_ends(path, limits, robot, start_path_velocity, end_path_velocity, joint_names)
    deadline = None if budget_s is None else Deadline.after(budget_s, started)
    run = Run(path, limits, robot, topp, start_path_velocity, end_path_velocity, deadline)
    pieces = path.breaks.size - 1
    N = int(np.clip(STAGES_PER_PIECE * pieces, MIN_STAGES, MAX_STAGES)) if stages is None else int(stages)

    r_ref, t_ref = run.topp_times()
    pilot = run.model(grids.timed_grid(r_ref, t_ref, PILOT_STAGES, run.nodes, run.ramps))
    bound = run.topp_bound(pilot)
    bound = np.minimum(bound, JERK_SCALE * np.minimum(pilot.jerk_speed_bound(), pilot.ramp_speed_bound()))
    # at the ends the fixed boundary speeds: TOPP-RA's timing reads an end speed of 1e-9 back a rounding
    # below (x = 9.9993e-19 on a blended Panda path), and a bound under the fixed end x is an infeasible LP
    bound[0, 0], bound[-1, -1] = run.x_start, run.x_end
    t0 = time.perf_counter()
    z0, first_lps = _first_iterate(run, pilot, bound, deadline, start_path_velocity, end_path_velocity)
    run.lp_seconds += time.perf_counter() - t0
    run.lp_iterations += first_lps
    # The pilot keeps one trust region for every point (scp's move limits): with them, on the bench's
    # 200-waypoint blended path at 50 rad/s^3 with gridpoints 2399, the coarse and fine solves on the grids
    # it timed ended in infeasible LPs and the answer was 17.37 s (13.34 s without; its own answer moved
    # from 15.30 to 15.11 s, and every grid with it)
    sol = run.solve(pilot, z0, iterations=PILOT_ITERATIONS, tolerance=PILOT_TOLERANCE, move_limits=False)
    per_lp = LpCost(run.lp_seconds / max(run.lp_iterations, 1), pilot.N)
    t_pilot = pilot.node_times(sol.z)
    family = grids.Family(pilot.r, t_pilot, run.nodes, run.breaks, run.ramps)  # the grids on the pilot's timing
    fine_r = family.fine(N)
    fine = run.model(fine_r)
    coarse = run.model(family.coarse(fine_r))
    if budget_s is not None and refuse_predicted:  # priced on the grids solved: N stages plus the breaks, middles
        # and end refinement
        spent = time.perf_counter() - started
        predicted = spent + per_lp.solves(fine.N, coarse.N)
        if predicted > budget_s:
            most = max(N - 1, MIN_STAGES)  # counts asked: the advice is gridpoints = count + 1
            if max_gridpoints is not None:  # (a default grid can be finer than a lowered cap allows a caller)
                most = min(most, max_gridpoints - 1)
            advice = grid_advice(per_lp, ADVICE_SHARE * (budget_s - spent), family, most)
            raise budget_refusal(advice, family, spent, predicted, budget_s, fine.N, path)

    sol_c = run.solve(coarse, run.carried(pilot, sol.z, coarse))
    try:  # keeping a round's time: out of time on the fine grid, the coarse grid's answer stands, not converged
        sol_f = run.solve(fine, run.carried(coarse, sol_c.z, fine), delta=WARM_DELTA,
                          reserve=per_lp.seconds(fine.N, ROUND_ITERATIONS))
    except OutOfTime:
        sol_f = None
    untimed = fine.unreachable(sol_f.z) if sol_f is not None else 0
    if untimed and not coarse.unreachable(sol_c.z):
        # likewise where a stage of the fine answer cannot be timed: its trajectory's position would
        # step there, which no round of margins mends (Model.unreachable)
        logger.warning("jerk: the fine grid's answer on %d stages has %d stages it cannot time; the coarse "
                       "grid's answer stands", fine.N, untimed)
        sol_f = None
    fell_back = sol_f is None
    if fell_back:
        fine, sol_f, solved, model_excess = coarse, sol_c, [sol_c], float("nan")
    else:
        solved = [sol_f, sol_c]
        model_excess = richardson_excess(sol_c.duration, sol_f.duration, fine.N / coarse.N)
    # the refinement and the rounds are priced on the LPs of the answer's grid as measured: scaled from
    # the pilot's (~680 stages on 200 waypoints) the LPs of a ~2250-stage grid were 0.6-0.7x what they
    # took, and a refined grid's round ran out of the budget (a 504 where the fine grid's answer stood)
    round_cost = LpCost.measured(sol_f, fine.N) or per_lp
    fallback = None  # the last grid's solve while a refinement stands in for it (its rounds may not fit)
    kept = 0.0  # seconds a refined grid's solves leave for the last grid's round, should it be given back
    for doubling in range(REFINEMENTS if stages is None and not fell_back else 0):  # twice the stages, if they fit
        # a later doubling (about twice the last one's cost) only where the model estimate is over
        # CONVERGED: a third on a 30-waypoint cubic path at 8.3e-3 took 4 s and was dropped
        if not model_excess > (REFINE_AT if doubling == 0 else REFINE_AGAIN_AT) * CONVERGED:
            logger.debug("jerk: estimate %.2g, no refinement to do", model_excess)
            break
        N = 2 * N
        finer_r = grids.timed_grid(fine.r, fine.node_times(sol_f.z), N, run.nodes, run.ramps)
        # priced on the grid itself (its breaks, piece middles and ends make it 0.74-0.94 of 2 x fine.N):
        # its LPs and a round's, and a round on the last grid, whose answer, given back, may need one
        # (a 504 on the benchmark's 200-waypoint path when the refinement had taken that time)
        fine_round = round_cost.seconds(fine.N, ROUND_ITERATIONS)
        cost = round_cost.seconds(finer_r.size - 1, REFINE_LPS + ROUND_ITERATIONS) + fine_round
        over = budget_s is not None and time.perf_counter() - started + cost > budget_s
        if finer_r.size - 1 > MAX_REFINED_STAGES or over:
            logger.debug("jerk: no refinement to %d stages (%s)", finer_r.size - 1,
                         f"{cost:.2f} s predicted, {budget_s - (time.perf_counter() - started):.2f} s left" if over
                         else f"over {MAX_REFINED_STAGES}")
            break
        finer = run.model(finer_r)
        logger.debug("jerk: refining to %d stages (%.2f s predicted)", finer.N, cost)
        z0 = run.carried(fine, sol_f.z, finer)
        try:
            sol_n = run.solve(finer, z0, delta=WARM_DELTA,
                              reserve=round_cost.seconds(finer.N, ROUND_ITERATIONS) + fine_round)
        except OutOfTime:  # optional: the last grid's answer stands
            logger.debug("jerk: the refinement on %d stages ran out of time", finer.N)
            break
        except SolverFailed as exc:  # likewise, but worth an operator's look (a model's defect shows so)
            logger.warning("jerk: the refinement on %d stages failed, the %d-stage grid's answer stands: %s",
                           finer.N, fine.N, exc)
            break
        if not sol_n.converged:  # (the sequential LP can stall on grids this fine): likewise
            logger.debug("jerk: the refinement on %d stages did not converge", finer.N)
            break
        fallback = FineAnswer(fine, sol_f, solved, model_excess, round_cost)
        # the estimate from this pair (the last fine grid is the coarse one, about half the stages),
        # read with the pair before it
        model_excess = refined_excess(solved[1].duration, sol_f.duration, sol_n.duration, finer.N / fine.N)
        fine, sol_f, solved = finer, sol_n, [sol_n, sol_f, solved[1]]  # the three the estimate read
        round_cost, kept = LpCost.measured(sol_n, finer.N) or round_cost, fine_round

    check_robot = robot if limits.torque is not None else None

    def dense_check(trajectory: StageJerkTrajectory) -> verify.Check:
        return verify.check(trajectory, limits, check_robot, per_piece=CHECK_DENSITY * verify.PER_PIECE)

    def checked(m: Model, z: np.ndarray) -> tuple[StageJerkTrajectory, verify.Check]:
        trajectory = run.trajectory(m, z)
        return trajectory, dense_check(trajectory)

    margins, z, last = initial_margins(fine.N), sol_f.z, {}
    traj, report = checked(fine, z)
    for done in range(MAX_ROUNDS + 1):  # (after the last round only a slowing)
        logger.debug("jerk: dense check %s", report.max_ratio)
        if report.feasible:
            break
        k = slowing_factor(report) if run.x_start == run.x_end == 0.0 else None  # (a moving end's speed is asked)
        if k is not None and k <= 1.0 + MAX_SLOWING:
            slower = traj.slowed(k)
            slow_report = dense_check(slower)
            if slow_report.feasible:
                traj, report = slower, slow_report
                break
        if done == MAX_ROUNDS:
            break
        sol_r = None
        if run.deadline is None or round_cost.seconds(fine.N, ROUND_ITERATIONS) + kept <= run.deadline.remaining():
            tighten(margins, stage_ratios(traj, limits, check_robot), report.tolerance, last)
            try:
                sol_r = run.solve(fine, z, margins, iterations=ROUND_ITERATIONS, delta=ROUND_DELTA, reserve=kept)
            except OutOfTime:
                if fallback is None:
                    raise
        if sol_r is None and fallback is not None:  # no time for the refined grid's round: the last grid's answer
            logger.debug("jerk: no time for a round on %d stages; back to the %d-stage grid's answer", fine.N,
                         fallback.model.N)
            (fine, sol_f, solved, model_excess, round_cost), fallback, kept = fallback, None, 0.0
            margins, z, last = initial_margins(fine.N), sol_f.z, {}
            traj, report = checked(fine, z)
            continue
        if sol_r is None:
            fewer = "fewer waypoints, " if path.waypoints.shape[0] > 2 else ""
            raise run.deadline.exceeded(
                f"the jerk-limited minimum time on {fine.N} stages ran out of its time budget of {budget_s:g} s while "
                f"tightening its margins to pass the dense check ({report.max_ratio}): use {fewer}a larger "
                "limits.jerk, or a larger time budget (TOPP_SOLVE_TIMEOUT_S)",
                field=("gridpoints",), stages=fine.N,
            )
        z = sol_r.z
        traj, report = checked(fine, z)
    excess = model_excess + max(traj.duration / sol_f.duration - 1.0, 0.0)
    # the rounds' and a slowing's cost is in the excess (the duration over the fine solve's), converged or not
    # every solve the estimate read converged (after a refinement, three)
    converged = not fell_back and excess <= CONVERGED and all(s.converged for s in solved)
    # A stage holding much of the motion means the fine grid was spaced on a wrong timing, and its
    # coarse subset cannot tell (a 1e-5 rad line with velocity and jerk limits only: one stage half
    # of the path, 39% over the optimum, the two solves equal to 2e-8).
    converged = converged and float(np.diff(traj.breakpoints()).max()) <= MAX_STAGE_SHARE * traj.duration
    return JerkResult(traj, topp.duration, topp, float(excess), bool(converged), run.solves,
                      run.lp_iterations, run.lp_seconds, report)


def richardson_excess(t_coarse: float, t_fine: float, ratio: float) -> float:
    """The fine solve's relative excess over the model's optimum estimated from two grids' durations
    (``ratio``: the fine grid's stages over the coarse one's) at convergence order ``ORDER``."""
    return abs(t_coarse - t_fine) / (ratio**ORDER - 1) / t_fine


def refined_excess(t_coarse: float, t_mid: float, t_fine: float, ratio: float) -> float:
    """The fine solve's relative excess from three grids' durations, each about ``ratio`` x the
    stages of the one before: where the two drops have one sign (the durations approach from one
    side), the drops still to come summed as a geometric series |last| q / (1 - q), q the ratio of
    the last drop to the one before, at most ``TAIL_RATIO`` (drops that do not fall, or grow, read
    as 3x the last), or ``richardson_excess`` of the last two where that is more (the drops fall at
    least as fast as order ORDER predicts: there the two agree); where they change sign, at least
    the larger drop. One pair can agree by chance: on a pick-and-return Panda path (50 rad/s^3)
    130 and 250 stages gave 1.3030 s and 1.3125 s, 7.9e-3 by the pair, after 1.3326 s on 67; the
    optimum is 1.2201 s (Ruckig, the joints' common line). Another's drops grew, 1.5%, 1.9%, 3.3%
    on 131-968 stages."""
    pair = richardson_excess(t_mid, t_fine, ratio)
    first, last = (t_coarse - t_mid) / t_fine, (t_mid - t_fine) / t_fine
    if first * last > 0:
        q = min(last / first, TAIL_RATIO)
        return max(pair, abs(last) * q / (1 - q))
    if last == 0:
        return pair
    return max(pair, abs(first), abs(last))


def slowing_factor(report: verify.Check) -> float | None:
    """The k >= 1 that slowing the motion to k times its duration must have for every ratio over
    the check's tolerance to fall to 1 + tolerance / 2 (core.verify.SLOWING_ORDERS: a ratio of
    order p falls as 1 / k^p); None where another check fails (torque, whose gravity part does
    not slow; positions; jumps) or a ratio is not finite."""
    target = 1.0 + 0.5 * report.tolerance
    k = 1.0
    for q, ratio in report.max_ratio.items():
        if not np.isfinite(ratio):
            return None
        if ratio <= 1.0 + report.tolerance:
            continue
        if q not in verify.SLOWING_ORDERS:
            return None
        k = max(k, (ratio / target) ** (1.0 / verify.SLOWING_ORDERS[q]))
    return k


def check_moving_ends(path: JointPath, limits: Limits, robot, sd_start: float, sd_end: float,
                      joint_names: tuple[str, ...] | None = None) -> None:
    """Refuse a moving end whose speed the limits do not allow at path acceleration 0 (a jerk limit
    allows no step of acceleration, so the motion there continues at constant path speed): joint
    accelerations q'' s_dot^2 and torques c s_dot^2 + g (m s_ddot drops out) at the end's path
    position. ``Infeasible`` naming the end's field, the limit, the joint and the largest admissible
    speed. (The speed limits do not depend on the path acceleration: TOPP-RA's check of the
    boundary speeds, which runs first, holds them. A torque that needs a least speed, |g| above
    its limit at the end, is left to the solver.)"""
    names = joint_names or tuple(f"joint {j}" for j in range(path.dof))
    for name, speed, s in (("start_path_velocity", sd_start, path.interval[0]),
                           ("end_path_velocity", sd_end, path.interval[1])):
        if speed == 0.0:
            continue
        at = np.array([s])
        q, dq, ddq = path(at, 0), path(at, 1), path(at, 2)
        rows = []  # (limit, joint, the largest x = s_dot^2 it allows)
        with np.errstate(divide="ignore", invalid="ignore"):
            if limits.acceleration is not None:
                rows += [("acceleration", j, x) for j, x in enumerate(limits.acceleration / np.abs(ddq[0]))]
            if limits.torque is not None and robot is not None:
                _, c, g = (v[0] for v in robot.path_dynamics(q, dq, ddq))
                room = limits.torque - np.sign(c) * g  # |c x + g| <= tau, x >= 0: x <= (tau - sign(c) g) / |c|
                rows += [("torque", j, x) for j, x in enumerate(np.where(c != 0.0, room / np.abs(c), np.inf))]
        finite = [r for r in rows if np.isfinite(r[2])]
        if not finite:
            continue
        kind, joint, x_max = min(finite, key=lambda r: r[2])
        if speed * speed <= x_max * (1.0 + 1e-9):
            continue
        end = "start" if name.startswith("start") else "end"
        bound = float(np.sqrt(max(x_max, 0.0)))
        raise Infeasible(
            f"{name} {speed:g} is more than the {bound:.6g} a jerk-limited motion can {end} with: with "
            f"limits.jerk the path acceleration there is 0 (no step of acceleration; a constant-speed motion "
            f"continued), and faster the {kind} limit of {names[joint]} is exceeded at the path's {end}: use "
            f"a lower {name}",
            field=(name,), limit=kind, joint=names[joint], s=float(s), value=float(speed), bound=bound,
        )


def _first_iterate(run: Run, pilot: Model, bound: np.ndarray, deadline: Deadline | None, sd_start: float,
                   sd_end: float) -> tuple[np.ndarray, int]:
    """scp.start on the pilot, and the LPs it took: where that start stops inside the path, the faster
    of it and the start that weighs every node alike. A failure is ``_start_failed``'s error."""
    margins = initial_margins(pilot.N)
    try:
        z = scp.start(pilot, bound, margins, deadline=deadline)
    except SolverFailed as exc:
        raise _start_failed(exc, run, pilot, bound, margins, deadline, sd_start, sd_end) from None
    if not np.any(pilot.node_x(z)[1:-1] <= 0.0):
        return z, 1
    # In sum x / bound a node with a large bound (mid-line between tight blends) weighs little, and
    # the LP may give it up; weighing every node alike does not, but alone lost paths the weighted
    # start solves (see the README's "Iteration").
    try:
        even = scp.start(pilot, bound, margins, deadline=deadline, even=True)
    except SolverFailed as exc:
        logger.debug("jerk: the even first LP failed (%s); the weighted start stands", exc)
        return z, 2
    return (even if pilot.duration(even) < pilot.duration(z) else z), 2


def _start_failed(exc: SolverFailed, run: Run, pilot: Model, bound: np.ndarray, margins: dict[str, np.ndarray],
                  deadline: Deadline | None, sd_start: float, sd_end: float) -> SolverFailed:
    """The first LP's failure ``exc`` as the request's error. Where the LP is infeasible with a moving
    end and feasible with that end at rest, the end's speed is what cannot be followed (from path
    acceleration 0 there the motion cannot slow down at once, as TOPP-RA's may just under its
    largest admissible speed): the error names that end's field instead of limits.jerk. (The first
    LP is conservative, so this is no proof that no motion exists.) Else ``exc`` itself."""
    if exc.details.get("status") != "lp-Infeasible":
        return exc
    for name, speed, rest in (("start_path_velocity", sd_start, (0.0, run.x_end)),
                              ("end_path_velocity", sd_end, (run.x_start, 0.0))):
        if speed == 0.0:
            continue
        at_rest = Model(run.path, run.limits, run.robot, pilot.r, *rest)
        b = bound.copy()
        b[0, 0], b[-1, -1] = rest
        try:
            scp.start(at_rest, b, margins, deadline=deadline)
        except SolverFailed:
            continue
        end = "start" if name.startswith("start") else "end"
        return SolverFailed(
            f"no jerk-limited motion was found with {name} {speed:g}: at the path's {end} the path "
            "acceleration is 0 (a constant-speed motion continued), and from there the solver found no way to "
            f"change the speed within limits.jerk, where from rest at the {end} it did: use a lower {name}",
            field=(name,), status="lp-Infeasible", value=float(speed),
        )
    return exc


@dataclass(frozen=True)
class LpCost:
    """Seconds of one LP on ``stages`` stages as measured, scaled to other grids as stages^LP_GROWTH."""

    per_lp: float
    stages: int

    def seconds(self, stages: int, lps: int) -> float:
        return lps * self.per_lp * (max(stages, 1) / self.stages) ** LP_GROWTH

    @classmethod
    def measured(cls, result: scp.ScpResult, stages: int) -> LpCost | None:
        """One LP's seconds as ``result``'s solve on ``stages`` stages took them (None: it ran none)."""
        return cls(result.lp_seconds / result.lps, stages) if result.lps and result.lp_seconds > 0 else None

    def solves(self, fine: int, coarse: int) -> float:
        """Seconds of the rest of a solve after its pilot: ``FINE_LPS`` LPs on the ``fine`` grid's
        stages and ``COARSE_LPS`` on its ``coarse`` subset's (the budget check's prediction)."""
        return self.seconds(fine, FINE_LPS) + self.seconds(coarse, COARSE_LPS)

    def stages_within(self, seconds: float, fine_lps: int, coarse_lps: int) -> int:
        """The most fine-grid stages whose LPs (and their coarse half's) fit in ``seconds``."""
        unit = self.seconds(1, fine_lps) + self.seconds(1, coarse_lps) * 0.5**LP_GROWTH
        return int((max(seconds, 0.0) / unit) ** (1.0 / LP_GROWTH)) if unit > 0 else 0


# The advice's grids are predicted within this share of the time left after the pilot: followed,
# the pilot's LP time is measured again, and it varies (+-3% over 8 runs of the 2-waypoint line in
# one process on this machine, tens of percent between processes and loads).
ADVICE_SHARE = 0.9


@dataclass(frozen=True)
class GridAdvice:
    """What ``seconds`` allow of one path's grids (core.jerk.grid.Family), by the stages asked
    (1 to a most; LEAST_TRIES where no grid can fit, as every grid holds every node): the fewest
    fine stages any of them has (``least``, asked ``least_asked``,
    predicted ``least_seconds``); the largest count asked whose prediction fits (``asked``, None:
    none does), its grid's ``stages`` and prediction ``seconds``; and the longest run of counts
    that all fit, ``lowest`` to ``highest`` (the highest such run where two are as long)."""

    least: int
    least_asked: int
    least_seconds: float
    asked: int | None = None
    stages: int | None = None
    seconds: float | None = None
    lowest: int | None = None
    highest: int | None = None


LEAST_TRIES = 2 * PILOT_STAGES  # counts tried for the least grid where no grid can fit


def grid_advice(cost: LpCost, seconds: float, family: grids.Family, most: int) -> GridAdvice:
    """The advice of a budget refusal, by the check's own prediction (``LpCost.solves`` on each
    count's fine grid and its coarse subset), so that a count it names passes that check with the
    same pilot and LP time. Every count from 1 is tried (a grid's size is not monotone in it, see
    core.jerk.grid.Family) until no larger one can fit or have fewer stages: a grid that fits has
    at most ``stages_within`` + 1 fine stages (its coarse subset keeps every other node, at least
    (N - 1) / 2 stages), and the grid asked for n at least ``Family.at_least(n)``."""
    if cost.per_lp > 0:
        ceiling = cost.stages_within(seconds, FINE_LPS, COARSE_LPS) + 2  # (+1 for the rounding)
    else:
        ceiling = np.inf
    if family.nodes.size - 1 > ceiling:
        # Every grid holds every node, so none fits; at_least's bound, n - 2 x nodes, would keep
        # the search for the least going to ~3 x nodes grids (13.8 s on 2000 waypoints): the least
        # is among the smallest counts, whose grids are the nodes and the ends' refinement.
        most = min(most, LEAST_TRIES)
    tried: list[tuple[int, float]] = []  # (fine stages, predicted s) of each count asked, from 1
    least = np.inf
    while len(tried) < most and family.at_least(len(tried) + 1) <= max(ceiling, least):
        fine, coarse = family.sizes(len(tried) + 1)
        tried.append((fine, cost.solves(fine, coarse)))
        least = min(least, fine)
    k = min(range(len(tried)), key=lambda k: tried[k][0])
    least_grid = (tried[k][0], k + 1, tried[k][1])
    fits = [p <= seconds for _, p in tried]
    if not any(fits):
        return GridAdvice(*least_grid)
    asked = len(fits) - fits[::-1].index(True)
    runs, start = [], None  # (length, highest, lowest) of every run of fitting counts
    for n, fit in enumerate([*fits, False], start=1):
        if fit and start is None:
            start = n
        elif not fit and start is not None:
            runs.append((n - start, n - 1, start))
            start = None
    _, highest, lowest = max(runs)
    return GridAdvice(*least_grid, asked, *tried[asked - 1], lowest, highest)


def budget_refusal(advice: GridAdvice, family: grids.Family, spent: float, predicted: float, budget_s: float,
                   stages: int, path: JointPath) -> BudgetExceeded:
    """The ``BudgetExceeded`` (at ``gridpoints``) of a solve on ``stages`` predicted at ``predicted``
    s (``spent`` of them on its pilot), over ``budget_s``: the gridpoints whose prediction fits
    (``advice``, within ``ADVICE_SHARE`` of the time left), or why none does, and what else helps:
    fewer waypoints where there are more than two; a larger limits.jerk where the end refinement is
    at most a quarter of the smallest grid (a larger jerk limit shortens the ends' jerk ramp, and
    its refinement takes more nodes: a 2-waypoint line at 50, 500, 5000 rad/s^3 has 38, 84, 124
    stages at the least; on 200 waypoints the pilot's LPs were measured 2x faster at 500 than at
    50)."""
    refined = family.refined(advice.least_asked)
    if advice.asked is not None:
        top, lowest, highest = advice.asked + 1, advice.lowest + 1, advice.highest + 1
        run = f"<= {highest}" if lowest == 2 else f"from {lowest} to {highest}"
        text = f"use gridpoints {top} ({advice.stages} stages, predicted {spent + advice.seconds:.3g} s"
        if highest != top or lowest != top:
            text += f"; every gridpoints {run} fits"
        if lowest > 2:
            text += f", {lowest - 1} not: fewer gridpoints can give more stages, the ends refined up to a wider spacing"
        if advice.stages < MIN_STAGES:
            text += f"; on fewer than the default's {MIN_STAGES} stages the answer may not be converged"
        text += "), or "
    else:
        kinds = "breaks, piece middles and tight blends' inner nodes" if path.tolerance_bound.any() else (
            "breaks and piece middles")
        text = (f"no gridpoints fits with {1 - ADVICE_SHARE:.0%} to spare for the timing's noise: the smallest "
                f"grid found has {advice.least} stages (at gridpoints "
                f"{advice.least_asked + 1}; {family.nodes.size} of its nodes are the path's {kinds}"
                f"{f', {refined} refine its ends' if refined else ''}) and is predicted at "
                f"{spent + advice.least_seconds:.3g} s: use ")
    waypoints = "fewer waypoints, " if path.waypoints.shape[0] > 2 else ""
    pieces = path.breaks.size - 1
    jerk = "a larger limits.jerk, " if 4 * refined <= advice.least else ""
    return BudgetExceeded(
        f"the jerk-limited minimum time on {stages} stages ({pieces} path piece{'' if pieces == 1 else 's'}) is "
        f"predicted to take {predicted:.3g} s (from its pilot's LPs on this machine), over the time budget of "
        f"{budget_s:g} s; {text}{waypoints}{jerk}no limits.jerk (TOPP-RA's minimum time), or a larger time budget "
        "(TOPP_SOLVE_TIMEOUT_S)",
        field=("gridpoints",), budget="time", predicted_s=float(predicted), time_budget_s=budget_s, stages=stages,
        least_stages=int(advice.least), stages_that_fit=advice.stages,
        suggested_gridpoints=None if advice.asked is None else advice.asked + 1,
    )


def stage_ratios(traj: StageJerkTrajectory, limits: Limits, robot) -> dict[str, np.ndarray]:
    """Per stage (N,), the largest |value| / limit of every limited quantity on the dense check's samples."""
    t = verify.check_times(traj, CHECK_DENSITY * verify.PER_PIECE)
    data = traj.evaluate_with_torques(t, robot, jerk=limits.jerk is not None)
    N = traj.t.size - 1
    k = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, N - 1)
    out = {}
    for q, values in (("velocity", data.velocities), ("acceleration", data.accelerations),
                      ("jerk", data.jerks), ("torque", data.torques)):
        limit = getattr(limits, q)
        if limit is None:
            continue
        r = np.zeros(N)
        np.maximum.at(r, k, verify.ratio_to_limit(values, limit).max(axis=1))
        out[q] = r
    return out


def tighten(margins: dict[str, np.ndarray], ratios: dict[str, np.ndarray], tolerance: float,
            last: dict[str, float]) -> None:
    """Divide the margins of the stages (and their neighbours) where a quantity exceeds
    1 + tolerance / 2 by the excess; those of every stage where the last tightening did not reduce
    that quantity's largest ratio (``last``, updated)."""
    target = 1.0 + 0.5 * tolerance
    for q, ratio in ratios.items():
        ratio = np.maximum(ratio, np.maximum(np.r_[ratio[1:], 0.0], np.r_[0.0, ratio[:-1]]))
        over = ratio > target
        if over.any() and ratio.max() > 0.999 * last.get(q, np.inf):
            margins[q] *= target / ratio.max() * 0.9995
        else:
            margins[q][over] *= target / ratio[over] * 0.9995
        last[q] = float(ratio.max())
