"""Piecewise-polynomial joint trajectories: the Trajectory type of every classical profile.

A ``PiecewisePolynomial`` holds breakpoints ``breaks`` (M+1,) in s, strictly increasing from 0 to
the duration, and ``coefficients`` (M, n_joints, degree+1): on piece i, joint j moves as
q_j(t) = sum_p coefficients[i, j, p] (t - breaks[i])^p (ascending powers, local time from the
piece's start; rad or m, s).

Profiles are built one joint at a time (``JointPieces``: each joint's own phase boundaries) and
merged onto the union of all joints' breakpoints, so one piece is smooth for every joint and
``breakpoints()`` gives ``core.verify.check`` every phase of every joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from ..trajectory import Samples, Trajectory


class PiecewisePolynomial(Trajectory):
    """q(t) given by polynomial pieces; see the module docstring."""

    def __init__(self, breaks: np.ndarray, coefficients: np.ndarray) -> None:
        breaks = np.asarray(breaks, float)
        coefficients = np.ascontiguousarray(coefficients, float)  # (also what orjson can encode)
        if coefficients.ndim != 3 or coefficients.shape[0] != breaks.size - 1 or breaks.size < 2:
            raise ValueError("coefficients must have shape (pieces, joints, degree+1) with pieces = breaks - 1")
        if np.any(np.diff(breaks) <= 0):
            raise ValueError("breakpoints must be strictly increasing")
        self.breaks = breaks
        self.coefficients = coefficients
        self.duration = float(breaks[-1] - breaks[0])
        self.dof = coefficients.shape[1]
        self.degree = coefficients.shape[2] - 1
        # coefficients of the derivatives 0..3, each (M, n, degree+1), padded with zeros
        powers = np.arange(self.degree + 1)
        derivs = [coefficients]
        for _ in range(3):
            c = derivs[-1]
            d = np.zeros_like(c)
            d[..., :-1] = c[..., 1:] * powers[1:]
            derivs.append(d)
        self._derivatives = derivs

    def evaluate(self, t: np.ndarray, jerk: bool = True) -> Samples:
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, self.breaks.size - 2)
        tau = t - self.breaks[i]
        tau_pow = tau[:, None] ** np.arange(self.degree + 1)  # (K, d+1)
        values = [np.einsum("kjp,kp->kj", d[i], tau_pow) for d in self._derivatives[: 4 if jerk else 3]]
        jerks = values[3] if jerk else np.full_like(values[0], np.nan)
        return Samples(time=t, positions=values[0], velocities=values[1], accelerations=values[2], jerks=jerks)

    def breakpoints(self) -> np.ndarray:
        return self.breaks

    def peaks(self, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the ``order``-th derivative (1..3) can peak, exactly: on every piece and joint, both
        ends of the piece (the left limit too) and the real roots inside it of the next derivative.
        Returns times (P,) s, joints (P,) and the derivative's values (P,) there: none where the
        derivative is linear in every piece (its extremes are the piece ends, which the dense check
        samples on both sides)."""
        c = self._derivatives[order]  # (M, n, d+1)
        M, n, width = c.shape
        if self.degree - order < 2:
            return np.zeros(0), np.zeros(0, int), np.zeros(0)
        h = np.diff(self.breaks)
        starts = np.broadcast_to(self.breaks[:-1, None], (M, n))
        joints = np.broadcast_to(np.arange(n), (M, n))
        at_end = np.einsum("mjp,mp->mj", c, h[:, None] ** np.arange(width))  # left limits
        times, joint, values = [starts.ravel(), (starts + h[:, None]).ravel()], [joints.ravel()] * 2, [
            c[..., 0].ravel(), at_end.ravel()]
        following = c[..., 1:] * np.arange(1, width)  # the next derivative, (M, n, d)
        if following.any():
            row, tau = _real_parts_of_roots(following.reshape(M * n, width - 1))
            piece, j = row // n, row % n
            inside = (tau > 0) & (tau < h[piece])
            piece, j, tau = piece[inside], j[inside], tau[inside]
            times.append(self.breaks[piece] + tau)
            joint.append(j)
            values.append(np.einsum("kp,kp->k", c[piece, j], tau[:, None] ** np.arange(width)))
        return np.concatenate(times), np.concatenate(joint), np.concatenate(values)


