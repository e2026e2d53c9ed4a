"""Campaign TOML: loading and validation (``load_campaign`` -> ``Campaign``).

A campaign TOML (paths relative to the TOML file; every table and key is declared below with
``jaxsph.schema``, see docs/config_reference.md):

  name = "rollers_vortex"                 # optional, default: file stem
  [model]        the reduced rollers scene, with the sweep configs' names and unit syntax:
                 n, f ("40 Hz"), H0 ("50 Oe"; a bare number in Oe), radius ("60 um"),
                 moment ("2e-5 emu"), viscosity, disc_radius, noise, seed, steps_per_period,
                 n_sub; alpha_* here are the values of parameters that are NOT fitted.
                 Read into the keyword arguments of jaxsph.reduced.rollers_scene
                 (``Campaign.model``: radius_um, h0_oe, moment_emu, ...)
  [windows]      starts, spinup_periods (>= 0), n_windows (>= 1), gap_periods (>= 1, spacing
                 of the window starts), relax_periods (>= 0, differentiated but not observed),
                 observe_periods (>= 1), checkpoint (bool: jax.checkpoint per field period)
  [data]         path (CSV profile or PIV file), kind = "profile" | "field" | "track",
                 optional length_unit / velocity_unit (files without units),
                 optional r_min / r_max (profile rows kept),
                 optional phi_R with phi_R_sigma: measured rotational order parameter
                 (signed, counter-clockwise > 0 seen from +z, about the colloids'
                 centre of mass, mean over the observed frames), one more residual
                 (phi_R_model - phi_R)/phi_R_sigma
  [observable]   width (radial soft-bin / kernel width),
                 reduce = "mean_prediction" | "mean_loss", frames_per_period
  [fit]          method = "lbfgs" | "adam", steps, learning_rate, clip_norm, tol, gtol
  [params.NAME]  init, transform = "log" | "bounded" | "identity", lower, upper, scale, truth
                 (optional: the generating value of synthetic data, reported only)
  [output]       dir (default: calibrate/out/<name> next to the TOML's folder)

data.kind = "track" (a lone roller's V(t) and Omega(t), see ``jaxsph.calibration.track``): [model]
holds the keyword arguments of lone_roller_scene instead (full-model scene parameters in scene
units: density_ratio, lam, omega_tau, b0, rho0, nu, radius, tilt, heading, plus alpha_s /
alpha_r when not fitted and the reduced model's steps_per_period, n_sub); [windows] and
[observable] are not used (an error if given), data.radial_path / speed_path / phi_R neither;
fittable: alpha_s, alpha_r.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

from jaxsph import reduced, units
from jaxsph.analysis import piv
from jaxsph import schema as S
from jaxsph.calibration.fit import METHODS, TRANSFORMS, ParamSpec
from jaxsph.calibration.track import DATA_KINDS, TRACK_FITTABLE, TRACK_UNITS, lone_roller_scene
from jaxsph.errors import ConfigError, InputError

FITTABLE = ("alpha_s", "alpha_t", "alpha_r", "kappa", "noise")
PARAM_UNITS = {"alpha_s": "-", "alpha_t": "N s/m", "alpha_r": "N m s", "kappa": "N/m",
               "noise": "rad^2/s"}

_SCENE = inspect.signature(reduced.rollers_scene).parameters
_TRACK = inspect.signature(lone_roller_scene).parameters


def _d(name, params=_SCENE):
    return params[name].default


MODEL = S.Table("model", (
    S.Key("n", "int", _d("n"), "rollers", low=1),
    S.Key("f", "frequency", _d("f"), "field frequency", low=0.0, open_low=True),
    S.Key("H0", "field", units.oe_to_tesla(_d("h0_oe")), "field amplitude (read as B = mu0 H [T])",
          low=0.0, open_low=True),
    S.Key("radius", "length", units.um_to_m(_d("radius_um")), "roller radius", low=0.0, open_low=True),
    S.Key("moment", "moment", units.emu_to_Am2(_d("moment_emu")), "magnetic moment", low=0.0,
          open_low=True),
    S.Key("alpha_s", "float", _d("alpha_s"), "slipping factor (when not fitted)", low=0.0, unit="-"),
    S.Key("viscosity", "viscosity", _d("viscosity"), "fluid viscosity", low=0.0, open_low=True),
    S.Key("alpha_t", "float", None, "translational drag (unset: 6 pi mu a)", low=0.0, unit="N s/m"),
    S.Key("alpha_r", "float", None, "rotational drag (unset: 8 pi mu a^3)", low=0.0, unit="N m s"),
    S.Key("kappa", "float", None, "trap stiffness (unset: from the lens)", low=0.0, unit="N/m"),
    S.Key("noise", "float", _d("noise"), "rotational diffusion of the moments", low=0.0, unit="rad^2/s"),
    S.Key("disc_radius", "length", None, "disc of the initial positions (unset: area fraction 0.1)",
          low=0.0, open_low=True),
    S.Key("seed", "int", _d("seed"), "seed of the initial state (window k of starts = \"seeds\": seed + k)",
          low=0),
    S.Key("steps_per_period", "int", _d("steps_per_period"), "time steps per field period", low=1),
    S.Key("n_sub", "int", _d("n_sub"), "rotational sub-steps per step, a minimum: raised where needed to "
          "resolve the moments' fastest rotation (unset: that number, at least 10)", low=1),
), doc="The reduced rollers scene (data.kind = `profile` or `field`); the names and units of the "
       "sweep configs, read into the keyword arguments of `jaxsph.reduced.rollers_scene`.")
RENAMED = {"model": {"radius_um": "radius", "h0_oe": "H0", "moment_emu": "moment"}}
# [model] key -> (rollers_scene keyword, SI -> lab-unit factor); the other keys pass as they are
_TO_SCENE = {"H0": ("h0_oe", units.TESLA_PER_OE), "radius": ("radius_um", 1e-6),
             "moment": ("moment_emu", units.AM2_PER_EMU)}

TRACK_MODEL = S.Table("model", (
    S.Key("density_ratio", "float", _d("density_ratio", _TRACK), "rho_c / rho0; > 1: the roller sinks "
          "onto the wall", low=1.0, open_low=True),
    S.Key("lam", "float", _d("lam", _TRACK), "Lambda = m B0 / (I w^2)", low=0.0, open_low=True),
    S.Key("omega_tau", "float", _d("omega_tau", _TRACK), "nominal w I / (8 pi mu a^3)", low=0.0,
          open_low=True),
    S.Key("b0", "float", _d("b0", _TRACK), "field amplitude (scene units)", low=0.0, open_low=True),
    S.Key("rho0", "float", _d("rho0", _TRACK), "fluid density (scene units)", low=0.0, open_low=True),
    S.Key("nu", "float", _d("nu", _TRACK), "kinematic viscosity (scene units)", low=0.0, open_low=True),
    S.Key("radius", "float", _d("radius", _TRACK), "roller radius (scene units)", low=0.0, open_low=True),
    S.Key("tilt", "float", _d("tilt", _TRACK), "initial moment's angle from z, strictly between 0 and 180",
          unit="deg"),
    S.Key("heading", "float", _d("heading", _TRACK), "initial moment's azimuth from x", unit="deg"),
    S.Key("alpha_s", "float", _d("alpha_s", _TRACK), "slipping factor (when not fitted)", low=0.0,
          open_low=True),
    S.Key("alpha_r", "float", _d("alpha_r", _TRACK), "rotational drag (when not fitted; 0: bulk "
          "8 pi mu a^3)", low=0.0),
    S.Key("steps_per_period", "int", _d("steps_per_period", _TRACK), "reduced-model steps per period",
          low=1),
    S.Key("n_sub", "int", _d("n_sub", _TRACK), "rotational sub-steps per step, a minimum (as above)", low=1),
), doc="With data.kind = `track` instead: the keyword arguments of "
       "`jaxsph.calibration.lone_roller_scene` (the full model's single-roller scene, scene units).",
   scope=" for data.kind = 'track'")
WINDOWS = S.Table("windows", (
    S.Key("starts", "choice", "spinup", "window starts: one spin-up run, or independent seeds",
          choices=("spinup", "seeds")),
    S.Key("spinup_periods", "int", 20, "field periods before the first window", low=0),
    S.Key("n_windows", "int", 4, "observation windows", low=1),
    S.Key("gap_periods", "int", 2, "spacing of the window starts (periods)", low=1),
    S.Key("relax_periods", "int", 1, "periods differentiated but not observed", low=0),
    S.Key("observe_periods", "int", 4, "observed periods per window", low=1),
    S.Key("checkpoint", "bool", True, "jax.checkpoint per field period"),
), doc="Observation windows (not with data.kind = `track`).")
DATA = S.Table("data", (
    S.Key("path", "str", S.REQUIRED, "data file, relative to the campaign file; kind = `field`: also a glob "
          "(`\"piv/exp_*.txt\"`, sorted naturally) or an array of files and globs (docs/piv.md)"),
    S.Key("kind", "choice", "profile", "what the file holds", choices=tuple(DATA_KINDS)),
    S.Key("radial_path", "str", "", "radial-velocity profile (kind = `profile`)"),
    S.Key("speed_path", "str", "", "mean-speed profile (kind = `profile`)"),
    S.Key("length_unit", "str", "", "length unit of a file without units (`m`, `mm`, `um`, `px`)"),
    S.Key("velocity_unit", "str", "", "velocity unit of a file without units (`m/s`, `mm/s`, `px/frame`, ...)"),
    S.Key("r_min", "length", 0.0, "profile rows kept from", low=0.0),
    S.Key("r_max", "length", math.inf, "profile rows kept up to", low=0.0, high=math.inf),
    S.Key("phi_R", "float", None, "measured rotational order (signed; needs phi_R_sigma)", low=-1.0,
          high=1.0),
    S.Key("phi_R_sigma", "float", None, "uncertainty of phi_R", low=0.0, open_low=True),
    S.Key("format", "choice", "auto", "PIV file format (kind = `field`; auto: detected per file)",
          choices=tuple(piv.FORMATS)),
    S.Key("m_per_px", "float", None, "image scale of pixel units (kind = `field`)", low=0.0, open_low=True,
          unit="m/px"),
    S.Key("dt_frame", "time", None, "time between PIV frames: px/frame units and the frame times of a series "
          "(kind = `field`; or fps)", low=0.0, open_low=True),
    S.Key("fps", "float", None, "frames per second, 1 / dt_frame (kind = `field`)", low=0.0, open_low=True,
          unit="1/s"),
    S.Key("y_axis", "choice", "auto", "y direction of the file's coordinates; `down` (image rows, PIVlab's "
          "default) is turned up on reading, keeping the rotation sense; auto: the format's default "
          "(kind = `field`)", choices=tuple(piv.Y_AXES)),
    S.Key("centre", "floats", "find", "vortex centre [x, y] in the file's own coordinates and length unit, "
          "the origin of the observed field; `find`: located from the vorticity (kind = `field`)",
          accept=("find",)),
    S.Key("accept_interpolated", "bool", False, "keep vectors the PIV tool interpolated or replaced "
          "(kind = `field`)"),
    S.Key("stage", "choice", "auto", "PIVlab .mat stage (auto: smoothed, else filtered, else original)",
          choices=("auto",) + piv.pivlab.STAGES),
    S.Key("snr_min", "float", None, "MatPIV: vectors with a lower signal-to-noise ratio `snr` are invalid",
          low=0.0),
    S.Key("pkh_min", "float", None, "MatPIV: vectors with a lower correlation peak height `pkh` are invalid",
          low=0.0),
), required=True, doc="The measured data.")
FIELD_ONLY = ("format", "m_per_px", "dt_frame", "fps", "y_axis", "centre", "accept_interpolated", "stage",
              "snr_min", "pkh_min")
OBSERVABLE = S.Table("observable", (
    S.Key("width", "length", 50e-6, "radial soft-bin / kernel width", low=0.0, open_low=True),
    S.Key("reduce", "choice", "mean_prediction", "average the windows' predictions or their losses",
          choices=("mean_prediction", "mean_loss")),
    S.Key("frames_per_period", "int", 1, "PIV frames per field period (divides "
          "model.steps_per_period)", low=1),
), doc="How the model is observed (not with data.kind = `track`).")
FIT = S.Table("fit", (
    S.Key("method", "choice", "lbfgs", "optimiser", choices=tuple(METHODS)),
    S.Key("steps", "int", 40, "iterations", low=1),
    S.Key("learning_rate", "float", 0.05, "step size (adam)", low=0.0, open_low=True),
    S.Key("clip_norm", "float", 1.0, "gradient clipping norm", low=0.0, open_low=True),
    S.Key("tol", "float", 1e-9, "converged when the relative loss change stays below this on 3 "
          "iterations (lbfgs)", low=0.0, open_low=True),
    S.Key("gtol", "float", 1e-2, "converged when the loss gradient's norm (unconstrained coordinates: a "
          "unit step is an O(1) change of each parameter) is at most this (0: off)", low=0.0),
), doc="The optimiser.")
PARAM = S.Table("params.NAME", (
    S.Key("init", "float", S.REQUIRED, "start value (physical units)"),
    S.Key("transform", "choice", "log", "log: x = exp(z); bounded: between lower and upper; "
          "identity: x = scale z", choices=tuple(TRANSFORMS)),
    S.Key("lower", "float", None, "lower bound (transform = `bounded`)"),
    S.Key("upper", "float", None, "upper bound (transform = `bounded`)"),
    S.Key("scale", "float", None, "scale of `identity` (unset: abs(init) or 1)"),
    S.Key("truth", "float", None, "generating value of synthetic data (reported only)"),
), doc="One table per fitted parameter; NAME one of " + ", ".join(f"`{p}`" for p in FITTABLE)
       + " (data.kind = `track`: " + ", ".join(f"`{p}`" for p in TRACK_FITTABLE) + ").")
OUTPUT = S.Table("output", (
    S.Key("dir", "str", "", "output folder, relative to the campaign file (unset: out/<name>)"),
), doc="Where the results go (`--out` overrides).")
TOP_KEYS = (S.Key("name", "str", None, "campaign name (unset: the file's stem)"),)
# as check_document sees them: [model] and [params] depend on data.kind, checked after
TABLES = (S.Table("model", open=True), WINDOWS, DATA, OBSERVABLE, FIT, S.Table("params", open=True),
          OUTPUT)
REFERENCE_TABLES = (MODEL, TRACK_MODEL, WINDOWS, DATA, OBSERVABLE, FIT, PARAM, OUTPUT)


def _lab(si, factor):
    """The lab-unit value x with x * factor == si exactly (so the scene's own conversion
    gives back the SI value read from the file)."""
    x = si / factor
    for cand in (round(x, 12), x, math.nextafter(x, math.inf), math.nextafter(x, -math.inf)):
        if cand * factor == si:
            return cand
    return x


def scene_kwargs(model: dict) -> dict:
    """The validated [model] values given (SI) -> keyword arguments of reduced.rollers_scene."""
    out = {}
    for k, v in model.items():
        if k in _TO_SCENE:
            name, factor = _TO_SCENE[k]
            out[name] = _lab(v, factor)
        else:
            out[k] = v
    return out


@dataclasses.dataclass
class Campaign:
    """A validated campaign: resolved tables, parameter specs, data and file locations.

    model: the [model] keys given, as keyword arguments of the scene builder
    (``reduced.rollers_scene``: radius_um, h0_oe, moment_emu, ...; data.kind = "track":
    ``lone_roller_scene``); the builder's defaults stand for the others.
    """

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


def load_campaign(path, out_dir=None, *, require_data=True, overrides=()) -> Campaign:
    """Read and validate a campaign TOML; raises ConfigError (one line) on any problem.

    require_data=False skips the existence check of the data files (used when generating
    synthetic data for the campaign).
    """
    path = Path(path)
    raw, text = S.read_toml(path, "campaign", overrides)  # overrides: --set TABLE.KEY=VALUE items
    files = _take_path_list(raw)
    doc = S.check_document(raw, TABLES, top_keys=TOP_KEYS)
    name = doc["name"] if doc["name"] is not None else path.stem
    res = {t: doc[t] for t in ("windows", "data", "observable", "fit", "output")}
    track = res["data"]["kind"] == "track"
    if track:
        for table in ("windows", "observable"):
            if table in raw:
                raise ConfigError(f"{table}: not used by data.kind = 'track' (one lone-roller run from the "
                                  "scene's start, observed on the data's sample intervals); remove it")
    _check_data(res["data"], raw.get("data", {}), files, path, require_data)
    if res["data"]["kind"] != "profile" and (res["data"]["radial_path"] or res["data"]["speed_path"]):
        raise ConfigError("data.radial_path/speed_path: only for kind = 'profile'")
    phi, phi_sig = res["data"]["phi_R"], res["data"]["phi_R_sigma"]
    if phi is not None and phi_sig is None:
        raise ConfigError("data.phi_R_sigma: required (> 0) when data.phi_R is given")
    if phi_sig is not None and phi is None:
        raise ConfigError("data.phi_R_sigma: given without data.phi_R")
    if track and phi is not None:
        raise ConfigError("data.phi_R: not defined for kind = 'track' (a lone roller has no rotational order)")
    # unset phi_R is NaN for the forward model
    res["data"]["phi_R"] = math.nan if phi is None else phi
    res["data"]["phi_R_sigma"] = math.nan if phi_sig is None else phi_sig
    # model: given keys only (the scene builder's defaults stand for the others)
    given = raw.get("model", {})
    table = TRACK_MODEL if track else MODEL
    checked = S.check_table(table, given, renamed=None if track else RENAMED["model"])
    model = {k: checked[k] for k in given}
    if track:
        _check_track_model(model)
    else:
        model = scene_kwargs(model)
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
            raise ConfigError(f"params.{pname}: must be a table [params.{pname}] with init, transform, ...")
        vals = S.check_table(dataclasses.replace(PARAM, name=f"params.{pname}"), tab)
        if pname != "alpha_s" and vals["init"] <= 0 and vals["transform"] == "log":
            raise ConfigError(f"params.{pname}.init: must be > 0 (a drag coefficient), got {vals['init']}")
        truth[pname] = vals.pop("truth")
        specs.append(ParamSpec(name=pname, unit=(TRACK_UNITS if track else PARAM_UNITS)[pname], **vals))
    odir = Path(out_dir) if out_dir else (
        (path.parent / res["output"]["dir"]) if res["output"]["dir"] else path.parent / "out" / name)
    return Campaign(name=name, source=path, model=dict(model), windows=res["windows"],
                    data=res["data"], observable=res["observable"], fit=res["fit"], specs=specs,
                    truth=truth, out_dir=odir, text=text)



def _check_track_model(model):
    """Cross-key rules of the [model] table of a track campaign (types and bounds: TRACK_MODEL)."""
    tilt = model.get("tilt")
    if tilt is not None and not 0 < tilt < 180:
        raise ConfigError(f"model.tilt: must lie strictly between 0 and 180 degrees (the field exerts no "
                          f"torque on a moment along z), got {tilt}")


def _take_path_list(raw):
    """data.path as an array (kind = "field": files and globs) taken out for the schema check,
    which sees its first entry; returns the array or None."""
    data = raw.get("data")
    if not isinstance(data, dict) or not isinstance(data.get("path"), list):
        return None
    items = data["path"]
    if not items or not all(isinstance(i, str) and i for i in items):
        raise ConfigError(f"data.path: must be a file name, a glob or a non-empty array of them, got {items!r}")
    data["path"] = items[0]
    return items


def _check_data(data, given, files, path, require_data):
    """Resolve the data files (relative to the campaign file) and the field-only keys."""
    field = data["kind"] == "field"
    if not field:
        extra = [k for k in FIELD_ONLY if k in given]
        if extra or files is not None:
            key = extra[0] if extra else "path"
            raise ConfigError(f"data.{key}: only for kind = 'field' (PIV vector fields)"
                              + ("; give one file" if key == "path" else ""))
    centre = data["centre"]
    if field and centre != "find" and len(centre) != 2:
        raise ConfigError(f"data.centre: must be [x, y] (two numbers, the file's length unit) or \"find\", "
                          f"got {centre!r}")
    if data["dt_frame"] is not None and data["fps"] is not None:
        raise ConfigError("data.dt_frame / data.fps: give one of them (dt_frame = 1 / fps)")
    for key in ("path", "radial_path", "speed_path"):
        if key != "path" and not data[key]:
            data[key] = None
            continue
        if key == "path" and field:
            items = files if files is not None else [data["path"]]
            resolved = [str((path.parent / i).resolve()) if not Path(i).is_absolute() else i for i in items]
            if require_data:
                try:
                    piv.expand_paths(resolved)
                except InputError as exc:
                    raise ConfigError(f"data.path: {exc} (looked in {path.parent})") from None
            data[key] = resolved if files is not None or any(c in items[0] for c in "*?[") else Path(resolved[0])
            continue
        data_path = (path.parent / data[key]).resolve()
        if require_data:  # missing, a directory, a device or an empty file: one message each
            S.check_input_file(data_path, f"data.{key}", shown=data[key], folder=path.parent)
        data[key] = data_path
