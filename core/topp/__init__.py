"""Minimum-time path parameterisation with TOPP-RA (toppra's seidel stage-wise solver).

Given a ``JointPath`` q(s), ``Limits`` (joint velocity, acceleration and, with a ``RobotModel``,
torque) and boundary path speeds, ``time_optimal`` returns the fastest ``PathTrajectory`` along the
path. Internally the path parameter is normalised, sigma = (s - s_0) / L in [0, 1], so the solver
sees the same conditioning whatever the user's knots; results are reported in the user's s units.

Discretisation: toppra's Interpolation scheme (each stage's constant path acceleration must satisfy
the constraints at both ends of the stage), which keeps the continuous motion within the limits
up to O(stage length^2); Collocation would exceed them by 8-70% between grid points. Constraint
coefficients are computed once per grid point and reused when the grid is refined.

Corners: a path with corners (``JointPath.corner_knots``, where q' jumps) is solved one
corner-free run at a time, at rest at the corners; see ``time_optimal``.

Grid: the result on a uniform grid exceeds the true minimum time by roughly C / N. Instead of a
large uniform grid, ``time_optimal`` measures C with two coarse pilots, grades a grid by where the
pilot's error is made (``error_density``, ``graded_grid``) and confirms the accuracy by solving
that grid with a quarter and all of its stages.

Modules, after toppra's split (interpolator / constraint / algorithm / parametrizer):

- ``runs``:        ``time_optimal`` and ``TimeOptimalResult``; input checks, corners, one run.
- ``grid``:        pilot, bisected, graded grids; error density; knots added; a request's grid.
- ``constraints``: ``GridData`` (per grid point data) and ``path_constraints`` (toppra's, in r
                   units), ``UnitPath`` (the path as toppra sees it), ``max_velocity_curve``
                   (the largest admissible speed per point); ``linear``: their types.
- ``passes``:      ``reachability_pass``, ``solve_on_grid``, ``GridSolver`` (one run's solves and
                   their record); ``stage_excess`` inside stages.
- ``stagewise``:   the same two passes compiled (``_stagewise.c``, by ctypes) on the stage rows of
                   ``constraints.stage_rows``; solve_on_grid uses them where they are built.
- ``adaptive``:    the adaptive grid refinement, its first-order accuracy estimate, the repairs.
- ``diagnose``:    typed errors: checks before solving, and what made a solve fail.
- ``backend``:     ``load_backend``, toppra imported on first use.
"""

from .adaptive import DEFAULT_TOLERANCE, MAX_STAGES, first_order_error
from .backend import load_backend
from .constraints import GridData, UnitPath, max_velocity_curve, path_constraints
from .grid import bisect, error_density, graded_grid, pilot_grid, with_knots
from .passes import reachability_pass, stage_excess
from .runs import TimeOptimalResult, time_optimal

__all__ = [
    "DEFAULT_TOLERANCE",
    "MAX_STAGES",
    "GridData",
    "TimeOptimalResult",
    "UnitPath",
    "bisect",
    "error_density",
    "first_order_error",
    "graded_grid",
    "load_backend",
    "max_velocity_curve",
    "path_constraints",
    "pilot_grid",
    "reachability_pass",
    "stage_excess",
    "time_optimal",
    "with_knots",
]
