"""Sequential linear programming on one grid: the jerk-limited minimum time of a ``Model``.

A trust-region SLP with an exact l1 penalty (the classical sequential convex programming of
Debrouwere et al. 2013, with LPs). Each iteration k solves an LP (HiGHS, warm-started from the
last basis, its acceleration, torque and jerk rows lazy: HiGHS holds those active in the last
basis and gets the others only where its answer violates them, so the answer is the whole LP's
on ~3% of its rows; ``core.jerk.lp``) about the iterate z_k:

    min  g_k . z + MU T_0 sum_i sigma_i         g_k = dT/dz at z_k (T is convex in z)
    s.t. the stage relations to first order about z_k (``Model.equalities_linearised``),
         x_k / (1 + delta_p) <= x(point) <= x_k (1 + delta_p), under the speed limits (the trust region),
         acceleration and torque rows (linear, exact),
         |jerk ratio to first order about z_k| <= margin_i + sigma_i,  sigma_i >= 0 per stage i.

The jerk (v = sqrt(x) times a linear term plus q' (a_i+1 - a_i) / h(z)) is linearised exactly
(value and gradient at z_k; ``Model.jerk_linearised``), so its error over a step is second order
in the step. A step is kept by a filter (Fletcher & Leyffer) on the pair (T, h), h the
infeasibility: the stages' true excess of the jerk over its margins (``Model.violation``) plus the
stage relations' residuals (``Model.residuals``): it is kept when no earlier pair (the filter's,
and the current one) is better in both, and, when the time decides the step (h small against the
predicted time gain), when it gives at least ``ACCEPT`` of that gain. A rejected step quarters the
trust region; a kept step at its edge that achieved ``EXPAND`` of the predicted merit decrease
doubles it. Each point's trust region delta_p is delta times the point's own factor
(``adapted_move_limits``, the adaptive move limits of SLP in structural optimisation): a kept step
that moves its x back against the last kept step's direction (by more than ``SETTLED`` of its trust
region each time; a smaller move has no direction) multiplies the factor by ``REVERSAL``, one that
moves it on the same way doubles it, up to 1 (steps that restore the rows or polish leave factors
and directions as they were; the trust region's expansion reads the largest move against delta). An
LP's answer is a vertex, and where the optimum is none the iterates alternate about it: on the
bench's 200-waypoint blended path at 50 rad/s^3 the fine solve's kept steps alternated true
infeasibility 0.108 / 0.202 for 38 LPs at trust region 0.2 and ended unconverged; with move limits
it converged in 31. An infeasible LP with factors under 1 is solved again with all of them 1 (the
common trust region holds the smaller ones), and so is one whose predicted gain is convergence
(below), but for the last LP of the budget: the gain within the common trust region decides (on 30
200-waypoint requests 21 converged, 20 without it). A start outside the linear rows (a round's
tighter margins) is restored by the first step, kept without the test; where the first LP of a warm
start (trust region under ``DELTA0``) is infeasible, it is solved again within ``DELTA0``, and where
an LP is still infeasible the iteration restarts from ``start``, once (under the common trust
region's bound; its own infeasibility now bounds the steps' ``h_max``); a restart that ends
unconverged and worse than the iterate it left (more stages it cannot time, then infeasible where
that was feasible, then slower or more infeasible; an iterate outside the linear rows is infeasible)
answers that iterate. The iteration stops, converged, with the jerk within ``VIOLATION``, the stage
relations within ``CONSISTENCY`` and every stage one the trajectory can time (``Model.unreachable``:
the LP does not model it, so an iterate that keeps such a stage runs to the end of its budget, not
converged), when the LP predicts less than ``TOLERANCE`` of T (scaled down with a trust region under
``DELTA_CHECK``) or when the last ``STALL_STEPS`` kept iterates' times are within ``TOLERANCE`` of T
(an LP sees a gain in proportion to its trust region where the optimum is no vertex of it, so the
first test alone can take many small steps); when the trust region falls under ``DELTA_MIN``, at an
infeasible LP after the restart (the LP's rows at z_k do not depend on the trust region, whose
feasible sets are nested: every smaller one is infeasible too), or after the iteration budget (then
up to ``POLISH`` LPs in a small trust region restore the stage relations, so that the trajectory of
the answer has no jumps).

(Freezing v and 1 / h at an iterate or a bound instead, as this module did before, drops their
gradients: the LP then models the jerk to first order wrong, its iterates alternated (a 60-waypoint
blended Panda path at jerk 200 went 5.1 -> 6.9 -> 14 -> 30 s over its rounds) and, frozen at a bound
with a floor under x, its first LP could be infeasible.)

``start``: the first iterate on a grid from nothing but an upper bound on x: the LP of the
acceleration, torque and speed rows and the jerk's own path term |q' (a_i+1 - a_i)| / h <= J with h
at least d / sqrt(bound) (linear, conservative), maximising sum x / bound: no stop inside the path is
preferred, and the linear rows hold from the first iteration.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..budget import Deadline
from ..errors import OutOfTime, SolverFailed
from .lp import LPFailed, LPTimeLimit, WarmLP
from .model import FRACTIONS, Model

logger = logging.getLogger(__name__)

MU = 1.0  # the price of a unit excess jerk ratio of a stage, in units of the start's duration
DELTA0 = 0.5  # the first trust region, relative on x
DELTA_MIN = 1e-6
DELTA_MAX = 4.0
ACCEPT = 0.1  # of the predicted time decrease, the least a step the time decides achieves
TOLERANCE = 1e-4  # of T: a predicted gain below it, or kept times within it, is convergence (feasible)
MAX_ITERATIONS = 40
CONSISTENCY = 1e-7  # of the largest x: the stage relations' residual at the answer, at most
VIOLATION = 1e-4  # the largest stage excess of the jerk ratio over its margin a converged answer has
HARD = 1e-4  # a linear row (over its limit) this far outside at z: the LP restores it, its step is kept
GAMMA = 1e-5  # the filter envelope
H_MAX = 1.0  # a kept step is at most 10x as infeasible as the start, or this
EXPAND = 0.5  # of the predicted merit decrease: a kept step at the trust region achieving this doubles it
DELTA_CHECK = 0.05  # convergence at a smaller trust region asks a proportionally smaller predicted gain
POLISH = 4  # LPs past the iteration budget that only restore the stage relations (a trajectory without jumps)
POLISH_DELTA = 1e-3  # their trust region
STALL_STEPS = 4  # kept iterates whose times within tolerance of each other (feasible) are convergence
REVERSAL = 0.5  # a point whose x a kept step moves back against the last one's direction: its factor times this
SETTLED = 0.25  # of a point's trust region: a move of its x smaller than this has no direction
X_REFERENCE = 1e-9  # of the largest x: a point slower than this may still grow by delta of it


@dataclass
class ScpResult:
    """z (2 (N+1),) of the answer, its duration (s), the durations of the start and of the kept
    iterates (a restart's start and a given-back iterate too; not a last one that converged by
    stalling), LP seconds, LPs solved, its largest stage excess of the jerk over its margin and
    whether the iteration converged."""

    z: np.ndarray
    duration: float
    durations: list[float] = field(default_factory=list)
    lp_seconds: float = 0.0
    lps: int = 0
    violation: float = 0.0
    converged: bool = False


class _LPMatrix:
    """The matrix of ``solve``'s LPs in z and the slacks (2 (N+1) + N columns), in CSR: the stage
    relations, ``Model.row_matrix``, the jerk rows less their stage's slack, the jerk rows plus it.
    Its structure is the same for every LP on a model (every row on its stage's columns), so it is
    built once and each LP fills in the values (stacking four sparse blocks was ~5 ms of every LP
    on a 60-waypoint path)."""

    def __init__(self, model: Model):
        N, nz = model.N, 2 * (model.N + 1)
        self.row_matrix = model.row_matrix
        stage = np.repeat(np.arange(N), FRACTIONS.size * model.path.dof)
        jerk = np.column_stack([model.cols[stage], nz + stage]).ravel()  # (sorted: the slack's column last)
        self.jerk_count = stage.size
        self.indices = np.concatenate([model.cols.ravel(), self.row_matrix.indices, jerk, jerk]).astype(np.int32)
        counts = np.concatenate([np.full(N, 4), np.diff(self.row_matrix.indptr), np.full(2 * stage.size, 5)])
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        for shared in (self.indices, self.indptr):  # every LP's matrix holds them
            shared.flags.writeable = False
        self.shape = (counts.size, nz + N)

    def of(self, G_eq: np.ndarray, A_jerk: np.ndarray) -> sp.csr_matrix:
        """The LP's matrix for the relations' coefficients ``G_eq`` (N, 4) and the jerk's ``A_jerk``
        (N, F, n, 4), each on its stage's columns (``Model.cols``)."""
        J = A_jerk.reshape(self.jerk_count, 4)
        one = np.ones((self.jerk_count, 1))
        data = np.concatenate([G_eq.ravel(), self.row_matrix.data, np.hstack([J, -one]).ravel(),
                               np.hstack([J, one]).ravel()])
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)


