"""Calibration: fit model parameters to PIV observables by gradient descent.

Pieces (model-agnostic; the campaign builder at the bottom ties them to the reduced model):

* ``ParamSpec`` -- one fitted parameter with its start value and a transform to an
  unconstrained variable z: ``log`` (x = exp z, x > 0), ``bounded`` (x = lo + (hi - lo)
  sigmoid z) or ``identity`` (x = scale z). The optimiser moves z, the model sees x, so
  drag coefficients stay positive and a slip factor stays inside its bounds.
* ``fit`` -- minimises a scalar loss of the physical parameters with optax: Adam with
  global-norm gradient clipping (``optax.chain(optax.clip_by_global_norm(c),
  optax.adam(lr))``) or L-BFGS (``optax.lbfgs`` with its zoom line search), chosen per
  campaign. L-BFGS converges in far fewer iterations on the smooth, low-dimensional
  least-squares losses of a calibration; Adam + clipping is the robust choice when the loss
  is noisy (chaotic windows, few samples).
* ``gauss_newton`` -- standard errors from the Jacobian J of the weighted residuals with
  respect to the physical parameters at the optimum: Cov = s^2 (J^T J)^-1 with s^2 = 1 when
  the data carry sigma (residuals are then (model - data)/sigma) and s^2 = RSS / (n - p)
  (the residual variance) when they do not.
* ``save_result`` -- HDF5 (h5py) + PNG (matplotlib, Agg) written atomically: each file is
  written under a temporary name in the target directory and renamed when complete, so a
  crash never leaves a file that looks finished.

Strategy for chaotic dynamics
-----------------------------
Many-roller dynamics are chaotic: the gradient of a long-horizon loss w.r.t. parameters
grows exponentially with the horizon and stops carrying information. We therefore

1. **spin up once** from the initial condition to a statistically steady state, at the start
   parameters and outside the gradient (``jax.lax.stop_gradient``); the vortex forms here;
2. branch an **ensemble of W short windows** from that state (perturbed by independent
   rotational-noise realisations / small position jitter, or taken from successive
   snapshots of the spin-up), ``jax.vmap``-ed over the window axis;
3. in every window, run a **relaxation segment** (differentiated, not observed) long enough
   for the fast variables (spin, velocity) to adapt to the current parameters, then an
   **observation segment** over which the observable (V(r), PIV-grid field, ...) is
   time-averaged;
4. **average the loss over windows** (the default reduction ``mean_loss``: the mean over
   windows of the per-window weighted squared residuals) -- or, with ``mean_prediction``,
   compare the window-averaged observable with the data; the standard errors always use the
   window-averaged observable, so the W windows are not counted as W copies of the data;
5. **clip gradients** (Adam) or rely on the line search (L-BFGS) so a rare exploding window
   does not throw the iterate away;
6. bound memory with ``jax.checkpoint`` over chunks of the rollout (``checkpoint_chunk``
   steps per chunk): reverse mode stores one state per chunk and recomputes inside it.

Windows must be shorter than the time over which nearby trajectories decorrelate for the
gradient to be informative, and numerous enough that the window average of the observable
has a small variance compared with the data noise. Measured on the reduced roller model
(commit f1389cb): with one-field-period windows the loss Jacobian agrees with 5 %
finite differences to ~1e-3; with five-period windows it disagrees by 40-2400 % (the tangent
dynamics of the driven moments explode), so the bundled campaign uses one-period windows.

Caveat of the spin-up: window starts come from a spin-up at the *start* parameters. An
observable set by slow collective structure (e.g. the radial density of a vortex) then
keeps the memory of the wrong parameters; such campaigns need a relaxation segment longer
than that structure's relaxation time, or a second spin-up at the fitted values and a
refit. ``windows.starts = "seeds"`` instead starts every window from an independent
initial condition (scene seeds), which is the protocol of repeated experiments started
from random configurations, and what the bundled campaign and the twin tests use.

Targets: the radial profiles V_theta(r), V_r(r), |v|(r) (kind "profile") or a PIV field
(kind "field"), optionally plus the rotational order parameter phi_R of the colloids
(``[data] phi_R``, ``phi_R_sigma``): the model's phi_R is the signed
observables.rotational_order about each frame's centre of mass, averaged over the observed
frames and the windows, and adds one residual (phi_R_model - phi_R)/phi_R_sigma to the loss
and to the Gauss-Newton Jacobian (reported in ``FitResult.extra``). Kind "track" fits a lone
roller's V(t) and Omega(t) (e.g. from the full SPH model, calibrate/roller_full_model.toml) with
the reduced model's lone roller; no windows (``TRACK_DOC``).

Non-finite runs: a NaN/Inf loss or gradient stops ``fit`` and a non-finite Gauss-Newton
Jacobian stops ``gauss_newton`` with a ``FloatingPointError`` naming the iteration and the
parameters; ``jaxsph calibrate`` prints it as one line and exits with status 3.

CLI: ``jaxsph calibrate calibrate/<name>.toml [--out DIR]`` (``add_arguments``, ``main``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxsph.errors import ConfigError

__all__ = ["ParamSpec", "FitResult", "fit", "gauss_newton", "save_result", "plot_result",
           "weighted_residuals", "add_arguments", "main", "Track", "read_track", "write_track",
           "lone_roller_scene"]

TRANSFORMS = ("log", "bounded", "identity")
METHODS = ("lbfgs", "adam")


# --------------------------------------------------------------------------- parameters

@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """A fitted parameter: name, start value (physical units), transform and bounds.

    transform "log": x = exp(z), needs init > 0. "bounded": x = lower + (upper - lower) *
    sigmoid(z), needs lower < init < upper. "identity": x = scale * z (scale defaults to
    |init| or 1). ``unit`` is only used in printed output.
    """

    name: str
    init: float
    transform: str = "log"
    lower: Optional[float] = None
    upper: Optional[float] = None
    scale: Optional[float] = None
    unit: str = ""

    def __post_init__(self):
        key = f"params.{self.name}"
        if self.transform not in TRANSFORMS:
            raise ConfigError(f"{key}.transform: {self.transform!r} unknown; allowed: {', '.join(TRANSFORMS)}")
        if not math.isfinite(self.init):
            raise ConfigError(f"{key}.init: must be a finite number, got {self.init}")
        if self.transform == "log" and not self.init > 0:
            raise ConfigError(f"{key}.init: a log-transformed parameter must be > 0, got {self.init}")
        if self.transform == "bounded":
            if self.lower is None or self.upper is None:
                raise ConfigError(f"{key}: transform 'bounded' needs lower and upper")
            if not self.lower < self.init < self.upper:
                raise ConfigError(f"{key}.init: must lie strictly between lower={self.lower} and "
                                  f"upper={self.upper}, got {self.init}")

    def _scale(self):
        return self.scale if self.scale else (abs(self.init) or 1.0)

    def to_z(self, x):
        """Physical value -> unconstrained variable."""
        if self.transform == "log":
            return jnp.log(x)
        if self.transform == "bounded":
            s = (x - self.lower) / (self.upper - self.lower)
            return jnp.log(s) - jnp.log1p(-s)
        return x / self._scale()

    def from_z(self, z):
        """Unconstrained variable -> physical value (differentiable)."""
        if self.transform == "log":
            return jnp.exp(z)
        if self.transform == "bounded":
            return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(z)
        return z * self._scale()


def to_physical(specs: Sequence[ParamSpec], z):
    """Vector z (p,) -> dict {name: physical scalar}."""
    return {s.name: s.from_z(z[i]) for i, s in enumerate(specs)}


def to_unconstrained(specs: Sequence[ParamSpec], values: dict, dtype=None):
    dtype = dtype or jnp.zeros(()).dtype
    return jnp.stack([jnp.asarray(s.to_z(jnp.asarray(values[s.name], dtype)), dtype) for s in specs])


# --------------------------------------------------------------------------- residuals, loss

def weighted_residuals(pred, data, sigma=None, mask=None):
    """(pred - data) / sigma with invalid entries (mask False or NaN data) set to 0.

    NaN data are replaced *before* the subtraction (double where) so gradients stay finite.
    Returns (r, n_valid).
    """
    data = jnp.asarray(data)
    ok = jnp.isfinite(data)
    if mask is not None:
        ok = ok & jnp.asarray(mask, bool)
    d = jnp.where(ok, data, 0.0)
    r = pred - d
    if sigma is not None:
        s = jnp.where(ok, jnp.asarray(sigma), 1.0)
        r = r / s
    return jnp.where(ok, r, 0.0), ok.sum()


# --------------------------------------------------------------------------- optimisation

@dataclasses.dataclass
class FitResult:
    """Outcome of a calibration.

    names: parameter names; values, stderr: fitted physical values and Gauss-Newton standard
    errors (same order); cov: (p, p) covariance; init: start values; loss_history: loss per
    iteration (first entry: the start); chi2_red: RSS / (n - p) at the optimum (with sigma
    given, ~1 for a consistent fit); n_data: residual count; sigma_given: whether data
    carried sigma; wall_s: seconds spent in the optimiser (incl. compilation).
    """

    names: list
    values: np.ndarray
    stderr: np.ndarray
    cov: np.ndarray
    init: np.ndarray
    loss_history: np.ndarray
    chi2_red: float
    n_data: int
    sigma_given: bool
    method: str
    converged: bool
    wall_s: float
    units: list = dataclasses.field(default_factory=list)
    extra: dict = dataclasses.field(default_factory=dict)

    def as_dict(self):
        return {n: (float(v), float(e)) for n, v, e in zip(self.names, self.values, self.stderr)}

    def summary(self) -> str:
        lines = [f"{'parameter':>12s} {'fitted':>14s} {'std.err':>12s} {'start':>14s}"]
        for n, v, e, i, u in zip(self.names, self.values, self.stderr, self.init,
                                 self.units or [""] * len(self.names)):
            lines.append(f"{n:>12s} {v:14.6g} {e:12.3g} {i:14.6g}  {u}")
        lines.append(f"chi2/dof = {self.chi2_red:.4g} (n = {self.n_data}, sigma "
                     f"{'given' if self.sigma_given else 'not given: errors scaled by residual variance'}); "
                     f"{self.method}, {len(self.loss_history) - 1} iterations, "
                     f"{'converged' if self.converged else 'NOT converged'}")
        return "\n".join(lines)


def make_optimizer(method: str, *, learning_rate=0.05, clip_norm=1.0, memory_size=10):
    if method == "adam":
        return optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(learning_rate))
    if method == "lbfgs":
        return optax.lbfgs(memory_size=memory_size)
    raise ConfigError(f"fit.method: {method!r} unknown; allowed: {', '.join(METHODS)}")


def fit(loss_of_params: Callable[[dict], jax.Array], specs: Sequence[ParamSpec], *,
        method="lbfgs", steps=50, learning_rate=0.05, clip_norm=1.0, tol=1e-9,
        progress=True, desc="calibrate"):
    """Minimise ``loss_of_params(dict of physical params) -> scalar`` over ``specs``.

    Returns (values dict of physical floats, loss history (np array, first = start),
    converged flag). Stops when the relative loss decrease over an iteration is below
    ``tol`` on three consecutive iterations (L-BFGS; in float32 the loss stops changing at
    ~1e-7 relative), or after ``steps``.
    """
    from tqdm.auto import tqdm

    specs = list(specs)
    z0 = to_unconstrained(specs, {s.name: s.init for s in specs})
    f = lambda z: loss_of_params(to_physical(specs, z))
    opt = make_optimizer(method, learning_rate=learning_rate, clip_norm=clip_norm)
    # optax.lbfgs's initial state holds weakly typed scalars, the state the step returns strongly
    # typed ones: without this cast the jitted step is compiled twice (the model once per
    # compilation, 24 s of the bundled campaign's 119 s on one core)
    state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.result_type(x)), opt.init(z0))
    if method == "lbfgs":
        vg = optax.value_and_grad_from_state(f)

        @jax.jit
        def step(z, state):
            v, g = vg(z, state=state)
            upd, state = opt.update(g, state, z, value=v, grad=g, value_fn=f)
            return optax.apply_updates(z, upd), state, v, g
    else:
        vg = jax.value_and_grad(f)

        @jax.jit
        def step(z, state):
            v, g = vg(z)
            upd, state = opt.update(g, state, z)
            return optax.apply_updates(z, upd), state, v, g

    z, hist, converged, stall = z0, [], False, 0
    bar = tqdm(total=steps, desc=desc, disable=not progress, file=sys.stderr, leave=True)
    best = (np.inf, z0)
    for it in range(steps):
        z_new, state, v, g = step(z, state)
        v = float(v)
        g_ok = bool(np.all(np.isfinite(np.asarray(g))))
        if not np.isfinite(v) or not g_ok:
            bar.close()
            what = f"loss became {v}" if not np.isfinite(v) else f"gradient became non-finite (loss {v:.4g})"
            raise FloatingPointError(
                f"{what} at iteration {it}, parameters "
                f"{ {k: float(f'{float(x):.6g}') for k, x in to_physical(specs, z).items()} }: the model "
                "overflowed or produced NaN there (float32 range, an unstable time step, or a window "
                "long enough for the chaotic gradient to explode); try shorter windows, tighter "
                "bounds or --x64")
        hist.append(v)
        if v < best[0]:
            best = (v, z)
        gn = float(jnp.linalg.norm(g))
        bar.set_postfix(loss=f"{v:.4g}", gnorm=f"{gn:.2g}")
        bar.update(1)
        z = z_new
        if len(hist) >= 2 and method == "lbfgs":
            rel = abs(hist[-2] - hist[-1]) / max(abs(hist[-2]), 1e-300)
            stall = stall + 1 if rel < tol else 0
            if stall >= 3 or gn == 0.0:
                converged = True
                break
    bar.close()
    v_end = float(step(z, state)[2])  # the loss at z, from the step already compiled
    hist.append(v_end)
    if v_end > best[0]:  # Adam may end above its best iterate
        z, v_end = best[1], best[0]
    if method == "adam":
        converged = len(hist) > 3 and abs(hist[-2] - hist[-1]) <= 1e-3 * abs(hist[0])
    values = {k: float(x) for k, x in to_physical(specs, z).items()}
    return values, np.asarray(hist), converged


def gauss_newton(residual_of_params: Callable[[dict], jax.Array], specs: Sequence[ParamSpec],
                 values: dict, *, sigma_given: bool, n_valid: Optional[int] = None):
    """Gauss-Newton (Fisher) covariance at ``values`` from the residual Jacobian.

    residual_of_params(dict) -> (n,) weighted residuals (zeros where data are invalid).
    Returns (stderr (p,), cov (p, p), chi2_red). With sigma_given the covariance is
    (J^T J)^-1, else it is scaled by s^2 = RSS / (n - p).
    """
    names = [s.name for s in specs]
    r, J, _ = residual_jacobian(lambda p: (residual_of_params(p), None), names)(values)
    return gauss_newton_from(r, J, names, values, sigma_given=sigma_given, n_valid=n_valid)


def residual_jacobian(residual_and_aux: Callable[[dict], tuple], names: Sequence[str]):
    """Compiled ``values -> (r (n,), J (n, p), aux)`` (numpy) of ``residual_and_aux(dict) -> (r, aux)``.

    One forward-mode pass (``jax.jacfwd``, p tangents) gives the residuals, their Jacobian
    with respect to the physical parameters ``names`` and the auxiliary output (e.g. the
    model's prediction), so a campaign compiles its model once for all three.
    """
    names = list(names)

    def g(x):
        r, aux = residual_and_aux({n: x[i] for i, n in enumerate(names)})
        return r, (r, aux)

    jac = jax.jit(jax.jacfwd(g, has_aux=True))

    def run(values):
        x = jnp.stack([jnp.asarray(values[n], jnp.zeros(()).dtype) for n in names])
        J, (r, aux) = jac(x)
        return np.asarray(r, float), np.asarray(J, float), jax.tree_util.tree_map(np.asarray, aux)

    return run


def gauss_newton_from(r, J, names, values, *, sigma_given: bool, n_valid: Optional[int] = None):
    """``gauss_newton`` from residuals r (n,) and their Jacobian J (n, p) at ``values``."""
    names = list(names)
    x = np.array([float(values[n]) for n in names])
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
        bad = [n for i, n in enumerate(names) if not np.all(np.isfinite(J[:, i]))]
        raise FloatingPointError(f"Gauss-Newton: non-finite {'residuals' if not np.all(np.isfinite(r)) else 'Jacobian'}"
                                 f" at the fitted values{' (columns ' + ', '.join(bad) + ')' if bad else ''}; "
                                 "no standard errors")
    n = int(n_valid) if n_valid is not None else r.size
    p = len(names)
    rss = float(r @ r)
    chi2_red = rss / max(n - p, 1)
    # column scaling keeps J^T J well conditioned when parameters differ by many decades
    sc = np.where(np.abs(x) > 0, np.abs(x), 1.0)
    Js = J * sc[None, :]
    try:
        cov_s = np.linalg.inv(Js.T @ Js)
    except np.linalg.LinAlgError:
        cov_s = np.full((p, p), np.inf)
    cov = cov_s * sc[:, None] * sc[None, :]
    if not sigma_given:
        cov = cov * chi2_red
    stderr = np.sqrt(np.clip(np.diag(cov), 0, None))
    return stderr, cov, chi2_red, J


# --------------------------------------------------------------------------- output

def _atomic(path: Path):
    path = Path(path)
    return path.with_name(f".{path.name}.partial{os.getpid()}")


def save_result(out_dir, result: FitResult, curves: dict, *, campaign: str, config_text: str = ""):
    """Write ``result.h5`` and ``model_vs_data.png`` into out_dir, each atomically.

    curves: {"x": (n,), "data": (n,), "sigma": (n,) or None, "model_init": (n,),
    "model_fit": (n,), "xlabel": str, "ylabel": str, "x_scale": float, "y_scale": float}
    (arrays in SI; the scales convert to the plotted units).
    Returns (h5 path, png path).
    """
    import h5py

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h5p, pngp = out / "result.h5", out / "model_vs_data.png"
    tmp = _atomic(h5p)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["campaign"] = campaign
            f.attrs["method"] = result.method
            f.attrs["converged"] = bool(result.converged)
            f.attrs["chi2_red"] = result.chi2_red
            f.attrs["n_data"] = result.n_data
            f.attrs["sigma_given"] = bool(result.sigma_given)
            f.attrs["wall_s"] = result.wall_s
            f.attrs["config"] = config_text
            f.create_dataset("names", data=np.array(result.names, dtype=h5py.string_dtype()))
            f.create_dataset("units", data=np.array(result.units or [""] * len(result.names),
                                                    dtype=h5py.string_dtype()))
            f["values"] = result.values
            f["stderr"] = result.stderr
            f["cov"] = result.cov
            f["init"] = result.init
            f["loss_history"] = result.loss_history
            g = f.create_group("curves")
            for k in ("x", "data", "sigma", "model_init", "model_fit"):
                if curves.get(k) is not None:
                    g[k] = np.asarray(curves[k], float)
            for k, v in result.extra.items():
                f.attrs[f"extra_{k}"] = v
        os.replace(tmp, h5p)
    finally:
        if tmp.exists():
            tmp.unlink()
    plot_result(pngp, result, curves)
    return h5p, pngp


def plot_result(path, result: FitResult, curves: dict):
    """Model vs data (left) and loss history (right), written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    xs, ys = curves.get("x_scale", 1.0), curves.get("y_scale", 1.0)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    x = np.asarray(curves["x"]) * xs
    segs = curves.get("segments") or [("", slice(0, x.size))]
    for k, (lab, sl) in enumerate(segs):
        tag = f" {lab}" if lab else ""
        d = np.asarray(curves["data"])[sl] * ys
        if curves.get("sigma") is not None:
            a.errorbar(x[sl], d, yerr=np.asarray(curves["sigma"])[sl] * ys, fmt="o", ms=3,
                       color=f"C{k}", label=f"data{tag}")
        else:
            a.plot(x[sl], d, "o", ms=3, color=f"C{k}", label=f"data{tag}")
        if curves.get("model_init") is not None:
            a.plot(x[sl], np.asarray(curves["model_init"])[sl] * ys, ":", color=f"C{k}",
                   label="model, start" if k == len(segs) - 1 else None)
        a.plot(x[sl], np.asarray(curves["model_fit"])[sl] * ys, "-", color=f"C{k}",
               label=f"model, fitted{tag}")
    a.set_xlabel(curves.get("xlabel", "x"))
    a.set_ylabel(curves.get("ylabel", "y"))
    txt = "\n".join(f"{n} = {v:.4g} ± {e:.2g}" for n, v, e in zip(result.names, result.values, result.stderr))
    a.legend(fontsize=8)
    b.semilogy(np.arange(len(result.loss_history)), np.maximum(result.loss_history, 1e-300), "-o", ms=3)
    # the fitted values go on the loss panel, top right (the loss falls from the top left), so
    # that they cannot cover the data or the legend of the left panel
    b.text(0.98, 0.98, txt, transform=b.transAxes, ha="right", va="top", fontsize=8,
           bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
    b.set_xlabel("iteration")
    b.set_ylabel("loss")
    fig.tight_layout()
    tmp = _atomic(Path(path))
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return Path(path)


# =========================================================================== campaigns
#
# A campaign TOML (paths relative to the TOML file):
#
#   name = "rollers_vortex"                 # optional, default: file stem
#   [model]        keyword arguments of jaxsph.reduced.rollers_scene (lab units: f [Hz],
#                  h0_oe [Oe], radius_um, moment_emu, ...); alpha_* here are the values of
#                  parameters that are NOT fitted
#   [windows]      spinup_periods (>= 0), n_windows (>= 1), gap_periods (>= 1, spacing of the
#                  window starts), relax_periods (>= 0, differentiated but not observed),
#                  observe_periods (>= 1), checkpoint (bool: jax.checkpoint per field period)
#   [data]         path (CSV profile or PIV file), kind = "profile" | "field",
#                  optional length_unit / velocity_unit (files without units),
#                  optional r_min / r_max [m] (profile rows kept),
#                  optional phi_R with phi_R_sigma: measured rotational order parameter
#                  (signed, counter-clockwise > 0 seen from +z, about the colloids'
#                  centre of mass, mean over the observed frames), one more residual
#                  (phi_R_model - phi_R)/phi_R_sigma
#   [observable]   width [m] (radial soft-bin / kernel width),
#                  reduce = "mean_prediction" | "mean_loss"
#   [fit]          method = "lbfgs" | "adam", steps, learning_rate, clip_norm, tol
#   [params.NAME]  init, transform = "log" | "bounded" | "identity", lower, upper, truth
#                  (optional: the generating value of synthetic data, reported only)
#   [output]       dir (default: calibrate/out/<name> next to the TOML's folder)
#
# data.kind = "track" (a lone roller's V(t) and Omega(t), see TRACK_DOC): [model] holds the keyword
# arguments of lone_roller_scene instead (full-model scene parameters: density_ratio, lam,
# omega_tau, b0, rho0, nu, radius, tilt, heading, plus alpha_s / alpha_r when not fitted and the
# reduced model's steps_per_period, n_sub); [windows] and [observable] are not used (an error if
# given), data.radial_path / speed_path / phi_R neither; fittable: alpha_s, alpha_r.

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
    import inspect

    from jaxsph import reduced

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


# --------------------------------------------------------------------------- forward model

COMPONENTS = ("v_theta", "v_r", "speed")  # profile components: data.path, radial_path, speed_path


def _window_starts(state0, params, static, spinup_periods, n_windows, gap_periods):
    """Spin up once, then take ``n_windows`` states ``gap_periods`` apart (no gradient)."""
    from jaxsph import reduced

    spp = static.steps_per_period
    state = state0
    if spinup_periods > 0:
        st = dataclasses.replace(static, n_steps=spinup_periods * spp, record_every=spinup_periods * spp,
                                 checkpoint=False)
        state, _ = reduced.simulate_jit(state, params, st)
    keys = jax.random.split(jax.random.fold_in(state.key, 7), n_windows)
    if n_windows == 1:
        frames = jax.tree_util.tree_map(lambda a: a[None], (state.r, state.u, state.omega, state.t))
    else:
        st = dataclasses.replace(static, n_steps=(n_windows - 1) * gap_periods * spp,
                                 record_every=gap_periods * spp, checkpoint=False)
        _, tr = reduced.simulate_jit(state, params, st)
        cat = lambda a, b: jnp.concatenate([a[None], b], 0)
        frames = (cat(state.r, tr.r), cat(state.u, tr.u), cat(state.omega, tr.omega), cat(state.t, tr.t))
    r, u, om, t = jax.lax.stop_gradient(frames)
    return reduced.RollerState(r=r, u=u, omega=om, t=t, key=keys)


def radial_profiles(r, v, r_eval: dict, width):
    """Soft-binned radial profiles of particles about each frame's centre of mass.

    r, v: (T, N, 2) [m], [m/s]; r_eval: {component: radii (K,)}, components v_theta
    (azimuthal velocity), v_r (radial velocity, + outwards) and speed (|v|). Returns the
    concatenation of the requested profiles in COMPONENTS order [m/s].
    """
    cm = r.mean(axis=1, keepdims=True)
    d = r - cm
    rad = jnp.sqrt(jnp.sum(d**2, -1) + 1e-30)
    comp = {"v_theta": (-d[..., 1] * v[..., 0] + d[..., 0] * v[..., 1]) / rad,
            "v_r": (d[..., 0] * v[..., 0] + d[..., 1] * v[..., 1]) / rad,
            "speed": jnp.sqrt(jnp.sum(v**2, -1) + 1e-30)}
    out = []
    for c in COMPONENTS:
        if c not in r_eval:
            continue
        g = jnp.exp(-0.5 * ((rad.reshape(-1)[:, None] - r_eval[c][None, :]) / width) ** 2)
        out.append((g * comp[c].reshape(-1)[:, None]).sum(0) / (g.sum(0) + 1e-30))
    return jnp.concatenate(out)


class Forward:
    """Model observable of a campaign as a function of the fitted parameters.

    ``predict_windows(theta) -> (W, n)`` per-window predictions; ``predict(theta)`` their
    mean. theta: {name: scalar} physical values; the other parameters are those of the
    scene. The window start states are computed once (spin-up at ``spin_params``, default
    the start values) and carry no gradient.
    """

    def __init__(self, camp: Campaign, data, *, spin_params=None, dtype=None):
        from jaxsph import reduced

        self.camp = camp
        w = camp.windows
        state0, params, static = reduced.rollers_scene(**camp.model, dtype=dtype)
        self.base_params = params
        spp = static.steps_per_period
        fpp = camp.observable["frames_per_period"]
        if spp % fpp:
            raise ConfigError(f"observable.frames_per_period: {fpp} must divide model.steps_per_period = {spp}")
        sp = self.params(spin_params or {s.name: s.init for s in camp.specs})
        if w["starts"] == "spinup":
            self.starts = _window_starts(state0, sp, static, w["spinup_periods"], w["n_windows"],
                                         w["gap_periods"])
        else:  # independent initial conditions: scene seeds seed, seed + 1, ...
            seed0 = camp.model.get("seed", 0)
            states = [state0] + [reduced.rollers_scene(**{**camp.model, "seed": seed0 + k}, dtype=dtype)[0]
                                 for k in range(1, w["n_windows"])]
            if w["spinup_periods"] > 0:
                states = [_window_starts(s0, sp, static, w["spinup_periods"], 1, 1) for s0 in states]
                states = [jax.tree_util.tree_map(lambda a: a[0], s0) for s0 in states]
            self.starts = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *states)
        n_per = w["relax_periods"] + w["observe_periods"]
        fits_noise = any(s.name == "noise" for s in camp.specs)
        self.static = dataclasses.replace(static, n_steps=n_per * spp, record_every=spp // fpp,
                                          checkpoint=bool(w["checkpoint"]),
                                          # nested per-step remat keeping only the Cholesky factor:
                                          # 10.0 vs 14.1 ms a gradient step at N = 220 (ReducedStatic)
                                          checkpoint_steps=bool(w["checkpoint"]),
                                          rotational_noise=static.rotational_noise or fits_noise)
        self.n_relax = w["relax_periods"] * fpp
        self.kind = camp.data["kind"]
        self.width = camp.observable["width"]
        self.with_phi_r = math.isfinite(camp.data["phi_R"])
        dt = params.f.dtype
        if self.kind == "profile":
            self.r_eval = {c: jnp.asarray(prof.r, dt) for c, prof in data.items()}
        else:
            self.gx, self.gy = jnp.asarray(data.x, dt), jnp.asarray(data.y, dt)

    def params(self, theta):
        p = self.base_params
        return p._replace(**{k: jnp.asarray(v, p.f.dtype) for k, v in theta.items()})

    def observe(self, traj):
        from jaxsph.analysis import observe as ob

        from jaxsph.analysis import observables

        r = traj.r[self.n_relax:]
        v = traj.v[self.n_relax:]
        if self.kind == "profile":
            out = radial_profiles(r, v, self.r_eval, self.width)
        else:  # PIV-grid field about the colloids' centre of mass of each frame
            cm = r.mean(axis=1, keepdims=True)
            u, vv, wgt = jax.vmap(lambda p, q: ob.grid_average(p, q, self.gx, self.gy, self.width))(r - cm, v)
            ut, vt, _ = ob.time_average_grid(u, vv, wgt)
            out = jnp.concatenate([ut.reshape(-1), vt.reshape(-1)])
        if self.with_phi_r:  # signed rotational order, mean over the observed frames (last entry)
            out = jnp.concatenate([out, jnp.mean(observables.rotational_order(r, v))[None]])
        return out

    def predict_windows(self, theta):
        from jaxsph import reduced

        p = self.params(theta)
        run = lambda s: self.observe(reduced.simulate(s, p, self.static)[1])
        return jax.vmap(run)(self.starts)

    def predict(self, theta):
        return self.predict_windows(theta).mean(0)


def data_vectors(camp: Campaign, data):
    """(target (n,), sigma (n,) or None, mask (n,)) of the campaign's data, SI."""
    if camp.data["kind"] == "profile":
        profs = [data[c] for c in COMPONENTS if c in data]
        target = np.concatenate([p.V for p in profs])
        given = [p.sigma is not None for p in profs]
        if any(given) and not all(given):
            raise ConfigError("data: either all profile files carry sigma or none does")
        sig = np.concatenate([p.sigma for p in profs]) if all(given) else None
        return target, sig, np.isfinite(target)
    from jaxsph.analysis.piv import time_average

    mu, mv, n, su, sv = time_average(data)
    target = np.concatenate([mu.ravel(), mv.ravel()])
    sig = np.concatenate([su.ravel(), sv.ravel()]) if data.n_frames >= 2 else None
    mask = np.isfinite(target)
    if sig is not None:
        mask &= np.isfinite(sig) & (sig > 0)
    return target, sig, mask


def load_data(camp: Campaign):
    """Profiles {component: RadialProfile} (kind profile) or a PIVField (kind field)."""
    from jaxsph.analysis import piv

    d = camp.data
    units = {k: d[k] for k in ("length_unit", "velocity_unit") if d[k]}
    if d["kind"] == "field":
        return piv.read_field(d["path"], **units)
    out = {}
    for comp, key in zip(COMPONENTS, ("path", "radial_path", "speed_path")):
        if d[key] is None:
            continue
        prof = piv.read_profile(d[key], **units)
        keep = (prof.r >= d["r_min"]) & (prof.r <= d["r_max"])
        if not keep.any():
            raise ConfigError(f"data.r_min/r_max: no row of {d[key].name} with {d['r_min']} <= r <= {d['r_max']} m")
        out[comp] = piv.RadialProfile(prof.r[keep], prof.V[keep],
                                      None if prof.sigma is None else prof.sigma[keep],
                                      prof.source, prof.meta)
    return out


class _WeightedData:
    """Data vector, mask and sigma of a problem, and its weighted residuals (``self.forward``
    supplies ``predict``)."""

    def _set_targets(self, target, sigma, mask, dtype):
        """Store the data vector (NaN-free: masked entries zeroed), its mask and sigma."""
        self.target = jnp.asarray(np.where(mask, target, 0.0), dtype)
        self.mask = jnp.asarray(mask)
        self.sigma = jnp.asarray(sigma, dtype)
        self.n_valid = int(mask.sum())

    def residuals(self, theta):
        """Weighted residuals of the model's observable against the data (n,)."""
        return self.residuals_and_prediction(theta)[0]

    def residuals_and_prediction(self, theta):
        """(weighted residuals (n,), the model's observable (n,))."""
        pred = self.forward.predict(theta)
        r, _ = weighted_residuals(pred, self.target, self.sigma, self.mask)
        return r, pred


class Problem(_WeightedData):
    """Loss and residuals of a campaign (jit-able functions of the fitted parameters)."""

    def __init__(self, camp: Campaign, data=None, *, dtype=None, spin_params=None):
        self.camp = camp
        self.data = load_data(camp) if data is None else data
        self.forward = Forward(camp, self.data, dtype=dtype, spin_params=spin_params)
        target, sigma, mask = data_vectors(camp, self.data)
        dt = self.forward.base_params.f.dtype
        self.n_profile = target.size  # entries of the profile / field part
        self.sigma_given = sigma is not None
        # without sigma, residuals are divided by the rms of the data so the loss is O(1)
        # (the Gauss-Newton errors are then scaled by the residual variance)
        scale = 1.0 if self.sigma_given else float(np.sqrt(np.mean(target[mask] ** 2)))
        sigma = np.where(mask, sigma, 1.0) if self.sigma_given else np.full(target.shape, scale)
        if self.forward.with_phi_r:  # one more residual, always with its own sigma
            target = np.append(target, camp.data["phi_R"])
            sigma = np.append(sigma, camp.data["phi_R_sigma"])
            mask = np.append(mask, True)
        self._set_targets(target, sigma, mask, dt)


    def loss(self, theta):
        """Mean squared weighted residual; ``mean_loss`` averages it over windows."""
        if self.camp.observable["reduce"] == "mean_loss":
            pw = self.forward.predict_windows(theta)
            rw = jax.vmap(lambda p: weighted_residuals(p, self.target, self.sigma, self.mask)[0])(pw)
            return jnp.mean(jnp.sum(rw**2, axis=1)) / self.n_valid
        r = self.residuals(theta)
        return jnp.sum(r**2) / self.n_valid


def run_campaign(camp: Campaign, *, progress=True, data=None, dtype=None) -> tuple:
    """Fit a campaign; returns (FitResult, curves dict for plotting)."""
    t0 = time.perf_counter()
    prob = (TrackProblem if camp.data["kind"] == "track" else Problem)(camp, data, dtype=dtype)
    f = camp.fit
    values, hist, converged = fit(prob.loss, camp.specs, method=f["method"], steps=f["steps"],
                                  learning_rate=f["learning_rate"], clip_norm=f["clip_norm"],
                                  tol=f["tol"], progress=progress, desc=f"calibrate {camp.name}")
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
                    units=[s.unit for s in camp.specs])
    if camp.data["kind"] == "track":
        res.extra.update(prob.forward.summary(values, dict(zip(names, stderr)), pred_fit, prob))
    if prob.forward.with_phi_r:
        res.extra.update(phi_R_data=camp.data["phi_R"], phi_R_sigma=camp.data["phi_R_sigma"],
                         phi_R_fit=float(pred_fit[-1]), phi_R_start=float(pred_init[-1]))
    return res, _curves(camp, prob, pred_init, pred_fit)


