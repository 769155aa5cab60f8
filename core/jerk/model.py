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
limits are bounds on x): ``rows``. The jerk, v P(z) + q' (a_i+1 - a_i) / h(z) with P linear (v =
sqrt(x), with rho = lam^(2/3) on rest stages where v is the moving end's), is not:
``jerk_ratios`` evaluates it, ``jerk_linearised`` gives its first-order expansion about an iterate
(v and 1 / h differentiated) for core.jerk.scp. Every row is divided by its limit.

``duration`` and ``gradient``: T(z) = sum_i h_i(z) and dT/dz. Arrays: N stages, F fractions, n joints.
"""

from __future__ import annotations

import functools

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
        with np.errstate(divide="ignore", over="ignore"):  # (inf: no bound)
            return np.min((self.limits.jerk / np.abs(self.dddq)) ** (2 / 3), axis=2)

    def ramp_speed_bound(self) -> np.ndarray:
        """(N, F) x at the points reachable from either end by a pure jerk ramp: the end at path
        speed v_e with path acceleration 0 (both ends are, core.jerk.model.variable_bounds), a
        path jerk j at most the largest min_j J_j / |q'_j| on the path, so at a distance r from
        the end r >= j t^3 / 6 and v <= v_e + j t^2 / 2 <= v_e + j^(1/3) (6 r)^(2/3) / 2. Like
        ``jerk_speed_bound`` a scale (the path's curvature terms may let r_ddd exceed j), not
        a bound on every feasible motion; it matters where TOPP-RA's bound is far above it: with
        velocity and jerk limits only TOPP-RA jumps to the speed limit at the ends, and on a
        1e-6 rad move that is 1e8 x the jerk-reachable x (the first LP then answers x = 0)."""
        with np.errstate(divide="ignore", over="ignore"):  # (inf: no bound)
            j = float(np.max(np.min(self.limits.jerk / np.abs(self.dq), axis=2)))
        if not np.isfinite(j):
            return np.full((self.N, FRACTIONS.size), np.inf)
        r = self.point_r()
        out = np.full(r.shape, np.inf)
        for x_e, dist in ((self.x_start, r), (self.x_end, self.R - r)):
            v = np.sqrt(x_e) + 0.5 * j ** (1 / 3) * (6 * np.maximum(dist, 0.0)) ** (2 / 3)
            out = np.minimum(out, v**2)
        return out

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

    def node_times(self, z: np.ndarray) -> np.ndarray:
        """(N+1,) the time (s) at which z's motion reaches each node, 0 at the first."""
        return np.concatenate(([0.0], np.cumsum(self.stage_times(z))))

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

    def unreachable(self, z: np.ndarray) -> int:
        """How many stages have no cubic from node i (its v and a, the stage's jerk) that reaches
        node i+1: d = v_i h + (2 a_i + a_i+1) h^2 / 6 without a real root. Such a stage cannot be
        timed so that positions join (core.jerk.solve's trajectory), whatever the model's h."""
        x, a = np.maximum(self.node_x(z), 0.0), self.node_a(z)
        return int(np.count_nonzero(x[:-1] + 4 * (2 * a[:-1] + a[1:]) / 6 * self.d < 0))

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """(N,) |x_i+1 - x_i - (a_i + a_i+1)(d_i + c_i(z))| relative to the largest x."""
        x, a = self.node_x(z), self.node_a(z)
        r = np.diff(x) - (a[:-1] + a[1:]) * (self.d + self.corrections(z))
        return np.abs(r) / max(float(x.max()), 1e-300)

    # -- rows ------------------------------------------------------------------------------------
    def speed_bound(self, margins: dict[str, np.ndarray]) -> np.ndarray:
        """(N, F) the speed limits' bound on x at the points, within the velocity margins (inf: none)."""
        vmar = margins["velocity"][:, None] ** 2
        return np.where(np.isfinite(self.x_speed), self.x_speed * vmar, np.inf)

    def rows(self, x_bound: np.ndarray, margins: dict[str, np.ndarray], x_lower: np.ndarray | None = None):
        """The LP's linear inequality rows lb <= A z <= ub: x_lower (N, F) <= x(point) <= min(x_bound
        (N, F), speed limits), then acceleration and torque rows, each divided by its limit and
        within its per-stage margin (N,). A is ``row_matrix`` (the same for every bound and margin:
        shared, read-only); the jerk's rows: ``jerk_linearised``."""
        N, F, n = self.N, FRACTIONS.size, self.path.dof
        lim = self.limits
        ub = np.minimum(x_bound, self.speed_bound(margins))
        lo = np.full((N, F), -np.inf) if x_lower is None else np.minimum(x_lower, ub)
        lbs, ubs = [lo.ravel()], [ub.ravel()]

        def m(q):
            return np.repeat(margins[q], F * n)

        if lim.acceleration is not None:
            lbs.append(-m("acceleration"))
            ubs.append(m("acceleration"))
        if lim.torque is not None:
            off = (self.dyn[2] / lim.torque).ravel()
            lbs.append(-m("torque") - off)
            ubs.append(m("torque") - off)
        return self.row_matrix, np.concatenate(lbs), np.concatenate(ubs)

    @functools.cached_property
    def row_matrix(self) -> sp.csr_matrix:
        """A of ``rows`` (canonical CSR, 4 entries a row on its stage's columns): x at the points,
        then the joints' accelerations and torques (without g) over their limits. Fixed by the
        grid: built once (it was ~3 ms of every LP's iteration on a 60-waypoint path)."""
        N = self.N
        lim = self.limits
        blocks = [self.X[:, :, None, :]]  # coefficients (N, F, k, 4)
        Xn, Un = self.X[:, :, None, :], self.U[:, :, None, :]
        if lim.acceleration is not None:
            blocks.append((self.dq[..., None] * Un + self.ddq[..., None] * Xn) / lim.acceleration[None, None, :, None])
        if lim.torque is not None:
            mm, cc, _ = self.dyn
            blocks.append((mm[..., None] * Un + cc[..., None] * Xn) / lim.torque[None, None, :, None])
        cols = [np.broadcast_to(self.cols[:, None, None, :], A.shape).ravel() for A in blocks]
        rows = np.repeat(np.arange(sum(A.size // 4 for A in blocks)), 4)
        A = sp.csr_matrix((np.concatenate([A.ravel() for A in blocks]), (rows, np.concatenate(cols))),
                          shape=(rows.size // 4, 2 * (N + 1)))
        A.sum_duplicates()
        for shared in (A.data, A.indices, A.indptr):  # every LP of the model reads it
            shared.flags.writeable = False
        return A

    def _root_x(self, xp: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(N, F) the x whose sqrt is the jerk's v at each point: the point's own (``xp``, (N, F)),
        or on a rest stage its moving end's node x from z."""
        out = xp.copy()
        x = self.node_x(z)
        for k in np.flatnonzero(self.root >= 0):
            out[k] = x[k + self.root[k]]
        return out

    @functools.cached_property
    def _jerk_parts(self):
        """P (N, F, n, 4): the jerk's terms that v multiplies, rho (q3 x + 3 q2 u), on the stage's
        columns; Q (N, 1, n, 4)... broadcast to P: q' (a_i+1 - a_i), the term 1 / h multiplies.
        Fixed by the grid: computed once (it was ~3 ms of every LP's iteration on 1300 stages)."""
        Xn, Un = self.X[:, :, None, :], self.U[:, :, None, :]
        P = self.rho[..., None, None] * (self.dddq[..., None] * Xn + 3 * self.ddq[..., None] * Un)
        dA = np.zeros((self.N, 1, 1, 4))
        dA[..., 2], dA[..., 3] = -1.0, 1.0
        return P, np.broadcast_to(self.dq[..., None] * dA, P.shape)

    def _root_gradient(self, z: np.ndarray):
        """S (N, F), the jerk's v at the points (sqrt of ``_root_x``), and dS/d(stage columns) (N, F, 4)."""
        xr = np.maximum(self._root_x(self.point_x(z), z), 0.0)
        floor = X_FLOOR * max(float(np.max(self.node_x(z))), 1e-300)
        dxr = self.X.copy()
        for k in np.flatnonzero(self.root >= 0):
            dxr[k] = 0.0
            dxr[k, :, self.root[k]] = 1.0
        return np.sqrt(xr), dxr * (0.5 / np.sqrt(np.maximum(xr, floor)))[..., None]

    def jerk_ratios(self, z: np.ndarray) -> np.ndarray:
        """(N, F, n) the model's joint jerk at the points over its limit, v and 1 / h exact at z."""
        P, Q = self._jerk_parts
        zc = z[self.cols][:, None, None, :]
        S, _ = self._root_gradient(z)
        w = 1.0 / self.stage_times(z)
        f = S[..., None] * (P * zc).sum(-1) + w[:, None, None] * (Q * zc).sum(-1)
        return f / self.limits.jerk

    def violation(self, z: np.ndarray, margins: dict[str, np.ndarray]) -> np.ndarray:
        """(N,) per stage, by how much its largest jerk ratio at the points exceeds its margin (>= 0)."""
        r = np.abs(self.jerk_ratios(z)).max(axis=(1, 2))
        return np.maximum(r - margins["jerk"], 0.0)

    def jerk_linearised(self, at: np.ndarray):
        """The joint jerk over its limit at the points to first order about z = ``at``:
        ratio(z) ~ A z_stage + b, A (N, F, n, 4) on the stage's columns, b (N, F, n). Exact in
        value and gradient at ``at``: v = sqrt(x) and 1 / h(z) differentiated, not frozen."""
        P, Q = self._jerk_parts
        zc = at[self.cols]
        S, dS = self._root_gradient(at)
        h, dh = self.stage_times(at, derivative=True)
        w, dw = 1.0 / h, -dh / h[:, None] ** 2
        Pz = np.einsum("nfjk,nk->nfj", P, zc)
        Qz = np.einsum("nfjk,nk->nfj", Q, zc)
        A = (S[..., None, None] * P + Pz[..., None] * dS[:, :, None, :]
             + w[:, None, None, None] * Q + Qz[..., None] * dw[:, None, None, :])
        b = S[..., None] * Pz + w[:, None, None] * Qz - np.einsum("nfjk,nk->nfj", A, zc)
        J = self.limits.jerk[None, None, :]
        return A / J[..., None], b / J

    def equalities_linearised(self, at: np.ndarray):
        """The stage relations x_i+1 - x_i - (a_i + a_i+1)(d_i + c_i(z)) = 0 to first order about
        ``at`` (c = h^2 (a_i+1 - a_i) / 12 differentiated; d / 2 on the rest stages): G (N, 4) on
        every stage's columns (``cols``) and b (N,), so that sum_k G_ik z[cols_ik] = b_i."""
        N = self.N
        a = self.node_a(at)
        h, dh = self.stage_times(at, derivative=True)
        da = np.diff(a)
        c = h**2 * da / 12.0
        dc = (h * da / 6.0)[:, None] * dh
        dc[:, 2] -= h**2 / 12.0
        dc[:, 3] += h**2 / 12.0
        for k, on in ((0, self.rest_start), (N - 1, self.rest_end)):
            if on:
                c[k], dc[k] = self.d[k] / 2, 0.0
        sa = a[:-1] + a[1:]
        e = self.d + c
        G = np.column_stack([-np.ones(N), np.ones(N), -e, -e]) - sa[:, None] * dc
        value = np.diff(self.node_x(at)) - sa * e
        b = np.einsum("nk,nk->n", G, at[self.cols]) - value
        return G, b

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
        """lb, ub of z: x >= 0, the boundary speeds, and a = 0 at both ends. At rest that is the
        constant-jerk start; at a moving end it is the continuation of a constant-speed motion (a
        jerk limit means a continuous acceleration, and a free end acceleration would be a step
        from the caller's motion into this one)."""
        N = self.N
        lb = np.concatenate([np.zeros(N + 1), np.full(N + 1, -np.inf)])
        ub = np.full(2 * (N + 1), np.inf)
        lb[0] = ub[0] = self.x_start
        lb[N] = ub[N] = self.x_end
        lb[N + 1] = ub[N + 1] = 0.0
        lb[-1] = ub[-1] = 0.0
        return lb, ub
