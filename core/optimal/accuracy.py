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
below which ``converged`` is true. None (and not converged) when the second solve fails, cannot
halve the stages (a layout with 3 stages per segment already: the half problem's has more than
``MAX_HALF`` of the answer's), would pass the deadline, or takes more than ``ESTIMATE_SHARE`` x
the answer's time (+ ``ESTIMATE_FLOOR_S``): the estimate is optional, and the answer is not held
back for it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from ..errors import OutOfTime, ToppError
from . import cost
from .figures import figures
from .solve import Tally

ORDER = 2  # J(N) - J* ~ N^-ORDER (measured: see the module docstring)
CONVERGED = 1e-2  # estimated_excess at most this: converged
ESTIMATE_STAGES = 0.5  # the second solve's stages, a fraction of the answer's
# ... where the layout has room: beyond this fraction of the answer's (a blended path's short
# blends take 2 stages each) the two solves' difference is amplified more than it says (55 of 60
# stages: 5.3 x; at 0.9, 4.3 x), and on a 20-waypoint blended walk that second solve cost 3.5 x the
# answer's. The benchmark's 200-waypoint cubic path has 54 of 61.
MAX_HALF = 0.9
# The second solve stops after this x the answer's wall time (``estimate``'s answer_seconds), +
# ESTIMATE_FLOOR_S: on half the stages it should take about half. Measured (2026-12-25, 34 Panda
# jerk / energy requests: random-walk paths of 5-20 waypoints, blended and cubic, the README's and
# the benchmark's; against the answer's IPOPT time): it took 0.45-1.5 x the answer's on 26, 1.6-2.9
# x on 5 (the 3 over 2 x on energy answers of ~1 s, 1.3-1.6e-2 above their optimum, unconverged
# either way), and 5.7-7.5 x on three blended walks of 10-20 waypoints (4.4-6.9 s after a 0.8-1.0 s
# answer, to the budget's end on one); at 3 x, a blended 20-waypoint planner path still answered
# after 8.1 s, its answer ready at 2 s.
ESTIMATE_SHARE = 1.5
ESTIMATE_FLOOR_S = 1.0  # s: room for the half problem's NLP build where the answer's was cached, and for load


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


def estimate(problem, solved, value: dict, robot, tally: Tally, deadline: float | None = None, *,
             answer_seconds: float) -> Accuracy:
    """The accuracy of ``solved`` (``rounds.Solved``, whose figures are ``value``) for ``problem``
    (``rounds.Problem``); the second solve's IPOPT work is added to ``tally`` (not its rounds).
    ``answer_seconds``: the wall time of the answer's ``Problem.solve`` (its NLP builds, rounds and
    checks with its IPOPT solves), what the second solve's whole wall time is held to."""
    N = solved.trajectory.t.size - 1
    J = figure(problem.objective, value)
    margins = solved.margin_excess
    half = half_problem(problem)
    structure, is_cached = half.prediction()
    if structure.stages > MAX_HALF * N:
        return Accuracy(None, margins=margins, stages=N, reason="the stages cannot be halved")
    pace = cost.pace(tally.seconds, problem.prediction()[0])  # as slow as the answer's solve
    allowed = time.perf_counter() + ESTIMATE_SHARE * answer_seconds + ESTIMATE_FLOOR_S
    stop = allowed if deadline is None else min(deadline, allowed)
    if time.perf_counter() + cost.solve_seconds(structure, is_cached, pace) > stop:
        return Accuracy(None, margins=margins, stages=N, reason="no time left for the second solve")
    own = Tally(stop_at=stop if tally.stop_at is None else min(tally.stop_at, stop))
    # The one-segment-per-piece layout, where the grouped one fails, only if it is coarser enough
    fallback = half.layout(False).stages <= MAX_HALF * N
    try:
        other = half.solve(own, stop, fallback=fallback)
    except OutOfTime:
        return Accuracy(None, margins=margins, stages=N, reason="the second solve did not finish in its time")
    except ToppError as err:
        return Accuracy(None, margins=margins, stages=N, reason=f"the second solve failed: {err}")
    finally:
        tally.iterations += own.iterations
        tally.seconds += own.seconds
        tally.cpu_seconds += own.cpu_seconds
    Nh = other.trajectory.t.size - 1
    if Nh > MAX_HALF * N:
        return Accuracy(None, margins=margins, stages=N, half_stages=Nh,
                        reason=f"the second solve's layout has {Nh} of the answer's {N} stages")
    Jh = figure(problem.objective, figures(other.trajectory, robot, problem.weights))
    discretisation = abs(Jh - J) / ((N / Nh) ** ORDER - 1.0)
    excess = (discretisation + max(margins, 0.0)) / abs(J) if J != 0 else None
    return Accuracy(excess, discretisation, margins, N, Nh, Jh, None if excess is not None else "the objective is 0")
