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

    @classmethod
    def for_robot(
        cls,
        robot,
        dof: int,
        joint_names,
        *,
        velocity=None,
        acceleration=None,
        jerk=None,
        torque=None,
        torque_from_model: bool = False,
    ) -> "Limits":
        """Given limits completed from the robot model (None: kinematic limits only).

        Velocity defaults to the model's URDF limits (unlimited for joints that declare none);
        ``torque_from_model`` takes the URDF effort limits, which every joint must declare;
        position limits always come from the model. Raises InvalidInput when a joint would be
        bounded by nothing, or torque limits are given without a model.
        """
        given = cls.create(dof, joint_names, velocity=velocity, acceleration=acceleration, jerk=jerk, torque=torque)
        if (torque is not None or torque_from_model) and robot is None:
            raise InvalidInput(
                "torque limits need a robot model: give 'robot' (a built-in name or URDF)",
                field=("limits", "torque"),
            )
        velocity_, torque_ = given.velocity, given.torque
        if velocity_ is None and robot is not None and np.isfinite(robot.velocity_limit).any():
            velocity_ = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, np.inf)
        if torque_from_model:
            missing = [n for n, e in zip(joint_names, robot.effort_limit) if not np.isfinite(e)]
            if missing:
                raise InvalidInput(
                    f"the model declares no effort limit for {missing}; give limits.torque as numbers",
                    field=("limits", "torque"),
                )
            torque_ = robot.effort_limit.copy()
        if given.acceleration is None and torque_ is None:
            speeds = velocity_ if velocity_ is not None else np.full(dof, np.inf)
            unbounded = [n for n, v in zip(joint_names, speeds) if not np.isfinite(v)]
            if unbounded:
                raise InvalidInput(
                    f"no limit bounds the motion of {unbounded}"
                    + (": the model declares no velocity limit for them" if robot is not None else "")
                    + "; give limits.velocity or limits.acceleration",
                    field=("limits",),
                )
        return cls(
            velocity_,
            given.acceleration,
            given.jerk,
            torque_,
            robot.position_lower if robot is not None else None,
            robot.position_upper if robot is not None else None,
        )

    def limited(self) -> dict[str, np.ndarray]:
        """The limited rate quantities (velocity, acceleration, jerk, torque) and their arrays."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in QUANTITIES and getattr(self, f.name) is not None}
