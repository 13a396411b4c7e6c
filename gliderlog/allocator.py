"""The C allocator's and Arrow's habits that decide a derivation's peak RSS and much of its time,
set where they matter.

Navigation frees and makes per-record arrays (15.5 MiB each per 90 days) in turn; what glibc and
Arrow's pool keep of them once freed, not what is live, was a quarter of the peak. Decoding frees
and makes a file's buffers in turn; what glibc gave back of them, the next file paid for again in
page faults.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator

import pyarrow as pa


def _libc_function(name: str):
    try:
        return getattr(ctypes.CDLL(None), name)
    except (OSError, AttributeError):  # not glibc: its own allocator's habits, left as they are
        return None


_MALLOPT, _MALLOC_TRIM = _libc_function("mallopt"), _libc_function("malloc_trim")
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MAPPED_FROM_BYTES = 8 << 20
_GLIBC_MMAP_CEILING = 32 << 20  # the most glibc's own adjustment ever sets


@contextlib.contextmanager
def large_blocks_mapped() -> Iterator[None]:
    """Inside: blocks of 8 MiB and more from mmap, returned to the system when freed. glibc raises
    its mmap threshold to the largest block freed so far (up to 32 MiB): after the first
    per-record array (15.5 MiB per 90 days) is freed, the next come from the heap and what they
    leave there when freed is not returned, so navigation's peak RSS was its working set plus
    ~250 MiB of freed heap (measured, 90 days). A mapped block is paid for again in page faults
    each time it is made (navigation's temporaries: ~400k faults, 1.5-2.5 s of kernel time on 30
    days with a 1 MiB threshold); at 8 MiB the smaller blocks are reused from the heap (30 days:
    ~140k faults, +20 MiB; 90 days: navigation 15-16 s from 17-18, +5-30 MiB at 810-840 MiB,
    where 16 MiB cost +150 MiB and 32 MiB +200). After: the threshold at glibc's own ceiling,
    32 MiB, where the replay's blocks of a few MiB are reused from the heap (fresh mapped pages
    cost it 1.0-1.4 s more on 30 days, for the same peak)."""
    if _MALLOPT is not None:
        _MALLOPT(_M_MMAP_THRESHOLD, _MAPPED_FROM_BYTES)
    try:
        yield
    finally:
        if _MALLOPT is not None:
            _MALLOPT(_M_MMAP_THRESHOLD, _GLIBC_MMAP_CEILING)


def keep_freed_heap() -> None:
    """From now on in this process: blocks under 32 MiB (glibc's own ceiling) from the heap, and up
    to 64 MiB of freed heap kept for what comes next, for a process that decodes log after log.
    With glibc's defaults each file's decoding buffers went back to the system when freed and the
    next file's were fresh pages, paid for in page faults: xarray_dbd over the 30-day simulation's
    679 logs (one process) took 10.6 s, 8.5 s of it in the kernel (4.2 M faults), and takes 1.7 s
    so (27 k faults; peak RSS 154 -> 158 MiB). Either setting alone changes nothing: setting one
    stops glibc adjusting the other."""
    if _MALLOPT is not None:
        _MALLOPT(_M_MMAP_THRESHOLD, _GLIBC_MMAP_CEILING)
        _MALLOPT(_M_TRIM_THRESHOLD, 64 << 20)


def return_freed_memory() -> None:
    """What the last stage freed back to the system before the next: Arrow's pool keeps the pages
    of the Parquet columns read and written, glibc the small per-segment arrays' heap pages."""
    pa.default_memory_pool().release_unused()
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)
