"""TOPP-RA's two passes in compiled code: the C kernel ``_stagewise.c`` on ``stage_rows``.

``compiled_pass(data, sigma, x_start, x_end)`` gives what ``solve_on_grid`` needs, x (N+1,) and the
controllable sets K (N+1, 2) in sigma units, from the rows of every stage's LP (core.topp.constraints
.stage_rows), without toppra's solver wrapper: no per-stage Python, no constraint objects. Each stage's
LP in (u, x) is solved exactly (the admissible u at a given x form an interval whose width is concave
and piecewise linear in x; Newton's method finds the extreme x), with the steps, constants and
safeguards of core.topp.passes.reachability_pass, which stays the reference (tests/core compares
them on toppra's own constraints).

The kernel is built with the package (``pip install .``; setuptools' ext-modules, optional: without
a C compiler the install goes on). ``available()`` says whether it loaded; without it solve_on_grid
uses toppra's seidel wrapper and reachability_pass, with the same results, several times slower.
"""

from __future__ import annotations

import ctypes
import importlib.util
import logging

import numpy as np

from .constraints import GridData, stage_rows

logger = logging.getLogger(__package__)

_DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_kernel = None
_tried = False


def _load():
    """The kernel's ``topp_passes`` by ctypes from the built extension module, or None."""
    global _kernel, _tried
    if not _tried:
        _tried = True
        spec = importlib.util.find_spec(f"{__package__}._stagewise")
        if spec is None or spec.origin is None:
            logger.info("core.topp: the compiled passes are not built; toppra's seidel wrapper is used")
        else:
            try:
                fn = ctypes.CDLL(spec.origin).topp_passes
            except (OSError, AttributeError) as exc:  # built for another platform, truncated, stale
                logger.warning("core.topp: the compiled passes at %s do not load (%s); toppra's seidel "
                               "wrapper is used", spec.origin, exc)
                return None
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int, ctypes.c_int, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES,
                           ctypes.c_double, ctypes.c_double, _DOUBLES, _DOUBLES]
            _kernel = fn
    return _kernel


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