def _curves(camp, prob, pred_init, pred_fit):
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
                "ylabel": "V [length/time], Omega [1/time] (model units)", "x_scale": 1.0, "y_scale": 1.0}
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
            "y_scale": 1e3}


# --------------------------------------------------------------------------- kind "track"

TRACK_DOC = """Data kind "track": a lone roller's rolling speed V(t) and angular velocity Omega(t).

The data file (CSV, '#' comment lines first, then a header row) has one row per sample interval:

    t0, t1       interval start and end (model time unit; t = 0 is the scene's start)
    V            displacement of the roller's centre over the interval / its duration, along
                 the rolling direction e = Omega_mean x z / |Omega_mean x z|
    Omega        interval mean of the angular velocity about the rolling axis
                 Omega_mean / |Omega_mean|
    V_sigma, Omega_sigma   optional (both or neither), > 0 where the value is finite

Omega_mean is the mean angular velocity over the whole sampled window (first t0 to last t1);
each model is projected on its own axis, so a heading that differs between data and model
does not enter. NaN (or an empty field) in V or Omega excludes that entry, so V and Omega may
be sampled on different intervals (calibrate/data/full_single_roller_track.csv: V per field
period, Omega on eighths of it; make_full_model_data.py says why). Intervals must lie in
t >= 0 and have t1 > t0; rows are ordered by t0 (non-decreasing); intervals may overlap.

Model: ``lone_roller_scene`` -- the reduced model's equations (``jaxsph.reduced``) for one
roller, no trap, no noise, no neighbours, with the parameters of the full model's
``scenes.roller_cases.single_roller`` in the same (any consistent) units: radius a, inertia
I = 2/5 M a^2 and moment m from (density_ratio, lam, omega_tau, b0, rho0, nu) by
``roller_cases.drive_parameters`` (the same function that sets the full scene's drive), field
b0 sin(2 pi f t) z, moment starting ``tilt`` degrees from z towards azimuth ``heading``, at rest.
Its equations are then I dOmega/dt = m u x B - alpha_r Omega, dr/dt = alpha_s a Omega x z: no
force acts, so alpha_t (and kappa) do not enter, and V = alpha_s a Omega holds sample by sample;
alpha_r sets the shape (phase lag, peak rate) of Omega(t) within a period, whose mean is locked
at one turn per period. The model is run from t = 0 to the last t1 with ``steps_per_period``
steps a period, recording every step; interval quantities are differences of the position and
of the cumulative trapezoid integral of Omega, interpolated linearly to t0 and t1.

Residuals: (model - data) / sigma for V and Omega (sigma from the file; without sigma
columns, each quantity is divided by the rms of its data and the standard errors are scaled
by the residual variance).
"""

