"""Fluid-core throughput, the working tree's SPH pass beside a baseline revision's (JSON on stdout).

Cases (float32, Verlet-skin lists, rebuilds included):
  * ``tgv2d``: 2D Taylor-Green, 100 x 100 = 10,000 particles (quintic, h = dx, particle shifting);
  * ``box3d``: 3D periodic box, 34^3 = 39,304 particles, cubic spline h = 1.2 dx (~58 neighbours
    inside the support), stirred by random solenoidal modes so particles move and lists are rebuilt;
  * ``rollers``: the 220-roller scene (``scenes.roller_cases.roller_ensemble``, 40,768 particles,
    quintic h = dx), fluid and colloids coupled (``rigid.CoupledSimulator``).

With ``--baseline REV`` each case runs twice in ONE process, in alternating chunks (baseline,
current, baseline, ...) so that both see the same machine load: the source tree of commit REV
(``git archive``) is imported first, its scene built, its list allocated and its first chunk
compiled; its modules are then dropped from ``sys.modules`` (the objects built keep their own)
and the working tree's ``jaxsph`` is imported for the second variant. Each case runs in its own
subprocess.

Reported per variant: allocate_s (first neighbour list), compile_s (first chunk minus the median
steady chunk), step_s and particle_steps_per_s (median steady chunk), rebuilds_per_step (fluid cases),
capacity_per_particle (list width), warm_steps (untimed steps run after the first chunk, so that
the timed ones see a developed flow: the rollers spun up, the list rebuilt as they move); per
case: speedup (baseline step_s / current step_s, median of the per-round ratios) and
max_position_difference between the two variants after the same steps (round-off, grown by the
flow); per run: the 1-minute load average at start and end.

    python benchmarks/bench_fluid.py [--cases tgv2d,box3d] [--baseline REV] [--rounds 4] [--chunk 25]
        [--warm STEPS] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASES = ("tgv2d", "box3d", "rollers")


def _import_tree():
    """The jaxsph modules a case needs, imported from whatever ``jaxsph`` is first on sys.path."""
    from jaxsph import scenes
    from jaxsph.colloids import rigid
    from jaxsph.scenes import roller_cases
    from jaxsph.sph.integrate import Simulator
    from jaxsph.sph.timestep import colloid_time_step_limits, time_step_limits

    return dict(scenes=scenes, rigid=rigid, roller_cases=roller_cases, Simulator=Simulator,
                time_step_limits=time_step_limits, colloid_time_step_limits=colloid_time_step_limits)


def _build(case: str, m: dict):
    """(simulator, state, positions-of-state) for one case with one tree's modules."""
    if case == "rollers":
        rc = m["roller_cases"]
        sc = rc.roller_ensemble()
        drv = rc.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
        dt = m["colloid_time_step_limits"](sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])["dt"]
        sim = m["rigid"].CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
        return sim, sc.state, sc.static.n, (lambda s: s.sim.particles.r)
    if case == "tgv2d":
        sc = m["scenes"].taylor_green(n=100)
    else:
        sc = m["scenes"].periodic_box(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)
    dt = m["time_step_limits"](sc.state, sc.params, sc.static)["dt"]
    return m["Simulator"](sc.static, sc.params, dt), sc.state, sc.static.n, (lambda s: s.particles.r)


