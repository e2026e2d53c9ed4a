"""Reduced 2D spinners: rotating clusters at 50 Hz and wires at 150 Hz vs drag, moment and start.

Runs the ensemble of ``reduced.spinners_scene`` (48 spinners, 25 Oe, 45 um, squeeze film on,
320 steps per period, 100 periods) at an effective rotational drag alpha_r = c x 8 pi mu a^3
(c = 1: bulk Stokes), a moment (--moment, default 2e-6 emu), an optional viscosity factor on
every drag (--viscosity-factor 0.5: a sphere half immersed in a flat clean interface) and the
moments' initial directions (``initial_moments``: "random" in-plane angles, or "aligned": all
along +x, as after the field is switched on / a DC pre-alignment). Prints (and with --out
writes) one JSON object; per run:

* ``spin_over_2pif``  mean |period-mean spin| / (2 pi f) over the second half;
* ``bond_order``      <cos 2 theta> of pairs closer than 2.5 a in the last frame (theta the pair
                      angle to the field axis x; 1 = chains along the field, ~0 isotropic), and
                      its mean / min over the periods of the second half;
* ``bonds_per_particle``, ``speed_um_s`` (mean |period-mean velocity|, second half), the moments'
  alignment <cos 2 phi> with the field axis (second half), and the bond order split into
  parallel / antiparallel moment pairs (``spinner_dt_convergence._bonds``);
* ``lone``            a lone spinner's spinning fraction (8 starts) and mean spin at each
                      frequency, and f_c = m B0 / (4 pi alpha_r) (``spinner_dt_convergence.lone``).

The scan and the setting it found (numbers in ``reduced.spinners_scene``):

    python experiments/spinners/spinner_phases.py --c 1.5 2 2.5 --start random aligned --seeds 0 1
    python experiments/spinners/spinner_phases.py --c 0.5 --moment 0.4e-6 --start aligned random --seeds 0 1 2 3
    python experiments/spinners/spinner_phases.py --c 0.5 --moment 0.4e-6 --start aligned --spp 640 --lone-f

Each ensemble run takes 6-12 s on 2 shared cores (20 s at 640 steps per period); the lone
check ~2 s per frequency.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxsph import reduced as R  # noqa: E402
from jaxsph import units  # noqa: E402

import _report  # noqa: E402
from spinner_dt_convergence import _bonds, lone, run_and_analyse  # noqa: E402

H0 = 25.0
WATER = R.WATER_VISCOSITY


def bulk_alpha_r(radius_um, viscosity=WATER):
    return 8 * math.pi * viscosity * units.um_to_m(radius_um) ** 3


def ensemble(f, c, start, seed, spp=320, n=48, periods=100, radius_um=45.0, fpp=8, moment_emu=2e-6,
             viscosity_factor=1.0):
    mu = viscosity_factor * WATER
    s0, p, st = R.spinners_scene(n, f=f, h0_oe=H0, radius_um=radius_um, moment_emu=moment_emu, viscosity=mu,
                                 alpha_r=c * bulk_alpha_r(radius_um, mu),
                                 n_periods=periods, steps_per_period=spp, record_every=spp // fpp, seed=seed,
                                 initial_moments=start)
    res = run_and_analyse(s0, p, st, f, fpp, periods)
    rp = res.pop("positions_per_period")
    # bond order per period over the second half (how steady the last frame's number is)
    orders = [_bonds(rp[k], float(p.radius))[0] for k in range(periods // 2, periods)]
    return dict(f=f, c=c, start=start, seed=seed, spp=spp, **res,
                bond_order_second_half_mean=float(np.mean(orders)), bond_order_second_half_min=float(np.min(orders)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--c", type=float, nargs="+", default=[1.5, 2.0, 2.5], help="alpha_r / (8 pi mu a^3)")
    ap.add_argument("--start", nargs="+", default=["random", "aligned"], choices=("random", "aligned"))
    ap.add_argument("--f", type=float, nargs="*", default=[50.0, 150.0], help="ensemble frequencies (none: lone only)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--spp", type=int, default=320)
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--periods", type=int, default=100)
    ap.add_argument("--radius", type=float, default=45.0, help="particle radius [um]")
    ap.add_argument("--moment", type=float, default=2e-6, help="magnetic moment [emu]")
    ap.add_argument("--viscosity-factor", type=float, default=1.0,
                    help="scales the viscosity of every drag (alpha_t, alpha_r, squeeze film); 0.5: a sphere "
                         "half immersed in a flat clean interface")
    ap.add_argument("--lone-f", type=float, nargs="*", default=[50.0, 75.0, 100.0, 125.0, 150.0],
                    help="frequencies of the lone-spinner check (none: skip it)")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args()
    rows, lone_rows = [], []
    for c in a.c:
        if a.lone_f:
            lone_rows.append(dict(c=c, rows=[lone(f, a.radius, drag_factor=c * a.viscosity_factor, moment_emu=a.moment) for f in a.lone_f]))
        for start in a.start:
            for seed in a.seeds:
                for f in a.f:
                    r = ensemble(f, c, start, seed, a.spp, a.n, a.periods, a.radius, moment_emu=a.moment,
                                 viscosity_factor=a.viscosity_factor)
                    print(f"# c={c:g} {start} seed={seed} f={f:g}: spin {r['spin_over_2pif']:.3f} order "
                          f"{r['bond_order']:.2f} bonds {r['bonds_per_particle']:.2f} speed {r['speed_um_s']:.0f} "
                          f"({r['wall_s']:.0f} s)", file=sys.stderr, flush=True)
                    rows.append(r)
    _report.emit(dict(benchmark="spinner_phases", h0_oe=H0, radius_um=a.radius, moment_emu=a.moment,
                      viscosity_factor=a.viscosity_factor, n=a.n, periods=a.periods,
                      spp=a.spp, lone=lone_rows, rows=rows, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
