"""Benchmark: the jerk-limited minimum time (core.jerk) on planner paths, against TOPP-RA.

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_jerk.py [--waypoints 20 60 200] [--jerk 5 20 50 200 500]
                                                            [--interpolation blended] [--reps 1] [--unbounded]

Seeded planner-like Panda polylines (tests/planner_paths.py, seed 0) through ``interpolation``
(default ``blended``, path tolerance 0.01 rad; ``cubic`` for the not-a-knot spline through the
waypoints), the model's velocity limits and 3 rad/s^2 on every joint, from rest to rest. For each
path, the body without ``limits.jerk`` (TOPP-RA) and with each jerk limit (rad/s^3, every joint)
goes through ``service.jobs.solve_trajectory`` in process: what a worker does for POST
/v1/trajectories (convert, solve, dense check, samples, JSON), without the HTTP hop (a few ms,
small against these solves), within the service's budget (``Settings().budget()``: its defaults,
or the TOPP_* settings where set; ``--unbounded``: no time budget),
after ``service.jobs.warm_up`` as a worker. Times are medians of ``--reps`` calls, after one
warm-up call per path, the two bodies of a row timed in turn (each ratio is of times taken side
by side); a request refused (predicted over the budget) or failed is a row with its error.
Columns: waypoints, path pieces, jerk limit, TOPP-RA ms, jerk-limited ms, their ratio (issue
target <= 10, goal 3), TOPP-RA's duration and the jerk-limited duration (s), solver.estimated_excess
and converged, fine-grid stages, LPs, and the dense check (feasible, largest jerk ratio). The
service gives this solver ``core.pipeline.JERK_BUDGET_SHARE`` x its budget (8 s of 10): a request
predicted over it after its pilot is refused, a refinement predicted over it is left out, and a
solve past it answers from its coarser grid or is a 504; an unbounded time over 8 s is marked.
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import statistics
import sys
import time

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

from core import robots  # noqa: E402
from core.budget import Budget  # noqa: E402
from core.pipeline import JERK_BUDGET_SHARE  # noqa: E402
from service.settings import Settings  # noqa: E402
from tests.planner_paths import polyline  # noqa: E402

ACCELERATION = 3.0  # rad/s^2, every joint
SERVICE_BUDGET = Settings().budget()  # what a worker gives a request (the defaults, or TOPP_* where set)
BUDGET_S = JERK_BUDGET_SHARE * SERVICE_BUDGET.time_s  # of which this solver's


def body(waypoints, interpolation: str, jerk: float | None) -> dict:
    limits = {"acceleration": ACCELERATION, **({"jerk": jerk} if jerk is not None else {})}
    return {"robot": "panda", "waypoints": waypoints.round(6).tolist(), "interpolation": interpolation,
            "limits": limits, "sample_period": 0.01}


def service_path(req_body: dict):
    """The JointPath the service builds for a body (its blends: not every waypoint of a polyline)."""
    from schemas.convert import trajectory_problem
    from schemas.trajectories import TrajectoryRequest

    return trajectory_problem(TrajectoryRequest.model_validate(req_body)).path


def timed(req_body: dict, reps: int, budget: Budget = SERVICE_BUDGET) -> tuple[float, dict]:
    """Median wall time (ms) of ``reps`` solve_trajectory calls within ``budget`` and the last answer."""
    from schemas.trajectories import TrajectoryRequest
    from service.jobs import solve_trajectory

    times, answer = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        req = TrajectoryRequest.model_validate(req_body)
        answer = json.loads(solve_trajectory(req, budget, want_ros=False).body)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), answer


def interleaved(waypoints, interpolation: str, jerk: float, reps: int, budget: Budget
                ) -> tuple[float, dict, float, dict]:
    """Median ms and last answer of the body without and with ``jerk``, timed in turn ``reps``
    times: the machine's speed drifts over a run (TOPP-RA's time on one path moved 1.5x between
    rows measured minutes apart), and each ratio is of times taken side by side."""
    base, jerked = [], []
    for _ in range(reps):
        ms, base_answer = timed(body(waypoints, interpolation, None), 1, budget)
        base.append(ms)
        ms, answer = timed(body(waypoints, interpolation, jerk), 1, budget)
        jerked.append(ms)
    return statistics.median(base), base_answer, statistics.median(jerked), answer


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--waypoints", type=int, nargs="+", default=[20, 60, 200])
    ap.add_argument("--jerk", type=float, nargs="+", default=[5.0, 20.0, 50.0, 200.0, 500.0])
    ap.add_argument("--interpolation", default="blended")
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--unbounded", action="store_true", help="no time budget (default: the service's default)")
    args = ap.parse_args(argv)
    budget = dataclasses.replace(SERVICE_BUDGET, time_s=None) if args.unbounded else SERVICE_BUDGET
    from service.jobs import warm_up

    warm_up()  # what a worker does before its first request (it includes one small jerk-limited solve)
    panda = robots.load_builtin("panda")
    print(f"Measured {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')} on "
          f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{args.interpolation} Panda planner paths (seed 0), model velocity limits, {ACCELERATION:g} rad/s^2; "
          f"service.jobs.solve_trajectory in process, median of {args.reps}, "
          f"{'no time budget' if budget.time_s is None else f'the service budget of {budget.time_s:g} s'}.\n")
    head = ["waypoints", "pieces", "jerk rad/s^3", "TOPP-RA ms", "jerk-limited ms", "x TOPP-RA", "TOPP-RA s",
            "duration s", "estimated excess", "converged", "stages", "LPs", "check feasible (max jerk ratio)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    ratios = []
    for k in args.waypoints:
        waypoints = polyline(k, panda.position_lower, panda.position_upper, seed=0)
        pieces = service_path(body(waypoints, args.interpolation, None)).breaks.size - 1
        timed(body(waypoints, args.interpolation, None), 1)  # warm-up: imports, robot, toppra
        for jerk in args.jerk:
            try:
                base_ms, base, ms, ans = interleaved(waypoints, args.interpolation, jerk, args.reps, budget)
            except Exception as exc:  # a refused or failed request is a row too
                predicted = getattr(exc, "details", {}).get("predicted_s")
                said = f"predicted {predicted:.1f} s" if predicted is not None else str(exc)[:160]
                print(f"| {k} | {pieces} | {jerk:g} | - | - | - | - | {type(exc).__name__}: {said} |")
                continue
            s = ans["solver"]
            ratio = ms / base_ms
            ratios.append(ratio)
            over = f" (over the service's {BUDGET_S:g} s)" if ms > 1e3 * BUDGET_S else ""
            print(f"| {k} | {pieces} | {jerk:g} | {base_ms:.0f} | {ms:.0f}{over} | "
                  f"**{ratio:.1f}** | {base['duration']:.4f} | {ans['duration']:.4f} | {s['estimated_excess']:.2g} | "
                  f"{s['converged']} | {s['gridpoints'] - 1} | {s['nlp_iterations']} | "
                  f"{ans['check']['feasible']} ({ans['check']['max_ratio']['jerk']:.4f}) |", flush=True)
    if ratios:
        print(f"\nRatio to TOPP-RA: median {statistics.median(ratios):.1f}, largest {max(ratios):.1f}.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
