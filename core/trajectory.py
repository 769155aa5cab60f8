"""The one result type of every method: a trajectory q(t) on [0, duration].

``Trajectory.evaluate(t)`` gives ``Samples`` at times t of shape (K,): positions (K, n) in rad or m,
velocities (K, n) /s, accelerations (K, n) /s^2, jerks (K, n) /s^3, and with a robot model joint
torques (K, n) in N m from inverse dynamics of those samples (not from any solver's internal model;
``evaluate_densely``, for core.verify's many samples per stage, reads a path-following motion's
torques from the path dynamics at its own stages' ends, ``torques_along_path``).

``PathTrajectory`` is a geometric path composed with a time scaling s(t). Its time scaling reads a
solution given on a grid s_0 < ... < s_N of squared path speeds x_i = s_dot(s_i)^2 and the path
acceleration at each segment's start: on [s_i, s_{i+1}] the path acceleration is linear in s (TOPP-RA's
trapezoidal scheme; constant in the Interpolation scheme's reading), so x(s) is quadratic there and
s(t) solves a linear ODE in closed form (``PathTiming``). Joint derivatives follow the chain rule:
qd = q' s_dot, qdd = q'' s_dot^2 + q' s_ddot, qddd = q''' s_dot^3 + 3 q'' s_dot s_ddot + q' s_dddot, with
the path jerk s_dddot = (du/ds) s_dot inside a segment (it steps at grid points, where du/ds does).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .dynamics import INTERPOLATION_ERROR, DynamicsBetween
from .errors import InvalidInput
from .paths import JointPath


@dataclass
class Samples:
    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    jerks: np.ndarray
    torques: np.ndarray | None = None

    def __len__(self) -> int:
        return self.time.shape[0]


def sample_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and the exact final time ``duration`` (no sliver step before it)."""
    if not (np.isfinite(period) and period > 0):
        raise InvalidInput(f"sample_period must be positive, got {period:g}", field=("sample_period",))
    n = int(np.floor(duration / period + 1e-9))
    t = np.arange(n + 1) * period
    if duration - t[-1] > 1e-9 * max(period, 1.0) or (t.size == 1 and duration > 0):  # keep t = 0
        t = np.append(t, duration)
    else:
        t[-1] = duration
    return t


@dataclass(frozen=True)
class Sampling:
    """How an answer is sampled, one rule: every ``period`` s (the exact final time last),
    ``count`` samples evenly spaced in time (both ends), or one sample at each waypoint's time."""

    period: float | None = None
    count: int | None = None
    at_waypoints: bool = False

    def __post_init__(self) -> None:
        if (self.period is not None) + (self.count is not None) + self.at_waypoints > 1:
            raise InvalidInput("give one sampling rule: sample_period, sample_count or sample_at_waypoints",
                               field=("sample_count",) if self.count is not None else ("sample_at_waypoints",))

    @property
    def step(self) -> float:
        """The period of the period rule (the default when no rule is given)."""
        return self.period if self.period is not None else DEFAULT_SAMPLE_PERIOD

    def times(self, duration: float, waypoint_times: np.ndarray) -> np.ndarray:
        if self.count is not None:
            return np.linspace(0.0, duration, self.count)
        if self.at_waypoints:
            return np.asarray(waypoint_times, float)
        return sample_times(duration, self.step)


DEFAULT_SAMPLE_PERIOD = 0.01  # s, when no sampling rule is given


def _along_path(path: JointPath, t, s, sd, sdd, sddd, jerk: bool) -> Samples:
    """Joint samples of q(s(t)) by the chain rule from the path state at times t (each (K,);
    ``sddd`` may be a scalar): qd = q' sd, qdd = q'' sd^2 + q' sdd, qddd = q3 sd^3 + 3 q'' sd sdd + q' sddd
    (q3 the path's third derivative)."""
    d1, d2 = path(s, 1), path(s, 2)
    v, a = sd[:, None], sdd[:, None]
    j = np.asarray(sddd, float)[:, None] if np.ndim(sddd) else float(sddd)
    jerks = path(s, 3) * v**3 + 3.0 * d2 * v * a + d1 * j if jerk else np.full_like(d1, np.nan)
    return Samples(time=t, positions=path(s, 0), velocities=d1 * v, accelerations=d2 * v**2 + d1 * a, jerks=jerks)


