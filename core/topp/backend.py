"""toppra, the solver back-end, imported on first use rather than with core.topp.

``import toppra`` pulls in matplotlib, which no solve needs; a process that never solves a
time-optimal problem never pays for it, and a worker that will calls ``load_backend`` at start-up.
"""

from __future__ import annotations


def load_backend():
    """Import toppra, its algorithms and constraints, and return the ``toppra`` module.

    Cheap after the first call. service.jobs.warm_up calls it in each worker process so that the
    first request does not pay for the import.
    """
    import toppra  # noqa: F401  (imported lazily: it pulls in matplotlib)
    import toppra.algorithm
    import toppra.constraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate  # noqa: F401

    return toppra
