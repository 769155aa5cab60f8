"""Symmetric joint limits |x_j| <= limit_j of a motion.

``Limits`` holds, for each limited quantity, an array of shape (n_joints,) of positive numbers or
``None`` when the quantity is not limited: ``velocity`` (rad/s or m/s), ``acceleration`` (rad/s^2 or
m/s^2), ``jerk`` (rad/s^3 or m/s^3), ``torque`` (N m or N). A scalar applies to every joint.
``position_lower`` / ``position_upper`` (rad or m) are checked, not optimised: the path is fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .errors import InvalidInput

QUANTITIES = ("velocity", "acceleration", "jerk", "torque")


def joint_vector(value, dof: int, name: str, joint_names=None) -> np.ndarray | None:
    """A positive finite limit per joint, shape (dof,), from a scalar or a sequence; None stays None."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dof, float(arr))
        per_joint = False
    elif arr.shape == (dof,):
        per_joint = True
    else:
        raise InvalidInput(
            f"limits.{name} must be a number or one number per joint ({dof}), got {arr.size}",
            field=("limits", name),
        )
    for j, v in enumerate(arr):
        if not (np.isfinite(v) and v > 0):
            where = ("limits", name, j) if per_joint else ("limits", name)
            joint = joint_names[j] if joint_names is not None else j
            raise InvalidInput(
                f"{name} limit of joint {joint} must be a positive finite number, got {v:g}",
                field=where,
                joint=joint,
                value=float(v),
            )
    return arr


@dataclass(frozen=True)
class Limits:
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    jerk: np.ndarray | None = None
    torque: np.ndarray | None = None
    position_lower: np.ndarray | None = None
    position_upper: np.ndarray | None = None

    @classmethod
    def create(cls, dof: int, joint_names=None, **values) -> "Limits":
        """Validated limits for ``dof`` joints; keyword values are scalars or per-joint sequences."""
        kinematic = {q: joint_vector(values.get(q), dof, q, joint_names) for q in QUANTITIES}
        lo, hi = values.get("position_lower"), values.get("position_upper")
        return cls(
            **kinematic,
            position_lower=None if lo is None else np.asarray(lo, float),
            position_upper=None if hi is None else np.asarray(hi, float),
        )

    def limited(self) -> dict[str, np.ndarray]:
        """The limited rate quantities (velocity, acceleration, jerk, torque) and their arrays."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in QUANTITIES and getattr(self, f.name) is not None}
