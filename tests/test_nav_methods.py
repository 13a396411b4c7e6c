"""gliderlog.nav.methods: the registry is the one list of navigation methods, and a method is
only a function from the stages' dataclasses to a Correction."""

import numpy as np
import pandas as pd
import pytest

from gliderlog.evaluate import known_methods
from gliderlog.nav.methods import METHODS
from gliderlog.nav.navigate import NavParams, navigate
from gliderlog.nav.stages import check_fixes, dead_reckon, find_phases
from gliderlog.simulate.mission import simulate_mission
from tests.test_nav_navigate import records_of


@pytest.fixture(scope="module")
def records():
    return records_of(simulate_mission(2, 1))


def test_every_registered_method_is_accepted_and_listed_and_no_other():
    for name in METHODS:
        assert NavParams(method=name).method == name
    assert known_methods() == list(METHODS)
    with pytest.raises(ValueError, match="linear, surface, smoother"):
        NavParams(method="kalman")


@pytest.mark.parametrize("name", list(METHODS))
def test_each_method_places_every_record_and_gives_each_dive_a_span(records, name):
    params = NavParams(method=name)
    phases = find_phases(records, params)
    fixes = check_fixes(records, phases, params)
    dr = dead_reckon(records, phases, params)
    c = METHODS[name](phases, fixes, dr, params)
    n, nd = len(records), len(phases.dives)
    assert nd > 0
    assert all(len(a) == n for a in (c.spread.lat, c.spread.lon, c.spread.source, c.pos_err_m))
    assert len(c.span_of_dive) == nd
    assert ((c.span_of_dive >= 0) & (c.span_of_dive < len(c.spread.df_e_m))).all()
    assert len(c.span_moving_s) == len(c.spread.df_e_m)
    assert np.isfinite(c.spread.lat[phases.underwater]).all()


def test_a_method_registered_in_one_line_is_what_navigate_runs(records, monkeypatch):
    calls = []

    def shifted(phases, fixes, dr, params):  # linear, with a report section of its own
        calls.append(params.method)
        c = METHODS["linear"](phases, fixes, dr, params)
        c.report = {"shifted": {"by_m": 0.0}}
        return c

    monkeypatch.setitem(METHODS, "shifted", shifted)
    res = navigate(records, NavParams(method="shifted"))
    ref = navigate(records, NavParams(method="linear"))
    assert calls == ["shifted"]
    assert "shifted" in known_methods()
    pd.testing.assert_frame_equal(res.trajectory, ref.trajectory)
    pd.testing.assert_frame_equal(res.currents, ref.currents)
    assert res.report["method"] == "shifted" and res.report["shifted"] == {"by_m": 0.0}
    assert {k: v for k, v in res.report.items() if k not in ("method", "parameters", "shifted")} == \
        {k: v for k, v in ref.report.items() if k not in ("method", "parameters")}
