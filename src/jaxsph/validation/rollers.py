"""Validation cases for a roller on the bottom wall (full model; merged into ``validation.CASES``).

| case          | reference / claim                                   | metric                                 | tolerance |
|---------------|-----------------------------------------------------|----------------------------------------|-----------|
| single_roller | a lone roller in a vertical AC field rolls along a  | max lateral deviation from the chord   | 5 %       |
|               | straight line (paper Sec. III B); it must also turn | start -> end / chord length; and       |           |
|               | over once per period and really translate           | turns per period in [0.9, 1.1], travel |           |
|               |                                                     | >= 0.25 a along the no-slip rolling    |           |
|               |                                                     | direction a Omega x z (cos >= 0.9)     |           |
| wall_rolling  | force-free sphere spun at Omega about a horizontal  | abs(U/(Omega a) / Stokes - 1), mean of | 10 %      |
|               | axis at a fixed gap delta: exact Stokes rolling     | the last 30 % of the run               |           |
|               | speed f_tr / f_tt (``contact.stokes_wall_resistance``:|                                     |           |
|               | bispherical solutions, Goldman, Cox & Brenner 1967) |                                        |           |

single_roller (``scenes.roller_cases.single_roller``; nondimensional, a = 1, rho0 = nu = 1): a
magnetic sphere resting on the bottom wall of a periodic box in a vertical AC field
B0 sin(2 pi f t) z, with the unresolved-gap model and optional contact friction of
``contact``. The time step is
``timestep.colloid_time_step_limits`` with the colloid speed bound w a (w = 2 pi f); a ``dt``
option above it is a ConfigError. The travel guard separates rolling from the drift of a roller
that only rocks or slides. Reported but not scored (no closed form): the slip factors
V / (Omega a) and V / (w a) (paper: 0.25-0.3), the heading error against the plane of the
initial moment, and the height s(t)/a per period against the contact rest height. With the
scene option ``pair`` a mirror roller (turned 180 deg about z) shares the cell, so the cell
carries no net momentum; both rollers are scored.

wall_rolling (``scenes.roller_cases.wall_rolling``): a mirror pair of spheres spun at +Omega and
-Omega about y, held at gap delta above the bottom wall of a periodic box with a lid, free along
the wall, no gravity and no field (Re = Omega a^2 / nu = 0.5 by default). The pair cancels the
belt flow a single spinning sphere per cell would drive. drive = 'spin_held' / 'translate'
measure the coupling force and the drag instead. The tolerance is meant for the contact rest
gap (delta ~ 0.1 a); below it the gap model is less accurate.

Measured results of both cases are summarised in docs/notes/2026-12-24-roller-validation-runs.md.
"""

from __future__ import annotations

import math
import time

import numpy as np

from jaxsph.colloids import contact
from jaxsph.scenes import roller_cases
from jaxsph.errors import ConfigError
from jaxsph.sph import state as S
from jaxsph.sph.timestep import choose_dt, colloid_time_step_limits
from jaxsph.validation.colloids import advance_recorded
from jaxsph.validation.common import build as _build
from jaxsph.validation.common import result as _result
from jaxsph.validation.common import _split


def roller_dt(sc, drive, user_dt=None):
    """Stable coupled step for a roller scene (speed bound w a), or the user's if within it."""
    a = float(np.max(np.asarray(sc.bodies.radius)))
    lim = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drive["omega"] * a)
    return choose_dt(lim, user_dt, forcible=False), lim


def run_roller(sc, n_steps, dt, chunk=500, index=0):
    """Advance; return the final state and per-step (t, R, Omega, orientation) as float64 arrays,
    of colloid ``index`` (None: all colloids, an extra axis after time)."""
    sl = slice(None) if index is None else index
    rec = lambda cs: (cs.sim.t, cs.colloids.R[sl], cs.colloids.omega[sl], cs.colloids.orient[sl])
    return advance_recorded(sc, dt, max(1, int(n_steps)), rec, chunk)


def initial_hydro_force(sc):
    """(nc, D) hydrodynamic (SPH) force on each colloid of a coupled scene at its start: one step of
    dt = 1e-6 s, so the flow has not moved (used for the buoyancy and uniform-pressure checks of
    ``rigid``'s pressure closure)."""
    _, (F,) = advance_recorded(sc, 1e-6, 1, lambda cs: (cs.colloids.f_hydro,))
    return np.asarray(F[-1])


