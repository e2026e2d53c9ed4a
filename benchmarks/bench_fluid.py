"""Fluid-core throughput benchmark (JSON on stdout).

Cases: (a) 2D Taylor-Green, 100 x 100 = 10,000 particles (quintic, h = dx);
(b) 3D periodic box, 34^3 = 39,304 particles, cubic spline h = 1.2 dx (~58 neighbours
inside the support), stirred by random solenoidal modes so particles move and lists are
rebuilt. Each case runs twice side by side: with the Verlet skin (list reused until a
particle moved skin/2) and naive (skin 0: list rebuilt every step).

Each variant runs in its own subprocess so its peak RSS is its own. Reported per variant:
compile_s (first chunk minus a steady chunk), particle_steps_per_s (steady chunks,
rebuilds included), rebuilds per step, peak_rss_mb.

    python benchmarks/bench_fluid.py [--steps 200] [--cases tgv2d,box3d] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)


def run_variant(case: str, naive: bool, steps: int, chunk: int) -> dict:
    import dataclasses

    import jax

    from jaxsph.sph import neighbors

    from jaxsph import scenes
    from jaxsph.sph.integrate import Simulator
    from jaxsph.sph.timestep import time_step_limits

    if case == "tgv2d":
        sc = scenes.taylor_green(n=100)
    elif case == "box3d":
        sc = scenes.periodic_box(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)
    else:
        raise SystemExit(f"unknown case {case!r}")
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    settings = neighbors.default_settings(sc.static)
    if naive:
        settings = dataclasses.replace(settings, skin=0.0)
    sim = Simulator(sc.static, sc.params, dt, settings=settings)
    t0 = time.perf_counter()
    nbrs = sim.allocate(sc.state)
    jax.block_until_ready(nbrs.idx)
    alloc_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, nbrs, info = sim.advance(sc.state, nbrs, chunk)
    jax.block_until_ready(state.particles.r)
    first = time.perf_counter() - t0
    done, rebuilds, t0 = 0, 0, time.perf_counter()
    while done < steps:
        state, nbrs, info = sim.advance(state, nbrs, chunk)
        done += chunk
        rebuilds += info["n_rebuilds"]
    jax.block_until_ready(state.particles.r)
    wall = time.perf_counter() - t0
    per_chunk = wall / (done / chunk)
    return {
        "case": case, "variant": "naive_rebuild_every_step" if naive else "verlet_skin",
        "n_particles": sc.static.n, "steps_timed": done, "chunk": chunk, "dt": dt,
        "skin_over_cutoff": settings.skin / sc.static.cutoff, "capacity_per_particle": info["capacity"],
        "allocate_s": alloc_s, "compile_s": max(first - per_chunk, 0.0),
        "particle_steps_per_s": sc.static.n * done / wall, "wall_s": wall,
        "rebuilds_per_step": rebuilds / done,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "device": str(jax.devices()[0]), "dtype": str(state.particles.r.dtype),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--cases", default="tgv2d,box3d")
    ap.add_argument("--out", default=None)
    ap.add_argument("--_one", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--_naive", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._one:
        print(json.dumps(run_variant(a._one[0], a._naive, int(a._one[1]), a.chunk)))
        return
    results = []
    for case in a.cases.split(","):
        pair = {}
        for naive in (False, True):
            steps = a.steps if not naive else max(a.chunk, a.steps // 4)  # naive is slow: fewer steps
            cmd = [sys.executable, __file__, "--_one", case, str(steps), "--chunk", str(a.chunk)]
            cmd += ["--_naive"] if naive else []
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            results.append(r)
            pair[r["variant"]] = r["particle_steps_per_s"]
            print(json.dumps(r), file=sys.stderr)
        results.append({"case": case, "speedup_skin_over_naive":
                        pair["verlet_skin"] / pair["naive_rebuild_every_step"]})
    report = {"benchmark": "fluid", **machine(), "results": results}
    emit(report, a.out)


if __name__ == "__main__":
    main()
