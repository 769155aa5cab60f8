"""The path-projected dynamics between points of a path where they are known.

Along a path q(s) the joint torques are tau = m(s) s_ddot + c(s) s_dot^2 + g(s) (core.robots'
``path_dynamics``: m = M(q) q', c = M(q) q'' + C(q, q') q', g the gravity torques), exactly. Where
m, c, g are known at a grid of path positions, ``DynamicsBetween`` gives them (and the torques) in
between without RNEA, with an estimate of the interpolation's error: core.topp's repair check and
core.verify's dense check of a path-following trajectory read their many samples per stage that way.
"""

from __future__ import annotations

import ctypes
import logging

import numpy as np

from .compiled import load as load_kernel

logger = logging.getLogger(__name__)

INTERPOLATION_ERROR = 1e-5  # of a torque limit: a stage whose estimated error is larger is read by RNEA
# x the Newton form's next term, the estimate of the error: at 2 the error reached 4.3x the
# estimate at a blend's end on a coarse grid, at 4 1.9x on a grid of uneven stages (a reviewer's)
ERROR_FACTOR = 8.0


class DynamicsBetween:
    """The path dynamics ``dyn`` = (m, c, g), each (N+1, n), known at the sorted path positions
    ``nodes`` (N+1,), between them, in each of ``stages`` (S,) (stage i from node i to i+1): the
    cubic through four nodes of the stage's piece of the path (between consecutive ``breaks``, the
    path's piece boundaries in the nodes' units): the stage's ends and a neighbour either side,
    shifted to stay inside the piece. Its error is estimated as ERROR_FACTOR x the next term of its
    Newton form through a fifth node, |f[x_0, ..., x_4]| max |prod_k (s - x_k)| over the stage.
    Inside a piece the path is a polynomial and m, c, g are smooth in (q, q', q''), so on the fine
    grids of long paths the error is at rounding level. ``usable`` (S,) marks the stages that have
    the five nodes (none where a break lies inside the stage, as on a caller's grid). A node at one
    of ``corners`` (where q' steps) holds the values of the piece after it, so it is no node of the
    piece before (whose last stage is then not usable)."""

    def __init__(self, nodes: np.ndarray, dyn, breaks: np.ndarray, stages: np.ndarray,
                 corners: np.ndarray | None = None) -> None:
        inner = breaks[(breaks > nodes[0]) & (breaks < nodes[-1])]
        bounds = np.concatenate(([nodes[0]], inner, [nodes[-1]]))
        lo, hi = nodes[stages], nodes[stages + 1]
        piece = np.minimum(np.searchsorted(bounds, lo, side="right") - 1, bounds.size - 2)
        first = np.searchsorted(nodes, bounds[piece], side="left")
        last = np.searchsorted(nodes, bounds[piece + 1], side="right") - 1
        if corners is not None and corners.size:
            last -= np.isin(bounds[piece + 1], corners) & (nodes[last] == bounds[piece + 1])
        self.usable = (hi <= bounds[piece + 1]) & (stages + 1 <= last) & (last - first >= 4)
        self._slot = np.cumsum(self.usable) - 1  # a usable stage's row in the tables below
        i, first, last = stages[self.usable], first[self.usable], last[self.usable]
        self._start = np.clip(i - 1, first, last - 3)  # the cubic's nodes: start .. start + 3
        self._nodes, self._n = np.ascontiguousarray(nodes, dtype=float), dyn[0].shape[1]
        # The divided differences f[x_j, ..., x_j+k] of m, c, g over all nodes, k = 0..4 (those
        # across a break are not used)
        self._table = [np.ascontiguousarray(np.concatenate(dyn, axis=1), dtype=float)]  # (N+1, 3n), C order
        with np.errstate(divide="ignore", invalid="ignore"):  # repeated nodes: a NaN error, so RNEA
            for k in range(1, 5):
                self._table.append(np.diff(self._table[-1], axis=0) / (nodes[k:] - nodes[:-k])[:, None])
        # Where the next term's five nodes start: a fifth after the four, or before them where the piece ends
        next_term = np.where(self._start + 4 <= last, self._start, self._start - 1)
        # |prod_k (s - x_k)| on the stage [x_i, x_i+1]: at most h^2 / 4 for its own ends, and the
        # distance to the stage's far end for the two others
        a, b = nodes[i], nodes[i + 1]
        near = np.where(self._start == i, self._start + 2, self._start)  # the node before or after i, i+1
        other = np.where(self._start == i - 2, i - 1, np.where(self._start == i, i + 3, i + 2))
        far = [np.maximum(np.abs(nodes[p] - a), np.abs(nodes[p] - b)) for p in (near, other)]
        product = (b - a) ** 2 / 4.0 * far[0] * far[1]
        with np.errstate(invalid="ignore"):
            self._error = ERROR_FACTOR * np.abs(self._table[4][next_term]) * product[:, None]  # of m, c, g (U, 3n)

    def error(self, u_max: np.ndarray, x_max: np.ndarray) -> np.ndarray:
        """The estimated bound (S, n) on the error of ``torques`` in each stage (0 where not
        usable), for |u| <= ``u_max`` and 0 <= x <= ``x_max`` (S,) on it."""
        n, use = self._n, self.usable
        e = self._error
        out = np.zeros((use.size, n))
        out[use] = e[:, :n] * u_max[use, None] + e[:, n : 2 * n] * x_max[use, None] + e[:, 2 * n :]
        return out

    def torques(self, which: np.ndarray, at: np.ndarray, x: np.ndarray, u: np.ndarray,
                compiled: bool = True) -> np.ndarray:
        """Torques m u + c x + g (K, n) at positions ``at`` (K,) inside the usable stages ``which``
        (K,) (indices into ``stages``), for squared path speeds ``x`` and path accelerations ``u``
        (K,) there, in the nodes' units. By the C kernel (core/_dynamics.c) where it is built and
        ``compiled``, else by numpy: the same values to rounding."""
        if not self.usable[which].all():
            raise ValueError("torques between nodes asked of a stage without its five nodes (see usable)")
        n, nodes = self._n, self._nodes
        at, x, u = (np.ascontiguousarray(v, dtype=float) for v in (at, x, u))
        if not at.shape == x.shape == u.shape == which.shape:  # the kernel reads them by pointer
            raise ValueError(f"need which, at, x, u of one shape (K,), got {which.shape}, {at.shape}, {x.shape}, "
                             f"{u.shape}")
        tau = np.empty((which.size, n))
        kernel = _cubic_torques() if compiled else None
        if kernel is not None:
            start = np.ascontiguousarray(self._start[self._slot[which]], dtype=np.int64)
            kernel(which.size, n, start, nodes, *self._table[:4], at, x, u, tau)
            return tau
        for block in _blocks(which.size):
            start = self._start[self._slot[which[block]]]
            a0, a1, a2, a3 = (t[start] for t in self._table[:4])
            w = [(at[block] - nodes[start + k])[:, None] for k in range(3)]
            value = a0 + w[0] * (a1 + w[1] * (a2 + w[2] * a3))
            tau[block] = value[:, :n] * u[block, None] + value[:, n : 2 * n] * x[block, None] + value[:, 2 * n :]
        return tau


BLOCK = 2048  # rows at a time: small arrays are reused by the allocator, fresh large ones page-fault
_DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_kernel = None
_tried = False


def _cubic_torques():
    """The C kernel's ``cubic_torques`` (core/_dynamics.c), or None where it is not built."""
    global _kernel, _tried
    if not _tried:
        _tried = True
        library = load_kernel(f"{__package__}._dynamics", "numpy")
        fn = getattr(library, "cubic_torques", None) if library is not None else None
        if library is not None and fn is None:
            logger.warning("core._dynamics has no cubic_torques (a stale build?); numpy is used")
        if fn is not None:
            fn.restype = None
            fn.argtypes = [ctypes.c_int, ctypes.c_int, np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS"),
                           *[_DOUBLES] * 9]
            _kernel = fn
    return _kernel


def compiled_available() -> bool:
    """Whether ``DynamicsBetween.torques`` runs compiled (else numpy)."""
    return _cubic_torques() is not None


def _blocks(size: int):
    return (slice(start, start + BLOCK) for start in range(0, size, BLOCK))
