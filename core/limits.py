"""Symmetric joint limits |x_j| <= limit_j of a motion.

``Limits`` holds, for each limited quantity, an array of shape (n_joints,) of positive numbers or
``None`` when the quantity is not limited: ``velocity`` (rad/s or m/s), ``acceleration`` (rad/s^2 or
m/s^2), ``jerk`` (rad/s^3 or m/s^3), ``torque`` (N m or N). A scalar applies to every joint.
``position_lower`` / ``position_upper`` (rad or m) are checked, not optimised: the path is fixed.
``cartesian``: a speed limit of a robot frame on a task-space path (a ``core.cartesian.FrameSpeedLimit``,
linear m/s and angular rad/s), or None.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import InvalidInput

if TYPE_CHECKING:
    from .cartesian import FrameSpeedLimit

QUANTITIES = ("velocity", "acceleration", "jerk", "torque")
MODEL = "model"  # a limit read from the robot model


def _is_model(value) -> bool:
    return isinstance(value, str) and value == MODEL


def _listed(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def _from_model(values: np.ndarray, name: str, joint_names, robot: str) -> np.ndarray:
    """The model's ``name`` limits, which every joint must have (InvalidInput naming those that do not)."""
    missing = [n for n, v in zip(joint_names, values, strict=False) if not np.isfinite(v)]
    if missing:
        word = "effort" if name == "torque" else name
        where = "in its URDF" if name in ("velocity", "torque") else "published"
        raise InvalidInput(
            f"robot '{robot}' has no {word} limit for {missing} ({where}); give limits.{name} as numbers",
            field=("limits", name),
            joints=missing,
        )
    return values.copy()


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
    cartesian: FrameSpeedLimit | None = None
    # Where each limit came from (see ``for_robot``) and the scaling factors applied to it.
    sources: dict[str, tuple[str, ...]] = field(default_factory=dict, compare=False)
    scales: dict[str, float] = field(default_factory=dict, compare=False)

    @classmethod
    def create(cls, dof: int, joint_names=None, **values) -> Limits:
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
        velocity_scale: float = 1.0,
        acceleration_scale: float = 1.0,
        frame_speed: bool = False,
    ) -> Limits:
        """The request's limits completed from the robot model (``robot`` None: kinematic limits only).

        Each of ``velocity``, ``acceleration``, ``jerk``, ``torque`` is None (not given), a number or
        one number per joint, or ``MODEL`` (the model's value, which every joint must have).
        Defaults, so that a robot never gets a motion it cannot make called feasible:
        - velocity: the model's URDF limits (unlimited for joints that declare none);
        - with a robot and neither acceleration nor torque given: the model's published
          acceleration limits where it has them and its URDF effort limits as torque limits;
          a joint with neither is an InvalidInput at ``limits`` naming it.
        ``velocity_scale`` multiplies the velocity limits, ``acceleration_scale`` the acceleration
        limits (MoveIt's scaling factors, in (0, 1]); jerk and torque limits are not scaled. A factor
        with nothing to scale is an InvalidInput naming it; ``frame_speed``: a frame speed limit,
        which the velocity factor also scales, is to be added (``with_frame_speed``).
        Position limits always come from the model. ``sources`` records, per quantity and joint,
        whether a limit was given ("request"), asked of the model ("model") or taken from it
        because the request said nothing ("default").
        """
        requested = {"velocity": velocity, "acceleration": acceleration, "jerk": jerk, "torque": torque}
        if robot is None:
            for name, value in requested.items():
                if name == "torque" and value is not None:
                    raise InvalidInput(
                        "torque limits need a robot model: give 'robot' (a built-in name or URDF)",
                        field=("limits", "torque"),
                    )
                if _is_model(value):
                    raise InvalidInput(
                        f'limits.{name} "model" reads the robot model\'s limits: give \'robot\' (a built-in name '
                        "or URDF), or limits as numbers",
                        field=("limits", name),
                    )
        given = cls.create(dof, joint_names, **{q: None if _is_model(v) else v for q, v in requested.items()})
        values = {q: getattr(given, q) for q in QUANTITIES}
        sources = {q: ("request",) * dof for q in QUANTITIES if values[q] is not None}
        if robot is not None:
            model = {
                "velocity": robot.velocity_limit,
                "acceleration": robot.acceleration_limit,
                "jerk": robot.jerk_limit,
                "torque": robot.effort_limit,
            }
            for q, value in requested.items():
                if _is_model(value):
                    values[q] = _from_model(model[q], q, joint_names, robot.name)
                    sources[q] = ("model",) * dof
            if values["velocity"] is None and np.isfinite(robot.velocity_limit).any():
                values["velocity"] = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, np.inf)
                sources["velocity"] = ("default",) * dof
            if acceleration is None and torque is None:
                # All joints or none: a partly infinite bound would reach the solvers.
                if np.isfinite(model["acceleration"]).all():
                    values["acceleration"] = model["acceleration"].copy()
                    sources["acceleration"] = ("default",) * dof
                if np.isfinite(model["torque"]).all():
                    values["torque"] = model["torque"].copy()
                    sources["torque"] = ("default",) * dof
                if values["acceleration"] is None and values["torque"] is None:
                    bare = [n for n, e in zip(joint_names, model["torque"], strict=False) if not np.isfinite(e)]
                    raise InvalidInput(
                        f"robot '{robot.name}' has no effort limit for {bare} and no published acceleration "
                        "limits, so nothing bounds how hard the joints are driven: give limits.acceleration "
                        "or limits.torque",
                        field=("limits",),
                        joints=bare,
                    )
        if values["acceleration"] is None and values["torque"] is None:
            speeds = values["velocity"] if values["velocity"] is not None else np.full(dof, np.inf)
            unbounded = [n for n, v in zip(joint_names, speeds, strict=False) if not np.isfinite(v)]
            if unbounded:
                raise InvalidInput(
                    f"no limit bounds the motion of {unbounded}"
                    + (": the model declares no velocity limit for them" if robot is not None else "")
                    + "; give limits.velocity or limits.acceleration",
                    field=("limits",),
                )
        if acceleration_scale != 1.0 and values["acceleration"] is None:
            raise InvalidInput(
                "max_acceleration_scaling_factor scales acceleration limits, and none applies (a model's "
                "published ones apply only when neither limits.acceleration nor limits.torque is given): give "
                "limits.acceleration (numbers or \"model\"), or remove the factor",
                field=("max_acceleration_scaling_factor",),
            )
        joint_speeds = values["velocity"] is not None and np.isfinite(values["velocity"]).any()
        if velocity_scale != 1.0 and not (joint_speeds or frame_speed):
            raise InvalidInput(
                "max_velocity_scaling_factor scales velocity limits, and none applies"
                + (" (the model declares none)" if robot is not None else "")
                + ": give limits.velocity, or remove the factor",
                field=("max_velocity_scaling_factor",),
            )
        scales = {"velocity": float(velocity_scale), "acceleration": float(acceleration_scale)}
        for q, f in scales.items():
            if values[q] is not None:
                values[q] = values[q] * f
        return cls(
            **values,
            position_lower=robot.position_lower if robot is not None else None,
            position_upper=robot.position_upper if robot is not None else None,
            sources=sources,
            scales=scales,
        )

    def applied(self) -> dict:
        """Every limit in force, per quantity: ``value`` (after scaling; None where a joint is
        unlimited), ``source`` per joint and, for velocity and acceleration, ``scale``; position
        as ``lower`` / ``upper``; ``cartesian``, the frame speed limits. Arrays in joint order; a
        quantity not limited is absent."""
        out = {}
        for q, value in self.limited().items():
            entry = {"value": _listed(value), "source": list(self.sources.get(q, ("request",) * value.size))}
            if q in self.scales:
                entry["scale"] = self.scales[q]
            out[q] = entry
        if self.position_lower is not None and self.position_upper is not None:
            out["position"] = {
                "lower": _listed(self.position_lower),
                "upper": _listed(self.position_upper),
                "source": ["model"] * self.position_lower.size,
            }
        if self.cartesian is not None:
            scale = self.scales.get("velocity", 1.0)  # frame speed limits scale with joint velocity ones
            out["cartesian"] = {
                name: {"value": value, "source": "request", "scale": scale}
                for name, value in (
                    ("linear_velocity", self.cartesian.linear),
                    ("angular_velocity", self.cartesian.angular),
                )
                if value is not None
            }
        return out

    def with_frame_speed(self, frame_speed: FrameSpeedLimit | None) -> Limits:
        """These limits and a speed limit of a robot frame (None: no frame limit), scaled as the joint
        velocity limits are (MoveIt's velocity scaling factor)."""
        scale = self.scales.get("velocity", 1.0)
        if frame_speed is not None and scale != 1.0:
            frame_speed = replace(frame_speed, **{k: None if getattr(frame_speed, k) is None else
                                                  scale * getattr(frame_speed, k) for k in ("linear", "angular")})
        return replace(self, cartesian=frame_speed)

    def along_line(self, slope: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path's own velocity, acceleration and jerk limits on straight lines whose joints move
        ``slope`` (..., n) = |q'_j| per unit of s: there joint j's rates are q'_j times the path's,
        so each is min_j limit_j / |q'_j| over the moving joints; arrays of shape (...), inf where
        none binds (the quantity is not limited, or no joint moves)."""
        slope = np.asarray(slope, float)
        bounds = []
        for limit in (self.velocity, self.acceleration, self.jerk):
            if limit is None:
                bounds.append(np.full(slope.shape[:-1], np.inf))
                continue
            with np.errstate(divide="ignore"):
                bounds.append(np.min(np.where(slope > 0, np.asarray(limit, float) / slope, np.inf), axis=-1))
        return bounds[0], bounds[1], bounds[2]

    def limited(self) -> dict[str, np.ndarray]:
        """The limited rate quantities (velocity, acceleration, jerk, torque) and their arrays."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name in QUANTITIES and getattr(self, f.name) is not None
        }
