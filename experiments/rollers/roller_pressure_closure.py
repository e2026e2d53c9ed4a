"""What the missing gap fluid does to a sphere on the wall, with and without the pressure closure.

    python experiments/rollers/roller_pressure_closure.py [--n-radius 2 3 4] [--out FILE.json]

No SPH fluid particle fits in the rest gap under a roller (0.096 a < dx), so the symmetric pair
sum's response to a uniform pressure does not cancel over the sphere (``rigid`` docstring,
"Pressure closure"). Per resolution (SPH spacings per radius) this measures, on the initial
state (no flow):

* ``uniform_push``: the vertical SPH force on a sphere held at the rest gap
  (``scenes.roller_cases.wall_rolling``, one sphere, no gravity) per unit of a uniform
  background pressure, in a^2 (continuum: 0), plain and with the closure;
* ``buoyancy``: the vertical SPH force on the lone roller at its hydrostatic start
  (``single_roller``, gravity g = 1) over rho g V (continuum: 1), with the lid 3 a and 5 a above
  the wall (the fluid's pressure at the roller grows with that depth), plain and with the closure.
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

import _report  # noqa: E402


def _force_z(sc):
    from jaxsph.validation.rollers import initial_hydro_force

    return float(initial_hydro_force(sc)[0, 2])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-radius", type=int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    import jax.numpy as jnp

    from jaxsph.scenes import roller_cases
    from jaxsph.scenes.wall_model import WallModel

    rows = []
    for nr in a.n_radius:
        t0 = time.perf_counter()
        held = roller_cases.wall_rolling(n_radius=nr, gap=0.096, drive="spin_held", omega=1e-6, box_x=8.0,
                                         box_y=4.0, box_z=3.0, c_ratio=1e7, pair=False)
        held = held._replace(params=held.params._replace(p_background=jnp.asarray(1.0, held.params.c0.dtype)))
        closed = held._replace(static=dataclasses.replace(held.static, pressure_closure=True))
        row = dict(n_radius=nr, uniform_push=dict(plain=_force_z(held), closure=_force_z(closed)), buoyancy={})
        rho_g_v = 4.0 / 3.0 * math.pi
        for bz in (3.0, 5.0):
            for name, on in (("plain", False), ("closure", True)):
                sc = roller_cases.single_roller(n_radius=nr, box_x=4.0, box_y=4.0, box_z=bz, heading=0.0,
                                                wall=WallModel(pressure_closure=on))
                row["buoyancy"][f"{name}_lid_{bz:g}a"] = _force_z(sc) / rho_g_v
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(row, file=sys.stderr)
    _report.emit(dict(benchmark="roller_pressure_closure", rows=rows, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
