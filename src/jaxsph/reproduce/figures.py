"""The figures of ``jaxsph reproduce``: each ``figN(runs, out_dir) -> FigureResult``.

A figure takes its runs from ``Runs`` (each run once per invocation), computes the paper's
quantities, writes its PNGs (``plots``) into out_dir and returns the report rows: quantity,
the paper's value, ours, the model that produced ours and the criterion verdict.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from jaxsph.analysis import observables as obs
from jaxsph.analysis import observe
from jaxsph.reproduce import plots
from jaxsph.reproduce.flow import flow_note, roller_stats
from jaxsph.reproduce.runs import Runs, describe, describe_roller
from jaxsph.reproduce.settings import (FIG2_SPINNER_SETTING, FIG8_DRIVES, FLOW_HEIGHT, MODEL_FULL, MODEL_REDUCED,
                                       MODEL_WALL_FLOW, PAIR_APPROACH_WARN, SPINNER_PHASES, FigureResult, Row,
                                       second_half, spin_threshold, verdict)


# ---------------------------------------------------------------------------- spinners
def _spinner_period_means(run):
    """Per-period mean spin omega_bar (P, N) [rad/s] (net rotation over the period / its
    duration, from the interval means ``traj.spin``) and period-end positions (P, N, 2)."""
    tr = run.traj
    m = run.frames_per_period
    p = tr.spin.shape[0] // m
    om = tr.spin[: p * m].reshape(p, m, -1).mean(axis=1)
    return om, tr.r[m - 1: p * m: m]


def _bond_order(r, radius, cutoff=2.5):
    """<cos 2 theta_b> over pairs closer than cutoff*a (theta_b the bond angle from the field
    axis x): 1 for chains along the field, ~0 isotropic; and bonds per particle."""
    d = r[None, :, :] - r[:, None, :]
    dist = np.linalg.norm(d, axis=-1)
    iu = np.triu_indices(r.shape[0], 1)
    near = dist[iu] < cutoff * radius
    if not near.any():
        return 0.0, 0.0
    th = np.arctan2(d[..., 1][iu][near], d[..., 0][iu][near])
    return float(np.mean(np.cos(2 * th))), float(2 * near.sum() / r.shape[0])


def fig2(runs: Runs, out_dir) -> FigureResult:
    """Spinners (50 Hz) and wires (150 Hz) at 25 Oe: spinning fraction (period-mean |spin| > 1 % of
    2 pi f) and bond order <cos 2 theta> along the field of pairs closer than 2.5 a, second half."""
    rows, numbers, panels = [], {}, []
    for phase in SPINNER_PHASES:
        run = runs.spinners(phase, FIG2_SPINNER_SETTING)
        om, rp = _spinner_period_means(run)
        h = second_half(om.shape[0])
        spinning = np.abs(om[h]) > spin_threshold(run.f)
        frac = float(spinning.mean())
        rate = float(np.mean(np.abs(om[h])) / (2 * math.pi * run.f))
        s_bond, bonds = _bond_order(rp[-1], run.radius)
        numbers[phase] = dict(spinning_fraction=frac, spin_rate_over_field=rate, bond_order_x=s_bond,
                              bonds_per_particle=bonds)
        if phase == "spinners":
            rows.append(Row(f"{run.f:g} Hz, {run.h0:g} Oe: fraction of particles spinning "
                            f"(|period-mean spin| > 1 % of 2 pi f)", "spinners (rotating clusters) appear",
                            f"{frac:.2f} (mean |spin| = {rate:.3f} x 2 pi f)", MODEL_REDUCED,
                            verdict(run, frac > 0.5, "criterion: > 0.5")))
        else:
            rows.append(Row(f"{run.f:g} Hz, {run.h0:g} Oe: bond order <cos 2 theta> along the field "
                            f"(pairs < 2.5 a), spinning fraction", "wires (chains along the field) appear",
                            f"{s_bond:.2f} ({bonds:.2f} bonds/particle), spinning {frac:.2f}", MODEL_REDUCED,
                            verdict(run, s_bond > 0.5 and bonds > 1.0 and frac < 0.1,
                                     "criterion: order > 0.5, > 1 bond/particle, spinning < 0.1")))
        panels.append((phase, run, om, rp))
    numbers["setting"] = dict(FIG2_SPINNER_SETTING)
    img = plots.fig2(panels, out_dir)
    return FigureResult("fig2", "2D spinners and wires", rows, [img], numbers=numbers, notes=[
        "The paper's Fig. 2 shows the fluid flow (PIV and SPH); the reduced model has no fluid, so only "
        "the particle structures and spins are compared.",
        "Both phases run at one stated setting (FIG2_SPINNER_SETTING): 0.4e-6 emu (Table I: 2e-6 at its low end), "
        "the rotational drag of a sphere half immersed in a flat clean interface (half the bulk value; translational "
        "drag and squeeze film bulk) and all moments started along +x; at the Table I defaults (fig3's run) the "
        "150 Hz particles spin and form no wires. The setting was chosen by a scan so that both phases appear "
        "(measured at 48 spinners, 100 periods, seeds 0-3, reduced.spinners_scene); the paper scale is not "
        "measured at this setting.",
        *(describe(runs.spinners(p, FIG2_SPINNER_SETTING)) for p in SPINNER_PHASES)])


def fig3(runs: Runs, out_dir) -> FigureResult:
    """Spinner imbalance I = (N+ - N-)/(N+ + N-) per field period at 50 Hz / 25 Oe: mean and
    spread over the second half, and its histogram."""
    run = runs.spinners("spinners")
    om, _ = _spinner_period_means(run)
    imb = np.asarray(obs.spinner_imbalance(om, threshold=spin_threshold(run.f)))
    h = second_half(imb.size)
    any_spin = float(np.mean(np.any(np.abs(om[h]) > spin_threshold(run.f), axis=1)))
    mean_i, std_i = float(np.mean(imb[h])), float(np.std(imb[h]))
    centres, dens = (np.asarray(x) for x in obs.imbalance_histogram(imb[h], n_bins=20))
    meaningful = any_spin > 0.5
    rows = [Row("mean spinner imbalance <I> over the second half", "fluctuates around 0 (2000 periods)",
                f"{mean_i:+.3f} (std {std_i:.3f}, {imb[h].size} periods)", MODEL_REDUCED,
                verdict(run, abs(mean_i) < 0.2 and meaningful,
                         "criterion: |<I>| < 0.2 with spinners present in > 50 % of the periods"
                         + ("" if meaningful else f"; spinners present in only {100 * any_spin:.0f} %"))),
            Row("std of I", "large fluctuations (histogram spread over [-1, 1])", f"{std_i:.3f}", MODEL_REDUCED)]
    img = plots.fig3(run, imb, centres, dens, out_dir)
    return FigureResult("fig3", "Spinner imbalance", rows, [img], notes=[describe(run)],
                        numbers=dict(mean_I=mean_i, std_I=std_i, periods_with_spinners=any_spin,
                                     I=imb.tolist()))



def fig5(runs: Runs, out_dir) -> FigureResult:
    """Flocking rollers (35 Hz / 50 Oe): phi_R, global polar order and mean speed over the second
    half; the last frame coloured by direction of motion."""
    run = runs.rollers("flock")
    tr = run.traj
    phi, mean_phi, mean_abs = roller_stats(run)
    h = second_half(phi.size)
    polar = float(np.mean(np.asarray(obs.polar_order(tr.v[h]))))
    speed = float(np.mean(np.asarray(obs.mean_speed(tr.v[h]))))
    rows = [Row("phi_R (flocking, mean over second half)", "~0.24 (Fig. 7b)", f"{mean_phi:+.3f}", MODEL_REDUCED,
                verdict(run, 0.1 <= abs(mean_phi) <= 0.4, "criterion: 0.1 <= |phi_R| <= 0.4")),
            Row("global polar order |<v/|v|>|", "intermittent flocks (colour patches)", f"{polar:.3f}",
                MODEL_REDUCED),
            Row("mean roller speed", "not stated", f"{1e3 * speed:.3f} mm/s", MODEL_REDUCED)]
    img = plots.fig5(run, out_dir)
    return FigureResult("fig5", "Flocking rollers coloured by direction of motion", rows, [img],
                        notes=[describe(run), "Colour rule (paper Fig. 5): [R, G, B] = [(1 + sin phi)/2, "
                               "(1 + cos phi)/2, 0], phi the angle of the in-plane velocity from x."],
                        numbers=dict(phi_R=mean_phi, polar=polar, speed=speed))


def fig7(runs: Runs, out_dir) -> FigureResult:
    """Rotational order phi_R(t) and the colloid velocity correlation C(r) of the gas, flock and
    vortex phases; criteria on the second-half mean of |phi_R|."""
    # criteria on the time mean of |phi_R| (the sweep's phi_R): a flock's phi_R changes sign as
    # flocks form and break, so its signed mean tends to 0 over a long run
    paper = {"gas": ("~0", lambda x: x < 0.1, "mean |phi_R| < 0.1"),
             "flock": ("~0.24", lambda x: 0.1 <= x <= 0.4, "0.1 <= mean |phi_R| <= 0.4"),
             "vortex": ("~1", lambda x: x > 0.8, "mean |phi_R| > 0.8")}
    rows, numbers, series, corr = [], {}, {}, {}
    for phase in runs.roller_phases:
        run = runs.rollers(phase)
        tr = run.traj
        phi, mean_phi, mean_abs = roller_stats(run)
        h = second_half(phi.size)
        a = run.radius
        rm, c, n = (np.asarray(x) for x in obs.mean_velocity_correlation(tr.r[h][::10], tr.v[h][::10], 40 * a, 40))
        series[phase], corr[phase] = (tr.t, phi), (rm / a, np.where(n > 0, c, np.nan))
        numbers[phase] = dict(phi_R=mean_phi, abs_phi_R=mean_abs, f=run.f, H0=run.h0)
        p, ok, crit = paper[phase]
        rows.append(Row(f"phi_R, {phase} ({run.f:g} Hz, {run.h0:g} Oe), mean over second half", p,
                        f"{mean_phi:+.3f} (mean |phi_R| {mean_abs:.3f})", MODEL_REDUCED,
                        verdict(run, ok(mean_abs), f"criterion: {crit}")))
    img = plots.fig7(series, corr, out_dir)
    return FigureResult("fig7", "Velocity correlation C(r) and rotational order phi_R(t)", rows, [img],
                        notes=["C(r) here is of the colloid velocities (one-period displacements), not of the "
                               "fluid velocity as in the paper (the reduced model has no fluid).",
                               "Gas setting {:g} Hz / {:g} Oe is ours (the paper gives none).".format(*runs.roller_phases["gas"]),
                               *(describe(runs.rollers(p)) for p in runs.roller_phases)], numbers=numbers)


def _slip_caveats(res) -> str:
    """What makes a lone-roller slip doubtful, for its report row: the slip still drifting by more than
    5 % from the second-last to the last whole period, or the pair cell's two rollers coming within
    PAIR_APPROACH_WARN radii of each other in the analysis window (periods after the first)."""
    out = ""
    chg = res.get("speed_change_last_period")
    if chg is not None and abs(chg) > 0.05:
        out += f"; last period {res['speed_over_w_a_per_period'][-1]:.3f}, {100 * chg:+.0f} % on the one before: not settled"
    approach = res.get("pair_closest_approach_over_a_per_period") or []
    skip = (res.get("window_periods") or [1])[0]
    if approach[skip:] and min(approach[skip:]) < PAIR_APPROACH_WARN:
        out += f"; the pair's rollers came within {min(approach[skip:]):.2f} a of each other: not a lone roller"
    return out


def fig8(runs: Runs, out_dir) -> FigureResult:
    """(a) The vortex's azimuthal velocity profile V(r) [m/s] about each frame's centre of mass, of
    the colloids and of the wall Stokes flow 3 a above the wall; (b) the full-model lone roller's
    slipping factor V/(w a) at each drive of FIG8_DRIVES, and the smooth sphere's."""
    run = runs.rollers("vortex")
    tr = run.traj
    h = second_half(tr.t.size)
    phi, mean_phi, _ = roller_stats(run)
    sign = 1.0 if mean_phi >= 0 else -1.0  # orient the profile so the vortex turns positively
    d = tr.r[h] - tr.r[h].mean(axis=1, keepdims=True)  # about each frame's centre of mass
    edges = jnp.linspace(0.0, 2.5e-3, 26)
    V, cnt, _ = (np.asarray(x) for x in observe.particle_profile(jnp.asarray(d), jnp.asarray(sign * tr.v[h]),
                                                                 centre=jnp.zeros(2), edges=edges))
    R = np.asarray(0.5 * (edges[1:] + edges[:-1]))
    V = np.where(cnt > 0, V, np.nan)
    i = int(np.nanargmax(V)) if np.any(np.isfinite(V)) else 0
    rp, vp = float(R[i]), float(V[i])
    ok_peak = 5e-3 / 1.5 <= vp <= 5e-3 * 1.5 and 0.7e-3 / 1.5 <= rp <= 0.7e-3 * 1.5
    rows = [Row("vortex profile: peak azimuthal speed V_p", "~5 mm/s", f"{1e3 * vp:.3f} mm/s", MODEL_REDUCED,
                verdict(run, ok_peak, "criterion: V_p and its radius within a factor 1.5 of the paper")),
            Row("radius of the peak", "~0.7 mm", f"{1e3 * rp:.3f} mm", MODEL_REDUCED),
            Row("phi_R of this run (is it a vortex?)", "~1", f"{mean_phi:+.3f}", MODEL_REDUCED),
            ]
    fl = runs.vortex_flow()
    ok_fluid = 5e-3 / 1.5 <= fl["v_peak"] <= 5e-3 * 1.5 and 0.7e-3 / 1.5 <= fl["r_peak"] <= 0.7e-3 * 1.5
    rows.append(Row(f"fluid profile {FLOW_HEIGHT:g} a above the wall: peak azimuthal speed, at radius (the paper's "
                    "profile is of the fluid)", "~5 mm/s at ~0.7 mm", f"{1e3 * fl['v_peak']:.3f} mm/s at "
                    f"{1e3 * fl['r_peak']:.3f} mm ({fl['frames']} frames)", MODEL_WALL_FLOW,
                    verdict(run, ok_fluid, "criterion: both within a factor 1.5 of the paper")))
    base = dict(runs.full_roller_setting())
    curve = []
    for wt, lam in FIG8_DRIVES:
        sr = runs.single_roller(tuple({**base, "omega_tau": wt, "lam": lam}.items()))
        res = sr.res
        rolls = (0.9 <= res["turns_per_period"] <= 1.1 and res["distance"] >= 1.0
                 and res["direction_cos_vs_no_slip_rolling"] >= 0.9)
        curve.append(dict(omega_tau=wt, lam=lam, speed_over_w_a=res["speed_over_w_a"], slip_factor=res["slip_factor"],
                          turns_per_period=res["turns_per_period"], rolls=rolls, run=sr))
        rows.append(Row(f"slipping factor V/(omega a), lone roller, w tau = {wt:g}, Lambda = {lam:g} (Fig. 8b)", "0.25-0.3 (20-60 Hz)",
                        f"{res['speed_over_w_a']:.3f} (V/(|Omega| a) = {res['slip_factor']:.3f}, "
                        f"{res['turns_per_period']:.2f} turns/period{_slip_caveats(res)})", MODEL_FULL + ", contact friction",
                        verdict(sr, rolls and 0.2 <= res["speed_over_w_a"] <= 0.35,
                                 "criterion: 0.2-0.35, rolling (0.9-1.1 turns per period, >= 1 radius along "
                                 "a Omega x z); zeta was set for 0.275 beforehand (ROLLER_FRICTION)")))
    smooth = runs.single_roller()
    rows.append(Row("same, smooth sphere (no contact friction, one roller, the scene default)", "0.25-0.3",
                    f"{smooth.res['speed_over_w_a']:.3f} at w tau = {smooth.drive['omega_tau']:g}",
                    MODEL_FULL, "reported"))
    img = plots.fig8(R, V, out_dir, curve, fl)
    return FigureResult("fig8", "Vortex azimuthal velocity profile; slipping factor", rows, [img], notes=[
        describe(run), flow_note(fl), "Profile: colloid azimuthal velocities about each frame's centre of mass, pooled over "
        "the second half, 0.1 mm bins; the paper's profile is of the fluid (PIV / SPH).",
        describe_roller(curve[0]["run"]) + " (slipping factor, FULL_ROLLER_SETTING, zeta from ROLLER_FRICTION, with the first of "
        "FIG8_DRIVES; the other drives the same but for w tau and Lambda)",
        "Fig. 8b's frequencies: the full model's drive is nondimensional; w tau = 3-9 (a 3x span, as 20-60 Hz) "
        "are 220-670 Hz for the paper's 60 um spheres, where its 20-60 Hz (w tau = 0.27-0.81) do not turn this "
        "lone roller over. "
        "The slip is set by the stated contact friction zeta (a calibration, scenes.presets.FullRollerSetting); "
        "what the model adds is its dependence on the drive. The roller's periodic lane carries fluid with it, so "
        "the slip depends somewhat on the cell length. The 4-spacing zeta (1.24) was set without the load cap or "
        "the pressure closure. "
        + describe_roller(smooth) + " (smooth sphere)"],
        numbers=dict(V_peak=vp, R_peak=rp, phi_R=mean_phi, R=R.tolist(), V=np.nan_to_num(V).tolist(),
                     fluid_V_peak=fl["v_peak"], fluid_R_peak=fl["r_peak"], fluid_V=fl["vt_profile"].tolist(),
                     slip_curve=[{k: v for k, v in c.items() if k != "run"} for c in curve],
                     setting=dataclasses.asdict(runs.full_roller_setting()), smooth_speed_over_w_a=smooth.res["speed_over_w_a"],
                     smooth_slip_factor=smooth.res["slip_factor"]))


