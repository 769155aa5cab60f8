"""The rounds of a solve: one problem (``Problem``), tried on grouped segments first and, where
they give no feasible trajectory, on one segment per path piece (``Problem.solve``); each try an
``Attempt``.

An attempt starts from TOPP-RA's solution rescaled uniformly in time to T (for ``time``: to
``TIME_WARM_FACTOR`` T_min), sampled at the node times. Each round solves at the current margins
(fractions of every limit imposed at the collocation points, per stage: ``MARGINS`` at first);
where the solution moves collocation points to another path piece beyond ``ASSIGN_TOLERANCE``
(only inside a segment of several pieces), it re-assigns them and re-solves (at most
``MAX_REASSIGN`` times). The solution is read as a ``JerkTimedTrajectory`` and checked densely by
``core.verify``; where a limit is exceeded between the collocation points by more than its
tolerance, the margins of that quantity in the stages where it is exceeded are tightened by the
excess (in all stages when the last tightening did not reduce it), and the next round solves again
(at most ``MAX_ROUNDS`` rounds; ``MAX_ROUNDS_EXACT`` when every segment is one piece).

Units: r the chord length along the path (core.topp's unit), ``scale`` = R / L r per unit of the
path parameter s, v = dr/dt, t and T in s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import verify
from ..errors import SolverFailed
from ..limits import Limits
from ..paths import JointPath, chord_length_knots
from ..trajectory import JerkTimedTrajectory, PathTrajectory
from ..verify import ratio_to_limit
from . import cost
from .build import cached, nlp
from .layout import Units, Variables
from .pieces import PieceData
from .segments import Segments
from .solve import NlpData, Solver, Tally

# Fraction of each limit imposed at the collocation points: between them a limit can be exceeded
# by O(h^2) (jerk most, it varies fastest); measured on the benchmark Panda path at 60 stages:
# jerk 0.3%, acceleration 0.17%, torque 0.04% at margin 0.999. The dense check re-solves with
# tighter margins where these do not suffice.
MARGINS = {"velocity": 0.999, "acceleration": 0.997, "jerk": 0.995, "torque": 0.998,
           "cartesian_linear_velocity": 0.999, "cartesian_angular_velocity": 0.999}
FRAME_SPEEDS = ("cartesian_linear_velocity", "cartesian_angular_velocity")  # names as in core.verify
MAX_ROUNDS = 6  # solves with tightened margins, grouped layout (warm-started: cheap)
# The same, one segment per piece. The margins do not always tame a jerk peak between the collocation
# points: on the blended path of tests/core/test_optimal.py (jerk-limited time, 30 stages) rounds 1-4 exceed
# the jerk limit by 23-40% (3.427 .. 3.448 s) with the variables in units (layout.Units), round 5 is feasible
# at 3.742 s; before, round 3 was at 3.694 s (and at 60 stages all 3 rounds failed, 1.52). With the
# trapezoidal TOPP-RA's warm start, round 5 there was still 0.2% over the jerk limit and round 6
# feasible at 3.696 s. Issue 12's jerk-limited solver replaces this path where it has no corners.
MAX_ROUNDS_EXACT = 6
MAX_REASSIGN = 3  # re-solves per round for collocation points that moved to another path piece
TIME_WARM_FACTOR = 1.1


@dataclass(frozen=True)
class Problem:
    """One optimise call in the NLP's units: what its attempts share."""

    path: JointPath
    limits: Limits
    objective: str
    weights: np.ndarray  # (n,)
    T: float | None  # total time (s); None: minimised (objective "time")
    topp: PathTrajectory  # TOPP-RA's minimum-time solution, the warm start
    stages: int  # N asked for
    budget_s: float | None  # CPU seconds per IPOPT solve
    scale: float  # r per unit of s
    R: float  # r at the path's end
    v_start: float  # path speeds at the ends, r/s
    v_end: float
    rest_zero_acc: bool  # path acceleration 0 at the ends at rest
    dynamics: bool  # torques in the NLP (energy objective or torque limits)
    limited: tuple[str, ...]  # the limited joint quantities (never none: core.topp refuses that)
    check_robot: object  # the robot of the dense check (None without torque limits)
    frame_limit: object  # core.cartesian.FrameSpeedLimit or None
    corners: np.ndarray  # waypoint indices where the path is only C0, and the motion stops
    blends: np.ndarray  # piece indices of a blended path's blends: segments of their own (``Segments.create``)
    pieces: PieceData
    group: bool = True  # try grouped segments first

    @classmethod
    def create(cls, path: JointPath, limits: Limits, robot, objective: str, T: float | None,
               topp: PathTrajectory, weights: np.ndarray, start_path_velocity: float, end_path_velocity: float,
               stages: int, budget_s: float | None, group: bool = True) -> Problem:
        R = float(chord_length_knots(path.waypoints)[-1])
        scale = R / path.length
        with_torque = limits.torque is not None
        dynamics = objective == "energy" or with_torque
        frame_limit = limits.cartesian
        return cls(
            path=path, limits=limits, objective=objective, weights=weights, T=T, topp=topp, stages=stages,
            budget_s=budget_s, scale=scale, R=R,
            v_start=start_path_velocity * scale, v_end=end_path_velocity * scale,
            # From rest, a step of path acceleration is an infinite jerk: jerk and time always, energy
            # when limits.jerk is given (its minimum-effort cubic otherwise starts with a step).
            rest_zero_acc=objective != "energy" or limits.jerk is not None,
            dynamics=dynamics,
            limited=tuple(q for q in ("velocity", "acceleration", "jerk", "torque") if getattr(limits, q) is not None),
            check_robot=robot if with_torque else None,
            frame_limit=frame_limit,
            # Corners: a node on each, with path speed and acceleration zero there
            # (``Attempt.data``); segments never span one.
            corners=np.asarray(path.corners, dtype=int),
            blends=path.blend_pieces,
            pieces=PieceData.along(path, scale, robot if dynamics else None, frame_limit),
            group=group,
        )

    @property
    def t_min(self) -> float:
        return self.topp.duration

    @property
    def s0(self) -> float:
        return self.path.interval[0]

    def knots_r(self) -> np.ndarray:
        """(P + 1,) the path's piece boundaries (``breaks``) in r units."""
        return (self.path.breaks - self.s0) * self.scale

    def piece_durations(self) -> np.ndarray:
        """(P,) TOPP-RA's time on every path piece (s)."""
        return np.diff(self.topp.break_times())

    def trajectory(self, variables: Variables, x: np.ndarray) -> JerkTimedTrajectory:
        """The solution x as what it is, s(t) cubic per stage (s = s0 + r / scale)."""
        X = variables.states(x)
        t = np.concatenate(([0.0], np.cumsum(variables.durations(x))))
        return JerkTimedTrajectory(
            self.path, t, self.s0 + X[:, 0] / self.scale, np.maximum(X[:, 1], 0.0) / self.scale,
            X[:, 2] / self.scale, variables.jerks(x) / self.scale,
        )

    @property
    def warm_time(self) -> float:
        """T0 (s): the total time of the warm start (T, or for ``time`` TIME_WARM_FACTOR T_min)."""
        return TIME_WARM_FACTOR * self.t_min if self.T is None else self.T

    def grouped(self) -> bool:
        """Whether the first attempt is on grouped segments: ``group``, and their layout is not the
        one of one segment per piece (grouping joins pieces, or short blends take fewer stages)."""
        if not self.group:
            return False
        return not self.layout(True).same_layout(self.layout(False))

    def layout(self, group: bool) -> Segments:
        """The segments of stages of an attempt, grouped or one per piece, at TOPP-RA's piece times
        rescaled to T0."""
        piece_t = self.piece_durations() * self.warm_time / self.t_min
        jerky = self.objective == "jerk" or self.limits.jerk is not None
        return Segments.create(piece_t, self.stages, self.knots_r(), self.corners, group, jerky, self.blends)

    def nlp_key(self, segments: Segments) -> tuple:
        """The arguments of ``build.nlp`` for the NLP of ``segments``."""
        return (segments.stages, self.path.dof, self.objective, self.limited, self.dynamics, self.budget_s,
                self.frame_limit is not None, segments.points)

    def structure(self, segments: Segments) -> cost.Structure:
        """What a solve on ``segments`` costs depends on (``core.optimal.cost``)."""
        frame = 2 if self.frame_limit is not None else 0
        return cost.Structure(segments.stages, segments.points, self.path.dof, len(self.limited) + frame,
                              self.dynamics, self.objective == "energy")

    def prediction(self, group: bool | None = None) -> tuple[cost.Structure, bool]:
        """The structure of the first attempt (or of the layout ``group``) and whether its NLP is cached."""
        segments = self.layout(self.grouped() if group is None else group)
        return self.structure(segments), cached(*self.nlp_key(segments))

    def solve(self, tally: Tally, deadline: float | None = None, fallback: bool = True) -> Solved:
        """The trajectory and what its solve reports (``Solved``): grouped segments first (where
        ``grouped``); where they do not give a feasible trajectory, one segment per piece, unless
        its predicted cost (``cost.solve_seconds``) would pass ``deadline`` (``time.perf_counter()``
        s): then the grouped answer (SolverFailed if there is none). Without ``fallback``, no
        second layout: SolverFailed where the grouped one gives no feasible trajectory."""
        group = self.grouped()
        failure = None
        try:
            attempt = Attempt(self, group, tally)
            traj, report, status = attempt.run()
        except SolverFailed as err:
            if not group:
                raise
            report, failure = None, err
        if group and (report is None or not report.feasible):
            if not fallback:
                raise failure or SolverFailed("the grouped layout gave no feasible trajectory",
                                              field=("objective",), status="limits-not-met")
            exact, is_cached = self.prediction(False)
            pace = cost.speed(tally.seconds, tally.iterations, self.prediction(group)[0])
            if deadline is not None and time.perf_counter() + cost.solve_seconds(exact, is_cached, pace) > deadline:
                if failure is not None:
                    raise failure
                return Solved(traj, status, attempt.margin_excess())  # the dense check refuses it, with its hint
            attempt = Attempt(self, False, tally)
            traj, report, status = attempt.run()
        return Solved(traj, status, attempt.margin_excess())