def _failed(exc: LPFailed) -> SolverFailed:
    return SolverFailed(
        f"the LP of the jerk-limited minimum time has no solution ({exc.status}): no trajectory "
        "is returned; looser limits or other boundary speeds may help",
        field=("limits", "jerk"), status="lp-" + exc.status,
    )


def _out_of_time(model: Model, deadline: Deadline) -> OutOfTime:
    fewer = "fewer waypoints, " if model.path.waypoints.shape[0] > 2 else ""
    return deadline.exceeded(
        f"the jerk-limited minimum time ran out of its time budget of {deadline.budget_s:g} s in its LPs on "
        f"{model.N} stages: use {fewer}a larger limits.jerk, no limits.jerk, or a larger time budget "
        "(TOPP_SOLVE_TIMEOUT_S)", field=("gridpoints",), stages=model.N)


def _lp_seconds(model: Model, deadline: Deadline | None) -> float | None:
    """The wall seconds the next LP may take (None: HiGHS's own limit); out of time: OutOfTime."""
    if deadline is None:
        return None
    left = deadline.remaining()
    if left <= 0.0:
        raise _out_of_time(model, deadline)
    return left


def _solve_lp(lp: WarmLP, model: Model, deadline: Deadline | None, *args, **kwargs) -> np.ndarray:
    """``lp.solve(*args, **kwargs)`` within what is left of ``deadline``: out of it, OutOfTime
    (without a deadline HiGHS's own limit is an LPTimeLimit, a failed LP like any other)."""
    try:
        return lp.solve(*args, seconds=_lp_seconds(model, deadline), **kwargs)
    except LPTimeLimit:
        if deadline is not None:
            raise _out_of_time(model, deadline) from None
        raise


