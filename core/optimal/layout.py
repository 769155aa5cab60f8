"""The NLP's two vectors, each known by one object: the decision vector x (``Variables``) and the
parameter vector p (``Parameters``); and one stage: its exact map, its collocation points, its
quadrature.

N stages, n joints, K collocation points per stage (odd), L limited joint quantities (of
velocity, acceleration, jerk, torque), D = ``pieces.DYNAMICS_DEGREE``. r is the chord length along
the path (core.topp's unit, |dq/dr| ~ 1), t in s.

x, ``Variables(N)``, (3 (N+1) + 2 N,):
    states     (N+1, 3)  (r, v = dr/dt, a = d2r/dt2) at every node, node after node
    jerks      (N,)      the constant path jerk j = d3r/dt3 of every stage
    durations  (N,)      every stage's duration h (s)
  IPOPT sees x in ``Units``: x / ``Units.of(variables)``, r in L, v in L/tau, a in L/tau^2, j in
  L/tau^3 and h in tau_h (L the path's chord length R, tau the total time of the warm start, tau_h
  its stage duration), so that every variable is O(1) whatever the size of the motion: in SI
  units a 0.01 rad UR5 motion has r ~ 1e-2, h ~ 1e-3 and j ~ 1e4, and IPOPT, which does not scale
  variables, crawled through 70 iterations (137 for 1 mrad, out of its CPU budget at 1e-5 rad).

p, ``Parameters(N, n, K, L)``, blocks in this order, each column-major (CasADi's ``vec``); the
stage blocks are N per-stage matrices side by side (how a mapped CasADi Function takes them):
    coefficients          (n, 6 K)      per point: Taylor coefficients of q(r) on its piece (n x 6)
    centres               (K, 1)        per point: r_mid of its piece
    dynamics              (3n, (D+1) K) per point: m, c, g fits of its piece (zeros without dynamics)
    half_widths           (K, 1)        per point: half width in r of its piece
    frame                 (2, (D+1) K)  per point: squared frame speed fits of its piece (or zeros)
    inverse_limits        (n, L)        1 / limit per joint and limited quantity
    weights               (n, 1)        objective weights w
    inverse_frame_limits  (2, 1)        1 / frame speed limit^2, linear and angular (0: unlimited)
    units                 (3, 1)        L (r), tau (s), tau_h (s): ``Units.block``
  and then
    same_segment          (1, N-1)      1 where stages k and k+1 are of one segment (equal durations)
    scale                 (1, 1)        objective scale (the objective is about 1 at the warm start)

The stage map, exact for a constant jerk j over a time tau (``advance``):
    r' = r + v tau + a tau^2/2 + j tau^3/6,  v' = v + a tau + j tau^2/2,  a' = a + j tau.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pieces import DYNAMICS_DEGREE

STAGE_BLOCKS = ("coefficients", "centres", "dynamics", "half_widths", "frame", "inverse_limits", "weights",
                "inverse_frame_limits", "units")
STAGE_INPUTS = 4  # a stage Function's inputs before its parameter blocks: x_k, x_k+1, j_k, h_k


def advance(r, v, a, j, tau):
    """The state (r, v, a) a time ``tau`` later under the constant jerk ``j`` (numpy, broadcasting,
    or CasADi symbols)."""
    return r + v * tau + a * tau**2 / 2 + j * tau**3 / 6, v + a * tau + j * tau**2 / 2, a + j * tau


def collocation_fractions(K: int) -> np.ndarray:
    """K equally spaced collocation points of a stage, as fractions of its duration."""
    return np.linspace(0.0, 1.0, K)


def simpson_weights(K: int) -> np.ndarray:
    """Composite Simpson weights (K,) on K (odd) equally spaced points of [0, 1]."""
    w = np.ones(K)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return w / (3.0 * (K - 1))


@dataclass(frozen=True)
class Units:
    """The units IPOPT sees x in: ``length`` L of r, ``time`` tau of v, a and j (s), ``stage_time``
    tau_h of the durations (s); each variable is its value over its unit (see the module docstring)."""

    length: float
    time: float
    stage_time: float

    def block(self) -> np.ndarray:
        """(3, 1): the ``units`` block of one stage in p."""
        return np.array([[self.length], [self.time], [self.stage_time]])

    def states(self) -> np.ndarray:
        """(3,) the units of r, v, a."""
        L, tau = self.length, self.time
        return np.array([L, L / tau, L / tau**2])

    def of(self, variables: Variables) -> np.ndarray:
        """(size,) the unit of every entry of x: x / units.of(variables) is what IPOPT sees."""
        N = variables.stages
        return variables.pack(np.tile(self.states(), (N + 1, 1)), np.full(N, self.length / self.time**3),
                              np.full(N, self.stage_time))


@dataclass(frozen=True)
class Variables:
    """The decision vector x of N = ``stages`` stages (see the module docstring)."""

    stages: int

    @property
    def size(self) -> int:
        return 3 * (self.stages + 1) + 2 * self.stages

    @property
    def _jerks_at(self) -> int:
        return 3 * (self.stages + 1)

    @property
    def _durations_at(self) -> int:
        return 3 * (self.stages + 1) + self.stages

    def states(self, x: np.ndarray) -> np.ndarray:
        """(N+1, 3) view: r, v, a at the nodes."""
        return x[: self._jerks_at].reshape(self.stages + 1, 3)

    def jerks(self, x: np.ndarray) -> np.ndarray:
        """(N,) view: the path jerk of every stage."""
        return x[self._jerks_at : self._durations_at]

    def durations(self, x: np.ndarray) -> np.ndarray:
        """(N,) view: the duration of every stage (s)."""
        return x[self._durations_at :]

    def pack(self, states, jerks, durations) -> np.ndarray:
        """x (size,) from states (N+1, 3), jerks (N,) and durations (N,) (also bounds on them)."""
        return np.concatenate([np.asarray(states).ravel(), jerks, durations])

    def symbolic(self, ca, x):
        """The same views of a CasADi MX x: states (3 x N+1), jerks (1 x N), durations (1 x N)."""
        states = ca.reshape(x[: self._jerks_at], 3, self.stages + 1)
        return states, x[self._jerks_at : self._durations_at].T, x[self._durations_at :].T

    def stage_columns(self) -> np.ndarray:
        """(N, 8) indices into x of every stage's own variables z_k = (x_k, x_k+1, j_k, h_k)."""
        k = np.arange(self.stages)[:, None]
        return np.hstack([3 * k + np.arange(6), self._jerks_at + k, self._durations_at + k])

    def positions(self, x: np.ndarray, fractions: np.ndarray) -> np.ndarray:
        """r (N, K) at the given fractions (K,) of every stage's duration."""
        X = self.states(x)
        tau = self.durations(x)[:, None] * fractions
        return advance(X[:-1, 0:1], X[:-1, 1:2], X[:-1, 2:3], self.jerks(x)[:, None], tau)[0]

    def jumps(self, x: np.ndarray, units: Units | None = None) -> np.ndarray:
        """(3,) the largest jump of r, v, a at a node between the end of the stage arriving (by the
        stage map) and the node, relative to that state's largest magnitude (and its unit in
        ``units``, default 1: a state that stays near zero is measured in its unit)."""
        X = self.states(x)
        r, v, a = X[:-1].T
        end = np.column_stack(advance(r, v, a, self.jerks(x), self.durations(x)))
        unit = np.ones(3) if units is None else units.states()
        return np.abs(end - X[1:]).max(axis=0) / np.maximum(np.abs(X).max(axis=0), unit)


