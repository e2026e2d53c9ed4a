"""Analysis of a full-model roller-ensemble run: the `jaxsph run` output of
``scenes.roller_cases.roller_ensemble`` (e.g. ``examples/roller_ensemble.toml``).

    summary = analyse_run("ensemble.h5")       # a finished or a partial (``.partial``) output

reads only the colloid series (``/colloids``, one row per snapshot) and the run attributes,
rebuilds the scene from the stored config for the drive, the wall, the trap centre and the
body-frame moments, and returns plain numbers and lists (JSON-ready). Units are the scene's
(nondimensional: a = 1, rho0 = nu = 1; times also in field periods T = 1 / f).

Per snapshot:
  * ``phi_R``: rotational order about the trap centre (``observables.rotational_order``);
  * ``speed_over_wa``: mean in-plane centre speed / (omega a), omega = 2 pi f the field's;
  * ``spin_over_w``: mean in-plane angular velocity |Omega_par| / omega;
  * ``slip``: mean |V_par| / mean |Omega_par| a (every in-plane motion counts, also pushes by
    the dipole, steric and trap forces), and ``slip_along``: sum V . (a Omega x z) / sum
    a^2 |Omega_par|^2, the velocity along each roller's own no-slip rolling velocity (the
    slipping factor alpha_s; negative if rollers move against their rolling);
  * ``climbed``: fraction of rollers with the centre above 1.5 a (off the wall, on a neighbour);
  * ``height``: mean, min and max (z - z_wall) / a of the centres (rest height ``s_rest``);
  * ``min_gap``: closest centre distance (minimum image) / (2 a);
  * ``cos_theta``: vertical component of every moment at the field's zero crossings
    (snapshots at t f within 0.02 of an integer, ``observables.stroboscopic_frames``), with the
    number of bands (``observables.count_bands``) and the phase-locked fraction.

Per whole field period k (``per_period``, snapshots with k <= t f < k + 1, a snapshot at a
zero crossing opening the period it starts): the means of
``phi_R``, ``abs_phi_R``, ``slip_along``, ``speed_over_wa``, ``height_mean``, ``climbed``, the
highest centre ``height_max``, and the stroboscopic ``cos_theta`` (mean and spread over the
rollers) at the zero crossing that ends the period, where a snapshot falls on it.

``wall_s``: finished - created of the output (None for a partial file; a resumed run counts
the time it was stopped too).
"""

from __future__ import annotations

import json
import math

import h5py
import numpy as np

from jaxsph.analysis import observables as obs
from jaxsph.errors import InputError

# jaxsph.scenes and jaxsph.colloids (which load the SPH code and jax-md) are imported inside the
# functions that need them: ``import jaxsph.analysis`` stays light for the reduced-model paths.

STROBE_TOL = 0.02  # periods: a snapshot within this of an integer t f is at a zero crossing
CLIMBED = 1.5  # centre height / a above which a roller is counted as off the wall (on a neighbour)


def read_tracks(path) -> dict:
    """The colloid series and run attributes of a finished or partial output, rows written so
    far only (``step >= 0``)."""
    try:
        f = h5py.File(path, "r", locking=False)
    except (OSError, FileNotFoundError) as exc:
        raise InputError(f"cannot open {path}: {' '.join(str(exc).split())}") from None
    with f:
        if "colloids" not in f or "step" not in f:
            raise InputError(f"{path}: not a jaxsph output of a colloid scene (no /colloids or /step)")
        step = f["step"][()]
        k = int(np.sum(step >= 0))
        if k < 2:
            raise InputError(f"{path}: {k} snapshot(s) written; the analysis needs at least 2")
        out = {name: np.asarray(f["colloids"][name][:k], np.float64) for name in f["colloids"]}
        out["time"] = np.asarray(f["time"][:k], np.float64)
        out["step"] = step[:k]
        out["attrs"] = {a: (v.item() if isinstance(v, np.generic) else v) for a, v in f.attrs.items()}
    return out


def _scene(config_json: str):
    """The scene of a stored run config (validated again, so sub-tables become their dataclass)."""
    from jaxsph import config

    cfg = config.validate(json.loads(config_json), source="the run's stored config")
    return config.run_scenes()[cfg.scene_name](**cfg.scene_kwargs)


def _min_gap(R, box, radius):
    """Closest centre distance / (2 a), minimum image across the periodic x and y sides."""
    from jaxsph.colloids.magnetics import pair_vectors

    _, dist, _, mask = pair_vectors(R, period=[box[0], box[1], 0.0])
    return float(np.min(np.where(np.asarray(mask), np.asarray(dist), np.inf)) / (2 * radius))


def _per_period(phase, fields: dict, cz, strobe) -> list:
    """One row per whole period k of the snapshot phases t f (module docstring): the means of
    each (snapshots,) series in ``fields`` over k - tol <= t f < k + 1 - tol (tol = STROBE_TOL), and the stroboscopic
    cos(theta) (cz: (snapshots, rollers)) at the zero crossing t f = k + 1 if a frame is there."""
    rows = []
    tol = STROBE_TOL  # a snapshot this close to a zero crossing opens the period it starts
    last = float(phase[-1])
    for k in range(int(math.floor(last + tol))):
        m = (phase >= k - tol) & (phase < k + 1 - tol)
        if not m.any():
            continue
        row = dict(period=k + 1, snapshots=int(m.sum()))
        row.update({key: (float(v[m].max()) if key == "height_max" else float(v[m].mean())) for key, v in fields.items()})
        at_end = [i for i in strobe if round(float(phase[i])) == k + 1]
        if at_end:
            c = cz[at_end[0]]
            row.update(cos_theta_mean=float(c.mean()), cos_theta_std=float(c.std()))
        rows.append(row)
    return rows


