"""Keep large CPU allocations in the process instead of handing them back to the system after every call.

Why: glibc's malloc serves every block above its mmap threshold (128 KiB to 32 MiB, adapting) with a
fresh ``mmap`` and returns it with ``munmap`` on free, and it trims the heap's free top above 128 KiB.
A forward pass of the small model on a 1280×720 frame allocates tens of tensors of 1–30 MB (F_ext, the
window keys and values, the ViT's activations) and frees them again, so every ``predict`` paid for
hundreds of thousands of fresh page faults. Raising both thresholds lets freed blocks be reused by the
next call: the same arithmetic (the grasps are bit-identical), ``predict`` on the shared real frame
0.26 → 0.20 s at 2 threads on a 2-core EPYC, for about 90 MB more peak memory (docs/serve.md). This is
what PyTorch's CPU performance guide gets by preloading jemalloc or tcmalloc, done in-process with
glibc's own ``mallopt``; elsewhere (macOS, musl) it does nothing.

``EDGEGRASP_KEEP_FREED_MEMORY=0`` turns it off (for a process that must give memory back between calls).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os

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

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds once per process (see the module docstring).

    Returns:
        Whether the thresholds are raised in this process (False: turned off, or not glibc).
    """
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if os.environ.get(OFF_VARIABLE, "1") == "0":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc: nothing to tune
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _applied = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    log.debug("malloc thresholds raised: %s", _applied)
    return _applied
