"""Spinner imbalance I = (N+ - N-)/(N+ + N-) of the reduced 2D spinners (fig3).

Runs ``reduced.spinners_scene`` (default 25 Oe, 50 Hz, 320 steps per period, squeeze film on)
for each seed and prints one JSON object (``experiments/_report.py``). Per seed:

* ``I`` per period from the period-mean spins (threshold 1 % of 2 pi f, as fig3), its time
  mean over the periods after ``--discard`` (and over the second half, fig3's window), its
  std, the integrated autocorrelation time ``tau_I`` [periods] (Sokal's self-consistent window
  c = 5) and the standard error of the time mean sigma_I sqrt(2 tau_I / T), and the block
  estimates of that error (blocks of 5, 10, 20, T/4 periods). If the block error still rises
  at T/4, tau_I is not resolved by the run (it is then a lower bound) and the spread of <I>
  across seeds is the honest error;
* reversals: per spinner, how often the sign of its period-mean spin changes between
  consecutive spinning periods (rate per spinner per period, fraction of spinners that never
  reverse, of those that spin throughout, and the mean fraction of its spinning periods a
  spinner spends in its own majority sense: ~1 if reversals are short flickers); ``firm`` counts only changes between periods with
  |spin| > 0.5 x 2 pi f both times (a spinning spinner turning round, not a slow one jittering
  about the threshold);
* the sense correlation of touching pairs (centres < 2.5 a, both spinning): <s_i s_j> over
  pairs and periods (+1 all co-rotating, -1 all counter-rotating), against the value a random
  assignment with the same imbalance gives (<I>^2 over the same periods, ~I(t)^2), and
  the same for the contact clusters (connected components of the < 2.5 a graph): mean
  |cluster imbalance| of clusters with >= 3 spinners and its random-sign expectation.

Across seeds: mean and std of the per-seed <I>, max |<I>|.

``pair`` mode: two spinners started at contact, spinning co- or counter-rotating (random
bond and moment angles), and what they do after ``--periods`` periods (do they keep, lose or
swap their relative sense?).

    python experiments/spinners/spinner_imbalance.py --n 48 --seeds 0 1 2 3 4 5 6 7 --periods 200
    python experiments/spinners/spinner_imbalance.py --n 200 --seeds 0 1 2 3 --periods 200 --out imb200.json
    python experiments/spinners/spinner_imbalance.py pair --periods 60 --starts 16

Measured (50 Hz, 25 Oe, 320 steps per period, squeeze film, periods 10-end; 2 shared cores):
48 spinners, 200 periods, seeds 0-7: <I> = +0.45 -0.12 +0.52 +0.19 +0.26 -0.15 -0.09 -0.16
(mean +0.11, std 0.28 across seeds); 1000 periods, seeds 0-3: +0.48 -0.11 +0.28 +0.10 (seed 0
stays at 0.47-0.53 in every 100-period block from period 100 on: I freezes); 200 spinners,
200 periods, seeds 0-7: +0.11 +0.16 +0.07 -0.24 +0.26 +0.07 -0.11 -0.13 (mean +0.02, std
0.17); 540 spinners (the paper's count), 100 periods, seeds 0 / 1: -0.066 / -0.180 (second half
-0.049 / -0.177; 19 min each, two at once; results_spinner_imbalance_540_cpu.json). Touching pairs co-rotate: <s_i s_j> = 0.78-0.93 against 0.01-0.28 for random signs.
Pair mode (16 starts, 60 periods): counter-rotating starts end 15 co-rotating, 1 separated;
co-rotating starts 16 co-rotating (8 of them in the opposite sense to their start).
Wall: 48 spinners ~20 s per 200 periods, 200 spinners 200-300 s per 200 periods.

The runs are chunked (``--chunk`` periods per compiled call) so memory stays small.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from math import comb

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "benchmarks"))  # _report
from _report import emit, machine  # noqa: E402

from jaxsph.analysis import observables as obs  # noqa: E402
from jaxsph import reduced as R  # noqa: E402
from jaxsph import units  # noqa: E402


def run_spins(n, seed, periods, f=50.0, h0=25.0, spp=320, fpp=8, chunk=50, lubrication=True):
    """Period-mean spins (P, N) [rad/s], period-end positions (P, N, 2) [m], radius [m], wall [s]."""
    chunk = min(chunk, periods)
    if periods % chunk:
        raise ValueError(f"periods {periods} must be a multiple of chunk {chunk}")
    s, p, st = R.spinners_scene(n, f=f, h0_oe=h0, n_periods=chunk, steps_per_period=spp, record_every=spp // fpp,
                                seed=seed, lubrication=lubrication)
    st = dataclasses.replace(st, n_sub=max(st.n_sub, R.required_n_sub(p, st, f, units.oe_to_tesla(h0))))
    oms, rps = [], []
    t0 = time.perf_counter()
    for _ in range(periods // chunk):
        s, tr = R.simulate_jit(s, p, st)
        spin, r = np.asarray(tr.spin), np.asarray(tr.r)
        oms.append(spin.reshape(chunk, fpp, n).mean(axis=1))
        rps.append(r[fpp - 1:: fpp])
    return np.concatenate(oms), np.concatenate(rps), float(p.radius), time.perf_counter() - t0


def pair_starts(sense, n_start=16, periods=60, f=50.0, h0=25.0, spp=320, gap=0.05, lubrication=True):
    """Two spinners at contact (centres 2 (1 + gap) a apart along a random bond angle), random
    moment angles, started spinning at omega = (+2 pi f, sense x 2 pi f). Returns the outcome
    counts over ``n_start`` starts from the period-mean spins of the last quarter: both
    spinning co-rotating / counter-rotating, one spinning, none; the mean final centre distance
    / 2a; and wall [s]."""
    s0, p, st = R.spinners_scene(2, f=f, h0_oe=h0, n_periods=periods, steps_per_period=spp, record_every=spp // 8,
                                 seed=0, lubrication=lubrication)
    st = dataclasses.replace(st, n_sub=max(st.n_sub, R.required_n_sub(p, st, f, units.oe_to_tesla(h0))))
    a, w = float(p.radius), 2 * math.pi * f
    rng = np.random.default_rng(12345 + (sense > 0))
    dt = s0.r.dtype

    def one(bond, phi, key):
        e = jax.numpy.stack([jax.numpy.cos(bond), jax.numpy.sin(bond)])
        r = jax.numpy.stack([-e, e]) * (1 + gap) * a
        s = s0._replace(r=r.astype(dt), phi=phi.astype(dt), omega=jax.numpy.array([w, sense * w], dt), key=key)
        tr = R.simulate(s, p, st)[1]
        return tr.spin, tr.r

    bond = jax.numpy.asarray(rng.uniform(0, math.pi, n_start), dt)
    phi = jax.numpy.asarray(rng.uniform(0, 2 * math.pi, (n_start, 2)), dt)
    keys = jax.random.split(jax.random.PRNGKey(0), n_start)
    t0 = time.perf_counter()
    spin, r = jax.jit(jax.vmap(one))(bond, phi, keys)
    spin, r = np.asarray(spin), np.asarray(r)
    wall = time.perf_counter() - t0
    om = spin.reshape(n_start, periods, 8, 2).mean(axis=2)[:, -periods // 4:].mean(axis=1)  # (starts, 2)
    on = np.abs(om) > 0.5 * w
    co = on.all(1) & (np.sign(om[:, 0]) == np.sign(om[:, 1]))
    counter = on.all(1) & ~co
    dist = np.linalg.norm(r[:, -1, 1] - r[:, -1, 0], axis=-1) / (2 * a)
    return dict(start="co-rotating" if sense > 0 else "counter-rotating", starts=n_start, periods=periods,
                end_co_rotating=int(co.sum()), end_counter_rotating=int(counter.sum()),
                end_one_spinning=int((on.sum(1) == 1).sum()), end_none_spinning=int((on.sum(1) == 0).sum()),
                end_spin_over_2pif=[[round(float(x) / w, 3) for x in o] for o in om],
                end_distance_over_2a=[round(float(x), 2) for x in dist], wall_s=wall)


def autocorr_time(x, c=5.0):
    """Integrated autocorrelation time (in samples) of a 1D series, Sokal's window M >= c tau."""
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    if n < 4 or np.var(x) == 0:
        return float("nan")
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / (np.arange(n, 0, -1) * np.var(x))
    tau = 0.5
    for m in range(1, n):
        tau = 0.5 + np.sum(acf[1:m + 1])
        if m >= c * tau:
            break
    return float(max(tau, 0.5))


