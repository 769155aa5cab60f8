"""Running IPOPT on one layout of stages: the NLP's numbers, a solve, and what is accepted of it.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverFailed
from ..limits import Limits
from ..paths import JointPath
from ..trajectory import JerkTimedTrajectory
from .layout import Parameters, collocation_fractions
from .segments import Segments

ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
FRAME_SPEEDS = ("cartesian_linear_velocity", "cartesian_angular_velocity")  # names as in core.verify
CONTINUITY_TOLERANCE = 1e-7  # relative to each state's largest magnitude (and 1)


def nlp_data(
    params, layout: Segments, limits: Limits, w, limited, T, t_min, margins, v_start, v_end, rest_zero_acc,
    frame_limit=None, stops=(),
):
    """Parameter vector (without the objective scale, ``Parameters.pack``) and bounds of the NLP of
    ``build.solver``; ``params``: the blocks of ``PieceData.parameters``."""
    N = layout.stages
    n = w.size
    inv = np.zeros((n, 1))  # 1 / limit per joint and limited quantity; 0 where unlimited
    if limited:
        inv = np.column_stack([1.0 / getattr(limits, q) for q in limited])
    mask = (layout.seg[1:] == layout.seg[:-1]).astype(float)[None, :]  # stages of one segment: equal h
    invf = np.zeros((2, 1))  # 1 / frame speed limit^2 (linear, angular); 0 where unlimited
    bound = [np.repeat(margins[q][:, None], n, axis=1) for q in limited]  # (N, n) each: per stage
    if frame_limit is not None:
        invf = (1.0 / frame_limit.bounds**2)[:, None]
        bound += [margins[q][:, None] ** 2 for q in FRAME_SPEEDS]  # the ratios are squared
    blocks = {**params, "inverse_limits": np.tile(inv, (1, N)), "weights": np.tile(w[:, None], (1, N)),
              "inverse_frame_limits": np.tile(invf, (1, N)), "same_segment": mask}
    p = Parameters(N, n, layout.points, inv.shape[1]).pack(blocks)
    bound = np.tile(np.hstack(bound), (1, layout.points)).ravel() if bound else np.zeros(0)
    total = (0.0, np.inf) if T is None else (T, T)
    lbg = np.concatenate([np.zeros(3 * N), -bound, np.zeros(N - 1), [total[0]]])
    ubg = np.concatenate([np.zeros(3 * N), bound, np.zeros(N - 1), [total[1]]])

    inf = np.inf
    G = layout.n_g.size
    nodes_seg = np.concatenate((layout.seg, [G - 1]))
    lo = layout.knots_r[layout.first[nodes_seg]].copy()
    hi = layout.knots_r[layout.first[nodes_seg + 1]].copy()
    lo[layout.bounds] = hi[layout.bounds] = layout.knots_r[layout.first]  # pinned at segment ends
    lbx = np.column_stack([lo, np.zeros(N + 1), np.full(N + 1, -inf)])
    ubx = np.column_stack([hi, np.full(N + 1, inf), np.full(N + 1, inf)])
    lbx[0, 1] = ubx[0, 1] = v_start
    lbx[-1, 1] = ubx[-1, 1] = v_end
    if rest_zero_acc and v_start == 0:
        lbx[0, 2] = ubx[0, 2] = 0.0
    if rest_zero_acc and v_end == 0:
        lbx[-1, 2] = ubx[-1, 2] = 0.0
    # At a corner the path acceleration is 0 too, whatever the objective: the node's acceleration is
    # shared by the stage arriving (it must brake, a <= 0) and the one leaving (a >= 0); any other
    # value makes s_dot negative inside one of them, and the motion overshoots the corner.
    stops = np.asarray(stops, dtype=int)
    lbx[stops, 1:] = ubx[stops, 1:] = 0.0
    variables = layout.variables
    return {
        "p": p,
        "lbx": variables.pack(lbx, np.full(N, -inf), np.full(N, 1e-6 * t_min / N)),
        # a stage may last up to the whole fixed T (duration = 1e4 s is a valid request)
        "ubx": variables.pack(ubx, np.full(N, inf), np.full(N, max(100.0 * t_min, T or 0.0))),
        "lbg": lbg,
        "ubg": ubg,
    }


def run(solver, raw, data, x0, warm=None):
    """Solve with IPOPT from x0: (solution, return status, iterations, seconds); SolverFailed if not solved.

    ``warm``: a dict carried from solve to solve of one problem: empty at first; then the
    multipliers and objective scale of the last solve, and the next solve starts from them
    with the warm-start solver ``warm["solver"]()``."""
    warm = {} if warm is None else warm
    if "lam_g" in warm:
        fscale = warm["fscale"]
        p = Parameters.scaled(data["p"], fscale)
        t0 = time.perf_counter()
        solver = warm["solver"]()
        sol = solver(x0=x0, p=p, lbx=data["lbx"], ubx=data["ubx"], lbg=data["lbg"], ubg=data["ubg"],
                     lam_x0=warm["lam_x"], lam_g0=warm["lam_g"])
    else:
        f0 = abs(float(raw(x0, Parameters.scaled(data["p"], 1.0))))
        fscale = 1.0 / f0 if f0 > 0 else 1.0  # objective ~1 at the warm start
        p = Parameters.scaled(data["p"], fscale)
        t0 = time.perf_counter()
        sol = solver(x0=x0, p=p, lbx=data["lbx"], ubx=data["ubx"], lbg=data["lbg"], ubg=data["ubg"])
    secs = time.perf_counter() - t0
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", 0))
    if status not in ACCEPTED:
        raise SolverFailed(
            f"IPOPT stopped with status {status} after {iters} iterations ({secs:.3g} s): no trajectory "
            "is returned. Near the minimum time the smooth objectives need more stages than the "
            "default (gridpoints) or more time (duration, time_factor); a jerk limit far below "
            "what the path needs has the same effect",
            field=("objective",),
            status=status,
            iterations=iters,
        )
    if "solver" in warm:
        warm.update(fscale=fscale, lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel())
    return np.asarray(sol["x"]).ravel(), status, iters, secs


def check_continuity(x, layout: Segments, status: str, iterations: int) -> None:
    """SolverFailed when the stages do not join: IPOPT accepts (Solved_To_Acceptable_Level) with a
    constraint violation up to 1e-2, and the dense check, which looks at limits, would not see the
    jump of position, speed or acceleration at a node that such a violation means."""
    jump = layout.variables.jumps(x)
    if jump.max() > CONTINUITY_TOLERANCE:
        raise SolverFailed(
            f"IPOPT stopped with status {status} after {iterations} iterations, but its stages do not "
            f"join (relative jump {jump.max():.2g} of {('position', 'speed', 'acceleration')[int(np.argmax(jump))]} "
            "at a node): no trajectory is returned; more gridpoints or more time may help",
            field=("objective",),
            status="discontinuous",
            ipopt_status=status,
            jump=float(jump.max()),
        )


def trajectory(path: JointPath, x, layout: Segments, scale, s0) -> JerkTimedTrajectory:
    """The solution x as what it is, s(t) cubic per stage (s = s0 + r / scale)."""
    variables = layout.variables
    X = variables.states(x)
    t = np.concatenate(([0.0], np.cumsum(variables.durations(x))))
    return JerkTimedTrajectory(
        path, t, s0 + X[:, 0] / scale, np.maximum(X[:, 1], 0.0) / scale, X[:, 2] / scale, variables.jerks(x) / scale
    )


def point_positions(x: np.ndarray, layout: Segments) -> np.ndarray:
    """r (N, K) at the collocation points ``collocation_fractions`` of every stage, from the decision vector."""
    return layout.variables.positions(x, collocation_fractions(layout.points))
