"""Validation cases against analytic solutions: ``jaxsph validate CASE [--set KEY=VALUE] [--json]``.

| case          | reference                                                   | metric                              | tolerance |
|---------------|-------------------------------------------------------------|-------------------------------------|-----------|
| poiseuille    | Morris et al. (1997) start-up series, eq. (21)              | max |u - u_exact| / u_max, 3 times  | 1 % (2D), 2 % (3D) |
| couette       | Morris et al. (1997) start-up series, eq. (22)              | max |u - u_exact| / u_wall, 3 times | 1 % (2D), 2 % (3D) |
| taylor_green  | max speed ~ exp(-8 pi^2 t / Re) (2D, L = U = 1)             | |v_max / v_exact - 1| at t_end       | 2 %       |
| hydrostatic   | p = rho0 g depth; spurious speed                            | max |p - rho0 g d| / (rho0 g H)      | 1 %, speeds < 1e-3 sqrt(g H) |

Every case is a function ``case(**overrides) -> dict`` returning at least
``case, metric, error, tolerance, passed``; overrides are the scene builder's keyword
arguments plus the case's own (``t_end``, ``times``...).
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import inspect
import json
import math
import sys
import time

import numpy as np

from jaxsph import scenes
from jaxsph.errors import ConfigError
from jaxsph.fluid import tait_pressure
from jaxsph.integrate import Simulator
from jaxsph.timestep import choose_dt, time_step_limits


# ----------------------------------------------------------------------------- analytic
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


# ----------------------------------------------------------------------------- helpers
def _split(builder, overrides, own):
    """Separate the scene builder's keyword arguments from the case's own options."""
    sig = inspect.signature(builder).parameters
    scene_kw, case_kw = {}, dict(own)
    for k, v in overrides.items():
        if k in sig:
            scene_kw[k] = v
        elif k in own:
            case_kw[k] = v
        else:
            allowed = sorted(set(sig) | set(own))
            raise ConfigError(f"unknown option {k!r} for this case; allowed: {', '.join(allowed)}")
    return scene_kw, case_kw


# the case name while ``jaxsph validate`` runs with its progress bar on (None: a case called from
# Python, or --quiet, shows none)
_PROGRESS = contextvars.ContextVar("jaxsph_validate_progress", default=None)


@contextlib.contextmanager
def progress_named(desc):
    """Within the block, the validation step loops show a progress bar labelled ``desc``
    (None: no bar). ``jaxsph validate`` and ``jaxsph reproduce`` use it."""
    token = _PROGRESS.set(desc)
    try:
        yield
    finally:
        _PROGRESS.reset(token)


def step_progress(total):
    """A progress bar over a case's ``total`` time steps, on stderr: shown while ``jaxsph validate``
    runs a case (unless ``--quiet``; a long case such as ``single_roller`` at a = 4 dx takes
    1-2 h), disabled when a case function is called from Python (tests, benchmarks)."""
    from tqdm import tqdm

    desc = _PROGRESS.get()
    return tqdm(total=int(total), desc=desc, unit="step", disable=desc is None, file=sys.stderr,
                dynamic_ncols=True, mininterval=1.0, smoothing=0.3)


def run_to_times(scene, times, *, dt=None, chunk=200):
    """Advance the scene, returning the state at each requested time (dt adjusted to hit them)."""
    times = [float(t) for t in times]
    if not all(math.isfinite(t) and t > 0 for t in times) or times != sorted(set(times)):
        raise ConfigError(f"times / t_end = {','.join(f'{t:g}' for t in times)}: need finite times > 0 in "
                          "increasing order (e.g. --set times=0.05,0.1; t_end = 0 selects the case's default)")
    lim = time_step_limits(scene.state, scene.params, scene.static)
    dt = choose_dt(lim, dt, forcible=False)
    # a common step that divides the first time; later times are rounded to whole steps
    n_first = max(1, math.ceil(times[0] / dt))
    dt = times[0] / n_first
    sim = Simulator(scene.static, scene.params, dt)
    state, nbrs = scene.state, sim.allocate(scene.state)
    out, done = [], 0
    with step_progress(max(int(round(t / dt)) for t in times)) as bar:
        for t in times:
            target = int(round(t / dt))
            while done < target:
                k = min(chunk, target - done)
                state, nbrs, _ = sim.advance(state, nbrs, k)
                done += k
                bar.update(k)
            out.append((state, nbrs))
    return out, sim, dt


def _result(case, metric, error, tol, **details):
    return {"case": case, "metric": metric, "error": float(error), "tolerance": float(tol),
            "passed": bool(error <= tol), **details}


# ----------------------------------------------------------------------------- cases
def _build(builder, overrides, own):
    """Build the scene; return it, the resolved builder arguments and the case options."""
    scene_kw, opts = _split(builder, overrides, own)
    resolved = {k: p.default for k, p in inspect.signature(builder).parameters.items()}
    resolved.update(scene_kw)
    return builder(**scene_kw), resolved, opts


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

# rigid-colloid cases (rotating_sphere, shear_spin) live in jaxsph.validation_colloids
from jaxsph import validation_colloids as _validation_colloids  # noqa: E402

CASES.update(_validation_colloids.CASES)
from jaxsph import validation_rollers as _validation_rollers  # noqa: E402  (single_roller)
CASES.update(_validation_rollers.CASES)


# ----------------------------------------------------------------------------- CLI
def _parse_value(text):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    if "," in text:
        return tuple(_parse_value(t) for t in text.split(","))
    return {"true": True, "false": False}.get(text.lower(), text)


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("case", help=f"one of: {', '.join(CASES)}")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene or case option (repeatable), e.g. --set dim=3 --set n=16")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar (shown on stderr otherwise)")


def main(args) -> int:
    if args.case not in CASES:
        raise ConfigError(f"unknown validation case {args.case!r}; allowed: {', '.join(CASES)}")
    overrides = {}
    for item in args.set:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = _parse_value(v.strip())
    # integers are accepted where a builder expects a float
    # scene-based cases take the scene builder's options; a case without a scene its own
    builder = getattr(scenes, args.case, None)
    if builder is None:
        builder = CASES[args.case]
        unknown = sorted(set(overrides) - set(inspect.signature(builder).parameters))
        if unknown:
            raise ConfigError(f"--set {unknown[0]}: not an option of {args.case}; allowed: "
                              f"{', '.join(inspect.signature(builder).parameters)}")
    sig = inspect.signature(builder).parameters
    for k, v in overrides.items():
        if k in sig and sig[k].annotation in (float, "float") and isinstance(v, int):
            overrides[k] = float(v)
    with progress_named(None if args.quiet else args.case):
        res = CASES[args.case](**overrides)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:>24}: {v}")
    return 0 if res["passed"] else 1
