"""Validation cases against analytic solutions and published references:
``jaxsph validate CASE [--set KEY=VALUE] [--json]``.

  fluid      poiseuille, couette, taylor_green, hydrostatic
  colloids   dipole_pair, rotating_sphere, shear_spin, stokes_drag, sedimentation
  rollers    single_roller, wall_rolling
  common     the machinery every case shares

Every case is a function ``case(**overrides) -> dict`` returning at least
``case, metric, error, tolerance, passed``; overrides are the scene builder's keyword
arguments plus the case's own (``t_end``, ``times``...).
"""

from __future__ import annotations

import argparse
import inspect
import json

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
    p.add_argument("case", help=f"one of: {', '.join(CASES)}")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene or case option (repeatable), e.g. --set dim=3 --set n=16")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar (shown on stderr otherwise)")


def main(args) -> int:
    if args.case not in CASES:
        raise ConfigError(f"unknown validation case {args.case!r}; allowed: {', '.join(CASES)}")
    overrides = {}
    for item in args.set:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = _parse_value(v.strip())
    # integers are accepted where a builder expects a float
    # scene-based cases take the scene builder's options; a case without a scene its own
    builder = getattr(scenes, args.case, None)
    if builder is None:
        builder = CASES[args.case]
        unknown = sorted(set(overrides) - set(inspect.signature(builder).parameters))
        if unknown:
            raise ConfigError(f"--set {unknown[0]}: not an option of {args.case}; allowed: "
                              f"{', '.join(inspect.signature(builder).parameters)}")
    sig = inspect.signature(builder).parameters
    for k, v in overrides.items():
        if k in sig and sig[k].annotation in (float, "float") and isinstance(v, int):
            overrides[k] = float(v)
    with progress_named(None if args.quiet else args.case):
        res = CASES[args.case](**overrides)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:>24}: {v}")
    return 0 if res["passed"] else 1
