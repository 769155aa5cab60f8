"""The solver workers' heap: glibc's malloc settings the server gives them, and giving freed memory
back to the system once a worker has been idle.

A long path's answer allocates hundreds of 10-30 MB arrays. From the heap, and kept there between
jobs, they cost nothing the next time; returned to the system after each job (glibc trims freed
memory at the top of the heap past its trim threshold), every job faults them in again: ~20,000 page
faults and 0.07-0.8 s of system time a 400-waypoint answer on this project's machines (measured
from the worker's /proc stat, 2026-12-25), where the answer takes 1.1-1.7 s. So the heap is
never trimmed while jobs come (a trim threshold of 4 GB, twice the workers' default address-space
limit), and ``release`` gives the freed memory back once a worker has waited
``worker_idle_release_s`` for its next job: a busy worker keeps its largest job's memory, an idle
one shrinks to its warm size. (Giving back 1.5 GB took 0.26 s: a job that arrives meanwhile waits.)
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

# Read by each worker at its start (the server sets them as defaults; an operator's own value wins).
# Arrays up to 64 MB come from the heap instead of a fresh mmap each; freed heap is not trimmed.
MALLOC_VARIABLES = {"MALLOC_MMAP_THRESHOLD_": str(64 << 20), "MALLOC_TRIM_THRESHOLD_": str(4 << 30)}


@functools.cache
def _malloc_trim():
    """glibc's malloc_trim, or None where the C library has none (musl, macOS)."""
    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError, TypeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def glibc() -> bool:
    """Whether the C library is glibc (has malloc_trim): else ``release`` does nothing."""
    return _malloc_trim() is not None


def release() -> bool:
    """Give the heap's free memory back to the system (glibc's malloc_trim(0)); whether any was.
    A no-op, False, without glibc."""
    trim = _malloc_trim()
    return bool(trim(0)) if trim is not None else False
