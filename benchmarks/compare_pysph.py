"""jaxsph's 3D fluid box beside PySPH's WCSPH, one after the other on the same cores (JSON on stdout).

Run through ``benchmarks/compare_pysph.sh``, which installs PySPH into its own virtual environment
and passes its interpreter here as ``--pysph-python``; this script runs with jaxsph's interpreter.
PySPH is not a dependency of jaxsph.

Cases, each in its own subprocess, in this order:
  * ``pysph_box``: the scene of ``bench_fluid.py``'s ``box3d`` (3D periodic box, 34^3 = 39,304
    particles, cubic spline h = 1.2 dx, rho0 = 1 kg/m^3, c0 = 10 m/s, nu = 0.01 m^2/s, the same
    stirred velocities and the same fixed dt [s], built by jaxsph and handed over in a .npz file),
    stepped by PySPH's ``WCSPHScheme`` (Tait EOS with gamma = 7, continuity, momentum equation
    with artificial viscosity off (alpha = beta = 0), laminar viscosity, XSPH) with its default
    ``PECIntegrator``: one force evaluation per step, as jaxsph's kick-drift-kick step; periodic
    through PySPH's ``DomainManager``, which copies ghost particles one support deep into the
    array at each stage (``n_ghost``; not counted as particles);
  * ``pysph_dam_break_3d``: PySPH's own example ``pysph.examples.dam_break_3d`` at ``--dx``
    (0.03 m: 46,656 particles, 23,760 of them fluid), unchanged (Wendland quintic, hdx = 1.3,
    ``EPECIntegrator``: two force evaluations per step, adaptive dt), for a fixed number of steps;
  * ``jaxsph_box``: ``bench_fluid.py --cases box3d`` (its ``current`` variant: the working tree's
    pass, float32, Verlet-skin list, rebuilds included), run as it is.

All of it runs on the cores this process may use (``cores``; ``taskset -c 0 compare_pysph.sh
--threads 1`` compares one core, which a loaded machine disturbs less than threads waiting for
each other). The three cases run in turn ``--repeats`` times (rounds), so that the ratios compare
runs a minute apart on a machine whose load changes. PySPH runs with OpenMP on ``--threads``
threads (default: as many as ``cores``) in its default precision (float64 on the CPU: the
generated Cython code uses C doubles); jaxsph in float32. PySPH's setup, code generation and
compilation are not timed: the wall clock of each step is taken by a post-step callback, the first
``--warmup`` steps are left out, and ``step_s`` is the median step (mean and minimum beside it);
jaxsph's compile time is bench_fluid.py's ``compile_s``, reported apart.

Reported per round and case: ``particle_steps_per_s`` (all particles) and
``fluid_particle_steps_per_s`` (fluid only: the dam break's 22,896 wall and obstacle particles left
out), ``step_s`` [s], ``setup_s`` [s] (PySPH: particle creation, code generation and compilation,
the latter cached by PySPH after its first run; jaxsph: ``compile_s``); per round
``ratio_vs_pysph_box`` and ``ratio_vs_pysph_dam_break_3d``: jaxsph's particle-steps/s over PySPH's
(``_fluid``: fluid particles only) and ``uptime``. At the top: the medians over the rounds of each
case's rates and of the per-round ratios; ``compute_bound``: the float32 peak [FLOP/s] (the best
one-thread SGEMM rate of numpy's BLAS times the number of ``cores``), the FLOPs of one
particle-step of the box estimated from the pass (``FLOPS_PER_PAIR`` per neighbour inside the support, times the
lattice's neighbour count), the rate that peak would allow, the fraction of it jaxsph's rate
reaches, and the same fraction counting the FLOPs of every slot of jaxsph's neighbour list
(padding included); ``uptime_start`` and ``uptime_end``. The machine may be shared: compare the
numbers of one report only. ``jaxsph_revision`` and ``jaxsph_uncommitted`` (``git status`` of the
package and of bench_fluid.py) say which jaxsph was timed.

    benchmarks/compare_pysph.sh [--repeats 3] [--steps 30] [--warmup 5] [--dx 0.03] [--threads N] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BOX = dict(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)  # bench_fluid.py's box3d scene

# Floating-point operations of the pass per (ordered) neighbour pair inside the support, 3D, with a
# division or square root counted as one: the work any implementation must do, without list padding.
FLOPS_PER_PAIR = {
    "displacement and r^2": 8,  # 3 sub, 3 mul, 2 add
    "cubic-spline gradient (dW/dr)/r": 10,  # sqrt, q = r/h, the branch's polynomial, / r, the normalisation
    "continuity": 11,  # v_ij (3 sub), v_ij . r_ij (3 mul, 2 add), * V_j gs (2 mul), accumulate (1)
    "Tait pressure term": 3,  # (p_i/rho_i^2 + p_j/rho_j^2) m_j gs
    "Morris viscosity factor": 5,  # m_j/rho_j 2 mu/rho_i gs r^2/(r^2 + eta^2)
    "acceleration, 3 components": 12,  # per component: visc v_ij, pterm r_ij, sub, accumulate
}


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _git(*args) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()


def _lattice_neighbours(radius: float) -> int:
    """Points of the unit cubic lattice at a distance 0 < d < radius (in lattice spacings) from one."""
    import numpy as np

    k = int(radius) + 1
    g = np.arange(-k, k + 1)
    d2 = (g[:, None, None] ** 2 + g[None, :, None] ** 2 + g[None, None, :] ** 2).ravel()
    return int(((d2 > 0) & (d2 < radius**2)).sum())


def _sgemm_peak() -> float:
    """Best float32 matrix-product rate of numpy's BLAS on one thread [FLOP/s] (2 n^3 FLOPs for n x n,
    n = 1024), a measured stand-in for one core's fused-multiply-add peak: the best of 30 products of
    ~25 ms each, so that on a loaded machine some of them find the core free (threads that wait for
    each other make a multi-threaded product on a loaded machine slower than one thread)."""
    code = ("import time, numpy as np\n"
            "a = np.random.default_rng(0).random((1024, 1024), dtype=np.float32); b = a.T.copy(); a @ b\n"
            "best = min((lambda t: (a @ b, time.perf_counter() - t)[1])(time.perf_counter()) for _ in range(30))\n"
            "print(2 * 1024**3 / best)\n")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return float(out.stdout.strip())


def _write_box_scene(path: str) -> dict:
    """bench_fluid.py's box3d scene, built by jaxsph, saved for PySPH; its parameters (SI units)."""
    import numpy as np

    from jaxsph import scenes
    from jaxsph.sph.timestep import time_step_limits

    sc = scenes.periodic_box(**BOX)
    p = sc.state.particles
    prm = {k: float(getattr(sc.params, k)) for k in ("rho0", "c0", "nu", "h", "gamma")}
    prm.update(dx=float(sc.static.dx), box=[float(b) for b in sc.static.box],
               dt=float(time_step_limits(sc.state, sc.params, sc.static)["dt"]), n_particles=int(sc.static.n))
    np.savez(path, r=np.asarray(p.r, np.float64), v=np.asarray(p.v, np.float64), rho=np.asarray(p.rho, np.float64),
             m=np.asarray(p.mass, np.float64), **{k: np.asarray(v) for k, v in prm.items()})
    return prm


