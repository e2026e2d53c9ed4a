"""Full 4x4 sweep (f = 10, 25, 40, 60 Hz x H0 = 30, 50, 60, 75 Oe) of one heading-noise candidate
from experiments/calibrate/search_heading.py, through the sweep's own path (config_from_dict, build_model
with its required_n_sub, run_sweep: one batch, one compilation, as `jaxsph sweep`).
Appends one JSON line (params, seed, n, n_sub, number of traces, |phi_R|, phi_R_signed, polar,
speed [mm/s], rows f, columns H0) to the log.

    python experiments/calibrate/search_heading_grid.py '{"inertia_factor": 88.689, "alpha_r_factor": 5.384,
        "hydro": 1.061, "kappa": 2.659e-05, "noise": 0.875, "alpha_s": 0.296}' 0 64 \
        experiments/calibrate/heading_search_grid44.jsonl  [F_LIST_JSON [H0_LIST_JSON [N_SUB_MIN]]]
"""

import json
import sys
import time

import numpy as np

from jaxsph import sweep as S


def main():
    p = json.loads(sys.argv[1])
    seed, n, log = int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    f_vals = json.loads(sys.argv[5]) if len(sys.argv) > 5 else [10, 25, 40, 60]  # optional grid
    h_vals = json.loads(sys.argv[6]) if len(sys.argv) > 6 else [30, 50, 60, 75]
    n_sub_min = int(sys.argv[7]) if len(sys.argv) > 7 else 2  # build_model raises it to required_n_sub
    d = {"model": {"kind": "rollers", "n": n, "seed": seed},
         "params": {"radius": "60 um", "moment": "2e-5 emu", "viscosity": "1 mPa s", "noise_mode": "heading", **p},
         "time": {"steps_per_period": 40, "n_sub": n_sub_min, "n_periods": 150, "window_periods": 50},
         "grid": {"f": f_vals, "H0": h_vals}}
    cfg = S.config_from_dict(d)
    s0, base, st = S.build_model(cfg)
    S._RUNNERS.clear()
    before = S.TRACE_COUNT["batch"]
    t = time.time()
    m = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=cfg.window_periods * cfg.steps_per_period // st.every)
    out = dict(params=p, seed=seed, n=n, f=list(cfg.f), H0=list(cfg.H0), n_periods=cfg.n_periods,
               window=cfg.window_periods, n_sub=st.n_sub, traces=S.TRACE_COUNT["batch"] - before,
               wall_s=round(time.time() - t),
               **{k: np.round(np.asarray(v, float) * (1e3 if k == "speed" else 1), 3).tolist() for k, v in m.items()})
    print(json.dumps(out))
    with open(log, "a") as fh:
        fh.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
