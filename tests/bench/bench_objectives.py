"""Benchmark: the CasADi objectives (core.optimal) against the TOPP-RA solve of the same request.

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_objectives.py [--reps R] [--stages N]

Standard case of bench_topp.py (Panda, 6 waypoints, model velocity limits, datasheet accelerations,
0.42 x the model's torque limits). For each objective: the first call in a fresh process
(includes building CasADi's NLP and its derivatives, once per problem structure and process) and
the median of R repeated calls (the solver object reused, as in a long-lived worker), each as a
ratio to the median ``core.topp.time_optimal`` solve of the same request (target <= 20x). Jerk
and energy at the default time_factor 1.5; jerk-limited time with jerk 200 rad/s^3 per joint.

Many-piece table (``--many``, default on): paths with many spline pieces through
``service.jobs.solve_trajectory`` in process (problem build, solve, dense check, sampling,
encoding; IPOPT's CPU time bounded by the default 10 s budget): a planner's path (a random walk
of 20 Panda waypoints, blended: lines and short blends, the model's limits), a 200-waypoint Panda
joint path (199 pieces) and a Panda task-space path through 4 poses (3 straight lines with
corners, ~120 IK points), each objective once (after one warm-up request per case); jerk-limited
time only on the task-space path (the others' is core.jerk's, in bench_jerk.py). ``--exact`` adds the same
requests with one segment of stages per path piece (the layout before grouping,
``optimise(..., group=False)``, called in core directly: problem build, solve, dense check) for comparison.
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import time
from dataclasses import replace

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
for p in (REPO, HERE):
    if p not in sys.path:
        sys.path.insert(0, p)

from bench_topp import WAYPOINTS, problem  # noqa: E402

from core import optimal, topp, verify  # noqa: E402
from core.budget import Budget  # noqa: E402
from core.errors import OutOfTime  # noqa: E402
from core.paths import JointPath  # noqa: E402

JERK_LIMIT = 200.0
MANY_JERK_LIMIT = 50.0  # rad/s^3, jerk-limited time on the many-piece paths
BUDGET_S = 10.0  # the service's default solve budget


def many_piece_requests() -> dict[str, dict]:
    """Request bodies (POST /v1/trajectories) of the many-piece cases, jerk objective."""
    p0 = np.array([0, 0, 0, -1.5, 0, 1.5, 0.0])
    p1 = np.array([0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9])
    u = np.linspace(0, 1, 200)[:, None]
    joints = p0 + (p1 - p0) * u + 0.15 * np.sin(2 * np.pi * u * np.arange(1, 8) / 3)
    corners = [[0.46486, 0.0, 0.5846], [0.46486, 0.3, 0.45], [0.36, 0.3, 0.45], [0.36, -0.1, 0.58]]
    rng = np.random.default_rng(5)  # a planner's path: turns at every waypoint, steps up to 0.12 rad
    walk = np.cumsum(np.vstack([[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8], rng.uniform(-0.12, 0.12, (19, 7))]), axis=0)
    return {
        "blended walk, 20 waypoints": {
            "robot": "panda", "waypoints": walk.tolist(), "interpolation": "blended", "sample_period": 0.05,
        },
        "joint path, 200 waypoints": {
            "robot": "panda", "waypoints": joints.tolist(), "limits": {"acceleration": 5.0, "torque": "model"},
            "sample_period": 0.05,
        },
        "task-space path, 4 poses": {
            "robot": "panda", "initial_configuration": [0, -0.3, 0, -2.0, 0, 1.7, 0.7853981634],
            "cartesian": {"frame": "panda_hand",
                          "poses": [{"position": p, "orientation": [1, 0, 0, 0]} for p in corners]},
            "limits": {"acceleration": 5.0, "torque": "model"}, "sample_period": 0.05,
        },
    }


def solve_exact(req, budget: Budget) -> dict:
    """The fields of the table for ``req`` solved with one segment per path piece
    (``optimise(..., group=False)``): core directly, as core.pipeline calls it (the service has no
    such option), from the problem build to the dense check."""
    from core.errors import SolverFailed
    from schemas.convert import trajectory_problem

    problem = trajectory_problem(req)
    res = optimal.optimise(
        problem.path, problem.limits, problem.robot, req.objective, duration=req.duration,
        time_factor=req.time_factor, weights=req.weights, start_path_velocity=req.start_path_velocity,
        end_path_velocity=req.end_path_velocity, stages=None if req.gridpoints is None else req.gridpoints - 1,
        budget_s=budget.time_s, joint_names=problem.joint_names, group=False,
    )
    check = verify.check(res.trajectory, problem.limits, problem.robot)
    if not check.feasible:  # where the service answers 422
        raise SolverFailed("limits not met", status="limits-not-met")
    return {"pieces": problem.path.breaks.size - 1, "stages": res.grid_size - 1, "solves": len(res.rounds),
            "nlp_iterations": res.nlp_iterations, "duration": res.trajectory.duration,
            "feasible": check.feasible, "max_ratio": max(check.max_ratio.values())}


def solve_service(req, budget: Budget) -> dict:
    """The fields of the table for ``req`` through service.jobs.solve_trajectory (grouped segments)."""
    import json

    from schemas.convert import trajectory_problem
    from service.jobs import solve_trajectory

    d = json.loads(solve_trajectory(req, budget, want_ros=False).body)
    solver = d["solver"]
    pieces = d["cartesian"]["ik_points"] - 1 if "cartesian" in d else trajectory_problem(req).path.breaks.size - 1
    return {"pieces": pieces, "stages": solver["gridpoints"] - 1, "solves": len(solver["iterations"]),
            "nlp_iterations": solver["nlp_iterations"], "duration": d["duration"],
            "feasible": d["check"]["feasible"], "max_ratio": max(d["check"]["max_ratio"].values())}


def many_piece_rows(exact: bool) -> list[list[str]]:
    from schemas.trajectories import TrajectoryRequest

    budget = Budget(max_samples=1_000_000, time_s=BUDGET_S)
    rows = []
    layouts = [("grouped", solve_service)] + ([("exact", solve_exact)] if exact else [])
    for case, base in many_piece_requests().items():
        for layout, solve in layouts:
            # Jerk-limited time is the CasADi formulation only on a path with corners (the task-space
            # path's); on the others the service solves it with core.jerk (bench_jerk.py).
            for objective in ("jerk", "energy", "time") if "cartesian" in base else ("jerk", "energy"):
                body = dict(base, objective=objective)
                if objective == "time":
                    body["limits"] = dict(base["limits"], jerk=MANY_JERK_LIMIT)
                req = TrajectoryRequest.model_validate(body)
                t0 = time.perf_counter()
                try:
                    d = solve(req, budget)
                    wall = time.perf_counter() - t0
                    over = wall > BUDGET_S
                    rows.append([case, layout, objective, str(d["pieces"]), str(d["stages"]), str(d["solves"]),
                                 str(d["nlp_iterations"]), f"{wall:.2f}", "504 (over budget)" if over else "200",
                                 f"{d['duration']:.4f}", f"{d['feasible']} ({d['max_ratio']:.4f})"])
                except Exception as err:  # noqa: BLE001 - reported in the table
                    wall = time.perf_counter() - t0
                    status = getattr(err, "details", {}).get("status", type(err).__name__)
                    answer = "504" if isinstance(err, OutOfTime) or wall > BUDGET_S else "422"  # as the service
                    rows.append([case, layout, objective, "", "", "", "", f"{wall:.2f}", f"{answer} ({status})",
                                 "", ""])
    return rows


def median_time(fn, reps: int):
    times, out = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--stages", type=int, default=optimal.DEFAULT_STAGES)
    ap.add_argument("--no-many", dest="many", action="store_false", help="skip the many-piece table")
    ap.add_argument("--exact", action="store_true", help="many-piece table: also one segment per piece")
    args = ap.parse_args(argv)
    robot, limits, _ = problem()
    path = JointPath(WAYPOINTS)
    topp.time_optimal(path, limits, robot)  # warm-up
    t_topp, base = median_time(lambda: topp.time_optimal(path, limits, robot), max(args.reps, 5))

    cases = [
        ("jerk", limits, {}),
        ("energy", limits, {}),
        ("time (jerk 200 rad/s^3)", replace(limits, jerk=np.full(7, JERK_LIMIT)), {}),
    ]
    rows = []
    for name, lim, kw in cases:
        objective = name.split()[0]

        def solve(lim=lim, objective=objective, kw=kw):
            return optimal.optimise(path, lim, robot, objective, stages=args.stages, **kw)

        t0 = time.perf_counter()
        res = solve()
        first = time.perf_counter() - t0
        med, res = median_time(solve, args.reps)
        check = verify.check(res.trajectory, lim, robot)
        value = res.value.get("squared_jerk") if objective == "jerk" else res.value.get("energy")
        cmp = res.comparison.get("energy")
        rows.append(
            [name, f"{first * 1e3:.0f}", f"{first / t_topp:.0f}", f"{med * 1e3:.0f}", f"**{med / t_topp:.1f}**",
             f"{res.nlp_seconds / len(res.rounds) * 1e3:.0f}", str(res.nlp_iterations), str(len(res.rounds)),
             f"{res.trajectory.duration:.4f}", f"{value:.5g}" if objective != "time" else "-",
             f"{cmp:.5g}" if objective == "energy" else "-",
             f"{check.feasible} ({max(check.max_ratio.values()):.4f})"]
        )

    print(f"Measured {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')} on "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{args.stages} stages, median of {args.reps} repeated calls.\n")
    print(f"TOPP-RA solve of the same request (core.topp.time_optimal, median): {t_topp * 1e3:.1f} ms, "
          f"minimum time {base.trajectory.duration:.4f} s.\n")
    head = ["objective", "first call ms", "x TOPP-RA", "repeated ms (median)", "x TOPP-RA",
            "IPOPT ms (last call, per solve)", "IPOPT iterations", "solves", "duration s", "objective value",
            "TOPP-RA stretched", "check feasible (max ratio)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    if args.many:
        from service.jobs import warm_up

        warm_up()
        for body in many_piece_requests().values():  # warm-up: the IK, the solver builds
            from schemas.trajectories import TrajectoryRequest
            from service.jobs import solve_trajectory

            solve_trajectory(TrajectoryRequest.model_validate(dict(body, objective="jerk")),
                             Budget(max_samples=1_000_000, time_s=BUDGET_S), want_ros=False)
        many = many_piece_rows(args.exact)
        print(f"\nMany-piece paths, service.jobs.solve_trajectory in process, budget {BUDGET_S:g} s "
              f"(wall time over it: the service answers 504); jerk-limited time with {MANY_JERK_LIMIT:g} rad/s^3.\n")
        head = ["case", "layout", "objective", "pieces", "stages", "solves", "IPOPT iterations", "wall s", "answer",
                "duration s", "check feasible (max ratio)"]
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in many:
            print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
