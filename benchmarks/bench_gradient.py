"""Reverse-mode gradient through the full model: time and peak memory against the forward run.

Scene: the 220-roller scene (``scenes.roller_cases.roller_ensemble``: 40,768 particles, fluid and
colloids coupled, float32) at its field drive, ``--steps`` coupled steps (default 100) of
``rigid.make_coupled_rollout``. The loss is the mean roller displacement along x after the
steps; its gradient is taken w.r.t. the field amplitude ``ext.b0`` and the viscosity
``params.nu`` (the parameters a full-model calibration fits).

Variants, each in its own fresh process so that its peak RSS is its own:
  * ``forward``: the rollout alone (no reverse mode), the reference time;
  * ``grad_remat1``: value and gradient, every step checkpointed (``remat=True``: one carry a step);
  * ``grad_rematK``: value and gradient, two-level checkpoints (``remat=K``, K = ``--segment``).

Reported per variant: compile_s (``jit(...).lower().compile()``, done ahead; xla_temp_mb is
XLA's own count of the compiled program's scratch memory), run_s (median of ``--repeats``
calls), peak_rss_mb (the peak resident memory while the calls run: the peak is reset after the
scene, its list and the compilation, which peak higher themselves: setup_peak_rss_mb;
peak_rss_process_mb is ru_maxrss, which the reset lowers too on Linux), setup_rss_mb (resident
memory before the calls), the loss and gradient values; per run:
time_ratio = run_s / forward run_s, and whether the gradients of the variants agree. The variants
run one after the other, so compare ratios measured in one report.

    python benchmarks/bench_gradient.py [--steps 100] [--segment 10] [--repeats 2] [--out JSON]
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


def _status_mb(field: str) -> float:
    """A /proc/self/status memory field (VmRSS: now, VmHWM: peak since start or last reset) in MiB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def _reset_peak_rss() -> bool:
    """Reset VmHWM to the current RSS (Linux: 5 written to clear_refs), so that the peak measured
    next is the computation's, not the list allocation's (jax-md's allocate peaks high)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def run_variant(variant: str, steps: int, segment: int, repeats: int) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxsph.colloids import rigid
    from jaxsph.scenes import roller_cases
    from jaxsph.sph import neighbors
    from jaxsph.sph.timestep import colloid_time_step_limits

    sc = roller_cases.roller_ensemble()
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    dt = colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])["dt"]
    nfn = neighbors.make_neighbor_fn(sc.static, neighbors.default_settings(sc.static))
    # room for the list to fill as the rollers start turning: a rollout cannot reallocate
    nbrs = neighbors.allocate(nfn, sc.state.sim.particles.r, extra_capacity=24)
    remat = {"forward": False, "grad_remat1": True}.get(variant, segment)
    roll = rigid.make_coupled_rollout(sc.static, sc.bodies, steps, remat=remat)
    x0 = sc.state.colloids.R[:, 0]

    def loss(b0, nu):
        cs, _, overflow = roll(sc.state, nbrs, sc.params._replace(nu=nu), sc.ext._replace(b0=b0), dt)
        return jnp.mean(cs.colloids.R[:, 0] - x0), overflow

    if variant == "forward":
        fn = jax.jit(loss)
    else:
        fn = jax.jit(jax.value_and_grad(loss, argnums=(0, 1), has_aux=True))
    args = (sc.ext.b0, sc.params.nu)
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    xla_temp_mb = None if mem is None else mem.temp_size_in_bytes / 2**20
    setup_peak = _status_mb("VmHWM")
    setup_rss = _status_mb("VmRSS")
    reset = _reset_peak_rss()
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        walls.append(time.perf_counter() - t0)
    run_s = float(np.median(walls))
    if variant == "forward":
        value, overflow = out
        grads = None
    else:
        (value, overflow), g = out
        grads = [float(x) for x in g]
    return {"variant": variant, "remat": remat, "n_particles": int(sc.static.n), "steps": steps, "dt": float(dt),
            "list_width": int(nbrs.idx.shape[1]), "overflow": bool(overflow), "compile_s": compile_s,
            "run_s": run_s, "step_s": run_s / steps, "calls_s": walls, "setup_rss_mb": setup_rss,
            "setup_peak_rss_mb": setup_peak, "xla_temp_mb": xla_temp_mb,
            "peak_rss_mb": _status_mb("VmHWM") if reset else None,
            "peak_rss_process_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "loss": float(value), "grad_b0_nu": grads, "device": str(jax.devices()[0])}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--segment", type=int, default=10, help="K of the two-level variant (remat=K)")
    ap.add_argument("--repeats", type=int, default=2, help="timed calls of the compiled program")
    ap.add_argument("--variants", default="forward,grad_remat1,grad_rematK")
    ap.add_argument("--out", default=None)
    ap.add_argument("--_one", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._one:
        print(json.dumps(run_variant(a._one, a.steps, a.segment, a.repeats)))
        return
    report = {"benchmark": "gradient", **machine(), "load_avg_start": os.getloadavg()[0],
              "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "results": []}
    for v in a.variants.split(","):
        cmd = [sys.executable, __file__, "--_one", v, "--steps", str(a.steps), "--segment", str(a.segment),
               "--repeats", str(a.repeats)]
        out = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
        if out.returncode:
            tail = out.stderr.strip().splitlines()[-1:]
            report["results"].append({"variant": v, "failed": tail})
            print(f"bench_gradient.py: variant {v} failed: {tail}", file=sys.stderr)
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        report["results"].append(r)
        print(json.dumps(r), file=sys.stderr)
    ok = [r for r in report["results"] if "run_s" in r]
    fwd = next((r for r in ok if r["variant"] == "forward"), None)
    if fwd:
        for r in ok:
            r["time_ratio"] = r["run_s"] / fwd["run_s"]
    grads = [r["grad_b0_nu"] for r in ok if r.get("grad_b0_nu")]
    if len(grads) > 1:
        import numpy as np

        g = np.asarray(grads)
        report["grad_relative_spread"] = float(np.max(np.abs(g - g[0])) / max(np.max(np.abs(g[0])), 1e-30))
    report["load_avg_end"] = os.getloadavg()[0]
    emit(report, a.out)


if __name__ == "__main__":
    main()
