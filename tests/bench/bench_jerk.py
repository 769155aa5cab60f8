"""Benchmark: the jerk-limited minimum time (core.jerk) on planner paths, against TOPP-RA.

Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_jerk.py [--waypoints 20 60 200] [--jerk 5 20 50 200 500]
                                                            [--interpolation blended] [--reps 1] [--unbounded]
                                                            [--in-process]

Seeded planner-like Panda polylines (tests/planner_paths.py, seed 0) through ``interpolation``
(default ``blended``, path tolerance 0.01 rad; ``cubic`` for the not-a-knot spline through the
waypoints; ``linear``: straight segments that stop at every corner, solved exactly by one S-curve
per run, core.jerk.straight, its LPs "-"), the model's velocity limits and 3 rad/s^2 on every
joint, from rest to rest. For each path, the body without ``limits.jerk`` (TOPP-RA) and with each
jerk limit (rad/s^3, every joint) is POSTed to /v1/trajectories of a ``topp-service serve`` child
process with one worker (tests/bench/served.py; ``Accept-Encoding: identity``, the answer's JSON decoded by httpx), the
round trip the issue's target is about; the worker's own time of each (its ``Server-Timing``
``worker`` entry: convert, solve, dense check, samples, JSON) gives the ratio without the HTTP
hop, whose fixed ~6-10 ms is a fifth of TOPP-RA's time on 20 waypoints. ``--in-process``: each
body through ``service.jobs.solve_trajectory`` in this process instead (after
``service.jobs.warm_up``, as a worker). Within the service's budget (``Settings().budget()``: its
defaults, or the TOPP_* settings where set; ``--unbounded``: none in process, an hour over HTTP).
Times are medians of ``--reps`` calls, after one
warm-up call per path, the two bodies of a row timed in turn (each ratio is of times taken side
by side); a request refused (predicted over the budget) or failed is a row with its error.
Columns: waypoints, path pieces, jerk limit, TOPP-RA ms, jerk-limited ms, their ratio (issue
target <= 10, goal 3; over HTTP, then in the worker), TOPP-RA's duration and the jerk-limited
duration (s), solver.estimated_excess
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
import re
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
UNBOUNDED_S = 3600  # --unbounded over HTTP: the served child's TOPP_SOLVE_TIMEOUT_S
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


class Refused(Exception):
    """A request answered other than 200 (its problem+json's ``details`` as an exception's)."""

    def __init__(self, status: int, problem: dict):
        super().__init__(f"{status} {problem.get('title', '')}: {problem.get('detail', '')}")
        self.details = problem.get("details") or {}
        self.label = f"{status} {str(problem.get('type', '')).rsplit('/', 1)[-1]}"  # e.g. 422 budget-exceeded


def worker_ms(server_timing: str) -> float:
    """The ``worker`` entry's duration (ms) of a Server-Timing header; NaN without one."""
    found = re.search(r"(?:^|,)\s*worker;(?:[^,]*;)?\s*dur=([0-9.eE+-]+)", server_timing)
    return float(found.group(1)) if found else float("nan")


class InProcess:
    """A body through ``service.jobs.solve_trajectory`` within ``budget``, as a worker runs it."""

    name = "service.jobs.solve_trajectory in process"
    in_worker = False

    def __init__(self, budget: Budget):
        from service.jobs import warm_up

        self.budget = budget
        warm_up()  # what a worker does before its first request (it includes one small jerk-limited solve)

    def __call__(self, req_body: dict) -> tuple[float, float, dict]:
        """Wall ms, the worker's ms (the same here) and the answer."""
        from schemas.trajectories import TrajectoryRequest
        from service.jobs import solve_trajectory

        t0 = time.perf_counter()
        req = TrajectoryRequest.model_validate(req_body)
        answer = json.loads(solve_trajectory(req, self.budget, want_ros=False).body)
        ms = (time.perf_counter() - t0) * 1e3
        return ms, ms, answer

    def close(self) -> None:
        pass


class OverHttp:
    """A body POSTed to /v1/trajectories of a served child process with one worker (which warms up
    as in production), timed with the JSON decode."""

    name = "HTTP POST /v1/trajectories to `topp-service serve --workers 1` (loopback, httpx)"
    in_worker = True  # the answers' Server-Timing gives the worker's own time

    def __init__(self, unbounded: bool):
        import httpx

        from tests.bench.served import ServedProcess

        self.served = ServedProcess(1, "bench-jerk-", env={"TOPP_SOLVE_TIMEOUT_S": str(UNBOUNDED_S)} if unbounded
                                    else None)
        try:  # (a server that never gets ready is stopped here: the caller has no object to close)
            self.client = httpx.Client(base_url=self.served.url, timeout=2 * UNBOUNDED_S)
            deadline = time.monotonic() + 180.0
            while True:
                try:
                    if self.client.get("/readyz").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if self.served.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the server did not become ready:\n{self.served.tail()}")
                time.sleep(0.2)
        except BaseException:
            self.served.stop()
            raise

    def __call__(self, req_body: dict) -> tuple[float, float, dict]:
        t0 = time.perf_counter()
        r = self.client.post("/v1/trajectories", json=req_body, headers={"Accept-Encoding": "identity"})
        json_body = r.headers.get("content-type", "").split(";")[0].endswith("json")
        answer = r.json() if json_body else {"detail": r.text[:200]}
        ms = (time.perf_counter() - t0) * 1e3
        if r.status_code != 200:
            raise Refused(r.status_code, answer)
        return ms, worker_ms(r.headers.get("server-timing", "")), answer

    def close(self) -> None:
        self.client.close()
        self.served.stop()


