"""Campaign TOML: loading and validation (``load_campaign`` -> ``Campaign``).

A campaign TOML (paths relative to the TOML file):

  name = "rollers_vortex"                 # optional, default: file stem
  [model]        keyword arguments of jaxsph.reduced.rollers_scene (lab units: f [Hz],
                 h0_oe [Oe], radius_um, moment_emu, ...); alpha_* here are the values of
                 parameters that are NOT fitted
  [windows]      spinup_periods (>= 0), n_windows (>= 1), gap_periods (>= 1, spacing of the
                 window starts), relax_periods (>= 0, differentiated but not observed),
                 observe_periods (>= 1), checkpoint (bool: jax.checkpoint per field period)
  [data]         path (CSV profile or PIV file), kind = "profile" | "field",
                 optional length_unit / velocity_unit (files without units),
                 optional r_min / r_max [m] (profile rows kept),
                 optional phi_R with phi_R_sigma: measured rotational order parameter
                 (signed, counter-clockwise > 0 seen from +z, about the colloids'
                 centre of mass, mean over the observed frames), one more residual
                 (phi_R_model - phi_R)/phi_R_sigma
  [observable]   width [m] (radial soft-bin / kernel width),
                 reduce = "mean_prediction" | "mean_loss"
  [fit]          method = "lbfgs" | "adam", steps, learning_rate, clip_norm, tol
  [params.NAME]  init, transform = "log" | "bounded" | "identity", lower, upper, truth
                 (optional: the generating value of synthetic data, reported only)
  [output]       dir (default: calibrate/out/<name> next to the TOML's folder)

data.kind = "track" (a lone roller's V(t) and Omega(t), see ``jaxsph.calibration.track``): [model] holds the keyword
arguments of lone_roller_scene instead (full-model scene parameters: density_ratio, lam,
omega_tau, b0, rho0, nu, radius, tilt, heading, plus alpha_s / alpha_r when not fitted and the
reduced model's steps_per_period, n_sub); [windows] and [observable] are not used (an error if
given), data.radial_path / speed_path / phi_R neither; fittable: alpha_s, alpha_r.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

from jaxsph import reduced
from jaxsph.calibration.fit import METHODS, ParamSpec
from jaxsph.calibration.track import DATA_KINDS, TRACK_FITTABLE, TRACK_UNITS, lone_roller_scene
from jaxsph.errors import ConfigError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

_SCHEMA = {
    "windows": {"starts": (str, "spinup"), "spinup_periods": (int, 20), "n_windows": (int, 4),
                "gap_periods": (int, 2),
                "relax_periods": (int, 1), "observe_periods": (int, 4), "checkpoint": (bool, True)},
    "data": {"path": (str, None), "kind": (str, "profile"), "radial_path": (str, ""),
             "speed_path": (str, ""), "length_unit": (str, ""),
             "velocity_unit": (str, ""), "r_min": (float, 0.0), "r_max": (float, math.inf),
             "phi_R": (float, math.nan), "phi_R_sigma": (float, math.nan)},
    "observable": {"width": (float, 50e-6), "reduce": (str, "mean_prediction"),
                   "frames_per_period": (int, 1)},
    "fit": {"method": (str, "lbfgs"), "steps": (int, 40), "learning_rate": (float, 0.05),
            "clip_norm": (float, 1.0), "tol": (float, 1e-9)},
    "output": {"dir": (str, "")},
}
_PARAM_KEYS = {"init": float, "transform": str, "lower": float, "upper": float, "truth": float,
               "scale": float}
FITTABLE = ("alpha_s", "alpha_t", "alpha_r", "kappa", "noise")
PARAM_UNITS = {"alpha_s": "-", "alpha_t": "N s/m", "alpha_r": "N m s", "kappa": "N/m",
               "noise": "rad^2/s"}
_POSITIVE = {"n_windows", "gap_periods", "observe_periods", "steps", "frames_per_period"}
_NONNEG = {"spinup_periods", "relax_periods"}


def _typed(key, val, typ):
    if typ is float:
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {type(val).__name__} {val!r}")
        if not math.isfinite(float(val)) and not (key.endswith("r_max") and val == math.inf):
            raise ConfigError(f"{key}: must be finite, got {val}")
        return float(val)
    if typ is int:
        if isinstance(val, bool) or not isinstance(val, int):
            raise ConfigError(f"{key}: expected an integer, got {type(val).__name__} {val!r}")
        return val
    if not isinstance(val, typ):
        raise ConfigError(f"{key}: expected {typ.__name__}, got {type(val).__name__} {val!r}")
    return val


@dataclasses.dataclass
class Campaign:
    """A validated campaign: resolved tables, parameter specs, data and file locations."""

    name: str
    source: Path
    model: dict
    windows: dict
    data: dict
    observable: dict
    fit: dict
    specs: list
    truth: dict
    out_dir: Path
    text: str


def load_campaign(path, out_dir=None, *, require_data=True) -> Campaign:
    """Read and validate a campaign TOML; raises ConfigError (one line) on any problem.

    require_data=False skips the existence check of the data files (used when generating
    synthetic data for the campaign).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: campaign file not found")
    text = path.read_text(encoding="utf-8")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({str(exc).splitlines()[0]})") from None
    allowed_top = {"name", "model", "params", *_SCHEMA}
    for k in raw:
        if k not in allowed_top:
            raise ConfigError(f"{k}: unknown key; allowed: {', '.join(sorted(allowed_top))}")
    name = _typed("name", raw.get("name", path.stem), str)
    res = {}
    for table, schema in _SCHEMA.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{table}: expected a table [{table}]")
        for k in given:
            if k not in schema:
                raise ConfigError(f"{table}.{k}: unknown key; allowed: {', '.join(schema)}")
        res[table] = {}
        for k, (typ, default) in schema.items():
            if k in given:
                v = _typed(f"{table}.{k}", given[k], typ)
            elif default is None:
                raise ConfigError(f"{table}.{k}: required key missing")
            else:
                v = default
            if k in _POSITIVE and v < 1:
                raise ConfigError(f"{table}.{k}: must be >= 1, got {v}")
            if k in _NONNEG and v < 0:
                raise ConfigError(f"{table}.{k}: must be >= 0, got {v}")
            res[table][k] = v
    if res["windows"]["starts"] not in ("spinup", "seeds"):
        raise ConfigError(f"windows.starts: {res['windows']['starts']!r} unknown; allowed: spinup, seeds")
    if res["data"]["kind"] not in DATA_KINDS:
        raise ConfigError(f"data.kind: {res['data']['kind']!r} unknown; allowed: {', '.join(DATA_KINDS)}")
    track = res["data"]["kind"] == "track"
    if track:
        for table in ("windows", "observable"):
            if table in raw:
                raise ConfigError(f"{table}: not used by data.kind = 'track' (one lone-roller run from the "
                                  "scene's start, observed on the data's sample intervals); remove it")
    if res["observable"]["reduce"] not in ("mean_prediction", "mean_loss"):
        raise ConfigError(f"observable.reduce: {res['observable']['reduce']!r} unknown; "
                          f"allowed: mean_prediction, mean_loss")
    if not res["observable"]["width"] > 0:
        raise ConfigError(f"observable.width: must be > 0 m, got {res['observable']['width']}")
    if res["fit"]["method"] not in METHODS:
        raise ConfigError(f"fit.method: {res['fit']['method']!r} unknown; allowed: {', '.join(METHODS)}")
    for k in ("learning_rate", "clip_norm", "tol"):
        if not res["fit"][k] > 0:
            raise ConfigError(f"fit.{k}: must be > 0, got {res['fit'][k]}")
    for key in ("path", "radial_path", "speed_path"):
        if key != "path" and not res["data"][key]:
            res["data"][key] = None
            continue
        data_path = (path.parent / res["data"][key]).resolve()
        if require_data and not data_path.is_file():
            raise ConfigError(f"data.{key}: file {res['data'][key]!r} not found (looked in {path.parent})")
        res["data"][key] = data_path
    if res["data"]["kind"] != "profile" and (res["data"]["radial_path"] or res["data"]["speed_path"]):
        raise ConfigError("data.radial_path/speed_path: only for kind = 'profile'")
    phi, phi_sig = res["data"]["phi_R"], res["data"]["phi_R_sigma"]
    if math.isfinite(phi) and not -1.0 <= phi <= 1.0:
        raise ConfigError(f"data.phi_R: the rotational order lies in [-1, 1], got {phi}")
    if math.isfinite(phi) and not phi_sig > 0:
        raise ConfigError("data.phi_R_sigma: required (> 0) when data.phi_R is given")
    if math.isfinite(phi_sig) and not math.isfinite(phi):
        raise ConfigError("data.phi_R_sigma: given without data.phi_R")
    if track and math.isfinite(phi):
        raise ConfigError("data.phi_R: not defined for kind = 'track' (a lone roller has no rotational order)")
    # model: keyword arguments of rollers_scene
    model = raw.get("model", {})
    if not isinstance(model, dict):
        raise ConfigError("model: expected a table [model]")
    if track:
        _check_track_model(model)
    sig = inspect.signature(reduced.rollers_scene)
    allowed_model = [p for p in sig.parameters if p not in ("dtype", "n_periods", "record_every")]
    for k, v in ({} if track else model).items():
        if k not in allowed_model:
            raise ConfigError(f"model.{k}: unknown key; allowed: {', '.join(allowed_model)}")
        default = sig.parameters[k].default
        if isinstance(default, bool):
            _typed(f"model.{k}", v, bool)
        elif isinstance(default, int):
            _typed(f"model.{k}", v, int)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"model.{k}: expected a number, got {type(v).__name__} {v!r}")
        if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "seed" and v < 0:
            raise ConfigError(f"model.{k}: must be >= 0, got {v}")
    for k in () if track else ("n", "f", "h0_oe", "radius_um", "moment_emu", "steps_per_period", "n_sub"):
        if k in model and not model[k] > 0:
            raise ConfigError(f"model.{k}: must be > 0, got {model[k]}")
    # params
    params = raw.get("params", {})
    fittable = TRACK_FITTABLE if track else FITTABLE
    if not isinstance(params, dict) or not params:
        raise ConfigError("params: at least one [params.<name>] table is required; "
                          f"fittable: {', '.join(fittable)}")
    specs, truth = [], {}
    for pname, tab in params.items():
        if track and pname in FITTABLE and pname not in TRACK_FITTABLE:
            raise ConfigError(f"params.{pname}: does not enter a lone untrapped roller (data.kind = 'track': "
                              f"no force acts on it); fittable: {', '.join(TRACK_FITTABLE)}")
        if pname not in fittable:
            raise ConfigError(f"params.{pname}: not a fittable parameter; allowed: {', '.join(fittable)}")
        if track and pname in model:
            raise ConfigError(f"params.{pname}: also set in [model]; give a fitted parameter only in [params]")
        if not isinstance(tab, dict):
            raise ConfigError(f"params.{pname}: expected a table with init, transform, ...")
        for k in tab:
            if k not in _PARAM_KEYS:
                raise ConfigError(f"params.{pname}.{k}: unknown key; allowed: {', '.join(_PARAM_KEYS)}")
        if "init" not in tab:
            raise ConfigError(f"params.{pname}.init: required key missing")
        vals = {k: _typed(f"params.{pname}.{k}", v, _PARAM_KEYS[k]) for k, v in tab.items()}
        if pname != "alpha_s" and vals["init"] <= 0 and vals.get("transform", "log") == "log":
            raise ConfigError(f"params.{pname}.init: must be > 0 (a drag coefficient), got {vals['init']}")
        truth[pname] = vals.pop("truth", None)
        specs.append(ParamSpec(name=pname, unit=(TRACK_UNITS if track else PARAM_UNITS)[pname], **vals))
    odir = Path(out_dir) if out_dir else (
        (path.parent / res["output"]["dir"]) if res["output"]["dir"] else path.parent / "out" / name)
    return Campaign(name=name, source=path, model=dict(model), windows=res["windows"],
                    data=res["data"], observable=res["observable"], fit=res["fit"], specs=specs,
                    truth=truth, out_dir=odir, text=text)



