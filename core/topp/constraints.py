"""The limits along the path, per grid point: ``GridData`` and the toppra constraints built from it.

Grids are sorted arrays of sigma = (s - s_0) / L in [0, 1], N+1 points for N stages. The solver
works in r = R sigma, R the joint-space chord length of the waypoints (rad or m), with
u = r_ddot and x = r_dot^2 ((rad/s)^2): u_r = R u_sigma, x_r = R^2 x_sigma.

- velocity:     x <= min_j (v_j / |q'_j|)^2 at the grid points, and inside each stage at interior
                fractions lambda: x + 2 lambda h u <= min_j (v_j / |q'_j|)^2
- acceleration: |q'_j u + q''_j x| <= a_j
- torque:       |m_j u + c_j x + g_j| <= tau_j, with m, c, g the path-projected dynamics.
- frame speed:  with ``limits.cartesian`` (a core.cartesian.FrameSpeedLimit),
                |J_v(q) q'| sqrt(x) <= v_lin and |J_w(q) q'| sqrt(x) <= w_max: bounds on x of the
                same kind as the joint velocity limits, at the grid points and inside the stages.

The stage-interior velocity rows are the Interpolation scheme's (``path_constraints``, ``stage_rows``);
the trapezoidal scheme's ``node_rows`` bound the speed at the grid points and at the stages' middles.

``GridData`` computes the coefficients once per grid point, vectorised, and keeps them when the grid
is refined; ``path_constraints`` hands them to toppra (core.topp.linear) in r units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..limits import Limits
from ..paths import JointPath, chord_length_knots

VELOCITY_SUBSAMPLES = 3  # interior points per stage at which the velocity bound is sampled
X_CAP = 1e8  # bound on (dr/dt)^2, r the chord length along the path, where no limit binds


class GridData:
    """Path derivatives and constraint coefficients on a growing grid of sigma in [0, 1].

    After ``at(sigma)``, for the N+1 grid points: ``sigma`` (N+1,), ``dq`` = dq/dsigma and
    ``ddq`` = d2q/dsigma2 (N+1, n); with velocity limits ``x_joints`` (N+1,), their bound on
    x = sigma_dot^2; with torque limits ``dyn`` = [m, c, g], (N+1, n) each, with
    tau = m sigma_ddot + c sigma_dot^2 + g (N m); with a frame speed limit ``x_frame`` (N+1,), its
    bound on x.
    ``end_other``: q', q'' (user s units) of the next run at this run's end, where it stops at a
    corner; kept in sigma units.
    """

    def __init__(
        self,
        path: JointPath,
        limits: Limits,
        robot,
        joint_names: tuple[str, ...],
        end_other: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.path, self.limits, self.robot, self.names = path, limits, robot, joint_names
        self.s0, self.length = path.interval[0], path.length
        # The solver works in r = R sigma, R the joint-space chord length of the waypoints, so that
        # |dq/dr| ~ 1 and (dr/dt)^2 ~ joint speed^2 whatever the path's size or knot units;
        # in sigma in [0, 1] a path of a few mrad had coefficients ~1e-3 that toppra's fixed
        # thresholds misread as infeasible.
        self.R = float(chord_length_knots(path.waypoints)[-1])
        self.x_cap = X_CAP / self.R**2  # in sigma units
        self.sigma = np.empty(0)
        # Every point computed so far, sorted, and its values by name (dq, ddq, x_frame, m, c, g).
        self._known = np.empty(0)
        self._store: dict[str, np.ndarray] = {}
        self.dq = np.empty((0, path.dof))
        self.ddq = np.empty((0, path.dof))
        self.dyn = [np.empty((0, path.dof)) for _ in range(3)]
        # Speed limit of a robot frame (core.cartesian.FrameSpeedLimit) and its x bound per point.
        self.cartesian = limits.cartesian
        self.x_frame = np.empty(0)
        self.x_joints = np.empty(0)  # the joint velocity limits' bound on x per point
        # At the end of a run that stops at a corner: q', q'' (per sigma) of the next run there.
        self.end_other: tuple[np.ndarray, np.ndarray] | None = None
        if end_other is not None:
            self.end_other = (end_other[0] * self.length, end_other[1] * self.length**2)

    @property
    def speed_limited(self) -> bool:
        return self.limits.velocity is not None or self.cartesian is not None

    def speed_x_bound(self, s: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """x upper bound (K,) from the joint velocity and frame speed limits at path positions s
        (user units) with dq = dq/dsigma (K, n); inf where nothing limits the speed."""
        bound = self._joint_speed_x(dq) if self.limits.velocity is not None else np.full(s.shape, np.inf)
        if self.cartesian is not None:
            bound = np.minimum(bound, self.cartesian.x_bound(self.path(s, 0), dq))
        return bound

    def _joint_speed_x(self, dq: np.ndarray) -> np.ndarray:
        """The joint velocity limits' bound on x (K,) where dq = dq/dsigma (K, n)."""
        with np.errstate(divide="ignore", over="ignore"):
            return np.min((self.limits.velocity / np.abs(dq)) ** 2, axis=1)

    def at(self, sigma: np.ndarray) -> None:
        """Make the data match the sorted grid ``sigma``, computing only points not seen before:
        the points a coarser grid leaves out are kept aside for the next grid that has them (the
        accuracy estimate's coarser solves dropped the answer's own points, and reading its
        maximum velocity curve then cost their RNEA again, 4 ms on the standard Panda request)."""
        if sigma.shape == self.sigma.shape and np.array_equal(sigma, self.sigma):
            return
        new = np.setdiff1d(sigma, self._known, assume_unique=True)
        if new.size:
            s = self.s0 + self.length * new
            dq = self.path(s, 1) * self.length
            ddq = self.path(s, 2) * self.length**2
            computed = {"dq": dq, "ddq": ddq}
            if self.limits.velocity is not None:
                computed["x_joints"] = self._joint_speed_x(dq)
            if self.cartesian is not None or self.limits.torque is not None:
                q = self.path(s, 0)
            if self.cartesian is not None:
                computed["x_frame"] = self.cartesian.x_bound(q, dq)
            if self.limits.torque is not None:
                computed.update(zip(("m", "c", "g"), self.robot.path_dynamics(q, dq, ddq), strict=True))
            known = np.concatenate((self._known, new))
            order = np.argsort(known, kind="stable")
            self._known = known[order]
            self._store = {name: np.concatenate((self._store.get(name, value[:0]), value))[order]
                           for name, value in computed.items()}
        at = np.searchsorted(self._known, sigma)
        self.sigma = self._known[at]
        self.dq, self.ddq = self._store["dq"][at], self._store["ddq"][at]
        if self.limits.velocity is not None:
            self.x_joints = self._store["x_joints"][at]
        if self.cartesian is not None:
            self.x_frame = self._store["x_frame"][at]
        if self.limits.torque is not None:
            self.dyn = [self._store[name][at] for name in ("m", "c", "g")]

    def velocity_bound(self) -> np.ndarray:
        """x upper bound (N+1,) at each grid point from the joint velocity (and frame speed) limits."""
        bound = np.full(self.sigma.shape, self.x_cap)
        if self.limits.velocity is not None:
            bound = np.minimum(bound, self.x_joints)
        if self.cartesian is not None:
            bound = np.minimum(bound, self.x_frame)
        return bound

    def stage_velocity_bound(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Velocity limits inside the stages: x_i + 2 lambda_k h_i u_i <= x_max(s_i + lambda_k h_i).

        On a stage x is linear in s (constant path acceleration), so these rows, at the interior
        fractions lambda_k, bound the joint speeds between grid points as a linear constraint on
        (u_i, x_i); the bound at the grid points alone lets the speed overshoot wherever
        |q'_j| changes fast, e.g. near a joint's turning point, where that bound is unlimited.
        Returns lambda (k,) and x_max (N, k), or None without velocity (or frame speed) limits.
        """
        if not self.speed_limited:
            return None
        sigma = self.sigma
        frac = np.arange(1, VELOCITY_SUBSAMPLES + 1) / (VELOCITY_SUBSAMPLES + 1)
        inner = self.s0 + self.length * (sigma[:-1, None] + np.diff(sigma)[:, None] * frac).ravel()
        dq_inner = self.path(inner, 1) * self.length
        xmax = self.speed_x_bound(inner, dq_inner).reshape(-1, VELOCITY_SUBSAMPLES)
        return frac, np.minimum(xmax, self.x_cap)


class UnitPath:
    """The path over r in [0, R], as toppra wants it (only the interval and dof are used)."""

    def __init__(self, dof: int, R: float) -> None:
        self.dof = dof
        self.path_interval = np.array([0.0, R])


def boxes(data: GridData, corner_sides: bool = True) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The acceleration and torque limits on the grid of ``data`` as boxes |a u + b x + c| <= bound,
    in r = R sigma units (u_r = R u_sigma, x_r = R^2 x_sigma): (a, b, c) (N+1, n) per grid point and
    bound (n,) per box; each holds at both ends of every stage (Interpolation scheme). Without
    ``corner_sides`` the last point of a run that ends at a corner holds its own side only."""
    R = data.R
    out = []
    # A run ending at a corner stops there (x = 0), where a trajectory evaluated exactly at the
    # corner reads the next run's q' (core.paths): its last node must hold both sides, |q'_j u| <= a_j
    # for each (the q'' x term is zero), and |m_j u + g_j| <= tau_j with m of each side.
    other = data.end_other if corner_sides else None
    if data.limits.acceleration is not None:
        a = data.dq / R
        if other is not None:
            a = a.copy()
            a[-1] = np.where(a[-1] >= 0, 1.0, -1.0) * np.maximum(np.abs(a[-1]), np.abs(other[0] / R))
        out.append((a, data.ddq / R**2, np.zeros_like(data.dq), data.limits.acceleration))
    if data.limits.torque is not None:
        m, c, g = data.dyn
        out.append((m / R, c / R**2, g, data.limits.torque))
        if other is not None:
            m2, c2, g2 = (np.zeros_like(m) for _ in range(3))
            q_end = data.path(np.array([data.s0 + data.length]), 0)
            dyn = data.robot.path_dynamics(q_end, other[0][None], other[1][None])
            m2[-1], c2[-1], g2[-1] = (d[0] for d in dyn)
            out.append((m2 / R, c2 / R**2, g2, data.limits.torque))
    return out


def path_constraints(data: GridData) -> list:
    """toppra constraints on the grid of ``data``, in r = R sigma units (u_r = R u_sigma,
    x_r = R^2 x_sigma): the speed bound at the grid points, inside the stages, and the
    acceleration and torque ``boxes`` (Interpolation scheme). Give them with ``UnitPath`` and the
    gridpoints R * sigma to a toppra solver wrapper or algorithm."""
    from .linear import BoxConstraint, SpeedBound, StageSpeedBound  # imports toppra

    R = data.R
    out = [SpeedBound(data.velocity_bound() * R**2)]
    inside = data.stage_velocity_bound()
    if inside is not None:
        out.append(StageSpeedBound(*inside, np.diff(data.sigma), R))
    out += [BoxConstraint(*box) for box in boxes(data)]
    return out


def stage_rows(data: GridData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constraints of ``path_constraints`` as the rows of each stage's LP, in r units: A, B, C
    (N, M) with A u + B x + C <= 0 on stage i for (u, x) = (u_i, x_i), and the speed bound x_max
    (N+1,) at the grid points (0 <= x_i <= x_max_i). A box's rows at the stage's end hold
    a_{i+1} u + b_{i+1} (x + 2 h_i u) + c_{i+1}, as toppra's Interpolation scheme writes them;
    joints whose bound is infinite give no rows."""
    R = data.R
    h = np.diff(data.sigma)
    d2 = (2.0 * R * h)[:, None]  # 2 delta_i, delta the stage length in r
    cols = []
    for a, b, c, bound in boxes(data):
        live = np.isfinite(bound)
        a, b, c, bound = a[:, live], b[:, live], c[:, live], np.asarray(bound, float)[live]
        for ai, bi, ci in ((a[:-1], b[:-1], c[:-1]), (a[1:] + d2 * b[1:], b[1:], c[1:])):
            cols += [(ai, bi, ci - bound), (-ai, -bi, -ci - bound)]
    inside = data.stage_velocity_bound()
    if inside is not None:
        frac, xmax = inside
        cols.append((d2 * frac, np.ones_like(xmax), -xmax * R**2))
    n = h.size
    A, B, C = (np.ascontiguousarray(np.hstack([col[k] for col in cols])) if cols else np.zeros((n, 0))
               for k in range(3))
    return A, B, C, data.velocity_bound() * R**2


MVC_MAX_STEPS = 64  # Newton steps of max_velocity_curve; it takes about as many as active rows change
MVC_BLOCK = 256  # grid points at a time: small arrays are reused by the allocator, fresh large ones page-fault


def max_velocity_curve(data: GridData) -> np.ndarray:
    """The maximum velocity curve on the grid of ``data``: at each grid point the largest x
    (N+1,) (sigma units) for which the point's own constraints admit some path acceleration u:
    x <= the speed bound, and |a_j u + b_j x + c_j| <= bound_j for every acceleration and torque
    row j (the rows of ``path_constraints`` at that point, without the coupling of a stage).

    Without an LP: with each row flipped so that a_j >= 0, row j allows u in [L_j(x), U_j(x)],
    L_j = (-bound_j - c_j - b_j x) / a_j and U_j = (bound_j - c_j - b_j x) / a_j, lines in x.
    Some u exists while h(x) = min_k U_k(x) - max_j L_j(x) >= 0; h is concave and piecewise
    linear, so Newton's method from the speed bound down reaches its root exactly, in about as
    many steps as the active rows change. A row with a_j = 0 bounds x directly.
    """
    x_max = data.velocity_bound()
    lim = data.limits
    parts = []
    if lim.acceleration is not None:
        parts.append((data.dq, data.ddq, np.zeros_like(data.dq), np.broadcast_to(lim.acceleration, data.dq.shape)))
    if lim.torque is not None:
        m, c, g = data.dyn
        parts.append((m, c, g, np.broadcast_to(lim.torque, m.shape)))
    if not parts:
        return x_max
    a, b, c, bound = (np.concatenate([p[i] for p in parts], axis=1) for i in range(4))
    for start in range(0, x_max.size, MVC_BLOCK):
        block = slice(start, start + MVC_BLOCK)
        x_max[block] = _highest_admissible(a[block], b[block], c[block], bound[block], x_max[block])
    return x_max


def _highest_admissible(a, b, c, bound, x_cap):
    """max_velocity_curve on a block of grid points: rows (K, M), x_cap (K,) the bound to start from."""
    live = np.isfinite(bound)  # an unlimited joint's row bounds nothing
    sign = np.where(a < 0, -1.0, 1.0)
    a, b, c = np.abs(a), b * sign, c * sign
    lower, upper = -bound - c, bound - c  # of a u + b x
    flat = live & (a == 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = np.where(flat & (b > 0), upper / b, np.where(flat & (b < 0), lower / b, np.inf))
        x = np.minimum(x_cap, direct.min(axis=1))
        slanted = live & (a > 0)
        slope = np.where(slanted, b / a, 0.0)  # L_j = P_j - slope_j x, U_j = Q_j - slope_j x
        P = np.where(slanted, lower / a, -np.inf)
        Q = np.where(slanted, upper / a, np.inf)
    rows = np.arange(x.size)
    for _ in range(MVC_MAX_STEPS):
        L, U = P - slope * x[:, None], Q - slope * x[:, None]
        j, k = np.argmax(L, axis=1), np.argmin(U, axis=1)
        lo, hi = L[rows, j], U[rows, k]
        h = hi - lo
        short = np.isfinite(h) & (h < -1e-12 * (np.abs(hi) + np.abs(lo)))
        if not short.any():
            break
        dh = slope[rows, j] - slope[rows, k]  # h's slope on the active pieces
        # dh >= 0 with h < 0: the admissible speeds, if any, lie above the bound; none below it
        x = np.where(short, np.where(dh < 0, x - h / np.where(dh < 0, dh, -1.0), 0.0), x)
    return np.maximum(x, 0.0)


def node_rows(data: GridData, fill: Callable | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The trapezoidal scheme's constraints at each grid point, in r units: A, B, C (N+1, M) with
    A u + B x + C <= 0 at point i for (u, x) = (u_i, x_i), the path acceleration and squared speed
    there, and the speed bound y_max (N+2,) of the staggered states (see core.topp.stagewise): the
    acceleration and torque ``boxes`` at the point, its speed bound x_i <= x_max_i, x_i >= 0; and
    for the state between points i-1 and i, which is x at that stage's middle to O(h^2), the speed
    bound there; at a zero-inertia point also its neighbours' rows (``_with_neighbours_where_weak``).
    Joints whose bound is infinite give no rows. A, B, C are new C-ordered arrays, the caller's to
    change in place (compiled_trapezoid folds h_{i-1} B into A). ``fill(boxes, x_max)`` writes the
    rows from the live boxes (a, b, c, bound) and x_max and returns (A, B, C, max_j |A[:, j]|), as
    ``fill_node_rows`` does (core.topp.stagewise has it compiled)."""
    R = data.R
    # A run's end at a corner holds its own side only: its linear u reaches the corner's value
    # only in the limit, and a sample at the corner reads the next run (core.trajectory.PathTiming
    # keeps s inside a stage before its end time); holding both sides there, as the Interpolation
    # scheme's constant u must, costs O(sqrt(h)) here (an L path at 3x: 3e-3 at 12800 stages).
    live_boxes = []
    for a, b, c, bound in boxes(data, corner_sides=False):
        live = np.isfinite(bound)
        if not live.any():
            continue
        if not live.all():
            a, b, c = a[:, live], b[:, live], c[:, live]
        live_boxes.append((a, b, c, np.asarray(bound, float)[live]))
    x_max = data.velocity_bound() * R**2
    A, B, C, strength = (fill or fill_node_rows)(live_boxes, x_max)
    A, B, C = _with_neighbours_where_weak(A, B, C, strength)
    y_max = np.concatenate(([x_max[0]], np.full(x_max.size - 1, data.x_cap * R**2), [x_max[-1]]))
    if data.speed_limited:
        sigma = data.sigma
        middle = data.s0 + data.length * (sigma[:-1] + 0.5 * np.diff(sigma))
        dq = data.path(middle, 1) * data.length
        y_max[1:-1] = np.minimum(data.speed_x_bound(middle, dq) * R**2, y_max[1:-1])
    return A, B, C, y_max


def fill_node_rows(live_boxes: list, x_max: np.ndarray):
    """``node_rows``' rows (N+1, M) from the boxes (a, b, c (N+1, w) and bound (w,) each): for each
    box its upper rows a u + b x + c - bound, then its lower rows, then x <= x_max and x >= 0; with
    the largest |A| of each point (N+1,). The reference for core.topp.stagewise.fill_node_rows,
    the compiled writer the solver uses (tests/core compares them bit for bit)."""
    # Written column block by column block into arrays made once: building them by hstack of
    # negated copies cost 50 ms a solve on 50,000 points, more than the passes themselves.
    width = 2 * sum(bound.size for *_, bound in live_boxes) + 2
    A, B, C = (np.empty((x_max.size, width)) for _ in range(3))
    j = 0
    for a, b, c, bound in live_boxes:
        w = bound.size
        A[:, j : j + w], B[:, j : j + w] = a, b
        np.subtract(c, bound, out=C[:, j : j + w])
        np.negative(a, out=A[:, j + w : j + 2 * w])
        np.negative(b, out=B[:, j + w : j + 2 * w])
        np.subtract(-c, bound, out=C[:, j + w : j + 2 * w])
        j += 2 * w
    A[:, j:] = 0.0
    B[:, j], B[:, j + 1] = 1.0, -1.0
    C[:, j], C[:, j + 1] = -x_max, 0.0
    return A, B, C, np.abs(A).max(axis=1)


WEAK = 0.5  # a point whose rows bound u less than this x its neighbours' is near a zero-inertia point


def _with_neighbours_where_weak(A: np.ndarray, B: np.ndarray, C: np.ndarray, strength: np.ndarray):
    """The node rows (N+1, M) with, at the points where they hardly bound u (``strength``, the
    largest |a| of each, below WEAK x the neighbours': q' ~ 0 for every joint, where a single joint
    turns), the neighbours' rows as well, applied to the point's (u, x). There any u holds the
    point's own limits, and the greedy pass takes u ~ x / h, which the linear u of the two stages
    beside it carries to where q' is not small: 1.8% over an acceleration limit where a one-joint
    path reverses."""
    beside = np.maximum(np.concatenate(([0.0], strength[:-1])), np.concatenate((strength[1:], [0.0])))
    weak = strength < WEAK * beside
    if not weak.any():
        return A, B, C
    parts = [(A, B, C)]
    for shift in (1, -1):  # the previous point's rows, then the next's
        keep = weak.copy()
        keep[0 if shift == 1 else -1] = False  # no neighbour beyond the ends
        a, b, c = (np.roll(M, shift, axis=0) for M in (A, B, C))
        parts.append((np.where(keep[:, None], a, 0.0), np.where(keep[:, None], b, 0.0),
                      np.where(keep[:, None], c, -1.0)))
    return tuple(np.ascontiguousarray(np.hstack([p[k] for p in parts])) for k in range(3))
