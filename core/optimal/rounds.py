"""The dense check's verdict per stage, which tightens the margins of the next round.
"""

from __future__ import annotations

import numpy as np

from .. import verify
from ..limits import Limits
from ..trajectory import JerkTimedTrajectory
from .solve import FRAME_SPEEDS


def stage_ratios(traj: JerkTimedTrajectory, limits: Limits, robot, frame_limit) -> dict[str, np.ndarray]:
    """Per stage (N,), the largest ratio |value| / limit of every limited quantity on the dense
    samples of ``core.verify`` (and, where the trajectory has them, its exact extremes)."""
    t = verify.check_times(traj)
    data = traj.evaluate_with_torques(t, robot if limits.torque is not None else None, jerk=limits.jerk is not None)
    N = traj.t.size - 1
    out = {}

    def per_stage(times, ratios):
        k = np.clip(np.searchsorted(traj.t, times, side="right") - 1, 0, N - 1)
        r = np.zeros(N)
        np.maximum.at(r, k, ratios)
        return r

    for q, values in (("velocity", data.velocities), ("acceleration", data.accelerations),
                      ("jerk", data.jerks), ("torque", data.torques)):
        limit = getattr(limits, q)
        if limit is None or values is None:
            continue
        out[q] = per_stage(t, (np.abs(values) / limit).max(axis=1))
        if q in verify.ORDERS and hasattr(traj, "peaks"):
            peak_t, peak_j, peak_v = traj.peaks(verify.ORDERS[q])
            if peak_t.size:
                out[q] = np.maximum(out[q], per_stage(peak_t, np.abs(peak_v) / limit[peak_j]))
    if frame_limit is not None:
        speeds = frame_limit.speeds(data.positions, data.velocities) / frame_limit.bounds
        for col, q in enumerate(FRAME_SPEEDS):
            out[q] = per_stage(t, speeds[:, col])
    return out
