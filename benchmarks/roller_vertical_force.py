"""Vertical force budget of the full-model lone roller, per field period (a physics measurement).

    python benchmarks/roller_vertical_force.py [--omega-tau 6] [--friction 0.94] [--n-radius 2]
        [--periods 4] [--out FILE.json]

Runs ``scenes.roller_cases.single_roller(pair=True)`` (two rollers turned 180 deg about z, no
belt flow) and prints, per period, the mean height s/a of roller 0, the mean vertical SPH
hydrodynamic force on it over the buoyant weight W, the mean wall contact push over W, and the
mean in-plane speed over w a. Behind the "sinks instead of lifting" finding in the
``validation_rollers`` docstring.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import _report  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--omega-tau", type=float, default=6.0)
    ap.add_argument("--friction", type=float, default=0.94)
    ap.add_argument("--n-radius", type=int, default=2)
    ap.add_argument("--periods", type=int, default=4)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    from jaxsph import validation_rollers as VR
    from jaxsph.scenes import roller_cases
    from jaxsph.validation_colloids import advance_recorded

    sc = roller_cases.single_roller(n_radius=a.n_radius, pair=True, wall_friction=a.friction, omega_tau=a.omega_tau)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=a.omega_tau, b0=1.0)
    dt, _ = VR.roller_dt(sc, drv)
    period = 1.0 / drv["freq"]
    n = int(math.ceil(a.periods * period / dt))
    rec = lambda cs: (cs.sim.t, cs.colloids.R[0], cs.colloids.f_hydro[0], cs.colloids.V[0])
    _, (t, R, Fh, V) = advance_recorded(sc, dt, n, rec, 500)
    weight = (8.9 - 1.0) * 4.0 / 3.0 * math.pi  # buoyant weight: a = rho0 = g = 1, density ratio 8.9
    z = float(sc.ext.wall.z)
    rows = []
    for k in range(a.periods):
        m = (t > k * period) & (t <= (k + 1) * period)
        s = R[m, 2] - z
        push = float(sc.ext.wall.f_contact) * float(np.mean((1.0 / s) ** 25))
        rows.append(dict(period=k + 1, height_over_a=float(s.mean()), f_hydro_z_over_W=float(Fh[m, 2].mean()) / weight,
                         contact_push_over_W=push / weight,
                         speed_over_w_a=float(np.linalg.norm(V[m, :2], axis=1).mean()) / (drv["omega"] * 1.0)))
    _report.emit(dict(benchmark="roller_vertical_force", omega_tau=a.omega_tau, wall_friction=a.friction,
                      n_radius=a.n_radius, steps=n, dt=dt, rows=rows, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
