"""Fitting machinery: parameter transforms, weighted residuals, the optax loop, standard errors.

* ``ParamSpec`` -- one fitted parameter with its start value and a transform to an
  unconstrained variable z: ``log`` (x = exp z, x > 0), ``bounded`` (x = lo + (hi - lo)
  sigmoid z) or ``identity`` (x = scale z). The optimiser moves z, the model sees x.
* ``fit`` -- minimises a scalar loss of the physical parameters with optax: L-BFGS
  (``optax.lbfgs``, zoom line search; for smooth low-dimensional least squares) or Adam with
  global-norm gradient clipping (robust when the loss is noisy).
* ``gauss_newton`` / ``gauss_newton_from`` -- standard errors from the Jacobian J of the
  weighted residuals at the optimum: Cov = s^2 (J^T J)^-1, s^2 = 1 when the data carry sigma,
  else s^2 = RSS / (n - p).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Callable, NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from jaxsph.errors import ConfigError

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
    """dict {name: physical value} -> vector z (p,) in the order of ``specs``."""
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
                     f"{'converged' if self.converged else 'NOT converged'}"
                     + (f" ({self.extra['stop_reason']})" if self.extra.get("stop_reason") else ""))
        return "\n".join(lines)


def make_optimizer(method: str, *, learning_rate=0.05, clip_norm=1.0, memory_size=10):
    """optax transformation of ``method``: Adam after global-norm clipping, or L-BFGS."""
    if method == "adam":
        return optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(learning_rate))
    if method == "lbfgs":
        return optax.lbfgs(memory_size=memory_size)
    raise ConfigError(f"fit.method: {method!r} unknown; allowed: {', '.join(METHODS)}")


class FitTrace(NamedTuple):
    """What ``fit`` returns: the fitted physical values, the loss per iteration (first entry:
    the start, last: the end point), the gradient norm per iteration (unconstrained
    coordinates), whether a convergence test held, and which one (or why it stopped)."""

    values: dict
    loss_history: np.ndarray
    grad_norm_history: np.ndarray
    converged: bool
    reason: str


def fit(loss_of_params: Callable[[dict], jax.Array], specs: Sequence[ParamSpec], *,
        method="lbfgs", steps=50, learning_rate=0.05, clip_norm=1.0, tol=1e-9, gtol=0.0,
        progress=True, desc="calibrate") -> FitTrace:
    """Minimise ``loss_of_params(dict of physical params) -> scalar`` over ``specs``.

    Stops after ``steps`` iterations or when converged:
    - the gradient norm, taken in the unconstrained coordinates z of the transforms (where a
      unit step is a change of order one of each parameter), is at most ``gtol`` (0: off), or
    - (L-BFGS) the relative loss change over an iteration is below ``tol`` on three
      consecutive iterations (in float32 the loss stops changing at ~1e-7 relative).
    Adam counts as converged when its last loss change is below 1e-3 of the start loss.
    """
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

    z, hist, gnorms, stall, reason = z0, [], [], 0, ""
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
        gn = float(jnp.linalg.norm(g))  # the gradient at z (before this iteration's update)
        gnorms.append(gn)
        bar.set_postfix(loss=f"{v:.4g}", gnorm=f"{gn:.2g}")
        bar.update(1)
        z = z_new
        if gn <= gtol:
            reason = f"gradient norm {gn:.2g} <= fit.gtol = {gtol:g} at iteration {it}"
            break
        if len(hist) >= 2 and method == "lbfgs":
            rel = abs(hist[-2] - hist[-1]) / max(abs(hist[-2]), 1e-300)
            stall = stall + 1 if rel < tol else 0
            if stall >= 3:
                reason = (f"relative loss change < fit.tol = {tol:g} on 3 iterations, at iteration {it}")
                break
    bar.close()
    v_end, g_end = (float(x) if x.ndim == 0 else float(jnp.linalg.norm(x))
                    for x in step(z, state)[2:])  # the loss at z, from the step already compiled
    hist.append(v_end)
    gnorms.append(g_end)
    if v_end > best[0]:  # Adam may end above its best iterate
        z, v_end = best[1], best[0]
    if method == "adam" and not reason and len(hist) > 3 and abs(hist[-2] - hist[-1]) <= 1e-3 * abs(hist[0]):
        reason = "last loss change below 1e-3 of the start loss"
    converged = bool(reason)
    if not converged:
        reason = f"stopped after fit.steps = {steps} iterations (gradient norm {g_end:.2g})"
    values = {k: float(x) for k, x in to_physical(specs, z).items()}
    return FitTrace(values, np.asarray(hist), np.asarray(gnorms), converged, reason)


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

