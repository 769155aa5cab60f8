"""toppra constraint types on coefficients precomputed per grid point, in r units.

Each gives toppra's canonical linear form, a_i u + b_i x + c_i in {F v <= g} at grid point i,
from arrays (N+1, m) computed once by core.topp.constraints.GridData. This module imports toppra:
core.topp.constraints.path_constraints imports it on the first solve.
"""

from __future__ import annotations

import numpy as np
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from .constraints import X_CAP


class BoxConstraint(LinearConstraint):
    """|a_i u + b_i x + c_i| <= bound on precomputed (N+1, n) coefficients, Interpolation scheme."""

    def __init__(self, a, b, c, bound):
        super().__init__()
        self.a, self.b, self.c = a, b, c
        n = a.shape[1]
        self.F = np.vstack((np.eye(n), -np.eye(n)))
        self.g = np.concatenate((bound, bound))
        self.identical = True
        self.dof = n
        self.set_discretization_type(DiscretizationType.Interpolation)

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        assert gridpoints.size == self.a.shape[0]
        return canlinear_colloc_to_interpolate(
            self.a, self.b, self.c, self.F, self.g, None, None, gridpoints, identical=True
        )


class SpeedBound(LinearConstraint):
    """0 <= x_i <= xmax_i (N+1,) at the grid points."""

    def __init__(self, xmax):
        super().__init__()
        self.xbound = np.column_stack((np.zeros_like(xmax), xmax))

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        return None, None, None, None, None, None, self.xbound


class StageSpeedBound(LinearConstraint):
    """Rows 2 lambda_k h_i u + x - x_max(i, k) <= 0 of each stage i (see
    GridData.stage_velocity_bound): ``frac`` lambda (k,), ``xmax`` (N, k) in sigma units, ``h``
    the stage lengths (N,) in sigma, ``R`` the chord length that converts them to r units.

    Written with identical F = I and g = 0, the bound moved into c: toppra's seidel wrapper
    sets up per-stage F and g several times slower.
    """

    def __init__(self, frac, xmax, h, R):
        super().__init__()
        n_grid = h.size + 1
        k = frac.size
        self.a = np.zeros((n_grid, k))
        self.a[:-1] = 2.0 * R * h[:, None] * frac
        self.b = np.ones((n_grid, k))
        self.c = np.full((n_grid, k), -X_CAP)
        self.c[:-1] = -xmax * R**2
        self.F = np.eye(k)
        self.g = np.zeros(k)
        self.identical = True

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        return self.a, self.b, self.c, self.F, self.g, None, None