@dataclass(frozen=True)
class Solved:
    """What ``Problem.solve`` answers: the trajectory, IPOPT's last status and the objective the
    margins cost (``Attempt.margin_excess``, in the objective's units)."""

    trajectory: JerkTimedTrajectory
    status: str
    margin_excess: float


class Attempt:
    """The rounds of one problem on one layout of segments (grouped, or one per piece).

    State: the segments, the current solution ``x`` and the path piece of every collocation point
    (``pieces``, (N, K)), the margins per quantity and stage, the largest ratio per quantity of the
    last round, and the IPOPT ``solver`` with its warm start."""

    def __init__(self, problem: Problem, group: bool, tally: Tally):
        self.problem, self.tally = problem, tally
        pb = problem
        self.k = pb.t_min / pb.warm_time  # TOPP-RA time per warm-start time
        piece_t = pb.piece_durations() / self.k  # warm-start durations of the pieces (s)
        self.segments = pb.layout(group)
        self.stops = self.segments.nodes_starting(pb.corners)  # nodes at the corners: the motion stops there
        h0 = self.segments.stage_durations(piece_t)
        self.units = Units(pb.R, float(h0.sum()), float(h0.mean()))
        self.x = self.warm_start(h0)
        self.pieces = self.segments.assign(self.segments.point_positions(self.x))
        N = self.segments.stages
        self.margins = {q: np.full(N, m) for q, m in MARGINS.items()}  # per stage
        self.last: dict[str, float] = {}  # largest ratio per quantity, last round
        self.solver = Solver(nlp(*pb.nlp_key(self.segments)), tally)

    def warm_start(self, h0: np.ndarray) -> np.ndarray:
        """x0: TOPP-RA rescaled to T0, sampled at the node times of stages lasting h0 (N,)."""
        pb, seg, k = self.problem, self.segments, self.k
        tk = np.concatenate(([0.0], np.cumsum(h0)))
        s_w, sd_w, sdd_w = pb.topp.timing.at_time(tk * k)
        r = np.clip((s_w - pb.s0) * pb.scale, 0.0, pb.R)
        r[seg.bounds] = seg.knots_r[seg.first]
        v = sd_w * k * pb.scale
        a = sdd_w * k**2 * pb.scale
        v[0], v[-1] = pb.v_start, pb.v_end
        if pb.rest_zero_acc:
            a[0] = 0.0 if pb.v_start == 0 else a[0]
            a[-1] = 0.0 if pb.v_end == 0 else a[-1]
        v[self.stops] = a[self.stops] = 0.0
        return seg.variables.pack(np.column_stack([r, v, a]), np.diff(a) / h0, h0)

    def reference(self) -> np.ndarray | None:
        """For ``jerk`` and ``energy``, the point the objective is scaled to 1 at (``Solver.solve``):
        the nodes of the warm start, timed by the smooth time scaling r(t) = R u(t / T) of the
        total time T, u the quintic with u(0) = 0, u(1) = 1, the path speeds of the ends and zero
        path acceleration there (10 u^3 - 15 u^4 + 6 u^5 from rest to rest); None for ``time``.
        Not the warm start itself: where TOPP-RA's speed steps (velocity limits alone) its
        stages carry no jerk. At the same node positions, so that every collocation point stays
        on the path piece assigned to it."""
        pb = self.problem
        if pb.T is None:
            return None
        T, R = pb.T, pb.R
        v0, v1 = pb.v_start * T / R, pb.v_end * T / R  # du/dtheta at the ends, theta = t / T
        # u(theta) = sum c_m theta^m: u(0) = 0, u'(0) = v0, u''(0) = 0, u(1) = 1, u'(1) = v1, u''(1) = 0
        c3, c4, c5 = np.linalg.solve([[1, 1, 1], [3, 4, 5], [6, 12, 20]], [1 - v0, v1 - v0, 0.0])
        u = np.polynomial.Polynomial([0.0, v0, 0.0, c3, c4, c5])
        theta = np.linspace(0.0, 1.0, 4001)
        table = np.maximum.accumulate(u(theta))  # where u is not monotone (fast ends), its hull
        variables = self.segments.variables
        r = variables.states(self.x)[:, 0]
        tk = T * np.interp(r / R, table, theta)
        tk = np.maximum.accumulate(tk)
        h = np.maximum(np.diff(tk), 1e-9 * T)
        tk = np.concatenate(([0.0], np.cumsum(h)))
        v, a = R / T * u.deriv(1)(tk / T), R / T**2 * u.deriv(2)(tk / T)
        return variables.pack(np.column_stack([r, v, a]), np.diff(a) / h, h)

    def run(self) -> tuple[JerkTimedTrajectory, verify.Check, str]:
        """Rounds until the dense check accepts or the rounds run out: the last trajectory, its
        check and IPOPT's last status."""
        pb = self.problem
        for _ in range(MAX_ROUNDS if self.segments.grouped else MAX_ROUNDS_EXACT):
            status = self.solve()
            traj = pb.trajectory(self.segments.variables, self.x)
            self.tally.rounds.append((traj.t.size, traj.duration))
            report = verify.check(traj, pb.limits, pb.check_robot)
            if report.feasible:
                break
            self.tighten(traj, report)
        return traj, report, status

    def solve(self) -> str:
        """Solve at the current margins; every collocation point is evaluated on the piece assigned
        to it, and where the solution moves a point to another piece, re-assign and re-solve."""
        seg = self.segments
        for _ in range(MAX_REASSIGN + 1):
            self.last_data = self.data()
            x, status = self.solver.solve(self.last_data, self.x, self.reference())
            self.x = x
            moved = seg.assign(seg.point_positions(x), self.pieces)
            if moved is self.pieces:
                break
            self.tally.rounds.append((seg.stages + 1, float(seg.variables.durations(x).sum())))
            self.pieces = moved
        return status

    def margin_excess(self) -> float:
        """The objective (its own units: s for ``time``) the margins cost the last solve, to first
        order: sum_i |lambda_i| (1 - b_i) over the limit rows, b_i the row's bound (a margin; the
        limit is 1) and lambda_i its IPOPT multiplier (d objective / d b_i = -lambda_i / scale)."""
        data, lam = self.last_data, self.solver.lam_g
        N = self.segments.stages
        rows = slice(3 * N, data.ubg.size - N)  # the limit ratios: after continuity, before the linear rows
        return float(np.abs(lam[rows]) @ (1.0 - data.ubg[rows])) / self.solver.scale

    def tighten(self, traj: JerkTimedTrajectory, report: verify.Check) -> None:
        """Tighten the margins of the stages where a quantity exceeds its limit, by the excess;
        where that did not reduce the excess (it lies between points that do not see it, e.g. on a
        piece no point of a grouped stage is on), all stages of that quantity."""
        pb = self.problem
        target = 1.0 + 0.5 * report.tolerance
        for q, ratio in stage_ratios(traj, pb.limits, pb.check_robot, pb.frame_limit).items():
            if self.segments.grouped:  # an excess between coarse points spreads: neighbours too
                ratio = np.maximum(ratio, np.maximum(np.r_[ratio[1:], 0.0], np.r_[0.0, ratio[:-1]]))
            over = ratio > target
            if over.any() and ratio.max() > 0.999 * self.last.get(q, np.inf):
                self.margins[q] *= target / ratio.max() * 0.9995
            else:
                self.margins[q][over] *= target / ratio[over] * 0.9995
            self.last[q] = ratio.max()

    def data(self) -> NlpData:
        """The numbers of the next solve: p (but the objective scale) and the bounds."""
        pb, seg = self.problem, self.segments
        N, n, limits = seg.stages, pb.weights.size, pb.limits
        inv = np.column_stack([1.0 / getattr(limits, q) for q in pb.limited])  # per joint and limited quantity
        invf = np.zeros((2, 1))  # 1 / frame speed limit^2 (linear, angular); 0 where unlimited
        bound = [np.repeat(self.margins[q][:, None], n, axis=1) for q in pb.limited]  # (N, n) each: per stage
        if pb.frame_limit is not None:
            invf = (1.0 / pb.frame_limit.bounds**2)[:, None]
            bound += [self.margins[q][:, None] ** 2 for q in FRAME_SPEEDS]  # the ratios are squared
        blocks = {**pb.pieces.parameters(self.pieces), "inverse_limits": np.tile(inv, (1, N)),
                  "weights": np.tile(pb.weights[:, None], (1, N)), "inverse_frame_limits": np.tile(invf, (1, N)),
                  "units": np.tile(self.units.block(), (1, N)), "same_segment": seg.same_segment()[None, :]}
        p = self.solver.nlp.parameters.pack(blocks)
        bound = np.tile(np.hstack(bound), (1, seg.points)).ravel()
        total = (0.0, np.inf) if pb.T is None else (pb.T, pb.T)
        lbg = np.concatenate([np.zeros(3 * N), -bound, np.zeros(N - 1), [total[0]]])
        ubg = np.concatenate([np.zeros(3 * N), bound, np.zeros(N - 1), [total[1]]])

        inf = np.inf
        lo, hi = seg.node_ranges()
        lbx = np.column_stack([lo, np.zeros(N + 1), np.full(N + 1, -inf)])
        ubx = np.column_stack([hi, np.full(N + 1, inf), np.full(N + 1, inf)])
        lbx[0, 1] = ubx[0, 1] = pb.v_start
        lbx[-1, 1] = ubx[-1, 1] = pb.v_end
        if pb.rest_zero_acc and pb.v_start == 0:
            lbx[0, 2] = ubx[0, 2] = 0.0
        if pb.rest_zero_acc and pb.v_end == 0:
            lbx[-1, 2] = ubx[-1, 2] = 0.0
        # At a corner the path acceleration is 0 too, whatever the objective: the node's acceleration is
        # shared by the stage arriving (it must brake, a <= 0) and the one leaving (a >= 0); any other
        # value makes s_dot negative inside one of them, and the motion overshoots the corner.
        lbx[self.stops, 1:] = ubx[self.stops, 1:] = 0.0
        variables, t_min = seg.variables, pb.t_min
        return NlpData(
            p,
            variables.pack(lbx, np.full(N, -inf), np.full(N, 1e-6 * t_min / N)),
            # a stage may last up to the whole fixed T (duration = 1e4 s is a valid request)
            variables.pack(ubx, np.full(N, inf), np.full(N, max(100.0 * t_min, pb.T or 0.0))),
            lbg,
            ubg,
            self.units,
        )


def stage_ratios(traj: JerkTimedTrajectory, limits: Limits, robot, frame_limit) -> dict[str, np.ndarray]:
    """Per stage (N,), the largest ratio |value| / limit of every limited quantity on the dense
    samples of ``core.verify``. ``robot``: the dense check's (None without torque limits)."""
    t = verify.check_times(traj)
    data = traj.evaluate_with_torques(t, robot, jerk=limits.jerk is not None)
    N = traj.t.size - 1
    out = {}

    def per_stage(times, ratios):
        k = np.clip(np.searchsorted(traj.t, times, side="right") - 1, 0, N - 1)
        r = np.zeros(N)
        np.maximum.at(r, k, ratios)
        return r

    for q, values in (("velocity", data.velocities), ("acceleration", data.accelerations),
                      ("jerk", data.jerks), ("torque", data.torques)):
        limit = getattr(limits, q)
        if limit is None:
            continue
        out[q] = per_stage(t, ratio_to_limit(values, limit).max(axis=1))
    if frame_limit is not None:
        speeds = frame_limit.speeds(data.positions, data.velocities) / frame_limit.bounds
        for col, q in enumerate(FRAME_SPEEDS):
            out[q] = per_stage(t, speeds[:, col])
    return out
