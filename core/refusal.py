"""The refusal policy: a trajectory that fails the dense check is never returned.

Each refusal is one of core's typed errors with the quantity, joint, time and ratio of the worst
sample and a hint naming the field to change (``core.verify.Check`` in, SolverFailed out).
"""

from __future__ import annotations

from . import verify
from .errors import SolverFailed


def raise_if_discontinuous(report: verify.Check, names) -> None:
    """A step of position or velocity at a breakpoint is a solver defect, not a limit to relax:
    refused as solver-failed with status discontinuous, naming the joint and the time."""
    steps = [(q, w) for q, w in report.worst.items() if q in verify.JUMPS and w.ratio > 1.0 + report.tolerance]
    if not steps:
        return
    quantity, worst = max(steps, key=lambda item: item[1].ratio)
    what = quantity.removesuffix("_jump")
    raise SolverFailed(
        f"the computed motion is discontinuous: the {what} of {names[worst.joint]} steps by {worst.value:.3g} "
        f"at t={worst.time:.6g} s (allowed {worst.limit:.3g}); this is a defect of the solver, please report it",
        status="discontinuous",
        limit=quantity,
        joint=names[worst.joint],
        time=worst.time,
        value=worst.value,
    )


def raise_limits_not_met(
    report: verify.Check, names, grid_size: int, user_grid: bool, frame=None, hint: str | None = None
) -> None:
    """A trajectory that fails the dense check is never returned: say where and by how much.
    ``hint``: the solver's advice (CasADi objectives: more stages or more time), pointing at gridpoints."""
    raise_if_discontinuous(report, names)
    over = [(q, w) for q, w in report.worst.items() if w.ratio > 1.0 + report.tolerance]
    if not over:  # infeasible with no ratio over the tolerance: a ratio is not a number
        raise SolverFailed(
            f"the trajectory found on {grid_size} grid points has values that are not numbers "
            f"({', '.join(q for q, w in report.worst.items() if w.ratio != w.ratio)}); this is a defect of the "
            "solver, please report it",
            status="not-finite",
        )
    quantity, worst = max(over, key=lambda item: item[1].ratio)
    field = ("gridpoints",) if user_grid else ("waypoints",) if frame is None else ("cartesian",)
    if hint is not None:
        field = ("gridpoints",)
    elif user_grid:
        hint = "use more gridpoints, or omit gridpoints for the automatic grid"
    elif frame is None:
        hint = "the path bends too sharply for the grid budget: smooth it or use fewer waypoints"
    else:
        hint = (
            "the joint path that follows the poses bends too sharply for the grid budget (corners between "
            "poses, or close to a singularity): round the corners with intermediate poses"
        )
    where = verify.label(names, worst.joint, frame)
    raise SolverFailed(
        f"the trajectory found on {grid_size} grid points exceeds the {quantity} limit of {where} by "
        f"{100 * (worst.ratio - 1):.3g}% at t={worst.time:.4g} s (dense check tolerance "
        f"{100 * report.tolerance:g}%); {hint}",
        field=field,
        status="limits-not-met",
        limit=quantity,
        joint=where,
        time=worst.time,
        ratio=worst.ratio,
        gridpoints=grid_size,
    )
