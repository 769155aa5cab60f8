"""What every profile returns, and per-joint parameters that know which request field they came from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import FieldPath
from .polynomial import PiecewisePolynomial


@dataclass
class Profile:
    """A profile's trajectory with its timing.

    ``segments``: one dict per segment of the motion (one for point-to-point profiles) with
    ``start`` and ``end`` in s and the phase data that applies (per-joint lists).
    ``extra``: further response fields (``blends``, ``via_velocities``, ``minimum``, ...).
    ``notes``: plain-language facts a user must know about the profile (impulsive derivatives, ...).
    """

    trajectory: PiecewisePolynomial
    segments: list[dict]
    notes: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)


def uniform(values: np.ndarray) -> bool:
    """Whether every joint has the same value."""
    return bool(np.all(values == values[0]))


@dataclass(frozen=True)
class JointParam:
    """A per-joint value (n,) and the request field it came from (for error pointers).

    ``per_joint`` False: the request gave one number for all joints, so errors point at the field
    itself instead of an element.
    """

    values: np.ndarray
    field: FieldPath
    per_joint: bool = True

    @classmethod
    def from_limit(cls, values: np.ndarray, field: FieldPath) -> JointParam:
        """A limit's values: one number for all joints may have been sent as a scalar, so errors
        then point at the field itself (a list of equal numbers is pointed at as a whole too)."""
        return cls(values, field, not uniform(values))

    def at(self, j: int) -> FieldPath:
        return self.field + (j,) if self.per_joint else self.field