@dataclass(frozen=True)
class Parameters:
    """The parameter vector p of N = ``stages`` stages, n = ``joints``, K = ``points`` collocation
    points per stage and L = ``limited`` limited quantities (see the module docstring)."""

    stages: int
    joints: int
    points: int
    limited: int

    def stage_shapes(self) -> dict[str, tuple[int, int]]:
        """(rows, columns) of every stage block of one stage, in order."""
        n, K, D1 = self.joints, self.points, DYNAMICS_DEGREE + 1
        shapes = ((n, 6 * K), (K, 1), (3 * n, D1 * K), (K, 1), (2, D1 * K), (n, self.limited), (n, 1), (2, 1),
                  (3, 1))
        return dict(zip(STAGE_BLOCKS, shapes, strict=True))

    def shapes(self) -> dict[str, tuple[int, int]]:
        """(rows, columns) of every block of p, in order."""
        N = self.stages
        out = {name: (rows, cols * N) for name, (rows, cols) in self.stage_shapes().items()}
        out["same_segment"] = (1, N - 1)
        out["scale"] = (1, 1)
        return out

    @property
    def size(self) -> int:
        return sum(rows * cols for rows, cols in self.shapes().values())

    def pack(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        """p but its last block, the objective scale (``scaled``), from every other block by name."""
        shapes = self.shapes()
        del shapes["scale"]
        assert set(blocks) == set(shapes), sorted(blocks)
        out = []
        for name, shape in shapes.items():
            block = np.asarray(blocks[name], float)
            assert block.shape == shape, (name, block.shape, shape)
            out.append(block.ravel(order="F"))
        return np.concatenate(out)

    @staticmethod
    def scaled(p: np.ndarray, scale: float) -> np.ndarray:
        """The whole p from ``pack``'s p and the objective scale."""
        return np.append(p, scale)

    def split(self, ca, p) -> dict:
        """The blocks of a CasADi MX p by name, each a matrix of its shape."""
        out, o = {}, 0
        for name, (rows, cols) in self.shapes().items():
            out[name] = ca.reshape(p[o : o + rows * cols], rows, cols)
            o += rows * cols
        return out
