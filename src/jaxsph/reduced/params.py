"""States, parameters and run settings of the reduced model (all SI units).

* :class:`RollerState`, :class:`SpinnerState`: the dynamic state (array leaves, pytrees).
* :class:`ReducedParams`: every physical parameter as a scalar array leaf, so that
  ``jax.grad(loss)(params)`` and ``jax.vmap(simulate, in_axes=(None, 0, None))`` work.
* :class:`ReducedStatic`: hashable run settings (pass as a static argument; a change recompiles).
* :class:`Trajectory`: frames recorded by ``simulate``.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.errors import ConfigError

KINDS = ("rollers", "spinners")


class RollerState(NamedTuple):
    """Rollers: r (N, 2) [m], u (N, 3) unit moments, omega (N, 3) [rad/s], t () [s], key (2,).

    vbar (N, 2) [m/s]: the rolling velocity averaged over about the last field period (an
    exponential average, see ``terms.roller_heading_rate``); carried only with a
    ``terms.HeadingAlignment`` term (None otherwise; ``simulate`` starts it at zero).
    """

    r: jax.Array
    u: jax.Array
    omega: jax.Array
    t: jax.Array
    key: jax.Array
    vbar: Optional[jax.Array] = None


class SpinnerState(NamedTuple):
    """Spinners: r, v (N, 2) [m, m/s], phi, omega (N,) [rad, rad/s], t () [s], key (2,)."""

    r: jax.Array
    v: jax.Array
    phi: jax.Array
    omega: jax.Array
    t: jax.Array
    key: jax.Array


class ReducedParams(NamedTuple):
    """Differentiable parameters, all scalar array leaves (SI).

    alpha_s      slipping factor of a roller [-] (rolling speed = alpha_s a |Omega|)
    alpha_t      translational drag coefficient [N s/m]      (Stokes: 6 pi mu a)
    alpha_r      rotational drag coefficient [N m s]         (Stokes: 8 pi mu a^3)
    f            field frequency [Hz]
    b0           field amplitude as flux density [T]         (units.oe_to_tesla(H0))
    moment       magnetic moment |m| [A m^2]                 (units.emu_to_Am2)
    radius       particle radius a [m]
    mass         particle mass [kg] (spinner translational inertia)
    inertia      moment of inertia [kg m^2] (2/5 mass a^2)
    kappa        harmonic confinement U = kappa |r|^2 [N/m]
    noise        rotational diffusion coefficient of the moment direction D_r [rad^2/s]
    lubrication  viscosity of the squeeze film between approaching spinners [Pa s]
                 (0 = none; spinners only, see ``spinners.spinner_lubrication``)
    terms        tuple of optional rollers terms (``terms.HeadingAlignment``,
                 ``terms.HeadingNoise``), each a pytree of array parameters; () = none. Which
                 terms are present is part of the pytree structure (a change recompiles).
    """

    alpha_s: jax.Array
    alpha_t: jax.Array
    alpha_r: jax.Array
    f: jax.Array
    b0: jax.Array
    moment: jax.Array
    radius: jax.Array
    mass: jax.Array
    inertia: jax.Array
    kappa: jax.Array
    noise: jax.Array
    lubrication: jax.Array
    terms: tuple = ()


@dataclasses.dataclass(frozen=True)
class ReducedStatic:
    """Hashable run settings (a change recompiles).

    kind: "rollers" or "spinners"; n: number of particles.
    dt: step [s], or steps_per_period: dt = 1/(f steps_per_period) (dt then follows the traced
      frequency, so a sweep over f simulates the same number of periods). Give exactly one.
    n_steps: total steps; record_every: steps between recorded frames (divides n_steps; 0 =
      only the end).
    n_sub: rotational sub-steps per step (``timestep.required_n_sub`` gives a safe value).
    overdamped: drop rotational (and spinner translational) inertia.
    checkpoint: rematerialise each record interval in reverse mode (memory ~ one interval).
    checkpoint_steps: with ``checkpoint``, also each step, keeping only the implicit step's
      Cholesky factor (less memory traffic at N ~ 200; see docs/model_reduced.md).
    dipole_cutoff: optional pair cutoff [m] of the dipole interaction (None = all pairs).
    flow: optional V(r, t) -> (N, 2) fluid velocity for spinners (a hashable callable).
    rotational_noise: draw the isotropic rotational noise of strength params.noise (default
      True); False skips the random numbers (same result as noise = 0, cheaper). The scene
      builders set it to ``noise > 0``. (The heading noise is a term, ``terms.HeadingNoise``.)
    """

    kind: str
    n: int
    n_steps: int
    dt: Optional[float] = None
    steps_per_period: Optional[int] = None
    record_every: int = 0
    n_sub: int = 1
    overdamped: bool = False
    checkpoint: bool = False
    checkpoint_steps: bool = False
    dipole_cutoff: Optional[float] = None
    flow: Optional[Callable] = None
    rotational_noise: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ConfigError(f"kind: {self.kind!r} is not a model; allowed: {', '.join(KINDS)}")
        if (self.dt is None) == (self.steps_per_period is None):
            raise ConfigError("time step: give exactly one of dt [s] or steps_per_period")
        if self.dt is not None and not (self.dt > 0):
            raise ConfigError(f"dt: must be > 0 s, got {self.dt}")
        if self.steps_per_period is not None and self.steps_per_period < 1:
            raise ConfigError(f"steps_per_period: must be >= 1, got {self.steps_per_period}")
        if self.n < 1 or self.n_steps < 1 or self.n_sub < 1:
            raise ConfigError("n, n_steps and n_sub must be >= 1")
        rec = self.record_every or self.n_steps
        if self.n_steps % rec:
            raise ConfigError(f"record_every: {rec} must divide n_steps = {self.n_steps}")

    @property
    def every(self) -> int:
        """Steps per recorded frame."""
        return self.record_every or self.n_steps

    @property
    def n_records(self) -> int:
        """Number of recorded frames K."""
        return self.n_steps // self.every

    def step_size(self, f):
        """Time step [s] (a traced value when steps_per_period is used)."""
        if self.dt is not None:
            return jnp.asarray(self.dt, dtype=jnp.asarray(f).dtype)
        return 1.0 / (f * self.steps_per_period)


class Trajectory(NamedTuple):
    """Frames recorded every ``static.record_every`` steps, K = n_steps // record_every.

    t (K,) [s]; r (K, N, 2) [m]; v (K, N, 2) [m/s] = displacement over the last record
    interval / its duration (the back-and-forth within a field period averages out);
    u (K, N, 3) (rollers) or (K, N, 2) (spinners) moment directions; omega (K, N, 3) or
    (K, N) [rad/s] instantaneous angular velocities (what a restart needs); spin (K, N)
    [rad/s] (spinners; None for rollers) = rotation of the moment over the last record
    interval / its duration, the spin rate to analyse (instantaneous samples alias the rocking).
    """

    t: jax.Array
    r: jax.Array
    v: jax.Array
    u: jax.Array
    omega: jax.Array
    spin: Optional[jax.Array] = None


def check_values(vals, nonnegative=(), positive=()):
    """ConfigError unless every value of ``vals`` (name -> number or array) is finite, those
    named in ``nonnegative`` are >= 0 and those in ``positive`` > 0."""
    for k, v in vals.items():
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise ConfigError(f"{k}: must be finite, got {v}")
    for k in nonnegative:
        if np.any(np.asarray(vals[k], dtype=float) < 0):
            raise ConfigError(f"{k}: must be >= 0, got {vals[k]}")
    for k in positive:
        if np.any(np.asarray(vals[k], dtype=float) <= 0):
            raise ConfigError(f"{k}: must be > 0, got {vals[k]}")


def make_params(*, alpha_s, alpha_t, alpha_r, f, b0, moment, radius, mass, inertia, kappa=0.0,
                noise=0.0, lubrication=0.0, terms=(), dtype=None) -> ReducedParams:
    """Build :class:`ReducedParams` from SI numbers, every leaf an array of ``dtype``.

    ``terms``: optional term objects (``terms.heading_alignment``, ``terms.heading_noise``).
    ConfigError for non-finite values, negative lubrication [Pa s], or non-positive alpha_t,
    alpha_r, radius, moment, f.
    """
    dtype = dtype or jnp.zeros(()).dtype
    vals = dict(alpha_s=alpha_s, alpha_t=alpha_t, alpha_r=alpha_r, f=f, b0=b0, moment=moment,
                radius=radius, mass=mass, inertia=inertia, kappa=kappa, noise=noise, lubrication=lubrication)
    check_values(vals, nonnegative=("lubrication",), positive=("alpha_t", "alpha_r", "radius", "moment", "f"))
    return ReducedParams(**{k: jnp.asarray(v, dtype) for k, v in vals.items()}, terms=tuple(terms))