def eye_spectrum(run) -> dict:
    """fig10's analysis of a reduced vortex run (``Runs.rollers("vortex")``): the spectrum of the
    eye (the colloids' centre of mass, one sample per field period) over the second half, with
    ``freqs`` [Hz], ``power``, the highest peak ``f_peak`` [Hz], the ``resolution`` 1/T [Hz], its
    ``prominence`` (power over the median power), ``is_peak`` (an oscillation, not a drift: a
    maximum above the lowest bins, > 3x the median, no higher neighbour), the eye's ``rms``
    excursion [m] and the cloud's ``rotation_frequency`` |Omega| / 2 pi [Hz]."""
    tr = run.traj
    eye = np.asarray(obs.vortex_eye(tr.r))
    h = second_half(tr.t.size)
    dt = float(tr.t[1] - tr.t[0])
    freqs, power, fp = (np.asarray(x) for x in obs.spectrum_peak(eye[h], dt))
    fp = float(fp)
    res = 1.0 / (eye[h].shape[0] * dt)
    amp = float(np.sqrt(np.mean(np.sum((eye[h] - eye[h].mean(0)) ** 2, axis=1))))
    # a peak must stand out (power > 3x the median) and be an oscillation, not a drift: the
    # lowest resolved bin (f = 1/T) holds any slow relaxation, so a maximum there is no peak
    k = int(np.argmin(np.abs(freqs - fp)))
    prominent = float(power[k] / max(np.median(power[1:]), 1e-300))
    is_peak = k >= 2 and prominent > 3 and power[k] >= power[k - 1] and (k + 1 >= power.size or power[k] >= power[k + 1])
    # the cloud's rotation rate about its centre of mass, beside the eye's peak
    spin = float(np.abs(np.mean(np.asarray(obs.rotation_frequency(tr.r[h], tr.v[h])))))
    return dict(t=tr.t, eye=eye, freqs=freqs, power=power, f_peak=fp, resolution=res, prominence=prominent,
                is_peak=bool(is_peak), lowest_bin=k < 2, rms=amp, rotation_frequency=spin)


