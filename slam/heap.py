"""Hand the C heap's free pages back to the system during a long run.

The map grows by reallocation (np.concatenate per keyframe), and glibc keeps what a freed array held inside its
heap: those pages stay resident although nothing uses them. On the 10-minute laps drive the free space inside the
heap grew from 25 to 91 MiB over 2100 frames beside 106 MiB more in use (bench/map_growth.py; docs/tracker-speed.md
"Memory on a drive whose laps differ"). glibc's malloc_trim releases the free pages of every arena (madvise) and
leaves every allocation where it is.
"""
from __future__ import annotations

import ctypes
import ctypes.util


def _malloc_trim():
    """glibc's malloc_trim, or None where the C library has none (macOS, musl)."""
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c")).malloc_trim
    except (OSError, AttributeError, TypeError):
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


_TRIM = _malloc_trim()


def release_free_heap() -> bool:
    """Return the heap's free pages to the system; whether any went (False where there is no malloc_trim)."""
    return bool(_TRIM(0)) if _TRIM is not None else False
