"""The fluid step on 1 device against N devices (``sph.sharding.ShardedSimulator``), JSON on stdout.

Cases (float32, Verlet-skin lists, rebuilds included; the scenes of bench_fluid.py):
  * ``tgv2d``: 2D Taylor-Green, 100 x 100 = 10,000 particles;
  * ``box3d``: 3D periodic box, 34^3 = 39,304 particles, cubic spline h = 1.2 dx;
  * ``channel``: a walled 2D Poiseuille channel, 41 x 201 fluid + 246 wall = 8,487 particles
    (an odd count: the stored list is padded by one row on 2 devices).

Each variant runs in its own fresh process, one after the other: ``1`` is ``integrate.Simulator``
in a process that sees one device; ``N`` is ``ShardedSimulator(devices=N)``. On CPU the N devices
are host devices (``XLA_FLAGS=--xla_force_host_platform_device_count=N``, set here for the child)
sharing the same cores, so no speed-up is expected there: the numbers show the cost of the
partitioned program and its collectives. On GPUs the child sees the machine's own devices.

Reported per variant: allocate_s (first list), compile_s (first chunk minus the median steady
chunk), step_s and particle_steps_per_s (median steady chunk), and for N > 1 the evidence that the
work is split, read from the compiled chunk's HLO (shapes there are per device):
``hlo_list_row_counts``, the row counts of its (rows, list width) int32 arrays: ceil(n / N) and
ceil(n_fluid / N) are the split list and pair pass, n-sized ones (and multiples of the search's
512-particle blocks) belong to the list rebuild, which XLA keeps whole on every device;
``hlo_loop_trip_counts``, the iteration counts of its loops (the chunk's steps, and the row-block
loops of the pair pass and the list search: ceil(rows / 512) when a device runs every block, about
1/N of that when each device runs only its own); the number of all-gather, all-reduce and
collective-permute instructions; ``n_padded`` and the stored list's shard shapes. Per case:
max_position_difference / max_velocity_difference between 1 and N devices after the same steps (0
or round-off), and step_ratio (N-device step_s / 1-device step_s). Per run: the 1-minute load
average at start and end (the machine may be shared: compare within one report).

    python benchmarks/bench_sharding.py [--cases tgv2d,box3d,channel] [--devices 2] [--rounds 3]
        [--chunk 10] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

from _report import emit, machine  # benchmarks/_report.py (scripts run from benchmarks/)

CASES = ("tgv2d", "box3d", "channel")


def _scene(case: str):
    from jaxsph import scenes

    if case == "tgv2d":
        return scenes.taylor_green(n=100)
    if case == "box3d":
        return scenes.periodic_box(dim=3, n=34, kernel="cubic", h_factor=1.2, re=100.0)
    return scenes.poiseuille(dim=2, n=201, n_periodic=41)


def run_variant(case: str, devices: int, rounds: int, chunk: int, positions_path: str) -> dict:
    import jax
    import numpy as np

    from jaxsph.sph.integrate import Simulator
    from jaxsph.sph.sharding import ShardedSimulator
    from jaxsph.sph.timestep import time_step_limits

    sc = _scene(case)
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    sim = (Simulator(sc.static, sc.params, dt) if devices == 1
           else ShardedSimulator(sc.static, sc.params, dt, devices=devices))
    t0 = time.perf_counter()
    nbrs = sim.allocate(sc.state)
    jax.block_until_ready(nbrs.idx)
    allocate_s = time.perf_counter() - t0
    state, walls, rebuilds = sc.state, [], 0
    for i in range(rounds + 1):
        t0 = time.perf_counter()
        state, nbrs, info = sim.advance(state, nbrs, chunk)
        jax.block_until_ready(state.particles.r)
        walls.append(time.perf_counter() - t0)
        rebuilds += info["n_rebuilds"] if i else 0
    first, walls = walls[0], walls[1:]
    w = float(np.median(walls))
    np.savez(positions_path, r=np.asarray(state.particles.r), v=np.asarray(state.particles.v))
    out = {"devices": devices, "device_kind": str(jax.devices()[0].device_kind), "n_particles": sc.static.n,
           "chunk": chunk, "steps_timed": rounds * chunk, "allocate_s": allocate_s,
           "compile_s": max(first - w, 0.0), "step_s": w / chunk, "particle_steps_per_s": sc.static.n * chunk / w,
           "chunk_wall_s": walls, "rebuilds_per_step": rebuilds / (rounds * chunk),
           "capacity_per_particle": int(nbrs.idx.shape[1])}
    if devices > 1:
        hlo = sim.chunk_hlo(state, nbrs, chunk)  # the program the run used, not compiled again
        width = int(nbrs.idx.shape[1])
        rows = sorted({int(m) for m in re.findall(rf"s32\[(\d+),{width}\]", hlo)})
        out.update(hlo_list_row_counts=rows,
                   hlo_loop_trip_counts=sorted({int(m) for m in re.findall(r'known_trip_count":\{"n":"(\d+)"', hlo)}),
                   n_padded=sim.n_padded,
                   stored_list_shards=[list(s.data.shape) for s in nbrs.idx.addressable_shards],
                   hlo_all_gather=len(re.findall(r"= \S+ all-gather(-start)?\(", hlo)),
                   hlo_all_reduce=len(re.findall(r"= \S+ all-reduce(-start)?\(", hlo)),
                   hlo_collective_permute=len(re.findall(r"= \S+ collective-permute(-start)?\(", hlo)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="tgv2d,box3d,channel", help=f"comma-separated, of: {', '.join(CASES)}")
    ap.add_argument("--devices", type=int, default=2, help="the device count N compared with 1")
    ap.add_argument("--rounds", type=int, default=3, help="timed chunks per variant")
    ap.add_argument("--chunk", type=int, default=10, help="steps per chunk")
    ap.add_argument("--out", default=None)
    ap.add_argument("--_one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_devices", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--_positions", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a._one:
        print(json.dumps(run_variant(a._one, a._devices, a.rounds, a.chunk, a._positions)))
        return
    cases = a.cases.split(",")
    for c in cases:
        if c not in CASES:
            raise SystemExit(f"bench_sharding.py: error: unknown case {c!r}; allowed: {', '.join(CASES)}")
    if a.devices < 2:
        raise SystemExit(f"bench_sharding.py: error: --devices {a.devices}: compare with at least 2")
    import numpy as np

    report = {"benchmark": "sharding", **machine(), "load_avg_start": os.getloadavg()[0],
              "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "results": []}
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            variants = []
            for n_dev in (1, a.devices):
                env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
                if n_dev > 1:  # host devices for a CPU run; a GPU run ignores the flag
                    flag = f"--xla_force_host_platform_device_count={n_dev}"
                    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + flag).strip()
                pos = os.path.join(tmp, f"{case}_{n_dev}.npz")
                cmd = [sys.executable, __file__, "--_one", case, "--_devices", str(n_dev), "--_positions", pos,
                       "--rounds", str(a.rounds), "--chunk", str(a.chunk)]
                out = subprocess.run(cmd, capture_output=True, text=True, env=env)
                if out.returncode:
                    raise SystemExit(f"bench_sharding.py: case {case} on {n_dev} device(s) failed: "
                                     f"{out.stderr.strip().splitlines()[-1:]}")
                variants.append((json.loads(out.stdout.strip().splitlines()[-1]), np.load(pos)))
                print(json.dumps(variants[-1][0]), file=sys.stderr)
            (one, p1), (many, pn) = variants
            report["results"].append({
                "case": case, "variants": [one, many], "step_ratio": many["step_s"] / one["step_s"],
                "max_position_difference": float(np.max(np.abs(p1["r"] - pn["r"]))),
                "max_velocity_difference": float(np.max(np.abs(p1["v"] - pn["v"])))})
    report["load_avg_end"] = os.getloadavg()[0]
    emit(report, a.out)


if __name__ == "__main__":
    main()