def start(model: Model, x_bound: np.ndarray, margins: dict[str, np.ndarray], lp: WarmLP | None = None,
          deadline: Deadline | None = None, even: bool = False) -> np.ndarray:
    """z (2 (N+1),): the jerk-free LP with x <= ``x_bound`` (N, F) at the points (and the speed
    limits), acceleration and torque rows within ``margins``, the stage relations with c = 0 (d / 2
    on rest stages), maximising sum over nodes of x / bound (``even``: of x, every node alike).
    ``SolverFailed`` when it has no solution."""
    lb_z, ub_z = model.variable_bounds()
    N = model.N
    c = np.zeros(N)
    for k, on in ((0, model.rest_start), (N - 1, model.rest_end)):
        if on:
            c[k] = model.d[k] / 2
    A_eq = model.equalities(c)
    A, lb, ub = model.rows(x_bound, margins, x_lower=np.zeros_like(x_bound))
    if model.limits.jerk is not None:  # the path jerk's own term, q' (a_i+1 - a_i) / h, with h >= d / sqrt(bound)
        with np.errstate(divide="ignore", over="ignore"):  # (inf: no bound)
            path_jerk = np.min(model.limits.jerk / np.abs(model.dq), axis=(1, 2)) * margins["jerk"]
        x_top = np.max(np.minimum(x_bound, model.speed_bound(margins)), axis=1)
        h_min = np.where(np.isfinite(x_top) & (x_top > 0), model.d / np.sqrt(x_top), np.inf)
        h_min[model.root >= 0] *= 3.0  # a stage from or to rest lasts 3 d / v at its moving end
        i = np.arange(N)
        D = sp.csr_matrix((np.r_[-np.ones(N), np.ones(N)], (np.r_[i, i], np.r_[N + 1 + i, N + 2 + i])),
                          shape=(N, 2 * (N + 1)))
        w = np.where(np.isfinite(path_jerk * h_min), path_jerk * h_min, np.inf)
        A, lb, ub = sp.vstack([A, D]), np.r_[lb, -w], np.r_[ub, w]
    scale = model.scales(x_bound, margins)
    cost = np.zeros(2 * (N + 1))
    cost[: N + 1] = -1.0 / (np.median(scale[: N + 1]) if even else scale[: N + 1])
    # the acceleration, torque and path jerk rows lazy (core.jerk.lp), starting from those near
    # their bounds at x = the bound's scale (the bound where it is finite), a = 0
    lazy = np.ones(N + A.shape[0], bool)
    lazy[: N + N * FRACTIONS.size] = False
    at = np.concatenate([scale[: N + 1], np.zeros(N + 1)])
    try:
        return _solve_lp(lp or WarmLP(), model, deadline, cost, sp.vstack([A_eq, A]), np.concatenate([np.zeros(N), lb]),
                         np.concatenate([np.zeros(N), ub]), lb_z, ub_z, scale, lazy=lazy, at=at)
    except LPFailed as exc:
        raise _failed(exc) from None


