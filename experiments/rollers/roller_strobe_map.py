"""A lone reduced roller's stroboscopic cos(theta) against frequency: locked, chaotic or bistable.

The stroboscopic cos(theta) of fig11 (paper Fig. 11) is, for a roller far from its neighbours, a
property of the damped parametric pendulum I theta'' = -m B0 sin(w t) sin(theta) - alpha_r theta'
(docs/notes/2026-12-24-reduced-roller-measurements.md), set by Lambda = m B0/(I w^2) and w tau = I w/alpha_r.
This script runs that lone roller with the model's own integrator (``reduced.simulate``, one
roller, no trap, no noise, no heading alignment: the last two do not change u_z) from many starts, at the effective
inertia and rotational drag of a ``jaxsph sweep`` config (default: the heading setting,
``calibrate/sweep_rollers_heading.toml``), and samples u_z once per period at the field's zero
crossing (t = k/f), as fig11 does. Per frequency it reports:

* ``Lambda``, ``omega_tau``;
* ``locked_fraction``  starts whose stroboscopic cos(theta) has a std over the second half below
  ``observables.LOCK_STD`` (they meet the zero crossing at the same phase every period);
* ``bands``            the locked starts' mean cos(theta), rounded to 0.05 and grouped: each
  value with its share of the starts (a locked attractor is a band of fig11);
* ``turns_per_period`` mean |net rolling displacement per period| / (2 pi alpha_s a): 1 for a
  roller that rolls one turn per period, 0 for one that rocks in place (a swing of one turn
  forth in one period and back in the next also counts 1);
* ``persistence``      mean cosine between successive periods' displacements: +1 persistent
  rolling, -1 swinging forth and back (period 2), ~0 chaotic;
* ``histogram``        the pooled cos(theta) of all starts, 10 bins on [-1, 1] (fractions).

    python experiments/rollers/roller_strobe_map.py --f 10 20 25 30 35 40 50 60 --out experiments/rollers/results_roller_strobe_map_cpu.json

About 10 s on one core for 8 frequencies x 64 starts x 300 periods (compilation ~2.5 s, reported apart
as compile_s; each row's wall_s excludes it).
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
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxsph.analysis import observables as obs  # noqa: E402
from jaxsph import reduced as R  # noqa: E402
from jaxsph import sweep, units  # noqa: E402

import _report  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_CONFIG = os.path.join(HERE, "..", "..", "calibrate", "sweep_rollers_heading.toml")


def lone_roller_starts(n_starts, seed, dtype):
    """(n_starts,) batched one-roller states: moment at a random angle in the x-z plane, angular
    velocity about y drawn from N(0, 1) in units of the field's angular frequency (filled in per f)."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(-math.pi, math.pi, n_starts)
    u = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=1)[:, None, :]
    w = rng.normal(0.0, 1.0, n_starts)
    return jnp.asarray(u, dtype), w


def strobe_map(config, freqs, h0_oe, n_starts=64, n_periods=300, seed=0):
    cfg = sweep.load_config(config)
    cfg = dataclasses.replace(cfg, n=1, n_periods=n_periods, f=tuple(freqs), H0=(h0_oe,), noise=0.0,
                              align=0.0, selfalign=0.0)
    s0, p, st = sweep.build_model(cfg)
    p = p._replace(kappa=jnp.zeros_like(p.kappa))  # no trap: a trapped lone roller stalls at R* (docs/model_reduced.md)
    st = dataclasses.replace(st, record_every=st.steps_per_period, rotational_noise=False)
    dtype = p.f.dtype
    u0, w0 = lone_roller_starts(n_starts, seed, dtype)

    def run(pp):
        def one(u, w):
            omega = jnp.zeros((1, 3), dtype).at[0, 1].set(w * 2 * jnp.pi * pp.f)
            _, tr = R.simulate(s0._replace(u=u, omega=omega), pp, st)
            return tr.u[:, 0, 2], tr.v[:, 0]

        return jax.vmap(one)(u0, jnp.asarray(w0, dtype))

    run = jax.jit(run)
    t0 = time.perf_counter()
    jax.block_until_ready(run(p))  # compile (and one run); the per-frequency wall_s below excludes it
    compile_s = time.perf_counter() - t0
    rows = []
    for f in freqs:
        pp = p._replace(f=jnp.asarray(f, dtype), b0=jnp.asarray(units.oe_to_tesla(h0_oe), dtype))
        t0 = time.perf_counter()
        cz, v = jax.block_until_ready(run(pp))
        wall = time.perf_counter() - t0
        c = np.asarray(cz)[:, n_periods // 2:].T  # (frames, starts)
        vv = np.asarray(v)[:, n_periods // 2:]  # (starts, frames, 2) period-mean velocities [m/s]
        speed = np.linalg.norm(vv, axis=-1)
        turns = float(np.mean(speed / f) / (2 * math.pi * float(p.alpha_s) * float(p.radius)))
        dots = np.sum(vv[:, 1:] * vv[:, :-1], -1) / np.maximum(speed[:, 1:] * speed[:, :-1], 1e-30)
        locked = obs.phase_locked(c)
        means = np.round(c.mean(0)[locked] / 0.05) * 0.05
        bands = {f"{x:+.2f}": round(float(np.mean(means == x) * locked.mean()), 3) for x in np.unique(means)}
        inertia, drag = float(p.inertia), float(p.alpha_r)
        w = 2 * math.pi * f
        rows.append(dict(f=f, H0=h0_oe, Lambda=float(p.moment) * units.oe_to_tesla(h0_oe) / (inertia * w**2),
                         omega_tau=inertia * w / drag, locked_fraction=float(locked.mean()), bands=bands,
                         turns_per_period=turns, persistence=float(np.mean(dots)),
                         histogram=[round(float(x), 3) for x in np.histogram(c.ravel(), bins=10, range=(-1, 1))[0] / c.size],
                         wall_s=wall))
        print(rows[-1], file=sys.stderr, flush=True)
    return rows, compile_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="jaxsph sweep config (rollers) for the effective I, alpha_r")
    ap.add_argument("--f", type=float, nargs="+", default=[10, 20, 25, 30, 35, 40, 50, 60], help="frequencies [Hz]")
    ap.add_argument("--H0", type=float, default=50.0, help="field amplitude [Oe]")
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows, compile_s = strobe_map(a.config, a.f, a.H0, a.starts, a.periods, a.seed)
    _report.emit(dict(benchmark="roller_strobe_map", config=os.path.relpath(a.config, os.path.join(HERE, "..", "..")),
                      starts=a.starts, periods=a.periods, window="second half", sampled="t = k/f (zero crossing)",
                      rows=rows, compile_s=compile_s, wall_s=time.perf_counter() - t0, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
