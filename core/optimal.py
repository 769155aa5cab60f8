"""Alternative objectives along a JointPath with CasADi / IPOPT: least jerk, least energy, and the
minimum time under jerk limits.

Objectives (``optimise(path, limits, robot, objective, ...)``):

- ``jerk``:   least integrated weighted squared joint jerk  int sum_j w_j qddd_j^2 dt  in a total time T;
- ``energy``: least integrated weighted squared joint torque int sum_j w_j tau_j^2 dt in T (the
              copper-loss model; needs a robot model);
- ``time``:   the least T under velocity, acceleration, torque and jerk limits (``limits.jerk``).

T is ``duration`` if given, else ``time_factor`` (default 1.5) x the TOPP-RA minimum time T_min
(``core.topp.time_optimal``, which ignores jerk and so is a lower bound on every duration here).
A T below T_min is ``Infeasible``.

Formulation: time domain, multiple shooting. With r the chord length along the path (the unit
``core.topp`` solves in: |dq/dr| ~ 1), N stages (variables: their durations; their sum is T for
``jerk`` and ``energy``, minimised for ``time``), states (r, v = dr/dt, a = d2r/dt2) at the N+1
nodes and a constant path jerk j = d3r/dt3 on each stage, so r(t) is a cubic polynomial in t on
every stage and the stage map is exact: r' = r + v h + a h^2/2 + j h^3/6, v' = v + a h + j h^2/2,
a' = a + j h.

Segments: the stages are grouped into segments whose end nodes are pinned to knots of the path
and whose stages are of equal duration. A path piece that lasts at least MIN_PER_SEGMENT stages
(of TOPP-RA's time rescaled to T, at N stages in T) is a segment of its own; consecutive shorter
pieces are grouped into one segment until it lasts that long (``_group``). N_g stages per
segment, in proportion to its time: the stage count stays about N however many pieces the path
has (a task-space path has one per IK point).
Collocation points: K per stage, equally spaced from its start to its end (K = 3; for the jerk
objective or ``limits.jerk`` on grouped segments up to MAX_POINTS, so that each piece has about
POINTS_PER_PIECE of them: q''' steps at every knot of a cubic path). Every point is assigned a
path piece of its segment (first from the warm start); its q'(r), q''(r), q'''(r) are that
piece's exact polynomial (Taylor coefficients about its middle, from ``JointPath.bspline``) at the
state-dependent r, exact and differentiable (IPOPT gets exact Hessians). Where a solution moves a
point beyond its piece by more than ASSIGN_TOLERANCE of the piece's length, the point is
re-assigned and the problem re-solved (at most MAX_REASSIGN times per round); a segment of one
piece never needs that. The path-projected dynamics m(r), c(r), g(r) (tau = m a + c v^2 + g,
``RobotModel.path_dynamics``, Pinocchio, which has no CasADi bindings in the pip ``pin``) are
fitted per piece by a polynomial of degree ``DYNAMICS_DEGREE`` at Chebyshev points; so are, with
a frame speed limit (``limits.cartesian``, core.cartesian.FrameSpeedLimit), the squared frame
speeds per unit of r-speed |J_v(q) q'(r)|^2 and |J_w(q) q'(r)|^2, which make the frame speeds an
upper bound on v that depends on r only.
Joint quantities by the chain rule:
    qd = q' v,  qdd = q'' v^2 + q' a,  qddd = q''' v^3 + 3 q'' v a + q' j.
Constraints: every limit (joint velocity, acceleration, jerk, torque; frame speeds, as squared
ratios) at every collocation point, tightened to ``MARGINS`` of the limit (per stage);
v >= 0 at the nodes; r(0) = 0, r(T) = R; boundary path speeds; path acceleration 0 at rest ends
for ``jerk`` and ``time``, and for ``energy`` with ``limits.jerk`` (from rest, a jump of
acceleration is an infinite jerk).
Integrals by composite Simpson's rule on each stage. The solution is read as what it is, a
``JerkTimedTrajectory`` (s(t) cubic per stage). It is then checked densely by ``core.verify``;
where a limit is exceeded between the collocation points by more than its tolerance, the margins
of that quantity in the stages where it is exceeded are tightened by the excess (in all stages
when the last tightening did not reduce it) and the problem re-solved (at most ``MAX_ROUNDS``
rounds; ``MAX_ROUNDS_EXACT`` when every segment is one piece). If grouped segments give no
feasible trajectory, the problem is solved again with one segment per piece.

Warm start: the TOPP-RA solution rescaled uniformly in time to T (for ``time``: to 1.1 T_min);
re-solves start from the last solution and its multipliers (IPOPT warm start, ``WARM_OPTIONS``).
Derivatives for IPOPT are built per stage and scattered into place (see ``_solver``).

Solver control: IPOPT silent (print_level 0, sb yes, print_time off), at most ``MAX_ITER``
iterations and ``budget_s`` seconds of CPU time; a return status other than Solve_Succeeded /
Solved_To_Acceptable_Level raises ``SolverFailed`` with ``details["status"]`` the IPOPT status.

Reported figures (``figures``): the integrated weighted squared jerk (rad^2 / s^5) and energy
(N^2 m^2 s) by 4-point Gauss-Legendre quadrature on every smooth piece of a trajectory, from its
own samples (torques by RNEA), for the result and for the TOPP-RA solution stretched to T. The
TOPP-RA path acceleration steps at every grid point, so its joint jerk has impulses there and its
integrated squared jerk is infinite (reported as None); the integral inside its stages is
reported separately.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import make_interp_spline

from . import verify
from .errors import Infeasible, InvalidInput, SolverFailed
from .limits import Limits
from .paths import JointPath, chord_length_knots
from .topp import time_optimal
from .trajectory import JerkTimedTrajectory, Trajectory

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
FRAME_SPEEDS = ("cartesian_linear_velocity", "cartesian_angular_velocity")  # names as in core.verify
MAX_ROUNDS = 6  # solves with tightened margins, grouped layout (warm-started: cheap)
MAX_ROUNDS_EXACT = 3  # the same, one segment per piece
MAX_ITER = 3000
MIN_PER_SEGMENT = 3  # stages per segment at least
MAX_REASSIGN = 3  # re-solves per round for collocation points that moved to another path piece
ASSIGN_TOLERANCE = 0.02  # of a piece's length: a point this close outside its piece stays on it
DYNAMICS_DEGREE = 8  # polynomial degree of m, c, g per path piece
TIME_WARM_FACTOR = 1.1
# Re-solves from the last solution and its multipliers; the adaptive barrier update halves their
# IPOPT iterations (measured: 200-waypoint jerk-limited time 118 -> 65 in all, energy 90 -> 57).
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_strategy": "adaptive", "ipopt.mu_init": 1e-5,
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_bound_frac": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6, "ipopt.warm_start_slack_bound_frac": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6}
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
POINTS_PER_PIECE = 1  # collocation points per path piece at least, on average, in grouped segments
MAX_POINTS = 5  # collocation points per stage at most (beyond it, grouped segments get more stages)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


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


def _casadi():
    import casadi

    return casadi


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

    ca = _casadi()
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
    # acceleration zero there (see _problem_data); segments never span one.
    corners = np.asarray(getattr(path, "corners", ()), dtype=int)

    check_robot = robot if with_torque else None
    limited = tuple(q for q in ("velocity", "acceleration", "jerk", "torque") if getattr(limits, q) is not None)
    frame = frame_limit is not None
    rounds: list[tuple[int, float]] = []
    tally = [0, 0.0]  # IPOPT iterations and seconds, all solves

    per_piece = _PieceData(
        _piece_coefficients(path, scale),
        (0.5 * (path.breaks[:-1] + path.breaks[1:]) - s0) * scale,
        0.5 * np.diff(path.breaks) * scale,
        _dynamics_coefficients(path, scale, robot) if need_dyn else None,
        _frame_coefficients(path, scale, frame_limit) if frame_limit is not None else None,
    )

    def attempt(group: bool):
        # Segments of stages: a path piece long enough for MIN_PER_SEGMENT stages is a segment of its
        # own; consecutive short pieces are grouped into one. N_g stages per segment, in proportion
        # to TOPP-RA's time in it.
        T0 = TIME_WARM_FACTOR * t_min if T is None else T
        k = t_min / T0
        piece_t = np.diff(topp.break_times()) / k  # warm-start durations of the pieces (s)
        first = _group(piece_t, N, corners) if group else np.arange(piece_t.size + 1)
        seg_t = np.add.reduceat(piece_t, first[:-1])
        n_g = _allocate(N, seg_t)
        # Jerk (limited, or the objective) needs q''' of every piece, which steps at each knot of
        # a cubic path: more collocation points per stage there; else start, middle and end.
        jerky = objective == "jerk" or limits.jerk is not None
        n_g, K = _points(n_g, np.diff(first)) if jerky else (n_g, 3)
        seg = np.repeat(np.arange(n_g.size), n_g)
        layout = _Layout(n_g, seg, (path.breaks - s0) * scale, first, K)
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
        x0 = np.concatenate([np.column_stack([r, v, a]).ravel(), np.diff(a) / h0, h0])
        pieces = layout.assign(_point_positions(x0, layout))

        Ns = layout.stages
        margins = {q: np.full(Ns, m) for q, m in MARGINS.items()}  # per stage
        last: dict[str, float] = {}  # largest ratio per quantity, last round
        solver, raw, warm_solver = _solver(ca, Ns, path.dof, objective, limited, need_dyn, budget_s, frame, layout.points)
        warm = {"solver": warm_solver}
        for _ in range(MAX_ROUNDS if layout.grouped else MAX_ROUNDS_EXACT):
            # Every collocation point is evaluated on the piece assigned to it; where the solution
            # moves a point to another piece (only inside a segment of several pieces), re-solve.
            for _ in range(MAX_REASSIGN + 1):
                data = _problem_data(
                    per_piece.parameters(pieces), layout, limits, w, limited, T, t_min, margins, v_start, v_end,
                    rest_zero_acc, frame_limit, stops,
                )
                x, status, it, secs = _run(solver, raw, data, x0, warm)
                tally[0], tally[1] = tally[0] + it, tally[1] + secs
                _check_continuity(x, layout, status, tally[0])
                x0 = x
                moved = layout.assign(_point_positions(x, layout), pieces)
                if moved is pieces:
                    break
                rounds.append((Ns + 1, float(x[3 * (Ns + 1) + Ns :].sum())))
                pieces = moved
            traj = _trajectory(path, x, layout, scale, s0)
            rounds.append((traj.t.size, traj.duration))
            report = verify.check(traj, limits, check_robot)
            if report.feasible:
                break
            # Tighten the margins of the stages where a quantity exceeds its limit, by the excess;
            # where that did not reduce the excess (it lies between points that do not see it,
            # e.g. on a piece no point of a grouped stage is on), all stages of that quantity.
            target = 1.0 + 0.5 * report.tolerance
            for q, ratio in _stage_ratios(traj, limits, check_robot, frame_limit).items():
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
    group = bool(np.any(np.diff(_group(np.diff(topp.break_times()), N, corners)) > 1))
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


def _group(durations: np.ndarray, N: int, breaks=()) -> np.ndarray:
    """Segments of consecutive path pieces: the first piece of every segment and P at the end
    ((G+1,) indices). With warm-start piece durations (P,) and N stages of about equal duration h,
    a piece lasting at least MIN_PER_SEGMENT h is a segment alone; shorter neighbours are grouped
    until the group lasts that long (a short rest joins the last group). A segment always starts
    at each piece index in ``breaks`` (the path's corners, where the motion stops)."""
    P = durations.size
    breaks = set(int(b) for b in breaks)
    need = MIN_PER_SEGMENT * durations.sum() / N
    first, acc = [0], 0.0
    for p, d in enumerate(durations):
        if acc > 0 and (d >= need or p in breaks):  # a long piece stays alone; a corner ends a group
            first.append(p)
            acc = 0.0
        acc += d
        if acc >= need and p + 1 < P:
            first.append(p + 1)
            acc = 0.0
    if len(first) > 1 and acc < need and durations[first[-1]:].max() < need and first[-1] not in breaks:
        if durations[first[-2]:first[-1]].max() < need:  # do not add the rest to a long piece
            first.pop()
    return np.array(first + [P])


def _allocate(N: int, durations: np.ndarray) -> np.ndarray:
    """Stages per segment (G,): MIN_PER_SEGMENT each, the rest in proportion to the durations
    (largest remainders), summing to max(N, MIN_PER_SEGMENT G) so solvers can be reused across paths."""
    G = durations.size
    extra = max(N - MIN_PER_SEGMENT * G, 0)
    share = extra * durations / durations.sum()
    n_g = np.floor(share).astype(int)
    n_g[np.argsort(share - n_g)[::-1][: extra - n_g.sum()]] += 1
    return n_g + MIN_PER_SEGMENT


def _points(n_g: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, int]:
    """Collocation points per stage K (odd, 3 .. MAX_POINTS) so that every segment of several
    pieces has about POINTS_PER_PIECE points per piece, and the stages per segment, raised
    where even MAX_POINTS would give fewer: (n_g (G,), K). Segments of one piece: K = 3."""
    multi = pieces > 1
    if not multi.any():
        return n_g, 3
    need = POINTS_PER_PIECE * pieces[multi] / n_g[multi]  # intervals per stage
    K = int(max(min(2 * np.ceil(need.max() / 2) + 1, MAX_POINTS), 3))
    n_g = n_g.copy()
    n_g[multi] = np.maximum(n_g[multi], np.ceil(POINTS_PER_PIECE * pieces[multi] / (K - 1)).astype(int))
    return n_g, K


def _lambdas(K: int) -> np.ndarray:
    """K equally spaced collocation points of a stage, as fractions of its duration."""
    return np.linspace(0.0, 1.0, K)


def _simpson(K: int) -> np.ndarray:
    """Composite Simpson weights (K,) on K (odd) equally spaced points of [0, 1]."""
    w = np.ones(K)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return w / (3.0 * (K - 1))


@dataclass(frozen=True)
class _Layout:
    """Stages per segment ``n_g`` (G,), the segment of every stage ``seg`` (N,), knots in r
    (P+1,), the first path piece of every segment and P at the end ``first`` (G+1,)."""

    n_g: np.ndarray
    seg: np.ndarray
    knots_r: np.ndarray
    first: np.ndarray
    points: int = 3  # collocation points per stage (odd)

    @property
    def grouped(self) -> bool:
        return bool(np.any(np.diff(self.first) > 1))

    @property
    def stages(self) -> int:
        return int(self.seg.size)

    @property
    def bounds(self) -> np.ndarray:
        """Node indices (G+1,) at which the path passes the knots that end segments."""
        return np.concatenate(([0], np.cumsum(self.n_g)))

    def assign(self, r: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """The path piece (N, K) of every collocation point at r (N, K), within its stage's
        segment. With ``current``: ``current`` itself when no point lies beyond its piece by more
        than ``ASSIGN_TOLERANCE`` of the piece's length (there the piece's polynomial still gives
        the path's one-sided values at the knot to that accuracy), else the new assignment."""
        lo = self.first[self.seg][:, None]
        hi = self.first[self.seg + 1][:, None] - 1
        p = np.clip(np.searchsorted(self.knots_r, r, side="right") - 1, lo, hi)
        if current is None:
            return p
        length = np.diff(self.knots_r)[current]
        out = np.maximum(self.knots_r[current] - r, r - self.knots_r[current + 1])
        return current if (out <= ASSIGN_TOLERANCE * length).all() else p


@dataclass(frozen=True)
class _PieceData:
    """Per path piece: Taylor coefficients (P, n, 6), centres and half widths in r (P,), fits of
    m, c, g (P, 3n, D+1) and of the squared frame speeds (P, 2, D+1) (None when not needed)."""

    coeffs: np.ndarray
    centres: np.ndarray
    half: np.ndarray
    dyn: np.ndarray | None
    frame: np.ndarray | None

    def parameters(self, pieces: np.ndarray) -> list[np.ndarray]:
        """The stage parameters of ``_stage_function`` for the point pieces (N, K), each as a
        matrix whose columns are the N stages' blocks (how a mapped CasADi Function takes them)."""
        N, K = pieces.shape
        n, D1 = self.coeffs.shape[1], DYNAMICS_DEGREE + 1

        def blocks(per_piece, rows, cols):
            if per_piece is None:
                return np.zeros((rows, K * cols * N))
            return per_piece[pieces].transpose(2, 0, 1, 3).reshape(rows, K * cols * N)

        return [
            blocks(self.coeffs, n, 6),
            self.centres[pieces].T,
            blocks(self.dyn, 3 * n, D1),
            self.half[pieces].T,
            blocks(self.frame, 2, D1),
        ]


def _stage_ratios(traj: JerkTimedTrajectory, limits: Limits, robot, frame_limit) -> dict[str, np.ndarray]:
    """Per stage (N,), the largest ratio |value| / limit of every limited quantity on the dense
    samples of ``core.verify`` (and, where the trajectory has them, its exact extremes)."""
    t = verify.check_times(traj)
    data = traj.evaluate_with_torques(t, robot if limits.torque is not None else None, jerk=limits.jerk is not None)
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
        if limit is None or values is None:
            continue
        out[q] = per_stage(t, (np.abs(values) / limit).max(axis=1))
        if q in verify.ORDERS and hasattr(traj, "peaks"):
            peak_t, peak_j, peak_v = traj.peaks(verify.ORDERS[q])
            if peak_t.size:
                out[q] = np.maximum(out[q], per_stage(peak_t, np.abs(peak_v) / limit[peak_j]))
    if frame_limit is not None:
        speeds = frame_limit.speeds(data.positions, data.velocities) / frame_limit.bounds
        for col, q in enumerate(FRAME_SPEEDS):
            out[q] = per_stage(t, speeds[:, col])
    return out


def _point_positions(x: np.ndarray, layout: _Layout) -> np.ndarray:
    """r (N, K) at the collocation points ``_lambdas`` of every stage, from the decision vector."""
    N = layout.stages
    X = x[: 3 * (N + 1)].reshape(N + 1, 3)
    j = x[3 * (N + 1) : 3 * (N + 1) + N, None]
    tau = x[3 * (N + 1) + N :, None] * _lambdas(layout.points)
    r, v, a = X[:-1, 0:1], X[:-1, 1:2], X[:-1, 2:3]
    return r + v * tau + a * tau**2 / 2 + j * tau**3 / 6


def _piece_coefficients(path: JointPath, scale: float) -> np.ndarray:
    """Taylor coefficients (P, n, 6) of every path piece about its middle, in r units:
    q(r) = sum_m C[p, :, m] (r - r_mid)^m on piece p (exact: the pieces are of degree <= 5)."""
    mids = 0.5 * (path.breaks[:-1] + path.breaks[1:])
    b = path.bspline()
    out = np.zeros((mids.size, path.dof, 6))
    fact = 1.0
    for m in range(6):
        fact *= max(m, 1)
        if m <= b.k:
            d = path(mids, m)  # orders 0..5 (scipy gives no 4th derivative of a C2 BSpline)
            out[:, :, m] = d / fact / scale**m
    return out


def _point_function(ca, n: int, dynamics: bool):
    """CasADi Function (r, v, a, j, C (n x 6), r_mid, Cd (3n x D+1), half_width) ->
    (qd, qdd, qddd[, tau]), each n x 1, in r units (SX: polynomials only)."""
    r, v, a, j, rc, hw = (ca.SX.sym(x) for x in ("r", "v", "a", "j", "rc", "hw"))
    C = ca.SX.sym("C", n, 6)
    Cd = ca.SX.sym("Cd", 3 * n, DYNAMICS_DEGREE + 1)
    d = r - rc
    q1 = sum(m * C[:, m] * d ** (m - 1) for m in range(1, 6))
    q2 = sum(m * (m - 1) * C[:, m] * d ** (m - 2) for m in range(2, 6))
    q3 = sum(m * (m - 1) * (m - 2) * C[:, m] * d ** (m - 3) for m in range(3, 6))
    outs = [q1 * v, q2 * v**2 + q1 * a, q3 * v**3 + 3 * q2 * v * a + q1 * j]
    if dynamics:
        xd = d / hw
        mcg = sum(Cd[:, i] * xd**i for i in range(DYNAMICS_DEGREE + 1))
        outs.append(mcg[:n] * a + mcg[n : 2 * n] * v**2 + mcg[2 * n :])
    return ca.Function("point", [r, v, a, j, C, rc, Cd, hw], outs)


def _dynamics_coefficients(path: JointPath, scale: float, robot) -> np.ndarray:
    """Per path piece, m, c, g (stacked, 3n) as polynomials of degree ``DYNAMICS_DEGREE`` in
    x = (r - r_mid) / half_width: coefficients (P, 3n, D+1), a least-squares fit to Pinocchio's
    path dynamics at 2 (D+1) Chebyshev points of the piece (inside a piece the path is one
    polynomial, so m, c, g are analytic there and the fit converges fast)."""
    return _piece_fit(path, scale, lambda q, d1, d2: np.hstack(robot.path_dynamics(q, d1, d2)))


def _frame_coefficients(path: JointPath, scale: float, frame_limit) -> np.ndarray:
    """Per path piece, the squared linear and angular speed of the limited frame per unit of
    r-speed, |J_v(q) q'(r)|^2 and |J_w(q) q'(r)|^2 (Pinocchio), fitted like ``_dynamics_coefficients``:
    (P, 2, D+1). Squared, so the fit is of an analytic function even where a speed passes zero;
    the frame speeds are then sqrt(rate2) |r_dot|, an upper bound on r_dot that depends on r only."""
    return _piece_fit(path, scale, lambda q, d1, d2: frame_limit.speeds(q, d1) ** 2)


def _piece_fit(path: JointPath, scale: float, fn) -> np.ndarray:
    """Least-squares polynomial fit (P, m, D+1) in x = (r - r_mid) / half_width per path piece of
    ``fn(q, q'(r), q''(r)) -> (K, m)`` sampled at 2 (D+1) Chebyshev points of every piece."""
    D = DYNAMICS_DEGREE
    x = np.cos(np.pi * (np.arange(2 * (D + 1)) + 0.5) / (2 * (D + 1)))
    mids, half = 0.5 * (path.breaks[:-1] + path.breaks[1:]), 0.5 * np.diff(path.breaks)
    s = (mids[:, None] + half[:, None] * x).ravel()
    per_r = 1.0 / scale
    y = np.asarray(fn(path(s, 0), path(s, 1) * per_r, path(s, 2) * per_r**2)).reshape(mids.size, x.size, -1)
    V = np.vander(x, D + 1, increasing=True)
    return np.stack([np.linalg.lstsq(V, y[p], rcond=None)[0].T for p in range(mids.size)])


def _stage_function(ca, point, n: int, limited: list[str], objective: str, frame: bool = False, K: int = 3):
    """One stage as a CasADi Function (SX inside, mapped over the stages by ``_build``):
    (x_k (3), x_k+1 (3), j, h, C, r_mid, Cd, half_width, Cf (2 x D+1), inverse limits (n x len(limited)),
    weights (n), inverse squared frame speed limits (2)) ->
    (continuity residual (3), limit ratios at the start, middle and end (3 (n len(limited) [+ 2])),
    Simpson integral of the objective's integrand over the stage). With ``frame`` the ratios of a
    point end with the squared frame speed ratios rate2(r) r_dot^2 / limit^2 (Cf: ``_frame_coefficients``)."""
    xk, xk1 = ca.SX.sym("xk", 3), ca.SX.sym("xk1", 3)
    j, h = ca.SX.sym("j"), ca.SX.sym("h")
    D1 = DYNAMICS_DEGREE + 1
    C = ca.SX.sym("C", n, 6 * K)
    Cd = ca.SX.sym("Cd", 3 * n, D1 * K)
    Cf = ca.SX.sym("Cf", 2, D1 * K)
    rcs, hws = ca.SX.sym("rc", K), ca.SX.sym("hw", K)
    inv = ca.SX.sym("inv", n, max(len(limited), 1))
    wt = ca.SX.sym("w", n)
    invf = ca.SX.sym("invf", 2)
    r, v, a = xk[0], xk[1], xk[2]
    ratios, f = [], []
    for i_pt, lam in enumerate(_lambdas(K)):
        tau = lam * h
        Ci, Cdi = C[:, 6 * i_pt : 6 * i_pt + 6], Cd[:, D1 * i_pt : D1 * (i_pt + 1)]
        Cfi, rc, hw = Cf[:, D1 * i_pt : D1 * (i_pt + 1)], rcs[i_pt], hws[i_pt]
        rl = r + v * tau + a * tau**2 / 2 + j * tau**3 / 6
        vl = v + a * tau + j * tau**2 / 2
        al = a + j * tau
        outs = dict(zip(("velocity", "acceleration", "jerk", "torque"), point(rl, vl, al, j, Ci, rc, Cdi, hw)))
        ratios += [outs[q] * inv[:, i] for i, q in enumerate(limited)]
        if frame:
            xf = (rl - rc) / hw
            rate2 = sum(Cfi[:, i] * xf**i for i in range(D1))
            ratios.append(rate2 * vl**2 * invf)
        if objective == "jerk":
            f.append(ca.dot(wt, outs["jerk"] ** 2))
        elif objective == "energy":
            f.append(ca.dot(wt, outs["torque"] ** 2))
        if i_pt == K - 1:
            cont = xk1 - ca.vertcat(rl, vl, al)
    integral = h * sum(float(c) * fi for c, fi in zip(_simpson(K), f)) if f else ca.SX(0)
    ins = [xk, xk1, j, h, C, rcs, Cd, hws, Cf, inv, wt, invf]
    return ca.Function("stage", ins, [cont, ca.vertcat(*ratios), integral])


_SOLVERS: dict[tuple, tuple] = {}  # structure -> (IPOPT solver, raw objective Function); per process
_SOLVER_CACHE = 8


def _solver(
    ca, N: int, n: int, objective: str, limited: tuple[str, ...], dynamics: bool, budget: float | None,
    frame: bool = False, K: int = 3,
):
    """The IPOPT solver of one problem structure, cached per process; all data enter as parameters.

    Decision vector x: (r, v, a) per node (column-major 3 x (N+1)), j per stage, h per stage.
    Parameters p: C (n x 6N), r_mid (N), Cd (3n x (D+1)N), half_width (N), Cf (2 x (D+1)N),
    inverse limits (n x L N), weights (n x N), inverse squared frame speed limits (2 x N),
    same-piece mask (N-1), objective scale. ``frame``: the frame speed ratios are constrained.

    The NLP is a sum of stages, each depending on its own 8 variables z_k = (x_k, x_k+1, j_k, h_k).
    So the derivatives IPOPT needs are built per stage (SX, a few thousand operations), mapped
    over the stages and scattered into place with constant sparse matrices: building them for
    the whole problem at once instead costs seconds (about a million SX operations at N = 60).
    """
    key = (N, n, objective, limited, dynamics, budget, MAX_ITER, frame, K)
    if key in _SOLVERS:
        return _SOLVERS[key]
    L = max(len(limited), 1)
    stage = _stage_function(ca, _point_function(ca, n, dynamics), n, list(limited), objective, frame, K)
    R = stage.size1_out(1)  # limit ratios per stage
    pk = [stage.sx_in(i) for i in range(4, stage.n_in())]
    z = ca.SX.sym("z", 8)
    cont, ratios, integral = stage(z[0:3], z[3:6], z[6], z[7], *pk)
    e = ca.vertcat(cont, ratios)
    lf, le = ca.SX.sym("lf"), ca.SX.sym("le", 3 + R)
    f_e = ca.Function("stage_jac", [z, *pk], [e, ca.jacobian(e, z)])
    f_i = ca.Function("stage_grad", [z, *pk], [integral, ca.gradient(integral, z)])
    f_h = ca.Function("stage_hess", [z, *pk, lf, le], [ca.hessian(lf * integral + ca.dot(le, e), z)[0]])

    nx = 3 * (N + 1) + 2 * N
    D1 = DYNAMICS_DEGREE + 1
    shapes = [(n, 6 * K * N), (K, N), (3 * n, D1 * K * N), (K, N), (2, D1 * K * N), (n, L * N), (n, N), (2, N),
              (1, N - 1), (1, 1)]
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", sum(a * b for a, b in shapes))
    parts, o = [], 0
    for a, b in shapes:
        parts.append(ca.reshape(p[o : o + a * b], a, b))
        o += a * b
    data, mask, fscale = parts[:8], parts[8], parts[9]
    X = ca.reshape(x[: 3 * (N + 1)], 3, N + 1)
    U, H = x[3 * (N + 1) : 3 * (N + 1) + N].T, x[3 * (N + 1) + N :].T
    Z = ca.vertcat(X[:, :-1], X[:, 1:], U, H)  # 8 x N

    # Scatter matrices: A (nx x 8N) places z_k; Prow orders the stage rows as g does
    # (all continuity rows first, then all limit ratios).
    k = np.arange(N)[:, None]
    zcols = np.hstack([3 * k + np.arange(6), 3 * (N + 1) + k, 3 * (N + 1) + N + k]).ravel()
    A = ca.DM(ca.Sparsity.triplet(nx, 8 * N, zcols.tolist(), list(range(8 * N))), 1.0)
    rows = np.hstack([3 * k + np.arange(3), 3 * N + R * k + np.arange(R)]).ravel()
    Prow = ca.DM(ca.Sparsity.triplet((3 + R) * N, (3 + R) * N, rows.tolist(), list(range((3 + R) * N))), 1.0)

    E, JE = f_e.map(N)(Z, *data)
    lin = ca.vertcat(ca.vec(mask * (H[1:] - H[:-1])), ca.sum2(H))  # linear in x
    g = ca.vertcat(ca.mtimes(Prow, ca.vec(E)), lin)
    jac_g = ca.vertcat(ca.mtimes(ca.mtimes(Prow, ca.diagcat(*ca.horzsplit(JE, 8))), A.T), ca.jacobian(lin, x))
    I, GI = f_i.map(N)(Z, *data)
    raw = ca.sum2(H) if objective == "time" else ca.sum2(I)
    f = fscale * raw
    grad_f = ca.gradient(f, x) if objective == "time" else fscale * ca.mtimes(A, ca.vec(GI))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    LE = ca.reshape(ca.mtimes(Prow.T, lam_g[: (3 + R) * N]), 3 + R, N)
    HZ = f_h.map(N)(Z, *data, lam_f * fscale, LE)
    hess = ca.mtimes(ca.mtimes(A, ca.diagcat(*ca.horzsplit(HZ, 8))), A.T)
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": MAX_ITER,
        "ipopt.tol": 1e-9,
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac_g]),
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad_f]),
        "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(hess)]),
    }
    if budget is not None:
        opts["ipopt.max_cpu_time"] = float(budget)
    nlp = {"x": x, "p": p, "f": f, "g": g}
    solver = ca.nlpsol("optimal", "ipopt", nlp, opts)
    # Re-solves (points moved to another piece, tightened margins) start from the last solution
    # and its multipliers, close to the barrier's end (``WARM_OPTIONS``).
    warm: list = []  # built on the first re-solve (a one-solve problem never needs it)

    def warm_solver():
        if not warm:
            warm.append(ca.nlpsol("optimal_warm", "ipopt", nlp, {**opts, **WARM_OPTIONS}))
        return warm[0]

    entry = (solver, ca.Function("raw", [x, p], [raw]), warm_solver)
    if len(_SOLVERS) >= _SOLVER_CACHE:
        _SOLVERS.pop(next(iter(_SOLVERS)))
    _SOLVERS[key] = entry
    return entry


