"""The viewer's panels as an image, with matplotlib (``topp-service plot``).

From an answer of POST /v1/trajectories or /v1/profiles (JSON, or the ROS JointTrajectory shape):
q, qd, qdd, jerk and torque per joint against time, with the limits of ``limits_applied`` dashed
(limits far outside the motion are listed instead of drawn, as the viewer does), the worst sample of
``check.worst`` marked and ``waypoint_times`` dotted; and the phase plane (``grid.s``,
``grid.s_dot``, ``grid.s_dot_max``). What the answer lacks is left out, each omission returned as a
note. matplotlib is imported on use (Agg backend: no display); the format follows the extension.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMATS = ("png", "svg", "pdf")
# samples key, quantity in limits_applied / check.worst, title, unit
PANELS = (
    ("positions", "position", "position q", "rad"),
    ("velocities", "velocity", "velocity qd", "rad/s"),
    ("accelerations", "acceleration", "acceleration qdd", "rad/s$^2$"),
    ("jerks", "jerk", "jerk qddd", "rad/s$^3$"),
    ("torques", "torque", "torque $\\tau$", "N m"),
)
OFF_SCALE = 0.5  # a limit more than this many spans of the motion away from it is listed, not drawn


class NotAnAnswer(ValueError):
    """The input has nothing to plot (no samples: a problem, or not an answer of the service)."""


@dataclass
class Figure:
    """What ``draw`` drew: the panels' titles, and notes on what the answer lacks."""

    panels: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def samples_of(answer: dict) -> dict:
    """The answer's samples; a ROS JointTrajectory's points turned into the same shape."""
    if isinstance(answer.get("samples"), dict):
        return answer["samples"]
    points = answer.get("points")
    if isinstance(points, list) and points:
        samples = {"time": [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points]}
        for key, ros in (("positions", "positions"), ("velocities", "velocities"),
                         ("accelerations", "accelerations"), ("torques", "effort")):
            if all(p.get(ros) for p in points):
                samples[key] = [p[ros] for p in points]
        return samples
    kind = f"a problem ({answer.get('type')}: {answer.get('detail')})" if "type" in answer else "no samples"
    raise NotAnAnswer(f"nothing to plot: {kind}")


PHASE_POINTS = 4000  # the phase plane's curve is read at about this many points (at least a grid's own)
SPARSE_GRID = 200  # a maximum velocity curve on fewer points is drawn as its points: it is known only there


