"""The fluid's mean pressure and the rollers' vertical force in a small full-model roller ensemble,
per field period, with and without ``pressure_closure`` and ``conserve_volume``.

    python experiments/rollers/roller_ensemble_pressure_drift.py [--closure 0 1] [--conserve-volume 0 1]
        [--background-pressure 0.0065] [--periods 3] [--n-colloids 36] [--n-lateral 24] [--out FILE.json]

``scenes.roller_cases.roller_ensemble`` at its defaults (a = 1.5 dx, w tau = 2, Lambda = 2, lid
4.67 a above the wall) but fewer rollers in a smaller box (36 in 24 x 24 x 7 fluid sites by
default: the same number per area as the paper-size 220 in 56 x 56). For every combination of the
two options it runs ``--periods`` field periods and reports, per period: the mean Tait pressure of
the fluid at the period's end, also over rho0 c0^2 (it starts hydrostatic, ~2.3 in these units);
the mean height of the rollers above the wall over a; and the period-mean vertical SPH force on the
rollers over their buoyant weight W = (rho_c - rho0) g V (the hydrodynamic part only: buoyancy plus
lift). --background-pressure: the scenes' stated background pressure, in units of rho0 c0^2 (the scene
option; 0 by default). Behind the ``fluid.conserve_volume`` numbers of the README's Status section.

Each row also spreads the rollers' period-mean heights (over a, above the wall): the 10 / 50 / 90 %
quantiles, the maximum, and how many are above 1.5 a and 2 a. For the rollers above 1.5 a it gives the
horizontal distance to their nearest other roller at the period's end (over a): below 2 means that one
sits partly over a neighbour (climbing), 2 or more that it lifted clear of the others.
``heights_end_over_a`` lists every roller's height at the period's end.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report

import numpy as np  # noqa: E402

import _report  # noqa: E402


def height_spread(h: np.ndarray, r_end: np.ndarray, box_xy) -> dict:
    """Spread of the rollers' heights over one period. h: (steps, n) heights above the wall over a;
    r_end: (n, 3) positions at the period's end (a = 1); box_xy: the periodic lengths in x and y."""
    hm = h.mean(axis=0)
    q10, q50, q90 = np.quantile(hm, [0.1, 0.5, 0.9])
    xy = r_end[:, :2]
    dxy = xy[:, None, :] - xy[None, :, :]
    dxy -= np.asarray(box_xy) * np.round(dxy / np.asarray(box_xy))  # nearest periodic image
    d = np.linalg.norm(dxy, axis=-1)
    np.fill_diagonal(d, np.inf)
    high = np.flatnonzero(hm > 1.5)
    return dict(height_q10_q50_q90=[float(q10), float(q50), float(q90)], height_max=float(hm.max()),
                n_above_1p5a=int(high.size), n_above_2a=int(np.sum(hm > 2.0)),
                high_rollers_nearest_xy_over_a=[round(float(d[i].min()), 3) for i in high],
                heights_end_over_a=[round(float(x), 4) for x in h[-1]])


def run(closure: bool, conserve: bool, periods: int, n_colloids: int, n_lateral: int,
        background_pressure: float = 0.0) -> dict:
    from jaxsph.colloids import rigid
    from jaxsph.validation import rollers as VR
    from jaxsph.sph.fluid import tait_pressure
    from jaxsph.scenes import roller_cases
    from jaxsph.scenes.wall_model import WallModel

    wall = WallModel(lid_contact=True, pressure_closure=closure, conserve_volume=conserve,
                     background_pressure=background_pressure)
    sc = roller_cases.roller_ensemble(n_colloids=n_colloids, n_lateral=n_lateral, wall=wall)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)  # the scene's
    dt, _ = VR.roller_dt(sc, drv)
    per_period = int(math.ceil(1.0 / drv["freq"] / dt))
    weight = (8.9 - 1.0) * 4.0 / 3.0 * math.pi  # a = rho0 = g = 1
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt,
                                 record=lambda cs: (cs.colloids.R[:, 2], cs.colloids.f_hydro[:, 2]))
    cs, nf = sc.state, sc.static.n_fluid
    nbrs = sim.allocate(cs)
    rho_c2 = float(sc.params.rho0 * sc.params.c0**2)
    z_wall = float(sc.ext.wall.z)
    rows, t0 = [], time.perf_counter()
    for k in range(periods):
        cs, nbrs, (z, fz) = sim.advance(cs, nbrs, per_period)
        p = float(np.mean(np.asarray(tait_pressure(cs.sim.particles.rho[:nf], sc.params), np.float64)))
        rows.append(dict(period=k + 1, fluid_p_mean=p, fluid_p_over_rho0_c0sq=p / rho_c2,
                         height_over_a=float(np.mean(np.asarray(z, np.float64))) - z_wall,
                         f_hydro_z_over_W=float(np.mean(np.asarray(fz, np.float64))) / weight,
                         **height_spread(np.asarray(z, np.float64) - z_wall,
                                         np.asarray(cs.colloids.R, np.float64), sc.static.box[:2])))
    return dict(pressure_closure=closure, conserve_volume=conserve, background_pressure=background_pressure,
                p_background=float(sc.params.p_background), n_particles=int(sc.static.n), dt=dt,
                steps_per_period=per_period, wall_s=time.perf_counter() - t0, rows=rows)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--closure", type=int, nargs="+", default=[0, 1], choices=[0, 1])
    ap.add_argument("--conserve-volume", type=int, nargs="+", default=[0, 1], choices=[0, 1])
    ap.add_argument("--background-pressure", type=float, default=0.0,
                    help="stated background pressure in units of rho0 c0^2 (scene option)")
    ap.add_argument("--periods", type=int, default=3)
    ap.add_argument("--n-colloids", type=int, default=36)
    ap.add_argument("--n-lateral", type=int, default=24)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    runs = [run(bool(c), bool(v), a.periods, a.n_colloids, a.n_lateral, a.background_pressure)
            for c, v in itertools.product(a.closure, a.conserve_volume)]
    _report.emit(dict(benchmark="roller_ensemble_pressure_drift", n_colloids=a.n_colloids, n_lateral=a.n_lateral,
                      periods=a.periods, runs=runs, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
