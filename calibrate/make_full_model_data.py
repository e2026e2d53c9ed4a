"""Make calibrate/data/full_single_roller_track.csv: a lone roller of the FULL jaxsph SPH model.

Runs ``scenes.roller_cases.single_roller`` (nondimensional: a = 1, rho0 = nu = 1, B0 = 1;
drive from (Lambda, w tau) by ``roller_cases.drive_parameters``) with the stable step of
``validation.rollers.roller_dt``, records the roller's centre and angular velocity at every
step, and writes the track file of ``jaxsph.calibration`` (kind "track", ``jaxsph.calibration.track``) over the
periods after the first ``--skip``:

    t0, t1     interval start and end [a^2/nu]
    V          displacement of the centre over the interval / its duration, projected on the
               rolling direction e = Omega_mean x z / |.| [nu/a]
    Omega      interval mean of the angular velocity (trapezoid over the steps), projected on
               the rolling axis Omega_mean / |Omega_mean| [nu/a^2]
    V_sigma, Omega_sigma   spread over periods (below)

Rows: per observed period one V row over the whole period (Omega empty, NaN) followed by
``--per-period`` Omega rows over its sub-intervals (V NaN). Why V only per period: the full
model's roller has translational inertia (M = 37 plus the entrained fluid; relaxation time
M / (6 pi mu a f_tt) ~ 0.9 ~ 0.7 T), so its speed hardly follows the half-period oscillation of
Omega, while the reduced roller's V = alpha_s a Omega follows it instantly; fitting V at T/8
would bias alpha_s low by 1 / (1 + var(Omega)/mean(Omega)^2) (~11 %, measured: 0.074 against
the period-mean ratio 0.082). ``--v-per-sample`` writes V on the sub-interval rows instead.
Sigmas: Omega_sigma = pooled spread, the rms over the phases of the per-phase standard
deviation (ddof = 1) over periods; V_sigma = the standard deviation (ddof = 1) of the
per-period V over periods (or, with --v-per-sample, pooled like Omega); one value per column,
needs >= 2 observed periods.

Omega_mean is the mean angular velocity over the observed window; projecting on each model's
own axis makes the observable independent of the heading (the full model rolls 5-13 deg off
the plane of the initial moment; the reduced lone roller exactly in it).

Usage:  python calibrate/make_full_model_data.py [--n-radius 3] [--periods 4] [--per-period 8]
        [--max-steps N (timing run: stop early, write nothing)]
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from jaxsph.colloids import contact
from jaxsph.scenes import roller_cases
from jaxsph.validation.rollers import roller_dt, run_roller, unwrap_track

HERE = Path(__file__).resolve().parent
OUT = HERE / "data" / "full_single_roller_track.csv"


def _commit():
    try:
        c = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True,
                           check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "../src"], cwd=HERE, capture_output=True,
                               text=True).stdout.strip()
        return c + (" (src/ with uncommitted changes)" if dirty else "")
    except Exception:  # noqa: BLE001 - git missing: say so in the header
        return "unknown"


def track_samples(t, R, om, *, period, skip, per_period):
    """Per-interval (t0, t1, V, Omega) along each model's own rolling direction / axis.

    t (T,), R (T, 3), om (T, 3) per step (t[0] = 0 state included). Sample boundaries are the
    steps nearest to k period / per_period. Returns arrays and the rolling axis."""
    n_per = int(math.floor(t[-1] / period + 0.01))  # float32 time: the last step may fall just short of n T
    bounds_t = np.arange(skip * per_period, n_per * per_period + 1) * period / per_period
    idx = np.array([int(np.argmin(np.abs(t - b))) for b in bounds_t])
    w0, w1 = idx[0], idx[-1]
    axis = np.trapezoid(om[w0:w1 + 1], t[w0:w1 + 1], axis=0) / (t[w1] - t[w0])
    axis = axis / np.linalg.norm(axis)
    e = np.cross(axis, [0.0, 0.0, 1.0])
    e = e / np.linalg.norm(e)
    rows = []
    for i0, i1 in zip(idx[:-1], idx[1:]):
        dtau = t[i1] - t[i0]
        v = (R[i1] - R[i0]) @ e / dtau
        o = np.trapezoid(om[i0:i1 + 1] @ axis, t[i0:i1 + 1]) / dtau
        rows.append((t[i0], t[i1], v, o))
    return np.array(rows), axis, e, n_per


def pooled_spread(x, per_period):
    """rms over phases of the std (ddof 1) over periods of samples at the same phase."""
    k = x.size // per_period
    if k < 2:
        return math.nan
    m = x[: k * per_period].reshape(k, per_period)
    return float(np.sqrt(np.mean(m.std(axis=0, ddof=1) ** 2)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-radius", type=int, default=3, help="roller radius in particle spacings (default 3)")
    ap.add_argument("--periods", type=float, default=4.0, help="field periods simulated (default 4)")
    ap.add_argument("--skip", type=int, default=1, help="periods dropped before sampling (default 1)")
    ap.add_argument("--per-period", type=int, default=8, help="samples per field period (default 8)")
    ap.add_argument("--lam", type=float, default=2.0)
    ap.add_argument("--omega-tau", type=float, default=3.0)
    ap.add_argument("--v-per-sample", action="store_true", help="V on every sub-interval row, not per period")
    ap.add_argument("--max-steps", type=int, default=0, help="timing run: this many steps, no output")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)

    kw = dict(n_radius=args.n_radius, lam=args.lam, omega_tau=args.omega_tau)
    sc = roller_cases.single_roller(**kw)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=args.lam, omega_tau=args.omega_tau, b0=1.0)
    dt, _ = roller_dt(sc, drv)
    period = 1.0 / drv["freq"]
    n = int(math.ceil(args.periods * period / dt))
    if args.max_steps:
        n = min(n, args.max_steps)
    print(f"full model single roller: {sc.static.n} particles, a = {args.n_radius} dx, dt = {dt:.4g}, "
          f"{period / dt:.1f} steps/period, {n} steps", flush=True)
    t_start = time.perf_counter()
    _, (t, R, om, _) = run_roller(sc, n, dt)
    R = unwrap_track(R, sc.static.box)  # continuous across the periodic cell
    wall = time.perf_counter() - t_start
    print(f"ran {n} steps in {wall:.1f} s ({wall / n * 1e3:.1f} ms/step)", flush=True)
    if args.max_steps:
        return 0
    R0 = np.asarray(sc.state.colloids.R[0], np.float64)
    t = np.concatenate([[0.0], t])
    R = np.concatenate([R0[None], R])
    om = np.concatenate([np.zeros((1, 3)), om])
    rows, axis, e, n_per = track_samples(t, R, om, period=period, skip=args.skip, per_period=args.per_period)
    k = args.per_period
    dur = rows[:, 1] - rows[:, 0]
    V_mean = float(np.sum(rows[:, 2] * dur) / np.sum(dur))
    O_mean = float(np.sum(rows[:, 3] * dur) / np.sum(dur))
    sO = pooled_spread(rows[:, 3], k)
    nan = math.nan
    if args.v_per_sample:
        sV = pooled_spread(rows[:, 2], k)
        out_rows = [(t0, t1, v, o, sV, sO) for t0, t1, v, o in rows]
    else:  # per-period V: exact, the displacement of the period's sub-intervals added up
        n_obs = rows.shape[0] // k
        Vp = np.array([np.sum((rows[p * k:(p + 1) * k, 2] * dur[p * k:(p + 1) * k])) / np.sum(dur[p * k:(p + 1) * k])
                       for p in range(n_obs)])
        sV = float(np.std(Vp, ddof=1)) if n_obs >= 2 else nan
        out_rows = []
        for p in range(n_obs):
            blk = rows[p * k:(p + 1) * k]
            out_rows.append((blk[0, 0], blk[-1, 1], Vp[p], nan, sV, sO))
            out_rows += [(t0, t1, nan, o, sV, sO) for t0, t1, _, o in blk]
    wall_z = float(sc.ext.wall.z)
    s_rest = float(R0[2]) - wall_z
    gap = s_rest - 1.0
    tt, tr, rr, _ = contact.stokes_wall_resistance(gap)
    header = [
        "Lone magnetic roller of the FULL jaxsph SPH model (not an experiment, not the reduced model).",
        f"Made by calibrate/make_full_model_data.py at commit {_commit()}, {time.strftime('%Y-%m-%d', time.gmtime())}.",
        f"Scene: jaxsph.scenes.roller_cases.single_roller(n_radius={args.n_radius}, lam={args.lam}, "
        f"omega_tau={args.omega_tau}), other arguments default: radius a = 1 = {args.n_radius} dx,",
        f"  periodic {sc.static.box[0]:g} x {sc.static.box[1]:g} box (6 x 5 a) with a no-slip lid at 3 a, "
        f"{sc.static.n} particles ({sc.static.n_fluid} fluid, {sc.static.n_colloid} colloid members), quintic kernel, float32.",
        f"Drive: vertical AC field B0 sin(2 pi f t) z, B0 = 1, Lambda = m B0/(I w^2) = {args.lam}, nominal w tau = "
        f"I w/(8 pi mu a^3) = {args.omega_tau}:",
        f"  f = {drv['freq']:.6g}, w = {drv['omega']:.6g}, m = {drv['moment']:.6g}, I = {drv['inertia']:.6g}, "
        f"M = {drv['mass']:.6g} (rho_c/rho0 = 8.9); moment starts 45 deg from z at heading 30 deg, fluid and roller at rest.",
        f"Gap model: contact 'film' (leading-log lubrication of the inner region, h_res = a); contact rest height "
        f"s/a = {s_rest:.4f} (gap delta/a = {gap:.4f}; exact sphere-wall Stokes resistances there: f_tt = {tt:.4f}, "
        f"f_tr = {tr:.4f}, f_rr = {rr:.4f}).",
        "Caveat: ONE roller per periodic cell: its spinning drags the fluid between the walls like a belt "
        "(jaxsph.validation.rollers docstring), which the rolling speed here includes.",
        f"Run: dt = {dt:.6g}, {period / dt:.1f} steps per period, {n} steps ({args.periods:g} periods), "
        f"{wall:.0f} s wall on 2 shared CPU cores.",
        f"Samples: periods {args.skip}..{n_per} (t = {args.skip} T .. {n_per} T); sub-interval boundaries at the steps "
        f"nearest k T/{args.per_period}; "
        + ("V and Omega on every sub-interval row." if args.v_per_sample else
           f"per period one V row over the whole period (Omega = nan), then {args.per_period} Omega rows (V = nan)."),
        "Columns: t0, t1 = interval [a^2/nu]; V = centre displacement over the interval / duration along the rolling "
        "direction e = Omega_mean x z [nu/a];",
        "  Omega = interval mean angular velocity about the rolling axis Omega_mean/|Omega_mean| [nu/a^2];",
        "  Omega_sigma = rms over phases of the per-phase std over periods (ddof 1); V_sigma = "
        + ("the same for V." if args.v_per_sample else "std over periods of the per-period V (ddof 1)."),
        f"Rolling axis (x, y, z) = ({axis[0]:.4f}, {axis[1]:.4f}, {axis[2]:.4f}); rolling direction e = "
        f"({e[0]:.4f}, {e[1]:.4f}, {e[2]:.4f}).",
        f"Window means: V = {V_mean:.6g}, Omega = {O_mean:.6g} (= {O_mean / drv['omega']:.4f} w), "
        f"V/(Omega a) = {V_mean / O_mean:.4f}.",
        "Units: scene units a = rho0 = nu = 1 (mu = 1). For a = 60 um in water (rho0 = 1000 kg/m^3, nu = 1e-6 m^2/s): "
        "length 60 um, time a^2/nu = 3.6 ms,",
        "  velocity nu/a = 16.7 mm/s, angular velocity nu/a^2 = 278 1/s, torque x time (alpha_r) mu a^3 = "
        "2.16e-16 N m s.",
    ]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", encoding="utf-8") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        fh.write("t0,t1,V,Omega,V_sigma,Omega_sigma\n")
        for t0, t1, v, o, a_, b_ in out_rows:
            fh.write(f"{t0:.6f},{t1:.6f},{v:.6e},{o:.6e},{a_:.4e},{b_:.4e}\n")
    print(f"wrote {out}: {len(out_rows)} rows, V/(Omega a) = {V_mean / O_mean:.4f}, Omega/w = "
          f"{O_mean / drv['omega']:.4f}, spread V {sV:.3g}, Omega {sO:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