def _real_parts_of_roots(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row indices and real parts of the roots of the polynomials ``rows`` (R, w), ascending
    coefficients, by companion-matrix eigenvalues per degree (complex roots only add candidates)."""
    nonzero = rows != 0
    degree = np.where(nonzero.any(axis=1), rows.shape[1] - 1 - np.argmax(nonzero[:, ::-1], axis=1), 0)
    out_rows, out_roots = [], []
    for m in range(1, rows.shape[1]):
        sel = np.flatnonzero(degree == m)
        if sel.size == 0:
            continue
        with np.errstate(all="ignore"):
            monic = rows[sel, :m] / rows[sel, m : m + 1]  # (S, m): a_0 .. a_{m-1} of x^m + ...
        finite = np.isfinite(monic).all(axis=1)  # a leading coefficient ~ 1e-300: roots far outside
        sel, monic = sel[finite], monic[finite]
        if sel.size == 0:
            continue
        companion = np.zeros((sel.size, m, m))
        companion[:, 1:, :-1] = np.eye(m - 1)
        companion[:, :, -1] = -monic
        roots = np.linalg.eigvals(companion).real  # (S, m)
        out_rows.append(np.repeat(sel, m))
        out_roots.append(roots.ravel())
    if not out_rows:
        return np.zeros(0, int), np.zeros(0)
    rows_, roots_ = np.concatenate(out_rows), np.concatenate(out_roots)
    finite = np.isfinite(roots_)
    return rows_[finite], roots_[finite]


def taylor_shift(c: np.ndarray, h: np.ndarray | float) -> np.ndarray:
    """Ascending coefficients (M, d+1) of p(tau + h) given those (M, d+1) of p(tau); h (M,) or scalar."""
    h = np.asarray(h, float)
    d = c.shape[-1] - 1
    out = np.zeros_like(c)
    for m in range(d + 1):
        for k in range(m, d + 1):
            out[..., m] += c[..., k] * comb(k, m) * h ** (k - m)
    return out


@dataclass
class JointPieces:
    """One joint's own pieces: ``breaks`` (m+1,) from 0 to the duration, ``coefficients`` (m, d+1)."""

    breaks: np.ndarray
    coefficients: np.ndarray

    @classmethod
    def from_lists(cls, starts: list[float], coefficients: list[list[float]], end: float) -> JointPieces:
        """Pieces starting at ``starts`` (the last one ending at ``end``); empty pieces dropped."""
        starts_ = np.asarray(starts + [end], float)
        # only empty pieces go: a piece of 1e-13 s may still change the velocity by a finite amount
        keep = np.diff(starts_) > 0
        if not keep.any():
            keep[-1] = True
        breaks = np.concatenate((starts_[:-1][keep], [end]))
        return cls(breaks, np.asarray(coefficients, float)[keep])


def merge(joints: list[JointPieces], degree: int) -> PiecewisePolynomial:
    """One PiecewisePolynomial on the union of the joints' breakpoints (see the module docstring)."""
    union = np.unique(np.concatenate([j.breaks for j in joints]))  # near-equal times stay: tiny pieces are exact
    if union.size < 2:
        raise ValueError("a trajectory needs a positive duration")
    starts, mids = union[:-1], 0.5 * (union[:-1] + union[1:])
    coefficients = np.zeros((starts.size, len(joints), degree + 1))
    for j, joint in enumerate(joints):
        c = np.zeros((joint.coefficients.shape[0], degree + 1))
        c[:, : joint.coefficients.shape[1]] = joint.coefficients
        own = np.clip(np.searchsorted(joint.breaks, mids, side="right") - 1, 0, joint.breaks.size - 2)
        coefficients[:, j] = taylor_shift(c[own], starts - joint.breaks[own])
    return PiecewisePolynomial(union, coefficients)


def hermite(durations: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Ascending coefficients (S, n, 2m) of the polynomials of degree 2m-1 over [0, durations[s]]
    with the derivatives 0..m-1 ``left`` (S, n, m) at 0 and ``right`` (S, n, m) at the duration.

    Solved in normalised time u = t / T (the r-th derivative scales by T^r), so the linear system
    is the same well-conditioned one for every duration.
    """
    T = np.asarray(durations, float)[:, None, None]
    left, right = np.asarray(left, float), np.asarray(right, float)
    m = left.shape[-1]
    deg = 2 * m - 1
    A = np.zeros((2 * m, 2 * m))
    for r in range(m):  # row r: r-th derivative at u = 0; row m + r: at u = 1
        for p in range(r, deg + 1):
            f = float(np.prod(np.arange(p - r + 1, p + 1)))  # p! / (p - r)!
            if p == r:
                A[r, p] = f
            A[m + r, p] = f
    scale = T ** np.arange(m)  # (S, 1, m)
    b = np.concatenate((left * scale, right * scale), axis=-1)  # (S, n, 2m)
    unit = np.linalg.solve(A, b.reshape(-1, 2 * m).T).T.reshape(b.shape)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return np.ascontiguousarray(unit / T ** np.arange(deg + 1))
