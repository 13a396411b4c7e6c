"""The analytic minimum time of Zermelo's navigation problem in a linear shear current u = k y, v = 0.

The check of record for the route optimiser (tests/test_plan_route.py). A vessel with speed V
through water steers at angle theta from the x axis. Pontryagin with H = 1 + λx (V cosθ + k y) +
λy V sinθ gives λx constant, λy = λx tanθ and, differentiating, Zermelo's navigation law for this
current (Zermelo 1931; Bryson & Ho, *Applied Optimal Control*, 1975, sec. 2.7):

    dθ/dt = -k cos²θ          so   tanθ(t) = tanθ0 - k t,
    V / cosθ + k y = const    (H = 0, free final time).

With τ = tanθ and cosθ > 0 (the vessel keeps heading downstream-ish, as in every case used here),
from (0, 0):

    y(τ) = V/k (sec0 - sec(τ)),                               sec(τ) = sqrt(1 + τ²)
    x(τ) = 1/k [ V/2 (asinh τ0 - asinh τ) + V sec0 (τ0 - τ) - V/2 (τ0 sec0 - τ sec(τ)) ]
    T    = (τ0 - τf) / k

(x from dx/dt = V cosθ + k y with dt = -dτ/k). The end (X, Y) fixes τ0 and τf; solved here with
scipy's fsolve from the symmetric solution (Y = 0: τf = -τ0 and X = V/k (asinh τ0 + τ0 sec0)).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq, fsolve

__all__ = ["zermelo_linear_shear"]


def _xy(tau0, tau, speed, k):
    s0, s = math.hypot(1.0, tau0), math.hypot(1.0, tau)
    y = speed / k * (s0 - s)
    x = (0.5 * speed * (math.asinh(tau0) - math.asinh(tau)) + speed * s0 * (tau0 - tau)
         - 0.5 * speed * (tau0 * s0 - tau * s)) / k
    return x, y


def zermelo_linear_shear(x_m: float, y_m: float, speed_mps: float, k_per_s: float) -> dict:
    """Minimum time from (0, 0) to (x_m, y_m), x_m > 0, in u = k y. Returns time_s, the initial and
    final headings (degrees from the x axis) and tau0/tauf."""
    if k_per_s == 0.0:
        return {"time_s": math.hypot(x_m, y_m) / speed_mps, "theta0_deg": math.degrees(math.atan2(y_m, x_m))}
    k = k_per_s
    # the symmetric solution (y back to 0) as the first guess
    t0 = brentq(lambda t: speed_mps / abs(k) * (math.asinh(t) + t * math.hypot(1.0, t)) - x_m, 1e-9, 1e3)
    t0 = math.copysign(t0, k)

    def residual(p):
        x, y = _xy(p[0], p[1], speed_mps, k)
        return [(x - x_m) / x_m, (y - y_m) / x_m]

    sol, info, ok, msg = fsolve(residual, [t0, -t0], full_output=True, xtol=1e-13)
    if ok != 1 or max(abs(r) for r in residual(sol)) > 1e-9:
        raise ValueError(f"no Zermelo extremal found to ({x_m}, {y_m}): {msg}")
    tau0, tauf = float(sol[0]), float(sol[1])
    return {"time_s": (tau0 - tauf) / k, "tau0": tau0, "tauf": tauf,
            "theta0_deg": math.degrees(math.atan(tau0)), "thetaf_deg": math.degrees(math.atan(tauf))}


def integrate_heading_law(theta0_deg: float, time_s: float, speed_mps: float, k_per_s: float) -> np.ndarray:
    """Where the navigation law dθ/dt = -k cos²θ takes the vessel from (0, 0) in `time_s`: an
    independent check of the closed form (numerical ODE integration)."""
    from scipy.integrate import solve_ivp

    def rhs(t, s):
        x, y, th = s
        return [speed_mps * math.cos(th) + k_per_s * y, speed_mps * math.sin(th), -k_per_s * math.cos(th) ** 2]

    r = solve_ivp(rhs, (0.0, time_s), [0.0, 0.0, math.radians(theta0_deg)], rtol=1e-11, atol=1e-6)
    return r.y[:2, -1]
