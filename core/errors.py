"""Typed errors of the domain.

Every failure the core can report is one of four kinds, each carrying structured fields so that a
caller (the HTTP layer, a test, a script) can say exactly what went wrong without parsing text:

- ``InvalidInput``: the problem is ill-posed (shapes, values, unknown names).
- ``Infeasible``: the problem is well-posed but no trajectory satisfies its limits.
- ``SolverFailed``: a numerical solver gave up on a problem that may be feasible.
- ``BudgetExceeded``: a size or time budget was hit before an answer was found.

``field`` names the offending input as a path of keys and indices in the vocabulary of the public
contract, e.g. ``("waypoints", 3)`` or ``("limits", "torque", 1)``; the web layer turns it into a
JSON pointer. ``details`` holds the quantities (joint, limit, value, path position ``s``, ...).
"""

from __future__ import annotations

from typing import Any

FieldPath = tuple[str | int, ...]


class ToppError(Exception):
    """Base class of every error the core raises on purpose."""

    def __init__(self, message: str, *, field: FieldPath | None = None, **details: Any) -> None:
        super().__init__(message)
        self.message = message
        self.field = tuple(field) if field is not None else None
        self.details = details

    def __reduce__(self):  # keep keyword fields across process boundaries (worker pool)
        return (_rebuild, (type(self), self.message, self.field, self.details))

    def __str__(self) -> str:
        return self.message


def _rebuild(cls: type[ToppError], message: str, field: FieldPath | None, details: dict) -> ToppError:
    return cls(message, field=field, **details)


class InvalidInput(ToppError):
    """The problem is ill-posed: wrong shape, non-finite or non-positive value, unknown name."""


class Infeasible(ToppError):
    """No trajectory along the path satisfies the limits.

    ``details`` names the limit (``limit``: "velocity" | "acceleration" | "torque" | ...), the joint,
    and the path position ``s`` where it fails, with the values involved where they are known.
    """


class SolverFailed(ToppError):
    """A numerical solver stopped without a usable answer (``details["status"]`` says why)."""


class BudgetExceeded(ToppError):
    """A size or time budget was exceeded (``details["budget"]`` names it, with the value)."""


class OutOfTime(BudgetExceeded):
    """A solve that ran out of its time budget while running (``core.budget.Deadline``), where a
    ``BudgetExceeded`` of budget "time" is one predicted before it runs: the same request may fit
    on a less loaded machine, so the service answers it as the pool's own timeout (504)."""
