"""Coupled fluid + rigid-colloid throughput on the paper's 3D roller scene size (JSON on stdout).

Scene: ``scenes.roller_cases.roller_ensemble`` defaults -- a periodic 56 x 56 slab, 7 fluid
layers between 3 + 3 no-slip wall layers (quintic, h = dx), 220 rollers of radius 1.5 dx
(members carved out of the fluid lattice) on the bottom, vertical AC field, dipole-dipole
forces and torques among all 220 colloids (no cutoff), steric repulsion, harmonic
confinement, gravity, wall contact: 40,768 SPH particles in all.

Variants, same lattice and particle count, same dt, built and compiled in ONE process and
then timed in alternating chunks (fluid, coupled, fluid, coupled, ...) so that both see the
same machine load (the 2-core CI machine is shared; a sequential A-then-B run measured the
coupled step *faster* than the fluid one under a changing load):
  * ``fluid_only``: the same slab with no colloids (the member sites are fluid), stepped by
    ``integrate.Simulator``;
  * ``coupled``: ``rigid.CoupledSimulator`` (member kinematics, fluid step, eq. 11 force /
    torque reduction, magnetics, contact and lubrication, Newton-Euler).
Reported: compile_s per variant (first chunk minus the median steady chunk), step_s (median
wall time of a steady chunk / chunk), cpu_step_s (process CPU time, less sensitive to other
jobs), particle_steps_per_s, and colloid_overhead = t_coupled / t_fluid - 1 from the median
of the per-round ratios (wall and CPU). Plus ``external_forces_s``: one jitted evaluation of
the colloid-only terms (magnetics, steric, confinement, contact) for the 220 colloids.

    python benchmarks/bench_colloids.py [--rounds 4] [--chunk 5] [--out benchmarks/results_colloids_cpu.json]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)


def _timed(fn):
    import jax

    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    jax.block_until_ready(out)
    return out, time.perf_counter() - t0, time.process_time() - c0


def run(rounds: int, chunk: int) -> dict:
    import jax
    import numpy as np

    from jaxsph.colloids import rigid
    from jaxsph.sph.integrate import Simulator
    from jaxsph.scenes import roller_cases
    from jaxsph.sph.timestep import colloid_time_step_limits

    sc = roller_cases.roller_ensemble()
    fl = roller_cases.roller_ensemble(with_colloids=False)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    lim = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])
    dt = lim["dt"]
    sims = {"fluid_only": Simulator(fl.static, fl.params, dt),
            "coupled": rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)}
    states = {"fluid_only": fl.state, "coupled": sc.state}
    pos = {"fluid_only": lambda s: s.particles.r, "coupled": lambda s: s.sim.particles.r}
    out = {k: {"variant": k, "n_particles": (fl if k == "fluid_only" else sc).static.n} for k in sims}
    nbrs = {}
    for k, sim in sims.items():
        nbrs[k], out[k]["allocate_s"], _ = _timed(lambda: sim.allocate(states[k]))
        (states[k], nbrs[k]), out[k]["first_chunk_s"], _ = _timed(
            lambda: tuple(sim.advance(states[k], nbrs[k], chunk)[:2]))
    walls = {k: [] for k in sims}
    cpus = {k: [] for k in sims}
    for _ in range(rounds):
        for k, sim in sims.items():
            (states[k], nbrs[k]), w, c = _timed(lambda: tuple(sim.advance(states[k], nbrs[k], chunk)[:2]))
            walls[k].append(w)
            cpus[k].append(c)
    for k in sims:
        w = float(np.median(walls[k]))
        out[k].update(chunk=chunk, rounds=rounds, steps_timed=rounds * chunk,
                      compile_s=max(out[k]["first_chunk_s"] - w, 0.0), step_s=w / chunk,
                      cpu_step_s=float(np.median(cpus[k])) / chunk,
                      particle_steps_per_s=out[k]["n_particles"] * chunk / w,
                      chunk_wall_s=[float(x) for x in walls[k]], capacity_per_particle=int(nbrs[k].idx.shape[1]),
                      finite=bool(np.all(np.isfinite(np.asarray(pos[k](states[k]))))))
    ext_f = jax.jit(lambda col, t: rigid.external_forces(col, sc.bodies, sc.ext, sc.params, t, 3))
    jax.block_until_ready(ext_f(sc.state.colloids, 0.1))
    _, w, _ = _timed(lambda: [ext_f(sc.state.colloids, 0.1 + 1e-3 * i) for i in range(10)])
    out["coupled"].update(external_forces_s=w / 10, n_colloids=int(sc.bodies.mass.shape[0]),
                          n_members=sc.static.n_colloid)
    ratio_w = float(np.median(np.asarray(walls["coupled"]) / np.asarray(walls["fluid_only"])))
    ratio_c = float(np.median(np.asarray(cpus["coupled"]) / np.asarray(cpus["fluid_only"])))
    return {"dt": dt, "dt_limits": {k: float(v) for k, v in lim.items()}, "results": out,
            "colloid_overhead_wall": ratio_w - 1.0, "colloid_overhead_cpu": ratio_c - 1.0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "device": str(jax.devices()[0]), "dtype": str(sc.state.sim.particles.r.dtype)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--chunk", type=int, default=5)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    res = run(a.rounds, a.chunk)
    report = {"benchmark": "colloids", "scene": "roller_ensemble (220 rollers, 40,768 SPH particles)",
              **machine(), "load_average_1min_at_end": os.getloadavg()[0], **res, "colloid_overhead_target": 0.25,
              "overhead_target_met": bool(max(res["colloid_overhead_wall"], res["colloid_overhead_cpu"]) < 0.25)}
    emit(report, a.out)


if __name__ == "__main__":
    main()
