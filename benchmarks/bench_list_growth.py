"""How much room the neighbour list gets after an overflow, and what that costs the later steps.

When a row of the Dense list outgrows its width inside a chunk, the simulator reallocates with
``neighbors.grown_extra_capacity`` more slots per particle (and proportionally more cell
capacity) and redoes the chunk; every later step pays for the wider (N, K) pair arrays.

Case: the full-model roller pair of fig8b (``bench_allocator``'s ``roller_pair``: a = 3 dx,
lid 5 a, zeta 1.24, w tau = 9; 11,340 particles), from rest.
1. It runs in 200-step chunks until the list first reallocates (at most ``--max-steps``) and
   notes the width before and after.
2. From the state reached, it allocates the list twice, with the extra capacity that the rule
   used before it gives at that overflow (1/2 of the width) and with the current rule's
   (``neighbors.GROWTH`` of the width), and times ``--steps`` steps with each, alternating,
   ``--rounds`` times in this one process (a compilation chunk for each first, reported apart).
   Both continue the same state, so the two must agree to round-off (the width changes only the
   order of the pair sums): the largest difference of the particle positions is reported.

    python benchmarks/bench_list_growth.py [--steps 100] [--rounds 3] [--max-steps 2000]
        [--out benchmarks/results_list_growth_cpu.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)

CHUNK = 200


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100, help="timed steps per variant and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=2000, help="give up looking for an overflow after this many")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    for name in ("steps", "rounds", "max_steps"):
        if getattr(a, name) < 1:
            sys.exit(f"--{name.replace('_', '-')} {getattr(a, name)}: must be a positive integer")

    import jax
    import numpy as np

    from bench_allocator import _scene
    from jaxsph.sph import neighbors
    from jaxsph.colloids import rigid

    sc, dt = _scene("roller_pair")
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    cs, nbrs = sc.state, sim.allocate(sc.state)
    width0, trace, t0 = int(nbrs.idx.shape[1]), [], time.perf_counter()
    while int(cs.sim.step) < a.max_steps and sim.extra_capacity == 0:
        c0 = time.perf_counter()
        cs, nbrs = sim.advance(cs, nbrs, CHUNK)[:2]
        jax.block_until_ready(cs)
        trace.append(dict(end_step=int(cs.sim.step), wall_s=time.perf_counter() - c0, width=int(nbrs.idx.shape[1])))
        print(trace[-1], file=sys.stderr, flush=True)
    if sim.extra_capacity == 0:
        sys.exit(f"no overflow within --max-steps {a.max_steps}; nothing to compare")
    extras = {"half_width (former rule)": max(8, width0 // 2), f"current ({neighbors.GROWTH:g} of the width)":
              neighbors.grown_extra_capacity(width0, 0)}

    variants = {}
    for name, extra in extras.items():
        nb = sim.neighbor_fn.allocate(cs.sim.particles.r, extra_capacity=extra)
        c0 = time.perf_counter()
        out, nb_out, _ = sim._chunk(cs, nb, sim.params, sim.ext, sim.dt, a.steps)
        jax.block_until_ready(out)
        variants[name] = dict(extra_capacity=extra, width=int(nb.idx.shape[1]), first_chunk_s=time.perf_counter() - c0,
                              list=nb, overflow=bool(nb_out.did_buffer_overflow), steps_per_s=[],
                              r=np.asarray(out.sim.particles.r, np.float64))
    for _ in range(a.rounds):
        for v in variants.values():
            c0 = time.perf_counter()
            out, nb_out, _ = sim._chunk(cs, v["list"], sim.params, sim.ext, sim.dt, a.steps)
            jax.block_until_ready(out)
            v["steps_per_s"].append(a.steps / (time.perf_counter() - c0))
            v["overflow"] |= bool(nb_out.did_buffer_overflow)
    (old, new) = variants.values()
    ratios = [n / o for o, n in zip(old["steps_per_s"], new["steps_per_s"])]
    for v in variants.values():
        v.pop("list")
    emit({"benchmark": "list_growth", **machine(), "date": time.strftime("%Y-%m-%d"),
          "affinity": sorted(os.sched_getaffinity(0)), "load_average_1min_at_end": os.getloadavg()[0],
          "case": "roller_pair (fig8b cell, a = 3 dx, lid 5 a, zeta 1.24, w tau = 9)", "n_particles": int(sc.static.n),
          "dt": float(dt), "first_width": width0, "first_overflow_chunk_end_step": trace[-1]["end_step"],
          "search_s": time.perf_counter() - t0, "search_trace": trace, "timed_steps": a.steps, "rounds": a.rounds,
          "speedup_current_over_half_width_per_round": ratios, "speedup_median": statistics.median(ratios),
          "positions_max_abs_diff": float(np.abs(old.pop("r") - new.pop("r")).max()),
          "variants": variants}, a.out)


if __name__ == "__main__":
    main()
