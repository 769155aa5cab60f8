"""Benchmark: what a CasADi objective costs per stage and IPOPT iteration, the measurements behind
``core.optimal.cost`` (the prediction that refuses a request that cannot finish in its budget).

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_optimal_cost.py [--stages 30 120]

For each structure (joints n, limited quantities L, dynamics, collocation points K, stages N):
the CPU seconds of building its NLP (``build.nlp``, a fresh cache) and the IPOPT CPU seconds per
iteration of a repeated solve (the solver cached, as in a long-lived worker), the least of 3
calls; then the per-stage, per-point cost against the model c0 + c1 n (L + 2 dynamics) that
``core.optimal.cost`` uses. CPU time (time.process_time), so that a loaded machine inflates it
less than wall time. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

from core import optimal, robots, topp  # noqa: E402
from core.limits import Limits  # noqa: E402
from core.optimal import build, cost, rounds  # noqa: E402
from core.paths import JointPath  # noqa: E402

P0 = np.array([0, 0, 0, -1.5, 0, 1.5, 0.0])
P1 = np.array([0.5, 0.3, 0, -1.2, 0, 1.6, 0.4])


def cases():
    panda = robots.load_builtin("panda")
    line = JointPath(np.array([[0.0], [1.0]]))
    two = JointPath(np.array([P0, P1]))
    many = JointPath(np.vstack([P0 + (P1 - P0) * u + 0.02 * np.sin(7 * u) for u in np.linspace(0, 1, 40)]))
    yield "1 joint, velocity", line, Limits.create(1, velocity=1.0), None, "jerk"
    yield "1 joint, vel+acc", line, Limits.create(1, velocity=1.0, acceleration=3.0), None, "jerk"
    yield "panda, vel+acc", two, Limits.create(7, velocity=2.0, acceleration=5.0), None, "jerk"
    torque = Limits.create(7, velocity=2.0, acceleration=5.0, torque=panda.effort_limit)
    yield "panda, torque", two, torque, panda, "jerk"
    yield "panda, energy", two, torque, panda, "energy"
    yield "panda 40 wp, torque", many, torque, panda, "jerk"  # grouped segments, K = 5


def res_topp(path, limits, robot):
    return topp.time_optimal(path, limits, robot if limits.torque is not None else None).trajectory


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stages", type=int, nargs="+", default=[30, 120])
    args = ap.parse_args()
    print(f"Measured {time.strftime('%Y-%m-%dT%H:%M:%S%z')} on {platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}; CPU seconds, least of 3 calls.\n")
    print("| case | N | K | n (L + 2 dyn) | build s | IPOPT it | ms/it | us/(stage point) | model us |")
    print("|---|---|---|---|---|---|---|---|---|")
    for N in args.stages:
        for label, path, limits, robot, objective in cases():
            build.clear_cache()
            c = time.process_time()
            first = optimal.optimise(path, limits, robot, objective, stages=N, estimate=False)
            cold = time.process_time() - c - first.nlp_cpu_seconds
            per_it, K, stages = [], None, first.grid_size - 1
            for _ in range(3):
                res = optimal.optimise(path, limits, robot, objective, stages=N, estimate=False)
                per_it.append(res.nlp_cpu_seconds / res.nlp_iterations)
            problem = rounds.Problem.create(path, limits, robot, objective, None if objective == "time" else
                                            res.trajectory.duration, res_topp(path, limits, robot), np.ones(path.dof),
                                            0.0, 0.0, N, None)
            structure = problem.structure(problem.layout(problem.grouped()))
            K = structure.points
            unit = structure.joints * (structure.limited + 2 * structure.dynamics)
            per_point = min(per_it) / (stages * K) * 1e6
            print(f"| {label} | {stages} | {K} | {unit} | {cold:.3f} | {res.nlp_iterations} | {1e3 * min(per_it):.2f} "
                  f"| {per_point:.1f} | {cost.point_seconds(structure) * 1e6:.1f} |", flush=True)


if __name__ == "__main__":
    main()