def unwrap_track(R, box):
    """A recorded centre track (n, 3) made continuous across the periodic x and y of ``box``
    (the minimum-image step between frames; frames must be closer than half a box apart)."""
    R = np.array(R, np.float64)
    R[1:, :2] = R[0, :2] + np.cumsum(_min_image_xy(np.diff(R[:, :2], axis=0), box), axis=0)
    return R


def _min_image_xy(d, box):
    """In-plane separations d (..., 2) folded to the nearest periodic image of ``box``'s x and y."""
    L = np.asarray(box, np.float64)[:2]
    return d - L * np.round(d / L)


def _whole_periods(t, period):
    """Boolean masks of the samples in each whole period (k period, (k + 1) period]."""
    n_per = int(math.floor(t[-1] / period + 1e-9))
    return [(t > k * period) & (t <= (k + 1) * period) for k in range(n_per)]


def pair_closest_approach(t, R0, R1, *, period, radius, box):
    """Per whole period, the smallest centre distance / radius of the two rollers of a pair cell
    (minimum image across the periodic x and y of ``box``). Below 2 the spheres overlap; much
    above 2 and the pair still interacts through the fluid, so a lone-roller slip read where this
    is small is not a lone roller's."""
    d = np.asarray(R0, np.float64) - np.asarray(R1, np.float64)
    d[:, :2] = _min_image_xy(d[:, :2], box)
    dist = np.linalg.norm(d, axis=1) / radius
    return [float(dist[m].min()) for m in _whole_periods(t, period)]


def analyse_roller(t, R, omega, R0, *, period, radius, z_wall, s_rest, heading_deg, skip_periods=1, box=None):
    """Straightness, turns per period, slip factors and heights from a recorded roller track
    (unwrapped across the periodic box first when ``box`` is given)."""
    if box is not None:
        R = unwrap_track(R, box)
    w = 2 * math.pi / period
    p = R[:, :2] - R0[:2]
    chord = p[-1]
    dist = float(np.linalg.norm(chord))
    u = chord / max(dist, 1e-300)
    lateral = p - (p @ u)[:, None] * u
    deviation = float(np.max(np.linalg.norm(lateral, axis=1))) / max(dist, 1e-300)
    win = t >= skip_periods * period
    tw = t[win]
    om_mean = omega[win].mean(0)
    om_abs = float(np.linalg.norm(om_mean))
    V = (R[win][-1, :2] - R[win][0, :2]) / max(tw[-1] - tw[0], 1e-300)
    v_abs = float(np.linalg.norm(V))
    roll_dir = np.cross(om_mean, [0.0, 0.0, 1.0])[:2]  # no-slip rolling direction, a Omega x z
    cos_roll = float(V @ roll_dir / max(v_abs * np.linalg.norm(roll_dir), 1e-300))
    h = math.radians(heading_deg)
    heading_err = math.degrees(math.acos(min(1.0, abs(float(u @ [math.cos(h), math.sin(h)])))))
    s = (R[:, 2] - z_wall) / radius
    s_per = [float(s[m].mean()) for m in _whole_periods(t, period)]
    n_per = len(s_per)
    ends = [int(np.searchsorted(t, k * period - 1e-9 * period)) for k in range(n_per + 1)]
    v_per = [float(np.linalg.norm(R[j, :2] - R[i, :2]) / max(t[j] - t[i], 1e-300) / (w * radius))
             for i, j in zip(ends[:-1], [min(e, len(t) - 1) for e in ends[1:]])]
    # is the slip still drifting? the last whole period's speed against the one before it
    drift = (v_per[-1] - v_per[-2]) / max(v_per[-2], 1e-300) if n_per - skip_periods >= 2 else None
    return dict(lateral_deviation=deviation, distance=dist, turns_per_period=om_abs / w,
                slip_factor=v_abs / max(om_abs * radius, 1e-300), speed_over_w_a=v_abs / (w * radius),
                speed=v_abs, omega_mean=om_mean.tolist(), direction_cos_vs_no_slip_rolling=cos_roll,
                heading_error_deg=heading_err, height_rest_over_a=s_rest / radius,
                height_mean_over_a_per_period=s_per, speed_over_w_a_per_period=v_per, speed_change_last_period=drift,
                height_max_over_a=float(s.max()),
                height_min_over_a=float(s.min()), window_periods=[skip_periods, n_per])