def fig10(runs: Runs, out_dir) -> FigureResult:
    """Spectrum of the vortex eye (colloids' centre of mass) over the second half: peak frequency
    [Hz] against the paper's 0.22 Hz, its prominence, the eye's rms excursion and the cloud's
    rotation rate."""
    run = runs.rollers("vortex")
    e = eye_spectrum(run)
    fp, res, prominent, amp, spin = e["f_peak"], e["resolution"], e["prominence"], e["rms"], e["rotation_frequency"]
    ours = f"{fp:.3f} Hz (resolution {res:.3f} Hz)"
    if e["lowest_bin"]:
        ours += "; maximum at the lowest frequency: a drift, no oscillation peak"
    rows = [Row("vortex-eye spectrum peak frequency", "~0.22 Hz", ours,
                MODEL_REDUCED, verdict(run, e["is_peak"] and abs(fp - 0.22) <= max(0.5 * 0.22, res),
                                        "criterion: a peak above the lowest bin, > 3x median power, "
                                        "within 50 % of 0.22 Hz")),
            Row("peak power / median power", "pronounced peak", f"{prominent:.1f}", MODEL_REDUCED),
            Row("rms excursion of the eye", "oscillates about the trap centre", f"{1e3 * amp:.3f} mm", MODEL_REDUCED)]
    rows.append(Row("rotation rate of the cloud about its centre of mass, |Omega| / 2 pi (second half)",
                    "~1.1 Hz at the profile's peak (derived: 5 mm/s / (2 pi 0.7 mm))", f"{spin:.3f} Hz", MODEL_REDUCED))
    img = plots.fig10(e["t"], e["eye"], e["freqs"], e["power"], fp, out_dir)
    return FigureResult("fig10", "Vortex-eye oscillation", rows, [img],
                        notes=[describe(run), "Eye = centre of mass of the colloids, one sample per field period; "
                               "spectrum of the second half (Hann window, x and y powers summed).",
                               "One periodogram's peak moves with the seed: at the heading setting's paper scale "
                               "seeds 0-9 peak at 0.18-0.66 Hz (mean 0.36 Hz), and their mean spectrum is flat "
                               "within 2.1x over 0.12-0.72 Hz (experiments/rollers/eye_spectrum_seeds.py)."],
                        numbers=dict(f_peak=fp, resolution=res, prominence=prominent, rms=amp, rotation_frequency=spin))


