"""Shared machinery of the validation cases: option splitting, progress bars, stepping to
given times, and the result record every case returns."""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import inspect
import math
import sys
import typing

from jaxsph.errors import ConfigError
from jaxsph.sph.integrate import Simulator
from jaxsph.sph.timestep import choose_dt, time_step_limits


# ----------------------------------------------------------------------------- helpers
def _split(builder, overrides, own):
    """Separate the scene builder's keyword arguments from the case's own options. A dotted
    key ``wall.wall_friction`` sets one field of a dataclass-valued argument (``wall``)."""
    sig = inspect.signature(builder).parameters
    scene_kw, case_kw, fields = {}, dict(own), {}
    for k, v in overrides.items():
        head, _, sub = k.partition(".")
        if sub and head in sig and dataclasses.is_dataclass(sig[head].default):
            fields.setdefault(head, {})[sub] = v
        elif k in sig:
            scene_kw[k] = v
        elif k in own:
            case_kw[k] = v
        else:
            allowed = sorted(set(sig) | set(own))
            raise ConfigError(f"unknown option {k!r} for this case; allowed: {', '.join(allowed)}")
    for head, changes in fields.items():
        base = scene_kw.get(head, sig[head].default)
        hints = typing.get_type_hints(type(base))
        names = [f.name for f in dataclasses.fields(base)]
        for sub, v in changes.items():
            if sub not in names:
                raise ConfigError(f"unknown option '{head}.{sub}' for this case; allowed: "
                                  + ", ".join(f"{head}.{n}" for n in names))
            if float in typing.get_args(hints[sub]) + (hints[sub],) and isinstance(v, int) and not isinstance(v, bool):
                changes[sub] = float(v)
        scene_kw[head] = dataclasses.replace(base, **changes)
    return scene_kw, case_kw


# the case name while ``jaxsph validate`` runs with its progress bar on (None: a case called from
# Python, or --quiet, shows none)
_PROGRESS = contextvars.ContextVar("jaxsph_validate_progress", default=None)


@contextlib.contextmanager
def progress_named(desc):
    """Within the block, the validation step loops show a progress bar labelled ``desc``
    (None: no bar). ``jaxsph validate`` and ``jaxsph reproduce`` use it."""
    token = _PROGRESS.set(desc)
    try:
        yield
    finally:
        _PROGRESS.reset(token)


def step_progress(total):
    """A progress bar over a case's ``total`` time steps, on stderr: shown while ``jaxsph validate``
    runs a case (unless ``--quiet``; a long case such as ``single_roller`` at a = 4 dx takes
    1-2 h), disabled when a case function is called from Python (tests, benchmarks)."""
    from tqdm import tqdm

    desc = _PROGRESS.get()
    return tqdm(total=int(total), desc=desc, unit="step", disable=desc is None, file=sys.stderr,
                dynamic_ncols=True, mininterval=1.0, smoothing=0.3)


def run_to_times(scene, times, *, dt=None, chunk=200):
    """Advance the scene, returning the state at each requested time (dt adjusted to hit them)."""
    times = [float(t) for t in times]
    if not all(math.isfinite(t) and t > 0 for t in times) or times != sorted(set(times)):
        raise ConfigError(f"times / t_end = {','.join(f'{t:g}' for t in times)}: need finite times > 0 in "
                          "increasing order (e.g. --set times=0.05,0.1; t_end = 0 selects the case's default)")
    lim = time_step_limits(scene.state, scene.params, scene.static)
    dt = choose_dt(lim, dt, forcible=False)
    # a common step that divides the first time; later times are rounded to whole steps
    n_first = max(1, math.ceil(times[0] / dt))
    dt = times[0] / n_first
    sim = Simulator(scene.static, scene.params, dt)
    state, nbrs = scene.state, sim.allocate(scene.state)
    out, done = [], 0
    with step_progress(max(int(round(t / dt)) for t in times)) as bar:
        for t in times:
            target = int(round(t / dt))
            while done < target:
                k = min(chunk, target - done)
                state, nbrs, _ = sim.advance(state, nbrs, k)
                done += k
                bar.update(k)
            out.append((state, nbrs))
    return out, sim, dt


def result(case, metric, error, tol, **details):
    return {"case": case, "metric": metric, "error": float(error), "tolerance": float(tol),
            "passed": bool(error <= tol), **details}


def build(builder, overrides, own):
    """Build the scene; return it, the resolved builder arguments and the case options."""
    scene_kw, opts = _split(builder, overrides, own)
    resolved = {k: p.default for k, p in inspect.signature(builder).parameters.items()}
    resolved.update(scene_kw)
    return builder(**scene_kw), resolved, opts