def single_roller(**overrides):
    sc, a, opts = _build(roller_cases.single_roller, overrides, {"n_periods": 3.0, "dt": None, "skip_periods": 1})
    n_per, skip = opts["n_periods"], opts["skip_periods"]
    if not (isinstance(skip, int) and skip >= 0 and math.isfinite(float(n_per)) and float(n_per) > skip):
        raise ConfigError(f"single_roller: n_periods = {n_per!r}, skip_periods = {skip!r}; need an integer "
                          "skip_periods >= 0 and a finite n_periods > skip_periods")
    drv = roller_cases.drive_parameters(density_ratio=a["density_ratio"], lam=a["lam"], omega_tau=a["omega_tau"],
                                        b0=a["b0"], nu=a["nu"])
    dt, lim = roller_dt(sc, drv, opts["dt"])
    period = 1.0 / drv["freq"]
    n = int(math.ceil(float(opts["n_periods"]) * period / dt))
    t0 = time.perf_counter()
    cs, (t, R, om, _) = run_roller(sc, n, dt, index=None)
    z_wall = float(sc.ext.wall.z)
    per = [analyse_roller(t, R[:, k], om[:, k], np.asarray(sc.state.colloids.R[k], np.float64), period=period,
                          radius=1.0, z_wall=z_wall, s_rest=float(sc.state.colloids.R[k, 2]) - z_wall,
                          heading_deg=a["heading"] + 180.0 * k, skip_periods=int(opts["skip_periods"]),
                          box=sc.static.box) for k in range(R.shape[1])]
    res = per[0]
    rolls = all(0.9 <= r["turns_per_period"] <= 1.1 and r["distance"] >= 0.25
                and r["direction_cos_vs_no_slip_rolling"] >= 0.9 for r in per)
    extra = {}
    if a["pair"]:  # the mirror pair (scene option): both rollers' numbers, and the scored ones at their worst
        res = {**res, "lateral_deviation": max(r["lateral_deviation"] for r in per)}
        extra = dict(pair_slip_factor=[r["slip_factor"] for r in per],
                     pair_speed_over_w_a=[r["speed_over_w_a"] for r in per],
                     pair_closest_approach_over_a_per_period=pair_closest_approach(
                         t, R[:, 0], R[:, 1], period=period, radius=1.0, box=sc.static.box))
    fluid = np.asarray(cs.sim.particles.kind) == S.FLUID
    u_f = np.asarray(cs.sim.particles.v, np.float64)[fluid].mean(0)
    out = _result("single_roller", "max lateral deviation from the start-end chord / chord length",
                  res["lateral_deviation"], 0.05, rolls=bool(rolls), **res, **extra, wall_friction=a["wall"].wall_friction,
                  pair=bool(a["pair"]), fluid_mean_speed_over_w_a=float(np.hypot(u_f[0], u_f[1]) * period / (2 * math.pi)),
                  lam=a["lam"], omega_tau=a["omega_tau"],
                  freq=drv["freq"], moment=drv["moment"], tau=drv["tau"], n_radius=a["n_radius"],
                  n_particles=sc.static.n, steps=n, dt=dt, steps_per_period=period / dt,
                  dt_limits={k: float(v) for k, v in lim.items()}, wall_s=time.perf_counter() - t0)
    out["passed"] = bool(out["passed"] and rolls)
    return out


def wall_rolling_reference(gap, drive="spin", friction=0.0):
    """Stokes-theory values at delta / a = gap (``contact.stokes_wall_resistance``, exact tabulation):
    spin -> (U / (Omega a), T / (8 pi mu a^3 Omega)) of the force-free spinning sphere,
    spin_held -> (F / (6 pi mu a^2 Omega), T / (8 pi mu a^3 Omega)), translate -> (F / (6 pi mu a U),
    T / (6 pi mu a^2 U)); forces and torques as magnitudes of the resistance. friction: zeta of the
    contact friction (``contact`` docstring, 3.), which adds zeta to f_tt and f_tr (per 6 pi mu a)
    and 3/4 zeta to f_rr (per 8 pi mu a^3)."""
    tt, tr, rr, _ = contact.stokes_wall_resistance(gap)
    tt, tr, rr = tt + friction, tr + friction, rr + 0.75 * friction
    if drive == "spin":
        return tr / tt, rr - 0.75 * tr * tr / tt
    if drive == "spin_held":
        return tr, rr
    return tt, tr


