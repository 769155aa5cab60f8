"""What one request may cost: its sizes (waypoints, joints, grid), its output and its time.

Counts are waypoints (or poses), joints, grid points, samples (one per output time) and samples x
joints; time in s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .errors import BudgetExceeded, OutOfTime
from .trajectory import Sampling, sample_times

# Per sample a joint carries 5 values (position ... torque); a frame pose 7 (xyz, quaternion).
FRAME_POSE_JOINTS = 2  # joint-equivalents a task-space answer adds per sample, rounded up
# Bytes of one sampled value in the JSON answer at most: 17 significant digits, sign, point,
# exponent and separator (orjson writes the shortest round-trip form, usually fewer).
BYTES_PER_VALUE = 24


@dataclass(frozen=True)
class Budget:
    """What one request may cost: sizes, output (samples; samples x joints) and time (s, None: unbounded).

    ``time_s`` bounds the solve (the service's pool kills a worker past it: a 504). The CasADi
    objectives predict their cost before solving and refuse a request predicted over half of it
    (BudgetExceeded at gridpoints, ``core.optimal.cost``); IPOPT stops itself at 80% of it."""

    max_samples: int = 100_000
    max_output_values: int = 1_000_000
    time_s: float | None = None
    max_waypoints: int = 2_000  # also poses of a task-space path
    max_joints: int = 32
    max_gridpoints: int = 20_001
    max_response_bytes: int = 25_000_000  # the uncompressed answer, estimated from its samples

    def check_count(self, what: str, count: int, field: tuple) -> None:
        """Refuse ``count`` of ``what`` ("waypoints", "poses", "joints", "gridpoints") over its cap."""
        cap = {"waypoints": self.max_waypoints, "poses": self.max_waypoints, "joints": self.max_joints,
               "gridpoints": self.max_gridpoints}[what]
        if count > cap:
            message = (f"gridpoints {count} exceeds the cap of {cap}" if what == "gridpoints"
                       else f"{count} {what} exceed the cap of {cap}")
            raise BudgetExceeded(message, field=field, cap=cap)

    def check_samples(
        self, duration: float, sampling: Sampling, dof: int, frame: bool = False, waypoints: int = 0
    ) -> None:
        """Refuse an output over the cap before building it (BudgetExceeded on the sampling field).

        Counts samples x joints, plus FRAME_POSE_JOINTS per sample for a frame's poses."""
        width = dof + (FRAME_POSE_JOINTS if frame else 0)
        per_sample = BYTES_PER_VALUE * (1 + 5 * dof + (7 if frame else 0))  # time, joints, frame pose
        cap = min(self.max_samples, self.max_output_values // width, self.max_response_bytes // per_sample)
        where = f"the cap is {cap} for {dof} joints{' and a frame pose' if frame else ''}"
        if cap == self.max_response_bytes // per_sample:
            where += f" (an answer of at most {self.max_response_bytes} bytes)"
        if sampling.count is not None or sampling.at_waypoints:
            n_out, name = (sampling.count, "sample_count") if sampling.count is not None else (
                waypoints, "sample_at_waypoints")
            if n_out > cap:
                raise BudgetExceeded(f"{name} gives {n_out} samples; {where}", field=(name,), budget="samples",
                                     cap=cap)
            return
        period = sampling.step
        # Count before building: a tiny sample_period would otherwise allocate what it is refused for.
        ratio = duration / period
        n_out = len(sample_times(duration, period)) if ratio < 2 * self.max_samples else ratio + 1
        if n_out > cap:
            raise BudgetExceeded(
                f"sample_period {period:g} s gives {n_out:.3g} samples over {duration:.4g} s; {where}: use "
                f"sample_period >= {duration / (cap - 1):.3g}",
                field=("sample_period",),
                budget="samples",
                cap=cap,
            )


@dataclass(frozen=True)
class Deadline:
    """The wall-clock end of a solve (``end``, in ``time.perf_counter`` seconds) and the time
    budget it was set from (``budget_s``, s), handed down to the solvers' inner loops so that
    each step (one LP) gets the time that is left and a solve that has none left stops with an
    ``OutOfTime`` (``exceeded``; a prediction over the budget before the solve is a
    ``BudgetExceeded``)."""

    end: float
    budget_s: float

    @classmethod
    def after(cls, seconds: float, start: float | None = None) -> Deadline:
        """``seconds`` from ``start`` (a ``time.perf_counter`` reading; None: now)."""
        return cls((time.perf_counter() if start is None else start) + seconds, seconds)

    def remaining(self) -> float:
        """Seconds left (<= 0: past it)."""
        return self.end - time.perf_counter()

    def exceeded(self, message: str, field: tuple, **details) -> OutOfTime:
        """The error of a solve out of its time (``message`` says what ran out and what to change,
        ``field`` what to change first)."""
        return OutOfTime(message, field=field, budget="time", time_budget_s=self.budget_s, **details)

    def before(self, seconds: float) -> Deadline:
        """This deadline ``seconds`` earlier: for a step that must leave that much to the steps after it."""
        return Deadline(self.end - seconds, self.budget_s)


DEFAULT_BUDGET = Budget()  # the default of core's solve functions (frozen: one shared instance is safe)
