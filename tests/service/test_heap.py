"""service.heap: the workers' malloc settings keep freed memory for the next job, and ``release``
gives it back to the system."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from service import heap

pytestmark = pytest.mark.skipif(not (heap.glibc() and os.path.exists("/proc/self/statm")),
                                reason="glibc's malloc, read from /proc")

# A child with the workers' environment: 300 MB of 1 MB arrays, freed; its resident MB then, and
# after release().
CHILD = textwrap.dedent("""
    import os, numpy as np
    from service import heap
    def rss_mb():
        return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    base = rss_mb()
    arrays = [np.ones(1 << 17) for _ in range(300)]
    peak = rss_mb()
    del arrays
    kept = rss_mb()
    released = heap.release()
    print(base, peak, kept, rss_mb(), released)
""")


def test_freed_memory_is_kept_until_released() -> None:
    env = {**os.environ, **heap.MALLOC_VARIABLES}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__)))).stdout
    base, peak, kept, after, released = out.split()
    base, peak, kept, after = map(float, (base, peak, kept, after))
    assert peak - base > 250  # the arrays were resident
    assert kept - base > 250  # freed, kept for the next job (glibc's defaults give 1 MB arrays back at once)
    assert released == "True"
    assert after - base < 50  # given back
