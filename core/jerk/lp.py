"""One LP solver for a sequence of similar LPs: HiGHS, warm-started from the last basis.

``WarmLP.solve(c, A, lb, ub, lb_z, ub_z, scale)`` solves  min c.z  s.t.  lb <= A z <= ub, lb_z <= z <= ub_z
(A sparse; infinite bounds as +-inf) and keeps HiGHS's basis, so that the next LP of the same shape
(the next iteration of core.jerk.scp: same rows, slightly different coefficients and bounds)
starts from it: measured on a 200-stage line, 0-34 simplex iterations instead of ~400, and about a
third of the time. scipy bundles HiGHS's own Python binding (scipy.optimize._highspy, the module
scipy's ``milp`` and ``linprog`` are built on); where a scipy version lacks it, ``scipy.optimize.milp``
solves each LP from scratch (same answers, slower).

Scaling: HiGHS's tolerances are absolute (on rows and bounds; 1e-7 by default, 1e-9 here), and
core.jerk's variables span many decades (squared speeds of 1e-12 near rest at huge jerk limits or on
tiny moves, next to 1 at cruise): unscaled, such x are within tolerance of 0, the LP answers x = 0
inside the path, and the next LP's stage times are infinite. So the LP is solved in y = z /
``scale`` (the caller's magnitude of every variable), every row divided by its largest coefficient
and the cost by its largest, and z returned in its own units (a basis is the same in both).
Rows are scaled as HiGHS is given them (``_ScaledRows``): a warm LP holds a few percent of them,
and scaling every row (~7 ms of a ~45 ms LP of 150k rows on a 200-waypoint path) was work for
rows that HiGHS never saw and the answer met.

Lazy rows (``solve(..., lazy=mask, at=z)``): HiGHS is given the rows not marked lazy and, of the
lazy ones, those active (nonbasic) in the last LP's basis when this LP has its shape (warm; the
basis is carried over on those rows), else those within ``NEAR`` of their bounds at ``at`` (cold;
without ``at`` every row). Every other lazy row is checked on the answer, and those it violates by
more than ``ROW_TOLERANCE`` (in the scaled LP's units, HiGHS's primal feasibility tolerance for
the rows it holds) are added (``addRows``: HiGHS keeps its basis, the new rows basic) and the LP
run again, until the answer meets every row; after ``LAZY_ROUNDS`` rounds all the rows are added,
and a reduced LP that is unbounded or otherwise not optimal (a warm one after a cold retry) is
solved again whole (cold, its rows in their own order). So the answer is an optimum of the whole
LP; an infeasible reduced LP (a relaxation) proves the whole one infeasible (after one cold retry
of a warm one, as for a whole LP).
HiGHS's time per LP is set by the rows it holds: measured on a 60-waypoint path, ~0.1 s on 43k
rows even at 8 simplex iterations; a warm LP there holds ~0.9k of its ~28k rows (median) and takes
~12 ms, 2.4 runs of 1.5-5 ms in HiGHS, the rest numpy.

Stalls: a simplex run longer than ``STALL_S`` + ``STALL_PER_ROW_S`` per row is stopped and the LP
solved by HiGHS's interior point method in the time left (``WarmLP._run``).
"""

from __future__ import annotations

import logging
import operator
import time

import numpy as np
import scipy.sparse as sp

from ..errors import SolverFailed

try:  # HiGHS's binding inside scipy (>= 1.15); not a public API, hence the fallback
    from scipy.optimize._highspy import _core as _highs
except ImportError:  # pragma: no cover - depends on the scipy build
    _highs = None

logger = logging.getLogger(__name__)
_status_value = operator.attrgetter("value")  # a HighsBasisStatus's int (0.6x the time of int() on each)

TIME_LIMIT_S = 20.0  # one LP's wall seconds at most, and at most what ``solve`` is given (HiGHS: LPTimeLimit)
ROW_TOLERANCE = 1e-9  # HiGHS's primal feasibility tolerance (scaled units; its default 1e-7), and a left-out lazy row's
LAZY_ROUNDS = 8  # re-solves with violated lazy rows added; then every row is
# A cold LP starts with the lazy rows this close to their bounds at ``at`` (scaled units). At 1e-2 the
# first LP of a 1200-1460-stage refinement of a 60-waypoint cubic path held 56-75k rows and stalled
# (the refinement then ran out of the budget); at 1e-3 it took 7-12 LPs, no stall, and 27 seeded
# requests took the same LPs to the same answers (to 1e-11) in 0.93x the time.
NEAR = 1e-3
# A simplex run longer than STALL_S + STALL_PER_ROW_S x its rows has stalled (the slowest measured on
# planner paths: 0.47 s on 148k rows, 0.13 s on 28k); the LP is then solved by the interior point method.
STALL_S = 0.25
STALL_PER_ROW_S = 1e-5
DEVEX = 1  # HiGHS's simplex_dual_edge_weight_strategy for devex pricing


