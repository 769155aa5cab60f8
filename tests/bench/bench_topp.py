"""Benchmark: plain toppra vs this project's adaptive solve vs the HTTP service.

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_topp.py [--quick] [--workers N]

Prints Markdown tables (machine, date, and every number measured in this run):

1. Same grid: plain toppra in process (SplineInterpolator + JointVelocity/Acceleration/Torque
   constraints, seidel, ParametrizeConstAccel, 100 Hz sampling) on the grid our adaptive solver
   ends with; ``core.topp.time_optimal`` alone and with verify + sampling; the HTTP round trip
   against a ``service.cli serve`` subprocess.
2. Accuracy at equal cost: excess of the durations over a Richardson-extrapolated reference T*,
   adaptive default vs plain toppra on uniform grids, and the uniform size of equal accuracy.
3. Cost of ``core.topp.time_optimal`` vs the number of grid stages.
4. Drake's Toppra (pydrake, the optional ``bench`` extra; skipped with a message without it) on
   the same path and limits at two torque limits, its default grid, against the HTTP round trip
   at the default tolerance and at one as tight as Drake's excess over T*.
5. Scaling of the HTTP round trip: Panda paths of 5-400 waypoints (one random walk), generated
   chains of 3-30 joints (60 waypoints), with each answer's grid size, converged status and excess
   over an independent T* (Richardson on the Interpolation scheme, computed after the timing).

HTTP requests send ``Accept-Encoding: identity`` (no gzip on either side) and no ``include_grid``
(the peers return no grid either); the grid compared with the in-process one is from one more,
untimed request. Answers are decoded with orjson, as service.client does (the standard library's
json took 4 ms of the standard answer's round trip, ~200 ms of the 400-waypoint one's 5 MB).

Timings: ``time.perf_counter``, warm-up runs first, median of R repetitions (R = 15, 3 with
``--quick``). Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import argparse
import datetime
import gc
import logging
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version

# Same BLAS threading as the service's workers (one thread each), set before numpy loads BLAS.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402
import orjson  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

import pinocchio as pin  # noqa: E402
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint as tc  # noqa: E402

from core import topp, verify  # noqa: E402
from core.limits import Limits  # noqa: E402
from core.paths import JointPath, chord_length_knots  # noqa: E402
from core.robots import load_builtin  # noqa: E402
from core.topp import DEFAULT_TOLERANCE, GridData  # noqa: E402
from core.topp.passes import solve_on_grid  # noqa: E402
from core.trajectory import PathTiming, sample_times  # noqa: E402
from schemas.convert import trajectory_problem  # noqa: E402
from schemas.trajectories import TrajectoryRequest  # noqa: E402
from tests.bench.served import ServedProcess  # noqa: E402

logging.getLogger("toppra").setLevel(logging.WARNING)

# --------------------------------------------------------------------------------------------
# The standard case: Panda, 6 waypoints (rad), chord-length knots, not-a-knot cubic spline.
# Generated once with numpy.random.default_rng(7) from the "ready" pose (steps of 0.3-0.6 rad
# per joint with random signs, at least 0.2 rad inside the joint limits), then frozen here.
WAYPOINTS = np.array(
    [
        [0.000, -0.785, 0.000, -2.356, 0.000, 1.571, 0.785],
        [-0.488, -0.216, -0.533, -1.988, -0.390, 1.009, 1.087],
        [-0.871, 0.161, -0.099, -2.440, 0.076, 0.410, 0.549],
        [-1.175, 0.518, -0.607, -2.080, -0.335, 0.711, 1.098],
        [-0.722, 1.072, -0.115, -2.602, -0.007, 1.174, 0.645],
        [-0.318, 0.595, -0.620, -2.196, -0.463, 0.644, 1.218],
    ]
)
# Per-joint acceleration limits of the Franka datasheet (rad/s^2). With 5 rad/s^2 for every joint
# the torque limits never bind on this path.
ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
# Torque limit = TORQUE_SCALE x the model's effort limits (87 / 12 N m). At 1.0x (and 0.8x) the
# torque never exceeds ~50% of its limit (gravity on joint 2 dominates), so the limit is tightened
# until it binds: at 0.42x torque is active on joints 2 and 6 and lengthens the motion by ~0.4%.
TORQUE_SCALE = 0.42
SAMPLE_PERIOD = 0.01
UNIFORM_N = (100, 200, 400, 800, 1600, 3200, 6400)
REFERENCE_N = (6400, 12800)
# Table 5's T*: N from REFERENCE_PER_INTERVAL stages per knot interval (at least REFERENCE_MIN_STAGES),
# doubled until T*(N, 2N) and T*(N/2, N) agree within REFERENCE_AGREEMENT (relative); 2N <= REFERENCE_MAX_STAGES.
REFERENCE_PER_INTERVAL = 256
REFERENCE_MIN_STAGES = 4096
REFERENCE_AGREEMENT = 2e-5
REFERENCE_MAX_STAGES = 1 << 20
COST_N = (100, 200, 500, 1000, 2000, 5000)


def problem():
    robot = load_builtin("panda")
    torque = TORQUE_SCALE * robot.effort_limit
    limits = Limits(
        velocity=robot.velocity_limit.copy(),
        acceleration=ACCELERATION.copy(),
        torque=torque,
        position_lower=robot.position_lower,
        position_upper=robot.position_upper,
    )
    request = {
        "robot": "panda",
        "waypoints": WAYPOINTS.tolist(),
        "limits": {"acceleration": ACCELERATION.tolist(), "torque": torque.tolist()},  # velocity: model
        "sample_period": SAMPLE_PERIOD,
        "include_grid": True,  # compared with the in-process grid below (on one untimed request)
    }
    return robot, limits, request


# --------------------------------------------------------------------------------------------
# Timing


def timed(fn, reps: int, warmup: int) -> tuple[float, float, object]:
    """(median ms, min ms, last result) of ``reps`` calls of fn() after ``warmup`` calls."""
    out = None
    for _ in range(warmup):
        out = fn()
    gc.collect()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), min(times), out


def timed_interleaved(fns: dict, reps: int, warmup: int) -> dict[str, tuple[float, float, object, list]]:
    """Like ``timed`` for several functions run in turn in each repetition (name -> (median ms,
    min ms, last result, all ms)), so that load from other processes hits each of them alike."""
    out = {name: None for name in fns}
    for _ in range(warmup):
        for name, fn in fns.items():
            out[name] = fn()
    gc.collect()
    times = {name: [] for name in fns}
    for _ in range(reps):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            out[name] = fn()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return {n: (statistics.median(times[n]), min(times[n]), out[n], times[n]) for n in fns}


# --------------------------------------------------------------------------------------------
# Plain toppra: what a user of toppra 0.6 would write for the same problem.


class PlainToppra:
    def __init__(self, robot, limits: Limits) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        assert robot.model.nq == robot.dof == robot.model.nv  # Panda: revolute joints in model order
        self.vlim = np.column_stack((-limits.velocity, limits.velocity))
        self.alim = np.column_stack((-limits.acceleration, limits.acceleration))
        self.tlim = np.column_stack((-limits.torque, limits.torque))

    def inv_dyn(self, q, v, a):
        return pin.rnea(self.model, self.data, q, v, a)

    def solve(self, waypoints: np.ndarray, gridpoints: np.ndarray | None):
        """Trajectory sampled at 100 Hz (positions, velocities, accelerations) and its duration.

        ``gridpoints`` in path (s) units; None: a uniform grid of the default size."""
        knots = chord_length_knots(waypoints)
        path = toppra.SplineInterpolator(knots, waypoints)
        constraints = [
            tc.JointVelocityConstraint(self.vlim),
            tc.JointAccelerationConstraint(self.alim, discretization_scheme=tc.DiscretizationType.Interpolation),
            tc.JointTorqueConstraint(
                self.inv_dyn,
                self.tlim,
                np.zeros(self.robot.dof),
                discretization_scheme=tc.DiscretizationType.Interpolation,
            ),
        ]
        algo = toppra.algorithm.TOPPRA(
            constraints, path, gridpoints=gridpoints, solver_wrapper="seidel", parametrizer="ParametrizeConstAccel"
        )
        traj = algo.compute_trajectory(0, 0)
        if traj is None:
            raise RuntimeError("plain toppra failed")
        duration = float(traj.duration)
        t = sample_times(duration, SAMPLE_PERIOD)
        samples = (traj(t, 0), traj(t, 1), traj(t, 2))
        return duration, samples

    def duration(self, waypoints: np.ndarray, gridpoints: np.ndarray) -> float:
        return self.solve(waypoints, gridpoints)[0]


# --------------------------------------------------------------------------------------------
# Our core, in process


def core_solve(robot, limits, **kw):
    path = JointPath(WAYPOINTS)
    return topp.time_optimal(path, limits, robot, **kw)


class InterpolationScheme:
    """Durations of toppra's first-order Interpolation scheme (core's compiled passes) for one
    problem, rest to rest, on grids of sigma in [0, 1]: the reference T* is extrapolated from them,
    a discretisation independent of the trapezoidal scheme the service answers with. One
    ``GridData``, so a grid that contains the previous one evaluates only its new points."""

    def __init__(self, path: JointPath, limits: Limits, robot, joint_names) -> None:
        if path.corner_knots.size:
            raise ValueError("the reference is for a path without corners (one run)")
        self.data = GridData(path, limits, robot, tuple(joint_names))

    def duration(self, sigma: np.ndarray) -> float:
        x, _ = solve_on_grid(self.data, sigma, 0.0, 0.0)
        if x is None:
            raise RuntimeError(f"the Interpolation scheme found no solution on {sigma.size - 1} stages")
        return PathTiming(sigma, x).duration


@dataclass(frozen=True)
class Reference:
    """T* = 2 T(2N) - T(N) (s), Richardson's extrapolation of a first-order scheme's durations
    T(n) (s) on grids of n stages, and ``agreement``: |T* - (2 T(N) - T(N/2))| / T*."""

    t_star: float
    agreement: float
    stages: int  # N
    durations: dict[int, float]


def uniform_grid(stages: int) -> np.ndarray:
    return np.linspace(0.0, 1.0, stages + 1)


def knot_grid(breaks: np.ndarray, stages: int) -> np.ndarray:
    """sigma (stages + 1,): each interval between ``breaks`` (sigma, from 0 to 1) split into
    stages / intervals equal stages, so the knots are grid points; halving every stage gives
    the next finer grid, which contains this one exactly."""
    intervals = breaks.size - 1
    per, rest = divmod(stages, intervals)
    if rest:
        raise ValueError(f"{stages} stages are not a multiple of the path's {intervals} knot intervals")
    return np.interp(np.arange(stages + 1) / per, np.arange(intervals + 1), breaks)


def reference(scheme: InterpolationScheme, grid, stages: int, agreement: float | None = None,
              max_stages: int = REFERENCE_MAX_STAGES) -> Reference:
    """T* from T on grid(N / 2), grid(N), grid(2N), N = ``stages`` doubled until the agreement is
    within ``agreement`` (None: not doubled) or 2N would pass ``max_stages``."""
    n = stages
    durations = {m: scheme.duration(grid(m)) for m in (n // 2, n, 2 * n)}
    while True:
        t_star = 2 * durations[2 * n] - durations[n]
        agree = abs(t_star - (2 * durations[n] - durations[n // 2])) / t_star
        if agreement is None or agree <= agreement or 4 * n > max_stages:
            return Reference(t_star, agree, n, durations)
        n *= 2
        durations[2 * n] = scheme.duration(grid(2 * n))


def reference_time(robot, limits: Limits) -> Reference:
    """T* of the standard path with ``limits``: 2 T(12800) - T(6400) of the Interpolation scheme on
    uniform grids (first order, so this Richardson extrapolation is exact to second order)."""
    scheme = InterpolationScheme(JointPath(WAYPOINTS), limits, robot, robot.joint_names)
    return reference(scheme, uniform_grid, REFERENCE_N[0])


def core_full(robot, limits):
    """solve + dense verification + 100 Hz sampling with torques, as the service's worker does."""
    res = core_solve(robot, limits)
    report = verify.check(res.trajectory, limits, robot)
    samples = res.trajectory.sample(SAMPLE_PERIOD, robot)
    return res, report, samples


