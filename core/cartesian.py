"""Task-space paths: poses of a robot frame interpolated in SE(3), turned into a joint path by IK.

A ``TaskPath`` goes through P >= 2 poses X_k = (p_k, R_k) of a frame, in the model's base frame:
positions p_k (P, 3) in m, rotations R_k (P, 3, 3). Between consecutive poses (segment k, local
parameter tau in [0, 1]):

- ``screw``: constant twist in SE(3), X(tau) = X_k exp(tau log(X_k^-1 X_{k+1})). The rotation
  turns about one fixed axis and the position follows a helix about the screw axis (a straight
  line only when the rotation is zero, or the translation lies along the rotation axis).
- ``decoupled``: p(tau) = p_k + tau (p_{k+1} - p_k), a straight line, and
  R(tau) = R_k exp(tau log(R_k^T R_{k+1})) (slerp). The rotation is the same as the screw's.

The path parameter s is the cumulative pose distance of the segments,
l_k = sqrt(|p_{k+1} - p_k|^2 + (ROTATION_SCALE theta_k)^2) (m), theta_k the rotation angle of the
segment (rad), so pose k sits at s = knots[k] and tau = (s - knots[k]) / l_k.

``plan`` solves inverse kinematics along the path: closed-loop damped least squares with
Pinocchio, each point continued from the solution of its neighbour, joint position limits
enforced (clamped iterations), starting exactly at the given initial configuration. The IK points
are refined (interval bisection) until the cubic joint spline through them keeps the frame within
half the tolerance (default 0.1 mm, 1 mrad) of the commanded pose at 1/4, 1/2 and 3/4 of every
interval, and consecutive IK points differ by at most MAX_JOINT_STEP rad, so the joint path has no
jump. Unreachable poses, joint limits, singular configurations (smallest singular value of the
frame Jacobian below SINGULAR_SIGMA, or joint rates |dq/ds| above MAX_JOINT_RATE near one) and jumps
that do not shrink under bisection are ``Infeasible`` naming the pose index and path position; too
many IK points is ``BudgetExceeded``.

Corners: at pose k (0 < k < P-1) the frame's velocity along the path, the body twist per unit of
s (linear part, and angular part times ROTATION_SCALE, as 6-vectors), changes direction by
``TaskPath.turn_angles`` between segment k-1's end and segment k's start. Above CORNER_ANGLE the
pose is a corner: following the commanded path exactly needs a stop there (the direction of the
frame's motion cannot change at a finite speed), so the joint path is made C0 there, one cubic
spline per corner-free run (``JointPath(..., corners=...)``), and core.topp stops at the corner.
Where consecutive segments are tangent (collinear poses, one screw continued) the spline runs
through the pose without a stop.

``FrameSpeedLimit`` bounds the frame's linear (m/s) and angular (rad/s) speed; carried on
``Limits.cartesian``, it is enforced by ``core.topp`` and checked by ``core.verify``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from . import robots
from .errors import BudgetExceeded, Infeasible, InvalidInput, SolverFailed
from .paths import JointPath

Interpolation = Literal["screw", "decoupled"]
INTERPOLATIONS = ("screw", "decoupled")

DEFAULT_POSITION_TOLERANCE = 1e-4  # m
DEFAULT_ORIENTATION_TOLERANCE = 1e-3  # rad
ROTATION_SCALE = 0.1  # m of pose distance per rad of rotation
QUATERNION_TOLERANCE = 1e-3  # |norm - 1| up to this is normalised; beyond it is an error
MAX_SEGMENT_ANGLE = np.pi - 1e-3  # a half turn between two poses has no unique shortest rotation
INITIAL_STEP = 0.01  # pose distance (m) between the first IK points
MAX_JOINT_STEP = 0.1  # rad (or m) between consecutive IK points, any joint
REFINE_SHARE = 0.5  # the IK points are refined to this share of the tolerance
REFINE_FRACTIONS = np.array([0.25, 0.5, 0.75])
MIN_INTERVAL = 1e-7  # m of pose distance: a jump still there at this spacing is a discontinuity
MAX_POINTS = 2000
PINPOINT = 1e-6  # m of pose distance: how closely the place of a failure is found
MAX_COORDINATE = 1e3  # m: no robot frame goes further from its base
MIN_SEGMENT = 1e-6  # m of pose distance between consecutive poses
# Turn (rad) of the frame's unit twist at a pose above which the pose is a corner where the motion
# stops. Below it a C2 spline through the pose stays within the tolerance over IK intervals of
# about tolerance / angle, which stays well resolved (0.1 m at the default 0.1 mm for 1e-3 rad).
CORNER_ANGLE = 1e-3
SINGULAR_SIGMA = 1e-3  # smallest singular value of the 6 x n frame Jacobian (m or rad per rad)
# Largest |dq/ds| (rad per m of pose distance): beyond it the path runs so close to a singularity
# that a joint at 2 rad/s would move the frame by less than a centimetre per second.
MAX_JOINT_RATE = 200.0
IK_TOLERANCE = 1e-9  # m and rad
IK_ITERATIONS = 100
IK_DAMPING = 1e-6  # lambda^2 added to J J^T
IK_MAX_STEP = 0.3  # rad per iteration
LIMIT_MARGIN = 1e-4  # IK keeps this far (rad or m) inside the joint position limits


# --- SE(3) helpers, vectorised over K (checked against pinocchio's exp3 / exp6 in the tests) --------


def _hat(w: np.ndarray) -> np.ndarray:
    """Skew matrices (K, 3, 3) of vectors (K, 3)."""
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return out


def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) of rotation vectors (K, 3) (Rodrigues)."""
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    W = _hat(w)
    return np.eye(3) + a * W + b * (W @ W)


