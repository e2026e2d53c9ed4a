"""glibc malloc settings that stop XLA's CPU buffers from being handed back to the kernel each step.

XLA on CPU allocates its large temporaries (neighbour-pair arrays, per-pair kernel values) with
malloc for every step of a scanned loop and frees them at its end. glibc serves a block above
its mmap threshold (dynamic, 128 KiB to 32 MiB) with a fresh mmap, and returns freed memory at
the top of the heap once more than the trim threshold is free; either way the next step touches
new pages, and the kernel zero-fills each one on a page fault.

Measured (``benchmarks/bench_allocator.py``, ``results_allocator_cpu.json``; fresh processes on
one core of the 2-core CI-like machine, default and tuned alternating, identical positions
after the timed steps): the full-model roller pair of fig8b (a = 3 dx, 11,340 particles)
from 14,086 to 314 minor page faults a step, kernel time from 3.0-3.5 s to 0.06 s per 100
steps, 1.25-1.37x the steps per second; the 220-roller scene (40,768 particles) 62,915 ->
34,210 faults a step, 1.16-1.24x; the fluid-only 3D box (39,304 particles) unchanged (1.00x):
its buffers are above the 32 MiB cap, which glibc always maps fresh.

``tune_malloc`` raises the mmap threshold to its 64-bit maximum (32 MiB) and the trim threshold
to 2 GiB, so a freed block is kept for the next step's malloc. It is called once when jaxsph is
imported (``jaxsph/__init__.py``); the process then keeps its peak heap instead of returning it.
Set ``JAXSPH_MALLOC_TUNING=0`` in the environment to leave glibc's defaults. On a platform
without glibc (macOS, musl) it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc <malloc.h>
MMAP_THRESHOLD = 32 * 1024 * 1024  # glibc's largest allowed on 64-bit (HEAP_MAX_SIZE / 2)
TRIM_THRESHOLD = 2**31 - 1  # mallopt takes an int

_applied = None


def tune_malloc() -> bool:
    """Apply the settings once per process; True if glibc accepted both (idempotent)."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if os.environ.get("JAXSPH_MALLOC_TUNING", "1").strip() == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # glibc only: musl's mallopt is a no-op
    except (OSError, AttributeError):
        return False
    libc.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    _applied = bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) & bool(libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _applied