# --------------------------------------------------------------------------------------------
# HTTP server as a subprocess


class Server(ServedProcess):
    def __init__(self, workers: int) -> None:
        super().__init__(workers, "bench_topp_server_", args=("--log-level", "warning"))


class CpuMonitor:
    """CPU time used by other processes on the machine (from /proc/stat) while the bench runs.

    The bench process and its children (the server and, once reaped, its workers) are subtracted;
    what is left is load that competes with the measurements.
    """

    def __init__(self) -> None:
        self.hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.start = self.snapshot()

    def snapshot(self):
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        busy = (v[0] + v[1] + v[2] + v[5] + v[6]) / self.hz  # user nice system irq softirq
        steal = (v[7] if len(v) > 7 else 0) / self.hz
        t = os.times()
        own = t.user + t.system + t.children_user + t.children_system + self.descendants_cpu()
        return time.perf_counter(), busy, steal, own

    def descendants_cpu(self) -> float:
        """CPU seconds of the live descendants of this process (the server and its workers)."""
        parent, cpu = {}, {}
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            pid = int(entry)
            parent[pid] = int(fields[1])
            cpu[pid] = sum(int(x) for x in fields[11:15]) / self.hz  # utime stime cutime cstime
        me, total = os.getpid(), 0.0
        for pid in cpu:
            p, seen = parent.get(pid), 0
            while p and p != me and seen < 64:
                p, seen = parent.get(p), seen + 1
            if p == me:
                total += cpu[pid]
        return total

    def since(self, start=None) -> tuple[float, float, float] | None:
        """(wall s, other processes' CPU in cores, steal in cores) since ``start``."""
        a, b = start or self.start, self.snapshot()
        if a is None or b is None:
            return None
        wall = b[0] - a[0]
        return wall, max((b[1] - a[1]) - (b[3] - a[3]), 0.0) / wall, (b[2] - a[2]) / wall


