"""Process settings for long simulations: glibc malloc thresholds and one OpenBLAS thread.

Importing jaxsph changes nothing in the process. The ``jaxsph`` command calls ``configure()``
at start-up; a script or notebook that runs long simulations can call it itself, before the
first simulation:

    import jaxsph
    jaxsph.process.configure()

What it sets:

* **malloc** (glibc only; ``tune_malloc``): XLA on CPU allocates its large per-step temporaries
  with malloc and frees them at the end of each step. With glibc's default thresholds a freed
  block above the mmap threshold goes back to the kernel and the next step page-faults it in
  again, zero-filled. Raising the mmap threshold to its 64-bit maximum (32 MiB) and the trim
  threshold to 2 GiB keeps the blocks for the next step: the full-model roller scenes run
  1.2-1.4x faster (``benchmarks/bench_allocator.py``); the process keeps its peak heap.
  ``JAXSPH_MALLOC_TUNING=0`` leaves glibc's defaults. Elsewhere (macOS, musl) it does nothing.
* **OpenBLAS threads** (``OPENBLAS_NUM_THREADS=1`` unless already set): the reduced model's
  implicit step factorises a small matrix in LAPACK each step; OpenBLAS threads then compete
  with XLA's own and, on two loaded cores, a 440 x 440 factorisation took ~800 ms instead of
  1 ms. It only takes effect if called before scipy's OpenBLAS is loaded (the first LAPACK call).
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


def configure() -> bool:
    """Apply the settings above to this process (idempotent); True if the malloc tuning took."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return tune_malloc()