class LPFailed(Exception):
    """The LP has no optimal solution (``status``: HiGHS's model status as text)."""

    def __init__(self, status: str):
        super().__init__(status)
        self.status = status


class LPTimeLimit(LPFailed):
    """HiGHS stopped at the LP's time limit (``WarmLP.solve``'s ``seconds``, or ``TIME_LIMIT_S``)."""


class LPDataInvalid(SolverFailed):
    """The LP's data are not finite (a NaN or infinite cost or coefficient, a NaN bound, a lower
    bound of +inf or an upper one of -inf), or the scaling of the cost, the variables' bounds or
    a row it scales over- or underflowed (a row whose entries all scale to 0, not all 0 before,
    included): a solver error of core's (a 422 solver-failed), never an LP HiGHS is given (it
    drops an inf row in its own scaling and reports a NaN bound "optimal"). The rows scaled are
    those HiGHS is given (held, added), every row of a cold LP started from ``at`` (its near rows
    are picked scaled), and the lazy rows an answer leaves outside their bounds unscaled (read
    again scaled); a lazy row none of these takes is checked unscaled only (its data finite, its
    residual on the answer)."""


def _finite_kept(scaled, original) -> bool:
    """Whether the ``scaled`` bounds are finite exactly where the ``original`` ones are: no finite
    bound over- or underflowed in the scaling."""
    return all(np.array_equal(np.isfinite(new), np.isfinite(old)) for new, old in zip(scaled, original, strict=True))


def _bad_bounds(lower: np.ndarray, upper: np.ndarray) -> bool:
    return bool(np.isnan(lower).any() or np.isnan(upper).any() or (lower == np.inf).any() or (upper == -np.inf).any())


def _validate(scaled: bool = False, *, cost=None, coefficients=None, row_bounds=None, variable_bounds=None,
              scale=None) -> None:
    """LPDataInvalid unless each part given is finite where it must be: the ``cost`` and the
    matrix's ``coefficients`` finite, the (lower, upper) ``row_bounds`` and ``variable_bounds`` no
    NaN, no lower +inf, no upper -inf, and the ``scale`` (the variables', or after scaling the
    rows' factors; 0 where a finite bound over- or underflowed) finite and positive."""
    what = "after scaling" if scaled else "in its data"
    problems = [name for name, bad in (
        ("cost", cost is not None and not np.all(np.isfinite(cost))),
        ("coefficients", coefficients is not None and not np.all(np.isfinite(coefficients))),
        ("row bounds", row_bounds is not None and _bad_bounds(*row_bounds)),
        ("variable bounds", variable_bounds is not None and _bad_bounds(*variable_bounds)),
        ("scale", scale is not None and not np.all(np.isfinite(scale) & (scale > 0))),
    ) if bad]
    if problems:
        raise LPDataInvalid(
            f"the LP of the jerk-limited minimum time has non-finite values {what} ({', '.join(problems)}): no "
            "trajectory is returned; looser limits or other boundary speeds may help",
            field=("limits", "jerk"), status="lp-non-finite-data", where=problems,
        )


