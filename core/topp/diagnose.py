"""core's typed errors for a time-optimal problem that has no solution, naming limit, joint and s.

Before solving: the path leaving the position range, a boundary path speed above what the speed
limits allow there. After a solve: a solution that does not move (``check_moving``). After a
failed solve, ``diagnose`` turns toppra's failure (no x on the grid) into the most specific
``Infeasible`` it can name: torque too small to hold, start or stop the path at rest; a boundary
speed above what the acceleration or torque limits allow; limits that cannot reach the end speed.
Path positions s are in the user's units, path speeds ds/dt in s units per second, torques in N m.
"""

from __future__ import annotations

import numpy as np

from ..errors import Infeasible, InvalidInput, SolverFailed
from ..limits import Limits
from ..paths import JointPath
from .backend import load_backend
from .constraints import GridData, UnitPath


def check_position_range(path: JointPath, limits: Limits, names: tuple[str, ...], samples: int = 2000) -> None:
    """Raise ``Infeasible`` if q(s) leaves [position_lower, position_upper] at one of ``samples``
    uniform path positions or a waypoint (where a linear path has its extremes; nothing to check
    unless both bounds are given)."""
    lo, hi = limits.position_lower, limits.position_upper
    if lo is None or hi is None:
        return
    s = np.union1d(np.linspace(*path.interval, samples), path.knots)
    q = path(s)
    tol = 1e-9
    for bound, side in ((lo, "below"), (hi, "above")):
        bad = (q < bound - tol) if side == "below" else (q > bound + tol)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise Infeasible(
                f"the path leaves the position range of {names[j]} ({lo[j]:g} .. {hi[j]:g}) "
                f"at s={s[k]:.4g}: q={q[k, j]:.4g}",
                field=("waypoints",),
                limit="position",
                joint=names[j],
                s=float(s[k]),
                value=float(q[k, j]),
                bound=float(bound[j]),
            )


def check_boundary_speeds(data: GridData, x_start, x_end, sd_start, sd_end) -> None:
    """A boundary path speed above the velocity limit there (toppra does not check the end).

    ``x_start`` / ``x_end``: the squared boundary speeds in sigma units, ``sd_start`` / ``sd_end``
    the same speeds ds/dt as the caller gave them (for the message).
    """
    if not data.speed_limited:
        return
    data.at(np.array([0.0, 1.0]))
    xmax = data.velocity_bound()
    for name, xb, i, value in (("start_path_velocity", x_start, 0, sd_start), ("end_path_velocity", x_end, 1, sd_end)):
        x_joints = np.inf
        if data.limits.velocity is not None:
            with np.errstate(divide="ignore", over="ignore"):
                x_joints = float(np.min((data.limits.velocity / np.abs(data.dq[i])) ** 2))
        if data.cartesian is not None and xb > xmax[i] * (1 + 1e-9) and xb <= x_joints * (1 + 1e-9):
            vmax = np.sqrt(xmax[i]) * data.length
            raise Infeasible(
                f"{name} {value:g} exceeds the largest path speed the speed limits of frame "
                f"{data.cartesian.frame} allow at s={data.s0 + data.length * i:.4g} ({vmax:.4g})",
                field=(name,),
                limit="cartesian",
                s=float(data.s0 + data.length * i),
                value=float(value),
                bound=float(vmax),
            )
        if xb > xmax[i] * (1 + 1e-9):
            with np.errstate(divide="ignore", over="ignore"):  # a still joint binds nothing: inf
                joint = int(np.argmin((data.limits.velocity / np.abs(data.dq[i])) ** 2))
            vmax = np.sqrt(xmax[i]) * data.length
            s = data.s0 + data.length * i
            raise Infeasible(
                f"{name} {value:g} exceeds the largest path speed the velocity limits allow at s={s:.4g} "
                f"({vmax:.4g}), set by the velocity limit of {data.names[joint]}",
                field=(name,),
                limit="velocity",
                joint=data.names[joint],
                s=float(s),
                value=float(value),
                bound=float(vmax),
            )


def check_moving(data: GridData, sigma: np.ndarray, x: np.ndarray) -> None:
    """Raise if a solution x (N+1,) on grid ``sigma`` has zero speed at both ends of a stage: it
    never gets past that stage (``InvalidInput`` for a 2-point grid, ``Infeasible`` otherwise)."""
    stalled = np.flatnonzero((x[:-1] <= 0) & (x[1:] <= 0))
    if stalled.size:
        i = int(stalled[0])
        s_a, s_b = data.s0 + data.length * sigma[i], data.s0 + data.length * sigma[i + 1]
        if sigma.size == 2:
            raise InvalidInput(
                "a grid of 2 points cannot start and end at rest (its one stage has zero speed "
                "at both ends); use gridpoints >= 3",
                field=("gridpoints",),
            )
        raise Infeasible(
            f"the limits allow no motion between s={s_a:.4g} and s={s_b:.4g} (the path speed is "
            "zero there); they are too small to move along this path",
            field=("limits",),
            limit="all",
            s=float(s_a),
        )


