"""Keeping a long run's resident memory near its live data (glibc's allocator; elsewhere nothing is done).

glibc's malloc keeps freed heap memory for reuse, and gives each thread
that allocates an arena of its own, which fragment: over a 200-frame
512 x 512 track with 64 particles the resident memory grew by about
0.7 MB a frame while the live data grew by 0.5 MB, and the peak was
about 40 MB above what the run held.  Measured with
``benchmarks/speed.py --memory`` (one run each, same machine): peak
636 MB as it was, 607 MB with ``malloc_trim(0)`` after every frame, 594 MB
with one arena as well, at the same tracking time (82 s against 76-95 s
between runs).  The worker threads allocate a few dozen arrays per
particle against milliseconds of work, so one arena costs them nothing
measurable.  Both settings are the process's: a program that embeds pfseg
and tracks gets them too (they change no value, only where memory goes).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import lru_cache

# mallopt's parameter number for the maximum number of arenas (glibc's malloc.h)
M_ARENA_MAX = -8


@lru_cache(maxsize=1)
def _libc():
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
    except OSError:
        return None
    if libc is None or not hasattr(libc, "malloc_trim") or not hasattr(libc, "mallopt"):
        return None
    libc.mallopt.argtypes, libc.mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    libc.malloc_trim.argtypes, libc.malloc_trim.restype = [ctypes.c_size_t], ctypes.c_int
    return libc


def use_one_arena() -> None:
    """Let every thread allocate from one arena (call before the worker threads start)."""
    libc = _libc()
    if libc is not None:
        libc.mallopt(M_ARENA_MAX, 1)


def release_freed() -> bool:
    """Return freed heap memory to the system, also the free pages inside the heap; True if some was."""
    libc = _libc()
    return bool(libc.malloc_trim(0)) if libc is not None else False
