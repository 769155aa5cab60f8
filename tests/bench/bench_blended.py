"""Blended against linear, cubic and TOTG's circular blends on planner-like Panda paths.

For each seed, a 60-waypoint polyline (tests/planner_paths.py) inside the Panda's position limits,
timed by ``core.topp.time_optimal`` at 2 rad/s and 5 rad/s^2 (every joint) along:

- ``linear``: the polyline, stopping at every corner;
- ``cubic``: the not-a-knot spline through the waypoints;
- ``blended``: the polyline with C2 quartic blends within ``--tolerance`` of it (core.paths);
- ``totg-arcs``: TOTG's geometry (Kunz & Stilman 2012, MoveIt's default time parameterisation):
  the polyline with circular arcs, the arc's distance from the waypoint at most the tolerance (TOTG's
  max_deviation) and each arc within half of each adjacent segment, timed by the same TOPP-RA (so
  only the geometry differs; TOTG's own integrator is not here);
- ``arcs-polyline``: the same arcs, as long as a distance from the polyline (blended's measure, less
  strict at sharp turns) of at most the tolerance allows.

TOPP-RA steps q'' at the arcs' ends only to its grid's accuracy: their dense check fails by a
little (acceleration up to ~0.1-0.5% over), so their durations are, if anything, optimistic.

Columns: duration (s), dense-check verdict, largest distance of the path from the polyline (rad,
``polyline_deviation`` of 20001 path samples plus its breaks), largest distance of the path from
an interior waypoint (rad), solve time (s). Run from the repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_blended.py [--seeds 5] [--tolerance 0.01]

About 20 s per seed on 2 cores. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from core import robots, verify
from core.limits import Limits
from core.paths import BLEND_TURN, JointPath, polyline_deviation
from core.topp import time_optimal
from tests.planner_paths import polyline


class CircularBlendPath:
    """TOTG's path: lines and circular arcs, parameterised by arc length; the duck type of a
    JointPath that core.topp and core.verify use. At each corner turning by theta, the arc is
    tangent to both segments at distance d = min(half of each segment, delta sin(theta/2) /
    (1 - cos(theta/2))) from the waypoint (TOTG's rule: the arc passes within delta of it; with
    ``measure="polyline"``, delta tan(theta/2) / (1 - cos(theta/2)): within delta of the polyline),
    of radius d / tan(theta/2). q'' steps at the arc's ends; each end is a pair of breaks 2e-5
    apart so that a stage holds each side's value at its own end."""

    END = 1e-5

    def __init__(self, waypoints: np.ndarray, delta: float, measure: str = "waypoint") -> None:
        self.waypoints = W = np.asarray(waypoints, float)
        K, self.dof = W.shape
        lengths = np.linalg.norm(np.diff(W, axis=0), axis=1)
        u = np.diff(W, axis=0) / lengths[:, None]
        turn = np.zeros(K)
        turn[1:-1] = 2 * np.arctan2(np.linalg.norm(u[1:] - u[:-1], axis=1), np.linalg.norm(u[1:] + u[:-1], axis=1))
        d = np.zeros(K)
        for k in range(1, K - 1):
            if turn[k] > BLEND_TURN:
                half = turn[k] / 2
                reach = (np.sin(half) if measure == "waypoint" else np.tan(half)) / (1 - np.cos(half))
                d[k] = min(lengths[k - 1] / 2, lengths[k] / 2, delta * reach)
        self.pieces, waypoint_s, s = [], [0.0], 0.0
        for k in range(K - 1):
            line = lengths[k] - d[k] - d[k + 1]
            if line > 1e-12:
                self.pieces.append((s, line, "line", (W[k] + d[k] * u[k], u[k])))
                s += line
            if k + 1 < K - 1 and d[k + 1] > 0:
                radius = d[k + 1] / np.tan(turn[k + 1] / 2)
                y = u[k + 1] - u[k] * (u[k] @ u[k + 1])
                arc = turn[k + 1] * radius
                self.pieces.append((s, arc, "arc", (W[k + 1] - d[k + 1] * u[k], u[k], y / np.linalg.norm(y), radius)))
                waypoint_s.append(s + arc / 2)
                s += arc
            elif k + 1 < K - 1:
                waypoint_s.append(s)
        waypoint_s.append(s)
        self.starts = np.array([p[0] for p in self.pieces])
        inner = self.starts[1:]
        self.breaks = np.unique(np.concatenate(([0.0, s], inner - self.END, inner + self.END)))
        self.knots = self.breaks
        self.waypoint_s = np.array(waypoint_s)
        self.interval, self.length = (0.0, float(s)), float(s)
        self.corners = np.zeros(0, int)

    def runs(self) -> list[CircularBlendPath]:
        return [self]

    def __call__(self, s, order: int = 0) -> np.ndarray:
        scalar = np.ndim(s) == 0
        s = np.clip(np.atleast_1d(np.asarray(s, float)), *self.interval)
        piece = np.clip(np.searchsorted(self.starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        out = np.zeros((s.size, self.dof))
        for p in np.unique(piece):
            start, _, kind, data = self.pieces[p]
            at = piece == p
            ell = (s[at] - start)[:, None]
            if kind == "line":
                a, u = data
                out[at] = (a + ell * u) if order == 0 else (u + 0 * ell) if order == 1 else 0.0
            else:
                a, x, y, r = data
                c, sn = np.cos(ell / r), np.sin(ell / r)
                out[at] = [a + r * sn * x + r * (1 - c) * y, c * x + sn * y, (c * y - sn * x) / r,
                           -(c * x + sn * y) / r**2][order]
        return out[0] if scalar else out


def measure(path, waypoints: np.ndarray, limits: Limits) -> dict:
    t0 = time.perf_counter()
    trajectory = time_optimal(path, limits).trajectory
    seconds = time.perf_counter() - t0
    s = np.union1d(np.linspace(*path.interval, 20001), path.breaks)
    q = path(s)
    corner_gap = max((np.linalg.norm(q - w, axis=1).min() for w in waypoints[1:-1]), default=0.0)
    return {
        "duration": trajectory.duration,
        "feasible": verify.check(trajectory, limits).feasible,
        "deviation": polyline_deviation(waypoints, q).distance,
        "waypoint_gap": corner_gap,
        "seconds": seconds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--waypoints", type=int, default=60)
    parser.add_argument("--tolerance", type=float, nargs="+", default=[0.01, 0.001])
    args = parser.parse_args()
    panda = robots.load_builtin("panda")
    limits = Limits.create(7, velocity=2.0, acceleration=5.0)
    print(f"{args.waypoints} waypoints, velocity 2 rad/s, acceleration 5 rad/s^2\n")
    print("| seed | tolerance (rad) | path | duration (s) | vs linear | feasible | max deviation (rad) "
          "| max waypoint gap (rad) | solve (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    ratios: dict[tuple[str, float], list[float]] = {}
    for seed in range(args.seeds):
        waypoints = polyline(args.waypoints, panda.position_lower, panda.position_upper, seed=seed)
        rows = [("linear", None, JointPath(waypoints, interpolation="linear")), ("cubic", None, JointPath(waypoints))]
        for tol in args.tolerance:
            rows.append(("blended", tol, JointPath(waypoints, interpolation="blended", path_tolerance=tol)))
            rows.append(("totg-arcs", tol, CircularBlendPath(waypoints, tol)))
            rows.append(("arcs-polyline", tol, CircularBlendPath(waypoints, tol, "polyline")))
        base = None
        for name, tol, path in rows:
            m = measure(path, waypoints, limits)
            base = base or m["duration"]
            ratios.setdefault((name, tol), []).append(m["duration"] / base)
            print(f"| {seed} | {'-' if tol is None else f'{tol:g}'} | {name} | {m['duration']:.4f} | "
                  f"{m['duration'] / base:.3f} | {'yes' if m['feasible'] else 'NO'} | {m['deviation']:.4f} | "
                  f"{m['waypoint_gap']:.4f} | {m['seconds']:.2f} |")
    print("\nMean duration / linear's over the seeds:")
    for (name, tol), r in ratios.items():
        where = "" if tol is None else f" at {tol:g} rad"
        print(f"- {name}{where}: {np.mean(r):.3f} (range {min(r):.3f}-{max(r):.3f})")


if __name__ == "__main__":
    main()
