"""How much room the neighbour list gets after an overflow, and what that costs later steps.

When a row of the Dense list outgrows its width inside a chunk, the simulator reallocates with
``neighbors.grown_extra_capacity`` more slots per particle and redoes the chunk; every later
step then pays for the wider (N, K) pair arrays. This script runs the full-model roller pair of
fig8b (``bench_allocator``'s ``roller_pair``: a = 3 dx, lid 5 a, zeta 1.24, w tau = 9; 11,340
particles) from rest for ``--steps`` steps in 200-step chunks, once per growth fraction, each in a
fresh process pinned to what this one may use, alternating. Per chunk it records the wall time,
the list width and the extra capacity; the summary gives the steps per second before and after the
first reallocation, the final width, and how far the two runs' roller centres end apart (the
list's width changes the order of the pair sums only, so they should agree to round-off).
The first chunk (compilation included) is reported apart and left out of the rates.

    python benchmarks/bench_list_growth.py [--growth 0.5,0.125] [--steps 2000]
        [--out benchmarks/results_list_growth_cpu.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)

CHUNK = 200


def child(growth: float, steps: int) -> dict:
    import jax
    import numpy as np

    from bench_allocator import _scene
    from jaxsph import neighbors, rigid

    neighbors.GROWTH = growth
    sc, dt = _scene("roller_pair")
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    cs, nbrs = sc.state, sim.allocate(sc.state)
    chunks = []
    for done in range(0, steps, CHUNK):
        t0 = time.perf_counter()
        cs, nbrs = sim.advance(cs, nbrs, CHUNK)[:2]
        jax.block_until_ready(cs)
        chunks.append(dict(end_step=done + CHUNK, wall_s=time.perf_counter() - t0,
                           width=int(nbrs.idx.shape[1]), extra_capacity=int(sim.extra_capacity)))
    first_width = chunks[0]["width"]
    grown = [i for i, c in enumerate(chunks) if c["width"] != first_width]
    k = grown[0] if grown else len(chunks)

    def rate(cs_):
        cs_ = [c for c in cs_ if c is not chunks[0]]
        return CHUNK * len(cs_) / sum(c["wall_s"] for c in cs_) if cs_ else None

    return dict(growth=growth, n_particles=int(sc.static.n), dt=float(dt), steps=steps, chunk=CHUNK,
                first_chunk_s=chunks[0]["wall_s"], first_width=first_width, final_width=chunks[-1]["width"],
                n_widths=len({c["width"] for c in chunks}), first_growth_chunk_end=chunks[k]["end_step"] if grown else None,
                steps_per_s_before_growth=rate(chunks[:k]),
                steps_per_s_from_growth_chunk=rate(chunks[k:]) if grown else None,
                steps_per_s_after_growth_chunk=rate(chunks[k + 1:]) if grown else None,
                steps_per_s_overall=rate(chunks), total_s=sum(c["wall_s"] for c in chunks),
                colloid_R=np.asarray(cs.colloids.R, np.float64).tolist(), chunks=chunks)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--growth", default="0.5,0.125", help="growth fractions to compare (comma-separated, each in (0, 2])")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", type=float, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        print(json.dumps(child(a.child, a.steps)))
        return
    try:
        growths = [float(g) for g in a.growth.split(",") if g.strip()]
    except ValueError:
        sys.exit(f"--growth {a.growth!r}: must be comma-separated numbers in (0, 2]")
    if not growths or any(not 0 < g <= 2 for g in growths):
        sys.exit(f"--growth {a.growth!r}: each fraction must be in (0, 2]")
    if a.steps < 2 * CHUNK or a.steps % CHUNK:
        sys.exit(f"--steps {a.steps}: must be a multiple of {CHUNK}, at least {2 * CHUNK}")
    runs = []
    for g in growths:
        out = subprocess.run([sys.executable, __file__, "--child", str(g), "--steps", str(a.steps)],
                             check=True, capture_output=True, text=True).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
        print(json.dumps({k: v for k, v in runs[-1].items() if k != "chunks"}), file=sys.stderr, flush=True)
    ref = runs[0]["colloid_R"]
    for r in runs:
        r["colloid_R_max_abs_diff_vs_first"] = max(abs(x - y) for p, q in zip(r["colloid_R"], ref) for x, y in zip(p, q))
    emit({"benchmark": "list_growth", **machine(), "date": time.strftime("%Y-%m-%d"),
          "affinity": sorted(os.sched_getaffinity(0)), "load_average_1min_at_end": os.getloadavg()[0],
          "units": "lengths in colloid radii a; colloid_R in the scene's units", "runs": runs}, a.out)


if __name__ == "__main__":
    main()