_TRACK_MODEL_POSITIVE = ("density_ratio", "lam", "omega_tau", "b0", "rho0", "nu", "radius", "alpha_s")


def _check_track_model(model):
    """Validate the [model] table of a track campaign (keywords of ``lone_roller_scene``)."""
    sig = inspect.signature(lone_roller_scene).parameters
    allowed = [p for p in sig if p not in ("dtype", "n_steps")]
    for k, v in model.items():
        if k not in allowed:
            raise ConfigError(f"model.{k}: unknown key for data.kind = 'track'; allowed: {', '.join(allowed)}")
        if k in ("steps_per_period", "n_sub"):
            if _typed(f"model.{k}", v, int) < 1:
                raise ConfigError(f"model.{k}: must be >= 1, got {v}")
            continue
        _typed(f"model.{k}", v, float)
        if k in _TRACK_MODEL_POSITIVE and not v > 0:
            raise ConfigError(f"model.{k}: must be > 0, got {v}")
        if k == "alpha_r" and v < 0:
            raise ConfigError(f"model.alpha_r: must be > 0 (0 = bulk 8 pi mu a^3), got {v}")
        if k == "tilt" and not 0 < v < 180:
            raise ConfigError(f"model.tilt: must lie strictly between 0 and 180 degrees (the field exerts no "
                              f"torque on a moment along z), got {v}")
    if model.get("density_ratio", 8.9) <= 1.0:
        raise ConfigError("model.density_ratio: must be > 1 (the full model's roller sinks onto the wall)")