def analyse_run(path, *, skip_periods: float = 1.0, scene=None) -> dict:
    """Observables of a roller-ensemble output (module docstring); ``skip_periods``: the start-up
    left out of the means (the ``late`` entries average the second half of what is left).
    ``scene``: the built scene, if at hand (else rebuilt from the stored config)."""
    from jaxsph.colloids import rigid

    d = read_tracks(path)
    sc = scene if scene is not None else _scene(d["attrs"]["config_json"])
    f = float(sc.ext.freq)
    if not f > 0:
        raise InputError(f"{path}: the scene's field frequency is {f}; this analysis needs an AC drive")
    w, a = 2 * math.pi * f, float(np.asarray(sc.bodies.radius)[0])
    z_wall = float(sc.ext.wall.z)
    centre = np.asarray(sc.ext.centre, np.float64)[:2]
    box = np.asarray(sc.static.box, np.float64)
    R, V, om, q = d["R"], d["V"], d["omega"], d["orient"]
    t = d["time"]
    s_rest = float(np.mean(np.asarray(sc.state.colloids.R)[:, 2]) - z_wall) / a
    v_par = np.linalg.norm(V[..., :2], axis=-1)
    om_par = np.linalg.norm(om[..., :2], axis=-1)
    # velocity along the no-slip rolling velocity a Omega x z (= a (Omega_y, -Omega_x)): sign-aware
    roll = V[..., 0] * om[..., 1] - V[..., 1] * om[..., 0]
    phi = np.array([float(obs.rotational_order(R[k, :, :2], V[k, :, :2], centre)) for k in range(len(t))])
    hz = (R[..., 2] - z_wall) / a
    mb = np.asarray(sc.bodies.moment_body, np.float64)
    mw = np.stack([np.einsum("nij,nj->ni", np.asarray(rigid.rotation(q[k], 3)), mb) for k in range(len(t))])
    cz = mw[..., 2] / np.linalg.norm(mw, axis=-1)
    strobe = strobe_all = np.asarray(obs.stroboscopic_frames(t, f, tol=STROBE_TOL))
    gap = np.array([_min_gap(R[k], box, a) for k in range(len(t))])
    series = dict(t=t.tolist(), t_over_T=(t * f).tolist(), phi_R=phi.tolist(),
                  speed_over_wa=(v_par.mean(1) / (w * a)).tolist(), spin_over_w=(om_par.mean(1) / w).tolist(),
                  slip=(v_par.mean(1) / np.maximum(om_par.mean(1) * a, 1e-30)).tolist(),
                  slip_along=(roll.sum(1) / np.maximum(a * np.sum(om_par ** 2, 1), 1e-30)).tolist(),
                  climbed=np.mean(hz > CLIMBED, 1).tolist(),
                  height_mean=hz.mean(1).tolist(), height_min=hz.min(1).tolist(), height_max=hz.max(1).tolist(),
                  min_gap=gap.tolist())
    keep = t * f >= skip_periods
    if keep.sum() < 2:
        raise InputError(f"{path}: {keep.sum()} snapshot(s) after the first {skip_periods} period(s); run longer")
    late = keep & (t >= 0.5 * (t[keep][0] + t[-1]))

    def means(mask):
        return dict(phi_R=float(phi[mask].mean()), abs_phi_R=float(np.abs(phi[mask]).mean()),
                    speed_over_wa=float(v_par[mask].mean() / (w * a)), spin_over_w=float(om_par[mask].mean() / w),
                    slip=float(v_par[mask].mean() / max(om_par[mask].mean() * a, 1e-30)),
                    slip_along=float(roll[mask].sum() / max(a * np.sum(om_par[mask] ** 2), 1e-30)),
                    climbed=float(np.mean(hz[mask] > CLIMBED)),
                    height_mean=float(hz[mask].mean()), lift_max=float(hz[mask].max() - s_rest),
                    min_gap=float(gap[mask].min()))

    strobe = strobe[keep[strobe]]
    cs = cz[strobe]
    strobe_stats = dict(frames=int(cs.shape[0]))
    if cs.shape[0] >= 1:
        strobe_stats.update(mean=float(cs.mean()), bands=int(obs.count_bands(cs.ravel())[0]))
    if cs.shape[0] >= 2:  # the lock is a spread over periods
        strobe_stats.update(locked_fraction=float(np.mean(np.asarray(obs.phase_locked(cs)))))
    per_period = _per_period(t * f, dict(phi_R=phi, abs_phi_R=np.abs(phi), slip_along=np.asarray(series["slip_along"]),
                                         speed_over_wa=v_par.mean(1) / (w * a), height_mean=hz.mean(1),
                                         climbed=np.mean(hz > CLIMBED, 1), height_max=hz.max(1)), cz, strobe_all)
    att = d["attrs"]
    wall = None
    if att.get("created") and att.get("finished"):
        from datetime import datetime

        wall = (datetime.fromisoformat(att["finished"]) - datetime.fromisoformat(att["created"])).total_seconds()
    return dict(path=str(path), scene=att.get("scene"), n_colloids=int(R.shape[1]), n_particles=att.get("n_particles"),
                dt=att.get("dt"), n_steps=att.get("n_steps"), steps_done=int(d["step"][-1]),
                complete=bool(att.get("complete", False)), created=att.get("created"), finished=att.get("finished"), wall_s=wall,
                freq=f, period=1.0 / f, periods_done=float(t[-1] * f), radius=a, s_rest=s_rest,
                after_start=means(keep), late=means(late), stroboscopic=strobe_stats, per_period=per_period,
                series=series)
