"""The entry point: ``optimise(path, limits, robot, objective, ...)`` and its result.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import verify
from ..errors import Infeasible, InvalidInput, SolverFailed
from ..limits import Limits
from ..paths import JointPath, chord_length_knots
from ..topp import time_optimal
from ..trajectory import JerkTimedTrajectory
from .build import solver
from .figures import figures
from .pieces import PieceData, dynamics_coefficients, frame_coefficients, piece_coefficients
from .rounds import stage_ratios
from .segments import Segments, allocate_stages, collocation_points, group_pieces
from .solve import check_continuity, nlp_data, point_positions, run, trajectory

OBJECTIVES = ("jerk", "energy", "time")
DEFAULT_TIME_FACTOR = 1.5
DEFAULT_STAGES = 60
MIN_STAGES, MAX_STAGES = 4, 2000
# Fraction of each limit imposed at the collocation points: between them a limit can be exceeded
# by O(h^2) (jerk most, it varies fastest); measured on the benchmark Panda path at 60 stages:
# jerk 0.3%, acceleration 0.17%, torque 0.04% at margin 0.999. The dense check re-solves with
# tighter margins where these do not suffice.
MARGINS = {"velocity": 0.999, "acceleration": 0.997, "jerk": 0.995, "torque": 0.998,
           "cartesian_linear_velocity": 0.999, "cartesian_angular_velocity": 0.999}
MAX_ROUNDS = 6  # solves with tightened margins, grouped layout (warm-started: cheap)
MAX_ROUNDS_EXACT = 3  # the same, one segment per piece
MAX_REASSIGN = 3  # re-solves per round for collocation points that moved to another path piece
TIME_WARM_FACTOR = 1.1


@dataclass
class OptimalResult:
    trajectory: JerkTimedTrajectory
    objective: str
    minimum_time: float  # s, TOPP-RA (no jerk limits)
    status: str  # IPOPT return status of the last solve
    nlp_iterations: int  # IPOPT iterations, all solves
    nlp_seconds: float  # IPOPT wall time, all solves
    rounds: list[tuple[int, float]] = field(default_factory=list)  # (grid points, duration) per solve
    value: dict = field(default_factory=dict)  # figures of the result (see ``figures``)
    comparison: dict = field(default_factory=dict)  # figures of TOPP-RA stretched to the duration

    @property
    def grid_size(self) -> int:
        return self.trajectory.t.size


def weight_vector(weights, dof: int) -> np.ndarray:
    """Per-joint weights (dof,), finite and >= 0, not all zero; default 1 for every joint."""
    if weights is None:
        return np.ones(dof)
    w = np.asarray(weights, float)
    per_joint = w.ndim == 1
    if w.ndim == 0:
        w = np.full(dof, float(w))
    if w.shape != (dof,):
        raise InvalidInput(
            f"weights must be a number or one number per joint ({dof}), got {w.size}", field=("weights",)
        )
    for j, v in enumerate(w):
        if not (np.isfinite(v) and v >= 0):
            raise InvalidInput(
                f"weights[{j}] must be finite and >= 0, got {v:g}",
                field=("weights", j) if per_joint else ("weights",),
            )
    if not w.any():
        raise InvalidInput("at least one weight must be positive", field=("weights",))
    return w


def optimise(
    path: JointPath,
    limits: Limits,
    robot=None,
    objective: str = "jerk",
    *,
    duration: float | None = None,
    time_factor: float | None = None,
    weights=None,
    start_path_velocity: float = 0.0,
    end_path_velocity: float = 0.0,
    stages: int | None = None,
    budget_s: float | None = None,
    joint_names: tuple[str, ...] | None = None,
) -> OptimalResult:
    """Solve ``objective`` along ``path``; see the module docstring.

    ``duration`` (s) or ``time_factor`` (x T_min) fix T for ``jerk`` and ``energy``; ``stages`` is
    N (default ``DEFAULT_STAGES``); ``budget_s`` bounds the CPU time of each IPOPT solve (s).
    """
    if objective not in OBJECTIVES:
        raise InvalidInput(f"objective '{objective}' is not one of {list(OBJECTIVES)}", field=("objective",))
    if objective == "energy" and robot is None:
        raise InvalidInput("objective energy needs a robot model: give 'robot'", field=("robot",))
    if objective == "time" and limits.jerk is None:
        raise InvalidInput(
            "the CasADi time objective is for jerk limits; without limits.jerk use core.topp.time_optimal",
            field=("limits", "jerk"),
        )
    N = DEFAULT_STAGES if stages is None else int(stages)
    if not MIN_STAGES <= N <= MAX_STAGES:
        raise InvalidInput(
            f"the number of stages (gridpoints - 1) must be in [{MIN_STAGES}, {MAX_STAGES}], got {N}",
            field=("gridpoints",),
        )
    w = weight_vector(weights, path.dof)
    if joint_names is None:
        joint_names = robot.joint_names if robot is not None else tuple(f"joint {j}" for j in range(path.dof))
    with_torque = limits.torque is not None
    topp = time_optimal(
        path,
        limits,
        robot if with_torque else None,
        start_path_velocity=start_path_velocity,
        end_path_velocity=end_path_velocity,
        joint_names=joint_names,
    ).trajectory
    t_min = topp.duration

    if objective == "time":
        T = None
    else:
        if duration is not None:
            T, where = float(duration), ("duration",)
        else:
            factor = DEFAULT_TIME_FACTOR if time_factor is None else float(time_factor)
            T, where = factor * t_min, ("time_factor",)
        if not (np.isfinite(T) and T >= t_min):
            raise Infeasible(
                f"the total time {T:.6g} s is below the minimum time {t_min:.6g} s that the limits allow "
                f"along this path (TOPP-RA); give duration >= {t_min:.6g} or time_factor >= 1",
                field=where,
                limit="duration",
                duration=T,
                minimum_time=t_min,
            )

    s0, L = path.interval[0], path.length
    R = float(chord_length_knots(path.waypoints)[-1])
    scale = R / L  # r per unit of s
    v_start, v_end = start_path_velocity * scale, end_path_velocity * scale
    # From rest, a step of path acceleration is an infinite jerk: jerk and time always, energy
    # when limits.jerk is given (its minimum-effort cubic otherwise starts with a step).
    rest_zero_acc = objective != "energy" or limits.jerk is not None
    need_dyn = objective == "energy" or with_torque
    frame_limit = getattr(limits, "cartesian", None)  # core.cartesian.FrameSpeedLimit or None
    # Corners (interior waypoints where the path is only C0): a node on each, with path speed and
    # acceleration zero there (see solve.nlp_data); segments never span one.
    corners = np.asarray(getattr(path, "corners", ()), dtype=int)

    check_robot = robot if with_torque else None
    limited = tuple(q for q in ("velocity", "acceleration", "jerk", "torque") if getattr(limits, q) is not None)
    frame = frame_limit is not None
    rounds: list[tuple[int, float]] = []
    tally = [0, 0.0]  # IPOPT iterations and seconds, all solves

    per_piece = PieceData(
        piece_coefficients(path, scale),
        (0.5 * (path.knots[:-1] + path.knots[1:]) - s0) * scale,
        0.5 * np.diff(path.knots) * scale,
        dynamics_coefficients(path, scale, robot) if need_dyn else None,
        frame_coefficients(path, scale, frame_limit) if frame_limit is not None else None,
    )

    def attempt(group: bool):
        # Segments of stages: a path piece long enough for MIN_PER_SEGMENT stages is a segment of its
        # own; consecutive short pieces are grouped into one. N_g stages per segment, in proportion
        # to TOPP-RA's time in it.
        T0 = TIME_WARM_FACTOR * t_min if T is None else T
        k = t_min / T0
        piece_t = np.diff(topp.waypoint_times()) / k  # warm-start durations of the pieces (s)
        first = group_pieces(piece_t, N, corners) if group else np.arange(piece_t.size + 1)
        seg_t = np.add.reduceat(piece_t, first[:-1])
        n_g = allocate_stages(N, seg_t)
        # Jerk (limited, or the objective) needs q''' of every piece, which steps at each knot of
        # a cubic path: more collocation points per stage there; else start, middle and end.
        jerky = objective == "jerk" or limits.jerk is not None
        n_g, K = collocation_points(n_g, np.diff(first)) if jerky else (n_g, 3)
        seg = np.repeat(np.arange(n_g.size), n_g)
        layout = Segments(n_g, seg, (path.knots - s0) * scale, first, K)
        stops = layout.bounds[np.isin(first, corners)]  # nodes at the corners: the motion stops there

        # Warm start: TOPP-RA rescaled to T0, sampled at the node times.
        h0 = (seg_t / n_g)[seg]
        tk = np.concatenate(([0.0], np.cumsum(h0)))
        s_w, sd_w, sdd_w = topp.timing.at_time(tk * k)
        r = np.clip((s_w - s0) * scale, 0.0, R)
        r[layout.bounds] = layout.knots_r[first]
        v = sd_w * k * scale
        a = sdd_w * k**2 * scale
        v[0], v[-1] = v_start, v_end
        if rest_zero_acc:
            a[0] = 0.0 if v_start == 0 else a[0]
            a[-1] = 0.0 if v_end == 0 else a[-1]
        v[stops] = a[stops] = 0.0
        x0 = layout.variables.pack(np.column_stack([r, v, a]), np.diff(a) / h0, h0)
        pieces = layout.assign(point_positions(x0, layout))

        Ns = layout.stages
        margins = {q: np.full(Ns, m) for q, m in MARGINS.items()}  # per stage
        last: dict[str, float] = {}  # largest ratio per quantity, last round
        ipopt, raw, warm_solver = solver(Ns, path.dof, objective, limited, need_dyn, budget_s, frame, layout.points)
        warm = {"solver": warm_solver}
        for _ in range(MAX_ROUNDS if layout.grouped else MAX_ROUNDS_EXACT):
            # Every collocation point is evaluated on the piece assigned to it; where the solution
            # moves a point to another piece (only inside a segment of several pieces), re-solve.
            for _ in range(MAX_REASSIGN + 1):
                data = nlp_data(
                    per_piece.parameters(pieces), layout, limits, w, limited, T, t_min, margins, v_start, v_end,
                    rest_zero_acc, frame_limit, stops,
                )
                x, status, it, secs = run(ipopt, raw, data, x0, warm)
                tally[0], tally[1] = tally[0] + it, tally[1] + secs
                check_continuity(x, layout, status, tally[0])
                x0 = x
                moved = layout.assign(point_positions(x, layout), pieces)
                if moved is pieces:
                    break
                rounds.append((Ns + 1, float(layout.variables.durations(x).sum())))
                pieces = moved
            traj = trajectory(path, x, layout, scale, s0)
            rounds.append((traj.t.size, traj.duration))
            report = verify.check(traj, limits, check_robot)
            if report.feasible:
                break
            # Tighten the margins of the stages where a quantity exceeds its limit, by the excess;
            # where that did not reduce the excess (it lies between points that do not see it,
            # e.g. on a piece no point of a grouped stage is on), all stages of that quantity.
            target = 1.0 + 0.5 * report.tolerance
            for q, ratio in stage_ratios(traj, limits, check_robot, frame_limit).items():
                if layout.grouped:  # an excess between coarse points spreads: neighbours too
                    ratio = np.maximum(ratio, np.maximum(np.r_[ratio[1:], 0.0], np.r_[0.0, ratio[:-1]]))
                over = ratio > target
                if over.any() and ratio.max() > 0.999 * last.get(q, np.inf):
                    margins[q] *= target / ratio.max() * 0.9995
                else:
                    margins[q][over] *= target / ratio[over] * 0.9995
                last[q] = ratio.max()
        return traj, report, status

    # Grouped segments first; where they do not give a feasible trajectory, the exact layout
    # (a segment per piece) as before.
    group = bool(np.any(np.diff(group_pieces(np.diff(topp.waypoint_times()), N, corners)) > 1))
    try:
        traj, report, status = attempt(group)
    except SolverFailed:
        if not group:
            raise
        report = None
    if group and (report is None or not report.feasible):
        traj, report, status = attempt(False)
    iters, nlp_s = tally

    value = figures(traj, robot, w)
    comparison = figures(topp, robot, w, duration=traj.duration if objective != "time" else None)
    comparison["method"] = (
        "toppra, stretched uniformly in time to the duration"
        if objective != "time"
        else "toppra minimum time (no jerk limits)"
    )
    return OptimalResult(traj, objective, t_min, status, iters, nlp_s, rounds, value, comparison)


def min_jerk(path: JointPath, limits: Limits, robot=None, **kw) -> OptimalResult:
    """``optimise(..., "jerk")``: least integrated squared joint jerk in the total time."""
    return optimise(path, limits, robot, "jerk", **kw)


def min_energy(path: JointPath, limits: Limits, robot, **kw) -> OptimalResult:
    """``optimise(..., "energy")``: least integrated squared joint torque in the total time."""
    return optimise(path, limits, robot, "energy", **kw)


def min_time_jerk_limited(path: JointPath, limits: Limits, robot=None, **kw) -> OptimalResult:
    """``optimise(..., "time")``: the minimum time with ``limits.jerk`` (and every other limit)."""
    return optimise(path, limits, robot, "time", **kw)