def _problem_data(
    params, layout: _Layout, limits: Limits, w, limited, T, t_min, margins, v_start, v_end, rest_zero_acc,
    frame_limit=None, stops=(),
):
    """Parameter vector (without the objective scale) and bounds of the NLP of ``_solver``."""
    N = layout.stages
    n = w.size
    inv = np.zeros((n, 1))  # 1 / limit per joint and limited quantity; 0 where unlimited
    if limited:
        inv = np.column_stack([1.0 / getattr(limits, q) for q in limited])
    mask = (layout.seg[1:] == layout.seg[:-1]).astype(float)[None, :]  # stages of one segment: equal h
    invf = np.zeros((2, 1))  # 1 / frame speed limit^2 (linear, angular); 0 where unlimited
    bound = [np.repeat(margins[q][:, None], n, axis=1) for q in limited]  # (N, n) each: per stage
    if frame_limit is not None:
        invf = (1.0 / frame_limit.bounds**2)[:, None]
        bound += [margins[q][:, None] ** 2 for q in FRAME_SPEEDS]  # the ratios are squared
    data = (*params, np.tile(inv, (1, N)), np.tile(w[:, None], (1, N)), np.tile(invf, (1, N)), mask)
    p = np.concatenate([np.asarray(a, float).ravel(order="F") for a in data])  # CasADi vec: column-major
    bound = np.tile(np.hstack(bound), (1, layout.points)).ravel() if bound else np.zeros(0)
    total = (0.0, np.inf) if T is None else (T, T)
    lbg = np.concatenate([np.zeros(3 * N), -bound, np.zeros(N - 1), [total[0]]])
    ubg = np.concatenate([np.zeros(3 * N), bound, np.zeros(N - 1), [total[1]]])

    inf = np.inf
    G = layout.n_g.size
    nodes_seg = np.concatenate((layout.seg, [G - 1]))
    lo = layout.knots_r[layout.first[nodes_seg]].copy()
    hi = layout.knots_r[layout.first[nodes_seg + 1]].copy()
    lo[layout.bounds] = hi[layout.bounds] = layout.knots_r[layout.first]  # pinned at segment ends
    lbx = np.column_stack([lo, np.zeros(N + 1), np.full(N + 1, -inf)])
    ubx = np.column_stack([hi, np.full(N + 1, inf), np.full(N + 1, inf)])
    lbx[0, 1] = ubx[0, 1] = v_start
    lbx[-1, 1] = ubx[-1, 1] = v_end
    if rest_zero_acc and v_start == 0:
        lbx[0, 2] = ubx[0, 2] = 0.0
    if rest_zero_acc and v_end == 0:
        lbx[-1, 2] = ubx[-1, 2] = 0.0
    # At a corner the path acceleration is 0 too, whatever the objective: the node's acceleration is
    # shared by the stage arriving (it must brake, a <= 0) and the one leaving (a >= 0); any other
    # value makes s_dot negative inside one of them, and the motion overshoots the corner.
    stops = np.asarray(stops, dtype=int)
    lbx[stops, 1:] = ubx[stops, 1:] = 0.0
    return {
        "p": p,
        "lbx": np.concatenate([lbx.ravel(), np.full(N, -inf), np.full(N, 1e-6 * t_min / N)]),
        # a stage may last up to the whole fixed T (duration = 1e4 s is a valid request)
        "ubx": np.concatenate([ubx.ravel(), np.full(N, inf), np.full(N, max(100.0 * t_min, T or 0.0))]),
        "lbg": lbg,
        "ubg": ubg,
    }


