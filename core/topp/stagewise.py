"""TOPP-RA's two passes in compiled code: the C kernel ``_stagewise.c`` on precomputed LP rows.

``compiled_pass(data, sigma, x_start, x_end)`` gives what ``solve_on_grid`` needs for the
Interpolation scheme, x (N+1,) and the controllable sets K (N+1, 2) in sigma units, from the rows of
every stage's LP (core.topp.constraints.stage_rows), without toppra's solver wrapper: no per-stage
Python, no constraint objects. Each stage's LP in (u, x) is solved exactly (the admissible u at a
given x form an interval whose width is concave and piecewise linear in x; Newton's method finds
the extreme x), with the steps, constants and safeguards of core.topp.passes.reachability_pass,
which stays the reference (tests/core compares them on toppra's own constraints).
``compiled_trapezoid`` solves the trapezoidal scheme with the same kernel (see there).

The kernel is built with the package (``pip install .``; setuptools' ext-modules, optional: without
a C compiler the install goes on). ``available()`` says whether it loaded; without it the solver
uses toppra's seidel wrapper and reachability_pass on the Interpolation scheme, several times slower.
"""

from __future__ import annotations

import ctypes
import logging

import numpy as np

from .. import compiled
from .constraints import GridData, node_rows, stage_rows

logger = logging.getLogger(__package__)

_DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_POINTERS = ctypes.POINTER(ctypes.c_void_p)
_kernel = None
_fill_rows = None  # the kernel's topp_node_rows
_tried = False


def _load():
    """The kernel's ``topp_passes`` by ctypes from the built extension module, or None (and its
    ``topp_node_rows`` kept aside)."""
    global _kernel, _fill_rows, _tried
    if not _tried:
        _tried = True
        library = compiled.load(f"{__package__}._stagewise", "toppra's seidel wrapper")
        if library is not None:
            try:
                fn, rows = library.topp_passes, library.topp_node_rows
            except AttributeError as exc:  # a stale build without them
                logger.warning("core.topp: the compiled passes lack a function (%s); toppra's seidel "
                               "wrapper is used", exc)
                return None
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int, ctypes.c_int, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES,
                           ctypes.c_double, ctypes.c_double, _DOUBLES, _DOUBLES]
            rows.restype = None
            rows.argtypes = [ctypes.c_int, ctypes.c_int, np.ctypeslib.ndpointer(dtype=np.intc), _POINTERS, _POINTERS,
                             _POINTERS, _POINTERS, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES]
            _kernel, _fill_rows = fn, rows
    return _kernel


def fill_node_rows(live_boxes: list, x_max: np.ndarray):
    """constraints.fill_node_rows in compiled code: the same rows, bit for bit, written point by point."""
    if _load() is None:
        raise RuntimeError("the compiled passes are not built (stagewise.available() is False)")
    boxes = [tuple(np.ascontiguousarray(v, dtype=float) for v in box) for box in live_boxes]
    n_points = x_max.size
    for a, b, c, bound in boxes:  # the kernel reads them by pointer: a wrong shape is an out-of-bounds read
        if not (a.shape == b.shape == c.shape == (n_points, bound.size) and bound.ndim == 1):
            raise ValueError(f"node row boxes must be ({n_points}, w) with bounds (w,), got {a.shape}, {b.shape}, "
                             f"{c.shape}, {bound.shape}")
    width = np.array([bound.size for *_, bound in boxes], dtype=np.intc)
    columns = 2 * int(width.sum()) + 2
    A, B, C = (np.empty((n_points, columns)) for _ in range(3))
    strength = np.empty(n_points)
    pointers = [(ctypes.c_void_p * len(boxes))(*(box[k].ctypes.data for box in boxes)) for k in range(4)]
    _fill_rows(n_points, len(boxes), width, *pointers, np.ascontiguousarray(x_max, dtype=float), A, B, C, strength)
    return A, B, C, strength


def available() -> bool:
    """Whether the compiled passes are there (else solve_on_grid falls back to toppra's wrapper)."""
    return _load() is not None


def compiled_pass(data: GridData, sigma: np.ndarray, x_start: float, x_end: float):
    """The two passes on grid ``sigma`` (N+1,) of ``data`` (made to match it), boundary squared
    speeds in sigma units: (x (N+1,) or None, K (N+1, 2)), both in sigma units; K is NaN from the
    stage where the backward pass failed."""
    kernel = _load()
    data.at(sigma)
    R = data.R
    A, B, C, x_max = stage_rows(data)
    n_stages = sigma.size - 1
    K = np.zeros((n_stages + 1, 2))
    xs = np.zeros(n_stages + 1)
    xlo = np.zeros(n_stages + 1)
    xhi = np.ascontiguousarray(x_max, float)
    deltas = np.ascontiguousarray(R * np.diff(sigma))
    status = kernel(n_stages, A.shape[1], A, B, C, xlo, xhi, deltas, x_start * R**2, x_end * R**2, K, xs)
    return (xs / R**2 if status == 0 else None), K / R**2


def compiled_trapezoid(data: GridData, sigma: np.ndarray, x_start: float, x_end: float):
    """The trapezoidal scheme on grid ``sigma`` (N+1,) of ``data`` (made to match it), boundary
    squared speeds in sigma units: (x (N+1,), u_start (N,)) in sigma units, or None if the passes
    find no solution.

    The path acceleration u is linear in s on each stage, so x_{i+1} = x_i + h_i (u_i + u_{i+1})
    (h_i the stage lengths) and the limits hold exactly at every grid point for (u_i, x_i). With
    the staggered state y_i = x_i - h_{i-1} u_i (h_{-1} = h_N = 0; y_i is x at the middle of stage
    i-1 to O(h^2)) this is TOPP-RA's own form, y_{i+1} = y_i + 2 d_i u_i with d_i = (h_{i-1} + h_i) / 2,
    and each point's rows a u + b x + c <= 0 are the rows (a + h_{i-1} b) u + b y + c <= 0 of one
    stage: the same kernel solves it, on N+1 stages whose ends are the stages' middles, and its
    greedy answer is the discrete problem's time-optimal one as in TOPP-RA. The duration converges
    at second order in h where the Interpolation scheme's constant u per stage converges at first;
    between grid points the limits hold to O(h^2), to O(h) on a stage where the optimum's path
    acceleration jumps (a switch between limits), which core.topp.adaptive.repair_stages splits.
    """
    kernel = _load()
    data.at(sigma)
    R = data.R
    A, B, C, y_max = node_rows(data, fill_node_rows)
    h = R * np.diff(sigma)
    before = np.concatenate(([0.0], h))  # h_{i-1}
    A += before[:, None] * B  # node_rows' arrays are its own, C-ordered
    delta = np.ascontiguousarray(0.5 * (before + np.concatenate((h, [0.0]))))
    n_stages = sigma.size
    K = np.zeros((n_stages + 1, 2))
    ys = np.zeros(n_stages + 1)
    y_low = np.zeros(n_stages + 1)
    status = kernel(n_stages, A.shape[1], A, B, C, y_low, np.ascontiguousarray(y_max), delta, x_start * R**2,
                    x_end * R**2, K, ys)
    if status != 0:
        return None
    u = np.diff(ys) / (2.0 * delta)
    x = np.maximum(ys[:-1] + before * u, 0.0)
    x[0], x[-1] = ys[0], ys[-1]  # the boundary speeds exactly (y_0 = x_0, y_{N+1} = x_N): rest is 0
    return x / R**2, u[:-1] / R

