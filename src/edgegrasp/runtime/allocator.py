"""glibc's allocator, tuned from Python (``mallopt`` / ``malloc_trim`` through ctypes; nothing elsewhere).

* :func:`keep_freed_memory` — large blocks reused instead of mapped afresh per call (prediction);
* :func:`limit_malloc_arenas` / :func:`release_freed_memory` — few heaps, trimmed after each answer
  (the server, whose idle memory must stay flat).

Why prediction keeps large freed blocks: glibc's malloc serves every block above its mmap threshold
(128 KiB to 32 MiB, adapting) with a fresh ``mmap`` and returns it with ``munmap`` on free, and it trims
the heap's free top above 128 KiB. A forward pass of the small model on a 1280×720 frame allocates tens
of tensors of 1–30 MB (F_ext, the window keys and values, the ViT's activations) and frees them again,
so every ``predict`` paid fresh page faults for all of that memory again. Raising both thresholds lets
freed blocks be reused by the next call: the same arithmetic (the grasps are bit-identical), ``predict``
on the shared real frame 0.26 → 0.20 s at 2 threads on a 2-core EPYC, for about 90 MB more peak memory
(docs/predict.md, "Issue 24"). This is what PyTorch's CPU performance guide gets by preloading jemalloc
or tcmalloc, done in-process with glibc's own ``mallopt``; elsewhere (macOS, musl) it does nothing.

``EDGEGRASP_KEEP_FREED_MEMORY=0`` turns it off (for a process that must give memory back between calls).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import os
import types

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD = -1
"""glibc ``mallopt`` parameter: free memory at the top of the heap kept before trimming, bytes."""
M_MMAP_THRESHOLD = -3
"""glibc ``mallopt`` parameter: blocks at least this large get their own ``mmap``, bytes."""
MMAP_THRESHOLD_BYTES = 1 << 30
"""Blocks below 1 GiB come from the heap (every tensor of a forward pass of the shipped models)."""
TRIM_THRESHOLD_BYTES = 1 << 30
"""Up to 1 GiB of freed heap stays with the process (in practice its peak working set)."""
OFF_VARIABLE = "EDGEGRASP_KEEP_FREED_MEMORY"
"""Environment variable: ``0`` leaves glibc's defaults alone."""

M_ARENA_MAX = -8
"""glibc ``mallopt`` parameter: the most heaps ("arenas") threads may open."""

_applied: bool | None = None


@functools.cache
def _libc():
    """glibc's ``mallopt`` and ``malloc_trim``, as a namespace with both (None when this is not glibc)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt, trim = libc.mallopt, libc.malloc_trim
    except (OSError, AttributeError):
        return None
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    trim.argtypes, trim.restype = (ctypes.c_size_t,), ctypes.c_int
    return types.SimpleNamespace(mallopt=mallopt, malloc_trim=trim)


def limit_malloc_arenas(arenas: int) -> bool:
    """Cap glibc's heaps at ``arenas`` for the threads that allocate from now on (call before the threads
    start). False where it does not apply: not glibc, or ``MALLOC_ARENA_MAX`` set by the user."""
    libc = _libc()
    if "MALLOC_ARENA_MAX" in os.environ or libc is None:
        return False
    return bool(libc.mallopt(M_ARENA_MAX, arenas))


def release_freed_memory() -> None:
    """Give the memory that freed arrays hold back to the system now (``malloc_trim(0)``; ~20 ms for a
    served frame's: the server runs it after each answer, so its idle RSS stays flat)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds once per process (see the module docstring).

    Returns:
        Whether the thresholds are raised in this process (False: turned off, or not glibc).
    """
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    libc = _libc()
    if os.environ.get(OFF_VARIABLE, "1") == "0" or libc is None:
        return False
    _applied = bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    log.debug("malloc thresholds raised: %s", _applied)
    return _applied
