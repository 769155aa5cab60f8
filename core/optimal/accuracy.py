"""How far an optimise answer is from the optimum of its problem: ``solver.estimated_excess``.

The figure J is the objective of the answer: the duration T (s) for ``time``, the integrated
weighted squared jerk for ``jerk``, the energy for ``energy`` (``figures``, of the returned
trajectory). Two parts, both measured on the answer:

- discretisation: the same problem solved again on about half the stages (N_h, its own layout
  and warm start, ``ESTIMATE_STAGES``): with J(N) = J* + C N^-p, the excess of J(N) is
  |J(N_h) - J(N)| / ((N / N_h)^p - 1), p = ``ORDER`` = 2. The order is measured: the relative
  excess of the minimum-jerk quintic over 720 D^2 / T^5 is 0.0522, 0.0126, 0.00313, 0.00078 at 10,
  20, 40, 80 stages (ratios 4.1, 4.0, 4.0), and under a binding velocity limit successive
  differences fall 8.1, 1.9, 0.48 from 15 to 120 stages (tests/core/test_optimal.py checks both);
- margins: every limit is imposed at a fraction of itself (``rounds.MARGINS`` and their
  tightening), a cost that does not shrink with N; to first order it is sum_i |lambda_i| (1 - b_i)
  over the limit rows (``rounds.Attempt.margin_excess``, IPOPT's multipliers).

``estimated_excess`` = (discretisation + margins) / J, relative; ``CONVERGED`` = 1e-2 the bound
below which ``converged`` is true. None (and not converged) when the second solve fails or
cannot halve the stages (a layout with 3 stages per segment already) or would pass the deadline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from ..errors import ToppError
from . import cost
from .figures import figures
from .solve import Tally

ORDER = 2  # J(N) - J* ~ N^-ORDER (measured: see the module docstring)
CONVERGED = 1e-2  # estimated_excess at most this: converged
ESTIMATE_STAGES = 0.5  # the second solve's stages, a fraction of the answer's


@dataclass(frozen=True)
class Accuracy:
    """The estimate of one answer: ``excess`` (relative, None: unknown), its parts in the units of
    the objective, and the second solve's stage count and figure."""

    excess: float | None
    discretisation: float | None = None
    margins: float | None = None
    stages: int | None = None
    half_stages: int | None = None
    half_value: float | None = None
    reason: str | None = None  # why excess is None

    @property
    def converged(self) -> bool:
        return self.excess is not None and self.excess <= CONVERGED


def figure(objective: str, value: dict) -> float:
    """J of ``figures``' dict: duration, squared jerk or energy."""
    return float(value[{"time": "duration", "jerk": "squared_jerk", "energy": "energy"}[objective]])


def half_problem(problem):
    """The problem on ``ESTIMATE_STAGES`` of its stages (3 at least)."""
    return replace(problem, stages=max(int(problem.stages * ESTIMATE_STAGES), 3))


def estimate(problem, solved, value: dict, robot, tally: Tally, deadline: float | None = None) -> Accuracy:
    """The accuracy of ``solved`` (``rounds.Solved``, whose figures are ``value``) for ``problem``
    (``rounds.Problem``); the second solve's IPOPT work is added to ``tally`` (not its rounds)."""
    N = solved.trajectory.t.size - 1
    J = figure(problem.objective, value)
    margins = solved.margin_excess
    half = half_problem(problem)
    structure, is_cached = half.prediction()
    if structure.stages >= N:
        return Accuracy(None, margins=margins, stages=N, reason="the stages cannot be halved")
    pace = cost.pace(tally.seconds, problem.prediction()[0])  # as slow as the answer's solve
    if deadline is not None and time.perf_counter() + cost.solve_seconds(structure, is_cached, pace) > deadline:
        return Accuracy(None, margins=margins, stages=N, reason="no time left for the second solve")
    own = Tally(stop_at=tally.stop_at)
    try:
        other = half.solve(own, deadline)
    except ToppError as err:
        return Accuracy(None, margins=margins, stages=N, reason=f"the second solve failed: {err}")
    finally:
        tally.iterations += own.iterations
        tally.seconds += own.seconds
        tally.cpu_seconds += own.cpu_seconds
    Nh = other.trajectory.t.size - 1
    if Nh >= N:  # the half layout grouped back to as many stages: no second resolution to compare
        return Accuracy(None, margins=margins, stages=N, reason="the stages cannot be halved")
    Jh = figure(problem.objective, figures(other.trajectory, robot, problem.weights))
    discretisation = abs(Jh - J) / ((N / Nh) ** ORDER - 1.0)
    excess = (discretisation + max(margins, 0.0)) / abs(J) if J != 0 else None
    return Accuracy(excess, discretisation, margins, N, Nh, Jh, None if excess is not None else "the objective is 0")
