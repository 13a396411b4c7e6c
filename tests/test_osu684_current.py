"""README, Navigation: "On osu684 our per-dive current (method `surface`) is (0.110, −0.026) m/s
against the glider's (0.110, −0.025)", from `gliderlog process` over the real osu684 files
(mousebrains__dbd2netcdf-python).

osu684 has two dives; the README's figure is dive 1's (dive 0 is (0.031, 0.033), the glider's
(0.031, 0.031)). Tolerance: 0.002 m/s on each component, against the README's three decimals."""

from __future__ import annotations

import pandas as pd
import pytest

from gliderlog.cli import main

TOL_MPS = 0.002
README_OURS = (0.110, -0.026)
README_GLIDERS = (0.110, -0.025)


@pytest.fixture(scope="module")
def osu684_currents(real_logs, surface_pipeline, tmp_path_factory) -> pd.DataFrame:
    """With method `surface`, the glider's own computation (DR, then the discrepancy over the
    underwater time) done our way; the default smoother on two dives holds its calibration at 0."""
    out = tmp_path_factory.mktemp("osu684")
    assert main(["process", str(real_logs / "mousebrains__dbd2netcdf-python"), "--out", str(out), "--pipeline",
                 str(surface_pipeline), "--quiet"]) == 1  # 01330005.tcd
    [deployment] = [d for d in out.iterdir() if d.name.startswith("osu684")]
    currents = pd.read_parquet(deployment / "navigation" / "currents.parquet")
    assert currents["dive"].tolist() == [0, 1]
    return currents.set_index("dive")


def test_our_osu684_current_is_the_readme_figure(osu684_currents):
    u, v = osu684_currents.loc[1, ["u_mps", "v_mps"]]
    assert abs(u - README_OURS[0]) <= TOL_MPS and abs(v - README_OURS[1]) <= TOL_MPS, (u, v)


def test_the_gliders_own_osu684_current_is_the_readme_figure(osu684_currents):
    u, v = osu684_currents.loc[1, ["glider_u_mps", "glider_v_mps"]]
    assert abs(u - README_GLIDERS[0]) <= TOL_MPS and abs(v - README_GLIDERS[1]) <= TOL_MPS, (u, v)


@pytest.mark.parametrize("dive", [0, 1])
def test_our_osu684_current_agrees_with_the_gliders(osu684_currents, dive):
    """Both of osu684's dives: ours within 0.002 m/s of the glider's m_water_vx/vy (in true axes) on
    each component (measured: 0.0009, 0.0018 on dive 0; 0.0001, 0.0007 on dive 1)."""
    c = osu684_currents.loc[dive]
    du, dv = c["u_mps"] - c["glider_u_mps"], c["v_mps"] - c["glider_v_mps"]
    assert abs(du) <= TOL_MPS and abs(dv) <= TOL_MPS, (du, dv)
