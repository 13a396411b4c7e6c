"""Current fields for planning: a deployment's currents interpolated with their uncertainty, and the
analytic fields read from TOML/JSON (issue 15)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gliderlog.plan.field import AnalyticField, DataField, load_field_file


def _data_field():
    e = np.array([0.0, 4000.0, 8000.0])
    n = np.zeros(3)
    return DataField(e, n, np.array([-7200.0, -3600.0, 0.0]), np.array([0.1, 0.0, -0.1]), np.array([0.0, 0.05, 0.0]),
                     np.array([0.005, 0.005, 0.005]), length_m=1000.0, time_s=86400.0)


def test_data_field_honours_dives_and_returns_to_the_prior_far_away():
    f = _data_field()
    u, v = f.velocity(np.array([0.0, 8000.0]), np.zeros(2), 0.0)
    assert u == pytest.approx([0.1, -0.1], abs=2e-3)  # at a well-measured dive: that dive
    near = f.sigma(np.array([0.0]), np.zeros(1), 0.0)[0]
    assert near < 0.01
    u_far, v_far = f.velocity(np.array([1e6]), np.array([1e6]), 0.0)
    assert u_far[0] == pytest.approx(f.prior_u) and v_far[0] == pytest.approx(f.prior_v)
    assert f.sigma(np.array([1e6]), np.array([1e6]), 0.0)[0] == pytest.approx(f.prior_sigma)
    # a dive's influence fades with time too
    assert f.sigma(np.array([0.0]), np.zeros(1), 30 * 86400.0)[0] > 0.9 * f.prior_sigma


def test_data_field_evaluates_any_shape_at_once():
    f = _data_field()
    e = np.random.default_rng(0).uniform(0, 8000, (3, 5, 7))
    u, v = f.velocity(e, np.zeros_like(e), np.zeros_like(e))
    assert u.shape == v.shape == f.sigma(e, 0 * e, 0 * e).shape == (3, 5, 7)
    u1, _ = f.velocity(e[1, 2], np.zeros(7), np.zeros(7))
    assert np.allclose(u[1, 2], u1)


FIELD_TOML = """
sigma_mps = 0.03
origin = {lat = 36.8, lon = -122.0}

[[component]]
kind = "uniform"
u_mps = 0.05

[[component]]
kind = "gyre"
radius_m = 10000
speed_mps = 0.2
east_m = 1000
north_m = -2000

[[component]]
kind = "tidal"
v_amp_mps = 0.1
period_s = 3600
"""


def test_field_file_toml_and_json_are_the_same_field(tmp_path):
    t = tmp_path / "f.toml"
    t.write_text(FIELD_TOML)
    import tomllib

    j = tmp_path / "f.json"
    j.write_text(json.dumps(tomllib.loads(FIELD_TOML)))
    (ft, ot), (fj, oj) = load_field_file(t), load_field_file(j)
    assert ot == oj == (36.8, -122.0)
    assert not ft.steady  # the tide
    e = np.array([1000.0, 11000.0, 1000.0])
    n = np.array([-2000.0, -2000.0, 8000.0])
    for tt in (0.0, 900.0):
        assert np.allclose(ft.velocity(e, n, tt), fj.velocity(e, n, tt))
    u, v = ft.velocity(e, n, 900.0)  # a quarter period: the tide is at zero
    # at the centre only the uniform part; at R east of it the gyre turns counterclockwise (northward), 0.2 m/s
    assert u[0] == pytest.approx(0.05) and v[0] == pytest.approx(0.0, abs=1e-12)
    assert v[1] == pytest.approx(0.2) and u[1] == pytest.approx(0.05)
    assert u[2] == pytest.approx(0.05 - 0.2)  # R north of the centre: westward
    assert ft.sigma(e, n)[0] == 0.03


def test_field_file_rejects_unknown_kinds_and_empty_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[component]]\nkind = "vortex-street"\n')
    with pytest.raises(ValueError, match="unknown kind"):
        load_field_file(bad)
    empty = tmp_path / "empty.json"
    empty.write_text("{}")
    with pytest.raises(ValueError, match="no \\[\\[component\\]\\]"):
        load_field_file(empty)


def test_band_field_is_a_jet_across_its_axis():
    f = AnalyticField([{"kind": "band", "direction_deg": 0, "speed_mps": 0.3, "width_m": 500, "east_m": 100}])
    u, v = f.velocity(np.array([100.0, 600.0]), np.array([0.0, 50.0]))
    assert u == pytest.approx([0.0, 0.0], abs=1e-15)
    assert v == pytest.approx([0.3, 0.3 * math.exp(-0.5)])