def exp6(v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SE(3) exponential of twists (v, w), each (K, 3): translations (K, 3), rotations (K, 3, 3)."""
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    W = _hat(w)
    V = np.eye(3) + b * W + c * (W @ W)
    return np.einsum("kij,kj->ki", V, v), exp3(w)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angles (K,) in [0, pi] of rotation matrices (K, 3, 3), accurate for small angles."""
    skew = np.stack((R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]), -1)
    cos = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(0.5 * np.linalg.norm(skew, axis=-1), cos)


def rotation_from_quaternion(xyzw, field: tuple) -> np.ndarray:
    """Rotation (3, 3) of a quaternion [x, y, z, w] (ROS order).

    A norm within QUATERNION_TOLERANCE of 1 (rounding by a client) is normalised; any other norm,
    zero included, is an InvalidInput: it is more likely a wrong order or Euler angles than a
    rotation, and silently normalising would move the tool somewhere the client did not mean.
    """
    q = np.asarray(xyzw, float)
    norm = float(np.linalg.norm(q))
    if q.shape != (4,) or not np.isfinite(q).all() or abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise InvalidInput(
            f"orientation must be a unit quaternion [x, y, z, w]; its norm is {norm:.6g} "
            f"(accepted: 1 +- {QUATERNION_TOLERANCE:g}, then normalised)",
            field=field,
            value=norm,
        )
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternions(R: np.ndarray) -> np.ndarray:
    """Quaternions (K, 4) [x, y, z, w] of rotations (K, 3, 3), signs continuous along K, first w >= 0."""
    from scipy.spatial.transform import Rotation  # Shepperd's method: robust near half turns

    q = Rotation.from_matrix(R).as_quat()
    q[0] *= 1.0 if q[0, 3] >= 0 else -1.0
    flips = np.concatenate(([1.0], np.sign(np.einsum("ki,ki->k", q[1:], q[:-1]))))
    flips[flips == 0] = 1.0
    return q * np.cumprod(flips)[:, None]


# --- The commanded path ---------------------------------------------------------------------------