TRACK_FITTABLE = ("alpha_s", "alpha_r")
TRACK_UNITS = {"alpha_s": "-", "alpha_r": "torque x time (model units)"}
TRACK_COLUMNS = ("t0", "t1", "V", "Omega")
DATA_KINDS = ("profile", "field", "track")


@dataclasses.dataclass
class Track:
    """A lone roller's sampled track (see TRACK_DOC): arrays (K,), sigmas (K,) or None."""

    t0: np.ndarray
    t1: np.ndarray
    V: np.ndarray
    Omega: np.ndarray
    V_sigma: Optional[np.ndarray]
    Omega_sigma: Optional[np.ndarray]
    source: str = ""
    meta: list = dataclasses.field(default_factory=list)


def read_track(path) -> Track:
    """Read a track CSV (TRACK_DOC); a malformed file is a one-line ConfigError."""
    import csv

    path = Path(path)
    name = path.name
    if not path.is_file():
        raise ConfigError(f"data.path: track file {str(path)!r} not found")
    meta, rows = [], []
    with open(path, newline="", encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("#"):
                meta.append(line[1:].strip())
                continue
            if line.strip():
                rows.append(line)
    if not rows:
        raise ConfigError(f"data.path: track file {name} has no header row (needs columns {', '.join(TRACK_COLUMNS)})")
    table = list(csv.reader(rows))
    head = [h.strip() for h in table[0]]
    missing = [c for c in TRACK_COLUMNS if c not in head]
    if missing:
        raise ConfigError(f"data.path: track file {name} lacks column(s) {', '.join(missing)}; needs "
                          f"{', '.join(TRACK_COLUMNS)} (optional V_sigma, Omega_sigma), has {', '.join(head)}")
    has = [c in head for c in ("V_sigma", "Omega_sigma")]
    if any(has) and not all(has):
        raise ConfigError(f"data.path: track file {name} has only one of V_sigma, Omega_sigma; give both or neither")
    body = table[1:]
    if not body:
        raise ConfigError(f"data.path: track file {name} has a header but no data rows")
    cols = {}
    for j, h in enumerate(head):
        vals = []
        for i, row in enumerate(body):
            if len(row) != len(head):
                raise ConfigError(f"data.path: track file {name} row {i + 1} has {len(row)} fields, "
                                  f"the header {len(head)}")
            try:
                vals.append(float(row[j]) if row[j].strip() else math.nan)
            except ValueError:
                raise ConfigError(f"data.path: track file {name} row {i + 1}, column {h}: "
                                  f"{row[j].strip()!r} is not a number") from None
        cols[h] = np.asarray(vals, float)
    t0, t1 = cols["t0"], cols["t1"]
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise ConfigError(f"data.path: track file {name}: t0 and t1 must be finite on every row")
    if t0[0] < 0:
        raise ConfigError(f"data.path: track file {name}: t0 = {t0[0]:g} < 0 (t = 0 is the scene's start)")
    bad = np.flatnonzero(t1 <= t0)
    if bad.size:
        raise ConfigError(f"data.path: track file {name} row {bad[0] + 1}: time does not increase "
                          f"(t1 = {t1[bad[0]]:g} <= t0 = {t0[bad[0]]:g})")
    bad = np.flatnonzero(t0[1:] < t0[:-1])
    if bad.size:
        raise ConfigError(f"data.path: track file {name} row {bad[0] + 2}: time does not increase "
                          f"(t0 = {t0[bad[0] + 1]:g} before the previous row's t0 = {t0[bad[0]]:g}; "
                          "order the rows by t0)")
    for c in ("V", "Omega"):
        if not np.any(np.isfinite(cols[c])):
            raise ConfigError(f"data.path: track file {name}: column {c} has no finite value")
    sig = {}
    for c in ("V", "Omega"):
        s = cols.get(f"{c}_sigma")
        if s is not None:
            use = np.isfinite(cols[c])
            if not np.all(np.isfinite(s[use]) & (s[use] > 0)):
                raise ConfigError(f"data.path: track file {name}: {c}_sigma must be finite and > 0 where {c} is given")
        sig[c] = s
    return Track(t0, t1, cols["V"], cols["Omega"], sig["V"], sig["Omega"], str(path), meta)


def write_track(path, track: Track, header=()):
    """Write a Track as CSV (the format ``read_track`` reads)."""
    with open(path, "w", encoding="utf-8") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        sig = track.V_sigma is not None
        fh.write("t0,t1,V,Omega" + (",V_sigma,Omega_sigma" if sig else "") + "\n")
        for k in range(track.t0.size):
            row = [track.t0[k], track.t1[k], track.V[k], track.Omega[k]]
            row += [track.V_sigma[k], track.Omega_sigma[k]] if sig else []
            fh.write(",".join(f"{x:.9g}" for x in row) + "\n")
    return Path(path)


def lone_roller_scene(*, density_ratio=8.9, lam=2.0, omega_tau=3.0, b0=1.0, rho0=1.0, nu=1.0, radius=1.0,
                      tilt=45.0, heading=30.0, alpha_s=0.3, alpha_r=0.0, steps_per_period=160, n_sub=10,
                      n_steps=1, dtype=None):
    """The reduced model's lone, untrapped roller with the full model's single-roller parameters.

    Same arguments (and units) as ``scenes.roller_cases.single_roller``'s drive: the field
    frequency f, moment m = lam I w^2 / b0 and inertia I = 2/5 M a^2, M = density_ratio rho0
    4/3 pi a^3, come from ``roller_cases.drive_parameters`` (nominal w tau with the bulk drag
    8 pi mu a^3, mu = rho0 nu). alpha_r = 0 means that bulk drag. The moment starts ``tilt``
    degrees from z towards azimuth ``heading`` (degrees from x), Omega = 0 at t = 0. alpha_t is
    set to 6 pi mu a but does not enter (no force on a lone roller without trap).
    Returns (RollerState, ReducedParams, ReducedStatic) with record_every = 1.
    """
    from jaxsph import reduced
    from jaxsph.scenes import roller_cases

    mu = rho0 * nu
    drv = roller_cases.drive_parameters(density_ratio=density_ratio, lam=lam, omega_tau=omega_tau, b0=b0,
                                        rho0=rho0, nu=nu, a=radius)
    params = reduced.make_params(alpha_s=alpha_s, alpha_t=6 * math.pi * mu * radius,
                                 alpha_r=alpha_r or 8 * math.pi * mu * radius**3, f=drv["freq"], b0=b0,
                                 moment=drv["moment"], radius=radius, mass=drv["mass"], inertia=drv["inertia"],
                                 kappa=0.0, noise=0.0, dtype=dtype)
    dt_ = params.f.dtype
    th, ph = math.radians(tilt), math.radians(heading)
    u0 = [[math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)]]
    state = reduced.RollerState(r=jnp.zeros((1, 2), dt_), u=jnp.asarray(u0, dt_), omega=jnp.zeros((1, 3), dt_),
                                t=jnp.zeros((), dt_), key=jax.random.PRNGKey(0))
    static = reduced.ReducedStatic(kind="rollers", n=1, n_steps=n_steps, steps_per_period=steps_per_period,
                                   record_every=1, n_sub=n_sub, rotational_noise=False)
    return state, params, static


