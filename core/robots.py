"""Robot models: built-in registry, models from URDF text, joint subsets, limits and dynamics.

A ``RobotModel`` wraps a Pinocchio model reduced to the joints a path moves (the others locked at
zero). Joint coordinates are one number per joint (rad for revolute, m for prismatic), also for
continuous joints, which Pinocchio stores as (cos, sin); the conversion happens here and nowhere else.

Limits come from the URDF: ``position_lower`` / ``position_upper`` (rad or m), ``velocity_limit``
(rad/s or m/s), ``effort_limit`` (N m or N), each of shape (n_joints,), NaN where the model declares
none (URDF writes 0 for "not given"; an unbounded joint has infinite position limits). URDF has no
acceleration or jerk limits: ``acceleration_limit`` (rad/s^2) and ``jerk_limit`` (rad/s^3) are the
manufacturer's published values for built-in robots that have them, NaN elsewhere.

Dynamics, all batched over K configurations, arrays of shape (K, n_joints):
- ``inverse_dynamics(q, qd, qdd)``: tau = M(q) qdd + C(q, qd) qd + g(q).
- ``path_dynamics(q, dq, ddq)``: along a path q(s) with q' = dq, q'' = ddq, the factors of
  tau(s) = m(s) s_ddot + c(s) s_dot^2 + g(s): m = M q', c = M q'' + C(q, q') q', g = g(q).
"""

from __future__ import annotations

import functools
import pathlib
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, distribution
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from .errors import InvalidInput


@dataclass(frozen=True)
class BuiltinRobot:
    """An entry of the registry: a URDF of example-robot-data and the joints a path moves."""

    name: str
    urdf: str  # relative to example-robot-data's robots/ folder
    joints: tuple[str, ...] | None  # None: every joint of the model
    description: str
    # Published joint limits the URDF cannot carry, by joint name (rad/s^2, rad/s^3).
    acceleration: dict[str, float] = field(default_factory=dict)
    jerk: dict[str, float] = field(default_factory=dict)


PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))

BUILTIN_ROBOTS: dict[str, BuiltinRobot] = {
    r.name: r
    for r in (
        BuiltinRobot(
            "panda",
            "panda_description/urdf/panda.urdf",
            PANDA_JOINTS,
            "Franka Emika Panda, 7 arm joints (fingers locked)",
            # Franka's "Robot and interface specifications" (joint space limits).
            acceleration=dict(zip(PANDA_JOINTS, (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0), strict=True)),
            jerk=dict(zip(PANDA_JOINTS, (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0), strict=True)),
        ),
        BuiltinRobot("ur5", "ur_description/urdf/ur5_robot.urdf", None, "Universal Robots UR5"),
        BuiltinRobot("ur10", "ur_description/urdf/ur10_robot.urdf", None, "Universal Robots UR10"),
        BuiltinRobot(
            "kinova", "kinova_description/robots/kinova.urdf", None, "Kinova Jaco j2s6s200 (6 joints)"
        ),
        BuiltinRobot(
            "double_pendulum",
            "double_pendulum_description/urdf/double_pendulum.urdf",
            None,
            "Planar double pendulum (declares no velocity or effort limits)",
        ),
        BuiltinRobot(
            "z1",
            "z1_description/urdf/z1.urdf",
            tuple(f"joint{i}" for i in range(1, 7)),
            "Unitree Z1, 6 arm joints (gripper locked)",
        ),
        BuiltinRobot("xarm7", "xarm_description/urdf/xarm7.urdf", None, "UFactory xArm 7"),
    )
}


def _robots_folder() -> pathlib.Path:
    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError as exc:  # pragma: no cover - an installation defect
        raise RuntimeError("example-robot-data is not installed") from exc
    return pathlib.Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


