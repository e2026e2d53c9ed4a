"""Reduced-model benchmark; prints one JSON object (and writes it with ``--json PATH``).

    python benchmarks/bench_reduced.py [--n 220] [--steps 400] [--ensemble 16]
        [--total-steps 10000] [--ensemble-mode map] [--chunk 25] [--grid 4x4]
        [--sweep-n 64] [--sweep-steps 400] [--only rollout,gradient,gradient2,sweep,sweep2] [--json PATH]

Each part runs in its own child process (so ``peak_rss_mb`` is that part's own peak
resident memory, and the two-device sweep can set XLA_FLAGS before jax starts).
Compile time is always reported apart from run time.

* ``rollout``: steps/s of ``simulate`` for N rollers at 40 Hz, 50 Oe (40 steps per
  period, n_sub = 10; dipole field re-applied at every sub-step).
* ``gradient``: one calibration-style gradient, d loss/d (alpha_s, alpha_t, alpha_r) with
  loss = mean over an ensemble of W windows (independent initial states) of the
  mean squared velocity over the last quarter of each window, ``jax.checkpoint`` per chunk
  of ``--chunk`` steps and per step (``checkpoint_steps``, keeping each step's Cholesky
  factor; ``--no-step-remat``: per chunk only, as jaxsph.calibration runs); the windows run one after the
  other (``lax.map``; ``--ensemble-mode vmap`` batches them, which on CPU was ~3x slower
  per window at N = 220). "Through 10^4 steps" is read two ways: ``total``: W windows x
  (10^4 / W) steps = 10^4 steps in all (measured with the default ``--total-steps``); ``each``:
  W windows x 10^4 steps each, extrapolated from the measured run linearly in the step
  count (not measured); with a smaller ``--total-steps`` the 10^4 figure is extrapolated too. Also the
  gradient's finiteness (chaotic windows overflow, see docs/model_reduced.md).
* ``gradient2``: the same gradient with ``--xla_force_host_platform_device_count=2`` and the
  windows split over the two host devices (``jax.shard_map`` over the window axis, ``lax.map``
  inside: nothing is batched there, so each Cholesky is one plain LAPACK call). Measured 2026-12-20: 69.0 s against 90.5 s on one device (1.31x; forward 11.9 s
  against 20.3 s, 1.7x), peak memory 1.76 GB against 0.67 GB.
* ``sweep`` / ``sweep2``: per grid point, the vmapped batch (``sweep.batch_runner``, the
  code ``jaxsph sweep`` runs) against a Python loop over the same points calling the jitted
  per-point function (same function, same compile-once); ``sweep2`` repeats it with
  ``--xla_force_host_platform_device_count=2`` and the batch sharded over both devices
  (``sweep.run_sweep``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import time

PARTS = ("rollout", "gradient", "gradient2", "sweep", "sweep2")


def _time(fn, *a):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*a))
    return time.perf_counter() - t0, out


def _peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_rollout(n, steps):
    import jax

    from jaxsph import reduced as R

    s0, p, st = R.rollers_scene(n=n, n_periods=1, steps_per_period=40, n_sub=10)
    out = dict(n=n, steps=steps, n_sub=st.n_sub, f_hz=40.0, h0_oe=50.0, steps_per_period=40,
               n_sub_required=R.required_n_sub(p, st, 40.0, p.b0))
    st_v = dataclasses.replace(st, n_steps=steps, record_every=40)
    f = jax.jit(R.simulate, static_argnums=2)
    t_first, _ = _time(f, s0, p, st_v)
    t_run, _ = _time(f, s0, p, st_v)
    out["field_every_substep"] = dict(compile_s=t_first - t_run, run_s=t_run, steps_per_s=steps / t_run)
    return out


def _grad_once(n, ensemble, steps_per_window, chunk, checkpoint_steps=True, mode="map", sharded=False):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxsph import reduced as R

    s0, p, st = R.rollers_scene(n=n, n_periods=1, steps_per_period=40, n_sub=10)
    chunk = min(chunk, steps_per_window)
    if steps_per_window % chunk:
        raise SystemExit(f"--chunk {chunk} must divide the steps per window {steps_per_window}")
    st = dataclasses.replace(st, n_steps=steps_per_window, record_every=chunk, checkpoint=True,
                             checkpoint_steps=checkpoint_steps)
    states = [R.rollers_scene(n=n, seed=k, n_periods=1)[0] for k in range(ensemble)]
    s_batch = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *states)
    n_last = max(1, st.n_records // 4)
    fitted = ("alpha_s", "alpha_t", "alpha_r")
    theta0 = {k: getattr(p, k) for k in fitted}

    def windows(theta, s_b):
        params = p._replace(**theta)

        def one(s):
            _, v = R.simulate_window_average(s, params, st, n_last)
            return jnp.mean(jnp.sum(v * v, axis=-1))
        return jax.vmap(one)(s_b) if mode == "vmap" else jax.lax.map(one, s_b)

    nd = len(jax.devices()) if sharded else 1
    if ensemble % nd:
        raise SystemExit(f"--ensemble {ensemble} must be a multiple of the {nd} devices")
    if nd > 1:  # each device runs its ensemble / nd windows (shard_map over the window axis)
        from jax.sharding import Mesh, PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()), ("w",))
        windows = jax.shard_map(windows, mesh=mesh, in_specs=(P(), P("w")), out_specs=P("w"))

    def loss(theta):
        return jnp.mean(windows(theta, s_batch)) * 1e6  # [mm^2/s^2]

    t0 = time.perf_counter()
    g = jax.jit(jax.grad(loss)).lower(theta0).compile()  # compiled once, timed apart
    t_compile = time.perf_counter() - t0
    t_run, grads = _time(g, theta0)
    fwd = jax.jit(loss).lower(theta0).compile()
    t_fwd, _ = _time(fwd, theta0)
    return dict(n=n, ensemble=ensemble, ensemble_mode=mode, sharded_over=nd, steps_per_window=steps_per_window,
                steps_total=ensemble * steps_per_window, checkpoint_chunk=chunk,
                checkpoint_steps=checkpoint_steps, compile_s=t_compile, grad_s=t_run,
                forward_s=t_fwd, grad_over_forward=t_run / t_fwd,
                grad_finite=bool(all(np.isfinite(np.asarray(x)).all() for x in grads.values())),
                grad={k: float(v) for k, v in grads.items()})


def bench_gradient(n, ensemble, total_steps, chunk, mode, step_remat=True, target_each=10000, sharded=False):
    per = max(1, total_steps // ensemble)
    total = _grad_once(n, ensemble, per, chunk, checkpoint_steps=step_remat, mode=mode, sharded=sharded)
    # "each window 10^4 steps": the same computation with target_each / per times the steps
    # per window; the cost is linear in the step count, so extrapolate (not measured)
    each = dict(steps_per_window=target_each, extrapolated_from="measured",
                extrapolated_grad_s=total["grad_s"] * target_each / per)
    out = dict(measured=total, each=each)
    if ensemble * per < 10000:  # a shorter run than 10^4 steps in all: say so, extrapolate
        out["total_1e4"] = dict(extrapolated_from="measured",
                                extrapolated_grad_s=total["grad_s"] * 10000 / (ensemble * per))
    return out


def bench_sweep(n, steps, nf, nh, sharded):
    import jax
    import numpy as np

    from jaxsph import reduced as R
    from jaxsph import sweep as S

    cfg = S.SweepConfig(n=n, steps_per_period=40, n_sub=10, n_periods=steps // 40,
                        window_periods=max(1, steps // 80),
                        f=tuple(np.linspace(10, 60, nf)), H0=tuple(np.linspace(10, 75, nh)))
    s0, base, st = S.build_model(cfg)
    n_window = cfg.window_periods
    g = nf * nh
    pg = S.grid_params(base, cfg.f, cfg.H0)

    def one(p):  # the per-point function both variants run
        _, traj = R.simulate(s0, p, st)
        return S.point_metrics(traj, p, st, n_window)

    single = jax.jit(one)
    p0 = jax.tree_util.tree_map(lambda x: x[0], pg)
    t_c, _ = _time(single, p0)
    t_c2, _ = _time(single, p0)
    t0 = time.perf_counter()
    loop_res = []
    for k in range(g):
        loop_res.append(jax.block_until_ready(single(jax.tree_util.tree_map(lambda x: x[k], pg))))
    t_loop = time.perf_counter() - t0
    S.clear_runner_cache()
    before = S.trace_count()
    run = lambda: S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=n_window)
    t_first, _ = _time(run)
    t_vmap, res = _time(run)
    phi_loop = np.array([float(r["phi_R"]) for r in loop_res]).reshape(nf, nh)
    return dict(n=n, steps=steps, n_sub=st.n_sub, grid=[nf, nh], devices=len(jax.local_devices()),
                sharded_over=len(jax.local_devices()) if sharded else 1,
                traces=S.trace_count() - before,
                vmap_compile_s=t_first - t_vmap, vmap_s=t_vmap, vmap_s_per_point=t_vmap / g,
                loop_compile_s=t_c - t_c2, loop_s=t_loop, loop_s_per_point=t_loop / g,
                speedup_loop_over_vmap=t_loop / t_vmap,
                max_abs_phi_R_diff_vmap_vs_loop=float(np.max(np.abs(res["phi_R"] - phi_loop))))


def _child(part, a):
    import jax
    import jax.numpy as jnp

    nf, nh = (int(x) for x in a.grid.split("x"))
    if part == "rollout":
        out = bench_rollout(a.n, a.steps)
    elif part in ("gradient", "gradient2"):
        out = bench_gradient(a.n, a.ensemble, a.total_steps, a.chunk, a.ensemble_mode, not a.no_step_remat,
                             sharded=(part == "gradient2"))
    else:
        out = bench_sweep(a.sweep_n, a.sweep_steps, nf, nh, sharded=(part == "sweep2"))
    out["peak_rss_mb"] = _peak_rss_mb()
    out["jax_devices"] = len(jax.devices())
    out["dtype"] = str(jnp.zeros(()).dtype)
    print("RESULT " + json.dumps(out), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=220)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--ensemble", type=int, default=16)
    ap.add_argument("--total-steps", type=int, default=10000)
    ap.add_argument("--ensemble-mode", choices=("map", "vmap"), default="map",
                    help="windows of the gradient ensemble: lax.map (sequential) or vmap")
    ap.add_argument("--chunk", type=int, default=25)
    ap.add_argument("--no-step-remat", action="store_true",
                    help="gradient: checkpoint per chunk only, not also per step (more memory)")
    ap.add_argument("--grid", default="4x4")
    ap.add_argument("--sweep-n", type=int, default=64)
    ap.add_argument("--sweep-steps", type=int, default=400)
    ap.add_argument("--only", default=",".join(PARTS), help="comma list of parts: " + ",".join(PARTS))
    ap.add_argument("--json", default=None, help="also write the JSON here")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.child, a)
    import jax

    res = dict(jax=jax.__version__, machine=platform.processor() or platform.machine(),
               cpu_count=os.cpu_count(), load_avg_start=os.getloadavg()[0],
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    for part in filter(None, a.only.split(",")):
        if part not in PARTS:
            raise SystemExit(f"--only: unknown part {part!r}; allowed: {', '.join(PARTS)}")
        env = dict(os.environ)
        if part in ("sweep2", "gradient2"):
            env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
        argv = [sys.executable, __file__, "--child", part] + [x for x in sys.argv[1:] if x != "--child"]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, env=env, capture_output=True, text=True)
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if proc.returncode or not line:
            res[part] = dict(error=(proc.stderr.strip().splitlines() or ["no output"])[-1])
        else:
            res[part] = json.loads(line[-1][7:])
        res[part]["wall_s"] = time.perf_counter() - t0
    res["load_avg_end"] = os.getloadavg()[0]
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
