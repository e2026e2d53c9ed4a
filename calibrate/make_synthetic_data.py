"""Generate the synthetic data of a calibration campaign with the reduced model.

    python calibrate/make_synthetic_data.py calibrate/rollers_vortex.toml [--sigma-mm-s 0.05] [--seed 1]

The model is run at the campaign's ``truth`` values (``[params.*].truth``), through exactly
the observation operator the calibration uses (the same windows and radial soft bins), on
radii r = 0.2, 0.3, ..., 1.8 mm. Independent Gaussian noise of standard deviation
``sigma`` (default 0.05 mm/s) is added to every profile value, and sigma is written as
the third column. Files are written to the paths in the campaign's [data] table.
"""

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

from jaxsph import calibration as C
from jaxsph.analysis import piv


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("campaign")
    ap.add_argument("--sigma-mm-s", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    camp = C.load_campaign(a.campaign, require_data=False)
    truth = {n: v for n, v in camp.truth.items()}
    if any(v is None for v in truth.values()):
        sys.exit("every [params.*] table needs a truth value to generate data")
    r = np.round(np.arange(0.2, 1.85, 0.1), 3) * 1e-3
    comps = [c for c, k in zip(C.COMPONENTS, ("path", "radial_path", "speed_path")) if camp.data[k]]
    dummy = {c: piv.RadialProfile(r, np.zeros_like(r), None, "", {}) for c in comps}
    fwd = C.Forward(camp, dummy, spin_params=truth)
    pred = np.asarray(jax.jit(fwd.predict)(truth), float)
    sigma = a.sigma_mm_s * 1e-3
    rng = np.random.default_rng(a.seed)
    noisy = pred + sigma * rng.normal(size=pred.shape)
    k = r.size
    for i, (c, key) in enumerate(zip(comps, ("path", "radial_path", "speed_path"))):
        if camp.data[key] is None:
            continue
        prof = piv.RadialProfile(r, noisy[i * k:(i + 1) * k], np.full(k, sigma), "", {})
        note = (f"SYNTHETIC data, not a measurement: jaxsph reduced roller model, component {c},\n"
                f"campaign {camp.name} ({Path(a.campaign).name}), truth "
                + ", ".join(f"{n}={v:.6g}" for n, v in truth.items())
                + f",\nGaussian noise sigma = {a.sigma_mm_s} mm/s (numpy seed {a.seed}); "
                  f"made by calibrate/make_synthetic_data.py")
        Path(camp.data[key]).parent.mkdir(parents=True, exist_ok=True)
        piv.write_profile(camp.data[key], prof, comment=note)
        print(f"wrote {camp.data[key]}")


if __name__ == "__main__":
    main()
