"""The validation report: every case run at its defaults, one JSON file a case, and a Markdown
table made from those files alone.

    jaxsph validate all --out DIR [--quiet]     # runs every case, writes DIR/<case>.json, DIR/report.md
    jaxsph validate CASE --out DIR              # one case; report.md is remade from all JSON in DIR
    jaxsph validate --report DIR                # remakes DIR/report.md from DIR/*.json, runs nothing

Each JSON file is the case's result dict (``case, metric, error, tolerance, passed`` and the
case's own details) plus ``reference_text`` (what the case is checked against), ``wall_s`` and
``provenance``: the git commit of the source (with ``-dirty`` when it had uncommitted changes),
the jaxsph, jax and numpy versions, the CPU model, the float dtype and the date (UTC), all taken
when the case ran. A case that raises is recorded as failed, with the exception in ``failure``.
"""

from __future__ import annotations

import datetime
import glob
import json
import math
import os
import platform
import subprocess
import time

from jaxsph.errors import InputError

# what each case is checked against (the case modules' docstrings give the details)
REFERENCES = {
    "poiseuille": "start-up plane Poiseuille series, Morris et al. (1997) eq. (21)",
    "couette": "start-up Couette series, Morris et al. (1997) eq. (22)",
    "taylor_green": "Taylor-Green decay, max speed ~ exp(-8 pi^2 t / Re)",
    "hydrostatic": "hydrostatic pressure p = rho0 g depth, fluid at rest",
    "dipole_pair": "closed-form dipole-dipole force and torque, 3 mu0 m^2 / (4 pi d^4)",
    "rotating_sphere": "torque on a body spun inside a concentric no-slip wall (Stokes, closed form)",
    "shear_spin": "Stokes spin of a torque-free disk in confined plane Couette flow (fundamental solutions)",
    "stokes_drag": "drag of a periodic array of disks / spheres, Hasimoto (1959); Sangani & Acrivos (1982)",
    "sedimentation": "settling speed of a periodic array, Hasimoto (1959) with the buoyant weight",
    "single_roller": "a lone roller rolls along a straight line, one turn a period (paper Sec. III B)",
    "wall_rolling": "Stokes rolling speed of a sphere spun near a wall, Goldman, Cox & Brenner (1967)",
}

REQUIRED = ("case", "metric", "error", "tolerance", "passed")


# ----------------------------------------------------------------------------- provenance
def _git_commit() -> str | None:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance() -> dict:
    """Where and with what a case ran: commit, versions, CPU, dtype, date (UTC)."""
    import jax
    import numpy as np

    import jaxsph

    return {"git_commit": _git_commit(), "jaxsph": getattr(jaxsph, "__version__", None), "jax": jax.__version__,
            "numpy": np.__version__, "cpu": _cpu_model(), "cpu_count": os.cpu_count(),
            "dtype": "float64" if jax.config.jax_enable_x64 else "float32",
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


# ----------------------------------------------------------------------------- running
def run_case(name: str, out_dir: str | None = None, *, quiet: bool = True, overrides: dict | None = None) -> dict:
    """Run one case (at its defaults unless ``overrides``), add reference, wall time and provenance;
    write ``out_dir/<name>.json`` when ``out_dir`` is given. A case that raises is returned (and
    written) as failed, with the exception in ``failure``."""
    from jaxsph.validation import CASES
    from jaxsph.validation.common import progress_named

    prov = provenance()
    t0 = time.perf_counter()
    try:
        with progress_named(None if quiet else name):
            res = dict(CASES[name](**(overrides or {})))
    except Exception as exc:  # recorded, so that one broken case does not hide the others
        res = {"case": name, "metric": None, "error": None, "tolerance": None, "passed": False,
               "failure": f"{type(exc).__name__}: {exc}"}
    res["reference_text"] = REFERENCES.get(name)
    res["wall_s"] = round(time.perf_counter() - t0, 2)
    if overrides:
        res["overrides"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in overrides.items()}
    res["provenance"] = prov
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, f"{name}.json"), "w") as f:
            json.dump(_jsonable(res), f, indent=1)
            f.write("\n")
    return res


def run_all(out_dir: str, cases=None, *, quiet: bool = True, log=None) -> list[dict]:
    """Run ``cases`` (default every case of ``CASES``) at their defaults into ``out_dir``, then
    write ``out_dir/report.md``. ``log(line)`` is told each case's outcome."""
    from jaxsph.validation import CASES

    results = []
    for name in (cases or list(CASES)):
        res = run_case(name, out_dir, quiet=quiet)
        results.append(res)
        if log is not None:
            log(_summary_line(res))
    write_report(out_dir)
    return results