def phase_curve(grid: dict) -> tuple[np.ndarray, np.ndarray]:
    """s and s_dot of the solution for the phase plane. A TOPP-RA grid (``s_ddot_end`` given) has the
    path acceleration linear in s on each stage, so x = s_dot^2 is the quadratic x_i + 2 u_i d + k d^2
    (d = s - s_i, k = (u_end - u_i) / h_i) between its points, read at several points a stage where
    the grid is sparse (a straight run's closed form has three stages; lines between them are not
    the motion). Other grids as given."""
    s, s_dot = np.asarray(grid["s"], float), np.asarray(grid["s_dot"], float)
    if "s_ddot_end" not in grid or s.size < 2:
        return s, s_dot
    pieces = int(np.clip(PHASE_POINTS // (s.size - 1), 1, 16))
    if pieces == 1:
        return s, s_dot
    u0, u1 = np.asarray(grid["s_ddot"], float), np.asarray(grid["s_ddot_end"], float)
    h = np.diff(s)
    d = h[:, None] * (np.arange(pieces) / pieces)
    k = np.divide(u1 - u0, h, out=np.zeros_like(h), where=h > 0)
    x = s_dot[:-1, None] ** 2 + 2.0 * u0[:, None] * d + k[:, None] * d**2
    return (np.append((s[:-1, None] + d).ravel(), s[-1]),
            np.append(np.sqrt(np.maximum(x, 0.0)).ravel(), s_dot[-1]))


def _limit_lines(limit: dict | None, quantity: str) -> list[tuple[int, float]]:
    if not limit:
        return []
    if quantity == "position":
        return [(j, v) for key in ("lower", "upper") for j, v in enumerate(limit.get(key) or []) if v is not None]
    return [(j, s * v) for j, v in enumerate(limit.get("value") or []) if v is not None for s in (1, -1)]


def draw(answer: dict, path: Path) -> Figure:
    """Draw ``answer``'s panels into ``path`` (.png, .svg or .pdf); returns what was drawn and left out."""
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"unknown image format '{path.suffix}': use one of {', '.join('.' + f for f in FORMATS)}")
    samples = samples_of(answer)
    import matplotlib

    matplotlib.use("Agg")  # no display; before pyplot is imported
    import matplotlib.pyplot as plt

    out = Figure()
    t = np.asarray(samples["time"], float)
    names = answer.get("joint_names") or [f"joint {j + 1}" for j in range(np.shape(samples["positions"])[1])]
    limits = answer.get("limits_applied")
    if limits is None:
        limits = {}
        out.notes.append("no limits_applied in the answer: no limits drawn")
    worst = (answer.get("check") or {}).get("worst") or {}
    if "check" not in answer:
        out.notes.append("no check in the answer: no worst samples marked")
    waypoint_times = answer.get("waypoint_times")
    if waypoint_times is None:
        out.notes.append("no waypoint_times in the answer")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    panels = [p for p in PANELS if samples.get(p[0])]
    for key, _, title, _ in PANELS:
        if not samples.get(key):
            out.notes.append(f"no {title.split()[0]} samples in the answer" + (
                " (no robot model)" if key == "torques" and "samples" in answer else ""))
    grid = answer.get("grid")
    if not grid:
        out.notes.append("no phase plane: the answer has no grid (ask with \"include_grid\": true; profiles have none)")
    elif "s_dot_max" not in grid:
        out.notes.append("no maximum velocity curve in the grid (TOPP-RA answers only)")
    count = len(panels) + (1 if grid else 0)
    rows = (count + 1) // 2
    fig, axes = plt.subplots(rows, 2 if count > 1 else 1, figsize=(13, 3.6 * rows), squeeze=False)
    axes = list(axes.ravel())
    for key, quantity, title, unit in panels:
        ax = axes.pop(0)
        values = np.asarray(samples[key], float)
        for j in range(values.shape[1]):
            ax.plot(t, values[:, j], color=colors[j % len(colors)], lw=1.2, label=names[j])
        lo, hi = float(values.min()), float(values.max())
        span = max(hi - lo, 1e-9)
        off = []
        for j, v in _limit_lines(limits.get(quantity), quantity):
            if lo - OFF_SCALE * span <= v <= hi + OFF_SCALE * span:
                ax.axhline(v, color=colors[j % len(colors)], lw=0.9, ls="--")
            else:
                off.append(f"{v:.3g}")
        if off:
            ax.text(1.0, 1.01, "off-scale limits: " + ", ".join(dict.fromkeys(off)), transform=ax.transAxes,
                    ha="right", va="bottom", fontsize=7, color="0.4")
        w = worst.get(quantity)
        if w is not None:
            j = names.index(w["joint"]) if w["joint"] in names else 0
            ax.plot([w["time"]], [w["value"]], "x", ms=10, mew=2.2, color=colors[j % len(colors)])
            title += f" (worst {100 * w['ratio']:.4g}% of the limit, {w['joint']})"
        for wt in waypoint_times or []:
            ax.axvline(wt, color="0.6", lw=0.8, ls=":")
        ax.set_title(title, fontsize=10, loc="left")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{quantity} ({unit})")
        out.panels.append(key)
    if panels:  # one key of the joints for all panels
        handles, labels = fig.axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper center", ncol=min(len(names), 8), fontsize=8, frameon=False)
    if grid:
        ax = axes.pop(0)
        s = np.asarray(grid["s"], float)
        curve_s, curve = phase_curve(grid)
        ax.plot(curve_s, curve, color="#2457c5", lw=1.8, label="s_dot (the solution)")
        top = float(curve.max()) if curve.size else 1.0
        if "s_dot_max" in grid:
            s_dot_max = np.asarray(grid["s_dot_max"], float)
            ax.plot(s, s_dot_max, color="#b3261e", lw=1.3, ls="none" if s.size < SPARSE_GRID else "--",
                    marker="o" if s.size < SPARSE_GRID else None, ms=4, label="s_dot_max (maximum velocity curve)")
            top = min(max(top, float(s_dot_max.max())), 3 * top or 1.0)  # the solver's speed cap: not the view
        ax.set_ylim(0, 1.08 * top)
        ax.set_title("phase plane", fontsize=10, loc="left")
        ax.set_xlabel("s (path units)")
        ax.set_ylabel("s_dot (path units/s)")
        ax.legend(fontsize=8, loc="lower center")
        out.panels.append("phase")
    for ax in axes:  # an odd number of panels leaves one cell empty
        ax.set_visible(False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (3.6 * rows)))
    fig.savefig(path, format=fmt, dpi=110)
    plt.close(fig)
    return out

