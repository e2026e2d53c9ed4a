"""Sharded CPU sweeps: batched vs unbatched (sequential) LAPACK Cholesky.

    python benchmarks/sweep_devices.py [--n 64] [--steps 400] [--grid 4x4] [--reps 3]
        [--hang-runs 5] [--hang-timeout 150] [--batched-hang-runs 2] [--json PATH]

The package picks the Cholesky from the backend and device count
(``jaxsph.reduced.solve.unbatched_cholesky``: unbatched on a CPU backend with several
devices). To measure the alternative, each child process here may override that choice
before anything is traced (``--cholesky batched|sequential``, a benchmark-only switch);
the device count is set with XLA_FLAGS=--xla_force_host_platform_device_count before jax starts.

* ``hang``: ``--hang-runs`` runs of a small sharded sweep (2 host devices, N = 32, 4 x 2 grid,
  120 steps, rollers as ``jaxsph sweep`` builds them) with the unbatched Cholesky, each killed
  after ``--hang-timeout`` s; then ``--batched-hang-runs`` runs of the same sweep with the
  batched Cholesky (the configuration that hung), to show the check can fail.
* ``speed``: the 4 x 4 sweep at N = 64, 400 steps (as bench_reduced.py's sweep section:
  ``sweep.run_sweep``, 40 steps per period, n_sub as build_model sets it) for 1 device batched /
  1 device sequential / 2 devices sequential. Per case: the first call (compile + run) and
  ``--reps`` timed calls (min and median), per grid point, and the largest |difference| of
  |phi_R| and of the speed from the 1-device batched case.
The load average (os.getloadavg) is recorded before and after every case.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _report  # noqa: E402  (no jax import: the device count is set per child process)

CASES = (("1dev_batched", 1, "batched"), ("1dev_sequential", 1, "sequential"),
         ("2dev_sequential", 2, "sequential"))


def _child(a):
    import jax
    import numpy as np

    from jaxsph import sweep as S
    from jaxsph.reduced import solve as RS

    RS.unbatched_cholesky = (lambda: a.cholesky == "sequential")  # before anything is traced

    nf, nh = (int(x) for x in a.grid.split("x"))
    cfg = S.SweepConfig(n=a.n, steps_per_period=40, n_sub=10, n_periods=a.steps // 40,
                        window_periods=max(1, a.steps // 80),
                        f=tuple(np.linspace(10, 60, nf)), H0=tuple(np.linspace(10, 75, nh)))
    s0, base, st = S.build_model(cfg)
    run = lambda: S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=cfg.window_periods)
    t0 = time.perf_counter()
    res = run()
    t_first = time.perf_counter() - t0
    times = []
    for _ in range(a.reps):
        t0 = time.perf_counter()
        res = run()
        times.append(time.perf_counter() - t0)
    g = nf * nh
    out = dict(devices=len(jax.local_devices()), mode=a.cholesky, n=a.n, steps=a.steps,
               n_sub=st.n_sub, grid=[nf, nh], first_call_s=t_first, run_s=times, run_s_min=min(times),
               run_s_median=statistics.median(times), s_per_point_median=statistics.median(times) / g,
               phi_R=np.asarray(res["phi_R"]).tolist(), speed=np.asarray(res["speed"]).tolist(),
               finite=bool(np.isfinite(res["phi_R"]).all() and np.isfinite(res["speed"]).all()))
    print("RESULT " + json.dumps(out), flush=True)


def _spawn(args, devices, mode, timeout):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
    if devices > 1:
        flags.append(f"--xla_force_host_platform_device_count={devices}")
    env["XLA_FLAGS"] = " ".join(flags)
    argv = [sys.executable, os.path.abspath(__file__), "--child", "--cholesky", mode] + args
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return dict(status="timeout", wall_s=time.perf_counter() - t0, timeout_s=timeout, load_before=load0,
                    load_after=os.getloadavg()[0])
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode or not line:
        return dict(status="error", rc=proc.returncode, wall_s=time.perf_counter() - t0,
                    stderr=proc.stderr.strip().splitlines()[-5:], load_before=load0)
    out = json.loads(line[-1][7:])
    out.update(status="ok", wall_s=time.perf_counter() - t0, load_before=load0, load_after=os.getloadavg()[0])
    return out


def _maxdiff(x, y):
    import numpy as np

    return float(np.max(np.abs(np.asarray(x) - np.asarray(y))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--grid", default="4x4")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--hang-runs", type=int, default=5)
    ap.add_argument("--hang-timeout", type=float, default=150.0)
    ap.add_argument("--batched-hang-runs", type=int, default=2)
    ap.add_argument("--speed-timeout", type=float, default=600.0)
    ap.add_argument("--only", default="hang,speed")
    ap.add_argument("--json", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--cholesky", choices=("batched", "sequential"), default="batched", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a)
    parts = set(a.only.split(","))
    res = dict(**_report.machine(), started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), load_avg_start=os.getloadavg())
    if "hang" in parts:
        small = ["--n", "32", "--steps", "120", "--grid", "4x2", "--reps", "1"]
        seq = [_spawn(small, 2, "sequential", a.hang_timeout) for _ in range(a.hang_runs)]
        bat = [_spawn(small, 2, "batched", a.hang_timeout) for _ in range(a.batched_hang_runs)]
        strip = lambda r: {k: v for k, v in r.items() if k not in ("phi_R", "speed")}
        res["hang"] = dict(config=dict(n=32, steps=120, grid=[4, 2], devices=2, timeout_s=a.hang_timeout),
                           sequential=[strip(r) for r in seq], batched=[strip(r) for r in bat],
                           sequential_finished=sum(r["status"] == "ok" for r in seq),
                           batched_finished=sum(r["status"] == "ok" for r in bat))
        print(json.dumps(res["hang"], indent=1), flush=True)
    if "speed" in parts:
        args = ["--n", str(a.n), "--steps", str(a.steps), "--grid", a.grid, "--reps", str(a.reps)]
        speed = {}
        for name, nd, mode in CASES:
            speed[name] = _spawn(args, nd, mode, a.speed_timeout)
            print(name, {k: v for k, v in speed[name].items() if k not in ("phi_R", "speed")}, flush=True)
        ref = speed["1dev_batched"]
        for name, r in speed.items():
            if r["status"] == "ok" and ref["status"] == "ok":
                r["max_abs_phi_R_diff_vs_1dev_batched"] = _maxdiff(r["phi_R"], ref["phi_R"])
                r["max_abs_speed_diff_vs_1dev_batched_m_s"] = _maxdiff(r["speed"], ref["speed"])
                r["time_ratio_vs_1dev_batched"] = r["run_s_median"] / ref["run_s_median"]
        res["speed"] = speed
    res["load_avg_end"] = os.getloadavg()
    res["finished"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    _report.emit(res, a.json)


if __name__ == "__main__":
    main()
