"""The CasADi side: the NLP of one problem structure as IPOPT solvers (``Nlp``), built once and
cached per process (``nlp``); CasADi is imported on first use (``load_backend``).

A problem structure is (N stages, n joints, objective, the limited quantities, dynamics or not,
the CPU budget, frame speed limit or not, K collocation points per stage): every number of a
particular problem (path pieces, limits, weights, bounds) enters through p, so one Nlp serves
every path of that structure. x and p are laid out as ``layout.Variables`` and
``layout.Parameters`` say; r-units as there (r the chord length along the path, t in s). IPOPT
sees x in ``layout.Units`` (every variable O(1)), the continuity residuals in the units of r, v, a
and the total time in tau; the units enter through p like every other datum. The NLP:

    min  scale * (sum_k h_k for ``time``, else sum_k Simpson integral of the stage's integrand:
                  sum_j w_j qddd_j^2 (``jerk``, rad^2/s^5 s) or sum_j w_j tau_j^2 (``energy``))
    s.t. continuity of (r, v, a) from stage to stage (3 N), limit ratios at every collocation
         point (K per stage, n per limited quantity [+ 2 squared frame speed ratios]), equal
         durations inside a segment (N - 1), the total time over tau (1).
"""

from __future__ import annotations

import time

import numpy as np

from .layout import STAGE_BLOCKS, STAGE_INPUTS, Parameters, Variables, advance, collocation_fractions, simpson_weights
from .pieces import DYNAMICS_DEGREE

MAX_ITER = 3000
# Re-solves from the last solution and its multipliers; the adaptive barrier update halves their
# IPOPT iterations (measured: 200-waypoint jerk-limited time 118 -> 65 in all, energy 90 -> 57).
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_strategy": "adaptive", "ipopt.mu_init": 1e-5,
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_bound_frac": 1e-6,
                "ipopt.warm_start_slack_bound_push": 1e-6, "ipopt.warm_start_slack_bound_frac": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6}
CACHE_SIZE = 8  # problem structures kept per process
WALL_SHARE = 0.8  # of the time budget one IPOPT solve may take (wall time)


def load_backend():
    """The ``casadi`` module, imported on first call (a worker calls it once to warm up)."""
    import casadi

    return casadi


def point_function(ca, n: int, dynamics: bool):
    """CasADi Function (r, v, a, j, C (n x 6), r_mid, Cd (3n x D+1), half_width) ->
    (qd, qdd, qddd[, tau]), each n x 1, in r units (SX: polynomials only)."""
    r, v, a, j, rc, hw = (ca.SX.sym(x) for x in ("r", "v", "a", "j", "rc", "hw"))
    C = ca.SX.sym("C", n, 6)
    Cd = ca.SX.sym("Cd", 3 * n, DYNAMICS_DEGREE + 1)
    d = r - rc
    q1 = sum(m * C[:, m] * d ** (m - 1) for m in range(1, 6))
    q2 = sum(m * (m - 1) * C[:, m] * d ** (m - 2) for m in range(2, 6))
    q3 = sum(m * (m - 1) * (m - 2) * C[:, m] * d ** (m - 3) for m in range(3, 6))
    outs = [q1 * v, q2 * v**2 + q1 * a, q3 * v**3 + 3 * q2 * v * a + q1 * j]
    if dynamics:
        xd = d / hw
        mcg = sum(Cd[:, i] * xd**i for i in range(DYNAMICS_DEGREE + 1))
        outs.append(mcg[:n] * a + mcg[n : 2 * n] * v**2 + mcg[2 * n :])
    return ca.Function("point", [r, v, a, j, C, rc, Cd, hw], outs)


