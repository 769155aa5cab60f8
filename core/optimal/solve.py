"""Running IPOPT: one solve after another on one NLP, each from the last, and what is accepted.

The first solve of an ``Nlp`` (``build.nlp``) starts from x0 alone, its objective scaled to about
1 at a reference point (a smooth motion of the same total time, ``rounds.Attempt.reference``; x0
where there is none); every later one from x0 and the last solve's multipliers (``Nlp.warm``), at
the same scale. Not at x0 for jerk and energy: a TOPP-RA warm start under velocity limits alone
has its speed steps in the continuity residuals and no jerk in its stages, so the objective at x0
was 7e-28 and its scale 1.5e27 (IPOPT: Error_In_Step_Computation). IPOPT sees x, its bounds and the
total time in ``NlpData.units`` (``layout.Units``); a solve takes and gives x in SI units. A solve
is accepted when IPOPT's return status is one of ``ACCEPTED`` and its stages join
(``check_continuity``); anything else raises ``SolverFailed`` with ``details["status"]``. IPOPT
iterations and seconds, and (grid points, duration) of every solve, are tallied over all solves of
one optimise call (``Tally``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import OutOfTime, SolverFailed
from .build import Nlp
from .layout import Parameters, Units, Variables

ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# User_Requested_Stop: Tally.stop_at passed (build.Nlp.stop)
OUT_OF_TIME = ("Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded", "User_Requested_Stop")
CONTINUITY_TOLERANCE = 1e-7  # relative to each state's largest magnitude (and 1)


@dataclass(frozen=True)
class NlpData:
    """The numbers of one solve: p without its objective scale (``Parameters.pack``, its ``units``
    block those of ``units``), bounds of x (``Variables.pack``, SI units) and of the constraints g
    (the last, the total time, in s)."""

    p: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    units: Units


@dataclass
class Tally:
    """What the solves of one optimise call add up to: (grid points, duration in s) per solve,
    IPOPT iterations, wall and CPU seconds in all."""

    rounds: list[tuple[int, float]] = field(default_factory=list)
    iterations: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0  # process CPU time in IPOPT (what core.optimal.cost is measured in)
    stop_at: float | None = None  # time.perf_counter() at which every IPOPT solve stops (None: never)


class Solver:
    """The solves of one ``Nlp``, each warm-started from the last; counted in ``tally``."""

    def __init__(self, nlp: Nlp, tally: Tally):
        self.nlp, self.tally = nlp, tally
        self.scale: float | None = None  # of the objective, fixed by the first solve
        self.lam_x: np.ndarray | None = None  # multipliers of the last solve
        self.lam_g: np.ndarray | None = None

    def solve(self, data: NlpData, x0: np.ndarray, reference: np.ndarray | None = None) -> tuple[np.ndarray, str]:
        """The solution x from x0 (SI units both) and IPOPT's return status; SolverFailed if it is
        not accepted. ``reference``: the point (SI units) the first solve scales the objective to 1 at."""
        unit = data.units.of(self.nlp.variables)
        lbg, ubg = data.lbg.copy(), data.ubg.copy()
        lbg[-1], ubg[-1] = lbg[-1] / data.units.time, ubg[-1] / data.units.time  # the total time, in tau
        bounds = {"lbx": data.lbx / unit, "ubx": data.ubx / unit, "lbg": lbg, "ubg": ubg}
        x0 = x0 / unit
        self.nlp.stop.at = self.tally.stop_at
        if self.lam_g is not None:
            scale = self.scale
            p = Parameters.scaled(data.p, scale)
            t0, c0 = time.perf_counter(), time.process_time()
            solver = self.nlp.warm()
            sol = solver(x0=x0, p=p, **bounds, lam_x0=self.lam_x, lam_g0=self.lam_g)
        else:
            at = x0 if reference is None else reference / unit
            f0 = abs(float(self.nlp.objective(at, Parameters.scaled(data.p, 1.0))))
            if not f0 > 0:
                f0 = abs(float(self.nlp.objective(x0, Parameters.scaled(data.p, 1.0))))
            scale = 1.0 / f0 if f0 > 0 else 1.0  # objective ~1 at the reference
            p = Parameters.scaled(data.p, scale)
            t0, c0 = time.perf_counter(), time.process_time()
            solver = self.nlp.cold
            sol = solver(x0=x0, p=p, **bounds)
        secs, cpu = time.perf_counter() - t0, time.process_time() - c0
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        if status in OUT_OF_TIME:  # ran out while solving: the same body may fit on a less loaded machine
            raise OutOfTime(
                f"IPOPT stopped with status {status} after {iters} iterations ({secs:.3g} s), out of the time "
                "budget: no trajectory is returned. Use fewer gridpoints or waypoints, or a larger time budget "
                "(TOPP_SOLVE_TIMEOUT_S)",
                field=("gridpoints",), budget="time", status=status, iterations=iters,
            )
        if status not in ACCEPTED:
            advice = ("Near the minimum time the smooth objectives need more stages than the default (gridpoints) "
                      "or more time (duration, time_factor); a jerk limit far below what the path needs has the "
                      "same effect")
            raise SolverFailed(
                f"IPOPT stopped with status {status} after {iters} iterations ({secs:.3g} s): no trajectory "
                f"is returned. {advice}",
                field=("objective",),
                status=status,
                iterations=iters,
            )
        self.scale, self.lam_x, self.lam_g = scale, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        x = np.asarray(sol["x"]).ravel() * unit
        self.tally.iterations += iters
        self.tally.seconds += secs
        self.tally.cpu_seconds += cpu
        check_continuity(self.nlp.variables, x, status, self.tally.iterations, data.units)
        return x, status


def check_continuity(variables: Variables, x: np.ndarray, status: str, iterations: int,
                     units: Units | None = None) -> None:
    """SolverFailed when the stages of x do not join: IPOPT accepts (Solved_To_Acceptable_Level) with a
    constraint violation up to 1e-2, and the dense check, which looks at limits, would not see the
    jump of position, speed or acceleration at a node that such a violation means. ``status`` and
    ``iterations``: IPOPT's, for the message; ``units``: those of the solve (``Variables.jumps``)."""
    jump = variables.jumps(x, units)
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