def _wall_rolling_run(sc, om, mu, drive, t_end, avg):
    """One fixed-gap run: (time-mean of the scored quantity, of the second one, drift) over the window."""
    lim = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=om)
    dt = lim["dt"]
    n = int(math.ceil(float(t_end) / dt))
    rec = lambda cs: (cs.sim.t, cs.colloids.V, cs.colloids.force, cs.colloids.torque)
    _, (t, V, F, T) = advance_recorded(sc, dt, n, rec, 500)
    # a mirror pair (scene option ``pair``) is driven in opposite senses: fold the second onto the first
    sgn = np.sign(np.asarray(sc.state.colloids.omega[:, 1] if drive != "translate" else sc.state.colloids.V[:, 0]))
    V, F, T = (np.mean(x * sgn[None, :, None], axis=1) for x in (V, F, T))
    win = t >= (1.0 - avg) * t[-1]
    half = win & (t < (1.0 - avg / 2) * t[-1])  # drift check: first vs second half of the window
    if drive == "spin":  # U / (Omega a), T / (8 pi mu a^3 Omega); a = 1
        meas, meas2 = V[:, 0] / om, -T[:, 1] / (8 * math.pi * mu * om)
    elif drive == "spin_held":
        meas, meas2 = F[:, 0] / (6 * math.pi * mu * om), -T[:, 1] / (8 * math.pi * mu * om)
    else:
        meas, meas2 = -F[:, 0] / (6 * math.pi * mu * om), T[:, 1] / (6 * math.pi * mu * om)
    m1 = float(meas[win].mean())
    drift = abs(float(meas[half].mean()) - float(meas[win & ~half].mean())) / max(abs(m1), 1e-300)
    return m1, float(meas2[win].mean()), drift, n, dt


WALL_ROLLING_NAMES = {"spin": ("U_over_omega_a", "torque_over_8pi_mu_a3_omega"),
                      "spin_held": ("force_over_6pi_mu_a2_omega", "torque_over_8pi_mu_a3_omega"),
                      "translate": ("force_over_6pi_mu_a_U", "torque_over_6pi_mu_a2_U")}


def wall_rolling(**overrides):
    """Fixed-gap sphere (``scenes.roller_cases.wall_rolling``) against the exact Stokes resistance.
    The result depends on where the member sphere sits on the particle lattice (the gap holds
    a few particles at most); ``phases`` = n > 1 averages n runs with the centre shifted by k/n dx
    along x and y (``shift``) and returns the per-phase values."""
    own = {"t_end": 4.0, "average": 0.3, "phases": 1}
    sc0, a, opts = _build(roller_cases.wall_rolling, overrides, own)
    t_end, avg, phases = opts["t_end"], opts["average"], opts["phases"]
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0 and 0 < avg <= 1
            and isinstance(phases, int) and phases >= 1):
        raise ConfigError(f"wall_rolling: t_end = {t_end!r}, average = {avg!r}, phases = {phases!r}; need "
                          "t_end > 0 (in a^2 / nu), 0 < average <= 1 (the final fraction of the run averaged) "
                          "and an integer phases >= 1 (lattice offsets averaged)")
    om, gap, drive = a["omega"], a["gap"], a["drive"]
    mu = 1.0 * a["nu"]
    scene_kw = _split(roller_cases.wall_rolling, overrides, own)[0]  # dotted wall.* keys as a WallModel
    t0 = time.perf_counter()
    runs = []
    for k in range(phases):
        shift = (a["shift"] + k / phases) % 1.0
        sc = sc0 if k == 0 else roller_cases.wall_rolling(**{**scene_kw, "shift": shift})
        runs.append((shift,) + _wall_rolling_run(sc, om, mu, drive, t_end, avg))
    ref = wall_rolling_reference(gap, drive, a["wall"].wall_friction)
    names = WALL_ROLLING_NAMES[drive]
    m1 = float(np.mean([r[1] for r in runs]))
    m2 = float(np.mean([r[2] for r in runs]))
    return _result("wall_rolling", f"|{names[0]} / Stokes - 1| (mean over the last {avg:g} of each run and "
                   f"over {phases} lattice phases)", abs(m1 / ref[0] - 1.0), 0.10, drive=drive, gap=gap,
                   lubrication=a["wall"].lubrication, wall_friction=a["wall"].wall_friction,
                   **{names[0]: m1, names[0] + "_stokes": ref[0], names[1]: m2, names[1] + "_stokes": ref[1],
                      "per_phase": [dict(shift=r[0], **{names[0]: r[1], names[1]: r[2]}, window_drift=r[3])
                                    for r in runs]},
                   reynolds=om / a["nu"], n_radius=a["n_radius"], n_particles=sc0.static.n, steps=runs[0][4],
                   dt=runs[0][5], t_end=float(t_end), wall_s=time.perf_counter() - t0)


CASES = {"single_roller": single_roller, "wall_rolling": wall_rolling}
