"""Random planner-like requests against the service, each 200 answer re-checked on its own samples.

Run from the repository root (starts ``topp-service serve`` with the default two workers on a free
loopback port, or uses ``--url``):

    PYTHONPATH=. .venv/bin/python tests/bench/random_requests.py --count 120 --seed 1

Each request: a built-in robot (panda, ur5, ur10, kinova, xarm7, z1), 2-60 waypoints of a random
walk inside 60% of its joint ranges (steps of 0.02, 0.1 or 0.3 rad, one waypoint in ten repeated,
as planners send), an interpolation (cubic, natural, quintic, linear, blended), and at random an
acceleration limit, the model's torque limits, a jerk limit (5-500 rad/s^3), objective jerk or
energy, a velocity scaling factor, a sample period of 2, 10 or 50 ms. Independently of the
service's dense check, every 200 answer's samples are read against its ``limits_applied``: times
strictly increasing, |velocity|, |acceleration|, |jerk|, |torque| at most 1.001 x the limit (the
check's tolerance), positions within the position limits, at rest and on the first and last
waypoint at the ends. (Positions against velocities and accelerations are not compared: between
samples 50 ms apart a time-optimal answer's acceleration steps.) Prints every 5xx, every 4xx that
took over 3 s, every answer that breaks a rule, and a summary; the exit status is 1 if any 200
answer broke a rule or any answer was a 500. The service's 504s (a solve out of its time budget)
are counted, not failures: the README's "Not yet" says where they remain.
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import httpx
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

from tests.bench.served import ServedProcess  # noqa: E402

ROBOTS = ("panda", "ur5", "ur10", "kinova", "xarm7", "z1")
TOLERANCE = 1e-3  # core.verify's
SAMPLED = (("velocity", "velocities"), ("acceleration", "accelerations"), ("jerk", "jerks"), ("torque", "torques"))


def walk(info: dict, count: int, rng: np.random.Generator) -> np.ndarray:
    """A random walk of ``count`` waypoints inside 60% of the robot's joint ranges, with repeats."""
    lo, hi = np.array(info["position_lower"], float), np.array(info["position_upper"], float)
    lo, hi = np.where(np.isfinite(lo), lo, -3.0), np.where(np.isfinite(hi), hi, 3.0)
    middle, half = (lo + hi) / 2, (hi - lo) / 2 * 0.6
    points = [middle + rng.uniform(-0.3, 0.3, middle.size) * half]
    step = rng.choice([0.02, 0.1, 0.3])
    while len(points) < count:
        points.append(np.clip(points[-1] + rng.normal(size=middle.size) * step, middle - half, middle + half))
        if rng.random() < 0.1:
            points.append(points[-1].copy())
    return np.array(points)


def request(robots: dict, rng: np.random.Generator) -> dict:
    name = str(rng.choice(list(robots)))
    waypoints = walk(robots[name], int(rng.choice([2, 3, 5, 10, 25, 60])), rng)
    body = {"robot": name, "waypoints": waypoints.round(6).tolist(),
            "sample_period": float(rng.choice([0.002, 0.01, 0.05])),
            "interpolation": str(rng.choice(["cubic", "blended", "linear", "quintic", "natural"]))}
    limits = {}
    if rng.random() < 0.5:
        limits["acceleration"] = float(rng.uniform(0.5, 20))
    if rng.random() < 0.3:
        limits["torque"] = "model"
    if rng.random() < 0.25:
        limits["jerk"] = float(rng.choice([5, 20, 100, 500]))
    if limits:
        body["limits"] = limits
    if rng.random() < 0.15:
        body["objective"] = str(rng.choice(["jerk", "energy"]))
    if rng.random() < 0.2:
        body["max_velocity_scaling_factor"] = float(rng.uniform(0.1, 1))
    return body