@dataclass(eq=False)
class RobotModel:
    """A Pinocchio model restricted to ``joint_names``; see the module docstring for units."""

    name: str
    model: pin.Model = field(repr=False)
    joint_names: tuple[str, ...]
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    acceleration_limit: np.ndarray
    jerk_limit: np.ndarray
    _q_index: np.ndarray = field(repr=False)  # first index in Pinocchio's q of each joint
    _v_index: np.ndarray = field(repr=False)  # index in Pinocchio's v of each joint
    _continuous: np.ndarray = field(repr=False)  # True where q stores (cos, sin)

    def __post_init__(self) -> None:
        self._model_no_gravity = self.model.copy()
        self._model_no_gravity.gravity.linear[:] = 0.0
        # Batched RNEA in C++ (one thread: the service parallelises across worker processes).
        self._pool = pin.ModelPool(self.model, 1)
        self._pool_no_gravity = pin.ModelPool(self._model_no_gravity, 1)
        # Joints in the model's own order need no permutation between user and Pinocchio vectors.
        self._natural = bool(np.array_equal(self._v_index, np.arange(self.dof)))
        self._plain = self._natural and not bool(self._continuous.any())

    def _to_v(self, values: np.ndarray) -> np.ndarray:
        """(K, n) joint-ordered values as (K, nv) in Pinocchio's order."""
        if self._natural:
            return values
        out = np.empty_like(values)
        out[:, self._v_index] = values
        return out

    def _from_v(self, values: np.ndarray) -> np.ndarray:
        return values if self._natural else np.ascontiguousarray(values[:, self._v_index])

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def continuous(self) -> np.ndarray:
        """(n_joints,) bool: URDF continuous joints (no position limits; unwound between waypoints)."""
        return self._continuous

    @property
    def velocity_columns(self) -> np.ndarray:
        """(n_joints,): the column of each joint in Pinocchio's velocity vector and Jacobians."""
        return self._v_index

    @functools.cached_property
    def kinematics_data(self) -> pin.Data:
        """Pinocchio Data for forward kinematics and Jacobians (one per model: a worker is single-threaded)."""
        return self.model.createData()

    def configurations(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration vectors (K, nq) of joint coordinates q (K, n_joints)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if self._plain:
            return q
        config = np.empty((q.shape[0], self.model.nq))
        cont, iq = self._continuous, self._q_index
        config[:, iq[~cont]] = q[:, ~cont]
        config[:, iq[cont]] = np.cos(q[:, cont])
        config[:, iq[cont] + 1] = np.sin(q[:, cont])
        return config

    def _rnea(self, pool, config: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """RNEA of K states, (K, nv), through Pinocchio's batched rneaInParallel."""
        tau = np.empty((self.model.nv, config.shape[0]), order="F")
        if config.shape[0]:
            pin.rneaInParallel(
                1, pool, np.asfortranarray(config.T), np.asfortranarray(v.T), np.asfortranarray(a.T), tau
            )
        return np.ascontiguousarray(tau.T)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (K, n) for positions, velocities, accelerations of shape (K, n)."""
        config = self.configurations(q)
        qd, qdd = self._to_v(np.atleast_2d(qd)), self._to_v(np.atleast_2d(qdd))
        return self._from_v(self._rnea(self._pool, config, qd, qdd))

    def path_dynamics(
        self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path-projected dynamics (m, c, g), each (K, n), at path points q with q', q''."""
        config = self.configurations(q)
        dq, ddq = self._to_v(np.atleast_2d(dq)), self._to_v(np.atleast_2d(ddq))
        zero = np.zeros_like(dq)
        m = self._rnea(self._pool_no_gravity, config, zero, dq)
        c = self._rnea(self._pool_no_gravity, config, dq, ddq)
        g = self._rnea(self._pool, config, zero, zero)
        return self._from_v(m), self._from_v(c), self._from_v(g)

    def summary(self) -> dict:
        """Plain description of the model (names, limits with None where not declared)."""

        def listed(values: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(v) else float(v) for v in values]

        return {
            "name": self.name,
            "dof": self.dof,
            "joint_names": list(self.joint_names),
            "position_lower": listed(self.position_lower),
            "position_upper": listed(self.position_upper),
            "velocity_limit": listed(self.velocity_limit),
            "acceleration_limit": listed(self.acceleration_limit),
            "jerk_limit": listed(self.jerk_limit),
            "effort_limit": listed(self.effort_limit),
        }


def _build(
    name: str,
    full: pin.Model,
    joints: tuple[str, ...] | None,
    field_path: tuple,
    published: BuiltinRobot | None = None,
) -> RobotModel:
    names = list(full.names)[1:]
    if joints is None:
        joints = tuple(names)
    if len(joints) == 0:
        raise InvalidInput("at least one joint must be selected", field=field_path)
    if len(set(joints)) != len(joints):
        dup = next(j for j in joints if joints.count(j) > 1)
        raise InvalidInput(f"joint '{dup}' is listed twice", field=field_path, joint=dup)
    for k, joint in enumerate(joints):
        if joint not in names:
            raise InvalidInput(
                f"robot '{name}' has no joint '{joint}'; its joints are {names}",
                field=(*field_path, k),
                joint=joint,
            )
    for k, joint in enumerate(joints):
        jm = full.joints[full.getJointId(joint)]
        if jm.nv != 1:
            raise InvalidInput(
                f"joint '{joint}' is a {jm.shortname()} with {jm.nv} degrees of freedom; "
                "only one-degree-of-freedom joints (revolute, continuous, prismatic) are supported",
                field=(*field_path, k),
                joint=joint,
            )
    locked = [full.getJointId(j) for j in names if j not in joints]
    try:
        model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full.copy()
    except Exception as exc:  # e.g. a model whose frames share names
        raise InvalidInput(f"cannot lock the unselected joints of '{name}': {exc}", field=field_path) from None
    # Columns of waypoints follow the order the joints were listed in.
    q_index, v_index, continuous, lo, hi, vel, eff = [], [], [], [], [], [], []
    for joint in joints:
        jm = model.joints[model.getJointId(joint)]
        iq, iv = jm.idx_q, jm.idx_v
        is_cont = jm.nq == 2
        q_index.append(iq)
        v_index.append(iv)
        continuous.append(is_cont)
        if is_cont:
            lo.append(-np.inf)
            hi.append(np.inf)
        else:
            lo.append(model.lowerPositionLimit[iq])
            hi.append(model.upperPositionLimit[iq])
        v, e = model.velocityLimit[iv], model.effortLimit[iv]
        vel.append(v if v > 0 else np.nan)
        eff.append(e if e > 0 else np.nan)
    lo_a, hi_a = np.array(lo, float), np.array(hi, float)
    undeclared = ~(hi_a > lo_a)  # URDF without position limits gives 0..0
    lo_a[undeclared], hi_a[undeclared] = -np.inf, np.inf
    acc = published.acceleration if published is not None else {}
    jerk = published.jerk if published is not None else {}
    return RobotModel(
        name=name,
        model=model,
        joint_names=tuple(joints),
        position_lower=lo_a,
        position_upper=hi_a,
        velocity_limit=np.array(vel, float),
        effort_limit=np.array(eff, float),
        acceleration_limit=np.array([acc.get(j, np.nan) for j in joints], float),
        jerk_limit=np.array([jerk.get(j, np.nan) for j in joints], float),
        _q_index=np.array(q_index, int),
        _v_index=np.array(v_index, int),
        _continuous=np.array(continuous, bool),
    )


def _reject_mimic_joints(text: str) -> None:
    """Pinocchio builds a mimic joint as an independent one: its dynamics would be wrong."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError:
        return  # pinocchio's parser accepted it; nothing more to learn here
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            name = joint.get("name", "?")
            raise InvalidInput(
                f"joint '{name}' mimics '{mimic.get('joint', '?')}'; mimic joints are not supported",
                field=("robot", "urdf"),
                joint=name,
            )


def _check_inertias(model: pin.Model) -> None:
    """Masses must be finite and >= 0 and rotational inertias positive semi-definite."""
    for name, inertia in zip(list(model.names)[1:], list(model.inertias)[1:], strict=True):
        rotational = np.asarray(inertia.inertia)
        ok = np.isfinite(inertia.mass) and inertia.mass >= 0 and np.isfinite(rotational).all()
        if ok:
            scale = max(float(np.abs(rotational).max()), 1e-300)
            ok = bool(np.linalg.eigvalsh(0.5 * (rotational + rotational.T)).min() >= -1e-9 * scale)
        if not ok:
            raise InvalidInput(
                f"the body moved by joint '{name}' has a physically impossible inertia "
                f"(mass {inertia.mass:g} kg, rotational inertia not positive semi-definite or not finite)",
                field=("robot", "urdf"),
                joint=name,
            )


def default_joint_names(n: int) -> tuple[str, ...]:
    """Names of n joints of a path without a robot model: joint1 ... joint<n>."""
    return tuple(f"joint{j + 1}" for j in range(n))


def builtin_names() -> list[str]:
    return sorted(BUILTIN_ROBOTS)


def builtin_urdf(name: str) -> str:
    """The URDF text of the built-in robot ``name`` (a key of ``BUILTIN_ROBOTS``), as installed."""
    return (_robots_folder() / BUILTIN_ROBOTS[name].urdf).read_text()


@functools.cache
def _builtin_full(name: str) -> pin.Model:
    return pin.buildModelFromXML(builtin_urdf(name))


@functools.lru_cache(maxsize=64)
def load_builtin(
    name: str, joints: tuple[str, ...] | None = None, joints_field: tuple = ("robot", "joints")
) -> RobotModel:
    """A built-in model by name; ``joints`` selects a subset (default: the registry's selection),
    ``joints_field`` is the request field that lists them (for errors)."""
    if name not in BUILTIN_ROBOTS:
        raise InvalidInput(
            f"unknown robot '{name}'; built-in robots are {builtin_names()}", field=("robot",), robot=name
        )
    entry = BUILTIN_ROBOTS[name]
    field_path = joints_field if joints is not None else ("robot",)
    return _build(name, _builtin_full(name), joints if joints is not None else entry.joints, field_path, entry)


@functools.lru_cache(maxsize=16)
def from_urdf(
    text: str, joints: tuple[str, ...] | None = None, joints_field: tuple = ("robot", "joints")
) -> RobotModel:
    """A model parsed from URDF text (kinematics and inertias only: no meshes, files or network)."""
    try:
        full = pin.buildModelFromXML(text)
    except Exception as exc:  # pinocchio raises ValueError / RuntimeError with the parser's words
        raise InvalidInput(
            f"URDF could not be parsed: {str(exc).strip() or type(exc).__name__}", field=("robot", "urdf")
        ) from None
    if full.njoints <= 1:
        raise InvalidInput("URDF defines no movable joint", field=("robot", "urdf"))
    _reject_mimic_joints(text)
    _check_inertias(full)
    return _build(full.name or "urdf", full, joints, joints_field)


# --- Kinematics of a frame (task-space paths, core.cartesian) -------------------------------------
#
# Frames are Pinocchio's: every link (BODY), joint and fixed joint of the URDF has one. Poses are
# in the model's base (world) frame: position (3,) in m, rotation (3, 3). Jacobians are
# LOCAL_WORLD_ALIGNED: rows 0..2 map joint rates to the linear velocity of the frame's origin (m/s),
# rows 3..5 to its angular velocity (rad/s), both in base-frame axes; columns follow joint_names.


def link_names(robot: RobotModel) -> list[str]:
    """Names of the model's links (BODY frames), in model order."""
    return [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY]


def frame_id(robot: RobotModel, name: str, field_path: tuple = ("cartesian", "frame")) -> int:
    """Pinocchio id of the frame ``name``; InvalidInput listing the links when there is none."""
    if not isinstance(name, str) or not robot.model.existFrame(name):
        links = link_names(robot)
        shown = links if len(links) <= 20 else links[:10] + ["..."] + links[-5:]
        raise InvalidInput(
            f"robot '{robot.name}' has no frame '{name}'; its links are {shown}",
            field=field_path,
            frame=name,
        )
    return int(robot.model.getFrameId(name))


def frame_placements(robot: RobotModel, q: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of ``frame`` at configurations q (K, n): positions (K, 3), rotations (K, 3, 3)."""
    config = robot.configurations(q)
    model, data = robot.model, robot.kinematics_data
    pos = np.empty((config.shape[0], 3))
    rot = np.empty((config.shape[0], 3, 3))
    for k, c in enumerate(config):
        pin.forwardKinematics(model, data, c)
        placement = pin.updateFramePlacement(model, data, frame)
        pos[k] = placement.translation
        rot[k] = placement.rotation
    return pos, rot


def frame_jacobians(robot: RobotModel, q: np.ndarray, frame: int) -> np.ndarray:
    """Frame Jacobians (K, 6, n) at configurations q (K, n), LOCAL_WORLD_ALIGNED (see above)."""
    config = robot.configurations(q)
    model, data = robot.model, robot.kinematics_data
    out = np.empty((config.shape[0], 6, robot.dof))
    cols = robot.velocity_columns
    for k, c in enumerate(config):
        jac = pin.computeFrameJacobian(model, data, c, frame, pin.LOCAL_WORLD_ALIGNED)
        out[k] = np.reshape(jac, (6, -1))[:, cols]  # (6,) for a one-joint model
    return out


def frame_speeds(robot: RobotModel, q: np.ndarray, qd: np.ndarray, frame: int) -> np.ndarray:
    """Linear (m/s) and angular (rad/s) speed of ``frame``, shape (K, 2), at q, qd of shape (K, n).

    With qd = q'(s) (a path tangent) the result is the speed per unit path parameter.
    """
    jac = frame_jacobians(robot, q, frame)
    twist = np.einsum("kij,kj->ki", jac, np.atleast_2d(qd))
    return np.column_stack((np.linalg.norm(twist[:, :3], axis=1), np.linalg.norm(twist[:, 3:], axis=1)))