# ---------------------------------------------------------------- PySPH side (PySPH's interpreter)

def _timed(app_cls, argv, steps: int, warmup: int) -> dict:
    """Run a PySPH Application for warmup + steps steps; wall clock per step from a post-step callback."""
    stamps = []

    class Timed(app_cls):
        def post_step(self, solver):
            stamps.append(time.perf_counter())

    import pysph
    from compyle.config import get_config

    with tempfile.TemporaryDirectory() as out_dir:
        t0 = time.perf_counter()
        app = Timed()
        app.setup(argv + ["--disable-output", "--max-steps", str(warmup + steps), "-d", out_dir, "-q"])
        t_setup = time.perf_counter() - t0
        app.solve()
    if len(stamps) != warmup + steps:
        raise SystemExit(f"compare_pysph.py: PySPH ran {len(stamps)} steps, {warmup + steps} asked")
    walls = [b - a for a, b in zip(stamps[warmup - 1:], stamps[warmup:])]
    step_s = sorted(walls)[len(walls) // 2]  # the median step, as bench_fluid.py takes the median chunk
    # real particles only: a periodic domain adds ghost copies to the arrays (counted apart)
    n = sum(pa.num_real_particles for pa in app.particles)
    n_fluid = sum(pa.num_real_particles for pa in app.particles if pa.name == "fluid")
    n_ghost = sum(pa.get_number_of_particles() for pa in app.particles) - n
    # the first step's wall time holds whatever PySPH does once after setup (first neighbour search)
    first_step_s = stamps[0] - (t0 + t_setup)
    return {"pysph_version": pysph.__version__, "n_particles": n, "n_fluid": n_fluid, "n_ghost": n_ghost, "steps_timed": steps, "warmup_steps": warmup,
            "step_s": step_s, "particle_steps_per_s": n / step_s, "fluid_particle_steps_per_s": n_fluid / step_s,
            "setup_s": t_setup, "first_step_s": first_step_s, "openmp": bool(get_config().use_openmp),
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "precision": "float64",
            "step_wall_s_mean": sum(walls) / steps, "step_wall_s_min": min(walls)}


def _pysph_box(scene: str, steps: int, warmup: int) -> dict:
    import numpy as np
    from pysph.base.kernels import CubicSpline
    from pysph.base.nnps import DomainManager
    from pysph.base.utils import get_particle_array_wcsph
    from pysph.solver.application import Application
    from pysph.sph.scheme import WCSPHScheme

    d = {k: v for k, v in np.load(scene).items()}
    box, h = d["box"], float(d["h"])

    class Box(Application):
        def create_domain(self):
            # ghost copies one support deep (PySPH's default, 2, is for summation density; the
            # continuity equation needs the support only)
            return DomainManager(xmin=0.0, xmax=box[0], ymin=0.0, ymax=box[1], zmin=0.0, zmax=box[2],
                                 periodic_in_x=True, periodic_in_y=True, periodic_in_z=True, n_layers=1.0)

        def create_scheme(self):
            return WCSPHScheme(["fluid"], [], dim=3, rho0=float(d["rho0"]), c0=float(d["c0"]), h0=h,
                               hdx=h / float(d["dx"]), gamma=float(d["gamma"]), alpha=0.0, beta=0.0,
                               nu=float(d["nu"]))

        def configure_scheme(self):
            self.scheme.configure_solver(kernel=CubicSpline(dim=3), dt=float(d["dt"]), tf=1e30,
                                         adaptive_timestep=False)

        def create_particles(self):
            r, v = d["r"], d["v"]
            pa = get_particle_array_wcsph(name="fluid", x=r[:, 0], y=r[:, 1], z=r[:, 2], u=v[:, 0], v=v[:, 1],
                                          w=v[:, 2], rho=d["rho"], m=d["m"], h=np.full(len(r), h))
            self.scheme.setup_properties([pa])
            return [pa]

    out = _timed(Box, ["--openmp"], steps, warmup)
    return {"case": "pysph_box", "scheme": "WCSPHScheme, PECIntegrator, CubicSpline", "dt": float(d["dt"]),
            "force_evaluations_per_step": 1, **out}


def _pysph_dam_break(dx: float, steps: int, warmup: int) -> dict:
    from pysph.examples.dam_break_3d import DamBreak3D

    out = _timed(DamBreak3D, ["--dx", str(dx), "--openmp"], steps, warmup)
    return {"case": "pysph_dam_break_3d", "scheme": "pysph.examples.dam_break_3d as shipped (WendlandQuintic, "
            "EPECIntegrator, adaptive dt)", "dx": dx, "force_evaluations_per_step": 2, **out}


# ---------------------------------------------------------------- orchestration (jaxsph's interpreter)

def _run(cmd, env=None, last_line=True) -> dict:
    """The JSON a subprocess prints: its last stdout line (last_line), or all of its stdout."""
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode:
        tail = "\n".join(out.stderr.strip().splitlines()[-15:])
        raise SystemExit(f"compare_pysph.py: {' '.join(cmd[:4])} ... failed (exit {out.returncode}):\n{tail}")
    return json.loads(out.stdout.strip().splitlines()[-1] if last_line else out.stdout)


def _median(x: list) -> float:
    x = sorted(x)
    return 0.5 * (x[(len(x) - 1) // 2] + x[len(x) // 2])


def _jaxsph_box(bench: dict, n_scene: int) -> dict:
    """The current variant of a ``bench_fluid.py --cases box3d`` report, in this report's fields."""
    cur = bench["results"][0]["results"][-1]
    if cur["n_particles"] != n_scene:
        raise SystemExit(f"compare_pysph.py: bench_fluid.py's box3d has {cur['n_particles']} particles, "
                         f"the scene given to PySPH {n_scene}: update BOX")
    return {"case": "jaxsph_box", "n_particles": cur["n_particles"], "n_fluid": cur["n_particles"],
            "step_s": cur["step_s"], "particle_steps_per_s": cur["particle_steps_per_s"],
            "fluid_particle_steps_per_s": cur["particle_steps_per_s"], "setup_s": cur["compile_s"],
            "steps_timed": cur["steps_timed"], "rebuilds_per_step": cur["rebuilds_per_step"],
            "capacity_per_particle": cur["capacity_per_particle"], "force_evaluations_per_step": 1,
            "precision": bench["results"][0]["dtype"], "device": bench["results"][0]["device"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pysph-python", help="interpreter of the virtual environment PySPH is installed in")
    ap.add_argument("--steps", type=int, default=30, help="PySPH steps timed per case")
    ap.add_argument("--warmup", type=int, default=5, help="PySPH steps run before the timed ones")
    ap.add_argument("--dx", type=float, default=0.03, help="particle spacing of PySPH's dam_break_3d [m]")
    ap.add_argument("--repeats", type=int, default=3, help="times the three cases are run in turn; the rates "
                    "and the ratios (each from one round) reported are the medians")
    ap.add_argument("--rounds", type=int, default=4, help="bench_fluid.py: timed chunks")
    ap.add_argument("--chunk", type=int, default=25, help="bench_fluid.py: steps per chunk")
    ap.add_argument("--threads", type=int, default=len(os.sched_getaffinity(0)), help="OpenMP threads of PySPH "
                    "(default: the cores this process may run on; jaxsph's XLA uses those cores)")
    ap.add_argument("--out", default=None, help="also write the JSON report to this file")
    ap.add_argument("--_case", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_scene", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._case == "pysph_box":
        print(json.dumps(_pysph_box(a._scene, a.steps, a.warmup)))
        return
    if a._case == "pysph_dam_break_3d":
        print(json.dumps(_pysph_dam_break(a.dx, a.steps, a.warmup)))
        return
    if not a.pysph_python:
        raise SystemExit("compare_pysph.py: error: --pysph-python is required (run benchmarks/compare_pysph.sh)")
    if min(a.warmup, a.steps, a.repeats) < 1:
        raise SystemExit("compare_pysph.py: error: --steps, --warmup and --repeats must be at least 1")
    sys.path.insert(0, HERE)
    from _report import emit, machine

    report = {"benchmark": "pysph_compare", **machine(), "cores": sorted(os.sched_getaffinity(0)), "threads": a.threads,
              "uptime_start": _uptime(),
              "jaxsph_revision": _git("rev-parse", "HEAD"),
              "jaxsph_uncommitted": _git("status", "--porcelain", "--", "src/jaxsph", "benchmarks/bench_fluid.py"),
              "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}
    penv = dict(os.environ, OMP_NUM_THREADS=str(a.threads))
    common = ["--steps", str(a.steps), "--warmup", str(a.warmup)]
    bench_cmd = [sys.executable, os.path.join(HERE, "bench_fluid.py"), "--cases", "box3d", "--rounds", str(a.rounds),
                 "--chunk", str(a.chunk)]
    report["rounds"] = []
    with tempfile.TemporaryDirectory() as tmp:
        scene = os.path.join(tmp, "box.npz")
        report["box_scene"] = {**BOX, **_write_box_scene(scene)}
        for _ in range(a.repeats):
            cases = [_run([a.pysph_python, __file__, "--_case", "pysph_box", "--_scene", scene] + common, penv),
                     _run([a.pysph_python, __file__, "--_case", "pysph_dam_break_3d", "--dx", str(a.dx)] + common, penv),
                     _jaxsph_box(_run(bench_cmd, last_line=False), report["box_scene"]["n_particles"])]
            rnd = {"uptime": _uptime(), "cases": cases}
            jx = cases[-1]
            for c in cases[:2]:
                rnd[f"ratio_vs_{c['case']}"] = jx["particle_steps_per_s"] / c["particle_steps_per_s"]
                rnd[f"ratio_vs_{c['case']}_fluid"] = jx["fluid_particle_steps_per_s"] / c["fluid_particle_steps_per_s"]
            print(json.dumps(rnd), file=sys.stderr)
            report["rounds"].append(rnd)
    rounds = report["rounds"]
    for k, name in enumerate(c["case"] for c in rounds[0]["cases"]):
        report[f"{name}_particle_steps_per_s"] = _median([r["cases"][k]["particle_steps_per_s"] for r in rounds])
        report[f"{name}_fluid_particle_steps_per_s"] = _median([r["cases"][k]["fluid_particle_steps_per_s"]
                                                                for r in rounds])
    for key in [k for k in rounds[0] if k.startswith("ratio_")]:
        report[key] = _median([r[key] for r in rounds])
    radius = 2.0 * BOX["h_factor"]  # cubic-spline support 2 h, in particle spacings
    nb = _lattice_neighbours(radius)
    per_pair = sum(FLOPS_PER_PAIR.values())
    rate = report["jaxsph_box_particle_steps_per_s"]
    width = rounds[0]["cases"][-1]["capacity_per_particle"]
    core_peak = _sgemm_peak()
    peak = core_peak * len(report["cores"])
    report["compute_bound"] = {"flops_per_pair": FLOPS_PER_PAIR, "neighbours_in_support": nb,
                               "flops_per_particle_step": per_pair * nb, "peak_flops_per_s_sgemm_one_core": core_peak,
                               "peak_flops_per_s": peak,
                               "bound_particle_steps_per_s": peak / (per_pair * nb),
                               "jaxsph_fraction_of_bound": rate * per_pair * nb / peak,
                               "list_slots_per_particle": width,
                               "jaxsph_fraction_counting_every_list_slot": rate * per_pair * width / peak}
    report["uptime_end"] = _uptime()
    emit(report, a.out)


if __name__ == "__main__":
    main()