def disturbance(other) -> str:
    if other is None:
        return "(CPU use of other processes unknown: no /proc/stat.)"
    wall, foreign, steal = other
    note = f"Other processes used {foreign:.2f} cores (steal {steal:.2f}) during these {wall:.0f} s"
    if foreign > 0.1 or steal > 0.1:
        return note + " - WARNING: disturbed, rerun on an idle machine."
    return note + "."


def wait_idle(limit: float, window: float = 3.0) -> None:
    monitor = CpuMonitor()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit:
        start = monitor.snapshot()
        time.sleep(window)
        other = monitor.since(start)
        if other is None or other[1] < 0.1:
            return
    print(f"(still busy after waiting {limit:.0f} s; running anyway)", file=sys.stderr)


def parse_server_timing(header: str) -> dict[str, float]:
    out = {}
    for part in header.split(","):
        name, _, dur = part.strip().partition(";dur=")
        try:
            out[name] = float(dur)
        except ValueError:
            pass
    return out


# --------------------------------------------------------------------------------------------
# Output helpers


def table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def pkg_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "?"


def machine_table(workers: int, reps: int, warmup: int) -> str:
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    rows = [
        ("date", datetime.datetime.now().astimezone().isoformat(timespec="seconds")),
        ("CPU", cpu_model()),
        ("cores", f"{os.cpu_count()} logical, {affinity} usable by this process"),
        ("OS", f"{platform.system()} {platform.release()}"),
        ("load average at start (1/5/15 min)", load),
        ("python", platform.python_version()),
        ("toppra", pkg_version("toppra")),
        ("pinocchio", pin.__version__),
        ("drake", drake_version() or "not installed (table 4 skipped)"),
        ("core.topp passes", "compiled (core/topp/_stagewise.c)" if topp.stagewise.available()
         else "toppra's seidel wrapper (the C passes are not built)"),
        ("numpy / scipy", f"{np.__version__} / {pkg_version('scipy')}"),
        ("BLAS threads", ", ".join(f"{v}={os.environ[v]}" for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
                                   if v in os.environ) or "not limited (OpenBLAS default: one per core)"),
        ("timing", f"time.perf_counter, {warmup} warm-up run(s), median of R={reps}"),
        ("server", f"python -m service.cli serve --workers {workers}, httpx keep-alive client"),
    ]
    return table(("", ""), rows)


def ms(x: float) -> str:
    return f"{x:.1f}" if x >= 10 else f"{x:.2f}"


def table2_measure(robot, limits, plain, L, dur_adaptive, http_call, reps, warmup):
    """Reference T*, plain toppra on uniform grids, the uniform N of the adaptive accuracy, and the
    HTTP round trip interleaved with plain toppra at that N."""
    ref = reference_time(robot, limits)
    t_ref, t_star = ref.durations, ref.t_star
    excess_adaptive = (dur_adaptive - t_star) / t_star

    uniform = []  # (N, duration, excess, median ms, core.topp duration on the same grid, R)
    grids = {n: np.linspace(0.0, L, n + 1) for n in UNIFORM_N}
    sweep = timed_interleaved({n: (lambda g=g: plain.duration(WAYPOINTS, g)) for n, g in grids.items()}, reps, warmup)
    for n in UNIFORM_N:
        t_n, _, dur_n, _ = sweep[n]
        dur_core = core_solve(robot, limits, gridpoints=n + 1).trajectory.duration
        uniform.append((n, dur_n, (dur_n - t_star) / t_star, t_n, dur_core, reps))

    # Uniform N with the adaptive excess: excess ~ C / N, so interpolate log(excess) vs log(N)
    # between the bracketing sizes (extrapolate from the end pairs outside the table).
    ns = np.array([u[0] for u in uniform], float)
    ex = np.array([u[2] for u in uniform])
    if excess_adaptive <= 0 or np.any(ex <= 0):
        n_eq_est = float("nan")
    else:
        le, ln = np.log(ex), np.log(ns)
        i = int(np.clip(np.searchsorted(-le, -np.log(excess_adaptive)), 1, len(ns) - 1))
        slope = (ln[i] - ln[i - 1]) / (le[i] - le[i - 1])
        n_eq_est = float(np.exp(ln[i - 1] + slope * (np.log(excess_adaptive) - le[i - 1])))
    n_eq = int(round(n_eq_est)) if np.isfinite(n_eq_est) else UNIFORM_N[-1]
    grid_eq = np.linspace(0.0, L, n_eq + 1)
    pair = timed_interleaved(
        {"plain": lambda: plain.duration(WAYPOINTS, grid_eq), "http": http_call}, reps, warmup
    )
    t_eq, t_eq_min, dur_eq, t_eq_all = pair["plain"]
    t_c2, t_c2_min, _, t_c2_all = pair["http"]
    pair_ratio = statistics.median(h / p for h, p in zip(t_c2_all, t_eq_all, strict=True))
    return (t_ref, t_star, excess_adaptive, uniform, n_eq_est, n_eq, dur_eq, t_eq, t_eq_min, t_c2, t_c2_min,
            pair_ratio)


# --------------------------------------------------------------------------------------------
# Drake's Toppra (the optional bench extra): the same Panda path and limits, its default grid.

DRAKE_TORQUE_SCALES = (1.0, TORQUE_SCALE)


def drake_version() -> str | None:
    try:
        return version("drake")
    except PackageNotFoundError:
        return None


