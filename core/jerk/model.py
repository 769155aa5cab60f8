"""The path-parameter model of a jerk-limited motion on a grid, and its limits as linear rows.

Grid: r_0 < ... < r_N in r (the chord length along the path, core.topp's unit, r = (s - s_0) R / L),
N stages of length d_i. Variables z = (x_0..x_N, a_0..a_N): x = r_dot^2 ((rad/s)^2) and the path
acceleration a = r_ddot at the nodes, v = sqrt(x).

Each stage is a constant path jerk j_i in time (r(t) cubic), so with h_i its duration:

    a_i+1 = a_i + j_i h_i,   v_i+1 = v_i + h_i (a_i + a_i+1) / 2,
    d_i = h_i (v_i + v_i+1) / 2 - h_i^2 (a_i+1 - a_i) / 12.

The last gives h_i(z) (``stage_times``, the smaller root). Multiplying the middle one by
(v_i + v_i+1) and using the last: x_i+1 - x_i = (a_i + a_i+1) (d_i + c_i), c_i = h_i^2 (a_i+1 - a_i) / 12,
linear in z for a given c (``equalities``; the caller updates c between LPs, and on a stage from or
to rest, where a = 0 at the end at rest, c = d / 2 exactly). So j_i = (a_i+1 - a_i) / h_i.

Inside a stage, at ``FRACTIONS`` lam of its length (and on its own side of a break of the path),
x and u = r_ddot are read as linear functions of z: on an interior stage
x(lam) = (1 - lam) x_i + lam x_i+1 + lam (1 - lam) d_i (a_i - a_i+1) (acceleration linear in r),
u(lam) = (1 - lam) a_i + lam a_i+1; on a stage from rest the exact cubic, x = lam^(4/3) x_1,
u = lam^(1/3) a_1 (to rest: mirrored). Joint quantities by the chain rule, q', q'', q''' per unit r:

    qd = q' v,  qdd = q' u + q'' x,  qddd = v (q''' x + 3 q'' u) + q' j,  tau = m u + c x + g

(m, c, g: ``RobotModel.path_dynamics`` per unit r). All but the jerk are linear in z (speed
limits are bounds on x). In the jerk, v and 1 / h are not: ``rows`` freezes them at given x
(v = sqrt(x), with rho = lam^(2/3) on rest stages where v is the moving end's; 1 / h with the
nodes' x raised to those). Frozen at a bound X on x that the same LP imposes, the rows imply the
true ones (up to 1 / h's dependence on the accelerations); frozen at an iterate, they are exact
there. Every row is divided by its limit.

``duration`` and ``gradient``: T(z) = sum_i h_i(z) and dT/dz. Arrays: N stages, F fractions, n joints.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..limits import Limits
from ..paths import JointPath, chord_length_knots

FRACTIONS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])  # evaluation points of every stage, fractions of its length
SIDE = 1e-9  # of a stage's length: its end points read the path this far inside (its own piece)
X_FLOOR = 1e-14  # of the largest x: below it x counts as 0 in the time's derivatives (relative: a
# 1e-6 rad move has x <= 5e-8 (rad/s)^2, and its first nodes' x are below an absolute 1e-14)


class Model:
    """One run of a path on one grid: its evaluation points, maps and rows (see the module docstring).

    ``r`` (N+1,) the grid in r; ``x_start`` / ``x_end`` the squared boundary speeds in r units;
    ``robot`` is needed with torque limits only."""

    def __init__(self, path: JointPath, limits: Limits, robot, r: np.ndarray, x_start: float, x_end: float):
        self.path, self.limits, self.robot = path, limits, robot
        self.R = float(chord_length_knots(path.waypoints)[-1])
        self.scale = self.R / path.length  # r per unit s
        self.s0 = path.interval[0]
        self.r = np.asarray(r, float)
        self.d = np.diff(self.r)
        self.N = N = self.d.size
        self.x_start, self.x_end = x_start, x_end
        self.rest_start, self.rest_end = x_start == 0.0, x_end == 0.0
        i = np.arange(N)
        self.cols = np.column_stack([i, i + 1, N + 1 + i, N + 2 + i])  # (x_i, x_i+1, a_i, a_i+1)
        self._maps()
        self.points = self._points()

    # -- maps ------------------------------------------------------------------------------------
    def _maps(self) -> None:
        """X, U (N, F, 4): x and u at the points on the stage's columns; rho (N, F) and root (N,)
        (0 or 1: x_i or x_i+1 is the jerk's v on a rest stage; -1: the point itself)."""
        N, F = self.N, FRACTIONS.size
        L, D = FRACTIONS[None, :], self.d[:, None]
        X = np.zeros((N, F, 4))
        X[:, :, 0], X[:, :, 1] = 1 - L, L
        X[:, :, 2], X[:, :, 3] = L * (1 - L) * D, -L * (1 - L) * D
        U = np.zeros((N, F, 4))
        U[:, :, 2], U[:, :, 3] = 1 - L, L
        rho = np.ones((N, F))
        root = np.full(N, -1)
        for k, mu, end, on in ((0, FRACTIONS, 1, self.rest_start), (N - 1, 1 - FRACTIONS, 0, self.rest_end)):
            if not on:
                continue
            X[k], U[k] = 0.0, 0.0
            X[k, :, end] = mu ** (4 / 3)
            U[k, :, 2 + end] = mu ** (1 / 3)
            rho[k] = mu ** (2 / 3)
            root[k] = end
        self.X, self.U, self.rho, self.root = X, U, rho, root

    def _points(self):
        """q', q'', q''' per unit r (N, F, n) at the points, the speed limits' x bound (N, F), and
        with torque limits m, c, g (N, F, n)."""
        lam = np.clip(FRACTIONS, SIDE, 1 - SIDE)
        r = (self.r[:-1, None] + self.d[:, None] * lam).ravel()
        s = self.s_of(r)
        k = 1.0 / self.scale
        dq, ddq, dddq = (self.path(s, o) * k**o for o in (1, 2, 3))
        shape = (self.N, FRACTIONS.size, self.path.dof)
        x_speed = np.full(r.shape, np.inf)
        lim = self.limits
        if lim.velocity is not None:
            with np.errstate(divide="ignore", over="ignore"):
                x_speed = np.min((lim.velocity / np.abs(dq)) ** 2, axis=1)
        if lim.cartesian is not None:
            x_speed = np.minimum(x_speed, lim.cartesian.x_bound(self.path(s, 0), dq))
        self.dq, self.ddq, self.dddq = (v.reshape(shape) for v in (dq, ddq, dddq))
        self.x_speed = x_speed.reshape(self.N, -1)
        self.dyn = None
        if lim.torque is not None:
            self.dyn = tuple(v.reshape(shape) for v in self.robot.path_dynamics(self.path(s, 0), dq, ddq))

    def jerk_speed_bound(self) -> np.ndarray:
        """(N, F) x = min_j (J_j / |q3_j|)^(2/3) at the points, q3 the path's third derivative per
        unit r: the largest x at which the jerk of the path's own curvature change, q3 v^3, is
        within the limits at zero path acceleration and jerk (inf where q3 = 0). Not a bound on
        every jerk-feasible motion (the other terms may cancel it), a scale for a first bound."""
        with np.errstate(divide="ignore"):
            return np.min((self.limits.jerk / np.abs(self.dddq)) ** (2 / 3), axis=2)

    def s_of(self, r: np.ndarray) -> np.ndarray:
        return self.s0 + np.asarray(r) / self.scale

    def point_r(self) -> np.ndarray:
        """(N, F) r of the evaluation points."""
        return self.r[:-1, None] + self.d[:, None] * FRACTIONS

    # -- values ----------------------------------------------------------------------------------
    def node_x(self, z: np.ndarray) -> np.ndarray:
        return z[: self.N + 1]

    def node_a(self, z: np.ndarray) -> np.ndarray:
        return z[self.N + 1 :]

    def point_x(self, z: np.ndarray) -> np.ndarray:
        """x (N, F) at the evaluation points."""
        return np.einsum("nfk,nk->nf", self.X, z[self.cols])

    def stage_times(self, z: np.ndarray, derivative: bool = False):
        """h (N,), the durations of the stages (s), from d = h vbar - h^2 da / 12; with
        ``derivative`` also dh/d(x_i, x_i+1, a_i, a_i+1) (N, 4)."""
        x, a = np.maximum(self.node_x(z), 0.0), self.node_a(z)
        v = np.sqrt(x)
        B = 0.5 * (v[:-1] + v[1:])
        da = np.diff(a)
        disc = np.sqrt(np.maximum(B**2 - da * self.d / 3.0, 0.0))
        h = 2 * self.d / np.maximum(B + disc, 1e-300)
        if not derivative:
            return h
        # dF/dh of F = h B - h^2 da / 12 - d; 0 where z is no cubic at all (the root is double),
        # kept at B / 4 there so that the gradient stays finite
        Fh = np.maximum(B - h * da / 6.0, 0.25 * B + 1e-300)
        with np.errstate(divide="ignore"):
            floor = X_FLOOR * max(float(x.max()), 1e-300)
            dv = np.where(x > floor, 0.5 / np.sqrt(np.maximum(x, floor)), 0.0)  # dv/dx
        dh = np.column_stack([-h * 0.5 * dv[:-1], -h * 0.5 * dv[1:],
                              -(h**2 / 12.0), h**2 / 12.0]) / Fh[:, None]
        return h, dh

    def duration(self, z: np.ndarray) -> float:
        return float(self.stage_times(z).sum())

    def gradient(self, z: np.ndarray) -> np.ndarray:
        """dT/dz (2 (N+1),)."""
        _, dh = self.stage_times(z, derivative=True)
        g = np.zeros(z.size)
        np.add.at(g, self.cols.ravel(), dh.ravel())
        return g

    def corrections(self, z: np.ndarray) -> np.ndarray:
        """c (N,) of the equalities at z: h^2 (a_i+1 - a_i) / 12, d / 2 on the rest stages."""
        c = self.stage_times(z) ** 2 * np.diff(self.node_a(z)) / 12.0
        if self.rest_start:
            c[0] = self.d[0] / 2
        if self.rest_end:
            c[-1] = self.d[-1] / 2
        return c

    def inconsistency(self, z: np.ndarray) -> float:
        """The largest residual of x_i+1 - x_i = (a_i + a_i+1)(d_i + c_i(z)), relative to the largest x."""
        x, a = self.node_x(z), self.node_a(z)
        r = np.diff(x) - (a[:-1] + a[1:]) * (self.d + self.corrections(z))
        return float(np.abs(r).max() / max(float(x.max()), 1e-300))

    # -- rows ------------------------------------------------------------------------------------
    def speed_bound(self, margins: dict[str, np.ndarray]) -> np.ndarray:
        """(N, F) the speed limits' bound on x at the points, within the velocity margins (inf: none)."""
        vmar = margins["velocity"][:, None] ** 2
        return np.where(np.isfinite(self.x_speed), self.x_speed * vmar, np.inf)

    def rows(self, x_bound: np.ndarray, margins: dict[str, np.ndarray], at: np.ndarray,
             frozen: np.ndarray | None = None):
        """The LP's inequality rows lb <= A z <= ub: x(point) <= min(x_bound (N, F), speed
        limits), then acceleration, jerk and torque rows, each divided by its limit and within its
        per-stage margin (N,). The jerk's v and 1 / h are frozen at sqrt(x) and at 1 / h of
        z = ``at`` with x raised to ``frozen`` (N, F) (default ``x_bound``: then the rows imply
        the true ones wherever x <= x_bound, up to 1 / h's dependence on the accelerations)."""
        N, F, n = self.N, FRACTIONS.size, self.path.dof
        lim = self.limits
        blocks = []  # (coefficients (N, F, m, 4), lb (N, F, m), ub (N, F, m))
        ub = np.minimum(x_bound, self.speed_bound(margins))
        blocks.append((self.X[:, :, None, :], np.full((N, F, 1), -np.inf), ub[:, :, None]))

        def m(q):
            return margins[q][:, None, None] * np.ones((N, F, n))

        Xn, Un = self.X[:, :, None, :], self.U[:, :, None, :]
        if lim.acceleration is not None:
            A = (self.dq[..., None] * Un + self.ddq[..., None] * Xn) / lim.acceleration[None, None, :, None]
            blocks.append((A, -m("acceleration"), m("acceleration")))
        if lim.jerk is not None:
            blocks.append(self._jerk_rows(x_bound if frozen is None else frozen, m("jerk"), at))
        if lim.torque is not None:
            mm, cc, gg = self.dyn
            A = (mm[..., None] * Un + cc[..., None] * Xn) / lim.torque[None, None, :, None]
            off = gg / lim.torque
            blocks.append((A, -m("torque") - off, m("torque") - off))
        data, rows, cols, lbs, ubs = [], [], [], [], []
        start = 0
        for A, lo, hi in blocks:
            k = A.shape[2]
            idx = start + np.arange(N * F * k).reshape(N, F, k)
            data.append(A.ravel())
            rows.append(np.repeat(idx[..., None], 4, axis=-1).ravel())
            cols.append(np.broadcast_to(self.cols[:, None, None, :], A.shape).ravel())
            lbs.append(np.broadcast_to(lo, (N, F, k)).ravel())
            ubs.append(np.broadcast_to(hi, (N, F, k)).ravel())
            start += N * F * k
        A = sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(start, 2 * (N + 1)))
        return A, np.concatenate(lbs), np.concatenate(ubs)

    def _root_x(self, xp: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(N, F) the x whose sqrt is the jerk's v at each point: the point's own (``xp``, (N, F)),
        or on a rest stage its moving end's node x from z."""
        out = xp.copy()
        x = self.node_x(z)
        for k in np.flatnonzero(self.root >= 0):
            out[k] = x[k + self.root[k]]
        return out

    def _jerk_rows(self, frozen, margin, at):
        """Jerk rows: v (P + rho-weighted terms) and 1 / h (the q' j term) frozen (see ``rows``)."""
        lim = self.limits
        Xn, Un = self.X[:, :, None, :], self.U[:, :, None, :]
        P = self.rho[..., None, None] * (self.dddq[..., None] * Xn + 3 * self.ddq[..., None] * Un)  # (N,F,n,4)
        dA = np.zeros((self.N, 1, 1, 4))
        dA[..., 2], dA[..., 3] = -1.0, 1.0  # a_i+1 - a_i
        Q = self.dq[..., None] * dA  # q' (a_i+1 - a_i)
        S = np.sqrt(np.maximum(self._root_x(frozen, at), 0.0))  # (N, F)
        zb = at.copy()
        zb[: self.N + 1] = np.maximum(zb[: self.N + 1], self.node_bound(frozen))
        w = 1.0 / self.stage_times(zb)
        A = (S[..., None, None] * P + w[:, None, None, None] * Q) / lim.jerk[None, None, :, None]
        return A, -margin, margin

    def node_bound(self, x_bound: np.ndarray) -> np.ndarray:
        """(N+1,) the bound on x at the nodes from the points' (the first and last fractions)."""
        out = np.empty(self.N + 1)
        out[0], out[-1] = x_bound[0, 0], x_bound[-1, -1]
        out[1:-1] = np.maximum(x_bound[1:, 0], x_bound[:-1, -1])
        return out

    def scales(self, x_bound: np.ndarray, margins: dict[str, np.ndarray]) -> np.ndarray:
        """(2 (N+1),) the magnitudes of z the LP of ``rows`` is scaled by (core.jerk.lp): x at a
        node the bound of its x rows (where that is 0 or inf, the nearest node's), a that over the
        longer adjacent stage (x_i+1 - x_i ~ 2 a d)."""
        sx = self.node_bound(np.minimum(x_bound, self.speed_bound(margins)))
        ok = np.isfinite(sx) & (sx > 0)
        i = np.arange(sx.size)
        sx = np.interp(i, i[ok], sx[ok]) if ok.any() else np.ones(sx.size)
        d = np.maximum(np.r_[self.d, 0.0], np.r_[0.0, self.d])
        return np.concatenate([sx, sx / d])

    def equalities(self, c: np.ndarray):
        """A_eq z = 0: x_i+1 - x_i - (d_i + c_i) (a_i + a_i+1) for every stage, c (N,)."""
        N = self.N
        i = np.arange(N)
        e = self.d + c
        rows = np.repeat(i, 4)
        cols = self.cols.ravel()
        vals = np.column_stack([-np.ones(N), np.ones(N), -e, -e]).ravel()
        return sp.csr_matrix((vals, (rows, cols)), shape=(N, 2 * (N + 1)))

    def variable_bounds(self):
        """lb, ub of z: x >= 0, the boundary speeds, a = 0 at rest ends."""
        N = self.N
        lb = np.concatenate([np.zeros(N + 1), np.full(N + 1, -np.inf)])
        ub = np.full(2 * (N + 1), np.inf)
        lb[0] = ub[0] = self.x_start
        lb[N] = ub[N] = self.x_end
        if self.rest_start:
            lb[N + 1] = ub[N + 1] = 0.0
        if self.rest_end:
            lb[-1] = ub[-1] = 0.0
        return lb, ub