_TRACK_MODEL_POSITIVE = ("density_ratio", "lam", "omega_tau", "b0", "rho0", "nu", "radius", "alpha_s")


def _check_track_model(model):
    import inspect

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


class TrackForward:
    """The lone reduced roller observed on a Track's sample intervals (``predict(theta)``: (2K,))."""

    with_phi_r = False

    def __init__(self, camp: Campaign, track: Track, *, dtype=None):
        import inspect

        from jaxsph import reduced

        self.camp = camp
        kw = {k: v for k, v in camp.model.items()}
        state0, params, static = lone_roller_scene(**kw, dtype=dtype)
        self.state0, self.base_params = state0, params
        defaults = {k: p.default for k, p in inspect.signature(lone_roller_scene).parameters.items()}
        self.geom = {**defaults, **kw}
        S = static.steps_per_period
        self.period = 1.0 / float(params.f)
        dt = self.period / S
        n_steps = int(math.ceil(float(track.t1.max()) / dt - 1e-9)) + 1
        if float(np.min(track.t1 - track.t0)) < 2 * dt:
            raise ConfigError(f"model.steps_per_period = {S}: too coarse for the data's shortest sample interval "
                              f"({float(np.min(track.t1 - track.t0)):.4g}, under 2 model steps of {dt:.4g})")
        self.static = dataclasses.replace(static, n_steps=n_steps, record_every=1)

        def interp(t):
            s = np.asarray(t, float) / dt
            i = np.minimum(np.floor(s).astype(int), n_steps - 1)
            return i, s - i

        self.i0, self.w0 = interp(track.t0)
        self.i1, self.w1 = interp(track.t1)
        self.ia, self.wa = interp([track.t0.min()])
        self.ib, self.wb = interp([track.t1.max()])
        dt_ = params.f.dtype
        self.dur = jnp.asarray(track.t1 - track.t0, dt_)
        self.dt = dt
        self._reduced = reduced

    def params(self, theta):
        p = self.base_params
        return p._replace(**{k: jnp.asarray(v, p.f.dtype) for k, v in theta.items()})

    def observe(self, traj):
        """(V (K,), Omega (K,)) on the sample intervals from a per-step trajectory."""
        s0 = self.state0
        r = jnp.concatenate([s0.r[:1], traj.r[:, 0]], 0)  # (n + 1, 2), index k = time k dt
        om = jnp.concatenate([s0.omega[:1], traj.omega[:, 0]], 0)
        cum = jnp.concatenate([jnp.zeros((1, 3), om.dtype),
                               jnp.cumsum(0.5 * (om[1:] + om[:-1]), axis=0) * self.dt], 0)
        at = lambda x, i, w: (1.0 - w)[:, None] * x[i] + w[:, None] * x[i + 1]
        ax = at(cum, self.ib, self.wb)[0] - at(cum, self.ia, self.wa)[0]
        axis = ax / jnp.sqrt(jnp.sum(ax**2) + 1e-30)
        e = jnp.cross(axis, jnp.array([0.0, 0.0, 1.0], axis.dtype))[:2]
        e = e / jnp.sqrt(jnp.sum(e**2) + 1e-30)
        V = (at(r, self.i1, self.w1) - at(r, self.i0, self.w0)) @ e / self.dur
        Om = (at(cum, self.i1, self.w1) - at(cum, self.i0, self.w0)) @ axis / self.dur
        return V, Om

    def predict(self, theta):
        _, traj = self._reduced.simulate(self.state0, self.params(theta), self.static)
        V, Om = self.observe(traj)
        return jnp.concatenate([V, Om])

    def summary(self, values, stderr, pred_fit, prob):
        """Derived numbers of a track fit (FitResult.extra)."""
        g = self.geom
        a, mu = g["radius"], g["rho0"] * g["nu"]
        bulk = 8 * math.pi * mu * a**3
        w = 2 * math.pi / self.period
        k = prob.data.t0.size
        d, m = prob.data, np.asarray(pred_fit)
        dur = d.t1 - d.t0
        okv, oko = np.isfinite(d.V), np.isfinite(d.Omega)
        mean = lambda x, ok: float(np.sum((x * dur)[ok]) / np.sum(dur[ok]))
        out = dict(alpha_r_bulk=bulk, slip_data=mean(d.V, okv) / (mean(d.Omega, oko) * a),
                   slip_model=mean(m[:k], okv) / (mean(m[k:], oko) * a),
                   omega_over_w_data=mean(d.Omega, oko) / w, omega_over_w_model=mean(m[k:], oko) / w,
                   alpha_r_over_bulk=float(values.get("alpha_r", self.base_params.alpha_r)) / bulk,
                   alpha_r_over_bulk_err=float(stderr.get("alpha_r", 0.0)) / bulk)
        return out


