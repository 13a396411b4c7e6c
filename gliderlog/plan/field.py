"""Current fields for planning: (east, north, time) -> (u east, v north) m/s, with an uncertainty.

Positions are metres in a local east/north tangent plane (`Frame`), time is seconds since the plan's
start. Every field evaluates whole arrays at once (the route objective asks for all its sub-intervals
in one call) and says whether it is `steady` (then the objective need not iterate arrival times).

* `DataField`: a deployment's per-dive depth-averaged currents (`navigation/currents.parquet`),
  interpolated in space and time by a Gaussian kernel, as a simple optimal interpolation: each dive
  weighs kernel / err^2, and a prior (the deployment's mean current, with its spread as sigma) fills in
  where no dive is near. sigma is the posterior one: small beside well-measured dives, the prior's far away.
* Analytic components, summed (`AnalyticField`): uniform, linear (a velocity gradient: Zermelo's
  linear shear u = k y is `du_dn_per_s = k`), gyre (a Gaussian vortex), band (a Gaussian jet: head- and
  tail-currents), tidal (a spatially uniform oscillation, M2 by default). Read from TOML or JSON
  (`load_field_file`; README "Planning").
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gliderlog.nav.geodesy import enu_m_to_geodetic, geodetic_to_enu_m

__all__ = ["Frame", "AnalyticField", "DataField", "Shifted", "load_field_file", "load_currents", "M2_PERIOD_S"]

M2_PERIOD_S = 12.4206012 * 3600.0  # the principal lunar semidiurnal tide


@dataclass(frozen=True)
class Frame:
    """The local tangent plane the planner works in (degrees in, metres out)."""

    lat0_deg: float
    lon0_deg: float

    def to_enu(self, lat_deg, lon_deg):
        return geodetic_to_enu_m(lat_deg, lon_deg, self.lat0_deg, self.lon0_deg)

    def to_geodetic(self, east_m, north_m):
        return enu_m_to_geodetic(east_m, north_m, self.lat0_deg, self.lon0_deg)


# --- analytic components: each f(e, n, t) -> (u, v) -------------------------------------------------


def _uniform(c):
    u, v = float(c.get("u_mps", 0.0)), float(c.get("v_mps", 0.0))
    return lambda e, n, t: (np.full(np.shape(e), u), np.full(np.shape(e), v)), True


def _linear(c):
    u0, v0 = float(c.get("u_mps", 0.0)), float(c.get("v_mps", 0.0))
    e0, n0 = float(c.get("east_m", 0.0)), float(c.get("north_m", 0.0))
    a, b = float(c.get("du_de_per_s", 0.0)), float(c.get("du_dn_per_s", 0.0))
    p, q = float(c.get("dv_de_per_s", 0.0)), float(c.get("dv_dn_per_s", 0.0))
    return lambda e, n, t: (u0 + a * (e - e0) + b * (n - n0), v0 + p * (e - e0) + q * (n - n0)), True


def _gyre(c):
    """A Gaussian vortex: azimuthal speed `speed_mps` at `radius_m` from the centre, r/R exp((1 - r²/R²)/2)."""
    e0, n0 = float(c.get("east_m", 0.0)), float(c.get("north_m", 0.0))
    r0, vmax = float(c["radius_m"]), float(c["speed_mps"])
    sign = -1.0 if c.get("clockwise", False) else 1.0

    def f(e, n, t):
        de, dn = e - e0, n - n0
        s = sign * vmax / r0 * np.exp(0.5 * (1.0 - (de * de + dn * dn) / (r0 * r0)))
        return -s * dn, s * de  # solid-body near the centre, decaying beyond R

    return f, True


def _band(c):
    """A jet along `direction_deg` (compass, towards) with a Gaussian profile across it: `speed_mps`
    on its axis (through east_m/north_m), e-folding at `width_m`; a negative speed is a counter-current."""
    e0, n0 = float(c.get("east_m", 0.0)), float(c.get("north_m", 0.0))
    a = math.radians(float(c.get("direction_deg", 90.0)))
    ue, un = math.sin(a), math.cos(a)  # compass: 0 = north, 90 = east
    w, s = float(c["width_m"]), float(c["speed_mps"])

    def f(e, n, t):
        across = (e - e0) * un - (n - n0) * ue
        k = s * np.exp(-0.5 * (across / w) ** 2)
        return k * ue, k * un

    return f, True


def _tidal(c):
    au, av = float(c.get("u_amp_mps", 0.0)), float(c.get("v_amp_mps", 0.0))
    w = 2.0 * math.pi / float(c.get("period_s", M2_PERIOD_S))
    ph = math.radians(float(c.get("phase_deg", 0.0)))

    def f(e, n, t):
        k = np.cos(w * np.asarray(t, "float64") + ph) * np.ones(np.shape(e))
        return au * k, av * k

    return f, False


_KINDS = {"uniform": _uniform, "linear": _linear, "shear": _linear, "gyre": _gyre, "band": _band, "tidal": _tidal}


@dataclass
class AnalyticField:
    """A sum of analytic components, with one uncertainty `sigma_mps` everywhere."""

    components: list[dict]
    sigma_mps: float = 0.0
    _fns: list = field(default_factory=list, repr=False)
    steady: bool = True

    def __post_init__(self):
        for c in self.components:
            kind = str(c.get("kind", "")).lower()
            if kind not in _KINDS:
                raise ValueError(f"current field: unknown kind {kind!r}; choose from {', '.join(sorted(_KINDS))}")
            fn, steady = _KINDS[kind](c)
            self._fns.append(fn)
            self.steady &= steady

    def velocity(self, east_m, north_m, t_s=0.0):
        e, n = np.asarray(east_m, "float64"), np.asarray(north_m, "float64")
        u, v = np.zeros(e.shape), np.zeros(e.shape)
        for fn in self._fns:
            du, dv = fn(e, n, t_s)
            u, v = u + du, v + dv
        return u, v

    def sigma(self, east_m, north_m, t_s=0.0):
        return np.full(np.shape(east_m), self.sigma_mps)


@dataclass
class DataField:
    """Per-dive currents at (east, north, time) interpolated by a Gaussian kernel in space and time.

    With k_i = exp(-d_i²/2L² - dt_i²/2T²) and precision w_i = k_i / err_i², the estimate is
    (mu/s0² + Σ w_i u_i) / (1/s0² + Σ w_i) and its sigma 1/sqrt(1/s0² + Σ w_i): the prior (mu, s0) is
    the deployment's mean current and spread, so that the field returns to it, not to zero, away
    from the dives."""

    east_m: np.ndarray
    north_m: np.ndarray
    t_s: np.ndarray  # seconds since the plan's start (negative: before it)
    u_mps: np.ndarray
    v_mps: np.ndarray
    err_mps: np.ndarray
    length_m: float
    time_s: float
    steady: bool = False

    def __post_init__(self):
        self.prior_u, self.prior_v = float(np.mean(self.u_mps)), float(np.mean(self.v_mps))
        spread = float(np.sqrt(np.mean((self.u_mps - self.prior_u) ** 2 + (self.v_mps - self.prior_v) ** 2) / 2))
        self.prior_sigma = max(spread, 0.05)  # one dive alone is no measure of the spread
        self.steady = not np.isfinite(self.time_s)

    def _weights(self, e, n, t):
        e, n = np.asarray(e, "float64"), np.asarray(n, "float64")
        t = np.broadcast_to(np.asarray(t, "float64"), e.shape)
        d2 = (e[..., None] - self.east_m) ** 2 + (n[..., None] - self.north_m) ** 2
        q = d2 / (2.0 * self.length_m ** 2)
        if np.isfinite(self.time_s):
            q = q + (t[..., None] - self.t_s) ** 2 / (2.0 * self.time_s ** 2)
        return np.exp(-q) / self.err_mps ** 2  # (..., dives)

    def velocity(self, east_m, north_m, t_s=0.0):
        w = self._weights(east_m, north_m, t_s)
        p0 = 1.0 / self.prior_sigma ** 2
        total = p0 + w.sum(axis=-1)
        return (p0 * self.prior_u + w @ self.u_mps) / total, (p0 * self.prior_v + w @ self.v_mps) / total

    def sigma(self, east_m, north_m, t_s=0.0):
        w = self._weights(east_m, north_m, t_s)
        return 1.0 / np.sqrt(1.0 / self.prior_sigma ** 2 + w.sum(axis=-1))


@dataclass
class Shifted:
    """A field plus a constant correction (u, v): the current-map update of re-planning."""

    base: object
    du_mps: float
    dv_mps: float

    @property
    def steady(self):
        return self.base.steady

    def velocity(self, east_m, north_m, t_s=0.0):
        u, v = self.base.velocity(east_m, north_m, t_s)
        return u + self.du_mps, v + self.dv_mps

    def sigma(self, east_m, north_m, t_s=0.0):
        return self.base.sigma(east_m, north_m, t_s)


def load_field_file(path: Path) -> tuple[AnalyticField, tuple[float, float] | None]:
    """An analytic field from TOML or JSON: `[[component]]` tables (or one top-level `kind`),
    optional `sigma_mps` and `origin = {lat = .., lon = ..}` (the point its east_m/north_m are
    measured from; without it, the plan's start). Returns (field, origin or None)."""
    path = Path(path)
    text = path.read_text()
    doc = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    if not isinstance(doc, dict):
        raise ValueError("expected a table: [[component]] entries, sigma_mps, origin")
    comps = doc.get("component") or doc.get("components") or ([doc] if "kind" in doc else [])
    if not comps:
        raise ValueError(f"{path}: no [[component]] (uniform, linear, gyre, band, tidal)")
    if not isinstance(comps, list) or not all(isinstance(c, dict) for c in comps):
        raise ValueError("each component is a table of its kind and values")
    for k, c in enumerate(comps, 1):
        _check_component(k, c)
    origin = doc.get("origin")
    if origin:
        if not isinstance(origin, dict):
            raise ValueError("origin is {lat = .., lon = ..}")
        origin = (float(origin["lat"]), float(origin["lon"]))
        if not (abs(origin[0]) <= 90 and abs(origin[1]) <= 180):  # NaN too
            raise ValueError(f"origin {origin[0]:g}, {origin[1]:g}: latitude beyond ±90 or longitude beyond ±180")
    sigma = float(doc.get("sigma_mps", 0.0))
    if not 0 <= sigma < math.inf:
        raise ValueError(f"sigma_mps = {sigma:g}: the field's uncertainty is a finite speed, at least 0")
    return AnalyticField([dict(c) for c in comps], sigma), origin or None


_POSITIVE = ("radius_m", "width_m", "period_s")  # each a divisor
_REQUIRED = {"gyre": ("radius_m", "speed_mps"), "band": ("width_m", "speed_mps")}


def _check_component(k: int, c: dict) -> None:
    missing = [key for key in _REQUIRED.get(str(c.get("kind")), ()) if key not in c]
    if missing:
        raise ValueError(f"component {k} ({c.get('kind')}) lacks {', '.join(missing)}")
    for key, v in c.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isfinite(v):
            raise ValueError(f"component {k}: {key} = {v}: not a finite number")
    for key in _POSITIVE:
        if key in c and not (isinstance(c[key], (int, float)) and c[key] > 0):
            raise ValueError(f"component {k}: {key} = {c[key]!r}: must be above 0")


def load_currents(deployment: Path, frame: Frame, start_epoch_s: float | None = None, *,
                  length_m: float | None = None, time_s: float | None = None) -> tuple[DataField, float]:
    """The DataField of `deployment/navigation/currents.parquet` in `frame`; times relative to
    `start_epoch_s` (default: the last dive's mid-time, i.e. planning from the latest current).
    Kernel length: twice the median distance between successive dives, at least 5 km; time scale
    2 days (the currents a glider sees decorrelate over days). Returns (field, start_epoch_s)."""
    import pandas as pd

    deployment = Path(deployment)
    table = deployment / "navigation" / "currents.parquet" if deployment.is_dir() else deployment
    cur = pd.read_parquet(table)
    cur = cur[np.isfinite(cur["u_mps"]) & np.isfinite(cur["v_mps"]) & np.isfinite(cur["lat_uv"]) & np.isfinite(cur["lon_uv"])]
    if cur.empty:
        raise ValueError(f"{table}: no dive with a current and a position")
    t_epoch = cur["time_uv"].astype("int64").to_numpy() / 1e9
    if start_epoch_s is None:
        start_epoch_s = float(t_epoch.max())
    e, n = frame.to_enu(cur["lat_uv"].to_numpy(float), cur["lon_uv"].to_numpy(float))
    if length_m is None:
        step = np.hypot(np.diff(e), np.diff(n))
        length_m = max(5000.0, 2.0 * float(np.median(step))) if step.size else 5000.0
    err = cur["err_mps"].to_numpy(float)
    err = np.where(np.isfinite(err), np.maximum(err, 0.005), 0.05)  # an unknown error: a typical 5 cm/s
    f = DataField(e, n, t_epoch - start_epoch_s, cur["u_mps"].to_numpy(float), cur["v_mps"].to_numpy(float), err,
                  float(length_m), 2 * 86400.0 if time_s is None else float(time_s))
    return f, start_epoch_s