def _run(solver, raw, data, x0, warm=None):
    """Solve with IPOPT from x0: (solution, return status, iterations, seconds); SolverFailed if not solved.

    ``warm``: a dict carried from solve to solve of one problem: empty at first; then the
    multipliers and objective scale of the last solve, and the next solve starts from them
    with the warm-start solver ``warm["solver"]()``."""
    warm = {} if warm is None else warm
    if "lam_g" in warm:
        fscale = warm["fscale"]
        p = np.append(data["p"], fscale)
        t0 = time.perf_counter()
        solver = warm["solver"]()
        sol = solver(x0=x0, p=p, lbx=data["lbx"], ubx=data["ubx"], lbg=data["lbg"], ubg=data["ubg"],
                     lam_x0=warm["lam_x"], lam_g0=warm["lam_g"])
    else:
        f0 = abs(float(raw(x0, np.append(data["p"], 1.0))))
        fscale = 1.0 / f0 if f0 > 0 else 1.0  # objective ~1 at the warm start
        p = np.append(data["p"], fscale)
        t0 = time.perf_counter()
        sol = solver(x0=x0, p=p, lbx=data["lbx"], ubx=data["ubx"], lbg=data["lbg"], ubg=data["ubg"])
    secs = time.perf_counter() - t0
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", 0))
    if status not in ACCEPTED:
        raise SolverFailed(
            f"IPOPT stopped with status {status} after {iters} iterations ({secs:.3g} s): no trajectory "
            "is returned. Near the minimum time the smooth objectives need more stages than the "
            "default (gridpoints) or more time (duration, time_factor); a jerk limit far below "
            "what the path needs has the same effect",
            field=("objective",),
            status=status,
            iterations=iters,
        )
    if "solver" in warm:
        warm.update(fscale=fscale, lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel())
    return np.asarray(sol["x"]).ravel(), status, iters, secs


