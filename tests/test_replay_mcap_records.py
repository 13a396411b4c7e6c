"""The byte-level pieces of the bulk MCAP writer against plain Python / zlib."""

import zlib

import numpy as np
import pytest

from gliderlog.replay.crc32 import crc32_combine
from gliderlog.replay.mcap_records import copy_segments


@pytest.mark.parametrize("split", [0, 1, 7, 4096, 99_999, 100_000])
def test_crc32_combine_matches_zlib_over_the_joined_bytes(split):
    data = np.random.default_rng(split).integers(0, 256, 100_000, dtype=np.uint8).tobytes()
    a, b = data[:split], data[split:]
    assert crc32_combine(zlib.crc32(a), zlib.crc32(b), len(b)) == zlib.crc32(data)


@pytest.mark.parametrize("n_lengths", [1, 3, 200])  # one length, a few classes, the byte-by-byte path
def test_copy_segments_places_every_segment(n_lengths):
    rng = np.random.default_rng(n_lengths)
    lengths = rng.integers(0, n_lengths, 500) + (1 if n_lengths == 1 else 0)
    src = rng.integers(0, 256, int(lengths.sum()) + 1000, dtype=np.uint8)
    src_at = rng.integers(0, 1000, lengths.size)
    dst_at = np.cumsum(lengths + 3) - lengths - 3  # disjoint, with gaps that must stay untouched
    dst = np.zeros(int((lengths + 3).sum()), np.uint8)
    want = dst.copy()
    for d, s, k in zip(dst_at, src_at, lengths):
        want[d:d + k] = src[s:s + k]
    copy_segments(dst, dst_at, src, src_at, lengths)
    assert np.array_equal(dst, want)
