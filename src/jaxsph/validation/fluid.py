"""Fluid validation cases: start-up Poiseuille and Couette flow, Taylor-Green decay, hydrostatics.

| case          | reference                                                   | metric                              | tolerance |
|---------------|-------------------------------------------------------------|-------------------------------------|-----------|
| poiseuille    | Morris et al. (1997) start-up series, eq. (21)              | max |u - u_exact| / u_max, 3 times  | 1 % (2D), 2 % (3D) |
| couette       | Morris et al. (1997) start-up series, eq. (22)              | max |u - u_exact| / u_wall, 3 times | 1 % (2D), 2 % (3D) |
| taylor_green  | max speed ~ exp(-8 pi^2 t / Re) (2D, L = U = 1)             | |v_max / v_exact - 1| at t_end       | 2 %       |
| hydrostatic   | p = rho0 g depth; spurious speed                            | max |p - rho0 g d| / (rho0 g H)      | 1 %, speeds < 1e-3 sqrt(g H) |
"""

from __future__ import annotations

import math
import time

import numpy as np

from jaxsph import scenes
from jaxsph.sph.fluid import tait_pressure
from jaxsph.validation.common import build as _build
from jaxsph.validation.common import result as _result
from jaxsph.validation.common import run_to_times


def poiseuille_series(y, t, *, L, nu, force, n_terms=100):
    """Start-up plane Poiseuille flow from rest (Morris et al. 1997, eq. 21)."""
    u = force / (2 * nu) * y * (L - y)
    for n in range(n_terms):
        k = 2 * n + 1
        u -= 4 * force * L**2 / (nu * math.pi**3 * k**3) * np.sin(math.pi * y * k / L) * math.exp(
            -(k**2) * math.pi**2 * nu * t / L**2)
    return u


def couette_series(y, t, *, L, nu, u_wall, n_terms=400):
    """Start-up Couette flow, plate y = L set moving at u_wall at t = 0 (Morris et al. 1997, eq. 22)."""
    u = u_wall * y / L
    for n in range(1, n_terms + 1):
        u += 2 * u_wall / (n * math.pi) * (-1) ** n * np.sin(n * math.pi * y / L) * math.exp(
            -nu * n**2 * math.pi**2 * t / L**2)
    return u


# ----------------------------------------------------------------------------- cases
CHANNEL_TIMES = {"times": (0.0225, 0.045, 0.1125)}


def poiseuille(**overrides):
    sc, a, opts = _build(scenes.poiseuille, overrides, CHANNEL_TIMES)
    L, nu, force = a["L"], a["nu"], a["force"]
    return _channel_case("poiseuille", sc, opts["times"], a["dim"],
                         lambda y, t: poiseuille_series(y, t, L=L, nu=nu, force=force),
                         force * L**2 / (8 * nu))


def couette(**overrides):
    sc, a, opts = _build(scenes.couette, overrides, CHANNEL_TIMES)
    L, nu, uw = a["L"], a["nu"], a["u_wall"]
    return _channel_case("couette", sc, opts["times"], a["dim"],
                         lambda y, t: couette_series(y, t, L=L, nu=nu, u_wall=uw), uw)


def _channel_case(name, sc, times, dim, exact, u_ref):
    times = tuple(float(t) for t in (times if isinstance(times, (tuple, list)) else (times,)))
    t0 = time.perf_counter()
    states, _, dt = run_to_times(sc, times)
    nf = sc.static.n_fluid
    y0 = float(np.min(np.asarray(sc.state.particles.r[:nf, 1]))) - 0.5 * sc.static.dx
    errs = []
    for (st, _), t in zip(states, times):
        y = np.asarray(st.particles.r[:nf, 1], np.float64) - y0
        u = np.asarray(st.particles.v[:nf, 0], np.float64)
        errs.append(float(np.max(np.abs(u - exact(y, t))) / u_ref))
    tol = 0.01 if dim == 2 else 0.02
    return _result(name, "max |u - u_exact| / u_ref over the fluid at each time", max(errs), tol,
                   errors_at_times=errs, times=list(times), dim=dim, n_particles=sc.static.n, dt=dt,
                   steps=int(round(times[-1] / dt)), wall_s=time.perf_counter() - t0)


def taylor_green(**overrides):
    sc, a, opts = _build(scenes.taylor_green, overrides, {"t_end": 0.0})
    re, U, L = a["re"], a["U"], a["L"]
    t_end = float(opts["t_end"]) or 1.0  # default: t = L / U = 1
    t0 = time.perf_counter()
    (st, _), = run_to_times(sc, (t_end,))[0]
    v = np.asarray(st.particles.v, np.float64)
    vmax = float(np.sqrt((v**2).sum(-1)).max())
    nu = U * L / re
    exact = U * math.exp(-2 * nu * (2 * math.pi / L) ** 2 * t_end)
    return _result("taylor_green", "|v_max(t_end) / (U exp(-8 pi^2 nu t / L^2)) - 1|", abs(vmax / exact - 1), 0.02,
                   v_max=vmax, v_exact=exact, t_end=t_end, n=a["n"],
                   wall_s=time.perf_counter() - t0)


def hydrostatic(**overrides):
    sc, a, opts = _build(scenes.hydrostatic, overrides, {"t_end": 0.0})
    H, g, rho0, dim = a["H"], a["g"], a["rho0"], a["dim"]
    # default: settle for 16 acoustic crossing times of the depth
    t_end = float(opts["t_end"]) or 16.0 * H / float(sc.params.c0)
    t0 = time.perf_counter()
    (st, nbrs), = run_to_times(sc, (t_end,))[0]
    nf = sc.static.n_fluid
    y = np.asarray(st.particles.r[:nf, 1], np.float64)
    surface = float(np.max(np.asarray(sc.state.particles.r[:nf, 1]))) + 0.5 * sc.static.dx
    p = np.asarray(tait_pressure(st.particles.rho[:nf], sc.params), np.float64)
    p_err = float(np.max(np.abs(p - rho0 * g * (surface - y)))) / (rho0 * g * H)
    v = np.asarray(st.particles.v[:nf], np.float64)
    vmax = float(np.sqrt((v**2).sum(-1)).max()) / math.sqrt(g * H)
    passed = p_err <= 0.01 and vmax <= 1e-3
    out = _result("hydrostatic", "max over fluid particles of |p - rho0 g depth| / (rho0 g H)", p_err, 0.01,
                  spurious_speed=vmax, spurious_speed_tolerance=1e-3, t_end=t_end, dim=dim,
                  n_particles=sc.static.n, wall_s=time.perf_counter() - t0)
    out["passed"] = bool(passed)
    return out


CASES = {"poiseuille": poiseuille, "couette": couette, "taylor_green": taylor_green, "hydrostatic": hydrostatic}