class TrackProblem(_WeightedData):
    """Loss and residuals of a track campaign (same interface as ``Problem``)."""

    def __init__(self, camp: Campaign, data=None, *, dtype=None, spin_params=None):
        self.camp = camp
        self.data = read_track(camp.data["path"]) if data is None else data
        self.forward = TrackForward(camp, self.data, dtype=dtype)
        d = self.data
        target = np.concatenate([d.V, d.Omega])
        mask = np.isfinite(target)
        self.sigma_given = d.V_sigma is not None
        if self.sigma_given:
            sigma = np.concatenate([d.V_sigma, d.Omega_sigma])
        else:  # each quantity scaled by the rms of its data (errors then scaled by the residual variance)
            rms = lambda x: float(np.sqrt(np.nanmean(x**2))) or 1.0
            sigma = np.concatenate([np.full(d.V.size, rms(d.V)), np.full(d.Omega.size, rms(d.Omega))])
        sigma = np.where(mask, sigma, 1.0)
        dt = self.forward.base_params.f.dtype
        self.n_profile = target.size
        self._set_targets(target, sigma, mask, dt)


    def loss(self, theta):
        r = self.residuals(theta)
        return jnp.sum(r**2) / self.n_valid


# --------------------------------------------------------------------------- CLI

def add_arguments(parser):
    parser.add_argument("campaign", help="campaign TOML, e.g. calibrate/rollers_vortex.toml")
    parser.add_argument("--out", default=None, help="output directory (default: [output].dir or "
                                                    "calibrate/out/<name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args) -> int:
    camp = load_campaign(args.campaign, out_dir=args.out)
    t0 = time.perf_counter()
    print(f"jaxsph calibrate: campaign {camp.name!r}, data {camp.data['path']}, fitting "
          f"{', '.join(s.name for s in camp.specs)} with {camp.fit['method']}", flush=True)
    res, curves = run_campaign(camp, progress=not args.no_progress)
    h5p, pngp = save_result(camp.out_dir, res, curves, campaign=camp.name, config_text=camp.text)
    print(res.summary())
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