def diagnose(data: GridData, constraints, K, sigma, x_start, x_end, sd_start, sd_end) -> Exception:
    """The most specific error we can name for a failed solve.

    ``constraints``: the toppra constraints of the failed solve on grid ``sigma`` (N+1,), ``K``
    (N+1, 2) its controllable sets of x in sigma units (NaN from the stage where it failed),
    boundary speeds as for ``check_boundary_speeds``. Returns the error; the caller raises it.
    """
    toppra = load_backend()
    R = data.R
    algo = toppra.algorithm.TOPPRA(
        constraints, UnitPath(data.path.dof, R), gridpoints=R * sigma, solver_wrapper="seidel"
    )
    s_of = lambda i: float(data.s0 + data.length * sigma[i])  # noqa: E731
    limits = data.limits

    # 1. Torque at rest. At x = 0 the admissible path accelerations are an interval [lo, hi]
    # (|m_j u + g_j| <= tau_j for every joint); it must be non-empty to hold the path, contain
    # some u > 0 to start from rest and some u < 0 to stop.
    if limits.torque is not None:
        m, _c, g = data.dyn
        tau = limits.torque
        last = sigma.size - 1

        def rest_interval(i: int):
            lo, hi, lo_j, hi_j = -np.inf, np.inf, None, None
            for j in range(m.shape[1]):
                if abs(m[i, j]) < 1e-12:
                    if abs(g[i, j]) > tau[j]:
                        return j, None, None, None
                    continue
                a, b = sorted(((-tau[j] - g[i, j]) / m[i, j], (tau[j] - g[i, j]) / m[i, j]))
                if a > lo:
                    lo, lo_j = a, j
                if b < hi:
                    hi, hi_j = b, j
            return lo, hi, lo_j, hi_j

        # A finite lo or hi has its joint lo_j or hi_j: hi <= 0 and lo >= 0 below always name one.
        boundary = ([0] if x_start == 0 else []) + ([last] if x_end == 0 else [])
        for i in boundary + list(range(sigma.size)):
            lo, hi, lo_j, hi_j = rest_interval(i)
            if hi is None:
                return torque_error(data, lo, s_of(i), g[i, lo], tau[lo])
            if lo > hi:  # cannot even hold still: name the joint most loaded by gravity
                j = lo_j if abs(g[i, lo_j]) / tau[lo_j] >= abs(g[i, hi_j]) / tau[hi_j] else hi_j
                return torque_error(data, j, s_of(i), g[i, j], tau[j])
            if i in boundary and i == 0 and hi <= 0:
                return torque_error(data, hi_j, s_of(i), g[i, hi_j], tau[hi_j], "start moving along the path")
            if i in boundary and i == last and lo >= 0:
                return torque_error(data, lo_j, s_of(i), g[i, lo_j], tau[lo_j], "stop at the end of the path")

    # 2. Boundary speeds above what acceleration or torque limits allow at the ends (velocity
    # limits there were checked before solving, by check_boundary_speeds).
    X = algo.compute_feasible_sets() / R**2
    for name, xb, i, value in (
        ("start_path_velocity", x_start, 0, sd_start),
        ("end_path_velocity", x_end, sigma.size - 1, sd_end),
    ):
        top = X[i, 1] if np.isfinite(X[i, 1]) else 0.0
        if xb > top * (1 + 1e-6) + 1e-12:
            vmax = np.sqrt(max(top, 0.0)) * data.length
            return Infeasible(
                f"{name} {value:g} exceeds the largest path speed the acceleration or torque limits "
                f"allow at s={s_of(i):.4g} ({vmax:.4g})",
                field=(name,),
                limit="acceleration or torque",
                s=s_of(i),
                value=float(value),
                bound=float(vmax),
            )

    # 3. Feasible at every point, but not controllable: cannot brake or reach in time.
    if np.isnan(K).any():
        i = int(np.flatnonzero(np.isnan(K).any(axis=1)).max())
        return Infeasible(
            f"the limits cannot bring the path to end_path_velocity {sd_end:g}: "
            f"no admissible path speed at s={s_of(i):.4g}",
            field=("end_path_velocity",),
            limit="controllability",
            s=s_of(i),
        )
    if x_start < K[0, 0]:
        vmin = np.sqrt(max(K[0, 0], 0.0)) * data.length
        return Infeasible(
            f"start_path_velocity {sd_start:g} is too slow: the limits can only follow the path from "
            f"s={s_of(0):.4g} at a path speed of at least {vmin:.4g}",
            field=("start_path_velocity",),
            limit="controllability",
            s=s_of(0),
            bound=float(vmin),
        )
    if x_start > K[0, 1]:
        vmax = np.sqrt(max(K[0, 1], 0.0)) * data.length
        return Infeasible(
            f"start_path_velocity {sd_start:g} is too fast to stop or follow the path within the "
            f"limits; at most {vmax:.4g} is admissible",
            field=("start_path_velocity",),
            limit="controllability",
            s=s_of(0),
            bound=float(vmax),
        )
    return SolverFailed("toppra found no parameterisation (numerical failure)", status="toppra-failed")


def torque_error(
    data: GridData, j: int, s: float, load: float, tau: float, action: str = "hold the path"
) -> Infeasible:
    """``Infeasible`` naming joint ``j``'s torque limit ``tau`` (N m), too small to ``action`` at
    path position ``s`` against the gravity load ``load`` (N m)."""
    return Infeasible(
        f"torque limit of {data.names[j]} ({tau:g} N m) is too small to {action} at "
        f"s={s:.4g} (gravity load {abs(load):.4g} N m)",
        field=("limits", "torque"),
        limit="torque",
        joint=data.names[j],
        s=s,
        value=float(abs(load)),
        bound=float(tau),
    )
