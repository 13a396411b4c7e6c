"""The simulator's ocean: a current field, a sea floor and a water-column profile.

All functions are vectorised over numpy arrays and pure (the random draws happen once, in the
constructors, from the caller's Generator). Positions are metres east/north of the deployment
start (the truth ENU frame), depth in metres (positive down), time in Unix seconds. Currents are
in **true** axes: u eastward, v northward, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

M2_PERIOD_S = 12.4206012 * 3600.0
OMEGA_M2 = 2.0 * np.pi / M2_PERIOD_S


@dataclass(frozen=True)
class CurrentField:
    """Mean flow with depth shear + M2 tide (barotropic ellipse and a baroclinic part that
    reverses sign below `bc_node_m`) + a slowly rotating low-frequency part + gentle horizontal
    gradients (sinusoids of tens of km). `uniform=True` makes it the constant `mean_surf`."""

    t0: float
    mean_surf: tuple[float, float]
    mean_deep: tuple[float, float] = (0.0, 0.0)
    shear_scale_m: float = 250.0
    m2_major: float = 0.0
    m2_minor: float = 0.0
    m2_orient: float = 0.0
    m2_phase: float = 0.0
    bc_amp: float = 0.0
    bc_orient: float = 0.0
    bc_phase: float = 0.0
    bc_node_m: float = 300.0
    slow_amp: float = 0.0
    slow_period_s: float = 4.0 * 86400.0
    slow_phase: float = 0.0
    grad_amp: float = 0.0
    grad_wavelength_m: tuple[float, float] = (60e3, 80e3)
    grad_phase: tuple[float, float] = (0.0, 0.0)
    uniform: bool = False

    @classmethod
    def constant(cls, u: float, v: float, t0: float = 0.0) -> "CurrentField":
        return cls(t0=t0, mean_surf=(float(u), float(v)), uniform=True)

    @classmethod
    def random(cls, rng: np.random.Generator, t0: float, scale: float = 1.0) -> "CurrentField":
        """A plausible shelf-slope current: ~0.06-0.12 m/s mean at the surface decaying to about
        a third at depth, a 3-5 cm/s M2 ellipse, 2 cm/s baroclinic tide, 2 cm/s slow variation and
        +-3 cm/s gradients over 60-80 km wavelengths. `scale` multiplies every amplitude."""
        th = rng.uniform(0, 2 * np.pi)
        mag = rng.uniform(0.06, 0.12) * scale
        th_d = th + rng.uniform(-0.8, 0.8)
        mag_d = mag * rng.uniform(0.2, 0.45)
        return cls(
            t0=t0,
            mean_surf=(mag * np.sin(th), mag * np.cos(th)),
            mean_deep=(mag_d * np.sin(th_d), mag_d * np.cos(th_d)),
            shear_scale_m=rng.uniform(150.0, 350.0),
            m2_major=rng.uniform(0.03, 0.05) * scale,
            m2_minor=rng.uniform(0.01, 0.02) * scale,
            m2_orient=rng.uniform(0, np.pi),
            m2_phase=rng.uniform(0, 2 * np.pi),
            bc_amp=rng.uniform(0.01, 0.025) * scale,
            bc_orient=rng.uniform(0, np.pi),
            bc_phase=rng.uniform(0, 2 * np.pi),
            bc_node_m=rng.uniform(200.0, 400.0),
            slow_amp=rng.uniform(0.01, 0.025) * scale,
            slow_period_s=rng.uniform(3.0, 6.0) * 86400.0,
            slow_phase=rng.uniform(0, 2 * np.pi),
            grad_amp=rng.uniform(0.02, 0.035) * scale,
            grad_wavelength_m=(rng.uniform(50e3, 80e3), rng.uniform(60e3, 90e3)),
            grad_phase=(rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)),
        )

    def __call__(self, t, east, north, depth) -> tuple[np.ndarray, np.ndarray]:
        t, east, north, depth = np.broadcast_arrays(
            np.asarray(t, float), np.asarray(east, float), np.asarray(north, float), np.asarray(depth, float)
        )
        if self.uniform:
            return np.full(t.shape, self.mean_surf[0]), np.full(t.shape, self.mean_surf[1])
        z = np.clip(depth, 0.0, None)
        decay = np.exp(-z / self.shear_scale_m)
        u = self.mean_deep[0] + (self.mean_surf[0] - self.mean_deep[0]) * decay
        v = self.mean_deep[1] + (self.mean_surf[1] - self.mean_deep[1]) * decay
        ph = OMEGA_M2 * (t - self.t0)
        a = self.m2_major * np.cos(ph - self.m2_phase)
        b = self.m2_minor * np.sin(ph - self.m2_phase)
        co, so = np.cos(self.m2_orient), np.sin(self.m2_orient)
        u = u + a * co - b * so
        v = v + a * so + b * co
        mode = np.cos(np.pi * np.clip(z / (2.0 * self.bc_node_m), 0.0, 1.0))  # +1 at surface, -1 deep
        bc = self.bc_amp * mode * np.cos(ph - self.bc_phase)
        u = u + bc * np.cos(self.bc_orient)
        v = v + bc * np.sin(self.bc_orient)
        sp = 2 * np.pi * (t - self.t0) / self.slow_period_s + self.slow_phase
        u = u + self.slow_amp * np.cos(sp)
        v = v + self.slow_amp * np.sin(sp)
        u = u + self.grad_amp * np.sin(2 * np.pi * north / self.grad_wavelength_m[0] + self.grad_phase[0])
        v = v + self.grad_amp * np.sin(2 * np.pi * east / self.grad_wavelength_m[1] + self.grad_phase[1])
        return u, v


@dataclass(frozen=True)
class Seafloor:
    """Water depth (m): `base_m` +- `amp_m` in a gentle egg-crate of tens of km."""

    base_m: float = 800.0
    amp_m: float = 350.0
    wavelength_m: tuple[float, float] = (70e3, 90e3)
    phase: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def random(cls, rng: np.random.Generator, base_m: float = 800.0, amp_m: float = 350.0) -> "Seafloor":
        return cls(base_m, amp_m, (rng.uniform(50e3, 90e3), rng.uniform(60e3, 110e3)),
                   (rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)))

    def __call__(self, east, north) -> np.ndarray:
        east, north = np.asarray(east, float), np.asarray(north, float)
        return self.base_m + self.amp_m * (
            np.sin(2 * np.pi * east / self.wavelength_m[0] + self.phase[0])
            * np.cos(2 * np.pi * north / self.wavelength_m[1] + self.phase[1])
        )


def _rt(temp):
    """PSS-78 r_T(T): conductivity ratio of standard seawater at T to that at 15 degC."""
    t = temp
    return 0.6766097 + t * (2.00564e-2 + t * (1.104259e-4 + t * (-6.9698e-7 + t * 1.0031e-9)))


@dataclass(frozen=True)
class WaterColumn:
    """A mid-latitude open-ocean profile: mixed layer, thermocline heaved by the internal M2 tide,
    salinity and oxygen decreasing with depth. Conductivity from T and S with the leading PSS-78
    term (C = 4.2914 S/m * r_T(T) * S/35), good to about 1 %."""

    t0: float
    sst: float = 17.0
    t_deep: float = 4.0
    mld_m: float = 25.0
    thermo_scale_m: float = 220.0
    heave_m: float = 8.0
    sss: float = 33.6
    s_deep: float = 34.4
    o2_surf: float = 250.0
    o2_deep: float = 60.0

    def __call__(self, depth, t):
        z = np.clip(np.asarray(depth, float), 0.0, None)
        zt = z + self.heave_m * np.sin(OMEGA_M2 * (np.asarray(t, float) - self.t0))
        below = np.clip(zt - self.mld_m, 0.0, None)
        temp = self.t_deep + (self.sst - self.t_deep) * np.exp(-below / self.thermo_scale_m)
        sal = self.s_deep + (self.sss - self.s_deep) * np.exp(-np.clip(zt, 0, None) / 300.0)
        cond = 4.2914 * _rt(temp) * sal / 35.0
        oxy = self.o2_deep + (self.o2_surf - self.o2_deep) * np.exp(-below / 350.0)
        return temp, sal, cond, oxy
