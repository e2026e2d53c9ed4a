"""PNG plots of the reproduced figures (matplotlib, without pyplot): ``figN(..., out_dir)`` writes the figure's PNG
into out_dir and returns its file name (positions in mm or radii, velocities in mm/s, as labelled)."""

from __future__ import annotations

import math
import os

import numpy as np

from jaxsph import plotting
from jaxsph.analysis import observables as obs
from jaxsph.reproduce.settings import FLOW_HEIGHT, spin_threshold

def _plt():
    """The pyplot-free figure helpers (no backend is switched)."""
    return plotting


def _save(fig, out_dir, name):
    """Write ``fig`` as out_dir/name (100 dpi), close it, return the name."""
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return name


def fig2(panels, out_dir):
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.2), squeeze=False)
    for ax, (phase, run, om, rp) in zip(axes[0], panels):
        spin = om[-1]
        thr = spin_threshold(run.f)
        col = np.where(spin < -thr, "tab:red", np.where(spin > thr, "tab:blue", "0.6"))
        r = rp[-1] * 1e3
        ax.scatter(r[:, 0], r[:, 1], c=list(col), s=12)
        ax.set_aspect("equal")
        ax.set_title(f"{phase}: {run.f:g} Hz, {run.h0:g} Oe\nred: clockwise, blue: ccw, grey: not spinning",
                     fontsize=9)
        ax.set_xlabel("x [mm] (field axis)")
        ax.set_ylabel("y [mm]")
    return _save(fig, out_dir, "fig2_structures.png")