def broken_rules(body: dict, answer: dict) -> list[str]:
    """What of the answer's samples breaks the rules of the module docstring."""
    s, applied = answer["samples"], answer["limits_applied"]
    t, q, qd = np.array(s["time"]), np.array(s["positions"]), np.array(s["velocities"])
    out = []
    if not answer["check"]["feasible"]:
        out.append("check.feasible is false in a 200")
    if not np.all(np.diff(t) > 0):
        out.append("times do not increase strictly")
    for quantity, key in SAMPLED:
        if quantity in applied and s.get(key) is not None:
            limit = np.array([np.inf if v is None else v for v in applied[quantity]["value"]])
            ratio = float((np.abs(np.array(s[key])) / limit).max())
            if ratio > 1 + TOLERANCE:
                out.append(f"{quantity} at {ratio:.5f} x its limit in the samples")
    if "position" in applied:
        lower = np.array([-np.inf if v is None else v for v in applied["position"]["lower"]])
        upper = np.array([np.inf if v is None else v for v in applied["position"]["upper"]])
        if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
            out.append("positions outside the position limits")
    if max(np.abs(qd[0]).max(), np.abs(qd[-1]).max()) > 1e-6:
        out.append("not at rest at the ends")
    waypoints = np.array(body["waypoints"])
    if max(np.abs(q[0] - waypoints[0]).max(), np.abs(q[-1] - waypoints[-1]).max()) > 1e-6:
        out.append("does not start and end on the first and last waypoints")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=120)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--url", help="a running service (default: start one)")
    ap.add_argument("--save", metavar="DIR", help="write the body of every request printed to DIR/<seed>-<i>.json")
    args = ap.parse_args(argv)
    if args.save:
        os.makedirs(args.save, exist_ok=True)
    server = None if args.url else ServedProcess(2, "random-requests-")
    url = args.url or server.url
    try:
        with httpx.Client(timeout=120) as client:
            if server is not None:
                server.wait_ready(client)
            robots = {r: client.get(f"{url}/v1/robots/{r}").json() for r in ROBOTS}
            rng = np.random.default_rng(args.seed)
            counts = {"200": 0, "4xx": 0, "504": 0, "5xx other": 0, "broken": 0}
            largest: list[tuple[float, str]] = []
            for i in range(args.count):
                body = request(robots, rng)
                started = time.perf_counter()
                response = client.post(f"{url}/v1/trajectories", json=body)
                seconds = time.perf_counter() - started
                tag = (f"#{i} {body['robot']} {len(body['waypoints'])} waypoints {body['interpolation']} "
                       f"{body.get('objective', 'time')} limits={body.get('limits', {})}")
                shown = True  # printed below, so saved with --save
                if response.status_code == 200:
                    counts["200"] += 1
                    answer = response.json()
                    problems = broken_rules(body, answer)
                    shown = bool(problems)
                    if problems:
                        counts["broken"] += 1
                        print("BROKEN", tag, problems)
                    ratios = [v for k, v in answer["check"]["max_ratio"].items() if "jump" not in k]
                    largest.append((max(ratios), tag))
                elif response.status_code == 504:
                    counts["504"] += 1
                    print(f"504 {tag} {seconds:.1f} s")
                elif response.status_code >= 500:
                    counts["5xx other"] += 1
                    print(f"{response.status_code} {tag} {seconds:.1f} s {response.text[:300]}")
                else:
                    counts["4xx"] += 1
                    shown = seconds > 3
                    if shown:
                        print(f"{response.status_code} after {seconds:.1f} s: {tag} {response.json().get('type')}")
                if args.save and shown:
                    with open(os.path.join(args.save, f"{args.seed}-{i}.json"), "w") as f:
                        json.dump(body, f)
            print(f"\n{args.count} requests (seed {args.seed}): {counts}")
            largest.sort(reverse=True)
            print("largest check.max_ratio of the 200s:", [round(r, 5) for r, _ in largest[:5]])
    finally:
        if server is not None:
            server.stop()
    return 1 if counts["broken"] or counts["5xx other"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
