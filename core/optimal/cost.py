"""What a CasADi solve costs before it runs: the prediction behind refusing a request that cannot
finish within its time budget (``check``), so that the service's 504 is left for the unforeseen.

A problem ``Structure`` is N stages, K collocation points per stage, n joints, L limited joint
quantities (+ 2 with a frame speed limit), with or without dynamics. Its cost, in s:

    build (once per structure and worker process, ``build.nlp``)   BUILD_S + BUILD_STAGE_S N
    one IPOPT iteration     N K (POINT_S + n (JOINT_S + QUANTITY_S (L + 2 dynamics))) (1 + N / DYNAMICS_STAGES)

(the last factor with dynamics only) and a cold solve ``TYPICAL_ITERATIONS`` iterations, for the
energy objective x (1 + N / ENERGY_ITERATION_STAGES).
``Prediction`` adds what one optimise call runs: its solve at N and the solve at about N / 2
stages of the accuracy estimate (``accuracy``), each with its build where its structure is not
cached yet. The constants are a typical cost on the idle 2-core VM the service is benchmarked on,
from measurements (below); rounds, re-assigned points, the one-segment-per-piece fallback and a
loaded machine come on top. ``check`` refuses a request whose prediction exceeds ``SHARE`` (half)
of its time budget: what it refuses would not finish in the budget unless the prediction were 2 x
too high, and what it admits finishes in the budget unless it is 2 x too low (the 504 is then for
the unforeseen). Later steps of a call (``solve_seconds`` with ``speed``) scale the prediction by
the speed measured on its first solve.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import BudgetExceeded

# Measured with tests/bench/bench_optimal_cost.py and by hand, 2026-12-16 on the 2-core x86_64 VM
# under a load average of 2.4-3.4 from other work (CPU s, least of 3): per stage and collocation point
# of one IPOPT iteration 21-36 us for one joint with velocity (and acceleration) limits, 160-213 us for
# the Panda with velocity and acceleration limits (flat from 30 to 600 stages), 258-290 us with torque
# limits or the energy objective at 30-120 stages, 449 us (jerk) and 695 us (energy) at 300 stages. On
# the idle VM the README's Objectives benchmark (2026-12-14) has 263 ms for 15 iterations of the Panda
# with torque limits at 60 stages: 97 us, 2.7 x less than under load. Divided by 2.7, the model fits:
# 12 us (1 joint, L = 2), 60 us (Panda, L = 2), 97 us (Panda, torque: L + 2 = 5), x 2 at 300 stages
# with dynamics.
POINT_S = 4e-6
JOINT_S = 4.5e-6
QUANTITY_S = 1.77e-6
DYNAMICS_STAGES = 300.0
# NLP build (CPU s): 0.09-0.16 s at 30 stages, 0.17-0.59 s at 120, 0.5-2 s at 240-600.
BUILD_S = 0.05
BUILD_STAGE_S = 1.0e-3
TYPICAL_ITERATIONS = 15  # IPOPT iterations of a cold solve: 11-19 on the bench
# The energy objective is flat near its optimum (gravity dominates the torques) and its iterations
# grow with N: 15-17 at 30-60 stages, 35-75 at 300 (Panda, two waypoints).
ENERGY_ITERATION_STAGES = 300.0
SHARE = 0.5  # of the time budget the prediction may reach


@dataclass(frozen=True)
class Structure:
    """What a solve's cost depends on: N ``stages``, K ``points`` per stage, n ``joints``, L
    ``limited`` constrained quantities per point and joint (a frame speed limit counts 2), and
    ``dynamics`` (torques in the NLP), ``energy`` (its objective)."""

    stages: int
    points: int
    joints: int
    limited: int
    dynamics: bool
    energy: bool = False  # the energy objective

    def iterations(self) -> float:
        """IPOPT iterations of a typical cold solve."""
        return TYPICAL_ITERATIONS * (1.0 + self.stages / ENERGY_ITERATION_STAGES if self.energy else 1.0)

    def iteration_seconds(self) -> float:
        """s of one IPOPT iteration."""
        growth = 1.0 + self.stages / DYNAMICS_STAGES if self.dynamics else 1.0
        return self.stages * self.points * point_seconds(self) * growth

    def build_seconds(self) -> float:
        """s of building its NLP."""
        return BUILD_S + BUILD_STAGE_S * self.stages


def point_seconds(structure: Structure) -> float:
    """s of one IPOPT iteration per stage and collocation point (before the growth with dynamics)."""
    quantities = structure.limited + 2 * structure.dynamics
    return POINT_S + structure.joints * (JOINT_S + QUANTITY_S * quantities)


def solve_seconds(structure: Structure, cached: bool, speed: float = 1.0) -> float:
    """The typical s of one cold solve of ``structure``, with its build unless ``cached``; ``speed``:
    the measured time per predicted time of an earlier solve (1: as predicted)."""
    build = 0.0 if cached else structure.build_seconds()
    return speed * (build + structure.iterations() * structure.iteration_seconds())


def speed(seconds: float, iterations: int, structure: Structure) -> float:
    """Measured per predicted time of ``iterations`` IPOPT iterations on ``structure`` that took
    ``seconds`` (wall): how much slower (> 1) or faster this machine is than the model, now."""
    if iterations <= 0:
        return 1.0
    return max(seconds / (iterations * structure.iteration_seconds()), 0.25)


def pace(seconds: float, structure: Structure) -> float:
    """Measured per predicted time of an optimise call's solves of ``structure`` that took
    ``seconds`` (wall, its rounds included) against one typical cold solve: the machine's speed
    and the problem's own iteration count (a problem that needed twice the typical iterations
    needs them again on half the stages)."""
    predicted = structure.iterations() * structure.iteration_seconds()
    return max(seconds / predicted, 0.25) if seconds > 0 and predicted > 0 else 1.0


@dataclass(frozen=True)
class Prediction:
    """The typical s of an optimise call: its solves, (structure, cached) each."""

    solves: tuple[tuple[Structure, bool], ...]

    @property
    def seconds(self) -> float:
        return sum(solve_seconds(s, cached) for s, cached in self.solves)

    def scaled(self, fraction: float) -> Prediction:
        """The same solves on ``fraction`` of their stages (3 at least)."""
        return Prediction(tuple((replace(s, stages=max(int(s.stages * fraction), 3)), cached)
                                for s, cached in self.solves))

    def fitting(self, asked: int, seconds: float) -> int:
        """The largest stage count (of ``asked``, this prediction's) whose prediction, every solve
        scaled alike, is within ``seconds``; 0 if none from 4 up."""
        lo, hi = 3, asked  # prediction(lo) fits or lo = 3 (none found yet), prediction(hi) does not
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if self.scaled(mid / asked).seconds <= seconds else (lo, mid)
        return lo if lo >= 4 and self.scaled(lo / asked).seconds <= seconds else 0


def check(prediction: Prediction, budget_s: float | None, objective: str, asked: int, spent: float = 0.0,
          least: int = 4) -> None:
    """BudgetExceeded (at gridpoints) when the prediction exceeds ``SHARE`` of what is left of
    ``budget_s`` after ``spent`` s: what it predicts, from what, and the stage count that would fit.
    ``asked``: the stages asked for; ``least``: the fewest the path's layout takes, whatever is
    asked (no stage count below it is suggested)."""
    if budget_s is None:
        return
    seconds = prediction.seconds
    left = SHARE * budget_s - spent
    if seconds <= left:
        return
    main = prediction.solves[0][0]
    fit = prediction.fitting(asked, left)
    fit = fit if fit >= max(4, least) else 0
    advice = f"gridpoints <= {fit + 1}, " if fit else ""
    raise BudgetExceeded(
        f"objective {objective} on {main.stages} stages x {main.points} points, {main.joints} joints is predicted "
        f"to take {seconds:.3g} s (IPOPT and its builds, {len(prediction.solves)} solves: the answer and its "
        f"accuracy estimate), over half the time budget of {budget_s:g} s: use {advice}fewer waypoints (this "
        f"path's pieces take {least} stages at least), or a larger time budget (TOPP_SOLVE_TIMEOUT_S)",
        field=("gridpoints",),
        budget="time",
        predicted_s=seconds,
        time_budget_s=budget_s,
        stages=main.stages,
        suggested_gridpoints=fit + 1 if fit else None,
    )