# fig11's synchronisation rows: (paper, test of the locked fraction, criterion text) per phase
SYNC_CRITERIA = {"gas": ("uncorrelated: not synchronised", lambda x: x < 0.1, "criterion: < 10 % locked"),
                 "vortex": ("one band: synchronised", lambda x: x > 0.5, "criterion: > 50 % locked")}


def fig11(runs: Runs, out_dir) -> FigureResult:
    """Stroboscopic cos(theta) of the moments at the field's zero crossings (second half): band count
    per phase and the fraction of rollers phase-locked to the field."""
    expected = {"gas": (0, "uniform"), "flock": (2, "two bands"), "vortex": (1, "one band")}
    rows, numbers, data = [], {}, {}
    for phase in runs.roller_phases:
        run = runs.rollers(phase)
        tr = run.traj
        idx = obs.stroboscopic_frames(tr.t, run.f)
        h = idx[idx >= tr.t.size // 2]
        want, word = expected[phase]
        label = f"stroboscopic cos(theta), {phase} ({run.f:g} Hz, {run.h0:g} Oe): bands"
        if h.size < 10:
            # too few frames at the field's zero crossing (a short run, or frames recorded off the
            # period): an empty sample is no uniform distribution
            data[phase] = (tr.t[:0], np.zeros((0, 0)))
            numbers[phase] = dict(bands=None, f=run.f, frames=int(h.size))
            rows.append(Row(label, word, f"not measurable: {h.size} frames of the second half at the field's zero "
                            "crossing (|t f - k| < 0.02)", MODEL_REDUCED,
                            "NOT met (not measurable)"))
            continue
        c = np.asarray(obs.stroboscopic_cos_theta(tr.u[h]))
        nb, centres, dens = obs.count_bands(c)
        data[phase] = (tr.t[h], c)
        high = centres[dens > 2.0 / 2.0]  # bins above 2x the uniform density on [-1, 1]
        where = ", ".join(f"{x:+.2f}" for x in high[:6]) + (" ..." if high.size > 6 else "")
        numbers[phase] = dict(bands=nb, f=run.f, band_bins=high.tolist(), mean_cos=float(np.mean(c)),
                              frames=int(h.size))
        ours = (f"{nb} band(s), dense bins at cos(theta) = {where}" if nb else "uniform (0 bands)")
        rows.append(Row(label, word, ours + f" ({h.size} frames)", MODEL_REDUCED,
                        verdict(run, nb == want, f"criterion: {want} band(s); band = bins of > 2x uniform density")))
        locked = float(np.mean(obs.phase_locked(c)))
        numbers[phase]["locked_fraction"] = locked
        # the paper's gas is "uncorrelated" (Ref. [13]: collective order sets in with the rollers'
        # synchronisation with the field) and its vortex one band: judged on the lock fraction
        sync_paper, sync_ok, sync_rule = SYNC_CRITERIA.get(phase, ("flocks: two groups", None, None))
        rows.append(Row(f"rollers phase-locked to the field, {phase} (std over periods of the stroboscopic "
                        f"cos(theta) < {obs.LOCK_STD})", sync_paper, f"{100 * locked:.0f} %", MODEL_REDUCED,
                        verdict(run, sync_ok(locked), sync_rule) if sync_ok else ""))
    img = plots.fig11(data, out_dir)
    return FigureResult("fig11", "Stroboscopic cos(theta) of the moments", rows, [img], numbers=numbers,
                        notes=["Sampled once per period at the field's zero crossing (t = k/f).",
                               "A roller that follows the vertical field one turn per period meets its zero crossing "
                               "with a lag fixed by the balance of magnetic and drag torque, whatever its heading or "
                               "rolling sense (mirror symmetry), so phase-locked rollers make one band per locked "
                               "state; two bands need two coexisting states, not two senses. The lone roller's map "
                               "(experiments/rollers/roller_strobe_map.py) has them: at the heading setting, 50 Oe, it is "
                               "chaotic at 20 and 30-35 Hz (no band), bistable at 40 Hz (swings, -1.00 / -0.35) and "
                               "50 Hz (rolls, -0.70 / -0.50), and one rolling band at 60 Hz (-0.50).",
                               "In the ensemble the rollers' dipole coupling smears the flock's two states into one "
                               "band with a tail. Without it (experiments/rollers/roller_flock_bands.py: 220 rollers, 400 "
                               "periods at the heading setting's 40 Hz / 50 Oe) they lock 100 % into the two states, "
                               "two sharp bands, but these are swings forth and back that carry a roller nowhere, "
                               "and there is no flock (|phi_R| 0.06 against 0.11 with it).",
                               "At a fixed field phase the field holds every moment near its last direction, so even "
                               "unsynchronised rollers crowd cos(theta) = -1 at the zero crossing: the band count of "
                               "the pooled values cannot read 'uniform'; the lock fraction tells an uncorrelated gas "
                               "from a synchronised one.",
                               *(describe(runs.rollers(p)) for p in runs.roller_phases)])



def fig4(runs: Runs, out_dir) -> FigureResult:
    """Full-model lone roller: straightness of the path (max lateral deviation / chord), moment turns
    per field period and heading error; the fluid velocity around it at the end."""
    run = runs.single_roller(runs.full_roller_setting())
    res = run.res
    rolls = 0.9 <= res["turns_per_period"] <= 1.1 and res["distance"] >= 1.0
    rows = [Row("path: max lateral deviation from the start-end chord / chord", "close to a straight line",
                f"{100 * res['lateral_deviation']:.2f} % over {res['distance']:.2f} radii", MODEL_FULL,
                verdict(run, res["lateral_deviation"] < 0.05 and res["distance"] >= 1.0,
                         "criterion: < 5 % over at least one radius")),
            Row("moment turns per field period (does it roll?)", "rolls", f"{res['turns_per_period']:.3f}", MODEL_FULL,
                verdict(run, rolls, "criterion: 0.9-1.1 turns per period and >= 1 radius travelled")),
            Row("heading error against the plane of the initial moment", "straight path", f"{res['heading_error_deg']:.1f} deg",
                MODEL_FULL)]
    img = plots.fig4(run, out_dir)
    return FigureResult("fig4", "Single roller: trajectory and flow", rows, [img], notes=[
        describe_roller(run), "Flow panel: fluid particles within one spacing of the roller's centre height, "
        "in-plane velocities, at the end of the run."],
        numbers={k: v for k, v in res.items() if not isinstance(v, list)})



def fig6(runs: Runs, out_dir) -> FigureResult:
    """The reduced vortex's fluid field (wall Stokes flow 3 a above the wall): ring-mean azimuthal
    speed, largest in-plane speed and the fluid's rotational order over the cloud."""
    run = runs.rollers("vortex")
    fl = runs.vortex_flow()
    rows = [Row(f"fluid azimuthal speed {FLOW_HEIGHT:g} a above the wall, ring mean about the centre of mass: peak, "
                "at radius", "a vortex of the fluid (Fig. 6b; Fig. 8a: ~5 mm/s at ~0.7 mm)",
                f"{1e3 * fl['v_peak']:.3f} mm/s at {1e3 * fl['r_peak']:.3f} mm ({fl['frames']} frames)", MODEL_WALL_FLOW,
                "reported (judged in fig8)"),
            Row("largest in-plane fluid speed on the map (last frame)", "-",
                f"{1e3 * fl['plane_speed_max']:.3f} mm/s, beside a roller (the point force's near field)",
                MODEL_WALL_FLOW, "reported"),
            Row("fluid rotational order over the cloud: mean of v_theta / |u| inside the radius of 90 % of the rollers",
                "one vortex", f"{fl['order']:+.3f} (radius {1e3 * fl['r90']:.2f} mm)", MODEL_WALL_FLOW,
                verdict(run, fl["order"] > 0.5, "criterion: > 0.5, the fluid turns with the rollers")),
            Row("phi_R of the colloids in this run (is it a vortex?)", "~1", f"{fl['mean_phi']:+.3f}", MODEL_REDUCED)]
    img = plots.fig6(fl, run, out_dir)
    return FigureResult("fig6", "Vortex fluid-velocity field", rows, [img], notes=[describe(run), flow_note(fl)],
                        numbers=dict(plane_speed_max=fl["plane_speed_max"], order=fl["order"], r90=fl["r90"],
                                     v_peak=fl["v_peak"], r_peak=fl["r_peak"],
                                     w_ring_max_abs=float(np.max(np.abs(fl["w_ring_profile"]))),
                                     phi_R=fl["mean_phi"], height_over_a=FLOW_HEIGHT))


def fig9(runs: Runs, out_dir) -> FigureResult:
    """(a) Full-model roller: centre height above its rest height against time [a]; (b, c) the
    vortex's wall Stokes flow: in-plane streamlines and the vertical section through the eye."""
    run = runs.single_roller(runs.full_roller_setting())
    res = run.res
    rest = res["height_rest_over_a"]
    lift_max = res["height_max_over_a"] - rest
    rows = [Row("colloid lift: max height of the centre above its rest height, / a", "significant lifting "
                "(Fig. 9a, 200 periods; no number given)", f"{lift_max:+.4f} (rest height {rest:.3f} a, "
                f"min {res['height_min_over_a']:.3f} a)", MODEL_FULL),
            ]
    vortex = runs.rollers("vortex")
    fl = runs.vortex_flow()
    peak_h = fl["plane_speed_max"]
    rows += [Row("in-plane streamlines of the vortex (Fig. 9b): fluid rotational order over the cloud", "a large vortex",
                 f"{fl['order']:+.3f} at {FLOW_HEIGHT:g} a above the wall (colloids' phi_R {fl['mean_phi']:+.3f})",
                 MODEL_WALL_FLOW, verdict(vortex, fl["order"] > 0.5, "criterion: > 0.5, the fluid turns with the rollers")),
             Row("vertical section through the eye (Fig. 9c): largest up / down speed", "up- and down-welling",
                 f"{1e3 * fl['w_up']:+.3f} / {1e3 * fl['w_down']:+.3f} mm/s (in-plane max {1e3 * peak_h:.3f} mm/s); "
                 f"ring mean at {FLOW_HEIGHT:g} a within {1e3 * float(np.max(np.abs(fl['w_ring_profile']))):.3f} mm/s",
                 MODEL_WALL_FLOW, verdict(vortex, fl["w_up"] > 0.01 * peak_h and fl["w_down"] < -0.01 * peak_h,
                                           "criterion: both signs, each > 1 % of the in-plane max; local "
                                           "flows only, see the note"))]
    img = plots.fig9(run, out_dir)
    img_flow = plots.fig9_flow(fl, out_dir)
    return FigureResult("fig9", "Colloid height against time; the vortex's 3D flow", rows, [img, img_flow],
                        notes=[describe_roller(run), describe(vortex), flow_note(fl)],
                        numbers=dict(lift_max=lift_max, rest=rest, height_per_period=res["height_mean_over_a_per_period"],
                                     flow_order=fl["order"], w_up=fl["w_up"], w_down=fl["w_down"],
                                     w_ring_max_abs=float(np.max(np.abs(fl["w_ring_profile"]))),
                                     plane_speed_max=peak_h))


RUNNERS = {"fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8,
           "fig9": fig9, "fig10": fig10, "fig11": fig11}
