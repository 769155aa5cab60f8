"""The jerk-limited minimum time along a path: sequential linear programming on a graded grid of
the path parameter, from TOPP-RA's solution, read as a constant path jerk per stage.

Given a ``JointPath`` without corners, ``Limits`` with ``jerk`` (and any of velocity, acceleration,
torque with a ``RobotModel``, frame speeds) and boundary path speeds, ``time_optimal_jerk`` returns
a ``JerkResult``: a ``StageJerkTrajectory`` (core.trajectory) checked densely by ``core.verify``, TOPP-RA's
minimum time, the solves it took and ``estimated_excess``, the estimated relative excess of its
duration over the optimum. A path with corners is solved run by run between them:
``time_optimal_jerk_runs``, or exactly, under kinematic limits on a linear path, ``straight``.

Modules, one concept each:

- ``model``: the path-parameter model on a grid (x = r_dot^2 and the path acceleration at the
  nodes, acceleration linear in r on a stage, exact constant-jerk stages at rest ends), its
  duration and gradient, its linear rows, and the jerk and stage relations with their exact
  first-order expansions.
- ``scp``: sequential LP on one grid: a trust region on x, the jerk linearised about the iterate
  with a penalised excess, steps kept by a filter on (time, infeasibility).
- ``lp``: HiGHS warm-started from the previous basis, on the LP scaled to unit magnitudes, its
  inactive rows left out (lazy rows), a stalled simplex run finished by the interior point method.
- ``grid``: grids equally spaced in a reference time, with the path's breaks and a geometric
  refinement at rest ends; their coarse halves.
- ``solve``: ``time_optimal_jerk``: TOPP-RA, pilot, the coarse grid then the fine one from it, the
  dense check and a slowing or rounds of tightened margins, the estimate.
- ``runs``: a path with corners: its runs between them are independent motions, each solved by
  ``time_optimal_jerk``, the budget shared as they come.
- ``straight``: a linear path with corners under kinematic limits: its straight runs are
  independent rest-to-rest motions, each solved exactly by the one-dimensional S-curve.
"""

from . import straight
from .runs import time_optimal_jerk_runs
from .solve import METHOD, JerkResult, time_optimal_jerk

__all__ = ["METHOD", "JerkResult", "straight", "time_optimal_jerk", "time_optimal_jerk_runs"]
