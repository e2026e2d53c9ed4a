"""The main job (``jaxsph calibrate calibrate/rollers_vortex.toml``) end to end, timed as a user
runs it; prints one JSON object (and writes it with ``--json PATH``).

    python benchmarks/bench_main_job.py [--campaign calibrate/rollers_vortex.toml]
        [--baseline REV] [--json PATH]

Each variant is a fresh ``jaxsph calibrate`` process (``JAX_LOG_COMPILES=1``: the XLA compile
times it logs are summed and reported apart from the wall time):

* ``no_cache``: the persistent compilation cache off (``JAXSPH_CACHE_DIR=``), what every first
  run pays;
* ``cache_cold`` / ``cache_warm``: the same with an empty cache directory, then again with the
  directory the first run filled (a repeated campaign);
* ``baseline_<REV>`` (with ``--baseline``): the source tree of commit REV (``git archive`` into a
  temporary directory, put first on PYTHONPATH), cache off, run right after on the same machine,
  so ratios are side by side.

Also the fitted values of each run (all variants must agree: the cache and the compile count do
not change the numbers).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _report import emit, machine  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMPILE_RE = re.compile(r"Finished XLA compilation of (\S+) in ([0-9.]+) sec")
FIT_RE = re.compile(r"^\s+(alpha_\w+|noise|kappa)\s+([-+0-9.e]+)\s+([-+0-9.e]+)", re.M)


def run_once(campaign, env_extra, pythonpath=None):
    env = dict(os.environ, JAX_LOG_COMPILES="1", OPENBLAS_NUM_THREADS="1", **env_extra)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-c", "import sys; from jaxsph.cli import main; sys.exit(main())",
               "calibrate", campaign, "--out", out, "--no-progress"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
    text = proc.stdout + proc.stderr
    if proc.returncode:
        return dict(error=(proc.stderr.strip().splitlines() or ["no output"])[-1], wall_s=wall)
    compiles = [(name, float(s)) for name, s in COMPILE_RE.findall(text)]
    big = [dict(fn=n, s=round(s, 2)) for n, s in compiles if s > 0.5]
    fit = {m[0]: dict(value=float(m[1]), stderr=float(m[2])) for m in FIT_RE.findall(proc.stdout)}
    return dict(wall_s=wall, compile_s=sum(s for _, s in compiles), compiles_over_0p5_s=big,
                run_s=wall - sum(s for _, s in compiles), fitted=fit)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--campaign", default="calibrate/rollers_vortex.toml")
    ap.add_argument("--baseline", default=None, help="git revision to time side by side (cache off)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rep = dict(benchmark="main_job", campaign=a.campaign, **machine(), load_avg_start=os.getloadavg()[0],
               started=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    rep["no_cache"] = run_once(a.campaign, {"JAXSPH_CACHE_DIR": ""})
    with tempfile.TemporaryDirectory() as cache:
        rep["cache_cold"] = run_once(a.campaign, {"JAXSPH_CACHE_DIR": cache})
        rep["cache_warm"] = run_once(a.campaign, {"JAXSPH_CACHE_DIR": cache})
    if a.baseline:
        with tempfile.TemporaryDirectory() as tree:
            arch = subprocess.run(["git", "archive", a.baseline, "src/jaxsph"], cwd=ROOT, capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", tree], input=arch.stdout, check=True)
            rep[f"baseline_{a.baseline}"] = run_once(a.campaign, {"JAXSPH_CACHE_DIR": ""},
                                                     pythonpath=os.path.join(tree, "src"))
    rep["load_avg_end"] = os.getloadavg()[0]
    emit(rep, a.json)


if __name__ == "__main__":
    main()