CONTINUITY_TOLERANCE = 1e-7  # relative to each state's largest magnitude (and 1)


def _check_continuity(x, layout: _Layout, status: str, iterations: int) -> None:
    """SolverFailed when the stages do not join: IPOPT accepts (Solved_To_Acceptable_Level) with a
    constraint violation up to 1e-2, and the dense check, which looks at limits, would not see the
    jump of position, speed or acceleration at a node that such a violation means."""
    N = layout.stages
    X = x[: 3 * (N + 1)].reshape(N + 1, 3)
    j = x[3 * (N + 1) : 3 * (N + 1) + N]
    h = x[3 * (N + 1) + N :]
    r, v, a = X[:-1].T
    end = np.column_stack([r + v * h + a * h**2 / 2 + j * h**3 / 6, v + a * h + j * h**2 / 2, a + j * h])
    jump = np.abs(end - X[1:]).max(axis=0) / (1.0 + np.abs(X).max(axis=0))
    if jump.max() > CONTINUITY_TOLERANCE:
        raise SolverFailed(
            f"IPOPT stopped with status {status} after {iterations} iterations, but its stages do not "
            f"join (relative jump {jump.max():.2g} of {('position', 'speed', 'acceleration')[int(np.argmax(jump))]} "
            "at a node): no trajectory is returned; more gridpoints or more time may help",
            field=("objective",),
            status="discontinuous",
            ipopt_status=status,
            jump=float(jump.max()),
        )


