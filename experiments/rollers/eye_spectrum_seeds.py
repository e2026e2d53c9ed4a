"""How much fig10's vortex-eye peak moves from one scene seed to the next, and the seed-averaged spectrum.

``jaxsph reproduce fig10 --scale paper`` runs one vortex (220 rollers, the sweep config's
[phases] vortex, default the heading setting's 60 Hz / 50 Oe) and reports the highest peak of
one periodogram of the eye (the colloids' centre of mass) over the second half of the run. A
single periodogram is a noisy estimate (each bin scatters like a chi-square of few degrees of
freedom), so this script repeats the run for several seeds with exactly fig10's analysis
(``reproduce.eye_spectrum``) and reports per seed: the peak, its prominence, the next highest
local maxima, the eye's rms excursion and the cloud's rotation rate; then the spectrum averaged
over the seeds (each seed's power divided by its total, so every seed weighs the same) and its peak.

    python experiments/rollers/eye_spectrum_seeds.py --seeds 0 1 2 --out A.json     # one core
    python experiments/rollers/eye_spectrum_seeds.py --seeds 3 4 5 --out B.json     # the other core
    python experiments/rollers/eye_spectrum_seeds.py --merge A.json B.json --out experiments/rollers/results_eye_spectrum_seeds_cpu.json

About 4-6 min per seed on one core (the heading setting at paper scale, 2000 periods).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report

import numpy as np  # noqa: E402

import _report  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_CONFIG = os.path.join(HERE, "..", "..", "calibrate", "sweep_rollers_heading.toml")
F_KEEP = 3.0  # Hz: bins kept in the JSON (the eye's power above this is < 1e-3 of the total)


def local_maxima(freqs, power, k_min=2, n=3):
    """The n highest local maxima at bin >= k_min: [(f [Hz], share of the total power)]."""
    k = np.arange(k_min, power.size - 1)
    k = k[(power[k] >= power[k - 1]) & (power[k] >= power[k + 1])]
    k = k[np.argsort(power[k])[::-1][:n]]
    return [(round(float(freqs[i]), 4), round(float(power[i] / power.sum()), 4)) for i in k]


def one_seed(config, scale, seed):
    from jaxsph import reproduce, sweep

    runs = reproduce.Runs(reproduce.SCALES[scale], seed=seed, roller_params=sweep.load_config(config),
                          params_source=config)
    t0 = time.perf_counter()
    run = runs.rollers("vortex")
    wall = time.perf_counter() - t0
    e = reproduce.eye_spectrum(run)
    freqs, power = e["freqs"], e["power"]
    keep = freqs <= F_KEEP
    return dict(seed=seed, f=run["f"], H0=run["h0"], f_peak=e["f_peak"], is_peak=e["is_peak"],
                prominence=e["prominence"], maxima=local_maxima(freqs, power), rms_mm=1e3 * e["rms"],
                rotation_frequency=e["rotation_frequency"], resolution=e["resolution"],
                freqs=[round(float(x), 5) for x in freqs[keep]],
                power_share=[float(x) for x in (power / power.sum())[keep]], wall_s=wall)


def summary(rows):
    """Spread of the per-seed peaks and the peak of the seed-averaged spectrum."""
    freqs = np.asarray(rows[0]["freqs"])
    if any(len(r["freqs"]) != freqs.size or not np.allclose(r["freqs"], freqs) for r in rows):
        raise SystemExit("seeds have different frequency grids (another run length?); cannot average")
    mean = np.mean([r["power_share"] for r in rows], axis=0)
    fp = np.asarray([r["f_peak"] for r in rows])
    spin = np.asarray([r["rotation_frequency"] for r in rows])
    return dict(seeds=[r["seed"] for r in rows], f_peak_per_seed=fp.tolist(),
                f_peak_mean=float(fp.mean()), f_peak_std=float(fp.std(ddof=1)) if fp.size > 1 else None,
                seeds_within_50pct_of_0p22=int(np.sum(np.abs(fp - 0.22) <= 0.11)),
                rotation_frequency_mean=float(spin.mean()),
                mean_spectrum_peak=float(freqs[2 + int(np.argmax(mean[2:]))]),
                mean_spectrum_maxima=local_maxima(freqs, mean),
                mean_power_share=[round(float(x), 5) for x in mean])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="jaxsph sweep config (rollers) with a [phases] vortex")
    ap.add_argument("--scale", default="paper", help="jaxsph reproduce scale (paper: 220 rollers)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="combine earlier outputs of this script instead of running")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    if a.merge:
        reports = []
        for path in a.merge:
            try:
                with open(path) as fh:
                    reports.append(json.load(fh))
            except (OSError, json.JSONDecodeError) as exc:
                ap.error(f"--merge {path}: not a readable JSON report of this script ({exc})")
            if reports[-1].get("benchmark") != "eye_spectrum_seeds" or not reports[-1].get("rows"):
                ap.error(f"--merge {path}: not a report of eye_spectrum_seeds.py (no 'rows' of seeds)")
        rows = sorted((r for rep in reports for r in rep["rows"]), key=lambda r: r["seed"])
        config, scale = reports[0]["config"], reports[0]["scale"]
        wall = sum(rep["wall_s"] for rep in reports)
    else:
        from jaxsph import reproduce

        if a.scale not in reproduce.SCALES:
            ap.error(f"--scale {a.scale!r}: allowed {', '.join(reproduce.SCALES)}")
        rows = []
        for seed in a.seeds:
            rows.append(one_seed(a.config, a.scale, seed))
            print({k: v for k, v in rows[-1].items() if k not in ("freqs", "power_share")}, file=sys.stderr, flush=True)
        config, scale = os.path.relpath(a.config, os.path.join(HERE, "..", "..")), a.scale
        wall = time.perf_counter() - t0
    _report.emit(dict(benchmark="eye_spectrum_seeds", config=config, scale=scale, phase="vortex",
                      window="second half", paper_f_peak_hz=0.22, summary=summary(rows), rows=rows,
                      wall_s=wall, **_report.machine()), a.out)


if __name__ == "__main__":
    main()
