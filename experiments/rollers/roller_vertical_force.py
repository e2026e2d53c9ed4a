"""Vertical force budget of the full-model lone roller, per field period (a physics measurement).

    python experiments/rollers/roller_vertical_force.py [--omega-tau 6] [--lam 2] [--friction 0.94]
        [--friction-load-max 1] [--n-radius 2] [--periods 4] [--box-x 6] [--box-z 3] [--heading 30]
        [--pressure-closure] [--conserve-volume] [--background-pressure 0.0065] [--out FILE.json]

Runs ``scenes.roller_cases.single_roller(pair=True)`` (two rollers turned 180 deg about z, no
belt flow) and prints, per period, the mean height s/a of roller 0, the mean vertical SPH
hydrodynamic force on it over the buoyant weight W, the mean wall contact push over W, and the
mean in-plane speed over w a; and, at the end of each period, the fluid under roller 0 (the
region below its centre within one radius of its axis, outside the sphere): the number of fluid
particles there and their mean density over rho0, against the start. At the end: the fluid's mean
velocity along roller 0's rolling direction in its half of the cell (|y - y_0| < box_y / 2, the
pair cell being 2 box_y wide), per 1 a band of height, over w a (how much the periodic lane of
the roller and its images box_x ahead and behind is entrained). Behind the "sinks instead of
lifting" finding in the ``validation_rollers`` docstring and the capped friction load of
``contact`` (3.).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report

import numpy as np  # noqa: E402

import _report  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--omega-tau", type=float, default=6.0)
    ap.add_argument("--friction", type=float, default=0.94)
    ap.add_argument("--n-radius", type=int, default=2)
    ap.add_argument("--periods", type=int, default=4)
    ap.add_argument("--box-z", type=float, default=3.0, help="height of the lid above the bottom wall [a]")
    ap.add_argument("--box-x", type=float, default=6.0, help="cell length along x [a]")
    ap.add_argument("--heading", type=float, default=30.0, help="initial moment heading [deg from x]; 0: the "
                    "pair rolls along x in lanes 5 a apart")
    ap.add_argument("--lam", type=float, default=2.0, help="Lambda = m B0 / (I w^2)")
    ap.add_argument("--friction-load-max", type=float, default=None,
                    help="cap on the friction's load factor (1: never above the rest load); default none")
    ap.add_argument("--pressure-closure", action="store_true",
                    help="drop the roller's response to the uniform part of the pressure (rigid docstring)")
    ap.add_argument("--conserve-volume", action="store_true",
                    help="hold the fluid's SPH volume sum m / rho fixed each step (fluid.conserve_volume)")
    ap.add_argument("--background-pressure", type=float, default=0.0,
                    help="constant pressure added to the Tait pressure, in units of rho0 c0^2 (scene option)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    from jaxsph.validation import rollers as VR
    from jaxsph.scenes import roller_cases
    from jaxsph.colloids import contact, rigid

    from jaxsph.scenes.wall_model import WallModel

    wall = WallModel(wall_friction=a.friction, friction_load_max=a.friction_load_max,
                     pressure_closure=a.pressure_closure, conserve_volume=a.conserve_volume,
                     background_pressure=a.background_pressure)
    sc = roller_cases.single_roller(n_radius=a.n_radius, pair=True, omega_tau=a.omega_tau, box_z=a.box_z,
                                    box_x=a.box_x, heading=a.heading, lam=a.lam, wall=wall)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=a.lam, omega_tau=a.omega_tau, b0=1.0)
    dt, _ = VR.roller_dt(sc, drv)
    period = 1.0 / drv["freq"]
    n = int(math.ceil(a.periods * period / dt))
    rec = lambda cs: (cs.sim.t, cs.colloids.R[0], cs.colloids.f_hydro[0], cs.colloids.V[0])
    per_period = int(math.ceil(period / dt))
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt, record=rec)
    cs = sc.state
    nbrs, parts, under, done = sim.allocate(cs), [], [_fluid_under(cs, sc.static, sc.params)], 0
    t_start = time.perf_counter()
    while done < n:  # period by period, so that the fluid under the roller can be looked at in between
        k = min(per_period, n - done)
        cs, nbrs, r = sim.advance(cs, nbrs, k)
        parts.append([np.asarray(x, np.float64) for x in r])
        under.append(_fluid_under(cs, sc.static, sc.params))
        done += k
    wall = time.perf_counter() - t_start
    t, R, Fh, V = (np.concatenate([p[i] for p in parts]) for i in range(4))
    weight = (8.9 - 1.0) * 4.0 / 3.0 * math.pi  # buoyant weight: a = rho0 = g = 1, density ratio 8.9
    z = float(sc.ext.wall.z)
    rows = []
    for k in range(min(a.periods, len(parts))):
        m = (t > k * period) & (t <= (k + 1) * period)
        s = R[m, 2] - z
        push = float(sc.ext.wall.f_contact) * float(np.mean((1.0 / s) ** (contact.POWER + 1)))  # a = 1
        rows.append(dict(period=k + 1, height_over_a=float(s.mean()), f_hydro_z_over_W=float(Fh[m, 2].mean()) / weight,
                         contact_push_over_W=push / weight,
                         speed_over_w_a=float(np.linalg.norm(V[m, :2], axis=1).mean()) / (drv["omega"] * 1.0),
                         **under[k + 1]))
    _report.emit(dict(benchmark="roller_vertical_force", omega_tau=a.omega_tau, lam=a.lam, wall_friction=a.friction,
                      friction_load_max=a.friction_load_max, pressure_closure=a.pressure_closure,
                      conserve_volume=a.conserve_volume, background_pressure=a.background_pressure,
                      p_background=float(sc.params.p_background), heading=a.heading, n_radius=a.n_radius, box_x=a.box_x,
                      box_z=a.box_z, steps=n, dt=dt, n_particles=int(sc.static.n),
                      wall_s_with_compile=wall, particle_steps_per_s=n * int(sc.static.n) / wall,
                      fluid_under_at_start=under[0], rows=rows,
                      lane_fluid_speed_over_w_a=_lane_flow(cs, sc.static, drv["omega"], z), **_report.machine()), a.out)


def _fluid_under(state, static, params):
    """Fluid below roller 0's centre, within one radius (a = 1) of its vertical axis (minimum image
    in x, y), outside the sphere: particle count and mean density over rho0 (= 1 in these units);
    and the mean Tait pressure of the fluid within 2 a of its centre (the pressure level whose
    missing gap share pushes it into the wall without ``pressure_closure``) and of all the fluid."""
    from jaxsph.sph import state as S
    from jaxsph.sph.fluid import tait_pressure

    P = state.sim.particles
    r, rho = np.asarray(P.r, np.float64), np.asarray(P.rho, np.float64)
    fluid = np.asarray(P.kind) == S.FLUID
    c = np.asarray(state.colloids.R[0], np.float64)
    box = np.asarray(static.box, np.float64)
    d = r - c
    d[:, :2] -= box[:2] * np.round(d[:, :2] / box[:2])
    sel = fluid & (d[:, 2] < 0) & (np.hypot(d[:, 0], d[:, 1]) < 1.0) & (np.linalg.norm(d, axis=1) > 1.0)
    p = np.asarray(tait_pressure(P.rho, params), np.float64)
    near = fluid & (np.linalg.norm(d, axis=1) < 2.0)
    return dict(fluid_under_count=int(sel.sum()), fluid_under_rho=float(rho[sel].mean()) if sel.any() else None,
                fluid_p_within_2a=float(p[near].mean()), fluid_p_mean=float(p[fluid].mean()))


def _lane_flow(state, static, omega, z_wall):
    """Mean fluid velocity along roller 0's in-plane velocity, over w a (a = 1), in its half of the
    pair cell, per 1 a band of height above the bottom wall ("0-1 a", ...) and over the whole lane."""
    from jaxsph.sph import state as S

    P = state.sim.particles
    r, v = np.asarray(P.r, np.float64), np.asarray(P.v, np.float64)
    fluid = np.asarray(P.kind) == S.FLUID
    c, V = (np.asarray(x[0], np.float64) for x in (state.colloids.R, state.colloids.V))
    e = V[:2] / max(np.linalg.norm(V[:2]), 1e-30)
    box = np.asarray(static.box, np.float64)
    dy = r[:, 1] - c[1]
    dy -= box[1] * np.round(dy / box[1])
    lane = fluid & (np.abs(dy) < box[1] / 4)
    u = v[:, :2] @ e / omega
    h = r[:, 2] - z_wall
    out = {f"{k}-{k + 1} a": float(u[lane & (h >= k) & (h < k + 1)].mean()) for k in range(int(np.ceil(h[lane].max())))
           if np.any(lane & (h >= k) & (h < k + 1))}
    return dict(out, lane=float(u[lane].mean()), roller=float(np.linalg.norm(V[:2]) / omega))


if __name__ == "__main__":
    main()
