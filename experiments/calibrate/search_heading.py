"""Budgeted random search for the rollers' gas -> flocking -> vortex order with
heading noise (noise_mode = "heading") in the reduced model.

Every candidate (inertia_factor, alpha_r_factor, hydro, kappa, noise D, alpha_s and, with
--friction, the alignment friction) is run at f = 10, 25, 40, 60 Hz (50 Oe unless --h0), all
candidates of a batch in ONE vmapped call of the sweep's batch runner (the parameters are
array leaves of ReducedParams, so a batch of K candidates x 4 frequencies compiles once).
One JSON line per candidate is appended to the log (params -> |phi_R|, phi_R_signed, polar,
speed per frequency, and the objective).

    python experiments/calibrate/search_heading.py --n-cand 40 --batch 8 --log experiments/calibrate/heading_search_log.jsonl

With heading alignment (candidates carrying align / selfalign, reduced.roller_heading_rate),
the scan behind calibrate/sweep_rollers_heading.toml (log experiments/calibrate/heading_align_search_log.jsonl):

    python experiments/calibrate/search_heading.py --cands '[{"inertia_factor": 35, "alpha_r_factor": 13.3,
        "hydro": 0, "kappa": 6.7e-7, "noise": 0.5, "alpha_s": 0.3, "align": 1, "selfalign": 1}]' \
        --batch 1 --seed 0 --log experiments/calibrate/heading_align_search_log.jsonl

Objective (lower is better; 0 = the paper's order at these frequencies):
    gas     max(0, |phi_R|(10) - 0.15) + max(0, 0.2 mm/s - v(10)) / 0.2 mm/s
    flock   distance of |phi_R|(25) and |phi_R|(40) from [0.1, 0.4]
    vortex  2 max(0, 0.8 - |phi_R|(60)) + (|phi_R|(60) - |signed(60)|)   (a lasting vortex
            has |signed| ~ |phi_R|; a reversing one has |signed| << |phi_R|)

Caveats (measured): results are chaotic -- the same candidate gives different numbers for another
scene seed, another n_sub, or (sometimes) another batch composition, so compare candidates over
seeds, and confirm through the sweep's own path (experiments/calibrate/search_heading_grid.py). --n-sub fixes
the sub-steps for the whole batch (one compilation); the sweep instead takes required_n_sub of
its grid. --friction (alignment friction with heading noise and hydro, vmapped 4-32 members,
N = 64, n_sub 13) hung twice on this CPU machine: all threads in futex waits (gdb), no progress
after ~20 s of CPU time; not investigated further.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import reduced as R
from jaxsph import sweep as S
from jaxsph import units

LENS_KAPPA = 6.7e-7  # N/m, the lens trap of rollers_scene

RANGES = dict(inertia_factor=(10.0, 80.0, "log"), alpha_r_factor=(5.0, 40.0, "log"),
              hydro=(0.0, 3.0, "lin"), kappa=(LENS_KAPPA, 5e-5, "log"), noise=(0.0, 30.0, "sq"),
              alpha_s=(0.2, 0.4, "lin"), friction=(0.3, 30.0, "log"))


def sample(rng, keys, fixed):
    out = {}
    for k in keys:
        if k in fixed:
            out[k] = fixed[k]
            continue
        lo, hi, kind = RANGES[k]
        x = rng.uniform()
        if kind == "log":
            out[k] = float(lo * (hi / lo) ** x)
        elif kind == "sq":  # denser near 0
            out[k] = float(lo + (hi - lo) * x ** 2)
        else:
            out[k] = float(lo + (hi - lo) * x)
    return out


def objective(phi, sg, v):
    """phi, sg, v: per frequency (10, 25, 40, 60 Hz) |phi_R|, signed phi_R, speed [mm/s]."""
    gas = max(0.0, phi[0] - 0.15) + max(0.0, 0.2 - v[0]) / 0.2
    flock = sum(max(0.0, 0.1 - p) + max(0.0, p - 0.4) for p in phi[1:3])
    vortex = 2 * max(0.0, 0.8 - phi[3]) + (phi[3] - abs(sg[3]))
    return gas + flock + vortex


def make_model(n, seed, friction, n_periods, n_sub, alpha_s0=0.3, heading=False):
    """(state0, base params, static): hydro and heading noise switched on (values per candidate)."""
    d = {"model": {"kind": "rollers", "n": n, "seed": seed},
         "params": {"radius": "60 um", "moment": "2e-5 emu", "alpha_s": alpha_s0, "viscosity": "1 mPa s",
                    "noise": 1.0, "noise_mode": "heading", "hydro": 1.0, "kappa": 2e-5},
         "time": {"steps_per_period": 40, "n_sub": 2, "n_periods": n_periods,
                  "window_periods": 1},  # validation only: the window is passed to the runner
         "grid": {"f": [10, 25, 40, 60], "H0": [50]}}
    if friction:
        d["params"].update(friction=1.0, friction_mode="alignment")
    cfg = S.config_from_dict(d)
    s0, p, st = S.build_model(cfg)
    st = dataclasses.replace(st, n_sub=n_sub, heading_alignment=heading)
    return s0, p, st


def batch_params(base, cands, f_values, h0):
    """ReducedParams with a leading axis of len(cands) * len(f_values) (candidate-major)."""
    rows = [(c, f) for c in cands for f in f_values]
    dt = base.f.dtype

    def col(fn):
        return jnp.asarray(np.array([fn(c, f) for c, f in rows], float), dt)

    i0, r0 = float(base.inertia), float(base.alpha_r)
    return base._replace(
        f=col(lambda c, f: f), b0=col(lambda c, f: units.oe_to_tesla(h0)),
        inertia=col(lambda c, f: i0 * c["inertia_factor"]), alpha_r=col(lambda c, f: r0 * c["alpha_r_factor"]),
        hydro=col(lambda c, f: c["hydro"]), kappa=col(lambda c, f: c["kappa"]), noise=col(lambda c, f: c["noise"]),
        alpha_s=col(lambda c, f: c["alpha_s"]), friction=col(lambda c, f: c.get("friction", 0.0)),
        align=col(lambda c, f: c.get("align", 0.0)), selfalign=col(lambda c, f: c.get("selfalign", 0.0)),
        **{k: jnp.broadcast_to(getattr(base, k), (len(rows),)) for k in base._fields
           if k not in ("f", "b0", "inertia", "alpha_r", "hydro", "kappa", "noise", "alpha_s", "friction",
                        "align", "selfalign")})


def evaluate(s0, base, st, cands, f_values, h0, n_window):
    runner = S.batch_runner(st, n_window)
    pb = batch_params(base, cands, f_values, h0)
    res = runner(s0, pb)
    nf = len(f_values)
    out = []
    for i, c in enumerate(cands):
        sl = slice(i * nf, (i + 1) * nf)
        phi = np.asarray(res["phi_R"][sl], float)
        sg = np.asarray(res["phi_R_signed"][sl], float)
        pol = np.asarray(res["polar"][sl], float)
        v = np.asarray(res["speed"][sl], float) * 1e3
        out.append(dict(phi=phi.round(3).tolist(), signed=sg.round(3).tolist(), polar=pol.round(3).tolist(),
                        speed_mm_s=v.round(3).tolist(), obj=round(objective(phi, sg, v), 3) if nf == 4 else None))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-cand", type=int, default=16)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0, help="scene seed (positions, tilts, noise key)")
    ap.add_argument("--rng", type=int, default=0, help="seed of the candidate sampler")
    ap.add_argument("--friction", action="store_true", help="alignment friction on (sampled 0.3-30)")
    ap.add_argument("--heading", action="store_true",
                    help="heading alignment on (reduced.roller_heading_rate; give align/selfalign in --cands)")
    ap.add_argument("--n-periods", type=int, default=150)
    ap.add_argument("--window", type=int, default=50)
    ap.add_argument("--h0", type=float, default=50.0)
    ap.add_argument("--f", type=str, default="10,25,40,60")
    ap.add_argument("--n-sub", type=int, default=0, help="0: required_n_sub of the lowest f, inertia x10")
    ap.add_argument("--fix", type=str, default="{}", help="JSON dict of fixed values")
    ap.add_argument("--cands", type=str, default="", help="JSON list of candidate dicts (no sampling)")
    ap.add_argument("--log", type=str, default="experiments/calibrate/heading_search_log.jsonl")
    ap.add_argument("--tag", type=str, default="")
    a = ap.parse_args()
    f_values = tuple(float(x) for x in a.f.split(","))
    keys = ["inertia_factor", "alpha_r_factor", "hydro", "kappa", "noise", "alpha_s"] + (["friction"] if a.friction else [])
    if a.cands:
        cands = json.loads(a.cands)
    else:
        rng = np.random.default_rng(a.rng)
        fixed = json.loads(a.fix)
        cands = [sample(rng, keys, fixed) for _ in range(a.n_cand)]
    s0, base, st = make_model(a.n, a.seed, a.friction or any("friction" in c for c in cands), a.n_periods, 2,
                              heading=a.heading or any("align" in c or "selfalign" in c for c in cands))
    if a.n_sub <= 0:
        i_min = min(c["inertia_factor"] for c in cands)
        pmin = base._replace(inertia=base.inertia * i_min)
        a.n_sub = R.required_n_sub(pmin, st, min(f_values), units.oe_to_tesla(a.h0))
    st = dataclasses.replace(st, n_sub=a.n_sub)
    print(f"n = {a.n}, seed {a.seed}, n_sub {a.n_sub}, {len(cands)} candidates, f {f_values}, H0 {a.h0}", flush=True)
    for b in range(0, len(cands), a.batch):
        chunk = cands[b:b + a.batch]
        while len(chunk) < a.batch and len(cands) > a.batch:  # keep one shape: one compilation
            chunk = chunk + [chunk[-1]]
        t = time.time()
        res = evaluate(s0, base, st, chunk, f_values, a.h0, a.window)
        dt = time.time() - t
        with open(a.log, "a") as fh:
            for c, r in list(zip(chunk, res))[: len(cands) - b]:
                rec = dict(tag=a.tag, n=a.n, seed=a.seed, h0=a.h0, f=list(f_values), n_periods=a.n_periods,
                           window=a.window, n_sub=a.n_sub, params={k: round(v, 9) for k, v in c.items()}, **r)
                fh.write(json.dumps(rec) + "\n")
                print(json.dumps({k: (round(v, 3) if k != "kappa" else f"{v:.2e}") for k, v in c.items()}),
                      "phi", r["phi"], "sg", r["signed"], "v", r["speed_mm_s"], "obj", r["obj"], flush=True)
        print(f"batch {b // a.batch}: {dt:.0f} s", flush=True)


if __name__ == "__main__":
    main()
