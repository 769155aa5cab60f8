"""Benchmark: the CasADi objectives (core.optimal) against the TOPP-RA solve of the same request.

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_objectives.py [--reps R] [--stages N]

Standard case of bench_topp.py (Panda, 6 waypoints, model velocity limits, datasheet accelerations,
0.42 x the model's torque limits). For each objective: the first call in a fresh process
(includes building CasADi's NLP and its derivatives, once per problem structure and process) and
the median of R repeated calls (the solver object reused, as in a long-lived worker), each as a
ratio to the median ``core.topp.time_optimal`` solve of the same request (target <= 20x). Jerk
and energy at the default time_factor 1.5; jerk-limited time with jerk 200 rad/s^3 per joint.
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
from core.paths import JointPath  # noqa: E402

JERK_LIMIT = 200.0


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

        def solve():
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