def _rows_of(A: sp.csr_matrix, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows ``rows`` (K,) of a CSR matrix, in that order, as HiGHS takes a row-wise matrix:
    starts (K+1,) and column indices (int32), values (scipy's A[rows] and its conversion to CSC
    were ~1.2 ms of a ~8 ms LP on a 20-waypoint path)."""
    first, counts = A.indptr[rows], np.diff(A.indptr)[rows]
    starts = np.zeros(rows.size + 1, np.int32)
    np.cumsum(counts, out=starts[1:])
    at = np.arange(starts[-1]) + np.repeat(first - starts[:-1], counts)
    return starts, A.indices[at].astype(np.int32, copy=False), A.data[at].astype(float, copy=False)


class _ScaledRows:
    """The rows of an LP lb <= A z <= ub (A CSR) as HiGHS is given them, in y = z / S: A diag(S)
    with each row divided by its largest |entry|, its bounds likewise; computed for the rows
    asked, each batch checked finite (``_validate``) as it is taken. The values, bounds and
    residuals are those of scaling the whole matrix at once, to the last bit: the same products
    of each entry, summed in the same order."""

    def __init__(self, A: sp.csr_matrix, S: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        self.A, self.S, self.lb, self.ub = A, S, lb, ub
        self._factor = np.full(A.shape[0], np.nan)  # 1 / each row's largest |entry| of A diag(S); NaN: not yet

    def take(self, rows: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        """The rows ``rows`` (K,; strictly increasing, so that K of them all is every row), scaled, as
        HiGHS takes them: ((starts, indices, values), lb, ub)."""
        A = self.A
        if rows.size == A.shape[0]:  # every row, in order: A's own arrays
            starts, indices = A.indptr.astype(np.int32, copy=False), A.indices.astype(np.int32, copy=False)
            values = A.data
        else:
            starts, indices, values = _rows_of(A, rows)
        counts = np.diff(starts)
        factor = self._factor[rows]
        with np.errstate(over="ignore", invalid="ignore"):
            raw, values = values, values * self.S[indices]
            unknown = np.isnan(factor)
            if unknown.any():
                peak, lost = np.zeros(rows.size), np.zeros(rows.size, bool)
                filled = counts > 0
                if values.size:
                    peak[filled] = np.maximum.reduceat(np.abs(values), starts[:-1][filled])
                    lost = filled & (peak == 0)  # every entry scaled to 0: an underflow unless all were 0
                    if lost.any():
                        lost[filled] &= np.maximum.reduceat(np.abs(raw), starts[:-1][filled]) > 0
                with np.errstate(divide="ignore"):
                    fresh = 1.0 / np.where(peak > 0, peak, 1.0)
                fresh[lost] = 0.0  # (a factor of 0 is refused below)
                factor = np.where(unknown, fresh, factor)
                self._factor[rows[unknown]] = factor[unknown]
            values = values * np.repeat(factor, counts)
            lower, upper = self.lb[rows] * factor, self.ub[rows] * factor
        kept = _finite_kept((lower, upper), (self.lb[rows], self.ub[rows]))
        _validate(True, coefficients=values, row_bounds=(lower, upper), scale=factor if kept else np.zeros(1))
        return (starts, indices, values), lower, upper

    def product(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A y, lb, ub) of every row, scaled."""
        (starts, indices, values), lower, upper = self.take(np.arange(self.A.shape[0]))
        return sp.csr_matrix((values, indices, starts), shape=self.A.shape) @ y, lower, upper

    def violated(self, y: np.ndarray, held: np.ndarray) -> np.ndarray:
        """The rows not ``held`` (mask) that y breaks by more than ROW_TOLERANCE, scaled: those the
        unscaled residual puts outside their bounds at all, read again scaled. A row's factor is
        positive, so only the rounding of its products, ~1e-16 of their size, can put a residual
        beyond 1e-9 scaled and inside its bounds unscaled: the rows found are those of the whole
        scaled matrix's residual while the scaled products are below ~1e6 (core.jerk's y are of
        order 1 and a scaled row's entries at most 1; fuzzed with |y| of 1e6, 4 of 120k rows were
        missed)."""
        Az = self.A @ (y * self.S)
        with np.errstate(invalid="ignore"):
            outside = np.flatnonzero(~held & (np.maximum(self.lb - Az, Az - self.ub) > 0.0))
        (starts, indices, values), lower, upper = self.take(outside)
        Ay = sp.csr_matrix((values, indices, starts), shape=(outside.size, self.A.shape[1])) @ y
        with np.errstate(invalid="ignore"):
            return outside[np.maximum(lower - Ay, Ay - upper) > ROW_TOLERANCE]


def _highs_bounds(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds as HiGHS takes them: infinite ones as its kHighsInf."""
    inf = _highs.kHighsInf
    return np.where(np.isfinite(lower), lower, -inf), np.where(np.isfinite(upper), upper, inf)


class WarmLP:
    """Successive LPs of one shape, each warm-started from the last optimal basis."""

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None
        self.simplex_iterations = 0
        self.rows_solved = 0  # rows HiGHS held at the answers, over all LPs (lazy rows: those added)
        self.rounds = 0  # HiGHS runs, over all LPs (a lazy LP: one per round)
        self.stalls = 0  # simplex runs stopped as stalled (then solved by the interior point method)
        self._status: tuple[np.ndarray, np.ndarray] | None = None  # the last answer's basis, every row (int8)
        if _highs is not None:
            self.highs = _highs._Highs()
            self.highs.setOptionValue("output_flag", False)
            self.highs.setOptionValue("threads", 1)
            # with HiGHS's default 1e-7 on the scaled rows, a Panda task-space line (jerk 50) stalled for
            # 10 LPs, not converged: every answer ~9e-8 outside rows, its slacks pricing ~0 of a true
            # excess of 4.5e-4 (infeasibility h) that no step removed; at 1e-9 it converges in 5 LPs
            self.highs.setOptionValue("primal_feasibility_tolerance", ROW_TOLERANCE)
            self.highs.setOptionValue("run_crossover", "on")  # (HiGHS's default) an interior point answer's basis
            # devex pricing, not HiGHS's default choice (dual steepest edge here): its weights are
            # computed afresh for every basis passed with a new LP, 3-4x a warm run's own work (on a
            # 60-waypoint path 4-16 ms -> 1.4-4.6 ms per warm run, cold runs no slower; the same answers)
            self.highs.setOptionValue("simplex_dual_edge_weight_strategy", DEVEX)

    def solve(self, c, A, lb, ub, lb_z, ub_z, scale=None, seconds: float | None = None,
              lazy: np.ndarray | None = None, at: np.ndarray | None = None) -> np.ndarray:
        """z of the LP; ``LPFailed`` when HiGHS finds no optimum (``LPTimeLimit`` when it ran
        out of ``seconds``, wall seconds, at most ``TIME_LIMIT_S``), ``LPDataInvalid`` when its data
        are not finite (before any solve) or the scaling of a row it scales over- or underflows
        (``LPDataInvalid``'s docstring says which rows those are). ``scale`` (n,):
        positive magnitudes of z's entries (None: 1). ``lazy`` (m,) bool: rows HiGHS need not hold
        while the answer meets them (see the module docstring; None: none); ``at`` (n,): a point
        near the answer (the iterate), whose near-active lazy rows a cold LP starts with."""
        seconds = TIME_LIMIT_S if seconds is None else min(float(seconds), TIME_LIMIT_S)
        if not seconds > 0.0:
            raise LPTimeLimit("Time limit reached")
        A = sp.csr_matrix(A)
        if not A.has_canonical_format:  # (a copy: the caller's matrix is left as it is)
            A = A.copy()
            A.sum_duplicates()
        c, lb, ub, lb_z, ub_z = (np.asarray(v, float) for v in (c, lb, ub, lb_z, ub_z))
        S = np.ones(A.shape[1]) if scale is None else np.asarray(scale, float)
        _validate(cost=c, coefficients=A.data, row_bounds=(lb, ub), variable_bounds=(lb_z, ub_z), scale=S)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            cost = c * S
            top = np.abs(cost).max(initial=0.0)
            cost = cost / (top if top > 0 else 1.0)
            bounds_z = (lb_z / S, ub_z / S)
        kept = _finite_kept(bounds_z, (lb_z, ub_z))
        _validate(True, cost=cost, variable_bounds=bounds_z, scale=None if kept else np.zeros(1))
        rows = _ScaledRows(A, S, lb, ub)
        if lazy is not None and _highs is not None and (self._warm(A.shape) or at is not None):
            lazy = np.asarray(lazy, bool)
            if self._warm(A.shape):  # the rows active in the last basis
                held = ~lazy | (self._status[1] != int(_highs.HighsBasisStatus.kBasic))
            else:  # the rows within NEAR of their bounds at ``at``
                Ay, lower, upper = rows.product(np.asarray(at, float) / S)
                with np.errstate(invalid="ignore"):
                    held = ~lazy | ~(np.minimum(Ay - lower, upper - Ay) > NEAR)
            return self._solve_lazy(cost, rows, *bounds_z, seconds, held) * S
        return self._solve(cost, rows, *bounds_z, seconds) * S

    @staticmethod
    def _model(c, rows: tuple[np.ndarray, np.ndarray, np.ndarray], lb, ub, lb_z, ub_z) -> tuple:
        """passModel's arguments for the LP of the row-wise matrix ``rows`` (``_rows_of``)."""
        starts, indices, values = rows
        return (c.size, starts.size - 1, values.size, int(_highs.MatrixFormat.kRowwise), 1, 0.0, np.asarray(c, float),
                *_highs_bounds(lb_z, ub_z), *_highs_bounds(lb, ub), starts, indices, values,
                np.zeros(c.size, np.int32))

    def _warm(self, shape: tuple[int, int]) -> bool:
        return self._status is not None and self.shape == shape

    def _basis(self, rows: np.ndarray | None = None):
        """The last answer's basis as HiGHS's, on ``rows`` (None: all)."""
        col, row = self._status
        states = np.empty(5, dtype=object)
        for state in _highs.HighsBasisStatus.__members__.values():
            states[int(state)] = state
        basis = _highs.HighsBasis()
        basis.col_status = states[col].tolist()
        basis.row_status = states[row if rows is None else row[rows]].tolist()
        basis.valid = True
        return basis

    def _keep(self, A_shape: tuple[int, int], rows: np.ndarray | None = None) -> None:
        """Keep the answer's basis (HiGHS's, on ``rows`` of the LP; None: all) for every row."""
        basis = self.highs.getBasis()
        col, row = basis.col_status, basis.row_status  # each read converts HiGHS's vector
        self.rows_solved += len(row)
        col = np.fromiter(map(_status_value, col), np.int8, A_shape[1])
        row = np.fromiter(map(_status_value, row), np.int8, len(row))
        if rows is not None:
            full = np.full(A_shape[0], int(_highs.HighsBasisStatus.kBasic), np.int8)
            full[rows] = row
            row = full
        self.shape, self._status = A_shape, (col, row)

    def _solve_lazy(self, c, scaled: _ScaledRows, lb_z, ub_z, seconds: float, held: np.ndarray) -> np.ndarray:
        """The LP from the rows ``held``, the others added as its answers violate them (see the
        module docstring); warm from the last basis when it has this shape."""
        t0 = time.perf_counter()
        A = scaled.A
        rows = np.flatnonzero(held)
        h = self.highs
        until = h.getRunTime() + seconds  # (HiGHS's run clock, which adds up over the object's runs)
        self._pass(self._model(c, *scaled.take(rows), lb_z, ub_z))
        if self._warm(A.shape):
            h.setBasis(self._basis(rows))
        optimal, statuses = _highs.HighsModelStatus.kOptimal, _highs.HighsModelStatus
        warm, retried = self._warm(A.shape), False
        k = 0
        while True:
            status, cold = self._run_warm_then_cold(until, rows.size, warm and not retried)
            retried = retried or cold
            if status == statuses.kTimeLimit:
                self._status = None
                raise LPTimeLimit(h.modelStatusToString(status))
            if status == statuses.kInfeasible:  # a relaxation of the LP is infeasible: so is the LP
                self._status = None
                raise LPFailed(h.modelStatusToString(status))
            out = np.zeros(A.shape[0], bool)
            out[rows] = True
            if out.all() or status != optimal:  # a relaxation not optimal (unbounded, unknown): the whole LP, below
                break
            if k == LAZY_ROUNDS:
                new = np.flatnonzero(~out)  # too many rounds: every row
            else:
                new = scaled.violated(np.asarray(h.getSolution().col_value, float), out)
                if not new.size:
                    break
            (starts, indices, values), lower, upper = scaled.take(new)
            h.addRows(new.size, *_highs_bounds(lower, upper), values.size, starts[:-1], indices, values)
            rows = np.r_[rows, new]
            k, warm = k + 1, True  # (HiGHS keeps its basis, the new rows basic)
        if status != optimal:  # as a cold LP with every row, whose status is the answer's
            self._status = None
            left = seconds - (time.perf_counter() - t0)
            if not left > 0.0:
                raise LPTimeLimit("Time limit reached")
            return self._solve(c, scaled, lb_z, ub_z, left)
        self._keep(A.shape, rows)
        return np.asarray(h.getSolution().col_value, float)

    def _solve(self, c, scaled: _ScaledRows, lb_z, ub_z, seconds: float) -> np.ndarray:
        """The whole LP (every row), cold or warm from the last basis when it has this shape."""
        shape = scaled.A.shape
        arrays, lb, ub = scaled.take(np.arange(shape[0]))
        if _highs is None:
            starts, indices, values = arrays
            return self._milp(c, sp.csr_matrix((values, indices, starts), shape=shape), lb, ub, lb_z, ub_z, seconds)
        model = self._model(c, arrays, lb, ub, lb_z, ub_z)
        h = self.highs
        until = h.getRunTime() + seconds  # (HiGHS's run clock, which adds up over the object's runs)
        self._pass(model)
        warm = self._warm(shape)
        if warm:
            h.setBasis(self._basis())
        status, _ = self._run_warm_then_cold(until, shape[0], warm)
        timed_out = _highs.HighsModelStatus.kTimeLimit
        if status != _highs.HighsModelStatus.kOptimal:
            self._status = None
            raise (LPTimeLimit if status == timed_out else LPFailed)(h.modelStatusToString(status))
        self._keep(shape)
        return np.asarray(h.getSolution().col_value, float)

    def _run_warm_then_cold(self, until: float, rows: int, warm: bool):
        """``_run``, and once more cold where a ``warm`` start ends neither optimal nor out of time
        (a warm start's numerics: seen on 200 waypoints, the dual simplex "Unknown" after 2.6 s
        from the last basis, cold "Infeasible" in 0.02 s), but not after a stall (the interior point
        method had no warm start). The status, and whether it ran cold again."""
        stalls = self.stalls
        status = self._run(until, rows)
        retry = status not in (_highs.HighsModelStatus.kOptimal, _highs.HighsModelStatus.kTimeLimit)
        if not (warm and retry and self.stalls == stalls):
            return status, False
        self.highs.clearSolver()
        return self._run(until, rows), True

    def _run(self, until: float, rows: int):
        """HiGHS's run of the LP it holds (``rows`` rows) until its run clock reaches ``until``, and
        its model status; every run counted in ``rounds`` and ``simplex_iterations``. A simplex run
        past the stall limit (``STALL_S``, ``STALL_PER_ROW_S``) is stopped and the LP solved by the
        interior point method (with crossover: a basis for the next LP) in the time left. On a
        planner path the dual simplex ran into HiGHS's 20 s limit on a 17k-row LP that its primal
        simplex and the interior point method proved infeasible in 0.02-0.05 s (and the primal
        simplex so on another); the interior point method is 5-8x slower than the simplex on these
        LPs, with the same answers. The limit is about 4x the slowest run measured without a stall
        (0.13 s on 28k rows, 0.47 s on 148k): a busy machine's slower runs stay under it."""
        h = self.highs
        stall = h.getRunTime() + STALL_S + STALL_PER_ROW_S * rows
        h.setOptionValue("time_limit", min(until, stall))
        h.run()
        self._count()
        if not (h.getModelStatus() == _highs.HighsModelStatus.kTimeLimit and stall < until):
            return h.getModelStatus()
        self.stalls += 1
        logger.debug("lp: a simplex run on %d rows stalled; the interior point method takes over", rows)
        solver = h.getOptionValue("solver")[1]
        try:
            h.setOptionValue("time_limit", until)
            h.setOptionValue("solver", "ipm")
            h.clearSolver()
            h.run()
            self._count()
        finally:
            h.setOptionValue("solver", solver)
        return h.getModelStatus()

    def _count(self) -> None:
        """Count HiGHS's last run."""
        self.rounds += 1
        self.simplex_iterations += int(self.highs.getInfo().simplex_iteration_count)

    def _pass(self, model: tuple) -> None:
        """The LP to HiGHS as arrays (passModel's array overload: ~10x faster than filling a HighsLp's
        vectors from numpy, 2 ms instead of 23 on a 26k-row LP); a binding without it gets a HighsLp."""
        try:
            self.highs.passModel(*model)
        except TypeError:  # pragma: no cover - depends on the scipy build
            lp = _highs.HighsLp()
            lp.num_col_, lp.num_row_ = model[0], model[1]
            lp.col_cost_, lp.col_lower_, lp.col_upper_, lp.row_lower_, lp.row_upper_ = model[6:11]
            lp.a_matrix_.format_ = _highs.MatrixFormat.kRowwise
            lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = model[11:14]
            self.highs.passModel(lp)

    @staticmethod
    def _milp(c, A, lb, ub, lb_z, ub_z, seconds: float) -> np.ndarray:
        from scipy.optimize import LinearConstraint, milp

        res = milp(c, constraints=[LinearConstraint(A, lb, ub)], bounds=(lb_z, ub_z), options={"time_limit": seconds})
        if res.status == 1:  # an iteration or time limit: milp's only limit here is the time
            raise LPTimeLimit(str(res.message))
        if res.status != 0 or res.x is None:  # only an optimal solution is one
            raise LPFailed(str(res.message))
        return res.x