class TaskPath:
    """Poses interpolated piecewise in SE(3); see the module docstring."""

    def __init__(self, positions: np.ndarray, rotations: np.ndarray, interpolation: Interpolation) -> None:
        p = np.asarray(positions, float)
        R = np.asarray(rotations, float)
        if interpolation not in INTERPOLATIONS:
            raise InvalidInput(
                f"cartesian.interpolation '{interpolation}' is not one of {list(INTERPOLATIONS)}",
                field=("cartesian", "interpolation"),
            )
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or R.shape != (p.shape[0], 3, 3):
            raise InvalidInput("cartesian.poses needs two or more poses", field=("cartesian", "poses"))
        far = np.argwhere(np.abs(p) > MAX_COORDINATE)
        if far.size:
            k = int(far[0][0])
            raise InvalidInput(
                f"poses[{k}].position is beyond {MAX_COORDINATE:g} m from the base",
                field=("cartesian", "poses", k, "position"),
            )
        self.positions, self.rotations, self.interpolation = p, R, interpolation
        n = p.shape[0] - 1
        self.twist_v = np.empty((n, 3))  # screw: linear part of log6(X_k^-1 X_k+1), frame k axes
        self.omega = np.empty((n, 3))  # rotation vector of R_k^T R_k+1 (same for both interpolations)
        lengths = np.empty(n)
        for k in range(n):
            rel = pin.SE3(R[k], p[k]).actInv(pin.SE3(R[k + 1], p[k + 1]))
            twist = pin.log6(rel)
            self.twist_v[k], self.omega[k] = twist.linear, twist.angular
            theta = float(np.linalg.norm(twist.angular))
            if theta > MAX_SEGMENT_ANGLE:
                raise InvalidInput(
                    f"poses[{k}] and poses[{k + 1}] differ by a rotation of {np.degrees(theta):.4g} degrees: "
                    "a half turn has no unique shortest rotation; add a pose in between",
                    field=("cartesian", "poses", k + 1, "orientation"),
                    angle=theta,
                )
            lengths[k] = np.hypot(np.linalg.norm(p[k + 1] - p[k]), ROTATION_SCALE * theta)
            if lengths[k] < MIN_SEGMENT:
                raise InvalidInput(
                    f"poses[{k + 1}] repeats poses[{k}] (closer than {MIN_SEGMENT:g} m of pose distance, "
                    f"{ROTATION_SCALE:g} m per rad); remove consecutive duplicates",
                    field=("cartesian", "poses", k + 1),
                )
        self.lengths = lengths
        self.knots = np.concatenate(([0.0], np.cumsum(lengths)))

    @property
    def length(self) -> float:
        return float(self.knots[-1])

    def turn_angles(self) -> np.ndarray:
        """Angles (P-2,) in rad between the unit twists (body frame, angular part times
        ROTATION_SCALE) at the end of segment k-1 and the start of segment k, at poses 1 .. P-2."""
        n = len(self.lengths)
        if self.interpolation == "screw":  # constant body twist along each segment
            lin = self.twist_v
        else:  # straight line: the origin's velocity, in the axes of the pose it reaches or leaves
            dp = np.diff(self.positions, axis=0)
            lin = np.einsum("kji,kj->ki", self.rotations[1:], dp)  # R_{k+1}^T dp_k: end of segment k
            start = np.einsum("kji,kj->ki", self.rotations[:-1], dp)  # R_k^T dp_k: start of segment k
        ang = ROTATION_SCALE * self.omega  # body angular velocity, constant along a segment
        end_twist = np.hstack((lin, ang))[: n - 1]
        start_twist = np.hstack((lin if self.interpolation == "screw" else start, ang))[1:]
        a = end_twist / np.linalg.norm(end_twist, axis=1, keepdims=True)
        b = start_twist / np.linalg.norm(start_twist, axis=1, keepdims=True)
        return 2.0 * np.arcsin(np.clip(0.5 * np.linalg.norm(a - b, axis=1), 0.0, 1.0))

    def corners(self) -> np.ndarray:
        """Pose indices (C,) where the path turns by more than CORNER_ANGLE: the motion stops there."""
        return 1 + np.flatnonzero(self.turn_angles() > CORNER_ANGLE)

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index (K,) and local parameter tau in [0, 1] (K,) of path positions s (K,)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        k = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self.lengths) - 1)
        return k, np.clip((s - self.knots[k]) / self.lengths[k], 0.0, 1.0)

    def pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded positions (K, 3) and rotations (K, 3, 3) at path positions s (K,)."""
        k, tau = self.locate(s)
        p0, R0 = self.positions[k], self.rotations[k]
        if self.interpolation == "screw":
            dp, dR = exp6(self.twist_v[k] * tau[:, None], self.omega[k] * tau[:, None])
            return p0 + np.einsum("kij,kj->ki", R0, dp), R0 @ dR
        dp = (self.positions[k + 1] - p0) * tau[:, None]
        return p0 + dp, R0 @ exp3(self.omega[k] * tau[:, None])

    def where(self, s: float) -> tuple[str, tuple, dict]:
        """Words, field path and details that place path position s among the poses."""
        seg, frac = self.locate(s)
        k, tau = int(seg[0]), float(frac[0])
        details = {"s": float(s), "segment": k, "fraction": tau}
        for index, at in ((k, 0.0), (k + 1, 1.0)):
            if abs(tau - at) * self.lengths[k] < 1e-9:
                return f"at poses[{index}] (s={s:.6g})", ("cartesian", "poses", index), {**details, "pose_index": index}
        return (
            f"between poses[{k}] and poses[{k + 1}] ({100 * tau:.3g}% of the way, s={s:.6g})",
            ("cartesian", "poses", k + 1),
            {**details, "pose_index": k + 1},
        )


def pose_errors(p: np.ndarray, R: np.ndarray, p_ref: np.ndarray, R_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position distances (K,) in m and rotation angles (K,) in rad between poses and references."""
    return np.linalg.norm(p - p_ref, axis=1), rotation_angle(np.swapaxes(R_ref, 1, 2) @ R)


