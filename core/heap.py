"""The C heap under the work items: freed memory kept for the next item (glibc, issue 13).

A work item allocates and frees its numpy temporaries by the hundred, 0.1–3 MB each (16 k
samples × a few tangents × 3 × 8 bytes).  glibc's ``malloc`` gives blocks of that size their
own ``mmap`` until a freed one raises its threshold, and gives the heap's top back to the
system whenever more than twice that threshold lies free there, which the end of every work
item leaves: the next item then faults every page in again, zeroed by the kernel.  How often
depends on the process's history (the largest block it happened to free).  Measured on the
interior pass (bench scene, 256², 16 spp, 1 thread): 68 000 page faults a render, a tenth of
its time in the kernel.  With the heap's thresholds fixed at what glibc's own adaptation
reaches at most (blocks up to 32 MiB from the heap, 64 MiB kept free at its top) a render
faults a few dozen pages, in 0.88× the wall time (whole processes, 6 alternated pairs).

Linux with glibc only (elsewhere nothing is done: other C libraries keep their own policy).
It is process-wide: in Blender, for Blender too — glibc's adaptation would reach the same
thresholds after one large block is freed; :func:`release` hands the free memory back to the
system after a run.
"""
from __future__ import annotations

import ctypes
import sys

#: glibc's ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: blocks up to this size come from the heap (glibc's adaptive maximum on 64-bit)
MMAP_THRESHOLD = 32 << 20
#: free memory at the heap's top kept for reuse (glibc's adaptive rule: twice the above)
TRIM_THRESHOLD = 64 << 20

_state = {"libc": None, "tuned": None}


def _glibc():
    """The process's C library when it is glibc (it has ``mallopt``), else None."""
    if _state["libc"] is None:
        lib = False
        if sys.platform.startswith("linux"):
            try:
                c = ctypes.CDLL(None)
                if hasattr(c, "gnu_get_libc_version") and hasattr(c, "mallopt") and hasattr(c, "malloc_trim"):
                    lib = c
            except OSError:
                pass
        _state["libc"] = lib
    return _state["libc"] or None


def applies() -> bool:
    """Whether this process's heap can be tuned here (Linux, glibc)."""
    return _glibc() is not None


def keep_freed_memory() -> bool:
    """Fix the heap's mmap and trim thresholds (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`)
    once per process; True when they are (Linux, glibc)."""
    if _state["tuned"] is None:
        c = _glibc()
        _state["tuned"] = bool(c) and bool(c.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) \
            and bool(c.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _state["tuned"]


def release() -> None:
    """Give the heap's free memory back to the system (``malloc_trim``: after a run, so that the
    memory kept for its work items does not stay with the process)."""
    c = _glibc()
    if c and _state["tuned"]:
        c.malloc_trim(0)