class DrakeToppra:
    """pydrake.multibody.optimization.Toppra on the Panda of example-robot-data (fingers welded,
    base welded to the world, meshes dropped), the same not-a-knot cubic spline through WAYPOINTS
    at chord-length knots (PiecewisePolynomial.CubicWithContinuousSecondDerivatives: equal to
    core.paths.JointPath to 1e-15), velocity / acceleration / torque limits with the Interpolation
    discretization, Drake's default grid (Toppra.CalcGridPoints)."""

    def __init__(self, robot, limits: Limits) -> None:
        import re

        from pydrake.multibody.optimization import CalcGridPointsOptions, Toppra, ToppraDiscretization
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.trajectories import PiecewisePolynomial

        logging.getLogger("drake").setLevel(logging.ERROR)
        from core.robots import builtin_urdf

        text = builtin_urdf("panda")
        for tag in ("visual", "collision"):
            text = re.sub(rf"<{tag}[ >].*?</{tag}>", "", text, flags=re.S)
        text = re.sub(r"<(safety_controller|mimic)[^>]*/>", "", text)
        text = re.sub(r'(<joint name="panda_finger_joint\d"[^>]*type=")prismatic(")', r"\1fixed\2", text)
        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModelsFromString(text, "urdf")
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName("panda_link0"))
        self.plant.Finalize()
        assert self.plant.num_positions() == 7
        knots = chord_length_knots(WAYPOINTS)
        self.path = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            knots, [w.reshape(-1, 1) for w in WAYPOINTS], periodic_end=False
        )
        self.Toppra, self.options, self.kind = Toppra, CalcGridPointsOptions, ToppraDiscretization.kInterpolation
        self.robot, self.limits = robot, limits

    def solve(self, torque: np.ndarray):
        """(s(t) as Drake's PiecewisePolynomial, grid points): the whole solve, from the grid on."""
        grid = self.Toppra.CalcGridPoints(self.path, self.options())
        problem = self.Toppra(self.path, self.plant, grid)
        problem.AddJointVelocityLimit(-self.limits.velocity, self.limits.velocity)
        problem.AddJointAccelerationLimit(-self.limits.acceleration, self.limits.acceleration, self.kind)
        problem.AddJointTorqueLimit(-torque, torque, self.kind)
        s_of_t = problem.SolvePathParameterization()
        if s_of_t is None:
            raise RuntimeError("Drake's Toppra found no solution")
        return s_of_t, grid.size

    def ratios(self, s_of_t, limits: Limits, samples: int = 20001) -> dict[str, float]:
        """Largest |value| / limit of Drake's answer on ``samples`` uniform times (velocity,
        acceleration, torque by RNEA), from its s(t) and the same path."""
        t = np.linspace(s_of_t.start_time(), s_of_t.end_time(), samples)
        s = s_of_t.vector_values(t).ravel()
        sd = s_of_t.MakeDerivative(1).vector_values(t).ravel()
        sdd = s_of_t.MakeDerivative(2).vector_values(t).ravel()
        path = JointPath(WAYPOINTS)
        d1, d2 = path(s, 1), path(s, 2)
        qd, qdd = d1 * sd[:, None], d2 * sd[:, None] ** 2 + d1 * sdd[:, None]
        tau = self.robot.inverse_dynamics(path(s, 0), qd, qdd)
        return {
            "velocity": float(np.max(np.abs(qd) / limits.velocity)),
            "acceleration": float(np.max(np.abs(qdd) / limits.acceleration)),
            "torque": float(np.max(np.abs(tau) / limits.torque)),
        }


class DynamicsFloor:
    """The rigid-body dynamics an answer cannot do without on the service's grid, batched as the
    service batches it: the path dynamics m, c, g of the grid points (three RNEA each), once for the
    solver and once for the dense check, which computes its own and reads its samples' torques from
    them (core.trajectory.torques_along_path; until 2026-12-25 one RNEA per sample), for
    core.topp.time_optimal's answer at the default tolerance. With the HTTP hop (round trip less
    the worker's time) it is what the service spends whatever its passes do, so a ratio to Drake
    below this floor's needs a coarser grid (Drake's has 206 points)."""

    def __init__(self, robot, limits: Limits) -> None:
        trajectory = core_solve(robot, limits).trajectory
        self.robot, self.samples = robot, verify.check_times(trajectory).size
        s = trajectory.timing.s
        self.grid_points = s.size
        path = trajectory.path
        self.path_states = (path(s, 0), path(s, 1), path(s, 2))

    def __call__(self) -> None:
        for _ in range(2):  # the solver's and the dense check's
            self.robot.path_dynamics(*self.path_states)


def drake_section(robot, limits, client, url, reps, warmup):
    """Table 4 rows: per torque scale, Drake's solve against the HTTP round trip at the default
    tolerance and at a tolerance as tight as Drake's excess, and the dynamics floor
    (``DynamicsFloor``), interleaved; the HTTP hop from the default requests' Server-Timing."""
    drake = DrakeToppra(robot, limits)
    rows, notes = [], []
    for scale in DRAKE_TORQUE_SCALES:
        torque = scale * robot.effort_limit
        lim = Limits(**{**limits.__dict__, "torque": torque})
        t_star = reference_time(robot, lim).t_star
        s_of_t, n_drake = drake.solve(torque)
        drake_excess = (s_of_t.end_time() - t_star) / t_star
        tight = float(np.clip(0.9 * drake_excess, 1e-5, 0.1)) if drake_excess > 0 else 1e-5
        body = {**problem()[2], "limits": {"acceleration": ACCELERATION.tolist(), "torque": torque.tolist()}}
        body.pop("include_grid")
        floor = DynamicsFloor(robot, lim)
        hops: list[float] = []
        calls = {"drake": lambda t=torque: drake.solve(t), "floor": floor}
        for name, tol in (("http default", None), ("http tight", tight)):
            req = body if tol is None else {**body, "tolerance": tol}
            hop_of = hops if tol is None else None  # the hop, from the default requests
            calls[name] = lambda req=req, hop_of=hop_of: http_post(client, url, req, hop_of)
        measured = timed_interleaved(calls, reps, warmup)
        t_drake = measured["drake"][0]
        ratios = drake.ratios(s_of_t, lim)
        rows.append((f"Drake {drake_version()} Toppra, default grid", f"{scale:g}", n_drake,
                     f"{s_of_t.end_time():.6f}", f"{drake_excess:.2e}",
                     f"acc {ratios['acceleration']:.4f}, torque {ratios['torque']:.4f}, vel {ratios['velocity']:.4f}",
                     ms(t_drake), "1.00"))
        for name, tol in (("http default", None), ("http tight", tight)):
            t_http, _, body_out, all_ms = measured[name]
            pair = statistics.median(h / d for h, d in zip(all_ms, measured["drake"][3], strict=True))
            solver = body_out["solver"]
            excess = (body_out["duration"] - t_star) / t_star
            mr = body_out["check"]["max_ratio"]
            label = f"HTTP round trip, tolerance {solver['tolerance']:g}"
            label += "" if tol is None else " (0.9 x Drake's excess)"
            rows.append((label,
                         f"{scale:g}", solver["gridpoints"], f"{body_out['duration']:.6f}", f"{excess:.2e}",
                         f"acc {mr.get('acceleration', 0):.4f}, torque {mr.get('torque', 0):.4f}, vel "
                         f"{mr.get('velocity', 0):.4f} (dense check, {body_out['check']['samples']} samples)",
                         ms(t_http), f"{t_http / t_drake:.2f} (pairs {pair:.2f})"))
        timed_hops = [h for h in hops[warmup:] if np.isfinite(h)]  # the timed requests' (warm-up ones first)
        if not timed_hops:
            raise RuntimeError("no Server-Timing worker entry in the answers: the HTTP hop cannot be measured")
        t_floor, hop = measured["floor"][0], statistics.median(timed_hops)
        rows.append((f"floor: m, c, g of the {floor.grid_points} grid points, for the solve and for the dense "
                     f"check of {floor.samples} samples", f"{scale:g}", floor.grid_points, "", "", "", ms(t_floor),
                     f"{t_floor / t_drake:.2f}"))
        rows.append((f"floor + HTTP hop ({ms(hop)} ms: round trip less the worker's time)", f"{scale:g}", "", "",
                     "", "", ms(t_floor + hop), f"{(t_floor + hop) / t_drake:.2f}"))
        notes.append(f"torque {scale:g}: T* = {t_star:.9f} s")
    return rows, notes