def stage_function(ca, point, params: Parameters, limited: list[str], objective: str, frame: bool = False):
    """One stage as a CasADi Function (SX inside, mapped over the stages by ``nlp``):
    (x_k (3), x_k+1 (3), j, h, all in ``layout.Units``, then one stage's blocks of ``params``
    (``layout.STAGE_BLOCKS``)) -> (continuity residual (3, in the units of r, v, a), limit ratios
    at the K collocation points (K (n len(limited) [+ 2])), Simpson integral of the objective's
    integrand over the stage). With ``frame`` the ratios of a point end with the squared frame
    speed ratios rate2(r) r_dot^2 / limit^2 (``frame_coefficients``)."""
    K = params.points
    xs, xs1 = ca.SX.sym("xk", 3), ca.SX.sym("xk1", 3)
    js, hs = ca.SX.sym("j"), ca.SX.sym("h")
    blocks = {name: ca.SX.sym(name, *shape) for name, shape in params.stage_shapes().items()}
    length, tau, tau_h = (blocks["units"][i] for i in range(3))
    state_unit = ca.vertcat(length, length / tau, length / tau**2)
    xk, xk1, j, h = xs * state_unit, xs1 * state_unit, js * length / tau**3, hs * tau_h
    C, Cd, Cf = blocks["coefficients"], blocks["dynamics"], blocks["frame"]
    rcs, hws = blocks["centres"], blocks["half_widths"]
    inv, wt, invf = blocks["inverse_limits"], blocks["weights"], blocks["inverse_frame_limits"]
    D1 = DYNAMICS_DEGREE + 1
    r, v, a = xk[0], xk[1], xk[2]
    ratios, f = [], []
    for i_pt, lam in enumerate(collocation_fractions(K)):
        tau = lam * h
        Ci, Cdi = C[:, 6 * i_pt : 6 * i_pt + 6], Cd[:, D1 * i_pt : D1 * (i_pt + 1)]
        Cfi, rc, hw = Cf[:, D1 * i_pt : D1 * (i_pt + 1)], rcs[i_pt], hws[i_pt]
        rl, vl, al = advance(r, v, a, j, tau)
        values = point(rl, vl, al, j, Ci, rc, Cdi, hw)  # torque only with dynamics
        outs = dict(zip(("velocity", "acceleration", "jerk", "torque"), values, strict=False))
        ratios += [outs[q] * inv[:, i] for i, q in enumerate(limited)]
        if frame:
            xf = (rl - rc) / hw
            rate2 = sum(Cfi[:, i] * xf**i for i in range(D1))
            ratios.append(rate2 * vl**2 * invf)
        if objective == "jerk":
            f.append(ca.dot(wt, outs["jerk"] ** 2))
        elif objective == "energy":
            f.append(ca.dot(wt, outs["torque"] ** 2))
        if i_pt == K - 1:
            cont = (xk1 - ca.vertcat(rl, vl, al)) / state_unit
    integral = h * sum(float(c) * fi for c, fi in zip(simpson_weights(K), f, strict=True)) if f else ca.SX(0)
    ins = [xs, xs1, js, hs, *(blocks[name] for name in STAGE_BLOCKS)]
    return ca.Function("stage", ins, [cont, ca.vertcat(*ratios), integral])


class Nlp:
    """IPOPT on the NLP of one problem structure; every datum of a problem enters through p.

    ``variables``, ``parameters``: the layouts of x and p (``layout``). ``objective``: CasADi
    Function (x in units, p) -> the objective before its scale (p's last entry). ``cold``: IPOPT from x0
    alone. ``warm()``: IPOPT from x0 and the last solve's multipliers, close to the barrier's end
    (``WARM_OPTIONS``), for re-solves (points moved to another piece, tightened margins); built
    on first use, a one-solve problem never needs it.
    """

    def __init__(self, ca, definition: dict, options: dict, objective, variables: Variables, parameters: Parameters):
        self.variables, self.parameters = variables, parameters
        # Stops IPOPT at ``stop.at`` (perf_counter s; None: never), set per solve: the cached solver's
        # own time caps count from each solve's start, not from the request's.
        self.stop = _deadline(ca, *(definition[k].shape[0] for k in ("x", "g", "p")))
        options = {**options, "iteration_callback": self.stop}
        self.cold = ca.nlpsol("optimal", "ipopt", definition, options)
        self.objective = objective
        self._ca, self._definition, self._options = ca, definition, options
        self._warm = None

    def warm(self):
        if self._warm is None:
            self._warm = self._ca.nlpsol("optimal_warm", "ipopt", self._definition, {**self._options, **WARM_OPTIONS})
        return self._warm


_CACHE: dict[tuple, Nlp] = {}  # problem structure -> Nlp, per process


