"""The fluid cases of tests/sph/test_sharding.py, run on one device or split over several.

``python tests/sph/sharded_case.py DIR DEVICES CASE...`` runs each CASE with ``ShardedSimulator``
over DEVICES devices and writes DIR/CASE.npz: the final state, the stored list's per-device
shard shapes and whether the compiled chunk holds the list as rows of ceil(n / DEVICES). The environment must make the
devices visible before jax is imported (on CPU: XLA_FLAGS=--xla_force_host_platform_device_count=N).
``run(CASE, None)`` is the one-device reference (``integrate.Simulator``).
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys

import jax
import numpy as np

from jaxsph import scenes
from jaxsph.sph import neighbors
from jaxsph.sph.integrate import Simulator
from jaxsph.sph.sharding import ShardedSimulator
from jaxsph.sph.timestep import choose_dt, time_step_limits

# name: (scene builder, float64?, list capacity multiplier). Each has a particle count that 2 does
# not divide: 225; 63 fluid + 54 wall = 117; 2,209. The small ones use the brute-force list, the
# 2,209-particle one the cell-list search; with a list only as wide as the fullest row at allocation
# (multiplier 1), "taylor_green_overflow" overflows and reallocates a wider list mid-run.
CASES = {
    "taylor_green": (lambda: scenes.taylor_green(n=15, re=100.0, dtype="float32"), False, 1.25),
    "poiseuille": (lambda: scenes.poiseuille(dim=2, n=7, n_periodic=9, dtype="float64"), True, 1.25),
    "taylor_green_cells": (lambda: scenes.taylor_green(n=47, re=100.0, dtype="float32"), False, 1.25),
    "taylor_green_overflow": (lambda: scenes.taylor_green(n=15, re=100.0, dtype="float32"), False, 1.0),
}
CHUNKS = (25, 25)  # 50 steps in two calls, so the stored (padded) list is carried from one call to the next


def run(case: str, devices: int | None) -> dict:
    """The state after 50 steps of ``case`` (numpy arrays); devices None: the one-device Simulator."""
    build, x64, multiplier = CASES[case]
    with jax.enable_x64(x64):
        sc = build()
        dt = choose_dt(time_step_limits(sc.state, sc.params, sc.static))
        settings = dataclasses.replace(neighbors.default_settings(sc.static), capacity_multiplier=multiplier)
        if devices is None:
            sim = Simulator(sc.static, sc.params, dt, settings=settings)
        else:
            sim = ShardedSimulator(sc.static, sc.params, dt, settings=settings, devices=devices)
        nbrs = sim.allocate(sc.state)
        state = sc.state
        for k in CHUNKS:
            state, nbrs, info = sim.advance(state, nbrs, k)
        P = state.particles
        out = {k: np.asarray(getattr(P, k)) for k in ("r", "v", "rho", "acc")}
        out.update(t=np.asarray(state.t), step=np.asarray(state.step), n=sc.static.n, width=nbrs.idx.shape[1],
                   n_reallocations=info["n_reallocations"])
        if devices is not None:
            out["shard_shapes"] = np.array([s.data.shape for s in nbrs.idx.addressable_shards])
            hlo = sim.chunk_hlo(state, nbrs, CHUNKS[0])
            rows = -(-sc.static.n // devices)
            out["list_rows_split"] = bool(re.search(rf"s32\[{rows},{nbrs.idx.shape[1]}\]", hlo))
        return out


if __name__ == "__main__":
    path, n_dev = sys.argv[1], int(sys.argv[2])
    for case in sys.argv[3:]:
        np.savez(os.path.join(path, f"{case}.npz"), **run(case, n_dev))