# --------------------------------------------------------------------------------------------
# Scaling: waypoints 5-400 (Panda, torque-limited), joints 3-30 (a generated chain).

SCALING_WAYPOINTS = (5, 10, 20, 40, 100, 200, 400)
SCALING_JOINTS = (3, 7, 15, 30)
CHAIN_WAYPOINTS = 60
WALK_STEP = 0.25  # rad between consecutive waypoints (Euclidean, all joints)


def random_walk(start: np.ndarray, lower: np.ndarray, upper: np.ndarray, count: int, seed: int = 11) -> np.ndarray:
    """``count`` waypoints, WALK_STEP apart, from ``start`` in random directions that stay within
    the middle of [lower, upper] (a step that would leave it is drawn again). One family: the
    first K of the same walk for every K."""
    rng = np.random.default_rng(seed)
    centre, half = (lower + upper) / 2, (upper - lower) / 2 * 0.7
    points = [np.asarray(start, float)]
    while len(points) < count:
        d = rng.normal(size=start.size)
        step = points[-1] + WALK_STEP * d / np.linalg.norm(d)
        if np.all(np.abs(step - centre) <= half):
            points.append(step)
    return np.array(points)


def chain_urdf(joints: int, velocity: float = 2.0) -> str:
    """A serial chain of ``joints`` revolute joints, links of 0.1 m and 1 kg (a rod along z, its
    inertia m l^2 / 12 across), axes alternating y and x, limits +-2.5 rad and ``velocity`` rad/s
    per joint; joint k's effort limit is 1.5 x the largest gravity load it can carry (the chain
    beyond it held out straight, 9.81 x 0.05 (n - k)^2 N m) + 5 N m."""
    inertia = 1.0 * 0.1**2 / 12
    parts = ['<robot name="chain">', '<link name="base"/>']
    for k in range(joints):
        axis = "0 1 0" if k % 2 == 0 else "1 0 0"
        effort = 1.5 * 9.81 * 0.05 * (joints - k) ** 2 + 5.0
        origin = "0 0 0" if k == 0 else "0 0 0.1"
        parent = "base" if k == 0 else f"link{k - 1}"
        parts.append(
            f'<link name="link{k}"><inertial><origin xyz="0 0 0.05"/><mass value="1.0"/>'
            f'<inertia ixx="{inertia:.6g}" ixy="0" ixz="0" iyy="{inertia:.6g}" iyz="0" izz="1e-5"/></inertial></link>'
        )
        parts.append(
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="link{k}"/>'
            f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
            f'<limit lower="-2.5" upper="2.5" effort="{effort:.4g}" velocity="{velocity:g}"/></joint>'
        )
    parts.append("</robot>")
    return "".join(parts)


def scaling_requests() -> list[tuple[str, int, int, dict]]:
    """(family, waypoints, joints, request body) of the scaling table."""
    panda = load_builtin("panda")
    start = WAYPOINTS[0]
    walk = random_walk(start, panda.position_lower, panda.position_upper, max(SCALING_WAYPOINTS))
    out = []
    for k in SCALING_WAYPOINTS:  # 0.42 x model cannot hold the walk's later poses against gravity
        out.append(("Panda, model torque", k, 7, {
            "robot": "panda", "waypoints": walk[:k].tolist(),
            "limits": {"acceleration": ACCELERATION.tolist(), "torque": "model"}, "sample_period": SAMPLE_PERIOD,
        }))
    for n in SCALING_JOINTS:
        lower, upper = np.full(n, -2.5), np.full(n, 2.5)
        wp = random_walk(np.zeros(n), lower, upper, CHAIN_WAYPOINTS, seed=13)
        out.append((f"chain of {n} (0.1 m, 1 kg links)", CHAIN_WAYPOINTS, n, {
            "robot": {"urdf": chain_urdf(n)}, "waypoints": wp.tolist(),
            "limits": {"acceleration": 5.0, "torque": "model"}, "sample_period": SAMPLE_PERIOD,
        }))
    return out


def scaling_section(client, url, reps, warmup):
    """The scaling cases and their interleaved round trips (index -> (median ms, min ms, answer, all ms))."""
    cases = scaling_requests()
    calls = {i: (lambda body=body: http_post(client, url, body)) for i, (_, _, _, body) in enumerate(cases)}
    return cases, timed_interleaved(calls, reps, warmup)