def _block_stderr(x, b):
    """Standard error of the mean of x from the scatter of its means over blocks of b samples
    (it plateaus at the true error once b >> tau; still rising means tau ~ b or longer)."""
    m = np.asarray(x[: x.size // b * b]).reshape(-1, b).mean(axis=1)
    return float(m.std(ddof=1) / math.sqrt(m.size)) if m.size > 1 else float("nan")


def _clusters(r, cut):
    """Labels of the connected components of the graph |r_i - r_j| < cut."""
    n = r.shape[0]
    adj = np.linalg.norm(r[None] - r[:, None], axis=-1) < cut
    lab = -np.ones(n, int)
    k = 0
    for i in range(n):
        if lab[i] >= 0:
            continue
        stack, lab[i] = [i], k
        while stack:
            j = stack.pop()
            for q in np.nonzero(adj[j] & (lab < 0))[0]:
                lab[q] = k
                stack.append(q)
        k += 1
    return lab


def analyse(om, rp, a, f, discard):
    thr = 0.01 * 2 * math.pi * f
    imb = np.asarray(obs.spinner_imbalance(om, threshold=thr))
    P, n = om.shape
    w = slice(discard, None)
    x = imb[w]
    T = x.size
    tau = autocorr_time(x)
    sig = float(np.std(x))
    spinning = np.abs(om) > thr
    sgn = np.sign(om) * spinning
    # reversals between consecutive periods in which the spinner spins both times
    both = spinning[w][1:] & spinning[w][:-1]
    flips = both & (sgn[w][1:] != sgn[w][:-1])
    per_spinner = flips.sum(axis=0)
    # firm reversals: |spin| > half the field's angular frequency in both periods
    firm = np.abs(om[w]) > 0.5 * 2 * math.pi * f
    fboth = firm[1:] & firm[:-1]
    fflips = fboth & (np.sign(om[w][1:]) != np.sign(om[w][:-1]))
    always = spinning[w].all(axis=0)
    # fraction of its spinning periods each spinner spends in its own majority sense
    n_pos, n_neg = (sgn[w] > 0).sum(axis=0), (sgn[w] < 0).sum(axis=0)
    majority = np.maximum(n_pos, n_neg) / np.maximum(n_pos + n_neg, 1)
    # pair / cluster sense correlation
    iu = np.triu_indices(n, 1)
    ss, ss_rand, cl_abs, cl_rand, n_pairs = [], [], [], [], 0
    for k in range(discard, P):
        d = np.linalg.norm(rp[k][None] - rp[k][:, None], axis=-1)[iu]
        s = sgn[k]
        near = (d < 2.5 * a) & (s[iu[0]] != 0) & (s[iu[1]] != 0)
        if near.any():
            ss.append(np.sum(s[iu[0]][near] * s[iu[1]][near]))
            n_pairs += int(near.sum())
            ss_rand.append(near.sum() * imb[k] ** 2)
        lab = _clusters(rp[k], 2.5 * a)
        for c in np.unique(lab):
            sc = s[(lab == c) & (s != 0)]
            if sc.size >= 3:
                cl_abs.append(abs(sc.mean()))
                # random signs with the frame's global imbalance: E|mean of m signs with p+ = (1+I)/2|
                m, pp = sc.size, (1 + imb[k]) / 2
                j = np.arange(m + 1)
                prob = np.array([comb(m, jj) * pp**jj * (1 - pp) ** (m - jj) for jj in j])
                cl_rand.append(float(np.sum(prob * np.abs(2 * j - m) / m)))
    sizes = [np.bincount(_clusters(rp[-1], 2.5 * a))]
    return dict(
        mean_I=float(np.mean(x)), mean_I_second_half=float(np.mean(imb[P // 2:])), std_I=sig,
        tau_I_periods=tau, stderr_mean_I=float(sig * math.sqrt(2 * tau / T)) if np.isfinite(tau) else float("nan"),
        stderr_block={str(b): _block_stderr(x, b) for b in (5, 10, 20, max(T // 4, 1))},
        I_first_last_10=[float(np.mean(imb[discard:discard + 10])), float(np.mean(imb[-10:]))],
        spinning_fraction=float(spinning[w].mean()),
        reversal_rate_per_spinner_period=float(flips.sum() / max(both.sum(), 1)),
        firm_reversal_rate_per_spinner_period=float(fflips.sum() / max(fboth.sum(), 1)),
        majority_sense_time_fraction=float(np.mean(majority)),
        fraction_never_reversing=float(np.mean(per_spinner == 0)),
        fraction_spinning_throughout=float(always.mean()),
        fraction_same_sense_throughout=float(np.mean(always & (per_spinner == 0))),
        pair_sense_corr=float(np.sum(ss) / n_pairs) if n_pairs else float("nan"),
        pair_sense_corr_random=float(np.sum(ss_rand) / n_pairs) if n_pairs else float("nan"),
        touching_pairs_per_period=n_pairs / (P - discard),
        cluster_abs_imbalance=float(np.mean(cl_abs)) if cl_abs else float("nan"),
        cluster_abs_imbalance_random=float(np.mean(cl_rand)) if cl_rand else float("nan"),
        largest_cluster_last=int(sizes[0].max()), periods_analysed=T,
        I_per_period=[round(float(v), 4) for v in imb])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", nargs="?", default="ensemble", choices=["ensemble", "pair"])
    ap.add_argument("--starts", type=int, default=16, help="pair: starts per initial sense pairing")
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--periods", type=int, default=100)
    ap.add_argument("--discard", type=int, default=10, help="transient periods left out of the time means")
    ap.add_argument("--f", type=float, default=50.0)
    ap.add_argument("--h0", type=float, default=25.0)
    ap.add_argument("--spp", type=int, default=320)
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--no-lubrication", action="store_true")
    ap.add_argument("--no-series", action="store_true", help="leave I per period out of the JSON")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    if a.mode == "pair":
        res = [pair_starts(sense, n_start=a.starts, periods=a.periods, f=a.f, h0=a.h0, spp=a.spp,
                           lubrication=not a.no_lubrication) for sense in (1.0, -1.0)]
        emit(dict(benchmark="spinner_imbalance_pair", f=a.f, h0_oe=a.h0, steps_per_period=a.spp,
                  lubrication=not a.no_lubrication, **machine(), runs=res), a.out)
        return
    runs = []
    for seed in a.seeds:
        om, rp, rad, wall = run_spins(a.n, seed, a.periods, f=a.f, h0=a.h0, spp=a.spp, chunk=a.chunk,
                                      lubrication=not a.no_lubrication)
        res = dict(seed=seed, wall_s=wall, finite=bool(np.isfinite(om).all() and np.isfinite(rp).all()),
                   **analyse(om, rp, rad, a.f, a.discard))
        if a.no_series:
            res.pop("I_per_period")
        print(f"# seed {seed}: <I> = {res['mean_I']:+.3f} +- {res['stderr_mean_I']:.3f} (tau {res['tau_I_periods']:.1f}), "
              f"pair corr {res['pair_sense_corr']:+.2f} (random {res['pair_sense_corr_random']:+.2f}), "
              f"reversals {res['reversal_rate_per_spinner_period']:.4f}/period, wall {wall:.0f} s",
              file=sys.stderr, flush=True)
        runs.append(res)
    means = np.array([r["mean_I"] for r in runs])
    report = dict(benchmark="spinner_imbalance", n=a.n, periods=a.periods, discard=a.discard, f=a.f, h0_oe=a.h0,
                  steps_per_period=a.spp, lubrication=not a.no_lubrication, **machine(),
                  seeds_mean_I=float(means.mean()), seeds_std_I=float(means.std(ddof=1)) if means.size > 1 else 0.0,
                  max_abs_mean_I=float(np.abs(means).max()), runs=runs)
    emit(report, a.out)


if __name__ == "__main__":
    main()
