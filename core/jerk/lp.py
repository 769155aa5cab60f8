"""One LP solver for a sequence of similar LPs: HiGHS, warm-started from the last basis.

``WarmLP.solve(c, A, lb, ub, lb_z, ub_z, scale)`` solves  min c.z  s.t.  lb <= A z <= ub, lb_z <= z <= ub_z
(A sparse; infinite bounds as +-inf) and keeps HiGHS's basis, so that the next LP of the same shape
(the next iteration of core.jerk.scp: same rows, slightly different coefficients and bounds)
starts from it: measured on a 200-stage line, 0-34 simplex iterations instead of ~400, and about a
third of the time. scipy bundles HiGHS's own Python binding (scipy.optimize._highspy, the module
scipy's ``milp`` and ``linprog`` are built on); where a scipy version lacks it, ``scipy.optimize.milp``
solves each LP from scratch (same answers, slower).

Scaling: HiGHS's tolerances are absolute (1e-7 on rows and bounds), and core.jerk's variables span
many decades (squared speeds of 1e-12 near rest at huge jerk limits or on tiny moves, next to 1 at
cruise): unscaled, such x are within tolerance of 0, the LP answers x = 0 inside the path, and the
next LP's stage times are infinite. So the LP is solved in y = z / ``scale`` (the caller's magnitude
of every variable), every row divided by its largest coefficient and the cost by its largest, and
z returned in its own units (a basis is the same in both).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SolverFailed

try:  # HiGHS's binding inside scipy (>= 1.15); not a public API, hence the fallback
    from scipy.optimize._highspy import _core as _highs
except ImportError:  # pragma: no cover - depends on the scipy build
    _highs = None


TIME_LIMIT_S = 20.0  # one LP's wall seconds at most, and at most what ``solve`` is given (HiGHS: LPTimeLimit)


class LPFailed(Exception):
    """The LP has no optimal solution (``status``: HiGHS's model status as text)."""

    def __init__(self, status: str):
        super().__init__(status)
        self.status = status


class LPTimeLimit(LPFailed):
    """HiGHS stopped at the LP's time limit (``WarmLP.solve``'s ``seconds``, or ``TIME_LIMIT_S``)."""


class LPDataInvalid(SolverFailed):
    """The LP's data are not finite (a NaN or infinite cost or coefficient, a NaN bound, a lower
    bound of +inf or an upper one of -inf), or its scaling over- or underflowed: a solver error of
    core's (a 422 solver-failed), never an LP HiGHS is given (it drops an inf row in its own
    scaling and reports a NaN bound "optimal")."""


def _validate(c, A, lb, ub, lb_z, ub_z, S, scaled=False) -> None:
    what = "after scaling" if scaled else "in its data"
    problems = [name for name, bad in (
        ("cost", not np.all(np.isfinite(c))),
        ("coefficients", not np.all(np.isfinite(A.data))),
        ("row bounds", bool(np.isnan(lb).any() or np.isnan(ub).any() or (lb == np.inf).any() or (ub == -np.inf).any())),
        ("variable bounds", bool(np.isnan(lb_z).any() or np.isnan(ub_z).any() or (lb_z == np.inf).any()
                                 or (ub_z == -np.inf).any())),
        ("scale", not np.all(np.isfinite(S) & (S > 0))),  # after scaling: the rows' factors, finite bounds kept
    ) if bad]
    if problems:
        raise LPDataInvalid(
            f"the LP of the jerk-limited minimum time has non-finite values {what} ({', '.join(problems)}): no "
            "trajectory is returned; looser limits or other boundary speeds may help",
            field=("limits", "jerk"), status="lp-non-finite-data", where=problems,
        )


class WarmLP:
    """Successive LPs of one shape, each warm-started from the last optimal basis."""

    def __init__(self) -> None:
        self.basis = None
        self.shape: tuple[int, int] | None = None
        self.simplex_iterations = 0
        if _highs is not None:
            self.highs = _highs._Highs()
            self.highs.setOptionValue("output_flag", False)
            self.highs.setOptionValue("threads", 1)

    def solve(self, c, A, lb, ub, lb_z, ub_z, scale=None, seconds: float | None = None) -> np.ndarray:
        """z of the LP; ``LPFailed`` when HiGHS finds no optimum (``LPTimeLimit`` when it ran
        out of ``seconds``, wall seconds, at most ``TIME_LIMIT_S``), ``LPDataInvalid`` (before any
        solve) when its data are not finite or its scaling over- or underflows. ``scale`` (n,):
        positive magnitudes of z's entries (None: 1)."""
        seconds = TIME_LIMIT_S if seconds is None else min(float(seconds), TIME_LIMIT_S)
        if not seconds > 0.0:
            raise LPTimeLimit("Time limit reached")
        A = sp.csr_matrix(A)
        c, lb, ub, lb_z, ub_z = (np.asarray(v, float) for v in (c, lb, ub, lb_z, ub_z))
        S = np.ones(A.shape[1]) if scale is None else np.asarray(scale, float)
        _validate(c, A, lb, ub, lb_z, ub_z, S)
        A = A @ sp.diags(S)
        peak = abs(A).max(axis=1).toarray().ravel()
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            rows = 1.0 / np.where(peak > 0, peak, 1.0)
            cost = c * S
            top = np.abs(cost).max(initial=0.0)
            cost = cost / (top if top > 0 else 1.0)
            A = sp.diags(rows) @ A
            scaled = (lb * rows, ub * rows, lb_z / S, ub_z / S)
        kept = all(np.array_equal(np.isfinite(new), np.isfinite(old))  # no finite bound over- or underflowed
                   for new, old in zip(scaled, (lb, ub, lb_z, ub_z), strict=True))
        _validate(cost, A, *scaled, rows if kept else np.zeros(1), scaled=True)
        return self._solve(cost, A, *scaled, seconds) * S

    def _solve(self, c, A, lb, ub, lb_z, ub_z, seconds: float) -> np.ndarray:
        if _highs is None:
            return self._milp(c, A, lb, ub, lb_z, ub_z, seconds)
        A = sp.csc_matrix(A)
        inf = _highs.kHighsInf
        model = (A.shape[1], A.shape[0], A.nnz, int(_highs.MatrixFormat.kColwise), 1, 0.0, np.asarray(c, float),
                 np.where(np.isfinite(lb_z), lb_z, -inf), np.where(np.isfinite(ub_z), ub_z, inf),
                 np.where(np.isfinite(lb), lb, -inf), np.where(np.isfinite(ub), ub, inf),
                 A.indptr.astype(np.int32), A.indices.astype(np.int32), A.data.astype(float),
                 np.zeros(A.shape[1], np.int32))
        h = self.highs
        # HiGHS's time_limit is on its run clock, which adds up over the object's runs
        h.setOptionValue("time_limit", h.getRunTime() + seconds)
        self._pass(model)
        if self.basis is not None and self.shape == A.shape:
            h.setBasis(self.basis)
        else:
            self.basis = None
        h.run()
        status = h.getModelStatus()
        timed_out = _highs.HighsModelStatus.kTimeLimit
        if status not in (_highs.HighsModelStatus.kOptimal, timed_out) and self.basis is not None:  # once more, cold
            self._pass(model)
            h.run()
            status = h.getModelStatus()
        if status != _highs.HighsModelStatus.kOptimal:
            self.basis = None
            raise (LPTimeLimit if status == timed_out else LPFailed)(h.modelStatusToString(status))
        self.basis, self.shape = h.getBasis(), A.shape
        self.simplex_iterations += int(h.getInfo().simplex_iteration_count)
        return np.asarray(h.getSolution().col_value, float)

    def _pass(self, model: tuple) -> None:
        """The LP to HiGHS as arrays (passModel's array overload: ~10x faster than filling a HighsLp's
        vectors from numpy, 2 ms instead of 23 on a 26k-row LP); a binding without it gets a HighsLp."""
        try:
            self.highs.passModel(*model)
        except TypeError:  # pragma: no cover - depends on the scipy build
            lp = _highs.HighsLp()
            lp.num_col_, lp.num_row_ = model[0], model[1]
            lp.col_cost_, lp.col_lower_, lp.col_upper_, lp.row_lower_, lp.row_upper_ = model[6:11]
            lp.a_matrix_.format_ = _highs.MatrixFormat.kColwise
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