def scaling_reference(body: dict) -> Reference:
    """T* of a scaling request (the path and limits the service builds from it): the Interpolation
    scheme on grids that split each knot interval into equal stages (the knots are grid points),
    N doubled until T*(N, 2N) and T*(N/2, N) agree within REFERENCE_AGREEMENT."""
    problem = trajectory_problem(TrajectoryRequest.model_validate(body))
    path = problem.path
    breaks = (path.breaks - path.interval[0]) / path.length
    intervals = breaks.size - 1
    per = max(REFERENCE_PER_INTERVAL, -(-REFERENCE_MIN_STAGES // intervals))
    per += per % 2  # N / 2 is a multiple of the intervals too
    scheme = InterpolationScheme(path, problem.limits, problem.robot, problem.joint_names)
    return reference(scheme, lambda n: knot_grid(breaks, n), per * intervals, REFERENCE_AGREEMENT)


def scaling_rows(cases, measured, references: list[Reference]):
    """Table 5's rows, the Panda round trips by waypoints (ms) and the excesses over T*."""
    rows, by_k, excesses = [], {}, []
    for i, (family, k, n, _) in enumerate(cases):
        t_http, t_min, body, _ = measured[i]
        solver, ref = body["solver"], references[i]
        estimate = solver["estimated_excess"]
        excess = (body["duration"] - ref.t_star) / ref.t_star
        excesses.append(excess)
        rows.append((family, k, n, solver["gridpoints"], f"{body['duration']:.5f}",
                     "n/a" if estimate is None else f"{estimate:.2e}", solver["converged"], f"{excess:.2e}",
                     f"{ref.t_star:.6f} [{ref.stages}; {ref.agreement:.1e}]",
                     f"{max(v for q, v in body['check']['max_ratio'].items() if not q.endswith('_jump')):.4f}",
                     ms(body["timing_ms"].get("solve", float("nan"))), ms(t_http), ms(t_min)))
        if family.startswith("Panda"):
            by_k[k] = t_http
    return rows, by_k, excesses


def http_post(client, url, body, hops: list[float] | None = None):
    """The answer of one POST, decoded; with ``hops``, the round trip less the worker's time
    (Server-Timing ``worker``; ms) appended to it."""
    started = time.perf_counter()
    r = client.post(url, json=body, headers={"Accept-Encoding": "identity"})
    out = orjson.loads(r.content)
    if r.status_code != 200:
        raise RuntimeError(f"HTTP {r.status_code}: {str(out)[:400]}")
    if hops is not None:
        worker = parse_server_timing(r.headers.get("server-timing", "")).get("worker", float("nan"))
        hops.append((time.perf_counter() - started) * 1e3 - worker)
    return out


# --------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="R=3 repetitions, 1 warm-up (~15 s)")
    ap.add_argument("--workers", type=int, default=1, help="server worker processes (default 1)")
    ap.add_argument("--wait-idle", type=float, default=0.0, metavar="S",
                    help="first wait up to S seconds for other processes to use < 0.1 core (shared machines)")
    args = ap.parse_args(argv)
    if args.wait_idle > 0:
        wait_idle(args.wait_idle)
    reps, warmup = (3, 1) if args.quick else (15, 2)
    wall0 = time.perf_counter()
    cpu = CpuMonitor()

    import httpx  # the bench extra; imported here so that --help works without it

    robot, limits, request = problem()
    plain = PlainToppra(robot, limits)
    L = float(chord_length_knots(WAYPOINTS)[-1])

    print("# topp-service benchmark" + (" (--quick)" if args.quick else ""))
    print()
    print(machine_table(args.workers, reps, warmup))
    print()
    print(
        f"Standard case: Panda (7 joints), {len(WAYPOINTS)} waypoints, chord-length knots (path length "
        f"{L:.4f} rad), cubic not-a-knot; velocity limits from the model, acceleration "
        f"{ACCELERATION.tolist()} rad/s^2, torque {TORQUE_SCALE} x model effort limits "
        f"({np.round(limits.torque, 2).tolist()} N m), rest to rest, output every {SAMPLE_PERIOD} s."
    )
    print()

    # ---------------- Table 1 ----------------
    # The server runs from here to the end of Table 2 (idle in between); the rows of Table 1, and
    # the HTTP / plain-toppra pair of Table 2, are measured interleaved, one of each per repetition.
    res = core_solve(robot, limits)
    grid_s = res.trajectory.timing.s.copy()
    grid_n = grid_s.size
    traj = res.trajectory
    dur_b = traj.duration

    client = httpx.Client(timeout=60.0)
    mark = cpu.snapshot()
    server = Server(args.workers)
    try:
        ready_s = server.wait_ready(client)
        url = server.url + "/v1/trajectories"
        worker_ms, solve_ms = [], []

        # Timed without include_grid: plain toppra and Drake return no grid or maximum velocity curve
        # (with it, the answer is 259 kB instead of 175 kB).
        timed_request = {k: v for k, v in request.items() if k != "include_grid"}

        def http_call():
            r = client.post(url, json=timed_request, headers={"Accept-Encoding": "identity"})
            body = orjson.loads(r.content)
            if r.status_code != 200:
                raise RuntimeError(f"HTTP {r.status_code}: {body}")
            parts = parse_server_timing(r.headers.get("server-timing", ""))
            worker_ms.append(parts.get("worker", float("nan")))
            solve_ms.append(parts.get("solve", float("nan")))
            return body

        http_call()  # the worker's first solve (lazy imports, caches)
        t1 = timed_interleaved(
            {
                "a": lambda: plain.solve(WAYPOINTS, grid_s),
                "b_solve": lambda: core_solve(robot, limits),
                "b_full": lambda: core_full(robot, limits),
                "verify": lambda: verify.check(traj, limits, robot),
                "sample": lambda: traj.sample(SAMPLE_PERIOD, robot),
                "c": http_call,
            },
            reps,
            warmup,
        )
        worker_ms, solve_ms = worker_ms[-reps:], solve_ms[-reps:]
        (t_a, t_a_min, (dur_a, _sa), _), (t_b_solve, t_b_solve_min, _, _) = t1["a"], t1["b_solve"]
        t_b_full, t_b_full_min, (res_full, report, _samples), _ = t1["b_full"]
        t_verify, t_sample = t1["verify"][0], t1["sample"][0]
        t_c, t_c_min, body, _ = t1["c"]
        other1, mark = cpu.since(mark), cpu.snapshot()
        t2 = table2_measure(robot, limits, plain, L, dur_b, http_call, reps, warmup)
        other2, mark = cpu.since(mark), cpu.snapshot()
        t4 = drake_section(robot, limits, client, url, reps, warmup) if drake_version() else None
        other4, mark = cpu.since(mark), cpu.snapshot()
        t5 = scaling_section(client, url, reps, warmup)
        other5 = cpu.since(mark)
        grid_body = http_post(client, url, request)  # the grid, for the comparison with the in-process one
    finally:
        client.close()
        server.stop()

    dur_c = float(body["duration"])
    grid_c = np.asarray(grid_body["grid"]["s"])
    same_grid = grid_c.size == grid_n and np.allclose(grid_c, grid_s, rtol=0, atol=1e-12)
    torque_ratio = body["check"]["max_ratio"].get("torque")

    print(f"## Table 1 - same grid ({grid_n} points, the grid the adaptive solver ends with)")
    print()
    rows = [
        ("a) plain toppra in process (spline, 3 constraints, seidel, ConstAccel, 100 Hz samples)",
         ms(t_a), "1.00", f"{dur_a:.6f}", grid_n),
        ("b) core.topp.time_optimal, adaptive default (solve only)",
         ms(t_b_solve), f"{t_b_solve / t_a:.2f}", f"{dur_b:.6f}",
         f"{grid_n} (solves on {', '.join(str(n) for n, _ in res.iterations)})"),
        ("b) core solve + verify.check + sample(0.01, robot)",
         ms(t_b_full), f"{t_b_full / t_a:.2f}", f"{res_full.trajectory.duration:.6f}", grid_n),
        (f"b) of which verify.check ({report.samples} samples, torques from the path dynamics)",
         ms(t_verify), f"{t_verify / t_a:.2f}", "", ""),
        (f"b) of which sample(0.01, robot) ({len(_samples)} samples)",
         ms(t_sample), f"{t_sample / t_a:.2f}", "", ""),
        (f"c) HTTP POST /v1/trajectories round trip incl. JSON decode (orjson; {args.workers} worker)",
         ms(t_c), f"{t_c / t_a:.2f}", f"{dur_c:.6f}", grid_c.size),
        ("c) of which in the worker (Server-Timing worker)",
         ms(statistics.median(worker_ms)), f"{statistics.median(worker_ms) / t_a:.2f}", "", ""),
        ("c) of which the solve (Server-Timing solve)",
         ms(statistics.median(solve_ms)), f"{statistics.median(solve_ms) / t_a:.2f}", "", ""),
    ]
    print(table(("row", "ms (median)", "ratio to a)", "duration (s)", "grid points"), rows))
    print()
    print(
        f"Minimum times (ms): a) {ms(t_a_min)}, b) solve {ms(t_b_solve_min)}, b) full {ms(t_b_full_min)}, "
        f"c) {ms(t_c_min)}. Durations a) vs b) differ by {abs(dur_a - dur_b) / dur_b:.1e} (relative); "
        f"HTTP grid identical to the in-process grid: {same_grid}. Server ready after {ready_s:.1f} s."
    )
    print(
        f"Response check: feasible={body['check']['feasible']}, max_ratio "
        + ", ".join(f"{k} {v:.4f}" for k, v in body["check"]["max_ratio"].items())
        + f"; in-process check max_ratio torque {report.max_ratio.get('torque', float('nan')):.4f}. "
        f"solver.iterations {body['solver']['iterations']}, estimated_excess {body['solver']['estimated_excess']:.2e}."
    )
    print(disturbance(other1))
    if torque_ratio is None or abs(torque_ratio - 1) > 0.01:
        print(f"WARNING: torque is not active (max_ratio.torque = {torque_ratio}); the case is not as intended.")
    print()

    # ---------------- Table 2 ----------------
    (t_ref, t_star, excess_adaptive, uniform, n_eq_est, n_eq, dur_eq, t_eq, t_eq_min, t_c2, t_c2_min,
     pair_ratio) = t2
    n1, n2 = REFERENCE_N
    excess_eq = (dur_eq - t_star) / t_star
    ratio_eq = t_c2 / t_eq

    print("## Table 2 - accuracy at equal cost")
    print()
    print(
        f"Reference T* = 2 T(N={n2}) - T(N={n1}) = 2 x {t_ref[n2]:.9f} - {t_ref[n1]:.9f} = {t_star:.9f} s "
        f"(Richardson extrapolation of toppra's first-order Interpolation scheme, core's compiled passes, on "
        f"uniform grids of N={n1} and {n2} stages; "
        f"the same from N={n1 // 2} and {n1} differs by "
        f"{abs(2 * t_ref[n1] - t_ref[n1 // 2] - t_star) / t_star:.1e} relative)."
    )
    print()
    rows = [
        ("adaptive default, HTTP round trip (interleaved with the last row)", f"{grid_n - 1} (adaptive)",
         f"{dur_c:.6f}", f"{(dur_c - t_star) / t_star:.2e}", "", ms(t_c2), reps),
        ("adaptive default, core solve in process", f"{grid_n - 1} (adaptive)", f"{dur_b:.6f}",
         f"{excess_adaptive:.2e}", "", ms(t_b_solve), reps),
    ]
    for n, dur_n, e_n, t_n, dur_core, r_n in uniform:
        rows.append(("plain toppra, uniform", n, f"{dur_n:.6f}", f"{e_n:.2e}",
                     f"{(dur_core - t_star) / t_star:.2e}", ms(t_n), r_n))
    rows.append((f"plain toppra, uniform of equal accuracy (interpolated N = {n_eq_est:.0f}; confirming run)",
                 n_eq, f"{dur_eq:.6f}", f"{excess_eq:.2e}", "", ms(t_eq), reps))
    print(table(("method", "stages", "duration (s)", "excess over T*", "core.topp (trapezoidal) same grid: excess",
                 "ms (median)", "R"), rows))
    print()
    print(
        f"HTTP round trip / plain toppra on a uniform grid of equal accuracy (N = {n_eq}): "
        f"{ms(t_c2)} / {ms(t_eq)} = **{ratio_eq:.2f}** (target <= 1.0, aim 0.5); median of the "
        f"per-repetition ratios {pair_ratio:.2f}, of the minimum times {t_c2_min / t_eq_min:.2f}. "
        f"In-process core solve (Table 1) / same: {t_b_solve / t_eq:.2f}."
    )
    print(disturbance(other2))
    print()

    # ---------------- Table 3 ----------------
    mark = cpu.snapshot()
    t3 = timed_interleaved({n: (lambda n=n: core_solve(robot, limits, gridpoints=n + 1)) for n in COST_N}, reps, warmup)
    cost = [(n, t3[n][0]) for n in COST_N]
    other3 = cpu.since(mark)
    cn = np.array([c[0] for c in cost], float)
    ct = np.array([c[1] for c in cost])
    slope, intercept = np.polyfit(cn, ct, 1)
    resid = ct - (slope * cn + intercept)
    print("## Table 3 - cost of core.topp.time_optimal vs grid stages (uniform, gridpoints = N+1)")
    print()
    rows = [(n, ms(t), f"{t / n * 1e3:.1f}", f"{slope * n + intercept:.1f}") for n, t in cost]
    print(table(("stages N", "ms (median)", "us per stage", "linear fit ms"), rows))
    print()
    print(
        f"Least-squares fit: {intercept:.2f} ms + {slope * 1e3:.1f} us x N; largest residual "
        f"{np.abs(resid).max():.2f} ms ({np.abs(resid).max() / ct.max() * 100:.1f}% of the N={COST_N[-1]} time); "
        f"us per stage at N>={COST_N[2]}: {(ct / cn * 1e3)[2:].min():.1f}-{(ct / cn * 1e3)[2:].max():.1f}."
    )
    print(disturbance(other3))
    print()

    # ---------------- Table 4 ----------------
    print("## Table 4 - Drake's Toppra on the same problem")
    print()
    drake_ratio = float("nan")
    if t4 is None:
        print("Drake is not installed: this table is skipped (`pip install '.[bench]'`: drake 1.51, the wheel "
              "for Python 3.11 on Linux x86_64 and macOS).")
    else:
        rows4, notes4 = t4
        print(
            f"Drake {drake_version()}: `Toppra(path, plant, Toppra.CalcGridPoints(path, CalcGridPointsOptions()))` "
            "with AddJointVelocityLimit, AddJointAccelerationLimit and AddJointTorqueLimit (kInterpolation), "
            "then SolvePathParameterization, in process, timed from the grid on; the service's HTTP round "
            "trip (solve, dense check, 100 Hz samples, JSON) at its default tolerance and at 0.9 x "
            "Drake's excess over T*, interleaved with it. Excess over T* (Richardson, as in Table 2) for each torque "
            "limit; Drake's max ratios from 20001 uniform samples of its s(t) (torque by RNEA), ours from the "
            "dense check. " + "; ".join(notes4) + "."
        )
        print()
        print(table(("row", "torque x model", "grid points", "duration (s)", "excess over T*", "max |value| / limit",
                     "ms (median)", "ratio to Drake"), rows4))
        drake_ratio = max(float(r[-1].split()[0]) for r in rows4 if r[0].startswith("HTTP"))
        print()
        print(disturbance(other4))
    print()

    # ---------------- Table 5 ----------------
    # T* in process, after every timed section (the server has stopped).
    cases5, measured5 = t5
    t0 = time.perf_counter()
    refs5 = [scaling_reference(body) for _, _, _, body in cases5]
    ref_s = time.perf_counter() - t0
    rows5, by_k, excess5 = scaling_rows(cases5, measured5, refs5)
    print("## Table 5 - scaling (HTTP round trip, default tolerance)")
    print()
    print(
        f"Panda: the first K waypoints of one random walk ({WALK_STEP} rad steps from the standard path's first "
        f"waypoint, seed 11), limits as the standard case; chain: a generated URDF of n revolute joints (0.1 m, "
        f"1 kg links, axes alternating y / x, 2 rad/s, effort limits 1.5 x the largest gravity load), "
        f"{CHAIN_WAYPOINTS} waypoints of a random walk, "
        f"5 rad/s^2 and the model's effort limits. Median of R={reps} interleaved round trips, Accept-Encoding: "
        "identity. `estimated excess` and `converged` are the service's own estimate; `excess over T*` is "
        "against T* = 2 T(2N) - T(N) (Richardson, as in Table 2) of toppra's first-order Interpolation scheme "
        "(core's compiled passes, in process, after the timed sections) on the path and limits the service "
        "builds from the request, on grids that split each knot interval into equal stages (the knots are grid "
        f"points), N from {REFERENCE_PER_INTERVAL} stages per interval (at least {REFERENCE_MIN_STAGES}), doubled "
        f"until T*(N, 2N) and T*(N/2, N) agree within {REFERENCE_AGREEMENT:g} relative (the column's agreement). "
        f"T* of the {len(refs5)} cases took {ref_s:.1f} s."
    )
    print()
    print(table(("path", "waypoints", "joints", "grid points", "duration (s)", "estimated excess", "converged",
                 "excess over T*", "T* (s) [N stages; agreement]", "max ratio", "solve ms (worker)", "ms (median)",
                 "ms (min)"), rows5))
    print()
    k_lo, k_hi = 40, max(SCALING_WAYPOINTS)
    cost_ratio = by_k[k_hi] / by_k[k_lo] if k_lo in by_k else float("nan")
    within5 = all(e <= DEFAULT_TOLERANCE for e in excess5)
    worst5 = int(np.argmax(excess5))
    print(f"Panda {k_lo} -> {k_hi} waypoints: round trip x{cost_ratio:.1f} (target <= 11 at the same accuracy). "
          f"Excess over T* <= {DEFAULT_TOLERANCE:g} in every row: {within5} (largest {excess5[worst5]:.2e}, "
          f"{cases5[worst5][0]}, {cases5[worst5][1]} waypoints); T* agreement at most "
          f"{max(r.agreement for r in refs5):.1e}.")
    print(disturbance(other5))
    print()

    wall = time.perf_counter() - wall0
    other = cpu.since()
    if other is not None:
        _, foreign, steal = other
        print(
            f"CPU used by other processes during the run: {foreign:.2f} cores on average "
            f"(steal {steal:.2f}) of {os.cpu_count()}."
            + (" WARNING: the machine was not idle; timings are disturbed - rerun on an idle machine."
               if foreign > 0.1 or steal > 0.1 else "")
        )
        print()
    print(
        f"**Summary:** same grid ({grid_n} pts): core solve / plain toppra = {t_b_solve / t_a:.2f}, "
        f"core solve+verify+sample / plain = {t_b_full / t_a:.2f}, HTTP / plain = {t_c / t_a:.2f}; "
        f"adaptive excess {excess_adaptive:.1e} vs T*, equal-accuracy uniform N = {n_eq}: "
        f"HTTP / plain toppra = {ratio_eq:.2f} (target <= 1.0); core cost {slope * 1e3:.0f} us/stage; "
        f"HTTP / Drake's Toppra (worst row) {drake_ratio:.2f} (target <= 1.0); Panda 40 -> 400 waypoints "
        f"x{cost_ratio:.1f}; scaling excess over T* <= {DEFAULT_TOLERANCE:g} in every row: {within5} "
        f"(largest {excess5[worst5]:.1e}). Bench wall time {wall:.0f} s."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
