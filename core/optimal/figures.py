"""Figures of a trajectory that the objectives are compared by.

The integrated weighted squared joint jerk  int sum_j w_j qddd_j^2 dt  (rad^2/s^5) and energy
int sum_j w_j tau_j^2 dt  (N^2 m^2 s), weights w (n,), by 4-point Gauss-Legendre quadrature on
every smooth piece of a trajectory, from its own samples (torques by RNEA: Pinocchio's, not a
solver's model). A ``PathTrajectory`` (TOPP-RA) has path accelerations that step at every grid
point, so its joint jerk has impulses there and its integrated squared jerk is infinite
(reported as None); the integral inside its stages is reported separately.
"""

from __future__ import annotations

import numpy as np

from ..trajectory import PathTrajectory, Trajectory

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


def figures(trajectory: Trajectory, robot, weights: np.ndarray, duration: float | None = None) -> dict:
    """Integrated weighted squared jerk (rad^2/s^5) and, with a robot, energy (N^2 m^2 s).

    ``duration``: evaluate ``trajectory`` stretched uniformly in time to that duration.
    4-point Gauss-Legendre on every smooth piece (``breakpoints``). A trajectory whose path
    acceleration steps (``PathTrajectory``) has impulsive jerk: its ``squared_jerk`` is None
    and ``squared_jerk_inside_stages`` the integral between the steps.
    """
    base = trajectory.duration
    T = base if duration is None else float(duration)
    k = base / T  # base time per stretched time
    pieces = trajectory.breakpoints()
    if pieces.size < 2:
        pieces = np.array([0.0, base])
    a, b = pieces[:-1] / k, pieces[1:] / k
    keep = b > a
    a, b = a[keep], b[keep]
    t = ((a + b)[:, None] + (b - a)[:, None] * _GL_X) / 2
    wq = ((b - a)[:, None] / 2 * _GL_W).ravel()
    smp = trajectory.evaluate(t.ravel() * k)
    qd, qdd, qddd = smp.velocities * k, smp.accelerations * k**2, smp.jerks * k**3
    sq_jerk = float(wq @ (qddd**2 @ weights))
    out: dict = {"duration": T}
    if not isinstance(trajectory, PathTrajectory):  # finite jerk everywhere
        out["squared_jerk"] = sq_jerk
    else:
        out["squared_jerk"] = None
        out["squared_jerk_inside_stages"] = sq_jerk
    if robot is not None:
        tau = robot.inverse_dynamics(smp.positions, qd, qdd)
        out["energy"] = float(wq @ (tau**2 @ weights))
    return out
