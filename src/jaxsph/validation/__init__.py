"""Validation cases against analytic solutions and published references:
``jaxsph validate CASE [--set KEY=VALUE] [--json] [--out DIR]``, ``jaxsph validate all --out DIR``
(every case at its defaults, one JSON file each and DIR/report.md) and
``jaxsph validate --report DIR`` (report.md remade from the JSON files alone).

  fluid      poiseuille, couette, taylor_green, hydrostatic
  colloids   dipole_pair, rotating_sphere, shear_spin, stokes_drag, sedimentation
  rollers    single_roller, wall_rolling
  common     the machinery every case shares
  report     the validation report: run every case, JSON per case, Markdown table

Every case is a function ``case(**overrides) -> dict`` returning at least
``case, metric, error, tolerance, passed``; overrides are the scene builder's keyword
arguments plus the case's own (``t_end``, ``times``...).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os

from jaxsph import scenes
from jaxsph.errors import ConfigError
from jaxsph.validation import colloids, fluid, rollers
from jaxsph.validation.common import progress_named, run_to_times, step_progress
from jaxsph.validation.fluid import couette_series, poiseuille_series

CASES = {**fluid.CASES, **colloids.CASES, **rollers.CASES}

__all__ = ["CASES", "colloids", "couette_series", "fluid", "poiseuille_series", "progress_named", "rollers",
           "run_to_times", "step_progress"]


# ----------------------------------------------------------------------------- CLI
def _parse_value(text):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    if "," in text:
        return tuple(_parse_value(t) for t in text.split(","))
    return {"true": True, "false": False}.get(text.lower(), text)


def add_arguments(p: argparse.ArgumentParser):
    """Arguments of ``jaxsph validate`` (``--quiet``, a global option: no progress bar on stderr)."""
    p.add_argument("case", nargs="?", default=None,
                   help=f"one of: {', '.join(CASES)}; or 'all' (every case at its defaults, needs --out)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene or case option (repeatable), e.g. --set dim=3 --set n=16")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write DIR/<case>.json (result and provenance) and remake DIR/report.md")
    p.add_argument("--report", metavar="DIR", default=None,
                   help="run nothing: remake DIR/report.md from the DIR/*.json a former --out wrote")


def _overrides(case, items):
    overrides = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = _parse_value(v.strip())
    # scene-based cases take the scene builder's options; a case without a scene its own
    builder = getattr(scenes, case, None)
    if builder is None:
        builder = CASES[case]
        unknown = sorted(set(overrides) - set(inspect.signature(builder).parameters))
        if unknown:
            raise ConfigError(f"--set {unknown[0]}: not an option of {case}; allowed: "
                              f"{', '.join(inspect.signature(builder).parameters)}")
    # integers are accepted where a builder expects a float
    sig = inspect.signature(builder).parameters
    for k, v in overrides.items():
        if k in sig and sig[k].annotation in (float, "float") and isinstance(v, int):
            overrides[k] = float(v)
    return overrides


def main(args) -> int:
    import sys

    from jaxsph.validation import report

    if args.report is not None:
        if args.case is not None or args.set or args.out is not None:
            raise ConfigError("--report DIR runs nothing: give it alone (no case, --set or --out)")
        path = report.write_report(args.report)
        results = report.load_results(args.report)
        print(f"{path}: {sum(r['passed'] for r in results)} of {len(results)} cases passed")
        return 0
    if args.case is None:
        raise ConfigError(f"give a case ({', '.join(CASES)}), 'all' with --out DIR, or --report DIR")
    if args.case == "all":
        if args.out is None:
            raise ConfigError("validate all: needs --out DIR (one JSON file a case and DIR/report.md)")
        if args.set:
            raise ConfigError("validate all: runs every case at its defaults; --set is for one case")
        log = (lambda line: None) if args.json else (lambda line: print(line, flush=True))
        results = report.run_all(args.out, quiet=args.quiet, log=log)
        if args.json:
            print(json.dumps(report._jsonable(results)))
        else:
            print(f"{os.path.join(args.out, 'report.md')}: {sum(r['passed'] for r in results)} of "
                  f"{len(results)} cases passed")
        return 0 if all(r["passed"] for r in results) else 1
    if args.case not in CASES:
        raise ConfigError(f"unknown validation case {args.case!r}; allowed: {', '.join(CASES)}, all")
    overrides = _overrides(args.case, args.set)
    if args.out is not None:
        res = report.run_case(args.case, args.out, quiet=args.quiet, overrides=overrides)
        if res.get("failure"):
            print(f"jaxsph validate: {args.case} failed to run: {res['failure']}", file=sys.stderr)
        report.write_report(args.out)
    else:
        with progress_named(None if args.quiet else args.case):
            res = CASES[args.case](**overrides)
    if args.json:
        print(json.dumps(report._jsonable(res)))
    else:
        for k, v in res.items():
            print(f"{k:>24}: {v}")
    return 0 if res["passed"] else 1
