"""Forward model of a profile or field campaign: reduced rollers observed over short windows.

Many-roller dynamics are chaotic: the gradient of a long-horizon loss grows exponentially
with the horizon and stops carrying information. ``Forward`` therefore

1. spins up once from the initial condition to a statistically steady state, at the start
   parameters and outside the gradient (``jax.lax.stop_gradient``), or, with
   ``windows.starts = "seeds"``, starts every window from an independent initial condition
   (scene seeds ``seed, seed + 1, ...``: repeated experiments from random configurations);
2. branches W short windows from those states, ``jax.vmap``-ed over the window axis;
3. runs in each window a relaxation segment (differentiated, not observed) for the fast
   variables to adapt to the current parameters, then an observation segment over which the
   observable -- radial profiles V_theta(r), V_r(r), |v|(r) (``analysis.observe.particle_profile``,
   soft bins about each frame's centre of mass) or a PIV
   grid field (``analysis.observe.grid_average``), optionally plus the signed rotational
   order phi_R -- is time-averaged;
4. bounds memory with ``jax.checkpoint`` per field period (``windows.checkpoint``).

``Problem`` compares the window-averaged observable with the data (``observable.reduce =
"mean_prediction"``) or averages the per-window loss (``"mean_loss"``); its standard errors
always use the window-averaged observable, so W windows are not counted as W copies of the
data. Windows must be shorter than the decorrelation time of nearby trajectories: with
one-field-period windows the loss Jacobian of the reduced rollers agrees with finite
differences to ~1e-3, with five-period windows it does not (the tangent dynamics of the
driven moments explode). A spin-up at the start parameters keeps the memory of them in slow
collective structure (e.g. a vortex's radial density); such campaigns need a relaxation
segment longer than that structure's relaxation time, or ``starts = "seeds"``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import reduced
from jaxsph.analysis import observables
from jaxsph.analysis import observe as ob
from jaxsph.analysis import piv
from jaxsph.analysis.piv import profile as piv_profile
from jaxsph.calibration.fit import weighted_residuals
from jaxsph.errors import ConfigError

if TYPE_CHECKING:
    from jaxsph.calibration.campaign import Campaign

COMPONENTS = ob.PROFILE_COMPONENTS  # profile components: data.path, radial_path, speed_path


def _window_starts(state0, params, static, spinup_periods, n_windows, gap_periods):
    """Spin up once, then take ``n_windows`` states ``gap_periods`` apart (no gradient)."""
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


class Forward:
    """Model observable of a campaign as a function of the fitted parameters.

    ``predict_windows(theta) -> (W, n)`` per-window predictions; ``predict(theta)`` their
    mean. theta: {name: scalar} physical values; the other parameters are those of the
    scene. The window start states are computed once (spin-up at ``spin_params``, default
    the start values) and carry no gradient.
    """

    def __init__(self, camp: Campaign, data, *, spin_params=None, dtype=None):
        self.camp = camp
        w = camp.windows
        state0, params, static = reduced.rollers_scene(**camp.model, dtype=dtype)
        self.base_params = params
        spp = static.steps_per_period
        fpp = camp.observable["frames_per_period"]
        if spp % fpp:
            raise ConfigError(f"observable.frames_per_period: {fpp} must divide model.steps_per_period = {spp}")
        sp = self.params(spin_params or {s.name: s.init for s in camp.specs})
        # model.n_sub is a minimum, as in the sweep (reduced.resolve_n_sub: below it the sub-step is unstable)
        self.n_sub_given = static.n_sub
        static = reduced.resolve_n_sub(sp, static)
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
        """Time-averaged observable (n,) of one window's trajectory, relaxation frames dropped."""
        r = traj.r[self.n_relax:]
        v = traj.v[self.n_relax:]
        if self.kind == "profile":
            out = jnp.concatenate([ob.particle_profile(r, v, self.r_eval[c], self.width, component=c)[0]
                                   for c in COMPONENTS if c in self.r_eval])
        else:  # PIV grid (relative to the vortex centre) about each frame's colloid centre of mass
            cm = r.mean(axis=1, keepdims=True)
            u, vv, wgt = jax.vmap(lambda p, q: ob.grid_average(p, q, self.gx, self.gy, self.width))(r - cm, v)
            ut, vt, _ = ob.time_average_grid(u, vv, wgt)
            out = jnp.concatenate([ut.reshape(-1), vt.reshape(-1)])
        if self.with_phi_r:  # signed rotational order, mean over the observed frames (last entry)
            out = jnp.concatenate([out, jnp.mean(observables.rotational_order(r, v))[None]])
        return out

    def predict_windows(self, theta):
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
    mu, mv, n, su, sv = piv.time_average(data)
    target = np.concatenate([mu.ravel(), mv.ravel()])
    sig = np.concatenate([su.ravel(), sv.ravel()]) if data.n_frames >= 2 else None
    mask = np.isfinite(target)
    if sig is not None:
        mask &= np.isfinite(sig) & (sig > 0)
    return target, sig, mask


def centred_field(field, centre, *, m_per_px=None):
    """The field with its grid relative to the vortex centre (meta["centre"]: the centre [m]
    in the read field's coordinates, y up).

    centre: "find" (``observe.find_vortex_centre``; an InputError when the field has no
    rotation) or (x, y) in the file's own coordinates and length unit
    (``piv.profile.centre_from_file``).
    """
    if isinstance(centre, str):
        xc, yc, _ = ob.find_vortex_centre(field)
    else:
        xc, yc = piv_profile.centre_from_file(field, centre, m_per_px)
    return field._replace(x=field.x - xc, y=field.y - yc, meta={**field.meta, "centre": (float(xc), float(yc))})


def load_data(camp: Campaign):
    """Profiles {component: RadialProfile} (kind profile) or a PIVField (kind field)."""
    d = camp.data
    units = {k: d[k] for k in ("length_unit", "velocity_unit") if d[k]}
    if d["kind"] == "field":
        return centred_field(piv.read_field(
            d["path"], format=d["format"], y_axis=d["y_axis"], m_per_px=d["m_per_px"], dt_frame=d["dt_frame"],
            fps=d["fps"], accept_interpolated=d["accept_interpolated"],
            stage=None if d["stage"] == "auto" else d["stage"], snr_min=d["snr_min"], pkh_min=d["pkh_min"],
            **units), d["centre"], m_per_px=d["m_per_px"])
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