# --- Speed limits of the frame --------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FrameSpeedLimit:
    """|v| <= linear (m/s) and |omega| <= angular (rad/s) of a frame (None: not limited)."""

    robot: robots.RobotModel
    frame: str
    frame_id: int
    linear: float | None = None
    angular: float | None = None

    @property
    def bounds(self) -> np.ndarray:
        """(2,): linear, angular limit, inf where not limited."""
        return np.array([np.inf if b is None else b for b in (self.linear, self.angular)], float)

    def speeds(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """(K, 2): |J_v(q) qd|, |J_w(q) qd| at q, qd (K, n); with qd = q'(s), per unit of s."""
        return robots.frame_speeds(self.robot, q, qd, self.frame_id)

    def x_bound(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(K,): the largest s_dot^2 with both speeds within their limits along a path with q' = dq."""
        rates = self.speeds(q, dq)
        with np.errstate(divide="ignore", over="ignore"):  # inf: not limited here (or beyond any float)
            return np.min((self.bounds / rates) ** 2, axis=1)


# --- Inverse kinematics ---------------------------------------------------------------------------


@dataclass
class _Solution:
    q: np.ndarray
    converged: bool
    position_error: float
    orientation_error: float
    sigma_min: float


class _IK:
    """Damped-least-squares IK of one frame, in the user's joint coordinates."""

    def __init__(self, robot: robots.RobotModel, frame: int) -> None:
        self.robot, self.frame = robot, frame
        self.model, self.data = robot.model, robot.model.createData()
        self.cols = robot.velocity_columns
        lo, hi = robot.position_lower, robot.position_upper
        self.lower = np.where(np.isfinite(lo), lo + LIMIT_MARGIN, -np.inf)
        self.upper = np.where(np.isfinite(hi), hi - LIMIT_MARGIN, np.inf)

    def solve(self, q0: np.ndarray, p: np.ndarray, R: np.ndarray, clamp: bool = True) -> _Solution:
        target = pin.SE3(R, p)
        q = q0.copy()
        eye = np.eye(6)
        for iteration in range(IK_ITERATIONS + 1):
            config = self.robot.configurations(q[None])[0]
            pin.computeJointJacobians(self.model, self.data, config)  # also the joint placements
            jac = np.reshape(pin.getFrameJacobian(self.model, self.data, self.frame, pin.LOCAL), (6, -1))[:, self.cols]
            current = pin.updateFramePlacement(self.model, self.data, self.frame)
            err = pin.log6(current.actInv(target)).vector  # twist to the target, frame axes
            e_p, e_r = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if (e_p < IK_TOLERANCE and e_r < IK_TOLERANCE) or iteration == IK_ITERATIONS:
                break  # e_p, e_r and jac describe the q returned
            dq = jac.T @ np.linalg.solve(jac @ jac.T + IK_DAMPING * eye, err)
            step = float(np.abs(dq).max())
            if step > IK_MAX_STEP:
                dq *= IK_MAX_STEP / step
            q = q + dq
            if clamp:
                q = np.clip(q, self.lower, self.upper)
        sigma = _sigma_min(jac)
        return _Solution(q, e_p < IK_TOLERANCE and e_r < IK_TOLERANCE, e_p, e_r, sigma)


def _sigma_min(jac: np.ndarray) -> float:
    """Smallest singular value of a frame Jacobian (6, n) over the joints that move the frame.

    A joint that does not support the frame has an exactly zero column (a supporting joint's
    column holds its unit axis); counting those would make a link moved by fewer than six joints,
    e.g. panda_link2, singular everywhere, while the same link of a model reduced to those joints
    is not. 0 for a frame no joint moves.
    """
    moving = jac[:, np.abs(jac).max(axis=0) > 0]
    return float(np.linalg.svd(moving, compute_uv=False)[-1]) if moving.size else 0.0


@dataclass
class CartesianPlan:
    """A task path, the joint path that follows it, and how it was made."""

    task: TaskPath
    path: JointPath
    robot: robots.RobotModel
    frame: str
    frame_id: int
    position_tolerance: float
    orientation_tolerance: float
    initial_deviation: tuple[float, float]  # FK(initial_configuration) vs poses[0]: m, rad


def _failure(task: TaskPath, ik: _IK, s: float, guess: np.ndarray, p, R, sol: _Solution, names) -> Infeasible:
    """Why IK failed at path position s: a joint limit, a singular configuration, or out of reach."""
    place, field, details = task.where(s)
    free = ik.solve(guess, p, R, clamp=False)
    lo, hi = ik.robot.position_lower, ik.robot.position_upper
    if free.converged and free.sigma_min >= SINGULAR_SIGMA:
        out = np.flatnonzero((free.q < ik.lower) | (free.q > ik.upper))
        if out.size:
            j = int(out[0])
            bound = lo[j] if free.q[j] < ik.lower[j] else hi[j]
            return Infeasible(
                f"the pose {place} is reachable from the previous configuration only with {names[j]} at "
                f"{free.q[j]:.6g}, at or beyond its position limit {bound:.6g} (IK keeps {LIMIT_MARGIN:g} inside)",
                field=field,
                limit="position",
                reason="joint-limit",
                joint=names[j],
                value=float(free.q[j]),
                bound=float(bound),
                **details,
            )
    if min(sol.sigma_min, free.sigma_min) < SINGULAR_SIGMA:
        return _singular(place, field, details, min(sol.sigma_min, free.sigma_min))
    best = free if free.position_error + free.orientation_error < sol.position_error + sol.orientation_error else sol
    return Infeasible(
        f"the pose {place} is out of reach: inverse kinematics continued from the previous point "
        f"stops {best.position_error:.3g} m and {best.orientation_error:.3g} rad away "
        "(outside the workspace, or not reachable from the configuration the path arrives in)",
        field=field,
        limit="reachability",
        reason="unreachable",
        position_error=best.position_error,
        orientation_error=best.orientation_error,
        **details,
    )


def _singular(place: str, field: tuple, details: dict, sigma: float) -> Infeasible:
    return Infeasible(
        f"the path passes a singular configuration {place}: the smallest singular value of the frame "
        f"Jacobian is {sigma:.3g} (below {SINGULAR_SIGMA:g}), so joint speeds explode there; "
        "move the path away from it",
        field=field,
        limit="singularity",
        reason="singular",
        sigma_min=float(sigma),
        **details,
    )


def plan(
    robot: robots.RobotModel,
    frame: str,
    positions: np.ndarray,
    rotations: np.ndarray,
    interpolation: Interpolation,
    initial_configuration: np.ndarray,
    position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
    orientation_tolerance: float = DEFAULT_ORIENTATION_TOLERANCE,
    max_points: int = MAX_POINTS,
) -> CartesianPlan:
    """The joint path (knots in pose distance, m) that moves ``frame`` along the poses; see the module
    docstring. ``positions`` (P, 3) m, ``rotations`` (P, 3, 3), ``initial_configuration`` (n,)."""
    fid = robots.frame_id(robot, frame)
    names = robot.joint_names
    task = TaskPath(positions, rotations, interpolation)
    for name, tol in (("position", position_tolerance), ("orientation", orientation_tolerance)):
        if not (np.isfinite(tol) and tol > 0):
            raise InvalidInput(f"cartesian.tolerance.{name} must be positive", field=("cartesian", "tolerance", name))
    q0 = np.asarray(initial_configuration, float)
    if q0.shape != (robot.dof,) or not np.isfinite(q0).all():
        raise InvalidInput(
            f"initial_configuration needs {robot.dof} finite joint positions, one per joint {list(names)}",
            field=("initial_configuration",),
        )
    lo, hi = robot.position_lower, robot.position_upper
    out = np.flatnonzero((q0 < lo) | (q0 > hi))
    if out.size:
        j = int(out[0])
        raise InvalidInput(
            f"initial_configuration puts {names[j]} at {q0[j]:.4g}, outside its limits {lo[j]:.4g} .. {hi[j]:.4g}",
            field=("initial_configuration", j),
            joint=names[j],
        )
    # The motion starts exactly at initial_configuration (where the robot is): its frame must
    # already be at poses[0], else the trajectory would begin with a jump.
    p_init, R_init = robots.frame_placements(robot, q0[None], fid)
    e_p, e_r = (float(e[0]) for e in pose_errors(p_init, R_init, task.positions[:1], task.rotations[:1]))
    if e_p > position_tolerance or e_r > orientation_tolerance:
        raise InvalidInput(
            f"initial_configuration puts {frame} {e_p:.4g} m and {e_r:.4g} rad away from poses[0] "
            f"(tolerance {position_tolerance:g} m, {orientation_tolerance:g} rad); the motion starts "
            f"at initial_configuration, so poses[0] must be its pose: position {np.round(p_init[0], 6).tolist()}, "
            f"orientation {np.round(quaternions(R_init)[0], 6).tolist()}",
            field=("initial_configuration",),
            position_error=e_p,
            orientation_error=e_r,
            position=p_init[0].tolist(),
            orientation=quaternions(R_init)[0].tolist(),
        )

    ik = _IK(robot, fid)

    def solve_at(s: float, guess: np.ndarray) -> np.ndarray:
        p, R = task.pose(np.array([s]))
        sol = ik.solve(guess, p[0], R[0])
        if not sol.converged:
            raise _failure(task, ik, s, guess, p[0], R[0], sol, names)
        if sol.sigma_min < SINGULAR_SIGMA:
            raise _singular(*task.where(s), sol.sigma_min)
        return sol.q

    # First pass: continuation along the path, every point from the previous solution.
    pieces = [
        # every pose, and points at most INITIAL_STEP apart: refinement adds what a segment needs
        np.linspace(a, b, max(1, int(np.ceil(length / INITIAL_STEP))), endpoint=False)
        for a, b, length in zip(task.knots[:-1], task.knots[1:], task.lengths, strict=True)
    ]
    s = np.concatenate(pieces + [task.knots[-1:]])
    if s.size > max_points:
        raise BudgetExceeded(
            f"the path of {task.positions.shape[0]} poses, {task.length:.4g} m long (pose distance), needs "
            f"{s.size} inverse-kinematics points (one per pose, and at least one per {INITIAL_STEP:g} m), "
            f"more than the cap of {max_points}; split it into several requests",
            field=("cartesian", "poses"),
            budget="ik_points",
            cap=max_points,
        )

    def pinpoint(s_good: float, q_good: np.ndarray, s_bad: float, error: Infeasible) -> Infeasible:
        """The failure nearest to the last solved point, by bisection (to PINPOINT m of path): a joint
        limit is met at one place, which the spacing of the IK points would only bracket."""
        while s_bad - s_good > PINPOINT:
            mid = 0.5 * (s_good + s_bad)
            try:
                q_good, s_good = solve_at(mid, q_good), mid
            except Infeasible as exc:
                s_bad, error = mid, exc
        return error

    q = np.empty((s.size, robot.dof))
    q[0] = q0
    for i in range(1, s.size):
        try:
            q[i] = solve_at(float(s[i]), q[i - 1])
        except Infeasible as exc:
            if exc.details.get("reason") != "joint-limit":
                raise
            raise pinpoint(float(s[i - 1]), q[i - 1], float(s[i]), exc) from None

    # Refinement: bisect every interval whose joint step or spline deviation is too large.
    corner_poses = task.corners()  # the IK points include every pose, so these are knots of the path
    tol_p, tol_r = REFINE_SHARE * position_tolerance, REFINE_SHARE * orientation_tolerance
    start_p, start_r = e_p, e_r  # the first IK point may sit off poses[0] by this much
    while True:
        if s.size > max_points:
            raise BudgetExceeded(
                f"following the path within {position_tolerance:g} m and {orientation_tolerance:g} rad needs "
                f"more than {max_points} inverse-kinematics points (sharp corners between poses cost the most); "
                "loosen cartesian.tolerance, round the corners with intermediate poses, or shorten the path",
                field=("cartesian", "tolerance"),
                budget="ik_points",
                cap=max_points,
            )
        try:
            path = JointPath(q, s, "cubic", corners=np.searchsorted(s, task.knots[corner_poses]))
        except InvalidInput as exc:  # two IK points that coincide: the frame did not move between them
            k = int(exc.field[1]) if exc.field is not None and len(exc.field) > 1 else 1
            place, field, details = task.where(float(s[min(k, s.size - 1)]))
            raise Infeasible(
                f"the joint path cannot be built {place}: {exc}", field=field, reason="degenerate", **details
            ) from None
        h = np.diff(s)
        at = (s[:-1, None] + h[:, None] * REFINE_FRACTIONS).ravel()
        q_at = path(at)
        p_fk, R_fk = robots.frame_placements(robot, q_at, fid)
        p_cmd, R_cmd = task.pose(at)
        dev_p, dev_r = (e.reshape(h.size, -1).max(axis=1) for e in pose_errors(p_fk, R_fk, p_cmd, R_cmd))
        allow_p = np.full(h.size, tol_p)
        allow_r = np.full(h.size, tol_r)
        allow_p[0], allow_r[0] = max(tol_p, start_p), max(tol_r, start_r)
        step = np.abs(np.diff(q, axis=0)).max(axis=1)
        split = (dev_p > allow_p) | (dev_r > allow_r) | (step > MAX_JOINT_STEP)
        if not split.any():
            break
        for i in np.flatnonzero(split & (h < MIN_INTERVAL)):
            place, field, details = task.where(float(s[i]))
            j = int(np.argmax(np.abs(q[i + 1] - q[i])))
            raise Infeasible(
                f"the joint path jumps {place}: {names[j]} moves {q[i + 1, j] - q[i, j]:.4g} rad within "
                f"{h[i]:.2g} m of the path (a singularity or a change of IK branch); move the path away from it",
                field=field,
                limit="continuity",
                reason="jump",
                joint=names[j],
                **details,
            )
        idx = np.flatnonzero(split)
        mids = s[idx] + 0.5 * h[idx]
        q_mid = np.empty((mids.size, robot.dof))
        for k, (m, i) in enumerate(zip(mids, idx, strict=True)):
            try:
                q_mid[k] = solve_at(float(m), 0.5 * (q[i] + q[i + 1]))
            except Infeasible as exc:
                if exc.details.get("reason") != "joint-limit":
                    raise
                raise pinpoint(float(s[i]), q[i], float(m), exc) from None
        s = np.insert(s, idx + 1, mids)
        q = np.insert(q, idx + 1, q_mid, axis=0)

    # Between the checked points the spline may still overshoot a limit the IK points respect.
    q_all = np.concatenate((q, q_at))
    s_all = np.concatenate((s, at))
    rate = np.abs(path(s_all, 1))
    if rate.max() > MAX_JOINT_RATE:
        k, j = np.unravel_index(int(np.argmax(rate)), rate.shape)
        place, field, details = task.where(float(s_all[k]))
        sigma = _sigma_min(robots.frame_jacobians(robot, q_all[k : k + 1], fid)[0])
        raise Infeasible(
            f"the path runs too close to a singular configuration {place}: {names[j]} would turn "
            f"{rate[k, j]:.4g} rad per m of path (above {MAX_JOINT_RATE:g}; smallest singular value of the "
            f"frame Jacobian {sigma:.3g}); move the path away from it",
            field=field,
            limit="singularity",
            reason="near-singular",
            joint=names[j],
            rate=float(rate[k, j]),
            sigma_min=sigma,
            **details,
        )
    bad = (q_all < lo) | (q_all > hi)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        place, field, details = task.where(float(s_all[k]))
        raise Infeasible(
            f"the joint path leaves the position range of {names[j]} ({lo[j]:g} .. {hi[j]:g}) {place}",
            field=field,
            limit="position",
            reason="joint-limit",
            joint=names[j],
            value=float(q_all[k, j]),
            **details,
        )
    return CartesianPlan(task, path, robot, frame, fid, position_tolerance, orientation_tolerance, (e_p, e_r))


# --- What the executed trajectory does ------------------------------------------------------------


@dataclass(frozen=True)
class Tracking:
    """Largest deviation of the executed frame from the commanded pose over a set of samples."""

    position: float  # m
    orientation: float  # rad
    position_time: float  # s
    orientation_time: float  # s
    samples: int


def path_positions(plan_: CartesianPlan, trajectory, times: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    """Path positions s (K,) the trajectory is at, at times (K,) (``q`` (K, n): its joint positions
    there, where the caller has them).

    A ``PathTrajectory`` along the plan's path knows them; for any other trajectory they are
    recovered from its joint positions: the nearest of dense path samples, then Newton steps on
    |q(t) - path(s)|^2.
    """
    timing = getattr(trajectory, "timing", None)
    if getattr(trajectory, "path", None) is plan_.path and hasattr(timing, "at_time"):
        return timing.at_time(times)[0]
    path = plan_.path
    q = trajectory.evaluate(times, jerk=False).positions if q is None else q
    table = np.linspace(*path.interval, 20 * path.breaks.size)
    q_table = path(table)
    from scipy.spatial import cKDTree

    s = table[cKDTree(q_table).query(q)[1]]
    for _ in range(8):
        r, d1, d2 = path(s) - q, path(s, 1), path(s, 2)
        curvature = np.maximum((d1 * d1).sum(axis=1) + (r * d2).sum(axis=1), 1e-12)
        s = np.clip(s - (r * d1).sum(axis=1) / curvature, *path.interval)
    return s


def tracking(plan_: CartesianPlan, trajectory, times: np.ndarray, q: np.ndarray | None = None) -> Tracking:
    """Deviation of ``trajectory`` from the commanded poses at times (K,): the executed
    configuration q(s(t)) through forward kinematics against the commanded pose at the same path
    position s(t) (``path_positions``). ``q`` (K, n): the joint positions at ``times`` where the
    caller has them (the dense check's), else evaluated."""
    q = trajectory.evaluate(times, jerk=False).positions if q is None else q
    s = path_positions(plan_, trajectory, times, q)
    p, R = robots.frame_placements(plan_.robot, q, plan_.frame_id)
    p_cmd, R_cmd = plan_.task.pose(s)
    dp, dr = pose_errors(p, R, p_cmd, R_cmd)
    i, j = int(np.argmax(dp)), int(np.argmax(dr))
    return Tracking(float(dp[i]), float(dr[j]), float(times[i]), float(times[j]), int(times.size))


def path_times(plan_: CartesianPlan, trajectory, s: np.ndarray) -> np.ndarray | None:
    """Times (K,) at which a PathTrajectory along the plan's path reaches path positions s (K,);
    None for other trajectories."""
    timing = getattr(trajectory, "timing", None)
    if getattr(trajectory, "path", None) is plan_.path and hasattr(timing, "time_at"):
        return timing.time_at(s)
    return None


def check_tracking(plan_: CartesianPlan, deviation: Tracking) -> None:
    """A trajectory whose frame leaves the tolerance around the commanded path is never returned."""
    for name, value, tol, when in (
        ("position", deviation.position, plan_.position_tolerance, deviation.position_time),
        ("orientation", deviation.orientation, plan_.orientation_tolerance, deviation.orientation_time),
    ):
        if value > tol:
            raise SolverFailed(
                f"the executed {plan_.frame} deviates {value:.3g} {'m' if name == 'position' else 'rad'} from the "
                f"commanded {name} at t={when:.4g} s, beyond the tolerance {tol:g}; loosen cartesian.tolerance",
                field=("cartesian", "tolerance", name),
                status="off-path",
                deviation=value,
                tolerance=tol,
                time=when,
            )
