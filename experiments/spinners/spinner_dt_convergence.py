"""Reduced 2D spinners: how the results depend on the time step, and where they spin.

Prints one JSON object. Three measurements (``reduced.spinners_scene``, 25 Oe):

* ``restitution`` -- two spinners, no field, antiparallel moments side by side (they attract,
  no torque), released at rest 3 a apart: rebound / approach relative speed of the head-on
  collision, per steps per period (float64). This is the number the translation step must
  resolve (tests/reduced/test_reduced.py::test_spinner_collision_restitution_is_resolved): 0.81
  converged without the squeeze film (--no-lubrication), 0.087 with it (the default).
* ``ensemble`` -- N spinners at f: mean |period-mean velocity| over the second half, mean
  |period-mean spin| / (2 pi f), bond order <cos 2 theta> of pairs closer than 2.5 a and bonds
  per particle (last frame), per seed and steps per period; also the moments' alignment with
  the field axis <cos 2 phi> (second half: 1 = locked along +-x, ~0 spinning or rocking
  widely) and the bond order split by whether the pair's moments point the same way along x
  (parallel: head to tail along the field, +1) or opposite ways (antiparallel: side by side,
  -1), with the fraction of parallel bonds. Moments locked along +-x keep the random signs
  they start with, so a locked ensemble forms parallel chains bound side by side to
  antiparallel ones, and its overall bond order stays low (50 um, 250 Hz, seeds 0 / 1:
  <cos 2 phi> = 0.98, parallel bonds 0.99 / 0.97, antiparallel -1.00 / -0.99, overall 0.15 / 0.39).
* ``lone`` -- a lone spinner from 8 starts (4 at rest, 4 at omega = 2 pi f): fraction of starts
  spinning at > 0.5 x 2 pi f over the second half, per frequency.

    python experiments/spinners/spinner_dt_convergence.py restitution --spp 40 160 320 5120
    python experiments/spinners/spinner_dt_convergence.py ensemble --f 50 --spp 160 320 --seeds 0 1
    python experiments/spinners/spinner_dt_convergence.py lone --radius 50 --f 50 100 150 200
    python experiments/spinners/spinner_dt_convergence.py ensemble --f 150 --spp 320 --no-lubrication

Each ensemble point (48 spinners, 100 periods, 320 steps per period) takes 10-20 s on 2
shared cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxsph import reduced as R  # noqa: E402
from jaxsph import units  # noqa: E402

H0 = 25.0


def restitution(spp, f=50.0, lubrication=True):
    with jax.enable_x64(True):
        s0, p, st = R.spinners_scene(2, f=f, h0_oe=0.0, n_periods=1, steps_per_period=spp, record_every=1, seed=0,
                                     lubrication=lubrication, dtype=jnp.float64)
        a = float(p.radius)
        s0 = s0._replace(r=jnp.array([[-1.5 * a, 0.0], [1.5 * a, 0.0]]), phi=jnp.array([0.5 * math.pi, -0.5 * math.pi]))
        _, tr = R.simulate_jit(s0, p, st)
        v_rel = np.asarray(tr.v[:, 1, 0] - tr.v[:, 0, 0])
        sep = np.asarray(tr.r[:, 1, 0] - tr.r[:, 0, 0])
    k = int(np.argmin(sep))
    return dict(spp=spp, restitution=float(v_rel[k:].max() / -v_rel[:k].min()), min_sep_over_2a=float(sep[k] / (2 * a)))


def _bonds(r, a, sign=None):
    """Bond order <cos 2 theta> of pairs < 2.5 a and bonds per particle; with ``sign`` (N,) (the
    sign of each moment's x component) also the order of the bonds between parallel and between
    antiparallel moments (NaN where there are none)."""
    d = r[None] - r[:, None]
    dist = np.linalg.norm(d, axis=-1)
    iu = np.triu_indices(r.shape[0], 1)
    near = dist[iu] < 2.5 * a
    c2 = np.cos(2 * np.arctan2(d[..., 1][iu][near], d[..., 0][iu][near]))
    order = float(np.mean(c2)) if near.any() else 0.0
    if sign is None:
        return order, float(2 * near.sum() / r.shape[0])
    par = (sign[:, None] * sign[None])[iu][near] > 0
    mean = lambda x: float(np.mean(x)) if x.size else float("nan")
    return order, float(2 * near.sum() / r.shape[0]), mean(c2[par]), mean(c2[~par]), float(np.mean(par)) if near.any() else float("nan")


def ensemble(f, spp, seed, n=48, periods=100, radius_um=45.0, drag_factor=1.0, fpp=8, moment_emu=2e-6,
             lubrication=True):
    s0, p, st = R.spinners_scene(n, f=f, h0_oe=H0, radius_um=radius_um, moment_emu=moment_emu, n_periods=periods,
                                 steps_per_period=spp, lubrication=lubrication,
                                 record_every=spp // fpp, seed=seed)
    p = p._replace(alpha_t=p.alpha_t * drag_factor, alpha_r=p.alpha_r * drag_factor)
    res = run_and_analyse(s0, p, st, f, fpp, periods)
    res.pop("positions_per_period")
    return dict(f=f, spp=spp, seed=seed, **res)


def run_and_analyse(s0, p, st, f, fpp, periods):
    """Run a spinner ensemble (n_sub raised to resolve the field) and measure the second half:
    speed, spin / (2 pi f), bond order (overall, parallel / antiparallel moments), bonds per
    particle, moment order <cos 2 phi>; plus the per-period arrays the callers may need."""
    n = s0.r.shape[0]
    st = dataclasses.replace(st, n_sub=max(st.n_sub, R.required_n_sub(p, st, f, units.oe_to_tesla(H0))))
    t0 = time.perf_counter()
    _, tr = R.simulate_jit(s0, p, st)
    tr = jax.tree_util.tree_map(np.asarray, tr)
    wall = time.perf_counter() - t0
    om = tr.spin.reshape(periods, fpp, n).mean(axis=1)
    rp = tr.r[fpp - 1:: fpp]
    v = (rp[1:] - rp[:-1]) * f
    h = periods // 2
    sign = np.sign(tr.u[-fpp:, :, 0].mean(axis=0))  # moment sign along the field over the last period
    order, bonds, order_par, order_anti, frac_par = _bonds(rp[-1], float(p.radius), sign)
    phi = np.arctan2(tr.u[h * fpp:, :, 1], tr.u[h * fpp:, :, 0])
    return dict(n_sub=st.n_sub, speed_um_s=float(np.mean(np.linalg.norm(v[h:], axis=-1)) * 1e6),
                spin_over_2pif=float(np.mean(np.abs(om[h:])) / (2 * math.pi * f)), bond_order=order,
                bonds_per_particle=bonds, moment_order=float(np.mean(np.cos(2 * phi))),
                bond_order_parallel=order_par, bond_order_antiparallel=order_anti, parallel_bond_fraction=frac_par,
                finite=bool(np.isfinite(tr.r).all()), wall_s=wall, positions_per_period=rp)


def lone(f, radius_um=45.0, drag_factor=1.0, spp=160, periods=120, n_start=8, moment_emu=2e-6):
    s0, p, st = R.spinners_scene(1, f=f, h0_oe=H0, radius_um=radius_um, moment_emu=moment_emu, n_periods=periods,
                                 steps_per_period=spp,
                                 record_every=spp, seed=0)
    p = p._replace(alpha_t=p.alpha_t * drag_factor, alpha_r=p.alpha_r * drag_factor)
    st = dataclasses.replace(st, n_sub=max(st.n_sub, R.required_n_sub(p, st, f, units.oe_to_tesla(H0))))
    phis = jnp.linspace(0.1, 2 * math.pi, n_start, endpoint=False)
    om0 = jnp.concatenate([jnp.zeros(n_start // 2), jnp.full(n_start - n_start // 2, 2 * math.pi * f)])

    def one(phi0, w0):
        s = s0._replace(phi=jnp.full((1,), phi0, s0.r.dtype), omega=jnp.full((1,), w0, s0.r.dtype))
        return R.simulate(s, p, st)[1].spin[:, 0]

    spin = np.asarray(jax.jit(jax.vmap(one))(phis, om0))
    m = np.mean(np.abs(spin[:, periods // 2:]), axis=1) / (2 * math.pi * f)
    b0 = units.oe_to_tesla(H0)
    w = 2 * math.pi * f
    return dict(f=f, spinning_starts=float(np.mean(m > 0.5)), mean_spin_over_2pif=float(np.mean(m)),
                Lambda=float(p.moment) * b0 / (float(p.inertia) * w * w), w_tau=float(p.inertia) * w / float(p.alpha_r),
                f_c_Hz=float(p.moment) * b0 / (4 * math.pi * float(p.alpha_r)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("restitution", "ensemble", "lone"))
    ap.add_argument("--spp", type=int, nargs="+", default=[40, 80, 160, 320, 640])
    ap.add_argument("--f", type=float, nargs="+", default=[50.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--periods", type=int, default=100)
    ap.add_argument("--radius", type=float, default=45.0, help="particle radius [um]")
    ap.add_argument("--moment", type=float, default=2e-6, help="magnetic moment [emu]")
    ap.add_argument("--drag-factor", type=float, default=1.0, help="multiplies both bulk drag coefficients")
    ap.add_argument("--no-lubrication", action="store_true",
                    help="switch off the squeeze-film pair drag (reduced.spinner_lubrication; on by default)")
    a = ap.parse_args()
    lub = not a.no_lubrication
    if a.what == "restitution":
        rows = [restitution(s, lubrication=lub) for s in a.spp]
    elif a.what == "ensemble":
        rows = [ensemble(f, s, seed, a.n, a.periods, a.radius, a.drag_factor, moment_emu=a.moment, lubrication=lub)
                for seed in a.seeds for f in a.f for s in a.spp]
    else:
        rows = [lone(f, a.radius, a.drag_factor, moment_emu=a.moment) for f in a.f]
    print(json.dumps(dict(benchmark="spinner_dt_convergence", what=a.what, radius_um=a.radius, moment_emu=a.moment,
                          drag_factor=a.drag_factor, lubrication=lub, rows=rows), indent=1))


if __name__ == "__main__":
    main()
