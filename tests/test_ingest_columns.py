"""Decoded columns to the raw table's Arrow columns: the first cycle dropped, markers to nulls."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from gliderlog.ingest.columns import decoded_to_arrow

NAN = np.nan


def test_first_cycle_dropped_markers_become_nulls_and_counts_include_the_first_cycle():
    names = ["m_present_time", "x_f4", "x_i1", "x_i2", "x_first_only", "x_i1_first_only"]
    columns = [
        np.array([10.0, 11.0, 12.0, 13.0]),
        np.array([1.5, NAN, 2.5, NAN], np.float32),
        np.array([-127, 3, -127, 4], np.int8),
        np.array([7, 8, 9, 10], np.int16),
        np.array([5.0, NAN, NAN, NAN]),
        np.array([1, -127, -127, -127], np.int8),
    ]
    decoded = decoded_to_arrow(names, columns)
    table, counts = decoded.table, decoded.counts
    assert table.column_names == ["m_present_time", "x_f4", "x_i1", "x_i2"]
    assert counts.tolist() == [4, 2, 2, 4, 1, 1]
    np.testing.assert_array_equal(decoded.last, [13.0, NAN, 4, 10, NAN, -127])  # what the file's end is checked by
    assert decoded.last_unset.tolist() == [False, True, False, False, True, True]
    assert table.column("m_present_time").to_pylist() == [11.0, 12.0, 13.0]
    f4 = table.column("x_f4").to_numpy()
    assert f4.dtype == np.float32
    np.testing.assert_array_equal(f4, np.array([NAN, 2.5, NAN], np.float32))  # NaN: not updated
    assert table.column("x_i1").to_pylist() == [3, None, 4]
    assert table.column("x_i2").to_pylist() == [8, 9, 10]
    schema = table.schema
    assert [schema.field(n).nullable for n in table.column_names] == [False, False, True, False]
    assert schema.field("x_i1").type == pa.int8() and schema.field("x_i2").type == pa.int16()


def test_files_with_no_record_after_the_first_cycle_give_no_column():
    for n in (0, 1):
        decoded = decoded_to_arrow(["t", "x"], [np.full(n, 1.0), np.full(n, -127, np.int8)])
        table, counts = decoded.table, decoded.counts
        assert table.num_columns == 0 and counts.tolist() == [n, 0]
