"""The package's optional C kernels, loaded by ctypes from their built extension modules.

``pip install .`` builds them (setuptools' ext-modules, optional: without a C compiler the install
goes on); each user keeps a Python path that gives the same results, more slowly.
"""

from __future__ import annotations

import ctypes
import importlib.util
import logging

logger = logging.getLogger(__package__)


def load(module: str, fallback: str) -> ctypes.CDLL | None:
    """The shared library of the extension ``module`` (dotted name), or None where it is not built
    or does not load (built for another platform, truncated, stale); ``fallback`` names what is used
    instead, for the log."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        logger.info("%s is not built; %s is used", module, fallback)
        return None
    try:
        return ctypes.CDLL(spec.origin)
    except OSError as exc:
        logger.warning("%s at %s does not load (%s); %s is used", module, spec.origin, exc, fallback)
        return None