def solve(model: Model, z0: np.ndarray, margins: dict[str, np.ndarray], iterations: int = MAX_ITERATIONS,
          delta: float = DELTA0, tolerance: float = TOLERANCE, deadline: Deadline | None = None,
          move_limits: bool = True) -> ScpResult:
    """Iterate from z0 (2 (N+1),) (see the module docstring); ``margins`` per quantity and stage
    (N,); at most ``iterations`` LPs; ``delta`` the first trust region; ``tolerance`` of T the
    predicted gain that is convergence; ``move_limits``: each point's own trust region (False: the
    common one for every point). ``deadline``: every LP gets the time left before it (HiGHS's
    time limit), and none left is an ``OutOfTime`` at gridpoints (budget "time"; the service's 504,
    where core.jerk.solve's prediction over the budget is a 422); None: HiGHS's own limit per LP."""
    N = model.N
    lb_z, ub_z = model.variable_bounds()
    nz = 2 * (N + 1)
    bounds = (np.concatenate([lb_z, np.zeros(N)]), np.concatenate([ub_z, np.full(N, np.inf)]))
    lp = WarmLP()
    z = np.clip(np.asarray(z0, float), lb_z, ub_z)
    mu = MU * model.duration(z)
    T, V = model.duration(z), model.violation(z, margins)
    filter_: list[tuple[float, float]] = []  # (T, infeasibility) of the iterates the filter keeps out
    h_max = max(10.0 * float(V.sum() + model.residuals(z).sum()), H_MAX)
    out = ScpResult(z, T, [T])
    matrix = _LPMatrix(model)
    m = np.repeat(margins["jerk"], FRACTIONS.size * model.path.dof)

    def lp_solve(cost, A_all, lo, hi, scale, lazy, at):
        t0 = time.perf_counter()
        try:
            return _solve_lp(lp, model, deadline, cost, A_all, lo, hi, *bounds, scale, lazy=lazy, at=at)
        finally:
            out.lp_seconds += time.perf_counter() - t0
            out.lps += 1

    polishing = restarted = False
    factor = np.ones((N, FRACTIONS.size))  # each point's trust region over delta (``adapted_move_limits``)
    direction = None  # each point's direction of motion in the last kept step
    before = None  # the iterate a restart left
    while delta >= DELTA_MIN:
        if out.lps >= iterations:  # out of iterations: polish the stage relations, or stop
            if out.lps >= iterations + POLISH or model.residuals(z).max() <= CONSISTENCY:
                break
            polishing, delta = True, min(delta, POLISH_DELTA)
        xp = model.point_x(z)
        ref = np.maximum(xp, X_REFERENCE * max(float(xp.max()), 1e-300))
        region = delta * factor  # each point's trust region, relative on its x
        upper = ref * (1.0 + region)
        G_eq, b_eq = model.equalities_linearised(z)
        A, lb, ub = model.rows(upper, margins, x_lower=np.maximum(xp, 0.0) / (1.0 + region))
        Aj, bj = model.jerk_linearised(z)
        A_all = matrix.of(G_eq, Aj)
        bj = bj.ravel()
        inf = np.full(bj.size, np.inf)
        lo, hi = np.concatenate([b_eq, lb, -inf, -m - bj]), np.concatenate([b_eq, ub, m - bj, inf])
        # HiGHS holds the stage relations and the trust region (x rows) always, the acceleration,
        # torque and jerk rows only while active or violated (core.jerk.lp's lazy rows)
        lazy = np.ones(A_all.shape[0], bool)
        lazy[: N + xp.size] = False

        # a start outside the linear rows (a round's tighter margins, another grid's solution) or
        # off the stage relations: the LP's step restores them and is kept without the merit test
        Az = A @ z
        excess = np.maximum(lb - Az, Az - ub)
        excess[: xp.size] /= np.maximum(upper.ravel(), 1e-300)  # the x rows relative to their bound
        restoring = float(np.max(excess, initial=0.0)) > HARD
        g = model.gradient(z)
        cost = np.concatenate([g, np.full(N, mu)])
        scale = np.concatenate([model.scales(upper, margins), np.maximum(V, 1e-3)])
        try:
            y = lp_solve(cost, A_all, lo, hi, scale, lazy, np.concatenate([z, V]))
        except LPFailed as exc:
            if out.lps == 1 and len(out.durations) == 1 and delta <= 4 * DELTA_MIN:
                raise _failed(exc) from None
            logger.debug("scp %d: delta %.3g, the LP failed (%s)", out.lps, delta, exc.status)
            if exc.status == "Infeasible" and factor.min() < 1.0:
                # within the common trust region, which holds every smaller one (on a 200-waypoint coarse grid the
                # reduced ones left no room to restore the stage relations, and the solve ended unconverged)
                factor, direction = np.ones_like(factor), None
                continue
            if exc.status == "Infeasible" and out.lps == 1 and delta < DELTA0:
                # no point within a warm start's small trust region of z0 meets the rows; the first trust
                # region of a cold start may (they are nested): a 200-waypoint fine grid's carried start
                # was infeasible at 0.1, feasible at 0.5, where the restart from ``start`` below was 80x
                # as infeasible as z0 and ended 1.4% slower
                delta = DELTA0
                continue
            if not restarted:  # no point near z_k meets the hard rows (an interpolated start): from ``start``
                restarted = True
                before = (z, T, V, restoring)  # the steps' progress (or the start), should the restart end worse
                z = start(model, ref * (1.0 + delta), margins, deadline=deadline)  # (the common trust region's bound)
                T, V = model.duration(z), model.violation(z, margins)
                h_max = max(10.0 * float(V.sum() + model.residuals(z).sum()), H_MAX)  # of the new start
                filter_.clear()
                factor, direction = np.ones_like(factor), None
                out.durations.append(T)
                continue
            if exc.status == "Infeasible":
                # the rows at z_k are the same at any trust region, whose feasible sets are nested: every
                # smaller one is infeasible too (the pilot of a 60-waypoint path ran 9 more LPs for that)
                break
            delta /= 4.0  # numerics: a smaller step
            continue
        z_new = y[:nz]
        predicted_time = float(g @ (z - z_new))
        E = model.residuals(z)
        predicted = predicted_time + mu * float(V.sum() + E.sum() - np.maximum(y[nz:], 0.0).sum())
        small = predicted_time <= tolerance * T * min(1.0, delta / DELTA_CHECK)
        if not restoring and V.max() <= VIOLATION and E.max() <= CONSISTENCY and small and not model.unreachable(z):
            if factor.min() < 1.0 and out.lps < iterations:  # the gain within the common trust region decides
                factor, direction = np.ones_like(factor), None
                continue
            out.converged = True  # no step of the LP's trust region improves the time by TOLERANCE
            break
        T_new, V_new = model.duration(z_new), model.violation(z_new, margins)
        h_new = float(V_new.sum() + model.residuals(z_new).sum())
        h = float(V.sum() + E.sum())
        f_type = predicted_time > 0 and h <= predicted_time / mu
        ok = np.isfinite(T_new) and np.isfinite(h_new) and h_new <= h_max and all(
            T_new <= T_l - GAMMA * mu * h_new or h_new <= (1 - GAMMA) * h_l for T_l, h_l in [*filter_, (T, h)])
        if ok and f_type:  # a step the time decides: it must give some of the time the LP predicted
            ok = T - T_new >= ACCEPT * predicted_time
        if polishing:  # Newton steps on the stage relations within a small trust region
            ok = bool(np.isfinite(T_new) and model.residuals(z_new).max() < E.max() and T_new <= T * (1 + 1e-3)
                      and V_new.max() <= max(V.max(), VIOLATION))
        untimeable = model.unreachable(z_new) > model.unreachable(z)  # more stages the trajectory cannot time
        ok = ok and not untimeable
        kept = ok or (restoring and np.isfinite(T_new) and not untimeable)
        logger.debug("scp %d: delta %.3g predicted %.3g (time %.3g) T %.7g h %.3g -> %.7g h %.3g %s%s", out.lps, delta,
                     predicted, predicted_time, T, h, T_new, h_new, "kept" if kept else "rejected",
                     " restoring" if restoring else "")
        if kept:
            moved = (model.point_x(z_new) - xp) / ref
            step = float(np.max(np.abs(moved)))
            if move_limits and not (restoring or polishing):  # (those steps leave the factors and directions)
                factor, direction = adapted_move_limits(moved, region, factor, direction)
            if not f_type:
                filter_.append((T, h))
            T_old, (z, T, V) = T, (z_new, T_new, V_new)
            last = out.durations[-STALL_STEPS:]
            if (not polishing and len(out.durations) > STALL_STEPS and max(last) - min(last) <= tolerance * T
                    and V.max() <= VIOLATION and model.residuals(z).max() <= CONSISTENCY and not model.unreachable(z)):
                out.converged = True  # the time has stopped moving, the iterate is feasible
                break
            out.durations.append(T)
            ratio = ((T_old - T) + mu * (h - h_new)) / predicted if predicted > 0 else 0.0
            if step > 0.5 * delta and ratio > EXPAND:
                delta = min(2.0 * delta, DELTA_MAX)
        else:
            delta /= 4.0
    if before is not None and not out.converged and _worse(model, (z, T, V), before):
        # a 200-waypoint pilot restarted at 15.30 s and ended on the restart's 16.03 s, and the grids timed
        # by it gave a 200 of 24.4 s; a 100-waypoint coarse solve's carried start, 8.15 s, restarted and
        # ended at 50.6 s; another pilot's restart was its rescue (its 5.38 s for 5.49: the answer 4.79 s,
        # where 4.95 s without the restart)
        z, T, V, _ = before
        out.durations.append(T)
    out.z, out.duration, out.violation = z, T, float(V.max())
    return out