def _deadline(ca, nx: int, ng: int, npar: int):
    """An IPOPT iteration callback that asks it to stop (status User_Requested_Stop) once
    ``time.perf_counter()`` passes its ``at``."""

    class Deadline(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.at: float | None = None
            self.construct("deadline", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "stop"

        def get_sparsity_in(self, i):
            size = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": npar}[ca.nlpsol_out(i)]
            return ca.Sparsity.dense(size, 1)

        def eval(self, arg):
            return [1 if self.at is not None and time.perf_counter() > self.at else 0]

    return Deadline()


def clear_cache() -> None:
    """Forget the NLPs built so far in this process (the next solve builds its own)."""
    _CACHE.clear()


def built() -> int:
    """How many NLPs this process has built and keeps (``nlp``'s cache, emptied by ``clear_cache``)."""
    return len(_CACHE)


def cached(N: int, n: int, objective: str, limited: tuple[str, ...], dynamics: bool, budget: float | None,
           frame: bool = False, K: int = 3) -> bool:
    """Whether ``nlp`` of these arguments is built already in this process."""
    return (N, n, objective, limited, dynamics, budget, MAX_ITER, frame, K) in _CACHE


def nlp(
    N: int, n: int, objective: str, limited: tuple[str, ...], dynamics: bool, budget: float | None,
    frame: bool = False, K: int = 3,
):
    """The ``Nlp`` of one problem structure, built on first use and cached per process (``CACHE_SIZE``).

    N stages, n joints, K collocation points per stage, ``limited`` the limited joint quantities
    (one at least); x and p as ``layout.Variables`` and ``layout.Parameters`` lay them out.
    ``frame``: the frame speed ratios are constrained.

    The NLP is a sum of stages, each depending on its own 8 variables z_k = (x_k, x_k+1, j_k, h_k).
    So the derivatives IPOPT needs are built per stage (SX, a few thousand operations), mapped
    over the stages and scattered into place with constant sparse matrices: building them for
    the whole problem at once instead costs seconds (about a million SX operations at N = 60).
    """
    key = (N, n, objective, limited, dynamics, budget, MAX_ITER, frame, K)
    if key in _CACHE:
        return _CACHE[key]
    ca = load_backend()
    variables, params = Variables(N), Parameters(N, n, K, len(limited))
    stage = stage_function(ca, point_function(ca, n, dynamics), params, list(limited), objective, frame)
    R = stage.size1_out(1)  # limit ratios per stage
    pk = [stage.sx_in(i) for i in range(STAGE_INPUTS, stage.n_in())]
    z = ca.SX.sym("z", 8)
    cont, ratios, integral = stage(z[0:3], z[3:6], z[6], z[7], *pk)
    e = ca.vertcat(cont, ratios)
    lf, le = ca.SX.sym("lf"), ca.SX.sym("le", 3 + R)
    f_e = ca.Function("stage_jac", [z, *pk], [e, ca.jacobian(e, z)])
    f_i = ca.Function("stage_grad", [z, *pk], [integral, ca.gradient(integral, z)])
    f_h = ca.Function("stage_hess", [z, *pk, lf, le], [ca.hessian(lf * integral + ca.dot(le, e), z)[0]])

    nx = variables.size
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", params.size)
    parts = params.split(ca, p)
    data, mask, fscale = [parts[name] for name in STAGE_BLOCKS], parts["same_segment"], parts["scale"]
    X, U, H = variables.symbolic(ca, x)
    Z = ca.vertcat(X[:, :-1], X[:, 1:], U, H)  # 8 x N

    # Scatter matrices: A (nx x 8N) places z_k; Prow orders the stage rows as g does
    # (all continuity rows first, then all limit ratios).
    zcols = variables.stage_columns().ravel()
    k = np.arange(N)[:, None]
    A = ca.DM(ca.Sparsity.triplet(nx, 8 * N, zcols.tolist(), list(range(8 * N))), 1.0)
    rows = np.hstack([3 * k + np.arange(3), 3 * N + R * k + np.arange(R)]).ravel()
    Prow = ca.DM(ca.Sparsity.triplet((3 + R) * N, (3 + R) * N, rows.tolist(), list(range((3 + R) * N))), 1.0)

    E, JE = f_e.map(N)(Z, *data)
    tau, tau_h = parts["units"][1, 0], parts["units"][2, 0]
    lin = ca.vertcat(ca.vec(mask * (H[1:] - H[:-1])), ca.sum2(H) * (tau_h / tau))  # linear in x
    g = ca.vertcat(ca.mtimes(Prow, ca.vec(E)), lin)
    jac_g = ca.vertcat(ca.mtimes(ca.mtimes(Prow, ca.diagcat(*ca.horzsplit(JE, 8))), A.T), ca.jacobian(lin, x))
    integrals, GI = f_i.map(N)(Z, *data)
    raw = ca.sum2(H) * tau_h if objective == "time" else ca.sum2(integrals)  # s, or the integral
    f = fscale * raw
    grad_f = ca.gradient(f, x) if objective == "time" else fscale * ca.mtimes(A, ca.vec(GI))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    LE = ca.reshape(ca.mtimes(Prow.T, lam_g[: (3 + R) * N]), 3 + R, N)
    HZ = f_h.map(N)(Z, *data, lam_f * fscale, LE)
    hess = ca.mtimes(ca.mtimes(A, ca.diagcat(*ca.horzsplit(HZ, 8))), A.T)
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": MAX_ITER,
        "ipopt.tol": 1e-9,
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac_g]),
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad_f]),
        "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(hess)]),
    }
    if budget is not None:
        # IPOPT stops itself (a 422 naming its status) before the pool's timeout (a 504) would kill it.
        opts["ipopt.max_cpu_time"] = float(budget)
        opts["ipopt.max_wall_time"] = WALL_SHARE * float(budget)
    definition = {"x": x, "p": p, "f": f, "g": g}
    entry = Nlp(ca, definition, opts, ca.Function("raw", [x, p], [raw]), variables, params)
    if len(_CACHE) >= CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = entry
    return entry
