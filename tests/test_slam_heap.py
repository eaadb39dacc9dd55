"""slam/heap.py: freed heap pages go back to the system, which keeps a long run's resident set to what it uses."""
import os

import numpy as np
import pytest

from bench.memory_growth import rss_mib
from slam import heap


@pytest.mark.skipif(heap._TRIM is None or not os.path.exists("/proc/self/status"), reason="needs glibc and /proc")
def test_freed_holes_between_live_arrays_leave_the_resident_set():
    # 64 KiB buffers come from the heap (under glibc's mmap threshold); keeping every tenth pins the heap, so the
    # freed nine tenths are holes that freeing alone leaves resident, like a map growing by reallocation
    arrays = [np.ones(8192) for _ in range(2000)]
    kept = arrays[::10]
    del arrays
    before = rss_mib(os.getpid())
    assert heap.release_free_heap()
    after = rss_mib(os.getpid())
    assert before - after > 50, (before, after)  # ~110 MiB of holes
    assert all(a.sum() == 8192 for a in kept)  # what is live stays where it is
