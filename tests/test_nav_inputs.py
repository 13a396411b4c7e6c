"""Reading a deployment's flight records back: only the sensors navigation reads, same result."""

from __future__ import annotations

import json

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