def adapted_move_limits(moved: np.ndarray, region: np.ndarray, factor: np.ndarray,
                        direction: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(factor, direction) after a kept step: each point's trust region over delta (N, F) and the
    direction its x moved (-1, 0, 1; 0: by less than SETTLED of its trust region ``region``), from
    the step's relative moves ``moved`` (N, F) and the last ``factor`` and ``direction`` (None: no
    step before). A point moved back against the last direction has its factor multiplied by
    REVERSAL; one moved on the same way has it doubled, up to 1."""
    now = np.sign(moved) * (np.abs(moved) > SETTLED * region)
    if direction is not None:
        turn = now * direction
        factor = np.where(turn < 0, REVERSAL * factor, np.where(turn > 0, np.minimum(2.0 * factor, 1.0), factor))
    return factor, now


def _worse(model: Model, a: tuple, b: tuple) -> bool:
    """Whether iterate ``a`` (z, T, V[, outside the linear rows]) is a worse answer than ``b``: more
    stages its trajectory cannot time, then infeasible where ``b`` is feasible (within the linear
    rows, the jerk within VIOLATION, the stage relations within CONSISTENCY), then the slower of two
    feasible ones or the more infeasible of two infeasible ones."""
    def key(z, T, V, outside=False):
        residuals = model.residuals(z)
        feasible = not outside and V.max() <= VIOLATION and residuals.max() <= CONSISTENCY
        return model.unreachable(z), not feasible, T if feasible else float(V.sum() + residuals.sum())

    return key(*a) > key(*b)
