"""Reading a deployment's flight records back: only the sensors navigation reads, same result."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from gliderlog.nav.inputs import flight_records
from gliderlog.nav.navigate import SENSORS, navigate


def _deployments(out):
    return sorted(p.parent for p in out.glob("*/raw") if any(p.glob("*.parquet")))


def test_navigation_reads_only_its_sensors_and_gets_the_same_result(real_ingest):
    """`process` reads back navigate.SENSORS only (a third of NAV_SENSORS: its memory); navigating
    those must give what navigating every NAV_SENSOR gives, tables and report, on every real
    deployment: a sensor navigation reads but SENSORS lacks would change a result here."""
    _, out = real_ingest
    deployments = _deployments(out)
    assert deployments
    for folder in deployments:
        full, used_full = flight_records(folder / "raw")
        lean, used = flight_records(folder / "raw", SENSORS)
        assert used == used_full
        assert set(lean.sensors) <= set(SENSORS) < set(full.sensors) | set(SENSORS)
        assert lean.impossible == full.impossible  # counted on every sensor read, kept or not
        a, b = navigate(full), navigate(lean)
        for name in ("fixes", "trajectory", "currents"):
            pd.testing.assert_frame_equal(getattr(a, name), getattr(b, name), check_exact=True)
        assert json.dumps(a.report, sort_keys=True, default=str) == json.dumps(b.report, sort_keys=True, default=str)


def test_a_sensor_a_log_lists_but_never_updates_holds_through_its_segment(real_ingest):
    """A binary log's table has columns only for the sensors it updated; its log lists more
    (usf-bass-2016-252-1-7.sbd: 25 listed, 6 updated, m_heading not among them). Such a sensor's
    value holds through the segment (`carried`), where one the log does not list at all does not
    (it would be the last log's value carried into one that never logged it)."""
    _, out = real_ingest
    [folder] = [d for d in _deployments(out) if d.name.startswith("usf-bass")]
    records, used = flight_records(folder / "raw")
    seg = records.segment_names.index("usf-bass-2016-252-1-7")
    assert used["usf-bass-2016-252-1-7"].endswith(".sbd.parquet")
    here = records.segment == seg
    assert here.any() and not np.isfinite(records.get("m_heading")[here]).any()  # never updated in it
    assert records.carried("m_heading")[here].all()
    assert not records.carried("sci_water_temp")[here].any()  # a sensor its log does not list
