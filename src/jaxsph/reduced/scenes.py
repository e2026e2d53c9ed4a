"""Scene builders of the reduced model: lab units in, (state0, params, static) out."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import units
from jaxsph.colloids import magnetics as mag
from jaxsph.errors import ConfigError
from jaxsph.reduced.params import ReducedStatic, RollerState, SpinnerState, make_params
from jaxsph.reduced.timestep import required_n_sub


WATER_VISCOSITY = 1.0e-3  # [Pa s]
RHO_NICKEL = 8900.0  # [kg/m^3]
RHO_WATER = 1000.0
DEFAULT_N_SUB = 10  # floor of the default n_sub (see choose_n_sub)


def choose_n_sub(n_sub, params, static):
    """n_sub of a scene builder (python int): the default, or an explicit value kept as given.

    ``n_sub=None`` (the builders' default) gives max(DEFAULT_N_SUB, required_n_sub at the
    scene's field f, b0): a run resolves the fastest rotation as built, and a setting where
    10 sub-steps already sufficed keeps 10 (and its results). An explicit integer is used
    unchanged, also below required_n_sub: existing settings reproduce exactly, the commands
    (sweep, calibrate, reproduce) treat n_sub as a minimum and raise it over their whole grid
    themselves (``resolve_n_sub``), and the bound assumes a neighbour in contact, so it is
    conservative for a lone or field-free colloid. Callers that change f or b0 after building take the maximum of
    required_n_sub over the values they run.
    """
    if n_sub is None:
        return max(DEFAULT_N_SUB, required_n_sub(params, static, params.f, params.b0))
    if isinstance(n_sub, bool) or not isinstance(n_sub, (int, np.integer)) or n_sub < 1:
        raise ConfigError(f"n_sub: expected an integer >= 1 (or None: chosen from the field), got {n_sub!r}")
    return int(n_sub)


def random_disc_positions(n, disc_radius, min_dist, seed=0, max_tries=200000):
    """n points uniformly in a disc of radius ``disc_radius`` [m], pairwise >= min_dist apart.

    Seeded rejection sampling in numpy (host side). Raises ConfigError if they do not fit.
    """
    rng = np.random.default_rng(seed)
    pts = np.zeros((0, 2))
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > max_tries:
            raise ConfigError(f"disc_radius: {n} particles {min_dist:g} m apart do not fit in a disc "
                              f"of radius {disc_radius:g} m; enlarge it")
        rr = disc_radius * math.sqrt(rng.uniform())
        th = rng.uniform(0, 2 * math.pi)
        p = np.array([rr * math.cos(th), rr * math.sin(th)])
        if len(pts) == 0 or np.min(np.sum((pts - p) ** 2, axis=1)) >= min_dist**2:
            pts = np.vstack([pts, p])
    return pts


def _random_unit(rng, n, dim):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)



def _nickel_sphere(radius_um, moment_emu, viscosity, alpha_t, alpha_r):
    """(a [m], m [A m^2], mass [kg], alpha_t, alpha_r) of a nickel sphere in lab units; drags not
    given are the bulk Stokes values 6 pi mu a [N s/m] and 8 pi mu a^3 [N m s]."""
    a = units.um_to_m(radius_um)
    m = units.emu_to_Am2(moment_emu)
    mass = float(mag.sphere_mass(a, RHO_NICKEL))
    alpha_t = 6 * math.pi * viscosity * a if alpha_t is None else alpha_t
    alpha_r = 8 * math.pi * viscosity * a**3 if alpha_r is None else alpha_r
    return a, m, mass, alpha_t, alpha_r


def rollers_scene(n=220, *, f=40.0, h0_oe=50.0, radius_um=60.0, moment_emu=2e-5, alpha_s=0.3,
                  viscosity=WATER_VISCOSITY, alpha_t=None, alpha_r=None, kappa=None,
                  noise=0.0, disc_radius=None, seed=0, steps_per_period=40, n_sub=None,
                  n_periods=20, record_every=None, dtype=None):
    """Rollers on a flat wall in a harmonic trap, vertical AC field (paper Table II defaults).

    Lab units in (Hz, Oe, um, emu), SI out. Defaults: a = 60 um radius, m = 2e-5 emu, nickel
    (8900 kg/m^3) in water; alpha_t = 6 pi mu a, alpha_r = 8 pi mu a^3 (bulk Stokes values,
    calibration targets); kappa from the lens (R_c = 52 mm, buoyant weight) unless given;
    moments in random directions (seeded), positions random without overlap (>= 2.2 a apart)
    in a disc of area fraction 0.1 unless ``disc_radius`` [m] is given; ``noise`` [rad^2/s]
    isotropic rotational diffusion. ``n_sub`` rotational sub-steps per step: None (default)
    chooses a sufficient number from the field (``choose_n_sub``); an explicit value is kept.
    Returns (RollerState, ReducedParams, ReducedStatic).
    """
    a, m, mass, alpha_t, alpha_r = _nickel_sphere(radius_um, moment_emu, viscosity, alpha_t, alpha_r)
    if kappa is None:
        kappa = float(mag.kappa_from_lens(a, RHO_NICKEL, RHO_WATER, 52e-3))
    if disc_radius is None:
        disc_radius = a * math.sqrt(n / 0.1)  # area fraction n a^2 / R^2 = 0.1
    params = make_params(alpha_s=alpha_s, alpha_t=alpha_t, alpha_r=alpha_r, f=f,
                         b0=units.oe_to_tesla(h0_oe), moment=m, radius=a, mass=mass,
                         inertia=0.4 * mass * a**2, kappa=kappa, noise=noise, dtype=dtype)
    rng = np.random.default_rng(seed + 1)
    dtype = params.f.dtype
    state = RollerState(
        r=jnp.asarray(random_disc_positions(n, disc_radius, 2.2 * a, seed), dtype),
        u=jnp.asarray(_random_unit(rng, n, 3), dtype),
        omega=jnp.zeros((n, 3), dtype), t=jnp.zeros((), dtype), key=jax.random.PRNGKey(seed))
    n_steps = n_periods * steps_per_period
    static = ReducedStatic(kind="rollers", n=n, n_steps=n_steps, steps_per_period=steps_per_period,
                           record_every=record_every or steps_per_period, n_sub=1,
                           rotational_noise=bool(noise > 0))
    return state, params, dataclasses.replace(static, n_sub=choose_n_sub(n_sub, params, static))


def spinners_scene(n=200, *, f=50.0, h0_oe=25.0, radius_um=45.0, moment_emu=2e-6,
                   viscosity=WATER_VISCOSITY, alpha_t=None, alpha_r=None, kappa=0.0, noise=0.0,
                   lubrication=True, disc_radius=None, seed=0, steps_per_period=320, n_sub=None, n_periods=20,
                   record_every=None, dtype=None, initial_moments="random"):
    """2D spinners at an interface, in-plane AC field along x (paper Table I defaults).

    Lab units in (Hz, Oe, um, emu), SI out. Defaults: radius 45 um (the experiments' 90 um
    particles; Table I gives 75-100 um as a diameter), moment 2e-6 emu (the low end of Table I's
    moment entry as read), nickel in water, bulk Stokes drags alpha_t = 6 pi mu a,
    alpha_r = 8 pi mu a^3, no confinement, positions random in a disc of area fraction 0.2.
    ``lubrication`` (default True) sets params.lubrication = viscosity (the squeeze-film pair
    drag, ``spinners.spinner_lubrication``). ``initial_moments``: "random" (uniform in-plane
    angles) or "aligned" (all along +x, phi = 0: the state a switched-on field leaves).
    320 steps per period by default: the contacts are underdamped (M/alpha_t = 4 ms against a
    steric contact frequency ~2.6e3 1/s), and coarser steps change the ensemble's speed.
    The setting with both phases (spinners at 50 Hz, wires at 150 Hz) is moment_emu=0.4e-6,
    alpha_r = 4 pi mu a^3, initial_moments="aligned" (a calibration; measurements in
    docs/notes/2026-12-24-reduced-spinner-measurements.md). ``n_sub``: as in ``rollers_scene``
    (None chooses a sufficient number from the field).
    Returns (SpinnerState, ReducedParams, ReducedStatic).
    """
    if initial_moments not in ("random", "aligned"):
        raise ConfigError(f"initial_moments: {initial_moments!r}; allowed: random, aligned")
    a, m, mass, alpha_t, alpha_r = _nickel_sphere(radius_um, moment_emu, viscosity, alpha_t, alpha_r)
    if disc_radius is None:
        disc_radius = a * math.sqrt(n / 0.2)
    params = make_params(alpha_s=0.0, alpha_t=alpha_t, alpha_r=alpha_r, f=f,
                         b0=units.oe_to_tesla(h0_oe), moment=m, radius=a, mass=mass,
                         inertia=0.4 * mass * a**2, kappa=kappa, noise=noise,
                         lubrication=viscosity if lubrication else 0.0, dtype=dtype)
    rng = np.random.default_rng(seed + 1)
    dtype = params.f.dtype
    state = SpinnerState(
        r=jnp.asarray(random_disc_positions(n, disc_radius, 2.2 * a, seed), dtype),
        v=jnp.zeros((n, 2), dtype),
        phi=jnp.asarray(rng.uniform(0, 2 * np.pi, n) if initial_moments == "random" else np.zeros(n), dtype),
        omega=jnp.zeros((n,), dtype), t=jnp.zeros((), dtype), key=jax.random.PRNGKey(seed))
    static = ReducedStatic(kind="spinners", n=n, n_steps=n_periods * steps_per_period,
                           steps_per_period=steps_per_period,
                           record_every=record_every or steps_per_period, n_sub=1,
                           rotational_noise=bool(noise > 0))
    return state, params, dataclasses.replace(static, n_sub=choose_n_sub(n_sub, params, static))
