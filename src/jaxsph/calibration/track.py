"""Data kind "track": a lone roller's rolling speed V(t) and angular velocity Omega(t).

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

from __future__ import annotations

import csv
import dataclasses
import inspect
import math
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import reduced
from jaxsph.calibration.forward import _WeightedData
from jaxsph.errors import ConfigError
from jaxsph.scenes import roller_cases

if TYPE_CHECKING:
    from jaxsph.calibration.campaign import Campaign

TRACK_DOC = __doc__  # the track format and model, for printed help

TRACK_FITTABLE = ("alpha_s", "alpha_r")
TRACK_UNITS = {"alpha_s": "-", "alpha_r": "torque x time (model units)"}
TRACK_COLUMNS = ("t0", "t1", "V", "Omega")
DATA_KINDS = ("profile", "field", "track")


@dataclasses.dataclass
class Track:
    """A lone roller's sampled track (module docstring): arrays (K,), sigmas (K,) or None."""

    t0: np.ndarray
    t1: np.ndarray
    V: np.ndarray
    Omega: np.ndarray
    V_sigma: Optional[np.ndarray]
    Omega_sigma: Optional[np.ndarray]
    source: str = ""
    meta: list = dataclasses.field(default_factory=list)


def read_track(path) -> Track:
    """Read a track CSV (module docstring); a malformed file is a one-line ConfigError."""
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



class TrackForward:
    """The lone reduced roller observed on a Track's sample intervals (``predict(theta)``: (2K,))."""

    with_phi_r = False

    def __init__(self, camp: Campaign, track: Track, *, dtype=None):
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
        self.n_sub_given = static.n_sub  # a minimum, as in Forward
        self.static = reduced.resolve_n_sub(params, dataclasses.replace(static, n_steps=n_steps, record_every=1))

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
        _, traj = reduced.simulate(self.state0, self.params(theta), self.static)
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

