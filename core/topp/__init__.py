"""Minimum-time path parameterisation with TOPP-RA (toppra's seidel stage-wise solver).

Given a ``JointPath`` q(s), ``Limits`` (joint velocity, acceleration and, with a ``RobotModel``,
torque) and boundary path speeds, ``time_optimal`` returns the fastest ``PathTrajectory`` along the
path. Internally the path parameter is normalised, sigma = (s - s_0) / L in [0, 1], so the solver
sees the same conditioning whatever the user's knots; results are reported in the user's s units.

Discretisation: the trapezoidal scheme (``stagewise.compiled_trapezoid``): the path acceleration is
linear in s on each stage and the limits hold exactly at every grid point, a discretisation of
second order where toppra's Interpolation scheme (one constant path acceleration per stage, the
limits at both of its ends) is of first; in a staggered state it is TOPP-RA's own form, so the same
two passes solve it. Interpolation remains where the compiled passes are not built or the scheme
finds no solution. Between grid points the limits hold to O(h^2), to O(h) on a stage where the
optimum switches between limits; such stages are split (``adaptive.repair_stages``). Constraint
coefficients are computed once per grid point and reused when the grid is refined.

Corners: a path with corners (``JointPath.corner_knots``, where q' jumps) is solved one
corner-free run at a time, at rest at the corners; see ``time_optimal``. A linear path under
velocity and acceleration limits alone is no grid problem: each straight run's optimum is a
trapezoid in closed form (``straight``).

Grid: a pilot grid and its bisections until the drops of the duration between them, read with
their measured order of convergence, are within a few times the tolerance
(``adaptive.refinement_error``); then the repair, and the repaired grid's own estimate from two
coarser solves on its points (``adaptive.coarsening_error``), which decides whether it is within the
tolerance of the optimum or the next try is finer.

Modules, after toppra's split (interpolator / constraint / algorithm / parametrizer):

- ``runs``:        ``time_optimal`` and ``TimeOptimalResult``; input checks, corners, one run.
- ``straight``:    the closed form of a linear path under kinematic limits (a trapezoid per run).
- ``grid``:        pilot and bisected grids; knots added; a request's grid.
- ``constraints``: ``GridData`` (per grid point data) and ``path_constraints`` (toppra's, in r
                   units), ``stage_rows`` / ``node_rows`` (the two schemes' LP rows), ``UnitPath``
                   (the path as toppra sees it), ``max_velocity_curve`` (the largest admissible
                   speed per point); ``linear``: their types.
- ``passes``:      ``reachability_pass``, ``solve_on_grid`` (the Interpolation scheme), ``GridSolver``
                   (one run's solves, either scheme, and their record); ``stage_excess`` inside stages.
- ``stagewise``:   the two passes compiled (``_stagewise.c``, by ctypes) on either scheme's rows:
                   ``compiled_pass`` (Interpolation), ``compiled_trapezoid``.
- ``adaptive``:    the bisections, the repairs, the repaired grid's accuracy estimate.
- ``diagnose``:    typed errors: checks before solving, and what made a solve fail.
- ``backend``:     ``load_backend``, toppra imported on first use.
"""

from .adaptive import DEFAULT_TOLERANCE, MAX_STAGES, refinement_error
from .backend import load_backend
from .constraints import GridData, UnitPath, max_velocity_curve, path_constraints
from .grid import bisect, coarsen, pilot_grid, with_knots
from .passes import reachability_pass, stage_excess
from .runs import TimeOptimalResult, at_corner, time_optimal

__all__ = [
    "DEFAULT_TOLERANCE",
    "MAX_STAGES",
    "GridData",
    "TimeOptimalResult",
    "UnitPath",
    "at_corner",
    "bisect",
    "coarsen",
    "load_backend",
    "max_velocity_curve",
    "path_constraints",
    "pilot_grid",
    "reachability_pass",
    "refinement_error",
    "stage_excess",
    "time_optimal",
    "with_knots",
]