def _jsonable(obj):
    """Plain JSON values: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        return _jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)


def _summary_line(res) -> str:
    status = "passed" if res.get("passed") else "FAILED"
    if res.get("failure"):
        return f"{res['case']:>16}: {status} ({res['failure']})"
    return f"{res['case']:>16}: {status}  error {_num(res.get('error'))} (tolerance {_num(res.get('tolerance'))}), " \
           f"{res.get('wall_s', 0):.0f} s"


# ----------------------------------------------------------------------------- report
def load_results(directory: str) -> list[dict]:
    """Every ``<case>.json`` in ``directory``, in ``CASES`` order (others after, by name).
    A file that is not a JSON object with ``case, metric, error, tolerance, passed`` is an InputError."""
    from jaxsph.validation import CASES

    if not os.path.isdir(directory):
        raise InputError(f"validation report: {directory!r} is not a directory (expected the --out DIR of "
                         "'jaxsph validate all')")
    paths = sorted(glob.glob(os.path.join(directory, "*.json")))
    if not paths:
        raise InputError(f"validation report: no *.json case results in {directory!r}; run "
                         f"'jaxsph validate all --out {directory}' first")
    results = []
    for path in paths:
        try:
            with open(path) as f:
                res = json.load(f)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"validation report: {path}: not readable JSON ({str(exc).splitlines()[0]})") from None
        if not isinstance(res, dict):
            raise InputError(f"validation report: {path}: expected a JSON object with keys "
                             f"{', '.join(REQUIRED)}, got {type(res).__name__}")
        missing = [k for k in REQUIRED if k not in res]
        if missing:
            raise InputError(f"validation report: {path}: missing key(s) {', '.join(missing)}; a case result "
                             f"has {', '.join(REQUIRED)}")
        if not isinstance(res["passed"], bool):
            raise InputError(f"validation report: {path}: 'passed' must be true or false, got {res['passed']!r}")
        results.append(res)
    order = {name: i for i, name in enumerate(CASES)}
    results.sort(key=lambda r: (order.get(r["case"], len(order)), str(r["case"])))
    return results


def _num(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    return f"{x:.3g}"


def _cell(text) -> str:
    return "-" if text is None else str(text).replace("|", "\\|").replace("\n", " ")


PROVENANCE_FIELDS = ("git_commit", "jaxsph", "jax", "numpy", "dtype", "cpu", "cpu_count", "date")


def render(results: list[dict], directory: str = "DIR") -> str:
    """The Markdown report of the case results (as ``load_results`` returns them from ``directory``)."""
    n_pass = sum(bool(r["passed"]) for r in results)
    d = directory.rstrip("/") or "/"
    lines = ["# Validation report", "",
             f"{n_pass} of {len(results)} cases passed. Each case ran at its defaults "
             f"(`jaxsph validate all --out {d}`); the numbers below are read from {d}/<case>.json "
             f"(`jaxsph validate --report {d}` remakes this file from them).", "",
             "| case | reference | metric | error | tolerance | passed | wall s |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        passed = "yes" if r["passed"] else "**no**"
        metric = r["metric"] if not r.get("failure") else f"{r['metric'] or ''} (failed to run: {r['failure']})".strip()
        lines.append(f"| {_cell(r['case'])} | {_cell(r.get('reference_text') or REFERENCES.get(r['case']))} | "
                     f"{_cell(metric)} | {_num(r['error'])} | {_num(r['tolerance'])} | {passed} | "
                     f"{_num(r.get('wall_s'))} |")
    overridden = [r for r in results if r.get("overrides")]
    if overridden:
        lines += ["", "Not at the defaults: " + "; ".join(
            f"{r['case']} ({', '.join(f'{k}={v}' for k, v in r['overrides'].items())})" for r in overridden) + "."]
    # provenance: the fields all cases share once, the others per case; the dates as a span
    provs = [r.get("provenance") or {} for r in results]
    shared, varying = [], []
    for key in PROVENANCE_FIELDS[:-1]:
        values = {json.dumps(p.get(key)) for p in provs}
        (shared if len(values) == 1 else varying).append(key)
    lines += ["", "## Provenance", ""]
    if not any(provs):
        lines.append("No provenance recorded in the result files.")
    for key in shared:
        lines.append(f"* {key}: {_cell(provs[0].get(key) if provs else None)}")
    dates = sorted(str(p["date"]) for p in provs if p.get("date"))
    if dates:
        lines.append(f"* date: {dates[0]}" + (f" to {dates[-1]}" if dates[-1] != dates[0] else ""))
    if varying:
        lines += ["", "| case | " + " | ".join(varying) + " |", "|---" * (len(varying) + 1) + "|"]
        for r, p in zip(results, provs):
            lines.append(f"| {_cell(r['case'])} | " + " | ".join(_cell(p.get(k)) for k in varying) + " |")
    return "\n".join(lines) + "\n"


def write_report(directory: str) -> str:
    """Write ``directory/report.md`` from the case JSON files there; return its path."""
    text = render(load_results(directory), os.path.relpath(directory) if not os.path.isabs(directory) else directory)
    path = os.path.join(directory, "report.md")
    with open(path, "w") as f:
        f.write(text)
    return path
