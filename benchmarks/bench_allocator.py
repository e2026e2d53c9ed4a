"""glibc malloc tuning (``jaxsph.process``) against glibc's defaults, full-model steps on CPU.

Each measurement is a fresh process (the setting is per process) pinned to what this one may
use; the variants alternate (default, tuned, default, tuned, ...) so both see the same load.
A child builds the scene, advances one warm chunk (compilation + first steps: ``first_chunk_s``),
then times ``--steps`` more steps: steps per second, minor page faults per step and the user
and kernel CPU seconds of that chunk (``resource.getrusage``), peak RSS, and a checksum of the
final positions: the setting must not change a single bit of the result.

Cases: ``roller_pair`` -- the full-model lone roller pair of fig8b (``scenes.roller_cases
.single_roller``, a = 3 dx, lid 5 a, zeta 1.24, w tau = 9; 11,340 particles); ``ensemble`` --
the paper's 3D roller scene (``roller_ensemble``: 220 rollers, 40,768 particles); ``fluid_box`` --
``bench_fluid.py``'s stirred 3D periodic box (39,304 particles, fluid only, ``integrate.Simulator``).

    python benchmarks/bench_allocator.py [--cases roller_pair,ensemble,fluid_box] [--rounds 2]
        [--out benchmarks/results_allocator_cpu.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)

STEPS = {"roller_pair": 100, "ensemble": 20, "fluid_box": 50}


def _scene(case):
    from jaxsph.validation import rollers as VR
    from jaxsph.scenes import roller_cases
    from jaxsph.scenes.wall_model import WallModel
    from jaxsph.sph.timestep import colloid_time_step_limits

    if case == "roller_pair":
        kw = dict(n_radius=3, box_z=5.0, pair=True, wall=WallModel(wall_friction=1.24), omega_tau=9.0, lam=2.0)
        sc = roller_cases.single_roller(**kw)
        drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=9.0, b0=1.0)  # the scene defaults
        return sc, VR.roller_dt(sc, drv)[0]
    sc = roller_cases.roller_ensemble()
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    return sc, colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])["dt"]


def child(case, steps):
    import jax
    import numpy as np

    from jaxsph import process as allocator

    from jaxsph.colloids import rigid

    if case == "fluid_box":
        from jaxsph import scenes
        from jaxsph.sph.integrate import Simulator
        from jaxsph.sph.timestep import time_step_limits

        sc = scenes.periodic_box(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)
        dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
        sim = Simulator(sc.static, sc.params, dt)
        pos = lambda s: s.particles.r
    else:
        sc, dt = _scene(case)
        sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
        pos = lambda s: s.sim.particles.r
    cs, nbrs = sc.state, sim.allocate(sc.state)
    t0 = time.perf_counter()
    cs, nbrs = sim.advance(cs, nbrs, steps)[:2]
    jax.block_until_ready(cs)
    t1 = time.perf_counter()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    cs, nbrs = sim.advance(cs, nbrs, steps)[:2]
    jax.block_until_ready(cs)
    t2 = time.perf_counter()
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    r = np.asarray(pos(cs))
    return dict(case=case, tuned=bool(allocator._applied), n_particles=int(sc.static.n), dt=float(dt), steps=steps,
                first_chunk_s=t1 - t0, steady_s=t2 - t1, steps_per_s=steps / (t2 - t1),
                particle_steps_per_s=int(sc.static.n) * steps / (t2 - t1),
                minflt_per_step=(r1.ru_minflt - r0.ru_minflt) / steps,
                user_s=r1.ru_utime - r0.ru_utime, sys_s=r1.ru_stime - r0.ru_stime,
                peak_rss_mb=r1.ru_maxrss / 1024.0, finite=bool(np.all(np.isfinite(r))),
                positions_sha1=hashlib.sha1(r.tobytes()).hexdigest())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="roller_pair,ensemble,fluid_box")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child, STEPS[a.child])))
        return
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in STEPS]
    if bad:
        sys.exit(f"--cases: {', '.join(bad)} unknown; allowed: {', '.join(STEPS)}")
    runs = []
    for case in cases:
        for _ in range(a.rounds):
            for tuned in (False, True):
                env = {**os.environ, "JAXSPH_MALLOC_TUNING": "1" if tuned else "0"}
                out = subprocess.run([sys.executable, __file__, "--child", case], env=env, check=True,
                                     capture_output=True, text=True).stdout
                runs.append(json.loads(out.strip().splitlines()[-1]))
                print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    summary = {}
    for case in cases:
        rs = [r for r in runs if r["case"] == case]
        base, tun = [r for r in rs if not r["tuned"]], [r for r in rs if r["tuned"]]
        ratios = [t["steps_per_s"] / b["steps_per_s"] for b, t in zip(base, tun)]
        summary[case] = dict(speedup_per_round=ratios, speedup_median=statistics.median(ratios),
                             same_result=len({r["positions_sha1"] for r in rs}) == 1,
                             minflt_per_step_default=base[0]["minflt_per_step"], minflt_per_step_tuned=tun[0]["minflt_per_step"])
    emit({"benchmark": "allocator", **machine(), "date": time.strftime("%Y-%m-%d"),
          "affinity": sorted(os.sched_getaffinity(0)), "load_average_1min_at_end": os.getloadavg()[0],
          "summary": summary, "runs": runs}, a.out)


if __name__ == "__main__":
    main()