def interleaved(call, waypoints, interpolation: str, jerk: float, reps: int) -> tuple[list, dict, list, dict]:
    """(wall ms, worker ms) of each of ``reps`` calls and the last answer, of the body without and
    with ``jerk``, timed in turn: the machine's speed drifts over a run (TOPP-RA's time on one path
    moved 1.5x between rows measured minutes apart), and each ratio is of times taken side by side."""
    base, jerked = [], []
    for _ in range(reps):
        *ms, base_answer = call(body(waypoints, interpolation, None))
        base.append(ms)
        *ms, answer = call(body(waypoints, interpolation, jerk))
        jerked.append(ms)
    return base, base_answer, jerked, answer


def median(times: list, k: int) -> float:
    return statistics.median(t[k] for t in times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--waypoints", type=int, nargs="+", default=[20, 60, 200])
    ap.add_argument("--jerk", type=float, nargs="+", default=[5.0, 20.0, 50.0, 200.0, 500.0])
    ap.add_argument("--interpolation", default="blended")
    ap.add_argument("--reps", type=int, default=1)
    ap.add_argument("--unbounded", action="store_true", help="no time budget (default: the service's default)")
    ap.add_argument("--in-process", action="store_true", help="solve_trajectory in this process, not over HTTP")
    args = ap.parse_args(argv)
    budget = dataclasses.replace(SERVICE_BUDGET, time_s=None) if args.unbounded else SERVICE_BUDGET
    call = InProcess(budget) if args.in_process else OverHttp(args.unbounded)
    try:
        return table(call, args, budget)
    finally:
        call.close()


def table(call, args, budget: Budget) -> int:
    panda = robots.load_builtin("panda")
    over_http = call.in_worker
    if budget.time_s is not None:
        budget_text = f"the service budget of {budget.time_s:g} s"
    else:
        budget_text = f"a budget of {UNBOUNDED_S} s (TOPP_SOLVE_TIMEOUT_S)" if over_http else "no time budget"
    print(f"Measured {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')} on "
          f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{args.interpolation} Panda planner paths (seed 0), model velocity limits, {ACCELERATION:g} rad/s^2; "
          f"{call.name}, median of {args.reps}, {budget_text}.\n")
    head = ["waypoints", "pieces", "jerk rad/s^3", "TOPP-RA ms", "jerk-limited ms", "x TOPP-RA",
            *(["x in the worker"] if over_http else []), "TOPP-RA s",
            "duration s", "estimated excess", "converged", "stages", "LPs", "check feasible (max jerk ratio)"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    ratios, worker_ratios = [], []
    for k in args.waypoints:
        waypoints = polyline(k, panda.position_lower, panda.position_upper, seed=0)
        pieces = service_path(body(waypoints, args.interpolation, None)).breaks.size - 1
        call(body(waypoints, args.interpolation, None))  # warm-up: imports, robot, toppra
        for jerk in args.jerk:
            try:
                base_t, base, jerk_t, ans = interleaved(call, waypoints, args.interpolation, jerk, args.reps)
            except Exception as exc:  # a refused or failed request is a row too
                predicted = getattr(exc, "details", {}).get("predicted_s")
                said = f"predicted {predicted:.1f} s" if predicted is not None else str(exc)[:160]
                print(f"| {k} | {pieces} | {jerk:g} | - | - | - | - | {getattr(exc, 'label', type(exc).__name__)}: "
                      f"{said} |")
                continue
            s = ans["solver"]
            base_ms, ms = median(base_t, 0), median(jerk_t, 0)
            ratios.append(ms / base_ms)
            worker_ratios.append(median(jerk_t, 1) / median(base_t, 1))
            in_worker = f"{worker_ratios[-1]:.1f} | " if over_http else ""
            over = f" (over the service's {BUDGET_S:g} s)" if ms > 1e3 * BUDGET_S else ""
            print(f"| {k} | {pieces} | {jerk:g} | {base_ms:.0f} | {ms:.0f}{over} | "
                  f"**{ratios[-1]:.1f}** | {in_worker}{base['duration']:.4f} | {ans['duration']:.4f} | "
                  f"{_estimate(s['estimated_excess'])} | {s['converged']} | {s['gridpoints'] - 1} | "
                  f"{s.get('nlp_iterations', '-')} | "
                  f"{ans['check']['feasible']} ({ans['check']['max_ratio']['jerk']:.4f}) |", flush=True)
    if ratios:
        worker = (f"; in the worker: median {statistics.median(worker_ratios):.1f}, largest "
                  f"{max(worker_ratios):.1f}") if over_http else ""
        print(f"\nRatio to TOPP-RA: median {statistics.median(ratios):.1f}, largest {max(ratios):.1f}{worker}.")
    return 0


def _estimate(value: float | None) -> str:
    """solver.estimated_excess, null where none was made (an inline corner of a linear path)."""
    return "-" if value is None else f"{value:.2g}"


if __name__ == "__main__":
    raise SystemExit(main())
