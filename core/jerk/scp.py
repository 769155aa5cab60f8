"""Sequential linear programming on one grid: the jerk-limited minimum time of a ``Model``.

Each iteration k solves an LP (HiGHS, warm-started from the last basis: ``core.jerk.lp``)

    min  g_k . z        g_k = dT/dz at z_k (the time, linearised; T is convex in z)
    s.t. the stage equalities (their corrections c from z_k) and the boundary speeds,
         FLOOR x_k <= x(point) <= X_k(point) at every evaluation point (speed limits folded in),
         acceleration and torque rows, and jerk rows with v and 1 / h frozen (``Model.rows``).

The floor keeps the linearised time from preferring a stop inside the path (infinitely slow,
which a linear objective does not see); it is dropped for an LP it makes infeasible. Two phases:

1. Picard: v and 1 / h frozen at F_k, the geometric mean of the last frozen values and x_k
   (damped: the jerk's frozen factors make x_k+1 ~ 1 / sqrt(x_k), which alternates undamped),
   X_k = (1 + ``PICARD_DELTA``) x_k; until the time changes by less than ``PICARD_TOLERANCE``
   twice in a row, or x moves by less than that anywhere, at most ``PICARD_ITERATIONS``.
2. Conservative: frozen at X_k = (1 + ``DELTA_END``) x_k, the bound the same LP imposes, so the
   rows imply the true ones (v <= sqrt(X); 1 / h at the raised speeds) and every iterate of this
   phase is feasible for the model; until the time stops improving by ``TOLERANCE``. From the best
   (shortest) iterate of this phase, the same LP again until the stage relations hold with the c
   of the answer itself (``CONSISTENCY``; each LP takes c from the iterate before it).

The first LP starts from the caller's bound (TOPP-RA's solution, or another grid's widened) with
everything frozen there: feasible for the model too. It must succeed (else ``SolverFailed``); an LP
that fails later (HiGHS stops on numerics) ends its phase, and the answer is the best
model-feasible iterate so far.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import SolverFailed
from .lp import LPFailed, WarmLP
from .model import Model

PICARD_DELTA = 0.25
PICARD_ITERATIONS = 10
PICARD_TOLERANCE = 2e-3
DELTA_END = 5e-4
TOLERANCE = 1e-4
MAX_ITERATIONS = 16
CONSISTENCY = 1e-7  # of the largest x: the stage relations' residual at the answer, at most
CONSISTENCY_ITERATIONS = 4
FLOOR = 0.1  # of the bound (first LP) or of the last x (then): the trust region's lower side


@dataclass
class ScpResult:
    """z (2 (N+1),) of the answer, its duration (s), the duration of every iterate, LP seconds."""

    z: np.ndarray
    duration: float
    durations: list[float] = field(default_factory=list)
    lp_seconds: float = 0.0


def solve(model: Model, x_bound0: np.ndarray, z0: np.ndarray, margins: dict[str, np.ndarray],
          iterations: int = MAX_ITERATIONS, picard: bool = True) -> ScpResult:
    """Iterate from the bound ``x_bound0`` (N, F) on x at the evaluation points and the
    linearisation point z0 (2 (N+1),); ``margins`` per quantity and stage (N,); at most
    ``iterations`` LPs; ``picard`` False: the conservative phase only (a start that is already
    near the answer, e.g. the same grid with tighter margins)."""
    lb_z, ub_z = model.variable_bounds()
    zeros = np.zeros(model.N)
    lp = WarmLP()
    lp_s = 0.0

    def step(z, bound, floor, frozen=None):
        nonlocal lp_s
        A_eq = model.equalities(model.corrections(z))
        A, lb, ub = model.rows(bound, margins, z, frozen)
        if floor is not None:  # the trust region's lower side, on the x rows (the first N F)
            lb = lb.copy()
            lb[: floor.size] = np.minimum(floor.ravel(), ub[: floor.size])
        t0 = time.perf_counter()
        try:
            result = lp.solve(model.gradient(z), sp.vstack([A_eq, A]), np.concatenate([zeros, lb]),
                              np.concatenate([zeros, ub]), lb_z, ub_z, model.scales(bound, margins))
        except LPFailed as exc:
            lp_s += time.perf_counter() - t0  # this LP only: the retry below times its own
            if floor is not None:  # the floor can cut off every point: without it
                return step(z, bound, None, frozen)
            raise SolverFailed(
                f"the LP of the jerk-limited minimum time has no solution ({exc.status}): no trajectory "
                "is returned; looser limits or other boundary speeds may help",
                field=("limits", "jerk"), status="lp-" + exc.status,
            ) from None
        lp_s += time.perf_counter() - t0
        return result

    z = step(z0, x_bound0, FLOOR * x_bound0)  # the first LP must succeed: nothing to fall back on
    x = np.maximum(model.point_x(z), 0.0)
    durations = [model.duration(z)]
    first = (durations[0], z)  # frozen at its own bound: feasible for the model
    frozen, calm = x, 0
    for _ in range(min(PICARD_ITERATIONS, iterations - 2) if picard else 0):
        try:
            z_new = step(z, (1.0 + PICARD_DELTA) * x, FLOOR * x, frozen)
        except SolverFailed:  # numerics (HiGHS's status Unknown): on with the conservative phase
            break
        x_new = np.maximum(model.point_x(z_new), 0.0)
        durations.append(model.duration(z_new))
        moved = float(np.max(np.abs(x_new - x) / np.maximum(x, 1e-300), where=x > 0, initial=0.0))
        z, x = z_new, x_new
        frozen = np.sqrt(frozen * x)
        calm = calm + 1 if abs(durations[-1] - durations[-2]) < PICARD_TOLERANCE * durations[-1] else 0
        if moved < PICARD_TOLERANCE or calm >= 2:
            break
    best = (np.inf, z)
    while len(durations) < iterations or best[0] == np.inf:
        try:
            z = step(z, (1.0 + DELTA_END) * x, FLOOR * x)
        except SolverFailed:
            if best[0] == np.inf:
                best = first
            break
        x = np.maximum(model.point_x(z), 0.0)
        durations.append(model.duration(z))
        done = durations[-1] > best[0] * (1 - TOLERANCE)
        if durations[-1] < best[0]:
            best = (durations[-1], z)
        if done:
            break
    if best[0] > first[0]:  # a diverged Picard phase can lead this one to a crawl: never slower than the first
        best = first
    z = best[1]
    for _ in range(CONSISTENCY_ITERATIONS):  # the LP's c lags one iterate: solve again until it holds
        if model.inconsistency(z) <= CONSISTENCY:
            break
        x = np.maximum(model.point_x(z), 0.0)
        try:
            z = step(z, (1.0 + DELTA_END) * x, FLOOR * x)
        except SolverFailed:
            break
        durations.append(model.duration(z))
    return ScpResult(z, model.duration(z), durations, lp_s)
