"""Calibration: fit reduced-model parameters to PIV observables by gradient descent.

    jaxsph calibrate calibrate/<name>.toml [--out DIR] [--set TABLE.KEY=VALUE] [--dry-run] [--quiet]

A campaign TOML (``campaign``) names the data, the model scene, the fitted parameters and
the optimiser. ``run_campaign`` builds the forward model (``forward``: reduced rollers over
short windows, observed as radial profiles, a PIV field and optionally the rotational order
phi_R; or ``track``: a lone roller's V(t), Omega(t) against a full-model track), minimises the
weighted least-squares loss with optax (``fit``: L-BFGS or clipped Adam over transformed
parameters) and computes Gauss-Newton standard errors; ``save_result`` (``output``) writes
``result.h5`` and ``model_vs_data.png``.

Modules: ``campaign`` (TOML schema, ``load_campaign``), ``fit`` (``ParamSpec``, ``fit``,
``gauss_newton``, ``FitResult``), ``forward`` (``Forward``, ``Problem``, ``load_data``),
``track`` (``Track``, ``read_track``, ``write_track``, ``lone_roller_scene``, ``TrackProblem``),
``output`` (``save_result``, ``plot_result``).

Non-finite runs: a NaN/Inf loss or gradient stops ``fit``, a non-finite Gauss-Newton Jacobian
stops ``gauss_newton``, each with a ``FloatingPointError`` naming the iteration and the
parameters; ``jaxsph calibrate`` prints it as one line and exits with status 3.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jaxsph.calibration.campaign import FITTABLE, PARAM_UNITS, Campaign, load_campaign
from jaxsph.calibration.fit import (METHODS, TRANSFORMS, FitResult, ParamSpec, fit, gauss_newton,
                                    gauss_newton_from, make_optimizer, residual_jacobian, to_physical,
                                    to_unconstrained, weighted_residuals)
from jaxsph.calibration.forward import COMPONENTS, Forward, Problem, data_vectors, load_data
from jaxsph.calibration.output import plot_result, save_result
from jaxsph.calibration.track import (DATA_KINDS, TRACK_COLUMNS, TRACK_DOC, TRACK_FITTABLE, TRACK_UNITS, Track,
                                      TrackForward, TrackProblem, lone_roller_scene, read_track, write_track)
from jaxsph.errors import ConfigError

__all__ = ["COMPONENTS", "Campaign", "ConfigError", "DATA_KINDS", "FITTABLE", "FitResult", "Forward", "METHODS",
           "PARAM_UNITS", "ParamSpec", "Problem", "TRACK_COLUMNS", "TRACK_DOC", "TRACK_FITTABLE", "TRACK_UNITS",
           "TRANSFORMS", "Track", "TrackForward", "TrackProblem", "add_arguments", "data_vectors", "fit",
           "gauss_newton", "gauss_newton_from", "load_campaign", "load_data", "lone_roller_scene", "main",
           "make_optimizer", "plot_result", "read_track", "residual_jacobian", "run_campaign",
           "save_result", "to_physical", "to_unconstrained", "weighted_residuals", "write_track"]


def run_campaign(camp: Campaign, *, progress=True, data=None, dtype=None) -> tuple:
    """Fit a campaign; returns (FitResult, curves dict for plotting)."""
    t0 = time.perf_counter()
    prob = (TrackProblem if camp.data["kind"] == "track" else Problem)(camp, data, dtype=dtype)
    f = camp.fit
    trace = fit(prob.loss, camp.specs, method=f["method"], steps=f["steps"],
                learning_rate=f["learning_rate"], clip_norm=f["clip_norm"], tol=f["tol"],
                gtol=f["gtol"], progress=progress, desc=f"calibrate {camp.name}")
    values, hist, converged = trace.values, trace.loss_history, trace.converged
    names = [s.name for s in camp.specs]
    # residuals, Jacobian and prediction at the fit, and the prediction at the start values,
    # from one compiled forward-mode function
    jac = residual_jacobian(prob.residuals_and_prediction, names)
    r, J, pred_fit = jac(values)
    stderr, cov, chi2, _ = gauss_newton_from(r, J, names, values, sigma_given=prob.sigma_given,
                                             n_valid=prob.n_valid)
    pred_init = jac({s.name: s.init for s in camp.specs})[2]
    wall = time.perf_counter() - t0
    res = FitResult(names=names, values=np.array([values[n] for n in names]), stderr=stderr,
                    cov=cov, init=np.array([s.init for s in camp.specs]), loss_history=hist,
                    chi2_red=chi2, n_data=prob.n_valid, sigma_given=prob.sigma_given,
                    method=f["method"], converged=converged, wall_s=wall,
                    units=[s.unit for s in camp.specs],
                    extra={"stop_reason": trace.reason, "n_sub": prob.forward.static.n_sub,
                           "n_sub_given": prob.forward.n_sub_given})
    if camp.data["kind"] == "track":
        res.extra.update(prob.forward.summary(values, dict(zip(names, stderr)), pred_fit, prob))
    if prob.forward.with_phi_r:
        res.extra.update(phi_R_data=camp.data["phi_R"], phi_R_sigma=camp.data["phi_R_sigma"],
                         phi_R_fit=float(pred_fit[-1]), phi_R_start=float(pred_init[-1]))
    return res, _curves(camp, prob, pred_init, pred_fit)


def _curves(camp, prob, pred_init, pred_fit):
    """The plotted curves of ``save_result``: data, model at the start and at the fit (SI)."""
    k = prob.n_profile  # the phi_R entry (if any) is reported in FitResult.extra, not plotted
    pred_init, pred_fit = pred_init[:k], pred_fit[:k]
    m = np.asarray(prob.mask)[:k]
    segments = None
    if camp.data["kind"] == "track":
        tr = prob.data
        n = tr.t0.size
        x = np.concatenate([0.5 * (tr.t0 + tr.t1)] * 2)
        lab = np.repeat([0, 1], n)[m]
        return {"segments": [("V", np.flatnonzero(lab == 0)), ("Omega", np.flatnonzero(lab == 1))],
                "x": x[m], "data": np.asarray(prob.target)[:k][m],
                "sigma": np.asarray(prob.sigma)[:k][m] if prob.sigma_given else None,
                "model_init": pred_init[m], "model_fit": pred_fit[m],
                "xlabel": "t (interval mid-point) [model time unit]",
                "ylabel": "V [length/time], Omega [1/time] (model units)", "x_scale": 1.0, "y_scale": 1.0,
                "x_units": "model time unit",
                "y_units": "V rows: model length unit/model time unit; Omega rows: rad/model time unit"}
    if camp.data["kind"] == "profile":
        comps = [c for c in COMPONENTS if c in prob.data]
        rs = np.concatenate([prob.data[c].r for c in comps])
        x, xl = rs, "r [mm]"
        lab = np.concatenate([np.full(prob.data[c].r.size, i) for i, c in enumerate(comps)])[m]
        segments = [(c, np.flatnonzero(lab == i)) for i, c in enumerate(comps)]
    else:
        x, xl = np.arange(m.size, dtype=float), "PIV vector index (u then v)"
    return {"segments": segments, "x": x[m], "data": np.asarray(prob.target)[:k][m],
            "sigma": np.asarray(prob.sigma)[:k][m] if prob.sigma_given else None,
            "model_init": pred_init[m], "model_fit": pred_fit[m], "xlabel": xl,
            "ylabel": "velocity [mm/s]", "x_scale": 1e3 if camp.data["kind"] == "profile" else 1.0,
            "y_scale": 1e3, "x_units": "m" if camp.data["kind"] == "profile" else "1", "y_units": "m/s"}


def add_arguments(parser):
    """Arguments of ``jaxsph calibrate``."""
    parser.add_argument("campaign", help="campaign TOML, e.g. calibrate/rollers_vortex.toml")
    parser.add_argument("--out", default=None, help="output directory (default: [output].dir, else "
                                                    "out/<name> beside the campaign file)")
    parser.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                        help="override a campaign key (repeatable; VALUE in TOML syntax), e.g. --set fit.steps=5")
    parser.add_argument("--dry-run", action="store_true",
                        help="check the campaign and its data files, print what would be fitted; fit nothing")
    # the former name of the global --quiet
    parser.add_argument("--no-progress", dest="quiet", action="store_true", default=argparse.SUPPRESS,
                        help="the same as --quiet")


def main(args) -> int:
    """``jaxsph calibrate``: load, fit, print the summary, write the result files."""
    camp = load_campaign(args.campaign, out_dir=args.out, overrides=args.set)
    quiet = getattr(args, "quiet", False)
    t0 = time.perf_counter()
    if args.dry_run:
        f = camp.fit
        print(f"jaxsph calibrate: campaign {camp.name!r} ({camp.source}), data {camp.data['kind']} from "
              f"{camp.data['path']}; would fit {', '.join(s.name for s in camp.specs)} with {f['method']} "
              f"(at most {f['steps']} iterations) into {camp.out_dir}")
        print(f"  model: {camp.model or 'the scene builder defaults'}; windows: {camp.windows or '-'}")
        for sp in camp.specs:
            bounds = "" if sp.transform != "bounded" else f" in [{sp.lower:g}, {sp.upper:g}]"
            print(f"  {sp.name}: start {sp.init:g} {sp.unit}, {sp.transform}{bounds}")
        print(f"  fit: {f}")
        return 0
    from jaxsph import resources

    resources.check_output_folder(camp.out_dir)
    if not quiet:
        print(f"jaxsph calibrate: campaign {camp.name!r}, data {camp.data['path']}, fitting "
              f"{', '.join(s.name for s in camp.specs)} with {camp.fit['method']}", flush=True)
    res, curves = run_campaign(camp, progress=not quiet)
    h5p, pngp = save_result(camp.out_dir, res, curves, campaign=camp.name, config_text=camp.text)
    print(res.summary())
    if res.extra["n_sub"] > res.extra["n_sub_given"]:
        print(f"  model.n_sub = {res.extra['n_sub_given']} was raised to {res.extra['n_sub']}: the rotational "
              f"sub-step must resolve the moments' fastest rotation (jaxsph.reduced.required_n_sub)")
    if "phi_R_data" in res.extra:
        e = res.extra
        print(f"  phi_R: data {e['phi_R_data']:+.4f} +- {e['phi_R_sigma']:.3g}, model start "
              f"{e['phi_R_start']:+.4f}, fitted {e['phi_R_fit']:+.4f}")
    if camp.data["kind"] == "track":
        e = res.extra
        print(f"  track: alpha_r / alpha_r,bulk (8 pi mu a^3) = {e['alpha_r_over_bulk']:.4g} +- "
              f"{e['alpha_r_over_bulk_err']:.2g}; window-mean V/(Omega a): data {e['slip_data']:.4f}, "
              f"fitted model {e['slip_model']:.4f}; Omega/w: data {e['omega_over_w_data']:.4f}, "
              f"fitted model {e['omega_over_w_model']:.4f}")
    if any(v is not None for v in camp.truth.values()):
        for n, v, e in zip(res.names, res.values, res.stderr):
            tr = camp.truth.get(n)
            if tr is not None:
                print(f"  {n}: truth {tr:.6g}, error {100 * (v - tr) / tr:+.2f} % "
                      f"({(v - tr) / e if e > 0 else float('inf'):+.2f} std.err)")
    print(f"wrote {h5p} and {pngp} ({time.perf_counter() - t0:.1f} s)")
    return 0
