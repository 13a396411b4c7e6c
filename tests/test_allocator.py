"""The allocator settings change what the kernel is asked for: counted in page faults of a fresh
process that makes and frees a decoded file's buffers again and again (counts, not timings)."""

import ctypes
import subprocess
import sys

import pytest

try:
    ctypes.CDLL(None).mallopt
except (OSError, AttributeError):
    pytest.skip("not glibc: its allocator's habits are left as they are", allow_module_level=True)

CHURN = r"""
import ctypes, resource, sys
from gliderlog.allocator import keep_freed_heap
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
if sys.argv[1] == "kept":
    keep_freed_heap()
size, count = 256 << 10, 80  # a file's buffers: one per sensor, 20 MiB in all


def one_file():
    blocks = [libc.malloc(size) for _ in range(count)]
    for b in blocks:
        libc.memset(b, 1, size)
    for b in blocks:
        libc.free(b)


for _ in range(2):  # the first files set glibc's own dynamic thresholds
    one_file()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(30):
    one_file()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", CHURN, mode], capture_output=True, text=True, check=True)
    return int(out.stdout)


def test_keep_freed_heap_reuses_a_freed_buffer_instead_of_faulting_in_fresh_pages():
    pages = 80 * (256 << 10) // 4096  # of one file
    default, kept = _faults("default"), _faults("kept")
    assert default > 10 * pages  # glibc's defaults: the freed heap given back, each file's pages fresh
    assert kept < pages  # kept: 30 files together fault in less than one file's pages
