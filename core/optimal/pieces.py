"""The path's pieces as polynomials in r, the data the NLP evaluates at its collocation points.

r is the chord length along the path (the unit core.topp solves in: |dq/dr| ~ 1); ``scale`` = R / L
is r per unit of the path parameter s. P path pieces (between consecutive knots), n joints,
D = ``DYNAMICS_DEGREE``. Per piece p:

- Taylor coefficients (P, n, 6) of q(r) about the piece's middle r_mid (exact: the pieces are of
  degree <= 5, from ``JointPath.bspline``);
- centres r_mid and half widths (P,), in r;
- the path-projected dynamics m, c, g (tau = m a + c v^2 + g, ``RobotModel.path_dynamics``, in
  N m per unit of r-acceleration, of r-speed^2, and N m), stacked (3n), fitted by polynomials of
  degree D in x = (r - r_mid) / half_width: (P, 3n, D+1);
- with a frame speed limit, the squared frame speeds per unit of r-speed |J_v(q) q'(r)|^2
  ((m/s)^2) and |J_w(q) q'(r)|^2 ((rad/s)^2), fitted the same way: (P, 2, D+1).

Pinocchio has no CasADi bindings in the pip ``pin``, hence the fits; inside a piece the path is
one polynomial, so what they fit is analytic and the fit converges fast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..paths import JointPath

DYNAMICS_DEGREE = 8  # polynomial degree of m, c, g per path piece


@dataclass(frozen=True)
class PieceData:
    """Per path piece: Taylor coefficients (P, n, 6), centres and half widths in r (P,), fits of
    m, c, g (P, 3n, D+1) and of the squared frame speeds (P, 2, D+1) (None when not needed)."""

    coeffs: np.ndarray
    centres: np.ndarray
    half: np.ndarray
    dyn: np.ndarray | None
    frame: np.ndarray | None

    @classmethod
    def along(cls, path: JointPath, scale: float, robot=None, frame_limit=None) -> PieceData:
        """The data of every piece of ``path``: m, c, g with a ``robot``, the frame speeds with a
        ``frame_limit`` (core.cartesian.FrameSpeedLimit)."""
        s0 = path.interval[0]
        return cls(
            piece_coefficients(path, scale),
            (0.5 * (path.breaks[:-1] + path.breaks[1:]) - s0) * scale,
            0.5 * np.diff(path.breaks) * scale,
            dynamics_coefficients(path, scale, robot) if robot is not None else None,
            frame_coefficients(path, scale, frame_limit) if frame_limit is not None else None,
        )

    def parameters(self, pieces: np.ndarray) -> dict[str, np.ndarray]:
        """The blocks of the parameter vector (``layout.Parameters``) that describe the pieces, for
        the piece (N, K) of every collocation point: each a matrix of the N stages' blocks side by side."""
        N, K = pieces.shape
        n, D1 = self.coeffs.shape[1], DYNAMICS_DEGREE + 1

        def blocks(per_piece, rows, cols):
            if per_piece is None:
                return np.zeros((rows, K * cols * N))
            return per_piece[pieces].transpose(2, 0, 1, 3).reshape(rows, K * cols * N)

        return {
            "coefficients": blocks(self.coeffs, n, 6),
            "centres": self.centres[pieces].T,
            "dynamics": blocks(self.dyn, 3 * n, D1),
            "half_widths": self.half[pieces].T,
            "frame": blocks(self.frame, 2, D1),
        }


def piece_coefficients(path: JointPath, scale: float) -> np.ndarray:
    """Taylor coefficients (P, n, 6) of every path piece about its middle, in r units:
    q(r) = sum_m C[p, :, m] (r - r_mid)^m on piece p (exact: the pieces are of degree <= 5)."""
    mids = 0.5 * (path.breaks[:-1] + path.breaks[1:])
    out = np.zeros((mids.size, path.dof, 6))
    fact = 1.0
    for m in range(6):  # derivatives above the path's degree are zero
        fact *= max(m, 1)
        out[:, :, m] = path(mids, m) / fact / scale**m
    return out


def dynamics_coefficients(path: JointPath, scale: float, robot) -> np.ndarray:
    """Per path piece, m, c, g (stacked, 3n) as polynomials of degree ``DYNAMICS_DEGREE`` in
    x = (r - r_mid) / half_width: coefficients (P, 3n, D+1), a least-squares fit to Pinocchio's
    path dynamics at 2 (D+1) Chebyshev points of the piece (inside a piece the path is one
    polynomial, so m, c, g are analytic there and the fit converges fast)."""
    return piece_fit(path, scale, lambda q, d1, d2: np.hstack(robot.path_dynamics(q, d1, d2)))


def frame_coefficients(path: JointPath, scale: float, frame_limit) -> np.ndarray:
    """Per path piece, the squared linear and angular speed of the limited frame per unit of
    r-speed, |J_v(q) q'(r)|^2 and |J_w(q) q'(r)|^2 (Pinocchio), fitted like ``dynamics_coefficients``:
    (P, 2, D+1). Squared, so the fit is of an analytic function even where a speed passes zero;
    the frame speeds are then sqrt(rate2) |r_dot|, an upper bound on r_dot that depends on r only."""
    return piece_fit(path, scale, lambda q, d1, d2: frame_limit.speeds(q, d1) ** 2)


def piece_fit(path: JointPath, scale: float, fn) -> np.ndarray:
    """Least-squares polynomial fit (P, m, D+1) in x = (r - r_mid) / half_width per path piece of
    ``fn(q, q'(r), q''(r)) -> (K, m)`` sampled at 2 (D+1) Chebyshev points of every piece."""
    D = DYNAMICS_DEGREE
    x = np.cos(np.pi * (np.arange(2 * (D + 1)) + 0.5) / (2 * (D + 1)))
    mids, half = 0.5 * (path.breaks[:-1] + path.breaks[1:]), 0.5 * np.diff(path.breaks)
    s = (mids[:, None] + half[:, None] * x).ravel()
    per_r = 1.0 / scale
    y = np.asarray(fn(path(s, 0), path(s, 1) * per_r, path(s, 2) * per_r**2)).reshape(mids.size, x.size, -1)
    V = np.vander(x, D + 1, increasing=True)
    return np.stack([np.linalg.lstsq(V, y[p], rcond=None)[0].T for p in range(mids.size)])
