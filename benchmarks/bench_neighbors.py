"""Neighbour-list rebuild benchmark: jaxsph's cell search against jax-md's, side by side (JSON).

Scenes: the paper's 3D roller scene (examples/roller_ensemble.toml with kernel = "wendland_c2":
40,768 particles) and the 3D periodic fluid box of bench_fluid.py
(39,304 particles, cubic spline). For each, both rebuilds start from the same allocated list;
positions get a random kick of 0.01 (so the rebuild is real) and the reference position is set
far away so that every call rebuilds. Reported: compile_s (first call minus a steady one),
rebuild_s (best of --repeats steady calls), the speed-up ratio measured in the same process,
candidates per particle, whether the two give the same neighbour sets, and if not the pairs listed
by one of them only with their largest relative distance from the list radius (round-off shows as
~1e-7).

    python benchmarks/bench_neighbors.py [--scenes rollers,box3d] [--repeats 5] [--out results.json]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)


def _scene(name):
    from jaxsph import scenes
    from jaxsph.scenes.roller_cases import roller_ensemble

    if name == "rollers":
        sc = roller_ensemble(kernel="wendland_c2")
        return sc.static, sc.state.sim.particles.r
    if name == "box3d":
        sc = scenes.periodic_box(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)
        return sc.static, sc.state.particles.r
    raise SystemExit(f"unknown scene {name!r}; allowed: rollers, box3d")


def _timed(fn, arg, repeats):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(arg))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(arg))
        times.append(time.perf_counter() - t0)
    return out, first - min(times), min(times)


def bench(name, repeats):
    import dataclasses

    import jax
    import jax.numpy as jnp

    from jaxsph.sph import neighbors

    static, r0 = _scene(name)
    r1 = jnp.mod(r0 + 0.01 * jax.random.normal(jax.random.PRNGKey(0), r0.shape, r0.dtype), jnp.asarray(static.box))
    base = neighbors.default_settings(static)
    row = {"scene": name, "n_particles": int(r0.shape[0]), "list_radius": float(static.cutoff + base.skin)}
    sets = {}
    for rebuild in ("jax-md", "jaxsph"):
        fn = neighbors.make_neighbor_fn(static, dataclasses.replace(base, rebuild=rebuild))
        t0 = time.perf_counter()
        nbrs = jax.block_until_ready(fn.allocate(r0))
        alloc_s = time.perf_counter() - t0
        far = nbrs.set(reference_position=r0 + 1e3)  # every update rebuilds
        out, compile_s, rebuild_s = _timed(jax.jit(lambda r, nb=far: neighbors.update(nb, r)), r1, repeats)
        idx = np.asarray(out.idx)
        sets[rebuild] = [frozenset(x[x < len(idx)].tolist()) for x in idx]
        search = getattr(nbrs.update_fn, "__self__", None)
        cand = (len(search.offsets) * search.capacity if isinstance(search, neighbors._CellSearch)
                else 3 ** r0.shape[1] * int(nbrs.cell_list_capacity))
        row[rebuild] = {"allocate_s": round(alloc_s, 3), "compile_s": round(compile_s, 3),
                        "rebuild_s": round(rebuild_s, 4), "candidates_per_particle": cand,
                        "width": int(idx.shape[1]), "overflow": bool(out.did_buffer_overflow)}
    row["speedup"] = round(row["jax-md"]["rebuild_s"] / row["jaxsph"]["rebuild_s"], 2)
    row["same_neighbour_sets"] = sets["jax-md"] == sets["jaxsph"]
    # pairs listed by one rebuild only, and how far from the list radius they are (|r / radius - 1|):
    # float32 round-off of two differently computed distances puts a pair at ~1e-7 on either side
    r, box, radius = np.asarray(r1, np.float64), np.asarray(static.box, float), row["list_radius"]
    margins = []
    for i, (a, b) in enumerate(zip(sets["jax-md"], sets["jaxsph"])):
        for j in a ^ b:
            d = r[j] - r[i]
            d -= box * np.round(d / box)
            margins.append(abs(float(np.sqrt(d @ d)) / radius - 1.0))
    row["pairs_listed_by_one_only"] = len(margins)
    row["their_largest_distance_from_the_radius"] = max(margins, default=0.0)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="rollers,box3d")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    import jax

    report = {"benchmark": "neighbour-list rebuild", **machine(), "backend": jax.default_backend(),
              "dtype": "float32", "cases": [bench(s, args.repeats) for s in args.scenes.split(",")]}
    emit(report, args.out)


if __name__ == "__main__":
    main()
