#!/usr/bin/env bash
# One prepared device check (JSON on stdout): the 3D fluid box and the 220-roller scene on the
# default JAX device, particle-steps/s, peak device memory and compile time. Meant to finish in
# under 8 minutes on one GPU at the defaults; on a CPU, run it at a tiny size to check it works:
#
#   JAXSPH_CHECK_BOX_N=12 JAXSPH_CHECK_ROLLERS=8 JAXSPH_CHECK_LATERAL=16 bash benchmarks/gpu_check.sh
#
# Settings (environment variables):
#   JAXSPH_CHECK_BOX_N     particles per side of the 3D box (default 100: 1,000,000 particles;
#                          cubic spline h = 1.2 dx, stirred, Verlet-skin list)
#   JAXSPH_CHECK_ROLLERS   rollers in the roller scene (default 220; 0 skips it)
#   JAXSPH_CHECK_LATERAL   lateral lattice sites of the roller slab (default 56: 40,768 particles)
#   JAXSPH_CHECK_STEPS     timed steps per case (default 200), in chunks of JAXSPH_CHECK_CHUNK (default 50)
#   JAXSPH_CHECK_OUT       also write the JSON to this file
# Reported per case: n_particles, allocate_s (first neighbour list, host), compile_s (first chunk
# minus a steady chunk), step_s and particle_steps_per_s (steady chunks, rebuilds included),
# rebuilds_per_step (fluid box only), capacity_per_particle, peak_device_bytes (the device's peak_bytes_in_use
# where the backend reports it, else null) and the process's peak RSS [MB].
set -euo pipefail
cd "$(dirname "$0")/.."
exec python - <<'EOF'
import json, os, resource, time

import jax

from jaxsph import scenes
from jaxsph.colloids import rigid
from jaxsph.scenes import roller_cases
from jaxsph.sph.integrate import Simulator
from jaxsph.sph.timestep import colloid_time_step_limits, time_step_limits

env = lambda k, d: int(os.environ.get(k, d))
BOX_N, ROLLERS, LATERAL = env("JAXSPH_CHECK_BOX_N", 100), env("JAXSPH_CHECK_ROLLERS", 220), env("JAXSPH_CHECK_LATERAL", 56)
STEPS, CHUNK = env("JAXSPH_CHECK_STEPS", 200), env("JAXSPH_CHECK_CHUNK", 50)


def peak_device_bytes():
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def timed(sim, state, n, pos):
    t0 = time.perf_counter()
    nbrs = sim.allocate(state)
    jax.block_until_ready(nbrs.idx)
    alloc = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, nbrs, _ = sim.advance(state, nbrs, CHUNK)
    jax.block_until_ready(pos(state))
    first = time.perf_counter() - t0
    done, rebuilds, t0 = 0, 0, time.perf_counter()
    while done < STEPS:
        state, nbrs, info = sim.advance(state, nbrs, CHUNK)
        done += CHUNK
        # the fluid simulator counts its rebuilds; the coupled one returns its records instead
        rebuilds = rebuilds + info["n_rebuilds"] if isinstance(info, dict) else None
    jax.block_until_ready(pos(state))
    wall = time.perf_counter() - t0
    per_chunk = wall * CHUNK / done
    return {"n_particles": n, "allocate_s": alloc, "compile_s": max(first - per_chunk, 0.0), "step_s": wall / done,
            "particle_steps_per_s": n * done / wall, "steps_timed": done, "rebuilds_per_step": None if rebuilds is None else rebuilds / done,
            "capacity_per_particle": int(nbrs.idx.shape[1]), "peak_device_bytes": peak_device_bytes(),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


report = {"benchmark": "gpu_check", "device": str(jax.devices()[0]), "platform": jax.devices()[0].platform,
          "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "results": {}}
sc = scenes.periodic_box(dim=3, n=BOX_N, kernel="cubic", h_factor=1.2, re=100.0)
dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
report["results"]["box3d"] = timed(Simulator(sc.static, sc.params, dt), sc.state, sc.static.n, lambda s: s.particles.r)
if ROLLERS > 0:
    sc = roller_cases.roller_ensemble(n_colloids=ROLLERS, n_lateral=LATERAL)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    dt = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])["dt"]
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    report["results"]["rollers"] = dict(timed(sim, sc.state, sc.static.n, lambda s: s.sim.particles.r), n_colloids=ROLLERS)
text = json.dumps(report, indent=2)
print(text)
if os.environ.get("JAXSPH_CHECK_OUT"):
    with open(os.environ["JAXSPH_CHECK_OUT"], "w") as f:
        f.write(text + "\n")
EOF