def fig3(run, imb, centres, dens, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(np.arange(imb.size), imb, lw=0.8)
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlabel("field period")
    a1.set_ylabel("I = (N+ - N-)/(N+ + N-)")
    a1.set_ylim(-1.05, 1.05)
    a2.bar(centres, dens, width=centres[1] - centres[0])
    a2.set_xlabel("I (second half)")
    a2.set_ylabel("probability density")
    fig.suptitle(f"spinner imbalance, reduced model, {run.f:g} Hz, {run.h0:g} Oe, N = {run.n}")
    return _save(fig, out_dir, "fig3_imbalance.png")


def fig4(run, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    p = run.R[:, :2] - run.R0[:2]
    a1.plot(p[:, 0], p[:, 1], lw=1.2)
    h = math.radians(run.heading)
    L = max(float(np.max(np.linalg.norm(p, axis=1))), 1e-9)
    a1.plot([-L * math.cos(h), L * math.cos(h)], [-L * math.sin(h), L * math.sin(h)], "k:", lw=0.8,
            label="plane of the initial moment")
    a1.set_aspect("equal")
    a1.set_xlabel("x / a")
    a1.set_ylabel("y / a")
    a1.set_title("single roller: path of the centre", fontsize=9)
    a1.legend(fontsize=8)
    r, v = run.fluid_r, run.fluid_v
    c = run.R_end_in_box  # the fluid positions are in the periodic box, the track is unwrapped
    zc = c[2]
    sl = np.abs(r[:, 2] - zc) < run.dx
    a2.quiver(r[sl, 0], r[sl, 1], v[sl, 0], v[sl, 1], np.hypot(v[sl, 0], v[sl, 1]), cmap="viridis")
    a2.add_patch(plt.Circle((c[0], c[1]), 1.0, fill=False, color="r"))
    a2.set_aspect("equal")
    a2.set_xlabel("x / a")
    a2.set_ylabel("y / a")
    a2.set_title("fluid velocity in the plane of the centre (end of run)", fontsize=9)
    return _save(fig, out_dir, "fig4_single_roller.png")


def fig9(run, out_dir):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    s = run.R[:, 2] - run.z_wall
    ax.plot(run.t / run.period, s - 1.0)
    ax.axhline(run.res["height_rest_over_a"] - 1.0, color="k", ls=":", lw=0.8, label="contact rest height")
    ax.set_xlabel("t / field period")
    ax.set_ylabel("(D_c - a) / a")
    ax.legend(fontsize=8)
    return _save(fig, out_dir, "fig9_height.png")


def _flow_axes(fl):
    return fl["xs"] / fl["radius"], fl["zs"] / fl["radius"]


def fig6(fl, run, out_dir):
    plt = _plt()
    x, _ = _flow_axes(fl)
    u = fl["plane"]
    speed = 1e3 * np.linalg.norm(u[..., :2], axis=-1)
    fig, ax = plt.subplots(figsize=(5.4, 4.6))
    im = ax.pcolormesh(x, x, speed, shading="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label="in-plane fluid speed [mm/s]")
    step = max(1, x.size // 20)
    ax.quiver(x[::step], x[::step], u[::step, ::step, 0], u[::step, ::step, 1], color="w", width=0.003)
    r = (run.traj.r[-1] * np.array([1.0, 1.0 if fl["mean_phi"] >= 0 else -1.0]) - fl["com"]) / fl["radius"]
    ax.scatter(r[:, 0], r[:, 1], s=4, c="r", label="rollers")
    ax.set_aspect("equal")
    ax.set_xlabel("x / a (from the centre of mass)")
    ax.set_ylabel("y / a")
    ax.set_title(f"fluid {FLOW_HEIGHT:g} a above the wall, last frame ({run.f:g} Hz, {run.h0:g} Oe)\n"
                 "wall Stokes flow of the reduced rollers", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, out_dir, "fig6_vortex_flow.png")


def fig9_flow(fl, out_dir):
    plt = _plt()
    x, z = _flow_axes(fl)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw=dict(width_ratios=[1, 1.4]))
    u = fl["plane"]
    a1.streamplot(x, x, u[..., 0], u[..., 1], color=1e3 * np.linalg.norm(u[..., :2], axis=-1), density=1.2,
                  linewidth=0.7, cmap="viridis")
    a1.set_aspect("equal")
    a1.set_xlabel("x / a")
    a1.set_ylabel("y / a")
    a1.set_title(f"(b) in-plane streamlines, {FLOW_HEIGHT:g} a above the wall", fontsize=9)
    s = fl["section"]
    im = a2.pcolormesh(x, z, 1e3 * s[..., 1], shading="auto", cmap="RdBu_r")
    fig.colorbar(im, ax=a2, label="u_y through the section [mm/s]")
    a2.streamplot(x, z, np.nan_to_num(s[..., 0]), np.nan_to_num(s[..., 2]), color="k", density=1.0, linewidth=0.5)
    a2.set_xlabel("x / a (through the centre of mass)")
    a2.set_ylabel("z / a")
    a2.set_title("(c) vertical section through the eye: (u_x, u_z) streamlines", fontsize=9)
    return _save(fig, out_dir, "fig9_vortex_flow.png")


def fig5(run, out_dir):
    plt = _plt()
    tr = run.traj
    r, v = tr.r[-1] * 1e3, tr.v[-1]
    rgb = np.asarray(obs.flock_colours(v))
    fig, ax = plt.subplots(figsize=(4.8, 4.6))
    ax.scatter(r[:, 0], r[:, 1], c=rgb, s=18, edgecolors="k", linewidths=0.2)
    ax.quiver(r[:, 0], r[:, 1], v[:, 0], v[:, 1], color="0.3", width=0.003)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"rollers, {run.f:g} Hz, {run.h0:g} Oe, last frame\ncolour = direction of motion (Fig. 5 rule)",
                 fontsize=9)
    return _save(fig, out_dir, "fig5_flocks.png")


def fig7(series, corr, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for phase, (x, c) in corr.items():
        a1.plot(x, c, label=phase)
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlabel("r / a")
    a1.set_ylabel("C(r) (colloid velocities)")
    a1.legend()
    for phase, (t, phi) in series.items():
        a2.plot(t, phi, lw=0.8, label=phase)
    a2.set_xlabel("t [s]")
    a2.set_ylabel("phi_R")
    a2.set_ylim(-1.05, 1.05)
    a2.legend()
    return _save(fig, out_dir, "fig7_correlation_phiR.png")


def fig8(R, V, out_dir, curve=(), fl=None):
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax.plot(R * 1e3, V * 1e3, "o-", label="ours (reduced model, colloids)")
    if fl is not None:
        ax.plot(fl["radii"] * 1e3, fl["vt_profile"] * 1e3, "^-", label=f"ours: fluid {FLOW_HEIGHT:g} a up (wall Stokes flow)")
    ax.plot([0.7], [5.0], "s", color="k", label="paper: peak ~5 mm/s at ~0.7 mm")
    ax.set_xlabel("distance from centre [mm]")
    ax.set_ylabel("azimuthal velocity [mm/s]")
    ax.legend(fontsize=8)
    if curve:
        wt = [c["omega_tau"] for c in curve]
        bx.plot(wt, [c["speed_over_w_a"] for c in curve], "o-", label="ours: V/(w a), full model, contact friction")
        bx.plot(wt, [c["slip_factor"] for c in curve], "^:", label="ours: V/(|Omega| a)")
        for c in curve:
            bx.annotate(f"Lambda {c['lam']:g}", (c["omega_tau"], c["speed_over_w_a"]), textcoords="offset points",
                        xytext=(0, 8), ha="center", fontsize=7)
    for y in (0.2, 0.35):
        bx.axhline(y, color="0.5", ls="--", lw=0.7)
    bx.axhspan(0.25, 0.3, color="0.85", label="paper: 0.25-0.3 (20-60 Hz)")
    bx.set_xlabel("w tau (nondimensional drive frequency)")
    bx.set_ylabel("slipping factor alpha_s")
    bx.set_ylim(0.0, 0.5)
    bx.legend(fontsize=8)
    return _save(fig, out_dir, "fig8_vortex_profile.png")


def fig10(t, eye, freqs, power, fp, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    a1.plot(t, eye[:, 0] * 1e3, label="x", color="tab:blue")
    a1.plot(t, eye[:, 1] * 1e3, label="y", color="tab:red")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("eye position [mm]")
    a1.legend()
    a2.plot(freqs[1:], power[1:])
    a2.axvline(0.22, color="k", ls="--", lw=0.8, label="paper 0.22 Hz")
    a2.axvline(fp, color="tab:orange", lw=0.8, label=f"ours {fp:.3f} Hz")
    a2.set_xscale("log")
    a2.set_xlabel("frequency [Hz]")
    a2.set_ylabel("power")
    a2.legend(fontsize=8)
    return _save(fig, out_dir, "fig10_eye_spectrum.png")


def fig11(data, out_dir):
    """Top: each roller's stroboscopic cos(theta) against time (the paper's panels); bottom: the
    pooled density, which the overlapping dots of the top row hide (2x uniform dashed)."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(data), figsize=(4 * len(data), 6.2), squeeze=False,
                             gridspec_kw=dict(height_ratios=[3, 2]))
    for k, (phase, (t, c)) in enumerate(data.items()):
        ax, hx = axes[0, k], axes[1, k]
        n = c.shape[1]
        cols = plt.colormap("viridis")(np.linspace(0, 1, n))
        for i in range(n):
            ax.plot(t, c[:, i], ".", ms=1.5, color=cols[i])
        ax.set_ylim(-1.05, 1.05)
        ax.set_title(phase)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("cos(theta)")
        if c.size:
            hx.hist(np.ravel(c), bins=20, range=(-1, 1), density=True, color="0.4")
        hx.axhline(1.0, color="r", ls="--", lw=1)
        hx.set_xlabel("cos(theta)")
        hx.set_ylabel("density")
    fig.tight_layout()
    return _save(fig, out_dir, "fig11_cos_theta.png")

