"""Blended against linear, cubic and TOTG's circular blends on planner-like Panda paths.

For each seed, a 60-waypoint polyline (tests/planner_paths.py) inside the Panda's position limits,
timed by ``core.topp.time_optimal`` at 2 rad/s and 5 rad/s^2 (every joint) along:

- ``linear``: the polyline, stopping at every corner;
- ``cubic``: the not-a-knot spline through the waypoints;
- ``blended``: the polyline with C2 quartic blends, each passing within ``--tolerance`` of its
  waypoint (core.paths), as TOTG's arcs do;
- ``totg-arcs``: TOTG's geometry (Kunz & Stilman 2012, MoveIt's default time parameterisation):
  the polyline with circular arcs, the arc's distance from the waypoint at most the tolerance (TOTG's
  max_deviation) and each arc within half of each adjacent segment, timed by the same TOPP-RA (so
  only the geometry differs; the real TOTG is in the second table);
- ``arcs-polyline``: the same arcs, as long as a distance from the polyline (blended's measure until
  2026-12-25: less strict at sharp turns, and none at a reversal) of at most the tolerance allows.

TOPP-RA steps q'' at the arcs' ends only to its grid's accuracy: their dense check fails by a
little (acceleration up to ~0.1-0.5% over), so their durations are, if anything, optimistic.

Columns: duration (s), dense-check verdict, largest distance of the path from the polyline (rad,
``polyline_deviation`` of 20001 path samples plus its breaks), largest distance of the path from
an interior waypoint (rad), solve time (s).

A second table compares ``blended`` with the real TOTG, tesseract-robotics 0.5.1's
``TimeOptimalTrajectoryGeneration`` (tesseract_planning 0.28.1, the bench extra; without it the
table is replaced by one line saying how to install it), at the same limits and with its
``path_tolerance`` equal to blended's. That TOTG does not resample: it writes a time, velocity and
acceleration onto each input waypoint (those of the moment its path passes the middle of the
waypoint's arc) and leaves the positions as they are, so its points' deviation from the polyline is
0 by construction and its limits can be checked only at those points. Its path is not the emulated
arcs: it appends a dummy joint 1, 2, 3, ... to the waypoints (a workaround in tesseract for an old
TOTG failure; unlimited velocity and acceleration) and blends in that (n+1)-dimensional space,
where the joint-space steps of 3-40 mrad are nearly parallel, so most arcs run from segment
middle to segment middle and it also curves at waypoints where the joint-space polyline goes
straight on. The table reconstructs that path (``totg_geometry``), checks it against TOTG's output
(the angle between TOTG's velocity at each waypoint and the reconstructed tangent there) and gives
its largest distance from the polyline. As a cross-check of the emulation, TOTG also solves the
problem scaled up by SCALE (positions, limits and tolerance; same durations in seconds), where the
dummy joint no longer matters and its arcs are those of ``totg-arcs``.

Columns: blended's duration (s) and dense-check verdict (from the first table), TOTG's duration
(s, or "failed"; its messages are listed below the table), their ratio, the emulated arcs' duration
(s, first table), TOTG's duration on the scaled problem (s), solve times (ours:
one ``time_optimal`` call in-process, as in the first table; TOTG: the fastest of three
``compute`` calls, each on a fresh copy of the waypoints) and their ratio, the largest |qd_j|/v_j
and |qdd_j|/a_j over TOTG's output points (its acceleration there is a difference quotient over
its last 1 ms integration step), the largest distance of those points and of its
reconstructed path from the polyline (rad), and the reconstruction's mismatch (rad). Run from the
repository root:

    PYTHONPATH=. .venv/bin/python tests/bench/bench_blended.py [--seeds 5] [--tolerance 0.01]

About 20 s per seed on 2 cores. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass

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


TOTG_MISSING = (
    "TOTG: tesseract-robotics not installed; pip install 'topp-service[bench]' (or tesseract-robotics==0.5.1)"
)
SCALE = 1000.0  # the cross-check: TOTG on positions, limits and tolerance x SCALE, where its dummy joint is negligible
MIN_ANGLE_CHANGE = 1e-3  # rad, tesseract's default: TOTG drops a waypoint this close to the last kept one (all joints)


@contextmanager
def captured_stderr(lines: list[str]):
    """Collect what C++ code writes to file descriptor 2 (console_bridge's messages) into ``lines``."""
    with tempfile.TemporaryFile(mode="w+") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(line.strip() for line in sink if line.strip())


@dataclass
class TotgAnswer:
    """One TOTG solve: ``duration`` (s; None when it failed, with its ``error``), wall time of its
    ``compute`` (s), and its output at the K input waypoints: ``positions``, ``velocities``,
    ``accelerations`` (K, n), ``times`` (K,)."""

    duration: float | None
    error: str
    seconds: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    times: np.ndarray


class Totg:
    """tesseract-robotics' TimeOptimalTrajectoryGeneration, kinematic only (no environment): the
    waypoints as a CompositeInstruction of StateWaypoint moves, the limits as (n, 2) [min, max]
    arrays (TOTG uses max only, and ignores jerk), one scaling factor of 1 each."""

    def __init__(self) -> None:
        from tesseract_robotics import tesseract_command_language as commands
        from tesseract_robotics import tesseract_common
        from tesseract_robotics import tesseract_time_parameterization as parameterization

        tesseract_common.setLogLevel(tesseract_common.CONSOLE_BRIDGE_LOG_ERROR)
        self.commands, self.parameterization = commands, parameterization

    @classmethod
    def load(cls) -> Totg | None:
        try:
            return cls()
        except ImportError:
            return None

    def program(self, waypoints: np.ndarray):
        cl = self.commands
        names = [f"joint_{j + 1}" for j in range(waypoints.shape[1])]
        program = cl.CompositeInstruction()
        for q in waypoints:
            state = cl.StateWaypointPoly_wrap_StateWaypoint(cl.StateWaypoint(names, np.array(q, float)))
            move = cl.MoveInstruction(state, cl.MoveInstructionType_FREESPACE)
            program.appendMoveInstruction(cl.MoveInstructionPoly_wrap_MoveInstruction(move))
        return program

    def read(self, program) -> tuple[np.ndarray, ...]:
        cl, rows = self.commands, []
        for i in range(len(program)):
            # One name per SWIG object: a chained call frees a temporary still referenced (segfault).
            instruction = program[i]
            move = cl.InstructionPoly_as_MoveInstructionPoly(instruction)
            waypoint = move.getWaypoint()
            state = cl.WaypointPoly_as_StateWaypointPoly(waypoint)
            rows.append((state.getPosition(), state.getVelocity(), state.getAcceleration(), state.getTime()))
        q, qd, qdd, t = zip(*rows, strict=True)
        n = len(rows[0][0])
        return (*(np.array(x, float).reshape(-1, n) for x in (q, qd, qdd)), np.array(t, float))

    def solve(self, waypoints: np.ndarray, limits: Limits, tolerance: float, repeats: int = 3) -> TotgAnswer:
        jerk = np.full(limits.acceleration.shape, np.inf)  # ignored by TOTG
        bounds = [np.column_stack((-x, x)) for x in (limits.velocity, limits.acceleration, jerk)]
        totg = self.parameterization.TimeOptimalTrajectoryGeneration(tolerance, MIN_ANGLE_CHANGE)
        seconds, messages = np.inf, []
        for _ in range(repeats):
            program = self.program(waypoints)
            trajectory = self.parameterization.InstructionsTrajectory(program)
            with captured_stderr(messages):
                t0 = time.perf_counter()
                ok = totg.compute(trajectory, *bounds, np.ones(1), np.ones(1), np.ones(1))
                seconds = min(seconds, time.perf_counter() - t0)
            if not ok:
                break
        q, qd, qdd, t = self.read(program)
        error = "; ".join(dict.fromkeys(m.removeprefix("Error:").strip() for m in messages if "at line" not in m))
        return TotgAnswer(float(t[-1]) if ok else None, error, seconds, q, qd, qdd, t)


def totg_kept(waypoints: np.ndarray) -> np.ndarray:
    """Indices of the waypoints TOTG keeps: each differs from the last kept one by more than
    MIN_ANGLE_CHANGE in some joint."""
    kept = [0]
    for k in range(1, len(waypoints)):
        if np.any(np.abs(waypoints[k] - waypoints[kept[-1]]) > MIN_ANGLE_CHANGE):
            kept.append(k)
    return np.array(kept)


def totg_geometry(waypoints: np.ndarray, tolerance: float) -> CircularBlendPath:
    """TOTG's path as tesseract_planning 0.28 builds it, in n + 1 coordinates (evaluate, then keep
    the first n): the kept waypoints with a dummy coordinate 1, 2, 3, ... appended, blended at each
    corner by a circular arc that stays within ``tolerance`` of the corner and within half of each
    adjacent segment (the same rule as ``CircularBlendPath``)."""
    kept = waypoints[totg_kept(waypoints)]
    return CircularBlendPath(np.column_stack((kept, np.arange(1.0, len(kept) + 1))), tolerance)


def measure_totg(totg: Totg, waypoints: np.ndarray, limits: Limits, tolerance: float) -> dict:
    answer = totg.solve(waypoints, limits, tolerance)
    n = waypoints.shape[1]
    big = Limits.create(n, velocity=SCALE * limits.velocity, acceleration=SCALE * limits.acceleration)
    scaled = totg.solve(SCALE * waypoints, big, SCALE * tolerance, repeats=1)
    path = totg_geometry(waypoints, tolerance)
    q = path(np.union1d(np.linspace(*path.interval, 20001), path.breaks))[:, :n]
    m = {
        "duration": answer.duration,
        "error": answer.error,
        "seconds": answer.seconds,
        "scaled": scaled.duration,
        "velocity_ratio": np.nan,
        "acceleration_ratio": np.nan,
        "points_deviation": polyline_deviation(waypoints, answer.positions).distance,
        "path_deviation": polyline_deviation(waypoints, q).distance,
        "mismatch": np.nan,
    }
    if answer.duration is None:  # no velocities or accelerations written
        return m
    # The angle between TOTG's velocity at each interior waypoint and the reconstructed tangent there.
    tangent = path(path.waypoint_s, 1)[1:-1, :n]
    qd = answer.velocities[totg_kept(waypoints)][1:-1]
    chord = np.linalg.norm(
        tangent / np.linalg.norm(tangent, axis=1)[:, None] - qd / np.linalg.norm(qd, axis=1)[:, None], axis=1
    )
    m["velocity_ratio"] = float(np.max(np.abs(answer.velocities) / limits.velocity))
    m["acceleration_ratio"] = float(np.max(np.abs(answer.accelerations) / limits.acceleration))
    m["mismatch"] = float(np.max(2 * np.arcsin(np.minimum(chord / 2, 1.0)), initial=0.0))
    return m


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
    results: dict[tuple[int, str, float | None], dict] = {}
    paths = []
    for seed in range(args.seeds):
        waypoints = polyline(args.waypoints, panda.position_lower, panda.position_upper, seed=seed)
        paths.append(waypoints)
        rows = [("linear", None, JointPath(waypoints, interpolation="linear")), ("cubic", None, JointPath(waypoints))]
        for tol in args.tolerance:
            rows.append(("blended", tol, JointPath(waypoints, interpolation="blended", path_tolerance=tol)))
            rows.append(("totg-arcs", tol, CircularBlendPath(waypoints, tol)))
            rows.append(("arcs-polyline", tol, CircularBlendPath(waypoints, tol, "polyline")))
        base = None
        for name, tol, path in rows:
            m = results[seed, name, tol] = measure(path, waypoints, limits)
            base = base or m["duration"]
            ratios.setdefault((name, tol), []).append(m["duration"] / base)
            print(f"| {seed} | {'-' if tol is None else f'{tol:g}'} | {name} | {m['duration']:.4f} | "
                  f"{m['duration'] / base:.3f} | {'yes' if m['feasible'] else 'NO'} | {m['deviation']:.4f} | "
                  f"{m['waypoint_gap']:.4f} | {m['seconds']:.2f} |")
    print("\nMean duration / linear's over the seeds:")
    for (name, tol), r in ratios.items():
        where = "" if tol is None else f" at {tol:g} rad"
        print(f"- {name}{where}: {np.mean(r):.3f} (range {min(r):.3f}-{max(r):.3f})")
    print()
    totg_table(results, paths, args.tolerance, limits)


def totg_table(results: dict, paths: list[np.ndarray], tolerances: list[float], limits: Limits) -> None:
    totg = Totg.load()
    if totg is None:
        print(TOTG_MISSING)
        return
    print("Blended against TOTG (tesseract-robotics 0.5.1) at the same path tolerance:\n")
    print("| seed | tolerance (rad) | blended (s) | feasible | TOTG (s) | blended / TOTG | arcs emulated (s) "
          f"| TOTG x{SCALE:g} (s) | ours solve (s) | TOTG solve (s) | solve ours / TOTG | TOTG max qd/v "
          "| TOTG max qdd/a | TOTG points' deviation (rad) | TOTG path deviation (rad) | mismatch (rad) |")
    print("| --- " * 16 + "|")
    slower, failed, ratio, speed = [], [], {tol: [] for tol in tolerances}, []
    for seed, waypoints in enumerate(paths):
        for tol in tolerances:
            ours, arcs = results[seed, "blended", tol], results[seed, "totg-arcs", tol]
            t = measure_totg(totg, waypoints, limits, tol)
            if t["duration"] is None:
                failed.append(f"seed {seed} at {tol:g} rad ({t['error'] or 'no message'})")
                verdict, pace = "failed | -", "-"
            else:
                r = ours["duration"] / t["duration"]
                ratio[tol].append(r)
                speed.append(ours["seconds"] / t["seconds"])
                if r > 1.0:
                    slower.append(f"seed {seed} at {tol:g} rad ({r:.3f})")
                verdict, pace = f"{t['duration']:.4f} | {r:.3f}", f"{speed[-1]:.0f}"
            scaled = "failed" if t["scaled"] is None else f"{t['scaled']:.4f}"
            print(f"| {seed} | {tol:g} | {ours['duration']:.4f} | {'yes' if ours['feasible'] else 'NO'} | {verdict} "
                  f"| {arcs['duration']:.4f} | {scaled} | {ours['seconds']:.2f} | {t['seconds']:.4f} | {pace} "
                  f"| {t['velocity_ratio']:.3f} | {t['acceleration_ratio']:.3f} | {t['points_deviation']:.4f} "
                  f"| {t['path_deviation']:.4f} | {t['mismatch']:.1e} |")
    answered = sum(len(r) for r in ratio.values())
    print(f"\nBlended no slower than TOTG on {answered - len(slower)} of the {answered} rows TOTG answered.")
    print(f"- blended slower: {', '.join(slower) or 'none'}")
    print(f"- TOTG failed: {', '.join(failed) or 'none'}")
    for tol, r in ratio.items():
        if r:
            print(f"- blended / TOTG at {tol:g} rad: mean {np.mean(r):.3f} (range {min(r):.3f}-{max(r):.3f})")
    if speed:
        print(f"- solve time ours / TOTG where it answered: median {np.median(speed):.0f} "
              f"(range {min(speed):.0f}-{max(speed):.0f})")


if __name__ == "__main__":
    main()