class Trajectory(ABC):
    """A motion of ``dof`` joints over [0, ``duration``] seconds."""

    duration: float
    dof: int
    # Samples per smooth piece of core.verify's dense check; None: its default (verify.PER_PIECE)
    check_per_piece: ClassVar[int | None] = None

    @abstractmethod
    def evaluate(self, t: np.ndarray, jerk: bool = True) -> Samples:
        """Positions and derivatives at times t (K,), clipped to [0, duration]; torques left None.

        ``jerk=False`` may skip the jerks (left as NaN) where a caller does not need them.
        """

    def breakpoints(self) -> np.ndarray:
        """Times (M,) from 0 to duration where the trajectory's smooth pieces join (may be empty)."""
        return np.empty(0)

    def sample(self, period: float, robot=None) -> Samples:
        """Samples every ``period`` seconds with the exact final time, torques if ``robot`` is given."""
        return self.evaluate_with_torques(sample_times(self.duration, period), robot)

    def evaluate_with_torques(self, t: np.ndarray, robot=None, jerk: bool = True) -> Samples:
        samples = self.evaluate(t, jerk)
        if robot is not None:
            samples.torques = robot.inverse_dynamics(
                samples.positions, samples.velocities, samples.accelerations
            )
        return samples

    def evaluate_densely(self, t: np.ndarray, robot=None, jerk: bool = True,
                         torque_limit: np.ndarray | None = None) -> Samples:
        """``evaluate_with_torques`` for core.verify.check's many samples per piece. A trajectory
        along a path reads the torques from the path dynamics at its stages' ends where that is
        within INTERPOLATION_ERROR of ``torque_limit`` (``torques_along_path``)."""
        return self.evaluate_with_torques(t, robot, jerk)


INTERPOLATE_FROM = 4  # samples per stage from which torques_along_path interpolates (3 RNEA per stage end)


def torques_along_path(path: JointPath, node_t: np.ndarray, node_s: np.ndarray, state, samples: Samples, robot,
                       limit: np.ndarray | None) -> np.ndarray:
    """Joint torques (K, n) of ``samples`` of a motion along ``path`` whose stages run between the
    nodes ``node_t`` (times, N+1) and ``node_s`` (path positions): tau = m s_ddot + c s_dot^2 + g
    with m, c, g by RNEA at the nodes and interpolated between them (core.dynamics.DynamicsBetween)
    in the stages where the estimated error, at the stage's largest |s_ddot| and s_dot^2 among the
    samples, is within INTERPOLATION_ERROR of ``limit``, each reading moved away from zero by that
    estimate (so that an error errs towards the limit); by RNEA of the samples' joint states in the
    others (in all, with fewer than INTERPOLATE_FROM samples per stage or no ``limit``).
    ``state`` = (s, s_dot, s_ddot) (K,) of the samples. On a 400-waypoint path the dense check's
    405,000 samples took 0.5 s of RNEA; their 45,000 stage ends take 3 RNEA each."""
    s, sd, sdd = state
    n_stages = node_s.size - 1
    if limit is None or n_stages < 1 or s.size < INTERPOLATE_FROM * n_stages:
        return robot.inverse_dynamics(samples.positions, samples.velocities, samples.accelerations)
    stage = np.clip(np.searchsorted(node_t, samples.time, side="right") - 1, 0, n_stages - 1)
    dyn = robot.path_dynamics(path(node_s, 0), path(node_s, 1), path(node_s, 2))
    between = DynamicsBetween(node_s, dyn, path.breaks, np.arange(n_stages), path.corner_knots)
    x = sd**2
    u_max, x_max = np.zeros(n_stages), np.zeros(n_stages)
    if np.all(np.diff(stage) >= 0):  # samples in time order: each stage's are one run
        first = np.flatnonzero(np.diff(stage, prepend=-1))
        u_max[stage[first]] = np.maximum.reduceat(np.abs(sdd), first)
        x_max[stage[first]] = np.maximum.reduceat(x, first)
    else:
        np.maximum.at(u_max, stage, np.abs(sdd))
        np.maximum.at(x_max, stage, x)
    error = between.error(u_max, x_max)  # (N, n)
    # (an infinite error passes an unlimited joint's test: it is no reading)
    interpolated = between.usable & np.all((error <= INTERPOLATION_ERROR * limit) & np.isfinite(error), axis=1)
    by_value = interpolated[stage]
    if by_value.all():  # (the samples' arrays are not copied by a mask: 405,000 on a 400-waypoint path)
        tau = between.torques(stage, s, x, sdd)
        shift = error[stage]
        tau += np.copysign(shift, tau, out=shift)
        return tau
    tau = np.empty(samples.positions.shape)
    at = stage[by_value]
    read = between.torques(at, s[by_value], x[by_value], sdd[by_value])
    tau[by_value] = read + np.copysign(error[at], read)
    rest = ~by_value
    tau[rest] = robot.inverse_dynamics(samples.positions[rest], samples.velocities[rest], samples.accelerations[rest])
    return tau