class _Variant:
    def __init__(self, name, case, mods, chunk, warm=0):
        import jax

        self.name, self.chunk, self.walls, self.rebuilds = name, chunk, [], 0
        self.sim, self.state, self.n, self.pos = _build(case, mods)
        t0 = time.perf_counter()
        self.nbrs = self.sim.allocate(self.state)
        jax.block_until_ready(self.nbrs.idx)
        self.allocate_s = time.perf_counter() - t0
        self.first_chunk_s = self.advance()
        self.warm_steps = chunk * (-(-warm // chunk))
        for _ in range(self.warm_steps // chunk):
            self.advance()

    def advance(self):
        import jax

        t0 = time.perf_counter()
        self.state, self.nbrs, info = self.sim.advance(self.state, self.nbrs, self.chunk)
        jax.block_until_ready(self.pos(self.state))
        # the fluid simulator counts its rebuilds; the coupled one returns its records instead
        self.chunk_rebuilds = info["n_rebuilds"] if isinstance(info, dict) else None
        return time.perf_counter() - t0

    def timed_chunk(self):
        self.walls.append(self.advance())
        self.rebuilds = None if self.chunk_rebuilds is None else self.rebuilds + self.chunk_rebuilds

    def report(self):
        import numpy as np

        w = float(np.median(self.walls))
        return {"variant": self.name, "n_particles": self.n, "chunk": self.chunk, "steps_timed": len(self.walls) * self.chunk,
                "allocate_s": self.allocate_s, "compile_s": max(self.first_chunk_s - w, 0.0), "step_s": w / self.chunk,
                "particle_steps_per_s": self.n * self.chunk / w, "chunk_wall_s": self.walls,
                "rebuilds_per_step": None if self.rebuilds is None else self.rebuilds / (len(self.walls) * self.chunk),
                "capacity_per_particle": int(self.nbrs.idx.shape[1]),
                "warm_steps": self.warm_steps}


def run_case(case: str, baseline_src: str | None, rounds: int, chunk: int, warm: int = 0) -> dict:
    variants = []
    if baseline_src:
        sys.path.insert(0, baseline_src)
        variants.append(_Variant("baseline", case, _import_tree(), chunk, warm))
        sys.path.remove(baseline_src)
        for name in [k for k in sys.modules if k == "jaxsph" or k.startswith("jaxsph.")]:
            del sys.modules[name]
    variants.append(_Variant("current", case, _import_tree(), chunk, warm))
    for _ in range(rounds):
        for v in variants:
            v.timed_chunk()
    import jax
    import numpy as np

    out = {"case": case, "results": [v.report() for v in variants], "device": str(jax.devices()[0]),
           "dtype": str(variants[-1].pos(variants[-1].state).dtype),
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if baseline_src:
        base, cur = variants
        out["speedup"] = float(np.median(np.asarray(base.walls) / np.asarray(cur.walls)))
        out["max_position_difference"] = float(np.max(np.abs(np.asarray(base.pos(base.state))
                                                             - np.asarray(cur.pos(cur.state)))))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="tgv2d,box3d", help=f"comma-separated, of: {', '.join(CASES)}")
    ap.add_argument("--baseline", default=None, help="git revision whose SPH pass is timed beside the working tree's")
    ap.add_argument("--rounds", type=int, default=4, help="timed chunks per variant")
    ap.add_argument("--chunk", type=int, default=25, help="steps per chunk")
    ap.add_argument("--warm", type=int, default=0, help="untimed steps after the first chunk (rounded up to whole chunks)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--_one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_src", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._one:
        print(json.dumps(run_case(a._one, a._src, a.rounds, a.chunk, a.warm)))
        return
    cases = a.cases.split(",")
    for c in cases:
        if c not in CASES:
            raise SystemExit(f"bench_fluid.py: error: unknown case {c!r}; allowed: {', '.join(CASES)}")
    report = {"benchmark": "fluid", **machine(), "baseline": a.baseline, "load_avg_start": os.getloadavg()[0],
              "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "results": []}
    with tempfile.TemporaryDirectory() as tree:
        src = None
        if a.baseline:
            arch = subprocess.run(["git", "archive", a.baseline, "src/jaxsph"], cwd=ROOT, capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", tree], input=arch.stdout, check=True)
            src = os.path.join(tree, "src")
        for case in cases:
            cmd = [sys.executable, __file__, "--_one", case, "--rounds", str(a.rounds), "--chunk", str(a.chunk), "--warm", str(a.warm)]
            cmd += ["--_src", src] if src else []
            out = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
            if out.returncode:
                raise SystemExit(f"bench_fluid.py: case {case} failed: {out.stderr.strip().splitlines()[-1:]}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            report["results"].append(r)
            print(json.dumps(r), file=sys.stderr)
    report["load_avg_end"] = os.getloadavg()[0]
    emit(report, a.out)


if __name__ == "__main__":
    main()
