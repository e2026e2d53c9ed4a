"""What smears the flock's two stroboscopic states into one band: the rollers' dipole coupling, cut at a range.

A lone roller of the heading setting at the flock's 40 Hz / 50 Oe has two phase-locked states,
cos(theta) = -1.00 and -0.35 at the field's zero crossing (``roller_strobe_map.py``), which
would be fig11's two bands. The 220-roller ensemble shows one band with a tail and no locked
roller. This script runs that ensemble (``jaxsph reproduce``'s roller model: the sweep config's
[params], its n = 220 paper scale, seed 0) with the dipole-dipole coupling between rollers kept
only within a pair distance (``reduced.ReducedStatic.dipole_cutoff``: it removes both the dipole
forces and the other moments' field beyond it; the steric repulsion and the trap stay), for a
series of ranges in units of the radius a ("all" = the model as it is, 0 = no coupling). Per
range it reports phi_R (mean |phi_R| over the second half), the locked fraction
(``observables.phase_locked``), the band count of fig11 (``observables.count_bands``), the
20-bin density of the pooled cos(theta), the locked rollers' states (mean cos(theta) rounded to
0.05, with their shares), the mean in-plane speed and the persistence (mean cosine between
successive periods' velocities: +1 rolling on, -1 swinging forth and back, ~0 chaotic).

    python experiments/rollers/roller_flock_bands.py --out experiments/rollers/results_roller_flock_bands_cpu.json

About 8-11 min on one core for the five default ranges x 220 rollers x 400 periods (each range is
its own compilation, reported apart as compile_s; wall_s is the run alone).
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

from jaxsph.analysis import observables as obs  # noqa: E402
from jaxsph import reduced as R  # noqa: E402
from jaxsph import sweep  # noqa: E402

import _report  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_CONFIG = os.path.join(HERE, "..", "..", "calibrate", "sweep_rollers_heading.toml")


def _range_label(r):
    return "all" if r is None else f"{r:g} a"


def one_range(cfg, cut_over_a, n_periods):
    """The ensemble with the dipole coupling kept within cut_over_a radii (None: all pairs)."""
    s0, p, st = sweep.build_model(cfg)
    a = float(p.radius)
    # 0 keeps no pair: a cutoff below any centre distance (centres are >= 2a apart)
    cutoff = None if cut_over_a is None else max(cut_over_a, 1e-3) * a
    st = dataclasses.replace(st, record_every=st.steps_per_period, dipole_cutoff=cutoff)
    t0 = time.perf_counter()
    run = jax.jit(R.simulate, static_argnums=2).lower(s0, p, st).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, tr = jax.block_until_ready(run(s0, p))
    wall = time.perf_counter() - t0
    half = slice(n_periods // 2, None)
    c, r, v = (np.asarray(x[half]) for x in (tr.u[..., 2], tr.r, tr.v))
    if not (np.isfinite(c).all() and np.isfinite(r).all()):
        raise SystemExit(f"dipole range {_range_label(cut_over_a)}: the run produced NaN/Inf; no result written")
    n_bands, _, dens = obs.count_bands(c)
    locked = obs.phase_locked(c)
    means = np.round(c.mean(0)[locked] / 0.05) * 0.05
    states = {f"{x:+.2f}": round(float(np.mean(means == x)), 3) for x in np.unique(means)}
    speed = np.linalg.norm(v, axis=-1)  # (frames, N) per-period mean velocities [m/s]
    dots = np.sum(v[1:] * v[:-1], -1) / np.maximum(speed[1:] * speed[:-1], 1e-30)
    return dict(dipole_range=_range_label(cut_over_a), cutoff_m=cutoff, n_sub=st.n_sub,
                phi_R=float(np.mean(np.abs(np.asarray(obs.rotational_order(r, v))))),
                locked_fraction=float(locked.mean()), bands=n_bands, locked_states=states,
                density20=[round(float(x), 2) for x in dens],
                speed_mm_s=float(np.mean(speed)) * 1e3, persistence=float(np.mean(dots)),
                compile_s=compile_s, wall_s=wall)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="jaxsph sweep config (rollers) with a [phases] table")
    ap.add_argument("--phase", default="flock", help="which [phases] entry gives (f, H0)")
    ap.add_argument("--ranges", default="all,10,5,2.5,0",
                    help="comma-separated dipole ranges in radii ('all' = every pair, 0 = none)")
    ap.add_argument("--n", type=int, default=220, help="rollers (the paper's 220)")
    ap.add_argument("--periods", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    base = sweep.load_config(a.config)
    phases = {name: (f, h) for name, f, h in (base.phases or ())}
    if a.phase not in phases:
        ap.error(f"--phase {a.phase!r}: not in the [phases] of {a.config}; it has: {', '.join(phases) or 'none'}")
    try:
        ranges = [None if x.strip() == "all" else float(x) for x in a.ranges.split(",")]
    except ValueError:
        ap.error(f"--ranges {a.ranges!r}: expected numbers >= 0 (radii) or 'all', comma-separated")
    if any(x is not None and (x < 0 or not math.isfinite(x)) for x in ranges):
        ap.error(f"--ranges {a.ranges!r}: a range must be a finite number >= 0 of radii, or 'all'")
    f, h0 = phases[a.phase]
    cfg = dataclasses.replace(base, n=a.n, n_periods=a.periods, f=(f,), H0=(h0,), seed=a.seed)
    t0 = time.perf_counter()
    rows = []
    for cut in ranges:
        rows.append(one_range(cfg, cut, a.periods))
        print(rows[-1], file=sys.stderr, flush=True)
    _report.emit(dict(benchmark="roller_flock_bands", config=os.path.relpath(a.config, os.path.join(HERE, "..", "..")),
                      phase=a.phase, f=f, H0=h0, n=a.n, periods=a.periods, seed=a.seed, window="second half",
                      sampled="t = k/f (zero crossing)", rows=rows, wall_s=time.perf_counter() - t0,
                      **_report.machine()), a.out)


if __name__ == "__main__":
    main()