def _stage_functions(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """c, s1, e1 (each like z) with C = c, S = tau s1, E = tau^2 e1 for z = k tau^2: the solution of
    s_ddot = u0 + k s (s(0) = 0, s_dot(0) = v0) is s = u0 E + v0 S, s_dot = u0 S + v0 C, where
    C = cosh(sqrt(k) tau), S = sinh(sqrt(k) tau) / sqrt(k), E = (C - 1) / k (cos and sin for k < 0).
    All three are entire in z: a series near 0, where the closed forms cancel, the closed forms
    elsewhere."""
    z = np.asarray(z, float)
    c, s1, e1 = np.full_like(z, np.nan), np.full_like(z, np.nan), np.full_like(z, np.nan)  # NaN where z is
    near = np.abs(z) < 0.5
    zn = z[near]
    tc, ts, te = np.ones_like(zn), np.ones_like(zn), np.full_like(zn, 0.5)
    c_n, s_n, e_n = np.zeros_like(zn), np.zeros_like(zn), np.zeros_like(zn)
    # 0.5^10 / 20! is far below rounding; on short stages |z| is far smaller and fewer terms do
    largest = float(np.abs(zn).max()) if zn.size else 0.0
    terms = next((n for n in range(1, 10) if largest**n / math.factorial(2 * n) < 1e-17), 10)
    for n in range(terms):
        c_n, s_n, e_n = c_n + tc, s_n + ts, e_n + te
        tc = tc * zn / ((2 * n + 1) * (2 * n + 2))
        ts = ts * zn / ((2 * n + 2) * (2 * n + 3))
        te = te * zn / ((2 * n + 3) * (2 * n + 4))
    c[near], s1[near], e1[near] = c_n, s_n, e_n
    up = ~near & (z > 0)
    w = np.sqrt(np.minimum(z[up], 700.0**2))
    c[up], s1[up], e1[up] = np.cosh(w), np.sinh(w) / w, (np.cosh(w) - 1.0) / w**2
    down = ~near & (z < 0)
    w = np.sqrt(-z[down])
    c[down], s1[down], e1[down] = np.cos(w), np.sin(w) / w, (1.0 - np.cos(w)) / w**2
    return c, s1, e1


def _time_to_cover(d: np.ndarray, v0: np.ndarray, u0: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Time (K,) to cover a distance d >= 0 from speed v0 >= 0 with path acceleration u0 + k (s - s_0),
    where the speed grows on the way or stays positive (cover a stage from its slower end; its far
    end may be at rest): in closed form, the integral of ds / sqrt(x(s)) over the quadratic x.

    With u1 = u0 + k d and v1 the speeds at the far end: k = 0 gives 2 d / (v0 + v1); for k = w^2 > 0
    the pair (u, w v) moves on a hyperbola, w tau = log((w v1 + u1) / (w v0 + u0)) (the denominator is
    positive for a stage covered from its slower end that gets through); for k = -w^2 < 0 on a
    circle, w tau = the angle from (w v0, u0) to (w v1, u1), atan2(w N, u0 u1 + w^2 v0 v1) with
    N = u0 v1 - u1 v0. Both are written without the cancellation of their small-w limit
    (v1 - v0 from u0 and k, log1p), so that they tend to (v1 - v0) / u0 as k -> 0.
    """
    d, v0, u0, k = (np.asarray(a, float) for a in (d, v0, u0, k))
    rise = np.maximum(2.0 * u0 * d + k * d**2, -(v0**2))  # x1 - x0, not from x1: x0 would swamp it
    v1 = np.sqrt(v0**2 + rise)
    speeds = v0 + v1
    tau = np.divide(2.0 * d, speeds, out=np.zeros_like(d), where=speeds > 0)
    gain = np.divide(rise, speeds, out=np.zeros_like(d), where=speeds > 0)  # v1 - v0
    u1 = u0 + k * d
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        up = (k > 0) & (d > 0)
        w = np.sqrt(np.abs(k))
        q = (w * gain + k * d) / (w * v0 + u0)
        tau = np.where(up, np.log1p(q) / w, tau)
        down = (k < 0) & (d > 0)
        turn = u0 * gain - k * d * v0  # N = u0 v1 - u1 v0
        tau = np.where(down, np.arctan2(w * turn, u0 * u1 - k * v0 * v1) / w, tau)
    return tau


def never_ending(ds: np.ndarray, x: np.ndarray, u_start: np.ndarray) -> np.ndarray:
    """Per segment (N,) of a linear-u reading (lengths ``ds``, squared speeds ``x`` (N+1,), path
    accelerations at the starts ``u_start``), whether the motion never gets through it: its
    quadratic x(s) reaches 0 inside it (a convex x whose vertex is at or below zero, to rounding:
    the motion stops and turns back there), or an end at rest has no path acceleration pushing away
    from (or braking into) it (x ~ (s - s_end)^2 there takes forever)."""
    mean = (x[1:] - x[:-1]) / (2.0 * ds)
    u_end = 2.0 * mean - u_start
    k = (u_end - u_start) / ds
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(k > 0, -u_start / k, -1.0)
        inside = (vertex > 0) & (vertex < ds)
        dip = np.where(inside, x[:-1] - u_start * u_start / k, np.inf)
    stops = dip <= 1e-12 * np.maximum(x[:-1], x[1:])
    return stops | ((x[:-1] == 0) & (u_start <= 0)) | ((x[1:] == 0) & (u_end >= 0))


@dataclass(frozen=True)
class PathTiming:
    """Squared path speeds on a grid, with a path acceleration that is linear in s on each segment.

    ``s`` (N+1,) grid of path positions, ``x`` (N+1,) squared path speeds (x >= 0), ``u_start``
    (N,) the path acceleration at the start of each segment. On segment i the path acceleration
    runs linearly from ``u_start`` to ``u_end`` = (x_{i+1} - x_i) / h_i - u_start (h_i = s_{i+1} - s_i),
    so x(s) is the quadratic that meets both grid points. Without ``u_start`` it is the constant
    reading, u = (x_{i+1} - x_i) / (2 h_i) on each segment (what TOPP-RA's Interpolation scheme
    solves for). Derived: ``s_dot`` (N+1,), ``u_end`` (N,), ``s_ddot`` (N,) the mean path
    acceleration of each segment, ``du_ds`` (N,) the slope of u in s, ``t`` (N+1,) time at each grid
    point.

    In time, s_ddot = u_start_i + k_i (s - s_i) with k_i = (u_end_i - u_start_i) / h_i, a linear ODE
    with closed-form solutions (``_stage_functions``); the path jerk k_i s_dot is finite, so joint
    jerk is finite inside segments and steps at grid points.
    """

    s: np.ndarray
    x: np.ndarray
    u_start: np.ndarray | None = None

    def __post_init__(self) -> None:
        s, x = np.asarray(self.s, float), np.maximum(np.asarray(self.x, float), 0.0)
        ds = np.diff(s)
        sd = np.sqrt(x)
        speed_sum = sd[:-1] + sd[1:]
        if np.any(speed_sum <= 0):
            i = int(np.flatnonzero(speed_sum <= 0)[0])
            raise ValueError(f"path speed is zero at both ends of segment {i}: the motion never ends")
        mean = (x[1:] - x[:-1]) / (2.0 * ds)
        u0 = mean.copy() if self.u_start is None else np.asarray(self.u_start, float)
        if u0.shape != ds.shape:
            raise ValueError(f"u_start needs {ds.size} entries (one per segment), got {u0.shape}")
        u1 = 2.0 * mean - u0
        k = (u1 - u0) / ds
        never = never_ending(ds, x, u0)
        if never.any():
            i = int(np.flatnonzero(never)[0])
            raise ValueError(f"segment {i} stops inside or at a rest end without a path acceleration: it never ends")
        forward = sd[:-1] <= sd[1:]  # cover each segment from its slower end
        tau = _time_to_cover(ds, np.where(forward, sd[:-1], sd[1:]), np.where(forward, u0, -u1), k)
        for name, value in (("s", s), ("x", x), ("u_start", u0), ("u_end", u1), ("s_ddot", mean),
                            ("s_dot", sd), ("du_ds", k), ("t", np.concatenate(([0.0], np.cumsum(tau))))):
            object.__setattr__(self, name, value)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def x_at(self, s: np.ndarray) -> np.ndarray:
        """Squared path speed (K,) at path positions s (K,): the segment's quadratic."""
        s = np.clip(np.asarray(s, float), self.s[0], self.s[-1])
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        d = s - self.s[i]
        return np.maximum(self.x[i] + 2.0 * self.u_start[i] * d + self.du_ds[i] * d**2, 0.0)

    def state_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path position, speed, acceleration and jerk (each (K,)) at times t."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.s) - 2)
        tau = t - self.t[i]
        u0, k, v0 = self.u_start[i], self.du_ds[i], self.s_dot[i]
        c, s1, e1 = _stage_functions(k * tau**2)
        # s stays inside its segment before the segment's end time, so that a sample just before
        # a corner (where s rounds onto it) reads this segment's side of the path.
        end = np.where(t < self.t[i + 1], np.nextafter(self.s[i + 1], -np.inf), self.s[i + 1])
        s = np.clip(self.s[i] + u0 * tau**2 * e1 + v0 * tau * s1, self.s[i], end)
        sd = np.maximum(u0 * tau * s1 + v0 * c, 0.0)
        sdd = u0 + k * (s - self.s[i])
        return s, sd, sdd, k * sd

    def at_time(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path position, speed and acceleration (each (K,)) at times t."""
        return self.state_at(t)[:3]

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Time (K,) at which the path position s is reached."""
        s = np.clip(np.asarray(s, float), self.s[0], self.s[-1])
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        forward = self.s_dot[i] <= self.s_dot[i + 1]
        d = np.where(forward, s - self.s[i], self.s[i + 1] - s)
        v0 = np.where(forward, self.s_dot[i], self.s_dot[i + 1])
        u0 = np.where(forward, self.u_start[i], -self.u_end[i])
        tau = _time_to_cover(d, v0, u0, self.du_ds[i])
        out = np.where(forward, self.t[i] + tau, self.t[i + 1] - tau)
        # At a grid point exactly, its own time.
        out = np.where(s == self.s[i], self.t[i], out)
        return np.where(s == self.s[i + 1], self.t[i + 1], out)


class TrajectoryAlongPath(Trajectory):
    """A JointPath ``path`` followed with a time scaling given stage by stage between nodes
    (``stage_nodes``): samples by the chain rule from the path state (``path_state``), the dense
    check's torques from the path dynamics at the nodes (``torques_along_path``)."""

    path: JointPath

    @abstractmethod
    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s, s_dot, s_ddot, s_dddot (each (K,)) at times t (K,) in [0, duration]."""

    @abstractmethod
    def stage_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The times and path positions (each (N+1,)) of the nodes between which the stages run."""

    def evaluate(self, t: np.ndarray, jerk: bool = True) -> Samples:
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        return _along_path(self.path, t, *self.path_state(t), jerk)

    def evaluate_densely(self, t: np.ndarray, robot=None, jerk: bool = True,
                         torque_limit: np.ndarray | None = None) -> Samples:
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        state = self.path_state(t)
        samples = _along_path(self.path, t, *state, jerk)
        if robot is not None:
            samples.torques = torques_along_path(self.path, *self.stage_nodes(), state[:3], samples, robot,
                                                 torque_limit)
        return samples


class PathTrajectory(TrajectoryAlongPath):
    """A JointPath followed with a PathTiming; see the module docstring."""

    def __init__(self, path: JointPath, timing: PathTiming) -> None:
        self.path = path
        self.timing = timing
        self.duration = timing.duration
        self.dof = path.dof

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.timing.state_at(t)

    def stage_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        return self.timing.t, self.timing.s

    def breakpoints(self) -> np.ndarray:
        """The grid's times, where the path acceleration steps, and the times of the path's
        ``breaks``, where its pieces join and its third derivative jumps (a grid given by a caller
        need not contain them)."""
        return np.union1d(self.timing.t, self.break_times())

    def break_times(self) -> np.ndarray:
        """Times (P+1,) at which the trajectory passes the path's ``breaks`` (its pieces' ends)."""
        return self.timing.time_at(self.path.breaks)

    def waypoint_times(self) -> np.ndarray:
        """Times (K,) at which the trajectory passes the path's waypoints (``waypoint_s``: for a
        blended corner, the path point nearest the waypoint)."""
        return self.timing.time_at(self.path.waypoint_s)


class JerkTimedTrajectory(TrajectoryAlongPath):
    """A JointPath followed with a time scaling s(t) that is a cubic polynomial on each stage.

    Nodes ``t`` (N+1,) in s, strictly increasing from 0; at the nodes the path position ``s``,
    speed ``s_dot`` and acceleration ``s_ddot`` (each (N+1,), knot units /s^k); ``s_dddot`` (N,)
    is the constant path jerk of each stage. On stage i, with tau = t - t_i:
    s = s_i + s_dot_i tau + s_ddot_i tau^2 / 2 + s_dddot_i tau^3 / 6 (continuous s, s_dot, s_ddot
    when the node values come from integrating the stages). Joint jerk is finite everywhere:
    qddd = q''' s_dot^3 + 3 q'' s_dot s_ddot + q' s_dddot, which steps where s_dddot or q''' does.
    """

    # The CasADi objectives' stages are long (about 60 in all) and their joint acceleration can peak
    # sharply inside one: on a blended 25-waypoint z1 walk (energy, jerk 500 rad/s^3) 10 samples a
    # piece read 1.00054 x the acceleration limit, 20 or more 1.00272, 2e-5 s sampling 1.00292.
    check_per_piece: ClassVar[int | None] = 40

    def __init__(self, path: JointPath, t, s, s_dot, s_ddot, s_dddot) -> None:
        self.path = path
        self.t = np.asarray(t, float)
        self.s, self.s_dot, self.s_ddot = (np.asarray(a, float) for a in (s, s_dot, s_ddot))
        self.s_dddot = np.asarray(s_dddot, float)
        n = self.t.size - 1
        if n < 1 or any(a.shape != (n + 1,) for a in (self.s, self.s_dot, self.s_ddot)) or self.s_dddot.shape != (n,):
            raise ValueError("t, s, s_dot, s_ddot need N+1 entries and s_dddot N")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("node times must be strictly increasing")
        self.duration = float(self.t[-1])
        self.dof = path.dof

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s, s_dot, s_ddot, s_dddot (each (K,)) at times t."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        tau = t - self.t[i]
        j = self.s_dddot[i]
        a = self.s_ddot[i] + j * tau
        v = self.s_dot[i] + self.s_ddot[i] * tau + 0.5 * j * tau**2
        s = self.s[i] + self.s_dot[i] * tau + 0.5 * self.s_ddot[i] * tau**2 + j * tau**3 / 6.0
        s0, s1 = self.path.interval
        return np.clip(s, s0, s1), v, a, j

    def stage_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        return self.t, self.s

    def slowed(self, k: float):
        """The same motion k times slower (t -> k t): path speeds / k, accelerations / k^2, jerks
        / k^3, so every joint velocity, acceleration and jerk ratio to its limit falls by that."""
        return type(self)(self.path, k * self.t, self.s, self.s_dot / k, self.s_ddot / k**2, self.s_dddot / k**3)

    def breakpoints(self) -> np.ndarray:
        """Every stage's start and end, and the times of the path's ``breaks``, where its q''' may jump."""
        return np.union1d(self.t, self.break_times())

    def break_times(self) -> np.ndarray:
        """Times (P+1,) at which the trajectory passes the path's ``breaks`` (bisection on s(t))."""
        return self._pass_times(self.path.breaks)

    def waypoint_times(self) -> np.ndarray:
        """Times (K,) at which the trajectory passes the path's waypoints (``waypoint_s``)."""
        return self._pass_times(self.path.waypoint_s)

    def _pass_times(self, s: np.ndarray) -> np.ndarray:
        """``time_at`` of path positions (M,) from the path's start to its end, those two exact."""
        out = self.time_at(s)
        out[0], out[-1] = 0.0, self.duration
        return out

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Times (K,) at which the path positions s (K,) are first reached (bisection on s(t))."""
        s = np.atleast_1d(np.asarray(s, float))
        lo = np.zeros(s.size)
        hi = np.full(s.size, self.duration)
        for _ in range(60):  # s(t) is non-decreasing; 60 halvings reach rounding of the duration
            mid = 0.5 * (lo + hi)
            below = self.path_state(mid)[0] < s
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        return 0.5 * (lo + hi)

    def at_time(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, s_dot, s_ddot (each (K,)) at times t, as ``PathTiming.at_time``."""
        return self.path_state(t)[:3]

    @property
    def timing(self) -> JerkTimedTrajectory:
        """The time scaling in PathTiming's interface (``at_time``, ``time_at``), which core.cartesian
        uses to know the path position at a time exactly (rather than recover it from q(t))."""
        return self


class StageJerkTrajectory(JerkTimedTrajectory):
    """A ``JerkTimedTrajectory`` whose node states come from a model of its stages (core.jerk)
    rather than from integrating them: stage i starts from its node's s, s_dot, s_ddot and runs
    with the constant path jerk ``s_dddot[i]``; the stages join as well as the model's relations
    hold (core.jerk: ~1e-9 in s; the dense check's jump checks see any step of q or qd). s is kept inside
    its stage, [s_i, s_i+1) before the stage's end time, so that a node on a break of the path is
    reached at its time and the path is read on the stage's own side of the break (a rounding of
    s onto the next piece would pair that piece's third derivative with this stage's path jerk).
    """

    # As densely as core.jerk's own rounds (core.jerk.solve.CHECK_DENSITY x verify.PER_PIECE): a sparser
    # check here could pass an answer whose own check, after its last round, had failed.
    check_per_piece: ClassVar[int | None] = 30

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        s, v, a, j = super().path_state(t)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        end = np.where(t < self.t[i + 1], np.nextafter(self.s[i + 1], -np.inf), self.s[i + 1])
        return np.clip(s, self.s[i], end), v, a, j

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """As ``JerkTimedTrajectory.time_at``, a node's time exactly where s is a node's position."""
        s = np.atleast_1d(np.asarray(s, float))
        k = np.clip(np.searchsorted(self.s, s), 0, self.s.size - 1)
        on_node = np.abs(self.s[k] - s) <= 1e-12 * max(1.0, float(np.abs(self.s).max()))
        out = np.empty(s.size)
        out[on_node] = self.t[k[on_node]]
        if not on_node.all():  # (core.jerk's grids have every break as a node: no bisection for break_times)
            out[~on_node] = super().time_at(s[~on_node])
        return out
