"""Summary of a full-model run of the paper's 3D roller scene (40,768 particles): how far it gets
in physical time on 2 cores, its wall time, and its observables per field period.

Run the scene first, e.g. for 100 field periods with a time step that puts 640 steps in a period
(so that snapshots every 160 steps fall at the same four phases of every period):

    jaxsph run examples/roller_ensemble.toml --set time.t_end=186.40116721159354 \
        --set time.dt=0.0029125182376811 --set output.snapshot_every=160 \
        --set output.checkpoint_every=1600 --out ensemble100.h5

(another drive: ``--set scene.lam=3`` or ``--set scene.omega_tau=1.5``, with dt = period / 640;
when a contact time-step limit stops it, continue with ``--resume --force-dt``), then summarise it
(a partial ``ensemble100.h5.partial`` of a run still going works too):

    python experiments/rollers/roller_ensemble_run.py ensemble100.h5 [--skip 1] [--out JSON] [--png PNG]

Prints one JSON object (``experiments/_report.py``): the run (particles, dt, steps, periods done,
wall time = finished - created), and ``jaxsph.analysis.ensemble.analyse_run``'s means after the first
``--skip`` field periods and over the second half of the rest (phi_R, centre speed / (omega a),
spin / omega, slipping factor, heights and lift, closest approach, stroboscopic cos(theta)),
the same per whole period (``per_period``), plus the per-snapshot series. ``--png`` plots phi_R,
slip and the heights against t / T.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report
from _report import emit, machine  # noqa: E402


def plot(s: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = s["series"]["t_over_T"]
    fig, ax = plt.subplots(3, 1, figsize=(6.4, 7.0), sharex=True)
    ax[0].plot(x, s["series"]["phi_R"])
    ax[0].set_ylabel("phi_R")
    ax[1].plot(x, s["series"]["slip"], label="slip |V| / (|Omega| a)")
    ax[1].plot(x, s["series"]["speed_over_wa"], label="|V| / (omega a)")
    ax[1].legend(fontsize=8)
    for key in ("height_mean", "height_min", "height_max"):
        ax[2].plot(x, s["series"][key], label=key.replace("height_", ""))
    ax[2].axhline(s["s_rest"], color="k", ls=":", lw=0.8, label="rest height")
    ax[2].set_ylabel("(z - z_wall) / a")
    ax[2].set_xlabel("t / field period")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output", help="the run's FILE.h5 (or FILE.h5.partial while it runs)")
    ap.add_argument("--skip", type=float, default=1.0, help="field periods of start-up left out of the means")
    ap.add_argument("--out", default=None, help="write the JSON here too")
    ap.add_argument("--png", default=None, help="plot the series here")
    args = ap.parse_args(argv)
    from jaxsph.analysis.ensemble import analyse_run
    from jaxsph.errors import InputError

    try:
        s = analyse_run(args.output, skip_periods=args.skip)
    except InputError as exc:
        print(f"roller_ensemble_run: error: {exc}", file=sys.stderr)
        return 2
    import h5py

    with h5py.File(args.output, "r", locking=False) as f:  # a run resumed with --force-dt says where
        unchecked = f.attrs.get("limits_unchecked_from_step")
    s.update(benchmark="roller_ensemble_run", **machine(), load_average_1min_at_end=os.getloadavg()[0],
             limits_unchecked_from_step=None if unchecked is None else int(unchecked))
    if args.png:
        plot(s, args.png)
    emit(s, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