def _trajectory(path: JointPath, x, layout: _Layout, scale, s0) -> JerkTimedTrajectory:
    N = layout.stages
    X = x[: 3 * (N + 1)].reshape(N + 1, 3)
    U = x[3 * (N + 1) : 3 * (N + 1) + N]
    t = np.concatenate(([0.0], np.cumsum(x[3 * (N + 1) + N :])))
    return JerkTimedTrajectory(
        path, t, s0 + X[:, 0] / scale, np.maximum(X[:, 1], 0.0) / scale, X[:, 2] / scale, U / scale
    )


def figures(trajectory: Trajectory, robot, weights: np.ndarray, duration: float | None = None) -> dict:
    """Integrated weighted squared jerk (rad^2/s^5) and, with a robot, energy (N^2 m^2 s).

    ``duration``: evaluate ``trajectory`` stretched uniformly in time to that duration.
    4-point Gauss-Legendre on every smooth piece (``breakpoints``). A trajectory whose path
    acceleration steps (``PathTrajectory``) has impulsive jerk: its ``squared_jerk`` is None
    and ``squared_jerk_inside_stages`` the integral between the steps.
    """
    base = trajectory.duration
    T = base if duration is None else float(duration)
    k = base / T  # base time per stretched time
    pieces = trajectory.breakpoints()
    if pieces.size < 2:
        pieces = np.array([0.0, base])
    a, b = pieces[:-1] / k, pieces[1:] / k
    keep = b > a
    a, b = a[keep], b[keep]
    t = ((a + b)[:, None] + (b - a)[:, None] * _GL_X) / 2
    wq = ((b - a)[:, None] / 2 * _GL_W).ravel()
    smp = trajectory.evaluate(t.ravel() * k)
    qd, qdd, qddd = smp.velocities * k, smp.accelerations * k**2, smp.jerks * k**3
    sq_jerk = float(wq @ (qddd**2 @ weights))
    out: dict = {"duration": T}
    if isinstance(trajectory, JerkTimedTrajectory):
        out["squared_jerk"] = sq_jerk
    else:
        out["squared_jerk"] = None
        out["squared_jerk_inside_stages"] = sq_jerk
    if robot is not None:
        tau = robot.inverse_dynamics(smp.positions, qd, qdd)
        out["energy"] = float(wq @ (tau**2 @ weights))
    return out
